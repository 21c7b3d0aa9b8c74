"""Detection without the truth (torchladar.cfar): false alarms at the design rate, the OS-CFAR
factor, detection lists that find the target where the estimator does, and the detections file."""

from __future__ import annotations

import json
import subprocess
import sys

import pandas as pd
import pytest
import torch
from scipy import stats

from torchladar.cfar import os_alpha, os_cfar
from torchladar.config import ConfigError
from torchladar.detection import ca_cfar
from torchladar.simulator import Simulator

NOISE_ONLY = ["receiver.detector=iq", "sim.fidelity=beat", "sim.pulses=1", "scene.input_power_dbm=-200"]


def _within_binomial(count: int, cells: int, pfa: float) -> bool:
    lo, hi = stats.binom.interval(0.99, cells, pfa)
    return lo <= count <= hi


@pytest.mark.parametrize("method", ["ca", "os"])
def test_the_false_alarm_rate_is_the_design_pfa(cfg, method):
    """Noise only, 2000 trials of the range window (about 8.5e5 noise cells): the exceedances
    per cell are within the 99 % binomial interval of the design Pfa."""
    pfa = 1e-3
    out = Simulator.from_config(cfg(*NOISE_ONLY, "sim.trials=2000", f"receiver.cfar.method={method}",
                                    f"receiver.cfar.pfa={pfa}")).run(progress=False)
    r = out.results
    cells, count = r["cfar_noise_cells"], r["cfar_false_alarms"]  # the cells more than 8 bins from the true beat
    assert cells >= 1e5 and count / cells == r["cfar_false_alarm_rate"]
    assert _within_binomial(count, cells, pfa), (method, r["cfar_false_alarm_rate"])
    lo, hi = r["cfar_false_alarm_rate_ci95"]
    assert lo < r["cfar_false_alarm_rate"] < hi
    assert r["cfar_detection_probability"] < 0.05  # no target to find


@pytest.mark.parametrize("rank", [8, 24, 32])
def test_the_os_factor_gives_the_pfa_for_exponential_noise(rank):
    """alpha of Rohling's product formula against independent exponential cells (3e5 tests), and
    the edge cells, which train on the side the edge leaves, at the same rate as the others."""
    g = torch.Generator().manual_seed(rank)
    M, pfa = 32, 1e-2
    x = torch.empty(300_000, M + 1, dtype=torch.float64).exponential_(generator=g)
    noise = x[:, 1:].kthvalue(rank, dim=-1).values
    assert _within_binomial(int((x[:, 0] > os_alpha(pfa, M, rank) * noise).sum()), 300_000, pfa)
    p = torch.empty(3000, 120, dtype=torch.float64).exponential_(generator=g)
    hit, _ = os_cfar(p, pfa, 16, 2, rank)
    edges = torch.cat([hit[:, :18], hit[:, -18:]], dim=1)
    assert _within_binomial(int(edges.sum()), edges.numel(), pfa)
    assert _within_binomial(int(hit.sum()), hit.numel(), pfa)
    ca, _ = ca_cfar(p, pfa, 16, 2)
    assert _within_binomial(int(ca.sum()), ca.numel(), pfa)


@pytest.mark.parametrize("method", ["ca", "os"])
def test_a_strong_target_is_listed_where_the_estimator_puts_it(cfg, tmp_path, method):
    base = ["receiver.detector=iq", "sim.fidelity=beat", "sim.trials=64", "sim.pulses=2", "scene.input_power_dbm=-84",
            f"receiver.cfar.method={method}"]
    out = Simulator.from_config(cfg(*base)).run(progress=False, detections_file=tmp_path / "d.parquet")
    assert out.results["cfar_detection_probability"] == 1.0
    assert out.results["detections_file"] == str(tmp_path / "d.parquet")
    df = pd.read_parquet(tmp_path / "d.parquet")
    hits = df[df.target == 0].sort_values("trial")
    assert list(hits.trial) == list(range(64))  # one matched detection per trial
    torch.testing.assert_close(torch.tensor(hits.range_m.to_numpy()), out.range_estimates_m, rtol=0, atol=1e-9)
    power_db = 10 * torch.log10(out.spectrum.abs().double().square().max(-1).values)
    torch.testing.assert_close(torch.tensor(hits.power_db.to_numpy()), power_db, rtol=0, atol=1e-4)
    assert (hits.snr_db > 10).all()
    assert set(df.chirp) == {"up"}


def test_cfar_needs_a_window_that_holds_its_cells_and_a_simulated_level(cfg):
    with pytest.raises(ConfigError, match="receiver.cfar.train"):
        Simulator.from_config(cfg("receiver.detector=iq", "sim.fidelity=beat", "receiver.cfar.method=ca",
                                  "receiver.cfar.train=400"))
    with pytest.raises(ConfigError, match="receiver.cfar.method = 'os' needs a simulated level"):
        Simulator.from_config(cfg("sim.fidelity=budget", "receiver.cfar.method=os"))
    with pytest.raises(ConfigError, match="receiver.cfar.rank"):
        Simulator.from_config(cfg("receiver.cfar.method=os", "receiver.cfar.rank=40"))


def test_the_app_writes_the_detections_and_names_them(tmp_path):
    out = subprocess.run([sys.executable, "-m", "torchladar", "receiver.detector=iq", "sim.fidelity=beat",
                          "sim.trials=8", "sim.pulses=2", "scene.input_power_dbm=-84", "receiver.cfar.method=ca",
                          "sim.plots=false", f"hydra.run.dir={tmp_path}"], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    sim = json.loads((tmp_path / "results.json").read_text())["simulation"]
    assert sim["detections_file"] == str(tmp_path / "detections.parquet")
    df = pd.read_parquet(sim["detections_file"])
    assert list(df.columns) == ["trial", "chirp", "range_m", "power_db", "snr_db", "target"]
    assert (df.target == 0).sum() == round(sim["cfar_detection_probability"] * 8)


def test_the_os_cfar_noise_level_is_the_mean_noise_power():
    """The ordered statistic over :func:`os_mean_factor` estimates the mean noise power without
    bias (the detections' SNR column): 2e5 cells of unit-mean exponential noise, its mean within 1 %
    (the estimate's standard error is about 0.2 %; without the factor it is 1.34)."""
    from types import SimpleNamespace

    from torchladar.cfar import cfar_threshold, os_mean_factor

    g = torch.Generator().manual_seed(3)
    power = torch.empty(2000, 100, dtype=torch.float64).exponential_(generator=g)
    cfg = SimpleNamespace(method="os", train=16, guard=2, rank=None, pfa=1e-4)
    _, noise = cfar_threshold(power, cfg)
    assert float(noise.mean()) == pytest.approx(1.0, abs=0.01)
    assert os_mean_factor(32, 24) == pytest.approx(sum(1 / i for i in range(9, 33)))
