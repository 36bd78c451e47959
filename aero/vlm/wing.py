"""The rear wing of the design space as lattice input: element sections and planform."""
from __future__ import annotations

from typing import Any, Mapping

from winglap.aero import xp
from winglap.aero.vlm.solver import lattice
from winglap.aero.vlm.layout import Element, Endplate, LatticeResult, Panelling, Planform

H_CLEARANCE = 0.85  # m: root leading edge of the mainplane above the ground (F1 rear wing ~0.8-0.95 m)
CHORD_FRACTIONS = (1.0, 0.45, 0.30)  # element chords / mainplane chord (mainplane, flap1, flap2)
GAP = (0.04, 0.04)  # slot gap of flap1, flap2 (normal to the element ahead) / mainplane chord
OVERLAP = (0.03, 0.03)  # overlap of flap1, flap2 (along the element ahead) / mainplane chord
CAMBER = (0.087, 0.087, 0.087)  # parabolic camber / element chord: high-lift sections (Selig S1223: 8.7 %)
DEFAULT_PANELLING = Panelling()  # 6 strips per half span, 2 + 1 + 1 chordwise panels, 8-vortex section
# the endplates beyond the element stack / mainplane chord: (ahead, behind) and (below, above)
ENDPLATE_MARGIN_X = (0.10, 0.10)
ENDPLATE_MARGIN_Z = (0.25, 0.35)



def wing_elements(d: Mapping[str, Any], camber: tuple = CAMBER, gurney: bool = True,
                  incidence_offset: Any = 0.0) -> list[Element]:
    """Root sections of mainplane, flap1 and flap2 in the lift frame for the design ``d``.

    Incidences: mainplane = wing_AoA; flap1 = mainplane + flap1_deg; flap2 =
    flap1 + flap2_deg (each flap relative to the element ahead of it).  Each flap
    leading edge sits OVERLAP upstream of the trailing edge of the element ahead
    (along its chord) and GAP below it (towards its pressure side).  The Gurney
    enters as the surrogate's lift increment 0.04 (gurney_mm / 10) turned into a
    zero-lift-angle shift of every section (divided by a0 = 2 pi); ``gurney=False`` leaves it
    out (a model that treats the Gurney itself).  ``camber``: the elements' parabolic cambers;
    ``incidence_offset`` [rad]: added to every element's incidence (a flow angle at the wing).
    """
    c = d["chord"]
    inc = [xp.radians(d["wing_AoA_deg"]) + incidence_offset]
    inc.append(inc[0] + xp.radians(d["flap1_deg"]))
    inc.append(inc[1] + xp.radians(d["flap2_deg"]))
    gurney = 0.04 * (d["gurney_mm"] / 10.0) / (2.0 * xp.pi) if gurney else 0.0
    els: list[Element] = []
    x, z = 0.0 * c, 0.0 * c
    for i in range(3):
        if i > 0:
            prev = els[-1]
            cp, sp = xp.cos(prev.incidence), xp.sin(prev.incidence)
            xte = prev.x_le + prev.chord * cp
            zte = prev.z_le - prev.chord * sp
            ov, gp = OVERLAP[i - 1] * c, GAP[i - 1] * c
            x = xte - ov * cp - gp * sp
            z = zte + ov * sp - gp * cp
        els.append(Element(x, z, CHORD_FRACTIONS[i] * c, inc[i], camber[i], gurney))
    return els


def wing_planform(d: Mapping[str, Any], clearance: Any = H_CLEARANCE, endplate: Endplate | None = None) -> Planform:
    """The design's span, sweep, dihedral, twist and washout (angles to radians)."""
    return Planform(
        half_span=0.5 * d["span"],
        sweep=xp.radians(d["sweep_deg"]),
        dihedral=xp.radians(d["dihedral_deg"]),
        twist=xp.radians(d["twist_deg"]),
        washout=xp.radians(d["tip_washout_deg"]),
        clearance=clearance,
        endplate=endplate,
    )


def wing_endplate(d: Mapping[str, Any], elements: list[Element]) -> Endplate:
    """The design's endplates as the lattice takes them (:class:`Endplate`, lift frame).

    The plate of the STL geometry (``aero/geometry.py``): from ``ENDPLATE_MARGIN_X`` mainplane
    chords ahead of the mainplane's leading edge to as far behind the last element's trailing
    edge, and from ``ENDPLATE_MARGIN_Z`` chords below the mainplane's leading edge (the stack's
    lowest point: the incidences are positive) to as far above the last element's trailing edge
    (its highest); ``endplate_camber_1`` at the top edge, ``endplate_camber_2`` at the bottom.
    The geometry takes the extremes of the sections with their thickness; these are the chord
    lines' (a few millimetres apart).
    """
    c = d["chord"]
    last = elements[-1]
    x_te = last.x_le + last.chord * xp.cos(last.incidence)
    z_te = last.z_le - last.chord * xp.sin(last.incidence)
    first = elements[0]
    return Endplate(top=z_te - ENDPLATE_MARGIN_Z[1] * c, bottom=first.z_le + ENDPLATE_MARGIN_Z[0] * c,
                    x0=first.x_le - ENDPLATE_MARGIN_X[0] * c, x1=x_te + ENDPLATE_MARGIN_X[1] * c,
                    camber_top=d["endplate_camber_1"], camber_bottom=d["endplate_camber_2"])


def endplate_friction_area(plate: Endplate, speed: float, nu: float):
    """Skin-friction drag / q [m^2] of both endplates, both faces: a fully turbulent flat plate,
    Cf = 0.455 / (log10 Re)^2.58 on the plate's chord (Prandtl and Schlichting; H. Schlichting,
    *Boundary-Layer Theory*, 7th ed., 1979, eq. 21.16), on its chord times its height."""
    length = plate.x1 - plate.x0
    height = plate.bottom - plate.top
    re = speed * length / nu
    cf = 0.455 / (xp.log(re) / xp.log(10.0)) ** 2.58
    return 4.0 * cf * length * height



def rear_wing_lattice(d: Mapping[str, Any], panelling: Panelling = DEFAULT_PANELLING,
                      clearance: Any = H_CLEARANCE) -> LatticeResult:
    """The lattice solution of the design ``d`` ({name: value}, design-space units)."""
    return lattice(wing_elements(d), wing_planform(d, clearance), panelling)
