"""A run's figures of merit: from the integrated range spectra to the ``simulation`` results.

Output SNR, detection and range error per chirp direction (:mod:`torchladar.estimation`), the
facts of the run (fidelity and why, shapes, device, noise PSD, the plan), and :class:`Outcome`,
what :meth:`Simulator.run <torchladar.simulator.Simulator.run>` returns.
"""

from __future__ import annotations

import math
from typing import Any

import torch

from torchladar.budget import beat_frequency_hz, range_from_beat_m
from torchladar.cfar import detection_list, score, threshold_factor
from torchladar.constants import SPEED_OF_LIGHT_M_S
from torchladar.detection import wilson_interval
from torchladar.directions import Direction, combined_estimate, up_down_results
from torchladar.estimation import detected, estimate_range_m, power_spectrum, snr_of_moments, trial_levels
from torchladar.impairments import incoherent_modes, noncoherent_threshold_factor
from torchladar.levels.common import Setup
from torchladar.moments import RunningMoments
from torchladar.range_doppler import rd_detections, velocity_m_s
from torchladar.report import report_text
from torchladar.units import watts_to_dbm


class SpectraNotKept(RuntimeError):
    """A per-trial array of a run that did not keep them (``sim.keep_spectra``)."""


class Outcome:
    """What a run produced: the ``simulation`` results, the integrated spectra and range
    estimates of every trial, the taps, and the trial-mean power spectrum.

    A run that streamed its trials (``sim.keep_spectra``: false, or null with spectra too large
    for ``sim.max_memory_gb``) keeps no per-trial array: ``spectrum``, ``spectrum_down`` and
    ``range_estimates_m`` raise :class:`SpectraNotKept`; the per-trial values are in the
    per-trial table (``results["per_trial_file"]``, :mod:`torchladar.per_trial`).
    """

    def __init__(self, results: dict[str, Any], spectrum: torch.Tensor | None, beat_axis_hz: torch.Tensor,
                 range_axis_m: torch.Tensor, range_estimates_m: torch.Tensor | None, true_range_m: torch.Tensor,
                 taps: dict[str, torch.Tensor] | None = None, tap_rates_hz: dict[str, float] | None = None,
                 spectrum_down: torch.Tensor | None = None, mean_power: torch.Tensor | None = None,
                 kept: bool = True):
        self.results = results
        self._spectrum, self._spectrum_down, self._estimates = spectrum, spectrum_down, range_estimates_m
        self.beat_axis_hz, self.range_axis_m = beat_axis_hz, range_axis_m  # (K,)
        self.true_range_m = true_range_m  # (trials,) or (1,)
        self.taps, self.tap_rates_hz = taps or {}, tap_rates_hz or {}
        self.kept = kept
        #: (K,) float64: |Y|^2 averaged over the trials (the first chirp direction's)
        self.mean_power = mean_power if mean_power is not None else power_spectrum(spectrum).mean(0)

    def _kept(self, value, name: str):
        if not self.kept:
            raise SpectraNotKept(f"Outcome.{name}: this run streamed its trials and kept no per-trial array "
                                 "(sim.keep_spectra = false, or null with spectra larger than sim.max_memory_gb); "
                                 "read the per-trial table (results['per_trial_file']) or set sim.keep_spectra=true")
        return value

    spectrum = property(lambda self: self._kept(self._spectrum, "spectrum"),
                        doc="(trials, K) complex, the integrated range spectrum")
    spectrum_down = property(lambda self: self._kept(self._spectrum_down, "spectrum_down"),
                             doc="up_down: the down chirps' integrated spectrum (else None)")
    range_estimates_m = property(lambda self: self._kept(self._estimates, "range_estimates_m"),
                                 doc="(trials,) float64, the range estimate of each trial [m]")

    def report(self, budget=None) -> str:
        return report_text(self.results, budget)


def truth(setup: Setup, trials: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """True range, beat frequency (Doppler included where it moves the beat: the I/Q receiver's
    ``+-f_D``, :attr:`~torchladar.levels.common.Setup.beat_doppler_hz`) and the window index of
    the beat, per trial, for one chirp direction's level setup."""
    scene, bins = setup.scene, setup.window_bins
    true_range = scene.range_m
    shift = float(setup.target_beat_doppler_hz()[0]) if setup.impairments.per_target else setup.beat_doppler_hz
    true_beat = beat_frequency_hz(true_range, setup.chirp_rate_hz_s, scene.gate_m) + shift
    true_idx = (torch.round(true_beat * setup.window_s).long() - bins.start).clamp(0, len(bins) - 1)
    if true_range.numel() == 1:  # one scene for every trial: views, however many trials
        true_range, true_beat, true_idx = (t.reshape(-1).expand(trials) for t in (true_range, true_beat, true_idx))
    return true_range, true_beat, true_idx


def check_in_window(setup: Setup) -> None:
    """Every target's beat (from its range) rounds to a bin of the gate's range window, so that
    :func:`truth` need not clamp it to an edge: a scene of per-trial tensors does not pass the
    config's check of ``scene.range_m``, and a target outside the window would give a noise-only
    spectrum read out as a normal result. Raises ValueError naming the trials."""
    scene, bins = setup.scene, setup.window_bins
    beat = beat_frequency_hz(scene.ranges_m, setup.chirp_rate_hz_s, scene.gate_m)
    index = torch.round(beat * setup.window_s) - bins.start
    outside = ((index < 0) | (index > len(bins) - 1)).any(-1)
    if bool(outside.any()):
        rows = torch.nonzero(outside).flatten().tolist()
        edges = [range_from_beat_m(torch.tensor((bins.start + i) / setup.window_s, dtype=torch.float64),
                                   abs(setup.chirp_rate_hz_s), scene.gate_m) for i in (-0.5, len(bins) - 0.5)]
        raise ValueError(f"the targets of trial(s) {rows[:5]}{' ...' if len(rows) > 5 else ''} (range "
                         f"{scene.ranges_m[rows[0]].tolist()} m) lie outside the gate's range window "
                         f"[{float(edges[0]):.8g}, {float(edges[1]):.8g}] m (scene.gate_m = {scene.gate_m:g}): their "
                         "beat falls outside the window's bins, whose truth would be clamped to an edge; move "
                         "scene.gate_m or the ranges")


def target_positions(setup: Setup) -> torch.Tensor:
    """The fractional window index of every target's beat, ``(trials or 1, targets)`` float64
    (rounded, :func:`truth`'s ``true_idx`` for each target of a scene with several)."""
    scene, bins = setup.scene, setup.window_bins
    shift = setup.target_beat_doppler_hz() if setup.impairments.per_target else setup.beat_doppler_hz
    beat = beat_frequency_hz(scene.ranges_m, setup.chirp_rate_hz_s, scene.gate_m) + shift
    return beat * setup.window_s - bins.start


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
        "noise_psd_terms_a2_hz": {k: float(v.mean()) for k, v in setup.noise_psd_terms().items()},
        "photodiode_cnr_db": _finite_db(float(setup.photodiode_cnr().mean())),
        "integration": cfg.receiver.integration,
        "detection_threshold": detection_threshold(setup),
        "runtime_s": runtime_s,
        "runtime_per_pulse_s": runtime_s / (sim.trials * sim.pulses),
        "resumed_chunks": 0, "corrupt_chunks_recomputed": 0,
        "stages": stages,
        **_targets_facts(setup.scene),
    }


def _targets_facts(scene) -> dict[str, Any]:
    """A scene of several targets (one scene for every trial): each target's range, power and phase."""
    if scene.targets == 1 or scene.per_trial:
        return {"targets": scene.targets} if scene.targets > 1 else {}
    return {"targets": [{"range_m": float(r), "input_power_dbm": float(watts_to_dbm(float(p))), "phase_rad": float(ph)}
                        for r, p, ph in zip(scene.ranges_m[0], scene.powers_w[0], scene.phases_rad[0])]}


def _finite_db(ratio: float) -> float | None:
    """``10*log10(ratio)``, or None where it is not finite (no noise: infinite; no signal: zero)."""
    return 10 * math.log10(ratio) if 0 < ratio < math.inf else None


def detection_threshold(setup: Setup, pulses: int | None = None) -> float:
    """The detector's threshold over a trial's noise level: ``-ln(Pfa)``, or for the mean of L
    exponential noise powers :func:`~torchladar.impairments.noncoherent_threshold_factor` of L looks:
    the ``pulses`` (default: the direction's) of non-coherent integration, times the M modes combined
    in power (``system.mode_combining = incoherent``, docs/physics.md, section 9); or with a range
    window (``receiver.window``) :func:`~torchladar.cfar.windowed_threshold_factor` (the noise floor of
    correlated bins)."""
    pfa = setup.cfg.receiver.detection_pfa
    modes = incoherent_modes(setup.system)
    if setup.impairments.noncoherent:
        return noncoherent_threshold_factor(pfa, modes * (len(setup.direction_pulses) if pulses is None else pulses))
    if modes > 1:
        return noncoherent_threshold_factor(pfa, modes)
    return threshold_factor(setup)  # -ln(Pfa); with a range window, the factor for its correlated bins


def axes(setup: Setup) -> tuple[torch.Tensor, torch.Tensor]:
    """The range window's beat frequencies [Hz] and ranges [m] (eq. 3-22), float64."""
    bins = setup.window_bins
    beat_axis = torch.arange(bins.start, bins.stop, dtype=torch.float64) / setup.window_s
    return beat_axis, setup.scene.gate_m + SPEED_OF_LIGHT_M_S * beat_axis / (2 * setup.chirp_rate_hz_s)


class RunReadout:
    """The read-out of a run, one trial chunk at a time: each chunk's per-trial rows (for the
    per-trial table) and running sums (:class:`~torchladar.moments.RunningMoments`) for the
    ``simulation`` results, so that no array of all the trials is needed.

    Per direction: the output SNR (:func:`~torchladar.estimation.snr_of_moments`: the mean and
    spread of the signal-bin power, the noise level as the total far-bin power over the far-bin
    count), the detection probability with its Wilson interval and the range estimate. The
    ``range_*`` keys come from the directions' combined estimate
    (:func:`~torchladar.directions.combined_estimate`); ``output_snr*`` and
    ``detection_probability*`` from the first direction (an up_down pair's down chirps' under
    ``*_down``).
    """

    def __init__(self, directions: list[Direction], trials: int):
        self.directions = directions
        self.setup = directions[0].level.setup
        self.true_range, _, _ = truth(self.setup, trials)
        self.true_idx = [truth(d.level.setup, trials)[2] for d in directions]
        several = self.setup.scene.targets > 1  # the targets' bins, each direction's: (trials or 1, targets)
        self.target_idx = [target_positions(d.level.setup) for d in directions] if several else None
        self.thresholds = [detection_threshold(d.level.setup, len(d.pulses)) for d in directions]
        n = len(directions)
        self.signal = [RunningMoments() for _ in range(n)]
        self.far_sum, self.far_bins, self.hits = [0.0] * n, [0.0] * n, [0] * n
        self.bias = [RunningMoments() for _ in range(n)]  # each direction's range error
        self.error, self.error_sq = RunningMoments(), RunningMoments()  # the combined estimate's
        self.doppler, self.doppler_sq = RunningMoments(), RunningMoments()  # up_down, iq
        self.power_sum: torch.Tensor | None = None  # (K,) sum of |Y|^2 over trials, first direction
        self.cfar = self.setup.cfg.receiver.cfar if self.setup.cfg.receiver.cfar.method != "none" else None
        self.cfar_matched, self.cfar_false, self.cfar_cells, self.cfar_found = [0] * n, [0] * n, [0] * n, [0] * n
        self.cfar_each, self.cfar_all = [None] * n, [0] * n  # several targets: per target, and all at once

    def add(self, Y: torch.Tensor, trials: range, per_pulse: list[torch.Tensor] | None = None
            ) -> tuple[list[dict], torch.Tensor, list[dict]]:
        """Read out one trial chunk's spectra ``Y`` ``(directions, len(trials), K)``: the chunk's
        rows (one dict of ``(len(trials),)`` columns per direction, in :mod:`torchladar.per_trial`'s
        columns), its combined range estimates, and its CFAR detections (a dict of columns per
        direction; empty without ``receiver.cfar``). ``per_pulse``: each direction's per-pulse
        spectra ``(len(trials), pulses, K)`` (``receiver.cfar.doppler``: the CFAR searches their
        range-Doppler maps)."""
        cfg, s = self.setup.cfg, self.setup.system
        truth_range = self.true_range[trials.start:trials.stop]
        rows, estimates, found = [], [], []
        for d, direction in enumerate(self.directions):
            setup = direction.level.setup
            kt = self.true_idx[d][trials.start:trials.stop]
            est = estimate_range_m(Y[d], setup.window_bins.start, 1 / setup.window_s, setup.chirp_rate_hz_s,
                                   setup.scene.gate_m, cfg.receiver.estimator, direction.level.dft_length,
                                   setup.range_window)
            power = power_spectrum(Y[d])  # once per chunk and direction: levels, mean power, CFAR
            others = None if self.target_idx is None else self._rows(self.target_idx[d], trials)
            levels = trial_levels(None, kt, power, None if others is None else torch.round(others[:, 1:]).long())
            hit = detected(levels, kt, self.thresholds[d])
            self.signal[d].add(levels["signal_power"])
            self.far_sum[d] += float(levels["far_sum"].sum())
            self.far_bins[d] += float(levels["far_bins"].sum())
            self.hits[d] += int(hit.sum())
            self.bias[d].add(est - truth_range)
            if d == 0:
                total = power.sum(0)
                self.power_sum = total if self.power_sum is None else self.power_sum + total
            rows.append({"trial": torch.arange(trials.start, trials.stop), "true_range_m": truth_range.expand(len(est)),
                         "range_estimate_m": est, "signal_power_a2": levels["signal_power"],
                         "peak_power_a2": levels["peak_power"], "noise_floor_a2": levels["noise_floor"],
                         "noise_power_a2": levels["far_sum"] / levels["far_bins"], "detected": hit})
            estimates.append(est)
            if self.cfar is not None:
                found.append(self._cfar(d, Y[d], power, kt if others is None else others, trials,
                                        None if per_pulse is None else per_pulse[d]))
        est = combined_estimate(estimates)
        err = est - truth_range
        self.error.add(err)
        self.error_sq.add(err.square())
        if len(estimates) == 2 and cfg.receiver.detector == "iq":
            f_est = self.setup.chirp_rate_hz_s * (estimates[0] - estimates[1]) / SPEED_OF_LIGHT_M_S
            self.doppler.add(f_est)
            self.doppler_sq.add((f_est - self.setup.target_doppler_hz(0)).square())
        return rows, est, found

    @staticmethod
    def _rows(table: torch.Tensor, trials: range) -> torch.Tensor:
        """A chunk's rows of a per-trial ``(trials or 1, ...)`` table (the one row of a single scene)."""
        return table[trials.start:trials.stop] if table.shape[0] > 1 else table

    def _cfar(self, d: int, Y: torch.Tensor, power: torch.Tensor, kt: torch.Tensor, trials: range,
              per_pulse: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        """One direction's CFAR detections of the chunk (:mod:`torchladar.cfar`; with
        ``per_pulse`` on the range-Doppler maps, :func:`~torchladar.range_doppler.rd_detections`),
        scored against the true bins ``kt`` (``(trials,)``, or the fractional positions ``(trials or 1, targets)`` of several targets)."""
        setup, cfg = self.directions[d].level.setup, self.setup.cfg
        T = setup.window_s  # the bins are 1/T_w apart
        to_range = lambda at: range_from_beat_m(at / T, setup.chirp_rate_hz_s, setup.scene.gate_m)  # noqa: E731
        if per_pulse is None:
            det = detection_list(Y, power, self.cfar, cfg.receiver.estimator, setup.window_bins.start, to_range,
                                 self.directions[d].level.dft_length, setup.range_window)
            doppler = {}
        else:
            det, doppler = self._map_detections(d, per_pulse, to_range)
        sc = score(det, kt, self.cfar.match_bins, **self._doppler_truth(d, det, per_pulse))
        matched = sc["matched"]
        if matched.ndim == 2:  # several targets: each one's count, the first's as the scalar figure
            self.cfar_each[d] = matched.sum(0) + (0 if self.cfar_each[d] is None else self.cfar_each[d])
            self.cfar_all[d] += int(matched.all(-1).sum())
            matched = matched[:, 0]
        self.cfar_matched[d] += int(matched.sum())
        self.cfar_false[d] += int(sc["false_alarms"])
        self.cfar_cells[d] += int(sc["noise_cells"])
        self.cfar_found[d] += len(det["row"])
        return {"trial": det["row"] + trials.start, "range_m": det["range_m"], "power_db": det["power_db"],
                "snr_db": det["snr_db"], **doppler, "target": sc["target"]}

    def _doppler_truth(self, d: int, det: dict, per_pulse: torch.Tensor | None) -> dict:
        """:func:`~torchladar.cfar.score`'s Doppler arguments for several targets with their own motion on
        the range-Doppler map: each target's Doppler cell ``f_D,k*N*PRI`` and the detections' (``det``
        gains ``doppler_position``), and the map's ``N`` cells; empty otherwise (matched by range alone)."""
        setup = self.directions[d].level.setup
        if per_pulse is None or not setup.impairments.per_target or self.target_idx is None:
            return {}
        direction = self.directions[d]
        pri = setup.system.pri_s * (direction.pulses.step if len(direction.pulses) > 1 else 1)
        cells = per_pulse.shape[-2]
        det["doppler_position"] = det["doppler_hz"] * (cells * pri)
        truth = torch.tensor(setup.impairments.target_dopplers_hz, dtype=torch.float64) * (cells * pri)
        return {"true_doppler": truth.reshape(1, -1), "doppler_cells": cells}

    def _map_detections(self, d: int, per_pulse: torch.Tensor, to_range) -> tuple[dict, dict]:
        """One direction's 2-D CFAR detections on the chunk's range-Doppler maps: the columns
        :func:`~torchladar.cfar.score` reads, and ``doppler_hz``, ``velocity_m_s`` (the range
        rate of the Doppler, :func:`~torchladar.range_doppler.velocity_m_s`)."""
        direction = self.directions[d]
        setup = direction.level.setup
        pri = setup.system.pri_s * (direction.pulses.step if len(direction.pulses) > 1 else 1)
        det = rd_detections(per_pulse, pri, self.cfar, self.setup.cfg.receiver.estimator,
                            direction.level.dft_length, setup.mirror and direction.level.mirrors_pulse_phase)
        found = {"row": det["row"], "bin": det["bin"], "position": det["at"],
                 "range_m": to_range(det["at"] + setup.window_bins.start),
                 "power_db": 10 * torch.log10(det["power"]), "snr_db": 10 * torch.log10(det["power"] / det["noise"]),
                 "hit": det["hit"], "doppler_hz": det["doppler_hz"]}
        return found, {"doppler_hz": det["doppler_hz"],
                       "velocity_m_s": velocity_m_s(det["doppler_hz"], setup.system.wavelength_m)}

    def cfar_results(self, d: int) -> dict[str, Any]:
        """One direction's CFAR figures: its detection probability and per-cell false-alarm rate,
        each with its Wilson interval, and the detections per trial."""
        n = self.signal[d].count
        several = {} if self.cfar_each[d] is None else {
            "cfar_detection_probability_per_target": [int(c) / n for c in self.cfar_each[d]],
            "cfar_all_targets_probability": self.cfar_all[d] / n,
            "cfar_all_targets_probability_ci95": list(wilson_interval(self.cfar_all[d], n))}
        return {**several, "cfar_design_pfa": self.cfar.pfa, "cfar_detection_probability": self.cfar_matched[d] / n,
                "cfar_detection_probability_ci95": list(wilson_interval(self.cfar_matched[d], n)),
                "cfar_false_alarms": self.cfar_false[d], "cfar_noise_cells": self.cfar_cells[d],
                "cfar_false_alarm_rate": self.cfar_false[d] / self.cfar_cells[d],
                "cfar_false_alarm_rate_ci95": list(wilson_interval(self.cfar_false[d], self.cfar_cells[d])),
                "cfar_detections_per_trial": self.cfar_found[d] / n}

    def direction_results(self, d: int) -> dict[str, Any]:
        """One direction's output SNR and detection probability (with its Wilson interval)."""
        out = snr_of_moments(self.signal[d], self.far_sum[d], self.far_bins[d])
        n = self.signal[d].count
        out["detection_probability"] = self.hits[d] / n
        out["detection_probability_ci95"] = list(wilson_interval(self.hits[d], n))
        return out

    def results(self) -> dict[str, Any]:
        """The ``simulation`` figures of merit of the trials added so far."""
        res = self.direction_results(0)
        res.update({"range_rmse_m": math.sqrt(self.error_sq.mean), "range_bias_m": self.error.mean,
                    "range_std_m": self.error.std() if self.error.count > 1 else 0.0})
        if self.cfar is not None:
            res.update(self.cfar_results(0))
            if len(self.directions) == 2:
                res.update({f"{k}_down": v for k, v in self.cfar_results(1).items()})
        if len(self.directions) == 2:
            res.update(up_down_results(self.direction_results(1), self.bias[0].mean, self.bias[1].mean,
                                       self.doppler, self.doppler_sq, self.setup))
        return res

    def mean_power(self) -> torch.Tensor:
        """(K,) float64: ``|Y|^2`` of the first direction averaged over the trials added."""
        return self.power_sum / self.signal[0].count


def simulated_outcome(readout: RunReadout, Y: torch.Tensor | None, estimates: torch.Tensor | None, taps: dict,
                      facts: dict[str, Any]) -> Outcome:
    """The outcome of a simulated run from its read-out; ``Y`` ``(directions, trials, K)`` and the
    combined ``estimates`` when the run kept them (else None)."""
    results = dict(facts)
    results.update(readout.results())
    beat_axis, range_axis = axes(readout.setup)
    level = readout.directions[0].level
    rates = {t: level.tap_rate_hz(t.removesuffix("_down")) for t in taps}
    kept = Y is not None
    return Outcome(results, Y[0] if kept else None, beat_axis, range_axis, estimates, readout.true_range, taps, rates,
                   Y[1] if kept and len(readout.directions) == 2 else None, readout.mean_power(), kept)


def closed_form_outcome(level, facts: dict[str, Any]) -> Outcome:
    """The budget level's outcome: the beat level's expectations in closed form."""
    from torchladar.levels.closed_form import closed_form

    setup = level.setup
    true_range, _, true_idx = truth(setup, setup.cfg.sim.trials)
    cf = closed_form(level, true_idx)
    est = cf.pop("range_estimates_m")
    Y = setup.windowed(level.tone_bins(setup.scene)).to(setup.cdtype)
    mean_power = power_spectrum(Y).mean(0)
    # a fixed scene: one expected spectrum, the same in every trial (a view: no copy per trial)
    Y = Y.expand(setup.cfg.sim.trials, -1) if Y.shape[0] == 1 else Y
    results = dict(facts)
    results.update(cf)
    beat_axis, range_axis = axes(setup)
    return Outcome(results, Y, beat_axis, range_axis, est, true_range, {}, {}, mean_power=mean_power)
