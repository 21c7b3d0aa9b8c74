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
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import torch

from torchladar.experiments._common import Timer, derived, figure_wanted, finite, machine, pyplot, save_figure, write_csv
from torchladar.impairments import doppler_shift_hz
from torchladar.range_doppler import coherence_time_s, peak, range_doppler_map, unambiguous_velocity_m_s, velocity_m_s
from torchladar.simulator import Simulator
from torchladar.units import ratio_to_db

NAME = "range_doppler"


def fold_hz(doppler_hz: float, pri_s: float) -> float:
    """A Doppler shift folded into the map's ``[-1/(2*PRI), 1/(2*PRI))``."""
    prf = 1 / pri_s
    return (doppler_hz + prf / 2) % prf - prf / 2


def one_velocity(cfg: Any, v_m_s: float, trials: int) -> tuple[dict[str, Any], torch.Tensor, torch.Tensor, Any]:
    c = derived(cfg, {"sim.trials": trials, "sim.taps": ["presum_fft"], "impairments.target_velocity_m_s": v_m_s})
    sim = Simulator.from_config(c)
    out = sim.run(progress=False)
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
    return row, rd[0], axis, out


def run(cfg: Any, out_dir: Path | None, echo=print) -> dict[str, Any]:
    timer = Timer()
    e, s = cfg.experiment, cfg.system
    velocities = [float(v) for v in (e.velocities_m_s or [0.0, 0.01, 0.05])]
    rows, maps = [], []
    for v in velocities:
        row, rd0, axis, out = one_velocity(cfg, v, int(e.trials_per_point))
        rows.append(row)
        maps.append((v, rd0, axis, out.range_axis_m, float(out.true_range_m[0])))
        echo(f"range_doppler: {v * 1e3:7.2f} mm/s: f_D {row['doppler_true_hz'] / 1e3:8.2f} kHz"
             + (f" (folds to {row['doppler_folded_hz'] / 1e3:.2f} kHz)" if row["aliased"] else "")
             + f", estimate {row['doppler_estimate_hz'] / 1e3:8.2f} kHz, RMSE {row['doppler_rmse_hz'] / 1e3:.2f} kHz"
             f" (cell {row['doppler_resolution_hz'] / 1e3:.2f} kHz), {100 * row['within_one_cell']:.0f} % within a cell")
    files = [write_csv(out_dir, NAME, list(rows[0]), [list(r.values()) for r in rows])]
    if figure_wanted(cfg, out_dir):
        files.append(_figure(maps, s.wavelength_m, unambiguous_velocity_m_s(s.pri_s, s.wavelength_m), out_dir))
    pulses = int(cfg.sim.pulses)
    return finite({"name": NAME, "rows": rows, "pulses": pulses, "pri_s": s.pri_s,
                   "velocity_resolution_m_s": s.wavelength_m / (2 * pulses * s.pri_s),
                   "unambiguous_velocity_m_s": unambiguous_velocity_m_s(s.pri_s, s.wavelength_m),
                   "coherence_time_s": coherence_time_s(float(cfg.impairments.laser_linewidth_hz)),
                   "map_duration_s": pulses * s.pri_s,
                   "files": [f for f in files if f], "runtime_s": timer.elapsed_s, "machine": machine()})


def _figure(maps, wavelength_m: float, unambiguous: float, out_dir: Path) -> str:
    plt = pyplot()
    fig, axes = plt.subplots(1, len(maps), figsize=(4.2 * len(maps), 3.8), squeeze=False)
    for ax, (v, rd, axis, range_m, truth_m) in zip(axes[0], maps):
        _, k = peak(rd)
        near = slice(max(0, int(k) - 20), int(k) + 21)  # 20 range bins either side of the peak
        db = (10 * torch.log10(rd[:, near] / rd.mean())).clamp_min(-10)
        vel = velocity_m_s(axis, wavelength_m) * 1e3
        im = ax.pcolormesh((range_m[near] - truth_m).numpy(), vel.numpy(), db.numpy(), shading="nearest",
                           cmap="viridis")
        ax.set_xlabel("range - true range [m]")
        ax.set_ylabel("range rate [mm/s]")
        folded = abs(v) > unambiguous
        ax.set_title(f"target at {v * 1e3:g} mm/s (trial 0)" + (", aliased" if folded else ""), fontsize=9)
        fig.colorbar(im, ax=ax, label="dB re the map's mean")
    return save_figure(fig, out_dir, NAME)
