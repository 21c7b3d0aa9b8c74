"""FFT-mask filters against independently computed ideal responses, and Parseval."""

import numpy as np
import pytest
import scipy.signal
import torch

from torchladar.filters import MaskFilter, band_mask, frequency_grid_hz
from torchladar.signal import Signal


@pytest.mark.parametrize("low,high", [(0.0, 467e6), (160e6, 1.06e9), (3.2e9, 4.0e9)])
def test_brickwall_mask_matches_numpy(low, high):
    n, fs = 4000, 10e9
    f = np.fft.rfftfreq(n, 1 / fs)
    expected = ((f >= low) & (f <= high)).astype(float)
    got = MaskFilter(low, high).mask(n, fs).numpy()
    np.testing.assert_array_equal(got, expected)


@pytest.mark.parametrize("low,high,order", [(0.0, 10.7e6, 4), (160e6, 1.06e9, 8)])
def test_butterworth_mask_matches_scipy_analog_magnitude(low, high, order):
    f = np.linspace(1e6, 3e9, 2000)
    w = 2 * np.pi * f
    _, h_lp = scipy.signal.freqs(*scipy.signal.butter(order, 2 * np.pi * high, "low", analog=True), worN=w)
    expected = np.abs(h_lp)
    if low > 0:
        _, h_hp = scipy.signal.freqs(*scipy.signal.butter(order, 2 * np.pi * low, "high", analog=True), worN=w)
        expected = expected * np.abs(h_hp)
    got = band_mask(torch.tensor(f, dtype=torch.float64), low, high, "butterworth", order).numpy()
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-15)


def test_complex_signal_uses_two_sided_mask():
    n, fs = 1000, 1000.0
    t = torch.arange(n, dtype=torch.float64) / fs
    x = torch.exp(2j * torch.pi * 30 * t) + torch.exp(-2j * torch.pi * 30 * t) + torch.exp(2j * torch.pi * 200 * t)
    y = MaskFilter(0.0, 50.0)(x, fs)
    torch.testing.assert_close(y, 2 * torch.cos(2 * torch.pi * 30 * t).to(y.dtype), atol=1e-12, rtol=0)


def test_masks_cached_per_key_and_cast_once():
    f = MaskFilter(1.0, 2.0)
    a = f.mask(64, 10.0, dtype=torch.float32)
    assert a.dtype == torch.float32
    assert f.mask(64, 10.0, dtype=torch.float32) is a
    assert f.mask(64, 10.0, dtype=torch.float64) is not a


def test_parseval_for_rfft_bins():
    g = torch.Generator().manual_seed(3)
    x = torch.randn(3, 1001, generator=g, dtype=torch.float64)
    X = Signal.from_samples(x, 1.0).spectrum()
    weights = torch.full((X.shape[-1],), 2.0, dtype=torch.float64)
    weights[0] = 1.0  # n odd: no Nyquist bin
    energy_f = (weights * X.abs() ** 2).sum(-1) / x.shape[-1]
    torch.testing.assert_close(energy_f, (x**2).sum(-1), rtol=1e-12, atol=0)


def test_bad_band_edges_rejected():
    with pytest.raises(ValueError, match="low < high"):
        MaskFilter(2.0, 1.0)
    with pytest.raises(ValueError, match="shape"):
        MaskFilter(0.0, 1.0, shape="chebyshev")


def test_frequency_grid():
    f = frequency_grid_hz(8, 8.0, onesided=False)
    assert f.tolist() == [0, 1, 2, 3, 4, 3, 2, 1]
