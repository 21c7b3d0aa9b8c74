"""Every level that says it is exact for a random scene agrees with passband: the slow, smaller
version of ``python -m benchmarks.ladder_grid`` (which runs the auto grid's 200 scenes and writes
docs/ladder_grid.md)."""

from __future__ import annotations

import random

import pytest

from benchmarks.auto_grid import draw_scene
from benchmarks.ladder_grid import LEVELS, scene_rows


@pytest.mark.slow
@pytest.mark.parametrize("index", range(4))
def test_each_level_that_says_exact_is_within_tolerance_of_passband(index):
    rng = random.Random(11)
    scenes = [draw_scene(rng) for _ in range(60)]
    short = [s for s in scenes if "system.pulse_length_s=4e-06" in s and int(s[-1].split("=")[1]) <= 20]
    row = scene_rows(index, short[index], LEVELS, reused={})
    assert "error" not in row, row["error"]
    claimed = {lv: x for lv, x in row["levels"].items() if "refused" not in x and x["exact"]}
    for level, x in claimed.items():
        assert x["ok"], (level, x["output_snr_db"], row["passband"]["output_snr_db"], short[index])
    for level, x in row["levels"].items():  # a calibrated level that does not warn is within tolerance
        if "refused" not in x and not x["exact"] and not x["warned"]:
            assert x["ok"], (level, x["output_snr_db"], row["passband"]["output_snr_db"], short[index])
