"""What a run returns to Hydra: the objective that a sweeper (Optuna, Nevergrad, Ax) optimises.

``sim.objective`` names one number of the run's ``results.json``, or a list of them for a
multi-objective sweeper: a dotted key (``simulation.detection_probability``,
``budget.snr_final_db``, ``config.system.lo_power_w``) or a bare ``simulation`` key
(``output_snr_db``). ``sim.objective_target`` turns a single objective into the distance
``|value - target|`` to minimise (the LO power at which Pd reaches 0.9, say). A key that is not
there, or a value that is not a finite number (an output SNR that is not measurable), is NaN,
which the sweepers count as a failed trial rather than a result. The keys are checked before
the run (:func:`torchladar.validation.validate_objective`).
"""

from __future__ import annotations

import math
from typing import Any

#: the results blocks a key may start with; any other key is a ``simulation`` key
BLOCKS = ("simulation", "budget", "config", "experiment")


def lookup(results: dict[str, Any], key: str) -> float:
    """The number at ``key`` in ``results`` (NaN if it is missing or not a finite number)."""
    path = key.split(".")
    node: Any = results if path[0] in BLOCKS else results.get("simulation", {})
    for part in path:
        if not isinstance(node, dict) or part not in node:
            return math.nan
        node = node[part]
    if isinstance(node, bool) or not isinstance(node, (int, float)):
        return math.nan
    return float(node) if math.isfinite(node) else math.nan


def objective(results: dict[str, Any], keys: Any, target: float | None = None) -> float | list[float] | None:
    """The run's objective (see the module docstring); None when ``sim.objective`` is null."""
    if keys is None:
        return None
    if isinstance(keys, str):
        value = lookup(results, keys)
        return value if target is None else abs(value - target)
    return [lookup(results, str(k)) for k in keys]
