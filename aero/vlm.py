"""Multi-element vortex-lattice model of the rear wing in ground effect (the ``vlm`` aero model).

One source of equations for numpy, JAX and CasADi (SX/MX): the panel geometry
is built from symbolic scalars of the design, every pairwise influence is a
vectorised matrix expression (no Python loop over panel pairs), and the same
code runs on numpy arrays (broadcast) and CasADi matrices (repmat/gather).

The model
---------
* Three lifting elements -- mainplane, flap1, flap2 -- each a cambered thin
  plate at its own incidence: mainplane = ``wing_AoA_deg``; flap1 = mainplane +
  ``flap1_deg``; flap2 = flap1 + ``flap2_deg`` (each flap relative to the element
  ahead of it).  Chords: mainplane = ``chord``, flaps 0.45 and 0.30 ``chord``
  (:data:`CHORD_FRACTIONS`); each flap's leading edge sits 0.03 ``chord``
  upstream of the trailing edge of the element ahead (:data:`OVERLAP`, along its
  chord) and 0.04 ``chord`` off it towards its pressure side (:data:`GAP`).
  Parabolic camber 8.7 % on every element (:data:`CAMBER`, a high-lift section
  like Selig's S1223).
* Planform: the sections translate rigidly along the span with the sweep and
  dihedral (positive dihedral lifts the tips away from the ground); twist is
  tip-minus-root incidence, linear in eta = |y| / (span / 2); tip washout
  lowers the tip incidence, distributed as eta^2.  Twist, washout and camber
  enter the flow-tangency condition (as in AVL), the element incidences the
  geometry as well.
* Horseshoe lattice: ``n_span`` strips on the half span (blended cosine
  spacing), ``n_chord[e]`` chordwise panels per element (default 6 x (2, 1, 1):
  24 unknowns); bound vortices at the panel quarter chords, control points at
  three quarters, trailing legs along the free stream.  Left/right symmetry:
  only the right half is unknown, the left half enters through mirrored
  influences.
* Ground effect by the image method: every horseshoe (and its mirror) has an
  image reflected in the ground plane with opposite circulation.  The wing's
  root leading edge is :data:`H_CLEARANCE` = 0.85 m above the ground (an F1 rear
  wing sits ~0.8-0.95 m up).  By default the image of each strip is lumped on
  one lifting line at the section's centre of circulation (a far-field
  approximation for a clearance of ~3 chords; it changes CLA by 6e-4 against
  imaging every panel, ``Panelling(lump_images=False)``).
* Chordwise section correction: a fine 2-D lumped-vortex solution of the root
  section (8 vortices per element, with its ground image) corrects the coarse
  chordwise lattice (see :func:`_section_correction`), so that few chordwise
  panels carry the slot interaction of the close-coupled elements.
* Forces (V = 1, divided by q): lift by Kutta-Joukowski on the bound segments
  with the free stream plus the x-velocity the ground images induce there (the
  ground speeds up the flow on the suction side); induced drag by Trefftz-plane
  analysis (trailing legs as 2-D line vortices, with images).
* Empirical corrections, taken from the reference surrogate (aero/surrogate.py):
  profile drag Cdp (trailing-edge thickness, Gurney, boundary-layer trip,
  leading-edge radius) on the element planform (sum of element chords) x span;
  the Gurney's lift increment 0.04 (gurney_mm / 10) as a zero-lift-angle shift
  of every section (divided by a0 = 2 pi); the endplate cambers as the factor
  1 + 0.6 (camber_1 + camber_2) dividing the induced drag.  The lattice itself
  has free tips (no endplate panels).

Frames and outputs
------------------
The inverted wing is analysed as a lifting wing in the *lift frame*: x aft
(free stream +x), y to the right, z towards the ground (the downforce
direction); the ground plane is z = clearance.  Outputs as the surrogate's:
CLA [m^2] downforce / q (positive = downforce), CDA [m^2] drag / q, x_CoP [-]
the chordwise centre of pressure measured streamwise from each strip's
mainplane leading edge (sweep removed) as a fraction of the sum of the element
chords (1.75 ``chord``) -- the meaning of the surrogate's 0.45.  More flap moves
it aft here (the surrogate's empirical formula moves it forward).

Limits: potential flow -- no separation or stall, so large flap deflections
keep adding downforce; thin elements; flat wake; fixed slot geometry.
See docs/vlm.md for the validation numbers.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Callable, Mapping, Sequence

import casadi as ca
import numpy as np

from . import xp
from .base import AeroModel
from .surrogate import CD0, K_G, K_T, WingAero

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
        # no float cast: complex designs carry the complex-step derivative (VLMModel.jacobian)
        return self.np.stack([self.np.asarray(i) for i in items])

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
    """Lattice resolution.

    n_span: spanwise strips on the half span; n_chord[e]: chordwise panels of
    element e; spacing/cosine_weight: spanwise spacing (see :meth:`stations`);
    n_section: lumped vortices per element of the 2-D section correction (0: none);
    lump_images: represent the ground image of the wing by one lifting line per
    strip at the section's centre of circulation (far-field lumping, valid for a
    clearance of several chords; False: image every panel).
    """

    n_span: int = 6
    n_chord: tuple[int, ...] = (2, 1, 1)
    spacing: str = "cosine"
    cosine_weight: float = 0.75
    n_section: int = 8
    lump_images: bool = True

    def finer(self, factor: int = 2) -> "Panelling":
        """The same panelling ``factor`` times finer in every direction."""
        return replace(self, n_span=self.n_span * factor, n_chord=tuple(n * factor for n in self.n_chord),
                       n_section=self.n_section * factor)

    def stations(self) -> tuple[np.ndarray, np.ndarray]:
        """(node eta, strip-centre eta) on the half span, eta = y / half_span in [0, 1].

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

            def f(t):
                return (1.0 - w) * t + w * np.sin(0.5 * np.pi * t)

            return f(t_nodes), f(t_mid)
        raise ValueError(f"unknown spacing {self.spacing!r}; use 'cosine' or 'uniform'")


@dataclass(frozen=True)
class Element:
    """Root section of one lifting element in the lift frame (see the module docstring).

    x_le, z_le [m]: leading edge; chord [m]; incidence [rad] of the chord line to
    the free stream (positive: more downforce); camber [-]: maximum camber / chord
    of a parabolic camber line (enters the boundary condition as the local slope);
    extra_incidence [rad]: added to the boundary condition only (the Gurney).
    """

    x_le: Any
    z_le: Any
    chord: Any
    incidence: Any
    camber: Any = 0.0
    extra_incidence: Any = 0.0


@dataclass(frozen=True)
class Planform:
    """Spanwise layout shared by all elements (the sections translate rigidly along the span).

    half_span [m] (projected on y); sweep [rad] of every chordwise-constant line;
    dihedral [rad] (positive: tips away from the ground); twist [rad]: tip minus
    root incidence, linear in eta = y / half_span; washout [rad]: extra nose-down
    (less downforce) rotation of the tip, distributed as eta^2; clearance [m]:
    height of the root leading edge of the first element above the ground (None:
    free air); chord_scale: optional numeric f(eta) scaling every chord about its
    quarter chord (planforms for tests, e.g. elliptic).
    """

    half_span: Any
    sweep: Any = 0.0
    dihedral: Any = 0.0
    twist: Any = 0.0
    washout: Any = 0.0
    clearance: Any = None
    chord_scale: Callable[[np.ndarray], np.ndarray] | None = None


@dataclass
class LatticeResult:
    """Lattice solution at V = 1; forces divided by the dynamic pressure q.

    gamma [m]: circulation / V of the half-span panels (row-major: element,
    chordwise panel, strip); CLA [m^2]: lift (downforce) / q of the whole wing;
    CDiA [m^2]: induced drag / q (Trefftz plane); x_cp [m]: lift-weighted x of the
    load from the root leading edge of the first element; x_cp_local [m]: the
    same with each strip's x measured from its own leading edge (sweep removed);
    CLA_elements: lift / q per element.
    """

    gamma: Any
    CLA: Any
    CDiA: Any
    x_cp: Any
    x_cp_local: Any
    CLA_elements: list = field(default_factory=list)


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


# ----------------------------------------------------------------------------
# 2-D section: fine lumped-vortex solution and the chordwise correction
# ----------------------------------------------------------------------------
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


# ----------------------------------------------------------------------------
# horseshoe kernels (shared by all images of one source set)
# ----------------------------------------------------------------------------
class _Sources:
    """A set of bound-line nodes (one lifting line per row) and the panels between them.

    x, y, z: node coordinates (vectors); qa, qb: node indices of each panel's
    ends; deta: panel widths in eta; ell(mirror, ground) -> the bound vector per
    unit d_eta of the image (all panels of a row are parallel).
    """

    def __init__(self, x, y, z, qa, qb, deta, hs, hsT, hsD):
        self.x, self.y, self.z = x, y, z
        self.qa, self.qb, self.deta = qa, qb, deta
        self.hs, self.hsT, self.hsD = hs, hsT, hsD

    def ell(self, mirror: bool, ground: bool):
        return self.hsT, (-self.hs if mirror else self.hs), (self.hsD if ground else -self.hsD)


def _diffs(ops: _Ops, tx, ty, tz, src: _Sources, h2):
    """Target-minus-node differences for the real nodes, their y mirror and ground images."""
    dx = ops.outer_sub(tx, src.x)
    dy = {False: ops.outer_sub(ty, src.y), True: ops.outer_sub(ty, -src.y)}
    dz = {False: ops.outer_sub(tz, src.z)}
    if h2 is not None:
        dz[True] = ops.outer_sub(tz, h2 - src.z)
    return dx, dy, dz


def _normalwash(ops: _Ops, diffs, src: _Sources, images, n):
    """Normal velocity n . V at the targets per unit circulation of each source horseshoe.

    Horseshoe: semi-infinite leg from +inf (along x) to node a, bound a -> b, leg
    b -> +inf.  Bound segment (Biot-Savart, a = P - A, b = P - B):
    V = (a x b)(|a| + |b|) / (|a||b| (|a||b| + a.b)) / 4 pi, with a x b = l x a
    (l = B - A) and a.b = (|a|^2 + |b|^2 - |l|^2) / 2, so that only per-node
    quantities and one triple product per node are needed.  Leg from A to +inf:
    V = (x^ x a) / (|a| (|a| - a_x)) / 4 pi.
    """
    n_x, n_y, n_z = n
    dx, dyv, dzv = diffs
    nt = dx.shape[0]
    dx2 = dx * dx
    l2 = _colvec(ops, ops.const(src.deta**2), nt)
    dc = _colvec(ops, ops.const(src.deta / FOUR_PI), nt)
    legs = 0.0
    bound = 0.0
    for mirror, ground, sgn in images:
        ay, az = dyv[mirror], dzv[ground]
        na2 = dx2 + ay * ay + az * az
        na = xp.sqrt(na2)
        legs = legs + sgn * (_rowscale(ops, n_z, ay) - _rowscale(ops, n_y, az)) / (na * (na - dx))
        lx, ly, lz = src.ell(mirror, ground)
        ell2 = lx * lx + ly * ly + lz * lz
        # (a x b) . n = d_eta a . (n x l)
        mx = n_y * lz - n_z * ly
        my = n_z * lx - n_x * lz
        mz = n_x * ly - n_y * lx
        trip = _rowscale(ops, mx, dx) + _rowscale(ops, my, ay) + _rowscale(ops, mz, az)
        Na, Nb = _cols(ops, na, src.qa), _cols(ops, na, src.qb)
        ab = 0.5 * (_cols(ops, na2, src.qa) + _cols(ops, na2, src.qb) - l2 * ell2)
        nab = Na * Nb
        bound = bound + sgn * (_cols(ops, trip, src.qa) * dc) * (Na + Nb) / (nab * (nab + ab))
    return bound + (_cols(ops, legs, src.qb) - _cols(ops, legs, src.qa)) * (1.0 / FOUR_PI)


def _bound_u(ops: _Ops, diffs, src: _Sources, images):
    """x-velocity at the targets per unit circulation, from the bound segments only."""
    dx, dyv, dzv = diffs
    nt = dx.shape[0]
    dx2 = dx * dx
    l2 = _colvec(ops, ops.const(src.deta**2), nt)
    dc = _colvec(ops, ops.const(src.deta / FOUR_PI), nt)
    u = 0.0
    for mirror, ground, sgn in images:
        ay, az = dyv[mirror], dzv[ground]
        na2 = dx2 + ay * ay + az * az
        na = xp.sqrt(na2)
        lx, ly, lz = src.ell(mirror, ground)
        ell2 = lx * lx + ly * ly + lz * lz
        cx = ly * az - lz * ay  # (l x a)_x per unit d_eta
        Na, Nb = _cols(ops, na, src.qa), _cols(ops, na, src.qb)
        ab = 0.5 * (_cols(ops, na2, src.qa) + _cols(ops, na2, src.qb) - l2 * ell2)
        nab = Na * Nb
        u = u + sgn * (_cols(ops, cx, src.qa) * dc) * (Na + Nb) / (nab * (nab + ab))
    return u


def _trefftz_wash(ops: _Ops, diffs, src: _Sources, images, cosG, sinG):
    """Trefftz-plane normal-wash per unit circulation: the legs as 2-D line vortices.

    A line vortex along +x at the origin induces (v, w) = G (-z, y) / (2 pi r^2);
    the sheet normal is (sin G, cos G) in (y, z).
    """
    _, dyv, dzv = diffs
    w = 0.0
    for mirror, ground, sgn in images:
        ay, az = dyv[mirror], dzv[ground]
        w = w + sgn * (ay * cosG - az * sinG) / (ay * ay + az * az)
    return (_cols(ops, w, src.qb) - _cols(ops, w, src.qa)) * (1.0 / TWO_PI)


# ----------------------------------------------------------------------------
# the lattice
# ----------------------------------------------------------------------------
_REAL = [(False, False, 1.0), (True, False, -1.0)]  # (y mirror, ground image, circulation sign)
_IMAGE = [(False, True, -1.0), (True, True, 1.0)]


def lattice(elements: Sequence[Element], plan: Planform, panelling: Panelling = Panelling()) -> LatticeResult:
    """Solve the symmetric horseshoe lattice of a (multi-element) wing at V = 1, rho = 1.

    The same code runs on numpy, JAX and CasADi scalars: every geometric input
    may be symbolic.  Unknowns are the circulations of the right half only; the
    left half enters through mirrored influences (reflection in y = 0 with the
    node order kept, hence opposite circulation), the ground through image
    horseshoes reflected in the ground plane z = clearance (lift frame) with
    opposite circulation.  Lift: Kutta-Joukowski on the bound segments with the
    free stream plus the x-velocity of the ground images; induced drag: Trefftz
    plane.  See the module docstring for the conventions.
    """
    if len(panelling.n_chord) != len(elements):
        raise ValueError(f"panelling has {len(panelling.n_chord)} chordwise counts for {len(elements)} elements")
    probe = [plan.half_span, plan.sweep, plan.dihedral, plan.twist, plan.washout, plan.clearance]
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
    gamma = ops.solve(A, rhs)

    # --- lift: Kutta-Joukowski, free stream plus the ground images' x-velocity
    dy = ops.const(deta) * hs
    u = 0.0
    if ground:
        dimg = _diffs(ops, *bm, img, h2)
        u = ops.matvec(_cols(ops, _bound_u(ops, dimg, img, _IMAGE), img_cols), gamma)
    lift_p = 2.0 * gamma * (1.0 + u) * dy  # L / q per half-span panel (q = 1/2)
    CLA = 2.0 * ops.sum(lift_p)

    # --- induced drag: Trefftz plane, D/q = -(rho/2) sum Gamma w_n ds / q, two halves
    T = _trefftz_wash(ops, _diffs(ops, *bm, real, None), real, _REAL, cosG, sinG)
    if ground:
        T = T + _cols(ops, _trefftz_wash(ops, dimg, img, _IMAGE, cosG, sinG), img_cols)
    CDiA = -2.0 * ops.sum(gamma * ops.matvec(T, gamma) * dy) / cosG

    # --- centre of pressure
    x_load = bm[0] + x_off
    L_half = ops.sum(lift_p)
    x_cp = ops.sum(lift_p * x_load) / L_half
    x_cp_local = ops.sum(lift_p * (x_load - ops.const(eta_p) * hsT)) / L_half
    CLA_el = [2.0 * ops.sum(lift_p * ops.const((row_e[p_row] == ie).astype(float))) for ie in range(len(elements))]
    return LatticeResult(gamma=gamma, CLA=CLA, CDiA=CDiA, x_cp=x_cp, x_cp_local=x_cp_local, CLA_elements=CLA_el)


# ----------------------------------------------------------------------------
# the rear wing of the design space
# ----------------------------------------------------------------------------
H_CLEARANCE = 0.85  # m: root leading edge of the mainplane above the ground (F1 rear wing ~0.8-0.95 m)
CHORD_FRACTIONS = (1.0, 0.45, 0.30)  # element chords / mainplane chord (mainplane, flap1, flap2)
GAP = (0.04, 0.04)  # slot gap of flap1, flap2 (normal to the element ahead) / mainplane chord
OVERLAP = (0.03, 0.03)  # overlap of flap1, flap2 (along the element ahead) / mainplane chord
CAMBER = (0.087, 0.087, 0.087)  # parabolic camber / element chord: high-lift sections (Selig S1223: 8.7 %)
DEFAULT_PANELLING = Panelling()  # 6 strips per half span, 2 + 1 + 1 chordwise panels, 8-vortex section


def wing_elements(d: Mapping[str, Any]) -> list[Element]:
    """Root sections of mainplane, flap1 and flap2 in the lift frame for the design ``d``.

    Incidences: mainplane = wing_AoA; flap1 = mainplane + flap1_deg; flap2 =
    flap1 + flap2_deg (each flap relative to the element ahead of it).  Each flap
    leading edge sits OVERLAP upstream of the trailing edge of the element ahead
    (along its chord) and GAP below it (towards its pressure side).  The Gurney
    enters as the surrogate's lift increment 0.04 (gurney_mm / 10) turned into a
    zero-lift-angle shift of every section (divided by a0 = 2 pi).
    """
    c = d["chord"]
    inc = [xp.radians(d["wing_AoA_deg"])]
    inc.append(inc[0] + xp.radians(d["flap1_deg"]))
    inc.append(inc[1] + xp.radians(d["flap2_deg"]))
    gurney = 0.04 * (d["gurney_mm"] / 10.0) / (2.0 * xp.pi)
    els: list[Element] = []
    x, z = 0.0 * c, 0.0 * c
    for i in range(3):
        if i > 0:
            prev = els[-1]
            cp, sp = xp.cos(prev.incidence), xp.sin(prev.incidence)
            xte = prev.x_le + prev.chord * cp
            zte = prev.z_le - prev.chord * sp
            ov, gp = OVERLAP[i - 1] * c, GAP[i - 1] * c
            x = xte - ov * cp - gp * sp
            z = zte + ov * sp - gp * cp
        els.append(Element(x, z, CHORD_FRACTIONS[i] * c, inc[i], CAMBER[i], gurney))
    return els


def wing_planform(d: Mapping[str, Any], clearance: Any = H_CLEARANCE) -> Planform:
    """The design's span, sweep, dihedral, twist and washout (angles to radians)."""
    return Planform(
        half_span=0.5 * d["span"],
        sweep=xp.radians(d["sweep_deg"]),
        dihedral=xp.radians(d["dihedral_deg"]),
        twist=xp.radians(d["twist_deg"]),
        washout=xp.radians(d["tip_washout_deg"]),
        clearance=clearance,
    )


def profile_drag_coefficient(d: Mapping[str, Any]):
    """The reference surrogate's empirical profile-drag coefficient (SPEC section 3) [-].

    Cd0 (1 + k_t (te - 2)^2 + k_g (gurney / 10)^2) (1 - 0.1 (trip - 0.05)) (1 + 0.05 (le - 1)^2).
    """
    te, gurney = d["trailing_edge_thickness_mm"], d["gurney_mm"]
    cdp = CD0 * (1.0 + K_T * (te - 2.0) ** 2 + K_G * (gurney / 10.0) ** 2)
    return cdp * (1.0 - 0.10 * (d["boundary_layer_trip_x"] - 0.05)) * (
        1.0 + 0.05 * (d["leading_edge_radius_mult"] - 1.0) ** 2)


def endplate_factor(d: Mapping[str, Any]):
    """The surrogate's endplate effect on induced drag, 1 + 0.6 (camber_1 + camber_2) [-]."""
    return 1.0 + 0.6 * (d["endplate_camber_1"] + d["endplate_camber_2"])


def rear_wing_lattice(d: Mapping[str, Any], panelling: Panelling = DEFAULT_PANELLING,
                      clearance: Any = H_CLEARANCE) -> LatticeResult:
    """The lattice solution of the design ``d`` ({name: value}, design-space units)."""
    return lattice(wing_elements(d), wing_planform(d, clearance), panelling)


class VLMModel(AeroModel):
    """Multi-element vortex-lattice rear wing in ground effect (the ``vlm`` aero model).

    wing(theta) -> WingAero(CLA [m^2, downforce positive], CDA [m^2], x_CoP [-]):

    - CLA = L / q from the lattice (mainplane + two flaps, ground images);
    - CDA = CDiA / endplate_factor + Cdp * S_el: Trefftz-plane induced drag with
      the surrogate's endplate factor, plus the surrogate's empirical profile
      drag coefficient (trailing-edge thickness, Gurney, trip, leading-edge
      radius) on the element planform S_el = (sum of element chords) * span;
    - x_CoP = chordwise centre of pressure, measured streamwise from each strip's
      mainplane leading edge (sweep removed), as a fraction of the sum of the
      element chords (1.75 chord): the meaning of the surrogate's 0.45.

    Works on numpy, JAX and CasADi (SX/MX) vectors of length len(space).
    """

    name = "vlm"
    symbolic = True
    # a fixed-design lap NLP takes the wing values as parameters: the lattice graph (~90k
    # operations, ~1 s to build, ~0.5 s more for its Jacobian) stays out of the NLP and is
    # evaluated once per solve on numpy; the simultaneous NLP still inlines the expressions
    parameter_route = True
    description = "multi-element vortex lattice (mainplane + 2 flaps) with ground images (aero/vlm.py)"

    def __init__(self, panelling: Panelling = DEFAULT_PANELLING, clearance: float | None = H_CLEARANCE):
        self.panelling = panelling
        self.clearance = clearance
        self._jac_cache: tuple[bytes, np.ndarray] | None = None

    def jacobian(self, theta) -> np.ndarray:
        """``d[CLA, CDA, x_CoP]/d theta`` (3 x n) by the complex step on the numpy lattice.

        ``Im f(theta + i h e_j) / h`` with h = 1e-30 per unit: exact to round-off (no
        subtraction, so no step-size trade-off), because every operation of the
        lattice is complex-analytic on the design (products, quotients, sqrt,
        trigonometry and a dense linear solve; no abs or branches on the design).
        n numpy evaluations, ~35 ms, against ~1.5 s to build the CasADi Jacobian
        once; agreement with CasADi's AD to ~1e-13 is tested.  The last design's
        Jacobian is cached.
        """
        theta = self.space.validate(theta)
        key = theta.tobytes()
        if self._jac_cache is not None and self._jac_cache[0] == key:
            return self._jac_cache[1].copy()
        n, h = theta.size, 1e-30
        J = np.empty((3, n))
        for j in range(n):
            t = theta.astype(complex)
            t[j] += 1j * h
            w = self.wing(t)
            J[:, j] = np.imag(np.array([w.CLA, w.CDA, w.x_CoP], dtype=complex)) / h
        if not np.all(np.isfinite(J)):
            raise FloatingPointError(f"vlm: non-finite complex-step Jacobian at the design {theta.tolist()}")
        self._jac_cache = (key, J)
        return J.copy()

    def wing(self, theta) -> WingAero:
        d = self.space.unpack(theta)
        res = rear_wing_lattice(d, self.panelling, self.clearance)
        c_sum = sum(CHORD_FRACTIONS) * d["chord"]
        CLA = res.CLA
        CDA = res.CDiA / endplate_factor(d) + profile_drag_coefficient(d) * c_sum * d["span"]
        x_cop = res.x_cp_local / c_sum
        if isinstance(CLA, ca.SX):  # common-subexpression elimination: ~20 % fewer operations
            out = ca.cse(ca.vertcat(CLA, CDA, x_cop))
            CLA, CDA, x_cop = out[0], out[1], out[2]
        return WingAero(CLA=CLA, CDA=CDA, x_CoP=x_cop)

    def analyse(self, theta) -> dict[str, Any]:
        """Numeric breakdown of a (validated) design: loads per element, drag split, CoP."""
        theta = self.space.validate(theta)
        d = self.space.unpack(theta)
        res = rear_wing_lattice(d, self.panelling, self.clearance)
        c_sum = sum(CHORD_FRACTIONS) * d["chord"]
        cdpa = float(profile_drag_coefficient(d) * c_sum * d["span"])
        cdia = float(res.CDiA / endplate_factor(d))
        return {
            "CLA": float(res.CLA), "CDA": cdia + cdpa, "CDiA": cdia, "CDpA": cdpa,
            "x_CoP": float(res.x_cp_local / c_sum), "x_cp_m": float(res.x_cp),
            "L_over_D": float(res.CLA) / (cdia + cdpa),
            "CLA_elements": [float(v) for v in res.CLA_elements],
            "S_elements_m2": float(c_sum * d["span"]),
            "clearance_m": self.clearance, "panelling": self.panelling,
        }
