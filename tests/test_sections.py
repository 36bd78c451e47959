"""NeuralFoil's section model (winglap.aero.sections): the port equals the package, on every backend."""
from __future__ import annotations

import subprocess
import sys

import casadi as ca
import numpy as np
import pytest

from winglap.aero.sections import naca4_kulfan, section_coefficients
from winglap.aero.sections.kulfan import kulfan_surfaces, naca4_surfaces, normalize, parse_naca4, selig_coordinates

SECTIONS = ("naca4412", "naca0012", "naca6409")
FIELDS = {"cl": "CL", "cd": "CD", "cm": "CM", "top_xtr": "Top_Xtr", "bot_xtr": "Bot_Xtr",
          "confidence": "analysis_confidence"}
ALPHA = np.linspace(-5.0, 20.0, 11)  # [deg]
RE = np.geomspace(1e5, 5e6, 5)


def _grid() -> tuple[np.ndarray, np.ndarray]:
    a, r = np.meshgrid(ALPHA, RE)
    return a.ravel(), r.ravel()


def _kulfan_vector(k: dict) -> np.ndarray:
    return np.concatenate([k["upper_weights"], k["lower_weights"], [k["leading_edge_weight"], k["TE_thickness"]]])


def _kulfan_dict(v) -> dict:
    return {"upper_weights": v[0:8], "lower_weights": v[8:16], "leading_edge_weight": v[16], "TE_thickness": v[17]}


def _assert_coefficients_close(got, want, rtol: float) -> None:
    """Each output equal to rtol relative (an absolute floor of rtol x 1e-3 for values that cross zero)."""
    for field in FIELDS:
        value = getattr(got, field)
        value = value.full() if isinstance(value, ca.DM) else value
        np.testing.assert_allclose(np.ravel(value), np.ravel(getattr(want, field)),
                                   rtol=rtol, atol=rtol * 1e-3, err_msg=field)


@pytest.fixture(scope="module")
def symbolic_sx() -> ca.Function:
    """The port on CasADi SX: (alpha [deg], Re, 18 Kulfan parameters) -> (cl, cd, cm, top, bot, conf)."""
    alpha, re, k = ca.SX.sym("alpha"), ca.SX.sym("Re"), ca.SX.sym("k", 18)
    c = section_coefficients(_kulfan_dict(k), alpha, re)
    return ca.Function("nf", [alpha, re, k], [ca.vertcat(*c)])


@pytest.mark.parametrize("name", SECTIONS)
def test_numpy_port_equals_neuralfoil(name):
    asb = pytest.importorskip("aerosandbox")
    nf = pytest.importorskip("neuralfoil")
    k = asb.Airfoil(name).to_kulfan_airfoil().kulfan_parameters
    alpha, re = _grid()
    ref = nf.get_aero_from_kulfan_parameters(k, alpha, re, model_size="xlarge")
    got = section_coefficients(k, alpha, re)
    for field, key in FIELDS.items():
        np.testing.assert_allclose(getattr(got, field), ref[key], rtol=1e-10, atol=1e-13, err_msg=key)


def test_numpy_port_equals_neuralfoil_with_transition_and_other_sizes():
    asb = pytest.importorskip("aerosandbox")
    nf = pytest.importorskip("neuralfoil")
    k = asb.Airfoil("naca2412").to_kulfan_airfoil().kulfan_parameters
    alpha, re = _grid()
    for size in ("xxsmall", "large"):
        ref = nf.get_aero_from_kulfan_parameters(k, alpha, re, n_crit=6.0, xtr_upper=0.3, xtr_lower=0.7,
                                                 model_size=size)
        got = section_coefficients(k, alpha, re, n_crit=6.0, xtr_upper=0.3, xtr_lower=0.7, model_size=size)
        for field, key in FIELDS.items():
            np.testing.assert_allclose(getattr(got, field), ref[key], rtol=1e-10, atol=1e-13, err_msg=key)


@pytest.mark.parametrize("name", SECTIONS)
def test_naca4_kulfan_equals_aerosandbox_fit(name):
    asb = pytest.importorskip("aerosandbox")
    ref = asb.Airfoil(name).to_kulfan_airfoil().kulfan_parameters
    np.testing.assert_allclose(_kulfan_vector(naca4_kulfan(name)), _kulfan_vector(ref), rtol=0, atol=1e-12)


def test_naca4_kulfan_reproduces_the_naca_shape():
    """The fitted Kulfan surfaces lie within 2e-4 chord of the NACA 4412 ordinates (aft of the nose, x > 0.02)."""
    contour = normalize(selig_coordinates(*naca4_surfaces(*parse_naca4("naca4412"))))
    k = naca4_kulfan("naca4412")
    le = int(np.argmin(contour[:, 0]))
    for points, side in ((contour[: le + 1], 0), (contour[le:], 1)):
        aft = points[points[:, 0] > 0.02]
        assert np.max(np.abs(kulfan_surfaces(k, aft[:, 0])[side] - aft[:, 1])) < 2e-4  # [chords]


def test_casadi_sx_equals_numpy(symbolic_sx):
    alpha, re = _grid()
    for name in SECTIONS:
        k = naca4_kulfan(name)
        want = section_coefficients(k, alpha, re)
        got = np.hstack([symbolic_sx(a, r, _kulfan_vector(k)).full() for a, r in zip(alpha, re)])
        _assert_coefficients_close(type(want)(*got), want, rtol=1e-12)


def test_casadi_mx_and_vectorised_cases_equal_numpy():
    k = naca4_kulfan("naca4412")
    alpha, re = _grid()
    want = section_coefficients(k, alpha, re)
    a_mx = ca.MX.sym("a", 1, alpha.size)
    f = ca.Function("nf", [a_mx], [ca.vertcat(*section_coefficients(k, a_mx, re))])
    _assert_coefficients_close(type(want)(*f(alpha[None, :]).full()), want, rtol=1e-12)
    got_dm = section_coefficients(k, ca.DM(alpha[None, :]), re)
    _assert_coefficients_close(got_dm, want, rtol=1e-12)


def test_jax_equals_numpy():
    jax = pytest.importorskip("jax")
    previous = jax.config.read("jax_enable_x64")
    jax.config.update("jax_enable_x64", True)
    try:
        import jax.numpy as jnp

        k = naca4_kulfan("naca4412")
        alpha, re = _grid()
        kj = {key: jnp.asarray(v) for key, v in k.items()}
        got = jax.jit(lambda a, r: section_coefficients(kj, a, r))(jnp.asarray(alpha), jnp.asarray(re))
        _assert_coefficients_close(type(got)(*map(np.asarray, got)), section_coefficients(k, alpha, re), rtol=1e-10)
    finally:
        jax.config.update("jax_enable_x64", previous)


def test_casadi_jacobian_matches_central_differences():
    """d(cl, cd)/d(alpha, 16 CST weights) from CasADi against central differences of the numpy port."""
    alpha, k = ca.SX.sym("alpha"), ca.SX.sym("k", 18)
    c = section_coefficients(_kulfan_dict(k), alpha, 2e6)
    z = ca.vertcat(alpha, k[:16])
    jac = ca.Function("nf_jacobian", [alpha, k], [ca.jacobian(ca.vertcat(c.cl, c.cd), z)])
    k0 = _kulfan_vector(naca4_kulfan("naca4412"))

    def f(zv):
        cc = section_coefficients(_kulfan_dict(np.concatenate([zv[1:], k0[16:]])), zv[0], 2e6)
        return np.array([cc.cl[0], cc.cd[0]])

    for a0 in (2.0, 10.0, 16.0):
        z0 = np.concatenate([[a0], k0[:16]])
        steps = np.where(np.arange(z0.size) == 0, 1e-4, 1e-6)  # [deg], [-]
        fd = np.column_stack([(f(z0 + h * e) - f(z0 - h * e)) / (2 * h) for h, e in zip(steps, np.eye(z0.size))])
        exact = jac(a0, k0).full()
        for row_fd, row_exact, name in zip(fd, exact, ("cl", "cd")):  # entries near 0: relative to the row's largest
            np.testing.assert_allclose(row_fd, row_exact, rtol=1e-6, atol=1e-6 * np.max(np.abs(row_exact)),
                                       err_msg=f"d{name}/d(alpha, weights) at alpha = {a0} deg")


def test_no_nan_over_a_sobol_sample():
    qmc = pytest.importorskip("scipy.stats.qmc")
    u = qmc.Sobol(d=23, scramble=True, seed=7).random(512)
    k0 = _kulfan_vector(naca4_kulfan("naca4412"))
    weights = k0[:16, None] + 0.3 * (2 * u[:, :16].T - 1)
    kulfan = {"upper_weights": weights[:8], "lower_weights": weights[8:], "leading_edge_weight": 0.4 * (2 * u[:, 16] - 1),
              "TE_thickness": 0.02 * u[:, 17]}
    c = section_coefficients(kulfan, alpha_deg=-15 + 45 * u[:, 18], Re=10 ** (4 + 3 * u[:, 19]),
                             n_crit=4 + 10 * u[:, 20], xtr_upper=u[:, 21], xtr_lower=u[:, 22])
    for field in FIELDS:
        assert np.all(np.isfinite(getattr(c, field))), field
    assert np.all(c.cd > 0)
    assert np.all((c.confidence >= 0) & (c.confidence <= 1))


def test_naca4412_stalls_between_5_and_25_degrees():
    """NeuralFoil's CLmax of NACA 4412 at Re 2e6: about 1.77 at 17.25 deg (experiment at Re 3e6: about 1.6 at 14-16 deg)."""
    alpha = np.arange(0.0, 25.0001, 0.05)
    cl = section_coefficients(naca4_kulfan("naca4412"), alpha, 2e6).cl
    i = int(np.argmax(cl))
    assert 5.0 < alpha[i] < 25.0 and cl[-1] < cl[i] - 0.1
    assert abs(alpha[i] - 17.25) < 0.1 and abs(cl[i] - 1.7669) < 1e-3


def test_the_product_does_not_import_aerosandbox():
    code = ("import sys; from winglap.aero.sections import naca4_kulfan, section_coefficients; "
            "section_coefficients(naca4_kulfan('naca4412'), 5.0, 1e6); "
            "assert 'aerosandbox' not in sys.modules and 'neuralfoil' not in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True)
