"""The minimum-lap-time OCP over arc length with the wing design as NLP parameters.

Subpackages, one idea each: ``car`` (parameters, vehicle model, quasi-steady lap), ``nlp``
(collocation and derivatives), ``solver`` (the lap OCP, Ipopt, racing, compiled NLP, results),
``sensitivity`` (the multiplier gradient), ``shooting`` (the JAX simulator), ``export_c``.
"""
from winglap._lazy import exports

_EXPORTS = {
    "LapOCP": ".solver.lap",
    "IpoptSettings": ".solver.settings",
    "SolveError": ".solver.settings",
    "Warm": ".solver.settings",
    "solve_lap": ".solver.lap",
    "LapResult": ".solver.results",
    "compiled_ocp": ".solver.compiled",
    "CarParams": ".car.params",
    "ParameterError": ".car.params",
    "default_car": ".car.params",
    "load_car": ".car.params",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = exports(__name__, _EXPORTS)
