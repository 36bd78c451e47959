"""The tangential predictor of a solution of the lap NLP (sIPOPT's first-order update of the
primal-dual point with the NLP parameter), the warm start of a re-solve at a nearby design."""
from __future__ import annotations

import numpy as np

from winglap.ocp.sensitivity.kkt import bound_sigma


class Tangent:
    """The first-order change of a solution with the NLP parameter (sIPOPT's predictor).

    At a solution ``(x, lam_g, lam_x)`` of the barrier problem the primal-dual point moves
    with the parameter as ``K [dx; dlam_g] = -B dp`` (the KKT matrix ``K`` and ``B = [L_xp;
    g_p]`` of :meth:`.gradient.RegularisationSensitivity.analyse`), and the bound multipliers, which
    ``K`` has eliminated into ``Sigma_x``, as ``dlam_x = Sigma_x dx`` (for a lower bound
    ``lam_x = -z`` with ``z (x - lb) = mu``; for an upper one ``lam_x = z`` with ``z (ub - x)
    = mu``).  The gradient factorises ``K`` anyway, so a prediction costs one solve with
    it.

    The linear model does not know where the active set changes: a variable it moves past
    a bound is put on the bound (Ipopt pushes it inside) and a bound or inequality
    multiplier it moves through zero keeps its sign at a thousandth of its size (the
    constraint is leaving the active set).  :meth:`predict` counts those sign changes:
    the larger the count, the further the new solution is from the linear model.
    """

    def __init__(self, tr, lu, B: np.ndarray, x, p, lam_x, lam_g):
        self.tr, self.lu, self.B = tr, lu, B
        # copies: the tangent is found again by value (:meth:`matches`)
        self.x, self.p, self.lam_x, self.lam_g = (np.array(a, float) for a in (x, p, lam_x, lam_g))
        self._sig_x = np.where(tr.lbx == tr.ubx, 0.0, bound_sigma(tr, self.x, self.lam_x))
        self._ineq = tr.lbg != tr.ubg

    def matches(self, x, p, lam_x, lam_g) -> bool:
        """Whether this is the tangent at that point (by value)."""
        return all(np.array_equal(a, b) for a, b in ((self.x, x), (self.p, np.asarray(p, float)),
                                                      (self.lam_x, lam_x), (self.lam_g, lam_g)))

    def predict(self, p) -> tuple[np.ndarray, np.ndarray, np.ndarray, int] | None:
        """``(x, lam_x, lam_g, sign changes)`` predicted at parameter ``p``; None if the linear
        solve is not finite (a singular KKT matrix)."""
        tr, nx = self.tr, self.x.size
        dz = -self.lu.solve(self.B @ (np.asarray(p, float) - self.p))
        if not np.all(np.isfinite(dz)):
            return None
        dx, dl = dz[:nx], dz[nx:]
        x = np.clip(self.x + dx, tr.lbx, tr.ubx)
        lam_x = self.lam_x + self._sig_x * dx
        flip_x = np.sign(lam_x) != np.sign(self.lam_x)
        lam_x = np.where(flip_x, 1e-3 * self.lam_x, lam_x)
        lam_g = self.lam_g + dl
        flip_g = self._ineq & (np.sign(lam_g) != np.sign(self.lam_g))
        lam_g = np.where(flip_g, 1e-3 * self.lam_g, lam_g)
        return x, lam_x, lam_g, int(flip_x.sum() + flip_g.sum())
