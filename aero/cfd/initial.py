"""A run started from a converged neighbour instead of the uniform stream.

From the uniform stream the start of a high-lift section is violent (lifts of 30 in the first
iterations); near maximum lift that start can leave the flow separated, and the steady solver
then settles into a stalled, oscillating state the section need not have at that angle
(docs/cfd.md, "NLR 7301").  The remedy of every polar sweep is continuation: start each angle
from the converged flow at the one before.

:func:`map_initial` writes the neighbour's last fields (U, p, k, omega, nut) as the new case's
0/ internal fields, cell by cell from the nearest cell centre of the neighbour, after turning
the neighbour's field with its section: a section turned nose-up by ``rotate_deg`` about the
origin (:func:`winglap.aero.cfd.section.contour_section`'s convention) sees the neighbour's
flow turned with it, so the target's point x takes the neighbour's values at R(-rotate) x, its
velocity turned by R(rotate).  The boundary conditions stay the new case's own.
"""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from . import foam
from .plots import latest_time, read_field
from .section import nose_up

FIELDS = (("U", 3), ("p", 1), ("k", 1), ("omega", 1), ("nut", 1))


def _internal(values: np.ndarray, ncomp: int) -> str:
    n = len(values)
    if ncomp == 1:
        body = "\n".join(f"{v:.9g}" for v in values)
        return f"internalField nonuniform List<scalar>\n{n}\n(\n{body}\n)\n;"
    body = "\n".join(f"({v[0]:.9g} {v[1]:.9g} {v[2]:.9g})" for v in values)
    return f"internalField nonuniform List<vector>\n{n}\n(\n{body}\n)\n;"


def map_initial(case: Path, source: Path, rotate_deg: float = 0.0) -> dict:
    """Write ``source``'s last fields into ``case``'s 0/ (see the module docstring); returns
    what was mapped (source folder, its time, rotation, cells, the largest distance to a
    neighbour's cell centre)."""
    from scipy.spatial import cKDTree

    source = Path(source)
    src_time = latest_time(source)
    c_src, _ = read_field(src_time / "C", 3)
    foam.run_checked(["postProcess", "-func", "writeCellCentres", "-time", "0"], case, "log.writeCellCentres0")
    c_tgt, _ = read_field(case / "0" / "C", 3)
    for p in (case / "0").glob("C*"):
        p.unlink()
    R = nose_up(rotate_deg)
    xz = c_tgt[:, [0, 1]] @ R  # R^T x: the target's points in the neighbour's frame
    dist, idx = cKDTree(c_src[:, [0, 1]]).query(xz)
    for name, ncomp in FIELDS:
        vals, _ = read_field(src_time / name, ncomp)
        vals = np.asarray(vals)
        if vals.ndim < (2 if ncomp > 1 else 1):
            continue  # a uniform field: the new case's own start is as good
        v = vals[idx]
        if ncomp == 3:
            v = v.copy()
            v[:, [0, 1]] = v[:, [0, 1]] @ R.T
        path = case / "0" / name
        text = path.read_text()
        text = re.sub(r"internalField\s+uniform[^;]*;", lambda m: _internal(v, ncomp), text, count=1)
        path.write_text(text)
    return {"source": str(source), "source_time": src_time.name, "rotate_deg": rotate_deg,
            "cells": int(len(c_tgt)), "max_distance_m": float(dist.max())}
