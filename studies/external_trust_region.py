"""Lap-optimal wing with few calls of an expensive external wing solver (trust region on a local model).

With an external solver (:class:`winglap.aero.callback.ExternalAeroModel`) the cost
sits in the wing, not in the lap: a CFD run per design against a lap OCP of
about a second.  The plain outer loop (:func:`winglap.studies.optimise.lap_optimal_outer`)
calls the wing solver at every lap solve (a value and a Jacobian).  This
module spends lap solves instead of wing calls:

    T(theta) = T_lap(a(theta)),   a = (CLA, CDA, x_CoP) of the wing,

where ``T_lap`` is the lap OCP in the wing values (cheap, exact, with its
exact gradient dT/da and Hessian d2T/da2 from the multipliers,
:class:`~winglap.aero.callback.WingOutputModel`) and ``a(theta)`` the expensive
solver.  Around an accepted centre ``z_c`` (normalised design) the wing is
replaced by a local model

    m_i(z) = a_i(z_c) + G_c,i . s + 1/2 s' B_i s,      s = z - z_c,

with the solver's value and Jacobian at the centre (exact to first order) and
curvatures ``B_i`` fitted to all the calls made so far (Jacobians at earlier
centres, values at rejected trials): the smallest symmetric ``B_i`` -- in
entries scaled by how much each Jacobian column has been seen to change,
see :func:`fit_curvatures` -- that reproduces them in least squares (the
``quadratic`` model; with ``model="linear"`` ``B_i = 0``).  Each iteration then

1. minimises ``T_lap(m(z))`` over the design box intersected with the trust
   region ``|z - z_c|_inf <= radius`` -- with the *real* lap OCP, by the
   projected trust-region Newton loop of :func:`winglap.studies.optimise.trust_region_newton`
   (gradient ``dm/dz' dT/da``, Hessian ``dm/dz' d2T/da2 dm/dz + sum_i dT/da_i
   B_i``), lap solves only;
2. calls the wing solver once at the trial design, solves the lap there and
   compares the actual decrease with the predicted one (``rho``);
3. accepts the trial if ``rho > eta`` (and only then asks for the Jacobian
   there, one more call), grows the radius after a good step that reached
   the boundary, shrinks it after a poor one.

Safeguards, each met in development runs: (a) the fitted curvature can put the
model's optimum at the centre while the exact gradient says there is more to
gain (it stopped 0.03-0.05 s above the optimum with the unscaled fit): then
that step is taken with the linear wing model (``B = 0``, first-order exact);
(b) after a rejected trial whose wing values the curvatures predicted worse
than the linear model would have, the linear model is used until the next
accepted step; (c) rejections that shrink the radius below ``xtol`` with the
curvatures in use restart it at ``4 xtol`` with the linear model; only with
the linear model is a radius below ``xtol`` taken as convergence.

It stops when the projected gradient at the centre (exact: the solver's
Jacobian times dT/da) is below ``gtol`` (default 1e-3 s per design range: no
variable gains more than 1e-5 s from a 1e-2 move, the resolution the
comparisons of optima use, see :func:`lap_sensitivity`), when the model step
predicts less than ``min_gain_s`` (1e-6 s; below that an interior variable
whose 1e-2 move is worth 1e-5 s is within about 3e-3 of its optimum) from
inside the region, or when the radius falls below ``xtol`` as in (c).  A
small model step alone is not taken as convergence: a fitted curvature that
is too large in some direction also gives small steps.  Since the model is
exact to first order at every centre, this is a first-order-consistent
trust-region method and converges to a stationary point of the true lap time
(a local one, like every loop here).

The counts of solver calls are those of the model (:class:`~aero.callback.CallCounts`).
"""
from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from winglap.aero.callback import CallCounts, ExternalAeroModel

from winglap.studies.optimise import projected_gradient, trust_region_newton
from winglap.ocp.solver.lap import LapOCP, SolveError


# -- the local model of the wing ------------------------------------------------
def _triu_index(n: int) -> np.ndarray:
    idx = -np.ones((n, n), dtype=int)
    k = 0
    for i in range(n):
        for j in range(i, n):
            idx[i, j] = idx[j, i] = k
            k += 1
    return idx


def fit_curvatures(zc: np.ndarray, ac: np.ndarray, Gc: np.ndarray, data, rcond: float = 1e-10,
                   scaled: bool = True) -> np.ndarray:
    """Curvatures ``B`` (3, n, n) of the local wing model at the centre from earlier calls.

    ``data``: ``(z, a, G)`` of earlier calls (``G`` the normalised Jacobian, or
    ``None`` for a value-only call).  A point with a Jacobian gives ``B_i s =
    G_i - G_c,i`` (n equations), a value ``s' B_i s = 2 (a_i - a_c,i - G_c,i s)``
    (one equation, divided by ``|s|`` so that both kinds weigh alike).  Per
    output ``i``, the least-squares solution of smallest norm in the scaled
    entries ``beta_kl = B_kl / sqrt(c_k c_l)``, where ``c_k`` is how fast column
    ``k`` of that output's Jacobian has been seen to change (max over the calls
    of ``|G_k - G_c,k| / |s|``; ``scaled=False``: ``c = 1``, the plain
    minimum-norm fit).  The scaling keeps curvature off variables whose
    Jacobian column has not been seen to change (an output linear in a
    variable gets no curvature in it from steps that moved it together with
    curved ones), and zero curvature remains in directions the calls have not
    explored.
    """
    n = zc.size
    idx = _triu_index(n)
    m = idx.max() + 1
    iu, ju = np.triu_indices(n)
    rows, rhs = [], []
    c = np.zeros((3, n))
    for z, a, G in data:
        s = np.asarray(z, float) - zc
        ns = np.linalg.norm(s)
        if ns < 1e-12:
            continue
        if G is not None:
            c = np.maximum(c, np.abs(G - Gc) / ns)
            for k in range(n):  # (B s)_k = sum_l B_kl s_l
                r = np.zeros(m)
                np.add.at(r, idx[k], s)
                rows.append(r)
                rhs.append(G[:, k] - Gc[:, k])
        r = np.zeros(m)  # s' B s = sum_kl B_kl s_k s_l
        np.add.at(r, idx.ravel(), np.outer(s, s).ravel())
        rows.append(r / ns)
        rhs.append(2.0 * (np.asarray(a, float) - ac - Gc @ s) / ns)
    B = np.zeros((3, n, n))
    if not rows:
        return B
    A, R = np.array(rows), np.array(rhs)
    for i in range(3):
        if scaled:
            if not np.any(c[i] > 0):  # this output's Jacobian never changed: linear in the data
                continue
            d = np.sqrt(c[i][iu] * c[i][ju])  # B_kl = d_kl beta_kl
        else:
            d = np.ones(m)
        coef = d * np.linalg.lstsq(A * d[None, :], R[:, i], rcond=rcond)[0]
        B[i] = coef[idx]
    return B


@dataclass
class LocalWingModel:
    """``m(z) = a_c + G_c s + 1/2 [s' B_i s]_i`` and its Jacobian ``dm/dz``."""

    zc: np.ndarray
    ac: np.ndarray
    Gc: np.ndarray  # (3, n) per unit of normalised design
    B: np.ndarray  # (3, n, n)

    def value(self, z) -> np.ndarray:
        s = np.asarray(z, float) - self.zc
        return self.ac + self.Gc @ s + 0.5 * np.einsum("k,ikl,l->i", s, self.B, s)

    def jacobian(self, z) -> np.ndarray:
        s = np.asarray(z, float) - self.zc
        return self.Gc + np.einsum("ikl,l->ik", self.B, s)


# -- the optimiser ------------------------------------------------------------------
@dataclass
class TRIteration:
    """One outer iteration: a trial design, one wing call there (and a Jacobian if accepted)."""

    iteration: int
    z_trial: np.ndarray
    lap_centre: float
    lap_model: float  # lap time at the model's wing values at the trial (the prediction)
    lap_trial: float  # lap time at the solver's wing values at the trial
    rho: float
    accepted: bool
    radius: float  # radius used for this trial
    step_inf: float
    model_error: np.ndarray  # solver minus model wing values at the trial
    inner_solves: int
    calls_total: int  # wing-solver calls so far (a Jacobian call counted as one)
    wall_s: float

    def as_dict(self) -> dict:
        return {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in self.__dict__.items()}


@dataclass
class TrustRegionResult:
    theta: np.ndarray
    lap: float
    result: object  # LapResult at the optimum (through the external model: dT/dtheta included)
    iterations: list
    calls: CallCounts  # wing-solver calls of this run
    n_lap_solves: int  # lap OCP solves (model points and real ones)
    wall_s: float
    message: str
    radius: float


def lap_optimal_trust_region(ocp: LapOCP, theta0=None, *, radius: float = 0.25, max_radius: float = 1.0,
                             max_iter: int = 60, gtol: float = 1e-3, min_gain_s: float = 1e-6,
                             xtol: float = 1e-3, eta: float = 0.1, model: str = "quadratic",
                             inner_max_solves: int = 20, scaled_fit: bool = True, progress: bool = True,
                             on_iteration: Callable | None = None) -> TrustRegionResult:
    """Minimise the lap time over the design box with few calls of the external wing solver.

    ``ocp`` is a :class:`LapOCP` built with an :class:`~aero.callback.ExternalAeroModel`;
    the lap solves use a twin OCP in the wing values (same track, grid, car,
    Ipopt settings and regularisation).  ``radius`` is the initial trust
    radius (max norm, normalised design; at most ``max_radius``), ``model``
    ``"quadratic"`` (fitted curvatures, :func:`fit_curvatures` with
    ``scaled=scaled_fit``) or ``"linear"``; ``eta`` the acceptance threshold
    of the ratio test; ``inner_max_solves`` the lap solves one model
    minimisation may take.  Stops (module docstring): projected gradient
    below ``gtol`` [s per design range], a model step inside the region
    predicting less than ``min_gain_s``, the radius below ``xtol`` with the
    linear model, or ``max_iter`` iterations.  ``on_iteration(TRIteration)``
    is called after every outer iteration.

    Every wing call goes through ``ocp.model`` (counted there); the result's
    ``calls`` are this run's.  Returns the centre with the lowest lap time
    (the last accepted one) and its :class:`~winglap.ocp.solver.results.LapResult` through
    ``ocp`` (with ``dT/dtheta``; no extra call: value and Jacobian are cached).
    """
    ext = ocp.model
    if not isinstance(ext, ExternalAeroModel):
        raise TypeError("lap_optimal_trust_region needs a LapOCP built with an ExternalAeroModel "
                        f"(got aero model {ext.name!r}); for symbolic models use lap_optimal_newton")
    if model not in ("quadratic", "linear"):
        raise ValueError(f"model must be 'quadratic' or 'linear', got {model!r}")
    sp = ext.space
    n = len(sp)
    t0 = time.perf_counter()
    calls0 = ext.calls.copy()
    lap_ocp = LapOCP(ocp.track, ocp.ds, model=ext.parameter_model(), car=ocp.car, ipopt=ocp.ipopt,
                     reg=ocp.tr.reg)
    n_lap = 0

    def lap_at(a, warm):
        """Lap time, dT/da, the Warm start and dJ/da at wing values ``a`` (one lap solve, a cold retry)."""
        nonlocal n_lap
        n_lap += 1
        try:
            res = lap_ocp.solve(a, warm=warm) if warm is not None else lap_ocp.solve(a)
        except SolveError:
            if warm is None:
                raise
            n_lap += 1
            res = lap_ocp.solve(a)  # cold retry; a second failure propagates
        return res.lap_time, res.dT_dtheta, lap_ocp.last_solution, res.dJ_dtheta

    def theta_of(z):
        return sp.denormalise(np.clip(z, 0.0, 1.0))

    z = sp.normalise(sp.baseline if theta0 is None else sp.validate(theta0))
    a_c = ext.outputs(theta_of(z))
    G_c = ext.jacobian_normalised(theta_of(z))
    T_c, ga_c, warm_c, gJ_c = lap_at(a_c, None)
    H_c = lap_ocp.design_hessian()  # d2T/da2 at the centre
    data = [(z.copy(), a_c.copy(), G_c.copy())]
    iterations: list[TRIteration] = []
    message = "maximum number of iterations reached"

    def say(msg):
        if progress:
            print(msg, file=sys.stderr, flush=True)

    say(f"  start: lap {T_c:.5f} s, {(ext.calls - calls0).total} wing calls")
    curved = model == "quadratic"  # use the fitted curvatures (off after they mispredicted a rejected trial)
    for it in range(1, max_iter + 1):
        g_c = G_c.T @ ga_c
        T_before = T_c
        pg = projected_gradient(z, g_c)
        if np.abs(pg).max() < gtol:
            message = f"projected gradient below {gtol:g} s per design range"
            break
        if radius < xtol:
            if curved:  # rejections with the fitted curvatures: retry with the first-order model
                curved, radius = False, 4 * xtol
                say(f"  iter {it:3d}: radius below {xtol:g} with fitted curvatures; linear wing model, "
                    f"radius -> {radius:.3g}")
            else:
                message = f"trust radius below {xtol:g} (converged to the solver's accuracy)"
                break
        lo, hi = np.maximum(z - radius, 0.0), np.minimum(z + radius, 1.0)
        w = hi - lo
        u0 = (z - lo) / w
        inner_start = n_lap

        def minimise_model(B):
            """Minimise T_lap(m(z)) in the region with the real lap OCP (lap solves only)."""
            local = LocalWingModel(z.copy(), a_c.copy(), G_c.copy(), B)
            state = {"warm": warm_c, "failed": 0}

            def evaluate(u):
                zz = lo + np.clip(u, 0.0, 1.0) * w
                if np.array_equal(u, u0):  # the centre: m = a_c, already solved
                    T, ga, warm, Haa, gJ = T_c, ga_c, warm_c, H_c, gJ_c
                else:
                    try:
                        T, ga, warm, gJ = lap_at(local.value(zz), state["warm"])
                        Haa = lap_ocp.design_hessian()
                    except (SolveError, ValueError) as exc:  # the model's wing values may be unsolvable
                        state["failed"] += 1
                        return math.nan, np.zeros(n), np.zeros((n, n)), str(exc)
                M = local.jacobian(zz)
                g = M.T @ ga
                H = M.T @ Haa @ M + np.einsum("i,ikl->kl", gJ, B)  # Haa is of J = T + regularisation
                return T, g * w, H * np.outer(w, w), {"warm": warm, "T": T}

            def accept(tok):
                state["warm"] = tok["warm"]

            # min_gain=-inf: never stop on the step's own prediction.  The Hessian of T(m(z)) is
            # rank-deficient and indefinite, so projected steps predict tiny gains far from the
            # model's minimum; the cheap inner loop stops on gtol / xtol instead.
            # gtol in the inner coordinates u = (z - lo) / w: a projected gradient below gtol / 10
            # per unit of z, for the narrowest variable
            inner = trust_region_newton(evaluate, u0, accept=accept, max_evals=inner_max_solves,
                                        gtol=0.1 * gtol * float(w.min()), radius=math.sqrt(n),
                                        min_gain=-math.inf, xtol=1e-6)
            z_t = lo + np.clip(inner.z, 0.0, 1.0) * w
            warm_t = inner.token["warm"] if isinstance(inner.token, dict) else warm_c
            return local, z_t, inner.value, warm_t, state["failed"]

        B = fit_curvatures(z, a_c, G_c, data, scaled=scaled_fit) if curved else np.zeros((3, n, n))
        local, z_t, T_model, warm_model, failed = minimise_model(B)
        step_inf = float(np.abs(z_t - z).max())
        pred = T_c - T_model
        if B.any() and step_inf < 0.99 * radius and pred <= min_gain_s:
            # the fitted curvature puts the model's optimum at the centre although the exact
            # gradient (>= gtol here) says there is more to gain: a curvature fitted too large in
            # some direction does that.  Fall back to the linear wing model (first-order exact) for
            # this step; its trial brings the data that corrects the fit.
            local, z_t, T_model, warm_model, failed = minimise_model(np.zeros_like(B))
            step_inf = float(np.abs(z_t - z).max())
            pred = T_c - T_model
            say(f"  iter {it:3d}: fitted curvature contradicts the gradient; linear wing model for this step")
        inner_solves = n_lap - inner_start
        if step_inf == 0.0 and failed:
            # no model point could be solved: not convergence, a region too large for the model
            radius = 0.25 * radius
            say(f"  iter {it:3d}: the lap could not be solved at the model's wing values, radius -> {radius:.3g}")
            continue
        if step_inf < 0.99 * radius and pred <= min_gain_s:
            # the model's minimiser lies inside the region and gains nothing the lap solver can
            # resolve.  (A small model step alone is no proof of convergence: a fitted curvature
            # that is too large in some direction also gives small steps.)
            message = f"the model step predicts less than {min_gain_s:g} s"
            say(f"  iter {it:3d}: {message}")
            break
        if pred <= 0.0:  # cannot happen with an exact centre gradient unless the lap solves are noisy
            radius = 0.25 * max(step_inf, radius)
            say(f"  iter {it:3d}: no predicted decrease, radius -> {radius:.3g}")
            continue
        a_t = ext.outputs(theta_of(z_t))
        try:
            T_t, ga_t, warm_t, gJ_t = lap_at(a_t, warm_model)
            H_t = lap_ocp.design_hessian()
        except SolveError:
            T_t = math.nan
        rho = (T_c - T_t) / pred if math.isfinite(T_t) else -math.inf
        accepted = rho > eta
        r_used = radius
        if accepted:
            G_t = ext.jacobian_normalised(theta_of(z_t))
            data.append((z_t.copy(), a_t.copy(), G_t.copy()))
            z, a_c, G_c, T_c, ga_c, warm_c, H_c, gJ_c = z_t, a_t, G_t, T_t, ga_t, warm_t, H_t, gJ_t
            curved = model == "quadratic"
            if rho > 0.75 and step_inf > 0.8 * radius:
                radius = min(2.0 * radius, max_radius)
            elif rho < 0.25:
                radius = 0.5 * step_inf
        else:
            data.append((z_t.copy(), a_t.copy(), None))
            radius = 0.25 * step_inf
            if B.any():
                # did the curvatures make the prediction worse than the first-order model would have?
                # (errors of the wing values weighted by dT/da: what they cost in lap time)
                s_t = z_t - z
                err_q = abs(ga_c @ (a_t - local.value(z_t)))
                err_l = abs(ga_c @ (a_t - a_c - G_c @ s_t))
                if err_q > err_l:
                    curved = False
                    say(f"  iter {it:3d}: fitted curvatures mispredicted the trial "
                        f"({err_q:.2e} s against {err_l:.2e} s linear): linear wing model until the next accept")
        rec = TRIteration(iteration=it, z_trial=z_t.copy(), lap_centre=float(T_before),
                          lap_model=float(T_model), lap_trial=float(T_t), rho=float(rho), accepted=bool(accepted),
                          radius=float(r_used), step_inf=step_inf, model_error=a_t - local.value(z_t),
                          inner_solves=inner_solves, calls_total=(ext.calls - calls0).total,
                          wall_s=time.perf_counter() - t0)
        iterations.append(rec)
        if on_iteration is not None:
            on_iteration(rec)
        say(f"  iter {it:3d}: lap {T_t:.5f} s (model {T_model:.5f}) rho {rho:+.3f} "
            f"{'accepted' if accepted else 'rejected'}  step {step_inf:.3f}  radius {r_used:.3f} -> {radius:.3f}  "
            f"{inner_solves} lap solves  {(ext.calls - calls0).total} wing calls  {rec.wall_s:.1f} s")

    theta = theta_of(z)
    final = ocp.solve(theta, warm=warm_c)  # the result through the external model (cached: no new call)
    n_lap += 1
    return TrustRegionResult(theta=theta, lap=final.lap_time, result=final, iterations=iterations,
                             calls=ext.calls - calls0, n_lap_solves=n_lap, wall_s=time.perf_counter() - t0,
                             message=message, radius=radius)


def lap_sensitivity(grad_z, hess_z, step: float = 1e-2) -> np.ndarray:
    """Lap-time change [s] from moving each normalised design variable by ``step`` alone.

    ``|g_j| step + |H_jj| step^2 / 2`` with the gradient and the Hessian per unit
    of normalised design at an optimum.  A variable whose value is below the
    lap solver's and the optimisers' resolution (~1e-5 s) cannot be located to
    ``step`` by any optimiser: comparisons of optima leave it out.
    """
    g = np.abs(np.asarray(grad_z, float))
    h = np.abs(np.diag(np.asarray(hess_z, float)))
    return g * step + 0.5 * h * step ** 2
