"""What a run returns to Hydra: the objective that a sweeper (Optuna, Nevergrad, Ax) optimises.

``sim.objective`` names one number of the run's ``results.json``, or a list of them for a
multi-objective sweeper: a dotted key (``simulation.detection_probability``,
``budget.snr_final_db``, ``config.system.lo_power_w``) or a bare ``simulation`` key
(``output_snr_db``). ``sim.objective_target`` turns a single objective into the distance
``|value - target|`` to minimise (the LO power at which Pd reaches 0.9, say). A key that is not
there, or a value that is not a finite number (an output SNR that is not measurable), is NaN,
which the sweepers count as a failed trial rather than a result. The keys are checked before
the run (:func:`torchladar.validation.validate_objective`, then :func:`check_keys`): a key that no
``results.json`` can hold is refused with the nearest one. A ``simulation`` key is one of
:data:`SIMULATION_KEYS` (those of some run: the CFAR, up_down and several-target keys are
accepted whatever the run's receiver; any key under ``validity``, whose keys are each level's
own), a ``budget`` key a field of the link budget, a ``config`` key one of the composed config;
``experiment`` keys, which each experiment names itself, are not checked.
"""

from __future__ import annotations

import difflib
import math
import numbers
from typing import Any

#: the results blocks a key may start with; any other key is a ``simulation`` key
BLOCKS = ("simulation", "budget", "config", "experiment")

#: one chirp direction's figures; with ``system.chirp_direction=up_down`` the down chirps' too, as ``<key>_down``
_DIRECTION = ("output_snr", "output_snr_db", "output_snr_db_ci95", "detection_probability",
              "detection_probability_ci95")
#: ``receiver.cfar``'s figures (with ``up_down`` also ``<key>_down``; the ``all_targets`` and
#: ``per_target`` ones with several targets)
_CFAR = ("cfar_design_pfa", "cfar_detection_probability", "cfar_detection_probability_ci95", "cfar_false_alarms",
         "cfar_noise_cells", "cfar_false_alarm_rate", "cfar_false_alarm_rate_ci95", "cfar_detections_per_trial",
         "cfar_detection_probability_per_target", "cfar_all_targets_probability", "cfar_all_targets_probability_ci95")
#: every key the ``simulation`` block of results.json can hold (docs/conventions.md, "results.json"),
#: dicts flattened to dotted keys (but :data:`OPEN_SIMULATION_KEYS`): :func:`torchladar.readout.run_facts`,
#: the read-out's figures (:mod:`torchladar.readout`, :mod:`torchladar.directions`,
#: :mod:`torchladar.levels.closed_form`) and :class:`torchladar.simulator.Simulator`'s.
#: tests/test_objective.py checks it against the keys of real runs, both ways.
SIMULATION_KEYS = frozenset((
    # what ran, and the scene (run_facts)
    "fidelity", "fidelity_requested", "fidelity_reason", "detector", "chirp_direction", "trials", "pulses", "dtype",
    "device", "seed", "input_power_w", "input_power_dbm", "beat_frequency_hz", "range_resolution_m", "detection_pfa",
    "noise_psd_a2_hz", "photodiode_cnr_db", "integration", "detection_threshold", "runtime_s",
    "runtime_per_pulse_s", "resumed_chunks", "corrupt_chunks_recomputed", "stages", "targets",
    *(f"noise_psd_terms_a2_hz.{k}" for k in ("thermal", "lo_shot", "signal_dark_shot", "rf_amplifier", "lo_rin")),
    "per_trial_file", "detections_file",
    # the figures of merit
    "signal_power", "noise_power", *_DIRECTION, "range_rmse_m", "range_bias_m", "range_std_m",
    *_CFAR, *(f"{k}_down" for k in _DIRECTION + _CFAR),
    "range_bias_up_m", "range_bias_down_m", "doppler_true_hz", "doppler_estimate_hz", "doppler_rmse_hz",
    "range_rate_estimate_m_s",
))
#: ``simulation`` dicts whose keys are each level's own (``validity``: how exact the level is,
#: :func:`torchladar.levels.auto.validity` and the levels'): any key under them is accepted
OPEN_SIMULATION_KEYS = ("validity",)


def lookup(results: dict[str, Any], key: str) -> float:
    """The number at ``key`` in ``results`` (NaN if it is missing or not a finite number)."""
    path = key.split(".")
    node: Any = results if path[0] in BLOCKS else results.get("simulation", {})
    for part in path:
        if not isinstance(node, dict) or part not in node:
            return math.nan
        node = node[part]
    if isinstance(node, bool) or not isinstance(node, numbers.Real):  # NumPy's scalars are Reals too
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


def budget_keys() -> list[str]:
    """The ``budget`` keys of results.json: the link budget's fields (:meth:`LinkBudget.results`)."""
    from dataclasses import fields  # noqa: PLC0415

    from torchladar.link_budget import LinkBudget  # noqa: PLC0415 - the library, not imported with this module

    return [f.name for f in fields(LinkBudget)]


def _children(node: Any) -> list[str] | None:
    """The keys under a config node (a DictConfig, a dict, a config dataclass); None for a leaf."""
    from dataclasses import fields, is_dataclass  # noqa: PLC0415
    from types import SimpleNamespace  # noqa: PLC0415

    if hasattr(node, "keys"):
        return [str(k) for k in node.keys()]
    if is_dataclass(node) and not isinstance(node, type):
        return [f.name for f in fields(node)]
    return list(vars(node)) if isinstance(node, SimpleNamespace) else None


def unknown_key(key: str, cfg: Any = None) -> str | None:
    """Why ``key`` cannot be a key of the run's results.json (with the nearest key that can), or
    None if it can. ``cfg``: the composed config, for the ``config`` keys (unchecked without it)."""
    head, _, rest = key.partition(".")
    if head == "experiment":
        return None  # each experiment names its results itself (torchladar/experiments/)
    if head == "config":
        if cfg is None or not rest:
            return None if rest else "the config block is not a number; name a key in it (config.system.lo_power_w)"
        node, path = cfg, []
        for part in rest.split("."):
            known = _children(node)
            if known is None or part not in known:
                where = "config." + ".".join(path) if path else "config"
                hint = difflib.get_close_matches(part, known or [], n=1)
                return (f"not a key of results.json: {where} has no {part!r}"
                        + (f"; did you mean {'.'.join([where, hint[0]])!r}?" if hint else ""))
            node = node[part] if hasattr(node, "keys") else getattr(node, part)
            path.append(part)
        return None
    if head == "budget":
        prefix, known, what = "budget.", budget_keys(), "the link budget has no such key"
    else:  # a simulation key, with its block or bare
        prefix = "simulation." if head == "simulation" else ""
        known, what = sorted(SIMULATION_KEYS), "no run's simulation block holds it"
        parts = key[len(prefix):].split(".")
        if len(parts) > 1 and parts[0] in OPEN_SIMULATION_KEYS:
            return None
    if key[len(prefix):] in known:
        return None
    hint = difflib.get_close_matches(key, [prefix + k for k in known], n=1)
    return f"not a key of results.json: {what}" + (f"; did you mean {hint[0]!r}?" if hint else "")


def check_keys(keys: Any, cfg: Any = None) -> None:
    """Refuse (:class:`~torchladar.config.ConfigError`) a ``sim.objective`` key that no run's
    results.json holds, before the run: it would be NaN in every job (:func:`unknown_key`)."""
    from torchladar.config import ConfigError  # noqa: PLC0415

    if keys is None:
        return
    for key in [keys] if isinstance(keys, str) else list(keys):
        why = unknown_key(str(key), cfg)
        if why is not None:
            raise ConfigError(f"sim.objective = {str(key)!r} is invalid: {why}")
