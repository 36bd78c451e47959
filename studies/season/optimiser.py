"""The season optimiser: the weighted mean lap time minimised by projected trust-region Newton,
its history (one row per season evaluation) and its result.

The season objective is the weighted mean lap time

    T_season(theta) = sum_i w_i T_i*(theta),     w_i >= 0, sum_i w_i = 1,

where ``T_i*`` is the minimum lap time on track ``i`` (one
:class:`~winglap.ocp.solver.lap.LapOCP` per track).  Weights are normalised to
sum to 1 (:func:`~winglap.studies.season.inputs.parse_weights`), so the
objective is in seconds of one "average" lap and the optimiser's tolerances
(``gtol``, ``min_gain_s``) mean the same as for one track; scaling all weights
changes nothing.  Its gradient and Hessian are the weighted sums of the
per-track multiplier gradients ``dT_i*/dtheta`` and reduced Hessians
(:meth:`LapOCP.design_hessian`), and the loop is the one of
:func:`winglap.studies.optimise.lap_optimal_newton`,
:func:`winglap.studies.optimise.trust_region_newton`, which takes any
``evaluate(z) -> (value, grad_z, hess_z, token)``.

Every trial is warm-started from the *accepted* iterate's primal-dual
solution, never from the last (possibly rejected, far-away) trial: the lap NLP
is non-convex and a warm start from a far trial can end in another local
minimum.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Callable

import numpy as np

from winglap.studies.optimise import NewtonResult
from winglap.studies.optimise import trust_region_newton as _trust_region_newton
from winglap.studies.season.inputs import SeasonError

if TYPE_CHECKING:
    from winglap.studies.season.driver import Season


def trust_region_newton(evaluate: Callable, z0, **kw) -> NewtonResult:
    """:func:`winglap.studies.optimise.trust_region_newton`, raising :class:`SeasonError` at a failed start."""
    kw.setdefault("error", SeasonError)
    return _trust_region_newton(evaluate, z0, **kw)



@dataclass
class SeasonHistory:
    """One row per season evaluation (one OCP solve per track), written as it goes."""

    tracks: list = field(default_factory=list)
    weights: list = field(default_factory=list)
    design: list = field(default_factory=list)  # (n,) physical
    lap: list = field(default_factory=list)  # weighted mean lap time [s]
    gradient: list = field(default_factory=list)  # weighted dT/dtheta [s per unit]
    track_laps: list = field(default_factory=list)  # (n_tracks,)
    track_gradients: list = field(default_factory=list)  # (n_tracks, n)
    track_iterations: list = field(default_factory=list)  # Ipopt iterations per track
    track_solve_s: list = field(default_factory=list)  # per-track solve wall on the worker
    track_cpu_s: list = field(default_factory=list)  # per-track solve CPU time on the worker
    track_pid: list = field(default_factory=list)  # which worker process solved it
    accepted: list = field(default_factory=list)
    rho: list = field(default_factory=list)
    radius: list = field(default_factory=list)
    cla: list = field(default_factory=list)
    cda: list = field(default_factory=list)
    cop: list = field(default_factory=list)
    wall: list = field(default_factory=list)  # cumulative wall [s]

    def __len__(self) -> int:
        return len(self.lap)

    def to_json(self) -> dict:
        """Plain JSON (non-finite numbers, e.g. the lap of a failed trial, become null)."""
        return {k: (list(v) if k == "tracks" else _jsonable(v)) for k, v in self.__dict__.items()}


def _jsonable(x):
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (list, tuple)) or (isinstance(x, np.ndarray) and x.ndim):
        return [_jsonable(y) for y in x]
    v = float(x)
    return v if math.isfinite(v) else None


@dataclass
class SeasonResult:
    """The season optimum: its design, weighted and per-track laps [s], gradients, history and cost."""

    tracks: list  # names
    weights: np.ndarray  # normalised
    theta: np.ndarray  # season-optimal design
    lap: float  # weighted mean lap time at theta
    track_laps: dict  # name -> lap time at theta
    track_gradients: dict  # name -> dT/dtheta at theta
    history: SeasonHistory
    n_evals: int
    n_solves: int  # OCP solves (n_evals x tracks, plus cold retries)
    wall_s: float
    message: str
    backend: dict


def optimise_season(season: "Season", theta0=None, *, max_evals: int = 25, gtol: float = 1e-4,
                    radius: float = 0.5, min_gain_s: float = 1e-5, xtol: float = 1e-4,
                    on_eval: Callable | None = None) -> SeasonResult:
    """Minimise the weighted mean lap time [s] of ``season``'s tracks from ``theta0`` (default the
    baseline; physical units) by projected trust-region Newton (:func:`trust_region_newton`).

    The first evaluation is a cold start on every track; each trial then starts from the
    accepted iterate's solution.  ``on_eval(history)`` is called after every evaluation (a
    study writes its history file there).  Progress goes to stderr, one line per evaluation.
    """
    sp = season.space
    D = sp.high - sp.low
    if not isinstance(max_evals, int) or max_evals < 1:
        raise SeasonError(f"--max-evals must be a whole number >= 1, got {max_evals!r}")
    theta0 = sp.baseline if theta0 is None else sp.validate(theta0)
    hist = SeasonHistory(tracks=list(season.names), weights=season.weights.tolist())
    t0 = time.perf_counter()
    store: dict[int, tuple] = {}
    n_solves = 0
    first = [True]

    def evaluate(z):
        nonlocal n_solves
        theta = sp.denormalise(np.clip(z, 0.0, 1.0))
        evals, tag = season.evaluate(theta, reset=first[0])
        first[0] = False
        n_solves += sum(1 + e.cold_retry for e in evals)
        lap, g, H = season.combine(evals)
        store[tag] = (theta, evals, lap, g)
        failed = "; ".join(f"{e.track}: {e.error}" for e in evals if not e.ok)
        if failed and len(store) == 1:
            raise SeasonError(f"the season cannot start: the lap could not be solved at the starting "
                              f"design ({failed})")
        if failed:
            season.log(f"  trial rejected, the lap could not be solved ({failed})")
        return lap, g * D, H * np.outer(D, D), tag

    def accept(tag):
        season.accept(tag, store[tag][1])

    def record(info):
        theta, evals, lap, g = store[info["token"]]
        cla, cda, cop = season.model.evaluate(theta)
        hist.design.append(theta)
        hist.lap.append(lap)
        hist.gradient.append(g)
        hist.track_laps.append(np.array([e.lap for e in evals]))
        hist.track_gradients.append(np.array([e.grad for e in evals]))
        hist.track_iterations.append([e.iterations for e in evals])
        hist.track_solve_s.append([e.wall_s for e in evals])
        hist.track_cpu_s.append([e.cpu_s for e in evals])
        hist.track_pid.append([e.pid for e in evals])
        hist.accepted.append(bool(info["accepted"]))
        hist.rho.append(info["rho"])
        hist.radius.append(info["radius"])
        hist.cla.append(cla)
        hist.cda.append(cda)
        hist.cop.append(cop)
        hist.wall.append(time.perf_counter() - t0)
        for e in evals:  # accepted solutions are with season.accept(); the rest is not needed
            e.state = None
        gz = g * D
        what = "start" if len(hist) == 1 else ("accepted" if info["accepted"] else "rejected")
        season.log(f"  season eval {len(hist):3d}: weighted lap {lap:.5f} s  |dT/dz| "
                   f"{np.linalg.norm(gz) if np.all(np.isfinite(gz)) else float('nan'):.3e} s  "
                   f"proj max {info['pgrad_max']:.2e}  {what:8s} radius {info['radius']:.3f}  "
                   f"(tracks " + " ".join(f"{e.lap:.3f}" for e in evals)
                   + f"; slowest solve {max(e.wall_s for e in evals):.1f} s; {hist.wall[-1]:.1f} s elapsed)")
        if on_eval is not None:
            on_eval(hist)

    nr = trust_region_newton(evaluate, sp.normalise(theta0), accept=accept, max_evals=max_evals, gtol=gtol,
                             radius=radius, min_gain=min_gain_s, xtol=xtol, on_eval=record)
    season.flush_accept()  # the workers' accepted iterate is now the season optimum
    theta, evals, lap, g = store[nr.token]
    season.log(f"  season optimum: weighted lap {lap:.5f} s after {nr.n_evals} evaluations ({nr.message})")
    return SeasonResult(
        tracks=list(season.names), weights=season.weights.copy(), theta=theta, lap=lap,
        track_laps={e.track: e.lap for e in evals}, track_gradients={e.track: e.grad for e in evals},
        history=hist, n_evals=nr.n_evals, n_solves=n_solves, wall_s=time.perf_counter() - t0,
        message=nr.message, backend=season.backend.describe())
