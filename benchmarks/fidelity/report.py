"""The Markdown sections of ``docs/benchmarks.md``, the long-format CSV and the JSON of a run."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from benchmarks.fidelity.errors import fmt_err
from benchmarks.fidelity.plan import DETECTORS, LEVELS, ONLY_FOR, Plan, levels_for
from benchmarks.fidelity.timing import tkey
from benchmarks.machine import machine_line


HEADINGS = {
    "ladder": "## Fidelity ladder: run time against error",
    "scaling": "## Scaling",
    "floors": "## Floors",
    "targets": "## Targets",
    "memory": "## Memory",
}


def g(x, f="{:.2f}", none="-"):
    return none if x is None else f.format(x)


def ms(x):
    if x is None:
        return "-"
    if abs(x) >= 1e-3:
        return f"{x * 1e3:.2f} ms"
    return f"{x * 1e6:.1f} us"


def rendered(res: dict) -> str:
    return f" (text re-rendered from its saved numbers with `{res['rendered_with']}`)" if res.get("rendered_with") else ""


def md_ladder(res: dict, plan: Plan) -> str:
    return "\n".join(ladder_intro(res, plan) + ladder_runtime(res, plan) + ladder_errors(res, plan)
                     + ladder_precision(res, plan))


def ladder_intro(res: dict, plan: Plan) -> list[str]:
    """The heading, where and how the run was made, and the run-time table's legend."""
    m = res["machine"]
    L = [HEADINGS["ladder"], "",
         f"Produced by `{res['command']}`{rendered(res)} ({res['runtime_s'] / 60:.1f} min; load average at start "
         f"{' '.join(res['loadavg_start'])}, at end {' '.join(res['loadavg_end'])}). Machine: {machine_line(m)}. "
         "Timings are ratios measured in one run; absolute times hold for this machine only.", "",
         "Scenes: `torchladar/conf/config.yaml` defaults (600 km, gate 100 m short) with `scene.input_power_dbm` as listed; "
         "the photodiode CNR is `torchladar.levels.auto.scene_cnr_db`. Errors are the level minus `passband` on "
         "the same scene, +- one MC standard uncertainty (see the module docstring of `benchmarks/fidelity/__init__.py`): "
         "`if` shares passband's noise draws (paired), `baseband`, `rician` and `beat` use other seeds (independent; "
         "every grid point has its own seeds), "
         "`budget` has no MC uncertainty of its own. *(MC)*: |error| < 2 sigma, i.e. within Monte Carlo "
         "uncertainty. 'n/a': no measurable signal (S <= N) in one of the two runs. "
         + only_for_note(res) + "", "",
         "### Run time per pulse", "",
         f"Scene {plan.timing_power_dbm:g} dBm; median (min) over {res['timing_rounds']} interleaved rounds of "
         "the whole run (building the simulator included) / (trials x pulses), with torch at "
         + " and ".join(str(t) for t in plan.threads) + " intra-op thread(s) (`torch.set_num_threads`; "
         f"other processes used {res['other_load_start']:.1f} cores at the start: on a shared 2-core machine a "
         "second torch thread waits for a busy core at every parallel region, so the 1-thread numbers are the "
         f"robust ones, and the baseline's thread count). *vs passband*: passband's time over the level's "
         f"(same receiver, pulses, dtype, {plan.threads[0]} thread). *vs NumPy*: the NumPy/SciPy float64 baseline "
         "(`benchmarks/numpy_baseline.py`, envelope chain only, "
         f"{plan.baseline_ensemble[0]} x {plan.baseline_ensemble[1]} trials x pulses, one pulse at a time) over the "
         "level's time per pulse. *Throughput*: samples per second at the level's own rate (a sample: one time "
         "sample of one pulse of one trial of the signal the level simulates: passband/if 400 000 real samples "
         "at 10 GS/s per 40 us pulse, baseband 50 000 complex at 1.25 GS/s, beat and rician 858 at 21.45 MS/s; all "
         "pulses counted, also where beat and rician fold them into one draw) and passband-equivalent (400 000 per "
         "pulse).", ""]
    return L


def only_for_note(res: dict) -> str:
    """The sentence on the levels that run for one receiver only (``rician``: envelope), where the run has them."""
    shown = {lv for pt in res["grid"] for lv in pt["levels"]}
    return " ".join(f"`{lv}` runs for the {det} receiver only (it refuses the other with a ConfigError; beat is "
                    "exact for the I/Q receiver), so the tables, the figure and the calibration have no rows for it "
                    "there." for lv, det in ONLY_FOR.items() if lv in shown)


def ladder_runtime(res: dict, plan: Plan) -> list[str]:
    """Run time per pulse per level, thread count and dtype, against passband and the NumPy baseline."""
    tim = res["timing"]
    L = []
    base = tim.get("baseline")
    if base:
        L += [f"NumPy/SciPy float64 baseline: {ms(base['median_s'])} per pulse (median; min {ms(base['min_s'])}).", ""]
    th0 = plan.threads[0]
    ths = plan.threads
    head = "| receiver | pulses | level | trials | " + " | ".join(
        f"float32, {t} thr. (min)" for t in ths) + f" | float64, {th0} thr. | vs passband | " + " | ".join(
        f"vs NumPy, {t} thr." for t in ths) + " | throughput [S/s] | passband-equiv. [S/s] |"
    L += [head, "| --- | ---: | --- | ---: | " + " | ".join("---:" for _ in ths) + " | ---: | ---: | "
          + " | ".join("---:" for _ in ths) + " | ---: | ---: |"]
    for det in DETECTORS:
        for P in plan.pulses:
            for level in LEVELS:
                s = tim.get(tkey(th0, det, P, level))
                if not s:
                    continue
                s64 = tim.get(tkey(th0, det, P, level, "float64"))
                cells = []
                for t in ths:
                    x = tim.get(tkey(t, det, P, level))
                    cells.append(f"{ms(x['median_s'])}{'' if x['uncontended_only'] else '+'} ({ms(x['min_s'])})" if x else "-")
                vsb = [g(tim.get(tkey(t, det, P, level), {}).get("vs_baseline_median"), "{:.0f}x") for t in ths]
                L.append(f"| {det} | {P} | {level} | {s['trials']} | " + " | ".join(cells)
                         + f" | {ms(s64['median_s']) if s64 else '-'} | {s['vs_passband_median']:.1f}x | "
                         + " | ".join(vsb)
                         + f" | {g(s.get('throughput_samples_s'), '{:.2e}')} | {s['passband_equiv_samples_s']:.2e} |")
    L += ["", "(+: fewer than 3 uncontended samples; all samples used.) The beat level draws N pulses of noise "
          "as one draw of 1/N the variance (no per-pulse taps), so its time per pulse falls with N (rician too, after "
          "its once-per-scene exact mean and noise profile); the budget "
          "level computes its closed form once per distinct scene (a fixed scene: once), so its time per pulse falls with trials x pulses.", ""]
    return L


def ladder_errors(res: dict, plan: Plan) -> list[str]:
    """Each level's output-SNR, range-RMSE and Pd error against passband at every grid point."""
    L = ["### Error against passband", "",
         "| receiver | input | CNR | regime | pulses | passband SNR | level | level SNR | SNR error [dB] "
         "| RMSE ratio | Pd difference |",
         "| --- | ---: | ---: | --- | ---: | ---: | --- | ---: | ---: | ---: | ---: |"]
    for pt in res["grid"]:
        pb = pt["levels"]["passband"]
        pbtxt = "no signal" if pb["output_snr_db"] is None else f"{pb['output_snr_db']:.2f} +- {pb['output_snr_db_sigma']:.2f}"
        for level in levels_for(pt["detector"])[1:]:
            if level not in pt["levels"]:  # a run without the level
                continue
            st, c = pt["levels"][level], pt["levels"][level]["vs_passband"]
            mc = lambda w: " *(MC)*" if w else ""  # noqa: E731
            err = "n/a" if c["snr_error_db"] is None else f"{fmt_err(c)}{mc(c['snr_within_mc'])}"
            rr = "-" if c["range_rmse_ratio"] is None else f"{c['range_rmse_ratio']:.3g} +- {c['range_rmse_ratio_sigma']:.2g}{mc(c['rmse_within_mc'])}"
            pd = f"{c['pd_diff']:+.3f} +- {c['pd_diff_sigma']:.3f}{mc(c['pd_within_mc'])}"
            L.append(f"| {pt['detector']} | {pt['input_power_dbm']:g} dBm | {pt['cnr_db']:+.1f} dB | {pt['regime']} "
                     f"| {pt['pulses']} | {pbtxt} | {level} | {g(st['output_snr_db'])} | {err} | {rr} | {pd} |")
    tr = plan.trials
    L += ["", "Trials per run (1 / 10 pulses): " + ", ".join(
        f"{lv} {tr[lv][plan.pulses[0]]}" + (f"/{tr[lv][plan.pulses[-1]]}" if len(plan.pulses) > 1 else "")
        + (f" ({ONLY_FOR[lv]} only)" if lv in ONLY_FOR else "") for lv in LEVELS if lv in tr) + "; range RMSE and Pd at the thresholds of `receiver.detection_pfa`. Passband's range "
        "RMSE below threshold is dominated by outliers anywhere in the window.", ""]
    return L


def ladder_precision(res: dict, plan: Plan) -> list[str]:
    """The MC-uncertainty check, float32 against float64, the figure and where the raw numbers are."""
    L = []
    sc = res.get("sigma_check") or []
    if sc:
        L += ["MC uncertainty check (the delta-method sigma of one run against the standard deviation of the SNR "
              f"over independent seeds; {plan.timing_power_dbm:g} dBm, 1 pulse):", "",
              "| receiver | level | trials | seeds | scatter over seeds [dB] | delta-method sigma [dB] |",
              "| --- | --- | ---: | ---: | ---: | ---: |"]
        for r in sc:
            L.append(f"| {r['detector']} | {r['level']} | {r['trials']} | {r['seeds']} | {g(r['seed_scatter_db'], '{:.3f}')} "
                     f"| {g(r['mean_delta_sigma_db'], '{:.3f}')} |")
        L.append("")
        for r in sc:
            if r.get("mean_pilot_noise_error_db") is not None:
                pe, d = r["mean_pilot_noise_error_db"], r["mean_delta_sigma_db"]
                L += [f"The {r['level']} level's scatter over seeds also holds its pilot's Monte Carlo error of the "
                      f"noise level (`simulation.validity.pilot_noise_error_db`, {pe:.3f} dB on average here), common "
                      "to all trials of a run, which the delta method over the run's trials does not see: together "
                      f"sqrt({d:.3f}^2 + {pe:.3f}^2) = {(d * d + pe * pe) ** 0.5:.3f} dB. The errors against passband "
                      "above carry the delta-method sigma only.", ""]
    L += ["### float32 against float64", "",
          f"Same seed, so the same float32 normals in both; {plan.precision_trials} trials x 1 pulse. "
          "max |Y32 - Y64| over max |Y64| across the range window of all trials, the same at the true bin, and the "
          "output-SNR difference.", "",
          "| receiver | level | input | max rel. | at k_t | SNR f32 - f64 [dB] |", "| --- | --- | ---: | ---: | ---: | ---: |"]
    for r in res["precision"]:
        L.append(f"| {r['detector']} | {r['level']} | {r['input_power_dbm']:g} dBm | {r['max_rel']:.1e} | {r['peak_rel']:.1e} "
                 f"| {g(r['snr_diff_db'], '{:+.1e}')} |")
    L += ["", "![run time against error](figures/pareto.png)", "",
          "`docs/figures/pareto.png`: time per pulse (float32, median) against |SNR error| per level; error bars "
          "one sigma; the dashed lines mark passband's time.", "",
          f"Raw numbers: `{res['json_path']}`, `{res['csv_path']}`; the calibration table: "
          f"`{res.get('calibration_path') or '(not written)'}`.", ""]
    return L


def md_scaling(res: dict, plan: Plan) -> str:
    sc = res["scaling"]
    L = [HEADINGS["scaling"], "",
         f"Produced by `{res['command']}`{rendered(res)} (machine as above; envelope receiver, float32, {plan.timing_power_dbm:g} "
         f"dBm, {plan.scaling_repeats} interleaved repeats, min and median). Trials curve: pulses = 1; pulses "
         "curve: trials = 1; pulse-length curve: `system.pulse_length_s` "
         + ", ".join(f"{v:g}" for v in plan.scaling_lengths_us)
         + " us with `system.pri_s` = max(100 us, 2T) and `scene.gate_m` = `scene.range_m` - 100 m x T/40 us (the "
         "beat stays at 4.33 MHz), trials " + ", ".join(f"{k} {v}" for k, v in plan.scaling_length_trials.items())
         + ".", "",
         "![scaling](figures/scaling.png)", "",
         "Linearity from 16 trials x pulses up (an affine fit t = a + b*TP over those points):", "",
         "| curve | points | per pulse b | intercept a | max rel. residual (min / median) | log-log slope | linear |",
         "| --- | ---: | ---: | ---: | ---: | ---: | --- |"]
    for k, v in sc["linearity"].items():
        if k.startswith("length") or "min_s" not in v:
            continue
        L.append(f"| {k} | {v['points']} | {ms(v['min_s']['per_pulse_s'])} | {ms(v['min_s']['intercept_s'])} "
                 f"| {v['min_s']['max_rel_residual'] * 100:.0f} % / {v['median_s']['max_rel_residual'] * 100:.0f} % "
                 f"| {v['min_s']['loglog_slope']:.2f} | {'yes' if v['linear'] else 'no'} |")
    L += ["", "Time per pulse against samples per pulse (min):", "",
          "| level | " + " | ".join(f"{v:g} us" for v in plan.scaling_lengths_us) + " | log-log slope |",
          "| --- | " + " | ".join("---:" for _ in plan.scaling_lengths_us) + " | ---: |"]
    for level in sc["levels"]:
        pts = sc["curves"][f"length/{level}"]
        cells = [f"{ms(p['per_pulse_min_s'])} ({p['x']} S)" for p in pts]
        sl = sc["linearity"].get(f"length/{level}", {}).get("loglog_slope_per_pulse_vs_samples")
        L.append(f"| {level} | " + " | ".join(cells) + f" | {g(sl)} |")
    L += ["", "The beat level folds pulses into one noise draw, so its pulses curve is flat apart from the final "
          "mean; the intercept a is the once-per-run work (building the simulator, the deterministic signal).", ""]
    return "\n".join(L)


def md_floors(res: dict, plan: Plan) -> str:
    tim = res["timing"]
    L = [HEADINGS["floors"], "",
         f"Produced by `{res['command']}`{rendered(res)} (machine as above; the same interleaved rounds as the run-time table). "
         "A level's floor is the random-number generation and the FFTs its plan cannot avoid, timed as bare torch "
         "calls of the same shapes and dtypes on the same ensemble: passband/if envelope: randn of the noise bins "
         "(2 x 25 600 normals per pulse) + irfft/rfft at 400 000 + irfft/rfft at 80 000 (the decimated dechirp); "
         "passband/if iq: randn + ifft/fft (complex) at 80 000; baseband envelope: randn (2 x 24 001) + ifft "
         "(complex) + rfft + irfft + rfft at 50 000; baseband iq: randn (2 x 25 601) + ifft/fft (complex) at "
         "50 000; beat: randn of 858 (x2 for iq) per trial (one draw for all pulses) + an rfft (fft) of 858; "
         "rician (envelope only): the same as beat's, since it draws the same one Gaussian draw at the beat rate (its "
         "once-per-scene exact mean and noise profile, the pilot included, are in its time, not in its floor). "
         "*floor*: one `torch.randn` for the ensemble; *streams*: the package's per-trial generators "
         "(`torchladar.rng.randn_per_trial`, one seeded generator per trial).", "",
         "| threads | receiver | pulses | level | dtype | trials | level | floor | level / floor | streams floor "
         "| level / streams | level run only / floor |",
         "| ---: | --- | ---: | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for th in plan.threads:
        for det in DETECTORS:
            for P in plan.pulses:
                for level in ("passband", "if", "baseband", "rician", "beat"):
                    for dtype in ("float32", "float64"):
                        s = tim.get(tkey(th, det, P, level, dtype))
                        fl_level = "passband" if level == "if" else level
                        f = tim.get(tkey(th, det, P, fl_level, dtype, "floor"))
                        fs = tim.get(tkey(th, det, P, fl_level, dtype, "floor_streams"))
                        if not s or not f:
                            continue
                        ro = s.get("run_only_median_s")
                        L.append(f"| {th} | {det} | {P} | {level} | {dtype} | {s['trials']} | {ms(s['median_s'])} "
                                 f"| {ms(f['median_s'])} | {s['over_floor_median']:.2f}x | {ms(fs['median_s'])} "
                                 f"| {s['over_floor_streams_median']:.2f}x | {g(ro / f['median_s'] if ro else None, '{:.2f}x')} |")
    L += ["", "Times per pulse (median). The level's time includes building the simulator and its once-per-scene "
          "deterministic part; the floors do not (*run only*: the simulator's own `runtime_s`, without building it).",
          ""]
    return "\n".join(L)


def md_targets(res: dict) -> str:
    L = [HEADINGS["targets"], "",
         f"Produced by `{res['command']}`{rendered(res)} (machine as above; all ratios from that one run).", "",
         "| target | reached | measured | what limits it |", "| --- | --- | --- | --- |"]
    for t in res["targets"]:
        r = {True: "**yes**", False: "**no**", None: "not resolved" if "not resolved" in t.get("limit", "") else "n/a"}[
            t["reached"]]
        L.append(f"| {t['target']} | {r} | {t['value']} | {t.get('limit', '')} |")
    notes = res.get("target_notes") or []
    if notes:
        L += [""] + notes
    a = res.get("auto")
    if a:
        L += ["", f"auto on the default scene: photodiode CNR {a['cnr_db']:.1f} dB, {a['trials']} trials x "
              f"{a['pulses']} pulses, {a['detector']} receiver; with the new table it picks "
              f"`{a['chosen_with_new_table']}` ({a['reason']}); the simulator (shipped table) ran "
              f"`{a['auto_fidelity']}`. Output SNR of that run: auto {g(a['auto_snr_db'])} dB, passband "
              f"{g(a['passband_snr_db'])} dB ('-': no measurable signal; {a['trials']} trials resolve no error here)."]
        acc = a.get("accuracy")
        if acc:
            c, lin = acc["vs_passband"], acc["vs_passband"]["linear_snr"]
            L[-1] += (f" The error check on the grid's ensembles ({acc['trials']['level']} trials of `{acc['level']}`, "
                      f"{acc['trials']['passband']} of passband, {acc['pulses']} pulses, seeds {acc['seeds']['level']} "
                      f"and {acc['seeds']['passband']}): output SNR {g(acc['level_snr_db'])} against "
                      f"{g(acc['passband_snr_db'])} dB, "
                      + (f"error {fmt_err(c)} dB" if acc["measurable"] else "error in dB not measurable (no significant "
                         "signal in one run)")
                      + f"; in linear terms {lin['level']:+.4f} against {lin['passband']:+.4f}, difference "
                      f"{lin['difference']:+.4f} +- {lin['sigma']:.4f}"
                      + (" (within MC)." if lin["within_mc"] else " (beyond 2 sigma)."))
        choices = a["grid_choices"]
        shipped = all(c.get("shipped_table_choice", c["choice"]) == c["choice"] for c in choices)
        L += ["", "auto's choice on the grid scenes (`torchladar.levels.auto.choose` with this run's table, "
              f"`sim.tolerance_db` = {a['tolerance_db']:g} dB"
              + ("; the same as `resolve_fidelity` with the table the package ships" if shipped and
                 any("shipped_table_choice" in c for c in choices) else "") + "):", ""]
        extra = not shipped
        L += ["| receiver | input | CNR | pulses | auto picks |" + (" shipped table |" if extra else ""),
              "| --- | ---: | ---: | ---: | --- |" + (" --- |" if extra else "")]
        for c in choices:
            L.append(f"| {c['detector']} | {c['input_power_dbm']:g} dBm | {c['cnr_db']:+.1f} dB | {c['pulses']} "
                     f"| {c['choice']} |" + (f" {c.get('shipped_table_choice', '-')} |" if extra else ""))
    L.append("")
    return "\n".join(L)


def write_sections(path: Path, sections: dict[str, str]) -> None:
    """Replace (or append) each ``## heading`` section of ``path``, keeping all others."""
    text = path.read_text() if path.exists() else \
        "# Benchmarks\n\nEvery figure here is produced by the command quoted with it.\n"
    for heading, body in sections.items():
        body = body.rstrip("\n") + "\n"
        lines = text.split("\n")
        if heading not in lines:
            text = text.rstrip("\n") + "\n\n" + body
            continue
        i = lines.index(heading)
        j = next((k for k in range(i + 1, len(lines)) if lines[k].startswith("## ")), len(lines))
        before, after = "\n".join(lines[:i]), "\n".join(lines[j:])
        text = before + ("\n" if before else "") + body + ("\n" + after if after.strip() else "")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)


def csv_rows(res: dict) -> list[dict]:
    rows = []

    def add(kind, det="", level="", dtype="", power="", cnr="", pulses="", trials="", x="", metric="", value=None,
            sigma=None):
        rows.append(dict(kind=kind, detector=det, level=level, dtype=dtype, input_power_dbm=power, cnr_db=cnr,
                         pulses=pulses, trials=trials, x=x, metric=metric, value=value, sigma=sigma))

    for pt in res["grid"]:
        for level, st in pt["levels"].items():
            base = dict(det=pt["detector"], level=level, dtype="float32", power=pt["input_power_dbm"],
                        cnr=round(pt["cnr_db"], 3), pulses=pt["pulses"], trials=st["trials"])
            add("grid", metric="output_snr_db", value=st["output_snr_db"], sigma=st["output_snr_db_sigma"], **base)
            add("grid", metric="range_rmse_m", value=st["range_rmse_m"],
                sigma=st["range_rmse_m"] * st["range_rmse_rel_sigma"], **base)
            add("grid", metric="detection_probability", value=st["detection_probability"],
                sigma=st["detection_sigma"], **base)
            c = st.get("vs_passband")
            if c:
                add("grid", metric="snr_error_db", value=c["snr_error_db"], sigma=c["snr_error_sigma_db"], **base)
                add("grid", metric="range_rmse_ratio", value=c["range_rmse_ratio"], sigma=c["range_rmse_ratio_sigma"],
                    **base)
                add("grid", metric="pd_diff", value=c["pd_diff"], sigma=c["pd_diff_sigma"], **base)
    for key, s in res["timing"].items():
        base = dict(det=s["detector"], level=s["level"] if s["kind"] in ("level", "baseline") else f"{s['level']}:{s['kind']}",
                    dtype=s["dtype"], power=res["plan"]["timing_power_dbm"], pulses=s["pulses"], trials=s["trials"],
                    x=f"threads={s['threads']}")
        add("timing", metric="median_s_per_pulse", value=s["median_s"], **base)
        add("timing", metric="min_s_per_pulse", value=s["min_s"], **base)
        for k in ("throughput_samples_s", "vs_passband_median", "vs_baseline_median", "over_floor_median",
                  "over_floor_streams_median"):
            if k in s:
                add("timing", metric=k, value=s[k], **base)
    for r in res["precision"]:
        base = dict(det=r["detector"], level=r["level"], power=r["input_power_dbm"], pulses=1, trials=r["trials"])
        add("precision", metric="max_rel_f32_vs_f64", value=r["max_rel"], **base)
        add("precision", metric="snr_diff_db_f32_minus_f64", value=r["snr_diff_db"], **base)
    for k, pts in res["scaling"]["curves"].items():
        axis, level = k.split("/")
        for p in pts:
            add("scaling", det="envelope", level=level, dtype="float32", pulses=p["pulses"], trials=p["trials"],
                x=p["x"], metric=f"{axis}:min_s", value=p["min_s"])
            add("scaling", det="envelope", level=level, dtype="float32", pulses=p["pulses"], trials=p["trials"],
                x=p["x"], metric=f"{axis}:median_s", value=p["median_s"])
    return rows


def jsonable(x):
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, (np.floating, np.integer)):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, np.bool_):
        return bool(x)
    return x
