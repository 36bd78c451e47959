"""Race the first cold guesses of a lap solve on the machine's cores.

Ipopt's path from a cold start of the lap NLP is erratic in the first guess:
the friction margin of the quasi-steady speed profile decides whether a track
converges in 30 iterations or in 300 (Catalunya at ds 2.5: 140 iterations from
the margin 0.9, 32 from 0.75; Austin at ds 3: 63 and 111).  :meth:`LapOCP._cold`
therefore tries a sequence of guesses, each with a budget.  On a machine with
a free core the first two guesses of that sequence are not tried one after the
other but at the same time, each in a forked worker process (CasADi holds the
GIL, so threads would not run in parallel), and the parent keeps the better.

The result does not depend on which worker happens to finish first: the winner
is the guess that converges in the fewest Ipopt iterations, ties going to the
earlier guess of the sequence.  Each worker publishes its iteration count in
shared memory (an Ipopt iteration callback), so once one guess has converged
in k iterations the other runs on only until it has taken k iterations or
converged in fewer; then it is killed.  The attempts of the race are returned
in sequence order, each with its status and iterations, the loser's as
``"stopped: the other guess converged in fewer iterations"``.

Racing is on by default when it can help and cannot hurt: two or more usable
cores, the main thread of a process that is not a daemon (pool workers are, and
have their core each), ``fork`` available, JAX not imported (its threads make a
fork unsafe), no Ipopt output requested, and the environment variable
``WINGLAP_RACE`` not ``0``.  The season's evaluators do not race (its tracks
share the cores).
``IpoptSettings.race`` forces it on (``True``) or off (``False``).
"""
from __future__ import annotations

import multiprocessing as mp
import os
import sys
import threading
import traceback
from multiprocessing.connection import wait

import casadi as ca
import numpy as np

STOPPED = "stopped: the other guess converged in fewer iterations"
ENV = "WINGLAP_RACE"
SOL_KEYS = ("x", "f", "g", "lam_x", "lam_g", "lam_p")


def usable_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def race_possible(setting: bool | None, print_level: int) -> bool:
    """Whether a cold solve races its first two guesses (see the module text)."""
    if setting is not None:
        return bool(setting) and hasattr(os, "fork")
    return (hasattr(os, "fork") and usable_cores() >= 2 and os.environ.get(ENV, "") != "0"
            and threading.current_thread() is threading.main_thread()
            and not mp.current_process().daemon and print_level == 0
            and "jax" not in sys.modules)  # JAX runs threads of its own: forking it is unsafe


class IterationCounter(ca.Callback):
    """Ipopt iteration callback that writes the number of the current iteration into
    ``counts[slot]`` (shared memory set before the fork); never stops the solve."""

    def __init__(self, name: str, nx: int, ng: int, np_: int):
        ca.Callback.__init__(self)
        self.nx, self.ng, self.np = nx, ng, np_
        self.counts = None
        self.slot = 0
        self.construct(name, {})

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "ret"

    def get_sparsity_in(self, i):
        n = ca.nlpsol_out(i)
        size = {"f": 1, "x": self.nx, "lam_x": self.nx, "g": self.ng, "lam_g": self.ng, "lam_p": self.np}[n]
        return ca.Sparsity.dense(size, 1)

    def eval(self, arg):
        if self.counts is not None:
            self.counts[self.slot] += 1  # the first call is iteration 0
        return [0]


def _worker(conn, solver, args, guess, counts, slot):
    """In the forked child: solve from ``guess()``, send ``(sol, stats)`` or an error text."""
    try:
        counts[slot] = -1
        sol = solver(**dict(args, x0=guess()))
        stats = dict(solver.stats())
        keep = {k: v for k, v in stats.items() if isinstance(v, (str, int, float, bool))}
        conn.send(("ok", {k: ca.DM(sol[k]) for k in SOL_KEYS if k in sol}, keep))
    except BaseException:  # report anything, the parent decides
        conn.send(("error", traceback.format_exc(), {}))
    finally:
        conn.close()


def race(entries, args, counts, ok_statuses, poll_s: float = 0.005):
    """Run ``entries`` = [(solver, guess, attempt_info), ...] at once, one forked process each.

    ``solver`` must have been built with an :class:`IterationCounter` whose ``counts`` is the
    shared array ``counts`` and whose ``slot`` is the entry's index.  Returns ``(winner, results)``:
    ``results[i] = (sol or None, stats, attempt)`` in entry order, ``winner`` the index of the
    converged entry with the fewest iterations (ties: the lower index) or None.
    """
    ctx = mp.get_context("fork")
    procs, conns = [], []
    for i, (solver, guess, _) in enumerate(entries):
        counts[i] = -1
        recv, send = ctx.Pipe(duplex=False)
        p = ctx.Process(target=_worker, args=(send, solver, args, guess, counts, i), daemon=True)
        p.start()
        send.close()
        procs.append(p)
        conns.append(recv)
    results: list = [None] * len(entries)
    pending = {conns[i]: i for i in range(len(entries))}
    best = None  # (iterations, index) of the best converged entry so far
    try:
        while pending:
            ready = wait(list(pending), timeout=poll_s if best is not None else None)
            for c in ready:
                i = pending.pop(c)
                try:
                    kind, sol, stats = c.recv()
                except EOFError:
                    procs[i].join(1.0)
                    kind, sol, stats = "error", f"the worker died (exit code {procs[i].exitcode})", {}
                attempt = dict(entries[i][2])
                if kind == "ok":
                    status = stats.get("return_status", "unknown")
                    attempt.update(status=status, iterations=int(stats.get("iter_count", 0)))
                    results[i] = (sol, stats, attempt)
                    if status in ok_statuses and (best is None or (attempt["iterations"], i) < best):
                        best = (attempt["iterations"], i)
                else:
                    attempt.update(status=f"worker failed: {sol.strip().splitlines()[-1]}", iterations=0)
                    results[i] = (None, {"return_status": attempt["status"]}, attempt)
            if best is not None:
                # a running entry can still win only while it has taken fewer iterations than the best
                # (or as many, if it comes earlier in the sequence)
                for c, i in list(pending.items()):
                    done = int(counts[i])
                    if done > best[0] or (done == best[0] and i > best[1]):
                        procs[i].kill()
                        procs[i].join()
                        pending.pop(c)
                        attempt = dict(entries[i][2], status=STOPPED, iterations=max(done, 0))
                        results[i] = (None, {"return_status": STOPPED}, attempt)
    finally:
        for p in procs:
            if p.is_alive():
                p.kill()
            p.join()
        for c in conns:
            c.close()
    return (best[1] if best is not None else None), results


def shared_counts(n: int):
    """A shared array of ``n`` iteration counters (allocated before the fork)."""
    return mp.get_context("fork").RawArray("l", n)
