"""The movable flap: the open wing of a design (aero/active.py) and the active-aero lap NLP
(ocp/active/): the fixed-wing lap without zones, the gain with the zone length, the mode's
bounds and rate, the close-when-braking rule, the design gradient against finite differences."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from winglap.aero.active import (GAP_LIMITS_MM, OPENING_NAME, ActiveAeroError, ActiveWing, OpenStateError,
                                 active_space, flap_gap_mm, regulation_opening_deg)
from winglap.aero.base import WingOutputModel
from winglap.aero.design import REAR_WING
from winglap.ocp.active.lap import ActiveLapOCP
from winglap.ocp.solver.lap import LapOCP
from winglap.ocp.solver.settings import IpoptSettings, SolveError
from winglap.tracks import load_track
from winglap.tracks.zones import Zone, detect_zones

DS = 8.0


@pytest.fixture(scope="module")
def track():
    return load_track("synthetic-3100", ds=2.0)


@pytest.fixture(scope="module")
def space():
    return active_space()


# -- the open wing --------------------------------------------------------------------------------
def test_opening_bound_keeps_every_design_of_the_box_within_the_gap_limit():
    hi = regulation_opening_deg(85.0)
    assert 43.0 < hi < 44.5
    assert regulation_opening_deg(GAP_LIMITS_MM["2011-2013"]) < regulation_opening_deg(GAP_LIMITS_MM["2014-2018"]) < hi
    d0 = REAR_WING.unpack(REAR_WING.baseline)
    assert 10.0 <= flap_gap_mm(d0, 0.0) <= 15.0  # the closed slot inside the regulations' 10-15 mm
    worst = 0.0
    for chord in np.linspace(REAR_WING.low[0], REAR_WING.high[0], 5):
        for f2 in np.linspace(4.0, 28.0, 5):
            for f1 in (0.0, 22.0):
                d = dict(d0, chord=chord, flap2_deg=f2, flap1_deg=f1)
                worst = max(worst, flap_gap_mm(d, hi))
    assert worst <= 85.0 + 1e-6
    assert worst > 84.9  # the bound is the box's worst case, not a loose one


def test_space_adds_the_opening_with_the_regulation_bound(space):
    assert space.names[:15] == REAR_WING.names and space.names[15] == OPENING_NAME
    v = space.variables[15]
    assert v.low == 0.0 and v.high == pytest.approx(43.8) and v.low < v.base < v.high


@pytest.mark.parametrize("model", ["seed-incar", "vlm", "viscous"])
def test_open_wing_has_less_downforce_and_less_drag(model, space):
    aw = ActiveWing(model)
    closed, opened = aw.closed(space.baseline), aw.open_state(space.baseline)
    assert opened[0] < closed[0] and opened[1] < closed[1]
    th = space.baseline.copy()
    th[15] = 0.0
    np.testing.assert_allclose(aw.open_state(th), closed, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("model, opening, why", [
    ("seed-incar", 12.0, "outside the surrogate's box"),
    ("vlm", 20.0, "carries upforce"),
    ("viscous", 20.0, "carries upforce"),
])
def test_open_state_outside_the_model_is_refused(model, opening, why, space):
    th = space.baseline.copy()
    th[15] = opening
    with pytest.raises(OpenStateError, match=why):
        ActiveWing(model).outputs(th)


def test_a_model_without_a_flap_is_refused():
    with pytest.raises(ActiveAeroError, match="no flap2"):
        ActiveWing(WingOutputModel())


def test_open_wing_jacobian_matches_finite_differences(space):
    aw = ActiveWing("vlm")
    th = space.baseline.copy()
    J = aw.jacobian(th)
    span = space.high - space.low
    for j in (0, 5, 10, 15):
        h = 1e-6 * span[j]
        tp, tm = th.copy(), th.copy()
        tp[j] += h
        tm[j] -= h
        fd = (aw.outputs(tp) - aw.outputs(tm)) / (2 * h)
        np.testing.assert_allclose(J[:, j], fd, rtol=1e-5, atol=1e-9 * np.abs(J).max())
    assert np.all(J[:3, 15] == 0.0)  # the closed wing does not see the opening


# -- the lap ---------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def fixed_ocp(track):
    return LapOCP(track, DS, "seed-incar")


@pytest.fixture(scope="module")
def fixed(fixed_ocp, space):
    return fixed_ocp.solve(space.baseline[:15])


def warm_solve(ocp, fixed_ocp, theta):
    """The active lap warm-started from the fixed-wing solution of the same design."""
    return ocp.solve(theta, warm=ocp.warm_from(fixed_ocp.last_solution, fixed_ocp))


@pytest.fixture(scope="module")
def active(track):
    return ActiveLapOCP(track, DS, "seed-incar", zones="detect")


@pytest.fixture(scope="module")
def active_res(active, space):
    # cold (the direct start), and the fixed-wing lap of the same optimum warm-started from it
    return active.solve(space.baseline, fixed=True)


def test_no_zone_reproduces_the_fixed_wing_lap(track, space, fixed):
    assert not ActiveLapOCP(track, DS, "seed-incar", zones=None).tr.mask.any()
    ocp = ActiveLapOCP(track, DS, "seed-incar", zones=[Zone(3000.0, 3001.0)], cold="direct")  # covers no node
    assert not ocp.tr.mask.any()
    res = ocp.solve(space.baseline)  # from the quasi-steady guess, not from the fixed-wing lap
    assert abs(res.lap_time - fixed.lap_time) < 1e-6
    assert np.all(res.mode == 0.0)
    np.testing.assert_allclose(res.dT_dtheta[:15], fixed.dT_dtheta, rtol=1e-4, atol=1e-6)
    assert res.dT_dtheta[15] == 0.0


def test_two_phase_and_direct_cold_starts_find_the_same_laps(track, space, fixed, active_res):
    # the direct start's fixed lap, warm from the active one, is the plain cold fixed-wing lap
    assert active_res.fixed_lap_time == pytest.approx(fixed.lap_time, abs=1e-7)
    assert active_res.fixed.iterations <= 10  # a warm re-solve, not a cold one
    assert active_res.attempts[-1]["phase"] == "fixed wing, warm from the active lap"
    two = ActiveLapOCP(track, DS, "seed-incar", zones="detect", cold="two-phase").solve(space.baseline)
    assert [a["phase"] for a in two.attempts] == ["fixed wing", "active, warm from the fixed wing"]
    assert two.fixed_lap_time == pytest.approx(fixed.lap_time, abs=1e-9)
    assert abs(two.lap_time - active_res.lap_time) < 1e-6
    plain = ActiveLapOCP(track, DS, "seed-incar", zones="detect").solve(space.baseline)
    assert plain.fixed_lap_time is None and plain.fixed is None  # no fixed lap unless asked
    assert active_res.lap_time < fixed.lap_time - 1e-3  # the flap gains
    assert active_res.v_max_kmh > active_res.fixed_v_max_kmh


def test_mode_is_closed_outside_the_zones_and_respects_the_rate(active, active_res, track):
    res = active_res
    mask = active.tr.mask
    assert mask.any() and not mask.all()
    assert np.all(res.mode[mask == 0.0] == 0.0)
    assert np.all(res.mode >= -1e-9) and np.all(res.mode <= mask + 1e-9)
    assert res.mode.max() > 0.99  # it does open
    assert res.max_mode_rate() <= (1.0 + 1e-6) / active.tr.t_act
    for a, b in res.open_intervals():
        assert any(z.contains(np.array([a, b - 1e-6]), track.length).all() for z in active.zones)


def test_slower_flap_opens_for_less_of_the_lap(track, space, fixed_ocp, fixed, active_res):
    slow = warm_solve(ActiveLapOCP(track, DS, "seed-incar", zones="detect", t_act=1.2), fixed_ocp, space.baseline)
    assert slow.max_mode_rate() <= (1.0 + 1e-6) / 1.2
    assert slow.mode.sum() < active_res.mode.sum()
    assert slow.lap_time > active_res.lap_time


def test_gain_grows_with_zone_length(track, space):
    th = space.baseline.copy()
    th[15] = 16.0  # a larger opening, inside the vortex lattice's validity at the baseline
    fixed_vlm = LapOCP(track, DS, "vlm")
    lap0 = fixed_vlm.solve(th[:15]).lap_time
    laps = [warm_solve(ActiveLapOCP(track, DS, "vlm", zones=[Zone(4.0, 4.0 + length)]), fixed_vlm, th).lap_time
            for length in (120.0, 240.0, 460.0)]  # on the main straight (the detected zone is 4-464 m)
    gains = lap0 - np.array(laps)
    assert np.all(gains > 0.0) and np.all(np.diff(gains) > 0.0), gains


def test_close_when_braking_rule_holds(track, space, fixed_ocp, fixed, active_res):
    ocp = ActiveLapOCP(track, DS, "seed-incar", zones="detect", close_when_braking=True)
    res = warm_solve(ocp, fixed_ocp, space.baseline)
    brake_share = np.maximum(0.0, -res.traces["Fx"]) / ocp.car.brake_force_max
    assert np.all(res.mode + brake_share <= 1.0 + 1e-6)
    assert res.lap_time >= active_res.lap_time - 1e-6  # a further constraint cannot gain


def test_gradient_matches_finite_differences_of_the_lap_time(active, active_res, space):
    warm = active.last_solution
    th = space.baseline
    span = space.high - space.low
    for name in ("chord", "flap2_deg", OPENING_NAME):
        j = space.index(name)
        h = 1e-3 * span[j]
        tp, tm = th.copy(), th.copy()
        tp[j] += h
        tm[j] -= h
        fd = (active.solve(tp, warm=warm).lap_time - active.solve(tm, warm=warm).lap_time) / (2 * h)
        err = abs(active_res.dT_dtheta[j] - fd)
        assert err <= 1e-4 * abs(fd), (name, active_res.dT_dtheta[j], fd)
        # the objective's gradient carries the regularisation's share: the correction is what matches
        assert abs(active_res.dJ_dtheta[j] - fd) > 10 * err
    assert active_res.dT_dtheta[space.index(OPENING_NAME)] < 0.0  # more opening, a faster lap


def test_failed_solve_raises(track, space):
    ocp = ActiveLapOCP(track, DS, "seed-incar", zones="detect", cold="two-phase",
                       ipopt=IpoptSettings(max_iter=3, restart_after=0))
    with pytest.raises(SolveError, match="did not converge"):
        ocp.solve(space.baseline)  # the fixed-wing phase fails, then the direct start
    ocp = ActiveLapOCP(track, DS, "seed-incar", zones="detect", cold="direct",
                       ipopt=IpoptSettings(max_iter=3, restart_after=0))
    with pytest.raises(SolveError, match="did not converge"):
        ocp.solve(space.baseline)


def test_a_fixed_lap_that_fails_leaves_the_active_lap_standing(track, space, monkeypatch, active_res):
    ocp = ActiveLapOCP(track, DS, "seed-incar", zones="detect")

    def fails(theta, warm=None):
        raise SolveError("Ipopt did not converge (made to fail)", "Maximum_Iterations_Exceeded", 10.0,
                         {"iter_count": 7})

    monkeypatch.setattr(ocp.fixed, "solve", fails)
    res = ocp.solve(space.baseline, fixed=True)
    assert res.lap_time == pytest.approx(active_res.lap_time, abs=1e-9)
    assert res.fixed is None and res.fixed_lap_time is None
    assert res.attempts[-1] == {"phase": "fixed wing, warm from the active lap",
                                "status": "failed: Maximum_Iterations_Exceeded", "iterations": 7}


def test_bad_input_is_refused(track, space):
    with pytest.raises(ValueError, match="t_act"):
        ActiveLapOCP(track, DS, "seed-incar", zones="detect", t_act=0.0)
    with pytest.raises(ValueError, match="balance"):
        ActiveLapOCP(track, DS, "seed-incar", balance="front")
    with pytest.raises(ValueError, match="cold"):
        ActiveLapOCP(track, DS, "seed-incar", cold="hot")
    th = space.baseline.copy()
    th[15] = 50.0
    with pytest.raises(ValueError, match="flap2_open_deg"):
        ActiveLapOCP(track, DS, "seed-incar").solve(th)


def test_detected_zones_are_the_ones_used(track, active):
    assert active.zones == detect_zones(track)


@pytest.mark.parametrize("brake", [False, True])
def test_node_derivatives_match_casadi(track, space, brake):
    import casadi as ca

    from winglap.ocp.active.derivatives import NodeDerivatives
    from winglap.ocp.active.transcription import transcribe_active
    from winglap.ocp.car.params import default_car
    from winglap.tracks.zones import zone_mask

    N = int(round(track.length / 30.0))
    mask = zone_mask(detect_zones(track), np.arange(N) * track.length / N, track.length)
    tr = transcribe_active(track, 30.0, default_car(), mask, close_when_braking=brake, reg_mode=1e-4)
    D = NodeDerivatives(tr)
    rng = np.random.default_rng(1)
    x = rng.uniform(0.2, 1.0, tr.nx)
    p = ActiveWing("seed-incar").outputs(space.baseline)
    lam = rng.standard_normal(tr.lbg.size)
    nlp = tr.nlp
    lag = 0.7 * nlp["f"] + ca.dot(ca.MX(lam), nlp["g"])
    ref = ca.Function("ref", [nlp["x"], nlp["p"]],
                      [ca.gradient(nlp["f"], nlp["x"]), ca.jacobian(nlp["g"], nlp["x"]),
                       ca.triu(ca.hessian(lag, nlp["x"])[0]), ca.jacobian(ca.gradient(lag, nlp["x"]), nlp["p"]),
                       ca.jacobian(nlp["g"], nlp["p"])])
    G, J, H, Lxp, gp = (np.array(ca.densify(v)) for v in ref(x, p))
    scale = lambda a: 1e-12 * max(1.0, np.abs(a).max())  # noqa: E731
    np.testing.assert_allclose(np.array(D.grad_f(x, p)[1]), G, atol=scale(G))
    np.testing.assert_allclose(np.array(ca.densify(D.jac_g(x, p)[1])), J, atol=scale(J))
    np.testing.assert_allclose(np.array(ca.densify(D.hess_lag(x, p, 0.7, lam))), H, atol=scale(H))
    mine = D.parameter_derivatives(x, p, lam, 0.7)
    np.testing.assert_allclose(mine[0], Lxp, atol=scale(Lxp))
    np.testing.assert_allclose(mine[1], gp, atol=scale(gp))


@pytest.mark.slow
@pytest.mark.parametrize("model", ["seed-incar", "vlm"])
def test_whole_gradient_matches_finite_differences(track, space, model):
    """All 16 variables (the fast test checks three of the surrogate's)."""
    ocp = ActiveLapOCP(track, DS, model, zones="detect")
    th = space.baseline.copy()
    res = ocp.solve(th)
    warm = ocp.last_solution
    span = space.high - space.low
    for j in range(len(space)):
        h = 1e-3 * span[j]
        tp, tm = th.copy(), th.copy()
        tp[j] += h
        tm[j] -= h
        fd = (ocp.solve(tp, warm=warm).lap_time - ocp.solve(tm, warm=warm).lap_time) / (2 * h)
        assert abs(res.dT_dtheta[j] - fd) <= 2e-4 * abs(fd) + 1e-9, (space.names[j], res.dT_dtheta[j], fd)


@pytest.mark.slow
def test_viscous_active_lap(track, space):
    th = space.baseline.copy()
    th[15] = 16.0
    res = ActiveLapOCP(track, DS, "viscous", zones="detect").solve(th, fixed=True)
    assert res.lap_time < res.fixed_lap_time - 0.01 and res.v_max_kmh > res.fixed_v_max_kmh
    assert res.dT_dtheta[15] < 0.0


# -- validation against published DRS figures (slow: Catalunya at ds 2.5) ------------------------
SHARED_TRACKS = Path(__file__).resolve().parents[2] / "shared" / "tracks"
PUBLISHED = Path(__file__).resolve().parent / "data" / "drs_published.csv"
#: The opening of the validation: the largest whole degree inside the vortex lattice's validity at the
#: baseline (17.3 deg, where flap2 unloads); the surrogate allows at most 8 deg there.
VALIDATION_OPENING = {"vlm": 17.0, "seed-incar": 8.0}


def published(quantity: str) -> tuple[float, float]:
    import csv

    rows = csv.DictReader(line for line in PUBLISHED.read_text().splitlines() if not line.startswith("#"))
    row = next(r for r in rows if r["quantity"] == quantity)
    return float(row["low"]), float(row["high"])


@pytest.fixture(scope="module", params=["vlm", "seed-incar"])
def catalunya(request, space):
    path = SHARED_TRACKS / "Catalunya.csv"
    if not path.exists():
        pytest.skip(f"{path} not found (the TUMFTM tracks beside the repository)")
    th = space.baseline.copy()
    th[15] = VALIDATION_OPENING[request.param]
    return ActiveLapOCP(load_track(path), 2.5, request.param, zones="auto").solve(th, fixed=True)


@pytest.mark.slow
def test_catalunya_the_flap_gains_speed_and_time_but_less_than_published(catalunya):
    """The direction is right and the size is short of every published figure: the gap that
    docs/active_aero.md explains (flap2's 90 mm chord; the models' validity ends near 17 deg)."""
    dv = catalunya.v_max_kmh - catalunya.fixed_v_max_kmh
    gain = catalunya.fixed_lap_time - catalunya.lap_time
    assert 0.0 < dv < published("top_speed_gain_fia")[0]
    assert 0.0 < gain < published("lap_time_gain_qualifying")[0]
    assert len(catalunya.open_intervals()) == 2  # the main and the back straight


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="the model's open flap sheds 1.1 % (seed-incar, 8 deg) or 7.5 % "
                   "(vlm, 17 deg) of the car's drag: +1.0 and +5.7 km/h on Catalunya, against the FIA's "
                   "10-12 km/h (docs/active_aero.md, Validation)")
def test_catalunya_top_speed_gain_is_the_fia_figure(catalunya):
    low, high = published("top_speed_gain_fia")
    assert low <= catalunya.v_max_kmh - catalunya.fixed_v_max_kmh <= high


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="22 ms (seed-incar) and 98 ms (vlm) on Catalunya's two zones, "
                   "against 1-1.5 s of a qualifying lap with the flap free anywhere (docs/active_aero.md)")
def test_catalunya_lap_time_gain_is_the_published_qualifying_figure(catalunya):
    low, high = published("lap_time_gain_qualifying")
    assert low <= catalunya.fixed_lap_time - catalunya.lap_time <= high
