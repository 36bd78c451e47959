"""The export command: ``export_c(out_dir)`` writes C that needs no CasADi to build or run (the
generated code includes only ``math.h``; the wrappers add ``string.h``), a documented umbrella
header ``winglap.h`` and a ``Makefile``:

* ``winglap_aero_cs.c/.h`` -- CasADi-generated code, per symbolic aero model ``M``: the wing
  aero ``theta(15) -> (CLA, CDA, x_CoP)`` and its dense 3x15 Jacobian, the composed car aero,
  and the single-track vehicle dynamics of one node in the arc-length domain ``f(x, u, kappa,
  theta) -> dx/ds`` with its Jacobians; plus the model-independent node ``f(x, u, kappa,
  aero[3])``;
* ``winglap_aero.c`` -- plain-array wrappers (``winglap_wing_aero_seed(theta, aero)``...) with
  fixed-size work arrays, and a table of the exported models;
* ``winglap_lap_cs.c/.h`` -- the lap NLP of one track and grid: objective, constraints, their
  derivatives (the hand-assembled ``grad_f``, ``jac_g``, ``hess_lag`` of
  :mod:`winglap.ocp.nlp.derivatives`, which are what Ipopt calls), the oracle ``(x, p) -> (f,
  g)`` with its reverse derivative (``lam_p``) and the parameter derivatives used by the design
  gradient;
* ``winglap_lap.h`` / ``winglap_lap_data.c`` -- the NLP's documentation, sizes, bounds, grid and
  the baseline initial guess as C arrays.

Every input and output is documented in the headers with its name, order and units (the
tables are built from the same metadata as ``docs/export_c.md``).  ``export_summary`` and
``export_text`` are what ``winglap export-c`` prints.
"""
from __future__ import annotations

import os
from pathlib import Path

from winglap.aero import DEFAULT_LAP_MODEL, AeroModel, get_model
from winglap.ocp.car.params import CarParams, default_car
from winglap.ocp.export_c.files import LAP_RULES, MAKEFILE, write_aero_api, write_nlp_data
from winglap.ocp.export_c.functions import aero_cfunctions, codegen, nlp_sources, node_cfunctions
from winglap.ocp.export_c.ctext import write_file
from winglap.ocp.export_c.ports import CS_API_DOC, PREFIX, theta_table
from winglap.ocp.nlp.transcription import grid_nodes


def export_c(out_dir: str | Path, track="synthetic-3100", ds: float = 2.0,
             models=("seed", "seed-incar"), car: CarParams | None = None, *,
             nlp_model: str | AeroModel = DEFAULT_LAP_MODEL, nlp: bool = True) -> dict:
    """Write the C export into ``out_dir``; returns ``{label: Path}`` of the files written.

    ``models``: the symbolic aero models whose wing aero and car node are exported (``vlm`` is
    symbolic too, but its Jacobian is ~0.5 M operations: tens of MB of C). ``track`` (a name, a
    CSV path or a :class:`winglap.tracks.Track`; ``None`` = ``synthetic-3100``), ``ds`` and ``nlp_model``
    choose the lap NLP; ``nlp=False`` skips it.  Building the written C needs no CasADi.
    """
    trk = None
    if nlp:  # the track and its grid step first: nothing is written for an NLP that cannot be built
        from winglap.tracks import load_track

        trk = load_track("synthetic-3100" if track is None else track) if not hasattr(track, "kappa_at") else track
        grid_nodes(trk.length, ds, trk.name)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    car = car or default_car()
    ms = [get_model(m) for m in models]
    if not ms:
        raise ValueError("export_c: give at least one aero model")
    spaces = {len(m.space) for m in ms}
    if len(spaces) != 1 or any(m.space.names != ms[0].space.names for m in ms):
        raise ValueError("export_c: the exported aero models must share one design space")
    written: dict = {}
    cfuns: dict = {}
    for m in ms:
        for cf in aero_cfunctions(m, car):
            cfuns[cf.name] = cf
    for cf in node_cfunctions(car):
        cfuns[cf.name] = cf
    pre = ["winglap_aero_cs.h -- CasADi-generated C of the winglap aero models and vehicle dynamics.",
           "Prefer the plain-array wrappers of winglap.h (same names without the cs_ infix).", "",
           *CS_API_DOC, "", f"theta ({len(ms[0].space)}): the wing design vector, physical units, in this order:",
           *theta_table(ms[0].space)]
    c, h = codegen(list(cfuns.values()), f"{PREFIX}_aero_cs", out, pre)
    written.update(aero_c=c, aero_h=h)
    write_aero_api(ms, cfuns, car, out, written)
    if nlp:
        from winglap.ocp.solver.lap import LapOCP

        ocp = LapOCP(trk, ds, nlp_model, car, aero_route="symbolic")  # theta (15) as the parameters
        if not ocp.hand_derivatives:
            raise ValueError(f"export_c: the NLP export needs a symbolic aero model, got {ocp.model.name!r}")
        # CasADi's own derivative Functions (a solve's may call the compiled node functions,
        # winglap.ocp.nlp.node_code, which the exported C could not link)
        info = nlp_sources(ocp.tr, ocp.evaluators.casadi_derivatives, out, space=ocp.space,
                           title=f" of {trk.name} ({trk.length:.1f} m, ds {ds:g} m), aero {ocp.model.name}")
        written.update(lap_c=info["c"], lap_cs_h=info["h"])
        write_nlp_data(ocp, out, written, info)
    mk = MAKEFILE.format(
        lap_targets=" libwinglap_lap.a libwinglap_lap.so" if nlp else "",
        lap_targets_doc="\n#   make            -> also libwinglap_lap.a / libwinglap_lap.so (the lap NLP)" if nlp else "",
        lap_rules=LAP_RULES if nlp else "")
    write_file(out / "Makefile", mk, written, "makefile")
    return written


def export_summary(written: dict) -> dict:
    """The JSON object of ``winglap export-c --json``: output dir, files and their sizes [bytes]."""
    paths = {k: Path(v) for k, v in written.items()}
    out_dir = Path(os.path.commonpath([str(p.parent) for p in paths.values()]))
    return {
        "out_dir": str(out_dir),
        "files": {k: str(p) for k, p in paths.items()},
        "bytes": {k: p.stat().st_size for k, p in paths.items()},
        "nlp": "lap_c" in paths,
        "build": f"make -C {out_dir}",
    }


def export_text(d: dict) -> str:
    """Human-readable summary of :func:`export_summary`."""
    lines = [f"wrote {len(d['files'])} files to {d['out_dir']}:"]
    for k, p in d["files"].items():
        lines.append(f"  {Path(p).name:24s} {d['bytes'][k] / 1e3:10.1f} kB")
    lines.append(f"build with: {d['build']}  (needs only a C compiler; see winglap.h"
                 + (" and winglap_lap.h)" if d["nlp"] else ")"))
    return "\n".join(lines)
