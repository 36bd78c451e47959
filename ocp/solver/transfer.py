"""A solution of the lap NLP on one grid as the warm start of the same lap on another grid.

The node layout (:mod:`winglap.ocp.nlp.layout`) is node-major and the lap is periodic, so a
solution on N_c nodes carries over to N_f nodes by interpolating every node quantity along the
arc length, wrapping at the finish line:

* the primal variables (the scaled states and controls), clipped into the new grid's bounds
  (the lateral bounds of the new nodes are not those of the old ones);
* the defect multipliers: the costates of the discretised dynamics, which do not depend on the
  grid step;
* the path-constraint and bound multipliers, scaled by h_f / h_c: the lap time is a sum of
  h dt/ds over the nodes, so a node's share of the Lagrangian, and with it the multiplier of a
  constraint that binds at that node, grows with the step (they are a density along the lap).

The design block of a simultaneous (free-design) solution is dropped: the target is a lap at a
given design.  On synthetic-3100 the first 2 m solve at the optimum design of the 8 m simultaneous
NLP takes 21 iterations from that NLP's solution transferred so, against 113 from the
quasi-steady guess and 33 from the 2 m lap of the baseline wing.  The wedge nevertheless starts
from the baseline's lap: on Catalunya the transferred 8 m line led the 2.5 m solve to another
local optimum, 13 ms slower (docs/studies.md).
"""
from __future__ import annotations

import math

import numpy as np

from winglap.ocp.nlp.layout import NODE_ROWS, NODE_VARS, N_STATES
from winglap.ocp.solver.settings import Warm


def periodic_interp(s_from: np.ndarray, values: np.ndarray, s_to: np.ndarray, length: float) -> np.ndarray:
    """Columns of ``values`` (one row per node at ``s_from``) linearly interpolated to ``s_to``
    on a closed lap of ``length`` [m] (the last node joins the first across the finish line)."""
    s_from = np.asarray(s_from, float)
    values = np.asarray(values, float)
    s_ext = np.r_[s_from, s_from[0] + length]
    v_ext = np.vstack([values, values[:1]])
    s_q = np.mod(np.asarray(s_to, float) - s_from[0], length) + s_from[0]
    return np.column_stack([np.interp(s_q, s_ext, v_ext[:, j]) for j in range(values.shape[1])])


class CellAveragedTrack:
    """A track as a grid of step ``h`` [m] sees it: the curvature at s is the mean of the track's
    curvature over the cell [s - h/2, s + h/2] (the heading change across the cell over h), not
    its value at s; everything else is the track's own.

    The coarse grid of a coarse start (``IpoptSettings.coarse_start``) is built on it: sampled at
    its nodes, the curvature of a chicane a few coarse steps long is aliased (on Monza at 9 and
    12 m the coarse laps were 0.5 s below and 1.3 s above the 3 m lap), and the coarse solution
    then starts the fine solve far from its optimum (docs/solver.md, "The coarse start")."""

    def __init__(self, track, h: float):
        self._track = track
        self.h = float(h)
        k = max(4, math.ceil(2 * self.h / float(track.ds)))  # about two samples per track point
        self._offsets = (np.arange(k + 1) / k - 0.5) * self.h
        self._weights = np.r_[0.5, np.ones(k - 1), 0.5] / k  # the trapezoid rule over the cell

    def __getattr__(self, name):
        return getattr(self._track, name)

    def kappa_at(self, s) -> np.ndarray:
        s = np.asarray(s, float)
        L = float(self._track.length)
        return sum(w * np.asarray(self._track.kappa_at(np.mod(s + o, L)), float)
                   for o, w in zip(self._offsets, self._weights))


def transfer_warm(src, warm: Warm, dst) -> Warm:
    """``warm``, a primal-dual point of the lap NLP of OCP ``src``, as a warm start for OCP ``dst``
    (another grid step of the same track; both :class:`~winglap.ocp.solver.lap.LapOCP`).

    The result has no NLP parameter (``p`` None), so ``dst`` starts from it as it is, without the
    tangential predictor.  ValueError if the two OCPs are not on the same track.
    """
    if src.track.name != dst.track.name or abs(src.track.length - dst.track.length) > 1e-6 * dst.track.length:
        raise ValueError(f"cannot transfer a solution of {src.track.name} to {dst.track.name}: "
                         "not the same track")
    Nc, Nf = src.tr.N, dst.tr.N
    L = dst.track.length
    nodes = slice(0, NODE_VARS * Nc)
    x = periodic_interp(src.tr.s, warm.x[nodes].reshape(Nc, NODE_VARS), dst.tr.s, L).ravel()
    lam_x = periodic_interp(src.tr.s, warm.lam_x[nodes].reshape(Nc, NODE_VARS), dst.tr.s, L).ravel()
    lam_g = periodic_interp(src.tr.s, warm.lam_g[:NODE_ROWS * Nc].reshape(Nc, NODE_ROWS), dst.tr.s, L)
    ratio = float(dst.tr.h) / float(src.tr.h)
    lam_g[:, N_STATES:] *= ratio
    lam_x *= ratio
    n_dst = dst.tr.nx
    if x.size != n_dst:  # the target is a simultaneous NLP: its design block starts where the source's was
        raise ValueError("transfer_warm: the target OCP has design variables; transfer to a fixed-design lap")
    x = np.clip(x, dst.tr.lbx, dst.tr.ubx)
    return Warm(x, lam_x, lam_g.ravel(), None)
