"""Memory-bounded runs: pulse chunks within a trial, the random blocks that make them
reproducible, the clear errors of a budget too small, and the heap given back between chunks."""

from __future__ import annotations

import pytest
import torch

from torchladar.config import ConfigError
from torchladar.chunking import chunk_shape
from torchladar.memory import resident_memory_mb
from torchladar.rng import PULSE_BLOCK, randn_per_pulse, randn_per_trial, trial_seed, trial_seeds
from torchladar.simulator import Simulator


def test_pulse_blocks_draw_the_same_numbers_however_the_pulses_are_split():
    total = 2 * PULSE_BLOCK + 9
    whole = randn_per_pulse(range(2, 5), range(total), total, (3, 2), seed=7)
    for step in (1, 5, PULSE_BLOCK, PULSE_BLOCK + 3):
        parts = [randn_per_pulse(range(2, 5), range(p, min(p + step, total)), total, (3, 2), seed=7)
                 for p in range(0, total, step)]
        assert torch.equal(torch.cat(parts, dim=1), whole)
    # runs of up to one block keep the per-trial stream of randn_per_trial
    assert torch.equal(randn_per_pulse(range(3), range(10), 10, (4,), seed=1), randn_per_trial(range(3), (10, 4), 1))
    # blocks are independent streams, not copies
    assert not torch.allclose(whole[:, :PULSE_BLOCK], whole[:, PULSE_BLOCK:2 * PULSE_BLOCK])
    # strided ranges (the up- and down-chirp pulses) pick the same numbers
    assert torch.equal(randn_per_pulse(range(2, 5), range(1, total, 2), total, (3, 2), seed=7), whole[:, 1::2])
    with pytest.raises(ValueError, match="increasing range"):
        randn_per_pulse(range(1), range(0, 20), 10, (1,), seed=0)


def test_chunk_shape_whole_trials_then_pulse_chunks_then_errors():
    per_pulse, fixed = 1e6, 5e5
    size = lambda p: fixed + per_pulse * p  # noqa: E731
    gb = lambda b: b / 2**30  # noqa: E731
    assert chunk_shape(10, 4, size, gb(3 * size(4))) == (3, 4)
    assert chunk_shape(10, 1000, size, gb(size(200))) == (1, 3 * PULSE_BLOCK)  # 200 fit: a multiple of the block
    assert chunk_shape(10, 1000, size, gb(size(20))) == (1, 20)
    with pytest.raises(ConfigError, match="too small for one pulse"):
        chunk_shape(10, 1000, size, gb(size(1) - 1))
    with pytest.raises(ConfigError, match="cannot be computed apart"):
        chunk_shape(10, 1000, size, gb(size(20)), splittable_pulses=False)


def _pulse_chunked(short_cfg, level: str, *extra: str):
    """The same run with whole trials and with each trial's pulses split into chunks of 16."""
    base = ["sim.trials=2", f"sim.pulses={PULSE_BLOCK + 16}", f"sim.fidelity={level}", "receiver.detector=iq",
            *extra]
    whole = Simulator.from_config(short_cfg(*base), input_power_w=1e-10)
    # 16 pulses of one trial, beside the arrays the run keeps to its end (torchladar.resources)
    gb = (whole.level.bytes_per_trial(16) + whole.resources.held_bytes) / 2**30
    split = Simulator.from_config(short_cfg(*base, f"sim.max_memory_gb={gb}"), input_power_w=1e-10)
    assert whole.chunking() == (2, PULSE_BLOCK + 16) and split.chunking() == (1, 16)
    return whole.run(), split.run()


@pytest.mark.parametrize("level", ["passband", "baseband"])
def test_pulse_chunks_give_the_unsplit_result(short_cfg, level):
    a, b = _pulse_chunked(short_cfg, level, "sim.taps=[presum_fft]")
    # the integration is a weighted mean of chunk means: equal to float32 rounding
    torch.testing.assert_close(b.spectrum, a.spectrum, rtol=1e-5, atol=1e-6 * float(a.spectrum.abs().max()))
    torch.testing.assert_close(b.taps["presum_fft"], a.taps["presum_fft"], rtol=1e-5,
                               atol=1e-6 * float(a.taps["presum_fft"].abs().max()))
    assert b.results["output_snr_db"] == pytest.approx(a.results["output_snr_db"], abs=1e-4)


def test_pulse_chunks_with_every_per_pulse_impairment(short_cfg):
    a, b = _pulse_chunked(short_cfg, "baseband", "impairments.target=mixture", "impairments.speckle_correlation=0.7",
                          "impairments.laser_linewidth_hz=5e3", "impairments.phase_noise_grid=32",
                          "impairments.target_velocity_m_s=0.003")
    torch.testing.assert_close(b.spectrum, a.spectrum, rtol=1e-5, atol=1e-6 * float(a.spectrum.abs().max()))


def test_beat_level_folded_noise_is_never_split(short_cfg):
    sim = Simulator.from_config(short_cfg("sim.fidelity=beat", "sim.trials=2", "sim.pulses=500"), input_power_w=1e-10)
    assert not sim.level.splittable_pulses
    with pytest.raises(ValueError, match="cannot compute pulses"):
        sim.level.run_chunk(range(0, 2), (), range(0, 100))


@pytest.mark.slow
def test_resident_memory_stays_flat_over_many_chunks(cfg):
    """Twelve 8-trial passband chunks: resident memory must not climb from chunk to chunk (it
    grew chunk after chunk when the chunks' spectra were kept in a list of small tensors and
    the heap was never trimmed; docs/benchmarks.md, "Memory")."""
    if not resident_memory_mb():
        pytest.skip("needs /proc")
    cfg = cfg("sim.fidelity=passband", "sim.trials=96", "sim.pulses=10", "scene.input_power_dbm=-72")
    sim = Simulator.from_config(cfg)
    assert sim.chunk_trials() == 8
    seen = []
    run = sim.level.run_chunk

    def spy(*args, **kwargs):
        seen.append(resident_memory_mb()["VmRSS"])
        return run(*args, **kwargs)

    sim.level.run_chunk = spy
    sim.run(progress=False)
    assert len(seen) == 12
    assert max(seen[6:]) - max(seen[1:4]) < 60.0, seen


def test_vectorised_trial_seeds_equal_numpy_seed_sequence():
    import numpy as np

    keys = np.random.default_rng(3).integers(0, 2**32, 30).tolist() + list(range(10))
    for seed in (0, 5, 2**31 + 1, 2**45 + 7, 2**70 + 3):
        for stream, block in ((0, 0), (1, 0), (4, 3), (2, 2**33)):
            assert trial_seeds(seed, keys, stream, block) == [trial_seed(seed, t, stream, block) for t in keys]


@pytest.mark.parametrize("shape", [(1,), (7,), (858,), (3, 5)])
def test_each_trial_draws_torch_randn_from_its_own_seed(shape):
    """The per-trial stream is torch.randn from a generator seeded with trial_seed (float32), whatever
    randn_per_trial does to draw it faster: results depend on this definition only."""
    trials = [0, 3, 11, 2**20]
    got = randn_per_trial(trials, shape, seed=42, stream=2, dtype=torch.float64)
    for row, t in zip(got, trials):
        gen = torch.Generator().manual_seed(trial_seed(42, t, 2))
        assert torch.equal(row, torch.randn(shape, generator=gen, dtype=torch.float32).double())
