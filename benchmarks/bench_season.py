"""Season speed benchmark: the same season optimisation serially and on 2 local workers.

Target: a season of the 4 bundled tracks on 2 local worker processes takes
<= 0.65x the wall time of the serial run.  Wall time is the whole
``season_optimum`` call: starting the workers (spawn + imports), building the
4 OCPs, and every solve, gradient and Hessian of the optimisation (imports of
this script excluded).  Both runs take the same solves in the same order, so
the benchmark also checks that they give the same numbers.

    python benchmarks/bench_season.py [--ds 4] [--max-evals 8] [--workers 2] [--dask] [--parallel-first]

Prints the measured numbers, with the machine's load average and CPU pressure
and a machine check (the wall ratio of equal CPU-bound jobs on the same number
of processes), because other programs sharing the cores move both times: on a
busy Linux machine with autogroup scheduling all processes of one session
share one fair share, and the check then shows ~1.0x instead of 0.5x.  The
CPU critical-path ratio (per evaluation, the busiest worker's CPU seconds) is
the ratio an idle machine would show before start-up and transfers.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from winglap.studies.season.driver import season_optimum  # noqa: E402
from winglap.tracks import bundled_names  # noqa: E402

TARGET = 0.65


def run(backend, tracks, a, **kw):
    t0 = time.perf_counter()
    r = season_optimum(tracks, ds=a.ds, max_evals=a.max_evals, backend=backend, progress=a.verbose, **kw)
    return time.perf_counter() - t0, r


def critical_path(r, key: str = "track_cpu_s") -> tuple[float, float]:
    """(total, critical path) of the per-track solve times of run ``r`` (CPU by default, or wall with
    ``key="track_solve_s"``): per evaluation, the busiest worker process's seconds (grouped by the pid
    that solved each track).  CPU time does not grow when other programs share the cores, so the CPU
    critical path / serial CPU total is the wall-time ratio an otherwise idle machine would show,
    less start-up and transfers."""
    total = crit = 0.0
    for times, pids in zip(getattr(r.history, key), r.history.track_pid):
        per = {}
        for c, p in zip(times, pids):
            per[p] = per.get(p, 0.0) + c
        total += sum(per.values())
        crit += max(per.values())
    return total, crit


def _spin(n: int) -> float:
    t0, x = time.perf_counter(), 0
    for i in range(n):
        x += i * i
    return time.perf_counter() - t0


def machine_parallel_ratio(workers: int, n: int = 8_000_000) -> float:
    """Wall of ``workers`` equal CPU-bound jobs on ``workers`` processes / the same jobs one after the
    other: 1/workers on an idle machine, more when other programs share the cores.  This is the best
    wall ratio any parallel season could show at the moment (same spawn start as the season pool)."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn")) as ex:
        list(ex.map(_spin, [1000] * workers))  # start the processes first
        t_one = sum(_spin(n) for _ in range(workers))
        t0 = time.perf_counter()
        list(ex.map(_spin, [n] * workers))
        t_par = time.perf_counter() - t0
    return t_par / t_one


def autogroup_note() -> str:
    try:
        on = open("/proc/sys/kernel/sched_autogroup_enabled").read().strip() == "1"
    except OSError:
        return ""
    return "; Linux autogroup on: this session's processes share one fair share" if on else ""


def cpu_pressure() -> str:
    try:
        return open("/proc/pressure/cpu").readline().split()[1]  # some avg10=...
    except OSError:
        return "n/a"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ds", type=float, default=4.0, help="grid step [m] (default 4)")
    ap.add_argument("--max-evals", type=int, default=8, help="season evaluations (default 8)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--placement", default="dynamic", choices=["dynamic", "pinned"],
                    help="how the local processes share the tracks (default dynamic)")
    ap.add_argument("--dask", action="store_true", help="also time a dask LocalCluster of the same size")
    ap.add_argument("--parallel-first", action="store_true", help="run the parallel case before the serial one")
    ap.add_argument("--verbose", action="store_true", help="per-evaluation progress on stderr")
    a = ap.parse_args(argv)
    tracks = bundled_names()
    print(f"season of {len(tracks)} tracks ({', '.join(tracks)}), ds {a.ds} m, {a.max_evals} evaluations; "
          f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}, CPU pressure {cpu_pressure()} at start")

    m0 = machine_parallel_ratio(a.workers)
    print(f"  machine check: {a.workers} equal CPU-bound jobs on {a.workers} processes take {m0:.2f}x the serial "
          f"wall (1/{a.workers} = {1 / a.workers:.2f} on an idle machine){autogroup_note()}")
    order = ["processes", "serial"] if a.parallel_first else ["serial", "processes"]
    runs = {}
    for b in order:
        runs[b] = run(b, tracks, a, **(dict(n_workers=a.workers, placement=a.placement) if b == "processes" else {}))
        w, r = runs[b]
        label = f"processes ({a.placement})" if b == "processes" else b
        print(f"  {label:20s}: wall {w:7.1f} s  weighted lap {r.lap:.6f} s  {r.n_evals} evaluations, "
              f"{r.n_solves} OCP solves ({r.message}); load average {os.getloadavg()[0]:.2f}, "
              f"CPU pressure {cpu_pressure()}")
    (ws, rs), (wp, rp) = runs["serial"], runs["processes"]
    m1 = machine_parallel_ratio(a.workers)
    print(f"  machine check after: {m1:.2f}x")
    ratio = wp / ws
    print(f"parallel / serial wall = {wp:.1f} / {ws:.1f} = {ratio:.3f}  (target <= {TARGET}: "
          f"{'PASS' if ratio <= TARGET else 'FAIL'})")
    cs, _ = critical_path(rs)
    cp_tot, cp = critical_path(rp)
    print(f"  CPU time of the solves: serial {cs:.1f} s; parallel {cp_tot:.1f} s in all, {cp:.1f} s on the "
          f"critical path (busiest worker per evaluation) -> CPU ratio {cp / cs:.3f} (the wall ratio of an "
          f"idle machine, before start-up and transfers)")
    _, ws_solves = critical_path(rs, "track_solve_s")
    _, wp_solves = critical_path(rp, "track_solve_s")
    print(f"  wall in the solves (critical path): serial {ws_solves:.1f} s, parallel {wp_solves:.1f} s; outside "
          f"them (start-up, builds, transfers, Newton steps): serial {ws - ws_solves:.1f} s, parallel "
          f"{wp - wp_solves:.1f} s")
    d_lap = abs(rs.lap - rp.lap)
    d_theta = float(np.abs(rs.theta - rp.theta).max())
    print(f"  same answer: |d weighted lap| {d_lap:.1e} s, max |d theta| {d_theta:.1e} "
          f"({'identical' if d_lap == 0 and d_theta == 0 else 'differs'})")
    if a.dask:
        from distributed import LocalCluster

        t0 = time.perf_counter()
        with LocalCluster(n_workers=a.workers, threads_per_worker=1, processes=True,
                          dashboard_address=None) as cl:
            t_cluster = time.perf_counter() - t0
            wd, rd = run(None, tracks, a, scheduler=cl.scheduler_address)
        print(f"  dask LocalCluster({a.workers} workers): wall {wd:.1f} s (+{t_cluster:.1f} s cluster start) "
              f"= {wd / ws:.3f} x serial; |d lap| {abs(rd.lap - rs.lap):.1e} s, "
              f"max |d theta| {np.abs(rd.theta - rs.theta).max():.1e}")
    return 0 if ratio <= TARGET else 1


if __name__ == "__main__":
    sys.exit(main())
