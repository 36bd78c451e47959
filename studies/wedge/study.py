"""The wedge: the L/D-max wing versus the lap-time-optimal wing on one track.

    python -m winglap.studies.wedge --track synthetic-3100 --out wedge-out     (or: winglap wedge ...)

Pass A maximises the wing's L/D over the design box and solves the lap at that
wing; pass B minimises the lap time itself (projected trust-region Newton on
the multiplier gradient and reduced Hessian, one warm-started OCP solve per
iterate).  Writes the results file (:mod:`winglap.studies.wedge.results`), ``history.json`` after
every solve (``--resume`` continues from it), the plots and the animation, and
prints the three wings side by side.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from winglap.aero import DEFAULT_LAP_MODEL, get_model
from winglap.studies.optimise import History, ld_max, lap_optimal_newton
from winglap.ocp.solver.lap import LapOCP
from winglap.studies.wedge.plots import plot_design_bars, plot_history, plot_speed_difference
from winglap.studies.wedge.results import save_wedge
from winglap.tracks import load_track


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def run_wedge(track_spec: str, out_dir: str | Path, *, ds: float = 2.0, model: str = DEFAULT_LAP_MODEL,
              max_solves: int = 25, resume: bool = False, animation: bool = True) -> dict:
    """Run the study; returns the summary (laps [s], the three wings, the outer loop, the files)."""
    t_start = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    model = get_model(model)
    if not model.symbolic:  # refuse before any solve, not after pass A
        raise ValueError(
            f"wedge: aero model {model.name!r} is an external solver without second derivatives, and the "
            "wedge's outer loop is a Newton method on the design Hessian; optimise an external wing with "
            "winglap.studies.external_trust_region.lap_optimal_trust_region (see docs/external_solver.md)")
    sp = model.space
    track = load_track(track_spec)
    log(f"wedge: {track.name} ({track.length:.0f} m), ds {ds} m, aero {model.name}")

    theta_init = sp.baseline
    theta_ld = ld_max(model)
    ocp = LapOCP(track, ds=ds, model=model)
    r_init = ocp.solve(theta_init)
    log(f"  baseline wing: lap {r_init.lap_time:.4f} s ({r_init.iterations} it)")
    r_ld = ocp.solve(theta_ld)
    log(f"  L/D-max wing (L/D {model.summary(theta_ld)['L_over_D']:.2f}): lap {r_ld.lap_time:.4f} s")

    hist_file = out / "history.json"
    history, start = History(), theta_init
    if resume and hist_file.exists():
        history = History.from_json(json.loads(hist_file.read_text()))
        if len(history):
            start = history.design[int(np.argmin(history.lap))]
            log(f"  resuming from {hist_file} ({len(history)} solves done)")

    def write_history(h: History) -> None:
        tmp = hist_file.with_suffix(".tmp")
        tmp.write_text(json.dumps(h.to_json()))
        tmp.replace(hist_file)

    log("  lap-time-optimal wing (outer loop):")
    opt = lap_optimal_newton(ocp, start, max_solves=max_solves, history=history, on_solve=write_history)
    log(f"  outer loop: {opt.message}")
    r_opt = opt.result
    h = opt.history
    n_solves = len(h) + 2  # + the baseline and L/D-max solves
    wall = time.perf_counter() - t_start
    data = {
        "placeholder_flag": False,
        "design_names": np.array(sp.names),
        "theta_init": theta_init, "theta_opt": r_opt.design, "theta_ld_opt": theta_ld,
        "design_history": np.array(h.design), "adjoint_history": np.array(h.gradient),
        "lap_history": np.array(h.lap), "cla_history": np.array(h.cla), "cda_history": np.array(h.cda),
        "cop_history": np.array(h.cop),
        "lap_opt": r_opt.lap_time, "lap_ld_opt": r_ld.lap_time, "lap_init": r_init.lap_time,
        "cla_ld_opt": model.evaluate(theta_ld)[0], "cda_ld_opt": model.evaluate(theta_ld)[1],
        "ld_ratio_lt_opt": model.summary(r_opt.design)["L_over_D"],
        "ld_ratio_ld_opt": model.summary(theta_ld)["L_over_D"],
        "wall_time_total_s": wall, "wall_time_per_iter_s": (h.wall[-1] / len(h)) if len(h) else 0.0,
        "n_su2_calls": n_solves,
        "track": track.name, "aero_model": model.name, "ds": ocp.tr.h, "method": "projected trust-region Newton",
    }
    results_file = save_wedge(out / "wedge.npz", data)
    files = {"results": results_file,
             "history_plot": plot_history(data, out / "history.png"),
             "design_plot": plot_design_bars(data, out / "designs.png"),
             "speed_difference": plot_speed_difference(r_opt, r_ld, track, out / "speed_difference.png")}
    if animation:
        try:
            from winglap.studies.wedge.animation.render import render_animation
        except ImportError:  # pragma: no cover - the renderer ships with the package
            log("  animation renderer not available; skipped")
        else:
            log("  rendering the animation ...")
            files.update(render_animation(data, out))
    summary = {
        "lap_init": r_init.lap_time, "lap_ld_opt": r_ld.lap_time, "lap_opt": r_opt.lap_time,
        "ld_ratio_ld_opt": data["ld_ratio_ld_opt"], "ld_ratio_lt_opt": data["ld_ratio_lt_opt"],
        "theta_ld_opt": sp.to_dict(theta_ld), "theta_opt": sp.to_dict(r_opt.design),
        "n_solves": n_solves, "results_file": str(results_file),
        "track": track.name, "aero_model": model.name,
        "wings": {lab: {**model.summary(th), "lap_time_s": r.lap_time} for lab, th, r in
                  (("baseline", theta_init, r_init), ("ld_max", theta_ld, r_ld), ("lap_opt", r_opt.design, r_opt))},
        "outer_loop": {"message": opt.message, "solves": len(h), "wall_s": opt.wall_s},
        "wall_time_total_s": time.perf_counter() - t_start,
        "files": {k: str(v) for k, v in files.items()},
    }
    return summary


def table(summary: dict) -> str:
    """The three wings side by side."""
    from winglap.aero import REAR_WING

    w = summary["wings"]
    cols = ("baseline", "ld_max", "lap_opt")
    head = f"{'':30s}{'baseline':>14s}{'L/D-max':>14s}{'lap-optimal':>14s}"
    rows = [f"wedge on {summary['track']} (aero {summary['aero_model']})", head]

    def row(label, vals, fmt):
        rows.append(f"{label:30s}" + "".join(f"{v:>14{fmt}}" for v in vals))

    row("lap time [s]", [w[c]["lap_time_s"] for c in cols], ".3f")
    row("wing CLA [m^2]", [w[c]["CLA"] for c in cols], ".4f")
    row("wing CDA [m^2]", [w[c]["CDA"] for c in cols], ".4f")
    row("wing L/D [-]", [w[c]["L_over_D"] for c in cols], ".3f")
    row("wing x_CoP [-]", [w[c]["x_CoP"] for c in cols], ".4f")
    base = dict(zip(REAR_WING.names, REAR_WING.baseline))
    for n, u in zip(REAR_WING.names, REAR_WING.units):
        row(f"{n} [{u}]", [base[n], summary["theta_ld_opt"][n], summary["theta_opt"][n]], ".4g")
    d = summary["lap_opt"] - summary["lap_ld_opt"]
    rows.append(f"lap-optimal minus L/D-max wing: {d:+.3f} s "
                f"({'the lap-optimal wing is faster' if d < 0 else 'no gain over the L/D-max wing'}); "
                f"minus baseline: {summary['lap_opt'] - summary['lap_init']:+.3f} s")
    rows.append(f"{summary['n_solves']} OCP solves, {summary['wall_time_total_s']:.1f} s; "
                f"results: {summary['results_file']}")
    return "\n".join(rows)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--track", default="synthetic-3100")
    ap.add_argument("--out", default="wedge-out")
    ap.add_argument("--ds", type=float, default=2.0)
    ap.add_argument("--aero", default=DEFAULT_LAP_MODEL)
    ap.add_argument("--max-solves", type=int, default=25)
    ap.add_argument("--resume", action="store_true")
    ap.add_argument("--no-animation", action="store_true")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    s = run_wedge(a.track, a.out, ds=a.ds, model=a.aero, max_solves=a.max_solves, resume=a.resume,
                  animation=not a.no_animation)
    print(json.dumps(s, default=float) if a.json else table(s))
    return 0


if __name__ == "__main__":
    sys.exit(main())
