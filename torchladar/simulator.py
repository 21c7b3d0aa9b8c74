"""The simulator: a configuration in, a batched Monte Carlo run of the whole transceiver out.

:class:`Simulator` wires the pieces in the order a sample travels:
chirp (:mod:`~torchladar.waveform`) -> target delay and power (:mod:`~torchladar.scene`) ->
square-law detection and noise (:mod:`~torchladar.photodetector`) -> receiver chain
(:mod:`~torchladar.receiver`) -> range read-out and figures of merit (:mod:`~torchladar.estimation`).

``sim.fidelity`` picks how (:mod:`torchladar.levels`): ``passband`` (the thesis's chain),
``if``, ``baseband``, ``beat``, ``budget`` (closed form) or ``auto``. The simulator builds the
level's plan (printed, saved as ``stages``) and obeys it. What a scene does not need, it does not do:

* the deterministic signal is computed once per scene in float64 and broadcast over trials
  and pulses;
* noise is drawn directly in the band that survives the filters, per trial from its own
  stream (:mod:`~torchladar.rng`), so chunking never changes a result;
* a noise source with zero PSD draws nothing; a noise-free run computes one pulse;
* only tapped intermediates are kept; only the range-window bins are kept at the end;
  trials run in chunks sized to ``sim.max_memory_gb``.

>>> from torchladar.app import compose
>>> cfg = compose(["sim.trials=2", "sim.pulses=1", "scene.input_power_dbm=-60"])
>>> out = Simulator.from_config(cfg).run()
>>> out.results["output_snr_db"] > 30
True
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from tqdm.auto import tqdm

from torchladar.budget import beat_frequency_hz
from torchladar.config import ConfigError, validate
from torchladar.constants import SPEED_OF_LIGHT_M_S
from torchladar.estimation import detect, estimate_range_m, output_snr
from torchladar.levels import LEVELS, BeatLevel, Setup
from torchladar.levels.auto import choose
from torchladar.levels.closed_form import closed_form
from torchladar.levels.common import chunk_size
from torchladar.scene import Scene
from torchladar.units import dbm_to_watts, watts_to_dbm

DTYPES = {"float32": torch.float32, "float64": torch.float64}


def resolve_device(name: str) -> torch.device:
    """``auto`` -> CUDA when available, else CPU; ``cuda`` without a GPU is an error."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise RuntimeError("sim.device = 'cuda' but no CUDA device is available (use cpu or auto)")
    return torch.device(name)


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

    def report(self, budget=None) -> str:
        r = self.results
        snr = r["output_snr_db"]
        lo, hi = r["output_snr_db_ci95"]
        fmt = lambda v: "  -  " if v is None else f"{v:.2f}"  # noqa: E731
        snr_txt = (f"{snr:.2f} dB (95 % CI {fmt(lo)} .. {fmt(hi)} dB)" if snr is not None
                   else f"no measurable signal (S <= N; linear {r['output_snr']:.3g})")
        lines = [f"simulation ({r['fidelity']}, {r['detector']} receiver, {r['trials']} trials x "
                 f"{r['pulses']} pulses, {r['dtype']} on {r['device']}):",
                 f"  input power            {r['input_power_dbm']:.2f} dBm",
                 f"  output SNR             {snr_txt}"]
        if budget is not None:
            lines += [f"  budget, thesis method  {budget.snr_final_db:.2f} dB  (SNR_coh + 10log(B*T) + 10log(N))",
                      f"  budget, stretch rcvr   {budget.snr_stretch_db:.2f} dB  (linear receiver, bin-centred target)"]
        lines += [f"  detection probability  {r['detection_probability']:.3f} (threshold -ln(Pfa), Pfa = {r['detection_pfa']:g})",
                  f"  range RMSE / bias      {r['range_rmse_m']:.4g} m / {r['range_bias_m']:+.4g} m "
                  f"(resolution {r['range_resolution_m']:.4g} m)"]
        if budget is not None:
            lines.append(f"  budget range accuracy  {budget.range_accuracy_m:.4g} m (eq. 3-1)")
        lines.append(f"  run time               {r['runtime_s']:.3f} s")
        return "\n".join(lines)


class _Checkpoints:
    """Finished chunks on disk, keyed by a hash of everything that determines them."""

    def __init__(self, directory, simulator: "Simulator", chunk: int, chunks: int):
        from omegaconf import OmegaConf

        self.dir = Path(directory)
        self.dir.mkdir(parents=True, exist_ok=True)
        cfg = OmegaConf.to_container(simulator.cfg, resolve=True)
        cfg["sim"].pop("plots", None)
        cfg["sim"].pop("resume", None)
        scene = (simulator.scene.range_m.tolist(), simulator.scene.input_power_w.tolist())
        key = json.dumps([cfg, scene, chunk, simulator.fidelity], sort_keys=True, default=str)
        self.key = hashlib.sha256(key.encode()).hexdigest()[:16]
        self.chunks, self.loaded, self.saved = chunks, 0, 0
        self._mark()

    def _path(self, first: int) -> Path:
        return self.dir / f"chunk_{first:09d}_{self.key}.pt"

    def load(self, first: int):
        path = self._path(first)
        if not path.exists():
            return None
        data = torch.load(path, weights_only=True)
        self.loaded += 1
        return data["spectrum"], data["taps"]

    def save(self, first: int, y: torch.Tensor, taps: dict) -> None:
        tmp = self._path(first).with_suffix(".tmp")
        torch.save({"spectrum": y.cpu(), "taps": {k: v.cpu() for k, v in taps.items()}}, tmp)
        os.replace(tmp, self._path(first))
        self.saved += 1
        self._mark()

    def _mark(self) -> None:
        done = len(list(self.dir.glob(f"chunk_*_{self.key}.pt")))
        (self.dir / "PARTIAL.json").write_text(json.dumps(
            {"status": "partial", "chunks_done": done, "chunks_total": self.chunks, "key": self.key}))

    def finish(self) -> None:
        shutil.rmtree(self.dir, ignore_errors=True)


class Simulator:
    """A batched run of the configured scene at ``sim.fidelity``. Build it with :meth:`from_config`."""

    def __init__(self, cfg: Any, scene: Scene):
        validate(cfg)
        self.cfg, self.scene = cfg, scene
        self.device = resolve_device(cfg.sim.device)
        self.dtype = DTYPES[cfg.sim.dtype]
        self.setup = Setup(cfg, scene, self.device, self.dtype)
        self.fidelity, self.fidelity_reason = cfg.sim.fidelity, "as configured"
        if self.fidelity == "auto":
            self.fidelity, self.fidelity_reason = choose(cfg, float(scene.input_power_w.mean()))
        if self.fidelity == "budget":
            if cfg.sim.taps:
                raise ConfigError(f"sim.taps = {list(cfg.sim.taps)} is invalid for sim.fidelity = 'budget': "
                                  "the closed form has no signals to tap")
            self.level = BeatLevel(self.setup)
        else:
            self.level = LEVELS[self.fidelity](self.setup)
        self.taps = tuple(cfg.sim.taps)

    @classmethod
    def from_config(cls, cfg: Any, budget=None, range_m=None, input_power_w=None, params=None) -> "Simulator":
        """Build from a composed config; ``range_m``/``input_power_w`` tensors override the scene,
        ``params`` gives per-trial LO power, NEP or modulation index (:data:`torchladar.scene.SWEEPABLE`)."""
        validate(cfg)
        if input_power_w is None:
            if cfg.scene.input_power_dbm is None:
                if budget is None:
                    from torchladar.link_budget import LinkBudget

                    budget = LinkBudget.from_config(cfg.system, cfg.scene, cfg.budget, cfg.sim.pulses)
                input_power_w = budget.received_power_w
            else:
                input_power_w = float(dbm_to_watts(cfg.scene.input_power_dbm))
        scene = Scene(cfg.scene.range_m if range_m is None else range_m, cfg.scene.gate_m,
                      input_power_w, cfg.scene.phase_rad, dict(params or {}))
        return cls(cfg, scene)

    # conveniences that reach into the setup and the level
    chirp_rate_hz_s = property(lambda self: self.setup.chirp_rate_hz_s)
    noise_psd_a2_hz = property(lambda self: self.setup.noise_psd_a2_hz)
    noise_free = property(lambda self: self.setup.noise_free)
    receiver = property(lambda self: getattr(self.level, "receiver", None))

    def run_chunk(self, trials: range, want=(), pulses: int | None = None):
        """Integrated range spectra ``(len(trials), K)`` (``(1, K)`` when noise-free) and taps.

        ``pulses`` (default ``sim.pulses``): the first pulses of a trial are the same whatever
        the count, so ``pulses=1`` is a cheap snapshot of pulse 0.
        """
        return self.level.run_chunk(trials, want, pulses)

    def tap_rate_hz(self, tap: str) -> float:
        """Sample rate of a tap (for ``presum_fft``: its bin spacing 1/T)."""
        return self.level.tap_rate_hz(tap)

    def snapshot(self) -> tuple[dict[str, torch.Tensor], dict[str, float]]:
        """Every tap of trial 0, pulse 0 (one pulse: cheap), for figures; with their rates."""
        if self.fidelity == "budget":
            return {}, {}
        with torch.no_grad():
            _, taps = self.level.run_chunk(range(0, 1), self.level.tap_names, pulses=1)
        return ({k: v[0, 0].cpu() for k, v in taps.items()}, {k: self.level.tap_rate_hz(k) for k in taps})

    # ------------------------------------------------------------------------------ the plan

    def chunk_trials(self) -> int:
        pulses = 1 if self.noise_free else self.cfg.sim.pulses
        return chunk_size(self.cfg.sim.trials, self.level.bytes_per_trial(pulses), self.cfg.sim.max_memory_gb)

    def plan(self) -> list[dict[str, Any]]:
        """The stages that will run: name, domain, rate, shape per trial, dtype, notes."""
        if self.fidelity == "budget":
            return [dict(stage="closed_form", domain="-", rate_hz=0.0, shape=[len(self.setup.window_bins)],
                         dtype="float64", note="beat-level expectations; no random numbers")]
        return self.level.plan()

    def plan_text(self) -> str:
        chunk = self.chunk_trials()
        chunks = math.ceil(self.cfg.sim.trials / chunk)
        lines = [f"plan: fidelity {self.fidelity} ({self.fidelity_reason}); {self.cfg.sim.trials} trials in "
                 f"{chunks} chunk(s) of <= {chunk}; device {self.device}"]
        for r in self.plan():
            rate = f"{r['rate_hz'] / 1e9:8.4f} GS/s" if r["rate_hz"] else " " * 13
            lines.append(f"  {r['stage']:<16} {r['domain']:<8} {rate}  {str(r['shape']):<18} {r['dtype']:<8} {r['note']}")
        return "\n".join(lines)

    # --------------------------------------------------------------------------------- the run

    def run(self, progress: bool | None = None, checkpoint_dir: Path | str | None = None) -> Outcome:
        """Run all trials (in memory-bounded chunks) and compute the figures of merit.

        ``progress``: a progress bar over chunks (default: only on a terminal, never in CI).
        ``checkpoint_dir``: each finished chunk is saved there (``chunk_<first trial>.pt``, with
        ``PARTIAL.json`` saying how far the run got); a rerun with the same configuration loads
        the finished chunks instead of recomputing them, and the directory is removed when the
        run completes. Chunks are independent (per-trial noise streams), so the resumed result
        equals the uninterrupted one.
        """
        sim = self.cfg.sim
        if self.device.type == "cuda":
            torch.cuda.synchronize()
        start = time.perf_counter()
        if self.fidelity == "budget":
            return self._closed_form_outcome(start)
        chunk = self.chunk_trials()
        starts = range(0, sim.trials, chunk)
        store = _Checkpoints(checkpoint_dir, self, chunk, len(starts)) if checkpoint_dir else None
        show = (sys.stderr.isatty() and len(starts) > 1 and not os.environ.get("CI")) if progress is None else progress
        spectra, tap_parts = [], {}
        with torch.no_grad():
            for a in tqdm(starts, desc="trials", unit="chunk", disable=not show):
                trials = range(a, min(a + chunk, sim.trials))
                saved = store.load(a) if store else None
                if saved is None:
                    y, taps = self.level.run_chunk(trials, self.taps)
                    if store:
                        store.save(a, y, taps)
                else:
                    y, taps = saved
                spectra.append(y.cpu())
                for k, v in taps.items():
                    tap_parts.setdefault(k, []).append(v.cpu())
                if self.noise_free and not self.scene.per_trial and not self.taps:
                    break  # every trial is the same
        if self.device.type == "cuda":
            torch.cuda.synchronize()
        runtime = time.perf_counter() - start
        Y = torch.cat(spectra)
        if Y.shape[0] == 1 and sim.trials > 1:
            Y = Y.expand(sim.trials, -1)
        outcome = self._outcome(Y, {k: torch.cat(v) for k, v in tap_parts.items()}, runtime)
        if store:
            outcome.results["resumed_chunks"] = store.loaded
            store.finish()
        return outcome

    def _truth(self):
        su, sim, s = self.setup, self.cfg.sim, self.cfg.system
        bins = su.window_bins
        true_range = self.scene.range_m.expand(sim.trials) if self.scene.range_m.numel() == 1 else self.scene.range_m
        true_beat = beat_frequency_hz(true_range, su.chirp_rate_hz_s, self.scene.gate_m)
        true_idx = (torch.round(true_beat * s.pulse_length_s).long() - bins.start).clamp(0, len(bins) - 1)
        return true_range, true_beat, true_idx

    def _common_results(self, runtime_s: float, true_beat) -> dict[str, Any]:
        cfg, s, sim = self.cfg, self.cfg.system, self.cfg.sim
        p_in = float(self.scene.input_power_w.mean())
        return {
            "fidelity": self.fidelity, "fidelity_requested": sim.fidelity, "fidelity_reason": self.fidelity_reason,
            "detector": cfg.receiver.detector, "trials": sim.trials, "pulses": sim.pulses, "dtype": sim.dtype,
            "device": str(self.device), "seed": sim.seed,
            "input_power_w": p_in, "input_power_dbm": float(watts_to_dbm(p_in)),
            "beat_frequency_hz": float(true_beat.mean()),
            "range_resolution_m": SPEED_OF_LIGHT_M_S / (2 * s.chirp_bandwidth_hz),
            "detection_pfa": cfg.receiver.detection_pfa,
            "noise_psd_a2_hz": float(self.noise_psd_a2_hz.mean()),
            "runtime_s": runtime_s,
            "runtime_per_pulse_s": runtime_s / (sim.trials * sim.pulses),
            "resumed_chunks": 0,
            "stages": self.plan(),
        }

    def _axes(self):
        su = self.setup
        beat_axis = torch.arange(su.window_bins.start, su.window_bins.stop, dtype=torch.float64) / su.system.pulse_length_s
        return beat_axis, self.scene.gate_m + SPEED_OF_LIGHT_M_S * beat_axis / (2 * su.chirp_rate_hz_s)

    def _outcome(self, Y: torch.Tensor, taps: dict, runtime_s: float) -> Outcome:
        cfg, s = self.cfg, self.cfg.system
        su = self.setup
        true_range, true_beat, true_idx = self._truth()
        est = estimate_range_m(Y, su.window_bins.start, 1 / s.pulse_length_s, su.chirp_rate_hz_s, self.scene.gate_m,
                               cfg.receiver.estimator, self.level.dft_length)
        err = est - true_range
        detected = detect(Y, true_idx, cfg.receiver.detection_pfa)
        results = self._common_results(runtime_s, true_beat)
        results.update(output_snr(Y, true_idx))
        results.update({
            "range_rmse_m": float(torch.sqrt(torch.mean(err**2))),
            "range_bias_m": float(err.mean()),
            "range_std_m": float(err.std()) if cfg.sim.trials > 1 else 0.0,
            "detection_probability": float(detected.double().mean()),
        })
        beat_axis, range_axis = self._axes()
        rates = {t: self.level.tap_rate_hz(t) for t in taps}
        return Outcome(results, Y, beat_axis, range_axis, est, true_range, taps, rates)

    def _closed_form_outcome(self, start: float) -> Outcome:
        true_range, true_beat, true_idx = self._truth()
        cf = closed_form(self.level, true_idx)
        est = cf.pop("range_estimates_m")
        Y = self.level.tone_bins(self.scene)
        Y = Y.expand(self.cfg.sim.trials, -1) if Y.shape[0] == 1 else Y
        results = self._common_results(time.perf_counter() - start, true_beat)
        results.update(cf)
        beat_axis, range_axis = self._axes()
        return Outcome(results, Y.to(torch.complex64 if self.dtype == torch.float32 else torch.complex128),
                       beat_axis, range_axis, est, true_range, {}, {})
