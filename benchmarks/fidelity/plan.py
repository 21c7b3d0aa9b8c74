"""What one run of the fidelity benchmark measures (the default grid, or ``--quick``'s), and how it
composes and runs a configuration (on a snapshot of ``conf/``)."""

from __future__ import annotations

import atexit
import math
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from torchladar import app as _app
from torchladar.budget import beat_frequency_hz
from torchladar.simulator import Simulator


ROOT = Path(__file__).resolve().parent.parent.parent


LEVELS = ("passband", "if", "baseband", "rician", "beat", "budget")
DETECTORS = ("envelope", "iq")
#: levels that run for one receiver only: ``rician`` refuses the I/Q receiver (a ConfigError;
#: ``beat`` is exact for it), so the (iq, rician) pair is measured nowhere
ONLY_FOR = {"rician": "envelope"}
REGIMES = {-95.0: "far below", -84.0: "below", -72.0: "near", -59.0: "above", -50.0: "far above"}


def levels_for(det: str, levels=LEVELS) -> tuple[str, ...]:
    """The levels of ``levels`` that run for receiver ``det`` (``passband`` first)."""
    return tuple(lv for lv in levels if ONLY_FOR.get(lv, det) == det)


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
                "beat": {1: 4096, 10: 4096}, "rician": {1: 2048, 10: 1024},
                "budget": {1: 64, 10: 32}},
        seeds={"passband": 0, "if": 0, "baseband": 1, "beat": 2, "rician": 3, "budget": 0},
        precision_powers=[-84.0, -72.0, -59.0], precision_trials=8,
        timing_power_dbm=-72.0,
        timing_trials={"passband": {1: 32, 10: 4}, "if": {1: 32, 10: 4}, "baseband": {1: 256, 10: 16},
                       "beat": {1: 1024, 10: 1024}, "rician": {1: 1024, 10: 1024},
                       "budget": {1: 32, 10: 32}},
        rounds=5, baseline_ensemble=(2, 2),
        scaling_counts=[1, 4, 16, 32, 64, 128, 256], scaling_lengths_us=[10.0, 20.0, 40.0, 80.0],
        scaling_length_trials={"passband": 16, "baseband": 64, "beat": 256}, scaling_repeats=2,
        sigma_check_seeds=8, sigma_check_trials={"passband": 16, "baseband": 64, "beat": 512, "rician": 512},
        auto_rounds=4, max_timing_s=240.0, max_wait_total_s=45.0,
    )


def quick_plan() -> Plan:
    return Plan(
        powers_dbm=[-72.0], pulses=[1],
        trials={"passband": {1: 16}, "if": {1: 8}, "baseband": {1: 64}, "beat": {1: 512}, "rician": {1: 512},
                "budget": {1: 16}},
        seeds={"passband": 0, "if": 0, "baseband": 1, "beat": 2, "rician": 3, "budget": 0},
        precision_powers=[-72.0], precision_trials=4,
        timing_power_dbm=-72.0,
        timing_trials={"passband": {1: 8}, "if": {1: 8}, "baseband": {1: 32}, "beat": {1: 256}, "rician": {1: 256},
                       "budget": {1: 16}},
        rounds=2, baseline_ensemble=(1, 2),
        scaling_counts=[1, 4, 16, 64], scaling_lengths_us=[20.0, 40.0],
        scaling_length_trials={"passband": 4, "baseband": 16, "beat": 64}, scaling_repeats=1,
        sigma_check_seeds=3, sigma_check_trials={"passband": 8, "baseband": 32, "beat": 128, "rician": 128},
        auto_rounds=2, max_timing_s=40.0, max_wait_total_s=5.0, time_float64=False,
    )


# ----------------------------------------------------------------------------- configs, runs

_CONF_SNAPSHOT: Path | None = None


def snapshot_conf() -> Path:
    """Copy ``conf/`` once, so that a long run composes the configuration its code was imported with,
    whatever happens to the working tree meanwhile (removed when the process exits)."""
    global _CONF_SNAPSHOT
    if _CONF_SNAPSHOT is None:
        top = Path(tempfile.mkdtemp(prefix="benchmarks-fidelity-conf-"))
        atexit.register(shutil.rmtree, top, ignore_errors=True)
        dst = top / "conf"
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
    return int(lv.n_beat if sim.fidelity in ("beat", "rician") else lv.n)
