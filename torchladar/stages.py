"""The receiver's stages (thesis sections 4.2-2 and 5.3), each a small module on a :class:`Signal`.

Each stage maps ``Signal -> Signal`` and works in the domain that suits it: filters and exact
frequency shifts on the spectrum, the rectifier and the dechirp on the samples. Shapes are
``(trials, pulses, n)`` throughout (any leading shape works).

======================  ==============================================  ===========
stage                   what it computes                                domain
======================  ==============================================  ===========
:class:`BandFilter`     FFT-mask band/low-pass (:mod:`torchladar.filters`) spectrum
:class:`Gain`           an RF amplifier's voltage gain ``sqrt(G)``          either
:class:`Mixer`          ``x(t)*cos(2*pi*f*t)`` (up-conversion)              spectrum*
:class:`LinearDetector` full-wave rectifier ``|x|`` (the envelope detector) samples
:class:`Resampler`      exact rate change of a band-limited signal          spectrum
:class:`MeanRemoval`    subtract the mean over the pulse (zero the DC bin)  spectrum
:class:`IQDemodulator`  complex envelope ``x_a(t)*exp(-j*2*pi*f_IF*t)``     spectrum*
:class:`Dechirp`        multiply by the reference chirp ``m(t - tau_g)``    samples
:class:`ADC`            resample to the ADC rate, uniform quantiser, clip  samples
:class:`RangeSpectrum`  the DFT bins of the range window, normalised by n   spectrum
:class:`PulseIntegration` mean over pulses (eq. 3-25), or of their power    spectrum
======================  ==============================================  ===========

(*) exact bin shifts when the frequency is a whole number of bins ``fs/n``, otherwise the
same operation on the samples.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from torchladar.filters import MaskFilter
from torchladar.signal import Signal
from torchladar.units import db_to_amplitude
from torchladar.waveform import ChirpNonlinearity, analytic_chirp, chirp, phasor


def _whole_bins(freq_hz: float, sig: Signal) -> int | None:
    k = freq_hz / sig.bin_hz
    return round(k) if abs(k - round(k)) < 1e-9 else None


def _add_real_spectrum(y: torch.Tensor, x: torch.Tensor, band_start: int, first: int, n: int) -> None:
    """``y[..., j] += F[first + j]``, F the full DFT of a real signal whose rfft bins are ``x`` on
    ``[band_start, band_start + x.shape[-1])`` and zero elsewhere (``-n < first + j < 3n/2``).

    Four contiguous pieces at most: ``F[p] = x[p]`` for ``0 <= p <= n/2``, ``conj(x[-p])`` for
    ``p < 0``, ``conj(x[n - p])`` above Nyquist and ``x[p - n]`` past n, each intersected with the
    band: slices (the folded ones reversed), no gathers.
    """
    m, half, stop = y.shape[-1], n // 2, band_start + x.shape[-1]

    def piece(p0: int, p1: int, index_of, folded: bool) -> None:
        # output positions j with p = first + j in [p0, p1): rfft index r = index_of(p)
        j0, j1 = max(p0 - first, 0), min(p1 - first, m)
        if j1 <= j0:
            return
        r_a, r_b = index_of(first + j0), index_of(first + j1 - 1)
        lo_r, hi_r = max(min(r_a, r_b), band_start), min(max(r_a, r_b), stop - 1)
        if hi_r < lo_r:
            return
        seg = x[..., lo_r - band_start:hi_r - band_start + 1]
        if folded:  # r decreases as j grows
            y[..., j0 + (r_a - hi_r):j0 + (r_a - lo_r) + 1] += seg.flip(-1).conj()
        else:
            y[..., j0 + (lo_r - r_a):j0 + (hi_r - r_a) + 1] += seg

    piece(-n + 1, 0, lambda p: -p, True)
    piece(0, half + 1, lambda p: p, False)
    piece(half + 1, n, lambda p: n - p, True)
    piece(n, n + half + 1, lambda p: p - n, False)


def _time_axis(sig: Signal, device) -> torch.Tensor:
    return torch.arange(sig.n, dtype=torch.float64, device=device) / sig.sample_rate_hz


class BandFilter(nn.Module):
    """A named FFT-mask filter stage (brick wall or Butterworth magnitude)."""

    def __init__(self, low_hz: float, high_hz: float, shape: str = "brickwall", order: int = 8):
        super().__init__()
        self.filter = MaskFilter(low_hz, high_hz, shape, order)

    def forward(self, sig: Signal) -> Signal:
        spec = sig.spectrum()
        if self.filter.shape == "brickwall" and not sig.is_complex:
            lo, hi = self.filter.bin_range(sig.n, sig.sample_rate_hz)  # the mask is 1 there, 0 elsewhere
            out = spec.new_zeros(spec.shape)
            out[..., lo:hi] = spec[..., lo:hi]
            return Signal.from_spectrum(out, sig.n, sig.sample_rate_hz, False)
        mask = self.filter.mask(sig.n, sig.sample_rate_hz, onesided=not sig.is_complex,
                                dtype=spec.dtype, device=spec.device)
        return Signal.from_spectrum(spec * mask, sig.n, sig.sample_rate_hz, sig.is_complex)


    def then_resample(self, sig: Signal, sample_rate_hz: float) -> Signal | None:
        """This filter followed by :class:`Resampler` to a lower rate, for a real signal and a
        brick wall: only the kept bins are copied (no full-rate output is built). The same
        numbers as the two stages; None where that shortcut does not apply."""
        if self.filter.shape != "brickwall" or sig.is_complex or sample_rate_hz >= sig.sample_rate_hz:
            return None
        n_new = round(sig.n * sample_rate_hz / sig.sample_rate_hz)
        if abs(n_new - sig.n * sample_rate_hz / sig.sample_rate_hz) > 1e-9 * sig.n:
            return None
        spec = sig.spectrum()
        lo, hi = self.filter.bin_range(sig.n, sig.sample_rate_hz)
        hi = min(hi, n_new // 2 + 1)
        out = spec.new_zeros(spec.shape[:-1] + (n_new // 2 + 1,))
        if hi > lo:
            out[..., lo:hi] = spec[..., lo:hi] * (n_new / sig.n)
        return Signal.from_spectrum(out, n_new, sample_rate_hz, False)


class Gain(nn.Module):
    """Amplitude gain ``sqrt(10**(gain_db/10))`` (power gain in dB); its noise is added upstream."""

    def __init__(self, gain_db: float):
        super().__init__()
        self.gain = db_to_amplitude(gain_db)

    def forward(self, sig: Signal) -> Signal:
        if sig._spectrum is not None:
            return Signal.from_spectrum(sig._spectrum * self.gain, sig.n, sig.sample_rate_hz, sig.is_complex)
        return Signal.from_samples(sig.samples() * self.gain, sig.sample_rate_hz)


class Mixer(nn.Module):
    """Multiply a real signal by ``cos(2*pi*f*t)``: ``Y(f) = [X(f - f0) + X(f + f0)]/2``."""

    def __init__(self, freq_hz: float):
        super().__init__()
        self.freq_hz = float(freq_hz)

    def forward(self, sig: Signal) -> Signal:
        if sig.is_complex:
            raise ValueError("Mixer expects a real signal")
        if _whole_bins(self.freq_hz, sig) is None:
            t = _time_axis(sig, sig.samples().device)
            lo = torch.cos(2 * math.pi * torch.frac(self.freq_hz * t)).to(sig.samples().dtype)
            return Signal.from_samples(sig.samples() * lo, sig.sample_rate_hz)
        # whole bins: the spectral shift of the full band (exact; Mixer.band)
        return Signal.from_spectrum(self.band(sig.spectrum(), 0, sig.n, sig.sample_rate_hz, 0, sig.n // 2 + 1),
                                    sig.n, sig.sample_rate_hz, False)

    def band(self, x: torch.Tensor, band_start: int, n: int, sample_rate_hz: float, out_lo: int,
             out_hi: int) -> torch.Tensor | None:
        """Bins ``[out_lo, out_hi)`` of the output rfft for a real signal whose rfft bins are ``x``
        on ``[band_start, band_start + x.shape[-1])`` and zero elsewhere (BPF1's output):
        ``Y[m] = (F[m - k0] + F[m + k0])/2`` gathered from the band alone -- :meth:`forward`
        followed by a brick-wall filter on ``[out_lo, out_hi)``. None unless ``freq_hz`` is a
        whole number of bins."""
        k0 = self.freq_hz * n / sample_rate_hz
        if abs(k0 - round(k0)) > 1e-9:
            return None
        k0 = round(k0) % n
        k0 = min(k0, n - k0)  # cos(2*pi*k0*t/n) = cos(2*pi*(n - k0)*t/n): a shift of at most n/2
        y = x.new_zeros(x.shape[:-1] + (out_hi - out_lo,))
        for shift in (-k0, k0):
            _add_real_spectrum(y, x, band_start, out_lo + shift, n)
        return 0.5 * y


class LinearDetector(nn.Module):
    """The thesis's linear (envelope) detector: full-wave rectification ``|x|``.

    On a complex envelope without autograd, ``sqrt(re**2 + im**2)`` (3x faster than the
    ``hypot`` behind ``abs``, ``benchmarks/bench_micro.py``; the squares stay normal floats for ``|x| > 1e-19``, far below the
    chain's noise floor of ~1e-8 A); with autograd, ``abs`` (gradient 0 at x = 0).
    """

    def __init__(self, scale: float = 1.0):
        super().__init__()
        self.scale = float(scale)  # a gain after the rectifier (the baseband level's 1/pi)

    def forward(self, sig: Signal) -> Signal:
        x = sig.samples()
        if x.is_complex() and not (torch.is_grad_enabled() and x.requires_grad):
            y = (x.real.square() + x.imag.square()).sqrt_()
            return Signal.from_samples(y.mul_(self.scale) if self.scale != 1.0 else y, sig.sample_rate_hz)
        y = x.abs()
        return Signal.from_samples(y * self.scale if self.scale != 1.0 else y, sig.sample_rate_hz)


class Resampler(nn.Module):
    """Exact rate change of a band-limited signal (spectrum truncation, :meth:`Signal.resample`)."""

    def __init__(self, sample_rate_hz: float):
        super().__init__()
        self.sample_rate_hz = float(sample_rate_hz)

    def forward(self, sig: Signal) -> Signal:
        if self.sample_rate_hz == sig.sample_rate_hz:
            return sig
        return sig.resample(self.sample_rate_hz)


class MeanRemoval(nn.Module):
    """Subtract the mean over the pulse; identical to zeroing the DC bin of its DFT."""

    def forward(self, sig: Signal) -> Signal:
        spec = sig.spectrum().clone()
        spec[..., 0] = 0
        return Signal.from_spectrum(spec, sig.n, sig.sample_rate_hz, sig.is_complex)


class IQDemodulator(nn.Module):
    """Linear I/Q demodulation of a real IF signal to its complex envelope at ``sample_rate_hz``.

    ``e(t) = x_a(t)*exp(-j*2*pi*f_IF*t)`` with ``x_a`` the analytic signal (spectrum ``2*X(f)``
    for ``f > 0``), so ``A*cos(2*pi*f_IF*t + phi)`` becomes ``A*exp(j*phi)``. The output rate
    must hold the envelope's band; the IF band must have been filtered (BPF1) beforehand.
    """

    def __init__(self, if_hz: float, sample_rate_hz: float):
        super().__init__()
        self.if_hz, self.sample_rate_hz = float(if_hz), float(sample_rate_hz)

    def forward(self, sig: Signal) -> Signal:
        if sig.is_complex:
            raise ValueError("IQDemodulator expects a real signal")
        if _whole_bins(self.if_hz, sig) is None:
            x = sig.samples()
            t = _time_axis(sig, x.device)
            spec = torch.fft.fft(x)
            spec[..., (sig.n + 1) // 2:] = 0  # analytic signal: keep f > 0, doubled
            spec[..., 1:(sig.n + 1) // 2] *= 2
            xa = torch.fft.ifft(spec)
            e = xa * phasor(-2 * math.pi * torch.frac(self.if_hz * t)).to(xa.dtype)
            return Signal.from_samples(e, sig.sample_rate_hz).resample(self.sample_rate_hz)
        return self.band(sig.spectrum(), 0, sig.n, sig.sample_rate_hz)  # whole bins: a slice of the spectrum

    def band(self, x: torch.Tensor, band_start: int, n: int, input_rate_hz: float) -> Signal | None:
        """:meth:`forward` for a real signal whose rfft bins are ``x`` on ``[band_start,
        band_start + x.shape[-1])`` and zero elsewhere; None unless the IF is a whole bin."""
        k_if = self.if_hz * n / input_rate_hz
        if abs(k_if - round(k_if)) > 1e-9:
            return None
        k_if = round(k_if)
        n_out = round(n * self.sample_rate_hz / input_rate_hz)
        half = n_out // 2
        lo_k = max(1, k_if - half + 1, band_start)
        hi_k = min(n // 2 + 1, k_if + half, band_start + x.shape[-1])
        out = x.new_zeros(x.shape[:-1] + (n_out,))
        if hi_k > lo_k:
            idx = torch.arange(lo_k, hi_k, device=x.device) - k_if
            out[..., idx % n_out] = (2.0 * n_out / n) * x[..., lo_k - band_start:hi_k - band_start]
        return Signal.from_spectrum(out, n_out, self.sample_rate_hz, True)


class Dechirp(nn.Module):
    """Multiply by the reference chirp ``m(t)`` (real) or ``exp(+j*2*pi*phase(t))`` (complex).

    A down chirp (``rate_hz_s < 0``), complex: the product is conjugated, moving the
    beat from ``-|k|*dtau`` to ``+|k|*dtau`` so the range window is the same for both directions.

    The reference starts at the window start, i.e. it is the transmitted chirp delayed to the
    range gate; ``error`` (a reference-chirp correction, ``system.reference_correction``) gives it
    the transmitted chirp's frequency error too (:class:`~torchladar.waveform.ChirpNonlinearity`). It is built in float64 (:mod:`torchladar.waveform`) and kept as a buffer.
    """

    def __init__(self, start_hz: float, rate_hz_s: float, duration_s: float, phase_rad: float = 0.0,
                 analytic: bool = False, error: ChirpNonlinearity | None = None, offset_s: float = 0.0):
        super().__init__()
        self.offset_s = float(offset_s)  # the window's first sample after the gate (a pulse longer than the window)
        self.start_hz, self.rate_hz_s, self.duration_s = start_hz, rate_hz_s, duration_s
        self.error = error  # the reference's frequency error (a reference-chirp correction); None: linear
        self.phase_rad, self.analytic = phase_rad, analytic
        self.mirror = analytic and rate_hz_s < 0  # a down chirp's complex product is conjugated
        self.register_buffer("ref", None, persistent=False)
        self._ref_key: tuple | None = None

    def reference(self, n: int, sample_rate_hz: float, dtype: torch.dtype, device) -> torch.Tensor:
        """The reference on ``n`` samples at ``sample_rate_hz``, a non-persistent buffer (built
        once for the (n, rate, dtype) it is used at; ``.to()`` moves it)."""
        key = (n, float(sample_rate_hz), dtype)
        device = torch.device(device)
        if self._ref_key != key or self.ref is None or self.ref.device != device:
            t = torch.arange(n, dtype=torch.float64, device=device) / sample_rate_hz
            if self.offset_s != 0.0:
                t = t + self.offset_s
            if self.analytic:
                self.ref = analytic_chirp(t, self.start_hz, self.rate_hz_s, self.duration_s, self.phase_rad,
                                          dtype=dtype, error=self.error)
            else:
                self.ref = chirp(t, self.start_hz, self.rate_hz_s, self.duration_s, self.phase_rad, dtype=dtype,
                                 error=self.error)
            self._ref_key = key
        return self.ref

    def forward(self, sig: Signal) -> Signal:
        x = sig.samples()
        if self.analytic and not x.is_complex():
            raise ValueError("the analytic (I/Q) dechirp expects a complex envelope")
        ref = self.reference(sig.n, sig.sample_rate_hz, x.dtype, x.device)
        y = x * ref
        return Signal.from_samples(y.conj() if self.mirror else y, sig.sample_rate_hz)


class ADC(nn.Module):
    """An analogue-to-digital converter on the dechirped beat after LPF2 (docs/physics.md, section 7).

    The signal is first resampled to ``sample_rate_hz`` (:meth:`Signal.resample`: exact for the
    band-limited LPF2 output; for a non-brick-wall LPF2 an ideal anti-alias filter at the new
    Nyquist frequency), then each real sample (the I and the Q sample apart for a complex signal)
    is quantised by a ``bits``-bit mid-tread uniform quantiser of step ``q = 2*FS/2**bits`` with
    two's-complement codes::

        y = q * clamp(round(x/q), -2**(bits-1), 2**(bits-1) - 1)

    (``round`` to the nearest integer, halves to even): the levels ``-FS, ..., FS - q``, so
    ``x`` is clipped at ``-FS`` and at ``FS - q``. The resampled signal's spectrum is rescaled
    with its length, so :class:`RangeSpectrum` (divided by the new n) gives the same bin amplitudes.
    """

    def __init__(self, bits: int, full_scale: float, sample_rate_hz: float):
        super().__init__()
        if not (isinstance(bits, int) and 1 <= bits <= 24):
            raise ValueError(f"bits = {bits!r} is invalid: use an integer in [1, 24]")
        if not full_scale > 0:
            raise ValueError(f"full_scale = {full_scale!r} is invalid: use a full-scale amplitude > 0")
        self.bits, self.full_scale, self.sample_rate_hz = bits, float(full_scale), float(sample_rate_hz)
        self.step = 2.0 * self.full_scale / 2.0**bits

    def quantise(self, x: torch.Tensor) -> torch.Tensor:
        """The quantiser on samples ``x`` (real, or complex: I and Q each)."""
        if x.is_complex():
            return torch.complex(self.quantise(x.real), self.quantise(x.imag))
        top = 2.0 ** (self.bits - 1)
        return torch.clamp(torch.round(x / self.step), -top, top - 1) * self.step

    def forward(self, sig: Signal) -> Signal:
        if sig.sample_rate_hz != self.sample_rate_hz:
            sig = sig.resample(self.sample_rate_hz)
        return Signal.from_samples(self.quantise(sig.samples()), self.sample_rate_hz)


class RangeSpectrum(nn.Module):
    """The DFT bins ``1..K`` of the range window ``(0, f_max]``, divided by n.

    With this normalisation a tone ``A*exp(j*2*pi*f*t)`` on a bin centre gives ``|Y| = A`` and
    a real ``A*cos(...)`` gives ``A/2``. Output: ``(..., K)`` complex.
    """

    def __init__(self, max_hz: float):
        super().__init__()
        self.max_hz = float(max_hz)

    def bins(self, sig_or_n, sample_rate_hz: float | None = None) -> range:
        n, fs = (sig_or_n.n, sig_or_n.sample_rate_hz) if isinstance(sig_or_n, Signal) else (sig_or_n, sample_rate_hz)
        return range(1, int(math.floor(self.max_hz * n / fs + 1e-9)) + 1)

    def forward(self, sig: Signal) -> torch.Tensor:
        b = self.bins(sig)
        return sig.spectrum()[..., b.start:b.stop] / sig.n


def integrate(per_pulse: torch.Tensor, mode: str = "coherent") -> torch.Tensor:
    """Pulse integration of range spectra ``(..., pulses, K)``.

    ``coherent`` (eq. 3-25): the mean of the complex spectra. ``noncoherent``: the root of the
    mean of ``|Y_p|**2``, returned as a real-valued complex spectrum, so ``|Y|**2`` is the mean
    pulse power (the phase between pulses is discarded: the remedy for a phase that wanders from
    pulse to pulse; a magnitude estimator must read it out).
    """
    if mode == "coherent":
        return per_pulse[..., 0, :] if per_pulse.shape[-2] == 1 else per_pulse.mean(dim=-2)
    power = (per_pulse.abs() ** 2).mean(dim=-2)
    return torch.sqrt(power).to(per_pulse.dtype)


class PulseIntegration(nn.Module):
    """Integration over the pulses (dim -2): :func:`integrate` in ``mode`` (coherent, eq. 3-25,
    or noncoherent)."""

    def __init__(self, mode: str = "coherent"):
        super().__init__()
        if mode not in ("coherent", "noncoherent"):
            raise ValueError(f"mode = {mode!r} is invalid: use 'coherent' or 'noncoherent'")
        self.mode = mode

    def forward(self, spec: torch.Tensor) -> torch.Tensor:
        return integrate(spec, self.mode)


CoherentIntegration = PulseIntegration  # the default mode
