"""``batch_sweep``: a parameter grid swept inside ONE job, as per-trial parameters of one batch.

``python -m torchladar experiment=batch_sweep experiment.batch.lo_power_w=[5e-5,5e-4,5e-3] experiment.batch.nep_w_rthz=[2.4e-12,2.4e-11]``

The cartesian product of the non-empty lists of ``experiment.batch`` (``input_power_dbm``,
``lo_power_w``, ``nep_w_rthz``, ``modulation_index``) becomes ``points x experiment.trials_per_point`` trials
of one :class:`~torchladar.simulator.Simulator` run (``sim.trials`` is ignored): the chain, the
filters and the FFT plans are built once, and every chunk holds many points. Each point's
figures of merit are computed from its own trials exactly as a separate run's would be
(the output SNR of docs/conventions.md, range RMSE and bias, detection probability). Its noise comes from
different trial indices than a separate job's, so the two agree statistically, not bitwise.
Writes ``batch_sweep.csv`` and ``batch_sweep.png`` (output SNR against the first key, one line
per value of the second).
"""

from __future__ import annotations

import csv
import itertools
import math
from pathlib import Path

import torch

from torchladar.estimation import detect, output_snr
from torchladar.experiments._common import noisy_simulator, require_noise
from torchladar.units import dbm_to_watts


def grid(batch: dict) -> list[dict]:
    keys = list(batch)
    return [dict(zip(keys, combo)) for combo in itertools.product(*(batch[k] for k in keys))]


def run(cfg, out_dir: Path | None, echo=print) -> dict:
    require_noise(cfg)
    e = cfg.experiment
    batch = {k: list(v) for k, v in e.batch.items() if len(v)}
    points = grid(batch)
    if not points:
        raise ValueError("experiment.batch is empty: give at least one key with values")
    n = e.trials_per_point
    run_cfg = cfg.copy()
    run_cfg.sim.trials = n * len(points)
    rep = lambda key, default: torch.tensor([p.get(key, default) for p in points], dtype=torch.float64).repeat_interleave(n)  # noqa: E731
    base_dbm = cfg.scene.input_power_dbm
    if "input_power_dbm" in batch:
        power = rep("input_power_dbm", 0.0).apply_(lambda v: float(dbm_to_watts(v)))
    else:
        power = None  # the scene's (or the link budget's) power for every point
    params = {k: rep(k, 0.0) for k in ("lo_power_w", "nep_w_rthz", "modulation_index") if k in batch}
    sim = noisy_simulator(run_cfg, input_power_w=power, params=params)
    echo(sim.plan_text())
    out = sim.run()
    _, _, true_idx = sim.truth()
    rows = []
    for i, p in enumerate(points):
        sl = slice(i * n, (i + 1) * n)
        y, kt = out.spectrum[sl], true_idx[sl]
        err = out.range_estimates_m[sl] - out.true_range_m[sl]
        snr = output_snr(y, kt)
        rows.append({**p, "output_snr_db": snr["output_snr_db"], "output_snr_db_ci95": snr["output_snr_db_ci95"],
                     "range_rmse_m": float(err.pow(2).mean().sqrt()), "range_bias_m": float(err.mean()),
                     "detection_probability": float(detect(y, kt, cfg.receiver.detection_pfa).double().mean())})
    result = {"points": rows, "trials_per_point": n, "fidelity": out.results["fidelity"],
              "validity": out.results["validity"], "runtime_s": out.results["runtime_s"], "input_power_dbm": base_dbm}
    if out_dir is not None:
        _write(rows, list(batch), out_dir)
    for r in rows:
        echo("  " + ", ".join(f"{k}={r[k]:.4g}" for k in batch) + f": output SNR "
             + ("n/m" if r["output_snr_db"] is None else f"{r['output_snr_db']:.2f} dB")
             + f", Pd {r['detection_probability']:.2f}, RMSE {r['range_rmse_m']:.3g} m")
    return result


def _write(rows, keys, out_dir: Path) -> None:
    with open(out_dir / "batch_sweep.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=[k for k in rows[0] if k != "output_snr_db_ci95"])
        w.writeheader()
        w.writerows([{k: v for k, v in r.items() if k != "output_snr_db_ci95"} for r in rows])
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x_key = keys[0]
    by = keys[1] if len(keys) > 1 else None
    fig, ax = plt.subplots(figsize=(6.5, 4))
    groups = sorted({r[by] for r in rows}) if by else [None]
    for g in groups:
        sel = [r for r in rows if by is None or r[by] == g]
        ax.plot([r[x_key] for r in sel], [math.nan if r["output_snr_db"] is None else r["output_snr_db"] for r in sel],
                "o-", label=None if by is None else f"{by} = {g:g}")
    if x_key != "input_power_dbm":
        ax.set_xscale("log")
    ax.set_title(f"output SNR against {x_key}, swept inside one batch", fontsize=9)
    ax.set_xlabel(x_key)
    ax.set_ylabel("output SNR [dB]")
    ax.grid(alpha=0.3)
    if by:
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out_dir / "batch_sweep.png", dpi=110)
    plt.close(fig)
