"""The design gradient dT/dtheta from the multipliers: finite differences, the KKT solve, lam_p,
the parameter derivatives."""
import casadi as ca
import numpy as np
import pytest

from winglap.aero import REAR_WING
from winglap.ocp.solver.lap import IpoptSettings, LapOCP
from winglap.tracks import load_track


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
    """The sensitivity's KKT solves (the level-set LDL^T, and the banded LU of the node-interleaved
    matrix with the periodic corner by Woodbury) against SuperLU of the KKT matrix itself, for
    one right-hand side and a block of them."""
    import scipy.sparse.linalg as spla

    from winglap.ocp.sensitivity.gradient import RegularisationSensitivity

    ocp, r = coarse
    last = ocp.last_solution
    sens = RegularisationSensitivity(ocp.tr, ocp.derivatives)
    args = (last.x, r.design, last.lam_g, last.lam_x)
    from winglap.ocp.sensitivity.kkt import BandedPeriodic, PermutedFactor
    from winglap.ocp.solver.levelkkt import library_path

    K = sens.kkt_matrix(*args)
    fast, ref = sens._kkt(*args), spla.splu(K)
    assert type(fast).__name__ == "PermutedFactor"
    # the level-set LDL^T where its library builds, else the banded LU
    assert type(fast._lu).__name__ == ("BandedFactor" if library_path() is None else "LevelFactor")
    Ko = sens._matrix(*args, ordered=True)
    banded = BandedPeriodic(Ko.indices, Ko.indptr, Ko.shape[0])
    factors = [fast, PermutedFactor(banded.factor(Ko), sens._order)]
    # both decline a singular matrix (then SuperLU is used, which says so itself)
    Ko.data[:] = 0.0
    assert banded.factor(Ko) is None and sens._level_factor(Ko) is None
    rng = np.random.default_rng(2)
    for f in factors:
        for b in (rng.standard_normal(K.shape[0]), rng.standard_normal((K.shape[0], 4))):
            y, y0 = f.solve(b), ref.solve(b)
            assert np.abs(y - y0).max() <= 1e-9 * np.abs(y0).max()
            assert np.abs(K @ y - b).max() <= 1e-9 * np.abs(b).max()


def test_own_lam_p_equals_the_lagrangian_gradient_in_p(coarse):
    """The OCP takes lam_p from its hand-built parameter derivatives, not from nlpsol: it must be
    -(d/dp)(f + lam_g' g) at the solution, which CasADi's AD of the NLP expression gives here
    (what nlpsol's own lam_p is)."""
    ocp, r = coarse
    assert ocp.own_lam_p and r.iterations >= 1
    for o in (ocp.evaluators.options, ocp.evaluators.options_serial):
        assert o["calc_lam_p"] is False and o["no_nlp_grad"] is True
    nlp, last = ocp.tr.nlp, ocp.last_solution
    lam = ca.MX.sym("lam_g", nlp["g"].shape[0])
    Lp = ca.Function("Lp", [nlp["x"], nlp["p"], lam], [ca.gradient(nlp["f"] + ca.dot(lam, nlp["g"]), nlp["p"])])
    ref = np.array(Lp(last.x, r.design, last.lam_g)).ravel() * ocp.tr.T_ref
    assert np.abs(r.dJ_dtheta - ref).max() <= 1e-12 * np.abs(ref).max()
    # dT/dtheta is that gradient less the regularisation's share (0.1-1 % of it), not equal to it
    rel = np.abs(r.dT_dtheta - r.dJ_dtheta).max() / np.abs(ref).max()
    assert 1e-5 < rel < 5e-2


def test_parameter_derivatives_equal_casadi_ad(coarse):
    ocp, r = coarse
    tr = ocp.tr
    x, p, lg = ocp.last_solution.x, r.design, ocp.last_solution.lam_g
    w, P = tr.nlp["x"], tr.nlp["p"]
    lam = ca.MX.sym("lam", tr.nlp["g"].shape[0])
    L = tr.nlp["f"] + ca.dot(lam, tr.nlp["g"])
    ref = ca.Function("ref", [w, P, lam], [ca.jacobian(ca.gradient(L, w), P), ca.jacobian(tr.nlp["g"], P)])
    A, B = (ca.DM(m).full() for m in ref(x, p, lg))
    Mx, Mg = ocp.sensitivity().mixed_derivatives(x, p, lg)
    np.testing.assert_allclose(Mx, A, rtol=0, atol=1e-12 * np.abs(A).max())
    np.testing.assert_allclose(Mg, B, rtol=0, atol=1e-12 * np.abs(B).max())


@pytest.mark.slow
def test_multiplier_gradient_every_entry_synthetic(s3100):
    ocp = LapOCP(s3100, ds=2.0, ipopt=IpoptSettings(tol=1e-11))
    r = ocp.solve()
    g = np.abs(r.dT_dtheta)
    names = [n for n, gi in zip(REAR_WING.names, g) if gi > 1e-3 * g.max()]
    _fd_check(ocp, r, names)


@pytest.mark.slow
def test_multiplier_gradient_real_track(shared_tracks):
    ocp = LapOCP(load_track(shared_tracks / "Spielberg.csv"), ds=3.0, ipopt=IpoptSettings(tol=1e-11))
    r = ocp.solve()
    g = np.abs(r.dT_dtheta)
    names = [n for n, gi in zip(REAR_WING.names, g) if gi > 1e-3 * g.max()]
    _fd_check(ocp, r, names)
