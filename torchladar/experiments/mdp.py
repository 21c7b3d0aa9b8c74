"""Minimum detectable power: the input power at which Pd reaches ``pd_target`` at a per-cell
false-alarm probability ``pfa`` (defaults 0.9 and 1e-4).

The thesis calls a return detectable when it is "still visible"; torchladar makes that a
number. The input powers of a grid share one ensemble of trials, ordered power by power (each
power runs as a scalar scene over its slice of the trial indices, so every trial keeps the
noise stream it would have in one batched run); each trial's detection is the simple threshold of
:func:`torchladar.estimation.detect` (peak within one bin of the true beat and above
``-ln(Pfa)`` times the trial's own noise level). The Pd curve, made monotone by a
least-squares (isotonic) fit, is interpolated linearly in dBm between the two grid powers that
bracket ``pd_target``; the uncertainty is where the monotone envelopes of the Wilson 95 % band
of Pd cross the target. A coarse pass (3 dB steps) finds the bracket, a fine pass
(0.5 dB) refines it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from torchladar.detection import wilson_interval
from torchladar.estimation import detect
from torchladar.units import dbm_to_watts


@dataclass
class MdpResult:
    power_dbm: float | None  # None: the target Pd is not crossed on the grid
    power_dbm_low: float | None
    power_dbm_high: float | None
    grid_dbm: list[float]
    pd: list[float]
    pd_low: list[float]
    pd_high: list[float]

    @property
    def power_pw(self) -> float | None:
        return None if self.power_dbm is None else float(dbm_to_watts(self.power_dbm)) * 1e12

    def as_dict(self) -> dict:
        return {"mdp_dbm": self.power_dbm, "mdp_dbm_ci95": [self.power_dbm_low, self.power_dbm_high],
                "mdp_pw": self.power_pw, "grid_dbm": self.grid_dbm, "pd": self.pd,
                "pd_ci95": [list(x) for x in zip(self.pd_low, self.pd_high)]}


def detection_curve(cfg, powers_dbm: list[float], trials_per_power: int) -> tuple[list, list, list]:
    """Pd and its Wilson interval at each power.

    The trials are those of one batched run over all powers, ordered power by power (trial
    ``j`` of power ``i`` is trial ``i*n + j``, with that trial's noise stream), but each power
    runs as its own scalar scene: a level computes the deterministic signal once per scene, and
    once per *trial* when the power is a per-trial tensor, which costs 2-4x the whole run at
    baseband. Same noise, same detections, a fraction of the time.
    """
    from torchladar.experiments._common import noisy_simulator, require_noise

    require_noise(cfg)  # a detection count of budget's noise-free spectrum is always 1
    n = trials_per_power
    run_cfg = cfg.copy()
    run_cfg.sim.trials = n * len(powers_dbm)
    pfa = run_cfg.receiver.detection_pfa
    counts = []
    for i, p in enumerate(powers_dbm):
        sim = noisy_simulator(run_cfg, input_power_w=float(dbm_to_watts(p)))
        _, _, true_idx = sim.truth()
        if sim.noise_free:  # no noise streams to share: run it whole
            hits = detect(sim.run(progress=False).spectrum[:n], true_idx[:n], pfa)
            counts.append(int(hits.sum()))
            continue
        chunk, first, hits = sim.chunk_trials(), i * n, 0
        with torch.no_grad():
            for a in range(first, first + n, chunk):
                y, _ = sim.run_chunk(range(a, min(a + chunk, first + n)))
                hits += int(detect(y.cpu(), true_idx[:1], pfa).sum())
        counts.append(hits)
    pd = [c / n for c in counts]
    ci = [wilson_interval(c, n) for c in counts]
    return pd, [c[0] for c in ci], [c[1] for c in ci]


def _crossing(grid, values, target) -> float | None:
    for i in range(len(grid) - 1):
        a, b = values[i], values[i + 1]
        if (a - target) * (b - target) <= 0 and a != b:
            return grid[i] + (target - a) * (grid[i + 1] - grid[i]) / (b - a)
    return None


def minimum_detectable_power(cfg, start_dbm: float, stop_dbm: float, trials_per_power: int = 64,
                             pd_target: float = 0.9, coarse_db: float = 3.0, fine_db: float = 0.5) -> MdpResult:
    """Search [start, stop] dBm for the power where Pd = ``pd_target`` (Pd rises with power)."""
    coarse = [start_dbm + i * coarse_db for i in range(int(math.floor((stop_dbm - start_dbm) / coarse_db)) + 1)]
    pd, _, _ = detection_curve(cfg, coarse, max(16, trials_per_power // 4))
    rough = _crossing(coarse, pd, pd_target)
    if rough is None:
        lo_, hi_ = (coarse[-1], coarse[-1] + 2 * coarse_db) if pd[-1] < pd_target else (coarse[0] - 2 * coarse_db, coarse[0])
    else:
        lo_, hi_ = rough - 1.5 * coarse_db, rough + 1.5 * coarse_db
    grid = [lo_ + i * fine_db for i in range(int(round((hi_ - lo_) / fine_db)) + 1)]
    pd, pd_lo, pd_hi = detection_curve(cfg, grid, trials_per_power)
    # Pd is monotone in power; the estimates are not. The estimate uses the least-squares
    # monotone fit (a running maximum of noisy estimates is biased up, so its crossing is
    # biased to low power); the interval uses the conservative monotone envelopes of the
    # Wilson bounds: the running maximum of the upper bound (it crosses first) and the
    # running minimum from the right of the lower bound (it crosses last).
    est = _crossing(grid, _isotonic(pd), pd_target)
    upper = _crossing(grid, [max(pd_hi[: i + 1]) for i in range(len(pd_hi))], pd_target)
    lower = _crossing(grid, [min(pd_lo[i:]) for i in range(len(pd_lo))], pd_target)
    return MdpResult(est, upper, lower, grid, pd, pd_lo, pd_hi)


def _isotonic(values: list[float]) -> list[float]:
    """Non-decreasing least-squares fit (``scipy.optimize.isotonic_regression``, equal weights)."""
    from scipy.optimize import isotonic_regression  # noqa: PLC0415

    return isotonic_regression(values).x.tolist()
