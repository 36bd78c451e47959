"""The minimum-curvature line kept on disk: the same numbers from the cache, without the QPs."""
import numpy as np
import pytest

from winglap.ocp.solver import guess
from winglap.ocp.solver.lap import IpoptSettings, LapOCP


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("WINGLAP_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(guess, "_store_failed", [])
    return tmp_path / "lines"


def _bounds(ocp):
    X_lo, _, _ = ocp.tr.unpack(ocp.tr.lbx)
    X_hi, _, _ = ocp.tr.unpack(ocp.tr.ubx)
    return ocp.tr.kappa, ocp.tr.h, X_lo[0], X_hi[0]


def test_a_cached_line_is_the_solved_one_without_solving(s3100, cache, monkeypatch):
    ocp = LapOCP(s3100, ds=8.0)
    n = guess.minimum_curvature_offset(*_bounds(ocp))
    assert len(list(cache.glob("*.npy"))) == 1

    def no_qp(*args):
        raise AssertionError("the QP was solved again")

    monkeypatch.setattr(guess, "_box_qp", no_qp)
    np.testing.assert_array_equal(guess.minimum_curvature_offset(*_bounds(ocp)), n)
    kappa, h, lo, hi = _bounds(ocp)
    with pytest.raises(AssertionError, match="solved again"):  # other bounds: another line
        guess.minimum_curvature_offset(kappa, h, lo + 0.1, hi)


def test_a_damaged_entry_is_solved_again(s3100, cache):
    ocp = LapOCP(s3100, ds=8.0)
    n = guess.minimum_curvature_offset(*_bounds(ocp))
    (entry,) = cache.glob("*.npy")
    entry.write_bytes(b"not an array")
    np.testing.assert_array_equal(guess.minimum_curvature_offset(*_bounds(ocp)), n)
    np.testing.assert_array_equal(np.load(entry), n)  # and stored again


def test_an_unwritable_cache_is_said_once_and_the_solve_goes_on(s3100, tmp_path, monkeypatch, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    monkeypatch.setenv("WINGLAP_CACHE_DIR", str(blocker))  # lines/ cannot be made below a file
    monkeypatch.setattr(guess, "_store_failed", [])
    ocp = LapOCP(s3100, ds=8.0, ipopt=IpoptSettings(race=False))
    r = ocp.solve()
    LapOCP(s3100, ds=10.0, ipopt=IpoptSettings(race=False)).solve()
    err = capsys.readouterr().err
    assert err.count("the minimum-curvature line is not cached") == 1
    assert r.status == "Solve_Succeeded"


def test_a_solve_from_the_cached_line_is_the_same(s3100, cache):
    a = LapOCP(s3100, ds=8.0, ipopt=IpoptSettings(race=False)).solve()
    b = LapOCP(s3100, ds=8.0, ipopt=IpoptSettings(race=False)).solve()  # a new transcription: from disk
    assert (a.lap_time, a.iterations) == (b.lap_time, b.iterations)
