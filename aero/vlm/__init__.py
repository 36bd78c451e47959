"""Multi-element vortex-lattice model of the rear wing in ground effect (the ``vlm`` aero model).

One source of equations for numpy, JAX and CasADi (SX/MX): the panel geometry
is built from symbolic scalars of the design, every pairwise influence is a
vectorised matrix expression (no Python loop over panel pairs), and the same
code runs on numpy arrays (broadcast) and CasADi matrices (repmat/gather).

The model
---------
* Three lifting elements -- mainplane, flap1, flap2 -- each a cambered thin
  plate at its own incidence: mainplane = ``wing_AoA_deg``; flap1 = mainplane +
  ``flap1_deg``; flap2 = flap1 + ``flap2_deg`` (each flap relative to the element
  ahead of it).  Chords: mainplane = ``chord``, flaps 0.45 and 0.30 ``chord``
  (:data:`CHORD_FRACTIONS`); each flap's leading edge sits 0.03 ``chord``
  upstream of the trailing edge of the element ahead (:data:`OVERLAP`, along its
  chord) and 0.04 ``chord`` off it towards its pressure side (:data:`GAP`).
  Parabolic camber 8.7 % on every element (:data:`CAMBER`, a high-lift section
  like Selig's S1223).
* Planform: the sections translate rigidly along the span with the sweep and
  dihedral (positive dihedral lifts the tips away from the ground); twist is
  tip-minus-root incidence, linear in eta = |y| / (span / 2); tip washout
  lowers the tip incidence, distributed as eta^2.  Twist, washout and camber
  enter the flow-tangency condition (as in AVL), the element incidences the
  geometry as well.
* Horseshoe lattice: ``n_span`` strips on the half span (blended cosine
  spacing), ``n_chord[e]`` chordwise panels per element (default 6 x (2, 1, 1):
  24 unknowns); bound vortices at the panel quarter chords, control points at
  three quarters, trailing legs along the free stream.  Left/right symmetry:
  only the right half is unknown, the left half enters through mirrored
  influences.
* Ground effect by the image method: every horseshoe (and its mirror) has an
  image reflected in the ground plane with opposite circulation.  The wing's
  root leading edge is :data:`H_CLEARANCE` = 0.85 m above the ground (an F1 rear
  wing sits ~0.8-0.95 m up).  By default the image of each strip is lumped on
  one lifting line at the section's centre of circulation (a far-field
  approximation for a clearance of ~3 chords; it changes CLA by 6e-4 against
  imaging every panel, ``Panelling(lump_images=False)``).
* Chordwise section correction: a fine 2-D lumped-vortex solution of the root
  section (8 vortices per element, with its ground image) corrects the coarse
  chordwise lattice (:mod:`.section`), so that few chordwise
  panels carry the slot interaction of the close-coupled elements.
* Forces (V = 1, divided by q): lift by Kutta-Joukowski on the bound segments
  with the free stream plus the x-velocity the ground images induce there (the
  ground speeds up the flow on the suction side); induced drag by Trefftz-plane
  analysis (trailing legs as 2-D line vortices, with images).
* Empirical corrections (:mod:`.corrections`), taken from the reference surrogate (aero/surrogate.py):
  profile drag Cdp (trailing-edge thickness, Gurney, boundary-layer trip,
  leading-edge radius) on the element planform (sum of element chords) x span;
  the Gurney's lift increment 0.04 (gurney_mm / 10) as a zero-lift-angle shift
  of every section (divided by a0 = 2 pi); the endplate cambers as the factor
  1 + 0.6 (camber_1 + camber_2) dividing the induced drag.  The ``vlm`` model's
  lattice has free tips; ``Planform(endplate=Endplate(...))`` joins a vertical
  lattice at each tip (:mod:`.endplate`), which the ``viscous`` model uses.

Frames and outputs
------------------
The inverted wing is analysed as a lifting wing in the *lift frame*: x aft
(free stream +x), y to the right, z towards the ground (the downforce
direction); the ground plane is z = clearance.  Outputs as the surrogate's:
CLA [m^2] downforce / q (positive = downforce), CDA [m^2] drag / q, x_CoP [-]
the chordwise centre of pressure measured streamwise from each strip's
mainplane leading edge (sweep removed) as a fraction of the sum of the element
chords (1.75 ``chord``) -- the meaning of the surrogate's 0.45.  More flap moves
it aft here (the surrogate's empirical formula moves it forward).

Limits: potential flow -- no separation or stall, so large flap deflections
keep adding downforce; thin elements; flat wake; fixed slot geometry.
See docs/vlm.md for the validation numbers.

Modules: ``ops`` the numpy/JAX/CasADi array operations; ``layout`` the lattice's
inputs (panelling, element sections, planform) and result; ``kernels`` the
horseshoe influences; ``section`` the 2-D section correction; ``solver`` the lattice
solve and the forces; ``endplate`` the joined endplate lattice; ``wing`` the rear wing of a design; ``corrections`` the
profile drag and endplate factor; ``model`` the :class:`VLMModel`.
"""
from winglap._lazy import exports

_EXPORTS = {
    "Panelling": ".layout",
    "Element": ".layout",
    "Planform": ".layout",
    "Endplate": ".layout",
    "LatticeResult": ".layout",
    "lattice": ".solver",
    "H_CLEARANCE": ".wing",
    "CHORD_FRACTIONS": ".wing",
    "GAP": ".wing",
    "OVERLAP": ".wing",
    "CAMBER": ".wing",
    "DEFAULT_PANELLING": ".wing",
    "wing_elements": ".wing",
    "wing_planform": ".wing",
    "wing_endplate": ".wing",
    "rear_wing_lattice": ".wing",
    "profile_drag_coefficient": ".corrections",
    "endplate_factor": ".corrections",
    "VLMModel": ".model",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = exports(__name__, _EXPORTS)
