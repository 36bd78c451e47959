"""Build closed tracks from straights, circular arcs and clothoid transitions.

Every segment has curvature varying linearly with arc length (constant for
straights and arcs), so the reference line is integrated exactly, piece by
piece, with :func:`tracks.track.integrate_curvature`. ``build`` can close the
loop by solving for a few segment parameters (``closing``) with
``scipy.optimize.least_squares`` so that the end meets the start in position
and heading, optionally with a prescribed total length.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Literal, Sequence

import numpy as np

from .track import Track, TrackError, integrate_curvature

__all__ = ["Straight", "Arc", "Clothoid", "Segment", "corner", "build", "CLOSURE_TOL_M", "CLOSURE_TOL_DEG"]

CLOSURE_TOL_M = 1e-2  # a built track must close to within this gap [m] ...
CLOSURE_TOL_DEG = 1e-2  # ... and this heading mismatch [deg]
_MAX_PIECE_M = 1.0  # integration pieces are at most this long [m]


@dataclass(frozen=True)
class Straight:
    """Straight of ``length`` [m]."""

    length: float

    @property
    def kappa_ends(self) -> tuple[float, float]:
        return 0.0, 0.0


@dataclass(frozen=True)
class Arc:
    """Circular arc of ``radius`` [m] turning ``angle_deg`` [deg] to ``direction``."""

    radius: float
    angle_deg: float
    direction: Literal["left", "right"] = "left"

    @property
    def length(self) -> float:
        return self.radius * math.radians(self.angle_deg)

    @property
    def kappa_ends(self) -> tuple[float, float]:
        k = (1.0 if self.direction == "left" else -1.0) / self.radius
        return k, k


@dataclass(frozen=True)
class Clothoid:
    """Clothoid of ``length`` [m] whose curvature goes linearly from ``k0`` to ``k1`` [1/m] (+ = left)."""

    length: float
    k0: float
    k1: float

    @property
    def kappa_ends(self) -> tuple[float, float]:
        return self.k0, self.k1


Segment = Straight | Arc | Clothoid


def corner(radius: float, angle_deg: float, direction: Literal["left", "right"] = "left", transition_m: float = 0.0) -> list[Segment]:
    """A corner turning ``angle_deg`` [deg] in total, with an arc of ``radius`` [m] between two
    clothoid transitions of ``transition_m`` [m] each (curvature 0 -> 1/radius -> 0)."""
    k = (1.0 if direction == "left" else -1.0) / radius
    arc_deg = angle_deg - math.degrees(transition_m / radius)  # each clothoid turns transition_m/(2R)
    if arc_deg < 0:
        raise TrackError(f"corner: {angle_deg} deg is too small for two {transition_m} m transitions at R = {radius} m")
    if transition_m == 0:
        return [Arc(radius, angle_deg, direction)]
    return [Clothoid(transition_m, 0.0, k), Arc(radius, arc_deg, direction), Clothoid(transition_m, k, 0.0)]


def _check(segments: Sequence[Segment]) -> None:
    for i, seg in enumerate(segments):
        if isinstance(seg, Arc):
            if seg.direction not in ("left", "right"):
                raise TrackError(f"segment {i}: Arc direction must be 'left' or 'right', got {seg.direction!r}")
            if not seg.radius > 0 or not seg.angle_deg >= 0:
                raise TrackError(f"segment {i}: Arc needs radius > 0 and angle_deg >= 0, got {seg}")
        elif not seg.length >= 0:
            raise TrackError(f"segment {i}: length must be >= 0, got {seg}")


def _geometry(segments: Sequence[Segment], s_nodes: np.ndarray | None = None, max_piece: float = _MAX_PIECE_M):
    """Exact reference line of the segment chain, starting at the origin heading east.

    Returns (total length, end state (x, y, psi), node arrays (kappa, x, y, psi) or None).
    """
    lengths = np.array([seg.length for seg in segments], dtype=float)
    bounds = np.concatenate(([0.0], np.cumsum(lengths)))
    total = float(bounds[-1])
    kends = np.array([seg.kappa_ends for seg in segments], dtype=float)
    n_fine = max(1, int(math.ceil(total / max_piece)))
    pts = [bounds, np.linspace(0.0, total, n_fine + 1)]
    if s_nodes is not None:
        pts.append(s_nodes)
    pts = np.unique(np.concatenate(pts))

    def seg_index(s: np.ndarray) -> np.ndarray:  # segment containing s (right-continuous)
        return np.clip(np.searchsorted(bounds, s, side="right") - 1, 0, len(segments) - 1)

    def kappa(s: np.ndarray, j: np.ndarray) -> np.ndarray:  # curvature of segment j at s
        frac = np.divide(s - bounds[j], lengths[j], out=np.zeros_like(s), where=lengths[j] > 0)
        return kends[j, 0] + (kends[j, 1] - kends[j, 0]) * frac

    a, b = pts[:-1], pts[1:]
    j = seg_index(0.5 * (a + b))
    k_a, k_b = kappa(a, j), kappa(b, j)
    x, y, psi = integrate_curvature(k_a, k_b, b - a)
    end = (float(x[-1]), float(y[-1]), float(psi[-1]))
    if s_nodes is None:
        return total, end, None
    idx = np.searchsorted(pts, s_nodes)
    return total, end, (kappa(s_nodes, seg_index(s_nodes)), x[idx], y[idx], psi[idx])


def _closure(end: tuple[float, float, float]) -> tuple[float, float]:
    """(position gap [m], heading mismatch [rad]) of a chain that starts at the origin heading east."""
    turns = round(end[2] / (2 * math.pi))
    return math.hypot(end[0], end[1]), end[2] - 2 * math.pi * turns


def build(
    segments: Sequence[Segment],
    *,
    name: str = "custom",
    ds: float = 1.0,
    half_width: float = 6.0,
    closing: Sequence[tuple[int, str]] = (),
    length: float | None = None,
    source: str = "synthetic",
    meta: dict | None = None,
) -> Track:
    """Integrate ``segments`` into a closed :class:`Track` sampled every ~``ds`` [m].

    ``closing`` lists free parameters as ``(segment index, field name)``, e.g.
    ``[(0, "length"), (5, "length")]``; they are solved (starting from the given
    values) so that the loop closes in position and heading and, if ``length``
    [m] is given, has that total length. Without free parameters the segments
    must already close. Raises :class:`TrackError` if the closed loop is not
    reached within ``CLOSURE_TOL_M`` / ``CLOSURE_TOL_DEG``.
    The start is at the origin heading east (+x); half-widths are constant.
    """
    segments = list(segments)
    if not segments:
        raise TrackError("build: no segments")
    _check(segments)
    solved: dict[str, float] = {}
    if closing:
        for i, fld in closing:
            if not hasattr(segments[i], fld):
                raise TrackError(f"build: segment {i} ({type(segments[i]).__name__}) has no field {fld!r}")

        def with_params(p: np.ndarray) -> list[Segment]:
            segs = list(segments)
            for (i, fld), v in zip(closing, p):
                segs[i] = replace(segs[i], **{fld: float(v)})
            return segs

        def residual(p: np.ndarray) -> np.ndarray:
            total, end, _ = _geometry(with_params(p), max_piece=2.0)
            res = [end[0], end[1], 100.0 * _closure(end)[1]]  # heading residual scaled to metres
            if length is not None:
                res.append(total - length)
            return np.array(res)

        p0 = np.array([getattr(segments[i], fld) for i, fld in closing], dtype=float)
        lower = [0.0 if fld in ("length", "radius", "angle_deg") else -np.inf for _, fld in closing]
        from scipy.optimize import least_squares  # imported here: `winglap track list` stays light

        sol = least_squares(residual, p0, bounds=(lower, np.inf), xtol=1e-15, ftol=1e-15, gtol=1e-15)
        segments = with_params(sol.x)
        _check(segments)
        solved = {f"{i}.{fld}": float(v) for (i, fld), v in zip(closing, sol.x)}

    total, end, _ = _geometry(segments)
    gap_m, gap_rad = _closure(end)
    if gap_m > CLOSURE_TOL_M or abs(math.degrees(gap_rad)) > CLOSURE_TOL_DEG:
        raise TrackError(
            f"build {name!r}: segments do not close: gap {gap_m:.3g} m, heading {math.degrees(gap_rad):.3g} deg"
            + (" (closing parameters could not be solved)" if closing else " (give free parameters via closing=)")
        )
    if length is not None and abs(total - length) > CLOSURE_TOL_M:
        raise TrackError(f"build {name!r}: length {total:.3f} m, requested {length} m")
    if not ds > 0:
        raise TrackError(f"build {name!r}: ds must be > 0, got {ds}")
    n = max(3, int(round(total / ds)))
    s = np.arange(n) * (total / n)
    _, _, (kappa, x, y, psi) = _geometry(segments, s)
    w = np.full(n, float(half_width))
    info = {
        "closure_error_m": gap_m,
        "closure_error_deg": abs(math.degrees(gap_rad)),
        "segments": [repr(seg) for seg in segments],
        "closing_solution": solved,
    }
    info.update(meta or {})
    return Track(name, s, kappa, w, w.copy(), x, y, psi, total, source, info)
