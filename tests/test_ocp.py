"""The lap OCP: convergence, physics checks, the multiplier gradient, bad input."""
import copy
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from winglap.aero import REAR_WING, DesignError, SeedModel
from winglap.aero.surrogate import K_D_INCAR, K_L_INCAR
from winglap.ocp.nlp.derivatives import nlp_derivative_functions
from winglap.ocp.solver.results import LapResult
from winglap.ocp.solver.lap import IpoptSettings, LapOCP, SolveError, Warm
from winglap.tracks import Track, load_track

SHARED = Path(__file__).resolve().parents[2] / "shared" / "tracks"


@pytest.fixture(scope="module")
def s3100():
    return load_track("synthetic-3100")


@pytest.fixture(scope="module")
def coarse(s3100):
    ocp = LapOCP(s3100, ds=4.0, ipopt=IpoptSettings(tol=1e-10))
    return ocp, ocp.solve()


def test_baseline_lap_converges_and_is_plausible(coarse):
    ocp, r = coarse
    assert r.status == "Solve_Succeeded"
    assert 45.0 < r.lap_time < 60.0  # 3.1 km of 70 m corners: ~215 km/h average
    assert r.car_aero["CLA"] == pytest.approx(3.5, abs=1e-4)
    # the lap time is the trapezoidal integral of dt/ds; the time trace ends one step short of the lap
    assert r.traces["t"][-1] < r.lap_time


def test_car_stays_on_track_and_within_friction(coarse):
    ocp, r = coarse
    wl, wr = ocp.track.widths_at(r.traces["s"])
    hw = ocp.car.half_width
    n = r.traces["n"]
    assert np.all(n <= wl - hw + 1e-6) and np.all(n >= -(wr - hw) - 1e-6)
    assert r.traces["ellipse_front"].max() <= 1 + 1e-6
    assert r.traces["ellipse_rear"].max() <= 1 + 1e-6
    assert r.traces["power_use"].max() <= 1 + 1e-6
    # the limits are actually used: the car is at the friction limit somewhere and at full power somewhere
    assert r.traces["ellipse_rear"].max() > 0.99 and r.traces["power_use"].max() > 0.99


def test_hand_derivatives_equal_casadi_ad(s3100):
    ocp = LapOCP(s3100, ds=10.0)
    tr = ocp.tr
    d = nlp_derivative_functions(tr, ocp.car)
    rng = np.random.default_rng(0)
    x = ocp.initial_guess(REAR_WING.baseline) + 0.01 * rng.standard_normal(tr.nx)
    p = REAR_WING.baseline
    lam = rng.standard_normal(tr.nlp["g"].shape[0])
    w, P, f, g = tr.nlp["x"], tr.nlp["p"], tr.nlp["f"], tr.nlp["g"]
    lf = ca.MX.sym("lf")
    lg = ca.MX.sym("lg", g.shape[0])
    ref = ca.Function("ref", [w, P, lf, lg], [ca.gradient(f, w), ca.jacobian(g, w),
                                              ca.triu(ca.hessian(lf * f + ca.dot(lg, g), w)[0])])
    G0, J0, H0 = (ca.DM(a).full() for a in ref(x, p, 0.7, lam))
    G1 = ca.DM(d["grad_f"](x, p)[1]).full()
    J1 = ca.DM(d["jac_g"](x, p)[1]).full()
    H1 = ca.DM(d["hess_lag"](x, p, 0.7, lam)).full()
    for a, b in ((G0, G1), (J0, J1), (H0, H1)):
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-10 * max(1.0, np.abs(a).max()))


def _fd_check(ocp, base, names, rel=1e-4):
    """Central differences of tightly converged re-solves, warm-started from the base solution.

    Warm: the lap OCP is non-convex and cold re-solves at theta +- h can land in neighbouring
    local minima (seen: 6e-3 relative scatter on twist at ds=2), which is not the derivative
    of this solution branch.  T*(theta) also has kinks where a constraint changes activity; a
    step that straddles one biases the difference (seen: 2e-3 on wing_AoA_deg with h = 1e-3 of
    its range while twist, which enters only as AoA + twist/2, agreed).  So two steps are
    tried, 1e-3 and 2e-4 of the range; a wrong gradient fails both.
    """
    warm = ocp.last_solution
    g = base.dT_dtheta
    rng = REAR_WING.high - REAR_WING.low
    for name in names:
        i = REAR_WING.index(name)
        fds = []
        for step in (1e-3, 2e-4):
            h = step * rng[i]
            tp, tm = base.design.copy(), base.design.copy()
            tp[i] += h
            tm[i] -= h
            fds.append((ocp.solve(tp, warm=warm).lap_time - ocp.solve(tm, warm=warm).lap_time) / (2 * h))
            if abs(g[i] - fds[-1]) <= rel * abs(fds[-1]):
                break
        else:
            raise AssertionError((name, g[i], fds))


def test_multiplier_gradient_matches_finite_differences(coarse):
    ocp, r = coarse
    g = np.abs(r.dT_dtheta * (REAR_WING.high - REAR_WING.low))
    top = [REAR_WING.names[i] for i in np.argsort(-g)[:3]]
    _fd_check(ocp, r, top)
    ocp.solve(r.design)  # leave the fixture's OCP as it was


def test_node_ordered_kkt_solve_equals_superlu_on_the_matrix(coarse):
    """The sensitivity's KKT solve (the banded LU of the node-interleaved matrix with the periodic
    corner by Woodbury) against SuperLU of the KKT matrix itself, for one right-hand side and a
    block of them."""
    import scipy.sparse.linalg as spla

    from winglap.ocp.sensitivity.gradient import RegularisationSensitivity

    ocp, r = coarse
    last = ocp.last_solution
    sens = RegularisationSensitivity(ocp.tr, ocp.derivatives)
    args = (last.x, r.design, last.lam_g, last.lam_x)
    K = sens.kkt_matrix(*args)
    fast, ref = sens._kkt(*args), spla.splu(K)
    assert type(fast).__name__ == "_Permuted" and type(fast._lu).__name__ == "_BandedFactor"
    # the banded LU declines a singular matrix (then SuperLU is used, which says so itself)
    Ko = sens._matrix(*args, ordered=True)
    Ko.data[:] = 0.0
    assert sens._banded.factor(Ko) is None
    rng = np.random.default_rng(2)
    for b in (rng.standard_normal(K.shape[0]), rng.standard_normal((K.shape[0], 4))):
        y, y0 = fast.solve(b), ref.solve(b)
        assert np.abs(y - y0).max() <= 1e-9 * np.abs(y0).max()
        assert np.abs(K @ y - b).max() <= 1e-9 * np.abs(b).max()


def test_own_lam_p_equals_the_lagrangian_gradient_in_p(coarse):
    """The OCP takes lam_p from its hand-built parameter derivatives, not from nlpsol: it must be
    -(d/dp)(f + lam_g' g) at the solution, which CasADi's AD of the NLP expression gives here
    (what nlpsol's own lam_p is)."""
    ocp, r = coarse
    assert ocp.own_lam_p and r.iterations >= 1
    for o in (ocp._opts, ocp._opts_serial):
        assert o["calc_lam_p"] is False and o["no_nlp_grad"] is True
    nlp, last = ocp.tr.nlp, ocp.last_solution
    lam = ca.MX.sym("lam_g", nlp["g"].shape[0])
    Lp = ca.Function("Lp", [nlp["x"], nlp["p"], lam], [ca.gradient(nlp["f"] + ca.dot(lam, nlp["g"]), nlp["p"])])
    ref = np.array(Lp(last.x, r.design, last.lam_g)).ravel() * ocp.tr.T_ref
    assert np.abs(r.dJ_dtheta - ref).max() <= 1e-12 * np.abs(ref).max()
    # dT/dtheta is that gradient less the regularisation's share (0.1-1 % of it), not equal to it
    rel = np.abs(r.dT_dtheta - r.dJ_dtheta).max() / np.abs(ref).max()
    assert 1e-5 < rel < 5e-2


@pytest.mark.slow
def test_multiplier_gradient_every_entry_synthetic(s3100):
    ocp = LapOCP(s3100, ds=2.0, ipopt=IpoptSettings(tol=1e-11))
    r = ocp.solve()
    g = np.abs(r.dT_dtheta)
    names = [n for n, gi in zip(REAR_WING.names, g) if gi > 1e-3 * g.max()]
    _fd_check(ocp, r, names)


@pytest.mark.slow
def test_multiplier_gradient_real_track():
    if not SHARED.exists():
        pytest.skip("../shared/tracks not present")
    ocp = LapOCP(load_track(SHARED / "Spielberg.csv"), ds=3.0, ipopt=IpoptSettings(tol=1e-11))
    r = ocp.solve()
    g = np.abs(r.dT_dtheta)
    names = [n for n, gi in zip(REAR_WING.names, g) if gi > 1e-3 * g.max()]
    _fd_check(ocp, r, names)


def test_more_downforce_at_equal_drag_is_never_slower(s3100):
    base = LapOCP(s3100, ds=5.0, model=SeedModel("t-base", K_L_INCAR, K_D_INCAR)).solve()
    more = LapOCP(s3100, ds=5.0, model=SeedModel("t-more", 1.1 * K_L_INCAR, K_D_INCAR)).solve()
    assert more.car_aero["CLA"] > base.car_aero["CLA"]
    assert more.car_aero["CDA"] == pytest.approx(base.car_aero["CDA"])
    assert more.lap_time < base.lap_time


def test_top_speed_on_the_power_circuit():
    tr = load_track("synthetic-power")
    assert tr.longest_straight_m() > 1300
    r = LapOCP(tr, ds=4.0).solve()
    assert 330.0 <= r.v_max_kmh <= 370.0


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
            start, flips = ocp._predict(last, th)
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


def test_result_save_and_reload(coarse, tmp_path):
    _, r = coarse
    p = r.save(tmp_path / "lap.npz")
    q = LapResult.load(p)
    assert q.lap_time == r.lap_time and q.status == r.status and q.design_names == r.design_names
    np.testing.assert_array_equal(q.dT_dtheta, r.dT_dtheta)
    np.testing.assert_array_equal(q.traces["v"], r.traces["v"])


def test_design_out_of_bounds_is_refused(coarse):
    ocp, _ = coarse
    bad = REAR_WING.baseline.copy()
    bad[REAR_WING.index("flap2_deg")] = 40.0
    with pytest.raises(DesignError, match="flap2_deg = 40"):
        ocp.solve(bad)


def test_too_narrow_track_says_where(s3100):
    wl = s3100.w_left.copy()
    wr = s3100.w_right.copy()
    k = np.searchsorted(s3100.s, 1000.0)
    wl[k - 20: k + 20] = 0.9
    wr[k - 20: k + 20] = 0.9
    narrow = Track(name="narrow", s=s3100.s, kappa=s3100.kappa, w_left=wl, w_right=wr, x=s3100.x,
                   y=s3100.y, psi=s3100.psi, length=s3100.length, source="test", meta={})
    with pytest.raises(ValueError, match=r"too narrow for the car at s = 9[0-9]{2}\.\d m"):
        LapOCP(narrow, ds=4.0)


def test_failed_solve_raises_with_status_and_place(s3100):
    ocp = LapOCP(s3100, ds=5.0, ipopt=IpoptSettings(max_iter=3))
    with pytest.raises(SolveError, match=r"Maximum_Iterations_Exceeded.*at s = \d+\.\d m") as exc:
        ocp.solve()
    assert exc.value.status == "Maximum_Iterations_Exceeded"
    assert 0 <= exc.value.s_worst < s3100.length


def test_point_mass_variant_reproduces_the_quasi_steady_lap(s3100):
    from winglap.aero import get_model
    from winglap.ocp.car.params import default_car
    from winglap.ocp.car.pointmass import solve_point_mass
    from winglap.ocp.car.qss import qss_lap

    r = solve_point_mass(s3100, ds=4.0)
    a = get_model("seed-incar").car(REAR_WING.baseline)
    q = qss_lap(default_car(), r["s"], s3100.kappa_at(r["s"]), s3100.length, float(a.CLA), float(a.CDA),
                float(a.beta_f))
    assert abs(r["lap_time"] - q.lap_time) <= 0.005 * q.lap_time
    # the optimiser cannot beat the forward-backward profile by more than the discretisation error
    assert np.max(r["v"] - q.v) < 0.5


def test_cold_start_restarts_with_the_next_guess(s3100, coarse):
    """A start that has not converged within ``restart_after`` iterations is abandoned for the
    next guess; every attempt is reported and the iteration count is the total."""
    _, r_ref = coarse
    assert [a["friction_margin"] for a in r_ref.attempts][:1] == [0.9]
    ocp = LapOCP(s3100, ds=4.0, ipopt=IpoptSettings(tol=1e-10, restart_after=5, restart_margins=(0.75,),
                                                   race=False))
    r = ocp.solve()
    assert [a["friction_margin"] for a in r.attempts] == [0.9, 0.75]
    assert r.attempts[0] == {"friction_margin": 0.9, "status": "Maximum_Iterations_Exceeded", "iterations": 5}
    assert r.attempts[1]["status"] == "Solve_Succeeded"
    assert r.iterations == 5 + r.attempts[1]["iterations"]
    assert r.summary()["cold_attempts"] == 2
    assert abs(r.lap_time - r_ref.lap_time) < 0.05  # same lap (up to a neighbouring local minimum)
    # the first guess's margin is a setting
    r8 = LapOCP(s3100, ds=20.0, ipopt=IpoptSettings(guess_margin=0.8, race=False)).solve()
    assert r8.attempts[0]["friction_margin"] == 0.8 and r8.attempts[-1]["status"] == "Solve_Succeeded"
    # no restarts when disabled; a failure of the only attempt is an error, not a result
    ocp1 = LapOCP(s3100, ds=4.0, ipopt=IpoptSettings(max_iter=5, restart_after=0))
    with pytest.raises(SolveError, match="Maximum_Iterations_Exceeded"):
        ocp1.solve()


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


def test_qss_profile_respects_the_braking_limit_everywhere(s3100):
    """Both sweeps start at the slowest corner: no node brakes harder than the car can."""
    from winglap.aero import get_model
    from winglap.ocp.car.params import default_car
    from winglap.ocp.car.qss import long_force_limits, qss_lap, resistance

    car = default_car()
    a = get_model("seed-incar").car(REAR_WING.baseline)
    CLA, CDA, beta = float(a.CLA), float(a.CDA), float(a.beta_f)
    s = np.arange(0.0, s3100.length, 2.0)
    k = s3100.kappa_at(s)
    for shift in (0, 1, 377):  # the start of the node list must not matter
        ks = np.roll(k, shift)
        q = qss_lap(car, s, ks, s3100.length, CLA, CDA, beta)
        # deceleration from node i to i+1 at the segment's midpoint speed and curvature
        vm = 0.5 * (q.v + np.roll(q.v, -1))
        km = 0.5 * (ks + np.roll(ks, -1))
        _, brake = long_force_limits(car, vm, km, CLA, CDA, beta)
        decel_max = (brake + resistance(car, vm, CLA, CDA)) / car.mass
        assert np.all(-q.ax <= decel_max * 1.02 + 1e-6), np.argmax(-q.ax - decel_max)
        assert np.all(q.v <= q.v_cap + 1e-9)


def test_qss_scalar_sweep_step_equals_the_vectorised_limits_bit_for_bit():
    """The sweeps' scalar acceleration (Python floats, for speed) is the arithmetic of
    long_force_limits/resistance on numpy scalars (as the sweeps called them before), to the
    last bit, at random speeds, curvatures, margins and aero (slow corners, the power limit, the
    traction cap, grip exhausted); on whole arrays it agrees to round-off (numpy squares arrays by
    multiplication, scalars by pow)."""
    from winglap.ocp.car.params import default_car
    from winglap.ocp.car.qss import _scalar_accel, long_force_limits, resistance

    car = default_car()
    rng = np.random.default_rng(7)
    for _ in range(20):
        CLA, CDA, beta, margin = rng.uniform(1, 6), rng.uniform(0.5, 2), rng.uniform(0.3, 0.55), rng.uniform(0.5, 1)
        v = rng.uniform(0.5, 100.0, 200)
        k = rng.choice([-1, 1], 200) * 10.0 ** rng.uniform(-5, -0.7, 200)
        acc = _scalar_accel(car, CLA, CDA, beta, margin)
        fwd = np.array([acc(float(vi), float(ki), True) for vi, ki in zip(v, k)])
        bwd = np.array([acc(float(vi), float(ki), False) for vi, ki in zip(v, k)])
        ref = np.array([[(d - r) / car.mass, (b + r) / car.mass] for d, b, r in (
            long_force_limits(car, vi, ki, CLA, CDA, beta, margin) + (resistance(car, vi, CLA, CDA),)
            for vi, ki in zip(v, k))])
        np.testing.assert_array_equal(fwd, ref[:, 0])
        np.testing.assert_array_equal(bwd, ref[:, 1])
        drive, brake = long_force_limits(car, v, k, CLA, CDA, beta, margin)
        res = resistance(car, v, CLA, CDA)
        np.testing.assert_allclose(fwd, (drive - res) / car.mass, rtol=1e-14, atol=1e-12)
        np.testing.assert_allclose(bwd, (brake + res) / car.mass, rtol=1e-14, atol=1e-12)


@pytest.mark.slow
def test_mesh_convergence(s3100):
    T2 = LapOCP(s3100, ds=2.0).solve().lap_time
    T1 = LapOCP(s3100, ds=1.0).solve().lap_time
    assert abs(T2 - T1) / T1 < 1e-3


def test_parameter_derivatives_equal_casadi_ad(coarse):
    ocp, r = coarse
    tr = ocp.tr
    x, p, lg = ocp.last_solution.x, r.design, ocp.last_solution.lam_g
    w, P = tr.nlp["x"], tr.nlp["p"]
    lam = ca.MX.sym("lam", tr.nlp["g"].shape[0])
    L = tr.nlp["f"] + ca.dot(lam, tr.nlp["g"])
    ref = ca.Function("ref", [w, P, lam], [ca.jacobian(ca.gradient(L, w), P), ca.jacobian(tr.nlp["g"], P)])
    A, B = (ca.DM(m).full() for m in ref(x, p, lg))
    Mx, Mg = ocp._sens._mixed(x, p, lg)
    np.testing.assert_allclose(Mx, A, rtol=0, atol=1e-12 * np.abs(A).max())
    np.testing.assert_allclose(Mg, B, rtol=0, atol=1e-12 * np.abs(B).max())


def test_free_design_derivatives_equal_casadi_ad(s3100):
    """Hand-built derivatives of the simultaneous NLP (design as variables) against CasADi AD."""
    from winglap.ocp.car.params import default_car
    from winglap.ocp.nlp.transcription import transcribe
    from winglap.aero import get_model

    tr = transcribe(s3100, 20.0, default_car(), get_model("seed-incar"), free_design=True)
    d = nlp_derivative_functions(tr, default_car())
    rng = np.random.default_rng(0)
    x = np.r_[rng.uniform(0.5, 1.0, 7 * tr.N), rng.uniform(0.2, 0.8, 15)]
    lam = rng.standard_normal(tr.nlp["g"].shape[0])
    w, P, f, g = tr.nlp["x"], tr.nlp["p"], tr.nlp["f"], tr.nlp["g"]
    lf = ca.MX.sym("lf")
    lg = ca.MX.sym("lg", g.shape[0])
    ref = ca.Function("ref", [w, P, lf, lg], [ca.gradient(f, w), ca.jacobian(g, w),
                                              ca.triu(ca.hessian(lf * f + ca.dot(lg, g), w)[0])])
    G0, J0, H0 = (ca.DM(a).full() for a in ref(x, [], 0.7, lam))
    G1 = ca.DM(d["grad_f"](x, [])[1]).full()
    J1 = ca.DM(d["jac_g"](x, [])[1]).full()
    H1 = ca.DM(d["hess_lag"](x, [], 0.7, lam)).full()
    for a, b in ((G0, G1), (J0, J1), (H0, H1)):
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-10 * max(1.0, np.abs(a).max()))
