"""NeuralFoil section model (winglap.aero.sections): evaluation and Jacobian times per backend.

A wing's worth of sections: 3 elements x 10 strips = 30 cases (NACA 4412,
alpha 0..15 deg, Re 1e6..3e6).  The Jacobian is d(cl, cd, cm)/d(alpha, 16 CST
weights) of every case.  Prints the median wall time of repeated calls:

1. numpy values of the 30 cases (one vectorised call);
2. CasADi SX, one case: build (graph + Function), value call, Jacobian
   Function build and call; the 30 cases by ``Function.map``;
3. CasADi MX, the 30 cases as columns: value and Jacobian Function build and call;
4. JAX (float64), the 30 cases as columns: jit of the values and of the values
   with the Jacobian (three reverse passes, one per output, seeded on all cases).

    python benchmarks/bench_sections.py [--model-size xlarge] [--repeats 30] [--no-jax]
"""
from __future__ import annotations

import argparse
import statistics
import time
from typing import Callable

import casadi as ca
import numpy as np

from winglap.aero.sections import DEFAULT_MODEL_SIZE, naca4_kulfan, section_coefficients

N_CASES = 30  # 3 elements x 10 strips


def median_time(f: Callable[[], object], repeats: int) -> float:
    """Median wall time [s] of ``repeats`` calls of f (after one warm-up call)."""
    f()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def timed(f: Callable[[], object]) -> tuple[object, float]:
    t0 = time.perf_counter()
    out = f()
    return out, time.perf_counter() - t0


def kulfan_of(v, k0: dict) -> dict:
    """The Kulfan dict with the 16 CST weights from v (rows 0..15) and k0's leading-edge weight and TE."""
    return {"upper_weights": v[0:8], "lower_weights": v[8:16],
            "leading_edge_weight": k0["leading_edge_weight"], "TE_thickness": k0["TE_thickness"]}


def report(label: str, seconds: float) -> None:
    print(f"  {label:<52s} {seconds * 1e3:10.3f} ms")


def bench_numpy(k0, alpha, re, size, repeats):
    print("numpy")
    report(f"values, {N_CASES} cases", median_time(lambda: section_coefficients(k0, alpha, re, model_size=size), repeats))


def bench_sx(k0, alpha, re, size, repeats):
    print("CasADi SX (one case per Function call)")
    a, r, w = ca.SX.sym("alpha"), ca.SX.sym("Re"), ca.SX.sym("w", 16)
    (c, t_graph) = timed(lambda: section_coefficients(kulfan_of(w, k0), a, r, model_size=size))
    out = ca.vertcat(c.cl, c.cd, c.cm)
    f, t_fun = timed(lambda: ca.Function("nf", [a, r, w], [out]))
    jac, t_jac = timed(lambda: ca.Function("nf_jacobian", [a, r, w], [out, ca.jacobian(out, ca.vertcat(a, w))]))
    report("graph build (symbolic evaluation)", t_graph)
    report(f"value Function build ({f.n_instructions()} instructions)", t_fun)
    report(f"Jacobian Function build ({jac.n_instructions()} instructions)", t_jac)
    w0 = np.concatenate([k0["upper_weights"], k0["lower_weights"]])
    report("value call, 1 case", median_time(lambda: f(alpha[0], re[0], w0), repeats))
    report("value + Jacobian call, 1 case", median_time(lambda: jac(alpha[0], re[0], w0), repeats))
    jac_map = jac.map(N_CASES)
    w_all = np.tile(w0[:, None], (1, N_CASES))
    report(f"value + Jacobian, {N_CASES} cases (Function.map)",
           median_time(lambda: jac_map(alpha[None, :], re[None, :], w_all), repeats))


def bench_mx(k0, alpha, re, size, repeats):
    print(f"CasADi MX ({N_CASES} cases as columns)")
    a, w = ca.MX.sym("alpha", 1, N_CASES), ca.MX.sym("w", 16, N_CASES)
    c = section_coefficients(kulfan_of(w, k0), a, re, model_size=size)
    out = ca.vertcat(c.cl, c.cd, c.cm)
    f, t_fun = timed(lambda: ca.Function("nf", [a, w], [out]))
    jac, t_jac = timed(lambda: ca.Function("nf_jacobian", [a, w],
                                           [out, ca.horzcat(ca.jacobian(out, a), ca.jacobian(out, w))]))
    report("value Function build", t_fun)
    report("Jacobian Function build", t_jac)
    w_all = np.tile(np.concatenate([k0["upper_weights"], k0["lower_weights"]])[:, None], (1, N_CASES))
    report(f"value call, {N_CASES} cases", median_time(lambda: f(alpha[None, :], w_all), repeats))
    report(f"value + Jacobian call, {N_CASES} cases", median_time(lambda: jac(alpha[None, :], w_all), repeats))


def bench_jax(k0, alpha, re, size, repeats):
    import jax

    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp

    print(f"JAX float64 ({N_CASES} cases as columns; Jacobian by 3 batched reverse passes)")
    w0 = np.concatenate([k0["upper_weights"], k0["lower_weights"]])
    z = jnp.asarray(np.vstack([alpha, np.tile(w0[:, None], (1, N_CASES))]))  # (17, N): alpha, weights
    r = jnp.asarray(re)

    def coefficients(z):
        c = section_coefficients(kulfan_of(z[1:], k0), z[0], r, model_size=size)
        return jnp.stack([c.cl, c.cd, c.cm])  # (3, N)

    def with_jacobian(z):
        """Values (3, N) and d(cl, cd, cm)/d(alpha, weights) of every case (3, 17, N): the cases are
        independent, so one reverse pass per output seeded on all cases gives every case's gradient."""
        y, pullback = jax.vjp(coefficients, z)
        seeds = jnp.eye(3)[:, :, None] * jnp.ones((1, 1, N_CASES))
        return y, jax.vmap(lambda seed: pullback(seed)[0])(seeds)

    values, jacobians = jax.jit(coefficients), jax.jit(with_jacobian)
    _, t_v = timed(lambda: values(z).block_until_ready())
    _, t_j = timed(lambda: jacobians(z)[1].block_until_ready())
    report("values: trace + compile + first call", t_v)
    report("values + Jacobians: trace + compile + first call", t_j)
    report(f"values, {N_CASES} cases", median_time(lambda: values(z).block_until_ready(), repeats))
    report(f"values + Jacobians, {N_CASES} cases", median_time(lambda: jacobians(z)[1].block_until_ready(), repeats))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model-size", default=DEFAULT_MODEL_SIZE)
    parser.add_argument("--repeats", type=int, default=30)
    parser.add_argument("--no-jax", action="store_true")
    args = parser.parse_args()
    k0 = naca4_kulfan("naca4412")
    alpha = np.linspace(0.0, 15.0, N_CASES)
    re = np.linspace(1e6, 3e6, N_CASES)
    print(f"NeuralFoil {args.model_size}, NACA 4412, median of {args.repeats} calls")
    bench_numpy(k0, alpha, re, args.model_size, args.repeats)
    bench_sx(k0, alpha, re, args.model_size, args.repeats)
    bench_mx(k0, alpha, re, args.model_size, args.repeats)
    if not args.no_jax:
        bench_jax(k0, alpha, re, args.model_size, args.repeats)


if __name__ == "__main__":
    main()
