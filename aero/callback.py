"""External wing-aero solvers as aero models: a counted, cached adapter and its ``casadi.Callback``.

:class:`ExternalAeroModel` wraps any Python/NumPy function
``theta (n,) -> (CLA, CDA, x_CoP)`` of the wing (a CFD run, a panel code, a
fitted map) as an :class:`~winglap.aero.base.AeroModel`, so it can be handed to
``LapOCP(track, ds, model=...)`` and every study like the symbolic models.
Its 3 x n Jacobian is either supplied by the user (``jacobian=callable``) or
taken by central finite differences in normalised design coordinates
(``jacobian="fd"``, step ``fd_step``; second-order one-sided differences at
a bound, so the wrapped solver is never asked for a design outside the box).
The wing values are composed into car aero by :func:`winglap.aero.composition.compose`,
exactly like the symbolic models.

How the lap OCP uses it (the *parameter route*)
-----------------------------------------------
The wing aero depends on the design only, not on the trajectory.  So the
fixed-design lap NLP does not call the wrapped solver inside its graph: it is
transcribed with :meth:`AeroModel.parameter_model` -- the wing values
``a = (CLA, CDA, x_CoP)`` themselves are the NLP parameters -- and
``LapOCP.solve(theta)`` calls the wrapped function **once** on the numeric
design, solves the NLP at ``p = a(theta)`` and returns the design gradient by
the chain rule ``dT/dtheta = J(theta)' dT/da`` through the 3 x n Jacobian (one
Jacobian per solve).  The NLP, its hand-built derivatives and its exact
Hessian are then those of the symbolic models (the Hessian in the trajectory
never involves the wing), and no second derivative of the wrapped solver is
needed.  What is *not* available is ``d2T/dtheta2`` (it would need the wing's
second derivatives): ``LapOCP.design_hessian`` refuses an external model, and
the simultaneous (free-design) NLP is refused too.  The lap-time Hessian in
the wing values, ``d2T/da2``, is exact (``LapOCP.output_hessian``); the
trust-region scheme of :mod:`winglap.studies.external_trust_region` builds on it.

Where the ``casadi.Callback`` is used
-------------------------------------
:meth:`ExternalAeroModel.casadi_function` (and :meth:`~ExternalAeroModel.wing`
on an MX symbol) returns :class:`WingCallback`, a ``casadi.Callback`` with
``get_jacobian`` (a second callback that returns the 3 x n Jacobian of the
wrapped solver), for any CasADi **MX** graph that needs the wing in the design
with first derivatives, e.g. :func:`winglap.studies.optimise.ld_max` with an external
model.  The Jacobian callback has no derivatives of its own: a graph that
asks for second derivatives of the wing (an exact Hessian in theta) fails with
CasADi's "Derivatives cannot be calculated for jac_..." error.  SX graphs
cannot hold a callback (refused with a clear error); JAX cannot call it.

Calls to the wrapped solver are counted (:class:`CallCounts`: value calls,
finite-difference calls, Jacobian calls, and the seconds spent in each) and
cached per design, so repeated requests for one design (the initial guess,
the result, the history) cost one call.
"""
from __future__ import annotations

import importlib
import os
import re
import sys
import time
from collections import OrderedDict
from dataclasses import dataclass, fields
from typing import Callable, Mapping

import casadi as ca
import numpy as np

from .base import WING_OUTPUT_NAMES as OUTPUT_NAMES
from .base import AeroModel
from .design import REAR_WING, DesignSpace
from .surrogate import WingAero


class ExternalAeroError(ValueError):
    """The wrapped solver returned something unusable (wrong shape, NaN/inf) or failed."""


@dataclass
class CallCounts:
    """Calls to the wrapped solver (cache hits are not calls)."""

    value: int = 0  # calls of the wing function at requested designs
    fd: int = 0  # calls of the wing function made for finite-difference Jacobians
    jacobian: int = 0  # calls of the user's Jacobian function
    cache_hits: int = 0  # requests answered from the cache
    value_s: float = 0.0  # seconds spent in the wing function (value + fd calls)
    jacobian_s: float = 0.0  # seconds spent in the user's Jacobian function

    @property
    def function_calls(self) -> int:
        """Calls of the wrapped wing function (value + finite-difference)."""
        return self.value + self.fd

    @property
    def total(self) -> int:
        """All calls of the wrapped solver, a Jacobian call counted as one call."""
        return self.value + self.fd + self.jacobian

    def as_dict(self) -> dict:
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        d.update(function_calls=self.function_calls, total=self.total)
        return d

    def copy(self) -> "CallCounts":
        return CallCounts(**{f.name: getattr(self, f.name) for f in fields(self)})

    def __sub__(self, other: "CallCounts") -> "CallCounts":
        return CallCounts(**{f.name: getattr(self, f.name) - getattr(other, f.name) for f in fields(self)})


def _design_text(space: DesignSpace, theta: np.ndarray) -> str:
    return ", ".join(f"{n}={x:.6g}" for n, x in zip(space.names, theta))


class ExternalAeroModel(AeroModel):
    """An aero model around a wrapped wing solver ``function(theta) -> (CLA, CDA, x_CoP)``.

    Parameters
    ----------
    function:
        called with the validated physical design (a float array of the
        space's length, a fresh copy) and returning CLA [m^2], CDA [m^2] and
        x_CoP [-] as a length-3 sequence, a mapping with those keys, or a
        :class:`~winglap.aero.surrogate.WingAero`.
    jacobian:
        ``"fd"`` (central finite differences in normalised coordinates) or a
        callable ``theta -> (3, n)`` array of ``d(CLA, CDA, x_CoP)/d theta`` in
        physical units (rows outputs, columns design variables).
    fd_step:
        finite-difference step in normalised coordinates (fraction of each
        variable's range).  The default 1e-4 suits a smooth solver computed to
        near round-off (truncation error ~1e-8 relative); a solver with
        iteration noise of relative size ``eps`` needs a step well above
        ``sqrt(eps)``-ish -- choose it for your solver.
    name, space, description:
        registry name, the design space (default the 15-D rear wing), a line
        of text for results.
    cache_size:
        designs whose values (and Jacobians) are kept.

    See the module docstring for how the OCP uses it (the parameter route).
    """

    symbolic = False
    parameter_route = True  # always: a Python function cannot sit in the NLP graph as expressions

    def __init__(self, function: Callable, jacobian: str | Callable = "fd", *, fd_step: float = 1e-4,
                 name: str = "external", space: DesignSpace = REAR_WING, description: str = "",
                 cache_size: int = 1024):
        if not callable(function):
            raise TypeError(f"external aero model {name!r}: the wing function must be callable, got {function!r}")
        if not (jacobian == "fd" or callable(jacobian)):
            raise ValueError(f"external aero model {name!r}: jacobian must be 'fd' or a callable "
                             f"theta -> (3, {len(space)}) array, got {jacobian!r}")
        if not (0.0 < float(fd_step) <= 0.25):
            raise ValueError(f"external aero model {name!r}: fd_step must be in (0, 0.25] "
                             f"(normalised coordinates), got {fd_step!r}")
        self.function = function
        self.jacobian_mode = "fd" if jacobian == "fd" else "user"
        self._jac_fun = None if jacobian == "fd" else jacobian
        self.fd_step = float(fd_step)
        self.name = name
        self.space = space
        self.description = description or (
            f"external wing solver {getattr(function, '__name__', repr(function))}, "
            f"Jacobian {'by central differences (step %g normalised)' % self.fd_step if jacobian == 'fd' else 'supplied'}")
        self.cache_size = int(cache_size)
        self.calls = CallCounts()
        self._values: OrderedDict[bytes, np.ndarray] = OrderedDict()
        self._jacobians: OrderedDict[bytes, np.ndarray] = OrderedDict()
        self._callback = None
        self._param_model = None

    # -- counting -----------------------------------------------------------
    def reset_calls(self) -> None:
        self.calls = CallCounts()

    def clear_cache(self) -> None:
        self._values.clear()
        self._jacobians.clear()

    # -- the wrapped solver ---------------------------------------------------
    def _remember(self, store: OrderedDict, key: bytes, val: np.ndarray) -> None:
        store[key] = val
        if len(store) > self.cache_size:
            store.popitem(last=False)

    def _timed(self, fun: Callable, theta: np.ndarray, what: str, time_field: str, count_field: str):
        """``fun(copy of theta)``, timed into and counted in ``self.calls``; a failure names the design
        (``what`` continues the message after the model's name)."""
        t0 = time.perf_counter()
        try:
            return fun(theta.copy())
        except Exception as exc:
            raise ExternalAeroError(f"external aero model {self.name!r}{what} at the design "
                                    f"{_design_text(self.space, theta)}: {type(exc).__name__}: {exc}") from exc
        finally:
            setattr(self.calls, time_field, getattr(self.calls, time_field) + time.perf_counter() - t0)
            setattr(self.calls, count_field, getattr(self.calls, count_field) + 1)

    def _call(self, theta: np.ndarray, kind: str) -> np.ndarray:
        key = theta.tobytes()
        hit = self._values.get(key)
        if hit is not None:
            self.calls.cache_hits += 1
            self._values.move_to_end(key)
            return hit.copy()
        out = self._timed(self.function, theta, " failed", "value_s", kind)
        v = self._as_outputs(out, theta)
        self._remember(self._values, key, v)
        return v.copy()

    def _as_outputs(self, out, theta) -> np.ndarray:
        if isinstance(out, WingAero):
            out = (out.CLA, out.CDA, out.x_CoP)
        elif isinstance(out, Mapping):
            missing = [k for k in OUTPUT_NAMES if k not in out]
            if missing:
                raise ExternalAeroError(f"external aero model {self.name!r} returned a mapping without "
                                        f"{', '.join(missing)} at the design {_design_text(self.space, theta)}")
            out = tuple(out[k] for k in OUTPUT_NAMES)
        try:
            v = np.asarray(out, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ExternalAeroError(f"external aero model {self.name!r} returned a non-numeric value "
                                    f"({exc}) at the design {_design_text(self.space, theta)}") from None
        if v.shape not in ((3,), (3, 1), (1, 3)):
            raise ExternalAeroError(
                f"external aero model {self.name!r} returned shape {v.shape}, expected 3 values "
                f"(CLA, CDA, x_CoP), at the design {_design_text(self.space, theta)}")
        v = v.reshape(3)
        bad = [f"{k}={x}" for k, x in zip(OUTPUT_NAMES, v) if not np.isfinite(x)]
        if bad:
            raise ExternalAeroError(f"external aero model {self.name!r} returned non-finite {', '.join(bad)} "
                                    f"at the design {_design_text(self.space, theta)}")
        return v

    def outputs(self, theta) -> np.ndarray:
        """``[CLA, CDA, x_CoP]`` at a design (validated; one counted call unless cached)."""
        return self._call(self.space.validate(theta), "value")

    def jacobian(self, theta) -> np.ndarray:
        """``d[CLA, CDA, x_CoP]/d theta`` (3 x n, physical units) at a design.

        One call of the user's Jacobian, or 2n finite-difference calls of the
        wing function (counted as ``fd``); cached per design.
        """
        theta = self.space.validate(theta)
        key = theta.tobytes()
        hit = self._jacobians.get(key)
        if hit is not None:
            self.calls.cache_hits += 1
            return hit.copy()
        J = self._fd_jacobian(theta) if self.jacobian_mode == "fd" else self._user_jacobian(theta)
        self._remember(self._jacobians, key, J)
        return J.copy()

    def jacobian_normalised(self, theta) -> np.ndarray:
        """The Jacobian per unit of normalised design (3 x n): ``J * (high - low)``."""
        return self.jacobian(theta) * (self.space.high - self.space.low)[None, :]

    def _user_jacobian(self, theta: np.ndarray) -> np.ndarray:
        n = len(self.space)
        out = self._timed(self._jac_fun, theta, ": the Jacobian function failed", "jacobian_s", "jacobian")
        try:
            J = np.asarray(out, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ExternalAeroError(f"external aero model {self.name!r}: the Jacobian is not numeric ({exc}) "
                                    f"at the design {_design_text(self.space, theta)}") from None
        if J.shape != (3, n):
            raise ExternalAeroError(
                f"external aero model {self.name!r}: the Jacobian has shape {J.shape}, expected (3, {n}) "
                f"(rows CLA, CDA, x_CoP; columns {', '.join(self.space.names)}) at the design "
                f"{_design_text(self.space, theta)}")
        if not np.all(np.isfinite(J)):
            i, j = np.argwhere(~np.isfinite(J))[0]
            raise ExternalAeroError(
                f"external aero model {self.name!r}: the Jacobian entry d{OUTPUT_NAMES[i]}/d{self.space.names[j]} "
                f"= {J[i, j]} is not finite at the design {_design_text(self.space, theta)}")
        return J

    def _fd_jacobian(self, theta: np.ndarray) -> np.ndarray:
        """Central differences in normalised coordinates; second-order one-sided at a bound."""
        sp = self.space
        z = sp.normalise(theta)
        h = self.fd_step
        n = len(sp)
        J = np.empty((3, n))
        f0 = None

        def at(zz):
            return self._call(sp.validate(sp.denormalise(zz)), "fd")

        for j in range(n):
            e = np.zeros(n)
            e[j] = h
            if z[j] - h >= 0.0 and z[j] + h <= 1.0:
                J[:, j] = (at(z + e) - at(z - e)) / (2 * h)
            else:
                if f0 is None:
                    f0 = self._call(theta, "fd")
                s = 1.0 if z[j] + 2 * h <= 1.0 else -1.0  # forward at the lower bound, backward at the upper
                J[:, j] = s * (-3.0 * f0 + 4.0 * at(z + s * e) - at(z + 2 * s * e)) / (2 * h)
        return J / (sp.high - sp.low)[None, :]

    # -- the AeroModel interface ----------------------------------------------
    def wing(self, theta) -> WingAero:
        """Numeric designs: one (cached) call; CasADi MX: the :class:`WingCallback` in the graph."""
        if isinstance(theta, (ca.SX,)):
            raise TypeError(f"external aero model {self.name!r} cannot be evaluated on a CasADi SX symbol "
                            "(a callback needs MX graphs); use ca.MX.sym")
        if isinstance(theta, ca.MX):
            v = self.casadi_function()(theta)
            return WingAero(CLA=v[0], CDA=v[1], x_CoP=v[2])
        mod = type(theta).__module__
        if mod.startswith("jax") or mod.startswith("jaxlib"):
            raise TypeError(f"external aero model {self.name!r} runs on NumPy only, not on JAX arrays")
        v = self.outputs(np.asarray(theta, dtype=float))
        return WingAero(CLA=float(v[0]), CDA=float(v[1]), x_CoP=float(v[2]))

    def evaluate(self, theta) -> np.ndarray:
        return self.outputs(theta)

    def casadi_function(self) -> ca.Function:
        """The wrapped solver as a ``casadi.Callback`` ``theta[n] -> aero[3]`` with a Jacobian."""
        if self._callback is None:
            self._callback = WingCallback(self)
        return self._callback


class WingCallback(ca.Callback):
    """``casadi.Callback`` around an :class:`ExternalAeroModel`: ``theta -> [CLA, CDA, x_CoP]``.

    ``get_jacobian`` returns :class:`_WingJacobianCallback`, which calls the
    model's Jacobian (user-supplied or finite differences; counted and cached).
    First derivatives only (see the module docstring).
    """

    def __init__(self, model: ExternalAeroModel, opts: dict | None = None):
        ca.Callback.__init__(self)
        self.model = model
        self._jac = None
        self.construct("wing_aero_" + re.sub(r"[\W_]+", "_", model.name).strip("_"), opts or {})

    def get_n_in(self):
        return 1

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return "theta"

    def get_name_out(self, i):
        return "aero"

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(len(self.model.space), 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(3, 1)

    def eval(self, arg):
        return [ca.DM(self.model.outputs(np.array(arg[0], dtype=float).ravel()))]

    def has_jacobian(self):
        return True

    def get_jacobian(self, name, inames, onames, opts):
        self._jac = _WingJacobianCallback(self.model, name, opts)
        return self._jac


class _WingJacobianCallback(ca.Callback):
    """``(theta, aero) -> d aero / d theta`` (3 x n) for :class:`WingCallback`; no derivatives of its own."""

    def __init__(self, model: ExternalAeroModel, name: str, opts: dict):
        ca.Callback.__init__(self)
        self.model = model
        self.construct(name, opts)

    def get_n_in(self):
        return 2

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(len(self.model.space), 1) if i == 0 else ca.Sparsity.dense(3, 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(3, len(self.model.space))

    def eval(self, arg):
        return [ca.DM(self.model.jacobian(np.array(arg[0], dtype=float).ravel()))]


def model_from_spec(spec: str) -> ExternalAeroModel:
    """``external:module:function[:jacobian_function]`` -> an :class:`ExternalAeroModel`.

    ``module`` is imported (it must be importable: installed, or on
    ``PYTHONPATH`` / the current directory); ``function`` is the wing function;
    the optional ``jacobian_function`` its Jacobian (default: central finite
    differences).  ``module:name`` may also name an :class:`ExternalAeroModel`
    instance, used as it is.
    """
    parts = spec.split(":")
    if parts[0] != "external" or len(parts) not in (3, 4) or not all(parts[1:]):
        raise ValueError(f"aero model {spec!r}: expected external:module:function[:jacobian_function]")
    mod_name = parts[1]
    if os.getcwd() not in sys.path and "" not in sys.path:
        sys.path.insert(0, os.getcwd())
    try:
        mod = importlib.import_module(mod_name)
    except ImportError as exc:
        raise ValueError(f"aero model {spec!r}: cannot import module {mod_name!r} ({exc})") from None

    def attr(name):
        try:
            return getattr(mod, name)
        except AttributeError:
            raise ValueError(f"aero model {spec!r}: module {mod_name!r} has no attribute {name!r}") from None

    def function(name, what):
        obj = attr(name)
        if not callable(obj):
            raise ValueError(f"aero model {spec!r}: {mod_name}.{name} is not callable (a {type(obj).__name__}, "
                             f"{obj!r:.60}); name {what}")
        return obj

    obj = attr(parts[2])
    if isinstance(obj, ExternalAeroModel):
        if len(parts) == 4:
            raise ValueError(f"aero model {spec!r}: {parts[2]!r} is already an ExternalAeroModel; "
                             "give its Jacobian when constructing it")
        return obj
    obj = function(parts[2], "a function theta -> (CLA, CDA, x_CoP) or an ExternalAeroModel")
    jac = function(parts[3], "a function theta -> (3, n) Jacobian") if len(parts) == 4 else "fd"
    return ExternalAeroModel(obj, jac, name=spec)
