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
gradient would be that of ``J`` (off by about 0.2 % on synthetic-3100).

The KKT matrix and its factorisation are in :mod:`.kkt`, the tangential predictor of warm
starts, which reuses the factorisation, in :mod:`.tangent`.
"""
from __future__ import annotations

import casadi as ca
import numpy as np
import scipy.sparse as sps
import scipy.sparse.linalg as spla

from winglap.ocp.nlp.derivatives import blocks_to_rows
from winglap.ocp.nlp.layout import DELTA, FX, NODE_ROWS, NODE_VARS, design_offset, n_variables, node_order
from winglap.ocp.sensitivity.kkt import BandedPeriodic, KKTPattern, LevelFactorizer, PermutedFactor, bound_sigma
from winglap.ocp.sensitivity.tangent import Tangent


class _Eval:
    """A CasADi Function evaluated straight into numpy arrays (the nonzeros of its outputs, in
    their sparsity's column-major order) through its buffer interface: no DM in between."""

    def __init__(self, f: ca.Function):
        self.f = f
        self._buf, self._eval = f.buffer()
        self._n_in = [f.nnz_in(i) for i in range(f.n_in())]
        self._out = [np.zeros(f.nnz_out(i)) for i in range(f.n_out())]
        for i, o in enumerate(self._out):
            self._buf.set_res(i, memoryview(o))

    def __call__(self, *args) -> list[np.ndarray]:
        keep = []  # the buffer holds pointers: the arrays must live until the call
        for i, a in enumerate(args):
            a = np.ascontiguousarray(np.asarray(a, dtype=float).ravel())
            if a.size != self._n_in[i]:
                raise ValueError(f"{self.f.name()}: input {i} has {a.size} values, expected {self._n_in[i]}")
            keep.append(a)
            self._buf.set_arg(i, memoryview(a))
        self._eval()
        return [o.copy() for o in self._out]

    def dense(self, i: int, nz: np.ndarray) -> np.ndarray:
        """Output ``i``'s nonzeros ``nz`` as a dense array."""
        sp = self.f.sparsity_out(i)
        if sp.is_dense():
            return nz.reshape(sp.shape, order="F")
        M = np.zeros(sp.shape)
        r, c = sp.get_triplet()
        M[np.asarray(r, int), np.asarray(c, int)] = nz
        return M


class RegularisationSensitivity:
    """Builds (once per NLP) the pieces of the adjoint solve for ``dR*/dp``."""

    def __init__(self, tr, derivs: dict):
        self.tr = tr
        self._derivs = derivs
        self._hess = _Eval(derivs["hess_lag"])
        self._jac = _Eval(derivs["jac_g"])
        self._dp = _Eval(derivs["_dp"])
        self._order = self._node_order()
        self._patterns: dict = {}
        self._banded: BandedPeriodic | None = None
        self._level: LevelFactorizer | None = None  # of the one pattern _kkt factorises
        # the Tangent of the last solution analysed (its factorised KKT matrix): one at a time
        self.tangent: Tangent | None = None

    def mixed_derivatives(self, x, p, lam_g):
        """d(grad_x L)/dp (variables x parameters) and dg/dp (rows x parameters), through the
        car-aero values."""
        N = self.tr.N
        Lxa, ga, a_p = (self._dp.dense(i, v) for i, v in enumerate(self._dp(x, p, 1.0, lam_g)))
        return blocks_to_rows(Lxa, NODE_VARS, N) @ a_p, blocks_to_rows(ga, NODE_ROWS, N) @ a_p

    def grad_R(self, x: np.ndarray) -> np.ndarray:
        tr = self.tr
        W = x[: design_offset(tr.N)].reshape((NODE_VARS, tr.N), order="F")
        g = np.zeros_like(W)
        for row, r in ((DELTA, tr.reg[0]), (FX, tr.reg[1])):
            if r:
                u = W[row]
                g[row] = 2 * r * (2 * u - np.roll(u, 1) - np.roll(u, -1))
        return g.ravel(order="F")

    def _node_order(self) -> np.ndarray | None:
        """Node by node (a node's variables, then its defect and path rows): a banded matrix
        with the periodic corner (:class:`BandedPeriodic`; SuperLU, its fallback, also factorises
        it faster in this order than after its own column ordering).  None for the simultaneous NLP, whose design columns are dense: SuperLU's own
        ordering there."""
        N = self.tr.N
        if self._hess.f.sparsity_out(0).size1() != n_variables(N):
            return None
        return node_order(N)

    def _matrix(self, x, p, lam_g, lam_x, ordered: bool) -> sps.csc_matrix:
        tr = self.tr
        order = self._order if ordered else None
        key = order is not None
        if key not in self._patterns:
            self._patterns[key] = KKTPattern(self._hess.f.sparsity_out(0), self._jac.f.sparsity_out(1), order)
        (H,) = self._hess(x, p, 1.0, lam_g)
        g, J = self._jac(x, p)
        tiny = 1e-300
        sig_x = bound_sigma(tr, x, lam_x)
        eq = tr.lbg == tr.ubg
        dist_g = np.where(lam_g < 0, g - tr.lbg, tr.ubg - g)
        inv_sig_g = np.where(eq, 0.0, np.maximum(dist_g, 0.0) / np.maximum(np.abs(lam_g), tiny))
        return self._patterns[key].matrix(H, J, sig_x, -inv_sig_g)

    def kkt_matrix(self, x, p, lam_g, lam_x) -> sps.csc_matrix:
        """The primal-dual KKT matrix at the final interior-point iterate, as sIPOPT uses it.

        Bounds enter as ``Sigma_x = |lam_x| / distance to the bound`` on the Hessian
        diagonal; inequality rows as ``-distance / |lam_g|`` on the (2,2) block (an
        inactive row decouples, an active one acts as an equality): no active-set
        threshold.
        """
        return self._matrix(x, p, lam_g, lam_x, ordered=False)

    def _kkt(self, x, p, lam_g, lam_x):
        """The factorised :meth:`kkt_matrix` (an object with ``solve``): by the level-set LDL^T
        (:class:`LevelFactorizer`) where it is available and passes its check; else, node by
        node, by the banded LU with the periodic corner (:class:`BandedPeriodic`), or SuperLU in
        node order where that one declines (SuperLU's own order for the simultaneous NLP)."""
        if self._order is None:
            K = self.kkt_matrix(x, p, lam_g, lam_x)
            f = self._level_factor(K)
            return f if f is not None else spla.splu(K)
        K = self._matrix(x, p, lam_g, lam_x, ordered=True)
        f = self._level_factor(K)
        if f is None:
            if self._banded is None:
                self._banded = BandedPeriodic(K.indices, K.indptr, K.shape[0])
            f = self._banded.factor(K)
        if f is None:
            f = spla.splu(K, permc_spec="NATURAL")
        return PermutedFactor(f, self._order)

    def _level_factor(self, K):
        """The level-set LDL^T of ``K`` (None where it is not available or declines)."""
        if self._level is None:
            self._level = LevelFactorizer(K.indices, K.indptr, K.shape[0])
        return self._level.factor(K)

    def gradient(self, x, p, lam_g, lam_x, correction: bool = True):
        """``(lam_p, dR*/dp)`` at a solution, from one evaluation of the parameter derivatives.

        ``lam_p = -(df/dp + g_p' lam_g)`` is the multiplier of p as CasADi's ``nlpsol`` returns it
        (``dJ*/dp = -lam_p``); the lap NLP's objective does not depend on p (:class:`LapOCP`
        checks before it leaves ``lam_p`` to this method), so it is ``-g_p' lam_g``: one product
        with the ``g_p`` that the regularisation's share needs anyway, instead of nlpsol's reverse
        sweep of the whole NLP.
        ``dR*/dp`` is the regularisation's share (:meth:`analyse`); zeros without ``correction``.
        """
        Lxp, gp = self.mixed_derivatives(x, p, lam_g)
        lam_p = -(lam_g @ gp)
        if not correction:
            return lam_p, np.zeros_like(lam_p)
        return lam_p, self.analyse(x, p, lam_g, lam_x, B=np.vstack([Lxp, gp]))[0]

    def tangent_at(self, x, p, lam_g, lam_x, B: np.ndarray | None = None) -> Tangent:
        """The :class:`Tangent` (the factorised KKT matrix and ``B``) at a point: the kept one if
        it is that point's (by value), else a new factorisation, kept in its place (one at a
        time).  ``B`` if the caller has evaluated it already."""
        tan = self.tangent
        if tan is None or not tan.matches(x, p, lam_x, lam_g):
            self.tangent = None  # the previous one's memory is free before the new factorisation
            lu = self._kkt(x, p, lam_g, lam_x)
            if B is None:
                B = np.vstack(self.mixed_derivatives(x, p, lam_g))
            self.tangent = tan = Tangent(self.tr, lu, B, x, p, lam_x, lam_g)
        return tan

    def analyse(self, x, p, lam_g, lam_x, hessian: bool = False, B: np.ndarray | None = None):
        """``(dR*/dp, d2J*/dp2 or None)`` from one factorisation of the KKT matrix.

        ``d2J*/dp2 = L_pp - B' K^-1 B`` with ``B = [L_xp; g_p]`` is the reduced
        Hessian of the optimal objective (the lap-time Hessian up to the small
        regularisation's second-order share), for Newton steps on the design.
        ``B`` if the caller has evaluated it already.  The factorisation is
        :meth:`tangent_at`'s: a second call at the same point (the design Hessian after the
        gradient) reuses it.
        """
        tan = self.tangent_at(x, p, lam_g, lam_x, B)
        lu, B = tan.lu, tan.B
        y = lu.solve(np.concatenate([self.grad_R(x), np.zeros(B.shape[0] - x.size)]))
        dR = -(y @ B)
        if not hessian:
            return dR, None
        Lpp = np.array(ca.DM(self._derivs["_dpp"](x, p, 1.0, lam_g)).full())
        Hred = Lpp - B.T @ lu.solve(B)
        return dR, 0.5 * (Hred + Hred.T)
