"""Closed race circuits as curvature kappa(s) with left/right half-widths.

Sources: bundled synthetic circuits (:func:`bundled_names`), centre-line CSV
files (:func:`import_csv`) and the TUMFTM racetrack-database, downloaded on
request and cached (:func:`fetch_tumftm`). :func:`load_track` accepts any of them.
"""
from winglap._lazy import exports

_EXPORTS = {
    "Track": ".track",
    "TrackError": ".track",
    "TrackWarning": ".track",
    "load_track": ".load",
    "bundled_names": ".synthetic",
    "import_csv": ".csv_import",
    "DEFAULT_DS_M": ".csv_import",
    "DEFAULT_SMOOTHING_M": ".csv_import",
    "MAX_DKAPPA_DS": ".csv_import",
    "tumftm_names": ".tumftm",
    "fetch_tumftm": ".tumftm",
    "build": ".builder",
    "Straight": ".builder",
    "Arc": ".builder",
    "Clothoid": ".builder",
    "corner": ".builder",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = exports(__name__, _EXPORTS)
