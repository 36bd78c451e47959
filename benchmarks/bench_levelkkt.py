"""The level-set LDL^T (ocp/solver/levelkkt.c) alone, on the KKT matrix of a solved lap: its
analysis, its factorisation (the first, which works out each entry's bucket, and the later ones
of the same pattern in the same workspace, as inside Ipopt), a solve, against the banded LU with
the Woodbury corner and SuperLU on the same matrix. Medians of ``--repeat`` runs.

    python benchmarks/bench_levelkkt.py [--track synthetic-3100] [--ds 2] [--repeat 40]

The matrix is the design gradient's ``[[H + Sigma_x, J'], [J, -Sigma_g^-1]]`` at the solution
(winglap.ocp.sensitivity), in node order; Ipopt's own has the slacks of the inequality rows as
extra unknowns and is about a fifth larger.
"""
from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import scipy.sparse.linalg as spla

from winglap import REAR_WING, LapOCP, load_track
from winglap.ocp.sensitivity.gradient import RegularisationSensitivity
from winglap.ocp.sensitivity.kkt import BandedPeriodic, LevelFactorizer


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--track", default="synthetic-3100")
    ap.add_argument("--ds", type=float, default=2.0)
    ap.add_argument("--repeat", type=int, default=40)
    a = ap.parse_args(argv)
    ocp = LapOCP(load_track(a.track), ds=a.ds)
    r = ocp.solve(REAR_WING.baseline)
    last = ocp.last_solution
    sens = RegularisationSensitivity(ocp.tr, ocp.derivatives)
    K = sens._matrix(last.x, r.design, last.lam_g, last.lam_x, ordered=True)
    n = K.shape[0]
    print(f"{a.track} ds {a.ds:g}: {ocp.tr.N} nodes, KKT matrix n = {n}, {K.nnz} nonzeros")

    t0 = time.perf_counter()
    lf = LevelFactorizer(K.indices, K.indptr, n)
    if lf.calls is None:
        raise SystemExit("the level-set solver cannot be built here (no C compiler)")
    t_an = time.perf_counter() - t0
    calls, an = lf.calls, lf.an
    vals = K.data[lf.lower]
    A, iw = np.empty(2 * lf.la), np.zeros(2 * lf.liw, np.int32)  # one workspace, as in Ipopt
    times = []
    for _ in range(a.repeat):
        A[:an.nz] = vals
        t0 = time.perf_counter()
        info, maxfrt = calls.factorise(an, A, iw)
        times.append(time.perf_counter() - t0)
        if info[0] != 0:
            raise SystemExit(f"factorisation flag {int(info[0])}")
    first, later = times[0], statistics.median(times[1:]) if len(times) > 1 else float("nan")
    negs = int(info[14])
    b = np.random.default_rng(0).standard_normal(n)
    st = []
    for _ in range(a.repeat):
        x = b.copy()
        t0 = time.perf_counter()
        calls.solve(an, A, iw, maxfrt, x)
        st.append(time.perf_counter() - t0)
    res = np.abs(K @ x - b).max() / np.abs(b).max()

    def median_time(fn) -> float:
        ts = []
        for _ in range(max(3, a.repeat // 8)):
            t0 = time.perf_counter()
            fn()
            ts.append(time.perf_counter() - t0)
        return statistics.median(ts)

    banded = BandedPeriodic(K.indices, K.indptr, n)
    t_band = median_time(lambda: banded.factor(K))
    t_slu = median_time(lambda: spla.splu(K, permc_spec="NATURAL"))
    print(f"level-set: analysis {1e3 * t_an:.1f} ms (the library's load included; the solve's gradient may "
          f"have left it in the cache), factorisation first "
          f"{1e3 * first:.2f} ms, later {1e3 * later:.2f} ms (median of {a.repeat - 1}), solve "
          f"{1e3 * statistics.median(st):.2f} ms, residual {res:.1e}, negative pivots {negs} (rows {ocp.tr.ubg.size})")
    print(f"banded LU + Woodbury corner: factorisation {1e3 * t_band:.2f} ms ({t_band / later:.1f}x the level-set's)")
    print(f"SuperLU (node order): factorisation {1e3 * t_slu:.2f} ms ({t_slu / later:.1f}x)")


if __name__ == "__main__":
    main()
