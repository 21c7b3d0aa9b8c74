"""The figures: run time against error (``pareto.png``) and scaling (``scaling.png``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from benchmarks.fidelity.plan import DETECTORS, LEVELS, ONLY_FOR, REGIMES, Plan
from benchmarks.fidelity.timing import tkey


COLORS = {"passband": "k", "if": "tab:gray", "baseband": "tab:blue", "rician": "tab:purple", "beat": "tab:orange",
          "budget": "tab:green"}
MARKERS = {"far below": "v", "below": "s", "near": "o", "above": "^", "far above": "D"}


def fig_pareto(res: dict, plan: Plan, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tim = res["timing"]
    fig, axes = plt.subplots(len(DETECTORS), len(plan.pulses), figsize=(5.2 * len(plan.pulses), 4.2 * len(DETECTORS)),
                             squeeze=False)
    for i, det in enumerate(DETECTORS):
        for j, P in enumerate(plan.pulses):
            ax = axes[i][j]
            th = plan.threads[0]
            pb = tim.get(tkey(th, det, P, "passband"))
            if pb:
                ax.axvline(pb["median_s"], color="k", ls="--", lw=0.8)
            for level in LEVELS[1:]:
                s = tim.get(tkey(th, det, P, level))
                if not s:  # a level not timed for this receiver (rician: envelope only)
                    continue
                for pt in res["grid"]:
                    if pt["detector"] != det or pt["pulses"] != P or level not in pt["levels"]:
                        continue
                    c = pt["levels"][level]["vs_passband"]
                    if c["snr_error_db"] is None:
                        continue
                    y, e = abs(c["snr_error_db"]), c["snr_error_sigma_db"]
                    y = max(y, 1e-6)
                    lo = min(e, y * 0.999)
                    jitter = 1 + 0.06 * (list(REGIMES).index(pt["input_power_dbm"]) - 2) if pt["input_power_dbm"] in REGIMES else 1
                    ax.errorbar(s["median_s"] * jitter, y, yerr=[[lo], [e]], fmt=MARKERS.get(pt["regime"], "o"),
                                color=COLORS[level], ms=6, capsize=2, lw=0.8,
                                mfc="none" if pt["regime"] in ("far below", "far above") else COLORS[level])
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.set_title(f"{det} receiver, {P} pulse{'s' if P > 1 else ''}")
            ax.set_xlabel(f"run time per pulse [s] (float32, {th} thread, median)")
            ax.set_ylabel("|output-SNR error vs passband| [dB]")
            ax.axhline(0.5, color="r", ls=":", lw=0.8)
            ax.grid(True, which="both", alpha=0.3)
    from matplotlib.lines import Line2D

    shown = {pt_lv for pt in res["grid"] for pt_lv in pt["levels"]}
    handles = [Line2D([], [], color=COLORS[lv], marker="o", ls="", label=lv + (" (envelope)" if lv in ONLY_FOR else ""))
               for lv in LEVELS[1:] if lv in shown]
    handles += [Line2D([], [], color="0.4", marker=mk, ls="", label=f"{rg}") for rg, mk in MARKERS.items()]
    handles += [Line2D([], [], color="k", ls="--", label="passband time"),
                Line2D([], [], color="r", ls=":", label="tolerance 0.5 dB")]
    fig.legend(handles=handles, loc="lower center", ncol=6, fontsize=8)
    fig.suptitle(f"torchladar fidelity ladder: run time against error ({res['machine']['cpu_model']})", fontsize=10)
    fig.tight_layout(rect=(0, 0.07, 1, 0.97))
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fig_scaling(res: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sc = res["scaling"]
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.4))
    for level in sc["levels"]:
        for ax, axis in zip(axes[:2], ("trials", "pulses")):
            pts = sc["curves"][f"{axis}/{level}"]
            x = [p["x"] for p in pts]
            ax.plot(x, [p["min_s"] for p in pts], "o-", color=COLORS[level], label=f"{level} (min)")
            ax.plot(x, [p["median_s"] for p in pts], ":", color=COLORS[level], lw=0.8)
            lin = sc["linearity"].get(f"{axis}/{level}", {}).get("min_s")
            if lin:
                xx = np.array([v for v in x if v >= 16], float)
                yy = lin["intercept_s"] + lin["per_pulse_s"] * xx
                ok = yy > 0
                ax.plot(xx[ok], yy[ok], "-", color=COLORS[level], lw=3, alpha=0.25)
            # proportional to trials x pulses through the largest point
            xx = np.array(x, float)
            ax.plot(xx, pts[-1]["min_s"] * xx / xx[-1], "--", color=COLORS[level], lw=0.6, alpha=0.6)
        pts = sc["curves"][f"length/{level}"]
        axes[2].plot([p["x"] for p in pts], [p["per_pulse_min_s"] for p in pts], "o-", color=COLORS[level],
                     label=level)
        for p in pts:
            axes[2].annotate(f"{p['pulse_length_us']:g} us", (p["x"], p["per_pulse_min_s"]), fontsize=7,
                             textcoords="offset points", xytext=(3, 3))
    axes[0].set_xlabel("trials (pulses = 1)")
    axes[1].set_xlabel("pulses (trials = 1)")
    for ax in axes[:2]:
        ax.set_ylabel("run time [s]")
    axes[2].set_xlabel("samples per pulse (the level's own rate)")
    axes[2].set_ylabel("run time per pulse [s] (min)")
    for ax in axes:
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    axes[0].set_title("time against trials (dotted: median; wide: affine fit >= 16;\ndashed: proportional)",
                      fontsize=9)
    axes[1].set_title("time against pulses")
    axes[2].set_title("per pulse against pulse length (10-80 us)")
    fig.suptitle(f"torchladar scaling, envelope receiver, float32 ({res['machine']['cpu_model']}, "
                 f"{sc['threads']} thread)", fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
