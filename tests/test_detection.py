"""Detection: thresholds, CA-CFAR, Wilson intervals, and the analytic references."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
import torch
from scipy import integrate, special

from torchladar.detection import (
    albersheim_snr_db, ca_cfar, detection_probability_known_tone, empirical_threshold, marcum_q1,
    marcum_q1_quadrature, threshold_factor, wilson_interval,
)


def _rice_tail(a: float, b: float) -> float:
    """Q1(a, b) from its definition, the Rice density's tail (adaptive quadrature; i0e scaled)."""
    pdf = lambda x: x * math.exp(-0.5 * (x - a) ** 2) * special.i0e(a * x)  # noqa: E731
    if b < a:  # the bulk lies below b: 1 - the head
        return 1.0 - integrate.quad(pdf, 0.0, b, epsabs=1e-14, epsrel=1e-13)[0]
    return integrate.quad(pdf, b, b + 60.0, epsabs=1e-300, epsrel=1e-13, limit=200)[0]


@pytest.mark.parametrize("a,b", [(0.0, 1.0), (1.0, 2.0), (4.0, 3.0), (6.3, 4.3), (10.0, 12.0), (3.0, 9.0)])
def test_marcum_q_is_the_rice_tail(a, b):
    want = _rice_tail(a, b)
    assert float(marcum_q1(a, b)) == pytest.approx(want, rel=1e-9, abs=1e-15)
    assert float(marcum_q1_quadrature(a, b)) == pytest.approx(want, rel=1e-8, abs=1e-11)


def test_marcum_q_scipy_and_torch_quadrature_agree():
    a = torch.tensor([0.0, 0.1, 0.5, 1, 2, 3, 4.3, 6, 8, 10, 15, 20, 30, 40], dtype=torch.float64)[:, None]
    b = torch.tensor([0.0, 0.3, 1, 2, 3, 4.29, 5, 6, 8, 10, 12, 15, 20, 30], dtype=torch.float64)[None, :]
    fast, quad = marcum_q1(a, b), marcum_q1_quadrature(a, b)
    assert fast.shape == quad.shape == (14, 14) and fast.dtype == torch.float64
    assert torch.allclose(fast, quad, rtol=0, atol=1e-11)
    big = fast > 1e-12
    assert torch.allclose(fast[big], quad[big], rtol=1e-8, atol=0)


def test_marcum_q_differentiates_through_the_quadrature():
    a = torch.tensor([0.5, 3.0, 6.0], dtype=torch.float64, requires_grad=True)
    b = torch.tensor([1.0, 4.0, 5.0], dtype=torch.float64, requires_grad=True)
    q = marcum_q1(a, b)
    assert q.requires_grad
    da, db = torch.autograd.grad(q.sum(), (a, b))
    an, bn = a.detach().numpy(), b.detach().numpy()
    # dQ1/da = b exp(-(a^2 + b^2)/2) I1(ab), dQ1/db = -b exp(-(a^2 + b^2)/2) I0(ab)
    scale = bn * np.exp(-0.5 * (an - bn) ** 2)
    assert da.numpy() == pytest.approx(scale * special.i1e(an * bn), rel=1e-7)
    assert db.numpy() == pytest.approx(-scale * special.i0e(an * bn), rel=1e-7)
    with torch.no_grad():
        assert not marcum_q1(a, b).requires_grad


def test_monte_carlo_pd_of_a_known_tone_within_its_wilson_interval():
    gen = torch.Generator().manual_seed(2)
    trials, snr, pfa = 20000, 10 ** 1.1, 1e-3
    y = math.sqrt(snr) + torch.view_as_complex(torch.randn(trials, 2, generator=gen, dtype=torch.float64)) / math.sqrt(2)
    hits = int((y.abs() ** 2 > threshold_factor(pfa)).sum())
    lo, hi = wilson_interval(hits, trials)
    assert lo <= float(detection_probability_known_tone(snr, pfa)) <= hi


def test_ca_cfar_false_alarm_rate_within_its_interval():
    gen = torch.Generator().manual_seed(3)
    power = -torch.log(torch.rand(3000, 400, generator=gen, dtype=torch.float64))  # exponential, mean 1
    det, _ = ca_cfar(power, 1e-3, train=16, guard=2)
    lo, hi = wilson_interval(int(det.sum()), det.numel(), 0.99)
    assert lo <= 1e-3 <= hi


def test_ca_cfar_detects_a_strong_tone():
    power = torch.ones(1, 100, dtype=torch.float64)
    power[0, 50] = 1e3
    det, thr = ca_cfar(power, 1e-4)
    assert bool(det[0, 50]) and int(det.sum()) == 1
    assert float(thr[0, 80]) == pytest.approx(32 * (1e-4 ** (-1 / 32) - 1))  # 2 x 16 training cells
    assert float(thr[0, 5]) == pytest.approx(19 * (1e-4 ** (-1 / 19) - 1))  # 3 + 16 at the edge


def test_empirical_threshold_matches_the_exponential_quantile():
    gen = torch.Generator().manual_seed(4)
    noise = -torch.log(torch.rand(2_000_000, generator=gen, dtype=torch.float64))
    assert empirical_threshold(noise, 1e-4) == pytest.approx(threshold_factor(1e-4), rel=0.03)
    with pytest.raises(ValueError, match="too few"):
        empirical_threshold(noise[:100], 1e-4)


def test_albersheim_against_the_known_tone_detector():
    """For one pulse Albersheim's SNR (for Pd 0.9, Pfa 1e-4) agrees with the Marcum-Q one to
    ~0.3 dB (it was fitted to the non-fluctuating target with a linear detector)."""
    snr_db = albersheim_snr_db(0.9, 1e-4, 1)
    lo, hi = 0.0, 30.0
    for _ in range(60):  # bisection on the known-tone Pd
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if float(detection_probability_known_tone(10 ** (mid / 10), 1e-4)) < 0.9 else (lo, mid)
    assert snr_db == pytest.approx(lo, abs=0.3)
    assert albersheim_snr_db(0.9, 1e-4, 10) < snr_db - 5  # integration helps


def _wilson_closed_form(k: int, n: int, confidence: float) -> tuple[float, float]:
    z = math.sqrt(2) * float(special.erfinv(confidence))
    p = k / n
    den = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, centre - half), min(1.0, centre + half))


@pytest.mark.parametrize("n", [1, 7, 64, 300, 4000, 1_000_000])
@pytest.mark.parametrize("confidence", [0.9, 0.95, 0.99])
def test_wilson_interval_is_the_closed_form(n, confidence):
    for k in sorted({0, 1, n // 3, n // 2, n - 1, n}):
        got = wilson_interval(k, n, confidence)
        assert got == pytest.approx(_wilson_closed_form(k, n, confidence), rel=1e-12, abs=1e-15), (k, n)
    assert wilson_interval(float(n // 2), n, confidence) == wilson_interval(n // 2, n, confidence)


@pytest.mark.parametrize("n", [1, 2, 7, 64, 256, 4096, 1_000_000])
def test_wilson_interval_is_scipys_to_the_bit(n):
    from scipy.stats import binomtest

    for k in sorted({0, 1, n // 7, n // 3, n // 2, n - 1, n}):
        for confidence in (0.9, 0.95, 0.99, 0.999):
            ci = binomtest(k, n).proportion_ci(confidence_level=confidence, method="wilson")
            assert wilson_interval(k, n, confidence) == (float(ci.low), float(ci.high)), (k, n, confidence)


def test_a_run_does_not_import_scipy_stats():
    """Every run reports Wilson intervals; importing scipy.stats for them took 1-4 s per process."""
    code = ("import sys; from torchladar.compose import compose; from torchladar.simulator import Simulator; "
            "Simulator.from_config(compose(['sim.trials=2', 'sim.pulses=1', 'sim.fidelity=baseband', "
            "'system.pulse_length_s=4e-6', 'system.pri_s=10e-6', 'scene.gate_m=599990'])).run(progress=False); "
            "print('scipy.stats' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False", out.stderr


def test_wilson_interval_refuses_counts_that_are_not_counts():
    assert wilson_interval(0, 0) == (0.0, 1.0)
    for bad in (2.5, -1, 11):
        with pytest.raises(ValueError, match="successes"):
            wilson_interval(bad, 10)


def test_wilson_interval_properties():
    assert wilson_interval(0, 10)[0] == 0.0 and wilson_interval(10, 10)[1] == pytest.approx(1.0)
    lo, hi = wilson_interval(50, 100)
    assert lo < 0.5 < hi and hi - lo == pytest.approx(2 * 1.96 * 0.05, rel=0.05)
