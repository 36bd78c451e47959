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

import ctypes
import hashlib
import os
from pathlib import Path

import numpy as np

from winglap.cache import cache_dir
from winglap.progress import warn_once

__all__ = ["LINEAR_SOLVERS", "MA27Calls", "default_linear_solver", "ipopt_linear_options", "library_path"]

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


class Analysis:
    """What :meth:`MA27Calls.analyse` keeps of a pattern: the 1-based triplets, the level
    structure (``ikeep``), the controls, and the suggested sizes of A and IW."""

    def __init__(self, n: int, irn: np.ndarray, icn: np.ndarray):
        self.n, self.nz = n, int(irn.size)
        self.irn = np.ascontiguousarray(irn, np.int32)
        self.icn = np.ascontiguousarray(icn, np.int32)
        self.ikeep = np.zeros(3 * n, np.int32)
        self.icntl, self.cntl = np.zeros(30, np.int32), np.zeros(5)  # CNTL(1): the pivot threshold
        self.flag = 0
        self.la = self.liw = 0  # MA27's NRLNEC and NIRNEC: INFO(5) and INFO(6)


def _p(a: np.ndarray, kind=ctypes.c_int):
    return a.ctypes.data_as(ctypes.POINTER(kind))


def _d(a: np.ndarray):
    return _p(a, ctypes.c_double)


class MA27Calls:
    """The library's four entry points through ctypes, with MA27's argument lists (as Ipopt makes
    them): :meth:`analyse` a pattern, :meth:`factorise` values into a workspace, :meth:`solve`."""

    def __init__(self, path: str | os.PathLike):
        self.lib = ctypes.CDLL(str(path))

    def analyse(self, n: int, irn: np.ndarray, icn: np.ndarray, pivtol: float) -> Analysis:
        """``irn``, ``icn``: 1-based rows and columns of the lower (or upper) triangle's entries;
        ``Analysis.flag`` is INFO(1), 0 on success."""
        an = Analysis(n, irn, icn)
        self.lib.ma27id_(_p(an.icntl), _d(an.cntl))
        an.cntl[0] = pivtol
        info = np.zeros(20, np.int32)
        N, NZ, liw = ctypes.c_int(n), ctypes.c_int(an.nz), ctypes.c_int(1)
        nsteps, iflag, ops = ctypes.c_int(0), ctypes.c_int(0), ctypes.c_double(0.0)
        self.lib.ma27ad_(ctypes.byref(N), ctypes.byref(NZ), _p(an.irn), _p(an.icn), _p(np.zeros(1, np.int32)),
                         ctypes.byref(liw), _p(an.ikeep), _p(np.zeros(2 * n, np.int32)), ctypes.byref(nsteps),
                         ctypes.byref(iflag), _p(an.icntl), _d(an.cntl), _p(info), ctypes.byref(ops))
        an.flag, an.la, an.liw = int(info[0]), int(info[4]), int(info[5])
        return an

    def factorise(self, an: Analysis, A: np.ndarray, iw: np.ndarray) -> tuple[np.ndarray, int]:
        """Factorise the values in ``A[:nz]`` (in the triplets' order) into ``A`` and ``iw``:
        ``(INFO, maxfrt)``. INFO(1): 0, 3 (singular; INFO(2) the rank), -3 or -4 (IW or A too
        small; INFO(2) the size asked for); INFO(15) the negative eigenvalues."""
        info = np.zeros(20, np.int32)
        N, NZ = ctypes.c_int(an.n), ctypes.c_int(an.nz)
        LA, LIW, nsteps, maxfrt = ctypes.c_int(A.size), ctypes.c_int(iw.size), ctypes.c_int(1), ctypes.c_int(0)
        self.lib.ma27bd_(ctypes.byref(N), ctypes.byref(NZ), _p(an.irn), _p(an.icn), _d(A), ctypes.byref(LA),
                         _p(iw), ctypes.byref(LIW), _p(an.ikeep), ctypes.byref(nsteps), ctypes.byref(maxfrt),
                         _p(np.zeros(2 * an.n, np.int32)), _p(an.icntl), _d(an.cntl), _p(info))
        return info, maxfrt.value

    def factorise_growing(self, an: Analysis, vals: np.ndarray, la: int, liw: int):
        """:meth:`factorise` into new arrays of ``la`` and ``liw`` entries, grown as INFO asks
        (as Ipopt does): ``(INFO, A, iw, maxfrt)``."""
        for _ in range(20):
            A, iw = np.empty(max(la, an.nz)), np.empty(liw, np.int32)
            A[:an.nz] = vals
            info, maxfrt = self.factorise(an, A, iw)
            if info[0] == -4:
                la = 2 * int(info[1])
            elif info[0] == -3:
                liw = 2 * int(info[1])
            else:
                break
        return info, A, iw, maxfrt

    def solve(self, an: Analysis, A: np.ndarray, iw: np.ndarray, maxfrt: int, x: np.ndarray) -> int:
        """Overwrite ``x`` (float64, contiguous) with the solution; INFO(1), 0 on success."""
        info = np.zeros(20, np.int32)
        N, LA, LIW = ctypes.c_int(an.n), ctypes.c_int(A.size), ctypes.c_int(iw.size)
        mf, nsteps = ctypes.c_int(maxfrt), ctypes.c_int(1)
        self.lib.ma27cd_(ctypes.byref(N), _d(A), ctypes.byref(LA), _p(iw), ctypes.byref(LIW),
                         _d(np.empty(maxfrt + 1)), ctypes.byref(mf), _d(x), _p(np.zeros(1, np.int32)),
                         ctypes.byref(nsteps), _p(an.icntl), _p(info))
        return int(info[0])
