"""Solver benchmark: the cold lap solve with other linear solvers, orderings, barrier settings
and the structure-exploiting fatrop. Prints medians and ratios to Ipopt + MUMPS ("mumps").

Every candidate starts from the same quasi-steady guess (friction margin 0.9) in one process,
without racing or restarts. Per candidate and track: wall time of the solver call, iterations,
lap time, the time spent in the NLP's function evaluations (CasADi's ``t_wall_nlp_*``) and the
rest (the solver itself: the KKT factorisations and solves, the line search), per iteration,
and of that the wall time Ipopt's timing statistics give its KKT systems (``PDSystemSolverTotal``).
The Ipopt candidates evaluate the hand-built derivatives of :class:`LapOCP`; fatrop evaluates
CasADi's derivatives of the SX-expanded stage-wise NLP (:mod:`winglap.ocp.solver.stagewise`), so
compare its solver time, not its evaluation time. Results: docs/solver_candidates.md.

    python benchmarks/bench_solvers.py [--tracks synthetic-3100:2,Catalunya:2.5,Monza:2.5]
        [--repeat 1] [--candidates levelkkt,mumps,amd,...|all] [--max-iter 500] [--fatrop-max-nodes 3000]
"""
from __future__ import annotations

import argparse
import os
import re
import statistics
import sys
import tempfile
import time
from pathlib import Path

# SPRAL wants OpenMP cancellation and bound threads; set before any OpenMP runtime starts
os.environ.setdefault("OMP_CANCELLATION", "TRUE")
os.environ.setdefault("OMP_PROC_BIND", "TRUE")

import numpy as np  # noqa: E402

from winglap.ocp.nlp.transcription import node_function  # noqa: E402
from winglap.ocp.solver import stagewise  # noqa: E402
from winglap.blas import blas_threads  # noqa: E402
from winglap.ocp.solver.lap import WARM_MUMPS, IpoptSettings, LapOCP  # noqa: E402
from winglap.tracks import load_track  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "tracks"
DEFAULT_TRACKS = "synthetic-3100:2,Catalunya:2.5,Monza:2.5"
LOG_DIR = Path(tempfile.mkdtemp(prefix="winglap-bench-"))  # Ipopt's log files (timing statistics)

#: the Ipopt candidates: name -> (what it is, the Ipopt options over the default ones; the linear
#: solver MUMPS unless the options name another)
IPOPT_CANDIDATES = {
    "levelkkt": ("Ipopt + winglap's level-set LDL^T (through Ipopt's MA27 interface): the default",
                 {"linear_solver": "levelkkt"}),
    "mumps": ("Ipopt + MUMPS, the default options (ordering chosen by MUMPS)", {}),
    "amd": ("MUMPS ordering AMD (ICNTL(7) = 0)", {"mumps_pivot_order": 0}),
    "pord": ("MUMPS ordering PORD (ICNTL(7) = 4)", {"mumps_pivot_order": 4}),
    "metis": ("MUMPS ordering METIS (ICNTL(7) = 5)", {"mumps_pivot_order": 5}),
    "qamd": ("MUMPS ordering QAMD (ICNTL(7) = 6)", {"mumps_pivot_order": 6}),
    "warm-mumps": ("MUMPS: AMD, no permutation, no scaling (the warm solves' WARM_MUMPS)", dict(WARM_MUMPS)),
    "no-scaling": ("MUMPS without its scaling (mumps_scaling 0)", {"mumps_scaling": 0}),
    "spral": ("Ipopt + SPRAL", {"linear_solver": "spral"}),
    "loqo": ("adaptive barrier with the LOQO oracle (no extra probing solves)", {"mu_oracle": "loqo"}),
    "probing": ("adaptive barrier with the probing oracle", {"mu_oracle": "probing"}),
    "monotone": ("monotone (Fiacco-McCormick) barrier", {"mu_strategy": "monotone"}),
    "vm-nodes": ("the default options, the node functions in CasADi's virtual machine (WINGLAP_NODE_CODE=vm) "
                 "instead of compiled", {}),
    "no-refinement": ("no forced iterative refinement of each KKT solve (min_refinement_steps 0: "
                      "refined only when the residual ratio asks for it)", {"min_refinement_steps": 0}),
}
#: the same options on the NLP compiled to C (winglap.ocp.solver.compiled; built once, cached)
COMPILED = {
    "compiled-levelkkt": ("the NLP compiled to C, the level-set LDL^T", {"linear_solver": "levelkkt"}),
    "compiled": ("the NLP compiled to C, MUMPS", {}),
    "compiled-no-refinement": ("the NLP compiled to C, min_refinement_steps 0", {"min_refinement_steps": 0}),
}
FATROP = {
    "fatrop": ("fatrop (Riccati recursion) on the stage-wise NLP", {}),
    "ipopt-stagewise": ("Ipopt + MUMPS on the same stage-wise NLP (reference for fatrop)", {}),
}
DEFAULT_CANDIDATES = "levelkkt,mumps,compiled-levelkkt,compiled"
ALL_CANDIDATES = ",".join([*IPOPT_CANDIDATES, *COMPILED, *FATROP])


def parse_tracks(spec: str) -> list[tuple[str, float]]:
    """``name:ds,name:ds`` -> [(name, ds)]."""
    out = []
    for item in spec.split(","):
        name, ds = item.split(":")
        out.append((name, float(ds)))
    return out


def open_track(name: str):
    """A bundled synthetic circuit by name, or a CSV of the shared track folder."""
    path = SHARED / f"{name}.csv"
    return load_track(path if path.exists() else name)


def lap_time(ocp: LapOCP, w: np.ndarray, theta: np.ndarray) -> float:
    """The trapezoidal lap time [s] of the lap-NLP decision vector ``w`` at design ``theta``."""
    X, U, _ = ocp.tr.unpack(w)
    aero = ocp.model.car(theta, ocp.car)
    a3 = [float(aero.CLA), float(aero.CDA), float(aero.beta_f)]
    _, _, dt = node_function(ocp.car).map(ocp.tr.N)(X, U, ocp.tr.kappa[None, :], a3)
    return float(ocp.tr.h * np.sum(np.array(dt)))


def eval_time(stats: dict, kind: str = "wall") -> float:
    """Time [s] of the NLP's function evaluations in a solve: ``kind`` "wall", or "proc" (the
    process's CPU time, all threads)."""
    return sum(v for k, v in stats.items()
               if k.startswith(f"t_{kind}_nlp") or k == f"t_{kind}_callback_fun")


def record(wall: float, cpu: float, stats: dict, lap: float) -> dict:
    """One solve's figures from its wall and CPU time [s], the solver's statistics and the lap
    time [s]. On a loaded machine the CPU time of the solver (the process's CPU time less the
    evaluations') is the steadier measure."""
    it = int(stats.get("iter_count", 0))
    ev = eval_time(stats)
    solver_cpu = cpu - eval_time(stats, "proc")
    return {"wall": wall, "iter": it, "lap": lap, "eval": ev, "solver": wall - ev,
            "per_it": (wall - ev) / max(it, 1), "solver_cpu": solver_cpu,
            "cpu_per_it": solver_cpu / max(it, 1), "status": status_of(stats)}


def status_of(stats: dict) -> str:
    """Ipopt's return status, or for fatrop (an integer flag) whether CasADi counts it a success."""
    status = stats.get("return_status")
    if isinstance(status, str):
        return status
    return f"{'success' if stats.get('success') else 'failed'} (fatrop flag {status})"


def run_ipopt(track, ds: float, options: dict, max_iter: int, compiled: bool = False,
              node_code: str | None = None) -> dict:
    """One cold Ipopt solve of the lap NLP with ``options`` over today's (``compiled``: the NLP
    compiled to C, its build or cache lookup excluded)."""
    options = dict(options)
    log = LOG_DIR / "ipopt.log"  # each solve's own, read right after it
    log.unlink(missing_ok=True)  # no figures of an earlier solve for one that writes none
    # Ipopt's own timing of its primal-dual (KKT) systems, from its log file
    options.update(print_timing_statistics="yes", output_file=str(log), file_print_level=3)
    settings = IpoptSettings(race=False, restart_after=0, max_iter=max_iter,
                             linear_solver=options.pop("linear_solver", "mumps"), extra=options)
    old = os.environ.get("WINGLAP_NODE_CODE")
    if node_code is not None:  # read when the derivatives are built
        os.environ["WINGLAP_NODE_CODE"] = node_code
    if compiled:
        from winglap.ocp.solver.compiled import compiled_ocp

        ocp = compiled_ocp(track, ds, ipopt=settings)
    else:
        ocp = LapOCP(track, ds, ipopt=settings)
    if node_code is not None:
        os.environ.pop("WINGLAP_NODE_CODE", None) if old is None else os.environ.update(WINGLAP_NODE_CODE=old)
    theta = ocp.space.baseline
    p = ocp.model.outputs(theta) if ocp.parameter_route else theta
    x0 = ocp.initial_guess(theta)
    args = dict(x0=x0, p=p, lbx=ocp.tr.lbx, ubx=ocp.tr.ubx, lbg=ocp.tr.lbg, ubg=ocp.tr.ubg)
    with blas_threads(1):
        t0, c0 = time.perf_counter(), time.process_time()
        sol = ocp.solver(**args)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    stats = dict(ocp.solver.stats())
    out = record(wall, cpu, stats, lap_time(ocp, np.array(sol["x"]).ravel(), theta))
    out["kkt"] = kkt_wall(log)
    out["kkt_per_it"] = out["kkt"] / max(out["iter"], 1)
    return out


def kkt_wall(log: Path) -> float:
    """The wall time [s] Ipopt's timing statistics give its primal-dual system solver
    (``PDSystemSolverTotal``: the KKT factorisations and solves), NaN if absent."""
    try:
        m = re.search(r"PDSystemSolverTotal\.*:.*wall:\s*([0-9.]+)", log.read_text())
    except OSError:
        return float("nan")
    return float(m.group(1)) if m else float("nan")


def run_stagewise(track, ds: float, which: str, max_iter: int) -> dict:
    """One cold solve of the stage-wise NLP by fatrop or by Ipopt (build time excluded)."""
    ocp = LapOCP(track, ds, ipopt=IpoptSettings(race=False, restart_after=0, max_iter=max_iter,
                                                linear_solver="mumps"))
    theta = ocp.space.baseline
    p = ocp.model.outputs(theta) if ocp.parameter_route else theta
    sw = stagewise.stagewise_nlp(ocp.tr, ocp.car)
    tb = time.perf_counter()
    solver = stagewise.fatrop_solver(sw, max_iter=max_iter) if which == "fatrop" else stagewise.ipopt_solver(sw, ocp.ipopt.options())
    build = time.perf_counter() - tb
    with blas_threads(1):
        c0 = time.process_time()
        w, stats, wall = stagewise.solve(solver, sw, ocp.initial_guess(theta), p)
        cpu = time.process_time() - c0
    out = record(wall, cpu, stats, lap_time(ocp, w, theta))
    out["build"] = build
    return out


def run(track, ds: float, name: str, max_iter: int) -> dict:
    if name in FATROP:
        return run_stagewise(track, ds, name, max_iter)
    if name in COMPILED:
        return run_ipopt(track, ds, COMPILED[name][1], max_iter, compiled=True)
    return run_ipopt(track, ds, IPOPT_CANDIDATES[name][1], max_iter, node_code="vm" if name == "vm-nodes" else None)


def median_of(runs: list[dict]) -> dict:
    keys = ["wall", "iter", "eval", "solver", "per_it", "solver_cpu", "cpu_per_it"]
    keys += [k for k in ("kkt", "kkt_per_it") if k in runs[0]]
    m = {k: statistics.median(r[k] for r in runs) for k in keys}
    m.update(lap=runs[-1]["lap"], status=runs[-1]["status"], n=len(runs))
    return m


def print_table(track_name: str, ds: float, rows: dict) -> None:
    base = rows.get("mumps")
    print(f"\n{track_name} ds {ds:g} (medians of {next(iter(rows.values()))['n']} run(s))")
    print(f"{'candidate':16s} {'wall s':>8s} {'x mumps':>7s} {'iter':>5s} {'eval s':>7s} "
          f"{'solver s':>8s} {'ms/it':>7s} {'x mumps':>7s} {'cpu ms/it':>9s} {'x mumps':>7s} {'lap s':>12s} "
          f"{'dT vs mumps':>11s} {'KKT ms/it':>9s}  status")
    for name, m in rows.items():
        if "error" in m:
            print(f"{name:16s} error: {m['error']}")
            continue
        rw = m["wall"] / base["wall"] if base else float("nan")
        rp = m["per_it"] / base["per_it"] if base else float("nan")
        rc = m["cpu_per_it"] / base["cpu_per_it"] if base else float("nan")
        dT = m["lap"] - base["lap"] if base else float("nan")
        print(f"{name:16s} {m['wall']:8.2f} {rw:7.2f} {m['iter']:5.0f} {m['eval']:7.2f} {m['solver']:8.2f} "
              f"{1e3 * m['per_it']:7.1f} {rp:7.2f} {1e3 * m['cpu_per_it']:9.1f} {rc:7.2f} {m['lap']:12.6f} {dT:11.2e} "
              f"{1e3 * m.get('kkt_per_it', float('nan')):9.1f}  {m['status']}")
    sys.stdout.flush()


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tracks", default=DEFAULT_TRACKS, help="name:ds,... (default %(default)s)")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--candidates", default=DEFAULT_CANDIDATES,
                    help=f"comma-separated, of {ALL_CANDIDATES}, or 'all' (default %(default)s)")
    ap.add_argument("--max-iter", type=int, default=500,
                    help="iteration cap of every candidate (today's cold solve restarts after 300)")
    ap.add_argument("--fatrop-max-nodes", type=int, default=3000,
                    help="skip the stage-wise candidates on grids with more nodes (their SX build is slow)")
    a = ap.parse_args(argv)
    names = (ALL_CANDIDATES if a.candidates == "all" else a.candidates).split(",")
    for n in names:
        if n not in IPOPT_CANDIDATES and n not in FATROP and n not in COMPILED:
            ap.error(f"unknown candidate {n!r}")
    for track_name, ds in parse_tracks(a.tracks):
        track = open_track(track_name)
        rows = {}
        for name in names:
            runs = []
            for _ in range(a.repeat):
                try:
                    if name in FATROP and round(track.length / ds) > a.fatrop_max_nodes:
                        raise RuntimeError(f"skipped: more than {a.fatrop_max_nodes} nodes")
                    r = run(track, ds, name, a.max_iter)
                except Exception as e:  # a candidate that cannot run is reported, not fatal
                    rows[name] = {"error": f"{type(e).__name__}: {str(e).splitlines()[0][:200]}"}
                    break
                runs.append(r)
                print(f"  {track_name} {name}: {r['wall']:.2f} s, {r['iter']} it, solver {r['solver']:.2f} s "
                      f"(cpu {r['solver_cpu']:.2f} s), "
                      f"lap {r['lap']:.6f} s, {r['status']}" + (f", build {r['build']:.1f} s" if "build" in r else ""),
                      flush=True)
            if runs:
                rows[name] = median_of(runs)
        print_table(track_name, ds, rows)


if __name__ == "__main__":
    main()
