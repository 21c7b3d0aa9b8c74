"""The resource plan: memory and run time estimated before anything runs, and refused beyond the
limits (torchladar.resources); and a gate at zero range, which validation now accepts."""

from __future__ import annotations

import re
import subprocess
import sys

import pytest
import torch

from torchladar.config import ConfigError
from torchladar.resources import GB, WARN_RUNTIME_S, host_memory_bytes
from torchladar.simulator import Simulator


def test_the_plan_prints_the_estimated_memory_and_run_time(cfg):
    text = Simulator.from_config(cfg()).plan_text()
    assert "memory (estimate): peak" in text and "held for the run" in text and "sim.max_memory_gb = 2" in text
    assert "run time (estimate)" in text and "no limit" in text
    assert "WARNING" not in text


def test_a_run_over_an_hour_is_warned_about(cfg):
    sim = Simulator.from_config(cfg("sim.pulses=1000000"))
    assert sim.resources.runtime_s > WARN_RUNTIME_S
    assert "WARNING: this run is estimated to take" in sim.plan_text()


def test_the_held_arrays_cover_what_the_run_keeps(short_cfg):
    """The estimate of the spectra and taps held for the run is at least what a run really holds."""
    sim = Simulator.from_config(short_cfg("sim.fidelity=baseband", "sim.trials=6", "sim.pulses=3",
                                          "sim.taps=[presum_fft,mult]"))
    out = sim.run(progress=False)
    kept = out.spectrum.numel() * out.spectrum.element_size() + sum(
        t.numel() * t.element_size() for t in out.taps.values())
    assert kept <= sim.resources.held_bytes <= 4 * kept


def test_the_held_arrays_come_out_of_the_chunks_budget(cfg):
    sim = Simulator.from_config(cfg("sim.fidelity=beat", "sim.trials=100000"))
    trials, pulses = sim.chunking()
    r = sim.resources
    assert r.held_bytes > 0.1 * GB
    assert trials * sim.level.bytes_per_trial(pulses) + r.held_bytes <= 2 * GB
    assert r.peak_bytes <= 2 * GB


def test_the_budget_may_not_exceed_the_machine(cfg):
    total, _ = host_memory_bytes()
    assert 0 < total < float("inf")
    with open("/proc/meminfo") as f:
        mem_total = int(next(ln for ln in f if ln.startswith("MemTotal:")).split()[1]) * 1024
    assert total <= mem_total * 1.001
    with pytest.raises(ConfigError, match="exceeds the .* here"):
        Simulator.from_config(cfg("sim.fidelity=beat", f"sim.max_memory_gb={2 * total / GB:.6g}"))
    Simulator.from_config(cfg("sim.fidelity=beat", f"sim.max_memory_gb={0.5 * total / GB:.6g}"))


def test_max_runtime_limits_only_what_it_should(cfg):
    fast = Simulator.from_config(cfg("sim.fidelity=beat", "sim.max_runtime_s=60"))
    assert fast.resources.runtime_s < 60
    with pytest.raises(ConfigError, match=r"sim.max_runtime_s = 60 is exceeded"):
        Simulator.from_config(cfg("sim.max_runtime_s=60", "sim.trials=1000"))


@pytest.mark.parametrize("extra, message", [
    ([], "sim.per_trial_file = true needs about .* of disk for the per-trial table"),
    (["sim.keep_spectra=true"], "sim.max_memory_gb = 2 is too small .*sim.keep_spectra = null or false"),
])
def test_the_application_refuses_a_huge_run_before_computing(tmp_path, extra, message):
    """10^12 trials: streamed, they hold nothing, but their per-trial table would fill the disk;
    kept, their spectra would not fit the memory budget. Either is refused before a chunk runs."""
    out = subprocess.run([sys.executable, "-m", "torchladar", "sim.trials=1000000000000", "sim.plots=false",
                          f"hydra.run.dir={tmp_path}", *extra], capture_output=True, text=True)
    assert out.returncode == 2, out.stderr
    assert re.search("configuration error: " + message, out.stderr), out.stderr
    assert "Traceback" not in out.stderr + out.stdout
    assert not (tmp_path / "partial").exists() and not (tmp_path / "results.json").exists()
    assert not list(tmp_path.glob("*per_trial*"))


@pytest.mark.parametrize("fidelity", ["passband", "beat"])
@pytest.mark.parametrize("detector", ["envelope", "iq"])
def test_a_gate_at_zero_range_works(cfg, fidelity, detector):
    """The reference chirp at transmit time and a target 10 m away: the same range estimate as the
    same 10 m offset behind a gate at 600 km."""
    base = [f"sim.fidelity={fidelity}", f"receiver.detector={detector}", "sim.trials=4", "sim.pulses=2",
            "scene.input_power_dbm=-70"]
    near = Simulator.from_config(cfg(*base, "scene.gate_m=0", "scene.range_m=10")).run(progress=False)
    far = Simulator.from_config(cfg(*base, "scene.gate_m=599990", "scene.range_m=600000")).run(progress=False)
    assert near.results["range_rmse_m"] < 0.1 and far.results["range_rmse_m"] < 0.1
    torch.testing.assert_close(near.range_estimates_m - 10.0, far.range_estimates_m - 600000.0, atol=0.05, rtol=0)
