"""A stage-wise formulation of the lap NLP for structure-exploiting OCP solvers (fatrop).

Prototype: not used by :class:`~winglap.ocp.solver.lap.LapOCP`; ``benchmarks/bench_solvers.py``
measures it and ``docs/solver_candidates.md`` says what it gives.

fatrop solves an OCP whose variables are ordered stage by stage, ``[x_0, u_0, x_1, u_1, ...,
x_K]``, whose constraint rows are, per stage, the explicit dynamics ``x_{k+1} = F_k(x_k, u_k)``
then the stage's path constraints, and whose Lagrangian Hessian is block diagonal by stage.
The lap NLP (:mod:`winglap.ocp.nlp.transcription`) has none of these as it is: the trapezoidal
defect of interval k depends nonlinearly on node k+1 (an implicit dynamics), and the lap is
periodic (node N is node 0). Here, with N nodes and K = N stages:

* the stage state is ``S_k = [x_k, u_k]`` (node k's 7 scaled variables), and from stage 1 on
  also ``C_k``, a copy of node 0 carried unchanged along the lap (14 states);
* the stage control is ``w_k``, a proposal for node k+1's variables (7);
* the dynamics are linear: ``S_{k+1} = w_k`` and ``C_{k+1} = C_k`` (``C_1 = S_0``);
* the path constraints of stage k are the trapezoidal defect between ``S_k`` and ``w_k`` (5
  equalities) and the friction ellipses and power of node k (3, <= 1);
* the periodicity is the terminal constraint ``S_K = C_K``;
* the stage cost is node k's share of the lap time plus the control-rate regularisation
  between ``S_k`` and ``w_k``, so every nonlinearity sits inside one stage.

The NLP is the same as the lap NLP (same objective, constraints and bounds on the node
variables), with 3 N variables more; its optimum reproduces the lap time to solver tolerance.
Derivatives are CasADi's of the SX-expanded graph, not the hand-built ones of
:mod:`winglap.ocp.nlp.derivatives`.
"""
from __future__ import annotations

import os
import tempfile
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from winglap.ocp.nlp.layout import N_PATH, N_STATES, NODE_VARS, U_SCALE, X_SCALE
from winglap.ocp.nlp.transcription import node_function

#: sizes of one stage: the node's variables, the carried copy of node 0, the stage control
N_NODE = NODE_VARS
N_CONTROL = NODE_VARS
N_STAGE_ROWS = N_STATES + N_PATH


@dataclass
class StagewiseNLP:
    """The stage-wise NLP, its bounds and the fatrop structure (``nx``, ``nu``, ``ng`` per stage)."""

    nlp: dict
    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    nx: list
    nu: list
    ng: list
    N: int
    h: float
    T_ref: float
    #: indices of node k's 7 variables (rows k) in the stage-wise decision vector
    node_index: np.ndarray
    #: indices of w_k (the proposal for node k+1) and of C_k (k >= 1) in the decision vector
    control_index: np.ndarray
    copy_index: np.ndarray

    @property
    def structure(self) -> dict:
        """fatrop's manual structure options."""
        return {"structure_detection": "manual", "N": self.N, "nx": self.nx, "nu": self.nu, "ng": self.ng}

    def start(self, w_nodes: np.ndarray) -> np.ndarray:
        """The stage-wise start from a lap-NLP decision vector (node-major, scaled)."""
        W = np.asarray(w_nodes, float)[: N_NODE * self.N].reshape(self.N, N_NODE)
        v = np.zeros(self.lbx.size)
        v[self.node_index[: self.N]] = W
        v[self.node_index[self.N]] = W[0]
        v[self.control_index] = np.roll(W, -1, axis=0)
        v[self.copy_index] = W[0]
        return v

    def nodes(self, v: np.ndarray) -> np.ndarray:
        """The lap-NLP decision vector (node-major, scaled) of a stage-wise solution."""
        return np.asarray(v, float).ravel()[self.node_index[: self.N]].ravel()


def stage_function(car, h: float, T_ref: float, reg: tuple[float, float]) -> ca.Function:
    """One stage ``(S[7], w[7], kappa_k, kappa_k1, aero[3]) -> (rows[8], cost)``: the scaled
    trapezoidal defect between node k (S) and node k+1 (w), node k's path constraints, and node
    k's lap-time share [s] / T_ref plus the control-rate regularisation between the two."""
    node = node_function(car)
    S, w = ca.SX.sym("S", N_NODE), ca.SX.sym("w", N_CONTROL)
    kk, k1 = ca.SX.sym("kappa_k"), ca.SX.sym("kappa_k1")
    aero = ca.SX.sym("aero", 3)
    xs, us = S[:N_STATES], S[N_STATES:]
    xs1, us1 = w[:N_STATES], w[N_STATES:]
    dx0, path, dt_ds = node(xs * X_SCALE, us * U_SCALE, kk, aero)
    dx1, _, _ = node(xs1 * X_SCALE, us1 * U_SCALE, k1, aero)
    defect = xs1 - xs - 0.5 * h * (dx0 / X_SCALE + dx1 / X_SCALE)
    du = us1 - us
    cost = h * dt_ds / T_ref + reg[0] * du[0] ** 2 + reg[1] * du[1] ** 2
    return ca.Function("stage", [S, w, kk, k1, aero], [ca.vertcat(defect, path), cost])


def _layout(N: int):
    """nx, nu, ng per stage and the offsets of every block in the decision vector."""
    nx = [N_NODE] + [2 * N_NODE] * N
    nu = [N_CONTROL] * N + [0]
    ng = [N_STAGE_ROWS] * N + [N_NODE]
    starts = np.concatenate([[0], np.cumsum(np.add(nx, nu))])
    node_index = np.array([starts[k] + np.arange(N_NODE) for k in range(N + 1)])
    control_index = np.array([starts[k] + nx[k] + np.arange(N_CONTROL) for k in range(N)])
    copy_index = np.array([starts[k] + N_NODE + np.arange(N_NODE) for k in range(1, N + 1)])
    return nx, nu, ng, int(starts[-1]), node_index, control_index, copy_index


def stagewise_nlp(tr, car) -> StagewiseNLP:
    """The stage-wise NLP of transcription ``tr`` (a fixed-design lap NLP, theta = its ``p``)."""
    if tr.free_design:
        raise ValueError("the stage-wise formulation is for fixed designs")
    N, h = tr.N, tr.h
    nx, nu, ng, n, node_index, control_index, copy_index = _layout(N)
    V = ca.MX.sym("V", n)
    P = ca.MX.sym("p", tr.nlp["p"].numel())
    aero = ca.Function("aero", [tr.design_sym], [tr.aero])(P)
    S = ca.horzcat(*[V[node_index[k]] for k in range(N + 1)])  # 7 x (N+1)
    Wc = ca.horzcat(*[V[control_index[k]] for k in range(N)])  # 7 x N
    C = ca.horzcat(*[V[copy_index[k - 1]] for k in range(1, N + 1)])  # 7 x N: C_1..C_N
    kap = np.asarray(tr.kappa, float)
    F = stage_function(car, h, tr.T_ref, tr.reg).map(N, "serial")
    rows, cost = F(S[:, :N], Wc, ca.DM(kap).T, ca.DM(np.roll(kap, -1)).T, aero)
    gap_S = S[:, 1:] - Wc  # S_{k+1} - w_k
    gap_C = C - ca.horzcat(S[:, 0], C[:, : N - 1])  # C_{k+1} - C_k, C_1 - S_0
    g = ca.vertcat(ca.vec(ca.vertcat(gap_S, gap_C, rows)), S[:, N] - C[:, N - 1])
    lbx, ubx = np.full(n, -np.inf), np.full(n, np.inf)
    lb_nodes = tr.lbx.reshape(N, N_NODE)
    ub_nodes = tr.ubx.reshape(N, N_NODE)
    lbx[node_index[:N]] = lb_nodes
    ubx[node_index[:N]] = ub_nodes
    stage_lo = np.r_[np.zeros(2 * N_NODE), tr.lbg[:N_STAGE_ROWS]]
    stage_hi = np.r_[np.zeros(2 * N_NODE), tr.ubg[:N_STAGE_ROWS]]
    lbg = np.r_[np.tile(stage_lo, N), np.zeros(N_NODE)]
    ubg = np.r_[np.tile(stage_hi, N), np.zeros(N_NODE)]
    nlp = {"x": V, "p": P, "f": ca.sum2(cost), "g": g}
    return StagewiseNLP(nlp, lbx, ubx, lbg, ubg, nx, nu, ng, N, h, tr.T_ref,
                        node_index, control_index, copy_index)


def fatrop_solver(sw: StagewiseNLP, tol: float = 1e-9, max_iter: int = 3000,
                  print_level: int = 0, extra: dict | None = None) -> ca.Function:
    """fatrop on the stage-wise NLP (SX-expanded, the manual structure of ``sw``).

    The CasADi plugin writes ``nlp_hess_l.casadi`` into the working directory when it builds
    the solver, so it is built in a temporary directory."""
    fopts = {"tol": tol, "max_iter": max_iter, "print_level": print_level}
    fopts.update(extra or {})
    opts = dict(sw.structure, expand=True, print_time=False, error_on_fail=False, fatrop=fopts,
                equality=[bool(lo == hi) for lo, hi in zip(sw.lbg, sw.ubg)])
    return _in_tempdir(lambda: ca.nlpsol("lap_fatrop", "fatrop", sw.nlp, opts))


def ipopt_solver(sw: StagewiseNLP, ipopt: dict) -> ca.Function:
    """Ipopt on the same stage-wise NLP (SX-expanded): the reference for fatrop."""
    return ca.nlpsol("lap_stagewise_ipopt", "ipopt", sw.nlp,
                     {"expand": True, "print_time": False, "error_on_fail": False, "ipopt": ipopt})


def solve(solver: ca.Function, sw: StagewiseNLP, w_nodes: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, dict, float]:
    """One cold solve from the lap-NLP start ``w_nodes`` at parameter ``p``: the lap-NLP
    decision vector of the solution, the solver's statistics, the wall time [s]."""
    t0 = time.perf_counter()
    sol = solver(x0=sw.start(w_nodes), p=p, lbx=sw.lbx, ubx=sw.ubx, lbg=sw.lbg, ubg=sw.ubg)
    wall = time.perf_counter() - t0
    return sw.nodes(np.array(sol["x"]).ravel()), dict(solver.stats()), wall


def _in_tempdir(make):
    here = os.getcwd()
    with tempfile.TemporaryDirectory(prefix="winglap_fatrop_") as d:
        os.chdir(d)
        try:
            return make()
        finally:
            os.chdir(here)
