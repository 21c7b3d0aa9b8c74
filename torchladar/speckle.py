"""The speckle of a range-spread surface: where its noise-free return puts the range.

A pixel's footprint is a sum of point scatterers ``i`` at ranges ``r_i`` with random phases
(:func:`~torchladar.terrain.scan_scatterers`). The I/Q receiver is linear, so the noise-free range
window is the sum of their dechirped tones (:mod:`~torchladar.levels.beat`): scatterer ``i`` gives
``A_i*exp(j*(2*pi*f_i*t + phi_b,i))``, ``f_i = k*dtau_i``, ``phi_b,i = theta_i + 2*pi*(f0*dtau_i -
k*dtau_i**2/2)``. With a flat front end across the surface's few millimetres of range, its DFT bins
(normalised by N) are ``Y_m = sum_i c_i*D(nu_i - m)``, ``c_i = A_i*exp(j*phi_b,i)``, ``nu_i = f_i*T``
and ``D`` the Dirichlet kernel (:func:`~torchladar.estimation.dirichlet_kernel`).

Speckle weights the scatterers at random, so the peak of ``|Y(nu)|**2`` is not at the surface's
power-weighted mean range ``r_bar`` (the truth) but at an *apparent* range. It is the target's own,
fixed before any noise: every estimator sees the pixel as a point target at the apparent range, so
the per-pixel bound on the range error is ``sqrt(CRLB**2 + shift**2)``. :func:`speckle_shift_m`
finds the apparent range on these bins as the detections find theirs and subtracts a point
target's at ``r_bar`` (so the estimator's own bias cancels). ``tests/test_speckle.py`` checks it
against the peak of the ``beat`` level's noise-free window, filters and gate included.

To first order in the spread (the tones' phases taken at the pulse's centre, ``c_i*exp(j*pi*nu_i)``,
about which ``D`` is real and even) the shift is ``Re(X/Y)``, ``X = sum_i c_i*(r_i - r_bar)``,
``Y = sum_i c_i``. For Gaussian speckle ``X`` and ``Y`` are independent (``E[X*conj(Y)] = 0`` about
the weighted mean), so ``E[shift**2 | I] = sigma_r**2/(2*I)``: ``sigma_r`` the surface's range
spread (power-weighted std) and ``I = |Y|**2/E|Y|**2`` the pixel's speckle intensity. A faded pixel
(small ``I``) is both dim and displaced, and no estimator of one look undoes it.
"""

from __future__ import annotations

import math

import torch

from torchladar.budget import range_from_beat_m
from torchladar.estimation import dirichlet_kernel, interpolate_peak
from torchladar.levels.beat import beat_cycles
from torchladar.waveform import phasor


def scatterer_tones(setup, scene) -> tuple[torch.Tensor, torch.Tensor]:
    """Each target's dechirped tone: its complex amplitude at ``t = 0``, ``c_i = A_i*exp(j*phi_b,i)``
    (the module's docstring; a down chirp's conjugated, as its dechirped I/Q signal is), and its
    frequency in bins, ``nu_i = |k|*dtau_i*T``; both ``(trials, targets)``."""
    start, rate = setup.sweep
    weights, delays = [], []
    for target in scene.each_target():
        dtau = target.delay_offset_s().reshape(-1)
        cycles = beat_cycles(start, rate, dtau, 0.0)  # the tone's phase at t = 0
        phase = setup.if_phase_rad(target).reshape(-1) + 2 * math.pi * (cycles - torch.floor(cycles))
        weights.append(phasor(phase, setup.if_amplitude_a(target).reshape(-1)))
        delays.append(dtau)
    c = torch.stack(weights, -1).to(torch.complex128)
    nu = torch.stack(delays, -1) * (setup.chirp_rate_hz_s * setup.system.pulse_length_s)
    return (c.conj() if setup.mirror else c), nu


def noise_free_bins(setup, weights: torch.Tensor, nu: torch.Tensor, dft_length: int) -> torch.Tensor:
    """The range window's noise-free bins ``(trials, K)`` of tones of amplitudes ``c_i`` (``weights``) at
    ``nu_i`` bins (``(trials, targets)``) through a flat front end, ``Y_m = sum_i c_i*D(nu_i - m)``,
    before the range window."""
    b = setup.window_bins
    m = torch.arange(b.start, b.stop, dtype=torch.float64)
    return (dirichlet_kernel(nu.unsqueeze(-2) - m.unsqueeze(-1), dft_length) * weights.unsqueeze(-2)).sum(-1)


def apparent_bin(setup, weights: torch.Tensor, nu: torch.Tensor, dft_length: int) -> torch.Tensor:
    """The DFT bin (fractional) where the detections would put the noise-free window of tones
    ``weights`` at ``nu`` (:func:`noise_free_bins`, through ``receiver.window``): its global peak
    refined as the detections' ranges are (``zoom``, :func:`~torchladar.estimation.interpolate_peak`)."""
    k, delta = interpolate_peak(setup.windowed(noise_free_bins(setup, weights, nu, dft_length)), "zoom", dft_length,
                                setup.range_window)
    return k.double() + delta.double() + setup.window_bins.start


def speckle_shift_m(setup, scene, dft_length: int) -> torch.Tensor:
    """Each trial's speckle shift [m]: the apparent range of its targets' noise-free return
    (:func:`apparent_bin`) less that of one point target at their power-weighted mean range (the
    estimator's own bias, the same for both, cancels). Meaningful for one surface per trial."""
    c, nu = scatterer_tones(setup, scene)
    power = c.abs() ** 2
    nu_bar = (power * nu).sum(-1, keepdim=True) / power.sum(-1, keepdim=True)
    point = power.sum(-1, keepdim=True).sqrt().to(c.dtype)
    bins = apparent_bin(setup, c, nu, dft_length) - apparent_bin(setup, point, nu_bar, dft_length)
    return range_from_beat_m(bins / setup.window_s, setup.chirp_rate_hz_s)
