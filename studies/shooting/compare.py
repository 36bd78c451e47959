"""OCP versus forward shooting on one track: lap times, where the time goes, speed traces, gradients.

Library side of :mod:`winglap.studies.shooting.study`.  For a track and a design:

* the OCP (:class:`winglap.ocp.solver.lap.LapOCP`): minimum lap time and multiplier gradient;
* the shooting lap (:class:`winglap.ocp.shooting.simulator.ShootingLap`) on the centre line and on
  the OCP's racing line: lap time and ``jax.grad``;
* the open-loop replay of the OCP's controls (implicit trapezoid; RK4 open loop and with light feedback)
  (:func:`winglap.ocp.shooting.replay.replay_ocp`);
* where the shooting lap loses time: the running time gap against the OCP as
  a function of s, split into corners and straights and into 100-m sectors;
* gradient agreement: cosine similarity and sign agreement on the dominant
  variables (largest |dT/dtheta| x range in the OCP).

:func:`plot_comparison` writes the PNGs (matplotlib Agg).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from winglap.aero import DEFAULT_LAP_MODEL, get_model

from winglap.ocp.shooting.simulator import ShootingLap
from winglap.ocp.shooting.replay import LIGHT_FEEDBACK, replay_ocp

CORNER_KAPPA = 1.0 / 400.0  # [1/m] a node is "corner" above this curvature (radius < 400 m)


@dataclass
class Comparison:
    track: str
    summary: dict
    ocp: object = field(repr=False)  # LapResult
    shoot: dict = field(repr=False)  # reference name -> ShootResult
    grads: dict = field(repr=False)  # name -> (15,) gradient
    gap: dict = field(repr=False)  # reference name -> (s, gap) running time gap
    replay: dict = field(repr=False)  # "open_loop" / "open_loop_rk4" / "light_feedback_rk4" -> ReplayResult


def time_gap(ocp_res, shoot_res, length: float) -> tuple[np.ndarray, np.ndarray]:
    """Running time gap [s] of the shooting lap behind the OCP from the shooting lap's start.

    Both times are taken from the moment each car passes the shooting lap's start
    ``s0``; the gap at ``s0 + L`` is the lap-time difference.
    """
    tr = shoot_res.traces
    s_sh = np.concatenate([[shoot_res.s_start], tr["s"]]) - shoot_res.s_start  # distance from s0
    t_sh = np.concatenate([[0.0], tr["t"]])
    s_o = np.asarray(ocp_res.traces["s"], float)
    t_o = np.asarray(ocp_res.traces["t"], float)
    T_o = float(ocp_res.lap_time)
    s_grid = np.linspace(0.0, length, int(length) + 1)
    s_abs = np.mod(shoot_res.s_start + s_grid, length)
    # OCP time at an absolute s (periodic), re-referenced to its passage at s0
    t_o_ext = np.concatenate([t_o, [T_o]])
    s_o_ext = np.concatenate([s_o, [length]])
    t_o_at = np.interp(s_abs, s_o_ext, t_o_ext)
    t_o0 = np.interp(shoot_res.s_start, s_o_ext, t_o_ext)
    t_o_rel = np.mod(t_o_at - t_o0, T_o)
    t_o_rel[-1] = T_o
    t_sh_rel = np.interp(s_grid, s_sh, t_sh)
    t_sh_rel[-1] = shoot_res.lap_time
    return s_abs, t_sh_rel - t_o_rel


def _where(track, s_abs, gap, bin_m: float = 100.0) -> dict:
    dgap = np.diff(gap)
    kappa = np.abs(np.asarray(track.kappa_at(0.5 * (s_abs[:-1] + s_abs[1:]))))
    corner = kappa > CORNER_KAPPA
    bins = (s_abs[:-1] // bin_m).astype(int)
    per_bin = np.bincount(bins, weights=dgap)
    top = np.argsort(-per_bin)[:5]
    return {
        "lost_in_corners_s": float(dgap[corner].sum()),
        "lost_on_straights_s": float(dgap[~corner].sum()),
        "corner_share_of_lap_m": float(corner.mean() * track.length),
        "worst_100m_sectors": [{"s_from_m": float(b * bin_m), "s_to_m": float((b + 1) * bin_m),
                                "lost_s": float(per_bin[b])} for b in top],
    }


def gradient_agreement(g_ref: np.ndarray, g: np.ndarray, span: np.ndarray, names, n_dominant: int = 5) -> dict:
    """Cosine similarity (in range-scaled units) and sign agreement on the dominant variables of g_ref."""
    a, b = np.asarray(g_ref) * span, np.asarray(g) * span
    cos = float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)))
    dom = np.argsort(-np.abs(a))[:n_dominant]
    agree = [bool(np.sign(a[i]) == np.sign(b[i])) for i in dom]
    return {"cosine": cos, "dominant": [names[i] for i in dom], "sign_agrees": agree,
            "n_sign_agree": int(sum(agree)), "ratio_on_dominant": [float(b[i] / a[i]) for i in dom]}


def aero_sensitivities(model, theta, g: np.ndarray) -> dict:
    """dT/d(wing CLA, CDA, x_CoP): the 15-D gradient projected on the wing's aero (least squares).

    Every design variable acts on the lap only through these three numbers, so
    this is where two lap models can really differ; the 15-D cosine is close to
    1 whenever both are dominated by the downforce direction.
    """
    import jax
    import jax.numpy as jnp

    def wing(t):
        w = model.wing(t)
        return jnp.stack([w.CLA, w.CDA, jnp.asarray(w.x_CoP, dtype=jnp.float64)])

    Jw = np.asarray(jax.jacfwd(wing)(jnp.asarray(theta, dtype=jnp.float64)))  # (3, n)
    d, *_ = np.linalg.lstsq(Jw.T, np.asarray(g), rcond=None)
    resid = float(np.linalg.norm(Jw.T @ d - g) / max(np.linalg.norm(g), 1e-300))
    return {"dT_dCLA_wing": float(d[0]), "dT_dCDA_wing": float(d[1]), "dT_dxCoP_wing": float(d[2]),
            # a wing change is faster iff dCLA * rate > dCDA, rate = -dT/dCLA / dT/dCDA
            "CLA_per_CDA_exchange_rate": float(-d[0] / d[1]) if d[1] != 0 else None,
            "projection_residual": resid}


def compare(track, theta=None, *, ds: float = 2.0, model=DEFAULT_LAP_MODEL, ocp_result=None,
            grid_size: int | None = None, n_steps: int | None = None) -> Comparison:
    """Run the OCP, the two shooting laps and the replays on ``track`` at design ``theta``."""
    from winglap.tracks import load_track

    from winglap.ocp.solver.lap import LapOCP

    if isinstance(track, str):
        track = load_track(track)
    mdl = get_model(model)
    theta = mdl.space.validate(mdl.space.baseline if theta is None else theta)
    span = mdl.space.high - mdl.space.low
    names = mdl.space.names
    t0 = time.perf_counter()
    res = ocp_result if ocp_result is not None else LapOCP(track, ds, mdl).solve(theta)
    t_ocp = time.perf_counter() - t0

    shoot, grads, gaps, timing, aux = {}, {"ocp": np.asarray(res.dT_dtheta)}, {}, {}, {}
    for ref_name, ref in (("centre", "centre"), ("racing_line", res)):
        t0 = time.perf_counter()
        sim = ShootingLap(track, ref, model=mdl, grid_size=grid_size, n_steps=n_steps)
        T, g, ax = sim.value_grad_aux(theta)
        r = sim.simulate(theta)
        timing[ref_name] = time.perf_counter() - t0
        shoot[ref_name], grads[ref_name], aux[ref_name] = r, g, ax
        gaps[ref_name] = time_gap(res, r, track.length)

    replay = {"open_loop": replay_ocp(res, track, model=mdl),  # implicit trapezoid, the OCP's rule
              "open_loop_rk4": replay_ocp(res, track, model=mdl, scheme="rk4"),
              "light_feedback_rk4": replay_ocp(res, track, model=mdl, scheme="rk4", feedback=LIGHT_FEEDBACK)}

    summary = {
        "track": track.name, "length_m": track.length, "aero_model": mdl.name, "ocp_ds_m": res.ds,
        "ocp_lap_s": float(res.lap_time), "ocp_solve_s": t_ocp, "ocp_v_max_kmh": res.v_max_kmh,
        "shooting": {}, "replay": {},
    }
    for ref_name, r in shoot.items():
        s_abs, gap = gaps[ref_name]
        summary["shooting"][ref_name] = {
            "lap_s": r.lap_time, "gap_to_ocp_s": r.lap_time - float(res.lap_time),
            "gap_to_ocp_pct": 100.0 * (r.lap_time / float(res.lap_time) - 1.0),
            "on_track": r.on_track, "min_margin_m": r.min_margin_m,
            "v_max_kmh": float(r.traces["v"].max() * 3.6),
            "where": _where(track, s_abs, gap),
            "gradient_vs_ocp": gradient_agreement(grads["ocp"], grads[ref_name], span, names),
            "aero_sensitivity": aero_sensitivities(mdl, theta, grads[ref_name]),
            "wall_s": timing[ref_name],
        }
    summary["ocp_aero_sensitivity"] = aero_sensitivities(mdl, theta, grads["ocp"])
    for key, rp in replay.items():
        summary["replay"][key] = {
            "diverged": bool(not np.isfinite(rp.lap_time_replay) or not rp.max_n_drift_m < 5.0),
            "lap_s": rp.lap_time_replay, "rel_error_pct": 100.0 * rp.rel_error,
            "max_n_drift_m": rp.max_n_drift_m, "final_n_drift_m": rp.final_n_drift_m,
            "max_v_drift_ms": rp.max_v_drift, "max_bound_excess_m": rp.max_bound_excess_m,
            "centre_on_track": rp.centre_on_track, "s_first_1m_drift": rp.s_drift_1m,
            "feedback": rp.feedback, "rms_steer_correction_rad": rp.rms_steer_correction,
            "rms_steer_ocp_rad": rp.rms_steer_ocp,
        }
    summary["gradients"] = {k: {n: float(x) for n, x in zip(names, v)} for k, v in grads.items()}
    return Comparison(track=track.name, summary=_finite(summary), ocp=res, shoot=shoot, grads=grads,
                      gap=gaps, replay=replay)


def _finite(x):
    """JSON-safe: NaN/inf -> None, numpy scalars -> float."""
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return float(x) if np.isfinite(x) else None
    if isinstance(x, np.bool_):
        return bool(x)
    if isinstance(x, np.integer):
        return int(x)
    return x


def plot_comparison(cmp: Comparison, out_dir, names=None) -> list:
    """Speed traces (OCP, shooting on both lines, replay), time gap, gradients side by side -> PNGs."""
    import matplotlib

    matplotlib.use("Agg")
    from pathlib import Path

    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    res = cmp.ocp
    files = []

    fig, ax = plt.subplots(3, 1, figsize=(12, 10), sharex=True)
    s_o = res.traces["s"]
    ax[0].plot(s_o, res.traces["v"] * 3.6, "k", lw=1.6, label=f"OCP ({res.lap_time:.2f} s)")
    colours = {"centre": "tab:blue", "racing_line": "tab:red"}
    for ref_name, r in cmp.shoot.items():
        st = r.traces["s_track"]
        o = np.argsort(st)
        ax[0].plot(st[o], r.traces["v"][o] * 3.6, color=colours[ref_name], lw=1.0,
                   label=f"shooting, {ref_name.replace('_', ' ')} ({r.lap_time:.2f} s)")
    rp = cmp.replay["open_loop"]
    ax[0].plot(rp.traces["s"][:-1], rp.traces["v"][:-1] * 3.6, ":", color="tab:green",
               lw=1.0, label=f"OCP controls replayed open loop ({rp.lap_time_replay:.2f} s)")
    ax[0].set_ylabel("speed [km/h]")
    ax[0].legend(loc="lower right", fontsize=8)
    ax[0].set_title(f"{cmp.track}: OCP vs forward shooting ({cmp.summary['aero_model']})")
    for ref_name, r in cmp.shoot.items():
        st = r.traces["s_track"]
        o = np.argsort(st)
        ax[1].plot(st[o], r.traces["n"][o], color=colours[ref_name], lw=1.0, label=f"shooting, {ref_name}")
    ax[1].plot(s_o, res.traces["n"], "k", lw=1.2, label="OCP")
    ax[1].set_ylabel("lateral offset n [m]")
    ax[1].legend(loc="lower right", fontsize=8)
    for ref_name, (s_abs, gap) in cmp.gap.items():
        o = np.argsort(s_abs)
        ax[2].plot(s_abs[o], gap[o], ".", ms=1.5, color=colours[ref_name], label=f"shooting, {ref_name}")
    ax[2].set_ylabel("time behind the OCP [s]\n(from the shooting lap's start)")
    ax[2].set_xlabel("s [m]")
    ax[2].legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    p = out / f"speed_{cmp.track}.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    files.append(p)

    names = names or list(cmp.summary["gradients"]["ocp"])
    span = get_model(cmp.summary["aero_model"]).space
    span = span.high - span.low
    fig, ax = plt.subplots(figsize=(12, 5))
    x = np.arange(len(names))
    w = 0.27
    for j, (key, lab) in enumerate((("ocp", "OCP (multipliers)"), ("centre", "shooting, centre line (jax.grad)"),
                                    ("racing_line", "shooting, racing line (jax.grad)"))):
        ax.bar(x + (j - 1) * w, cmp.grads[key] * span, w, label=lab)
    ax.set_xticks(x, names, rotation=60, ha="right", fontsize=8)
    ax.set_ylabel("dT/dtheta x (high - low) [s per design range]")
    g1 = cmp.summary["shooting"]["centre"]["gradient_vs_ocp"]["cosine"]
    g2 = cmp.summary["shooting"]["racing_line"]["gradient_vs_ocp"]["cosine"]
    ax.set_title(f"{cmp.track}: design gradients (cosine vs OCP: centre {g1:.3f}, racing line {g2:.3f})")
    ax.axhline(0, color="k", lw=0.5)
    ax.legend(fontsize=8)
    fig.tight_layout()
    p = out / f"gradients_{cmp.track}.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    files.append(p)
    return files
