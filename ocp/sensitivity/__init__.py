"""The design gradient dT*/dtheta from the NLP multipliers: the KKT system at the solution,
its factorisation, and the tangential predictor for warm starts.
"""
from winglap._lazy import exports

_EXPORTS = {
    "RegularisationSensitivity": ".gradient",
    "Tangent": ".gradient",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = exports(__name__, _EXPORTS)
