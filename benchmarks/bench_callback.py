"""External wing solver: agreement with the symbolic path, and the calls of the two design loops.

The reference surrogate (seed-incar), evaluated by NumPy, is wrapped as an
external solver (:class:`winglap.aero.callback.ExternalAeroModel`) and counted.

1. Agreement: lap time and dT/dtheta through the wrapper (supplied Jacobian
   and central finite differences) against the symbolic model, at the
   baseline and at a design with variables on their bounds.
2. The lap-optimal wing on synthetic-3100 twice: the plain outer loop
   (``lap_optimal_outer``, L-BFGS-B, one wing value + one Jacobian per lap
   solve) and the trust region on a local wing model
   (``winglap.studies.external_trust_region.lap_optimal_trust_region``).  Prints the wing-solver
   calls of both (value, finite-difference and Jacobian calls; a Jacobian
   call counts as one call), their ratio, the optima and their difference
   in normalised coordinates (all variables, and those whose 1e-2 move
   changes the lap time by more than 1e-5 s), the lap times and wall times.
   Also the projected Newton loop on the symbolic model (exact Hessian) as a
   third optimum (``--no-reference`` skips it), and every optimum re-solved
   cold: each loop reports the lap of its own chain of warm starts, and the
   lap NLP being non-convex, a chain can end in a worse local trajectory.

    python benchmarks/bench_callback.py [--ds 4] [--jacobian user|fd|both] [--delay S]
                                        [--cost-per-call S] [--no-reference] [--json FILE]

``--delay S`` sleeps S seconds in every wing call (a slow solver for real);
``--cost-per-call S`` only adds ``calls x S`` to the printed wall times as
what a solver of that cost would add (arithmetic, labelled as such).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import casadi as ca
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from winglap.aero import REAR_WING, ExternalAeroModel, get_model  # noqa: E402
from winglap.studies.optimise import lap_optimal_newton, lap_optimal_outer  # noqa: E402
from winglap.ocp.solver.lap import IpoptSettings, LapOCP  # noqa: E402
from winglap.studies.external_trust_region import lap_optimal_trust_region, lap_sensitivity  # noqa: E402
from winglap.tracks import load_track  # noqa: E402

SP = REAR_WING
SYM = get_model("seed-incar")
_th = ca.SX.sym("theta", len(SP))
_JAC = ca.Function("seed_jacobian", [_th], [ca.jacobian(SYM.casadi_function()(_th), _th)])


def make_solver(delay: float):
    def wing(theta):
        if delay:
            time.sleep(delay)
        w = SYM.wing(np.asarray(theta, float))
        return [float(w.CLA), float(w.CDA), float(w.x_CoP)]

    def jacobian(theta):
        if delay:
            time.sleep(delay)
        return np.array(_JAC(theta))

    return wing, jacobian


def wrapped(mode: str, delay: float, name: str) -> ExternalAeroModel:
    wing, jac = make_solver(delay)
    return ExternalAeroModel(wing, jac if mode == "user" else "fd", name=name)


def agreement(track, ds, designs) -> list[dict]:
    rows = []
    ip = IpoptSettings(tol=1e-10)
    for label, theta in designs:
        ref = LapOCP(track, ds=ds, model=SYM, ipopt=ip).solve(theta)
        for mode in ("user", "fd"):
            ext = wrapped(mode, 0.0, f"agree-{mode}")
            r = LapOCP(track, ds=ds, model=ext, ipopt=ip).solve(theta)
            rows.append({
                "design": label, "jacobian": mode,
                "lap_rel": abs(r.lap_time / ref.lap_time - 1),
                "grad_rel": float(np.abs(r.dT_dtheta - ref.dT_dtheta).max() / np.abs(ref.dT_dtheta).max()),
                "calls": ext.calls.as_dict(),
            })
    return rows


def compare(track, ds, mode, delay, cost_per_call, reference) -> dict:
    D = SP.high - SP.low
    ext_p = wrapped(mode, delay, f"plain-{mode}")
    t0 = time.perf_counter()
    plain = lap_optimal_outer(LapOCP(track, ds=ds, model=ext_p), max_solves=300, progress=False)
    wall_p = time.perf_counter() - t0
    ext_t = wrapped(mode, delay, f"tr-{mode}")
    t0 = time.perf_counter()
    tr = lap_optimal_trust_region(LapOCP(track, ds=ds, model=ext_t), progress=False)
    wall_t = time.perf_counter() - t0

    sym = LapOCP(track, ds=ds, model=SYM)
    r = sym.solve(plain.theta)
    dT = lap_sensitivity(r.dT_dtheta * D, sym.design_hessian() * np.outer(D, D))
    sensitive = dT > 1e-5
    zp, zt = SP.normalise(plain.theta), SP.normalise(tr.theta)
    # each loop's lap comes from its own chain of warm starts; the lap NLP is non-convex, so a
    # chain can end in a worse local trajectory: re-solve both optima cold with the symbolic model
    cold = {"plain": r.lap_time, "trust_region": sym.solve(tr.theta).lap_time}
    out = {
        "jacobian": mode, "ds": ds,
        "plain": {"calls": ext_p.calls.as_dict(), "lap_solves": plain.n_solves, "lap": plain.lap,
                  "wall_s": wall_p, "message": plain.message, "z": zp.tolist()},
        "trust_region": {"calls": ext_t.calls.as_dict(), "lap_solves": tr.n_lap_solves, "lap": tr.lap,
                         "wall_s": wall_t, "message": tr.message, "z": zt.tolist(),
                         "iterations": len(tr.iterations),
                         "rejected": sum(not it.accepted for it in tr.iterations)},
        "ratio_total": ext_t.calls.total / ext_p.calls.total,
        "ratio_function_calls": ext_t.calls.function_calls / ext_p.calls.function_calls,
        "dz_all": float(np.abs(zt - zp).max()),
        "dz_sensitive": float(np.abs(zt - zp)[sensitive].max()),
        "negligible": [n for n, s in zip(SP.names, sensitive) if not s],
        "sensitivity_s": dict(zip(SP.names, dT.tolist())),
        "cost_per_call": cost_per_call,
        "cold_lap": cold,
    }
    if reference:
        t0 = time.perf_counter()
        nt = lap_optimal_newton(LapOCP(track, ds=ds, model=SYM), max_solves=60, progress=False)
        zn = SP.normalise(nt.theta)
        out["newton"] = {"lap": nt.lap, "lap_solves": nt.n_solves, "wall_s": time.perf_counter() - t0,
                         "z": zn.tolist(), "message": nt.message,
                         "dz_plain_sensitive": float(np.abs(zp - zn)[sensitive].max()),
                         "dz_tr_sensitive": float(np.abs(zt - zn)[sensitive].max())}
        cold["newton"] = sym.solve(nt.theta).lap_time
    return out


def print_agreement(rows):
    print("agreement with the symbolic seed-incar path (Ipopt tol 1e-10):")
    for r in rows:
        c = r["calls"]
        print(f"  {r['design']:>8s}  {r['jacobian']:4s}: lap rel diff {r['lap_rel']:.1e}, gradient rel diff "
              f"{r['grad_rel']:.1e} (max |dg| / max |g|); wing calls value {c['value']}, fd {c['fd']}, "
              f"jacobian {c['jacobian']}")


def print_compare(d):
    p, t = d["plain"], d["trust_region"]
    print(f"\nlap-optimal wing, synthetic-3100, ds = {d['ds']} m, Jacobian {d['jacobian']}:")
    for label, x in (("plain outer loop", p), ("trust region    ", t)):
        c = x["calls"]
        extra = f", {x['iterations']} iterations ({x['rejected']} rejected)" if "iterations" in x else ""
        print(f"  {label}: {c['total']:5d} wing calls (value {c['value']}, fd {c['fd']}, jacobian {c['jacobian']}), "
              f"{x['lap_solves']} lap solves{extra}, lap {x['lap']:.6f} s, wall {x['wall_s']:.1f} s "
              f"[{x['message']}]")
    print(f"  calls ratio trust region / plain: {d['ratio_total']:.3f} (all calls), "
          f"{d['ratio_function_calls']:.3f} (wing-function calls only)")
    if d["cost_per_call"]:
        s = d["cost_per_call"]
        print(f"  at {s:g} s per wing call the loops would take about "
              f"{p['wall_s'] + s * p['calls']['total']:.0f} s (plain) and {t['wall_s'] + s * t['calls']['total']:.0f} s "
              f"(trust region) [measured wall + calls x {s:g} s]")
    print(f"  optimum difference |z_tr - z_plain|: {d['dz_sensitive']:.1e} on the variables that matter, "
          f"{d['dz_all']:.1e} on all (negligible: {', '.join(d['negligible']) or 'none'}; "
          f"a 1e-2 move changes the lap by < 1e-5 s)")
    print("  the optima re-solved cold (symbolic model): " + ", ".join(
        f"{k.replace('_', ' ')} {v:.6f} s" for k, v in d["cold_lap"].items()))
    print("  z plain: " + " ".join(f"{v:.4f}" for v in p["z"]))
    print("  z tr   : " + " ".join(f"{v:.4f}" for v in t["z"]))
    if "newton" in d:
        n = d["newton"]
        print(f"  reference (projected Newton, symbolic, exact Hessian): lap {n['lap']:.6f} s in {n['lap_solves']} "
              f"solves, {n['wall_s']:.1f} s; |z - z_newton| on the variables that matter: plain "
              f"{n['dz_plain_sensitive']:.1e}, trust region {n['dz_tr_sensitive']:.1e}")


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--ds", type=float, default=4.0, help="grid step [m] (default 4, the wedge study's)")
    ap.add_argument("--jacobian", choices=["user", "fd", "both"], default="user")
    ap.add_argument("--delay", type=float, default=0.0, help="seconds of sleep in every wing call")
    ap.add_argument("--cost-per-call", type=float, default=60.0,
                    help="print the wall time a solver of this cost per call would add (default 60 s)")
    ap.add_argument("--no-reference", action="store_true", help="skip the symbolic Newton reference optimum")
    ap.add_argument("--skip-agreement", action="store_true")
    ap.add_argument("--json", default=None, metavar="FILE")
    a = ap.parse_args(argv)

    track = load_track("synthetic-3100")
    out = {}
    if not a.skip_agreement:
        bounds = SP.from_mapping({"chord": 0.22, "flap2_deg": 28.0, "gurney_mm": 0.0, "wing_AoA_deg": 6.0,
                                  "trailing_edge_thickness_mm": 3.0, "dihedral_deg": 4.0})
        out["agreement"] = agreement(track, a.ds, [("baseline", SP.baseline), ("bounds", bounds)])
        print_agreement(out["agreement"])
    modes = ["user", "fd"] if a.jacobian == "both" else [a.jacobian]
    out["compare"] = []
    for mode in modes:
        d = compare(track, a.ds, mode, a.delay, a.cost_per_call, not a.no_reference)
        out["compare"].append(d)
        print_compare(d)
    if a.json:
        Path(a.json).write_text(json.dumps(out, indent=2))
        print(f"\nwrote {a.json}")


if __name__ == "__main__":
    main()
