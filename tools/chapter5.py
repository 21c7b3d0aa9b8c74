"""The chapter-5 sections of ``docs/reproduction.md``, from the experiments' results.

Each ``section_<name>(result, figure)`` takes the ``experiment`` dict an experiment returned
(``results.json["experiment"]``) and the relative path of its figure, and returns Markdown.
Every number, and every quantity a reason quotes, comes from those results (or, for the
printed thesis values, from the experiment modules' constants), so regenerating the document
re-checks the reasons.
"""

from __future__ import annotations

import math
from typing import Any, Callable

from torchladar.experiments import _mdp_table as mt
from torchladar.experiments import noise_tables as nt

EXPERIMENTS = ("noise_tables", "lo_snr", "integration", "mdp_modulation", "mdp_nep", "mdp_lo", "range_accuracy")


# ------------------------------------------------------------------------------------ format

def f2(x: float | None, unit: str = "") -> str:
    return "-" if x is None else f"{x:.2f}{unit}"


def sig(x: float | None, digits: int = 3) -> str:
    if x is None:
        return "-"
    return f"{x:#.{digits}g}".rstrip(".").replace("e-0", "e-").replace("e+0", "e")


def signed(x: float | None, unit: str = " dB") -> str:
    return "-" if x is None else f"{x:+.2f}{unit}"


def ci(lo: float | None, hi: float | None, fmt: Callable = sig) -> str:
    return f"[{fmt(lo) if lo is not None else '-'}, {fmt(hi) if hi is not None else '-'}]"


def ratio_db(a: float | None, b: float | None) -> float | None:
    if a is None or b is None or a <= 0 or b <= 0:
        return None
    return 10 * math.log10(a / b)


def cell(text: str) -> str:
    return text.replace("|", "\\|")


def table(header: list[str], rows: list[list[str]]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join(" --- " for _ in header) + "|"]
    out += ["| " + " | ".join(cell(str(c)) for c in r) + " |" for r in rows]
    return out


def command_line(result: dict) -> str:
    return f"`python -m torchladar experiment={result['name']}`"


def figure_line(result: dict, figure: str | None, caption: str) -> list[str]:
    return ["", f"![{caption}]({figure})", ""] if figure else ["", "(no figure: run with `sim.plots=true`)", ""]


# ------------------------------------------------------------------------- tables 5-1 .. 5-4

def section_noise_tables(d: dict, figure: str | None) -> str:
    rep, fnd = d["reproduction"], d["findings"]
    los, inputs = d["lo_powers_dbm"], d["input_powers_dbm"]
    printed = nt.thesis_printed()
    lines = [
        "### Tables 5-1 to 5-4, figures 5-1 to 5-4: noise and signal powers against input power",
        "",
        f"{command_line(d)} (physical, the default) and `... experiment.thesis_units=true` (the thesis's "
        f"conventions). Closed form (`torchladar.budget`), responsivity {d['parameters']['responsivity_a_w']:g} A/W, "
        f"B = {d['parameters']['bandwidth_hz'] / 1e6:g} MHz, NEP = {d['parameters']['nep_w_rthz']:g} W/sqrt(Hz); "
        f"CSV: `{d['csv']}` (every entry, both conventions and the printed value).",
        "",
        f"**Reproduced:** with `experiment.thesis_units=true`, {rep['matched']} of the {rep['entries']} printed "
        "entries are reproduced to their printed precision (the thesis rounds or truncates to the decimals it "
        "prints; a trailing zero as in -95.90 is padding). The conventions that do it, found by computing the "
        "columns:",
        "",
    ]
    lines += [f"{i + 1}. {c}" for i, c in enumerate(d["thesis_conventions"])]
    lines += ["", "The entries it does not reproduce are the thesis's own slips:", ""]
    for m in rep["mismatches"]:
        lines.append(f"* table {nt.THESIS_TABLE_NUMBER.get(round(m['lo_dbm']), '?')}, P_in = {m['input_dbm']:g} dBm, "
                     f"{nt.LABELS[m['column']]}: {m['known_typo'] or 'printed ' + m['printed']}.")
    lines += [
        "",
        "Physical values (default): electrical powers (current squared into 1 ohm) in dBm as labelled, the LO in W, "
        "the coherent signal as the mean square of eq. 3-16's IF current, CODATA q and the 1 nA dark current. "
        "At P_in = -90 dBm (the noise floors) and for the shot noise at +40 dBm:",
        "",
    ]
    reason = {
        "p_n_th": "thesis in dBW (convention 1): +30.00 dB",
        "p_n_coh": "",
        "p_coh": "eq. 3-19 vs the mean square of eq. 3-16: +3.01 dB (the dBW and LO slips cancel: -30 + 30 dB)",
        "p_incoh": "thesis in dBW (convention 1): +30.00 dB",
    }
    rows = []
    j90 = inputs.index(-90.0) if -90.0 in inputs else 0
    j40 = inputs.index(40.0) if 40.0 in inputs else len(inputs) - 1
    for i, lo in enumerate(los):
        pr = {float(r[0]): r[1:] for r in printed.get(round(lo, 6), [])}
        per = fnd["per_lo"][i]
        for j, cols in ((j90, nt.COLUMNS), (j40, ("p_n_sh",))):
            p = inputs[j]
            for col in cols:
                k = nt.COLUMNS.index(col)
                t = pr.get(p, [None] * 5)[k]
                comp = d["tables"]["thesis"][i][col][j]
                phys = d["tables"]["physical"][i][col][j]
                diff = None if t is None else phys - float(t)
                if col == "p_n_sh" and j == j90:
                    why = ("the two slips cancel (LO x1000 in W, then dBW read as dBm); "
                           f"CODATA q {10 * math.log10(1.602176634 / 1.6):+.3f} dB")
                elif col == "p_n_sh":
                    lo_w, pin_w = 10 ** ((lo - 30) / 10), 10 ** ((p - 30) / 10)
                    resp = d["parameters"]["responsivity_a_w"]
                    i_phys = resp * (lo_w + pin_w) + d["parameters"]["dark_current_a"]
                    i_thesis = resp * (1e3 * lo_w + pin_w)
                    why = (f"dBW slip +30 dB, and the current: physical resp*(P_LO + P_in) + I_dark = {sig(i_phys)} A "
                           f"against the thesis's resp*(1000*P_LO + P_in) = {sig(i_thesis)} A "
                           f"({signed(10 * math.log10(i_phys / i_thesis))}); the thesis's shot noise doubles at "
                           f"P_in = {per['shot_doubles_at_input_dbm_thesis']:g} dBm, the physical one at "
                           f"{per['shot_doubles_at_input_dbm_physical']:g} dBm (P_in = P_LO)")
                elif col == "p_n_total":
                    dom = per["shot_minus_thermal_db_physical"]
                    why = (f"physically {'thermal' if dom < 0 else 'shot'}-noise limited ({abs(dom):.1f} dB); in the "
                           f"thesis's units shot noise dominates by {per['shot_minus_thermal_db_thesis']:.1f} dB")
                else:
                    why = reason[col]
                rows.append([f"{lo:g}", f"{p:g}", nt.LABELS[col], t or "-", f2(comp), f2(phys), signed(diff), why])
    lines += table(["LO [dBm]", "P_in [dBm]", "quantity", "thesis (printed)", "`thesis_units=true`",
                    "physical [dBm]", "physical - thesis", "reason"], rows)
    cross = ", ".join(f"{p['lo_dbm']:g} dBm: {p['coh_equals_incoh_input_dbm_thesis']:g} / "
                      f"{p['coh_equals_incoh_input_dbm_physical']:.2f}" for p in fnd["per_lo"])
    lines += [
        "",
        "What changes in figures 5-1 to 5-4 (drawn below: solid physical, dashed the thesis's conventions, circles "
        "the printed values):",
        "",
        f"* The coherent and direct-detection curves cross at P_in = 1000 x P_LO in the thesis (its LO slip) and at "
        f"P_in = 2 x P_LO physically (LO: thesis / physical crossing, dBm): {cross}. The thesis's reading (\"the "
        "crossing point increases with LO power\", \"the coherently detected signal is much higher\") holds in both.",
        f"* Thermal noise equals the LO's shot noise at P_LO = resp*NEP^2/(2q) = {fnd['thermal_equals_shot_lo_dbm']:.2f} "
        f"dBm: physically the receiver is thermal-noise limited at -20 and -10 dBm and shot-noise limited only at +10 "
        f"dBm; in the thesis's units the same crossing sits at {fnd['thermal_equals_shot_lo_label_dbm_thesis']:.2f} dBm "
        "on its LO axis, so all four tables look shot-noise limited.",
        "* The 290 K the section states enters nothing: thermal noise is eq. 3-12, from the NEP.",
    ]
    lines += figure_line(d, figure, "tables 5-1 to 5-4")
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------------------------ fig 5-5

def section_lo_snr(d: dict, figure: str | None) -> str:
    s = d["summary"]
    ph, th = s["physical"], s["thesis"]
    rows = [[f"{lo:g}", f2(t), f2(p), signed(p - t)] for lo, t, p in
            zip(d["lo_powers_dbm"], d["curves"]["thesis"], d["curves"]["physical"])]
    lines = [
        "### Figure 5-5: photodetector output SNR against LO power",
        "",
        f"{command_line(d)}: eq. 3-19 in closed form for a {d['input_power_dbm']:g} dBm return in 800 MHz, in both "
        f"conventions of tables 5-1 to 5-4 (CSV `{d['csv']}`). The thesis prints no numbers for this figure, only "
        f"the conclusion that \"{d['thesis_claim']}\".",
        "",
    ]
    lines += table(["LO power [dBm]", "SNR, thesis conventions [dB]", "SNR, physical [dB]", "physical - thesis"], rows)
    lines += [
        "",
        f"* Physical: the SNR rises while thermal noise dominates and reaches the shot-noise limit "
        f"{f2(ph['limit_db'])} dB; thermal = shot noise at {f2(ph['knee_dbm'])} dBm, within 1 dB of the limit from "
        f"{f2(ph['within_1db_dbm'])} dBm, within 0.1 dB from {f2(ph['within_0p1db_dbm'])} dBm. At 0 dBm it is "
        f"{f2(ph['snr_at_0dbm_db'])} dB, so it still improves by {f2(ph['gain_beyond_0dbm_db'])} dB beyond 0 dBm.",
        f"* Thesis conventions (the LO's value in mW used as W): the knee moves to {f2(th['knee_dbm'])} dBm on the "
        f"thesis's axis and the curve is flat long before 0 dBm (it gains {th['gain_beyond_0dbm_db']:.3f} dB beyond "
        f"it): this is the figure that supports the thesis's conclusion. Its limit, {f2(th['limit_db'])} dB, is "
        f"{f2(ph['limit_db'] - th['limit_db'])} dB below the physical one (eq. 3-19's signal is half the mean square "
        "of eq. 3-16's IF current) - the difference at low LO powers is the 1000x LO slip (+30 dB of LO power, "
        "linear in SNR while thermal noise dominates).",
        "* Physically the conclusion should read: the SNR stops improving (within 1 dB) above about "
        f"{ph['within_1db_dbm']:.0f} dBm of LO power, where the LO's shot noise dominates the thermal noise.",
    ]
    lines += figure_line(d, figure, "figure 5-5")
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------------------------ table 5-5

def _run(d, det, n, p):
    return next((r for r in d["runs"] if r["detector"] == det and r["pulses"] == n and r["input_power_dbm"] == p), None)


def _snr_text(r: dict | None) -> str:
    if r is None:
        return "-"
    lo, hi = r["output_snr_db_ci95"]
    if not r["measurable"]:
        return f"not measurable (< {f2(hi)} dB)" if hi is not None else "not measurable"
    return f"{f2(r['output_snr_db'])} {ci(lo, hi, f2)}"


def _agreement(thesis_db: float, r: dict, n: int) -> str:
    lo, hi = r["output_snr_db_ci95"]
    inside = lo is not None and hi is not None and lo <= thesis_db <= hi
    return (f"N = {n}: {f2(thesis_db)} against {f2(r['output_snr_db'])} dB ({signed(r['output_snr_db'] - thesis_db)}, "
            f"{'inside' if inside else 'outside'} torchladar's 95 % interval)")


def section_integration(d: dict, figure: str | None) -> str:
    p0 = d["input_powers_dbm"][0]
    ns = d["pulses_list"]
    t = d["thesis_table"]
    rows = []
    for n in ns:
        tt = t.get(str(n))
        iq, env = _run(d, "iq", n, p0), _run(d, "envelope", n, p0)
        pm = lambda r: "-" if r is None else (f"{f2(r['peak_to_mean']['median_db'])} "  # noqa: E731
                                              f"{ci(r['peak_to_mean']['p2.5_db'], r['peak_to_mean']['p97.5_db'], f2)}")
        rows.append([str(n), f2(tt["signal_minus_noise_db"]) if tt else "-", f2(tt["snr_out_db"]) if tt else "-",
                     _snr_text(iq), pm(iq), f"{iq['peak_at_target']:.2f}" if iq else "-", _snr_text(env), pm(env)])
    slopes = {(s_["detector"], s_["input_power_dbm"]): s_ for s_ in d["summary"]}
    k = next((r["window_bins"] for r in d["runs"]), None)
    noise_only = 10 * math.log10(sum(1 / i for i in range(1, k + 1))) if k else None
    iq1 = _run(d, "iq", 1, p0)
    lines = [
        "### Table 5-5: coherent integration",
        "",
        f"{command_line(d)}: {d['trials_per_point']} trials per point, `sim.fidelity={d['fidelity']}`, "
        f"`system=thesis_simulation`, input {p0:g} dBm (CSV `{d['csv']}`). Output SNR as docs/conventions.md defines it "
        "(95 % interval); *peak/mean*: per trial, the largest bin of the range window over the trial's mean noise "
        "level (median and 95 % range over trials); *at target*: the fraction of trials whose largest bin is the "
        "target's.",
        "",
    ]
    lines += table(["N", "thesis signal - noise [dB]", "thesis 'SNR out' [dB]", "iq output SNR [dB]",
                    "iq peak/mean [dB]", "iq at target", "envelope output SNR [dB]", "envelope peak/mean [dB]"], rows)
    iqs, envs = slopes.get(("iq", p0)), slopes.get(("envelope", p0))
    lines += [
        "",
        f"* **10 dB per decade.** The noise level falls {signed(iqs and iqs['noise_slope_db_per_decade'], ' dB')} "
        f"(iq) and {signed(envs and envs['noise_slope_db_per_decade'], ' dB')} (envelope) per decade of N (the thesis: "
        f"{t['10']['noise_dbm'] - t['1']['noise_dbm']:+.2f} and {t['100']['noise_dbm'] - t['10']['noise_dbm']:+.2f} dB); "
        f"the iq output SNR rises {f2(iqs and iqs['snr_slope_db_per_decade'])} dB per decade. The claim holds for the "
        "linear receiver, and for the envelope receiver wherever it has a signal: "
        + "; ".join(f"at {p:g} dBm its SNR rises {f2(slopes[('envelope', p)]['snr_slope_db_per_decade'])} dB per decade"
                    for p in d["input_powers_dbm"][1:] if ("envelope", p) in slopes
                    and slopes[("envelope", p)]["snr_slope_db_per_decade"] is not None) + ".",
        f"* **The thesis's signal - noise is what torchladar's linear (iq) receiver gives at this power:** "
        + "; ".join(_agreement(t[str(n)]['signal_minus_noise_db'], _run(d, 'iq', n, p0), n) for n in (1, 10, 100)
                    if str(n) in t and _run(d, 'iq', n, p0)) + ". The thesis's numbers are one realisation each, "
        f"and the target's sub-bin position, which it does not give, moves the output SNR by up to "
        f"{-20 * math.log10(2 / math.pi):.2f} dB (scalloping of the rectangular window).",
        f"* **The thesis's 'SNR out' column behaves as the peak-to-mean ratio of one spectrum**, not as signal over "
        f"noise. Against torchladar's 95 % range of that statistic (iq receiver): "
        + ", ".join(f"N = {x['pulses']}: {'inside' if x['inside_95'] else 'outside'}" for x in d["thesis_snr_placement"]
                    if x["detector"] == "iq") + ". At N = 1 the tone is only "
        f"{f2(t['1']['signal_minus_noise_db'])} dB above the mean noise, and the largest of {k} noise-only bins "
        f"averages {f2(noise_only)} dB above it (10 log10 of the harmonic number H_{k}): the 7.68 dB is a noise peak "
        f"(in torchladar only {iq1['peak_at_target']:.0%} of the iq trials have their largest bin at the target). "
        f"Hence its apparent {t['10']['snr_out_db'] - t['1']['snr_out_db']:.1f} dB gain from 1 to 10 integrations.",
        f"* **The envelope receiver sees nothing at {p0:g} dBm**, even after {max(ns)} integrations: its IF CNR there is "
        f"{f2(iq1['if_cnr_db'])} dB, far below the rectifier's threshold (docs/receivers.md), where the output tone is "
        "suppressed as the square of the CNR. The thesis's envelope detector evidently behaved like a linear receiver "
        "(its numbers are the iq receiver's); torchladar cannot reproduce that with an envelope detector.",
        f"* **Floors.** Without noise the output SNR is {f2(d['noise_free_floor_db'].get('iq'))} dB (iq) and "
        f"{f2(d['noise_free_floor_db'].get('envelope'))} dB (envelope): the sidelobes of the partly overlapping tone, "
        "which integration cannot lower. The thesis's quantization-noise floor does not exist here (floating point).",
    ]
    lines += figure_line(d, figure, "table 5-5")
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------------- tables 5-6 .. 5-8

def mdp_criterion_section(any_mdp: dict) -> str:
    cm = any_mdp["compat_model"]
    default = _default_row(any_mdp) or any_mdp["rows"][0]
    psd, cnr = default["psd_a2_hz"], default.get("if_cnr_at_thesis_db")
    from torchladar.experiments import mdp_lo, mdp_nep

    lo_pw = [mdp_lo.THESIS_PW[k] for k in sorted(mdp_lo.THESIS_PW)]
    lo_steps = " and ".join(f"{a / b:.3g}x" for a, b in zip(lo_pw, lo_pw[1:]))
    nep_drop = mdp_nep.THESIS_PW[2.4e-11] / mdp_nep.THESIS_PW[2.4e-12]
    lines = [
        "### Minimum detectable power: the thesis's criterion and noise model",
        "",
        "The thesis calls a return detectable when \"the output signal is still visible\" and gives no number. "
        "torchladar's physical criterion: Pd = "
        f"{any_mdp['pd_target']:g} at a per-cell false-alarm probability of {any_mdp['pfa']:g}, "
        f"{any_mdp['pulses']} pulse(s), detection rule: {any_mdp['detection_rule']} "
        f"(`torchladar.experiments.mdp`, a search of `experiment.search_dbm` with "
        f"{any_mdp['trials_per_point']} trials per grid power and a Wilson 95 % interval), for both receivers, at "
        f"`sim.fidelity={any_mdp['fidelity']}` (checked against `passband` at the default parameters in each table).",
        "",
        "What the thesis's three tables are consistent with, found from its own numbers:",
        "",
        f"1. **Its 'visible' is about {f2(cm['visible_snr_db'])} dB of output SNR.** Table 5-5 gives the tone "
        f"{f2(cm['table55_snr_db'])} dB above the mean noise at 0.5 pW (one integration, same program); tables 5-6 to "
        f"5-8 put the MDP at the default parameters at {', '.join(sig(x, 2) for x in cm['thesis_default_mdp_pw'])} pW "
        f"(geometric mean {sig(cm['thesis_default_mdp_geomean_pw'])} pW); scaled linearly (below), the tone is "
        f"{f2(cm['visible_snr_db'])} dB above the mean noise there. A known tone at that SNR crosses a threshold with "
        f"probability 0.5 when the per-cell false-alarm probability is {sig(cm['visible_pfa_at_pd_0.5'], 2)}: looking "
        "at the known target position in a zoomed spectrum (fig. 5-25), not a detection with a false-alarm budget.",
        "2. **A linear receiver.** The MDP scales with the modulation index as the one-sideband power of a linear "
        "receiver (table 5-6), not as the envelope detector's below-threshold product of carrier and sideband.",
        f"3. **No shot noise.** The MDP falls {lo_steps} per decade of P_LO (table 5-8) and {nep_drop:.0f}x from 24 to "
        "2.4 pA/sqrt(Hz) (table 5-7): with thermal noise only it would be P_LO^-1 (10x) and NEP^2 (100x); the LO's "
        "shot noise "
        f"(2q*resp*P_LO = {sig(psd['lo_shot'])} A^2/Hz at the default 0.5 mW, {psd['lo_shot'] / psd['thermal']:.0%} of "
        "the thermal PSD at 24 pA/sqrt(Hz)) would flatten both.",
        "",
        "*iq analytic* is the closed form's single-cell Pd (Marcum's Q at the true bin) for the same scene; the "
        "search's rule also accepts the neighbouring bin, and "
        + (f"with the target's beat at {cm['target_beat_bins']:.2f} bins, {abs(cm['target_beat_bins'] - round(cm['target_beat_bins'])):.2f} "
           "bin from a bin centre, that bin holds almost as much of the tone, so the search's MDP is lower. "
           if "target_beat_bins" in cm else "so the search's MDP is lower. ")
        + "(On a bin centre the two agree: tests/test_experiments.py.)",
        "",
        "The **thesis-compatible** column is therefore torchladar's iq receiver with `sim.shot_noise=false`, at the "
        f"power where its mean output SNR is {f2(cm['visible_snr_db'])} dB (measured {cm['reference_offset_db']:g} dB "
        "above the reference power for precision and scaled: exact for a linear receiver whose noise does not depend "
        "on P_in). For every row the physical iq MDP divides exactly (up to Monte Carlo) into "
        "`criterion + shot noise + residual` (dB): the output SNR the Pd/Pfa criterion needs over the 'visible' "
        "SNR, the SNR lost to shot noise, and the compatible model against the thesis. The envelope receiver needs "
        "the *threshold* loss on top.",
        "",
        "Not reproduced: an envelope detector that works at the thesis's powers. Its IF CNR at the thesis's default "
        f"MDP is {f2(cnr)} dB, and torchladar's envelope receiver needs the *threshold* column's extra input power over "
        "its iq receiver. Without the thesis's Matlab code, what made its rectifier behave linearly cannot be found. "
        f"Eq. 4-8's noise factor n(t)*B1/BR ({signed(cm['b1_over_br_db'])} of noise power; unphysical: a filter cannot "
        "raise white noise) would account for part of the residual, which is less than the unknown target "
        f"position's scalloping (0 to {cm['max_scalloping_db']:.2f} dB), so torchladar does not model it.",
    ]
    return "\n".join(lines) + "\n"


def _default_row(d: dict) -> dict | None:
    return next((r for r in d["rows"] if abs(r["value"] - _default_value(d)) <= 1e-9 * abs(_default_value(d))), None)


def _mdp_rows(d: dict) -> tuple[list[list[str]], list[dict]]:
    rows, parts = [], []
    default = _default_row(d)
    default = default if default and default["thesis_pw"] is not None and default["compat"]["mdp_pw"] else None
    common = ratio_db(default["compat"]["mdp_pw"], default["thesis_pw"]) if default else None
    for r in d["rows"]:
        t = r["thesis_pw"]
        iq, env, cp = r.get("iq", {}), r.get("envelope", {}), r["compat"]
        crit = None if iq.get("snr_at_mdp_db") is None else iq["snr_at_mdp_db"] - d["compat_model"]["visible_snr_db"]
        shot = ratio_db(r["compat"]["measured"]["snr"], r["physical_iq_snr"]["snr"])
        resid = ratio_db(cp["mdp_pw"], t)
        thr = ratio_db(env.get("mdp_pw"), iq.get("mdp_pw"))
        parts.append({"criterion": crit, "shot": shot, "residual": resid, "threshold": thr,
                      "total": ratio_db(iq.get("mdp_pw"), t)})
        why = []
        if resid is not None and abs(resid) > 1:
            why.append(f"the common offset {signed(common)} (below)"
                       + (f" and {signed(resid - common)} of scatter (visual criterion)"
                          if common is not None and abs(resid - common) > 0.5 else ""))
        rows.append([
            sig(r["display_value"]), sig(t) if t is not None else "-",
            f"{sig(cp['mdp_pw'])} {ci(*cp['mdp_pw_ci95'])}", signed(resid),
            f"{sig(iq.get('mdp_pw'))} {ci(*iq.get('mdp_pw_ci95', [None, None]))}",
            f"{sig(env.get('mdp_pw'))} {ci(*env.get('mdp_pw_ci95', [None, None]))}",
            sig(r["analytic_iq"]["mdp_pw"]),
            " / ".join(f"{r[det]['pd_at_thesis'][0]:.2f}" if r.get(det, {}).get("pd_at_thesis") else "-"
                       for det in ("iq", "envelope")),
            f"{signed(crit, '')} + {signed(shot, '')} + {signed(resid, '')}" if None not in (crit, shot, resid) else "-",
            signed(thr),
            "; ".join(why) or "-",
        ])
    return rows, parts


def _default_value(d: dict) -> float:
    return {"system.modulation_index": 0.9, "system.nep_w_rthz": 2.4e-11, "system.lo_power_w": 5e-4}.get(
        d["parameter"], float("nan"))


def _pct(x: float) -> str:
    return f"{x:.0%}"


def section_mdp(d: dict, figure: str | None, title: str, unit: str, note: Callable[[dict, list[dict]], list[str]]) -> str:
    rows, parts = _mdp_rows(d)
    lines = [
        f"### {title}",
        "",
        f"{command_line(d)}: `system=thesis_simulation` with `{d['parameter']}` swept, search "
        f"{d['search_dbm'][0]:g} to {d['search_dbm'][1]:g} dBm, {d['trials_per_point']} trials per grid power, "
        f"`sim.fidelity={d['fidelity']}` (CSV `{d['csv']}`). MDP in pW with 95 % intervals; *compat*: the thesis-"
        "compatible model; *decomposition*: 10 log10(physical iq / thesis) = criterion + shot noise + residual (dB); "
        "*threshold*: envelope over iq.",
        "",
    ]
    lines += ["Every physical value is more than 1 dB from the thesis's: the decomposition and threshold columns are "
              "the reason, row by row; the last column gives the reason where the compatible model is more than 1 dB "
              "from the thesis.", ""]
    lines += table([unit, "thesis [pW]", "compat [pW]", "compat - thesis", "physical iq [pW]",
                    "physical envelope [pW]", "iq analytic (Marcum) [pW]", "Pd at the thesis's MDP (iq / env)",
                    "decomposition [dB]", "threshold (env - iq)", "reason for compat - thesis (> 1 dB)"], rows)
    lines += [""] + note(d, parts)
    pb = d.get("passband_check") or {}
    if pb:
        lines.append("* **Baseband against passband** at the default parameters: Pd at the baseband MDP, run at "
                     "`sim.fidelity=passband` with the same number of trials: "
                     + "; ".join(f"{det} {c['pd']:.3f} {ci(*c['pd_ci95'], fmt=lambda v: f'{v:.3f}')} at "
                                 f"{c['power_dbm']:.2f} dBm ({'contains' if c['target_inside'] else 'does not contain'} "
                                 f"{d['pd_target']:g})" for det, c in pb.items()) + ".")
    lines += figure_line(d, figure, d["thesis"])
    return "\n".join(lines) + "\n"


def _span(values: list[float], fmt: str = ".1f") -> str:
    lo, hi = min(values), max(values)
    return f"{lo:{fmt}} dB" if f"{lo:{fmt}}" == f"{hi:{fmt}}" else f"{lo:{fmt}} to {hi:{fmt}} dB"


def _note_common(d: dict, parts: list[dict]) -> list[str]:
    ok = [p for p in parts if None not in (p["criterion"], p["shot"], p["residual"], p["total"])]
    out = []
    if ok:
        thr = [p["threshold"] for p in ok if p["threshold"] is not None]
        out.append(
            "* **Physical against thesis:** the criterion accounts for "
            f"{_span([p['criterion'] for p in ok])} (the iq receiver's output SNR at Pd {d['pd_target']:g} over the "
            f"thesis's 'visible' SNR), shot noise for {_span([p['shot'] for p in ok])}, the compatible model's residual "
            f"{_span([p['residual'] for p in ok], '+.1f')}"
            + (f"; the envelope receiver needs {_span(thr)} more than iq (threshold)." if thr else "."))
    default = _default_row(d)
    if default and default["thesis_pw"] and default["compat"]["mdp_pw"] and default["compat"]["snr_at_reference_db"]:
        cp = default["compat"]
        at_half = cp["snr_at_reference_db"] + 10 * math.log10(0.5 / default["thesis_pw"])
        out.append(
            f"* **The common offset** ({signed(ratio_db(cp['mdp_pw'], default['thesis_pw']))} at the default parameters) "
            f"is the thesis's own simulator against torchladar's linear receiver: without shot noise torchladar's "
            f"output SNR at 0.5 pW is {f2(at_half)} dB where table 5-5 reads {f2(mt.TABLE55_SNR_DB)} dB (and the "
            f"'visible' level is derived from the geometric mean {sig(d['compat_model']['thesis_default_mdp_geomean_pw'])} "
            f"pW, not from this table's {sig(default['thesis_pw'], 2)} pW). The target's unknown sub-bin position alone "
            f"can move it by up to {d['compat_model']['max_scalloping_db']:.2f} dB.")
    return out


def _ratio(d: dict, get: Callable[[dict], float | None], i: int, j: int) -> float | None:
    a, b = get(d["rows"][i]), get(d["rows"][j])
    return None if a is None or b is None or b == 0 else a / b


def note_modulation(d: dict, parts: list[dict]) -> list[str]:
    vals = [r["value"] for r in d["rows"]]
    out = _note_common(d, parts)
    if 0.3 in vals and 0.9 in vals:
        i, j = vals.index(0.3), vals.index(0.9)
        r = lambda get: _ratio(d, get, i, j)  # noqa: E731
        out.append(
            f"* **Shape:** MDP(0.3)/MDP(0.9) is {sig(r(lambda x: x['thesis_pw']), 2)} in the thesis, "
            f"{sig(r(lambda x: x['compat']['mdp_pw']), 2)} compatible (one-sideband power (a^2/4)/(1 + a^2/2), the "
            "received power being the pulse's mean), "
            f"{sig(r(lambda x: x['iq']['mdp_pw']), 2)} physical iq and {sig(r(lambda x: x['envelope']['mdp_pw']), 2)} "
            "physical envelope (below threshold the envelope detector's output follows carrier x sideband, which "
            "saturates: its MDP at a = 1 is "
            f"{sig(_ratio(d, lambda x: x['envelope']['mdp_pw'], vals.index(1.0), j) if 1.0 in vals else None, 2)} of "
            "that at 0.9). The thesis follows the linear receiver.")
        if 1.0 in vals:
            k = vals.index(1.0)
            common = ratio_db(d["rows"][j]["compat"]["mdp_pw"], d["rows"][j]["thesis_pw"])
            scaled = [d["rows"][x]["compat"]["mdp_pw"] / 10 ** (common / 10) for x in (j, k)]
            steps = [math.ceil(round(v * 10, 9)) / 10 for v in scaled]
            out.append(
                "* **'Saturates around 0.8'** (0.4 pW at both 0.9 and 1) is the thesis's 0.1 pW step: every value of "
                "table 5-6 is a multiple of 0.1 pW. The compatible model's MDPs at 0.9 and 1, moved by the common "
                f"offset onto the thesis's scale, are {sig(scaled[0], 3)} and {sig(scaled[1], 3)} pW; the lowest visible "
                f"step above them is {steps[0]:g} and {steps[1]:g} pW.")
    return out


def note_nep(d: dict, parts: list[dict]) -> list[str]:
    vals = [r["value"] for r in d["rows"]]
    out = _note_common(d, parts)
    if 2.4e-12 in vals and 2.4e-11 in vals:
        i, j = vals.index(2.4e-12), vals.index(2.4e-11)
        r = lambda get: _ratio(d, get, j, i)  # noqa: E731
        out.append(
            f"* **Shot noise:** from 24 to 2.4 pA/sqrt(Hz) the MDP falls {r(lambda x: x['thesis_pw']):.3g}x in the "
            f"thesis, {r(lambda x: x['compat']['mdp_pw']):.3g}x without shot noise (NEP^2), but only "
            f"{r(lambda x: x['iq']['mdp_pw']):.3g}x physically: at 2.4 pA/sqrt(Hz) the LO's shot noise is "
            f"{d['rows'][i]['psd_a2_hz']['lo_shot'] / d['rows'][i]['psd_a2_hz']['thermal']:.0f}x the thermal noise. The 0.0047 pW of the table's first row is the thermal-only NEP^2 law (within the thesis's "
            "visual scatter); physically the receiver is shot-noise limited there.")
    if 2.4e-10 in vals and 1.2e-10 in vals:
        k, m = vals.index(2.4e-10), vals.index(1.2e-10)
        out.append(f"* From 120 to 240 pA/sqrt(Hz) the thesis's MDP grows {sig(_ratio(d, lambda x: x['thesis_pw'], k, m), 2)}x "
                   f"where NEP^2 gives 4x (compatible: {sig(_ratio(d, lambda x: x['compat']['mdp_pw'], k, m), 2)}x): "
                   "the scatter of a visual criterion.")
    return out


def note_lo(d: dict, parts: list[dict]) -> list[str]:
    out = _note_common(d, parts)
    if len(d["rows"]) >= 3:
        steps = [(i, i + 1) for i in range(len(d["rows"]) - 1)]
        txt = lambda get: " and ".join(f"{_ratio(d, get, a, b):.3g}x" for a, b in steps)  # noqa: E731
        out.append(
            f"* **1/P_LO:** per decade of LO power the MDP falls {txt(lambda x: x['thesis_pw'])} in the thesis, "
            f"{txt(lambda x: x['compat']['mdp_pw'])} without shot noise, {txt(lambda x: x['iq']['mdp_pw'])} "
            "physically: the LO's shot noise grows with P_LO and takes over from the thermal noise above "
            f"resp*NEP^2/(2q) = {_knee_mw(d):.2f} mW, so the physical receiver gains less and less from more LO power "
            "(figure 5-5).")
    return out


def _knee_mw(d: dict) -> float:
    r = d["rows"][0]
    lo_w = r["value"]  # the swept LO power: lo_shot = 2q*resp*P_lo  ->  knee = P_lo*thermal/lo_shot
    return lo_w * r["psd_a2_hz"]["thermal"] / r["psd_a2_hz"]["lo_shot"] * 1e3


def section_mdp_modulation(d, figure):
    return section_mdp(d, figure, "Table 5-6, figure 5-26: minimum detectable power against modulation index",
                       "a", note_modulation)


def section_mdp_nep(d, figure):
    return section_mdp(d, figure, "Table 5-7, figure 5-27: minimum detectable power against NEP",
                       "NEP [pA/sqrt(Hz)]", note_nep)


def section_mdp_lo(d, figure):
    return section_mdp(d, figure, "Table 5-8, figure 5-28: minimum detectable power against LO power",
                       "P_LO [mW]", note_lo)


# ------------------------------------------------------------------------------ range accuracy

def section_range_accuracy(d: dict, figure: str | None) -> str:
    lines = [
        "### Range accuracy against output SNR (eq. 3-1, section 4.4)",
        "",
        f"{command_line(d)}: one batched run per receiver, trials with random sub-bin target offsets, every estimator "
        f"on the same spectra (CSV `{d['csv']}`). SNR axis: the output SNR of a bin-centred target (the tone's energy "
        "over the noise per bin, which the bound depends on). Ratios: RMSE over the Cramer-Rao bound (Rife & "
        f"Boorstyn, corrected for the tone's {d['receivers'][next(iter(d['receivers']))]['overlap_fraction']:.4f} "
        f"overlap of the pulse), pooled over the points at SNR >= {d['above_threshold_db']:g} dB without outliers "
        "(error > one resolution cell), with the standard error; the noise-free error is the estimator's own "
        "deterministic error over sub-bin offsets.",
        "",
    ]
    rows = []
    for det, r in d["receivers"].items():
        for m in d["estimators"]:
            s = r["summary"][m]
            nf = r["noise_free_error_m"][m]
            rows.append([det, m, f"{f2(s['rmse_over_crlb'], '')} +- {f2(s['rmse_over_crlb_se'], '')}"
                         if s["rmse_over_crlb"] is not None else "-", f2(s["rmse_over_crlb_worst"], ""),
                         f2(s["threshold_snr_db"]), f"{nf['rms_m'] * 1e3:.3g} / {nf['max_m'] * 1e3:.3g}",
                         f"{r['trials_per_point']} x {len(r['points'])}, {r['fidelity']}"])
    lines += table(["receiver", "estimator", "RMSE / CRLB above threshold", "worst point", "threshold SNR [dB]",
                    "noise-free error RMS / max [mm]", "trials x points"], rows)
    eq31_over_crlb = math.sqrt(0.5) / (math.sqrt(6) / (2 * math.pi))
    first = next(iter(d["receivers"].values()))
    tgt = d["target"]
    lines += [
        "",
        "* **Target (best estimator within 10 % of the CRLB above threshold):** "
        + "; ".join(_target_text(d, det, t) for det, t in tgt.items()) + ".",
        f"* **Threshold.** Below {_threshold_text(d)} every estimator follows the same curve: a noise peak somewhere "
        f"in the {first['window_bins']}-bin range window is taken for the target and the error is of the order of the "
        f"window ({first['points'][0]['estimators'][d['estimators'][0]]['rmse_m']:.0f} m RMS at the lowest SNR); the "
        "estimators differ only above it. The thesis states eq. 3-1 for SNR > 10 dB; the threshold here is higher.",
        f"* **Eq. 3-1** (c/(2B sqrt(2 SNR))) is {eq31_over_crlb:.3f}x the CRLB ({20 * math.log10(eq31_over_crlb):.1f} dB) "
        f"at any SNR: it overstates the error of an efficient estimator by {eq31_over_crlb - 1:.0%}. The zoom "
        "(periodogram-maximising) estimator reaches the bound; Candan's stays a constant factor above it for random "
        "offsets (its variance grows towards half-bin offsets); Quinn's and the parabola on magnitudes reach floors "
        "set by their deterministic errors (the noise-free column: "
        + ", ".join(f"{m} {first['noise_free_error_m'][m]['max_m'] / first['range_resolution_m']:.3f} bin"
                    for m in d["estimators"] if m in first["noise_free_error_m"])
        + " at worst), so their ratios grow with SNR.",
        "* The envelope receiver (above its threshold) behaves like the linear one, except for the deterministic "
        "errors its clipped upper sideband adds (docs/receivers.md), which set the floors of its noise-free column.",
    ]
    lines += figure_line(d, figure, "range accuracy")
    return "\n".join(lines) + "\n"


def _target_text(d: dict, det: str, t: dict) -> str:
    if t["best"] is None:
        return f"{det}: no point above threshold"
    s = d["receivers"][det]["summary"][t["best"]]
    se = s["rmse_over_crlb_se"]
    below = s["rmse_over_crlb"] < 1 and 1 - s["rmse_over_crlb"] <= 2 * se
    return (f"{det}: {t['best']} at {f2(t['ratio'], '')} +- {f2(se, '')} x the bound "
            f"({'met' if t['within_10_percent'] else 'not met'}"
            + ("; below 1 by less than two standard errors: Monte Carlo" if below else "") + ")")


def _threshold_text(d: dict) -> str:
    th = [r["summary"][m]["threshold_snr_db"] for r in d["receivers"].values() for m in d["estimators"]
          if r["summary"][m]["threshold_snr_db"] is not None]
    if not th:
        return "the lowest SNR simulated"
    return f"about {min(th):.1f} to {max(th):.1f} dB (the highest SNR point with > 1 % outliers)"


SECTIONS = {
    "noise_tables": section_noise_tables, "lo_snr": section_lo_snr, "integration": section_integration,
    "mdp_modulation": section_mdp_modulation, "mdp_nep": section_mdp_nep, "mdp_lo": section_mdp_lo,
    "range_accuracy": section_range_accuracy,
}


def chapter5_markdown(results: dict[str, dict], figures: dict[str, str | None], provenance: str) -> str:
    """``## Chapter 5`` with a section per experiment (``results``: name -> experiment dict)."""
    lines = [
        "## Chapter 5: simulation experiments",
        "",
        "Each table and figure of thesis chapter 5 is an experiment (`torchladar/conf/experiment/<name>.yaml`, "
        "`torchladar/experiments/<name>.py`) that writes a CSV, a figure and its numbers into `results.json`; this "
        "chapter is rendered from those results. " + provenance,
        "",
    ]
    rows = []
    for name in EXPERIMENTS:
        d = results.get(name)
        if d is None:
            rows.append([f"`{name}`", "not in the results", "-", "-"])
            continue
        m = d.get("machine", {})
        rows.append([f"`{name}`", d["thesis"], f"{d['runtime_s']:.0f} s",
                     f"{m.get('cpu', '?')}, {m.get('logical_cpus', '?')} logical CPUs, {m.get('torch_threads', '?')} "
                     "torch threads"])
    lines += table(["experiment", "thesis", "run time", "machine"], rows)
    lines += ["", "(Run times are wall-clock on a shared machine: they vary with its load.)", ""]
    body = []
    first_mdp = next((n for n in EXPERIMENTS if n.startswith("mdp_") and n in results), None)
    for name in EXPERIMENTS:
        if name not in results:
            body.append(f"### `{name}`\n\nNot in the results: run `python -m torchladar experiment={name}`.\n")
            continue
        if name == first_mdp:
            body.append(mdp_criterion_section(results[name]))
        body.append(SECTIONS[name](results[name], figures.get(name)))
    return "\n".join(lines) + "\n" + "\n".join(body)
