"""Export of winglap's CasADi functions (wing aero, node dynamics, the whole NLP) to C.
"""
from winglap._lazy import exports

_EXPORTS = {
    "export_c": ".codegen",
    "export_summary": ".codegen",
    "export_text": ".codegen",
    "CompilerError": ".codegen",
    "compile_shared": ".codegen",
    "compiler_command": ".codegen",
    "aero_cfunctions": ".codegen",
    "node_cfunctions": ".codegen",
    "nlp_cfunctions": ".codegen",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = exports(__name__, _EXPORTS)
