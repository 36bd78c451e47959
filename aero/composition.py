"""Wing-to-car composition: the rest of the car's aero plus the rear wing (additive)."""
from __future__ import annotations

from dataclasses import dataclass

from .surrogate import WingAero

CLA_REST = 3.5 - 1.45  # m^2, the car without its rear wing
CDA_REST = 1.1 - 0.49  # m^2
BETA_REST = 0.45  # front aero-balance share of the rest of the car
K_BETA_COP = 0.20  # change of front share per unit of wing x_CoP


@dataclass(frozen=True)
class CarAero:
    """Whole-car aero: CLA [m^2], CDA [m^2], beta_f front share of downforce [-]."""

    CLA: object
    CDA: object
    beta_f: object


def compose(wing: WingAero, cla_rest: float = CLA_REST, cda_rest: float = CDA_REST,
            beta_rest: float = BETA_REST) -> CarAero:
    """Add the wing to the rest of the car; the wing's CoP moves the aero balance."""
    return CarAero(
        CLA=cla_rest + wing.CLA,
        CDA=cda_rest + wing.CDA,
        beta_f=beta_rest + K_BETA_COP * (wing.x_CoP - 0.45),
    )
