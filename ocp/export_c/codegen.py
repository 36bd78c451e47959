"""Export winglap's CasADi functions to self-contained C (issue 6).

``export_c(out_dir)`` writes C that needs no CasADi to build or run (the
generated code includes only ``math.h``; the wrappers add ``string.h``), a
documented umbrella header ``winglap.h`` and a ``Makefile``:

* ``winglap_aero_cs.c/.h`` -- CasADi-generated code, per symbolic aero model
  ``M``: the wing aero ``theta(15) -> (CLA, CDA, x_CoP)`` and its dense 3x15
  Jacobian, the composed car aero, and the single-track vehicle dynamics of one
  node in the arc-length domain ``f(x, u, kappa, theta) -> dx/ds`` with its
  Jacobians; plus the model-independent node ``f(x, u, kappa, aero[3])``;
* ``winglap_aero.c`` -- plain-array wrappers (``winglap_wing_aero_seed(theta,
  aero)``...) with fixed-size work arrays, and a table of the exported models;
* ``winglap_lap_cs.c/.h`` -- the lap NLP of one track and grid: objective,
  constraints, their derivatives (the hand-assembled ``grad_f``, ``jac_g``,
  ``hess_lag`` of :mod:`ocp.derivatives`, which are what Ipopt calls), the
  oracle ``(x, p) -> (f, g)`` with its reverse derivative (``lam_p``) and the
  parameter derivatives used by the design gradient;
* ``winglap_lap.h`` / ``winglap_lap_data.c`` -- the NLP's documentation, sizes,
  bounds, grid and the baseline initial guess as C arrays.

Every input and output is documented in the headers with its name, order and
units (the tables are built here from the same metadata as ``docs/export_c.md``).

The NLP functions are ``map``-ped node functions: the generated code holds
each node function once plus the loop over the grid (not an unrolled graph);
most of the bytes of ``winglap_lap_cs.c`` are the constant sparsity patterns
and gather indices of the sparse derivatives.

The C compiler is ``$CC`` (default ``gcc``); a missing or failing compiler
raises :class:`CompilerError`, which names the compiler and shows its message.
"""
from __future__ import annotations

import os
import shlex
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from winglap.aero import DEFAULT_LAP_MODEL, AeroModel, compose, get_model
from winglap.aero.base import WING_OUTPUT_TABLE
from winglap.aero.surrogate import WingAero

from winglap.ocp.car.params import CarParams, default_car
from winglap.ocp.nlp.layout import (CONTROL_NAMES, CONTROLS, N_CAR_AERO, N_CONTROLS, N_PATH, N_STATES, NODE_ROWS,
                                    NODE_VARS, PATH, STATE_NAMES, STATES, U_SCALE, X_SCALE, n_rows, n_variables)
from winglap.ocp.nlp.transcription import node_function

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


class CompilerError(RuntimeError):
    """The C compiler is missing or failed; the message names it and shows its output."""

    def __init__(self, msg: str, compiler: str, output: str = "", returncode: int | None = None):
        super().__init__(msg)
        self.compiler = compiler
        self.output = output
        self.returncode = returncode


def compiler_command() -> list[str]:
    """The C compiler as an argument list: ``$CC`` split like a shell would, default ``gcc``."""
    cc = os.environ.get("CC", "").strip() or "gcc"
    return shlex.split(cc)


def _tail(text: str, lines: int = 25, chars: int = 3000) -> str:
    out = "\n".join(text.strip().splitlines()[-lines:])
    return out[-chars:]


def run_compiler(args: list[str], what: str, cwd: str | Path | None = None) -> float:
    """Run ``$CC args...``; return the wall time [s] or raise :class:`CompilerError`."""
    cmd = compiler_command()
    cc = " ".join(cmd)
    src = "$CC" if os.environ.get("CC", "").strip() else "default; set CC to choose another"
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(cmd + list(args), cwd=cwd, capture_output=True, text=True)
    except FileNotFoundError:
        raise CompilerError(f"C compiler {cc!r} ({src}) not found: cannot compile {what}", cc) from None
    except OSError as exc:
        raise CompilerError(f"C compiler {cc!r} ({src}) could not be run to compile {what}: {exc}", cc) from None
    if proc.returncode != 0:
        msg = _tail(proc.stderr + ("\n" + proc.stdout if proc.stdout.strip() else "")) or "(no output)"
        raise CompilerError(
            f"C compiler {cc!r} ({src}) failed with exit status {proc.returncode} compiling {what}:\n{msg}",
            cc, msg, proc.returncode)
    return time.perf_counter() - t0


def compile_shared(sources: list[str | Path], lib: str | Path, flags: tuple[str, ...] = ("-O2",)) -> float:
    """``$CC -O2 -shared -fPIC -o lib sources -lm``; returns the compile wall time [s]."""
    args = [*flags, "-shared", "-fPIC", "-o", str(lib), *map(str, sources), "-lm"]
    return run_compiler(args, ", ".join(Path(s).name for s in sources))


# -- documented functions -----------------------------------------------------------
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


def _renamed(fun: ca.Function, name: str) -> ca.Function:
    """The same function under another (C symbol) name: a thin MX wrapper around it."""
    if fun.name() == name:
        return fun
    ins = fun.mx_in()
    return ca.Function(name, ins, fun.call(ins), fun.name_in(), fun.name_out())


def _theta_port(model: AeroModel, name: str = "theta") -> Port:
    sp = model.space
    els = tuple((n, u, f"in [{lo:g}, {hi:g}], baseline {b:g}")
                for n, u, lo, hi, b in zip(sp.names, sp.units, sp.low, sp.high, sp.baseline))
    return Port(name, f"design vector of the {len(sp)} wing variables, physical units", els,
                brief="names, units and bounds in the theta table at the top of this header")


def _jac_port(name: str, rows: tuple, cols_name: str, ncols: int, rows_name: str) -> Port:
    nr = len(rows)
    return Port(name, f"Jacobian d {rows_name} / d {cols_name}", (), (nr, ncols),
                f"dense {nr}x{ncols}, column-major: {name}[i + {nr}*j] = d {rows_name}[i] / d {cols_name}[j]")


def model_id(model: AeroModel) -> str:
    """C identifier fragment of a model name (``seed-incar`` -> ``seed_incar``)."""
    return "".join(c if c.isalnum() else "_" for c in model.name)


def aero_cfunctions(model: AeroModel, car: CarParams) -> list[CFunction]:
    """Wing aero, its Jacobian, the car aero and the composed node dynamics of one symbolic model."""
    if not model.symbolic:
        raise ValueError(f"aero model {model.name!r} is not symbolic (an external callback): it cannot be "
                         f"exported to C; symbolic models: seed, seed-incar, vlm")
    mid = model_id(model)
    nd = len(model.space)
    th = ca.SX.sym("theta", nd)
    wing = model.casadi_function()(th)
    carv = compose(WingAero(wing[0], wing[1], wing[2]))
    car_aero = ca.vertcat(carv.CLA, carv.CDA, carv.beta_f)
    x, u, kap = ca.SX.sym("x", N_STATES), ca.SX.sym("u", N_CONTROLS), ca.SX.sym("kappa")
    dx, path, dt_ds = node_function(car)(x, u, kap, car_aero)
    theta = _theta_port(model)
    xs, us, ks = Port("x", "node state", STATE), Port("u", "node control", CONTROL), Port("kappa", "track curvature", KAPPA)
    out_dx, out_path, out_dt = (Port("dx_ds", "state derivative with respect to arc length s", DXDS),
                                Port("path", "path-constraint values, each feasible <= 1", PATH_ROWS),
                                Port("dt_ds", "time per unit arc length", DTDS))
    wing_out = Port("aero", "wing aero", WING)
    cs = lambda n: f"{PREFIX}_{CS}_{n}"  # noqa: E731
    return [
        CFunction(f"wing_aero_{mid}", ca.Function(cs(f"wing_aero_{mid}"), [th], [wing], ["theta"], ["aero"]),
                  f'wing aero of aero model "{model.name}" ({model.description})', [theta], [wing_out]),
        CFunction(f"wing_aero_{mid}_jac",
                  ca.Function(cs(f"wing_aero_{mid}_jac"), [th], [wing, ca.densify(ca.jacobian(wing, th))],
                              ["theta"], ["aero", "jac"]),
                  f'wing aero of "{model.name}" and its Jacobian', [theta],
                  [wing_out, _jac_port("jac", WING, "theta", nd, "aero")]),
        CFunction(f"car_aero_{mid}", ca.Function(cs(f"car_aero_{mid}"), [th], [car_aero], ["theta"], ["car"]),
                  f'whole-car aero with the "{model.name}" wing (SPEC 4 additive composition)', [theta],
                  [Port("car", "whole-car aero", CAR)]),
        CFunction(f"car_node_{mid}",
                  ca.Function(cs(f"car_node_{mid}"), [x, u, kap, th], [dx, path, dt_ds],
                              ["x", "u", "kappa", "theta"], ["dx_ds", "path", "dt_ds"]),
                  f'one node of the lap in the arc-length domain with the "{model.name}" wing: '
                  f'car aero composed from theta, single-track dynamics, f(x, u, p) -> dx/ds with p = (kappa, theta)',
                  [xs, us, ks, theta], [out_dx, out_path, out_dt]),
        CFunction(f"car_node_{mid}_jac",
                  ca.Function(cs(f"car_node_{mid}_jac"), [x, u, kap, th],
                              [dx] + [ca.densify(ca.jacobian(dx, v)) for v in (x, u, kap, th)],
                              ["x", "u", "kappa", "theta"], ["dx_ds", "A", "B", "dkappa", "dtheta"]),
                  f'Jacobians of the "{model.name}" node dynamics dx/ds', [xs, us, ks, theta],
                  [out_dx, _jac_port("A", DXDS, "x", N_STATES, "dx_ds"), _jac_port("B", DXDS, "u", N_CONTROLS, "dx_ds"),
                   _jac_port("dkappa", DXDS, "kappa", 1, "dx_ds"), _jac_port("dtheta", DXDS, "theta", nd, "dx_ds")]),
    ]


def node_cfunctions(car: CarParams) -> list[CFunction]:
    """The model-independent node: ``(x, u, kappa, aero[3]) -> (dx/ds, path, dt/ds)`` and its Jacobians."""
    node = node_function(car)
    x, u, kap, a = (ca.SX.sym("x", N_STATES), ca.SX.sym("u", N_CONTROLS), ca.SX.sym("kappa"),
                    ca.SX.sym("aero", N_CAR_AERO))
    dx, path, dt_ds = node(x, u, kap, a)
    ins = [Port("x", "node state", STATE), Port("u", "node control", CONTROL), Port("kappa", "track curvature", KAPPA),
           Port("aero", "whole-car aero (e.g. the output of car_aero_<model>)", CAR)]
    out_dx = Port("dx_ds", "state derivative with respect to arc length s", DXDS)
    return [
        CFunction("vehicle_node", ca.Function(f"{PREFIX}_{CS}_vehicle_node", [x, u, kap, a], [dx, path, dt_ds],
                                              ["x", "u", "kappa", "aero"], ["dx_ds", "path", "dt_ds"]),
                  "one node of the lap in the arc-length domain for given whole-car aero (any wing model)",
                  ins, [out_dx, Port("path", "path-constraint values, each feasible <= 1", PATH_ROWS),
                        Port("dt_ds", "time per unit arc length", DTDS)]),
        CFunction("vehicle_node_jac",
                  ca.Function(f"{PREFIX}_{CS}_vehicle_node_jac", [x, u, kap, a],
                              [dx] + [ca.densify(ca.jacobian(dx, v)) for v in (x, u, kap, a)],
                              ["x", "u", "kappa", "aero"], ["dx_ds", "A", "B", "dkappa", "daero"]),
                  "Jacobians of the node dynamics dx/ds for given whole-car aero", ins,
                  [out_dx, _jac_port("A", DXDS, "x", N_STATES, "dx_ds"), _jac_port("B", DXDS, "u", N_CONTROLS, "dx_ds"),
                   _jac_port("dkappa", DXDS, "kappa", 1, "dx_ds"), _jac_port("daero", DXDS, "aero", N_CAR_AERO, "dx_ds")]),
    ]


def _nlp_ports(tr) -> dict:
    N = tr.N
    scale = ", ".join(f"{q.name}/{q.scale:g}" for q in STATES + CONTROLS)
    xdoc = (f"decision vector, node-major and scaled to order one: x[{NODE_VARS}*k + j] for node k = 0..{N - 1} "
            f"(s = k*h) is element j of [{scale}]")
    gdoc = (f"constraints, node-major: g[{NODE_ROWS}*k + j], j = 0..{N_STATES - 1} the trapezoidal defects of "
            f"({', '.join(STATE_NAMES)}) scaled like x between node k and node (k+1) mod N (= 0), "
            f"j = {N_STATES}..{NODE_ROWS - 1} the path constraints ({', '.join(q.name for q in PATH)}) <= 1 at node k")
    nx, ng = n_variables(N), n_rows(N)
    return {
        "x": Port("x", xdoc, (), (nx, 1)),
        "p": Port("p", "the design theta (15), physical units, in the order of theta above", (), (tr.n_design, 1)),
        "f": Port("f", f"objective J = T / T_ref + R: lap time T [s] over T_ref = {tr.T_ref:g} s plus the "
                       f"control-rate regularisation R = {tr.reg[0]:g} sum (d delta)^2 + {tr.reg[1]:g} sum (d Fx)^2 "
                       f"(scaled controls, periodic differences)", (), (1, 1)),
        "g": Port("g", gdoc, (), (ng, 1)),
        "lam_f": Port("lam_f", "multiplier of the objective (1 for the plain Lagrangian)", (), (1, 1)),
        "lam_g": Port("lam_g", "constraint multipliers, same order as g", (), (ng, 1)),
    }


def nlp_cfunctions(tr, derivs: dict) -> list[CFunction]:
    """The lap NLP's functions for C: oracle, its reverse (for lam_p), f, g and the hand-built derivatives.

    ``derivs`` is :func:`ocp.derivatives.nlp_derivative_functions` (every Function in it is exported,
    ``grad_f``/``jac_g``/``hess_lag``/``_dp`` as ``winglap_lap_<key>``).
    """
    P = _nlp_ports(tr)
    x, p, f, g = tr.nlp["x"], tr.nlp["p"], tr.nlp["f"], tr.nlp["g"]
    fg = ca.Function(f"{PREFIX}_lap_fg", [x, p], [f, g], ["x", "p"], ["f", "g"])
    adj = fg.reverse(1)  # adj1_winglap_lap_fg: what CasADi's external loader uses for reverse mode (lam_p)
    nx, ng = n_variables(tr.N), n_rows(tr.N)
    out = [
        CFunction("lap_fg", fg, "objective and constraints (the NLP oracle)", [P["x"], P["p"]], [P["f"], P["g"]],
                  wrapper=False, c_name=fg.name()),
        CFunction("adj1_lap_fg", adj,
                  "reverse derivative of the oracle: with adj_f = lam_f and adj_g = lam_g it returns adj_x = "
                  "grad_x L and adj_p = grad_p L of L = lam_f f + lam_g' g; the parametric sensitivity of the "
                  "optimum is lam_p = -adj_p (CasADi's convention)",
                  [P["x"], P["p"], Port("out_f", "unused (value of f)", (), (1, 1)),
                   Port("out_g", "unused (value of g)", (), (ng, 1)),
                   Port("adj_f", "seed on f (lam_f)", (), (1, 1)), Port("adj_g", "seed on g (lam_g)", (), (ng, 1))],
                  [Port("adj_x", "grad_x L", (), (nx, 1)), Port("adj_p", "grad_p L", (), (tr.n_design, 1))],
                  wrapper=False, c_name=adj.name()),
        CFunction("lap_f", ca.Function(f"{PREFIX}_lap_f", [x, p], [f], ["x", "p"], ["f"]), "objective",
                  [P["x"], P["p"]], [P["f"]], wrapper=False, c_name=f"{PREFIX}_lap_f"),
        CFunction("lap_g", ca.Function(f"{PREFIX}_lap_g", [x, p], [g], ["x", "p"], ["g"]), "constraints",
                  [P["x"], P["p"]], [P["g"]], wrapper=False, c_name=f"{PREFIX}_lap_g"),
    ]
    docs = {
        "grad_f": ("objective and its gradient (what Ipopt calls; hand-assembled from per-node functions)",
                   [P["x"], P["p"]], [P["f"], Port("grad_f_x", "gradient of f with respect to x, dense", (), (nx, 1))]),
        "jac_g": ("constraints and their sparse Jacobian (what Ipopt calls)", [P["x"], P["p"]],
                  [P["g"], Port("jac_g_x", "d g / d x, sparse CCS; pattern from winglap_lap_jac_g_sparsity_out(1)",
                                (), (ng, nx))]),
        "hess_lag": ("upper triangle of the Hessian of the Lagrangian lam_f f + lam_g' g with respect to x (what "
                     "Ipopt calls)", [P["x"], P["p"], P["lam_f"], P["lam_g"]],
                     [Port("triu_hess_gamma_x_x", "upper triangle, sparse CCS; pattern from "
                           "winglap_lap_hess_lag_sparsity_out(0)", (), (nx, nx))]),
    }
    for key, fun in derivs.items():
        if not isinstance(fun, ca.Function):
            continue
        name = f"{PREFIX}_lap_{key.lstrip('_')}"
        if key in docs:
            summary, ins, outs = docs[key]
        else:  # e.g. _dp: parameter derivatives through the 3 car-aero values (ocp.derivatives)
            summary = (f"{fun.name()} of ocp/derivatives.py (used by the design gradient): inputs "
                       f"{', '.join(fun.name_in())}; outputs {', '.join(fun.name_out())}")
            ins = [P[n] if n in P else Port(n, "", (), fun.size_in(i)) for i, n in enumerate(fun.name_in())]
            outs = [Port(n, "", (), fun.size_out(i)) for i, n in enumerate(fun.name_out())]
        out.append(CFunction(f"lap_{key.lstrip('_')}", _renamed(fun, name), summary, ins, outs,
                             wrapper=False, c_name=name))
    return out


# -- C generation -----------------------------------------------------------------------
def theta_table(space) -> list[str]:
    return [f"  {j:2d} {n} [{u}] in [{lo:g}, {hi:g}], baseline {b:g}"
            for j, (n, u, lo, hi, b) in enumerate(zip(space.names, space.units, space.low, space.high, space.baseline))]


def _comment(lines: list[str]) -> str:
    return "/*\n" + "\n".join((" * " + ln).rstrip() for ln in lines) + "\n */\n"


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
    lines = [f"{cf.c_name}: {cf.summary}"]
    for i, p in enumerate(cf.inputs):
        lines += _port_lines(i, p, "arg")
    for i, p in enumerate(cf.outputs):
        lines += _port_lines(i, p, "res")
    return lines


def codegen(cfuns: list[CFunction], basename: str, out_dir: Path, preamble: list[str]) -> tuple[Path, Path]:
    """CasADi code generation of ``cfuns`` into ``basename.c`` and ``basename.h`` (docs prepended)."""
    cg = ca.CodeGenerator(f"{basename}.c", {"with_header": True, "verbose": False})
    for cf in cfuns:
        cg.add(cf.fun)
    out_dir.mkdir(parents=True, exist_ok=True)
    cg.generate(str(out_dir) + os.sep)
    h = out_dir / f"{basename}.h"
    body = h.read_text()
    guard = f"{basename.upper()}_H"
    doc = _comment(preamble + [""] + [ln for cf in cfuns for ln in function_doc(cf) + [""]])
    h.write_text(f"#ifndef {guard}\n#define {guard}\n{doc}\n{body}\n#endif /* {guard} */\n")
    return out_dir / f"{basename}.c", h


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


def _wrapper_c(cf: CFunction) -> tuple[str, str]:
    """Declaration and definition of the plain-array wrapper of a small function."""
    f = cf.fun
    params = []
    for i, p in enumerate(cf.inputs):
        r, c = p.dims()
        params.append(f"double {p.name}" if (r, c) == (1, 1) else f"const double {p.name}[{r * c}]")
    for i, p in enumerate(cf.outputs):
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


def _c_double(v: float) -> str:
    v = float(v)
    if np.isnan(v):
        return "NAN"
    if np.isinf(v):
        return "INFINITY" if v > 0 else "-INFINITY"
    s = repr(v)
    return s


def _c_array(ctype: str, name: str, values, per_line: int = 6) -> str:
    vals = [_c_double(v) for v in np.asarray(values, float).ravel()]
    rows = [", ".join(vals[i:i + per_line]) for i in range(0, len(vals), per_line)]
    return f"{ctype} {name}[{len(vals)}] = {{\n  " + ",\n  ".join(rows) + "\n};\n"


def _c_str(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _write(path: Path, text: str, written: dict, key: str) -> None:
    path.write_text(text)
    written[key] = path


def _aero_api(models: list[AeroModel], cfuns: dict, car: CarParams, out: Path, written: dict) -> None:
    """winglap.h (documentation, wrapper declarations, model table) and winglap_aero.c (definitions)."""
    space = models[0].space
    nd, nx, nu = len(space), N_STATES, N_CONTROLS
    defs, docs = [], []
    for name, cf in cfuns.items():
        d, b = _wrapper_c(cf)
        docs.append((cf, d))
        defs.append(b)
    xdoc = [f"  {j} {n} [{u}]  {d}" for j, (n, u, d) in enumerate(STATE)]
    udoc = [f"  {j} {n} [{u}]  {d}" for j, (n, u, d) in enumerate(CONTROL)]
    tdoc = theta_table(space)
    head = [
        "winglap.h -- the winglap rear-wing aero models and single-track vehicle dynamics as plain C.",
        "",
        "Generated by `winglap export-c` (ocp/export_c.py); self-contained: no CasADi is needed to build",
        "or run it. Build with `make` (libwinglap.a) and link with -lm; see docs/export_c.md.",
        f"Car parameters: {Path(car.source).name}. Exported aero models: {', '.join(m.name for m in models)}.",
        "",
        f"theta ({nd}): the wing design vector, physical units, in this order:",
        *tdoc,
        f"x ({N_STATES}): the node state, in this order:",
        *xdoc,
        f"u ({N_CONTROLS}): the node control:",
        *udoc,
        "kappa: the track curvature at the node [1/m], positive turning left.",
        "",
        "The plain-array functions below return 0 on success. Matrices are dense, column-major:",
        "J[i + nrows*j] = d out[i] / d in[j]. Every function also exists in the CasADi C API form",
        "winglap_cs_<name> (winglap_aero_cs.h), which needs no work-size bookkeeping here.",
    ]
    lines = [_comment(head), f"#ifndef WINGLAP_H\n#define WINGLAP_H\n", '#include "winglap_aero_cs.h"\n',
             "#ifdef __cplusplus\nextern \"C\" {\n#endif\n",
             f"#define WINGLAP_N_THETA {nd}\n#define WINGLAP_NX {N_STATES}\n#define WINGLAP_NU {N_CONTROLS}\n"]
    for cf, d in docs:
        lines.append(_comment([ln.replace(cf.c_name, f"{PREFIX}_{cf.name}", 1) if k == 0 else ln
                               for k, ln in enumerate(function_doc(cf))]) + d + "\n")
    mids = [model_id(m) for m in models]
    lines.append(_comment([
        "The exported aero models as a table (winglap_models[0 .. winglap_n_models-1]), and the design",
        "space: names, units, bounds and the baseline design.",
    ]))
    lines.append(
        "typedef struct {\n"
        "  const char* name;  /* model name as in winglap (--aero NAME) */\n"
        f"  int (*wing_aero)(const double theta[{nd}], double aero[3]);\n"
        f"  int (*wing_aero_jac)(const double theta[{nd}], double aero[3], double jac[{3 * nd}]);\n"
        f"  int (*car_aero)(const double theta[{nd}], double car[3]);\n"
        f"  int (*car_node)(const double x[{nx}], const double u[{nu}], double kappa, const double theta[{nd}],\n"
        f"                  double dx_ds[{nx}], double path[{N_PATH}], double* dt_ds);\n"
        f"  int (*car_node_jac)(const double x[{nx}], const double u[{nu}], double kappa, const double theta[{nd}],\n"
        f"                      double dx_ds[{nx}], double A[{nx * nx}], double B[{nx * nu}], double dkappa[{nx}], "
        f"double dtheta[{nx * nd}]);\n"
        "} winglap_model;\n\n"
        "extern const winglap_model winglap_models[];\n"
        "extern const int winglap_n_models;\n"
        f"extern const char* const winglap_theta_names[{nd}];\n"
        f"extern const char* const winglap_theta_units[{nd}];\n"
        f"extern const double winglap_theta_low[{nd}];\n"
        f"extern const double winglap_theta_high[{nd}];\n"
        f"extern const double winglap_theta_baseline[{nd}];\n\n"
        "#ifdef __cplusplus\n}\n#endif\n#endif /* WINGLAP_H */\n")
    _write(out / "winglap.h", "".join(lines), written, "header")
    table = ",\n".join(
        f"  {{{_c_str(m.name)}, {PREFIX}_wing_aero_{i}, {PREFIX}_wing_aero_{i}_jac, {PREFIX}_car_aero_{i},\n"
        f"   {PREFIX}_car_node_{i}, {PREFIX}_car_node_{i}_jac}}" for m, i in zip(models, mids))
    src = ("/* Plain-array wrappers and tables of winglap.h (generated by ocp/export_c.py). */\n"
           '#include "winglap.h"\n\n' + "\n".join(defs) + "\n"
           f"const winglap_model winglap_models[] = {{\n{table}\n}};\n"
           f"const int winglap_n_models = {len(models)};\n"
           f"const char* const winglap_theta_names[{nd}] = {{{', '.join(map(_c_str, space.names))}}};\n"
           f"const char* const winglap_theta_units[{nd}] = {{{', '.join(map(_c_str, space.units))}}};\n"
           + _c_array("const double", "winglap_theta_low", space.low)
           + _c_array("const double", "winglap_theta_high", space.high)
           + _c_array("const double", "winglap_theta_baseline", space.baseline))
    _write(out / "winglap_aero.c", src, written, "aero_wrappers")


def nlp_sources(tr, derivs: dict, out_dir: str | Path, *, title: str = "", space=None) -> dict:
    """Generate ``winglap_lap_cs.c/.h`` (the NLP functions) into ``out_dir``; returns paths and timings."""
    out = Path(out_dir)
    t0 = time.perf_counter()
    cfuns = nlp_cfunctions(tr, derivs)
    pre = [f"winglap_lap_cs.h -- the lap NLP{title}: N = {tr.N} nodes, h = {tr.h:.17g} m, "
           f"{n_variables(tr.N)} variables, {n_rows(tr.N)} constraints, {tr.n_design} parameters.",
           "Generated by ocp/export_c.py from the CasADi functions Ipopt is given in ocp/solve.py.", "",
           *CS_API_DOC, "", f"x: the decision vector, per node k (node-major, x[{NODE_VARS}*k + j]), j =",
           *[f"  {j} {q.name} / {q.scale:g} [{q.unit}]  {q.doc}" for j, q in enumerate(STATES + CONTROLS)],
           f"g: the constraints, per node k (g[{NODE_ROWS}*k + j]), j =",
           *[f"  {j} defect of {n} (scaled like x; = 0)" for j, n in enumerate(STATE_NAMES)],
           *[f"  {N_STATES + j} {q.name} [{q.unit}] {q.doc}" for j, q in enumerate(PATH)]]
    if space is not None:
        pre += [f"p = theta ({len(space)}): the wing design vector, physical units, in this order:", *theta_table(space)]
    c, h = codegen(cfuns, f"{PREFIX}_lap_cs", out, pre)
    return {"c": c, "h": h, "functions": cfuns, "generate_s": time.perf_counter() - t0, "c_bytes": c.stat().st_size}


def _nlp_data(ocp, out: Path, written: dict, nlp_info: dict) -> None:
    tr = ocp.tr
    theta = ocp.space.baseline
    x0 = ocp.initial_guess(theta)
    pre = [
        f"winglap_lap.h -- the minimum-time lap NLP of track {ocp.track.name!r} "
        f"({ocp.track.length:.3f} m), aero model {ocp.model.name!r}, as C.",
        "",
        "    minimise f(x, p)  subject to  lbx <= x <= ubx,  lbg <= g(x, p) <= ubg,",
        "",
        "with p = theta, the wing design (fixed during a solve). Hand the functions below to any NLP",
        "solver (e.g. Ipopt's C interface): f and grad_f from winglap_lap_grad_f, g and its Jacobian from",
        "winglap_lap_jac_g, the Lagrangian Hessian (upper triangle) from winglap_lap_hess_lag. The lap",
        "time is T = T_ref * (f - R); dT/dtheta needs lam_p = -adj_p of adj1_winglap_lap_fg and the",
        "regularisation correction of ocp/sensitivity.py.",
        "",
        f"Grid: node k at s = k*h, k = 0..N-1, N = {tr.N}, h = {tr.h:.17g} m; the lap is periodic",
        "(node N is node 0). x and g are node-major; see the tables in winglap_lap_cs.h.",
        "The data arrays: bounds, the grid, the curvature at the nodes, the variable scaling and the",
        "quasi-steady initial guess at the baseline design (the one `winglap solve` starts from).",
    ]
    N = tr.N
    hdr = (f"#ifndef WINGLAP_LAP_H\n#define WINGLAP_LAP_H\n{_comment(pre)}"
           '#include "winglap_lap_cs.h"\n#ifdef __cplusplus\nextern "C" {\n#endif\n'
           f"#define WINGLAP_LAP_N {N}\n#define WINGLAP_LAP_NX {n_variables(N)}\n#define WINGLAP_LAP_NG {n_rows(N)}\n"
           f"#define WINGLAP_LAP_NP {tr.n_design}\n"
           "extern const char* const winglap_lap_track;  /* track name */\n"
           "extern const char* const winglap_lap_model;  /* aero model name */\n"
           "extern const double winglap_lap_length;      /* lap length [m] */\n"
           "extern const double winglap_lap_h;           /* grid step [m] */\n"
           "extern const double winglap_lap_T_ref;       /* objective scale [s]: f = T/T_ref + R */\n"
           "extern const double winglap_lap_reg[2];      /* regularisation weights (delta, Fx) */\n"
           f"extern const double winglap_lap_x_scale[{N_STATES}];  /* physical state = scaled * x_scale "
           f"({', '.join(STATE_NAMES)}) */\n"
           f"extern const double winglap_lap_u_scale[{N_CONTROLS}];  /* physical control = scaled * u_scale "
           f"({', '.join(CONTROL_NAMES)}) */\n"
           f"extern const double winglap_lap_s[{N}];      /* arc length of node k [m] */\n"
           f"extern const double winglap_lap_kappa[{N}];  /* curvature at node k [1/m] */\n"
           f"extern const double winglap_lap_lbx[{n_variables(N)}], winglap_lap_ubx[{n_variables(N)}];  /* scaled, node-major */\n"
           f"extern const double winglap_lap_lbg[{n_rows(N)}], winglap_lap_ubg[{n_rows(N)}];  /* -INFINITY where unbounded */\n"
           f"extern const double winglap_lap_x0[{n_variables(N)}];   /* initial guess at theta = winglap_lap_theta0 */\n"
           f"extern const double winglap_lap_theta0[{tr.n_design}];  /* baseline design */\n"
           "#ifdef __cplusplus\n}\n#endif\n#endif /* WINGLAP_LAP_H */\n")
    _write(out / "winglap_lap.h", hdr, written, "lap_header")
    src = ("/* Data of the lap NLP (generated by ocp/export_c.py). */\n#include <math.h>\n"
           '#include "winglap_lap.h"\n'
           f"const char* const winglap_lap_track = {_c_str(ocp.track.name)};\n"
           f"const char* const winglap_lap_model = {_c_str(ocp.model.name)};\n"
           f"const double winglap_lap_length = {_c_double(ocp.track.length)};\n"
           f"const double winglap_lap_h = {_c_double(tr.h)};\n"
           f"const double winglap_lap_T_ref = {_c_double(tr.T_ref)};\n"
           + _c_array("const double", "winglap_lap_reg", tr.reg)
           + _c_array("const double", "winglap_lap_x_scale", X_SCALE)
           + _c_array("const double", "winglap_lap_u_scale", U_SCALE)
           + _c_array("const double", "winglap_lap_s", tr.s)
           + _c_array("const double", "winglap_lap_kappa", tr.kappa)
           + _c_array("const double", "winglap_lap_lbx", tr.lbx)
           + _c_array("const double", "winglap_lap_ubx", tr.ubx)
           + _c_array("const double", "winglap_lap_lbg", tr.lbg)
           + _c_array("const double", "winglap_lap_ubg", tr.ubg)
           + _c_array("const double", "winglap_lap_x0", x0)
           + _c_array("const double", "winglap_lap_theta0", theta))
    _write(out / "winglap_lap_data.c", src, written, "lap_data")


MAKEFILE = """\
# Build the C exported by `winglap export-c` (ocp/export_c.py). Needs only a C compiler and libm.
#   make            -> libwinglap.a (aero + dynamics){lap_targets_doc}
#   make CC=clang CFLAGS="-O3 -Wall"
ifeq ($(origin CC),default)
CC = gcc
endif
CFLAGS ?= -O2 -Wall
AR ?= ar

all: libwinglap.a{lap_targets}

libwinglap.a: winglap_aero_cs.o winglap_aero.o
\t$(AR) rcs $@ $^

winglap_aero_cs.o: winglap_aero_cs.c winglap_aero_cs.h
\t$(CC) $(CFLAGS) -fPIC -c -o $@ winglap_aero_cs.c

winglap_aero.o: winglap_aero.c winglap.h winglap_aero_cs.h
\t$(CC) $(CFLAGS) -fPIC -c -o $@ winglap_aero.c
{lap_rules}
clean:
\trm -f *.o *.a *.so

.PHONY: all clean
"""

LAP_RULES = """
libwinglap_lap.a: winglap_lap_cs.o winglap_lap_data.o
\t$(AR) rcs $@ $^

libwinglap_lap.so: winglap_lap_cs.o winglap_lap_data.o
\t$(CC) -shared -o $@ $^ -lm

winglap_lap_cs.o: winglap_lap_cs.c winglap_lap_cs.h
\t$(CC) $(CFLAGS) -fPIC -c -o $@ winglap_lap_cs.c

winglap_lap_data.o: winglap_lap_data.c winglap_lap.h winglap_lap_cs.h
\t$(CC) $(CFLAGS) -fPIC -c -o $@ winglap_lap_data.c
"""


def export_c(out_dir: str | Path, track="synthetic-3100", ds: float = 2.0,
             models=("seed", "seed-incar"), car: CarParams | None = None, *,
             nlp_model: str | AeroModel = DEFAULT_LAP_MODEL, nlp: bool = True) -> dict:
    """Write the C export into ``out_dir``; returns ``{label: Path}`` of the files written.

    ``models``: the symbolic aero models whose wing aero and car node are exported (``vlm`` is
    symbolic too, but its Jacobian is ~0.5 M operations: tens of MB of C). ``track`` (a name, a
    CSV path or a :class:`tracks.Track`; ``None`` = ``synthetic-3100``), ``ds`` and ``nlp_model``
    choose the lap NLP; ``nlp=False`` skips it.  Building the written C needs no CasADi.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    car = car or default_car()
    ms = [get_model(m) for m in models]
    if not ms:
        raise ValueError("export_c: give at least one aero model")
    spaces = {len(m.space) for m in ms}
    if len(spaces) != 1 or any(m.space.names != ms[0].space.names for m in ms):
        raise ValueError("export_c: the exported aero models must share one design space")
    written: dict = {}
    cfuns: dict = {}
    for m in ms:
        for cf in aero_cfunctions(m, car):
            cfuns[cf.name] = cf
    for cf in node_cfunctions(car):
        cfuns[cf.name] = cf
    pre = ["winglap_aero_cs.h -- CasADi-generated C of the winglap aero models and vehicle dynamics.",
           "Prefer the plain-array wrappers of winglap.h (same names without the cs_ infix).", "",
           *CS_API_DOC, "", f"theta ({len(ms[0].space)}): the wing design vector, physical units, in this order:",
           *theta_table(ms[0].space)]
    c, h = codegen(list(cfuns.values()), f"{PREFIX}_aero_cs", out, pre)
    written.update(aero_c=c, aero_h=h)
    _aero_api(ms, cfuns, car, out, written)
    if nlp:
        from winglap.tracks import load_track

        from winglap.ocp.solver.lap import LapOCP

        trk = load_track("synthetic-3100" if track is None else track) if not hasattr(track, "kappa_at") else track
        ocp = LapOCP(trk, ds, nlp_model, car, aero_route="symbolic")  # theta (15) as the parameters
        if not ocp.hand_derivatives:
            raise ValueError(f"export_c: the NLP export needs a symbolic aero model, got {ocp.model.name!r}")
        info = nlp_sources(ocp.tr, ocp.derivatives, out, space=ocp.space,
                           title=f" of {trk.name} ({trk.length:.1f} m, ds {ds:g} m), aero {ocp.model.name}")
        written.update(lap_c=info["c"], lap_cs_h=info["h"])
        _nlp_data(ocp, out, written, info)
    mk = MAKEFILE.format(
        lap_targets=" libwinglap_lap.a libwinglap_lap.so" if nlp else "",
        lap_targets_doc="\n#   make            -> also libwinglap_lap.a / libwinglap_lap.so (the lap NLP)" if nlp else "",
        lap_rules=LAP_RULES if nlp else "")
    _write(out / "Makefile", mk, written, "makefile")
    return written


# -- for the command line (`winglap export-c`) ------------------------------------------------
def export_summary(written: dict) -> dict:
    """The JSON object of ``winglap export-c --json``: output dir, files and their sizes [bytes]."""
    paths = {k: Path(v) for k, v in written.items()}
    out_dir = Path(os.path.commonpath([str(p.parent) for p in paths.values()]))
    return {
        "out_dir": str(out_dir),
        "files": {k: str(p) for k, p in paths.items()},
        "bytes": {k: p.stat().st_size for k, p in paths.items()},
        "nlp": "lap_c" in paths,
        "build": f"make -C {out_dir}",
    }


def export_text(d: dict) -> str:
    """Human-readable summary of :func:`export_summary`."""
    lines = [f"wrote {len(d['files'])} files to {d['out_dir']}:"]
    for k, p in d["files"].items():
        lines.append(f"  {Path(p).name:24s} {d['bytes'][k] / 1e3:10.1f} kB")
    lines.append(f"build with: {d['build']}  (needs only a C compiler; see winglap.h"
                 + (" and winglap_lap.h)" if d["nlp"] else ")"))
    return "\n".join(lines)
