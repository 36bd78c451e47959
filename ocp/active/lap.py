"""Solve the active-aero lap: Ipopt + MUMPS on the NLP of :mod:`.transcription`, the mode along
the lap, the design gradient of the 16 variables from the multipliers.

:class:`ActiveLapOCP` builds the NLP once for a (track, grid, car, aero model, zones) and solves
it for any design of :func:`winglap.aero.active.active_space`: the aero model gives the closed and
the open wing (:class:`winglap.aero.active.ActiveWing`), whose 6 values are the NLP's parameters.
A solve that Ipopt does not converge raises :class:`~winglap.ocp.solver.settings.SolveError`
(status, where the worst violation sits), never a lap time.

The design gradient: at the optimum ``dJ*/dp = -lam_p`` (``J = T / T_ref + R``, the envelope
theorem); ``lam_p = -g_p' lam_g`` as the objective does not depend on p.  The lap time is
``T* = T_ref (J* - R*)``, so ``dT*/dp = T_ref (-lam_p - dR*/dp)``; the regularisation's share
``dR*/dp = grad_x R . dx*/dp`` comes from one solve with the primal-dual KKT matrix at Ipopt's
final iterate (as :mod:`winglap.ocp.sensitivity.gradient` does for the fixed wing; fixed
variables, the closed mode outside the zones, are left out of it).  ``dT/dtheta = J_w' dT/dp``
with ``J_w`` the wing's 6 x 16 Jacobian.  Both the corrected gradient and the objective's
(``dJ_dtheta``) are returned, so the regularisation's bias can be read off.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
import scipy.sparse as sps
import scipy.sparse.linalg as spla

from winglap.aero.active import DEFAULT_GAP_MM, N_WING, ActiveWing
from winglap.aero.composition import compose
from winglap.aero.surrogate import WingAero
from winglap.ocp.active.derivatives import NodeDerivatives
from winglap.ocp.active.transcription import MODE, NODE_VARS_ACTIVE, transcribe_active
from winglap.ocp.car.params import CarParams, as_car
from winglap.ocp.nlp.layout import NODE_ROWS, NODE_VARS
from winglap.ocp.nlp.transcription import DEFAULT_REG, grid_nodes, node_outputs
from winglap.ocp.sensitivity.kkt import KKTPattern, bound_sigma
from winglap.ocp.solver import race as _race
from winglap.blas import blas_threads
from winglap.ocp.solver.guess import quasi_steady_guess
from winglap.ocp.solver.lap import LapOCP
from winglap.ocp.solver.settings import OK_STATUSES, WARM_MUMPS, IpoptSettings, SolveError, Warm

__all__ = ["FIXED_FROM_ACTIVE", "ActiveLapOCP", "ActiveLapResult"]

#: the ``phase`` of the attempt record of the fixed lap that ``solve(fixed=True)`` adds
FIXED_FROM_ACTIVE = "fixed wing, warm from the active lap"

#: The mode in the zones of the direct cold start's guess.  Measured on four tracks (iterations
#: from the 0.9 friction-margin guess, mode 0 / 0.5 in the zones): synthetic-3100 ds 2: 31 / 34;
#: Catalunya ds 2.5: 165 / 39; Monza ds 3: 139 / 172; Spielberg ds 3: no convergence in 3000 / 168.
GUESS_MODE = 0.5


@dataclass
class ActiveLapResult:
    """One active-aero lap: the lap time, the mode along the lap, the two aero states, the gradient."""

    track: str
    model: str
    ds: float  # grid step [m]
    n_nodes: int
    lap_time: float  # [s]
    design: np.ndarray  # (16,) physical units
    design_names: list
    dT_dtheta: np.ndarray  # [s per unit], the regularisation's share removed
    dJ_dtheta: np.ndarray  # [s per unit], the NLP objective's gradient (-lam_p T_ref chained)
    dT_dp: np.ndarray  # [s / m^2 ...] in the 6 wing values (closed CLA, CDA, x_CoP, open ...)
    wing: dict  # {"closed": {CLA, CDA, x_CoP}, "open": {...}} of the wing
    car_aero: dict  # {"closed": {CLA, CDA, beta_f}, "open": {...}} of the car
    zones: list  # [{start_m, end_m, length_m}]
    t_act: float  # [s]
    close_when_braking: bool
    status: str
    iterations: int
    solve_wall_s: float
    build_wall_s: float
    gradient_wall_s: float
    warm_start: bool
    objective: float  # lap time + regularisation [s]
    traces: dict = field(repr=False)  # s, t, v, vx, n, mode, Fx, delta, CLA, CDA, ... along the lap
    attempts: list = field(default_factory=list)
    # the fixed-wing lap of the same local optimum (the closed wing, same grid): the two-phase cold
    # start's first phase, or with solve(fixed=True) the fixed lap warm-started from this one; else None
    fixed_lap_time: float | None = None  # [s]
    fixed_v_max_kmh: float | None = None
    fixed_dT_dtheta: np.ndarray | None = field(default=None, repr=False)  # (15,) [s per unit]
    fixed: object | None = field(default=None, repr=False)  # that lap's LapResult (its traces: the speed without the flap)

    @property
    def v_max_kmh(self) -> float:
        return float(np.max(self.traces["v"]) * 3.6)

    @property
    def mode(self) -> np.ndarray:
        return self.traces["mode"]

    def open_intervals(self, level: float = 0.5) -> list[tuple[float, float]]:
        """Where the mode is above ``level``: ``[(s_from, s_to)]`` [m], a run across the line wrapped."""
        on = self.mode > level
        s, L = self.traces["s"], self.traces["s"][-1] + self.ds
        if on.all():
            return [(0.0, float(L))]
        if not on.any():
            return []
        k0 = int(np.argmin(on))  # a closed node: no run wraps past it
        out, k, n = [], 0, on.size
        idx = np.roll(np.arange(n), -k0)
        while k < n:
            if on[idx[k]]:
                j = k
                while j < n and on[idx[j]]:
                    j += 1
                out.append((float(s[idx[k]]), float((s[idx[j - 1]] + self.ds) % L)))
                k = j
            else:
                k += 1
        return sorted(out)

    def max_mode_rate(self) -> float:
        """The largest |dm/dt| between neighbouring nodes [1/s] (at most 1 / t_act)."""
        m, dt_ds = self.mode, self.traces["dt_ds"]
        dt = 0.5 * self.ds * (dt_ds + np.roll(dt_ds, -1))
        return float(np.max(np.abs(np.roll(m, -1) - m) / dt))

    def save(self, path) -> "Path":
        """Write an ``.npz``: the traces (``trace_<name>``), the design, ``dT_dtheta`` and a JSON
        header ``meta`` of the scalars, the zones, the two aero states and the fixed lap's time
        (the fixed lap itself: ``fixed.save``)."""
        import json
        from pathlib import Path

        path = Path(path)
        skip = {"traces", "design", "dT_dtheta", "dJ_dtheta", "dT_dp", "fixed", "fixed_dT_dtheta"}
        meta = {k: v for k, v in self.__dict__.items() if k not in skip}
        arrays = {f"trace_{k}": np.asarray(v) for k, v in self.traces.items()}
        extra = {} if self.fixed_dT_dtheta is None else {"fixed_dT_dtheta": np.asarray(self.fixed_dT_dtheta)}
        np.savez(path, meta=json.dumps(meta, default=float), design=self.design, dT_dtheta=self.dT_dtheta,
                 dJ_dtheta=self.dJ_dtheta, dT_dp=self.dT_dp, **extra, **arrays)
        return path

    def summary(self) -> dict:
        return {"track": self.track, "model": self.model, "lap_time_s": self.lap_time, "v_max_kmh": self.v_max_kmh,
                "fixed_lap_time_s": self.fixed_lap_time, "fixed_v_max_kmh": self.fixed_v_max_kmh,
                "open": [list(iv) for iv in self.open_intervals()], "zones": self.zones,
                "wing": self.wing, "car_aero": self.car_aero, "t_act_s": self.t_act,
                "close_when_braking": self.close_when_braking, "iterations": self.iterations,
                "solve_wall_s": self.solve_wall_s,
                "design": dict(zip(self.design_names, self.design.tolist())),
                "dT_dtheta": dict(zip(self.design_names, self.dT_dtheta.tolist()))}


def _fixed_rows(N: int) -> tuple[np.ndarray, np.ndarray]:
    """(node, kind) of every row of the fixed-wing lap NLP on N nodes, in its order."""
    return np.repeat(np.arange(N), NODE_ROWS), np.tile(np.arange(NODE_ROWS), N)


def _row_multipliers(lam_g, src_rows, dst_rows) -> np.ndarray:
    """The multipliers ``lam_g`` of rows ``src_rows`` = (node, kind) on the rows ``dst_rows``: the
    same (node, kind) row's, 0 where the source has no such row."""
    lookup = dict(zip(zip(np.asarray(src_rows[0]).tolist(), np.asarray(src_rows[1]).tolist()),
                      np.asarray(lam_g, float)))
    return np.array([lookup.get(key, 0.0) for key in zip(np.asarray(dst_rows[0]).tolist(),
                                                           np.asarray(dst_rows[1]).tolist())])


def _zone_list(track, zones):
    from winglap.tracks.zones import Zone, zones_for

    if zones is None:
        return [], "none"
    if isinstance(zones, (list, tuple)):
        if not all(isinstance(z, Zone) for z in zones):
            raise TypeError("zones: a list of winglap.tracks.zones.Zone, a zones spec or None")
        return list(zones), "given"
    return zones_for(track, zones)


class ActiveLapOCP:
    """The minimum-time lap with the movable flap as a control, parametric in the 16-variable design.

    ``track``, ``ds`` [m], ``model`` (an aero model with a flap2, see :mod:`winglap.aero.active`),
    ``car`` (default: the bundled car); ``zones``: a list of
    :class:`~winglap.tracks.zones.Zone`, a spec of :func:`~winglap.tracks.zones.zones_for`
    (``"auto"``, ``"detect"``, ``"none"``, a file) or None (no zone); ``t_act`` [s]: the flap's
    0 -> 1 time; ``close_when_braking``: the mode and the braking share together at most 1 (both
    by default the car file's ``[active_aero]`` values, ``flap_actuation_s`` = 0.4 s and
    ``flap_close_on_brake`` = false in the bundled car);
    ``balance``: ``"closed"`` (the open state keeps the closed front share) or ``"composed"``;
    ``gap_mm``: the regulations' slot-gap limit of the opening; ``reg``/``reg_mode``: the
    control-rate regularisation (the fixed-wing default) and one of the mode (default none);
    ``threads``: threads that evaluate the node functions in the solves that do not race (default:
    :func:`winglap.ocp.solver.race.eval_threads` of ``IpoptSettings.threads``, as the fixed wing's;
    raced solves evaluate in one thread each); ``cold``: the cold start, ``"direct"`` (the default:
    the active NLP from the quasi-steady guess, :meth:`_cold_direct`) or ``"two-phase"`` (the
    fixed-wing lap first, then the active lap warm-started from it).
    """

    SOLVER_NAME = "active_lap"

    def __init__(self, track, ds: float = 2.0, model="seed-incar", car: CarParams | None = None, *,
                 zones=None, t_act: float | None = None, close_when_braking: bool | None = None,
                 balance: str = "closed", gap_mm: float = DEFAULT_GAP_MM, ipopt: IpoptSettings | None = None,
                 reg: tuple[float, float] = DEFAULT_REG, reg_mode: float = 0.0, threads: int | None = None,
                 cold: str = "direct"):
        from winglap.tracks.zones import zone_mask

        t0 = time.perf_counter()
        if cold not in ("two-phase", "direct"):
            raise ValueError(f"cold must be 'two-phase' or 'direct', got {cold!r}")
        self.cold = cold
        self.track = track
        self.car = as_car(car)
        t_act = self.car.flap_actuation_s if t_act is None else t_act
        close_when_braking = self.car.flap_close_on_brake if close_when_braking is None else bool(close_when_braking)
        self.wing = ActiveWing(model, gap_mm)
        self.model = self.wing.model
        self.space = self.wing.space
        self.ipopt = ipopt or IpoptSettings()
        self.zones, self.zone_source = _zone_list(track, zones)
        L = float(track.length)
        N = grid_nodes(L, ds, track.name)
        mask = zone_mask(self.zones, np.arange(N) * (L / N), L)
        self.tr = transcribe_active(track, ds, self.car, mask, t_act=t_act, close_when_braking=close_when_braking,
                                    balance=balance, reg=reg, reg_mode=reg_mode)
        self.threads = _race.eval_threads(self.ipopt.threads if threads is None else threads)
        self.deriv = NodeDerivatives(self.tr, self.threads)
        self._base_opts = {"ipopt": self.ipopt.options(), "print_time": False, "error_on_fail": False,
                           "calc_lam_p": False}
        self._opts = dict(self._base_opts, **self.deriv.options())
        # built on first need (the two-phase start only warm-solves this NLP): the serial
        # derivatives of the raced solves and the cold solver
        self._opts_serial_d = None
        self._solver = None
        self._budget = None
        self._warm_solver = None
        self._racers: dict = {}
        self._race_board = None
        self._out_fun, self._out_keys = node_outputs(self.car)
        self._g_fun = ca.Function("active_g", [self.tr.nlp["x"], self.tr.nlp["p"]], [self.tr.nlp["g"]])
        self._last: Warm | None = None
        # the fixed-wing lap (the same grid, car, model and regularisation): the first phase of the
        # two-phase cold start, or the closed lap of solve(fixed=True); built on first need
        self._reg = reg
        self._fixed_ocp = None
        self._fixed_result = None
        self.build_s = time.perf_counter() - t0

    # -- the pieces ----------------------------------------------------------------------------------
    @property
    def fixed(self) -> LapOCP:
        """The fixed-wing lap of the closed wing on the same grid, car, model and regularisation."""
        if self._fixed_ocp is None:
            self._fixed_ocp = LapOCP(self.track, self.tr.h, self.model, self.car, ipopt=self.ipopt, reg=self._reg)
        return self._fixed_ocp

    @property
    def solver(self):
        """The cold solver (the last entry of the direct cold start's sequence)."""
        if self._solver is None:
            self._solver = ca.nlpsol(self.SOLVER_NAME, "ipopt", self.tr.nlp, self._opts)
        return self._solver

    @property
    def _opts_serial(self) -> dict:
        """nlpsol's options of the raced solves: the derivatives evaluated in one thread."""
        if self._opts_serial_d is None:
            serial = self.deriv if self.threads == 1 else NodeDerivatives(self.tr, 1)
            self._opts_serial_d = dict(self._base_opts, **serial.options())
        return self._opts_serial_d

    def _variant(self, name: str, ipopt: dict):
        o = dict(self._opts)
        o["ipopt"] = dict(o["ipopt"], **ipopt)
        return ca.nlpsol(name, "ipopt", self.tr.nlp, o)

    def initial_guess(self, p: np.ndarray, friction_margin: float = 0.9) -> np.ndarray:
        """The direct cold start: the quasi-steady lap of the closed car (the fixed-wing guess) with
        the mode half open in the zones (:data:`GUESS_MODE`)."""
        aero = compose(WingAero(*p[:3]), self.car)
        X, U = quasi_steady_guess(self.tr.base, self.car, self.track.length, aero, friction_margin,
                                  line=self.ipopt.guess_line)
        return self.tr.pack(X, U, GUESS_MODE * self.tr.mask)

    @property
    def last_solution(self) -> Warm | None:
        return self._last

    def warm_from(self, warm: Warm, source) -> Warm:
        """A warm start for this OCP from ``warm``, a solution of ``source``: another
        :class:`ActiveLapOCP` on the same grid (other zones, rate or rules) or a fixed-wing
        :class:`~winglap.ocp.solver.lap.LapOCP` (its fixed design).  The states, controls and
        their multipliers carry over; the mode is clipped to this OCP's zones (closed where the
        source is the fixed wing); rows this OCP has and the source has not start at multiplier 0."""
        tr, N = self.tr, self.tr.N
        src = source.tr
        if src.N != N or getattr(src, "free_design", False):
            raise ValueError(f"warm start from another grid ({src.N} nodes, this OCP {N}) or a free-design OCP")
        fixed_wing = not isinstance(source, ActiveLapOCP)
        nv_src = NODE_VARS if fixed_wing else NODE_VARS_ACTIVE
        X = np.zeros((NODE_VARS_ACTIVE, N))
        LX = np.zeros((NODE_VARS_ACTIVE, N))
        X[:nv_src] = np.asarray(warm.x, float)[: nv_src * N].reshape(nv_src, N, order="F")
        LX[:nv_src] = np.asarray(warm.lam_x, float)[: nv_src * N].reshape(nv_src, N, order="F")
        X[MODE] = np.minimum(X[MODE], tr.mask)
        LX[MODE] = np.where(tr.mask > 0, LX[MODE], 0.0)
        src_rows = _fixed_rows(N) if fixed_wing else (src.row_node, src.row_kind)
        lam_g = _row_multipliers(warm.lam_g, src_rows, (tr.row_node, tr.row_kind))
        return Warm(X.ravel(order="F"), LX.ravel(order="F"), lam_g, None)

    def closed_warm(self, warm: Warm) -> Warm:
        """A warm start for :attr:`fixed` from ``warm``, a solution of this OCP: the states, the
        controls and their multipliers, the mode and its rows dropped (the flap held closed)."""
        tr, N = self.tr, self.tr.N
        X = np.asarray(warm.x, float).reshape(NODE_VARS_ACTIVE, N, order="F")[:NODE_VARS]
        LX = np.asarray(warm.lam_x, float).reshape(NODE_VARS_ACTIVE, N, order="F")[:NODE_VARS]
        lam_g = _row_multipliers(warm.lam_g, (tr.row_node, tr.row_kind), _fixed_rows(N))
        return Warm(X.ravel(order="F"), LX.ravel(order="F"), lam_g, None)

    # -- solve ---------------------------------------------------------------------------------------
    def solve(self, theta=None, *, warm: Warm | bool | None = None, fixed: bool = False) -> ActiveLapResult:
        """Solve at the 16-variable design ``theta`` (default: the baseline); ``warm=True`` starts
        from the last solution (primal and dual), a :class:`Warm` from that one.  ``fixed=True``
        also solves the fixed-wing lap of the same local optimum (the flap held closed,
        warm-started from this solution; a few iterations) for the result's ``fixed_lap_time``,
        ``fixed_v_max_kmh``, ``fixed_dT_dtheta`` and ``fixed`` (the two-phase cold start has it
        anyway)."""
        theta = self.space.validate(self.space.baseline if theta is None else theta)
        p = self.wing.outputs(theta)  # OpenStateError where the open wing is outside the model
        with blas_threads(1):
            return self._solve(theta, p, warm, fixed)

    def _solve(self, theta, p, warm, fixed=False) -> ActiveLapResult:
        t0 = time.perf_counter()
        tr = self.tr
        args = dict(p=p, lbx=tr.lbx, ubx=tr.ubx, lbg=tr.lbg, ubg=tr.ubg)
        if warm is True:
            warm = self._last
        self._fixed_result = None
        if isinstance(warm, Warm):
            if (warm.x.size, warm.lam_g.size) != (tr.nx, tr.lbg.size):
                raise ValueError(f"warm start does not fit this OCP ({self.track.name}, {tr.N} nodes): "
                                 f"{warm.x.size} variables and {warm.lam_g.size} multipliers, the NLP "
                                 f"{tr.nx} and {tr.lbg.size}")
            solver = self._warm()
            sol = solver(x0=warm.x, lam_x0=warm.lam_x, lam_g0=warm.lam_g, **args)
            stats = dict(solver.stats())
            stats["attempts"] = [{"warm": True, "status": stats.get("return_status"),
                                  "iterations": int(stats.get("iter_count", 0))}]
            if stats.get("return_status") not in OK_STATUSES:  # a warm start that wandered: cold
                w_it = int(stats.get("iter_count", 0))
                sol, stats = self._cold(theta, p, args)
                stats["attempts"] = [{"warm": True, "status": "abandoned", "iterations": w_it}] + stats["attempts"]
                stats["iter_count"] += w_it
                warm = None
        else:
            sol, stats = self._cold(theta, p, args)
        wall = time.perf_counter() - t0
        status = stats.get("return_status", "unknown")
        x = np.array(sol["x"]).ravel()
        if status not in OK_STATUSES:
            name, s_w, viol = self._worst_violation(x, p)
            raise SolveError(f"Ipopt did not converge on {self.track.name} with the active flap (status {status}, "
                             f"{stats.get('iter_count', '?')} iterations): worst constraint violation {viol:.2e} "
                             f"({name}) at s = {s_w:.1f} m", status, s_w, stats)
        lam_x, lam_g = np.array(sol["lam_x"]).ravel(), np.array(sol["lam_g"]).ravel()
        self._last = Warm(x, lam_x, lam_g, np.array(p, float))
        tg = time.perf_counter()
        dJ_dp, dR_dp = self.parameter_gradient(x, p, lam_x, lam_g)
        T_ref = tr.T_ref
        dT_dp = dJ_dp - T_ref * dR_dp
        Jw = self.wing.jacobian(theta)
        grad_wall = time.perf_counter() - tg
        if fixed and self._fixed_result is None:
            # the closed lap from this one's neighbourhood; LapOCP's warm solve falls back to cold
            # (its own solve_wall_s; this result's is the active solve's); a fixed lap that does not
            # converge leaves fixed_lap_time None and says so in the attempts, the active lap stands
            try:
                rf = self.fixed.solve(theta[:N_WING], warm=self.closed_warm(self._last))
            except SolveError as exc:
                entry = {"phase": FIXED_FROM_ACTIVE, "status": f"failed: {exc.status}",
                         "iterations": int(exc.stats.get("iter_count", 0))}
            else:
                self._fixed_result = rf
                entry = {"phase": FIXED_FROM_ACTIVE, "status": rf.status,
                         "iterations": rf.iterations, "wall_s": rf.solve_wall_s + rf.gradient_wall_s}
            stats = dict(stats, attempts=list(stats.get("attempts", [])) + [entry])
        return self._result(x, p, theta, Jw.T @ dT_dp, Jw.T @ dJ_dp, dT_dp, stats, wall, grad_wall,
                            float(sol["f"]) * T_ref, isinstance(warm, Warm))

    def _cold(self, theta, p, args):
        """A cold solve.  ``cold="direct"`` (the default): :meth:`_cold_direct`.  ``cold="two-phase"``:
        the fixed-wing lap of the closed wing
        (:class:`~winglap.ocp.solver.lap.LapOCP`, with its own restarts and race), then the active lap
        warm-started from it (:meth:`warm_from`); the flap's gain is then measured against the
        fixed lap of the same local optimum (``fixed_lap_time`` of the result).  Should the warm
        active solve not converge: :meth:`_cold_direct`."""
        self._fixed_result = None
        if self.cold == "two-phase":
            try:
                rf = self.fixed.solve(theta[:N_WING])
            except SolveError as exc:
                fixed_attempt = {"phase": "fixed wing", "status": f"failed: {exc.status}",
                                 "iterations": int(exc.stats.get("iter_count", 0))}
            else:
                self._fixed_result = rf
                fixed_attempt = {"phase": "fixed wing", "status": rf.status, "iterations": rf.iterations,
                                 "wall_s": rf.solve_wall_s + rf.gradient_wall_s}
                t0 = time.perf_counter()
                warm = self.warm_from(self.fixed.last_solution, self.fixed)
                solver = self._warm()
                sol = solver(x0=warm.x, lam_x0=warm.lam_x, lam_g0=warm.lam_g, **args)
                stats = dict(solver.stats())
                it = int(stats.get("iter_count", 0))
                attempts = [fixed_attempt, {"phase": "active, warm from the fixed wing",
                                            "status": stats.get("return_status", "unknown"), "iterations": it,
                                            "wall_s": time.perf_counter() - t0}]
                if stats.get("return_status") in OK_STATUSES:
                    return sol, dict(stats, iter_count=rf.iterations + it, attempts=attempts)
                fixed_attempt = attempts
            sol, stats = self._cold_direct(p, args)
            before = fixed_attempt if isinstance(fixed_attempt, list) else [fixed_attempt]
            stats["attempts"] = before + stats["attempts"]
            stats["iter_count"] += sum(a["iterations"] for a in before)
            return sol, stats
        return self._cold_direct(p, args)

    def _cold_direct(self, p, args):
        """Cold starts from the quasi-steady guess with the fixed-wing OCP's policy
        (:func:`winglap.ocp.solver.race.cold_sequence`, shared with
        :meth:`winglap.ocp.solver.lap.LapOCP._cold`): a budget of ``IpoptSettings.restart_after``
        iterations for each guess but the last (the friction margins ``guess_margin``, then
        ``restart_margins``), the first two raced on two cores when a core is free
        (:mod:`winglap.ocp.solver.race`: the fewest iterations win), the rest one after the other."""
        return _race.cold_sequence(self.ipopt, args, lambda m: self.initial_guess(p, m), self._racer,
                                   lambda: self._race_board, self._budget_solver, self.solver,
                                   f"on {self.track.name} with the active flap", OK_STATUSES)

    def _racer(self, k: int, last: bool):
        """Race entry k's solver: the budget solver's options (none if ``last``) and an iteration
        callback in slot k of the race's board."""
        if (k, last) not in self._racers:
            if self._race_board is None:
                self._race_board = _race.Board(2)
            cb = _race.IterationCounter(f"active_race_counter_{k}", self.tr.nx, self.tr.lbg.size,
                                        self.tr.nlp["p"].numel())
            cb.board, cb.slot = self._race_board, k
            o = dict(self._opts_serial, iteration_callback=cb)
            o["ipopt"] = dict(o["ipopt"], **({} if last else {"max_iter": int(self.ipopt.restart_after)}))
            self._racers[(k, last)] = (ca.nlpsol(f"active_race_{k}", "ipopt", self.tr.nlp, o), cb)
        return self._racers[(k, last)][0]

    def _budget_solver(self):
        if self._budget is None:
            self._budget = self._variant("active_lap_budget", {"max_iter": int(self.ipopt.restart_after)})
        return self._budget

    def _warm(self):
        if self._warm_solver is None:
            # MUMPS without its permutation and scaling pass for warm solves, as the fixed wing's
            # (winglap.ocp.solver.settings.WARM_MUMPS: a short warm solve's analysis ~10x cheaper)
            linear = WARM_MUMPS if self.ipopt.uses_mumps() else {}
            self._warm_solver = self._variant("active_lap_warm", dict(
                {k: v for k, v in linear.items() if k not in self.ipopt.extra},
                warm_start_init_point="yes", mu_init=1e-6, warm_start_bound_push=1e-9,
                warm_start_slack_bound_push=1e-9, warm_start_mult_bound_push=1e-9,
                max_iter=int(self.ipopt.warm_fallback_after or self.ipopt.max_iter)))
        return self._warm_solver

    def _worst_violation(self, x, p):
        g = np.array(self._g_fun(x, p)).ravel()
        viol = np.maximum(self.tr.lbg - g, 0) + np.maximum(g - self.tr.ubg, 0)
        i = int(np.nanargmax(np.where(np.isfinite(viol), viol, np.inf)))
        name, s_w = self.tr.constraint_location(i)
        return name, s_w, float(viol[i])

    # -- the gradient --------------------------------------------------------------------------------
    def parameter_gradient(self, x, p, lam_x, lam_g) -> tuple[np.ndarray, np.ndarray]:
        """``(dJ*/dp [s per unit], dR*/dp)`` in the 6 wing values at a solution: the multiplier
        gradient of the objective (times T_ref) and the regularisation's share (one KKT solve;
        zeros without regularisation)."""
        tr = self.tr
        Lxp, gp, fp = self.deriv.parameter_derivatives(x, p, lam_g)
        lam_p = -(fp + lam_g @ gp)
        dJ_dp = -lam_p * tr.T_ref
        gR = tr.grad_R(x)
        if not np.any(gR):
            return dJ_dp, np.zeros_like(dJ_dp)
        K = self.kkt_matrix(x, p, lam_x, lam_g)
        free = tr.lbx < tr.ubx
        keep = np.r_[free, np.ones(tr.lbg.size, bool)]
        B = np.vstack([Lxp, gp])[keep]
        rhs = np.r_[gR, np.zeros(tr.lbg.size)][keep]
        y = spla.splu(K[keep][:, keep].tocsc()).solve(rhs)
        return dJ_dp, -(y @ B)

    def kkt_matrix(self, x, p, lam_x, lam_g) -> sps.csc_matrix:
        """The primal-dual KKT matrix at Ipopt's final iterate, as sIPOPT uses it (see
        :meth:`winglap.ocp.sensitivity.RegularisationSensitivity.kkt_matrix`)."""
        tr = self.tr
        H = np.array(self.deriv.hess_lag(x, p, 1.0, lam_g).nonzeros())
        g_out = self.deriv.jac_g(x, p)
        g, J = np.array(g_out[0]).ravel(), np.array(g_out[1].nonzeros())
        pattern = getattr(self, "_kkt_pattern", None)
        if pattern is None:
            pattern = self._kkt_pattern = KKTPattern(self.deriv.spH, self.deriv.spJ)
        sig_x = bound_sigma(tr, x, lam_x)
        eq = tr.lbg == tr.ubg
        dist_g = np.where(lam_g < 0, g - tr.lbg, tr.ubg - g)
        inv_sig_g = np.where(eq, 0.0, np.maximum(dist_g, 0.0) / np.maximum(np.abs(lam_g), 1e-300))
        return pattern.matrix(H, J, sig_x, -inv_sig_g)

    # -- the result ------------------------------------------------------------------------------------
    def _result(self, x, p, theta, grad, grad_J, dT_dp, stats, wall, grad_wall, objective, warm) -> ActiveLapResult:
        tr = self.tr
        X, U, m = tr.unpack(x)
        aero = np.array(tr.aero_nodes(x, p))
        out = np.array(self._out_fun.map(tr.N)(X, U, tr.kappa[None, :], aero))
        traces = {k: out[i] for i, k in enumerate(self._out_keys)}
        dt_ds = traces["dt_ds"]
        lap = float(tr.h * dt_ds.sum())
        t = np.concatenate([[0.0], np.cumsum(0.5 * tr.h * (dt_ds + np.roll(dt_ds, -1)))[:-1]])
        px, py = self.track.xy_at(tr.s, X[0])
        traces.update(s=tr.s, t=t, x=px, y=py, n=X[0], xi=X[1], vx=X[2], vy=X[3], r=X[4], v=np.hypot(X[2], X[3]),
                      delta=U[0], Fx=U[1], mode=m, mask=tr.mask.copy(), kappa=tr.kappa,
                      CLA=aero[0], CDA=aero[1], beta_f=aero[2], power_use=traces["power"] / self.car.wheel_power)
        a_c = compose(WingAero(*p[:3]), self.car)
        a_o = compose(WingAero(p[3], p[4], p[2] if tr.balance == "closed" else p[5]), self.car)
        keys = ("CLA", "CDA", "x_CoP")
        fx = self._fixed_result
        return ActiveLapResult(
            track=self.track.name, model=self.wing.name, ds=tr.h, n_nodes=tr.N, lap_time=lap,
            design=np.asarray(theta, float), design_names=self.space.names, dT_dtheta=grad, dJ_dtheta=grad_J,
            dT_dp=dT_dp, wing={"closed": dict(zip(keys, p[:3].tolist())), "open": dict(zip(keys, p[3:].tolist()))},
            car_aero={s: {"CLA": float(a.CLA), "CDA": float(a.CDA), "beta_f": float(a.beta_f)}
                      for s, a in (("closed", a_c), ("open", a_o))},
            zones=[z.as_dict(self.track.length) for z in self.zones], t_act=tr.t_act,
            close_when_braking=tr.close_when_braking, status=stats["return_status"],
            iterations=int(stats["iter_count"]), solve_wall_s=wall, build_wall_s=self.build_s,
            gradient_wall_s=grad_wall, warm_start=warm, objective=objective, traces=traces,
            attempts=list(stats.get("attempts", [])),
            fixed_lap_time=None if fx is None else fx.lap_time, fixed_v_max_kmh=None if fx is None else fx.v_max_kmh,
            fixed_dT_dtheta=None if fx is None else fx.dT_dtheta, fixed=fx)
