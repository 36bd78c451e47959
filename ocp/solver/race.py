"""Race the first cold guesses of a lap solve on the machine's cores.

Ipopt's path from a cold start of the lap NLP is erratic in the first guess:
the friction margin of the quasi-steady speed profile decides whether a track
converges in 30 iterations or in 300 (examples in docs/solver.md).  A cold solve
of :class:`~winglap.ocp.solver.lap.LapOCP` therefore tries a sequence of
guesses, each with a budget.  On a machine with
a free core the first two guesses of that sequence are not tried one after the
other but at the same time: the first in this process, the second in a forked
worker process (CasADi holds the GIL, so a thread would not run in parallel).

The result does not depend on which one happens to finish first: the winner is
the guess that converges in the fewest Ipopt iterations, ties going to the
earlier guess of the sequence.  Both publish their iteration counts, and their
final counts once converged, in shared memory (:class:`Board`, written by an
Ipopt iteration callback), and a solve stops itself (Ipopt's
User_Requested_Stop) as soon as it can no longer win: once the other guess has
converged in fewer iterations, or in as many and comes first.  The attempts of
the race are returned in sequence order, each with its status and iterations,
the loser's as ``"stopped: the other guess converged in fewer iterations"``.

Racing is on by default when it can help and cannot hurt: Linux (where a fork
is safe), two or more usable cores, the main thread of a process that is not a
daemon (pool workers are, and have their core each), JAX not imported (its threads make a
fork unsafe), no Ipopt output requested, and the environment variable
``WINGLAP_RACE`` not ``0``.  The season's evaluators do not race (its tracks
share the cores).
``IpoptSettings.race`` forces it on (``True``) or off (``False``).

A worker does not outlive the process that forked it: it closes the pipe ends it does not use
(so a send to a parent that is gone fails instead of blocking on its own read end), asks the
kernel to kill it when the parent dies (``prctl(PR_SET_PDEATHSIG, SIGKILL)`` on Linux), checks
its parent's pid at every Ipopt iteration as a fallback, and takes the default action of
SIGINT and SIGTERM (a Ctrl-C at the terminal reaches the whole process group, the worker
included, even where the parent ignores or handles those signals).
"""
from __future__ import annotations

import ctypes
import multiprocessing as mp
import os
import signal
import sys
import threading
import time
import traceback
from multiprocessing.connection import wait

import casadi as ca

STOPPED = "stopped: the other guess converged in fewer iterations"
ENV = "WINGLAP_RACE"
SOL_KEYS = ("x", "f", "g", "lam_x", "lam_g", "lam_p")
PR_SET_PDEATHSIG = 1  # linux/prctl.h


def usable_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def eval_threads(setting: int | None) -> int:
    """Threads that evaluate the NLP's node functions in the solves that do not race (the warm
    re-solves, the sequential cold attempts, the gradient): ``setting``, or by default the usable
    cores, at most 4.  Raced solves evaluate in one thread each: the two racers already fill two
    cores, and more threads each make a raced cold solve slower (docs/solver.md)."""
    if setting is not None:
        if int(setting) < 1:
            raise ValueError(f"IpoptSettings.threads must be 1 or more, got {setting!r}")
        return int(setting)
    return max(1, min(usable_cores(), 4))


def race_possible(setting: bool | None, print_level: int) -> bool:
    """Whether a cold solve races its first two guesses (see the module text)."""
    if setting is not None:
        return bool(setting) and hasattr(os, "fork")
    # Linux only by default: on macOS a fork of a process with system frameworks loaded may crash
    return (sys.platform.startswith("linux") and usable_cores() >= 2 and os.environ.get(ENV, "") != "0"
            and threading.current_thread() is threading.main_thread()
            and not mp.current_process().daemon and print_level == 0
            and "jax" not in sys.modules)  # JAX runs threads of its own: forking it is unsafe


class Board:
    """Shared memory of a race (allocated before the fork): ``counts[i]``, the iteration entry i
    is at; ``finals[i]``, its iteration count once it has converged (-1 running, -2 ended
    without converging)."""

    def __init__(self, n: int):
        ctx = mp.get_context("fork")
        self.n = n
        self.counts = ctx.RawArray("l", n)
        self.finals = ctx.RawArray("l", n)
        # in a worker: the pid of the process that forked it (process-local, not shared)
        self.parent: int | None = None

    def reset(self) -> None:
        for i in range(self.n):
            self.counts[i], self.finals[i] = -1, -1

    def beaten(self, i: int, at: int | None = None) -> bool:
        """Entry i (at iteration ``at``, default its count) can no longer win: another entry has
        converged in fewer iterations, or in as many and comes earlier in the sequence."""
        c = self.counts[i] if at is None else at
        for j in range(self.n):
            k = self.finals[j]
            if j != i and k >= 0 and (c > k or (c == k and j < i)):
                return True
        return False


class IterationCounter(ca.Callback):
    """Ipopt iteration callback of a race entry: counts the iterations in ``board.counts[slot]``
    and stops the solve (Ipopt's User_Requested_Stop) once the entry can no longer win."""

    def __init__(self, name: str, nx: int, ng: int, np_: int):
        ca.Callback.__init__(self)
        self.nx, self.ng, self.np = nx, ng, np_
        self.board: Board | None = None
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
        b = self.board
        if b is None:
            return [0]
        if b.parent is not None and os.getppid() != b.parent:  # a worker whose parent is gone
            os._exit(1)
        b.counts[self.slot] += 1  # the first call is iteration 0
        return [1 if b.beaten(self.slot) else 0]


def _solve(solver, args, guess):
    sol = solver(**dict(args, x0=guess()))
    return sol, dict(solver.stats())


def attempt_record(info: dict, stats: dict) -> dict:
    """The record of one cold guess: ``info`` (its friction margin, ...) with Ipopt's status and
    iterations; a solve that stopped itself in a race says so."""
    status = stats.get("return_status", "unknown")
    if status == "User_Requested_Stop":
        status = STOPPED
    return dict(info, status=status, iterations=int(stats.get("iter_count", 0)))


def _tie_to_parent(parent: int, unused) -> None:
    """In a forked worker: close the parent's pipe ends ``unused``, die with the parent (see the
    module text) and leave at once if it is gone already."""
    for c in unused:
        c.close()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_DFL)
    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        except (OSError, AttributeError):  # pragma: no cover - no prctl: the pid check remains
            pass
    if os.getppid() != parent:
        os._exit(1)


def _worker(conn, unused, parent, solver, args, guess, board, slot, ok_statuses):
    """In the forked child: tie it to ``parent``, solve from ``guess()``, post the outcome on the
    board, send ``(sol, stats)`` or an error text."""
    _tie_to_parent(parent, unused)
    board.parent = parent
    try:
        sol, stats = _solve(solver, args, guess)
        ok = stats.get("return_status") in ok_statuses
        # on the board before the send: a full pipe blocks until the parent reads
        board.finals[slot] = int(stats.get("iter_count", 0)) if ok else -2
        keep = {k: v for k, v in stats.items() if isinstance(v, (str, int, float, bool))}
        conn.send(("ok", {k: ca.DM(sol[k]) for k in SOL_KEYS if k in sol}, keep))
    except BaseException:  # report anything, the parent decides
        board.finals[slot] = -2
        conn.send(("error", traceback.format_exc(), {}))
    finally:
        conn.close()


def race(entries, args, board: Board, ok_statuses, poll_s: float = 0.005, stall_s: float = 300.0):
    """Run ``entries`` = [(solver, guess, attempt_info), ...] at once: entry 0 in this process,
    the others in one forked process each.

    Each ``solver`` must have been built with an :class:`IterationCounter` whose ``board`` is
    ``board`` and whose ``slot`` is the entry's index.  Returns ``(winner, results)``:
    ``results[i] = (sol or None, stats, attempt)`` in entry order, ``winner`` the index of the
    converged entry with the fewest iterations (ties: the lower index) or None.  A worker that
    takes no Ipopt iteration for ``stall_s`` seconds is stopped and reported as stalled.
    """
    ctx = mp.get_context("fork")
    board.reset()
    procs, conns = {}, {}
    results: list = [None] * len(entries)
    best = None  # (iterations, index) of the best converged entry so far
    # entry 0's guess before the forks: what the guesses share (the transcription's
    # minimum-curvature line) is then made once, here, and the workers inherit it
    x0 = entries[0][1]()
    try:
        for i in range(1, len(entries)):
            solver, guess, _ = entries[i]
            recv, send = ctx.Pipe(duplex=False)
            unused = [*conns.values(), recv]  # the parent's ends: closed in the child
            p = ctx.Process(target=_worker, args=(send, unused, os.getpid(), solver, args, guess, board, i,
                                                  ok_statuses), daemon=True)
            p.start()
            send.close()
            procs[i], conns[i] = p, recv
        # entry 0 here: no fork or transfer for the first guess, which wins most races
        sol, stats = _solve(entries[0][0], args, lambda: x0)
        attempt = attempt_record(entries[0][2], stats)
        if attempt["status"] in ok_statuses:
            board.finals[0] = attempt["iterations"]
            best = (attempt["iterations"], 0)
        else:
            board.finals[0] = -2
        results[0] = (None if attempt["status"] == STOPPED else sol, stats, attempt)
        pending = {conns[i]: i for i in conns}
        progress = {i: (int(board.counts[i]), time.monotonic()) for i in conns}
        while pending:
            ready = wait(list(pending), timeout=poll_s if best is not None else 1.0)
            for c in ready:
                i = pending.pop(c)
                try:
                    kind, sol, stats = c.recv()
                except EOFError:
                    procs[i].join(1.0)
                    kind, sol, stats = "error", f"the worker died (exit code {procs[i].exitcode})", {}
                if kind == "ok":
                    attempt = attempt_record(entries[i][2], stats)
                    results[i] = (None if attempt["status"] == STOPPED else sol, stats, attempt)
                    if attempt["status"] in ok_statuses and (best is None or (attempt["iterations"], i) < best):
                        best = (attempt["iterations"], i)
                else:
                    attempt = dict(entries[i][2], status=f"worker failed: {sol.strip().splitlines()[-1]}",
                                   iterations=0)
                    results[i] = (None, {"return_status": attempt["status"]}, attempt)
            # a running entry that can no longer win is stopped now (its callback would stop it at
            # its next iteration)
            now = time.monotonic()
            for c, i in list(pending.items()):
                done = int(board.counts[i])
                if done != progress[i][0]:
                    progress[i] = (done, now)
                stalled = now - progress[i][1] > stall_s
                if board.beaten(i) or stalled:
                    procs[i].kill()
                    procs[i].join()
                    pending.pop(c)
                    status = f"worker stalled: no Ipopt iteration in {stall_s:g} s" if stalled else STOPPED
                    attempt = dict(entries[i][2], status=status, iterations=max(done, 0))
                    results[i] = (None, {"return_status": status}, attempt)
    finally:
        for p in procs.values():
            if p.is_alive():
                p.kill()
            p.join()
        for c in conns.values():
            c.close()
    return (best[1] if best is not None else None), results


def cold_sequence(ipopt, args, guess, racer, board, budget_solver, solver, what: str, ok_statuses):
    """The cold start of a lap NLP from its quasi-steady guesses, as the fixed-wing lap and the
    active-aero lap both do it.

    The guesses are the friction margins ``ipopt.guess_margin`` then ``ipopt.restart_margins``
    (only the first when ``ipopt.restart_after`` is 0 or not below ``max_iter``); each but the last
    gets ``restart_after`` iterations.  With a free core (:func:`race_possible`) the first two are
    raced (:func:`race`: the fewest iterations win), the rest run one after the other.

    ``guess(margin)`` gives the start x0; ``racer(k, last)`` race entry k's solver (``last``: no
    budget), built with an :class:`IterationCounter` on the :class:`Board` that ``board()`` gives
    once the racers are built; ``budget_solver()`` the solver with the budget; ``solver`` the one without it;
    ``what`` names the problem in the error (``"on Monza"``); ``ok_statuses`` the converged
    statuses.  Returns ``(sol, stats)`` with ``stats["attempts"]`` (every guess) and
    ``stats["iter_count"]`` (the race's winner's, or the total of the attempts); raises
    :class:`~winglap.ocp.solver.settings.SolveError` when no guess ran to a solution at all.
    """
    from winglap.ocp.solver.settings import SolveError

    margins = (ipopt.guess_margin,) + tuple(ipopt.restart_margins)
    budget = ipopt.restart_after
    if not budget or budget >= ipopt.max_iter:
        margins = margins[:1]
    attempts, total, first, results = [], 0, 0, []
    if len(margins) >= 2 and race_possible(ipopt.race, ipopt.print_level):
        # the first two guesses at once (the second in a forked worker); the fewest iterations win
        entries = [(racer(k, len(margins) == k + 1), (lambda m=m: guess(m)), {"friction_margin": m, "raced": True})
                   for k, m in enumerate(margins[:2])]
        win, results = race(entries, args, board(), ok_statuses)
        attempts = [a for _, _, a in results]
        if win is not None:
            sol, stats, _ = results[win]
            return sol, dict(stats, iter_count=attempts[win]["iterations"], attempts=attempts)
        total, first = max(a["iterations"] for a in attempts), 2  # both ran side by side
    sol, stats = None, {}
    for k in range(first, len(margins)):
        margin = margins[k]
        s = solver if k == len(margins) - 1 else budget_solver()
        sol = s(**dict(args, x0=guess(margin)))
        stats = dict(s.stats())
        total += int(stats.get("iter_count", 0))
        attempts.append(attempt_record({"friction_margin": margin}, stats))
        if stats.get("return_status") in ok_statuses:
            break
    if sol is None:  # the race was the whole sequence and neither guess converged
        sol, stats, _ = next((r for r in results if r[0] is not None), results[0])
        stats = dict(stats)
        if sol is None:
            raise SolveError(f"Ipopt did not converge {what}: "
                             + "; ".join(f"margin {a['friction_margin']}: {a['status']}" for a in attempts),
                             attempts[-1]["status"], None, {"attempts": attempts})
    stats["iter_count"] = total
    stats["attempts"] = attempts
    return sol, stats
