"""Range accuracy against output SNR for each estimator, with the Cramer-Rao bound and the
thesis's eq. 3-1 (sections 3.2 and 4.4): where the estimators reach the bound, and the
threshold region below which outliers (a noise peak taken for the target) take over.

One batched run per receiver: ``experiment.trials_per_point`` trials at each of a grid of
input powers (a per-trial power tensor), each trial with its own true range, uniform over one
range bin around the bin nearest ``scene.range_m`` (so every sub-bin offset occurs, as for
real targets). All estimators (``experiment.estimators``) are applied to the same integrated
spectra (:func:`torchladar.estimation.estimate_range_m`), so they see the same noise.

* iq: the grid is set from ``experiment.snrs_db``, the output SNRs wanted, through the
  linear receiver's closed relation (the noise-free spectrum's energy at a reference power
  and the noise level of a noise-only run).
* envelope: ``experiment.input_powers_dbm`` (its output SNR is not linear in the power).

The SNR axis is the output SNR of a bin-centred target, ``E/N``: the tone's energy in the
range window (``sum_k |Y_k|**2``, Parseval) over the mean noise per bin, which is what the
bound depends on (the output SNR of docs/conventions.md at the nearest bin is that times the scalloping loss
of each trial's offset). iq: E from the noise-free spectrum (exact); envelope: measured, the
mean energy within 8 bins of the true bin minus the noise there (it includes the rectifier's
small-signal suppression). CRLB: :func:`torchladar.estimation.crlb_range_m` divided by the
fraction of the pulse the delayed chirp overlaps (the tone lasts ``T - dtau``). Eq. 3-1:
:func:`torchladar.budget.range_accuracy_m` at the same SNR. An outlier is an error larger
than one range resolution cell.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import torch

from torchladar.budget import range_accuracy_m
from torchladar.constants import SPEED_OF_LIGHT_M_S
from torchladar.estimation import ESTIMATORS, crlb_range_m, estimate_range_m
from torchladar.experiments._common import (NOISE_FREE, Timer, db, derived, figure_wanted, finite, machine,
                                             noisy_simulator, pyplot, require_noise, save_figure, write_csv)
from torchladar.rng import trial_seed
from torchladar.simulator import Simulator
from torchladar.units import db_to_ratio, dbm_to_watts, watts_to_dbm
from torchladar.waveform import chirp_rate_hz_s

NAME = "range_accuracy"
DEFAULT_SNRS_DB = [-5.0 + 2.5 * i for i in range(17)]
DEFAULT_ENVELOPE_DBM = [-84.0 + 2.0 * i for i in range(15)]
ABOVE_THRESHOLD_DB = 15.0  # the points used for the RMSE/CRLB ratio: SNR >= this and no outliers
OUTLIER_STREAM = 7  # the rng stream of the random sub-bin offsets


def _setup(cfg: Any, detector: str):
    c = derived(cfg, {"receiver.detector": detector})
    s = c.system
    k = chirp_rate_hz_s(s)
    resolution = SPEED_OF_LIGHT_M_S / (2 * s.chirp_bandwidth_hz)
    k0 = round(2 * k * (c.scene.range_m - c.scene.gate_m) / SPEED_OF_LIGHT_M_S * s.pulse_length_s)
    centre = c.scene.gate_m + k0 * resolution  # a bin centre
    return c, resolution, centre


def _energy_and_noise(c: Any, centre: float, p_ref_w: float, trials: int) -> tuple[float, float]:
    """Tone energy (sum over the window of |Y|^2, noise-free, bin-centred) at ``p_ref_w`` and
    the mean noise per bin (noise-only run)."""
    quiet = derived(c, {**NOISE_FREE, "sim.trials": 1})
    y = Simulator.from_config(quiet, range_m=centre, input_power_w=p_ref_w).run(progress=False).spectrum
    energy = float((y[0].abs() ** 2).sum())
    noisy = derived(c, {"sim.trials": trials})
    yn = noisy_simulator(noisy, range_m=centre, input_power_w=0.0).run(progress=False).spectrum
    return energy, float((yn.abs() ** 2).mean())


def run_receiver(cfg: Any, detector: str, estimators: list[str], trials: int, echo) -> dict[str, Any]:
    c, resolution, centre = _setup(cfg, detector)
    s = c.system
    e = cfg.experiment
    p_ref = 1e-12
    energy_ref, noise_ref = _energy_and_noise(c, centre, p_ref, max(16, trials // 4))
    if detector == "iq":
        snrs = [float(v) for v in (e.snrs_db or DEFAULT_SNRS_DB)]
        powers_w = [p_ref * db_to_ratio(v) * noise_ref / energy_ref for v in snrs]
    else:
        powers_w = [dbm_to_watts(p) for p in (e.input_powers_dbm or DEFAULT_ENVELOPE_DBM)]
    n_pts = len(powers_w)
    gen = torch.Generator().manual_seed(trial_seed(int(c.sim.seed), 0, OUTLIER_STREAM))
    offsets = torch.rand(n_pts * trials, generator=gen, dtype=torch.float64) - 0.5
    ranges = centre + offsets * resolution
    p = torch.tensor(powers_w, dtype=torch.float64).repeat_interleave(trials)
    run_cfg = derived(c, {"sim.trials": n_pts * trials})
    sim = noisy_simulator(run_cfg, range_m=ranges, input_power_w=p)
    out = sim.run(progress=False)
    Y = out.spectrum
    su = sim.setup
    _, _, true_idx = sim.truth()
    dtau = 2 * (centre - c.scene.gate_m) / SPEED_OF_LIGHT_M_S
    overlap = 1 - dtau / s.pulse_length_s
    power = (Y.abs() ** 2).to(torch.float64)
    K = power.shape[-1]
    idx = torch.arange(K)
    dist = (idx.unsqueeze(0) - true_idx.unsqueeze(-1)).abs()
    points = []
    # per power group: the zoom estimator's Dirichlet interpolation holds (trials, 33, K) complex128
    est = {m: torch.cat([estimate_range_m(Y[i * trials:(i + 1) * trials], su.window_bins.start, 1 / s.pulse_length_s,
                                          su.chirp_rate_hz_s, c.scene.gate_m, m, sim.level.dft_length, su.range_window)
                         for i in range(n_pts)]) for m in estimators}
    errors = {m: v - out.true_range_m for m, v in est.items()}
    for i in range(n_pts):
        sl = slice(i * trials, (i + 1) * trials)
        pw = power[sl]
        far = dist[sl] > 8
        noise = float(pw[far].mean())
        near_energy = float((pw * (~far)).sum(-1).mean()) - float((~far).sum(-1).double().mean()) * noise
        measured = near_energy / noise
        exact = energy_ref * powers_w[i] / p_ref / noise if detector == "iq" else None
        snr = exact if exact is not None else measured
        bound = float(crlb_range_m(snr, resolution)) / overlap if snr > 0 else None
        eq31 = float(range_accuracy_m(s.chirp_bandwidth_hz, snr)) if snr > 0 else None
        per = {}
        for m in estimators:
            err = errors[m][sl]
            mse = float((err**2).mean())
            se_mse = float((err**2).std()) / math.sqrt(trials)
            per[m] = {"rmse_m": math.sqrt(mse), "rmse_se_m": se_mse / (2 * math.sqrt(mse)) if mse > 0 else 0.0,
                      "bias_m": float(err.mean()), "median_abs_m": float(err.abs().median()),
                      "outlier_fraction": float((err.abs() > resolution).double().mean()),
                      "rmse_over_crlb": math.sqrt(mse) / bound if bound else None}
        points.append({"input_power_dbm": watts_to_dbm(powers_w[i]), "snr_db": db(snr),
                       "snr_measured_db": db(measured), "snr_exact_db": db(exact) if exact else None,
                       "crlb_m": bound, "eq31_m": eq31, "estimators": per})
    # threshold and the ratio above it
    summary = {}
    for m in estimators:
        bad = [pt["snr_db"] for pt in points if pt["snr_db"] is not None and pt["estimators"][m]["outlier_fraction"] > 0.01]
        threshold = max(bad) if bad else None
        use = [pt for pt in points if pt["snr_db"] is not None and pt["snr_db"] >= ABOVE_THRESHOLD_DB
               and pt["estimators"][m]["outlier_fraction"] == 0 and pt["crlb_m"]]
        if use:
            r2 = [(pt["estimators"][m]["rmse_m"] / pt["crlb_m"]) ** 2 for pt in use]
            se2 = [2 * pt["estimators"][m]["rmse_se_m"] * pt["estimators"][m]["rmse_m"] / pt["crlb_m"] ** 2 for pt in use]
            mean_r2 = sum(r2) / len(r2)
            se_r2 = math.sqrt(sum(x * x for x in se2)) / len(se2)
            ratio, ratio_se = math.sqrt(mean_r2), se_r2 / (2 * math.sqrt(mean_r2))
            worst = max(math.sqrt(x) for x in r2)
        else:
            ratio = ratio_se = worst = None
        summary[m] = {"threshold_snr_db": threshold, "rmse_over_crlb": ratio, "rmse_over_crlb_se": ratio_se,
                      "rmse_over_crlb_worst": worst, "points_used": len(use)}
    floor = _deterministic_error(c, centre, resolution, estimators)
    best = min((m for m in estimators if summary[m]["rmse_over_crlb"] is not None),
               key=lambda m: summary[m]["rmse_over_crlb"], default=None)
    echo(f"range_accuracy: {detector}: " + ", ".join(
        f"{m} RMSE/CRLB {summary[m]['rmse_over_crlb']:.3f}" if summary[m]["rmse_over_crlb"] is not None else f"{m} -"
        for m in estimators) + f" (above {ABOVE_THRESHOLD_DB:g} dB); {out.results['runtime_s']:.1f} s")
    return {"detector": detector, "fidelity": out.results["fidelity"], "trials_per_point": trials,
            "range_resolution_m": resolution, "bin_centre_range_m": centre, "overlap_fraction": overlap,
            "window_bins": K,
            "reference": {"energy_a2": energy_ref, "noise_per_bin_a2": noise_ref, "power_w": p_ref},
            "points": points, "summary": summary, "best_estimator": best, "noise_free_error_m": floor,
            "runtime_s": out.results["runtime_s"]}


def _deterministic_error(c: Any, centre: float, resolution: float, estimators: list[str], offsets: int = 21
                         ) -> dict[str, dict[str, float]]:
    """Noise-free range error of each estimator over sub-bin offsets -0.5..0.5 bin: the floor
    its RMSE cannot go below (RMS and largest)."""
    quiet = derived(c, {**NOISE_FREE, "sim.trials": offsets})
    off = torch.linspace(-0.5, 0.5, offsets, dtype=torch.float64)
    sim = Simulator.from_config(quiet, range_m=centre + off * resolution, input_power_w=1e-11)
    out = sim.run(progress=False)
    su, s = sim.setup, c.system
    result = {}
    for m in estimators:
        err = estimate_range_m(out.spectrum, su.window_bins.start, 1 / s.pulse_length_s, su.chirp_rate_hz_s,
                               c.scene.gate_m, m, sim.level.dft_length, su.range_window) - out.true_range_m
        result[m] = {"rms_m": float(err.pow(2).mean().sqrt()), "max_m": float(err.abs().max())}
    return result


def run(cfg: Any, out_dir: Path | None, echo=print) -> dict[str, Any]:
    timer = Timer()
    require_noise(cfg)
    e = cfg.experiment
    estimators = list(e.estimators or ESTIMATORS)
    trials = int(e.trials_per_point)
    results = {det: run_receiver(cfg, det, estimators, trials, echo) for det in e.receivers}
    header = ["detector", "input_power_dbm", "snr_db", "crlb_m", "eq31_m"]
    for m in estimators:
        header += [f"{m}_rmse_m", f"{m}_bias_m", f"{m}_outlier_fraction"]
    rows = []
    for det, r in results.items():
        for pt in r["points"]:
            line = [det, pt["input_power_dbm"], pt["snr_db"], pt["crlb_m"], pt["eq31_m"]]
            for m in estimators:
                q = pt["estimators"][m]
                line += [q["rmse_m"], q["bias_m"], q["outlier_fraction"]]
            rows.append(line)
    csv_name = write_csv(out_dir, NAME, header, rows)
    fig_name = _figure(results, estimators, out_dir) if figure_wanted(cfg, out_dir) else None
    target = {det: {"best": r["best_estimator"],
                    "ratio": r["summary"][r["best_estimator"]]["rmse_over_crlb"] if r["best_estimator"] else None,
                    "within_10_percent": (r["summary"][r["best_estimator"]]["rmse_over_crlb"] <= 1.10)
                    if r["best_estimator"] else None}
              for det, r in results.items()}
    return finite({"name": NAME, "thesis": "eq. 3-1 (section 3.2), section 4.4", "estimators": estimators,
                   "above_threshold_db": ABOVE_THRESHOLD_DB, "receivers": results, "target": target,
                   "csv": csv_name, "figure": fig_name, "runtime_s": timer.elapsed_s, "machine": machine()})


def _figure(results, estimators, out_dir) -> str:
    plt = pyplot()
    fig, axes = plt.subplots(1, len(results), figsize=(6.5 * len(results), 5), squeeze=False)
    colours = dict(zip(ESTIMATORS, ("tab:blue", "tab:orange", "tab:green", "tab:red")))
    for ax, (det, r) in zip(axes.flat, results.items()):
        pts = sorted((p for p in r["points"] if p["snr_db"] is not None), key=lambda p: p["snr_db"])
        x = [p["snr_db"] for p in pts]
        for m in estimators:
            ax.plot(x, [p["estimators"][m]["rmse_m"] for p in pts], "o-", ms=3.5, lw=1, color=colours.get(m),
                    label=f"{m} RMSE")
        ax.plot(x, [p["crlb_m"] for p in pts], "k-", lw=1.6, label="CRLB (Rife & Boorstyn, overlap-corrected)")
        ax.plot(x, [p["eq31_m"] for p in pts], "k--", lw=1.2, label="thesis eq. 3-1: c/(2B sqrt(2 SNR))")
        ax.axhline(r["range_resolution_m"], color="grey", lw=0.8, ls=":", label="range resolution c/(2B)")
        th = [r["summary"][m]["threshold_snr_db"] for m in estimators if r["summary"][m]["threshold_snr_db"] is not None]
        if th:
            ax.axvspan(min(x), max(th), color="grey", alpha=0.12, label="threshold region (outliers > 1 %)")
        ax.set_yscale("log")
        ax.set_xlabel("output SNR of a bin-centred target, E/N [dB]")
        ax.set_ylabel("range RMSE [m]")
        ax.set_title(f"{det} receiver ({r['fidelity']}, {r['trials_per_point']} trials per point, "
                     "random sub-bin offsets)", fontsize=9)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    return save_figure(fig, out_dir, NAME)
