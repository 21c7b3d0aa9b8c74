"""FFT-domain mask filters: zero-phase magnitude responses applied to DFT bins.

A filter is a real mask ``H(f) >= 0`` multiplied onto the spectrum of ``[..., samples]``
signals. Real signals use the one-sided ``rfft`` bins ``f_k = k*fs/n``, ``k = 0..n//2``;
complex signals use all ``fft`` bins with the mask evaluated at ``|f|`` (a low-pass acts on
both sides, the way a real analogue filter acts on a complex envelope's I and Q).

Shapes:
    ``brickwall``   H = 1 for ``low <= |f| <= high``, 0 elsewhere (the thesis's ideal filters)
    ``butterworth`` ``|H| = [1 + (low/|f|)**(2N)]**-1/2 * [1 + (|f|/high)**(2N)]**-1/2``
                    (the magnitude of an order-N analogue Butterworth band-pass; ``low = 0`` is
                    a low-pass), applied without its phase

Masks are built in float64 and cast once to the signal's real dtype; :class:`MaskFilter` keeps
the mask it last used as a non-persistent buffer (``.to(device)`` moves it, ``state_dict()``
leaves it out), rebuilt only when the bins, rate, sidedness or dtype change.

Shape:
    x: ``(..., n)`` real or complex; the output has the shape and dtype of ``x``.

>>> import torch
>>> lpf = MaskFilter(0.0, 10.0)
>>> t = torch.arange(100, dtype=torch.float64) / 100.0
>>> x = torch.cos(2 * torch.pi * 5 * t) + torch.cos(2 * torch.pi * 20 * t)
>>> y = lpf(x, sample_rate_hz=100.0)
>>> bool(torch.allclose(y, torch.cos(2 * torch.pi * 5 * t), atol=1e-12))
True
"""

from __future__ import annotations

import torch
from torch import nn

FILTER_SHAPES = ("brickwall", "butterworth")


def frequency_grid_hz(n: int, sample_rate_hz: float, onesided: bool) -> torch.Tensor:
    """Bin frequencies [Hz] in float64: ``rfftfreq`` if ``onesided`` else ``|fftfreq|``."""
    if onesided:
        return torch.fft.rfftfreq(n, d=1.0 / sample_rate_hz, dtype=torch.float64)
    return torch.fft.fftfreq(n, d=1.0 / sample_rate_hz, dtype=torch.float64).abs()


def band_mask(
    freq_hz: torch.Tensor, low_hz: float, high_hz: float, shape: str = "brickwall", order: int = 8
) -> torch.Tensor:
    """Magnitude response on the frequencies ``freq_hz`` (>= 0) of a band [low, high] Hz."""
    if not 0.0 <= low_hz < high_hz:
        raise ValueError(f"band edges must satisfy 0 <= low < high, got low={low_hz}, high={high_hz}")
    if shape == "brickwall":
        return ((freq_hz >= low_hz) & (freq_hz <= high_hz)).to(torch.float64)
    if shape == "butterworth":
        if order < 1:
            raise ValueError(f"order = {order} is invalid: must be >= 1")
        h = 1.0 / torch.sqrt(1.0 + (freq_hz / high_hz) ** (2 * order))
        if low_hz > 0.0:
            h = h * _butterworth_highpass(freq_hz / low_hz, order)
        return h
    raise ValueError(f"shape = {shape!r} is invalid: use one of {', '.join(FILTER_SHAPES)}")


def _butterworth_highpass(x: torch.Tensor, order: int) -> torch.Tensor:
    """``[1 + x**(-2N)]**-1/2`` at ``x = f/f_low >= 0``, written so that neither the value nor the
    gradient (w.r.t. f or f_low) overflows: ``x**N/sqrt(1 + x**(2N))`` below the edge (0 at DC),
    ``1/sqrt(1 + x**(-2N))`` above it; each branch sees only its own side of x (``torch.where``
    would turn the other branch's inf into a NaN gradient)."""
    below = x < 1.0
    one = torch.ones_like(x)
    lo, hi = torch.where(below, x, one), torch.where(below, one, x)
    return torch.where(below, lo**order / torch.sqrt(1.0 + lo ** (2 * order)), 1.0 / torch.sqrt(1.0 + hi ** (-2 * order)))


def apply_mask(x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Filter ``x`` (time domain, last axis) by the mask of its rfft/fft bins."""
    n = x.shape[-1]
    if x.is_complex():
        return torch.fft.ifft(torch.fft.fft(x) * mask, n=n)
    return torch.fft.irfft(torch.fft.rfft(x) * mask, n=n)


class MaskFilter(nn.Module):
    """A band filter [low_hz, high_hz] applied in the FFT domain, with its masks cached.

    Parameters
    ----------
    low_hz, high_hz : band edges [Hz]; ``low_hz = 0`` makes a low-pass.
    shape : ``"brickwall"`` or ``"butterworth"``.
    order : Butterworth order (ignored by the brick wall).
    """

    def __init__(self, low_hz: float, high_hz: float, shape: str = "brickwall", order: int = 8):
        super().__init__()
        band_mask(torch.tensor([1.0], dtype=torch.float64), low_hz, high_hz, shape, order)  # validates
        self.low_hz, self.high_hz, self.shape, self.order = float(low_hz), float(high_hz), shape, order
        self.register_buffer("mask_bins", None, persistent=False)  # the mask last used (mask())
        self._mask_key: tuple | None = None
        self._bin_ranges: dict[tuple, tuple[int, int]] = {}

    def extra_repr(self) -> str:
        return f"low_hz={self.low_hz:g}, high_hz={self.high_hz:g}, shape={self.shape}, order={self.order}"

    def mask(self, n: int, sample_rate_hz: float, onesided: bool = True,
             dtype: torch.dtype = torch.float64, device: torch.device | str = "cpu") -> torch.Tensor:
        """The mask on the n-point DFT bins at ``sample_rate_hz``, cast to ``dtype`` (real)."""
        if dtype.is_complex:
            dtype = torch.empty((), dtype=dtype).real.dtype
        key, device = (n, float(sample_rate_hz), onesided, dtype), torch.device(device)
        if self._mask_key != key or self.mask_bins is None or self.mask_bins.device != device:
            self.mask_bins = self._build(n, sample_rate_hz, onesided).to(dtype=dtype, device=device)
            self._mask_key = key
        return self.mask_bins

    def _build(self, n: int, sample_rate_hz: float, onesided: bool) -> torch.Tensor:
        return band_mask(frequency_grid_hz(n, sample_rate_hz, onesided), self.low_hz, self.high_hz, self.shape,
                         self.order)

    def bin_range(self, n: int, sample_rate_hz: float) -> tuple[int, int]:
        """First and one-past-last rfft bin where the mask is not zero (cached)."""
        key = (n, float(sample_rate_hz))
        if key not in self._bin_ranges:
            nz = torch.nonzero(self._build(n, sample_rate_hz, True)).flatten()
            self._bin_ranges[key] = (int(nz[0]), int(nz[-1]) + 1) if nz.numel() else (0, 0)
        return self._bin_ranges[key]

    def forward(self, x: torch.Tensor, sample_rate_hz: float) -> torch.Tensor:
        mask = self.mask(x.shape[-1], sample_rate_hz, onesided=not x.is_complex(), dtype=x.dtype,
                         device=x.device)
        return apply_mask(x, mask)
