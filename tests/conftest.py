"""Fixtures shared by the test files: the bundled 3.1-km track, its coarse lap, the reference circuits."""

from __future__ import annotations

from pathlib import Path

import pytest

from winglap.ocp.solver.lap import IpoptSettings, LapOCP
from winglap.ocp.solver.results import LapResult
from winglap.tracks import Track, load_track

SHARED_TRACKS = Path(__file__).resolve().parents[2] / "shared" / "tracks"


@pytest.fixture(scope="session")
def s3100() -> Track:
    """The bundled synthetic-3100 circuit (a frozen Track: safe to share across the session)."""
    return load_track("synthetic-3100")


@pytest.fixture(scope="module")
def coarse(s3100) -> tuple[LapOCP, LapResult]:
    """synthetic-3100 at ds = 4 m, tol 1e-10, solved at the baseline: the OCP and its result.

    One per test module: tests re-solve this OCP (warm and cold), so its last solution is
    not shared between modules.
    """
    ocp = LapOCP(s3100, ds=4.0, ipopt=IpoptSettings(tol=1e-10))
    return ocp, ocp.solve()


@pytest.fixture(scope="session")
def shared_tracks() -> Path:
    """The folder of reference circuit CSVs beside the checkout (``../shared/tracks``); skips if absent."""
    if not SHARED_TRACKS.is_dir():
        pytest.skip("../shared/tracks not present")
    return SHARED_TRACKS
