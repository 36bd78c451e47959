"""Warm re-solves: from the previous solution, from the tangential predictor, the fallback to a cold solve."""
import copy

import numpy as np
import pytest

from winglap.aero import REAR_WING
from winglap.ocp.solver.lap import IpoptSettings, LapOCP, Warm


def test_warm_start_reproduces_the_cold_solution(coarse):
    ocp, r = coarse
    w = ocp.solve(r.design, warm=True)
    assert w.iterations <= r.iterations / 2
    assert w.lap_time == pytest.approx(r.lap_time, rel=1e-7)


def test_tangent_predictor_is_second_order_accurate(s3100):
    """sIPOPT's predictor (ocp.sensitivity.Tangent) for a design change: far nearer the new
    solution than the old point, primal and dual, and its error falls with the square of the
    step (~4x per halving; measured 4.3-4.4x) where the old point's falls linearly (2x)."""
    ocp = LapOCP(s3100, ds=4.0, ipopt=IpoptSettings(tol=1e-10, race=False))
    base = ocp.solve()
    last = ocp.last_solution
    ref = LapOCP(s3100, ds=4.0, ipopt=IpoptSettings(tol=1e-10, race=False, warm_tangent=False))
    ref.solve()
    ref_base = ref.last_solution

    def err(a, b):
        return float(np.abs(a - b).max())

    for name, d in (("chord", 0.002), ("gurney_mm", 0.5)):
        errs = []
        for step in (d, d / 2):
            th = base.design.copy()
            th[REAR_WING.index(name)] += step
            start, flips = ocp.predicted_start(last, th)
            assert flips <= 1
            ref.solve(th, warm=ref_base)
            new = ref.last_solution
            e_pred = (err(start.x, new.x), err(start.lam_g, new.lam_g), err(start.lam_x, new.lam_x))
            e_old = (err(last.x, new.x), err(last.lam_g, new.lam_g), err(last.lam_x, new.lam_x))
            assert all(a < 0.05 * b for a, b in zip(e_pred, e_old)), (name, step, e_pred, e_old)
            errs.append((e_pred[0], e_old[0]))
        (p1, o1), (p2, o2) = errs
        assert p1 / p2 > 3.0, (name, errs)
        assert 1.7 < o1 / o2 < 2.3, (name, errs)


def test_warm_start_from_the_tangent_equals_a_cold_solve(s3100):
    ocp = LapOCP(s3100, ds=4.0, ipopt=IpoptSettings(race=False))
    ocp.solve()
    th = REAR_WING.baseline.copy()
    th[REAR_WING.index("chord")] += 0.002
    w = ocp.solve(th, warm=True)
    assert w.warm_start and w.warm_mode.startswith("tangent, ") and "floor" in w.warm_mode
    c = ocp.solve(th)
    assert w.lap_time == pytest.approx(c.lap_time, abs=1e-6)
    assert np.abs(w.dT_dtheta - c.dT_dtheta).max() <= 1e-4 * np.abs(c.dT_dtheta).max()
    assert c.warm_mode == ""
    # the start is a function of the Warm and the design alone: the factorisation the last
    # gradient left, or one made again for an older solution (a copy, as a season ships it)
    ocp.solve()
    base = ocp.last_solution
    w1 = ocp.solve(th, warm=base)
    ocp.solve(th)
    w2 = ocp.solve(th, warm=copy.deepcopy(base))
    assert w2.warm_mode == w1.warm_mode and w2.iterations == w1.iterations
    assert w2.lap_time == w1.lap_time and np.array_equal(w2.dT_dtheta, w1.dT_dtheta)
    # without its parameter, or with the predictor switched off: the plain primal-dual start
    assert ocp.solve(th, warm=Warm(base.x, base.lam_x, base.lam_g)).warm_mode == "primal-dual"
    off = LapOCP(s3100, ds=4.0, ipopt=IpoptSettings(race=False, warm_tangent=False))
    off.solve()
    assert off.solve(th, warm=True).warm_mode == "primal-dual"
    # a solution of another grid is refused with a message, not started from
    other = LapOCP(s3100, ds=8.0, ipopt=IpoptSettings(race=False))
    with pytest.raises(ValueError, match="warm start does not fit this OCP"):
        other.solve(th, warm=base)
    # a change that moves more of the active set than tangent_max_flips: the plain start
    ocp.ipopt.tangent_max_flips = -1
    far = ocp.solve(th, warm=base)
    assert far.warm_mode.startswith("primal-dual (the tangent changes ")
    assert far.lap_time == pytest.approx(c.lap_time, abs=1e-6)


@pytest.mark.slow  # about 80 s: a warm start that wanders for its whole iteration budget
def test_a_wandering_warm_start_falls_back_to_a_cold_solve(s3100):
    ocp = LapOCP(s3100, ds=4.0, ipopt=IpoptSettings(warm_fallback_after=2, race=False))
    r0 = ocp.solve()
    far = REAR_WING.denormalise(np.full(len(REAR_WING), 0.8))  # far from the warm point
    r = ocp.solve(far, warm=True)
    assert r.attempts[0] == {"friction_margin": None, "status": "warm start abandoned", "iterations": 2}
    assert r.attempts[1]["friction_margin"] == 0.9 and not r.warm_start
    assert r.iterations == sum(a["iterations"] for a in r.attempts)
    r_cold = LapOCP(s3100, ds=4.0).solve(far)
    assert abs(r.lap_time - r_cold.lap_time) < 1e-6 * r_cold.lap_time
    assert r0.lap_time > r.lap_time  # the far design (more wing) is faster here
