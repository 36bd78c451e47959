"""A raced cold solve's forked worker does not outlive its parent: SIGKILL or SIGTERM of the
parent during the race, or SIGINT to the process group, leaves no worker behind."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux") or not hasattr(os, "fork"),
                                reason="raced solves fork workers on Linux")

# a raced cold solve that takes seconds; the parent ignores SIGINT, as a process that handles
# it itself would (its worker then inherits SIG_IGN unless it resets it)
SCRIPT = textwrap.dedent("""
    import signal, sys
    if sys.argv[1] == "ignore-sigint":
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    from winglap.tracks import load_track
    from winglap.ocp.solver.lap import IpoptSettings, LapOCP
    ocp = LapOCP(load_track("synthetic-3100"), ds=1.0, ipopt=IpoptSettings(race=True))
    print("built", flush=True)
    ocp.solve()
""")


def _children(pid: int) -> list[int]:
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(stat.parent.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")  # a zombie has exited (nobody may reap it in a container)


def _start(mode: str):
    proc = subprocess.Popen([sys.executable, "-c", SCRIPT, mode], stdout=subprocess.PIPE, text=True,
                            start_new_session=True, env=dict(os.environ, WINGLAP_RACE="1"))
    assert proc.stdout.readline().strip() == "built"
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline:
        workers = [c for c in _children(proc.pid) if _alive(c)]
        if workers:
            time.sleep(0.5)  # well into the worker's solve
            return proc, workers
        time.sleep(0.05)
    proc.kill()
    pytest.fail("the raced solve started no worker within 60 s")


def _gone_within(pids: list[int], seconds: float) -> bool:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if not any(_alive(p) for p in pids):
            return True
        time.sleep(0.05)
    return False


@pytest.mark.parametrize("how", ["SIGKILL", "SIGTERM", "SIGINT to the group"])
def test_the_race_worker_dies_with_its_parent(how):
    proc, workers = _start("ignore-sigint" if how.startswith("SIGINT") else "default")
    try:
        if how == "SIGKILL":
            proc.kill()
        elif how == "SIGTERM":
            proc.terminate()
        else:
            os.killpg(proc.pid, signal.SIGINT)
            # at once, not after its solve (which takes seconds more at this grid)
            assert _gone_within(workers, 2.0), "the worker survived Ctrl-C"
            proc.kill()
        proc.wait(timeout=30)
        assert _gone_within(workers, 10.0), f"worker {workers} still running after {how} of its parent"
    finally:
        for p in workers + [proc.pid]:
            try:
                os.kill(p, signal.SIGKILL)
            except OSError:
                pass
