"""The simulator: a configuration in, a batched Monte Carlo run of the whole transceiver out.

:class:`Simulator` is the chunk loop. It builds the configured fidelity level
(:mod:`torchladar.levels`; ``auto`` picks one, :mod:`torchladar.levels.auto`), one per chirp
direction (:mod:`torchladar.directions`), runs the trials in chunks sized to
``sim.max_memory_gb`` (a trial's pulses too, when one trial alone exceeds it), saves each
finished chunk (:mod:`torchladar.checkpoints`) and turns the integrated spectra into the
``simulation`` results (:mod:`torchladar.readout`). What a scene does not need, it does not do:

* the deterministic signal is computed once per scene in float64 and broadcast over trials
  and pulses;
* noise is drawn directly in the band that survives the filters, per trial from its own
  stream (:mod:`~torchladar.rng`), so chunking never changes a result;
* a noise source with zero PSD draws nothing; a noise-free run computes one pulse;
* only tapped intermediates are kept; only the range-window bins are kept at the end.

>>> from torchladar.app import compose
>>> cfg = compose(["sim.trials=2", "sim.pulses=1", "scene.input_power_dbm=-60"])
>>> out = Simulator.from_config(cfg).run()
>>> out.results["output_snr_db"] > 30
True
"""

from __future__ import annotations

import logging
import os
import sys
import time
from pathlib import Path
from typing import Any

import torch
from tqdm.auto import tqdm

from torchladar.checkpoints import Checkpoints
from torchladar.config import doppler_cfar, read_once
from torchladar.device import DTYPES, resolve_device
from torchladar.directions import make_directions, plan_row
from torchladar.impairments import incoherent_modes, mode_config, mode_targets
from torchladar.levels import NOISE_FREE_LEVELS, Setup, make_level
from torchladar.levels.auto import budget_on_rician, resolve_fidelity, validity
from torchladar.chunking import chunk_shape
from torchladar.memory import release_freed_memory
from torchladar.per_trial import TableWriter, detection_writer, per_trial_writer
from torchladar.readout import (Outcome, RunReadout, check_in_window, closed_form_outcome, run_facts,
                                simulated_outcome, truth)
from torchladar.report import plan_text
from torchladar.resources import (Resources, check_held, check_runtime, device_memory_bytes, held_bytes,
                                  map_bytes_per_trial, readout_bytes, runtime_s, spectra_kept, taps_bytes)
from torchladar.scene import Scene
from torchladar.units import dbm_to_watts
from torchladar.validation import validate, validate_cfar, validate_run

__all__ = ["Simulator", "Outcome"]

log = logging.getLogger("torchladar")


def _target_power_w(cfg: Any, target: Any) -> float:
    """A point target's received power [W]: its ``input_power_dbm``, or the link budget's at its
    range and reflectivity (the scene's other parameters: extinction, turbulence)."""
    if target.input_power_dbm is not None:
        return float(dbm_to_watts(target.input_power_dbm))
    from omegaconf import OmegaConf

    from torchladar.link_budget import LinkBudget

    scene = OmegaConf.merge(cfg.scene, {"range_m": target.range_m, "reflectivity": target.reflectivity,
                                        "input_power_dbm": None, "targets": []})
    return LinkBudget.from_config(cfg.system, scene, cfg.budget, cfg.sim.pulses, cfg.receiver).received_power_w


class Simulator:
    """A batched run of the configured scene at ``sim.fidelity``. Build it with :meth:`from_config`.

    ``cfg`` must be valid (:func:`~torchladar.validation.validate`; :meth:`from_config` checks it).
    It is read once, into its typed dataclasses (:func:`~torchladar.config.read_once`): :attr:`cfg`;
    :attr:`config` is the configuration as given (the checkpoints' identity).
    """

    def __init__(self, cfg: Any, scene: Scene, typed: Any = None, noisy: bool = False):
        self.config = cfg
        cfg = read_once(cfg) if typed is None else typed  # typed: read_once(cfg) already (from_config reads it)
        self.cfg, self.scene = cfg, scene
        if scene.rows not in (1, cfg.sim.trials):
            raise ValueError(f"the scene holds {scene.rows} trials' values (range, power or params), but sim.trials = "
                             f"{cfg.sim.trials}: give one value, or one per trial")
        self.device = resolve_device(cfg.sim.device)
        self.dtype = DTYPES[cfg.sim.dtype]
        self.setup = Setup(cfg, scene, self.device, self.dtype)
        check_in_window(self.setup)
        exact_mean = self.setup.exact_mean
        # several targets: the levels' strength limits see their power together
        power = scene.input_power_w if scene.targets == 1 else scene.powers_w.sum(-1)
        scenes = len(scene.distinct()[0]) if scene.per_trial and cfg.sim.fidelity == "auto" else 1
        self.fidelity, self.fidelity_reason = resolve_fidelity(cfg, power, scene.per_trial, exact_mean, scene.targets,
                                                               NOISE_FREE_LEVELS if noisy else (), scenes)
        validate_run(cfg, self.fidelity, scene.targets)
        validate_cfar(cfg.receiver.cfar, len(self.setup.window_bins))
        self.validity = validity(cfg, self.fidelity, power, scene.per_trial, exact_mean=exact_mean,
                                 targets=scene.targets)
        if "warning" in self.validity:
            log.warning(self.validity["warning"])
        # budget: the beat level's model in closed form, or for the envelope receiver the rician level's
        on_rician = self.fidelity == "budget" and budget_on_rician(cfg, scene.per_trial, scene.targets) is None
        self.level = make_level(self.fidelity, self.setup, budget_on_rician=on_rician)
        self.taps = tuple(cfg.sim.taps)
        # receiver.cfar.doppler: each chunk's per-pulse spectra for the range-Doppler map (read out, not kept)
        self.doppler = doppler_cfar(cfg) and self.fidelity != "budget"
        self.chunk_taps = self.taps + (("presum_fft",) if self.doppler and "presum_fft" not in self.taps else ())
        self._chunking: tuple[int, int] | None = None
        self.directions = make_directions(self.level, lambda: make_level(
            self.fidelity, Setup(cfg, scene, self.device, self.dtype, direction="down")))
        self.mode_levels = self._mode_levels()
        self._held_gb = 0.0
        self.resources = self._plan_resources()

    def _plan_resources(self) -> Resources:
        """The run's memory and time, estimated and checked against ``sim.max_memory_gb``, the
        machine's memory and ``sim.max_runtime_s`` before anything is computed (:mod:`torchladar.resources`);
        the arrays held for the whole run come out of the chunks' budget. Decides whether the run
        keeps its spectra (``sim.keep_spectra``)."""
        sim = self.cfg.sim
        machine = device_memory_bytes(self.device)
        requested = getattr(sim, "keep_spectra", True)
        self.keep_spectra = spectra_kept(requested, held_bytes(self, True), sim.max_memory_gb)
        held = held_bytes(self, self.keep_spectra)
        spectra = held - held_bytes(self, False)  # the kept spectra's share (0 when streamed)
        check_held(sim.max_memory_gb, held, held, machine, self.keep_spectra, requested, spectra)
        self._held_gb = held / 2**30
        trials, pulses = self.chunking()
        end = held + taps_bytes(self) + readout_bytes(self, trials)
        check_held(sim.max_memory_gb, held, end, machine, self.keep_spectra, requested, spectra)
        chunk = 0.0 if self.fidelity == "budget" else trials * self.level.bytes_per_trial(pulses)
        estimate = runtime_s(self)
        check_runtime(estimate, getattr(sim, "max_runtime_s", None))
        return Resources(chunk, held, end, estimate, *machine, kept=self.keep_spectra)

    @classmethod
    def from_config(cls, cfg: Any, budget=None, range_m=None, input_power_w=None, params=None,
                    noisy: bool = False) -> "Simulator":
        """Build from a composed config; ``range_m``/``input_power_w`` tensors override the scene,
        ``params`` gives per-trial LO power, NEP or modulation index (:data:`torchladar.scene.SWEEPABLE`).
        ``noisy``: ``sim.fidelity=auto`` picks no level without noise
        (:data:`~torchladar.levels.NOISE_FREE_LEVELS`), for a caller that measures noise in the spectra.
        The configuration is read once (:func:`~torchladar.config.read_once`), here: the link budget
        and the scene read it too."""
        typed = read_once(cfg, validate(cfg))
        targets = list(getattr(typed.scene, "targets", None) or [])
        if targets:  # the point targets of scene.targets: (1, targets) each
            if range_m is None:
                range_m = torch.tensor([[float(t.range_m) for t in targets]], dtype=torch.float64)
            if input_power_w is None:
                input_power_w = torch.tensor([[_target_power_w(typed, t) for t in targets]], dtype=torch.float64)
            phase = torch.tensor([float(t.phase_rad) for t in targets], dtype=torch.float64)
        else:
            phase = typed.scene.phase_rad
        if input_power_w is None:
            if typed.scene.input_power_dbm is None:
                if budget is None:
                    from torchladar.link_budget import LinkBudget

                    budget = LinkBudget.from_config(typed.system, typed.scene, typed.budget, typed.sim.pulses,
                                                    typed.receiver)
                input_power_w = budget.received_power_w
                if (warning := budget.modes_warning()) is not None:
                    log.warning(warning)
            else:
                input_power_w = float(dbm_to_watts(typed.scene.input_power_dbm))
        scene = Scene(typed.scene.range_m if range_m is None else range_m, typed.scene.gate_m,
                      input_power_w, phase, dict(params or {}))
        return cls(cfg, scene, typed, noisy)

    # conveniences that reach into the setup and the level
    chirp_rate_hz_s = property(lambda self: self.setup.chirp_rate_hz_s)
    noise_psd_a2_hz = property(lambda self: self.setup.noise_psd_a2_hz)
    noise_free = property(lambda self: self.setup.noise_free)
    receiver = property(lambda self: self.level.receiver)

    @property
    def up_down(self) -> bool:
        return len(self.directions) == 2

    def _mode_levels(self) -> list[list]:
        """Per chirp direction, the levels of modes ``1..M-1`` of a receiver that detects its M modes
        each against its own LO (``system.mode_combining = incoherent``; empty otherwise, and for the
        budget, whose closed form combines them itself): the direction's level on the mode's target
        model and power (:func:`~torchladar.impairments.mode_targets`) and its own random streams
        (seed ``sim.seed + m*MODE_SEED_STRIDE``), so every mode has its own receiver noise and speckle."""
        cfg, imp = self.cfg, self.setup.impairments
        modes = incoherent_modes(cfg.system)
        if modes == 1 or self.fidelity == "budget":
            return [[] for _ in self.directions]
        out = []
        for d in self.directions:
            levels = []
            for m, (target, power) in enumerate(mode_targets(imp.target, modes, imp.rician_k)[1:], start=1):
                scene = Scene(self.scene.range_m, self.scene.gate_m, self.scene.input_power_w * power,
                              self.scene.phase_rad, self.scene.params)
                setup = Setup(mode_config(cfg, m, target), scene, self.device, self.dtype, direction=d.level.setup.direction)
                levels.append(make_level(self.fidelity, setup))
            out.append(levels)
        return out

    def run_chunk(self, trials: range, want=(), pulses: int | range | None = None, on_pulses=None,
                  direction: int = 0):
        """Integrated range spectra ``(len(trials), K)`` (``(1, K)`` when noise-free) and taps.

        ``trials``: consecutive trials, ``range(a, b)`` within ``sim.trials``; ``want``: the names
        of taps to return (the level's ``tap_names``; one name may be a string). ``pulses``: a range
        of each trial's pulses, or the first ``n`` (the run's random streams do not depend on it,
        so ``pulses=1`` is a cheap snapshot of pulse 0); by default all of
        the direction's pulses (``direction`` 1: up_down's down chirps, the odd pulses), in pulse
        chunks when one trial's pulses exceed ``sim.max_memory_gb`` (:meth:`chunking`),
        integrated as if at once. ``on_pulses(n)`` is called as each chunk of ``n`` pulses per
        trial finishes (progress). An incoherent M-mode receiver (:meth:`_mode_levels`) runs each
        mode's level and keeps ``sqrt(mean_m |Y_m|^2)`` (the taps: mode 0's), as non-coherent
        integration keeps ``sqrt(mean_p |Y_p|^2)``.
        """
        total = self.cfg.sim.trials
        if not (isinstance(trials, range) and trials.step == 1 and 0 <= trials.start < trials.stop <= total):
            raise ValueError(f"trials = {trials!r} is invalid: consecutive trials, range(a, b) with 0 <= a < b <= "
                             f"sim.trials = {total} (each trial draws from its own random stream)")
        subset, level = self.directions[direction].pulses, self.directions[direction].level
        want = (want,) if isinstance(want, str) else tuple(want)
        if unknown := sorted(set(want) - set(level.tap_names)):
            raise ValueError(f"run_chunk(want={list(want)}): the {level.name} level has no tap "
                             f"{', '.join(unknown)}; its taps: {', '.join(level.tap_names) or 'none'}")
        y, taps = self._level_chunk(level, subset, trials, want, pulses, on_pulses)
        modes = self.mode_levels[direction]
        if not modes:
            return y, taps
        power = y.abs().double() ** 2
        for level in modes:
            power = power + self._level_chunk(level, subset, trials, (), pulses, None)[0].abs().double() ** 2
        return (power / (len(modes) + 1)).sqrt().to(self.setup.cdtype), taps

    def _level_chunk(self, level, subset: range, trials: range, want, pulses, on_pulses):
        """One level's integrated spectra and taps of a trial chunk (:meth:`run_chunk`)."""
        done = on_pulses or (lambda n: None)
        if pulses is not None:
            out = level.run_chunk(trials, want, pulses)
            done(pulses if isinstance(pulses, int) else len(pulses))
            return out
        step = self.chunking()[1]
        if self.noise_free or len(subset) <= step:
            out = level.run_chunk(trials, want, subset)
            done(len(subset))
            return out
        return self._pulse_chunks(level, trials, want, subset, step, done)

    def _pulse_chunks(self, level, trials: range, want, subset: range, step: int, done):
        """One trial chunk's pulses in chunks of ``step``, integrated as if at once: coherent
        integration is a mean over pulses, so each chunk is weighted by its pulses (non-coherent
        chunks are ``sqrt(mean |Y|^2)``: their powers are combined)."""
        acc, parts = None, {}
        noncoherent = self.setup.impairments.noncoherent
        for i in range(0, len(subset), step):
            span = subset[i:i + step]
            y, taps = level.run_chunk(trials, want, span)
            w = (y.abs().double() ** 2 if noncoherent else y.to(torch.complex128)) * len(span)
            acc = w if acc is None else acc + w
            for k, v in taps.items():
                parts.setdefault(k, []).append(v.cpu())
            del y, taps
            release_freed_memory()
            done(len(span))
        taps = {k: torch.cat(v, dim=1) for k, v in parts.items()}  # taps are (trials, pulses, ...)
        mean = acc / len(subset)
        return (mean.sqrt() if noncoherent else mean).to(self.setup.cdtype), taps

    def truth(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """True range [m], beat frequency [Hz] and range-window index of the beat, per trial
        (:func:`~torchladar.readout.truth`)."""
        return truth(self.setup, self.cfg.sim.trials)

    def tap_rate_hz(self, tap: str) -> float:
        """Sample rate of a tap (for ``presum_fft``: its bin spacing 1/T)."""
        return self.level.tap_rate_hz(tap)

    def snapshot(self) -> tuple[dict[str, torch.Tensor], dict[str, float]]:
        """Every tap of trial 0, pulse 0 (one pulse: cheap), for figures; with their rates."""
        if self.fidelity == "budget":
            return {}, {}
        with torch.no_grad():
            _, taps = self.level.run_chunk(range(0, 1), self.level.tap_names, pulses=1)
        order = [k for k in self.level.tap_names if k in taps] + [k for k in taps if k not in self.level.tap_names]
        return ({k: taps[k][0, 0].cpu() for k in order}, {k: self.level.tap_rate_hz(k) for k in order})  # chain order

    # ------------------------------------------------------------------------------ the plan

    def chunking(self) -> tuple[int, int]:
        """``(trials, pulses)`` per chunk within ``sim.max_memory_gb`` (:func:`~torchladar.levels.common.chunk_shape`),
        for the largest direction's pulses (up_down: about half each); computed once."""
        if self._chunking is None:
            sim = self.cfg.sim
            if self.fidelity == "budget":
                self._chunking = (sim.trials, sim.pulses)
            else:
                extra = map_bytes_per_trial(self) if self.doppler else 0.0
                self._chunking = chunk_shape(sim.trials, self._largest_direction(),
                                             lambda p: self.level.bytes_per_trial(p) + extra,
                                             sim.max_memory_gb, self.level.splittable_pulses,
                                             f"sim.fidelity = {self.fidelity!r}", held_gb=self._held_gb)
        return self._chunking

    def _largest_direction(self) -> int:
        return 1 if self.noise_free else max(len(d.pulses) for d in self.directions)

    def chunk_trials(self) -> int:
        return self.chunking()[0]

    def plan(self) -> list[dict[str, Any]]:
        """The stages that will run: name, domain, rate, shape per trial, dtype, notes."""
        if self.fidelity == "budget":
            model = ("the rician level's expectations (the Rician mean, the closed-form noise profile)"
                     if self.level.name == "rician" else "beat-level expectations")
            return [dict(stage="closed_form", domain="-", rate_hz=0.0, shape=[len(self.setup.window_bins)],
                         dtype="float64", note=f"{model}; no random numbers")]
        rows = self.level.plan()
        if self.mode_levels[0]:
            m = len(self.mode_levels[0]) + 1
            rows = [dict(stage="modes", domain="-", rate_hz=0.0, shape=[m], dtype="-",
                         note=f"{m} spatial modes, each against its own LO: the stages below run once per mode (its own "
                              "noise and speckle; glint in mode 0 only), combined as sqrt(mean_m |Y_m|^2)")] + rows
        return [plan_row(self.directions)] + rows if self.up_down else rows

    def plan_text(self) -> str:
        sim = self.cfg.sim
        return plan_text(self.fidelity, self.fidelity_reason, sim.trials, self.chunking(),
                         max(len(d.pulses) for d in self.directions), self.device, self.plan(),
                         self.resources.lines(sim.max_memory_gb, getattr(sim, "max_runtime_s", None)))

    # --------------------------------------------------------------------------------- the run

    def run(self, progress: bool | None = None, checkpoint_dir: Path | str | None = None,
            keep_checkpoints: bool = False, per_trial_file: Path | str | None = None,
            detections_file: Path | str | None = None) -> Outcome:
        """Run all trials (in memory-bounded chunks) and compute the figures of merit.

        ``progress``: a progress bar over pulses (default: only on a terminal, never in CI).
        ``checkpoint_dir``: each finished chunk is saved there (:class:`~torchladar.checkpoints.Checkpoints`);
        a rerun with the same configuration loads the finished chunks instead of recomputing them,
        and the directory is removed when the run completes (``keep_checkpoints``: left for the
        caller to remove once it has written the results, as the app does).
        ``per_trial_file``: write the per-trial table there (:mod:`torchladar.per_trial`), chunk by
        chunk; ``results["per_trial_file"]`` names it (None: not written). ``detections_file``:
        the same for the CFAR detections (``receiver.cfar``), ``results["detections_file"]``.
        """
        # runtime_s times the simulation, not a module's first import (once per process, 1 to 4 s):
        # scipy.stats for the closed form's Marcum Q, pyarrow (and the pandas it loads) for the tables
        if self.fidelity == "budget":
            import scipy.stats  # noqa: F401, PLC0415

            self._synchronize()
            start = time.perf_counter()
            outcome = closed_form_outcome(self.level, self._facts(0.0))
            outcome.results["per_trial_file"] = None  # the closed form draws no trials
            return self._timed(outcome, start)
        cfar = self.cfg.receiver.cfar.method != "none"
        writers = {"rows": None if per_trial_file is None else per_trial_writer(per_trial_file, self._chirps()),
                   "detections": None if detections_file is None or not cfar else
                   detection_writer(detections_file, self._chirps(), self.doppler)}
        self._synchronize()
        start = time.perf_counter()
        try:
            readout, Y, estimates, taps, store = self._all_chunks(progress, checkpoint_dir, writers)
            paths = {k: w.close() if w else None for k, w in writers.items()}
        except BaseException:
            for w in writers.values():
                if w:
                    w.abort()
            raise
        self._synchronize()
        runtime = time.perf_counter() - start
        trials = self.cfg.sim.trials
        if Y is not None and Y.shape[1] == 1 and trials > 1:
            Y = Y.expand(-1, trials, -1)
        outcome = simulated_outcome(readout, Y, estimates, taps, self._facts(runtime))
        outcome.results["per_trial_file"] = None if paths["rows"] is None else str(paths["rows"])
        if cfar:
            outcome.results["detections_file"] = None if paths["detections"] is None else str(paths["detections"])
        if store:
            outcome.results["resumed_chunks"] = store.loaded
            outcome.results["corrupt_chunks_recomputed"] = store.corrupt
            if not keep_checkpoints:
                store.finish()
        return outcome

    def _chirps(self) -> list[str]:
        d = self.setup.system.chirp_direction
        return ["up", "down"] if d == "up_down" else [d]

    def _all_chunks(self, progress, checkpoint_dir, writers: dict[str, TableWriter | None]):
        """Every trial chunk (loaded or computed), read out as it comes (:class:`~torchladar.readout.RunReadout`,
        its rows and detections to ``writers``): the read-out, the spectra ``Y`` ``(directions, trials or 1, K)`` and
        the combined range estimates when the run keeps them (else None), the taps and the
        checkpoint store."""
        sim = self.cfg.sim
        chunk = self.chunk_trials()
        starts = range(0, sim.trials, chunk)
        store = Checkpoints(checkpoint_dir, self.config, self.scene, self.fidelity, chunk, len(starts)) \
            if checkpoint_dir else None
        pulse_chunks = -(-self._largest_direction() // self.chunking()[1])
        show = (sys.stderr.isatty() and len(starts) * pulse_chunks > 1 and not os.environ.get("CI")
                ) if progress is None else progress
        readout = RunReadout(self.directions, sim.trials)
        same = self.noise_free and not self.scene.per_trial and not self.chunk_taps  # every trial is the same
        Y, estimates, first, tap_parts = None, None, None, {}
        bar = tqdm(total=sim.trials * sim.pulses, desc="pulses", unit="pulse", unit_scale=True, disable=not show)
        with torch.no_grad(), bar:
            for a in starts:
                trials = range(a, min(a + chunk, sim.trials))
                if same and first is not None:
                    y, taps = first, {}
                    bar.update(len(trials) * sim.pulses)
                else:
                    y, taps = self._trial_chunk(trials, store, bar)
                    first = y
                per_pulse = None
                if self.doppler:  # each direction's (trials, pulses, K); the internal tap is not kept
                    per_pulse = [taps["presum_fft" if d == 0 else "presum_fft_down"].expand(len(trials), -1, -1)
                                 for d in range(len(self.directions))]
                    if "presum_fft" not in self.taps:
                        taps = {k: v for k, v in taps.items() if not k.startswith("presum_fft")}
                rows, est, found = readout.add(y.expand(-1, len(trials), -1) if y.shape[1] < len(trials) else y,
                                               trials, per_pulse)
                if writers["rows"]:
                    writers["rows"].write(rows)
                if writers["detections"]:
                    writers["detections"].write(found)
                if self.keep_spectra:
                    if Y is None:  # allocated once: (directions, trials, K), or (.., 1, K) when noise-free
                        kept_rows = sim.trials if y.shape[1] == len(trials) else 1
                        Y = torch.empty((y.shape[0], kept_rows, y.shape[-1]), dtype=y.dtype)
                        estimates = torch.empty(sim.trials, dtype=torch.float64)
                    if Y.shape[1] > 1 or a == 0:  # a noise-free spectrum is the same in every chunk
                        Y[:, a:a + y.shape[1]] = y.cpu()
                    estimates[a:a + len(trials)] = est.cpu()
                for k, v in taps.items():
                    tap_parts.setdefault(k, []).append(v.cpu())
                del y, taps, rows, est, found
                release_freed_memory()  # a chunk's temporaries back to the OS (torchladar.memory)
        return readout, Y, estimates, {k: torch.cat(v) for k, v in tap_parts.items()}, store

    def _trial_chunk(self, trials: range, store: Checkpoints | None, bar) -> tuple[torch.Tensor, dict]:
        """One trial chunk's spectra ``(directions, trials or 1, K)`` and taps, from the store
        when it is there; up_down's down chirps' taps are ``<tap>_down``."""
        saved = store.load(trials.start) if store else None
        if saved is not None:
            bar.update(len(trials) * self.cfg.sim.pulses)
            return saved
        ys, taps = [], {}
        for d in range(len(self.directions)):
            y, t = self.run_chunk(trials, self.chunk_taps, on_pulses=lambda p: bar.update(len(trials) * p), direction=d)
            ys.append(y)
            taps.update({k if d == 0 else f"{k}_down": v for k, v in t.items()})
        y = torch.stack(ys)
        if store:
            store.save(trials.start, y, taps)
        return y, taps

    def _facts(self, runtime_s: float) -> dict[str, Any]:
        _, true_beat, _ = truth(self.setup, self.cfg.sim.trials)
        facts = run_facts(self.setup, self.fidelity, self.fidelity_reason, self.device, runtime_s, true_beat,
                          self.plan())
        level = self.level.validity()  # the budget's level: its noise profile; the model is the closed form's
        facts["validity"] = {**self.validity, **({k: v for k, v in level.items() if k != "model"}
                                                 if self.fidelity == "budget" else level)}
        return facts

    def _timed(self, outcome: Outcome, start: float) -> Outcome:
        runtime = time.perf_counter() - start
        outcome.results["runtime_s"] = runtime
        outcome.results["runtime_per_pulse_s"] = runtime / (self.cfg.sim.trials * self.cfg.sim.pulses)
        return outcome

    def _synchronize(self) -> None:
        if self.device.type == "cuda":
            torch.cuda.synchronize()
