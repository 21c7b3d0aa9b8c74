"""A per-trial scene at the rician level runs as its distinct scenes (torchladar/levels/per_scene.py)."""

from __future__ import annotations

import pytest
import torch

from torchladar.levels import PerSceneLevel, RicianLevel
from torchladar.levels.auto import MIN_PULSES_PER_SCENE, choose
from torchladar.levels.per_scene import runs_of
from torchladar.simulator import Simulator
from torchladar.units import dbm_to_watts

RICIAN = ["sim.fidelity=rician", "sim.pulses=2"]
#: (input power [dBm], LO power [W], NEP [W/sqrt(Hz)], modulation index) per trial: the noise-only closed form
#: (CNR <= -27 dB), the closed form with the signal x noise products, and a return strong enough for the exact
#: chain's mean; repeated, and not in blocks, so that a chunk holds several runs of one scene
TRIALS = [(-95.0, 1e-3, 2.4e-12, 1.0), (-95.0, 1e-3, 2.4e-12, 1.0), (-75.0, 1e-4, 1e-11, 0.6),
          (-50.0, 1e-3, 2.4e-12, 1.0), (-95.0, 1e-3, 2.4e-12, 1.0), (-75.0, 1e-4, 1e-11, 0.6)]
SWEPT = ("lo_power_w", "nep_w_rthz", "modulation_index")


def batch(short_cfg, *extra):
    powers = torch.tensor([float(dbm_to_watts(t[0])) for t in TRIALS], dtype=torch.float64)
    params = {k: torch.tensor([t[1 + i] for t in TRIALS], dtype=torch.float64) for i, k in enumerate(SWEPT)}
    cfg = short_cfg(*RICIAN, f"sim.trials={len(TRIALS)}", *extra)
    return Simulator.from_config(cfg, input_power_w=powers, params=params)


def alone(short_cfg, power_dbm, *values):
    return Simulator.from_config(short_cfg(*RICIAN, f"sim.trials={len(TRIALS)}", f"scene.input_power_dbm={power_dbm}",
                                           *(f"system.{k}={v}" for k, v in zip(SWEPT, values))))


def test_each_trial_is_bitwise_its_scene_run_alone(short_cfg):
    sim = batch(short_cfg)
    assert isinstance(sim.level, PerSceneLevel) and len(sim.level.scenes) == 3
    y = sim.run_chunk(range(1, 6))[0]  # a chunk that starts inside a run of one scene
    for i in range(1, 6):
        one = alone(short_cfg, *TRIALS[i]).run_chunk(range(i, i + 1))[0]
        assert torch.equal(y[i - 1], one[0]), i
    profiles = {lv.validity()["noise_profile"] for lv in sim.level.scenes}
    assert profiles == {"closed form", "closed form, signal x noise"}
    assert [lv.setup.exact_mean for lv in sim.level.scenes] == [False, False, True]


def test_a_scene_run_again_after_its_release_gives_the_same_spectra(short_cfg):
    sim = batch(short_cfg, "sim.taps=[presum_fft]")
    with torch.no_grad():  # as Simulator.run: the per-scene values are kept (Level.cached)
        first, taps = sim.run_chunk(range(0, 6), want=("presum_fft",))
        for level in sim.level.scenes:
            assert level._baseband is None and getattr(level, "envelope_spectrum_cache", None) is None
            assert level.tone_cache is not None and level.noise_cache is not None
        again, taps_again = sim.run_chunk(range(0, 6), want=("presum_fft",))
        assert all(level._baseband is None for level in sim.level.scenes)  # nothing computed again
    assert torch.equal(first, again) and torch.equal(taps["presum_fft"], taps_again["presum_fft"])
    assert taps["presum_fft"].shape[:2] == (6, 2)


def test_the_runs_validity_names_every_scenes_profile_and_mean(short_cfg):
    out = batch(short_cfg).run().results
    validity = out["validity"]
    assert validity["distinct_scenes"] == 3 and validity["exact"] is True
    assert validity["noise_profile"] == "closed form / closed form, signal x noise"
    assert validity["mean"] == "the exact chain (the if level, noise-free) in 1 of 3 scenes, the level's model in the others"
    assert out["fidelity"] == "rician"


def test_auto_takes_rician_where_the_trials_repeat_their_scenes(short_cfg):
    p = float(dbm_to_watts(-84))
    cfg = short_cfg("scene.input_power_dbm=-84", "sim.trials=8", "sim.pulses=2")  # 16 pulses
    assert choose(cfg, p, per_trial=True, scenes=1)[0] == "rician"
    level, why = choose(cfg, p, per_trial=True, scenes=2)  # 8 pulses per scene: baseband is cheaper
    assert 16 < 2 * MIN_PULSES_PER_SCENE and level == "baseband"
    assert "not rician, which is exact here but costs more (2 distinct scenes in 8 trials x 2 pulses" in why
    # a batch of two powers, each over 16 trials, and the same trials with ranges of their own
    powers = torch.tensor([p, p / 4], dtype=torch.float64).repeat_interleave(16)
    many = short_cfg("sim.fidelity=auto", "sim.trials=32", "sim.pulses=1")
    assert Simulator.from_config(many, input_power_w=powers).fidelity == "rician"
    ranges = 600e3 + torch.arange(32, dtype=torch.float64) * 0.01
    assert Simulator.from_config(many, range_m=ranges, input_power_w=powers).fidelity == "baseband"


def test_runs_of_cuts_a_chunk_at_every_change_of_scene():
    ids = torch.tensor([2, 2, 0, 1, 1, 1, 2])
    runs = runs_of(ids, range(0, 7))
    assert runs == [(range(0, 2), 2), (range(2, 3), 0), (range(3, 6), 1), (range(6, 7), 2)]
    assert runs_of(ids, range(4, 5)) == [(range(4, 5), 1)]
    assert [t for r, _ in runs for t in r] == list(range(7))


def test_a_rician_level_refuses_a_per_trial_scene_itself(short_cfg):
    sim = batch(short_cfg)
    with pytest.raises(ValueError, match="PerSceneLevel"):
        RicianLevel(sim.setup)


def test_auto_runs_a_batch_sweep_at_rician_and_records_its_scenes(short_cfg):
    from torchladar.experiments.batch_sweep import run

    res = run(short_cfg("experiment=batch_sweep", "sim.fidelity=auto", "sim.pulses=1", "scene.input_power_dbm=-80",
                        "experiment.trials_per_point=16", "experiment.batch.lo_power_w=[1e-4,1e-3]",
                        "experiment.batch.nep_w_rthz=[]"), None, echo=lambda *_: None)
    assert res["fidelity"] == "rician" and res["validity"]["distinct_scenes"] == 2
    assert [p["lo_power_w"] for p in res["points"]] == [1e-4, 1e-3]


def test_a_dataset_refuses_rician_whose_every_sample_is_a_scene_of_its_own(short_cfg):
    from torchladar.data import RangeDataset

    with pytest.raises(ValueError, match="every sample has a range of its own; use baseband"):
        RangeDataset(short_cfg("sim.fidelity=rician"))
