"""Lap plots: every PNG is written, is a real PNG of the expected pixel size and not blank."""
import copy

import matplotlib.image as mpimg
import numpy as np
import pytest

from winglap.aero import REAR_WING
from winglap.studies.lap_plots import gradient_per_range, plot_all, plot_speed
from winglap.ocp.solver.lap import LapOCP

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
# (width, height) [px]: figure size [in] x 120 dpi
EXPECTED_PX = {
    "track_speed": (1080, 960),
    "speed": (1200, 840),
    "gg": (1320, 720),
    "gradient": (1200, 720),
}


@pytest.fixture(scope="module")
def result(s3100):
    return LapOCP(s3100, ds=5.0).solve()  # coarse grid: a quick solve


def _check_png(path, size):
    assert path.is_file()
    assert path.read_bytes()[:8] == PNG_MAGIC
    assert path.stat().st_size > 20_000
    img = mpimg.imread(path)
    assert (img.shape[1], img.shape[0]) == size
    assert float(np.std(img[..., :3])) > 0.05  # not a blank canvas


def test_plot_all(result, s3100, tmp_path):
    out = plot_all(result, s3100, tmp_path / "plots")
    assert set(out) == set(EXPECTED_PX)
    for key, path in out.items():
        assert path.name == f"{key}.png"
        assert path.parent == tmp_path / "plots"
        _check_png(path, EXPECTED_PX[key])


def test_plot_speed_with_others(result, tmp_path):
    slower = copy.deepcopy(result)
    slower.traces["v"] = 0.97 * slower.traces["v"]
    slower.lap_time += 1.0
    path = plot_speed(result, tmp_path / "cmp.png", others={"slower": slower}, label="baseline")
    _check_png(path, EXPECTED_PX["speed"])


def test_gradient_per_range(result):
    labels, val = gradient_per_range(result)
    assert labels[0] == "chord [m]"
    assert len(labels) == len(result.design_names) == len(val)
    np.testing.assert_allclose(val, result.dT_dtheta * (REAR_WING.high - REAR_WING.low))
