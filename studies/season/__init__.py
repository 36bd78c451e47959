"""Season-wide wing design: one wing for several tracks (weighted lap times).

inputs (track list, weights, :class:`SeasonError`), evaluator (one track's OCP on one process),
backends (serial, local processes, dask; pinned or dynamic placement), optimiser (the weighted
trust-region Newton loop, its history and result), driver (:class:`Season`, :func:`season_optimum`),
study (the ``python -m winglap.studies.season`` run and its files), options (its command-line
options; loads no solver).
"""
from winglap._lazy import exports

_EXPORTS = {
    "Season": ".driver",
    "season_optimum": ".driver",
    "SeasonResult": ".optimiser",
    "SeasonHistory": ".optimiser",
    "optimise_season": ".optimiser",
    "SeasonError": ".inputs",
    "parse_tracks": ".inputs",
    "parse_weights": ".inputs",
    "load_tracks": ".inputs",
    "TrackEvaluator": ".evaluator",
    "TrackJob": ".evaluator",
    "TrackEval": ".evaluator",
    "make_backend": ".backends",
    "run_season": ".study",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = exports(__name__, _EXPORTS)
