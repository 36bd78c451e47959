"""Benchmark of the JAX shooting lap: first call (trace + compile), later evaluations, vmap batch.

Prints measured figures (medians) for one track (default synthetic-3100):

* first call of the lap time and of lap time + gradient, each in a fresh
  process (``--first-runs`` processes, median), wall and CPU seconds;
* each later evaluation of lap time + gradient (``jax.value_and_grad``,
  reverse mode), median of ``--repeat``;
* ``jax.vmap`` of lap time + gradient over ``--batch`` designs: median wall
  time per design and its ratio to the unbatched evaluation.

Run: ``python benchmarks/bench_shooting.py [--track T] [--json]``.  The machine
load (1-min load average) is printed with the figures: on a shared machine the
wall times include time the process waits for a core; the CPU times do not.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))  # the repository


def _timed(f, *a):
    w, c = time.perf_counter(), time.process_time()
    out = f(*a)
    return out, time.perf_counter() - w, time.process_time() - c


def first_call(track: str, what: str) -> dict:
    """Run in a fresh process: construct, then the first call of ``what`` ('lap' or 'grad')."""
    import jax.numpy as jnp

    from winglap.ocp.shooting.simulator import ShootingLap

    (sim, w0, c0) = _timed(ShootingLap, track)
    th = jnp.asarray(sim.space.baseline)
    f = sim.lap_time if what == "lap" else sim.value_and_grad
    _, w, c = _timed(f, th)
    return {"setup_wall": w0, "first_wall": w, "first_cpu": c}


def _fresh(track: str, what: str) -> dict:
    out = subprocess.run([sys.executable, os.path.abspath(__file__), "--track", track, "--first-call", what],
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--track", default="synthetic-3100")
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--first-runs", type=int, default=3)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--first-call", choices=("lap", "grad"), help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.first_call:
        print(json.dumps(first_call(a.track, a.first_call)))
        return {}

    import jax
    import jax.numpy as jnp

    from winglap.ocp.shooting.simulator import ShootingLap

    res: dict = {"track": a.track, "jax": jax.__version__, "cpus": os.cpu_count(),
                 "load_avg_1min_start": os.getloadavg()[0]}
    for what in ("lap", "grad"):
        runs = [_fresh(a.track, what) for _ in range(a.first_runs)]
        res[f"first_call_{what}_wall_s"] = statistics.median(r["first_wall"] for r in runs)
        res[f"first_call_{what}_cpu_s"] = statistics.median(r["first_cpu"] for r in runs)
    res["setup_wall_s"] = statistics.median(r["setup_wall"] for r in runs)

    sim = ShootingLap(a.track)
    space = sim.space
    rng = np.random.default_rng(0)
    designs = space.low + rng.uniform(0.25, 0.75, (max(a.batch, a.repeat), len(space))) * (space.high - space.low)
    sim.value_and_grad(jnp.asarray(space.baseline))  # compile
    walls, cpus = [], []
    for i in range(a.repeat):
        _, w, c = _timed(sim.value_and_grad, jnp.asarray(designs[i]))
        walls.append(w)
        cpus.append(c)
    res["eval_grad_wall_s"] = statistics.median(walls)
    res["eval_grad_cpu_s"] = statistics.median(cpus)
    walls = []
    for i in range(a.repeat):
        _, w, _ = _timed(sim.lap_time, jnp.asarray(designs[i]))
        walls.append(w)
    res["eval_lap_wall_s"] = statistics.median(walls)

    batch = jnp.asarray(designs[: a.batch])
    _, w, _ = _timed(sim.batch_value_and_grad, batch)
    res["batch_first_call_wall_s"] = w
    walls, cpus = [], []
    for _ in range(3):
        (T, g), w, c = _timed(sim.batch_value_and_grad, batch)
        walls.append(w)
        cpus.append(c)
    res["batch_size"] = a.batch
    res["batch_wall_s"] = statistics.median(walls)
    res["batch_per_design_wall_s"] = res["batch_wall_s"] / a.batch
    res["batch_per_design_cpu_s"] = statistics.median(cpus) / a.batch
    res["batch_ratio_wall"] = res["batch_per_design_wall_s"] / res["eval_grad_wall_s"]
    res["batch_ratio_cpu"] = res["batch_per_design_cpu_s"] / res["eval_grad_cpu_s"]
    res["batch_all_finite"] = bool(np.all(np.isfinite(T)) and np.all(np.isfinite(g)))
    # consistency: a batch member equals its unbatched evaluation
    T0, g0 = sim.value_and_grad(batch[0])
    res["batch_matches_single"] = bool(abs(T[0] - T0) < 1e-9 and np.allclose(g[0], g0, rtol=1e-8, atol=1e-12))
    res["load_avg_1min_end"] = os.getloadavg()[0]

    if a.json:
        print(json.dumps(res))
    else:
        print(f"shooting benchmark on {a.track}  (jax {res['jax']}, {res['cpus']} CPUs, "
              f"load avg {res['load_avg_1min_start']:.1f} -> {res['load_avg_1min_end']:.1f})")
        print(f"  first call, lap time         : {res['first_call_lap_wall_s']:6.2f} s wall, "
              f"{res['first_call_lap_cpu_s']:6.2f} s CPU   (median of {a.first_runs} fresh processes)")
        print(f"  first call, lap time + grad  : {res['first_call_grad_wall_s']:6.2f} s wall, "
              f"{res['first_call_grad_cpu_s']:6.2f} s CPU   (target <= 20 s)")
        print(f"  later eval, lap time + grad  : {res['eval_grad_wall_s']:6.3f} s wall, "
              f"{res['eval_grad_cpu_s']:6.3f} s CPU   (median of {a.repeat}; target <= 0.5 s)")
        print(f"  later eval, lap time only    : {res['eval_lap_wall_s']:6.3f} s wall")
        print(f"  vmap x{a.batch} lap time + grad   : {res['batch_wall_s']:6.2f} s wall "
              f"(first call {res['batch_first_call_wall_s']:.1f} s) = {res['batch_per_design_wall_s']:.4f} s "
              f"per design = {res['batch_ratio_wall']:.3f} x unbatched wall "
              f"({res['batch_ratio_cpu']:.3f} x CPU; target <= 0.25)")
        print(f"  batch finite: {res['batch_all_finite']}, batch member == single: {res['batch_matches_single']}")
    return res


if __name__ == "__main__":
    main()
