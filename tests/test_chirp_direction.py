"""Down chirps and the up/down pair: range-Doppler coupling with both signs, its cancellation in
the mean of the two range estimates, and the Doppler estimate from their difference."""

from __future__ import annotations

import pytest
import torch

from torchladar import impairments as imp
from torchladar.config import ConfigError
from torchladar.constants import SPEED_OF_LIGHT_M_S as C
from torchladar.simulator import Simulator
from tools.targets_numbers import on_bin_range_m

QUIET = ["sim.thermal_noise=false", "sim.shot_noise=false", "sim.dtype=float64", "receiver.estimator=zoom"]
K_HZ_S = 260e6 / 4e-6  # the short system's chirp rate
BIN_M = C / (2 * 260e6)


def run(cfg, **kw):
    return Simulator.from_config(cfg, **kw).run()


@pytest.mark.parametrize("level", ["passband", "if", "baseband", "beat", "budget"])
@pytest.mark.parametrize("detector", ["iq", "envelope"])
def test_down_chirp_ranges_like_the_up_chirp(short_cfg, level, detector):
    r = on_bin_range_m(short_cfg(), 14.4)
    est = {}
    for d in ("up", "down"):
        cfg = short_cfg(*QUIET, f"sim.fidelity={level}", f"receiver.detector={detector}", f"system.chirp_direction={d}",
                        "sim.trials=1", "sim.pulses=1")
        out = run(cfg, range_m=r, input_power_w=1e-9)
        est[d] = float(out.range_estimates_m[0])
        assert out.results["chirp_direction"] == d
    assert est["up"] == pytest.approx(r, abs=BIN_M / 20)
    assert est["down"] == pytest.approx(r, abs=BIN_M / 20)


@pytest.mark.parametrize("level", ["passband", "baseband", "beat"])
def test_doppler_moves_up_and_down_beats_apart_and_up_down_cancels_it(short_cfg, level):
    """Closed form (iq): the up chirp's beat is |k|*dtau + f_D, the down chirp's |k|*dtau - f_D, a range
    offset of +-c*f_D/(2|k|); the mean of the pair has none, and half the difference gives f_D."""
    f_d = 1.7 / 4e-6  # 1.7 bins: an approaching target
    v = -f_d * 1319e-9 / 2
    r = on_bin_range_m(short_cfg(), 15.0)
    offset = C * f_d / (2 * K_HZ_S)
    base = [*QUIET, f"sim.fidelity={level}", "receiver.detector=iq", "sim.trials=1", "sim.pulses=2",
            f"impairments.target_velocity_m_s={v}"]
    for d, sign in (("up", 1.0), ("down", -1.0)):
        out = run(short_cfg(*base, f"system.chirp_direction={d}"), range_m=r, input_power_w=1e-9)
        assert float(out.range_estimates_m[0]) - r == pytest.approx(sign * offset, abs=BIN_M / 20), d
    pair = run(short_cfg(*base, "system.chirp_direction=up_down"), range_m=r, input_power_w=1e-9).results
    assert abs(pair["range_bias_m"]) < BIN_M / 20
    assert pair["range_bias_up_m"] == pytest.approx(offset, abs=BIN_M / 20)
    assert pair["range_bias_down_m"] == pytest.approx(-offset, abs=BIN_M / 20)
    assert pair["doppler_true_hz"] == pytest.approx(imp.doppler_shift_hz(v, 1319e-9))
    assert pair["doppler_estimate_hz"] == pytest.approx(f_d, rel=0.03)
    assert pair["range_rate_estimate_m_s"] == pytest.approx(v, rel=0.03)


def test_up_down_with_noise_is_unbiased_and_halves_are_independent(short_cfg):
    v = -0.1
    cfg = short_cfg("sim.fidelity=baseband", "receiver.detector=iq", "system.chirp_direction=up_down", "sim.trials=40",
                    "sim.pulses=4", "receiver.estimator=zoom", f"impairments.target_velocity_m_s={v}")
    out = run(cfg, input_power_w=1e-10)
    r = out.results
    assert out.spectrum_down is not None and out.spectrum_down.shape == out.spectrum.shape
    assert not torch.allclose(out.spectrum.abs(), out.spectrum_down.abs())  # different noise in each half
    assert abs(r["range_bias_m"]) < 4 * r["range_std_m"] / 40**0.5 + BIN_M / 50
    f_d = imp.doppler_shift_hz(v, 1319e-9)
    assert abs(r["doppler_estimate_hz"] - f_d) < 3 * r["doppler_rmse_hz"] / 40**0.5 + 0.02 / 4e-6
    assert r["output_snr_db"] > 15 and r["output_snr_db_down"] > 15


def test_envelope_up_down_reports_no_doppler(short_cfg):
    cfg = short_cfg(*QUIET, "sim.fidelity=beat", "receiver.detector=envelope", "system.chirp_direction=up_down",
                    "sim.trials=1", "sim.pulses=2", "impairments.target_velocity_m_s=-0.2")
    r = run(cfg, input_power_w=1e-9).results
    assert r["doppler_estimate_hz"] is None and r["doppler_true_hz"] != 0.0
    assert abs(r["range_bias_m"]) < BIN_M / 10
    assert r["stages"][0]["stage"] == "chirp_directions" and r["stages"][0]["shape"] == [1, 1]


def test_up_down_bad_inputs(short_cfg):
    with pytest.raises(ConfigError, match="at least 2"):
        Simulator.from_config(short_cfg("system.chirp_direction=up_down", "sim.pulses=1"), input_power_w=1e-9)
    with pytest.raises(ConfigError, match="needs a simulated level"):
        Simulator.from_config(short_cfg("system.chirp_direction=up_down", "sim.pulses=2", "sim.fidelity=budget"),
                              input_power_w=1e-9)
    with pytest.raises(ConfigError, match="chirp_direction"):
        Simulator.from_config(short_cfg("system.chirp_direction=sideways"), input_power_w=1e-9)
    auto = Simulator.from_config(short_cfg("system.chirp_direction=up_down", "sim.pulses=2", "sim.fidelity=auto",
                                           "receiver.detector=iq"), input_power_w=1e-7)
    assert auto.fidelity != "budget"


def test_noncoherent_detection_uses_its_own_threshold(short_cfg):
    """The simulator's Pd after non-coherent integration: with no signal, the fraction of trials
    whose true bin crosses the Gamma(N, 1/N) threshold is near Pfa (the coherent -ln(Pfa) would
    give almost none)."""
    cfg = short_cfg("sim.fidelity=beat", "receiver.detector=iq", "receiver.integration=noncoherent",
                    "receiver.estimator=parabolic", "sim.trials=4000", "sim.pulses=8", "receiver.detection_pfa=0.1")
    sim = Simulator.from_config(cfg, input_power_w=1e-30)
    pd = sim.run().results["detection_probability"]
    # detect() also asks the peak to be within a bin of the true bin: 3 of ~42 bins, and the peak
    # of pure noise is above the threshold almost always, so Pd ~ 3/42 here; far from 0
    assert 0.03 < pd < 0.2
