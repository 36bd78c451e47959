"""Solving the lap: the lap OCP and its Ipopt settings, raced cold starts, the compiled NLP,
results.
"""
from winglap._lazy import exports

_EXPORTS = {
    "LapOCP": ".lap",
    "IpoptSettings": ".settings",
    "SolveError": ".settings",
    "Warm": ".settings",
    "Evaluators": ".evaluators",
    "solve_lap": ".lap",
    "LapResult": ".results",
    "CompiledLapOCP": ".compiled",
    "compiled_ocp": ".compiled",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = exports(__name__, _EXPORTS)
