"""Ctrl-C and termination for the command line: stop at once, leave no process behind.

CasADi turns a Python ``KeyboardInterrupt`` raised inside an Ipopt run into a
failed solve (it logs ``KeyboardInterruptException`` and returns), so a
``KeyboardInterrupt`` cannot be relied on to reach the command.  The command
line therefore handles SIGINT and SIGTERM itself: it kills its worker
processes (raced cold starts, season workers), says ``winglap: interrupted``
on stderr and leaves with exit status 130 (143 for SIGTERM) without unwinding.
Files the tools write are replaced atomically (written to a temporary file,
then renamed), so whatever was complete before the signal stays on disk.
"""
from __future__ import annotations

import os
import signal
import sys

EXIT_INTERRUPTED = 130
_MAIN_PID: int | None = None  # the process that installed the handler (forked workers inherit it)


def kill_children() -> None:
    """Kill every child process of this one (and their children, where psutil is installed)."""
    try:
        import psutil  # present with dask.distributed; finds grandchildren too

        procs = psutil.Process().children(recursive=True)
        for p in procs:
            try:
                p.kill()
            except psutil.Error:
                pass
        return
    except ImportError:
        pass
    try:
        import multiprocessing

        for p in multiprocessing.active_children():
            p.kill()
    except Exception:  # pragma: no cover - best effort while exiting
        pass


def _stop(signum: int, frame) -> None:  # noqa: ARG001 - signal handler signature
    if os.getpid() != _MAIN_PID:  # a forked worker that got the terminal's SIGINT too: the parent speaks
        os._exit(EXIT_INTERRUPTED if signum == signal.SIGINT else 128 + signum)
    kill_children()
    what = "interrupted" if signum == signal.SIGINT else "terminated"
    try:
        os.write(2, f"\nwinglap: {what}\n".encode())
    except OSError:
        pass
    os._exit(EXIT_INTERRUPTED if signum == signal.SIGINT else 128 + signum)


def install() -> None:
    """Make SIGINT (Ctrl-C) and SIGTERM stop the command at once (see the module docstring)."""
    global _MAIN_PID
    _MAIN_PID = os.getpid()
    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            signal.signal(sig, _stop)
        except (ValueError, OSError):  # pragma: no cover - not the main thread
            pass


def quiet_broken_pipe() -> int:
    """Exit status after stdout's reader went away (``winglap track list | head``): no traceback."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except OSError:
        pass
    return 128 + signal.SIGPIPE
