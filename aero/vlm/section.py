"""The 2-D section: a fine lumped-vortex solution of the root section and the chordwise
correction it gives the coarse lattice."""
from __future__ import annotations

from typing import Sequence

import casadi as ca
import numpy as np

from winglap.aero import xp
from winglap.aero.vlm.layout import Element
from winglap.aero.vlm.ops import TWO_PI, _Ops, _rowscale


def _rows(n_chord: Sequence[int]):
    """(element, bound chord fraction, control-point chord fraction) of every chordwise row."""
    r_e, r_sb, r_sc = [], [], []
    for ie, nc in enumerate(n_chord):
        for k in range(nc):
            r_e.append(ie)
            r_sb.append((k + 0.25) / nc)
            r_sc.append((k + 0.75) / nc)
    return np.array(r_e), np.array(r_sb), np.array(r_sc)


def _bc_angle(e: Element, s_c):
    """Local flow-tangency angle [rad] at chord fraction s_c: incidence plus camber slope."""
    return e.incidence + e.extra_incidence - xp.arctan(4.0 * e.camber * (1.0 - 2.0 * s_c))


def _section_system(ops: _Ops, elements: Sequence[Element], n_chord: Sequence[int], clearance):
    """2-D lumped-vortex system of the root section (with its ground image).

    A Gamma = rhs gives the circulations of point vortices at the panel quarter
    chords that make the flow tangent to the camber lines at the three-quarter
    chords.  Returns (A, rhs, x_bound, z_bound, row_element, row_s_bound).
    """
    r_e, r_sb, r_sc = _rows(n_chord)
    x_le = ops.take(ops.vec([e.x_le for e in elements]), r_e)
    z_le = ops.take(ops.vec([e.z_le for e in elements]), r_e)
    cosd = [xp.cos(e.incidence) for e in elements]
    sind = [xp.sin(e.incidence) for e in elements]
    ccos = ops.take(ops.vec([e.chord * c for e, c in zip(elements, cosd)]), r_e)
    csin = ops.take(ops.vec([e.chord * s for e, s in zip(elements, sind)]), r_e)
    xb, zb = x_le + ops.const(r_sb) * ccos, z_le - ops.const(r_sb) * csin
    xc, zc = x_le + ops.const(r_sc) * ccos, z_le - ops.const(r_sc) * csin
    nx = ops.take(ops.vec(sind), r_e)
    nz = ops.take(ops.vec(cosd), r_e)
    # a vortex along +y induces (u, w) = Gamma (r_z, -r_x) / (2 pi r^2)
    sources = [(zb, 1.0)]
    if clearance is not None:
        sources.append((2.0 * clearance - zb, -1.0))
    rx = ops.outer_sub(xc, xb)
    A = 0.0
    for zs, sgn in sources:
        rz = ops.outer_sub(zc, zs)
        A = A + sgn * (_rowscale(ops, nx, rz) - _rowscale(ops, nz, rx)) / (rx * rx + rz * rz)
    A = A * (1.0 / TWO_PI)
    rhs = -xp.sin(ops.vec([_bc_angle(elements[r_e[i]], r_sc[i]) for i in range(len(r_e))]))
    return A, rhs, xb, zb, r_e, r_sb


def _lump_matrix(n_chord: Sequence[int], fine_e: np.ndarray, fine_s: np.ndarray) -> np.ndarray:
    """P[r, j] = 1 where fine vortex j lies inside coarse row r (same element, same strip)."""
    P = np.zeros((int(sum(n_chord)), len(fine_e)))
    row0 = np.cumsum([0] + list(n_chord))[:-1]
    for j, (e, sj) in enumerate(zip(fine_e, fine_s)):
        k = min(int(np.floor(sj * n_chord[e])), n_chord[e] - 1)
        P[row0[e] + k, j] = 1.0
    return P


def _section_correction(ops: _Ops, elements, n_chord, n_section: int, clearance):
    """Chordwise correction of the coarse lattice from a fine 2-D section solution.

    The root section is solved in 2-D with ``n_section`` lumped vortices per
    element (and its ground image).  With P lumping fine vortices onto the coarse
    rows of the 3-D lattice and Q = P^T spreading a per-row normal-wash onto the
    fine control points of that row, K = P A_fine^-1 Q is the fine section's
    response (row circulation per unit row normal-wash).  The coarse lattice gets
    dA = K^-1 - A_coarse added to the coupling of the rows within each spanwise
    strip and d_rhs = K^-1 P Gamma_fine - rhs_coarse added to its right-hand
    side: in the 2-D limit it then reproduces the fine section exactly, both in
    level and in its response to a change of incidence (3-D downwash, twist),
    while the trailing vortices of the lattice act on top.

    Returns (dA, d_rhs, x_off, x_c, z_c): x_off is, per row, the x of the lumped
    fine load relative to the row's bound vortex (the chordwise centre of
    pressure the coarse row stands for); (x_c, z_c) is the section's centre of
    circulation (where the lumped ground image sits).
    """
    Af, bf, xbf, zbf, ef, sf = _section_system(ops, elements, [n_section] * len(elements), clearance)
    Ac, bc, xbc, _, ec, _ = _section_system(ops, elements, n_chord, clearance)
    R = len(ec)
    P = _lump_matrix(n_chord, ef, sf)
    Pc = ops.const(P)
    if ops.ca:
        sol = ops.solve(Af, ca.horzcat(bf, ops.const(P.T)))
    else:
        sol = ops.solve(Af, ops.np.concatenate([bf[:, None], ops.const(P.T)], axis=1))
    gf, AinvQ = sol[:, 0], sol[:, 1:]
    K = ca.mtimes(Pc, AinvQ) if ops.ca else Pc @ AinvQ
    g_star = ops.matvec(Pc, gf)
    Kinv = ops.solve(K, ops.const(np.eye(R)))
    d_rhs = ops.matvec(Kinv, g_star) - bc
    d_A = Kinv - Ac
    x_off = ops.matvec(Pc, gf * xbf) / g_star - xbc
    g_tot = ops.sum(gf)
    return d_A, d_rhs, x_off, ops.sum(gf * xbf) / g_tot, ops.sum(gf * zbf) / g_tot
