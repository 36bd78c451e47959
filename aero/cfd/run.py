"""One section CFD run: mesh, check, solve until converged (or not), forces, plots; cached.

The run's folder is ``out / <section name>-<hash>``: the hash is of the section (its outlines,
references and free stream, so of the design), the mesh level, the core count's effect-free
settings and :data:`SETUP_VERSION`.  A folder with a ``result.json`` is a finished run and is
reused as it is (``cached: true``); one without is an interrupted run and is started afresh.

Convergence is checked, never assumed (:data:`CRITERION`): the run stops as soon as both hold
over the last ``window`` iterations, and a run that reaches ``max_iter`` without it is reported
as not converged (:class:`NotConverged`, naming the case folder); its numbers are kept in the
folder's ``result.json`` but never returned as a result.
"""
from __future__ import annotations

import hashlib
import json
import shutil
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from . import foam
from .mesh import MESH_LEVELS, TE_RETRIES, MeshError, MeshLevel, mesh_section
from .section import Section, wing_section

SETUP_VERSION = 6  # bump when the case set-up changes what a run computes (invalidates caches)


class NotConverged(RuntimeError):
    """A run that did not meet the convergence criterion (the message names the case folder)."""

    def __init__(self, message: str, result: dict):
        super().__init__(message)
        self.result = result


@dataclass(frozen=True)
class Convergence:
    """The criterion: every field's initial residual (Ux, Uy, p, k, omega) below ``residual``
    at each of the last ``window`` iterations' end, AND over those iterations the total lift,
    drag and moment coefficients within a band of ``cl_band``, ``cd_band`` and ``cm_band``
    (peak to peak, relative to max(|value|, ``floor``))."""

    residual: float = 1e-3
    window: int = 200
    cl_band: float = 1e-3
    cd_band: float = 5e-3
    cm_band: float = 2e-3
    floor: float = 0.05

    def check(self, iters: np.ndarray, residuals: dict[str, np.ndarray], coeffs: dict[str, np.ndarray]) -> dict:
        """{"converged": bool, "reasons": [...], the measured figures}."""
        out: dict = {"converged": False, "reasons": []}
        n = len(coeffs.get("Cl", ()))
        if n < self.window or len(iters) < self.window:
            out["reasons"].append(f"fewer than {self.window} iterations")
            return out
        last = {k: float(np.nanmax(v[-10:])) for k, v in residuals.items()}
        out["final_residuals"] = last
        high = {k: v for k, v in last.items() if not v < self.residual}
        if high:
            out["reasons"].append("residuals above %.0e: %s" % (self.residual, ", ".join(
                f"{k} {v:.2e}" for k, v in sorted(high.items()))))
        bands = {}
        for key, tol in (("Cl", self.cl_band), ("Cd", self.cd_band), ("CmPitch", self.cm_band)):
            w = coeffs[key][-self.window:]
            rel = float(np.ptp(w) / max(abs(w[-1]), self.floor))
            bands[key] = rel
            if not rel <= tol:
                out["reasons"].append(f"{key} varies by {rel:.1e} (relative) over the last {self.window} "
                                      f"iterations, above {tol:.0e}")
        out["coefficient_bands"] = bands
        out["converged"] = not out["reasons"]
        return out

    def describe(self) -> str:
        return (f"initial residuals of Ux, Uy, p, k, omega below {self.residual:.0e} over the last 10 iterations, "
                f"and over the last {self.window} iterations the total cl, cd, cm within {self.cl_band:.0e}, "
                f"{self.cd_band:.0e}, {self.cm_band:.0e} (peak to peak, relative to max(|value|, {self.floor}))")


CRITERION = Convergence()
MAX_ITER = {"coarse": 2500, "default": 3500, "fine": 5000}


def _key(section: Section, level: MeshLevel, max_iter: int, criterion: Convergence, start=None) -> str:
    fields = {"section": section.fingerprint(), "level": asdict(level), "max_iter": max_iter,
              "criterion": asdict(criterion), "setup": SETUP_VERSION}
    if start is not None:  # near stall the start can decide which flow the solver settles on
        fields["start"] = start
    payload = json.dumps(fields, sort_keys=True)
    return hashlib.sha256(payload.encode()).hexdigest()[:16]


def _design_text(section: Section) -> str:
    d = section.meta.get("design")
    if not d:
        return section.name
    return "design " + ", ".join(f"{k}={v:g}" for k, v in d.items())


class _Monitor:
    """Reads the solver log as it grows; touches STOP when the criterion holds."""

    def __init__(self, case: Path, log: Path, criterion: Convergence, check_every: int = 25):
        self.case, self.log, self.criterion, self.every = case, log, criterion, check_every
        self.last_checked = 0
        self.stopped = False

    def __call__(self) -> None:
        if self.stopped or not self.log.is_file():
            return
        coeffs = foam.read_coefficients(self.case, "coeffs_total")
        n = len(coeffs.get("Cl", ()))
        if n < self.criterion.window or n - self.last_checked < self.every:
            return
        self.last_checked = n
        iters, res = foam.read_residuals(self.log)
        if self.criterion.check(iters, res, coeffs)["converged"]:
            (self.case / "STOP").touch()
            self.stopped = True


def run_section(section: Section, mesh: str | MeshLevel = "default", out: Path | str = "cfd-out",
                cores: int = 1, max_iter: int | None = None, criterion: Convergence = CRITERION,
                plots: bool = True, progress=None, start_from: dict | None = None,
                rotate_deg: float = 0.0) -> dict:
    """Solve ``section`` on the mesh level ``mesh``; the result dict (see docs/cfd.md).

    ``start_from``: a converged result of a neighbouring section (the same elements turned by
    ``rotate_deg`` nose-up about the origin, as the angles of a polar sweep): the run starts
    from its flow (:mod:`.initial`) instead of the uniform stream, and the cache key says so.

    Raises :class:`MeshError` (gmsh or checkMesh refused the mesh), :class:`foam.CFDError`
    (OpenFOAM missing or failed) or :class:`NotConverged`.
    """
    why = foam.openfoam_available()
    if why:
        raise foam.CFDError(why)
    level = MESH_LEVELS[mesh] if isinstance(mesh, str) else mesh
    if level.name not in MESH_LEVELS and isinstance(mesh, str):
        raise ValueError(f"mesh {mesh!r}: use one of {', '.join(MESH_LEVELS)}")
    if cores < 1:
        raise ValueError(f"--cores {cores}: need at least 1")
    max_iter = max_iter or MAX_ITER.get(level.name, 4000)
    note = progress or (lambda msg: None)
    start = None
    if start_from is not None:
        if not start_from.get("converged"):
            raise ValueError(f"start_from: {start_from.get('case')} is not a converged run")
        start = {"case": Path(start_from["case"]).name, "rotate_deg": float(rotate_deg)}
    key = _key(section, level, max_iter, criterion, start)
    case = Path(out) / f"{section.name}-{level.name}-{key}"
    done = case / "result.json"
    if done.is_file():
        result = json.loads(done.read_text())
        result["cached"] = True
        note(f"cfd: reusing the finished run in {case}")
        if not result["converged"]:
            raise NotConverged(_not_converged_text(result, case, cached=True), result)
        return result
    if case.exists():
        shutil.rmtree(case)  # an interrupted run: start afresh
    case.mkdir(parents=True)
    t0 = time.perf_counter()

    note(f"cfd: meshing {section.name} ({level.name}) in {case}")
    info, check, setup = _mesh_and_check(section, level, case, max_iter)
    t_mesh = time.perf_counter() - t0
    started = None
    if start_from is not None:
        from .initial import map_initial

        started = map_initial(case, Path(start_from["case"]), rotate_deg)
        note(f"cfd: starting from the flow of {start_from['case']} turned by {rotate_deg:g} deg")

    note(f"cfd: simpleFoam on {check['cells']} cells, {cores} core(s), at most {max_iter} iterations")
    log = case / "log.simpleFoam"
    monitor = _Monitor(case, log, criterion)
    t1 = time.perf_counter()
    if cores > 1:
        foam.write_decompose(case, cores)
        foam.run_checked(["decomposePar", "-force"], case, "log.decomposePar")
        foam.run_checked(foam.parallel(["simpleFoam"], cores), case,
                         "log.simpleFoam", cores, poll=monitor)
    else:
        foam.run_checked(["simpleFoam"], case, "log.simpleFoam", poll=monitor)
    t_solve = time.perf_counter() - t1
    if cores > 1:
        foam.run_checked(["reconstructPar", "-latestTime"], case, "log.reconstructPar")
        for p in case.glob("processor*"):
            shutil.rmtree(p)
    foam.run_checked(["postProcess", "-func", "writeCellCentres", "-latestTime"], case, "log.writeCellCentres")

    iters, res = foam.read_residuals(log)
    total = foam.read_coefficients(case, "coeffs_total")
    verdict = criterion.check(iters, res, total)
    elements = {}
    for e in section.elements:
        c = foam.read_coefficients(case, f"coeffs_{e.name}")
        elements[e.name] = {"cl": float(c["Cl"][-1]), "cd": float(c["Cd"][-1]), "cm": float(c["CmPitch"][-1])}
    yplus = foam.read_yplus(case)
    result = {
        "section": section.name, "design": section.meta.get("design"), "mesh": level.name,
        "case": str(case), "cached": False, "converged": bool(verdict["converged"]),
        "criterion": criterion.describe(), "not_converged_because": verdict["reasons"],
        "cl": float(total["Cl"][-1]), "cd": float(total["Cd"][-1]), "cm": float(total["CmPitch"][-1]),
        "elements": elements,
        "iterations": int(iters[-1]) if len(iters) else 0, "max_iter": max_iter,
        "final_residuals": verdict.get("final_residuals", {k: float(v[-1]) for k, v in res.items()}),
        "coefficient_bands": verdict.get("coefficient_bands", {}),
        "y_plus": yplus, "cells": check["cells"], "check_mesh": check, "mesh_info": info,
        "reynolds": section.reynolds, "speed_m_s": section.speed, "nu_m2_s": section.nu,
        "c_ref_m": section.c_ref, "moment_point_m": list(section.moment_point),
        "ground_z_m": section.ground_z, "cores": cores, "started_from": started,
        "mesh_wall_s": t_mesh, "solve_wall_s": t_solve,
        "conventions": ("cl: lift along the section's lift direction (the wing: downforce), cd along the "
                        "free stream, cm about the moment point, positive nose-up in the lift frame; "
                        "all on the reference chord c_ref per unit span"),
    }
    if plots:
        from .plots import plot_case

        result["plots"] = plot_case(case, section)
    result["total_wall_s"] = time.perf_counter() - t0
    (case / "result.json").write_text(json.dumps(result, indent=1))
    if not result["converged"]:
        raise NotConverged(_not_converged_text(result, case), result)
    return result


def _mesh_and_check(section: Section, level: MeshLevel, case: Path, max_iter: int) -> tuple[dict, dict, dict]:
    """Mesh, convert and checkMesh; a mesh checkMesh refuses (a skewed face in a corner of the
    trailing edge or of the Gurney tab, where the boundary layers of two faces meet) is made again
    with the trailing-edge spacing of :data:`mesh.TE_RETRIES` in turn.  Raises :class:`MeshError`
    naming the design and every refusal when none passes."""
    refusals = []
    for factor in TE_RETRIES:
        lev = level if factor == 1.0 else replace(level, te=level.te * factor)
        try:
            info = mesh_section(section, lev, case / "mesh.msh")
        except MeshError as exc:
            raise MeshError(f"{exc} ({_design_text(section)}; case {case})") from None
        setup = foam.write_case(case, section, max_iter)
        foam.write_control(case, section, setup, info["span_m"], max_iter)
        if (case / "constant" / "polyMesh").exists():
            shutil.rmtree(case / "constant" / "polyMesh")
        foam.run_checked(["gmshToFoam", "mesh.msh"], case, "log.gmshToFoam")
        foam.set_patch_types(case, section)
        check = foam.check_mesh(case)
        if check["ok"]:
            info["te_spacing_factor"] = factor * info.get("te_spacing_factor", 1.0)
            info["check_mesh_refusals"] = refusals
            return info, check, setup
        refusals.append(f"te spacing x{factor:g}: "
                        f"{'; '.join(check['failed']) or foam.last_error(case / 'log.checkMesh')}")
    raise MeshError(f"checkMesh rejects the mesh of {_design_text(section)} ({level.name}) at every "
                    f"trailing-edge spacing tried: {' | '.join(refusals)} (case {case})")


def _not_converged_text(result: dict, case: Path, cached: bool = False) -> str:
    return (f"not converged after {result['iterations']} iterations ({'; '.join(result['not_converged_because'])}); "
            f"the case folder is {case}{' (a cached run: delete the folder to run it again)' if cached else ''}")


def run_design(theta, mesh: str = "default", out: Path | str = "cfd-out", cores: int = 1, **kw) -> dict:
    """:func:`run_section` of the design's root section over the moving ground."""
    return run_section(wing_section(theta), mesh, out, cores, **kw)


def run_polar(make_section, angles, mesh: str | MeshLevel = "default", out: Path | str = "cfd-out",
              cores: int = 1, progress=None, **kw) -> dict:
    """A polar sweep by continuation: ``make_section(alpha)`` at each of ``angles`` in increasing
    order, each run started from the last converged one (turned by the difference of the
    angles, :mod:`.initial`), the first from the uniform stream.  Returns {alpha: result}, with
    the :class:`NotConverged` (or the :class:`MeshError`, or :class:`foam.Diverged`) in place of
    each run that missed the criterion (or whose mesh was refused, or which diverged): never a
    result; the next angle starts from the last converged one."""
    out_runs: dict = {}
    prev, prev_a = None, None
    for a in sorted(float(x) for x in angles):
        try:
            r = run_section(make_section(a), mesh, out, cores, progress=progress, start_from=prev,
                            rotate_deg=0.0 if prev is None else a - prev_a, **kw)
        except (NotConverged, MeshError, foam.Diverged) as e:
            if progress:
                progress(f"cfd: {a:g} deg gave no result: {str(e).splitlines()[0][:200]}")
            out_runs[a] = e
            continue
        out_runs[a] = r
        prev, prev_a = r, a
    return out_runs
