"""Range estimators on pure and noisy tones, against the Cramer-Rao bound."""

from __future__ import annotations

import math

import pytest
import torch

from torchladar.estimation import crlb_range_m, dtft_from_bins, interpolate_peak

N = 1000


def tone_bins(freq_bins: torch.Tensor, amplitude=1.0, phase=0.3, window=slice(1, 429)):
    n = torch.arange(N, dtype=torch.float64)
    x = amplitude * torch.exp(2j * math.pi * freq_bins.reshape(-1, 1) * n / N + 1j * phase)
    return torch.fft.fft(x)[..., window] / N


OFFSETS = torch.linspace(-0.5, 0.5, 21, dtype=torch.float64)


@pytest.mark.parametrize("method,bound", [("candan", 1e-5), ("quinn", 1e-5), ("zoom", 5e-3)])
def test_noise_free_bias_below_one_percent_of_a_bin(method, bound):
    """Over a sweep of bin offsets: Candan's and Quinn's estimators are exact for a pure tone to
    1e-5 bin; zoom (DTFT from the window bins only) to 5e-3 (the bins outside the window are
    missing from its interpolation)."""
    f = 200.0 + OFFSETS
    k, d = interpolate_peak(tone_bins(f), method, N)
    err = (k.double() + 1 + d.double()) - f
    assert float(err.abs().max()) < bound


def test_parabolic_magnitude_interpolation_is_biased_on_a_rectangular_window():
    """The classical parabola through |Y| is biased by up to ~0.23 bin without a taper (why
    the package's default is Candan's estimator)."""
    f = 200.0 + OFFSETS
    k, d = interpolate_peak(tone_bins(f), "parabolic", N)
    err = (k.double() + 1 + d.double()) - f
    assert 0.15 < float(err.abs().max()) < 0.3
    assert float(err.abs().min()) < 1e-9  # exact on a bin centre and half way


def test_dtft_interpolation_reproduces_the_bins():
    y = tone_bins(torch.tensor([150.3]))
    nu = torch.arange(0, 428, dtype=torch.float64).unsqueeze(0)
    torch.testing.assert_close(dtft_from_bins(y, nu, N), y, rtol=0, atol=1e-12)


@pytest.mark.parametrize("method,ratio_max", [("zoom", 1.10), ("candan", 2.0), ("quinn", 1.3)])
def test_rmse_against_the_crlb_at_high_snr(method, ratio_max):
    """Complex tone in complex white noise at 20 dB output SNR, offsets uniform over a bin.
    zoom (the periodogram maximiser) is within 10 % of the Rife-Boorstyn bound (the issue's
    target for the best estimator); Candan's three-bin estimator is 1.3-1.7x above it; Quinn's
    second estimator ~1.2x in RMSE (its variance 1.6x the bound at a bin centre, 1.1x near half
    a bin; with the sign of its tau correction reversed it was 2.6x)."""
    gen = torch.Generator().manual_seed(5)
    trials, snr = 4000, 100.0
    f = 200.0 + torch.rand(trials, generator=gen, dtype=torch.float64) - 0.5
    y = tone_bins(f)
    noise = torch.randn(trials, 428, 2, generator=gen, dtype=torch.float64)
    y = y + torch.view_as_complex(noise) * math.sqrt(1 / snr / 2)
    k, d = interpolate_peak(y, method, N)
    err_bins = (k.double() + 1 + d.double()) - f
    rmse = float(err_bins.pow(2).mean().sqrt())
    crlb = float(crlb_range_m(snr, 1.0))  # in bins when the resolution is 1
    assert 0.95 * crlb < rmse < ratio_max * crlb
