"""Numerical stress grid: hundreds of scenes from the corners of the parameter space.

``python -m tools.stress [--combinations 500] [--seed 0] [--out docs/stress_report.md]``

A Latin-hypercube sample (fixed seed) over input power -160..+40 dBm, LO power 1 uW..100 mW,
modulation index 1e-4..1, NEP 0..1e-9 W/sqrt(Hz), pulses 1..1e4, range 1 m..1000 km (with
the gate), pulse length 1 us..1 ms and chirp bandwidth 1 MHz..2 GHz, each with a receiver
(envelope, iq) and a fidelity level. The RF chain of each scene is the thesis's, scaled with
the chirp (:func:`scaled_system`), so that every combination is a valid configuration. A level
too large for the machine (passband beyond 4e5 samples x 16 pulses, baseband beyond 4e6) is
replaced by the next cheaper one, and the report says so.

Checks per scene:

* finite: no NaN or Inf in the spectrum or the results, float32 and float64;
* precision: float32 against float64 with the same normals (:mod:`torchladar.rng`): output SNR
  within 0.1 dB wherever it is above 0 dB; each trial's range estimate within 1 % of a range
  bin wherever the float64 estimate is within 2 bins of the truth (elsewhere the peak is noise);
* energy bookkeeping (I/Q receiver): the noise-free peak power equals the closed form's
  (:mod:`torchladar.levels.closed_form`) within 2 %, where the closed form applies: the beat
  tone must dominate the carrier's dechirped chirp, whose spectral tails reach the range window
  at ~``c0/(2*pi*f0*T)`` of the carrier against the tone's ``c1/2`` (the check needs
  ``a >= 0.05`` and ``f0*T >= 2000``), and the direct-detection term ``resp*P_in*e**2``, which the
  beat and budget levels also leave out, must be small: ``P_in <= 0.1*P_LO``. Outside that the
  passband, if and baseband levels show the carrier leakage or the direct-detection term and the
  beat and budget levels do not: the report counts these scenes and gives the largest ratio.
"""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch

from torchladar.constants import SPEED_OF_LIGHT_M_S as C

RANGES = {  # name: (low, high, log-scale)
    "input_power_dbm": (-160.0, 40.0, False),
    "lo_power_w": (1e-6, 1e-1, True),
    "modulation_index": (1e-4, 1.0, True),
    "nep_w_rthz": (1e-14, 1e-9, True),
    "pulses": (1, 1e4, True),
    "range_m": (1.0, 1e6, True),
    "pulse_length_s": (1e-6, 1e-3, True),
    "chirp_bandwidth_hz": (1e6, 2e9, True),
}
LEVELS = ("passband", "if", "baseband", "beat", "budget")
COST = {"passband": 4, "if": 3, "baseband": 2, "beat": 1, "budget": 0}


def latin_hypercube(n: int, seed: int) -> list[dict]:
    rng = np.random.default_rng(seed)
    rows = [dict() for _ in range(n)]
    for name, (lo, hi, log) in RANGES.items():
        u = (rng.permutation(n) + rng.random(n)) / n
        v = np.exp(np.log(lo) + u * (np.log(hi) - np.log(lo))) if log else lo + u * (hi - lo)
        for r, x in zip(rows, v):
            r[name] = float(x)
    for r in rows:
        r["pulses"] = int(round(r["pulses"]))
        r["nep_w_rthz"] = 0.0 if rng.random() < 0.1 else r["nep_w_rthz"]
        r["detector"] = str(rng.choice(["envelope", "iq"]))
        r["fidelity"] = str(rng.choice(LEVELS))
    return rows


def scaled_system(bandwidth_hz: float, pulse_length_s: float) -> tuple[list[str], dict]:
    """The thesis's RF chain scaled to a chirp of bandwidth B (start at 0.385*B, as 100/260 MHz),
    as config overrides; the pulse is lengthened if B*T < 128 (the range window needs bins)."""
    B = bandwidth_hz
    T = max(pulse_length_s, 128.0 / B)
    f0 = 100 / 260 * B
    stop = f0 + B
    f_if = 600 / 360 * stop
    brec = f_if + 200 / 360 * stop
    lpf2 = max(0.107 * f0, 20.0 / T)
    lpf1 = 467 / 360 * stop
    f_up = 5 * f_if
    centre = f_up + f_if
    fc = 1.2 * (f_if + brec)
    fs_min = 2.2 * max(centre + 400 / 360 * stop, 2 * fc + stop + brec)
    fs = math.ceil(fs_min * T) / T
    fs_bb = math.ceil(1.1 * (lpf1 + stop + lpf2) * T) / T
    over = [
        f"system.chirp_start_hz={f0}", f"system.chirp_bandwidth_hz={B}", f"system.pulse_length_s={T}",
        f"system.pri_s={2.5 * T}", f"system.if_offset_hz={f_if}", f"system.receiver_bandwidth_hz={brec}",
        f"system.bpf1_low_hz={f_if - 440 / 360 * stop}", f"system.bpf1_high_hz={f_if + 460 / 360 * stop}",
        f"system.upconversion_hz={f_up}", f"system.bpf2_low_hz={centre - 400 / 360 * stop}",
        f"system.bpf2_high_hz={centre + 400 / 360 * stop}", f"system.lpf1_hz={lpf1}", f"system.lpf2_hz={lpf2}",
        f"sim.passband_carrier_hz={fc}", f"sim.passband_sample_rate_hz={fs}", f"sim.baseband_sample_rate_hz={fs_bb}",
    ]
    return over, {"pulse_length_s": T, "lpf2_hz": lpf2, "n_passband": round(fs * T), "n_baseband": round(fs_bb * T),
                  "chirp_rate_hz_s": B / T}


@dataclass
class ComboResult:
    index: int
    params: dict
    fidelity: str
    note: str = ""
    finite: bool = True
    snr32_db: float | None = None
    snr64_db: float | None = None
    snr_diff_db: float | None = None
    range_diff_bins: float | None = None
    energy_ratio: float | None = None
    leakage_free: bool | None = None
    seconds: float = 0.0
    failures: list = field(default_factory=list)


def closed_form_applies(params: dict, info: dict) -> bool:
    """Where the beat/budget tone-only model holds (see the module docstring)."""
    f0 = 100 / 260 * params["chirp_bandwidth_hz"]
    p_in = 10 ** ((params["input_power_dbm"] - 30) / 10)
    return (params["modulation_index"] >= 0.05 and f0 * info["pulse_length_s"] >= 2000
            and p_in <= 0.1 * params["lo_power_w"])


def _feasible(level: str, pulses: int, info: dict) -> bool:
    if level in ("passband", "if"):
        return info["n_passband"] <= 400_000 and info["n_passband"] * min(pulses, 16) <= 2_000_000
    if level == "baseband":
        return info["n_baseband"] * pulses <= 4_000_000
    return True


def run_combo(index: int, params: dict, trials: int = 4) -> ComboResult:
    from torchladar.app import compose
    from torchladar.simulator import Simulator

    start = time.perf_counter()
    over, info = scaled_system(params["chirp_bandwidth_hz"], params["pulse_length_s"])
    level, note = params["fidelity"], ""
    while not _feasible(level, params["pulses"], info):
        cheaper = min((lv for lv in LEVELS if COST[lv] < COST[level]), key=lambda lv: -COST[lv])
        note, level = f"{level} too large (n = {info['n_passband']}); ran {cheaper}", cheaper
    pulses = params["pulses"] if level not in ("passband", "if") else min(params["pulses"], 16)
    if pulses != params["pulses"]:
        note = (note + "; " if note else "") + f"pulses capped at {pulses} at {level}"
    offset_m = C * (info["lpf2_hz"] / 2) / (2 * info["chirp_rate_hz_s"])
    r = max(params["range_m"], 2 * offset_m + 1.0)
    if r != params["range_m"]:
        note = (note + "; " if note else "") + f"range raised to {r:.3g} m to fit the gate"
    over += [f"scene.range_m={r}", f"scene.gate_m={r - offset_m}", f"scene.input_power_dbm={params['input_power_dbm']}",
             f"system.lo_power_w={params['lo_power_w']}", f"system.modulation_index={params['modulation_index']}",
             f"system.nep_w_rthz={params['nep_w_rthz']}", f"receiver.detector={params['detector']}",
             f"sim.fidelity={level}", f"sim.pulses={pulses}", f"sim.trials={trials}", "sim.plots=false",
             "sim.device=cpu", f"sim.seed={index}"]
    res = ComboResult(index, params, level, note)
    out = {}
    for dt in ("float32", "float64"):
        out[dt] = Simulator.from_config(compose(over + [f"sim.dtype={dt}"])).run()
        y = out[dt].spectrum
        res.finite &= bool(torch.isfinite(y).all()) and all(
            math.isfinite(v) for v in (out[dt].results["range_rmse_m"], out[dt].results["noise_power"]))
    r32, r64 = out["float32"].results, out["float64"].results
    res.snr32_db, res.snr64_db = r32["output_snr_db"], r64["output_snr_db"]
    if not res.finite:
        res.failures.append("non-finite values")
    if res.snr64_db is not None and res.snr64_db > 0:
        if res.snr32_db is None:
            res.failures.append("float32 lost the signal")
        else:
            res.snr_diff_db = abs(res.snr32_db - res.snr64_db)
            if res.snr_diff_db > 0.1:
                res.failures.append(f"float32/float64 SNR differ by {res.snr_diff_db:.3f} dB")
    resolution = C / (2 * params["chirp_bandwidth_hz"])
    truth = out["float64"].true_range_m
    good = (out["float64"].range_estimates_m - truth).abs() < 2 * resolution
    if bool(good.any()):
        d = (out["float32"].range_estimates_m - out["float64"].range_estimates_m)[good].abs().max()
        res.range_diff_bins = float(d / resolution)
        if res.range_diff_bins > 0.01:
            res.failures.append(f"float32/float64 range differ by {res.range_diff_bins:.4f} bin")
    leakage_free = closed_form_applies(params, info)
    if params["detector"] == "iq" and level != "budget":
        quiet = over + ["sim.dtype=float64", "sim.thermal_noise=false", "sim.shot_noise=false", "sim.trials=1"]
        sim = Simulator.from_config(compose(quiet))
        peak = float(sim.run().spectrum.abs().max() ** 2)
        ref = float(Simulator.from_config(compose(quiet[:-4] + ["sim.dtype=float64", "sim.fidelity=budget", "sim.trials=1"])).run().spectrum.abs().max() ** 2)
        res.energy_ratio = peak / ref if ref > 0 else None
        res.leakage_free = leakage_free
        if leakage_free and res.energy_ratio is not None and abs(res.energy_ratio - 1) > 0.02:
            res.failures.append(f"noise-free peak power {res.energy_ratio:.4f} x the closed form")
    res.seconds = time.perf_counter() - start
    return res


def run_grid(combinations: int, seed: int, trials: int = 4, progress: bool = True) -> list[ComboResult]:
    from tqdm.auto import tqdm

    rows = latin_hypercube(combinations, seed)
    return [run_combo(i, p, trials) for i, p in enumerate(tqdm(rows, desc="stress", disable=not progress))]


def report(results: list[ComboResult], command: str) -> str:
    fails = [r for r in results if r.failures]
    diffs = [r.snr_diff_db for r in results if r.snr_diff_db is not None]
    rdiffs = [r.range_diff_bins for r in results if r.range_diff_bins is not None]
    energy = [abs(r.energy_ratio - 1) for r in results if r.energy_ratio is not None and r.leakage_free]
    leaky = [r.energy_ratio for r in results if r.energy_ratio is not None and not r.leakage_free]
    levels = {lv: sum(r.fidelity == lv for r in results) for lv in LEVELS}
    lines = [
        "# Numerical stress report", "",
        f"Generated by `{command}` (tools/stress.py: the sampling, the scaled RF chain and the checks).", "",
        f"* combinations run: {len(results)} (levels run: " + ", ".join(f"{k} {v}" for k, v in levels.items()) + ")",
        f"* failures: {len(fails)}",
        f"* non-finite results: {sum(not r.finite for r in results)}",
        f"* worst float32/float64 output-SNR difference (SNR > 0 dB, {len(diffs)} scenes): "
        + (f"{max(diffs):.4f} dB" if diffs else "n/a"),
        f"* worst float32/float64 range difference (detected trials, {len(rdiffs)} scenes): "
        + (f"{max(rdiffs):.2e} bin" if rdiffs else "n/a"),
        f"* worst noise-free I/Q peak power against the closed form ({len(energy)} scenes): "
        + (f"{100 * max(energy):.3f} %" if energy else "n/a"),
        f"* outside the tone-only model (a < 0.05, f0*T < 2000 or P_in > 0.1*P_LO; I/Q scenes not checked): {len(leaky)}, "
        "noise-free peak against the tone-only closed form from " + (f"{min(leaky):.3g} x to {max(leaky):.3g} x" if leaky else "n/a"),
        f"* substitutions (a level too large, pulses capped, range raised): {sum(bool(r.note) for r in results)}",
        f"* total time: {sum(r.seconds for r in results):.0f} s", "",
    ]
    if fails:
        lines += ["## Failures", "", "| # | level | receiver | failures | parameters |", "|---|---|---|---|---|"]
        for r in fails:
            lines.append(f"| {r.index} | {r.fidelity} | {r.params['detector']} | {'; '.join(r.failures)} | "
                         + ", ".join(f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}" for k, v in r.params.items()) + " |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.stress", description=__doc__.splitlines()[0])
    ap.add_argument("--combinations", type=int, default=500)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--trials", type=int, default=4)
    ap.add_argument("--out", type=Path, default=Path("docs/stress_report.md"))
    ap.add_argument("--from-json", type=Path, default=None,
                    help="re-evaluate the checks of a saved run (its .json) instead of simulating again")
    args = ap.parse_args(argv)
    if args.from_json:
        import json as _json

        results = []
        for d in _json.loads(args.from_json.read_text()):
            r = ComboResult(**d)
            _, info = scaled_system(r.params["chirp_bandwidth_hz"], r.params["pulse_length_s"])
            r.leakage_free = closed_form_applies(r.params, info)
            r.failures = [f for f in r.failures if not f.startswith("noise-free peak power")]
            if r.leakage_free and r.energy_ratio is not None and abs(r.energy_ratio - 1) > 0.02:
                r.failures.append(f"noise-free peak power {r.energy_ratio:.4f} x the closed form")
            results.append(r)
    else:
        results = run_grid(args.combinations, args.seed, args.trials)
    cmd = f"python -m tools.stress --combinations {args.combinations} --seed {args.seed} --trials {args.trials}"
    if args.from_json:
        cmd += f"`, checks re-evaluated by `python -m tools.stress --from-json {args.from_json}"
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(report(results, cmd))
    import json

    (args.out.with_suffix(".json")).write_text(json.dumps([asdict(r) for r in results], indent=1, default=str))
    print(report(results, cmd))
    return 1 if any(r.failures for r in results) else 0


if __name__ == "__main__":
    raise SystemExit(main())
