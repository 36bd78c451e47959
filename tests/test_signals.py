"""Ctrl-C and SIGTERM stop the command at once: exit 130 (143), one line, no worker left behind.

The signals are sent to the command's process alone, with the default SIGINT
disposition a terminal gives it, as a user's Ctrl-C or a job scheduler's kill.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")


def _children(pid: int) -> list[int]:
    try:
        out = subprocess.run(["ps", "-o", "pid=", "--ppid", str(pid)], capture_output=True, text=True).stdout
    except FileNotFoundError:  # pragma: no cover
        pytest.skip("ps is not available")
    return [int(x) for x in out.split()]


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie counts as gone: it holds no memory and runs nothing
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split()[2] != "Z"
    except OSError:
        return False


def _start(*argv: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "winglap", *argv], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, preexec_fn=lambda: signal.signal(
                                signal.SIGINT, signal.SIG_DFL))


def _wait_for(proc: subprocess.Popen, text: str, timeout: float = 120.0) -> str:
    """Read stderr until ``text`` appears (the solve has started)."""
    seen = ""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        line = proc.stderr.readline()
        if not line:
            break
        seen += line
        if text in line:
            return seen
    raise AssertionError(f"{text!r} never appeared on stderr: {seen!r}")


@pytest.mark.parametrize("sig, code, word", [(signal.SIGINT, 130, "interrupted"),
                                             (signal.SIGTERM, 143, "terminated")])
def test_a_signal_during_a_raced_cold_solve_stops_it_at_once_and_kills_the_worker(sig, code, word):
    # ds 0.5: a solve of tens of seconds, still running when the signal comes whatever the caches
    # hold (at ds 1 a solve with the line cached and the node functions compiled ends in about 3 s)
    proc = _start("solve", "--track", "synthetic-3100", "--ds", "0.5", "--json")
    _wait_for(proc, "winglap solve:")
    t_wait = time.monotonic()  # inside Ipopt once the raced worker is forked (after the first guess)
    while not _children(proc.pid) and time.monotonic() - t_wait < 60.0 and proc.poll() is None:
        time.sleep(0.1)
    time.sleep(1.0)
    workers = _children(proc.pid)
    t0 = time.monotonic()
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=30)
    assert time.monotonic() - t0 < 5.0, "the command did not stop at once"
    assert proc.returncode == code, err
    assert f"winglap: {word}" in err
    assert "Traceback" not in err and "lap time" not in out and out.strip() == ""
    time.sleep(0.5)
    assert not [w for w in workers if _alive(w)], f"workers left behind: {workers}"


@pytest.mark.parametrize("delay", [0.5, 1.5])
def test_ctrl_c_during_start_up_prints_no_traceback(delay):
    proc = _start("solve", "--track", "synthetic-3100", "--ds", "1")  # about 5 s: still running at the signal
    time.sleep(delay)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    assert "winglap: interrupted" in err


def test_ctrl_c_during_a_wedge_keeps_every_finished_solve(tmp_path):
    """The wedge's history holds each solve finished before Ctrl-C, is whole JSON, and no
    temporary file is left beside it (resuming from it is tested in test_wedge.py)."""
    import json

    out = tmp_path / "w"
    # the loop from the baseline: long enough to be interrupted inside it
    proc = _start("wedge", "--track", "synthetic-3100", "--ds", "8", "--no-animation", "--start", "baseline",
                  "--out", str(out))
    _wait_for(proc, "solve   2:", timeout=300)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    assert "winglap: interrupted" in err and "Traceback" not in err
    history = json.loads((out / "history.json").read_text())
    assert len(history["lap"]) >= 2 and len(history["design"]) == len(history["lap"])
    assert not [p.name for p in out.iterdir() if p.name not in ("history.json",)], list(out.iterdir())


def test_ctrl_c_while_the_animation_renders_stops_at_once_and_leaves_no_encoder(tmp_path):
    """Ctrl-C during the rendering (the encoders run in threads and an ffmpeg process): exit 130
    within seconds, the results already written are kept, and no ffmpeg is left running."""
    out = tmp_path / "w"
    proc = _start("wedge", "--track", "synthetic-3100", "--ds", "8", "--out", str(out))
    _wait_for(proc, "rendering:", timeout=300)
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    assert time.monotonic() - t0 < 10
    assert "winglap: interrupted" in err and "Traceback" not in err
    assert (out / "wedge.npz").exists() and (out / "history.png").exists()
    time.sleep(0.5)
    left = subprocess.run(["pgrep", "-f", str(out)], capture_output=True, text=True).stdout.split()
    assert left == [], f"processes left behind: {left}"
