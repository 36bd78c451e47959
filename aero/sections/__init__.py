"""2-D wing-section aerodynamics: NeuralFoil's viscous section model on numpy, CasADi and JAX.

``neuralfoil`` evaluates NeuralFoil's network (CL, CD, CM, transition, confidence
of a Kulfan airfoil at an angle of attack and Reynolds number) from one source
on every backend; ``kulfan`` the Kulfan (CST) shape and the Kulfan parameters
of NACA 4-digit sections.  See docs/sections.md.
"""
from winglap._lazy import exports

_EXPORTS = {
    "SectionCoefficients": ".neuralfoil",
    "section_coefficients": ".neuralfoil",
    "load_network": ".neuralfoil",
    "MODEL_SIZES": ".neuralfoil",
    "DEFAULT_MODEL_SIZE": ".neuralfoil",
    "naca4_kulfan": ".kulfan",
    "fit_kulfan": ".kulfan",
    "kulfan_surfaces": ".kulfan",
    "naca4_surfaces": ".kulfan",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = exports(__name__, _EXPORTS)
