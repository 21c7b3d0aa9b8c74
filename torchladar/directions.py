"""The chirp directions of a run: one level per direction, and what the up/down pair estimates.

``system.chirp_direction`` = ``up`` or ``down``: one level transmits every pulse. ``up_down``:
up chirps on the even pulses and down chirps on the odd ones, each direction a level of its own,
integrated on its own. For the I/Q receiver the up chirps' beat is ``f_R + f_D`` and the down
chirps' (mirrored) ``f_R - f_D``, so the mean of the two range estimates is free of the
range-Doppler coupling and half their difference, times ``2|k|/c``, estimates ``f_D``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import torch

from torchladar.levels.base import Level


@dataclass
class Direction:
    """One chirp direction: the level that computes it and the run's pulses it transmits."""

    level: Level
    pulses: range


def make_directions(level: Level, make_down) -> list[Direction]:
    """``[up or down]``, or for ``up_down`` ``[up, down]`` (``make_down()`` builds the down level)."""
    directions = [Direction(level, level.setup.direction_pulses)]
    if level.setup.system.chirp_direction == "up_down":
        down = make_down()
        directions.append(Direction(down, down.setup.direction_pulses))
    return directions


def plan_row(directions: list[Direction]) -> dict[str, Any]:
    """The plan's first row for an up/down pair."""
    up, down = (d.pulses for d in directions)
    return dict(stage="chirp_directions", domain="-", rate_hz=0.0, shape=[len(up), len(down)], dtype="-",
                note=f"up chirps on pulses 0, 2, .. ({len(up)}), down chirps on 1, 3, .. ({len(down)}): the stages "
                     "below run once per direction, each integrated on its own")


def combined_estimate(estimates: list[torch.Tensor]) -> torch.Tensor:
    """The range estimate of the run: one direction's, or the mean of the pair's (Doppler-free)."""
    return estimates[0] if len(estimates) == 1 else 0.5 * (estimates[0] + estimates[1])


def up_down_results(down: dict[str, Any], bias_up_m: float, bias_down_m: float, doppler, doppler_sq,
                    setup) -> dict[str, Any]:
    """The down chirps' SNR and detection (``down``), each direction's (Doppler-coupled) range
    bias, and the Doppler estimate ``f_D = |k|*(R_up - R_down)/c`` (I/Q only: the envelope
    detector discards the IF carrier, so its beat carries no Doppler and the key is ``None``);
    ``doppler`` and ``doppler_sq``: the running moments of ``f_D`` and of its squared error."""
    res = {f"{key}_down": down[key] for key in ("output_snr", "output_snr_db", "output_snr_db_ci95",
                                                 "detection_probability", "detection_probability_ci95")}
    res["range_bias_up_m"] = bias_up_m
    res["range_bias_down_m"] = bias_down_m
    res["doppler_true_hz"] = setup.target_doppler_hz(0)  # the first target's (the run's for one target)
    if doppler.count:
        res["doppler_estimate_hz"] = doppler.mean
        res["doppler_rmse_hz"] = math.sqrt(doppler_sq.mean)
        res["range_rate_estimate_m_s"] = -doppler.mean * setup.system.wavelength_m / 2
    else:
        res["doppler_estimate_hz"] = res["doppler_rmse_hz"] = res["range_rate_estimate_m_s"] = None
    return res
