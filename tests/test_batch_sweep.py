"""Sweeps inside one job: per-trial LO power, NEP and modulation index in one batch."""

from __future__ import annotations

import pytest
import torch

from torchladar.experiments.batch_sweep import grid, run
from torchladar.simulator import Simulator


@pytest.mark.parametrize("level", ["passband", "baseband", "beat", "budget"])
def test_per_trial_parameters_equal_separate_runs_without_noise(short_cfg, level):
    quiet = ["sim.thermal_noise=false", "sim.shot_noise=false", "sim.dtype=float64", f"sim.fidelity={level}",
             "receiver.detector=iq"]
    values = [(1e-4, 0.3), (1e-3, 0.9)]
    batched = Simulator.from_config(short_cfg(*quiet, "sim.trials=2", "sim.pulses=1"), input_power_w=1e-9, params={
        "lo_power_w": [v[0] for v in values], "modulation_index": [v[1] for v in values]}).run().spectrum
    for i, (lo, a) in enumerate(values):
        alone = Simulator.from_config(short_cfg(*quiet, "sim.trials=1", "sim.pulses=1", f"system.lo_power_w={lo}",
                                                f"system.modulation_index={a}"), input_power_w=1e-9).run().spectrum
        torch.testing.assert_close(batched[i:i + 1], alone, rtol=1e-9, atol=1e-9 * float(alone.abs().max()))


def test_batched_sweep_agrees_with_separate_jobs_statistically(short_cfg):
    base = ["sim.fidelity=baseband", "receiver.detector=iq", "sim.pulses=1", "scene.input_power_dbm=-75",
            "experiment=batch_sweep", "experiment.trials_per_point=96",
            "experiment.batch.lo_power_w=[1e-4,1e-3]", "experiment.batch.nep_w_rthz=[2.4e-12,2.4e-11]"]
    res = run(short_cfg(*base), None, echo=lambda *_: None)
    assert len(res["points"]) == 4 and len(grid({"a": [1, 2], "b": [3]})) == 2
    for point in res["points"]:
        alone = Simulator.from_config(short_cfg(
            "sim.fidelity=baseband", "receiver.detector=iq", "sim.pulses=1", "scene.input_power_dbm=-75",
            "sim.trials=96", f"system.lo_power_w={point['lo_power_w']}", f"system.nep_w_rthz={point['nep_w_rthz']}",
            "sim.seed=1")).run().results
        if alone["output_snr_db"] is not None and alone["output_snr_db"] > 3:
            # 96 trials: the SNR estimate's standard error is <= 0.25 dB above 3 dB
            assert point["output_snr_db"] == pytest.approx(alone["output_snr_db"], abs=0.8)


def test_bad_batch_values_are_rejected(short_cfg):
    from hydra.errors import ConfigCompositionException

    from torchladar.config import ConfigError
    from torchladar.validation import validate

    with pytest.raises(ConfigError, match="experiment.batch.modulation_index"):
        validate(short_cfg("experiment=batch_sweep", "experiment.batch.modulation_index=[0.5,2.0]"))
    with pytest.raises(ConfigCompositionException):
        short_cfg("experiment=batch_sweep", "experiment.batch.lo_power=[1e-3]")
