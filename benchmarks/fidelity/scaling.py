"""Scaling (envelope receiver, float32): time against trials, pulses and samples per pulse."""

from __future__ import annotations

from typing import Any

import numpy as np

from torchladar.simulator import Simulator

from benchmarks.fidelity.plan import Plan, compose, overrides, run_sim, samples_per_pulse
from benchmarks.fidelity.timing import Case, Sampler, run_rounds, summarise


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
