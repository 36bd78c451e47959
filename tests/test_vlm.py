"""Validation of the ``vlm`` aero model (aero/vlm/).

The values the model gives against each reference are quoted in docs/vlm.md.
"""
from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from winglap.aero import REAR_WING, get_model
from winglap.aero.vlm import (
    DEFAULT_PANELLING,
    H_CLEARANCE,
    Element,
    Panelling,
    Planform,
    VLMModel,
    lattice,
    rear_wing_lattice,
    wing_elements,
)
from winglap.aero.vlm.ops import _lu_solve_nopivot, _Ops
from winglap.aero.vlm.section import _section_correction

SP = REAR_WING
BASE = SP.baseline
ALPHA = math.radians(4.0)


@pytest.fixture(scope="module")
def model() -> VLMModel:
    return get_model("vlm")


@pytest.fixture(scope="module")
def fun(model):
    return model.casadi_function()


# ---------------------------------------------------------------------------
# kernels
# ---------------------------------------------------------------------------
def _biot_savart_quadrature(P, A, B, n=20001):
    """Velocity per unit circulation of segment A->B at P by brute-force quadrature."""
    t = np.linspace(0.0, 1.0, n)
    X = A[None, :] + t[:, None] * (B - A)[None, :]
    r = P[None, :] - X
    dl = (B - A)[None, :]
    integrand = np.cross(dl, r) / np.linalg.norm(r, axis=1)[:, None] ** 3
    return np.trapezoid(integrand, t, axis=0) / (4 * np.pi)


def test_horseshoe_kernel_matches_biot_savart_quadrature():
    """One horseshoe with a long (100-chord) wake against brute-force Biot-Savart."""
    from winglap.aero.vlm.kernels import _diffs, _normalwash, _REAL, _Sources

    ops = _Ops("numpy")
    A, B = np.array([0.1, 0.2, 0.05]), np.array([0.3, 0.7, -0.02])
    far = 2000.0
    P = np.array([0.6, 0.35, 0.12])
    v = (_biot_savart_quadrature(P, A, B)
         + _biot_savart_quadrature(P, np.array([far, A[1], A[2]]), A, n=400001)
         + _biot_savart_quadrature(P, B, np.array([far, B[1], B[2]]), n=400001))
    src = _Sources(np.array([A[0], B[0]]), np.array([A[1], B[1]]), np.array([A[2], B[2]]),
                   np.array([0]), np.array([1]), np.array([1.0]), hs=B[1] - A[1], hsT=B[0] - A[0],
                   hsD=-(B[2] - A[2]))
    for normal in ([1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]):
        n = tuple(np.array([c]) for c in normal)
        w = _normalwash(ops, _diffs(ops, P[[0]], P[[1]], P[[2]], src, None), src, _REAL[:1], n)
        assert w[0, 0] == pytest.approx(float(np.dot(normal, v)), rel=2e-4, abs=1e-7)


def test_lu_without_pivoting_matches_numpy():
    rng = np.random.default_rng(3)
    A = rng.normal(size=(12, 12)) + 8 * np.eye(12)
    b = rng.normal(size=(12, 2))
    x = np.array(ca.DM(_lu_solve_nopivot(ca.DM(A), ca.DM(b))))
    np.testing.assert_allclose(x, np.linalg.solve(A, b), rtol=1e-12, atol=1e-13)


# ---------------------------------------------------------------------------
# lifting-line theory (flat, unswept, AR 20, free air)
# ---------------------------------------------------------------------------
def _glauert_rectangular(AR: float, alpha: float, a0: float = 2 * math.pi, n_terms: int = 80):
    """Prandtl lifting line for a rectangular wing by Glauert's series: (CL, CDi)."""
    n = np.arange(1, 2 * n_terms, 2)
    th = (np.arange(1, n_terms + 1) - 0.5) * math.pi / (2 * n_terms)
    mu = a0 / (4 * AR)  # a0 c / (4 b), chord 1
    M = np.sin(np.outer(th, n)) * (np.sin(th)[:, None] + n[None, :] * mu)
    An = np.linalg.solve(M, mu * alpha * np.sin(th))
    CL = math.pi * AR * An[0]
    delta = float(np.sum(n[1:] * (An[1:] / An[0]) ** 2))
    return CL, CL**2 / (math.pi * AR) * (1 + delta)


def test_lifting_line_elliptic_wing_AR20():
    """Elliptic planform: LLT gives CL = 2 pi alpha AR / (AR + 2) and CDi = CL^2 / (pi AR)."""
    AR, b = 20.0, 20.0
    S = b * b / AR
    c0 = 4 * S / (math.pi * b)
    res = lattice([Element(0.0, 0.0, c0, ALPHA)],
                  Planform(b / 2, chord_scale=lambda e: np.sqrt(np.clip(1 - e**2, 0, None))),
                  Panelling(n_span=20, n_chord=(1,), cosine_weight=1.0))
    CL, CDi = res.CLA / S, res.CDiA / S
    CL_llt = 2 * math.pi * ALPHA * AR / (AR + 2)
    assert abs(CL / CL_llt - 1) < 0.02  # the lattice gives -1.3 % (lifting-surface effect, cf. Helmbold)
    assert abs(CDi / (CL**2 / (math.pi * AR)) - 1) < 0.02  # at the same lift: +0.03 % (0.026 %)
    assert abs(CDi / (CL_llt**2 / (math.pi * AR)) - 1) < 0.03  # at the same alpha: -2.5 %


def test_lifting_line_rectangular_wing_AR20():
    """Rectangular AR 20 against Glauert's series solution of Prandtl's equation."""
    AR = 20.0
    res = lattice([Element(0.0, 0.0, 1.0, ALPHA)], Planform(AR / 2), Panelling(n_span=20, n_chord=(1,)))
    CL, CDi = res.CLA / AR, res.CDiA / AR
    CL_llt, CDi_llt = _glauert_rectangular(AR, ALPHA)
    assert abs(CL / CL_llt - 1) < 0.02  # the lattice gives -1.6 %
    # induced drag at equal lift: lifting-surface theory (and aerosandbox's VLM) load
    # the rectangular tip less than lifting-line theory: -4.8 %
    assert abs((CDi / CL**2) / (CDi_llt / CL_llt**2) - 1) < 0.06


def test_section_model_thin_airfoil_and_convergence():
    """2-D section: cambered plate vs thin-airfoil theory; the 3-element section converges."""
    from winglap.aero.vlm.section import _section_system

    ops = _Ops("numpy")
    m = 0.05
    cl = {}
    for n in (1, 16):
        A, rhs, *_ = _section_system(ops, [Element(0.0, 0.0, 1.0, ALPHA, camber=m)], [n], None)
        cl[n] = 2 * np.sum(np.linalg.solve(A, rhs))
    # one lumped vortex: 2 pi sin(alpha + atan(2 m)) exactly (the 1/4-3/4 rule)
    assert cl[1] == pytest.approx(2 * math.pi * math.sin(ALPHA + math.atan(2 * m)), rel=1e-12)
    # 16 vortices vs linearised thin-airfoil theory 2 pi (alpha + 2 m): the boundary
    # condition uses the sine of the local slope angle (-1.4 %)
    assert cl[16] == pytest.approx(2 * math.pi * (ALPHA + 2 * m), rel=0.02)
    els = wing_elements(SP.unpack(BASE))
    cls = []
    for n in (8, 32):
        A, rhs, *_ = _section_system(ops, els, [n] * 3, H_CLEARANCE)
        cls.append(2 * np.sum(np.linalg.solve(A, rhs)))
    assert cls[0] == pytest.approx(cls[1], rel=0.01)


# ---------------------------------------------------------------------------
# an independent vortex-lattice code
# ---------------------------------------------------------------------------
def test_swept_wing_against_aerosandbox():
    asb = pytest.importorskip("aerosandbox")
    anp = pytest.importorskip("aerosandbox.numpy")
    b, c, sweep = 6.0, 1.0, 30.0
    x_tip = b / 2 * math.tan(math.radians(sweep))
    wing = asb.Wing(name="w", symmetric=True, xsecs=[
        asb.WingXSec(xyz_le=[0, 0, 0], chord=c, airfoil=asb.Airfoil("naca0012")),
        asb.WingXSec(xyz_le=[x_tip, b / 2, 0], chord=c, airfoil=asb.Airfoil("naca0012")),
    ])
    plane = asb.Airplane(wings=[wing], s_ref=b * c, c_ref=c, b_ref=b)
    vlm = asb.VortexLatticeMethod(
        airplane=plane, op_point=asb.OperatingPoint(velocity=1.0, alpha=4.0),
        spanwise_resolution=30, chordwise_resolution=6, spanwise_spacing_function=anp.cosspace,
        chordwise_spacing_function=anp.linspace, align_trailing_vortices_with_wind=True, verbose=False)
    ref = vlm.run()
    res = lattice([Element(0.0, 0.0, c, ALPHA)], Planform(b / 2, sweep=math.radians(sweep)),
                  Panelling(n_span=16, n_chord=(1,)))
    assert res.CLA / (b * c) == pytest.approx(float(ref["CL"]), rel=0.03)  # the lattice gives -0.1 %
    assert res.CDiA / (b * c) == pytest.approx(float(ref["CD"]), rel=0.03)  # the lattice gives +0.5 %


# ---------------------------------------------------------------------------
# ground effect
# ---------------------------------------------------------------------------
def test_ground_effect_monotone_and_free_air_limit():
    d = SP.unpack(BASE)
    heights = [0.3, 0.45, 0.6, H_CLEARANCE, 1.2, 2.0, 5.0, 20.0, 200.0]
    cla = [float(rear_wing_lattice(d, clearance=h).CLA) for h in heights]
    free = float(rear_wing_lattice(d, clearance=None).CLA)
    assert all(a > b for a, b in zip(cla, cla[1:])), cla  # CL rises as the clearance falls
    assert all(c > free for c in cla)
    assert cla[-1] == pytest.approx(free, rel=2e-4)
    assert cla[heights.index(H_CLEARANCE)] / free - 1 == pytest.approx(0.047, abs=0.02)  # the lattice gives +4.7 %


def test_single_wing_ground_effect_raises_lift_and_cuts_induced_drag():
    el = [Element(0.0, 0.0, 1.0, ALPHA)]
    pan = Panelling(n_span=12, n_chord=(2,), n_section=0, lump_images=False)
    free = lattice(el, Planform(3.0), pan)
    near = lattice(el, Planform(3.0, clearance=0.5), pan)
    assert near.CLA > 1.2 * free.CLA
    assert near.CDiA / near.CLA**2 < free.CDiA / free.CLA**2


def test_lumped_ground_images_match_full_images():
    d = SP.unpack(BASE)
    full = rear_wing_lattice(d, Panelling(lump_images=False))
    lump = rear_wing_lattice(d, Panelling(lump_images=True))
    assert float(lump.CLA) == pytest.approx(float(full.CLA), rel=2e-3)  # the lattice gives 6e-4
    assert float(lump.CDiA) == pytest.approx(float(full.CDiA), rel=2e-3)


# ---------------------------------------------------------------------------
# chordwise section correction and mesh convergence
# ---------------------------------------------------------------------------
def test_section_correction_reproduces_fine_section_in_2d_limit():
    """At huge span the corrected 1-panel lattice carries the fine 2-D section's circulation."""
    ops = _Ops("numpy")
    els = wing_elements(SP.unpack(BASE))
    plan = Planform(500.0)
    coarse = lattice(els, plan, Panelling(n_span=12, n_chord=(1, 1, 1), n_section=16))
    fine = lattice(els, plan, Panelling(n_span=12, n_chord=(16, 16, 16), n_section=0))
    assert float(coarse.CLA) == pytest.approx(float(fine.CLA), rel=5e-3)
    d_A, d_rhs, x_off, x_c, z_c = _section_correction(ops, els, (1, 1, 1), 16, None)
    assert np.all(np.isfinite(d_A)) and 0.0 < x_c < 0.5


def test_mesh_convergence_of_CLA():
    d = SP.unpack(BASE)
    r0 = rear_wing_lattice(d, DEFAULT_PANELLING)
    r1 = rear_wing_lattice(d, DEFAULT_PANELLING.finer(2))
    assert float(r1.CLA) / float(r0.CLA) - 1 == pytest.approx(0.0, abs=0.01)  # the lattice gives +0.62 %
    assert float(r1.CDiA) / float(r0.CDiA) - 1 == pytest.approx(0.0, abs=0.02)  # the lattice gives +1.1 %


# ---------------------------------------------------------------------------
# the model on the design space
# ---------------------------------------------------------------------------
def test_registry_and_interface(model, fun):
    assert isinstance(model, VLMModel) and model.name == "vlm" and model.symbolic
    s = model.summary(BASE)
    assert set(s) == {"CLA", "CDA", "x_CoP", "L_over_D", "model"} and s["model"] == "vlm"
    assert fun.size1_in(0) == len(SP) and fun.size1_out(0) == 3
    info = model.analyse(BASE)
    assert sum(info["CLA_elements"]) == pytest.approx(info["CLA"], rel=1e-12)
    assert info["CDA"] == pytest.approx(info["CDiA"] + info["CDpA"], rel=1e-12)


def test_baseline_magnitude_is_that_of_an_f1_rear_wing(model):
    """Baseline CLA in the band of a real F1 rear wing, 0.9-1.5 m^2.

    A 2022+ F1 car carries CLA ~3.5 m^2 (the car composition); public figures put the
    rear wing at ~20 % (f1newbie.com glossary "rear wing") to ~40 % (the car
    composition: 1.45 of 3.5 m^2) of it.  The lattice has free tips (no
    endplate panels), which keeps it at the low end of the band.
    """
    cla, cda, xcop = model.evaluate(BASE)
    assert 0.9 <= cla <= 1.5
    assert 5.0 < cla / cda < 15.0
    assert 0.3 < xcop < 0.6


def test_downforce_conventions(model):
    def cla(**kw):
        return model.evaluate(SP.from_mapping(kw))[0]

    base = cla()
    assert base > 0  # downforce positive
    assert cla(wing_AoA_deg=6) > base and cla(flap1_deg=10) > base and cla(flap2_deg=16) > base
    assert cla(twist_deg=0.0) > base and cla(tip_washout_deg=2.0) < base
    assert cla(gurney_mm=16) > base and cla(span=1.6) > base
    # more flap loads the rear of the section: the centre of pressure moves aft
    assert model.evaluate(SP.from_mapping({"flap2_deg": 20}))[2] > model.evaluate(BASE)[2]


def test_numpy_and_casadi_agree(model, fun):
    rng = np.random.default_rng(7)
    designs = [BASE, SP.low, SP.high] + [SP.low + rng.random(len(SP)) * (SP.high - SP.low) for _ in range(5)]
    for th in designs:
        w = model.wing(th)
        num = np.array([float(w.CLA), float(w.CDA), float(w.x_CoP)])
        sym = np.array(fun(th)).ravel()
        np.testing.assert_allclose(sym, num, rtol=1e-12, atol=0)


def test_casadi_jacobian_matches_central_differences(fun):
    J = fun.jacobian()
    rng = np.random.default_rng(11)
    for th in (BASE, SP.low + rng.random(len(SP)) * (SP.high - SP.low)):
        Jc = np.array(J(th, 0))
        Jf = np.zeros_like(Jc)
        for i in range(len(SP)):
            h = 1e-5 * max(1.0, abs(th[i]))
            tp, tm = th.copy(), th.copy()
            tp[i] += h
            tm[i] -= h
            Jf[:, i] = (np.array(fun(tp)).ravel() - np.array(fun(tm)).ravel()) / (2 * h)
        scale = np.abs(Jf).max(axis=1, keepdims=True)
        np.testing.assert_allclose(Jc, Jf, rtol=1e-5, atol=1e-6 * float(scale.max()))


def test_complex_step_jacobian_is_the_casadi_ad_jacobian(model, fun):
    """VLMModel.jacobian (the complex step on numpy, what the parameter route uses) against
    CasADi's AD of the symbolic lattice, at the baseline, the box corners and random designs."""
    J = fun.jacobian()
    rng = np.random.default_rng(3)
    designs = [BASE, SP.low, SP.high] + [SP.low + rng.random(len(SP)) * (SP.high - SP.low) for _ in range(3)]
    for th in designs:
        Ja = np.array(J(th, 0))
        Jc = VLMModel().jacobian(th)
        assert np.abs(Jc - Ja).max() <= 1e-12 * np.abs(Ja).max()
    assert model.jacobian(BASE) is not model.jacobian(BASE)  # the cache hands out copies


@pytest.mark.slow  # about 25 s: two vlm laps
def test_vlm_lap_on_both_aero_routes(model):
    """``--aero vlm`` solves a fixed design on the parameter route (the wing values as NLP
    parameters); the symbolic route (the lattice's expressions in the NLP) gives the same lap,
    gradient and design Hessian."""
    from winglap.ocp.solver.lap import LapOCP
    from winglap.tracks import load_track

    trk = load_track("synthetic-3100")
    th = SP.from_mapping({"wing_AoA_deg": 6.0, "flap2_deg": 16.0})
    par = LapOCP(trk, ds=10.0, model=model)
    sym = LapOCP(trk, ds=10.0, model=model, aero_route="symbolic")
    assert par.parameter_route and not sym.parameter_route
    rp, rs = par.solve(th), sym.solve(th)
    assert rp.lap_time == pytest.approx(rs.lap_time, rel=1e-12)  # identical
    g = np.abs(rs.dT_dtheta).max()
    assert np.abs(rp.dT_dtheta - rs.dT_dtheta).max() <= 1e-10 * g  # the lattice gives 2e-15
    Hp, Hs = par.design_hessian(), sym.design_hessian()
    assert np.abs(Hp - Hs).max() <= 1e-10 * np.abs(Hs).max()  # the lattice gives 7e-15


def test_jax_backend_agrees():
    jax = pytest.importorskip("jax")
    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp

    els = [Element(0.0, 0.0, 1.0, ALPHA, camber=0.05), Element(0.95, -0.05, 0.4, 3 * ALPHA)]
    plan = Planform(2.0, sweep=0.2, dihedral=0.02, twist=-0.03, clearance=1.5)
    pan = Panelling(n_span=4, n_chord=(1, 1), n_section=4)
    ref = lattice(els, plan, pan)
    jx = jax.jit(lambda a: lattice([Element(0.0, 0.0, 1.0, a, camber=0.05), Element(0.95, -0.05, 0.4, 3 * a)],
                                   plan, pan).CLA)
    assert float(jx(jnp.asarray(ALPHA))) == pytest.approx(float(ref.CLA), rel=1e-12)
