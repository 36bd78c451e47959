"""winglap: the rear wing that makes a race car fastest around a lap.

The lap is a minimum-time optimal-control problem over arc length with the
wing design as NLP parameters; the design gradient comes from the multipliers
of one solve.  The names below are imported on first use::

    from winglap import LapOCP, REAR_WING
    res = LapOCP("synthetic-3100", ds=2.0).solve(REAR_WING.baseline)
    print(res.lap_time, res.dT_dtheta)

Subpackages: ``tracks`` (circuits), ``aero`` (design space, wing models),
``ocp`` (the lap OCP), ``studies`` (design studies), ``cli`` (the command).
"""
from winglap._lazy import exports


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("winglap")
    except PackageNotFoundError:  # pragma: no cover - a source tree that is not installed
        return "unknown"


_EXPORTS = {
    "LapOCP": ".ocp.solver.lap",
    "IpoptSettings": ".ocp.solver.settings",
    "SolveError": ".ocp.solver.settings",
    "solve_lap": ".ocp.solver.lap",
    "LapResult": ".ocp.solver.results",
    "CarParams": ".ocp.car.params",
    "default_car": ".ocp.car.params",
    "load_car": ".ocp.car.params",
    "Track": ".tracks",
    "TrackError": ".tracks",
    "load_track": ".tracks",
    "REAR_WING": ".aero",
    "DesignError": ".aero",
    "get_model": ".aero",
    "model_names": ".aero",
}
__all__ = sorted(_EXPORTS) + ["__version__"]
_getattr, __dir__ = exports(__name__, _EXPORTS)


def __getattr__(attr: str):
    if attr == "__version__":  # read on first use: importing winglap stays cheap
        globals()["__version__"] = v = _version()
        return v
    return _getattr(attr)
