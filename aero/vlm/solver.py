"""The symmetric horseshoe lattice of a multi-element wing in ground effect: influence
matrix, linear solve, Kutta-Joukowski lift, Trefftz-plane induced drag, centre of pressure."""
from __future__ import annotations

from typing import Any, Callable, Sequence

import casadi as ca
import numpy as np

from winglap.aero import xp
from winglap.aero.vlm.endplate import plate_lattice
from winglap.aero.vlm.kernels import _IMAGE, _REAL, _bound_u, _diffs, _normalwash, _Sources, _trefftz_wash
from winglap.aero.vlm.layout import Element, LatticeResult, Panelling, Planform
from winglap.aero.vlm.ops import _cols, _Ops, _rowscale
from winglap.aero.vlm.section import _bc_angle, _rows, _section_correction, _section_system


#: ``coupling(ops, gamma_strips, sensitivity) -> (delta, info)``: see :func:`lattice`.
Coupling = Callable[[Any, Any, Any], tuple[Any, Any]]


def lattice(elements: Sequence[Element], plan: Planform, panelling: Panelling = Panelling(),
            coupling: Coupling | None = None) -> LatticeResult:
    """Solve the symmetric horseshoe lattice of a (multi-element) wing at V = 1, rho = 1.

    The same code runs on numpy, JAX and CasADi scalars: every geometric input
    may be symbolic.  Unknowns are the circulations of the right half only; the
    left half enters through mirrored influences (reflection in y = 0 with the
    node order kept, hence opposite circulation), the ground through image
    horseshoes reflected in the ground plane z = clearance (lift frame) with
    opposite circulation.  Lift: Kutta-Joukowski on the bound segments with the
    free stream plus the x-velocity of the ground images; induced drag: Trefftz
    plane.  See the module docstring for the conventions.

    ``coupling`` (optional) couples the lattice to a section model (viscous-inviscid
    coupling by decambering): an angle delta per element and strip, added to the
    boundary condition of that element's rows in that strip, enters the right-hand
    side linearly (``-cos(phi) cos(dihedral) delta``).  The lattice solves for the
    plain solution and for the response to every delta at once, then calls
    ``coupling(ops, g0, M)`` with ``g0`` the element-strip circulations (element-major:
    index ``e * n_span + j``, the sum of the element's chordwise rows) and ``M`` their
    sensitivity to delta.  It returns ``(delta, info)``; the lattice takes
    ``gamma = gamma_0 + G delta`` for the forces and keeps ``info`` in the result.
    """
    if len(panelling.n_chord) != len(elements):
        raise ValueError(f"panelling has {len(panelling.n_chord)} chordwise counts for {len(elements)} elements")
    probe = [plan.half_span, plan.sweep, plan.dihedral, plan.twist, plan.washout, plan.clearance]
    if plan.endplate is not None:
        ep = plan.endplate
        probe += [ep.top, ep.bottom, ep.x0, ep.x1, ep.camber_top, ep.camber_bottom]
    for e in elements:
        probe += [e.x_le, e.z_le, e.chord, e.incidence, e.camber, e.extra_incidence]
    ops = _Ops(xp.backend(*[p for p in probe if p is not None]))
    ns = panelling.n_span
    ground = plan.clearance is not None
    h2 = 2.0 * plan.clearance if ground else None

    row_e, row_sb, row_sc = _rows(panelling.n_chord)
    R = len(row_e)
    N = R * ns

    cosd = [xp.cos(e.incidence) for e in elements]
    sind = [xp.sin(e.incidence) for e in elements]
    x_le = ops.vec([e.x_le for e in elements])
    z_le = ops.vec([e.z_le for e in elements])
    ccos = ops.vec([e.chord * c for e, c in zip(elements, cosd)])
    csin = ops.vec([e.chord * s for e, s in zip(elements, sind)])
    hs = plan.half_span
    cosG, sinG = xp.cos(plan.dihedral), xp.sin(plan.dihedral)
    hsT = hs * xp.tan(plan.sweep)
    hsD = hs * sinG / cosG

    # panels p = r * ns + j ; nodes q = r * (ns + 1) + j
    p_row, p_j = np.repeat(np.arange(R), ns), np.tile(np.arange(ns), R)
    q_row, q_j = np.repeat(np.arange(R), ns + 1), np.tile(np.arange(ns + 1), R)
    eta_nodes, eta_mid = panelling.stations()
    eta_p, eta_q = eta_mid[p_j], eta_nodes[q_j]
    deta_s = eta_nodes[1:] - eta_nodes[:-1]
    deta = deta_s[p_j]
    qa = p_row * (ns + 1) + p_j

    def points(rows, s, eta):
        e_idx = row_e[rows]
        if plan.chord_scale is not None:
            s = 0.25 + (s - 0.25) * np.asarray(plan.chord_scale(eta), dtype=float)
        X = ops.take(x_le, e_idx) + ops.const(s) * ops.take(ccos, e_idx) + ops.const(eta) * hsT
        Y = ops.const(eta) * hs
        Z = ops.take(z_le, e_idx) - ops.const(s) * ops.take(csin, e_idx) - ops.const(eta) * hsD
        return X, Y, Z

    cp = points(p_row, row_sc[p_row], eta_p)  # control points
    bm = points(p_row, row_sb[p_row], eta_p)  # bound-vortex midpoints
    real = _Sources(*points(q_row, row_sb[q_row], eta_q), qa, qa + 1, deta, hs, hsT, hsD)

    # section correction and the centre of circulation of the section
    if panelling.n_section:
        d_A, d_rhs, x_off_r, x_c, z_c = _section_correction(
            ops, elements, panelling.n_chord, panelling.n_section, plan.clearance)
    elif ground and panelling.lump_images:
        Ac, bc, xbc, zbc, _, _ = _section_system(ops, elements, panelling.n_chord, plan.clearance)
        gc = ops.solve(Ac, bc)
        x_c, z_c = ops.sum(gc * xbc) / ops.sum(gc), ops.sum(gc * zbc) / ops.sum(gc)

    # ground-image sources: every panel, or one lumped lifting line per strip
    if ground and panelling.lump_images:
        eq = eta_nodes
        img = _Sources(x_c + ops.const(eq) * hsT, ops.const(eq) * hs, z_c - ops.const(eq) * hsD,
                       np.arange(ns), np.arange(ns) + 1, deta_s, hs, hsT, hsD)
        img_cols = p_j  # lumped strip j carries sum_r Gamma_{r, j}
    else:
        img, img_cols = real, np.arange(N)

    # --- influence matrix: normal velocity at the control points per unit circulation
    n = (ops.take(ops.vec([s * cosG for s in sind]), row_e[p_row]),
         ops.take(ops.vec([c * sinG for c in cosd]), row_e[p_row]),
         ops.take(ops.vec([c * cosG for c in cosd]), row_e[p_row]))
    A = _normalwash(ops, _diffs(ops, *cp, real, None), real, _REAL, n)
    if ground:
        A = A + _cols(ops, _normalwash(ops, _diffs(ops, *cp, img, h2), img, _IMAGE, n), img_cols)

    # --- endplates: the plate's panels (unknowns N, N + 1, ...) and the rows' bridges
    plate = None
    n_all = N
    if plan.endplate is not None:
        rows = np.arange(R)
        plate = plate_lattice(ops, plan.endplate, points(rows, row_sb[rows], np.ones(R)),
                              points(rows, row_sc[rows], np.ones(R)), rows * ns + ns - 1, N, hs, hsT, hsD,
                              panelling.n_plate)
        n_all = N + plate.n_own
        images = _REAL + _IMAGE if ground else _REAL

        def scatter(M, cols):
            """The columns of M moved to the unknowns ``cols`` of the whole lattice (summed where shared)."""
            S = np.zeros((len(cols), n_all))
            S[np.arange(len(cols)), cols] = 1.0
            return ops.matvec(M, ops.const(S))

        def from_plate(kernel, tgt, *normal):
            """``kernel`` at the targets ``tgt`` per unit circulation of every unknown: the plate's."""
            return scatter(kernel(ops, _diffs(ops, *tgt, plate.sources, h2), plate.sources, images, *normal),
                           plate.cols)

        def wash(kernel, tgt, *normal):
            """``kernel`` at the targets ``tgt`` per unit circulation of every unknown: wing and plate."""
            M = kernel(ops, _diffs(ops, *tgt, real, None), real, _REAL, *normal)
            if ground:
                M = M + _cols(ops, kernel(ops, _diffs(ops, *tgt, img, h2), img, _IMAGE, *normal), img_cols)
            return scatter(M, np.arange(N)) + from_plate(kernel, tgt, *normal)

    # --- right-hand side: the free stream through the local surface normal
    tw = plan.twist * ops.const(eta_p) - plan.washout * ops.const(eta_p**2)
    phi = ops.take(ops.vec([_bc_angle(elements[row_e[r]], row_sc[r]) for r in range(R)]), p_row) + tw
    rhs = -xp.sin(phi) * cosG
    x_off = 0.0
    if panelling.n_section:
        rhs = rhs + ops.take(d_rhs, p_row) * cosG
        x_off = ops.take(x_off_r, p_row)
        same = (p_j[:, None] == p_j[None, :]).astype(float)  # rows of one strip
        A = A + ops.take(ops.reshape_flat(d_A), p_row[:, None] * R + p_row[None, :]) * ops.const(same) * cosG
    if plate is not None:
        # the wing's control points (A, with its section correction) and the plate's (normal y)
        # against every unknown: wing and plate
        A = ops.cat([scatter(A, np.arange(N)) + from_plate(_normalwash, cp, n),
                     wash(_normalwash, plate.cp, (0.0, 1.0, 0.0))], axis=0)
        rhs = ops.cat([rhs, plate.rhs])
    coupling_info = None
    if coupling is None:
        gamma = ops.solve(A, rhs)
    else:
        E = len(elements)
        sel = np.zeros((N, E * ns))  # panel p belongs to element-strip (e, j)
        sel[np.arange(N), row_e[p_row] * ns + p_j] = 1.0
        B = _rowscale(ops, -xp.cos(phi) * cosG, ops.const(sel))
        if plate is not None:  # the plates have no section model: delta does not enter their rows
            B = ops.cat([B, ops.const(np.zeros((n_all - N, E * ns)))], axis=0)
            sel = np.concatenate([sel, np.zeros((n_all - N, E * ns))], axis=0)
        if ops.ca:
            sol = ops.solve(A, ca.horzcat(rhs, B))
        else:
            sol = ops.solve(A, ops.np.concatenate([rhs[:, None], B], axis=1))
        gamma0, G = sol[:, 0], sol[:, 1:]
        S = ops.const(sel.T)
        if ops.ca:
            g_strips, M = ca.mtimes(S, gamma0), ca.mtimes(S, G)
        else:
            g_strips, M = S @ gamma0, S @ G
        delta, coupling_info = coupling(ops, g_strips, M)
        gamma = gamma0 + ops.matvec(G, delta)
    gamma_all = gamma
    if plate is not None:
        gamma = gamma_all[:N]

    # --- lift: Kutta-Joukowski, free stream plus the ground images' x-velocity
    dy = ops.const(deta) * hs
    u = 0.0
    if ground:
        dimg = _diffs(ops, *bm, img, h2)
        u = ops.matvec(_cols(ops, _bound_u(ops, dimg, img, _IMAGE), img_cols), gamma)
    if plate is not None:  # the plates' and bridges' bound vortices (and their images)
        u = u + ops.matvec(from_plate(_bound_u, bm), gamma_all)
    lift_p = 2.0 * gamma * (1.0 + u) * dy  # L / q per half-span panel (q = 1/2)
    CLA = 2.0 * ops.sum(lift_p)

    # --- induced drag: Trefftz plane, D/q = -(rho/2) sum Gamma w_n ds / q, two halves
    T = _trefftz_wash(ops, _diffs(ops, *bm, real, None), real, _REAL, cosG, sinG)
    if ground:
        T = T + _cols(ops, _trefftz_wash(ops, dimg, img, _IMAGE, cosG, sinG), img_cols)
    if plate is None:
        CDiA = -2.0 * ops.sum(gamma * ops.matvec(T, gamma) * dy) / cosG
    else:
        # Trefftz-plane sheets, each at a target point with its normal times its length: the
        # wing's strips but the tips; each row's tip strip, which with its bridge runs from its
        # inner node to the junction on the plate (its trailing leg leaves from there); the
        # plate's strips (normal (1, 0) times minus the signed height)
        tip = np.arange(R) * ns + ns - 1
        q_in = np.arange(R) * (ns + 1) + ns - 1
        inner = ops.const((p_j != ns - 1).astype(float))
        y1, z1 = ops.take(real.y, q_in), ops.take(real.z, q_in)
        zj = plate.z_junction
        t_y, t_z = hs - y1, zj - z1
        m = plate.n_own
        tgt = (ops.cat([bm[0], ops.take(real.x, q_in), plate.mid[0]]),
               ops.cat([bm[1], 0.5 * (y1 + hs), plate.mid[1]]),
               ops.cat([bm[2], 0.5 * (z1 + zj), plate.mid[2]]))
        wgt = ops.const(deta) * hs / cosG * inner
        n_y = ops.cat([wgt * sinG, -t_z, -plate.dz])
        n_z = ops.cat([wgt * cosG, t_y, ops.const(np.zeros(m))])
        g_t = ops.cat([gamma, ops.take(gamma, tip), gamma_all[N:]])
        CDiA = -2.0 * ops.sum(g_t * ops.matvec(wash(_trefftz_wash, tgt, n_z, n_y), gamma_all))

    # --- centre of pressure
    x_load = bm[0] + x_off
    L_half = ops.sum(lift_p)
    x_cp = ops.sum(lift_p * x_load) / L_half
    x_cp_local = ops.sum(lift_p * (x_load - ops.const(eta_p) * hsT)) / L_half
    CLA_el = [2.0 * ops.sum(lift_p * ops.const((row_e[p_row] == ie).astype(float))) for ie in range(len(elements))]
    return LatticeResult(gamma=gamma, CLA=CLA, CDiA=CDiA, x_cp=x_cp, x_cp_local=x_cp_local, CLA_elements=CLA_el,
                         coupling=coupling_info)
