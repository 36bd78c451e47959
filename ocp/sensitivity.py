"""The exact design gradient of the lap time from the NLP multipliers.

The NLP minimises ``J = T / T_ref + R`` where ``R`` is the small control-rate
regularisation.  At the optimum the envelope theorem gives ``dJ*/dp =
-lam_p`` (CasADi's sign convention: ``lam_p`` is the multiplier of the
parameter, ``L = f + lam_g' g + lam_x' x``): that is the multiplier gradient,
one solve, no finite differences.  The lap time is ``T* = T_ref (J* - R*)``,
so

    dT*/dp = T_ref * (-lam_p - dR*/dp),

and the (small) regularisation term ``dR*/dp = grad_x R . dx*/dp`` is the
parametric sensitivity of the primal solution, obtained here by one adjoint
solve with the primal-dual KKT matrix at Ipopt's final iterate (the system
Ipopt factorises, as in sIPOPT).  Without this correction the
gradient would be that of ``J``, off by about 0.2 % on ``synthetic-3100``.
"""
from __future__ import annotations

import casadi as ca
import numpy as np
import scipy.sparse as sps
import scipy.sparse.linalg as spla

from .derivatives import blocks_to_rows



def _csc(M) -> sps.csc_matrix:
    M = ca.DM(M)
    sp = M.sparsity()
    colind, row = np.array(sp.colind()), np.array(sp.row())
    return sps.csc_matrix((np.array(M.nonzeros()), row, colind), shape=M.shape)


class _Permuted:
    """``solve`` of K through the LU of ``K[order][:, order]``."""

    def __init__(self, lu, order: np.ndarray):
        self._lu, self._order = lu, order

    def solve(self, b: np.ndarray) -> np.ndarray:
        b = np.asarray(b, float)
        y = np.empty_like(b)
        y[self._order] = self._lu.solve(b[self._order])
        return y


class RegularisationSensitivity:
    """Builds (once per NLP) the pieces of the adjoint solve for ``dR*/dp``."""

    def __init__(self, tr, derivs: dict):
        self.tr = tr
        self._derivs = derivs

    def _mixed(self, x, p, lam_g):
        """d(grad_x L)/dp (7N x np) and dg/dp (8N x np), through the 3 car-aero values."""
        N = self.tr.N
        Lxa, ga, a_p = (np.array(ca.DM(m).full()) for m in self._derivs["_dp"](x, p, 1.0, lam_g))
        return blocks_to_rows(Lxa, 7, N) @ a_p, blocks_to_rows(ga, 8, N) @ a_p

    def grad_R(self, x: np.ndarray) -> np.ndarray:
        tr = self.tr
        W = x[: 7 * tr.N].reshape((7, tr.N), order="F")
        g = np.zeros_like(W)
        for row, r in ((5, tr.reg[0]), (6, tr.reg[1])):
            if r:
                u = W[row]
                g[row] = 2 * r * (2 * u - np.roll(u, 1) - np.roll(u, -1))
        return g.ravel(order="F")

    def kkt_matrix(self, x, p, lam_g, lam_x) -> sps.csc_matrix:
        """The primal-dual KKT matrix at the final interior-point iterate, as sIPOPT uses it.

        Bounds enter as ``Sigma_x = |lam_x| / distance to the bound`` on the Hessian
        diagonal; inequality rows as ``-distance / |lam_g|`` on the (2,2) block (an
        inactive row decouples, an active one acts as an equality): no active-set
        threshold.
        """
        tr = self.tr
        H = _csc(self._derivs["hess_lag"](x, p, 1.0, lam_g))
        H = H + sps.triu(H, 1).T
        g, Jg = self._derivs["jac_g"](x, p)
        g = np.array(ca.DM(g)).ravel()
        Jg = _csc(Jg)
        tiny = 1e-300
        dist_x = np.where(lam_x < 0, x - tr.lbx, tr.ubx - x)
        sig_x = np.abs(lam_x) / np.maximum(dist_x, tiny)
        eq = tr.lbg == tr.ubg
        dist_g = np.where(lam_g < 0, g - tr.lbg, tr.ubg - g)
        inv_sig_g = np.where(eq, 0.0, np.maximum(dist_g, 0.0) / np.maximum(np.abs(lam_g), tiny))
        return sps.bmat([[H + sps.diags(sig_x), Jg.T], [Jg, sps.diags(-inv_sig_g)]], format="csc")

    def _kkt(self, x, p, lam_g, lam_x):
        """The factorised :meth:`kkt_matrix` (an object with ``solve``)."""
        K = self.kkt_matrix(x, p, lam_g, lam_x)
        N = self.tr.N
        if x.size != 7 * N:  # the simultaneous NLP's design columns: SuperLU's own ordering
            return spla.splu(K)
        # node by node (7 variables, then the node's 5 defects and 3 path rows): a banded
        # matrix with the periodic corner, which SuperLU factorises in this order faster than
        # after its own column ordering (measured 42 against 58 ms at 1550 nodes)
        order = np.concatenate([np.arange(7 * N).reshape(N, 7), 7 * N + np.arange(8 * N).reshape(N, 8)],
                               axis=1).ravel()
        return _Permuted(spla.splu(K[order][:, order].tocsc(), permc_spec="NATURAL"), order)

    def analyse(self, x, p, lam_g, lam_x, hessian: bool = False):
        """``(dR*/dp, d2J*/dp2 or None)`` from one factorisation of the KKT matrix.

        ``d2J*/dp2 = L_pp - B' K^-1 B`` with ``B = [L_xp; g_p]`` is the reduced
        Hessian of the optimal objective (the lap-time Hessian up to the small
        regularisation's second-order share), for Newton steps on the design.
        """
        lu = self._kkt(x, p, lam_g, lam_x)
        Lxa, ga, a_p = (np.array(ca.DM(m).full()) for m in self._derivs["_dp"](x, p, 1.0, lam_g))
        N = self.tr.N
        B = np.vstack([blocks_to_rows(Lxa, 7, N) @ a_p, blocks_to_rows(ga, 8, N) @ a_p])
        y = lu.solve(np.concatenate([self.grad_R(x), np.zeros(B.shape[0] - x.size)]))
        dR = -(y @ B)
        if not hessian:
            return dR, None
        Lpp = np.array(ca.DM(self._derivs["_dpp"](x, p, 1.0, lam_g)).full())
        Hred = Lpp - B.T @ lu.solve(B)
        return dR, 0.5 * (Hred + Hred.T)

    def dR_dp(self, x: np.ndarray, p: np.ndarray, lam_g: np.ndarray, lam_x: np.ndarray) -> np.ndarray:
        """``dR*/dp`` by one adjoint solve with the primal-dual KKT matrix (see :meth:`_kkt`)."""
        return self.analyse(x, p, lam_g, lam_x)[0]
