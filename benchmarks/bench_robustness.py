"""Robustness and speed of the cold lap solve. Prints measured numbers.

* a space-filling sample (scrambled Sobol, 32 designs) over the whole rear-wing
  design box, each solved cold on synthetic-3100: convergence count, median /
  max iterations, CPU and wall time per solve;
* every circuit in ``../shared/tracks`` at ds = 3 m, cold: converged count,
  iterations, lap times, CPU time;
* the cold solves with speed targets (synthetic-3100 at ds = 2 m, at most
  5 s; Catalunya at ds = 2.5 m, at most 10 s) and the warm re-solve after a small design change.

The machine is shared: CPU time (``time.process_time``) and iteration counts
are the numbers to compare; wall times are printed beside them.  A raced cold
solve (``--race``, on by default on two or more cores) runs in two child
processes; their CPU time is counted (and is about twice the wall time).  Every timed
solve includes the initial guess (``LapOCP.solve`` builds it) but not the NLP
construction, which is reported separately.

    python benchmarks/bench_robustness.py [--skip-sweep] [--skip-tracks] [--skip-targets]
        [--sweep-ds 2] [--tracks-ds 3] [--designs 32] [--ipopt '{"option": value}'] [--reg 1e-3,1e-6]
        [--coarse-start 3]

``--ipopt`` adds Ipopt options (JSON) on top of the product's defaults, to
compare settings in one run.
"""
from __future__ import annotations

import argparse
import json
import resource
import statistics
import time
from pathlib import Path

import numpy as np

from winglap.aero import REAR_WING
from winglap.ocp.solver.lap import OK_STATUSES, IpoptSettings, LapOCP, SolveError
from winglap.tracks import load_track

ROOT = Path(__file__).resolve().parents[1]

SHARED = ROOT.parent / "shared" / "tracks"


IPOPT_EXTRA: dict = {}
OCP_KW: dict = {}  # e.g. the regularisation weights (--reg)


SETTINGS_KW: dict = {}  # IpoptSettings fields (--guess-margin, --restart-margins)


def make_ocp(track, ds) -> LapOCP:
    return LapOCP(track, ds=ds, ipopt=IpoptSettings(extra=dict(IPOPT_EXTRA), **SETTINGS_KW), **OCP_KW)


def cpu_time() -> float:
    """CPU seconds of this process and of its reaped children (the raced solves' workers)."""
    ch = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time() + ch.ru_utime + ch.ru_stime


def timed_solve(ocp: LapOCP, theta=None, warm=None) -> dict:
    """One solve; never raises: a failed solve is reported with its status."""
    c0, w0 = cpu_time(), time.perf_counter()
    try:
        r = ocp.solve(theta, warm=warm)
        out = dict(ok=r.status in OK_STATUSES, status=r.status, it=r.iterations, T=r.lap_time,
                   coarse_it=sum(a["iterations"] for a in r.attempts if "coarse_step" in a))
    except SolveError as e:
        out = dict(ok=False, status=e.status, it=int(e.stats.get("iter_count", -1)), T=float("nan"),
                   coarse_it=sum(a["iterations"] for a in e.stats.get("attempts", []) if "coarse_step" in a))
    out.update(cpu=cpu_time() - c0, wall=time.perf_counter() - w0)
    return out


def _coarse(r: dict) -> str:
    """The coarse grid's iterations of a coarse start (--coarse-start), beside the fine grid's."""
    return f" (+{r['coarse_it']:4d} coarse)" if r.get("coarse_it") else ""


def sobol_designs(n: int, seed: int = 0) -> np.ndarray:
    from scipy.stats import qmc

    u = qmc.Sobol(d=len(REAR_WING.names), scramble=True, seed=seed).random(n)
    return qmc.scale(u, REAR_WING.low, REAR_WING.high)


def _summary(rows: list[dict]) -> str:
    its = [r["it"] for r in rows]
    coarse = [r.get("coarse_it", 0) for r in rows]
    cpu = [r["cpu"] for r in rows]
    wall = [r["wall"] for r in rows]
    ok = sum(r["ok"] for r in rows)
    extra = (f" (coarse grid: median {statistics.median(coarse):.0f}, max {max(coarse)})" if any(coarse) else "")
    return (f"{ok}/{len(rows)} converged; iterations median {statistics.median(its):.0f}, max {max(its)}{extra}, "
            f"{sum(i <= 80 for i in its)} within 80; "
            f"CPU median {statistics.median(cpu):.1f} s, max {max(cpu):.1f} s, total {sum(cpu):.0f} s; "
            f"wall median {statistics.median(wall):.1f} s, max {max(wall):.1f} s")


def sweep(ds: float, n: int):
    track = load_track("synthetic-3100")
    ocp = make_ocp(track, ds)
    rows = []
    for i, theta in enumerate(sobol_designs(n)):
        r = timed_solve(ocp, theta)
        rows.append(r)
        print(f"  design {i:2d}: {r['status']:<26s} {r['it']:4d} it{_coarse(r)}  T {r['T']:.4f} s  "
              f"CPU {r['cpu']:.1f} s  wall {r['wall']:.1f} s", flush=True)
    print(f"design sweep ({n} scrambled-Sobol designs over the 15-D box, synthetic-3100, ds={ds}, cold): "
          + _summary(rows))
    return rows


def all_tracks(ds: float):
    rows = []
    for path in sorted(SHARED.glob("*.csv")):
        track = load_track(path)
        ocp = make_ocp(track, ds)
        r = timed_solve(ocp)
        r["name"] = path.stem
        rows.append(r)
        print(f"  {path.stem:<14s} N={ocp.tr.N:5d} {r['status']:<26s} {r['it']:4d} it{_coarse(r)}  T {r['T']:9.4f} s  "
              f"CPU {r['cpu']:5.1f} s  wall {r['wall']:5.1f} s", flush=True)
    print(f"all circuits at ds={ds} (cold): " + _summary(rows))
    return rows


def targets():
    s3100 = load_track("synthetic-3100")
    ocp = make_ocp(s3100, 2.0)
    r = timed_solve(ocp)
    print(f"synthetic-3100 ds=2 cold: {r['status']}, {r['it']} it, lap {r['T']:.4f} s, CPU {r['cpu']:.2f} s, "
          f"wall {r['wall']:.2f} s (+ build {ocp.build_s:.2f} s; target <= 5 s wall)")
    # warm re-solve after a small design change (as benchmarks/bench_ocp.py)
    ws = []
    for k in range(3):
        th = ocp.space.baseline.copy()
        th[0] += 0.001 * (k + 1)
        timed_solve(ocp)  # fresh base point
        ws.append(timed_solve(ocp, th, warm=True))
    tw, cw = statistics.median(w["wall"] for w in ws), statistics.median(w["cpu"] for w in ws)
    # the target is on wall time; CPU ratios mislead here: a raced cold solve's CPU counts two
    # processes, a warm solve's its evaluation threads
    print(f"warm re-solve after a small chord change: iterations {[w['it'] for w in ws]}, wall median "
          f"{tw:.2f} s = {100 * tw / r['wall']:.0f} % of this cold solve's wall (target <= 15 % of the "
          f"faster cold solve, raced or not: see bench_ocp.py); CPU median {cw:.2f} s")
    if SHARED.exists():
        cat = load_track(SHARED / "Catalunya.csv")
        oc = make_ocp(cat, 2.5)
        rc = timed_solve(oc)
        print(f"Catalunya ds=2.5 cold: {rc['status']}, {rc['it']} it, lap {rc['T']:.4f} s, CPU {rc['cpu']:.2f} s, "
              f"wall {rc['wall']:.2f} s (+ build {oc.build_s:.2f} s; target <= 10 s wall)")


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--skip-sweep", action="store_true")
    ap.add_argument("--skip-tracks", action="store_true")
    ap.add_argument("--skip-targets", action="store_true")
    ap.add_argument("--sweep-ds", type=float, default=2.0)
    ap.add_argument("--tracks-ds", type=float, default=3.0)
    ap.add_argument("--designs", type=int, default=32)
    ap.add_argument("--ipopt", default="{}", help="extra Ipopt options as JSON")
    ap.add_argument("--reg", default=None, help="control-rate regularisation weights 'steer,Fx' "
                    "(default: LapOCP's)")
    ap.add_argument("--guess-margin", type=float, default=None,
                    help="friction margin of the first cold guess (default: IpoptSettings')")
    ap.add_argument("--guess-line", choices=("min-curvature", "centre"), default=None,
                    help="the line of the cold guesses (default: IpoptSettings')")
    ap.add_argument("--mu-globalization", default=None,
                    help="Ipopt's adaptive_mu_globalization (default: IpoptSettings', never-monotone-mode)")
    ap.add_argument("--restart-margins", default=None, help="margins of the restarts, e.g. '0.7,0.6'")
    ap.add_argument("--coarse-start", type=float, default=None,
                    help="start each cold solve from a cold solve on a grid this many times coarser "
                         "(IpoptSettings.coarse_start; default 0: off)")
    ap.add_argument("--race", choices=("auto", "on", "off"), default="auto",
                    help="race the first two cold guesses in two processes (default: auto, see ocp/race.py)")
    ap.add_argument("--linear-solver", choices=("levelkkt", "mumps"), default=None,
                    help="the factorisation of the KKT systems (default: IpoptSettings', levelkkt)")
    a = ap.parse_args(argv)
    if a.linear_solver is not None:
        SETTINGS_KW["linear_solver"] = a.linear_solver
    if a.race != "auto":
        SETTINGS_KW["race"] = a.race == "on"
    IPOPT_EXTRA.update(json.loads(a.ipopt))
    if a.guess_margin is not None:
        SETTINGS_KW["guess_margin"] = a.guess_margin
    if a.guess_line is not None:
        SETTINGS_KW["guess_line"] = a.guess_line
    if a.mu_globalization is not None:
        SETTINGS_KW["mu_globalization"] = a.mu_globalization
    if a.coarse_start is not None:
        SETTINGS_KW["coarse_start"] = a.coarse_start
    if a.restart_margins is not None:
        SETTINGS_KW["restart_margins"] = tuple(float(v) for v in a.restart_margins.split(","))
    if SETTINGS_KW:
        print(f"settings: {SETTINGS_KW}")
    if a.reg is not None:
        OCP_KW["reg"] = tuple(float(v) for v in a.reg.split(","))
        print(f"regularisation weights (steer rate, Fx rate): {OCP_KW['reg']}")
    print(f"Ipopt options: {IpoptSettings(extra=IPOPT_EXTRA, **SETTINGS_KW).options()}")
    if not a.skip_targets:
        targets()
    if not a.skip_sweep:
        sweep(a.sweep_ds, a.designs)
    if not a.skip_tracks:
        if SHARED.exists():
            all_tracks(a.tracks_ds)
        else:
            print(f"no circuits at {SHARED}: skipped the all-tracks run")


if __name__ == "__main__":
    main()
