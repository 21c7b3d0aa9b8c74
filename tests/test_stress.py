"""The numerical stress grid (tools/stress.py): a fast subset here, the full grid marked slow."""

from __future__ import annotations

import pytest

from tools.stress import latin_hypercube, run_combo, scaled_system


def test_latin_hypercube_covers_every_range_once_per_stratum():
    rows = latin_hypercube(50, seed=3)
    powers = sorted(r["input_power_dbm"] for r in rows)
    strata = [int((p + 160) / 200 * 50) for p in powers]
    assert strata == list(range(50))
    assert {r["detector"] for r in rows} == {"envelope", "iq"}


def test_scaled_system_is_a_valid_configuration_across_bandwidths():
    from torchladar.app import compose
    from torchladar.validation import validate

    for bandwidth, length in [(1e6, 1e-3), (260e6, 40e-6), (2e9, 1e-6)]:
        over, info = scaled_system(bandwidth, length)
        cfg = compose(over + ["sim.fidelity=beat", "scene.range_m=1e5",
                              f"scene.gate_m={1e5 - 3e8 * info['lpf2_hz'] / 4 / info['chirp_rate_hz_s']}"])
        validate(cfg)  # raises ConfigError if the scaled chain is inconsistent
        assert cfg.system.chirp_bandwidth_hz == bandwidth
        assert cfg.system.lpf2_hz * cfg.system.pulse_length_s >= 16  # a range window of >= 16 bins
        assert cfg.system.lpf2_hz < cfg.system.chirp_start_hz < cfg.system.lpf1_hz


@pytest.mark.parametrize("index", range(6))
def test_fast_subset_of_the_grid(index):
    params = latin_hypercube(6, seed=11)[index]
    result = run_combo(index, params, trials=4)
    assert result.finite
    assert not result.failures, result.failures


@pytest.mark.slow
@pytest.mark.stress
def test_full_grid_has_no_failures():
    """~30 min on 2 cores: not in CI; `python -m tools.stress` writes the same as a report."""
    from tools.stress import run_grid

    results = run_grid(500, seed=0, trials=4, progress=False)
    assert len(results) == 500
    failed = [(r.index, r.failures) for r in results if r.failures]
    assert not failed, failed[:10]
