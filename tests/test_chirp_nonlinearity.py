"""The chirp nonlinearity (docs/physics.md, section 6): the frequency error's phase, the Bessel
sidebands of a sinusoidal error with and without the reference-chirp correction (noise-free, I/Q
receiver), the correction's recovery of a polynomial bow's sidelobes, the default's bitwise
identity, the levels that refuse it, and auto's choice."""

from __future__ import annotations

import cmath
import math

import pytest
import torch
from scipy.special import jv

from torchladar.app import compose
from torchladar.config import ConfigError
from torchladar.constants import SPEED_OF_LIGHT_M_S
from torchladar.experiments.chirp_nonlinearity import interpolated, lobe_metrics
from torchladar.levels.auto import uncovered_options
from torchladar.simulator import Simulator
from torchladar.validation import validate
from torchladar.waveform import ChirpNonlinearity, chirp_nonlinearity, chirp_phase_cycles

B = 260e6
GATE_M = 0.001
#: the beat on bin 26 of the range window: delay tau = 26/B past the gate (the scene 15 m out)
TAU_S = 26 / B
RANGE_M = GATE_M + SPEED_OF_LIGHT_M_S * TAU_S / 2
#: noise-free, one pulse, a weak return (the direct-detection term 1e-4.5 of the heterodyne term's)
QUIET = ["sim.thermal_noise=false", "sim.shot_noise=false", "sim.trials=1", "sim.pulses=1", "sim.plots=false",
         "sim.dtype=float64", "scene.input_power_dbm=-60", f"scene.gate_m={GATE_M}", f"scene.range_m={RANGE_M!r}"]
SHORT = ["system.pulse_length_s=4e-6", "system.pri_s=1e-5"]


def spectrum(*overrides: str) -> torch.Tensor:
    out = Simulator.from_config(compose(QUIET + list(overrides))).run(progress=False)
    return out.spectrum.reshape(-1)


def sinusoidal(peak_hz: float, period_s: float, corrected: bool) -> list[str]:
    return ["system.chirp_nonlinearity_model=sinusoidal", f"system.chirp_nonlinearity_hz={peak_hz!r}",
            f"system.chirp_nonlinearity_period_s={period_s!r}", f"system.reference_correction={str(corrected).lower()}"]


def beta_of(peak_hz: float, period_s: float, corrected: bool) -> float:
    """The phase-modulation index of the dechirped tone: ``A*P`` against an ideal linear reference
    (the beat carries ``-2*pi*E(t - tau)``), ``2*A*P*sin(pi*tau/P)`` corrected (``2*pi*(E(t) - E(t - tau))``)."""
    return 2 * peak_hz * period_s * math.sin(math.pi * TAU_S / period_s) if corrected else peak_hz * period_s


# ------------------------------------------------------------------------------ the waveform


@pytest.mark.parametrize("model, order", [("polynomial", 2), ("polynomial", 3), ("sinusoidal", 2)])
def test_the_phase_is_the_integral_of_the_frequency_error(model, order):
    e = ChirpNonlinearity(model, 1e6, 40e-6, order=order, period_s=7e-6)
    t = torch.linspace(0, 40e-6, 40001, dtype=torch.float64)
    df = e.error_hz(t)
    trapezoid = torch.cat([torch.zeros(1, dtype=torch.float64),
                           torch.cumsum((df[1:] + df[:-1]) / 2 * (t[1] - t[0]), 0)])
    assert torch.allclose(e.phase_cycles(t), trapezoid, atol=1e-6)
    assert float(df.abs().max()) == pytest.approx(1e6, rel=1e-6)  # the peak error is A
    if model == "polynomial":  # Legendre: no mean, no linear part (no offset, no rate error)
        u = 2 * t / 40e-6 - 1
        assert abs(float(df.mean())) < 1e2 and abs(float((df * u).mean())) < 1e2


def test_a_zero_or_absent_error_leaves_the_phase_bitwise_unchanged():
    t = torch.linspace(0, 4e-6, 1001, dtype=torch.float64)
    base = chirp_phase_cycles(t, 100e6, 6.5e13, 0.3)
    assert torch.equal(chirp_phase_cycles(t, 100e6, 6.5e13, 0.3, None), base)
    cfg = compose(["system.chirp_nonlinearity_model=polynomial", "system.chirp_nonlinearity_hz=0"])
    assert chirp_nonlinearity(cfg.system) is None


# ------------------------------------------------------------------------------ Bessel sidebands


@pytest.mark.parametrize("beta, corrected", [(0.5, False), (1.0, False), (0.5, True), (1.2, True)])
def test_a_sinusoidal_error_puts_bessel_sidebands_at_one_over_p(beta, corrected):
    """40 us pulse (the truncation's leakage tau/T = 0.25 %), P = T/8: sidebands 8 bins off the beat,
    their level J_1(beta)/J_0(beta) of the peak's, the peak J_0(beta) of the linear chirp's."""
    period = 40e-6 / 8
    peak_hz = beta / (2 * period * math.sin(math.pi * TAU_S / period)) if corrected else beta / period
    assert beta_of(peak_hz, period, corrected) == pytest.approx(beta)
    lin = spectrum("receiver=iq", "sim.fidelity=baseband").abs()
    y = spectrum("receiver=iq", "sim.fidelity=baseband", *sinusoidal(peak_hz, period, corrected)).abs()
    k = int(lin.argmax())
    assert k == 25  # bin 26
    floor = float(torch.cat([lin[:k - 1], lin[k + 2:]]).max() / lin[k])  # the linear chirp's leakage
    assert floor < 0.003
    for side in (k - 8, k + 8):
        assert float(y[side] / y[k]) == pytest.approx(abs(jv(1, beta) / jv(0, beta)), abs=4 * floor)
    assert float(y[k] / lin[k]) == pytest.approx(abs(jv(0, beta)), abs=2 * floor)


@pytest.mark.parametrize("level", ["baseband", "if"])
@pytest.mark.parametrize("beta, corrected", [(0.7, False), (0.9, True)])
def test_the_phase_modulated_spectrum_is_the_bessel_sum_of_the_linear_one(level, beta, corrected):
    """4 us pulse, P = T/4: ``Y[k] = sum_n c_n*Y_lin[k - 4n]``, ``c_n = exp(-j*beta)*j**n*J_n(beta)*
    exp(-j*2*pi*n*tau/P)`` uncorrected (``exp(j*beta*cos(2*pi*(t - tau)/P))``), ``J_n(beta)*
    exp(-j*pi*n*tau/P)`` corrected (``exp(j*beta*sin(2*pi*(t - tau/2)/P))``): complex, phase included."""
    period, m = 1e-6, 4
    peak_hz = beta / (2 * period * math.sin(math.pi * TAU_S / period)) if corrected else beta / period
    lin = spectrum("receiver=iq", f"sim.fidelity={level}", *SHORT)
    y = spectrum("receiver=iq", f"sim.fidelity={level}", *SHORT, *sinusoidal(peak_hz, period, corrected))
    pred = torch.zeros_like(lin)
    for n in range(-10, 11):
        if corrected:
            c = jv(n, beta) * cmath.exp(-1j * n * math.pi * TAU_S / period)
        else:
            c = cmath.exp(-1j * beta) * 1j ** n * jv(n, beta) * cmath.exp(-2j * n * math.pi * TAU_S / period)
        shifted = torch.zeros_like(lin)
        s = n * m
        if abs(s) < lin.numel():
            if s >= 0:
                shifted[s:] = lin[:lin.numel() - s]
            else:
                shifted[:s] = lin[-s:]
        pred += c * shifted
    k = int(lin.abs().argmax())
    near = slice(k - 2 * m, k + 2 * m + 1)  # the peak and two sidebands each side
    assert float((y[near] - pred[near]).abs().max() / lin.abs().max()) < 2e-3


# ------------------------------------------------------------------------------ the correction


def test_the_reference_correction_recovers_the_sidelobes_and_the_width():
    """A 1 MHz quadratic bow on the 4 us chirp: uncorrected, its peak sidelobe rises by 11 dB, the
    peak widens by a third and moves a bin; corrected (residual phase 2*pi*tau*df = 0.63 rad at
    most), the sidelobe is back within 2 dB of the linear chirp's, the width within 0.03 bins."""
    bow = ["system.chirp_nonlinearity_model=polynomial", "system.chirp_nonlinearity_hz=1e6",
           "system.chirp_nonlinearity_order=2"]
    metrics = {}
    for name, extra in [("linear", []), ("nonlinear", bow), ("corrected", bow + ["system.reference_correction=true"])]:
        y = spectrum("receiver=iq", "sim.fidelity=baseband", *SHORT, "scene.range_m=15.13", *extra)
        metrics[name] = lobe_metrics(*interpolated(y, 1))
    lin, bad, fixed = metrics["linear"], metrics["nonlinear"], metrics["corrected"]
    assert lin["psl_db"] == pytest.approx(-13.26, abs=0.6)  # the rectangular window's sinc
    assert bad["psl_db"] > lin["psl_db"] + 5 and bad["width_3db_bins"] > 1.2 * lin["width_3db_bins"]
    assert abs(bad["peak_bin"] - lin["peak_bin"]) > 0.5
    assert abs(fixed["psl_db"] - lin["psl_db"]) < 2.0 and fixed["psl_db"] < bad["psl_db"] - 8
    assert abs(fixed["width_3db_bins"] - lin["width_3db_bins"]) < 0.03
    assert fixed["peak_bin"] == lin["peak_bin"]


def test_the_reference_correction_alone_changes_nothing():
    base = spectrum("receiver=iq", "sim.fidelity=if", *SHORT)
    assert torch.equal(spectrum("receiver=iq", "sim.fidelity=if", *SHORT, "system.reference_correction=true"), base)


# ------------------------------------------------------------------------------ bitwise default


@pytest.mark.parametrize("level, receiver", [("passband", "envelope"), ("if", "iq"), ("baseband", "envelope")])
def test_a_zero_amplitude_error_is_bitwise_the_linear_chirp(level, receiver):
    args = ["receiver=" + receiver, f"sim.fidelity={level}", *SHORT, "scene.range_m=15.13"]
    base = spectrum(*args)
    for model in ("polynomial", "sinusoidal"):
        zero = spectrum(*args, f"system.chirp_nonlinearity_model={model}", "system.chirp_nonlinearity_hz=0",
                        "system.reference_correction=true")
        assert torch.equal(zero, base)
    assert not torch.equal(spectrum(*args, "system.chirp_nonlinearity_model=polynomial"), base)


# ------------------------------------------------------------------------------ refusals and auto


@pytest.mark.parametrize("level, receiver", [("beat", "iq"), ("beat", "envelope"), ("budget", "iq"),
                                             ("rician", "envelope")])
def test_the_levels_that_assume_a_linear_chirp_refuse_it_by_name(level, receiver):
    cfg = compose(QUIET + SHORT + [f"receiver={receiver}", f"sim.fidelity={level}",
                                   "system.chirp_nonlinearity_model=sinusoidal"])
    validate(cfg)
    with pytest.raises(ConfigError, match=rf"^system.chirp_nonlinearity_model = 'sinusoidal' is invalid for "
                                          rf"sim.fidelity = '{level}': .*use passband, if or baseband"):
        Simulator.from_config(cfg)


@pytest.mark.parametrize("receiver, linear_choice", [("iq", "budget"), ("envelope", "rician")])
def test_auto_picks_a_sampled_level_for_a_nonlinear_chirp(receiver, linear_choice):
    base = ["sim.fidelity=auto", f"receiver={receiver}", "sim.trials=1", "sim.pulses=1", "sim.plots=false"]
    assert Simulator.from_config(compose(base)).fidelity == linear_choice
    for extra in (["system.chirp_nonlinearity_model=polynomial"],
                  ["system.chirp_nonlinearity_model=sinusoidal", "system.reference_correction=true"]):
        cfg = compose(base + extra)
        assert "system.chirp_nonlinearity_model" in uncovered_options(cfg)  # the calibration's chirp is linear
        assert Simulator.from_config(cfg).fidelity in ("baseband", "if", "passband")
    # the error's own keys, and the correction, are inert while the model is none
    assert uncovered_options(compose(base + ["system.chirp_nonlinearity_hz=3e6", "system.reference_correction=true",
                                             "system.chirp_nonlinearity_period_s=2e-6"])) == []
