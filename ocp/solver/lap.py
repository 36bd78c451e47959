"""Solve the lap: cold and warm Ipopt solves of the lap NLP, the design gradient from the
multipliers, the result.

:class:`LapOCP` builds the parametric NLP once for a (track, grid, car, aero
model) and re-solves it for any design (cold, or warm-started from a previous
solution).  Every solve returns a :class:`~winglap.ocp.solver.results.LapResult` with the lap
time, the traces, Ipopt's statistics and ``dT/dtheta``; a solve that Ipopt
does not converge raises :class:`SolveError` with Ipopt's status and where on
the lap the worst constraint violation sits, never a lap time.
"""
from __future__ import annotations

import os
import time
from types import MappingProxyType

import casadi as ca
import numpy as np

from winglap.aero import DEFAULT_LAP_MODEL, AeroModel, get_model

from winglap.ocp.car.params import CarParams, as_car
from winglap.ocp.nlp.derivatives import nlp_derivative_builder
from winglap.ocp.nlp.layout import design_offset
from winglap.ocp.nlp.transcription import DEFAULT_REG, node_outputs, transcribe
from winglap.ocp.sensitivity.gradient import RegularisationSensitivity
from winglap.ocp.solver import evaluators
from winglap.ocp.solver import race as _race
from winglap.blas import blas_threads
from winglap.ocp.solver.evaluators import Evaluators
from winglap.ocp.solver.guess import quasi_steady_guess
from winglap.ocp.solver.results import LapResult
from winglap.ocp.solver.settings import OK_STATUSES, WARM_MUMPS, IpoptSettings, SolveError, Warm

__all__ = ["OK_STATUSES", "WARM_MUMPS", "IpoptSettings", "LapOCP", "SolveError", "Warm", "solve_lap"]


class LapOCP:
    """The minimum-time lap of one track as a parametric NLP in the design.

    Parameters: ``track`` (a :class:`winglap.tracks.Track`, or a bundled name, TUMFTM name or
    CSV path), ``ds`` grid step [m], ``model`` aero model name or instance, ``car`` parameters
    (a CarParams or a car file; default: the bundled F1-like car), ``free_design`` to make
    theta a decision variable.  :meth:`solve` takes a design vector or a mapping
    ``{name: value}`` (the rest at the baseline).

    ``aero_route`` says how the wing enters a fixed-design NLP: ``"symbolic"``
    (the model's expressions of theta inside the NLP, theta the parameters),
    ``"parameters"`` (the wing values a = (CLA, CDA, x_CoP) are the NLP
    parameters; the model is evaluated once per solve and the design gradient is
    ``J(theta)' dT/da``), or ``"auto"``: the model's ``parameter_route`` (external
    solvers and the expensive ``vlm``), symbolic otherwise and always with
    ``free_design``.  Both routes give the same lap and gradient (tested).
    """

    #: the name of the main Ipopt instance
    SOLVER_NAME = "lap"

    def __init__(self, track, ds: float = 2.0, model: str | AeroModel = DEFAULT_LAP_MODEL,
                 car: CarParams | str | os.PathLike | None = None, *, free_design: bool = False,
                 ipopt: IpoptSettings | None = None, expand: bool = False,
                 reg: tuple[float, float] = DEFAULT_REG, aero_route: str = "auto"):
        t0 = time.perf_counter()
        if isinstance(track, (str, os.PathLike)):  # a name or a CSV path
            from winglap.tracks import load_track

            track = load_track(track)
        self.track = track
        self.ds = ds
        self.model = get_model(model)
        self.space = self.model.space
        self.car = as_car(car)
        self.free_design = free_design
        self.ipopt = ipopt or IpoptSettings()
        # external solvers (aero/callback.py) have no expressions: always the parameter route
        self.external = not self.model.symbolic
        if aero_route not in ("auto", "symbolic", "parameters"):
            raise ValueError(f"aero_route must be 'auto', 'symbolic' or 'parameters', got {aero_route!r}")
        if self.external and (free_design or aero_route == "symbolic"):
            raise ValueError(f"aero model {self.model.name!r} is an external solver: "
                             + ("the simultaneous (free-design) NLP needs its second derivatives; optimise "
                                "the design with lap_optimal_outer or winglap.studies.external_trust_region."
                                "lap_optimal_trust_region instead" if free_design else
                                "it has no expressions for the symbolic route; use aero_route='parameters'"))
        if free_design and aero_route == "parameters":
            raise ValueError("aero_route='parameters' is for fixed designs; the simultaneous (free-design) "
                             "NLP has the design as variables and needs the symbolic route")
        self.parameter_route = self.external or aero_route == "parameters" or (
            aero_route == "auto" and not free_design and self.model.parameter_route)
        nlp_model = self.model.parameter_model() if self.parameter_route else self.model
        self.tr = transcribe(track, ds, self.car, nlp_model, free_design=free_design, reg=reg)
        opts = {"ipopt": self.ipopt.options(), "print_time": False, "error_on_fail": False}
        self.hand_derivatives = nlp_model.symbolic
        # lam_p from the hand-built parameter derivatives (RegularisationSensitivity.gradient, which
        # the regularisation's share evaluates anyway) rather than nlpsol's reverse sweep of the
        # whole NLP (the same numbers, tested; faster, see docs/solver.md).  Only where the
        # objective does not depend on p, as lam_p = -g_p' lam_g assumes
        self.own_lam_p = self.hand_derivatives and not free_design \
            and not ca.depends_on(self.tr.nlp["f"], self.tr.nlp["p"])
        if self.own_lam_p:
            opts.update(calc_lam_p=False, no_nlp_grad=True)
        self._sens = None
        self._expand = expand
        self.evaluators = self.make_evaluators(opts)
        self.solver = ca.nlpsol(self.SOLVER_NAME, "ipopt", self.evaluators.nlp, self.evaluators.options)
        self._warm_solver = None
        self._warm_near_solver = None
        self._budget = None  # the cold solver with the restart budget, built on first need
        self._coarse = None  # the coarse grid's OCP of IpoptSettings.coarse_start, built on first need
        self._racers: dict = {}  # the race's solvers, built on first need (see .race)
        self._race_board = None
        self._out_fun, self._out_keys = node_outputs(self.car)
        self._last: Warm | None = None
        self.build_s = time.perf_counter() - t0

    def make_evaluators(self, options: dict) -> Evaluators:
        """What every Ipopt instance of this OCP and its gradient evaluate (called once by the
        constructor, after the transcription and before any solver is built; ``options`` are
        nlpsol's options without derivatives).  The NLP's expressions with the hand-built
        derivatives (the raced solves in one thread each, the others on
        :func:`~winglap.ocp.solver.race.eval_threads` threads), or nlpsol's own derivatives
        where there are none.  A subclass overrides this to evaluate something else (the
        compiled NLP of :mod:`.compiled`)."""
        if self.hand_derivatives:
            return evaluators.hand_built(self.tr.nlp, nlp_derivative_builder(self.tr, self.car),
                                         _race.eval_threads(self.ipopt.threads), options)
        return evaluators.casadi_derived(self.tr.nlp, dict(options, expand=self._expand and self.model.symbolic))

    # -- what collaborators read -------------------------------------------
    @property
    def last_solution(self) -> Warm | None:
        """The primal-dual point of the last successful solve (a :class:`Warm`), or None."""
        return self._last

    @property
    def derivatives(self) -> dict:
        """The NLP's derivative functions, evaluated in one thread (``grad_f``, ``jac_g``,
        ``hess_lag``, ...): what the gradient uses (empty where nlpsol derives the NLP)."""
        return self.evaluators.derivatives

    @property
    def threads(self) -> int:
        """Threads that evaluate the node functions in the solves that do not race."""
        return self.evaluators.threads

    @property
    def nlpsol_options(self) -> MappingProxyType:
        """nlpsol's options of the solves that do not race (read-only)."""
        return MappingProxyType(self.evaluators.options)

    def sensitivity(self) -> RegularisationSensitivity:
        """The adjoint machinery of the design gradient and Hessian, built on first use."""
        return self._sensitivity()

    # -- initial guess ----------------------------------------------------
    def initial_guess(self, theta: np.ndarray, friction_margin: float = 0.9) -> np.ndarray:
        """The scaled decision vector of the quasi-steady guess at design ``theta`` on the line
        ``IpoptSettings.guess_line`` (:func:`.guess.quasi_steady_guess`; with ``free_design``
        theta is the design block)."""
        aero = self.model.car(theta, self.car)
        X, U = quasi_steady_guess(self.tr, self.car, self.track.length, aero, friction_margin,
                                  line=self.ipopt.guess_line)
        z = self.space.normalise(theta) if self.free_design else None
        return self.tr.pack(X, U, z)

    # -- solve ----------------------------------------------------------------
    def solve(self, theta=None, *, warm: Warm | bool | None = None) -> LapResult:
        """Solve at design ``theta`` (default baseline).

        ``warm=True`` starts from the last solution of this OCP (primal and
        dual), a :class:`Warm` from that one; default is a cold start from the
        quasi-steady guess.  With ``free_design`` theta is the starting design.
        OpenBLAS runs in one thread meanwhile (:mod:`.blas`).
        """
        theta = self.space.validate(self.space.baseline if theta is None else theta)
        with blas_threads(1):
            return self._solve(theta, warm)

    def _solve(self, theta, warm) -> LapResult:
        t0 = time.perf_counter()
        if warm is True:
            warm = self._last
        args = dict(lbx=self.tr.lbx, ubx=self.tr.ubx, lbg=self.tr.lbg, ubg=self.tr.ubg)
        p = self.model.outputs(theta) if self.parameter_route else theta  # the NLP parameter
        if not self.free_design:
            args["p"] = p
        if isinstance(warm, Warm):
            sizes = (warm.x.size, warm.lam_x.size, warm.lam_g.size)
            if sizes != (self.tr.nx, self.tr.nx, self.tr.lbg.size):
                raise ValueError(
                    f"warm start does not fit this OCP ({self.track.name}, {self.tr.N} nodes): it has "
                    f"{sizes[0]} variables, {sizes[1]} bound and {sizes[2]} constraint multipliers, the "
                    f"NLP {self.tr.nx}, {self.tr.nx} and {self.tr.lbg.size} (a solution of another track, "
                    f"grid step or design mode?)")
            start, solver, mode = warm, self._warm(), "primal-dual"
            pred = self._predict(warm, p)
            if pred is not None and pred[1] <= self.ipopt.tangent_max_flips:
                start, solver = pred[0], self._warm_near()
                mode = f"tangent, {pred[1]} active-set changes, barrier held at its floor"
            elif pred is not None:  # the linear model's active set is off: the previous point as it is
                mode = f"primal-dual (the tangent changes {pred[1]} active-set members)"
            args.update(x0=start.x, lam_x0=start.lam_x, lam_g0=start.lam_g)
            opts_warm = True
            sol = solver(**args)
            stats = dict(solver.stats())
            stats["warm_mode"] = mode
            budget = self.ipopt.warm_fallback_after
            if budget and stats.get("return_status") not in OK_STATUSES \
                    and int(stats.get("iter_count", 0)) >= budget:
                # the warm start wandered (a far design): a cold start is cheaper and more reliable
                warm_it = int(stats["iter_count"])
                cold_args = {k: v for k, v in args.items() if k not in ("x0", "lam_x0", "lam_g0")}
                sol, stats = self._cold(theta, cold_args)
                stats["attempts"] = [{"friction_margin": None, "status": "warm start abandoned",
                                      "iterations": warm_it}] + stats["attempts"]
                stats["iter_count"] += warm_it
                stats["warm_mode"] = f"{mode}, abandoned for a cold start"
                opts_warm = False
        else:
            opts_warm = False
            sol, stats = self._cold(theta, args)
        wall = time.perf_counter() - t0
        status = stats.get("return_status", "unknown")
        x = np.array(sol["x"]).ravel()
        if status not in OK_STATUSES:
            name, s_w, viol = self._worst_violation(x, p)
            raise SolveError(
                f"Ipopt did not converge on {self.track.name} (status {status}, "
                f"{stats.get('iter_count', '?')} iterations): worst constraint violation "
                f"{viol:.2e} ({name}) at s = {s_w:.1f} m",
                status, s_w, stats)
        self._last = Warm(x, np.array(sol["lam_x"]).ravel(), np.array(sol["lam_g"]).ravel(),
                          None if self.free_design else np.array(p, float))
        self._last_theta = theta
        self._last_p = p
        if self.free_design:
            theta_opt = self.space.denormalise(np.clip(self._last.x[design_offset(self.tr.N):], 0, 1))
            grad = self._design_gradient_free()
            grad_wall = 0.0
        else:
            theta_opt = theta
            tg = time.perf_counter()
            grad, lam_p = self._design_gradient(x, p, sol)
            if self.parameter_route:  # chain rule through the wing's 3 x n Jacobian
                Jw = self.model.jacobian(theta)
                dT_da, grad = grad, Jw.T @ grad
            grad_wall = time.perf_counter() - tg
        res = self._result(x, theta_opt, grad, stats, wall, opts_warm)
        res.attempts = list(stats.get("attempts", []))
        res.warm_mode = stats.get("warm_mode", "")
        res.objective = float(sol["f"]) * self.tr.T_ref
        res.gradient_wall_s = grad_wall
        if not self.free_design:
            res.dJ_dtheta = -lam_p * self.tr.T_ref
        if self.parameter_route:
            res.dT_da = dT_da  # dT/d(CLA, CDA, x_CoP) of the wing
            res.dJ_da = self._last_dJ_da = res.dJ_dtheta  # the same for the objective J (of output_hessian)
            res.dJ_dtheta = Jw.T @ res.dJ_dtheta
        return res

    def _cold(self, theta, args):
        """Cold solve from the quasi-steady guess, with restarts.

        The lap NLP is non-convex and Ipopt's path from a cold start is erratic:
        most starts converge in 30-150 iterations, a few wander for thousands
        (and can end in a poor local minimum).  So the first guesses get a budget
        of ``IpoptSettings.restart_after`` iterations each; a start that has not
        converged by then is abandoned and the next guess (a lower friction
        margin of the quasi-steady speed profile, see ``restart_margins``) is
        tried; the last attempt runs to ``max_iter``.  ``stats["attempts"]``
        lists every attempt; ``iter_count`` is the total.

        With a free core the first two guesses run at the same time, the second
        in a forked worker process, and the one that converges in fewer iterations is kept
        (:mod:`.race`); ``iter_count`` is then the winner's (plus those of any
        sequential attempts after a race that neither guess won).
        """
        if self.ipopt.coarse_start and not self.free_design:
            out = self._coarse_cold(theta, args)
            if out is not None:
                return out
        return self._cold_sequence(theta, args)

    def _cold_sequence(self, theta, args):
        return _race.cold_sequence(self.ipopt, args, lambda m: self.initial_guess(theta, friction_margin=m),
                                   self._racer, lambda: self._race_board, self._budget_solver, self.solver,
                                   f"on {self.track.name}", OK_STATUSES)

    def coarse_ocp(self) -> "LapOCP | None":
        """The lap on the coarse grid of ``IpoptSettings.coarse_start`` (built on first use; None
        when the start is off or the coarse step would not be coarser than this grid's).

        Its step is ``coarse_start`` times this grid's, at most L/50 (the coarsest grid allowed);
        its track is this one with the curvature averaged over the coarse cells
        (:class:`~.transfer.CellAveragedTrack`); the car, aero model, route, regularisation and
        Ipopt settings are this OCP's, without the coarse start."""
        factor = float(self.ipopt.coarse_start or 0.0)
        if factor <= 1.0 or self.free_design:
            return None
        if self._coarse is None:
            from dataclasses import replace

            from winglap.ocp.solver.transfer import CellAveragedTrack

            h = min(factor * float(self.tr.h), float(self.track.length) / 50)
            if h <= 1.0001 * float(self.tr.h):
                return None
            self._coarse = LapOCP(CellAveragedTrack(self.track, h), h, self.model, self.car,
                                  ipopt=replace(self.ipopt, coarse_start=0.0), reg=self.tr.reg,
                                  aero_route="parameters" if self.parameter_route else "symbolic")
        return self._coarse

    def _coarse_cold(self, theta, args):
        """The coarse start (``IpoptSettings.coarse_start``): the cold solve of :meth:`coarse_ocp`,
        its solution carried onto this grid (:func:`~.transfer.transfer_warm`) and a warm solve
        from it (the warm solver, with its budget ``warm_fallback_after``).  ``stats["attempts"]``
        lists the coarse solve (``coarse_step``, its iterations on the coarse grid) and the fine
        one; ``iter_count`` counts this grid's iterations only.  Where the coarse solve fails the
        plain cold start follows, where the fine one does not converge within its budget as well
        (its iterations added); None when there is no coarse grid."""
        from winglap.ocp.solver.transfer import transfer_warm

        coarse = self.coarse_ocp()
        if coarse is None:
            return None
        rec = {"coarse_step": float(coarse.tr.h), "coarse_nodes": int(coarse.tr.N)}
        ctr = coarse.tr
        cargs = dict(args, lbx=ctr.lbx, ubx=ctr.ubx, lbg=ctr.lbg, ubg=ctr.ubg)  # the same parameter p
        try:
            csol, cstats = coarse._cold(theta, cargs)
            status, c_it = cstats.get("return_status"), int(cstats.get("iter_count", 0))
        except SolveError as e:
            status, c_it = e.status, int(e.stats.get("iter_count", 0))
        rec.update(status=status, iterations=c_it)
        if status not in OK_STATUSES:
            sol, stats = self._cold_sequence(theta, args)
            stats["attempts"] = [rec] + list(stats["attempts"])
            return sol, stats
        rec["coarse_objective"] = float(csol["f"]) * ctr.T_ref
        w = transfer_warm(coarse, Warm(*(np.array(csol[k]).ravel() for k in ("x", "lam_x", "lam_g"))), self)
        solver = self._warm()
        sol = solver(**dict(args, x0=w.x, lam_x0=w.lam_x, lam_g0=w.lam_g))
        stats = dict(solver.stats())
        fine = _race.attempt_record({"friction_margin": None, "start": "coarse solution"}, stats)
        if stats.get("return_status") in OK_STATUSES:
            stats.update(attempts=[rec, fine], iter_count=fine["iterations"])
            return sol, stats
        sol, stats = self._cold_sequence(theta, args)
        stats["attempts"] = [rec, fine] + list(stats["attempts"])
        stats["iter_count"] = int(stats["iter_count"]) + fine["iterations"]
        return sol, stats

    def _racer(self, k: int, last: bool):
        """Race entry k's solver: the budget solver's options (no budget if ``last``) and an
        iteration callback in slot k of the race's board (:class:`.race.Board`)."""
        if (k, last) not in self._racers:
            if self._race_board is None:
                self._race_board = _race.Board(2)
            nx, ng = self.tr.nlp["x"].numel(), self.tr.nlp["g"].numel()
            cb = _race.IterationCounter(f"lap_race_counter_{k}", nx, ng, self.tr.nlp["p"].numel())
            cb.board, cb.slot = self._race_board, k
            budget = {} if last else {"max_iter": int(self.ipopt.restart_after)}
            self._racers[(k, last)] = (self._variant(f"lap_race_{k}", budget, serial=True,
                                                     iteration_callback=cb), cb)
        return self._racers[(k, last)][0]

    def _variant(self, name: str, ipopt: dict, serial: bool = False, **opts):
        """Another Ipopt instance of this NLP: the OCP's options with ``ipopt`` overriding Ipopt's
        and ``opts`` CasADi's; ``serial``: its derivatives evaluated in one thread (a racer)."""
        ev = self.evaluators
        o = dict(ev.options_serial if serial else ev.options, **opts)
        o["ipopt"] = dict(o["ipopt"], **ipopt)
        return ca.nlpsol(name, "ipopt", ev.nlp, o)

    def _budget_solver(self):
        """The cold solver with ``max_iter`` = ``restart_after`` (for the abandoned starts)."""
        if self._budget is None:
            self._budget = self._variant("lap_budget", {"max_iter": int(self.ipopt.restart_after)})
        return self._budget

    def _warm(self):
        """A second Ipopt instance that starts from the given primal-dual point at a small barrier.

        With MUMPS it orders the KKT matrix by AMD without MUMPS's permutation and scaling pass
        (:data:`WARM_MUMPS`), which makes MUMPS's analysis, the largest fixed cost of a short
        warm solve, about ten times cheaper for the same iterates; the cold solves keep MUMPS's
        defaults, where the setting would change Ipopt's paths (docs/solver.md)."""
        if self._warm_solver is None:
            self._warm_solver = self._variant("lap_warm", self.warm_ipopt_options())
        return self._warm_solver

    def predicted_start(self, warm: Warm, theta) -> tuple[Warm, int] | None:
        """The warm start the tangential predictor makes from ``warm`` for design ``theta`` and its
        count of active-set changes, or None where there is no predictor (see :meth:`solve`)."""
        theta = self.space.validate(theta)
        return self._predict(warm, self.model.outputs(theta) if self.parameter_route else theta)

    def _predict(self, warm: Warm, p) -> tuple[Warm, int] | None:
        """The tangential predictor's start at parameter ``p`` and its count of active-set changes
        (see :class:`~winglap.ocp.sensitivity.Tangent`), or None (then the plain warm start): without
        ``IpoptSettings.warm_tangent``, for the simultaneous NLP, an external aero model, or a
        ``warm`` that does not say its parameter.  The factorisation the last gradient left is
        reused when ``warm`` is that solution (compared by value, so a copy shipped between
        processes counts); otherwise it is made here.  Either way the start is a function of ``warm`` and ``p`` alone, so a season's results do
        not depend on which process solved what before."""
        if not self.ipopt.warm_tangent or self.free_design or not self.hand_derivatives or warm.p is None:
            return None
        pred = self._sensitivity().tangent_at(warm.x, warm.p, warm.lam_g, warm.lam_x).predict(p)
        if pred is None:
            return None
        x, lam_x, lam_g, flips = pred
        return Warm(x, lam_x, lam_g, np.array(p, float)), flips

    def _warm_near(self):
        """The warm solver for a predicted start near the new solution: the barrier held at Ipopt's
        floor ``mu_min`` (monotone), where the previous solve ended, instead of the adaptive
        barrier's re-centring: for small design changes (at most ``tangent_max_flips``
        active-set changes) fewer iterations than the plain warm start; past that the linear
        model is off and a fixed tiny barrier crawls (``benchmarks/bench_warm_tangent.py``,
        docs/solver.md)."""
        if self._warm_near_solver is None:
            mu = float(self.ipopt.options().get("mu_min", 1e-11))
            self._warm_near_solver = self._variant(
                "lap_warm_near", dict(self.warm_ipopt_options(), mu_strategy="monotone", mu_init=mu))
        return self._warm_near_solver

    def warm_ipopt_options(self) -> dict:
        """The Ipopt options the warm re-solves add to the cold ones (``IpoptSettings.extra``
        overrides the MUMPS settings)."""
        linear = WARM_MUMPS if self.ipopt.uses_mumps() else {}
        return dict({k: v for k, v in linear.items() if k not in self.ipopt.extra},
                    warm_start_init_point="yes", mu_init=1e-6,
                    max_iter=int(self.ipopt.warm_fallback_after or self.ipopt.max_iter),
                    warm_start_bound_push=1e-9, warm_start_slack_bound_push=1e-9,
                    warm_start_mult_bound_push=1e-9)

    def _design_gradient(self, x, theta, sol) -> tuple[np.ndarray, np.ndarray]:
        """``(dT*/dtheta [s per unit], lam_p)``: the multiplier gradient of the objective, less the
        regularisation's share (see :mod:`winglap.ocp.sensitivity`); ``lam_p`` nlpsol's or, with
        ``own_lam_p``, from the parameter derivatives that share needs anyway."""
        correction = any(self.tr.reg)
        if self.own_lam_p:
            lam_p, dR = self._sensitivity().gradient(x, theta, self._last.lam_g, self._last.lam_x, correction)
        else:
            lam_p = np.array(sol["lam_p"]).ravel()
            dR = self._sensitivity().analyse(x, theta, self._last.lam_g, self._last.lam_x)[0] \
                if correction else 0.0
        return (-lam_p - dR) * self.tr.T_ref, lam_p

    def design_hessian(self) -> np.ndarray:
        """d2T*/dtheta2 [s per unit^2] at the last solution (fixed-design OCP).

        The reduced Hessian of the optimal objective from one factorisation of the
        primal-dual KKT matrix (:mod:`winglap.ocp.sensitivity`), times T_ref.  It leaves out
        the second-order share of the small regularisation: it is the Hessian of the optimal
        objective (lap time plus regularisation).  On synthetic-3100 (baseline, ds 2 and 8,
        steps of 0.5-4 % of the range) central differences of the objective's gradient
        agree with its columns to 2e-5 - 1e-2, differences of the lap time's gradient to
        1-15 %: the share left out is of that size.  It is the model Hessian of the
        trust-region Newton steps on the design, whose gradient (the lap time's) is exact.
        """
        if self.free_design or not self.hand_derivatives or self._last is None:
            raise RuntimeError("design_hessian needs a solved fixed-design OCP with symbolic aero")
        if self.parameter_route:
            if self.external:
                raise RuntimeError(f"design_hessian: aero model {self.model.name!r} is an external solver "
                                   "without second derivatives, so d2T/dtheta2 is not available; "
                                   "output_hessian() gives the Hessian in the wing values (CLA, CDA, x_CoP)")
            # chain rule: J' H_aa J + sum_i dJ/da_i hess(a_i), the wing's curvature from its AD
            theta = self._last_theta
            Jw = self.model.jacobian(theta)
            return Jw.T @ self._reduced_hessian() @ Jw + self.model.output_curvature(theta, self._last_dJ_da)
        return self._reduced_hessian()

    def output_hessian(self) -> np.ndarray:
        """Parameter route: the Hessian in the wing values a = (CLA, CDA, x_CoP) (3 x 3, s per
        unit^2) at the last solution: the reduced Hessian of the NLP in its parameters, the optimal
        objective's (without the regularisation's second-order share), as :meth:`design_hessian`."""
        if not self.parameter_route or self._last is None:
            raise RuntimeError("output_hessian needs a solved OCP on the parameter route "
                               "(an external or vlm aero model)")
        return self._reduced_hessian()

    def _sensitivity(self) -> RegularisationSensitivity:
        """The adjoint machinery of the gradient and the design Hessian, built on first use."""
        if self._sens is None:
            self._sens = RegularisationSensitivity(self.tr, self.evaluators.threaded)
        return self._sens

    def _reduced_hessian(self) -> np.ndarray:
        last = self._last
        _, H = self._sensitivity().analyse(last.x, self._last_p, last.lam_g, last.lam_x, hessian=True)
        return H * self.tr.T_ref

    def _design_gradient_free(self) -> np.ndarray:
        """For the simultaneous NLP: dT/dtheta is the reduced gradient on the design block
        (the design-bound multipliers, rescaled from normalised to physical units)."""
        lam = self._last.lam_x[design_offset(self.tr.N):]
        return -lam * self.tr.T_ref / (self.space.high - self.space.low)

    def _worst_violation(self, x: np.ndarray, theta: np.ndarray):
        gfun = ca.Function("g", [self.tr.nlp["x"], self.tr.nlp["p"]], [self.tr.nlp["g"]])
        g = np.array(gfun(x, [] if self.free_design else theta)).ravel()
        viol = np.maximum(self.tr.lbg - g, 0) + np.maximum(g - self.tr.ubg, 0)
        i = int(np.nanargmax(np.where(np.isfinite(viol), viol, np.inf)))
        name, s_w = self.tr.constraint_location(i)
        return name, s_w, float(viol[i])

    def _result(self, x, theta, grad, stats, wall, warm) -> LapResult:
        tr = self.tr
        X, U, _ = tr.unpack(x)
        aero = self.model.car(theta, self.car)
        aero3 = np.array([float(aero.CLA), float(aero.CDA), float(aero.beta_f)])
        out = np.array(self._out_fun.map(tr.N)(X, U, tr.kappa[None, :], aero3))
        traces = {k: out[i] for i, k in enumerate(self._out_keys)}
        dt_ds = traces.pop("dt_ds")
        lap = float(tr.h * dt_ds.sum())
        t = np.concatenate([[0.0], np.cumsum(0.5 * tr.h * (dt_ds + np.roll(dt_ds, -1)))[:-1]])
        px, py = self.track.xy_at(tr.s, X[0])
        traces.update(s=tr.s, t=t, x=px, y=py, n=X[0], xi=X[1], vx=X[2], vy=X[3], r=X[4],
                      v=np.hypot(X[2], X[3]), delta=U[0], Fx=U[1], kappa=tr.kappa,
                      power_use=traces["power"] / self.car.wheel_power)
        return LapResult(
            track=self.track.name, model=self.model.name, ds=tr.h, n_nodes=tr.N,
            lap_time=lap, design=np.asarray(theta, float), design_names=self.space.names,
            dT_dtheta=grad, status=stats["return_status"], iterations=int(stats["iter_count"]),
            solve_wall_s=wall, build_wall_s=self.build_s, warm_start=warm,
            wing=self.model.wing_values(theta),
            car_aero={"CLA": aero3[0], "CDA": aero3[1], "beta_f": aero3[2]},
            traces=traces, free_design=self.free_design,
        )


def solve_lap(track, theta=None, ds: float = 2.0, model: str | AeroModel = DEFAULT_LAP_MODEL,
              car: CarParams | None = None, **kw) -> LapResult:
    """One cold solve: build the NLP and solve it (``solve_wall_s`` includes the build)."""
    ocp = LapOCP(track, ds, model, car, **kw)
    res = ocp.solve(theta)
    res.solve_wall_s += ocp.build_s
    return res
