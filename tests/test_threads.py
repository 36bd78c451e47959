"""Threads: the node evaluations on several threads, one BLAS thread in a solve, the warm
solver's MUMPS settings."""
import numpy as np
import pytest

from winglap.ocp.solver import race
from winglap.blas import blas_threads, openblas_handles
from winglap.ocp.nlp.derivatives import nlp_derivative_builder
from winglap.ocp.solver.lap import WARM_MUMPS, IpoptSettings, LapOCP

from derivative_sets import assert_same_bits, probes


def test_threaded_node_evaluations_equal_the_serial_ones_bit_for_bit(s3100):
    ocp = LapOCP(s3100, ds=10.0, ipopt=IpoptSettings(threads=1))
    build = nlp_derivative_builder(ocp.tr, ocp.car)
    d1, d3 = build(1), build(3)
    points = probes(ocp, 2)
    assert_same_bits(d1, [d3], points)
    x, p, _, lam = dict(points)["hess_lag"]
    np.testing.assert_array_equal(np.array(d1["_dpp"](x, p, 0.7, lam)), np.array(d3["_dpp"](x, p, 0.7, lam)))
    # the simultaneous NLP (the design as variables) too
    free = LapOCP(s3100, ds=10.0, free_design=True, ipopt=IpoptSettings(threads=1))
    build = nlp_derivative_builder(free.tr, free.car)
    assert_same_bits(build(1), [build(2)], probes(free, 2), "free design ")


def test_threads_do_not_change_the_warm_re_solve(s3100):
    runs = {}
    for n in (1, 2):
        ocp = LapOCP(s3100, ds=8.0, ipopt=IpoptSettings(threads=n, race=False))
        assert ocp.threads == n
        r0 = ocp.solve()
        th = ocp.space.baseline.copy()
        th[0] += 0.002
        runs[n] = (r0, ocp.solve(th, warm=True))
    (a0, a1), (b0, b1) = runs[1], runs[2]
    assert a1.warm_start and a1.status == "Solve_Succeeded"
    assert (a0.lap_time, a0.iterations, a1.lap_time, a1.iterations) == (b0.lap_time, b0.iterations,
                                                                        b1.lap_time, b1.iterations)
    np.testing.assert_array_equal(a1.dT_dtheta, b1.dT_dtheta)


def test_eval_threads_default_and_bad_setting(monkeypatch):
    monkeypatch.setattr(race, "usable_cores", lambda: 8)
    assert race.eval_threads(None) == 4
    monkeypatch.setattr(race, "usable_cores", lambda: 1)
    assert race.eval_threads(None) == 1
    assert race.eval_threads(3) == 3
    with pytest.raises(ValueError, match="threads must be 1 or more, got 0"):
        race.eval_threads(0)


def test_warm_solver_mumps_settings_and_user_override(s3100):
    mumps = dict(threads=1, linear_solver="mumps")
    ocp = LapOCP(s3100, ds=10.0, ipopt=IpoptSettings(**mumps, extra={"mumps_pivot_order": 5}))
    o = ocp.warm_ipopt_options()
    assert "mumps_pivot_order" not in o  # the user's choice, in the cold options, is kept
    assert o["mumps_scaling"] == WARM_MUMPS["mumps_scaling"] == 0
    assert o["warm_start_init_point"] == "yes"
    assert LapOCP(s3100, ds=10.0, ipopt=IpoptSettings(**mumps)).warm_ipopt_options()["mumps_pivot_order"] == 0
    # the level-set solver (the default where it compiles) takes no MUMPS options
    s = IpoptSettings(threads=1, linear_solver="levelkkt")
    if not s.uses_mumps():
        assert not [k for k in LapOCP(s3100, ds=10.0, ipopt=s).warm_ipopt_options() if k.startswith("mumps")]


def test_blas_threads_sets_and_restores_every_loaded_openblas(s3100):
    LapOCP(s3100, ds=10.0, ipopt=IpoptSettings(threads=1))  # CasADi's Ipopt (and its OpenBLAS) loaded
    handles = openblas_handles()
    if not handles:
        pytest.skip("no OpenBLAS found in this process")
    before = [get() for get, _ in handles]
    with blas_threads(1):
        assert [get() for get, _ in handles] == [1] * len(handles)
    assert [get() for get, _ in handles] == before
