"""The shared body of the three minimum-detectable-power tables (thesis tables 5-6, 5-7, 5-8).

For every value of the swept parameter:

* **physical**, both receivers (``experiment.receivers``): :func:`torchladar.experiments.mdp.
  minimum_detectable_power`, the input power at which Pd = ``experiment.pd_target`` (0.9) at
  the per-cell false-alarm probability ``receiver.detection_pfa`` (1e-4), ``sim.pulses`` (1),
  at ``sim.fidelity`` (baseband), searched in ``experiment.search_dbm`` with
  ``experiment.trials_per_point`` trials per grid power, with its 95 % interval; and Pd at the
  thesis's own MDP (same rule, same trials);
* **analytic** (iq): where the single-cell Marcum-Q Pd of the closed form (``sim.fidelity=budget``:
  the beat level's tone at the true bin over its expected noise) reaches the target;
* **thesis-compatible**: the model the thesis's tables follow (see ``docs/reproduction.md``): a
  linear receiver (iq), thermal noise only (``sim.shot_noise=false``: tables 5-7 and 5-8 scale
  as NEP^2 and 1/P_LO, which shot noise would prevent), and the thesis's "still visible"
  criterion: the mean output SNR at which its own simulator saw the target, ``VISIBLE_SNR_DB``
  = table 5-5's signal - noise at 0.5 pW (2.15 dB) scaled linearly to its MDP at the default
  parameters (0.4, 0.38 and 0.36 pW in tables 5-6, 5-7, 5-8; geometric mean 0.379 pW): 0.95 dB.
  torchladar's output SNR is measured 20 dB above the reference power (precise) and scaled
  to the criterion (exact: the receiver is linear and the noise does not depend on P_in).

At the parameter's default value (the system's own), the baseband MDP is checked against the
passband chain: Pd there at ``sim.fidelity=passband`` with the same trials.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Callable


from torchladar.constants import ELECTRON_CHARGE_C, SPEED_OF_LIGHT_M_S
from torchladar.detection import detection_probability_known_tone
from torchladar.experiments._common import (Timer, db, dbm, derived, figure_wanted, finite, machine, noisy_simulator,
                                             pyplot, require_noise, save_figure, write_csv)
from torchladar.experiments.mdp import detection_curve, minimum_detectable_power
from torchladar.levels.auto import scene_cnr_db
from torchladar.simulator import Simulator
from torchladar.units import db_to_ratio, dbm_to_watts, ratio_to_db

#: table 5-5: signal - noise at -93.01 dBm, one integration (the thesis's simulator)
TABLE55_INPUT_DBM = -93.01
TABLE55_SNR_DB = -118.2 - (-120.35)
#: the thesis's MDP at its default parameters: table 5-6 (a = 0.9), 5-7 (24 pA/rtHz), 5-8 (0.5 mW)
THESIS_DEFAULT_MDP_PW = (0.4, 0.38, 0.36)
THESIS_DEFAULT_MDP_W = math.prod(THESIS_DEFAULT_MDP_PW) ** (1 / 3) * 1e-12
#: the thesis's "still visible" output SNR, from its own numbers (linear scaling)
VISIBLE_SNR_DB = TABLE55_SNR_DB + ratio_to_db(THESIS_DEFAULT_MDP_W / dbm_to_watts(TABLE55_INPUT_DBM))
REFERENCE_OFFSET_DB = 20.0  # the compat SNR is measured this far above the reference power


def visible_pfa(snr_db: float = VISIBLE_SNR_DB, pd: float = 0.5) -> float:
    """The per-cell Pfa at which a known tone of ``snr_db`` is detected with probability ``pd``."""
    lo, hi = -30.0, -1e-6  # log10(Pfa)
    snr = db_to_ratio(snr_db)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if float(detection_probability_known_tone(snr, 10**mid)) < pd:
            lo = mid
        else:
            hi = mid
    return 10 ** (0.5 * (lo + hi))


def analytic_mdp_dbm(cfg: Any, start_dbm: float, stop_dbm: float, pd_target: float) -> float | None:
    """Bisection on the closed form's single-cell Marcum-Q Pd (linear receiver)."""
    def pd(p_dbm: float) -> float:
        c = derived(cfg, {"sim.fidelity": "budget", "sim.trials": 1, "scene.input_power_dbm": p_dbm})
        return Simulator.from_config(c).run(progress=False).results["detection_probability"]

    lo, hi = start_dbm - 20, stop_dbm + 20
    if pd(hi) < pd_target or pd(lo) > pd_target:
        return None
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if pd(mid) < pd_target else (lo, mid)
    return 0.5 * (lo + hi)


def linear_snr(cfg: Any, power_dbm: float, trials: int) -> dict[str, Any]:
    """Output SNR (ratio, with its 95 % interval) of ``cfg`` at ``power_dbm``."""
    c = derived(cfg, {"sim.trials": trials, "scene.input_power_dbm": power_dbm})
    r = noisy_simulator(c).run(progress=False).results
    lo_db, hi_db = r["output_snr_db_ci95"]
    return {"power_dbm": power_dbm, "snr": r["output_snr"], "snr_db": r["output_snr_db"],
            "snr_ci95": [None if lo_db is None else db_to_ratio(lo_db), None if hi_db is None else db_to_ratio(hi_db)],
            "fidelity": r["fidelity"]}


def _close(a: float, b: float) -> bool:
    return abs(a - b) <= 1e-9 * max(abs(a), abs(b), 1e-300)


def run_table(cfg: Any, out_dir: Path | None, echo: Callable, *, name: str, thesis: str, key: str,
              values: list[float], thesis_pw: dict[float, float], default_value: float, x_label: str,
              x_scale: str = "linear", x_display: Callable[[float], float] = lambda v: v) -> dict[str, Any]:
    timer = Timer()
    require_noise(cfg)
    e = cfg.experiment
    start, stop = float(e.search_dbm[0]), float(e.search_dbm[1])
    tpp, target = int(e.trials_per_point), float(e.pd_target)
    receivers = list(e.receivers)
    pfa = float(cfg.receiver.detection_pfa)
    vis_lin = db_to_ratio(VISIBLE_SNR_DB)
    rows = []
    for v in values:
        t_pw = next((p for k, p in thesis_pw.items() if _close(k, v)), None)
        cv = derived(cfg, {key: v})
        row: dict[str, Any] = {"value": v, "display_value": x_display(v), "thesis_pw": t_pw}
        sv = cv.system
        row["psd_a2_hz"] = {"thermal": (sv.responsivity_a_w * sv.nep_w_rthz) ** 2,
                            "lo_shot": 2 * ELECTRON_CHARGE_C * sv.responsivity_a_w * sv.lo_power_w}
        if t_pw is not None:
            row["if_cnr_at_thesis_db"] = scene_cnr_db(cv, t_pw * 1e-12)
        for det in receivers:
            c = derived(cv, {"receiver.detector": det})
            res = minimum_detectable_power(c, start, stop, tpp, target)
            d = res.as_dict()
            d["mdp_pw_ci95"] = [None if x is None else dbm_to_watts(x) * 1e12 for x in d["mdp_dbm_ci95"]]
            if t_pw is not None:
                pd, lo, hi = detection_curve(c, [dbm(t_pw * 1e-12)], tpp)
                d["pd_at_thesis"] = [pd[0], lo[0], hi[0]]
            row[det] = d
            echo(f"{name}: {key} = {v:g}: {det:8s} MDP "
                 + (f"{res.power_pw:.3g} pW ({res.power_dbm:.2f} dBm)" if res.power_dbm is not None else "not found")
                 + (f"; thesis {t_pw:g} pW" if t_pw is not None else ""))
        iq = derived(cv, {"receiver.detector": "iq"})
        a = analytic_mdp_dbm(iq, start, stop, target)
        row["analytic_iq"] = {"mdp_dbm": a, "mdp_pw": None if a is None else dbm_to_watts(a) * 1e12}
        # the reference power for the linear SNR measurements: the thesis's MDP, else iq's
        ref_dbm = dbm(t_pw * 1e-12) if t_pw is not None else (
            row.get("iq", {}).get("mdp_dbm") or a or 0.5 * (start + stop))
        hi_dbm = ref_dbm + REFERENCE_OFFSET_DB
        compat_m = linear_snr(derived(iq, {"sim.shot_noise": False}), hi_dbm, tpp)
        phys_m = linear_snr(iq, hi_dbm, tpp)
        scale = dbm_to_watts(ref_dbm) / dbm_to_watts(hi_dbm)
        snr_ref = compat_m["snr"] * scale
        compat_w = dbm_to_watts(ref_dbm) * vis_lin / snr_ref if snr_ref > 0 else None
        ci = [None if x is None else dbm_to_watts(ref_dbm) * vis_lin / (x * scale) * 1e12
              for x in reversed(compat_m["snr_ci95"])]
        row["compat"] = {"mdp_pw": None if compat_w is None else compat_w * 1e12, "mdp_pw_ci95": ci,
                         "snr_at_reference_db": db(snr_ref), "reference_dbm": ref_dbm, "measured": compat_m}
        # physical iq output SNR at its own MDP (linear: scaled from the measurement above)
        if row.get("iq", {}).get("mdp_dbm") is not None:
            mdp_w = dbm_to_watts(row["iq"]["mdp_dbm"])
            row["iq"]["snr_at_mdp_db"] = db(phys_m["snr"] * mdp_w / dbm_to_watts(hi_dbm))
        row["physical_iq_snr"] = phys_m
        if row["compat"]["mdp_pw"] is not None:
            echo(f"{name}: {key} = {v:g}: compat (iq, thermal only, 'visible' = {VISIBLE_SNR_DB:.2f} dB) "
                 f"{row['compat']['mdp_pw']:.3g} pW")
        rows.append(row)

    # baseband against passband at the default value
    check = {}
    default_row = next((r for r in rows if _close(r["value"], default_value)), None)
    if default_row is not None and cfg.sim.fidelity != "passband":
        for det in receivers:
            p = default_row[det]["mdp_dbm"]
            if p is None:
                continue
            c = derived(cfg, {key: default_value, "receiver.detector": det, "sim.fidelity": "passband"})
            pd, lo, hi = detection_curve(c, [p], tpp)
            check[det] = {"power_dbm": p, "fidelity": "passband", "pd": pd[0], "pd_ci95": [lo[0], hi[0]],
                          "target_inside": lo[0] <= target <= hi[0], "trials": tpp}
            echo(f"{name}: passband check ({det}) at the {cfg.sim.fidelity} MDP {p:.2f} dBm: Pd = {pd[0]:.3f} "
                 f"[{lo[0]:.3f}, {hi[0]:.3f}]")

    compat_model = {
        "receiver": "iq", "shot_noise": False, "criterion": "mean output SNR (docs/conventions.md) = visible_snr_db",
        "visible_snr_db": VISIBLE_SNR_DB, "table55_snr_db": TABLE55_SNR_DB,
        "thesis_default_mdp_pw": list(THESIS_DEFAULT_MDP_PW), "thesis_default_mdp_geomean_pw": THESIS_DEFAULT_MDP_W * 1e12,
        "visible_pfa_at_pd_0.5": visible_pfa(), "reference_offset_db": REFERENCE_OFFSET_DB,
        # eq. 4-8's noise factor n(t)*B1/BR, as a power ratio
        # amplitude ratios: 20*log10 = 2*ratio_to_db (bitwise: the factor 2 is exact)
        "b1_over_br_db": 2 * ratio_to_db((cfg.system.bpf1_high_hz - cfg.system.bpf1_low_hz)
                                         / cfg.system.receiver_bandwidth_hz),
        "max_scalloping_db": -2 * ratio_to_db(2 / math.pi),
        # where the target's beat falls, in range-window bins (the default scene: 0.45 bin off a centre)
        "target_beat_bins": 2 * cfg.system.chirp_bandwidth_hz * (cfg.scene.range_m - cfg.scene.gate_m)
        / SPEED_OF_LIGHT_M_S,
    }
    header = ["value", "display_value", "thesis_pw"]
    for det in receivers:
        header += [f"{det}_mdp_pw", f"{det}_mdp_pw_low", f"{det}_mdp_pw_high", f"{det}_pd_at_thesis"]
    header += ["iq_analytic_pw", "compat_pw", "compat_pw_low", "compat_pw_high"]
    table = []
    for r in rows:
        line = [r["value"], r["display_value"], r["thesis_pw"]]
        for det in receivers:
            d = r[det]
            line += [d["mdp_pw"], *d["mdp_pw_ci95"], d.get("pd_at_thesis", [None])[0]]
        line += [r["analytic_iq"]["mdp_pw"], r["compat"]["mdp_pw"], *r["compat"]["mdp_pw_ci95"]]
        table.append(line)
    csv_name = write_csv(out_dir, name, header, table)
    fig_name = None
    if figure_wanted(cfg, out_dir):
        fig_name = _figure(rows, receivers, name, thesis, x_label, x_scale, out_dir, cfg)
    return finite({
        "name": name, "thesis": thesis, "parameter": key, "values": values,
        "fidelity": cfg.sim.fidelity, "pulses": int(cfg.sim.pulses), "pd_target": target, "pfa": pfa,
        "trials_per_point": tpp, "search_dbm": [start, stop], "receivers": receivers,
        "detection_rule": "strongest range-window bin within one bin of the true beat and above -ln(Pfa) times the "
                          "trial's mean noise level (torchladar.estimation.detect)",
        "rows": rows, "compat_model": compat_model, "passband_check": check,
        "csv": csv_name, "figure": fig_name, "runtime_s": timer.elapsed_s, "machine": machine(),
    })


def _figure(rows, receivers, name, thesis, x_label, x_scale, out_dir, cfg) -> str:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8.5, 6.2))
    x = [r["display_value"] for r in rows]
    colours = {"envelope": "tab:orange", "iq": "tab:blue"}

    def series(get, label, **kw):
        pts = [(xi, get(r)) for xi, r in zip(x, rows)]
        pts = [(a, b) for a, b in pts if b[0] is not None]
        if not pts:
            return
        ys = [b[0] for _, b in pts]
        err = [[max(0.0, b[0] - (b[1] if b[1] is not None else b[0])) for _, b in pts],
               [max(0.0, (b[2] if b[2] is not None else b[0]) - b[0]) for _, b in pts]]
        ax.errorbar([a for a, _ in pts], ys, yerr=err, capsize=3, label=label, **kw)

    ax.plot([xi for xi, r in zip(x, rows) if r["thesis_pw"] is not None],
            [r["thesis_pw"] for r in rows if r["thesis_pw"] is not None], "k*", ms=11, label="thesis")
    for det in receivers:
        series(lambda r, d=det: (r[d]["mdp_pw"], *r[d]["mdp_pw_ci95"]),
               f"torchladar {det}, Pd {cfg.experiment.pd_target:g} at Pfa {cfg.receiver.detection_pfa:g} "
               f"({cfg.sim.fidelity})", marker="o", color=colours.get(det))
    ax.plot(x, [r["analytic_iq"]["mdp_pw"] for r in rows], ls="--", color="tab:blue", lw=0.8,
            label="iq analytic (single-cell Marcum Q, closed form)")
    series(lambda r: (r["compat"]["mdp_pw"], *r["compat"]["mdp_pw_ci95"]),
           f"thesis-compatible: iq, thermal noise only, 'visible' = {VISIBLE_SNR_DB:.2f} dB output SNR",
           marker="s", color="tab:green", mfc="none")
    ax.set_xscale(x_scale)
    ax.set_yscale("log")
    ax.set_xlabel(x_label)
    ax.set_ylabel("minimum detectable optical input power [pW]")
    ax.set_title(f"{thesis}: minimum detectable power", fontsize=9)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=2, frameon=False)
    return save_figure(fig, out_dir, name)
