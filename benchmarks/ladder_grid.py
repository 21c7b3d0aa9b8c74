"""Every level that says it is exact for a scene, against passband, on the auto grid's random scenes.

    python -m benchmarks.ladder_grid [--scenes 200] [--seed 0] [--levels budget,beat,rician,baseband]
                                     [--reference benchmarks/results/auto_grid.json]
                                     [--out docs/ladder_grid.md] [--json benchmarks/results/ladder_grid.json]
    python -m benchmarks.ladder_grid --variants [--scenes 60] [--seed 0]
                                     (--out docs/ladder_variants.md, --json benchmarks/results/ladder_variants.json)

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

``--variants``: the options the auto grid leaves at their defaults, each scene one or two of them
(:data:`VARIANTS`: a range window, the LO's RIN, a balanced pair, the up/down pair, a nonlinear
chirp, an ADC, an incoherent multimode receiver, FMCW, laser phase noise, a fading target,
Doppler) on a scene of the same draw with a 4 us pulse and at most 20 pulses (passband is computed
for each, so it is kept short). Which levels model which option, and how, is the README's
"Variants" list; a level that refuses an option is counted as refused.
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
#: ``--variants``: each a name and the overrides it draws (``rng``: :class:`random.Random`)
VARIANTS = (
    ("range window", lambda rng: [f"receiver.window={rng.choice(['hann', 'hamming', 'blackman_harris', 'taylor'])}"]),
    ("LO RIN", lambda rng: [f"system.lo_rin_db_hz={rng.uniform(-165, -145):.1f}"]),
    ("balanced pair", lambda rng: ["receiver.balanced=true", f"receiver.cmrr_db={rng.uniform(15, 40):.1f}",
                                   f"system.lo_rin_db_hz={rng.uniform(-160, -145):.1f}"]),
    ("up/down pair", lambda rng: ["system.chirp_direction=up_down", f"sim.pulses={rng.choice([2, 4, 8, 16])}"]),
    ("nonlinear chirp", lambda rng: [f"system.chirp_nonlinearity_model={rng.choice(['polynomial', 'sinusoidal'])}",
                                     f"system.chirp_nonlinearity_hz={10 ** rng.uniform(4, 6):.3g}",
                                     f"system.reference_correction={rng.choice(['true', 'false'])}"]),
    ("ADC", lambda rng: [f"receiver.adc_bits={rng.randint(4, 12)}"]),
    ("incoherent modes", lambda rng: [f"system.receiver_modes={rng.choice([2, 4, 8])}", "system.mode_combining=incoherent",
                                      "receiver.estimator=parabolic"]),
    ("FMCW", lambda rng: ["system.waveform=fmcw", "system.pri_s=4e-06"]),
    ("laser phase noise", lambda rng: [f"impairments.laser_linewidth_hz={10 ** rng.uniform(3, 5):.3g}"]),
    ("fading target", lambda rng: [f"impairments.target={rng.choice(['glint', 'speckle', 'mixture'])}"]),
    # 1.5 MHz per m/s at 1319 nm: within +-20 m/s the envelope receiver's shifted IF stays inside its bands;
    # the I/Q receiver's beat can leave the range window, which passband refuses (a scene without a reference)
    ("Doppler", lambda rng: [f"impairments.target_velocity_m_s={rng.uniform(-20, 20):.2f}"]),
)
#: what each run keeps of its results
KEEP = ("output_snr", "output_snr_db", "output_snr_db_ci95", "trials", "pulses", "detection_probability",
        "range_rmse_m", "runtime_s", "validity")


def draw_variant_scene(rng: random.Random) -> tuple[list[str], list[str]]:
    """A scene of the auto grid's draw with a 4 us pulse and at most 20 pulses, and one or two
    :data:`VARIANTS` (their names, the overrides; a variant's key replaces the scene's own)."""
    while True:
        base = draw_scene(rng)
        if "system.pulse_length_s=4e-06" in base and int(base[-1].split("=")[1]) <= 20:
            break
    chosen = rng.sample(VARIANTS, rng.choice([1, 2]))
    extra = [o for _, draw in chosen for o in draw(rng)]
    keys = {o.split("=")[0] for o in extra}
    return [name for name, _ in chosen], [o for o in base if o.split("=")[0] not in keys] + extra


def scene_rows(i: int, overrides: list[str], levels: tuple[str, ...], reused: dict) -> dict:
    """Scene ``i``: passband (reused or run) and each level's run, its claim and the agreement."""
    values = dict(o.split("=", 1) for o in overrides)
    pulses, T = int(values["sim.pulses"]), float(values["system.pulse_length_s"])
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


def _span(values: list[float]) -> list[float] | None:
    """``[smallest, largest]`` of ``values`` (None: none)."""
    return [min(values), max(values)] if values else None


def summarise(rows: list[dict], levels: tuple[str, ...]) -> dict:
    ran = [r for r in rows if "error" not in r]
    out = {"scenes": len(rows), "ran": len(ran), "passband_reused": sum(r["reference"]["reused"] for r in ran),
           "levels": {}}
    for level in levels:
        pairs = [(r, r["levels"][level]) for r in ran if level in r["levels"]]  # (scene row, the level's run)
        runs = [x for _, x in pairs]
        claimed = [x for x in runs if "refused" not in x and x["exact"]]
        other = [x for x in runs if "refused" not in x and not x["exact"]]
        worst = max(((r, x) for r, x in pairs if "refused" not in x and x["exact"] and x["snr_error_db"] is not None),
                    key=lambda rx: abs(rx[1]["snr_error_db"]), default=None)
        out["levels"][level] = {
            "refused": sum("refused" in x for x in runs), "exact": len(claimed),
            "exact_within_tolerance": sum(x["ok"] for x in claimed), "not_exact": len(other),
            "not_exact_warned": sum(x["warned"] for x in other),
            "warned_outside_tolerance": sum(x["warned"] and not x["ok"] for x in other),
            "warned_outside_errors_db": _span([abs(x["snr_error_db"]) for x in other if x["warned"] and not x["ok"]
                                               and x["snr_error_db"] is not None]),
            "silent": sum(not x["warned"] for x in other),
            "silent_within_tolerance": sum(x["ok"] and not x["warned"] for x in other),
            "largest_exact_error_db": None if worst is None else abs(worst[1]["snr_error_db"]),
            "largest_exact_error_where": None if worst is None else {
                "passband_db": worst[0]["passband"]["output_snr_db"], "passband_ci95": worst[0]["passband"]["output_snr_db_ci95"],
                "level_db": worst[1]["output_snr_db"], "level_ci95": worst[1]["output_snr_db_ci95"]}}
    return out


def _with_ci(db: float | None, ci: list) -> str:
    """``x.x dB [lo, hi]`` (``n/m`` for an unmeasurable value or bound)."""
    f = lambda v: "n/m" if v is None else f"{v:.1f}"  # noqa: E731
    return f"{f(db)} dB [{f(ci[0])}, {f(ci[1])}]"


def by_variant(rows: list[dict], levels: tuple[str, ...]) -> list[str]:
    """``--variants``: per variant, each level's runs as ``exact (within tolerance) / a model, warned /
    refused``."""
    names = sorted({v for r in rows for v in r.get("variants", [])})
    out = ["", "Per variant (a scene with two counts in both rows), each level's runs: says exact (of those within "
           "tolerance) / a model here (of those warned) / refused:", "",
           "| variant | scenes | " + " | ".join(levels) + " |", "| --- | ---: | " + " | ".join("---" for _ in levels) + " |"]
    for name in names:
        group = [r for r in rows if "error" not in r and name in r.get("variants", [])]
        cells = []
        for level in levels:
            runs = [r["levels"][level] for r in group if level in r["levels"]]
            exact = [x for x in runs if "refused" not in x and x["exact"]]
            model = [x for x in runs if "refused" not in x and not x["exact"]]
            cells.append(f"{len(exact)} ({sum(x['ok'] for x in exact)}) / {len(model)} "
                         f"({sum(x['warned'] for x in model)}) / {sum('refused' in x for x in runs)}")
        out.append(f"| {name} | {len(group)} | " + " | ".join(cells) + " |")
    return out


def markdown(summary: dict, rows: list[dict], a, m: dict, date: str) -> str:
    variants = getattr(a, "variants", False)
    command = (f"python -m benchmarks.ladder_grid{' --variants' if variants else ''} --scenes {a.scenes} --seed {a.seed} "
               f"--levels {','.join(a.levels)}{' --reference ' + a.reference if a.reference else ''}")
    scenes = ("The scenes are `python -m benchmarks.auto_grid`'s draw with a 4 us pulse and at most 20 pulses, each with one "
              "or two of the options that grid leaves at their defaults (the module's `VARIANTS`), passband computed for "
              "each" if variants else "The scenes are `python -m benchmarks.auto_grid`'s (the same draw and seed; `docs/auto.md`)")
    lines = ["# Every level that says it is exact, against passband, on random scenes"
             + (": the variants" if variants else ""), "",
             f"Produced by `{command}` on {machine_line(m)} ({date}). {scenes}; "
             "the rule is in the module's docstring: a level whose own `simulation.validity` says `exact` must agree "
             "with passband within `sim.tolerance_db` (0.5 dB) plus twice the two runs' Monte Carlo error, and so must "
             "a model that does not warn. The largest error where a level says exact is shown with both runs' output "
             "SNR and 95 % interval there: a large one is a weak scene, whose intervals are wide.", "",
             f"* scenes: {summary['scenes']} drawn, {summary['ran']} with a passband reference "
             f"({summary['passband_reused']} of them reused from `--reference`, the rest computed in this run)", "",
             "| level | refused by a configuration check | says exact | of those, within tolerance | largest error "
             "where exact | a model here | of those, warned | warned and outside tolerance | not warned | "
             "of those, within tolerance |",
             "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for level, s in summary["levels"].items():
        where = s.get("largest_exact_error_where")
        largest = "-" if s["largest_exact_error_db"] is None else f"{s['largest_exact_error_db']:.3f} dB" + (
            "" if where is None else f" (passband {_with_ci(where['passband_db'], where['passband_ci95'])}, "
            f"{level} {_with_ci(where['level_db'], where['level_ci95'])})")
        lines.append(f"| {level} | {s['refused']} | {s['exact']} | {s['exact_within_tolerance']} | {largest} | "
                     f"{s['not_exact']} | {s['not_exact_warned']} | {s.get('warned_outside_tolerance', '-')}"
                     + (f" ({s['warned_outside_errors_db'][0]:.2f} to {s['warned_outside_errors_db'][1]:.2f} dB off)"
                        if s.get("warned_outside_errors_db") else "") + " | "
                     f"{s['silent']} | {s['silent_within_tolerance']} |")
    if variants:
        lines += by_variant(rows, a.levels)
    bad = [(r, lv, x) for r in rows if "error" not in r for lv, x in r["levels"].items()
           if "refused" not in x and not x["ok"] and (x["exact"] or not x["warned"])]
    lines += ["", "Scenes where a level said exact, or did not warn, and was not within tolerance:" if bad else
              "No level that said it was exact, or that did not warn, was outside tolerance.", ""]
    lines += [f"* `{' '.join(r['scene'])}`: {lv} {fmt(x['output_snr_db'])} dB, passband "
              f"{fmt(r['passband']['output_snr_db'])} dB" for r, lv, x in bad]
    errors = [r for r in rows if "error" in r]
    if errors:
        lines += ["", "Scenes passband refused (no reference):", ""] + [f"* `{' '.join(r['scene'])}`: {r['error']}"
                                                                       for r in errors]
    return "\n".join(lines) + "\n"


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenes", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--levels", default=",".join(LEVELS))
    ap.add_argument("--reference", default="benchmarks/results/auto_grid.json",
                    help="an auto-grid JSON of the same scenes whose passband results are reused ('' for none)")
    ap.add_argument("--variants", action="store_true", help="the options the auto grid leaves at their defaults")
    ap.add_argument("--out")
    ap.add_argument("--json")
    ap.add_argument("--render", action="store_true", help="rewrite --out (and the summary) from --json without running")
    a = ap.parse_args(argv)
    a.levels = tuple(x for x in a.levels.split(",") if x)
    name = "ladder_variants" if a.variants else "ladder_grid"
    a.out, a.json = a.out or f"docs/{name}.md", a.json or f"benchmarks/results/{name}.json"
    if a.variants:
        a.reference = None  # the auto grid has none of these scenes
    if a.render:
        saved = json.loads(Path(a.json).read_text())
        a.scenes, a.seed, a.levels, a.reference = len(saved["scenes"]), saved["seed"], tuple(saved["levels"]), saved["reference"]
        a.variants = saved.get("variants", False)
        saved["summary"] = summarise(saved["scenes"], a.levels)
        Path(a.json).write_text(json.dumps(saved, indent=1, default=str))
        Path(a.out).write_text(markdown(saved["summary"], saved["scenes"], a, saved["machine"], saved["date"]))
        return
    torch.set_num_threads(1)
    reused = reference_results(a.reference or None)
    rng = random.Random(a.seed)
    rows = []
    for i in range(a.scenes):
        variants, overrides = draw_variant_scene(rng) if a.variants else ([], draw_scene(rng))
        row = scene_rows(i, overrides, a.levels, reused)
        row["variants"] = variants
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
        print(f"{i:3d} {' + '.join(variants) + ': ' if variants else ''}passband {fmt(row['passband']['output_snr_db'])} | "
              + " | ".join(cells), flush=True)
    summary = summarise(rows, a.levels)
    date = time.strftime("%Y-%m-%d")
    Path(a.json).write_text(json.dumps({"machine": machine(), "date": date, "seed": a.seed, "levels": a.levels,
                                        "variants": a.variants,
                                        "reference": a.reference, "summary": summary, "scenes": rows},
                                       indent=1, default=str))
    Path(a.out).write_text(markdown(summary, rows, a, machine(), date))
    print(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
