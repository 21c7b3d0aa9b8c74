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
from torchladar.impairments import detect_noncoherent
from torchladar.levels import LEVELS, BeatLevel, Setup
from torchladar.levels.auto import choose
from torchladar.levels.closed_form import closed_form
from torchladar.levels.common import chunk_shape
from torchladar.memory import release_freed_memory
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
    spectrum_down: torch.Tensor | None = None  # up_down: the down chirps' integrated spectrum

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
        key = json.dumps([cfg, scene, chunk, simulator.fidelity, "directions stacked"], sort_keys=True, default=str)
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
        self.up_down = cfg.system.chirp_direction == "up_down"
        if self.fidelity == "auto":
            self.fidelity, self.fidelity_reason = choose(cfg, float(scene.input_power_w.mean()))
            if self.up_down and self.fidelity == "budget":
                self.fidelity, self.fidelity_reason = "beat", self.fidelity_reason + (
                    "; beat instead of budget: the closed form has no up/down chirp pair")
        if self.up_down and self.fidelity == "budget":
            raise ConfigError("system.chirp_direction = 'up_down' needs a simulated level: sim.fidelity = 'budget' "
                              "is one chirp direction in closed form (use 'up' or 'down' there)")
        if self.up_down and cfg.sim.pulses < 2:
            raise ConfigError(f"system.chirp_direction = 'up_down' alternates up and down chirps: sim.pulses = "
                              f"{cfg.sim.pulses} must be at least 2")
        if self.fidelity == "budget":
            if cfg.sim.taps:
                raise ConfigError(f"sim.taps = {list(cfg.sim.taps)} is invalid for sim.fidelity = 'budget': "
                                  "the closed form has no signals to tap")
            self.level = BeatLevel(self.setup)
        else:
            self.level = LEVELS[self.fidelity](self.setup)
        self.taps = tuple(cfg.sim.taps)
        self._chunking: tuple[int, int] | None = None
        # (level, its pulses): one chirp direction, or up_down's up chirps on the even pulses
        # and down chirps on the odd ones, each integrated on its own (:meth:`_outcome`)
        self.directions = [(self.level, self.setup.direction_pulses)]
        if self.up_down:
            down = LEVELS[self.fidelity](Setup(cfg, scene, self.device, self.dtype, direction="down"))
            self.directions.append((down, down.setup.direction_pulses))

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

    def run_chunk(self, trials: range, want=(), pulses: int | range | None = None, on_pulses=None,
                  direction: int = 0):
        """Integrated range spectra ``(len(trials), K)`` (``(1, K)`` when noise-free) and taps.

        ``pulses``: a range of each trial's pulses, or the first ``n`` (the run's random streams
        do not depend on it, so ``pulses=1`` is a cheap snapshot of pulse 0); by default all of
        the direction's pulses (``direction`` 1: up_down's down chirps, the odd pulses), in pulse
        chunks when one trial's pulses exceed ``sim.max_memory_gb`` (:meth:`chunking`),
        integrated as if at once. ``on_pulses(n)`` is called as each chunk of ``n`` pulses per
        trial finishes (progress).
        """
        done = on_pulses or (lambda n: None)
        level, subset = self.directions[direction]
        if pulses is not None:
            out = level.run_chunk(trials, want, pulses)
            done(pulses if isinstance(pulses, int) else len(pulses))
            return out
        step = self.chunking()[1]
        if self.noise_free or len(subset) <= step:
            out = level.run_chunk(trials, want, subset)
            done(len(subset))
            return out
        acc, parts = None, {}
        noncoherent = self.setup.impairments.noncoherent  # its chunks are sqrt(mean |Y|^2): combine powers
        for i in range(0, len(subset), step):  # the integration is a mean over pulses: weight each chunk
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

    def chunking(self) -> tuple[int, int]:
        """``(trials, pulses)`` per chunk within ``sim.max_memory_gb`` (:func:`~torchladar.levels.common.chunk_shape`),
        for the largest direction's pulses (up_down: about half each); computed once."""
        if self._chunking is None:
            sim = self.cfg.sim
            if self.fidelity == "budget":
                self._chunking = (sim.trials, sim.pulses)
            else:
                pulses = 1 if self.noise_free else max(len(p) for _, p in self.directions)
                self._chunking = chunk_shape(sim.trials, pulses, self.level.bytes_per_trial, sim.max_memory_gb,
                                             getattr(self.level, "splittable_pulses", True),
                                             f"sim.fidelity = {self.fidelity!r}")
        return self._chunking

    def chunk_trials(self) -> int:
        return self.chunking()[0]

    def plan(self) -> list[dict[str, Any]]:
        """The stages that will run: name, domain, rate, shape per trial, dtype, notes."""
        if self.fidelity == "budget":
            return [dict(stage="closed_form", domain="-", rate_hz=0.0, shape=[len(self.setup.window_bins)],
                         dtype="float64", note="beat-level expectations; no random numbers")]
        rows = self.level.plan()
        if self.up_down:
            (_, up), (_, down) = self.directions
            rows.insert(0, dict(stage="chirp_directions", domain="-", rate_hz=0.0, shape=[len(up), len(down)],
                                dtype="-", note=f"up chirps on pulses 0, 2, .. ({len(up)}), down chirps on 1, 3, .. "
                                                f"({len(down)}): the stages below run once per direction, each "
                                                "integrated on its own"))
        return rows

    def plan_text(self) -> str:
        chunk, pulse_chunk = self.chunking()
        chunks = math.ceil(self.cfg.sim.trials / chunk)
        split = ("" if pulse_chunk >= max(len(p) for _, p in self.directions)
                 else f", each trial's pulses in chunks of <= {pulse_chunk}")
        lines = [f"plan: fidelity {self.fidelity} ({self.fidelity_reason}); {self.cfg.sim.trials} trials in "
                 f"{chunks} chunk(s) of <= {chunk}{split}; device {self.device}"]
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
        pulse_chunks = math.ceil(max(len(p) for _, p in self.directions) / self.chunking()[1])
        show = (sys.stderr.isatty() and len(starts) * pulse_chunks > 1 and not os.environ.get("CI")
                ) if progress is None else progress
        Y, tap_parts = None, {}
        bar = tqdm(total=sim.trials * sim.pulses, desc="pulses", unit="pulse", unit_scale=True, disable=not show)
        with torch.no_grad(), bar:
            for a in starts:
                trials = range(a, min(a + chunk, sim.trials))
                saved = store.load(a) if store else None
                if saved is None:
                    ys, taps = [], {}
                    for d in range(len(self.directions)):  # up_down: the down chirps' taps are "<tap>_down"
                        y, t = self.run_chunk(trials, self.taps, on_pulses=lambda p: bar.update(len(trials) * p),
                                              direction=d)
                        ys.append(y)
                        taps.update({k if d == 0 else f"{k}_down": v for k, v in t.items()})
                    y = torch.stack(ys)  # (directions, trials or 1, K)
                    if store:
                        store.save(a, y, taps)
                else:
                    y, taps = saved
                    bar.update(len(trials) * sim.pulses)
                if Y is None:  # the output, allocated once: (directions, trials, K), or (.., 1, K) when noise-free
                    rows = sim.trials if y.shape[1] == len(trials) else 1
                    Y = torch.empty((y.shape[0], rows, y.shape[-1]), dtype=y.dtype)
                if Y.shape[1] > 1 or a == 0:  # a noise-free spectrum is the same in every chunk
                    Y[:, a:a + y.shape[1]] = y.cpu()
                for k, v in taps.items():
                    tap_parts.setdefault(k, []).append(v.cpu())
                del y, taps
                release_freed_memory()  # a chunk's temporaries back to the OS (torchladar.memory)
                if self.noise_free and not self.scene.per_trial and not self.taps:
                    break  # every trial is the same
        if self.device.type == "cuda":
            torch.cuda.synchronize()
        runtime = time.perf_counter() - start
        if Y.shape[1] == 1 and sim.trials > 1:
            Y = Y.expand(-1, sim.trials, -1)
        outcome = self._outcome(Y, {k: torch.cat(v) for k, v in tap_parts.items()}, runtime)
        if store:
            outcome.results["resumed_chunks"] = store.loaded
            store.finish()
        return outcome

    def _truth(self, setup: Setup | None = None):
        """True range, beat frequency (Doppler included where it moves the beat: the I/Q
        receiver's ``+-f_D``, :attr:`~torchladar.levels.common.Setup.beat_doppler_hz`) and the
        window index of the beat, per trial, for one chirp direction's level setup."""
        su, sim, s = setup or self.setup, self.cfg.sim, self.cfg.system
        bins = su.window_bins
        true_range = self.scene.range_m.expand(sim.trials) if self.scene.range_m.numel() == 1 else self.scene.range_m
        true_beat = beat_frequency_hz(true_range, su.chirp_rate_hz_s, self.scene.gate_m) + su.beat_doppler_hz
        true_idx = (torch.round(true_beat * s.pulse_length_s).long() - bins.start).clamp(0, len(bins) - 1)
        return true_range, true_beat, true_idx

    def _common_results(self, runtime_s: float, true_beat) -> dict[str, Any]:
        cfg, s, sim = self.cfg, self.cfg.system, self.cfg.sim
        p_in = float(self.scene.input_power_w.mean())
        return {
            "fidelity": self.fidelity, "fidelity_requested": sim.fidelity, "fidelity_reason": self.fidelity_reason,
            "detector": cfg.receiver.detector, "chirp_direction": s.chirp_direction,
            "trials": sim.trials, "pulses": sim.pulses, "dtype": sim.dtype,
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

    def _read_out(self, Y: torch.Tensor, setup: Setup, pulses: int) -> tuple[dict[str, Any], torch.Tensor]:
        """Output SNR and detection of one direction's integrated spectra, and its range estimates."""
        cfg, s = self.cfg, self.cfg.system
        _, _, true_idx = self._truth(setup)
        est = estimate_range_m(Y, setup.window_bins.start, 1 / s.pulse_length_s, setup.chirp_rate_hz_s,
                               self.scene.gate_m, cfg.receiver.estimator, self.level.dft_length)
        if setup.impairments.noncoherent:  # the threshold of the mean of `pulses` exponential powers
            detected = detect_noncoherent(Y, true_idx, cfg.receiver.detection_pfa, pulses)
        else:
            detected = detect(Y, true_idx, cfg.receiver.detection_pfa)
        out = output_snr(Y, true_idx)
        out["detection_probability"] = float(detected.double().mean())
        return out, est

    def _outcome(self, Y: torch.Tensor, taps: dict, runtime_s: float) -> Outcome:
        """The figures of merit from the integrated spectra ``Y`` ``(directions, trials, K)``.

        ``up_down``: the up chirps' beat is ``f_R + f_D``, the down chirps' (mirrored)
        ``f_R - f_D`` for the I/Q receiver, so the mean of the two range estimates is free of the
        range-Doppler coupling and half their difference, times ``2|k|/c``, estimates ``f_D``.
        The ``range_*`` keys come from that mean; ``output_snr*`` and ``detection_probability``
        from the up chirps (the down chirps' under ``*_down``).
        """
        cfg = self.cfg
        true_range, true_beat, _ = self._truth()
        reads = [self._read_out(Y[d], level.setup, len(pulses)) for d, (level, pulses) in enumerate(self.directions)]
        est = reads[0][1] if len(reads) == 1 else 0.5 * (reads[0][1] + reads[1][1])
        err = est - true_range
        results = self._common_results(runtime_s, true_beat)
        results.update(reads[0][0])
        results.update({
            "range_rmse_m": float(torch.sqrt(torch.mean(err**2))),
            "range_bias_m": float(err.mean()),
            "range_std_m": float(err.std()) if cfg.sim.trials > 1 else 0.0,
        })
        if self.up_down:
            results.update(self._up_down_results(reads, true_range))
        beat_axis, range_axis = self._axes()
        rates = {t: self.level.tap_rate_hz(t.removesuffix("_down")) for t in taps}
        return Outcome(results, Y[0], beat_axis, range_axis, est, true_range, taps, rates,
                       Y[1] if self.up_down else None)

    def _up_down_results(self, reads, true_range) -> dict[str, Any]:
        """The down chirps' SNR and detection, each direction's (Doppler-coupled) range error, and
        the Doppler estimate ``f_D = |k|*(R_up - R_down)/c`` (I/Q only: the envelope detector
        discards the IF carrier, so its beat carries no Doppler and the key is ``None``)."""
        (up, est_up), (down, est_down) = reads
        k = self.setup.chirp_rate_hz_s
        res = {f"{key}_down": down[key] for key in ("output_snr", "output_snr_db", "output_snr_db_ci95",
                                                     "detection_probability")}
        res["range_bias_up_m"] = float((est_up - true_range).mean())
        res["range_bias_down_m"] = float((est_down - true_range).mean())
        f_true = self.setup.doppler_hz
        res["doppler_true_hz"] = f_true
        if self.cfg.receiver.detector == "iq":
            f_est = k * (est_up - est_down) / SPEED_OF_LIGHT_M_S
            res["doppler_estimate_hz"] = float(f_est.mean())
            res["doppler_rmse_hz"] = float(torch.sqrt(torch.mean((f_est - f_true) ** 2)))
            res["range_rate_estimate_m_s"] = float(-f_est.mean() * self.cfg.system.wavelength_m / 2)
        else:
            res["doppler_estimate_hz"] = res["doppler_rmse_hz"] = res["range_rate_estimate_m_s"] = None
        return res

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
