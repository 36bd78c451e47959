"""Backend-neutral array operations of the lattice: numpy/JAX broadcast, CasADi SX/MX 2-D.

Vectors are 1-D arrays (numpy/JAX) or column matrices (CasADi); pair quantities
(target x source) are matrices on every backend.
"""
from __future__ import annotations

import math
from typing import Any, Sequence

import casadi as ca
import numpy as np

FOUR_PI = 4.0 * math.pi
TWO_PI = 2.0 * math.pi


class _Ops:
    """The few array operations the lattice needs, on numpy, JAX or CasADi.

    Vectors are 1-D arrays (numpy/JAX) or column matrices (CasADi); pair
    quantities are (n_targets, n_sources) matrices on every backend.
    """

    def __init__(self, backend: str):
        self.backend = backend
        self.ca = backend == "casadi"
        if backend == "jax":
            import jax.numpy as jnp

            self.np = jnp
        else:
            self.np = np

    def const(self, a):
        a = np.asarray(a, dtype=float)
        if self.ca:
            return ca.DM(a) if a.ndim else float(a)
        return self.np.asarray(a)

    def vec(self, items: Sequence[Any]):
        if self.ca:
            return ca.vertcat(*items)
        # no float cast: complex designs carry the complex-step derivative (VLMModel.jacobian)
        return self.np.stack([self.np.asarray(i) for i in items])

    def cat(self, items: Sequence[Any], axis: int = 0):
        """Concatenate vectors (axis 0) or matrices along ``axis``."""
        if self.ca:
            return ca.vertcat(*items) if axis == 0 else ca.horzcat(*items)
        return self.np.concatenate(list(items), axis=axis)

    def take(self, v, idx):
        """Gather entries of the vector ``v`` at the integer array ``idx`` (same shape)."""
        idx = np.asarray(idx, dtype=int)
        if self.ca:
            flat = v[[int(i) for i in idx.ravel(order="F")]]
            if idx.ndim == 2:
                return ca.reshape(flat, idx.shape[0], idx.shape[1])
            return flat
        return v[idx]

    def outer_sub(self, a, b):
        """(n, m) matrix of a_i - b_j."""
        if self.ca:
            n, m = a.shape[0], b.shape[0]
            return ca.repmat(a, 1, m) - ca.repmat(b.T, n, 1)
        return a[:, None] - b[None, :]

    def reshape_flat(self, M):
        """Row-major flattening of a matrix into a vector."""
        if self.ca:
            return ca.vec(M.T)
        return M.reshape(-1)

    def matvec(self, A, x):
        if self.ca:
            return ca.mtimes(A, x)
        return A @ x

    def sum(self, a):
        if self.ca:
            return ca.sum1(ca.sum2(a))
        return self.np.sum(a)

    def solve(self, A, b):
        if self.ca:
            return _lu_solve_nopivot(A, b)
        return self.np.linalg.solve(A, b)


def _lu_solve_nopivot(A, b):
    """Gaussian elimination without pivoting, row-vectorised (CasADi SX/MX).

    About (2/3) n^3 operations against ~2 n^3 for CasADi's symbolic QR.  The
    lattice matrix is dominated by its diagonal (the self-induction of each
    horseshoe), so no pivoting is needed; tests compare with numpy's solve.
    ``b`` may have several columns.
    """
    n = A.shape[0]
    M = ca.horzcat(A, b)
    rows = [M[i, :] for i in range(n)]
    for k in range(n):
        piv = rows[k]
        inv = 1.0 / piv[0, k]
        tail = piv[0, k + 1:]
        for i in range(k + 1, n):
            f = rows[i][0, k] * inv
            rows[i] = ca.horzcat(rows[i][0, :k + 1], rows[i][0, k + 1:] - f * tail)
    x = [None] * n
    for i in range(n - 1, -1, -1):
        acc = rows[i][0, n:]
        for j in range(i + 1, n):
            acc = acc - rows[i][0, j] * x[j]
        x[i] = acc / rows[i][0, i]
    return ca.vertcat(*x)


def _cols(ops: _Ops, M, idx):
    """Columns ``idx`` of the matrix M (a gather: no arithmetic)."""
    if ops.ca:
        return M[:, [int(i) for i in idx]]
    return M[:, np.asarray(idx, dtype=int)]


def _rowscale(ops: _Ops, v, M):
    """v_i * M_ij (v a vector of length M.shape[0], or a scalar)."""
    if ops.ca and not isinstance(v, (int, float)) and v.shape[0] > 1:
        return ca.repmat(v, 1, M.shape[1]) * M
    if not ops.ca and getattr(v, "ndim", 0) == 1:
        return v[:, None] * M
    return v * M


def _colvec(ops: _Ops, v, n: int):
    """A per-source vector v_j as an (n, len(v)) matrix (rows repeated)."""
    if ops.ca:
        return ca.repmat(v.T, n, 1)
    return v[None, :]
