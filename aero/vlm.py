"""Multi-element vortex-lattice model of the rear wing, with ground effect ("vlm").

Prototype under construction.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Sequence

import casadi as ca
import numpy as np

from . import xp

FOUR_PI = 4.0 * math.pi
TWO_PI = 2.0 * math.pi


# ----------------------------------------------------------------------------
# backend-neutral array operations (numpy / jax broadcast; CasADi SX/MX is 2-D)
# ----------------------------------------------------------------------------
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
        return self.np.stack([self.np.asarray(i, dtype=float) for i in items])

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


# ----------------------------------------------------------------------------
# lattice geometry and solution
# ----------------------------------------------------------------------------
@dataclass(frozen=True)
class Panelling:
    """Lattice resolution: ``n_span`` spanwise panels on the half span, ``n_chord[e]`` chordwise per element."""

    n_span: int = 10
    n_chord: tuple[int, ...] = (1, 1, 1)
    spacing: str = "cosine"  # "cosine" (dense at the tip) or "uniform"
    cosine_weight: float = 1.0
    n_section: int = 0  # chordwise vortices per element of the 2-D section correction (0: none)

    def finer(self, factor: int = 2) -> "Panelling":
        return Panelling(self.n_span * factor, tuple(n * factor for n in self.n_chord), self.spacing,
                         self.cosine_weight, self.n_section * factor)

    def stations(self) -> tuple[np.ndarray, np.ndarray]:
        """(node eta, panel-centre eta) on the half span, eta = y / half_span in [0, 1].

        ``cosine`` blends uniform and half-cosine spacing, eta = (1 - w) t + w sin(pi t / 2)
        with w = ``cosine_weight``: dense towards the tip, yet without the sliver-like
        tip strips (chord >> width) on which a horseshoe lattice turns ill-conditioned.
        """
        ns = self.n_span
        t_nodes = np.arange(ns + 1) / ns
        t_mid = (np.arange(ns) + 0.5) / ns
        if self.spacing == "uniform":
            return t_nodes, t_mid
        if self.spacing == "cosine":
            w = self.cosine_weight
            f = lambda t: (1.0 - w) * t + w * np.sin(0.5 * np.pi * t)  # noqa: E731
            return f(t_nodes), f(t_mid)
        raise ValueError(f"unknown spacing {self.spacing!r}; use 'cosine' or 'uniform'")


@dataclass(frozen=True)
class Element:
    """Root section of one lifting element in the lift frame (see module docstring).

    x_le, z_le [m]: leading edge; chord [m]; incidence [rad] to the free stream
    (positive makes downforce); camber [-]: max camber / chord of a parabolic
    camber line, entering the boundary condition as a local slope.
    """

    x_le: Any
    z_le: Any
    chord: Any
    incidence: Any
    camber: Any = 0.0
    extra_incidence: Any = 0.0  # added to the boundary condition only (e.g. Gurney)


@dataclass(frozen=True)
class Planform:
    """Spanwise layout shared by all elements (sections translate rigidly along the span).

    half_span [m] (projected); sweep, dihedral [rad]; twist [rad] = tip incidence
    minus root incidence, linear in eta = y / half_span; washout [rad]: extra tip
    nose-down rotation, distributed as eta^2; clearance [m]: height of the root
    leading edge of the first element above the ground (None: free air).
    """

    half_span: Any
    sweep: Any = 0.0
    dihedral: Any = 0.0
    twist: Any = 0.0
    washout: Any = 0.0
    clearance: Any = None
    chord_scale: Any = None  # optional numeric f(eta) scaling every chord about its quarter chord (tests)


@dataclass
class LatticeResult:
    """Lattice solution; forces divided by the dynamic pressure (units m^2 or m^3)."""

    gamma: Any  # circulation / V on the half span [m]
    CLA: Any  # L / q, lift (downforce) [m^2]
    CDiA: Any  # induced drag / q (Trefftz plane) [m^2]
    x_cp_local: Any  # lift-weighted x of the load from the local leading edge [m]
    x_cp: Any  # lift-weighted x of the load from the root leading edge [m]
    CLA_elements: list = field(default_factory=list)


def _cols(ops: _Ops, M, idx):
    idx = [int(i) for i in idx]
    return M[:, idx]


def _rowscale(ops: _Ops, v, M):
    """v_i * M_ij (v a vector of length M.shape[0])."""
    if ops.ca:
        return ca.repmat(v, 1, M.shape[1]) * M
    return v[:, None] * M


def _section_system(ops: _Ops, elements: Sequence[Element], n_chord: Sequence[int], clearance):
    """2-D lumped-vortex system of the root section (with its ground image).

    Returns (A, rhs, x_bound, row_element, row_s_bound): A Gamma = rhs gives the
    circulations of point vortices at the panel quarter chords that make the flow
    tangent to the camber lines at the panel three-quarter chords.
    """
    r_e, r_sb, r_sc = [], [], []
    for ie, nc in enumerate(n_chord):
        for k in range(nc):
            r_e.append(ie)
            r_sb.append((k + 0.25) / nc)
            r_sc.append((k + 0.75) / nc)
    r_e, r_sb, r_sc = np.array(r_e), np.array(r_sb), np.array(r_sc)
    x_le = ops.vec([e.x_le for e in elements])
    z_le = ops.vec([e.z_le for e in elements])
    cosd = [xp.cos(e.incidence) for e in elements]
    sind = [xp.sin(e.incidence) for e in elements]
    ccos = ops.take(ops.vec([e.chord * c for e, c in zip(elements, cosd)]), r_e)
    csin = ops.take(ops.vec([e.chord * s for e, s in zip(elements, sind)]), r_e)
    xl, zl = ops.take(x_le, r_e), ops.take(z_le, r_e)
    xb, zb = xl + ops.const(r_sb) * ccos, zl - ops.const(r_sb) * csin
    xc, zc = xl + ops.const(r_sc) * ccos, zl - ops.const(r_sc) * csin
    nx = ops.take(ops.vec(sind), r_e)
    nz = ops.take(ops.vec(cosd), r_e)
    # vortex along +y at the origin: (u, w) = Gamma (rz, -rx) / (2 pi r^2)
    sources = [(zb, 1.0)]
    if clearance is not None:
        sources.append((2.0 * clearance - zb, -1.0))
    A = 0.0
    for zs, sgn in sources:
        rx = ops.outer_sub(xc, xb)
        rz = ops.outer_sub(zc, zs)
        A = A + sgn * (_rowscale(ops, nx, rz) - _rowscale(ops, nz, rx)) / ((rx * rx + rz * rz) * TWO_PI)
    phi = []
    for i in range(len(r_e)):
        e = elements[r_e[i]]
        phi.append(e.incidence + e.extra_incidence - xp.arctan(4.0 * e.camber * (1.0 - 2.0 * r_sc[i])))
    rhs = -xp.sin(ops.vec(phi))
    return A, rhs, xb, r_e, r_sb


def _section_correction(ops: _Ops, elements, n_chord, n_section: int, clearance):
    """Chordwise correction of the coarse lattice from a fine 2-D section solution.

    The root section is solved in 2-D with ``n_section`` lumped vortices per
    element (and the ground image).  With P lumping fine vortices onto the coarse
    rows of the 3-D lattice and Q spreading a per-row normal-wash onto the fine
    control points of that row, K = P A_fine^-1 Q is the fine section's response
    (row circulation per unit row normal-wash).  The coarse lattice gets
    dA = K^-1 - A_coarse added to the coupling of the rows within each spanwise
    strip, and d_rhs = K^-1 P Gamma_fine - rhs_coarse added to its right-hand
    side: in the 2-D limit it then reproduces the fine section exactly, in level
    and in its response to a change of incidence (the 3-D downwash, twist),
    while the trailing vortices act on top.  Also returns, per row, the x of the
    lumped fine load relative to the row's bound vortex.
    """
    Af, bf, xbf, ef, sf = _section_system(ops, elements, [n_section] * len(elements), clearance)
    Ac, bc, xbc, ec, sc = _section_system(ops, elements, n_chord, clearance)
    R, F = len(ec), len(ef)
    P = np.zeros((R, F))
    row0 = np.cumsum([0] + list(n_chord))[:-1]
    for j in range(F):
        e = ef[j]
        k = min(int(np.floor(sf[j] * n_chord[e])), n_chord[e] - 1)
        P[row0[e] + k, j] = 1.0
    Pc, Qc = ops.const(P), ops.const(P.T)
    if ops.ca:
        sol = ops.solve(Af, ca.horzcat(bf, Qc))
        gf, AinvQ = sol[:, 0], sol[:, 1:]
    else:
        sol = ops.solve(Af, ops.np.concatenate([bf[:, None], P.T], axis=1))
        gf, AinvQ = sol[:, 0], sol[:, 1:]
    K = Pc @ AinvQ if not ops.ca else ca.mtimes(Pc, AinvQ)
    g_star = ops.matvec(Pc, gf)
    Kinv_g = ops.solve(K, g_star)
    Kinv = ops.solve(K, ops.const(np.eye(R)))
    d_rhs = Kinv_g - bc
    d_A = Kinv - Ac
    x_off = ops.matvec(Pc, gf * xbf) / g_star - xbc
    return d_A, d_rhs, x_off


def lattice(elements: Sequence[Element], plan: Planform, panelling: Panelling = Panelling()) -> LatticeResult:
    """Solve the symmetric horseshoe lattice of a multi-element wing (V = 1, rho = 1).

    Works on numpy, JAX and CasADi scalars alike (every geometric input may be
    symbolic).  Unknowns: the circulations of the right half only; the left half
    enters through mirrored influences, the ground through image horseshoes
    reflected in the plane z = clearance (lift frame) with opposite circulation.
    """
    if len(panelling.n_chord) != len(elements):
        raise ValueError(f"panelling has {len(panelling.n_chord)} chordwise counts for {len(elements)} elements")
    probe = [plan.half_span, plan.sweep, plan.dihedral, plan.twist, plan.washout, plan.clearance]
    for e in elements:
        probe += [e.x_le, e.z_le, e.chord, e.incidence, e.camber, e.extra_incidence]
    ops = _Ops(xp.backend(*[p for p in probe if p is not None]))
    sq = xp.sqrt
    ns = panelling.n_span
    ground = plan.clearance is not None

    # rows: (element, chordwise strip); bound line at chord fraction s_b, control points at s_c
    row_e, row_sb, row_sc = [], [], []
    for ie, nc in enumerate(panelling.n_chord):
        for k in range(nc):
            row_e.append(ie)
            row_sb.append((k + 0.25) / nc)
            row_sc.append((k + 0.75) / nc)
    R = len(row_e)
    N = R * ns
    row_e, row_sb, row_sc = np.array(row_e), np.array(row_sb), np.array(row_sc)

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
    eta_p = eta_mid[p_j]
    eta_q = eta_nodes[q_j]
    deta = (eta_nodes[1:] - eta_nodes[:-1])[p_j]
    qa = p_row * (ns + 1) + p_j
    qb = qa + 1

    def points(rows, s, eta):
        e_idx = row_e[rows]
        if plan.chord_scale is not None:  # scale about the quarter chord
            s = 0.25 + (s - 0.25) * np.asarray(plan.chord_scale(eta), dtype=float)
        X = ops.take(x_le, e_idx) + ops.const(s) * ops.take(ccos, e_idx) + ops.const(eta) * hsT
        Y = ops.const(eta) * hs
        Z = ops.take(z_le, e_idx) - ops.const(s) * ops.take(csin, e_idx) - ops.const(eta) * hsD
        return X, Y, Z

    cpx, cpy, cpz = points(p_row, row_sc[p_row], eta_p)  # control points
    bmx, bmy, bmz = points(p_row, row_sb[p_row], eta_p)  # bound-vortex midpoints
    ndx, ndy, ndz = points(q_row, row_sb[q_row], eta_q)  # bound-line nodes

    # normals of the influence matrix: element chord normal tilted by the dihedral
    n_x = ops.take(ops.vec([s * cosG for s in sind]), row_e[p_row])
    n_y = ops.take(ops.vec([c * sinG for c in cosd]), row_e[p_row])
    n_z = ops.take(ops.vec([c * cosG for c in cosd]), row_e[p_row])

    # image systems (y mirror?, ground image?, circulation sign); images keep the
    # node order of the right half, so a reflection flips the sign of the circulation
    images = [(False, False, 1.0), (True, False, -1.0)]
    if ground:
        images += [(False, True, -1.0), (True, True, 1.0)]
        h2 = 2.0 * plan.clearance

    def node_diffs(tx, ty, tz):
        """Target-minus-source differences to the nodes and their images (shared by all images)."""
        dx = ops.outer_sub(tx, ndx)
        dy = {False: ops.outer_sub(ty, ndy), True: ops.outer_sub(ty, -ndy)}
        dz = {False: ops.outer_sub(tz, ndz)}
        if ground:
            dz[True] = ops.outer_sub(tz, h2 - ndz)
        return dx, dy, dz

    # bound vector of panel p per unit d_eta, per image: (hsT, +-hs, -+hsD)
    def ell(my_, gz):
        return hsT, (-hs if my_ else hs), (hsD if gz else -hsD)

    ell2 = hsT * hsT + hs * hs + hsD * hsD
    l2_p = ops.const(deta**2) * ell2  # |l_p|^2, per source panel
    deta_c = ops.const(deta / FOUR_PI)

    def _rowvec(v, n):  # a per-source (column) quantity as an (n, N) matrix
        if ops.ca:
            return ca.repmat(v.T, n, 1)
        return v[None, :]

    # --- influence matrix: normal velocity at the control points per unit circulation
    dx, dyv, dzv = node_diffs(cpx, cpy, cpz)
    dx2 = dx * dx
    legsum = 0.0
    bound = 0.0
    l2m = _rowvec(l2_p, N)
    dcm = _rowvec(deta_c, N)
    for my_, gz, sgn in images:
        ay, az = dyv[my_], dzv[gz]
        na2 = dx2 + ay * ay + az * az
        na = sq(na2)
        legsum = legsum + sgn * (_rowscale(ops, n_z, ay) - _rowscale(ops, n_y, az)) / (na * (na - dx))
        lx, ly, lz = ell(my_, gz)
        # (a x b) . n = d_eta (a . (n x l)), with n per target row, l per image
        mx_ = n_y * lz - n_z * ly
        my2 = n_z * lx - n_x * lz
        mz_ = n_x * ly - n_y * lx
        trip = _rowscale(ops, mx_, dx) + _rowscale(ops, my2, ay) + _rowscale(ops, mz_, az)
        Na, Nb = _cols(ops, na, qa), _cols(ops, na, qb)
        ab = 0.5 * (_cols(ops, na2, qa) + _cols(ops, na2, qb) - l2m)  # a . b
        nab = Na * Nb
        bound = bound + sgn * (_cols(ops, trip, qa) * dcm) * (Na + Nb) / (nab * (nab + ab))
    A = bound + (_cols(ops, legsum, qb) - _cols(ops, legsum, qa)) * (1.0 / FOUR_PI)

    # --- right-hand side: free stream (V = 1 along x) through the local surface normal
    eta_np = eta_p
    tw = plan.twist * ops.const(eta_np) + (-plan.washout) * ops.const(eta_np**2)
    kappa = []
    for r in range(R):
        e = elements[row_e[r]]
        kappa.append(e.incidence + e.extra_incidence - xp.arctan(4.0 * e.camber * (1.0 - 2.0 * row_sc[r])))
    phi = ops.take(ops.vec(kappa), p_row) + tw
    rhs = -(xp.sin(phi) * cosG)
    x_off = 0.0
    if panelling.n_section:
        d_A, d_rhs, x_off_r = _section_correction(ops, elements, panelling.n_chord, panelling.n_section,
                                                  plan.clearance)
        rhs = rhs + ops.take(d_rhs, p_row) * cosG
        x_off = ops.take(x_off_r, p_row)
        # add dA to the row-row coupling inside each spanwise strip
        same = (p_j[:, None] == p_j[None, :]).astype(float)
        flat = ops.reshape_flat(d_A)
        A = A + ops.take(flat, p_row[:, None] * R + p_row[None, :]) * ops.const(same) * cosG
    gamma = ops.solve(A, rhs)

    dy = ops.const(deta) * hs
    # --- lift: Kutta-Joukowski on the bound segments; besides the free stream, the
    # x-velocity that the ground images' bound vortices induce there (the ground
    # speeds up the flow on the suction side); induced velocities of the real
    # wing are left out of the lift (their mutual forces between elements cancel)
    dx, dyv, dzv = node_diffs(bmx, bmy, bmz)
    u = 0.0
    if ground:
        dx2 = dx * dx
        az = dzv[True]
        az2 = az * az
        l2m = _rowvec(l2_p, N)
        for my_, gz, sgn in images[2:]:
            ay = dyv[my_]
            na2 = dx2 + ay * ay + az2
            na = sq(na2)
            lx, ly, lz = ell(my_, gz)
            cx_ = ly * az - lz * ay  # (l x a)_x per unit d_eta
            Na, Nb = _cols(ops, na, qa), _cols(ops, na, qb)
            ab = 0.5 * (_cols(ops, na2, qa) + _cols(ops, na2, qb) - l2m)
            nab = Na * Nb
            ux = (_cols(ops, cx_, qa) * dcm) * (Na + Nb) / (nab * (nab + ab))
            u = u + sgn * ops.matvec(ux, gamma)
    lift_p = 2.0 * gamma * (1.0 + u) * dy  # L / q per panel (q = 1/2)
    CLA = 2.0 * ops.sum(lift_p)  # both halves

    # --- induced drag in the Trefftz plane: the trailing legs as 2-D line vortices
    # (and images), normal-wash at the sheet points (y, z of the bound midpoints)
    wsum = 0.0
    for my_, gz, sgn in images:
        ay, az = dyv[my_], dzv[gz]
        wsum = wsum + sgn * (ay * cosG - az * sinG) / (ay * ay + az * az)
    wn_p = ops.matvec((_cols(ops, wsum, qb) - _cols(ops, wsum, qa)) * (1.0 / TWO_PI), gamma)
    CDiA = -2.0 * ops.sum(gamma * wn_p * dy) / cosG  # D/q = -(rho/2) sum G w ds / q, two halves

    # --- centre of pressure (lift-weighted x of the bound midpoints)
    Ltot = ops.sum(lift_p)
    x_load = bmx + x_off
    x_cp = ops.sum(lift_p * x_load) / Ltot
    x_cp_local = ops.sum(lift_p * (x_load - ops.const(eta_p) * hsT)) / Ltot
    CLA_el = []
    for ie in range(len(elements)):
        mask = ops.const((row_e[p_row] == ie).astype(float))
        CLA_el.append(2.0 * ops.sum(lift_p * mask))
    return LatticeResult(gamma=gamma, CLA=CLA, CDiA=CDiA, x_cp_local=x_cp_local, x_cp=x_cp, CLA_elements=CLA_el)


# ----------------------------------------------------------------------------
# the rear wing of the design space
# ----------------------------------------------------------------------------
H_CLEARANCE = 0.85  # m, root leading edge of the mainplane above the ground
CHORD_FRACTIONS = (1.0, 0.45, 0.30)  # element chords / mainplane chord
GAP = (0.04, 0.04)  # slot gap of flap1, flap2 / mainplane chord
OVERLAP = (0.03, 0.03)  # overlap of flap1, flap2 / mainplane chord
CAMBER = (0.05, 0.05, 0.05)  # parabolic camber / element chord
DEFAULT_PANELLING = Panelling(n_span=10, n_chord=(1, 1, 1), spacing="cosine", cosine_weight=0.75)


def wing_elements(d: dict) -> list[Element]:
    """Root sections of mainplane, flap1, flap2 in the lift frame from the design ``d``."""
    c = d["chord"]
    inc = [xp.radians(d["wing_AoA_deg"])]
    inc.append(inc[0] + xp.radians(d["flap1_deg"]))
    inc.append(inc[1] + xp.radians(d["flap2_deg"]))
    gurney = 0.04 * (d["gurney_mm"] / 10.0) / (2.0 * xp.pi)
    els = []
    x, z = 0.0 * c, 0.0 * c
    for i in range(3):
        ci = CHORD_FRACTIONS[i] * c
        if i > 0:
            prev = els[-1]
            cp, sp = xp.cos(prev.incidence), xp.sin(prev.incidence)
            xte = prev.x_le + prev.chord * cp
            zte = prev.z_le - prev.chord * sp
            ov, gp = OVERLAP[i - 1] * c, GAP[i - 1] * c
            x = xte - ov * cp - gp * sp
            z = zte + ov * sp - gp * cp
        els.append(Element(x, z, ci, inc[i], CAMBER[i], gurney))
    return els


DEFAULT_PANELLING = Panelling(n_span=8, n_chord=(1, 1, 1), spacing="cosine", cosine_weight=0.75, n_section=8)


def wing_planform(d: dict, clearance=H_CLEARANCE) -> Planform:
    return Planform(
        half_span=0.5 * d["span"],
        sweep=xp.radians(d["sweep_deg"]),
        dihedral=xp.radians(d["dihedral_deg"]),
        twist=xp.radians(d["twist_deg"]),
        washout=xp.radians(d["tip_washout_deg"]),
        clearance=clearance,
    )


def profile_drag_coefficient(d: dict):
    """The reference surrogate's empirical profile-drag coefficient (SPEC section 3)."""
    from .surrogate import CD0, K_G, K_T

    te, gurney = d["trailing_edge_thickness_mm"], d["gurney_mm"]
    cdp = CD0 * (1.0 + K_T * (te - 2.0) ** 2 + K_G * (gurney / 10.0) ** 2)
    return cdp * (1.0 - 0.10 * (d["boundary_layer_trip_x"] - 0.05)) * (
        1.0 + 0.05 * (d["leading_edge_radius_mult"] - 1.0) ** 2)


from .models import AeroModel  # noqa: E402
from .surrogate import WingAero  # noqa: E402


class VLMModel(AeroModel):
    name = "vlm"
    symbolic = True
    description = "multi-element vortex lattice with ground effect (aero/vlm.py)"

    def __init__(self, panelling: Panelling = DEFAULT_PANELLING, clearance: float = H_CLEARANCE):
        self.panelling = panelling
        self.clearance = clearance

    def wing(self, theta) -> WingAero:
        d = self.space.unpack(theta)
        res = lattice(wing_elements(d), wing_planform(d, self.clearance), self.panelling)
        c_sum = sum(CHORD_FRACTIONS) * d["chord"]
        cdp = profile_drag_coefficient(d)
        k_ep = 1.0 + 0.6 * (d["endplate_camber_1"] + d["endplate_camber_2"])
        CDA = res.CDiA / k_ep + cdp * c_sum * d["span"]
        return WingAero(CLA=res.CLA, CDA=CDA, x_CoP=res.x_cp_local / c_sum)
