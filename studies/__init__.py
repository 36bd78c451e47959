"""Design studies over the lap OCP: design loops, the wedge, the season, the shooting comparison.
"""
from winglap._lazy import exports

_EXPORTS = {
    "ld_max": ".optimise",
    "lap_optimal_newton": ".optimise",
    "trust_region_newton": ".optimise",
    "lap_optimal_simultaneous": ".optimise",
    "History": ".history",
    "lap_optimal_trust_region": ".external_trust_region",
    "run_wedge": ".wedge.study",
    "Season": ".season.driver",
    "run_season": ".season.study",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = exports(__name__, _EXPORTS)
