"""Compiled-solve benchmark. Prints measured medians and ratios from one run.

Problem: synthetic-3100 at ds = 2 m (1550 nodes), aero seed-incar, baseline design, cold starts.
Modes, measured in interleaved rounds (so machine load hits all alike):

* ``compiled``  -- :class:`winglap.ocp.solver.compiled.CompiledLapOCP`: the NLP functions as C in a shared library;
* ``vm``        -- the very same Function objects (oracle + hand-built grad_f/jac_g/hess_lag)
                   handed to nlpsol uncompiled, i.e. evaluated by CasADi's virtual machine;
                   this is exactly :class:`winglap.ocp.solver.lap.LapOCP`'s default, the fastest uncompiled
                   mode the product offers (``lapocp`` below is LapOCP itself, to show it);
* ``casadi-ad`` (``--with-ad``) -- nlpsol on the MX NLP with CasADi's own derivatives, for scale.

Two times per mode: the Ipopt call alone (same x0, same bounds), and the whole
``LapOCP.solve`` (initial guess + Ipopt + dT/dtheta + result assembly, as ``winglap solve``
reports).  Build: code generation and compile time of a fresh library, and the generated C size.

    python benchmarks/bench_compiled.py [--repeat 5] [--ds 2] [--with-ad]
"""
from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import casadi as ca

from winglap.ocp.export_c.functions import nlp_cfunctions
from winglap.ocp.solver.compiled import build_library, compiled_ocp
from winglap.ocp.solver.lap import LapOCP
from winglap.tracks import load_track


def code_split(c_file: Path) -> tuple[int, int]:
    """(bytes of constant tables, bytes of code) of a CasADi-generated C file."""
    src = c_file.read_text()
    i = src.find("static int casadi_f")
    return (i, len(src) - i) if i > 0 else (0, len(src))


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--ds", type=float, default=2.0)
    ap.add_argument("--with-ad", action="store_true", help="also time CasADi's automatic NLP derivatives")
    a = ap.parse_args(argv)
    track = load_track("synthetic-3100")

    # -- build: a fresh library (no cache) ------------------------------------------------
    with tempfile.TemporaryDirectory() as tmp:
        ref = LapOCP(track, ds=a.ds)
        t0 = time.perf_counter()
        info = build_library(ref, tmp)
        build_s = time.perf_counter() - t0
        tables, code = code_split(info.path.parent / "winglap_lap_cs.c")
        print(f"synthetic-3100 ds={a.ds:g} ({ref.tr.N} nodes, {ref.tr.nx} variables, {8 * ref.tr.N} constraints)")
        print(f"build: generate {info.generate_s:.2f} s + compile {info.compile_s:.2f} s (target <= 60 s) "
              f"= {build_s:.2f} s with hashing; C {info.c_bytes / 1e6:.2f} MB "
              f"({tables / 1e6:.2f} MB constant sparsity/index tables, {code / 1e3:.0f} kB code), "
              f"library {info.lib_bytes / 1e6:.2f} MB")
        t0 = time.perf_counter()
        comp = compiled_ocp(track, ds=a.ds, cache_dir=tmp)
        print(f"cached reuse: OCP build incl. cache lookup and loading {time.perf_counter() - t0:.2f} s "
              f"(cached={comp.library.cached})")

        # -- the same Function objects, uncompiled ----------------------------------------
        lap = LapOCP(track, ds=a.ds)
        funs = {cf.name: cf.fun for cf in nlp_cfunctions(lap.tr, lap.derivatives)}
        vm_opts = dict(lap.nlpsol_options)
        vm_opts.update(grad_f=funs["lap_grad_f"], jac_g=funs["lap_jac_g"], hess_lag=funs["lap_hess_lag"])
        vm = ca.nlpsol("lap_vm", "ipopt", funs["lap_fg"], vm_opts)
        solvers = {"compiled": comp.solver, "vm": vm, "lapocp": lap.solver}
        if a.with_ad:
            ad_opts = {k: v for k, v in lap.nlpsol_options.items() if k not in ("grad_f", "jac_g", "hess_lag")}
            solvers["casadi-ad"] = ca.nlpsol("lap_ad", "ipopt", lap.tr.nlp, ad_opts)

        theta = lap.space.baseline
        x0 = lap.initial_guess(theta)
        args = dict(x0=x0, p=theta, lbx=lap.tr.lbx, ubx=lap.tr.ubx, lbg=lap.tr.lbg, ubg=lap.tr.ubg)
        ipopt = {k: [] for k in solvers}
        fevals = {k: [] for k in solvers}
        iters, f_opt = {}, {}
        full = {"compiled": [], "lapocp": []}
        laps, grads = {}, {}
        for _ in range(a.repeat):
            for name, S in solvers.items():
                t0 = time.perf_counter()
                sol = S(**args)
                ipopt[name].append(time.perf_counter() - t0)
                st = S.stats()
                fevals[name].append(sum(v for k, v in st.items() if k.startswith("t_wall_nlp")))
                iters[name], f_opt[name] = st["iter_count"], float(sol["f"])
            for name, o in (("compiled", comp), ("lapocp", lap)):
                r = o.solve(theta)
                full[name].append(r.solve_wall_s)
                laps[name], grads[name] = r, r.dT_dtheta

        med = {k: statistics.median(v) for k, v in ipopt.items()}
        mfe = {k: statistics.median(v) for k, v in fevals.items()}
        print(f"\nIpopt call alone (median of {a.repeat}; function evaluations inside it):")
        for k in solvers:
            print(f"  {k:10s} {med[k]:6.3f} s  (functions {mfe[k]:.3f} s)  {iters[k]} iterations, f* = {f_opt[k]:.15g}")
        print(f"  ratio vm / compiled        = {med['vm'] / med['compiled']:.2f}x  (target >= 1.5)")
        print(f"  ratio LapOCP / compiled    = {med['lapocp'] / med['compiled']:.2f}x  (target >= 1.0)")
        print(f"  function evaluations       : {mfe['vm'] / mfe['compiled']:.1f}x faster compiled")
        if "casadi-ad" in med:
            print(f"  ratio casadi-ad / compiled = {med['casadi-ad'] / med['compiled']:.2f}x")
        fm = {k: statistics.median(v) for k, v in full.items()}
        print(f"\nwhole LapOCP.solve (guess + Ipopt + dT/dtheta; median of {a.repeat}):")
        print(f"  compiled {fm['compiled']:.3f} s, LapOCP {fm['lapocp']:.3f} s -> "
              f"{fm['lapocp'] / fm['compiled']:.2f}x")
        rc, ru = laps["compiled"], laps["lapocp"]
        dg = max(abs(g1 - g2) for g1, g2 in zip(grads["compiled"], grads["lapocp"]))
        print(f"agreement: lap {rc.lap_time:.12f} s vs {ru.lap_time:.12f} s (rel {abs(rc.lap_time / ru.lap_time - 1):.1e}), "
              f"iterations {rc.iterations} vs {ru.iterations}, max |d dT/dtheta| {dg:.1e}")


if __name__ == "__main__":
    main()
