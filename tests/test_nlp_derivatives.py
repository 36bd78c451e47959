"""The NLP's hand-assembled derivatives (fixed and free design) against CasADi's AD."""
import casadi as ca
import numpy as np

from winglap.aero import REAR_WING
from winglap.ocp.nlp.derivatives import nlp_derivative_functions
from winglap.ocp.solver.lap import LapOCP


def _assert_equal_to_casadi_ad(tr, d, x, p, lam, lf=0.7):
    """grad_f, jac_g and the upper triangle of the Lagrangian's Hessian of the derivative set ``d``
    against CasADi's AD of the NLP expressions of ``tr``, at (x, p) with multipliers (lf, lam)."""
    w, P, f, g = tr.nlp["x"], tr.nlp["p"], tr.nlp["f"], tr.nlp["g"]
    lf_sym = ca.MX.sym("lf")
    lg = ca.MX.sym("lg", g.shape[0])
    ref = ca.Function("ref", [w, P, lf_sym, lg], [ca.gradient(f, w), ca.jacobian(g, w),
                                                  ca.triu(ca.hessian(lf_sym * f + ca.dot(lg, g), w)[0])])
    G0, J0, H0 = (ca.DM(a).full() for a in ref(x, p, lf, lam))
    G1 = ca.DM(d["grad_f"](x, p)[1]).full()
    J1 = ca.DM(d["jac_g"](x, p)[1]).full()
    H1 = ca.DM(d["hess_lag"](x, p, lf, lam)).full()
    for a, b in ((G0, G1), (J0, J1), (H0, H1)):
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-10 * max(1.0, np.abs(a).max()))


def test_hand_derivatives_equal_casadi_ad(s3100):
    ocp = LapOCP(s3100, ds=10.0)
    tr = ocp.tr
    d = nlp_derivative_functions(tr, ocp.car)
    rng = np.random.default_rng(0)
    x = ocp.initial_guess(REAR_WING.baseline) + 0.01 * rng.standard_normal(tr.nx)
    lam = rng.standard_normal(tr.nlp["g"].shape[0])
    _assert_equal_to_casadi_ad(tr, d, x, REAR_WING.baseline, lam)


def test_free_design_derivatives_equal_casadi_ad(s3100):
    """Hand-built derivatives of the simultaneous NLP (design as variables) against CasADi AD."""
    from winglap.aero import get_model
    from winglap.ocp.car.params import default_car
    from winglap.ocp.nlp.transcription import transcribe

    tr = transcribe(s3100, 20.0, default_car(), get_model("seed-incar"), free_design=True)
    d = nlp_derivative_functions(tr, default_car())
    rng = np.random.default_rng(0)
    x = np.r_[rng.uniform(0.5, 1.0, 7 * tr.N), rng.uniform(0.2, 0.8, 15)]
    lam = rng.standard_normal(tr.nlp["g"].shape[0])
    _assert_equal_to_casadi_ad(tr, d, x, [], lam)
