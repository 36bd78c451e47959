"""The rear wing: design space and aero models (symbolic and external)."""
from .compose import CarAero, compose
from .design import REAR_WING, DesignError, DesignSpace, DesignVariable
from .models import DEFAULT_LAP_MODEL, AeroModel, SeedModel, get_model, model_names, register_model
from .surrogate import WingAero, seed_wing

__all__ = [
    "AeroModel", "CarAero", "DEFAULT_LAP_MODEL", "DesignError", "DesignSpace", "DesignVariable",
    "REAR_WING", "SeedModel", "WingAero", "compose", "get_model", "model_names", "register_model",
    "seed_wing",
]
