"""The speed benchmark's arithmetic (``benchmarks/rician.py``): what it reports is what it measured."""

from __future__ import annotations

import doctest

import pytest

import benchmarks.rician as rician
from benchmarks.rician import TARGET_SPEEDUP, ensemble_for_speedup, speed_lines


def timing(pulses, numpy_s, cold_s, warm_s, scene="s", table="grid"):
    """A row of :func:`benchmarks.rician.time_case`, from whole-run times [s]."""
    row = {"table": table, "scene": scene, "trials": pulses, "pulses": 1, "ensemble_pulses": pulses,
           "numpy_per_pulse_s": numpy_s, "mean": "the level's model"}
    for start, seconds in (("cold", cold_s), ("warm", warm_s)):
        row.update({f"{start}_seconds": seconds, f"{start}_per_pulse_s": seconds / pulses,
                    f"{start}_speedup": numpy_s * pulses / seconds})
    return row


def test_the_benchmarks_docstring_examples():
    assert doctest.testmod(rician).failed == 0


@pytest.mark.parametrize("fixed_s, per_pulse_s", [(0.04, 2e-5), (0.2, 8e-5), (0.05, 0.0)])
def test_the_ensemble_for_the_target_is_the_first_that_reaches_it(fixed_s, per_pulse_s):
    numpy_s = 0.17
    cost = lambda n: fixed_s + per_pulse_s * n  # noqa: E731
    small, large = (timing(n, numpy_s, cost(n), cost(n) / 2) for n in (256, 4096))
    fit = ensemble_for_speedup(small, large)
    assert fit["cold_fixed_s"] == pytest.approx(fixed_s, rel=1e-9)
    assert fit["cold_per_pulse_s"] == pytest.approx(per_pulse_s, abs=1e-15)
    n = fit["cold_pulses_for_target"]
    assert n * numpy_s / cost(n) >= TARGET_SPEEDUP > (n - 1) * numpy_s / cost(n - 1)


def test_no_ensemble_reaches_the_target_when_each_pulse_costs_too_much():
    small, large = (timing(n, 0.1, 0.05 + 2e-4 * n, 0.01 + 2e-4 * n) for n in (256, 4096))
    fit = ensemble_for_speedup(small, large)
    assert fit["cold_pulses_for_target"] is None and fit["warm_pulses_for_target"] is None
    text = "\n".join(speed_lines([small, {**large, "table": "grid_large"}]))
    assert "cold no ensemble in 1 of them, warm no ensemble in 1 of them." in text and "| never |" in text


def test_the_machines_noise_cannot_make_the_cost_per_pulse_negative():
    small, large = timing(256, 0.17, 0.05, 0.02), timing(4096, 0.17, 0.048, 0.019)
    fit = ensemble_for_speedup(small, large)
    assert fit["cold_per_pulse_s"] == 0.0 and fit["cold_fixed_s"] == 0.05
    assert fit["cold_pulses_for_target"] == 295  # 1000 * 0.05 / 0.17, rounded up
