"""FMCW (``system.waveform = fmcw``, ``system.sweep``; docs/physics.md, section 10) against its closed
forms: the sweeps back to back, the beat frequency ``f_b = |k|*2R/c`` and the resolution ``c/(2B)`` of a
gate at the transmitter, a triangle's Doppler from its up and down halves, the previous sweep's tail
(present in the exact levels, beating at ``B - |k|*dtau``, outside the range window), the SNR at equal
average power, the configuration checks and auto's coverage."""

from __future__ import annotations

import math

import pytest
import torch

from torchladar.app import compose
from torchladar.config import ConfigError, targets_override
from torchladar.constants import SPEED_OF_LIGHT_M_S as C
from torchladar.levels.auto import choose, uncovered_options
from torchladar.levels.common import Setup
from torchladar.simulator import Simulator
from torchladar.validation import validate, validate_run
from torchladar.waveform import chirp

from tools.targets_numbers import on_bin_range_m

T = 4e-6  # a 4 us sweep: k = 6.5e13 Hz/s, 42 window bins, the FMCW window c*f_LPF2/(2k) = 24.7 m deep
#: a gate at the transmitter (the reference is the transmitted sweep itself)
SHORT = [f"system.pulse_length_s={T}", "scene.gate_m=0", "scene.range_m=15.13", "sim.plots=false"]
FMCW = ["system.waveform=fmcw", f"system.pri_s={T}"]
PULSED = ["system.pri_s=1e-5"]
TRIANGLE = FMCW + ["system.sweep=triangle", "system.chirp_direction=up_down"]
QUIET = ["sim.thermal_noise=false", "sim.shot_noise=false", "sim.trials=1", "sim.pulses=1", "sim.dtype=float64",
         "scene.input_power_dbm=-70"]
RESOLUTION_M = C / (2 * 260e6)  # c/(2B)


def make(*overrides: str):
    return compose(SHORT + list(overrides))


def setup_of(cfg, direction=None) -> Setup:
    sim = Simulator.from_config(cfg)
    return Setup(sim.config, sim.scene, torch.device("cpu"), torch.float64, direction=direction)


def run(cfg):
    return Simulator.from_config(cfg).run(progress=False)


def test_sweeps_back_to_back():
    """In its own window FMCW's chirp is the thesis's pulse bitwise (and the thesis's pulse, the
    default, is waveform.chirp itself); before it, the previous sweep: a sawtooth's the same chirp
    T earlier, a triangle's the other direction's."""
    t = torch.linspace(-T, T, 4001, dtype=torch.float64)[:-1]
    now, before = t >= 0, t < 0
    pulsed = setup_of(make(*PULSED))
    s = pulsed.system
    ref = chirp(t, s.chirp_start_hz, pulsed.chirp_rate_hz_s, T, s.chirp_phase_rad)
    assert torch.equal(pulsed.transmitted_chirp(t), ref)  # the default: bitwise the chirp it was
    saw = setup_of(make(*FMCW)).transmitted_chirp(t)
    assert torch.equal(saw[now], ref[now])
    assert torch.allclose(saw[before], chirp(t[before] + T, s.chirp_start_hz, pulsed.chirp_rate_hz_s, T), atol=1e-9)
    tri = make(*TRIANGLE)
    up, down = setup_of(tri, "up"), setup_of(tri, "down")
    assert torch.equal(up.transmitted_chirp(t)[now], ref[now])
    assert torch.allclose(up.transmitted_chirp(t)[before], chirp(t[before] + T, *down.sweep, T), atol=1e-9)
    assert torch.allclose(down.transmitted_chirp(t)[before], chirp(t[before] + T, *up.sweep, T), atol=1e-9)
    assert torch.equal(down.transmitted_chirp(t)[now], chirp(t[now], *down.sweep, T))


@pytest.mark.parametrize("fidelity,detector", [("baseband", "iq"), ("if", "envelope"), ("beat", "iq")])
@pytest.mark.parametrize("bins", [11.0, 23.5])
def test_beat_frequency(fidelity, detector, bins):
    """A gate at the transmitter: the beat is f_b = |k|*2R/c, so the peak sits in bin round(f_b*T) and the
    range read-out is R within a small fraction of the resolution c/(2B)."""
    cfg = make(*FMCW, *QUIET, f"receiver={detector}", f"sim.fidelity={fidelity}")
    r = on_bin_range_m(cfg, bins)
    cfg = make(*FMCW, *QUIET, f"receiver={detector}", f"sim.fidelity={fidelity}", f"scene.range_m={r!r}",
               "receiver.estimator=zoom")
    out = run(cfg)
    f_b = 260e6 / T * 2 * r / C
    peak = int(out.spectrum.abs().reshape(-1).argmax()) + 1  # window bins 1..K
    assert abs(peak - f_b * T) <= 0.5
    assert abs(out.results["range_bias_m"]) < 0.02 * RESOLUTION_M


def _maxima(spec: torch.Tensor) -> int:
    p = spec.abs().reshape(-1)
    inner = (p[1:-1] > p[:-2]) & (p[1:-1] > p[2:]) & (p[1:-1] > 0.25 * p.max())
    return int(inner.sum())


@pytest.mark.parametrize("separation_cells,peaks", [(2.0, 2), (0.5, 1)])
def test_resolution(separation_cells, peaks):
    """Two equal targets (in quadrature) c/(2B) apart are one bin apart: 2 cells apart they are two
    peaks, half a cell apart one (the Rayleigh resolution c/(2B), as the thesis's pulse)."""
    base = make(*FMCW, *QUIET, "receiver=iq", "sim.fidelity=baseband")
    r1 = on_bin_range_m(base, 15.0)
    r2 = r1 + separation_cells * RESOLUTION_M
    targets = targets_override(dict(range_m=r1, input_power_dbm=-70, phase_rad=0.0),
                               dict(range_m=r2, input_power_dbm=-70, phase_rad=1.5708))
    out = run(make(*FMCW, *QUIET, "receiver=iq", "sim.fidelity=baseband", targets))
    assert _maxima(out.spectrum) == peaks


@pytest.mark.parametrize("fidelity", ["baseband", "if"])
def test_triangle_doppler(fidelity):
    """A triangle's up half beats at f_b + f_D and its down half (mirrored) at f_b - f_D: half their
    difference is f_D = -2v/lambda (eq. 2-5), and their mean the range, Doppler-free."""
    v = -1.0  # approaching at 1 m/s: f_D = +1.52 MHz, six bins of 1/T
    cfg = make(*TRIANGLE, *QUIET, "sim.pulses=2", "receiver=iq", f"sim.fidelity={fidelity}",
               f"impairments.target_velocity_m_s={v}", "receiver.estimator=zoom", "scene.range_m=15.0")
    res = run(cfg).results
    f_d = -2 * v / cfg.system.wavelength_m
    assert res["doppler_true_hz"] == pytest.approx(f_d)
    assert abs(res["doppler_estimate_hz"] - f_d) < 0.01 * f_d
    assert abs(res["range_bias_m"]) < 0.02 * RESOLUTION_M


def _tap(cfg, name):
    return run(cfg).taps[name].reshape(-1).to(torch.complex128)


@pytest.mark.parametrize("fidelity,detector", [("if", "iq"), ("if", "envelope"), ("passband", "envelope")])
def test_previous_sweep_tail(fidelity, detector):
    """The exact levels carry the previous sweep's tail (t < dtau): FMCW's dechirped signal less the
    thesis pulse's is a burst at |B - |k|*dtau| (within a bin); in the range window what is left of it
    is its leakage, at most sum over its terms of 1/(pi*D*(T - dtau)) of the beat's peak, each term's D
    its distance from the window (the difference at B - |k|*dtau, the sum above 2*f0), times 2 for a
    real signal's images."""
    common = [*QUIET, f"receiver={detector}", f"sim.fidelity={fidelity}", "scene.range_m=20.0",
              "sim.taps=[mult,presum_fft]"]
    fm, pu = make(*FMCW, *common), make(*PULSED, *common)
    sim = Simulator.from_config(fm)
    k, dtau = 260e6 / T, 2 * 20.0 / C
    diff = _tap(fm, "mult") - _tap(pu, "mult")
    n = diff.numel()
    f = torch.fft.fftfreq(n, T / n)
    f_peak = float(f[int(torch.fft.fft(diff).abs().argmax())].abs())
    assert abs(f_peak - (260e6 - k * dtau)) <= 1 / T
    window = _tap(fm, "presum_fft") - _tap(pu, "presum_fft")
    peak = float(_tap(pu, "presum_fft").abs().max())
    s = sim.config.system
    d_diff, d_sum = 260e6 - k * dtau - s.lpf2_hz, 2 * s.chirp_start_hz - s.lpf2_hz
    bound = 2 * (1 / d_diff + 1 / d_sum) / (math.pi * (T - dtau))
    assert 0 < float(window.abs().max()) / peak < bound


@pytest.mark.parametrize("power,ratio_db", [("peak", 10 * math.log10(2.5)), ("sideband", 0.0)])
def test_snr_at_equal_average_power(power, ratio_db):
    """Over one dwell (4 pulses of PRI 10 us, 10 sweeps of 4 us) the output SNR is the energy on the target:
    at the same peak power FMCW's is PRI/T = 2.5 times the pulses' (+3.98 dB); at the same mean sideband power
    (the FMCW return x T/PRI) the same (0 dB), within the Monte Carlo intervals."""
    common = ["receiver=iq", "sim.fidelity=beat", "sim.trials=4000", "system=thesis_simulation"]
    p_dbm = -94.0  # an output SNR near 10 dB
    pulsed = run(make(*PULSED, *common, "sim.pulses=4", f"scene.input_power_dbm={p_dbm}")).results
    fm_dbm = p_dbm if power == "peak" else p_dbm + 10 * math.log10(0.4)
    fm = run(make(*FMCW, *common, "sim.pulses=10", f"scene.input_power_dbm={fm_dbm}")).results
    diff = fm["output_snr_db"] - pulsed["output_snr_db"]
    half = sum((r["output_snr_db_ci95"][1] - r["output_snr_db_ci95"][0]) / 2 for r in (fm, pulsed))
    assert abs(diff - ratio_db) < half


def test_configuration_checks():
    """FMCW's keys are checked by name: the sweeps back to back, a triangle the up/down pair."""
    validate(make(*FMCW))
    validate(make(*TRIANGLE))
    for bad, key in [(["system.waveform=fmcw"], "system.pri_s"),
                     (["system.waveform=cw"], "system.waveform"),
                     ([*FMCW, "system.sweep=sine"], "system.sweep"),
                     (["system.sweep=triangle"], "system.sweep"),
                     ([*FMCW, "system.sweep=triangle"], "system.chirp_direction"),
                     ([*FMCW, "system.chirp_direction=up_down"], "system.chirp_direction")]:
        with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
            validate(make(*bad))


@pytest.mark.parametrize("overrides,fidelity", [(FMCW, "rician"), (TRIANGLE, "beat"), (TRIANGLE, "rician")])
def test_levels_refuse_by_name(overrides, fidelity):
    """rician's noise profile is the thesis pulse's; a triangle's turnaround is in the sampled chains only."""
    cfg = make(*overrides, "sim.pulses=2", f"sim.fidelity={fidelity}")
    with pytest.raises(ConfigError, match="fmcw|FMCW"):
        validate_run(cfg, fidelity)


def test_auto_knows_fmcw():
    """system.waveform is off the calibration grid (system.sweep is inert without it); auto runs a level that
    models FMCW: a sawtooth's budget (closed form) for the I/Q receiver, baseband for the envelope receiver and a triangle."""
    assert "system.sweep" not in uncovered_options(make())
    assert "system.waveform" in uncovered_options(make(*FMCW))
    p = [1e-10]
    assert choose(make(*FMCW, "receiver=iq"), p)[0] == "budget"
    assert choose(make(*FMCW, "receiver=envelope"), p)[0] == "baseband"
    assert choose(make(*TRIANGLE, "receiver=iq", "sim.pulses=2"), p)[0] == "baseband"


def test_triangle_turnaround():
    """A triangle's previous sweep runs the other way: its tail beats at |k|*(dtau - 2t), a burst chirped at
    2|k| through the window below the beat, each bin at 1/(sqrt(2|k|)*(T - dtau)) of the beat's peak by
    stationary phase (-43.0 dB for the experiment's 40 us sweep and 150 m); within 1 dB (the Fresnel ripple)."""
    from torchladar.experiments import fmcw

    cfg = compose(["experiment=fmcw"])
    tri = fmcw.triangle(cfg, 0.0)
    assert tri["doppler_estimate_hz"] == pytest.approx(0.0, abs=1e3)
    for level in tri["turnaround_db"]:
        assert abs(level - tri["turnaround_derived_db"]) < 1.0
