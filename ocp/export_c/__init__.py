"""Export of winglap's CasADi functions (wing aero, node dynamics, the whole NLP) to C.

``command`` writes the export (``export_c``); ``functions`` holds the functions it generates
and CasADi's code generation of them; ``ports`` their documentation; ``files`` the headers,
data and Makefile around the generated code; ``ctext`` C literals; ``compiler`` runs ``$CC``.
"""
from winglap._lazy import exports

_EXPORTS = {
    "export_c": ".command",
    "export_summary": ".command",
    "export_text": ".command",
    "CompilerError": ".compiler",
    "compile_shared": ".compiler",
    "compiler_command": ".compiler",
    "aero_cfunctions": ".functions",
    "node_cfunctions": ".functions",
    "nlp_cfunctions": ".functions",
    "nlp_sources": ".functions",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = exports(__name__, _EXPORTS)
