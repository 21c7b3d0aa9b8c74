"""Chunks of a run: how many trials, and pulses of a trial, fit ``sim.max_memory_gb`` at once.

Chunking never changes a result for a given seed: every trial and every block of
:data:`~torchladar.rng.PULSE_BLOCK` pulses draws from its own random stream (:mod:`torchladar.rng`).
"""

from __future__ import annotations

from torchladar.rng import PULSE_BLOCK
from torchladar.validation import check_memory


def chunk_size(trials: int, bytes_per_trial: float, max_memory_gb: float) -> int:
    """Trials per chunk so that a chunk's working set stays within ``max_memory_gb``."""
    return max(1, min(trials, int(max_memory_gb * 2**30 // max(bytes_per_trial, 1))))


def chunk_shape(trials: int, pulses: int, bytes_per_trial, max_memory_gb: float,
                splittable_pulses: bool = True, what: str = "this level", held_gb: float = 0.0) -> tuple[int, int]:
    """``(trials, pulses)`` per chunk within ``max_memory_gb``, less ``held_gb`` (the arrays the run
    keeps until its end, :func:`~torchladar.resources.held_bytes`).

    ``bytes_per_trial(p)``: the working set of one trial of ``p`` pulses (affine in ``p``).
    Whole trials when one fits; otherwise one trial at a time, its pulses in chunks (a multiple
    of :data:`~torchladar.rng.PULSE_BLOCK` when at least that many fit, so no random block is
    drawn twice). A budget too small for one pulse is a :class:`~torchladar.config.ConfigError`
    (:func:`~torchladar.validation.check_memory`).
    """
    budget = (max_memory_gb - held_gb) * 2**30
    if bytes_per_trial(pulses) <= budget:
        return chunk_size(trials, bytes_per_trial(pulses), max_memory_gb - held_gb), pulses
    one = bytes_per_trial(1)
    per_pulse = max(bytes_per_trial(2) - one, 1.0)
    fit = int((budget - (one - per_pulse)) // per_pulse)
    need = f"one trial of {pulses} pulses needs {bytes_per_trial(pulses) / 2**30:.3g} GB" + (
        f" beside the {held_gb:.3g} GB the run keeps until its end" if held_gb > 1e-3 else "")
    check_memory(max_memory_gb, one, fit, splittable_pulses, need, what)
    return 1, fit - fit % PULSE_BLOCK if fit >= PULSE_BLOCK else fit
