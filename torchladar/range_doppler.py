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
"""

from __future__ import annotations

import math

import torch

from torchladar.estimation import power_spectrum


def range_doppler_map(per_pulse: torch.Tensor, pri_s: float) -> tuple[torch.Tensor, torch.Tensor]:
    """``(RD, f_D)``: the map ``(..., N, K)`` float64 of per-pulse spectra ``(..., N, K)`` (the
    ``presum_fft`` tap), Doppler-centred, and its Doppler axis [Hz] ``(N,)``."""
    n = per_pulse.shape[-2]
    spectrum = torch.fft.fftshift(torch.fft.fft(per_pulse.to(torch.complex128), dim=-2), dim=-2) / n
    axis = torch.fft.fftshift(torch.fft.fftfreq(n, d=pri_s)).to(torch.float64)
    return power_spectrum(spectrum), axis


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
