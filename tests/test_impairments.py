"""Impairments (torchladar.impairments, docs/physics.md): target models, laser phase noise,
Doppler, turbulence and extinction, non-coherent integration; each one off is bitwise the
unimpaired run and draws nothing."""

from __future__ import annotations

import math

import pytest
import torch
from scipy import stats

from torchladar import budget as lb
from torchladar import impairments as imp
from torchladar.app import compose
from torchladar.config import ConfigError
from torchladar.constants import SPEED_OF_LIGHT_M_S as C
from torchladar.link_budget import LinkBudget
from torchladar.simulator import Simulator
from tools.targets_numbers import on_bin_range_m

QUIET = ["sim.thermal_noise=false", "sim.shot_noise=false", "sim.dtype=float64"]
LEVELS = ["passband", "if", "baseband", "beat"]


def run(cfg, **kw):
    return Simulator.from_config(cfg, **kw).run()


def bin_power_for_snr_w(snr_db: float, range_m: float, *overrides: str) -> float:
    """Input power giving a peak-bin SNR of ``snr_db`` (one pulse) by the closed form: S/N is
    linear in P_in (the shot noise of P_in is negligible beside the LO's)."""
    ref = make(*overrides, "sim.fidelity=budget", "sim.pulses=1", "impairments.target=none")
    snr0 = run(ref, range_m=range_m, input_power_w=1e-12).results["output_snr"]
    return 1e-12 * 10 ** (snr_db / 10) / snr0


def make(*overrides):
    return compose(["sim.plots=false", *overrides])


IQ1 = ["receiver.detector=iq", "sim.fidelity=beat", "sim.pulses=1"]


def peak_powers(out, range_m: float, cfg) -> tuple[torch.Tensor, float]:
    """Per-trial |Y|^2 at the true bin, and the mean noise power of the far bins."""
    from torchladar.estimation import GUARD_BINS

    k = cfg.system.chirp_bandwidth_hz / cfg.system.pulse_length_s
    kt = round(2 * k * (range_m - cfg.scene.gate_m) / C * cfg.system.pulse_length_s) - 1
    p = out.spectrum.abs() ** 2
    idx = torch.arange(p.shape[-1])
    far = (idx - kt).abs() > GUARD_BINS
    return p[:, kt].double(), float(p[:, far].mean())


# --------------------------------------------------------------------------- target models


def test_speckle_is_rayleigh_with_unit_power_and_ar1_correlation():
    g = imp.target_factor("speckle", range(3000), 4, seed=0, rho=0.6)
    a = g.abs().reshape(-1).numpy()
    assert stats.kstest(a, stats.rayleigh(scale=math.sqrt(0.5)).cdf).pvalue > 0.01
    assert float((g.abs() ** 2).mean()) == pytest.approx(1.0, abs=0.03)
    assert abs(complex((g * g).mean())) < 0.03  # circular
    lag1 = complex((g[:, 1:] * g[:, :-1].conj()).mean()).real
    assert lag1 == pytest.approx(0.6, abs=0.03)
    glint = imp.target_factor("glint", range(2000), 3, seed=0)
    assert torch.allclose(glint.abs(), torch.ones_like(glint.abs()))
    assert torch.equal(glint[:, 0], glint[:, 2])  # a static glint keeps its phase
    assert stats.kstest(torch.angle(glint[:, 0]).numpy(), stats.uniform(-math.pi, 2 * math.pi).cdf).pvalue > 0.01
    mix = imp.target_factor("mixture", range(3000), 2, seed=0, rician_k=4.0)
    assert float((mix.abs() ** 2).mean()) == pytest.approx(1.0, abs=0.03)
    assert stats.kstest(mix.abs().reshape(-1).numpy(), stats.rice(b=math.sqrt(2 * 4.0), scale=math.sqrt(0.5 / 5)).cdf
                        ).pvalue > 0.01


def test_speckle_end_to_end_amplitude_is_rayleigh(short_cfg):
    """Through the whole chain (beat level, I/Q, noise-free) the peak bin is |g| times the
    deterministic one."""
    base = [*QUIET, "receiver.detector=iq", "sim.fidelity=beat", "sim.pulses=1"]
    r = on_bin_range_m(short_cfg(), 12.0)
    ref = run(short_cfg(*base, "sim.trials=1"), range_m=r, input_power_w=1e-10).spectrum[0].abs()
    out = run(short_cfg(*base, "sim.trials=1500", "impairments.target=speckle"), range_m=r, input_power_w=1e-10)
    ratio = (out.spectrum.abs()[:, 11] / ref[11]).numpy()
    assert stats.kstest(ratio, stats.rayleigh(scale=math.sqrt(0.5)).cdf).pvalue > 0.01


@pytest.mark.parametrize("cnr_db", [20.0, 30.0])
def test_speckle_image_snr_saturates_near_one(cnr_db):
    """Eq. 2-8 from the per-trial peak powers; eq. 2-11: speckle saturates at SNR_sat = 1."""
    cfg = make(*IQ1, "sim.trials=3000", "impairments.target=speckle")
    r = on_bin_range_m(cfg, 173.0)
    out = run(cfg, range_m=r, input_power_w=bin_power_for_snr_w(cnr_db, r, *IQ1))
    p, n = peak_powers(out, r, cfg)
    snr = imp.image_snr_from_powers(p, n)
    c = 10 ** (cnr_db / 10)
    assert snr == pytest.approx(float(imp.image_snr_exact(c, "speckle")), rel=0.15)
    assert 0.85 < snr < 1.15
    assert float(lb.image_snr(c, 1.0)) == pytest.approx(1.0, abs=0.05)  # eq. 2-9's limit


def test_glint_image_snr_grows_with_cnr_as_eq_2_9():
    cfg = make(*IQ1, "sim.trials=3000", "impairments.target=glint")
    r = on_bin_range_m(cfg, 173.0)
    got = {}
    for cnr_db in (10.0, 20.0):
        out = run(cfg, range_m=r, input_power_w=bin_power_for_snr_w(cnr_db, r, *IQ1))
        p, n = peak_powers(out, r, cfg)
        got[cnr_db] = imp.image_snr_from_powers(p, n)
        c = 10 ** (cnr_db / 10)
        assert got[cnr_db] == pytest.approx(float(imp.image_snr_exact(c, "glint")), rel=0.15)
        assert got[cnr_db] == pytest.approx(float(lb.image_snr(c)), rel=0.2)  # eq. 2-9 with SNR_sat = inf
    assert 7 < got[20.0] / got[10.0] < 13  # ~CNR/2: ten times the CNR, ten times the image SNR


def test_pd_of_glint_and_speckle_follow_marcum_and_swerling_one():
    r = on_bin_range_m(make(), 173.0)
    p = bin_power_for_snr_w(12.0, r, *IQ1)
    s = 10 ** 1.2
    for target, theory in (("glint", imp.pd_glint(s, 1e-3)), ("speckle", imp.pd_speckle(s, 1e-3))):
        out = run(make(*IQ1, "sim.trials=1500", "receiver.detection_pfa=1e-3", f"impairments.target={target}"),
                  range_m=r, input_power_w=p)
        assert out.results["detection_probability"] == pytest.approx(float(theory), abs=0.05)
    # the closed form's speckle cell is Swerling I
    cf = run(make("receiver.detector=iq", "sim.fidelity=budget", "sim.pulses=1", "receiver.detection_pfa=1e-3",
                  "impairments.target=speckle"), range_m=r, input_power_w=p).results
    assert cf["detection_probability"] == pytest.approx(float(imp.pd_speckle(cf["output_snr"], 1e-3)), abs=0.01)


def test_coherent_integration_of_speckle(short_cfg):
    """Independent speckle averages down under coherent integration (E|mean g|^2 = 1/N); frozen
    speckle (rho = 1) does not; the closed form says the same."""
    assert imp.coherent_gain("speckle", 10, rho=0.0) == pytest.approx(0.1)
    assert imp.coherent_gain("speckle", 10, rho=1.0) == pytest.approx(1.0)
    base = [*QUIET, "receiver.detector=iq", "sim.fidelity=beat", "sim.pulses=8", "sim.trials=2000"]
    r = on_bin_range_m(short_cfg(), 12.0)
    ref = float(run(short_cfg(*base[:-1], "sim.trials=1"), range_m=r, input_power_w=1e-10).spectrum[0, 11].abs() ** 2)
    for rho, gain in ((0.0, 1 / 8), (0.8, imp.coherent_gain("speckle", 8, rho=0.8))):
        y = run(short_cfg(*base, "impairments.target=speckle", f"impairments.speckle_correlation={rho}"),
                range_m=r, input_power_w=1e-10).spectrum
        assert float((y[:, 11].abs() ** 2).mean()) / ref == pytest.approx(gain, rel=0.08)


@pytest.mark.parametrize("level", ["passband", "if"])
def test_a_fading_target_fades_its_return_and_not_the_lo_photocurrent(short_cfg, level):
    """The photoreceiver's output (the ``z`` tap) under speckle: its mean over the pulse is the LO's
    photocurrent resp*P_LO in every trial and pulse (the return's direct detection, resp*P_in*|g|**2,
    is 1e-6 of it here), while the return's IF term fades. (A former one-target path scaled the
    LO's term by the target's |g|**2 too: the DC then swung by the speckle's 0.1x to 4x.)"""
    cfg = short_cfg(*QUIET, f"sim.fidelity={level}", "sim.trials=3", "sim.pulses=4", "impairments.target=speckle",
                    "sim.taps=[z]")
    out = run(cfg, input_power_w=1e-9)
    s = cfg.system
    lo_a = s.responsivity_a_w * s.lo_power_w
    z = out.taps["z"]  # (trials, pulses, n)
    assert torch.allclose(z.mean(-1), torch.full(z.shape[:2], lo_a, dtype=z.dtype), rtol=1e-4, atol=0)
    peak = out.spectrum.abs().amax(-1)
    assert float(peak.max() / peak.min()) > 1.5  # the return itself fades from trial to trial


# --------------------------------------------------------------------------- laser phase noise


def test_if_line_is_lorentzian_of_twice_the_linewidth():
    """exp(j*dphi) for tau >> the coherence time, over records 200x the coherence time."""
    dnu, T, G = 5e3, 20e-3, 2**15
    d = imp.laser_phase_difference(range(64), 1, G, T, 10.0, 1.0, dnu, seed=3)[:, 0, :-1]
    x = torch.polar(torch.ones_like(d), d)
    fs = G / T
    psd = (torch.fft.fft(x).abs() ** 2).mean(0) / (G * fs)
    f = torch.fft.fftfreq(G, 1 / fs)
    band = lambda w: float(psd[f.abs() <= w].sum() * fs / G)  # noqa: E731
    # a Lorentzian of FWHM 2*dnu holds (2/pi)*atan(w/dnu) of its power within |f| <= w
    for w in (0.5 * dnu, dnu, 3 * dnu, 10 * dnu):
        assert band(w) == pytest.approx(2 / math.pi * math.atan(w / dnu), abs=0.02)
    half = psd[(f.abs() > 0.8 * dnu) & (f.abs() < 1.2 * dnu)].mean() / psd[f.abs() < 0.2 * dnu].mean()
    assert float(half) == pytest.approx(0.5, abs=0.07)  # half power at f = dnu: full width 2*dnu


@pytest.mark.parametrize("tau", [1e-7, 2e-6, 2e-5])
def test_residual_phase_variance_is_2_pi_linewidth_tau(tau):
    dnu = 5e3
    d = imp.laser_phase_difference(range(6000), 2, 64, 40e-6, tau, 100e-6, dnu, seed=1)
    for k in (0, 32, 64):
        assert float(d[:, 0, k].var()) == pytest.approx(2 * math.pi * dnu * tau, rel=0.06)
    # within a pulse, for tau > T the phase wanders as a Wiener process of twice the linewidth
    long = imp.laser_phase_difference(range(4000), 1, 64, 40e-6, 1e-3, 100e-6, dnu, seed=2)[:, 0]
    assert float((long[:, -1] - long[:, 0]).var()) == pytest.approx(2 * 2 * math.pi * dnu * 40e-6, rel=0.06)


def test_phase_noise_pulses_correlate_when_the_delay_spans_them():
    """600 km: tau = 4 ms = 40 PRIs, so pulse p's transmit phase and pulse p+40's ... each
    pulse-to-pulse change is 2 * 2*pi*dnu*PRI; for tau < PRI the pulses are independent."""
    dnu, pri = 5e3, 100e-6
    d = imp.laser_phase_difference(range(4000), 3, 16, 40e-6, 4.0e-3, pri, dnu, seed=4)
    step = d[:, 1, 0] - d[:, 0, 0]
    assert float(step.var()) == pytest.approx(2 * 2 * math.pi * dnu * pri, rel=0.06)
    short = imp.laser_phase_difference(range(4000), 2, 16, 40e-6, 1e-6, pri, dnu, seed=4)
    assert abs(float(torch.corrcoef(short[:, :, 0].T)[0, 1])) < 0.05


def test_phase_noise_broadens_the_iq_line_and_integration_remedy():
    """600 km, 5 kHz: the I/Q receiver's coherent integration of 10 pulses loses most of the
    signal (the IF phase changes by ~2.5 rad rms pulse to pulse); non-coherent integration keeps
    the pulse power (less the in-pulse broadening)."""
    base = [*QUIET, "receiver.detector=iq", "sim.fidelity=beat", "sim.pulses=10", "sim.trials=16"]
    clean = run(make(*base[:-1], "sim.trials=1")).spectrum.abs().max() ** 2
    coh = run(make(*base, "impairments.laser_linewidth_hz=5e3")).spectrum.abs().max(-1).values ** 2
    non = run(make(*base, "impairments.laser_linewidth_hz=5e3", "receiver.integration=noncoherent",
                   "receiver.estimator=parabolic")).spectrum.abs().max(-1).values ** 2
    assert float(coh.mean() / clean) < 0.3
    assert 0.5 < float(non.mean() / clean) < 1.0


def test_phase_noise_cancels_in_the_envelope_receiver(short_cfg):
    base = [*QUIET, "sim.fidelity=baseband", "sim.pulses=3", "sim.trials=2"]
    ref = run(short_cfg(*base)).spectrum
    pn = run(short_cfg(*base, "impairments.laser_linewidth_hz=5e3")).spectrum
    assert float((pn - ref).abs().max() / ref.abs().max()) < 1e-3


@pytest.mark.parametrize("detector", ["iq", "envelope"])
def test_levels_agree_sample_by_sample_with_impairments(short_cfg, detector):
    """Same per-trial draws in every level: with speckle, phase noise and Doppler the levels
    agree as closely as without (tests/test_levels.py). (At 2e4 Hz the in-pulse phase variance
    is ~1 rad^2; at 2e5 Hz the Lorentzian wings of the carrier's dechirped chirp, which the beat
    level leaves out, reach the range window at ~3e-3 of the peak.)"""
    on = [*QUIET, f"receiver.detector={detector}", "sim.trials=2", "sim.pulses=3", "impairments.target=mixture",
          "impairments.rician_k=2", "impairments.speckle_correlation=0.5", "impairments.laser_linewidth_hz=2e4",
          "impairments.target_velocity_m_s=0.2"]
    r = on_bin_range_m(short_cfg(), 12.3)
    pb = run(short_cfg(*on), range_m=r, input_power_w=1e-9).spectrum
    bounds = {"if": 1e-3, "baseband": 5e-3, "beat": 3e-2 if detector == "envelope" else 3e-3}
    for level, bound in bounds.items():
        other = run(short_cfg(*on, f"sim.fidelity={level}"), range_m=r, input_power_w=1e-9).spectrum
        if detector == "envelope" and level == "beat":  # the beat envelope model keeps |g| only: no laser phase
            assert float(((other.abs() - pb.abs()).abs().max()) / pb.abs().max()) < bound
        else:
            assert float((other - pb).abs().max() / pb.abs().max()) < bound, level


# ------------------------------------------------------------------------------------ Doppler


@pytest.mark.parametrize("level", LEVELS + ["budget"])
def test_doppler_moves_the_iq_beat_and_not_the_envelope(short_cfg, level):
    """Range-Doppler coupling: the I/Q beat moves by f_D = -2*v/lambda (range offset c*f_D/(2k));
    the envelope's beat does not move while the shifted IF stays inside BPF1 and BPF2."""
    f_d = 2.3 / 4e-6  # 2.3 bins up: an approaching target (eq. 2-5), v < 0
    v = -f_d * 1319e-9 / 2
    assert imp.doppler_shift_hz(imp.range_rate_m_s(v, 0.0), 1319e-9) == pytest.approx(f_d)
    k = 260e6 / 4e-6
    r = on_bin_range_m(short_cfg(), 12.3)
    for det, shift in (("iq", C * f_d / (2 * k)), ("envelope", 0.0)):
        base = [*QUIET, f"receiver.detector={det}", "sim.trials=1", "sim.pulses=1", f"sim.fidelity={level}",
                "receiver.estimator=zoom"]
        still = run(short_cfg(*base), range_m=r, input_power_w=1e-9).range_estimates_m
        moving = run(short_cfg(*base, f"impairments.target_velocity_m_s={v}"), range_m=r,
                     input_power_w=1e-9).range_estimates_m
        assert float(moving - still) == pytest.approx(shift, abs=0.02 * C / (2 * 260e6)), det
    # the platform's velocity toward the target is the same range rate with the other sign
    assert imp.range_rate_m_s(0.0, -v) == imp.range_rate_m_s(v, 0.0)


def test_doppler_pulse_phase_is_the_coherent_integration_loss(short_cfg):
    """f_D*PRI = 1/4 cycle: four pulses' phases cancel under coherent integration (iq); the
    envelope keeps them."""
    pri = 10e-6
    f_d = 2.0 / 4e-6 + 0.25 / pri  # two bins plus a quarter cycle per PRI
    v = -f_d * 1319e-9 / 2
    for det, expect in (("iq", abs(complex(imp.pulse_doppler_phase(f_d, 4, pri).mean()))), ("envelope", 1.0)):
        base = [*QUIET, f"receiver.detector={det}", "sim.trials=1", "sim.fidelity=beat"]
        one = run(short_cfg(*base, "sim.pulses=1", f"impairments.target_velocity_m_s={v}")).spectrum.abs().max()
        four = run(short_cfg(*base, "sim.pulses=4", f"impairments.target_velocity_m_s={v}")).spectrum.abs().max()
        assert float(four / one) == pytest.approx(expect, abs=1e-6)
    assert expect == 1.0 and abs(complex(imp.pulse_doppler_phase(f_d, 4, pri).mean())) < 1e-9


# ------------------------------------------------------------------------- atmosphere


def test_turbulence_efficiency_limits_and_where_it_enters(short_cfg):
    assert float(imp.turbulence_efficiency(0.0)) == 1.0
    assert float(imp.turbulence_efficiency(0.01)) == pytest.approx(1.0, abs=1e-3)
    assert float(imp.turbulence_efficiency(100.0)) == pytest.approx(100.0**-2, rel=0.02)  # (r0/D)^2
    eta = float(imp.turbulence_efficiency(1.0 / 0.25))
    plain = LinkBudget.from_config(*(lambda c: (c.system, c.scene, c.budget))(short_cfg()), 10)
    c = short_cfg("scene.fried_parameter_m=0.25")
    turb = LinkBudget.from_config(c.system, c.scene, c.budget, 10)
    assert turb.turbulence_efficiency == pytest.approx(eta)
    assert turb.snr_coherent_db - plain.snr_coherent_db == pytest.approx(10 * math.log10(eta), abs=1e-9)
    assert turb.received_power_w == plain.received_power_w  # the power arrives; it does not mix
    for level in ("if", "beat", "budget", "passband"):
        base = [*QUIET, "receiver.detector=iq", "sim.trials=1", "sim.pulses=1", f"sim.fidelity={level}"]
        s0 = run(short_cfg(*base), input_power_w=1e-10).results["signal_power"]
        s1 = run(short_cfg(*base, "scene.fried_parameter_m=0.25"), input_power_w=1e-10).results["signal_power"]
        # beat and budget have no direct-detection term; in the others it is not scaled (~1e-5)
        assert s1 / s0 == pytest.approx(eta, rel=1e-9 if level in ("beat", "budget") else 1e-4), level


def test_extinction_reaches_the_time_domain_through_the_link_budget(cfg):
    """The simulation's power is the link budget's received power, extinction included."""
    alpha = 1e-6
    plain = run(cfg("sim.fidelity=budget", "receiver.detector=iq"))
    ext = run(cfg("sim.fidelity=budget", "receiver.detector=iq", f"scene.extinction_per_m={alpha}"))
    ratio = math.exp(-2 * alpha * 600e3)
    assert ext.results["input_power_w"] / plain.results["input_power_w"] == pytest.approx(ratio, rel=1e-12)
    excess = lambda r: r["signal_power"] - r["noise_power"]  # noqa: E731
    assert excess(ext.results) / excess(plain.results) == pytest.approx(ratio, rel=1e-6)


# ------------------------------------------------------------------------ switched off / plumbing


OFF = ["impairments.rician_k=7", "impairments.speckle_correlation=0.9", "impairments.phase_noise_grid=64",
       "impairments.target_velocity_m_s=0.3", "impairments.platform_velocity_m_s=0.3"]  # range rate 0


@pytest.mark.parametrize("level", LEVELS + ["budget"])
@pytest.mark.parametrize("detector", ["envelope", "iq"])
def test_switched_off_is_bitwise_the_unimpaired_run_and_draws_nothing(short_cfg, monkeypatch, level, detector):
    base = [f"receiver.detector={detector}", f"sim.fidelity={level}", "sim.trials=3", "sim.pulses=2"]
    ref = run(short_cfg(*base), input_power_w=1e-11)

    def boom(*args, **kwargs):
        raise AssertionError("an impairment that is off drew random numbers")

    monkeypatch.setattr(imp, "randn_per_trial", boom)
    off = run(short_cfg(*base, *OFF), input_power_w=1e-11)
    assert torch.equal(off.spectrum, ref.spectrum)
    assert torch.equal(off.range_estimates_m, ref.range_estimates_m)
    assert off.results["output_snr"] == ref.results["output_snr"]


def test_noise_free_random_impairment_runs_every_trial(short_cfg):
    out = run(short_cfg(*QUIET, "sim.trials=4", "sim.pulses=1", "sim.fidelity=beat", "receiver.detector=iq",
                        "impairments.target=speckle"), input_power_w=1e-10)
    peaks = out.spectrum.abs().max(-1).values
    assert len(set(peaks.tolist())) == 4  # each trial its own speckle, though there is no noise


def _noncoherent_threshold_by_bisection(pfa: float, pulses: int) -> float:
    """The threshold as torchladar found it before scipy's inverse: bisection of torch's
    regularised upper incomplete gamma, Q(N, N*eta) = Pfa."""
    n = torch.tensor(float(pulses), dtype=torch.float64)
    lo, hi = 0.0, -math.log(pfa) + 1.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if float(torch.special.gammaincc(n, n * mid)) > pfa else (lo, mid)
    return 0.5 * (lo + hi)


@pytest.mark.parametrize("pulses", [1, 2, 3, 10, 30, 1000])
@pytest.mark.parametrize("pfa", [0.1, 1e-3, 1e-6, 1e-9])
def test_noncoherent_threshold_is_the_inverse_incomplete_gamma(pfa, pulses):
    eta = imp.noncoherent_threshold_factor(pfa, pulses)
    assert eta == pytest.approx(_noncoherent_threshold_by_bisection(pfa, pulses), rel=1e-9)
    # the mean of N unit-mean exponential powers is Gamma(N, scale 1/N): its survival at eta is Pfa
    assert stats.gamma.sf(eta, pulses, scale=1 / pulses) == pytest.approx(pfa, rel=1e-9)
    assert (eta < -math.log(pfa)) == (pulses > 1)


def test_noncoherent_one_pulse_is_the_magnitude_of_coherent(short_cfg):
    base = ["sim.trials=3", "sim.pulses=1", "receiver.estimator=parabolic", "sim.fidelity=baseband"]
    coh = run(short_cfg(*base), input_power_w=1e-10)
    non = run(short_cfg(*base, "receiver.integration=noncoherent"), input_power_w=1e-10)
    torch.testing.assert_close(non.spectrum.real, coh.spectrum.abs())
    assert torch.equal(non.spectrum.imag, torch.zeros_like(non.spectrum.imag))
    assert torch.equal(non.range_estimates_m, coh.range_estimates_m)


@pytest.mark.parametrize("override,key", [
    ("impairments.target=lambertian", "impairments.target"),
    ("impairments.speckle_correlation=1.5", "impairments.speckle_correlation"),
    ("impairments.rician_k=-1", "impairments.rician_k"),
    ("impairments.laser_linewidth_hz=-5", "impairments.laser_linewidth_hz"),
    ("impairments.phase_noise_grid=4", "impairments.phase_noise_grid"),
    ("scene.fried_parameter_m=0", "scene.fried_parameter_m"),
    ("receiver.integration=sometimes", "receiver.integration"),
    ("receiver.integration=noncoherent", "receiver.integration"),  # needs the parabolic estimator
    ("impairments.target_velocity_m_s=400", "impairments.target_velocity_m_s"),  # IF out of BPF1
    ("impairments.target_velocity_m_s=5 receiver.detector=iq", "impairments.target_velocity_m_s"),  # out of window
    ("impairments.target=speckle sim.fidelity=auto", "sim.fidelity"),
    ("impairments.laser_linewidth_hz=5e3 sim.fidelity=budget", "sim.fidelity"),
    ("experiment.impairment=rain", "experiment.impairment"),
])
def test_bad_impairment_values_are_rejected_naming_the_key(override, key):
    with pytest.raises(ConfigError) as err:
        Simulator.from_config(compose(override.split()))
    assert str(err.value).startswith(key + " = "), str(err.value)


# ---------------------------------------------------------------------------- configs, experiments


@pytest.mark.parametrize("name", ["speckle", "phase_noise", "doppler", "turbulence"])
def test_impairment_experiments_compose_and_validate(name):
    from torchladar.validation import validate

    cfg = compose([f"experiment=impairment_{name}", "impairments=none"])
    validate(cfg)
    assert cfg.experiment.name == "impairments" and cfg.experiment.impairment == name


def test_doppler_experiment_writes_csv_figure_and_numbers(tmp_path):
    from torchladar.experiments import run_experiment

    cfg = compose(["experiment=impairment_doppler", "experiment.velocities_m_s=[-1e-3,0.0,3e-4]"])
    res = run_experiment(cfg, tmp_path, echo=lambda *_: None)
    assert (tmp_path / "physics_doppler.csv").exists() and (tmp_path / "physics_doppler.png").exists()
    for row in res["points"]:
        assert row["range_offset_m"] == pytest.approx(row["range_offset_theory_m"], abs=5e-4)
        assert row["integration_gain"] == pytest.approx(row["integration_gain_theory"], abs=5e-3)
    assert res["velocity_for_10cm_offset_m_s"] == pytest.approx(2.86e-3, rel=0.01)


@pytest.mark.slow
@pytest.mark.parametrize("name,extra", [
    ("speckle", ["experiment.snrs_db=[10.0,20.0]", "experiment.trials_per_point=16"]),
    ("phase_noise", ["experiment.ranges_m=[10e3]", "experiment.trials_per_point=8"]),
    ("turbulence", ["experiment.d_over_r0=[0.0,1.0]", "experiment.trials_per_point=8"]),
])
def test_impairment_experiments_run_small(tmp_path, name, extra):
    from torchladar.experiments import run_experiment

    res = run_experiment(compose([f"experiment=impairment_{name}", *extra]), tmp_path, echo=lambda *_: None)
    assert (tmp_path / f"physics_{name}.csv").exists() and (tmp_path / f"physics_{name}.png").exists()
    assert res["impairment"] == name and res["points"]


def test_auto_sees_the_turbulence_loss_in_the_scene_cnr(cfg):
    """auto picks a level for the CNR that mixes: eq. 3-19's CNR times the mixing efficiency."""
    from torchladar.levels.auto import scene_cnr_db

    clear = scene_cnr_db(cfg(), 1e-12)
    turbulent = cfg("scene.fried_parameter_m=0.1")
    eta = imp.mixing_efficiency(turbulent.system, turbulent.scene)
    assert eta < 0.1
    assert scene_cnr_db(turbulent, 1e-12) == pytest.approx(clear + 10 * math.log10(eta), abs=1e-9)
