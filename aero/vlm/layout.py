"""The lattice's inputs and output: panelling, element root sections, planform, result."""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, Callable

import numpy as np


@dataclass(frozen=True)
class Panelling:
    """Lattice resolution.

    n_span: spanwise strips on the half span; n_chord[e]: chordwise panels of
    element e; spacing/cosine_weight: spanwise spacing (see :meth:`stations`);
    n_section: lumped vortices per element of the 2-D section correction (0: none);
    lump_images: represent the ground image of the wing by one lifting line per
    strip at the section's centre of circulation (far-field lumping, valid for a
    clearance of several chords; False: image every panel); n_plate: strips of the
    endplate (:class:`Endplate`) above and below the junction with the wing.
    """

    n_span: int = 6
    n_chord: tuple[int, ...] = (2, 1, 1)
    spacing: str = "cosine"
    cosine_weight: float = 0.75
    n_section: int = 8
    lump_images: bool = True
    n_plate: tuple[int, int] = (3, 3)

    def finer(self, factor: int = 2) -> "Panelling":
        """The same panelling ``factor`` times finer in every direction."""
        return replace(self, n_span=self.n_span * factor, n_chord=tuple(n * factor for n in self.n_chord),
                       n_section=self.n_section * factor, n_plate=tuple(n * factor for n in self.n_plate))

    def stations(self) -> tuple[np.ndarray, np.ndarray]:
        """(node eta, strip-centre eta) on the half span, eta = y / half_span in [0, 1].

        ``cosine`` blends uniform and half-cosine spacing, eta = (1 - w) t + w sin(pi t / 2)
        with w = ``cosine_weight``: dense towards the tip, yet without the sliver-like
        tip strips (chord >> width) on which a horseshoe lattice turns ill-conditioned.
        """
        ns = self.n_span
        t_nodes = np.arange(ns + 1) / ns
        t_mid = (np.arange(ns) + 0.5) / ns
        if self.spacing == "uniform":
            return t_nodes, t_mid
        if self.spacing == "cosine":
            w = self.cosine_weight

            def f(t):
                return (1.0 - w) * t + w * np.sin(0.5 * np.pi * t)

            return f(t_nodes), f(t_mid)
        raise ValueError(f"unknown spacing {self.spacing!r}; use 'cosine' or 'uniform'")


@dataclass(frozen=True)
class Element:
    """Root section of one lifting element in the lift frame (see the module docstring).

    x_le, z_le [m]: leading edge; chord [m]; incidence [rad] of the chord line to
    the free stream (positive: more downforce); camber [-]: maximum camber / chord
    of a parabolic camber line (enters the boundary condition as the local slope);
    extra_incidence [rad]: added to the boundary condition only (the Gurney).
    """

    x_le: Any
    z_le: Any
    chord: Any
    incidence: Any
    camber: Any = 0.0
    extra_incidence: Any = 0.0


@dataclass(frozen=True)
class Endplate:
    """A thin vertical plate at each tip, joined to the wing (:mod:`winglap.aero.vlm.endplate`).

    In the root section's lift frame (the plate moves with the tip's sweep and dihedral
    offsets): ``top`` [m] the z of its edge on the pressure side (away from the ground),
    ``bottom`` [m] the z of its edge towards the ground, ``x0``, ``x1`` [m] its leading and
    trailing edges; its chord line lies in the plane y = half span.  ``camber_top``,
    ``camber_bottom``: parabolic camber / plate chord at the two edges, bowing the plate
    outwards, blended linearly with height in between (as the STL geometry of
    :mod:`winglap.aero.geometry` has it).
    """

    top: Any
    bottom: Any
    x0: Any
    x1: Any
    camber_top: Any = 0.0
    camber_bottom: Any = 0.0


@dataclass(frozen=True)
class Planform:
    """Spanwise layout shared by all elements (the sections translate rigidly along the span).

    half_span [m] (projected on y); sweep [rad] of every chordwise-constant line;
    dihedral [rad] (positive: tips away from the ground); twist [rad]: tip minus
    root incidence, linear in eta = y / half_span; washout [rad]: extra nose-down
    (less downforce) rotation of the tip, distributed as eta^2; clearance [m]:
    height of the root leading edge of the first element above the ground (None:
    free air); chord_scale: optional numeric f(eta) scaling every chord about its
    quarter chord (planforms for tests, e.g. elliptic); endplate: an :class:`Endplate`
    at each tip (None: free tips).
    """

    half_span: Any
    sweep: Any = 0.0
    dihedral: Any = 0.0
    twist: Any = 0.0
    washout: Any = 0.0
    clearance: Any = None
    chord_scale: Callable[[np.ndarray], np.ndarray] | None = None
    endplate: Endplate | None = None


@dataclass
class LatticeResult:
    """Lattice solution at V = 1; forces divided by the dynamic pressure q.

    gamma [m]: circulation / V of the half-span panels (row-major: element,
    chordwise panel, strip); CLA [m^2]: lift (downforce) / q of the whole wing;
    CDiA [m^2]: induced drag / q (Trefftz plane); x_cp [m]: lift-weighted x of the
    load from the root leading edge of the first element; x_cp_local [m]: the
    same with each strip's x measured from its own leading edge (sweep removed);
    CLA_elements: lift / q per element; coupling: what the section coupling returned
    (None without one).
    """

    gamma: Any
    CLA: Any
    CDiA: Any
    x_cp: Any
    x_cp_local: Any
    CLA_elements: list = field(default_factory=list)
    coupling: Any = None
