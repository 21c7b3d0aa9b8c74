"""The range-Doppler map: a DFT across pulses of the per-pulse range spectra.

Pulse ``p`` of a target of Doppler shift ``f_D`` (eq. 2-5, ``f_D = -2*Rdot/lambda``) carries the
phase ``2*pi*f_D*p*PRI``, so the DFT of the ``N`` per-pulse range-window spectra ``Y_p[k]`` over
``p`` puts the target at Doppler bin ``f_D*N*PRI`` (modulo ``N``):

    RD[m, k] = |sum_p Y_p[k] exp(-2j*pi*m*p/N) / N|^2,    f_m = m/(N*PRI), m = -N/2 .. N/2 - 1

(the ``1/N`` keeps a steady target's peak at the coherent-integration power ``|mean_p Y_p|^2``).
The Doppler resolution is ``1/(N*PRI)``, the velocity resolution ``lambda/(2*N*PRI)``, and the
map is unambiguous for ``|f_D| < 1/(2*PRI)``: at 1319 nm and a 10 us PRI that is a range rate
of +-3.3 cm/s; faster targets fold (alias) into it. Laser phase noise of full linewidth
``dnu`` decorrelates the pulses over the coherence time ``1/(pi*dnu)``: a map longer than that
spreads the target over Doppler (``coherence_time_s``). Only the I/Q receiver keeps the carrier
phase; the envelope detector's ``|.|`` discards it, so its map has no Doppler.

Detection on the map (``receiver.cfar.doppler``: true; :func:`rd_cfar`, :func:`rd_detections`):
cell-averaging (``ca``) CFAR over a rectangle of ``(2*(gd + td) + 1) x (2*(gr + tr) + 1)`` cells around the
cell under test less its guard rectangle ``(2*gd + 1) x (2*gr + 1)`` (``gr, tr``:
``receiver.cfar.guard``, ``train`` in range bins; ``gd, td``: ``doppler_guard``,
``doppler_train`` in Doppler cells). The Doppler axis is circular (the DFT across pulses is
periodic), so every cell has its full Doppler extent; the range edges cut the rectangle and the
cell uses the ``M`` cells it has. With noise alone the map's cells are independent and
exponentially distributed (the DFT of white complex Gaussian noise along both axes, a
rectangular window), so the threshold ``alpha*N``, ``alpha = M*(Pfa**(-1/M) - 1)``, gives the
design per-cell false-alarm probability ``receiver.cfar.pfa`` exactly (as the 1-D CA-CFAR). The
ordered statistic (``os``, :func:`rd_os_cells`) takes the same rectangle's cells, moved inward at
the range edges so that each cell has the same ``M``, and the ``rank``-th smallest of them, with
``alpha`` from ``Pfa = prod_{i<rank} (M - i)/(M - i + alpha)`` (Rohling 1983), exact for
independent exponential cells too.
A detection is an exceeding cell that is a local maximum of its 3 x 3 neighbourhood; its range
is interpolated by the configured estimator on its Doppler row's complex range bins, its
Doppler by the same estimator on its range bin's complex Doppler cells (a tone across the pulses
is a rectangular-window DFT along Doppler as along range), ``f_D = (m + delta)/(N*PRI)`` folded
into the map.
"""

from __future__ import annotations

import math

import torch

from torchladar.cfar import os_alpha, os_cells
from torchladar.estimation import interpolate_peak, power_spectrum


def range_doppler_map(per_pulse: torch.Tensor, pri_s: float) -> tuple[torch.Tensor, torch.Tensor]:
    """``(RD, f_D)``: the map ``(..., N, K)`` float64 of per-pulse spectra ``(..., N, K)`` (the
    ``presum_fft`` tap), Doppler-centred, and its Doppler axis [Hz] ``(N,)``."""
    spectrum, axis = doppler_spectrum(per_pulse, pri_s)
    return power_spectrum(spectrum), axis


def doppler_spectrum(per_pulse: torch.Tensor, pri_s: float) -> tuple[torch.Tensor, torch.Tensor]:
    """The complex map ``sum_p Y_p[k] exp(-2j*pi*m*p/N) / N`` ``(..., N, K)`` complex128,
    Doppler-centred, and its Doppler axis [Hz] ``(N,)``."""
    n = per_pulse.shape[-2]
    spectrum = torch.fft.fftshift(torch.fft.fft(per_pulse.to(torch.complex128), dim=-2), dim=-2) / n
    axis = torch.fft.fftshift(torch.fft.fftfreq(n, d=pri_s)).to(torch.float64)
    return spectrum, axis


def velocity_m_s(doppler_hz: torch.Tensor | float, wavelength_m: float) -> torch.Tensor | float:
    """The range rate (positive receding) of a Doppler shift: ``Rdot = -lambda*f_D/2`` [m/s]."""
    return -wavelength_m * doppler_hz / 2


def unambiguous_velocity_m_s(pri_s: float, wavelength_m: float) -> float:
    """The largest range rate the map tells apart from its aliases: ``lambda/(4*PRI)`` [m/s]."""
    return wavelength_m / (4 * pri_s)


def coherence_time_s(linewidth_hz: float) -> float:
    """A laser's coherence time ``1/(pi*dnu)`` for a Lorentzian (Wiener phase) line [s]."""
    return math.inf if linewidth_hz <= 0 else 1 / (math.pi * linewidth_hz)


def peak(rd: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The Doppler and range-window indices of each map's strongest cell (``(...,)`` each)."""
    n, k = rd.shape[-2:]
    flat = rd.reshape(*rd.shape[:-2], n * k).argmax(-1)
    return flat // k, flat % k


def _range_box(p: torch.Tensor, half: int) -> tuple[torch.Tensor, torch.Tensor]:
    """The sum of the cells ``k - half .. k + half`` along the last axis (clipped to the
    window) and their count ``(K,)``."""
    K = p.shape[-1]
    csum = torch.nn.functional.pad(torch.cumsum(p, -1), (1, 0))
    idx = torch.arange(K, device=p.device)
    lo, hi = (idx - half).clamp(0, K), (idx + half + 1).clamp(0, K)
    return csum[..., hi] - csum[..., lo], (hi - lo).to(torch.float64)


def _doppler_box(p: torch.Tensor, half: int) -> torch.Tensor:
    """The sum of the cells ``m - half .. m + half`` along the Doppler axis (-2), circularly."""
    n = p.shape[-2]
    idx = (torch.arange(n, device=p.device).unsqueeze(-1) + torch.arange(-half, half + 1, device=p.device)) % n
    return p[..., idx, :].sum(-2)


def rd_noise(power: torch.Tensor, train: int, guard: int, doppler_train: int, doppler_guard: int
             ) -> tuple[torch.Tensor, torch.Tensor]:
    """Cell averaging's noise level of each cell of the maps ``power`` (..., N, K) float64: the
    mean of the rectangle ``2*(doppler_guard + doppler_train) + 1`` Doppler cells by
    ``2*(guard + train) + 1`` range bins around it, less its guard rectangle, and the count M of
    those cells ``(K,)`` (fewer at the range edges; Doppler is circular). Needs
    ``N >= 2*(doppler_guard + doppler_train) + 1`` (else the rectangle wraps onto itself)."""
    n = power.shape[-2]
    outer_d, inner_d = doppler_guard + doppler_train, doppler_guard
    if n < 2 * outer_d + 1:
        raise ValueError(f"a map of {n} Doppler cells cannot hold 2*(doppler_guard + doppler_train) + 1 = "
                         f"{2 * outer_d + 1} of them")
    p = power.to(torch.float64)
    s_out, m_out = _range_box(_doppler_box(p, outer_d), guard + train)
    s_in, m_in = _range_box(_doppler_box(p, inner_d), guard)
    m = (2 * outer_d + 1) * m_out - (2 * inner_d + 1) * m_in
    return (s_out - s_in) / m, m


def rd_os_cells(n: int, K: int, train: int, guard: int, doppler_train: int, doppler_guard: int,
                device=None) -> torch.Tensor:
    """The ordered statistic's training cells on an ``(n, K)`` map, as flat indices ``m*K + k``
    ``(n, K, M)``: in the ``2*doppler_guard + 1`` guard rows (Doppler offsets ``|dm| <= gd``) the
    1-D ordered statistic's ``2*train`` range cells (:func:`~torchladar.cfar.os_cells`), in the
    ``2*doppler_train`` rows beyond them ``2*(guard + train) + 1`` range bins around the cell;
    near a range edge both are moved inward, so every cell has the same
    ``M = (2*gd + 1)*2*train + 2*td*(2*(guard + train) + 1)`` cells (the rectangle of
    :func:`rd_noise` less its guard rectangle, inside the window)."""
    width = 2 * (guard + train) + 1
    near = os_cells(K, train, guard, device)  # (K, 2*train)
    k = torch.arange(K, device=device)
    span = (k - guard - train).clamp(0, K - width).unsqueeze(-1) + torch.arange(width, device=device)  # (K, width)
    m = torch.arange(n, device=device).reshape(n, 1, 1)
    parts = [((m + dm) % n) * K + near for dm in range(-doppler_guard, doppler_guard + 1)]
    parts += [((m + sign * dm) % n) * K + span for dm in range(doppler_guard + 1, doppler_guard + doppler_train + 1)
              for sign in (-1, 1)]
    return torch.cat([p.expand(n, K, -1) for p in parts], -1)


def rd_os_noise(power: torch.Tensor, cfg) -> tuple[torch.Tensor, int, int]:
    """The ordered statistic's noise level of each cell of the maps ``power`` (trials, N, K): the
    ``rank``-th smallest of its :func:`rd_os_cells` (``receiver.cfar.rank``, null: ``3M/4``
    rounded), one Doppler row at a time (a row's ``(trials, K, M)`` cells at once); and ``M``, ``rank``."""
    trials, n, K = power.shape
    cells = rd_os_cells(n, K, cfg.train, cfg.guard, cfg.doppler_train, cfg.doppler_guard, power.device)
    M = cells.shape[-1]
    rank = cfg.rank if cfg.rank is not None else max(1, round(0.75 * M))
    flat = power.to(torch.float64).reshape(trials, n * K)
    noise = torch.empty((trials, n, K), dtype=torch.float64, device=power.device)
    for row in range(n):
        noise[:, row] = flat[:, cells[row]].kthvalue(rank, dim=-1).values
    return noise, M, rank


def rd_cfar(power: torch.Tensor, cfg) -> tuple[torch.Tensor, torch.Tensor]:
    """2-D CFAR on the maps ``power`` (trials, N, K) with ``receiver.cfar``'s cells, method (``ca``
    or ``os``) and design Pfa: the exceeding cells (bool) and the noise level of each cell
    (float64), both (trials, N, K)."""
    if getattr(cfg, "method", "ca") == "os":
        noise, M, rank = rd_os_noise(power, cfg)
        return power.to(torch.float64) > os_alpha(cfg.pfa, M, rank) * noise, noise
    noise, m = rd_noise(power, cfg.train, cfg.guard, cfg.doppler_train, cfg.doppler_guard)
    alpha = m * (cfg.pfa ** (-1 / m) - 1)
    return power.to(torch.float64) > alpha * noise, noise


def rd_local_peaks(hit: torch.Tensor, power: torch.Tensor) -> tuple[torch.Tensor, ...]:
    """The exceeding cells of ``(trials, N, K)`` maps that are at least every cell of their
    3 x 3 neighbourhood (Doppler circular, range not): ``(row, doppler, bin)``."""
    padded = torch.nn.functional.pad(power, (1, 1), value=-math.inf)
    keep = hit.clone()
    for dm in (-1, 0, 1):
        rolled = torch.roll(padded, -dm, dims=-2)
        for dk in (-1, 0, 1):
            if dm or dk:
                keep &= power >= rolled[..., 1 + dk:1 + dk + power.shape[-1]]
    return keep.nonzero(as_tuple=True)


def _three(values: torch.Tensor, centre: torch.Tensor, circular: bool) -> tuple[torch.Tensor, torch.Tensor]:
    """Each detection's cell and its two neighbours along the last axis of ``values``
    (detections, L): ``(three, lo)``, clipped to the edges or wrapped (``circular``)."""
    L = values.shape[-1]
    lo = centre - 1 if circular else (centre - 1).clamp(0, max(L - 3, 0))
    idx = (lo.unsqueeze(-1) + torch.arange(3, device=values.device)) % L
    return values.gather(-1, idx), lo


def _offset(three: torch.Tensor, at: torch.Tensor, estimator, dft_length: int | None) -> torch.Tensor:
    """The estimator's sub-cell offset of each three-cell group, 0 unless its peak is the
    middle cell ``at`` (an edge's neighbours)."""
    if not len(three):
        return torch.zeros(0, dtype=torch.float64, device=three.device)
    centre, delta = interpolate_peak(three, "candan" if estimator == "zoom" else estimator, dft_length)
    return torch.where(centre == at, delta.double(), torch.zeros_like(delta, dtype=torch.float64))


def rd_detections(per_pulse: torch.Tensor, pri_s: float, cfg, estimator, dft_length: int | None,
                  mirror: bool = False) -> dict[str, torch.Tensor]:
    """The 2-D CFAR's detections on the maps of per-pulse spectra ``(trials, N, K)``: ``row``
    (the trial's row), ``bin`` (the range cell), ``at`` (the fractional range bin, the
    estimator on the Doppler row), ``doppler_hz`` (the estimator on the range bin's Doppler
    cells, folded into ``[-1/(2*PRI), 1/(2*PRI))``; a mirrored direction, the down chirp, whose
    I/Q signal is conjugated, negated back), ``power`` (``|RD|^2``), ``noise`` (the CFAR's
    noise level), one entry each per detection; and ``hit`` ``(trials, N, K)``."""
    spectrum, axis = doppler_spectrum(per_pulse, pri_s)
    power = power_spectrum(spectrum)
    hit, noise = rd_cfar(power, cfg)
    row, m, k = rd_local_peaks(hit, power)
    n = power.shape[-2]
    three_r, lo = _three(spectrum[row, m], k, circular=False)
    at = k.double() + _offset(three_r, k - lo, estimator, dft_length)
    three_d, _ = _three(spectrum[row, :, k], m, circular=True)
    dm = _offset(three_d, torch.ones_like(m), estimator, n)
    prf = 1 / pri_s
    f = axis[m] + dm / (n * pri_s)
    f = (f + prf / 2) % prf - prf / 2
    return {"row": row, "bin": k, "at": at, "doppler_hz": -f if mirror else f, "power": power[row, m, k],
            "noise": noise[row, m, k], "hit": hit}
