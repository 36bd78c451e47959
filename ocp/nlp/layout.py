"""The node layout of the lap NLP: which variable and which constraint row sits where.

The grid has N nodes.  Node k owns :data:`NODE_VARS` scaled decision variables, the states
:data:`STATES` then the controls :data:`CONTROLS` (physical value = scaled value x ``scale``), at
``x[NODE_VARS*k : NODE_VARS*(k+1)]`` (node-major).  The simultaneous (free-design) NLP appends
the normalised design after the last node, at :func:`design_offset`.

Node k also owns :data:`NODE_ROWS` constraint rows, at ``g[NODE_ROWS*k : NODE_ROWS*(k+1)]``:
first the trapezoidal defects of the states on the interval from node k to node k+1 (node N is
node 0), scaled like the states (= 0), then the path constraints :data:`PATH` at node k
(<= 1).

Everything that indexes the NLP's vectors (the transcription, the hand-built derivatives, the
solver, the sensitivities, the C export) takes the sizes and offsets from here.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np


class Quantity(NamedTuple):
    """One element of the node: its name, unit, scale (physical = scaled x scale) and meaning."""

    name: str
    unit: str
    scale: float
    doc: str


STATES = (
    Quantity("n", "m", 5.0, "lateral offset from the reference line, positive to the left"),
    Quantity("xi", "rad", 0.2, "heading error relative to the reference line"),
    Quantity("vx", "m/s", 100.0, "longitudinal body velocity"),
    Quantity("vy", "m/s", 5.0, "lateral body velocity, positive to the left"),
    Quantity("r", "rad/s", 1.0, "yaw rate, positive to the left"),
)
CONTROLS = (
    Quantity("delta", "rad", 0.1, "road-wheel steer angle, positive to the left"),
    Quantity("Fx", "N", 1.0e4,
             "longitudinal force command (> 0 drives the rear axle, < 0 brakes by the brake balance)"),
)
#: the path constraints of a node, in row order (each feasible <= 1; not scaled)
PATH = (
    Quantity("ellipse_front", "-", 1.0, "front-axle friction-ellipse use (feasible <= 1)"),
    Quantity("ellipse_rear", "-", 1.0, "rear-axle friction-ellipse use (feasible <= 1)"),
    Quantity("power", "-", 1.0, "wheel power / wheel power limit (feasible <= 1)"),
)

STATE_NAMES = tuple(q.name for q in STATES)
CONTROL_NAMES = tuple(q.name for q in CONTROLS)
PATH_NAMES = tuple(q.name for q in PATH)
X_SCALE = np.array([q.scale for q in STATES])
U_SCALE = np.array([q.scale for q in CONTROLS])
#: the scale of each of a node's variables, states then controls
SCALE = np.r_[X_SCALE, U_SCALE]

N_STATES = len(STATES)
N_CONTROLS = len(CONTROLS)
N_PATH = len(PATH)
#: the car-aero input of a node function: (CLA_car [m^2], CDA_car [m^2], beta_f [-])
N_CAR_AERO = 3
NODE_VARS = N_STATES + N_CONTROLS
NODE_ROWS = N_STATES + N_PATH

#: a node's variables: the states, then the controls
STATE_VARS = slice(0, N_STATES)
CONTROL_VARS = slice(N_STATES, NODE_VARS)
#: a node's rows: the defects of the states, then the path constraints
DEFECT_ROWS = slice(0, N_STATES)
PATH_ROWS = slice(N_STATES, NODE_ROWS)
#: the index within a node of the two controls (the control-rate regularisation's variables)
DELTA = N_STATES + CONTROL_NAMES.index("delta")
FX = N_STATES + CONTROL_NAMES.index("Fx")


def n_variables(N: int, n_design: int = 0) -> int:
    """Length of the decision vector: N nodes and ``n_design`` design variables after them."""
    return NODE_VARS * N + n_design


def n_rows(N: int) -> int:
    """Length of the constraint vector of N nodes."""
    return NODE_ROWS * N


def var_index(k, j=0):
    """Index of variable ``j`` of node ``k`` in the decision vector (works on integer arrays)."""
    return NODE_VARS * k + j


def row_index(k, j=0):
    """Index of row ``j`` of node ``k`` in the constraint vector (works on integer arrays)."""
    return NODE_ROWS * k + j


def design_offset(N: int) -> int:
    """Index of the first design variable of the simultaneous NLP (after the N nodes)."""
    return NODE_VARS * N


def row_of(i: int) -> tuple[int, str]:
    """``(node, name)`` of constraint row ``i``: the dynamics defect of a state or a path row."""
    k, j = divmod(int(i), NODE_ROWS)
    name = f"dynamics defect of {STATE_NAMES[j]}" if j < N_STATES else PATH_NAMES[j - N_STATES]
    return k, name


def node_order(N: int) -> np.ndarray:
    """The primal-dual order node by node: node k's variables, then node k's rows (of the KKT
    vector ``[x; lam_g]``, variables first)."""
    nx = n_variables(N)
    return np.concatenate([np.arange(nx).reshape(N, NODE_VARS),
                           nx + np.arange(n_rows(N)).reshape(N, NODE_ROWS)], axis=1).ravel()
