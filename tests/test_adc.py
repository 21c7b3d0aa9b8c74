"""The ADC after LPF2 (receiver.adc_bits, docs/physics.md, section 7): the quantiser's rule and its
q^2/12, the quantisation noise per range bin in the sampled levels and the closed form, a 24-bit ADC
that changes nothing, clipping, the default chain unchanged, and the levels' refusals and auto."""

from __future__ import annotations

import pytest
import torch

from torchladar.app import compose
from torchladar.config import ConfigError
from torchladar.levels.auto import choose, exact_domain, uncovered_options
from torchladar.receiver import adc_rate_hz, adc_samples
from torchladar.signal import Signal
from torchladar.simulator import Simulator
from torchladar.stages import ADC

#: a 4 us chirp and a target 15 m past a gate at the transmitter: K = 42 range bins, n_adc = 86
SHORT = ["system.pulse_length_s=4e-6", "system.pri_s=1e-5", "scene.gate_m=0.001", "scene.range_m=15.13",
         "sim.plots=false"]
#: a weak return: the far bins hold the analogue noise, not the tone's sidelobes
WEAK = ["scene.input_power_dbm=-95"]


def run(*overrides: str):
    return Simulator.from_config(compose(SHORT + list(overrides))).run(progress=False)


def adc(bits: int, fs: float, rate=None) -> list[str]:
    return [f"receiver.adc_bits={bits}", f"receiver.adc_full_scale_a={fs!r}",
            f"receiver.adc_rate_hz={'null' if rate is None else repr(rate)}"]


def share(cfg, bits: int, fs: float, rate=None) -> float:
    """The predicted quantisation noise per bin after coherent integration: c*q^2/(12*n_adc*N)."""
    q = 2 * fs / 2**bits
    n_adc = adc_samples(cfg.system.pulse_length_s, cfg.system.lpf2_hz, rate)
    return (2 if cfg.receiver.detector == "iq" else 1) * q**2 / (12 * n_adc * cfg.sim.pulses)


# ------------------------------------------------------------------------------ the quantiser


def test_the_quantisation_error_of_a_busy_signal_is_uniform_with_variance_q2_over_12():
    stage = ADC(10, 1.0, 1.0)
    gen = torch.Generator().manual_seed(1)
    x = (torch.rand(1_000_000, generator=gen, dtype=torch.float64) * 2 - 1) * 0.9  # spans 922 steps, no clipping
    e = stage.quantise(x) - x
    q2 = stage.step**2
    # the estimate's relative spread: sqrt(1/80 - 1/144)*12/sqrt(n) = 0.09 %
    assert float(e.var()) / (q2 / 12) == pytest.approx(1.0, abs=5e-3)
    assert float(e.abs().max()) <= stage.step / 2 + 1e-15
    assert abs(float(e.mean())) < 5 * stage.step / (12**0.5 * 1000)


def test_the_quantiser_is_mid_tread_with_twos_complement_codes():
    stage = ADC(3, 1.0, 1.0)  # q = 0.25, codes -4..3: levels -1, -0.75, ..., 0.75
    x = torch.tensor([0.0, 0.1, 0.13, -0.13, 0.74, 0.9, 1.0, 5.0, -0.99, -1.0, -5.0], dtype=torch.float64)
    want = [0.0, 0.0, 0.25, -0.25, 0.75, 0.75, 0.75, 0.75, -1.0, -1.0, -1.0]
    assert stage.quantise(x).tolist() == want
    z = torch.complex(x, -x)
    y = stage.quantise(z)  # I and Q each
    assert y.real.tolist() == want and y.imag.tolist() == stage.quantise(-x).tolist()


def test_resampling_to_the_adc_rate_keeps_a_tones_bin_amplitude():
    n, fs = 1000, 1000.0
    t = torch.arange(n, dtype=torch.float64) / fs
    x = 0.3 * torch.cos(2 * torch.pi * 7 * t)  # bin 7, amplitude 0.3: |Y_7| = A/2 after / n
    y = ADC(24, 1.0, 40.0)(Signal.from_samples(x, fs))
    assert y.n == 40
    assert float(y.spectrum()[7].abs() / y.n) == pytest.approx(0.15, rel=1e-6)


@pytest.mark.parametrize("bad", [dict(bits=0), dict(bits=25), dict(full_scale=0.0)])
def test_the_stage_refuses_what_validation_refuses(bad):
    with pytest.raises(ValueError):
        ADC(**{**dict(bits=8, full_scale=1.0, sample_rate_hz=1.0), **bad})


def test_the_default_rate_is_the_beat_rate():
    cfg = compose(SHORT)
    T, f2 = cfg.system.pulse_length_s, cfg.system.lpf2_hz
    assert adc_samples(T, f2) == 86 and adc_rate_hz(T, f2) == pytest.approx(86 / 4e-6)
    assert adc_samples(T, f2, 9.99e7) == 400  # a rate is rounded to whole samples per pulse


# ------------------------------------------------------------------------------ the sampled levels


@pytest.mark.parametrize("level, receiver, bits, fs, trials, tol", [
    ("baseband", "iq", 8, 1.28e-5, 256, 0.25),  # q = 1e-7, the analogue rms of I or Q (1.05e-7)
    ("if", "envelope", 8, 2e-6, 128, 0.25),  # q = 1.6e-8, 1.3 times the analogue rms (1.2e-8)
])
def test_a_sampled_levels_far_bins_gain_the_predicted_quantisation_noise(level, receiver, bits, fs, trials, tol):
    """The same noise drawn with and without the ADC: the far bins' power grows by c*q^2/(12*n_adc*N)
    (the Monte Carlo error of the difference: 6 % of the share; seeds 0..3 gave 0.88 to 1.02 for I/Q)."""
    base = WEAK + [f"sim.fidelity={level}", f"receiver={receiver}", f"sim.trials={trials}"]
    ideal, quantised = run(*base), run(*base, *adc(bits, fs))
    predicted = share(compose(SHORT + base), bits, fs)
    added = quantised.results["noise_power"] - ideal.results["noise_power"]
    assert added / predicted == pytest.approx(1.0, abs=tol)


def band_limited_noise(over: int, rms: float, realisations: int = 4000, K: int = 42) -> torch.Tensor:
    """Complex white noise on the bins -K..K of ``n = (2K+2)*over`` samples (an LPF2 output at
    ``over`` times the beat rate), each of I and Q of rms ``rms``."""
    n = (2 * K + 2) * over
    gen = torch.Generator().manual_seed(0)
    spec = torch.zeros(realisations, n, dtype=torch.complex128)
    spec[:, :K + 1] = torch.view_as_complex(torch.randn(realisations, K + 1, 2, generator=gen, dtype=torch.float64))
    spec[:, -K:] = torch.view_as_complex(torch.randn(realisations, K, 2, generator=gen, dtype=torch.float64))
    x = torch.fft.ifft(spec)
    return x / x.real.std() * rms


@pytest.mark.parametrize("over, rms_steps, tol", [(1, 0.5, 0.03), (1, 1.0, 0.03), (4, 1.0, 0.05), (4, 4.0, 0.03)])
def test_the_quantisation_noise_per_bin_is_c_q2_over_12n_at_any_rate(over, rms_steps, tol):
    """``E|Q_k|^2 = 2*q^2/(12*n)`` for I/Q in the window's bins, at the beat rate and oversampled 4x
    (a quarter of the beat rate's share per bin): 4000 pulses, Monte Carlo error 0.8 %."""
    K = 42
    n = (2 * K + 2) * over
    stage = ADC(12, 1.0, 1.0)
    x = band_limited_noise(over, rms_steps * stage.step)
    e = stage.quantise(x) - x
    per_bin = (torch.fft.fft(e)[:, 1:K + 1] / n).abs().pow(2).mean()
    assert float(per_bin / (2 * stage.step**2 / (12 * n))) == pytest.approx(1.0, abs=tol)


def test_an_oversampled_signal_of_under_one_step_has_coloured_quantisation_noise():
    """At 4x the beat rate neighbouring samples are correlated: an rms of half a step leaves the error
    correlated too, 1.43x the white share in the window (the model's condition: rms >= q; 2q in the budget)."""
    stage = ADC(12, 1.0, 1.0)
    x = band_limited_noise(4, 0.5 * stage.step)
    e = stage.quantise(x) - x
    per_bin = (torch.fft.fft(e)[:, 1:43] / 344).abs().pow(2).mean()
    assert float(per_bin / (2 * stage.step**2 / (12 * 344))) > 1.3


@pytest.mark.parametrize("level, receiver", [("baseband", "iq"), ("if", "envelope"), ("if", "iq")])
def test_a_24_bit_adc_with_a_generous_full_scale_changes_nothing(level, receiver):
    base = [f"sim.fidelity={level}", f"receiver={receiver}", "sim.trials=2", "sim.dtype=float64"]
    ideal, quantised = run(*base), run(*base, *adc(24, 1e-3))
    y0, y1 = ideal.spectrum, quantised.spectrum
    assert float((y1 - y0).abs().max() / y0.abs().max()) < 1e-6
    k = int(y0.abs().mean(0).argmax())  # the tone's bin amplitude
    assert float(y1[:, k].abs().mean() / y0[:, k].abs().mean()) == pytest.approx(1.0, abs=1e-6)


def test_off_adds_no_stage_and_on_adds_one_after_lpf2():
    off = Simulator.from_config(compose(SHORT + ["sim.fidelity=baseband"]))
    assert "adc" not in off.level.receiver.back
    on = Simulator.from_config(compose(SHORT + ["sim.fidelity=baseband", *adc(12, 1e-3)]))
    names = list(on.level.receiver.back)
    assert names[-2:] == ["lpf2", "adc"]
    assert any(r["stage"] == "adc" and r["shape"][-1] == 86 for r in on.level.plan())


def test_clipping_lowers_the_output_snr_and_the_budget_refuses_it():
    """A strong tone (largest I or Q sample 5.6e-4 A at the ADC) into a 16-bit ADC of full scale 1.5e-4 A:
    the clipped tone's harmonics fill the far bins."""
    base = ["sim.fidelity=baseband", "receiver=iq", "sim.trials=4"]
    ideal, clipped = run(*base), run(*base, *adc(16, 1.5e-4))
    assert clipped.results["output_snr_db"] < ideal.results["output_snr_db"] - 3.0
    with pytest.raises(ConfigError, match=r"receiver\.adc_full_scale_a.*clips"):
        run("sim.fidelity=budget", "receiver=iq", *adc(16, 1.5e-4))


# ------------------------------------------------------------------------------ the closed form


def test_the_budget_adds_q2_over_12_per_bin_and_agrees_with_the_sampled_chain():
    base = WEAK + ["receiver=iq"]
    bits, fs = 8, 1.28e-5  # q = 1e-7, the analogue rms of I or Q: rms >= 2q fails ...
    with pytest.raises(ConfigError, match=r"receiver\.adc_bits.*below 2 steps"):
        run("sim.fidelity=budget", *base, *adc(bits, fs))
    bits = 10  # ... q = 2.5e-8, a quarter of it: the model holds
    ideal, quantised = run("sim.fidelity=budget", *base), run("sim.fidelity=budget", *base, *adc(bits, fs))
    predicted = share(compose(SHORT + base), bits, fs)
    added = quantised.results["noise_power"] - ideal.results["noise_power"]
    assert added == pytest.approx(predicted, rel=1e-9)
    assert quantised.results["output_snr_db"] < ideal.results["output_snr_db"]



def test_the_budget_refuses_a_quantiser_the_noise_does_not_dither():
    """The strong 4 us tone spans thousands of 8-bit steps of FS = 1e-3 A, but its noise (1e-7 A rms per I
    or Q) is under a tenth of q = 7.8e-6 A: the same error on every pulse, which integration keeps."""
    with pytest.raises(ConfigError, match=r"receiver\.adc_bits.*does not dither"):
        run("sim.fidelity=budget", "receiver=iq", *adc(8, 1e-3))


@pytest.mark.parametrize("level", ["passband", "baseband"])
def test_an_adc_whose_step_exceeds_every_sample_reads_zeros_and_says_so(level):
    """A 4-bit ADC of the default full scale (1e-6 A) on a -95 dBm return: every sample is under half a
    step, so every sample reads 0 and the far bins hold no power: the SNR is not measurable (it divided
    by zero), and the report says why."""
    from torchladar.report import report_text

    out = run(f"sim.fidelity={level}", "sim.trials=2", "sim.pulses=1", *WEAK, "receiver.adc_bits=4")
    r = out.results
    assert r["noise_power"] == 0 and float(out.spectrum.abs().max()) == 0
    assert r["output_snr"] is None and r["output_snr_db"] is None and r["output_snr_db_ci95"] == [None, None]
    assert r["detection_probability"] == 0
    assert "an ADC whose step exceeds every sample reads only zeros" in report_text(r)


# ------------------------------------------------------------------------------ refusals and auto


@pytest.mark.parametrize("level", ["beat", "rician"])
def test_beat_and_rician_refuse_an_adc(level):
    with pytest.raises(ConfigError, match=r"^receiver\.adc_bits = 12 is invalid for sim\.fidelity"):
        Simulator.from_config(compose(SHORT + [f"sim.fidelity={level}", *adc(12, 1e-3)]))


def test_auto_takes_only_a_sampled_chain_with_an_adc():
    cfg = compose(SHORT + ["receiver=iq", *adc(12, 1e-3)])
    assert "receiver.adc_bits" in uncovered_options(cfg)
    p = [1e-12]
    for level in ("beat", "budget"):
        assert "adc_bits" in exact_domain(level, cfg, p, False)
    assert exact_domain("baseband", cfg, p, False) is None
    level, why = choose(cfg, 1e-12)
    assert level == "baseband", why
    env = compose(SHORT + [*adc(12, 1e-3)])
    assert "adc_bits" in exact_domain("rician", env, p, False)
    assert choose(env, 1e-12)[0] in ("baseband", "if", "passband")


def test_the_adc_keys_are_inert_without_bits():
    cfg = compose(SHORT + ["receiver.adc_full_scale_a=0.5", "receiver.adc_rate_hz=1e8"])
    assert not [k for k in uncovered_options(cfg) if "adc" in k]
