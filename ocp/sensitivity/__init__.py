"""The design gradient dT*/dtheta from the NLP multipliers (``gradient``): the KKT system at the
solution and its factorisation (``kkt``), and the tangential predictor for warm starts
(``tangent``).
"""
from winglap._lazy import exports

_EXPORTS = {
    "RegularisationSensitivity": ".gradient",
    "Tangent": ".tangent",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = exports(__name__, _EXPORTS)
