"""Rear-wing bodies of a design (mainplane, two flaps, two endplates): sections, lofts, STL.

Every body is a closed thin solid: a lofted section (cambered, NACA-4-digit-like
thickness, blunt trailing edge of the design's thickness) with capped ends, so
that each body is watertight (every edge shared by exactly two triangles, all
triangles oriented outwards, positive volume; see :func:`mesh_check`).  The
bodies overlap where the element tips enter the endplates (they are separate
shells, as CAD exports them); no two bodies share a vertex.

Frame of the STL (the car's): x aft from the root leading edge of the
mainplane, y to the right, z up from the ground.  The geometry follows the
``vlm`` model (aero/vlm/): element chords, gaps, overlaps, incidences, camber,
sweep, dihedral and clearance; the twist and washout distribution rotates each
section about its mainplane leading edge; flap2 carries the design's Gurney
flap at its trailing edge.  Numpy only.

One definition of the shape, two writers: :func:`wing_bodies` gives every
body as its section loops (the points, the outline's corners, the end caps);
:func:`wing_meshes` lofts them into triangulated shells (:func:`write_stl`) and
:mod:`winglap.aero.cad` lofts the same sections into OpenCASCADE solids (STEP).
"""
from __future__ import annotations

import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from . import vlm
from .design import REAR_WING, DesignSpace
from .vlm.wing import ENDPLATE_MARGIN_X, ENDPLATE_MARGIN_Z

GURNEY_MIN_M = 1e-4  # m: a Gurney lower than this (a fifth of the thinnest trailing edge) is left out


@dataclass(frozen=True)
class WingGeometry:
    """Shape parameters of the exported wing (lengths as fractions of the mainplane chord).

    thickness: maximum thickness / element chord; endplate_*: the plates at the
    tips, thickness [m], extent beyond the element stack in x (ahead, behind) and
    z (below, above) as fractions of the mainplane chord; gurney_thickness: the
    Gurney strip's thickness along flap2's chord [m] (its height is the design's
    ``gurney_mm``; a shape assumption, the aero models see only the height); n_chord: points per
    surface side of a section; n_span: sections across the full span; n_height:
    sections up the endplate.  The rest comes from aero/vlm/.
    """

    chord_fractions: tuple[float, ...] = vlm.CHORD_FRACTIONS
    gap: tuple[float, ...] = vlm.GAP
    overlap: tuple[float, ...] = vlm.OVERLAP
    camber: tuple[float, ...] = vlm.CAMBER
    thickness: tuple[float, ...] = (0.12, 0.10, 0.09)
    clearance: float = vlm.H_CLEARANCE
    endplate_thickness: float = 0.010
    gurney_thickness: float = 0.001
    endplate_margin_x: tuple[float, float] = ENDPLATE_MARGIN_X
    endplate_margin_z: tuple[float, float] = ENDPLATE_MARGIN_Z
    n_chord: int = 24
    n_span: int = 17
    n_height: int = 9


@dataclass
class Mesh:
    """A triangulated closed shell: vertices (n, 3) [m], faces (m, 3) vertex indices (outward)."""

    name: str
    vertices: np.ndarray
    faces: np.ndarray = field(repr=False)

    @property
    def triangles(self) -> np.ndarray:
        return self.vertices[self.faces]


# ----------------------------------------------------------------------------
# sections and lofting
# ----------------------------------------------------------------------------
def section_2d(camber: float, thickness: float, te_thickness: float = 0.0, le_mult: float = 1.0,
               n: int = 24) -> tuple[np.ndarray, np.ndarray]:
    """Upper and lower surface (x, z) of a unit-chord section, leading edge first.

    Parabolic camber line 4 m x (1 - x) (as in the lattice), NACA 4-digit
    thickness with the leading-edge radius scaled by ``le_mult`` and a linear
    ramp that makes the trailing edge ``te_thickness`` (fraction of chord) thick.
    Returns (upper, lower), each (n + 1, 2); both start at the leading edge.
    """
    x = 0.5 * (1.0 - np.cos(np.linspace(0.0, np.pi, n + 1)))
    a = 0.2969 * np.sqrt(le_mult)  # LE radius ~ a^2: scales with le_mult
    yt = 5.0 * thickness * (a * np.sqrt(x) - 0.1260 * x - 0.3516 * x**2 + 0.2843 * x**3
                            - (a - 0.1260 - 0.3516 + 0.2843) * x**4)  # NACA form, closed TE
    yt = yt + x * 0.5 * te_thickness
    zc = 4.0 * camber * x * (1.0 - x)
    th = np.arctan(4.0 * camber * (1.0 - 2.0 * x))
    upper = np.stack([x - yt * np.sin(th), zc + yt * np.cos(th)], axis=1)
    lower = np.stack([x + yt * np.sin(th), zc - yt * np.cos(th)], axis=1)
    lower[0] = upper[0]
    return upper, lower


def _loop(upper: np.ndarray, lower: np.ndarray) -> np.ndarray:
    """Closed loop of a section: upper TE -> LE -> lower TE (2n + 1 points; TE face closes it)."""
    return np.concatenate([upper[::-1], lower[1:]], axis=0)


def _cap(n: int) -> np.ndarray:
    """Triangles of a section cap on loop indices (upper k = n - k, lower k = n + k).

    Oriented against the loop's sense (as :func:`loft` expects of the first section's cap).
    """
    up = lambda k: n - k  # noqa: E731
    lo = lambda k: n + k if k > 0 else n  # noqa: E731
    tris = [(up(0), up(1), lo(1))]
    for k in range(1, n):
        tris.append((up(k), up(k + 1), lo(k + 1)))
        tris.append((up(k), lo(k + 1), lo(k)))
    return np.array(tris, dtype=np.int64)


def _ear_clip(pts: np.ndarray) -> np.ndarray:
    """Triangles of the simple polygon ``pts`` (M, 2) on its indices, oriented against its sense."""
    area2 = float(np.sum(pts[:, 0] * np.roll(pts[:, 1], -1) - np.roll(pts[:, 0], -1) * pts[:, 1]))
    sense = 1.0 if area2 > 0 else -1.0

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    idx = list(range(len(pts)))
    tris = []
    i = 0
    while len(idx) > 3:
        for _ in range(len(idx)):
            a, b, c = idx[(i - 1) % len(idx)], idx[i % len(idx)], idx[(i + 1) % len(idx)]
            if sense * cross(pts[a], pts[b], pts[c]) > 0 and not any(
                    sense * cross(pts[a], pts[b], pts[q]) > 0 and sense * cross(pts[b], pts[c], pts[q]) > 0
                    and sense * cross(pts[c], pts[a], pts[q]) > 0 for q in idx if q not in (a, b, c)):
                tris.append((a, b, c))
                idx.pop(i % len(idx))
                break
            i += 1
        else:
            raise ValueError("section outline is not a simple polygon: its end cap cannot be triangulated")
    tris.append(tuple(idx))
    return np.array(tris, dtype=np.int64)[:, ::-1].copy()


@dataclass
class Outline:
    """A section outline in unit-chord coordinates (x along the chord, z towards the suction side).

    points: (M, 2) the closed loop, upper trailing edge -> leading edge -> lower
    trailing edge (the last point joins the first by the trailing-edge face);
    corners: loop indices where the outline has a corner (0, the upper trailing
    edge, first; between two corners the outline is smooth, or straight); joins:
    loop indices where the outline is smooth but a CAD curve should end (the
    leading edge, so that no face wraps round it); cap:
    triangles of the face the outline bounds, on loop indices, oriented against
    the loop's sense.
    """

    points: np.ndarray
    corners: tuple[int, ...]
    joins: tuple[int, ...]
    cap: np.ndarray = field(repr=False)


def section_outline(camber: float, thickness: float, te_thickness: float = 0.0, le_mult: float = 1.0,
                    n: int = 24, gurney: float = 0.0, gurney_thickness: float = 0.0) -> Outline:
    """The closed outline of a :func:`section_2d` section, with a Gurney flap if ``gurney`` > 0.

    ``gurney``, ``gurney_thickness``: the Gurney's height (normal to the chord,
    towards the pressure side, from the pressure-side trailing edge) and its
    thickness along the chord, both as fractions of the chord.  Its aft face is
    flush with the trailing edge; the pressure side ends where its front face
    starts.
    """
    up, lo = section_2d(camber, thickness, te_thickness, le_mult, n)
    loop = _loop(up, lo)
    if gurney <= 0.0:
        return Outline(loop, (0, 2 * n), (n,), _cap(n))
    d = lo[-1]
    xa = d[0] - gurney_thickness
    k = int(np.searchsorted(lo[:, 0], xa)) - 1  # lower points ahead of the Gurney: lo[1..k]
    if k < 1 or not np.all(np.diff(lo[k:, 0]) > 0):
        raise ValueError(f"Gurney thickness {gurney_thickness:g} chord does not fit on the section's pressure side")
    za = lo[k, 1] + (xa - lo[k, 0]) * (lo[k + 1, 1] - lo[k, 1]) / (lo[k + 1, 0] - lo[k, 0])
    zb = d[1] - gurney
    pts = np.concatenate([up[::-1], lo[1:k + 1], np.array([[xa, za], [xa, zb], [d[0], zb]]), d[None, :]], axis=0)
    ia = n + k + 1
    return Outline(pts, (0, ia, ia + 1, ia + 2, ia + 3), (n,), _ear_clip(pts))


def loft(name: str, loops: Sequence[np.ndarray], n: int | None = None,
         caps: tuple[np.ndarray, np.ndarray] | None = None) -> Mesh:
    """Closed shell through section loops (each (M, 3)), capped at both ends, outward.

    ``caps``: the triangles of the first and the last section on loop indices,
    oriented against the loop's sense (:class:`Outline`); default: those of a
    plain :func:`section_2d` loop of ``n`` points a side (M = 2 n + 1).
    """
    S = len(loops)
    M = loops[0].shape[0]
    if caps is None:
        caps = (_cap(n), _cap(n))
    V = np.concatenate(loops, axis=0)
    faces = []
    for s in range(S - 1):
        a0, b0 = s * M, (s + 1) * M
        for k in range(M):
            k1 = (k + 1) % M
            faces.append((a0 + k, a0 + k1, b0 + k1))
            faces.append((a0 + k, b0 + k1, b0 + k))
    faces.extend(np.asarray(caps[0]).tolist())  # first section
    faces.extend((np.asarray(caps[1])[:, ::-1] + (S - 1) * M).tolist())  # last section, opposite sense
    F = np.array(faces, dtype=np.int64)
    mesh = Mesh(name, V, F)
    if signed_volume(mesh) < 0:  # loops ran the other way round: flip every triangle
        mesh.faces = F[:, ::-1].copy()
    return mesh


# ----------------------------------------------------------------------------
# the wing of a design
# ----------------------------------------------------------------------------
@dataclass
class Body:
    """One body of the wing as section loops in the car frame [m] (see the module docstring).

    sections: (M, 3) loops, all with the same outline topology; corners: loop
    indices of the outline's corners and smooth joins (:class:`Outline`); caps: the end faces'
    triangles (first, last section); breaks: section indices where the loft's
    spanwise slope jumps (the root of a swept, dihedral or twisted element), so
    that a smooth loft must be split there.
    """

    name: str
    sections: list[np.ndarray] = field(repr=False)
    corners: tuple[int, ...]
    joins: tuple[int, ...]
    caps: tuple[np.ndarray, np.ndarray] = field(repr=False)
    breaks: tuple[int, ...] = ()


def wing_bodies(theta, space: DesignSpace = REAR_WING, model_geometry: WingGeometry = WingGeometry()) -> list[Body]:
    """Mainplane, flap1, flap2 (with the Gurney) and both endplates of the design ``theta`` as sections."""
    g = model_geometry
    theta = space.validate(theta)
    d = space.unpack(theta)
    chord, b = float(d["chord"]), float(d["span"])
    sweep, dih = np.radians(d["sweep_deg"]), np.radians(d["dihedral_deg"])
    twist, wash = np.radians(d["twist_deg"]), np.radians(d["tip_washout_deg"])
    te = 1e-3 * float(d["trailing_edge_thickness_mm"])
    le = float(d["leading_edge_radius_mult"])
    gurney = 1e-3 * float(d["gurney_mm"])

    # root sections in the lift frame (x aft, z towards the ground), as the lattice has them
    inc = np.radians(np.cumsum([d["wing_AoA_deg"], d["flap1_deg"], d["flap2_deg"]]))
    les = [(0.0, 0.0)]
    for i in range(1, len(g.chord_fractions)):
        c_prev = g.chord_fractions[i - 1] * chord
        cp, sp = np.cos(inc[i - 1]), np.sin(inc[i - 1])
        xte, zte = les[-1][0] + c_prev * cp, les[-1][1] - c_prev * sp
        ov, gp = g.overlap[i - 1] * chord, g.gap[i - 1] * chord
        les.append((xte - ov * cp - gp * sp, zte + ov * sp - gp * cp))

    eta = np.linspace(-1.0, 1.0, g.n_span)
    y = 0.5 * b * eta
    tau = twist * np.abs(eta) - wash * eta**2  # incidence change of the section [rad]
    root = tuple(int(j) for j in np.flatnonzero(np.abs(eta) < 1e-12))

    def to_car(xl, yy, zl):
        return np.stack([xl, yy, g.clearance - zl], axis=-1)

    bodies = []
    names = ["mainplane", "flap1", "flap2"]
    last = len(g.chord_fractions) - 1
    stack_x, stack_z = [], []
    for i, cf in enumerate(g.chord_fractions):
        c = cf * chord
        h = gurney / c if i == last and gurney >= GURNEY_MIN_M else 0.0
        out = section_outline(g.camber[i], g.thickness[i], te / c, le, g.n_chord, h, g.gurney_thickness / c)
        loop2 = out.points  # unit chord, chord along +x, camber towards +z (suction side)
        loops = []
        for yy, tt, ee in zip(y, tau, np.abs(eta)):
            a = inc[i] + tt  # local incidence: chord line rotated nose-up (lift frame)
            xs = les[i][0] + c * (loop2[:, 0] * np.cos(a) + loop2[:, 1] * np.sin(a))
            zs = les[i][1] + c * (-loop2[:, 0] * np.sin(a) + loop2[:, 1] * np.cos(a))
            # twist about the mainplane leading edge: rotate the element's position too
            x0, z0 = les[i]
            px, pz = x0 * np.cos(tt) + z0 * np.sin(tt), -x0 * np.sin(tt) + z0 * np.cos(tt)
            xs, zs = xs - x0 + px, zs - z0 + pz
            half = 0.5 * b * ee
            loops.append(to_car(xs + half * np.tan(sweep), np.full_like(xs, yy), zs - half * np.tan(dih)))
        bodies.append(Body(names[i] if i < 3 else f"element{i}", loops, out.corners, out.joins, (out.cap, out.cap), root))
        tip = np.concatenate([loops[0], loops[-1]])
        stack_x += [tip[:, 0].min(), tip[:, 0].max()]
        stack_z += [tip[:, 2].min(), tip[:, 2].max()]

    # endplates: thin cambered plates in the x-z plane at the tips, bowed outwards
    x0, x1 = min(stack_x) - g.endplate_margin_x[0] * chord, max(stack_x) + g.endplate_margin_x[1] * chord
    z0, z1 = min(stack_z) - g.endplate_margin_z[0] * chord, max(stack_z) + g.endplate_margin_z[1] * chord
    L = x1 - x0
    t_rel = g.endplate_thickness / L
    for side, name in ((1.0, "endplate_right"), (-1.0, "endplate_left")):
        loops, outs = [], []
        for zz in np.linspace(z0, z1, g.n_height):
            w = (zz - z0) / (z1 - z0)  # 0 at the bottom, 1 at the top
            cam = (1.0 - w) * float(d["endplate_camber_2"]) + w * float(d["endplate_camber_1"])
            outs.append(section_outline(cam, t_rel, t_rel * 0.5, 1.0, g.n_chord))
            lp = outs[-1].points
            xs = x0 + L * lp[:, 0]
            ys = side * (0.5 * b + L * lp[:, 1])  # camber bows the plate outwards
            loops.append(np.stack([xs, ys, np.full_like(xs, zz)], axis=1))
        bodies.append(Body(name, loops, outs[0].corners, outs[0].joins, (outs[0].cap, outs[-1].cap)))
    return bodies


def wing_meshes(theta, space: DesignSpace = REAR_WING, model_geometry: WingGeometry = WingGeometry()) -> list[Mesh]:
    """Meshes of mainplane, flap1, flap2 and both endplates for the design ``theta`` (lofts of :func:`wing_bodies`)."""
    return [loft(bd.name, bd.sections, caps=bd.caps) for bd in wing_bodies(theta, space, model_geometry)]


# ----------------------------------------------------------------------------
# checks and output
# ----------------------------------------------------------------------------
def signed_volume(mesh: Mesh) -> float:
    """Enclosed volume [m^3] (positive for outward-oriented closed shells)."""
    t = mesh.triangles
    return float(np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2])).sum() / 6.0)


def mesh_check(mesh: Mesh) -> dict:
    """Watertightness: every edge in exactly two triangles, once in each direction; volume > 0.

    Vertices are welded by exact coordinates first, so the check also holds for
    a mesh read back from an STL file (which stores no connectivity).
    """
    V, inv = np.unique(np.round(mesh.vertices, 9), axis=0, return_inverse=True)
    F = inv.reshape(-1)[mesh.faces]
    degenerate = int(np.sum((F[:, 0] == F[:, 1]) | (F[:, 1] == F[:, 2]) | (F[:, 0] == F[:, 2])))
    directed = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    undirected = np.sort(directed, axis=1)
    _, ucount = np.unique(undirected, axis=0, return_counts=True)
    _, dcount = np.unique(directed, axis=0, return_counts=True)
    vol = signed_volume(Mesh(mesh.name, V, F))
    return {
        "name": mesh.name, "n_triangles": int(len(F)), "n_vertices": int(len(V)),
        "degenerate_triangles": degenerate,
        "edges_not_shared_by_two": int(np.sum(ucount != 2)),
        "edges_repeated_same_direction": int(np.sum(dcount != 1)),
        "volume_m3": vol,
        "watertight": bool(np.all(ucount == 2) and np.all(dcount == 1) and degenerate == 0 and vol > 0),
    }


def write_stl(theta, path, space: DesignSpace = REAR_WING, model_geometry: WingGeometry = WingGeometry(),
              binary: bool = True) -> Path:
    """Write the wing of design ``theta`` (mainplane, flaps, endplates) as one STL file [m].

    Binary STL by default (``binary=False``: ASCII, one ``solid`` per body).
    """
    path = Path(path)
    meshes = wing_meshes(theta, space, model_geometry)
    if binary:
        tris = np.concatenate([m.triangles for m in meshes]).astype(np.float32)
        normals = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
        normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-30)
        rec = np.zeros(len(tris), dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
        rec["n"], rec["v"] = normals, tris
        header = b"winglap rear wing: " + b", ".join(m.name.encode() for m in meshes)
        with path.open("wb") as fh:
            fh.write(header[:80].ljust(80, b" "))
            fh.write(struct.pack("<I", len(tris)))
            fh.write(rec.tobytes())
    else:
        lines = []
        for m in meshes:
            t = m.triangles
            nrm = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
            nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-30)
            lines.append(f"solid {m.name}")
            for n_, tri in zip(nrm, t):
                lines.append(f"  facet normal {n_[0]:.6e} {n_[1]:.6e} {n_[2]:.6e}\n    outer loop")
                lines.extend(f"      vertex {v[0]:.9e} {v[1]:.9e} {v[2]:.9e}" for v in tri)
                lines.append("    endloop\n  endfacet")
            lines.append(f"endsolid {m.name}")
        path.write_text("\n".join(lines) + "\n")
    return path


def read_stl(path) -> np.ndarray:
    """Triangles (m, 3, 3) of a binary or ASCII STL file."""
    data = Path(path).read_bytes()
    if data[:5] == b"solid" and b"facet" in data[:400]:
        verts = [list(map(float, ln.split()[1:4])) for ln in data.decode().splitlines()
                 if ln.strip().startswith("vertex")]
        return np.array(verts).reshape(-1, 3, 3)
    n = struct.unpack("<I", data[80:84])[0]
    rec = np.frombuffer(data[84:84 + 50 * n], dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
    return rec["v"].astype(float)
