"""The active lap NLP's derivatives from one SX node function differentiated once and mapped.

The NLP of :mod:`.transcription` is ``g = A_y vec(Y) + B_w x`` and ``f = h/T_ref sum_k dt/ds_k +
x' R_h x / 2``, where ``Y``'s column k, ``y_k = y(w_k, kappa_k, p)``, is the node function of node k's
8 variables alone, and ``A_y``, ``B_w``, ``R_h`` are constant sparse matrices.  So

* the objective's gradient: ``h/T_ref d dt/ds_k / dw_k`` (mapped) plus ``R_h x``;
* the constraint Jacobian is ``A_y blockdiag(dy_k/dw_k) + B_w``: the node Jacobians (an SX
  function, mapped over the grid) gathered by one constant sparse matrix;
* the Lagrangian Hessian is ``sum_k hess_w(c_k . y_k) + sigma R_h`` with the node weights
  ``c = A_y' lam_g + sigma h/T_ref e_dt``: block diagonal (one 8 x 8 block per node, an SX function
  mapped) plus the regularisation's constant couplings;
* the parameter derivatives the design gradient needs: ``d grad_x L / dp`` node by node and
  ``g_p = A_y blockdiag(dy_k/dp)``.

This is the structure the fixed-wing NLP's hand-built derivatives use
(:mod:`winglap.ocp.nlp.derivatives`), found here from the two matrices rather than written
out row by row.  A test checks every derivative against CasADi's own of the NLP expressions.
The node functions are compiled to C where a compiler works (:mod:`winglap.ocp.nlp.node_code`).
"""
from __future__ import annotations

import casadi as ca
import numpy as np
import scipy.sparse as sps

from winglap.ocp.active.transcription import DT, N_P, N_Y, NODE_VARS_ACTIVE, ActiveTranscription, _dm
from winglap.ocp.nlp.node_code import compiled_node_functions

NV = NODE_VARS_ACTIVE


def _gather(rows: np.ndarray, cols: np.ndarray, src: np.ndarray, coef: np.ndarray, nrow: int, ncol: int,
            n_src: int):
    """Entries ``(rows, cols)`` that sum ``coef * v[src]`` (src < 0: the constant ``coef``).

    Returns (CCS sparsity of the unique entries, the sparse matrix S with ``nz = S v + c``, c)."""
    key = cols.astype(np.int64) * nrow + rows.astype(np.int64)
    uniq, inv = np.unique(key, return_inverse=True)  # sorted by column then row: CCS order
    var = src >= 0
    S = sps.csr_matrix((coef[var], (inv[var], src[var])), shape=(uniq.size, n_src))
    c = np.bincount(inv[~var], weights=coef[~var], minlength=uniq.size)
    sp = ca.Sparsity.triplet(nrow, ncol, (uniq % nrow).tolist(), (uniq // nrow).tolist())
    return sp, S, c


class NodeDerivatives:
    """The derivative Functions nlpsol takes (``grad_f``, ``jac_g``, ``hess_lag``) and the
    parameter derivatives of the gradient, for one :class:`ActiveTranscription`."""

    def __init__(self, tr: ActiveTranscription, threads: int = 1):
        self.tr = tr
        N, h, T_ref = tr.N, tr.h, tr.T_ref
        w, kap, p = ca.SX.sym("w", NV), ca.SX.sym("kappa"), ca.SX.sym("p", N_P)
        c = ca.SX.sym("c", N_Y)
        y = tr.node(w, kap, p)
        Jy = ca.jacobian(y, w)
        jr, jc = (np.asarray(v, np.int64) for v in Jy.sparsity().get_triplet())
        Lk = ca.dot(c, y)
        Hk = ca.hessian(Lk, w)[0]
        hr, hc = (np.asarray(v, np.int64) for v in Hk.sparsity().get_triplet())
        up = hr <= hc
        hr, hc = hr[up], hc[up]
        f_jac = ca.Function("active_node_jac", [w, kap, p],
                            [y, ca.vertcat(*[Jy[int(r), int(q)] for r, q in zip(jr, jc)])])
        f_grad = ca.Function("active_node_grad", [w, kap, p], [y[DT], ca.densify(ca.gradient(y[DT], w))])
        f_hess = ca.Function("active_node_hess", [w, kap, p, c],
                             [ca.vertcat(*[Hk[int(r), int(q)] for r, q in zip(hr, hc)])])
        f_dp = ca.Function("active_node_dp", [w, kap, p, c],
                           [ca.densify(ca.jacobian(ca.gradient(Lk, w), p)), ca.densify(ca.jacobian(y, p))])
        # compiled to C where a compiler works (the same numbers to the bit; winglap.ocp.nlp.node_code)
        compiled = compiled_node_functions([f_jac, f_grad, f_hess, f_dp])
        if compiled is not None:
            f_jac, f_grad, f_hess, f_dp = compiled
        mapped = (lambda f: f.map(N, "thread", int(threads))) if threads > 1 else (lambda f: f.map(N))
        nj, nh = jr.size, hr.size
        k = np.arange(N)
        Ay = sps.csr_matrix(tr.Ay)
        ng, nx = Ay.shape[0], NV * N

        # -- Jacobian: every A_y entry (row i, y index 9 kk + r) times node kk's Jacobian row r, plus B_w
        ay = Ay.tocoo()
        kk, rr = ay.col // N_Y, ay.col % N_Y
        by_row = [np.flatnonzero(jr == r) for r in range(N_Y)]
        counts = np.array([b.size for b in by_row])[rr]
        rep = np.repeat(np.arange(ay.nnz), counts)
        local = np.concatenate([by_row[r] for r in rr]) if ay.nnz else np.zeros(0, np.int64)
        bw = sps.coo_matrix(tr.Bw)
        rows = np.r_[ay.row[rep], bw.row]
        cols = np.r_[NV * kk[rep] + jc[local], bw.col]
        src = np.r_[nj * kk[rep] + local, -np.ones(bw.nnz, np.int64)]
        coef = np.r_[ay.data[rep], bw.data]
        spJ, SJ, cJ = _gather(rows, cols, src, coef, ng, nx, nj * N)
        # -- gradient of the objective: h/T_ref d dt/ds_k / dw_k, plus R_h x
        # -- Hessian: node blocks plus sigma R_h (upper triangle)
        rh = sps.triu(sps.coo_matrix(tr.Rh)).tocoo()
        rows = np.r_[(NV * k[:, None] + hr[None, :]).ravel(), rh.row]
        cols = np.r_[(NV * k[:, None] + hc[None, :]).ravel(), rh.col]
        src = np.r_[(nh * k[:, None] + np.arange(nh)[None, :]).ravel(), -np.ones(rh.nnz, np.int64)]
        coef = np.r_[np.ones(nh * N), rh.data]
        spH, SH, cH = _gather(rows, cols, src, coef, nx, nx, nh * N)

        x, P = ca.MX.sym("x", nx), ca.MX.sym("p", N_P)
        lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", ng)
        Wm = ca.reshape(x, NV, N)
        K = ca.DM(tr.kappa).T
        Yv, Jv = mapped(f_jac)(Wm, K, P)
        Jv = ca.vec(Jv)
        g = ca.mtimes(_dm(Ay), ca.vec(Yv)) + ca.mtimes(_dm(tr.Bw), x)
        Rh = _dm(tr.Rh)
        dt_v, dt_w = mapped(f_grad)(Wm, K, P)
        f = h / T_ref * ca.sum2(dt_v) + 0.5 * ca.bilin(Rh, x, x)
        grad = h / T_ref * ca.vec(dt_w) + ca.mtimes(Rh, x)
        self.grad_f = ca.Function("nlp_grad_f", [x, P], [f, grad], ["x", "p"], ["f", "grad_f_x"])
        self.jac_g = ca.Function("nlp_jac_g", [x, P], [g, ca.sparsity_cast(ca.mtimes(_dm(SJ), Jv) + ca.DM(cJ), spJ)],
                                 ["x", "p"], ["g", "jac_g_x"])
        cw = ca.mtimes(_dm(Ay.T.tocsr()), lam_g)
        Cm = ca.reshape(cw, N_Y, N) + ca.repmat(ca.DM(np.eye(N_Y)[DT] * h / T_ref), 1, N) * lam_f
        Hv = ca.vec(mapped(f_hess)(Wm, K, P, Cm))
        # the constant entries (regularisation) scale with sigma = lam_f
        self.hess_lag = ca.Function("nlp_hess_l", [x, P, lam_f, lam_g],
                                    [ca.sparsity_cast(ca.mtimes(_dm(SH), Hv) + lam_f * ca.DM(cH), spH)],
                                    ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
        self._f_dp = mapped(f_dp)
        self.spH, self.spJ = spH, spJ

    def options(self) -> dict:
        """The nlpsol options that hand these derivatives to Ipopt."""
        return {"grad_f": self.grad_f, "jac_g": self.jac_g, "hess_lag": self.hess_lag}

    def parameter_derivatives(self, x, p, lam_g, sigma: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(d grad_x L / dp, dg/dp, df/dp)`` (nx x 6, ng x 6, 6) at a point, numpy."""
        tr, N = self.tr, self.tr.N
        W = np.asarray(x, float).reshape(NV, N, order="F")
        c = tr.Ay.T @ np.asarray(lam_g, float)
        C = c.reshape(N_Y, N, order="F")
        C[DT] += sigma * tr.h / tr.T_ref
        Lxp, yp = self._f_dp(W, tr.kappa[None, :], np.asarray(p, float), C)
        # the mapped outputs stand side by side: node k's block is columns 6k .. 6k+5
        Lxp = np.array(Lxp).reshape(NV, N, N_P).transpose(1, 0, 2).reshape(NV * N, N_P)
        Yp = np.array(yp).reshape(N_Y, N, N_P).transpose(1, 0, 2).reshape(N_Y * N, N_P)
        fp = tr.h / tr.T_ref * Yp[DT::N_Y].sum(axis=0)
        return Lxp, tr.Ay @ Yp, fp
