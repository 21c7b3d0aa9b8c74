"""Detection: thresholds for a false-alarm probability, CA-CFAR, Monte Carlo rates with Wilson
intervals, and the analytic references (Marcum Q, Albersheim).

The cell under test is a bin of the integrated range spectrum, ``|Y_k|**2``. With circular
complex Gaussian noise of mean power ``N`` its power is exponential: ``P(|Y|**2 > eta*N) =
exp(-eta)``, so a per-cell false-alarm probability ``Pfa`` needs ``eta = -ln(Pfa)`` when N is
known (:func:`threshold_factor`). A tone of SNR ``s = |A|**2/N`` exceeds it with probability
``Q1(sqrt(2*s), sqrt(2*eta))`` (:func:`detection_probability_known_tone`; Marcum's Q, the
non-central chi-square survival function with 2 degrees of freedom).

Cell-averaging CFAR (:func:`ca_cfar`) estimates N from ``2*train`` cells around the cell under
test (``guard`` cells each side excluded); for exponential noise the factor
``alpha = M*(Pfa**(-1/M) - 1)`` (M training cells) gives exactly ``Pfa`` (Richards,
*Fundamentals of Radar Signal Processing*, sec. 6.5).
"""

from __future__ import annotations

import math

import torch


def threshold_factor(pfa: float) -> float:
    """``eta = -ln(Pfa)``: the threshold over a known mean noise power for a per-cell Pfa."""
    if not 0 < pfa < 1:
        raise ValueError(f"pfa = {pfa} is invalid: must be in (0, 1)")
    return -math.log(pfa)


def empirical_threshold(noise_power: torch.Tensor, pfa: float) -> float:
    """The (1 - Pfa) quantile of cell powers from noise-only runs (any shape)."""
    flat = noise_power.reshape(-1).to(torch.float64)
    if flat.numel() * pfa < 10:
        raise ValueError(f"{flat.numel()} noise cells are too few for Pfa = {pfa}: need >= {math.ceil(10 / pfa)}")
    return float(torch.quantile(flat, 1 - pfa)) if flat.numel() <= 16_000_000 else float(
        torch.sort(flat).values[int((1 - pfa) * flat.numel())])


def marcum_q1(a: torch.Tensor | float, b: torch.Tensor | float, points: int = 20001) -> torch.Tensor:
    """First-order Marcum Q ``Q1(a, b) = int_b^inf x*exp(-(x**2 + a**2)/2)*I0(a*x) dx``.

    Simpson quadrature of the Rice density with the scaled Bessel function ``i0e`` (good to
    ~1e-10 absolute against scipy's non-central chi-square); broadcasts over ``a`` and ``b``.
    """
    a = torch.as_tensor(a, dtype=torch.float64)
    b = torch.as_tensor(b, dtype=torch.float64)
    a, b = torch.broadcast_tensors(a, b)
    top = torch.maximum(a, b) + 40.0
    u = torch.linspace(0.0, 1.0, points, dtype=torch.float64)
    x = b.unsqueeze(-1) + (top - b).unsqueeze(-1) * u
    pdf = x * torch.exp(-0.5 * (x - a.unsqueeze(-1)) ** 2) * torch.special.i0e(a.unsqueeze(-1) * x)
    w = torch.ones(points, dtype=torch.float64)
    w[1:-1:2], w[2:-1:2] = 4.0, 2.0  # Simpson's rule (points odd)
    h = (top - b) / (points - 1)
    return ((pdf * w).sum(-1) * h / 3).clamp(0.0, 1.0)


def detection_probability_known_tone(snr, pfa: float) -> torch.Tensor:
    """Pd of one cell with a tone of SNR ``snr`` (ratio) at the known-noise threshold for ``pfa``."""
    snr = torch.as_tensor(snr, dtype=torch.float64)
    return marcum_q1(torch.sqrt(2 * snr), math.sqrt(2 * threshold_factor(pfa)))


def albersheim_snr_db(pd: float, pfa: float, pulses: int = 1) -> float:
    """Albersheim's equation: the single-pulse SNR [dB] an envelope detector needs for (Pd, Pfa)
    after non-coherent integration of ``pulses`` pulses (valid 0.1 <= Pd <= 0.9, 1e-7 <= Pfa
    <= 1e-3, 1 <= N <= 8096; accurate to ~0.2 dB). For N = 1 it approximates the known-tone
    detector above; the SNR is the signal-to-noise power ratio of the cell."""
    a = math.log(0.62 / pfa)
    b = math.log(pd / (1 - pd))
    return -5 * math.log10(pulses) + (6.2 + 4.54 / math.sqrt(pulses + 0.44)) * math.log10(a + 0.12 * a * b + 1.7 * b)


def wilson_interval(successes: int | float, trials: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion."""
    if trials <= 0:
        return (0.0, 1.0)
    z = _z(confidence)
    p = successes / trials
    den = 1 + z * z / trials
    centre = (p + z * z / (2 * trials)) / den
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / den
    return (max(0.0, centre - half), min(1.0, centre + half))


def _z(confidence: float) -> float:
    return math.sqrt(2) * float(torch.special.erfinv(torch.tensor(confidence, dtype=torch.float64)))


def ca_cfar(power: torch.Tensor, pfa: float, train: int = 16, guard: int = 2) -> tuple[torch.Tensor, torch.Tensor]:
    """Cell-averaging CFAR along the last axis of ``power`` (..., K).

    Returns ``(detections, threshold)``, both (..., K). Cells whose training window runs off
    the edge use the cells that exist (M counts them), so the edges keep the same Pfa.
    """
    K = power.shape[-1]
    p = power.to(torch.float64)
    csum = torch.nn.functional.pad(torch.cumsum(p, -1), (1, 0))
    idx = torch.arange(K, device=p.device)

    def window_sum(lo, hi):  # sum of cells [lo, hi), clipped to the array
        lo, hi = lo.clamp(0, K), hi.clamp(0, K)
        return csum[..., hi] - csum[..., lo], (hi - lo)

    s_left, m_left = window_sum(idx - guard - train, idx - guard)
    s_right, m_right = window_sum(idx + guard + 1, idx + guard + 1 + train)
    m = (m_left + m_right).to(torch.float64)
    noise = (s_left + s_right) / m
    alpha = m * (pfa ** (-1 / m) - 1)
    threshold = alpha * noise
    return p > threshold, threshold
