"""The ``viscous`` aero model: the multi-element lattice coupled to viscous, stalling sections.

wing(theta) -> WingAero(CLA, CDA, x_CoP), in the car:

1. the lattice of the rear wing (:mod:`winglap.aero.vlm`: mainplane and two
   flaps, horseshoe vortices with ground images, the fine 2-D section
   correction), its elements rotated by the flow angle the car induces at the
   wing (:mod:`.installation`);
2. every strip of every element coupled to its NeuralFoil section
   (:mod:`.coupling`, :mod:`.sections`): each carries the lift its section
   carries at its effective angle, capped at the section's maximum; the
   lattice's circulation follows, so the induced drag (Trefftz plane) and the
   centre of pressure are those of the viscous loading;
3. profile drag: the sections' drag on the element planform;
4. the installation in the car: the dynamic-pressure ratio and the flow angle
   turn the wing's lift and drag into the car's downforce and drag.

The design's 15 variables act through these mechanisms (docs/wing_model.md
has the table).  Numpy, JAX and CasADi (SX/MX) from one source.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from winglap.aero import xp
from winglap.aero.base import AeroModel
from winglap.aero.surrogate import WingAero
from winglap.aero.viscous import installation as inst
from winglap.aero.viscous.coupling import decamber
from winglap.aero.viscous.gurney import gurney_shift_deg, gurney_drag
from winglap.aero.viscous.sections import (CAMBER, MODEL_SIZE, NU_AIR, SECTIONS, element_kulfan, element_polar,
                                           per_case, stall_points)
from winglap.aero.vlm.layout import Panelling
from winglap.aero.vlm.ops import TWO_PI, _Ops
from winglap.aero.vlm.section import _section_system
from winglap.aero.vlm.solver import lattice
from winglap.aero.vlm.wing import (CHORD_FRACTIONS, DEFAULT_PANELLING, H_CLEARANCE, endplate_friction_area,
                                   wing_elements, wing_endplate, wing_planform)

#: Reference speed of the section Reynolds numbers [m/s]: 60 m/s (216 km/h), a medium-speed
#: corner, where the rear wing's downforce is worth most lap time.
V_REF = 60.0


def coupled_lattice(elements, plan, panelling: Panelling, kulfans, Re, trip, shift_deg=None,
                    model_size: str = MODEL_SIZE, camber: float = CAMBER, dumping: bool = False):
    """Any (multi-element) lattice wing coupled to its NeuralFoil sections, in free air at V = 1.

    ``elements``/``plan``/``panelling``: the lattice's input (:func:`winglap.aero.vlm.lattice`;
    the elements' parabolic camber should be ``camber``, the sections' own); ``kulfans``: the
    Kulfan parameters of each element's section; ``Re``: each element's Reynolds number normal
    to the sweep line; ``trip``: forced transition x/c (1: free); ``shift_deg``: a shift of each
    section's lift curve (the Gurney); ``dumping``: each forward element works in the stream at
    its trailing edge (:func:`dumping_coefficients`; off by default, docs/wing_model.md says
    why).  Returns (LatticeResult with the coupled circulation,
    profile drag / q [m^2], {"stalls": [(alpha_max, cl_max)], "shift_deg", "coupled"}).
    """
    ns = panelling.n_span
    chords = [e.chord for e in elements]
    if shift_deg is None:
        shift_deg = [0.0] * len(elements)
    if dumping:
        coef, speeds = dumping_coefficients(elements, plan.clearance, panelling.n_section or 8)
        # each element in the stream at its trailing edge: the Reynolds numbers at the inviscid speed
        Re = [r * s for r, s in zip(Re, speeds)]
    else:
        coef, speeds = None, [1.0] * len(elements)
    stalls = stall_points(kulfans, Re, trip, model_size)
    case = {
        "upper_weights": per_case([k["upper_weights"] for k in kulfans], ns),
        "lower_weights": per_case([k["lower_weights"] for k in kulfans], ns),
        "leading_edge_weight": per_case([k["leading_edge_weight"] for k in kulfans], ns),
        "TE_thickness": per_case([k["TE_thickness"] for k in kulfans], ns),
    }
    Re_c, shift_c = per_case(Re, ns), per_case(shift_deg, ns)
    a_max_c = per_case([a for a, _ in stalls], ns)  # NeuralFoil's own angle of maximum lift
    chord_c = per_case(chords, ns)
    cos_sw = xp.cos(plan.sweep)

    def polar(alpha_n_deg, drag):
        return element_polar(case, alpha_n_deg + shift_c, Re_c, trip, a_max_c, model_size, drag)

    def coupling(ops, g, M):
        return decamber(ops, g, M, chord=chord_c, cos_sweep=cos_sw, alpha_L0=-2.0 * camber, polar=polar,
                        dumping=None if coef is None else dumping_matrices(ops, coef, len(elements), ns))

    res = lattice(elements, plan, panelling, coupling=coupling)
    c = res.coupling
    ops = _Ops(xp.backend(c.cd))
    eta_nodes, _ = panelling.stations()
    dy = _strip_widths(ops, eta_nodes, plan.half_span, len(chords))
    cdpa = 2.0 * ops.sum(c.cd * chord_c * dy)
    return res, cdpa, {"stalls": stalls, "shift_deg": shift_deg, "coupled": c, "speeds": speeds}


def dumping_coefficients(elements, clearance, n_section: int = 8):
    """Smith's dumping effect: the velocity each element's trailing edge gets from the elements
    behind it, per unit of their lift coefficient; and the inviscid trailing-edge speeds.

    A. M. O. Smith, "High-lift aerodynamics", J. Aircraft 12(6), 1975: the trailing edge of a
    forward element sits in the high-velocity flow of the element behind it, so its boundary
    layer leaves at a speed s V above the free stream's and recovers less pressure.  Each
    element is treated as a section in a stream of speed s V (:func:`.coupling.decamber`).

    The induced velocity comes from the inviscid 2-D solution of the root section
    (``n_section`` lumped vortices per element, ground image included): element f's vortices
    induce (U_ef, W_ef) at element e's trailing edge (f > e); per unit of element f's lift
    coefficient that is (U_ef, W_ef) / cl_f, so that in a strip where f carries cl_f the trailing
    edge of e sees u = sum_f U_ef cl_f / cl_f,2D.  Returns ({(e, f): (a, b)}, [s_e inviscid]).
    """
    ops = _Ops(xp.backend(*[v for e in elements for v in (e.x_le, e.z_le, e.chord, e.incidence)]))
    E = len(elements)
    A, b, xb, zb, r_e, _ = _section_system(ops, elements, [n_section] * E, clearance)
    g = ops.solve(A, b)
    masks = [ops.const((r_e == f).astype(float)) for f in range(E)]
    cl2d = [2.0 * ops.sum(masks[f] * g) / elements[f].chord for f in range(E)]
    sources = [(zb, 1.0)] + ([(2.0 * clearance - zb, -1.0)] if clearance is not None else [])
    coef, speeds = {}, []
    for e, el in enumerate(elements):
        xt = el.x_le + el.chord * xp.cos(el.incidence)
        zt = el.z_le - el.chord * xp.sin(el.incidence)
        u_tot = w_tot = 0.0
        for f in range(e + 1, E):
            # a vortex along +y induces (u, w) = Gamma (r_z, -r_x) / (2 pi r^2), r = target - vortex
            u = w = 0.0
            for zs, sgn in sources:
                rx, rz = xt - xb, zt - zs
                r2 = rx * rx + rz * rz
                u = u + sgn * ops.sum(masks[f] * g * rz / r2) / TWO_PI
                w = w - sgn * ops.sum(masks[f] * g * rx / r2) / TWO_PI
            coef[(e, f)] = (u / cl2d[f], w / cl2d[f])
            u_tot, w_tot = u_tot + u, w_tot + w
        speeds.append(xp.sqrt((1.0 + u_tot) ** 2 + w_tot * w_tot))
    return coef, speeds


def dumping_matrices(ops, coef, n_elements: int, ns: int):
    """(Cu, Cw): the (E ns x E ns) matrices of :func:`dumping_coefficients` on the cases (strip by strip)."""
    Cu = Cw = ops.const(np.zeros((n_elements * ns, n_elements * ns)))
    for (e, f), (a, b) in coef.items():
        S = np.zeros((n_elements * ns, n_elements * ns))
        S[e * ns + np.arange(ns), f * ns + np.arange(ns)] = 1.0
        Cu = Cu + ops.const(S) * a
        Cw = Cw + ops.const(S) * b
    return Cu, Cw


class ViscousModel(AeroModel):
    """Multi-element lattice + NeuralFoil sections with stall + installation in the car (``viscous``)."""

    name = "viscous"
    symbolic = True
    parameter_route = True  # the NLP takes the wing's three values; the model is evaluated per solve
    numeric_jacobian = True  # design loops use jacobian() (JAX), not a CasADi graph of the model
    description = ("multi-element lattice coupled to NeuralFoil sections with stall, installed in the car "
                   "(aero/viscous/)")

    def __init__(self, panelling: Panelling = DEFAULT_PANELLING, clearance: float = H_CLEARANCE,
                 installation: inst.Installation = inst.DEFAULT, v_ref: float = V_REF,
                 model_size: str = MODEL_SIZE, dumping: bool = False, endplates: bool = True):
        self.panelling = panelling
        self.endplates = endplates
        self.dumping = dumping
        self.clearance = clearance
        self.installation = installation
        self.v_ref = v_ref
        self.model_size = model_size
        self._jac = None

    # -- the physics ----------------------------------------------------------------
    def free_wing(self, d, flow_angle=0.0, q_ratio=1.0, transform=None):
        """The wing alone in a uniform stream at ``flow_angle`` [rad] (nose-down rotation of the
        flow) and dynamic-pressure ratio ``q_ratio``: (LatticeResult, CDpA, cases).
        ``transform(elements) -> elements`` changes the elements before the lattice (the active
        wing's opened flap, :mod:`winglap.aero.active`); the endplates follow the changed stack."""
        els = wing_elements(d, camber=(CAMBER,) * 3, gurney=False, incidence_offset=-flow_angle)
        if transform is not None:
            els = transform(els)
        plate = wing_endplate(d, els) if self.endplates else None
        plan = wing_planform(d, self.clearance, plate)
        chord = d["chord"]
        chords = [f * chord for f in CHORD_FRACTIONS]
        cos_sw = xp.cos(plan.sweep)
        speed = self.v_ref * xp.sqrt(q_ratio)
        trip = d["boundary_layer_trip_x"]
        kulfans = [element_kulfan(name, d, c) for name, c in zip(SECTIONS, chords)]
        Re = [speed * c * cos_sw / NU_AIR for c in chords]
        # the Gurney sits on the last element's trailing edge: it shifts that section's lift curve
        shift = [0.0 * chord, 0.0 * chord,
                 gurney_shift_deg(d["gurney_mm"], sum(CHORD_FRACTIONS) / CHORD_FRACTIONS[-1])]
        res, cdpa, info = coupled_lattice(els, plan, self.panelling, kulfans, Re, trip, shift, self.model_size,
                                          dumping=self.dumping)
        cdpa = cdpa + gurney_drag(d["gurney_mm"]) * sum(chords) * d["span"]
        if plate is not None:
            info["endplate_CDA"] = endplate_friction_area(plate, speed, NU_AIR)
            cdpa = cdpa + info["endplate_CDA"]
        info.update(chords=chords, Re=Re)
        return res, cdpa, info

    def wing(self, theta) -> WingAero:
        d = self.space.unpack(theta)
        I = self.installation
        res, cdpa, _ = self.free_wing(d, math.radians(I.flow_angle_deg), I.q_ratio)
        L, D = res.CLA, res.CDiA + cdpa
        cla, cda = inst.in_car(L, D, I)
        c_sum = sum(CHORD_FRACTIONS) * d["chord"]
        return WingAero(CLA=cla, CDA=cda, x_CoP=res.x_cp_local / c_sum)

    def casadi_function(self):
        """``wing_aero_viscous(theta[n]) -> [CLA, CDA, x_CoP]`` on CasADi MX: the networks stay
        matrix products (an SX graph of every scalar operation would be millions of nodes)."""
        import casadi as ca

        f = self.__dict__.get("_ca_fun")
        if f is None:
            th = ca.MX.sym("theta", len(self.space))
            w = self.wing(th)
            f = self._ca_fun = ca.Function("wing_aero_viscous", [th], [ca.vertcat(w.CLA, w.CDA, w.x_CoP)],
                                           ["theta"], ["aero"])
        return f

    # -- numeric derivatives ----------------------------------------------------------
    def jacobian(self, theta) -> np.ndarray:
        """``d[CLA, CDA, x_CoP]/d theta`` (3 x n): JAX reverse mode, compiled once per process
        (and kept in JAX's persistent cache, :func:`.jaxfuns.jax_cache_dir`), with the coupling's
        implicit derivative (:func:`.coupling.decamber`): the derivative of the converged coupled
        solution, within the five Newton steps' convergence error (about 1e-9 relative at most,
        docs/wing_model.md) of the derivative of the steps themselves (:meth:`complex_step_jacobian`)."""
        theta = self.space.validate(theta)
        key = theta.tobytes()
        if self._jac is not None and self._jac[0] == key:
            return self._jac[1].copy()
        from winglap.aero.viscous.jaxfuns import value_and_jacobian

        J = np.array(value_and_jacobian(self)(theta)[1])
        if not np.all(np.isfinite(J)):
            raise FloatingPointError(f"viscous: non-finite Jacobian at the design {theta.tolist()}")
        self._jac = (key, J)
        return J.copy()

    def complex_step_jacobian(self, theta) -> np.ndarray:
        """The Jacobian by the complex step on the numpy path, Im f(theta + i h e_j) / h with
        h = 1e-30: exact to round-off (every operation of the model is complex-analytic in the
        design), 15 evaluations; the reference the JAX Jacobian is tested against."""
        theta = self.space.validate(theta)
        J = np.empty((3, len(theta)))
        for j in range(len(theta)):
            t = theta.astype(complex)
            t[j] += 1e-30j
            w = self.wing(t)
            J[:, j] = np.imag(np.array([w.CLA, w.CDA, w.x_CoP], dtype=complex)) / 1e-30
        return J

    def output_curvature(self, theta, weights) -> np.ndarray:
        """``sum_i w_i hess(a_i)(theta)`` (n x n): central differences of the exact (JAX) Jacobian.

        Step 1e-4 of each variable's range: the truncation error is ~1e-8 of the curvature,
        far below what a trust-region model Hessian needs, and it costs 2 n Jacobians with no
        second compilation (JAX's forward-over-forward Hessian takes minutes to compile).
        """
        theta = self.space.validate(theta)
        w = np.asarray(weights, float).reshape(3)
        n = len(theta)
        H = np.empty((n, n))
        span = self.space.high - self.space.low
        for j in range(n):
            h = 1e-4 * span[j]
            tp, tm = theta.copy(), theta.copy()
            tp[j] = min(theta[j] + h, self.space.high[j])
            tm[j] = max(theta[j] - h, self.space.low[j])
            H[:, j] = w @ (self.jacobian(tp) - self.jacobian(tm)) / (tp[j] - tm[j])
        return 0.5 * (H + H.T)

    def summary(self, theta) -> dict:
        """The base summary plus, per element, its load, its stall margin and its maximum lift."""
        a = self.analyse(theta)
        return {"CLA": a["CLA"], "CDA": a["CDA"], "x_CoP": a["x_CoP"], "L_over_D": a["L_over_D"],
                "model": self.name,
                "elements": {"names": ["mainplane", "flap1", "flap2"], "CLA": a["CLA_elements"],
                             "stall_margin_deg": a["stall_margin_deg"], "cl_max": a["cl_max"]}}

    def analyse(self, theta) -> dict[str, Any]:
        """Numeric breakdown of a design: free-air and in-car forces, stall margins, element loads."""
        theta = self.space.validate(theta)
        d = self.space.unpack(theta)
        I = self.installation
        res, cdpa, x = self.free_wing(d, math.radians(I.flow_angle_deg), I.q_ratio)
        c = x["coupled"]
        ns = self.panelling.n_span
        a_n = np.asarray(c.alpha_n_deg).reshape(3, ns)
        a_max = np.array([float(a) - float(s) for (a, _), s in zip(x["stalls"], x["shift_deg"])])
        cla, cda = inst.in_car(float(res.CLA), float(res.CDiA) + float(cdpa), I)
        return {
            "CLA": float(cla), "CDA": float(cda), "L_over_D": float(cla / cda),
            "x_CoP": float(res.x_cp_local / (sum(CHORD_FRACTIONS) * d["chord"])),
            "free_air_CLA": float(res.CLA), "free_air_CDiA": float(res.CDiA), "free_air_CDpA": float(cdpa),
            "CLA_elements": [float(v) for v in res.CLA_elements],
            "cl_strips": np.asarray(c.cl).reshape(3, ns).tolist(),
            "alpha_eff_deg": a_n.tolist(),
            "alpha_max_deg": a_max.tolist(),
            "cl_max": [float(v) for _, v in x["stalls"]],
            "stall_margin_deg": (a_max[:, None] - a_n).min(axis=1).tolist(),
            "Re": [float(r) for r in x["Re"]],
            "min_confidence": float(np.min(np.asarray(c.confidence))),
            "coupling_residual": float(np.max(np.abs(np.asarray(c.residual)))),
        }


def _strip_widths(ops, eta_nodes, half_span, n_elements: int):
    """The width dy [m] of the strip of every case (element-major)."""
    w = np.tile(np.diff(eta_nodes), n_elements)
    return ops.const(w) * half_span
