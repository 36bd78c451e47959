"""The flap animation (studies/wedge/animation/flap.py): every frame's flap follows the mode at the
car's position, the car is where the frame's time puts it, the files are written; on synthetic laps
and on a ds 8 active solve (slow: ``wedge --active-aero`` writes and skips it)."""
from __future__ import annotations

import json
import math

import imageio_ffmpeg
import numpy as np
import pytest
from PIL import Image

from winglap.aero.active import active_space
from winglap.studies.wedge.animation.flap import (FlapLap, _FlapScene, flap_lap, lap_frames,
                                                  render_flap_animation)
from winglap.studies.wedge.animation.geometry import SPACE, wing_section

OPENING = 14.0


def synthetic_lap(n: int = 120, L: float = 1200.0, *, fixed: bool = True) -> FlapLap:
    """A lap on an ellipse: two zones (one across the line), the mode 1 inside them with ramps of
    three nodes, 0 outside; a speed that is not constant (so time is not proportional to s)."""
    s = np.arange(n) * L / n
    phi = 2 * np.pi * s / L
    x, y = 300.0 * np.cos(phi), 150.0 * np.sin(phi)
    v = 50.0 + 20.0 * np.cos(2 * phi)
    ds = L / n
    t = np.r_[0.0, np.cumsum(ds / v)[:-1]]
    lap_time = float(np.sum(ds / v))
    zones = ((200.0, 500.0), (1000.0, 100.0))
    mask = np.array([1.0 if (200 <= si < 500) or (si >= 1000 or si < 100) else 0.0 for si in s])
    mode = mask.copy()
    for a in (200.0, 1000.0):  # the flap opens over three nodes
        k = int(round(a / ds))
        mode[k:k + 3] = [0.0, 1 / 3, 2 / 3]
    design = SPACE.from_mapping({"chord": 0.28, "flap2_deg": 20.0, "wing_AoA_deg": 6.0})
    return FlapLap(s=s, t=t, x=x, y=y, v=v, mode=mode, mask=mask, length=L, lap_time=lap_time, design=design,
                   opening_deg=OPENING, zones=zones, v_fixed=v - 1.0 if fixed else None,
                   fixed_lap_time=lap_time + 0.1 if fixed else None, track="ellipse", model="made-up")


def test_frames_put_the_car_where_the_time_says():
    lap = synthetic_lap()
    frames = lap_frames(lap, 50)
    assert len(frames) == 50 and frames[0].t == 0.0 and frames[0].s == 0.0
    dt = np.diff([f.t for f in frames])
    np.testing.assert_allclose(dt, lap.lap_time / 50)  # evenly spaced in lap time, the last before the line
    for f in frames:
        # the node the car has passed, and where between it and the next one it is
        k = int(np.searchsorted(lap.t, f.t, side="right")) - 1
        t1 = lap.t[k + 1] if k + 1 < lap.t.size else lap.lap_time
        s1 = lap.s[k + 1] if k + 1 < lap.s.size else lap.length
        w = (f.t - lap.t[k]) / (t1 - lap.t[k])
        assert f.s == pytest.approx(lap.s[k] + w * (s1 - lap.s[k]), abs=1e-9)
        phi = 2 * np.pi * f.s / lap.length
        # linear between nodes on the ellipse: within the chord's sagitta of the true point
        assert math.hypot(f.x - 300 * math.cos(phi), f.y - 150 * math.sin(phi)) < 0.5
    # the slow part of the lap takes more frames per metre
    s = np.array([f.s for f in frames])
    assert np.ptp(np.diff(s)) > 0.3 * np.mean(np.diff(s))


def test_the_flap_follows_the_mode_at_the_car():
    lap = synthetic_lap()
    frames = lap_frames(lap, 240)
    closed = wing_section(lap.design)
    scene = _FlapScene(lap, (640, 360), "test")
    try:
        seen = {"shut": 0, "open": 0, "opening": 0}
        for f in frames:
            m = float(np.interp(f.s, np.r_[lap.s, lap.length], np.r_[lap.mode, lap.mode[0]]))
            assert f.mode == pytest.approx(m, abs=1e-12)
            assert f.opening_deg == pytest.approx(m * OPENING, abs=1e-12)
            scene.update(f)
            sec = scene.section
            # flap2 nose-down by mode x opening, the other elements unchanged
            assert sec["incidence_deg"][2] == pytest.approx(closed["incidence_deg"][2] - m * OPENING, abs=1e-9)
            assert sec["incidence_deg"][:2] == pytest.approx(closed["incidence_deg"][:2], abs=1e-12)
            # about its trailing edge: the pivot stays put, the chord keeps its length
            np.testing.assert_allclose(sec["te"][2], closed["te"][2], atol=1e-12)
            assert np.hypot(*(sec["te"][2] - sec["le"][2])) == pytest.approx(
                np.hypot(*(closed["te"][2] - closed["le"][2])), rel=1e-12)
            # what is drawn is that section, the car where the frame says
            el = sec["elements"][2]
            for poly in (scene.sec_flap2, scene.zoom_flap2):  # (matplotlib closes the outline)
                np.testing.assert_allclose(poly.get_xy()[:len(el)], el, atol=1e-12)
            assert tuple(np.ravel(scene.car_dot.get_data())) == pytest.approx((f.x, f.y))
            xs, vs = scene.v_with.get_data()
            assert xs[-1] == f.s and vs[-1] == pytest.approx(f.v * 3.6) and np.all(np.diff(xs) >= 0)
            assert scene.v_without.get_data()[1][-1] == pytest.approx(f.v_fixed * 3.6)
            seen[f.flap if f.flap != "closing" else "opening"] += 1
            inside = lap.zone_at(f.s) >= 0
            if not inside:  # outside the zones the flap is shut
                assert f.opening_deg == 0.0 and f.flap == "shut"
                np.testing.assert_allclose(sec["elements"][2], closed["elements"][2], atol=1e-12)
            elif f.flap == "open":
                assert f.opening_deg == pytest.approx(OPENING)
                # the leading edge has moved off the closed one by the chord x the angle's chord
                c2 = lap.design[SPACE.index("chord")] * 0.30
                d = np.hypot(*(sec["le"][2] - closed["le"][2]))
                assert d == pytest.approx(2 * c2 * math.sin(math.radians(OPENING) / 2), rel=1e-9)
        assert min(seen.values()) > 0, seen  # frames shut, open and on the ramps
        # across the line: the zone that wraps is found on both sides of it
        assert lap.zone_at(1100.0) == 1 and lap.zone_at(50.0) == 1 and lap.zone_at(150.0) == -1
    finally:
        scene.close()


def test_bad_laps_are_refused():
    lap = synthetic_lap()
    kw = {k: getattr(lap, k) for k in ("s", "t", "x", "y", "v", "mode", "mask", "length", "lap_time", "design",
                                       "opening_deg")}
    with pytest.raises(ValueError, match="mode leaves"):
        FlapLap(**{**kw, "mode": kw["mode"] * 1.5})
    with pytest.raises(ValueError, match="shape"):
        FlapLap(**{**kw, "v": kw["v"][:-1]})
    with pytest.raises(ValueError, match="increase"):
        FlapLap(**{**kw, "lap_time": float(kw["t"][-1])})
    with pytest.raises(ValueError, match="opening_deg"):
        FlapLap(**{**kw, "opening_deg": -1.0})


def test_files_written(tmp_path):
    calls = []
    paths = render_flap_animation(synthetic_lap(fixed=False), tmp_path, duration_s=0.6, fps=10, size=(640, 360),
                                  gif_fps=5, gif_width=320, progress=lambda i, n: calls.append((i, n)))
    assert set(paths) == {"mp4", "gif"} and paths["mp4"].name == "flap_animation.mp4"
    assert calls[-1] == (6, 6) and len(calls) == 6
    assert imageio_ffmpeg.count_frames_and_secs(str(paths["mp4"]))[0] == 6
    with Image.open(paths["gif"]) as im:
        assert im.size == (320, 180) and im.n_frames == 3
    with pytest.raises(ValueError, match="even"):
        render_flap_animation(synthetic_lap(), tmp_path, duration_s=0.2, fps=10, size=(641, 360))


# -- a real lap: synthetic-3100, ds 8 ---------------------------------------------------------------------
@pytest.fixture(scope="module")
def solved():
    from winglap.ocp.active.lap import ActiveLapOCP
    from winglap.tracks import load_track

    track = load_track("synthetic-3100")
    res = ActiveLapOCP(track, ds=8.0, model="seed-incar", zones="auto").solve(fixed=True)
    return res, track


def test_a_solved_lap_shuts_outside_the_zones_and_opens_inside(solved, tmp_path):
    res, track = solved
    lap = flap_lap(res, track)
    assert lap.opening_deg == pytest.approx(res.design[active_space().index("flap2_open_deg")])
    assert lap.v_fixed is not None  # the fixed lap of the same optimum: the speed without the flap
    frames = lap_frames(lap, 400)
    h = float(np.max(np.diff(lap.s)))
    n_in = 0
    for f in frames:
        near_edge = any(min(abs(f.s - a), abs(f.s - b), lap.length - abs(f.s - a), lap.length - abs(f.s - b)) < h
                        for a, b in lap.zones)
        if lap.zone_at(f.s) < 0 and not near_edge:
            assert f.opening_deg < 1e-6 * lap.opening_deg, f  # the mask holds the flap shut
        if f.flap == "open":
            assert lap.zone_at(f.s) >= 0, f
            n_in += 1
    # open where the solution says (mode > 0.5 in open_intervals), for most of those frames
    in_iv = [f for f in frames if any(a + h <= f.s <= b - h for a, b in res.open_intervals())]
    assert in_iv and np.mean([f.mode > 0.99 for f in in_iv]) > 0.9
    assert n_in > 0
    paths = render_flap_animation(lap, tmp_path, duration_s=0.3, fps=10, size=(640, 360), gif=False)
    assert set(paths) == {"mp4"} and paths["mp4"].stat().st_size > 1000


@pytest.mark.slow
def test_wedge_active_aero_writes_the_flap_animation_unless_told_not(tmp_path, capsys):
    from winglap.cli import main

    out = tmp_path / "w"
    args = ["wedge", "--track", "synthetic-3100", "--ds", "8", "--active-aero", "--out", str(out),
            "--max-solves", "2", "--json", "--quiet"]
    assert main(args + ["--no-animation"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert not (out / "flap_animation.mp4").exists() and "flap_animation_mp4" not in s["files"]
    assert main(args + ["--resume"]) == 0  # no solve again; the animations this time
    s = json.loads(capsys.readouterr().out)
    for f in ("flap_animation.mp4", "flap_animation.gif", "fixed/wedge_animation.mp4"):
        assert (out / f).stat().st_size > 10_000, f
    assert s["files"]["flap_animation_mp4"] == str(out / "flap_animation.mp4")
