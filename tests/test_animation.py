"""Optimisation animation (studies/wedge/animation/): a short MP4 + GIF, frame count, size, codec; timeline; geometry."""
from __future__ import annotations

import math

import imageio.v2 as iio
import imageio_ffmpeg
import numpy as np
import pytest
from PIL import Image

from winglap.aero import REAR_WING
from winglap.studies.wedge.results import check_schema
from winglap.studies.wedge.animation import (
    _SpriteFont, ease, frame_states, keyframes, planform_outlines, render_animation, tip_tau, wing_section,
)

SP = REAR_WING


def synthetic_results(n_iter: int = 4, *, best_not_last: bool = True) -> dict:
    """A results dict of the wedge schema: baseline -> an in-bounds design, made-up lap/CLA/CDA values."""
    base = SP.baseline
    target = SP.from_mapping({"chord": 0.36, "span": 1.62, "sweep_deg": 12.0, "twist_deg": -1.0, "flap1_deg": 14.0,
                              "flap2_deg": 22.0, "dihedral_deg": 1.5, "gurney_mm": 14.0, "wing_AoA_deg": 7.0,
                              "tip_washout_deg": 1.5})
    s = np.linspace(0.0, 1.0, n_iter)
    designs = base + s[:, None] ** 0.7 * (target - base)
    lap = 90.0 - 1.2 * s ** 0.5
    if best_not_last and n_iter >= 3:
        lap[-1] = lap[-2] + 0.03  # a line-search trial that ended worse than the best
    best = int(np.argmin(lap))
    cla = 1.45 + 2.0 * s
    cda = 0.49 + 0.55 * s
    data = {
        "placeholder_flag": False, "design_names": np.array(SP.names),
        "theta_init": base, "theta_opt": designs[best], "theta_ld_opt": designs[1],
        "design_history": designs, "adjoint_history": np.zeros_like(designs),
        "lap_history": lap, "cla_history": cla, "cda_history": cda, "cop_history": np.full(n_iter, 0.45),
        "lap_opt": float(lap[best]), "lap_ld_opt": float(lap[1]), "lap_init": float(lap[0]),
        "cla_ld_opt": float(cla[1]), "cda_ld_opt": float(cda[1]),
        "ld_ratio_lt_opt": float(cla[best] / cda[best]), "ld_ratio_ld_opt": float(cla[1] / cda[1]),
        "wall_time_total_s": 1.0, "wall_time_per_iter_s": 0.25, "n_su2_calls": n_iter,
        "track": "synthetic test", "aero_model": "made-up", "method": "none",
    }
    check_schema(data, "synthetic")
    return data


def test_short_mp4_and_gif(tmp_path):
    calls = []
    paths = render_animation(synthetic_results(), tmp_path, duration_s=2.0, fps=10, size=(1280, 720),
                             gif=True, gif_fps=10, gif_width=640, progress=lambda i, n: calls.append((i, n)))
    assert set(paths) == {"mp4", "gif"}
    mp4, gif = paths["mp4"], paths["gif"]
    assert mp4.is_file() and mp4.stat().st_size > 10_000
    assert calls[-1] == (20, 20) and len(calls) == 20

    n, secs = imageio_ffmpeg.count_frames_and_secs(str(mp4))
    assert n == 20
    assert secs == pytest.approx(2.0, abs=0.11)
    reader = iio.get_reader(mp4)
    try:
        meta = reader.get_meta_data()
        assert meta["codec"] == "h264"
        assert tuple(meta["size"]) == (1280, 720)
        assert meta["fps"] == pytest.approx(10.0)
        assert meta["pix_fmt"].startswith("yuv420p")
        frames = [f for f in reader]
    finally:
        reader.close()
    assert len(frames) == 20
    assert frames[0].shape == (720, 1280, 3)
    first, last = frames[0].astype(float), frames[-1].astype(float)
    assert np.std(first) > 20  # not a blank canvas
    assert np.abs(first - last).mean() > 0.5  # the wing, the clock and the numbers moved
    assert np.abs(frames[0].astype(float) - frames[1].astype(float)).mean() < 0.5  # the start is held

    with Image.open(gif) as im:
        assert im.format == "GIF"
        assert im.size == (640, 360)
        assert im.n_frames == 20


def test_no_gif_and_bad_size(tmp_path):
    paths = render_animation(synthetic_results(3), tmp_path, duration_s=0.4, fps=10, size=(640, 368), gif=False)
    assert set(paths) == {"mp4"}
    assert imageio_ffmpeg.count_frames_and_secs(str(paths["mp4"]))[0] == 4
    with pytest.raises(ValueError, match="even"):
        render_animation(synthetic_results(3), tmp_path, duration_s=0.4, fps=10, size=(641, 360))


@pytest.mark.parametrize("n_iter", [3, 5, 40])
def test_timeline_clock_from_baseline_to_optimum(n_iter):
    res = synthetic_results(n_iter)
    kf = keyframes(res)
    fps, n_frames = 30, 720
    st = frame_states(kf, n_frames, fps)
    assert len(st) == n_frames
    laps = np.array([s.lap for s in st])
    # held for a second at both ends, clock from lap_init to lap_opt
    assert np.all(laps[:fps] == res["lap_init"])
    assert np.all(laps[-fps:] == pytest.approx(res["lap_opt"], abs=0)) and laps[-1] == res["lap_opt"]
    np.testing.assert_array_equal(st[0].design, res["theta_init"])
    np.testing.assert_allclose(st[-1].design, res["theta_opt"])
    # the best row is not the last: one extra key frame moves back to it
    assert len(kf) == n_iter + 1 and kf.label[-1].startswith("optimum")
    # every history row is passed through, and between rows the clock stays between the two values
    u = np.array([s.u for s in st])
    for k in range(len(kf)):
        assert np.any(np.isclose(u, k, atol=0.5 * (len(kf) - 1) / (n_frames - 2 * fps)))
    for s in st:
        k = min(int(math.floor(s.u)), len(kf) - 2)
        lo, hi = sorted((kf.lap[k], kf.lap[k + 1]))
        assert lo - 1e-12 <= s.lap <= hi + 1e-12
    assert st[0].label == f"iteration 1 / {n_iter}"


def test_history_ending_on_the_optimum_has_no_extra_keyframe():
    res = synthetic_results(4, best_not_last=False)
    kf = keyframes(res)
    assert len(kf) == 4 and kf.label[-1] == "optimum = iteration 4 / 4"


def test_history_not_starting_at_the_baseline():
    res = synthetic_results(4)
    res["design_history"] = res["design_history"][1:]
    for k in ("lap_history", "cla_history", "cda_history"):
        res[k] = res[k][1:]
    kf = keyframes(res)
    assert kf.label[0] == "baseline" and kf.lap[0] == res["lap_init"] and math.isnan(kf.cla[0])
    st = frame_states(kf, 60, 10)
    assert st[0].lap == res["lap_init"] and st[-1].lap == res["lap_opt"]


def test_ease():
    f = np.linspace(0, 1, 101)
    e = ease(f)
    assert e[0] == 0 and e[-1] == 1 and np.all(np.diff(e) >= 0)
    assert ease(0.5) == pytest.approx(0.5)
    assert (ease(0.01) - ease(0.0)) < 0.01 * 0.1  # slow in
    assert (ease(1.0) - ease(0.99)) < 0.01 * 0.1  # slow out


def test_section_follows_the_vlm_conventions():
    th = SP.from_mapping({"wing_AoA_deg": 6.0, "flap1_deg": 10.0, "flap2_deg": 20.0, "chord": 0.32,
                          "gurney_mm": 12.0})
    sec = wing_section(th)
    assert sec["incidence_deg"] == pytest.approx([6.0, 16.0, 36.0])
    c = 0.32
    for pts, frac, inc, le in zip(sec["elements"], (1.0, 0.45, 0.30), sec["incidence_deg"], sec["le"]):
        te = 0.5 * (pts[0] + pts[-1])  # the loop runs upper TE -> LE -> lower TE
        chord = te - le
        assert np.hypot(*chord) == pytest.approx(frac * c, rel=0.02)
        # inverted wing: positive incidence lifts the trailing edge (side view, z up)
        assert math.degrees(math.atan2(chord[1], chord[0])) == pytest.approx(inc, abs=0.5)
    g = sec["gurney"]
    assert np.hypot(*(g[1] - g[0])) == pytest.approx(0.012)
    n = g[1] - g[0]
    d2 = math.radians(sec["incidence_deg"][2])
    assert n @ np.array([math.cos(d2), math.sin(d2)]) == pytest.approx(0.0, abs=1e-12)  # normal to the chord
    assert n @ np.array([-math.sin(d2), math.cos(d2)]) > 0  # on the pressure side (up, away from the ground)
    # twist rotates the stack about the mainplane leading edge
    tip = wing_section(th, tau=math.radians(3.0))
    assert tip["incidence_deg"] == pytest.approx([9.0, 19.0, 39.0])
    np.testing.assert_allclose(tip["le"][0], [0.0, 0.0], atol=1e-15)


def test_planform_span_and_sweep():
    th = SP.from_mapping({"span": 1.6, "sweep_deg": 20.0, "twist_deg": 0.0, "tip_washout_deg": 0.0})
    outs = planform_outlines(th, n_span=21)
    mp = outs[0]
    assert mp[:, 0].min() == pytest.approx(-0.8) and mp[:, 0].max() == pytest.approx(0.8)
    le = mp[:21, 1]  # along the leading edge, left tip to right
    assert le[0] - le[10] == pytest.approx(0.8 * math.tan(math.radians(20.0)), rel=1e-6)
    assert tip_tau(SP.from_mapping({"twist_deg": -2.0, "tip_washout_deg": 1.5})) == pytest.approx(math.radians(-3.5))


@pytest.mark.parametrize("size, weight", [(7.2, "normal"), (12, "normal"), (30, "bold")])
def test_sprite_text_matches_matplotlib(size, weight):
    """The glyph compositor draws the pixels matplotlib's text draws (to whole-pixel pen positions).

    (Shifting the reference by one pixel gives a mean difference of ~6 grey levels.)
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    s = "41.707 s  CLA 4.554 m²  −10.199°"
    fig = Figure(figsize=(8.0, 0.8), dpi=100, facecolor="white")
    canvas = FigureCanvasAgg(fig)
    fig.text(10 / 800, 1 - 50 / 80, s, family="DejaVu Sans Mono", size=size, weight=weight, color="black",
             va="baseline")
    canvas.draw()
    ref = np.asarray(canvas.buffer_rgba())[:, :, :3].astype(float)
    buf = np.full((80, 800, 4), 255, np.uint8)
    _SpriteFont(size, 100, weight).draw(buf, s, 10, 50, (0, 0, 0))
    out = buf[:, :, :3].astype(float)
    ink_ref, ink_out = (255 - ref).sum(), (255 - out).sum()
    assert ink_ref > 1e4  # something was drawn
    assert ink_out == pytest.approx(ink_ref, rel=0.01)
    assert np.abs(ref - out).mean() < 0.5
