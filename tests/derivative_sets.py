"""Probing derivative sets of the lap NLP (``grad_f``, ``jac_g``, ``hess_lag``, ``_dp``) at a random
point, and asserting that two sets give the same numbers to the bit (tests/test_threads.py,
tests/test_node_code.py)."""
from __future__ import annotations

import numpy as np


def outs(r) -> list[np.ndarray]:
    """The nonzeros of every output of a CasADi call."""
    return [np.array(v.nonzeros()) for v in (r if isinstance(r, (list, tuple)) else [r])]


def probes(ocp, seed: int) -> list[tuple[str, tuple]]:
    """``(name, args)`` of each derivative Function at a random point near the cold guess of the
    fixed-design OCP ``ocp``, or anywhere in the box of the simultaneous (free-design) one."""
    rng = np.random.default_rng(seed)
    lam = lambda: rng.standard_normal(ocp.tr.nlp["g"].shape[0])  # noqa: E731
    if ocp.free_design:
        x = rng.uniform(0.1, 0.9, ocp.tr.nx)
        return [("grad_f", (x, [])), ("jac_g", (x, [])), ("hess_lag", (x, [], 0.7, lam()))]
    x = ocp.initial_guess(ocp.space.baseline) + 0.01 * rng.standard_normal(ocp.tr.nx)
    p = ocp.space.baseline
    lm = lam()
    return [("grad_f", (x, p)), ("jac_g", (x, p)), ("hess_lag", (x, p, 0.7, lm)), ("_dp", (x, p, 0.7, lm))]


def assert_same_bits(reference: dict, others: list[dict], points: list[tuple[str, tuple]], label: str = "") -> None:
    """Every Function of ``points`` gives the same outputs to the bit in ``reference`` and each of
    ``others`` (and has outputs)."""
    for k, args in points:
        a = outs(reference[k](*args))
        for other in others:
            b = outs(other[k](*args))
            assert len(a) == len(b) > 0
            for u, v in zip(a, b):
                np.testing.assert_array_equal(u, v, err_msg=f"{label}{k}")
