"""``winglap solve --active-aero``: the lap with and without the movable flap, its JSON and files,
the bad input refused in one line, the car file's [active_aero] section."""
from __future__ import annotations

import json

import numpy as np
import pytest

from winglap.cli import main

TRACK = "synthetic-3100"
DS = "8"


def run(capsys, *argv):
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.fixture(scope="module")
def solved(tmp_path_factory):
    """One active solve with --json --out (module-scoped: about 4 s), and the fixed solve beside it."""
    import contextlib
    import io

    out = tmp_path_factory.mktemp("active")
    results = {}
    for key, argv in (("active", ["--active-aero", "--out", str(out)]), ("fixed", [])):
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            rc = main(["solve", "--track", TRACK, "--ds", DS, "--json", "--quiet", *argv])
        assert rc == 0
        results[key] = json.loads(buf.getvalue())
    return results["active"], results["fixed"], out


def test_reports_the_lap_with_and_without_the_flap(solved):
    d, fixed, _ = solved
    assert d["active_aero"] is True and d["track"] == TRACK
    # the fixed lap, warm-started from the lap with the flap, is the plain cold fixed-wing solve's
    assert d["fixed_lap_time_s"] == pytest.approx(fixed["lap_time_s"], abs=1e-7)
    assert d["gain_s"] == pytest.approx(d["fixed_lap_time_s"] - d["lap_time_s"], abs=0)
    assert 1e-3 < d["gain_s"] < 0.1  # seed-incar at 6 deg: a few ms (docs/active_aero.md)
    assert d["v_max_gain_kmh"] == pytest.approx(d["v_max_kmh"] - d["fixed_v_max_kmh"])
    assert d["v_max_gain_kmh"] > 0
    assert d["flap_open_deg"] == 6.0 and d["design"]["flap2_open_deg"] == 6.0
    assert d["zones_from"] == "detected" and len(d["zones"]) == 2
    assert d["t_act_s"] == 0.4 and d["close_when_braking"] is False and d["t_act_from"] == "car file"
    assert d["max_mode_rate_per_s"] <= 1 / 0.4 * (1 + 1e-6)


def test_the_flap_opens_only_inside_the_zones(solved):
    d, _, _ = solved
    assert d["open_m"]
    for a, b in d["open_m"]:
        assert any(z["start_m"] <= a and b <= z["end_m"] for z in d["zones"]), (a, b, d["zones"])


def test_closed_and_open_aero_and_the_16_variable_gradient_with_units(solved):
    d, _, _ = solved
    for part in ("wing", "car_aero"):
        c, o = d[part]["closed"], d[part]["open"]
        assert o["CLA"] < c["CLA"] and o["CDA"] < c["CDA"]
    names = list(d["dT_dtheta"])
    assert len(names) == 16 and names[-1] == "flap2_open_deg"
    assert d["dT_dtheta_units"]["flap2_open_deg"] == "s/deg" and d["dT_dtheta_units"]["chord"] == "s/m"
    assert d["dT_dtheta"]["flap2_open_deg"] < 0  # opening further sheds drag on the straights
    assert len(d["fixed_dT_dtheta"]) == 15  # the fixed lap's: no opening
    assert all(np.isfinite(list(d["dT_dtheta"].values())))


def test_out_writes_the_laps_the_summary_and_the_plots(solved):
    from PIL import Image

    from winglap.ocp.solver.results import LapResult
    from winglap.studies.lap_plots import DPI, FIGSIZES

    d, _, out = solved
    files = d["files"]
    assert set(files) == {"result", "summary", "fixed_result", "flap_map", "flap", "track_speed", "speed",
                          "gradient"}
    on_disk = json.loads((out / "lap.json").read_text())
    assert on_disk["lap_time_s"] == d["lap_time_s"] and on_disk["files"] == files
    with np.load(files["result"], allow_pickle=False) as z:
        meta = json.loads(str(z["meta"]))
        assert meta["lap_time"] == d["lap_time_s"]
        assert np.all(z["trace_mode"] <= z["trace_mask"] + 1e-9)
        assert z["dT_dtheta"].shape == (16,)
    assert LapResult.load(files["fixed_result"]).lap_time == d["fixed_lap_time_s"]
    for key in ("flap_map", "flap"):
        w, h = FIGSIZES[key]
        assert Image.open(files[key]).size == (round(w * DPI), round(h * DPI))


def test_human_summary_says_both_laps_and_where_the_flap_opens(capsys):
    rc, out, err = run(capsys, "solve", "--track", TRACK, "--ds", DS, "--active-aero", "--zones", "none", "--quiet")
    assert rc == 0 and err == ""
    assert "with the flap fixed closed" in out and "with the movable flap" in out
    assert "activation zones (none): none" in out and "the flap opens (mode > 0.5) at s = nowhere" in out
    assert "flap2_open_deg" in out and "s/deg" in out


def test_no_zone_gives_the_fixed_lap(capsys):
    rc, out, _ = run(capsys, "solve", "--track", TRACK, "--ds", DS, "--active-aero", "--zones", "none", "--json",
                     "--quiet")
    d = json.loads(out)
    assert rc == 0 and d["open_m"] == [] and d["zones"] == []
    assert abs(d["gain_s"]) < 1e-6 and d["v_max_gain_kmh"] == pytest.approx(0.0, abs=1e-3)


def _bad_zones(tmp_path):
    f = tmp_path / "z.csv"
    f.write_text("start_m,end_m\n10,abc\n")
    return str(f)


@pytest.mark.parametrize("argv, says", [
    (["--active-aero", "--zones", "ZONES"], "line 2: not a number"),
    (["--active-aero", "--zones", "NOFILE"], "cannot read it"),
    (["--active-aero", "--flap-open-deg", "50"], "--flap-open-deg 50 is outside [0, 43.8] deg"),
    (["--active-aero", "--flap-open-deg", "-1"], "is outside [0, 43.8] deg"),
    (["--active-aero", "--flap-open-deg", "12"], "open wing outside the model (seed-incar"),
    (["--active-aero", "--aero", "vlm", "--flap-open-deg", "20"], "carries upforce"),
    (["--active-aero", "--aero", "fixed:CLA=3,CDA=1,balance=0.45"], "no design"),
    (["--active-aero", "--actuation-s", "0"], "--actuation-s 0"),
    (["--active-aero", "--compiled"], "do not apply with --active-aero"),
    (["--zones", "none"], "--zones only applies with --active-aero"),
    (["--flap-open-deg", "4", "--close-on-brake"], "--flap-open-deg, --close-on-brake only apply"),
    (["--active-aero", "--design", "flap2_open_deg=99"], "flap2_open_deg"),
])
def test_bad_input_is_one_line_and_a_non_zero_exit(capsys, tmp_path, argv, says):
    argv = [_bad_zones(tmp_path) if a == "ZONES" else str(tmp_path / "none.csv") if a == "NOFILE" else a
            for a in argv]
    rc, out, err = run(capsys, "solve", "--track", TRACK, "--ds", DS, "--quiet", *argv)
    assert rc == 1 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("winglap solve: error: ") and says in lines[0], err


def test_a_model_without_flap_geometry_is_refused():
    from winglap.aero.active import ActiveAeroError, ActiveWing

    with pytest.raises(ActiveAeroError, match="no flap2|no wing|flap"):
        ActiveWing("fixed:CLA=3,CDA=1,balance=0.45")


# -- the car file's [active_aero] section -------------------------------------------------------
def test_car_file_sets_the_actuation_time_and_the_brake_rule(capsys, tmp_path):
    from winglap.ocp.car.params import default_car

    car = tmp_path / "car.toml"
    default_car().replace(flap_actuation_s=1.2, flap_close_on_brake=1).to_toml(car)
    rc, out, _ = run(capsys, "solve", "--track", TRACK, "--ds", DS, "--active-aero", "--car", str(car), "--json",
                     "--quiet")
    d = json.loads(out)
    assert rc == 0 and d["t_act_s"] == 1.2 and d["close_when_braking"] is True
    assert d["t_act_from"] == "car file" and d["max_mode_rate_per_s"] <= 1 / 1.2 * (1 + 1e-6)
    # the command line wins over the car file
    rc, out, _ = run(capsys, "solve", "--track", TRACK, "--ds", DS, "--active-aero", "--car", str(car),
                     "--actuation-s", "0.3", "--zones", "none", "--json", "--quiet")
    d = json.loads(out)
    assert rc == 0 and d["t_act_s"] == 0.3 and d["t_act_from"] == "command line"


def test_car_file_without_the_section_takes_the_defaults_and_keeps_its_values(tmp_path):
    from winglap.ocp.car.params import DEFAULT_CAR, default_car, load_car

    text = DEFAULT_CAR.read_text()
    old = tmp_path / "old.toml"
    old.write_text(text[: text.index("[active_aero]")])
    c = load_car(old)
    assert c.flap_actuation_s == 0.4 and c.flap_close_on_brake is False
    # the vehicle model's values (checksums, cache keys) are those of before the section existed
    assert c.values == default_car().values and "flap_actuation_s" not in c.values


@pytest.mark.parametrize("line, says", [
    ("flap_actuation_s = 0.0", "flap_actuation_s = 0 s is outside the plausible range [0.05, 2] s"),
    ("flap_close_on_brake = 0.5", "flap_close_on_brake = 0.5 is not a switch (true or false)"),
    ("flap_close_on_brake = \"yes\"", "is not a switch"),
])
def test_bad_active_aero_values_are_refused(capsys, tmp_path, line, says):
    from winglap.ocp.car.params import DEFAULT_CAR

    key = line.split(" =")[0]
    text = "\n".join(line if ln.startswith(key + " ") else ln for ln in DEFAULT_CAR.read_text().splitlines())
    car = tmp_path / "car.toml"
    car.write_text(text)
    rc, out, err = run(capsys, "car", "show", "--car", str(car))
    assert rc == 1 and says in err and len(err.strip().splitlines()) == 1, err
