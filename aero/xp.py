"""One source of physics for numpy, CasADi and JAX.

Every model in winglap (wing aero, tyres, chassis) is written once against the
functions of this module.  Each call looks at the types of its arguments and
dispatches to CasADi (SX/MX/DM), to ``jax.numpy`` (JAX arrays and tracers) or
to NumPy (everything else), in the spirit of ``aerosandbox.numpy``.  JAX is
imported lazily, so plain numpy or CasADi use never pays for it.
"""
from __future__ import annotations

import math
from typing import Any

import casadi as ca
import numpy as np

pi = math.pi
_CASADI_TYPES = (ca.SX, ca.MX, ca.DM)


def _is_jax(a: Any) -> bool:
    mod = type(a).__module__
    return mod.startswith("jax") or mod.startswith("jaxlib")


def backend(*args: Any) -> str:
    """'casadi', 'jax' or 'numpy': the namespace the arguments call for."""
    for a in args:
        if isinstance(a, _CASADI_TYPES):
            return "casadi"
    for a in args:
        if _is_jax(a):
            return "jax"
    return "numpy"


def _jnp():
    import jax.numpy as jnp  # lazy: importing jax costs about a second

    return jnp


def _dispatched(np_name: str, ca_name: str | None = None, doc: str = ""):
    """A function of any arity that calls ``ca.<ca_name>``, ``jnp.<np_name>`` or ``np.<np_name>``."""
    ca_name = ca_name or np_name

    def f(*args):
        b = backend(*args)
        if b == "casadi":
            return getattr(ca, ca_name)(*args)
        if b == "jax":
            return getattr(_jnp(), np_name)(*args)
        return getattr(np, np_name)(*args)

    f.__name__ = np_name
    f.__doc__ = doc or f"Backend-dispatched {np_name}."
    return f


sin = _dispatched("sin")
cos = _dispatched("cos")
tan = _dispatched("tan")
exp = _dispatched("exp")
log = _dispatched("log")
sqrt = _dispatched("sqrt")
tanh = _dispatched("tanh")
arctan = _dispatched("arctan", "atan")
abs = _dispatched("abs", "fabs")  # noqa: A001 - deliberate shadowing inside this namespace
arctan2 = _dispatched("arctan2", "atan2")
fmax = _dispatched("maximum", "fmax", "Element-wise maximum (non-smooth at a == b).")
fmin = _dispatched("minimum", "fmin", "Element-wise minimum (non-smooth at a == b).")
where = _dispatched("where", "if_else", "Element-wise selection ``cond ? a : b``.")


def smooth_max0(x, eps):
    """Smooth max(x, 0) = (x + sqrt(x^2 + eps^2)) / 2; error <= eps/2, C-infinity."""
    return 0.5 * (x + sqrt(x * x + eps * eps))


def smooth_min0(x, eps):
    """Smooth min(x, 0) = (x - sqrt(x^2 + eps^2)) / 2."""
    return 0.5 * (x - sqrt(x * x + eps * eps))


def smooth_min(a, b, eps):
    """Smooth min(a, b) = a - smooth_max0(a - b, eps); error <= eps/2."""
    return a - smooth_max0(a - b, eps)


def smooth_clip(x, lo, hi, eps):
    """Smooth clip of x to [lo, hi] (lo < hi), C-infinity, exact far from the bounds."""
    return lo + smooth_max0(x - lo, eps) - smooth_max0(x - hi, eps)


def radians(deg):
    return deg * (pi / 180.0)


def solve(A, b):
    """Solve the linear system A x = b (dense)."""
    be = backend(A, b)
    if be == "casadi":
        return ca.solve(A, b)
    if be == "jax":
        return _jnp().linalg.solve(A, b)
    return np.linalg.solve(A, b)
