"""The compiled lap solve: the NLP's functions as a cached shared library, loaded into Ipopt.

:func:`compiled_ocp` returns a :class:`CompiledLapOCP`, a
:class:`~winglap.ocp.solver.lap.LapOCP` whose Ipopt instances evaluate C instead of CasADi's
virtual machine (through the OCP's ``make_evaluators`` hook).  The C is what
:mod:`winglap.ocp.export_c` writes for the NLP (``winglap_lap_cs.c``): the oracle ``(x, p) ->
(f, g)`` with its reverse derivative, and the hand-assembled ``grad_f``, ``jac_g``, ``hess_lag``
and ``_dp`` of :mod:`winglap.ocp.nlp.derivatives`; :mod:`.library` builds it and keeps it in a
cache.  The library is loaded with ``casadi.external`` and passed to ``nlpsol`` -- the oracle as
the NLP, the derivatives as the ``grad_f``/``jac_g``/``hess_lag`` options -- so Ipopt performs
the very same floating-point operations as the uncompiled solve (same iterates, same
iteration count).

``lam_p`` (the multiplier gradient) and the regularisation correction of
:mod:`winglap.ocp.sensitivity` call the compiled ``hess_lag``, ``jac_g`` and ``_dp`` (the
oracle's reverse derivative, which the library provides as ``adj1_winglap_lap_fg``, is what
nlpsol would use for ``lam_p`` if the OCP left it to nlpsol).  So ``LapResult.dT_dtheta``
comes out of the same code path as for :class:`LapOCP`.

The library is checked against its SHA-256 before it is loaded (:mod:`.library`); one that
fails the check or does not load is rebuilt once, with a line on stderr.  A missing or failing
compiler raises :class:`~winglap.ocp.export_c.compiler.CompilerError`; with ``fallback=True``
the OCP instead says so on stderr and keeps the uncompiled (CasADi VM) solver.
"""
from __future__ import annotations

from pathlib import Path

import casadi as ca

from winglap.aero import DEFAULT_LAP_MODEL, AeroModel
from winglap.aero.registry import get_model

from winglap.ocp.car.params import CarParams
from winglap.ocp.export_c.compiler import CompilerError
from winglap.ocp.export_c.ports import PREFIX
from winglap.ocp.solver.evaluators import Evaluators
from winglap.ocp.solver.lap import LapOCP
from winglap.ocp.solver.library import (LIB_NAME, SOURCES, LibraryInfo, build_library, default_cache_dir,
                                        file_sha256, note, problem_facts, problem_key, track_geometry_hash)

__all__ = ["CompiledLapOCP", "CompiledLibraryError", "LIB_NAME", "LibraryInfo", "SOURCES", "build_library",
           "compiled_ocp", "default_cache_dir", "loaded_evaluators", "problem_facts", "problem_key",
           "track_geometry_hash"]

ORACLE = f"{PREFIX}_lap_fg"
# nlpsol options fed from the library (the rest of LapOCP's derivative dict is used by the gradient)
NLPSOL_KEYS = ("grad_f", "jac_g", "hess_lag")


class CompiledLibraryError(RuntimeError):
    """The compiled library does not load even after a rebuild."""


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
            ev = self._load(base)
        except (CompilerError, ValueError, CompiledLibraryError) as exc:
            if not self._fallback:
                raise
            self.fallback_reason = str(exc)
            note(f"compiled solve unavailable, using the uncompiled solver: {exc}")
            return base
        self.compiled = True
        return ev

    def _load(self, base: Evaluators) -> Evaluators:
        """The library's evaluators: the library from the cache (checked against its SHA-256) or
        built; one that does not load, or that changed on disk since its check, is rebuilt
        once."""
        self.library = build_library(self, self._cache_dir, derivatives=base.casadi_derivatives)
        ev, why = _try_load(self.library, base)
        if ev is None:
            note(f"compiled library {self.library.path}: {why}; rebuilding it")
            self.library = build_library(self, self._cache_dir, force=True, derivatives=base.casadi_derivatives)
            ev, why = _try_load(self.library, base)
            if ev is None:
                raise CompiledLibraryError(f"compiled library {self.library.path}: {why}, even after a rebuild")
        return ev


def _try_load(info: LibraryInfo, base: Evaluators) -> tuple[Evaluators | None, str]:
    """The evaluators of library ``info`` if it still has its checksum and loads, else
    ``(None, why not)``."""
    if file_sha256(info.path) != info.lib_sha256:
        return None, "it changed on disk after its check"
    try:
        return loaded_evaluators(info.path, base), ""
    except RuntimeError as exc:
        return None, f"it does not load ({' '.join(str(exc).split())})"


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

    ``track`` is a :class:`winglap.tracks.Track` or anything :func:`winglap.tracks.load_track` accepts.
    ``fallback=True``: if the library cannot be built (no compiler, a failing compiler, a
    non-symbolic aero model) say so on stderr and solve uncompiled instead of raising.
    """
    if not hasattr(track, "kappa_at"):
        from winglap.tracks import load_track

        track = load_track(track)
    return CompiledLapOCP(track, ds, model, car, cache_dir=cache_dir, fallback=fallback, **kw)
