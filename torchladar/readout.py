"""A run's figures of merit: from the integrated range spectra to the ``simulation`` results.

Output SNR, detection and range error per chirp direction (:mod:`torchladar.estimation`), the
facts of the run (fidelity and why, shapes, device, noise PSD, the plan), and :class:`Outcome`,
what :meth:`Simulator.run <torchladar.simulator.Simulator.run>` returns.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import torch

from torchladar.budget import beat_frequency_hz
from torchladar.constants import SPEED_OF_LIGHT_M_S
from torchladar.directions import Direction, combined_estimate, up_down_results
from torchladar.estimation import detect, estimate_range_m, output_snr
from torchladar.impairments import detect_noncoherent
from torchladar.levels.common import Setup
from torchladar.report import report_text
from torchladar.units import watts_to_dbm


@dataclass
class Outcome:
    """What a run produced: the ``simulation`` results, the integrated spectrum and the taps."""

    results: dict[str, Any]
    spectrum: torch.Tensor  # (trials, K) complex, integrated range spectrum
    beat_axis_hz: torch.Tensor  # (K,)
    range_axis_m: torch.Tensor  # (K,)
    range_estimates_m: torch.Tensor  # (trials,)
    true_range_m: torch.Tensor  # (trials,) or (1,)
    taps: dict[str, torch.Tensor] = field(default_factory=dict)
    tap_rates_hz: dict[str, float] = field(default_factory=dict)
    spectrum_down: torch.Tensor | None = None  # up_down: the down chirps' integrated spectrum

    def report(self, budget=None) -> str:
        return report_text(self.results, budget)


def truth(setup: Setup, trials: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """True range, beat frequency (Doppler included where it moves the beat: the I/Q receiver's
    ``+-f_D``, :attr:`~torchladar.levels.common.Setup.beat_doppler_hz`) and the window index of
    the beat, per trial, for one chirp direction's level setup."""
    scene, bins = setup.scene, setup.window_bins
    true_range = scene.range_m.expand(trials) if scene.range_m.numel() == 1 else scene.range_m
    true_beat = beat_frequency_hz(true_range, setup.chirp_rate_hz_s, scene.gate_m) + setup.beat_doppler_hz
    true_idx = (torch.round(true_beat * setup.system.pulse_length_s).long() - bins.start).clamp(0, len(bins) - 1)
    return true_range, true_beat, true_idx


def run_facts(setup: Setup, fidelity: str, reason: str, device, runtime_s: float, true_beat,
              stages: list[dict]) -> dict[str, Any]:
    """The results every run has, whatever its level: what ran, where, on what, how long."""
    cfg, s, sim = setup.cfg, setup.system, setup.cfg.sim
    p_in = float(setup.scene.input_power_w.mean())
    return {
        "fidelity": fidelity, "fidelity_requested": sim.fidelity, "fidelity_reason": reason,
        "detector": cfg.receiver.detector, "chirp_direction": s.chirp_direction,
        "trials": sim.trials, "pulses": sim.pulses, "dtype": sim.dtype,
        "device": str(device), "seed": sim.seed,
        "input_power_w": p_in, "input_power_dbm": float(watts_to_dbm(p_in)),
        "beat_frequency_hz": float(true_beat.mean()),
        "range_resolution_m": SPEED_OF_LIGHT_M_S / (2 * s.chirp_bandwidth_hz),
        "detection_pfa": cfg.receiver.detection_pfa,
        "noise_psd_a2_hz": float(setup.noise_psd_a2_hz.mean()),
        "runtime_s": runtime_s,
        "runtime_per_pulse_s": runtime_s / (sim.trials * sim.pulses),
        "resumed_chunks": 0, "corrupt_chunks_recomputed": 0,
        "stages": stages,
    }


def axes(setup: Setup) -> tuple[torch.Tensor, torch.Tensor]:
    """The range window's beat frequencies [Hz] and ranges [m] (eq. 3-22), float64."""
    bins = setup.window_bins
    beat_axis = torch.arange(bins.start, bins.stop, dtype=torch.float64) / setup.system.pulse_length_s
    return beat_axis, setup.scene.gate_m + SPEED_OF_LIGHT_M_S * beat_axis / (2 * setup.chirp_rate_hz_s)


def read_out(Y: torch.Tensor, direction: Direction) -> tuple[dict[str, Any], torch.Tensor]:
    """Output SNR and detection of one direction's integrated spectra, and its range estimates."""
    setup, level = direction.level.setup, direction.level
    cfg, s = setup.cfg, setup.system
    _, _, true_idx = truth(setup, cfg.sim.trials)
    est = estimate_range_m(Y, setup.window_bins.start, 1 / s.pulse_length_s, setup.chirp_rate_hz_s,
                           setup.scene.gate_m, cfg.receiver.estimator, level.dft_length)
    if setup.impairments.noncoherent:  # the threshold of the mean of `pulses` exponential powers
        detected = detect_noncoherent(Y, true_idx, cfg.receiver.detection_pfa, len(direction.pulses))
    else:
        detected = detect(Y, true_idx, cfg.receiver.detection_pfa)
    out = output_snr(Y, true_idx)
    out["detection_probability"] = float(detected.double().mean())
    return out, est


def simulated_outcome(Y: torch.Tensor, taps: dict, directions: list[Direction], facts: dict[str, Any]) -> Outcome:
    """The figures of merit from the integrated spectra ``Y`` ``(directions, trials, K)``.

    The ``range_*`` keys come from the directions' combined estimate
    (:func:`~torchladar.directions.combined_estimate`); ``output_snr*`` and
    ``detection_probability`` from the first direction (an up_down pair's down chirps' under ``*_down``).
    """
    setup = directions[0].level.setup
    trials = setup.cfg.sim.trials
    true_range, _, _ = truth(setup, trials)
    reads = [read_out(Y[d], direction) for d, direction in enumerate(directions)]
    est = combined_estimate([r[1] for r in reads])
    err = est - true_range
    results = dict(facts)
    results.update(reads[0][0])
    results.update({
        "range_rmse_m": float(torch.sqrt(torch.mean(err**2))),
        "range_bias_m": float(err.mean()),
        "range_std_m": float(err.std()) if trials > 1 else 0.0,
    })
    if len(directions) == 2:
        results.update(up_down_results(reads, true_range, setup, setup.cfg.receiver.detector))
    beat_axis, range_axis = axes(setup)
    level = directions[0].level
    rates = {t: level.tap_rate_hz(t.removesuffix("_down")) for t in taps}
    return Outcome(results, Y[0], beat_axis, range_axis, est, true_range, taps, rates,
                   Y[1] if len(directions) == 2 else None)


def closed_form_outcome(level, facts: dict[str, Any]) -> Outcome:
    """The budget level's outcome: the beat level's expectations in closed form."""
    from torchladar.levels.closed_form import closed_form

    setup = level.setup
    true_range, _, true_idx = truth(setup, setup.cfg.sim.trials)
    cf = closed_form(level, true_idx)
    est = cf.pop("range_estimates_m")
    Y = level.tone_bins(setup.scene)
    Y = Y.expand(setup.cfg.sim.trials, -1) if Y.shape[0] == 1 else Y
    results = dict(facts)
    results.update(cf)
    beat_axis, range_axis = axes(setup)
    return Outcome(results, Y.to(setup.cdtype), beat_axis, range_axis, est, true_range, {}, {})
