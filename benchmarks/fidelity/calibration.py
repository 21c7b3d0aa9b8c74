"""The calibration table ``auto`` reads (:mod:`torchladar.levels.auto`), and what ``auto`` picks
with it: on the default scene (timed against passband) and on the grid scenes."""

from __future__ import annotations

import datetime as _dt
import math
from pathlib import Path

import torch

from torchladar.levels.auto import EXACT, UNMEASURABLE_SIGMA_DB, choose, resolve_fidelity, scene_cnr_db
from torchladar.simulator import Simulator
from torchladar.units import dbm_to_watts

from benchmarks.fidelity.errors import against_passband, run_level
from benchmarks.fidelity.plan import DETECTORS, Plan, compose, overrides, run_sim
from benchmarks.fidelity.timing import Case, Sampler, run_rounds, summarise, tkey
from benchmarks.machine import machine

#: the levels with calibration rows (every level but passband, for the receivers it runs for). auto
#: qualifies a level by its rows only where it is not exact by construction (budget and beat for the
#: envelope receiver); for an exact level (rician, baseband, if for the envelope receiver; budget,
#: beat, baseband, if for I/Q) the rows can only refute it, with an error both significant and beyond
#: the tolerance (torchladar.levels.auto.refuting_error)
CALIBRATED_LEVELS = ("budget", "beat", "rician", "baseband", "if")


def calibration_entry(pt: dict, level: str, tim: dict, th: int) -> dict:
    """One row of the full table: ``level`` against passband at one grid point."""
    det, P = pt["detector"], pt["pulses"]
    st = pt["levels"][level]
    c = st["vs_passband"]
    t = tim.get(tkey(th, det, P, level))
    pb = tim.get(tkey(th, det, P, "passband"))
    pbs = pt["levels"]["passband"]
    # both runs must show a significant signal (the closed form's, without MC error, always does): where
    # one does not, its dB SNR is the log of a number near zero, and neither the error nor the delta
    # method's sigma means anything (it would let a passband fluctuation refute an exact level)
    significant = [s.get("signal_significance") for s in (pbs, st)]
    measurable = c["snr_error_db"] is not None and c["snr_error_sigma_db"] is not None and \
        math.isfinite(c["snr_error_sigma_db"]) and all(sig is None or sig > 2 for sig in significant)
    return {
        # the CNR as computed, not rounded: auto brackets a scene's CNR within 1e-6 dB, and rounded to 3
        # decimals the grid's own top scene (13.83516 dB) fell outside the calibrated range (13.835 dB)
        "detector": det, "fidelity": level, "cnr_db": pt["cnr_db"],
        "input_power_dbm": pt["input_power_dbm"], "pulses": P,
        "snr_error_db": c["snr_error_db"] if c["snr_error_db"] is not None else 0.0,
        "snr_error_sigma_db": c["snr_error_sigma_db"] if measurable else UNMEASURABLE_SIGMA_DB,
        "measurable": measurable,
        "passband_snr_db": pbs["output_snr_db"], "level_snr_db": st["output_snr_db"],
        "range_rmse_ratio": c["range_rmse_ratio"], "pd_diff": c["pd_diff"],
        "relative_cost": (t["median_s"] / pb["median_s"]) if t and pb else None,
        "trials": {"level": st["trials"], "passband": pbs["trials"]},
    }


def calibration_table(points: list[dict], tim: dict, command: str, th: int, commit: str | None = None) -> dict:
    """The full table (kept in the run's JSON); :func:`write_calibration` writes what ``auto`` reads of it."""
    entries = [calibration_entry(pt, level, tim, th) for pt in points for level in CALIBRATED_LEVELS
               if level in pt["levels"]]

    def bound(e):
        return abs(e["snr_error_db"]) + 2 * e["snr_error_sigma_db"]

    # auto takes the first of equally near rows: put the worst bound of a (detector, level, CNR) first
    entries.sort(key=lambda e: (DETECTORS.index(e["detector"]), e["fidelity"], e["cnr_db"], -bound(e)))
    generated_by = {"command": command, "date": _dt.datetime.now().astimezone().isoformat(timespec="seconds"),
                    "torch": torch.__version__, "machine": machine()["cpu_model"]}
    if commit:
        generated_by["commit"] = commit
    return {
        "generated_by": generated_by,
        "notes": ("snr_error_db = level minus passband output SNR [dB] on the grid scene (torchladar/conf/config.yaml "
                  "defaults, scene.input_power_dbm as given); snr_error_sigma_db = its Monte Carlo standard "
                  "uncertainty (delta method; budget: passband's alone). measurable=false: passband or the level "
                  "shows no significant signal there (S - N < 2 standard errors, or S <= N), the error is "
                  f"undefined and the sigma is set to {UNMEASURABLE_SIGMA_DB:g} dB so that auto never picks the "
                  f"level there. relative_cost = the level's median time per pulse over passband's (float32, {th} "
                  "thread(s), same receiver and pulses). torchladar.levels.auto takes the worse bound (|error| + 2 sigma) "
                  "of the two calibrated cnr_db that bracket a scene's, every row of each, and ignores pulses; for a level "
                  "exact by construction in the scene's domain (torchladar.levels.auto.EXACT: "
                  + "; ".join(f"{det}: {', '.join(lvs)}" for det, lvs in EXACT.items()) + ") the rows only veto it, where an error is both beyond 2 sigma and beyond "
                  "sim.tolerance_db (auto.refuting_error)."),
        "entries": entries,
    }


# ------------------------------------------------------------------------ the compact table


COMPACT_COLUMNS = ("detector", "fidelity", "cnr_db", "snr_error_db", "snr_error_sigma_db")
HEADER_KEYS = ("command", "date", "commit", "torch", "machine", "note")


def grid_description(entries: list[dict]) -> str:
    """What the rows were measured on, from the full table's rows."""
    def unique(key):
        return list(dict.fromkeys(e[key] for e in entries))

    powers = sorted(unique("input_power_dbm"))
    cnrs = [e["cnr_db"] for e in entries]
    per_det = {det: list(dict.fromkeys(e["fidelity"] for e in entries if e["detector"] == det))
               for det in unique("detector")}
    levels = (", ".join(unique("fidelity")) if len({tuple(v) for v in per_det.values()}) <= 1 else
              "; ".join(f"{det}: {', '.join(lvs)}" for det, lvs in per_det.items()))
    return (f"receivers {', '.join(unique('detector'))} x input powers {', '.join(f'{p:g}' for p in powers)} dBm "
            f"(photodiode CNR {min(cnrs):+.1f} to {max(cnrs):+.1f} dB) x pulses "
            f"{', '.join(str(p) for p in sorted(unique('pulses')))}, on torchladar/conf/config.yaml's default scene; levels "
            f"{levels}, each against passband")


def compact_calibration(table: dict) -> str:
    """The table ``auto`` reads (``torchladar/calibration.csv``): ``# key: value`` header lines, then
    one CSV row per entry of the full table, in its order, with the five columns ``auto`` uses
    (floats written as ``repr``, so they read back bit for bit)."""
    gen, entries = table["generated_by"], table["entries"]
    lines = ["# The calibration table of sim.fidelity=auto (torchladar/levels/auto.py reads it). Generated, do not edit."]
    lines += [f"# {key}: {gen[key]}" for key in HEADER_KEYS if gen.get(key)]
    lines += [f"# grid: {grid_description(entries)}",
              "# tolerance: a calibrated-only level qualifies for a scene of the calibration's configuration when "
              "the worse bound |snr_error_db| + 2 snr_error_sigma_db of the two calibrated cnr_db that bracket the "
              "scene's (every row of each; pulses not looked at) is <= sim.tolerance_db, never outside the calibrated "
              "range (torchladar/levels/auto.py); rows also veto an exact level",
              "# columns: snr_error_db = the level's output SNR minus passband's [dB]; snr_error_sigma_db = its Monte "
              f"Carlo standard uncertainty, {UNMEASURABLE_SIGMA_DB:g} where it cannot be measured (auto never picks "
              "the level there)",
              "# full_table: the \"calibration\" entry of the run's JSON (benchmarks/results/bench.json by default), "
              "with each row's input power, pulses, measurability, SNRs, RMSE ratio, Pd difference, relative cost "
              "and trials",
              ",".join(COMPACT_COLUMNS)]
    for e in entries:
        lines.append(",".join([e["detector"], e["fidelity"]] + [repr(float(e[k])) for k in COMPACT_COLUMNS[2:]]))
    return "\n".join(lines) + "\n"


def write_calibration(path: Path, table: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(compact_calibration(table))


# -------------------------------------------------------------------------------------- auto


def phase_auto(plan: Plan, device: str, sampler: Sampler, calibration: dict | None, points: list[dict],
               log) -> dict:
    base = ["sim.plots=false", f"sim.device={device}"]
    cfg_auto = compose(base + ["sim.fidelity=auto"])
    cfg_pb = compose(base + ["sim.fidelity=passband"])
    p_w = float(Simulator.from_config(cfg_pb).scene.input_power_w.mean())
    chosen, reason = choose(cfg_auto, p_w, calibration)
    sim_auto = Simulator.from_config(cfg_auto)
    res = {"input_power_w": p_w, "cnr_db": scene_cnr_db(cfg_auto, p_w), "trials": cfg_auto.sim.trials,
           "pulses": cfg_auto.sim.pulses, "detector": cfg_auto.receiver.detector,
           "tolerance_db": cfg_auto.sim.tolerance_db, "chosen_with_new_table": chosen, "reason": reason,
           "chosen_by_simulator": sim_auto.fidelity, "simulator_reason": sim_auto.fidelity_reason}
    cases = []
    for th in plan.threads:
        cases += [Case(f"t{th}/auto", "auto", "envelope", "auto", "float32", cfg_auto.sim.pulses, cfg_auto.sim.trials,
                       lambda: run_sim(cfg_auto)[1], threads=th),
                  Case(f"t{th}/passband", "level", "envelope", "passband", "float32", cfg_pb.sim.pulses,
                       cfg_pb.sim.trials, lambda: run_sim(cfg_pb)[1], threads=th)]
    run_rounds(cases, plan.auto_rounds, sampler, plan.max_timing_s, log, "auto")
    res["time"] = {}
    for th in plan.threads:
        sa, sp = (summarise(c.samples, sampler.busy_limit, c.trials * c.pulses) for c in cases if c.threads == th)
        res["time"][f"t{th}"] = {"threads": th, "auto": sa, "passband": sp, "speedup_median": sp["median_s"] / sa["median_s"],
                                 "speedup_min": sp["min_s"] / sa["min_s"]}
    prim = res["time"][f"t{plan.threads[0]}"]
    res["speedup_median"], res["speedup_min"] = prim["speedup_median"], prim["speedup_min"]
    oa, op = run_sim(cfg_auto)[1], run_sim(cfg_pb)[1]
    ra, rp = oa.results, op.results
    res["auto_snr_db"], res["passband_snr_db"] = ra["output_snr_db"], rp["output_snr_db"]
    res["auto_fidelity"] = ra["fidelity"]
    res["auto_run_only_s"] = ra["runtime_s"]
    res["validity"] = ra.get("validity")
    res["identical_spectrum"] = bool(torch.equal(oa.spectrum, op.spectrum))
    if res["identical_spectrum"]:
        res["error_db"], res["error_note"] = 0.0, "auto ran passband itself: the same spectra, no error"
    elif ra["output_snr_db"] is None or rp["output_snr_db"] is None:
        res["error_db"], res["error_note"] = None, "no measurable signal at this scene's ensemble"
    else:
        res["error_db"] = ra["output_snr_db"] - rp["output_snr_db"]
        res["error_note"] = "difference of two independent MC estimates"
    if not res["identical_spectrum"]:
        res["accuracy"] = auto_accuracy(plan, device, ra["fidelity"], cfg_auto, len(points), log)
    # what auto picks on the grid scenes
    res["grid_choices"] = []
    for pt in points:
        cfg = compose(overrides(pt["detector"], "auto", pt["input_power_dbm"], 8, pt["pulses"], device=device))
        p = float(dbm_to_watts(pt["input_power_dbm"]))
        lv, why = choose(cfg, p, calibration)  # the library's own rule, with this run's table
        res["grid_choices"].append({"detector": pt["detector"], "input_power_dbm": pt["input_power_dbm"],
                                    "pulses": pt["pulses"], "cnr_db": pt["cnr_db"], "choice": lv, "reason": why,
                                    # what a run does with the table the package ships now (this run's, once written)
                                    "shipped_table_choice": resolve_fidelity(cfg, p)[0]})
    log(f"  auto on the default scene (CNR {res['cnr_db']:.1f} dB): {chosen}; speed-up "
        f"{res['speedup_median']:.2f}x (median)")
    return res


def auto_accuracy(plan: Plan, device: str, level: str, cfg_auto, n_points: int, log) -> dict:
    """auto's level against passband on the default scene, on the grid's ensembles (of the nearest
    pulse count) and seeds past the grid's (seed + 100 x the number of grid points): the default
    run's 8 trials cannot resolve an error, whereas these give it with its MC sigma, also in linear
    terms where the dB error is undefined (no significant signal in one run)."""
    P = int(cfg_auto.sim.pulses)

    def trials(lv):
        d = plan.trials[lv]
        return d[min(d, key=lambda p: (abs(p - P), -p))]

    base = ["sim.plots=false", f"sim.device={device}", f"sim.pulses={P}"]
    runs = {}
    for lv in ("passband", level):
        T = trials(lv)
        cfg = compose(base + [f"sim.fidelity={lv}", f"sim.trials={T}", f"sim.seed={plan.seeds[lv] + 100 * n_points}"])
        runs[lv] = run_level(cfg, lv, T)
    (ref, sref, _), (td, st, r) = runs["passband"], runs[level]
    c = against_passband(plan, level, trials(level), trials("passband"), td, st, ref, sref)
    sig = [x.get("signal_significance") for x in (sref, st)]
    measurable = c["snr_error_db"] is not None and all(x is None or x > 2 for x in sig)
    out = {"level": level, "pulses": P, "trials": {"level": trials(level), "passband": trials("passband")},
           "seeds": {"level": st["seed"], "passband": sref["seed"]}, "level_snr_db": st["output_snr_db"],
           "passband_snr_db": sref["output_snr_db"], "signal_significance": {"level": sig[1], "passband": sig[0]},
           "measurable": measurable, "vs_passband": c, "fidelity_ran": r["fidelity"]}
    lin = c["linear_snr"]
    log(f"  auto's {level} against passband on the default scene ({out['trials']['level']} and "
        f"{out['trials']['passband']} trials x {P} pulses): "
        + (f"{c['snr_error_db']:+.2f} +- {c['snr_error_sigma_db']:.2f} dB" if measurable else "dB error not measurable")
        + f"; linear SNR {lin['level']:+.4f} vs {lin['passband']:+.4f} (difference {lin['difference']:+.4f} +- "
        f"{lin['sigma']:.4f})")
    return out
