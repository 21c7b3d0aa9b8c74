"""torchladar.budget: every function against arithmetic written out here from its equation.

The inputs are the thesis's chapter-3 example (1319 nm, D = 1 m, R = 600 km, ...). The
expected values are computed in plain Python from the equations, not from the module, and
compared at ``rel = 1e-12``. The CODATA constants are written out too, so a wrong constant in
``torchladar.constants`` fails here.
"""

from __future__ import annotations

import math

import pytest
import torch

from torchladar import budget as lb

REL = 1e-12

C = 299_792_458.0  # m/s
Q = 1.602_176_634e-19  # C
H = 6.626_070_15e-34  # J s

# The chapter-3 example (thesis section 3.3).
LAM = 1319e-9
D = 1.0
R = 600e3
P_T = 10e-3
G_A = 10 ** (23 / 10)
ETA = 0.3
RHO = 0.5
RESP = 0.7
NEP = 2.4e-11
B_REC = 800e6
I_DARK = 1e-9
P_LO = 1e-3
B_CHIRP = 260e6
T_PULSE = 40e-6


def assert_f64(x, expected, rel=REL):
    """``x`` is a float64 scalar tensor equal to ``expected`` at ``rel``."""
    assert isinstance(x, torch.Tensor)
    assert x.dtype == torch.float64
    assert float(x) == pytest.approx(expected, rel=rel)


# ------------------------------------------------------------------------------ geometry and gain


def test_aperture_area():
    assert_f64(lb.aperture_area_m2(D), math.pi * 1.0**2 / 4)
    assert_f64(lb.aperture_area_m2(0.1), math.pi * 0.01 / 4)


def test_near_field_limit():
    expected = 2 * 1.0**2 / 1319e-9  # = 1516 km: 600 km is in the near field
    assert_f64(lb.near_field_limit_m(D, LAM), expected)
    assert R < expected


def test_beamwidth_near_and_far():
    k_a = 0.8
    far = (0.8 * 1319e-9 / 1.0) ** 2
    near = (0.8 * 1.0 / 600e3) ** 2 + far
    assert_f64(lb.beamwidth_sq_rad2(D, R, LAM, k_a, near_field=True), near)
    assert_f64(lb.beamwidth_sq_rad2(D, R, LAM, k_a, near_field=False), far)
    # the default K_a is 1 and near field
    assert_f64(lb.beamwidth_sq_rad2(D, R, LAM), (1.0 / 600e3) ** 2 + (1319e-9 / 1.0) ** 2)


def test_beam_solid_angle():
    theta_sq = 4.5e-12
    assert_f64(lb.beam_solid_angle_sr(theta_sq, "cone"), math.pi * 4.5e-12 / 4)
    assert_f64(lb.beam_solid_angle_sr(theta_sq), math.pi * 4.5e-12 / 4)  # cone is the default
    assert_f64(lb.beam_solid_angle_sr(theta_sq, "theta_squared"), 4.5e-12)
    with pytest.raises(ValueError, match="solid_angle"):
        lb.beam_solid_angle_sr(theta_sq, "sphere")


def test_transmitter_gain():
    assert_f64(lb.transmitter_gain(1.7161e-12), 4 * math.pi / 1.7161e-12)


def test_illuminated_area():
    assert_f64(lb.illuminated_area_m2(R, 1.716e-12), math.pi * 600e3**2 * 1.716e-12 / 4)


def test_target_cross_section():
    # Lambertian default (eq. 3-6): 4*rho*A_ill
    assert_f64(lb.target_cross_section_m2(RHO, 0.4852), 4 * 0.5 * 0.4852)
    # eq. 3-5 with another scattering solid angle
    assert_f64(lb.target_cross_section_m2(RHO, 0.4852, 2 * math.pi), 4 * math.pi / (2 * math.pi) * 0.5 * 0.4852)


def test_received_power():
    g_t, sigma, a_ap = 7.323e12, 0.9704, math.pi / 4
    expected = (10e-3 * 7.323e12 / (4 * math.pi * 600e3**2) * 0.9704 * 10**2.3
                / (4 * math.pi * 600e3**2) * (math.pi / 4) * 0.3)
    assert_f64(lb.received_power_w(P_T, g_t, sigma, R, a_ap, G_A, ETA), expected)
    # defaults: no amplifier, unit efficiency, no extinction
    assert_f64(lb.received_power_w(P_T, g_t, sigma, R, a_ap),
          10e-3 * 7.323e12 * 0.9704 * (math.pi / 4) / (4 * math.pi * 600e3**2) ** 2)
    # two-way extinction exp(-2*alpha*R)
    alpha = 1e-6
    assert_f64(lb.received_power_w(P_T, g_t, sigma, R, a_ap, G_A, ETA, alpha),
          expected * math.exp(-2 * 1e-6 * 600e3))


# ----------------------------------------------------------------------- photodetection and noise


def test_photocurrent():
    assert_f64(lb.photocurrent_a(RESP, 1e-3), 0.7 * 1e-3)


def test_direct_signal_power():
    assert_f64(lb.direct_signal_power_a2(RESP, 1.65e-13), 0.7**2 * (1.65e-13) ** 2)


def test_coherent_signal_power():
    p_r = 2.078e-13
    assert_f64(lb.coherent_signal_power_a2(RESP, p_r, P_LO), 2 * 0.7**2 * 2.078e-13 * 1e-3)
    assert_f64(lb.coherent_signal_power_a2(RESP, p_r, P_LO, coherent_factor=1.0), 0.7**2 * 2.078e-13 * 1e-3)
    # polarisation mismatch gamma: the IF amplitude goes as cos(gamma/2), the power as its square
    gamma = math.pi / 2
    assert_f64(lb.coherent_signal_power_a2(RESP, p_r, P_LO, gamma),
          2 * 0.7**2 * 2.078e-13 * 1e-3 * math.cos(math.pi / 4) ** 2)
    # crossed polarisations (gamma = pi): no IF signal
    assert abs(float(lb.coherent_signal_power_a2(RESP, p_r, P_LO, math.pi))) < 1e-30


def test_thermal_noise():
    assert_f64(lb.thermal_noise_power_a2(RESP, NEP, B_REC), 0.7**2 * (2.4e-11) ** 2 * 800e6)


def test_shot_noise():
    assert_f64(lb.shot_noise_power_a2(0.7e-3, B_REC), 2 * 1.602176634e-19 * 0.7e-3 * 800e6)
    assert_f64(lb.shot_noise_power_a2(1e-6, B_REC, 1.6e-19), 2 * 1.6e-19 * 1e-6 * 800e6)


def test_incoherent_snr():
    p_r = 2.078e-13
    signal = 0.7**2 * (2.078e-13) ** 2
    thermal = 0.7**2 * (2.4e-11) ** 2 * 800e6
    shot = 2 * 1.602176634e-19 * (0.7 * 2.078e-13 + 1e-9) * 800e6
    assert_f64(lb.incoherent_snr(RESP, p_r, NEP, B_REC, I_DARK), signal / (thermal + shot))
    # a stated shot-noise current replaces resp*P_r + I_dark (the thesis's I_incident = 1 uA)
    shot_stated = 2 * 1.6e-19 * 1e-6 * 800e6
    assert_f64(lb.incoherent_snr(RESP, p_r, NEP, B_REC, I_DARK, shot_current_a=1e-6, electron_charge_c=1.6e-19),
          signal / (thermal + shot_stated))


def test_coherent_snr():
    p_r = 2.078e-13
    thermal = 0.7**2 * (2.4e-11) ** 2 * 800e6
    shot = 2 * 1.602176634e-19 * (0.7 * (1e-3 + 2.078e-13) + 1e-9) * 800e6
    signal = 2 * 0.7**2 * 2.078e-13 * 1e-3
    assert_f64(lb.coherent_snr(RESP, p_r, P_LO, NEP, B_REC, I_DARK), signal / (thermal + shot))
    # eq. 3-19 as printed, with the thesis's stated 1 mA and q = 1.6e-19 C
    assert_f64(lb.coherent_snr(RESP, p_r, P_LO, NEP, B_REC, I_DARK, coherent_factor=1.0, shot_current_a=1e-3,
                          electron_charge_c=1.6e-19),
          0.7**2 * 2.078e-13 * 1e-3 / (thermal + 2 * 1.6e-19 * 1e-3 * 800e6))
    # polarisation enters the signal only
    assert_f64(lb.coherent_snr(RESP, p_r, P_LO, NEP, B_REC, I_DARK, polarization_angle_rad=math.pi / 2),
          signal * 0.5 / (thermal + shot))


def test_noise_psd_times_bandwidth_is_thermal_plus_shot():
    i_mean = 0.7 * (1e-3 + 2.078e-13) + 1e-9
    psd = lb.noise_psd_a2_hz(RESP, NEP, i_mean)
    assert_f64(psd, (0.7 * 2.4e-11) ** 2 + 2 * 1.602176634e-19 * i_mean)
    total = lb.thermal_noise_power_a2(RESP, NEP, B_REC) + lb.shot_noise_power_a2(i_mean, B_REC)
    assert_f64(psd * B_REC, float(total))


# ------------------------------------------------------------------ compression, integration, range


def test_compression_ratio():
    assert_f64(lb.compression_ratio(B_CHIRP, T_PULSE), 260e6 * 40e-6)  # 10400


def test_integration_gain():
    assert_f64(lb.integration_gain(10), 10.0)


def test_range_accuracy():
    snr = 10 ** 1.2
    assert_f64(lb.range_accuracy_m(B_CHIRP, snr), 299792458.0 / (2 * 260e6 * math.sqrt(2 * 10**1.2)))


def test_range_resolution():
    assert_f64(lb.range_resolution_m(B_CHIRP), 299792458.0 / (2 * 260e6))


def test_beat_frequency_and_range_round_trip():
    k = B_CHIRP / T_PULSE  # 6.5 MHz/us
    f_b = lb.beat_frequency_hz(600e3, k, 599.9e3)
    assert_f64(f_b, 2 * 6.5e12 * (600e3 - 599.9e3) / 299792458.0)  # 4.3 MHz
    assert_f64(lb.range_from_beat_m(f_b, k, 599.9e3), 600e3)
    assert_f64(lb.range_from_beat_m(4.3e6, k), 299792458.0 * 4.3e6 / (2 * 6.5e12))
    ranges = torch.linspace(599.91e3, 600.7e3, 101, dtype=torch.float64)
    back = lb.range_from_beat_m(lb.beat_frequency_hz(ranges, k, 599.9e3), k, 599.9e3)
    torch.testing.assert_close(back, ranges, rtol=1e-14, atol=1e-9)


# ------------------------------------------------------------------------------ CNR and image SNR


def test_photon_energy():
    assert_f64(lb.photon_energy_j(LAM), 6.62607015e-34 * 299792458.0 / 1319e-9)


def test_cnr_glint():
    eta_q, g_t, sigma, a_r, eps, alpha = 0.8, 7.323e12, 1.0, math.pi / 4, 0.3, 2e-7
    h_nu = 6.62607015e-34 * 299792458.0 / 1319e-9
    expected = (0.8 * 10e-3 / (h_nu * 800e6) * 7.323e12 / (4 * math.pi * 600e3**2)
                * 1.0 * (math.pi / 4) / (4 * math.pi * 600e3**2) * 0.3 * math.exp(-2 * 2e-7 * 600e3))
    assert_f64(lb.cnr_glint(eta_q, P_T, LAM, B_REC, g_t, sigma, a_r, R, eps, alpha), expected)


def test_cnr_speckle():
    eta_q, a_r, eps, alpha = 0.8, math.pi / 4, 0.3, 2e-7
    h_nu = 6.62607015e-34 * 299792458.0 / 1319e-9
    expected = (0.8 * 10e-3 / (h_nu * 800e6) * 0.5 * (math.pi / 4) / (math.pi * 600e3**2) * 0.3
                * math.exp(-2 * 2e-7 * 600e3))
    assert_f64(lb.cnr_speckle(eta_q, P_T, LAM, B_REC, RHO, a_r, R, eps, alpha), expected)


def test_image_snr():
    # eq. 2-9 by hand
    assert_f64(lb.image_snr(2.0, 1.0), (2.0 / 2) / (1 + 1 / 2.0 + 2.0 / (2 * 1.0)))  # 0.4
    assert_f64(lb.image_snr(3.0, 50.0), 1.5 / (1 + 1 / 3 + 3 / 100))
    assert_f64(lb.image_snr(3.0), 1.5 / (1 + 1 / 3))  # glint: SNR_sat = inf
    # glint (eq. 2-10): CNR/2 at large CNR
    for cnr in (1e4, 1e8):
        assert float(lb.image_snr(cnr)) / (cnr / 2) == pytest.approx(1.0, rel=2 / cnr)

def test_image_snr_speckle_saturates_at_one():
    # eq. 2-11: (c/2)/(1 + 1/c + c/2) = c^2/(c^2 + 2c + 2), rising monotonically towards 1
    c = torch.logspace(-2, 9, 500, dtype=torch.float64)
    s = lb.image_snr(c, 1.0)
    torch.testing.assert_close(s, c**2 / (c**2 + 2 * c + 2), rtol=1e-12, atol=0)
    assert torch.all(torch.diff(s) > 0) and torch.all(s < 1.0)
    assert float(lb.image_snr(1e9, 1.0)) == pytest.approx(1.0, rel=1e-8)


# --------------------------------------------------------------------- stretch-receiver output SNR


def test_sideband_fraction():
    assert_f64(lb.sideband_fraction(1.0), (1.0**2 / 4) / (1 + 1.0**2 / 2))  # 1/6
    assert_f64(lb.sideband_fraction(0.9, "field"), (0.9**2 / 4) / (1 + 0.9**2 / 2))
    with pytest.raises(ValueError, match="modulation"):
        lb.sideband_fraction(0.9, "phase")


def test_stretch_output_snr():
    snr_pd = 5.0e-4
    expected = 5.0e-4 * 800e6 * 40e-6 * ((1.0 / 4) / (1 + 1.0 / 2)) * 10
    assert_f64(lb.stretch_output_snr(snr_pd, B_REC, T_PULSE, 1.0, 10), expected)
    assert_f64(lb.stretch_output_snr(snr_pd, B_REC, T_PULSE, 0.9, 1, "intensity"),
               5.0e-4 * 800e6 * 40e-6 * float(lb.sideband_fraction(0.9, "intensity")))


def test_intensity_sideband_fraction_against_its_closed_forms():
    """Intensity modulation's field sqrt(1 + a*cos): at a = 1 it is sqrt(2)*|cos(theta/2)|, whose first
    harmonic is 4*sqrt(2)/(3*pi), a sideband 8/(9*pi**2) (the harmonics' 4096-point sum aliases its
    1/k**2 tail: 3e-7); for small a the series c1 = a/2 + 3*a**3/64 gives a**2/16*(1 + 3*a**2/16)."""
    assert float(lb.sideband_fraction(1.0, "intensity")) == pytest.approx(8 / (9 * math.pi**2), rel=1e-6)
    for a in (0.05, 0.1):
        assert float(lb.sideband_fraction(a, "intensity")) == pytest.approx(a**2 / 16 * (1 + 3 * a**2 / 16), rel=2e-5)
    from scipy.integrate import quad

    c1 = quad(lambda th: math.sqrt(1 + 0.9 * math.cos(th)) * math.cos(th), 0, 2 * math.pi)[0] / math.pi
    assert float(lb.sideband_fraction(0.9, "intensity")) == pytest.approx(c1**2 / 4, rel=1e-9)  # 0.98 dB above a**2/16


# ------------------------------------------------------------------------ physics: Lambertian target


@pytest.mark.parametrize("near_field", [True, False])
@pytest.mark.parametrize("k_a", [0.5, 0.61632, 1.0, 1.27, 2.0])
def test_extended_lambertian_power_does_not_depend_on_beam(k_a, near_field):
    """With the cone solid angle, G_t*A_ill = 4*pi^2*R^2 whatever the beam: the spot receives
    all of P_t, and a Lambertian target returns P_t*rho*A_r/(pi*R^2) of it."""
    theta_sq = lb.beamwidth_sq_rad2(D, R, LAM, k_a, near_field)
    gain = lb.transmitter_gain(lb.beam_solid_angle_sr(theta_sq, "cone"))
    sigma = lb.target_cross_section_m2(RHO, lb.illuminated_area_m2(R, theta_sq))
    a_r = lb.aperture_area_m2(D)
    p_r = lb.received_power_w(P_T, gain, sigma, R, a_r, G_A, ETA)
    textbook = 10e-3 * 0.5 * 10**2.3 * (math.pi * 1.0**2 / 4) * 0.3 / (math.pi * 600e3**2)
    assert_f64(p_r, textbook, rel=1e-12)
    # eq. 3-3 as written (theta_squared) puts only pi/4 of P_t on eq. 3-7's disc
    gain_thesis = lb.transmitter_gain(lb.beam_solid_angle_sr(theta_sq, "theta_squared"))
    p_thesis = lb.received_power_w(P_T, gain_thesis, sigma, R, a_r, G_A, ETA)
    assert_f64(p_thesis, textbook * math.pi / 4, rel=1e-12)


# ----------------------------------------------------------------------- broadcasting and dtypes


def test_sweep_of_ten_thousand_matches_scalar_loop():
    n = 10_000
    lo = torch.logspace(-6, -1, n, dtype=torch.float64)
    snr = lb.coherent_snr(RESP, 2.078e-13, lo, NEP, B_REC, I_DARK)
    assert snr.shape == (n,) and snr.dtype == torch.float64
    ranges = torch.linspace(1e3, 1e6, n, dtype=torch.float64)
    p_r = lb.received_power_w(P_T, 3.5e12, 2.5, ranges, math.pi / 4, G_A, ETA, 1e-7)
    assert p_r.shape == (n,) and p_r.dtype == torch.float64
    for i in (0, 1, 1234, 5000, n - 1):
        scalar_lo = float(lo[i])
        assert float(snr[i]) == pytest.approx(
            float(lb.coherent_snr(RESP, 2.078e-13, scalar_lo, NEP, B_REC, I_DARK)), rel=1e-14)
        scalar_r = float(ranges[i])
        assert float(p_r[i]) == pytest.approx(
            float(lb.received_power_w(P_T, 3.5e12, 2.5, scalar_r, math.pi / 4, G_A, ETA, 1e-7)), rel=1e-14)


def test_outer_product_broadcasting():
    b = torch.linspace(100e6, 1e9, 50, dtype=torch.float64)[:, None]
    snr = torch.logspace(1, 4, 30, dtype=torch.float64)[None, :]
    sigma = lb.range_accuracy_m(b, snr)
    assert sigma.shape == (50, 30)
    assert float(sigma[7, 11]) == pytest.approx(
        299792458.0 / (2 * float(b[7, 0]) * math.sqrt(2 * float(snr[0, 11]))), rel=1e-14)


# one call per function, its first argument swept (the others Python numbers)
SWEEPS = [
    (lb.aperture_area_m2, ()),
    (lb.near_field_limit_m, (LAM,)),
    (lb.beamwidth_sq_rad2, (R, LAM)),
    (lambda th: lb.beam_solid_angle_sr(th, "cone"), ()),
    (lambda th: lb.beam_solid_angle_sr(th, "theta_squared"), ()),
    (lb.transmitter_gain, ()),
    (lb.illuminated_area_m2, (1e-12,)),
    (lb.target_cross_section_m2, (0.5,)),
    (lb.received_power_w, (7e12, 1.0, R, 0.785, G_A, ETA, 1e-7)),
    (lb.photocurrent_a, (1e-3,)),
    (lb.direct_signal_power_a2, (1e-13,)),
    (lb.coherent_signal_power_a2, (1e-13, P_LO, 0.1)),
    (lb.thermal_noise_power_a2, (NEP, B_REC)),
    (lb.shot_noise_power_a2, (B_REC,)),
    (lb.incoherent_snr, (1e-13, NEP, B_REC, I_DARK)),
    (lb.coherent_snr, (1e-13, P_LO, NEP, B_REC, I_DARK)),
    (lb.noise_psd_a2_hz, (NEP, 1e-3)),
    (lb.compression_ratio, (T_PULSE,)),
    (lb.integration_gain, ()),
    (lb.range_accuracy_m, (100.0,)),
    (lb.range_resolution_m, ()),
    (lb.beat_frequency_hz, (6.5e12, 599.9e3)),
    (lb.range_from_beat_m, (6.5e12, 599.9e3)),
    (lb.photon_energy_j, ()),
    (lb.cnr_glint, (10e-3, LAM, B_REC, 7e12, 1.0, 0.785, R, 0.3, 1e-7)),
    (lb.cnr_speckle, (10e-3, LAM, B_REC, 0.5, 0.785, R, 0.3, 1e-7)),
    (lb.image_snr, (1.0,)),
    (lb.sideband_fraction, ()),
    (lb.stretch_output_snr, (B_REC, T_PULSE, 1.0, 10)),
]


@pytest.mark.parametrize("fn,rest", SWEEPS, ids=lambda v: getattr(v, "__name__", None) if callable(v) else "")
def test_dtype_rules(fn, rest):
    x64 = torch.linspace(0.5, 0.9, 7, dtype=torch.float64)
    out64 = fn(x64, *rest)
    assert out64.dtype == torch.float64 and out64.shape == (7,)
    out32 = fn(x64.to(torch.float32), *rest)
    assert out32.dtype == torch.float32 and out32.shape == (7,)
    torch.testing.assert_close(out32.double(), out64, rtol=1e-5, atol=0)
    scalar = fn(0.7, *rest)  # Python floats -> a float64 tensor
    assert isinstance(scalar, torch.Tensor) and scalar.dtype == torch.float64
    assert float(scalar) == pytest.approx(float(fn(torch.tensor([0.7], dtype=torch.float64), *rest)[0]),
                                          rel=1e-15)
