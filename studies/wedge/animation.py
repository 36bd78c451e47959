"""Animation of the wedge's outer optimisation loop: the rear wing morphing from baseline to optimum.

    python -m studies.animation wedge-out/wedge.npz wedge-out      (MP4 + GIF into wedge-out/)

:func:`render_animation` takes the results file (:func:`ocp.wedge_results.load_wedge`)
and writes an H.264 MP4 (through imageio-ffmpeg, streamed frame by frame) and
a smaller GIF (Pillow).  One frame shows:

* a side view of a stylised 2022-style car (floor, nose, chassis, sidepod,
  airbox, wheels) with the rear wing at scale at the back: the root section of
  the three elements, the tip section behind it (moved aft by the sweep and up
  by the dihedral) and the endplate;
* the root section magnified: mainplane, flap1 and flap2 at their incidences,
  the Gurney tab at the trailing edge of flap2, the tip section (twist and
  washout) dashed and the baseline section faint;
* the planform seen from above (span, sweep, element chords projected with the
  spanwise twist and washout), the baseline planform as a faint outline;
* the lap-time clock (interpolated along the history, 3 decimals), its gain
  over the baseline, the current CLA/CDA, the iteration k / N, a small
  lap-time-vs-iteration plot with a moving dot and the 15 design variables as
  bars on their bounds (baseline ticked).

Geometry follows ``aero/vlm.py`` (:func:`aero.vlm.wing_elements`: mainplane
incidence = AoA, flap1 = AoA + flap1, flap2 = flap1 + flap2, chords 1, 0.45,
0.30 x chord, slot gaps and overlaps) and ``aero/geometry.py`` (the section
shape :func:`aero.geometry.section_2d`, element thicknesses, twist/washout
rotation about the mainplane leading edge, sweep and dihedral offsets).

Timeline: the history rows are key frames; between two rows the design, lap
time, CLA and CDA move with an ease-in/ease-out (smoothstep) blend, every row
getting the same time, so ``duration_s`` is filled whatever the number of
iterations; the first and the last key frame are held for one second.  If the
last history row is not the optimum (``theta_opt``; a line search can end on a
worse trial) a final key frame moves back to the optimal row, so the clock
always ends at ``lap_opt``; likewise a baseline key frame is put first if the
history does not start at ``theta_init``.

Rendering reuses one :class:`~matplotlib.figure.Figure` on a ``FigureCanvasAgg``:
the static parts (car body, axes, labels) are drawn once and kept as a
background; every frame restores it, moves the artists (``set_verts``,
``set_data``, ``set_xy``) and draws only those (blitting), pastes the changing
numbers from glyph sprites (:class:`_SpriteFont`: matplotlib 3.11 spends ~5-10 ms
laying out and rasterising each changing string; the sprites are matplotlib's
own glyph pixels) and hands ``buffer_rgba`` to the writers.  The held frames
are drawn once.  At 1280x720 a frame draws in ~25-30 ms on one core; the whole
24 s clip (720 frames, MP4 + GIF) takes ~40 s on two cores, where libx264
(preset :data:`X264_PRESET`) and the GIF quantisation share the time.
"""
from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Mapping, Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import PolyCollection
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Polygon

from winglap.aero import vlm
from winglap.aero.design import REAR_WING, DesignSpace
from winglap.aero.geometry import WingGeometry, section_2d

__all__ = [
    "FrameState", "Keyframes", "ease", "frame_states", "keyframes", "main", "planform_outlines",
    "render_animation", "rotate_section", "tip_offset", "tip_tau", "wing_section",
]

log = logging.getLogger(__name__)

SPACE: DesignSpace = REAR_WING
GEOM = WingGeometry()
ELEMENT_NAMES = ("mainplane", "flap1", "flap2")
ELEMENT_COLOURS = ("#1f5fa8", "#e07b00", "#2b9a48")
BASE_COLOUR = "#9aa0a6"
CAR_COLOUR = "#2c3139"
BG_COLOUR = "#f6f6f3"
X_REAR_WING = 3.85  # m: root leading edge of the mainplane behind the front axle (side view)
WHEELBASE = 3.60  # m
WHEEL_R, RIM_R = 0.36, 0.23  # m: 18-inch rims
SHORT_NAMES = {
    "chord": "chord", "span": "span", "sweep_deg": "sweep", "twist_deg": "twist",
    "flap1_deg": "flap1", "flap2_deg": "flap2", "dihedral_deg": "dihedral",
    "endplate_camber_1": "endpl. camber 1", "endplate_camber_2": "endpl. camber 2",
    "gurney_mm": "gurney", "wing_AoA_deg": "AoA", "boundary_layer_trip_x": "BL trip x",
    "leading_edge_radius_mult": "LE radius", "trailing_edge_thickness_mm": "TE thickness",
    "tip_washout_deg": "tip washout",
}
# libx264 preset: "medium" (ffmpeg's default) encodes 1280x720 at ~17 frames/s on two cores and
# becomes the bottleneck; "veryfast" ~40 frames/s for a file ~3 % larger at the same CRF (quality 7).
X264_PRESET = "veryfast"
# Pillow quantizer of the GIF frames: 2 = fast octree (~7 ms a 640x360 frame; median cut ~80 ms)
GIF_QUANTIZER = 2
UNIT_FMT = {"m": "{:.3f} m", "mm": "{:4.1f} mm", "deg": "{:+5.1f}°", "-": "{:.3f}"}


# ----------------------------------------------------------------------------
# key frames and timeline
# ----------------------------------------------------------------------------
@dataclass(frozen=True)
class Keyframes:
    """The states the animation passes through (one per history row, plus baseline/optimum if needed).

    design (K, 15) in REAR_WING order; lap, cla, cda (K,) (NaN: not in the
    results); x (K,) position on the lap-time plot's iteration axis; label (K,)
    what the frame is ("iteration 3 / 22", "optimum = iteration 21 / 22").
    n_iter: the number of history rows; lap_history / x_history for the plot.
    """

    design: np.ndarray
    lap: np.ndarray
    cla: np.ndarray
    cda: np.ndarray
    x: np.ndarray
    label: tuple[str, ...]
    n_iter: int
    lap_history: np.ndarray
    lap_init: float
    lap_opt: float

    def __len__(self) -> int:
        return len(self.lap)


def _design_matrix(results: Mapping, key: str) -> np.ndarray:
    """``results[key]`` (rows or one vector) reordered to REAR_WING; unknown names dropped, missing = baseline."""
    a = np.atleast_2d(np.asarray(results[key], dtype=float))
    names = [str(n) for n in np.asarray(results.get("design_names", SPACE.names)).reshape(-1)]
    if a.shape[1] != len(names):
        raise ValueError(f"results[{key!r}] has {a.shape[1]} columns but design_names has {len(names)}")
    out = np.tile(SPACE.baseline, (a.shape[0], 1))
    for j, n in enumerate(SPACE.names):
        if n in names:
            out[:, j] = a[:, names.index(n)]
    return np.clip(out, SPACE.low, SPACE.high)


def _same_design(a: np.ndarray, b: np.ndarray) -> bool:
    return bool(np.all(np.abs(a - b) <= 1e-9 * (SPACE.high - SPACE.low)))


def keyframes(results: Mapping) -> Keyframes:
    """Key frames of the animation from a results dict (see the module docstring)."""
    D = _design_matrix(results, "design_history")
    n = D.shape[0]
    if n < 1:
        raise ValueError("results have an empty design_history")
    hist = {}
    for k in ("lap_history", "cla_history", "cda_history"):
        v = np.asarray(results[k], dtype=float).reshape(-1)
        if v.shape != (n,):
            raise ValueError(f"results[{k!r}] has {v.size} entries, design_history has {n} rows")
        hist[k] = v
    lap, cla, cda = hist["lap_history"], hist["cla_history"], hist["cda_history"]
    rows = [(D[i], lap[i], cla[i], cda[i], float(i + 1), f"iteration {i + 1} / {n}") for i in range(n)]
    lap_init = float(results["lap_init"]) if "lap_init" in results else float(lap[0])
    if "theta_init" in results:
        th0 = _design_matrix(results, "theta_init")[0]
        if not _same_design(th0, D[0]):
            rows.insert(0, (th0, lap_init, math.nan, math.nan, 0.0, "baseline"))
    best = int(np.argmin(lap))
    lap_opt = float(results["lap_opt"]) if "lap_opt" in results else float(lap[best])
    if "theta_opt" in results:
        th = _design_matrix(results, "theta_opt")[0]
        if not _same_design(th, D[-1]):
            match = [i for i in range(n) if _same_design(th, D[i])]
            if match:
                j = match[-1]
                rows.append((D[j], lap[j], cla[j], cda[j], float(j + 1), f"optimum = iteration {j + 1} / {n}"))
            else:
                rows.append((th, lap_opt, math.nan, math.nan, float(n + 1), "optimum"))
    elif best != n - 1:
        rows.append((D[best], lap[best], cla[best], cda[best], float(best + 1),
                     f"optimum = iteration {best + 1} / {n}"))
    if rows[-1][5] == f"iteration {n} / {n}":  # the history ends on the optimum
        rows[-1] = rows[-1][:5] + (f"optimum = iteration {n} / {n}",)
    return Keyframes(
        design=np.array([r[0] for r in rows]), lap=np.array([r[1] for r in rows], float),
        cla=np.array([r[2] for r in rows], float), cda=np.array([r[3] for r in rows], float),
        x=np.array([r[4] for r in rows], float), label=tuple(r[5] for r in rows), n_iter=n,
        lap_history=lap.copy(), lap_init=lap_init, lap_opt=lap_opt,
    )


def ease(f):
    """Smoothstep 3 f^2 - 2 f^3: 0 -> 0, 1 -> 1, zero slope at both ends."""
    f = np.clip(f, 0.0, 1.0)
    return f * f * (3.0 - 2.0 * f)


@dataclass(frozen=True)
class FrameState:
    """What one frame shows: design (15,), lap, cla, cda, plot x, label, u (key-frame coordinate)."""

    design: np.ndarray
    lap: float
    cla: float
    cda: float
    x: float
    label: str
    u: float


def _blend(a, b, w):
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        return a if w < 0.5 else b
    return (1.0 - w) * a + w * b


def frame_states(kf: Keyframes, n_frames: int, fps: float) -> list[FrameState]:
    """The state of every frame: hold one second, ease through the key frames, hold one second.

    The holds shrink to a quarter of the frames each for very short clips.
    Each gap between key frames gets the same number of frames.
    """
    if n_frames < 1:
        raise ValueError("need at least one frame")
    K = len(kf)
    hold = int(min(round(fps), n_frames // 4))
    n_move = n_frames - 2 * hold
    out = []
    for i in range(n_frames):
        if K == 1 or i < hold:
            u = 0.0
        elif i >= hold + n_move:
            u = float(K - 1)
        else:
            m = i - hold
            u = (K - 1) * (m / (n_move - 1) if n_move > 1 else 1.0)
        s = min(int(math.floor(u)), max(K - 2, 0))
        w = float(ease(u - s)) if K > 1 else 0.0
        t = min(s + 1, K - 1)
        out.append(FrameState(
            design=_blend(kf.design[s], kf.design[t], w), lap=float(_blend(kf.lap[s], kf.lap[t], w)),
            cla=float(_blend(kf.cla[s], kf.cla[t], w)), cda=float(_blend(kf.cda[s], kf.cda[t], w)),
            x=float(_blend(kf.x[s], kf.x[t], w)), label=kf.label[t if w >= 0.5 else s], u=u,
        ))
    return out


# ----------------------------------------------------------------------------
# wing geometry for the drawing (side-view frame: x aft, z up, from the root LE of the mainplane)
# ----------------------------------------------------------------------------
def _unit_sections(d: Mapping[str, float], n: int) -> list[np.ndarray]:
    te = 1e-3 * float(d["trailing_edge_thickness_mm"])
    le = float(d["leading_edge_radius_mult"])
    loops = []
    for i, cf in enumerate(GEOM.chord_fractions):
        c = cf * float(d["chord"])
        up, lo = section_2d(GEOM.camber[i], GEOM.thickness[i], te / c, le, n)
        loops.append(np.concatenate([up[::-1], lo[1:]], axis=0))  # upper TE -> LE -> lower TE
    return loops


def wing_section(design, *, tau: float = 0.0, n: int = 32) -> dict:
    """Element outlines and Gurney of a design's section in the side-view frame [m].

    x aft, z up (away from the ground), origin at the root leading edge of the
    mainplane.  ``tau`` [rad] rotates the whole stack about that leading edge
    as the spanwise twist/washout does (the root section: 0).  Returns
    ``{"elements": [(2n+1, 2)] * 3, "gurney": (2, 2), "le": [(2,)] * 3,
    "incidence_deg": [3]}`` -- the Gurney from the pressure-side trailing edge
    of flap2, normal to its chord, ``gurney_mm`` long.
    """
    d = SPACE.unpack(np.asarray(design, dtype=float))
    els = vlm.wing_elements({k: float(v) for k, v in d.items()})
    loops = _unit_sections(d, n)

    def place(e, pts):  # unit-chord local (x, z: +z = suction side) -> side view
        a = float(e.incidence)
        ca_, sa = math.cos(a), math.sin(a)
        c = float(e.chord)
        xl = float(e.x_le) + c * (pts[:, 0] * ca_ + pts[:, 1] * sa)  # lift frame (z towards the ground)
        zl = float(e.z_le) + c * (-pts[:, 0] * sa + pts[:, 1] * ca_)
        return np.column_stack([xl, -zl])

    e = els[-1]
    te_lower = loops[-1][-1]  # pressure side of the trailing edge
    h = 1e-3 * float(d["gurney_mm"]) / float(e.chord)
    root = {"elements": [place(e_, lp) for e_, lp in zip(els, loops)],
            "gurney": place(e, np.array([te_lower, te_lower + np.array([0.0, -h])])),
            "le": [place(e_, np.zeros((1, 2)))[0] for e_ in els],
            "incidence_deg": [math.degrees(float(e_.incidence)) for e_ in els]}
    return rotate_section(root, tau) if tau else root


def _rot(pts: np.ndarray, tau: float) -> np.ndarray:
    """Rotate side-view points (x aft, z up) about the origin by ``tau`` (positive: trailing edge up)."""
    ct, st = math.cos(tau), math.sin(tau)
    return np.column_stack([pts[:, 0] * ct - pts[:, 1] * st, pts[:, 0] * st + pts[:, 1] * ct])


def rotate_section(sec: dict, tau: float) -> dict:
    """A :func:`wing_section` twisted by ``tau`` [rad] about the mainplane leading edge (as aero/geometry.py)."""
    return {"elements": [_rot(p, tau) for p in sec["elements"]], "gurney": _rot(sec["gurney"], tau),
            "le": [_rot(np.asarray(p)[None, :], tau)[0] for p in sec["le"]],
            "incidence_deg": [a + math.degrees(tau) for a in sec["incidence_deg"]]}


def tip_tau(design) -> float:
    """Incidence change of the tip section [rad]: twist - washout (eta = 1 in aero/geometry.py)."""
    d = SPACE.unpack(np.asarray(design, dtype=float))
    return math.radians(float(d["twist_deg"]) - float(d["tip_washout_deg"]))


def tip_offset(design) -> tuple[float, float]:
    """(aft, up) displacement of the tip section from the root [m]: sweep and dihedral."""
    d = SPACE.unpack(np.asarray(design, dtype=float))
    half = 0.5 * float(d["span"])
    return half * math.tan(math.radians(float(d["sweep_deg"]))), half * math.tan(math.radians(float(d["dihedral_deg"])))


def planform_outlines(design, *, n_span: int = 25, n: int = 16, root: dict | None = None) -> list[np.ndarray]:
    """Plan-view outline of each element, (2 n_span, 2) of (y, x) [m]: y to the right, x aft.

    Every spanwise station's section (twisted by twist |eta| - washout eta^2
    about the mainplane leading edge, moved aft by the sweep) projected on the
    ground: its leading- and trailing-edge x; the outline runs along the
    leading edge from the left tip to the right and back along the trailing edge.
    ``root``: the design's :func:`wing_section` if already computed.
    """
    d = SPACE.unpack(np.asarray(design, dtype=float))
    eta = np.linspace(-1.0, 1.0, n_span)
    tau = math.radians(float(d["twist_deg"])) * np.abs(eta) - math.radians(float(d["tip_washout_deg"])) * eta**2
    half = 0.5 * float(d["span"])
    y = half * eta
    shift = half * np.abs(eta) * math.tan(math.radians(float(d["sweep_deg"])))
    root = (root or wing_section(design, n=n))["elements"]
    outs = []
    for pts in root:
        x, z_up = pts[:, 0], pts[:, 1]
        zl = -z_up  # back to the lift frame for the rotation
        X = x[None, :] * np.cos(tau)[:, None] + zl[None, :] * np.sin(tau)[:, None] + shift[:, None]
        le, te = X.min(axis=1), X.max(axis=1)
        outs.append(np.column_stack([np.concatenate([y, y[::-1]]), np.concatenate([le, te[::-1]])]))
    return outs


def _endplate(design, tip: dict | None = None) -> np.ndarray:
    """Side-view outline of the endplate around the tip section stack (aero/geometry.py margins)."""
    d = SPACE.unpack(np.asarray(design, dtype=float))
    c = float(d["chord"])
    sec = tip or wing_section(design, tau=tip_tau(design), n=12)
    dx, dz = tip_offset(design)
    pts = np.concatenate(sec["elements"] + [sec["gurney"]]) + np.array([dx, dz])
    x0, x1 = pts[:, 0].min() - GEOM.endplate_margin_x[0] * c, pts[:, 0].max() + GEOM.endplate_margin_x[1] * c
    z0, z1 = pts[:, 1].min() - GEOM.endplate_margin_z[0] * c, pts[:, 1].max() + GEOM.endplate_margin_z[1] * c
    r = 0.25 * c
    return np.array([[x0, z0 + r], [x0 + r, z0], [x1, z0], [x1, z1], [x0 + 0.6 * r, z1], [x0, z1 - 0.6 * r]])


# ----------------------------------------------------------------------------
# the car silhouette (side view, x aft from the front axle, z up from the ground) [m]
# ----------------------------------------------------------------------------
def _car_parts() -> list[tuple[np.ndarray, dict]]:
    body = np.array([
        (-1.02, 0.19), (-0.70, 0.25), (-0.20, 0.36), (0.35, 0.47), (0.95, 0.60), (1.15, 0.63),
        (1.30, 0.61), (1.68, 0.63), (1.80, 0.90), (1.92, 0.97), (2.18, 0.96), (2.55, 0.82),
        (3.05, 0.64), (3.55, 0.50), (3.88, 0.44), (3.92, 0.34), (3.70, 0.22), (3.30, 0.13),
        (0.70, 0.12), (0.20, 0.15), (-0.45, 0.15), (-1.00, 0.15),
    ])
    sidepod = np.array([
        (1.30, 0.14), (1.38, 0.50), (1.47, 0.57), (1.75, 0.59), (2.45, 0.52), (3.00, 0.40),
        (3.35, 0.26), (3.45, 0.14),
    ])
    floor = np.array([(0.55, 0.040), (3.25, 0.040), (3.95, 0.20), (3.98, 0.245), (3.35, 0.10), (0.55, 0.085)])
    front_wing = np.array([(-1.22, 0.075), (-0.52, 0.075), (-0.42, 0.23), (-0.50, 0.27), (-0.80, 0.15),
                           (-1.22, 0.12)])
    fw_endplate = np.array([(-1.20, 0.06), (-0.70, 0.06), (-0.62, 0.30), (-1.10, 0.30)])
    beam = np.array([(3.92, 0.40), (4.20, 0.43), (4.22, 0.46), (3.94, 0.45)])
    halo = np.array([(1.12, 0.64), (1.30, 0.80), (1.52, 0.82), (1.70, 0.74)])
    c, dark = CAR_COLOUR, "#1b1e23"
    return [
        (floor, dict(fc=dark, ec="none", zorder=2)),
        (front_wing, dict(fc="#3d4450", ec=dark, lw=0.6, zorder=3)),
        (fw_endplate, dict(fc="#3d4450", ec=dark, lw=0.6, alpha=0.6, zorder=3)),
        (body, dict(fc=c, ec=dark, lw=0.8, zorder=3)),
        (sidepod, dict(fc="#424955", ec=dark, lw=0.6, zorder=4)),
        (beam, dict(fc="#424955", ec=dark, lw=0.6, zorder=3)),
        (halo, dict(closed=False, fill=False, ec=dark, lw=2.5, zorder=5)),
    ]


# ----------------------------------------------------------------------------
# fast text: monospace glyph sprites rendered once by matplotlib, composited per frame
# ----------------------------------------------------------------------------
MONO = "DejaVu Sans Mono"


class _SpriteFont:
    """Glyphs of one monospace font, rendered once by matplotlib's Agg text path, pasted with numpy.

    Drawing a changing string through matplotlib costs ~5-10 ms (layout and
    per-glyph FreeType rendering on every draw); the animation's numbers change
    every frame.  Here every character is rendered once (on a sprite sheet,
    each at a known baseline point), cropped, and composited at its pen
    position: the same pixels as matplotlib's for a monospace font (to the
    rounding of the pen position to whole pixels).
    """

    def __init__(self, size_pt: float, dpi: float, weight: str = "normal"):
        from matplotlib.backends.backend_agg import RendererAgg
        from matplotlib.font_manager import FontProperties

        self.prop = FontProperties(family=MONO, size=size_pt, weight=weight)
        self.dpi = dpi
        probe = RendererAgg(8, 8, dpi)
        w20, _, _ = probe.get_text_width_height_descent("0" * 20, self.prop, ismath=False)
        _, h, d = probe.get_text_width_height_descent("lp", self.prop, ismath=False)
        self.advance = w20 / 20.0
        self.ascent, self.descent = h - d, d  # of "lp", as matplotlib lays out lines
        self.line = 1.2 * h  # matplotlib's default linespacing
        self.glyphs: dict[str, tuple[np.ndarray, int, int]] = {" ": (np.zeros((0, 0), np.float32), 0, 0)}
        self._masks: dict[tuple, tuple[np.ndarray, int, int]] = {}
        self._add("0123456789.,:;+-−=()/%|°²→·Δ abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ_")

    def _add(self, chars: str) -> None:
        from matplotlib.backends.backend_agg import RendererAgg

        chars = "".join(sorted({c for c in chars if c not in self.glyphs}))
        if not chars:
            return
        adv = self.advance
        x0 = int(math.ceil(2 * adv))
        base = int(math.ceil(2 * (self.ascent + self.descent))) + 4
        W = int(math.ceil(x0 + 2 * adv * len(chars) + 3 * adv))
        H = 2 * base
        r = RendererAgg(W, H, self.dpi)
        gc = r.new_gc()
        gc.set_foreground("white")
        r.draw_text(gc, x0, base, " ".join(chars), self.prop, 0.0)  # (x, y): baseline-left, y downwards
        gc.restore()
        alpha = np.asarray(r.buffer_rgba())[:, :, 3].astype(np.float32) / 255.0
        for i, ch in enumerate(chars):
            ax_ = x0 + 2 * i * adv
            c0, c1 = int(math.floor(ax_ - 0.5 * adv)), int(math.ceil(ax_ + 1.5 * adv))
            cell = alpha[:, c0:c1]
            rows = np.flatnonzero(cell.max(axis=1) > 0)
            cols = np.flatnonzero(cell.max(axis=0) > 0)
            if rows.size == 0:
                self.glyphs[ch] = (np.zeros((0, 0), np.float32), 0, 0)
                continue
            m = cell[rows[0]:rows[-1] + 1, cols[0]:cols[-1] + 1].copy()
            self.glyphs[ch] = (m, c0 + int(cols[0]) - int(round(ax_)), int(rows[0]) - base)

    def width(self, s: str) -> float:
        return max((len(line) for line in s.split("\n")), default=0) * self.advance

    def mask(self, s: str, ha: str = "left", va: str = "baseline") -> tuple[np.ndarray, int, int]:
        """Coverage (h, w) of ``s`` and the (column, row) of its top-left relative to the anchor point."""
        key = (s, ha, va)
        hit = self._masks.get(key)
        if hit is not None:
            return hit
        self._add(s.replace("\n", ""))
        lines = s.split("\n")
        block = self.ascent + self.descent + (len(lines) - 1) * self.line
        top = {"top": 0.0, "center": -0.5 * block, "bottom": -block, "baseline": -self.ascent}[va]
        pieces = []
        for k, line in enumerate(lines):
            w = len(line) * self.advance
            x_left = {"left": 0.0, "center": -0.5 * w, "right": -w}[ha]
            baseline = int(round(top + self.ascent + k * self.line))
            for i, ch in enumerate(line):
                m, dx, dy = self.glyphs[ch]
                if m.size:
                    pieces.append((m, int(round(x_left + i * self.advance)) + dx, baseline + dy))
        if not pieces:
            hit = (np.zeros((0, 0), np.float32), 0, 0)
        else:
            c0 = min(p[1] for p in pieces)
            r0 = min(p[2] for p in pieces)
            c1 = max(p[1] + p[0].shape[1] for p in pieces)
            r1 = max(p[2] + p[0].shape[0] for p in pieces)
            M = np.zeros((r1 - r0, c1 - c0), np.float32)
            for m, c, r in pieces:
                sub = M[r - r0:r - r0 + m.shape[0], c - c0:c - c0 + m.shape[1]]
                np.maximum(sub, m, out=sub)
            hit = (M[:, :, None], c0, r0)
        if len(self._masks) > 4096:
            self._masks.clear()
        self._masks[key] = hit
        return hit

    def draw(self, buf: np.ndarray, s: str, x: float, y: float, colour, ha: str = "left", va: str = "baseline") -> None:
        """Composite ``s`` into ``buf`` (h, w, 4 uint8) at pixel (x right, y down) with the given alignment."""
        if not s:
            return
        M, dc, dr = self.mask(s, ha, va)
        if M.size == 0:
            return
        c0, r0 = int(round(x)) + dc, int(round(y)) + dr
        r1, c1 = r0 + M.shape[0], c0 + M.shape[1]
        Hb, Wb = buf.shape[:2]
        if r0 < 0 or c0 < 0 or r1 > Hb or c1 > Wb:  # clip at the canvas edge
            rr0, cc0, rr1, cc1 = max(r0, 0), max(c0, 0), min(r1, Hb), min(c1, Wb)
            if rr0 >= rr1 or cc0 >= cc1:
                return
            M = M[rr0 - r0:rr1 - r0, cc0 - c0:cc1 - c0]
            r0, r1, c0, c1 = rr0, rr1, cc0, cc1
        reg = buf[r0:r1, c0:c1, :3]
        rgb = np.asarray(colour, np.float32)[:3] * 255.0
        reg[...] = (reg + (rgb - reg) * M + 0.5).astype(np.uint8)


class _TextSlot:
    """A dynamic text at a fixed place: a string and colour set per frame, drawn with a :class:`_SpriteFont`."""

    def __init__(self, font: _SpriteFont, x: float, y: float, ha: str = "left", va: str = "baseline",
                 colour="#222222"):
        from matplotlib.colors import to_rgb

        self.font, self.x, self.y, self.ha, self.va = font, x, y, ha, va
        self._to_rgb = to_rgb
        self.text, self.colour = "", to_rgb(colour)

    def set(self, text: str, colour=None) -> None:
        self.text = text
        if colour is not None:
            self.colour = self._to_rgb(colour)

    def draw(self, buf: np.ndarray) -> None:
        self.font.draw(buf, self.text, self.x, self.y, self.colour, self.ha, self.va)


# ----------------------------------------------------------------------------
# the figure
# ----------------------------------------------------------------------------
def _bbox(points: Sequence[np.ndarray], pad: float) -> tuple[float, float, float, float]:
    P = np.concatenate(points)
    x0, y0 = P.min(axis=0)
    x1, y1 = P.max(axis=0)
    px, py = pad * (x1 - x0), pad * (y1 - y0)
    return x0 - px, x1 + px, y0 - py, y1 + py


def _fit_equal(ax, xlim, ylim, *, anchor_y: str = "center") -> None:
    """Limits containing xlim/ylim with equal aspect filling the axes box (the short side grows)."""
    fig = ax.figure
    bb = ax.get_position()
    W, H = bb.width * fig.get_figwidth(), bb.height * fig.get_figheight()
    dx, dy = xlim[1] - xlim[0], ylim[1] - ylim[0]
    if dx / dy > W / H:
        dy2 = dx * H / W
        if anchor_y == "bottom":
            ylim = (ylim[0], ylim[0] + dy2)
        else:
            c = 0.5 * (ylim[0] + ylim[1])
            ylim = (c - 0.5 * dy2, c + 0.5 * dy2)
    else:
        dx2 = dy * W / H
        c = 0.5 * (xlim[0] + xlim[1])
        xlim = (c - 0.5 * dx2, c + 0.5 * dx2)
    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    ax.set_aspect("equal", adjustable="box")
    ax.set_autoscale_on(False)


def _panel(ax) -> None:
    ax.set_facecolor("white")
    for s in ax.spines.values():
        s.set_color("#c8c8c4")
    ax.set_xticks([])
    ax.set_yticks([])


class _Scene:
    """One figure with every artist; :meth:`frame` moves them to a state and blits.

    Static parts are drawn once into ``background``; a frame restores it,
    draws the moving patches and lines (``animated``) with matplotlib and
    composites the changing texts from glyph sprites.
    """

    def __init__(self, kf: Keyframes, size: tuple[int, int], title: str):
        w, h = size
        self.size = (w, h)
        fig_w = 12.8
        self.fig = fig = Figure(figsize=(fig_w, fig_w * h / w), dpi=w / fig_w, facecolor=BG_COLOUR)
        self.canvas = FigureCanvasAgg(fig)
        self.kf = kf
        self.dyn: list = []
        self.slots: list[_TextSlot] = []
        self._fonts: dict[tuple, _SpriteFont] = {}
        base = SPACE.baseline
        all_designs = list(kf.design) + [base]

        fig.text(0.015, 0.962, "winglap", fontsize=17, weight="bold", color="#222", va="center")
        fig.text(0.105, 0.962, title, fontsize=11, color="#555", va="center")

        # ---- side view of the car ------------------------------------------------
        ax = self.ax_side = fig.add_axes((0.005, 0.455, 0.615, 0.47))
        ax.axis("off")
        _fit_equal(ax, (-1.32, 4.92), (-0.10, 1.20), anchor_y="bottom")
        ax.fill_between([-3, 8], [-1, -1], [0, 0], color="#e4e4df", zorder=0)
        ax.axhline(0.0, color="#7d7d78", lw=1.2, zorder=1)
        for poly, kw in _car_parts():
            closed = kw.pop("closed", True)
            ax.add_patch(Polygon(poly, closed=closed, **kw))
        for xc in (0.0, WHEELBASE):
            ax.add_patch(Circle((xc, WHEEL_R), WHEEL_R, fc="#15171a", ec="#000", lw=0.8, zorder=6))
            ax.add_patch(Circle((xc, WHEEL_R), RIM_R, fc="#3a3f47", ec="#6b717a", lw=1.0, zorder=7))
            ax.add_patch(Circle((xc, WHEEL_R), 0.05, fc="#b8bcc2", ec="none", zorder=8))
        ax.add_patch(Circle((1.50, 0.70), 0.105, fc="#e8c547", ec="#1b1e23", lw=0.8, zorder=4))  # helmet
        self.side_pylon, = ax.plot([], [], color="#1b1e23", lw=3.0, solid_capstyle="butt", zorder=8)
        self._dyn(self.side_pylon)
        self.side_endplate = self._dyn(ax.add_patch(Polygon(np.zeros((3, 2)), fc="#59606b", ec="#1b1e23", lw=0.8,
                                                            alpha=0.30, zorder=9)))
        self.side_tip = self._polys(ax, fc=ELEMENT_COLOURS, ec="none", alpha=0.40, zorder=10)
        self.side_root = self._polys(ax, fc=ELEMENT_COLOURS, ec="#111", lw=0.4, zorder=11)
        self.side_gurney, = ax.plot([], [], color="#111", lw=1.2, zorder=12)
        self._dyn(self.side_gurney)
        ax.text(-1.28, -0.055, "side view to scale: stylised car, rear wing from the design (root section solid, "
                "tip section light, endplate)", fontsize=8, color="#666", va="center")

        # ---- magnified section ---------------------------------------------------
        ax = self.ax_sec = fig.add_axes((0.635, 0.455, 0.355, 0.445))
        _panel(ax)
        secs = [wing_section(th) for th in all_designs]
        tips = [wing_section(th, tau=tip_tau(th)) for th in all_designs]
        x0, x1, y0, y1 = _bbox([p for s in secs + tips for p in s["elements"] + [s["gurney"]]], 0.05)
        span_x = x1 - x0
        x0 -= 0.02 * span_x
        y1 += 0.55 * (y1 - y0)  # room above for the angle list
        _fit_equal(ax, (x0, x1), (y0, y1))
        xl, yl = ax.get_xlim(), ax.get_ylim()
        self.sec_span = (xl[1] - xl[0], yl[1] - yl[0])
        ax.axhline(0.0, color="#bbb", lw=0.8, ls=":", zorder=1)
        ax.annotate("", xy=(xl[0] + 0.13 * self.sec_span[0], 0.0), xytext=(xl[0] + 0.01 * self.sec_span[0], 0.0),
                    arrowprops=dict(arrowstyle="->", color="#888", lw=1.0), zorder=1)
        ax.text(xl[0] + 0.01 * self.sec_span[0], 0.012 * self.sec_span[1], "flow", fontsize=8, color="#888",
                va="bottom")
        b0 = secs[-1]
        for p in b0["elements"]:
            ax.add_patch(Polygon(p, fill=False, ec=BASE_COLOUR, lw=1.0, alpha=0.9, zorder=2))
        ax.plot(*b0["gurney"].T, color=BASE_COLOUR, lw=1.5, zorder=2)
        sb = 0.1 if self.sec_span[0] > 0.3 else 0.05
        xs0, ys0 = xl[1] - 0.03 * self.sec_span[0] - sb, yl[0] + 0.05 * self.sec_span[1]
        ax.plot([xs0, xs0 + sb], [ys0, ys0], color="#555", lw=2.0, solid_capstyle="butt")
        ax.text(xs0 + 0.5 * sb, ys0 + 0.015 * self.sec_span[1], f"{sb * 1000:.0f} mm", ha="center", va="bottom",
                fontsize=8, color="#555")
        ax_side = self.ax_side
        per_m = lambda a: a.get_position().width * fig.get_figwidth() / np.ptp(a.get_xlim())  # noqa: E731
        mag = per_m(ax) / per_m(ax_side)
        ax.set_title(f"root section ×{mag:.1f}  (baseline grey, tip section dashed)", fontsize=9.5, color="#333",
                     pad=3)
        # on the car: a dashed box round the rear wing (every design of the history fits in it)
        wing_pts = [p + np.array([X_REAR_WING, vlm.H_CLEARANCE]) + (tip_offset(th) if k else (0.0, 0.0))
                    for th, s_, t_ in zip(all_designs, secs, tips) for k, sec in enumerate((s_, t_))
                    for p in sec["elements"]]
        bx0, bx1, by0, by1 = _bbox(wing_pts, 0.0)
        m_ = 0.06
        ax_side.add_patch(Polygon([(bx0 - m_, by0 - m_), (bx1 + m_, by0 - m_), (bx1 + m_, by1 + m_),
                                   (bx0 - m_, by1 + m_)], fill=False, ec="#888", lw=0.8, ls=(0, (3, 2)), zorder=2))
        ax_side.text(bx1 + m_, by1 + m_ + 0.03, f"×{mag:.1f} →", ha="right", va="bottom", fontsize=8.5,
                     color="#666")
        self.sec_tip = self._polys(ax, fc="none", ec=ELEMENT_COLOURS, lw=1.0, ls=(0, (4, 2)), zorder=3)
        self.sec_root = self._polys(ax, fc=ELEMENT_COLOURS, ec="#111", lw=0.7, alpha=0.92, zorder=4)
        self.sec_gurney, = ax.plot([], [], color="#111", lw=2.6, solid_capstyle="butt", zorder=5)
        self._dyn(self.sec_gurney)
        self.sec_chord, = ax.plot([], [], color=ELEMENT_COLOURS[0], lw=0.8, ls="--", zorder=3)
        self._dyn(self.sec_chord)

        # ---- plan view -----------------------------------------------------------
        ax = self.ax_plan = fig.add_axes((0.635, 0.05, 0.355, 0.35))
        _panel(ax)
        plans = [planform_outlines(th) for th in all_designs]
        x0, x1, y0, y1 = _bbox([p for pl in plans for p in pl], 0.04)
        c_max = float(np.max(kf.design[:, SPACE.index("chord")]))
        x0, x1 = x0 - 0.06 * (x1 - x0), x1 + 0.06 * (x1 - x0)
        y0 -= 0.12 * c_max
        y1 += 0.28 * (y1 - y0)  # room below (aft) for the caption
        _fit_equal(ax, (x0, x1), (y0, y1))
        ax.invert_yaxis()  # leading edge at the top, flow downwards
        self.plan_lim = (ax.get_xlim(), ax.get_ylim())
        ax.axvline(0.0, color="#ccc", lw=0.6, ls=":", zorder=1)
        ax.set_title("plan view from above  (baseline dashed)", fontsize=9.5, color="#333", pad=3)
        self.plan = self._polys(ax, fc=ELEMENT_COLOURS, ec="#111", lw=0.6, alpha=0.85, zorder=3)
        self.plan_endplates = [self._dyn(ax.plot([], [], color="#59606b", lw=3.0, solid_capstyle="butt",
                                                 zorder=7)[0]) for _ in range(2)]
        self.plan_qc, = ax.plot([], [], color="#ffffff", lw=0.9, ls="--", zorder=7)
        self._dyn(self.plan_qc)
        base_plan = self._polys(ax, fc="none", ec="#555555", lw=1.0, ls=(0, (4, 3)), alpha=0.8, zorder=8)
        base_plan.set_verts(plans[-1])  # drawn over the current planform (static, but in the moving layer)
        (px0, px1), (py1, py0) = self.plan_lim
        ax.annotate("", xy=(px0 + 0.04 * (px1 - px0), py0 + 0.30 * (py1 - py0)),
                    xytext=(px0 + 0.04 * (px1 - px0), py0 + 0.06 * (py1 - py0)),
                    arrowprops=dict(arrowstyle="->", color="#888", lw=1.0))
        ax.text(px0 + 0.055 * (px1 - px0), py0 + 0.10 * (py1 - py0), "flow", fontsize=8, color="#888", va="top")

        # ---- lap time vs iteration ------------------------------------------------
        ax = self.ax_lap = fig.add_axes((0.065, 0.085, 0.30, 0.31))
        ax.set_facecolor("white")
        xs = np.arange(1, kf.n_iter + 1)
        ax.plot(xs, kf.lap_history, "-o", color="#8a8f96", ms=3.0, lw=1.0, zorder=2, label="every solve")
        ax.plot(xs, np.minimum.accumulate(kf.lap_history), "-", color="#1a7f37", lw=1.6, drawstyle="steps-post",
                zorder=3, label="best so far")
        ax.axhline(kf.lap_init, color="#bbb", lw=0.8, ls=":", zorder=1)
        j = int(np.argmin(kf.lap_history))
        ax.plot([j + 1], [kf.lap_history[j]], "*", color="#1a7f37", ms=11, zorder=4, label="optimum")
        lo = float(np.nanmin(np.r_[kf.lap, kf.lap_history]))
        hi = float(np.nanmax(np.r_[kf.lap, kf.lap_history]))
        pad = 0.08 * max(hi - lo, 1e-3)
        ax.set_ylim(lo - pad, hi + pad)
        ax.set_xlim(min(0.5, kf.x.min() - 0.5), max(kf.n_iter + 0.5, kf.x.max() + 0.5))
        ax.set_autoscale_on(False)
        ax.set_xlabel("outer-loop iteration (OCP solve)", fontsize=9)
        ax.set_ylabel("lap time [s]", fontsize=9)
        ax.tick_params(labelsize=8)
        if kf.n_iter <= 12:
            ax.set_xticks(xs)
        else:
            ax.xaxis.get_major_locator().set_params(integer=True)
        ax.grid(alpha=0.3, lw=0.5)
        ax.legend(fontsize=7.5, loc="upper right", frameon=False)
        self.lap_vline = self._dyn(ax.axvline(1.0, color="#d62728", lw=0.8, alpha=0.5, zorder=1))
        self.lap_dot, = ax.plot([], [], "o", ms=9, mfc="#d62728", mec="white", mew=1.5, zorder=6)
        self._dyn(self.lap_dot)

        # ---- design variables on their bounds --------------------------------------
        ax = self.ax_bars = fig.add_axes((0.475, 0.085, 0.085, 0.31))
        ax.set_facecolor("white")
        n = len(SPACE)
        yy = np.arange(n)[::-1]
        ax.set_xlim(0, 1)
        ax.set_ylim(-0.6, n - 0.4)
        ax.set_yticks(yy, [SHORT_NAMES.get(nm, nm) for nm in SPACE.names], fontsize=7.5)
        ax.set_xticks([0, 1], ["low", "high"], fontsize=7)
        ax.tick_params(length=0, pad=2)
        for s in ax.spines.values():
            s.set_color("#c8c8c4")
        ax.barh(yy, np.ones(n), height=0.62, color="#eeeeea", zorder=1)
        ax.set_title("design on its bounds  (| baseline)", fontsize=8.5, color="#333", pad=3, loc="right")
        self.bar_y = yy
        self.bars = self._polys(ax, fc="#5a7fb0", ec="none", zorder=2)
        self._dyn(ax.plot(SPACE.normalise(base), yy, "|", color="#222", ms=8, mew=1.2, zorder=4)[0])

        # ---- static drawing, then the places of the dynamic texts ------------------------
        self.canvas.draw()
        self.background = self.canvas.copy_from_bbox(fig.bbox)
        buf_w, buf_h = self.canvas.get_width_height()
        if (buf_w, buf_h) != (w, h):
            raise RuntimeError(f"figure renders {buf_w}x{buf_h}, expected {w}x{h}")
        self.H = h

        def px(tr, x, y):  # display (y up) -> pixel (y down)
            X, Y = tr.transform((x, y))
            return float(X), float(h - Y)

        ftr = fig.transFigure
        self.t_iter = self._slot(17, "bold", *px(ftr, 0.612, 0.865), ha="right", va="center", colour="#222")
        self.t_lap_label = self._slot(10, "normal", *px(ftr, 0.02, 0.905), va="center", colour="#666")
        self.t_lap = self._slot(30, "bold", *px(ftr, 0.02, 0.855), va="center", colour="#111")
        self.t_delta = self._slot(12, "normal", *px(ftr, 0.02, 0.790), va="center", colour="#1a7f37")
        self.t_aero = self._slot(12, "normal", *px(ftr, 0.02, 0.748), va="center", colour="#222")
        self.t_lap_label.set("lap time (interpolated along the outer-loop history)")
        atr = self.ax_sec.transAxes
        self.sec_list = [self._slot(9.5, "bold", *px(atr, 0.02, 0.965 - 0.07 * i), va="top", colour=c)
                         for i, c in enumerate(ELEMENT_COLOURS + ("#111111", "#444444"))]
        ptr = self.ax_plan.transAxes
        self.plan_info = self._slot(9, "normal", *px(ptr, 0.02, 0.03), va="bottom", colour="#333")
        btr = self.ax_bars.transData
        x_val = float(self.ax_bars.transAxes.transform((1.05, 0))[0])
        self.bar_vals = [self._slot(7.2, "normal", x_val, h - float(btr.transform((0, y))[1]), va="center",
                                    colour="#333") for y in yy]

    def _dyn(self, artist):
        artist.set_animated(True)
        self.dyn.append(artist)
        return artist

    def _polys(self, ax, **kw) -> PolyCollection:
        """A moving group of polygons (one draw call); ``set_verts`` per frame."""
        kw.setdefault("zorder", 3)
        return self._dyn(ax.add_collection(PolyCollection([], **kw), autolim=False))

    def _slot(self, size, weight, x, y, **kw) -> _TextSlot:
        key = (size, weight)
        if key not in self._fonts:
            self._fonts[key] = _SpriteFont(size, self.fig.dpi, weight)
        slot = _TextSlot(self._fonts[key], x, y, **kw)
        self.slots.append(slot)
        return slot

    # ---------------------------------------------------------------- per frame
    def update(self, st: FrameState) -> None:
        th = st.design
        d = SPACE.to_dict(th)
        c = d["chord"]
        root = wing_section(th)
        tau_t = tip_tau(th)
        tip = rotate_section(root, tau_t)
        dx, dz = tip_offset(th)
        on_car = np.array([X_REAR_WING, vlm.H_CLEARANCE])

        # side view
        self.side_root.set_verts([e + on_car for e in root["elements"]])
        self.side_tip.set_verts([e + on_car + (dx, dz) for e in tip["elements"]])
        self.side_gurney.set_data(*(root["gurney"] + on_car).T)
        self.side_endplate.set_xy(_endplate(th, tip) + on_car)
        mp = root["elements"][0] + on_car
        under = mp[np.argmin(mp[:, 1])]
        self.side_pylon.set_data([3.72, under[0] + 0.03], [0.45, under[1] + 0.01])

        # magnified section
        self.sec_root.set_verts(root["elements"])
        self.sec_tip.set_verts(tip["elements"])
        self.sec_gurney.set_data(*root["gurney"].T)
        inc0 = math.radians(root["incidence_deg"][0])
        L0, L1 = -0.15 * c, 1.25 * c
        self.sec_chord.set_data([L0, L1], [-L0 * math.sin(inc0), -L1 * math.sin(inc0)])
        inc = root["incidence_deg"]
        self.sec_list[0].set(f"mainplane  AoA   {d['wing_AoA_deg']:5.1f}°")
        self.sec_list[1].set(f"flap1     {d['flap1_deg']:+6.1f}°  → {inc[1]:5.1f}°")
        self.sec_list[2].set(f"flap2     {d['flap2_deg']:+6.1f}°  → {inc[2]:5.1f}°")
        self.sec_list[3].set(f"gurney     {d['gurney_mm']:5.1f} mm")
        self.sec_list[4].set(f"chord      {c * 1000:5.1f} mm   tip section {math.degrees(tau_t):+4.1f}°")

        # plan view
        plans = planform_outlines(th, root=root)
        self.plan.set_verts(plans)
        half = 0.5 * d["span"]
        tip_le = min(e[0, 1] for e in plans)  # each outline starts at the left tip's leading edge
        tip_te = max(e[-1, 1] for e in plans)  # ... and ends at its trailing edge
        for k, s in enumerate((-1.0, 1.0)):
            self.plan_endplates[k].set_data([s * half, s * half], [tip_le - GEOM.endplate_margin_x[0] * c,
                                                                   tip_te + GEOM.endplate_margin_x[1] * c])
        sw = math.tan(math.radians(d["sweep_deg"]))
        self.plan_qc.set_data([-half, 0.0, half], [0.25 * c + half * sw, 0.25 * c, 0.25 * c + half * sw])
        self.plan_info.set(f"span {d['span']:.3f} m   sweep {d['sweep_deg']:4.1f}°   "
                           f"dihedral {d['dihedral_deg']:+4.1f}°\n"
                           f"twist {d['twist_deg']:+4.1f}°   tip washout {d['tip_washout_deg']:+4.1f}°")

        # clock and numbers
        self.t_iter.set(st.label)
        self.t_lap.set(f"{st.lap:.3f} s")
        gain = st.lap - self.kf.lap_init
        if abs(gain) < 5e-4:  # the baseline itself (to the shown digits)
            self.t_delta.set(f" 0.000 s vs baseline {self.kf.lap_init:.3f} s", colour="#555555")
        else:
            self.t_delta.set(f"{gain:+.3f} s vs baseline {self.kf.lap_init:.3f} s".replace("-", "−"),
                             colour="#1a7f37" if gain < 0 else "#c0392b")
        if math.isfinite(st.cla) and math.isfinite(st.cda):
            self.t_aero.set(f"CLA {st.cla:6.3f} m²   CDA {st.cda:6.3f} m²   L/D {st.cla / st.cda:5.2f}")
        else:
            self.t_aero.set("CLA  n/a   CDA  n/a")
        self.lap_dot.set_data([st.x], [st.lap])
        self.lap_vline.set_xdata([st.x, st.x])
        z = SPACE.normalise(th)
        zw = np.maximum(z, 0.004)
        y0, y1 = self.bar_y - 0.31, self.bar_y + 0.31
        self.bars.set_verts(np.stack([np.column_stack([0 * zw, y0]), np.column_stack([zw, y0]),
                                      np.column_stack([zw, y1]), np.column_stack([0 * zw, y1])], axis=1))
        for t, v, nm in zip(self.bar_vals, SPACE.variables, SPACE.names):
            t.set(UNIT_FMT.get(v.unit, "{:.3g}").format(d[nm]))

    def frame(self, st: FrameState) -> np.ndarray:
        """RGBA (h, w, 4) uint8 of the frame: a view of the canvas buffer, valid until the next frame."""
        self.update(st)
        self.canvas.restore_region(self.background)
        for a in self.dyn:
            a.axes.draw_artist(a)
        buf = np.asarray(self.canvas.buffer_rgba())
        for s in self.slots:
            s.draw(buf)
        return buf

    def close(self) -> None:
        self.fig.clear()


# ----------------------------------------------------------------------------
# writers
# ----------------------------------------------------------------------------
def _gif_writer(path: Path, fps: float):
    """A GIF writer that streams frames to the file (imageio's Pillow GIF writer); falls back to the v3
    Pillow plugin (which keeps the frames until it closes) if the streaming one is unavailable."""
    import imageio.v2 as iio2

    try:
        w = iio2.get_writer(path, format="GIF-PIL", mode="I", duration=1.0 / fps, loop=0,
                            subrectangles=False, palettesize=256, quantizer=GIF_QUANTIZER)
        return w.append_data, w.close
    except (ImportError, ValueError, RuntimeError):  # pragma: no cover - depends on the imageio/Pillow versions
        import imageio.v3 as iio3

        f = iio3.imopen(path, "w", plugin="pillow")
        return (lambda im: f.write(im, duration=1000.0 / fps, loop=0, is_batch=False)), f.close


def _title(results: Mapping) -> str:
    bits = ["rear-wing optimisation, baseline to lap-time optimum"]
    for k, fmt in (("track", "{}"), ("aero_model", "aero {}"), ("method", "{}")):
        if k in results:
            bits.append(fmt.format(str(np.asarray(results[k]))))
    return "  ·  ".join(bits)


def render_animation(results: dict, out_dir, *, duration_s: float = 24.0, fps: int = 30,
                     size: tuple[int, int] = (1280, 720), gif: bool = True, gif_fps: int = 10,
                     gif_width: int = 640, progress: Callable[[int, int], None] | None = None,
                     stem: str = "wedge_animation", stats: dict | None = None) -> dict[str, Path]:
    """Write the optimisation animation: ``{out_dir}/{stem}.mp4`` (and ``{stem}.gif``).

    results: the results dict (:func:`ocp.wedge_results.load_wedge`; needs
    design_names, design_history, lap_history, cla_history, cda_history and
    uses theta_init, theta_opt, lap_init, lap_opt, track, aero_model, method if
    present).  MP4: H.264 (libx264, yuv420p, imageio quality 7) at ``fps`` and
    ``size`` (even width and height; multiples of 16 avoid any rescaling),
    ``round(duration_s * fps)`` frames, streamed to ffmpeg one at a time.  GIF:
    ``gif_fps`` frames per second taken from the same frames, ``gif_width``
    wide, streamed to the file.  ``progress(done, total)`` is called after
    every frame.  ``stats``, if given, receives frames, wall_s, draw_s,
    setup_s, fps_overall and fps_draw.  Returns ``{"mp4": path, "gif": path}``
    (no "gif" when ``gif`` is False).
    """
    import imageio
    from PIL import Image

    w, h = int(size[0]), int(size[1])
    if w % 2 or h % 2 or w < 320 or h < 180:
        raise ValueError(f"size must be even and at least 320x180, got {w}x{h}")
    if fps <= 0 or duration_s <= 0 or gif_fps <= 0:
        raise ValueError("fps, gif_fps and duration_s must be positive")
    n_frames = max(int(round(duration_s * fps)), 1)
    kf = keyframes(results)
    states = frame_states(kf, n_frames, fps)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"mp4": out / f"{stem}.mp4"}

    gif_fps = min(gif_fps, fps)
    gif_set: set[int] = set()
    gw = gh = 0
    if gif:
        paths["gif"] = out / f"{stem}.gif"
        n_gif = max(int(round(n_frames * gif_fps / fps)), 1)
        gif_set = {min(int(round(j * fps / gif_fps)), n_frames - 1) for j in range(n_gif)}
        gw = int(gif_width) // 2 * 2
        gh = int(round(gw * h / w)) // 2 * 2

    t0 = time.perf_counter()
    scene = _Scene(kf, (w, h), _title(results))
    t_setup = time.perf_counter() - t0
    mb = 16 if (w % 16 == 0 and h % 16 == 0) else 2
    writer = imageio.get_writer(paths["mp4"], fps=fps, codec="libx264", quality=7, pixelformat="yuv420p",
                                macro_block_size=mb, ffmpeg_log_level="error",
                                output_params=["-preset", X264_PRESET] if X264_PRESET else None)
    gif_append = gif_close = None
    t_draw = 0.0
    try:
        if gif:
            gif_append, gif_close = _gif_writer(paths["gif"], gif_fps)
        img, last_u = None, None
        for i, st in enumerate(states):
            if st.u != last_u:  # the holds repeat the same picture: draw it once
                t1 = time.perf_counter()
                img = scene.frame(st)  # RGBA view of the canvas (ffmpeg converts to yuv420p)
                t_draw += time.perf_counter() - t1
                last_u = st.u
            writer.append_data(img)
            if i in gif_set:
                small = Image.fromarray(img[:, :, :3]).resize((gw, gh), Image.BOX)  # area average
                gif_append(np.asarray(small))
            if progress is not None:
                progress(i + 1, n_frames)
    finally:
        writer.close()
        if gif_close is not None:
            gif_close()
        scene.close()
    wall = time.perf_counter() - t0
    info = {"frames": n_frames, "wall_s": wall, "draw_s": t_draw, "setup_s": t_setup,
            "fps_overall": n_frames / wall, "fps_draw": n_frames / max(t_draw, 1e-9)}
    log.info("animation: %d frames %dx%d in %.1f s (%.1f frames/s overall, drawing %.1f frames/s; setup %.2f s)",
             n_frames, w, h, wall, info["fps_overall"], info["fps_draw"], t_setup)
    if stats is not None:
        stats.update(info)
    return paths


def main(argv: Sequence[str] | None = None) -> int:
    import argparse

    from winglap.studies.wedge.results import load_wedge

    ap = argparse.ArgumentParser(prog="python -m studies.animation", description=__doc__.splitlines()[0])
    ap.add_argument("results", help="results file (wedge.npz)")
    ap.add_argument("out_dir")
    ap.add_argument("--duration", type=float, default=24.0, help="seconds (default 24)")
    ap.add_argument("--fps", type=int, default=30)
    ap.add_argument("--size", default="1280x720", help="WxH (default 1280x720)")
    ap.add_argument("--no-gif", action="store_true")
    a = ap.parse_args(argv)
    w, h = (int(v) for v in a.size.lower().split("x"))
    s: dict = {}
    paths = render_animation(load_wedge(a.results), a.out_dir, duration_s=a.duration, fps=a.fps, size=(w, h),
                             gif=not a.no_gif, stats=s)
    for k, p in paths.items():
        print(f"{k}: {p}")
    print(f"{s['frames']} frames in {s['wall_s']:.1f} s: {s['fps_overall']:.1f} frames/s overall "
          f"(drawing {s['fps_draw']:.1f} frames/s)")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
