"""The chapter-3 link budget: the thesis's printed numbers (``budget=thesis``) and the
physically consistent default (``budget=physical``), each against arithmetic written out here.

Tolerances against the thesis follow its printed precision: a number printed with n
significant figures is checked to half a unit in its last digit; "about X dB" to 0.5 dB.
Where the thesis's number is not what its own inputs give, the test says by how much and
why, checks the computed value against the thesis with a tolerance that covers exactly that
deviation, and checks it tightly against the exact hand-computed value.
"""

from __future__ import annotations

import json
import math

import pytest
from hydra.errors import HydraException
from omegaconf.errors import OmegaConfBaseException

from torchladar import budget as lb
from torchladar.app import compose
from torchladar.config import ConfigError
from torchladar.validation import validate
from torchladar.link_budget import LinkBudget

EXACT = 1e-12

C = 299_792_458.0
Q = 1.602_176_634e-19

# Chapter-3 inputs (section 3.3, 3.4, 3.5).
P_T, LAM, D, R = 10e-3, 1319e-9, 1.0, 600e3
B_REC, ETA, RHO, RESP, NEP = 800e6, 0.3, 0.5, 0.7, 2.4e-11
G_A = 10 ** (23 / 10)
I_DARK, P_LO = 1e-9, 1e-3
B, T, N = 260e6, 40e-6, 10
A_AP = math.pi * D**2 / 4

# The thesis's eq. 3-3 with eq. 3-7: G_t*A_ill = (4*pi/theta^2)*(pi*R^2*theta^2/4) = pi^2*R^2,
# sigma = 4*rho*A_ill, so eq. 3-2 gives P_r = P_t*rho*G_a*A_ap*eta/(4*R^2) whatever the beam.
P_R_THESIS_OWN = P_T * RHO * G_A * A_AP * ETA / (4 * R**2)  # 1.6324e-13 W
P_R_THESIS_PRINTED = 0.165e-12
# With a consistent solid angle the textbook Lambertian result P_t*rho*G_a*A_r*eta/(pi*R^2).
P_R_PHYSICAL = P_T * RHO * G_A * A_AP * ETA / (math.pi * R**2)  # 2.0784e-13 W

THERMAL = RESP**2 * NEP**2 * B_REC  # eq. 3-12: 2.2579e-13 A^2


def printed(text: str) -> tuple[float, float]:
    """A number as the thesis prints it and half a unit in its last printed digit."""
    mantissa, _, exponent = text.lower().partition("e")
    decimals = len(mantissa.partition(".")[2])
    return float(text), 0.5 * 10.0 ** (-decimals + (int(exponent) if exponent else 0))


def assert_printed(value: float, text: str) -> None:
    expected, tol = printed(text)
    assert value == pytest.approx(expected, abs=tol), f"{value:.6g} does not round to {text}"


@pytest.fixture(scope="module")
def thesis() -> LinkBudget:
    return LinkBudget.thesis_example("thesis")


@pytest.fixture(scope="module")
def physical() -> LinkBudget:
    return LinkBudget.thesis_example("physical")


def test_printed_helper():
    assert printed("7.323e12") == pytest.approx((7.323e12, 0.0005e12))
    assert printed("0.4852") == pytest.approx((0.4852, 0.00005))
    assert printed("2.56e-16") == pytest.approx((2.56e-16, 0.005e-16))


# ------------------------------------------------------------------ budget=thesis: the printed numbers


def test_thesis_beam_gain_and_spot(thesis):
    # K_a = 0.61632 in eq. 3-4 (near field) is the aperture constant that gives 7.323e12.
    theta_sq = 0.61632**2 * ((1.0 / 600e3) ** 2 + (1319e-9 / 1.0) ** 2)
    assert thesis.beamwidth_sq_rad2 == pytest.approx(theta_sq, rel=EXACT)
    assert thesis.transmitter_gain == pytest.approx(4 * math.pi / theta_sq, rel=EXACT)
    assert_printed(thesis.transmitter_gain, "7.323e12")
    # A_ill from the same beam by eq. 3-7, hence consistent with G_t: A_ill = pi^2 R^2 / G_t.
    assert thesis.illuminated_area_m2 == pytest.approx(math.pi * 600e3**2 * theta_sq / 4, rel=EXACT)
    assert thesis.illuminated_area_m2 == pytest.approx(math.pi**2 * R**2 / thesis.transmitter_gain, rel=EXACT)
    assert_printed(thesis.illuminated_area_m2, "0.4852")
    assert thesis.cross_section_m2 == pytest.approx(4 * 0.5 * thesis.illuminated_area_m2, rel=EXACT)
    assert thesis.near_field  # 600 km < 2 D^2/lambda = 1516 km


def test_thesis_beam_is_also_far_field_at_1310nm():
    """A simpler reading of the thesis's G_t and A_ill: K_a = 1, the far-field term only, and
    lambda = 1310 nm instead of 1319 nm reproduce both printed numbers to all 4 figures."""
    theta_sq = (1310e-9 / 1.0) ** 2
    assert_printed(4 * math.pi / theta_sq, "7.323e12")
    assert_printed(math.pi * 600e3**2 * theta_sq / 4, "0.4852")
    # ... whereas at 1319 nm the far-field beam is 1.4 % off
    assert 4 * math.pi / (1319e-9) ** 2 == pytest.approx(7.223e12, rel=1e-3)


def test_thesis_received_power(thesis):
    assert thesis.received_power_w == pytest.approx(P_R_THESIS_OWN, rel=EXACT)
    # The thesis prints 0.165 pW; its own inputs give 0.16324 pW, 1.08 % lower. The beam cancels
    # from P_r (G_t*A_ill = pi^2 R^2), so neither K_a nor the wavelength can account for it; the
    # slip is in the thesis's arithmetic. Its later numbers carry 0.165 pW forward.
    assert P_R_THESIS_PRINTED / P_R_THESIS_OWN - 1 == pytest.approx(0.0108, abs=0.0001)
    assert thesis.received_power_w == pytest.approx(P_R_THESIS_PRINTED, rel=0.011)


def test_thesis_incoherent_detection(thesis):
    p_sig = 0.7**2 * P_R_THESIS_OWN**2
    assert thesis.incoherent_signal_power_a2 == pytest.approx(p_sig, rel=EXACT)
    # 1.33e-26 is (0.7*0.165 pW)^2 = 1.334e-26: the 1.08 % in P_r, squared, is 2.2 %.
    assert thesis.incoherent_signal_power_a2 == pytest.approx(1.33e-26, rel=0.022)
    assert 0.7**2 * P_R_THESIS_PRINTED**2 == pytest.approx(1.33e-26, abs=0.005e-26)

    assert thesis.thermal_noise_power_a2 == pytest.approx(0.7**2 * (2.4e-11) ** 2 * 800e6, rel=EXACT)
    assert_printed(thesis.thermal_noise_power_a2, "2.26e-13")
    # shot noise of the stated I_incident = 1 uA with q = 1.6e-19 C
    assert thesis.incoherent_shot_noise_power_a2 == pytest.approx(2 * 1.6e-19 * 1e-6 * 800e6, rel=EXACT)
    assert_printed(thesis.incoherent_shot_noise_power_a2, "2.56e-16")

    snr = p_sig / (THERMAL + 2 * 1.6e-19 * 1e-6 * 800e6)
    assert thesis.snr_incoherent_db == pytest.approx(10 * math.log10(snr), rel=EXACT)
    # "SNR = 5.88e-14, about -132 dB": 5.88e-14 is 1.33e-26/2.26e-13; ours is 1.7 % lower (P_r^2).
    assert 10 ** (thesis.snr_incoherent_db / 10) == pytest.approx(5.88e-14, rel=0.022)
    assert thesis.snr_incoherent_db == pytest.approx(-132.0, abs=0.5)  # -132.38 dB


def test_thesis_coherent_detection(thesis):
    p_sig = 0.7**2 * P_R_THESIS_OWN * 1e-3  # eq. 3-19's numerator
    assert thesis.coherent_signal_power_a2 == pytest.approx(p_sig, rel=EXACT)
    # 8.10e-17: -1.08 % from P_r, and the thesis's own 0.7^2*1 mW*0.165 pW is 8.085e-17, printed
    # as 8.10 (+0.19 %); together ours (7.999e-17) is 1.25 % low.
    assert thesis.coherent_signal_power_a2 == pytest.approx(8.10e-17, rel=0.013)
    # "an improvement of about 98 dB" in signal power
    gain_db = 10 * math.log10(thesis.coherent_signal_power_a2 / thesis.incoherent_signal_power_a2)
    assert gain_db == pytest.approx(98.0, abs=0.5)  # 97.87 dB

    # shot noise of the stated 1 mA (resp*P_LO is 0.7 mA) with q = 1.6e-19 C
    assert thesis.coherent_shot_noise_power_a2 == pytest.approx(2 * 1.6e-19 * 1e-3 * 800e6, rel=EXACT)
    assert_printed(thesis.coherent_shot_noise_power_a2, "2.56e-13")
    assert_printed(thesis.thermal_noise_power_a2 + thesis.coherent_shot_noise_power_a2, "4.82e-13")

    snr = p_sig / (THERMAL + 2 * 1.6e-19 * 1e-3 * 800e6)
    assert thesis.snr_coherent_db == pytest.approx(10 * math.log10(snr), rel=EXACT)
    assert thesis.snr_coherent_db == pytest.approx(-38.0, abs=0.5)  # -37.80 dB
    # "an improvement of 94 dB": the difference of two numbers each rounded to 1 dB (+-0.5 dB
    # each), so +-1 dB; unrounded it is 94.58 dB.
    assert thesis.snr_coherent_db - thesis.snr_incoherent_db == pytest.approx(94.0, abs=1.0)


def test_thesis_compression_integration_and_range(thesis):
    assert thesis.compression_gain_db == pytest.approx(10 * math.log10(260e6 * 40e-6), rel=EXACT)
    assert thesis.compression_gain_db == pytest.approx(40.0, abs=0.5)  # 40.17 dB
    assert 260e6 / 40e-6 == pytest.approx(6.5e12, rel=EXACT)  # k = 6.5 MHz/us
    assert thesis.range_resolution_m == pytest.approx(299792458.0 / (2 * 260e6), rel=EXACT)
    # c/(2B) = 0.57652 m, which rounds to 0.577: the thesis truncates it to 0.576 (+0.09 %).
    assert 0.576 <= thesis.range_resolution_m < 0.577
    # "the SNR increases to about 2 dB"
    assert thesis.snr_coherent_db + thesis.compression_gain_db == pytest.approx(2.0, abs=0.5)  # 2.37
    assert thesis.integration_gain_db == pytest.approx(10.0, rel=EXACT)
    snr_final = 10 ** (thesis.snr_coherent_db / 10) * 260e6 * 40e-6 * 10
    assert thesis.snr_final_db == pytest.approx(10 * math.log10(snr_final), rel=EXACT)
    assert thesis.snr_final_db == pytest.approx(12.0, abs=0.5)  # 12.37 dB


def test_thesis_range_accuracy(thesis):
    snr_final = 10 ** (thesis.snr_final_db / 10)
    assert thesis.range_accuracy_m == pytest.approx(299792458.0 / (2 * 260e6 * math.sqrt(2 * snr_final)),
                                                    rel=EXACT)
    # The thesis evaluates eq. 3-1 at its rounded 12 dB: that gives 10.24 cm, which it prints as
    # 10.3 cm (0.6 % high; 10.3 cm is eq. 3-1 at 11.95 dB).
    at_12_db = float(lb.range_accuracy_m(260e6, 10 ** 1.2))
    assert at_12_db == pytest.approx(0.1024, abs=0.00005)
    assert at_12_db == pytest.approx(0.103, rel=0.007)
    # Our final SNR is 12.37 dB, not 12: sigma_R scales as SNR^-1/2, so the "about 12 dB"
    # (+-0.5 dB) allows 10^(0.5/20) - 1 = 5.9 %; we are 4.7 % below 10.3 cm (9.81 cm).
    assert thesis.range_accuracy_m == pytest.approx(0.103, rel=10 ** (0.5 / 20) - 1)
    assert thesis.range_accuracy_m == pytest.approx(0.0981, abs=0.00005)


# ----------------------------------------------------------------- budget=physical: the default


def test_physical_beam_and_received_power(physical):
    theta_sq = (1.0 / 600e3) ** 2 + (1319e-9 / 1.0) ** 2  # K_a = 1, near field
    assert physical.beamwidth_sq_rad2 == pytest.approx(theta_sq, rel=EXACT)
    assert physical.transmitter_gain == pytest.approx(4 * math.pi / (math.pi * theta_sq / 4), rel=EXACT)
    assert physical.illuminated_area_m2 == pytest.approx(math.pi * 600e3**2 * theta_sq / 4, rel=EXACT)
    assert physical.cross_section_m2 == pytest.approx(4 * 0.5 * physical.illuminated_area_m2, rel=EXACT)
    assert physical.received_power_w == pytest.approx(P_R_PHYSICAL, rel=EXACT)
    assert_printed(physical.received_power_w * 1e12, "0.208")
    # 4/pi (+1.05 dB) above the thesis's formulas with the same inputs
    assert physical.received_power_w / P_R_THESIS_OWN == pytest.approx(4 / math.pi, rel=EXACT)


def test_physical_incoherent_detection(physical):
    p_r = P_R_PHYSICAL
    signal = 0.7**2 * p_r**2
    shot = 2 * 1.602176634e-19 * (0.7 * p_r + 1e-9) * 800e6  # ~1 nA, not 1 uA
    assert physical.incoherent_signal_power_a2 == pytest.approx(signal, rel=EXACT)
    assert physical.thermal_noise_power_a2 == pytest.approx(THERMAL, rel=EXACT)
    assert physical.incoherent_shot_noise_power_a2 == pytest.approx(shot, rel=EXACT)
    assert physical.snr_incoherent_db == pytest.approx(10 * math.log10(signal / (THERMAL + shot)), rel=EXACT)


def test_physical_coherent_detection(physical):
    p_r = P_R_PHYSICAL
    signal = 2 * 0.7**2 * p_r * 1e-3  # mean square of eq. 3-16's IF current
    shot = 2 * 1.602176634e-19 * (0.7 * (1e-3 + p_r) + 1e-9) * 800e6
    assert physical.coherent_signal_power_a2 == pytest.approx(signal, rel=EXACT)
    assert physical.coherent_shot_noise_power_a2 == pytest.approx(shot, rel=EXACT)
    snr = signal / (THERMAL + shot)
    assert physical.snr_coherent_db == pytest.approx(10 * math.log10(snr), rel=EXACT)
    assert physical.compression_gain_db == pytest.approx(10 * math.log10(10400), rel=EXACT)
    assert physical.integration_gain_db == pytest.approx(10.0, rel=EXACT)
    assert physical.snr_final_db == pytest.approx(10 * math.log10(snr * 10400 * 10), rel=EXACT)
    assert physical.range_accuracy_m == pytest.approx(
        299792458.0 / (2 * 260e6 * math.sqrt(2 * snr * 10400 * 10)), rel=EXACT)
    assert physical.range_resolution_m == pytest.approx(299792458.0 / (2 * 260e6), rel=EXACT)
    # stretch receiver: B_rec*T (not B*T) and one field-modulation sideband, (1/4)/(1 + 1/2) = 1/6
    stretch = snr * 800e6 * 40e-6 * (1 / 6) * 10
    assert physical.snr_stretch_db == pytest.approx(10 * math.log10(stretch), rel=EXACT)


def test_physical_vs_thesis_ratios(physical, thesis):
    # the coherent signal: 2 (eq. 3-16 vs 3-19) times 4/pi (the solid angle)
    ratio = physical.coherent_signal_power_a2 / thesis.coherent_signal_power_a2
    assert ratio == pytest.approx(2 * 4 / math.pi, rel=EXACT)
    # same chirp, same N
    assert physical.compression_gain_db == thesis.compression_gain_db
    assert physical.range_resolution_m == thesis.range_resolution_m


def test_extinction_enters_twice():
    cfg = compose(["scene.extinction_per_m=1e-6"])
    b = LinkBudget.from_config(cfg.system, cfg.scene, cfg.budget, cfg.sim.pulses)
    assert b.received_power_w == pytest.approx(P_R_PHYSICAL * math.exp(-2 * 1e-6 * 600e3), rel=EXACT)


# ---------------------------------------------------------------------- results and configuration


DESIGN_BUDGET_KEYS = ["received_power_w", "snr_incoherent_db", "snr_coherent_db", "compression_gain_db",
                      "integration_gain_db", "snr_final_db", "range_accuracy_m", "range_resolution_m"]


@pytest.mark.parametrize("convention", ["physical", "thesis"])
def test_results_have_design_keys(convention):
    b = LinkBudget.thesis_example(convention)
    res = b.results()
    assert list(res)[: len(DESIGN_BUDGET_KEYS)] == DESIGN_BUDGET_KEYS
    for k in DESIGN_BUDGET_KEYS:
        assert isinstance(res[k], float) and math.isfinite(res[k])
        assert res[k] == getattr(b, k)
    json.dumps(res, allow_nan=False)  # results.json must be strict JSON


def test_composed_default_is_physical_and_valid():
    cfg = compose([])
    validate(cfg)
    assert cfg.budget.name == "physical"
    cfg = compose(["budget=thesis"])
    validate(cfg)
    assert cfg.budget.solid_angle == "theta_squared" and cfg.budget.aperture_constant == 0.61632


@pytest.mark.parametrize("override,key", [
    ("budget.solid_angle=foo", "budget.solid_angle"),
    ("budget.aperture_constant=0", "budget.aperture_constant"),
    ("budget.coherent_factor=-1", "budget.coherent_factor"),
    ("budget.coherent_shot_current_a=0", "budget.coherent_shot_current_a"),
    ("budget.electron_charge_c=-1.6e-19", "budget.electron_charge_c"),
    ("system.lo_power_w=-1", "system.lo_power_w"),
    ("system.modulation_index=1.5", "system.modulation_index"),
    ("system.system_efficiency=0", "system.system_efficiency"),
    ("scene.range_m=0", "scene.range_m"),
    ("system.aperture_diameter_m=-1", "system.aperture_diameter_m"),
    ("system.chirp_bandwidth_hz=0", "system.chirp_bandwidth_hz"),
    # Hydra's "+" force-adds keys even to typed nodes, so this composes; validate rejects it.
    ("+system.nonexistent_key=1", "system.nonexistent_key"),
    ("+budget.aperture_const=1", "budget.aperture_const"),
])
def test_bad_values_raise_config_error_naming_the_key(override, key):
    cfg = compose(["budget=thesis", override])
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        validate(cfg)


def test_misspelt_key_suggests_the_right_one():
    with pytest.raises(ConfigError, match="did you mean 'lo_power_w'"):
        validate(compose(["+system.lo_pwer_w=1e-3"]))


@pytest.mark.parametrize("override", [
    "system.lo_power_w=abc",  # wrong type
    "budget.near_field=maybe",  # wrong type
    "system.nonexistent_key=1",  # unknown key
    "budget.solid_angles=cone",  # unknown key
    "budget=nonexistent",  # unknown option
])
def test_wrong_type_or_unknown_key_fails_at_compose(override):
    with pytest.raises((HydraException, OmegaConfBaseException)):
        compose([override])
