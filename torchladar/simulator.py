"""The simulator: a configuration in, a batched Monte Carlo run of the whole transceiver out.

:class:`Simulator` wires the pieces in the order a sample travels:
chirp (:mod:`~torchladar.waveform`) -> target delay and power (:mod:`~torchladar.scene`) ->
square-law detection and noise (:mod:`~torchladar.photodetector`) -> receiver chain
(:mod:`~torchladar.receiver`) -> range read-out and figures of merit (:mod:`~torchladar.estimation`).

What it does not need to do, it does not do:

* the deterministic photocurrent (fields, square law, photoreceiver, BPF1) is computed once
  per scene in float64 and broadcast over trials and pulses;
* noise is drawn directly as the DFT bins that survive the photoreceiver and BPF1, per trial
  from its own stream (:mod:`~torchladar.rng`), so chunking never changes a result;
* a noise source with zero PSD draws nothing; a noise-free run computes one pulse;
* only tapped intermediates are kept; trials run in chunks sized to ``sim.max_memory_gb``.

>>> from torchladar.app import compose
>>> cfg = compose(["sim.trials=2", "sim.pulses=1", "scene.input_power_dbm=-60"])
>>> out = Simulator.from_config(cfg).run()
>>> out.results["output_snr_db"] > 30
True
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field
from typing import Any

import torch
from tqdm.auto import tqdm

from torchladar.budget import beat_frequency_hz
from torchladar.config import validate
from torchladar.estimation import detect, estimate_range_m, output_snr
from torchladar.photodetector import (
    lo_field, photodiode_noise_psd_a2_hz, received_field, square_law, white_noise_spectrum,
)
from torchladar.receiver import Receiver
from torchladar.scene import Scene
from torchladar.signal import Signal
from torchladar.units import dbm_to_watts, watts_to_dbm
from torchladar.waveform import chirp, modulation_envelope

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


class Simulator:
    """A batched run of the configured scene. Build it with :meth:`from_config`."""

    def __init__(self, cfg: Any, scene: Scene):
        validate(cfg)
        s, sim = cfg.system, cfg.sim
        self.cfg, self.scene = cfg, scene
        self.device = resolve_device(sim.device)
        self.dtype = DTYPES[sim.dtype]
        self.sample_rate_hz = float(sim.passband_sample_rate_hz)
        self.n = round(s.pulse_length_s * self.sample_rate_hz)
        self.chirp_rate_hz_s = s.chirp_bandwidth_hz / s.pulse_length_s
        self.receiver = Receiver.from_config(s, cfg.receiver, self.sample_rate_hz, self.n,
                                             decimate=sim.decimate_dechirp)
        self.taps = tuple(sim.taps)
        bad = [t for t in self.taps if t not in self.receiver.tap_names + ("y_ret", "y_LO", "za")]
        if bad:
            from torchladar.config import ConfigError

            raise ConfigError(f"sim.taps = {bad} is invalid for receiver.detector = "
                              f"{cfg.receiver.detector!r}: its taps are y_ret, y_LO, za, "
                              + ", ".join(self.receiver.tap_names))
        self.noise_psd_a2_hz = photodiode_noise_psd_a2_hz(
            s.responsivity_a_w, s.nep_w_rthz, s.lo_power_w, scene.power_w(), s.dark_current_a,
            thermal=sim.thermal_noise, shot=sim.shot_noise,
            amplifier_noise_figure_db=s.rf_amplifier_noise_figure_db if s.rf_amplifier else None,
            load_resistance_ohm=s.load_resistance_ohm)
        self.noise_free = bool(torch.all(self.noise_psd_a2_hz == 0))
        self._noise_bins = self._band_bins(stop_before=None)
        self._photoreceiver_bins = self._band_bins(stop_before="bpf1")
        self._signal_cache: tuple | None = None

    @classmethod
    def from_config(cls, cfg: Any, budget=None, range_m=None, input_power_w=None) -> "Simulator":
        """Build from a composed config; ``range_m``/``input_power_w`` tensors override the scene."""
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
                      input_power_w, cfg.scene.phase_rad)
        return cls(cfg, scene)

    # ------------------------------------------------------------------------------ the plan

    def _band_bins(self, stop_before: str | None) -> tuple[int, int]:
        """rfft bins where the front end (up to ``stop_before``) passes anything."""
        ones = Signal.from_spectrum(torch.ones(self.n // 2 + 1, dtype=torch.complex128), self.n,
                                    self.sample_rate_hz, False)
        nz = torch.nonzero(self.receiver.front_end(ones, stop_before).spectrum().abs() > 0).flatten()
        return (int(nz[0]), int(nz[-1]) + 1) if nz.numel() else (0, 0)

    def chunk_trials(self) -> int:
        """Trials per chunk for the memory budget (about 8 complex copies of a trial's pulses)."""
        item = torch.empty((), dtype=self.dtype).element_size() * 2
        pulses = 1 if self.noise_free else self.cfg.sim.pulses
        per_trial = 8 * pulses * self.n * item
        return max(1, min(self.cfg.sim.trials, int(self.cfg.sim.max_memory_gb * 2**30 // per_trial)))

    def plan(self) -> list[dict[str, Any]]:
        """The stages that will run: name, domain, rate, shape per trial, dtype, notes."""
        sim, n, fs = self.cfg.sim, self.n, self.sample_rate_hz
        pulses = 1 if self.noise_free else sim.pulses
        scene_rows = self.scene.range_m.numel() if self.scene.per_trial else 1
        k0, k1 = self._noise_bins
        rows = [
            dict(stage="waveform+scene", domain="samples", rate_hz=fs, shape=[scene_rows, 1, n], dtype="float64",
                 note="chirp, fields; once per scene, broadcast over trials and pulses"),
            dict(stage="square_law", domain="samples", rate_hz=fs, shape=[scene_rows, 1, n], dtype="float64",
                 note="resp*|E_r + E_lo|^2"),
            dict(stage="noise", domain="spectrum", rate_hz=fs, shape=[pulses, k1 - k0], dtype=sim.dtype,
                 note="skipped: zero PSD" if self.noise_free else
                 f"{2 * pulses * (k1 - k0)} normals per trial, bins {k0}..{k1 - 1} only"),
        ]
        for name in self.receiver.front:
            rows.append(dict(stage=name, domain="spectrum", rate_hz=fs, shape=[scene_rows, 1, n // 2 + 1],
                             dtype="float64", note="deterministic part; noise added after"))
        rate, m, cplx = fs, n, False
        for name, stage in self.receiver.back.items():
            if name in ("resample", "iq_demodulator") and self.receiver.dechirp_rate_hz:
                rate = self.receiver.dechirp_rate_hz
                m = round(n * rate / fs)
                cplx = cplx or name == "iq_demodulator"
            if isinstance(stage, torch.nn.Identity):
                continue
            domain = "samples" if name in ("detector", "dechirp") else "spectrum"
            rows.append(dict(stage=name, domain=domain, rate_hz=rate, shape=[pulses, m], dtype=sim.dtype,
                             note="complex" if cplx else "real"))
        K = len(self.receiver.range_bins(n, fs))
        rows.append(dict(stage="range_spectrum", domain="spectrum", rate_hz=rate, shape=[pulses, K],
                         dtype=sim.dtype, note=f"bins 1..{K} of the range window"))
        rows.append(dict(stage="integration", domain="spectrum", rate_hz=rate, shape=[K], dtype=sim.dtype,
                         note="skipped: one pulse" if pulses == 1 else f"mean of {pulses} pulses"))
        return rows

    def plan_text(self) -> str:
        chunk = self.chunk_trials()
        chunks = math.ceil(self.cfg.sim.trials / chunk)
        lines = [f"plan: {self.cfg.sim.trials} trials in {chunks} chunk(s) of <= {chunk}, "
                 f"n = {self.n} samples per pulse at {self.sample_rate_hz / 1e9:g} GS/s, device {self.device}"]
        for r in self.plan():
            lines.append(f"  {r['stage']:<16} {r['domain']:<8} {r['rate_hz'] / 1e9:>7.3f} GS/s  "
                         f"{str(r['shape']):<18} {r['dtype']:<8} {r['note']}")
        return "\n".join(lines)

    # ------------------------------------------------------------------------- deterministic part

    def deterministic(self, scene: Scene, want=()) -> tuple[torch.Tensor, torch.Tensor | None, dict]:
        """Spectra (after BPF1, and after the photoreceiver if ``z`` is tapped) of the noise-free
        photocurrent, float64 -> the simulation dtype; plus the field/photocurrent taps."""
        s, sim, dev = self.cfg.system, self.cfg.sim, self.device
        t = torch.arange(self.n, dtype=torch.float64, device=dev) / self.sample_rate_hz
        dtau = scene.delay_offset_s().to(dev)
        m = chirp(t - dtau, s.chirp_start_hz, self.chirp_rate_hz_s, s.pulse_length_s, s.chirp_phase_rad)
        env = modulation_envelope(m, s.modulation_index, s.modulation)
        e_r = received_field(t, env, scene.power_w().to(dev), sim.passband_carrier_hz, dtau, scene.phase_rad)
        e_lo = lo_field(t, s.lo_power_w, sim.passband_carrier_hz, s.if_offset_hz)
        za = square_law(e_r, e_lo, s.responsivity_a_w, s.polarization_angle_rad)
        taps = {k: v for k, v in (("y_ret", e_r), ("y_LO", e_lo.expand_as(e_r)), ("za", za)) if k in want}
        za_sig = Signal.from_samples(za, self.sample_rate_hz)
        cdtype = torch.complex64 if self.dtype == torch.float32 else torch.complex128
        z_filt = self.receiver.front_end(za_sig).spectrum().to(cdtype)
        z = self.receiver.front_end(za_sig, "bpf1").spectrum().to(cdtype) if "z" in want else None
        return z_filt, z, taps

    def _noise(self, trials: range, pulses: int, bins: tuple[int, int], stream: int, psd) -> torch.Tensor:
        full = torch.zeros((len(trials), pulses, self.n // 2 + 1), device=self.device,
                           dtype=torch.complex64 if self.dtype == torch.float32 else torch.complex128)
        full[..., bins[0]:bins[1]] = white_noise_spectrum(
            psd, self.n, self.sample_rate_hz, bins, trials, pulses, self.cfg.sim.seed, stream,
            self.dtype, self.device)
        return full

    # --------------------------------------------------------------------------------- the run

    def run_chunk(self, trials: range, want=(), pulses: int | None = None) -> tuple[torch.Tensor, dict]:
        """Integrated range spectra ``(len(trials), K)`` (or ``(1, K)`` noise-free) and taps.

        ``pulses`` (default ``sim.pulses``): the first pulses of each trial are the same
        whatever the count, so ``pulses=1`` is a cheap snapshot of pulse 0.
        """
        pulses = self.cfg.sim.pulses if pulses is None else pulses
        scene = self.scene.select(slice(trials.start, trials.stop)) if self.scene.per_trial else self.scene
        taps: dict[str, torch.Tensor] = {}
        if self.scene.per_trial or want:
            z_filt, z, taps = self.deterministic(scene, want)
        else:
            if self._signal_cache is None:
                self._signal_cache = self.deterministic(scene)[:1]
            (z_filt,) = self._signal_cache
            z = None
        fs, n = self.sample_rate_hz, self.n
        if not self.noise_free:
            psd = self.noise_psd_a2_hz
            if self.scene.per_trial and psd.numel() > 1:
                psd = psd[trials.start:trials.stop]
            noise = self._noise(trials, pulses, self._noise_bins, 0, psd)
            if "z" in want:
                wide = self._noise(trials, pulses, self._photoreceiver_bins, 1, psd)
                k0, k1 = self._noise_bins
                wide[..., k0:k1] = noise[..., k0:k1]
                zn = self.receiver.front_end(Signal.from_spectrum(wide, n, fs, False), "bpf1").spectrum()
                taps["z"] = Signal.from_spectrum(z + zn, n, fs, False).samples()
            noise = self.receiver.front_end(Signal.from_spectrum(noise, n, fs, False)).spectrum()
            spec = z_filt + noise
        else:
            spec = z_filt
            if "z" in want:
                taps["z"] = Signal.from_spectrum(z, n, fs, False).samples()
        y = self.receiver.back_end(Signal.from_spectrum(spec, n, fs, False), want, taps)
        return y, taps

    def run(self, progress: bool | None = None) -> Outcome:
        """Run all trials (in memory-bounded chunks) and compute the figures of merit."""
        sim, s = self.cfg.sim, self.cfg.system
        if self.device.type == "cuda":
            torch.cuda.synchronize()
        start = time.perf_counter()
        chunk = self.chunk_trials()
        starts = range(0, sim.trials, chunk)
        show = sys.stderr.isatty() and len(starts) > 1 if progress is None else progress
        spectra, tap_parts = [], {}
        with torch.no_grad():
            for a in tqdm(starts, desc="trials", unit="chunk", disable=not show):
                y, taps = self.run_chunk(range(a, min(a + chunk, sim.trials)), self.taps)
                spectra.append(y)
                for k, v in taps.items():
                    tap_parts.setdefault(k, []).append(v)
                if self.noise_free and not self.scene.per_trial and not self.taps:
                    break  # every trial is the same
        if self.device.type == "cuda":
            torch.cuda.synchronize()
        runtime = time.perf_counter() - start
        Y = torch.cat(spectra).cpu()
        if Y.shape[0] == 1 and sim.trials > 1:
            Y = Y.expand(sim.trials, -1)
        return self._outcome(Y, {k: torch.cat(v).cpu() for k, v in tap_parts.items()}, runtime)

    def _outcome(self, Y: torch.Tensor, taps: dict, runtime_s: float) -> Outcome:
        cfg, s, sim = self.cfg, self.cfg.system, self.cfg.sim
        bins = self.receiver.range_bins(self.n, self.sample_rate_hz)
        bin_hz = 1.0 / s.pulse_length_s
        beat_axis = torch.arange(bins.start, bins.stop, dtype=torch.float64) * bin_hz
        true_range = self.scene.range_m.expand(sim.trials) if not self.scene.per_trial else self.scene.range_m
        true_beat = beat_frequency_hz(true_range, self.chirp_rate_hz_s, self.scene.gate_m)
        true_idx = (torch.round(true_beat / bin_hz).long() - bins.start).clamp(0, len(bins) - 1)
        dft_len = round(self.n * (self.receiver.dechirp_rate_hz or self.sample_rate_hz) / self.sample_rate_hz)
        est = estimate_range_m(Y, bins.start, bin_hz, self.chirp_rate_hz_s, self.scene.gate_m,
                               cfg.receiver.estimator, dft_len)
        err = est - true_range
        snr = output_snr(Y, true_idx)
        detected = detect(Y, true_idx, cfg.receiver.detection_pfa)
        p_in = self.scene.input_power_w
        rates = {t: self.tap_rate_hz(t) for t in taps}
        results = {
            "fidelity": sim.fidelity, "detector": cfg.receiver.detector, "trials": sim.trials,
            "pulses": sim.pulses, "dtype": sim.dtype, "device": str(self.device), "seed": sim.seed,
            "input_power_w": float(p_in.mean()), "input_power_dbm": float(watts_to_dbm(float(p_in.mean()))),
            "beat_frequency_hz": float(true_beat.mean()),
            **snr,
            "range_rmse_m": float(torch.sqrt(torch.mean(err**2))),
            "range_bias_m": float(err.mean()),
            "range_std_m": float(err.std()) if sim.trials > 1 else 0.0,
            "range_resolution_m": 299_792_458.0 / (2 * s.chirp_bandwidth_hz),
            "detection_probability": float(detected.double().mean()),
            "detection_pfa": cfg.receiver.detection_pfa,
            "noise_psd_a2_hz": float(self.noise_psd_a2_hz.mean()),
            "runtime_s": runtime_s,
            "runtime_per_pulse_s": runtime_s / (sim.trials * sim.pulses),
            "stages": self.plan(),
        }
        range_axis = self.scene.gate_m + 299_792_458.0 * beat_axis / (2 * self.chirp_rate_hz_s)
        return Outcome(results, Y, beat_axis, range_axis, est, true_range, taps, rates)

    def tap_rate_hz(self, tap: str) -> float:
        """Sample rate of a tap (for ``presum_fft``: its bin spacing 1/T)."""
        if tap in ("mult", "iq") and self.receiver.dechirp_rate_hz:
            return self.receiver.dechirp_rate_hz
        if tap == "presum_fft":
            return 1.0 / self.cfg.system.pulse_length_s
        return self.sample_rate_hz

    def snapshot(self) -> tuple[dict[str, torch.Tensor], dict[str, float]]:
        """Every tap of trial 0, pulse 0 (one pulse: cheap), for figures; with their rates."""
        want = ("y_ret", "y_LO", "za") + self.receiver.tap_names
        with torch.no_grad():
            _, taps = self.run_chunk(range(0, 1), want, pulses=1)
        return ({k: v[0, 0].cpu() for k, v in taps.items()}, {k: self.tap_rate_hz(k) for k in taps})
