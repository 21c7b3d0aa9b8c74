"""Property tests (hypothesis): filters, Parseval, noise PSD, chunk invariance."""

from __future__ import annotations

import math

import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from torchladar.filters import MaskFilter
from torchladar.photodetector import white_noise_spectrum
from torchladar.signal import Signal
from torchladar.simulator import Simulator

edges = st.tuples(st.floats(0.0, 0.45), st.floats(0.01, 0.5)).filter(lambda e: e[0] < e[1])
shapes = st.sampled_from(["brickwall", "butterworth"])


@settings(max_examples=40, deadline=None)
@given(edges, shapes, st.integers(16, 512), st.floats(-3, 3), st.floats(-3, 3), st.integers(0, 2**31))
def test_mask_filters_are_linear(band, shape, n, a, b, seed):
    g = torch.Generator().manual_seed(seed)
    x, y = torch.randn(2, n, generator=g, dtype=torch.float64)
    f = MaskFilter(band[0], band[1], shape, order=4)
    torch.testing.assert_close(f(a * x + b * y, 1.0), a * f(x, 1.0) + b * f(y, 1.0), rtol=1e-9, atol=1e-9)


@settings(max_examples=40, deadline=None)
@given(edges, st.integers(16, 512), st.integers(0, 2**31), st.booleans())
def test_brickwall_masks_are_idempotent(band, n, seed, complex_signal):
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(n, 2, generator=g, dtype=torch.float64)
    x = torch.view_as_complex(x) if complex_signal else x[:, 0]
    f = MaskFilter(band[0], band[1])
    once = f(x, 1.0)
    torch.testing.assert_close(f(once, 1.0), once, rtol=0, atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(st.integers(2, 600), st.integers(0, 2**31))
def test_parseval(n, seed):
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(n, generator=g, dtype=torch.float64)
    X = Signal.from_samples(x, 1.0).spectrum()
    w = torch.full((X.numel(),), 2.0, dtype=torch.float64)
    w[0] = 1.0
    if n % 2 == 0:
        w[-1] = 1.0
    assert math.isclose(float((w * X.abs() ** 2).sum() / n), float((x**2).sum()), rel_tol=1e-10)


@settings(max_examples=25, deadline=None)
@given(st.floats(1e-24, 1e-18), st.floats(1e6, 1e10), st.integers(0, 2**31))
def test_noise_bins_match_the_psd(psd, fs, seed):
    """White noise of one-sided PSD S drawn as rfft bins: the band power is S*B (within the
    statistical error of 4000 bins x 8 trials, < 5 % at 4 sigma)."""
    n = 10_000
    bins = (1000, 5000)
    spec = white_noise_spectrum(torch.tensor(psd, dtype=torch.float64), n, fs, bins, range(8), 1, seed % 1000,
                                dtype=torch.float64)
    band_power = 2 * (spec.abs() ** 2).sum(-1) / n**2  # mean square of the band component
    expected = psd * (bins[1] - bins[0]) * fs / n
    assert math.isclose(float(band_power.mean()), expected, rel_tol=0.05)


@settings(max_examples=6, deadline=None)
@given(st.integers(1, 5), st.sampled_from(["passband", "baseband", "beat"]), st.integers(0, 100))
def test_results_invariant_to_chunk_size(trials_per_chunk, level, seed):
    from torchladar.app import compose

    base = ["system.pulse_length_s=4e-6", "system.pri_s=10e-6", "scene.gate_m=599990", "sim.trials=5",
            "sim.pulses=2", f"sim.fidelity={level}", f"sim.seed={seed}", "receiver.detector=iq"]
    whole_sim = Simulator.from_config(compose(base), input_power_w=1e-10)
    whole = whole_sim.run().spectrum
    # the chunk's trials beside the arrays the run keeps to its end, and at least the read-out at
    # the end (torchladar.resources; for beat, whose chunks are small, the read-out can set the budget)
    res = whole_sim.resources
    chunk = trials_per_chunk * whole_sim.level.bytes_per_trial(2) + res.held_bytes
    gb = max(chunk, res.end_bytes * (1 + 1e-6)) / 2**30
    parts = Simulator.from_config(compose(base + [f"sim.max_memory_gb={gb}"]), input_power_w=1e-10)
    assert parts.chunk_trials() >= trials_per_chunk
    if chunk > res.end_bytes:
        assert parts.chunk_trials() == trials_per_chunk
    torch.testing.assert_close(parts.run().spectrum, whole, rtol=1e-5, atol=1e-6 * float(whole.abs().max()))
