"""A per-trial scene run as its distinct scenes: one level per scene, each trial drawn by its scene's.

The ``rician`` level computes its mean and its noise profile once per scene (float64, tens of
milliseconds each; ``docs/rician.md``), and then draws every trial in microseconds. A per-trial
scene (``experiment=batch_sweep``, the MDP and LO-power experiments, per-trial ranges or powers from
Python) holds one row per trial, but a sweep's rows repeat: a few distinct scenes, each over many
trials. :class:`PerSceneLevel` finds them (:meth:`~torchladar.scene.Scene.distinct`), builds the level
once per distinct scene (:func:`scene_setup`: the trial's range, power and phase as a scene of its
own, its swept LO power, NEP or modulation index written into the ``system`` group, so that every
quantity derived from them, the noise PSD, the photodiode CNR, the exact-mean rule and the scene
cache's key, is that scene's), and runs each trial with its scene's level. A trial draws from its
own random stream (:mod:`torchladar.rng`, by its index in the run), so its spectrum is bitwise the
one a run of its scene alone gives the same trial index (``tests/test_per_scene.py``).

Each scene's level drops what only its per-scene computation needed (:meth:`RicianLevel.release`) once
it has run, so a run of many distinct scenes holds a few kilobytes per scene. Its cost is the scenes'
(:data:`~torchladar.resources.SECONDS_PER_SCENE`): ``auto`` takes it only where the trials repeat
their scenes enough to pay for it (:data:`~torchladar.levels.auto.MIN_PULSES_PER_SCENE`).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import torch
from omegaconf import OmegaConf
from torch import nn

from torchladar.levels.base import Level
from torchladar.levels.common import Setup


def with_system_values(cfg: Any, values: dict[str, float]) -> Any:
    """``cfg`` with ``system.<key> = value`` for each of ``values`` (a copy; ``cfg`` itself when
    there are none): the typed dataclasses, or a DictConfig."""
    if not values:
        return cfg
    if dataclasses.is_dataclass(cfg):
        return dataclasses.replace(cfg, system=dataclasses.replace(cfg.system, **values))
    if OmegaConf.is_config(cfg):
        copy = cfg.copy()
        for k, v in values.items():
            copy.system[k] = v
        return copy
    raise TypeError(f"a per-trial scene's swept parameters {sorted(values)} need a composed configuration "
                    f"(the dataclasses or a DictConfig), not a {type(cfg).__name__}")


def scene_setup(setup: Setup, trial: int) -> Setup:
    """The setup of trial ``trial`` of a per-trial scene as a scene of its own (:meth:`Scene.trial`),
    its swept parameters written into the ``system`` group (:func:`with_system_values`)."""
    scene, values = setup.scene.trial(trial)
    return Setup(with_system_values(setup.cfg, values), scene, setup.device, setup.dtype,
                 direction=setup.direction, noiseless=setup.noiseless)


def runs_of(scene_of_trial: torch.Tensor, trials: range) -> list[tuple[range, int]]:
    """``trials`` cut into runs of consecutive trials of the same distinct scene: ``(trials, scene)``.

    >>> runs_of(torch.tensor([0, 0, 1, 1, 0]), range(1, 5))
    [(range(1, 2), 0), (range(2, 4), 1), (range(4, 5), 0)]
    """
    scenes, counts = torch.unique_consecutive(scene_of_trial[trials.start:trials.stop], return_counts=True)
    ends = (trials.start + counts.cumsum(0)).tolist()
    return [(range(end - n, end), k) for k, n, end in zip(scenes.tolist(), counts.tolist(), ends)]


class PerSceneLevel(Level):
    """``level_class`` run once per distinct scene of a per-trial scene (see the module)."""

    def __init__(self, level_class: type, setup: Setup):
        super().__init__(setup)
        self.name = level_class.name
        self.tap_names = level_class.tap_names
        self.mirrors_pulse_phase = level_class.mirrors_pulse_phase
        first, self.scene_of_trial = setup.scene.distinct()
        self.scenes = nn.ModuleList(level_class(scene_setup(setup, i)) for i in first)
        self.dft_length = self.scenes[0].dft_length
        self.n_beat = getattr(self.scenes[0], "n_beat", None)
        self._ran: set[int] = set()

    @classmethod
    def available_taps(cls, detector: str) -> tuple[str, ...]:
        raise TypeError("a PerSceneLevel has its level class's taps (LEVELS[name].available_taps)")

    @property
    def splittable_pulses(self) -> bool:
        return self.scenes[0].splittable_pulses

    def bytes_per_trial(self, pulses: int) -> float:
        return self.scenes[0].bytes_per_trial(pulses)

    def tap_rate_hz(self, tap: str) -> float:
        return self.scenes[0].tap_rate_hz(tap)

    def run_chunk(self, trials: range, want=(), pulses: int | range | None = None
                  ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """Each run of consecutive trials of one scene by that scene's level, in trial order."""
        ys, taps = [], {}
        for part, k in runs_of(self.scene_of_trial, trials):
            level = self.scenes[k]
            y, t = level.run_chunk(part, want, pulses)
            ys.append(y.expand(len(part), -1))  # a noise-free scene's one row, for each of its trials
            for name, v in t.items():
                taps.setdefault(name, []).append(v)
            if k not in self._ran and hasattr(level, "release"):
                level.release()  # its per-scene values are kept; what made them is not needed again
            self._ran.add(k)
        return torch.cat(ys), {name: torch.cat(v) for name, v in taps.items()}

    def plan(self) -> list[dict[str, Any]]:
        """The first scene's plan, its per-scene stages marked as run for each distinct scene."""
        rows = self.scenes[0].plan()
        n = len(self.scenes)
        for row in rows:
            if row["note"].endswith("once per scene") or "once per scene;" in row["note"]:
                row["note"] = row["note"].replace("once per scene", f"once per distinct scene ({n} in "
                                                  f"{self.setup.scene.rows} trials; the first's shown)")
        return rows

    def validity(self) -> dict[str, Any]:
        """The scenes' validity records merged: a value they share as it is; differing text joined
        (each value once, in the scenes' order); differing numbers, the largest (the worst error)."""
        parts = [level.validity() for level in self.scenes]
        out: dict[str, Any] = {}
        for key in dict.fromkeys(k for p in parts for k in p):
            values = [p[key] for p in parts if key in p]
            if all(v == values[0] for v in values):
                out[key] = values[0]
            elif all(v is None or isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
                numbers = [v for v in values if v is not None and not math.isnan(v)]
                out[key] = max(numbers) if numbers else None
            else:
                out[key] = " / ".join(str(v) for v in dict.fromkeys(values))
        n, exact = len(self.scenes), sum(bool(level.setup.exact_mean) for level in self.scenes)
        if exact:
            chain = "the exact chain (the if level, noise-free)"
            out["mean"] = chain if exact == n else f"{chain} in {exact} of {n} scenes, the level's model in the others"
        out["distinct_scenes"] = n
        return out
