"""Gradients: gradcheck of every stage, the waveform, the square law, the filters, the read-outs
and the levels (float64, small sizes), and gradient-descent range fits (docs/ml.md)."""

from __future__ import annotations

import math

import pytest
import torch
from torch.autograd import gradcheck

from torchladar import differentiable as D
from torchladar.constants import SPEED_OF_LIGHT_M_S as C
from torchladar.estimation import crlb_range_m, estimate_range_m
from torchladar.filters import MaskFilter, apply_mask, band_mask, frequency_grid_hz
from torchladar.photodetector import lo_field, photodiode_noise_psd_a2_hz, received_field, square_law
from torchladar.scene import Scene
from torchladar.signal import Signal
from torchladar.stages import (
    BandFilter, CoherentIntegration, Dechirp, Gain, IQDemodulator, LinearDetector, MeanRemoval, Mixer,
    RangeSpectrum, Resampler,
)
from torchladar.waveform import analytic_chirp, chirp, modulation_envelope

F64, C128 = torch.float64, torch.complex128
N, FS = 64, 64.0  # 1 Hz bins


pytestmark = pytest.mark.usefixtures("one_thread")  # conftest.py


def rand(*shape, complex_=False, seed=0):
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(*shape, 2 if complex_ else 1, dtype=F64, generator=g)
    x = torch.view_as_complex(x) if complex_ else x[..., 0]
    return x.requires_grad_(True)


def through(stage, sample_rate_hz=FS, out="samples"):
    """The stage as a tensor -> tensor function (Signal in, samples or the stage's tensor out)."""
    def f(x):
        y = stage(Signal.from_samples(x, sample_rate_hz))
        if not isinstance(y, Signal):
            return y
        return y.samples() if out == "samples" else y.spectrum()
    return f


# ----------------------------------------------------------------------------------- stages


@pytest.mark.parametrize("shape", ["brickwall", "butterworth"])
@pytest.mark.parametrize("complex_", [False, True])
def test_band_filter_gradcheck(shape, complex_):
    for low, high in ((0.0, 10.0), (5.0, 20.0)):
        assert gradcheck(through(BandFilter(low, high, shape, order=4)), (rand(2, N, complex_=complex_),))


@pytest.mark.parametrize("complex_", [False, True])
def test_mask_filter_module_gradcheck(complex_):
    f = MaskFilter(3.0, 17.0, "butterworth", order=3)
    assert gradcheck(lambda x: f(x, FS), (rand(2, N, complex_=complex_),))


def test_butterworth_mask_gradcheck_wrt_edges():
    """The functional mask is differentiable in its edges (MaskFilter stores them as floats)."""
    f = frequency_grid_hz(N, FS, onesided=True)[1:]  # f > 0: see the next test for f = 0
    x = rand(2, N)
    lo = torch.tensor(6.0, dtype=F64, requires_grad=True)
    hi = torch.tensor(18.0, dtype=F64, requires_grad=True)
    assert gradcheck(lambda lo, hi: band_mask(f, lo, hi, "butterworth", 4), (lo, hi))
    full = frequency_grid_hz(N, FS, onesided=True)
    assert gradcheck(lambda hi: apply_mask(x.detach(), band_mask(full, 0.0, hi, "butterworth", 4)), (hi,))


def test_butterworth_low_edge_gradient_finite_on_a_grid_with_dc():
    f = frequency_grid_hz(N, FS, onesided=True)  # holds f = 0, as every FFT grid does
    lo = torch.tensor(6.0, dtype=F64, requires_grad=True)
    (g,) = torch.autograd.grad(band_mask(f, lo, 18.0, "butterworth", 4).sum(), lo)
    assert torch.isfinite(g)


def test_butterworth_bandpass_gradcheck_wrt_frequency():
    f = torch.linspace(0.0, 30.0, 9, dtype=F64, requires_grad=True)  # through DC and the low edge
    assert gradcheck(lambda f: band_mask(f, 6.0, 18.0, "butterworth", 4), (f,))
    lo = torch.tensor(6.0, dtype=F64, requires_grad=True)
    assert gradcheck(lambda lo: band_mask(f.detach(), lo, 18.0, "butterworth", 4), (lo,))


def test_lowpass_gradcheck_wrt_frequency():
    f = torch.linspace(0.0, 30.0, 9, dtype=F64, requires_grad=True)
    assert gradcheck(lambda f: band_mask(f, 0.0, 18.0, "butterworth", 4), (f,))


def test_gain_gradcheck():
    assert gradcheck(through(Gain(20.0)), (rand(2, N),))


@pytest.mark.parametrize("freq_hz", [8.0, 8.37, 70.0])  # whole bins (spectrum path), off-bin (samples), past Nyquist
def test_mixer_gradcheck(freq_hz):
    assert gradcheck(through(Mixer(freq_hz)), (rand(2, N),))


def test_linear_detector_gradcheck_away_from_zero():
    """|x| is differentiable except at x = 0 (gradient 0 there, by PyTorch's convention)."""
    x = rand(2, N)
    x = (x.detach().sign() * (x.detach().abs() + 0.1)).requires_grad_(True)
    assert gradcheck(through(LinearDetector()), (x,))
    z = torch.zeros(3, dtype=F64, requires_grad=True)
    (g,) = torch.autograd.grad(LinearDetector()(Signal.from_samples(z, FS)).samples().sum(), z)
    assert torch.equal(g, torch.zeros(3, dtype=F64))  # the subgradient PyTorch picks at the kink


@pytest.mark.parametrize("complex_", [False, True])
def test_resampler_gradcheck(complex_):
    assert gradcheck(through(Resampler(32.0)), (rand(2, N, complex_=complex_),))
    assert gradcheck(through(Resampler(128.0)), (rand(2, N, complex_=complex_),))


@pytest.mark.parametrize("complex_", [False, True])
def test_mean_removal_gradcheck(complex_):
    assert gradcheck(through(MeanRemoval()), (rand(2, N, complex_=complex_),))


@pytest.mark.parametrize("if_hz", [16.0, 16.3])  # whole bins (spectrum path) and the samples path
def test_iq_demodulator_gradcheck(if_hz):
    stage = IQDemodulator(if_hz, 32.0 if if_hz == 16.0 else FS)
    assert gradcheck(through(stage), (rand(2, N),))


@pytest.mark.parametrize("analytic", [False, True])
def test_dechirp_gradcheck(analytic):
    stage = Dechirp(start_hz=2.0, rate_hz_s=8.0, duration_s=0.8, analytic=analytic)
    assert gradcheck(through(stage), (rand(2, N, complex_=analytic),))


def test_range_spectrum_and_integration_gradcheck():
    rs = RangeSpectrum(10.0)
    assert gradcheck(lambda x: rs(Signal.from_samples(x, FS)), (rand(2, 3, N, complex_=True),))
    assert gradcheck(lambda x: rs(Signal.from_samples(x, FS)), (rand(2, 3, N),))
    assert gradcheck(CoherentIntegration(), (rand(2, 3, 10, complex_=True),))
    assert gradcheck(CoherentIntegration(), (rand(2, 1, 10, complex_=True),))


# ------------------------------------------------------------------------ waveform, photodetector


def test_chirp_gradcheck_wrt_delay():
    """m(t - dtau) in the delay (in ns, so gradcheck's step is 1e-15 s): the wrapped float64 phase
    differentiates like the unwrapped one; the on/off gate is a step (zero gradient)."""
    t = torch.linspace(0.1e-6, 3.9e-6, 57, dtype=F64)
    args = dict(start_hz=100e6, rate_hz_s=6.5e13, duration_s=4e-6)
    d = torch.tensor([3.3], dtype=F64, requires_grad=True)
    assert gradcheck(lambda d: chirp(t - d * 1e-9, **args), (d,))
    assert gradcheck(lambda d: analytic_chirp(t - d * 1e-9, **args), (d,))


def test_modulation_envelope_gradcheck():
    m = torch.linspace(-0.9, 0.9, 11, dtype=F64, requires_grad=True)
    assert gradcheck(lambda m: modulation_envelope(m, 0.9, "field"), (m,))
    assert gradcheck(lambda m: modulation_envelope(m, 0.9, "intensity"), (m,))
    a = torch.tensor([0.7], dtype=F64, requires_grad=True)  # the index, as a per-trial tensor
    assert gradcheck(lambda a: modulation_envelope(m.detach(), a, "field"), (a,))
    assert gradcheck(lambda a: modulation_envelope(m.detach(), a, "intensity"), (a,))


def test_square_law_and_fields_gradcheck():
    t = torch.linspace(0, 4e-9, 41, dtype=F64)
    e_r, e_lo = rand(41, seed=1), rand(41, seed=2)
    assert gradcheck(lambda a, b: square_law(a, b, 0.7, 0.3), (e_r, e_lo))
    env = rand(41, seed=3)
    p = torch.tensor(2.0, dtype=F64, requires_grad=True)
    d = torch.tensor(0.2, dtype=F64, requires_grad=True)  # ns
    assert gradcheck(lambda env, p, d: received_field(t, env, p, 2e9, d * 1e-9, 0.4), (env, p, d))
    lo = torch.tensor(1.0, dtype=F64, requires_grad=True)  # mW
    assert gradcheck(lambda lo: lo_field(t, lo * 1e-3, 2e9, 600e6), (lo,))


def test_noise_psd_gradcheck():
    p = torch.tensor([1.0, 3.0], dtype=F64, requires_grad=True)  # in uW
    lo = torch.tensor(1.0, dtype=F64, requires_grad=True)  # in mW
    assert gradcheck(lambda p, lo: photodiode_noise_psd_a2_hz(0.7, 2.4e-11, lo * 1e-3, p * 1e-6, 1e-9) * 1e22, (p, lo))


# --------------------------------------------------------------------------------- read-outs


def tone_spectrum(pos: float, K: int = 24, n: int = 64, phase: float = 0.3) -> torch.Tensor:
    t = torch.arange(n, dtype=F64)
    x = torch.exp(1j * (2 * math.pi * (pos + 1) * t / n + phase))
    return torch.fft.fft(x)[1:K + 1] / n


def test_soft_peak_gradcheck():
    y = (tone_spectrum(9.3) + 0.05 * rand(24, complex_=True, seed=4).detach()).requires_grad_(True)
    for refine in (None, "candan"):
        for temp in (0.3, 3.0):
            assert gradcheck(lambda y: D.soft_peak_bins(y, temp, refine, 64), (y,))


def test_soft_peak_matches_candan_at_low_temperature():
    for pos in (5.0, 9.3, 12.5, 17.81):
        y = tone_spectrum(pos)
        assert float(D.soft_peak_bins(y, 0.3, "candan", 64)) == pytest.approx(pos, abs=0.01)
        assert abs(float(D.soft_peak_bins(y, 0.3, None, 64)) - pos) <= 0.5  # plain soft argmax: quantised


def test_soft_peak_and_smoothed_power_refuse_degenerate_arguments():
    """A zero temperature, no bins or a zero smoothing width was a silent NaN (or a ZeroDivisionError);
    a spectrum of zeros has no peak and reads as the window's centre."""
    y = tone_spectrum(9.3)
    for bad in (lambda: D.soft_peak_bins(y, 0.0), lambda: D.soft_peak_bins(y[:0], 1.0),
                lambda: D.smoothed_power(y, 0), lambda: D.smoothed_power(y, 64, oversample=0),
                lambda: D.smoothed_power(y, 64, width_bins=0.0)):
        with pytest.raises(ValueError, match="invalid"):
            bad()
    assert float(D.soft_peak_bins(torch.zeros(24, dtype=torch.complex128), 1.0, None)) == pytest.approx(11.5)


def test_the_losses_of_a_spectrum_of_zeros_are_finite():
    """coherent_loss was 0/0 and smoothed_power(_loss) p/0 for a spectrum of zeros (NaN, and NaN
    gradients in a training step): no overlap is a loss of 1, no peak a uniform picture."""
    y, zero = tone_spectrum(9.3), torch.zeros(24, dtype=torch.complex128)
    assert float(D.coherent_loss(zero, y)) == 1.0 and float(D.coherent_loss(y, zero)) == 1.0
    assert float(D.coherent_loss(y, y)) == pytest.approx(0.0, abs=1e-12)
    flat = D.smoothed_power(zero, 64)
    inner = flat[..., 24:-24]  # uniform away from the smoothing's edges (24 fine bins: 4 widths)
    torch.testing.assert_close(inner, torch.full_like(inner, 1 / flat.shape[-1]), rtol=1e-12, atol=0)
    x = zero.clone().requires_grad_(True)
    loss = D.smoothed_power_loss(x, y, 64) + D.coherent_loss(x, y)
    loss.backward()
    assert math.isfinite(float(loss.detach())) and torch.isfinite(torch.view_as_real(x.grad)).all()


def test_classical_estimator_is_piecewise_differentiable():
    """estimate_range_m (candan) is smooth in Y while the peak bin stays put: gradcheck passes
    there. Its argmax makes it jump when the peak bin changes; the soft read-out does not."""
    y = (tone_spectrum(9.3) + 0.02 * rand(24, complex_=True, seed=5).detach()).requires_grad_(True)
    assert gradcheck(lambda y: estimate_range_m(y.unsqueeze(0), 1, 1.0, 1.0, 0.0, "candan", 64), (y,))
    snr = torch.tensor([3.0, 30.0], dtype=F64, requires_grad=True)
    assert gradcheck(lambda s: crlb_range_m(s, 0.58), (snr,))


# ------------------------------------------------------------------------------------ levels

SHORT = ["system.pulse_length_s=4e-6", "system.pri_s=10e-6", "scene.gate_m=599990", "sim.plots=false"]
RANGES = torch.tensor([600000.0, 600001.37], dtype=F64)
POWERS = torch.tensor([1e-11, 3e-11], dtype=F64)
LEVEL_TAPS = {("beat", "iq"): ("mult", "presum_fft"), ("beat", "envelope"): ("mult",),
              ("baseband", "iq"): ("iq", "mult", "presum_fft"), ("baseband", "envelope"): ("rect_z3gbp", "mult"),
              ("passband", "iq"): ("z_filt", "iq", "mult"),
              ("passband", "envelope"): ("z3g_filt", "rect_z3gbp", "mult"),
              ("if", "iq"): ("z", "mult")}


def level_fn(cfg, taps, params=(), **kw):
    """Scaled level: inputs (range offset [m], power factor, parameter factors) -> Y and taps / 1e-7."""
    nominal = {p: float(getattr(cfg.system, p)) for p in params}

    def f(dr, pf, *factors):
        values = {p: x * nominal[p] for p, x in zip(params, factors)}
        level = D.build_level(cfg, RANGES + dr, POWERS * pf, params=values, **kw)
        y, tapped = level.run_chunk(range(0, 2), taps)
        return (y / 1e-7,) + tuple(tapped[t] / 1e-7 for t in taps)
    return f


@pytest.mark.parametrize("fidelity,detector", list(LEVEL_TAPS))
def test_level_gradcheck_wrt_range_and_power(short_cfg, fidelity, detector):
    """The whole chain, noise included (fixed seed: the draws are constants), spectrum and taps."""
    cfg = short_cfg(f"sim.fidelity={fidelity}", f"receiver.detector={detector}", "sim.dtype=float64",
                    "sim.trials=2", "sim.pulses=2")
    dr = torch.tensor([0.01, -0.02], dtype=F64, requires_grad=True)
    pf = torch.tensor(1.0, dtype=F64, requires_grad=True)
    assert gradcheck(level_fn(cfg, LEVEL_TAPS[(fidelity, detector)]), (dr, pf), fast_mode=True, eps=1e-6,
                     atol=1e-5, rtol=1e-3)


PARAM_CASES = [(lvl, det, p) for lvl, det in (("beat", "iq"), ("beat", "envelope"), ("baseband", "iq"),
                                               ("baseband", "envelope"), ("if", "iq"), ("passband", "iq"),
                                               ("passband", "envelope"))
               for p in D.DIFFERENTIABLE_PARAMS[lvl]
               if not (det == "iq" and p in ("bpf2_low_hz", "bpf2_high_hz", "lpf1_hz"))]  # not in the iq chain


@pytest.mark.filterwarnings("ignore:Converting a tensor with requires_grad")  # the bin count from lpf2_hz
@pytest.mark.parametrize("fidelity,detector,param", PARAM_CASES)
def test_level_gradcheck_wrt_system_parameter(short_cfg, fidelity, detector, param):
    cfg = short_cfg(f"sim.fidelity={fidelity}", f"receiver.detector={detector}", "sim.dtype=float64",
                    "sim.trials=2", "sim.pulses=1", "system.filter_shape=butterworth", "system.modulation_index=0.9")
    one = torch.tensor(1.0, dtype=F64)
    x = torch.tensor(1.0, dtype=F64, requires_grad=True)
    f = level_fn(cfg, ("mult",), (param,))
    assert gradcheck(lambda x: f(one, one, x), (x,), fast_mode=True, eps=1e-6, atol=1e-5, rtol=1e-3)


def test_per_trial_parameters_gradcheck(short_cfg):
    """LO power and modulation index per trial (the scene's SWEEPABLE tensors), baseband envelope."""
    cfg = short_cfg("sim.fidelity=baseband", "receiver.detector=envelope", "sim.dtype=float64", "sim.trials=2",
                    "sim.pulses=1", "system.modulation_index=0.9")

    def f(lo, a):
        level = D.build_level(cfg, RANGES, POWERS, params={"lo_power_w": lo * 1e-3, "modulation_index": a})
        y, taps = level.run_chunk(range(0, 2), ("mult",))
        return y / 1e-8, taps["mult"] / 1e-8

    lo = torch.tensor([1.0, 0.5], dtype=F64, requires_grad=True)
    a = torch.tensor([0.9, 0.6], dtype=F64, requires_grad=True)
    assert gradcheck(f, (lo, a), fast_mode=True, eps=1e-6, atol=1e-5, rtol=1e-3)


def with_allowed(fidelity, param, fn):
    """Run ``fn`` with ``param`` let through :func:`build_level` (to see what goes wrong)."""
    allowed = dict(D.DIFFERENTIABLE_PARAMS)
    try:
        D.DIFFERENTIABLE_PARAMS[fidelity] = allowed[fidelity] + (param,)
        return fn()
    finally:
        D.DIFFERENTIABLE_PARAMS.clear()
        D.DIFFERENTIABLE_PARAMS.update(allowed)


def test_receiver_filter_edges_are_refused_and_located(short_cfg):
    """The receiver's BandFilter stages hold their edges as floats (filters.py MaskFilter)."""
    cfg = short_cfg("sim.fidelity=passband", "receiver.detector=iq", "sim.dtype=float64",
                    "system.filter_shape=butterworth")
    x = torch.tensor(float(cfg.system.lpf2_hz), dtype=F64, requires_grad=True)
    with pytest.raises(ValueError, match="not differentiable"):
        D.build_level(cfg, 600e3, 1e-11, params={"lpf2_hz": x})
    breaks = with_allowed("passband", "lpf2_hz", lambda: D.graph_breaks(
        lambda: D.build_level(cfg, 600e3, 1e-11, params={"lpf2_hz": x}).run_chunk(range(0, 1))))
    assert any(b.split(":")[0].endswith("filters.py") for b in breaks), breaks


def test_build_level_refuses_a_negative_seed_and_a_level_without_checked_gradients(short_cfg):
    """A negative seed looped for ever in the seed words (rng._words) and rician's had no entry in
    DIFFERENTIABLE_PARAMS (a KeyError): both are now a message."""
    from torchladar.config import ConfigError
    from torchladar.rng import trial_seeds

    cfg = short_cfg("receiver.detector=iq")
    with pytest.raises(ConfigError, match="sim.seed = -5 is invalid"):
        D.build_level(cfg, RANGES, POWERS, seed=-5)
    with pytest.raises(ValueError, match="fidelity = 'rician' is invalid here: use one of beat, baseband, if, passband"):
        D.build_level(cfg, RANGES, POWERS, fidelity="rician")
    with pytest.raises(ValueError, match="integer >= 0"):
        trial_seeds(-1, [0])  # the vectorised SeedSequence (NumPy's own refuses it too)
    # a filter edge is one value per run (it gave torch's broadcast error): only SWEEPABLE ones are per trial
    edge = short_cfg("receiver.detector=iq", "sim.fidelity=beat", "system.filter_shape=butterworth")
    with pytest.raises(ValueError, match="phase_rad is not differentiable"):  # detached silently before
        D.build_level(cfg, RANGES, POWERS, phase_rad=torch.tensor(0.3, dtype=F64, requires_grad=True))
    with pytest.raises(ValueError, match=r"params\['lpf2_hz'\] has shape \(2,\).*lo_power_w, nep_w_rthz"):
        D.build_level(edge, RANGES, POWERS, params={"lpf2_hz": torch.full((2,), 1e7, dtype=F64)})


def test_bandpass_low_edge_gradient_is_finite_on_the_fft_grid(short_cfg):
    """Baseband: BPF1's lower edge on the FFT grid (f = 0 inside) has a finite gradient (it was NaN
    when band_mask's high-pass factor overflowed at DC); gradchecked in the parameter cases above."""
    cfg = short_cfg("sim.fidelity=baseband", "receiver.detector=iq", "sim.dtype=float64",
                    "system.filter_shape=butterworth")
    x = torch.tensor(float(cfg.system.bpf1_low_hz), dtype=F64, requires_grad=True)
    y, _ = D.build_level(cfg, 600e3, 1e-11, params={"bpf1_low_hz": x}).run_chunk(range(0, 1))
    (g,) = torch.autograd.grad((y.abs() ** 2).sum(), x)
    assert torch.isfinite(g) and g != 0


def test_simulator_level_gives_gradients(short_cfg):
    """The plain route: Simulator.from_config with tensor scene and level.run_chunk (no no_grad)."""
    from torchladar.simulator import Simulator

    cfg = short_cfg("sim.fidelity=beat", "receiver.detector=iq", "sim.trials=2", "sim.pulses=1")
    r = RANGES.clone().requires_grad_(True)
    p = POWERS.clone().requires_grad_(True)
    lo = torch.tensor([1e-3, 2e-3], dtype=F64, requires_grad=True)
    sim = Simulator.from_config(cfg, range_m=r, input_power_w=p, params={"lo_power_w": lo})
    y, taps = sim.level.run_chunk(range(0, 2), ("mult",))
    ((y.abs() ** 2).sum() + (taps["mult"].abs() ** 2).sum()).backward()
    assert torch.all(r.grad != 0) and torch.all(p.grad > 0) and torch.all(lo.grad > 0)


# ------------------------------------------------------------------------------- range fits


def test_soft_range_on_a_level_spectrum(short_cfg):
    cfg = short_cfg("sim.fidelity=beat", "receiver.detector=iq", "sim.dtype=float64",
                    "sim.thermal_noise=false", "sim.shot_noise=false")
    bin_m = C / (2 * cfg.system.chirp_bandwidth_hz)
    r = torch.linspace(599993.0, 600004.0, 9, dtype=F64)
    level = D.build_level(cfg, r.clone().requires_grad_(True), 1e-11)
    y, _ = level.run_chunk(range(0, 9))
    est = D.soft_range_m(y, level)
    assert float(((est - r) / bin_m).abs().max()) < 0.01
    (g,) = torch.autograd.grad(est.sum(), level.setup.scene.range_m)
    assert torch.allclose(g, torch.ones_like(g), atol=0.15)  # d estimate / d true range ~ 1 (0.996..1.096)


@pytest.mark.parametrize("offset_bins", [-3.2, 2.6])
def test_gradient_descent_recovers_range_beat(short_cfg, offset_bins):
    """Noise-free target spectrum from the beat level's tone_bins; start a few bins away."""
    cfg = short_cfg("sim.fidelity=beat", "receiver.detector=iq", "sim.dtype=float64",
                    "sim.thermal_noise=false", "sim.shot_noise=false")
    bin_m = C / (2 * cfg.system.chirp_bandwidth_hz)
    level = D.build_level(cfg, 600e3, 1e-11)
    true_r = 600000.21
    model = lambda r: level.tone_bins(Scene(r, cfg.scene.gate_m, 1e-11))[0]  # noqa: E731
    target = model(torch.tensor([true_r], dtype=F64)).detach()
    fit = D.fit_range_m(model, target, true_r + offset_bins * bin_m, bin_m, level.dft_length)
    assert abs(float(fit.range_m[0]) - true_r) / bin_m < 0.01
    assert fit.history[-1][0] < 1e-4


def test_gradient_descent_recovers_range_baseband(short_cfg):
    """The same through the baseband level's whole chain (complex envelope, dechirp, LPF2)."""
    cfg = short_cfg("sim.fidelity=baseband", "receiver.detector=iq", "sim.dtype=float64",
                    "sim.thermal_noise=false", "sim.shot_noise=false", "sim.trials=1", "sim.pulses=1")
    bin_m = C / (2 * cfg.system.chirp_bandwidth_hz)
    true_r = 599998.4

    def model(r):
        y, _ = D.build_level(cfg, r, 1e-11).run_chunk(range(0, 1))
        return y[0]

    target = model(torch.tensor([true_r], dtype=F64)).detach()
    level = D.build_level(cfg, true_r, 1e-11)
    fit = D.fit_range_m(model, target, true_r + 2.3 * bin_m, bin_m, level.dft_length, coarse_steps=50,
                        fine_steps=40)
    assert abs(float(fit.range_m[0]) - true_r) / bin_m < 0.02
