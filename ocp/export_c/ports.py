"""The documented C functions of the export: every input and output with its name, shape, and
the name, unit and meaning of its elements; the header text made from them; the plain-array
wrapper of a small function."""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from winglap.aero import AeroModel
from winglap.aero.base import WING_OUTPUT_TABLE
from winglap.ocp.nlp.layout import CONTROLS, PATH, STATES

#: bump when the generated C changes for reasons the sources do not show
GENERATOR_VERSION = 1

PREFIX = "winglap"
CS = "cs"  # infix of the raw CasADi-API functions: winglap_cs_<name>

# -- metadata: names, units and meaning of every input/output element ---------
STATE = tuple((q.name, q.unit, q.doc) for q in STATES)
CONTROL = tuple((q.name, q.unit, q.doc) for q in CONTROLS)
PATH_ROWS = tuple((q.name, q.unit, q.doc) for q in PATH)
DXDS = (
    ("dn_ds", "m/m", "d n / d s"),
    ("dxi_ds", "rad/m", "d xi / d s"),
    ("dvx_ds", "1/s", "d vx / d s  (= vx_dot * dt/ds)"),
    ("dvy_ds", "1/s", "d vy / d s"),
    ("dr_ds", "rad/(s m)", "d r / d s"),
)
WING = WING_OUTPUT_TABLE
CAR = (
    ("CLA_car", "m^2", "whole-car downforce coefficient times area (rest of car + wing)"),
    ("CDA_car", "m^2", "whole-car drag coefficient times area"),
    ("beta_f", "-", "front share of the downforce, beta_rest + 0.20 (x_CoP - 0.45)"),
)
KAPPA = (("kappa", "1/m", "curvature of the reference line at the node, positive turning left"),)
DTDS = (("dt_ds", "s/m", "time per unit arc length, 1 / (ds/dt)"),)


@dataclass
class Port:
    """One input or output: its name, shape and the meaning of its elements."""

    name: str
    doc: str
    elements: tuple = ()  # ((name, unit, doc), ...) for small vectors, in order
    shape: tuple | None = None  # (rows, cols) if not a column vector of len(elements)
    layout: str = ""  # e.g. "dense, column-major: J[i + 3*j] = d aero_i / d theta_j"
    brief: str = ""  # instead of the element table: where the table is (e.g. the header's top)

    def dims(self) -> tuple[int, int]:
        """(rows, cols) of the port."""
        return self.shape if self.shape is not None else (len(self.elements), 1)


@dataclass
class CFunction:
    """A CasADi Function to export, with its documentation and an optional plain-array wrapper."""

    name: str  # C name of the wrapper (winglap_<name>); the CasADi-API function is winglap_cs_<name>
    fun: ca.Function
    summary: str
    inputs: list
    outputs: list
    wrapper: bool = True
    c_name: str = ""

    def __post_init__(self):
        if not self.c_name:
            self.c_name = f"{PREFIX}_{CS}_{self.name}"
        if self.fun.n_in() != len(self.inputs) or self.fun.n_out() != len(self.outputs):
            raise AssertionError(f"{self.name}: documentation does not match the function's arity")
        for i, p in enumerate(self.inputs):
            if self.fun.size_in(i) != p.dims():
                raise AssertionError(f"{self.name}: input {p.name} is {self.fun.size_in(i)}, doc says {p.dims()}")
        for i, p in enumerate(self.outputs):
            if self.fun.size_out(i) != p.dims():
                raise AssertionError(f"{self.name}: output {p.name} is {self.fun.size_out(i)}, doc says {p.dims()}")


def renamed(fun: ca.Function, name: str) -> ca.Function:
    """The same function under another (C symbol) name: a thin MX wrapper around it."""
    if fun.name() == name:
        return fun
    ins = fun.mx_in()
    return ca.Function(name, ins, fun.call(ins), fun.name_in(), fun.name_out())


def theta_port(model: AeroModel, name: str = "theta") -> Port:
    """The design vector of ``model`` as an input (its table is at the top of the header)."""
    sp = model.space
    els = tuple((n, u, f"in [{lo:g}, {hi:g}], baseline {b:g}")
                for n, u, lo, hi, b in zip(sp.names, sp.units, sp.low, sp.high, sp.baseline))
    return Port(name, f"design vector of the {len(sp)} wing variables, physical units", els,
                brief="names, units and bounds in the theta table at the top of this header")


def jac_port(name: str, rows: tuple, cols_name: str, ncols: int, rows_name: str) -> Port:
    """A dense column-major Jacobian output of ``rows`` with respect to ``ncols`` inputs."""
    nr = len(rows)
    return Port(name, f"Jacobian d {rows_name} / d {cols_name}", (), (nr, ncols),
                f"dense {nr}x{ncols}, column-major: {name}[i + {nr}*j] = d {rows_name}[i] / d {cols_name}[j]")


def model_id(model: AeroModel) -> str:
    """C identifier fragment of a model name (``seed-incar`` -> ``seed_incar``)."""
    return "".join(c if c.isalnum() else "_" for c in model.name)


def theta_table(space) -> list[str]:
    """One header line per design variable: index, name, unit, bounds and baseline."""
    return [f"  {j:2d} {n} [{u}] in [{lo:g}, {hi:g}], baseline {b:g}"
            for j, (n, u, lo, hi, b) in enumerate(zip(space.names, space.units, space.low, space.high, space.baseline))]


def _port_lines(i: int, p: Port, kind: str) -> list[str]:
    r, c = p.dims()
    shape = f"{r}" if c == 1 else f"{r}x{c}"
    lines = [f"  {kind}[{i}] {p.name} ({shape}): {p.doc}" if p.doc else f"  {kind}[{i}] {p.name} ({shape})"]
    if p.layout:
        lines.append(f"        {p.layout}")
    if p.brief:
        lines[0] += f" ({p.brief})"
        return lines
    for j, (n, u, d) in enumerate(p.elements):
        lines.append(f"        {j:2d} {n} [{u}]  {d}")
    return lines


def function_doc(cf: CFunction) -> list[str]:
    """The header documentation of one function: its summary, then every argument and result."""
    lines = [f"{cf.c_name}: {cf.summary}"]
    for i, p in enumerate(cf.inputs):
        lines += _port_lines(i, p, "arg")
    for i, p in enumerate(cf.outputs):
        lines += _port_lines(i, p, "res")
    return lines


CS_API_DOC = [
    "CasADi C API of every generated function F (no CasADi library needed):",
    "  int F(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem);",
    "  int F_work(casadi_int* sz_arg, casadi_int* sz_res, casadi_int* sz_iw, casadi_int* sz_w);",
    "  const casadi_int* F_sparsity_in(casadi_int i), *F_sparsity_out(casadi_int i);",
    "  int F_checkout(void); void F_release(int mem); void F_incref(void); void F_decref(void);",
    "arg[i]/res[i] point at the nonzeros of input/output i (column-major; a dense vector is just",
    "its elements); a null res[i] skips that output. Allocate arg, res, iw, w with the sizes from F_work.",
    "A sparsity pattern is {nrow, ncol, colind[ncol+1], row[nnz]} (compressed column storage), or",
    "{nrow, ncol, 1} for a dense pattern. casadi_real is double, casadi_int is long long int.",
    "Returns 0 on success.",
]


def wrapper_c(cf: CFunction) -> tuple[str, str]:
    """Declaration and definition of the plain-array wrapper of a small function."""
    f = cf.fun
    params = []
    for p in cf.inputs:
        r, c = p.dims()
        params.append(f"double {p.name}" if (r, c) == (1, 1) else f"const double {p.name}[{r * c}]")
    for p in cf.outputs:
        r, c = p.dims()
        params.append(f"double* {p.name}" if (r, c) == (1, 1) else f"double {p.name}[{r * c}]")
    sig = f"int {PREFIX}_{cf.name}({', '.join(params)})"
    arg = ", ".join(f"&{p.name}" if p.dims() == (1, 1) else p.name for p in cf.inputs)
    res = ", ".join(p.name for p in cf.outputs)
    n_arg, n_res, n_iw, n_w = max(f.sz_arg(), 1), max(f.sz_res(), 1), max(f.sz_iw(), 1), max(f.sz_w(), 1)
    body = (f"{sig} {{\n"
            f"  const casadi_real* arg[{n_arg}] = {{{arg}}};\n"
            f"  casadi_real* res[{n_res}] = {{{res}}};\n"
            f"  casadi_int iw[{n_iw}];\n"
            f"  casadi_real w[{n_w}];\n"
            f"  return {cf.c_name}(arg, res, iw, w, 0);\n"
            f"}}\n")
    return sig + ";", body
