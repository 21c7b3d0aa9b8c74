"""CUDA against the CPU for every level, and the GPU's speed: one command, a few minutes on one GPU.

    python -m benchmarks.gpu_check [--json benchmarks/results/gpu.json]   # needs a CUDA device
    python -m benchmarks.gpu_check --device cpu --quick                  # a dry run (results/gpu_dry_run.json)

* **correctness**: every level (passband, if, baseband, beat, rician, budget; both receivers where
  the level has them) noise-free on both devices (the same numbers to float32 precision: the
  spectra's largest difference over the peak), and with noise (the devices' generators differ,
  so the output SNR must agree within Monte Carlo uncertainty).
  Also two point targets, one moving and one fading on its own (``scene.targets``), noise-free at
  baseband and beat (I/Q).
* **speed** (float32): 10^4 passband pulses (100 trials x 100), and the beat and rician levels at
  10^7 pulses (10^5 trials x 100), as pulses per second; the targets on an H100 are 10^4 passband
  pulses in under 2 s and >= 10^7 pulses/s for beat and rician. And the 64 x 64 scan
  (``experiment=scan``, 4096 pixels of 32 scatterers; issue 16's "a GPU in seconds"), end to end.

It prints a Markdown table for ``docs/benchmarks.md`` ("GPU") and writes the numbers as JSON.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import torch

from benchmarks.machine import machine
from torchladar.compose import compose
from torchladar.levels import scene_cache
from torchladar.simulator import Simulator

SHORT = ["system.pulse_length_s=4e-6", "system.pri_s=10e-6", "scene.gate_m=599990", "sim.plots=false"]
LEVELS = [(level, det) for level in ("passband", "if", "baseband", "beat", "rician", "budget") for det in ("envelope", "iq")
          if not (level == "rician" and det == "iq")]


def outcome(overrides: list[str], device: str, input_power_w: float):
    return Simulator.from_config(compose(overrides + [f"sim.device={device}"]), input_power_w=input_power_w).run(
        progress=False)


def correctness(device: str) -> list[dict]:
    rows = []
    for level, det in LEVELS:
        base = SHORT + [f"sim.fidelity={level}", f"receiver.detector={det}"]
        quiet = base + ["sim.thermal_noise=false", "sim.shot_noise=false", "sim.trials=1", "sim.pulses=1"]
        cpu = outcome(quiet, "cpu", 1e-9).spectrum
        dev = outcome(quiet, device, 1e-9).spectrum.cpu()
        rel = float((dev - cpu).abs().max() / cpu.abs().max())
        noisy = base + ["sim.trials=256", "sim.pulses=4"]
        r_cpu = outcome(noisy, "cpu", 3e-10).results
        r_dev = outcome(noisy, device, 3e-10).results
        lo, hi = r_cpu["output_snr_db_ci95"]
        width = (hi - lo) if lo is not None and hi is not None else 1.0
        diff = r_dev["output_snr_db"] - r_cpu["output_snr_db"]
        rows.append({"level": level, "detector": det, "noise_free_rel_error": rel, "snr_cpu_db": r_cpu["output_snr_db"],
                     "snr_device_db": r_dev["output_snr_db"], "snr_diff_db": diff,
                     "ok": rel < 1e-4 and abs(diff) <= max(0.3, width)})
        print(f"{level:<9} {det:<9} noise-free max |diff|/peak {rel:.1e}; SNR {r_cpu['output_snr_db']:.2f} (cpu) vs "
              f"{r_dev['output_snr_db']:.2f} ({device}): {'ok' if rows[-1]['ok'] else 'MISMATCH'}", flush=True)
    return rows


def memory_gb(device: str) -> int:
    """The runs' memory limit: 40 GB of an H100's 80 on CUDA; 8 GB for a dry run on a CPU."""
    return 40 if device == "cuda" else 8


def two_targets(device: str) -> list[dict]:
    """Two targets, the second moving and a glint (its own Doppler and factor), noise-free on both devices."""
    targets = ("scene.targets=[{range_m:599995.0,input_power_dbm:-80},"
               "{range_m:599997.3,input_power_dbm:-83,velocity_m_s:0.002,model:glint}]")
    rows = []
    for level in ("baseband", "beat"):
        quiet = SHORT + [f"sim.fidelity={level}", "receiver.detector=iq", targets, "sim.thermal_noise=false",
                         "sim.shot_noise=false", "sim.trials=2", "sim.pulses=4"]
        cpu = Simulator.from_config(compose(quiet + ["sim.device=cpu"])).run(progress=False).spectrum
        dev = Simulator.from_config(compose(quiet + [f"sim.device={device}"])).run(progress=False).spectrum.cpu()
        rel = float((dev - cpu).abs().max() / cpu.abs().max())
        rows.append({"level": f"{level} (two targets)", "detector": "iq", "noise_free_rel_error": rel, "ok": rel < 1e-4})
        print(f"{level:<9} two targets noise-free max |diff|/peak {rel:.1e}: {'ok' if rel < 1e-4 else 'MISMATCH'}",
              flush=True)
    return rows


def scan_seconds(device: str, quick: bool) -> dict:
    """The scan experiment end to end (scene, simulation, CFAR, images; no files) on ``device``."""
    from torchladar.experiments import scan

    pixels = 8 if quick else 64
    cfg = compose(["experiment=scan", f"experiment.scan_pixels={pixels}", f"sim.device={device}", "sim.plots=false",
                   f"sim.max_memory_gb={memory_gb(device)}"])
    scan.run(compose(["experiment=scan", "experiment.scan_pixels=4", f"sim.device={device}", "sim.plots=false"]),
             None, echo=lambda *a: None)  # warm-up
    if device == "cuda":
        torch.cuda.synchronize()
    start = time.perf_counter()
    out = scan.run(cfg, None, echo=lambda *a: None)
    if device == "cuda":
        torch.cuda.synchronize()
    seconds = time.perf_counter() - start
    print(f"scan {pixels} x {pixels}: {seconds:.2f} s (flat pixels' RMSE/CRLB {out['flat_rmse_over_crlb']:.2f})",
          flush=True)
    return {"level": f"scan {pixels} x {pixels} ({out['fidelity']})", "trials": pixels**2, "pulses": 1,
            "seconds": seconds, "pulses_per_s": pixels**2 / seconds}


def timed(overrides: list[str], device: str) -> float:
    cfg = compose(overrides + [f"sim.device={device}", "sim.plots=false", f"sim.max_memory_gb={memory_gb(device)}"])
    Simulator.from_config(compose(overrides[:-2] + ["sim.trials=2", "sim.pulses=2", f"sim.device={device}",
                                                    "sim.plots=false"])).run(progress=False)  # warm-up
    scene_cache.clear()  # the timed run computes its scene's values (torchladar/levels/scene_cache.py)
    if device == "cuda":
        torch.cuda.synchronize()
    start = time.perf_counter()
    Simulator.from_config(cfg).run(progress=False)
    if device == "cuda":
        torch.cuda.synchronize()
    return time.perf_counter() - start


def speed(device: str, quick: bool) -> list[dict]:
    scale = 100 if quick else 1
    cases = [("passband", ["scene.input_power_dbm=-72", "sim.fidelity=passband"], 100 // (10 if quick else 1), 100),
             ("beat", ["scene.input_power_dbm=-72", "sim.fidelity=beat"], 100_000 // scale, 100),
             ("rician", ["scene.input_power_dbm=-72", "sim.fidelity=rician"], 100_000 // scale, 100),
             ("rician (thesis scene)", ["sim.fidelity=rician"], 100_000 // scale, 100)]
    rows = []
    for name, overrides, trials, pulses in cases:
        seconds = timed(overrides + [f"sim.trials={trials}", f"sim.pulses={pulses}"], device)
        rows.append({"level": name, "trials": trials, "pulses": pulses, "seconds": seconds,
                     "pulses_per_s": trials * pulses / seconds})
        print(f"{name:<22} {trials} x {pulses} pulses: {seconds:.3f} s, {trials * pulses / seconds:.3g} pulses/s",
              flush=True)
    return rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--device", default="cuda")
    ap.add_argument("--quick", action="store_true", help="1 % of the speed sizes (a dry run)")
    ap.add_argument("--json", default=None, help="where the results go (default: benchmarks/results/gpu.json on a "
                                                 "CUDA device, benchmarks/results/gpu_dry_run.json otherwise, which "
                                                 "git ignores: a dry run never replaces a GPU's record)")
    a = ap.parse_args(argv)
    if a.json is None:
        a.json = "benchmarks/results/" + ("gpu.json" if a.device == "cuda" else "gpu_dry_run.json")
    if a.device == "cuda" and not torch.cuda.is_available():
        raise SystemExit("no CUDA device: run it where one is, or use --device cpu for a dry run")
    name = torch.cuda.get_device_name(0) if a.device == "cuda" else "cpu"
    result = {"device": name, "machine": machine(), "date": time.strftime("%Y-%m-%d"),
              "correctness": correctness(a.device) + two_targets(a.device),
              "speed": speed(a.device, a.quick) + [scan_seconds(a.device, a.quick)]}
    Path(a.json).write_text(json.dumps(result, indent=1, default=str))
    print(f"\n| level | trials x pulses | seconds | pulses/s ({name}) |\n| --- | --- | ---: | ---: |")
    for r in result["speed"]:
        print(f"| {r['level']} | {r['trials']} x {r['pulses']} | {r['seconds']:.3f} | {r['pulses_per_s']:.3g} |")
    bad = [f"{r['level']}/{r['detector']}" for r in result["correctness"] if not r["ok"]]
    print("correctness: " + ("all levels agree" if not bad else "MISMATCH: " + ", ".join(bad)))
    if bad:
        raise SystemExit(1)


if __name__ == "__main__":
    main()
