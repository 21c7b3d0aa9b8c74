"""The RF linear chirp of thesis eq. 4-1 (with the 2*pi the thesis drops on the quadratic term).

``m(t) = cos(2*pi*(f0*t + k*t**2/2) + phi_c)`` for ``0 <= t <= T``, ``k = B/T``, and 0 outside.

Chirp nonlinearity (``system.chirp_nonlinearity_model``, :class:`ChirpNonlinearity`,
docs/physics.md section 6): an instantaneous-frequency error ``df(t)`` adds
``E(t) = int_0^t df(t') dt'`` cycles to the phase, ``2*pi*(f0*t + k*t**2/2 + E(t)) + phi_c``; the
sampled levels pass it as ``error`` (None, the default: the linear chirp, bitwise unchanged).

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
from dataclasses import dataclass

import torch


def chirp_rate_hz_s(system) -> float:
    """The chirp rate ``k = B/T`` [Hz/s] of a ``system`` config (eq. 4-1), unsigned."""
    return system.chirp_bandwidth_hz / system.pulse_length_s


def chirp_stop_hz(system) -> float:
    """The highest modulation frequency ``f0 + B`` [Hz] of a ``system`` config (plus the peak
    frequency error ``system.chirp_nonlinearity_hz`` of a nonlinear chirp, :func:`chirp_nonlinearity`)."""
    stop = system.chirp_start_hz + system.chirp_bandwidth_hz
    error = chirp_nonlinearity(system)
    return stop + error.peak_hz if error is not None else stop


#: ``system.chirp_nonlinearity_model``'s options
NONLINEARITY_MODELS = ("none", "polynomial", "sinusoidal")
#: ``system.chirp_nonlinearity_order``'s options (polynomial): 2, the quadratic bow; 3, the cubic
NONLINEARITY_ORDERS = (2, 3)


@dataclass(frozen=True)
class ChirpNonlinearity:
    """The transmitted chirp's instantaneous-frequency error ``df(t)`` [Hz] over the pulse ``0 <= t <= T``.

    ``polynomial``: ``df = A*P_n(u)``, ``u = 2*t/T - 1``, ``P_n`` the Legendre polynomial of order
    ``n`` (2: ``(3u**2 - 1)/2``, the quadratic bow; 3: ``(5u**3 - 3u)/2``, the cubic): orthogonal
    to a constant and a linear error (a frequency offset and a rate error, which are not
    nonlinearity), peak ``|df| = A`` at the pulse's ends. ``sinusoidal``: ``df = A*sin(2*pi*t/P)``.
    ``A = peak_hz``, ``P = period_s``. :meth:`phase_cycles` is ``E(t) = int_0^t df`` in cycles.

    >>> e = ChirpNonlinearity("sinusoidal", 1e6, 40e-6, period_s=10e-6)
    >>> round(float(e.phase_cycles(torch.tensor([5e-6], dtype=torch.float64))[0]), 6)  # A*P/pi at P/2
    3.183099
    """

    model: str
    peak_hz: float
    duration_s: float
    order: int = 2
    period_s: float = 0.0

    def error_hz(self, t_s: torch.Tensor) -> torch.Tensor:
        """``df(t)`` [Hz], float64."""
        t = t_s.to(torch.float64)
        if self.model == "sinusoidal":
            return self.peak_hz * torch.sin(2 * math.pi * t / self.period_s)
        u = 2.0 * t / self.duration_s - 1.0
        p = (3 * u * u - 1) / 2 if self.order == 2 else (5 * u * u * u - 3 * u) / 2
        return self.peak_hz * p

    def phase_cycles(self, t_s: torch.Tensor) -> torch.Tensor:
        """``E(t) = int_0^t df(t') dt'`` [cycles], float64 (not wrapped)."""
        t = t_s.to(torch.float64)
        if self.model == "sinusoidal":  # A*P/(2*pi)*(1 - cos(2*pi*t/P))
            return self.peak_hz * self.period_s / (2 * math.pi) * (1 - torch.cos(2 * math.pi * t / self.period_s))
        # int P_n du = (P_{n+1} - P_{n-1})/(2n + 1), zero at u = -1; dt = T/2 du
        u = 2.0 * t / self.duration_s - 1.0
        q = (u * u * u - u) / 2 if self.order == 2 else (5 * u ** 4 - 6 * u * u + 1) / 8
        return (self.peak_hz * self.duration_s / 2) * q


def chirp_nonlinearity(system) -> ChirpNonlinearity | None:
    """The transmitted chirp's frequency error of a ``system`` config; None for a linear chirp
    (``system.chirp_nonlinearity_model = none`` or a zero ``system.chirp_nonlinearity_hz``)."""
    model = getattr(system, "chirp_nonlinearity_model", "none")
    peak = float(getattr(system, "chirp_nonlinearity_hz", 0.0) or 0.0)
    if model == "none" or peak == 0.0:
        return None
    return ChirpNonlinearity(model, peak, float(system.pulse_length_s), int(getattr(system, "chirp_nonlinearity_order", 2)),
                             float(getattr(system, "chirp_nonlinearity_period_s", 0.0)))


def reference_nonlinearity(system) -> ChirpNonlinearity | None:
    """The receiver's reference chirp's frequency error: the transmitted one's with
    ``system.reference_correction`` (a reference-chirp correction), None (linear) without."""
    return chirp_nonlinearity(system) if getattr(system, "reference_correction", False) else None


def chirp_phase_cycles(t_s: torch.Tensor, start_hz: float, rate_hz_s: float, phase_rad: float = 0.0,
                       error: ChirpNonlinearity | None = None) -> torch.Tensor:
    """Wrapped chirp phase ``frac(f0*t + k*t**2/2 + E(t) + phi_c/(2*pi))`` in cycles, float64
    (``E`` the frequency ``error``'s phase, :class:`ChirpNonlinearity`; None: none)."""
    t = t_s.to(torch.float64)
    cycles = start_hz * t + 0.5 * rate_hz_s * t * t + phase_rad / (2 * math.pi)
    if error is not None:
        cycles = cycles + error.phase_cycles(t)
    return cycles - torch.floor(cycles)


#: ``system.waveform``'s options: the thesis's chirp pulses, or a continuous sweep (docs/physics.md, section 10)
WAVEFORMS = ("chirped_am", "fmcw")
#: ``system.sweep``'s options (FMCW): every sweep in one direction, or up and down in turn
SWEEPS = ("sawtooth", "triangle")


def window_length_s(system) -> float:
    """The receiver's processed window ``T_w`` [s] after the gate: ``system.processing_window_s``, or
    the pulse ``T`` (null, the thesis's receiver; docs/physics.md, section 11)."""
    w = getattr(system, "processing_window_s", None)
    return system.pulse_length_s if w is None else w


def window_start_s(system) -> float:
    """Where the processed window starts after the gate [s]: ``T - T_w`` (0 for the thesis's window, the
    whole pulse): the last ``T_w`` of the reference chirp, which every return delayed by ``0 <= dtau <= T - T_w``
    covers (docs/physics.md, section 11)."""
    w = window_length_s(system)
    return system.pulse_length_s - w if w != system.pulse_length_s else 0.0


def is_fmcw(system) -> bool:
    """``system.waveform = fmcw``: the sweeps back to back at 100 % duty (docs/physics.md, section 10)."""
    return getattr(system, "waveform", "chirped_am") == "fmcw"


def periodic_sweep_phase_cycles(t_s: torch.Tensor, sweeps: tuple, duration_s: float, phase_rad: float = 0.0,
                                error: ChirpNonlinearity | None = None) -> torch.Tensor:
    """FMCW's wrapped phase [cycles], float64: the sweeps of length ``T = duration_s`` back to back.

    A time ``t`` lies in sweep ``j = floor(t/T)`` at ``u = t - j*T``; sweep 0 (``0 <= t < T``) is
    ``sweeps[0] = (start_hz, rate_hz_s)``, and the others alternate through ``sweeps``: one entry
    (a sawtooth, every sweep the same) or two (a triangle: ``sweeps[1]`` is the other direction, on
    the odd sweeps, so that ``t < 0`` is the previous sweep, the other way). Each sweep starts at
    ``phi_c`` (:func:`chirp_phase_cycles` of ``u``: continuous across sweeps when
    ``f0*T + k*T**2/2`` is a whole number of cycles, as for the thesis's chirp, 9200)."""
    t = t_s.to(torch.float64)
    j = torch.floor(t / duration_s)
    u = t - j * duration_s
    cycles = chirp_phase_cycles(u, *sweeps[0], phase_rad, error)
    if len(sweeps) > 1:
        odd = torch.remainder(j, 2) == 1
        cycles = torch.where(odd, chirp_phase_cycles(u, *sweeps[1], phase_rad, error), cycles)
    return cycles


def chirp_gate(t_s: torch.Tensor, duration_s: float) -> torch.Tensor:
    """1 inside the pulse ``0 <= t <= T``, 0 outside (float64)."""
    return ((t_s >= 0) & (t_s <= duration_s)).to(torch.float64)


def chirp(t_s: torch.Tensor, start_hz: float, rate_hz_s: float, duration_s: float,
          phase_rad: float = 0.0, dtype: torch.dtype = torch.float64,
          error: ChirpNonlinearity | None = None) -> torch.Tensor:
    """The unit-amplitude chirp m(t), zero outside the pulse, cast to ``dtype`` (with the
    frequency ``error``, if any)."""
    phase = chirp_phase_cycles(t_s, start_hz, rate_hz_s, phase_rad, error)
    return (torch.cos(2 * math.pi * phase) * chirp_gate(t_s, duration_s)).to(dtype)


def analytic_chirp(t_s: torch.Tensor, start_hz: float, rate_hz_s: float, duration_s: float,
                   phase_rad: float = 0.0, dtype: torch.dtype = torch.complex128,
                   error: ChirpNonlinearity | None = None) -> torch.Tensor:
    """``exp(j*2*pi*phase(t))`` inside the pulse, 0 outside: the I/Q receiver's reference."""
    phase = chirp_phase_cycles(t_s, start_hz, rate_hz_s, phase_rad, error)
    return phasor(2 * math.pi * phase, chirp_gate(t_s, duration_s)).to(dtype)


def phasor(angle_rad: torch.Tensor, amplitude: torch.Tensor | float | None = None) -> torch.Tensor:
    """``amplitude*exp(j*angle)`` of a real angle [rad] (amplitude 1 if None), as ``cos + j*sin``.

    torch's cosine and sine are vectorised on CPU (within 1 ulp, as the SLEEF library's ``u10``
    functions are); ``torch.polar`` and the exponential of a complex tensor call the scalar
    ``sincos`` per element, two to four times slower on a 50 000-sample pulse (``python -m
    benchmarks.bench_micro``; the same values within that ulp). On CUDA both are fast.

    >>> import math, torch
    >>> phasor(torch.tensor([0.0, math.pi / 2], dtype=torch.float64), 2.0).real.round(decimals=12)
    tensor([2., 0.], dtype=torch.float64)
    """
    cos, sin = torch.cos(angle_rad), torch.sin(angle_rad)
    if amplitude is not None:
        cos, sin = amplitude * cos, amplitude * sin
    return torch.complex(cos, sin)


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


def mean_transmitted_power(modulation_index: float, modulation: str, duty: float) -> tuple[float, float]:
    """``(optical, sideband)``: the transmitted field's mean power and the part of it in the modulation's
    sidebands (all but the carrier), over a repetition interval whose chirp is on a fraction ``duty`` of
    it, each as a fraction of the mean power during the chirp (the envelope's unit mean power,
    :func:`modulation_envelope`). The laser is CW either way: off the chirp the field is ``e(0)``, its
    carrier alone; on it the carrier carries ``c0**2`` (:func:`envelope_harmonics`) and the sidebands the
    rest, ``1 - c0**2``, which is what the heterodyne beat is made of::

        optical  = duty + (1 - duty)*e(0)**2,    sideband = duty*(1 - c0**2)

    (FMCW: ``duty = 1``). Field modulation, ``a = 1``: ``e(0)**2 = c0**2 = 2/3``.

    >>> [round(v, 6) for v in mean_transmitted_power(1.0, "field", 0.4)]
    [0.8, 0.133333]
    """
    off = float(modulation_envelope(torch.zeros(1, dtype=torch.float64), modulation_index, modulation)[0]) ** 2
    c0, _ = envelope_harmonics(modulation_index, modulation)
    return duty + (1 - duty) * off, duty * (1 - float(c0[0]) ** 2)
