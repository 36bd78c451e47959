"""The NLP's hand-assembled derivatives (fixed and free design) against CasADi's AD."""
import casadi as ca
import numpy as np

from winglap.aero import REAR_WING
from winglap.ocp.nlp.derivatives import nlp_derivative_functions
from winglap.ocp.solver.lap import LapOCP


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
