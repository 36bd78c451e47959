"""The movable top flap (DRS, straight-line mode): the open wing of a design.

One design gives two aero states of the rear wing:

* **closed**: the design of :data:`~winglap.aero.design.REAR_WING` as the aero model gives it;
* **open**: the same geometry with the top flap (``flap2``) rotated nose-down by the opening
  angle :data:`OPENING` (``flap2_open_deg``, the 16th design variable of :func:`active_space`)
  about its trailing edge.

The pivot.  The opening rotates flap2 about its trailing edge, so its leading edge drops away
from flap1 towards the pressure side and the slot between them opens: the slot gap is what
the regulations limit.  This is an assumption of this module (a DRS flap hinged near its
trailing edge); a hinge elsewhere adds a translation of the flap that the design space has
no variable for.  The lattice models (``vlm``, ``viscous``) are given the rotated element
itself (:func:`open_elements`); the reference surrogate (``seed``, ``seed-incar``) has no
geometry, only ``flap2_deg``, so its open state is ``flap2_deg - flap2_open_deg``.

The bound.  The FIA's limit on the open flap is the distance between the adjacent sections:
10-15 mm closed, at most 50 mm open from 2011 to 2013, 65 mm from 2014 to 2018, 85 mm from
2019 (:data:`GAP_LIMITS_MM`; sources and what could not be verified: docs/active_aero.md).
:func:`flap_gap_mm` measures that distance on this wing as the shortest distance between the
camber lines of flap1 and of the rotated flap2 (the lattice's thin cambered elements,
:mod:`winglap.aero.vlm.wing`); closed, it is 11.1 mm at the baseline, inside the closed range.
The gap grows with flap2's chord (0.30 mainplane chords, ``CHORD_FRACTIONS``) and its
deflection, so the upper bound of ``flap2_open_deg`` is the opening at which the gap reaches
the limit on the box's largest chord and deflection (:func:`regulation_opening_deg`: 43.8 deg
for 85 mm); every design of the box is then inside the limit (tested on a grid of the box).

What an open state means per model (numbers in docs/active_aero.md), checked by
:meth:`ActiveWing.open_state`, which refuses a state outside the model's validity with
:class:`OpenStateError` rather than return a number:

* ``seed``/``seed-incar``: the surrogate's flap term is a fit on its box; an open
  ``flap2_deg`` below the box's 4 deg is an extrapolation, refused;
* ``vlm``: potential flow without separation; refused once the open flap2 carries upforce
  (it is then past the flat position, where a real flap's flow separates);
* ``viscous``: refused as ``vlm``, and where the viscous coupling has not converged or
  NeuralFoil's confidence on any strip falls below :data:`MIN_CONFIDENCE`;
* every other model (external solvers, ``fixed:``, ``table:``) has no flap2 to open: refused
  (:class:`ActiveAeroError`).
"""
from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from . import xp
from .base import AeroModel
from .design import REAR_WING, DesignSpace, DesignVariable
from .registry import SeedModel, get_model

#: The name of the opening angle in the design space.
OPENING_NAME = "flap2_open_deg"

#: The FIA's largest distance between the adjacent rear-wing sections with the flap open [mm],
#: by the regulations' years (secondary sources, see docs/active_aero.md).
GAP_LIMITS_MM = {"2011-2013": 50.0, "2014-2018": 65.0, "2019-": 85.0}
#: The limit of the current regulations [mm].
DEFAULT_GAP_MM = GAP_LIMITS_MM["2019-"]

#: The default opening [deg]: inside what every model allows at the baseline design (the
#: surrogate at most 8 deg there: its flap2_deg box starts at 4 deg, the baseline has 12), with
#: room for finite differences on either side.
BASE_OPENING_DEG = 6.0

#: The viscous open state is refused where NeuralFoil's confidence on a strip is below this:
#: this module's threshold (the network is less sure of its answer than not), not NeuralFoil's.
MIN_CONFIDENCE = 0.5
#: ... or where the viscous coupling's residual (section lift against lattice lift) is above this.
MAX_COUPLING_RESIDUAL = 1e-6

_I_CHORD = REAR_WING.index("chord")
_I_FLAP2 = REAR_WING.index("flap2_deg")
N_WING = len(REAR_WING)


class ActiveAeroError(ValueError):
    """An aero model that cannot give an open wing (no flap2, or an unknown kind of model)."""


class OpenStateError(ValueError):
    """An open state outside the aero model's validity (says the model, the design and why)."""


# -- the geometry of the opening ------------------------------------------------------------------
def open_elements(elements: list, opening_rad: Any) -> list:
    """The wing's elements with the last one (flap2) rotated nose-down by ``opening_rad`` about
    its trailing edge (numpy, CasADi or JAX scalars)."""
    from winglap.aero.vlm.layout import Element

    e = elements[-1]
    xte = e.x_le + e.chord * xp.cos(e.incidence)
    zte = e.z_le - e.chord * xp.sin(e.incidence)
    inc = e.incidence - opening_rad
    flap = Element(xte - e.chord * xp.cos(inc), zte + e.chord * xp.sin(inc), e.chord, inc, e.camber,
                   e.extra_incidence)
    return list(elements[:-1]) + [flap]


def _camber_line(e, n: int) -> np.ndarray:
    """(n, 2) points of an element's parabolic camber line (x aft, z towards the lift)."""
    t = np.linspace(0.0, 1.0, n)
    zc = 4.0 * float(e.camber) * t * (1.0 - t) * float(e.chord)
    ci, si = math.cos(float(e.incidence)), math.sin(float(e.incidence))
    return np.column_stack([float(e.x_le) + t * float(e.chord) * ci + zc * si,
                            float(e.z_le) - t * float(e.chord) * si + zc * ci])


def flap_gap_mm(design: Mapping[str, float] | np.ndarray, opening_deg: float, n: int = 400) -> float:
    """The slot gap [mm] between flap1 and flap2 opened by ``opening_deg``: the shortest distance
    between their camber lines (``n`` points each) on the lattice geometry of the design (a
    ``{name: value}`` mapping or a 15/16-vector of the design space; only ``chord`` and the
    flap angles matter)."""
    from winglap.aero.vlm.wing import wing_elements

    d = design if isinstance(design, Mapping) else REAR_WING.unpack(np.asarray(design, float)[:N_WING])
    els = open_elements(wing_elements(d), math.radians(opening_deg))
    a, b = _camber_line(els[1], n), _camber_line(els[2], n)
    return 1000.0 * float(np.sqrt(((a[:, None, :] - b[None, :, :]) ** 2).sum(-1)).min())


def opening_for_gap(design, gap_mm: float) -> float:
    """The opening [deg] at which the gap of ``design`` reaches ``gap_mm``; ``inf`` where a
    rotation of up to 90 deg does not reach it (the flap's chord is too short)."""
    from scipy.optimize import brentq

    g0 = flap_gap_mm(design, 0.0)
    if gap_mm <= g0:
        raise ValueError(f"gap limit {gap_mm} mm is not above the closed gap {g0:.2f} mm of this design")
    if flap_gap_mm(design, 90.0) < gap_mm:
        return math.inf
    return float(brentq(lambda a: flap_gap_mm(design, a) - gap_mm, 0.0, 90.0, xtol=1e-6))


def regulation_opening_deg(gap_mm: float = DEFAULT_GAP_MM, space: DesignSpace = REAR_WING) -> float:
    """The largest opening [deg] that keeps every design of ``space`` within the gap limit: the
    opening at the box's largest chord and largest flap2 deflection (the gap grows with both and
    does not depend on the other variables; tested on a grid of the box)."""
    d = space.unpack(space.baseline)
    d = dict(d, chord=space.high[_I_CHORD], flap2_deg=space.high[_I_FLAP2])
    return opening_for_gap(d, gap_mm)


def opening_variable(gap_mm: float = DEFAULT_GAP_MM) -> DesignVariable:
    """The opening angle as a design variable, bounded by the gap limit ``gap_mm`` [mm]."""
    hi = regulation_opening_deg(gap_mm)
    if not math.isfinite(hi):
        raise ValueError(f"no opening of flap2 reaches a gap of {gap_mm} mm on this wing")
    hi = math.floor(hi * 10.0) / 10.0  # to 0.1 deg, rounded down: inside the limit
    return DesignVariable(OPENING_NAME, "deg", 0.0, min(BASE_OPENING_DEG, hi), hi,
                          f"opening of the top flap (rotation nose-down about its trailing edge); "
                          f"the bound keeps the slot gap within {gap_mm:g} mm over the whole box")


def active_space(gap_mm: float = DEFAULT_GAP_MM) -> DesignSpace:
    """The rear wing's 15 variables and the opening angle (16)."""
    return REAR_WING.extend([opening_variable(gap_mm)])


# -- the two states ---------------------------------------------------------------------------------
def _kind(model: AeroModel) -> str:
    from winglap.aero.viscous.model import ViscousModel
    from winglap.aero.vlm.model import VLMModel

    if isinstance(model, SeedModel):
        return "surrogate"
    if isinstance(model, ViscousModel):
        return "viscous"
    if isinstance(model, VLMModel):
        return "vlm"
    raise ActiveAeroError(
        f"aero model {model.name!r} cannot give an open wing: it has no flap2 geometry to rotate "
        f"(the movable flap needs seed, seed-incar, vlm or viscous)")


class ActiveWing:
    """The closed and open rear wing of a design of :func:`active_space` (16 variables).

    ``outputs(theta)`` is ``[CLA, CDA, x_CoP]`` closed then open (6 values); ``jacobian(theta)`` their
    6 x 16 derivative.  ``model``: a name or an :class:`~winglap.aero.base.AeroModel` of a kind that
    has a flap2 (see the module docstring); ``gap_mm``: the regulations' gap limit.
    """

    def __init__(self, model: str | AeroModel = "seed-incar", gap_mm: float = DEFAULT_GAP_MM):
        self.model = get_model(model)
        if not getattr(self.model, "has_wing", True):
            raise ActiveAeroError(f"aero model {self.model.name!r} has no wing: no flap to open")
        self.kind = _kind(self.model)
        if self.model.space.names != REAR_WING.names:
            raise ActiveAeroError(f"aero model {self.model.name!r} has another design space than the rear "
                                  f"wing's 15 variables")
        self.gap_mm = float(gap_mm)
        self.space = active_space(gap_mm)
        self.name = f"{self.model.name}+flap"
        self._jac: tuple[bytes, np.ndarray] | None = None

    # -- values ---------------------------------------------------------------------------------
    def split(self, theta) -> tuple[np.ndarray, float]:
        """(the validated 15-vector of the wing, the opening [deg])."""
        theta = self.space.validate(theta)
        return theta[:N_WING], float(theta[N_WING])

    def closed(self, theta) -> np.ndarray:
        return self.model.evaluate(self.split(theta)[0])

    def open_state(self, theta) -> np.ndarray:
        """``[CLA, CDA, x_CoP]`` of the open wing (OpenStateError outside the model's validity)."""
        w, opening = self.split(theta)
        values, info = self._open(w.astype(float), opening)
        self._check(w, opening, info)
        return np.array([float(v) for v in values])

    def outputs(self, theta) -> np.ndarray:
        """Closed then open ``[CLA, CDA, x_CoP]``: the 6 wing values of the active lap NLP."""
        return np.concatenate([self.closed(theta), self.open_state(theta)])

    def jacobian(self, theta) -> np.ndarray:
        """``d outputs / d theta`` (6 x 16): the closed rows from the model's own Jacobian (no
        dependence on the opening), the open rows by the complex step on the numpy path
        (exact to round-off; every operation of the three kinds is complex-analytic in the
        design) or, for the surrogate, by CasADi's AD."""
        theta = self.space.validate(theta)
        key = theta.tobytes()
        if self._jac is not None and self._jac[0] == key:
            return self._jac[1].copy()
        self.open_state(theta)  # refuses a state outside the validity before differentiating
        w = theta[:N_WING]
        J = np.zeros((6, N_WING + 1))
        # the closed rows: the viscous model's complex step (its JAX Jacobian compiles for about a
        # minute in a fresh process), the others' own Jacobian
        closed_jac = getattr(self.model, "complex_step_jacobian", self.model.jacobian)
        J[:3, :N_WING] = closed_jac(w)
        n, h = N_WING + 1, 1e-30
        for j in range(n):
            t = theta.astype(complex)
            t[j] += 1j * h
            vals, _ = self._open(t[:N_WING], t[N_WING])
            J[3:, j] = np.imag(np.array([complex(v) for v in vals])) / h
        if not np.all(np.isfinite(J)):
            raise FloatingPointError(f"{self.name}: non-finite Jacobian at the design {theta.tolist()}")
        self._jac = (key, J)
        return J.copy()

    def describe(self, theta) -> dict:
        """The two states side by side with the slot gap: what a report prints."""
        w, opening = self.split(theta)
        c, o = self.closed(theta), self.open_state(theta)
        return {"model": self.model.name, "opening_deg": opening, "gap_closed_mm": flap_gap_mm(w, 0.0),
                "gap_open_mm": flap_gap_mm(w, opening), "gap_limit_mm": self.gap_mm,
                "closed": dict(zip(("CLA", "CDA", "x_CoP"), c.tolist())),
                "open": dict(zip(("CLA", "CDA", "x_CoP"), o.tolist()))}

    # -- the open state per kind -----------------------------------------------------------------
    def _open(self, w, opening) -> tuple[tuple, dict]:
        """(CLA, CDA, x_CoP) of the open wing on numpy (real or complex) and what the check reads."""
        d = REAR_WING.unpack(w)
        if self.kind == "surrogate":
            d = dict(d, flap2_deg=d["flap2_deg"] - opening)
            wa = self.model.wing([d[n] for n in REAR_WING.names])
            return (wa.CLA, wa.CDA, wa.x_CoP), {"flap2_deg": d["flap2_deg"]}
        from winglap.aero.vlm.solver import lattice
        from winglap.aero.vlm.wing import CHORD_FRACTIONS, wing_elements, wing_planform

        m = self.model
        c_sum = sum(CHORD_FRACTIONS) * d["chord"]
        if self.kind == "vlm":
            from winglap.aero.vlm.corrections import endplate_factor, profile_drag_coefficient

            els = open_elements(wing_elements(d), xp.radians(opening))
            res = lattice(els, wing_planform(d, m.clearance), m.panelling)
            cda = res.CDiA / endplate_factor(d) + profile_drag_coefficient(d) * c_sum * d["span"]
            return (res.CLA, cda, res.x_cp_local / c_sum), {"flap2_CLA": res.CLA_elements[-1]}
        return self._open_viscous(d, opening, c_sum)

    def _open_viscous(self, d, opening, c_sum):
        """The viscous model's ``free_wing`` and ``wing`` with flap2 opened (the same steps)."""
        from winglap.aero.viscous import installation as inst

        m = self.model
        I = m.installation
        res, cdpa, info = m.free_wing(d, math.radians(I.flow_angle_deg), I.q_ratio,
                                      transform=lambda els: open_elements(els, xp.radians(opening)))
        cla, cda = inst.in_car(res.CLA, res.CDiA + cdpa, I)
        c = info["coupled"]
        return (cla, cda, res.x_cp_local / c_sum), {
            "flap2_CLA": res.CLA_elements[-1], "confidence": np.min(np.real(np.asarray(c.confidence))),
            "residual": np.max(np.abs(np.real(np.asarray(c.residual))))}

    def _check(self, w, opening, info) -> None:
        where = f"{self.model.name}, flap2_open_deg = {opening:g} deg"
        if self.kind == "surrogate":
            lo, hi = REAR_WING.variables[_I_FLAP2].low, REAR_WING.variables[_I_FLAP2].high
            f2 = float(np.real(info["flap2_deg"]))
            if f2 < lo - 1e-9 or f2 > hi + 1e-9:
                raise OpenStateError(
                    f"open wing outside the model ({where}): the open flap2_deg = {f2:g} deg is outside the "
                    f"surrogate's box [{lo:g}, {hi:g}] deg, where its flap term is an extrapolation, not a model; "
                    f"the opening may be at most flap2_deg - {lo:g} = {w[_I_FLAP2] - lo:g} deg here")
            return
        flap_cla = float(np.real(info["flap2_CLA"]))
        if flap_cla < 0.0:
            raise OpenStateError(
                f"open wing outside the model ({where}): the open flap2 carries upforce (CLA {flap_cla:.4f} m^2), "
                f"it is past the flat position, where a real flap's flow separates and "
                f"{'potential flow' if self.kind == 'vlm' else 'a section past its negative stall'} "
                f"says nothing of it; open it less")
        if self.kind == "viscous":
            if info["residual"] > MAX_COUPLING_RESIDUAL:
                raise OpenStateError(f"open wing outside the model ({where}): the viscous coupling did not "
                                     f"converge (residual {info['residual']:.2e})")
            if info["confidence"] < MIN_CONFIDENCE:
                raise OpenStateError(f"open wing outside the model ({where}): NeuralFoil's confidence falls "
                                     f"to {info['confidence']:.2f} (< {MIN_CONFIDENCE}) on a strip")
