"""The grid step ds is checked once, in the library, for every entry point that builds a lap NLP:
a finite number in (0, L/50] m (at least 50 nodes) whose grid fits the memory estimate, else one
ValueError line with the allowed range (before anything is built or written)."""
from __future__ import annotations

import math

import pytest

from winglap.ocp.export_c.command import export_c
from winglap.ocp.nlp.transcription import BYTES_PER_NODE, MAX_GRID_BYTES, MIN_NODES, grid_nodes
from winglap.ocp.solver.compiled import compiled_ocp
from winglap.ocp.solver.lap import LapOCP

BAD = [(-1.0, "ds = -1 m"), (0.0, "ds = 0 m"), (math.nan, "ds = nan m"), (math.inf, "ds = inf m"),
       (1000.0, "ds = 1000 m"), ("two", "ds = 'two'")]


def test_grid_nodes_counts_and_bounds():
    assert grid_nodes(3100.0, 2.0) == 1550
    assert grid_nodes(3100.0, 3100.0 / MIN_NODES) == MIN_NODES  # the coarsest grid allowed
    with pytest.raises(ValueError, match=r"in \(0, 62\] m for loop \(at least 50 nodes\)"):
        grid_nodes(3100.0, 62.01, "loop")
    # the finest grid allowed by the memory estimate, and just below it
    ds_min = 3100.0 * BYTES_PER_NODE / MAX_GRID_BYTES
    assert grid_nodes(3100.0, 1.001 * ds_min) * BYTES_PER_NODE <= MAX_GRID_BYTES
    with pytest.raises(ValueError, match=r"GB \(estimate\).*ds must be in \[0\.0581, 62\] m"):
        grid_nodes(3100.0, 0.99 * ds_min)


@pytest.mark.parametrize("ds, says", BAD, ids=[str(d) for d, _ in BAD])
def test_lap_ocp_refuses_a_bad_grid_step(s3100, ds, says):
    with pytest.raises(ValueError) as ei:
        LapOCP(s3100, ds)
    msg = str(ei.value)
    assert "\n" not in msg and says in msg
    assert "must be a finite number in (0, 62] m for synthetic-3100 (at least 50 nodes)" in msg


def test_a_grid_beyond_the_memory_estimate_is_refused_before_it_is_built(s3100):
    with pytest.raises(ValueError, match=r"ds = 1e-09 m: 3100000000000 nodes on synthetic-3100 would need "
                                         r"about .* GB \(estimate\)"):
        LapOCP(s3100, 1e-9)


def test_compiled_and_export_refuse_before_building_or_writing(s3100, tmp_path):
    with pytest.raises(ValueError, match="grid step ds = 0 m"):
        compiled_ocp(s3100, ds=0.0, cache_dir=tmp_path / "cache", fallback=True)
    assert not (tmp_path / "cache").exists()
    out = tmp_path / "c"
    with pytest.raises(ValueError, match="grid step ds = -1 m"):
        export_c(out, track=s3100, ds=-1.0)
    assert not out.exists()
    # without the NLP the grid step is not used
    assert "makefile" in export_c(out, track=s3100, ds=-1.0, nlp=False)
