"""``budget``: the run's figures of merit in closed form, without a random number.

The deterministic range-window spectrum is the beat level's (:meth:`BeatLevel.tone_bins`); the
noise in each bin has the expectation ``E|N_k|**2`` of the beat level's noise model, divided
by N for N pulses. Then, as ``docs/conventions.md`` defines them,

* output SNR: ``S = |Y_k_t|**2 + N_bin``, ``N = N_bin + mean over the far bins of |Y_k|**2``
  (the deterministic sidelobes count as noise there too), ``SNR = (S - N)/N``;
* range: the estimator applied to the noise-free spectrum gives the bias; the spread is eq.
  3-1, ``sigma_R = c/(2*B*sqrt(2*SNR))``; RMSE = sqrt(bias**2 + sigma_R**2);
* detection: a known tone of SNR ``s`` in circular Gaussian noise exceeds ``eta = -ln(Pfa)``
  times the noise power with probability ``Q1(sqrt(2*s), sqrt(2*eta))`` (Marcum Q).

Exact in expectation for the linear receiver; for the envelope receiver only above threshold.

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
"""

from __future__ import annotations

import math

import torch

from torchladar.budget import range_accuracy_m
from torchladar.detection import marcum_q1
from torchladar.estimation import GUARD_BINS, estimate_range_m
from torchladar.impairments import coherent_gain, pulse_doppler_phase
from torchladar.units import finite_db


def closed_form(level, true_idx: torch.Tensor) -> dict:
    """Figures of merit of the beat-level model ``level`` in expectation."""
    su = level.setup
    s, cfg = su.system, su.cfg
    pulses = cfg.sim.pulses
    tone = level.tone_bins(su.scene)  # (scenes, K)
    imp = su.impairments  # what the closed form cannot model was refused (validation.validate_run)
    if imp.doppler_hz != 0.0 and pulses > 1 and not level.envelope:
        tone = tone * pulse_doppler_phase(imp.doppler_hz, pulses, imp.pri_s).mean()
    gain = coherent_gain(imp.target, pulses, imp.rician_k, imp.rho) if not level.envelope else 1.0
    n_bin = level.expected_noise_per_bin() / pulses  # (scenes,)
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
                           cfg.receiver.estimator, level.dft_length)
    truth = su.scene.range_m.expand(rows) if su.scene.range_m.numel() == 1 else su.scene.range_m
    bias = est - truth
    sig_bin = p.gather(-1, kt).squeeze(-1)
    snr_bin = torch.where(n_bin > 0, sig_bin / torch.where(n_bin > 0, n_bin, torch.ones_like(n_bin)),
                          torch.full_like(n_bin, math.inf))  # noise-free: infinite SNR, not 0
    spread = range_accuracy_m(s.chirp_bandwidth_hz, snr_bin.clamp_min(1e-300))
    eta = -math.log(cfg.receiver.detection_pfa)
    if imp.target in ("speckle", "mixture") and not level.envelope:
        k = 0.0 if imp.target == "speckle" else imp.rician_k
        steady = snr_bin * (k / (k + 1.0)) / gain  # the glint part's power over N_bin
        v = 1.0 + (snr_bin - snr_bin * (k / (k + 1.0)) / gain)  # noise + the speckle part, over N_bin
        pd = marcum_q1(torch.sqrt(2 * steady / v), torch.sqrt(2 * eta / v))
    else:
        pd = marcum_q1(torch.sqrt(2 * snr_bin.clamp_max(1e6)), math.sqrt(2 * eta))  # noise-free: Pd -> 1
    db = finite_db(snr)
    return {
        "signal_power": S, "noise_power": N, "output_snr": snr, "output_snr_db": db,
        "output_snr_db_ci95": [db, db],
        "range_rmse_m": float(torch.sqrt(torch.mean(bias**2 + spread**2))),
        "range_bias_m": float(bias.mean()), "range_std_m": float(spread.mean()),
        "detection_probability": float(pd.mean()),
        "range_estimates_m": est.expand(trials) if rows == 1 else est,
    }
