"""Range windows (receiver.window, torchladar.windows): the coefficients against their references,
the bin-domain window against an explicit time-domain one, sidelobes, noise gain and peak loss
against CG and ENBW, the false-alarm rate of the threshold and the CFAR, the estimators' windowed
forms, and every level against passband with a window on."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy import signal as sps
from scipy import stats

from torchladar.config import ConfigError
from torchladar.estimation import dtft_from_bins, interpolate_peak, trial_levels
from torchladar.readout import detection_threshold
from torchladar.simulator import Simulator
from torchladar.windows import BLACKMAN_HARRIS, WINDOWS, RangeWindow, range_window, taylor_coefficients, window_samples
from test_chain import power_for_snr_w
from tools.targets_numbers import on_bin_range_m

QUIET = ["sim.thermal_noise=false", "sim.shot_noise=false", "sim.trials=1", "sim.pulses=1", "sim.dtype=float64"]
TAPERS = [w for w in WINDOWS if w != "rect"]


def _within_binomial(count: int, cells: int, p: float, level: float = 0.99) -> bool:
    lo, hi = stats.binom.interval(level, cells, p)
    return lo <= count <= hi


@pytest.mark.parametrize("nbar,sll", [(4, 30.0), (5, 35.0), (8, 50.0), (3, 25.0)])
def test_taylor_coefficients_against_scipy(nbar, sll):
    """The closed-form F_m rebuild scipy's (unnormalised, symmetric) Taylor window on any length."""
    f = taylor_coefficients(nbar, sll)
    for n in (17, 64, 1001):
        x = np.arange(n) - (n - 1) / 2
        w = 1 + 2 * sum(fm * np.cos(2 * np.pi * m * x / n) for m, fm in enumerate(f, start=1))
        np.testing.assert_allclose(w, sps.windows.taylor(n, nbar, sll, norm=False), rtol=0, atol=1e-13)


@pytest.mark.parametrize("name", WINDOWS)
def test_windows_are_their_cosine_sums_and_figures(name):
    """Each window is the DFT-even cosine sum of its coefficients (torch's own windows where it has
    them, scipy's periodic window as the reference), peak 1 at N/2; CG and ENBW from the samples."""
    n = 256
    w = window_samples(name, n).numpy()
    rw = RangeWindow(name)
    k = np.arange(n)
    np.testing.assert_allclose(w, sum(a * np.cos(2 * np.pi * m * k / n) for m, a in enumerate(rw.coefficients)),
                               atol=1e-14)
    reference = {"rect": np.ones(n), "hann": sps.windows.hann(n, sym=False),
                 "hamming": sps.windows.hamming(n, sym=False),
                 "blackman_harris": sps.windows.general_cosine(n, BLACKMAN_HARRIS, sym=False)}
    if name in reference:
        np.testing.assert_allclose(w, reference[name], atol=1e-14)
    assert w.max() == pytest.approx(1.0, abs=1e-12) and w[n // 2] == pytest.approx(1.0, abs=1e-12)
    assert rw.coherent_gain == pytest.approx(w.mean(), rel=1e-12)
    assert rw.noise_gain == pytest.approx((w**2).mean(), rel=1e-12)
    assert rw.enbw_bins == pytest.approx(n * (w**2).sum() / w.sum() ** 2, rel=1e-12)


def test_rect_is_no_window():
    """rect builds no window (the chains and levels take their rect path: results bitwise as before)."""
    assert range_window(type("R", (), {"window": "rect"})()) is None
    y = torch.randn(3, 40, dtype=torch.complex128)
    assert torch.equal(RangeWindow("rect")(y), y)


@pytest.mark.parametrize("name", TAPERS)
def test_bin_window_equals_a_time_domain_window(name):
    """On a signal whose DFT holds only the range-window bins, the bins' convolution is np.fft of
    the windowed samples, bin for bin (the window's spill beyond the range window is left out)."""
    n, K = 512, 100
    rng = np.random.default_rng(1)
    full = np.zeros(n, complex)
    full[1:K + 1] = rng.standard_normal(K) + 1j * rng.standard_normal(K)
    x = np.fft.ifft(full) * n
    want = np.fft.fft(window_samples(name, n).numpy() * x)[1:K + 1] / n
    got = RangeWindow(name)(torch.from_numpy(full[1:K + 1])).numpy()
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-13 * np.abs(want).max())


@pytest.mark.parametrize("detector", ["iq", "envelope"])
def test_windowed_chain_equals_np_fft_of_the_windowed_lpf2_output(short_cfg, detector):
    """The baseband chain, noise-free, with Hann: its range window equals np.fft of the LPF2 output
    (the ``mult`` tap through a brick-wall LPF2) times the periodic Hann window, on every bin whose
    window reaches only range-window bins (the first and last bin also take DC and the other
    side's image in the time-domain window: the bin-domain window leaves those out)."""
    cfg = short_cfg(*QUIET, f"receiver.detector={detector}", "sim.fidelity=baseband", "receiver.window=hann",
                    "sim.taps=[mult]")
    sim = Simulator.from_config(cfg, range_m=on_bin_range_m(cfg, 17.3), input_power_w=1e-9)
    y, taps = sim.run_chunk(range(0, 1), want=("mult",))
    mult = taps["mult"][0, 0].numpy()
    n = mult.shape[-1]
    K = len(sim.setup.window_bins)
    spec = np.fft.fft(mult)
    f = np.abs(np.fft.fftfreq(n, 1 / n))  # in bins (1/T)
    spec[f > K] = 0  # LPF2 at K/T (brick wall, both sides)
    lpf2 = np.fft.ifft(spec)
    want = np.fft.fft(window_samples("hann", n).numpy() * lpf2)[1:K + 1] / n
    got = y[0].numpy()
    scale = np.abs(want).max()
    np.testing.assert_allclose(got[1:-1], want[1:-1], rtol=0, atol=1e-9 * scale)


def _fine_spectrum_db(y: torch.Tensor, dft_length: int, lo: int, hi: int, points: int = 20) -> np.ndarray:
    nu = torch.arange(lo * points, hi * points, dtype=torch.float64) / points
    p = dtft_from_bins(y.to(torch.complex128), nu, dft_length).abs().square().numpy().reshape(-1)
    return 10 * np.log10(p / p.max())


def _peak_sidelobe_db(p_db: np.ndarray) -> float:
    """The highest local maximum beyond the main lobe's first nulls (the first minima each side)."""
    i = int(p_db.argmax())
    r = i
    while r + 1 < len(p_db) and p_db[r + 1] < p_db[r]:
        r += 1
    left = i
    while left > 0 and p_db[left - 1] < p_db[left]:
        left -= 1
    return float(max(p_db[:left].max(), p_db[r:].max()))


def _gated_coherent_gain(window: RangeWindow, g: float) -> float:
    """The mean of the window over the beat's gate ``[g, 1)`` of the pulse (the beat starts at
    ``dtau = g*T``): ``int_g^1 w(x) dx/(1 - g)``, ``w(x) = sum_m a_m*cos(2*pi*m*x)``; ``a_0`` for g = 0."""
    rest = sum(a * math.sin(2 * math.pi * m * g) / (2 * math.pi * m) for m, a in enumerate(window.coefficients) if m)
    return (window.coefficients[0] * (1 - g) - rest) / (1 - g)


@pytest.mark.parametrize("name,psl_db,tol_db", [("rect", -13.26, 0.2), ("hann", -31.47, 0.2), ("hamming", -42.68, 0.6),
                                               ("blackman_harris", -92.0, 1.0), ("taylor", -30.0, 0.8)])
def test_peak_sidelobe_level_on_a_noise_free_beat(cfg, name, psl_db, tol_db):
    """The I/Q beat of the thesis's 40 us pulse, noise-free, off a bin centre (bin 60.4), read on a
    fine DTFT grid (:func:`dtft_from_bins`) 20 bins each side of the peak: the peak sidelobe of each
    window (Harris 1978 for the cosine windows; the Taylor window's design level), and, within
    0.1 dB, that of a long zero-padded FFT of the window times the beat's gate (the tone starts
    ``dtau`` = 0.58 % of the pulse late: where the window has a pedestal, hamming's and taylor's,
    that cut moves the sidelobes by up to 0.5 dB from the window's own)."""
    c = cfg(*QUIET, "system=thesis_simulation", "receiver.detector=iq", "sim.fidelity=beat", f"receiver.window={name}",
            "sim.exact_mean=false")
    sim = Simulator.from_config(c, range_m=on_bin_range_m(c, 60.37), input_power_w=1e-9)
    y, _ = sim.run_chunk(range(0, 1))
    k = int(y.abs().argmax())
    measured = _peak_sidelobe_db(_fine_spectrum_db(y, sim.level.dft_length, k - 20, k + 21))
    assert measured == pytest.approx(psl_db, abs=tol_db)
    n = 4096
    g = float(sim.setup.scene.delay_offset_s()) / sim.setup.system.pulse_length_s
    w = window_samples(name, n).numpy() * (np.arange(n) >= g * n)
    pad = np.fft.fftshift(np.abs(np.fft.fft(w, 64 * n)) ** 2) + 1e-300
    ref = _peak_sidelobe_db(10 * np.log10(pad / pad.max())[32 * n - 64 * 20:32 * n + 64 * 20])
    assert measured == pytest.approx(ref, abs=0.1)


@pytest.mark.parametrize("name", TAPERS)
def test_noise_bin_power_and_peak_loss_against_cg_and_enbw(short_cfg, name):
    """Noise alone (I/Q beat, 4000 trials of the same streams with and without the window): the
    interior bins keep ``mean(w**2)`` of the power (within 3 standard errors of the ratio); a
    noise-free tone on a bin centre keeps CG of its amplitude (the mean of the window over the
    beat, which starts dtau late: :func:`_gated_coherent_gain`); so the on-bin output SNR falls by
    ENBW: the budget level's SNR against the rect budget's."""
    window = RangeWindow(name)
    M = window.half_width
    base = ["receiver.detector=iq", "sim.fidelity=beat", "sim.trials=4000", "sim.pulses=1"]
    rect = Simulator.from_config(short_cfg(*base), input_power_w=0.0).run(progress=False).spectrum
    tapered = Simulator.from_config(short_cfg(*base, f"receiver.window={name}"), input_power_w=0.0).run(
        progress=False).spectrum
    p_rect, p_w = rect.abs().square().double()[:, M:-M], tapered.abs().square().double()[:, M:-M]
    ratio = float(p_w.mean() / p_rect.mean())
    per_trial = p_w.mean(-1) - ratio * p_rect.mean(-1)  # the ratio estimator's standard error
    se = float(per_trial.std() / math.sqrt(len(per_trial)) / p_rect.mean())
    assert abs(ratio - window.noise_gain) < 3 * se + 1e-12, (ratio, window.noise_gain, se)
    cfg = short_cfg(*QUIET, "receiver.detector=iq", "sim.fidelity=beat")
    r = on_bin_range_m(cfg, 17.0)
    y0 = Simulator.from_config(cfg, range_m=r, input_power_w=1e-9).run_chunk(range(0, 1))[0]
    y1 = Simulator.from_config(short_cfg(*QUIET, "receiver.detector=iq", "sim.fidelity=beat", f"receiver.window={name}"),
                               range_m=r, input_power_w=1e-9).run_chunk(range(0, 1))[0]
    k = int(y0.abs().argmax())
    g = float(r - cfg.scene.gate_m) * 2 / 299792458.0 / cfg.system.pulse_length_s  # the beat's late start, dtau/T
    gain = _gated_coherent_gain(window, g)
    assert float(y1[0, k].abs() / y0[0, k].abs()) == pytest.approx(gain, rel=2e-3)
    assert abs(gain / window.coherent_gain - 1) < 0.02  # g = 1.6 %: near the window's own CG
    snr = {}
    for w in ("rect", name):
        c = short_cfg("receiver.detector=iq", "sim.fidelity=budget", f"receiver.window={w}", "sim.pulses=1")
        snr[w] = Simulator.from_config(c, range_m=r, input_power_w=power_for_snr_w(c, 0.0)).run().results["output_snr"]
    # the processing loss: 1/ENBW = CG**2/mean(w**2), with the gated beat's CG (at 0 dB, where the
    # rect window's sidelobes of the gated tone, which the far bins count as noise, are 0.1 % of it)
    assert snr[name] / snr["rect"] == pytest.approx(gain**2 / window.noise_gain, rel=5e-3)


@pytest.mark.parametrize("name", ["hann", "blackman_harris"])
def test_false_alarm_rate_with_a_window(cfg, name):
    """Noise only with the window (I/Q beat, 2000 trials, ~8.5e5 noise cells), within the 99 %
    binomial interval of the design Pfa: cell averaging with its factor for the window's correlated
    cells; -ln(Pfa) over the pooled noise level (a known level: each cell's own Pfa, the edge bins'
    lower noise allowed for); and the detector's own rule, its factor for the window over each
    trial's floor (-ln(Pfa) there gives 1.14 Pfa for Blackman-Harris, outside the interval:
    ``python -m tools.window_numbers``)."""
    pfa = 1e-3
    guard = 2 * RangeWindow(name).half_width
    sim = Simulator.from_config(cfg("receiver.detector=iq", "sim.fidelity=beat", "sim.pulses=1", "sim.trials=2000",
                                    f"receiver.window={name}", "receiver.cfar.method=ca", f"receiver.cfar.pfa={pfa}",
                                    f"receiver.cfar.guard={guard}", f"receiver.detection_pfa={pfa}"), input_power_w=0.0)
    out = sim.run(progress=False)
    r = out.results
    assert _within_binomial(r["cfar_false_alarms"], r["cfar_noise_cells"], pfa), r["cfar_false_alarm_rate"]
    power = out.spectrum.abs().square().double()
    noise = float(power.mean())
    assert _within_binomial(int((power > -math.log(pfa) * noise).sum()), power.numel(), pfa * _edge_share(name, power))
    # the detector's rule: each trial's own floor (its bins far from the peak), the factor for the window
    floor = trial_levels(None, 0, power)["noise_floor"].unsqueeze(-1)
    factor = detection_threshold(sim.setup)
    assert factor > -math.log(pfa)
    assert _within_binomial(int((power > factor * floor).sum()), power.numel(), pfa)


def _edge_share(name: str, power: torch.Tensor) -> float:
    """The expected exceedance over the pooled level relative to Pfa, the window's edge bins (of
    lower noise, fewer terms) included: ``mean_k Pfa**(n_mean/n_k - 1)`` at Pfa 1e-3."""
    K = power.shape[-1]
    w = RangeWindow(name)
    gains = w(torch.eye(K, dtype=torch.float64)).square().sum(0)  # each bin's noise gain (white noise)
    rel = gains / gains.mean()
    return float((1e-3 ** (1 / rel - 1)).mean())


def test_windowed_cfar_refusals(cfg):
    with pytest.raises(ConfigError, match="receiver.cfar.method"):
        Simulator.from_config(cfg("receiver.window=hann", "receiver.cfar.method=os"))
    with pytest.raises(ConfigError, match="receiver.cfar.guard"):
        Simulator.from_config(cfg("receiver.window=blackman_harris", "receiver.cfar.method=ca"))
    with pytest.raises(ConfigError, match="receiver.estimator"):
        Simulator.from_config(cfg("receiver.window=hann", "receiver.estimator=quinn"))
    with pytest.raises(ConfigError, match="receiver.window"):
        Simulator.from_config(cfg("receiver.window=kaiser"))
    with pytest.raises(ConfigError, match="receiver.taylor_nbar"):
        Simulator.from_config(cfg("receiver.window=taylor", "receiver.taylor_nbar=1"))


@pytest.mark.parametrize("name", TAPERS)
def test_windowed_estimators_on_a_noise_free_tone(name):
    """A complex tone at 40 + delta bins (N = 4096), its DFT cut to the 100 bins of a range
    window and windowed: candan (inverted for the window) finds delta to 1e-8 bin, zoom to
    3e-3 bin (the Dirichlet interpolation sees the range window's cut), parabolic to 0.1 bin;
    quinn refuses the window."""
    n, K = 4096, 100
    window = RangeWindow(name)
    t = torch.arange(n, dtype=torch.float64)
    for delta in (-0.49, -0.3, -0.05, 0.0, 0.21, 0.45):
        y = window((torch.fft.fft(torch.exp(2j * math.pi * (40 + delta) * t / n)) / n)[1:K + 1]).unsqueeze(0)
        for method, tol in (("candan", 1e-8), ("zoom", 3e-3), ("parabolic", 0.1)):
            k, d = interpolate_peak(y, method, n, window)
            assert float(k + 1 + d) == pytest.approx(40 + delta, abs=tol), (method, delta)
    with pytest.raises(ValueError, match="quinn"):
        interpolate_peak(y, "quinn", n, window)


def _half_width_db(results: dict) -> float:
    lo, hi = results["output_snr_db_ci95"]
    return (hi - lo) / 2


@pytest.mark.slow
@pytest.mark.parametrize("detector,levels,snr_db", [("iq", ["if", "baseband", "beat", "budget"], 15.0),
                                                    ("envelope", ["if", "baseband", "rician"], 25.0)])
def test_every_level_agrees_with_passband_with_hann(short_cfg, detector, levels, snr_db):
    """Hann on, 1024 trials of the 4 us pulse (the envelope receiver above its threshold): each
    level's output SNR against passband's within their 95 % intervals combined, plus the level's own
    offset from passband without the window (measured here on the same streams: the window adds no
    disagreement of its own), and its noise level within 4 % (1 % standard error) plus that offset."""
    def run(window: str, level: str | None) -> dict:
        extra = [f"sim.fidelity={level}"] if level else []
        c = short_cfg(f"receiver.detector={detector}", "sim.trials=1024", "sim.pulses=1", f"receiver.window={window}",
                      *extra)
        return Simulator.from_config(c, range_m=r, input_power_w=p).run(progress=False).results

    cfg = short_cfg(f"receiver.detector={detector}")
    r, p = on_bin_range_m(cfg, 11.4), power_for_snr_w(cfg, snr_db)
    ref, ref_rect = run("hann", None), run("rect", None)
    for level in levels:
        got, got_rect = run("hann", level), run("rect", level)
        offset = abs(got_rect["output_snr_db"] - ref_rect["output_snr_db"])
        assert abs(got["output_snr_db"] - ref["output_snr_db"]) <= math.hypot(_half_width_db(got), _half_width_db(ref)) \
            + offset, (level, got["output_snr_db"], ref["output_snr_db"], offset)
        noise_offset = abs(got_rect["noise_power"] / ref_rect["noise_power"] - 1)
        assert got["noise_power"] == pytest.approx(ref["noise_power"], rel=0.04 + noise_offset), level


@pytest.mark.parametrize("name", ["hann", "blackman_harris"])
def test_budget_range_spread_with_a_window_against_the_beat_level(short_cfg, name):
    """The budget's linearised spread with the window's correlated noise (``|W^T g|**2*N_bin/2``)
    against the beat level's RMSE over 2000 trials at 20 dB (its standard error
    ``rmse/sqrt(2*trials)``; within 3 of them), and the budget's noise-free bias near zero."""
    base = ["receiver.detector=iq", "sim.trials=2000", "sim.pulses=1", f"receiver.window={name}"]
    cfg = short_cfg(*base)
    r, p = on_bin_range_m(cfg, 17.3), power_for_snr_w(cfg, 20.0)
    budget = Simulator.from_config(short_cfg(*base, "sim.fidelity=budget"), range_m=r, input_power_w=p).run(
        progress=False).results
    beat = Simulator.from_config(short_cfg(*base, "sim.fidelity=beat"), range_m=r, input_power_w=p).run(
        progress=False).results
    se = beat["range_rmse_m"] / math.sqrt(2 * 2000)
    assert abs(budget["range_rmse_m"] - beat["range_rmse_m"]) < 3 * se, (budget["range_rmse_m"], beat["range_rmse_m"])
    assert abs(budget["range_bias_m"]) < 1e-4


def test_auto_with_a_window(cfg):
    """A range window leaves the calibration (rect) but not the exact levels; the Taylor keys count
    only with the Taylor window."""
    from torchladar.levels.auto import uncovered_options

    assert uncovered_options(cfg("receiver.window=hann")) == ["receiver.window"]
    assert uncovered_options(cfg("receiver.window=hann", "receiver.taylor_nbar=6")) == ["receiver.window"]
    assert set(uncovered_options(cfg("receiver.window=taylor", "receiver.taylor_nbar=6"))) == {
        "receiver.window", "receiver.taylor_nbar"}
    sim = Simulator.from_config(cfg("sim.fidelity=auto", "receiver.detector=iq", "receiver.window=hann",
                                    "scene.input_power_dbm=-80"))
    assert sim.fidelity == "budget" and "exact by construction" in sim.fidelity_reason
    # near the range estimate's threshold the window's correlated bins matter to Pd and the outliers,
    # which the closed form takes as independent: beat (the default scene, 11.4 dB)
    from torchladar.levels.auto import exact_domain

    near = cfg("sim.fidelity=auto", "receiver.detector=iq", "receiver.window=hann")
    assert Simulator.from_config(near).fidelity == "beat"
    why = exact_domain("budget", near, [float(Simulator.from_config(near).scene.input_power_w)], False)
    assert why.startswith("a range window (receiver.window = 'hann') at an expected output SNR of 14.3 dB")
