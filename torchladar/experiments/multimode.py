"""A multimode (large-core) receiver (docs/physics.md, section 9): the detection probability of a
diffuse (speckle) target against the mean SNR per mode, for ``experiment.receiver_modes`` modes
detected each against its own LO and combined in power (``system.mode_combining = incoherent``),
simulated at the configured level (``beat``: exact for the I/Q receiver) with its Wilson interval,
beside the budget level's closed form and ``Q(M, M*eta/(1 + SNR))``
(:func:`torchladar.impairments.pd_looks`); the same largest M with one LO (``single_lo``: no
diversity, the single mode's Pd); and, in closed form, the mean SNR per mode that Pd =
``experiment.pd_target`` needs against M, for speckle (the fade margin shrinks) and for a glint,
which fills mode 0 only (the other modes' noise is a combining loss).

The SNR axis is the budget level's output SNR of one mode (its signal over the noise per bin, the
target on a bin centre); each point's input power is set from a reference run, the SNR being
proportional to the power for the linear receiver.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from torchladar.config import ConfigError
from torchladar.experiments._common import (Timer, derived, figure_wanted, finite, machine, pyplot, require_noise,
                                           save_figure, write_csv)
from torchladar.impairments import pd_looks
from torchladar.simulator import Simulator

NAME = "multimode"
#: the reference power at which one mode's SNR is measured [dBm]
REFERENCE_DBM = -90.0


def _results(cfg: Any, changes: dict[str, Any]) -> dict[str, Any]:
    return Simulator.from_config(derived(cfg, {"experiment.name": "none", "sim.plots": False, **changes})).run(
        progress=False).results


def required_snr_db(pd: float, pfa: float, looks: int, target: str) -> float:
    """The mean SNR per mode [dB] at which ``looks`` modes combined in power reach ``pd``
    (:func:`~torchladar.impairments.pd_looks`; speckle in every mode, or a glint in mode 0 only)."""
    from scipy.optimize import brentq  # noqa: PLC0415

    def miss(db: float) -> float:
        s = 10 ** (db / 10)
        steady, diffuse = (0.0, s) if target == "speckle" else (s, 0.0)
        return float(pd_looks(steady, diffuse, pfa, looks)) - pd

    return float(brentq(miss, -20.0, 80.0, xtol=1e-6))


def _point(cfg: Any, modes: int, combining: str, snr_db: float, power_dbm: float) -> dict[str, Any]:
    e = cfg.experiment
    change = {"system.receiver_modes": modes, "system.mode_combining": combining, "scene.input_power_dbm": power_dbm}
    sim = _results(cfg, {**change, "sim.trials": e.trials_per_point})
    closed = _results(cfg, {**change, "sim.fidelity": "budget", "sim.trials": 1})
    looks = modes if combining == "incoherent" else 1
    formula = float(pd_looks(0.0, closed["output_snr"], cfg.receiver.detection_pfa, looks))
    return {"modes": modes, "combining": combining, "snr_db": snr_db, "input_power_dbm": power_dbm,
            "budget_snr_db": closed["output_snr_db"], "sim_snr_db": sim["output_snr_db"],
            "pd_sim": sim["detection_probability"], "pd_sim_lo": sim["detection_probability_ci95"][0],
            "pd_sim_hi": sim["detection_probability_ci95"][1], "pd_budget": closed["detection_probability"],
            "pd_closed_form": formula}


def run(cfg: Any, out_dir: Path | None, echo=print) -> dict[str, Any]:
    timer = Timer()
    require_noise(cfg)
    e, rcv = cfg.experiment, cfg.receiver
    if cfg.impairments.target != "speckle" or cfg.system.mode_combining != "incoherent":
        raise ConfigError(f"impairments.target = {cfg.impairments.target!r} is invalid for experiment=multimode: it "
                          "compares the speckle diversity of modes combined in power (impairments.target = speckle, "
                          "system.mode_combining = incoherent)")
    ref = _results(cfg, {"system.receiver_modes": 1, "scene.input_power_dbm": REFERENCE_DBM, "sim.fidelity": "budget",
                         "sim.trials": 1})["output_snr"]
    power = lambda snr_db: REFERENCE_DBM + snr_db - 10 * math.log10(ref)  # noqa: E731 - SNR proportional to power
    rows = [_point(cfg, int(m), "incoherent", float(s), power(float(s))) for m in e.receiver_modes for s in e.snrs_db]
    top = int(max(e.receiver_modes))
    rows += [_point(cfg, top, "single_lo", float(s), power(float(s))) for s in e.snrs_db]
    for r in rows:
        echo(f"multimode: M = {r['modes']} {r['combining']:10s} SNR {r['snr_db']:5.1f} dB per mode "
             f"({r['input_power_dbm']:.2f} dBm): Pd {r['pd_sim']:.3f} ({r['pd_sim_lo']:.3f}..{r['pd_sim_hi']:.3f}) "
             f"simulated, {r['pd_budget']:.4f} budget, {r['pd_closed_form']:.4f} Q(M, M*eta/(1+SNR))")
    pfa = rcv.detection_pfa
    needed = [{"modes": m, "speckle_db": required_snr_db(e.pd_target, pfa, m, "speckle"),
               "glint_db": required_snr_db(e.pd_target, pfa, m, "glint")} for m in range(1, max(16, top) + 1)]
    for n in needed:
        if n["modes"] in e.receiver_modes:
            echo(f"multimode: Pd = {e.pd_target:g} at Pfa {pfa:g} with M = {n['modes']}: a mean SNR per mode of "
                 f"{n['speckle_db']:.2f} dB (speckle), {n['glint_db']:.2f} dB (a glint in mode 0)")
    header = list(rows[0])
    csv_name = write_csv(out_dir, NAME, header, [[r[k] for k in header] for r in rows])
    fig_name = _figure(rows, needed, e, pfa, top, out_dir) if figure_wanted(cfg, out_dir) else None
    return finite({"name": NAME, "receiver": rcv.detector, "fidelity": cfg.sim.fidelity, "pfa": pfa,
                   "reference_snr_db": 10 * math.log10(ref), "rows": rows, "required_snr": needed, "csv": csv_name,
                   "figure": fig_name, "files": [f for f in (csv_name, fig_name) if f], "runtime_s": timer.elapsed_s,
                   "machine": machine()})


def _figure(rows: list[dict], needed: list[dict], e: Any, pfa: float, top: int, out_dir: Path) -> str:
    plt = pyplot()
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(10.4, 4.0))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, m in enumerate(e.receiver_modes):
        mine = [r for r in rows if r["modes"] == m and r["combining"] == "incoherent"]
        x, c = [r["snr_db"] for r in mine], colours[i % len(colours)]
        ax.plot(x, [r["pd_closed_form"] for r in mine], "-", color=c, label=f"M = {m}: Q(M, M eta/(1+SNR))")
        ax.plot(x, [r["pd_budget"] for r in mine], "+", color=c, ms=9)
        ax.errorbar(x, [r["pd_sim"] for r in mine], yerr=[[r["pd_sim"] - r["pd_sim_lo"] for r in mine],
                                                          [r["pd_sim_hi"] - r["pd_sim"] for r in mine]],
                    fmt="o", color=c, ms=3.5, capsize=2)
    lo = [r for r in rows if r["combining"] == "single_lo"]
    ax.plot([r["snr_db"] for r in lo], [r["pd_sim"] for r in lo], "kx", ms=6, label=f"M = {top}, one LO (simulated)")
    ax.set_xlabel("mean SNR per mode in the range bin [dB]")
    ax.set_ylabel("detection probability")
    ax.set_title(f"speckle target, Pfa {pfa:g}: simulated (o, 95 % CI), budget (+), closed form (-)", fontsize=8)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    ms = [n["modes"] for n in needed]
    bx.plot(ms, [n["speckle_db"] for n in needed], "o-", label="speckle in every mode (M looks)")
    bx.plot(ms, [n["glint_db"] for n in needed], "s--", label="glint in mode 0 only (M - 1 modes of noise)")
    bx.axhline(needed[0]["speckle_db"], color="k", lw=0.8, ls=":", label="one LO, any M (one mode, speckle)")
    bx.set_xscale("log", base=2)
    bx.set_xlabel("modes M, each against its own LO, combined in power")
    bx.set_ylabel(f"mean SNR per mode for Pd = {e.pd_target:g} [dB]")
    bx.set_title("closed form (generalised Marcum Q)", fontsize=8)
    bx.grid(alpha=0.3)
    bx.legend(fontsize=7)
    return save_figure(fig, out_dir, NAME)
