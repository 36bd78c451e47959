"""The lap NLP: its node layout, direct collocation over arc length and its hand-assembled
derivatives.
"""
from winglap._lazy import exports

_EXPORTS = {
    "STATES": ".layout",
    "CONTROLS": ".layout",
    "PATH": ".layout",
    "NODE_VARS": ".layout",
    "NODE_ROWS": ".layout",
    "Transcription": ".transcription",
    "transcribe": ".transcription",
    "node_function": ".transcription",
    "node_outputs": ".transcription",
    "nlp_derivative_builder": ".derivatives",
    "nlp_derivative_functions": ".derivatives",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = exports(__name__, _EXPORTS)
