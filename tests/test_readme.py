"""The README's Python example runs as written and prints a lap time and the gradient."""

from __future__ import annotations

import contextlib
import io
import shlex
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


def readme_commands(text: str) -> list[list[str]]:
    """The ``winglap ...`` command lines the README shows (inline code and indented blocks), as argv."""
    lines = re.findall(r"`winglap ([^`<]+)`", text) + re.findall(r"&& winglap (.+)$", text, flags=re.M)
    return [shlex.split(line) for line in dict.fromkeys(lines)]


def test_readme_commands_parse():
    """Every command line of the README is accepted by the real parser (parsed, not run)."""
    from winglap.cli import build_parser

    commands = readme_commands(README.read_text())
    verbs = {argv[0] for argv in commands}
    assert {"aero", "track", "solve", "wedge", "season", "shoot", "export-c"} <= verbs
    parser = build_parser()
    for argv in commands:
        if len(argv) == 1:  # a verb named alone in the text
            continue
        args = parser.parse_args(argv)
        assert callable(args.func), argv
