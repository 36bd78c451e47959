"""The lap OCP's cold solve: convergence, physics checks, cold-start restarts, results, bad input."""
import numpy as np
import pytest

from winglap.aero import REAR_WING, DesignError, SeedModel
from winglap.aero.surrogate import K_D_INCAR, K_L_INCAR
from winglap.ocp.solver.lap import IpoptSettings, LapOCP, SolveError
from winglap.ocp.solver.results import LapResult
from winglap.tracks import Track, load_track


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


@pytest.mark.slow
def test_mesh_convergence(s3100):
    T2 = LapOCP(s3100, ds=2.0).solve().lap_time
    T1 = LapOCP(s3100, ds=1.0).solve().lap_time
    assert abs(T2 - T1) / T1 < 1e-3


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
