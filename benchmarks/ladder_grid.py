"""Every level that says it is exact for a scene, against passband, on the auto grid's random scenes.

    python -m benchmarks.ladder_grid [--scenes 200] [--seed 0] [--levels budget,beat,rician,baseband]
                                     [--reference benchmarks/results/auto_grid.json]
                                     [--out docs/ladder_grid.md] [--json benchmarks/results/ladder_grid.json]

``python -m benchmarks.auto_grid`` checks the level that ``auto`` picks; this checks the others: each
scene of the same draw (:func:`benchmarks.auto_grid.draw_scene`, the same ``--seed``) runs every
level of ``--levels``, and each run's own ``simulation.validity`` says whether the level is exact
there (by construction in its domain, or a sampled chain). Where it says so, its output SNR must
agree with passband's as auto's must (:func:`benchmarks.auto_grid.agree`: ``sim.tolerance_db`` plus
twice the two runs' Monte Carlo error; linear SNR where either has no measurable signal). Where it
does not, it is a model (beat and budget for the envelope receiver, calibrated against passband),
and it must either warn (``simulation.validity.warning``: outside its calibration, or its bound
above the tolerance) or agree as well: a model that is silent must be right. A level that refuses
the scene (a configuration check) is counted as refused.

Each level runs ``max(64, 256/pulses)`` trials with seed ``10 + i`` (auto's); passband's results
come from ``--reference`` (an auto-grid JSON of the same scenes: the same overrides, trials and seed
``1000 + i``), or are computed where that has none (slow: passband is the reference chain). The
``if`` level costs what passband costs; add it to ``--levels`` to check it too.
"""

from __future__ import annotations

import argparse
import json
import math
import random
import time
from pathlib import Path

import torch

from benchmarks.auto_grid import (MIN_ENSEMBLE, TOLERANCE_DB, agree, draw_scene, fmt, reference_results,
                                  reference_trials, result)
from benchmarks.machine import machine, machine_line
from torchladar.config import ConfigError

LEVELS = ("budget", "beat", "rician", "baseband")
#: what each run keeps of its results
KEEP = ("output_snr", "output_snr_db", "output_snr_db_ci95", "trials", "pulses", "detection_probability",
        "range_rmse_m", "runtime_s", "validity")


def scene_rows(i: int, overrides: list[str], levels: tuple[str, ...], reused: dict) -> dict:
    """Scene ``i``: passband (reused or run) and each level's run, its claim and the agreement."""
    pulses = int(overrides[-1].split("=")[1])
    T = float(overrides[5].split("=")[1])
    ref_trials, ref_seed = reference_trials(pulses, T), 1000 + i
    key = (tuple(overrides), ref_trials, ref_seed)
    row = {"scene": overrides, "reference": {"trials": ref_trials, "seed": ref_seed, "reused": key in reused},
           "levels": {}}
    try:
        ref = reused.get(key) or result(overrides, "passband", ref_trials, seed=ref_seed)[0]
    except ConfigError as err:
        row["error"] = f"passband: {err}"
        return row
    row["passband"] = {k: ref.get(k) for k in KEEP if k != "validity"}
    for level in levels:
        try:
            out, seconds, _ = result(overrides, level, max(64, math.ceil(MIN_ENSEMBLE / pulses)), seed=10 + i)
        except ConfigError as err:
            row["levels"][level] = {"refused": str(err).splitlines()[0]}
            continue
        exact = bool(out["validity"].get("exact"))
        ok, error_db = agree(ref, out, TOLERANCE_DB)
        row["levels"][level] = {"exact": exact, "ok": ok, "snr_error_db": error_db, "seconds": seconds,
                                "warned": "warning" in out["validity"], **{k: out.get(k) for k in KEEP}}
    return row


def summarise(rows: list[dict], levels: tuple[str, ...]) -> dict:
    ran = [r for r in rows if "error" not in r]
    out = {"scenes": len(rows), "ran": len(ran), "passband_reused": sum(r["reference"]["reused"] for r in ran),
           "levels": {}}
    for level in levels:
        runs = [r["levels"][level] for r in ran if level in r["levels"]]
        claimed = [x for x in runs if "refused" not in x and x["exact"]]
        other = [x for x in runs if "refused" not in x and not x["exact"]]
        errors = [abs(x["snr_error_db"]) for x in claimed if x["snr_error_db"] is not None]
        out["levels"][level] = {
            "refused": sum("refused" in x for x in runs), "exact": len(claimed),
            "exact_within_tolerance": sum(x["ok"] for x in claimed), "not_exact": len(other),
            "not_exact_warned": sum(x["warned"] for x in other),
            "silent": sum(not x["warned"] for x in other),
            "silent_within_tolerance": sum(x["ok"] and not x["warned"] for x in other),
            "largest_exact_error_db": max(errors) if errors else None}
    return out


def markdown(summary: dict, rows: list[dict], a, m: dict, date: str) -> str:
    lines = ["# Every level that says it is exact, against passband, on random scenes", "",
             f"Produced by `python -m benchmarks.ladder_grid --scenes {a.scenes} --seed {a.seed} --levels "
             f"{','.join(a.levels)}{' --reference ' + a.reference if a.reference else ''}` on {machine_line(m)} "
             f"({date}). The scenes are `python -m benchmarks.auto_grid`'s (the same draw and seed; `docs/auto.md`), "
             "the rule is in the module's docstring: a level whose own `simulation.validity` says `exact` must agree "
             "with passband within `sim.tolerance_db` (0.5 dB) plus twice the two runs' Monte Carlo error.", "",
             f"* scenes: {summary['scenes']} drawn, {summary['ran']} with a passband reference "
             f"({summary['passband_reused']} of them reused from `--reference`, the rest computed in this run)", "",
             "| level | refused by a configuration check | says exact | of those, within tolerance | largest error "
             "where exact | a model here | of those, warned | not warned | of those, within tolerance |",
             "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for level, s in summary["levels"].items():
        largest = "-" if s["largest_exact_error_db"] is None else f"{s['largest_exact_error_db']:.3f} dB"
        lines.append(f"| {level} | {s['refused']} | {s['exact']} | {s['exact_within_tolerance']} | {largest} | "
                     f"{s['not_exact']} | {s['not_exact_warned']} | {s['silent']} | {s['silent_within_tolerance']} |")
    bad = [(r, lv, x) for r in rows if "error" not in r for lv, x in r["levels"].items()
           if "refused" not in x and not x["ok"] and (x["exact"] or not x["warned"])]
    lines += ["", "Scenes where a level said exact, or did not warn, and was not within tolerance:" if bad else
              "No level that said it was exact, or that did not warn, was outside tolerance.", ""]
    lines += [f"* `{' '.join(r['scene'])}`: {lv} {fmt(x['output_snr_db'])} dB, passband "
              f"{fmt(r['passband']['output_snr_db'])} dB" for r, lv, x in bad]
    return "\n".join(lines) + "\n"


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenes", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--levels", default=",".join(LEVELS))
    ap.add_argument("--reference", default="benchmarks/results/auto_grid.json",
                    help="an auto-grid JSON of the same scenes whose passband results are reused ('' for none)")
    ap.add_argument("--out", default="docs/ladder_grid.md")
    ap.add_argument("--json", default="benchmarks/results/ladder_grid.json")
    ap.add_argument("--render", action="store_true", help="rewrite --out (and the summary) from --json without running")
    a = ap.parse_args(argv)
    a.levels = tuple(x for x in a.levels.split(",") if x)
    if a.render:
        saved = json.loads(Path(a.json).read_text())
        a.scenes, a.seed, a.levels, a.reference = len(saved["scenes"]), saved["seed"], tuple(saved["levels"]), saved["reference"]
        saved["summary"] = summarise(saved["scenes"], a.levels)
        Path(a.json).write_text(json.dumps(saved, indent=1, default=str))
        Path(a.out).write_text(markdown(saved["summary"], saved["scenes"], a, saved["machine"], saved["date"]))
        return
    torch.set_num_threads(1)
    reused = reference_results(a.reference or None)
    rng = random.Random(a.seed)
    rows = []
    for i in range(a.scenes):
        row = scene_rows(i, draw_scene(rng), a.levels, reused)
        rows.append(row)
        if "error" in row:
            print(f"{i:3d} no reference: {row['error'][:120]}", flush=True)
            continue
        cells = []
        for level, x in row["levels"].items():
            if "refused" in x:
                cells.append(f"{level} refused")
            else:
                cells.append(f"{level} {fmt(x['output_snr_db'])} {'exact' if x['exact'] else 'model'}"
                             f"{'' if x['ok'] else (' BAD' if x['exact'] or not x['warned'] else ' off, warned')}")
        print(f"{i:3d} passband {fmt(row['passband']['output_snr_db'])} | " + " | ".join(cells), flush=True)
    summary = summarise(rows, a.levels)
    date = time.strftime("%Y-%m-%d")
    Path(a.json).write_text(json.dumps({"machine": machine(), "date": date, "seed": a.seed, "levels": a.levels,
                                        "reference": a.reference, "summary": summary, "scenes": rows},
                                       indent=1, default=str))
    Path(a.out).write_text(markdown(summary, rows, a, machine(), date))
    print(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
