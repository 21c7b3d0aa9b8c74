"""Detection without the truth: CFAR on the integrated range spectrum, a detection list per trial,
and its score against the truth afterwards.

``receiver.cfar.method``:

* ``ca``, cell averaging: the noise level of a cell is the mean power of ``2*train`` training
  cells around it (``guard`` cells each side left out), the threshold ``alpha*N`` with
  ``alpha = M*(Pfa**(-1/M) - 1)`` for M training cells, exact for exponential noise powers
  (:func:`torchladar.detection.ca_cfar`; Richards, *Fundamentals of Radar Signal Processing*,
  sec. 6.5);
* ``os``, ordered statistic: the noise level is the ``rank``-th smallest of the training cells'
  powers (default ``rank = 3M/4``, rounded), robust to a second target among them; the factor
  ``alpha`` solves ``Pfa = prod_{i=0}^{rank-1} (M - i)/(M - i + alpha)`` (Rohling 1983), by bisection;
* ``none``: no CFAR (the default).

With a range window (``receiver.window``) neighbouring cells' noise is correlated: cell averaging's
factor is then computed for the window's correlation (:func:`windowed_ca_alpha`, exact for noise
white before the window, the guard cells spanning the window's reach), and ``os``, whose factor
assumes independent cells, is refused.

The design ``receiver.cfar.pfa`` is the per-cell probability that a noise cell exceeds its
threshold. The cells that exceed it are grouped into detections: a detection is an exceeding
cell that is a local maximum (at least both neighbours' power), its range interpolated by the
configured estimator from the cell and its neighbours (``zoom``, which refines one global peak,
uses ``candan`` here), its power ``|Y|^2`` in dB (re 1 A^2) and its SNR estimate, the power over
the CFAR's noise level (for ``os``, the ordered statistic over :func:`os_mean_factor`: an unbiased
estimate of the mean noise power).

Scoring matches detections to the truth within ``receiver.cfar.match_bins`` bins of the true
beat: a trial whose target has a detection that close is a CFAR detection
(``cfar_detection_probability``); an exceeding cell farther than ``GUARD`` bins from the true beat
is a false alarm, counted per noise cell (``cfar_false_alarm_rate``, to compare with the design
Pfa), and a detection that matches no target is listed with ``target = -1``.
"""

from __future__ import annotations

import functools
import math

import torch

from torchladar.detection import ca_noise
from torchladar.estimation import GUARD_BINS, interpolate_peak, oversampled_spectrum, zoom_refine

METHODS = ("none", "ca", "os")


def os_alpha(pfa: float, train_cells: int, rank: int) -> float:
    """The OS-CFAR factor: ``Pfa = prod_{i<rank} (M - i)/(M - i + alpha)`` solved for ``alpha`` (bisection)."""
    def pfa_of(alpha: float) -> float:
        return math.exp(sum(math.log((train_cells - i) / (train_cells - i + alpha)) for i in range(rank)))

    lo, hi = 0.0, 1.0
    while pfa_of(hi) > pfa:
        hi *= 2
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if pfa_of(mid) > pfa else (lo, mid)
    return 0.5 * (lo + hi)


def os_noise(power: torch.Tensor, train: int = 16, guard: int = 2, rank: int | None = None) -> torch.Tensor:
    """The ordered statistic's noise level of each cell along the last axis of ``power`` (..., K):
    the ``rank``-th smallest (default ``3M/4``) of its ``M = 2*train`` training cells.

    A cell nearer an edge than ``guard + train`` takes the training cells its side lacks from the
    other side (beyond its guard cells there), so every cell has ``2*train`` of them."""
    p = power.to(torch.float64)
    cells = os_cells(p.shape[-1], train, guard, p.device)
    return p[..., cells].kthvalue(os_rank(train, rank), dim=-1).values


def os_cells(K: int, train: int, guard: int, device=None) -> torch.Tensor:
    """The ordered statistic's ``2*train`` training cells of each of ``K`` cells, ``(K, 2*train)``
    indices: ``train`` each side beyond ``guard``, those an edge cuts taken from the other side."""
    M = 2 * train
    if K < M + 2 * guard + 1:
        raise ValueError(f"os-CFAR needs at least {M + 2 * guard + 1} bins (2*train + 2*guard + 1): the window has {K}")
    idx = torch.arange(K, device=device).unsqueeze(-1)
    # nl cells left of the guard, M - nl right of it: train each side, fewer on a side the edge cuts
    left_room, right_room = (idx - guard).clamp_min(0), (K - 1 - idx - guard).clamp_min(0)
    nl = torch.minimum(left_room, torch.full_like(idx, train))
    nl = M - torch.minimum(M - nl, right_room)
    j = torch.arange(M, device=device)
    return torch.where(j < nl, idx - guard - nl + j, idx + guard + 1 + (j - nl))  # never the cell under test


def os_rank(train: int, rank: int | None) -> int:
    """The ordered statistic's rank: as given, or 3/4 of the ``2*train`` training cells."""
    return rank if rank is not None else max(1, round(1.5 * train))


def os_cfar(power: torch.Tensor, pfa: float, train: int = 16, guard: int = 2, rank: int | None = None
            ) -> tuple[torch.Tensor, torch.Tensor]:
    """Ordered-statistic CFAR along the last axis of ``power`` (..., K): ``(detections, threshold)``,
    the threshold :func:`os_alpha` times :func:`os_noise`."""
    threshold = os_alpha(pfa, 2 * train, os_rank(train, rank)) * os_noise(power, train, guard, rank)
    return power.to(torch.float64) > threshold, threshold


@functools.lru_cache(maxsize=16)
def windowed_ca_alpha(bins: int, kernel: tuple[float, ...], train: int, guard: int, pfa: float) -> torch.Tensor:
    """The CA-CFAR factor of each of ``bins`` cells for noise that was white before a range window
    of taps ``kernel`` (:attr:`~torchladar.windows.RangeWindow.kernel`), ``(bins,)`` float64.

    The windowed noise is ``z = W n`` (W the bins' convolution, zero outside the window: the edges
    included), of covariance ``C = W W^T``. With ``guard`` at least the window's reach (2M bins)
    the cell under test is independent of its training cells ``T``, whose mean power ``N`` is a
    quadratic form of a Gaussian vector, so (the Laplace transform of a quadratic form)::

        P(|z_i|**2 > alpha*N) = E[exp(-alpha*N/C_ii)] = prod_j 1/(1 + alpha*mu_j/(m*C_ii)),

    ``mu_j`` the eigenvalues of ``C[T, T]``, ``m = |T|``; solved for ``alpha`` by bisection. For
    independent cells (``C = I``) it is ``m*(Pfa**(-1/m) - 1)``: cell averaging's own factor."""
    cov = window_covariance(bins, kernel)
    idx = torch.arange(bins)
    cells = torch.cat([idx.unsqueeze(-1) - guard - train + torch.arange(train),
                       idx.unsqueeze(-1) + guard + 1 + torch.arange(train)], dim=-1)  # (bins, 2*train)
    inside = (cells >= 0) & (cells < bins)
    safe = cells.clamp(0, bins - 1)
    sub = cov[safe.unsqueeze(-1), safe.unsqueeze(-2)] * (inside.unsqueeze(-1) & inside.unsqueeze(-2))
    mu = torch.linalg.eigvalsh(sub).clamp_min(0.0)  # (bins, 2*train); the cells off the edge give 0
    return quadratic_form_factor(mu / (inside.sum(-1, keepdim=True) * cov.diagonal().unsqueeze(-1)), pfa)


def window_covariance(bins: int, kernel: tuple[float, ...]) -> torch.Tensor:
    """``C = W W^T`` (float64, ``(bins, bins)``): the covariance of white noise of unit power per
    bin after the range window's convolution ``W`` (taps ``kernel``, zero outside the bins)."""
    M = (len(kernel) - 1) // 2
    c = torch.tensor(kernel, dtype=torch.float64)
    idx = torch.arange(bins)
    w = torch.zeros(bins, bins, dtype=torch.float64)
    for j in range(-M, M + 1):  # W[k, k - j] = c_j
        rows = idx[(idx - j >= 0) & (idx - j < bins)]
        w[rows, rows - j] = c[j + M]
    return w @ w.T


def quadratic_form_factor(scale: torch.Tensor, pfa: float) -> torch.Tensor:
    """``alpha`` per row of ``scale`` (..., m) with ``prod_j 1/(1 + alpha*scale_j) = pfa`` (bisection):
    the probability that an exponential cell of unit mean exceeds ``alpha`` times an independent
    Gaussian quadratic form whose normalised eigenvalues are ``scale``."""
    log_pfa = math.log(pfa)
    shape = scale.shape[:-1]
    lo, hi = torch.zeros(shape, dtype=torch.float64), torch.ones(shape, dtype=torch.float64)
    while bool((-(torch.log1p(hi.unsqueeze(-1) * scale)).sum(-1) > log_pfa).any()):
        hi = hi * 2
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        above = -(torch.log1p(mid.unsqueeze(-1) * scale)).sum(-1) > log_pfa  # Pfa(mid) still above the design
        lo, hi = torch.where(above, mid, lo), torch.where(above, hi, mid)
    return 0.5 * (lo + hi)


@functools.lru_cache(maxsize=16)
def windowed_threshold_factor(far_bins: int, kernel: tuple[float, ...], pfa: float) -> float:
    """The simple threshold's factor over a trial's noise floor (the mean of its ``far_bins`` bins
    far from the peak, :func:`~torchladar.estimation.trial_levels`) with a range window of taps
    ``kernel``: :func:`quadratic_form_factor` of that mean's eigenvalues (the interior covariance of
    ``far_bins`` contiguous bins: the floor's bins are far from the cell, and from the range window's
    edges but for a few), so that a noise cell exceeds it with probability ``pfa``. The window's
    correlated bins make the floor spread more than ``far_bins`` independent ones would (-ln(Pfa),
    which treats it as known, would give 1.14 Pfa for Blackman-Harris at Pfa 1e-3)."""
    M = (len(kernel) - 1) // 2
    cov = window_covariance(far_bins + 2 * M, kernel)[M:M + far_bins, M:M + far_bins]  # interior: no edge taper
    mu = torch.linalg.eigvalsh(cov).clamp_min(0.0)
    return float(quadratic_form_factor((mu / (far_bins * cov.diagonal().mean())).unsqueeze(0), pfa)[0])


def threshold_factor(su) -> float:
    """The simple threshold's factor over a trial's noise floor for a setup ``su`` (coherent
    integration; :func:`torchladar.readout.detection_threshold`): ``-ln(Pfa)``, or with a range
    window :func:`windowed_threshold_factor` for the noise floor of correlated bins."""
    pfa = float(su.cfg.receiver.detection_pfa)
    window = su.range_window
    if window is None:
        return -math.log(pfa)
    return windowed_threshold_factor(len(su.window_bins) - (2 * GUARD_BINS + 1), window.kernel, pfa)


def cfar_threshold(power: torch.Tensor, cfg, window=None) -> tuple[torch.Tensor, torch.Tensor]:
    """``receiver.cfar``'s threshold ``alpha*N`` and noise level ``N`` of each cell of ``power`` (..., K);
    ``window``: the range window of the bins (cell averaging's factor for its correlated cells,
    :func:`windowed_ca_alpha`; validation refuses ``os`` with a window)."""
    if cfg.method == "ca":
        noise, m = ca_noise(power, cfg.train, cfg.guard)
        if window is not None:
            alpha = windowed_ca_alpha(power.shape[-1], window.kernel, cfg.train, cfg.guard, float(cfg.pfa))
            return alpha.to(power.device) * noise, noise
        alpha = m * (cfg.pfa ** (-1 / m) - 1)
    else:  # the threshold from the ordered statistic; the noise level its mean-unbiased scaling
        statistic = os_noise(power, cfg.train, cfg.guard, cfg.rank)
        rank = os_rank(cfg.train, cfg.rank)
        threshold = os_alpha(cfg.pfa, 2 * cfg.train, rank) * statistic
        return threshold, statistic / os_mean_factor(2 * cfg.train, rank)
    return alpha * noise, noise


def os_mean_factor(train_cells: int, rank: int) -> float:
    """``E[x_(rank)]/mu`` for the ``rank``-th smallest of ``M = train_cells`` exponential powers of
    mean ``mu``: ``sum_{i=M-rank+1}^{M} 1/i`` (the OS-CFAR's statistic over the mean noise power;
    3/4 of 32 cells: 1.34)."""
    return sum(1.0 / i for i in range(train_cells - rank + 1, train_cells + 1))


def cfar(power: torch.Tensor, cfg, window=None) -> tuple[torch.Tensor, torch.Tensor]:
    """``receiver.cfar`` on ``power`` (..., K): the exceeding cells and the noise level of each."""
    threshold, noise = cfar_threshold(power, cfg, window)
    return power > threshold, noise


def detection_list(spectrum: torch.Tensor, power: torch.Tensor, cfg, estimator, first_bin: int, to_range_m,
                   dft_length: int | None, window=None) -> dict[str, torch.Tensor]:
    """:func:`bin_detections` on the DFT's bins, or with ``receiver.cfar.oversample`` > 1
    :func:`oversampled_detections`; ``window``: the range window of the bins."""
    if getattr(cfg, "oversample", 1) > 1:
        return oversampled_detections(spectrum, power, cfg, first_bin, to_range_m, dft_length, window)
    return bin_detections(spectrum, power, cfg, estimator, first_bin, to_range_m, dft_length, window)


def local_peaks(hit: torch.Tensor, power: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The exceeding cells that are local maxima (at least both neighbours' power): ``(row, cell)``."""
    left = torch.nn.functional.pad(power[..., :-1], (1, 0), value=-math.inf)
    right = torch.nn.functional.pad(power[..., 1:], (0, 1), value=-math.inf)
    return (hit & (power >= left) & (power >= right)).nonzero(as_tuple=True)


def oversampled_detections(spectrum: torch.Tensor, power: torch.Tensor, cfg, first_bin: int, to_range_m,
                           dft_length: int, window=None) -> dict[str, torch.Tensor]:
    """Detections on the spectrum interpolated ``F = receiver.cfar.oversample`` times finer than the
    bins (:func:`~torchladar.estimation.oversampled_spectrum`: zero padding), which tells apart two
    targets whose peaks fall in adjacent bins. Each interpolated cell is tested against the CFAR
    threshold of its nearest bin (the training cells are the DFT's bins, independent as the CFAR
    assumes; an interpolated noise cell has the bins' exponential distribution, so the per-cell
    Pfa holds for each interpolated cell). A detection's range is the maximiser of ``|Y(nu)|**2``
    near its cell (the ``zoom`` refinement, whatever ``receiver.estimator``: the three-bin
    estimators assume bins one apart; a windowed spectrum is a time-limited signal's too, so its
    DTFT interpolates the same way). ``bin``: the detection's nearest bin; ``hit`` is per
    interpolated cell, ``oversample`` says how many per bin."""
    F = cfg.oversample
    threshold, noise = cfar_threshold(power, cfg, window)
    fine = oversampled_spectrum(spectrum, F, dft_length)
    fine_power = fine.real.square() + fine.imag.square()
    nearest = (torch.arange(fine.shape[-1], device=power.device) + F // 2) // F  # each cell's nearest bin
    hit = fine_power > threshold[..., nearest]
    row, j = local_peaks(hit, fine_power)
    at = torch.zeros(0, dtype=torch.float64, device=power.device)
    if len(j):
        centre = j.double() / F
        k = torch.floor(centre)
        at = k + zoom_refine(spectrum[row].to(torch.complex128), k.long(), centre - k, dft_length)
    p, n = fine_power[row, j], noise[row, nearest[j]]
    return {"row": row, "bin": torch.round(at).long(), "position": at, "range_m": to_range_m(at + first_bin),
            "power_db": 10 * torch.log10(p), "snr_db": 10 * torch.log10(p / n), "hit": hit, "oversample": F}


def bin_detections(spectrum: torch.Tensor, power: torch.Tensor, cfg, estimator, first_bin: int, to_range_m,
                   dft_length: int | None, window=None) -> dict[str, torch.Tensor]:
    """The detections of each trial of ``spectrum`` (trials, K), of powers ``power`` (float64,
    :func:`~torchladar.estimation.power_spectrum`): columns ``row`` (the trial's
    row in the chunk), ``bin``, ``range_m``, ``power_db``, ``snr_db`` (one entry per detection),
    and per cell the exceedances ``hit`` (trials, K). ``first_bin``: the window's first DFT bin;
    ``to_range_m``: fractional DFT bin -> range; ``dft_length``: the DFT's length (the
    estimators' bias correction); ``window``: the range window of the bins (the estimators' form for it)."""
    hit, noise = cfar(power, cfg, window)
    K = power.shape[-1]
    row, k = local_peaks(hit, power)
    # the estimator on each detection's cell and neighbours (edges: the cell alone)
    lo = (k - 1).clamp(0, K - 3)
    three = spectrum[row.unsqueeze(-1), lo.unsqueeze(-1) + torch.arange(3, device=k.device)]
    method = "candan" if estimator == "zoom" else estimator
    if len(k):
        centre, delta = interpolate_peak(three, method, dft_length, window)
        delta = torch.where(centre == (k - lo), delta.double(), torch.zeros_like(delta, dtype=torch.float64))
    else:
        delta = torch.zeros(0, dtype=torch.float64)
    at = (k.double() + delta + first_bin)
    p, n = power[row, k], noise[row, k]
    return {"row": row, "bin": k, "position": at - first_bin, "range_m": to_range_m(at),
            "power_db": 10 * torch.log10(p), "snr_db": 10 * torch.log10(p / n), "hit": hit}


def score(found: dict[str, torch.Tensor], true_idx: torch.Tensor, match_bins: float,
          true_doppler: torch.Tensor | None = None, doppler_cells: int = 0) -> dict[str, torch.Tensor]:
    """Match the detections to the truth: one target's bin ``true_idx`` per trial (``(trials,)``, a
    detection's cell within ``match_bins`` of it), or several targets' fractional window positions
    ``(trials or 1, targets)`` (a detection's interpolated position within ``match_bins`` of the
    nearest target's: two targets in adjacent bins are told apart). Returns ``target`` per detection
    (its target, or -1 for none), ``matched`` per trial (bool; ``(trials, targets)`` for several
    targets), and the false alarms: exceeding cells more than :data:`~torchladar.estimation.GUARD_BINS`
    bins from every target's, and the count of such cells (a range-Doppler ``hit``
    ``(trials, N, K)``: every Doppler cell of such a range bin). ``true_doppler``: several targets'
    fractional Doppler cells ``f_D,k*N*PRI`` ``(trials or 1, targets)`` on a map of ``doppler_cells``
    cells; a detection's distance to a target is then the larger of its range distance and its
    Doppler distance ``|found["doppler_position"] - true_doppler|`` (modulo N), so two targets in one
    range cell are told apart by their Dopplers."""
    hit = found["hit"]
    doppler_cells = hit.shape[1] if hit.ndim == 3 else 1
    if hit.ndim == 3:  # the map's exceedances per range bin (the false alarms below count its cells)
        cells_hit, hit = hit.sum(1), hit.any(1)
    trials, K = hit.shape
    several = true_idx.ndim == 2
    kt = (true_idx if several else true_idx.reshape(-1, 1)).expand(trials, -1)  # (trials, targets)
    at = found["position"] if several else found["bin"]
    distance = (at.unsqueeze(-1) - kt[found["row"]]).abs()  # (detections, targets)
    if true_doppler is not None:
        gap = (found["doppler_position"].unsqueeze(-1) - true_doppler.to(hit.device).expand(trials, -1)[found["row"]])
        gap = torch.remainder(gap + doppler_cells / 2, doppler_cells) - doppler_cells / 2  # the Doppler axis wraps
        distance = torch.maximum(distance, gap.abs())
    nearest = distance.argmin(-1) if distance.shape[0] else torch.zeros(0, dtype=torch.long, device=hit.device)
    near = distance.gather(-1, nearest.unsqueeze(-1)).squeeze(-1) <= match_bins
    matched = torch.zeros(kt.shape, dtype=torch.bool, device=hit.device)
    matched[found["row"][near], nearest[near]] = True
    cells = (torch.arange(K, device=hit.device) / found.get("oversample", 1)).reshape(1, K, 1)  # in bins
    far = ((cells - kt.unsqueeze(1)).abs() > GUARD_BINS).all(-1)
    false_alarms = (hit & far).sum() if doppler_cells == 1 else (cells_hit * far).sum()
    return {"target": torch.where(near, nearest, -1), "matched": matched if several else matched[:, 0],
            "false_alarms": false_alarms, "noise_cells": far.sum() * doppler_cells}
