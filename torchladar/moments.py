"""Running mean and variance of a stream of values that arrives in chunks.

A run's read-out sees its trials one chunk at a time (:mod:`torchladar.readout`), so its means
and spreads are merged chunk by chunk with the pairwise update of Chan, Golub & LeVeque (1979):
each chunk's own mean (about a fixed shift, the first chunk's mean) and sum of squared
deviations, then

    n = n_a + n_b,   mean = mean_a + d*n_b/n,   M2 = M2_a + M2_b + d**2*n_a*n_b/n,   d = mean_b - mean_a

in float64. Unlike ``sum(x**2) - n*mean**2`` it does not cancel when the spread is tiny beside
the mean (a signal-bin power at 100 dB SNR), and with one chunk it is the two-pass result.
"""

from __future__ import annotations

import math

import torch


class RunningMoments:
    """Count, mean and sum of squared deviations of the values added so far.

    The chunks' means are taken about the first chunk's mean (a fixed shift), so that merging
    them does not lose the spread to the rounding of a large mean."""

    def __init__(self) -> None:
        self.count = 0
        self.shift = 0.0  # the first chunk's mean
        self.offset = 0.0  # the mean less the shift
        self.m2 = 0.0

    @property
    def mean(self) -> float:
        return self.shift + self.offset if self.count else float("nan")

    def add(self, values: torch.Tensor) -> None:
        x = values.detach().to(torch.float64).reshape(-1)
        n_b = x.numel()
        if n_b == 0:
            return
        if self.count == 0:  # the shift, and the first chunk's mean about it (below its rounding)
            self.shift, self.count = float(x.mean()), n_b
            y = x - self.shift
            self.offset = float(y.mean())
            self.m2 = float((y - self.offset).square().sum())
            return
        y = x - self.shift
        mean_b = float(y.mean())
        m2_b = float((y - mean_b).square().sum())
        n = self.count + n_b
        d = mean_b - self.offset
        self.offset += d * n_b / n
        self.m2 += m2_b + d * d * self.count * n_b / n
        self.count = n

    def std(self) -> float:
        """The sample standard deviation (``n - 1`` in the denominator); NaN below two values."""
        return math.sqrt(max(self.m2, 0.0) / (self.count - 1)) if self.count > 1 else float("nan")
