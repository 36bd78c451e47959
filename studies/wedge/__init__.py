"""The wedge study: the L/D-max wing versus the lap-time-optimal wing on one track, its
results file, plots and animation.
"""
from winglap._lazy import exports

_EXPORTS = {
    "run_wedge": ".study",
    "save_wedge": ".results",
    "load_wedge": ".results",
    "ResultsFileError": ".results",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = exports(__name__, _EXPORTS)
