"""Receiver operating characteristics: Pd against Pfa of a threshold on the integrated range
spectrum, simulated, beside Marcum's Q (a steady target) and Swerling's closed form (speckle).

For each bin SNR ``s`` (``experiment.snrs_db``) and target model (``experiment.targets``: ``none``,
a deterministic return, Swerling 0; ``speckle``, a circular Gaussian return, Swerling I for one
pulse), one run of ``experiment.trials_per_point`` trials at ``sim.fidelity`` (the I/Q receiver's
``beat`` level by default: exact for the linear receiver) gives, at thresholds ``eta`` times the
noise level ``N`` (``experiment.pfas``: ``eta = -ln(Pfa)``):

* the false-alarm probability: the share of noise cells (the bins more than 8 bins from the
  true beat, every trial) with ``|Y|^2 > eta*N``;
* the detection probability: the share of trials whose bin of the true beat exceeds ``eta*N``.

The closed forms at the same ``eta``, with ``s = |A|^2/N`` from the run's noise-free tone and its
noise level: ``Pfa = exp(-eta)``; steady ``Pd = Q1(sqrt(2s), sqrt(2 eta))``; speckle
``Pd = exp(-eta/(1 + s))``. The input power for each ``s`` comes from the stretch receiver's
output SNR (:func:`torchladar.data.power_for_output_snr`), the range is moved to the centre of
its bin (no straddle loss, no tone sidelobes among the noise cells), and ``s`` itself is
measured. Each simulated Pd carries its
Wilson 99 % interval; results.json counts the points whose closed form lies inside it.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import torch

from torchladar.config import ConfigError
from torchladar.detection import marcum_q1, wilson_interval
from torchladar.estimation import GUARD_BINS, power_spectrum
from torchladar.experiments._common import (NOISE_FREE, Timer, derived, figure_wanted, finite, machine, noisy_simulator,
                                             pyplot, require_noise, save_figure, write_csv)
from torchladar.readout import axes
from torchladar.simulator import Simulator
from torchladar.units import db_to_ratio

NAME = "roc"
DEFAULT_PFAS = [1e-1, 3e-2, 1e-2, 3e-3, 1e-3, 3e-4, 1e-4, 3e-5, 1e-5]


def theory_pd(snr: float, eta: torch.Tensor, target: str) -> torch.Tensor:
    """Pd of a threshold ``eta*N`` on one cell of bin SNR ``snr``: Marcum Q (steady) or Swerling I (speckle)."""
    if target == "speckle":
        return torch.exp(-eta / (1 + snr))
    return marcum_q1(torch.full_like(eta, math.sqrt(2 * snr)), torch.sqrt(2 * eta))


def one_point(cfg: Any, snr_db: float, target: str, trials: int, pfas: list[float]) -> list[dict[str, Any]]:
    from torchladar.data import power_for_output_snr  # noqa: PLC0415

    try:
        power_w = float(power_for_output_snr(cfg, db_to_ratio(snr_db)))
    except ValueError as err:  # no receiver noise, or beyond the shot-noise limit: the requested SNR is unreachable
        raise ConfigError(f"experiment.snrs_db = {snr_db!r} is invalid: {err}") from None
    c = derived(cfg, {"sim.trials": trials, "impairments.target": target})
    probe = Simulator.from_config(c, input_power_w=power_w)
    _, _, kt = probe.truth()
    centre_m = float(axes(probe.setup)[1][int(kt[0])])  # the target on a bin centre: no sidelobes in the far bins
    sim = noisy_simulator(c, input_power_w=power_w, range_m=centre_m)
    out = sim.run(progress=False)
    _, _, kt = sim.truth()
    N = out.results["noise_power"]
    steady = Simulator.from_config(derived(c, {**NOISE_FREE,
                                               "impairments.target": "none", "sim.trials": 1}), input_power_w=power_w,
                                     range_m=centre_m)
    tone = power_spectrum(steady.run(progress=False).spectrum)[0, int(kt[0])]
    s = float(tone) / N  # the bin SNR of the run (speckle: its mean)
    power = power_spectrum(out.spectrum)
    K = power.shape[-1]
    cell = power.gather(-1, kt.reshape(-1, 1).expand(trials, 1)).squeeze(-1)
    far = (torch.arange(K).unsqueeze(0) - kt.reshape(-1, 1)).abs() > GUARD_BINS
    noise = power[far.expand(trials, -1)]
    eta = torch.tensor([-math.log(p) for p in pfas], dtype=torch.float64)
    pd_theory = theory_pd(s, eta, target)
    rows = []
    for i, p in enumerate(pfas):
        hits = int((cell > eta[i] * N).sum())
        alarms = int((noise > eta[i] * N).sum())
        lo, hi = wilson_interval(hits, trials, 0.99)
        rows.append({"snr_db_requested": snr_db, "bin_snr_db": 10 * math.log10(s), "target": target, "pfa_design": p,
                     "pfa": alarms / noise.numel(), "noise_cells": int(noise.numel()), "pd": hits / trials,
                     "pd_ci99": [lo, hi], "pd_theory": float(pd_theory[i]),
                     "inside": lo <= float(pd_theory[i]) <= hi, "fidelity": out.results["fidelity"]})
    return rows


def run(cfg: Any, out_dir: Path | None, echo=print) -> dict[str, Any]:
    timer = Timer()
    require_noise(cfg)
    e = cfg.experiment
    snrs = [float(x) for x in (e.snrs_db or [3.0, 8.0, 13.0])]
    targets = list(e.targets or ["none", "speckle"])
    pfas = [float(p) for p in (e.pfas or DEFAULT_PFAS)]
    rows = []
    for target in targets:
        for snr in snrs:
            point = one_point(cfg, snr, target, int(e.trials_per_point), pfas)
            rows += point
            worst = max(abs(r["pd"] - r["pd_theory"]) for r in point)
            echo(f"roc: {target:8s} bin SNR {point[0]['bin_snr_db']:5.2f} dB: Pd - closed form at most {worst:.3f}, "
                 f"{sum(r['inside'] for r in point)}/{len(point)} closed forms inside the 99 % interval")
    files = [write_csv(out_dir, NAME, ["target", "bin_snr_db", "pfa_design", "pfa", "pd", "pd_lo99", "pd_hi99",
                                       "pd_theory"],
                       [[r["target"], r["bin_snr_db"], r["pfa_design"], r["pfa"], r["pd"], *r["pd_ci99"],
                         r["pd_theory"]] for r in rows])]
    if figure_wanted(cfg, out_dir):
        files.append(_figure(rows, targets, out_dir))
    inside = sum(r["inside"] for r in rows)
    pfa_ratio = [r["pfa"] / r["pfa_design"] for r in rows if r["pfa"] > 0]
    return finite({"name": NAME, "points": rows, "inside_ci99": inside, "points_total": len(rows),
                   "pfa_over_design": [min(pfa_ratio), max(pfa_ratio)] if pfa_ratio else None,
                   "files": [f for f in files if f], "runtime_s": timer.elapsed_s, "machine": machine()})


def _figure(rows: list[dict], targets: list[str], out_dir: Path) -> str:
    plt = pyplot()
    fig, axes = plt.subplots(1, len(targets), figsize=(5.5 * len(targets), 4.2), squeeze=False)
    for ax, target in zip(axes[0], targets):
        mine = [r for r in rows if r["target"] == target]
        for j, snr in enumerate(sorted({r["bin_snr_db"] for r in mine})):
            pts = sorted((r for r in mine if r["bin_snr_db"] == snr), key=lambda r: r["pfa_design"])
            design = [r["pfa_design"] for r in pts]
            ax.plot(design, [r["pd_theory"] for r in pts], color=f"C{j}", lw=1,
                    label=f"{snr:.1f} dB: closed form")
            ax.errorbar([r["pfa"] for r in pts], [r["pd"] for r in pts],
                        yerr=[[r["pd"] - r["pd_ci99"][0] for r in pts], [r["pd_ci99"][1] - r["pd"] for r in pts]],
                        fmt="o", ms=3, color=f"C{j}", label=f"{snr:.1f} dB: simulated (99 % CI)")
        ax.set_xscale("log")
        ax.set_ylim(0, 1)
        ax.set_xlabel("false-alarm probability per cell")
        ax.set_ylabel("detection probability")
        ax.set_title("steady target (Marcum Q)" if target == "none" else "speckle target (Swerling I)", fontsize=10)
        ax.legend(fontsize=7)
    return save_figure(fig, out_dir, NAME)
