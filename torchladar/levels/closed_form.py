"""``budget``: the run's figures of merit in closed form, without a random number.

The deterministic range-window spectrum is the level's (:meth:`BeatLevel.tone_bins`); the noise in
each bin has the expectation ``E|N_k|**2`` of its noise model, divided by N for N pulses. The level is
the beat level's, or for the envelope receiver where the rician level runs
(:func:`~torchladar.levels.auto.budget_on_rician`) the rician level's: the Rician mean of the detector
through the linear stages and its closed-form noise profile (signal x noise products included), whose
Gaussian draws are what the closed form takes in expectation. Then, as ``docs/conventions.md`` defines them,

* output SNR: ``S = |Y_k_t|**2 + N_bin``, ``N = N_bin + mean over the far bins of |Y_k|**2``
  (the deterministic sidelobes count as noise there too), ``SNR = (S - N)/N``;
* range: the estimator applied to the noise-free spectrum gives the bias; the spread is eq.
  3-1, ``sigma_R = c/(2*B*sqrt(2*SNR))``; RMSE = sqrt(bias**2 + sigma_R**2), and below threshold the
  peak search's outliers in both RMSE and the mean error (:func:`range_error_m`);
* detection: a known tone of SNR ``s`` in circular Gaussian noise exceeds ``eta = -ln(Pfa)``
  times the noise power with probability ``Q1(sqrt(2*s), sqrt(2*eta))`` (Marcum Q); with a range
  window (``receiver.window``) ``eta`` is the simulated detector's factor for it and the three
  cells' noise, correlated by the window, is still taken as independent (an approximation).

Exact in expectation for the linear receiver, and for the envelope receiver on the rician level's
expectations, below, near and above threshold (``tests/test_report.py``: output SNR, Pd and RMSE within
Monte Carlo error of 2000 rician trials); on the linearised beat model (rician's options refused: a
fading target, Doppler, several modes, ...) only above threshold.

Impairments (:mod:`torchladar.impairments`): Doppler and turbulence are in the tone; Doppler's
pulse-to-pulse phase multiplies the I/Q tone by ``mean_p exp(j*2*pi*f_D*p*PRI)``. A target
model (I/Q receiver): after coherent integration the target factor is ``mean_p g_p``, a glint
part ``sqrt(K/(K+1))*exp(j*theta)`` plus a circular Gaussian part of variance
``rho_bar/(K+1)`` (``rho_bar = mean_pq rho**|p-q|``), so the expected signal scales by
``G = E|mean_p g_p|**2`` (:func:`~torchladar.impairments.coherent_gain`) and the target cell is
Rician: ``Pd = Q1(sqrt(2*|A|**2/v), sqrt(2*eta*N_bin/v))`` with ``|A|**2`` the glint part's power
and ``v`` the noise plus the speckle part's power (speckle: Swerling I, ``Pfa**(1/(1 + SNR))``).
The range spread is eq. 3-1 at the mean SNR: a lower bound for a fading target, whose fades
give large errors. Not in closed form (refused by validation or here): laser phase noise,
non-coherent integration, and a fading target with the envelope receiver.

An M-mode receiver (``system.receiver_modes``, docs/physics.md, section 9): with one LO
(``single_lo``) the model is the single mode's, its shot noise of ``M*P_in`` (:meth:`Setup.collected_power_w`);
with the modes combined in power (``incoherent``, I/Q) the spectrum is ``mean_m |Y_m|**2``, whose
expectation is the noise plus the signal times ``(steady + M*diffuse)/M``
(:func:`~torchladar.impairments.mode_signal_parts`: glint in mode 0 only, speckle in every mode), and
Pd that of the M looks against the Gamma(M) threshold (:func:`detection_of_modes`).
"""

from __future__ import annotations

import math

import torch

from torchladar.cfar import threshold_factor
from torchladar.constants import SPEED_OF_LIGHT_M_S
from torchladar.detection import marcum_q1
from torchladar.estimation import GUARD_BINS, estimate_range_m
from torchladar.impairments import coherent_gain, incoherent_modes, mode_signal_parts, pd_looks, pulse_doppler_phase
from torchladar.units import finite_db


def closed_form(level, true_idx: torch.Tensor) -> dict:
    """Figures of merit of ``level``'s model (beat's, or rician's for the envelope receiver) in expectation."""
    su = level.setup
    s, cfg = su.system, su.cfg
    pulses = cfg.sim.pulses
    tone = level.tone_bins(su.scene)  # (scenes, K)
    imp = su.impairments  # what the closed form cannot model was refused (validation.validate_run)
    if imp.doppler_hz != 0.0 and pulses > 1 and not level.envelope:
        tone = tone * pulse_doppler_phase(imp.doppler_hz, pulses, imp.pri_s).mean()
    gain = coherent_gain(imp.target, pulses, imp.rician_k, imp.rho) if not level.envelope else 1.0
    looks = incoherent_modes(s)  # M modes combined in power (I/Q only: validation._modes)
    gain, steady, diffuse = _modes_gain(imp, looks, pulses) if looks > 1 else (gain, 0.0, 0.0)
    n_bin, n_raw = noise_per_bin(level, tone)
    window = su.range_window
    tone = su.windowed(tone)
    trials = cfg.sim.trials
    # one row per distinct scene: a fixed scene is computed once (its trials are all the same)
    rows = max(tone.shape[0], n_bin.numel())
    tone = tone.expand(rows, -1) if tone.shape[0] == 1 else tone
    n_bin = n_bin.expand(rows) if n_bin.numel() == 1 else n_bin
    p = tone.abs() ** 2
    kt = true_idx.reshape(-1, 1)[:rows] if rows == 1 else true_idx.reshape(-1, 1)
    idx = torch.arange(p.shape[-1]).unsqueeze(0)
    far = (idx - kt).abs() > GUARD_BINS
    if gain != 1.0:
        p = p * gain
    sig = p.gather(-1, kt).squeeze(-1) + n_bin
    noise = n_bin + (p * far).sum(-1) / far.sum(-1)
    S, N = float(sig.mean()), float(noise.mean())
    snr = (S - N) / N if N > 0 else math.inf
    bins = su.window_bins
    est = estimate_range_m(tone, bins.start, 1 / s.pulse_length_s, su.chirp_rate_hz_s, su.scene.gate_m,
                           cfg.receiver.estimator, level.dft_length, window)
    truth = su.scene.range_m.expand(rows) if su.scene.range_m.numel() == 1 else su.scene.range_m
    bias = est - truth
    snr_cells = over_noise(p, n_bin)  # each cell's signal over its noise
    snr_bin = snr_cells.gather(-1, kt).squeeze(-1)
    rmse, spread, mean_error = range_error_m(tone, n_raw, snr_cells, bias, kt, level)
    eta = threshold_factor(su)
    if looks > 1:
        pd = detection_of_modes(over_noise(p / gain, n_bin), kt, steady, diffuse, cfg.receiver.detection_pfa, looks)
    elif imp.target in ("speckle", "mixture") and not level.envelope:
        k = 0.0 if imp.target == "speckle" else imp.rician_k
        steady = snr_bin * (k / (k + 1.0)) / gain  # the glint part's power over N_bin
        v = 1.0 + (snr_bin - snr_bin * (k / (k + 1.0)) / gain)  # noise + the speckle part, over N_bin
        pd = marcum_q1(torch.sqrt(2 * steady / v), torch.sqrt(2 * eta / v))
    else:
        pd = detection_within_one_bin(snr_cells, kt, eta)
    db = finite_db(snr)
    return {
        "signal_power": S, "noise_power": N, "output_snr": snr, "output_snr_db": db,
        "output_snr_db_ci95": [db, db],
        "range_rmse_m": None if rmse is None else float(torch.sqrt(torch.mean(rmse**2))),
        "range_bias_m": float((bias if mean_error is None else mean_error).mean()),
        "range_std_m": None if spread is None else float(spread.mean()),
        "detection_probability": float(pd.mean()),
        "detection_probability_ci95": [float(pd.mean())] * 2,  # an expectation: no Monte Carlo spread
        "range_estimates_m": est.expand(trials) if rows == 1 else est,
    }


def over_noise(power: torch.Tensor, n_bin: torch.Tensor) -> torch.Tensor:
    """Each cell's power over its row's noise ``n_bin``, ``(rows, K)``; noise-free: infinite, not 0/0."""
    n = n_bin.reshape(-1, 1)
    return torch.where(n > 0, power / torch.where(n > 0, n, torch.ones_like(n)), torch.full_like(power, math.inf))


def noise_per_bin(level, tone: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``E|N_k|**2`` per bin of the integrated spectrum, ``(scenes,)``, after the range window
    (``receiver.window``) and before it (the same without one): the level's noise model (with a
    window, its profile weighted by ``w**2``) plus the ADC's white ``q**2/12`` (times ``mean(w**2)``),
    over the pulses. ``tone``: the unwindowed noise-free bins (the ADC's model rebuilds the beat)."""
    su = level.setup
    window, pulses = su.range_window, su.cfg.sim.pulses
    n_bin = level.expected_noise_per_bin()  # (scenes,) one pulse, after the range window
    n_raw = n_bin if window is None else level.expected_noise_per_bin(windowed=False)
    if getattr(su.cfg.receiver, "adc_bits", None) is not None:
        q = adc_noise_per_bin(level, tone, n_raw)
        n_bin, n_raw = (n_bin + q, n_raw + q) if window is None else (n_bin + q * window.noise_gain, n_raw + q)
    return n_bin / pulses, n_raw / pulses


#: the budget's ADC model holds while the expected peak (the noise-free beat's plus this many sigma)
#: stays inside the full scale
ADC_PEAK_SIGMAS = 4.0
#: ... and the rms at the ADC spans at least this many steps q (q^2/12, white: docs/physics.md, section 7)
ADC_MIN_RMS_STEPS = 2.0
#: ... and the analogue noise alone at least this many steps (it dithers the quantiser: the error is then
#: independent from pulse to pulse and coherent integration divides it by N, as the noise)
ADC_MIN_NOISE_STEPS = 0.5


def adc_noise_per_bin(level, tone: torch.Tensor, n_bin: torch.Tensor) -> torch.Tensor:
    """The ADC's quantisation noise per range bin and pulse ``E|Q_k|^2 = c*q^2/(12*n_adc)`` (c = 1 for
    the envelope receiver's real beat, 2 for I and Q), ``(scenes,)`` (docs/physics.md, section 7).

    Exact in expectation only when the error is uniform and white: the refusals (:class:`ConfigError`)
    are the expected peak ``max|x| + 4*sigma`` beyond the full scale (clipping: the noise-free beat
    ``x`` rebuilt at the ADC rate from the window bins ``tone``, sigma the analogue noise per I or
    Q sample, ``(2K+1)*E|N_k|^2`` over the LPF2 band (``/2`` each for I/Q)), an rms below 2q, and an
    analogue noise below q/2 (a strong tone alone spans many steps, but its error repeats on every pulse)."""
    from torchladar.config import ConfigError
    from torchladar.receiver import adc_samples

    s, rcv, envelope = level.setup.system, level.setup.cfg.receiver, level.envelope
    bits, fs = rcv.adc_bits, float(rcv.adc_full_scale_a)
    n_adc = adc_samples(s.pulse_length_s, s.lpf2_hz, rcv.adc_rate_hz)
    q = 2 * fs / 2**bits
    K = tone.shape[-1]
    parts = 1 if envelope else 2
    x = level._beat_samples(tone.to(torch.complex128).cpu(), n_adc)  # the noise-free beat at the ADC rate
    if envelope:
        peak, power = x.abs().amax(-1), (x**2).mean(-1)
    else:
        peak = torch.maximum(x.real.abs().amax(-1), x.imag.abs().amax(-1))
        power = (x.abs() ** 2).mean(-1) / 2
    var = (2 * K + 1) * n_bin.to(torch.float64).cpu() / parts  # per real (I or Q) sample
    rows = max(peak.numel(), var.numel())
    peak, power, var = (v.expand(rows) if v.numel() == 1 else v for v in (peak.reshape(-1), power.reshape(-1),
                                                                          var.reshape(-1)))
    top = float((peak + ADC_PEAK_SIGMAS * var.sqrt()).max())
    where = "the LPF2 output's I and Q" if parts == 2 else "the LPF2 output"
    if top > fs:
        raise ConfigError(f"receiver.adc_full_scale_a = {fs!r} is invalid for sim.fidelity = 'budget': {where} "
                          f"reaches {top:.4g} A (the noise-free peak + {ADC_PEAK_SIGMAS:g} sigma): the ADC clips, "
                          "which the closed form's q^2/12 does not model; raise the full scale (docs/physics.md, "
                          "section 7: FS = 4*rms) or use passband, if or baseband")
    rms = float(torch.sqrt(power + var).min())
    if rms < ADC_MIN_RMS_STEPS * q:
        raise ConfigError(f"receiver.adc_bits = {bits!r} is invalid for sim.fidelity = 'budget': the rms at the ADC "
                          f"({rms:.4g} A) is below {ADC_MIN_RMS_STEPS:g} steps q = 2*FS/2^bits = {q:.4g} A, where the "
                          "quantisation error is neither uniform nor white; use more bits, a smaller "
                          "receiver.adc_full_scale_a, or passband, if or baseband")
    noise = float(var.sqrt().min())
    if noise < ADC_MIN_NOISE_STEPS * q:
        raise ConfigError(f"receiver.adc_bits = {bits!r} is invalid for sim.fidelity = 'budget': the analogue noise at "
                          f"the ADC ({noise:.4g} A rms) is below {ADC_MIN_NOISE_STEPS:g} of a step q = {q:.4g} A: it "
                          "does not dither the quantiser, whose error then repeats from pulse to pulse (integration "
                          "does not average it); use more bits, a smaller receiver.adc_full_scale_a, or passband, if "
                          "or baseband")
    return torch.full_like(n_bin.to(torch.float64), parts * q**2 / (12 * n_adc))


def detection_within_one_bin(snr_cells: torch.Tensor, kt: torch.Tensor, eta: float) -> torch.Tensor:
    """Pd of the simulated detector's rule (:func:`~torchladar.estimation.detect`): a bin within one
    of the true beat's exceeds ``eta`` times the noise level. The three cells' noise is
    independent (white noise, rectangular window), so ``Pd = 1 - prod_j (1 - Q1(sqrt(2*s_j), sqrt(2*eta)))``
    with ``s_j`` each cell's tone power over ``N_bin`` (``snr_cells``, :func:`over_noise`; the rule's
    other condition, that no far noise bin is stronger, is left out: it matters only near ``Pd ~ K*Pfa``)."""
    K = snr_cells.shape[-1]
    miss = torch.ones(snr_cells.shape[0], dtype=torch.float64)
    for j in (-1, 0, 1):
        snr = snr_cells.gather(-1, (kt + j).clamp(0, K - 1)).squeeze(-1)
        miss = miss * (1 - marcum_q1(torch.sqrt(2 * snr.clamp_max(1e6)), math.sqrt(2 * eta)))
    return 1 - miss


def _modes_gain(imp, looks: int, pulses: int) -> tuple[float, float, float]:
    """``E[mean_m |Y_m|^2]`` over a deterministic return's ``|Y|^2``, ``(steady + M*diffuse)/M``, with
    ``steady`` and ``diffuse`` (:func:`~torchladar.impairments.mode_signal_parts`)."""
    steady, diffuse = mode_signal_parts(imp.target, looks, pulses, imp.rician_k, imp.rho)
    return (steady + looks * diffuse) / looks, steady, diffuse


def detection_of_modes(snr_cells: torch.Tensor, kt: torch.Tensor, steady: float, diffuse: float,
                       pfa: float, looks: int, points: int = 2001) -> torch.Tensor:
    """Pd of M modes combined in power, per scene row (docs/physics.md, section 9): the simulated rule,
    a cell within one of the true beat's whose mean of the M modes' powers exceeds the Gamma(M)
    threshold ``eta`` (:func:`~torchladar.impairments.noncoherent_threshold_factor`) times ``N_bin``.

    The modes' complex target factors ``c_m`` are common to the three cells (mode 0's steady part
    ``sqrt(steady)`` plus speckle of power ``diffuse`` in every mode, :func:`~torchladar.impairments.mode_signal_parts`),
    and cell ``j`` holds ``c_m*t_j`` plus independent noise. Given ``W = sum_m |c_m|**2``, distributed as
    ``(diffuse/2)*chi2'(2M, 2*steady/diffuse)`` (a constant for a steady target), each cell's
    ``2*sum_m |Y_m|**2/N_bin`` is ``chi2'(2M, 2*W*s_j)`` (``s_j = |t_j|**2/N_bin``, ``snr_cells``) and the cells are
    independent, so ``Pd = 1 - E_W[prod_j F(2*M*eta; 2M, 2*W*s_j)]``, ``F`` the non-central chi-square
    CDF (``scipy.stats.ncx2``), ``E_W`` on ``points`` midpoint quantiles of ``W``. At bin centre
    (``s_{+-1} = 0``) it is :func:`~torchladar.impairments.pd_looks`."""
    from scipy.stats import chi2, ncx2  # noqa: PLC0415

    from torchladar.impairments import noncoherent_threshold_factor  # noqa: PLC0415

    K, dof = snr_cells.shape[-1], 2 * looks
    x = 2 * looks * noncoherent_threshold_factor(pfa, looks)
    u = (torch.arange(points, dtype=torch.float64) + 0.5) / points
    if diffuse > 0:
        q = ncx2.ppf(u.numpy(), dof, 2 * steady / diffuse) if steady > 0 else chi2.ppf(u.numpy(), dof)
        w = torch.as_tensor(q, dtype=torch.float64) * (diffuse / 2)
    else:
        w = torch.full((1,), float(steady), dtype=torch.float64)
    miss = torch.ones((snr_cells.shape[0], w.numel()), dtype=torch.float64)
    for j in (-1, 0, 1):
        snr = snr_cells.gather(-1, (kt + j).clamp(0, K - 1)).squeeze(-1).clamp_max(1e6)
        nc = (2 * snr.reshape(-1, 1) * w.reshape(1, -1)).clamp_min(1e-300)
        miss = miss * torch.as_tensor(ncx2.cdf(x, dof, nc.numpy()), dtype=torch.float64)
    return (1 - miss.mean(-1)).clamp(0.0, 1.0)


#: far cells whose own signal (the tone's sidelobes) :func:`outlier_probability` counts, the strongest
#: ones; the others are taken as noise alone
OUTLIER_SIDELOBE_CELLS = 8


def outlier_probability(snr_cells: torch.Tensor, kt: torch.Tensor, points: int = 4001) -> torch.Tensor:
    """The probability that the peak search's strongest cell lies more than one bin from the
    target's, ``kt``: the threshold effect of a search over the range window. Each cell's power over
    its noise is Rician, ``f(x) = exp(-(x + s))*I0(2*sqrt(s*x)) = exp(-(sqrt(x) - sqrt(s))**2)*i0e(2*sqrt(s*x))``
    with ``s`` its own signal over noise (``snr_cells``, ``(rows, K)``): the three cells the search
    accepts (``kt - 1 .. kt + 1``: an off-centre beat splits its power between two of them) and, beside
    the far cells' noise, the :data:`OUTLIER_SIDELOBE_CELLS` strongest far ones' sidelobes. ``1 - int h(x)
    dg(x)``, with ``g`` the near cells' joint CDF (the largest of them below x) and ``h`` the far cells'.
    The integral runs where ``dg`` lives: ``points`` abscissae uniform in amplitude over +-10 (about 14
    sigma) around the strongest accepted cell's ``sqrt(s)``, at any SNR (a grid from 0 cannot resolve a
    cell of 60 dB or more, and the SNRs had been clamped there, which tied an 88 dB target with its 77 dB
    neighbours). Each CDF on the grid is the cumulative trapezoid of its density, scaled to its exact
    values at the grid's ends (:func:`_rician_cdf`), rows in blocks (memory); ``s`` at most 1e10 (100 dB)."""
    s = torch.as_tensor(snr_cells, dtype=torch.float64).clamp(0, 1e10)
    s = s.reshape(1, -1) if s.dim() == 1 else s
    rows, K = s.shape
    near = (torch.arange(K).unsqueeze(0) - kt.reshape(-1, 1).expand(rows, 1)).abs() <= 1
    out = torch.empty(rows, dtype=torch.float64)
    for a in range(0, rows, 16):
        out[a:a + 16] = _outlier_block(s[a:a + 16], near[a:a + 16], points)
    return out


#: above this signal over noise the Rician CDF is taken as its amplitude's Gaussian limit (relative error
#: ~1/sqrt(s), 1e-3 here; 5e-5 measured against the Marcum Q): SciPy's non-central chi-square, behind the
#: Marcum Q, returns NaN for a cell of 1e10 just above its mean, and does not converge at 1e12
GAUSSIAN_ABOVE_SNR = 1e6


def _rician_cdf(level: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """``P(X <= x)`` of a cell of signal over noise ``level``: ``1 - Q1(sqrt(2*level), sqrt(2*x))``, or
    above :data:`GAUSSIAN_ABOVE_SNR` the amplitude's Gaussian limit ``Phi(sqrt(2)*(sqrt(x) - sqrt(level)))``."""
    level, x = torch.broadcast_tensors(level, x)
    weak = level <= GAUSSIAN_ABOVE_SNR
    exact = 1 - marcum_q1(torch.sqrt(2 * level.clamp_max(GAUSSIAN_ABOVE_SNR)), torch.sqrt(2 * x))
    gaussian = 0.5 * torch.special.erfc(x.sqrt() - level.sqrt())  # Phi(sqrt(2)*d) = erfc(-d)/2: the sign below
    return torch.where(weak, exact, 1 - gaussian)


def _outlier_block(s: torch.Tensor, near: torch.Tensor, points: int) -> torch.Tensor:
    """:func:`outlier_probability` for a block of rows."""
    far_s = torch.where(near, torch.full_like(s, -1.0), s)  # -1: a near cell
    strong = far_s.topk(min(OUTLIER_SIDELOBE_CELLS, s.shape[-1]), dim=-1).values  # (rows, c)
    is_far = strong >= 0  # fewer far cells than c in a short window: the rest are near ones
    rest = (~near).sum(-1, keepdim=True) - is_far.sum(-1, keepdim=True)
    near_s = torch.where(near, s, torch.zeros_like(s)).topk(3, dim=-1).values  # (rows, 3); an edge's missing cell: 0
    n_near = near.sum(-1, keepdim=True)
    top = near_s[:, :1].sqrt()  # the strongest accepted cell's amplitude over the noise's
    amp = (top - 10).clamp_min(0) + 20 * torch.linspace(0.0, 1.0, points, dtype=torch.float64).unsqueeze(0)
    x = amp**2  # (rows, P)

    def cdf(level: torch.Tensor) -> torch.Tensor:  # (rows, c) -> (rows, c, P)
        root = level.sqrt().unsqueeze(-1)
        pdf = torch.exp(-(amp.unsqueeze(1) - root) ** 2) * torch.special.i0e(2 * root * amp.unsqueeze(1))
        steps = (pdf[..., 1:] + pdf[..., :-1]) / 2 * (x[:, 1:] - x[:, :-1]).unsqueeze(1)
        total = torch.cat([torch.zeros_like(pdf[..., :1]), steps.cumsum(-1)], -1)
        lo, hi = _rician_cdf(level, x[:, :1]), _rician_cdf(level, x[:, -1:])  # (rows, c): the exact ends
        return lo.unsqueeze(-1) + (hi - lo).unsqueeze(-1) * total / total[..., -1:].clamp_min(1e-300)

    noise = -torch.expm1(-x)  # 1 - exp(-x): a cell of noise alone
    g = torch.where(torch.arange(3).reshape(1, 3, 1) < n_near.unsqueeze(-1), cdf(near_s), torch.ones(1)).prod(1)
    h = torch.where(is_far.unsqueeze(-1), cdf(strong.clamp_min(0)), torch.ones(1)).prod(1) \
        * torch.exp(rest * torch.log(noise.clamp_min(1e-300)))
    correct = ((g[:, 1:] - g[:, :-1]) * (h[:, 1:] + h[:, :-1]) / 2).sum(-1)
    correct = correct + g[:, 0] * h[:, 0] + (1 - g[:, -1]) * h[:, -1]  # below and above the grid (~1e-40)
    return (1 - correct).clamp(0.0, 1.0)


def linearised_std_m(tone: torch.Tensor, n_bin: torch.Tensor, level) -> torch.Tensor | None:
    """The configured estimator's range spread [m] above threshold, by error propagation: the
    estimate's gradient with respect to the noise-free window bins ``g`` (autograd through
    :func:`~torchladar.estimation.estimate_range_m`) and circular noise of ``E|N_k|**2 = N_bin``
    give ``var = sum_k |g_k|**2 * N_bin/2``; with a range window W (``receiver.window``) the
    bins' noise is ``W n`` (``N_bin`` that of ``n``, before the window), so ``var = |W^T g|**2 * N_bin/2``. None for an estimator autograd cannot follow."""
    su = level.setup
    s = su.system
    y = tone.detach().to(torch.complex128).clone().requires_grad_(True)
    try:
        with torch.enable_grad():
            est = estimate_range_m(y, su.window_bins.start, 1 / s.pulse_length_s, su.chirp_rate_hz_s, su.scene.gate_m,
                                   su.cfg.receiver.estimator, level.dft_length, su.range_window)
            (grad,) = torch.autograd.grad(est.sum(), y, allow_unused=True)
    except RuntimeError:
        return None
    if grad is None:
        return None
    if su.range_window is not None:  # windowed noise W*n: var = |W^T g|**2 * N_bin/2 (W's kernel is symmetric)
        grad = su.range_window(grad)
    return torch.sqrt((grad.abs() ** 2).sum(-1) * n_bin / 2)


def range_error_m(tone, n_bin, snr_cells, bias, kt, level) -> tuple[torch.Tensor | None, ...]:
    """RMS range error [m], the spread above threshold and the mean error [m], per scene row, of the
    configured estimator: with probability ``1 - p_o`` the peak is found (error ``bias`` plus the linearised
    spread, :func:`linearised_std_m`, at most that of an estimate uniform over the three bins the peak
    search accepts, ``3*cell/sqrt(12)``: the linearisation's ``1/sqrt(SNR)`` grows without bound below
    threshold, where a peak found there lies in them), with ``p_o`` (:func:`outlier_probability` of
    every cell's signal over noise, ``snr_cells``) a bin more than one from the peak wins and the
    error is that bin's range offset, uniform over them (so the mean error is ``(1 - p_o)*bias + p_o*``
    their mean offset: a window not centred on the target pulls the mean of a run below threshold).
    ``(None, None, None)`` when the estimator's spread cannot be propagated."""
    spread = linearised_std_m(tone, n_bin, level)
    if spread is None:
        return None, None, None
    su = level.setup
    K = tone.shape[-1]
    cell_m = SPEED_OF_LIGHT_M_S / su.system.pulse_length_s / (2 * su.chirp_rate_hz_s)  # one bin in range
    spread = spread.clamp_max(3 * cell_m / math.sqrt(12))
    r_axis = su.scene.gate_m + SPEED_OF_LIGHT_M_S * (torch.arange(K, dtype=torch.float64) + su.window_bins.start) \
        / su.system.pulse_length_s / (2 * su.chirp_rate_hz_s)
    truth = su.scene.range_m.reshape(-1, 1).to(torch.float64)
    far = ((torch.arange(K).unsqueeze(0) - kt).abs() > 1).to(torch.float64)
    outlier_ms = ((r_axis - truth) ** 2 * far).sum(-1) / far.sum(-1)
    outlier_mean = ((r_axis - truth) * far).sum(-1) / far.sum(-1)
    p_o = outlier_probability(snr_cells, kt)
    noise_free = (n_bin.reshape(-1) == 0).expand(p_o.shape[0])  # every cell's SNR infinite: no order to weigh
    if bool(noise_free.any()):  # the peak search finds the strongest cell itself: an outlier or not
        off = ((tone.abs().argmax(-1) - kt.reshape(-1)).abs() > 1).to(torch.float64).expand(p_o.shape[0])
        p_o = torch.where(noise_free, off, p_o)
    rmse = torch.sqrt((1 - p_o) * (bias**2 + spread**2) + p_o * outlier_ms)
    return rmse, spread, (1 - p_o) * bias + p_o * outlier_mean
