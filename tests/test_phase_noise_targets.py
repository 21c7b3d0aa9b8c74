"""Laser phase noise with several targets (impairments.laser_linewidth_hz > 0 and scene.targets): one laser,
so every target's IF term carries exp(j*dphi_k(t)), dphi_k(t) = phi(t - tau_k) - phi(t), with the same
Wiener process phi drawn at the union of the LO times and every target's transmit times
(torchladar.impairments.laser_phase_differences). One target is the run it was; targets at one range see
one rotation; targets apart decorrelate as exp(-pi*linewidth*|tau_j - tau_k|); the levels agree."""

from __future__ import annotations

import math

import pytest
import torch

from torchladar import impairments as imp
from torchladar.config import ConfigError, targets_override
from torchladar.simulator import Simulator
from tools.targets_numbers import on_bin_range_m
from tools.targets_numbers import coherence, phase_lines

QUIET = ["sim.thermal_noise=false", "sim.shot_noise=false", "sim.dtype=float64"]
IQ = ["receiver.detector=iq"]


def spectrum(cfg):
    return Simulator.from_config(cfg).run(progress=False).spectrum


# ------------------------------------------------------------------------------- one target as it was


def test_one_targets_draws_are_the_one_target_function_bitwise():
    """laser_phase_differences of one delay is laser_phase_difference's draw (the same 2*P*(grid + 1)
    normals of the same stream, the same sorted walk), per trial or one delay (one target's rotations are
    ImpairmentModel.target_phase_rotations of a (rows, 1) range table)."""
    one = imp.laser_phase_difference(range(3, 7), 3, 16, 4e-6, 1e-6, 10e-6, 5e3, seed=4)
    many = imp.laser_phase_differences(range(3, 7), 3, 16, 4e-6, [1e-6], 10e-6, 5e3, seed=4)
    assert many.shape == (4, 1, 3, 17) and torch.equal(many[:, 0], one)
    tau = torch.tensor([1e-6, 2e-6, 5e-5, 4e-3], dtype=torch.float64)
    per_trial = imp.laser_phase_difference(range(4), 2, 8, 4e-6, tau, 10e-6, 5e3, seed=1)
    assert torch.equal(imp.laser_phase_differences(range(4), 2, 8, 4e-6, tau.reshape(-1, 1), 10e-6, 5e3, seed=1)[:, 0],
                       per_trial)


@pytest.mark.parametrize("level,detector", [("passband", "iq"), ("if", "iq"), ("baseband", "iq"), ("beat", "iq"),
                                            ("baseband", "envelope"), ("beat", "envelope")])
def test_one_target_listed_is_the_plain_scene_bitwise(short_cfg, level, detector):
    """A scene.targets list of one target with laser phase noise (receiver noise on) is bitwise the same
    target given by the plain scene keys: both take the one path that rotates each target's IF term apart."""
    base = [f"receiver.detector={detector}", f"sim.fidelity={level}", "sim.trials=3", "sim.pulses=3",
            "sim.dtype=float64", "impairments.laser_linewidth_hz=2e4"]
    r = on_bin_range_m(short_cfg(*base), 17.3)
    listed = spectrum(short_cfg(*base, targets_override(dict(range_m=r, input_power_dbm=-95.0, phase_rad=0.7))))
    plain = spectrum(short_cfg(*base, f"scene.range_m={r!r}", "scene.input_power_dbm=-95.0", "scene.phase_rad=0.7"))
    assert torch.equal(listed, plain)


# --------------------------------------------------------------------------- the targets' joint draw


def test_targets_at_one_range_share_their_phase_and_apart_decorrelate():
    """dphi_j - dphi_k = phi(t - tau_j) - phi(t - tau_k) is normal of variance 2*pi*dnu*|tau_j - tau_k| (phi a
    Wiener process), so E[exp(j*(dphi_j - dphi_k))] = exp(-pi*dnu*|tau_j - tau_k|) at every t, and each target's
    own dphi_k keeps the variance 2*pi*dnu*tau_k of one target (here tau_k < T). 4000 trials, against the
    closed form within 4 standard errors; targets at the same range: the same dphi exactly."""
    dnu, trials = 2e6, 4000
    tau = torch.tensor([1.0e-6, 1.0e-6, 1.0e-6 + 50e-9, 1.0e-6 + 400e-9], dtype=torch.float64)
    d = imp.laser_phase_differences(range(trials), 2, 16, 4e-6, tau, 10e-6, dnu, seed=5)  # (trials, 4, 2, 17)
    assert torch.equal(d[:, 0], d[:, 1])
    for k in (2, 3):
        dt = float(tau[k] - tau[0])
        diff = d[:, k] - d[:, 0]
        assert float(diff[:, 0, 8].var()) == pytest.approx(2 * math.pi * dnu * dt, rel=0.08)
        per_trial = torch.cos(diff).mean((-1, -2))  # the real part; the imaginary part's mean is 0
        se = float(per_trial.std()) / math.sqrt(trials)
        assert abs(float(per_trial.mean()) - math.exp(-math.pi * dnu * dt)) < 4 * se, k
        assert abs(float(torch.sin(diff).mean((-1, -2)).mean())) < 4 * float(torch.sin(diff).mean((-1, -2)).std()) / math.sqrt(trials)
    for k in range(4):
        assert float(d[:, k, 0, 4].var()) == pytest.approx(2 * math.pi * dnu * float(tau[k]), rel=0.08)


def test_a_runs_targets_draw_one_laser():
    """The draws a run uses (its ImpairmentModel.phase_grids of the scene's ranges): two targets 20 window
    bins apart (11.5 m, |tau_2 - tau_1| = 77 ns) at 2 MHz decorrelate as exp(-pi*dnu*|dtau|) within 4 standard
    errors over 2000 trials (the numbers: python -m tools.targets_numbers --phase-noise)."""
    measured, se, closed = coherence(2000)
    assert 0.5 < closed < 0.7 and abs(measured - closed) < 4 * se


def test_each_target_is_rotated_by_its_own_delays_phase(short_cfg):
    """The beat level (I/Q, noise-free, 2 pulses) of three targets at three ranges: its window spectrum is
    sum_k DFT(x_k(t)*exp(j*dphi_k(t))), x_k target k's dechirped tone and dphi_k the run's draw for target k's
    delay (ImpairmentModel.phase_grids, interpolated to the tone's times), computed here by hand."""
    from torchladar.impairments import interpolate_phase

    base = [*IQ, *QUIET, "sim.fidelity=beat", "sim.trials=3", "sim.pulses=2", "impairments.laser_linewidth_hz=3e5"]
    c = short_cfg(*base)
    items = [dict(range_m=on_bin_range_m(c, b), input_power_dbm=p, phase_rad=ph)
             for b, p, ph in ((12.0, -80.0, 0.0), (20.0, -83.0, 1.0), (33.0, -81.0, 2.5))]
    sim = Simulator.from_config(short_cfg(*base, targets_override(*items)))
    got = sim.run(progress=False).spectrum
    su, level = sim.setup, sim.level
    t = torch.arange(level.dft_length, dtype=torch.float64) / level.tone_rate_hz
    grid = su.impairments.phase_grids(range(3), 2, su.scene.ranges_m, total_pulses=2)  # (trials, 3, 2, grid + 1)
    b = su.window_bins
    want = 0.0
    for k, target in enumerate(su.scene.each_target()):
        x = level.target_tone(target, t)  # (1, n)
        rot = torch.exp(1j * interpolate_phase(grid[:, k], su.system.pulse_length_s, t))  # (trials, pulses, n)
        want = want + (torch.fft.fft(x.unsqueeze(1) * rot)[..., b.start:b.stop] / level.dft_length * level.lpf2).mean(1)
    assert float((got - want).abs().max() / want.abs().max()) < 1e-12


@pytest.mark.parametrize("level,bound", [("beat", 1e-9), ("baseband", 1e-6)])
def test_two_targets_at_one_range_are_one_target_of_their_summed_field(short_cfg, level, bound):
    """Two targets at the same range see the same exp(j*dphi): their window spectrum, noise-free with phase
    noise over 3 pulses, is that of one target with their summed field (the other at the same range with
    no power, so that the draws are the same), to rounding."""
    base = [*IQ, *QUIET, f"sim.fidelity={level}", "sim.trials=3", "sim.pulses=3", "impairments.laser_linewidth_hz=1e5"]
    r = on_bin_range_m(short_cfg(*base), 17.3)
    p1, p2, t1, t2 = 1e-11, 4e-12, 0.3, 1.9
    field = math.sqrt(p1) * complex(math.cos(t1), math.sin(t1)) + math.sqrt(p2) * complex(math.cos(t2), math.sin(t2))
    dbm = lambda p: 10 * math.log10(p / 1e-3)  # noqa: E731
    pair = spectrum(short_cfg(*base, targets_override(dict(range_m=r, input_power_dbm=dbm(p1), phase_rad=t1),
                                             dict(range_m=r, input_power_dbm=dbm(p2), phase_rad=t2))))
    summed = spectrum(short_cfg(*base, targets_override(
        dict(range_m=r, input_power_dbm=dbm(abs(field) ** 2), phase_rad=math.atan2(field.imag, field.real)),
        dict(range_m=r, input_power_dbm=-300.0))))
    assert float((pair - summed).abs().max() / summed.abs().max()) < bound


# ---------------------------------------------------------------------------------- the levels agree


@pytest.mark.parametrize("detector,level,bound", [("iq", "if", 1e-3), ("iq", "baseband", 5e-3), ("iq", "beat", 3e-3),
                                                   ("envelope", "if", 1e-3), ("envelope", "baseband", 5e-3)])
def test_two_targets_with_phase_noise_at_every_level_match_passband(short_cfg, detector, level, bound):
    """Same draws in every level: two targets with phase noise (2e4 Hz), noise-free, 3 pulses, each level's
    window spectrum against passband's, to the bounds of one target with impairments (tests/test_impairments.py).
    The envelope receiver too: with several targets the phase noise no longer cancels in the envelope (the
    rectifier mixes the targets, whose phases differ by dphi_j - dphi_k)."""
    base = [f"receiver.detector={detector}", *QUIET, "sim.trials=2", "sim.pulses=3", "impairments.laser_linewidth_hz=2e4"]
    c = short_cfg(*base)
    items = [dict(range_m=on_bin_range_m(c, 12.3), input_power_dbm=-80.0),
             dict(range_m=on_bin_range_m(c, 19.7), input_power_dbm=-86.0, phase_rad=1.0, velocity_m_s=0.01)]
    pb = spectrum(short_cfg(*base, targets_override(*items), "sim.fidelity=passband"))
    other = spectrum(short_cfg(*base, targets_override(*items), f"sim.fidelity={level}"))
    assert float((other - pb).abs().max() / pb.abs().max()) < bound


def test_two_targets_with_phase_noise_if_and_beat_agree_in_distribution():
    """Two targets 20 bins apart, 1e5 Hz (each line broadened to about 0.8 of a bin), 2 pulses, noise-free,
    300 trials: the if level (sim.seed=1) and the beat level (sim.seed=2, other draws) give each target the same
    mean line power within 4 standard errors, and each target the same as that target alone (beat, the
    one-target draws); coherent integration loses power against the clean lines (the numbers: python -m
    tools.targets_numbers --phase-noise)."""
    lines = phase_lines(300)
    for k in range(2):
        for x, y in ((lines["if"][:, k], lines["beat"][:, k]), (lines["beat"][:, k], lines["alone"][:, k])):
            se = math.hypot(float(x.std()), float(y.std())) / math.sqrt(300)
            assert abs(float(x.mean() - y.mean())) < 4 * se, k
        assert float(lines["beat"][:, k].mean()) < 0.9 * float(lines["clean"][k])


@pytest.mark.parametrize("level,memory_gb", [("if", 0.05), ("beat", 0.008)])
def test_chunks_of_trials_and_pulses_draw_the_run_s_phases(short_cfg, level, memory_gb):
    """Two targets under phase noise, receiver noise on, 4 pulses: trials run one at a time, the run's pulses
    run in chunks, and a memory limit that splits the trials give the one-chunk run's spectra (the phases are
    drawn per trial over the run's pulses and sliced)."""
    base = [*IQ, f"sim.fidelity={level}", "sim.trials=4", "sim.pulses=4", "impairments.laser_linewidth_hz=5e4",
            "receiver.integration=noncoherent", "receiver.estimator=parabolic"]
    c = short_cfg(*base)
    two = targets_override(dict(range_m=on_bin_range_m(c, 12.3), input_power_dbm=-90.0),
                  dict(range_m=on_bin_range_m(c, 25.0), input_power_dbm=-93.0, phase_rad=1.0))
    one = Simulator.from_config(short_cfg(*base, two))
    batched = one.run(progress=False).spectrum
    looped = torch.cat([one.run_chunk(range(i, i + 1))[0] for i in range(4)])
    torch.testing.assert_close(looped, batched, rtol=1e-6, atol=1e-6 * float(batched.abs().max()))
    halves = [one.run_chunk(range(4), pulses=span)[0].abs() for span in (range(0, 2), range(2, 4))]
    both = ((halves[0] ** 2 + halves[1] ** 2) / 2).sqrt()  # non-coherent integration keeps sqrt(mean_p |Y_p|**2)
    torch.testing.assert_close(both, batched.abs(), rtol=1e-6, atol=1e-6 * float(batched.abs().max()))
    chunked = Simulator.from_config(short_cfg(*base, two, f"sim.max_memory_gb={memory_gb}"))
    assert chunked.chunk_trials() < 4
    torch.testing.assert_close(chunked.run(progress=False).spectrum, batched, rtol=1e-6,
                               atol=1e-6 * float(batched.abs().max()))


def test_in_the_envelope_two_targets_phase_noise_does_not_cancel(short_cfg):
    """One target's phase noise cancels in the envelope (|x*exp(j*dphi)| = |x|, up to the filters on a broad
    line); two targets' do not: the rectifier mixes them, and their mixing product carries dphi_1 - dphi_2
    (baseband, envelope, noise-free, one pulse, 4 trials, 2 MHz against 1e-3 Hz on the same draws' path)."""
    base = ["receiver.detector=envelope", *QUIET, "sim.fidelity=baseband", "sim.trials=4", "sim.pulses=1"]
    c = short_cfg(*base)
    items = [dict(range_m=on_bin_range_m(c, 12.3), input_power_dbm=-80.0),
             dict(range_m=on_bin_range_m(c, 19.7), input_power_dbm=-80.0, phase_rad=1.0)]
    change = []
    for scene in (items[:1], items):
        y = {lw: spectrum(short_cfg(*base, targets_override(*scene), f"impairments.laser_linewidth_hz={lw}")) for lw in ("1e-3", "2e6")}
        change.append(float((y["2e6"] - y["1e-3"]).abs().max() / y["1e-3"].abs().max()))
    assert change[1] > 2 * change[0]


def test_the_envelope_beat_still_refuses_several_targets(short_cfg):
    """The envelope detector mixes the targets (the rectifier), which the linearised beat level does not
    model, with or without phase noise."""
    base = ["receiver.detector=envelope", "sim.fidelity=beat", "impairments.laser_linewidth_hz=5e3"]
    c = short_cfg(*base)
    two = targets_override(dict(range_m=on_bin_range_m(c, 12.3), input_power_dbm=-80.0),
                  dict(range_m=on_bin_range_m(c, 19.7), input_power_dbm=-86.0))
    with pytest.raises(ConfigError, match="scene.targets"):
        Simulator.from_config(short_cfg(*base, two))
