"""The rear wing: the design space and the aero models (symbolic and external).

``design`` holds the bounded, named design space (``REAR_WING``); ``base`` the
model interface; ``registry`` the models selectable by name (``get_model``);
``surrogate`` the reference seed equations; ``vlm`` the multi-element vortex
lattice; ``callback`` external solvers; ``composition`` the wing-to-car sum;
``geometry`` the wing surfaces; ``xp`` the numpy/CasADi/JAX dispatch.
"""
from winglap._lazy import exports

_EXPORTS = {
    "CarAero": ".composition",
    "compose": ".composition",
    "REAR_WING": ".design",
    "DesignError": ".design",
    "DesignSpace": ".design",
    "DesignVariable": ".design",
    "AeroModel": ".base",
    "WingOutputModel": ".base",
    "WING_OUTPUTS": ".base",
    "DEFAULT_LAP_MODEL": ".registry",
    "SeedModel": ".registry",
    "get_model": ".registry",
    "model_names": ".registry",
    "register_model": ".registry",
    "WingAero": ".surrogate",
    "seed_wing": ".surrogate",
    "CallCounts": ".callback",
    "ExternalAeroError": ".callback",
    "ExternalAeroModel": ".callback",
    "WingCallback": ".callback",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = exports(__name__, _EXPORTS)
