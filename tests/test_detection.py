"""Detection: thresholds, CA-CFAR, Wilson intervals, and the analytic references."""

from __future__ import annotations

import math

import pytest
import scipy.stats as st
import torch

from torchladar.detection import (
    albersheim_snr_db, ca_cfar, detection_probability_known_tone, empirical_threshold, marcum_q1,
    threshold_factor, wilson_interval,
)


@pytest.mark.parametrize("a,b", [(0.0, 1.0), (1.0, 2.0), (4.0, 3.0), (6.3, 4.3), (10.0, 12.0)])
def test_marcum_q_matches_scipy_noncentral_chi2(a, b):
    assert float(marcum_q1(a, b)) == pytest.approx(st.ncx2.sf(b * b, 2, a * a) if a > 0 else st.chi2.sf(b * b, 2),
                                                   abs=1e-9)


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


def test_wilson_interval_properties():
    assert wilson_interval(0, 10)[0] == 0.0 and wilson_interval(10, 10)[1] == pytest.approx(1.0)
    lo, hi = wilson_interval(50, 100)
    assert lo < 0.5 < hi and hi - lo == pytest.approx(2 * 1.96 * 0.05, rel=0.05)
