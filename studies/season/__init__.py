"""Season-wide wing design: one wing for several tracks (weighted lap times).
"""
from winglap._lazy import exports

_EXPORTS = {
    "Season": ".engine",
    "SeasonResult": ".engine",
    "SeasonError": ".engine",
    "season_optimum": ".engine",
    "parse_tracks": ".engine",
    "parse_weights": ".engine",
    "run_season": ".study",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = exports(__name__, _EXPORTS)
