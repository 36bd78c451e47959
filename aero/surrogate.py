"""The reference wing surrogate ("seed"), written once.

The equations run unchanged on NumPy scalars/arrays, CasADi SX/MX symbols and
JAX arrays (see :mod:`winglap.aero.xp`).  ``seed`` is the verbatim reproduction
target; ``seed-incar`` scales CLA and CDA by the constant factors that make the
baseline wing carry what the car composition assumes (CLA 1.45 m^2, CDA
0.49 m^2), and leaves the L/D-max design unchanged.
"""
from __future__ import annotations

from dataclasses import dataclass

from . import xp

# constants of the reference surrogate
RHO = 1.225  # kg/m^3
A0 = 2.0 * xp.pi  # lift-curve slope [1/rad]
CD0 = 0.012
E_OSWALD = 0.85
H_GROUND = 0.30  # m
K_T = 0.20
K_G = 0.018
K_CF = 0.018  # rad of alpha per rad of flap

# in-car scaling: the baseline wing carries CLA 1.45, CDA 0.49
K_L_INCAR = 1.45 / 0.119438
K_D_INCAR = 0.49 / 0.0077809


@dataclass(frozen=True)
class WingAero:
    """Wing aero coefficients times area: CLA [m^2] (downforce positive), CDA [m^2], x_CoP [-]."""

    CLA: object
    CDA: object
    x_CoP: object

    @property
    def L_over_D(self):
        return self.CLA / self.CDA


def seed_wing(d: dict, k_L: float = 1.0, k_D: float = 1.0) -> WingAero:
    """The reference surrogate on a design ``d`` given as ``{name: value}``.

    Angles in degrees, lengths in metres, gurney and trailing-edge thickness in
    millimetres (the design space's units).  ``k_L`` and ``k_D`` scale CLA and
    CDA (1 for ``seed``).
    """
    chord, span = d["chord"], d["span"]
    sweep = xp.radians(d["sweep_deg"])
    c_safe = xp.fmax(chord, 1e-3)

    alpha_eff = xp.radians(d["wing_AoA_deg"] + 0.5 * d["twist_deg"]) + K_CF * xp.radians(
        d["flap1_deg"] + d["flap2_deg"]
    )
    AR = span / c_safe
    cos_sw = xp.cos(sweep)
    CL = A0 * alpha_eff * cos_sw * AR / (AR + 2.0 * cos_sw)
    CL = CL * (1.0 + 0.22 * xp.exp(-3.0 * H_GROUND / c_safe))  # ground effect
    AR_e = AR * (1.0 + 0.6 * (d["endplate_camber_1"] + d["endplate_camber_2"]))  # endplates
    te, gurney = d["trailing_edge_thickness_mm"], d["gurney_mm"]
    Cdp = CD0 * (1.0 + K_T * (te - 2.0) ** 2 + K_G * (gurney / 10.0) ** 2)
    Cdp = Cdp * (1.0 - 0.10 * (d["boundary_layer_trip_x"] - 0.05)) * (
        1.0 + 0.05 * (d["leading_edge_radius_mult"] - 1.0) ** 2
    )
    CL = CL + 0.04 * gurney / 10.0
    Cdi = CL**2 / (xp.pi * AR_e * E_OSWALD)
    S = chord * span
    x_cop = 0.45 - 0.0025 * (d["flap1_deg"] + d["flap2_deg"]) - 0.001 * d["dihedral_deg"]
    return WingAero(CLA=k_L * CL * S, CDA=k_D * (Cdp + Cdi) * S, x_CoP=x_cop)
