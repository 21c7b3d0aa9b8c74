"""``auto`` on random scenes against passband: the slow, smaller version of
``python -m benchmarks.auto_grid`` (which runs 200 scenes and writes docs/auto.md)."""

from __future__ import annotations

import random

import pytest

from benchmarks.auto_grid import TOLERANCE_DB, agree, draw_scene, result


@pytest.mark.slow
@pytest.mark.parametrize("index", range(8))
def test_auto_is_within_tolerance_of_passband_on_random_scenes(index):
    rng = random.Random(7)
    scenes = [draw_scene(rng) for _ in range(60)]
    short = [s for s in scenes if "system.pulse_length_s=4e-06" in s and int(s[-1].split("=")[1]) <= 20]
    overrides = short[index]
    auto, _, level = result(overrides, "auto", 64, seed=10 + index)
    ref, _, _ = result(overrides, "passband", 32, seed=1000 + index)
    ok, error = agree(ref, auto, TOLERANCE_DB)
    assert ok, (level, auto["fidelity_reason"], ref["output_snr_db"], auto["output_snr_db"])
