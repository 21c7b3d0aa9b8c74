"""Detection: thresholds for a false-alarm probability, CA-CFAR, Monte Carlo rates with Wilson
intervals, and the analytic references (Marcum Q, Albersheim).

The cell under test is a bin of the integrated range spectrum, ``|Y_k|**2``. With circular
complex Gaussian noise of mean power ``N`` its power is exponential: ``P(|Y|**2 > eta*N) =
exp(-eta)``, so a per-cell false-alarm probability ``Pfa`` needs ``eta = -ln(Pfa)`` when N is
known (:func:`threshold_factor`; against a floor estimated from M cells a noise cell exceeds it with
probability ``(1 + eta/M)**-M``, 1.11 Pfa at Pfa 1e-4 and M = 411: ``docs/conventions.md``). A
tone of SNR ``s = |A|**2/N`` exceeds it with probability ``Q1(sqrt(2*s), sqrt(2*eta))``
(:func:`detection_probability_known_tone`; Marcum's Q, the non-central chi-square survival
function with 2 degrees of freedom).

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
    """First-order Marcum Q ``Q1(a, b) = int_b^inf x*exp(-(x**2 + a**2)/2)*I0(a*x) dx``, the
    survival function of the non-central chi-square with 2 degrees of freedom:
    ``Q1(a, b) = ncx2.sf(b**2, df=2, nc=a**2)``; broadcasts over ``a`` and ``b``.

    Evaluated by ``scipy.stats.ncx2.sf`` (~1e-14 relative where ``Q1 > 1e-12``; it underflows to
    0 below ~1e-250) and returned as float64 on the inputs' device. Where a gradient is wanted
    (grad enabled and ``a`` or ``b`` requires it) it is :func:`marcum_q1_quadrature` instead,
    which is differentiable in torch (``points`` is its number of nodes)."""
    a = torch.as_tensor(a, dtype=torch.float64)
    b = torch.as_tensor(b, dtype=torch.float64, device=a.device)
    if torch.is_grad_enabled() and (a.requires_grad or b.requires_grad):
        return marcum_q1_quadrature(a, b, points)
    from scipy.stats import ncx2  # noqa: PLC0415 - scipy.stats takes a while to import

    a, b = torch.broadcast_tensors(a, b)
    an, bn = a.detach().cpu().numpy(), b.detach().cpu().numpy()
    q = ncx2.sf(bn * bn, 2, an * an)
    return torch.as_tensor(q, dtype=torch.float64).reshape(a.shape).to(a.device)


def marcum_q1_quadrature(a: torch.Tensor | float, b: torch.Tensor | float, points: int = 20001) -> torch.Tensor:
    """:func:`marcum_q1` in torch, differentiable in ``a`` and ``b`` and on any device: Simpson
    quadrature of the Rice density with the scaled Bessel function ``i0e`` over ``[b, max(a, b) +
    40]`` with ``points`` (odd) nodes per element (with the default, ~1e-12 absolute and ~1e-9
    relative where ``Q1 > 1e-12``; memory ``points`` float64 per element)."""
    a = torch.as_tensor(a, dtype=torch.float64)
    b = torch.as_tensor(b, dtype=torch.float64, device=a.device)
    a, b = torch.broadcast_tensors(a, b)
    top = torch.maximum(a, b) + 40.0
    u = torch.linspace(0.0, 1.0, points, dtype=torch.float64, device=a.device)
    x = b.unsqueeze(-1) + (top - b).unsqueeze(-1) * u
    pdf = x * torch.exp(-0.5 * (x - a.unsqueeze(-1)) ** 2) * torch.special.i0e(a.unsqueeze(-1) * x)
    w = torch.ones(points, dtype=torch.float64, device=a.device)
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
    """Wilson score interval for a binomial proportion (Wilson 1927; Newcombe 1998, method 3):
    ``centre +- z/(2*(n + z**2))*sqrt(4*n*p*q + z**2)``, ``centre = (2*n*p + z**2)/(2*(n + z**2))``,
    ``z`` the normal quantile at ``(1 + confidence)/2``; the bound at ``p = 0`` is 0 and at ``p = 1``
    is 1. ``successes`` a whole number in ``[0, trials]``; ``(0, 1)`` for no trials. The same
    arithmetic as ``scipy.stats.binomtest(k, n).proportion_ci(confidence, method="wilson")``, so
    the same bits (``tests/test_detection.py``), without importing ``scipy.stats`` (1 to 4 s, once
    per process: every run reports its detection probability's interval)."""
    if trials <= 0:
        return (0.0, 1.0)
    k = float(successes)
    if not (k.is_integer() and 0 <= k <= trials):
        raise ValueError(f"successes = {successes} is invalid: must be a whole number in [0, trials = {trials}]")
    from scipy.special import ndtri  # noqa: PLC0415

    n = int(trials)
    p = int(k) / n
    z = float(ndtri(0.5 + 0.5 * confidence))
    denom = 2 * (n + z**2)
    centre = (2 * n * p + z**2) / denom
    delta = z / denom * math.sqrt(4 * n * p * (1 - p) + z**2)
    return (0.0 if k == 0 else float(centre - delta), 1.0 if k == n else float(centre + delta))


def ca_noise(power: torch.Tensor, train: int = 16, guard: int = 2) -> tuple[torch.Tensor, torch.Tensor]:
    """Cell averaging's noise level of each cell along the last axis of ``power`` (..., K): the
    mean of up to ``train`` cells each side beyond ``guard`` guard cells, and their count M
    (fewer where the window runs off the edge), both (..., K)."""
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
    return (s_left + s_right) / m, m


def ca_cfar(power: torch.Tensor, pfa: float, train: int = 16, guard: int = 2) -> tuple[torch.Tensor, torch.Tensor]:
    """Cell-averaging CFAR along the last axis of ``power`` (..., K).

    Returns ``(detections, threshold)``, both (..., K): the threshold ``alpha*N``,
    ``alpha = M*(Pfa**(-1/M) - 1)`` with N and M from :func:`ca_noise`. Cells whose training
    window runs off the edge use the cells that exist (M counts them), so the edges keep the same Pfa.
    """
    noise, m = ca_noise(power, train, guard)
    threshold = m * (pfa ** (-1 / m) - 1) * noise
    return power.to(torch.float64) > threshold, threshold
