"""``homodyne``: the output SNR against received power, homodyne I/Q (a 90-degree optical hybrid,
``system.if_offset_hz = 0``) beside the heterodyne I/Q receiver at the same LO power.

Homodyne gives each quadrature half the return and half the LO: ``I + jQ`` has amplitude
``resp*sqrt(P_in*P_LO)``, half the heterodyne complex envelope's ``A0``, and each quadrature's
photodiode its own noise ``S_h`` (thermal ``(resp*NEP)**2``, shot noise of half the LO). The range
bin's SNR is ``(A0/2)**2/S_h`` against heterodyne's ``A0**2/(2*S)``: the ratio ``S/(2*S_h)``, 1 in the
shot-noise limit (the textbook's "I/Q homodyne equals heterodyne"), 1/2 when thermal noise dominates
(docs/physics.md, section 8). For each of ``experiment.lo_powers_w`` and ``experiment.input_powers_dbm``,
both receivers: the ``budget`` level's output SNR (closed form) and the configured level's, simulated
with ``experiment.trials_per_point`` trials (``sim.fidelity``, ``baseband`` in
``conf/experiment/homodyne.yaml``: exact for both). Writes ``homodyne.csv`` and ``homodyne.png``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import torch

from torchladar.experiments._common import (Timer, ci_errorbar, derived, figure_wanted, finite, machine,
                                           noisy_simulator, pyplot, require_noise, save_figure, write_csv)
from torchladar.photodetector import noise_options, photodiode_noise_psd_a2_hz, quadrature_noise
from torchladar.units import dbm_to_watts, ratio_to_db

NAME = "homodyne"
DEFAULT_INPUT_DBM = [-95.0, -90.0, -85.0, -80.0, -75.0, -70.0]
DEFAULT_LO_W = [5e-4, 2e-2]
MODES = {"heterodyne": None, "homodyne": 0.0}  # system.if_offset_hz: None keeps the configured IF
COLOURS = {"heterodyne": "tab:blue", "homodyne": "tab:red"}
LINE_STYLES = ["-", "--", ":", "-."]  # one per LO power


def snr_ratio(cfg: Any, lo_w: float, pr_w: float) -> float:
    """Homodyne over heterodyne output SNR, ``S/(2*S_h)`` with ``S_h = 2*S_eq`` the quadrature's PSD
    (:func:`~torchladar.photodetector.quadrature_noise` returns ``S_eq``), for this configuration's noise."""
    s = cfg.system
    args = (s.responsivity_a_w, s.nep_w_rthz, lo_w, torch.tensor(pr_w, dtype=torch.float64), s.dark_current_a)
    options = noise_options(s, cfg.sim, cfg.receiver)
    het = float(photodiode_noise_psd_a2_hz(*args, **options))
    hom = float(quadrature_noise(photodiode_noise_psd_a2_hz)(*args, **options))
    return het / (4 * hom)


def _point(cfg: Any, mode: str, lo_w: float, pr_dbm: float) -> dict[str, Any]:
    """The budget level's and the configured level's output SNR of one receiver at one point."""
    from torchladar.simulator import Simulator

    e = cfg.experiment
    base = {"system.lo_power_w": lo_w, "scene.input_power_dbm": pr_dbm, "sim.plots": False}
    if MODES[mode] is not None:
        base["system.if_offset_hz"] = MODES[mode]
    closed = Simulator.from_config(derived(cfg, {**base, "sim.fidelity": "budget", "sim.trials": 1})).run(
        progress=False).results
    r = noisy_simulator(derived(cfg, {**base, "sim.trials": e.trials_per_point})).run(progress=False).results
    return {"mode": mode, "lo_power_w": lo_w, "input_power_dbm": pr_dbm, "budget_output_snr_db": closed["output_snr_db"],
            "simulated_output_snr_db": r["output_snr_db"], "simulated_ci95_db": list(r["output_snr_db_ci95"]),
            "photodiode_cnr_db": r["photodiode_cnr_db"], "fidelity": r["fidelity"]}


def run(cfg: Any, out_dir: Path | None, echo=print) -> dict[str, Any]:
    timer = Timer()
    require_noise(cfg)
    e = cfg.experiment
    powers = [float(v) for v in (e.input_powers_dbm or DEFAULT_INPUT_DBM)]
    los = [float(v) for v in (e.lo_powers_w or DEFAULT_LO_W)]
    points = [_point(cfg, mode, lo, p) for lo in los for p in powers for mode in MODES]
    summary = {}
    for lo in los:
        ratio_db = float(ratio_to_db(snr_ratio(cfg, lo, float(dbm_to_watts(min(powers))))))
        pair = {m: [q for q in points if q["lo_power_w"] == lo and q["mode"] == m] for m in MODES}
        closed = [h["budget_output_snr_db"] - t["budget_output_snr_db"] for h, t in zip(pair["homodyne"], pair["heterodyne"])]
        sim = [None if None in (h["simulated_output_snr_db"], t["simulated_output_snr_db"]) else
               h["simulated_output_snr_db"] - t["simulated_output_snr_db"] for h, t in zip(pair["homodyne"], pair["heterodyne"])]
        half = [None if None in (*h["simulated_ci95_db"], *t["simulated_ci95_db"]) else
                math.hypot(*((q["simulated_ci95_db"][1] - q["simulated_ci95_db"][0]) / 2 for q in (h, t)))
                for h, t in zip(pair["homodyne"], pair["heterodyne"])]  # the two runs' 95 % half-widths combined
        seen = [v for v in sim if v is not None]  # an output SNR with no signal above the noise is None
        mean = sum(seen) / len(seen) if seen else None
        summary[f"{lo:g}"] = {"derived_ratio_db": ratio_db, "budget_difference_db": closed,
                              "simulated_difference_db": sim, "simulated_difference_ci95_half_db": half,
                              "simulated_mean_difference_db": mean}
        echo(f"homodyne: P_LO = {lo * 1e3:g} mW: homodyne I/Q - heterodyne I/Q = {ratio_db:+.2f} dB derived "
             f"(S/(2*S_h)), " + (f"{mean:+.2f} dB simulated on average over {len(seen)} powers" if seen else
                                 "no simulated point above the noise"))
    header = ["mode", "lo_power_w", "input_power_dbm", "photodiode_cnr_db", "budget_output_snr_db",
              "simulated_output_snr_db", "simulated_ci95_low_db", "simulated_ci95_high_db"]
    csv_name = write_csv(out_dir, NAME, header, [
        [p["mode"], p["lo_power_w"], p["input_power_dbm"], p["photodiode_cnr_db"], p["budget_output_snr_db"],
         p["simulated_output_snr_db"], *p["simulated_ci95_db"]] for p in points])
    fig_name = _figure(cfg, los, points, summary, out_dir) if figure_wanted(cfg, out_dir) else None
    return finite({
        "name": NAME, "thesis": "section 6.2's homodyne detection, beside the thesis's heterodyne (I/Q receiver)",
        "input_powers_dbm": powers, "lo_powers_w": los, "fidelity": points[0]["fidelity"],
        "trials_per_point": e.trials_per_point, "summary": summary, "points": points, "csv": csv_name,
        "figure": fig_name, "runtime_s": timer.elapsed_s, "machine": machine(),
    })


def _figure(cfg, los, points, summary, out_dir) -> str:
    fig, (top, bottom) = pyplot().subplots(2, 1, figsize=(8, 8.5))
    colour, style = COLOURS, LINE_STYLES
    for i, lo in enumerate(los):
        for mode in MODES:
            mine = [p for p in points if p["lo_power_w"] == lo and p["mode"] == mode]
            x = [p["input_power_dbm"] for p in mine]
            top.plot(x, [p["budget_output_snr_db"] for p in mine], color=colour[mode], ls=style[i % 4], lw=1.2,
                     label=f"{mode} I/Q, P_LO {lo * 1e3:g} mW: budget (closed form)")
            ci_errorbar(top, x, mine, "simulated_output_snr_db", "simulated_ci95_db", fmt="o" if i == 0 else "s", ms=4,
                        color=colour[mode], capsize=3, label=f"{mode}, {mine[0]['fidelity']} (95 % CI)")
        rows = summary[f"{lo:g}"]
        x = [p["input_power_dbm"] for p in points if p["lo_power_w"] == lo and p["mode"] == "homodyne"]
        bottom.errorbar(x, [float("nan") if v is None else v for v in rows["simulated_difference_db"]],
                        yerr=[float("nan") if v is None else v for v in rows["simulated_difference_ci95_half_db"]],
                        fmt="o" if i == 0 else "s", color="k", ms=4, capsize=3,
                        label=f"P_LO {lo * 1e3:g} mW: simulated (95 % CIs combined)")
        bottom.plot(x, rows["budget_difference_db"], color="tab:gray", ls=style[i % 4], lw=1.0,
                    label=f"P_LO {lo * 1e3:g} mW: budget")
        bottom.axhline(rows["derived_ratio_db"], color="tab:green", ls=style[i % 4], lw=0.9,
                       label=f"P_LO {lo * 1e3:g} mW: S/(2 S_h) = {rows['derived_ratio_db']:+.2f} dB")
    s = cfg.system
    titles = ((top, "output SNR [dB]", f"homodyne (90-degree hybrid) and heterodyne I/Q, {cfg.sim.pulses} pulse(s); "
               f"resp {s.responsivity_a_w:g} A/W, NEP {s.nep_w_rthz:g} W/sqrt(Hz)"),
              (bottom, "homodyne - heterodyne [dB]", "the SNR ratio: simulated, budget level, and derived S/(2 S_h)"))
    for ax, ylabel, title in titles:
        ax.set(xlabel="received power [dBm]", ylabel=ylabel)
        ax.set_title(title, fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    return save_figure(fig, out_dir, NAME)
