"""The README's Python example runs as written and prints a lap time and the gradient."""

from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def python_blocks(text: str) -> list[str]:
    """The bodies of the ```python fenced blocks of a Markdown text, in order."""
    return re.findall(r"^```python\n(.*?)^```", text, flags=re.M | re.S)


def test_readme_has_one_python_example():
    assert len(python_blocks(README.read_text())) == 1


def test_readme_python_example_runs():
    (code,) = python_blocks(README.read_text())
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, str(README), "exec"), {"__name__": "__readme__"})
    lines = out.getvalue().splitlines()
    lap = re.match(r"lap time (\d+\.\d+) s$", lines[0])
    assert lap is not None and 30.0 < float(lap.group(1)) < 80.0
    assert len(lines) == 1 + 15  # one line per design variable
