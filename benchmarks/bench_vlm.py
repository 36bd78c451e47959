"""Timing of the ``vlm`` aero model through its CasADi function.

Prints the median of repeated timings of: the numeric evaluation of
``casadi_function()`` alone (what every NLP function call pays), the
evaluation of its Jacobian function ``f.jacobian()``, and a single
Function returning [value, Jacobian] (expanded SX); target <= 5 ms for the
value with its Jacobian.  With ``--ocp`` also the full-lap OCP on
synthetic-3100 (ds 2 m, cold, build + solve + gradient, each in a fresh
Python process as a single ``winglap solve`` would run, imports excluded;
median of ``--ocp-repeat``) with ``--aero vlm`` against the reference
surrogate (seed-incar): the wall ratio (target <= 1.5x) on vlm's default
parameter route and on the symbolic route (the lattice inside the NLP), and
the ratio per Ipopt iteration (the two wings differ, so the iteration
counts may too).  Run:
``python benchmarks/bench_vlm.py [--repeat N] [--ocp] [--ocp-repeat 3]``.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import casadi as ca  # noqa: E402
import numpy as np  # noqa: E402

from winglap.aero import REAR_WING  # noqa: E402
from winglap.aero.vlm import VLMModel  # noqa: E402


def median_ms(fn, *args, repeat: int = 500) -> float:
    for _ in range(20):  # warm-up
        fn(*args)
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn(*args)
        ts.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(ts)


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=500)
    ap.add_argument("--ocp", action="store_true", help="also time the lap OCP with vlm vs seed-incar")
    ap.add_argument("--ocp-repeat", type=int, default=3)
    args = ap.parse_args(argv)

    model = VLMModel()
    theta = REAR_WING.baseline
    t0 = time.perf_counter()
    f = model.casadi_function()
    t_build = time.perf_counter() - t0
    t0 = time.perf_counter()
    J = f.jacobian()
    t_jbuild = time.perf_counter() - t0
    th = ca.SX.sym("theta", len(REAR_WING))
    out = f(th)
    fj = ca.Function("wing_aero_vlm_fj", [th], [out, ca.jacobian(out, th)])
    res = {
        "n_instructions_f": f.n_instructions(),
        "n_instructions_jac": J.n_instructions(),
        "build_f_s": t_build,
        "build_jac_s": t_jbuild,
        "eval_f_ms": median_ms(f, theta, repeat=args.repeat),
        "eval_jac_ms": median_ms(J, theta, 0, repeat=args.repeat),
        "eval_value_and_jac_ms": median_ms(fj, theta, repeat=args.repeat),
        "numpy_wing_ms": median_ms(model.wing, theta, repeat=max(20, args.repeat // 10)),
    }
    print(f"vlm panelling: {model.panelling}")
    for k, v in res.items():
        print(f"  {k:24s} {v:.4g}" if isinstance(v, float) else f"  {k:24s} {v}")
    assert np.all(np.isfinite(np.array(f(theta))))
    if args.ocp:
        res.update(ocp_ratio(args.ocp_repeat))
    return res


_ONE = """
import json, sys, time
sys.path.insert(0, {root!r})
from winglap.ocp.solver.lap import LapOCP
from winglap.tracks import load_track
track = load_track("synthetic-3100")
t0 = time.perf_counter()
ocp = LapOCP(track, ds=2.0, model={name!r}, aero_route={route!r})
r = ocp.solve()
wall = time.perf_counter() - t0
print(json.dumps(dict(wall=wall, build=ocp.build_s, solve=r.solve_wall_s, it=r.iterations, lap=r.lap_time,
                      cla=r.wing["CLA"], grad=r.gradient_wall_s, route=ocp.parameter_route)))
"""


def _fresh(name: str, route: str) -> dict:
    """One cold build + solve + gradient in a fresh Python process (imports excluded)."""
    import json
    import subprocess

    code = _ONE.format(root=str(Path(__file__).resolve().parents[1]), name=name, route=route)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def ocp_ratio(repeat: int) -> dict:
    """Fresh processes, interleaved: what a single ``winglap solve --aero vlm`` costs."""
    import os

    cases = [("seed-incar", "auto"), ("vlm", "auto"), ("vlm", "symbolic")]
    runs: dict = {c: [] for c in cases}
    for _ in range(repeat):
        for c in cases:
            runs[c].append(_fresh(*c))
    med = {}
    for (name, route), rs in runs.items():
        wall = statistics.median(r["wall"] for r in rs)
        per_it = statistics.median(r["solve"] / r["it"] for r in rs)
        r = rs[-1]
        label = f"{name} ({'parameter' if r['route'] else 'symbolic'} route)"
        med[(name, route)] = (wall, per_it)
        print(f"OCP synthetic-3100 ds=2 --aero {label}: wall {wall:.2f} s median of {repeat} fresh processes "
              f"(build {statistics.median(x['build'] for x in rs):.2f} s, gradient "
              f"{1e3 * statistics.median(x['grad'] for x in rs):.0f} ms), {r['it']} it, "
              f"{1e3 * per_it:.1f} ms/it, lap {r['lap']:.3f} s, wing CLA {r['cla']:.3f}")
    ref = med[("seed-incar", "auto")]
    ratio = med[("vlm", "auto")][0] / ref[0]
    ratio_sym = med[("vlm", "symbolic")][0] / ref[0]
    ratio_it = med[("vlm", "auto")][1] / ref[1]
    print(f"vlm / seed-incar: wall {ratio:.2f}x (target <= 1.5x; symbolic route {ratio_sym:.2f}x), "
          f"per iteration {ratio_it:.2f}x (load average {os.getloadavg()[0]:.1f})")
    return {"ocp_wall_ratio": ratio, "ocp_wall_ratio_symbolic_route": ratio_sym, "ocp_per_iteration_ratio": ratio_it}


if __name__ == "__main__":
    main()
