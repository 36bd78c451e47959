"""The ``vlm`` aero model: the lattice of the rear wing plus the empirical corrections."""
from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from winglap.aero.base import AeroModel
from winglap.aero.surrogate import WingAero
from winglap.aero.vlm.corrections import endplate_factor, profile_drag_coefficient
from winglap.aero.vlm.layout import Panelling
from winglap.aero.vlm.wing import CHORD_FRACTIONS, DEFAULT_PANELLING, H_CLEARANCE, rear_wing_lattice


class VLMModel(AeroModel):
    """Multi-element vortex-lattice rear wing in ground effect (the ``vlm`` aero model).

    wing(theta) -> WingAero(CLA [m^2, downforce positive], CDA [m^2], x_CoP [-]):

    - CLA = L / q from the lattice (mainplane + two flaps, ground images);
    - CDA = CDiA / endplate_factor + Cdp * S_el: Trefftz-plane induced drag with
      the surrogate's endplate factor, plus the surrogate's empirical profile
      drag coefficient (trailing-edge thickness, Gurney, trip, leading-edge
      radius) on the element planform S_el = (sum of element chords) * span;
    - x_CoP = chordwise centre of pressure, measured streamwise from each strip's
      mainplane leading edge (sweep removed), as a fraction of the sum of the
      element chords (1.75 chord): the meaning of the surrogate's 0.45.

    Works on numpy, JAX and CasADi (SX/MX) vectors of length len(space).
    """

    name = "vlm"
    symbolic = True
    # a fixed-design lap NLP takes the wing values as parameters: the lattice graph (large and
    # slow to build, see docs/vlm.md) stays out of the NLP and is evaluated once per solve on
    # numpy; the simultaneous NLP still inlines the expressions
    parameter_route = True
    description = "multi-element vortex lattice (mainplane + 2 flaps) with ground images (aero/vlm/)"

    def __init__(self, panelling: Panelling = DEFAULT_PANELLING, clearance: float | None = H_CLEARANCE):
        self.panelling = panelling
        self.clearance = clearance
        self._jac_cache: tuple[bytes, np.ndarray] | None = None

    def jacobian(self, theta) -> np.ndarray:
        """``d[CLA, CDA, x_CoP]/d theta`` (3 x n) by the complex step on the numpy lattice.

        ``Im f(theta + i h e_j) / h`` with h = 1e-30 per unit: exact to round-off (no
        subtraction, so no step-size trade-off), because every operation of the
        lattice is complex-analytic on the design (products, quotients, sqrt,
        trigonometry and a dense linear solve; no abs or branches on the design).
        n numpy evaluations (far cheaper than building the CasADi Jacobian; timings
        in docs/vlm.md); agreement with CasADi's AD is tested.  The last design's
        Jacobian is cached.
        """
        theta = self.space.validate(theta)
        key = theta.tobytes()
        if self._jac_cache is not None and self._jac_cache[0] == key:
            return self._jac_cache[1].copy()
        n, h = theta.size, 1e-30
        J = np.empty((3, n))
        for j in range(n):
            t = theta.astype(complex)
            t[j] += 1j * h
            w = self.wing(t)
            J[:, j] = np.imag(np.array([w.CLA, w.CDA, w.x_CoP], dtype=complex)) / h
        if not np.all(np.isfinite(J)):
            raise FloatingPointError(f"vlm: non-finite complex-step Jacobian at the design {theta.tolist()}")
        self._jac_cache = (key, J)
        return J.copy()

    def wing(self, theta) -> WingAero:
        d = self.space.unpack(theta)
        res = rear_wing_lattice(d, self.panelling, self.clearance)
        c_sum = sum(CHORD_FRACTIONS) * d["chord"]
        CLA = res.CLA
        CDA = res.CDiA / endplate_factor(d) + profile_drag_coefficient(d) * c_sum * d["span"]
        x_cop = res.x_cp_local / c_sum
        if isinstance(CLA, ca.SX):  # common-subexpression elimination: fewer operations
            out = ca.cse(ca.vertcat(CLA, CDA, x_cop))
            CLA, CDA, x_cop = out[0], out[1], out[2]
        return WingAero(CLA=CLA, CDA=CDA, x_CoP=x_cop)

    def analyse(self, theta) -> dict[str, Any]:
        """Numeric breakdown of a (validated) design: loads per element, drag split, CoP."""
        theta = self.space.validate(theta)
        d = self.space.unpack(theta)
        res = rear_wing_lattice(d, self.panelling, self.clearance)
        c_sum = sum(CHORD_FRACTIONS) * d["chord"]
        cdpa = float(profile_drag_coefficient(d) * c_sum * d["span"])
        cdia = float(res.CDiA / endplate_factor(d))
        return {
            "CLA": float(res.CLA), "CDA": cdia + cdpa, "CDiA": cdia, "CDpA": cdpa,
            "x_CoP": float(res.x_cp_local / c_sum), "x_cp_m": float(res.x_cp),
            "L_over_D": float(res.CLA) / (cdia + cdpa),
            "CLA_elements": [float(v) for v in res.CLA_elements],
            "S_elements_m2": float(c_sum * d["span"]),
            "clearance_m": self.clearance, "panelling": self.panelling,
        }
