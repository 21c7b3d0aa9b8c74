"""A sampled signal held as samples or as its DFT, converted only when a stage needs the other.

The receiver's stages alternate between the frequency domain (mask filters, frequency
shifts) and the time domain (rectifier, dechirp). :class:`Signal` keeps whichever
representation the last stage produced, so consecutive frequency-domain stages cost no FFTs.
Real signals use ``rfft`` bins (``n//2 + 1``), complex ones ``fft`` bins (``n``); spectra are
unnormalised (``torch.fft`` "backward" norm).

Shape:
    samples: ``(..., n)``; spectrum: ``(..., n//2 + 1)`` (real) or ``(..., n)`` (complex).

>>> import torch
>>> s = Signal.from_samples(torch.ones(2, 3, 8), sample_rate_hz=8.0)
>>> s.spectrum()[..., 0]
tensor([[8.+0.j, 8.+0.j, 8.+0.j],
        [8.+0.j, 8.+0.j, 8.+0.j]])
>>> s.resample(4.0).samples().shape
torch.Size([2, 3, 4])
"""

from __future__ import annotations

from dataclasses import dataclass

import torch


@dataclass
class Signal:
    """Samples or spectrum (at least one set) of a signal with n samples at ``sample_rate_hz``."""

    n: int
    sample_rate_hz: float
    is_complex: bool
    _samples: torch.Tensor | None = None
    _spectrum: torch.Tensor | None = None

    @classmethod
    def from_samples(cls, x: torch.Tensor, sample_rate_hz: float) -> "Signal":
        return cls(x.shape[-1], float(sample_rate_hz), x.is_complex(), _samples=x)

    @classmethod
    def from_spectrum(cls, spec: torch.Tensor, n: int, sample_rate_hz: float, is_complex: bool
                      ) -> "Signal":
        expected = n if is_complex else n // 2 + 1
        if spec.shape[-1] != expected:
            raise ValueError(f"spectrum has {spec.shape[-1]} bins, expected {expected} for n={n}")
        return cls(n, float(sample_rate_hz), is_complex, _spectrum=spec)

    @property
    def bin_hz(self) -> float:
        return self.sample_rate_hz / self.n

    def samples(self) -> torch.Tensor:
        if self._samples is None:
            ifft = torch.fft.ifft if self.is_complex else torch.fft.irfft
            self._samples = ifft(self._spectrum, n=self.n)
        return self._samples

    def spectrum(self) -> torch.Tensor:
        if self._spectrum is None:
            fft = torch.fft.fft if self.is_complex else torch.fft.rfft
            self._spectrum = fft(self._samples)
        return self._spectrum

    def resample(self, sample_rate_hz: float) -> "Signal":
        """Change the rate by truncating (or zero-padding) the spectrum.

        Exact for a signal band-limited below both Nyquist frequencies; the new length
        ``n*new/old`` must be an integer. Amplitudes are preserved (the spectrum is rescaled).
        """
        ratio = sample_rate_hz / self.sample_rate_hz
        n_new = round(self.n * ratio)
        if abs(n_new - self.n * ratio) > 1e-9 * self.n:
            raise ValueError(f"cannot resample n={self.n} from {self.sample_rate_hz:g} Hz to "
                             f"{sample_rate_hz:g} Hz: the new length is not an integer")
        spec = self.spectrum()
        scale = n_new / self.n
        if self.is_complex:
            half = min(n_new, self.n) // 2
            out = spec.new_zeros(spec.shape[:-1] + (n_new,))
            out[..., :half] = spec[..., :half]
            out[..., n_new - half:] = spec[..., self.n - half:]
        else:
            keep = min(n_new // 2 + 1, spec.shape[-1])
            out = spec.new_zeros(spec.shape[:-1] + (n_new // 2 + 1,))
            out[..., :keep] = spec[..., :keep]
        return Signal.from_spectrum(out * scale, n_new, sample_rate_hz, self.is_complex)
