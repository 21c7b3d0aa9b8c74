"""Every level that says it is exact for a random scene agrees with passband: the slow, smaller
version of ``python -m benchmarks.ladder_grid`` (the auto grid's 200 scenes, docs/ladder_grid.md)
and of its ``--variants`` (docs/ladder_variants.md)."""

from __future__ import annotations

import random

import pytest

from benchmarks.auto_grid import draw_scene
from benchmarks.ladder_grid import LEVELS, draw_variant_scene, scene_rows


def _short_scene(index: int) -> list[str]:
    rng = random.Random(11)
    scenes = [draw_scene(rng) for _ in range(60)]
    return [s for s in scenes if "system.pulse_length_s=4e-06" in s and int(s[-1].split("=")[1]) <= 20][index]


def _variant_scene(index: int) -> list[str]:
    rng = random.Random(5)
    return [draw_variant_scene(rng)[1] for _ in range(index + 1)][-1]


@pytest.mark.slow
@pytest.mark.parametrize("scene", [_short_scene(i) for i in range(4)] + [_variant_scene(i) for i in range(4)],
                         ids=[f"grid-{i}" for i in range(4)] + [f"variant-{i}" for i in range(4)])
def test_each_level_that_says_exact_is_within_tolerance_of_passband(scene):
    row = scene_rows(0, scene, LEVELS, reused={})
    assert "error" not in row, row["error"]
    for level, x in row["levels"].items():  # exact, or a model that does not warn: within tolerance
        if "refused" not in x and (x["exact"] or not x["warned"]):
            assert x["ok"], (level, x["output_snr_db"], row["passband"]["output_snr_db"], scene)
