"""Plots of a finished run from its cell data: the pressure coefficient along every element and
the pressure field around the section (matplotlib, no OpenFOAM post-processing beyond the cell
centres of ``postProcess -func writeCellCentres``)."""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from .section import Section


def latest_time(case: Path) -> Path:
    """The latest time folder of a case (not 0)."""
    times = []
    for p in case.iterdir():
        try:
            t = float(p.name)
        except ValueError:
            continue
        if p.is_dir() and t > 0:
            times.append((t, p))
    if not times:
        raise FileNotFoundError(f"no solution time folder in {case}")
    return max(times)[1]


def _values(block: str, ncomp: int) -> np.ndarray | float | None:
    """The numbers of an ASCII ``uniform x`` or ``nonuniform List<...> N ( ... )`` entry."""
    m = re.search(r"nonuniform\s+List<\w+>\s*(\d+)\s*\(", block)
    if m:
        n = int(m.group(1))
        body = block[m.end():]
        end = body.index("\n)")
        nums = np.array(body[:end].replace("(", " ").replace(")", " ").split(), dtype=float)
        return nums.reshape(n, ncomp) if ncomp > 1 else nums
    m = re.search(r"uniform\s+\(?([-+0-9.eE ]+)\)?\s*;", block)
    if m:
        v = np.array(m.group(1).split(), dtype=float)
        return v if ncomp > 1 else float(v[0])
    return None


def read_field(path: Path, ncomp: int = 1) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """(internal values, {patch: boundary values}) of an ASCII OpenFOAM field file."""
    text = path.read_text()
    i = text.index("internalField")
    j = text.index("boundaryField")
    internal = _values(text[i:j], ncomp)
    patches: dict[str, np.ndarray] = {}
    bf = text[j:]
    for m in re.finditer(r"\n    (\w+)\n    \{(.*?)\n    \}", bf, re.S):
        v = _values(m.group(2), ncomp)
        if v is not None and not isinstance(v, float):
            patches[m.group(1)] = v
    return internal, patches


def patch_cells(case: Path) -> dict[str, np.ndarray]:
    """The owner cell of every face of every patch (constant/polyMesh, ASCII)."""
    mesh = case / "constant" / "polyMesh"
    text = (mesh / "owner").read_text()
    m = re.search(r"\n(\d+)\s*\n\(", text)
    n = int(m.group(1))
    owner = np.array(text[m.end():].split(")")[0].split()[:n], dtype=int)
    out = {}
    for b in re.finditer(r"\n\s*(\w+)\s*\n\s*\{([^}]*)\}", (mesh / "boundary").read_text()):
        nf = re.search(r"nFaces\s+(\d+);", b.group(2))
        sf = re.search(r"startFace\s+(\d+);", b.group(2))
        if nf and sf:
            out[b.group(1)] = owner[int(sf.group(1)):int(sf.group(1)) + int(nf.group(1))]
    return out


def surface_cp(case: Path, section: Section) -> dict[str, dict[str, np.ndarray]]:
    """Per element: face-centre x, z [m] and the pressure coefficient p / (U^2 / 2) (the wall's
    zero-gradient pressure: the value of the cell next to the face)."""
    t = latest_time(case)
    p_i, _ = read_field(t / "p")
    _, c_b = read_field(t / "C", 3)
    cells = patch_cells(case)
    q = 0.5 * section.speed**2
    out = {}
    for e in section.elements:
        xyz = c_b[e.name]
        out[e.name] = {"x": xyz[:, 0], "z": xyz[:, 1], "cp": np.asarray(p_i)[cells[e.name]] / q}
    return out


def plot_case(case: Path, section: Section) -> dict[str, str]:
    """Write ``cp.png`` (pressure coefficient along each element against x / c_ref) and
    ``pressure.png`` (the pressure-coefficient field around the section); their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.path import Path as MPath
    from matplotlib.tri import Triangulation

    c = section.c_ref
    x_le = min(e.leading_edge[0] for e in section.elements)
    cp = surface_cp(case, section)
    colours = ["tab:blue", "tab:orange", "tab:green", "tab:red"]
    fig, ax = plt.subplots(figsize=(8, 5))
    for col, e in zip(colours, section.elements):
        d = cp[e.name]
        along, side = _chordwise(d["x"], d["z"], e)
        for sel, style, label in ((side, "-", f"{e.name}, suction side"), (~side, "--", "pressure side")):
            order = np.argsort(along[sel], kind="stable")
            ax.plot((d["x"][sel][order] - x_le) / c, d["cp"][sel][order], style, lw=1.0, color=col,
                    label=label if e is section.elements[0] or label != "pressure side" else None)
    ax.invert_yaxis()
    ax.set_xlabel("x / c (from the leading edge, along the free stream)")
    ax.set_ylabel("pressure coefficient Cp (negative up)")
    ax.set_title(f"{section.name}: surface pressure, Re {section.reynolds:.3g}"
                 + (f", ground at {section.ground_z:.2f} m" if section.ground_z is not None else ""))
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    cp_png = case / "cp.png"
    fig.savefig(cp_png, dpi=120)
    plt.close(fig)

    t = latest_time(case)
    p_i, _ = read_field(t / "p")
    c_i, _ = read_field(t / "C", 3)
    x0, x1, z0, z1 = section.bounds()
    pad = 0.6 * c
    box = (x0 - pad, x1 + pad, z0 - pad, z1 + pad)
    sel = (c_i[:, 0] > box[0]) & (c_i[:, 0] < box[1]) & (c_i[:, 1] > box[2]) & (c_i[:, 1] < box[3])
    x, z, val = c_i[sel, 0], c_i[sel, 1], np.asarray(p_i)[sel] / (0.5 * section.speed**2)
    tri = Triangulation(x, z)
    cx, cz = x[tri.triangles].mean(axis=1), z[tri.triangles].mean(axis=1)
    inside = np.zeros(len(cx), bool)
    for e in section.elements:
        inside |= MPath(e.loop()).contains_points(np.stack([cx, cz], axis=1))
    # and the Delaunay triangles that reach across an element (an edge's mid-point inside it)
    for i in range(3):
        a, b = tri.triangles[:, i], tri.triangles[:, (i + 1) % 3]
        mid = np.stack([0.5 * (x[a] + x[b]), 0.5 * (z[a] + z[b])], axis=1)
        for e in section.elements:
            inside |= MPath(e.loop()).contains_points(mid)
    tri.set_mask(inside)
    lim = np.percentile(np.abs(val), 99)
    fig, ax = plt.subplots(figsize=(10, 6))
    levels = np.linspace(-lim, min(1.0, lim), 41)
    cs = ax.tricontourf(tri, np.clip(val, levels[0], levels[-1]), levels=levels, cmap="RdBu_r")
    for e in section.elements:
        loop = e.loop()
        ax.fill(loop[:, 0], loop[:, 1], color="0.35", lw=0)
    if section.ground_z is not None and box[2] <= 0.0:
        ax.axhline(0.0, color="k", lw=2)
    ax.set_xlim(box[0], box[1])
    ax.set_ylim(box[2], box[3])
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("z [m]")
    fig.colorbar(cs, ax=ax, label="pressure coefficient Cp")
    ground = (f", the moving ground {section.ground_z:.2f} m below the mainplane's leading edge"
              if section.ground_z is not None else "")
    ax.set_title(f"{section.name}: pressure field (cell values){ground}", fontsize=10)
    fig.tight_layout()
    field_png = case / "pressure.png"
    fig.savefig(field_png, dpi=120)
    plt.close(fig)
    return {"cp": str(cp_png), "pressure": str(field_png)}


def _chordwise(x: np.ndarray, z: np.ndarray, e) -> tuple[np.ndarray, np.ndarray]:
    """Each face's position along its surface (the arc length from the leading edge of the
    nearest point of the outline's upper or lower surface, plus the face's offset along the
    surface there: the order in which the plot joins the faces, right also where a surface
    turns back on itself, as a cove does) and whether it lies on the
    suction side (nearer the upper surface than the lower surface and the tail's points before
    the upper surface's end: the tail's last point is ``upper[-1]`` itself, which would otherwise
    take the upper surface's faces at the trailing edge)."""
    pts = np.stack([x, z], axis=1)

    def nearest(curve):
        d = np.sqrt(((pts[:, None, :] - curve[None, :, :]) ** 2).sum(-1))
        i = d.argmin(axis=1)
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(curve, axis=0), axis=1))])
        tan = np.gradient(curve, axis=0)
        tan /= np.maximum(np.linalg.norm(tan, axis=1, keepdims=True), 1e-300)
        return d.min(axis=1), arc[i] + ((pts - curve[i]) * tan[i]).sum(axis=1)

    d_up, s_up = nearest(e.upper)
    other = np.vstack([e.lower, e.tail[:-1]]) if len(e.tail) > 1 else e.lower
    d_lo, s_lo = nearest(other)
    side = d_up < d_lo
    return np.where(side, s_up, s_lo), side
