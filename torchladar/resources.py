"""What a run will need, estimated before it starts: memory and time, checked against the limits.

A run holds three kinds of memory: the working set of the chunk being computed (sized by the
chunker, :mod:`torchladar.chunking`); the arrays kept for the whole run (when the run keeps its
spectra, ``sim.keep_spectra``: the integrated spectra ``(directions, trials, K)`` and the range
estimates of every trial; always: every tapped signal of every trial and pulse); and each
chunk's read-out (:class:`~torchladar.readout.RunReadout`: a complex128 copy of its spectra, the
powers and their masks, about five float64 ``(chunk trials, K)`` arrays), with, at the end, a
second copy of the taps (they are concatenated). The held arrays come out of
``sim.max_memory_gb`` first, and the chunks get what is left. ``sim.keep_spectra`` null keeps the
spectra when they (with the rest of what is held) take at most half the budget, and streams the
trials otherwise: each chunk is read out, its rows go to the per-trial table
(:mod:`torchladar.per_trial`) and its spectra are dropped. A run whose held arrays or read-out
still do not fit the budget is refused, as is a budget larger than the machine's memory.

The run time is estimated from each level's cost per computed sample (:data:`SECONDS_PER_SAMPLE`,
measured on a 2-core x86 CPU and rounded up): an estimate, not a promise; a GPU is faster. A run
estimated above ``sim.max_runtime_s`` is refused; one estimated above an hour is warned about.
Every refusal is a :class:`~torchladar.config.ConfigError` raised before anything is computed.
"""

from __future__ import annotations

import logging
import math
import os
from dataclasses import dataclass
from typing import Any

from torchladar.config import ConfigError
from torchladar.impairments import incoherent_modes

log = logging.getLogger("torchladar")

GB = 2**30
#: seconds per computed sample (trials x pulses x samples per pulse of the level), per level, on
#: the CPU. Measured on a 2-core Xeon shared with other work (float32, the default scene at -75 dBm
#: and as shipped, 8-2000 trials x 8-10 pulses, one or several chunks): passband 1.6e-8 to 3.9e-8
#: (4.9e-9 for the I/Q receiver), if 1.3e-8 to 3.9e-8, baseband 3.2e-8 to 1.2e-7, beat 2e-9 to
#: 6.6e-9, rician 1.5e-8 to 2.5e-8 (per beat-window sample); the table is about 2.5 times the slowest.
SECONDS_PER_SAMPLE = {"passband": 1e-7, "if": 1e-7, "baseband": 2.5e-7, "beat": 2e-8, "rician": 5e-8}
#: seconds per distinct scene of what a level computes once per scene, on the CPU: rician's mean and noise
#: profile took 30 to 140 ms per scene cold (``python -m benchmarks.rician``, a 2-core EPYC; the most with
#: the exact chain's mean), about 2.5 times that here
SECONDS_PER_SCENE = {"rician": 0.25}
#: a run estimated longer than this gets a warning in its plan and its log [s]
WARN_RUNTIME_S = 3600.0
#: per-trial float64 vectors of the read-out (estimates, truth, errors, detections, ...)
READOUT_VECTORS = 8
#: float64 (trials, K) arrays at the read-out's peak (``power_spectrum``: a complex128 copy, the
#: squares of its parts and their sum)
READOUT_SPECTRA = 5


@dataclass
class Resources:
    """The estimate of one run (bytes and seconds)."""

    chunk_bytes: float  # the working set of one chunk
    held_bytes: float  # spectra (when kept) and taps kept for the whole run
    end_bytes: float  # the held arrays with a chunk's read-out, and the taps' concatenation
    runtime_s: float  # compute time on the CPU (an estimate)
    machine_bytes: float  # the memory of the device the chunks run on
    machine: str  # what machine_bytes is
    kept: bool = True  # the run keeps its spectra (else it streams its trials)

    @property
    def peak_bytes(self) -> float:
        return max(self.chunk_bytes + self.held_bytes, self.end_bytes)

    def lines(self, max_memory_gb: float, max_runtime_s: float | None) -> list[str]:
        """The plan's lines about it."""
        limit = "no limit" if max_runtime_s is None else f"sim.max_runtime_s = {max_runtime_s:g} s"
        held = "spectra and taps" if self.kept else "taps (trials streamed: no spectra kept)"
        out = [f"  memory (estimate): peak {_gb(self.peak_bytes)}: one chunk {_gb(self.chunk_bytes)} + {held} held "
               f"for the run {_gb(self.held_bytes)}, with the read-out {_gb(self.end_bytes)}; "
               f"sim.max_memory_gb = {max_memory_gb:g}, {self.machine} {_gb(self.machine_bytes)}",
               f"  run time (estimate): {_duration(self.runtime_s)} of compute, from the level's speed measured on a "
               f"2-core CPU ({limit})"]
        if self.runtime_s > WARN_RUNTIME_S:
            out.append(f"  WARNING: this run is estimated to take {_duration(self.runtime_s)} (over an hour); "
                       "set sim.max_runtime_s to refuse such runs, or reduce sim.trials or sim.pulses")
        return out


def _gb(n: float) -> str:
    return f"{n / GB:.3g} GB"


def _duration(s: float) -> str:
    if s < 120:
        return f"{s:.3g} s"
    if s < 3 * 3600:
        return f"{s / 60:.3g} min"
    return f"{s / 3600:.3g} h" if s < 3 * 86400 else f"{s / 86400:.3g} days"


def host_memory_bytes() -> tuple[float, str]:
    """This machine's physical memory [bytes] (``os.sysconf``), or the cgroup's limit when lower
    (a Slurm or container job), and what it is."""
    total, what = math.inf, "RAM"
    try:
        total = float(os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        pass
    for path in ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"):
        try:
            text = open(path).read().strip()
        except OSError:
            continue
        if text.isdigit() and float(text) < total:
            total, what = float(text), "cgroup memory limit"
    return total, what


def device_memory_bytes(device) -> tuple[float, str]:
    """The memory the chunks run in: the GPU's for a CUDA device, else the host's."""
    if getattr(device, "type", str(device)) == "cuda":
        import torch  # noqa: PLC0415

        return float(torch.cuda.get_device_properties(device).total_memory), "GPU memory"
    return host_memory_bytes()


def held_bytes(sim: Any, keep: bool) -> float:
    """The arrays a run keeps until its end (see the module docstring) [bytes]; ``keep``: the
    spectra and range estimates of every trial too."""
    cfg, setup = sim.cfg, sim.setup
    if sim.fidelity == "budget":
        return 0.0
    trials, K = cfg.sim.trials, len(setup.window_bins)
    item = 16 if "128" in str(setup.cdtype) else 8
    rows = 1 if sim.noise_free and not sim.scene.per_trial else trials
    spectra = len(sim.directions) * rows * K * item + (len(sim.directions) + 1) * trials * 8 if keep else 0
    return float(spectra + taps_bytes(sim))


def taps_bytes(sim: Any) -> float:
    """Every tapped signal of every trial and pulse [bytes]."""
    if sim.fidelity == "budget" or not sim.taps:
        return 0.0
    setup = sim.setup
    item = 16 if "128" in str(setup.cdtype) else 8
    K, T = len(setup.window_bins), setup.window_s
    per_pulse = sum(K if t == "presum_fft" else round(sim.level.tap_rate_hz(t) * T) for t in sim.taps) * item
    return float(sim.cfg.sim.trials * sim.cfg.sim.pulses * per_pulse)


#: bytes per cell of the range-Doppler read-out (``receiver.cfar.doppler``): the per-pulse spectra
#: (complex128), the complex map, and about six float64 maps (power, box sums, noise, threshold)
MAP_BYTES_PER_CELL = 16 + 16 + 6 * 8


def map_bytes_per_trial(sim: Any) -> float:
    """``receiver.cfar.doppler``: one trial's per-pulse spectra and range-Doppler maps, every
    direction's (:data:`MAP_BYTES_PER_CELL` per pulse and range bin) [bytes]."""
    K = len(sim.setup.window_bins)
    return float(sum(len(d.pulses) for d in sim.directions) * K * MAP_BYTES_PER_CELL)


def readout_bytes(sim: Any, chunk_trials: int) -> float:
    """One chunk's read-out (see the module docstring) [bytes]; the budget level's is its whole
    closed form (:data:`READOUT_VECTORS` per trial, and :data:`READOUT_SPECTRA` window arrays: per
    trial for a per-trial scene, else one, the same expected spectrum in every trial)."""
    K = len(sim.setup.window_bins)
    if sim.fidelity == "budget":
        trials = sim.cfg.sim.trials
        return float(trials * READOUT_VECTORS * 8 + (trials if sim.scene.per_trial else 1) * READOUT_SPECTRA * K * 8)
    return float(chunk_trials * (READOUT_VECTORS * 8 + READOUT_SPECTRA * K * 8))


def runtime_s(sim: Any) -> float:
    """The run's compute time on the CPU, from :data:`SECONDS_PER_SAMPLE` [s]."""
    if sim.fidelity == "budget":
        return 0.0
    level, cfg = sim.level, sim.cfg
    n = getattr(level, "n_beat", None) or level.n
    pulses = 1 if sim.noise_free else cfg.sim.pulses
    trials = 1 if sim.noise_free and not sim.scene.per_trial and not sim.taps else cfg.sim.trials
    total = trials * pulses * n * SECONDS_PER_SAMPLE[sim.fidelity] * incoherent_modes(cfg.system)  # a level per mode
    for scene in getattr(level, "scenes", [level]):  # a per-trial scene's distinct scenes (levels/per_scene.py)
        total += SECONDS_PER_SCENE.get(sim.fidelity, 0.0)
        if sim.fidelity == "rician" and scene.measured:  # a pilot: single pulses of the baseband chain (pairs with
            pairs = 2 if scene.controlled else 1  # its control variate)
            total += pairs * scene.pilot_pulses * scene.pilot_samples * SECONDS_PER_SAMPLE["baseband"]
    return float(total)


def check_held(max_memory_gb: float, held: float, end: float, machine: tuple[float, str], kept: bool,
               requested: bool | None = True, spectra: float | None = None) -> None:
    """The budget fits the machine, and what the run holds (during the chunks and at the end) fits the budget.
    ``kept``: whether the run keeps the spectra of every trial (:func:`spectra_kept`), as ``requested``
    (``sim.keep_spectra``: true, or null and they fit); ``spectra``: their bytes, part of ``held`` (None: not
    known, taken as all of it). Streaming them is advised only where they are kept and take memory."""
    total, what = machine
    if max_memory_gb * GB > total:
        raise ConfigError(f"sim.max_memory_gb = {max_memory_gb:g} is invalid: it exceeds the {what} here "
                          f"({_gb(total)}), and a run that used it would be killed for want of memory: use at most "
                          f"{total / GB:.3g}")
    if max(held, end) >= max_memory_gb * GB:
        spectra = held if spectra is None else spectra
        kept = kept and spectra > 0  # the budget level keeps none: nothing to stream
        setting = ("sim.keep_spectra = true" if requested else
                   "sim.keep_spectra = null: kept, as they fit in half of sim.max_memory_gb")
        kept_text = f"the spectra of every trial ({setting}), " if kept else ""
        parts = (f"{_gb(held)} held for the whole run ({kept_text}the taps of every pulse)" if held > 0 else "")
        readout = f"{_gb(end)} at the end with the read-out" if end > held else ""
        raise ConfigError(f"sim.max_memory_gb = {max_memory_gb:g} is too small for the arrays this run keeps: "
                          f"{', '.join(t for t in (parts, readout) if t)}; "
                          f"need sim.max_memory_gb > {max(held, end) / GB:.3g}, "
                          + (f"or sim.keep_spectra = {'null or false' if requested else 'false'} (stream the trials), "
                             if kept else "")
                          + "or fewer sim.trials, sim.pulses or sim.taps (or split the run over sim.seed)")


def spectra_kept(requested: bool | None, held_kept: float, max_memory_gb: float) -> bool:
    """Whether a run keeps its spectra: as ``sim.keep_spectra`` says, or (null) when what it then
    holds takes at most half of ``sim.max_memory_gb``."""
    return held_kept <= 0.5 * max_memory_gb * GB if requested is None else bool(requested)


#: bytes per row of the per-trial table on disk (9 columns, uncompressed; torchladar.per_trial)
PER_TRIAL_ROW_BYTES = 70


def per_trial_bytes(sim: Any) -> float:
    """The per-trial table's size on disk: a row per trial and chirp direction [bytes]."""
    return 0.0 if sim.fidelity == "budget" else float(sim.cfg.sim.trials * len(sim.directions) * PER_TRIAL_ROW_BYTES)


def check_disk(need: float, directory: Any) -> None:
    """The per-trial table fits the free space where it is written."""
    import shutil  # noqa: PLC0415

    free = float(shutil.disk_usage(directory).free)
    if need > free:
        raise ConfigError(f"sim.per_trial_file = true needs about {_gb(need)} of disk for the per-trial table of "
                          f"this run, and {directory} has {_gb(free)} free: set sim.per_trial_file=false, or reduce "
                          "sim.trials (or split the run over sim.seed)")


def check_runtime(estimate_s: float, max_runtime_s: float | None) -> None:
    """A run estimated above ``sim.max_runtime_s`` is refused; above an hour, warned about."""
    if max_runtime_s is not None and estimate_s > max_runtime_s:
        raise ConfigError(f"sim.max_runtime_s = {max_runtime_s:g} is exceeded: this run is estimated at "
                          f"{_duration(estimate_s)} of compute (sim.trials x sim.pulses x samples per pulse x the "
                          "level's cost per sample, an estimate): raise sim.max_runtime_s, set it to null, or "
                          "reduce sim.trials or sim.pulses")
    if estimate_s > WARN_RUNTIME_S:
        log.warning("this run is estimated to take %s of compute (over an hour)", _duration(estimate_s))
