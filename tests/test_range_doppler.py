"""The range-Doppler map (torchladar.range_doppler) and experiment=range_doppler."""

from __future__ import annotations

import math

import pytest
import torch

from torchladar.range_doppler import (coherence_time_s, peak, range_doppler_map, unambiguous_velocity_m_s,
                                      velocity_m_s)


@pytest.mark.parametrize("doppler_hz", [0.0, 1250.0, -3750.0, 11250.0])
def test_a_tone_rotating_from_pulse_to_pulse_lands_in_its_doppler_cell(doppler_hz):
    """N = 16 pulses, PRI 100 us (cells of 625 Hz, +-5 kHz unambiguous): the peak sits at f_D
    folded into the map, and a steady target's peak is the coherent-integration power."""
    n, pri, k = 16, 100e-6, 7
    phase = torch.exp(2j * math.pi * doppler_hz * pri * torch.arange(n, dtype=torch.float64))
    per_pulse = torch.zeros(2, n, 12, dtype=torch.complex128)
    per_pulse[:, :, k] = 3.0 * phase
    rd, axis = range_doppler_map(per_pulse, pri)
    m, kk = peak(rd)
    folded = (doppler_hz + 5000.0) % 10000.0 - 5000.0
    assert torch.all(kk == k) and torch.allclose(axis[m], torch.tensor(folded, dtype=torch.float64))
    assert float(rd[0].max()) == pytest.approx(9.0)  # |mean_p Y_p|^2 of a tone on a Doppler cell
    assert axis[1] - axis[0] == pytest.approx(1 / (n * pri))


def test_the_conventions():
    assert velocity_m_s(-1516.3, 1.319e-6) == pytest.approx(1e-3, rel=1e-3)  # f_D = -2*Rdot/lambda
    assert unambiguous_velocity_m_s(100e-6, 1.319e-6) == pytest.approx(3.2975e-3)
    assert coherence_time_s(5e3) == pytest.approx(63.66e-6, rel=1e-3) and coherence_time_s(0.0) == math.inf


def test_the_experiment_reads_the_doppler_and_names_the_aliases(tmp_path):
    from torchladar.app import compose, run

    res = run(compose(["experiment=range_doppler", "experiment.velocities_m_s=[0.001,0.005]",
                       "experiment.trials_per_point=8", "sim.plots=false"]), tmp_path, echo=lambda *_: None)["experiment"]
    slow, fast = res["rows"]
    assert not slow["aliased"] and fast["aliased"]  # 5 mm/s is beyond lambda/(4*PRI) = 3.3 mm/s
    for row in (slow, fast):
        assert row["within_one_cell"] == 1.0
        assert abs(row["doppler_estimate_hz"] - row["doppler_folded_hz"]) <= row["doppler_resolution_hz"]
    assert slow["velocity_estimate_m_s"] == pytest.approx(0.001, abs=res["velocity_resolution_m_s"])
    assert (tmp_path / "range_doppler.csv").is_file()
