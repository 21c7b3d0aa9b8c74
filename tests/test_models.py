"""Modulation models, the optional RF amplifier, per-stage exactness, and the GPU path."""

from __future__ import annotations

import math

import pytest
import torch
from scipy.integrate import quad

from torchladar.constants import BOLTZMANN_J_K, ROOM_TEMPERATURE_K
from torchladar.signal import Signal
from torchladar.simulator import Simulator
from torchladar.stages import IQDemodulator, MeanRemoval, Mixer
from torchladar.waveform import modulation_envelope

NOISE_FREE = ["sim.thermal_noise=false", "sim.shot_noise=false", "sim.trials=1", "sim.pulses=1", "sim.dtype=float64"]


def _first_harmonics(a: float, mod: str) -> tuple[float, float]:
    """c0, c1 of the field envelope e(theta) for m = cos(theta), by quadrature."""
    if mod == "field":
        env = lambda th: (1 + a * math.cos(th)) / math.sqrt(1 + a * a / 2)  # noqa: E731
    else:
        env = lambda th: math.sqrt(1 + a * math.cos(th))  # noqa: E731
    c0 = quad(env, 0, 2 * math.pi)[0] / (2 * math.pi)
    c1 = quad(lambda th: env(th) * math.cos(th), 0, 2 * math.pi)[0] / math.pi
    return c0, c1


@pytest.mark.parametrize("mod", ["field", "intensity"])
@pytest.mark.parametrize("a", [0.1, 0.5, 0.9])  # a = 1: sqrt(1 + cos) has a cusp; its FFT aliases
def test_modulation_envelope_harmonics_and_unit_power(mod, a):
    th = torch.arange(4096, dtype=torch.float64) * 2 * math.pi / 4096
    env = modulation_envelope(torch.cos(th), a, mod)
    spec = torch.fft.rfft(env) / 4096
    c0, c1 = _first_harmonics(a, mod)
    assert float(spec[0].real) == pytest.approx(c0, rel=1e-9)
    assert float(2 * spec[1].abs()) == pytest.approx(c1, rel=1e-9)
    assert float((env**2).mean()) == pytest.approx(1.0, rel=1e-12)  # unit mean power


def test_intensity_against_field_modulation_through_the_iq_receiver(short_cfg):
    """The I/Q receiver's peak power goes as c1^2. At a = 0.5 the carrier's dechirped chirp and
    the intensity envelope's 2nd harmonic interfere with the peak bin at the 0.3 % level."""
    a = 0.5
    peak = {}
    for mod in ("field", "intensity"):
        cfg = short_cfg(*NOISE_FREE, "receiver.detector=iq", f"system.modulation={mod}",
                        f"system.modulation_index={a}")
        peak[mod] = float(Simulator.from_config(cfg, input_power_w=1e-9).run().spectrum.abs().max() ** 2)
    expected = (_first_harmonics(a, "intensity")[1] / _first_harmonics(a, "field")[1]) ** 2
    assert peak["intensity"] / peak["field"] == pytest.approx(expected, rel=1e-2)


def test_rf_amplifier_scales_signal_and_adds_its_noise(short_cfg):
    quiet = short_cfg(*NOISE_FREE)
    # a 0 dB noise figure adds no noise, so both runs are noise-free
    loud = short_cfg(*NOISE_FREE, "system.rf_amplifier=true", "system.rf_amplifier_gain_db=30",
                     "system.rf_amplifier_noise_figure_db=0")
    y0 = Simulator.from_config(quiet, input_power_w=1e-9).run().spectrum
    y1 = Simulator.from_config(loud, input_power_w=1e-9).run().spectrum
    # the envelope detector is linear in amplitude: x sqrt(1000) in, x sqrt(1000) out
    torch.testing.assert_close(y1, y0 * math.sqrt(1000.0), rtol=1e-9, atol=1e-9 * float(y1.abs().max()))
    s = short_cfg("system.rf_amplifier=true", "system.rf_amplifier_noise_figure_db=5.5").system
    with_amp = Simulator.from_config(short_cfg("system.rf_amplifier=true"), input_power_w=1e-9).noise_psd_a2_hz
    without = Simulator.from_config(short_cfg(), input_power_w=1e-9).noise_psd_a2_hz
    added = (10 ** (s.rf_amplifier_noise_figure_db / 10) - 1) * BOLTZMANN_J_K * ROOM_TEMPERATURE_K / s.load_resistance_ohm
    assert float(with_amp - without) == pytest.approx(added, rel=1e-12)


def test_mixer_spectral_shift_equals_time_domain_product():
    n, fs = 4000, 4000.0
    g = torch.Generator().manual_seed(0)
    x = torch.randn(2, n, generator=g, dtype=torch.float64)
    t = torch.arange(n, dtype=torch.float64) / fs
    for f_up in (600.0, 600.5):  # whole bins (spectral path) and not (time-domain path)
        y = Mixer(f_up)(Signal.from_samples(x, fs)).samples()
        torch.testing.assert_close(y, x * torch.cos(2 * math.pi * f_up * t), rtol=0, atol=1e-11)


def test_iq_demodulator_recovers_the_complex_envelope():
    n, fs, f_if = 2000, 2000.0, 500.0
    t = torch.arange(n, dtype=torch.float64) / fs
    amp, phase = 0.7, 0.4
    x = amp * torch.cos(2 * math.pi * (f_if + 30) * t + phase)
    e = IQDemodulator(f_if, 400.0)(Signal.from_samples(x, fs)).samples()
    t2 = torch.arange(400, dtype=torch.float64) / 400.0
    expected = amp * torch.exp(1j * (2 * math.pi * 30 * t2 + phase))
    torch.testing.assert_close(e, expected, rtol=0, atol=1e-12)


@pytest.mark.parametrize("n, band, f0_bins, out", [
    (4000, (600, 1000), 900, (0, 2001)),       # the shift folds the band through DC and past Nyquist
    (4001, (1, 2001), 700, (100, 1900)),       # odd n, a band up to Nyquist
    (400000, (25600, 38400), 56000, (60000, 100000)),  # the thesis's BPF1 -> up-converter -> BPF2 bins
])
def test_band_shortcuts_equal_the_stages_they_replace(n, band, f0_bins, out):
    """Receiver.back_end_band's shortcuts: the up-converter computed on BPF1's band only, the I/Q
    demodulator from the band, and LPF1 + resampler as one step, each equal to the full stages."""
    from torchladar.stages import BandFilter, Resampler

    g = torch.Generator().manual_seed(1)
    ks, ke = band
    x = torch.zeros(2, n // 2 + 1, dtype=torch.complex128)
    x[:, ks:ke] = torch.randn(2, ke - ks, 2, generator=g, dtype=torch.float64).view(torch.complex128).squeeze(-1)
    if n % 2 == 0 and ke == n // 2 + 1:
        x[:, -1] = x[:, -1].real + 0j
    fs = float(n)
    sig = Signal.from_spectrum(x, n, fs, False)
    t = torch.arange(n, dtype=torch.float64) / fs
    mixer = Mixer(float(f0_bins))
    product = torch.fft.rfft(sig.samples() * torch.cos(2 * math.pi * f0_bins * t))[:, out[0]:out[1]]
    torch.testing.assert_close(mixer.band(x[:, ks:ke], ks, n, fs, *out), product, rtol=0, atol=1e-9)
    assert Mixer(f0_bins + 0.5).band(x[:, ks:ke], ks, n, fs, *out) is None  # not a whole bin
    iq = IQDemodulator(float((ks + ke) // 2), float(ke - ks))  # whole-bin IF at the band centre, half the band
    torch.testing.assert_close(iq.band(x[:, ks:ke], ks, n, fs).spectrum(), iq(sig).spectrum(), rtol=0, atol=1e-12)
    lpf, rs = BandFilter(0.0, fs / 20), Resampler(float(n // 8))  # n // 8 samples at the new rate
    torch.testing.assert_close(lpf.then_resample(sig, float(n // 8)).spectrum(), rs(lpf(sig)).spectrum(), rtol=0, atol=0)


def test_mean_removal_equals_subtracting_the_mean():
    x = torch.randn(3, 2, 101, dtype=torch.float64) + 5.0
    y = MeanRemoval()(Signal.from_samples(x, 1.0)).samples()
    torch.testing.assert_close(y, x - x.mean(-1, keepdim=True), rtol=0, atol=1e-12)


@pytest.mark.gpu
def test_cuda_matches_cpu(short_cfg):
    """Noise-free: the same numbers to float32 precision; with noise (different generators on
    the two devices): the same output SNR within Monte Carlo uncertainty."""
    for det in ("envelope", "iq"):
        base = [f"receiver.detector={det}", "sim.thermal_noise=false", "sim.shot_noise=false", "sim.trials=1", "sim.pulses=1"]
        cpu = Simulator.from_config(short_cfg(*base, "sim.device=cpu"), input_power_w=1e-9).run().spectrum
        gpu = Simulator.from_config(short_cfg(*base, "sim.device=cuda"), input_power_w=1e-9).run().spectrum
        torch.testing.assert_close(gpu, cpu, rtol=1e-4, atol=1e-4 * float(cpu.abs().max()))
        noisy = [f"receiver.detector={det}", "sim.trials=64", "sim.pulses=4"]
        r_cpu = Simulator.from_config(short_cfg(*noisy, "sim.device=cpu"), input_power_w=3e-10).run().results
        r_gpu = Simulator.from_config(short_cfg(*noisy, "sim.device=cuda"), input_power_w=3e-10).run().results
        assert r_gpu["device"].startswith("cuda")
        assert r_gpu["output_snr_db"] == pytest.approx(r_cpu["output_snr_db"], abs=1.0)
