"""How accurate a warm re-solve is, against the cold solve and a tightly converged one.

For small design changes from the baseline on synthetic-3100 (ds 2 m), three solves of the
changed design: cold (the product's default settings), warm from the baseline solution (primal
and dual) and a reference cold solve at tol 1e-12.  Prints, for the cold and the warm solve,
the iterations, |T - T_ref| and the largest gradient error relative to the largest entry, and
the warm-cold lap-time difference.

    python benchmarks/bench_warm_accuracy.py [--track synthetic-3100] [--ds 2]
"""
from __future__ import annotations

import argparse

import numpy as np

from winglap.ocp.solver.lap import IpoptSettings, LapOCP
from winglap.tracks import load_track

CHANGES = [("chord", 0.001), ("chord", 0.002), ("chord", 0.003), ("chord", 0.005), ("flap1_deg", 0.5),
           ("gurney_mm", 1.0), ("span", 0.01), ("wing_AoA_deg", 0.3)]


def errors(r, ref) -> tuple[float, float]:
    return (abs(r.lap_time - ref.lap_time),
            float(np.abs(r.dT_dtheta - ref.dT_dtheta).max() / np.abs(ref.dT_dtheta).max()))


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--track", default="synthetic-3100")
    ap.add_argument("--ds", type=float, default=2.0)
    a = ap.parse_args(argv)
    track = load_track(a.track)
    ocp = LapOCP(track, ds=a.ds)
    tight = LapOCP(track, ds=a.ds, ipopt=IpoptSettings(tol=1e-12, acceptable_tol=1e-12))
    base = ocp.space.baseline.copy()
    ocp.solve(base)
    start = ocp.last_solution  # the baseline solution every warm re-solve starts from
    print(f"{a.track} ds={a.ds:g}: each change solved cold, warm from the baseline, and at tol 1e-12 (ref)")
    print(f"{'change':22s} {'cold: it, |T-Tref| s, grad err':>34s} {'warm: it, |T-Tref| s, grad err':>34s} "
          f"{'|T_warm-T_cold| s':>18s}")
    worst = 0.0
    for name, d in CHANGES:
        th = base.copy()
        th[ocp.space.names.index(name)] += d
        ref = tight.solve(th)
        cold = ocp.solve(th)
        warm = ocp.solve(th, warm=start)
        row = []
        for r in (cold, warm):
            eT, eg = errors(r, ref)
            row.append(f"{r.iterations:4d} it {eT:9.1e} {eg:9.1e}")
        dwc = abs(warm.lap_time - cold.lap_time)
        worst = max(worst, dwc)
        print(f"{name + ' +' + format(d, 'g'):22s} {row[0]:>34s} {row[1]:>34s} {dwc:18.1e}", flush=True)
    print(f"largest warm-cold lap-time difference: {worst:.1e} s")


if __name__ == "__main__":
    main()
