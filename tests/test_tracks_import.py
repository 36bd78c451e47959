"""Centre-line CSV import: real circuits, smoothing criterion and bad input."""

from __future__ import annotations

import math
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import cKDTree

from winglap.tracks import MAX_DKAPPA_DS, Track, TrackError, TrackWarning, import_csv, load_track
from winglap.tracks.csv_import import DEFAULT_SMOOTHING_M
from winglap.tracks.track import FOLD_CLIP

SHARED = Path(__file__).resolve().parents[2] / "shared" / "tracks"
SHARED_CSV = sorted(SHARED.glob("*.csv")) if SHARED.is_dir() else []
needs_shared = pytest.mark.skipif(not SHARED_CSV, reason=f"reference circuits not found in {SHARED}")
HEADER = "# x_m,y_m,w_tr_right_m,w_tr_left_m\n"


def write_csv(path: Path, x, y, w_right=None, w_left=None) -> Path:
    n = len(x)
    w_right = np.full(n, 5.0) if w_right is None else w_right
    w_left = np.full(n, 5.0) if w_left is None else w_left
    rows = [",".join(f"{v:.6f}" for v in row) for row in zip(x, y, w_right, w_left)]
    path.write_text(HEADER + "\n".join(rows) + "\n")
    return path


def circle(radius=100.0, spacing=5.0, clockwise=False):
    n = int(round(2 * math.pi * radius / spacing))
    t = np.arange(n) * 2 * math.pi / n * (-1 if clockwise else 1)
    return radius * np.cos(t), radius * np.sin(t)


def max_dkappa_ds(track: Track) -> float:
    return float(np.max(np.abs(np.diff(np.append(track.kappa, track.kappa[0])))) / track.ds)


# ------------------------------------------------------------ real circuits
@needs_shared
@pytest.mark.parametrize("path", SHARED_CSV, ids=[p.stem for p in SHARED_CSV])
def test_real_circuit_imports_closed_and_smooth(path: Path):
    raw = np.loadtxt(path, delimiter=",", comments="#")
    closed = np.vstack([raw[:, :2], raw[:1, :2]])
    polyline = float(np.sum(np.hypot(*np.diff(closed, axis=0).T)))

    tr = import_csv(path)
    assert tr.name == path.stem and tr.source == str(path)
    # closed: node sequence wraps round with the regular spacing, and integrating
    # the curvature round the lap returns to the start
    assert math.hypot(tr.x[0] - tr.x[-1], tr.y[0] - tr.y[-1]) == pytest.approx(tr.ds, rel=0.01)
    assert tr.closure_error_m < 0.25
    assert tr.closure_error_deg < 0.01
    # curvature sign from the geometry: turning number agrees with the signed area
    area = 0.5 * np.sum(raw[:, 0] * np.roll(raw[:, 1], -1) - np.roll(raw[:, 0], -1) * raw[:, 1])
    expected_turns = 0 if tr.meta["crossovers_s_m"] else int(np.sign(area))
    assert tr.turning_number == expected_turns
    # length within 1 % of the polyline; recorded in meta
    assert abs(tr.length - polyline) <= 0.01 * polyline
    assert tr.meta["polyline_length_m"] == pytest.approx(polyline)
    assert tr.meta["length_change_m"] == pytest.approx(tr.length - polyline)
    assert tr.meta["smoothing_m"] == DEFAULT_SMOOTHING_M
    # no-spike criterion, on the nodes and on the fine filtering grid
    assert max_dkappa_ds(tr) <= MAX_DKAPPA_DS
    assert tr.meta["max_abs_dkappa_ds"] <= MAX_DKAPPA_DS
    # the smoothed line stays close to the input points; widths stay positive
    dist, _ = cKDTree(np.column_stack(tr.xy_at(np.arange(0, tr.length, 0.25)))).query(raw[:, :2])
    assert dist.max() < 2.5
    assert tr.w_left.min() > 1.0 and tr.w_right.min() > 1.0
    assert tr.ds == pytest.approx(2.0, rel=0.01)


@needs_shared
def test_import_is_fast_and_ds_independent():
    spa = SHARED / "Spa.csv"
    t0 = time.perf_counter()
    tr = import_csv(spa)
    assert time.perf_counter() - t0 < 1.0
    fine = import_csv(spa, ds=0.5)
    assert fine.length == pytest.approx(tr.length, rel=1e-9)
    assert np.allclose(fine.kappa_at(tr.s), tr.kappa, atol=2e-3)
    assert load_track(spa).length == tr.length  # load_track defaults to 2-m spacing
    assert load_track(str(spa), ds=4.0).ds == pytest.approx(4.0, rel=0.01)


@needs_shared
def test_noise_does_not_create_spikes(tmp_path: Path):
    """0.25 m of position noise on a real circuit keeps the criterion and barely changes kappa."""
    raw = np.loadtxt(SHARED / "Monza.csv", delimiter=",", comments="#")
    clean = import_csv(SHARED / "Monza.csv")
    noisy_xy = raw[:, :2] + np.random.default_rng(1).normal(0.0, 0.25, (len(raw), 2))
    noisy = import_csv(write_csv(tmp_path / "noisy.csv", *noisy_xy.T, raw[:, 2], raw[:, 3]))
    assert max_dkappa_ds(noisy) <= MAX_DKAPPA_DS
    kc = clean.kappa_at(noisy.s * clean.length / noisy.length)
    assert np.sqrt(np.mean((noisy.kappa - kc) ** 2)) < 0.006
    assert noisy.length == pytest.approx(clean.length, rel=1e-3)


@needs_shared
def test_criterion_detects_insufficient_smoothing():
    with pytest.warns(UserWarning, match="dkappa/ds"):
        tr = import_csv(SHARED / "Monza.csv", smoothing_m=1.0)
    assert tr.meta["max_abs_dkappa_ds"] > MAX_DKAPPA_DS


@needs_shared
def test_suzuka_crossover_is_accepted():
    tr = import_csv(SHARED / "Suzuka.csv")
    assert tr.turning_number == 0
    assert len(tr.meta["crossovers_s_m"]) == 1


# --------------------------------------------------------- synthetic inputs
@pytest.mark.parametrize("clockwise", [False, True])
def test_circle_curvature_sign_and_value(tmp_path: Path, clockwise: bool):
    tr = import_csv(write_csv(tmp_path / "c.csv", *circle(100.0, clockwise=clockwise)))
    sign = -1 if clockwise else 1
    assert tr.turning_number == sign
    assert np.allclose(tr.kappa, sign / 100.0, rtol=5e-3)
    assert tr.length == pytest.approx(2 * math.pi * 100.0, rel=5e-3)
    assert np.allclose(tr.w_left, 5.0, atol=0.2) and np.allclose(tr.w_right, 5.0, atol=0.2)
    assert tr.closure_error_m < 0.01 and tr.closure_error_deg < 0.01


@pytest.mark.parametrize("clockwise", [False, True])
def test_half_width_beyond_the_centre_of_curvature_is_clipped(tmp_path: Path, clockwise: bool):
    """A circle of radius 40 m whose inside half-width is 50 m would fold the curvilinear frame
    (n kappa >= 1): the inside edge is clipped to FOLD_CLIP / |kappa| with one warning saying
    where and by how much; the outside edge is kept."""
    x, y = circle(radius=40.0, spacing=2.0, clockwise=clockwise)
    wide, narrow = np.full(len(x), 50.0), np.full(len(x), 5.0)
    w_right, w_left = (wide, narrow) if clockwise else (narrow, wide)
    path = write_csv(tmp_path / "fold.csv", x, y, w_right=w_right, w_left=w_left)
    with pytest.warns(TrackWarning) as record:
        track = import_csv(path)
    assert len(record) == 1
    msg = str(record[0].message)
    inside, outside = ("w_right", "w_left") if clockwise else ("w_left", "w_right")
    for frag in ("'fold'", "centre of curvature", "s = ", "by up to", inside):
        assert frag in msg, msg
    w_in, w_out = getattr(track, inside), getattr(track, outside)
    assert np.max(w_in * np.abs(track.kappa)) == pytest.approx(FOLD_CLIP, abs=1e-12)
    assert np.all((w_out > 5.0) & (w_out < 5.5))  # as imported (the smoothing shrinks the circle a little)
    assert track.meta["fold_clipped_nodes"] == track.n_points
    assert track.meta["fold_clip_max_m"] == pytest.approx(50.0 - 0.9 * 40.0, abs=0.5)


def test_track_folding_below_the_minimum_half_width_is_refused():
    """Radius 1 m with 3 m half-widths: the clipped inside width 0.9 m is below 1 m."""
    n, radius = 24, 1.0
    s = np.arange(n) * (2 * math.pi * radius / n)
    psi = s / radius
    with pytest.raises(TrackError, match=r"folds over itself.*below the minimum") as err:
        Track("tiny", s, np.full(n, 1 / radius), np.full(n, 3.0), np.full(n, 3.0),
              radius * np.sin(psi), radius * (1 - np.cos(psi)), psi, 2 * math.pi * radius)
    assert "s = " in str(err.value) and "w_left" in str(err.value)


def test_round_trip_of_synthetic_circuit_keeps_edges(tmp_path: Path):
    """A synthetic circuit sampled every 5 m imports to the same circuit; the edges stay put."""
    syn = load_track("synthetic-twisty")
    r = syn.resample(5.0)
    tr = import_csv(write_csv(tmp_path / "twisty.csv", r.x, r.y, r.w_right, r.w_left))
    assert tr.length == pytest.approx(syn.length, rel=0.01)
    assert tr.meta["max_lateral_shift_m"] > 0.5  # smoothing moved the line in the hairpins ...
    fine = syn.resample(0.2)
    for side, sign in (("w_left", 1.0), ("w_right", -1.0)):
        true_edge = np.column_stack(fine.xy_at(fine.s, sign * getattr(fine, side)))
        edge = np.column_stack(tr.xy_at(tr.s, sign * getattr(tr, side)))
        assert cKDTree(true_edge).query(edge)[0].max() < 0.4  # ... but the track edges did not move


def test_repeated_closing_point_is_dropped(tmp_path: Path):
    x, y = circle()
    tr = import_csv(write_csv(tmp_path / "c.csv", np.append(x, x[0]), np.append(y, y[0])))
    assert tr.meta["closing_point_dropped"] is True
    assert tr.length == pytest.approx(2 * math.pi * 100.0, rel=5e-3)


def lemniscate(a: float, spacing: float = 5.0):
    t = np.linspace(0, 2 * np.pi, 4000, endpoint=False)
    x, y = a * np.cos(t) / (1 + np.sin(t) ** 2), a * np.sin(t) * np.cos(t) / (1 + np.sin(t) ** 2)
    u = np.concatenate(([0.0], np.cumsum(np.hypot(np.diff(np.append(x, x[0])), np.diff(np.append(y, y[0]))))))
    ue = np.arange(int(u[-1] / spacing)) * u[-1] / int(u[-1] / spacing)
    return np.interp(ue, u, np.append(x, x[0])), np.interp(ue, u, np.append(y, y[0]))


def test_large_figure_eight_is_a_crossover(tmp_path: Path):
    tr = import_csv(write_csv(tmp_path / "eight.csv", *lemniscate(400.0)))
    assert tr.turning_number == 0
    assert len(tr.meta["crossovers_s_m"]) == 1


# ------------------------------------------------------------------ bad input
def lines_of_circle(n_points: int | None = None) -> list[str]:
    x, y = circle()
    rows = [f"{a:.3f},{b:.3f},5.0,5.0" for a, b in zip(x, y)]
    return rows[:n_points] if n_points else rows


def write_lines(tmp_path: Path, rows: list[str]) -> Path:
    path = tmp_path / "bad.csv"
    path.write_text(HEADER + "\n".join(rows) + "\n")
    return path


def raises(path: Path, *fragments: str) -> str:
    with pytest.raises(TrackError) as exc:
        import_csv(path)
    msg = str(exc.value)
    assert "bad.csv" in msg
    for frag in fragments:
        assert frag in msg, msg
    return msg


def test_bad_nan(tmp_path: Path):
    rows = lines_of_circle()
    rows[6] = "10.0,nan,5.0,5.0"
    raises(write_lines(tmp_path, rows), "bad.csv:8:", "y_m", "not a finite number")


def test_bad_negative_width(tmp_path: Path):
    rows = lines_of_circle()
    rows[20] = rows[20].rsplit(",", 1)[0] + ",-1.5"
    raises(write_lines(tmp_path, rows), "bad.csv:22:", "negative width", "w_tr_left_m")


def test_bad_too_few_points(tmp_path: Path):
    raises(write_lines(tmp_path, lines_of_circle(9)), "only 9 points", "at least 10")


def test_bad_duplicate_point(tmp_path: Path):
    rows = lines_of_circle()
    rows.insert(31, rows[30])
    raises(write_lines(tmp_path, rows), "duplicate point", "lines 32 and 33")


def test_utf8_byte_order_mark_is_accepted(tmp_path: Path):
    rows = lines_of_circle()
    plain = write_lines(tmp_path, rows)
    bom = tmp_path / "bom.csv"
    bom.write_bytes(b"\xef\xbb\xbf" + plain.read_bytes())
    a, b = import_csv(plain), import_csv(bom)
    assert b.length == a.length and np.array_equal(b.kappa, a.kappa)
    no_header = tmp_path / "bom_no_header.csv"  # the mark before the first number
    no_header.write_bytes(b"\xef\xbb\xbf" + "\n".join(rows).encode() + b"\n")
    assert np.array_equal(import_csv(no_header).kappa, a.kappa)


def test_closed_line_with_uneven_spacing_is_not_called_open(tmp_path: Path):
    """Points every 1 m on one half of a 100-m circle, every 12 m on the other half (which holds
    the closure): the 12-m last-to-first gap is the local spacing, not an open line."""
    radius = 100.0
    dense = np.arange(0.0, math.pi, 1.0 / radius)
    sparse = np.arange(math.pi, 2 * math.pi - 6.0 / radius, 12.0 / radius)
    t = np.concatenate((dense, sparse))
    x, y = radius * np.cos(t), radius * np.sin(t)
    gap = math.hypot(x[-1] - x[0], y[-1] - y[0])
    assert gap > 10.0 and gap > 5 * np.median(np.hypot(np.diff(x), np.diff(y)))
    track = import_csv(write_csv(tmp_path / "uneven.csv", x, y))
    assert track.length == pytest.approx(2 * math.pi * radius, rel=5e-3)
    assert track.turning_number == 1


def test_bad_open_line(tmp_path: Path):
    rows = lines_of_circle()
    raises(write_lines(tmp_path, rows[: 3 * len(rows) // 4]), "open line", "median spacing")


def test_bad_self_intersection_points_out_of_order(tmp_path: Path):
    rows = lines_of_circle()
    rows[40], rows[41] = rows[41], rows[40]
    msg = raises(write_lines(tmp_path, rows), "crosses itself", "line 41")
    assert "s = " in msg


def test_bad_self_intersection_small_figure_eight(tmp_path: Path):
    path = write_csv(tmp_path / "bad.csv", *lemniscate(40.0, spacing=2.0))
    raises(path, "crosses itself", "loop")


def test_bad_column_count(tmp_path: Path):
    rows = lines_of_circle()
    rows[12] = "1.0,2.0,5.0"
    raises(write_lines(tmp_path, rows), "bad.csv:14:", "expected 4", "found 3")


def test_bad_non_numeric(tmp_path: Path):
    rows = lines_of_circle()
    rows[3] = "1.0,abc,5.0,5.0"
    raises(write_lines(tmp_path, rows), "bad.csv:5:", "y_m", "not a number", "'abc'")


def test_bad_missing_file(tmp_path: Path):
    with pytest.raises(TrackError, match="not found"):
        import_csv(tmp_path / "missing.csv")
    with pytest.raises(TrackError, match="CSV file not found"):
        load_track(str(tmp_path / "missing.csv"))


def test_bad_input_raises_only_track_error(tmp_path: Path):
    """TrackError is a ValueError, so callers may catch either."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError):
            import_csv(write_lines(tmp_path, ["x"]))
