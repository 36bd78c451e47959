"""Timing of the ``vlm`` aero model through its CasADi function.

Prints the median of repeated timings of: the numeric evaluation of
``casadi_function()`` alone (what every NLP function call pays), the
evaluation of its Jacobian function ``f.jacobian()``, and a single
Function returning [value, Jacobian] (expanded SX).  Run:
``python benchmarks/bench_vlm.py [--repeat N]``.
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

from aero import REAR_WING  # noqa: E402
from aero.vlm import VLMModel  # noqa: E402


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
    return res


if __name__ == "__main__":
    main()
