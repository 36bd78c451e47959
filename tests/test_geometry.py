"""STL export of the wing surfaces (aero/geometry.py): closed, outward, watertight shells."""
from __future__ import annotations

import numpy as np
import pytest

from winglap.aero import REAR_WING
from winglap.aero.geometry import Mesh, WingGeometry, mesh_check, read_stl, section_2d, wing_meshes, write_stl
from winglap.aero.vlm import H_CLEARANCE

SP = REAR_WING
DESIGNS = {"baseline": SP.baseline, "low": SP.low, "high": SP.high}


@pytest.mark.parametrize("which", list(DESIGNS))
def test_every_body_is_watertight(which):
    meshes = wing_meshes(DESIGNS[which])
    assert [m.name for m in meshes] == ["mainplane", "flap1", "flap2", "endplate_right", "endplate_left"]
    for m in meshes:
        c = mesh_check(m)
        assert c["watertight"], c
        assert c["edges_not_shared_by_two"] == 0 and c["edges_repeated_same_direction"] == 0
        assert c["volume_m3"] > 0


@pytest.mark.parametrize("binary", [True, False])
def test_stl_file_round_trip_is_watertight(tmp_path, binary):
    path = write_stl(SP.baseline, tmp_path / "wing.stl", binary=binary)
    tris = read_stl(path)
    n_expected = sum(len(m.faces) for m in wing_meshes(SP.baseline))
    assert tris.shape == (n_expected, 3, 3)
    whole = Mesh("file", tris.reshape(-1, 3), np.arange(3 * len(tris)).reshape(-1, 3))
    c = mesh_check(whole)  # welds vertices by coordinates: the bodies share none
    assert c["watertight"], c
    if binary:
        assert path.stat().st_size == 84 + 50 * n_expected


def test_geometry_is_placed_like_the_lattice():
    d = SP.unpack(SP.baseline)
    mp, f1, f2, epr, epl = wing_meshes(SP.baseline)
    v = mp.vertices
    root = v[np.abs(v[:, 1]) < 1e-12]
    le = root[np.argmin(root[:, 0])]
    np.testing.assert_allclose(le, [0.0, 0.0, H_CLEARANCE], atol=2e-3)  # root LE at the clearance
    assert v[:, 1].max() == pytest.approx(0.5 * d["span"]) and v[:, 1].min() == pytest.approx(-0.5 * d["span"])
    # inverted wing: flaps behind and above the mainplane, trailing edge up
    assert f1.vertices[:, 0].mean() > v[:, 0].mean() and f2.vertices[:, 2].max() > v[:, 2].max()
    # swept: the tips sit aft of the root
    tip = v[np.abs(v[:, 1] - 0.5 * d["span"]) < 1e-12]
    assert tip[:, 0].min() == pytest.approx(0.5 * d["span"] * np.tan(np.radians(d["sweep_deg"])), abs=0.02)
    # endplates at the tips, mirror images of each other
    assert epr.vertices[:, 1].min() > 0 > epl.vertices[:, 1].max()
    assert mesh_check(epr)["volume_m3"] == pytest.approx(mesh_check(epl)["volume_m3"], rel=1e-9)


def test_section_has_the_design_trailing_edge_thickness():
    up, lo = section_2d(0.087, 0.12, te_thickness=0.01, le_mult=1.3, n=40)
    assert np.linalg.norm(up[-1] - lo[-1]) == pytest.approx(0.01, rel=1e-9)
    assert np.all(up[1:, 1] >= lo[1:, 1])  # no crossing surfaces
    g = WingGeometry(n_chord=10, n_span=5, n_height=3)
    assert all(mesh_check(m)["watertight"] for m in wing_meshes(SP.baseline, model_geometry=g))
