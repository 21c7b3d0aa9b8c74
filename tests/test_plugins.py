"""The receiver as Hydra builds it: user stages and estimators by ``_target_``, buffers, autograd.

The plug-in classes below are referenced by ``_target_`` as ``test_plugins.<Class>``: pytest puts
this directory on ``sys.path``, the way a user's own package is on theirs.
"""

from __future__ import annotations

import pytest
import torch
from torch import nn

from torchladar.config import ConfigError
from torchladar.estimation import ESTIMATORS
from torchladar.signal import Signal
from torchladar.simulator import Simulator
from torchladar.stages import BandFilter, Dechirp, LinearDetector

POWER = ["scene.input_power_dbm=-60", "sim.trials=3", "sim.pulses=2"]


class SameDetector(LinearDetector):
    """The default rectifier under another name: a plug-in that must change nothing."""


class SquareLawDetector(nn.Module):
    """A square-law detector ``x**2`` in place of the thesis's linear one."""

    def forward(self, sig: Signal) -> Signal:
        x = sig.samples()
        return Signal.from_samples(x * x, sig.sample_rate_hz)


class CandanByHand:
    """A user's estimator: the registered Candan estimator, called through the plug-in path."""

    def __call__(self, spectrum: torch.Tensor, dft_length: int | None):
        return ESTIMATORS["candan"](spectrum, dft_length)


class FixedBin:
    """An estimator that always answers window index 5 (a check that the plug-in is used)."""

    def __call__(self, spectrum: torch.Tensor, dft_length: int | None):
        shape = spectrum.shape[:-1]
        return torch.full(shape, 5, dtype=torch.long), torch.zeros(shape, dtype=torch.float64)


def run(cfg):
    return Simulator.from_config(cfg).run(progress=False)


@pytest.mark.parametrize("level", ["passband", "if"])
def test_a_plugged_in_stage_is_used_and_an_identical_one_changes_nothing(short_cfg, level):
    base = run(short_cfg(*POWER, f"sim.fidelity={level}"))
    same = run(short_cfg(*POWER, f"sim.fidelity={level}", "+receiver.chain.stages.detector._target_=test_plugins.SameDetector"))
    assert torch.equal(base.spectrum, same.spectrum)  # the shortcuts around a default-equivalent stage are exact
    sim = Simulator.from_config(short_cfg(*POWER, f"sim.fidelity={level}",
                                          "+receiver.chain.stages.detector._target_=test_plugins.SquareLawDetector"))
    assert isinstance(sim.receiver.back["detector"], SquareLawDetector)
    assert any("SquareLawDetector" in row["note"] for row in sim.plan())
    square = sim.run(progress=False)
    assert not torch.allclose(square.spectrum, base.spectrum)
    assert square.results["output_snr_db"] > 10  # a square-law detector still sees a -60 dBm return


def test_baseband_runs_the_same_receiver_module(short_cfg):
    sim = Simulator.from_config(short_cfg(*POWER, "sim.fidelity=baseband"))
    back = sim.receiver.back
    assert list(back) == ["detector", "lpf1", "mean_removal", "dechirp", "lpf2"]
    assert isinstance(back["lpf1"], BandFilter) and isinstance(back["dechirp"], Dechirp)
    iq = Simulator.from_config(short_cfg(*POWER, "sim.fidelity=baseband", "receiver.detector=iq"))
    assert list(iq.receiver.back) == ["dechirp", "lpf2"]


def test_a_plugged_in_estimator_is_used(short_cfg):
    base = run(short_cfg(*POWER, "sim.fidelity=beat"))
    same = run(short_cfg(*POWER, "sim.fidelity=beat", "receiver.estimator={_target_:test_plugins.CandanByHand}"))
    assert torch.equal(base.range_estimates_m, same.range_estimates_m)
    fixed = run(short_cfg(*POWER, "sim.fidelity=beat", "receiver.estimator={_target_:test_plugins.FixedBin}"))
    assert torch.allclose(fixed.range_estimates_m, fixed.range_axis_m[5].expand(3), rtol=0, atol=1e-9)


@pytest.mark.parametrize("override, message", [
    ("+receiver.chain.stages.detectr._target_=test_plugins.SameDetector",
     r"sim.fidelity = .passband., .*not a stage of this chain: its stages are .*; did you mean .detector.\?"),
    ("+receiver.chain.stages.detector._target_=test_plugins.NoSuchClass", "receiver.chain cannot be built"),
    ("receiver.estimator=nearest", "receiver.estimator"),
    ("receiver.estimator={_target_:test_plugins.NoSuchEstimator}", "receiver.estimator"),
])
def test_bad_plugins_are_configuration_errors(short_cfg, override, message):
    with pytest.raises(ConfigError, match=message):
        Simulator.from_config(short_cfg(*POWER, "sim.fidelity=passband", override))


def test_levels_without_the_stages_refuse_them_and_auto_falls_back(short_cfg):
    plug = "+receiver.chain.stages.detector._target_=test_plugins.SameDetector"
    for level in ("beat", "budget"):
        with pytest.raises(ConfigError, match="receiver.chain.stages"):
            Simulator.from_config(short_cfg(*POWER, f"sim.fidelity={level}", plug))
    sim = Simulator.from_config(short_cfg(*POWER, "sim.fidelity=auto", plug))
    assert sim.fidelity == "passband" and "custom receiver stages" in sim.fidelity_reason


@pytest.mark.parametrize("level", ["passband", "baseband", "beat"])
def test_masks_and_references_are_non_persistent_buffers(short_cfg, level):
    """Butterworth filters (a brick wall on a real signal is a slice of bins, no mask)."""
    sim = Simulator.from_config(short_cfg(*POWER, f"sim.fidelity={level}", "system.filter_shape=butterworth"))
    sim.run(progress=False)
    buffers = dict(sim.level.named_buffers())
    if level == "beat":
        assert {"lpf2", "noise_std", "tone_cache"} <= set(buffers)
    else:
        masks = [k for k in buffers if k.endswith("mask_bins")]
        assert masks and any(k.endswith("dechirp.ref") for k in buffers)
        lpf2 = sim.level.receiver.back["lpf2"].filter
        assert lpf2.mask_bins.dtype == torch.float32  # cast once to the simulation's dtype
    assert sim.level.state_dict() == {}  # derived state only: nothing to save or load


def test_gradients_need_no_cache_reset(cfg):
    """Two backward passes through one level: the deterministic part is not cached under autograd."""
    from torchladar.differentiable import build_level

    c = cfg("sim.fidelity=beat", "receiver.detector=iq", "sim.dtype=float64", "sim.thermal_noise=false",
            "sim.shot_noise=false", "scene.input_power_dbm=-80")
    r = torch.tensor([600e3], dtype=torch.float64, requires_grad=True)
    level = build_level(c, r, 1e-11)
    grads = []
    for _ in range(2):
        y, _ = level.run_chunk(range(0, 1))
        y.abs().square().sum().backward()
        grads.append(r.grad.clone())
        r.grad = None
    assert torch.isfinite(grads[0]).all() and torch.equal(grads[0], grads[1])
