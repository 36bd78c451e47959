"""The lap-time gradient of the ``viscous`` aero model against finite differences of re-solved laps.

On the parameter route the design gradient is the chain rule dT/dtheta = J(theta)' dT/da, with
dT/da from the NLP's multipliers and J the model's JAX Jacobian.  This checks every one of the
15 entries at a few random designs against central differences of lap times re-solved at
theta +- h e_i, the way tests/test_gradient.py checks the symbolic models:

* the laps are solved tightly (Ipopt ``tol`` 1e-11, as the slow gradient tests) and the
  re-solves are warm-started from the base solution (a cold re-solve can land in a
  neighbouring local minimum, which is not the derivative of this branch);
* two steps, 1e-3 and 2e-4 of the variable's range, are both computed and printed; an entry
  passes if either is within the tolerance (tests/test_gradient.py's rule: a step that
  straddles a change of constraint activity biases the difference, and the model's own
  curvature gives the larger step a truncation error; a wrong gradient fails both).

The error of entry i is |g_i - fd_i| / max(|g_i|, floor_i).  The floor is 1e-3 of the largest
entry in range-scaled terms, floor_i = 1e-3 max_j |g_j| r_j / r_i (r the variables' ranges: the
entries have different units, so "largest" is only meaningful for g_j r_j, the lap-time change
across the whole range of variable j).  An entry below the floor moves the lap by less than
1e-3 of what the strongest variable does; its relative error is then measured against the
floor, which keeps entries that are zero or nearly so from dividing by noise.

The designs: a seeded scrambled Sobol sample of the design box shrunk by ``--margin`` (5 %)
of each range at both ends, so that no step leaves the box.

    python benchmarks/bench_viscous_gradient.py [--designs 4] [--ds 2] [--seed 0] [--tol 1e-4]

Prints a table per design and the largest error; exits 1 if any entry exceeds the tolerance
(or a solve fails).  The first call of the model's Jacobian compiles it with JAX (~30-50 s).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from winglap.aero import REAR_WING
from winglap.ocp.solver.lap import IpoptSettings, LapOCP, SolveError
from winglap.tracks import load_track

#: FD steps as fractions of each variable's range (tests/test_gradient.py's)
STEPS = (1e-3, 2e-4)
#: the floor of the relative error: this fraction of the largest range-scaled entry
FLOOR_FRACTION = 1e-3
#: Ipopt's tolerance of the base and re-solved laps (tests/test_gradient.py's slow tests)
TOL = 1e-11


def model_source() -> str:
    """The commit and the state of the aero model's sources this run imported (other changes may be
    under way in the checkout): HEAD, and a hash of aero/ as it is on disk."""
    import hashlib
    import subprocess

    root = Path(__file__).resolve().parents[1]
    head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root, capture_output=True, text=True).stdout
    dirty = subprocess.run(["git", "status", "--porcelain", "--", "aero"], cwd=root, capture_output=True,
                           text=True).stdout.split()
    h = hashlib.sha256(b"".join(f.read_bytes() for f in sorted((root / "aero").rglob("*.py")))).hexdigest()
    return f"HEAD {head.strip()}, aero/ sha256 {h[:12]}" + (f", uncommitted: {' '.join(dirty[1::2])}" if dirty else "")


def designs(n: int, seed: int = 0, margin: float = 0.05) -> np.ndarray:
    """``n`` scrambled-Sobol designs inside the box shrunk by ``margin`` of each range at both ends."""
    from scipy.stats import qmc

    rng = REAR_WING.high - REAR_WING.low
    u = qmc.Sobol(d=len(REAR_WING.names), scramble=True, seed=seed).random(n)
    return qmc.scale(u, REAR_WING.low + margin * rng, REAR_WING.high - margin * rng)


def check_design(ocp: LapOCP, theta: np.ndarray) -> dict:
    """Solve at ``theta`` and compare every entry of dT/dtheta with central differences.

    Returns {"T", "g", "fd", "step", "err", "floor", "fd_all"}; raises SolveError if the base or
    a re-solve does not converge."""
    base = ocp.solve(theta)
    warm = ocp.last_solution
    g = np.array(base.dT_dtheta, float)
    rng = REAR_WING.high - REAR_WING.low
    floor = FLOOR_FRACTION * np.max(np.abs(g) * rng) / rng
    n = len(g)
    fd, step, err = np.full(n, np.nan), np.full(n, np.nan), np.full(n, np.nan)
    fd_all = []
    for i in range(n):
        tried = []
        for s in STEPS:
            h = s * rng[i]
            tp, tm = base.design.copy(), base.design.copy()
            tp[i] += h
            tm[i] -= h
            d = (ocp.solve(tp, warm=warm).lap_time - ocp.solve(tm, warm=warm).lap_time) / (2 * h)
            e = abs(g[i] - d) / max(abs(g[i]), floor[i])
            tried.append((e, s, d))
        e, s, d = min(tried)
        fd[i], step[i], err[i] = d, s, e
        fd_all.append([(s_, d_, e_) for e_, s_, d_ in tried])
    return {"T": base.lap_time, "iterations": base.iterations, "g": g, "fd": fd, "step": step,
            "err": err, "floor": floor, "fd_all": fd_all, "dT_da": np.array(base.dT_da, float),
            "wing": dict(base.wing)}


def print_table(k: int, theta: np.ndarray, res: dict, rel_tol: float) -> None:
    w = res["wing"]
    print(f"design {k}: lap {res['T']:.6f} s ({res['iterations']} it), CLA {w['CLA']:.4f}, "
          f"CDA {w['CDA']:.4f}, x_CoP {w['x_CoP']:.4f}; dT/da = {np.array2string(res['dT_da'], precision=5)}")
    heads = "".join(f" {'err h=' + format(s, 'g'):>12s}" for s in STEPS)
    print(f"  {'variable':<28s} {'theta':>10s} {'g (multipliers)':>16s} {'g_fd (best h)':>16s} {'best h':>7s} "
          f"{'floor':>10s}{heads} {'rel err':>10s}  ok")
    for i, name in enumerate(REAR_WING.names):
        ok = res["err"][i] <= rel_tol
        each = "".join(f" {e:12.2e}" for _, _, e in res["fd_all"][i])
        print(f"  {name:<28s} {theta[i]:10.4f} {res['g'][i]:16.9e} {res['fd'][i]:16.9e} {res['step'][i]:7.0e} "
              f"{res['floor'][i]:10.3e}{each} {res['err'][i]:10.2e}  {'yes' if ok else 'NO'}")
    print(flush=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--designs", type=int, default=4)
    ap.add_argument("--ds", type=float, default=2.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--margin", type=float, default=0.05, help="distance from the bounds, fraction of the range")
    ap.add_argument("--tol", type=float, default=1e-4, help="largest relative error allowed")
    ap.add_argument("--track", default="synthetic-3100")
    a = ap.parse_args(argv)

    ocp = LapOCP(load_track(a.track), ds=a.ds, model="viscous", ipopt=IpoptSettings(tol=TOL))
    ocp.model.outputs(ocp.space.baseline)  # import the model's modules now, then say which sources
    print(f"model sources: {model_source()}")
    print(f"viscous lap-time gradient vs central differences: {a.track}, ds={a.ds} ({ocp.tr.N} nodes), "
          f"Ipopt tol {TOL:g}, warm re-solves, steps {STEPS} of the range, floor {FLOOR_FRACTION:g} of the "
          f"largest range-scaled entry, tolerance {a.tol:g}\n", flush=True)
    worst, failed, t0 = 0.0, [], time.perf_counter()
    for k, theta in enumerate(designs(a.designs, a.seed, a.margin)):
        tk = time.perf_counter()
        try:
            res = check_design(ocp, theta)
        except SolveError as e:
            print(f"design {k}: solve failed: {e}\n", flush=True)
            failed.append((k, "solve failed"))
            continue
        print_table(k, theta, res, a.tol)
        print(f"  ({time.perf_counter() - tk:.0f} s)\n", flush=True)
        worst = max(worst, float(np.max(res["err"])))
        failed += [(k, REAR_WING.names[i]) for i in np.flatnonzero(res["err"] > a.tol)]
    print(f"max relative error over {a.designs} designs x {len(REAR_WING.names)} entries: {worst:.3e} "
          f"(tolerance {a.tol:g}); {time.perf_counter() - t0:.0f} s")
    if failed:
        print(f"FAILED: {failed}")
        return 1
    print("all entries within the tolerance")
    return 0


if __name__ == "__main__":
    sys.exit(main())
