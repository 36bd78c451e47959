"""The OCP's lateral bounds keep 1 - n kappa >= 0.1: where a track's usable half-width reaches
towards the centre of curvature the bound is clipped (one TrackWarning saying where and by how
much), and a track with nothing left is refused."""
from __future__ import annotations

import warnings

import numpy as np
import pytest

from winglap.ocp.nlp.layout import X_SCALE
from winglap.ocp.nlp.transcription import MIN_FRAME_FACTOR, fold_safe_bounds
from winglap.ocp.solver.lap import IpoptSettings, LapOCP
from winglap.tracks import TrackWarning
from winglap.tracks.builder import Arc, build
from winglap.tracks.track import Track

R = 40.0  # [m] radius of the circle


def circle(direction: str, inside: float, outside: float = 5.0) -> Track:
    """A circle whose inside half-width is within the radius (the track accepts it) but, less
    the car's half-width, within 10 % of the centre of curvature."""
    c = build([Arc(R, 360.0, direction)], name=f"circle-{direction}", ds=1.0)
    w_in, w_out = np.full(c.s.size, inside), np.full(c.s.size, outside)
    w_left, w_right = (w_in, w_out) if direction == "left" else (w_out, w_in)
    return Track(name=c.name, s=c.s, kappa=c.kappa, w_left=w_left, w_right=w_right, x=c.x, y=c.y,
                 psi=c.psi, length=c.length)


@pytest.mark.parametrize("direction", ["left", "right"])
def test_bounds_near_the_centre_of_curvature_are_clipped_with_one_warning(direction):
    track = circle(direction, inside=38.0)
    with pytest.warns(TrackWarning) as rec:
        ocp = LapOCP(track, ds=5.0, ipopt=IpoptSettings(race=False))
    (w,) = [r for r in rec if issubclass(r.category, TrackWarning)]
    msg = str(w.message)
    assert "\n" not in msg and f"circle-{direction}" in msg and "1 - n kappa >= 0.1" in msg
    assert "by up to 1.00 m" in msg and "s = 0.0 and" in msg  # 38 - 1 (car) - 36 (0.9 R)
    tr = ocp.tr
    n_lo, n_hi = tr.lbx[0::7] * X_SCALE[0], tr.ubx[0::7] * X_SCALE[0]
    inside = n_hi if direction == "left" else n_lo
    np.testing.assert_allclose(np.abs(inside), (1 - MIN_FRAME_FACTOR) * R, rtol=1e-12)
    assert np.all(1 - n_hi * tr.kappa >= MIN_FRAME_FACTOR - 1e-12)
    assert np.all(1 - n_lo * tr.kappa >= MIN_FRAME_FACTOR - 1e-12)
    r = ocp.solve()
    assert np.isfinite(r.lap_time) and np.all(1 - r.traces["n"] * tr.kappa >= MIN_FRAME_FACTOR - 1e-9)


def test_bounds_that_keep_their_distance_are_left_alone():
    track = circle("left", inside=30.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ocp = LapOCP(track, ds=5.0)
    assert ocp.tr.ubx[0] * X_SCALE[0] == pytest.approx(29.0)


def test_nothing_left_between_the_clipped_bounds_is_refused():
    s = np.arange(4) * 1.0
    kappa = np.array([0.0, 0.5, 0.5, -0.5])
    n_lo, n_hi = np.array([-1.0, 1.9, -1.0, -3.0]), np.array([1.0, 3.0, 3.0, 1.0])
    with pytest.raises(ValueError, match=r"track odd cannot be driven at s = 1\.0 m: the radius of curvature 2 m"):
        fold_safe_bounds("odd", s, kappa, n_lo, n_hi)
    lo, hi = fold_safe_bounds("straight", s, np.zeros(4), n_lo, n_hi)  # no curvature: as they are
    assert lo is n_lo and hi is n_hi
