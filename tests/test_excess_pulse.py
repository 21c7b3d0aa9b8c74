"""A pulse longer than the processed window (``system.processing_window_s`` < ``system.pulse_length_s``;
docs/physics.md, section 11) against its closed forms: no straddle loss while the return covers the
window, the bins ``1/T_w`` apart (the resolution ``c/(2|k|*T_w)``), the output SNR of the window's energy,
the configuration checks and the levels that refuse it."""

from __future__ import annotations

import math

import pytest

from torchladar.app import compose
from torchladar.config import ConfigError, targets_override
from torchladar.constants import SPEED_OF_LIGHT_M_S as C
from torchladar.levels.auto import choose, uncovered_options
from torchladar.simulator import Simulator
from torchladar.validation import validate, validate_run

T, TW = 8e-6, 4e-6  # an 8 us pulse, a 4 us window: k = 3.25e13 Hz/s, the window's 42 bins of 250 kHz
K_HZ_S = 260e6 / T
SHORT = [f"system.pulse_length_s={T}", "system.pri_s=2e-5", "scene.gate_m=0", "scene.range_m=20.0", "sim.plots=false",
         "receiver=iq"]
WINDOW = [f"system.processing_window_s={TW}"]
QUIET = ["sim.thermal_noise=false", "sim.shot_noise=false", "sim.trials=1", "sim.pulses=1", "sim.dtype=float64",
         "scene.input_power_dbm=-70"]


def make(*overrides: str):
    return compose(SHORT + list(overrides))


def on_bin_m(bins: float, window_s: float) -> float:
    """The range whose beat is ``bins`` bins of ``1/window_s`` beyond the gate at 0."""
    return bins / window_s * C / (2 * K_HZ_S)


def peak(*overrides: str) -> float:
    return float(Simulator.from_config(make(*overrides)).run(progress=False).spectrum.abs().max())


@pytest.mark.parametrize("fidelity", ["baseband", "if"])
def test_no_straddle_while_the_pulse_covers_the_window(fidelity):
    """The window is the reference's last T_w, from T - T_w after the gate: the beat's peak is A*min(1, (T - dtau)/T_w)
    of a full window's, constant with a window shorter than the pulse over 0 <= dtau <= T - T_w, and
    (1 - dtau/T) with the window the whole pulse (to 1e-4: the chain's other terms leak a few 1e-5 into a bin)."""
    for window, extra in ((TW, WINDOW), (T, [])):
        near, far = (on_bin_m(b, window) for b in ((4, 36) if window == TW else (8, 72)))
        ratio = peak(*QUIET, *extra, f"sim.fidelity={fidelity}", f"scene.range_m={far!r}") / peak(
            *QUIET, *extra, f"sim.fidelity={fidelity}", f"scene.range_m={near!r}")
        overlap = lambda r: min(1.0, (T - 2 * r / C) / window)  # noqa: E731
        assert ratio == pytest.approx(overlap(far) / overlap(near), rel=1e-4)
    assert overlap(far) < 0.99  # the whole pulse's window loses (the straddle this buys back)


def _maxima(spec) -> int:
    p = spec.abs().reshape(-1)
    return int(((p[1:-1] > p[:-2]) & (p[1:-1] > p[2:]) & (p[1:-1] > 0.25 * p.max())).sum())


@pytest.mark.parametrize("cells,peaks", [(2.0, 2), (0.5, 1)])
def test_resolution_of_the_window(cells, peaks):
    """The window processes the bandwidth |k|*T_w: its bins are 1/T_w apart, c/(2|k|*T_w) in range (twice the
    whole pulse's c/(2B) here): two targets 2 such cells apart are two peaks, half a cell one."""
    cell = C / (2 * K_HZ_S * TW)
    r1 = on_bin_m(15, TW)
    targets = targets_override(dict(range_m=r1, input_power_dbm=-70),
                               dict(range_m=r1 + cells * cell, input_power_dbm=-70, phase_rad=1.5708))
    out = Simulator.from_config(make(*QUIET, *WINDOW, "sim.fidelity=baseband", targets)).run(progress=False)
    assert _maxima(out.spectrum) == peaks
    assert cell == pytest.approx(2 * C / (2 * 260e6))


def test_snr_is_the_windows_energy():
    """The output SNR is the processed energy over the noise PSD: the window T_w of a full return against the
    whole pulse's T*(1 - dtau/T)**2, within the Monte Carlo intervals (2000 trials)."""
    r = on_bin_m(20, TW)
    common = ["sim.fidelity=baseband", "sim.trials=2000", "sim.pulses=1", "scene.input_power_dbm=-95",
              f"scene.range_m={r!r}", "system=thesis_simulation"]
    short = Simulator.from_config(make(*common, *WINDOW)).run(progress=False).results
    whole = Simulator.from_config(make(*common)).run(progress=False).results
    dtau = 2 * r / C
    expected = 10 * math.log10(TW / (T * (1 - dtau / T) ** 2))
    half = sum((x["output_snr_db_ci95"][1] - x["output_snr_db_ci95"][0]) / 2 for x in (short, whole))
    assert abs(short["output_snr_db"] - whole["output_snr_db"] - expected) < half


def test_configuration_checks():
    """The window is null or in (0, T]; FMCW processes whole sweeps."""
    validate(make(*WINDOW))
    validate(make(f"system.processing_window_s={T}"))
    for bad in (["system.processing_window_s=1e-5"], ["system.processing_window_s=0"],
                [*WINDOW, "system.waveform=fmcw", f"system.pri_s={T}"]):
        with pytest.raises(ConfigError, match=r"system\.processing_window_s"):
            validate(make(*bad))


@pytest.mark.parametrize("fidelity,extra", [("beat", []), ("budget", []), ("rician", ["receiver=envelope"]),
                                            ("baseband", ["impairments.laser_linewidth_hz=1e4"]),
                                            ("baseband", ["receiver.adc_bits=8"])])
def test_refused_by_name(fidelity, extra):
    with pytest.raises(ConfigError, match=r"system\.processing_window_s"):
        validate_run(make(*WINDOW, *extra, f"sim.fidelity={fidelity}"), fidelity)


def test_auto_runs_a_sampled_level():
    assert "system.processing_window_s" in uncovered_options(make(*WINDOW))
    assert "system.processing_window_s" not in uncovered_options(make())
    assert choose(make(*WINDOW), [1e-10])[0] == "baseband"
    assert choose(make(*WINDOW, "receiver=envelope"), [1e-10])[0] == "baseband"


@pytest.mark.parametrize("bins", [9.3, 27.6])
def test_the_soft_range_reads_the_windows_bins(bins):
    """torchladar.differentiable.soft_range_m reads the processed window's bins of 1/T_w, not the
    pulse's 1/T (which would put a target 27.6 bins out at half its range offset)."""
    import torch

    from torchladar.differentiable import build_level, soft_range_m

    r = on_bin_m(bins, TW)
    level = build_level(make(*QUIET, *WINDOW, "sim.fidelity=baseband"), torch.tensor([r], dtype=torch.float64),
                        1e-10)
    y, _ = level.run_chunk(range(0, 1))
    assert float(soft_range_m(y, level, temperature=0.05)) == pytest.approx(r, abs=0.01 * C / (2 * 260e6))
