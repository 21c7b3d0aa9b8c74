"""Each target of scene.targets with its own velocity and target model (scene.targets[k].velocity_m_s,
.model; torchladar.impairments.ImpairmentModel.target_factors): its own Doppler within the pulse and from
pulse to pulse, its own factor g_k from its own random streams, the one-target scene as it was, and the
refusals by name."""

from __future__ import annotations

import math

import pytest
import torch

from torchladar.config import ConfigError, targets_override
from torchladar.impairments import ImpairmentModel, target_streams
from torchladar.simulator import Simulator
from tools.targets_numbers import on_bin_range_m
from tools.doppler_numbers import SHIFT_PLATFORM_M_S, beat_peaks, beat_shifts, doppler_map

QUIET = ["sim.thermal_noise=false", "sim.shot_noise=false", "sim.dtype=float64"]


def spectrum(cfg):
    return Simulator.from_config(cfg).run(progress=False).spectrum


# ------------------------------------------------------------------------------- one target as it was


@pytest.mark.parametrize("level", ["passband", "if", "baseband", "beat"])
@pytest.mark.parametrize("model", ["speckle", "mixture", "none"])
def test_one_targets_own_keys_are_the_impairments_keys_bitwise(short_cfg, level, model):
    """A scene.targets list of one target with velocity v and model m runs bitwise as the same target
    with impairments.target_velocity_m_s = v and impairments.target = m: target 0 draws from the
    one-target streams (STREAM_SPECKLE, STREAM_GLINT_PHASE), and its Doppler is the same float."""
    base = ["receiver.detector=iq", f"sim.fidelity={level}", "sim.trials=3", "sim.pulses=4", "sim.dtype=float64",
            "impairments.speckle_correlation=0.5", "impairments.rician_k=2.0"]
    r = on_bin_range_m(short_cfg(*base), 17.3)
    own = spectrum(short_cfg(*base, targets_override(dict(range_m=r, input_power_dbm=-95.0, velocity_m_s=0.004, model=model))))
    common = spectrum(short_cfg(*base, targets_override(dict(range_m=r, input_power_dbm=-95.0)),
                                "impairments.target_velocity_m_s=0.004", f"impairments.target={model}"))
    assert torch.equal(own, common)


def test_target_zero_uses_the_one_target_streams_and_the_others_their_own():
    streams = [target_streams(k) for k in range(4)]
    assert streams[0] == (2, 3)
    flat = [s for pair in streams for s in pair]
    assert len(set(flat)) == len(flat) and min(flat[2:]) > 6  # above the noise, z tap, phase noise, pilot streams


# --------------------------------------------------------------------------- two targets' own Doppler

@pytest.mark.parametrize("fidelity", ["beat", "baseband"])
def test_two_targets_in_one_range_cell_are_told_apart_by_their_doppler(tmp_path, fidelity):
    """Two targets at the same range, receding at 1.2 mm/s and approaching at 1.7 mm/s (f_D = -1.82 and
    +2.58 kHz, inside the +-1/(2*PRI) = 5 kHz of the map; 5.8 and 8.2 Doppler cells of 1/(N*PRI) = 312.5 Hz
    from 0): the range-Doppler map's CFAR finds each in every trial, matched to its own target, its
    strongest detection within half a Doppler cell of its own -2*Rdot/lambda (the scene and the measured
    distances, 21 Hz at beat and 33 Hz at baseband: python -m tools.doppler_numbers)."""
    m = doppler_map(fidelity, tmp_path / "d.parquet")
    assert m["results"]["cfar_detection_probability_per_target"] == [1.0, 1.0]
    assert m["cell_hz"] == pytest.approx(1.0 / (32 * 100e-6))  # thesis_simulation's PRI: 100 us
    for k, errors in enumerate(m["errors_hz"]):
        assert len(errors) == m["trials"] == 8
        assert errors.abs().max() < 0.5 * m["cell_hz"], (k, errors.tolist())


def test_each_targets_beat_moves_by_its_own_doppler_within_the_pulse():
    """Noise-free, one pulse, I/Q: the dechirped beat (the ``mult`` tap) of two targets 20 bins apart,
    moving at +0.1 and -0.06 m/s, against the same targets at rest: each target's spectral peak (Hann
    window, zero-padded 64x, a parabola through the peak's samples) moves by its own f_D,k = -2*v_k/lambda
    (-151.6 and +91.0 kHz), to 1e-3 of a bin (1/T = 250 kHz; 3.6e-5 measured, 9 Hz: python -m
    tools.doppler_numbers). The platform's velocity is common: at 0.02 m/s toward the targets both
    shift by -2*(v_k - v_p)/lambda."""
    rest = beat_peaks((0.0, 0.0))
    for platform in (0.0, SHIFT_PLATFORM_M_S):
        shift, expected, bin_hz = beat_shifts(platform, rest=rest)
        assert bin_hz == 250e3
        assert (shift - expected).abs().max() < 1e-3 * bin_hz, (platform, shift.tolist(), expected.tolist())


# ------------------------------------------------------------------------------ per-target target models


def test_each_targets_speckle_has_unit_power_and_is_independent(short_cfg):
    """Two speckle targets' factors over 4000 trials x 4 pulses: each |g_k|**2 has mean 1 and the two
    are uncorrelated (E[g_0*conj(g_1)] and the correlation of their powers within 4 Monte Carlo
    standard errors of 0); a glint target beside them keeps |g| = 1 in every trial and pulse."""
    items = [dict(range_m=600000.0 + 3 * i, input_power_dbm=-90.0, model=m)
             for i, m in enumerate(("speckle", "speckle", "glint"))]
    c = short_cfg("receiver.detector=iq", "sim.pulses=4", targets_override(*items))
    imp = ImpairmentModel.from_config(c)
    assert imp.per_target and imp.target_models == ("speckle", "speckle", "glint")
    trials = 4000
    (g0, p0), (g1, p1), (g2, p2) = imp.target_factors(range(trials), 4)
    n = g0.numel()
    for p in (p0, p1):
        assert abs(float(p.mean()) - 1.0) < 4 * float(p.std()) / math.sqrt(n)
    assert abs(complex((g0 * g1.conj()).mean())) < 4 / math.sqrt(n)
    corr = torch.corrcoef(torch.stack([p0.reshape(-1), p1.reshape(-1)]))[0, 1]
    assert abs(float(corr)) < 4 / math.sqrt(n)
    assert torch.allclose(g2.abs(), torch.ones_like(g2.abs()), atol=1e-12, rtol=0)
    assert float(g2[:, 1:].sub(g2[:, :1]).abs().max()) == 0.0  # a static glint: fixed over the pulses
    # the first target's factor is the one-target run's (its streams): chunks draw the same numbers
    again = imp.target_factors(range(10, 20), 4)[1][0]
    assert torch.equal(again, ImpairmentModel.from_config(c).target_factors(range(trials), 4)[1][0][10:20])


def test_a_glint_target_beside_a_speckle_target_keeps_a_constant_amplitude(short_cfg):
    """Noise-free, 400 trials of one pulse, a Blackman-Harris range window (its -92 dB sidelobes keep
    each target's leakage out of the other's bin; with rect, the 2 % spread of the glint's bin power is
    its random phase against the other target's leakage, whatever that target's model): the bin of a
    glint target 20 bins from a speckle target has a power spread (std over mean) below 1e-3 (2e-5
    measured), the speckle target's near 1 (exponential power: std/mean = 1, within 4 Monte Carlo errors)."""
    base = ["receiver.detector=iq", "sim.fidelity=baseband", "sim.trials=400", "sim.pulses=1", *QUIET,
            "receiver.window=blackman_harris"]
    c = short_cfg(*base)
    bins = (12.0, 32.0)
    items = [dict(range_m=on_bin_range_m(c, b), input_power_dbm=-85.0, model=m) for b, m in zip(bins, ("glint", "speckle"))]
    y = spectrum(short_cfg(*base, targets_override(*items)))
    first = Simulator.from_config(c).setup.window_bins.start
    power = y.abs().square()
    glint, speckle = (power[:, int(b) - first] for b in bins)
    assert float(glint.std() / glint.mean()) < 1e-3
    spread = float(speckle.std() / speckle.mean())
    assert abs(spread - 1.0) < 4 / math.sqrt(400)


def test_several_targets_results_do_not_depend_on_the_chunking(short_cfg):
    """Per-target speckle and Doppler, receiver noise on: the spectra of 5 trials run as one chunk,
    as single trials, and with a memory limit that splits them, are the same."""
    items = [dict(range_m=600000.0, input_power_dbm=-90.0, model="speckle", velocity_m_s=0.01),
             dict(range_m=600004.0, input_power_dbm=-92.0, model="mixture", velocity_m_s=-0.02)]
    base = ["receiver.detector=iq", "sim.fidelity=baseband", "sim.trials=5", "sim.pulses=3", targets_override(*items)]
    one = Simulator.from_config(short_cfg(*base))
    batched = one.run(progress=False).spectrum
    looped = torch.cat([one.run_chunk(range(i, i + 1))[0] for i in range(5)])
    torch.testing.assert_close(looped, batched, rtol=1e-6, atol=1e-6 * float(batched.abs().max()))
    chunked = Simulator.from_config(short_cfg(*base, "sim.max_memory_gb=0.004"))
    assert chunked.chunk_trials() < 5
    torch.testing.assert_close(chunked.run(progress=False).spectrum, batched, rtol=1e-6,
                               atol=1e-6 * float(batched.abs().max()))


@pytest.mark.parametrize("level,bound", [("if", 1e-3), ("baseband", 1e-3), ("beat", 2e-3)])
def test_two_moving_targets_at_every_iq_level_match_passband(short_cfg, level, bound):
    """Two targets with their own Doppler and glint, noise-free, 2 pulses: each level's window spectrum
    against passband's, to the bounds the targets at rest have (tests/test_targets.py)."""
    base = ["receiver.detector=iq", "sim.trials=2", "sim.pulses=2", *QUIET]
    c = short_cfg(*base)
    items = [dict(range_m=on_bin_range_m(c, 12.3), input_power_dbm=-80.0, velocity_m_s=0.02, model="glint"),
             dict(range_m=on_bin_range_m(c, 19.7), input_power_dbm=-86.0, velocity_m_s=-0.05, phase_rad=1.0)]
    pb = spectrum(short_cfg(*base, targets_override(*items), "sim.fidelity=passband"))
    other = spectrum(short_cfg(*base, targets_override(*items), f"sim.fidelity={level}"))
    assert float((other - pb).abs().max() / pb.abs().max()) < bound


# ------------------------------------------------------------------------------------------- refusals

TWO = [dict(range_m=600000.0, input_power_dbm=-90.0), dict(range_m=600003.0, input_power_dbm=-90.0)]


@pytest.mark.parametrize("overrides, match", [
    ([targets_override(*TWO), "impairments.target=speckle"], r"scene\.targets\[k\]\.model"),
    ([targets_override(*TWO), "impairments.target_velocity_m_s=0.01"], r"scene\.targets\[k\]\.velocity_m_s"),
    ([targets_override(*TWO), "impairments.platform_velocity_m_s=0.001", "sim.fidelity=rician", "receiver.detector=envelope"],
     r"sim\.fidelity = 'rician'.*impairments\.platform_velocity_m_s"),
    ([targets_override(dict(TWO[0], velocity_m_s=0.01)), "impairments.target_velocity_m_s=0.01"],
     r"scene\.targets\[0\]\.velocity_m_s and impairments\.target_velocity_m_s"),
    ([targets_override(dict(TWO[0], model="glint")), "impairments.target=speckle"], r"scene\.targets\[0\]\.model and"),
    ([targets_override(dict(TWO[0], velocity_m_s=0.01)), "sim.fidelity=budget"], r"sim\.fidelity = 'budget'"),
    ([targets_override(dict(TWO[0], velocity_m_s=0.01)), "sim.fidelity=rician", "receiver.detector=envelope"],
     r"scene\.targets\[0\]\.velocity_m_s"),
    ([targets_override(dict(TWO[0], velocity_m_s=0.01)), "sim.fidelity=beat", "receiver.detector=envelope"],
     r"scene\.targets\[0\]\.velocity_m_s .*'beat'"),
    ([targets_override(dict(TWO[0], model="speckle")), "system.receiver_modes=4", "system.mode_combining=incoherent",
      "receiver.estimator=parabolic"],
     r"scene\.targets\[0\]\.model"),
    ([targets_override(dict(TWO[0], velocity_m_s=float("nan")))], r"scene\.targets\[0\]\.velocity_m_s"),
    ([targets_override(dict(TWO[0], velocity_m_s=1e7))], r"scene\.targets\[0\]\.velocity_m_s"),
    ([targets_override(dict(TWO[0], model="rayleigh"))], r"scene\.targets\[0\]\.model"),
    ([targets_override(TWO[0], dict(TWO[1], velocity_m_s=1000.0)), "receiver.detector=iq"], r"scene\.targets\[1\]\.velocity_m_s"),
])
def test_what_the_per_target_keys_cannot_do_is_refused_by_name(cfg, overrides, match):
    with pytest.raises(ConfigError, match=match):
        Simulator.from_config(cfg("sim.trials=2", "sim.pulses=2", *overrides))


def test_auto_runs_a_level_that_models_each_targets_doppler(cfg):
    """The envelope receiver, one target with its own velocity: auto does not take beat, rician or the
    budget (they refuse the per-target keys); the I/Q receiver may take beat."""
    one = targets_override(dict(range_m=600000.0, input_power_dbm=-95.0, velocity_m_s=0.001))
    sim = Simulator.from_config(cfg("sim.fidelity=auto", "sim.trials=2", "sim.pulses=2", one))
    assert sim.fidelity in ("baseband", "if", "passband")
    two = targets_override(dict(range_m=600000.0, input_power_dbm=-95.0, velocity_m_s=0.001),
                  dict(range_m=600003.0, input_power_dbm=-95.0, velocity_m_s=-0.002))
    sim = Simulator.from_config(cfg("sim.fidelity=auto", "receiver.detector=iq", "sim.trials=2", "sim.pulses=2", two))
    assert sim.fidelity in ("beat", "baseband", "if", "passband") and sim.setup.impairments.per_target
