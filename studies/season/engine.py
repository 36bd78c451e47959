"""Season-wide wing design: one wing for several tracks (weighted lap times).

The season objective is the weighted mean lap time

    T_season(theta) = sum_i w_i T_i*(theta),     w_i >= 0, sum_i w_i = 1,

where ``T_i*`` is the minimum lap time on track ``i`` (one :class:`~ocp.solve.LapOCP`
per track).  Weights are normalised to sum to 1 (:func:`parse_weights`), so the
objective is in seconds of one "average" lap and the optimiser's tolerances
(``gtol``, ``min_gain_s``) mean the same as for one track; scaling all weights
changes nothing.  Its gradient and Hessian are the weighted sums of the
per-track multiplier gradients ``dT_i*/dtheta`` and reduced Hessians
(:meth:`LapOCP.design_hessian`), and the optimiser is the projected
trust-region Newton method of :func:`ocp.optimise.lap_optimal_newton`: the
same loop, :func:`ocp.optimise.trust_region_newton`, which takes any
``evaluate(z) -> (value, grad_z, hess_z, token)``.

Per-track solves run in parallel.  Every trial is warm-started from the
*accepted* iterate's primal-dual solution, never from the last (possibly
rejected, far-away) trial: the lap NLP is non-convex and a warm start from a
far trial can end in another local minimum.  A :class:`TrackEvaluator` holds
a track's OCP on a process and lives for the whole run (the OCP is built once
per process).  Two placements:

* ``"pinned"``: each track stays on one worker (longest-processing-time first
  on the node count); its accepted solution stays there too and only
  designs, laps, gradients and Hessians travel;
* ``"dynamic"``: one queue, longest track first (by its previous solve time),
  each to the first free worker; the accepted solutions (a few hundred kB per
  track at ds = 2 m) are kept here and travel with the calls, and a worker
  builds a track's OCP the first time it gets it.  This balances better when
  one track's solve time jumps (measured: see benchmarks/bench_season.py).

Back ends:

* ``"serial"``: the evaluators in this process, one track after the other;
* ``"processes"`` (default; dynamic by default): local worker processes
  (``spawn``), :class:`~concurrent.futures.ProcessPoolExecutor` (pinned: one
  single-process executor per worker);
* ``"dask"`` (pinned by default): a dask.distributed cluster (``scheduler=``
  address or a ``Client``); pinned tasks go to ``workers=[addr]`` with
  ``pure=False``, the evaluators live in a module-level registry of the
  worker process.

A solve depends only on the design and its starting point (checked: a fresh
OCP and a much-used one give the same bits), and every evaluation runs with
single-threaded BLAS (:func:`blas_threads`), so all back ends and placements
take the same solves in the same order and give the same numbers (the tests
check serial against local processes, both placements, and a dask
LocalCluster).  Worker processes started here have single-threaded numerics
(``OMP_NUM_THREADS=1`` and friends, :data:`THREAD_ENV`); dask's nanny sets the
same variables for its workers by default.
"""
from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import sys
import time
import uuid
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from winglap.aero import DEFAULT_LAP_MODEL, AeroModel, get_model

from winglap.studies.optimise import NewtonResult, lap_optimal_newton, projected_gradient  # noqa: F401 (re-exported)
from winglap.studies.optimise import trust_region_newton as _trust_region_newton
from winglap.ocp.solver.blas import blas_threads
from winglap.ocp.solver.lap import IpoptSettings, LapOCP, SolveError

#: environment of the worker processes: one thread per numerical library
THREAD_ENV = {
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "VECLIB_MAXIMUM_THREADS": "1",
    "NUMEXPR_NUM_THREADS": "1",
}

BACKENDS = ("serial", "processes", "dask")


class SeasonError(ValueError):
    """A season input that cannot be used, or a season run that cannot go on (says which and why)."""


# -- inputs -------------------------------------------------------------------
def parse_tracks(tracks: str | Sequence[str]) -> list[str]:
    """``"T1,T2"`` or a sequence -> list of track specs (non-empty, no duplicates)."""
    items = tracks.split(",") if isinstance(tracks, str) else list(tracks)
    specs = [str(t).strip() for t in items]
    if not specs or any(not s for s in specs):
        raise SeasonError(f"--tracks needs a comma-separated list of track names or CSV paths, got {tracks!r}")
    seen = set()
    for s in specs:
        if s.lower() in seen:
            raise SeasonError(f"track {s!r} is given twice in --tracks (give it once, with a larger weight)")
        seen.add(s.lower())
    return specs


def parse_weights(weights: str | Sequence[float] | None, n_tracks: int) -> np.ndarray:
    """``"w1,w2,..."``, a sequence or None (equal weights) -> weights normalised to sum 1.

    Each weight must be a finite number >= 0 and at least one > 0; there must
    be one per track.  Only the ratios matter (see the module docstring).
    """
    if weights is None or (isinstance(weights, str) and not weights.strip()):
        return np.full(n_tracks, 1.0 / n_tracks)
    if isinstance(weights, str):
        items = [w.strip() for w in weights.split(",")]
        vals = []
        for i, w in enumerate(items):
            try:
                vals.append(float(w))
            except ValueError:
                raise SeasonError(f"--weights: entry {i + 1} ({w!r}) is not a number") from None
    else:
        vals = [float(w) for w in weights]
    w = np.asarray(vals, float)
    if w.size != n_tracks:
        raise SeasonError(f"--weights has {w.size} entries but --tracks has {n_tracks} tracks; "
                          "give one weight per track")
    for i, v in enumerate(w):
        if not math.isfinite(v):
            raise SeasonError(f"--weights: entry {i + 1} is {v}; weights must be finite")
        if v < 0:
            raise SeasonError(f"--weights: entry {i + 1} is {v:g}; weights must be >= 0")
    if w.sum() <= 0:
        raise SeasonError("--weights are all zero; at least one track needs a positive weight")
    return w / w.sum()


def load_tracks(specs: Sequence[str]):
    """Load every track here (so a bad name fails before any worker starts), naming the bad one."""
    from winglap.tracks import TrackError, load_track

    out = []
    for s in specs:
        try:
            out.append(load_track(s))
        except TrackError as exc:
            raise SeasonError(f"track {s!r}: {exc}") from None
    names = [t.name for t in out]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise SeasonError(f"tracks {sorted(dup)} appear twice in the season")
    return out


# -- one track on one process ---------------------------------------------------
@dataclass
class TrackEval:
    """One OCP solve of one track, as shipped back from a worker (no traces)."""

    track: str
    tag: int
    ok: bool
    lap: float
    grad: np.ndarray  # dT*/dtheta [s per unit]
    hess: np.ndarray | None  # d2T*/dtheta2 [s per unit^2]
    objective: float = float("nan")
    iterations: int = 0
    status: str = ""
    warm: bool = False  # started from the accepted iterate's solution
    cold_retry: bool = False  # the warm start failed and a cold start was used
    wall_s: float = 0.0  # solve + gradient + Hessian on the worker
    cpu_s: float = 0.0  # CPU time of the same (the worker process's, so robust to other load)
    error: str = ""
    pid: int = 0
    state: object = field(default=None, repr=False)  # the solution (Warm), when the master keeps it


@dataclass
class TrackJob:
    """What a worker needs to build a track's evaluator (the track itself, not its name)."""

    track: object  # tracks.Track
    ds: float
    model: str | AeroModel
    car: object = None
    ipopt: object = None


class TrackEvaluator:
    """One track's OCP on one process, with the accepted iterate's warm start.

    Pinned placement: ``evaluate(theta, tag, accept=...)`` first makes trial
    ``accept`` the accepted iterate (if given), then solves at ``theta``
    warm-started from the accepted iterate's solution (cold when there is
    none, or when the warm start fails), and keeps the new solution as trial
    ``tag``.  Dynamic placement: ``evaluate_from(theta, tag, warm)`` starts from
    the solution it is given and returns the new one.
    """

    def __init__(self, job: TrackJob):
        t0 = time.perf_counter()
        self.job = job
        # the season spreads its tracks over the cores: unless asked to, a track's cold solves do
        # not race their guesses on a second core (ocp.race), nor evaluate on more than one thread
        ipopt = job.ipopt or IpoptSettings()
        ipopt = dataclasses.replace(ipopt, race=False if ipopt.race is None else ipopt.race,
                                    threads=1 if ipopt.threads is None else ipopt.threads)
        self.ocp = LapOCP(job.track, job.ds, job.model, job.car, ipopt=ipopt)
        self.name = job.track.name
        self.accepted = None  # Warm of the accepted iterate
        self.trials: dict[int, object] = {}
        self.build_s = time.perf_counter() - t0

    def info(self) -> dict:
        return {"track": self.name, "pid": os.getpid(), "build_s": self.build_s, "n_nodes": self.ocp.tr.N,
                "threads": {k: os.environ.get(k) for k in THREAD_ENV}}

    def reset(self) -> None:
        self.accepted, self.trials = None, {}

    def accept(self, tag: int) -> None:
        if tag not in self.trials:
            raise SeasonError(f"track {self.name}: trial {tag} to accept is not on this worker "
                              f"(pid {os.getpid()}; was the worker restarted?)")
        self.accepted = self.trials.pop(tag)
        self.trials.clear()

    def _solve(self, theta, warm):
        """Solve warm from ``warm`` (or cold); a failed warm start is retried cold, as the
        single-track outer loop does.  Returns (LapResult | None, cold_retry, error)."""
        try:
            return (self.ocp.solve(theta, warm=warm) if warm is not None else self.ocp.solve(theta)), False, ""
        except SolveError as exc:
            if warm is None:
                return None, False, str(exc)
        try:
            return self.ocp.solve(theta), True, ""
        except SolveError as exc:
            return None, True, str(exc)

    def evaluate(self, theta, tag: int, accept: int | None = None, hessian: bool = True,
                 keep: bool = True) -> TrackEval:
        """Pinned placement: the accepted iterate lives here (see the class docstring)."""
        if accept is not None:
            self.accept(accept)
        self.trials.clear()  # rejected trials are never needed again
        ev, sol = self._evaluate(theta, tag, self.accepted, hessian)
        if keep and sol is not None:
            self.trials[tag] = sol
        return ev

    def evaluate_from(self, theta, tag: int, warm, hessian: bool = True) -> TrackEval:
        """Dynamic placement: start from ``warm`` (the accepted iterate's solution, kept by the
        caller; None = cold) and ship the new solution back in ``TrackEval.state``."""
        ev, sol = self._evaluate(theta, tag, warm, hessian)
        ev.state = sol
        return ev

    def _evaluate(self, theta, tag, warm, hessian):
        t0, c0 = time.perf_counter(), time.process_time()
        theta = np.asarray(theta, float)
        res, retry, err = self._solve(theta, warm)
        if res is None:
            n = len(theta)
            return TrackEval(self.name, tag, False, float("inf"), np.full(n, np.nan), None, cold_retry=retry,
                             wall_s=time.perf_counter() - t0, cpu_s=time.process_time() - c0, error=err,
                             pid=os.getpid()), None
        sol = self.ocp.last_solution
        H = self.ocp.design_hessian() if hessian else None
        return TrackEval(self.name, tag, True, res.lap_time, np.asarray(res.dT_dtheta, float).copy(), H,
                         objective=res.objective, iterations=res.iterations, status=res.status,
                         warm=warm is not None and not retry, cold_retry=retry,
                         wall_s=time.perf_counter() - t0, cpu_s=time.process_time() - c0,
                         pid=os.getpid()), sol

    def laps_at(self, thetas) -> list[TrackEval]:
        """Laps at each design, each warm-started from the accepted iterate; the state is unchanged."""
        return [self._evaluate(th, -1 - k, self.accepted, False)[0] for k, th in enumerate(thetas)]

    def laps_from(self, thetas, warm) -> list[TrackEval]:
        """Laps at each design, each warm-started from ``warm``."""
        return [self._evaluate(th, -1 - k, warm, False)[0] for k, th in enumerate(thetas)]

    def single_optimum(self, theta0=None, max_solves: int = 25, gtol: float = 1e-4, radius: float = 0.5,
                       min_gain_s: float = 1e-5) -> dict:
        """This track alone: :func:`lap_optimal_newton` from ``theta0`` on this evaluator's OCP."""
        t0 = time.perf_counter()
        r = lap_optimal_newton(self.ocp, theta0, max_solves=max_solves, gtol=gtol, radius=radius,
                               min_gain_s=min_gain_s, progress=False)
        return {"track": self.name, "theta": np.asarray(r.theta, float), "lap": float(r.lap),
                "n_solves": int(r.n_solves), "message": r.message, "wall_s": time.perf_counter() - t0,
                "lap_history": np.asarray(r.history.lap, float), "pid": os.getpid()}


# Evaluators of the process, by (session, track index): a worker process keeps its tracks'
# evaluators here between calls (serial runs use the same registry in this process).
_REGISTRY: dict[tuple[str, int], TrackEvaluator] = {}


def _run(session: str, index: int, method: str, args: tuple = (), kwargs: dict | None = None,
         job: TrackJob | None = None, fresh: bool = False):
    """The one entry point of every worker call: look up (or, from ``job``, build) the track's
    evaluator in this process and call ``method`` on it, with single-threaded BLAS."""
    key = (session, index)
    if job is not None and (fresh or key not in _REGISTRY):
        with blas_threads(1):
            _REGISTRY[key] = TrackEvaluator(job)
    ev = _REGISTRY.get(key)
    if method == "drop":
        _REGISTRY.pop(key, None)
        return None
    if ev is None:
        raise SeasonError(f"track #{index} of season {session[:8]} has no evaluator on this worker "
                          f"(pid {os.getpid()}; was the worker restarted?)")
    with blas_threads(1):
        return getattr(ev, method)(*args, **(kwargs or {}))


def _drop_session(session: str) -> int:
    """Free every evaluator of ``session`` in this process (dynamic placement: any process may hold any)."""
    keys = [k for k in _REGISTRY if k[0] == session]
    for k in keys:
        del _REGISTRY[k]
    return len(keys)


def _worker_init() -> None:
    for k, v in THREAD_ENV.items():  # for anything that reads them late; the spawn already had them
        os.environ.setdefault(k, v)


def _worker_pid(hold_s: float = 0.0) -> int:
    time.sleep(hold_s)  # a short hold makes every process of a pool take one of the start-up pings
    return os.getpid()


@contextlib.contextmanager
def single_thread_env():
    """Set :data:`THREAD_ENV` in ``os.environ`` while worker processes are started (they inherit it)."""
    old = {k: os.environ.get(k) for k in THREAD_ENV}
    os.environ.update(THREAD_ENV)
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def assign_tracks(costs: Sequence[float], n_workers: int) -> list[int]:
    """Worker index per track: longest-processing-time first (biggest track to the least loaded worker)."""
    load = [0.0] * n_workers
    out = [0] * len(costs)
    for i in sorted(range(len(costs)), key=lambda i: (-costs[i], i)):
        w = min(range(n_workers), key=lambda k: (load[k], k))
        out[i] = w
        load[w] += costs[i]
    return out


# -- back ends ------------------------------------------------------------------
PLACEMENTS = ("pinned", "dynamic")


class _Backend:
    """Runs one call per track and returns the results in track order.

    ``placement="pinned"``: every track lives on one worker for the whole run
    (its OCP and its accepted iterate's solution stay there).  ``"dynamic"``:
    any worker runs any track, longest first from one queue (a worker that
    finishes early takes the next track); the caller keeps the accepted
    solutions and ships them with each call, and a worker builds a track's OCP
    the first time it runs it.  Both give the same numbers: a solve depends on
    the design and the starting point only, not on which OCP object runs it.
    """

    name = "?"
    placement = "pinned"

    def __init__(self, jobs: Sequence[TrackJob]):
        self.jobs = list(jobs)
        self.session = uuid.uuid4().hex
        self.assignment = [0] * len(self.jobs)
        self.workers: list[str] = ["local"]

    @property
    def stateless(self) -> bool:
        return self.placement == "dynamic"

    def start(self) -> list[dict]:
        return self.map("info", jobs=True, fresh=True)

    def map(self, method: str, args: Sequence[tuple] | None = None, kwargs: Sequence[dict] | None = None,
            jobs: bool = False, fresh: bool = False, cost: Sequence[float] | None = None) -> list:
        """``method(*args[i], **kwargs[i])`` on every track's evaluator; ``jobs`` ships the track jobs
        (build if missing, or anew with ``fresh``); ``cost`` orders a dynamic queue, biggest first."""
        n = len(self.jobs)
        args = list(args) if args is not None else [()] * n
        kwargs = list(kwargs) if kwargs is not None else [{}] * n
        order = sorted(range(n), key=lambda i: (-cost[i], i)) if cost is not None else list(range(n))
        return self._map(method, args, kwargs, jobs or self.stateless, fresh, order)

    def _map(self, method, args, kwargs, jobs, fresh, order):  # pragma: no cover - abstract
        raise NotImplementedError

    def describe(self) -> dict:
        d = {"backend": self.name, "placement": self.placement, "workers": self.workers}
        if self.placement == "pinned":
            d["assignment"] = {j.track.name: self.workers[w] for j, w in zip(self.jobs, self.assignment)}
        return d

    def close(self) -> None:
        pass


class SerialBackend(_Backend):
    name = "serial"

    def __init__(self, jobs, placement: str = "pinned"):
        super().__init__(jobs)
        self.placement = placement

    def _map(self, method, args, kwargs, jobs, fresh, order):
        return [_run(self.session, i, method, args[i], kwargs[i], self.jobs[i] if jobs else None, fresh)
                for i in range(len(self.jobs))]

    def close(self) -> None:
        _drop_session(self.session)


class ProcessBackend(_Backend):
    """Local worker processes (``spawn``; single-threaded numerics, :data:`THREAD_ENV`).

    Pinned: one single-process executor per worker, each track submitted to its own.
    Dynamic: one executor of ``n`` processes fed longest-first.
    """

    name = "processes"

    def __init__(self, jobs, n_workers: int | None = None, placement: str = "dynamic",
                 mp_context: str = "spawn"):
        super().__init__(jobs)
        import multiprocessing as mp

        self.placement = placement
        n = max(1, min(n_workers or os.cpu_count() or 1, len(self.jobs)))
        self.assignment = assign_tracks([j.track.length / j.ds for j in self.jobs], n)
        ctx = mp.get_context(mp_context)
        self.pools: list[ProcessPoolExecutor] = []
        with single_thread_env():  # the workers inherit the environment when they are spawned
            if placement == "pinned":
                self.pools = [ProcessPoolExecutor(1, mp_context=ctx, initializer=_worker_init) for _ in range(n)]
                pids = [f.result() for f in [p.submit(_worker_pid) for p in self.pools]]  # start them now
            else:
                self.pools = [ProcessPoolExecutor(n, mp_context=ctx, initializer=_worker_init)]
                futs = [self.pools[0].submit(_worker_pid, 0.2) for _ in range(n)]
                pids = sorted({f.result() for f in futs})
        self.workers = [f"pid {p}" for p in pids]

    def _map(self, method, args, kwargs, jobs, fresh, order):
        futs = {}
        for i in order:
            pool = self.pools[self.assignment[i]] if self.placement == "pinned" else self.pools[0]
            futs[i] = pool.submit(_run, self.session, i, method, args[i], kwargs[i],
                                  self.jobs[i] if jobs else None, fresh)
        return [futs[i].result() for i in range(len(self.jobs))]

    def close(self) -> None:
        for p in self.pools:
            p.shutdown(wait=True, cancel_futures=True)
        self.pools = []


class DaskBackend(_Backend):
    """A dask.distributed cluster.  Pinned (default): each track on one worker (``workers=[addr]``,
    ``pure=False``), its evaluator in the worker process's registry.  Dynamic: the scheduler places
    the tasks; the track jobs are scattered to every worker once."""

    name = "dask"

    def __init__(self, jobs, scheduler, timeout: float = 30.0, placement: str = "pinned"):
        super().__init__(jobs)
        self.placement = placement
        try:
            from distributed import Client
        except ImportError:
            raise SeasonError("--scheduler needs dask.distributed; install the 'dist' extra "
                              "(pip install 'winglap[dist]')") from None
        if isinstance(scheduler, Client):
            self.client, self._own = scheduler, False
        else:
            try:
                self.client, self._own = Client(scheduler, timeout=timeout), True
            except (OSError, ValueError) as exc:
                raise SeasonError(f"cannot connect to the dask scheduler at {scheduler!r}: "
                                  f"{' '.join(str(exc).split())}") from None
        try:
            self.client.wait_for_workers(1, timeout=timeout)
        except (OSError, TimeoutError) as exc:
            raise SeasonError(f"the dask scheduler {self.client.scheduler.address} has no workers "
                              f"({exc})") from None
        self.workers = sorted(self.client.scheduler_info(n_workers=-1)["workers"])
        n = min(len(self.workers), len(self.jobs))
        self.assignment = assign_tracks([j.track.length / j.ds for j in self.jobs], n)
        self._job_refs = (self.client.scatter(self.jobs, broadcast=True, hash=False)
                          if placement == "dynamic" else self.jobs)

    def _map(self, method, args, kwargs, jobs, fresh, order):
        futs = {}
        for i in order:
            where = (dict(workers=[self.workers[self.assignment[i]]], allow_other_workers=False)
                     if self.placement == "pinned" else {})
            futs[i] = self.client.submit(_run, self.session, i, method, args[i], kwargs[i],
                                         self._job_refs[i] if jobs else None, fresh, pure=False,
                                         key=f"season-{method}-{i}-{uuid.uuid4().hex[:12]}", **where)
        return self.client.gather([futs[i] for i in range(len(self.jobs))])

    def close(self) -> None:
        try:
            self.client.run(_drop_session, self.session)
        except Exception:  # noqa: BLE001 - best effort: the evaluators go with the workers anyway
            pass
        if self._own:
            self.client.close()


def make_backend(jobs, backend: str | None = None, *, scheduler=None, n_workers: int | None = None,
                 placement: str | None = None) -> _Backend:
    """``backend`` None picks "dask" when a scheduler is given, else "processes".  ``placement``
    None is "dynamic" for local processes (measured faster: see benchmarks/bench_season.py) and
    "pinned" for dask and serial runs."""
    if backend is None:
        backend = "dask" if scheduler is not None else "processes"
    if backend not in BACKENDS:
        raise SeasonError(f"unknown back end {backend!r}; choose one of {', '.join(BACKENDS)}")
    if placement is not None and placement not in PLACEMENTS:
        raise SeasonError(f"unknown placement {placement!r}; choose one of {', '.join(PLACEMENTS)}")
    if backend == "dask":
        if scheduler is None:
            raise SeasonError("the dask back end needs a scheduler address (--scheduler ADDR) or a Client")
        return DaskBackend(jobs, scheduler, placement=placement or "pinned")
    if scheduler is not None:
        raise SeasonError(f"a scheduler was given but the back end is {backend!r}")
    if backend == "processes":
        return ProcessBackend(jobs, n_workers, placement=placement or "dynamic")
    return SerialBackend(jobs, placement=placement or "pinned")


def trust_region_newton(evaluate: Callable, z0, **kw) -> NewtonResult:
    """:func:`ocp.optimise.trust_region_newton`, raising :class:`SeasonError` at a failed start."""
    kw.setdefault("error", SeasonError)
    return _trust_region_newton(evaluate, z0, **kw)


# -- the season -----------------------------------------------------------------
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


class Season:
    """The tracks of a season, their weights, and the worker processes that hold their OCPs.

    ::

        with Season(["synthetic-3100", "synthetic-power"], [2, 1], ds=4.0) as s:
            res = s.optimise()                       # the season-optimal wing
            single = s.single_track_optima()         # each track alone
            laps = s.laps_at([res.theta] + [o["theta"] for o in single])

    ``backend``: "serial", "processes" (default) or "dask" (default when
    ``scheduler`` is given: an address or a ``distributed.Client``);
    ``n_workers`` caps the local processes (default: CPU count, at most one
    per track); ``placement``: "pinned" or "dynamic" (see :class:`_Backend`;
    default dynamic for local processes, pinned otherwise).
    """

    def __init__(self, tracks, weights=None, *, ds: float = 2.0, model: str | AeroModel = DEFAULT_LAP_MODEL,
                 backend: str | None = None, scheduler=None, n_workers: int | None = None,
                 placement: str | None = None, car=None, ipopt=None, progress: bool = True):
        specs = parse_tracks(tracks) if isinstance(tracks, str) or all(isinstance(t, str) for t in tracks) else None
        self.track_objs = load_tracks(specs) if specs is not None else list(tracks)
        self.names = [t.name for t in self.track_objs]
        if not self.names or len(set(self.names)) < len(self.names):
            raise SeasonError(f"a season needs distinct tracks, got {self.names}")
        self.weights = parse_weights(weights, len(self.track_objs))
        if not (isinstance(ds, (int, float)) and math.isfinite(ds) and ds > 0):
            raise SeasonError(f"--ds must be a positive grid step in metres, got {ds!r}")
        self.ds = float(ds)
        if n_workers is not None and (not isinstance(n_workers, int) or n_workers < 1):
            raise SeasonError(f"--workers must be a whole number >= 1, got {n_workers!r}")
        self.model = get_model(model)
        self.space = self.model.space
        self.progress = progress
        self.jobs = [TrackJob(t, self.ds, self.model, car, ipopt) for t in self.track_objs]
        t0 = time.perf_counter()
        self.backend = make_backend(self.jobs, backend, scheduler=scheduler, n_workers=n_workers,
                                    placement=placement)
        try:
            self.worker_info = self.backend.start()
        except BaseException:
            self.backend.close()
            raise
        self.start_s = time.perf_counter() - t0
        self._tag = 0
        self._pending = None  # pinned: tag accepted by the optimiser, not yet told to the workers
        self._states = [None] * len(self.jobs)  # dynamic: the accepted iterate's solution per track
        self._cost = [j.track.length / j.ds for j in self.jobs]  # dynamic queue order: last solve time
        desc = self.backend.describe()
        self._log(f"season: {len(self.names)} tracks on {desc['backend']} "
                  f"({len(desc['workers'])} worker(s), {desc['placement']}), ds {self.ds} m, "
                  f"aero {self.model.name}, started in {self.start_s:.1f} s; weights "
                  + ", ".join(f"{n} {w:.3f}" for n, w in zip(self.names, self.weights)))
        for n, w in desc.get("assignment", {}).items():
            self._log(f"  {n} -> {w}")

    def _log(self, msg: str) -> None:
        if self.progress:
            print(msg, file=sys.stderr, flush=True)

    def __enter__(self) -> "Season":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        if self.backend is not None:
            self.backend.close()
            self.backend = None

    # -- evaluations ----------------------------------------------------------
    def evaluate(self, theta, *, reset: bool = False) -> tuple[list[TrackEval], int]:
        """Solve every track at ``theta`` warm-started from the accepted iterate (cold after
        ``reset``); returns (evals in track order, tag)."""
        self._tag += 1
        tag, acc, self._pending = self._tag, self._pending, None
        th = self.space.validate(theta)
        n = len(self.jobs)
        if self.backend.stateless:
            if reset:
                self._states = [None] * n
            evals = self.backend.map("evaluate_from", [(th, tag, self._states[i]) for i in range(n)],
                                     cost=self._cost)
        else:
            if reset:
                self.backend.map("reset")
                acc = None
            evals = self.backend.map("evaluate", [(th, tag, acc)] * n)
        self._cost = [e.wall_s for e in evals]
        return evals, tag

    def accept(self, tag: int, evals: Sequence[TrackEval]) -> None:
        """Make evaluation ``tag`` the accepted iterate: the next trials start from its solutions."""
        if self.backend.stateless:
            self._states = [e.state for e in evals]
        else:
            self._pending = tag  # told to the workers with the next call

    def _flush_accept(self) -> None:
        if self._pending is not None:
            self.backend.map("accept", [(self._pending,)] * len(self.jobs))
            self._pending = None

    def combine(self, evals: Sequence[TrackEval]) -> tuple[float, np.ndarray, np.ndarray]:
        """Weighted lap, gradient and Hessian in physical units (inf/NaN if a track failed)."""
        if not all(e.ok for e in evals):
            n = len(self.space)
            return float("inf"), np.full(n, np.nan), np.full((n, n), np.nan)
        w = self.weights
        lap = float(sum(wi * e.lap for wi, e in zip(w, evals)))
        g = sum(wi * e.grad for wi, e in zip(w, evals))
        H = sum(wi * e.hess for wi, e in zip(w, evals))
        return lap, g, H

    def optimise(self, theta0=None, *, max_evals: int = 25, gtol: float = 1e-4, radius: float = 0.5,
                 min_gain_s: float = 1e-5, xtol: float = 1e-4, on_eval: Callable | None = None) -> SeasonResult:
        """Minimise the weighted mean lap time (projected trust-region Newton, :func:`trust_region_newton`).

        The first evaluation is a cold start on every track; each trial then starts from the
        accepted iterate's solution.  ``on_eval(history)`` is called after every evaluation (a
        study writes its history file there).  Progress goes to stderr, one line per evaluation.
        """
        sp = self.space
        D = sp.high - sp.low
        if not isinstance(max_evals, int) or max_evals < 1:
            raise SeasonError(f"--max-evals must be a whole number >= 1, got {max_evals!r}")
        theta0 = sp.baseline if theta0 is None else sp.validate(theta0)
        hist = SeasonHistory(tracks=list(self.names), weights=self.weights.tolist())
        t0 = time.perf_counter()
        store: dict[int, tuple] = {}
        n_solves = 0
        first = [True]

        def evaluate(z):
            nonlocal n_solves
            theta = sp.denormalise(np.clip(z, 0.0, 1.0))
            evals, tag = self.evaluate(theta, reset=first[0])
            first[0] = False
            n_solves += sum(1 + e.cold_retry for e in evals)
            lap, g, H = self.combine(evals)
            store[tag] = (theta, evals, lap, g)
            failed = "; ".join(f"{e.track}: {e.error}" for e in evals if not e.ok)
            if failed and len(store) == 1:
                raise SeasonError(f"the season cannot start: the lap could not be solved at the starting "
                                  f"design ({failed})")
            if failed:
                self._log(f"  trial rejected, the lap could not be solved ({failed})")
            return lap, g * D, H * np.outer(D, D), tag

        def accept(tag):
            self.accept(tag, store[tag][1])

        def record(info):
            theta, evals, lap, g = store[info["token"]]
            cla, cda, cop = self.model.evaluate(theta)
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
            for e in evals:  # accepted solutions are with self.accept(); the rest is not needed
                e.state = None
            gz = g * D
            what = "start" if len(hist) == 1 else ("accepted" if info["accepted"] else "rejected")
            self._log(f"  season eval {len(hist):3d}: weighted lap {lap:.5f} s  |dT/dz| "
                      f"{np.linalg.norm(gz) if np.all(np.isfinite(gz)) else float('nan'):.3e} s  "
                      f"proj max {info['pgrad_max']:.2e}  {what:8s} radius {info['radius']:.3f}  "
                      f"(tracks " + " ".join(f"{e.lap:.3f}" for e in evals)
                      + f"; slowest solve {max(e.wall_s for e in evals):.1f} s; {hist.wall[-1]:.1f} s elapsed)")
            if on_eval is not None:
                on_eval(hist)

        nr = trust_region_newton(evaluate, sp.normalise(theta0), accept=accept, max_evals=max_evals, gtol=gtol,
                                 radius=radius, min_gain=min_gain_s, xtol=xtol, on_eval=record)
        self._flush_accept()  # the workers' accepted iterate is now the season optimum
        theta, evals, lap, g = store[nr.token]
        self._log(f"  season optimum: weighted lap {lap:.5f} s after {nr.n_evals} evaluations ({nr.message})")
        return SeasonResult(
            tracks=list(self.names), weights=self.weights.copy(), theta=theta, lap=lap,
            track_laps={e.track: e.lap for e in evals}, track_gradients={e.track: e.grad for e in evals},
            history=hist, n_evals=nr.n_evals, n_solves=n_solves, wall_s=time.perf_counter() - t0,
            message=nr.message, backend=self.backend.describe())

    def single_track_optima(self, theta0=None, *, max_solves: int = 25, gtol: float = 1e-4) -> list[dict]:
        """Each track alone (:func:`lap_optimal_newton` on its worker, in parallel); dicts in track order
        with ``theta``, ``lap``, ``n_solves``, ``message``, ``wall_s``, ``lap_history``.

        Runs on the tracks' own OCPs but does not touch the season's accepted iterates."""
        self._flush_accept()
        th = None if theta0 is None else self.space.validate(theta0)
        t0 = time.perf_counter()
        out = self.backend.map("single_optimum", [(th, max_solves, gtol)] * len(self.jobs), cost=self._cost)
        for o in out:
            self._log(f"  {o['track']} alone: lap {o['lap']:.5f} s after {o['n_solves']} solves "
                      f"({o['message']}; {o['wall_s']:.1f} s)")
        self._log(f"  single-track optima: {time.perf_counter() - t0:.1f} s wall")
        return out

    def laps_at(self, designs: Sequence) -> np.ndarray:
        """Lap time of every track at every design, (n_designs, n_tracks), each solve warm-started from
        the track's accepted iterate (after :meth:`optimise`: the season optimum) or cold before."""
        self._flush_accept()
        thetas = [self.space.validate(d) for d in designs]
        n = len(self.jobs)
        if self.backend.stateless:
            per_track = self.backend.map("laps_from", [(thetas, self._states[i]) for i in range(n)],
                                         cost=self._cost)
        else:
            per_track = self.backend.map("laps_at", [(thetas,)] * n)
        return np.array([[ev[k].lap for ev in per_track] for k in range(len(thetas))], float)


def season_optimum(tracks, weights=None, *, ds: float = 2.0, model: str | AeroModel = DEFAULT_LAP_MODEL,
                   theta0=None, backend: str | None = None, scheduler=None, n_workers: int | None = None,
                   placement: str | None = None, max_evals: int = 25, gtol: float = 1e-4,
                   on_eval: Callable | None = None, progress: bool = True) -> SeasonResult:
    """The season-optimal wing in one call (starts and stops the workers); see :class:`Season`."""
    with Season(tracks, weights, ds=ds, model=model, backend=backend, scheduler=scheduler,
                n_workers=n_workers, placement=placement, progress=progress) as s:
        return s.optimise(theta0, max_evals=max_evals, gtol=gtol, on_eval=on_eval)
