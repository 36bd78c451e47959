"""The OpenFOAM case of a section, the OpenFOAM processes and what their logs say.

The case is incompressible and steady: ``simpleFoam`` (SIMPLEC), k-omega SST resolved to the
wall (no wall functions on the elements), second-order upwind convection, free-stream
conditions on the outer boundary and, with a ground, the ground as a wall moving with the free
stream (the car's frame).  Forces by the ``forceCoeffs`` function object, one per element patch
and one for all of them; y+ by the ``yPlus`` function object.

Every OpenFOAM process runs in a process group of its own; :func:`run_tool` kills the group at
once on Ctrl-C or SIGTERM (and on any exception), so no solver outlives the command.
"""
from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from .section import Section

WM_PROJECT_DIR = "/usr/share/openfoam"  # the Debian package's OpenFOAM (v1912)
TOOLS = ("gmshToFoam", "checkMesh", "simpleFoam", "decomposePar", "reconstructPar", "postProcess")

# free-stream turbulence of the NASA Turbulence Modeling Resource's SST runs
# (turbmodels.larc.nasa.gov, "Implementing turbulence models": k = 9e-9 a^2 at Mach 0.15,
# nu_t / nu = 9e-3): Tu = sqrt(2 k / 3) / U = 5.2e-4
FREESTREAM_TU = 5.2e-4
FREESTREAM_NUT_RATIO = 9.0e-3


class CFDError(RuntimeError):
    """An OpenFOAM tool is missing or failed (the message names the tool and the case folder)."""


class Diverged(CFDError):
    """A solver stopped on a floating-point exception: the solution diverged."""


def openfoam_available() -> str | None:
    """None if every OpenFOAM tool the solver needs is on PATH (and mpirun for parallel runs),
    else a sentence saying what is missing."""
    missing = [t for t in TOOLS if shutil.which(t) is None]
    if missing:
        return ("OpenFOAM is not installed (missing " + ", ".join(missing) +
                "; Debian: apt-get install openfoam)")
    return None


def foam_env(cores: int = 1) -> dict:
    env = dict(os.environ)
    env.setdefault("WM_PROJECT_DIR", WM_PROJECT_DIR)
    env["FOAM_SIGFPE"] = env.get("FOAM_SIGFPE", "true")
    if cores > 1 and hasattr(os, "geteuid") and os.geteuid() == 0:
        env["OMPI_ALLOW_RUN_AS_ROOT"] = "1"  # Open MPI refuses root unless told twice
        env["OMPI_ALLOW_RUN_AS_ROOT_CONFIRM"] = "1"
    env.setdefault("OMPI_MCA_btl_vader_single_copy_mechanism", "none")  # containers without CMA
    return env


# ----------------------------------------------------------------------------
# processes
# ----------------------------------------------------------------------------
def _dies_with_parent(args: Sequence[str]) -> list[str]:
    """``args`` run so that the tool is killed when this process dies, however it dies.

    The tool runs in a process group of its own (so that a Ctrl-C kills it with its MPI ranks,
    :func:`run_tool`), which also means a SIGKILL of this process would leave it running. Where
    util-linux's ``setpriv`` is at hand the tool asks the kernel for SIGKILL when its parent
    dies (``prctl(PR_SET_PDEATHSIG)``, as the race's workers do: ocp/solver/race.py) and then
    execs the command; ``preexec_fn`` would do the same but is unsafe with threads running."""
    setpriv = shutil.which("setpriv")
    if setpriv and sys.platform.startswith("linux"):
        return [setpriv, "--pdeathsig", "KILL", "--", *args]
    return list(args)


def parallel(args: Sequence[str], cores: int) -> list[str]:
    """``args`` as ``cores`` MPI ranks.  Open MPI starts each rank in a process group of its own,
    out of reach of :func:`run_tool`'s group kill, so each rank also asks for SIGKILL when
    ``mpirun`` dies (:func:`_dies_with_parent`)."""
    return ["mpirun", "--oversubscribe", "-np", str(cores), *_dies_with_parent([*args, "-parallel"])]


def _descendants(pid: int) -> list[int]:
    """The process ids below ``pid`` (read from /proc; empty where there is none)."""
    children: dict[int, list[int]] = {}
    try:
        entries = os.listdir("/proc")
    except OSError:
        return []
    for name in entries:
        if not name.isdigit():
            continue
        try:
            with open(f"/proc/{name}/stat", "rb") as fh:
                stat = fh.read().decode(errors="replace")
        except OSError:
            continue
        # "pid (comm) state ppid ...": comm may hold spaces and parentheses
        ppid = int(stat[stat.rindex(")") + 2:].split()[1])
        children.setdefault(ppid, []).append(int(name))
    out, todo = [], [pid]
    while todo:
        for c in children.get(todo.pop(), []):
            out.append(c)
            todo.append(c)
    return out


def run_tool(args: Sequence[str], case: Path, log_name: str, cores: int = 1,
             poll: Callable[[], bool] | None = None, timeout_s: float | None = None) -> int:
    """Run one OpenFOAM command in ``case`` (its output to ``case/log_name``), in its own process
    group; returns its exit status.  ``poll()`` is called about twice a second while it runs.
    SIGINT/SIGTERM during the run kill the whole group first and then go to the handler that
    was installed before (the command line's: exit 130)."""
    log = case / log_name
    with log.open("w") as fh:
        proc = subprocess.Popen(_dies_with_parent(args), cwd=case, stdout=fh, stderr=subprocess.STDOUT,
                                env=foam_env(cores), start_new_session=True)
    pgid = proc.pid

    def kill_group() -> None:
        below = _descendants(pgid)  # before the kill: MPI ranks sit in groups of their own
        try:
            os.killpg(pgid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        for pid in below:
            try:
                os.kill(pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass

    previous = {}

    def on_signal(signum, frame):
        kill_group()
        prev = previous.get(signum)
        if callable(prev):
            prev(signum, frame)
        elif signum == signal.SIGINT:
            raise KeyboardInterrupt
        else:
            raise SystemExit(128 + signum)

    import threading

    in_main = threading.current_thread() is threading.main_thread()
    if in_main:
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, on_signal)
    t0 = time.perf_counter()
    try:
        while True:
            try:
                rc = proc.wait(timeout=0.5)
                break
            except subprocess.TimeoutExpired:
                if poll is not None:
                    poll()
                if timeout_s is not None and time.perf_counter() - t0 > timeout_s:
                    kill_group()
                    proc.wait()
                    raise CFDError(f"{args[0]} exceeded {timeout_s:.0f} s in {case}")
    except BaseException:
        kill_group()
        raise
    finally:
        if in_main:
            for sig, prev in previous.items():
                signal.signal(sig, prev)
    kill_group()  # anything the tool left behind in its group (MPI daemons)
    return rc


def run_checked(args: Sequence[str], case: Path, log_name: str, cores: int = 1, **kw) -> None:
    """:func:`run_tool`, an error naming the tool, the case and the log's last line if it fails."""
    rc = run_tool(args, case, log_name, cores, **kw)
    if rc != 0:
        diverged = rc in (-8, 136)
        fpe = " (a floating-point exception: the solution diverged)" if diverged else ""
        raise (Diverged if diverged else CFDError)(
            f"{args[0]} failed (exit {rc}){fpe} in {case}: {last_error(case / log_name)}")


def last_error(log: Path) -> str:
    """The first FOAM FATAL ERROR's message of a log, or its last non-empty line."""
    try:
        text = log.read_text(errors="replace")
    except OSError:
        return "no log"
    m = re.search(r"FOAM FATAL (?:IO )?ERROR.*?\n(.*?)\n\s*\n", text, re.S)
    if m:
        return " ".join(m.group(1).split())[:300]
    lines = [ln for ln in text.splitlines() if ln.strip()]
    return lines[-1][:300] if lines else "empty log"


# ----------------------------------------------------------------------------
# the case files
# ----------------------------------------------------------------------------
HEADER = """FoamFile
{{
    version 2.0;
    format ascii;
    class {cls};
    location "{loc}";
    object {obj};
}}
"""


def _write(case: Path, rel: str, cls: str, body: str) -> None:
    p = case / rel
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(HEADER.format(cls=cls, loc=str(Path(rel).parent), obj=Path(rel).name) + body)


def set_patch_types(case: Path, section: Section) -> None:
    """gmshToFoam makes every patch a ``patch``: the elements and the ground become walls, the
    two faces of the extrusion ``empty``."""
    path = case / "constant" / "polyMesh" / "boundary"
    text = path.read_text()
    walls = [e.name for e in section.elements] + (["ground"] if section.ground_z is not None else [])

    def retype(name: str, new: str, text: str) -> str:
        pat = re.compile(r"(\n\s*" + re.escape(name) + r"\s*\n\s*\{[^}]*?type\s+)(\w+)(;)", re.S)
        text, n = pat.subn(lambda m: m.group(1) + new + m.group(3), text)
        if n != 1:
            raise CFDError(f"patch {name!r} not found in {path}")
        if new in ("wall", "empty"):  # gmshToFoam may add physicalType patch; the group goes too
            text = re.sub(r"(\n\s*" + re.escape(name) + r"\s*\n\s*\{[^}]*?)inGroups[^;]*;", r"\1", text, flags=re.S)
        return text

    for w in walls:
        text = retype(w, "wall", text)
    text = retype("frontAndBack", "empty", text)
    path.write_text(text)


def write_case(case: Path, section: Section, max_iter: int) -> dict:
    """The 0/, constant/ and system/ files of the run (the mesh comes from gmshToFoam)."""
    U = section.speed
    k_inf = 1.5 * (FREESTREAM_TU * U) ** 2
    nut_inf = FREESTREAM_NUT_RATIO * section.nu
    om_inf = k_inf / nut_inf
    elements = [e.name for e in section.elements]
    ground = section.ground_z is not None
    far = ["inlet", "outlet", "top"] + ([] if ground else ["bottom"])

    def bf(far_spec: str, wall_spec: str, ground_spec: str | None = None) -> str:
        out = [f"    {n} {{ {far_spec} }}" for n in far]
        out += [f"    {n} {{ {wall_spec} }}" for n in elements]
        if ground:
            out.append(f"    ground {{ {ground_spec or wall_spec} }}")
        out.append("    frontAndBack { type empty; }")
        return "boundaryField\n{\n" + "\n".join(out) + "\n}\n"

    _write(case, "0/U", "volVectorField",
           f"dimensions [0 1 -1 0 0 0 0];\ninternalField uniform ({U} 0 0);\n" +
           bf(f"type freestreamVelocity; freestreamValue uniform ({U} 0 0); value uniform ({U} 0 0);",
              "type noSlip;",
              f"type movingWallVelocity; value uniform ({U} 0 0);"))
    _write(case, "0/p", "volScalarField",
           "dimensions [0 2 -2 0 0 0 0];\ninternalField uniform 0;\n" +
           bf("type freestreamPressure; freestreamValue uniform 0; value uniform 0;", "type zeroGradient;"))
    _write(case, "0/k", "volScalarField",
           f"dimensions [0 2 -2 0 0 0 0];\ninternalField uniform {k_inf:.6g};\n" +
           bf(f"type inletOutlet; inletValue uniform {k_inf:.6g}; value uniform {k_inf:.6g};",
              "type fixedValue; value uniform 1e-12;",
              f"type kqRWallFunction; value uniform {k_inf:.6g};"))
    _write(case, "0/omega", "volScalarField",
           f"dimensions [0 0 -1 0 0 0 0];\ninternalField uniform {om_inf:.6g};\n" +
           bf(f"type inletOutlet; inletValue uniform {om_inf:.6g}; value uniform {om_inf:.6g};",
              f"type omegaWallFunction; value uniform {om_inf:.6g};"))
    _write(case, "0/nut", "volScalarField",
           f"dimensions [0 2 -1 0 0 0 0];\ninternalField uniform {nut_inf:.6g};\n" +
           bf("type calculated; value uniform 0;", "type nutLowReWallFunction; value uniform 0;",
              "type nutkWallFunction; value uniform 0;"))
    _write(case, "constant/transportProperties", "dictionary",
           f"transportModel Newtonian;\nnu {section.nu:.8g};\n")
    _write(case, "constant/turbulenceProperties", "dictionary",
           "simulationType RAS;\nRAS\n{\n    RASModel kOmegaSST;\n    turbulence on;\n    printCoeffs off;\n}\n")
    _write(case, "system/fvSchemes", "dictionary", FV_SCHEMES)
    # the solver reads fvSolution; the controlDict's "relax" function object copies the start's
    # and then the final factors' file over it (at iteration RAMP_ITER, re-read at the next)
    _write(case, "system/fvSolution", "dictionary", fv_solution(START_RELAXATION))
    _write(case, "system/fvSolution.start", "dictionary", fv_solution(START_RELAXATION))
    _write(case, "system/fvSolution.final", "dictionary", fv_solution(FINAL_RELAXATION))

    # force coefficients: lift along the section's lift direction, moment nose-up positive
    span = None  # Aref is set from the mesh's span by the caller (forceCoeffs needs l_ref * span)
    lift = (0.0, section.lift_sign, 0.0)
    pitch = (0.0, 0.0, -section.lift_sign)
    cor = (section.moment_point[0], section.moment_point[1], 0.0)
    return {"lift_dir": lift, "drag_dir": (1.0, 0.0, 0.0), "pitch_axis": pitch, "cofr": cor,
            "k_inf": k_inf, "omega_inf": om_inf, "nut_inf": nut_inf, "span": span, "max_iter": max_iter}


def write_control(case: Path, section: Section, setup: dict, span: float, max_iter: int) -> None:
    """system/controlDict with the forces, y+, the under-relaxation ramp and the stop file."""
    c = section.c_ref

    def vec(v):
        return "(" + " ".join(f"{x:.10g}" for x in v) + ")"

    def coeffs(name: str, patches: list[str]) -> str:
        return f"""    {name}
    {{
        type forceCoeffs;
        libs ("libforces.so");
        writeControl timeStep;
        writeInterval 1;
        log false;
        patches ({' '.join(patches)});
        rho rhoInf;
        rhoInf 1;
        liftDir {vec(setup['lift_dir'])};
        dragDir {vec(setup['drag_dir'])};
        CofR {vec(setup['cofr'])};
        pitchAxis {vec(setup['pitch_axis'])};
        magUInf {section.speed:.10g};
        lRef {c:.10g};
        Aref {c * span:.10g};
    }}
"""
    els = [e.name for e in section.elements]
    funcs = "".join(coeffs(f"coeffs_{n}", [n]) for n in els) + coeffs("coeffs_total", els)
    funcs += f"""    yPlus
    {{
        type yPlus;
        libs ("libfieldFunctionObjects.so");
        writeControl writeTime;
        log false;
    }}
    relax
    {{
        type timeActivatedFileUpdate;
        libs ("libutilityFunctionObjects.so");
        writeControl timeStep;
        writeInterval 1;
        fileToUpdate "<system>/fvSolution";
        timeVsFile
        (
            (-1 "<system>/fvSolution.start")
            ({RAMP_ITER} "<system>/fvSolution.final")
        );
    }}
    stop
    {{
        type abort;
        libs ("libutilityFunctionObjects.so");
        file "<case>/STOP";
        action writeNow;
    }}
"""
    _write(case, "system/controlDict", "dictionary", f"""application simpleFoam;
startFrom startTime;
startTime 0;
stopAt endTime;
endTime {max_iter};
deltaT 1;
writeControl timeStep;
writeInterval {max_iter};
purgeWrite 0;
writeFormat ascii;
writePrecision 8;
writeCompression off;
timeFormat general;
timePrecision 8;
runTimeModifiable true;  // the under-relaxation ramp re-reads fvSolution
OptimisationSwitches
{{
    fileModificationSkew 0;  // a file changed at once counts (the default waits 10 s)
}}
functions
{{
{funcs}}}
""")


def write_decompose(case: Path, cores: int) -> None:
    """system/decomposeParDict: ``cores`` strips across the stream (scotch is not in the Debian
    build; the simple method balances the cell counts)."""
    _write(case, "system/decomposeParDict", "dictionary",
           f"numberOfSubdomains {cores};\nmethod simple;\nsimpleCoeffs\n{{\n    n ({cores} 1 1);\n    delta 0.001;\n}}\n")


FV_SCHEMES = """ddtSchemes { default steadyState; }
gradSchemes
{
    default Gauss linear;
    grad(U) cellLimited Gauss linear 1;
    grad(k) cellLimited Gauss linear 1;
    grad(omega) cellLimited Gauss linear 1;
}
divSchemes
{
    default none;
    div(phi,U) bounded Gauss linearUpwind grad(U);
    div(phi,k) bounded Gauss linearUpwind grad(k);
    div(phi,omega) bounded Gauss linearUpwind grad(omega);
    div((nuEff*dev2(T(grad(U))))) Gauss linear;
}
laplacianSchemes { default Gauss linear limited corrected 0.5; }
interpolationSchemes { default linear; }
snGradSchemes { default limited corrected 0.5; }
wallDist { method meshWave; }
"""

# Under-relaxation, ramped: the first RAMP_ITER iterations at START_RELAXATION (the start from a
# uniform stream: at the final factors from the first iteration the baseline wing's coarse mesh
# diverged at iteration 77), then FINAL_RELAXATION, the usual SIMPLEC set (docs/cfd.md, Solver).
START_RELAXATION = {"U": 0.7, "k": 0.5, "omega": 0.5}
FINAL_RELAXATION = {"U": 0.95, "k": 0.7, "omega": 0.7}
RAMP_ITER = 150


def fv_solution(relaxation: dict[str, float]) -> str:
    """system/fvSolution with the under-relaxation factors ``relaxation`` (U, k, omega)."""
    eqs = "".join(f"        {name} {relaxation[name]:g};\n" for name in ("U", "k", "omega"))
    return FV_SOLVERS + "relaxationFactors\n{\n    equations\n    {\n" + eqs + "    }\n}\n"


FV_SOLVERS = """solvers
{
    p
    {
        solver GAMG;
        smoother GaussSeidel;
        tolerance 1e-8;
        relTol 0.05;
    }
    "(U|k|omega)"
    {
        solver smoothSolver;
        smoother symGaussSeidel;
        tolerance 1e-9;
        relTol 0.1;
    }
}
SIMPLE
{
    consistent yes;
    nNonOrthogonalCorrectors 0;
}
"""


# ----------------------------------------------------------------------------
# logs and outputs
# ----------------------------------------------------------------------------
_RES = re.compile(r"Solving for (\w+), Initial residual = ([-+0-9.eE]+)")


def read_residuals(log: Path) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Iterations and the first initial residual of every field at each (from a solver log)."""
    iters, res, cur = [], {}, None
    seen: set[str] = set()
    with log.open(errors="replace") as fh:
        for line in fh:
            if line.startswith("Time = "):
                try:
                    cur = int(float(line.split("=")[1]))
                except ValueError:
                    continue
                iters.append(cur)
                seen = set()
                continue
            m = _RES.search(line)
            if m and cur is not None and m.group(1) not in seen:
                seen.add(m.group(1))
                res.setdefault(m.group(1), {})[cur] = float(m.group(2))
    it = np.array(iters, dtype=int)
    out = {}
    for name, d in res.items():
        out[name] = np.array([d.get(i, np.nan) for i in it])
    return it, out


def read_coefficients(case: Path, name: str) -> dict[str, np.ndarray]:
    """Columns of postProcessing/<name>/0/coefficient.dat (Time, Cm, Cd, Cl, ...), by header."""
    path = case / "postProcessing" / name / "0" / "coefficient.dat"
    if not path.is_file():
        path = case / "postProcessing" / name / "0" / "forceCoeffs.dat"
    header, rows = None, []
    try:
        with path.open() as fh:
            for line in fh:
                if line.startswith("#"):
                    toks = line[1:].split()
                    if toks and toks[0] == "Time":
                        header = toks
                    continue
                vals = line.split()
                if header and len(vals) == len(header):
                    try:
                        rows.append([float(v) for v in vals])
                    except ValueError:
                        pass
    except OSError:
        return {}
    if not header or not rows:
        return {}
    arr = np.array(rows)
    return {h: arr[:, i] for i, h in enumerate(header)}


def read_yplus(case: Path) -> dict[str, dict[str, float]]:
    """min, max and average y+ per wall patch (postProcessing/yPlus/0/yPlus.dat, last time)."""
    path = case / "postProcessing" / "yPlus" / "0" / "yPlus.dat"
    out: dict[str, dict[str, float]] = {}
    if not path.is_file():
        return out
    for line in path.read_text().splitlines():
        if line.startswith("#") or not line.strip():
            continue
        t = line.split()
        if len(t) >= 5:
            out[t[1]] = {"min": float(t[2]), "max": float(t[3]), "average": float(t[4])}
    return out


def check_mesh(case: Path) -> dict:
    """Run checkMesh; its verdict ("Mesh OK.", or the failed checks: any but the aspect ratio's
    reject the mesh) and the figures it prints."""
    rc = run_tool(["checkMesh"], case, "log.checkMesh")
    text = (case / "log.checkMesh").read_text(errors="replace")
    failed = [" ".join(f.split()) for f in re.findall(r"\*\*\*(.*)", text)]
    # wall-resolved boundary-layer cells are long and thin by design: checkMesh's aspect-ratio
    # limit (1000) is for general meshes, so that one failure alone does not reject the mesh
    accepted = [f for f in failed if f.startswith("High aspect ratio")]
    failed = [f for f in failed if f not in accepted]
    n_failed = re.search(r"Failed (\d+) mesh checks", text)
    ok = rc == 0 and not failed and ("Mesh OK." in text or (n_failed and int(n_failed.group(1)) == len(accepted)))
    cells = re.search(r"cells:\s+(\d+)", text)
    nonorth = re.search(r"Mesh non-orthogonality Max:\s*([0-9.eE+-]+)", text)
    skew = re.search(r"Max skewness = ([0-9.eE+-]+)", text)
    ar = re.search(r"Max aspect ratio = ([0-9.eE+-]+)", text)
    return {"ok": bool(ok), "failed": failed, "accepted": accepted,
            "cells": int(cells.group(1)) if cells else None,
            "max_non_orthogonality_deg": float(nonorth.group(1)) if nonorth else None,
            "max_skewness": float(skew.group(1)) if skew else None,
            "max_aspect_ratio": float(ar.group(1)) if ar else None}
