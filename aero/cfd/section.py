"""The 2-D sections the CFD solver meshes: the design's three-element root section over the
ground, and the single-element NACA 0012 of the validation.

Frame (the car's, as in the STL export of ``aero/geometry.py``): x aft along the free stream,
z up, the ground (if any) at z = 0, lengths in metres.  An element is a closed outline: the
upper and lower surfaces from the leading edge to the trailing edge, and a short polyline
(``tail``) from the end of the lower surface back to the end of the upper one (the blunt
trailing-edge base; with a Gurney flap the tab's three faces and the base).

The wing's section is the one the project already uses: the element positions, chords and
incidences of ``aero/vlm/wing.py`` (``wing_elements``, slot gaps and overlaps included), the
section shape of ``aero/geometry.py`` (``section_2d``: parabolic camber ``vlm.CAMBER``, NACA
4-digit thickness ``WingGeometry().thickness`` with the design's leading-edge radius, the
design's trailing-edge thickness), at the clearance ``vlm.H_CLEARANCE`` of the mainplane's
leading edge.  What differs from the lattice (docs/cfd.md): the Gurney flap is a solid tab on
flap2's trailing edge instead of a zero-lift-angle shift, the section is the root one (no
sweep, dihedral, twist or washout), and the boundary-layer trip is not modelled (fully
turbulent).
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
import numpy as np

from winglap.aero import vlm
from winglap.aero.design import REAR_WING, DesignSpace
from winglap.aero.geometry import WingGeometry, section_2d
from winglap.aero.vlm.wing import wing_elements

ELEMENT_NAMES = ("mainplane", "flap1", "flap2")
N_SURFACE = 240  # points per surface side of the outline (the mesh's sizes are the mesher's, not these)


@dataclass(frozen=True)
class ElementOutline:
    """One closed element: ``upper`` and ``lower`` (k, 2) from the leading edge (shared first
    point) to the trailing edge, ``tail`` (m, 2) the points after ``lower[-1]`` up to and
    including ``upper[-1]`` (empty for a sharp trailing edge: lower and upper end together)."""

    name: str
    upper: np.ndarray = field(repr=False)
    lower: np.ndarray = field(repr=False)
    tail: np.ndarray = field(repr=False)
    chord: float = 1.0  # [m]

    def loop(self) -> np.ndarray:
        """The closed outline as one polygon: upper TE -> LE -> lower TE -> tail (no repeat)."""
        parts = [self.upper[::-1], self.lower[1:]]
        if len(self.tail):
            parts.append(self.tail[:-1])  # the tail ends on upper[-1], the polygon's first point
        else:
            parts[-1] = parts[-1][:-1]
        return np.concatenate(parts, axis=0)

    @property
    def leading_edge(self) -> np.ndarray:
        return self.upper[0]

    @property
    def trailing_edge(self) -> np.ndarray:
        """Mid-point of the trailing-edge base (the sharp trailing edge itself if closed)."""
        return 0.5 * (self.upper[-1] + self.lower[-1])


@dataclass(frozen=True)
class Section:
    """A 2-D multi-element section in its free stream (the CFD's geometry and references).

    ground_z: height [m] of the moving ground (None: free air); c_ref [m]: reference chord
    of the coefficients; moment_point (x, z) [m]: the point the moment is taken about;
    lift_sign: +1 if lift is +z, -1 if the section's lift is towards -z (an inverted wing: its
    downforce is reported as positive lift); speed [m/s], nu [m^2/s]: the free stream.
    """

    name: str
    elements: tuple[ElementOutline, ...]
    c_ref: float
    moment_point: tuple[float, float]
    lift_sign: float
    speed: float
    nu: float
    ground_z: float | None = None
    meta: dict = field(default_factory=dict)

    @property
    def reynolds(self) -> float:
        return self.speed * self.c_ref / self.nu

    def bounds(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, z_min, z_max) of all elements [m]."""
        pts = np.concatenate([e.loop() for e in self.elements])
        return float(pts[:, 0].min()), float(pts[:, 0].max()), float(pts[:, 1].min()), float(pts[:, 1].max())

    def fingerprint(self) -> str:
        """A hash of everything that defines the flow problem (outlines to 1e-9 m, references)."""
        h = hashlib.sha256()
        for e in self.elements:
            h.update(e.name.encode())
            h.update(np.round(e.loop(), 9).tobytes())
        h.update(json.dumps([self.c_ref, list(self.moment_point), self.lift_sign, self.speed, self.nu,
                             self.ground_z]).encode())
        return h.hexdigest()


# ----------------------------------------------------------------------------
# the design's wing section
# ----------------------------------------------------------------------------
REFERENCE_SPEED = 60.0  # m/s: the section Reynolds numbers' speed (docs/wing_model.md)
REFERENCE_NU = 1.4607e-5  # m^2/s: ISA sea level (ICAO Doc 7488/3), as docs/wing_model.md


def _element_outline(name: str, x_le: float, z_le: float, chord: float, incidence: float, camber: float,
                     thickness: float, te_m: float, le_mult: float, clearance: float,
                     gurney_m: float = 0.0) -> ElementOutline:
    """One wing element in the car frame from the lattice's root section (lift frame: x aft, z
    towards the ground) and ``section_2d``'s unit-chord shape (suction side towards +z there)."""
    up, lo = section_2d(camber, thickness, te_m / chord, le_mult, N_SURFACE)
    tail = [up[-1]]
    if gurney_m > 0.0:
        # a tab perpendicular to the camber line at the trailing edge, on the pressure side,
        # its aft face flush with the trailing-edge base, as thick as the base
        base = lo[-1] - up[-1]
        n_out = base / np.linalg.norm(base)  # from the suction to the pressure side
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(lo, axis=0), axis=1))])
        s_a = s[-1] - te_m / chord  # the tab's front face: one base thickness ahead along the surface
        keep = s < s_a
        a = np.array([np.interp(s_a, s, lo[:, 0]), np.interp(s_a, s, lo[:, 1])])
        h = gurney_m / chord
        tail = [a + h * n_out, lo[-1] + h * n_out, up[-1]]
        lo = np.concatenate([lo[keep], a[None, :]])
    tail = np.array(tail, dtype=float)

    ca, sa = np.cos(incidence), np.sin(incidence)

    def to_car(p: np.ndarray) -> np.ndarray:
        xl = x_le + chord * (p[:, 0] * ca + p[:, 1] * sa)
        zl = z_le + chord * (-p[:, 0] * sa + p[:, 1] * ca)
        return np.stack([xl, clearance - zl], axis=1)

    return ElementOutline(name, to_car(up), to_car(lo), to_car(tail), chord)


def wing_section(theta, space: DesignSpace = REAR_WING, clearance: float = vlm.H_CLEARANCE,
                 speed: float = REFERENCE_SPEED, nu: float = REFERENCE_NU) -> Section:
    """The root section of design ``theta`` (vector or mapping) over the moving ground.

    Reference chord: the mainplane's (``chord``); moment about the mainplane's quarter chord,
    positive nose-up in the lift frame (more incidence); lift is the downforce.
    """
    theta = space.validate(theta)
    d = {k: float(v) for k, v in space.unpack(theta).items()}
    els = wing_elements(d, gurney=False)
    g = WingGeometry()
    te = 1e-3 * d["trailing_edge_thickness_mm"]
    outlines = []
    for i, (name, e) in enumerate(zip(ELEMENT_NAMES, els)):
        outlines.append(_element_outline(
            name, float(e.x_le), float(e.z_le), float(e.chord), float(e.incidence), vlm.CAMBER[i],
            g.thickness[i], te, d["leading_edge_radius_mult"], clearance,
            gurney_m=1e-3 * d["gurney_mm"] if i == len(els) - 1 else 0.0))
    c = d["chord"]
    inc0 = float(els[0].incidence)
    quarter = (0.25 * c * np.cos(inc0), clearance + 0.25 * c * np.sin(inc0))
    return Section("wing", tuple(outlines), c, quarter, -1.0, speed, nu, clearance,
                   meta={"design": {n: d[n] for n in space.names}})


# ----------------------------------------------------------------------------
# NACA 0012 (validation)
# ----------------------------------------------------------------------------
def nose_up(deg: float) -> np.ndarray:
    """The rotation of a section nose-up by ``deg`` about the origin (x aft, z up: the trailing
    edge moves down), acting on (x, z) column vectors."""
    a = np.radians(deg)
    return np.array([[np.cos(a), np.sin(a)], [-np.sin(a), np.cos(a)]])


def naca0012_section(alpha_deg: float, chord: float = 1.0, reynolds: float = 6.0e6,
                     speed: float = 60.0) -> Section:
    """NACA 0012 in free air at ``alpha_deg``, the airfoil rotated nose-up in a horizontal stream.

    The standard ordinates (Abbott & von Doenhoff, *Theory of Wing Sections*, 1959, eq. 6.2:
    open trailing edge, 0.252 % of the chord thick), leading edge at the origin; moment
    about the quarter chord; nu from the Reynolds number.
    """
    x = 0.5 * (1.0 - np.cos(np.linspace(0.0, np.pi, N_SURFACE + 1)))
    yt = 0.6 * (0.2969 * np.sqrt(x) - 0.1260 * x - 0.3516 * x**2 + 0.2843 * x**3 - 0.1015 * x**4)
    rot = nose_up(alpha_deg)

    def place(z):
        return chord * np.stack([x, z], axis=1) @ rot.T

    up, lo = place(yt), place(-yt)
    el = ElementOutline("airfoil", up, lo, up[-1:].copy(), chord)
    qc = rot @ np.array([0.25 * chord, 0.0])
    return Section(f"naca0012_a{alpha_deg:g}", (el,), chord, (float(qc[0]), float(qc[1])), 1.0, speed,
                   speed * chord / reynolds, None, meta={"alpha_deg": alpha_deg, "reynolds": reynolds})


# ----------------------------------------------------------------------------
# sections from measured contours (validation cases)
# ----------------------------------------------------------------------------
def outline_from_contour(name: str, points: np.ndarray, scale: float = 1.0) -> ElementOutline:
    """An element from a closed contour of (x, z) points in either order round the element
    (trailing edge, one surface, leading edge, the other surface, trailing edge), the way
    airfoil coordinate files list them: split at the leading edge (the point of least x), the
    surface with the larger mean z is the upper one, the gap between the two trailing-edge
    points is the blunt base.  ``scale`` [m] multiplies the coordinates."""
    p = np.asarray(points, dtype=float) * scale
    if p.ndim != 2 or p.shape[1] != 2 or len(p) < 8:
        raise ValueError(f"element {name!r}: a contour needs at least 8 (x, z) points, got shape {p.shape}")
    i_le = int(np.argmin(p[:, 0]))
    first, second = p[i_le::-1], p[i_le:]  # both from the leading edge to a trailing edge
    if first[:, 1].mean() > second[:, 1].mean():
        up, lo = first, second
    else:
        up, lo = second, first
    up, lo = up.copy(), lo.copy()
    lo[0] = up[0]
    chord = float(np.linalg.norm(0.5 * (up[-1] + lo[-1]) - up[0]))
    return ElementOutline(name, up, lo, up[-1:].copy(), chord)


def contour_section(name: str, contours: dict, alpha_deg: float, c_ref: float = 1.0, reynolds: float = 1.0e6,
                    speed: float = 60.0, moment_point: tuple[float, float] = (0.25, 0.0)) -> Section:
    """A multi-element section in free air from element contours (``{name: (n, 2) points}``,
    in units of ``c_ref``), the whole section rotated nose-up by ``alpha_deg`` about the origin
    in a horizontal stream (as :func:`naca0012_section`); moment about ``moment_point`` (in
    contour units, rotated with the section); nu from the Reynolds number on ``c_ref``."""
    rot = nose_up(alpha_deg)
    els = []
    for el_name, pts in contours.items():
        e = outline_from_contour(el_name, pts, c_ref)
        els.append(ElementOutline(e.name, e.upper @ rot.T, e.lower @ rot.T, e.tail @ rot.T, e.chord))
    mp = rot @ (c_ref * np.asarray(moment_point, dtype=float))
    return Section(f"{name}_a{alpha_deg:g}", tuple(els), c_ref, (float(mp[0]), float(mp[1])), 1.0, speed,
                   speed * c_ref / reynolds, None, meta={"alpha_deg": alpha_deg, "reynolds": reynolds})
