"""The RF linear chirp of thesis eq. 4-1 (with the 2*pi the thesis drops on the quadratic term).

``m(t) = cos(2*pi*(f0*t + k*t**2/2) + phi_c)`` for ``0 <= t <= T``, ``k = B/T``, and 0 outside.

Precision: the phase is accumulated in *cycles* in float64 and wrapped to [0, 1) before the
cosine, whatever the dtype of the result. A float32 phase over a 1 ms pulse at 1 GHz holds
~1e6 cycles with a resolution of ~0.06 cycles; the wrapped float64 phase is good to ~1e-10.

Shape:
    t_s: ``(..., n)`` float64 [s]; the result has the same shape.

>>> import torch
>>> t = torch.tensor([0.0, 2e-6, 50e-6], dtype=torch.float64)  # 0, 213 cycles, after the pulse
>>> chirp(t, start_hz=100e6, rate_hz_s=6.5e12, duration_s=40e-6)
tensor([1., 1., 0.], dtype=torch.float64)
"""

from __future__ import annotations

import math

import torch


def chirp_rate_hz_s(system) -> float:
    """The chirp rate ``k = B/T`` [Hz/s] of a ``system`` config (eq. 4-1), unsigned."""
    return system.chirp_bandwidth_hz / system.pulse_length_s


def chirp_stop_hz(system) -> float:
    """The highest modulation frequency ``f0 + B`` [Hz] of a ``system`` config."""
    return system.chirp_start_hz + system.chirp_bandwidth_hz


def chirp_phase_cycles(t_s: torch.Tensor, start_hz: float, rate_hz_s: float, phase_rad: float = 0.0
                       ) -> torch.Tensor:
    """Wrapped chirp phase ``frac(f0*t + k*t**2/2 + phi_c/(2*pi))`` in cycles, float64."""
    t = t_s.to(torch.float64)
    cycles = start_hz * t + 0.5 * rate_hz_s * t * t + phase_rad / (2 * math.pi)
    return cycles - torch.floor(cycles)


def chirp_gate(t_s: torch.Tensor, duration_s: float) -> torch.Tensor:
    """1 inside the pulse ``0 <= t <= T``, 0 outside (float64)."""
    return ((t_s >= 0) & (t_s <= duration_s)).to(torch.float64)


def chirp(t_s: torch.Tensor, start_hz: float, rate_hz_s: float, duration_s: float,
          phase_rad: float = 0.0, dtype: torch.dtype = torch.float64) -> torch.Tensor:
    """The unit-amplitude chirp m(t), zero outside the pulse, cast to ``dtype``."""
    phase = chirp_phase_cycles(t_s, start_hz, rate_hz_s, phase_rad)
    return (torch.cos(2 * math.pi * phase) * chirp_gate(t_s, duration_s)).to(dtype)


def analytic_chirp(t_s: torch.Tensor, start_hz: float, rate_hz_s: float, duration_s: float,
                   phase_rad: float = 0.0, dtype: torch.dtype = torch.complex128) -> torch.Tensor:
    """``exp(j*2*pi*phase(t))`` inside the pulse, 0 outside: the I/Q receiver's reference."""
    phase = chirp_phase_cycles(t_s, start_hz, rate_hz_s, phase_rad)
    return (torch.polar(chirp_gate(t_s, duration_s), 2 * math.pi * phase)).to(dtype)


def modulation_envelope(m: torch.Tensor, modulation_index: float, modulation: str) -> torch.Tensor:
    """Optical *field* envelope for a chirp m(t), normalised to unit mean power over the pulse.

    ``field``: ``(1 + a*m)/sqrt(1 + a**2/2)`` (eq. 4-2, the field follows the modulation).
    ``intensity``: ``sqrt(1 + a*m)`` (power follows ``1 + a*m``, as an MZM's intensity does).
    Mean power over the pulse: ``<m**2> = 1/2`` for the chirp, up to O(1/(f0*T)) ripple.
    """
    a = modulation_index  # a float, or a (trials, 1, 1) tensor
    if modulation == "field":
        return (1.0 + a * m) / (1.0 + a * a / 2.0) ** 0.5
    if modulation == "intensity":
        return torch.sqrt(torch.clamp(1.0 + a * m, min=0.0))
    raise ValueError(f"modulation = {modulation!r} is invalid: use 'field' or 'intensity'")


def envelope_harmonics(modulation_index, modulation: str) -> tuple[torch.Tensor, torch.Tensor]:
    """``c0, c1``: the mean and the first harmonic's amplitude of the field envelope
    ``e(m)`` (:func:`modulation_envelope`, unit mean power) for ``m = cos``, float64, one per index.

    >>> c0, c1 = envelope_harmonics(1.0, "field")  # (1 + cos)/sqrt(1.5)
    >>> round(float(c0[0]), 6), round(float(c1[0]), 6)
    (0.816497, 0.816497)
    """
    a = torch.as_tensor(modulation_index, dtype=torch.float64).reshape(-1, 1)
    th = torch.arange(4096, dtype=torch.float64) * (2 * math.pi / 4096)
    spec = torch.fft.rfft(modulation_envelope(torch.cos(th), a, modulation), dim=-1) / 4096
    return spec[:, 0].real, 2 * spec[:, 1].abs()
