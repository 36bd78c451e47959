"""The compiled solve's cache cannot crash the solver: a damaged library, a meta.json that does not
parse, or a library that does not load is rebuilt (one line on stderr) and the lap is the same;
with ``--fallback`` and no compiler the solve goes on uncompiled.

Every solve runs in a fresh process (``winglap solve --compiled``): a process that has a library
loaded would keep its mapping of the old file.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

import pytest

from winglap.ocp.solver.library import LIB_NAME, META_NAME, file_sha256

DS = "25"
needs_cc = pytest.mark.skipif(shutil.which(os.environ.get("CC", "gcc").split()[0]) is None,
                              reason="needs the system C compiler ($CC, default gcc)")


def solve(cache, *extra, cc=None):
    env = dict(os.environ, WINGLAP_CACHE_DIR=str(cache), WINGLAP_RACE="0")
    if cc is not None:
        env["CC"] = cc
    proc = subprocess.run([sys.executable, "-m", "winglap", "solve", "--track", "synthetic-3100", "--ds", DS,
                           "--compiled", "--json", *extra], capture_output=True, text=True, env=env, timeout=600)
    return proc.returncode, proc.stdout, proc.stderr


def entry(cache):
    (d,) = [p for p in (cache / "compiled").iterdir() if not p.name.startswith(".")]
    return d


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    cache = tmp_path_factory.mktemp("cache")
    rc, out, err = solve(cache)
    assert rc == 0, err
    return cache, json.loads(out)["lap_time_s"]


def _rebuilt_and_same_lap(cache, lap, says):
    rc, out, err = solve(cache)
    assert rc == 0, err  # not a Bus error (rc -7 / 135)
    assert says in err and "rebuilding" in err and len([ln for ln in err.splitlines() if says in ln]) == 1
    assert json.loads(out)["lap_time_s"] == lap
    d = entry(cache)
    meta = json.loads((d / META_NAME).read_text())
    assert meta["lib_sha256"] == file_sha256(d / LIB_NAME)
    assert not [p for p in (cache / "compiled").iterdir() if p.name.startswith(".")]  # nothing half-written


@needs_cc
def test_meta_records_the_library_checksum_and_a_whole_entry_is_reused(built):
    cache, lap = built
    d = entry(cache)
    assert json.loads((d / META_NAME).read_text())["lib_sha256"] == file_sha256(d / LIB_NAME)
    rc, out, err = solve(cache, cc="/nonexistent/cc")  # reused: no compiler needed
    assert rc == 0 and "rebuilding" not in err and json.loads(out)["lap_time_s"] == lap


@needs_cc
def test_a_truncated_library_is_rebuilt(built):
    cache, lap = built
    lib = entry(cache) / LIB_NAME
    data = lib.read_bytes()
    lib.write_bytes(data[: len(data) // 2])
    _rebuilt_and_same_lap(cache, lap, "does not match its SHA-256")


@needs_cc
def test_a_library_with_flipped_bytes_is_rebuilt(built):
    cache, lap = built
    lib = entry(cache) / LIB_NAME
    data = bytearray(lib.read_bytes())
    for i in range(len(data) // 3, len(data) // 3 + 64):
        data[i] ^= 0xFF
    lib.write_bytes(bytes(data))
    _rebuilt_and_same_lap(cache, lap, "does not match its SHA-256")


@needs_cc
def test_a_meta_json_that_does_not_parse_does_not_keep_the_old_library(built):
    cache, lap = built
    d = entry(cache)
    (d / LIB_NAME).write_bytes(b"not a library")  # must not be loaded
    (d / META_NAME).write_text('{"key": ')
    _rebuilt_and_same_lap(cache, lap, f"{META_NAME} does not parse")


@needs_cc
def test_a_library_that_does_not_load_is_rebuilt(built):
    cache, lap = built
    d = entry(cache)
    (d / LIB_NAME).write_bytes(b"\x7fELF but nothing else")
    meta = json.loads((d / META_NAME).read_text())
    meta["lib_sha256"] = file_sha256(d / LIB_NAME)  # passes the check, fails the load
    (d / META_NAME).write_text(json.dumps(meta))
    _rebuilt_and_same_lap(cache, lap, "does not load")


@needs_cc
def test_a_damaged_library_without_a_compiler_falls_back(built):
    cache, lap = built
    d = entry(cache)
    (d / LIB_NAME).write_bytes(b"damaged")
    rc, out, err = solve(cache, "--fallback", cc="/nonexistent/cc")
    assert rc == 0, err
    assert "rebuilding" in err and "using the uncompiled solver" in err
    assert abs(json.loads(out)["lap_time_s"] - lap) < 1e-9
    rc, _, err = solve(cache, cc="/nonexistent/cc")
    assert rc == 1 and "not found" in err
