"""The joined endplate lattice (aero/vlm/endplate.py) and the endplates of the ``viscous`` model.

Reference for the planar wing: the effective aspect ratio of a wing with endplates of height h
(from the plate's lower to its upper edge) and span b, AR_e = AR (1 + 1.9 h / b), the empirical
relation J. Katz gives for race-car wings (*Race Car Aerodynamics*, Bentley, 1995), after
Hoerner's collection of end-plate tests (S. F. Hoerner, *Fluid-Dynamic Drag*, 1965).
"""
from __future__ import annotations

from dataclasses import replace

import casadi as ca
import numpy as np
import pytest

from winglap.aero import REAR_WING
from winglap.aero.vlm import Element, Endplate, Panelling, Planform, lattice
from winglap.aero.vlm.wing import wing_elements, wing_endplate, wing_planform

AR = 4.0
ALPHA = np.radians(5.0)


def _planar(h_half: float | None, factor: int = 4):
    """A rectangular flat wing of aspect ratio 4 in free air; endplates h_half above and below."""
    plan = Planform(AR / 2.0)
    if h_half is not None:
        plan = replace(plan, endplate=Endplate(top=-h_half, bottom=h_half, x0=0.0, x1=1.0))
    pan = Panelling(n_span=8 * factor, n_chord=(factor,), n_section=0, n_plate=(2 * factor, 2 * factor))
    r = lattice([Element(0.0, 0.0, 1.0, ALPHA)], plan, pan)
    return float(r.CLA) / AR, float(r.CDiA) / AR


@pytest.mark.parametrize("h_over_b", [0.1, 0.25])
def test_endplates_raise_the_effective_aspect_ratio_as_katz_and_hoerner_give_within_10_percent(h_over_b):
    cl0, cd0 = _planar(None)
    cl1, cd1 = _planar(0.5 * h_over_b * AR)
    ratio = (cl1**2 / cd1) / (cl0**2 / cd0)  # AR_e / AR at the same lift
    assert ratio == pytest.approx(1.0 + 1.9 * h_over_b, rel=0.10), ratio
    assert cl1 > cl0  # the plates unload the tips less: more lift at the same incidence


def _baseline(pan: Panelling = Panelling(), theta=None, **plate_kw):
    d = REAR_WING.unpack(REAR_WING.baseline if theta is None else theta)
    els = wing_elements(d)
    plate = replace(wing_endplate(d, els), **plate_kw)
    return lattice(els, wing_planform(d, endplate=plate), pan)


def test_the_rear_wing_with_endplates_converges_with_the_panelling():
    """Default panelling (3 + 3 plate strips) against two and four times finer everywhere."""
    r1, r2, r4 = (_baseline(Panelling().finer(f) if f > 1 else Panelling()) for f in (1, 2, 4))
    cla = [float(r.CLA) for r in (r1, r2, r4)]
    cdi = [float(r.CDiA) for r in (r1, r2, r4)]
    assert abs(cla[0] / cla[2] - 1.0) < 0.01 and abs(cla[1] / cla[2] - 1.0) < 0.005, cla
    assert abs(cdi[0] / cdi[2] - 1.0) < 0.04 and abs(cdi[1] / cdi[2] - 1.0) < 0.01, cdi


def test_the_rear_wings_endplates_add_lift_and_cut_the_induced_drag():
    d = REAR_WING.unpack(REAR_WING.baseline)
    free = lattice(wing_elements(d), wing_planform(d))
    plate = _baseline()
    assert float(plate.CLA) > 1.03 * float(free.CLA)
    e_ratio = (float(plate.CLA) ** 2 / float(plate.CDiA)) / (float(free.CLA) ** 2 / float(free.CDiA))
    assert e_ratio > 1.1, e_ratio


def test_the_plates_camber_changes_the_wings_loads():
    """A cambered plate carries a side force at zero incidence, which changes the tip loading."""
    base = _baseline(camber_top=0.02, camber_bottom=0.02)
    for kw in ({"camber_top": 0.05, "camber_bottom": 0.02}, {"camber_top": 0.02, "camber_bottom": 0.05}):
        r = _baseline(**kw)
        assert abs(float(r.CLA) - float(base.CLA)) > 1e-3, kw
        assert abs(float(r.CDiA) - float(base.CDiA)) > 1e-4, kw


def test_numpy_casadi_and_jax_agree_with_endplates():
    theta = REAR_WING.low + 0.37 * (REAR_WING.high - REAR_WING.low)
    ref = _baseline(theta=theta)

    def sym(th):
        d = REAR_WING.unpack(th)
        els = wing_elements(d)
        r = lattice(els, wing_planform(d, endplate=wing_endplate(d, els)), Panelling())
        return ca.vertcat(r.CLA, r.CDiA, r.x_cp)

    for kind in (ca.SX, ca.MX):
        th = kind.sym("theta", len(REAR_WING))
        f = ca.Function("f", [th], [sym(th)])
        out = np.array(f(theta)).ravel()
        np.testing.assert_allclose(out, [ref.CLA, ref.CDiA, ref.x_cp], rtol=1e-10)
    pytest.importorskip("jax")
    from winglap.aero.jaxsetup import configure

    jnp = configure().numpy
    d = REAR_WING.unpack(jnp.asarray(theta))
    els = wing_elements(d)
    r = lattice(els, wing_planform(d, endplate=wing_endplate(d, els)), Panelling())
    np.testing.assert_allclose([float(r.CLA), float(r.CDiA)], [ref.CLA, ref.CDiA], rtol=1e-10)


def test_the_viscous_models_endplate_cambers_move_its_forces_at_the_baseline():
    from winglap.aero.viscous import ViscousModel

    m = ViscousModel()
    J = m.complex_step_jacobian(REAR_WING.baseline)
    for name in ("endplate_camber_1", "endplate_camber_2"):
        j = REAR_WING.names.index(name)
        assert abs(J[0, j]) > 1e-3 and abs(J[1, j]) > 1e-5, (name, J[:, j])
    a = m.analyse(REAR_WING.baseline)
    assert a["coupling_residual"] < 1e-6
    free = ViscousModel(endplates=False).analyse(REAR_WING.baseline)
    assert a["free_air_CLA"] > free["free_air_CLA"] and a["free_air_CDiA"] < free["free_air_CDiA"]
