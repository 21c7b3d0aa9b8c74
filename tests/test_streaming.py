"""Runs that stream their trials (sim.keep_spectra) and the per-trial table (torchladar.per_trial):
the same results as a run that keeps every spectrum, chunk by chunk, and a table that agrees
with results.json."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pandas as pd
import pytest
import torch

from torchladar.estimation import output_snr
from torchladar.moments import RunningMoments
from torchladar.readout import SpectraNotKept
from torchladar.simulator import Simulator

IQ = ["receiver.detector=iq", "scene.input_power_dbm=-82"]


def _figures(results: dict) -> dict:
    keys = ("output_snr", "signal_power", "noise_power", "detection_probability", "range_rmse_m", "range_bias_m",
            "range_std_m")
    return {k: results[k] for k in keys}


@pytest.mark.parametrize("level, extra", [("beat", []), ("passband", ["system.chirp_direction=up_down"]),
                                          ("beat", ["system.chirp_direction=up_down", "impairments.target_velocity_m_s=0.002"]),
                                          ("baseband", ["receiver.detector=envelope", "scene.input_power_dbm=-70"])])
def test_a_streamed_run_in_chunks_gives_the_kept_runs_results(short_cfg, tmp_path, level, extra):
    base = [*IQ, f"sim.fidelity={level}", "sim.trials=12", "sim.pulses=2", *extra]
    kept = Simulator.from_config(short_cfg(*base, "sim.keep_spectra=true")).run(progress=False)
    one = Simulator.from_config(short_cfg(*base, "sim.keep_spectra=true"))
    # a budget for about 3 trials per chunk: the read-out is merged over 4 or more chunks
    gb = (3 * one.level.bytes_per_trial(2) + one.resources.end_bytes) / 2**30
    sim = Simulator.from_config(short_cfg(*base, "sim.keep_spectra=false", f"sim.max_memory_gb={gb}"))
    assert sim.chunk_trials() < 12 and not sim.keep_spectra
    table = tmp_path / "per_trial.parquet"
    streamed = sim.run(progress=False, per_trial_file=table)
    for key, value in _figures(kept.results).items():
        assert streamed.results[key] == pytest.approx(value, rel=1e-12, abs=1e-15), key
    assert streamed.results["per_trial_file"] == str(table)
    with pytest.raises(SpectraNotKept, match="sim.keep_spectra"):
        streamed.spectrum  # noqa: B018 - the property raises
    torch.testing.assert_close(streamed.mean_power, kept.mean_power, rtol=1e-12, atol=0)

    df = pd.read_parquet(table)
    chirps = ["up", "down"] if "system.chirp_direction=up_down" in extra else ["up"]
    assert len(df) == 12 * len(chirps) and sorted(df.chirp.unique()) == sorted(chirps)
    first = df[df.chirp == chirps[0]].sort_values("trial")
    assert list(first.trial) == list(range(12))
    assert first.detected.mean() == kept.results["detection_probability"]
    assert first.signal_power_a2.mean() == pytest.approx(kept.results["signal_power"], rel=1e-12)
    assert first.noise_power_a2.mean() == pytest.approx(kept.results["noise_power"], rel=1e-12)
    combined = df.groupby("trial").range_estimate_m.mean().to_numpy()
    torch.testing.assert_close(torch.tensor(combined), kept.range_estimates_m, rtol=0, atol=1e-9)


def test_the_table_matches_the_kept_spectra_row_by_row(short_cfg, tmp_path):
    out = Simulator.from_config(short_cfg(*IQ, "sim.fidelity=beat", "sim.trials=20", "sim.pulses=1")).run(
        progress=False, per_trial_file=tmp_path / "t.parquet")
    df = pd.read_parquet(tmp_path / "t.parquet")
    power = out.spectrum.abs().double() ** 2
    torch.testing.assert_close(torch.tensor(df.peak_power_a2.to_numpy()), power.max(-1).values, rtol=1e-6, atol=0)
    torch.testing.assert_close(torch.tensor(df.range_estimate_m.to_numpy()), out.range_estimates_m, rtol=0, atol=0)
    assert (df.true_range_m == out.true_range_m[0].item()).all()
    assert output_snr(out.spectrum, 0)["noise_power"] > 0  # the helper still reads a kept spectrum


def test_null_keeps_spectra_that_fit_and_streams_the_rest(short_cfg):
    small = Simulator.from_config(short_cfg(*IQ, "sim.fidelity=beat", "sim.trials=64"))
    assert small.keep_spectra and small.resources.kept
    held = small.resources.held_bytes
    # a budget in which the spectra would take more than half: streamed, and the plan says so
    gb = 1.5 * held / 2**30
    tight = Simulator.from_config(short_cfg(*IQ, "sim.fidelity=beat", "sim.trials=64", f"sim.max_memory_gb={gb}"))
    assert not tight.keep_spectra and "trials streamed" in tight.plan_text()
    assert tight.resources.held_bytes < held


def test_running_moments_merge_chunks_like_one_pass():
    torch.manual_seed(0)
    x = 1e12 + torch.randn(10_001, dtype=torch.float64)  # a spread 1e-12 of the mean: no cancellation
    m = RunningMoments()
    for part in torch.split(x, [1, 2, 997, 5000, 4001]):
        m.add(part)
    assert m.count == x.numel()
    assert m.mean == pytest.approx(float(x.mean()), rel=1e-15)
    assert m.std() == pytest.approx(float((x - 1e12).std()), rel=1e-9)  # the shifted values are exact
    one = RunningMoments()
    one.add(torch.tensor([3.0]))
    assert one.mean == 3.0 and math.isnan(one.std())


def test_the_app_writes_the_table_and_names_it(tmp_path):
    out = subprocess.run([sys.executable, "-m", "torchladar", "sim.fidelity=beat", "receiver.detector=iq",
                          "sim.trials=16", "sim.pulses=2", "sim.plots=false", f"hydra.run.dir={tmp_path}"],
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    sim = json.loads((tmp_path / "results.json").read_text())["simulation"]
    assert sim["per_trial_file"] == str(tmp_path / "per_trial.parquet")
    df = pd.read_parquet(sim["per_trial_file"])
    assert len(df) == 16 and df.detected.mean() == sim["detection_probability"]
    lo, hi = sim["detection_probability_ci95"]
    assert 0 <= lo <= sim["detection_probability"] <= hi <= 1
    assert not list(tmp_path.glob(".per_trial*.tmp"))


def test_an_interrupted_table_is_not_left_behind(short_cfg, tmp_path, monkeypatch):
    sim = Simulator.from_config(short_cfg(*IQ, "sim.fidelity=beat", "sim.trials=4"))

    def fail(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(sim, "_trial_chunk", fail)
    with pytest.raises(KeyboardInterrupt):
        sim.run(progress=False, per_trial_file=tmp_path / "per_trial.parquet")
    assert list(tmp_path.iterdir()) == []
