"""Benchmark the fidelity ladder: run time against error, scaling, floors, the targets, memory.

    python -m torchladar.bench [--quick] [--out docs/benchmarks.md] [--calibration torchladar/calibration.json]
                               [--threads 1,2] [--no-baseline]
    python -m torchladar.bench --memory --pulses 100000 [--out docs/benchmarks.md]
    python -m torchladar.bench --render benchmarks/results/bench.json [--out docs/benchmarks.md]

One process measures, on a fixed grid of scenes, every level of the ladder (``passband``,
``if``, ``baseband``, ``beat``, ``budget``; DESIGN.md "Fidelity ladder") against ``passband``:

* **grid**: both receivers (``envelope``, ``iq``) x input powers (default -95, -84, -72, -59,
  -50 dBm: a photodiode CNR (:func:`torchladar.levels.auto.scene_cnr_db`) of about -31, -20,
  -8, +5, +14 dB, i.e. far below, below, near, above and far above the envelope detector's
  threshold) x 1 and 10 pulses; everything else is ``conf/config.yaml``'s default scene.
* **error against passband** on the same scene, each with its Monte Carlo (MC) standard
  uncertainty ``sigma``: output-SNR difference [dB] (the delta method on the per-trial signal
  power ``|Y_i[k_t]|**2`` and noise level, DESIGN.md's estimator), range-RMSE ratio (delta
  method on the per-trial squared errors) and detection-probability difference (binomial).
  ``passband`` and ``if`` draw the same noise for a seed (the same in-band DFT bins), so their
  comparison is paired (per-trial covariances); ``baseband`` and ``beat`` run on other seeds,
  so they are independent of the passband run and their variances add; ``budget`` has no MC
  uncertainty (passband's alone counts). An error with ``|error| < 2*sigma`` is reported as
  *within MC*. The sigmas are checked against the scatter over seeds (``sigma_check``).
* **float32 against float64** per level on the same seed: the normals are drawn in float32 in
  both (:mod:`torchladar.rng`), so the difference is pure arithmetic precision.
* **run time** per pulse (``trials x pulses``; the whole run including building the
  simulator, divided by trials x pulses), interleaved rounds of all levels, the levels'
  floors and the NumPy/SciPy float64 baseline (``benchmarks/numpy_baseline.py``, envelope
  receiver only: the baseline has no I/Q chain) in one process; median and minimum over the
  rounds. The machine may be shared: before each sample the script waits briefly for other
  processes to go quiet (from /proc/stat) and marks samples during which they used more than
  ``--busy-limit`` cores as contended; the summaries use the uncontended samples where a case
  has at least 3. Each level is timed on an ensemble that amortises its once-per-scene work
  (default: passband/if 32 x 1 and 8 x 10, baseband 256 x 1 and 32 x 10, beat 1024 x 1 and
  1024 x 10, budget 64 x 1 and 64 x 10 trials x pulses). The beat level folds N pulses into one
  noise draw of 1/N the variance when no per-pulse taps are requested, so its time per pulse
  falls with the pulse count.
* **throughput**: time samples per second at the level's own rate, a *sample* being one time
  sample of one pulse of one trial of the signal the level simulates (passband/if: the real
  photocurrent at 10 GS/s, 400 000 per 40 us pulse; baseband: the complex envelope at 1.25 GS/s,
  50 000; beat: the beat signal at 2(K+1)/T, 858), counted for every pulse even where the beat
  level folds them; and the passband-equivalent rate (400 000 samples per pulse for all).
* **floors**: the random numbers and FFTs a level's plan cannot avoid, timed as bare torch
  calls of the same shapes and dtypes (``floor``: one ``torch.randn`` for the whole ensemble;
  ``floor_streams``: the same with the package's per-trial generators,
  :func:`torchladar.rng.randn_per_trial`), and each level's time over its floor.
* **scaling** (envelope receiver, float32): time against trials (pulses = 1), against pulses
  (trials = 1), and per pulse against samples per pulse (``system.pulse_length_s`` 10, 20, 40,
  80 us, ``system.pri_s`` = max(100 us, 2T), and ``scene.gate_m`` = ``scene.range_m`` - 100 m x
  T/40 us, which keeps the beat at 4.33 MHz inside the range window) for passband, baseband,
  beat; "linear in trials x pulses from 16 up" is an affine fit over the points with
  trials x pulses >= 16 (largest relative residual).
* **auto** on the default scene (``python -m torchladar``: 600 km, the link budget's power,
  envelope receiver, 8 trials x 10 pulses): the level it picks with the calibration just
  written, its speed-up over passband (interleaved) and its error.

Outputs: ``benchmarks/results/bench.json`` (everything, every timing sample) and ``bench.csv``
(long format: kind, detector, level, dtype, power, CNR, pulses, trials, x, metric, value, sigma),
the sections "## Fidelity ladder: run time against error", "## Scaling", "## Floors" and
"## Targets" of ``--out`` (other sections are kept), ``docs/figures/pareto.png`` and
``docs/figures/scaling.png`` (next to ``--out``), and ``--calibration``: the table
:mod:`torchladar.levels.auto` reads (``entries``: per detector x level x grid CNR x pulses,
``snr_error_db`` = level minus passband, ``snr_error_sigma_db``, ``relative_cost`` = time per
pulse over passband's, ``pulses``, and ``generated_by``). ``auto`` takes, for a scene, the row
of the nearest CNR and does not look at ``pulses``; of two rows at the same CNR the first
wins, so rows of the same (detector, level, CNR) are written worst bound first. Where the
error cannot be measured (passband or the level has no measurable signal, S <= N), the row
has ``"measurable": false`` and ``snr_error_sigma_db`` = 99 dB, so that ``auto`` never picks the
level there.

``--quick``: a ~1 minute smoke run on a small grid (-72 dBm, 1 pulse, few trials, 2 rounds);
it writes ``benchmarks/results/bench_quick.{json,csv}`` and touches the docs and the
calibration only where ``--out``/``--calibration`` are given.

``--threads``: the torch thread counts timed (default 1 and torch's default; the first one is
used for the tables, the calibration's ``relative_cost`` and the scaling curves). On a shared
2-core machine a second thread stalls at every parallel region while another process holds a
core, so the 1-thread numbers are the robust ones (and the baseline's thread count). The
accuracy phases run with one core left to the other processes. ``conf/`` is copied at the
start, so edits to the working tree during a run do not change what it composes; partial
results go to ``bench.partial.json`` after each phase.

``--memory --pulses N``: runs the passband level (envelope, float32) on N pulses
(``N/--pulses-per-trial`` trials x ``--pulses-per-trial`` pulses, default 10) with
``sim.max_memory_gb=--max-memory-gb`` (2) in a subprocess, and reports its peak resident
memory (``VmHWM`` from /proc/self/status at the end) next to that of the same subprocess on
one trial; then one trial of ``--single-trial-pulses`` (2048) pulses, more than the budget
holds, so that its pulses run in chunks; with ``--compare-malloc`` also the main run with
glibc's mmap threshold pinned (``MALLOC_MMAP_THRESHOLD_=65536``), which separates heap
fragmentation from the working set; writes ``benchmarks/results/memory.json`` and the section
"## Memory" of ``--out``.

``--render bench.json``: re-renders the sections and figures from saved numbers (no
measurements; the verdicts are recomputed with this code, and the sections say so).
"""

from __future__ import annotations

import argparse
import csv
import datetime as _dt
import importlib.util
import json
import math
import os
import platform
import statistics
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch

from torchladar import app as _app
from torchladar.budget import beat_frequency_hz
from torchladar.estimation import GUARD_BINS, detect
from torchladar.levels.auto import choose, scene_cnr_db
from torchladar.machine import cpu_snapshot, other_load
from torchladar.rng import randn_per_trial
from torchladar.simulator import Simulator
from torchladar.units import dbm_to_watts

ROOT = Path(__file__).resolve().parent.parent
LEVELS = ("passband", "if", "baseband", "beat", "budget")
DETECTORS = ("envelope", "iq")
REGIMES = {-95.0: "far below", -84.0: "below", -72.0: "near", -59.0: "above", -50.0: "far above"}
HEADINGS = {
    "ladder": "## Fidelity ladder: run time against error",
    "scaling": "## Scaling",
    "floors": "## Floors",
    "targets": "## Targets",
    "memory": "## Memory",
}
UNMEASURABLE_SIGMA_DB = 99.0
PASSBAND_SAMPLES = 400_000


# ------------------------------------------------------------------------------------ plans


@dataclass
class Plan:
    """What one invocation measures (the default grid, or ``--quick``'s)."""

    powers_dbm: list[float]
    pulses: list[int]
    trials: dict[str, dict[int, int]]  # accuracy ensembles: level -> pulses -> trials
    seeds: dict[str, int]
    precision_powers: list[float]
    precision_trials: int
    timing_power_dbm: float
    timing_trials: dict[str, dict[int, int]]
    rounds: int
    baseline_ensemble: tuple[int, int]
    scaling_counts: list[int]
    scaling_lengths_us: list[float]
    scaling_length_trials: dict[str, int]
    scaling_repeats: int
    sigma_check_seeds: int
    sigma_check_trials: dict[str, int]
    auto_rounds: int
    max_timing_s: float
    max_wait_total_s: float
    threads: list[int] = field(default_factory=lambda: [1])  # timing thread counts; the first is primary
    time_float64: bool = True


def default_plan() -> Plan:
    return Plan(
        powers_dbm=[-95.0, -84.0, -72.0, -59.0, -50.0], pulses=[1, 10],
        trials={"passband": {1: 64, 10: 32}, "if": {1: 32, 10: 16}, "baseband": {1: 256, 10: 64},
                "beat": {1: 4096, 10: 4096}, "budget": {1: 64, 10: 32}},
        seeds={"passband": 0, "if": 0, "baseband": 1, "beat": 2, "budget": 0},
        precision_powers=[-84.0, -72.0, -59.0], precision_trials=8,
        timing_power_dbm=-72.0,
        timing_trials={"passband": {1: 32, 10: 4}, "if": {1: 32, 10: 4}, "baseband": {1: 256, 10: 16},
                       "beat": {1: 1024, 10: 1024}, "budget": {1: 32, 10: 32}},
        rounds=5, baseline_ensemble=(2, 2),
        scaling_counts=[1, 4, 16, 32, 64, 128, 256], scaling_lengths_us=[10.0, 20.0, 40.0, 80.0],
        scaling_length_trials={"passband": 16, "baseband": 64, "beat": 256}, scaling_repeats=2,
        sigma_check_seeds=8, sigma_check_trials={"passband": 16, "baseband": 64, "beat": 512},
        auto_rounds=4, max_timing_s=240.0, max_wait_total_s=45.0,
    )


def quick_plan() -> Plan:
    return Plan(
        powers_dbm=[-72.0], pulses=[1],
        trials={"passband": {1: 16}, "if": {1: 8}, "baseband": {1: 64}, "beat": {1: 512}, "budget": {1: 16}},
        seeds={"passband": 0, "if": 0, "baseband": 1, "beat": 2, "budget": 0},
        precision_powers=[-72.0], precision_trials=4,
        timing_power_dbm=-72.0,
        timing_trials={"passband": {1: 8}, "if": {1: 8}, "baseband": {1: 32}, "beat": {1: 256}, "budget": {1: 16}},
        rounds=2, baseline_ensemble=(1, 2),
        scaling_counts=[1, 4, 16, 64], scaling_lengths_us=[20.0, 40.0],
        scaling_length_trials={"passband": 4, "baseband": 16, "beat": 64}, scaling_repeats=1,
        sigma_check_seeds=3, sigma_check_trials={"passband": 8, "baseband": 32, "beat": 128},
        auto_rounds=2, max_timing_s=40.0, max_wait_total_s=5.0, time_float64=False,
    )


# ------------------------------------------------------------------------------ machine, load


def machine() -> dict:
    from torchladar.machine import cpu_model

    model = cpu_model()
    try:
        import scipy

        scipy_version = scipy.__version__
    except ImportError:
        scipy_version = None
    return {"cpu_model": model, "logical_cpus": os.cpu_count(),
            "cpus_available": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
            "torch": torch.__version__, "torch_num_threads": torch.get_num_threads(),
            "torch_mkl": torch.backends.mkl.is_available(), "numpy": np.__version__, "scipy": scipy_version,
            "python": platform.python_version(), "platform": platform.platform()}


def code_state() -> dict:
    """The commit and a digest of the package's working-tree sources the run imported."""
    import hashlib

    out: dict[str, Any] = {}
    try:
        out["commit"] = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True,
                                       check=True).stdout.strip()
        out["modified"] = subprocess.run(["git", "status", "--porcelain", "torchladar", "conf"], cwd=ROOT,
                                         capture_output=True, text=True, check=True).stdout.split("\n")[:60]
    except (OSError, subprocess.CalledProcessError):
        pass
    h = hashlib.sha1()
    for f in sorted((ROOT / "torchladar").rglob("*.py")):
        h.update(f.read_bytes())
    out["torchladar_sources_sha1"] = h.hexdigest()
    return out


def loadavg() -> list[str]:
    try:
        return Path("/proc/loadavg").read_text().split()[:3]
    except OSError:
        return []


class Sampler:
    """Times callables; waits (within a total budget) for a quiet machine before each sample."""

    def __init__(self, busy_limit: float, max_wait_total_s: float, device: torch.device):
        self.busy_limit, self.wait_left, self.device = busy_limit, max_wait_total_s, device
        self.waited = 0.0

    def _sync(self):
        if self.device.type == "cuda":
            torch.cuda.synchronize()

    def wait_quiet(self, max_wait_s: float = 1.5, window_s: float = 0.2) -> None:
        t0 = time.perf_counter()
        while self.wait_left > 0:
            c0 = cpu_snapshot()
            time.sleep(window_s)
            load = other_load(c0, cpu_snapshot())
            spent = time.perf_counter() - t0
            if load <= self.busy_limit or spent > max_wait_s:
                break
        spent = time.perf_counter() - t0
        self.waited += spent
        self.wait_left -= spent

    def sample(self, fn: Callable[[], Any]) -> tuple[float, float, Any]:
        """(seconds, other processes' load in cores, fn's return value)."""
        self.wait_quiet()
        self._sync()
        c0 = cpu_snapshot()
        t0 = time.perf_counter()
        value = fn()
        self._sync()
        sec = time.perf_counter() - t0
        return sec, other_load(c0, cpu_snapshot()), value


def summarise(samples: list[tuple[float, float]], busy_limit: float, per: float = 1.0) -> dict:
    clean = [t for t, ld in samples if ld <= busy_limit]
    used = clean if len(clean) >= 3 else [t for t, _ in samples]
    return {"median_s": statistics.median(used) / per, "min_s": min(used) / per, "n": len(used),
            "uncontended_only": len(clean) >= 3, "n_uncontended": len(clean), "n_all": len(samples),
            "median_all_s": statistics.median(t for t, _ in samples) / per}


def tkey(th: int, det: str, P: int, level: str, dtype: str = "float32", kind: str | None = None) -> str:
    return f"t{th}/{det}/{P}/{level}/{dtype}" + (f"/{kind}" if kind else "")


def free_cores(window_s: float = 1.0) -> tuple[float, int]:
    """(other processes' load in cores over a window, cores left for this process)."""
    c0 = cpu_snapshot()
    time.sleep(window_s)
    load = other_load(c0, cpu_snapshot())
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    # one core left to the others on a shared machine: a torch thread that waits for a busy core
    # stalls every parallel region
    return load, max(1, min(torch.get_num_threads(), cpus - 1 - round(load)))


# ----------------------------------------------------------------------------- configs, runs

_CONF_SNAPSHOT: Path | None = None


def snapshot_conf() -> Path:
    """Copy ``conf/`` once, so that a long run composes the configuration its code was imported with,
    whatever happens to the working tree meanwhile."""
    global _CONF_SNAPSHOT
    if _CONF_SNAPSHOT is None:
        dst = Path(tempfile.mkdtemp(prefix="torchladar-bench-conf-")) / "conf"
        shutil.copytree(_app.CONF_DIR, dst)
        _CONF_SNAPSHOT = dst
    return _CONF_SNAPSHOT


def compose(ov) -> Any:
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir

    with initialize_config_dir(config_dir=str(snapshot_conf()), version_base="1.3"):
        return hydra_compose(config_name="config", overrides=list(ov))



def overrides(det: str, level: str, power_dbm: float | None, trials: int, pulses: int, seed: int = 0,
              dtype: str = "float32", device: str = "cpu", extra: list[str] = ()) -> list[str]:
    ov = [f"sim.fidelity={level}", f"receiver.detector={det}", f"sim.trials={trials}", f"sim.pulses={pulses}",
          f"sim.seed={seed}", f"sim.dtype={dtype}", f"sim.device={device}", "sim.plots=false"]
    if power_dbm is not None:
        ov.append(f"scene.input_power_dbm={power_dbm:g}")
    return ov + list(extra)


def run_sim(cfg) -> tuple[Simulator, Any, float]:
    t0 = time.perf_counter()
    sim = Simulator.from_config(cfg)
    out = sim.run(progress=False)
    return sim, out, time.perf_counter() - t0


def true_index(cfg) -> int:
    """Window index (0-based) of the bin nearest the true beat frequency."""
    s = cfg.system
    k = s.chirp_bandwidth_hz / s.pulse_length_s
    fb = float(beat_frequency_hz(torch.tensor(float(cfg.scene.range_m), dtype=torch.float64), k, cfg.scene.gate_m))
    K = int(math.floor(s.lpf2_hz * s.pulse_length_s + 1e-9))
    return min(max(round(fb * s.pulse_length_s) - 1, 0), K - 1)


def samples_per_pulse(sim: Simulator) -> int | None:
    lv = sim.level
    if sim.fidelity == "budget":
        return None
    return int(lv.n_beat if sim.fidelity == "beat" else lv.n)


def per_trial(sim: Simulator, out) -> dict[str, np.ndarray]:
    """Per-trial signal power at k_t, noise level, squared range error and detection."""
    cfg = sim.cfg
    Y = out.spectrum
    kt = true_index(cfg)
    p = (Y.abs().to(torch.float64)) ** 2
    far = (torch.arange(p.shape[-1]) - kt).abs() > GUARD_BINS
    truth = out.true_range_m.to(torch.float64)
    e = out.range_estimates_m.to(torch.float64) - truth
    d = detect(Y, kt, cfg.receiver.detection_pfa)
    return {"s": p[:, kt].numpy(), "n": p[:, far].mean(-1).numpy(), "e2": (e**2).numpy(),
            "det": d.numpy().astype(np.float64)}


LN10 = 10.0 / math.log(10.0)


def snr_grad(s: np.ndarray, n: np.ndarray) -> tuple[float | None, np.ndarray | None]:
    S, N = float(s.mean()), float(n.mean())
    if not (S > N > 0):
        return None, None
    return LN10 * math.log((S - N) / N), np.array([LN10 / (S - N), -LN10 / (S - N) - LN10 / N])


def cov(*cols: np.ndarray) -> np.ndarray:
    x = np.stack(cols)
    m = x.shape[1]
    return np.atleast_2d(np.cov(x, ddof=1)) / m if m > 1 else np.full((len(cols), len(cols)), np.nan)


def level_stats(td: dict) -> dict:
    s, n, e2, d = td["s"], td["n"], td["e2"], td["det"]
    m = len(s)
    snr_db, g = snr_grad(s, n)
    S, N = float(s.mean()), float(n.mean())
    se_sn = math.sqrt(float(np.var(s - n, ddof=1)) / m) if m > 1 else math.nan
    out = {"trials": m, "signal_power": S, "noise_power": N, "output_snr_db": snr_db,
           "output_snr_db_sigma": float(math.sqrt(g @ cov(s, n) @ g)) if g is not None else None,
           "signal_significance": (S - N) / se_sn if se_sn > 0 else None}
    ms = float(e2.mean())
    out["range_rmse_m"] = math.sqrt(ms)
    out["range_rmse_rel_sigma"] = (math.sqrt(float(np.var(e2, ddof=1)) / m) / (2 * ms)) if ms > 0 and m > 1 else 0.0
    p = float(d.mean())
    pt = (d.sum() + 0.5) / (m + 1)
    out["detection_probability"] = p
    out["detection_sigma"] = math.sqrt(pt * (1 - pt) / m)
    return out


def compare(a: dict, b: dict, sa: dict, sb: dict, paired: bool) -> dict:
    """Level ``a`` against passband ``b``: SNR difference, RMSE ratio, Pd difference, with sigmas.

    ``a``/``b``: per-trial data (``None`` for the closed form, whose stats ``sa`` carry no MC
    uncertainty); ``paired``: the same noise draws trial by trial.
    """
    res: dict[str, Any] = {"paired": paired}
    if sa["output_snr_db"] is not None and sb["output_snr_db"] is not None:
        diff = sa["output_snr_db"] - sb["output_snr_db"]
        _, gb = snr_grad(b["s"], b["n"])
        if a is None:
            var = float(gb @ cov(b["s"], b["n"]) @ gb)
        else:
            _, ga = snr_grad(a["s"], a["n"])
            if paired:
                C = cov(a["s"], a["n"], b["s"], b["n"])
                g = np.concatenate([ga, -gb])
                var = float(g @ C @ g)
            else:
                var = float(ga @ cov(a["s"], a["n"]) @ ga + gb @ cov(b["s"], b["n"]) @ gb)
        res["snr_error_db"], res["snr_error_sigma_db"] = diff, math.sqrt(max(var, 0.0))
    else:
        res["snr_error_db"], res["snr_error_sigma_db"] = None, None
    # range RMSE ratio a/b: var(log ratio) from the per-trial squared errors
    ra, rb = sa["range_rmse_m"], sb["range_rmse_m"]
    if rb > 0:
        ratio = ra / rb
        if a is None:
            vlog = sb["range_rmse_rel_sigma"] ** 2
        elif paired and len(a["e2"]) == len(b["e2"]) and ra > 0:
            m = len(a["e2"])
            C = np.cov(np.stack([a["e2"], b["e2"]]), ddof=1) / m
            ma, mb = a["e2"].mean(), b["e2"].mean()
            vlog = (C[0, 0] / ma**2 + C[1, 1] / mb**2 - 2 * C[0, 1] / (ma * mb)) / 4
        else:
            # independent runs, tested under the null hypothesis (the same error distribution): the
            # pooled variance of the squared errors, so that rare outliers seen in one run only (the
            # larger one, say) count for both
            ea, eb = a["e2"], b["e2"]
            pooled = np.concatenate([ea, eb])
            m2 = float(pooled.mean())
            vlog = float(np.var(pooled, ddof=1)) / (4 * m2**2) * (1 / len(ea) + 1 / len(eb)) if m2 > 0 else 0.0
        res["range_rmse_ratio"], res["range_rmse_ratio_sigma"] = ratio, ratio * math.sqrt(max(vlog, 0.0))
    else:
        res["range_rmse_ratio"], res["range_rmse_ratio_sigma"] = None, None
    pdiff = sa["detection_probability"] - sb["detection_probability"]
    if a is None:
        vs = sb["detection_sigma"] ** 2
    elif paired and len(a["det"]) == len(b["det"]):
        vs = float(np.var(a["det"] - b["det"], ddof=1)) / len(a["det"])
    else:  # pooled under the null hypothesis, with the (x + 1/2)/(M + 1) estimate of p
        ma, mb = len(a["det"]), len(b["det"])
        pt = (a["det"].sum() + b["det"].sum() + 0.5) / (ma + mb + 1)
        vs = pt * (1 - pt) * (1 / ma + 1 / mb)
    res["pd_diff"], res["pd_diff_sigma"] = pdiff, math.sqrt(vs)

    def within(x, s):
        if x is None or s is None:
            return None
        return bool(abs(x) < 2 * s) or x == 0

    res["snr_within_mc"] = within(res["snr_error_db"], res["snr_error_sigma_db"])
    res["rmse_within_mc"] = within(None if res["range_rmse_ratio"] is None else res["range_rmse_ratio"] - 1,
                                   res["range_rmse_ratio_sigma"])
    res["pd_within_mc"] = within(pdiff, res["pd_diff_sigma"])
    return res


# ------------------------------------------------------------------------------ grid: errors


def phase_accuracy(plan: Plan, device: str, log) -> list[dict]:
    points = []
    idx = -1
    for det in DETECTORS:
        for power in plan.powers_dbm:
            for P in plan.pulses:
                # every grid point its own noise realisation (seed + 100 x index): otherwise the same
                # normals, scaled, recur at every power and one unlucky draw biases the whole grid
                idx += 1
                point = {"detector": det, "input_power_dbm": power, "pulses": P,
                         "regime": REGIMES.get(power, f"{power:g} dBm"), "levels": {}}
                data = {}
                for level in LEVELS:
                    T = plan.trials[level][P]
                    seed = plan.seeds[level] + 100 * idx
                    cfg = compose(overrides(det, level, power, T, P, seed, device=device))
                    sim, out, sec = run_sim(cfg)
                    point["cnr_db"] = scene_cnr_db(cfg, float(dbm_to_watts(power)))
                    r = out.results
                    if level == "budget":
                        st = {"trials": T, "output_snr_db": r["output_snr_db"], "output_snr_db_sigma": 0.0,
                              "signal_power": r["signal_power"], "noise_power": r["noise_power"],
                              "range_rmse_m": r["range_rmse_m"], "range_rmse_rel_sigma": 0.0,
                              "detection_probability": r["detection_probability"], "detection_sigma": 0.0,
                              "signal_significance": None}
                        data[level] = None
                    else:
                        td = per_trial(sim, out)
                        st = level_stats(td)
                        data[level] = td
                        a, b = st["output_snr_db"], r["output_snr_db"]
                        st["matches_simulator"] = (a is None and b is None) or (
                            a is not None and b is not None and abs(a - b) < 1e-6)
                    st.update(seed=seed, runtime_s=sec, fidelity=r["fidelity"])
                    point["levels"][level] = st
                ref, sref = data["passband"], point["levels"]["passband"]
                for level in LEVELS[1:]:
                    paired = plan.seeds[level] == plan.seeds["passband"] and level != "budget" and \
                        plan.trials[level][P] <= plan.trials["passband"][P]
                    b, sb = ref, sref
                    if paired and plan.trials[level][P] < plan.trials["passband"][P]:
                        # per-trial streams: trial i draws the same noise whatever the ensemble, so the
                        # level pairs with passband's first trials
                        m = plan.trials[level][P]
                        b = {k: v[:m] for k, v in ref.items()}
                        sb = level_stats(b)
                    point["levels"][level]["vs_passband"] = compare(data[level], b, point["levels"][level], sb,
                                                                    paired)
                    point["levels"][level]["vs_passband"]["passband_trials_used"] = len(b["s"])
                points.append(point)
                pb = sref["output_snr_db"]
                log(f"  {det:8s} {power:6.1f} dBm (CNR {point['cnr_db']:+6.1f} dB) {P:2d} pulses: passband "
                    + ("no signal" if pb is None else f"{pb:6.2f} +- {sref['output_snr_db_sigma']:.2f} dB") + "; "
                    + ", ".join(f"{lv} " + fmt_err(point["levels"][lv]["vs_passband"]) for lv in LEVELS[1:]))
    return points


def small(x: float, sign: bool = True) -> str:
    """Two decimals, or two significant digits where that would show 0.00."""
    if x != 0 and abs(x) < 0.005:
        return f"{x:+.1e}" if sign else f"{x:.1e}"
    return f"{x:+.2f}" if sign else f"{x:.2f}"


def fmt_err(c: dict) -> str:
    if c["snr_error_db"] is None:
        return "n/a"
    return f"{small(c['snr_error_db'])} +- {small(c['snr_error_sigma_db'], False)}"


def phase_precision(plan: Plan, device: str, log) -> list[dict]:
    rows = []
    for det in DETECTORS:
        for power in plan.precision_powers:
            for level in LEVELS:
                outs = {}
                for dtype in ("float32", "float64"):
                    cfg = compose(overrides(det, level, power, plan.precision_trials, 1, plan.seeds[level],
                                            dtype, device))
                    outs[dtype] = run_sim(cfg)[1]
                y32 = outs["float32"].spectrum.to(torch.complex128)
                y64 = outs["float64"].spectrum.to(torch.complex128)
                kt = true_index(cfg)
                s32, s64 = outs["float32"].results["output_snr_db"], outs["float64"].results["output_snr_db"]
                rows.append({"detector": det, "level": level, "input_power_dbm": power,
                             "trials": plan.precision_trials, "pulses": 1,
                             "max_rel": float((y32 - y64).abs().max() / y64.abs().max()),
                             "peak_rel": float((y32[:, kt] - y64[:, kt]).abs().max() / y64[:, kt].abs().max()),
                             "snr_db_f32": s32, "snr_db_f64": s64,
                             "snr_diff_db": None if s32 is None or s64 is None else s32 - s64})
        log(f"  {det}: max rel |Y32 - Y64| " + ", ".join(
            f"{r['level']} {r['max_rel']:.1e}" for r in rows if r["detector"] == det
            and r["input_power_dbm"] == plan.precision_powers[0]))
    return rows


def phase_sigma_check(plan: Plan, device: str, log) -> list[dict]:
    """The delta-method SNR sigma against the scatter of the SNR over independent seeds."""
    rows = []
    for det in DETECTORS:
        for level, T in plan.sigma_check_trials.items():
            snrs, sigmas = [], []
            for seed in range(100, 100 + plan.sigma_check_seeds):
                cfg = compose(overrides(det, level, plan.timing_power_dbm, T, 1, seed, device=device))
                sim, out, _ = run_sim(cfg)
                st = level_stats(per_trial(sim, out))
                if st["output_snr_db"] is not None:
                    snrs.append(st["output_snr_db"])
                    sigmas.append(st["output_snr_db_sigma"])
            row = {"detector": det, "level": level, "trials": T, "pulses": 1, "seeds": plan.sigma_check_seeds,
                   "input_power_dbm": plan.timing_power_dbm,
                   "seed_scatter_db": float(np.std(snrs, ddof=1)) if len(snrs) > 1 else None,
                   "mean_delta_sigma_db": float(np.mean(sigmas)) if sigmas else None}
            rows.append(row)
            log(f"  {det} {level}: scatter over {len(snrs)} seeds {row['seed_scatter_db']:.3f} dB, "
                f"delta-method sigma {row['mean_delta_sigma_db']:.3f} dB")
    return rows


# ----------------------------------------------------------------------------- floors, timing


def floor_fn(sim: Simulator, trials: int, pulses: int, streams: bool) -> Callable[[], None]:
    """Bare torch calls of the random numbers and FFTs a level's plan cannot avoid."""
    lv, su, fid = sim.level, sim.setup, sim.fidelity
    dev, dt = su.device, su.dtype
    cd = su.cdtype
    det = sim.cfg.receiver.detector

    def normals(shape):
        if streams:
            return randn_per_trial(range(trials), shape, sim.cfg.sim.seed, 0, dt, dev)
        return torch.randn((trials,) + shape, dtype=torch.float32, device=dev).to(dt)

    if fid in ("passband", "if"):
        k0, k1 = lv.noise_bins
        n, m = lv.n, lv.dft_length
        if det == "envelope":
            X = torch.randn(trials, pulses, n // 2 + 1, dtype=cd, device=dev)
            x = torch.randn(trials, pulses, n, dtype=dt, device=dev)
            Xm = torch.randn(trials, pulses, m // 2 + 1, dtype=cd, device=dev)
            xm = torch.randn(trials, pulses, m, dtype=dt, device=dev)

            def f():
                normals((pulses, k1 - k0, 2))
                torch.fft.irfft(X, n=n)
                torch.fft.rfft(x)
                torch.fft.irfft(Xm, n=m)
                torch.fft.rfft(xm)
        else:
            Xm = torch.randn(trials, pulses, m, dtype=cd, device=dev)

            def f():
                normals((pulses, k1 - k0, 2))
                torch.fft.ifft(Xm)
                torch.fft.fft(Xm)
        return f
    if fid == "baseband":
        n, k = lv.n, lv.noise_bins
        X = torch.randn(trials, pulses, n, dtype=cd, device=dev)
        if det == "envelope":
            x = torch.randn(trials, pulses, n, dtype=dt, device=dev)
            R = torch.randn(trials, pulses, n // 2 + 1, dtype=cd, device=dev)

            def f():
                normals((pulses, k, 2))
                torch.fft.ifft(X)
                torch.fft.rfft(x)
                torch.fft.irfft(R, n=n)
                torch.fft.rfft(x)
        else:
            def f():
                normals((pulses, k, 2))
                torch.fft.ifft(X)
                torch.fft.fft(X)
        return f
    if fid == "beat":
        nb = lv.n_beat
        draws = 1  # no taps: N pulses folded into one draw

        def f():
            if det == "envelope":
                torch.fft.rfft(normals((draws, nb)))
            else:
                torch.fft.fft(torch.view_as_complex(normals((draws, nb, 2))))
        return f
    return lambda: None


@dataclass
class Case:
    key: str
    kind: str  # level | floor | floor_streams | baseline | auto
    detector: str
    level: str
    dtype: str
    pulses: int
    trials: int
    fn: Callable[[], Any] = field(repr=False, default=None)
    samples: list = field(default_factory=list)
    extra: dict = field(default_factory=dict)
    threads: int = 1


def build_timing_cases(plan: Plan, device: str, baseline) -> list[Case]:
    cases: list[Case] = []
    for th in plan.threads:
        for det in DETECTORS:
            # the primary thread count at every pulse count, the others at the largest only
            for P in plan.pulses if th == plan.threads[0] else [max(plan.pulses)]:
                for level in LEVELS:
                    T = plan.timing_trials[level][P]
                    # float64 at the primary thread count and the largest pulse count only (run time)
                    f64 = plan.time_float64 and level not in ("budget", "if") and th == plan.threads[0] and \
                        P == max(plan.pulses)
                    for dtype in ("float32", "float64") if f64 else ("float32",):
                        cfg = compose(overrides(det, level, plan.timing_power_dbm, T, P, 0, dtype, device))

                        def fn(cfg=cfg):
                            sim, out, _ = run_sim(cfg)
                            return out.results["runtime_s"]

                        probe = Simulator.from_config(cfg)
                        cases.append(Case(tkey(th, det, P, level, dtype), "level", det, level, dtype, P, T, fn,
                                          extra={"samples_per_pulse": samples_per_pulse(probe)}, threads=th))
                        if level in ("passband", "baseband", "beat"):
                            for kind in ("floor", "floor_streams"):
                                cases.append(Case(tkey(th, det, P, level, dtype, kind), kind, det, level, dtype, P,
                                                  T, floor_fn(probe, T, P, kind == "floor_streams"), threads=th))
    if baseline is not None:
        bt, bp = plan.baseline_ensemble
        cfg = compose(overrides("envelope", "passband", plan.timing_power_dbm, bt, bp, 0, "float64", "cpu"))
        cases.append(Case("baseline", "baseline", "envelope", "numpy", "float64", bp, bt,
                          lambda cfg=cfg: baseline(cfg, bt, bp, 0), threads=1))
    return cases


def run_rounds(cases: list[Case], rounds: int, sampler: Sampler, max_s: float, log, label: str) -> int:
    default = torch.get_num_threads()
    for c in cases:  # warm-up
        torch.set_num_threads(c.threads)
        c.fn()
    start = time.perf_counter()
    done = 0
    for rnd in range(rounds):
        order = cases[rnd % len(cases):] + cases[:rnd % len(cases)]
        for c in order:
            torch.set_num_threads(c.threads)
            sec, load, value = sampler.sample(c.fn)
            c.samples.append((sec, load))
            if c.kind == "level" and isinstance(value, float):
                c.extra.setdefault("run_only_s", []).append(value)
        done = rnd + 1
        log(f"  {label} round {done}/{rounds} ({time.perf_counter() - start:.0f} s)")
        if time.perf_counter() - start > max_s and done >= 2:
            log(f"  {label}: stopping after {done} rounds (time cap {max_s:g} s)")
            break
    torch.set_num_threads(default)
    return done


def timing_summary(cases: list[Case], busy_limit: float) -> dict[str, dict]:
    out = {}
    for c in cases:
        per = c.trials * c.pulses
        s = summarise(c.samples, busy_limit, per)
        s.update(kind=c.kind, detector=c.detector, level=c.level, dtype=c.dtype, pulses=c.pulses, trials=c.trials,
                 threads=c.threads, samples=[{"s": t, "other_load_cores": ld} for t, ld in c.samples])
        if "run_only_s" in c.extra:
            s["run_only_median_s"] = statistics.median(c.extra["run_only_s"]) / per
        if c.extra.get("samples_per_pulse"):
            spp = c.extra["samples_per_pulse"]
            s["samples_per_pulse"] = spp
            s["throughput_samples_s"] = spp / s["median_s"]
        if c.kind == "level":
            s["passband_equiv_samples_s"] = PASSBAND_SAMPLES / s["median_s"]
        out[c.key] = s
    return out


def derive_ratios(tim: dict[str, dict]) -> None:
    base = tim.get("baseline")
    for s in tim.values():
        if s["kind"] != "level":
            continue
        th, det, P, level, dtype = s["threads"], s["detector"], s["pulses"], s["level"], s["dtype"]
        pb = tim.get(tkey(th, det, P, "passband", dtype))
        s["vs_passband_median"] = pb["median_s"] / s["median_s"]
        s["vs_passband_min"] = pb["min_s"] / s["min_s"]
        if base is not None and det == "envelope":
            s["vs_baseline_median"] = base["median_s"] / s["median_s"]
            s["vs_baseline_min"] = base["min_s"] / s["min_s"]
        fl_level = "passband" if level == "if" else level
        for kind in ("floor", "floor_streams"):
            f = tim.get(tkey(th, det, P, fl_level, dtype, kind))
            if f is not None:
                s[f"over_{kind}_median"] = s["median_s"] / f["median_s"]
                s[f"over_{kind}_min"] = s["min_s"] / f["min_s"]


# ---------------------------------------------------------------------------------- scaling


def length_overrides(T_us: float) -> list[str]:
    T = T_us * 1e-6
    offset = 100.0 * T / 40e-6
    return [f"system.pulse_length_s={T:.9g}", f"system.pri_s={max(1e-4, 2 * T):.9g}",
            f"scene.gate_m={600e3 - offset:.9g}", "scene.range_m=600000.0"]


def phase_scaling(plan: Plan, device: str, sampler: Sampler, log) -> dict:
    levels = ("passband", "baseband", "beat")
    cases = []
    for level in levels:
        for c in plan.scaling_counts:
            for axis in ("trials", "pulses"):
                T, P = (c, 1) if axis == "trials" else (1, c)
                cfg = compose(overrides("envelope", level, plan.timing_power_dbm, T, P, 0, device=device))
                cases.append(Case(f"{axis}/{level}/{c}", axis, "envelope", level, "float32", P, T,
                                  lambda cfg=cfg: run_sim(cfg)[2], threads=plan.threads[0]))
        for T_us in plan.scaling_lengths_us:
            T = plan.scaling_length_trials[level]
            cfg = compose(overrides("envelope", level, plan.timing_power_dbm, T, 1, 0, device=device,
                                    extra=length_overrides(T_us)))
            probe = Simulator.from_config(cfg)
            cases.append(Case(f"length/{level}/{T_us:g}", "length", "envelope", level, "float32", 1, T,
                              lambda cfg=cfg: run_sim(cfg)[2], threads=plan.threads[0],
                              extra={"pulse_length_us": T_us, "samples_per_pulse": samples_per_pulse(probe)}))
    run_rounds(cases, plan.scaling_repeats, sampler, plan.max_timing_s, log, "scaling")
    res: dict[str, Any] = {"levels": levels, "curves": {}, "linearity": {}, "threads": plan.threads[0]}
    for level in levels:
        for axis in ("trials", "pulses", "length"):
            pts = []
            for c in cases:
                if c.level != level or c.kind != axis:
                    continue
                s = summarise(c.samples, sampler.busy_limit)
                x = c.trials * c.pulses if axis != "length" else c.extra["samples_per_pulse"]
                pts.append({"x": x, "trials": c.trials, "pulses": c.pulses, "median_s": s["median_s"],
                            "min_s": s["min_s"], "pulse_length_us": c.extra.get("pulse_length_us"),
                            "per_pulse_median_s": s["median_s"] / (c.trials * c.pulses),
                            "per_pulse_min_s": s["min_s"] / (c.trials * c.pulses),
                            "samples": [t for t, _ in c.samples]})
            res["curves"][f"{axis}/{level}"] = pts
            if axis != "length":
                res["linearity"][f"{axis}/{level}"] = linearity(pts)
            else:
                res["linearity"][f"{axis}/{level}"] = length_slope(pts)
    return res


def linearity(pts: list[dict], start: int = 16) -> dict:
    use = [p for p in pts if p["x"] >= start]
    if len(use) < 3:
        return {"points": len(use), "linear": None}
    x = np.array([p["x"] for p in use], float)
    out = {"points": len(use), "from": start, "to": int(x.max())}
    for stat in ("median_s", "min_s"):
        y = np.array([p[stat] for p in use], float)
        b, a = np.polyfit(x, y, 1)
        resid = np.abs((a + b * x) - y) / y
        slope = np.polyfit(np.log(x), np.log(y), 1)[0]
        out[stat] = {"intercept_s": float(a), "per_pulse_s": float(b), "max_rel_residual": float(resid.max()),
                     "loglog_slope": float(slope)}
    out["linear"] = bool(out["min_s"]["max_rel_residual"] <= 0.15 or out["median_s"]["max_rel_residual"] <= 0.15)
    return out


def length_slope(pts: list[dict]) -> dict:
    if len(pts) < 2:
        return {}
    x = np.log([p["x"] for p in pts])
    y = np.log([p["per_pulse_min_s"] for p in pts])
    return {"loglog_slope_per_pulse_vs_samples": float(np.polyfit(x, y, 1)[0])}


# ------------------------------------------------------------------------------ calibration


def calibration_table(points: list[dict], tim: dict, command: str, th: int) -> dict:
    entries = []
    for pt in points:
        det, P = pt["detector"], pt["pulses"]
        for level in ("budget", "beat", "baseband", "if"):
            st = pt["levels"][level]
            c = st["vs_passband"]
            t = tim.get(tkey(th, det, P, level))
            pb = tim.get(tkey(th, det, P, "passband"))
            pbs = pt["levels"]["passband"]
            sig = pbs.get("signal_significance")
            measurable = c["snr_error_db"] is not None and c["snr_error_sigma_db"] is not None and \
                math.isfinite(c["snr_error_sigma_db"]) and (sig is None or sig > 2)
            entries.append({
                "detector": det, "fidelity": level, "cnr_db": round(pt["cnr_db"], 3),
                "input_power_dbm": pt["input_power_dbm"], "pulses": P,
                "snr_error_db": c["snr_error_db"] if c["snr_error_db"] is not None else 0.0,
                "snr_error_sigma_db": c["snr_error_sigma_db"] if measurable else UNMEASURABLE_SIGMA_DB,
                "measurable": measurable,
                "passband_snr_db": pbs["output_snr_db"], "level_snr_db": st["output_snr_db"],
                "range_rmse_ratio": c["range_rmse_ratio"], "pd_diff": c["pd_diff"],
                "relative_cost": (t["median_s"] / pb["median_s"]) if t and pb else None,
                "trials": {"level": st["trials"], "passband": pbs["trials"]},
            })

    def bound(e):
        return abs(e["snr_error_db"]) + 2 * e["snr_error_sigma_db"]

    # auto takes the first of equally near rows: put the worst bound of a (detector, level, CNR) first
    entries.sort(key=lambda e: (DETECTORS.index(e["detector"]), e["fidelity"], e["cnr_db"], -bound(e)))
    return {
        "generated_by": {"command": command, "date": _dt.datetime.now().astimezone().isoformat(timespec="seconds"),
                         "torch": torch.__version__, "machine": machine()["cpu_model"]},
        "notes": ("snr_error_db = level minus passband output SNR [dB] on the grid scene (conf/config.yaml "
                  "defaults, scene.input_power_dbm as given); snr_error_sigma_db = its Monte Carlo standard "
                  "uncertainty (delta method; budget: passband's alone). measurable=false: passband or the level "
                  "shows no significant signal there (S - N < 2 standard errors, or S <= N), the error is "
                  f"undefined and the sigma is set to {UNMEASURABLE_SIGMA_DB:g} dB so that auto never picks the "
                  f"level there. relative_cost = the level's median time per pulse over passband's (float32, {th} "
                  "thread(s), same receiver and pulses). torchladar.levels.auto uses the row of the nearest cnr_db and ignores "
                  "pulses; rows with the same (detector, fidelity, cnr_db) are ordered worst bound "
                  "(|error| + 2 sigma) first, so it takes the conservative one."),
        "entries": entries,
    }


# -------------------------------------------------------------------------------------- auto


def phase_auto(plan: Plan, device: str, sampler: Sampler, calibration: dict | None, points: list[dict],
               log) -> dict:
    base = ["sim.plots=false", f"sim.device={device}"]
    cfg_auto = compose(base + ["sim.fidelity=auto"])
    cfg_pb = compose(base + ["sim.fidelity=passband"])
    p_w = float(Simulator.from_config(cfg_pb).scene.input_power_w.mean())
    chosen, reason = choose(cfg_auto, p_w, calibration)
    sim_auto = Simulator.from_config(cfg_auto)
    res = {"input_power_w": p_w, "cnr_db": scene_cnr_db(cfg_auto, p_w), "trials": cfg_auto.sim.trials,
           "pulses": cfg_auto.sim.pulses, "detector": cfg_auto.receiver.detector,
           "tolerance_db": cfg_auto.sim.tolerance_db, "chosen_with_new_table": chosen, "reason": reason,
           "chosen_by_simulator": sim_auto.fidelity, "simulator_reason": sim_auto.fidelity_reason}
    cases = []
    for th in plan.threads:
        cases += [Case(f"t{th}/auto", "auto", "envelope", "auto", "float32", cfg_auto.sim.pulses, cfg_auto.sim.trials,
                       lambda: run_sim(cfg_auto)[1], threads=th),
                  Case(f"t{th}/passband", "level", "envelope", "passband", "float32", cfg_pb.sim.pulses,
                       cfg_pb.sim.trials, lambda: run_sim(cfg_pb)[1], threads=th)]
    run_rounds(cases, plan.auto_rounds, sampler, plan.max_timing_s, log, "auto")
    res["time"] = {}
    for th in plan.threads:
        sa, sp = (summarise(c.samples, sampler.busy_limit, c.trials * c.pulses) for c in cases if c.threads == th)
        res["time"][f"t{th}"] = {"threads": th, "auto": sa, "passband": sp, "speedup_median": sp["median_s"] / sa["median_s"],
                                 "speedup_min": sp["min_s"] / sa["min_s"]}
    prim = res["time"][f"t{plan.threads[0]}"]
    res["speedup_median"], res["speedup_min"] = prim["speedup_median"], prim["speedup_min"]
    oa, op = run_sim(cfg_auto)[1], run_sim(cfg_pb)[1]
    ra, rp = oa.results, op.results
    res["auto_snr_db"], res["passband_snr_db"] = ra["output_snr_db"], rp["output_snr_db"]
    res["auto_fidelity"] = ra["fidelity"]
    res["identical_spectrum"] = bool(torch.equal(oa.spectrum, op.spectrum))
    if res["identical_spectrum"]:
        res["error_db"], res["error_note"] = 0.0, "auto ran passband itself: the same spectra, no error"
    elif ra["output_snr_db"] is None or rp["output_snr_db"] is None:
        res["error_db"], res["error_note"] = None, "no measurable signal at this scene's ensemble"
    else:
        res["error_db"] = ra["output_snr_db"] - rp["output_snr_db"]
        res["error_note"] = "difference of two independent MC estimates"
    # what auto picks on the grid scenes
    res["grid_choices"] = []
    for pt in points:
        cfg = compose(overrides(pt["detector"], "auto", pt["input_power_dbm"], 8, pt["pulses"], device=device))
        lv, why = choose(cfg, float(dbm_to_watts(pt["input_power_dbm"])), calibration)
        res["grid_choices"].append({"detector": pt["detector"], "input_power_dbm": pt["input_power_dbm"],
                                    "pulses": pt["pulses"], "cnr_db": pt["cnr_db"], "choice": lv, "reason": why})
    log(f"  auto on the default scene (CNR {res['cnr_db']:.1f} dB): {chosen}; speed-up "
        f"{res['speedup_median']:.2f}x (median)")
    return res


# ------------------------------------------------------------------------------------ targets


def targets(res: dict, plan: Plan) -> list[dict]:
    tim, pts = res["timing"], res["grid"]
    P_ref = max(plan.pulses)
    out = []
    base = tim.get("baseline")

    def th_txt(th):
        return f"{th} thread{'s' if th > 1 else ''}"

    for level, goal in (("passband", 20.0), ("baseband", 200.0), ("beat", 5000.0)):
        name = f"{level} float32 >= {goal:g}x faster per pulse than the NumPy float64 baseline"
        if base is None:
            out.append({"target": name, "reached": None, "value": "baseline not available"})
            continue
        vals, per_th = [], {}
        for th in plan.threads:
            s = tim[tkey(th, "envelope", P_ref, level)]
            fl = tim.get(tkey(th, "envelope", P_ref, level, kind="floor"))
            per_th[th] = {"ratio_median": s["vs_baseline_median"], "ratio_min": s["vs_baseline_min"],
                          "floor_ratio": base["median_s"] / fl["median_s"] if fl else None}
            vals.append(f"{s['vs_baseline_median']:.0f}x at {th_txt(th)} (min {s['vs_baseline_min']:.0f}x)")
        s = tim[tkey(plan.threads[0], "envelope", P_ref, level)]
        best = max(v["ratio_median"] for v in per_th.values())
        fl = [f"{v['floor_ratio']:.0f}x ({th_txt(th)})" for th, v in per_th.items() if v["floor_ratio"]]
        out.append({"target": name, "reached": best >= goal,
                    "value": "; ".join(vals) + f" (envelope, {s['trials']} trials x {s['pulses']} pulses; median)",
                    "limit": ("its floor (RNG + unavoidable FFTs) alone is " + ", ".join(fl) + " faster than the baseline")
                    if fl else "", "measured": per_th})
    for th in plan.threads:
        worst = []
        for key, s in tim.items():
            if s["kind"] == "level" and s["dtype"] == "float32" and s["threads"] == th and "over_floor_median" in s:
                worst.append((s["over_floor_median"], f"{s['detector']}/{s['pulses']}/{s['level']}",
                              s.get("over_floor_streams_median")))
        worst.sort(reverse=True)
        lim = []
        b = tim.get(tkey(th, "envelope", P_ref, "beat"))
        bf = tim.get(tkey(th, "envelope", P_ref, "beat", kind="floor"))
        bs = tim.get(tkey(th, "envelope", P_ref, "beat", kind="floor_streams"))
        if b and bf and bs and b.get("run_only_median_s"):
            lim.append(f"beat: the once-per-run work (building the simulator, the deterministic tone computed at the "
                       f"dechirp rate, 80 000 float64 samples, and the figures of merit): without building, the run "
                       f"is {b['run_only_median_s'] / bf['median_s']:.1f}x the floor instead of "
                       f"{b['median_s'] / bf['median_s']:.1f}x; and the per-trial generators "
                       f"(`randn_per_trial` seeds one generator per trial: {bs['median_s'] / bf['median_s']:.1f}x the "
                       "bare RNG floor)")
        q = tim.get(tkey(th, "iq", P_ref, "passband"))
        if q and "over_floor_median" in q:
            lim.append(f"passband iq ({q['over_floor_median']:.1f}x): its plan has no 400 000-point FFT, but per pulse "
                       "it still clones, fills and slices 200 001-bin spectra at 10 GS/s (memory traffic, not FFTs)")
        e = tim.get(tkey(th, "envelope", P_ref, "passband"))
        bb = tim.get(tkey(th, "envelope", P_ref, "baseband"))
        if e and bb and "over_floor_median" in e:
            lim.append(f"passband/if envelope ({e['over_floor_median']:.1f}x) and baseband "
                       f"({bb['over_floor_median']:.1f}x): elementwise passes over the full-rate arrays (spectrum "
                       "copies, mixer, band masks, rectifier, dechirp) cost as much as the FFTs")
        out.append({"target": f"each level within 2x of its floor (float32, {th_txt(th)})",
                    "reached": all(w[0] <= 2 for w in worst), "limit": "; ".join(lim),
                    "value": "; ".join(f"{k}: {r:.1f}x" + (f" ({rs:.1f}x over the per-trial-stream floor)" if rs else "")
                                       for r, k, rs in worst),
                    "measured": {k: r for r, k, _ in worst}})
    bad, checked = [], []
    for pt in pts:
        if pt["detector"] != "envelope":
            continue
        pb = pt["levels"]["passband"]["output_snr_db"]
        if pb is None or pb <= 3:
            continue
        c = pt["levels"]["baseband"]["vs_passband"]
        checked.append((pt["input_power_dbm"], pt["pulses"], c["snr_error_db"], c["snr_error_sigma_db"]))
        if c["snr_error_db"] is None or abs(c["snr_error_db"]) > 0.3:
            bad.append(checked[-1])
    # missed where the error is resolved beyond 0.3 dB; unresolved where |error| > 0.3 dB but within 2 sigma of it
    resolved_bad = [b for b in bad if b[2] is None or abs(b[2]) - 2 * b[3] > 0.3]
    out.append({"target": "baseband envelope output SNR within 0.3 dB of passband wherever passband SNR > 3 dB",
                "reached": (not bad and bool(checked)) if not bad or resolved_bad else None,
                "value": "; ".join(f"{p:g} dBm x {P}: {fmt_err({'snr_error_db': e, 'snr_error_sigma_db': s})} dB"
                                   for p, P, e, s in checked),
                "limit": (("outside 0.3 dB: " if resolved_bad else "not resolved (|error| > 0.3 dB but within 2 sigma "
                           "of it, MC-limited): ") + ", ".join(f"{p:g} dBm x {P}" for p, P, _, _ in bad)) if bad else "",
                "measured": checked})
    iq = []
    for pt in pts:
        if pt["detector"] != "iq":
            continue
        c = pt["levels"]["beat"]["vs_passband"]
        iq.append((pt["input_power_dbm"], pt["pulses"], c))
    def z(x, s):
        return abs(x) / s if x is not None and s else (0.0 if x == 0 or x is None else math.inf)

    zs = []
    for p, P, c in iq:
        rr = None if c["range_rmse_ratio"] is None else c["range_rmse_ratio"] - 1
        for name, x, sg in (("SNR", c["snr_error_db"], c["snr_error_sigma_db"]), ("RMSE", rr, c["range_rmse_ratio_sigma"]),
                            ("Pd", c["pd_diff"], c["pd_diff_sigma"])):
            if x is not None:
                zs.append((p, P, name, z(x, sg)))
    over2 = [q for q in zs if q[3] > 2]
    fails = [q for q in zs if q[3] > 3]
    out.append({"target": "beat exact within MC uncertainty for iq (SNR, range RMSE, Pd): no comparison beyond 3 "
                          "sigma, and those beyond 2 sigma as many as chance gives",
                "reached": not fails and len(over2) <= 0.0455 * len(zs) + 2 * math.sqrt(0.0455 * len(zs)) and bool(iq),
                "count_beyond_2sigma": len(over2), "comparisons": len(zs),
                "value": "; ".join(f"{p:g} dBm x {P}: SNR {fmt_err(c)} dB, RMSE ratio "
                                   f"{g(c['range_rmse_ratio'], '{:.3f}')} +- {g(c['range_rmse_ratio_sigma'], '{:.3f}')}, "
                                   f"Pd {c['pd_diff']:+.3f} +- {c['pd_diff_sigma']:.3f}" for p, P, c in iq),
                "limit": f"{len(over2)} of {len(zs)} comparisons beyond 2 sigma (chance: {0.0455 * len(zs):.1f})"
                         + ("; " + ", ".join(f"{p:g} dBm x {P} {n} ({zz:.1f} sigma)" for p, P, n, zz in over2) if over2 else "")})
    a = res.get("auto")
    if a:
        within = a["error_db"] is not None and abs(a["error_db"]) <= a["tolerance_db"]
        sp = "; ".join(f"{v['speedup_median']:.2f}x at {th_txt(v['threads'])}" for v in a["time"].values())
        out.append({"target": "auto on the default scene >= 50x faster than passband, error within tolerance",
                    "reached": max(v["speedup_median"] for v in a["time"].values()) >= 50 and within,
                    "value": f"auto ran {a['auto_fidelity']} (CNR {a['cnr_db']:.1f} dB): {sp} (median), error "
                             + ("n/a" if a["error_db"] is None else f"{a['error_db']:+.2f} dB") + f" ({a['error_note']})",
                    "limit": a["reason"], "measured": a["speedup_median"]})
    lin = res["scaling"]["linearity"]
    keys = [k for k in lin if not k.startswith("length")]
    verdicts = [lin[k].get("linear") for k in keys]
    bad_lin = [k for k in keys if lin[k].get("linear") is False]
    pp = {p["x"]: p for p in res["scaling"]["curves"].get("pulses/passband", [])}
    lim_lin = ""
    if "pulses/passband" in bad_lin and pp:
        big, mid = max(pp), 64 if 64 in pp else None
        if mid:
            lim_lin = (f"pulses/passband: one trial's pulses are never split (chunks are whole trials), so 1 x {big} "
                       f"pulses runs as one {big}-pulse batch beyond `sim.max_memory_gb` and costs "
                       f"{pp[big]['per_pulse_min_s'] / pp[mid]['per_pulse_min_s']:.2f}x per pulse what 1 x {mid} does "
                       "(memory-bound); the trials curve, chunked, stays linear")
    out.append({"target": "time linear in trials x pulses from 16 pulses up",
                "reached": None if None in verdicts else all(verdicts), "limit": lim_lin,
                "value": "; ".join(f"{k}: max residual {lin[k]['min_s']['max_rel_residual'] * 100:.0f} % (min), "
                                   f"{lin[k]['median_s']['max_rel_residual'] * 100:.0f} % (median)"
                                   for k in keys if "min_s" in lin[k])
                + f" ({th_txt(res['scaling']['threads'])}; linear: max relative residual of the affine fit <= 15 %)"})
    return out


# ------------------------------------------------------------------------------------ outputs


def g(x, f="{:.2f}", none="-"):
    return none if x is None else f.format(x)


def ms(x):
    if x is None:
        return "-"
    if abs(x) >= 1e-3:
        return f"{x * 1e3:.2f} ms"
    return f"{x * 1e6:.1f} us"


def rendered(res: dict) -> str:
    return f" (text re-rendered from its saved numbers with `{res['rendered_with']}`)" if res.get("rendered_with") else ""


def machine_line(m: dict) -> str:
    return (f"{m['cpu_model']}, {m['logical_cpus']} logical CPUs ({m['cpus_available']} available), torch "
            f"{m['torch']} ({m['torch_num_threads']} threads, MKL {'yes' if m['torch_mkl'] else 'no'}), NumPy "
            f"{m['numpy']}, SciPy {m['scipy']}, Python {m['python']}")


def md_ladder(res: dict, plan: Plan) -> str:
    tim, pts, m = res["timing"], res["grid"], res["machine"]
    L = [HEADINGS["ladder"], "",
         f"Produced by `{res['command']}`{rendered(res)} ({res['runtime_s'] / 60:.1f} min; load average at start "
         f"{' '.join(res['loadavg_start'])}, at end {' '.join(res['loadavg_end'])}). Machine: {machine_line(m)}. "
         "Timings are ratios measured in one run; absolute times hold for this machine only.", "",
         "Scenes: `conf/config.yaml` defaults (600 km, gate 100 m short) with `scene.input_power_dbm` as listed; "
         "the photodiode CNR is `torchladar.levels.auto.scene_cnr_db`. Errors are the level minus `passband` on "
         "the same scene, +- one MC standard uncertainty (see the module docstring of `torchladar/bench.py`): "
         "`if` shares passband's noise draws (paired), `baseband` and `beat` use other seeds (independent; every "
         "grid point has its own seeds), "
         "`budget` has no MC uncertainty of its own. *(MC)*: |error| < 2 sigma, i.e. within Monte Carlo "
         "uncertainty. 'n/a': no measurable signal (S <= N) in one of the two runs.", "",
         "### Run time per pulse", "",
         f"Scene {plan.timing_power_dbm:g} dBm; median (min) over {res['timing_rounds']} interleaved rounds of "
         "the whole run (building the simulator included) / (trials x pulses), with torch at "
         + " and ".join(str(t) for t in plan.threads) + " intra-op thread(s) (`torch.set_num_threads`; "
         f"other processes used {res['other_load_start']:.1f} cores at the start: on a shared 2-core machine a "
         "second torch thread waits for a busy core at every parallel region, so the 1-thread numbers are the "
         f"robust ones, and the baseline's thread count). *vs passband*: passband's time over the level's "
         f"(same receiver, pulses, dtype, {plan.threads[0]} thread). *vs NumPy*: the NumPy/SciPy float64 baseline "
         "(`benchmarks/numpy_baseline.py`, envelope chain only, "
         f"{plan.baseline_ensemble[0]} x {plan.baseline_ensemble[1]} trials x pulses, one pulse at a time) over the "
         "level's time per pulse. *Throughput*: samples per second at the level's own rate (a sample: one time "
         "sample of one pulse of one trial of the signal the level simulates: passband/if 400 000 real samples "
         "at 10 GS/s per 40 us pulse, baseband 50 000 complex at 1.25 GS/s, beat 858 at 21.45 MS/s; all pulses "
         "counted, also where beat folds them into one draw) and passband-equivalent (400 000 per pulse).", ""]
    base = tim.get("baseline")
    if base:
        L += [f"NumPy/SciPy float64 baseline: {ms(base['median_s'])} per pulse (median; min {ms(base['min_s'])}).", ""]
    th0 = plan.threads[0]
    ths = plan.threads
    head = "| receiver | pulses | level | trials | " + " | ".join(
        f"float32, {t} thr. (min)" for t in ths) + f" | float64, {th0} thr. | vs passband | " + " | ".join(
        f"vs NumPy, {t} thr." for t in ths) + " | throughput [S/s] | passband-equiv. [S/s] |"
    L += [head, "| --- | ---: | --- | ---: | " + " | ".join("---:" for _ in ths) + " | ---: | ---: | "
          + " | ".join("---:" for _ in ths) + " | ---: | ---: |"]
    for det in DETECTORS:
        for P in plan.pulses:
            for level in LEVELS:
                s = tim.get(tkey(th0, det, P, level))
                if not s:
                    continue
                s64 = tim.get(tkey(th0, det, P, level, "float64"))
                cells = []
                for t in ths:
                    x = tim.get(tkey(t, det, P, level))
                    cells.append(f"{ms(x['median_s'])}{'' if x['uncontended_only'] else '+'} ({ms(x['min_s'])})" if x else "-")
                vsb = [g(tim.get(tkey(t, det, P, level), {}).get("vs_baseline_median"), "{:.0f}x") for t in ths]
                L.append(f"| {det} | {P} | {level} | {s['trials']} | " + " | ".join(cells)
                         + f" | {ms(s64['median_s']) if s64 else '-'} | {s['vs_passband_median']:.1f}x | "
                         + " | ".join(vsb)
                         + f" | {g(s.get('throughput_samples_s'), '{:.2e}')} | {s['passband_equiv_samples_s']:.2e} |")
    L += ["", "(+: fewer than 3 uncontended samples; all samples used.) The beat level draws N pulses of noise "
          "as one draw of 1/N the variance (no per-pulse taps), so its time per pulse falls with N; the budget "
          "level computes its closed form once per distinct scene (a fixed scene: once), so its time per pulse falls with trials x pulses.", "",
          "### Error against passband", "",
          "| receiver | input | CNR | regime | pulses | passband SNR | level | level SNR | SNR error [dB] "
          "| RMSE ratio | Pd difference |",
          "| --- | ---: | ---: | --- | ---: | ---: | --- | ---: | ---: | ---: | ---: |"]
    for pt in pts:
        pb = pt["levels"]["passband"]
        pbtxt = "no signal" if pb["output_snr_db"] is None else f"{pb['output_snr_db']:.2f} +- {pb['output_snr_db_sigma']:.2f}"
        for level in LEVELS[1:]:
            st, c = pt["levels"][level], pt["levels"][level]["vs_passband"]
            mc = lambda w: " *(MC)*" if w else ""  # noqa: E731
            err = "n/a" if c["snr_error_db"] is None else f"{fmt_err(c)}{mc(c['snr_within_mc'])}"
            rr = "-" if c["range_rmse_ratio"] is None else f"{c['range_rmse_ratio']:.3g} +- {c['range_rmse_ratio_sigma']:.2g}{mc(c['rmse_within_mc'])}"
            pd = f"{c['pd_diff']:+.3f} +- {c['pd_diff_sigma']:.3f}{mc(c['pd_within_mc'])}"
            L.append(f"| {pt['detector']} | {pt['input_power_dbm']:g} dBm | {pt['cnr_db']:+.1f} dB | {pt['regime']} "
                     f"| {pt['pulses']} | {pbtxt} | {level} | {g(st['output_snr_db'])} | {err} | {rr} | {pd} |")
    tr = plan.trials
    L += ["", "Trials per run (1 / 10 pulses): " + ", ".join(
        f"{lv} {tr[lv][plan.pulses[0]]}" + (f"/{tr[lv][plan.pulses[-1]]}" if len(plan.pulses) > 1 else "")
        for lv in LEVELS) + "; range RMSE and Pd at the thresholds of `receiver.detection_pfa`. Passband's range "
        "RMSE below threshold is dominated by outliers anywhere in the window.", ""]
    sc = res.get("sigma_check") or []
    if sc:
        L += ["MC uncertainty check (the delta-method sigma of one run against the standard deviation of the SNR "
              f"over independent seeds; {plan.timing_power_dbm:g} dBm, 1 pulse):", "",
              "| receiver | level | trials | seeds | scatter over seeds [dB] | delta-method sigma [dB] |",
              "| --- | --- | ---: | ---: | ---: | ---: |"]
        for r in sc:
            L.append(f"| {r['detector']} | {r['level']} | {r['trials']} | {r['seeds']} | {g(r['seed_scatter_db'], '{:.3f}')} "
                     f"| {g(r['mean_delta_sigma_db'], '{:.3f}')} |")
        L.append("")
    L += ["### float32 against float64", "",
          f"Same seed, so the same float32 normals in both; {plan.precision_trials} trials x 1 pulse. "
          "max |Y32 - Y64| over max |Y64| across the range window of all trials, the same at the true bin, and the "
          "output-SNR difference.", "",
          "| receiver | level | input | max rel. | at k_t | SNR f32 - f64 [dB] |", "| --- | --- | ---: | ---: | ---: | ---: |"]
    for r in res["precision"]:
        L.append(f"| {r['detector']} | {r['level']} | {r['input_power_dbm']:g} dBm | {r['max_rel']:.1e} | {r['peak_rel']:.1e} "
                 f"| {g(r['snr_diff_db'], '{:+.1e}')} |")
    L += ["", "![run time against error](figures/pareto.png)", "",
          "`docs/figures/pareto.png`: time per pulse (float32, median) against |SNR error| per level; error bars "
          "one sigma; the dashed lines mark passband's time.", "",
          f"Raw numbers: `{res['json_path']}`, `{res['csv_path']}`; the calibration table: "
          f"`{res.get('calibration_path') or '(not written)'}`.", ""]
    return "\n".join(L)


def md_scaling(res: dict, plan: Plan) -> str:
    sc = res["scaling"]
    L = [HEADINGS["scaling"], "",
         f"Produced by `{res['command']}`{rendered(res)} (machine as above; envelope receiver, float32, {plan.timing_power_dbm:g} "
         f"dBm, {plan.scaling_repeats} interleaved repeats, min and median). Trials curve: pulses = 1; pulses "
         "curve: trials = 1; pulse-length curve: `system.pulse_length_s` "
         + ", ".join(f"{v:g}" for v in plan.scaling_lengths_us)
         + " us with `system.pri_s` = max(100 us, 2T) and `scene.gate_m` = `scene.range_m` - 100 m x T/40 us (the "
         "beat stays at 4.33 MHz), trials " + ", ".join(f"{k} {v}" for k, v in plan.scaling_length_trials.items())
         + ".", "",
         "![scaling](figures/scaling.png)", "",
         "Linearity from 16 trials x pulses up (an affine fit t = a + b*TP over those points):", "",
         "| curve | points | per pulse b | intercept a | max rel. residual (min / median) | log-log slope | linear |",
         "| --- | ---: | ---: | ---: | ---: | ---: | --- |"]
    for k, v in sc["linearity"].items():
        if k.startswith("length") or "min_s" not in v:
            continue
        L.append(f"| {k} | {v['points']} | {ms(v['min_s']['per_pulse_s'])} | {ms(v['min_s']['intercept_s'])} "
                 f"| {v['min_s']['max_rel_residual'] * 100:.0f} % / {v['median_s']['max_rel_residual'] * 100:.0f} % "
                 f"| {v['min_s']['loglog_slope']:.2f} | {'yes' if v['linear'] else 'no'} |")
    L += ["", "Time per pulse against samples per pulse (min):", "",
          "| level | " + " | ".join(f"{v:g} us" for v in plan.scaling_lengths_us) + " | log-log slope |",
          "| --- | " + " | ".join("---:" for _ in plan.scaling_lengths_us) + " | ---: |"]
    for level in sc["levels"]:
        pts = sc["curves"][f"length/{level}"]
        cells = [f"{ms(p['per_pulse_min_s'])} ({p['x']} S)" for p in pts]
        sl = sc["linearity"].get(f"length/{level}", {}).get("loglog_slope_per_pulse_vs_samples")
        L.append(f"| {level} | " + " | ".join(cells) + f" | {g(sl)} |")
    L += ["", "The beat level folds pulses into one noise draw, so its pulses curve is flat apart from the final "
          "mean; the intercept a is the once-per-run work (building the simulator, the deterministic signal).", ""]
    return "\n".join(L)


def md_floors(res: dict, plan: Plan) -> str:
    tim = res["timing"]
    L = [HEADINGS["floors"], "",
         f"Produced by `{res['command']}`{rendered(res)} (machine as above; the same interleaved rounds as the run-time table). "
         "A level's floor is the random-number generation and the FFTs its plan cannot avoid, timed as bare torch "
         "calls of the same shapes and dtypes on the same ensemble: passband/if envelope: randn of the noise bins "
         "(2 x 25 600 normals per pulse) + irfft/rfft at 400 000 + irfft/rfft at 80 000 (the decimated dechirp); "
         "passband/if iq: randn + ifft/fft (complex) at 80 000; baseband envelope: randn (2 x 24 001) + ifft "
         "(complex) + rfft + irfft + rfft at 50 000; baseband iq: randn (2 x 25 601) + ifft/fft (complex) at "
         "50 000; beat: randn of 858 (x2 for iq) per trial (one draw for all pulses) + an rfft (fft) of 858. "
         "*floor*: one `torch.randn` for the ensemble; *streams*: the package's per-trial generators "
         "(`torchladar.rng.randn_per_trial`, one seeded generator per trial).", "",
         "| threads | receiver | pulses | level | dtype | trials | level | floor | level / floor | streams floor "
         "| level / streams | level run only / floor |",
         "| ---: | --- | ---: | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for th in plan.threads:
        for det in DETECTORS:
            for P in plan.pulses:
                for level in ("passband", "if", "baseband", "beat"):
                    for dtype in ("float32", "float64"):
                        s = tim.get(tkey(th, det, P, level, dtype))
                        fl_level = "passband" if level == "if" else level
                        f = tim.get(tkey(th, det, P, fl_level, dtype, "floor"))
                        fs = tim.get(tkey(th, det, P, fl_level, dtype, "floor_streams"))
                        if not s or not f:
                            continue
                        ro = s.get("run_only_median_s")
                        L.append(f"| {th} | {det} | {P} | {level} | {dtype} | {s['trials']} | {ms(s['median_s'])} "
                                 f"| {ms(f['median_s'])} | {s['over_floor_median']:.2f}x | {ms(fs['median_s'])} "
                                 f"| {s['over_floor_streams_median']:.2f}x | {g(ro / f['median_s'] if ro else None, '{:.2f}x')} |")
    L += ["", "Times per pulse (median). The level's time includes building the simulator and its once-per-scene "
          "deterministic part; the floors do not (*run only*: the simulator's own `runtime_s`, without building it).",
          ""]
    return "\n".join(L)


def md_targets(res: dict) -> str:
    L = [HEADINGS["targets"], "",
         f"Produced by `{res['command']}`{rendered(res)} (machine as above; all ratios from that one run).", "",
         "| target | reached | measured | what limits it |", "| --- | --- | --- | --- |"]
    for t in res["targets"]:
        r = {True: "**yes**", False: "**no**", None: "not resolved" if "not resolved" in t.get("limit", "") else "n/a"}[
            t["reached"]]
        L.append(f"| {t['target']} | {r} | {t['value']} | {t.get('limit', '')} |")
    notes = res.get("target_notes") or []
    if notes:
        L += [""] + notes
    a = res.get("auto")
    if a:
        L += ["", f"auto on the default scene: photodiode CNR {a['cnr_db']:.1f} dB, {a['trials']} trials x "
              f"{a['pulses']} pulses, {a['detector']} receiver; with the new table it picks "
              f"`{a['chosen_with_new_table']}` ({a['reason']}); the simulator (shipped table) ran "
              f"`{a['auto_fidelity']}`. Output SNR: auto {g(a['auto_snr_db'])} dB, passband "
              f"{g(a['passband_snr_db'])} dB ('-': no measurable signal).", "",
              "auto's choice on the grid scenes (`sim.tolerance_db` = "
              f"{a['tolerance_db']:g} dB):", "",
              "| receiver | input | CNR | pulses | auto picks |", "| --- | ---: | ---: | ---: | --- |"]
        for c in a["grid_choices"]:
            L.append(f"| {c['detector']} | {c['input_power_dbm']:g} dBm | {c['cnr_db']:+.1f} dB | {c['pulses']} | {c['choice']} |")
    L.append("")
    return "\n".join(L)


def md_memory(mem: dict) -> str:
    L = [HEADINGS["memory"], "",
         f"Produced by `{mem['command']}` on {mem['machine']}. The passband level (envelope, "
         f"float32, {mem['power_dbm']:g} dBm, {mem['run'].get('threads', '?')} torch thread(s)) runs in a subprocess "
         f"with `sim.max_memory_gb={mem['max_memory_gb']:g}`; "
         "the peak resident set size is `VmHWM` from /proc/self/status at its end. Reference: the same subprocess on "
         f"{mem['reference']['trials']} trial x {mem['reference']['pulses']} pulses.", "",
         "| run | trials x pulses | pulses in all | chunk (trials x pulses) | wall time | time per pulse | peak RSS (VmHWM) |",
         "| --- | --- | ---: | ---: | ---: | ---: | ---: |"]
    for name in ("reference", "run", "single_trial", "run_fixed_mmap_threshold"):
        r = mem.get(name)
        if r is None:
            continue
        L.append(f"| {name} | {r['trials']} x {r['pulses']} | {r['trials'] * r['pulses']} | "
                 f"{r['chunk_trials']} x {r.get('chunk_pulses', r['pulses'])} "
                 f"| {r['wall_s']:.1f} s | {ms(r['wall_s'] / (r['trials'] * r['pulses']))} | {r['vmhwm_mb']:.0f} MB |")
    budget_mb = mem["max_memory_gb"] * 1024
    L += ["", f"Peak RSS above the reference: {mem['run']['vmhwm_mb'] - mem['reference']['vmhwm_mb']:.0f} MB "
          f"against the {mem['max_memory_gb']:g} GB budget ({budget_mb:.0f} MB); total peak RSS "
          f"{mem['run']['vmhwm_mb']:.0f} MB ({'within' if mem['run']['vmhwm_mb'] <= budget_mb else 'ABOVE'} the budget)."]
    one = mem.get("single_trial")
    if one:
        L[-1] += (f" The single trial of {one['pulses']} pulses (one such trial alone needs more than the budget) "
                  f"ran in chunks of {one.get('chunk_pulses', '?')} pulses and peaked at {one['vmhwm_mb']:.0f} MB "
                  f"({'within' if one['vmhwm_mb'] <= budget_mb else 'ABOVE'} the budget).")
    fx = mem.get("run_fixed_mmap_threshold")
    if fx:
        L[-1] += (f" *run_fixed_mmap_threshold* is the same run with `MALLOC_MMAP_THRESHOLD_=65536` in the "
                  f"environment (glibc's dynamic mmap threshold pinned): {fx['vmhwm_mb'] - mem['reference']['vmhwm_mb']:.0f} "
                  "MB above the reference.")
    L[-1] += (" `Simulator.run` writes each chunk's spectra into one preallocated output and gives the freed heap "
              "back to the OS after each chunk (`torchladar/memory.py`); before that, the list of small per-chunk "
              "results pinned glibc's heap above each chunk's freed temporaries and the resident set grew chunk "
              "after chunk (19 GB after 12 minutes of the 10^5-pulse run; "
              "`tests/test_memory.py::test_resident_memory_stays_flat_over_many_chunks` fails on that code).")
    if mem.get("note"):
        L[-1] += " " + mem["note"]
    L.append("")
    return "\n".join(L)


def write_sections(path: Path, sections: dict[str, str]) -> None:
    """Replace (or append) each ``## heading`` section of ``path``, keeping all others."""
    text = path.read_text() if path.exists() else \
        "# Benchmarks\n\nEvery figure here is produced by the command quoted with it.\n"
    for heading, body in sections.items():
        body = body.rstrip("\n") + "\n"
        lines = text.split("\n")
        if heading not in lines:
            text = text.rstrip("\n") + "\n\n" + body
            continue
        i = lines.index(heading)
        j = next((k for k in range(i + 1, len(lines)) if lines[k].startswith("## ")), len(lines))
        before, after = "\n".join(lines[:i]), "\n".join(lines[j:])
        text = before + ("\n" if before else "") + body + ("\n" + after if after.strip() else "")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)


def csv_rows(res: dict) -> list[dict]:
    rows = []

    def add(kind, det="", level="", dtype="", power="", cnr="", pulses="", trials="", x="", metric="", value=None,
            sigma=None):
        rows.append(dict(kind=kind, detector=det, level=level, dtype=dtype, input_power_dbm=power, cnr_db=cnr,
                         pulses=pulses, trials=trials, x=x, metric=metric, value=value, sigma=sigma))

    for pt in res["grid"]:
        for level, st in pt["levels"].items():
            base = dict(det=pt["detector"], level=level, dtype="float32", power=pt["input_power_dbm"],
                        cnr=round(pt["cnr_db"], 3), pulses=pt["pulses"], trials=st["trials"])
            add("grid", metric="output_snr_db", value=st["output_snr_db"], sigma=st["output_snr_db_sigma"], **base)
            add("grid", metric="range_rmse_m", value=st["range_rmse_m"],
                sigma=st["range_rmse_m"] * st["range_rmse_rel_sigma"], **base)
            add("grid", metric="detection_probability", value=st["detection_probability"],
                sigma=st["detection_sigma"], **base)
            c = st.get("vs_passband")
            if c:
                add("grid", metric="snr_error_db", value=c["snr_error_db"], sigma=c["snr_error_sigma_db"], **base)
                add("grid", metric="range_rmse_ratio", value=c["range_rmse_ratio"], sigma=c["range_rmse_ratio_sigma"],
                    **base)
                add("grid", metric="pd_diff", value=c["pd_diff"], sigma=c["pd_diff_sigma"], **base)
    for key, s in res["timing"].items():
        base = dict(det=s["detector"], level=s["level"] if s["kind"] in ("level", "baseline") else f"{s['level']}:{s['kind']}",
                    dtype=s["dtype"], power=res["plan"]["timing_power_dbm"], pulses=s["pulses"], trials=s["trials"],
                    x=f"threads={s['threads']}")
        add("timing", metric="median_s_per_pulse", value=s["median_s"], **base)
        add("timing", metric="min_s_per_pulse", value=s["min_s"], **base)
        for k in ("throughput_samples_s", "vs_passband_median", "vs_baseline_median", "over_floor_median",
                  "over_floor_streams_median"):
            if k in s:
                add("timing", metric=k, value=s[k], **base)
    for r in res["precision"]:
        base = dict(det=r["detector"], level=r["level"], power=r["input_power_dbm"], pulses=1, trials=r["trials"])
        add("precision", metric="max_rel_f32_vs_f64", value=r["max_rel"], **base)
        add("precision", metric="snr_diff_db_f32_minus_f64", value=r["snr_diff_db"], **base)
    for k, pts in res["scaling"]["curves"].items():
        axis, level = k.split("/")
        for p in pts:
            add("scaling", det="envelope", level=level, dtype="float32", pulses=p["pulses"], trials=p["trials"],
                x=p["x"], metric=f"{axis}:min_s", value=p["min_s"])
            add("scaling", det="envelope", level=level, dtype="float32", pulses=p["pulses"], trials=p["trials"],
                x=p["x"], metric=f"{axis}:median_s", value=p["median_s"])
    return rows


COLORS = {"passband": "k", "if": "tab:gray", "baseband": "tab:blue", "beat": "tab:orange", "budget": "tab:green"}
MARKERS = {"far below": "v", "below": "s", "near": "o", "above": "^", "far above": "D"}


def fig_pareto(res: dict, plan: Plan, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tim = res["timing"]
    fig, axes = plt.subplots(len(DETECTORS), len(plan.pulses), figsize=(5.2 * len(plan.pulses), 4.2 * len(DETECTORS)),
                             squeeze=False)
    for i, det in enumerate(DETECTORS):
        for j, P in enumerate(plan.pulses):
            ax = axes[i][j]
            th = plan.threads[0]
            pb = tim.get(tkey(th, det, P, "passband"))
            if pb:
                ax.axvline(pb["median_s"], color="k", ls="--", lw=0.8)
            for level in LEVELS[1:]:
                s = tim.get(tkey(th, det, P, level))
                if not s:
                    continue
                for pt in res["grid"]:
                    if pt["detector"] != det or pt["pulses"] != P:
                        continue
                    c = pt["levels"][level]["vs_passband"]
                    if c["snr_error_db"] is None:
                        continue
                    y, e = abs(c["snr_error_db"]), c["snr_error_sigma_db"]
                    y = max(y, 1e-6)
                    lo = min(e, y * 0.999)
                    jitter = 1 + 0.06 * (list(REGIMES).index(pt["input_power_dbm"]) - 2) if pt["input_power_dbm"] in REGIMES else 1
                    ax.errorbar(s["median_s"] * jitter, y, yerr=[[lo], [e]], fmt=MARKERS.get(pt["regime"], "o"),
                                color=COLORS[level], ms=6, capsize=2, lw=0.8,
                                mfc="none" if pt["regime"] in ("far below", "far above") else COLORS[level])
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.set_title(f"{det} receiver, {P} pulse{'s' if P > 1 else ''}")
            ax.set_xlabel(f"run time per pulse [s] (float32, {th} thread, median)")
            ax.set_ylabel("|output-SNR error vs passband| [dB]")
            ax.axhline(0.5, color="r", ls=":", lw=0.8)
            ax.grid(True, which="both", alpha=0.3)
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color=COLORS[lv], marker="o", ls="", label=lv) for lv in LEVELS[1:]]
    handles += [Line2D([], [], color="0.4", marker=mk, ls="", label=f"{rg}") for rg, mk in MARKERS.items()]
    handles += [Line2D([], [], color="k", ls="--", label="passband time"),
                Line2D([], [], color="r", ls=":", label="tolerance 0.5 dB")]
    fig.legend(handles=handles, loc="lower center", ncol=6, fontsize=8)
    fig.suptitle(f"torchladar fidelity ladder: run time against error ({res['machine']['cpu_model']})", fontsize=10)
    fig.tight_layout(rect=(0, 0.07, 1, 0.97))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fig_scaling(res: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sc = res["scaling"]
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.4))
    for level in sc["levels"]:
        for ax, axis in zip(axes[:2], ("trials", "pulses")):
            pts = sc["curves"][f"{axis}/{level}"]
            x = [p["x"] for p in pts]
            ax.plot(x, [p["min_s"] for p in pts], "o-", color=COLORS[level], label=f"{level} (min)")
            ax.plot(x, [p["median_s"] for p in pts], ":", color=COLORS[level], lw=0.8)
            lin = sc["linearity"].get(f"{axis}/{level}", {}).get("min_s")
            if lin:
                xx = np.array([v for v in x if v >= 16], float)
                yy = lin["intercept_s"] + lin["per_pulse_s"] * xx
                ok = yy > 0
                ax.plot(xx[ok], yy[ok], "-", color=COLORS[level], lw=3, alpha=0.25)
            # proportional to trials x pulses through the largest point
            xx = np.array(x, float)
            ax.plot(xx, pts[-1]["min_s"] * xx / xx[-1], "--", color=COLORS[level], lw=0.6, alpha=0.6)
        pts = sc["curves"][f"length/{level}"]
        axes[2].plot([p["x"] for p in pts], [p["per_pulse_min_s"] for p in pts], "o-", color=COLORS[level],
                     label=level)
        for p in pts:
            axes[2].annotate(f"{p['pulse_length_us']:g} us", (p["x"], p["per_pulse_min_s"]), fontsize=7,
                             textcoords="offset points", xytext=(3, 3))
    axes[0].set_xlabel("trials (pulses = 1)")
    axes[1].set_xlabel("pulses (trials = 1)")
    for ax in axes[:2]:
        ax.set_ylabel("run time [s]")
    axes[2].set_xlabel("samples per pulse (the level's own rate)")
    axes[2].set_ylabel("run time per pulse [s] (min)")
    for ax in axes:
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    axes[0].set_title("time against trials (dotted: median; wide: affine fit >= 16;\ndashed: proportional)",
                      fontsize=9)
    axes[1].set_title("time against pulses")
    axes[2].set_title("per pulse against pulse length (10-80 us)")
    fig.suptitle(f"torchladar scaling, envelope receiver, float32 ({res['machine']['cpu_model']}, "
                 f"{sc['threads']} thread)", fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def jsonable(x):
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, (np.floating, np.integer)):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def load_baseline():
    path = ROOT / "benchmarks" / "numpy_baseline.py"
    if not path.exists():
        return None
    try:
        spec = importlib.util.spec_from_file_location("torchladar_numpy_baseline", path)
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        return mod.run_baseline
    except ImportError:
        return None


# ------------------------------------------------------------------------------------ memory


def vmhwm_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def memory_child(trials: int, pulses: int, max_gb: float, power: float, threads: int | None) -> None:
    if threads:
        torch.set_num_threads(threads)
    cfg = compose(overrides("envelope", "passband", power, trials, pulses, 0, extra=[f"sim.max_memory_gb={max_gb:g}"]))
    t0 = time.perf_counter()
    sim = Simulator.from_config(cfg)
    out = sim.run(progress=False)
    wall = time.perf_counter() - t0
    print(json.dumps({"trials": trials, "pulses": pulses, "wall_s": wall, "chunk_trials": sim.chunking()[0],
                      "chunk_pulses": sim.chunking()[1],
                      "threads": torch.get_num_threads(),
                      "vmhwm_mb": vmhwm_mb(), "output_snr_db": out.results["output_snr_db"]}))


def memory_main(args, command: str, log) -> int:
    ppt = args.pulses_per_trial
    trials = max(1, args.pulses // ppt)
    threads = int(args.threads) if args.threads else free_cores()[1]

    def child(t, p, env=None):
        cmd = [sys.executable, "-m", "torchladar.bench", "--memory-child", str(t), str(p),
               "--max-memory-gb", str(args.max_memory_gb), "--power-dbm", str(args.power_dbm),
               "--threads", str(threads)]
        r = subprocess.run(cmd, capture_output=True, text=True, check=False,
                           env=None if env is None else {**os.environ, **env})
        if r.returncode != 0:
            raise RuntimeError(f"memory child failed ({r.returncode}): {r.stderr[-2000:]}")
        return json.loads(r.stdout.strip().splitlines()[-1])

    log(f"memory: reference run 1 x {ppt}")
    ref = child(1, ppt)
    log(f"memory: {trials} x {ppt} = {trials * ppt} pulses, sim.max_memory_gb={args.max_memory_gb:g}")
    run = child(trials, ppt)
    mem = {"command": command, "machine": machine_line(machine()), "torch": torch.__version__,
           "power_dbm": args.power_dbm, "max_memory_gb": args.max_memory_gb, "reference": ref, "run": run,
           "date": _dt.datetime.now().astimezone().isoformat(timespec="seconds")}
    if args.single_trial_pulses:
        log(f"memory: one trial of {args.single_trial_pulses} pulses (pulse chunks)")
        mem["single_trial"] = child(1, args.single_trial_pulses)
    if args.compare_malloc:
        # the same run with glibc's dynamic mmap threshold pinned: large temporaries then always
        # come from (and go back to) mmap, so heap fragmentation cannot pile up across chunks
        log("memory: the same run with MALLOC_MMAP_THRESHOLD_=65536")
        mem["run_fixed_mmap_threshold"] = child(trials, ppt, {"MALLOC_MMAP_THRESHOLD_": "65536"})
    notes = []
    if trials * ppt < 100_000:
        notes.append(f"This run has {trials * ppt} pulses, not the 10^5 of the full check.")
    if args.note:
        notes.append(args.note)
    mem["note"] = " ".join(notes)
    log(json.dumps(mem, indent=1))
    out_json = args.json.parent / "memory.json" if args.json else ROOT / "benchmarks" / "results" / "memory.json"
    out_json.parent.mkdir(parents=True, exist_ok=True)
    out_json.write_text(json.dumps(jsonable(mem), indent=2))
    if args.out is not None:
        write_sections(args.out, {HEADINGS["memory"]: md_memory(mem)})
    log(f"wrote {out_json}" + (f" and {args.out}" if args.out else ""))
    return 0


# -------------------------------------------------------------------------------------- main


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m torchladar.bench", description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="a ~1 minute smoke run on a small grid")
    ap.add_argument("--out", type=Path, default=None, help="Markdown file whose sections are (re)written "
                    "(default docs/benchmarks.md; with --quick: none)")
    ap.add_argument("--calibration", type=Path, default=None, help="calibration table to write (default "
                    "torchladar/calibration.json; with --quick: none)")
    ap.add_argument("--json", type=Path, default=None, help="raw numbers (default benchmarks/results/bench.json)")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--busy-limit", type=float, default=0.3,
                    help="a timing sample is contended when other processes used more cores than this")
    ap.add_argument("--no-baseline", action="store_true", help="skip the NumPy/SciPy baseline")
    ap.add_argument("--threads", default=None, help="comma-separated torch thread counts to time (default: 1 and "
                    "torch's default); the first is the primary one (tables, calibration, scaling)")
    ap.add_argument("--memory", action="store_true", help="run the memory check instead")
    ap.add_argument("--pulses", type=int, default=100_000, help="--memory: pulses in all (trials x pulses)")
    ap.add_argument("--pulses-per-trial", type=int, default=10, help="--memory: pulses per trial")
    ap.add_argument("--max-memory-gb", type=float, default=2.0, help="--memory: sim.max_memory_gb")
    ap.add_argument("--single-trial-pulses", type=int, default=2048,
                    help="--memory: pulses of the one-trial run whose pulses are split (0: skip it)")
    ap.add_argument("--power-dbm", type=float, default=-72.0, help="--memory: input power")
    ap.add_argument("--compare-malloc", action=argparse.BooleanOptionalAction, default=False,
                    help="--memory: also run with glibc's mmap threshold pinned (MALLOC_MMAP_THRESHOLD_=65536)")
    ap.add_argument("--note", default="", help="--memory: a sentence appended to the Memory section")
    ap.add_argument("--memory-child", type=int, nargs=2, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--render", type=Path, default=None,
                    help="re-render --out's sections and the figures from a saved bench.json (no measurements)")
    args = ap.parse_args(argv)
    raw = list(argv if argv is not None else sys.argv[1:])
    command = "python -m torchladar.bench" + "".join(f" {shlex.quote(a)}" for a in raw)

    def log(msg):
        print(msg, flush=True)

    if args.memory_child:
        memory_child(*args.memory_child, args.max_memory_gb, args.power_dbm, int(args.threads) if args.threads else None)
        return 0
    if args.memory:
        return memory_main(args, command, log)
    if args.render:
        res = json.loads(args.render.read_text())
        plan = Plan(**{k: ({int(p) if p.lstrip("-").isdigit() else p: v for p, v in val.items()}
                           if isinstance(val, dict) else val) for k, val in res["plan"].items()})
        for k in ("trials", "timing_trials"):
            setattr(plan, k, {lv: {int(p): t for p, t in d.items()} for lv, d in getattr(plan, k).items()})
        res["targets"] = targets(res, plan)  # recomputed: the verdicts follow this code
        res["rendered_with"] = command
        args.render.write_text(json.dumps(jsonable(res), indent=1, allow_nan=False))
        out = args.out or ROOT / "docs" / "benchmarks.md"
        figs = out.parent / "figures"
        fig_pareto(res, plan, figs / "pareto.png")
        fig_scaling(res, figs / "scaling.png")
        write_sections(out, {HEADINGS["ladder"]: md_ladder(res, plan), HEADINGS["scaling"]: md_scaling(res, plan),
                             HEADINGS["floors"]: md_floors(res, plan), HEADINGS["targets"]: md_targets(res)})
        log(f"rendered {out} and {figs} from {args.render}")
        return 0

    if not args.quick:
        args.out = args.out or ROOT / "docs" / "benchmarks.md"
        args.calibration = args.calibration or Path(__file__).resolve().parent / "calibration.json"
    args.json = args.json or ROOT / "benchmarks" / "results" / ("bench_quick.json" if args.quick else "bench.json")
    plan = quick_plan() if args.quick else default_plan()
    snapshot_conf()
    res_code = code_state()
    device = torch.device(args.device)
    t_start = time.perf_counter()
    res: dict[str, Any] = {"command": command, "machine": machine(), "loadavg_start": loadavg(),
                           "plan": plan.__dict__, "date": _dt.datetime.now().astimezone().isoformat(timespec="seconds")}
    res["code"] = res_code
    log(json.dumps(res["machine"]))
    baseline = None if args.no_baseline else load_baseline()
    sampler = Sampler(args.busy_limit, plan.max_wait_total_s, device)
    phases = {}
    default_threads = torch.get_num_threads()
    plan.threads = [int(t) for t in args.threads.split(",")] if args.threads else \
        ([1] if args.quick else sorted({1, default_threads}))
    load, acc_threads = free_cores()
    res["other_load_start"], res["accuracy_threads"] = load, acc_threads
    log(f"other processes use {load:.2f} cores; accuracy phases with {acc_threads} thread(s), timing with "
        f"{plan.threads}")

    def phase(name, fn):
        log(f"[{time.perf_counter() - t_start:6.0f} s] {name}")
        t0 = time.perf_counter()
        out = fn()
        phases[name] = time.perf_counter() - t0
        return out

    def checkpoint():  # partial results, in case a later phase fails
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.with_suffix(".partial.json").write_text(json.dumps(jsonable(res), indent=1, allow_nan=False))

    torch.set_num_threads(acc_threads)
    res["grid"] = phase("grid: errors against passband", lambda: phase_accuracy(plan, args.device, log))
    res["precision"] = phase("float32 against float64", lambda: phase_precision(plan, args.device, log))
    res["sigma_check"] = phase("MC uncertainty check", lambda: phase_sigma_check(plan, args.device, log))
    torch.set_num_threads(default_threads)
    checkpoint()

    def timing():
        cases = build_timing_cases(plan, args.device, baseline)
        res["timing_rounds"] = run_rounds(cases, plan.rounds, sampler, plan.max_timing_s, log, "timing")
        tim = timing_summary(cases, args.busy_limit)
        derive_ratios(tim)
        return tim

    res["timing"] = phase("timing: levels, floors, baseline", timing)
    for th in plan.threads:
        for det in DETECTORS:
            for P in plan.pulses:
                if tkey(th, det, P, "passband") in res["timing"]:
                    log(f"  {th} thr. {det} x {P}: " + ", ".join(
                        f"{lv} {ms(res['timing'][tkey(th, det, P, lv)]['median_s'])}" for lv in LEVELS))
    if "baseline" in res["timing"]:
        log(f"  baseline {ms(res['timing']['baseline']['median_s'])} per pulse")
    checkpoint()
    res["scaling"] = phase("scaling", lambda: phase_scaling(plan, args.device, sampler, log))
    checkpoint()
    table = calibration_table(res["grid"], res["timing"], command, plan.threads[0])
    if args.calibration:
        args.calibration.parent.mkdir(parents=True, exist_ok=True)
        args.calibration.write_text(json.dumps(jsonable(table), indent=1, allow_nan=False) + "\n")
        res["calibration_path"] = os.path.relpath(args.calibration, ROOT)
        log(f"wrote {args.calibration}")
    res["calibration"] = table
    res["auto"] = phase("auto on the default scene",
                        lambda: phase_auto(plan, args.device, sampler, table, res["grid"], log))
    res["targets"] = targets(res, plan)
    res["phase_s"] = phases
    res["waited_for_quiet_s"] = sampler.waited
    res["runtime_s"] = time.perf_counter() - t_start
    res["loadavg_end"] = loadavg()
    for t in res["targets"]:
        log(f"  target: {t['target']}: {t['reached']} - {t['value']}")

    res["json_path"] = os.path.relpath(args.json, ROOT)
    res["csv_path"] = os.path.relpath(args.json.with_suffix(".csv"), ROOT)
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(jsonable(res), indent=1, allow_nan=False))
    rows = csv_rows(res)
    with open(args.json.with_suffix(".csv"), "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    args.json.with_suffix(".partial.json").unlink(missing_ok=True)
    log(f"wrote {args.json} and {args.json.with_suffix('.csv')}")
    if args.out is not None:
        figs = args.out.parent / "figures"
        fig_pareto(res, plan, figs / "pareto.png")
        fig_scaling(res, figs / "scaling.png")
        write_sections(args.out, {HEADINGS["ladder"]: md_ladder(res, plan), HEADINGS["scaling"]: md_scaling(res, plan),
                                  HEADINGS["floors"]: md_floors(res, plan), HEADINGS["targets"]: md_targets(res)})
        log(f"wrote {args.out} and {figs}/pareto.png, scaling.png")
    log(f"done in {res['runtime_s']:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
