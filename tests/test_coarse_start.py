"""The coarse start of a cold solve (IpoptSettings.coarse_start): a cold solve on a coarser grid
of the cell-averaged track, carried onto the fine grid and solved warm from there."""
from __future__ import annotations

import numpy as np
import pytest

from winglap.ocp.solver.lap import IpoptSettings, LapOCP
from winglap.ocp.solver.transfer import CellAveragedTrack
from winglap.tracks import load_track


def test_the_cell_average_keeps_a_linear_curvature_and_spreads_a_spike():
    track = load_track("synthetic-3100")
    h = 24.0
    avg = CellAveragedTrack(track, h)
    assert avg.name == track.name and avg.length == track.length  # the rest is the track's
    s = np.linspace(0.0, track.length, 400, endpoint=False)
    k, ka = track.kappa_at(s), avg.kappa_at(s)
    # the mean over the cell equals the trapezoid rule of the curvature's samples across it
    off = np.linspace(-h / 2, h / 2, 2001)
    ref = np.trapezoid(track.kappa_at(np.mod(s[:, None] + off[None, :], track.length)), off, axis=1) / h
    np.testing.assert_allclose(ka, ref, atol=2e-3 * np.max(np.abs(k)))
    # the heading change over the lap is kept (a turning number of one): sum kappa ds = 2 pi
    grid = np.arange(0.0, track.length, 0.5)
    assert np.sum(avg.kappa_at(grid)) * 0.5 == pytest.approx(np.sum(track.kappa_at(grid)) * 0.5, rel=1e-6)
    assert np.max(np.abs(ka)) <= np.max(np.abs(k)) + 1e-12


@pytest.fixture(scope="module")
def plain_and_coarse():
    track = load_track("synthetic-3100")
    plain = LapOCP(track, 8.0, ipopt=IpoptSettings(race=False)).solve()
    ocp = LapOCP(track, 8.0, ipopt=IpoptSettings(race=False, coarse_start=3.0))
    return plain, ocp, ocp.solve()


def test_the_coarse_start_reaches_the_plain_cold_starts_lap(plain_and_coarse):
    plain, ocp, res = plain_and_coarse
    assert res.status == "Solve_Succeeded"
    assert res.lap_time == pytest.approx(plain.lap_time, abs=1e-4)
    np.testing.assert_allclose(res.dT_dtheta, plain.dT_dtheta, rtol=1e-3, atol=1e-6)


def test_the_coarse_start_records_both_grids_and_counts_the_fine_one(plain_and_coarse):
    _, ocp, res = plain_and_coarse
    coarse, fine = res.attempts
    assert coarse["coarse_step"] == pytest.approx(24.0, rel=0.01) and coarse["coarse_nodes"] == ocp.coarse_ocp().tr.N
    assert coarse["status"] == "Solve_Succeeded" and coarse["iterations"] > 0
    assert fine["start"] == "coarse solution" and fine["iterations"] == res.iterations
    assert ocp.coarse_ocp() is ocp.coarse_ocp()  # built once


def test_no_coarse_grid_where_it_would_not_be_coarser():
    track = load_track("synthetic-3100")
    assert LapOCP(track, 8.0, ipopt=IpoptSettings(race=False, coarse_start=1.0)).coarse_ocp() is None
    # the coarsest grid allowed is L/50 = 62 m: at ds 62 there is none
    assert LapOCP(track, 62.0, ipopt=IpoptSettings(race=False, coarse_start=3.0)).coarse_ocp() is None
