"""C source text: comments, numeric literals, arrays and strings as the generated files write
them, and the one way a generated file is written."""
from __future__ import annotations

from pathlib import Path

import numpy as np


def c_comment(lines: list[str]) -> str:
    """A C block comment of ``lines``."""
    return "/*\n" + "\n".join((" * " + ln).rstrip() for ln in lines) + "\n */\n"


def c_double(v: float) -> str:
    """A double as a C literal that reads back to the same value (``NAN``, ``INFINITY`` from
    ``math.h``)."""
    v = float(v)
    if np.isnan(v):
        return "NAN"
    if np.isinf(v):
        return "INFINITY" if v > 0 else "-INFINITY"
    return repr(v)


def c_array(ctype: str, name: str, values, per_line: int = 6) -> str:
    """The definition of a C array ``name`` of ``values``, ``per_line`` to a line."""
    vals = [c_double(v) for v in np.asarray(values, float).ravel()]
    rows = [", ".join(vals[i:i + per_line]) for i in range(0, len(vals), per_line)]
    return f"{ctype} {name}[{len(vals)}] = {{\n  " + ",\n  ".join(rows) + "\n};\n"


def c_string(s: str) -> str:
    """A C string literal."""
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def write_file(path: Path, text: str, written: dict, key: str) -> None:
    """Write ``text`` to ``path`` and record it in ``written[key]`` (the export's file list)."""
    path.write_text(text)
    written[key] = path
