"""The endplates of the lattice: a vertical lattice at each tip, joined to the wing's rows.

The plate is a lattice in the plane y = half span, in horizontal strips whose edges are common
to every chordwise row (one set of strips up to the plate's edge on the pressure side, one down
to its edge towards the ground, from a junction height ``z_J``: the mean height of the rows'
bound vortices at the tip).  Every chordwise row of the wing has one horseshoe per strip of the
plate at its chordwise station (bound vortex vertical, at the row's quarter-panel; control
point at its three-quarter), so every trailing leg in the plate's plane runs aft along a strip
edge and passes the control points of the rows behind it half a strip away, as the legs of a
planar lattice pass its control points half a strip away.

The wing's rows meet the plate at their own heights (the elements' incidences and positions),
not at ``z_J``: each row's tip circulation runs on from its tip, up or down the plate, to
``z_J`` along a vertical *bridge* (a bound segment with the tip panel's circulation, no
unknown of its own), so the row's tip leg leaves from ``z_J`` with what the plate's panels
there leave over.  The plate's camber enters the boundary condition as the local slope of its
camber line (the wing's camber does the same); its thickness does not enter.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from winglap.aero import xp
from winglap.aero.vlm.kernels import _Sources
from winglap.aero.vlm.layout import Endplate
from winglap.aero.vlm.ops import _Ops


@dataclass
class Plate:
    """The plates' panels and the rows' bridges as one source set, and the plate's own panels.

    ``sources``: every vertical bound segment (the plates' panels, then the bridges) with its
    trailing legs, bound vectors per panel; ``cols``: for each of them, the unknown of the lattice
    whose circulation it carries (the plate's own, or a bridge's row's tip panel); the plate's
    own panels are the first ``n_own`` of them, the unknowns ``first_col`` on, with their
    control points ``cp``, bound midpoints ``mid``, right-hand side ``rhs`` and signed heights
    ``dz`` (end minus start: with the Trefftz plane's normal (1, 0) the drag's weight);
    ``z_junction``: the junction height.
    """

    sources: Any
    cols: np.ndarray
    n_own: int
    cp: tuple
    mid: tuple
    rhs: Any
    dz: Any
    z_junction: Any


def plate_stations(n: int) -> tuple[np.ndarray, np.ndarray]:
    """(node t, panel-centre t) from the junction (t = 0) to the plate's edge (t = 1).

    Half-cosine spacing, dense towards the free edge where the plate's load falls to zero, as
    the wing's spacing is dense towards its tip.
    """
    f = lambda s: np.sin(0.5 * np.pi * s)  # noqa: E731
    return f(np.arange(n + 1) / n), f((np.arange(n) + 0.5) / n)


def plate_lattice(ops: _Ops, ep: Endplate, tip_bound, tip_control, tip_cols: np.ndarray, first_col: int,
                  half_span, hsT, hsD, n_plate: tuple[int, int]) -> Plate:
    """The plate's panels (unknowns ``first_col``, ``first_col + 1``, ...) and the rows' bridges.

    ``tip_bound``, ``tip_control``: the wing's tip points of every chordwise row ((x, y, z)
    vectors over the rows); ``tip_cols``: the unknown of each row's tip panel; ``hsT``, ``hsD``:
    the tip's sweep and dihedral offsets (the plate moves with the tip).
    """
    xb, _, zb = tip_bound
    xc = tip_control[0]
    R = len(tip_cols)
    zj = ops.sum(zb) / R
    top, bottom = ep.top - hsD, ep.bottom - hsD
    x0, x1 = ep.x0 + hsT, ep.x1 + hsT
    node_x, node_z, qa, t_pan, height = [], [], [], [], []
    cp_x, cp_z, mid_x = [], [], []
    n_nodes = 0
    for edge, n in ((top, n_plate[0]), (bottom, n_plate[1])):
        if n <= 0:
            continue
        t_nodes, t_mid = plate_stations(n)
        q_row, q_j = np.repeat(np.arange(R), n + 1), np.tile(np.arange(n + 1), R)
        p_row, p_j = np.repeat(np.arange(R), n), np.tile(np.arange(n), R)
        h = edge - zj  # signed
        node_x.append(ops.take(xb, q_row))
        node_z.append(zj + ops.const(t_nodes[q_j]) * h)
        qa.append(n_nodes + p_row * (n + 1) + p_j)
        n_nodes += R * (n + 1)
        t_pan.append((t_nodes[1:] - t_nodes[:-1])[p_j])
        height.append(ops.const(np.ones(R * n)) * h)
        cp_x.append(ops.take(xc, p_row))
        mid_x.append(ops.take(xb, p_row))
        cp_z.append(zj + ops.const(t_mid[p_j]) * h)
    n_own = int(sum(len(t) for t in t_pan))
    cp_x, cp_z, mid_x = ops.cat(cp_x), ops.cat(cp_z), ops.cat(mid_x)
    ys = ops.const(np.ones(n_own)) * half_span
    dt = np.concatenate(t_pan)
    dz_own = ops.const(dt) * ops.cat(height)
    # camber blended from the bottom edge (w = 0) to the top edge (w = 1), as the geometry has it
    w = (bottom - cp_z) / (bottom - top)
    cam = (1.0 - w) * ep.camber_bottom + w * ep.camber_top
    xi = (cp_x - x0) / (x1 - x0)
    slope = 4.0 * cam * (1.0 - 2.0 * xi)
    rhs = slope / xp.sqrt(1.0 + slope * slope)
    cols = [first_col + np.arange(n_own)]
    # the bridges: each row's tip circulation from its tip height to the junction (a single row
    # meets the plate at the junction itself)
    if R > 1:
        node_x.append(ops.take(xb, np.repeat(np.arange(R), 2)))
        node_z.append(ops.take(zb, np.repeat(np.arange(R), 2)) * ops.const(np.tile([1.0, 0.0], R))
                      + ops.const(np.tile([0.0, 1.0], R)) * zj)
        qa.append(n_nodes + 2 * np.arange(R))
        n_nodes += 2 * R
        dt = np.concatenate([dt, np.ones(R)])
        height.append(zj - zb)
        cols.append(np.asarray(tip_cols))
    qa = np.concatenate(qa)
    lz = ops.cat(height)
    zero = ops.const(np.zeros(len(qa)))
    src = _Sources(ops.cat(node_x), ops.const(np.ones(n_nodes)) * half_span, ops.cat(node_z), qa, qa + 1, dt,
                   0.0, 0.0, 0.0, ell_p=(zero, zero, lz))
    return Plate(src, np.concatenate(cols), n_own, (cp_x, ys, cp_z), (mid_x, ys, cp_z), rhs, dz_own, zj)
