"""Download circuits of the public TUMFTM racetrack-database on request, with a local cache.

* Base URL: ``WINGLAP_TRACKS_URL`` if set, else :data:`DEFAULT_URL`; a file is
  ``<base>/<Name>.csv``.
* Cache: ``WINGLAP_CACHE_DIR`` if set, else ``~/.cache/winglap/tracks``; a
  cached ``<Name>.csv`` is used without any network access (delete it to refresh).
* Downloads use ``urllib`` with a socket timeout (``timeout``, each wait for
  bytes) and an overall deadline (``deadline``, the whole download, checked
  between reads, so a server that drips bytes cannot hold a run), are imported
  as a track (the checks of :func:`~winglap.tracks.csv_import.import_csv`)
  before they enter the cache, and are written atomically (temporary file, then
  rename): a failed or invalid download never leaves a file in the cache.

The database's centre lines come from OpenStreetMap and its widths from
satellite images (LGPL-3.0 / ODbL); files are fetched only when asked for.
"""

from __future__ import annotations

import http.client
import os
import tempfile
import time
import urllib.error
import urllib.request
import warnings
from pathlib import Path

from .csv_import import COLUMNS, import_csv, read_centreline
from .track import TrackError

__all__ = ["DEFAULT_URL", "tumftm_names", "canonical_tumftm_name", "tumftm_url", "cache_dir", "fetch_tumftm"]

DEFAULT_URL = "https://raw.githubusercontent.com/TUMFTM/racetrack-database/master/tracks/"
DEFAULT_TIMEOUT_S = 30.0  # [s] longest wait for the next bytes
DEFAULT_DEADLINE_S = 120.0  # [s] longest whole download (the database's files are ~0.1 MB)
_CHUNK = 1 << 16
_NAMES = (
    "Austin", "BrandsHatch", "Budapest", "Catalunya", "Hockenheim", "IMS", "Melbourne", "MexicoCity",
    "Montreal", "Monza", "MoscowRaceway", "Norisring", "Nuerburgring", "Oschersleben", "Sakhir",
    "SaoPaulo", "Sepang", "Shanghai", "Silverstone", "Sochi", "Spa", "Spielberg", "Suzuka",
    "YasMarina", "Zandvoort",
)  # fmt: skip


def tumftm_names() -> list[str]:
    """Circuit names available in the TUMFTM racetrack-database."""
    return list(_NAMES)


def canonical_tumftm_name(name: str) -> str | None:
    """The database spelling of ``name`` (case-insensitive), or None if unknown."""
    return {n.lower(): n for n in _NAMES}.get(str(name).lower())


def tumftm_url(name: str) -> str:
    """Download URL of circuit ``name`` (honours ``WINGLAP_TRACKS_URL``)."""
    base = os.environ.get("WINGLAP_TRACKS_URL") or DEFAULT_URL
    return base.rstrip("/") + "/" + _canonical(name) + ".csv"


def cache_dir() -> Path:
    """Cache directory (honours ``WINGLAP_CACHE_DIR``)."""
    return Path(os.environ.get("WINGLAP_CACHE_DIR") or "~/.cache/winglap/tracks").expanduser()


def _canonical(name: str) -> str:
    canon = canonical_tumftm_name(name)
    if canon is None:
        raise TrackError(f"unknown TUMFTM track {name!r}; known: {', '.join(_NAMES)}")
    return canon


def _download(url: str, timeout: float, deadline: float) -> bytes:
    """The body at ``url``: each wait for bytes at most ``timeout`` [s], the whole download
    at most ``deadline`` [s] (checked after every read; raises ``TimeoutError``)."""
    end = time.monotonic() + deadline
    request = urllib.request.Request(url, headers={"User-Agent": "winglap"})
    chunks: list[bytes] = []
    with urllib.request.urlopen(request, timeout=min(timeout, deadline)) as response:
        while True:
            if time.monotonic() > end:
                got = sum(map(len, chunks))
                raise TimeoutError(f"download did not finish within the {deadline:g}-s deadline ({got} bytes received)")
            chunk = response.read1(_CHUNK)  # returns what one read gives: the deadline stays checked
            if not chunk:
                return b"".join(chunks)
            chunks.append(chunk)


def _check_track(path: Path, url: str, hint: str) -> None:
    """Refuse a downloaded file that does not import as a track (TrackError naming the URL)."""
    try:
        read_centreline(path)
    except TrackError as exc:
        raise TrackError(f"download from {url} is not a centre-line CSV: {str(exc).replace(str(path), 'file')}{hint}") from None
    try:
        with warnings.catch_warnings():  # the warnings come again when the cached file is loaded
            warnings.simplefilter("ignore")
            import_csv(path)
    except TrackError as exc:
        raise TrackError(f"download from {url} is not a valid track, not cached: {str(exc).replace(str(path), 'file')}{hint}") from None


def fetch_tumftm(name: str, timeout: float = DEFAULT_TIMEOUT_S, deadline: float = DEFAULT_DEADLINE_S) -> Path:
    """Path of the cached CSV of circuit ``name``, downloading it first if it is not cached.

    ``timeout`` [s]: longest wait for the next bytes; ``deadline`` [s]: longest whole
    download.  Raises :class:`TrackError` (with the URL and the reason) if the download
    fails, times out or is not a valid track (nothing is cached then).
    """
    canon = _canonical(name)
    target = cache_dir() / f"{canon}.csv"
    if target.is_file() and target.stat().st_size > 0:
        return target
    url = tumftm_url(canon)
    hint = f"; check the network or WINGLAP_TRACKS_URL, or pass the path of a local CSV file ({','.join(COLUMNS)}) instead"
    try:
        payload = _download(url, timeout, deadline)
    except urllib.error.HTTPError as exc:
        raise TrackError(f"cannot download TUMFTM track {canon!r} from {url}: HTTP {exc.code} {exc.reason}{hint}") from None
    except urllib.error.URLError as exc:
        raise TrackError(f"cannot download TUMFTM track {canon!r} from {url}: {exc.reason}{hint}") from None
    except (TimeoutError, OSError, http.client.HTTPException) as exc:
        raise TrackError(f"cannot download TUMFTM track {canon!r} from {url}: {exc or 'timed out'}{hint}") from None

    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(dir=target.parent, prefix=f".{canon}.", suffix=".part")
    tmp = Path(tmp_name)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(payload)
        _check_track(tmp, url, hint)
        os.replace(tmp, target)
    finally:
        tmp.unlink(missing_ok=True)
    return target
