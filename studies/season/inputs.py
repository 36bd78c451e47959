"""The season's inputs: the track list, the weights, the tracks loaded; the season's error.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np


class SeasonError(ValueError):
    """A season input that cannot be used, or a season run that cannot go on (says which and why)."""


# -- inputs -------------------------------------------------------------------
def parse_tracks(tracks: str | Sequence[str]) -> list[str]:
    """``"T1,T2"`` or a sequence -> list of track specs (non-empty, no duplicates)."""
    items = tracks.split(",") if isinstance(tracks, str) else list(tracks)
    specs = [str(t).strip() for t in items]
    if not specs or any(not s for s in specs):
        raise SeasonError(f"--tracks needs a comma-separated list of track names or CSV paths, got {tracks!r}")
    seen = set()
    for s in specs:
        if s.lower() in seen:
            raise SeasonError(f"track {s!r} is given twice in --tracks (give it once, with a larger weight)")
        seen.add(s.lower())
    return specs


def parse_weights(weights: str | Sequence[float] | None, n_tracks: int) -> np.ndarray:
    """``"w1,w2,..."``, a sequence or None (equal weights) -> weights normalised to sum 1.

    Each weight must be a finite number >= 0 and at least one > 0; there must
    be one per track.  Only the ratios matter (see the module docstring).
    """
    if weights is None or (isinstance(weights, str) and not weights.strip()):
        return np.full(n_tracks, 1.0 / n_tracks)
    if isinstance(weights, str):
        items = [w.strip() for w in weights.split(",")]
        vals = []
        for i, w in enumerate(items):
            try:
                vals.append(float(w))
            except ValueError:
                raise SeasonError(f"--weights: entry {i + 1} ({w!r}) is not a number") from None
    else:
        vals = [float(w) for w in weights]
    w = np.asarray(vals, float)
    if w.size != n_tracks:
        raise SeasonError(f"--weights has {w.size} entries but --tracks has {n_tracks} tracks; "
                          "give one weight per track")
    for i, v in enumerate(w):
        if not math.isfinite(v):
            raise SeasonError(f"--weights: entry {i + 1} is {v}; weights must be finite")
        if v < 0:
            raise SeasonError(f"--weights: entry {i + 1} is {v:g}; weights must be >= 0")
    if w.sum() <= 0:
        raise SeasonError("--weights are all zero; at least one track needs a positive weight")
    return w / w.sum()


def load_tracks(specs: Sequence[str]):
    """Load every track here (so a bad name fails before any worker starts), naming the bad one."""
    from winglap.tracks import TrackError, load_track

    out = []
    for s in specs:
        try:
            out.append(load_track(s))
        except TrackError as exc:
            raise SeasonError(f"track {s!r}: {exc}") from None
    names = [t.name for t in out]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise SeasonError(f"tracks {sorted(dup)} appear twice in the season")
    return out

