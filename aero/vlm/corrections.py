"""Empirical corrections the lattice cannot give, taken from the reference surrogate:
profile drag and the endplate effect on induced drag."""
from __future__ import annotations

from typing import Mapping, Any

from winglap.aero.surrogate import CD0, K_G, K_T


def profile_drag_coefficient(d: Mapping[str, Any]):
    """The reference surrogate's empirical profile-drag coefficient [-].

    Cd0 (1 + k_t (te - 2)^2 + k_g (gurney / 10)^2) (1 - 0.1 (trip - 0.05)) (1 + 0.05 (le - 1)^2).
    """
    te, gurney = d["trailing_edge_thickness_mm"], d["gurney_mm"]
    cdp = CD0 * (1.0 + K_T * (te - 2.0) ** 2 + K_G * (gurney / 10.0) ** 2)
    return cdp * (1.0 - 0.10 * (d["boundary_layer_trip_x"] - 0.05)) * (
        1.0 + 0.05 * (d["leading_edge_radius_mult"] - 1.0) ** 2)


def endplate_factor(d: Mapping[str, Any]):
    """The surrogate's endplate effect on induced drag, 1 + 0.6 (camber_1 + camber_2) [-]."""
    return 1.0 + 0.6 * (d["endplate_camber_1"] + d["endplate_camber_2"])
