"""A multimode (large-core) receiver (docs/physics.md, section 9), against closed forms: the mixing
efficiency of one LO mode (1/M) and its shot noise, the M-look speckle statistics of the combined peak
power against Gamma(M), the simulated Pd against the closed form (the budget level's and scipy's
Gamma(M) at bin centre) within its binomial interval, a sampled level's combining, M = 1 bitwise the
single-mode receiver, and which levels run it (the others refuse it by name; auto knows)."""

from __future__ import annotations

import math

import pytest
import torch
from scipy import stats
from scipy.special import gammainccinv

from torchladar import budget as lb
from torchladar import impairments as imp
from torchladar.app import compose
from torchladar.config import ConfigError
from torchladar.constants import ELECTRON_CHARGE_C, SPEED_OF_LIGHT_M_S
from torchladar.levels.auto import uncovered_options
from torchladar.link_budget import LinkBudget
from torchladar.simulator import Simulator
from torchladar.units import dbm_to_watts

IQ = ["receiver=iq", "sim.plots=false", "sim.pulses=1"]
#: M modes combined in power (the estimator on |Y|)
INCOHERENT = ["system.mode_combining=incoherent", "receiver.estimator=parabolic"]
#: the default scene's gate moved so that its beat sits on bin 173's centre (no scalloping into the neighbours)
CENTRED = [f"scene.gate_m={600e3 - 173 * SPEED_OF_LIGHT_M_S / (2 * 260e6)!r}"]


def run(*overrides: str):
    return Simulator.from_config(compose(IQ + list(overrides))).run(progress=False)


def peak_powers(out, sim: Simulator) -> torch.Tensor:
    """Each trial's combined power ``mean_m |Y_m|^2`` in the true beat's bin."""
    _, _, kt = sim.truth()
    return out.spectrum.abs().double().gather(-1, kt.reshape(-1, 1)).squeeze(-1) ** 2


def test_one_lo_mixes_one_mode_of_m_and_sees_all_their_shot_noise():
    """``single_lo``: the mixing efficiency against the collected ``M*P_r`` is 1/M (the heterodyne
    signal is one mode's), the shot noise ``2*q*(resp*(P_lo + M*P_r) + I_dark)``; ``incoherent``: 1."""
    for m in (1, 2, 4, 8):
        assert imp.mode_mixing_efficiency(m, "single_lo") == pytest.approx(1.0 / m, rel=1e-15)
        assert imp.mode_mixing_efficiency(m, "incoherent") == 1.0
    one, four = (compose(IQ + ["scene.input_power_dbm=-60", f"system.receiver_modes={m}"]) for m in (1, 4))
    b1, b4 = (LinkBudget.from_config(c.system, c.scene, c.budget, 1, c.receiver) for c in (one, four))
    s, p_r = one.system, dbm_to_watts(-60)
    assert b4.coherent_signal_power_a2 == b1.coherent_signal_power_a2  # one mode's P_r mixes
    assert b4.mode_mixing_efficiency == 0.25 and b4.receiver_modes == 4
    shot = float(lb.shot_noise_power_a2(s.responsivity_a_w * (s.lo_power_w + 4 * p_r) + s.dark_current_a,
                                        s.receiver_bandwidth_hz, ELECTRON_CHARGE_C))
    assert b4.coherent_shot_noise_power_a2 == pytest.approx(shot, rel=1e-12)
    assert b4.coherent_shot_noise_power_a2 > b1.coherent_shot_noise_power_a2
    # direct detection (the comparison receiver without an LO) collects all M modes: (resp*M*P_r)**2
    assert b4.incoherent_signal_power_a2 == pytest.approx((s.responsivity_a_w * 4 * p_r) ** 2, rel=1e-12)
    assert b4.incoherent_signal_power_a2 == pytest.approx(16 * b1.incoherent_signal_power_a2, rel=1e-12)
    shot_dd = float(lb.shot_noise_power_a2(s.responsivity_a_w * 4 * p_r + s.dark_current_a,
                                           s.receiver_bandwidth_hz, ELECTRON_CHARGE_C))
    assert b4.incoherent_shot_noise_power_a2 == pytest.approx(shot_dd, rel=1e-12)
    # the simulation: the same heterodyne tone, the photodiode's shot noise of the collected power
    sims = [Simulator.from_config(compose(IQ + ["scene.input_power_dbm=-60", "sim.fidelity=beat",
                                                f"system.receiver_modes={m}"])) for m in (1, 4)]
    shot1, shot4 = (float(x.setup.noise_psd_terms()["signal_dark_shot"].reshape(-1)[0]) for x in sims)
    assert shot4 - shot1 == pytest.approx(2 * ELECTRON_CHARGE_C * s.responsivity_a_w * 3 * p_r, rel=1e-6)
    tones = [x.level.tone_bins(x.scene) for x in sims]
    assert torch.equal(tones[0], tones[1])


@pytest.mark.parametrize("modes", [1, 4])
def test_the_combined_peak_power_of_m_speckle_modes_is_gamma_m(modes):
    """A diffuse target at 60 dB CNR per bin (noise 1e-6 of the signal): the combined peak power over its
    mean is the mean of M independent exponentials, Gamma(M, 1/M): Kolmogorov-Smirnov, and its variance
    (the speckle SNR's inverse, 1/M) within four standard errors of the sample variance."""
    n = 2000
    sim = Simulator.from_config(compose(IQ + INCOHERENT + ["sim.fidelity=beat", f"sim.trials={n}",
                                                           f"system.receiver_modes={modes}", "impairments.target=speckle",
                                                           "scene.input_power_dbm=-50", "sim.exact_mean=false"]))
    p = peak_powers(sim.run(progress=False), sim)
    x = (p / p.mean()).numpy()
    assert stats.kstest(x, stats.gamma(a=modes, scale=1.0 / modes).cdf).pvalue > 1e-3
    var, mu4 = 1.0 / modes, 3.0 * (modes + 2) / modes**3  # Gamma(M, 1/M): variance and fourth central moment
    se = math.sqrt((mu4 - var**2) / n)
    assert abs(float(x.var(ddof=1)) - var) < 4 * se


@pytest.mark.parametrize("target", ["speckle", "glint", "mixture"])
def test_the_simulated_pd_of_four_modes_is_the_closed_form(target):
    """Pd of 4 modes combined in power, beat level (exact for I/Q), 4000 trials, against the budget
    level's closed form (the M looks' non-central chi-square, the speckle common to the neighbouring
    cells) within 3.3 binomial standard errors; the default scene's beat is 0.45 bin off centre."""
    n = 4000
    common = INCOHERENT + ["system.receiver_modes=4", f"impairments.target={target}", "scene.input_power_dbm=-90"]
    sim = run(*common, "sim.fidelity=beat", f"sim.trials={n}").results
    closed = run(*common, "sim.fidelity=budget").results
    p = closed["detection_probability"]
    assert 0.05 < p < 0.95
    assert abs(sim["detection_probability"] - p) < 3.3 * math.sqrt(p * (1 - p) / n)
    assert abs(sim["output_snr_db"] - closed["output_snr_db"]) < 2 * (sim["output_snr_db_ci95"][1]
                                                                       - sim["output_snr_db_ci95"][0])


@pytest.mark.parametrize("modes, power_dbm", [(2, -93), (8, -98)])
def test_speckle_pd_at_bin_centre_is_the_regularised_incomplete_gamma(modes, power_dbm):
    """At bin centre the M looks of a diffuse target give ``Pd = Q(M, M*eta/(1 + SNR))`` with
    ``eta = Q^-1(M, Pfa)/M`` (scipy.special.gammainccinv, scipy.stats.gamma), SNR the mean per mode:
    the simulated Pd (beat level, 3000 trials) within 3.3 binomial standard errors of it, and the
    budget level's closed form to 1e-3 (its midpoint quadrature over the modes' speckle)."""
    n, pfa = 3000, 1e-4
    common = INCOHERENT + CENTRED + [f"system.receiver_modes={modes}", "impairments.target=speckle",
                                     f"scene.input_power_dbm={power_dbm}"]
    closed = run(*common, "sim.fidelity=budget").results
    snr = closed["output_snr"]
    eta = gammainccinv(modes, pfa) / modes
    ref = float(stats.gamma(a=modes).sf(modes * eta / (1 + snr)))
    assert 0.05 < ref < 0.95
    assert closed["detection_probability"] == pytest.approx(ref, abs=1e-3)
    assert float(imp.pd_looks(0.0, snr, pfa, modes)) == pytest.approx(ref, rel=1e-9)
    sim = run(*common, "sim.fidelity=beat", f"sim.trials={n}").results
    assert abs(sim["detection_probability"] - ref) < 3.3 * math.sqrt(ref * (1 - ref) / n)


def test_a_glint_couples_into_one_mode_and_a_sampled_level_combines_the_modes():
    """A steady (glint-like) return fills mode 0 only: combining M modes in power divides its mean SNR
    by M (the other modes add noise). baseband (a level run per mode) against the budget level's
    closed form: the output SNR within its 95 % interval (plus 0.1 dB), 4 us chirp, 2 modes."""
    short = ["system.pulse_length_s=4e-6", "system.pri_s=1e-5", "scene.gate_m=0.001", "scene.range_m=15.13",
             "scene.input_power_dbm=-82"]
    one = run(*short, "sim.fidelity=budget").results
    two = run(*short, *INCOHERENT, "system.receiver_modes=2", "sim.fidelity=budget").results
    excess = lambda r: r["signal_power"] - r["noise_power"]  # noqa: E731 - the tone's power over the far bins'
    assert excess(two) == pytest.approx(excess(one) / 2, rel=1e-9)
    assert two["output_snr"] == pytest.approx(one["output_snr"] / 2, rel=0.01)
    sampled = run(*short, *INCOHERENT, "system.receiver_modes=2", "sim.fidelity=baseband", "sim.trials=256").results
    lo, hi = sampled["output_snr_db_ci95"]
    assert lo - 0.1 < two["output_snr_db"] < hi + 0.1


@pytest.mark.parametrize("fidelity", ["beat", "budget", "baseband"])
def test_one_mode_is_bitwise_the_single_mode_receiver(fidelity):
    """``system.receiver_modes = 1`` with either combining is the receiver without the keys, bitwise."""
    common = ["sim.trials=16", "impairments.target=speckle", "scene.input_power_dbm=-85"]
    if fidelity == "baseband":
        common = ["system.pulse_length_s=4e-6", "system.pri_s=1e-5", "scene.gate_m=0.001", "scene.range_m=15.13",
                  "sim.trials=8"]
    outs = [run(*common, f"sim.fidelity={fidelity}", *extra) for extra in
            ([], ["system.receiver_modes=1", "system.mode_combining=incoherent"], ["system.mode_combining=single_lo"])]
    keys = ("output_snr_db", "output_snr_db_ci95", "detection_probability", "range_rmse_m", "noise_psd_a2_hz",
            "detection_threshold")
    for other in outs[1:]:
        assert {k: other.results[k] for k in keys} == {k: outs[0].results[k] for k in keys}
        assert torch.equal(other.spectrum, outs[0].spectrum)


def test_which_levels_run_a_multimode_receiver_and_auto_knows():
    base = IQ + ["system.receiver_modes=3", "scene.input_power_dbm=-70"]
    for fidelity in ("passband", "if", "baseband", "rician"):
        with pytest.raises(ConfigError, match=r"system\.receiver_modes = 3 is invalid for sim\.fidelity"):
            Simulator.from_config(compose(base + [f"sim.fidelity={fidelity}", "receiver=envelope"]))
    with pytest.raises(ConfigError, match=r"system\.receiver_modes = 3 is invalid for sim\.fidelity = 'rician'"):
        Simulator.from_config(compose(base + INCOHERENT + ["sim.fidelity=rician", "receiver=envelope"]))
    with pytest.raises(ConfigError, match=r"system\.receiver_modes = 3 is invalid for sim\.fidelity = 'budget'"):
        Simulator.from_config(compose(base + INCOHERENT + ["sim.fidelity=budget", "receiver=envelope"]))
    with pytest.raises(ConfigError, match=r"sim\.fidelity = 'auto' is invalid: system\.receiver_modes = 3"):
        Simulator.from_config(compose(base + ["sim.fidelity=auto", "receiver=envelope"]))
    with pytest.raises(ConfigError, match=r"system\.mode_combining = 'incoherent' is invalid: .* parabolic"):
        Simulator.from_config(compose(base + ["system.mode_combining=incoherent"]))
    for bad in ("0", "65"):
        with pytest.raises(ConfigError, match=r"system\.receiver_modes"):
            Simulator.from_config(compose(IQ + [f"system.receiver_modes={bad}"]))
    with pytest.raises(ConfigError, match=r"system\.mode_combining = 'lantern' is invalid"):
        Simulator.from_config(compose(IQ + ["system.mode_combining=lantern"]))
    # the calibration is single-mode: the keys leave it uncovered, mode_combining only with M > 1
    assert "system.receiver_modes" in uncovered_options(compose(base))
    assert uncovered_options(compose(IQ + ["system.mode_combining=incoherent"])) == []
    assert Simulator.from_config(compose(base + ["sim.fidelity=auto"])).fidelity in ("budget", "beat")
    env = Simulator.from_config(compose(base + INCOHERENT + ["sim.fidelity=auto", "receiver=envelope"]))
    assert env.fidelity == "baseband"  # rician refuses it; the sampled chains run a level per mode


def test_the_speckle_cells_in_the_aperture_and_the_warning_beyond_them(caplog):
    """``N_s = A_ap*A_ill/(lambda*R)**2`` by hand for the 600 km scene; a link-budget run with more modes
    than ``max(1, N_s)`` warns (its M*P_r is more than the aperture holds), one with a power per mode does not."""
    cfg = compose(IQ)
    s, sc = cfg.system, cfg.scene
    b = LinkBudget.from_config(s, sc, cfg.budget, 1, cfg.receiver)
    by_hand = math.pi * s.aperture_diameter_m**2 / 4 * b.illuminated_area_m2 / (s.wavelength_m * sc.range_m) ** 2
    assert b.aperture_speckle_cells == pytest.approx(by_hand, rel=1e-12)
    assert b.modes_warning() is None  # one mode
    many = compose(IQ + ["system.receiver_modes=8", "sim.fidelity=budget"])
    b8 = LinkBudget.from_config(many.system, many.scene, many.budget, 1, many.receiver)
    assert "system.receiver_modes = 8 exceeds" in b8.modes_warning()
    assert f"{10 * math.log10(8 / max(1.0, by_hand)):.1f} dB more" in b8.modes_warning()
    with caplog.at_level("WARNING", logger="torchladar"):
        Simulator.from_config(many)
        assert any("speckle cells" in r.getMessage() for r in caplog.records)
        caplog.clear()
        Simulator.from_config(compose(IQ + ["system.receiver_modes=8", "sim.fidelity=budget", "scene.input_power_dbm=-90"]))
        assert not any("speckle cells" in r.getMessage() for r in caplog.records)
