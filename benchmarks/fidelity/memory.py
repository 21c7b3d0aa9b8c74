"""``--memory``: the passband level's peak resident memory on many pulses, each run in a subprocess."""

from __future__ import annotations

import datetime as _dt
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import torch

from torchladar.simulator import Simulator

from benchmarks.fidelity.plan import ROOT, compose, overrides
from benchmarks.fidelity.report import HEADINGS, jsonable, ms, write_sections
from benchmarks.machine import free_cores, machine, machine_line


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
        cmd = [sys.executable, "-m", "benchmarks.fidelity", "--memory-child", str(t), str(p),
               "--max-memory-gb", str(args.max_memory_gb), "--power-dbm", str(args.power_dbm),
               "--threads", str(threads)]
        r = subprocess.run(cmd, capture_output=True, text=True, check=False, cwd=ROOT,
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
