"""The OCP lap against the JAX forward-shooting lap: lap times, traces, gradients.
"""
from winglap._lazy import exports

_EXPORTS = {
    "compare": ".compare",
    "plot_comparison": ".compare",
    "Comparison": ".compare",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = exports(__name__, _EXPORTS)
