"""Progress on stderr for the long phases of a command (tqdm).

A phase that runs for more than a few seconds without output (a season's
single-track optima, a C compile, a JAX trace) shows a tqdm bar on stderr:
:func:`bar` for a phase with a count (tracks done of n), :func:`ticking` for
one without (the elapsed time, redrawn every second).  Bars are drawn only
when stderr is a terminal and the command was not given ``--quiet``; a log
file or a pipe gets the one-line messages of the phases instead (:func:`note`),
and ``--quiet`` silences those too (warnings and errors are always printed).
"""
from __future__ import annotations

import contextlib
import sys
import threading
from typing import Iterator

_quiet = False


def set_quiet(quiet: bool) -> None:
    """``--quiet``: no progress bars and no progress lines on stderr from here on."""
    global _quiet
    _quiet = bool(quiet)


def is_quiet() -> bool:
    return _quiet


def bars_on() -> bool:
    """Bars are drawn: not ``--quiet`` and stderr is a terminal."""
    if _quiet:
        return False
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):  # a closed or replaced stream
        return False


def note(msg: str) -> None:
    """One progress line on stderr (nothing with ``--quiet``)."""
    if not _quiet:
        print(msg, file=sys.stderr, flush=True)


_warned: set = set()


def warn_once(msg: str) -> None:
    """``winglap: msg`` on stderr, the first time this process meets ``msg`` (also with
    ``--quiet``: a warning, not progress)."""
    if msg not in _warned:
        _warned.add(msg)
        print(f"winglap: {msg}", file=sys.stderr, flush=True)


def bar(total: int, desc: str, unit: str = "it", enabled: bool = True):
    """A tqdm bar on stderr for ``total`` steps (a disabled one, which does nothing, when
    :func:`bars_on` or ``enabled`` is False).  Use as a context manager and call ``.update()``."""
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit=unit, file=sys.stderr, disable=not (enabled and bars_on()),
                leave=False, dynamic_ncols=True)


@contextlib.contextmanager
def ticking(desc: str, total: int | None = None, unit: str = "it", enabled: bool = True) -> Iterator:
    """A bar whose elapsed time is redrawn every second while the block runs (for a phase
    that reports no steps, or few); yields the bar (``.update()`` for steps, if any)."""
    b = bar(total, desc, unit, enabled) if total is not None else _elapsed_bar(desc, enabled)
    stop = threading.Event()
    thread = None
    if not b.disable:
        def tick() -> None:
            while not stop.wait(1.0):
                b.refresh()

        thread = threading.Thread(target=tick, name="winglap-progress", daemon=True)
        thread.start()
    try:
        yield b
    finally:
        stop.set()
        if thread is not None:
            thread.join()
        b.close()


def _elapsed_bar(desc: str, enabled: bool = True):
    from tqdm import tqdm

    return tqdm(total=None, desc=desc, bar_format="{desc}: {elapsed} elapsed", file=sys.stderr,
                disable=not (enabled and bars_on()), leave=False, dynamic_ncols=True)
