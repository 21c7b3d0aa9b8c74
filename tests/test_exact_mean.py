"""The range window's mean from the exact chain (torchladar/levels/exact_mean.py): strong returns."""

from __future__ import annotations

import pytest
import torch

from torchladar.levels.base import SampledLevel
from torchladar.levels.exact_mean import exact_mean_on, model_error_over_noise_db, steady_scene
from torchladar.simulator import Simulator

#: strong returns on the short system (4 us), where the models' deterministic error is above the
#: noise floor: the output SNR saturates on the far bins' deterministic floor
STRONG = [
    ["receiver.detector=iq", "scene.input_power_dbm=10", "system.lo_power_w=4e-4"],  # P_in >> P_LO
    ["receiver.detector=iq", "scene.input_power_dbm=-30", "system.filter_shape=butterworth", "system.rf_amplifier=true"],
    ["receiver.detector=envelope", "scene.input_power_dbm=5", "system.lo_power_w=3e-3", "system.filter_shape=butterworth"],
    ["receiver.detector=envelope", "scene.input_power_dbm=-25", "system.rf_amplifier=true", "sim.pulses=3"],
]


@pytest.mark.parametrize("overrides", STRONG)
def test_strong_returns_match_passband_with_the_exact_mean(short_cfg, overrides):
    """Output SNR within 0.05 dB (the deterministic floor dominates) and range RMSE within 10 % of
    passband's (the issue's target; bias and spread are both sub-millimetre); without the exact
    mean the models miss by more."""
    ref = Simulator.from_config(short_cfg(*overrides, "sim.trials=64", "sim.seed=1")).run().results
    level = "beat" if "receiver.detector=iq" in overrides else "rician"
    fast = Simulator.from_config(short_cfg(*overrides, f"sim.fidelity={level}", "sim.trials=512", "sim.seed=2"))
    assert fast.setup.exact_mean
    out = fast.run().results
    assert out["output_snr_db"] == pytest.approx(ref["output_snr_db"], abs=0.05)
    assert out["range_rmse_m"] == pytest.approx(ref["range_rmse_m"], rel=0.1)
    assert out["detection_probability"] == ref["detection_probability"] == 1.0
    auto = Simulator.from_config(short_cfg(*overrides, "sim.fidelity=auto", "sim.trials=2"))
    assert auto.fidelity in ("budget", "beat", "rician"), auto.fidelity_reason
    model = Simulator.from_config(short_cfg(*overrides, f"sim.fidelity={level}", "sim.trials=512", "sim.seed=2",
                                            "sim.exact_mean=false")).run().results
    assert abs(model["output_snr_db"] - ref["output_snr_db"]) > 0.05 or \
        abs(model["range_rmse_m"] / ref["range_rmse_m"] - 1) > 0.1


def test_the_budget_level_takes_the_exact_mean_too(short_cfg):
    over = STRONG[0]
    ref = Simulator.from_config(short_cfg(*over, "sim.trials=4", "sim.pulses=1")).run().results
    out = Simulator.from_config(short_cfg(*over, "sim.fidelity=budget", "sim.pulses=1")).run().results
    assert out["output_snr_db"] == pytest.approx(ref["output_snr_db"], abs=0.05)
    assert out["range_bias_m"] == pytest.approx(ref["range_bias_m"], rel=0.02)


@pytest.mark.parametrize("fidelity", ["budget", "beat"])
def test_a_run_computes_the_exact_mean_once(short_cfg, monkeypatch, fidelity):
    """The exact chain runs once per run (the budget level also asks for it outside Simulator.run, with
    autograd on: it is kept all the same)."""
    calls = []
    exact = SampledLevel.exact_window_mean.__func__
    monkeypatch.setattr(SampledLevel, "exact_window_mean", classmethod(lambda cls, setup: calls.append(cls) or
                                                                       exact(cls, setup)))
    Simulator.from_config(short_cfg(*STRONG[0], f"sim.fidelity={fidelity}", "sim.pulses=1")).run()
    assert len(calls) == 1


def test_the_rule_switches_on_for_strong_returns_only(short_cfg):
    cfg = short_cfg("receiver.detector=iq")
    weak, strong = 1e-12, 1e-5
    assert model_error_over_noise_db(cfg, weak) < -20 < model_error_over_noise_db(cfg, strong)
    assert not exact_mean_on(cfg, weak, False) and exact_mean_on(cfg, strong, False)
    assert exact_mean_on(short_cfg("receiver.detector=iq", "sim.exact_mean=true"), weak, False)
    assert not exact_mean_on(short_cfg("receiver.detector=iq", "sim.exact_mean=false"), strong, False)
    assert not exact_mean_on(cfg, strong, True)  # a per-trial scene has no single mean
    quiet = short_cfg("receiver.detector=iq", "sim.thermal_noise=false", "sim.shot_noise=false")
    assert not exact_mean_on(quiet, strong, False)  # no noise floor: the models' own tone is kept


@pytest.mark.parametrize("overrides, why", [
    (["impairments.target=speckle"], "target model"),
    (["impairments.laser_linewidth_hz=1e4", "receiver.detector=iq"], "phase noise"),
])
def test_a_scene_that_varies_per_trial_or_pulse_has_no_single_mean(short_cfg, overrides, why):
    assert why in steady_scene(short_cfg(*overrides), False)
    assert steady_scene(short_cfg(), False) is None


def test_a_differentiated_scene_keeps_the_model(short_cfg):
    cfg = short_cfg("receiver.detector=iq", "sim.fidelity=beat", "sim.exact_mean=true", "sim.pulses=1")
    power = torch.tensor(1e-5, dtype=torch.float64, requires_grad=True)
    sim = Simulator.from_config(cfg, input_power_w=power)
    assert not sim.setup.exact_mean
