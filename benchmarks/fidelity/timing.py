"""Run time: the interleaved rounds of the levels, their floors (RNG + unavoidable FFTs) and the
NumPy/SciPy float64 baseline (``benchmarks/numpy_baseline.py``), sampled on a possibly shared machine."""

from __future__ import annotations

import statistics
import time
from dataclasses import dataclass, field
from typing import Any, Callable

import torch

from torchladar.levels import scene_cache
from torchladar.rng import randn_per_trial
from torchladar.simulator import Simulator

from benchmarks.fidelity.plan import DETECTORS, Plan, compose, levels_for, overrides, run_sim, samples_per_pulse
from benchmarks.machine import cpu_snapshot, other_load


PASSBAND_SAMPLES = 400_000
#: the levels whose floors are timed (if shares passband's; rician draws as beat does)
FLOOR_LEVELS = ("passband", "baseband", "beat", "rician")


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
        """(seconds, other processes' load in cores, fn's return value). Each sample is its scene's first
        run: nothing is kept from the previous one (torchladar/levels/scene_cache.py)."""
        scene_cache.clear()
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
    if fid in ("beat", "rician"):
        nb = lv.n_beat
        draws = 1  # no taps: N pulses folded into one draw (rician: the same draw, of its own noise profile)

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
                for level in levels_for(det):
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
                        extra = {"samples_per_pulse": samples_per_pulse(probe)}
                        if level == "rician":
                            lv = probe.level
                            extra["pilot_note"] = (
                                " (here the noise-only closed form)" if lv.noise_only else
                                f" (here a pilot of {lv.pilot_pulses} pulses)" if lv.measured else
                                " (here the closed form with the signal x noise products)")
                        cases.append(Case(tkey(th, det, P, level, dtype), "level", det, level, dtype, P, T, fn,
                                          extra=extra, threads=th))
                        if level in FLOOR_LEVELS:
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
        if "pilot_note" in c.extra:
            s["pilot_note"] = c.extra["pilot_note"]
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


def load_baseline():
    """The NumPy/SciPy float64 baseline's entry point (``None`` without SciPy)."""
    try:
        from benchmarks.numpy_baseline import run_baseline
    except ImportError:
        return None
    return run_baseline
