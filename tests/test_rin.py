"""The LO's relative intensity noise and balanced detection (docs/physics.md, section 5), against
their closed forms: the PSD term, the CMRR's suppression, every level's noise, the direct-detection
term's rejection, the LO-power optimum, the link budget, auto's coverage and the configuration checks."""

from __future__ import annotations

import math

import pytest
import torch

from torchladar import budget as lb
from torchladar.app import compose
from torchladar.config import ConfigError
from torchladar.constants import ELECTRON_CHARGE_C
from torchladar.levels.auto import choose, uncovered_options, validity
from torchladar.levels.common import Setup, scene_cnr_db
from torchladar.link_budget import LinkBudget
from torchladar.photodetector import common_mode_gain, noise_psd_terms_a2_hz, photodiode_noise_psd_a2_hz
from torchladar.simulator import Simulator
from torchladar.units import dbm_to_watts
from torchladar.validation import validate

#: a 4 us chirp and a target 15 m past a gate at the transmitter: 42 range bins, fast at every level
SHORT = ["system.pulse_length_s=4e-6", "system.pri_s=1e-5", "scene.gate_m=0.001", "scene.range_m=15.13",
         "sim.plots=false"]
#: RIN 22x the LO's shot noise at 10 mW (resp 0.7 A/W): (0.7*0.01)^2*1e-15 against 2*q*0.7*0.01
RIN = ["system.lo_power_w=1e-2", "system.lo_rin_db_hz=-150"]
Q = ELECTRON_CHARGE_C


def make(*overrides: str):
    return compose(SHORT + list(overrides))


def setup_of(cfg) -> Setup:
    sim = Simulator.from_config(cfg)
    return Setup(sim.config, sim.scene, torch.device("cpu"), torch.float64)


# ------------------------------------------------------------------------------ the PSD terms


@pytest.mark.parametrize("rin_db_hz, lo_w, resp", [(-150.0, 1e-2, 0.7), (-165.0, 5e-4, 1.0), (-120.0, 1e-5, 0.9)])
def test_the_rin_term_is_resp_p_lo_squared_times_rin(rin_db_hz, lo_w, resp):
    terms = noise_psd_terms_a2_hz(resp, 2.4e-11, lo_w, torch.tensor(1e-12, dtype=torch.float64), 1e-9,
                                  lo_rin_db_hz=rin_db_hz)
    expected = (resp * lo_w) ** 2 * 10 ** (rin_db_hz / 10)
    assert float(terms["lo_rin"]) == pytest.approx(expected, rel=1e-14)
    total = photodiode_noise_psd_a2_hz(resp, 2.4e-11, lo_w, torch.tensor(1e-12, dtype=torch.float64), 1e-9,
                                       lo_rin_db_hz=rin_db_hz)
    assert float(total) == pytest.approx(float(sum(terms.values())), rel=1e-14)
    assert float(lb.lo_rin_noise_psd_a2_hz(resp, lo_w, rin_db_hz)) == pytest.approx(expected, rel=1e-14)


@pytest.mark.parametrize("cmrr_db", [0.0, 20.0, 25.0, 37.5])
def test_a_balanced_pair_suppresses_the_rin_by_exactly_its_cmrr(cmrr_db):
    args = (0.7, 2.4e-11, 1e-2, torch.tensor(1e-12, dtype=torch.float64), 1e-9)
    single = noise_psd_terms_a2_hz(*args, lo_rin_db_hz=-150.0)
    pair = noise_psd_terms_a2_hz(*args, lo_rin_db_hz=-150.0, cmrr_db=cmrr_db)
    assert float(pair["lo_rin"] / single["lo_rin"]) == pytest.approx(10 ** (-cmrr_db / 10), rel=1e-14)
    # the convention: the LO's and the return's shot noise and the thermal term are one diode's,
    # the dark-current shot noise is two diodes'
    for k in ("thermal", "lo_shot", "rf_amplifier"):
        assert torch.equal(pair[k], single[k])
    assert float(pair["signal_dark_shot"] - single["signal_dark_shot"]) == pytest.approx(2 * Q * 1e-9, rel=1e-12)
    assert common_mode_gain(cmrr_db) == pytest.approx(10 ** (-cmrr_db / 20), rel=1e-15)


def test_off_is_bitwise_the_noise_without_rin_and_the_term_is_zero():
    args = (0.7, 2.4e-11, 1e-3, torch.tensor([1e-12, 1e-9], dtype=torch.float64), 1e-9)
    assert torch.equal(photodiode_noise_psd_a2_hz(*args), photodiode_noise_psd_a2_hz(*args, lo_rin_db_hz=None))
    assert torch.equal(noise_psd_terms_a2_hz(*args)["lo_rin"], torch.zeros(2, dtype=torch.float64))
    su = setup_of(make())
    assert float(su.noise_psd_terms()["lo_rin"].sum()) == 0.0 and su.common_mode_gain == 1.0


def test_the_experiments_noise_free_runs_switch_the_rin_off_too():
    from torchladar.experiments._common import NOISE_FREE, derived

    assert not setup_of(make(*RIN, "sim.thermal_noise=false", "sim.shot_noise=false")).psd_zero  # RIN is its own
    assert setup_of(derived(make(*RIN, "receiver.balanced=true"), NOISE_FREE)).psd_zero


def test_the_setup_and_the_report_name_the_rin_term():
    from torchladar.report import limits_text

    su = setup_of(make(*RIN))
    terms = su.noise_psd_terms()
    assert float(terms["lo_rin"]) == pytest.approx((0.7 * 1e-2) ** 2 * 1e-15, rel=1e-14)
    assert float(su.noise_psd_a2_hz) == pytest.approx(float(sum(terms.values())), rel=1e-14)
    shares = {k: float(v) for k, v in terms.items()}
    text = limits_text({"detector": "iq", "pulses": 1, "noise_psd_terms_a2_hz": shares}, "above")
    assert text.startswith("LO intensity (RIN) noise (95 %")


# ---------------------------------------------------------------------- every level, simulated

#: the noise alone (a -200 dBm return): each level's far-bin noise scales as the PSD
NOISE_ONLY = ["scene.input_power_dbm=-200", "sim.trials=4", "sim.pulses=2", "sim.dtype=float64"]
LEVELS = [("iq", lvl) for lvl in ("passband", "if", "baseband", "beat", "budget")] + \
         [("envelope", lvl) for lvl in ("passband", "if", "baseband", "rician", "beat", "budget")]


@pytest.mark.parametrize("detector, level", LEVELS)
def test_every_level_takes_the_rin_as_white_noise_exactly(detector, level):
    """The same seed draws the same normals at every PSD, so each level's noise (linear receiver,
    or the envelope detector with noise alone: ``|c*n| = c*|n|``) scales exactly as the PSD: RIN on,
    and a balanced pair, change the noise by the closed form's ratio and nothing else."""
    base = [f"receiver.detector={detector}", f"sim.fidelity={level}", "system.lo_power_w=1e-2"] + NOISE_ONLY
    runs = {name: Simulator.from_config(make(*base, *extra)) for name, extra in (
        ("off", []), ("rin", ["system.lo_rin_db_hz=-150"]),
        ("balanced", ["system.lo_rin_db_hz=-150", "receiver.balanced=true", "receiver.cmrr_db=20"]))}
    psd = {k: float(Setup(s.config, s.scene, torch.device("cpu"), torch.float64).noise_psd_a2_hz) for k, s in runs.items()}
    noise = {k: s.run(progress=False).results["noise_power"] for k, s in runs.items()}
    assert psd["rin"] / psd["off"] == pytest.approx(1 + (0.007**2 * 1e-15) / (0.007 * 2 * Q + 0.7**2 * 2.4e-11**2 + 2 * Q * 1e-9),
                                                    rel=1e-9)
    for k in ("rin", "balanced"):
        assert noise[k] / noise["off"] == pytest.approx(psd[k] / psd["off"], rel=1e-6), k


@pytest.mark.parametrize("level", ["if", "baseband"])
def test_a_sampled_levels_noise_with_rin_is_the_closed_forms(level):
    """Far-bin noise power of a sampled level (64 trials of 25 far bins: 2.5 % standard error)
    against the budget level's expectation, RIN single-ended (21x the shot noise) and balanced."""
    base = ["receiver.detector=iq", "scene.input_power_dbm=-200", "sim.trials=64", "sim.pulses=1", *RIN]
    for extra in ([], ["receiver.balanced=true", "receiver.cmrr_db=25"]):
        sim = Simulator.from_config(make(*base, *extra, f"sim.fidelity={level}"))
        measured = sim.run(progress=False).results["noise_power"]
        closed = Simulator.from_config(make(*base, *extra, "sim.fidelity=budget")).run(progress=False).results
        far = 64 * (len(Setup(sim.config, sim.scene, torch.device("cpu"), torch.float64).window_bins) - 17)
        assert measured == pytest.approx(closed["noise_power"], rel=5 / math.sqrt(far)), extra


def test_balanced_detection_lowers_the_simulated_noise_by_the_predicted_amount():
    base = ["receiver.detector=iq", "sim.fidelity=baseband", "scene.input_power_dbm=-200", "sim.trials=8", *RIN]
    single = Simulator.from_config(make(*base)).run(progress=False).results
    pair = Simulator.from_config(make(*base, "receiver.balanced=true", "receiver.cmrr_db=25")).run(progress=False).results
    s0 = (0.7 * 2.4e-11) ** 2 + 2 * Q * (0.7 * (1e-2 + 1e-23) + 1e-9)
    rin = (0.7 * 1e-2) ** 2 * 1e-15
    predicted = (s0 + 2 * Q * 1e-9 + rin * 10**-2.5) / (s0 + rin)
    assert pair["noise_power"] / single["noise_power"] == pytest.approx(predicted, rel=1e-5)
    assert 10 * math.log10(predicted) == pytest.approx(-12.84, abs=0.01)  # RIN 19x the rest: nearly all of it gone


@pytest.mark.parametrize("level", ["passband", "if", "baseband"])
def test_a_balanced_pair_rejects_the_direct_detection_term_by_its_cmrr(level):
    """Noise-free, a strong return (P_in/P_LO = 1e-3): the window is ``A + g*D`` with ``A`` the
    heterodyne term's, ``D`` the direct-detection term's and ``g = 10**(-CMRR/20)`` (1 single-ended)."""
    base = ["receiver.detector=iq", f"sim.fidelity={level}", "scene.input_power_dbm=-30", "sim.trials=1",
            "sim.pulses=1", "sim.dtype=float64", "sim.thermal_noise=false", "sim.shot_noise=false"]
    y = {c: Simulator.from_config(make(*base, *([] if c is None else ["receiver.balanced=true", f"receiver.cmrr_db={c}"])))
         .run(progress=False).spectrum[0] for c in (None, 20.0, 40.0)}
    g2, g3 = 10 ** (-20 / 20), 10 ** (-40 / 20)
    d = y[None] - y[40.0]  # (1 - g3)*D
    assert float((d.abs() ** 2).sum() / (y[None].abs() ** 2).sum()) > 1e-8  # the term shows in the window
    torch.testing.assert_close(y[20.0] - y[40.0], d * (g2 - g3) / (1 - g3), rtol=0, atol=1e-9 * float(d.abs().max()))


# --------------------------------------------------------------------- the LO-power optimum


def _snr(lo_w, rin=None, cmrr=None, resp=1.0, p_r=1e-12, nep=2.4e-11):
    return lb.coherent_snr(resp, p_r, lo_w, nep, 800e6, 1e-9, lo_rin_db_hz=rin, cmrr_db=cmrr)


def test_the_lo_power_optimum_moves_down_with_rin_and_balanced_detection_restores_it():
    lo = torch.logspace(-6, 1, 70001, dtype=torch.float64)
    shot_limit = 2 * 1.0 * 1e-12 / (2 * Q * 800e6)
    no_rin = _snr(lo)
    assert bool(torch.all(no_rin[1:] >= no_rin[:-1])) and float(no_rin[-1]) == pytest.approx(shot_limit, rel=1e-3)
    optima = {}
    for rin in (-145.0, -155.0, -165.0):
        snr = _snr(lo, rin)
        p_opt = float(lb.optimum_lo_power_w(1.0, 2.4e-11, rin, 1e-9, 1e-12))
        assert float(lo[snr.argmax()]) == pytest.approx(p_opt, rel=1e-3)  # the grid's step is 2.3e-4
        a, b, r = (2.4e-11) ** 2 + 2 * Q * (1e-12 + 1e-9), 2 * Q, 10 ** (rin / 10)
        assert float(snr.max()) == pytest.approx(shot_limit / (1 + 2 * math.sqrt(a * r) / b), rel=1e-6)
        assert float(lb.coherent_snr(1.0, 1e-12, p_opt, 2.4e-11, 800e6, 1e-9, lo_rin_db_hz=rin)) == \
            pytest.approx(float(snr.max()), rel=1e-6)
        optima[rin] = p_opt
    assert optima[-145.0] < optima[-155.0] < optima[-165.0]  # more RIN, a lower optimum
    assert optima[-155.0] == pytest.approx(2.4e-11 / math.sqrt(10**-15.5), rel=1e-2)  # ~NEP/sqrt(RIN): 1.35 mW
    # balanced with 25 dB: the optimum 10^(25/20) higher (the dark currents aside), the peak near the shot limit
    single, pair = _snr(lo, -155.0), _snr(lo, -155.0, 25.0)
    p_pair = float(lb.optimum_lo_power_w(1.0, 2.4e-11, -155.0, 1e-9, 1e-12, cmrr_db=25.0))
    assert p_pair / optima[-155.0] == pytest.approx(10 ** (25 / 20), rel=1e-3)
    assert float(lo[pair.argmax()]) == pytest.approx(p_pair, rel=1e-3)
    lost_single = 10 * math.log10(shot_limit / float(single.max()))
    lost_pair = 10 * math.log10(shot_limit / float(pair.max()))
    assert lost_single == pytest.approx(5.6, abs=0.1) and lost_pair == pytest.approx(0.64, abs=0.05)
    # at the single-ended optimum the pair is better, above it far better
    assert float(_snr(optima[-155.0], -155.0, 25.0)) > float(_snr(optima[-155.0], -155.0))
    assert float(_snr(0.1, -155.0, 25.0)) / float(_snr(0.1, -155.0)) > 10


# ------------------------------------------------------------------ link budget, CNR, auto


def test_the_link_budget_and_the_scene_cnr_carry_the_rin():
    plain, noisy, pair = (make(*extra) for extra in ([], RIN, RIN + ["receiver.balanced=true"]))
    b = {k: LinkBudget.from_config(c.system, c.scene, c.budget, 1, c.receiver) for k, c in
         (("plain", plain), ("noisy", noisy), ("pair", pair))}
    assert b["plain"].lo_rin_noise_power_a2 == 0.0
    rin = (0.7 * 1e-2) ** 2 * 1e-15 * 800e6
    assert b["noisy"].lo_rin_noise_power_a2 == pytest.approx(rin, rel=1e-12)
    assert b["pair"].lo_rin_noise_power_a2 == pytest.approx(rin * 10**-2.5, rel=1e-12)
    for k, c in (("noisy", noisy), ("pair", pair)):
        bb = b[k]
        noise = bb.thermal_noise_power_a2 + bb.coherent_shot_noise_power_a2 + bb.lo_rin_noise_power_a2
        assert bb.snr_coherent_db == pytest.approx(10 * math.log10(bb.coherent_signal_power_a2 / noise), abs=1e-9)
        assert scene_cnr_db(c, bb.received_power_w) == pytest.approx(bb.snr_coherent_db, abs=1e-9)
    assert "coherent: LO RIN" in b["noisy"].table() and "LO RIN" not in b["plain"].table()
    # the simulation's own photodiode CNR is the budget's with the same noise
    su = setup_of(noisy)
    assert float(10 * torch.log10(su.photodiode_cnr())) == pytest.approx(b["noisy"].snr_coherent_db, abs=1e-6)


def test_auto_trusts_a_calibrated_level_only_on_its_calibrations_configuration():
    """A -55 dBm scene: auto takes the calibrated beat level for the envelope receiver (the linearised
    detector; budget there is rician's expectations, at rician's cost); with the LO's RIN or a balanced
    pair (neither in the calibration grid) only an exact level. A CMRR without a balanced pair changes
    nothing and keeps the calibration."""
    over = ["sim.fidelity=auto", "scene.input_power_dbm=-55", "sim.tolerance_db=1", "sim.exact_mean=false"]
    p = float(dbm_to_watts(-55))
    level, why = choose(compose(over), p)
    assert level == "beat" and "calibrated output-SNR error bound" in why
    assert uncovered_options(compose(over + ["receiver.cmrr_db=40"])) == []
    assert choose(compose(over + ["receiver.cmrr_db=40"]), p)[0] == "beat"
    for extra, key in ((["system.lo_rin_db_hz=-150"], "system.lo_rin_db_hz"), (["receiver.balanced=true"], "receiver.balanced")):
        cfg = compose(over + extra)
        assert key in uncovered_options(cfg)
        level, why = choose(cfg, p)
        assert level == "rician" and "exact by construction" in why
        assert "not calibrated" in validity(cfg, "beat", p)["warning"]
        assert validity(cfg, "budget", p)["exact"] is True  # rician's expectations: exact with the RIN too
    iq = compose(over + ["receiver.detector=iq", "system.lo_rin_db_hz=-150", "receiver.balanced=true"])
    assert choose(iq, p)[0] == "budget" and validity(iq, "budget", p)["exact"] is True  # exact for I/Q


def test_a_balanced_pair_shrinks_the_direct_detection_term_that_beat_and_budget_leave_out():
    from torchladar.levels.exact_mean import direct_detection_db

    plain, pair = make(), make("receiver.balanced=true", "receiver.cmrr_db=30")
    assert direct_detection_db(pair, 1e-9) == pytest.approx(direct_detection_db(plain, 1e-9) - 30.0, abs=1e-12)
    assert direct_detection_db(plain, 1e-9) == pytest.approx(10 * math.log10(1e-9 / 1e-3 / 4), abs=1e-12)


# --------------------------------------------------------------------------- configuration


@pytest.mark.parametrize("override, key", [
    ("system.lo_rin_db_hz=-90", "system.lo_rin_db_hz"), ("system.lo_rin_db_hz=-250", "system.lo_rin_db_hz"),
    ("receiver.cmrr_db=-1", "receiver.cmrr_db"), ("receiver.cmrr_db=150", "receiver.cmrr_db")])
def test_out_of_range_values_name_the_key_and_the_range(override, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.") + r" = .* is invalid: must be"):
        validate(make(override))


def test_the_defaults_are_off():
    cfg = compose([])
    assert cfg.system.lo_rin_db_hz is None and cfg.receiver.balanced is False and cfg.receiver.cmrr_db == 25.0
    assert compose(["receiver=iq"]).receiver.balanced is False
