"""Hand-assembled sparse derivatives of the lap NLP from per-node SX functions.

CasADi's automatic NLP derivatives either expand the whole NLP to SX (a few
seconds of symbolic work per thousand nodes) or colour the MX graph (many
sweeps per evaluation).  The lap NLP has a simple structure -- every node's
physics touches only that node's variables (:mod:`.layout`) -- so its derivatives are built
here from three tiny SX functions differentiated once and ``map``-ped over the
grid:

* gradient: ``d c_k / d z_k`` of the node's lap-time contribution;
* constraint Jacobian: ``A_k = d fs_k / d z_k`` (scaled state derivative) and
  ``B_k = d path_k / d z_k``; defect k is ``z_{k+1}[:5] - z_k[:5] - h/2 (fs_k +
  fs_{k+1})``, so its rows are ``-E - h/2 A_k`` and ``E - h/2 A_{k+1}``;
* Lagrangian Hessian: block-diagonal per node, ``hess_z(sigma c_k + mu_k
  . path_k - h/2 (lam_k + lam_{k-1}) . fs_k)``, plus the constant couplings of
  the control-rate regularisation.

The values are gathered into CCS order with one permutation and cast to the
sparsity pattern.  Used for the fixed-design NLP and, with the dense design
columns added, for the simultaneous one; results agree with CasADi's own
derivatives to round-off (tested).  With ``threads > 1`` the
maps run their nodes on that many threads (CasADi's thread map): every node's
values come from the same instructions as in the serial map, so the outputs
are the same to the bit (tested).
"""
from __future__ import annotations

from typing import Callable

import casadi as ca

import numpy as np

from winglap.ocp.nlp.layout import (CONTROL_VARS, DELTA, FX, N_CAR_AERO, N_PATH, N_STATES, NODE_ROWS,
                                    NODE_VARS, PATH_ROWS, STATE_VARS, U_SCALE, X_SCALE, design_offset,
                                    n_rows, n_variables, row_index, var_index)
from winglap.ocp.nlp.node_code import node_table
from winglap.ocp.nlp.transcription import Transcription, node_function

#: entries of a node's Jacobian blocks: the defects' (states x variables) and the path rows'
N_DEFECT_JAC = N_STATES * NODE_VARS
N_PATH_JAC = N_PATH * NODE_VARS


def _ccs(nrow: int, ncol: int, rows: np.ndarray, cols: np.ndarray):
    """Sparsity of the triplets and the permutation from triplet order to CCS order."""
    perm = np.lexsort((rows, cols))
    sp = ca.Sparsity.triplet(nrow, ncol, rows[perm].tolist(), cols[perm].tolist())
    if sp.nnz() != rows.size:
        raise AssertionError("duplicate entries in a hand-built sparsity pattern")
    return sp, perm


def _node_lagrangian(tr: Transcription, car):
    """The per-node SX pieces both NLP variants differentiate.

    Node k's share of the Lagrangian in its scaled variables ``z`` (``NODE_VARS``):
    ``sigma (c + reg) + mu . path - h/2 lam . fs`` with ``lam`` the sum of the
    defect multipliers of intervals k and k-1 (``fs`` enters both).
    Returns ``(z, kappa, aero, fs, path, c, sigma, lam, mu, L_k, hess_z L_k, triu)``.
    """
    node = node_function(car)
    z = ca.SX.sym("z", NODE_VARS)
    kap = ca.SX.sym("kappa")
    aero = ca.SX.sym("aero", N_CAR_AERO)
    dx, path, dt_ds = node(z[STATE_VARS] * X_SCALE, z[CONTROL_VARS] * U_SCALE, kap, aero)
    fs = dx / X_SCALE
    c = tr.h * dt_ds / tr.T_ref
    sigma = ca.SX.sym("sigma")
    lam = ca.SX.sym("lam", N_STATES)
    mu = ca.SX.sym("mu", N_PATH)
    r0, r1 = tr.reg
    Lk = sigma * (c + 2 * r0 * z[DELTA] ** 2 + 2 * r1 * z[FX] ** 2) + ca.dot(mu, path) - 0.5 * tr.h * ca.dot(lam, fs)
    Hk = ca.hessian(Lk, z)[0]
    triu = [(i, j) for j in range(NODE_VARS) for i in range(j + 1)]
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

        def build(threads: int, nodes: dict | None = None) -> ca.Function:
            # nodes: node Function name -> its compiled external (winglap.ocp.nlp.node_code)
            mapped = _mapper(self.N, threads)
            vals = []
            for f, args, _ in calls:
                r = mapped((nodes or {}).get(f.name(), f))(*args)
                vals += list(r) if isinstance(r, (list, tuple)) else [r]
            res = asm(*ins, *vals)
            return ca.Function(name, list(ins), list(res) if isinstance(res, (list, tuple)) else [res],
                               names_in, names_out)
        return build


def nlp_derivative_functions(tr: Transcription, car, threads: int = 1, node_code: str = "vm") -> dict:
    """``{"grad_f", "jac_g", "hess_lag"}`` Functions for ``nlpsol`` options (and the parameter
    derivatives of the gradient, ``_dp``/``_dpp``); ``threads`` evaluate the nodes;
    ``node_code``: "vm" (the default here: pure CasADi Functions, as the C export needs them) or
    "compiled" (:mod:`.node_code`)."""
    return nlp_derivative_builder(tr, car)(threads, node_code)


def nlp_derivative_builder(tr: Transcription, car) -> Callable[[int], dict]:
    """``threads -> nlp_derivative_functions(tr, car, threads)``, the assembly built once."""
    if tr.free_design:
        return _free_design_builder(tr, car)
    N, h = tr.N, tr.h
    A = _Assembly(N)
    mapped = A.map
    z, kap, aero, fs, path, c, sigma, lam, mu, Lk, Hk, triu = _node_lagrangian(tr, car)
    f_grad = ca.Function("node_grad", [z, kap, aero], [c, ca.gradient(c, z)]).expand()
    f_jac = ca.Function("node_jac", [z, kap, aero],
                        [fs, path, ca.vec(ca.jacobian(fs, z)), ca.vec(ca.jacobian(path, z))]).expand()
    f_hess = ca.Function("node_hess", [z, kap, aero, sigma, lam, mu],
                         [ca.vertcat(*[Hk[i, j] for i, j in triu])]).expand()

    w = ca.MX.sym("x", n_variables(N))
    p = ca.MX.sym("p", tr.n_design)
    aero_p = ca.substitute(tr.aero, tr.nlp["p"], p)
    W = ca.reshape(w, NODE_VARS, N)
    K = ca.DM(tr.kappa).T

    # --- objective and gradient -------------------------------------------
    cval, cgrad = mapped(f_grad)(W, K, aero_p)
    f, G = _objective(W, cval, cgrad, tr.reg)
    grad_f = A.function("nlp_grad_f", [w, p], [f, ca.densify(ca.vec(G))], ["x", "p"], ["f", "grad_f_x"])

    # --- constraints and Jacobian -----------------------------------------
    fsv, pathv, Av, Bv = mapped(f_jac)(W, K, aero_p)
    g, vals = _constraints(W, fsv, pathv, Av, Bv, h)
    rows, cols = _jacobian_pattern(N)
    spJ, permJ = _ccs(n_rows(N), n_variables(N), rows, cols)
    J = ca.sparsity_cast(vals[permJ.tolist()], spJ)
    jac_g = A.function("nlp_jac_g", [w, p], [g, J], ["x", "p"], ["g", "jac_g_x"])

    # --- Lagrangian Hessian (upper triangle) ---------------------------------
    lam_f, lam_g, lam_node, mu_node = _multipliers(N)
    hv = mapped(f_hess)(W, K, aero_p, lam_f, lam_node, mu_node)
    hrows, hcols, hvals = _hessian_blocks(N, triu, hv, tr.reg, lam_f)
    spH, permH = _ccs(n_variables(N), n_variables(N), np.concatenate(hrows), np.concatenate(hcols))
    H = ca.sparsity_cast(ca.vertcat(*hvals)[permH.tolist()], spH)
    hess_lag = A.function("nlp_hess_l", [w, p, lam_f, lam_g], [H],
                          ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
    # --- parameter derivatives (for the sensitivity of the solution) ---------
    # p enters only through the car-aero values a(p): d(grad_x L)/dp = d(grad_x L)/da . da/dp
    node_args = (W, K, aero_p, lam_f, lam_node, mu_node)
    mixed = [ca.jacobian(ca.gradient(Lk, z), aero), ca.jacobian(fs, aero), ca.jacobian(path, aero)]
    # the gradient's node function has only the mixed derivatives (the design Hessian's, below, more)
    Lk_a = ca.Function("node_Lxa", [z, kap, aero, sigma, lam, mu], mixed).expand()
    Lxa, fsa, patha = mapped(Lk_a)(*node_args)
    # mapped outputs are horizontally stacked (rows x N_CAR_AERO*N); node k's block is its k-th
    Lxa = ca.reshape(ca.densify(Lxa), NODE_VARS, N_CAR_AERO * N)
    ga = ca.vertcat(-0.5 * h * (ca.densify(fsa) + shift_left(ca.densify(fsa), N_CAR_AERO)),
                    ca.densify(patha))
    a_p = ca.jacobian(aero_p, p)
    dp = A.function("nlp_dp", [w, p, lam_f, lam_g], [Lxa, ga, a_p],
                    ["x", "p", "lam_f", "lam_g"], ["Lxa", "ga", "a_p"])

    def build_dpp(threads: int) -> ca.Function:
        # second derivative of the Lagrangian in p: a_p' L_aa a_p + sum_i L_a_i hess(a_i).  Only the
        # design Hessian needs it, and the Hessians of a large aero model are costly to build, so
        # it is built on first use
        Lk_aa = ca.Function("node_Laa", [z, kap, aero, sigma, lam, mu],
                            [ca.gradient(Lk, aero), ca.hessian(Lk, aero)[0]]).expand()
        La, Laa = _mapper(N, threads)(Lk_aa)(*node_args)
        La_sum = ca.sum2(La)
        Laa_sum = ca.reshape(ca.sum2(ca.reshape(ca.densify(Laa), N_CAR_AERO ** 2, N)), N_CAR_AERO, N_CAR_AERO)
        Lpp = a_p.T @ Laa_sum @ a_p
        for i in range(N_CAR_AERO):
            Lpp = Lpp + La_sum[i] * ca.hessian(aero_p[i], p)[0]
        return ca.Function("nlp_dpp", [w, p, lam_f, lam_g], [Lpp], ["x", "p", "lam_f", "lam_g"], ["Lpp"])

    nodes = node_table([f_grad, f_jac, f_hess, Lk_a])

    def build(threads: int = 1, node_code: str | None = None) -> dict:
        """The derivative set on ``threads`` threads; ``node_code`` "compiled" or "vm" (default:
        :func:`~winglap.ocp.nlp.node_code.node_code_mode`)."""
        nd = nodes(node_code)
        return {"grad_f": grad_f(threads, nd), "jac_g": jac_g(threads, nd), "hess_lag": hess_lag(threads, nd),
                "_dp": dp(threads, nd), "_dpp": LazyFunction(lambda: build_dpp(threads))}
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


def shift_left(M, width: int = 1):
    """Move column block k+1 (of ``width`` columns) to block k, periodically."""
    return ca.horzcat(M[:, width:], M[:, :width])


def shift_right(M):
    """Column k-1 at column k, periodically."""
    return ca.horzcat(M[:, -1], M[:, :-1])


def blocks_to_rows(M: np.ndarray, rows_per_node: int, N: int) -> np.ndarray:
    """(r, 3N) node-stacked blocks -> (r*N, 3) rows in node-major order (3: the car-aero values)."""
    return M.reshape(rows_per_node, N_CAR_AERO, N, order="F").transpose(2, 0, 1).reshape(
        N * rows_per_node, N_CAR_AERO)


def _multipliers(N: int):
    """``(lam_f, lam_g, lam_node, mu_node)``: the Lagrangian's multiplier symbols, and per node
    (columns) the sum of the defect multipliers of intervals k and k-1 (the state derivative at
    node k enters both defects) and the path rows' multipliers."""
    lam_f = ca.MX.sym("lam_f")
    lam_g = ca.MX.sym("lam_g", n_rows(N))
    Lg = ca.reshape(lam_g, NODE_ROWS, N)
    lam_d = Lg[:N_STATES, :]
    return lam_f, lam_g, lam_d + shift_right(lam_d), Lg[PATH_ROWS, :]


def _objective(W, cval, cgrad, reg):
    """The objective (lap time over T_ref plus the control-rate regularisation) and its gradient
    (NODE_VARS x N) from the mapped node values ``cval`` and gradients ``cgrad``."""
    r0, r1 = reg
    N = W.size2()
    D = shift_left(W[CONTROL_VARS, :]) - W[CONTROL_VARS, :]
    f = ca.sum2(cval) + r0 * ca.sumsqr(D[0, :]) + r1 * ca.sumsqr(D[1, :])
    G = cgrad + ca.vertcat(ca.MX(N_STATES, N), -2 * ca.DM([r0, r1]) * (D - shift_right(D)))
    return f, G


def _constraints(W, fsv, pathv, Av, Bv, h: float):
    """``(g, the node blocks' Jacobian values)``: g node-major; the values per node the defect's
    blocks at node k and at node k+1, then the path rows' block (the order of
    :func:`_jacobian_pattern`)."""
    defect = shift_left(W[STATE_VARS, :]) - W[STATE_VARS, :] - 0.5 * h * (fsv + shift_left(fsv))
    g = ca.vec(ca.vertcat(defect, pathv))
    E = np.zeros((N_STATES, NODE_VARS))
    E[:, STATE_VARS] = np.eye(N_STATES)
    Ev = ca.DM(E.ravel(order="F"))
    D0 = -Ev - 0.5 * h * Av
    D1 = Ev - 0.5 * h * shift_left(Av)
    return g, ca.vec(ca.densify(ca.vertcat(D0, D1, Bv)))


def _jacobian_pattern(N: int) -> tuple[np.ndarray, np.ndarray]:
    """Rows and columns of the node blocks of the constraint Jacobian, in the order of
    :func:`_constraints`'s values: per node, d defect_k / d z_k, d defect_k / d z_{k+1} (each
    column-major N_STATES x NODE_VARS) and d path_k / d z_k (N_PATH x NODE_VARS)."""
    k = np.arange(N)[:, None]
    nxt = (k + 1) % N
    eA, eB = np.arange(N_DEFECT_JAC), np.arange(N_PATH_JAC)
    rows = np.concatenate([row_index(k, eA % N_STATES), row_index(k, eA % N_STATES),
                           row_index(k, N_STATES + eB % N_PATH)], axis=1)
    cols = np.concatenate([var_index(k, eA // N_STATES), var_index(nxt, eA // N_STATES),
                           var_index(k, eB // N_PATH)], axis=1)
    return rows.ravel(), cols.ravel()


def _hessian_blocks(N: int, triu: list, hv, reg, lam_f) -> tuple[list, list, list]:
    """Rows, columns and values of the Lagrangian Hessian's node blocks (upper triangle, values
    ``hv`` of the mapped node Hessian) and of the control-rate regularisation's couplings of
    node k with node k+1."""
    k = np.arange(N)
    nxt = (k + 1) % N
    ti = np.array([i for i, _ in triu])
    tj = np.array([j for _, j in triu])
    hrows = [var_index(k[:, None], ti).ravel()]
    hcols = [var_index(k[:, None], tj).ravel()]
    hvals = [ca.vec(ca.densify(hv))]
    for idx, r in ((DELTA, reg[0]), (FX, reg[1])):
        if r:
            a, b = var_index(k, idx), var_index(nxt, idx)
            hrows.append(np.minimum(a, b))
            hcols.append(np.maximum(a, b))
            hvals.append(ca.repmat(-2 * r * lam_f, N, 1))
    return hrows, hcols, hvals


def _free_design_builder(tr: Transcription, car) -> Callable[[int], dict]:
    """Derivatives of the simultaneous NLP: the node blocks of the fixed-design NLP plus
    the dense design columns, all through the car-aero values ``a(z_design)``
    (``threads -> {"grad_f", "jac_g", "hess_lag"}``, the assembly built once)."""
    N, h, nd = tr.N, tr.h, tr.n_design
    A = _Assembly(N)
    mapped = A.map
    z, kap, aero, fs, path, c, sigma, lam, mu, Lk, Hk, triu = _node_lagrangian(tr, car)
    aZ = ca.SX.sym("aZ", N_CAR_AERO, nd)
    f_grad = ca.Function("node_grad", [z, kap, aero], [c, ca.gradient(c, z), ca.gradient(c, aero)]).expand()
    f_jac = ca.Function("node_jac", [z, kap, aero, aZ],
                        [fs, path, ca.vec(ca.jacobian(fs, z)), ca.vec(ca.jacobian(path, z)),
                         ca.jacobian(fs, aero) @ aZ, ca.jacobian(path, aero) @ aZ]).expand()
    f_hess = ca.Function("node_hess", [z, kap, aero, aZ, sigma, lam, mu],
                         [ca.vertcat(*[Hk[i, j] for i, j in triu]),
                          ca.jacobian(ca.gradient(Lk, z), aero) @ aZ,
                          ca.gradient(Lk, aero), ca.vec(ca.hessian(Lk, aero)[0])]).expand()

    nz = design_offset(N)
    x = ca.MX.sym("x", n_variables(N, nd))
    p = ca.MX.sym("p", 0)
    w, Zd = x[:nz], x[nz:]
    Zs = ca.MX.sym("zd", nd)
    aero_s = ca.substitute(tr.aero, tr.design_sym, Zs)
    lam_a = ca.MX.sym("lam_a", N_CAR_AERO)
    F_aero = ca.Function("aero_of_z", [Zs, lam_a], [aero_s, ca.jacobian(aero_s, Zs),
                                                   ca.hessian(ca.dot(lam_a, aero_s), Zs)[0]])
    W = ca.reshape(w, NODE_VARS, N)
    K = ca.DM(tr.kappa).T

    # objective and gradient
    aero_Z, a_Z, _ = F_aero(Zd, ca.DM.zeros(N_CAR_AERO))
    cval, cgrad, ca_grad = mapped(f_grad)(W, K, aero_Z)
    f, G = _objective(W, cval, cgrad, tr.reg)
    gZ = a_Z.T @ ca.sum2(ca_grad)
    grad_f = A.function("nlp_grad_f", [x, p], [f, ca.densify(ca.vertcat(ca.vec(G), gZ))],
                        ["x", "p"], ["f", "grad_f_x"])

    # constraints and Jacobian: node blocks + dense design columns
    fsv, pathv, Av, Bv, fsZ, pathZ = mapped(f_jac)(W, K, aero_Z, a_Z)
    g, vals_w = _constraints(W, fsv, pathv, Av, Bv, h)
    DZ = -0.5 * h * (ca.densify(fsZ) + shift_left(ca.densify(fsZ), nd))  # (N_STATES, nd*N)
    vals = ca.vertcat(vals_w, ca.vec(ca.vertcat(DZ, ca.densify(pathZ))))
    rows_w, cols_w = _jacobian_pattern(N)
    # design part: vec of vertcat(DZ, pathZ) (NODE_ROWS, nd*N): entry (r, nd*k + j) -> row r of node
    # k, design column j
    r_idx = np.tile(np.arange(NODE_ROWS), nd * N)
    c_idx = np.repeat(np.arange(nd * N), NODE_ROWS)
    rows_z = row_index(c_idx // nd, r_idx)
    cols_z = nz + c_idx % nd
    spJ, permJ = _ccs(n_rows(N), n_variables(N, nd), np.concatenate([rows_w, rows_z]),
                      np.concatenate([cols_w, cols_z]))
    J = ca.sparsity_cast(vals[permJ.tolist()], spJ)
    jac_g = A.function("nlp_jac_g", [x, p], [g, J], ["x", "p"], ["g", "jac_g_x"])

    # Lagrangian Hessian (upper triangle)
    lam_f, lam_g, lam_node, mu_node = _multipliers(N)
    hv, hWZ, La, Laa = mapped(f_hess)(W, K, aero_Z, a_Z, lam_f, lam_node, mu_node)
    La_sum = ca.sum2(La)
    Laa_sum = ca.reshape(ca.sum2(ca.densify(Laa)), N_CAR_AERO, N_CAR_AERO)
    HZZ = a_Z.T @ Laa_sum @ a_Z + F_aero(Zd, La_sum)[2]
    hrows, hcols, hvals = _hessian_blocks(N, triu, hv, tr.reg, lam_f)
    # W-Z cross blocks: hWZ is (NODE_VARS, nd*N); entry (i, nd*k + j) -> (variable i of node k, design j)
    r_idx = np.tile(np.arange(NODE_VARS), nd * N)
    c_idx = np.repeat(np.arange(nd * N), NODE_VARS)
    hrows.append(var_index(c_idx // nd, r_idx))
    hcols.append(nz + c_idx % nd)
    hvals.append(ca.vec(ca.densify(hWZ)))
    # Z-Z block (upper triangle, column-major)
    zi, zj = np.triu_indices(nd)
    order = np.lexsort((zi, zj))
    zi, zj = zi[order], zj[order]
    hrows.append(nz + zi)
    hcols.append(nz + zj)
    HZZd = ca.densify(HZZ)
    hvals.append(ca.vertcat(*[HZZd[int(i), int(j)] for i, j in zip(zi, zj)]))
    spH, permH = _ccs(n_variables(N, nd), n_variables(N, nd), np.concatenate(hrows), np.concatenate(hcols))
    H = ca.sparsity_cast(ca.vertcat(*hvals)[permH.tolist()], spH)
    hess_lag = A.function("nlp_hess_l", [x, p, lam_f, lam_g], [H],
                          ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
    nodes = node_table([f_grad, f_jac, f_hess])

    def build(threads: int = 1, node_code: str | None = None) -> dict:
        """The derivative set on ``threads`` threads; ``node_code`` "compiled" or "vm" (default:
        :func:`~winglap.ocp.nlp.node_code.node_code_mode`)."""
        nd = nodes(node_code)
        return {"grad_f": grad_f(threads, nd), "jac_g": jac_g(threads, nd), "hess_lag": hess_lag(threads, nd)}
    return build
