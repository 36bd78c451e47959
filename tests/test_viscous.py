"""The ``viscous`` wing model: coupling converged, lift capped at the sections' stall, one source on
numpy / CasADi / JAX, exact Jacobian, smooth over the design box."""
import math

import numpy as np
import pytest
from scipy.stats import qmc

from winglap.aero import REAR_WING, get_model
from winglap.aero.viscous import installation as inst
from winglap.aero.viscous.model import ViscousModel

BASE = REAR_WING.baseline
HIGH_INCIDENCE = REAR_WING.from_mapping({"wing_AoA_deg": 9.0, "flap1_deg": 22.0,
                                     "flap2_deg": 28.0})


@pytest.fixture(scope="module")
def model():
    return get_model("viscous")


def sobol(n, seed=7):
    z = qmc.Sobol(len(REAR_WING), seed=seed).random(n)
    return REAR_WING.low + z * (REAR_WING.high - REAR_WING.low)


@pytest.mark.parametrize("theta", [BASE, HIGH_INCIDENCE], ids=["baseline", "high-incidence"])
def test_coupling_converges(model, theta):
    a = model.analyse(theta)
    assert a["coupling_residual"] < 1e-6, a["coupling_residual"]  # in lift coefficient


def test_no_strip_exceeds_its_section_maximum(model):
    """At the box's highest incidences every element is past its stall and carries its maximum."""
    d = REAR_WING.unpack(HIGH_INCIDENCE)
    res, _, info = model.free_wing(d)
    c = info["coupled"]
    ns = model.panelling.n_span
    cos2 = math.cos(math.radians(d["sweep_deg"])) ** 2
    cl_n = np.asarray(c.cl).reshape(3, ns) / cos2
    # each section's own maximum, on a fine grid of NeuralFoil evaluations
    from winglap.aero.sections import section_coefficients
    from winglap.aero.viscous.sections import MODEL_SIZE, N_CRIT, SECTIONS, element_kulfan

    grid = np.arange(5.0, 26.0, 0.05)
    trip = d["boundary_layer_trip_x"]
    cl_max = np.array([np.max(section_coefficients(element_kulfan(name, d, c), grid, Re, N_CRIT, trip, trip,
                                                   MODEL_SIZE).cl)
                       for name, c, Re in zip(SECTIONS, info["chords"], info["Re"])])
    assert np.all(cl_n <= cl_max[:, None] + 1e-6), (cl_n, cl_max)
    assert np.all(cl_n[1:] >= cl_max[1:, None] - 0.02), "the stalled flaps should sit at their maxima"
    a_n = np.asarray(c.alpha_n_deg).reshape(3, ns)
    a_max = np.array([float(a) - float(s) for (a, _), s in zip(info["stalls"], info["shift_deg"])])
    assert np.any(a_n > a_max[:, None]), "the high-incidence design should stall somewhere"


def test_more_incidence_past_stall_adds_no_lift(model):
    """Past the stall of every element, more flap adds drag, not downforce."""
    d = REAR_WING.unpack(HIGH_INCIDENCE)
    lower = REAR_WING.from_mapping({**d, "flap2_deg": 24.0})
    cla_hi, cda_hi, _ = model.evaluate(HIGH_INCIDENCE)
    cla_lo, cda_lo, _ = model.evaluate(lower)
    assert cla_hi <= cla_lo * 1.01 and cda_hi > cda_lo


def test_numpy_casadi_agree(model):
    f = model.casadi_function()
    for theta in (BASE, HIGH_INCIDENCE):
        np.testing.assert_allclose(np.array(f(theta)).ravel(), model.evaluate(theta), rtol=1e-10)


def test_installation_turns_the_forces():
    L, D = 1.0, 0.1
    cla, cda = inst.in_car(L, D, inst.Installation(q_ratio=0.9, flow_angle_deg=5.0))
    e = math.radians(5.0)
    assert cla == pytest.approx(0.9 * (L * math.cos(e) - D * math.sin(e)))
    assert cda == pytest.approx(0.9 * (D * math.cos(e) + L * math.sin(e)))


def test_no_nan_on_sobol_designs(model):
    for theta in sobol(32):
        a = model.analyse(theta)
        assert np.isfinite([a["CLA"], a["CDA"], a["x_CoP"]]).all(), theta
        assert a["coupling_residual"] < 1e-6, (theta, a["coupling_residual"])


@pytest.mark.slow
def test_no_nan_on_1024_sobol_designs(model):
    out = np.array([model.evaluate(t) for t in sobol(1024, seed=11)])
    assert np.isfinite(out).all()
    assert out[:, 0].max() < 4.0 and out[:, 0].min() > 0.0  # m^2: a rear wing's range


@pytest.mark.slow
def test_no_kink_along_lines(model):
    """Second differences along lines through the box stay O(h^2): a kink would show as an
    isolated second difference ~ h times the slope jump, far above the line's median."""
    rng = np.random.default_rng(3)
    for _ in range(4):
        a, b = sobol(2, seed=int(rng.integers(1000)))
        t = np.linspace(0.0, 1.0, 81)
        f = np.array([model.evaluate(a + ti * (b - a)) for ti in t])
        for k in range(3):
            d2 = np.abs(np.diff(f[:, k], 2))
            scale = np.abs(np.diff(f[:, k])).max() / 80 + 1e-12
            assert d2.max() < 40.0 * scale, (k, d2.max(), scale)


@pytest.mark.slow
def test_jacobian_against_complex_step(model):
    """The JAX Jacobian against the complex step on the numpy path (exact to round-off: every
    operation of the model is complex-analytic in the design).  The JAX Jacobian is the implicit
    derivative of the coupling at its five Newton steps' angles, the complex step the derivative of
    the five-step map: they differ by the steps' convergence error (measured: 6.6e-13 at the
    baseline, 4.4e-10 at the highest incidences)."""
    for theta in (BASE, HIGH_INCIDENCE):
        Jc = model.complex_step_jacobian(theta)
        J = model.jacobian(theta)
        assert np.max(np.abs(J - Jc)) <= 1e-9 * np.max(np.abs(Jc))


@pytest.mark.slow
def test_jax_value_is_the_numpy_value(model):
    """The JAX call's value is the model's (the same five Newton steps; only the derivative is the
    implicit one), to round-off: XLA and LAPACK order the lattice's solve differently (with the
    endplates' 48 unknowns the largest difference measured is 1.02e-14 relative)."""
    from winglap.aero.viscous.jaxfuns import value_and_jacobian

    for theta in (BASE, HIGH_INCIDENCE, *sobol(4, seed=5)):
        value, _ = value_and_jacobian(model)(theta)
        np.testing.assert_allclose(value, model.evaluate(theta), rtol=1e-13, atol=0.0)


@pytest.mark.slow
def test_jacobian_is_the_converged_solutions_derivative(model, monkeypatch):
    """The JAX Jacobian is the implicit derivative of the coupled solution, taken at the angles of the
    five Newton steps.  Against the complex step of the model with the coupling converged to round-off
    (8 Newton steps: residual below 1e-13) it agrees to 1e-9 (the tolerance of the five-step test
    above) at the designs whose five steps leave the largest residuals (1e-9; measured: at most
    1.8e-10, Sobol design 17).  Against the derivative of the five-step map itself it differs there by
    up to 1.0e-9 (docs/wing_model.md, Speed), which is why these designs are compared with the
    converged model."""
    import functools

    import winglap.aero.viscous.model as viscous_model
    from winglap.aero.viscous.coupling import decamber

    designs = [HIGH_INCIDENCE, *sobol(32)[[0, 2, 17, 22]]]
    Js = [model.jacobian(theta) for theta in designs]
    converged = ViscousModel()
    monkeypatch.setattr(viscous_model, "decamber", functools.partial(decamber, n_newton=8))
    for theta, J in zip(designs, Js):
        assert converged.analyse(theta)["coupling_residual"] < 1e-13
        Jc = converged.complex_step_jacobian(theta)
        assert np.max(np.abs(J - Jc)) <= 1e-9 * np.max(np.abs(Jc)), np.max(np.abs(J - Jc)) / np.max(np.abs(Jc))


@pytest.mark.slow
def test_jacobian_with_dumping_against_complex_step():
    """The implicit derivative through the dumping terms of the coupling (``dumping=True``)."""
    m = ViscousModel(dumping=True)
    for theta in (BASE, HIGH_INCIDENCE):
        Jc = m.complex_step_jacobian(theta)
        assert np.max(np.abs(m.jacobian(theta) - Jc)) <= 1e-9 * np.max(np.abs(Jc))


def test_neuralfoil_cases_carry_the_networks_derivative():
    """The JAX path's case-by-case derivative of NeuralFoil (one reverse sweep for all cases) is the
    network's own, in reverse and forward mode, and the values are section_coefficients' on numpy
    and on JAX."""
    from winglap.aero.jaxsetup import configure
    from winglap.aero.sections import section_coefficients
    from winglap.aero.viscous.sections import MODEL_SIZE, N_CRIT, base_kulfan, neuralfoil_cases

    jax = configure()
    import jax.numpy as jnp

    k = base_kulfan("naca6510")
    n, n_lift = 10, 6

    def inputs(p, npx):
        up, lo = np.asarray(k["upper_weights"]), np.asarray(k["lower_weights"])
        s = npx.sqrt(p[0])
        ones = npx.ones(n)
        kulfan = {"upper_weights": npx.stack([up[0] * s * ones, *[u * ones for u in up[1:]]]),
                  "lower_weights": npx.stack([lo[0] * s * ones, *[v * ones for v in lo[1:]]]),
                  "leading_edge_weight": k["leading_edge_weight"],
                  "TE_thickness": p[1] * (1.0 + 0.1 * np.arange(n))}
        return kulfan, npx.asarray(np.linspace(-4.0, 22.0, n)) + p[2], 1e6 * p[3] * (1.0 + 0.2 * np.arange(n)), p[4]

    def plain(p, npx):
        kulfan, alpha, Re, trip = inputs(p, npx)
        c = section_coefficients(kulfan, alpha, Re, N_CRIT, trip, trip, MODEL_SIZE)
        return npx.concatenate([c.cl[:n_lift], c.cd[n_lift:]])

    def cases(p, npx):
        kulfan, alpha, Re, trip = inputs(p, npx)
        return neuralfoil_cases(kulfan, alpha, Re, trip, MODEL_SIZE, n_lift=n_lift)[0]

    p = np.array([1.2, 0.004, 0.7, 1.5, 0.3])
    np.testing.assert_array_equal(cases(p, np), plain(p, np))
    np.testing.assert_allclose(cases(jnp.asarray(p), jnp), plain(p, np), rtol=1e-14)
    J = jax.jacfwd(lambda q: plain(q, jnp))(jnp.asarray(p))
    for mode in (jax.jacrev, jax.jacfwd):
        np.testing.assert_allclose(mode(lambda q: cases(q, jnp))(jnp.asarray(p)), J, rtol=1e-12, atol=1e-15)


def test_decamber_on_jax_keeps_the_newton_values_with_the_implicit_derivative():
    """:func:`decamber` on the baseline mainplane's six strips (its lattice response, rounded) with a
    saturating polar: the JAX values are the numpy values of the five Newton steps, and the JAX
    derivative in the circulations (reverse and forward mode) is the complex-step derivative of the
    converged solution (40 steps) rather than that of the five steps."""
    from winglap.aero import xp
    from winglap.aero.jaxsetup import configure
    from winglap.aero.viscous.coupling import decamber
    from winglap.aero.viscous.sections import SLOPE_STEP_DEG, Polar
    from winglap.aero.vlm.ops import _Ops

    jax = configure()
    import jax.numpy as jnp

    # d cl / d delta of the baseline mainplane's strips (root to tip) and their circulations
    Mcl = np.array([[1.948, 0.555, 0.250, 0.124, 0.060, 0.022], [0.548, 1.644, 0.428, 0.181, 0.080, 0.029],
                    [0.290, 0.453, 1.488, 0.363, 0.137, 0.045], [0.185, 0.239, 0.409, 1.303, 0.293, 0.084],
                    [0.122, 0.146, 0.205, 0.367, 1.050, 0.187], [0.071, 0.083, 0.109, 0.167, 0.293, 0.704]])
    chord = 0.3
    g0 = np.array([0.186, 0.186, 0.174, 0.151, 0.117, 0.072])
    n = len(g0)

    def polar(a_deg, drag):  # thin-airfoil slope about the zero-lift angle, saturating at 1.3
        def cl(a):
            return 1.3 * xp.tanh(2.0 * np.pi * xp.radians(a + 6.875) / 1.3)

        if drag:
            return Polar(cl=cl(a_deg), cd=0.01 + 0.5 * xp.radians(a_deg) ** 2, dcl_dalpha=None, confidence=None)
        return Polar(cl=cl(a_deg), cd=None, dcl_dalpha=(cl(a_deg + SLOPE_STEP_DEG) - cl(a_deg)) / SLOPE_STEP_DEG,
                     confidence=None)

    def solve(g, ops, n_newton=5):
        return decamber(ops, g, ops.const(Mcl * chord / 2), chord=ops.const(np.full(n, chord)), cos_sweep=0.95,
                        alpha_L0=-0.12, polar=polar, n_newton=n_newton)

    def outputs(g, ops, n_newton=5):
        delta, c = solve(g, ops, n_newton)
        return ops.np.concatenate([delta, c.cl, c.cd])

    def complex_step(n_newton):
        return np.stack([np.imag(outputs(g0 + 1e-30j * e, _Ops("numpy"), n_newton)) / 1e-30 for e in np.eye(n)],
                        axis=1)

    jops = _Ops("jax")
    np.testing.assert_allclose(outputs(jnp.asarray(g0), jops), outputs(g0, _Ops("numpy")), rtol=1e-14, atol=1e-16)
    assert 1e-13 < np.max(np.abs(solve(g0, _Ops("numpy"))[1].residual)) < 1e-10  # five steps: nearly converged
    J_converged, J_five = complex_step(40), complex_step(5)
    scale = np.max(np.abs(J_converged))
    for mode in (jax.jacrev, jax.jacfwd):
        J = np.asarray(mode(lambda g: outputs(g, jops))(jnp.asarray(g0)))
        err = np.max(np.abs(J - J_converged))
        assert err <= 1e-11 * scale, err / scale
        assert np.max(np.abs(J - J_five)) > 5.0 * err  # the five-step map's derivative is another one


@pytest.mark.slow
def test_jacobian_against_central_differences(model):
    for theta in (BASE, sobol(1, seed=5)[0]):
        J = model.jacobian(theta)
        Jfd = np.empty_like(J)
        for j in range(len(REAR_WING)):
            h = 1e-5 * (REAR_WING.high[j] - REAR_WING.low[j])
            tp, tm = theta.copy(), theta.copy()
            tp[j] += h
            tm[j] -= h
            Jfd[:, j] = (model.evaluate(tp) - model.evaluate(tm)) / (2 * h)
        err = np.abs(J - Jfd) / (np.abs(J).max(axis=1, keepdims=True) + 1e-12)
        assert err.max() < 1e-6, err.max()


def test_calibration_to_the_cars_wing_share_is_not_physical():
    """The finding docs/wing_model.md reports: the baseline wing reaches CLA 1.45 / CDA 0.49 only
    with a dynamic-pressure ratio far above 1 and a large upwash, so the default installs none."""
    I = inst.calibrate(lambda i: ViscousModel(installation=i), BASE)
    cla, cda, _ = ViscousModel(installation=I).evaluate(BASE)
    assert cla == pytest.approx(inst.TARGET_CLA, abs=1e-8) and cda == pytest.approx(inst.TARGET_CDA, abs=1e-8)
    assert I.q_ratio > 2.0 and I.flow_angle_deg > 10.0, I
    assert inst.DEFAULT == inst.Installation(1.0, 0.0)


def test_aero_command_reports_the_stall(model):
    from winglap.cli import _aero_text

    text = _aero_text(model.summary(HIGH_INCIDENCE))
    lines = text.splitlines()
    assert lines[0].startswith("wing aero (viscous): CLA =")
    rows = [ln for ln in lines if ln.split()[0] in ("mainplane", "flap1", "flap2")]
    assert [ln.split()[0] for ln in rows] == ["mainplane", "flap1", "flap2"]
    margins = model.summary(HIGH_INCIDENCE)["elements"]["stall_margin_deg"]
    assert margins[2] < 0 and f"{margins[2]:+.2f} deg" in rows[2]  # flap2 stalled at the box's highest angles
