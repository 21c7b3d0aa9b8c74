"""Range-Doppler maps of a moving target (:mod:`torchladar.range_doppler`): the target's Doppler
read from the DFT across pulses, against its true range rate, and the aliasing beyond the
unambiguous range rate ``lambda/(4*PRI)``.

For each range rate (``experiment.velocities_m_s``, the target's line-of-sight velocity) one run
of ``experiment.trials_per_point`` trials of ``sim.pulses`` pulses (the I/Q receiver: the envelope
detector discards the carrier's phase) keeps the per-pulse range spectra (tap ``presum_fft``),
maps each trial and takes its strongest cell: the Doppler estimate is that cell's Doppler (no
sub-bin interpolation), its RMSE over the trials is set beside the Doppler resolution
``1/(N*PRI)``, and the expected cell is the true Doppler folded into ``[-1/(2*PRI), 1/(2*PRI))``.
A laser linewidth (``impairments.laser_linewidth_hz``) shorter-lived than the map
(``coherence_time_s`` below ``N*PRI``) spreads the target over Doppler.

The same runs detect on the map (``receiver.cfar.method=ca``, ``receiver.cfar.doppler=true``:
:func:`~torchladar.range_doppler.rd_detections`): each trial's strongest detection matched to the
target gives a velocity estimate interpolated across the Doppler cells; its RMSE against the true
range rate (folded into the map) is set beside the velocity resolution ``lambda/(2*N*PRI)`` and the
Cramer-Rao bound of a complex tone's frequency over N pulses (Rife and Boorstyn 1974),
``var(f) >= 6/((2*pi*PRI)**2 * rho * N*(N**2 - 1))``, ``rho`` the per-pulse SNR of the target's bin,
``rho*N`` the coherently integrated output SNR of the target at rest (measured: a run at 0 m/s),
``sigma_v = lambda*sigma_f/2``. Beside them the map CFAR's detection probability and per-cell
false-alarm rate (design ``receiver.cfar.pfa``).
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path
from typing import Any

import pandas as pd
import torch

from torchladar.experiments._common import (Timer, derived, figure_wanted, finite, machine, noisy_simulator, pyplot,
                                           require_noise, save_figure, write_csv)
from torchladar.impairments import doppler_shift_hz
from torchladar.range_doppler import coherence_time_s, peak, range_doppler_map, unambiguous_velocity_m_s, velocity_m_s
from torchladar.units import ratio_to_db

NAME = "range_doppler"


def fold_hz(doppler_hz: float, pri_s: float) -> float:
    """A Doppler shift folded into the map's ``[-1/(2*PRI), 1/(2*PRI))``."""
    prf = 1 / pri_s
    return (doppler_hz + prf / 2) % prf - prf / 2


def velocity_crb_m_s(output_snr: float, pulses: int, pri_s: float, wavelength_m: float) -> float:
    """The Cramer-Rao bound on the range rate's standard deviation from N pulses of a target of
    coherently integrated output SNR ``output_snr = rho*N`` (ratio): ``lambda/2 * sigma_f``,
    ``sigma_f**2 = 6/((2*pi*PRI)**2 * rho * N*(N**2 - 1))`` [m/s]."""
    rho = output_snr / pulses
    return wavelength_m / 2 * math.sqrt(6 / ((2 * math.pi * pri_s) ** 2 * rho * pulses * (pulses**2 - 1)))


def one_velocity(cfg: Any, v_m_s: float, trials: int) -> tuple[dict[str, Any], torch.Tensor, torch.Tensor, Any]:
    c = derived(cfg, {"sim.trials": trials, "sim.taps": ["presum_fft"], "impairments.target_velocity_m_s": v_m_s,
                      "receiver.cfar.method": "ca", "receiver.cfar.doppler": True})
    sim = noisy_simulator(c)
    with tempfile.TemporaryDirectory() as tmp:
        out = sim.run(progress=False, detections_file=Path(tmp) / "detections.parquet")
        found = pd.read_parquet(Path(tmp) / "detections.parquet")
    s = c.system
    rd, axis = range_doppler_map(out.taps["presum_fft"], s.pri_s)
    m, k = peak(rd)
    f_true = doppler_shift_hz(v_m_s, s.wavelength_m)
    expected = fold_hz(f_true, s.pri_s)
    f_est = axis[m]
    step = float(axis[1] - axis[0])
    err = f_est - expected
    row = {"velocity_m_s": v_m_s, "doppler_true_hz": f_true, "doppler_folded_hz": expected,
           "aliased": abs(f_true - expected) > 1e-9 * max(1.0, abs(f_true)),
           "doppler_estimate_hz": float(f_est.mean()), "doppler_rmse_hz": float(err.square().mean().sqrt()),
           "doppler_resolution_hz": step, "velocity_estimate_m_s": float(velocity_m_s(f_est.mean(), s.wavelength_m)),
           "within_one_cell": float((err.abs() <= step * (1 + 1e-9)).double().mean()),
           "peak_to_mean_db": float(ratio_to_db(float(rd.amax((-2, -1)).mean() / rd.mean()))),
           "output_snr_db": out.results["output_snr_db"]}
    r = out.results
    mine = found[found.target == 0]
    best = mine.loc[mine.groupby("trial").power_db.idxmax()] if len(mine) else mine
    v_folded = float(velocity_m_s(expected, s.wavelength_m))
    err = best.velocity_m_s.to_numpy() - v_folded
    row.update({"velocity_folded_m_s": v_folded,
                "cfar_detection_probability": r["cfar_detection_probability"],
                "cfar_false_alarm_rate": r["cfar_false_alarm_rate"], "cfar_noise_cells": r["cfar_noise_cells"],
                "cfar_design_pfa": r["cfar_design_pfa"],
                "cfar_velocity_rmse_m_s": float(math.sqrt((err**2).mean())) if len(err) else math.nan,
                "cfar_velocity_bias_m_s": float(err.mean()) if len(err) else math.nan})
    return row, rd[0], axis, (out, found[found.trial == 0])


def run(cfg: Any, out_dir: Path | None, echo=print) -> dict[str, Any]:
    timer = Timer()
    require_noise(cfg)
    e, s = cfg.experiment, cfg.system
    velocities = [float(v) for v in (e.velocities_m_s or [0.0, 0.01, 0.05])]
    pulses = int(cfg.sim.pulses)
    rows, maps = [], []
    for v in velocities:
        row, rd0, axis, (out, found0) = one_velocity(cfg, v, int(e.trials_per_point))
        rows.append(row)
        maps.append((v, rd0, axis, out.range_axis_m, float(out.true_range_m[0]), found0))
    # the target at rest: its coherently integrated output SNR (rho*N) sets the Cramer-Rao bound
    rest = next((r for r in rows if r["velocity_m_s"] == 0.0), None)
    rest_snr_db = rest["output_snr_db"] if rest is not None else one_velocity(cfg, 0.0, int(e.trials_per_point))[0][
        "output_snr_db"]
    crb = velocity_crb_m_s(10 ** (rest_snr_db / 10), pulses, s.pri_s, s.wavelength_m)
    for row in rows:
        row["velocity_crb_m_s"] = crb
        echo(f"range_doppler: {row['velocity_m_s'] * 1e3:7.2f} mm/s: f_D {row['doppler_true_hz'] / 1e3:8.2f} kHz"
             + (f" (folds to {row['doppler_folded_hz'] / 1e3:.2f} kHz)" if row["aliased"] else "")
             + f", estimate {row['doppler_estimate_hz'] / 1e3:8.2f} kHz, RMSE {row['doppler_rmse_hz'] / 1e3:.2f} kHz"
             f" (cell {row['doppler_resolution_hz'] / 1e3:.2f} kHz), {100 * row['within_one_cell']:.0f} % within a cell")
        echo(f"range_doppler: {row['velocity_m_s'] * 1e3:7.2f} mm/s: map CFAR Pd {row['cfar_detection_probability']:.3f},"
             f" false alarms {row['cfar_false_alarm_rate']:.3g} per cell (design {row['cfar_design_pfa']:g}),"
             f" velocity RMSE {row['cfar_velocity_rmse_m_s'] * 1e6:.2f} um/s (CRB {crb * 1e6:.2f} um/s,"
             f" resolution {s.wavelength_m / (2 * pulses * s.pri_s) * 1e6:.0f} um/s)")
    files = [write_csv(out_dir, NAME, list(rows[0]), [list(r.values()) for r in rows])]
    if figure_wanted(cfg, out_dir):
        files.append(_figure(maps, s.wavelength_m, unambiguous_velocity_m_s(s.pri_s, s.wavelength_m), out_dir))
    return finite({"name": NAME, "rows": rows, "pulses": pulses, "pri_s": s.pri_s,
                   "rest_output_snr_db": rest_snr_db, "velocity_crb_m_s": crb,
                   "velocity_resolution_m_s": s.wavelength_m / (2 * pulses * s.pri_s),
                   "unambiguous_velocity_m_s": unambiguous_velocity_m_s(s.pri_s, s.wavelength_m),
                   "coherence_time_s": coherence_time_s(float(cfg.impairments.laser_linewidth_hz)),
                   "map_duration_s": pulses * s.pri_s,
                   "files": [f for f in files if f], "runtime_s": timer.elapsed_s, "machine": machine()})


def _figure(maps, wavelength_m: float, unambiguous: float, out_dir: Path) -> str:
    plt = pyplot()
    fig, axes = plt.subplots(1, len(maps), figsize=(4.2 * len(maps), 3.8), squeeze=False)
    for ax, (v, rd, axis, range_m, truth_m, found) in zip(axes[0], maps):
        _, k = peak(rd)
        near = slice(max(0, int(k) - 20), int(k) + 21)  # 20 range bins either side of the peak
        db = (10 * torch.log10(rd[:, near] / rd.mean())).clamp_min(-10)
        vel = velocity_m_s(axis, wavelength_m) * 1e3
        im = ax.pcolormesh((range_m[near] - truth_m).numpy(), vel.numpy(), db.numpy(), shading="nearest",
                           cmap="viridis")
        ax.set_xlabel("range - true range [m]")
        ax.set_ylabel("range rate [mm/s]")
        folded = abs(v) > unambiguous
        lo, hi = float(range_m[near][0] - truth_m), float(range_m[near][-1] - truth_m)
        shown = found[(found.range_m - truth_m >= lo) & (found.range_m - truth_m <= hi)]
        for target, marker, label in ((0, "o", "2-D CFAR: the target"), (-1, "x", "2-D CFAR: false alarm")):
            pick = shown[shown.target == target] if target == 0 else shown[shown.target != 0]
            style = {"facecolors": "none", "edgecolors": "red"} if target == 0 else {"color": "red"}
            ax.scatter(pick.range_m - truth_m, pick.velocity_m_s * 1e3, marker=marker, s=40, **style,
                       label=f"{label} ({len(pick)})")
        ax.legend(fontsize=7, loc="lower right")
        ax.set_title(f"target at {v * 1e3:g} mm/s (trial 0)" + (", aliased" if folded else ""), fontsize=9)
        fig.colorbar(im, ax=ax, label="dB re the map's mean")
    return save_figure(fig, out_dir, NAME)
