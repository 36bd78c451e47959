"""Aero models behind one interface, selectable by name.

An aero model maps a design vector of its :class:`~aero.design.DesignSpace` to
wing aero (CLA, CDA, x_CoP).  A *symbolic* model evaluates on numpy, CasADi
and JAX inputs alike, so it can sit inside the NLP as expressions; any model
(symbolic or not) provides :meth:`AeroModel.casadi_function`, which is what the
OCP calls on its parameter vector.  Non-symbolic models (external solvers)
return a ``casadi.Callback`` there.
"""
from __future__ import annotations

from typing import Callable

import casadi as ca
import numpy as np

from .compose import CarAero, compose
from .design import REAR_WING, DesignSpace
from .surrogate import K_D_INCAR, K_L_INCAR, WingAero, seed_wing

DEFAULT_LAP_MODEL = "seed-incar"


class AeroModel:
    """Base class: ``name``, ``space``, ``symbolic`` and :meth:`wing`."""

    name: str = "abstract"
    space: DesignSpace = REAR_WING
    symbolic: bool = True
    description: str = ""

    def wing(self, theta) -> WingAero:  # pragma: no cover - interface
        raise NotImplementedError

    def car(self, theta) -> CarAero:
        return compose(self.wing(theta))

    def evaluate(self, theta) -> np.ndarray:
        """Validated numpy evaluation: ``[CLA, CDA, x_CoP]``."""
        theta = self.space.validate(theta)
        w = self.wing(theta)
        return np.array([float(w.CLA), float(w.CDA), float(w.x_CoP)])

    def casadi_function(self) -> ca.Function:
        """``wing_aero(theta[n]) -> [CLA, CDA, x_CoP]`` as a CasADi Function."""
        cached = getattr(self, "_ca_fun", None)
        if cached is not None:
            return cached
        th = ca.SX.sym("theta", len(self.space))
        w = self.wing(th)
        f = ca.Function(
            f"wing_aero_{self.name.replace('-', '_')}",
            [th],
            [ca.vertcat(w.CLA, w.CDA, w.x_CoP)],
            ["theta"],
            ["aero"],
        )
        self._ca_fun = f
        return f

    def summary(self, theta) -> dict:
        cla, cda, xcop = self.evaluate(theta)
        return {"CLA": cla, "CDA": cda, "x_CoP": xcop, "L_over_D": cla / cda, "model": self.name}


class SeedModel(AeroModel):
    """SPEC section 3 surrogate, optionally scaled to in-car magnitudes."""

    symbolic = True

    def __init__(self, name: str, k_L: float = 1.0, k_D: float = 1.0, description: str = ""):
        self.name = name
        self.k_L = k_L
        self.k_D = k_D
        self.description = description

    def wing(self, theta) -> WingAero:
        return seed_wing(self.space.unpack(theta), self.k_L, self.k_D)


_REGISTRY: dict[str, Callable[[], AeroModel]] = {
    "seed": lambda: SeedModel("seed", description="SPEC section 3 surrogate, verbatim"),
    "seed-incar": lambda: SeedModel(
        "seed-incar", K_L_INCAR, K_D_INCAR,
        description="SPEC section 3 surrogate scaled so the baseline wing carries CLA 1.45, CDA 0.49",
    ),
    # multi-element vortex lattice with ground effect (aero/vlm.py), imported on first use
    "vlm": lambda: __import__("aero.vlm", fromlist=["VLMModel"]).VLMModel(),
}
_INSTANCES: dict[str, AeroModel] = {}


def register_model(name: str, factory: Callable[[], AeroModel]) -> None:
    """Make a model selectable by name everywhere (``--aero NAME``)."""
    _REGISTRY[name] = factory
    _INSTANCES.pop(name, None)


def model_names() -> list[str]:
    return list(_REGISTRY)


def get_model(name: str | AeroModel = DEFAULT_LAP_MODEL) -> AeroModel:
    """A model instance by name (or the instance itself).

    ``external:module:function[:jacobian_function]`` wraps a Python function
    as an :class:`aero.callback.ExternalAeroModel` (finite-difference Jacobian
    unless a Jacobian function is named).
    """
    if isinstance(name, AeroModel):
        return name
    if isinstance(name, str) and name.startswith("external:"):
        if name not in _INSTANCES:
            from .callback import model_from_spec

            _INSTANCES[name] = model_from_spec(name)
        return _INSTANCES[name]
    if name not in _REGISTRY:
        raise ValueError(f"unknown aero model {name!r}; available: {', '.join(_REGISTRY)}, "
                         "or external:module:function[:jacobian_function]")
    if name not in _INSTANCES:
        _INSTANCES[name] = _REGISTRY[name]()
    return _INSTANCES[name]
