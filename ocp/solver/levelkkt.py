"""``levelkkt``: the lap's KKT systems factorised by level sets, inside the Ipopt CasADi ships.

Ipopt factorises its KKT matrix once or more per iteration; with MUMPS that is most of a lap
solve's time (docs/solver_candidates.md). The lap NLP's matrix is a chain of grid nodes closed
into a ring, and ``levelkkt.c`` (beside this file) factorises exactly such matrices: breadth-first
level sets of the matrix graph, the ring cut once so that every level holds one strand of the
chain, and a dense symmetric indefinite LDL^T with threshold 1x1/2x2 pivoting level by level
(the method, its sources and its limits are in the C file and in docs/solver.md, "The linear
solver"). It gives Ipopt the inertia it needs, as MA27 does.

Ipopt reaches it through the calling convention of its MA27 interface: the Ipopt CasADi bundles
loads "HSL" routines at run time from the library its option ``hsllib`` names, so the options
``linear_solver=ma27, hsllib=<this library>`` make Ipopt use it. No HSL code is involved.

* **Build.** ``$CC -O3 -pthread -shared -fPIC`` (about a second), once: the library's name
  carries the SHA-256 of the flags and the C source, in ``$WINGLAP_CACHE_DIR/levelkkt``
  (default ``~/.cache/winglap/levelkkt``), written to a temporary file renamed into place.
* **Choice.** :class:`~winglap.ocp.solver.settings.IpoptSettings` ``linear_solver``:
  ``"levelkkt"`` (the default, from ``$WINGLAP_LINEAR_SOLVER`` when that is set) or ``"mumps"``
  (Ipopt's own); any other name goes to Ipopt as it is.
* **Without a compiler** the solves use MUMPS; that is said once per process on stderr with
  the compiler's message, and nothing else changes.
"""
from __future__ import annotations

import hashlib
import os
from pathlib import Path

from winglap.cache import cache_dir
from winglap.progress import warn_once

__all__ = ["LINEAR_SOLVERS", "default_linear_solver", "ipopt_linear_options", "library_path"]

#: the linear solvers winglap names: its own level-set LDL^T and Ipopt's MUMPS
LINEAR_SOLVERS = ("levelkkt", "mumps")
SOURCE = Path(__file__).with_name("levelkkt.c")
FLAGS = ("-O3", "-pthread")
_state: dict = {}


def default_linear_solver() -> str:
    """``$WINGLAP_LINEAR_SOLVER`` if set (checked), else "levelkkt"."""
    name = os.environ.get("WINGLAP_LINEAR_SOLVER", "").strip().lower() or "levelkkt"
    if name not in LINEAR_SOLVERS:
        raise ValueError(f"WINGLAP_LINEAR_SOLVER={name!r}: expected one of {', '.join(LINEAR_SOLVERS)}")
    return name


def library_path() -> Path | None:
    """The compiled level-set solver (built on first use, then from the cache), or None where it
    cannot be built or loaded (said once on stderr)."""
    if "path" in _state:
        return _state["path"]
    from winglap.ocp.export_c.compiler import CompilerError, install_shared

    source = SOURCE.read_text()
    key = hashlib.sha256((" ".join(FLAGS) + "\n" + source).encode()).hexdigest()[:24]
    lib = cache_dir("levelkkt") / f"libwinglap_levelkkt_{key}.so"
    path: Path | None = lib
    try:
        if not lib.exists():
            install_shared(source, SOURCE.name, lib, flags=FLAGS)
    except CompilerError as exc:
        warn_once("the lap's KKT systems are solved by MUMPS (set WINGLAP_LINEAR_SOLVER=mumps to say "
                   f"so and silence this): {str(exc).splitlines()[0]}")
        path = None
    except OSError as exc:  # an unwritable cache
        warn_once(f"the lap's KKT systems are solved by MUMPS: {lib}: {' '.join(str(exc).split())[:300]}")
        path = None
    _state["path"] = path
    return path


def ipopt_linear_options(name: str) -> dict:
    """Ipopt's options for the linear solver ``name``: "levelkkt" becomes MA27's interface with
    ``hsllib`` set to the compiled library (MUMPS where it cannot be built); others pass as
    they are."""
    if name != "levelkkt":
        return {"linear_solver": name}
    path = library_path()
    if path is None:
        return {"linear_solver": "mumps"}
    return {"linear_solver": "ma27", "hsllib": str(path)}
