"""The primal-dual KKT matrix of the lap NLP at an interior-point iterate and its factorisation.

``[[H + Sigma_x, J'], [J, -Sigma_g^-1]]`` as sIPOPT uses it: the Lagrangian Hessian with the
bounds' barrier terms on its diagonal, the constraint Jacobian, and the inequality rows'
slack terms.  :class:`KKTPattern` gathers the values into CSC order (its pattern worked out
once); :class:`LevelFactorizer` factorises it by the level-set LDL^T of
``ocp/solver/levelkkt.c`` (the one Ipopt uses), :class:`BandedPeriodic` as a band plus the
periodic lap's wrap-around in node order (where that library cannot be built),
:class:`PermutedFactor` solves through a factorisation of a reordered matrix.
"""
from __future__ import annotations

import casadi as ca
import numpy as np
import scipy.linalg as sla
import scipy.sparse as sps
from scipy.linalg import lapack


class KKTPattern:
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


def bound_sigma(tr, x: np.ndarray, lam_x: np.ndarray) -> np.ndarray:
    """``Sigma_x = |lam_x| / distance to the bound`` (the bound the multiplier's sign names)."""
    dist_x = np.where(lam_x < 0, x - tr.lbx, tr.ubx - x)
    return np.abs(lam_x) / np.maximum(dist_x, 1e-300)


def checked(f, K: sps.csc_matrix, b: np.ndarray, rtol: float):
    """``f`` (a factorisation of ``K`` with ``solve``) if it reproduces ``K`` on the right-hand
    side ``b`` to ``rtol``, else None: a factorisation that fails this check is not used."""
    y = f.solve(b)
    if not np.all(np.isfinite(y)) or np.abs(K @ y - b).max() > rtol * np.abs(b).max() * max(1.0, np.abs(y).max()):
        return None
    return f


class BandedPeriodic:
    """LU of the node-ordered KKT matrix as a band plus the periodic lap's wrap-around.

    In node order the matrix is banded (a node's variables and rows together, so about two
    nodes' worth of sub- and super-diagonals) but for the few entries that couple the last
    node to the first (the last interval's defect and control-rate terms).  So ``K = A + E C E'`` with
    ``A`` the band, factorised by LAPACK's banded LU with partial pivoting (``gbtrf``), and
    ``E`` the unit columns of those rows; the Woodbury identity adds the corner with one
    m x m system (``Z = A^-1 E`` is m banded solves); faster than SuperLU in the same order
    (docs/solver.md).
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
        # the band's pivoting is partial, the corner's correction an m x m solve
        return checked(BandedFactor(self, lub, piv, C, Z, S_lu), K, self._check_b, rtol)


class BandedFactor:
    def __init__(self, shape: BandedPeriodic, lub, piv, C, Z, S_lu):
        self._s, self._lub, self._piv, self._C, self._Z, self._S = shape, lub, piv, C, Z, S_lu

    def solve(self, b: np.ndarray) -> np.ndarray:
        s = self._s
        y, info = lapack.dgbtrs(self._lub, s.kl, s.ku, np.asarray(b, float), self._piv)
        if info != 0:
            raise np.linalg.LinAlgError(f"banded KKT solve: LAPACK dgbtrs info {info}")
        return y - self._Z @ sla.lu_solve(self._S, self._C @ y[s.R])


class PermutedFactor:
    """``solve`` of K through the LU of ``K[order][:, order]``."""

    def __init__(self, lu, order: np.ndarray):
        self._lu, self._order = lu, order

    def solve(self, b: np.ndarray) -> np.ndarray:
        b = np.asarray(b, float)
        y = np.empty_like(b)
        y[self._order] = self._lu.solve(b[self._order])
        return y


class LevelFactorizer:
    """The level-set LDL^T of ``ocp/solver/levelkkt.c`` (:mod:`winglap.ocp.solver.levelkkt`) on
    KKT matrices of one pattern, through its MA27-style entry points: the analysis once, then a
    factorisation per matrix. :meth:`factor` returns None where the library is not available,
    the matrix is singular, or the first solve's residual is not small (the caller then uses
    another factorisation)."""

    # the threshold of the pivot test: Ipopt's largest for MA27 (ma27_pivtolmax); 1e-2 delays so
    # many pivots at a solution's barrier terms that the factorisation takes 5x longer, and the
    # first solve's residual is checked anyway
    PIVTOL = 1e-4

    def __init__(self, indices: np.ndarray, indptr: np.ndarray, n: int):
        from winglap.ocp.solver.levelkkt import MA27Calls, library_path

        path = library_path()
        cols = np.repeat(np.arange(n), np.diff(indptr))
        rows = np.asarray(indices, np.int64)
        self.lower = rows >= cols  # the CSC entries the factorisation reads
        self._check_b = np.random.default_rng(0).standard_normal(n)
        self.calls = None if path is None else MA27Calls(path)
        if self.calls is not None:
            self.an = self.calls.analyse(n, rows[self.lower] + 1, cols[self.lower] + 1, self.PIVTOL)
            if self.an.flag != 0:
                self.calls = None
            # 1.5 times the suggested sizes (Ipopt takes 5); the factorisation grows them if asked
            self.la, self.liw = int(1.5 * self.an.la), int(1.5 * self.an.liw)

    def factor(self, K: sps.csc_matrix, rtol: float = 1e-10):
        if self.calls is None:
            return None
        info, A, iw, maxfrt = self.calls.factorise_growing(self.an, K.data[self.lower], self.la, self.liw)
        self.la, self.liw = A.size, iw.size
        if info[0] != 0:
            return None
        return checked(LevelFactor(self, A, iw, maxfrt), K, self._check_b, rtol)


class LevelFactor:
    """A factorisation by :class:`LevelFactorizer`: ``solve`` one right-hand side or several (columns)."""

    def __init__(self, owner: LevelFactorizer, A: np.ndarray, iw: np.ndarray, maxfrt: int):
        self._o, self._A, self._iw, self._maxfrt = owner, A, iw, maxfrt

    def _solve1(self, b: np.ndarray) -> np.ndarray:
        x = np.array(b, float, copy=True)
        flag = self._o.calls.solve(self._o.an, self._A, self._iw, self._maxfrt, x)
        if flag != 0:
            raise np.linalg.LinAlgError(f"level-set KKT solve: flag {flag}")
        return x

    def solve(self, b: np.ndarray) -> np.ndarray:
        b = np.asarray(b, float)
        if b.ndim == 1:
            return self._solve1(b)
        return np.column_stack([self._solve1(b[:, j]) for j in range(b.shape[1])])
