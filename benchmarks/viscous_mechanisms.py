"""The gradients of docs/wing_model.md's table "Every design variable's mechanism".

At the baseline design, for every design variable: dT/dtheta of the lap time (synthetic-3100,
ds 2 m, cold solve, from the NLP multipliers) and the derivatives of the installed wing's L/D,
CLA and CDA (the model's Jacobian, JAX).  Prints the table's numeric columns in Markdown.

Run: ``python benchmarks/viscous_mechanisms.py [--track synthetic-3100] [--ds 2] [--aero viscous]``.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--track", default="synthetic-3100")
    ap.add_argument("--ds", type=float, default=2.0)
    ap.add_argument("--aero", default="viscous")
    args = ap.parse_args(argv)

    from winglap.aero import REAR_WING, get_model
    from winglap.ocp.solver.lap import LapOCP
    from winglap.ocp.solver.settings import OK_STATUSES
    from winglap.tracks import load_track

    model = get_model(args.aero)
    theta = REAR_WING.baseline
    r = LapOCP(load_track(args.track), ds=args.ds, model=args.aero).solve(theta)
    if r.status not in OK_STATUSES:
        raise SystemExit(f"the baseline lap on {args.track} did not converge: {r.status}")
    cla, cda, _ = (float(v) for v in model.evaluate(theta))
    J = np.asarray(model.jacobian(theta))
    d_ld = (J[0] * cda - cla * J[1]) / cda**2
    print(f"baseline on {args.track}, ds {args.ds} m, aero {args.aero}: lap {r.lap_time:.4f} s, "
          f"wing CLA {cla:.4f}, CDA {cda:.4f}, L/D {cla / cda:.3f}")
    print("| variable | dT/dtheta | d(L/D)/dtheta | dCLA | dCDA |")
    print("|---|---|---|---|---|")
    for i, v in enumerate(REAR_WING.variables):
        unit = f" s/{v.unit}" if v.unit != "-" else " s/-"
        print(f"| `{v.name}` | {r.dT_dtheta[i]:+.4g}{unit} | {d_ld[i]:+.4g} /{v.unit} | {J[0, i]:+.3g} | "
              f"{J[1, i]:+.3g} |")
    return {"dT": r.dT_dtheta, "dLD": d_ld, "J": J}


if __name__ == "__main__":
    main()
