"""Timing of the ``viscous`` aero model and of a lap solve with it.

Prints the median of repeated timings of: one numpy evaluation of the wing
(CLA, CDA, x_CoP) at the baseline; one Jacobian on the model's numeric path
(JAX reverse mode with the coupling's implicit derivative, compiled once per
process: the compile time is printed apart; the call returns the value too and
runs with one OpenBLAS thread); the same Jacobian by complex step on numpy, for
comparison; one evaluation of the CasADi MX function; the design-Hessian term
(``output_curvature``: 30 Jacobians), once; the load average before and after.
Target: evaluation with its Jacobian <= 5 ms.

With ``--ocp`` also the full-lap OCP on synthetic-3100 (ds 2 m, cold), each
run in a fresh Python process as one ``winglap solve`` would (imports
excluded), interleaved, median of ``--ocp-repeat``: build + solve with
``--aero viscous`` against ``--aero seed-incar`` (target <= 1.3x), and the
design gradient apart (the viscous model's first Jacobian compiles).

With ``--free-tips`` also the same model without its endplates, interleaved call by call in
this process: the Jacobian's (and the numpy evaluation's) cost of the endplate lattice as a ratio.

Run: ``python benchmarks/bench_viscous.py [--repeat N] [--ocp] [--ocp-repeat 3] [--free-tips]``.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from winglap.aero import REAR_WING  # noqa: E402
from winglap.aero.viscous import ViscousModel  # noqa: E402


def median_ms(fn, repeat: int) -> float:
    fn()
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(ts)


_ONE = """
import json, sys, time
sys.path.insert(0, {root!r})
from winglap.ocp.solver.lap import LapOCP
from winglap.tracks import load_track
track = load_track("synthetic-3100")
ocp = LapOCP(track, ds=2.0, model={name!r})
r = ocp.solve()
print(json.dumps(dict(wall=ocp.build_s + r.solve_wall_s, it=r.iterations, lap=r.lap_time, grad=r.gradient_wall_s)))
"""


def _fresh(name: str) -> dict:
    code = _ONE.format(root=str(ROOT), name=name)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def ocp_ratio(repeat: int) -> dict:
    runs: dict = {"seed-incar": [], "viscous": []}
    for _ in range(repeat):
        for name in runs:
            runs[name].append(_fresh(name))
    med = {}
    for name, rs in runs.items():
        wall = statistics.median(r["wall"] for r in rs)
        grad = statistics.median(r["grad"] for r in rs)
        med[name] = wall
        print(f"OCP synthetic-3100 ds=2 --aero {name}: build + solve {wall:.2f} s (median of {repeat} fresh "
              f"processes), {rs[-1]['it']} it, lap {rs[-1]['lap']:.3f} s; design gradient {grad:.2f} s")
    ratio = med["viscous"] / med["seed-incar"]
    print(f"viscous / seed-incar build + solve: {ratio:.2f}x (target <= 1.3x; load average "
          f"{os.getloadavg()[0]:.1f})")
    return {"ocp_solve_ratio": ratio}


def endplate_ratio(theta, repeat: int) -> dict:
    """Jacobian and numpy evaluation with and without the endplates, interleaved."""
    models = {"endplates": ViscousModel(), "free tips": ViscousModel(endplates=False)}
    for m in models.values():
        m.jacobian(theta)  # compile (or load) both first
    jac = {k: [] for k in models}
    ev = {k: [] for k in models}
    for i in range(repeat):
        for k, m in models.items():
            t0 = time.perf_counter()
            m.jacobian(theta + 1e-7 * (i + 1))
            jac[k].append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            m.evaluate(theta)
            ev[k].append(time.perf_counter() - t0)
    out = {}
    for k in models:
        out[f"jacobian_ms[{k}]"] = 1e3 * statistics.median(jac[k])
        out[f"eval_ms[{k}]"] = 1e3 * statistics.median(ev[k])
    out["jacobian_ratio_endplates"] = out["jacobian_ms[endplates]"] / out["jacobian_ms[free tips]"]
    out["eval_ratio_endplates"] = out["eval_ms[endplates]"] / out["eval_ms[free tips]"]
    print(f"endplates against free tips, interleaved ({repeat} calls each, load average {os.getloadavg()[0]:.1f}):")
    for k, v in out.items():
        print(f"  {k:30s} {v:.4g}")
    return out


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=20)
    ap.add_argument("--ocp", action="store_true", help="also time the lap OCP against seed-incar")
    ap.add_argument("--ocp-repeat", type=int, default=3)
    ap.add_argument("--free-tips", action="store_true", help="also the model without its endplates, interleaved")
    args = ap.parse_args(argv)

    model = ViscousModel()
    theta = REAR_WING.baseline
    load_before = os.getloadavg()[0]
    res = {"eval_ms": median_ms(lambda: model.evaluate(theta), args.repeat)}
    t0 = time.perf_counter()
    model.jacobian(theta)
    res["jax_compile_s"] = time.perf_counter() - t0
    k = [0]

    def jac():  # a new design each call: the model caches the last Jacobian
        k[0] += 1
        model.jacobian(theta + 1e-6 * k[0])

    res["jax_jacobian_ms"] = median_ms(jac, args.repeat)
    t0 = time.perf_counter()
    model.output_curvature(theta + 1e-3, np.ones(3))  # the design-Hessian term: 2 n Jacobians
    res["output_curvature_s"] = time.perf_counter() - t0
    res["complex_step_jacobian_ms"] = median_ms(lambda: model.complex_step_jacobian(theta), max(3, args.repeat // 5))
    f = model.casadi_function()
    res["casadi_mx_eval_ms"] = median_ms(lambda: f(theta), args.repeat)
    res["eval_plus_jacobian_ms"] = res["jax_jacobian_ms"]  # one JAX call returns both
    Jc = model.complex_step_jacobian(theta)
    res["jax_vs_complex_step_max_rel"] = float(np.max(np.abs(model.jacobian(theta) - Jc)) / np.max(np.abs(Jc)))
    res["load_average"] = max(load_before, os.getloadavg()[0])
    print(f"viscous wing model, baseline design (NeuralFoil {model.model_size}; {os.cpu_count()} cores, "
          f"load average {load_before:.1f} before, {os.getloadavg()[0]:.1f} after):")
    for key, v in res.items():
        print(f"  {key:30s} {v:.4g}")
    print(f"  evaluation + Jacobian {res['eval_plus_jacobian_ms']:.1f} ms (target <= 5 ms)")
    if args.free_tips:
        res.update(endplate_ratio(theta, args.repeat))
    if args.ocp:
        res.update(ocp_ratio(args.ocp_repeat))
    return res


if __name__ == "__main__":
    main()
