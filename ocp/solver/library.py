"""The compiled lap NLP as a shared library, and its cache on disk.

:func:`build_library` returns the library of an OCP's NLP: from the cache, or generated
(``winglap_lap_cs.c`` of :mod:`winglap.ocp.export_c`), compiled with ``$CC -O2 -shared -fPIC``
(default ``gcc``) and put into the cache.

Cache: ``$WINGLAP_CACHE_DIR/compiled`` if that variable is set, else
``~/.cache/winglap/compiled``; one directory per problem, keyed on the track geometry (hash of
its arrays), ``ds`` and the grid, the aero model (name and the digest of its CasADi function),
the car parameters, the NLP's scaling and regularisation, the winglap, CasADi and generator
versions and a digest of the Python sources that define the NLP.  A cached library is reused
without calling the compiler (the compiler's identity is recorded, not keyed).

An entry is whole or absent: it is built in a temporary directory and renamed into place (a
damaged entry is renamed away first), so a killed build leaves no half-written entry and
concurrent builds are safe.  ``meta.json`` records the library's SHA-256.  An entry whose
``meta.json`` does not parse or is not this problem's, or whose library is missing or does not
match its checksum, is rebuilt, with one line on stderr, instead of being loaded (a library
that passes the check but does not load is rebuilt by :mod:`.compiled`).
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
from typing import TYPE_CHECKING

import casadi as ca
import numpy as np

from winglap.cache import cache_dir
from winglap.ocp.export_c.compiler import compile_shared, compiler_command
from winglap.ocp.export_c.functions import nlp_sources
from winglap.ocp.export_c.ports import GENERATOR_VERSION, PREFIX
from winglap.ocp.nlp.transcription import node_function

if TYPE_CHECKING:
    from winglap.ocp.solver.lap import LapOCP

LIB_NAME = f"lib{PREFIX}_lap.so"
META_NAME = "meta.json"
#: a temporary build directory older than this [s] is left from a killed build and removed
STALE_BUILD_S = 3600.0

_ROOT = Path(__file__).resolve().parents[2]
# the Python that defines the generated C (a package: all its modules): any edit invalidates the
# cache even without a version bump
SOURCES = ("winglap.ocp.nlp", "winglap.ocp.car", "winglap.ocp.export_c", "winglap.ocp.solver.library",
           "winglap.aero")


def default_cache_dir() -> Path:
    """``$WINGLAP_CACHE_DIR/compiled`` if set, else ``~/.cache/winglap/compiled``."""
    return cache_dir("compiled")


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
    lib_sha256: str = ""  # of the library file, recorded in meta.json and checked before a load

    def to_dict(self) -> dict:
        d = asdict(self)
        d["path"] = str(self.path)
        return d


def note(msg: str) -> None:
    """One line on stderr (as the command line's progress lines), not a Python warning."""
    print(f"winglap: {' '.join(msg.split())}", file=sys.stderr, flush=True)


def file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def cached_library(entry: Path, key: str) -> tuple[LibraryInfo | None, str]:
    """The library of cache entry ``entry`` (problem ``key``) if the entry is whole, else
    ``(None, why it is not usable)`` (``why`` is empty where there is no entry)."""
    if not entry.exists():
        return None, ""
    lib = entry / LIB_NAME
    try:
        meta = json.loads((entry / META_NAME).read_text())
    except FileNotFoundError:
        return None, f"{META_NAME} is missing"
    except (OSError, ValueError) as exc:
        return None, f"{META_NAME} does not parse ({exc})"
    if not isinstance(meta, dict) or meta.get("key") != key:
        return None, f"{META_NAME} is not this problem's"
    if not meta.get("lib_sha256"):
        return None, f"{META_NAME} records no checksum of the library"
    if not lib.is_file():
        return None, f"{LIB_NAME} is missing"
    if file_sha256(lib) != meta["lib_sha256"]:
        return None, f"{LIB_NAME} does not match its SHA-256 in {META_NAME} (a damaged or changed file)"
    return LibraryInfo(lib, key, True, c_bytes=int(meta.get("c_bytes", 0)), lib_bytes=lib.stat().st_size,
                       compiler=str(meta.get("compiler", "")), lib_sha256=meta["lib_sha256"]), ""


def _check_buildable(ocp: LapOCP) -> None:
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


def build_library(ocp: LapOCP, cache_dir: str | Path | None = None, *, force: bool = False,
                  derivatives: dict | None = None) -> LibraryInfo:
    """The shared library of ``ocp``'s NLP: from the cache, or generated and compiled into it.

    ``force`` rebuilds even a whole entry (and replaces it).  ``derivatives``: the CasADi
    derivative set to generate (default: the OCP's ``evaluators.casadi_derivatives``; a
    subclass building its evaluators passes its own)."""
    _check_buildable(ocp)
    root = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    facts = problem_facts(ocp)
    key = problem_key(facts)
    entry = root / key
    if not force:
        info, why = cached_library(entry, key)
        if info is not None:
            return info
        if why:
            note(f"compiled cache {entry}: {why}; rebuilding it")
    root.mkdir(parents=True, exist_ok=True)
    _remove_stale_builds(root)
    tmp = Path(tempfile.mkdtemp(prefix=f".{key}-", dir=root))
    try:
        derivs = ocp.evaluators.casadi_derivatives if derivatives is None else derivatives
        gen = nlp_sources(ocp.tr, derivs, tmp, space=ocp.space,
                          title=f" of {ocp.track.name} (ds {ocp.ds:g} m), aero {ocp.model.name}")
        compile_s = compile_shared([gen["c"]], tmp / LIB_NAME)
        info = LibraryInfo(entry / LIB_NAME, key, False, gen["generate_s"], compile_s, gen["c_bytes"],
                           (tmp / LIB_NAME).stat().st_size, " ".join(compiler_command()),
                           file_sha256(tmp / LIB_NAME))
        meta = {"key": key, "facts": facts, "track": ocp.track.name, **info.to_dict(), "written": time.time()}
        (tmp / META_NAME).write_text(json.dumps(meta, indent=1))
        return _install(tmp, entry, key, info, replace=force)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


def _install(tmp: Path, entry: Path, key: str, info: LibraryInfo, replace: bool) -> LibraryInfo:
    """Rename the finished build ``tmp`` into place as ``entry``.  Where an entry is there already
    it is another process's build of the same problem, kept if it is whole (and not
    ``replace``), or a damaged one, renamed away before ``tmp`` takes its place."""
    try:
        os.rename(tmp, entry)  # atomic where there is no entry (or an empty directory)
        return info
    except OSError:
        pass
    if not replace:
        theirs, _ = cached_library(entry, key)
        if theirs is not None:
            return theirs
    old = entry.with_name(f".{key}-old-{os.getpid()}-{time.monotonic_ns()}")
    try:
        os.rename(entry, old)
    except FileNotFoundError:
        pass
    os.rename(tmp, entry)
    shutil.rmtree(old, ignore_errors=True)
    return info


def _remove_stale_builds(root: Path) -> None:
    """Remove the temporary directories of builds that were killed (older than STALE_BUILD_S)."""
    now = time.time()
    for d in root.glob(".*-*"):
        try:
            if d.is_dir() and now - d.stat().st_mtime > STALE_BUILD_S:
                shutil.rmtree(d, ignore_errors=True)
        except OSError:
            continue
