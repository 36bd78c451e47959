"""OCP speed benchmark: the lap OCP's cold and warm solves, gradient and scaling. Prints measured medians and ratios.

Wall time = building the NLP + the Ipopt solve (imports excluded), as reported
by ``winglap solve``'s ``solve_wall_s``.

    python benchmarks/bench_ocp.py [--repeat 3] [--skip-fd] [--skip-scaling] [--compiled]
"""
from __future__ import annotations

import argparse
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from winglap.ocp.solver.lap import IpoptSettings, LapOCP
from winglap.ocp.solver.race import race_possible
from winglap.tracks import load_track

ROOT = Path(__file__).resolve().parents[1]

SHARED = ROOT.parent / "shared" / "tracks"


def cold(track, ds, race=None, make=LapOCP):
    t0 = time.perf_counter()
    ocp = make(track, ds=ds, ipopt=IpoptSettings(race=race))
    r = ocp.solve()
    return time.perf_counter() - t0, r, ocp


def median_cold(track, ds, repeat, race=None, make=LapOCP):
    runs = [cold(track, ds, race, make) for _ in range(repeat)]
    walls = [w for w, _, _ in runs]
    return statistics.median(walls), runs[-1][1], runs[-1][2]


def how(r) -> str:
    """Which guess won a raced cold solve, or that it was not raced."""
    raced = [a for a in r.attempts if a.get("raced")]
    if not raced:
        return "one process"
    return "raced: " + ", ".join(f"margin {a['friction_margin']} {a['status'].split(':')[0]} "
                                 f"{a['iterations']} it" for a in raced)


def warm_line(ocp, repeat, w_race, w_one, label=""):
    """Warm re-solves after a 1, 2, ... mm chord change, each from the baseline solution, and
    their ratio to the faster and to the raced cold solve.  ``ocp`` has been solved."""
    th = ocp.space.baseline.copy()
    th[0] += 0.002
    ocp.solve(th, warm=True)  # builds the warm solver
    ws = []
    for k in range(repeat):
        th2 = ocp.space.baseline.copy()
        th2[0] += 0.001 * (k + 1)
        ocp.solve()  # fresh base point
        t0 = time.perf_counter()
        rw = ocp.solve(th2, warm=True)
        ws.append((time.perf_counter() - t0, rw.iterations, rw.gradient_wall_s))
    tw = statistics.median([x for x, _, _ in ws])
    print(f"{label}warm re-solve after a {' / '.join(str(k + 1) for k in range(repeat))} mm chord change: "
          f"{' / '.join(f'{x:.2f}' for x, _, _ in ws)} s, {' / '.join(str(i) for _, i, _ in ws)} it (gradient "
          f"{statistics.median([g for _, _, g in ws]) * 1e3:.0f} ms of each; {ocp.threads} evaluation threads); "
          f"median {tw:.2f} s = {100 * tw / min(w_race, w_one):.1f} % of the faster cold solve (target <= 15 %; "
          f"{100 * tw / w_race:.1f} % of the raced one)")


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--skip-fd", action="store_true")
    ap.add_argument("--skip-scaling", action="store_true")
    ap.add_argument("--compiled", action="store_true",
                    help="also the cold and warm solves of the compiled NLP (gcc; the library is cached)")
    a = ap.parse_args(argv)

    s3100 = load_track("synthetic-3100")
    racing = race_possible(None, 0)
    print(f"cold solves race their first two guesses on two cores: {'yes' if racing else 'no'} "
          f"(ocp/solver/race.py); each cold case is also timed in one process")
    w_race, r, ocp = median_cold(s3100, 2.0, a.repeat)
    w_one, r1, _ = median_cold(s3100, 2.0, a.repeat, race=False)
    print(f"synthetic-3100 ds=2: cold wall median {w_race:.2f} s (target <= 5 s), lap {r.lap_time:.3f} s, "
          f"{r.iterations} it, build {ocp.build_s:.2f} s [{how(r)}]; in one process {w_one:.2f} s, "
          f"{r1.iterations} it")
    w = min(w_race, w_one)  # the ratios below are to the faster cold solve

    # gradient overhead: the multiplier gradient vs. the solve (first solve builds its functions)
    ocp2 = LapOCP(s3100, ds=2.0, ipopt=IpoptSettings(race=False))
    first = ocp2.solve()
    tg = statistics.median([ocp2.solve(warm=True).gradient_wall_s for _ in range(a.repeat)])
    print(f"design gradient: {tg * 1e3:.0f} ms after each solve = {100 * tg / w:.1f} % of a cold solve "
          f"(target <= 5 %; first call incl. building {first.gradient_wall_s * 1e3:.0f} ms); a 31-solve "
          f"finite-difference gradient costs ~{31 * w:.0f} s -> {31 * w / tg:.0f}x more")

    warm_line(ocp2, a.repeat, w_race, w_one)
    if a.compiled:
        from winglap.ocp.solver.compiled import compiled_ocp
        compiled_ocp(s3100, ds=2.0)  # builds the library or finds it in the cache: not timed
        cw_race, _, _ = median_cold(s3100, 2.0, a.repeat, make=compiled_ocp)
        cw_one, _, cocp = median_cold(s3100, 2.0, a.repeat, race=False, make=compiled_ocp)
        print(f"compiled (--compiled, cached library): cold {cw_race:.2f} s raced, {cw_one:.2f} s in one process")
        warm_line(cocp, a.repeat, cw_race, cw_one, "compiled ")

    if SHARED.exists():
        cat = load_track(SHARED / "Catalunya.csv")
        wc, rc, oc = median_cold(cat, 2.5, max(1, a.repeat - 1))
        wc1, rc1, _ = median_cold(cat, 2.5, 1, race=False)
        print(f"Catalunya ds=2.5: cold wall median {wc:.2f} s (target <= 10 s), lap {rc.lap_time:.3f} s, "
              f"{rc.iterations} it, {rc.n_nodes} nodes [{how(rc)}]; in one process {wc1:.2f} s, "
              f"{rc1.iterations} it, lap {rc1.lap_time:.3f} s")

    if not a.skip_scaling:
        rows = []
        for ds in (4.0, 2.0, 1.0, 0.5):
            code = ("import sys, time, resource;"
                    "from winglap.ocp import LapOCP; from winglap.tracks import load_track;"
                    f"t0=time.perf_counter(); r=LapOCP(load_track('synthetic-3100'), ds={ds}).solve();"
                    # the parent's peak: VmHWM, not ru_maxrss (which keeps the RSS of this benchmark's
                    # process, forked before the exec, ~0.5 GB by now)
                    "hwm=[float(l.split()[1])/1024 for l in open('/proc/self/status') if l.startswith('VmHWM')];"
                    "print(time.perf_counter()-t0, r.n_nodes, r.iterations,"
                    " (hwm or [resource.getrusage(resource.RUSAGE_SELF).ru_maxrss/1024])[0],"
                    " resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss/1024)")
            out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
            t, n, it, mb, mb_child = out.stdout.split()
            # a raced solve runs its second guess in a forked worker beside the parent: the peak
            # is at most the parent's plus the worker's (shared pages counted twice)
            mb = float(mb) + float(mb_child)
            rows.append((ds, float(t), int(n), int(it), mb))
            print(f"  ds={ds}: N={n}, {t[:5]} s, {it} it, peak memory <= {mb:.0f} MB "
                  f"(parent {mb - float(mb_child):.0f} MB + worker {float(mb_child):.0f} MB)")
        N = np.array([r[2] for r in rows], float)
        T = np.array([r[1] for r in rows])
        IT = np.array([r[3] for r in rows], float)
        slope = np.polyfit(np.log(N), np.log(T), 1)[0]
        slope_it = np.polyfit(np.log(N), np.log(T / IT), 1)[0]
        print(f"scaling: wall ~ N^{slope:.2f} over ds in 4..0.5 m (target <= 1.3); per Ipopt iteration "
              f"~ N^{slope_it:.2f} (the iteration counts of a cold start are erratic, so both are printed); "
              f"peak memory at ds=0.5: {rows[-1][4]:.0f} MB (target < 4096)")


if __name__ == "__main__":
    main()
