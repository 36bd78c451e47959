"""The settings and data of a lap solve: Ipopt's options and the restart, race, warm-start and
thread policies (:class:`IpoptSettings`), a primal-dual point to start from (:class:`Warm`),
and the error a solve that does not converge raises (:class:`SolveError`)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from winglap.ocp.solver.levelkkt import default_linear_solver as _default_linear_solver
from winglap.ocp.solver.levelkkt import ipopt_linear_options

OK_STATUSES = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


class SolveError(RuntimeError):
    """Ipopt did not converge; carries the status and the worst violation's place."""

    def __init__(self, msg: str, status: str, s_worst: float | None, stats: dict | None = None):
        super().__init__(msg)
        self.status = status
        self.s_worst = s_worst
        self.stats = stats or {}


@dataclass
class IpoptSettings:
    """Ipopt's options for a lap solve and the OCP's policies around it (restarts, racing,
    warm starts, threads); ``extra`` overrides any Ipopt option."""

    tol: float = 1e-9
    acceptable_tol: float = 1e-6
    max_iter: int = 3000
    mu_strategy: str = "adaptive"
    print_level: int = 0
    # "levelkkt" (winglap's level-set LDL^T behind Ipopt's MA27 interface, the default; MUMPS where
    # it cannot be compiled), "mumps", or any linear solver Ipopt knows (winglap.ocp.solver.levelkkt)
    linear_solver: str = field(default_factory=_default_linear_solver)
    extra: dict = field(default_factory=dict)
    # cold starts: abandon a start after this many iterations and try the next guess
    # (0 disables restarts); the friction margins of the next guesses' speed profiles
    restart_after: int = 300
    restart_margins: tuple = (0.75, 0.6)
    # the friction margin of the first cold guess's quasi-steady speed profile
    guess_margin: float = 0.9
    # the line the cold guesses follow: "min-curvature" (the least-bending line through the
    # track's width) or "centre" (winglap.ocp.solver.guess)
    guess_line: str = "min-curvature"
    # the adaptive barrier's globalization (Ipopt's adaptive_mu_globalization): "never-monotone-mode"
    # keeps the barrier adaptive throughout; Ipopt's default, "obj-constr-filter", falls back to a
    # fixed barrier when progress stalls, where cold lap solves sat for up to 200 iterations
    # (docs/solver.md, "The guess's line and the barrier's globalization")
    mu_globalization: str = "never-monotone-mode"
    # cold starts from a coarse grid: solve the lap cold at coarse_start times the grid step (on the
    # curvature averaged over the coarse cells), carry its primal-dual solution onto this grid and
    # solve warm from it; the plain cold start if either does not converge within its budget
    # (0: off; docs/solver.md, "The coarse start")
    coarse_start: float = 0.0
    # warm starts: after this many iterations without convergence, solve cold instead (0: never)
    warm_fallback_after: int = 100
    # warm starts: from the tangential predictor (winglap.ocp.sensitivity.Tangent, the first-order update of
    # the primal-dual point for the design change) with the barrier held at its floor, when the
    # predictor changes the sign of at most tangent_max_flips multipliers (active-set changes);
    # otherwise, or with warm_tangent=False, from the previous point as it is (adaptive barrier)
    warm_tangent: bool = True
    tangent_max_flips: int = 5
    # race the first two cold guesses on two cores (None: when a core is free, see
    # winglap.ocp.solver.race)
    race: bool | None = None
    # threads evaluating the node functions in solves that do not race (None: the usable cores,
    # at most 4; see winglap.ocp.solver.race.eval_threads)
    threads: int | None = None

    def uses_mumps(self) -> bool:
        """Whether the solves factorise with MUMPS (chosen, or the level-set solver's fallback)."""
        return self.options()["linear_solver"] == "mumps"

    def options(self) -> dict:
        """The Ipopt options of a cold solve."""
        o = {
            "tol": self.tol,
            "acceptable_tol": self.acceptable_tol,
            "acceptable_iter": 10,
            "max_iter": self.max_iter,
            "mu_strategy": self.mu_strategy,
            "print_level": self.print_level,
            "sb": "yes",
        }
        o.update(ipopt_linear_options(self.linear_solver))
        if self.mu_strategy == "adaptive":
            o["adaptive_mu_globalization"] = self.mu_globalization
        o.update(self.extra)
        return o


#: MUMPS for the warm re-solves: AMD ordering, no maximum-transversal permutation, no scaling
#: (MUMPS's analysis of a short warm solve about ten times faster; see docs/solver.md)
WARM_MUMPS = {"mumps_pivot_order": 0, "mumps_permuting_scaling": 0, "mumps_scaling": 0}


@dataclass
class Warm:
    """A previous solution to start from (primal and dual); ``p``: the NLP parameter it was
    solved at (None if unknown: then no tangential predictor, see
    :meth:`~winglap.ocp.solver.lap.LapOCP.solve`)."""

    x: np.ndarray
    lam_x: np.ndarray
    lam_g: np.ndarray
    p: np.ndarray | None = None
