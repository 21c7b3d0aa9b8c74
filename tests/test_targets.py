"""Several point targets per trial (scene.targets, torchladar.scene): fields that add, what each
level keeps, refusals by name, and detection without the truth that tells two targets apart."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
import torch

from torchladar.config import ConfigError, targets_override
from torchladar.constants import SPEED_OF_LIGHT_M_S
from torchladar.scene import Scene
from torchladar.simulator import Simulator
from torchladar.data import power_for_output_snr
from tools.targets_numbers import on_bin_range_m

QUIET = ["sim.thermal_noise=false", "sim.shot_noise=false", "sim.trials=1", "sim.pulses=1", "sim.dtype=float64"]
CELL_M = SPEED_OF_LIGHT_M_S / (2 * 260e6)  # the range resolution c/(2B): one DFT bin of the window


def two_targets(cfg, *overrides, bins=(12.3, 19.7), powers_dbm=(-80.0, -86.0), phases=(0.0, 1.0)):
    """A config with two point targets ``bins`` window bins beyond the gate (scene.targets)."""
    base = cfg(*overrides)
    return cfg(*overrides, targets_override(*(dict(range_m=on_bin_range_m(base, b), input_power_dbm=p, phase_rad=ph)
                                              for b, p, ph in zip(bins, powers_dbm, phases))))


def spectrum(cfg):
    return Simulator.from_config(cfg).run(progress=False).spectrum


def rel_diff(a, b):
    return float((a - b).abs().max() / b.abs().max())


def test_one_target_scene_is_what_it_was():
    """One target: range, power and phase are the tensors and float given; the target table is
    their (rows, 1) view."""
    sc = Scene(torch.tensor([10.0, 11.0]), 1.0, 1e-9, 0.5)
    assert sc.targets == 1 and sc.phase_rad == 0.5 and sc.range_m.shape == (2,)
    assert torch.equal(sc.ranges_m[:, 0], sc.range_m) and sc.each_target() == [sc]
    assert sc.total_power_w() is not None and float(sc.total_power_w().reshape(-1)[0]) == 1e-9


def test_a_target_without_a_power_gets_the_link_budgets_at_its_range_and_reflectivity(cfg):
    """scene.targets[k].input_power_dbm null: the link budget's received power with that target's range
    and reflectivity, the scene's other keys as they are; one with a power keeps it."""
    targets = targets_override(dict(range_m=600000.0, reflectivity=0.5), dict(range_m=600100.0, reflectivity=0.2),
                               dict(range_m=600001.0, input_power_dbm=-80.0))
    powers = Simulator.from_config(cfg(targets)).scene.powers_w.reshape(-1)
    alone = [Simulator.from_config(cfg(f"scene.range_m={r}", f"scene.reflectivity={rho}")).scene.input_power_w
             for r, rho in ((600000.0, 0.5), (600100.0, 0.2))]
    assert torch.allclose(powers[:2], torch.cat([a.reshape(1) for a in alone]), rtol=1e-12)
    assert float(powers[2]) == pytest.approx(1e-11, rel=1e-12)


def test_a_scene_of_several_targets_reads_as_its_first_and_splits():
    f64 = dict(dtype=torch.float64)
    sc = Scene(torch.tensor([[10.0, 12.0, 15.0]], **f64), 1.0, torch.tensor([[1e-9, 2e-9, 3e-9]], **f64),
               torch.tensor([0.1, 0.2, 0.3], **f64))
    assert sc.targets == 3 and not sc.per_trial and sc.rows == 1
    assert float(sc.range_m) == 10.0 and float(sc.input_power_w) == 1e-9 and sc.phase_rad == pytest.approx(0.1)
    second = sc.target(1)
    assert second.targets == 1 and float(second.range_m) == 12.0 and second.phase_rad == pytest.approx(0.2)
    assert float(sc.total_power_w().reshape(-1)[0]) == pytest.approx(6e-9)
    per_trial = Scene(torch.tensor([[10.0, 12.0]]).expand(4, 2), 1.0, 1e-9, torch.rand(4, 2, dtype=torch.float64))
    assert per_trial.per_trial and per_trial.rows == 4
    part = per_trial.select(slice(1, 3))
    assert part.rows == 2 and part.targets == 2 and torch.equal(part.phases_rad, per_trial.phases_rad[1:3])
    assert part.target(1).phase_rad.shape == (2, 1, 1)


@pytest.mark.parametrize("ranges,powers,phases", [
    (torch.ones(2, 3), torch.ones(2, 2), 0.0),  # targets disagree
    (torch.ones(1, 2), 1e-9, torch.tensor([0.0, 1.0, 2.0])),  # a phase per target, wrong count
    (torch.ones(1, 2, 1), 1e-9, 0.0),  # three axes
    (torch.tensor([[10.0, -1.0]]), 1e-9, 0.0),  # a negative range
    (torch.tensor([10.0, float("nan")]), 1e-9, 0.0),  # a NaN range
    (torch.ones(3), torch.ones(2), 0.0),  # three trials' ranges, two trials' powers
    (torch.ones(0), 1e-9, 0.0),  # an empty batch
])
def test_bad_target_tables_are_refused(ranges, powers, phases):
    with pytest.raises(ValueError):
        Scene(ranges, 1.0, powers, phases)


def test_per_trial_values_must_match_the_trials(cfg):
    """A scene of three trials' values with sim.trials = 2 is refused (it dropped the third), as are
    params of another length than the ranges."""
    many = torch.full((3,), 600e3, dtype=torch.float64)
    with pytest.raises(ValueError, match="holds 3 trials' values.*sim.trials = 2"):
        Simulator.from_config(cfg("sim.trials=2", "sim.fidelity=beat"), range_m=many)
    with pytest.raises(ValueError, match=r"range_m 3, input_power_w 1, phase_rad 1, params\['lo_power_w'\] 2"):
        Scene(many, 1.0, 1e-12, 0.0, {"lo_power_w": torch.tensor([1e-3, 2e-3])})


@pytest.mark.parametrize("level,bound", [("if", 1e-3), ("baseband", 1e-3), ("beat", 2e-3)])
def test_two_targets_at_every_iq_level_match_passband(short_cfg, level, bound):
    """Two targets, noise-free, I/Q receiver: each level's window spectrum against passband's,
    to the bounds the one-target comparisons have (test_levels: the carrier's spectral tails)."""
    pb = spectrum(two_targets(short_cfg, *QUIET, "receiver.detector=iq"))
    other = spectrum(two_targets(short_cfg, *QUIET, "receiver.detector=iq", f"sim.fidelity={level}"))
    assert rel_diff(other, pb) < bound


@pytest.mark.parametrize("level,bound", [("if", 1e-3), ("baseband", 5e-3)])
def test_two_targets_through_the_envelope_detector_match_passband(short_cfg, level, bound):
    """The sampled chains keep the rectifier's mixing of the two targets; baseband to the bound
    of its one-target comparison (5e-3 with the 800 MHz photoreceiver, test_levels)."""
    pb = spectrum(two_targets(short_cfg, *QUIET))
    other = spectrum(two_targets(short_cfg, *QUIET, f"sim.fidelity={level}"))
    assert rel_diff(other, pb) < bound


def one_of(cfg, *overrides, bins, power_dbm, phase):
    base = cfg(*overrides)
    return cfg(*overrides, f"scene.range_m={on_bin_range_m(base, bins)!r}", f"scene.input_power_dbm={power_dbm}",
               f"scene.phase_rad={phase}")


@pytest.mark.parametrize("detector,level", [("iq", "if"), ("iq", "beat"), ("envelope", "if")])
def test_the_linear_receiver_superposes_and_the_envelope_detector_mixes(short_cfg, detector, level):
    """Fields add: the I/Q receiver's spectrum of two targets is the sum of each one's (beat:
    1.4e-16 of the peak, float64 rounding; if: 2.1e-7, the targets' direct-detection cross term,
    which the if level keeps). The envelope detector is not linear: its spectrum of two targets
    differs from the sum of each one's by the rectifier's products of the two, measured 25 % of
    the peak here (noise-free, so the envelope is the signals' alone)."""
    base = (*QUIET, f"receiver.detector={detector}", f"sim.fidelity={level}")
    both = spectrum(two_targets(short_cfg, *base))
    each = [spectrum(one_of(short_cfg, *base, bins=b, power_dbm=p, phase=ph))
            for b, p, ph in ((12.3, -80.0, 0.0), (19.7, -86.0, 1.0))]
    difference = rel_diff(each[0] + each[1], both)
    if detector == "iq":
        assert difference < 1e-6
    else:
        assert difference > 1e-2


@pytest.mark.parametrize("overrides,level", [
    (("sim.fidelity=budget",), "budget"), (("sim.fidelity=beat",), "beat"),  # the envelope receiver's linearised beat
    (("sim.fidelity=budget", "receiver.detector=iq"), "budget"),  # the closed form is one tone's
])
def test_levels_that_cannot_hold_several_targets_refuse_them_by_name(short_cfg, overrides, level):
    with pytest.raises(ConfigError, match=rf"scene.targets .*sim.fidelity = '{level}'"):
        Simulator.from_config(two_targets(short_cfg, *overrides))


@pytest.mark.parametrize("bins,powers_dbm", [((12.3, 19.7), (-80.0, -86.0)), ((15.0, 15.6), (-80.0, -80.0))])
def test_the_rician_mean_of_two_targets_is_the_baseband_chains(short_cfg, bins, powers_dbm):
    """rician's mean is the Rician mean of the summed envelope: noise-free, the two targets'
    mixing by the rectifier, also of two in one cell (0.6 cells apart), is the baseband chain's."""
    bb = spectrum(two_targets(short_cfg, *QUIET, "sim.fidelity=baseband", bins=bins, powers_dbm=powers_dbm))
    ri = spectrum(two_targets(short_cfg, *QUIET, "sim.fidelity=rician", bins=bins, powers_dbm=powers_dbm))
    assert rel_diff(ri, bb) < 1e-10


@pytest.mark.parametrize("powers_dbm", [(-95.0, -98.0), (-70.0, -72.0)])  # the noise-only closed form, with signal x noise
def test_two_targets_at_the_rician_level_match_the_baseband_chain(short_cfg, powers_dbm):
    """400 baseband trials against 4000 rician ones, two targets through the envelope detector:
    the far-bin noise level, and each target bin's mean power, within 3 standard errors. Its
    noise profile is chosen by the two targets' CNR together (-29.4 and -4.0 dB here)."""
    runs = {}
    for level, trials in (("baseband", 400), ("rician", 4000)):
        sim = Simulator.from_config(two_targets(short_cfg, "sim.pulses=1", f"sim.trials={trials}",
                                                f"sim.fidelity={level}", powers_dbm=powers_dbm))
        runs[level] = (sim, sim.run(progress=False))
    level = runs["rician"][0].level
    assert level.noise_only == (powers_dbm[0] < -90)
    ref, fast = runs["baseband"][1], runs["rician"][1]
    far_bins = 42 - 17 - 4
    ratio = fast.results["noise_power"] / ref.results["noise_power"]
    assert abs(ratio - 1) < 3 * math.sqrt(1 / (400 * far_bins) + 1 / (4000 * far_bins)) * 1.5
    bins = runs["rician"][0].level.setup.window_bins
    for beat_bin in (12, 20):  # the targets' nearest bins (12.3 and 19.7)
        s_ref, s_fast = (out.spectrum[:, bins.index(beat_bin)].abs().double() ** 2 for out in (ref, fast))
        se = math.hypot(float(s_ref.std()) / math.sqrt(400), float(s_fast.std()) / math.sqrt(4000))
        assert abs(float(s_fast.mean() - s_ref.mean())) < 3 * se


def test_several_targets_with_impairments_are_refused(short_cfg):
    with pytest.raises(ConfigError, match="scene.targets .*impairments"):
        Simulator.from_config(two_targets(short_cfg, "impairments.target=speckle", "sim.fidelity=baseband"))


def test_a_target_outside_the_window_is_refused_by_its_index(short_cfg):
    with pytest.raises(ConfigError, match=r"scene.targets\[1\].range_m"):
        Simulator.from_config(two_targets(short_cfg, bins=(12.3, 60.0)))


@pytest.mark.parametrize("detector,level", [("iq", "beat"), ("envelope", "rician")])
def test_auto_runs_the_cheapest_level_that_holds_several_targets(short_cfg, detector, level):
    sim = Simulator.from_config(two_targets(short_cfg, f"receiver.detector={detector}", "sim.fidelity=auto"))
    assert sim.fidelity == level, sim.fidelity_reason


def test_results_name_the_targets(short_cfg):
    out = Simulator.from_config(two_targets(short_cfg, *QUIET, "sim.fidelity=if")).run(progress=False)
    targets = out.results["targets"]
    assert [t["input_power_dbm"] for t in targets] == pytest.approx([-80.0, -86.0])
    assert [t["phase_rad"] for t in targets] == pytest.approx([0.0, 1.0])


def resolution_run(short_cfg, separation_bins: float, trials: int, tmp_path, window: str = "rect"):
    """Two equal targets ``separation_bins`` apart at 20 dB output SNR each (I/Q, beat level),
    random relative phases per trial, searched by CA-CFAR on a spectrum oversampled twice, its guard
    cells (4) wide enough to keep the neighbour's main lobe out of the training cells."""
    cfg = short_cfg("receiver.detector=iq", "sim.fidelity=beat", "sim.pulses=1", f"sim.trials={trials}",
                    "receiver.cfar.method=ca", "receiver.cfar.oversample=2", "receiver.cfar.guard=4",
                    f"receiver.window={window}", f"receiver.estimator={'candan' if window == 'rect' else 'zoom'}")
    first = on_bin_range_m(cfg, 17.64)
    truth = torch.tensor([first, first + separation_bins * CELL_M], dtype=torch.float64)
    phases = torch.rand(trials, 2, generator=torch.Generator().manual_seed(1), dtype=torch.float64) * 2 * math.pi
    scene = Scene(truth.expand(trials, 2), cfg.scene.gate_m, float(power_for_output_snr(cfg, 100.0)), phases)  # 20 dB
    out = Simulator(cfg, scene).run(progress=False, detections_file=tmp_path / "detections.parquet")
    return out.results, pd.read_parquet(tmp_path / "detections.parquet"), truth


def errors_cells(found: pd.DataFrame, truth: torch.Tensor, target: int) -> pd.Series:
    """Per trial, the range error [cells] of the detection matched to ``target`` nearest its truth."""
    mine = found[found.target == target]
    error = (mine.range_m - float(truth[target])) / CELL_M
    return error.groupby(mine.trial).agg(lambda e: e.loc[e.abs().idxmin()])


#: a window's resolution cell in bins: its -3 dB main-lobe width over rect's (python -m tools.window_numbers)
CELL_BINS = {"rect": 1.0, "hann": 1.44 / 0.886}


@pytest.mark.slow
@pytest.mark.parametrize("window", ["rect", "hann"])
def test_two_targets_one_and_a_half_cells_apart_are_resolved(short_cfg, tmp_path, window):
    """The resolution target, 2000 trials (``python -m tools.targets_numbers``): at 1.5 resolution
    cells both targets are detected in >= 99 % of the trials (measured rect 99.10 %, Hann 100 %),
    each with a range bias and RMS error within 0.1 cell (measured at most 0.006 and 0.059 cells rect,
    0.001 and 0.038 Hann cells). At 0.5 cell they are one peak, or (opposite phases) two lobes either
    side of their middle, well off each target: resolved, both within a quarter of their separation
    (0.125 cell), in at most 1 % of the trials (measured 0 rect, 0.55 % Hann)."""
    cell = CELL_BINS[window]
    res, found, truth = resolution_run(short_cfg, 1.5 * cell, 2000, tmp_path, window)
    assert res["cfar_all_targets_probability"] >= 0.99, res["cfar_all_targets_probability_ci95"]
    for target in (0, 1):
        e = errors_cells(found, truth, target) / cell
        assert abs(e.mean()) < 0.1 and math.sqrt((e**2).mean()) < 0.1, (target, e.mean(), (e**2).mean() ** 0.5)
    _, found, truth = resolution_run(short_cfg, 0.5 * cell, 2000, tmp_path, window)
    close = [set(e.index[e.abs() <= 0.125 * cell]) for e in (errors_cells(found, truth, t) for t in (0, 1))]
    assert len(close[0] & close[1]) <= 0.01 * 2000


def test_the_oversampled_cfar_keeps_its_design_pfa(cfg):
    """Noise only, CA-CFAR on a spectrum oversampled twice: every interpolated cell has the bins'
    exponential noise, so the exceedances per interpolated cell match the design Pfa (1e-2 here,
    ~1.3e5 cells; the cells are correlated in pairs, so the bound is the binomial 99.9 % interval
    of half as many independent cells)."""
    from scipy import stats

    pfa = 1e-2
    out = Simulator.from_config(cfg("receiver.detector=iq", "sim.fidelity=beat", "sim.pulses=1",
                                    "scene.input_power_dbm=-200", "sim.trials=2000", "receiver.cfar.method=ca",
                                    "receiver.cfar.oversample=2", f"receiver.cfar.pfa={pfa}")).run(progress=False)
    r = out.results
    cells, count = r["cfar_noise_cells"], r["cfar_false_alarms"]
    assert cells >= 1e5
    lo, hi = stats.binom.interval(0.999, cells // 2, pfa)
    assert 2 * lo <= count <= 2 * hi, (count / cells, pfa)


@pytest.mark.slow
def test_a_scan_images_the_scene_to_its_cramer_rao_bound(tmp_path):
    """experiment=scan, 32 x 32 pixels of the built-in scene: the flat pixels' first-return RMSE is
    within 20 % of their RMS Cramer-Rao bound (the 64 x 64 scan of docs/imaging.md measures 1.01);
    the sloped ground's is within 20 % of the bound with each pixel's speckle shift; most canopy
    pixels show the ground as a second return; the LAS and PLY files hold every return."""
    import json

    import laspy

    from torchladar.app import compose, run

    run(compose(["experiment=scan", "experiment.scan_pixels=32", "sim.plots=false"]), tmp_path, echo=lambda *a: None)
    r = json.loads((tmp_path / "results.json").read_text())["experiment"]
    assert r["flat_pixels"] >= 40 and 0.8 <= r["flat_rmse_over_crlb"] <= 1.2, r["flat_rmse_over_crlb"]
    # the sloped ground: above the point target's bound by its speckle shift, and within 20 % of the
    # per-pixel bound that includes it (torchladar/speckle.py); the noise's part meets the CRLB
    assert r["sloped_rmse_over_crlb"] > 1.2 and r["sloped_pixels"] >= 200
    assert 0.8 <= r["sloped_rmse_over_bound"] <= 1.2, r["sloped_rmse_over_bound"]
    assert 0.8 <= r["sloped_noise_rmse_over_crlb"] <= 1.2, r["sloped_noise_rmse_over_crlb"]
    assert r["sloped_speckle_rms_m"] == pytest.approx(r["sloped_spread_rms_m"], rel=0.5)
    assert r["canopy_two_returns_fraction"] > 0.6 and abs(r["canopy_height_bias_m"]) < 0.3
    rows = pd.read_csv(tmp_path / "scan.csv")
    assert len(rows) == 32 * 32
    points = laspy.read(tmp_path / "scan_returns.las")
    assert len(points) == int(rows.returns.sum())
    number, of = np.asarray(points.return_number), np.asarray(points.number_of_returns)
    assert (number <= of).all() and int(number.min()) == 1
    header = (tmp_path / "scan_returns.ply").read_text().split("end_header")[0]
    assert f"element vertex {len(points)}" in header
