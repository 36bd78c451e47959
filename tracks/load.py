"""Load a track by name or path: a bundled synthetic circuit, a centre-line CSV, or a circuit
of the TUMFTM racetrack-database (downloaded on request and cached)."""
from __future__ import annotations

import dataclasses
import os
from pathlib import Path

from .csv_import import DEFAULT_DS_M, import_csv
from .synthetic import bundled_names, synthetic
from .track import Track, TrackError
from .tumftm import canonical_tumftm_name, fetch_tumftm, tumftm_names, tumftm_url


def load_track(spec: str | os.PathLike, ds: float | None = None) -> Track:
    """Load a track from a bundled name, a CSV path or a TUMFTM circuit name (case-insensitive).

    ``ds`` is the node spacing [m]; default 1 m for synthetic circuits and
    2 m for CSV imports. TUMFTM circuits are taken from the cache or downloaded.
    """
    text = os.fspath(spec)
    if text.lower() in bundled_names():
        return synthetic(text.lower(), ds)
    path = Path(text).expanduser()
    if path.is_file():
        return import_csv(path, ds=DEFAULT_DS_M if ds is None else ds)
    canon = canonical_tumftm_name(text)
    if canon is not None:
        track = _import_cached(fetch_tumftm(canon), DEFAULT_DS_M if ds is None else ds, canon)
        return dataclasses.replace(track, source=tumftm_url(canon), meta=dict(track.meta, cache_path=track.source))
    looks_like_path = path.suffix.lower() == ".csv" or os.sep in text or "/" in text
    raise TrackError(
        (f"CSV file not found: {text}. " if looks_like_path else f"unknown track {text!r}. ")
        + f"Give a bundled track ({', '.join(bundled_names())}), the path of a CSV centre-line file "
        f"(x_m,y_m,w_tr_right_m,w_tr_left_m), or a TUMFTM circuit name ({', '.join(tumftm_names())})"
    )


def _import_cached(path: Path, ds: float, name: str) -> Track:
    """Import a cached download; if it fails, the error names the cached file to delete."""
    try:
        return import_csv(path, ds=ds, name=name)
    except TrackError as exc:
        raise TrackError(f"{exc} (the cached download {path} is invalid: delete it to download it again)") from None
