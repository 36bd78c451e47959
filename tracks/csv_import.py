"""Import closed centre lines from CSV files ``# x_m,y_m,w_tr_right_m,w_tr_left_m``.

File format: one point per line in driving direction, four comma-separated
numbers (x, y [m], half-width to the right, half-width to the left [m]); lines
starting with ``#`` and blank lines are ignored. The loop is closed: the last
point does not repeat the first (a repeated first point at the end is dropped).

Validation (each failure raises :class:`TrackError` naming file and line or
s-position): malformed lines (column count, non-numeric), NaN/inf, widths
<= 0, fewer than ``MIN_POINTS`` points, consecutive coincident points
(< ``DUPLICATE_TOL_M`` apart), an open line (first-last gap more than
``OPEN_GAP_FACTOR`` times the point spacing there: the larger of the median
spacing and the spacing next to the closure) and a self-intersecting line.
A UTF-8 byte-order mark at the start of the file is accepted.
A crossing is accepted only as a grade-separated crossover (bridge, e.g.
Suzuka's figure-eight): at least ``CROSSOVER_MIN_ANGLE_DEG`` between the two
passes and at least ``CROSSOVER_MIN_LOOP_M`` of track on either side of it;
anything else (a small loop, points out of order) is an error.

Smoothing -- a fixed part of the track definition, recorded in ``Track.meta``:
the polyline is sampled every ~0.5 m of its own arc length ``u`` and x(u),
y(u) are filtered by a periodic Gaussian kernel with standard deviation
``smoothing_m`` (default 5 m) along ``u``. Curvature, heading and arc length
come from the exact derivatives of the filtered curve; the result is resampled
uniformly in its own arc length. Filtering cuts corners slightly, so the
length shrinks (``meta['length_change_m']``) and the line moves sideways by up
to ``meta['max_lateral_shift_m']``. To keep the physical track edges, the widths
are re-measured from the shifted line (edge offsets w_left + n, w_right - n,
n = lateral offset of the input point) and filtered with the same kernel.

No-spike criterion (recorded as ``meta['max_abs_dkappa_ds']``, warned about
when exceeded): ``max |dkappa/ds| <= MAX_DKAPPA_DS = 0.02 1/m^2``, i.e. the
curvature changes at most as fast as from straight to a 10-m hairpin radius
within 5 m (one source point spacing); at ~15 m/s that is ~60 deg/s of
road-wheel steering for a 3.5-m wheelbase, the top of what a driver does.
Noise and polygon corners break it, real corners do not (figures for the
reference circuits in docs/model.md, "Tracks").
"""

from __future__ import annotations

import math
import os
import warnings
from pathlib import Path

import numpy as np

from .track import Track, TrackError, periodic_interp

__all__ = [
    "import_csv",
    "read_centreline",
    "find_crossings",
    "DEFAULT_DS_M",
    "DEFAULT_SMOOTHING_M",
    "MAX_DKAPPA_DS",
]

COLUMNS = ("x_m", "y_m", "w_tr_right_m", "w_tr_left_m")
DEFAULT_DS_M = 2.0  # output node spacing [m]
DEFAULT_SMOOTHING_M = 5.0  # Gaussian standard deviation along the line [m]
MAX_DKAPPA_DS = 0.02  # no-spike criterion [1/m^2]
MIN_POINTS = 10
DUPLICATE_TOL_M = 1e-3  # consecutive points closer than this are duplicates [m]
OPEN_GAP_FACTOR = 5.0  # first-last gap above this many point spacings = open line
CLOSURE_NEIGHBOURS = 3  # spacings on each side of the closure that set the local spacing
CROSSOVER_MIN_ANGLE_DEG = 20.0
CROSSOVER_MIN_LOOP_M = 200.0
_FINE_STEP_M = 0.5  # filtering grid [m]


def read_centreline(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """Parse a centre-line CSV. Returns data (n, 4) in file column order and the line number of each row."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")  # a UTF-8 byte-order mark is dropped
    except FileNotFoundError:
        raise TrackError(f"{path}: CSV file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise TrackError(f"{path}: cannot read as a UTF-8 text file ({exc})") from None
    rows, lines = [], []
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        fields = line.split(",")
        if len(fields) != len(COLUMNS):
            raise TrackError(
                f"{path}:{lineno}: expected {len(COLUMNS)} comma-separated columns "
                f"({','.join(COLUMNS)}), found {len(fields)}"
            )
        values = []
        for col, field in zip(COLUMNS, fields):
            try:
                v = float(field)
            except ValueError:
                raise TrackError(f"{path}:{lineno}: column {col} is not a number: {field.strip()!r}") from None
            if not math.isfinite(v):
                raise TrackError(f"{path}:{lineno}: column {col} is not a finite number: {field.strip()!r}")
            values.append(v)
        for col, v in zip(COLUMNS[2:], values[2:]):
            if v <= 0:
                kind = "negative" if v < 0 else "zero"
                raise TrackError(f"{path}:{lineno}: {kind} width {col} = {v:g} m (half-widths must be > 0)")
        rows.append(values)
        lines.append(lineno)
    return np.array(rows, dtype=float).reshape(-1, len(COLUMNS)), np.array(lines, dtype=int)


def find_crossings(x: np.ndarray, y: np.ndarray) -> list[tuple[int, int]]:
    """Pairs (i, j), i < j, of non-adjacent edges of the closed polygon that intersect or touch.

    Edge i runs from point i to point i+1 (the last edge back to point 0).
    """
    p = np.column_stack([x, y])
    q = np.roll(p, -1, axis=0)
    n = len(p)
    seg_len = np.hypot(*(q - p).T)
    # edges can only meet if their midpoints are within the longest edge length
    from scipy.spatial import cKDTree  # imported here: `winglap track list` stays light

    pairs = cKDTree(0.5 * (p + q)).query_pairs(seg_len.max() * (1 + 1e-9) + 1e-12, output_type="ndarray")
    if pairs.size == 0:
        return []
    i, j = pairs.min(axis=1), pairs.max(axis=1)
    keep = (j - i > 1) & ~((i == 0) & (j == n - 1))
    i, j = i[keep], j[keep]

    def orient(a, b, c):
        return (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])

    d1, d2 = orient(p[i], q[i], p[j]), orient(p[i], q[i], q[j])
    d3, d4 = orient(p[j], q[j], p[i]), orient(p[j], q[j], q[i])
    lo_i, hi_i = np.minimum(p[i], q[i]), np.maximum(p[i], q[i])
    lo_j, hi_j = np.minimum(p[j], q[j]), np.maximum(p[j], q[j])
    boxes = np.all((lo_i <= hi_j) & (lo_j <= hi_i), axis=1)
    hit = (d1 * d2 <= 0) & (d3 * d4 <= 0) & boxes
    order = np.lexsort((j[hit], i[hit]))
    return [(int(a), int(b)) for a, b in zip(i[hit][order], j[hit][order])]


def _closure_spacing(step: np.ndarray) -> float:
    """Point spacing [m] the last-to-first gap is judged against: the larger of the median
    spacing and the largest of the ``CLOSURE_NEIGHBOURS`` spacings on either side of the
    closure (so a line sampled sparsely near its start and end is not called open)."""
    near = np.concatenate((step[:CLOSURE_NEIGHBOURS], step[-CLOSURE_NEIGHBOURS:]))
    return max(float(np.median(step)), float(near.max()))


def _check_polyline(path: Path, data: np.ndarray, lines: np.ndarray) -> tuple[np.ndarray, np.ndarray, dict]:
    """Validate the point sequence; returns (data, lines) without a repeated closing point, and info."""
    info: dict = {"closing_point_dropped": False}
    if len(data) >= 2 and np.hypot(*(data[-1, :2] - data[0, :2])) < DUPLICATE_TOL_M:
        data, lines = data[:-1], lines[:-1]
        info["closing_point_dropped"] = True
    if len(data) < MIN_POINTS:
        raise TrackError(f"{path}: only {len(data)} points; a closed centre line needs at least {MIN_POINTS}")
    step = np.hypot(*np.diff(data[:, :2], axis=0).T)
    dup = np.flatnonzero(step < DUPLICATE_TOL_M)
    if dup.size:
        k = dup[0]
        raise TrackError(
            f"{path}:{lines[k + 1]}: duplicate point: lines {lines[k]} and {lines[k + 1]} are "
            f"{step[k]:.2g} m apart (consecutive points must differ by >= {DUPLICATE_TOL_M} m)"
        )
    spacing = _closure_spacing(step)
    gap = float(np.hypot(*(data[-1, :2] - data[0, :2])))
    if gap > OPEN_GAP_FACTOR * spacing:
        raise TrackError(
            f"{path}: open line: the last point (line {lines[-1]}) is {gap:.1f} m from the first "
            f"(line {lines[0]}), {gap / spacing:.1f} x the point spacing there ({spacing:.2f} m, the larger "
            f"of the median spacing and the spacing next to the closure; limit {OPEN_GAP_FACTOR:g} x); "
            f"list a closed loop (the last point need not repeat the first)"
        )
    u = np.concatenate(([0.0], np.cumsum(np.append(step, gap))))
    crossovers = []
    for i, j in find_crossings(data[:, 0], data[:, 1]):
        t_i = data[(i + 1) % len(data), :2] - data[i, :2]
        t_j = data[(j + 1) % len(data), :2] - data[j, :2]
        cos = abs(t_i @ t_j) / (np.linalg.norm(t_i) * np.linalg.norm(t_j))
        angle = math.degrees(math.acos(min(1.0, cos)))
        loop = min(u[j] - u[i], u[-1] - (u[j] - u[i]))
        where = (
            f"{path}:{lines[i]}: the centre line crosses itself: the edge from line {lines[i]} "
            f"(s = {u[i]:.0f} m) meets the edge from line {lines[j]} (s = {u[j]:.0f} m)"
        )
        if angle < CROSSOVER_MIN_ANGLE_DEG or loop < CROSSOVER_MIN_LOOP_M:
            raise TrackError(
                f"{where}, at {angle:.0f} deg with a {loop:.0f}-m loop; only a crossover at >= "
                f"{CROSSOVER_MIN_ANGLE_DEG:g} deg with >= {CROSSOVER_MIN_LOOP_M:g} m each side is accepted"
            )
        crossovers.append(round(float(u[i]), 1))
    info["crossovers_s_m"] = crossovers
    return data, lines, info


def _smooth_and_resample(path: Path, data: np.ndarray, smoothing_m: float, ds: float) -> dict:
    """Filter the closed polyline (see module docstring) and sample it every ~ds metres of its arc length."""
    x, y, w_right, w_left = data.T
    step = np.hypot(np.diff(np.append(x, x[0])), np.diff(np.append(y, y[0])))
    u_nodes = np.concatenate(([0.0], np.cumsum(step)[:-1]))
    length_poly = float(step.sum())
    m = 2 * int(math.ceil(length_poly / (2 * _FINE_STEP_M)))
    h = length_poly / m
    u = np.arange(m) * h
    freq = np.fft.rfftfreq(m, h)
    gauss = np.exp(-0.5 * (2 * np.pi * smoothing_m * freq) ** 2)
    iw = 2j * np.pi * freq

    def smooth(v: np.ndarray, order: int = 0) -> np.ndarray:
        return np.fft.irfft(np.fft.rfft(v) * gauss * iw**order, m)

    px, py = periodic_interp(u, u_nodes, x, length_poly), periodic_interp(u, u_nodes, y, length_poly)
    x0, x1, x2 = (smooth(px, k) for k in range(3))
    y0, y1, y2 = (smooth(py, k) for k in range(3))
    speed = np.hypot(x1, y1)
    if speed.min() < 0.05:
        k = int(np.argmin(speed))
        raise TrackError(f"{path}: smoothing_m = {smoothing_m} m collapses the line near s = {u[k]:.0f} m; reduce it")
    kappa = (x1 * y2 - y1 * x2) / speed**3
    dkappa_ds = (np.roll(kappa, -1) - np.roll(kappa, 1)) / (2 * h * speed)
    n_off = (px - x0) * (-y1 / speed) + (py - y0) * (x1 / speed)  # input point left of the new line
    w_l = smooth(periodic_interp(u, u_nodes, w_left, length_poly) + n_off)
    w_r = smooth(periodic_interp(u, u_nodes, w_right, length_poly) - n_off)
    psi = np.unwrap(np.arctan2(y1, x1))
    turns = round((psi[-1] - psi[0] + np.angle(np.exp(1j * (psi[0] - psi[-1])))) / (2 * np.pi))
    trend = 2 * np.pi * turns / length_poly

    # arc length of the filtered curve (spectral integral of the speed) and uniform resampling in it
    mean_speed = float(speed.mean())
    length = mean_speed * length_poly
    iw_safe = np.where(freq > 0, iw, 1.0)
    arc_periodic = np.fft.irfft(np.where(freq > 0, np.fft.rfft(speed) / iw_safe, 0.0), m)  # arc - mean_speed*u
    n = max(MIN_POINTS, int(round(length / ds)))
    s = np.arange(n) * (length / n)
    fields = np.column_stack([x0, y0, psi - trend * u, kappa, w_l, w_r, arc_periodic - arc_periodic[0], speed])
    from scipy.interpolate import CubicSpline  # imported here: `winglap track list` stays light

    spline = CubicSpline(np.append(u, length_poly), np.vstack([fields, fields[:1]]), bc_type="periodic", axis=0)
    u_s = s / mean_speed
    for _ in range(3):  # Newton on arc(u) = s
        arc_p, sp = spline(u_s)[:, 6:].T
        u_s = u_s - (arc_p + mean_speed * u_s - s) / sp
    xs, ys, psi_d, ks, wls, wrs = spline(u_s)[:, :6].T
    for name, w in (("w_left", wls), ("w_right", wrs)):
        bad = np.flatnonzero(w <= 0.1)
        if bad.size:
            raise TrackError(
                f"{path}: after smoothing the line leaves the track ({name} = {w[bad[0]]:.2f} m) "
                f"near s = {s[bad[0]]:.0f} m; reduce smoothing_m = {smoothing_m}"
            )
    return {
        "s": s, "kappa": ks, "w_left": wls, "w_right": wrs, "x": xs, "y": ys,
        "psi": psi_d + trend * u_s, "length": length,
        "meta": {
            "polyline_length_m": length_poly,
            "length_change_m": length - length_poly,
            "length_change_pct": 100.0 * (length - length_poly) / length_poly,
            "max_lateral_shift_m": float(np.max(np.abs(n_off))),
            "max_abs_dkappa_ds": float(np.max(np.abs(dkappa_ds))),
        },
    }


def import_csv(
    path: str | os.PathLike,
    ds: float = DEFAULT_DS_M,
    smoothing_m: float = DEFAULT_SMOOTHING_M,
    name: str | None = None,
) -> Track:
    """Import a closed centre line CSV as a :class:`Track` with node spacing ~``ds`` [m].

    ``smoothing_m`` [m] is the standard deviation of the periodic Gaussian
    filter along the line (module docstring). Raises :class:`TrackError` on bad input.
    """
    path = Path(path)
    if not ds > 0:
        raise TrackError(f"{path}: ds must be > 0, got {ds}")
    if not smoothing_m > 0:
        raise TrackError(f"{path}: smoothing_m must be > 0, got {smoothing_m}")
    data, lines = read_centreline(path)
    data, lines, info = _check_polyline(path, data, lines)
    out = _smooth_and_resample(path, data, smoothing_m, ds)
    new = find_crossings(out["x"], out["y"])
    if len(new) > len(info["crossovers_s_m"]):
        raise TrackError(
            f"{path}: smoothing_m = {smoothing_m} m makes the line cross itself near "
            f"s = {out['s'][new[0][0]]:.0f} m; reduce it"
        )
    meta = {
        "format": ",".join(COLUMNS),
        "smoothing": "periodic Gaussian filter of x, y and edge offsets along the polyline arc length",
        "smoothing_m": float(smoothing_m),
        "n_input_points": int(len(data)),
        **info,
        **out.pop("meta"),
    }
    if meta["max_abs_dkappa_ds"] > MAX_DKAPPA_DS:
        warnings.warn(
            f"{path}: max |dkappa/ds| = {meta['max_abs_dkappa_ds']:.3g} 1/m^2 exceeds {MAX_DKAPPA_DS} "
            f"(noisy input or a very tight corner); consider a larger smoothing_m",
            stacklevel=2,
        )
    return Track(name or path.stem, source=str(path), meta=meta, **out)
