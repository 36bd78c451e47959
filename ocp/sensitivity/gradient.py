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
import scipy.linalg as sla
import scipy.sparse as sps
import scipy.sparse.linalg as spla
from scipy.linalg import lapack

from winglap.ocp.nlp.derivatives import blocks_to_rows
from winglap.ocp.nlp.layout import DELTA, FX, NODE_ROWS, NODE_VARS, design_offset, n_variables, node_order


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


class _KKTPattern:
    """The sparsity of the KKT matrix ``[[H + Sigma_x, J'], [J, -Sigma_g^-1]]`` in a given order,
    worked out once: each evaluation then only gathers the Hessian, Jacobian and diagonal values
    into CSC order (no sparse-matrix algebra per solve).  ``Sigma_x`` is added onto the Hessian's
    diagonal entries, so no position is listed twice."""

    def __init__(self, spH: ca.Sparsity, spJ: ca.Sparsity, order: np.ndarray | None = None):
        nx, ng = spH.size1(), spJ.size1()
        n = nx + ng
        hr, hc = (np.asarray(v, np.int64) for v in spH.get_triplet())
        jr, jc = (np.asarray(v, np.int64) for v in spJ.get_triplet())
        self.off = hr != hc  # strictly upper Hessian entries, mirrored below the diagonal
        self.hdiag = np.full(nx, -1, np.int64)  # the Hessian nonzero on each variable's diagonal
        self.hdiag[hr[~self.off]] = np.nonzero(~self.off)[0]
        self.has_diag = self.hdiag >= 0
        self.missing = np.nonzero(~self.has_diag)[0]  # variables without one: listed on their own
        dg = nx + np.arange(ng, dtype=np.int64)
        rows = np.concatenate([hr, hc[self.off], nx + jr, jc, self.missing, dg])
        cols = np.concatenate([hc, hr[self.off], jc, nx + jr, self.missing, dg])
        if order is not None:  # position of every original row/column in the new order
            pos = np.empty(n, np.int64)
            pos[order] = np.arange(n)
            rows, cols = pos[rows], pos[cols]
        m = rows.size
        M = sps.coo_matrix((np.arange(1, m + 1, dtype=float), (rows, cols)), shape=(n, n)).tocsc()
        if M.nnz != m:
            raise AssertionError("the KKT pattern lists a position twice")
        self.gather = M.data.astype(np.int64) - 1  # CSC position -> listed entry
        self.indices, self.indptr, self.shape = M.indices, M.indptr, (n, n)

    def matrix(self, H_nz, J_nz, sig_x, diag_g) -> sps.csc_matrix:
        """``sig_x``: Sigma_x, ``diag_g``: -Sigma_g^-1, both in the original order."""
        Hd = H_nz.copy()
        Hd[self.hdiag[self.has_diag]] += sig_x[self.has_diag]
        vals = np.concatenate([Hd, H_nz[self.off], J_nz, J_nz, sig_x[self.missing], diag_g])
        return sps.csc_matrix((vals[self.gather], self.indices, self.indptr), shape=self.shape)


def _bound_sigma(tr, x: np.ndarray, lam_x: np.ndarray) -> np.ndarray:
    """``Sigma_x = |lam_x| / distance to the bound`` (the bound the multiplier's sign names)."""
    dist_x = np.where(lam_x < 0, x - tr.lbx, tr.ubx - x)
    return np.abs(lam_x) / np.maximum(dist_x, 1e-300)


class _BandedPeriodic:
    """LU of the node-ordered KKT matrix as a band plus the periodic lap's wrap-around.

    In node order the matrix is banded (15 sub- and super-diagonals at 15 rows per node) but
    for the few entries that couple the last node to the first (the last interval's defect
    and control-rate terms: 74 entries in 14 rows and columns).  So ``K = A + E C E'`` with
    ``A`` the band, factorised by LAPACK's banded LU with partial pivoting (``gbtrf``), and
    ``E`` the unit columns of those rows; the Woodbury identity adds the corner with one
    m x m system (``Z = A^-1 E`` is m banded solves).  At 1550 nodes: 30 ms (the band 9 ms,
    ``Z`` 16 ms, the check below 2 ms) against SuperLU's 44 ms in the same order.
    :meth:`factor` returns None where ``gbtrf`` finds an exactly singular pivot or the first
    solve's residual is not small: then the caller uses SuperLU.
    """

    def __init__(self, indices: np.ndarray, indptr: np.ndarray, n: int):
        cols = np.repeat(np.arange(n), np.diff(indptr))
        rows = indices.astype(np.int64)
        off = cols - rows
        self.corner = np.abs(off) > n // 2
        band = ~self.corner
        self.kl, self.ku = int(max(-off[band].min(), 0)), int(max(off[band].max(), 0))
        self.ldab = 2 * self.kl + self.ku + 1
        self.n = n
        rb, cb = rows[band], cols[band]
        self.pos = (self.kl + self.ku + rb - cb) + cb * self.ldab  # in the Fortran-ordered band array
        rc, cc = rows[self.corner], cols[self.corner]
        self.R = np.unique(np.concatenate([rc, cc]))
        self.ri, self.ci = np.searchsorted(self.R, rc), np.searchsorted(self.R, cc)
        self.E = np.zeros((n, self.R.size))
        self.E[self.R, np.arange(self.R.size)] = 1.0
        self._check_b = np.random.default_rng(0).standard_normal(n)  # the right-hand side of factor's check

    def factor(self, K: sps.csc_matrix, rtol: float = 1e-10):
        ab = np.zeros(self.ldab * self.n)
        ab[self.pos] = K.data[~self.corner]
        ab = ab.reshape((self.ldab, self.n), order="F")
        lub, piv, info = lapack.dgbtrf(ab, self.kl, self.ku, overwrite_ab=True)
        if info != 0:
            return None
        C = np.zeros((self.R.size, self.R.size))
        C[self.ri, self.ci] = K.data[self.corner]
        Z, info = lapack.dgbtrs(lub, self.kl, self.ku, self.E, piv)
        if info != 0:
            return None
        S = np.eye(self.R.size) + C @ Z[self.R]
        try:
            S_lu = sla.lu_factor(S, check_finite=True)
        except (ValueError, sla.LinAlgError):
            return None
        f = _BandedFactor(self, lub, piv, C, Z, S_lu)
        # a check on one right-hand side: the band's pivoting is partial, the corner's correction
        # an m x m solve; a factorisation that does not reproduce K here is not used
        b = self._check_b
        y = f.solve(b)
        if not np.all(np.isfinite(y)) or np.abs(K @ y - b).max() > rtol * np.abs(b).max() * max(1.0, np.abs(y).max()):
            return None
        return f


class _BandedFactor:
    def __init__(self, shape: _BandedPeriodic, lub, piv, C, Z, S_lu):
        self._s, self._lub, self._piv, self._C, self._Z, self._S = shape, lub, piv, C, Z, S_lu

    def solve(self, b: np.ndarray) -> np.ndarray:
        s = self._s
        y, info = lapack.dgbtrs(self._lub, s.kl, s.ku, np.asarray(b, float), self._piv)
        if info != 0:
            raise np.linalg.LinAlgError(f"banded KKT solve: LAPACK dgbtrs info {info}")
        return y - self._Z @ sla.lu_solve(self._S, self._C @ y[s.R])


class _Permuted:
    """``solve`` of K through the LU of ``K[order][:, order]``."""

    def __init__(self, lu, order: np.ndarray):
        self._lu, self._order = lu, order

    def solve(self, b: np.ndarray) -> np.ndarray:
        b = np.asarray(b, float)
        y = np.empty_like(b)
        y[self._order] = self._lu.solve(b[self._order])
        return y


class Tangent:
    """The first-order change of a solution with the NLP parameter (sIPOPT's predictor).

    At a solution ``(x, lam_g, lam_x)`` of the barrier problem the primal-dual point moves
    with the parameter as ``K [dx; dlam_g] = -B dp`` (the KKT matrix ``K`` and ``B = [L_xp;
    g_p]`` of :meth:`RegularisationSensitivity.analyse`), and the bound multipliers, which
    ``K`` has eliminated into ``Sigma_x``, as ``dlam_x = Sigma_x dx`` (for a lower bound
    ``lam_x = -z`` with ``z (x - lb) = mu``; for an upper one ``lam_x = z`` with ``z (ub - x)
    = mu``).  The gradient factorises ``K`` anyway, so a prediction costs one solve with
    it (2-4 ms on synthetic-3100 at ds 2).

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
        self._sig_x = np.where(tr.lbx == tr.ubx, 0.0, _bound_sigma(tr, self.x, self.lam_x))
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
        self._banded: _BandedPeriodic | None = None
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
        with the periodic corner (:class:`_BandedPeriodic`; SuperLU, its fallback, also factorises
        it faster in this order than after its own column ordering: 42 against 58 ms at 1550
        nodes).  None for the simultaneous NLP, whose design columns are dense: SuperLU's own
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
            self._patterns[key] = _KKTPattern(self._hess.f.sparsity_out(0), self._jac.f.sparsity_out(1), order)
        (H,) = self._hess(x, p, 1.0, lam_g)
        g, J = self._jac(x, p)
        tiny = 1e-300
        sig_x = _bound_sigma(tr, x, lam_x)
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
        """The factorised :meth:`kkt_matrix` (an object with ``solve``): node by node where it can,
        by the banded LU with the periodic corner (:class:`_BandedPeriodic`), or SuperLU in node
        order where that one declines."""
        if self._order is None:
            return spla.splu(self.kkt_matrix(x, p, lam_g, lam_x))
        K = self._matrix(x, p, lam_g, lam_x, ordered=True)
        if self._banded is None:
            self._banded = _BandedPeriodic(K.indices, K.indptr, K.shape[0])
        f = self._banded.factor(K)
        if f is None:
            f = spla.splu(K, permc_spec="NATURAL")
        return _Permuted(f, self._order)

    def gradient(self, x, p, lam_g, lam_x, correction: bool = True):
        """``(lam_p, dR*/dp)`` at a solution, from one evaluation of the parameter derivatives.

        ``lam_p = -(df/dp + g_p' lam_g)`` is the multiplier of p as CasADi's ``nlpsol`` returns it
        (``dJ*/dp = -lam_p``); the lap NLP's objective does not depend on p (:class:`LapOCP`
        checks before it leaves ``lam_p`` to this method), so it is ``-g_p' lam_g``: one product
        with the ``g_p`` that the regularisation's share needs anyway (~10 ms to evaluate at ds 2
        on synthetic-3100, against 16 ms for nlpsol's reverse sweep of the whole NLP on top).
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
