"""Thesis table 5-5 (section 5.4): output SNR after 1, 10 and 100 coherent integrations at
-93.01 dBm input (system=thesis_simulation: resp 1 A/W, P_LO 0.5 mW, a = 0.9), simulated for
both receivers.

For each input power (``experiment.input_powers_dbm``; the first is the thesis's), receiver
(``experiment.receivers``) and pulse count (``experiment.pulses_list``), one run of
``experiment.trials_per_point`` trials at ``sim.fidelity`` gives the output SNR (docs/conventions.md)
(with its 95 % interval), the signal and noise levels, and per trial the *peak-to-mean ratio*
``max_k |Y_k|**2`` over the trial's mean noise level (the bins more than 8 bins from the peak),
the statistic the thesis's "SNR out" column behaves like (see ``docs/reproduction.md``). A
noise-free run per receiver gives the deterministic floor (sidelobes of the partly
overlapping tone) that coherent integration cannot go below; the thesis's "quantization noise"
floor does not exist in torchladar (floating point throughout).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import torch

from torchladar.estimation import GUARD_BINS
from torchladar.experiments._common import (NOISE_FREE, Timer, db, derived, figure_wanted, finite, machine,
                                             noisy_simulator, pyplot, require_noise, save_figure, write_csv)
from torchladar.levels.auto import scene_cnr_db
from torchladar.simulator import Simulator
from torchladar.units import dbm_to_watts, ratio_to_db

NAME = "integration"
THESIS_INPUT_DBM = -93.01
#: table 5-5 as printed: coherent integrations -> (signal dBm, noise dBm, "SNR out")
THESIS_TABLE = {1: (-118.2, -120.35, 7.6842), 10: (-118.2, -130.45, 12.0106), 100: (-118.2, -140.15, 22.4728)}


def peak_to_mean(spectrum: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Per trial: ``max_k |Y_k|**2`` over the mean of the bins more than 8 bins from the peak,
    and the peak's bin index."""
    power = (spectrum.abs() ** 2).to(torch.float64)
    peak = power.argmax(-1)
    idx = torch.arange(power.shape[-1])
    far = (idx.unsqueeze(0) - peak.unsqueeze(-1)).abs() > GUARD_BINS
    noise = (power * far).sum(-1) / far.sum(-1)
    return power.max(-1).values / noise, peak


def _quantiles_db(x: torch.Tensor) -> dict[str, float]:
    q = torch.quantile(x, torch.tensor([0.025, 0.5, 0.975], dtype=torch.float64))
    return {"p2.5_db": ratio_to_db(float(q[0])), "median_db": ratio_to_db(float(q[1])),
            "p97.5_db": ratio_to_db(float(q[2]))}


def one_run(cfg: Any, detector: str, pulses: int, power_dbm: float, trials: int) -> dict[str, Any]:
    c = derived(cfg, {"receiver.detector": detector, "sim.pulses": pulses, "sim.trials": trials,
                      "scene.input_power_dbm": power_dbm})
    sim = noisy_simulator(c)
    out = sim.run(progress=False)
    r = out.results
    _, _, true_idx = sim.truth()
    ratio, peak = peak_to_mean(out.spectrum)
    return {
        "detector": detector, "pulses": pulses, "input_power_dbm": power_dbm, "trials": trials,
        "fidelity": r["fidelity"],
        "output_snr_db": r["output_snr_db"], "output_snr_db_ci95": r["output_snr_db_ci95"],
        "output_snr": r["output_snr"],
        "measurable": r["output_snr_db_ci95"][0] is not None,  # the 95 % interval excludes S <= N
        "signal_power_db": db(r["signal_power"]), "noise_power_db": db(r["noise_power"]),
        "detection_probability": r["detection_probability"],
        "peak_to_mean": _quantiles_db(ratio),
        "peak_at_target": float(((peak - true_idx).abs() <= 1).double().mean()),
        "window_bins": int(out.spectrum.shape[-1]),
        "if_cnr_db": scene_cnr_db(c, dbm_to_watts(power_dbm)),  # eq. 3-19 in B_rec (physical)
        "runtime_s": r["runtime_s"],
    }


def noise_free_floor_db(cfg: Any, detector: str, power_dbm: float) -> float | None:
    c = derived(cfg, {"receiver.detector": detector, "sim.pulses": 1, "sim.trials": 1,
                      "scene.input_power_dbm": power_dbm, **NOISE_FREE})
    return Simulator.from_config(c).run(progress=False).results["output_snr_db"]


def slope_db_per_decade(ns: list[int], values: list[float | None]) -> float | None:
    pts = [(math.log10(n), v) for n, v in zip(ns, values) if v is not None]
    if len(pts) < 2:
        return None
    mx = sum(p[0] for p in pts) / len(pts)
    my = sum(p[1] for p in pts) / len(pts)
    sxx = sum((p[0] - mx) ** 2 for p in pts)
    return sum((p[0] - mx) * (p[1] - my) for p in pts) / sxx if sxx > 0 else None


def run(cfg: Any, out_dir: Path | None, echo=print) -> dict[str, Any]:
    timer = Timer()
    require_noise(cfg)
    e = cfg.experiment
    powers = [float(p) for p in (e.input_powers_dbm or [THESIS_INPUT_DBM])]
    pulses = [int(n) for n in (e.pulses_list or [1, 10, 100])]
    receivers = list(e.receivers)
    trials = int(e.trials_per_point)
    runs = []
    for p in powers:
        for det in receivers:
            for n in pulses:
                r = one_run(cfg, det, n, p, trials)
                runs.append(r)
                snr = r["output_snr_db"]
                echo(f"integration: {det:8s} {p:7.2f} dBm N = {n:4d}: output SNR "
                     + (f"{snr:6.2f} dB" if snr is not None else "  n/m   ")
                     + f", noise {r['noise_power_db']:.2f} dB, peak/mean median {r['peak_to_mean']['median_db']:.2f} dB"
                     f" ({r['runtime_s']:.1f} s)")
    floors = {det: noise_free_floor_db(cfg, det, powers[0]) for det in receivers}
    summary = []
    for p in powers:
        for det in receivers:
            rs = [r for r in runs if r["detector"] == det and r["input_power_dbm"] == p]
            ns = [r["pulses"] for r in rs]
            summary.append({
                "detector": det, "input_power_dbm": p,
                "snr_slope_db_per_decade": slope_db_per_decade(
                    ns, [r["output_snr_db"] if r["measurable"] else None for r in rs]),
                "noise_slope_db_per_decade": slope_db_per_decade(ns, [r["noise_power_db"] for r in rs]),
                "signal_slope_db_per_decade": slope_db_per_decade(ns, [r["signal_power_db"] for r in rs]),
            })
    thesis = {str(n): {"signal_dbm": v[0], "noise_dbm": v[1], "snr_out_db": v[2], "signal_minus_noise_db": v[0] - v[1]}
              for n, v in THESIS_TABLE.items()}
    # where the thesis's "SNR out" falls in torchladar's peak-to-mean distribution (first power)
    placement = []
    for det in receivers:
        for r in runs:
            if r["detector"] == det and r["input_power_dbm"] == powers[0] and r["pulses"] in THESIS_TABLE:
                t = THESIS_TABLE[r["pulses"]][2]
                q = r["peak_to_mean"]
                placement.append({"detector": det, "pulses": r["pulses"], "thesis_snr_out_db": t,
                                  "inside_95": q["p2.5_db"] <= t <= q["p97.5_db"]})
    header = ["input_power_dbm", "detector", "pulses", "trials", "output_snr_db", "snr_ci_low_db", "snr_ci_high_db",
              "signal_power_db", "noise_power_db", "peak_to_mean_median_db", "peak_to_mean_p2.5_db",
              "peak_to_mean_p97.5_db", "peak_at_target", "detection_probability", "thesis_signal_dbm",
              "thesis_noise_dbm", "thesis_snr_out_db"]
    rows = []
    for r in runs:
        t = THESIS_TABLE.get(r["pulses"]) if r["input_power_dbm"] == powers[0] else None
        rows.append([r["input_power_dbm"], r["detector"], r["pulses"], r["trials"], r["output_snr_db"],
                     *r["output_snr_db_ci95"], r["signal_power_db"], r["noise_power_db"],
                     r["peak_to_mean"]["median_db"], r["peak_to_mean"]["p2.5_db"], r["peak_to_mean"]["p97.5_db"],
                     r["peak_at_target"], r["detection_probability"], *(t if t else (None, None, None))])
    csv_name = write_csv(out_dir, NAME, header, rows)
    fig_name = _figure(runs, powers, receivers, floors, out_dir) if figure_wanted(cfg, out_dir) else None
    return finite({
        "name": NAME, "thesis": "table 5-5 (section 5.4)", "thesis_table": thesis,
        "fidelity": runs[0]["fidelity"] if runs else cfg.sim.fidelity, "trials_per_point": trials,
        "input_powers_dbm": powers, "pulses_list": pulses, "receivers": receivers,
        "runs": runs, "summary": summary, "noise_free_floor_db": floors, "thesis_snr_placement": placement,
        "csv": csv_name, "figure": fig_name, "runtime_s": timer.elapsed_s, "machine": machine(),
    })


def _figure(runs, powers, receivers, floors, out_dir) -> str:
    plt = pyplot()
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(13, 5.5), gridspec_kw={"width_ratios": [1.5, 1]})
    colours = {"envelope": "tab:orange", "iq": "tab:blue"}
    marks = ["o", "s", "^", "v"]
    for k, p in enumerate(powers):
        for det in receivers:
            rs = [r for r in runs if r["detector"] == det and r["input_power_dbm"] == p]
            ns = [r["pulses"] for r in rs]
            snr = [r["output_snr_db"] for r in rs]
            lo = [r["output_snr_db_ci95"][0] for r in rs]
            hi = [r["output_snr_db_ci95"][1] for r in rs]
            # measurable: the 95 % interval excludes S <= N
            ok = [i for i, v in enumerate(snr) if v is not None and lo[i] is not None]
            lab = f"{det}, {p:g} dBm"
            if ok:
                ax.errorbar([ns[i] for i in ok], [snr[i] for i in ok],
                            yerr=[[snr[i] - lo[i] for i in ok], [hi[i] - snr[i] for i in ok]],
                            marker=marks[k % 4], color=colours.get(det), capsize=3, label=f"{lab}: output SNR")
            nm = [i for i in range(len(snr)) if i not in ok and hi[i] is not None]
            if nm:
                ax.plot([ns[i] for i in nm], [hi[i] for i in nm], "v", color=colours.get(det), mfc="none",
                        label=f"{lab}: not measurable (95 % upper bound)")
            ax.plot(ns, [r["peak_to_mean"]["median_db"] for r in rs], ls=":", marker=marks[k % 4], mfc="none",
                    color=colours.get(det), lw=0.8, label=f"{lab}: median peak/mean")
            bx.plot(ns, [r["noise_power_db"] for r in rs], marker=marks[k % 4], color=colours.get(det), label=lab)
    ns = sorted(THESIS_TABLE)
    ax.plot(ns, [THESIS_TABLE[n][2] for n in ns], "k*", ms=10, label="thesis 'SNR out'")
    ax.plot(ns, [THESIS_TABLE[n][0] - THESIS_TABLE[n][1] for n in ns], "kx", ms=8, label="thesis signal - noise")
    ax.plot([1, 100], [2.15, 22.15], "k--", lw=0.7, label="10 dB/decade")
    for det, f in floors.items():
        if f is not None:
            ax.axhline(f, color=colours.get(det), lw=0.6, ls="-.", label=f"{det}: noise-free floor")
    ax.set_xscale("log")
    ax.set_xlabel("coherent integrations N")
    ax.set_ylabel("dB")
    ax.set_title("table 5-5: output SNR against coherent integrations", fontsize=9)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=6, loc="upper left", ncol=2)
    bx.set_xscale("log")
    bx.set_xlabel("coherent integrations N")
    bx.set_ylabel("noise level per bin [dB A^2]")
    bx.set_title("noise floor (thesis: -10.10 and -9.70 dB per decade)", fontsize=9)
    bx.grid(alpha=0.3, which="both")
    bx.legend(fontsize=7)
    return save_figure(fig, out_dir, NAME)
