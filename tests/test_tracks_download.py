"""TUMFTM download and cache, against a local HTTP server (never the internet)."""

from __future__ import annotations

import contextlib
import functools
import http.server
import socket
import threading
import time
from pathlib import Path

import pytest

from winglap.tracks import TrackError, fetch_tumftm, load_track, tumftm_names
from winglap.tracks.tumftm import DEFAULT_URL, cache_dir, tumftm_url

SHARED = Path(__file__).resolve().parents[2] / "shared" / "tracks"
pytestmark = pytest.mark.skipif(not (SHARED / "Monza.csv").is_file(), reason=f"reference circuits not found in {SHARED}")


class _CountingHandler(http.server.SimpleHTTPRequestHandler):
    requests: list[str]

    def do_GET(self):  # noqa: N802
        self.requests.append(self.path)
        super().do_GET()

    def log_message(self, *args):  # keep test output quiet
        pass


@contextlib.contextmanager
def serve(directory: Path):
    """Serve ``directory`` on 127.0.0.1 (ephemeral port) in a thread; yields (base_url, request log)."""
    log: list[str] = []
    handler = type("Handler", (_CountingHandler,), {"requests": log})
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), functools.partial(handler, directory=str(directory)))
    thread = threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}/", log
    finally:
        server.shutdown()
        server.server_close()
        thread.join()


@pytest.fixture
def env(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    cache = tmp_path / "cache"
    monkeypatch.setenv("WINGLAP_CACHE_DIR", str(cache))
    return cache


def test_defaults(monkeypatch: pytest.MonkeyPatch):
    monkeypatch.delenv("WINGLAP_TRACKS_URL", raising=False)
    monkeypatch.delenv("WINGLAP_CACHE_DIR", raising=False)
    assert tumftm_url("monza") == DEFAULT_URL + "Monza.csv"
    assert DEFAULT_URL == "https://raw.githubusercontent.com/TUMFTM/racetrack-database/master/tracks/"
    assert cache_dir() == Path.home() / ".cache" / "winglap" / "tracks"
    assert len(tumftm_names()) == 25 and "Nuerburgring" in tumftm_names()


def test_download_then_cache(env: Path, monkeypatch: pytest.MonkeyPatch):
    with serve(SHARED) as (url, log):
        monkeypatch.setenv("WINGLAP_TRACKS_URL", url.rstrip("/"))  # trailing slash optional
        path = fetch_tumftm("monza")  # case-insensitive
        assert path == env / "Monza.csv"
        assert path.read_bytes() == (SHARED / "Monza.csv").read_bytes()
        assert log == ["/Monza.csv"]
        assert fetch_tumftm("Monza") == path
        assert log == ["/Monza.csv"]  # second call served from the cache
    # server gone: still served from the cache, also through load_track
    tr = load_track("MONZA")
    assert tr.name == "Monza"
    assert tr.source == url + "Monza.csv"
    assert tr.meta["cache_path"] == str(path)
    assert tr.length == pytest.approx(import_length(SHARED / "Monza.csv"))
    assert sorted(p.name for p in env.iterdir()) == ["Monza.csv"]


def import_length(path: Path) -> float:
    from winglap.tracks import import_csv

    return import_csv(path).length


def test_404_gives_clear_error_and_no_cache_file(env: Path, monkeypatch: pytest.MonkeyPatch):
    assert not (SHARED / "Hockenheim.csv").exists()
    with serve(SHARED) as (url, log):
        monkeypatch.setenv("WINGLAP_TRACKS_URL", url)
        with pytest.raises(TrackError) as exc:
            fetch_tumftm("Hockenheim")
    msg = str(exc.value)
    assert url + "Hockenheim.csv" in msg and "404" in msg and "local CSV" in msg
    assert not env.exists() or list(env.iterdir()) == []


def test_unreachable_server_gives_clear_error(env: Path, monkeypatch: pytest.MonkeyPatch):
    with socket.socket() as sock:  # a port nobody listens on
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    monkeypatch.setenv("WINGLAP_TRACKS_URL", f"http://127.0.0.1:{port}/tracks/")
    with pytest.raises(TrackError) as exc:
        load_track("Spa")
    msg = str(exc.value)
    assert f"http://127.0.0.1:{port}/tracks/Spa.csv" in msg and "refused" in msg.lower() and "local CSV" in msg
    assert not env.exists() or list(env.iterdir()) == []


def test_timeout_gives_clear_error(env: Path, monkeypatch: pytest.MonkeyPatch):
    with socket.socket() as sock:  # accepts connections, never answers
        sock.bind(("127.0.0.1", 0))
        sock.listen()
        monkeypatch.setenv("WINGLAP_TRACKS_URL", f"http://127.0.0.1:{sock.getsockname()[1]}/")
        with pytest.raises(TrackError, match="timed out"):
            fetch_tumftm("Spa", timeout=0.3)
    assert not env.exists() or list(env.iterdir()) == []


def test_invalid_payload_is_not_cached(env: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    site = tmp_path / "site"
    site.mkdir()
    (site / "Zandvoort.csv").write_text("<html>not found</html>\n")
    with serve(site) as (url, _):
        monkeypatch.setenv("WINGLAP_TRACKS_URL", url)
        with pytest.raises(TrackError, match="not a centre-line CSV"):
            fetch_tumftm("Zandvoort")
    assert list(env.iterdir()) == []  # no partial or temporary file left


def test_unknown_name(env: Path):
    with pytest.raises(TrackError, match="Silverstone"):
        fetch_tumftm("Brooklands")


class _DripHandler(http.server.BaseHTTPRequestHandler):
    """Announces a large body, then sends one byte every 20 ms (at most 400 bytes: 8 s)."""

    def do_GET(self):  # noqa: N802
        self.send_response(200)
        self.send_header("Content-Length", "1000000")
        self.end_headers()
        try:
            for _ in range(400):
                self.wfile.write(b"1")
                self.wfile.flush()
                time.sleep(0.02)
        except OSError:  # the client gave up
            pass

    def log_message(self, *args):
        pass


def test_dripping_server_hits_the_overall_deadline(env: Path, monkeypatch: pytest.MonkeyPatch):
    """Every byte arrives well within the socket timeout, yet the download stops at its deadline."""
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), _DripHandler)
    thread = threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.05}, daemon=True)
    thread.start()
    try:
        monkeypatch.setenv("WINGLAP_TRACKS_URL", f"http://127.0.0.1:{server.server_address[1]}/")
        t0 = time.monotonic()
        with pytest.raises(TrackError, match="deadline") as exc:
            fetch_tumftm("Spa", timeout=2.0, deadline=0.5)
        assert time.monotonic() - t0 < 3.0
        assert "Spa.csv" in str(exc.value)
    finally:
        server.shutdown()
        server.server_close()
        thread.join()
    assert not env.exists() or list(env.iterdir()) == []


def test_invalid_track_is_not_cached_and_says_so(env: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    """A download that parses but is not a valid track (an open line) stays out of the cache."""
    site = tmp_path / "site"
    site.mkdir()
    rows = (SHARED / "Monza.csv").read_text().splitlines()
    (site / "Monza.csv").write_text("\n".join(rows[: len(rows) // 2]) + "\n")
    with serve(site) as (url, _):
        monkeypatch.setenv("WINGLAP_TRACKS_URL", url)
        with pytest.raises(TrackError, match="not a valid track") as exc:
            load_track("Monza")
    assert url + "Monza.csv" in str(exc.value) and "open line" in str(exc.value)
    assert not env.exists() or list(env.iterdir()) == []


def test_invalid_cached_file_names_the_file_to_delete(env: Path):
    env.mkdir(parents=True)
    rows = (SHARED / "Monza.csv").read_text().splitlines()
    bad = env / "Monza.csv"
    bad.write_text("\n".join(rows[: len(rows) // 2]) + "\n")
    with pytest.raises(TrackError) as exc:
        load_track("Monza")
    assert str(bad) in str(exc.value) and "delete it" in str(exc.value)
