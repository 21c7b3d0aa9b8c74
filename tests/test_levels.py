"""The fidelity ladder: each level against the faithful passband chain, and its shortcuts."""

from __future__ import annotations

import math

import pytest
import torch

from torchladar.levels.auto import choose
from torchladar.simulator import Simulator
from test_chain import power_for_snr_w
from tools.targets_numbers import on_bin_range_m

LEVELS = ["passband", "if", "baseband", "beat"]
QUIET = ["sim.thermal_noise=false", "sim.shot_noise=false", "sim.trials=1", "sim.pulses=1", "sim.dtype=float64"]


def spectrum(cfg, **kw):
    return Simulator.from_config(cfg, **kw).run().spectrum


def rel_diff(a, b):
    return float((a - b).abs().max() / b.abs().max())


def test_if_level_equals_passband(short_cfg):
    """Same noise bins, same streams: the levels differ only by the stand-in carrier's
    double-frequency terms (2.8-4.7 GHz), which the photoreceiver removes but for the spectral
    tails of the gated pulse reaching below 800 MHz: measured 8.6e-5 of the peak (-81 dB)."""
    for det in ("envelope", "iq"):
        base = [f"receiver.detector={det}", "sim.trials=3", "sim.pulses=2", "sim.dtype=float64"]
        pb = spectrum(short_cfg(*base), input_power_w=1e-9)
        iff = spectrum(short_cfg(*base, "sim.fidelity=if"), input_power_w=1e-9)
        assert rel_diff(iff, pb) < 1e-3


@pytest.mark.parametrize("level,bound", [("baseband", 1e-3), ("beat", 2e-3)])
def test_noise_free_iq_levels_match_passband(short_cfg, level, bound):
    """baseband: the same complex envelope, computed directly, but dechirped at 1.25 GS/s where
    the carrier's dechirped chirp aliases its spectral tails into the window (3.7e-4 of the
    peak, -69 dB; passband dechirps at 2 GS/s). beat: the tone alone; the carrier's and the sum
    chirp's tails (left out) reach the window ~60 dB below the peak."""
    r = on_bin_range_m(short_cfg(), 12.3)
    pb = spectrum(short_cfg(*QUIET, "receiver.detector=iq"), range_m=r, input_power_w=1e-9)
    other = spectrum(short_cfg(*QUIET, "receiver.detector=iq", f"sim.fidelity={level}"), range_m=r, input_power_w=1e-9)
    assert rel_diff(other, pb) < bound


@pytest.mark.parametrize("bandwidth,bound_baseband,bound_beat", [(800e6, 5e-3, 2e-2), (1.2e9, 1e-3, 1e-3)])
def test_noise_free_envelope_levels_near_passband(short_cfg, bandwidth, bound_baseband, bound_beat):
    """Above threshold (no noise at all) the envelope models hold: the ideal detector
    (baseband) and the linearised AM demodulator (beat) give passband's peak. With the
    thesis's 800 MHz photoreceiver, 62 % of the chirp has only its lower sideband, and the
    envelope of carrier + one sideband is not linear in the sideband: the beat level's peak is
    1.3 % high there; with both sidebands (1.2 GHz) it is within 0.03 %."""
    bw = f"system.receiver_bandwidth_hz={bandwidth}"
    pb = spectrum(short_cfg(*QUIET, bw), input_power_w=1e-9)
    for level, bound in (("baseband", bound_baseband), ("beat", bound_beat)):
        other = spectrum(short_cfg(*QUIET, bw, f"sim.fidelity={level}"), input_power_w=1e-9)
        assert float(other.abs().max() / pb.abs().max()) == pytest.approx(1.0, rel=bound)
        assert int(other.abs().argmax()) == int(pb.abs().argmax())


@pytest.mark.parametrize("level", ["baseband", "beat", "budget"])
def test_iq_levels_statistically_exact(short_cfg, level):
    cfg = short_cfg("receiver.detector=iq", "sim.trials=128", "sim.pulses=1")
    r = on_bin_range_m(cfg, 11.0)
    p = power_for_snr_w(cfg, 15.0)
    ref = Simulator.from_config(cfg, range_m=r, input_power_w=p).run().results
    got = Simulator.from_config(short_cfg("receiver.detector=iq", "sim.trials=128", "sim.pulses=1",
                                          f"sim.fidelity={level}"), range_m=r, input_power_w=p).run().results
    # 128 trials at 15 dB: the SNR estimate's standard error is ~0.15 dB per run
    assert got["output_snr_db"] == pytest.approx(ref["output_snr_db"], abs=0.5)
    assert got["noise_power"] == pytest.approx(ref["noise_power"], rel=0.05)


def test_beat_level_folds_pulses_into_one_draw(short_cfg):
    cfg = short_cfg("sim.fidelity=beat", "receiver.detector=iq", "sim.trials=256", "sim.pulses=100")
    sim = Simulator.from_config(cfg, input_power_w=1e-12)
    assert "drawn as one" in [r for r in sim.plan() if r["stage"] == "noise"][0]["note"]
    one = Simulator.from_config(short_cfg("sim.fidelity=beat", "receiver.detector=iq", "sim.trials=256", "sim.pulses=1"),
                                input_power_w=1e-12).run().results
    many = sim.run().results
    assert many["noise_power"] == pytest.approx(one["noise_power"] / 100, rel=0.05)
    taps = Simulator.from_config(short_cfg("sim.fidelity=beat", "sim.trials=2", "sim.pulses=3", "sim.taps=[presum_fft,mult]"),
                                 input_power_w=1e-10).run().taps
    assert taps["presum_fft"].shape[:2] == (2, 3) and taps["mult"].shape[:2] == (2, 3)


IMPAIRED = ("receiver.detector=iq", "impairments.target=speckle", "impairments.laser_linewidth_hz=1e5")


@pytest.mark.parametrize("level, impaired", [(lv, ()) for lv in LEVELS]
                         + [(lv, IMPAIRED) for lv in ("baseband", "beat", "if")])
def test_chunking_never_changes_results(short_cfg, level, impaired):
    """Trial chunks give the unchunked result, with and without the per-pulse impairments."""
    base = ["sim.trials=5", "sim.pulses=2", f"sim.fidelity={level}", *impaired]
    whole_sim = Simulator.from_config(short_cfg(*base), input_power_w=1e-10)
    whole = whole_sim.run().spectrum
    two_trials_gb = 2 * whole_sim.level.bytes_per_trial(2) / 2**30
    sim = Simulator.from_config(short_cfg(*base, f"sim.max_memory_gb={two_trials_gb}"), input_power_w=1e-10)
    assert sim.chunk_trials() < 5
    torch.testing.assert_close(sim.run().spectrum, whole, rtol=1e-5, atol=1e-6 * float(whole.abs().max()))


@pytest.mark.parametrize("level", ["baseband", "beat"])
def test_run_chunk_refuses_a_tap_its_level_does_not_have(short_cfg, level):
    sim = Simulator.from_config(short_cfg(f"sim.fidelity={level}", "sim.trials=1", "sim.pulses=1"), input_power_w=1e-9)
    bogus = "z3gig" if level == "beat" else "zz"  # the envelope chain's tap, or none's
    with pytest.raises(ValueError, match=f"the {level} level has no tap {bogus}; its taps: .*presum_fft"):
        sim.run_chunk(range(0, 1), want=("presum_fft", bogus))
    _, taps = sim.run_chunk(range(0, 1), want="presum_fft")  # one name as a string
    assert set(taps) == {"presum_fft"}


def test_auto_takes_rician_only_where_its_float64_mean_fits_the_memory(cfg):
    """rician's mean, one float64 pulse at the baseband rate (64 B per sample), must fit
    sim.max_memory_gb: auto checks it as it checks the level's other refusals."""
    from torchladar.levels.auto import exact_domain

    fast = cfg("sim.fidelity=auto", "sim.baseband_sample_rate_hz=1.25e11")  # 5e6 samples: 0.298 GB
    assert exact_domain("rician", fast, [1e-12], False) is None
    small = cfg("sim.fidelity=auto", "sim.baseband_sample_rate_hz=1.25e11", "sim.max_memory_gb=0.25")
    assert "too small for the rician level's mean" in exact_domain("rician", small, [1e-12], False)


def test_run_chunk_takes_consecutive_trials_of_the_run(short_cfg):
    sim = Simulator.from_config(short_cfg("sim.fidelity=beat", "receiver.detector=iq", "sim.trials=4"))
    for bad in (range(2, 8), range(0, 4, 2), [0, 1], range(0, 0)):  # torch's size errors, or MKL's, before
        with pytest.raises(ValueError, match=r"consecutive trials, range\(a, b\) with 0 <= a < b <= sim.trials = 4"):
            sim.run_chunk(bad)


def test_a_per_trial_range_outside_the_window_is_refused(short_cfg):
    """A tensor of ranges does not pass the config's check of scene.range_m: outside the window, the
    truth was clamped to an edge and a noise-only spectrum read out as a normal result."""
    cfg = short_cfg("sim.fidelity=beat", "receiver.detector=iq", "sim.trials=3")
    inside = on_bin_range_m(cfg, 9.0)
    for outside in (601000.0, 599980.0):
        ranges = torch.tensor([inside, outside, inside], dtype=torch.float64)
        with pytest.raises(ValueError, match=r"trial\(s\) \[1\] .* outside the gate's range window"):
            Simulator.from_config(cfg, range_m=ranges, input_power_w=1e-9)
    sim = Simulator.from_config(cfg, range_m=torch.full((3,), inside, dtype=torch.float64), input_power_w=1e-9)
    assert sim.truth()[2].tolist() == [8, 8, 8]  # bin 9 of the DFT, the window starting at bin 1


def test_a_float32_range_tensor_is_warned_of():
    """600 km in float32 is held to 6-7 cm before the scene casts it to float64: silently, before.
    float64, and float32 where its spacing is below 10 um (10 m: 1e-6 m), pass without a word."""
    import warnings

    from torchladar.scene import Scene

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        Scene(torch.tensor([600000.0, 600001.3]), 599990.0, 1e-9)
        far = [str(w.message) for w in caught]
        caught.clear()
        Scene(torch.tensor([600000.0, 600001.3], dtype=torch.float64), 599990.0, 1e-9)
        Scene(torch.tensor([10.0, 11.0]), 1.0, 1e-9)
        quiet = [str(w.message) for w in caught]
    assert far == ["range_m is a torch.float32 tensor: at 600001 m it holds ranges to 0.072 m before the simulator "
                   "takes it as float64; pass a float64 tensor"]
    assert quiet == []


@pytest.mark.parametrize("level", LEVELS + ["budget"])
def test_every_level_same_keys_and_per_trial_scenes(short_cfg, level):
    cfg = short_cfg(f"sim.fidelity={level}", "sim.trials=3", "sim.pulses=2", "receiver.detector=iq")
    ranges = torch.tensor([on_bin_range_m(cfg, b) for b in (9.0, 14.0, 20.0)], dtype=torch.float64)
    out = Simulator.from_config(cfg, range_m=ranges, input_power_w=torch.tensor([1e-9, 1e-9, 1e-9])).run()
    ref = Simulator.from_config(short_cfg("sim.trials=2", "sim.pulses=1"), input_power_w=1e-9).run()
    assert set(out.results) == set(ref.results)
    assert out.results["fidelity"] == level
    assert torch.all((out.range_estimates_m - ranges).abs() < out.results["range_resolution_m"] / 10)


def test_auto_picks_the_cheapest_level_within_tolerance_never_extrapolating(cfg):
    from torchladar.levels.auto import bracketed_bound

    beat = [{"detector": "envelope", "fidelity": "beat", "cnr_db": -20.0, "snr_error_db": 3.0, "snr_error_sigma_db": 0.2},
            {"detector": "envelope", "fidelity": "beat", "cnr_db": 5.0, "snr_error_db": 0.1, "snr_error_sigma_db": 0.1}]
    # nearest-neighbour took the 0.3 dB of CNR 5 dB at 4.8 dB; the bracketing pair's worse bound is 3.4 dB
    bound, text, error = bracketed_bound(beat, 4.8)
    assert bound == pytest.approx(3.4) and error == 3.0 and "-20.0 and 5.0" in text
    assert bracketed_bound(beat, 5.0)[0] == pytest.approx(0.3)
    assert bracketed_bound(beat, 5.5) is None and bracketed_bound(beat, -25.0) is None  # never extrapolated
    table = {"entries": beat}
    p_low = 10 ** ((-84 - 30) / 10)  # CNR about -20 dB
    low = cfg("scene.input_power_dbm=-84")
    level, why = choose(low, p_low, table)
    assert level == "rician" and "exact by construction" in why  # the envelope receiver's exact fast level
    assert choose(low, p_low, table, per_trial=True, scenes=2)[0] == "rician"  # 40 pulses per scene
    level, why = choose(low, p_low, table, per_trial=True, scenes=8)  # 10 pulses per scene: baseband is cheaper
    assert level == "baseband" and "exact by construction" in why and "not rician" in why
    # CNR about +64 dB: with the mean from the exact chain (levels/exact_mean.py) rician stays exact
    assert choose(cfg("scene.input_power_dbm=0"), 1e-3, table)[0] == "rician"
    strong = cfg("scene.input_power_dbm=0", "sim.exact_mean=false")  # the models' tails would show
    level, why = choose(strong, 1e-3, table)
    assert level == "passband" and "beat: scene CNR" in why and "outside its calibrated range" in why
    assert "rician: a strong return" in why
    moved = cfg("scene.input_power_dbm=0", "system.lo_power_w=5e-3", "sim.exact_mean=false")  # not the calibration's system
    level, why = choose(moved, 1e-3, table)
    assert level == "passband" and "not calibrated for system.lo_power_w" in why
    assert choose(strong, 1e-3, {"entries": []})[0] == "passband"


def test_the_calibrated_error_is_interpolated_between_the_bracketing_cnrs():
    """The validity record's error comes from the two calibrated CNRs that bracket the scene's, interpolated
    at it (not the worse of the two quoted as measured here), and never uses the 99 dB placeholder sigma of a
    row whose error could not be measured: the bound is then unknown, said in words."""
    from torchladar.levels.auto import calibrated_error, calibration_text

    row = {"detector": "envelope", "fidelity": "beat"}
    rows = [{**row, "cnr_db": -8.0, "snr_error_db": 6.0, "snr_error_sigma_db": 0.1},
            {**row, "cnr_db": 4.0, "snr_error_db": -0.3, "snr_error_sigma_db": 0.05},
            {**row, "cnr_db": 4.0, "snr_error_db": 0.1, "snr_error_sigma_db": 0.05},
            {**row, "cnr_db": -20.0, "snr_error_db": 21.0, "snr_error_sigma_db": 99.0},
            {**row, "cnr_db": -20.0, "snr_error_db": 17.0, "snr_error_sigma_db": 0.5}]
    c = calibrated_error(rows, 1.0)
    assert c["error"] == pytest.approx(6.0 + 0.75 * (0.3 - 6.0)) and c["bound"] == pytest.approx(6.2)
    assert "6.0 dB at CNR -8.0 dB and 0.3 dB at CNR 4.0 dB, about 1.7 dB interpolated" in calibration_text(c)
    assert calibrated_error(rows, 4.0)["error"] == pytest.approx(0.3)
    low = calibrated_error(rows, -14.0)
    assert low["bound"] is None and low["error"] == pytest.approx(11.5) and low["unmeasured"] == [-20.0]
    assert "99" not in calibration_text(low) and "bound is unknown" in calibration_text(low)
    assert calibrated_error(rows, 5.0) is None and calibrated_error(rows, -21.0) is None  # never extrapolated


@pytest.mark.parametrize("level", ["beat"])
def test_the_validity_warning_quotes_the_calibration_at_the_scene(cfg, level):
    """The audit's scenes (envelope receiver): at -60 dBm (CNR 3.8 dB, between the calibrated 4.8 and -8.2 dB)
    the warning said "measured 6.7 dB off" (the -8.2 dB point's) where the level is 0.4 dB off passband; at
    -90 dBm it quoted a 219 dB bound (the 99 dB placeholder sigma)."""
    from torchladar.levels.auto import validity

    mid = validity(cfg(f"sim.fidelity={level}", "sim.pulses=2", "scene.input_power_dbm=-60"), level, 1e-9)
    assert 0.5 < mid["expected_snr_error_db"] < 1.0 and mid["snr_error_bound_db"] == pytest.approx(6.85, abs=0.01)
    assert "measured 6.7" not in mid["warning"] and "about 0.8 dB interpolated at the scene's 3.8 dB" in mid["warning"]
    low = validity(cfg(f"sim.fidelity={level}", "scene.input_power_dbm=-90"), level, 1e-12)
    assert low["snr_error_bound_db"] is None and "bound is unknown" in low["warning"]
    assert "219" not in low["warning"] and "99" not in low["warning"]


def test_the_envelope_receivers_closed_form_is_rician_s_where_rician_runs(cfg):
    """budget=thesis: CNR -34 dB. budget took the linearised detector (8.6 dB and Pd 0.47 where passband
    measures -14 dB and 0); it now evaluates the rician level's expectations, exact there, and outside
    rician's domain (a speckle target) it is the linearised one again, with its warning."""
    from torchladar.levels.auto import validity

    thesis = cfg("sim.fidelity=budget", "budget=thesis")
    out = validity(thesis, "budget", thesis_power_w(thesis))
    assert out["exact"] is True and "warning" not in out and "rician level's mean and noise profile" in out["model"]
    fading = cfg("sim.fidelity=budget", "budget=thesis", "impairments.target=speckle")
    assert "warning" in validity(fading, "budget", thesis_power_w(fading))


@pytest.mark.parametrize("level", ["beat"])
def test_the_linearised_envelope_below_the_calibration_is_called_invalid(cfg, level):
    """budget=thesis: CNR -34 dB, under the calibration's lowest; beat (and budget, which was its closed
    form) said 8.6 dB and Pd 0.47 where passband measures -14 dB and 0, with "its error is unknown" as
    the only warning."""
    from torchladar.levels.auto import load_calibration, validity

    thesis = cfg(f"sim.fidelity={level}", "budget=thesis")
    out = validity(thesis, level, thesis_power_w(thesis))
    rows = [r for r in load_calibration()["entries"] if r["detector"] == "envelope" and r["fidelity"] == level]
    worst = max((r for r in rows if r["snr_error_sigma_db"] < 10), key=lambda r: r["snr_error_db"])
    assert out["warning"].startswith(f"sim.fidelity = {level!r} (")
    assert "is invalid here: the envelope detector is below" in out["warning"]
    assert f"by up to {worst['snr_error_db']:+.0f} dB, at CNR {worst['cnr_db']:.0f} dB" in out["warning"]
    assert "sim.fidelity=rician is exact here" in out["warning"]
    iq = cfg(f"sim.fidelity={level}", "budget=thesis", "receiver.detector=iq")  # linear: no threshold
    assert "below its threshold" not in validity(iq, level, thesis_power_w(iq)).get("warning", "")


def thesis_power_w(c) -> float:
    from torchladar.link_budget import LinkBudget

    return LinkBudget.from_config(c.system, c.scene, c.budget, c.sim.pulses, c.receiver).received_power_w


def test_a_noise_free_run_says_what_the_level_leaves_out_and_experiments_are_not_warned(cfg):
    """No noise: the expected output SNR is infinite, so "a strong return (expected output SNR inf dB)" was
    no reason; beat leaves out what no noise floor hides. An experiment's noise-free sub-run keeps it as a note."""
    from torchladar.levels.auto import validity

    quiet = ["receiver.detector=iq", "sim.fidelity=beat", "sim.thermal_noise=false", "sim.shot_noise=false"]
    plain = validity(cfg(*quiet), "beat", 1e-9)
    assert "inf dB" not in plain["warning"] and "noise-free, beat leaves out" in plain["warning"]
    assert "sim.exact_mean=true" in plain["warning"]
    sub = validity(cfg(*quiet, "experiment=roc"), "beat", 1e-9)
    assert "warning" not in sub and sub["note"].startswith("sim.fidelity = 'beat' is not exact here: noise-free")
    assert validity(cfg(*quiet, "sim.exact_mean=true"), "beat", 1e-9)["exact"] is True
    assert "warning" in validity(cfg("receiver.detector=iq", "experiment=roc", "scene.input_power_dbm=20",
                                     "sim.exact_mean=false"), "beat", 1e-3)  # a noisy sub-run still warns


@pytest.mark.parametrize("overrides, level", [
    (["receiver.detector=iq", "scene.input_power_dbm=-72"], "budget"),   # exact by construction for I/Q
    (["receiver.detector=iq", "scene.input_power_dbm=20", "sim.exact_mean=false"], "passband"),  # the tails would show
    (["receiver.detector=iq", "scene.input_power_dbm=20"], "budget"),  # the mean from the exact chain
    (["receiver.detector=iq", "scene.input_power_dbm=-15", "system.lo_power_w=6e-5", "sim.exact_mean=false"], "passband"),
    (["receiver.detector=iq", "scene.input_power_dbm=-15", "system.lo_power_w=6e-5"], "budget"),
    (["receiver.detector=iq", "system.rf_amplifier=true", "scene.input_power_dbm=-70"], "budget"),
    (["scene.input_power_dbm=-72"], "rician"),
    (["system=thesis_simulation", "scene.range_m=100", "scene.gate_m=0.001", "scene.input_power_dbm=-63"], "rician"),
])
def test_auto_on_the_scenes_where_nearest_neighbour_was_wrong(cfg, overrides, level):
    """The scenes of the issue that found auto breaking its own tolerance (nearest-neighbour
    lookups, extrapolation to a 67 dB CNR, the RF amplifier): auto now runs an exact level or passband."""
    sim = Simulator.from_config(cfg(*overrides, "sim.fidelity=auto", "sim.trials=2", "sim.pulses=1"))
    assert sim.fidelity == level, sim.fidelity_reason


def test_auto_runs_and_records_its_choice(cfg):
    out = Simulator.from_config(cfg("sim.fidelity=auto", "sim.trials=2", "sim.pulses=1")).run()
    assert out.results["fidelity_requested"] == "auto"
    assert out.results["fidelity"] in ("budget", "beat", "rician", "baseband", "if", "passband")
    assert out.results["fidelity_reason"]


def test_budget_level_draws_nothing_and_predicts_the_stretch_snr(short_cfg):
    """On a bin centre with full overlap... the closed form reproduces budget.stretch_output_snr
    up to the overlap loss and the sidelobe floor."""
    cfg = short_cfg("sim.fidelity=budget", "receiver.detector=iq", "sim.pulses=1")
    r = on_bin_range_m(cfg, 3.0)
    overlap = 1 - 2 * (r - cfg.scene.gate_m) / 299_792_458.0 / cfg.system.pulse_length_s
    p = power_for_snr_w(cfg, 10.0, overlap)
    res = Simulator.from_config(cfg, range_m=r, input_power_w=p).run().results
    assert res["output_snr_db"] == pytest.approx(10.0, abs=0.1)
    assert 0.0 < res["detection_probability"] < 1.0


def test_the_budget_level_keeps_one_expected_spectrum_whatever_the_trials(short_cfg):
    """A fixed scene's closed form is one expected spectrum: every trial's row is a view of it (a
    million trials took 20 GB when each got a copy), and the results do not depend on the trials."""
    from torchladar.estimation import power_spectrum
    from torchladar.resources import READOUT_VECTORS, readout_bytes

    few, many = (Simulator.from_config(short_cfg("sim.fidelity=budget", f"sim.trials={n}")) for n in (2, 20000))
    out, ref = many.run(progress=False), few.run(progress=False)
    assert out.spectrum.shape[0] == 20000 and out.spectrum.stride(0) == 0
    assert torch.equal(out.spectrum[0], ref.spectrum[0]) and torch.equal(out.mean_power, power_spectrum(ref.spectrum[:1])[0])
    same = ("output_snr_db", "detection_probability", "range_rmse_m", "range_bias_m", "signal_power", "noise_power")
    assert {k: out.results[k] for k in same} == {k: ref.results[k] for k in same}
    # the read-out's memory estimate grows by its per-trial vectors only, not a window per trial
    assert readout_bytes(many, 20000) - readout_bytes(few, 2) == (20000 - 2) * READOUT_VECTORS * 8


@pytest.mark.parametrize("level", ["if", "baseband", "beat", "budget"])
def test_every_level_scales_the_noise_by_the_rf_amplifiers_gain(short_cfg, level):
    """With ``system.rf_amplifier`` the noise is amplified with the signal: the I/Q receiver's output
    SNR at every level agrees with passband (they were ~26 dB apart when only the signal carried
    the gain). 96 trials of one pulse: the passband interval is about +-0.3 dB."""
    base = ["receiver.detector=iq", "system.rf_amplifier=true", "scene.input_power_dbm=-85", "sim.trials=96",
            "sim.pulses=1"]
    pb = Simulator.from_config(short_cfg(*base)).run().results
    other = Simulator.from_config(short_cfg(*base, f"sim.fidelity={level}")).run().results
    lo, hi = pb["output_snr_db_ci95"]
    assert lo - 0.3 < other["output_snr_db"] < hi + 0.3, (other["output_snr_db"], pb["output_snr_db_ci95"])
