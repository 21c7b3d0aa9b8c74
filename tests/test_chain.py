"""The passband chain: noise calibration, noise-free geometry, SNR against the link budget,
coherent integration, and the exactness of the chain's shortcuts."""

from __future__ import annotations

import math

import pytest
import torch

from torchladar import budget as lb
from torchladar.constants import SPEED_OF_LIGHT_M_S as C
from torchladar.simulator import Simulator
from tools.targets_numbers import on_bin_range_m


def power_for_snr_w(cfg, snr_db: float, overlap: float = 1.0) -> float:
    """Input power giving ``snr_db`` output SNR in the linear receiver (stretch formula)."""
    s = cfg.system
    psd = lb.noise_psd_a2_hz(s.responsivity_a_w, s.nep_w_rthz, s.responsivity_a_w * s.lo_power_w + s.dark_current_a)
    frac = lb.sideband_fraction(s.modulation_index, s.modulation)
    per_watt = 2 * s.responsivity_a_w**2 * s.lo_power_w * s.pulse_length_s * frac * overlap**2 / psd
    return float(10 ** (snr_db / 10) / per_watt)


def band_power(x: torch.Tensor, fs: float, low: float, high: float) -> torch.Tensor:
    """Mean square of the [low, high] Hz band component of real ``x`` (..., n), per row."""
    n = x.shape[-1]
    X = torch.fft.rfft(x.double())
    f = torch.fft.rfftfreq(n, 1 / fs)
    sel = (f >= low) & (f <= high)
    return 2 * (X[..., sel].abs() ** 2).sum(-1) / n**2


# ------------------------------------------------------------------------------ noise


@pytest.mark.parametrize("thermal,shot", [(True, True), (True, False), (False, True)])
def test_noise_power_in_band_equals_psd_times_bandwidth(short_cfg, thermal, shot):
    cfg = short_cfg("sim.trials=8", "sim.pulses=4", "sim.taps=[z]", f"sim.thermal_noise={thermal}",
                    f"sim.shot_noise={shot}")
    out = Simulator.from_config(cfg, input_power_w=0.0).run()
    z = out.taps["z"]
    s = cfg.system
    psd = (s.responsivity_a_w * s.nep_w_rthz) ** 2 * thermal + 2 * 1.602176634e-19 * (
        s.responsivity_a_w * s.lo_power_w + s.dark_current_a) * shot
    for low, high in [(200e6, 600e6), (20e6, 150e6)]:  # inside BPF1, and the photoreceiver-only band
        measured = float(band_power(z, 10e9, low, high).mean())
        assert measured == pytest.approx(psd * (high - low), rel=0.03)
    # Nothing above the photoreceiver bandwidth. In float32 the tap z also carries the rounding of
    # the LO's 0.7 mA DC (eps*0.7 mA ~ 4e-11 A, ~110 dB below the noise); float64 shows the mask.
    cfg64 = short_cfg("sim.trials=2", "sim.pulses=2", "sim.taps=[z]", "sim.dtype=float64")
    z64 = Simulator.from_config(cfg64, input_power_w=0.0).run().taps["z"]
    assert float(band_power(z64, 10e9, 820e6, 5e9).mean()) < 1e-20 * psd * 800e6


@pytest.mark.parametrize("fidelity", ["passband", "if", "baseband", "beat"])
def test_zero_psd_draws_no_random_numbers(short_cfg, monkeypatch, fidelity):
    def boom(*args, **kwargs):
        raise AssertionError("random numbers drawn for a zero-PSD noise source")

    for name in ("passband.white_noise_spectrum", "baseband.randn_per_pulse", "beat.randn_per_pulse",
                 "beat.randn_per_trial"):  # every draw of receiver noise in the levels
        monkeypatch.setattr(f"torchladar.levels.{name}", boom)
    cfg = short_cfg("sim.thermal_noise=false", "sim.shot_noise=false", "sim.trials=3", f"sim.fidelity={fidelity}")
    out = Simulator.from_config(cfg, input_power_w=1e-12).run()
    assert out.results["detection_probability"] == 1.0


# --------------------------------------------------------------------- noise-free geometry


@pytest.mark.parametrize("detector", ["envelope", "iq"])
@pytest.mark.parametrize("beat_bins", [9.0, 17.25, 23.5, 30.8])
def test_noise_free_beat_frequency_and_range(short_cfg, detector, beat_bins):
    cfg = short_cfg(f"receiver.detector={detector}", "sim.thermal_noise=false", "sim.shot_noise=false",
                    "sim.dtype=float64", "sim.trials=1", "sim.pulses=1")
    r = on_bin_range_m(cfg, beat_bins)
    sim = Simulator.from_config(cfg, range_m=r, input_power_w=1e-9)
    out = sim.run()
    expected_beat = sim.chirp_rate_hz_s * 2 * (r - cfg.scene.gate_m) / C
    assert out.results["beat_frequency_hz"] == pytest.approx(expected_beat, rel=1e-12)
    assert expected_beat * cfg.system.pulse_length_s == pytest.approx(beat_bins, rel=1e-9)
    resolution = C / (2 * cfg.system.chirp_bandwidth_hz)
    assert abs(float(out.range_estimates_m[0]) - r) < resolution / 20


@pytest.mark.parametrize("detector", ["envelope", "iq"])
def test_noise_free_range_on_the_thesis_pulse(cfg, detector):
    c = cfg(f"receiver.detector={detector}", "sim.thermal_noise=false", "sim.shot_noise=false",
            "sim.trials=1", "sim.pulses=1")
    out = Simulator.from_config(c).run()
    assert abs(float(out.range_estimates_m[0]) - 600e3) < out.results["range_resolution_m"] / 20


# ---------------------------------------------------------------- SNR, integration, budget


def test_iq_output_snr_matches_stretch_budget_and_rmse_below_tenth_bin(short_cfg):
    cfg = short_cfg("receiver.detector=iq", "sim.trials=64", "sim.pulses=1")
    r = on_bin_range_m(cfg, 17.0)
    overlap = 1 - 2 * (r - cfg.scene.gate_m) / C / cfg.system.pulse_length_s
    p = power_for_snr_w(cfg, 20.0, overlap)
    out = Simulator.from_config(cfg, range_m=r, input_power_w=p).run()
    res = out.results
    assert res["output_snr_db"] == pytest.approx(20.0, abs=0.5)  # ~3 sigma of 64 trials
    assert res["range_rmse_m"] < res["range_resolution_m"] / 10


def test_iq_coherent_integration_gains_10_db_per_decade(short_cfg):
    """Target at bin 5: the dechirped tone lasts T - dtau, and the missing dtau puts a flat
    deterministic sidelobe floor (dtau/T)**2 = -45 dB (bin 17: -36 dB) under the spectrum,
    which would cap the measured SNR at 100 pulses (see docs/receivers.md)."""
    snr = {}
    for pulses, trials in ((1, 256), (10, 64), (100, 32)):
        cfg = short_cfg("receiver.detector=iq", f"sim.trials={trials}", f"sim.pulses={pulses}")
        r = on_bin_range_m(cfg, 5.0)
        p = power_for_snr_w(cfg, 10.0)
        snr[pulses] = Simulator.from_config(cfg, range_m=r, input_power_w=p).run().results["output_snr_db"]
    assert snr[10] - snr[1] == pytest.approx(10.0, abs=0.7)
    assert snr[100] - snr[1] == pytest.approx(20.0, abs=0.7)


def test_photodiode_snr_equals_link_budget_coherent_snr(cfg):
    """IF signal power over the noise power in B_rec, measured in the chain, against eq. 3-19.

    The signal is the mean square of the square law's IF cross term (the BPF1 band of ``za``:
    the 800 MHz photoreceiver itself clips 62 % of the upper chirp sideband, 800-960 MHz); the
    noise is that of ``z`` (signal off) over the photoreceiver band.
    """
    from torchladar.link_budget import LinkBudget

    c = cfg("sim.trials=4", "sim.pulses=2", "sim.taps=[za,z]")
    budget = LinkBudget.from_config(c.system, c.scene, c.budget, 1)
    s = c.system
    with_signal = Simulator.from_config(c, budget=budget).snapshot()[0]
    signal = float(band_power(with_signal["za"], 10e9, s.bpf1_low_hz, s.bpf1_high_hz))
    noisy = Simulator.from_config(c, input_power_w=budget.received_power_w).run()
    # remove the deterministic part from z to keep only its noise
    quiet = cfg("sim.trials=1", "sim.pulses=1", "sim.taps=[z]", "sim.thermal_noise=false", "sim.shot_noise=false")
    clean = Simulator.from_config(quiet, input_power_w=budget.received_power_w).run().taps["z"]
    noise = float(band_power(noisy.taps["z"] - clean, 10e9, 0.0, s.receiver_bandwidth_hz).mean())
    measured_db = 10 * math.log10(signal / noise)
    assert measured_db == pytest.approx(budget.snr_coherent_db, abs=0.3)


# ------------------------------------------------------------------ exactness of shortcuts


def test_decimated_dechirp_equals_literal_chain(short_cfg):
    """Dechirping at 2 GS/s instead of 10 GS/s is exact but for the aliased spectral tails of
    the (time-limited) reference chirp: measured -115 dB (envelope) and -91 dB (iq, whose
    carrier term is dechirped into a full-amplitude chirp) below the range peak; bound -85 dB."""
    for detector in ("envelope", "iq"):
        base = ["sim.trials=2", "sim.pulses=2", "sim.dtype=float64", f"receiver.detector={detector}"]
        fast = Simulator.from_config(short_cfg(*base), input_power_w=1e-9).run().spectrum
        slow = Simulator.from_config(short_cfg(*base, "sim.decimate_dechirp=false"), input_power_w=1e-9).run().spectrum
        assert float((fast - slow).abs().max() / slow.abs().max()) ** 2 < 10 ** -8.5


def test_taps_do_not_change_the_result(short_cfg):
    plain = Simulator.from_config(short_cfg("sim.trials=3", "sim.pulses=2"), input_power_w=1e-10).run()
    tapped = Simulator.from_config(short_cfg("sim.trials=3", "sim.pulses=2", "sim.taps=[z,z_filt,mult,presum_fft]"),
                                   input_power_w=1e-10).run()
    torch.testing.assert_close(plain.spectrum, tapped.spectrum, rtol=0, atol=0)
    assert tapped.taps["presum_fft"].shape == (3, 2, plain.spectrum.shape[-1])
    assert tapped.taps["mult"].shape[:2] == (3, 2)


def test_batch_split_and_seed_reproducibility(short_cfg):
    base = ["sim.trials=5", "sim.pulses=3", "receiver.detector=iq"]
    one = Simulator.from_config(short_cfg(*base), input_power_w=1e-10)
    assert one.chunk_trials() == 5
    batched = one.run().spectrum
    chunked_sim = Simulator.from_config(short_cfg(*base, "sim.max_memory_gb=0.004"), input_power_w=1e-10)
    assert chunked_sim.chunk_trials() < 5
    torch.testing.assert_close(chunked_sim.run().spectrum, batched, rtol=1e-6, atol=1e-6 * float(batched.abs().max()))
    # looping over single trials gives the batch
    looped = torch.cat([one.run_chunk(range(i, i + 1))[0] for i in range(5)])
    torch.testing.assert_close(looped, batched, rtol=1e-6, atol=1e-6 * float(batched.abs().max()))
    again = Simulator.from_config(short_cfg(*base), input_power_w=1e-10).run().spectrum
    assert torch.equal(again, batched)
    other = Simulator.from_config(short_cfg(*base, "sim.seed=1"), input_power_w=1e-10).run().spectrum
    assert not torch.allclose(other, batched)


def test_per_trial_scenes_in_one_batch(short_cfg):
    cfg = short_cfg("sim.trials=3", "sim.pulses=1", "sim.thermal_noise=false", "sim.shot_noise=false",
                    "receiver.detector=iq")
    ranges = torch.tensor([on_bin_range_m(cfg, b) for b in (10.0, 10.0, 25.25)], dtype=torch.float64)
    out = Simulator.from_config(cfg, range_m=ranges, input_power_w=torch.tensor([1e-9, 2e-9, 4e-9])).run()
    assert torch.all((out.range_estimates_m - ranges).abs() < out.results["range_resolution_m"] / 20)
    peaks = out.spectrum.abs().max(-1).values
    torch.testing.assert_close(peaks[1] / peaks[0], torch.tensor(math.sqrt(2.0)), rtol=0.05, atol=0)


def test_float32_agrees_with_float64(short_cfg):
    base = ["sim.trials=4", "sim.pulses=2", "receiver.detector=envelope"]
    r32 = Simulator.from_config(short_cfg(*base), input_power_w=1e-9).run().results
    r64 = Simulator.from_config(short_cfg(*base, "sim.dtype=float64"), input_power_w=1e-9).run().results
    assert r32["output_snr_db"] == pytest.approx(r64["output_snr_db"], abs=0.01)
    assert r32["range_rmse_m"] == pytest.approx(r64["range_rmse_m"], abs=1e-3)
