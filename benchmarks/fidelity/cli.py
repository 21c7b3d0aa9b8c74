"""The command line of ``python -m benchmarks.fidelity`` (see :mod:`benchmarks.fidelity`)."""

from __future__ import annotations

import argparse
import csv
import datetime as _dt
import json
import os
import shlex
import sys
import time
from pathlib import Path
from typing import Any, Callable

import torch

import benchmarks.fidelity as _package
from benchmarks.fidelity.calibration import calibration_table, phase_auto, write_calibration
from benchmarks.fidelity.errors import phase_accuracy, phase_precision, phase_sigma_check
from benchmarks.fidelity.figures import fig_pareto, fig_scaling
from benchmarks.fidelity.memory import memory_child, memory_main
from benchmarks.fidelity.plan import DETECTORS, ROOT, Plan, default_plan, levels_for, quick_plan, snapshot_conf
from benchmarks.fidelity.report import (HEADINGS, csv_rows, jsonable, md_floors, md_ladder, md_scaling, md_targets, ms,
                                        write_sections)
from benchmarks.fidelity.scaling import phase_scaling
from benchmarks.fidelity.targets import targets
from benchmarks.fidelity.timing import (Sampler, build_timing_cases, derive_ratios, load_baseline, run_rounds,
                                        timing_summary, tkey)
from benchmarks.machine import code_state, free_cores, loadavg, machine

COMMAND = "python -m benchmarks.fidelity"
DEFAULT_CALIBRATION = ROOT / "torchladar" / "calibration.csv"


def log(msg):
    print(msg, flush=True)


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog=COMMAND, description=_package.__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="a ~1 minute smoke run on a small grid")
    ap.add_argument("--out", type=Path, default=None, help="Markdown file whose sections are (re)written "
                    "(default docs/benchmarks.md; with --quick: none)")
    ap.add_argument("--calibration", type=Path, default=None, help="calibration table to write (default "
                    "torchladar/calibration.csv; with --quick: none)")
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
    return ap.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    raw = list(argv if argv is not None else sys.argv[1:])
    command = COMMAND + "".join(f" {shlex.quote(a)}" for a in raw)
    if args.memory_child:
        memory_child(*args.memory_child, args.max_memory_gb, args.power_dbm, int(args.threads) if args.threads else None)
        return 0
    if args.memory:
        return memory_main(args, command, log)
    if args.render:
        return render(args, command)
    return measure(args, command)


def write_docs(res: dict, plan: Plan, out: Path) -> Path:
    """The figures (``figures/`` next to ``out``) and the ladder, scaling, floors and targets sections of ``out``."""
    figs = out.parent / "figures"
    fig_pareto(res, plan, figs / "pareto.png")
    fig_scaling(res, figs / "scaling.png")
    write_sections(out, {HEADINGS["ladder"]: md_ladder(res, plan), HEADINGS["scaling"]: md_scaling(res, plan),
                         HEADINGS["floors"]: md_floors(res, plan), HEADINGS["targets"]: md_targets(res)})
    return figs


def render(args: argparse.Namespace, command: str) -> int:
    """``--render bench.json``: the sections and figures again from saved numbers, the targets recomputed."""
    res = json.loads(args.render.read_text())
    plan = Plan(**{k: ({int(p) if p.lstrip("-").isdigit() else p: v for p, v in val.items()}
                       if isinstance(val, dict) else val) for k, val in res["plan"].items()})
    for k in ("trials", "timing_trials"):
        setattr(plan, k, {lv: {int(p): t for p, t in d.items()} for lv, d in getattr(plan, k).items()})
    res["targets"] = targets(res, plan)  # recomputed: the verdicts follow this code
    res["rendered_with"] = command
    args.render.write_text(json.dumps(jsonable(res), indent=1, allow_nan=False))
    out = args.out or ROOT / "docs" / "benchmarks.md"
    figs = write_docs(res, plan, out)
    log(f"rendered {out} and {figs} from {args.render}")
    return 0


class Phases:
    """Runs named phases (logged with the time since the start, their durations kept) and saves
    partial results after each group of them, in case a later phase fails."""

    def __init__(self, json_path: Path):
        self.json_path, self.start, self.times = json_path, time.perf_counter(), {}
        self.res: dict[str, Any] = {}

    def __call__(self, name: str, fn: Callable[[], Any]) -> Any:
        log(f"[{time.perf_counter() - self.start:6.0f} s] {name}")
        t0 = time.perf_counter()
        out = fn()
        self.times[name] = time.perf_counter() - t0
        return out

    def checkpoint(self) -> None:
        self.json_path.parent.mkdir(parents=True, exist_ok=True)
        self.json_path.with_suffix(".partial.json").write_text(json.dumps(jsonable(self.res), indent=1, allow_nan=False))


def measure(args: argparse.Namespace, command: str) -> int:
    """A full (or ``--quick``) run: every phase, then the JSON, the CSV, the calibration and the docs."""
    if not args.quick:
        args.out = args.out or ROOT / "docs" / "benchmarks.md"
        args.calibration = args.calibration or DEFAULT_CALIBRATION
    args.json = args.json or ROOT / "benchmarks" / "results" / ("bench_quick.json" if args.quick else "bench.json")
    plan = quick_plan() if args.quick else default_plan()
    snapshot_conf()
    res_code = code_state()
    device = torch.device(args.device)
    run = Phases(args.json)
    res = run.res = {"command": command, "machine": machine(), "loadavg_start": loadavg(),
                     "plan": plan.__dict__, "date": _dt.datetime.now().astimezone().isoformat(timespec="seconds")}
    res["code"] = res_code
    log(json.dumps(res["machine"]))
    baseline = None if args.no_baseline else load_baseline()
    sampler = Sampler(args.busy_limit, plan.max_wait_total_s, device)
    default_threads = torch.get_num_threads()
    plan.threads = [int(t) for t in args.threads.split(",")] if args.threads else \
        ([1] if args.quick else sorted({1, default_threads}))
    load, acc_threads = free_cores()
    res["other_load_start"], res["accuracy_threads"] = load, acc_threads
    log(f"other processes use {load:.2f} cores; accuracy phases with {acc_threads} thread(s), timing with "
        f"{plan.threads}")
    torch.set_num_threads(acc_threads)
    res["grid"] = run("grid: errors against passband", lambda: phase_accuracy(plan, args.device, log))
    res["precision"] = run("float32 against float64", lambda: phase_precision(plan, args.device, log))
    res["sigma_check"] = run("MC uncertainty check", lambda: phase_sigma_check(plan, args.device, log))
    torch.set_num_threads(default_threads)
    run.checkpoint()
    res["timing"] = run("timing: levels, floors, baseline", lambda: timing(plan, args, baseline, sampler, res))
    log_timing(res, plan)
    run.checkpoint()
    res["scaling"] = run("scaling", lambda: phase_scaling(plan, args.device, sampler, log))
    run.checkpoint()
    table = calibration_table(res["grid"], res["timing"], command, plan.threads[0], commit_line(res_code))
    if args.calibration:
        write_calibration(args.calibration, table)
        res["calibration_path"] = os.path.relpath(args.calibration, ROOT)
        log(f"wrote {args.calibration}")
    res["calibration"] = table
    res["auto"] = run("auto on the default scene",
                      lambda: phase_auto(plan, args.device, sampler, table, res["grid"], log))
    finish(args, res, plan, run, sampler)
    return 0


def commit_line(code: dict) -> str | None:
    """The commit the run imported, for the calibration's header (``None`` outside a git checkout)."""
    commit = code.get("commit")
    if commit and any(code.get("modified") or []):
        commit += " (with uncommitted changes to torchladar/ or conf/, listed under \"code\" in the run's JSON)"
    return commit


def timing(plan: Plan, args: argparse.Namespace, baseline, sampler: Sampler, res: dict) -> dict:
    cases = build_timing_cases(plan, args.device, baseline)
    res["timing_rounds"] = run_rounds(cases, plan.rounds, sampler, plan.max_timing_s, log, "timing")
    tim = timing_summary(cases, args.busy_limit)
    derive_ratios(tim)
    return tim


def log_timing(res: dict, plan: Plan) -> None:
    for th in plan.threads:
        for det in DETECTORS:
            for P in plan.pulses:
                if tkey(th, det, P, "passband") in res["timing"]:
                    log(f"  {th} thr. {det} x {P}: " + ", ".join(
                        f"{lv} {ms(res['timing'][tkey(th, det, P, lv)]['median_s'])}" for lv in levels_for(det)
                        if tkey(th, det, P, lv) in res["timing"]))
    if "baseline" in res["timing"]:
        log(f"  baseline {ms(res['timing']['baseline']['median_s'])} per pulse")


def finish(args: argparse.Namespace, res: dict, plan: Plan, run: Phases, sampler: Sampler) -> None:
    """The targets, then ``--json`` (everything), its ``.csv`` and, with ``--out``, the docs and figures."""
    res["targets"] = targets(res, plan)
    res["phase_s"] = run.times
    res["waited_for_quiet_s"] = sampler.waited
    res["runtime_s"] = time.perf_counter() - run.start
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
        figs = write_docs(res, plan, args.out)
        log(f"wrote {args.out} and {figs}/pareto.png, scaling.png")
    log(f"done in {res['runtime_s']:.0f} s")
