"""Hand-assembled sparse derivatives of the lap NLP from per-node SX functions.

CasADi's automatic NLP derivatives either expand the whole NLP to SX (a few
seconds of symbolic work per thousand nodes) or colour the MX graph (many
sweeps per evaluation).  The lap NLP has a simple structure -- every node's
physics touches only that node's 7 variables -- so its derivatives are built
here from three tiny SX functions differentiated once and ``map``-ped over the
grid:

* gradient: ``d c_k / d z_k`` of the node's lap-time contribution;
* constraint Jacobian: ``A_k = d fs_k / d z_k`` (scaled state derivative) and
  ``B_k = d path_k / d z_k``; defect k is ``z_{k+1}[:5] - z_k[:5] - h/2 (fs_k +
  fs_{k+1})``, so its rows are ``-E - h/2 A_k`` and ``E - h/2 A_{k+1}``;
* Lagrangian Hessian: block-diagonal 7x7 per node, ``hess_z(sigma c_k + mu_k
  . path_k - h/2 (lam_k + lam_{k-1}) . fs_k)``, plus the constant couplings of
  the control-rate regularisation.

The values are gathered into CCS order with one permutation and cast to the
sparsity pattern.  Used for fixed designs with symbolic aero; results agree
with CasADi's own derivatives to round-off (tested).  With ``threads > 1`` the
maps run their nodes on that many threads (CasADi's thread map): every node's
values come from the same instructions as in the serial map, so the outputs
are the same to the bit (tested).
"""
from __future__ import annotations

from typing import Callable

import casadi as ca

import numpy as np

from winglap.ocp.nlp.transcription import U_SCALE, X_SCALE, Transcription, node_function

SCALE = np.r_[X_SCALE, U_SCALE]


def _ccs(nrow: int, ncol: int, rows: np.ndarray, cols: np.ndarray):
    """Sparsity of the triplets and the permutation from triplet order to CCS order."""
    perm = np.lexsort((rows, cols))
    sp = ca.Sparsity.triplet(nrow, ncol, rows[perm].tolist(), cols[perm].tolist())
    if sp.nnz() != rows.size:
        raise AssertionError("duplicate entries in a hand-built sparsity pattern")
    return sp, perm


def _node_lagrangian(tr: Transcription, car):
    """The per-node SX pieces both NLP variants differentiate.

    Node k's share of the Lagrangian in its scaled variables ``z`` (7):
    ``sigma (c + reg) + mu . path - h/2 lam . fs`` with ``lam`` the sum of the
    defect multipliers of intervals k and k-1 (``fs`` enters both).
    Returns ``(z, kappa, aero, fs, path, c, sigma, lam, mu, L_k, hess_z L_k, triu)``.
    """
    node = node_function(car)
    z = ca.SX.sym("z", 7)
    kap = ca.SX.sym("kappa")
    aero = ca.SX.sym("aero", 3)
    dx, path, dt_ds = node(z[:5] * X_SCALE, z[5:] * U_SCALE, kap, aero)
    fs = dx / X_SCALE
    c = tr.h * dt_ds / tr.T_ref
    sigma = ca.SX.sym("sigma")
    lam = ca.SX.sym("lam", 5)
    mu = ca.SX.sym("mu", 3)
    r0, r1 = tr.reg
    Lk = sigma * (c + 2 * r0 * z[5] ** 2 + 2 * r1 * z[6] ** 2) + ca.dot(mu, path) - 0.5 * tr.h * ca.dot(lam, fs)
    Hk = ca.hessian(Lk, z)[0]
    triu = [(i, j) for j in range(7) for i in range(j + 1)]
    return z, kap, aero, fs, path, c, sigma, lam, mu, Lk, Hk, triu


def _mapper(N: int, threads: int):
    """``f -> f.map(N)``, over ``threads`` threads when more than one."""
    if threads > 1:
        return lambda f: f.map(N, "thread", int(threads))
    return lambda f: f.map(N)


class _Assembly:
    """The assembly around mapped node functions, built once for any number of threads.

    ``map(f)(*args)`` records a call of ``f`` mapped over the N nodes and returns free symbols
    for its outputs; ``function(...)`` then builds the assembly (all the index work: reshapes,
    shifts, the gathers into CCS order) as one Function of the inputs and those symbols and
    returns ``threads -> Function``, which only composes the assembly with a serial or a
    threaded map of the recorded calls (a few milliseconds instead of ~0.1 s per build).
    """

    def __init__(self, N: int):
        self.N = N
        self._calls: list = []

    def map(self, f: ca.Function):
        def call(*args):
            fm = f.map(self.N)
            outs = tuple(ca.MX.sym(f"{f.name()}_{i}", fm.sparsity_out(i)) for i in range(fm.n_out()))
            self._calls.append((f, args, outs))
            return outs if len(outs) > 1 else outs[0]
        return call

    def function(self, name: str, ins: list, outs: list, names_in: list, names_out: list):
        calls, self._calls = self._calls, []
        syms = [o for _, _, out in calls for o in out]
        asm = ca.Function(f"{name}_assembly", list(ins) + syms, outs)

        def build(threads: int) -> ca.Function:
            mapped = _mapper(self.N, threads)
            vals = []
            for f, args, _ in calls:
                r = mapped(f)(*args)
                vals += list(r) if isinstance(r, (list, tuple)) else [r]
            res = asm(*ins, *vals)
            return ca.Function(name, list(ins), list(res) if isinstance(res, (list, tuple)) else [res],
                               names_in, names_out)
        return build


def nlp_derivative_functions(tr: Transcription, car, threads: int = 1) -> dict:
    """``{"grad_f", "jac_g", "hess_lag"}`` Functions for ``nlpsol`` options (and the parameter
    derivatives of the gradient, ``_dp``/``_dpp``); ``threads`` evaluate the nodes."""
    return nlp_derivative_builder(tr, car)(threads)


def nlp_derivative_builder(tr: Transcription, car) -> Callable[[int], dict]:
    """``threads -> nlp_derivative_functions(tr, car, threads)``, the assembly built once."""
    if tr.free_design:
        return _free_design_builder(tr, car)
    N, h = tr.N, tr.h
    A = _Assembly(N)
    mapped = A.map
    r0, r1 = tr.reg
    z, kap, aero, fs, path, c, sigma, lam, mu, Lk, Hk, triu = _node_lagrangian(tr, car)
    f_grad = ca.Function("node_grad", [z, kap, aero], [c, ca.gradient(c, z)]).expand()
    f_jac = ca.Function("node_jac", [z, kap, aero],
                        [fs, path, ca.vec(ca.jacobian(fs, z)), ca.vec(ca.jacobian(path, z))]).expand()
    f_hess = ca.Function("node_hess", [z, kap, aero, sigma, lam, mu],
                         [ca.vertcat(*[Hk[i, j] for i, j in triu])]).expand()

    w = ca.MX.sym("x", 7 * N)
    p = ca.MX.sym("p", tr.n_design)
    aero_p = ca.substitute(tr.aero, tr.nlp["p"], p)
    W = ca.reshape(w, 7, N)
    K = ca.DM(tr.kappa).T
    k = np.arange(N)
    nxt = (k + 1) % N

    def shift_left(M):  # column k+1 at k
        return ca.horzcat(M[:, 1:], M[:, 0])

    def shift_right(M):  # column k-1 at k
        return ca.horzcat(M[:, -1], M[:, :-1])

    # --- objective and gradient -------------------------------------------
    cval, cgrad = mapped(f_grad)(W, K, aero_p)
    D = shift_left(W[5:, :]) - W[5:, :]
    f = ca.sum2(cval) + r0 * ca.sumsqr(D[0, :]) + r1 * ca.sumsqr(D[1, :])
    G = cgrad + ca.vertcat(ca.MX(5, N), -2 * ca.DM([r0, r1]) * (D - shift_right(D)))
    grad_f = A.function("nlp_grad_f", [w, p], [f, ca.densify(ca.vec(G))], ["x", "p"], ["f", "grad_f_x"])

    # --- constraints and Jacobian -----------------------------------------
    fsv, pathv, Av, Bv = mapped(f_jac)(W, K, aero_p)
    defect = shift_left(W[:5, :]) - W[:5, :] - 0.5 * h * (fsv + shift_left(fsv))
    g = ca.vec(ca.vertcat(defect, pathv))
    E = np.zeros((5, 7))
    E[:5, :5] = np.eye(5)
    Ev = ca.DM(E.ravel(order="F"))
    D0 = -Ev - 0.5 * h * Av
    D1 = Ev - 0.5 * h * shift_left(Av)
    vals = ca.vec(ca.densify(ca.vertcat(D0, D1, Bv)))
    e35 = np.arange(35)
    e21 = np.arange(21)
    rows = np.concatenate([
        (8 * k[:, None] + e35 % 5), (8 * k[:, None] + e35 % 5), (8 * k[:, None] + 5 + e21 % 3)], axis=1)
    cols = np.concatenate([
        (7 * k[:, None] + e35 // 5), (7 * nxt[:, None] + e35 // 5), (7 * k[:, None] + e21 // 3)], axis=1)
    spJ, permJ = _ccs(8 * N, 7 * N, rows.ravel(), cols.ravel())
    J = ca.sparsity_cast(vals[permJ.tolist()], spJ)
    jac_g = A.function("nlp_jac_g", [w, p], [g, J], ["x", "p"], ["g", "jac_g_x"])

    # --- Lagrangian Hessian (upper triangle) ---------------------------------
    lam_f = ca.MX.sym("lam_f")
    lam_g = ca.MX.sym("lam_g", 8 * N)
    Lg = ca.reshape(lam_g, 8, N)
    lam_d = Lg[:5, :]
    hv = mapped(f_hess)(W, K, aero_p, lam_f, lam_d + shift_right(lam_d), Lg[5:, :])
    ti = np.array([i for i, _ in triu])
    tj = np.array([j for _, j in triu])
    hrows = [7 * k[:, None] + ti]
    hcols = [7 * k[:, None] + tj]
    hvals = [ca.vec(ca.densify(hv))]
    for idx, r in ((5, r0), (6, r1)):
        if r:
            a, b = 7 * k + idx, 7 * nxt + idx
            hrows.append(np.minimum(a, b)[:, None])
            hcols.append(np.maximum(a, b)[:, None])
            hvals.append(ca.repmat(-2 * r * lam_f, N, 1))
    spH, permH = _ccs(7 * N, 7 * N, np.concatenate([r.ravel() for r in hrows]),
                      np.concatenate([c.ravel() for c in hcols]))
    H = ca.sparsity_cast(ca.vertcat(*hvals)[permH.tolist()], spH)
    hess_lag = A.function("nlp_hess_l", [w, p, lam_f, lam_g], [H],
                          ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
    # --- parameter derivatives (for the sensitivity of the solution) ---------
    # p enters only through the 3 car-aero values a(p): d(grad_x L)/dp = d(grad_x L)/da . da/dp
    node_args = (W, K, aero_p, lam_f, lam_d + shift_right(lam_d), Lg[5:, :])
    mixed = [ca.jacobian(ca.gradient(Lk, z), aero), ca.jacobian(fs, aero), ca.jacobian(path, aero)]
    # the gradient's node function has only the mixed derivatives (the design Hessian's, below, more)
    Lk_a = ca.Function("node_Lxa", [z, kap, aero, sigma, lam, mu], mixed).expand()
    Lxa, fsa, patha = mapped(Lk_a)(*node_args)
    # mapped outputs are horizontally stacked (rows x 3N); node k occupies columns 3k..3k+2
    Lxa = ca.reshape(ca.densify(Lxa), 7, 3 * N)
    ga = ca.vertcat(-0.5 * h * (ca.densify(fsa) + shift_left_blocks(ca.densify(fsa), 3)), ca.densify(patha))
    a_p = ca.jacobian(aero_p, p)
    dp = A.function("nlp_dp", [w, p, lam_f, lam_g], [Lxa, ga, a_p],
                    ["x", "p", "lam_f", "lam_g"], ["Lxa", "ga", "a_p"])

    def build_dpp(threads: int) -> ca.Function:
        # second derivative of the Lagrangian in p: a_p' L_aa a_p + sum_i L_a_i hess(a_i).  Only the
        # design Hessian needs it, and the Hessians of a large aero model (vlm: ~5 s) are costly to
        # build, so it is built on first use
        Lk_aa = ca.Function("node_Laa", [z, kap, aero, sigma, lam, mu],
                            [ca.gradient(Lk, aero), ca.hessian(Lk, aero)[0]]).expand()
        La, Laa = _mapper(N, threads)(Lk_aa)(*node_args)
        La_sum = ca.sum2(La)
        Laa_sum = ca.reshape(ca.sum2(ca.reshape(ca.densify(Laa), 9, N)), 3, 3)
        Lpp = a_p.T @ Laa_sum @ a_p
        for i in range(3):
            Lpp = Lpp + La_sum[i] * ca.hessian(aero_p[i], p)[0]
        return ca.Function("nlp_dpp", [w, p, lam_f, lam_g], [Lpp], ["x", "p", "lam_f", "lam_g"], ["Lpp"])

    def build(threads: int = 1) -> dict:
        return {"grad_f": grad_f(threads), "jac_g": jac_g(threads), "hess_lag": hess_lag(threads),
                "_dp": dp(threads), "_dpp": LazyFunction(lambda: build_dpp(threads))}
    return build


class LazyFunction:
    """A CasADi Function built on its first call (for derivatives only some callers need)."""

    def __init__(self, build: Callable[[], ca.Function]):
        self._build = build
        self._f: ca.Function | None = None

    def __call__(self, *args):
        if self._f is None:
            self._f = self._build()
        return self._f(*args)


def shift_left_blocks(M, width: int):
    """Move column block k+1 (of ``width`` columns) to block k, periodically."""
    return ca.horzcat(M[:, width:], M[:, :width])


def blocks_to_rows(M: np.ndarray, rows_per_node: int, N: int) -> np.ndarray:
    """(r, 3N) node-stacked blocks -> (r*N, 3) rows in node-major order."""
    return M.reshape(rows_per_node, 3, N, order="F").transpose(2, 0, 1).reshape(N * rows_per_node, 3)


def _free_design_builder(tr: Transcription, car) -> Callable[[int], dict]:
    """Derivatives of the simultaneous NLP: the node blocks of the fixed-design NLP plus
    the dense design columns, all through the 3 car-aero values ``a(z_design)``
    (``threads -> {"grad_f", "jac_g", "hess_lag"}``, the assembly built once)."""
    N, h, nd = tr.N, tr.h, tr.n_design
    A = _Assembly(N)
    mapped = A.map
    r0, r1 = tr.reg
    z, kap, aero, fs, path, c, sigma, lam, mu, Lk, Hk, triu = _node_lagrangian(tr, car)
    aZ = ca.SX.sym("aZ", 3, nd)
    f_grad = ca.Function("node_grad", [z, kap, aero], [c, ca.gradient(c, z), ca.gradient(c, aero)]).expand()
    f_jac = ca.Function("node_jac", [z, kap, aero, aZ],
                        [fs, path, ca.vec(ca.jacobian(fs, z)), ca.vec(ca.jacobian(path, z)),
                         ca.jacobian(fs, aero) @ aZ, ca.jacobian(path, aero) @ aZ]).expand()
    f_hess = ca.Function("node_hess", [z, kap, aero, aZ, sigma, lam, mu],
                         [ca.vertcat(*[Hk[i, j] for i, j in triu]),
                          ca.jacobian(ca.gradient(Lk, z), aero) @ aZ,
                          ca.gradient(Lk, aero), ca.vec(ca.hessian(Lk, aero)[0])]).expand()

    x = ca.MX.sym("x", 7 * N + nd)
    p = ca.MX.sym("p", 0)
    w, Zd = x[: 7 * N], x[7 * N:]
    Zs = ca.MX.sym("zd", nd)
    aero_s = ca.substitute(tr.aero, tr.design_sym, Zs)
    lam_a = ca.MX.sym("lam_a", 3)
    F_aero = ca.Function("aero_of_z", [Zs, lam_a], [aero_s, ca.jacobian(aero_s, Zs),
                                                   ca.hessian(ca.dot(lam_a, aero_s), Zs)[0]])
    W = ca.reshape(w, 7, N)
    K = ca.DM(tr.kappa).T
    k = np.arange(N)
    nxt = (k + 1) % N

    def shift_left(M, width=1):
        return ca.horzcat(M[:, width:], M[:, :width])

    def shift_right(M):
        return ca.horzcat(M[:, -1], M[:, :-1])

    # objective and gradient
    aero_Z, a_Z, _ = F_aero(Zd, ca.DM.zeros(3))
    cval, cgrad, ca_grad = mapped(f_grad)(W, K, aero_Z)
    D = shift_left(W[5:, :]) - W[5:, :]
    f = ca.sum2(cval) + r0 * ca.sumsqr(D[0, :]) + r1 * ca.sumsqr(D[1, :])
    G = cgrad + ca.vertcat(ca.MX(5, N), -2 * ca.DM([r0, r1]) * (D - shift_right(D)))
    gZ = a_Z.T @ ca.sum2(ca_grad)
    grad_f = A.function("nlp_grad_f", [x, p], [f, ca.densify(ca.vertcat(ca.vec(G), gZ))],
                        ["x", "p"], ["f", "grad_f_x"])

    # constraints and Jacobian: node blocks + dense design columns
    fsv, pathv, Av, Bv, fsZ, pathZ = mapped(f_jac)(W, K, aero_Z, a_Z)
    defect = shift_left(W[:5, :]) - W[:5, :] - 0.5 * h * (fsv + shift_left(fsv))
    g = ca.vec(ca.vertcat(defect, pathv))
    E = np.zeros((5, 7))
    E[:5, :5] = np.eye(5)
    Ev = ca.DM(E.ravel(order="F"))
    D0 = -Ev - 0.5 * h * Av
    D1 = Ev - 0.5 * h * shift_left(Av)
    DZ = -0.5 * h * (ca.densify(fsZ) + shift_left(ca.densify(fsZ), nd))  # (5, nd*N)
    vals = ca.vertcat(ca.vec(ca.densify(ca.vertcat(D0, D1, Bv))), ca.vec(ca.vertcat(DZ, ca.densify(pathZ))))
    e35, e21 = np.arange(35), np.arange(21)
    eZ = np.arange(8 * nd)  # vec of an (8, nd) block: row e % 8, design column e // 8
    rows = np.concatenate([
        (8 * k[:, None] + e35 % 5).ravel(), (8 * k[:, None] + e35 % 5).ravel(),
        (8 * k[:, None] + 5 + e21 % 3).ravel()])
    cols = np.concatenate([
        (7 * k[:, None] + e35 // 5).ravel(), (7 * nxt[:, None] + e35 // 5).ravel(),
        (7 * k[:, None] + e21 // 3).ravel()])
    # node-block order of the W part is node-major per block type; rebuild it to match vals
    rows_w = np.concatenate([(8 * k[:, None] + e35 % 5), (8 * k[:, None] + e35 % 5),
                             (8 * k[:, None] + 5 + e21 % 3)], axis=1).ravel()
    cols_w = np.concatenate([(7 * k[:, None] + e35 // 5), (7 * nxt[:, None] + e35 // 5),
                             (7 * k[:, None] + e21 // 3)], axis=1).ravel()
    del rows, cols
    # design part: vec of vertcat(DZ, pathZ) (8, nd*N): entry (r, nd*k + j) -> row 8k + r, col 7N + j
    r_idx = np.tile(np.arange(8), nd * N)
    c_idx = np.repeat(np.arange(nd * N), 8)
    rows_z = 8 * (c_idx // nd) + r_idx
    cols_z = 7 * N + c_idx % nd
    del eZ
    spJ, permJ = _ccs(8 * N, 7 * N + nd, np.concatenate([rows_w, rows_z]), np.concatenate([cols_w, cols_z]))
    J = ca.sparsity_cast(vals[permJ.tolist()], spJ)
    jac_g = A.function("nlp_jac_g", [x, p], [g, J], ["x", "p"], ["g", "jac_g_x"])

    # Lagrangian Hessian (upper triangle)
    lam_f = ca.MX.sym("lam_f")
    lam_g = ca.MX.sym("lam_g", 8 * N)
    Lg = ca.reshape(lam_g, 8, N)
    lam_d = Lg[:5, :]
    hv, hWZ, La, Laa = mapped(f_hess)(W, K, aero_Z, a_Z, lam_f, lam_d + shift_right(lam_d), Lg[5:, :])
    La_sum = ca.sum2(La)
    Laa_sum = ca.reshape(ca.sum2(ca.densify(Laa)), 3, 3)
    HZZ = a_Z.T @ Laa_sum @ a_Z + F_aero(Zd, La_sum)[2]
    ti = np.array([i for i, _ in triu])
    tj = np.array([j for _, j in triu])
    hrows = [(7 * k[:, None] + ti).ravel()]
    hcols = [(7 * k[:, None] + tj).ravel()]
    hvals = [ca.vec(ca.densify(hv))]
    for idx, r in ((5, r0), (6, r1)):
        if r:
            a, b = 7 * k + idx, 7 * nxt + idx
            hrows.append(np.minimum(a, b))
            hcols.append(np.maximum(a, b))
            hvals.append(ca.repmat(-2 * r * lam_f, N, 1))
    # W-Z cross blocks: hWZ is (7, nd*N); entry (i, nd*k + j) -> (7k + i, 7N + j)
    r_idx = np.tile(np.arange(7), nd * N)
    c_idx = np.repeat(np.arange(nd * N), 7)
    hrows.append(7 * (c_idx // nd) + r_idx)
    hcols.append(7 * N + c_idx % nd)
    hvals.append(ca.vec(ca.densify(hWZ)))
    # Z-Z block (upper triangle, column-major)
    zi, zj = np.triu_indices(nd)
    order = np.lexsort((zi, zj))
    zi, zj = zi[order], zj[order]
    hrows.append(7 * N + zi)
    hcols.append(7 * N + zj)
    HZZd = ca.densify(HZZ)
    hvals.append(ca.vertcat(*[HZZd[int(i), int(j)] for i, j in zip(zi, zj)]))
    spH, permH = _ccs(7 * N + nd, 7 * N + nd, np.concatenate(hrows), np.concatenate(hcols))
    H = ca.sparsity_cast(ca.vertcat(*hvals)[permH.tolist()], spH)
    hess_lag = A.function("nlp_hess_l", [x, p, lam_f, lam_g], [H],
                          ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
    return lambda threads=1: {"grad_f": grad_f(threads), "jac_g": jac_g(threads), "hess_lag": hess_lag(threads)}
