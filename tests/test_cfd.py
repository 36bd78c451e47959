"""Section CFD (winglap.aero.cfd): the section geometry, the gmsh mesh, the OpenFOAM case and the
convergence check; one coarse OpenFOAM run by default, the validation runs marked slow.

Where gmsh or OpenFOAM is absent the tests that need them skip, saying which is missing."""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from winglap.aero.cfd import foam
from winglap.aero.cfd.mesh import MESH_LEVELS, MeshError, first_cell_height, mesh_section
from winglap.aero.cfd.run import CRITERION, Convergence
from winglap.aero.cfd.section import naca0012_section, wing_section
from winglap.aero.design import REAR_WING
from winglap.aero.vlm.wing import wing_elements

DATA = Path(__file__).parent / "data"

try:
    import gmsh  # noqa: F401

    NO_GMSH = None
except ImportError:
    NO_GMSH = "gmsh is not installed (pip install -e '.[cfd]')"
NO_FOAM = foam.openfoam_available()
needs_gmsh = pytest.mark.skipif(NO_GMSH is not None, reason=NO_GMSH or "")
needs_foam = pytest.mark.skipif(NO_GMSH is not None or NO_FOAM is not None, reason=NO_GMSH or NO_FOAM or "")


# -- geometry -------------------------------------------------------------------
def test_the_wing_section_puts_each_element_where_the_lattice_has_it():
    d = REAR_WING.unpack(REAR_WING.baseline)
    s = wing_section(REAR_WING.baseline)
    for el, e in zip(s.elements, wing_elements({k: float(v) for k, v in d.items()}, gurney=False)):
        assert np.allclose(el.leading_edge, [float(e.x_le), 0.85 - float(e.z_le)], atol=1e-12)
        chord_vec = el.upper[-1] + el.lower[-1] - 2 * el.leading_edge  # twice the mean TE minus LE
        # nose down towards the ground (an inverted wing): the trailing edge sits higher
        assert np.degrees(np.arctan2(chord_vec[1], chord_vec[0])) == pytest.approx(np.degrees(float(e.incidence)), abs=2.5)
    assert s.c_ref == pytest.approx(0.30) and s.ground_z == pytest.approx(0.85)
    assert s.reynolds == pytest.approx(60.0 * 0.30 / 1.4607e-5)


def test_the_gurney_tab_stands_on_the_pressure_side_of_flap2_at_its_height():
    with_tab = wing_section({"gurney_mm": 8.0}).elements[2]
    without = wing_section({"gurney_mm": 0.0}).elements[2]
    assert len(without.tail) == 1 and len(with_tab.tail) == 3
    tip = with_tab.tail[1]  # the tab's aft tip
    base = without.upper[-1] - without.lower[-1]
    h = np.linalg.norm(tip - without.lower[-1])
    assert h == pytest.approx(0.008, rel=1e-6)
    assert np.dot(tip - without.lower[-1], base) < 0  # away from the suction side
    assert tip[1] > without.trailing_edge[1]  # the pressure side of an inverted wing is up


def test_the_trailing_edge_base_has_the_designs_thickness():
    for te_mm in (0.5, 4.0):
        el = wing_section({"trailing_edge_thickness_mm": te_mm, "gurney_mm": 0.0}).elements[0]
        assert np.linalg.norm(el.upper[-1] - el.lower[-1]) == pytest.approx(te_mm * 1e-3, rel=0.02)


def test_the_cache_key_follows_the_design():
    a, b = wing_section({}), wing_section({"flap2_deg": 12.5})
    assert a.fingerprint() == wing_section(REAR_WING.baseline).fingerprint() != b.fingerprint()


def test_the_first_cell_is_sized_for_a_y_plus_of_one():
    s = wing_section({})
    h = first_cell_height(s, 1.0)
    cf = 0.026 * s.reynolds ** (-1 / 7)
    assert 0.5 * h * 60.0 * np.sqrt(cf / 2) / s.nu == pytest.approx(1.0)
    assert 5e-6 < h < 3e-5


# -- mesh --------------------------------------------------------------------------
@needs_gmsh
def test_the_coarse_mesh_has_boundary_layer_hexahedra_and_fits_the_slots(tmp_path):
    info = mesh_section(wing_section({}), MESH_LEVELS["coarse"], tmp_path / "mesh.msh")
    assert info["hex_cells"] > 3000 and info["prism_cells"] > 3000
    assert info["bl_thickness_m"] < 0.004 / 3 + 1e-12  # a third of the narrowest slot (4 mm)
    text = (tmp_path / "mesh.msh").read_text()[:200000]
    for name in ("mainplane", "flap1", "flap2", "ground", "inlet", "outlet", "top", "frontAndBack", "fluid"):
        assert f'"{name}"' in text


@needs_gmsh
def test_the_mesh_levels_refine_in_turn(tmp_path):
    cells = [mesh_section(naca0012_section(4.0), MESH_LEVELS[k], tmp_path / f"{k}.msh")["cells"]
             for k in ("coarse", "default")]
    assert cells[1] > 1.4 * cells[0]


@needs_gmsh
def test_a_mesh_gmsh_cannot_make_names_the_section(tmp_path):
    from dataclasses import replace

    bad = replace(MESH_LEVELS["coarse"], le=-1.0, te=-1.0, mid=-1.0)
    with pytest.raises(MeshError, match="naca0012"):
        mesh_section(naca0012_section(0.0), bad, tmp_path / "m.msh")


# -- convergence check ----------------------------------------------------------
def test_the_criterion_refuses_drifting_forces_and_high_residuals():
    n = 400
    it = np.arange(1, n + 1)
    res = {k: np.full(n, 1e-5) for k in ("Ux", "Uy", "p", "k", "omega")}
    steady = {"Cl": np.full(n, 2.0), "Cd": np.full(n, 0.1), "CmPitch": np.full(n, -0.5)}
    assert CRITERION.check(it, res, steady)["converged"]
    drift = dict(steady, Cl=2.0 + 1e-4 * it)  # 0.02 over the window: 1 %
    v = CRITERION.check(it, res, drift)
    assert not v["converged"] and "Cl varies" in v["reasons"][0]
    high = dict(res, p=np.full(n, 5e-3))
    v = CRITERION.check(it, high, steady)
    assert not v["converged"] and "p 5.00e-03" in v["reasons"][0]
    assert not Convergence(window=500).check(it, res, steady)["converged"]


def test_the_case_ramps_the_under_relaxation_at_ramp_iter(tmp_path):
    """fvSolution starts at the start's factors; the controlDict's function object swaps in the
    final factors' file at RAMP_ITER (and the solver re-reads it: runTimeModifiable, no skew)."""
    import re

    s = wing_section({})
    setup = foam.write_case(tmp_path, s, 500)
    foam.write_control(tmp_path, s, setup, 0.03, 500)
    system = tmp_path / "system"

    def factors(name):
        text = (system / name).read_text()
        return {k: float(v) for k, v in re.findall(r"\n\s*(U|k|omega) ([0-9.]+);", text)}

    assert factors("fvSolution") == factors("fvSolution.start") == foam.START_RELAXATION
    assert factors("fvSolution.final") == foam.FINAL_RELAXATION
    assert all(foam.START_RELAXATION[k] < foam.FINAL_RELAXATION[k] for k in ("U", "k", "omega"))
    control = (system / "controlDict").read_text()
    assert "type timeActivatedFileUpdate;" in control and "runTimeModifiable true;" in control
    assert f'({foam.RAMP_ITER} "<system>/fvSolution.final")' in control
    assert "fileModificationSkew 0;" in control


# -- OpenFOAM: the case, one short run, Ctrl-C -------------------------------------
@needs_foam
def test_the_converted_mesh_has_walls_an_empty_pair_and_passes_checkmesh(tmp_path):
    s = wing_section({})
    info = mesh_section(s, MESH_LEVELS["coarse"], tmp_path / "mesh.msh")
    setup = foam.write_case(tmp_path, s, 10)
    foam.write_control(tmp_path, s, setup, info["span_m"], 10)
    foam.run_checked(["gmshToFoam", "mesh.msh"], tmp_path, "log.gmshToFoam")
    foam.set_patch_types(tmp_path, s)
    boundary = (tmp_path / "constant" / "polyMesh" / "boundary").read_text()
    for name, kind in (("mainplane", "wall"), ("flap2", "wall"), ("ground", "wall"), ("frontAndBack", "empty"),
                       ("inlet", "patch")):
        block = boundary[boundary.index(f"\n    {name}\n"):]
        assert f"type            {kind};" in block[:200] or f"type {kind};" in block[:200], name
    check = foam.check_mesh(tmp_path)
    assert check["ok"], check
    assert check["cells"] == info["cells"]


@needs_foam
def test_a_run_that_misses_the_criterion_is_refused_and_names_its_folder(tmp_path):
    """The one OpenFOAM run of the fast suite: 60 iterations of NACA 0012 on the coarse mesh,
    too few for the criterion's 200-iteration window; the second identical call reuses it."""
    from winglap.aero.cfd.run import NotConverged, run_section

    s = naca0012_section(4.0)
    with pytest.raises(NotConverged, match="not converged after 60 iterations") as exc:
        run_section(s, "coarse", tmp_path, max_iter=60, plots=False)
    case = Path(exc.value.result["case"])
    assert str(case) in str(exc.value) and case.parent == tmp_path
    saved = json.loads((case / "result.json").read_text())
    assert saved["converged"] is False and saved["iterations"] == 60
    assert 0.1 < saved["cl"] < 0.8  # on its way to about 0.43
    assert set(saved["y_plus"]) == {"airfoil"}
    with pytest.raises(NotConverged, match="cached run"):
        run_section(s, "coarse", tmp_path, max_iter=60, plots=False)


@needs_foam
def test_ctrl_c_stops_the_solver_at_once_and_leaves_no_process(tmp_path):
    import psutil

    cmd = [sys.executable, "-m", "winglap", "cfd", "--mesh", "coarse", "--out", str(tmp_path), "--cores", "2"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    t0 = time.time()
    solvers = []
    while time.time() - t0 < 120 and not solvers:
        time.sleep(0.5)
        try:
            solvers = [p for p in psutil.Process(proc.pid).children(recursive=True) if p.name() == "simpleFoam"]
        except psutil.Error:
            break
    assert solvers, "simpleFoam never started"
    group = [p for p in psutil.Process(proc.pid).children(recursive=True)]
    proc.send_signal(signal.SIGINT)
    t_int = time.time()
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    assert time.time() - t_int < 5
    time.sleep(0.5)
    alive = [p for p in group if p.is_running() and p.status() != psutil.STATUS_ZOMBIE]
    assert not alive, alive


def test_bad_cfd_input_is_one_line_and_a_non_zero_exit():
    for args in (["--design", "flap2_deg=99"], ["--cores", "0"], ["--mesh", "huge"]):
        r = subprocess.run([sys.executable, "-m", "winglap", "cfd", *args], capture_output=True, text=True)
        assert r.returncode != 0
        lines = r.stderr.strip().splitlines()
        errors = [ln for ln in lines if "error:" in ln]  # argparse prints its usage lines first
        assert len(errors) == 1 and errors[0] == lines[-1], r.stderr
        assert args[1].split("=")[0] in errors[0] or args[0].lstrip("-") in errors[0], errors[0]


# -- validation (slow) ------------------------------------------------------------
# The runs go to WINGLAP_CFD_TEST_OUT if set (a second session then reuses the cached runs), else
# to a fresh temporary folder; WINGLAP_CFD_TEST_CORES sets the cores (default 1).
def _table(name: str, header: str) -> np.ndarray:
    """The numbers of tests/data/``name`` (comment lines ``#``), whose column line is ``header``."""
    rows = [ln for ln in (DATA / name).read_text().splitlines() if ln and not ln.startswith("#")]
    assert rows[0] == header
    return np.array([[float(v) for v in r.split(",")] for r in rows[1:]])


def _ladson() -> dict[str, np.ndarray]:
    a = _table("naca0012_ladson.csv", "alpha_deg,cl,cd")
    return {"alpha": a[:, 0], "cl": a[:, 1], "cd": a[:, 2]}


@pytest.fixture(scope="module")
def cfd_out(tmp_path_factory) -> Path:
    env = os.environ.get("WINGLAP_CFD_TEST_OUT")
    return Path(env) if env else tmp_path_factory.mktemp("cfd")


def _run(section, mesh, out):
    from winglap.aero.cfd.run import run_section

    return run_section(section, mesh, out, cores=int(os.environ.get("WINGLAP_CFD_TEST_CORES", "1")))


def test_the_ladson_data_are_the_tabulated_80_grit_set():
    d = _ladson()
    assert len(d["alpha"]) == 17 and d["cl"][7] == 1.0707 and d["cd"][7] == 0.01201
    attached = d["alpha"] <= 10.2
    slope = np.polyfit(d["alpha"][attached], d["cl"][attached], 1)[0]
    assert slope == pytest.approx(0.1076, abs=0.001)  # per degree, -4 to 10 deg


@pytest.mark.slow
@needs_foam
def test_naca0012_at_10_deg_gives_ladsons_lift_within_5_percent(cfd_out):
    d = _ladson()
    r = _run(naca0012_section(10.0), "default", cfd_out)
    cl_exp = np.interp(10.0, d["alpha"], d["cl"])
    assert r["converged"]
    assert r["cl"] == pytest.approx(cl_exp, rel=0.05), (r["cl"], cl_exp)
    assert r["y_plus"]["airfoil"]["average"] < 1.5


@pytest.mark.slow
@needs_foam
def test_naca0012_at_10_deg_gives_ladsons_drag_within_15_percent(cfd_out):
    d = _ladson()
    r = _run(naca0012_section(10.0), "default", cfd_out)
    cd_exp = np.interp(10.0, d["alpha"], d["cd"])
    assert r["converged"]
    assert r["cd"] == pytest.approx(cd_exp, rel=0.15), (r["cd"], cd_exp)  # measured: 0.01327, +11 %


@pytest.mark.slow
@needs_foam
def test_naca0012_lift_slope_from_4_to_10_deg_is_ladsons_within_5_percent(cfd_out):
    d = _ladson()
    r4, r10 = _run(naca0012_section(4.0), "default", cfd_out), _run(naca0012_section(10.0), "default", cfd_out)
    slope = (r10["cl"] - r4["cl"]) / 6.0
    attached = d["alpha"] <= 10.2
    slope_exp = np.polyfit(d["alpha"][attached], d["cl"][attached], 1)[0]
    assert slope == pytest.approx(slope_exp, rel=0.05), (slope, slope_exp)  # measured: 0.1059 /deg, -1.4 %


def _nlr7301() -> dict[str, np.ndarray]:
    """The measured lift of NLR 7301 with its flap (tests/data/nlr7301_flap.csv)."""
    a = _table("nlr7301_flap.csv", "alpha_deg,cl")
    return {"alpha": a[:, 0], "cl": a[:, 1]}


def nlr7301_section(alpha_deg: float):
    """NLR 7301 and its flap from the ECARP contours (tests/data/nlr7301_*_ecarp.csv), at the
    experiment's Reynolds number on the clean chord (2.51e6), c = 1 m, free air."""
    from winglap.aero.cfd.section import contour_section

    contours = {e: _table(f"nlr7301_{e}_ecarp.csv", "x,z") for e in ("main", "flap")}
    return contour_section("nlr7301", contours, alpha_deg, 1.0, 2.51e6)


#: the sweep of the validation: every measured angle's neighbourhood up to and past maximum lift
NLR7301_ANGLES = (0.0, 3.0, 6.0, 8.0, 10.0, 12.0, 13.1, 14.1, 15.1, 16.0, 16.1, 17.0, 18.0)


def test_the_nlr7301_contours_make_the_published_slot():
    s = nlr7301_section(0.0)
    main, flap = s.elements
    assert main.chord == pytest.approx(0.944, abs=0.002) and flap.chord == pytest.approx(0.321, abs=0.002)
    gap = np.min(np.linalg.norm(flap.loop() - main.trailing_edge, axis=1))
    assert gap == pytest.approx(0.026, abs=0.0015)  # 2.6 % c
    assert main.trailing_edge[0] - flap.leading_edge[0] == pytest.approx(0.053, abs=0.002)  # overlap 5.3 % c
    r = nlr7301_section(10.0)
    # the whole section turns nose-up: the flap's trailing edge moves down
    assert r.elements[1].trailing_edge[1] < s.elements[1].trailing_edge[1] - 0.15


def test_a_polar_goes_on_from_the_last_converged_angle(monkeypatch):
    """run_polar: a missed criterion, a refused mesh or a diverged solver is recorded, never a
    result, and the next angle starts from the last converged run, turned by the difference."""
    import winglap.aero.cfd.run as run
    from winglap.aero.cfd.foam import Diverged
    from winglap.aero.cfd.mesh import MeshError

    calls = []

    def fake(section, mesh, out, cores, progress=None, start_from=None, rotate_deg=0.0, **kw):
        a = section
        calls.append((a, None if start_from is None else start_from["alpha"], rotate_deg))
        if a == 2.0:
            raise run.NotConverged("not converged", {"converged": False})
        if a == 3.0:
            raise MeshError("refused")
        if a == 4.0:
            raise Diverged("diverged")
        return {"alpha": a, "converged": True, "case": f"case{a}"}

    monkeypatch.setattr(run, "run_section", fake)
    out = run.run_polar(lambda a: a, [5.0, 1.0, 2.0, 3.0, 4.0], "coarse", "out")
    assert [type(out[a]).__name__ for a in (1.0, 2.0, 3.0, 4.0, 5.0)] == \
        ["dict", "NotConverged", "MeshError", "Diverged", "dict"]
    assert calls == [(1.0, None, 0.0), (2.0, 1.0, 1.0), (3.0, 1.0, 2.0), (4.0, 1.0, 3.0), (5.0, 1.0, 4.0)]


@pytest.mark.slow
@needs_foam
def test_a_run_started_from_its_neighbour_converges_sooner_to_the_same_flow(tmp_path):
    """NACA 0012, coarse mesh: 6 deg from the converged 4 deg (turned by 2 deg) against 6 deg from
    the uniform stream."""
    from winglap.aero.cfd.run import run_section

    base = run_section(naca0012_section(4.0), "coarse", tmp_path, plots=False)
    cold = run_section(naca0012_section(6.0), "coarse", tmp_path, plots=False)
    warm = run_section(naca0012_section(6.0), "coarse", tmp_path, plots=False, start_from=base, rotate_deg=2.0)
    assert warm["case"] != cold["case"]  # the start is part of the cache key
    assert warm["started_from"]["rotate_deg"] == 2.0 and warm["started_from"]["cells"] == warm["cells"]
    assert warm["iterations"] < cold["iterations"], (warm["iterations"], cold["iterations"])
    assert warm["cl"] == pytest.approx(cold["cl"], rel=5e-3) and warm["cd"] == pytest.approx(cold["cd"], rel=2e-2)


@pytest.mark.slow
@needs_foam
def test_nlr7301_lift_follows_the_experiment_within_10_percent_up_to_maximum_lift(cfd_out):
    """The default mesh over the sweep, each angle started from the one before (run_polar): every
    angle up to the measured maximum converged and within 10 % of the measured lift
    (interpolated), and the CFD's stall (the angle of its largest
    converged lift, short of the sweep's last angle) within 2 deg of the measured one, 14.1 deg
    (docs/cfd.md)."""
    from winglap.aero.cfd.run import run_polar

    d = _nlr7301()
    a_max = float(d["alpha"][np.argmax(d["cl"])])
    runs = run_polar(nlr7301_section, NLR7301_ANGLES, "default", cfd_out,
                     cores=int(os.environ.get("WINGLAP_CFD_TEST_CORES", "1")))
    # past stall a steady solution need not exist: a run that missed the criterion (or whose mesh
    # checkMesh refused) is never a result
    cl = {a: r["cl"] for a, r in runs.items() if isinstance(r, dict)}
    below = [a for a in NLR7301_ANGLES if a <= a_max]
    assert all(a in cl for a in below), sorted(cl)
    for a in below:
        exp = float(np.interp(a, d["alpha"], d["cl"]))
        assert cl[a] == pytest.approx(exp, rel=0.10), (a, cl[a], exp)
    a_stall = max(cl, key=cl.get)
    assert a_stall < NLR7301_ANGLES[-1], cl  # a maximum inside the sweep, not its end
    assert abs(a_stall - a_max) <= 2.0, (a_stall, cl)


@pytest.mark.slow
@needs_foam
def test_the_wing_sections_lift_and_drag_converge_with_the_mesh(cfd_out):
    """coarse -> default -> fine (surface spacing 1.5 times finer each): the change from default
    to fine and the observed order (docs/cfd.md)."""
    r = {k: _run(wing_section({}), k, cfd_out) for k in ("coarse", "default", "fine")}
    for key, tol in (("cl", 0.02), ("cd", 0.05)):
        f = [r[k][key] for k in ("coarse", "default", "fine")]
        change = abs(f[2] - f[1]) / abs(f[2])
        assert change < tol, (key, f)


def test_a_tool_dies_with_a_killed_parent(tmp_path):
    """The OpenFOAM tools run in a process group of their own (for Ctrl-C); a SIGKILL of the
    Python process must not leave them running."""
    import shutil
    import signal
    import subprocess
    import sys
    import time

    if not shutil.which("setpriv"):
        pytest.skip("util-linux setpriv is not installed")
    code = ("import sys; from pathlib import Path; from winglap.aero.cfd.foam import run_tool; "
            f"run_tool(['sleep', '37.5'], Path({str(tmp_path)!r}), 'log')")
    parent = subprocess.Popen([sys.executable, "-c", code])
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        pids = subprocess.run(["pgrep", "-f", "sleep 37.5"], capture_output=True, text=True).stdout.split()
        if pids:
            break
        time.sleep(0.1)
    assert pids, "the tool never started"
    parent.send_signal(signal.SIGKILL)
    parent.wait()
    time.sleep(0.5)
    left = subprocess.run(["pgrep", "-f", "sleep 37.5"], capture_output=True, text=True).stdout.split()
    assert left == [], f"the tool outlived its parent: {left}"


def test_a_stop_kills_what_the_tool_started_in_a_group_of_its_own(tmp_path):
    """Open MPI puts each rank in a process group of its own, out of reach of a group kill: the
    stop must find them below the tool and kill them too (here ``setsid`` plays the rank)."""
    if not shutil.which("setsid"):
        pytest.skip("util-linux setsid is not installed")
    code = ("import sys; from pathlib import Path; from winglap.aero.cfd.foam import run_tool; "
            f"run_tool(['sh', '-c', 'setsid sleep 41.5 & wait'], Path({str(tmp_path)!r}), 'log')")
    parent = subprocess.Popen([sys.executable, "-c", code], stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 30
    pids = []
    while time.monotonic() < deadline and not pids:
        time.sleep(0.1)
        pids = subprocess.run(["pgrep", "-f", "^sleep 41.5"], capture_output=True, text=True).stdout.split()
    assert pids, "the tool never started"
    assert os.getpgid(int(pids[0])) != os.getpgid(parent.pid)
    parent.send_signal(signal.SIGINT)
    parent.communicate(timeout=30)
    time.sleep(0.3)
    left = subprocess.run(["pgrep", "-f", "^sleep 41.5"], capture_output=True, text=True).stdout.split()
    assert left == [], f"a process in a group of its own outlived the stop: {left}"


def test_each_mpi_rank_dies_with_mpirun():
    from winglap.aero.cfd.foam import parallel

    cmd = parallel(["simpleFoam"], 2)
    assert cmd[:4] == ["mpirun", "--oversubscribe", "-np", "2"]
    assert cmd[-2:] == ["simpleFoam", "-parallel"]
    if shutil.which("setpriv"):
        assert "--pdeathsig" in cmd[4:]
