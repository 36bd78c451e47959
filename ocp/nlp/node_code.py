"""The lap NLP's node functions compiled to C: the same instructions, evaluated natively.

The hand-built derivatives (:mod:`.derivatives`) evaluate a few small SX functions per grid
node (the node's lap-time contribution, its dynamics and path rows with their Jacobians, the
Hessian of its share of the Lagrangian) ``map``-ped over the grid; around them only index work
(gathers into CCS order) remains.  In CasADi's virtual machine the node Hessian alone costs
about 20 ms per evaluation at 1856 nodes; the same function compiled costs about 5 ms.  So the
node functions of a transcription are generated as C with CasADi's code generator, compiled
once with ``$CC -O2`` (about 0.4 s, 64 kB of C) into a shared library kept in the cache, and
loaded with ``casadi.external``; the assembly stays CasADi's.

* **Same numbers.** The generated C performs the virtual machine's operations in its order, in
  IEEE double precision (``-O2`` does not reassociate), so the outputs equal the virtual
  machine's to the bit (tested), and so do the solves.
* **Cache.** The library's name is the SHA-256 of its C source (and CasADi's version), in
  ``$WINGLAP_CACHE_DIR/nodes`` (default ``~/.cache/winglap/nodes``): a transcription with the
  same car, grid step, reference lap time and regularisation reuses it without the compiler.
  A build goes to a temporary file renamed into place, so parallel processes never load
  half-written libraries.
* **Without a compiler** (or with ``WINGLAP_NODE_CODE=vm``) the virtual machine evaluates the
  node functions, as before; a compiler that is missing or fails is said once per process on
  stderr, with its message; nothing else changes.
"""
from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path

import casadi as ca

from winglap.cache import cache_dir
from winglap.progress import warn_once

__all__ = ["MODES", "compiled_node_functions", "node_code_mode", "node_table"]

#: ``WINGLAP_NODE_CODE``: "compiled" (the default) or "vm"
MODES = ("compiled", "vm")
_loaded: dict = {}  # library path -> {name: external}, loaded once per process


def node_code_mode() -> str:
    """The node functions' evaluation: ``$WINGLAP_NODE_CODE`` ("compiled", the default, or "vm")."""
    mode = os.environ.get("WINGLAP_NODE_CODE", "").strip().lower() or "compiled"
    if mode not in MODES:
        raise ValueError(f"WINGLAP_NODE_CODE={mode!r}: expected one of {', '.join(MODES)}")
    return mode


def _generate(functions: list) -> str:
    """The C source of ``functions`` (one translation unit, no header)."""
    with tempfile.TemporaryDirectory(prefix="winglap-nodes-") as tmp:
        cg = ca.CodeGenerator("winglap_nodes.c", {"with_header": False})
        for f in functions:
            cg.add(f)
        cg.generate(tmp + os.sep)
        return Path(tmp, "winglap_nodes.c").read_text()


def node_table(functions: list):
    """``node_code -> {name: compiled external} | None`` for the derivative builders: None for
    "vm" (the default from :func:`node_code_mode` when ``node_code`` is None) or where no compiler
    works; the library compiled, or read from the cache, on the first call that asks for it."""
    compiled: dict = {}

    def table(node_code: str | None = None) -> dict | None:
        if (node_code or node_code_mode()) == "vm":
            return None
        if "nodes" not in compiled:
            ext = compiled_node_functions(functions)
            compiled["nodes"] = None if ext is None else {f.name(): e for f, e in zip(functions, ext)}
        return compiled["nodes"]
    return table


def compiled_node_functions(functions: list) -> list | None:
    """``functions`` (SX Functions with distinct names) as externals of one compiled library,
    in their order, or None where the node functions stay in the virtual machine
    (``WINGLAP_NODE_CODE=vm``, or no working compiler: said once on stderr)."""
    if node_code_mode() == "vm":
        return None
    from winglap.ocp.export_c.compiler import CompilerError, install_shared

    key = hashlib.sha256((ca.__version__ + "\n" + _generate(functions)).encode()).hexdigest()[:24]
    # the library's symbols carry the key: a process may load several of these libraries and the
    # C export's, whose functions have the same base names (a shared symbol would bind to the first)
    names = [f"wln_{key}_{f.name()}" for f in functions]
    lib = cache_dir("nodes") / f"libwinglap_nodes_{key}.so"
    if str(lib) in _loaded:
        ext = _loaded[str(lib)]
        return [ext[n] for n in names]
    try:
        if not lib.exists():
            renamed = [ca.Function(n, f.sx_in(), f.call(f.sx_in()), f.name_in(), f.name_out())
                       for n, f in zip(names, functions)]
            install_shared(_generate(renamed), "winglap_nodes.c", lib)
        ext = {n: ca.external(n, str(lib)) for n in names}
    except CompilerError as exc:
        warn_once(f"the lap's node functions are evaluated in CasADi's virtual machine "
                   f"(set WINGLAP_NODE_CODE=vm to say so and silence this): {str(exc).splitlines()[0]}")
        return None
    except (OSError, RuntimeError) as exc:  # an unwritable cache, a library that does not load
        warn_once(f"the lap's node functions are evaluated in CasADi's virtual machine: {lib}: "
                   f"{' '.join(str(exc).split())[:300]}")
        return None
    _loaded[str(lib)] = ext
    return [ext[n] for n in names]
