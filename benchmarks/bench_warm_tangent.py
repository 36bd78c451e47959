"""Warm re-solves from the tangential predictor against the plain primal-dual warm start.

For 13 design changes from the baseline (small ones of 1-5 mm chord, flap, Gurney and span; larger
ones of wing incidence, 10 mm chord and 3 mm Gurney) on each track, three warm starts from the
baseline solution:

* ``plain``: the previous primal-dual point as it is (``IpoptSettings(warm_tangent=False)``);
* ``tangent``: the tangential predictor with the barrier held at its floor, whatever the change
  (``tangent_max_flips`` unlimited);
* ``default``: the product's rule: the tangent while the predictor changes at most
  ``tangent_max_flips`` multiplier signs (active-set changes), the plain start otherwise.

Prints per change the predictor's count of active-set changes, each start's iterations and wall time,
and per track the totals over the small and the large changes.  Each timed solve follows the
baseline solution's factorisation, as a warm re-solve after a solve does.

Then, on synthetic-3100 at ds 2, warm re-solves (the product's default) after steps in random
directions of 0.5, 1 and 2 % of the design ranges (8 each), against the median one-process cold
solve: how the warm/cold ratio (target at most 15 %) spreads beyond the 1-3 mm chord changes of
bench_ocp.

    python benchmarks/bench_warm_tangent.py [--tracks synthetic-3100,Spielberg,Monza,Catalunya] [--ds 2.5]
                                            [--random-only]
"""
from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

from winglap.ocp.solver.lap import IpoptSettings, LapOCP
from winglap.tracks import load_track

SHARED = Path(__file__).resolve().parents[2] / "shared" / "tracks"
SMALL = [("chord", 0.001), ("chord", 0.002), ("chord", 0.003), ("chord", 0.005), ("chord", -0.002),
         ("flap1_deg", 0.5), ("gurney_mm", 1.0), ("span", 0.01), ("flap2_deg", 1.0)]
LARGE = [("wing_AoA_deg", 0.3), ("wing_AoA_deg", -0.3), ("chord", 0.01), ("gurney_mm", 3.0)]
MODES = ("plain", "tangent", "default")


def _track(name: str):
    csv = SHARED / f"{name}.csv"
    return load_track(str(csv) if csv.exists() else name)


def run_track(name: str, ds: float) -> dict:
    track = _track(name)
    ocp = LapOCP(track, ds=ds, ipopt=IpoptSettings(race=False))
    base_res = ocp.solve()
    base = ocp.last_solution
    default_flips = ocp.ipopt.tangent_max_flips
    print(f"{name} ds={ds:g}: {ocp.tr.N} nodes, cold {base_res.iterations} it, lap {base_res.lap_time:.3f} s; "
          f"iterations and wall per warm start ({' | '.join(MODES)})", flush=True)
    tot = {(m, k): [0, 0.0] for m in MODES for k in ("small", "large")}
    for kind, changes in (("small", SMALL), ("large", LARGE)):
        for pname, d in changes:
            th = ocp.space.baseline.copy()
            th[ocp.space.names.index(pname)] += d
            row, flips = [], None
            for mode in MODES:
                ocp.ipopt.warm_tangent = mode != "plain"
                ocp.ipopt.tangent_max_flips = 10 ** 9 if mode == "tangent" else default_flips
                ocp.sensitivity().tangent_at(base.x, base.p, base.lam_g, base.lam_x)  # as after the base solve
                t0 = time.perf_counter()
                r = ocp.solve(th, warm=base)
                wall = time.perf_counter() - t0
                if mode == "tangent":
                    flips = r.warm_mode.split(", ")[1]
                row.append(f"{r.iterations:3d} it {wall:5.2f} s")
                tot[(mode, kind)][0] += r.iterations
                tot[(mode, kind)][1] += wall
            print(f"  {pname} {d:+g} ({kind}; {flips}): " + " | ".join(row), flush=True)
    ocp.ipopt.warm_tangent, ocp.ipopt.tangent_max_flips = True, default_flips
    for kind in ("small", "large"):
        print(f"  {name} totals over the {kind} changes: " + " | ".join(
            f"{m} {tot[(m, kind)][0]} it {tot[(m, kind)][1]:.1f} s" for m in MODES), flush=True)
    return tot


def random_steps(n_each: int = 8, seed: int = 7):
    import numpy as np

    ocp = LapOCP(load_track("synthetic-3100"), ds=2.0, ipopt=IpoptSettings(race=False))
    colds = []
    for _ in range(3):
        t0 = time.perf_counter()
        ocp.solve()
        colds.append(time.perf_counter() - t0)
    cold = statistics.median(colds)
    base = ocp.last_solution
    span = ocp.space.high - ocp.space.low
    rng = np.random.default_rng(seed)
    print(f"synthetic-3100 ds=2, one-process cold solve (without the build) median {cold:.2f} s; warm re-solves "
          f"after random steps, {n_each} per size:", flush=True)
    allw = []
    for frac in (0.005, 0.01, 0.02):
        walls, its = [], []
        for _ in range(n_each):
            d = rng.standard_normal(span.size)
            th = np.clip(ocp.space.baseline + frac * d / np.linalg.norm(d) * span, ocp.space.low, ocp.space.high)
            ocp.sensitivity().tangent_at(base.x, base.p, base.lam_g, base.lam_x)  # as after the base solve
            t0 = time.perf_counter()
            r = ocp.solve(th, warm=base)
            walls.append(time.perf_counter() - t0)
            its.append(r.iterations)
        allw += walls
        tw = statistics.median(walls)
        print(f"  {frac:.1%} of the ranges: iterations {' '.join(map(str, its))}; wall median {tw:.2f} s = "
              f"{100 * tw / cold:.1f} % of the cold solve (max {max(walls):.2f} s)", flush=True)
    tw = statistics.median(allw)
    print(f"  all {len(allw)}: wall median {tw:.2f} s = {100 * tw / cold:.1f} % of the cold solve (target <= 15 %)")


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--tracks", default="synthetic-3100,Spielberg,Monza,Catalunya")
    ap.add_argument("--ds", type=float, default=2.5, help="grid step [m] (synthetic-3100 is solved at 2)")
    ap.add_argument("--random-only", action="store_true", help="only the random steps on synthetic-3100")
    a = ap.parse_args(argv)
    random_steps()
    if a.random_only:
        return
    grand = {}
    for name in a.tracks.split(","):
        if not name.startswith("synthetic") and not (SHARED / f"{name}.csv").exists():
            print(f"{name}: skipped ({SHARED} has no {name}.csv)")
            continue
        tot = run_track(name, 2.0 if name == "synthetic-3100" else a.ds)
        for k, v in tot.items():
            g = grand.setdefault(k, [0, 0.0])
            g[0] += v[0]
            g[1] += v[1]
    for kind in ("small", "large"):
        print(f"all tracks, {kind} changes: " + " | ".join(
            f"{m} {grand[(m, kind)][0]} it {grand[(m, kind)][1]:.1f} s" for m in MODES if (m, kind) in grand))


if __name__ == "__main__":
    main()
