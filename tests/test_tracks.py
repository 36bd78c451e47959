"""Track container, builder and bundled synthetic circuits."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree

from winglap.tracks import (
    Arc,
    Clothoid,
    Straight,
    Track,
    TrackError,
    build,
    bundled_names,
    corner,
    load_track,
)
from winglap.tracks.csv_import import find_crossings
from winglap.tracks.track import integrate_curvature

TOL_M = 0.01
TOL_DEG = 0.01


@pytest.fixture(scope="module", params=bundled_names())
def bundled(request) -> Track:
    return load_track(request.param)


def integrate_nodes(track: Track):
    """Integrate the node curvature (linear between nodes) from node 0 round the lap."""
    k0, k1 = track.kappa, np.roll(track.kappa, -1)
    return integrate_curvature(k0, k1, np.full(track.n_points, track.ds), track.x[0], track.y[0], track.psi[0])


# ---------------------------------------------------------------- synthetic-3100
def test_synthetic_3100_length_closure_radius():
    tr = load_track("synthetic-3100")
    assert abs(tr.length - 3100.0) <= 1.0
    assert tr.closure_error_m < TOL_M
    assert tr.closure_error_deg < TOL_DEG
    assert tr.min_radius_m == pytest.approx(70.0, rel=1e-9)
    assert tr.source == "synthetic"
    assert tr.ds == pytest.approx(1.0, rel=1e-3)
    # every corner is a 70-m arc: curvature is 0, 1/70 or in a transition between them
    plateau = np.isclose(np.abs(tr.kappa), 1 / 70, rtol=1e-9)
    assert plateau.sum() * tr.ds > 800  # ten corners, ~85 m of arc each
    # short straights: nothing longer than 500 m
    assert tr.longest_straight_m() < 500


def test_bundled_names():
    assert bundled_names() == ["synthetic-3100", "synthetic-power", "synthetic-twisty", "synthetic-sweepers"]


def test_bundled_closed(bundled: Track):
    assert bundled.closure_error_m < TOL_M
    assert bundled.closure_error_deg < TOL_DEG
    assert bundled.turning_number == 1
    # the stored exact closure agrees with integrating the sampled curvature
    x, y, psi = integrate_nodes(bundled)
    assert math.hypot(x[-1] - x[0], y[-1] - y[0]) < 0.05
    assert abs(psi[-1] - psi[0] - 2 * math.pi) < 1e-5
    assert np.all(bundled.w_left == 6.0) and np.all(bundled.w_right == 6.0)


def test_bundled_geometry_is_a_proper_circuit(bundled: Track):
    """No crossing, and separate parts of the lap never come closer than the 12-m track width."""
    assert find_crossings(bundled.x, bundled.y) == []
    p = np.column_stack([bundled.x, bundled.y])
    pairs = cKDTree(p).query_pairs(2 * 6.0 + 3.0, output_type="ndarray")
    along = np.abs(pairs[:, 0] - pairs[:, 1]) * bundled.ds
    along = np.minimum(along, bundled.length - along)
    assert along.max(initial=0.0) < 30.0


def test_power_circuit_has_long_straight_and_slow_ends():
    tr = load_track("synthetic-power")
    assert tr.longest_straight_m() >= 1300.0
    assert tr.min_radius_m <= 30.0


def test_characters_differ():
    twisty, sweepers, base = (load_track(n) for n in ("synthetic-twisty", "synthetic-sweepers", "synthetic-3100"))
    assert twisty.min_radius_m <= 20.0 and twisty.longest_straight_m() < 300.0
    assert np.count_nonzero(np.diff(np.sign(np.round(twisty.kappa, 6))) != 0) > 30  # many corners
    assert sweepers.min_radius_m >= 150.0
    assert len({round(t.length) for t in (twisty, sweepers, base)}) == 3


def test_load_track_ds_for_synthetic():
    tr = load_track("synthetic-3100", ds=2.5)
    assert tr.ds == pytest.approx(2.5, rel=0.01)
    assert tr.length == pytest.approx(load_track("synthetic-3100").length, abs=1e-9)
    assert tr.closure_error_m < TOL_M


def test_load_track_unknown_lists_options():
    with pytest.raises(TrackError) as exc:
        load_track("no-such-track")
    msg = str(exc.value)
    for name in bundled_names():
        assert name in msg
    assert "CSV" in msg and "TUMFTM" in msg


# ----------------------------------------------------------------- Track API
def test_kappa_integration_reproduces_xy(bundled: Track):
    x, y, _ = integrate_nodes(bundled)
    assert np.max(np.hypot(x[:-1] - bundled.x, y[:-1] - bundled.y)) < 0.05


def test_resample_preserves_length_and_geometry():
    tr = load_track("synthetic-twisty")
    for ds in (0.5, 2.0, 3.3):
        r = tr.resample(ds)
        assert r.length == tr.length
        assert r.ds == pytest.approx(ds, rel=0.01)
        assert r.length / r.ds == pytest.approx(round(r.length / r.ds), abs=1e-9)
        assert r.s[0] == 0.0 and r.s[-1] < r.length
        assert np.allclose(r.kappa, tr.kappa_at(r.s))
        xr, yr = tr.xy_at(r.s)
        assert np.allclose(r.x, xr) and np.allclose(r.y, yr)
        assert r.meta["resampled_from_ds_m"] == tr.ds
    # a resampled track still integrates to a closed loop
    coarse = tr.resample(2.0)
    x, y, psi = integrate_nodes(coarse)
    assert math.hypot(x[-1] - x[0], y[-1] - y[0]) < 0.2


def test_xy_at_nodes_offsets_and_periodicity():
    tr = load_track("synthetic-3100")
    x, y = tr.xy_at(tr.s)
    assert np.allclose(x, tr.x, atol=1e-12) and np.allclose(y, tr.y, atol=1e-12)
    s = np.array([0.3, 1234.5, 3099.9])
    assert np.allclose(np.column_stack(tr.xy_at(s + tr.length)), np.column_stack(tr.xy_at(s)), atol=1e-6)
    assert np.allclose(np.column_stack(tr.xy_at(s - 2 * tr.length)), np.column_stack(tr.xy_at(s)), atol=1e-6)
    # positive n is to the left of the direction of travel, at distance |n|
    x0, y0, psi = tr.pose_at(s)
    xl, yl = tr.xy_at(s, 4.0)
    assert np.allclose(np.hypot(xl - x0, yl - y0), 4.0)
    cross = np.cos(psi) * (yl - y0) - np.sin(psi) * (xl - x0)
    assert np.all(cross > 0)
    # heading continues by 2*pi per lap
    assert tr.pose_at(10.0 + tr.length)[2] == pytest.approx(tr.pose_at(10.0)[2] + 2 * math.pi)


@settings(max_examples=50, deadline=None)
@given(st.floats(-1e4, 1e4, allow_nan=False))
def test_interpolation_is_periodic(s):
    tr = load_track("synthetic-twisty")
    assert tr.kappa_at(s) == pytest.approx(tr.kappa_at(s + tr.length), abs=1e-9)
    wl, wr = tr.widths_at(s)
    assert wl == pytest.approx(6.0) and wr == pytest.approx(6.0)
    assert abs(tr.kappa_at(s)) <= 1 / tr.min_radius_m + 1e-12


def test_pose_between_nodes_follows_an_arc():
    """Between nodes on a constant-curvature arc, pose_at is exact."""
    r = 50.0
    tr = build([Arc(r, 360.0, "left")], ds=7.0)
    s = np.linspace(0.0, tr.length, 101)
    x, y, psi = tr.pose_at(s)
    assert np.allclose(np.hypot(x, y - r), r, atol=1e-9)  # circle centred at (0, r)
    assert np.allclose(psi, s / r, atol=1e-9)


def test_longest_straight():
    segs = [Straight(300.0), *corner(40.0, 180.0, "left"), Straight(300.0), *corner(40.0, 180.0, "left")]
    tr = build(segs, ds=1.0)
    assert tr.longest_straight_m() == pytest.approx(300.0, abs=1.01)
    # the straight that wraps round s = 0 is found whole
    assert tr.resample(1.0).longest_straight_m() == pytest.approx(300.0, abs=1.01)
    assert build([Arc(100.0, 360.0)]).longest_straight_m() == 0.0


def test_track_is_immutable_and_validated():
    tr = load_track("synthetic-3100")
    with pytest.raises(ValueError):
        tr.kappa[0] = 1.0
    with pytest.raises(AttributeError):
        tr.length = 1.0  # type: ignore[misc]
    n = 10
    s = np.arange(n) * 1.0
    ok = dict(name="t", s=s, kappa=np.zeros(n), w_left=np.ones(n), w_right=np.ones(n),
              x=s, y=np.zeros(n), psi=np.zeros(n), length=10.0)  # fmt: skip
    Track(**ok)
    with pytest.raises(TrackError, match="uniform"):
        Track(**{**ok, "s": s**1.1})
    with pytest.raises(TrackError, match="w_right"):
        Track(**{**ok, "w_right": -np.ones(n)})
    with pytest.raises(TrackError, match="points"):
        Track(**{**ok, "kappa": np.zeros(n + 1)})


# -------------------------------------------------------------------- builder
def test_builder_exact_integration_of_clothoid_corner():
    """A symmetric clothoid-arc-clothoid corner turns by exactly the requested angle."""
    segs = corner(30.0, 90.0, "right", transition_m=20.0)
    assert isinstance(segs[0], Clothoid) and isinstance(segs[1], Arc)
    four = build([*segs, Straight(10.0)] * 4, ds=0.5)
    assert four.turning_number == -1
    assert four.closure_error_m < 1e-9 and four.closure_error_deg < 1e-9
    assert four.min_radius_m == pytest.approx(30.0)
    x, y, _ = integrate_nodes(four)
    assert np.max(np.hypot(x[:-1] - four.x, y[:-1] - four.y)) < 1e-3


def test_builder_closing_solves_for_lengths_and_total():
    segs = [Straight(80.0), *corner(50.0, 90.0, "left", 20.0), Straight(140.0), *corner(50.0, 90.0, "left", 20.0),
            Straight(100.0), *corner(50.0, 90.0, "left", 20.0), Straight(60.0), *corner(50.0, 90.0, "left", 20.0)]  # fmt: skip
    tr = build(segs, closing=[(0, "length"), (4, "length"), (8, "length")], length=1500.0)
    assert tr.length == pytest.approx(1500.0, abs=1e-6)
    assert tr.closure_error_m < 1e-6 and tr.closure_error_deg < 1e-6
    sol = tr.meta["closing_solution"]
    assert set(sol) == {"0.length", "4.length", "8.length"}
    assert all(v > 0 for v in sol.values())


def test_builder_closing_heading_by_arc_angle():
    segs = [Straight(200.0), Arc(60.0, 170.0), Straight(200.0), Arc(60.0, 180.0)]
    tr = build(segs, closing=[(1, "angle_deg"), (2, "length")])
    assert tr.closure_error_m < 1e-6 and tr.closure_error_deg < 1e-6
    assert tr.meta["closing_solution"]["1.angle_deg"] == pytest.approx(180.0)


def test_builder_rejects_open_chain_and_bad_segments():
    with pytest.raises(TrackError, match="do not close"):
        build([Straight(100.0), Arc(50.0, 270.0)])
    with pytest.raises(TrackError, match="do not close"):  # a straight cannot close a sideways gap
        build([Straight(100.0), Arc(50.0, 180.0), Straight(50.0), Arc(60.0, 180.0)], closing=[(0, "length")])
    with pytest.raises(TrackError, match="direction"):
        build([Arc(50.0, 360.0, "up")])  # type: ignore[arg-type]
    with pytest.raises(TrackError, match="radius"):
        build([Arc(-50.0, 360.0)])
    with pytest.raises(TrackError, match="too small"):
        corner(20.0, 10.0, "left", transition_m=20.0)
