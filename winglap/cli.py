"""The ``winglap`` command line.

Every command prints a human-readable summary, or with ``--json`` one JSON
object on stdout (progress and logs go to stderr: tqdm bars for the long
phases on a terminal, one-line messages otherwise, none with ``--quiet``;
:mod:`winglap.progress`).  Errors exit non-zero with a one-line message on
stderr naming what was wrong; Ctrl-C stops at once with exit status 130
(:mod:`winglap.signals`).  Each verb imports what it needs when it runs, so
``winglap --help`` and ``winglap track list`` stay light.

Wall times, under the same names in the text, the ``--json`` object and the
files of every command that solves (``solve``, ``wedge``, ``season``,
``shoot``):

* ``solve_wall_s``: the computation the command is for: ``solve`` the NLP build
  and the Ipopt solve with the design gradient; ``wedge`` and ``season`` all
  their OCP solves (plots, animation and worker start-up not included);
  ``shoot`` the shooting lap and its gradient (trace, compile and runs);
* ``total_wall_s``: the command end to end (loading, solves, plots, files).

Older names are kept with their meaning: ``wall_time_total_s`` in
``wedge.npz`` is the study up to its results file (= ``solve_wall_s``), in the
wedge's and the season's summaries the whole run (= ``total_wall_s``).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from typing import Any, Callable

from winglap import signals


class CLIError(Exception):
    """An error to report as one line on stderr."""


DESIGN_HELP = ("the wing design: 'baseline', a JSON file {name: value}, or name=value overrides of the "
               "baseline (default baseline; `winglap design show` lists the variables)")
TRACK_HELP = "bundled name, TUMFTM name or CSV path (`winglap track list`)"
ZONES_HELP = ("where the movable flap may open: auto (a Name.zones.csv beside the track's CSV, else the "
              "detected straights), detect, none, or a start_m,end_m CSV file (default auto; docs/active_aero.md)")


def _emit(args, obj: dict, human: Callable[[dict], str]) -> None:
    if getattr(args, "json", False):
        print(json.dumps(obj, default=_json_default))
    else:
        print(human(obj))


def _json_default(o: Any):
    import numpy as np

    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o)}")


def log(msg: str) -> None:
    """A progress line on stderr (none with ``--quiet``)."""
    from winglap.progress import note

    note(msg)


def _elapsed(args) -> float:
    """Seconds since the command started (``main``), for ``total_wall_s``."""
    return time.perf_counter() - getattr(args, "t_start", time.perf_counter())


def _one_line_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """Warnings (a track's width clipped, a design's missing keys, ...) as one line on stderr."""
    print(f"winglap: warning: {' '.join(str(message).split())}", file=sys.stderr, flush=True)


# -- aero ---------------------------------------------------------------
def cmd_aero(args) -> None:
    from winglap.aero import get_model

    model = get_model(args.model)
    theta = model.space.parse(args.design, strict=args.strict)
    s = model.summary(theta)
    if hasattr(model, "fit_report"):  # a fitted table (table:FILE.csv): its leave-one-out errors
        s["fit"] = model.fit_report()
    _emit(args, s, _aero_text)


def _aero_text(d: dict) -> str:
    if d.get("whole_car"):  # fixed: a whole car's aero as numbers, no wing
        return (f"car aero ({d['model']}): CLA = {d['CLA']:.4f} m^2, CDA = {d['CDA']:.4f} m^2, "
                f"front balance {d['balance']:.4f} (front share of the downforce), L/D = {d['L_over_D']:.2f}"
                "\n  (the whole car, given as numbers: no wing, no design)")
    text = (f"wing aero ({d['model']}): CLA = {d['CLA']:.4f} m^2, CDA = {d['CDA']:.6f} m^2, "
            f"x_CoP = {d['x_CoP']:.4f}, L/D = {d['L_over_D']:.2f}"
            "\n  (x_CoP: the centre of pressure aft of the mainplane leading edge, as a fraction of the "
            "wing's chord, the sum of the element chords for the lattice models)")
    el = d.get("elements")
    if el:  # models that know their stall (viscous)
        rows = [f"  {n:10s} CLA {c:.4f} m^2, stall margin {m:+.2f} deg, section cl_max {x:.3f}"
                for n, c, m, x in zip(el["names"], el["CLA"], el["stall_margin_deg"], el["cl_max"])]
        text += "\n" + "\n".join(rows) + ("\n  (stall margin: the section's angle of maximum lift less the "
                                          "highest effective angle along the element's span; < 0: stalled)")
    if d.get("fit"):
        from winglap.aero.table import report_text

        text += "\n" + report_text(d["fit"])
    return text


# -- car ----------------------------------------------------------------
def _car(args):
    """The car of a command: ``--car FILE`` loaded and validated, or None (the bundled car)."""
    path = getattr(args, "car", None)
    if path is None:
        return None
    from winglap.ocp.car.params import load_car

    return load_car(path)


def cmd_car_show(args) -> None:
    from winglap.ocp.car.params import DEFAULT_CAR, SCHEMA, as_car

    car = as_car(args.car)
    rows = [{"section": sp.section, "key": sp.key, "value": float(getattr(car, sp.key)), "unit": sp.unit,
             "low": sp.low, "high": sp.high, "meaning": sp.doc} for sp in SCHEMA]
    _emit(args, {"file": str(args.car or DEFAULT_CAR), "parameters": rows}, _car_text)


def _car_text(d: dict) -> str:
    lines = [f"car parameters from {d['file']}",
             f"{'section':12s} {'key':22s} {'value':>12s} {'unit':8s} {'range':>20s}  meaning and source"]
    for r in d["parameters"]:
        rng = f"[{r['low']:g}, {r['high']:g}]"
        lines.append(f"{r['section']:12s} {r['key']:22s} {r['value']:12g} {r['unit']:8s} {rng:>20s}  {r['meaning']}")
    lines.append("the wing's aero is not here: it comes from the wing design and the aero model (--aero)")
    return "\n".join(lines)


def cmd_car_init(args) -> None:
    import shutil
    from pathlib import Path

    from winglap.ocp.car.params import DEFAULT_CAR

    dest = Path(args.file)
    if dest.exists() and not args.force:
        raise CLIError(f"{dest} exists; --force replaces it")
    if dest.parent and not dest.parent.exists():
        raise CLIError(f"folder {dest.parent} does not exist")
    shutil.copyfile(DEFAULT_CAR, dest)
    _emit(args, {"written": str(dest), "from": str(DEFAULT_CAR)},
          lambda d: f"wrote {d['written']} (the bundled car; edit it and pass it as --car {d['written']})")


# -- design -------------------------------------------------------------
def cmd_design_show(args) -> None:
    from winglap.aero import REAR_WING

    sp = REAR_WING
    theta = sp.parse(args.design, strict=args.strict)
    z = sp.normalise(theta)
    rows = [{"name": v.name, "unit": v.unit, "low": v.low, "baseline": v.base, "high": v.high,
             "value": float(t), "normalised": float(zz), "meaning": v.doc}
            for v, t, zz in zip(sp.variables, theta, z)]
    _emit(args, {"variables": rows}, _design_text)


def _design_text(d: dict) -> str:
    head = f"{'variable':28s} {'unit':5s} {'low':>8s} {'baseline':>9s} {'high':>8s} {'value':>9s}  position  meaning"
    lines = [head]
    for r in d["variables"]:
        pos = round(10 * r["normalised"])
        bar = "[" + "-" * pos + "|" + "-" * (10 - pos) + "]"
        lines.append(f"{r['name']:28s} {r['unit']:5s} {r['low']:8g} {r['baseline']:9g} {r['high']:8g} "
                     f"{r['value']:9g}  {bar}  {r['meaning']}")
    lines.append("position: the value between the bounds ([|----------]: on the lower bound)")
    return "\n".join(lines)


# -- geometry -----------------------------------------------------------
def cmd_geometry(args) -> None:
    from winglap.aero import REAR_WING
    from winglap.aero.cad import export_geometry, geometry_text

    theta = REAR_WING.parse(args.design, strict=args.strict)
    r = export_geometry(theta, step=args.step, stl=args.stl, binary=not args.ascii)
    r["total_wall_s"] = _elapsed(args)
    _emit(args, r, geometry_text)


# -- tracks -------------------------------------------------------------
def cmd_track_list(args) -> None:
    from winglap.tracks import bundled_names, tumftm_names

    obj = {"bundled": bundled_names(), "downloadable": tumftm_names()}
    _emit(args, obj, lambda d: "bundled tracks:\n  " + "\n  ".join(d["bundled"])
          + "\ndownloadable on request (TUMFTM racetrack-database):\n  " + ", ".join(d["downloadable"])
          + "\nor give a path to a CSV file '# x_m,y_m,w_tr_right_m,w_tr_left_m'")


def cmd_track_show(args) -> None:
    from winglap.tracks import load_track

    from winglap.tracks.zones import zones_for

    tr = load_track(args.track)
    zones, zones_from = zones_for(tr, args.zones)
    obj = {
        "name": tr.name,
        "length_m": tr.length,
        "closure_error_m": tr.closure_error_m,
        "min_radius_m": tr.min_radius_m,
        "n_points": tr.n_points,
        "zones": [z.as_dict(tr.length) for z in zones],
        "zones_from": zones_from,
    }

    def text(d):
        head = (f"track {d['name']}: length {d['length_m']:.2f} m, {d['n_points']} points, "
                f"closure error {d['closure_error_m']:.2e} m, tightest radius {d['min_radius_m']:.1f} m")
        where = {"detected": "detected straights", "none": "none asked for"}.get(d["zones_from"], d["zones_from"])
        rows = [f"  {i + 1}: s = {z['start_m']:.0f} to {z['end_m']:.0f} m ({z['length_m']:.0f} m)"
                + (", across the start/finish line" if z["end_m"] < z["start_m"] else "")
                for i, z in enumerate(d["zones"])]
        return "\n".join([head, f"flap activation zones ({where}): {len(rows) or 'none'}"] + rows)

    _emit(args, obj, text)


# -- solve ----------------------------------------------------------------
def _writable_dir(path: str):
    """``path`` as a folder that exists and can be written, checked before any work is done."""
    import os
    import tempfile
    from pathlib import Path

    out = Path(path)
    try:
        out.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=out, prefix=".winglap-write-test-")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise CLIError(f"cannot write to --out {path}: {exc.strerror or exc}") from None
    return out


def cmd_solve(args) -> None:
    from winglap.aero import get_model
    from winglap.tracks import load_track

    from winglap.ocp.solver.lap import LapOCP

    if args.active_aero:
        return _solve_active(args)
    given = [o for o, v in (("--zones", args.zones), ("--flap-open-deg", args.flap_open_deg),
                            ("--actuation-s", args.actuation_s), ("--close-on-brake", args.close_on_brake))
             if v is not None]
    if given:
        verb = "applies" if len(given) == 1 else "apply"
        raise CLIError(f"{', '.join(given)} only {verb} with --active-aero (the movable flap)")
    out = _writable_dir(args.out) if args.out else None  # before the solve, not after it
    model = get_model(args.aero)
    theta = model.space.parse(args.design, strict=args.strict)
    car = _car(args)
    track = load_track(args.track)
    from winglap.progress import ticking

    log(f"winglap solve: {track.name} ({track.length:.0f} m), ds = {args.ds} m, aero {model.name}"
        + (f", car {args.car}" if args.car else ""))
    t0 = time.perf_counter()
    if args.fallback and not args.compiled:
        raise CLIError("--fallback only applies with --compiled")
    if args.compiled:
        from winglap.ocp.solver.compiled import compiled_ocp

        log("  the compiled NLP: from the cache, or generated and compiled with $CC (tens of seconds the "
            "first time for a track, grid, car and aero model)")
        with ticking("  compiled NLP (cache or C build)"):
            ocp = compiled_ocp(track, ds=args.ds, model=model, car=car, fallback=args.fallback)
        if ocp.compiled:
            lib = ocp.library
            log(f"  compiled NLP: {lib.path} "
                f"({'cached' if lib.cached else f'built in {lib.generate_s + lib.compile_s:.1f} s'})")
    else:
        ocp = LapOCP(track, ds=args.ds, model=model, car=car)
    with ticking("  solving the lap (Ipopt)"):
        res = ocp.solve(theta)
    res.solve_wall_s = time.perf_counter() - t0  # the NLP build (or compiled load) + the solve + the gradient
    obj = res.summary()
    obj["dT_dtheta_units"] = _gradient_units(model.space)
    obj["build_wall_s"] = float(ocp.build_s)
    obj["compiled"] = bool(getattr(ocp, "compiled", False))
    if out is not None:
        from winglap.studies.lap_plots import plot_all  # matplotlib: only for the plots (0.7 s)

        res.save(out / "lap.npz")
        plots = plot_all(res, track, out)
        obj["files"] = {"result": str(out / "lap.npz"), "summary": str(out / "lap.json"),
                        **{k: str(v) for k, v in plots.items()}}
    _finish_lap(args, obj, out, "lap.npz, lap.json", len(plots) if out is not None else 0, _solve_text)


def _finish_lap(args, obj: dict, out, files: str, n_plots: int, text) -> None:
    """The end of ``solve`` (with or without the flap): the end-to-end time into the summary (one
    number: lap.json and stdout say the same), lap.json written to ``out`` (None: nothing written),
    a line on what was written (``files``, and ``n_plots`` plots), the summary printed."""
    obj["total_wall_s"] = _elapsed(args)
    if out is not None:
        (out / "lap.json").write_text(json.dumps(obj, indent=2, default=_json_default))
        log(f"wrote {out}/{files} and {n_plots} plots")
    else:
        log(f"no files written (--out DIR writes {files} and the plots)")
    _emit(args, obj, text)


def _solve_text(d: dict) -> str:
    lines = [
        f"{d['track']}: lap time {d['lap_time_s']:.3f} s  (aero {d['aero_model']}, ds {d['ds_m']:.2f} m, "
        f"{d['n_nodes']} nodes)",
        f"Ipopt {d['status']} in {d['iterations']} iterations"
        + (f" ({d['cold_attempts']} cold guesses {'raced on two cores' if d.get('cold_raced') else 'tried'})"
           if d.get("cold_attempts", 1) > 1 else "")
        + f"; top speed {d['v_max_kmh']:.1f} km/h",
        f"car CLA {d['car_aero']['CLA']:.3f} m^2, CDA {d['car_aero']['CDA']:.3f} m^2, "
        f"front balance {d['car_aero']['beta_f']:.4f}",
    ]
    if d["dT_dtheta"] is None:  # a model without a design (fixed:): no gradient, not a gradient of zeros
        lines.append(f"no design: {d['dT_dtheta_absent']}")
    else:
        lines.append("design gradient dT/dtheta (from the NLP multipliers):")
    units = d["dT_dtheta_units"]
    for name, g in (d["dT_dtheta"] or {}).items():
        lines.append(f"  {name:28s} {g:+.6f} {units[name]:6s} (at {d['design'][name]:g})")
    lines.append(f"solve time {d['solve_wall_s']:.2f} s (the NLP build {d['build_wall_s']:.2f} s of it), "
                 f"end to end {d['total_wall_s']:.2f} s")
    if "files" in d:
        lines.append("files: " + ", ".join(d["files"].values()))
    return "\n".join(lines)


def _solve_active(args) -> None:
    """``winglap solve --active-aero``: the lap with the movable flap and the fixed lap of the same
    local optimum (:meth:`~winglap.ocp.active.lap.ActiveLapOCP.solve` with ``fixed=True``: the flap
    held closed, warm-started from the lap with the flap)."""
    from winglap.aero import get_model
    from winglap.aero.active import OPENING_NAME, ActiveWing
    from winglap.progress import ticking
    from winglap.tracks import load_track
    from winglap.tracks.zones import zones_for

    from winglap.ocp.active.lap import ActiveLapOCP

    if args.compiled or args.fallback:
        raise CLIError("--compiled and --fallback do not apply with --active-aero (the active NLP is not compiled)")
    if args.actuation_s is not None and not args.actuation_s > 0:
        raise CLIError(f"--actuation-s {args.actuation_s:g}: the flap's closed-to-open time must be above 0 s")
    out = _writable_dir(args.out) if args.out else None  # before the solve, not after it
    _refuse_no_design(args.aero, "the movable flap is the top flap of the wing design, there is none")
    wing = ActiveWing(get_model(args.aero))  # a model without flap geometry: ActiveAeroError, one line
    space = wing.space
    theta = space.parse(args.design, strict=args.strict)
    i_open = space.index(OPENING_NAME)
    if args.flap_open_deg is not None:
        var = space.variables[i_open]
        if not var.low <= args.flap_open_deg <= var.high:
            raise CLIError(f"--flap-open-deg {args.flap_open_deg:g} is outside [{var.low:g}, {var.high:g}] deg "
                           f"(the bound is the regulations' {wing.gap_mm:g} mm slot gap on the largest wing of "
                           "the design box; docs/active_aero.md)")
        theta[i_open] = args.flap_open_deg
    wing.open_state(theta)  # outside the model's validity: OpenStateError, one line, before any solve
    car = _car(args)
    track = load_track(args.track)
    zones, zones_from = zones_for(track, "auto" if args.zones is None else args.zones)
    from winglap.ocp.car.params import as_car

    car_p = as_car(car)
    t_act = car_p.flap_actuation_s if args.actuation_s is None else float(args.actuation_s)
    brake = True if args.close_on_brake else car_p.flap_close_on_brake
    log(f"winglap solve --active-aero: {track.name} ({track.length:.0f} m), ds = {args.ds} m, aero {wing.name}, "
        f"opening {theta[i_open]:g} deg, {len(zones)} zone(s) ({zones_from}), actuation {t_act:g} s"
        + (", closing when braking" if brake else "") + (f", car {args.car}" if args.car else ""))
    t0 = time.perf_counter()
    ocp = ActiveLapOCP(track, ds=args.ds, model=wing.model, car=car_p, zones=zones, t_act=t_act,
                       close_when_braking=brake)
    with ticking("  solving the lap with the flap, then the fixed lap from it (Ipopt)"):
        res = ocp.solve(theta, fixed=True)
    solve_wall = time.perf_counter() - t0
    obj = _active_summary(res, space, zones_from, solve_wall, ocp.build_s)
    obj["t_act_from"] = "command line" if args.actuation_s is not None else "car file"
    obj["close_when_braking_from"] = "command line" if args.close_on_brake else "car file"
    if out is not None:
        from winglap.studies.lap_plots import plot_active_all

        files = {"result": str(res.save(out / "lap.npz")), "summary": str(out / "lap.json")}
        if res.fixed is not None:
            files["fixed_result"] = str(res.fixed.save(out / "fixed_lap.npz"))
        plots = plot_active_all(res, track, out, space)
        obj["files"] = {**files, **{k: str(v) for k, v in plots.items()}}
    written = "lap.npz, lap.json" + (", fixed_lap.npz" if res.fixed is not None else "")
    _finish_lap(args, obj, out, written if out is not None else "lap.npz, fixed_lap.npz, lap.json",
                len(plots) if out is not None else 0, _active_text)


def _active_summary(res, space, zones_from: str, solve_wall: float, build_wall: float) -> dict:
    """The JSON object of ``solve --active-aero`` (keys in docs/active_aero.md)."""
    import numpy as np

    from winglap.aero.active import OPENING_NAME

    fixed = res.fixed_lap_time
    return {
        "active_aero": True,
        "track": res.track, "aero_model": res.model, "ds_m": res.ds, "n_nodes": res.n_nodes,
        "lap_time_s": res.lap_time, "fixed_lap_time_s": fixed,
        "gain_s": None if fixed is None else fixed - res.lap_time,
        "v_max_kmh": res.v_max_kmh, "fixed_v_max_kmh": res.fixed_v_max_kmh,
        "v_max_gain_kmh": None if res.fixed_v_max_kmh is None else res.v_max_kmh - res.fixed_v_max_kmh,
        "open_m": [list(iv) for iv in res.open_intervals()],
        "zones": res.zones, "zones_from": zones_from,
        "flap_open_deg": float(res.design[space.index(OPENING_NAME)]),
        "wing": res.wing, "car_aero": res.car_aero,
        "t_act_s": res.t_act, "close_when_braking": res.close_when_braking,
        "max_mode_rate_per_s": res.max_mode_rate(),
        "status": res.status, "iterations": res.iterations, "attempts": res.attempts,
        "design": dict(zip(res.design_names, res.design.tolist())),
        "dT_dtheta": dict(zip(res.design_names, res.dT_dtheta.tolist())),
        "dT_dtheta_units": _gradient_units(space),
        "fixed_dT_dtheta": None if res.fixed_dT_dtheta is None
        else dict(zip(res.design_names, np.asarray(res.fixed_dT_dtheta).tolist())),
        "solve_wall_s": solve_wall, "build_wall_s": build_wall,
    }


def _active_text(d: dict) -> str:
    from winglap.ocp.active.lap import FIXED_FROM_ACTIVE

    c, o = d["car_aero"]["closed"], d["car_aero"]["open"]
    wc, wo = d["wing"]["closed"], d["wing"]["open"]
    if d["fixed_lap_time_s"] is None:
        head = [f"{d['track']}: lap time {d['lap_time_s']:.3f} s with the movable flap (no fixed lap of the same "
                "local optimum: the fixed-wing solve warm from it did not converge)"]
    else:
        head = [f"{d['track']}: lap time {d['fixed_lap_time_s']:.3f} s with the flap fixed closed, "
                f"{d['lap_time_s']:.3f} s with the movable flap: {1e3 * d['gain_s']:.1f} ms faster",
                f"top speed {d['fixed_v_max_kmh']:.1f} -> {d['v_max_kmh']:.1f} km/h "
                f"({d['v_max_gain_kmh']:+.1f} km/h)"]
    zones = ", ".join(f"{z['start_m']:.0f}-{z['end_m']:.0f} m" for z in d["zones"]) or "none"
    opened = ", ".join(f"{a:.0f}-{b:.0f} m" for a, b in d["open_m"]) or "nowhere"
    lines = head + [
        f"  (aero {d['aero_model']}, ds {d['ds_m']:.2f} m, {d['n_nodes']} nodes; Ipopt {d['status']}, "
        f"{d['iterations']} iterations" + "".join(f", the fixed lap {a['iterations']} more" for a in d["attempts"]
                                                  if a.get("phase") == FIXED_FROM_ACTIVE) + ")",
        f"activation zones ({d['zones_from']}): {zones}",
        f"the flap opens (mode > 0.5) at s = {opened}",
        f"opening {d['flap_open_deg']:g} deg; actuation {d['t_act_s']:g} s closed to open ({d['t_act_from']})"
        + f"; closes when braking: {'yes' if d['close_when_braking'] else 'no'} ({d['close_when_braking_from']})",
        f"wing closed CLA {wc['CLA']:.4f} m^2, CDA {wc['CDA']:.4f} m^2; open CLA {wo['CLA']:.4f} m^2, "
        f"CDA {wo['CDA']:.4f} m^2",
        f"car  closed CLA {c['CLA']:.4f} m^2, CDA {c['CDA']:.4f} m^2; open CLA {o['CLA']:.4f} m^2, "
        f"CDA {o['CDA']:.4f} m^2",
        "design gradient dT/dtheta of the lap with the flap (from the NLP multipliers, 16 variables):",
    ]
    units = d["dT_dtheta_units"]
    lines += [f"  {k:28s} {g:+.6f} {units[k]:6s} (at {d['design'][k]:g})" for k, g in d["dT_dtheta"].items()]
    lines.append(f"solve time {d['solve_wall_s']:.2f} s (the NLP builds {d['build_wall_s']:.2f} s of it), "
                 f"end to end {d['total_wall_s']:.2f} s")
    if "files" in d:
        lines.append("files: " + ", ".join(d["files"].values()))
    return "\n".join(lines)


def _gradient_units(space) -> dict[str, str]:
    """The unit of dT/dtheta per design variable: s/m, s/deg, s/mm, s/- (dimensionless), from the
    variable's unit (:mod:`winglap.aero.design`)."""
    return {n: f"s/{u}" for n, u in zip(space.names, space.units)}


# -- wedge ----------------------------------------------------------------
def _refuse_no_design(spec, why: str) -> None:
    """CLIError for an aero model without a design (``fixed:``), which the command cannot use."""
    if isinstance(spec, str) and spec.startswith("fixed:"):
        raise CLIError(f"aero model {spec} is a whole car's aero given as numbers, with no design: {why} "
                       f"(`winglap solve --aero fixed:...` gives its lap)")


def cmd_wedge(args) -> None:
    from winglap.studies.wedge.study import run_wedge, table

    _refuse_no_design(args.aero, "wedge optimises the wing design, there is none to optimise")
    if args.active_aero:
        from winglap.studies.wedge.active import run_active_wedge, table as active_table

        s = run_active_wedge(args.track, args.out, ds=args.ds, model=args.aero, max_solves=args.max_solves,
                             resume=args.resume, animation=not args.no_animation, car=_car(args),
                             zones=args.wedge_zones or "auto", start=args.start)
        _emit(args, s, active_table)
        return
    if args.wedge_zones is not None:
        raise CLIError("--zones only applies with --active-aero (the movable flap)")
    s = run_wedge(args.track, args.out, ds=args.ds, model=args.aero, max_solves=args.max_solves,
                  resume=args.resume, animation=not args.no_animation, car=_car(args), start=args.start)
    _emit(args, s, table)


# -- shoot ----------------------------------------------------------------
def cmd_shoot(args) -> None:
    import numpy as np

    from winglap.aero import get_model
    from winglap.ocp.shooting.summary import shoot_summary
    from winglap.ocp.solver.lap import LapOCP
    from winglap.progress import ticking
    from winglap.tracks import load_track

    _refuse_no_design(args.aero, "shoot simulates a wing design and differentiates the lap in it")
    model = get_model(args.aero)
    theta = model.space.parse(args.design, strict=args.strict)
    car = _car(args)
    track = load_track(args.track)
    kind = args.reference.lower()
    if kind == "center":
        kind = "centre"
    reference: Any = kind
    ocp = None  # the OCP lap the summary compares with
    if kind.endswith(".npz"):
        from winglap.ocp.solver.results import LapResult

        try:
            reference = LapResult.load(args.reference)
        except (OSError, ValueError, KeyError) as exc:
            raise CLIError(f"--reference {args.reference}: not a lap result written by solve --out ({exc})") from None
        same = (reference.track == track.name and reference.model == model.name
                and np.shape(reference.design) == np.shape(theta) and np.allclose(reference.design, theta))
        if same and not args.no_ocp:  # the file is the OCP's lap at this design: no solve needed
            ocp = {"lap_time_s": float(reference.lap_time), "ds_m": float(reference.ds),
                   "source": f"from {args.reference}", "solve_wall_s": 0.0}
        line = (f"the racing line of {args.reference} (an OCP lap on {reference.track} at "
                + ("this design" if same else "another design") + ")")
    elif kind in ("centre", "ocp"):
        line = ("the track's centre line (the middle of the track, not a racing line)" if kind == "centre"
                else f"the OCP's racing line at this design (ds {args.ocp_ds:g} m)")
    else:
        raise CLIError(f"--reference {args.reference!r}: use centre, ocp or a lap.npz written by solve --out")
    if kind == "ocp" or (ocp is None and not args.no_ocp):
        log(f"winglap shoot: the OCP's minimum-time lap on {track.name} at this design (ds {args.ocp_ds:g} m, one "
            "solve): " + ("the line the driver follows, and the comparison" if kind == "ocp"
                          else "the comparison only; --no-ocp skips it"))
        t = time.perf_counter()
        with ticking("  OCP lap (Ipopt)"):
            res = LapOCP(track, args.ocp_ds, model, car).solve(theta)
        ocp = {"lap_time_s": float(res.lap_time), "ds_m": float(res.ds), "source": "solved here",
               "solve_wall_s": time.perf_counter() - t}
        if kind == "ocp":
            reference = res
    log(f"winglap shoot: {track.name}, JAX forward shooting, the driver following {line}; the first call "
        "traces and compiles (JAX keeps the compiled lap on disk, so a later call is faster)")
    t = time.perf_counter()
    with ticking("  shooting lap (JAX trace, compile and run)"):
        d = shoot_summary(track, theta, reference=reference, model=model, car=car)
    d["solve_wall_s"] = time.perf_counter() - t
    d["driver_line"] = line
    from winglap.ocp.shooting.settings import Driver

    drv = Driver()  # shoot_summary's driver
    d["driver"] = (f"a simulated driver: pure-pursuit steering onto the line, target speeds from "
                   f"{100 * drv.friction_margin:.0f} % of the tyres' peak grip, friction-ellipse use at most "
                   f"{100 * drv.ellipse_max:.0f} % (traction control and ABS)")
    d["dT_dtheta_units"] = _gradient_units(model.space)
    if ocp is not None:
        d.update(ocp_lap_time_s=ocp["lap_time_s"], ocp_ds_m=ocp["ds_m"], ocp_source=ocp["source"],
                 ocp_solve_wall_s=ocp["solve_wall_s"], gap_to_ocp_s=d["lap_time_s"] - ocp["lap_time_s"],
                 gap_to_ocp_pct=100.0 * (d["lap_time_s"] / ocp["lap_time_s"] - 1.0))
    else:
        d.update(ocp_lap_time_s=None, ocp_ds_m=None, ocp_source=None, ocp_solve_wall_s=0.0, gap_to_ocp_s=None,
                 gap_to_ocp_pct=None)
        d["ocp_absent"] = (f"not solved (--no-ocp); `winglap solve --track {args.track}` at this design gives "
                           "it, or drop --no-ocp")
    d["total_wall_s"] = _elapsed(args)
    _emit(args, d, _shoot_text)


def _shoot_text(d: dict) -> str:
    lines = [f"{d['track']}: shooting lap time {d['lap_time_s']:.3f} s (aero {d['aero_model']}): "
             f"the driver follows {d['driver_line']}",
             f"  ({d['driver']}; on track: {'yes' if d['on_track'] else 'no'}, smallest margin to the edge "
             f"{d['min_margin_m']:.2f} m)"]
    if d["ocp_lap_time_s"] is not None:
        gap = d["gap_to_ocp_s"]
        lines.append(f"the OCP's minimum-time lap at this design: {d['ocp_lap_time_s']:.3f} s (ds {d['ocp_ds_m']:.2f} m, "
                     f"{d['ocp_source']}); the shooting lap is {abs(gap):.3f} s ({abs(d['gap_to_ocp_pct']):.1f} %) "
                     f"{'slower' if gap >= 0 else 'faster'} (the OCP's line and controls are the optimal ones)")
    else:
        lines.append(f"the OCP's lap: {d['ocp_absent']}")
    lines.append("design gradient dT/dtheta of the shooting lap (jax.grad):")
    units = d["dT_dtheta_units"]
    lines += [f"  {k:28s} {v:+.6f} {units[k]:6s} (at {d['design'][k]:g})" for k, v in d["dT_dtheta"].items()]
    lines.append(f"solve time {d['solve_wall_s']:.1f} s (the shooting lap: trace and compile "
                 f"{d['compile_s']:.1f} s, one run {d['run_s']:.2f} s)"
                 + (f", the OCP solve {d['ocp_solve_wall_s']:.1f} s" if d["ocp_solve_wall_s"] else "")
                 + f"; end to end {d['total_wall_s']:.1f} s")
    return "\n".join(lines)


# -- season ---------------------------------------------------------------
def cmd_season(args) -> None:
    from winglap.studies.season.study import run_from_args, table

    _refuse_no_design(args.aero, "season optimises one wing design for several tracks, there is none")
    _emit(args, run_from_args(args), table)


# -- cfd -------------------------------------------------------------------
def cmd_cfd(args) -> None:
    from winglap.aero import REAR_WING
    from winglap.aero.cfd.run import run_design

    if args.cores < 1:
        raise CLIError(f"--cores {args.cores}: need at least 1")
    theta = REAR_WING.parse(args.design, strict=args.strict)
    r = run_design(theta, mesh=args.mesh, out=args.out, cores=args.cores, progress=log)
    r["total_wall_s"] = _elapsed(args)
    _emit(args, r, _cfd_text)


def _cfd_text(r: dict) -> str:
    rows = [f"  {'':10s} {'cl':>8s} {'cd':>9s} {'cm':>8s}"]
    for name, e in r["elements"].items():
        rows.append(f"  {name:10s} {e['cl']:8.4f} {e['cd']:9.5f} {e['cm']:8.4f}")
    rows.append(f"  {'total':10s} {r['cl']:8.4f} {r['cd']:9.5f} {r['cm']:8.4f}")
    yp = ", ".join(f"{k} {v['max']:.2f} / {v['average']:.2f}" for k, v in r["y_plus"].items() if k != "ground")
    res = ", ".join(f"{k} {v:.1e}" for k, v in r["final_residuals"].items())
    return "\n".join([
        f"section CFD (simpleFoam, k-omega SST) of the root section, mesh {r['mesh']} ({r['cells']} cells), "
        f"Re {r['reynolds']:.3g} on c = {r['c_ref_m']:.3f} m, V {r['speed_m_s']:g} m/s, ground {r['ground_z_m']:.2f} m "
        f"below the mainplane's leading edge",
        *rows,
        "  (cl: downforce; cm about the mainplane's quarter chord, nose-up (more incidence) positive; "
        "per unit span on the mainplane chord)",
        f"converged after {r['iterations']} iterations; final residuals {res}",
        f"y+ of the first cells (max / average): {yp}",
        f"solve_wall_s {r['solve_wall_s']:.1f} ({r['cores']} core(s)), mesh {r['mesh_wall_s']:.1f} s, "
        f"total_wall_s {r['total_wall_s']:.1f}" + ("  (cached: the finished run was reused)" if r["cached"] else ""),
        f"case folder {r['case']}; plots {', '.join(r.get('plots', {}).values())}",
    ])


# -- export-c -------------------------------------------------------------
def cmd_export_c(args) -> None:
    from winglap.ocp.export_c.command import export_c, export_summary, export_text

    models = [m.strip() for m in args.models.split(",") if m.strip()]
    for m in [args.aero, *models]:
        _refuse_no_design(m, "the C export is of wing-design functions and an NLP in the design")
    written = export_c(args.out, track=args.track, ds=args.ds, models=models, car=_car(args), nlp_model=args.aero,
                       nlp=not args.no_nlp)
    _emit(args, export_summary(written), lambda d: export_text(d) + (
        f"\nthe C example links it: make -C examples/c EXPORT={args.out}  (from the root of a winglap checkout; "
        "docs/export_c.md)"))


# -- parser ---------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    from winglap import __version__
    from winglap.aero.defaults import DEFAULT_LAP_MODEL, MODEL_NAMES
    from winglap.studies.season.options import add_arguments as season_arguments

    models = ", ".join(MODEL_NAMES)
    aero_help = (f"aero model: {models}, table:FILE.csv (a fit of your own wing table, docs/table_aero.md), "
                 f"fixed:CLA=..,CDA=..,balance=.. (a whole car's aero as numbers, no wing design), "
                 f"or external:module:function[:jacobian] (your Python wing "
                 f"solver, docs/external_solver.md); default {DEFAULT_LAP_MODEL}")
    ds_help = "grid step along the track [m] (default 2.0)"
    p = argparse.ArgumentParser(prog="winglap", description="Lap-time-optimal rear-wing design: the wing "
                                "that makes the car fastest around a lap, with the lap-time gradient.")
    p.add_argument("--version", action="version", version=f"winglap {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def common(sp):
        sp.add_argument("--json", action="store_true",
                        help="print one JSON object on stdout (default: a readable summary)")
        sp.add_argument("--quiet", action="store_true",
                        help="no progress on stderr, neither bars nor progress lines (default: progress lines, "
                             "and tqdm bars when stderr is a terminal); warnings and errors are still printed")

    def linear_solver_arg(sp):
        sp.add_argument("--linear-solver", choices=("levelkkt", "mumps"), default=None,
                        help="the factorisation of Ipopt's KKT systems: levelkkt, winglap's level-set LDL^T "
                             "(about twice as fast on laps; compiled with $CC once, MUMPS without a "
                             "compiler), or mumps, Ipopt's own (default: $WINGLAP_LINEAR_SOLVER, else "
                             "levelkkt; docs/solver.md)")

    def track_arg(sp, **kw):
        sp.add_argument("--track", metavar="T", help=TRACK_HELP, **kw)

    def design_arg(sp):
        sp.add_argument("--design", nargs="+", default=None, metavar="D", help=DESIGN_HELP)
        sp.add_argument("--strict", action="store_true",
                        help="refuse a design file that leaves variables out (default: they take the "
                             "baseline, said on stderr)")

    a = sub.add_parser("aero", help="wing aero (CLA, CDA, x_CoP, L/D) of a design")
    design_arg(a)
    a.add_argument("--aero", "--model", dest="model", default=DEFAULT_LAP_MODEL, metavar="MODEL",
                   help=aero_help + " (--model is the same option)")
    common(a)
    a.set_defaults(func=cmd_aero)

    car_help = "car parameter file (TOML; default: the bundled F1 2022 car; `winglap car init FILE` writes one)"

    ca = sub.add_parser("car", help="the car's parameters: show them, or write a car file to edit")
    csub = ca.add_subparsers(dest="car_command", required=True, metavar="{show,init}")
    cs = csub.add_parser("show", help="every car parameter with its value, unit, plausible range and source")
    cs.add_argument("--car", default=None, metavar="FILE.toml", help=car_help)
    common(cs)
    cs.set_defaults(func=cmd_car_show)
    ci = csub.add_parser("init", help="write the bundled car file to FILE, as a starting point for your car")
    ci.add_argument("file", metavar="FILE.toml", help="where to write it (its folder must exist)")
    ci.add_argument("--force", action="store_true", help="replace FILE if it exists (default: refuse)")
    common(ci)
    ci.set_defaults(func=cmd_car_init)

    de = sub.add_parser("design", help="the design space: variables, units, bounds, baseline")
    dsub = de.add_subparsers(dest="design_command", required=True, metavar="{show}")
    dsh = dsub.add_parser("show", help="every design variable with unit, bounds and baseline, and a design's values")
    design_arg(dsh)
    common(dsh)
    dsh.set_defaults(func=cmd_design_show)

    ge = sub.add_parser("geometry", help="the wing's 3-D geometry as STEP (CAD solids, needs gmsh) and STL",
                        description="The rear wing of a design (mainplane, flap1, flap2 with the Gurney, two "
                        "endplates) in the car frame (x aft from the root leading edge of the mainplane, y right, z up "
                        "from the ground), metres. Both files come from the same sections (aero/geometry.py): the "
                        "STEP holds five OpenCASCADE solids lofted through them by gmsh; the STL the triangulated "
                        "lofts of the numpy writer (no gmsh needed). This is the STL export command; there is no "
                        "other. docs/geometry.md.")
    design_arg(ge)
    ge.add_argument("--step", default=None, metavar="FILE",
                    help="write the five solids as STEP (needs gmsh: pip install 'winglap[cfd]'; default: no "
                         "STEP file, the summary only)")
    ge.add_argument("--stl", default=None, metavar="FILE",
                    help="write the five closed shells as STL (binary; --ascii: ASCII, one solid per body; "
                         "default: no STL file)")
    ge.add_argument("--ascii", action="store_true", help="with --stl, an ASCII STL (default binary)")
    common(ge)
    ge.set_defaults(func=cmd_geometry)

    t = sub.add_parser("track", help="bundled and imported tracks")
    tsub = t.add_subparsers(dest="track_command", required=True, metavar="{list,show}")
    tl = tsub.add_parser("list", help="bundled and downloadable track names")
    common(tl)
    tl.set_defaults(func=cmd_track_list)
    ts = tsub.add_parser("show", help="length, closure error, tightest radius and flap activation zones of one track")
    ts.add_argument("track", metavar="T", help=TRACK_HELP)
    ts.add_argument("--zones", default="auto", metavar="Z",
                    help=ZONES_HELP)
    common(ts)
    ts.set_defaults(func=cmd_track_show)

    so = sub.add_parser("solve", help="minimum-time lap at one design, with dT/dtheta")
    track_arg(so, required=True)
    design_arg(so)
    so.add_argument("--ds", type=float, default=2.0, help=ds_help)
    so.add_argument("--aero", default=DEFAULT_LAP_MODEL, metavar="MODEL", help=aero_help)
    so.add_argument("--out", default=None, metavar="DIR",
                    help="write lap.npz, lap.json and the plots here (default: write nothing)")
    common(so)
    so.add_argument("--compiled", action="store_true",
                    help="solve with the NLP compiled to C ($CC, default gcc; cached, the first build takes "
                         "tens of seconds; default: CasADi's virtual machine, no compiler)")
    so.add_argument("--fallback", action="store_true",
                    help="with --compiled: if the C compiler is missing or fails, solve uncompiled "
                         "(default: an error)")
    so.add_argument("--car", default=None, metavar="FILE.toml", help=car_help)
    linear_solver_arg(so)
    so.add_argument("--active-aero", action="store_true",
                    help="the movable top flap (DRS) as a control of the lap: the lap with and without it, "
                         "where it opens, the 16-variable gradient (default: the fixed wing; docs/active_aero.md)")
    so.add_argument("--zones", default=None, metavar="Z",
                    help="with --active-aero, " + ZONES_HELP)
    so.add_argument("--flap-open-deg", type=float, default=None, metavar="X",
                    help="with --active-aero, the flap's opening angle [deg] (default: the design's "
                         "flap2_open_deg, 6 at the baseline); refused beyond the regulations' bound or the "
                         "aero model's validity")
    so.add_argument("--actuation-s", type=float, default=None, metavar="T",
                    help="with --active-aero, the flap's closed-to-open time [s] (default: the car file's "
                         "[active_aero] flap_actuation_s, 0.4 in the bundled car)")
    so.add_argument("--close-on-brake", action="store_true", default=None,
                    help="with --active-aero, the flap closes as the driver brakes (default: the car file's "
                         "[active_aero] flap_close_on_brake, off in the bundled car)")
    so.set_defaults(func=cmd_solve)

    we = sub.add_parser("wedge", help="L/D-max wing versus lap-time-optimal wing (the main study)")
    track_arg(we, required=True)
    we.add_argument("--out", default="wedge-out", metavar="DIR",
                    help="folder for wedge.npz, history.json, plots and animation (default wedge-out)")
    we.add_argument("--ds", type=float, default=2.0, help=ds_help)
    we.add_argument("--aero", default=DEFAULT_LAP_MODEL, metavar="MODEL",
                    help=f"aero model with second derivatives: {models} or table:FILE.csv "
                         f"(default {DEFAULT_LAP_MODEL})")
    we.add_argument("--max-solves", type=int, default=25, metavar="N",
                    help="outer-loop OCP solves at most, a resumed history's included (default 25)")
    we.add_argument("--resume", action="store_true",
                    help="continue from DIR/history.json, redoing no finished solve (default: start afresh)")
    we.add_argument("--no-animation", action="store_true",
                    help="skip the MP4/GIF animation (default: render it, tens of seconds, its progress on "
                         "stderr)")
    we.add_argument("--start", choices=("auto", "coarse", "baseline"), default="auto",
                    help="where the lap-time loop starts: coarse, at the design optimised together with "
                         "the lap on an 8 m grid (one NLP); baseline, at the baseline wing; auto, coarse "
                         "for seed, seed-incar and table: models, baseline for vlm and viscous (default "
                         "auto; docs/studies.md)")
    we.add_argument("--active-aero", action="store_true",
                    help="the wing with the movable top flap too: the lap-optimal wing on 16 variables (the "
                         "opening angle the 16th) beside the fixed-wing optimum and the L/D-max wing, each "
                         "with and without the flap; the fixed-wing wedge's files in DIR/fixed/ "
                         "(docs/active_aero.md; default: the fixed wing only)")
    we.add_argument("--zones", dest="wedge_zones", default=None, metavar="Z",
                    help="with --active-aero, " + ZONES_HELP)
    common(we)
    we.add_argument("--car", default=None, metavar="FILE.toml", help=car_help)
    linear_solver_arg(we)
    we.set_defaults(func=cmd_wedge)

    se = season_arguments(sub.add_parser("season", help="one wing for several tracks (weighted lap times)"))
    common(se)
    linear_solver_arg(se)
    se.set_defaults(func=cmd_season)

    sh = sub.add_parser("shoot", help="JAX forward-shooting lap time and its jax.grad")
    track_arg(sh, required=True)
    design_arg(sh)
    sh.add_argument("--aero", default=DEFAULT_LAP_MODEL, metavar="MODEL",
                    help=f"aero model: {models} (default {DEFAULT_LAP_MODEL})")
    sh.add_argument("--reference", default="centre", metavar="LINE",
                    help="the line the simulated driver follows: centre (default; the track's middle, not a "
                         "racing line), ocp (the OCP's racing line at this design: the solve of --ocp-ds) or a "
                         "lap.npz written by solve --out")
    sh.add_argument("--ocp-ds", type=float, default=2.0, metavar="DS",
                    help="grid step [m] of the OCP lap the summary compares with, one solve (default 2.0, "
                         "as solve's)")
    sh.add_argument("--no-ocp", action="store_true",
                    help="skip the OCP solve of the comparison (default: solve it; not with --reference ocp)")
    common(sh)
    sh.add_argument("--car", default=None, metavar="FILE.toml", help=car_help)
    linear_solver_arg(sh)
    sh.set_defaults(func=cmd_shoot)

    ex = sub.add_parser("export-c", help="write the aero models, dynamics and lap NLP as self-contained C")
    ex.add_argument("--out", required=True, metavar="DIR",
                    help="folder for the C sources, headers and Makefile (required; created if missing)")
    ex.add_argument("--track", metavar="T", default="synthetic-3100",
                    help="track of the exported NLP: " + TRACK_HELP + " (default synthetic-3100)")
    ex.add_argument("--ds", type=float, default=2.0, help="grid step of the exported NLP [m] (default 2.0)")
    ex.add_argument("--aero", default=DEFAULT_LAP_MODEL, metavar="MODEL",
                    help=f"aero model of the exported NLP, a symbolic one: {models} (default {DEFAULT_LAP_MODEL})")
    ex.add_argument("--models", default="seed,seed-incar", metavar="M1,M2",
                    help="comma-separated aero models whose wing aero and car node are exported "
                         "(default seed,seed-incar)")
    ex.add_argument("--no-nlp", action="store_true",
                    help="export the aero models and node dynamics only (default: the lap NLP too)")
    common(ex)
    ex.add_argument("--car", default=None, metavar="FILE.toml", help=car_help)
    ex.set_defaults(func=cmd_export_c)

    cf = sub.add_parser("cfd", help="section CFD of the design's root section (OpenFOAM simpleFoam, k-omega SST)")
    design_arg(cf)
    cf.add_argument("--mesh", choices=("coarse", "default", "fine"), default="default",
                    help="mesh level (default default; docs/cfd.md has their cells and errors)")
    cf.add_argument("--out", default="cfd-out", metavar="DIR",
                    help="folder of the case folders, one per design and settings, reused when "
                         "identical (default cfd-out)")
    cf.add_argument("--cores", type=int, default=1, metavar="N",
                    help="run simpleFoam on N cores with MPI (default 1)")
    common(cf)
    cf.set_defaults(func=cmd_cfd)
    return p


def main(argv: list[str] | None = None) -> int:
    signals.install()  # first: Ctrl-C from here on stops at once with status 130
    import warnings

    warnings.showwarning = _one_line_warning
    t_start = time.perf_counter()
    parser = build_parser()
    args = parser.parse_args(argv)
    args.t_start = t_start  # for total_wall_s
    if getattr(args, "linear_solver", None):  # for this process and the workers it starts
        os.environ["WINGLAP_LINEAR_SOLVER"] = args.linear_solver
    from winglap import progress

    was_quiet = progress.is_quiet()
    progress.set_quiet(getattr(args, "quiet", False))
    try:
        args.func(args)
        sys.stdout.flush()
    except BrokenPipeError:  # stdout's reader went away (winglap track list | head)
        return signals.quiet_broken_pipe()
    except KeyboardInterrupt:  # only where the signal handler could not be installed
        print("winglap: interrupted", file=sys.stderr)
        return signals.EXIT_INTERRUPTED
    except (CLIError, ValueError, OSError, RuntimeError) as exc:
        msg = " ".join(str(exc).split()) or type(exc).__name__
        print(f"winglap {args.command}: error: {msg}", file=sys.stderr)
        return 1
    finally:
        progress.set_quiet(was_quiet)  # main() called in a process (tests, scripts) leaves it as it was
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
