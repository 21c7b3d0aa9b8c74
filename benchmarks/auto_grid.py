"""``sim.fidelity=auto`` on scenes drawn at random across the configuration space, against passband.

    python -m benchmarks.auto_grid [--scenes 200] [--seed 0] [--out docs/auto.md] [--reference JSON]

Each scene draws: the receiver (envelope or I/Q), the input power (-110 .. +20 dBm), the LO power
(20 uW .. 10 mW), the NEP (2.4e-13 .. 2.4e-10 W/rtHz), the modulation index (0.3 .. 1), the
pulse length (4, 10 or 40 us), the range inside the gate's beat window, the RF amplifier (on or
off), the filter shape (brick wall or Butterworth) and 1-100 pulses. auto runs it, passband runs
it (the reference, other seeds), and the two output SNRs must agree within ``sim.tolerance_db``
plus twice their combined Monte Carlo uncertainty (linear SNR within twice its uncertainty where
either has no measurable signal). auto runs at least 64 trials and at least 256 pulses in all
(:data:`MIN_ENSEMBLE`), its whole time (building the simulator, choosing, running) counted. Speed: auto's time per pulse against the NumPy/SciPy float64
chain's (``benchmarks/numpy_baseline.py``, measured per pulse length in the same process), one
torch thread; each time is the faster of two identical runs. The distribution is written to ``docs/auto.md`` and ``benchmarks/results/auto_grid.json``.

Passband takes most of the time. ``--reference`` takes each
scene's passband result from an earlier run's JSON instead, where the scene (its overrides,
trials and seed) is the same, and says so per scene and in the summary: for a change that leaves
the passband level alone, only auto is run again.
"""

from __future__ import annotations

import argparse
import json
import math
import random
import time
from pathlib import Path

import torch

from benchmarks.machine import machine, machine_line
from benchmarks.numpy_baseline import run_baseline
from torchladar.compose import compose
from torchladar.constants import SPEED_OF_LIGHT_M_S
from torchladar.levels import scene_cache
from torchladar.simulator import Simulator

PULSE_LENGTHS_S = (4e-6, 10e-6, 40e-6)
TOLERANCE_DB = 0.5  # sim.tolerance_db's default, which auto runs with
#: auto's ensemble: at least this many pulses (trials x pulses, at least 64 trials), as the
#: fast levels' speed target counts them; auto's fixed cost per scene is in its time
MIN_ENSEMBLE = 256


def draw_scene(rng: random.Random) -> list[str]:
    """One scene's overrides (the thesis's system otherwise)."""
    T = rng.choice(PULSE_LENGTHS_S)
    B = 260e6
    k = B / T
    bins = math.floor(10.7e6 * T)
    beat_bin = rng.uniform(3, bins - 3)
    gate = 100e3
    r = gate + beat_bin / T * SPEED_OF_LIGHT_M_S / (2 * k)
    log_uniform = lambda lo, hi: 10 ** rng.uniform(math.log10(lo), math.log10(hi))  # noqa: E731
    pulses = int(round(log_uniform(1, 100)))
    return [f"receiver.detector={rng.choice(['envelope', 'iq'])}", f"scene.input_power_dbm={rng.uniform(-110, 20):.2f}",
            f"system.lo_power_w={log_uniform(2e-5, 1e-2):.4g}", f"system.nep_w_rthz={log_uniform(2.4e-13, 2.4e-10):.4g}",
            f"system.modulation_index={rng.uniform(0.3, 1.0):.3f}", f"system.pulse_length_s={T:g}",
            f"system.pri_s={max(T * 2.5, 10e-6):g}", f"scene.gate_m={gate:g}", f"scene.range_m={r:.6f}",
            f"system.rf_amplifier={rng.choice(['true', 'false'])}",
            f"system.filter_shape={rng.choice(['brickwall', 'butterworth'])}", f"sim.pulses={pulses}"]


def result(overrides: list[str], fidelity: str, trials: int, seed: int, repeats: int = 1) -> tuple[dict, float, str]:
    """One run's results, its time (building the simulator and running it; the fastest of
    ``repeats`` identical runs, as timings on a shared machine are only ever slowed, each the scene's
    first run: nothing kept from the one before, torchladar/levels/scene_cache.py) and its level."""
    cfg = compose(overrides + [f"sim.fidelity={fidelity}", f"sim.trials={trials}", f"sim.seed={seed}",
                               "sim.plots=false", "sim.device=cpu"])
    best = math.inf
    for _ in range(repeats):
        scene_cache.clear()
        start = time.perf_counter()
        sim = Simulator.from_config(cfg)
        out = sim.run(progress=False)
        best = min(best, time.perf_counter() - start)
    return out.results, best, sim.fidelity


def numpy_seconds_per_pulse(T: float) -> float:
    """The NumPy/SciPy chain's time per pulse for the pulse length T [s] (the faster of two runs)."""
    cfg = compose([f"system.pulse_length_s={T:g}", f"system.pri_s={max(T * 2.5, 10e-6):g}", "scene.gate_m=599990"
                   if T < 40e-6 else "scene.gate_m=599900", "sim.plots=false"])
    return min(run_baseline(cfg, trials=1, pulses=2, seed=0)[1] / 2 for _ in range(2))


def agree(ref: dict, fast: dict, tolerance_db: float) -> tuple[bool, float | None]:
    """Whether auto's output SNR is within tolerance + 2 sigma of passband's, and the error [dB]."""
    se = lambda r: (r["output_snr_db_ci95"][1] - r["output_snr_db_ci95"][0]) / 3.92  # noqa: E731
    measurable = lambda r: r["output_snr_db"] is not None and None not in r["output_snr_db_ci95"]  # noqa: E731
    if measurable(ref) and measurable(fast):
        d = fast["output_snr_db"] - ref["output_snr_db"]
        return abs(d) <= tolerance_db + 2 * math.hypot(se(ref), se(fast)), d
    if ref["output_snr"] is None or fast["output_snr"] is None:  # no power in the far bins (an ADC reading zeros)
        return ref["output_snr"] is None and fast["output_snr"] is None, None
    # an interval reaching S <= N in one of them: the linear SNR (S - N)/N, whose standard error
    # is about (1 + SNR)/sqrt(trials) (the target bin's power is exponential-like there)
    lin = lambda r: r["output_snr"]  # noqa: E731
    spread = math.hypot(*((1 + abs(lin(r))) / math.sqrt(r["trials"]) for r in (ref, fast)))
    return abs(lin(fast) - lin(ref)) <= 2 * spread + (10 ** (tolerance_db / 10) - 1) * (1 + abs(lin(ref))), None


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenes", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="docs/auto.md")
    ap.add_argument("--json", default="benchmarks/results/auto_grid.json")
    ap.add_argument("--render", action="store_true", help="rewrite --out from --json without running")
    ap.add_argument("--reference", help="an earlier run's JSON whose passband results of the same scenes are reused")
    a = ap.parse_args(argv)
    if a.render:
        saved = json.loads(Path(a.json).read_text())
        a.scenes, a.seed, a.reference = saved["summary"]["scenes"], saved["seed"], saved.get("reference")
        Path(a.out).write_text(markdown(saved["summary"], saved["scenes"], a, saved["machine"], saved["numpy_per_pulse_s"],
                                          saved["date"]))
        return
    torch.set_num_threads(1)
    numpy_per_pulse = {}
    for T in PULSE_LENGTHS_S:
        numpy_per_pulse[T] = numpy_seconds_per_pulse(T)
    rng = random.Random(a.seed)
    reused = reference_results(a.reference)
    rows = []
    for i in range(a.scenes):
        overrides = draw_scene(rng)
        pulses = int(overrides[-1].split("=")[1])
        T = float(overrides[5].split("=")[1])
        ref_trials = reference_trials(pulses, T)
        try:
            auto, seconds, level = result(overrides, "auto", max(64, math.ceil(MIN_ENSEMBLE / pulses)), seed=10 + i,
                                          repeats=2)
            key = (tuple(overrides), ref_trials, 1000 + i)
            ref = reused.get(key) or result(overrides, "passband", ref_trials, seed=1000 + i)[0]
        except Exception as err:  # noqa: BLE001 - a scene auto or passband refuses is recorded, not fatal
            rows.append({"scene": overrides, "error": f"{type(err).__name__}: {err}"})
            print(f"{i:3d} refused: {type(err).__name__}: {str(err)[:120]}", flush=True)
            continue
        ok, err_db = agree(ref, auto, TOLERANCE_DB)
        per_pulse = seconds / (auto["trials"] * auto["pulses"])
        keep = ("output_snr", "output_snr_db", "output_snr_db_ci95", "trials", "pulses", "detection_probability",
                "range_rmse_m", "runtime_s")
        rows.append({"scene": overrides, "level": level, "reason": auto["fidelity_reason"], "ok": ok,
                     "reference": {"trials": ref_trials, "seed": 1000 + i, "reused": key in reused},
                     "snr_passband_db": ref["output_snr_db"], "snr_auto_db": auto["output_snr_db"], "snr_error_db": err_db,
                     "speedup": numpy_per_pulse[T] / per_pulse, "passband": {k: ref[k] for k in keep},
                     "auto": {k: auto[k] for k in keep}})
        print(f"{i:3d} {level:<9} passband {fmt(ref['output_snr_db'])} auto {fmt(auto['output_snr_db'])} "
              f"{'ok ' if ok else 'BAD'} {numpy_per_pulse[T] / per_pulse:8.0f}x", flush=True)
    summary = summarise(rows)
    a.reference = reference_origin(a.reference)
    Path(a.json).write_text(json.dumps({"machine": machine(), "date": time.strftime("%Y-%m-%d"), "seed": a.seed,
                                        "reference": a.reference,
                                        "numpy_per_pulse_s": {str(k): v for k, v in numpy_per_pulse.items()},
                                        "summary": summary, "scenes": rows}, indent=1, default=str))
    Path(a.out).write_text(markdown(summary, rows, a, machine(), {f"{k:g}": v for k, v in numpy_per_pulse.items()}))
    print(json.dumps(summary, indent=1))


def reference_origin(path: str | None) -> str | None:
    """Where reused passband results come from, for the document: the earlier JSON's date and its
    own origin (a chain of reuses names the run that computed them)."""
    if not path:
        return None
    saved = json.loads(Path(path).read_text())
    return saved.get("reference") or f"the run of {saved['date']} (its benchmarks/results/auto_grid.json)"


def reference_trials(pulses: int, T: float) -> int:
    """Passband's trials for a scene of ``pulses`` pulses of length ``T`` [s]: about 2000 pulses
    of 4 us (8 to 64 trials)."""
    return max(8, min(64, int(2000 / pulses * 4e-6 / T)))


def reference_results(path: str | None) -> dict:
    """An earlier run's passband results by (overrides, trials, seed); empty without ``path``."""
    if not path:
        return {}
    out = {}
    for i, r in enumerate(json.loads(Path(path).read_text())["scenes"]):
        if "error" in r:
            continue
        pulses = int(r["scene"][-1].split("=")[1])
        T = float(r["scene"][5].split("=")[1])
        ref = r.get("reference") or {"trials": reference_trials(pulses, T), "seed": 1000 + i}
        out[(tuple(r["scene"]), ref["trials"], ref["seed"])] = r["passband"]
    return out


def fmt(v) -> str:
    return "  n/m " if v is None else f"{v:6.2f}"


def summarise(rows: list[dict]) -> dict:
    ran = [r for r in rows if "error" not in r]
    levels = {}
    for r in ran:
        levels.setdefault(r["level"], []).append(r)
    return {"scenes": len(rows), "ran": len(ran), "refused": len(rows) - len(ran),
            "passband_reused": sum(bool(r.get("reference", {}).get("reused")) for r in ran),
            "within_tolerance": sum(r["ok"] for r in ran), "at_least_100x": sum(r["speedup"] >= 100 for r in ran),
            "levels": {k: {"scenes": len(v), "within_tolerance": sum(r["ok"] for r in v),
                           "median_speedup": sorted(r["speedup"] for r in v)[len(v) // 2]} for k, v in levels.items()}}


def quantiles(values: list[float], qs=(0.1, 0.5, 0.9)) -> list[float]:
    v = sorted(values)
    return [v[min(len(v) - 1, int(q * len(v)))] for q in qs]


def distribution(rows: list[dict], numpy_per_pulse: dict[str, float]) -> list[str]:
    """The speed-up and the output-SNR error as distributions, per level and pulse length, with
    auto's median time per scene (from the speed-up, the ensemble and the NumPy time per pulse)."""
    ran = [r for r in rows if "error" not in r]
    pulse = lambda r: dict(x.split("=", 1) for x in r["scene"])["system.pulse_length_s"]  # noqa: E731
    seconds = lambda r: numpy_per_pulse[pulse(r)] * r["auto"]["trials"] * r["auto"]["pulses"] / r["speedup"]  # noqa: E731
    out = ["", "Speed-up over the NumPy chain per pulse (10th, 50th, 90th percentile), the share at 100x or more, "
           "auto's median time per scene (building the simulator and running it) and the NumPy chain's time per pulse:",
           "", "| level | pulse length | scenes | p10 | median | p90 | >= 100x | median time per scene | NumPy per pulse |",
           "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for level in sorted({r["level"] for r in ran}):
        for T in sorted({pulse(r) for r in ran}, key=float):
            group = [r for r in ran if r["level"] == level and pulse(r) == T]
            if group:
                p10, p50, p90 = quantiles([r["speedup"] for r in group])
                out.append(f"| {level} | {float(T) * 1e6:g} us | {len(group)} | {p10:.0f}x | {p50:.0f}x | {p90:.0f}x | "
                           f"{sum(r['speedup'] >= 100 for r in group)} | "
                           f"{quantiles([seconds(r) for r in group], (0.5,))[0] * 1e3:.0f} ms | "
                           f"{numpy_per_pulse[T] * 1e3:.1f} ms |")
    errors = [abs(r["snr_error_db"]) for r in ran if r["snr_error_db"] is not None]
    if errors:
        p50, p90, p100 = quantiles(errors, (0.5, 0.9, 1.0))
        out += ["", f"|auto - passband| output SNR where both are measurable ({len(errors)} scenes): median "
                f"{p50:.3f} dB, 90th percentile {p90:.3f} dB, largest {p100:.3f} dB (each within "
                "`sim.tolerance_db` plus twice the two runs' Monte Carlo error)."]
    return out


def markdown(summary: dict, rows: list[dict], a, m: dict, numpy_per_pulse: dict[str, float],
             date: str | None = None) -> str:
    ran = summary["ran"]
    lines = ["# `auto` on random scenes", "",
             f"Produced by `python -m benchmarks.auto_grid --scenes {a.scenes} --seed {a.seed}"
             f"{' --reference <an earlier JSON>' if getattr(a, 'reference', None) else ''}` on {machine_line(m)} "
             f"({date or time.strftime('%Y-%m-%d')}). The scene distribution and the agreement rule are in the module's docstring.",
             "", f"* scenes: {summary['scenes']} drawn, {ran} run, {summary['refused']} refused by configuration checks",
             f"* auto within `sim.tolerance_db` (0.5 dB) plus Monte Carlo of passband: {summary['within_tolerance']} of {ran}",
             f"* auto at least 100x the NumPy chain per pulse: {summary['at_least_100x']} of {ran}",
             f"* passband references: {ran - summary.get('passband_reused', 0)} computed in this run, "
             f"{summary.get('passband_reused', 0)} reused from "
             f"{getattr(a, 'reference', None) or 'an earlier run'} (`--reference`: the same scene, trials and seed)", "",
             "| level auto chose | scenes | within tolerance | median speed-up over NumPy |", "| --- | ---: | ---: | ---: |"]
    for k, v in sorted(summary["levels"].items(), key=lambda kv: -kv[1]["scenes"]):
        lines.append(f"| {k} | {v['scenes']} | {v['within_tolerance']} | {v['median_speedup']:.0f}x |")
    lines += distribution(rows, numpy_per_pulse)
    bad = [r for r in rows if "error" not in r and not r["ok"]]
    if bad:
        lines += ["", "Scenes outside tolerance:", ""] + [f"* `{' '.join(r['scene'])}`: {r['level']}, passband "
                                                          f"{fmt(r['snr_passband_db'])} dB, auto {fmt(r['snr_auto_db'])} dB"
                                                          for r in bad]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
