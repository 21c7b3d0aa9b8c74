"""Range windows (``receiver.window``): a cosine-sum taper on the dechirped pulse, applied to the
range-window DFT bins.

Every window here is DFT-even (periodic) over the N samples of the pulse and a cosine sum

    w[n] = sum_{m=0}^{M} a_m*cos(2*pi*m*n/N),   n = 0..N-1,   max_n w[n] = w[N/2] = 1,

so windowing the pulse is a short convolution of its DFT bins (normalised by N, as
:class:`~torchladar.stages.RangeSpectrum`)::

    Y_w[k] = a_0*Y[k] + sum_{m=1}^{M} (a_m/2)*(Y[k - m] + Y[k + m]).

The windows (``receiver.window``): ``rect`` (no window, the default: the bins are untouched),
``hann`` and ``hamming`` (``torch.signal.windows.hann``/``hamming`` with ``sym=False``),
``blackman_harris`` (4-term, ``torch.signal.windows.general_cosine`` with Harris's coefficients
0.35875, 0.48829, 0.14128, 0.01168) and ``taylor`` (``receiver.taylor_nbar`` nearly equal
sidelobes at ``receiver.taylor_sll_db`` below the peak; its cosine-series coefficients ``F_m`` in
closed form, :func:`taylor_coefficients`, scaled so that its peak is 1).

Figures of a window (:class:`RangeWindow`): the coherent gain ``CG = mean(w) = a_0`` (a tone on a
bin centre keeps ``CG`` of its amplitude), the noise gain ``mean(w**2) = a_0**2 + sum a_m**2/2``
(white noise keeps that of its power per bin) and the equivalent noise bandwidth
``ENBW = N*sum(w**2)/(sum w)**2 = mean(w**2)/CG**2`` [bins]. The output SNR of
``docs/conventions.md`` (the signal bin's power over the far bins' mean) falls by the processing
loss ``10*log10(ENBW)`` for a tone on a bin centre; off a centre the loss is the window's
scalloping loss ``|W(1/2)|**2/|W(0)|**2`` instead of the rectangular window's 3.92 dB (the
estimators read the interpolated peak). ``docs/conventions.md`` ("Range windows") tabulates them.

Edges: the levels hold only the bins ``1..K`` of the range window, so the convolution takes the
bins outside it (DC, the negative frequencies, beyond LPF2) as zero: the window acts on the range
window's analytic signal. Its first and last M bins therefore differ from a time-domain window of
the real (envelope) or two-sided (I/Q) LPF2 output by what the left-out bins would add, and their
noise power is lower (fewer terms): every level computes the same numbers there.
"""

from __future__ import annotations

import math
from typing import Any

import torch
from torch import nn

#: the windows of ``receiver.window``
WINDOWS = ("rect", "hann", "hamming", "blackman_harris", "taylor")
#: the 4-term Blackman-Harris window's coefficients (Harris 1978, -92 dB sidelobes)
BLACKMAN_HARRIS = (0.35875, 0.48829, 0.14128, 0.01168)


def taylor_coefficients(nbar: int, sll_db: float) -> list[float]:
    """The Taylor window's cosine-series coefficients ``F_m``, m = 1..nbar-1 (Carrara, Goodman &
    Majewski, *Spotlight Synthetic Aperture Radar*, app. D.2; Doerry, SAND2017-4042)::

        A = acosh(10**(sll/20))/pi,  sigma**2 = nbar**2/(A**2 + (nbar - 1/2)**2),
        F_m = (-1)**(m+1) * prod_{n=1}^{nbar-1} [1 - m**2/(sigma**2*(A**2 + (n - 1/2)**2))]
              / (2 * prod_{n=1, n!=m}^{nbar-1} [1 - m**2/n**2]),

    the window centred on the pulse being ``1 + 2*sum_m F_m*cos(2*pi*m*x)``, ``x`` the time from
    the centre over the length (``scipy.signal.windows.taylor`` builds the same sum)."""
    a = math.acosh(10 ** (sll_db / 20)) / math.pi
    s2 = nbar**2 / (a**2 + (nbar - 0.5) ** 2)
    out = []
    for m in range(1, nbar):
        num = math.prod(1 - m**2 / (s2 * (a**2 + (n - 0.5) ** 2)) for n in range(1, nbar))
        den = 2 * math.prod(1 - m**2 / n**2 for n in range(1, nbar) if n != m)
        out.append((-1) ** (m + 1) * num / den)
    return out


def cosine_coefficients(name: str, taylor_nbar: int = 4, taylor_sll_db: float = 30.0) -> tuple[float, ...]:
    """``a_0..a_M`` of the window ``name`` as ``w[n] = sum_m a_m*cos(2*pi*m*n/N)`` (peak 1 at n = N/2)."""
    if name == "rect":
        return (1.0,)
    if name == "hann":
        return (0.5, -0.5)
    if name == "hamming":
        return (0.54, -0.46)
    if name == "blackman_harris":
        return tuple((-1) ** m * c for m, c in enumerate(BLACKMAN_HARRIS))
    if name == "taylor":  # centred at N/2: cos(2*pi*m*(n - N/2)/N) = (-1)**m * cos(2*pi*m*n/N)
        f = taylor_coefficients(taylor_nbar, taylor_sll_db)
        peak = 1 + 2 * sum(f)
        return (1 / peak,) + tuple(2 * (-1) ** m * fm / peak for m, fm in enumerate(f, start=1))
    raise ValueError(f"window = {name!r} is invalid: use one of {', '.join(WINDOWS)}")


def window_samples(name: str, n: int, taylor_nbar: int = 4, taylor_sll_db: float = 30.0,
                   dtype: torch.dtype = torch.float64) -> torch.Tensor:
    """The window on ``n`` samples (DFT-even): torch's own window where it has one, else the cosine sum."""
    windows = torch.signal.windows
    if name == "rect":
        return torch.ones(n, dtype=dtype)
    if name == "hann":
        return windows.hann(n, sym=False, dtype=dtype)
    if name == "hamming":
        return windows.hamming(n, sym=False, dtype=dtype)
    if name == "blackman_harris":
        return windows.general_cosine(n, a=list(BLACKMAN_HARRIS), sym=False, dtype=dtype)
    a = cosine_coefficients(name, taylor_nbar, taylor_sll_db)
    k = torch.arange(n, dtype=torch.float64)
    return sum(c * torch.cos(2 * math.pi * m * k / n) for m, c in enumerate(a)).to(dtype)


class RangeWindow(nn.Module):
    """The window ``name`` applied to range-window bins ``(..., K)`` (complex or real) as the
    convolution of the module docstring, bins outside ``1..K`` taken as zero."""

    def __init__(self, name: str, taylor_nbar: int = 4, taylor_sll_db: float = 30.0):
        super().__init__()
        if name not in WINDOWS:
            raise ValueError(f"window = {name!r} is invalid: use one of {', '.join(WINDOWS)}")
        self.name, self.taylor_nbar, self.taylor_sll_db = name, int(taylor_nbar), float(taylor_sll_db)
        self.coefficients = cosine_coefficients(name, taylor_nbar, taylor_sll_db)

    @property
    def half_width(self) -> int:
        """M: the bins each side that one bin spreads into."""
        return len(self.coefficients) - 1

    @property
    def kernel(self) -> tuple[float, ...]:
        """The convolution's taps ``c_{-M}..c_M``: ``a_m/2`` beside the centre ``a_0``."""
        a = self.coefficients
        side = [c / 2 for c in a[1:]]
        return tuple(side[::-1]) + (a[0],) + tuple(side)

    @property
    def coherent_gain(self) -> float:
        """``CG = mean(w) = a_0``: the amplitude a tone on a bin centre keeps."""
        return self.coefficients[0]

    @property
    def noise_gain(self) -> float:
        """``mean(w**2) = sum_j c_j**2``: the power per bin that white noise keeps (away from the edges)."""
        return sum(c * c for c in self.kernel)

    @property
    def enbw_bins(self) -> float:
        """The equivalent noise bandwidth ``N*sum(w**2)/(sum w)**2 = mean(w**2)/CG**2`` [bins]."""
        return self.noise_gain / self.coherent_gain**2

    def noise_correlation(self, lag: int) -> float:
        """The complex correlation coefficient of white noise's windowed bins ``lag`` apart (away from the edges)."""
        c = self.kernel
        return sum(c[i] * c[i + abs(lag)] for i in range(len(c) - abs(lag))) / self.noise_gain

    def power(self, n: int) -> torch.Tensor:
        """``w[t]**2`` on ``n`` samples over the pulse (float64): a non-stationary noise of variance
        ``q[t]`` per sample puts ``mean(w**2*q)/n`` into each windowed bin (away from the edges)."""
        return window_samples(self.name, n, self.taylor_nbar, self.taylor_sll_db).square()

    def forward(self, bins: torch.Tensor) -> torch.Tensor:
        K, M = bins.shape[-1], self.half_width
        zeros = bins.new_zeros(bins.shape[:-1] + (M,))
        padded = torch.cat([zeros, bins, zeros], dim=-1)
        out = None
        for j, c in enumerate(self.kernel):  # tap c_{j - M} multiplies Y[k - (j - M)]
            term = padded[..., 2 * M - j:2 * M - j + K] * c
            out = term if out is None else out + term
        return out

    def describe(self) -> str:
        what = f"taylor(nbar={self.taylor_nbar}, sll={self.taylor_sll_db:g} dB)" if self.name == "taylor" else self.name
        return (f"{what} window: {2 * self.half_width + 1}-tap convolution of the bins, CG {self.coherent_gain:.4f}, "
                f"ENBW {self.enbw_bins:.3f} bins")


def range_window(receiver: Any) -> RangeWindow | None:
    """``receiver.window`` of a receiver config group as a :class:`RangeWindow`; None for ``rect``
    (and a config without the key): the bins are then left as they are, bitwise."""
    name = getattr(receiver, "window", "rect")
    if name == "rect":
        return None
    return RangeWindow(name, getattr(receiver, "taylor_nbar", 4), getattr(receiver, "taylor_sll_db", 30.0))
