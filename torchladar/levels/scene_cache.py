"""What a fast level computes once per scene, kept across runs of the same scene in one process.

The ``beat`` and ``rician`` levels spend nearly all of a run on work that depends on the scene
alone: the range window's exact mean (the Rician mean of a 50 000-sample complex envelope through
the receiver's stages, or the ``if`` level run noise-free at 10 GS/s), the closed-form noise
profiles (a pilot, with ``sim.pilot_pulses``). Their draws cost microseconds per pulse. A run of the same scene with another
``sim.seed`` or ``sim.trials`` (a seed sweep, an ML data loader asking for ensemble after ensemble)
gets the same values, so they are kept here, keyed by what they depend on:

* the whole typed configuration except ``sim.seed`` and ``sim.trials`` (its ``repr``: every field,
  floats to the last digit), the scene's tensors (ranges, powers, phases, per-trial parameters,
  to the byte), the device, the dtype, the chirp direction and whether the setup is noise-free;
* for what is drawn from a random stream (the rician level's pilot), ``sim.seed`` too.

A value found here is the very tensor the first run computed, so a run is bitwise the same
whether it found it or computed it (``tests/test_scene_cache.py``). The cache holds at most
:data:`MAX_BYTES` of tensors, the least recently used going first; :func:`clear` empties it (the
benchmarks do, to time a scene's first run). Nothing is kept for a per-trial scene, while autograd
records, or for a configuration that is not the typed dataclasses (a namespace of tensors,
:mod:`torchladar.differentiable`): :meth:`~torchladar.levels.base.Level.cached` decides.
"""

from __future__ import annotations

import dataclasses
from collections import OrderedDict
from typing import Any, Callable

import torch

#: the most tensor bytes the cache holds (the rician level keeps about 1 MB per scene)
MAX_BYTES = 64 * 2**20

_entries: OrderedDict[tuple, Any] = OrderedDict()


def scene_key(setup: Any) -> str | None:
    """What a setup's per-scene values depend on, as one string; None: not cacheable (the
    configuration is not the typed dataclasses of :class:`~torchladar.config.Config`)."""
    cfg = setup.cfg
    if not (dataclasses.is_dataclass(cfg) and dataclasses.is_dataclass(getattr(cfg, "sim", None))):
        return None
    sim = dataclasses.replace(cfg.sim, seed=0, trials=1)  # what the per-scene values do not depend on
    scene = setup.scene
    tensors = [scene.ranges_m, scene.powers_w, scene.phases_rad, *(scene.params[k] for k in sorted(scene.params))]
    return "|".join([repr(dataclasses.replace(cfg, sim=sim)), repr(float(scene.gate_m)), repr(sorted(scene.params)),
                     *(_tensor_key(t) for t in tensors), str(setup.device), str(setup.dtype),
                     repr(setup.direction), repr(setup.noiseless)])


def _tensor_key(t: Any) -> str:
    t = torch.as_tensor(t).detach()
    return f"{t.dtype}{tuple(t.shape)}:{t.cpu().contiguous().numpy().tobytes().hex()}"


def get_or_make(key: tuple, make: Callable[[], Any]) -> Any:
    """The value kept under ``key``, or ``make()`` kept under it."""
    if key in _entries:
        _entries.move_to_end(key)
        return _entries[key]
    value = make()
    if _nbytes(value) <= MAX_BYTES:
        _entries[key] = value
        while held()[1] > MAX_BYTES:
            _entries.popitem(last=False)
    return value


def clear() -> None:
    """Forget every kept value (the next run of any scene computes its own)."""
    _entries.clear()


def held() -> tuple[int, int]:
    """The values kept and their tensors' bytes."""
    return len(_entries), sum(_nbytes(v) for v in _entries.values())


def _nbytes(value: Any) -> int:
    if isinstance(value, torch.Tensor):
        return value.numel() * value.element_size()
    if isinstance(value, (tuple, list)):
        return sum(_nbytes(v) for v in value)
    return 0
