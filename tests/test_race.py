"""Racing the first two cold guesses in two worker processes (ocp/solver/race.py)."""
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import casadi as ca
import pytest

from winglap.ocp.solver import race
from winglap.ocp.solver.lap import OK_STATUSES

# the fake solvers' workers only sleep and send: a fork of this process (which may have imported
# JAX, and JAX warns about any fork) is safe for them
pytestmark = [pytest.mark.skipif(not hasattr(os, "fork"), reason="racing needs fork"),
              pytest.mark.filterwarnings("ignore:os.fork\\(\\) was called:RuntimeWarning")]


class FakeSolver:
    """Stands in for an Ipopt solver with the race's iteration callback: takes ``iterations``
    steps of ``dt`` seconds, counting them on the board and stopping once beaten, then ends with
    ``status`` (or raises / dies)."""

    def __init__(self, iterations, dt, status="Solve_Succeeded", board=None, slot=0, fail=None):
        self.iterations, self.dt, self.status, self.fail = iterations, dt, status, fail
        self.board, self.slot = board, slot
        self._stats = {}

    def __call__(self, **args):
        for k in range(self.iterations + 1):  # iteration 0 is the start
            self.board.counts[self.slot] += 1
            if self.board.beaten(self.slot):
                self._stats = {"return_status": "User_Requested_Stop", "iter_count": k}
                return {"x": ca.DM([float(self.slot)]), "f": ca.DM(1.0)}
            time.sleep(self.dt)
        if self.fail == "raise":
            raise RuntimeError("the fake solver broke")
        if self.fail == "die":
            os._exit(3)
        self._stats = {"return_status": self.status, "iter_count": self.iterations}
        return {"x": ca.DM([float(self.slot)]), "f": ca.DM(1.0)}

    def stats(self):
        return self._stats


def run(specs):
    board = race.Board(len(specs))
    entries = [(FakeSolver(*s[:2], **s[2] if len(s) > 2 else {}, board=board, slot=i),
                (lambda: None), {"friction_margin": 0.9 - 0.15 * i, "raced": True})
               for i, s in enumerate(specs)]
    return race.race(entries, {}, board, OK_STATUSES, poll_s=0.001)


def test_the_fewest_iterations_win_not_the_first_to_finish():
    # the worker (entry 1) finishes first, with fast iterations, but needs more of them: entry 0 wins
    win, res = run([(6, 0.03), (9, 0.002)])
    assert win == 0
    assert float(res[0][0]["x"]) == 0.0 and res[0][2]["iterations"] == 6
    assert res[1][2]["status"] == "Solve_Succeeded" and res[1][2]["iterations"] == 9
    # the worker needs fewer iterations: it wins, and entry 0 stops itself once it has taken more
    win, res = run([(40, 0.01), (5, 0.005)])
    assert win == 1 and float(res[1][0]["x"]) == 1.0
    assert res[0][2]["status"] == race.STOPPED and 5 < res[0][2]["iterations"] < 40
    # entry 0 converges first: the slower worker is stopped as soon as it has taken as many
    win, res = run([(5, 0.001), (30, 0.02)])
    assert win == 0 and res[1][2]["status"] == race.STOPPED and res[1][0] is None
    assert res[1][2]["iterations"] <= 6


def test_a_tie_goes_to_the_earlier_guess():
    win, _ = run([(7, 0.01), (7, 0.001)])
    assert win == 0


def test_failures_of_a_worker_are_reported_and_the_other_wins():
    win, res = run([(8, 0.002), (3, 0.001, {"fail": "raise"})])
    assert win == 0
    assert res[1][2]["status"].startswith("worker failed: RuntimeError: the fake solver broke")
    win, res = run([(8, 0.002), (3, 0.001, {"fail": "die"})])
    assert win == 0 and "the worker died (exit code 3)" in res[1][2]["status"]
    # a solve that ends without converging is no winner either
    win, res = run([(4, 0.001, {"status": "Maximum_Iterations_Exceeded"}), (6, 0.002)])
    assert win == 1 and res[0][2]["status"] == "Maximum_Iterations_Exceeded"
    win, res = run([(4, 0.001, {"status": "Maximum_Iterations_Exceeded"}), (2, 0.001, {"fail": "raise"})])
    assert win is None


def test_a_stalled_worker_is_stopped_and_reported():
    board = race.Board(2)

    class Hang(FakeSolver):
        def __call__(self, **args):
            self.board.counts[self.slot] += 1
            time.sleep(60)

    entries = [(FakeSolver(3, 0.001, status="Maximum_Iterations_Exceeded", board=board, slot=0), (lambda: None),
                {"friction_margin": 0.9}),
               (Hang(0, 0, board=board, slot=1), (lambda: None), {"friction_margin": 0.75})]
    t0 = time.perf_counter()
    win, res = race.race(entries, {}, board, OK_STATUSES, poll_s=0.001, stall_s=0.5)
    assert win is None and time.perf_counter() - t0 < 10
    assert res[1][2]["status"] == "worker stalled: no Ipopt iteration in 0.5 s"


def test_race_possible_respects_settings_and_environment(monkeypatch):
    assert race.race_possible(False, 0) is False
    assert race.race_possible(True, 5) is True
    monkeypatch.setenv(race.ENV, "0")
    assert race.race_possible(None, 0) is False
    monkeypatch.delenv(race.ENV)
    assert race.race_possible(None, 3) is False  # Ipopt output requested: one log, not two
    monkeypatch.setitem(sys.modules, "jax", object())  # JAX's threads: no fork
    assert race.race_possible(None, 0) is False
    monkeypatch.delitem(sys.modules, "jax")
    assert race.race_possible(None, 0) is (race.usable_cores() >= 2 and sys.platform.startswith("linux"))
    monkeypatch.setattr(sys, "platform", "darwin")
    assert race.race_possible(None, 0) is False  # forced on only: race_possible(True, ...)


RACED = """
import json, sys
sys.path.insert(0, {root!r})
from winglap.ocp.solver.lap import IpoptSettings, LapOCP
from winglap.tracks import load_track
track = load_track("synthetic-3100")
seq = LapOCP(track, ds=8.0, ipopt=IpoptSettings(race=False)).solve()
ocp = LapOCP(track, ds=8.0)  # the default: raced on two cores
raced = ocp.solve()
again = ocp.solve(warm=True)
out = {{k: [r.lap_time, r.dT_dtheta.tolist(), r.iterations, r.attempts] for k, r in
       (("seq", seq), ("raced", raced), ("again", again))}}
print(json.dumps(out))
"""


@pytest.mark.skipif(race.usable_cores() < 2, reason="racing needs two cores")
def test_a_raced_cold_solve_equals_the_sequential_one():
    """In a fresh process (this one may have imported JAX, whose threads make a fork unsafe)."""
    root = str(Path(__file__).resolve().parents[1])
    out = subprocess.run([sys.executable, "-c", RACED.format(root=root)], capture_output=True, text=True,
                         check=True, timeout=300)
    res = json.loads(out.stdout.strip().splitlines()[-1])
    (T_seq, g_seq, _, _), (T, g, iterations, attempts), (T_again, _, it_again, _) = (
        res["seq"], res["raced"], res["again"])
    assert [a["friction_margin"] for a in attempts] == [0.9, 0.75]
    assert all(a["raced"] for a in attempts)
    winners = [a for a in attempts if a["status"] in OK_STATUSES]
    assert winners and iterations == min(a["iterations"] for a in winners)
    if attempts[0]["status"] in OK_STATUSES and attempts[0]["iterations"] <= iterations:
        # the first guess won: the very same solution as the sequential solve
        assert T == T_seq and g == g_seq
    # the winner's primal-dual point is kept: a warm re-solve from it takes few iterations
    assert it_again <= 3 and abs(T_again - T) < 1e-6
