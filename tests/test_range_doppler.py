"""The range-Doppler map (torchladar.range_doppler) and experiment=range_doppler."""

from __future__ import annotations

import math

import pytest
import torch

from torchladar.simulator import Simulator

from torchladar.range_doppler import (coherence_time_s, peak, range_doppler_map, unambiguous_velocity_m_s,
                                      velocity_m_s)


@pytest.mark.parametrize("doppler_hz", [0.0, 1250.0, -3750.0, 11250.0])
def test_a_tone_rotating_from_pulse_to_pulse_lands_in_its_doppler_cell(doppler_hz):
    """N = 16 pulses, PRI 100 us (cells of 625 Hz, +-5 kHz unambiguous): the peak sits at f_D
    folded into the map, and a steady target's peak is the coherent-integration power."""
    n, pri, k = 16, 100e-6, 7
    phase = torch.exp(2j * math.pi * doppler_hz * pri * torch.arange(n, dtype=torch.float64))
    per_pulse = torch.zeros(2, n, 12, dtype=torch.complex128)
    per_pulse[:, :, k] = 3.0 * phase
    rd, axis = range_doppler_map(per_pulse, pri)
    m, kk = peak(rd)
    folded = (doppler_hz + 5000.0) % 10000.0 - 5000.0
    assert torch.all(kk == k) and torch.allclose(axis[m], torch.tensor(folded, dtype=torch.float64))
    assert float(rd[0].max()) == pytest.approx(9.0)  # |mean_p Y_p|^2 of a tone on a Doppler cell
    assert axis[1] - axis[0] == pytest.approx(1 / (n * pri))


def test_the_conventions():
    assert velocity_m_s(-1516.3, 1.319e-6) == pytest.approx(1e-3, rel=1e-3)  # f_D = -2*Rdot/lambda
    assert unambiguous_velocity_m_s(100e-6, 1.319e-6) == pytest.approx(3.2975e-3)
    assert coherence_time_s(5e3) == pytest.approx(63.66e-6, rel=1e-3) and coherence_time_s(0.0) == math.inf


def test_the_experiment_reads_the_doppler_and_names_the_aliases(tmp_path):
    from torchladar.app import compose, run

    res = run(compose(["experiment=range_doppler", "experiment.velocities_m_s=[0.001,0.005]",
                       "experiment.trials_per_point=8", "sim.plots=false"]), tmp_path, echo=lambda *_: None)["experiment"]
    slow, fast = res["rows"]
    assert not slow["aliased"] and fast["aliased"]  # 5 mm/s is beyond lambda/(4*PRI) = 3.3 mm/s
    for row in (slow, fast):
        assert row["within_one_cell"] == 1.0
        assert abs(row["doppler_estimate_hz"] - row["doppler_folded_hz"]) <= row["doppler_resolution_hz"]
    assert slow["velocity_estimate_m_s"] == pytest.approx(0.001, abs=res["velocity_resolution_m_s"])
    assert (tmp_path / "range_doppler.csv").is_file()
    # the map's CFAR finds the target in every trial and reads its (folded) velocity to a
    # fraction of the resolution, no better than the Cramer-Rao bound allows
    for row in (slow, fast):
        assert row["cfar_detection_probability"] == 1.0
        assert row["velocity_crb_m_s"] <= 1.5 * row["cfar_velocity_rmse_m_s"] < 0.2 * res["velocity_resolution_m_s"]
    assert fast["velocity_folded_m_s"] == pytest.approx(-1.319e-6 * fast["doppler_folded_hz"] / 2)


# ------------------------------------------------------------------------ the 2-D CFAR on the map

MOVING = ["receiver.detector=iq", "sim.fidelity=beat", "system=thesis_simulation", "sim.pulses=32",
          "receiver.cfar.method=ca", "receiver.cfar.doppler=true"]


def _within_binomial(count: int, cells: int, pfa: float) -> bool:
    from scipy import stats

    lo, hi = stats.binom.interval(0.99, cells, pfa)
    return lo <= count <= hi


@pytest.mark.parametrize("method, rank", [("ca", None), ("os", None), ("os", 40)])
def test_the_map_cfar_keeps_its_design_pfa_on_noise_maps(method, rank):
    """Maps of white complex Gaussian per-pulse spectra (40 maps of 16 x 300 = 1.9e5 cells,
    the range edges included): the 2-D CFAR's exceedances per cell lie in the 99 % binomial
    interval of the design Pfa."""
    import types

    from torchladar.range_doppler import rd_cfar

    c = types.SimpleNamespace(method=method, train=8, guard=2, doppler_train=3, doppler_guard=1, pfa=1e-3, rank=rank)
    g = torch.Generator().manual_seed(7)
    per_pulse = torch.randn(40, 16, 300, dtype=torch.complex128, generator=g)
    rd, _ = range_doppler_map(per_pulse, 1e-4)
    hit, _ = rd_cfar(rd, c)
    assert hit.numel() >= 1e5 and _within_binomial(int(hit.sum()), hit.numel(), c.pfa)


def test_the_training_cells():
    """CA: the rectangle (2*(1+3)+1) x (2*(2+8)+1) less the 3 x 5 guard cells, cut by the range
    edge. OS: as many cells everywhere, none of them the cell under test or a guard cell, none twice."""
    from torchladar.range_doppler import rd_noise, rd_os_cells

    _, m = rd_noise(torch.ones(1, 16, 300, dtype=torch.float64), 8, 2, 3, 1)
    assert float(m[150]) == 9 * 21 - 3 * 5 and float(m[0]) == 9 * 11 - 3 * 3
    n, K = 16, 300
    cells = rd_os_cells(n, K, 8, 2, 3, 1)
    assert cells.shape == (n, K, 3 * 16 + 6 * 21)
    for dm, k in [(5, 150), (0, 0), (15, 299), (3, 1), (8, 297)]:
        mine = cells[dm, k]
        assert len(set(mine.tolist())) == len(mine)
        rows, bins = mine // K, mine % K
        offset = (rows - dm + n // 2) % n - n // 2  # circular Doppler offset
        guard = (offset.abs() <= 1) & ((bins - k).abs() <= 2)
        assert not guard.any() and (offset.abs() <= 4).all()


@pytest.mark.parametrize("method", ["ca", "os"])
def test_the_simulated_maps_false_alarms_are_the_design_pfa(cfg, method):
    """No target (beat level, I/Q, 32 pulses): the run's 2-D CFAR false-alarm rate over
    >= 1e5 map cells is within the 99 % binomial interval of receiver.cfar.pfa."""
    pfa = 1e-3
    r = Simulator.from_config(cfg(*MOVING, "scene.input_power_dbm=-200", "sim.trials=16",
                                  f"receiver.cfar.pfa={pfa}", f"receiver.cfar.method={method}")).run(
        progress=False).results
    cells, count = r["cfar_noise_cells"], r["cfar_false_alarms"]
    assert cells >= 1e5 and _within_binomial(count, cells, pfa), r["cfar_false_alarm_rate"]


@pytest.mark.parametrize("fidelity, chirp, velocity, method", [
    ("beat", "up", 0.001, "ca"), ("beat", "up", -0.0023, "ca"), ("beat", "down", 0.0017, "ca"),
    ("beat", "up_down", 0.0007, "ca"), ("baseband", "down", 0.0017, "ca"), ("beat", "up", 0.0013, "os")])
def test_a_moving_targets_detection_has_its_velocity(cfg, tmp_path, fidelity, chirp, velocity, method):
    """A target moving at ``velocity`` (impairments.target_velocity_m_s, inside the unambiguous
    +-lambda/(4*PRI) of each direction's map): each trial's strongest detection matched to the
    target has the range rate within a tenth of the velocity resolution lambda/(2*N*PRI) (the
    estimator on the Doppler cells), and Doppler and velocity obey f_D = -2*Rdot/lambda."""
    out = Simulator.from_config(cfg(*MOVING, "scene.input_power_dbm=-90", "sim.trials=16",
                                    f"system.chirp_direction={chirp}", f"sim.fidelity={fidelity}",
                                    f"receiver.cfar.method={method}",
                                    f"impairments.target_velocity_m_s={velocity}")).run(
        progress=False, detections_file=tmp_path / "d.parquet")
    import pandas as pd

    s = out.results
    assert s["cfar_detection_probability"] == 1.0
    d = pd.read_parquet(tmp_path / "d.parquet")
    assert {"doppler_hz", "velocity_m_s"} <= set(d.columns)
    wavelength, pri = 1.319e-6, 10e-6
    step = 2 if chirp == "up_down" else 1
    n = 32 // step
    resolution = wavelength / (2 * n * step * pri)
    for _, one in d[d.target == 0].groupby(["trial", "chirp"]):
        best = one.loc[one.power_db.idxmax()]
        assert abs(best.velocity_m_s - velocity) < 0.1 * resolution, (best.velocity_m_s, velocity, resolution)
    assert d.velocity_m_s.to_numpy() == pytest.approx(-wavelength * d.doppler_hz.to_numpy() / 2)
    assert len(d[d.target == 0].groupby(["trial", "chirp"])) == 16 * (2 if chirp == "up_down" else 1)


def test_without_the_map_the_detections_have_no_velocity(cfg, tmp_path):
    Simulator.from_config(cfg(*MOVING[:-1], "scene.input_power_dbm=-95", "sim.trials=4")).run(
        progress=False, detections_file=tmp_path / "d.parquet")
    import pandas as pd

    assert list(pd.read_parquet(tmp_path / "d.parquet").columns) == ["trial", "chirp", "range_m", "power_db",
                                                                     "snr_db", "target"]


@pytest.mark.parametrize("overrides, key", [
    (["receiver.detector=envelope"], "receiver.detector"),
    (["sim.fidelity=rician", "receiver.detector=envelope"], "receiver.detector"),
    (["sim.fidelity=budget"], "sim.fidelity"),
    (["sim.pulses=8"], "sim.pulses"),
    (["receiver.cfar.oversample=2"], "receiver.cfar.oversample"),
])
def test_the_map_cfar_refuses_what_has_no_map_by_name(cfg, overrides, key):
    from torchladar.config import ConfigError

    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        Simulator.from_config(cfg(*MOVING, "scene.input_power_dbm=-95", "sim.trials=2", *overrides))


def test_auto_runs_a_level_with_per_pulse_spectra(cfg):
    from torchladar.validation import DOPPLER_CFAR_LEVELS

    sim = Simulator.from_config(cfg(*MOVING, "sim.fidelity=auto", "scene.input_power_dbm=-95", "sim.trials=2"))
    assert sim.fidelity in DOPPLER_CFAR_LEVELS and sim.doppler


def test_two_targets_at_rest_are_each_found_on_the_map(cfg, tmp_path):
    """Two targets 10 range cells apart (beat level, I/Q: their tones add; at rest, as several
    targets refuse the impairments' Doppler): the map's CFAR finds each in every trial, at
    0 m/s within a tenth of the velocity resolution."""
    import pandas as pd

    from torchladar.scene import Scene

    from torchladar.readout import axes

    c = cfg(*MOVING, "sim.trials=8")
    _, range_axis = axes(Simulator.from_config(c, input_power_w=1e-12).setup)
    first = float(c.scene.range_m)
    ranges = torch.tensor([[first, first + 10 * float(range_axis[1] - range_axis[0])]], dtype=torch.float64)
    power = torch.full((1, 2), 10 ** (-9.5 - 3), dtype=torch.float64)  # -95 dBm each
    out = Simulator(c, Scene(ranges, c.scene.gate_m, power, torch.tensor([0.0, 1.0], dtype=torch.float64))).run(
        progress=False, detections_file=tmp_path / "d.parquet")
    r = out.results
    assert r["cfar_detection_probability_per_target"] == [1.0, 1.0]
    d = pd.read_parquet(tmp_path / "d.parquet")
    resolution = 1.319e-6 / (2 * 32 * 10e-6)
    for target in (0, 1):
        mine = d[d.target == target]
        best = mine.loc[mine.groupby("trial").power_db.idxmax()]
        assert len(best) == 8 and (best.velocity_m_s.abs() < 0.1 * resolution).all()


def test_the_plan_counts_the_maps_memory(cfg):
    """The per-pulse spectra and map work arrays enter each chunk's memory: under the same
    sim.max_memory_gb a run with the map's CFAR takes fewer trials per chunk, and its chunk with
    them fits the budget."""
    from torchladar.resources import MAP_BYTES_PER_CELL, map_bytes_per_trial

    # non-coherent integration (|Y| only: the parabolic estimator): the beat level draws per pulse either way
    base = [*MOVING[:-1], "receiver.integration=noncoherent", "receiver.estimator=parabolic",
            "scene.input_power_dbm=-95", "sim.trials=4096", "sim.max_memory_gb=0.5"]
    plain = Simulator.from_config(cfg(*base, "receiver.cfar.doppler=false"))
    mapped = Simulator.from_config(cfg(*base, "receiver.cfar.doppler=true"))
    extra = map_bytes_per_trial(mapped)
    assert extra == 32 * len(mapped.setup.window_bins) * MAP_BYTES_PER_CELL
    trials, pulses = mapped.chunking()
    assert pulses == 32 and trials < plain.chunk_trials()
    assert trials * (mapped.level.bytes_per_trial(pulses) + extra) <= 0.5 * 2**30
