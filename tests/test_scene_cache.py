"""The fast levels' per-scene values kept across runs (torchladar/levels/scene_cache.py): a run that
finds them is bitwise the run that computes them, and nothing is found for another scene."""

from __future__ import annotations

import pytest
import torch

from torchladar.levels import scene_cache
from torchladar.simulator import Simulator

NEAR = ["system=thesis_simulation", "scene.range_m=100", "scene.gate_m=0.001"]


def run(cfg):
    return Simulator.from_config(cfg).run(progress=False)


def same(a, b) -> None:
    assert torch.equal(a._spectrum, b._spectrum)
    assert a.results["output_snr_db"] == b.results["output_snr_db"]
    assert a.results["validity"] == b.results["validity"]


@pytest.mark.parametrize("overrides", [
    [],  # the thesis scene: the closed-form noise profile
    NEAR + ["scene.input_power_dbm=-72"],  # the signal x noise closed form and, for 64 pulses, the exact chain's mean
    NEAR + ["scene.input_power_dbm=-84", "sim.pilot_pulses=6"],  # a controlled pilot (seeded)
    NEAR + ["receiver.detector=iq", "scene.input_power_dbm=-60"],  # beat: the if level's exact mean
])
def test_a_run_that_finds_the_scene_kept_is_the_run_that_computes_it(cfg, overrides):
    fidelity = "beat" if "receiver.detector=iq" in overrides else "rician"
    of = lambda seed, trials: cfg(*overrides, f"sim.fidelity={fidelity}", "sim.pulses=64",  # noqa: E731
                                  f"sim.seed={seed}", f"sim.trials={trials}")
    run(of(1, 3))
    assert scene_cache.held()[0] > 0
    warm = [run(of(2, 4)), run(of(1, 3))]  # another seed and trial count (the pilot's own seed: computed), the same
    scene_cache.clear()
    cold = run(of(2, 4))
    scene_cache.clear()
    same(warm[0], cold)
    same(warm[1], run(of(1, 3)))


def test_another_scene_finds_nothing(cfg):
    base = NEAR + ["sim.fidelity=rician", "sim.trials=4", "scene.input_power_dbm=-90"]
    run(cfg(*base))
    kept = scene_cache.held()[0]
    other = run(cfg(*base, "system.lo_power_w=2e-3"))
    assert scene_cache.held()[0] > kept
    scene_cache.clear()
    assert other.results["output_snr_db"] == run(cfg(*base, "system.lo_power_w=2e-3")).results["output_snr_db"]
    # the scene's tensors are part of the key: a range given to from_config is another scene
    c = cfg(*base)
    a = Simulator.from_config(c, range_m=torch.tensor(100.0005, dtype=torch.float64)).run(progress=False)
    scene_cache.clear()
    b = Simulator.from_config(c, range_m=torch.tensor(100.0005, dtype=torch.float64)).run(progress=False)
    same(a, b)
    assert not torch.equal(a._spectrum, run(c)._spectrum)


def test_the_cache_holds_at_most_its_bytes(cfg, monkeypatch):
    monkeypatch.setattr(scene_cache, "MAX_BYTES", 900_000)  # one scene's values (about 0.8 MB), not two
    base = NEAR + ["sim.fidelity=rician", "sim.trials=2"]
    for power in (-95, -92, -89):
        run(cfg(*base, f"scene.input_power_dbm={power}"))
        assert scene_cache.held()[1] <= 900_000
    assert scene_cache.held()[0] > 0


def test_a_per_trial_scene_keeps_nothing(cfg):
    c = cfg(*NEAR, "sim.fidelity=beat", "receiver.detector=iq", "sim.trials=2")
    Simulator.from_config(c, range_m=torch.tensor([100.0, 100.0004], dtype=torch.float64)).run(progress=False)
    assert scene_cache.held() == (0, 0)


@pytest.mark.parametrize("overrides", [
    ["receiver.detector=iq", "sim.fidelity=beat", "sim.thermal_noise=false", "sim.shot_noise=false"],
    ["receiver.detector=iq", "sim.fidelity=beat", "sim.dtype=float64"],
    ["sim.fidelity=rician", "sim.dtype=float64", "scene.input_power_dbm=-84"],
])
def test_a_runs_outputs_do_not_share_memory_with_what_is_kept(cfg, overrides):
    """A user who changes a run's spectrum or taps in place must not change the next run's scene."""
    out = run(cfg(*NEAR, *overrides, "sim.trials=2", "sim.taps=[presum_fft]"))
    values = [part for value in scene_cache._entries.values()
              for part in (value if isinstance(value, tuple) else (value,))]
    kept = {v.untyped_storage().data_ptr() for v in values if isinstance(v, torch.Tensor)}
    assert kept
    outputs = [out._spectrum, *out.taps.values()]
    assert not any(t.untyped_storage().data_ptr() in kept for t in outputs)
