"""Range read-out and figures of merit from the integrated range spectrum.

``Y``: ``(trials, K)`` complex, the bins ``k = 1..K`` of the range window at ``k/T`` Hz.

* Peak search with sub-bin interpolation: ``parabolic`` (a parabola through the magnitudes of
  the peak and its neighbours) or ``candan`` (Candan 2011, the bias-corrected form of
  Jacobsen's complex estimator: ``delta = tan(pi/N)/(pi/N) * Re[(Y[k-1] - Y[k+1]) /
  (2*Y[k] - Y[k-1] - Y[k+1])]``). Range from eq. 3-22, ``R = R_gate + c*f_b/(2*k)``.
* Output SNR as DESIGN.md defines it: ``S = mean_trials |Y[k_t]|**2`` at the bin nearest the
  true beat, ``N = mean`` over trials and window bins more than 8 bins from ``k_t``,
  ``SNR = (S - N)/N``, with a 95 % interval from the spread of ``|Y_i[k_t]|**2`` over trials.
* Detection at a simple threshold: a trial detects the target when its strongest bin lies
  within one bin of ``k_t`` and exceeds ``-ln(Pfa)`` times that trial's noise level (the mean
  of its bins more than 8 bins from the peak); ``-ln(Pfa)`` is the threshold of an
  exponentially distributed noise power for a per-cell false-alarm probability ``Pfa``.
"""

from __future__ import annotations

import math

import torch

from torchladar.budget import range_from_beat_m

GUARD_BINS = 8


def interpolate_peak(spectrum: torch.Tensor, method: str = "candan", dft_length: int | None = None
                     ) -> tuple[torch.Tensor, torch.Tensor]:
    """Peak index (within the given bins) and sub-bin offset ``delta`` in (-0.5, 0.5].

    ``spectrum``: ``(..., K)`` complex. Returns ``(k, delta)``; the peak is at ``k + delta``.
    """
    power = spectrum.abs() ** 2
    k = power.argmax(dim=-1)
    K = spectrum.shape[-1]
    km, kp = (k - 1).clamp(0, K - 1), (k + 1).clamp(0, K - 1)
    take = lambda idx: spectrum.gather(-1, idx.unsqueeze(-1)).squeeze(-1)  # noqa: E731
    y0, ym, yp = take(k), take(km), take(kp)
    if method == "parabolic":
        a0, am, ap = y0.abs(), ym.abs(), yp.abs()
        den = am - 2 * a0 + ap
        delta = torch.where(den != 0, 0.5 * (am - ap) / den, torch.zeros_like(den))
    elif method == "candan":
        den = 2 * y0 - ym - yp
        ratio = torch.where(den != 0, (ym - yp) / torch.where(den != 0, den, torch.ones_like(den)),
                            torch.zeros_like(den))
        n = dft_length or K
        delta = math.tan(math.pi / n) / (math.pi / n) * ratio.real
    else:
        raise ValueError(f"method = {method!r} is invalid: use 'candan' or 'parabolic'")
    edge = (k == 0) | (k == K - 1)
    delta = torch.where(edge, torch.zeros_like(delta), delta.clamp(-0.5, 0.5))
    return k, delta


def estimate_range_m(spectrum: torch.Tensor, first_bin: int, bin_hz: float, chirp_rate_hz_s: float,
                     gate_m: float, method: str = "candan", dft_length: int | None = None
                     ) -> torch.Tensor:
    """Range estimate per trial [m] (float64) from the range-window spectrum."""
    k, delta = interpolate_peak(spectrum, method, dft_length)
    beat_hz = (k.to(torch.float64) + first_bin + delta.to(torch.float64)) * bin_hz
    return range_from_beat_m(beat_hz, chirp_rate_hz_s, gate_m)


def output_snr(spectrum: torch.Tensor, true_bin: torch.Tensor | int) -> dict[str, float | None]:
    """DESIGN.md's output SNR of ``spectrum`` ``(trials, K)`` at window index ``true_bin``.

    Returns the signal and noise levels, the linear SNR, its dB value (``None`` when S <= N:
    no measurable signal) and a 95 % interval in dB (``None`` ends where the bound is <= 0).
    """
    power = (spectrum.abs() ** 2).to(torch.float64)
    trials, K = power.shape
    kt = torch.as_tensor(true_bin, device=power.device).reshape(-1).expand(trials)
    s_i = power.gather(-1, kt.unsqueeze(-1)).squeeze(-1)
    idx = torch.arange(K, device=power.device)
    far = (idx.unsqueeze(0) - kt.unsqueeze(-1)).abs() > GUARD_BINS
    n = float(power[far].mean())
    s = float(s_i.mean())
    se = float(s_i.std(unbiased=True)) / math.sqrt(trials) if trials > 1 else float("nan")
    snr = (s - n) / n if n > 0 else float("inf")
    db = lambda x: 10 * math.log10(x) if x > 0 and math.isfinite(x) else None  # noqa: E731
    lo, hi = (s - 1.96 * se - n) / n, (s + 1.96 * se - n) / n
    return {"signal_power": s, "noise_power": n, "output_snr": snr, "output_snr_db": db(snr),
            "output_snr_db_ci95": [db(lo), db(hi)] if math.isfinite(se) else [None, None]}


def detect(spectrum: torch.Tensor, true_bin: torch.Tensor | int, pfa: float) -> torch.Tensor:
    """Per-trial detection (bool) at the threshold ``-ln(pfa)`` times the trial's noise level."""
    power = (spectrum.abs() ** 2).to(torch.float64)
    trials, K = power.shape
    peak = power.argmax(dim=-1)
    idx = torch.arange(K, device=power.device)
    far = (idx.unsqueeze(0) - peak.unsqueeze(-1)).abs() > GUARD_BINS
    noise = (power * far).sum(-1) / far.sum(-1)
    kt = torch.as_tensor(true_bin, device=power.device).reshape(-1).expand(trials)
    return (power.max(dim=-1).values > -math.log(pfa) * noise) & ((peak - kt).abs() <= 1)
