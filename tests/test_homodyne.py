"""Homodyne detection with a 90-degree optical hybrid (``system.if_offset_hz = 0``, docs/physics.md,
section 8) against its closed forms: the quadrature's signal and noise, the noise per quadrature and
the output SNR simulated, the SNR ratio to heterodyne I/Q at equal LO power, the direct-detection
term with and without a balanced hybrid, the sign of the Doppler beat, and the refusals."""

from __future__ import annotations

import math

import pytest
import torch

from torchladar.app import compose
from torchladar.config import ConfigError
from torchladar.constants import ELECTRON_CHARGE_C, SPEED_OF_LIGHT_M_S
from torchladar.levels import BasebandLevel
from torchladar.levels.auto import choose, uncovered_options
from torchladar.levels.common import Setup
from torchladar.simulator import Simulator
from torchladar.validation import HOMODYNE_LEVELS, validate, validate_run
from torchladar.waveform import envelope_harmonics

#: a 4 us chirp (k = 6.5e13 Hz/s, 42 range bins) and a target 14.99 m past a gate at the transmitter:
#: its beat k*dtau = 6.5 MHz on bin 26 (dtau = 100 ns less 0.2 ps, 5e-5 bins: so that the pulse's first
#: sample, on the sampled levels' grid, is inside it and not lost to rounding)
SHORT = ["system.pulse_length_s=4e-6", "system.pri_s=1e-5", "scene.gate_m=0.001", "scene.range_m=14.99059292",
         "sim.plots=false", "receiver.detector=iq"]
HOMODYNE = ["system.if_offset_hz=0"]
Q = ELECTRON_CHARGE_C
T, DTAU, BIN = 4e-6, 2 * 14.98959292 / SPEED_OF_LIGHT_M_S, 26


def make(*overrides: str):
    return compose(SHORT + list(overrides))


def setup_of(cfg) -> Setup:
    sim = Simulator.from_config(cfg)
    return Setup(sim.config, sim.scene, torch.device("cpu"), torch.float64)


def results(*overrides: str) -> dict:
    return Simulator.from_config(make(*overrides)).run(progress=False).results


def quadrature_psd(resp, nep, lo_w, p_w, dark, rin_db_hz=None, cmrr_db=None) -> float:
    """One quadrature's one-sided PSD S_h [A^2/Hz], written out: its own thermal noise, the shot noise
    of half the LO and half the return, and the RIN of half the LO (a balanced pair: two dark
    currents, the RIN less the CMRR)."""
    n_d, c = (1, 1.0) if cmrr_db is None else (2, 10 ** (-cmrr_db / 10))
    rin = 0.0 if rin_db_hz is None else c * (resp * lo_w / 2) ** 2 * 10 ** (rin_db_hz / 10)
    return (resp * nep) ** 2 + 2 * Q * (resp * (lo_w + p_w) / 2 + n_d * dark) + rin


def heterodyne_psd(resp, nep, lo_w, p_w, dark, rin_db_hz=None, cmrr_db=None) -> float:
    """The heterodyne photodiode's one-sided PSD S [A^2/Hz] (docs/physics.md, section 5)."""
    n_d, c = (1, 1.0) if cmrr_db is None else (2, 10 ** (-cmrr_db / 10))
    rin = 0.0 if rin_db_hz is None else c * (resp * lo_w) ** 2 * 10 ** (rin_db_hz / 10)
    return (resp * nep) ** 2 + 2 * Q * (resp * (lo_w + p_w) + n_d * dark) + rin


# ------------------------------------------------------------------- the quadrature's signal and noise


@pytest.mark.parametrize("extra, rin, cmrr", [([], None, None),
                                              (["system.lo_rin_db_hz=-150", "system.lo_power_w=1e-2"], -150.0, None),
                                              (["system.lo_rin_db_hz=-150", "system.lo_power_w=1e-2",
                                                "receiver.balanced=true", "receiver.cmrr_db=25"], -150.0, 25.0)])
def test_each_quadrature_has_half_the_powers_and_its_own_noise(extra, rin, cmrr):
    """``I + jQ`` has amplitude ``resp*sqrt(P_in*P_LO)`` (A0/2) and two-sided noise PSD ``S_h``, which
    the levels hold as the complex envelope's ``2*S``: ``S = S_h/2``."""
    su = setup_of(make(*HOMODYNE, "sim.fidelity=budget", "scene.input_power_dbm=-60", *extra))
    s = su.system
    p_w, lo_w = float(su.scene.power_w()), s.lo_power_w
    assert float(su.if_amplitude_a(su.scene)) == pytest.approx(s.responsivity_a_w * math.sqrt(p_w * lo_w), rel=1e-14)
    s_h = quadrature_psd(s.responsivity_a_w, s.nep_w_rthz, lo_w, p_w, s.dark_current_a, rin, cmrr)
    assert 2 * float(su.noise_psd_a2_hz) == pytest.approx(s_h, rel=1e-12)
    assert 2 * float(sum(su.noise_psd_terms().values())) == pytest.approx(s_h, rel=1e-12)
    # the per-quadrature CNR: <i_I^2> = (A0/2)^2/2 over S_h*B_rec
    cnr = (s.responsivity_a_w**2 * p_w * lo_w / 2) / (s_h * s.receiver_bandwidth_hz)
    assert float(su.photodiode_cnr()) == pytest.approx(cnr, rel=1e-12)


def test_the_noise_per_quadrature_is_s_h_over_the_band_and_independent():
    """Noise alone (-200 dBm), the baseband level's I + jQ samples: ``var(I) = var(Q) = S_h*(f_hi - f_lo)``
    (the brick-wall band-pass on |f|, 50 to 400 MHz), ``E[I*Q] = 0`` and ``E[z**2] = 0`` (circular:
    independent I and Q), each within five standard errors of the 8 x 5000 correlated samples
    (2*(f_hi - f_lo)*T independent ones per record)."""
    su = setup_of(make(*HOMODYNE, "sim.fidelity=baseband", "scene.input_power_dbm=-200", "sim.trials=8",
                       "sim.pulses=1", "sim.dtype=float64"))
    level = BasebandLevel(su)
    _, taps = level.run_chunk(range(8), want=("iq",))
    z = taps["iq"].reshape(-1)
    s = su.system
    s_h = quadrature_psd(s.responsivity_a_w, s.nep_w_rthz, s.lo_power_w, 1e-23, s.dark_current_a)
    var = s_h * (s.homodyne_filter_high_hz - s.homodyne_filter_low_hz)
    independent = 8 * 2 * (s.homodyne_filter_high_hz - s.homodyne_filter_low_hz) * T
    se = math.sqrt(2 / independent)
    assert float(z.real.var()) == pytest.approx(var, rel=5 * se)
    assert float(z.imag.var()) == pytest.approx(var, rel=5 * se)
    assert abs(float((z.real * z.imag).mean())) < 5 * var / math.sqrt(independent)
    assert float((z * z).mean().abs()) < 5 * 2 * var / math.sqrt(independent)


# ------------------------------------------------------------------------------ the output SNR


def closed_snr(homodyne: bool, pulses: int, p_dbm: float, **noise) -> float:
    """The output SNR ``(S - N)/N`` of docs/conventions.md, written out. The tone on bin 26 over
    ``[dtau, T]``: ``Y_m = b*(1/T)*int_dtau^T exp(j*2*pi*(26 - m)*t/T) dt`` with ``b = a*c1/2``, so
    ``|Y_26| = b*(1 - dtau/T)`` and ``|Y_m| = b*|sin(pi*(26 - m)*dtau/T)|/(pi*|26 - m|)`` (the far bins'
    deterministic floor F, more than 8 bins away, in the window's bins 1..42); the bin's noise
    ``N_bin = N_c/(T*N)`` (``N_c`` the complex envelope's two-sided PSD: ``S_h`` homodyne, ``2*S``
    heterodyne; ``a = resp*sqrt(P_in*P_LO)`` homodyne, twice that heterodyne; the front end passes the
    sideband flat in both). ``SNR = (|Y_26|**2 - F)/(N_bin + F)``."""
    resp, lo_w, nep, dark = noise.get("resp", 0.7), noise.get("lo_w", 1e-3), noise.get("nep", 2.4e-11), 1e-9
    p_w = 10 ** ((p_dbm - 30) / 10)
    c1 = float(envelope_harmonics(1.0, "field")[1][0])
    rin = noise.get("rin")
    if homodyne:
        a, n_c = resp * math.sqrt(p_w * lo_w), quadrature_psd(resp, nep, lo_w, p_w, dark, rin)
    else:
        a, n_c = 2 * resp * math.sqrt(p_w * lo_w), 2 * heterodyne_psd(resp, nep, lo_w, p_w, dark, rin)
    b = a * c1 / 2
    far = [m for m in range(1, 43) if abs(m - BIN) > 8]
    floor = sum((b * math.sin(math.pi * (BIN - m) * DTAU / T) / (math.pi * (BIN - m))) ** 2 for m in far) / len(far)
    n_bin = n_c / T / pulses
    return ((b * (1 - DTAU / T)) ** 2 - floor) / (n_bin + floor)


@pytest.mark.parametrize("homodyne", [False, True])
def test_the_budget_output_snr_is_the_closed_form(homodyne):
    """The budget level (exact in expectation) against the closed form written out, to 1e-4."""
    r = results(*(HOMODYNE if homodyne else []), "sim.fidelity=budget", "scene.input_power_dbm=-90", "sim.pulses=4")
    assert r["output_snr"] == pytest.approx(closed_snr(homodyne, 4, -90.0), rel=1e-4)


@pytest.mark.parametrize("level, trials", [("baseband", 128), ("beat", 512)])
def test_the_simulated_output_snr_is_the_closed_form(level, trials):
    """Homodyne, simulated: the output SNR's 95 % interval holds the closed form."""
    r = results(*HOMODYNE, f"sim.fidelity={level}", f"sim.trials={trials}", "scene.input_power_dbm=-90", "sim.pulses=1")
    expected = 10 * math.log10(closed_snr(True, 1, -90.0))
    lo, hi = r["output_snr_db_ci95"]
    assert lo <= expected <= hi, (r["output_snr_db"], expected)


#: (name, overrides, noise of closed_snr, S/(2*S_h)'s limit): the thesis's thermal-limited receiver, a
#: shot-limited one (no NEP, no dark current: exactly 1) and a RIN-limited one (exactly 2 in the limit)
REGIMES = [("thermal", ["system.lo_power_w=1e-4"], dict(lo_w=1e-4), 0.5),
           ("shot", ["system.nep_w_rthz=0", "system.dark_current_a=0", "system.lo_power_w=1e-2"],
            dict(nep=0.0, lo_w=1e-2), 1.0),
           ("rin", ["system.lo_rin_db_hz=-120", "system.lo_power_w=1e-1"], dict(lo_w=1e-1, rin=-120.0), 2.0)]


@pytest.mark.parametrize("name, extra, noise, limit", REGIMES, ids=[r[0] for r in REGIMES])
def test_the_snr_ratio_to_heterodyne_is_s_over_2_s_h(name, extra, noise, limit):
    """At equal LO and received power, homodyne I/Q over heterodyne I/Q is ``(A0/2)**2/S_h`` over
    ``A0**2/(2*S)``: ``S/(2*S_h)``, the budget level's to 1e-4 at -110 dBm (where the tone's far-bin
    floor, common to both, is 3e-5 of the noise), and near its limit in each regime."""
    resp, lo_w, nep = 0.7, noise.get("lo_w", 1e-3), noise.get("nep", 2.4e-11)
    dark = 0.0 if name == "shot" else 1e-9
    p_w = 1e-14
    ratio = heterodyne_psd(resp, nep, lo_w, p_w, dark, noise.get("rin")) / (
        2 * quadrature_psd(resp, nep, lo_w, p_w, dark, noise.get("rin")))
    hom, het = (results(*h, *extra, "sim.fidelity=budget", "scene.input_power_dbm=-110") for h in (HOMODYNE, []))
    assert hom["output_snr"] / het["output_snr"] == pytest.approx(ratio, rel=1e-4)
    assert ratio == pytest.approx(limit, rel=0.06 if name == "thermal" else 1e-3)


def test_the_simulated_snr_ratio_holds_within_the_monte_carlo_error():
    """The default receiver (0.7 A/W, 1 mW LO: thermal noise 1.26 times the LO's shot noise): homodyne
    1.92 dB below heterodyne;
    the difference of two simulated output SNRs (baseband, 128 trials each) within two combined
    95 % half-widths of the derived value."""
    hom, het = (results(*h, "sim.fidelity=baseband", "sim.trials=128", "scene.input_power_dbm=-90", "sim.pulses=1")
                for h in (HOMODYNE, []))
    derived = 10 * math.log10(closed_snr(True, 1, -90.0) / closed_snr(False, 1, -90.0))
    half = math.hypot(*((r["output_snr_db_ci95"][1] - r["output_snr_db_ci95"][0]) / 2 for r in (hom, het)))
    assert hom["output_snr_db"] - het["output_snr_db"] == pytest.approx(derived, abs=half)
    assert derived == pytest.approx(-1.92, abs=0.01)


# ------------------------------------------------------------------------ the direct-detection term


def window(*overrides: str) -> tuple[torch.Tensor, Simulator]:
    sim = Simulator.from_config(make("sim.fidelity=baseband", "scene.input_power_dbm=-30", "sim.trials=1",
                                     "sim.pulses=1", "sim.dtype=float64", "sim.thermal_noise=false",
                                     "sim.shot_noise=false", *overrides))
    return sim.run(progress=False).spectrum[0], sim


def test_the_direct_detection_term_lands_on_the_beat_and_a_balanced_hybrid_rejects_it():
    """Noise-free, P_in/P_LO = 1e-3: the window is ``A + g*D`` (``g = 10**(-CMRR/20)``, 1 single-ended).
    Homodyne, ``D`` is the real ``(1 + j)*resp*(P_in/2)*e**2`` dechirped at the same delay: on the
    target's bin, ``D/A = (1 + j)*sqrt(P_in/P_LO)*d1/(2*c1)*exp(-j*theta)`` (``d1``, ``c1``: the first
    chirp harmonics of ``e**2`` and ``e``). Heterodyne, the IF puts it 600 MHz off the beat: LPF2
    leaves what leaks of it spread over the window, under a tenth of the homodyne term's peak."""
    terms = {}
    for name, mode in (("homodyne", HOMODYNE), ("heterodyne", [])):
        y = {c: window(*mode, *([] if c is None else ["receiver.balanced=true", f"receiver.cmrr_db={c}"]))
             for c in (None, 20.0, 40.0, 100.0)}
        a = y[100.0][0]  # g = 1e-5: A up to 1e-5 of D
        d = (y[None][0] - a) / (1 - 1e-5)
        g2, g3 = 10 ** (-20 / 20), 10 ** (-40 / 20)
        torch.testing.assert_close(y[20.0][0] - y[40.0][0], d * (g2 - g3), rtol=0, atol=1e-6 * float(d.abs().max()))
        terms[name] = (a, d, y[None][1])
    a, d, sim = terms["homodyne"]
    theta = float(setup_of(sim.config).if_phase_rad(sim.scene))
    c1 = float(envelope_harmonics(1.0, "field")[1][0])
    d1 = 2 * 1.0 / (1 + 1.0 / 2)  # e**2 = (1 + a*m)**2/(1 + a**2/2): the cos term 2a/(1 + a**2/2)
    predicted = (1 + 1j) * math.sqrt(1e-3) * d1 / (2 * c1) * complex(math.cos(theta), -math.sin(theta))
    k = BIN - 1
    assert complex(d[k] / a[k]) == pytest.approx(predicted, rel=1e-3)
    het = terms["heterodyne"]
    assert float(het[1].abs().max()) < float(d.abs().max()) / 10


# --------------------------------------------------------------------------------------- Doppler


def test_the_doppler_beat_keeps_its_sign():
    """No image at 0 Hz IF: I + jQ is complex, so +f_D and -f_D move the I/Q beat (and the range)
    by ``+-c*f_D/(2k)`` as heterodyne does (noise-free, baseband, zoom estimator)."""
    k = 260e6 / T
    offsets = {}
    for v in (0.0, 0.5, -0.5):
        for name, mode in (("homodyne", HOMODYNE), ("heterodyne", [])):
            r = results(*mode, "sim.fidelity=baseband", "scene.input_power_dbm=-80", "sim.trials=1", "sim.pulses=1",
                        "sim.dtype=float64", "sim.thermal_noise=false", "sim.shot_noise=false",
                        "receiver.estimator=zoom", f"impairments.target_velocity_m_s={v}")
            offsets[name, v] = r["range_bias_m"]
    for v in (0.5, -0.5):
        f_d = -2 * v / 1.319e-6
        moved = offsets["homodyne", v] - offsets["homodyne", 0.0]
        assert moved == pytest.approx(SPEED_OF_LIGHT_M_S * f_d / (2 * k), rel=2e-3)
        assert moved == pytest.approx(offsets["heterodyne", v] - offsets["heterodyne", 0.0], rel=1e-3)


# ------------------------------------------------------------------------- refusals and auto


def test_homodyne_needs_the_iq_receiver_and_names_both_keys():
    with pytest.raises(ConfigError, match=r"system\.if_offset_hz = 0.*receiver\.detector = 'iq'"):
        validate(make(*HOMODYNE, "receiver.detector=envelope", "sim.fidelity=baseband"))
    with pytest.raises(ConfigError, match=r"system\.if_offset_hz = -1"):
        validate(make("system.if_offset_hz=-1"))


@pytest.mark.parametrize("level", ["passband", "if", "rician"])
def test_the_levels_without_homodyne_refuse_it_by_name(level):
    cfg = make(*HOMODYNE, f"sim.fidelity={level}")
    with pytest.raises(ConfigError, match=r"system\.if_offset_hz|receiver\.detector = 'iq'") as err:
        Simulator.from_config(cfg)
    if level != "rician":  # rician refuses the I/Q receiver first
        assert f"sim.fidelity = {level!r}" in str(err.value) and "baseband, beat, budget" in str(err.value)


@pytest.mark.parametrize("override, key", [("system.homodyne_filter_low_hz=1.2e8", "system.homodyne_filter_low_hz"),
                                           ("system.homodyne_filter_high_hz=3e8", "system.homodyne_filter_high_hz"),
                                           ("system.receiver_bandwidth_hz=3e8", "system.receiver_bandwidth_hz"),
                                           ("system.homodyne_filter_low_hz=0", "system.homodyne_filter_low_hz")])
def test_the_homodyne_band_pass_must_pass_the_chirp_band(override, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        validate(make(*HOMODYNE, override, "sim.fidelity=baseband"))


def test_the_band_pass_is_inert_in_heterodyne_bitwise():
    """The homodyne keys change nothing with an IF (and are not an uncovered option for auto)."""
    base = ["sim.fidelity=baseband", "scene.input_power_dbm=-80", "sim.trials=2", "sim.pulses=1"]
    a = Simulator.from_config(make(*base)).run(progress=False).spectrum
    cfg = make(*base, "system.homodyne_filter_low_hz=9e7", "system.homodyne_filter_high_hz=5e8")
    assert torch.equal(a, Simulator.from_config(cfg).run(progress=False).spectrum)
    assert uncovered_options(cfg) == ["system.pulse_length_s", "system.pri_s"]


@pytest.mark.parametrize("p_dbm", [-95.0, -30.0])
def test_auto_picks_a_level_that_models_homodyne(p_dbm):
    """The calibration is heterodyne (``system.if_offset_hz`` is uncovered); auto's exact levels for
    homodyne are budget, beat and baseband (the hybrid's I + jQ itself, at any strength)."""
    cfg = make(*HOMODYNE, "sim.fidelity=auto", f"scene.input_power_dbm={p_dbm}")
    assert "system.if_offset_hz" in uncovered_options(cfg)
    level, why = choose(cfg, 10 ** ((p_dbm - 30) / 10))
    assert level in HOMODYNE_LEVELS, why
    validate_run(cfg, level)
