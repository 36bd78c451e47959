"""The compiled lap solve: the NLP's functions as a cached shared library, loaded into Ipopt.

:func:`compiled_ocp` returns a :class:`CompiledLapOCP`, a
:class:`~winglap.ocp.solver.lap.LapOCP` whose Ipopt instances evaluate C instead of CasADi's
virtual machine (through the OCP's ``make_evaluators`` hook).  The C is what
:mod:`winglap.ocp.export_c` writes for the NLP (``winglap_lap_cs.c``): the oracle ``(x, p) ->
(f, g)`` with its reverse derivative, and the hand-assembled ``grad_f``, ``jac_g``, ``hess_lag``
and ``_dp`` of :mod:`winglap.ocp.nlp.derivatives`.  It is compiled with ``$CC -O2 -shared -fPIC`` (default ``gcc``),
loaded with ``casadi.external`` and passed to ``nlpsol`` -- the oracle as the NLP, the
derivatives as the ``grad_f``/``jac_g``/``hess_lag`` options -- so Ipopt performs the very same
floating-point operations as the uncompiled solve (same iterates, same iteration count).

``lam_p`` (the multiplier gradient) and the regularisation correction of :mod:`winglap.ocp.sensitivity`
call the compiled ``hess_lag``, ``jac_g`` and ``_dp`` (the oracle's reverse derivative, which the
library provides as ``adj1_winglap_lap_fg``, is what nlpsol would use for ``lam_p`` if the OCP
left it to nlpsol).  So ``LapResult.dT_dtheta`` comes out of the same code path as for
:class:`LapOCP`.

Cache: ``$WINGLAP_CACHE_DIR/compiled`` if that variable is set, else
``~/.cache/winglap/compiled``; one directory per problem, keyed on the track geometry (hash of
its arrays), ``ds`` and the grid, the aero model (name and the digest of its CasADi function),
the car parameters, the NLP's scaling and regularisation, the winglap, CasADi and generator
versions and a digest of the Python sources that define the NLP.  A cached library is reused
without calling the compiler (the compiler's identity is recorded, not keyed).  Directories
are written under a temporary name and renamed into place, so concurrent builds are safe.

A missing or failing compiler raises :class:`~winglap.ocp.export_c.compiler.CompilerError`; with
``fallback=True`` the OCP instead says so on stderr and keeps the uncompiled (CasADi VM) solver.
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from winglap.aero import DEFAULT_LAP_MODEL, AeroModel
from winglap.aero.registry import get_model

from winglap.ocp.export_c.compiler import CompilerError, compile_shared, compiler_command
from winglap.ocp.export_c.functions import nlp_sources
from winglap.ocp.export_c.ports import GENERATOR_VERSION, PREFIX
from winglap.ocp.car.params import CarParams
from winglap.ocp.solver.evaluators import Evaluators
from winglap.ocp.solver.lap import LapOCP
from winglap.ocp.nlp.transcription import node_function

LIB_NAME = f"lib{PREFIX}_lap.so"
ORACLE = f"{PREFIX}_lap_fg"
# nlpsol options fed from the library (the rest of LapOCP's derivative dict is used by the gradient)
NLPSOL_KEYS = ("grad_f", "jac_g", "hess_lag")

_ROOT = Path(__file__).resolve().parents[2]
# the Python that defines the generated C (a package: all its modules): any edit invalidates the
# cache even without a version bump
SOURCES = ("winglap.ocp.nlp", "winglap.ocp.car", "winglap.ocp.export_c", "winglap.ocp.solver.compiled",
           "winglap.aero")


def default_cache_dir() -> Path:
    """``$WINGLAP_CACHE_DIR/compiled`` if set, else ``~/.cache/winglap/compiled``."""
    base = os.environ.get("WINGLAP_CACHE_DIR")
    return Path(base) / "compiled" if base else Path.home() / ".cache" / "winglap" / "compiled"


def winglap_version() -> str:
    try:
        from importlib.metadata import version

        return version("winglap")
    except Exception:  # pragma: no cover - not installed: read pyproject
        import tomllib

        try:
            return tomllib.loads((_ROOT / "pyproject.toml").read_text())["project"]["version"]
        except Exception:
            return "unknown"


def _source_files(name: str) -> list[tuple[str, Path]]:
    """``(name, path)`` of the Python files of module or package ``name`` (a package: all its
    modules, sorted, named by their path in the package)."""
    import importlib.util

    spec = importlib.util.find_spec(name)
    if spec is None:
        return []
    if spec.submodule_search_locations:
        return sorted((p.relative_to(d).as_posix(), p) for d in spec.submodule_search_locations
                      for p in Path(d).rglob("*.py"))
    return [(Path(spec.origin).name, Path(spec.origin))] if spec.origin else []


def _sources_digest() -> str:
    h = hashlib.sha256()
    for name in SOURCES:
        h.update(name.encode())
        files = _source_files(name)
        if not files:
            h.update(b"<missing>")
        for rel, p in files:
            h.update(rel.encode())
            h.update(p.read_bytes())
    return h.hexdigest()


def track_geometry_hash(track) -> str:
    """SHA-256 of the track's geometry arrays (s, kappa, widths, line) and length; not its name."""
    h = hashlib.sha256()
    for a in ("s", "kappa", "w_left", "w_right", "x", "y", "psi"):
        h.update(a.encode())
        h.update(np.ascontiguousarray(getattr(track, a), dtype=np.float64).tobytes())
    h.update(repr(float(track.length)).encode())
    return h.hexdigest()


def problem_facts(ocp: LapOCP) -> dict:
    """Everything the generated NLP C depends on (the cache key is the hash of this)."""
    tr = ocp.tr
    return {
        "track_geometry_sha256": track_geometry_hash(ocp.track),
        "ds": float(ocp.ds),
        "N": int(tr.N),
        "h": float(tr.h),
        "aero_model": ocp.model.name,
        "aero_function_sha256": hashlib.sha256(ocp.model.casadi_function().serialize().encode()).hexdigest(),
        "design_names": list(ocp.space.names),
        "car": {k: float(v) for k, v in sorted(ocp.car.values.items())},
        "node_function_sha256": hashlib.sha256(node_function(ocp.car).serialize().encode()).hexdigest(),
        "T_ref": float(tr.T_ref),
        "reg": [float(r) for r in tr.reg],
        "winglap_version": winglap_version(),
        "casadi_version": ca.__version__,
        "generator_version": GENERATOR_VERSION,
        "sources_sha256": _sources_digest(),
    }


def problem_key(facts: dict) -> str:
    return hashlib.sha256(json.dumps(facts, sort_keys=True).encode()).hexdigest()[:24]


@dataclass
class LibraryInfo:
    """Where the compiled NLP is and what building it cost."""

    path: Path  # the shared library
    key: str
    cached: bool  # reused from the cache (no code generation, no compiler)
    generate_s: float = 0.0  # CasADi code generation [s]
    compile_s: float = 0.0  # C compiler [s]
    c_bytes: int = 0  # size of the generated winglap_lap_cs.c
    lib_bytes: int = 0
    compiler: str = ""

    def to_dict(self) -> dict:
        d = asdict(self)
        d["path"] = str(self.path)
        return d


def build_library(ocp: LapOCP, cache_dir: str | Path | None = None, *, force: bool = False,
                  derivatives: dict | None = None) -> LibraryInfo:
    """The shared library of ``ocp``'s NLP: from the cache, or generated and compiled into it.

    ``derivatives``: the CasADi derivative set to generate (default: the OCP's
    ``evaluators.casadi_derivatives``; a subclass building its evaluators passes its own)."""
    if ocp.external:
        raise ValueError(
            f"compiled solve: aero model {ocp.model.name!r} is an external solver (a Python function); "
            "the compiled NLP is for symbolic aero models (seed, seed-incar, vlm)")
    if ocp.parameter_route:
        raise ValueError(f"compiled solve: needs aero_route='symbolic' (the wing's expressions in the NLP); "
                         f"got the parameter route for aero model {ocp.model.name!r}")
    if not ocp.hand_derivatives:
        raise ValueError(
            f"compiled solve: needs the hand-built NLP derivatives (a symbolic aero model and a fixed "
            f"design); got aero model {ocp.model.name!r}" + (" with free_design" if ocp.free_design else ""))
    root = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    facts = problem_facts(ocp)
    key = problem_key(facts)
    final = root / key
    meta_path = final / "meta.json"
    if not force and meta_path.is_file() and (final / LIB_NAME).is_file():
        try:
            meta = json.loads(meta_path.read_text())
        except (OSError, ValueError):
            meta = None
        if meta and meta.get("key") == key:
            return LibraryInfo(final / LIB_NAME, key, True, c_bytes=int(meta.get("c_bytes", 0)),
                               lib_bytes=(final / LIB_NAME).stat().st_size, compiler=meta.get("compiler", ""))
    root.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{key}-", dir=root))
    try:
        derivs = ocp.evaluators.casadi_derivatives if derivatives is None else derivatives
        gen = nlp_sources(ocp.tr, derivs, tmp, space=ocp.space,
                                   title=f" of {ocp.track.name} (ds {ocp.ds:g} m), aero {ocp.model.name}")
        compile_s = compile_shared([gen["c"]], tmp / LIB_NAME)
        info = LibraryInfo(final / LIB_NAME, key, False, gen["generate_s"], compile_s, gen["c_bytes"],
                           (tmp / LIB_NAME).stat().st_size, " ".join(compiler_command()))
        meta = {"key": key, "facts": facts, "track": ocp.track.name, **info.to_dict(), "written": time.time()}
        (tmp / "meta.json").write_text(json.dumps(meta, indent=1))
        if force and final.exists():
            shutil.rmtree(final, ignore_errors=True)
        try:
            os.rename(tmp, final)
        except OSError:  # another process finished the same build first: use theirs
            if not (final / LIB_NAME).is_file():
                raise
            shutil.rmtree(tmp, ignore_errors=True)
        return info
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


class CompiledLapOCP(LapOCP):
    """:class:`LapOCP` with the NLP evaluated by a compiled shared library.

    Same constructor as :class:`LapOCP` plus ``cache_dir`` and ``fallback``.  After
    construction ``compiled`` says whether the compiled library is in use (False only after a
    fallback, with the reason in ``fallback_reason``) and ``library`` describes it.
    """

    SOLVER_NAME = "lap_compiled"

    def __init__(self, track, ds: float = 2.0, model: str | AeroModel = DEFAULT_LAP_MODEL,
                 car: CarParams | None = None, *, cache_dir: str | Path | None = None,
                 fallback: bool = False, **kw):
        model = get_model(model)
        if model.symbolic:  # the compiled NLP carries the wing's expressions (vlm too)
            kw.setdefault("aero_route", "symbolic")
        self._cache_dir, self._fallback = cache_dir, fallback
        self.compiled = False
        self.fallback_reason: str | None = None
        self.library: LibraryInfo | None = None
        super().__init__(track, ds, model, car, **kw)

    def make_evaluators(self, options: dict) -> Evaluators:
        """The library's functions in place of CasADi's: the oracle as the NLP, its derivatives as
        nlpsol's options and for the gradient, all in one thread; the uncompiled evaluators after
        a fallback."""
        base = super().make_evaluators(options)
        try:
            self.library = build_library(self, self._cache_dir, derivatives=base.casadi_derivatives)
        except (CompilerError, ValueError) as exc:
            if not self._fallback:
                raise
            self.fallback_reason = str(exc)
            # a log line on stderr (as the CLI's progress lines), not a Python warning
            print(f"winglap: compiled solve unavailable, using the uncompiled solver: "
                  f"{' '.join(str(exc).split())}", file=sys.stderr, flush=True)
            return base
        ev = loaded_evaluators(self.library.path, base)
        self.compiled = True
        return ev


def loaded_evaluators(lib: Path, base: Evaluators) -> Evaluators:
    """The evaluators of the compiled library ``lib`` of the NLP whose CasADi evaluators are
    ``base``: every Function of the derivative set loaded from the library (a lazily built one,
    such as ``_dpp``, stays CasADi's), one thread, one option set for raced and other solves."""
    lib = str(lib)
    ext = {k: ca.external(f"{PREFIX}_lap_{k.lstrip('_')}", lib)
           for k, f in base.derivatives.items() if isinstance(f, ca.Function)}
    derivatives = {**base.derivatives, **ext}
    options = dict(base.options_serial, **{k: ext[k] for k in NLPSOL_KEYS})
    return Evaluators(nlp=ca.external(ORACLE, lib), derivatives=derivatives, threaded=derivatives,
                      options=options, options_serial=options, threads=1,
                      casadi_derivatives=base.casadi_derivatives)


def compiled_ocp(track, ds: float = 2.0, model: str | AeroModel = DEFAULT_LAP_MODEL,
                 car: CarParams | None = None, cache_dir: str | Path | None = None,
                 fallback: bool = False, **kw) -> CompiledLapOCP:
    """A lap OCP solved with the compiled NLP (built or reused from the cache).

    ``track`` is a :class:`tracks.Track` or anything :func:`tracks.load_track` accepts.
    ``fallback=True``: if the library cannot be built (no compiler, a failing compiler, a
    non-symbolic aero model) say so on stderr and solve uncompiled instead of raising.
    """
    if not hasattr(track, "kappa_at"):
        from winglap.tracks import load_track

        track = load_track(track)
    return CompiledLapOCP(track, ds, model, car, cache_dir=cache_dir, fallback=fallback, **kw)
