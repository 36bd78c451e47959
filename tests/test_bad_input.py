"""Hostile input on the command line: one clear line on stderr, a non-zero exit, never a lap time.

Each row is an argument list, the exit status it must give and words the error
line must contain (what was wrong and where).  The commands run in this
process (``winglap.cli.main``), so the table is fast; every row fails before
any solve starts.
"""
from __future__ import annotations

import json

import pytest

from winglap import cli


@pytest.fixture(autouse=True)
def _no_signal_handlers(monkeypatch):
    """The command installs Ctrl-C handlers for its own process; not inside pytest."""
    monkeypatch.setattr(cli.signals, "install", lambda: None)


def run(argv, capsys):
    rc = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def _files(tmp_path):
    bad_utf8 = tmp_path / "latin1.json"
    bad_utf8.write_bytes('{"chord": 0.3, "note": "Nürburgring"}'.encode("latin-1"))
    as_text = tmp_path / "text.json"
    as_text.write_text(json.dumps({"chord": "0.31"}))
    as_bool = tmp_path / "bool.json"
    as_bool.write_text(json.dumps({"chord": True}))
    not_object = tmp_path / "list.json"
    not_object.write_text("[0.3, 1.5]")
    truncated = tmp_path / "truncated.json"
    truncated.write_text('{"chord": 0.3, "span"')
    return {"bad_utf8": bad_utf8, "as_text": as_text, "as_bool": as_bool, "not_object": not_object,
            "truncated": truncated}


SOLVE = ["solve", "--track", "synthetic-3100"]

# (argv, exit status, words the one-line error must contain)
CASES = [
    (SOLVE + ["--ds=-1"], 1, ["ds", "-1"]),
    (SOLVE + ["--ds", "0"], 1, ["ds", "0"]),
    (SOLVE + ["--ds", "nan"], 1, ["ds", "nan"]),
    (SOLVE + ["--ds", "inf"], 1, ["ds", "inf"]),
    (SOLVE + ["--ds", "1000"], 1, ["ds", "1000"]),
    (SOLVE + ["--ds", "1e-9"], 1, ["ds", "1e-09"]),
    (["export-c", "--out", "{tmp}/c", "--ds=-1"], 1, ["ds", "-1"]),
    (["wedge", "--track", "synthetic-3100", "--out", "{tmp}/w", "--ds", "0", "--no-animation"], 1, ["ds"]),
    (["season", "--tracks", "synthetic-3100", "--ds=-2", "--serial", "--out", "{tmp}/s"], 1, ["ds"]),
    (["solve", "--track", "no-such-track"], 1, ["unknown track", "no-such-track"]),
    (["solve", "--track", "{tmp}/missing.csv"], 1, ["not found", "missing.csv"]),
    (SOLVE + ["--design", "chord=0.2199999"], 1, ["chord", "0.2199999", "0.22"]),
    (SOLVE + ["--design", "chord=abc"], 1, ["chord", "abc"]),
    (SOLVE + ["--design", "nosuch=1"], 1, ["nosuch"]),
    (SOLVE + ["--design", "chord=nan"], 1, ["chord", "nan"]),
    (SOLVE + ["--design", "{as_text}"], 1, ["chord", "text.json"]),
    (SOLVE + ["--design", "{as_bool}"], 1, ["chord", "bool.json"]),
    (SOLVE + ["--design", "{bad_utf8}"], 1, ["latin1.json"]),
    (SOLVE + ["--design", "{not_object}"], 1, ["list.json"]),
    (SOLVE + ["--design", "{truncated}"], 1, ["truncated.json"]),
    (SOLVE + ["--aero", "nosuch"], 1, ["nosuch"]),
    (SOLVE + ["--aero", "external:math:pi"], 1, ["math", "pi", "callable"]),
    (SOLVE + ["--aero", "external:no_such_module_xyz:f"], 1, ["no_such_module_xyz"]),
    (SOLVE + ["--out", "/proc/winglap-cannot-write"], 1, ["--out", "/proc/winglap-cannot-write"]),
    (["aero", "--model", "nosuch"], 1, ["nosuch"]),
    (["wedge", "--track", "synthetic-3100", "--out", "{tmp}/w", "--max-solves", "0"], 1, ["max-solves", "0"]),
    (["season", "--tracks", "synthetic-3100,synthetic-power", "--weights", "1,-1", "--serial",
      "--out", "{tmp}/s"], 1, ["weight", "-1"]),
    (["season", "--tracks", "synthetic-3100,synthetic-power", "--weights", "1", "--serial",
      "--out", "{tmp}/s"], 1, ["weight"]),
    (["track", "show", "{tmp}/missing.csv"], 1, ["not found", "missing.csv"]),
]


@pytest.mark.parametrize("argv, code, words", CASES, ids=[" ".join(c[0][:4]) + " " + c[0][-1] for c in CASES])
def test_hostile_input_gives_one_clear_line_and_a_non_zero_exit(argv, code, words, tmp_path, capsys):
    names = dict(tmp=tmp_path, **_files(tmp_path))
    rc, out, err = run([a.format(**names) for a in argv], capsys)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == code, f"exit {rc}, stderr: {err!r}"
    assert "Traceback" not in err
    assert "lap time" not in out and "lap_time_s" not in out
    error = lines[-1]
    assert error.startswith("winglap ") and ": error: " in error, err
    assert sum(": error: " in ln for ln in lines) == 1, err
    for w in words:
        assert w.lower() in error.lower(), f"{w!r} not in {error!r}"
