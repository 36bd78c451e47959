"""Active-aero benchmark: the lap with the movable flap against the fixed-wing lap on the same
track and grid.  Prints measured medians, their ratio and the lap-time and top-speed gains.

Wall time = building the NLP + the Ipopt solve (+ the design gradient, which both compute),
imports excluded, as ``solve_wall_s`` + ``build_wall_s`` report them.  Each lap is timed as
``winglap solve`` runs it (its first two cold guesses raced on two cores when a core is free)
and in one process.  The active lap's cold start is the default direct one, the active NLP from
the quasi-steady guess (``ActiveLapOCP(cold="direct")``); the fixed lap of the same local optimum
that ``winglap solve --active-aero`` reports beside it (``solve(fixed=True)``: the flap held
closed, warm-started from the active lap) is timed on top, and so is the two-phase start (the
fixed-wing lap first, then the active one warm from it, ``cold="two-phase"``).  The ratios
compare like with like.

    python benchmarks/bench_active_aero.py [--repeat 3] [--model seed-incar] [--opening DEG] [--skip-catalunya]
"""
from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np

from winglap.aero.active import active_space
from winglap.ocp.active.lap import ActiveLapOCP
from winglap.ocp.solver.lap import IpoptSettings, LapOCP
from winglap.ocp.solver.race import race_possible
from winglap.tracks import load_track

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "tracks"
TARGET_RATIO = 1.5


def timed(make, solve):
    t0 = time.perf_counter()
    ocp = make()
    res = solve(ocp)
    return time.perf_counter() - t0, res, ocp


def median_of(repeat, make, solve):
    runs = [timed(make, solve) for _ in range(repeat)]
    return statistics.median(w for w, _, _ in runs), runs[-1][1], runs[-1][2], [w for w, _, _ in runs]


def case(track, ds, model, theta, repeat):
    th15 = theta[:15]
    one = IpoptSettings(race=False)
    fmt = lambda ws: " / ".join(f"{w:.2f}" for w in ws)  # noqa: E731
    its = lambda r: " + ".join(str(a["iterations"]) for a in r.attempts)  # noqa: E731
    active = lambda ipopt=None, cold="direct": (  # noqa: E731
        lambda: ActiveLapOCP(track, ds, model, zones="auto", ipopt=ipopt, cold=cold))
    rows = {}
    for key, make, solve in (
            ("fixed wing, raced", lambda: LapOCP(track, ds, model), lambda o: o.solve(th15)),
            ("fixed wing, one process", lambda: LapOCP(track, ds, model, ipopt=one), lambda o: o.solve(th15)),
            ("active, direct, raced", active(), lambda o: o.solve(theta)),
            ("active, direct, one process", active(one), lambda o: o.solve(theta)),
            ("active + its fixed lap (solve --active-aero), raced", active(), lambda o: o.solve(theta, fixed=True)),
            ("active + its fixed lap, one process", active(one), lambda o: o.solve(theta, fixed=True)),
            ("active, two-phase, raced", active(cold="two-phase"), lambda o: o.solve(theta)),
            ("active, two-phase, one process", active(one, "two-phase"), lambda o: o.solve(theta))):
        rows[key] = median_of(repeat, make, solve)
    r_act, o_act = rows["active + its fixed lap (solve --active-aero), raced"][1:3]
    print(f"{track.name} ds={ds} ({r_act.n_nodes} nodes), aero {model}, opening {theta[15]:g} deg, zones "
          f"({o_act.zone_source}): " + ", ".join(f"{z['start_m']:.0f}-{z['end_m']:.0f} m" for z in r_act.zones))
    for key, (w, r, _, ws) in rows.items():
        print(f"  {key:52s} median {w:6.2f} s ({fmt(ws)}), {its(r) if hasattr(r, 'attempts') else r.iterations} it, "
              f"lap {r.lap_time:.6f} s")
    w = {k: v[0] for k, v in rows.items()}
    ratio_raced = w["active, direct, raced"] / w["fixed wing, raced"]
    ratio_one = w["active, direct, one process"] / w["fixed wing, one process"]
    print(f"  ratio active / fixed (the direct start, the default): {ratio_raced:.2f} raced, {ratio_one:.2f} in one "
          f"process (target <= {TARGET_RATIO}); with its fixed lap {w['active + its fixed lap (solve --active-aero), raced'] / w['fixed wing, raced']:.2f}"
          f" / {w['active + its fixed lap, one process'] / w['fixed wing, one process']:.2f}; two-phase "
          f"{w['active, two-phase, raced'] / w['fixed wing, raced']:.2f} / "
          f"{w['active, two-phase, one process'] / w['fixed wing, one process']:.2f}")
    two = rows["active, two-phase, raced"][1]
    print(f"  laps: direct {r_act.lap_time:.6f} s, two-phase {two.lap_time:.6f} s; fixed lap from the active one "
          f"{r_act.fixed_lap_time:.6f} s, cold fixed {rows['fixed wing, raced'][1].lap_time:.6f} s")
    print(f"  gain with the flap (against the fixed lap of the same local optimum): lap "
          f"{r_act.fixed_lap_time - r_act.lap_time:.4f} s ({r_act.fixed_lap_time:.4f} -> {r_act.lap_time:.4f} s), "
          f"top speed {r_act.v_max_kmh - r_act.fixed_v_max_kmh:+.2f} km/h ({r_act.fixed_v_max_kmh:.2f} -> "
          f"{r_act.v_max_kmh:.2f} km/h); open at " + ", ".join(f"{a:.0f}-{b:.0f} m" for a, b in r_act.open_intervals()))
    c, o = r_act.car_aero["closed"], r_act.car_aero["open"]
    print(f"  car aero closed CLA {c['CLA']:.4f} CDA {c['CDA']:.4f}; open CLA {o['CLA']:.4f} CDA {o['CDA']:.4f} m^2 "
          f"({100 * (o['CDA'] / c['CDA'] - 1):+.1f} % drag, {100 * (o['CLA'] / c['CLA'] - 1):+.1f} % downforce)")
    return {"ratio_one": ratio_one, "ratio_raced": ratio_raced}


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--model", default="seed-incar", help="aero model with a flap2 (seed, seed-incar, vlm, viscous)")
    ap.add_argument("--opening", type=float, default=None,
                    help="flap2_open_deg [deg] (default: the design space's baseline)")
    ap.add_argument("--skip-catalunya", action="store_true")
    a = ap.parse_args(argv)
    theta = active_space().baseline.copy()
    if a.opening is not None:
        theta[15] = a.opening
    print(f"cold fixed-wing solves race their first two guesses: {'yes' if race_possible(None, 0) else 'no'}; "
          f"every solve includes building its NLP and the design gradient; median of {a.repeat}")
    out = [case(load_track("synthetic-3100"), 2.0, a.model, theta, a.repeat)]
    cat = SHARED / "Catalunya.csv"
    if not a.skip_catalunya:
        if cat.exists():
            out.append(case(load_track(cat), 2.5, a.model, theta, a.repeat))
        else:
            print(f"Catalunya: {cat} not found, skipped")
    worst = max(r["ratio_raced"] for r in out)
    worst1 = max(r["ratio_one"] for r in out)
    print(f"largest ratio active / fixed (direct start): {worst:.2f} raced, {worst1:.2f} in one process (target <= {TARGET_RATIO}: "
          f"{'met' if max(worst, worst1) <= TARGET_RATIO else 'NOT met'})")
    return 0 if np.isfinite(worst) else 1


if __name__ == "__main__":
    raise SystemExit(main())
