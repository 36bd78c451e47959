"""The rear wing: design space and aero models (symbolic and external)."""
from .compose import CarAero, compose
from .design import REAR_WING, DesignError, DesignSpace, DesignVariable
from .models import DEFAULT_LAP_MODEL, AeroModel, SeedModel, get_model, model_names, register_model
from .surrogate import WingAero, seed_wing
from .callback import CallCounts, ExternalAeroError, ExternalAeroModel, WingCallback, WingOutputModel

__all__ = [
    "AeroModel", "CallCounts", "CarAero", "ExternalAeroError", "ExternalAeroModel", "WingCallback",
    "WingOutputModel", "DEFAULT_LAP_MODEL", "DesignError", "DesignSpace", "DesignVariable",
    "REAR_WING", "SeedModel", "WingAero", "compose", "get_model", "model_names", "register_model",
    "seed_wing",
]
