"""Per-trial random streams, so a seed gives the same trial whatever the batch split.

Trial ``i`` of a run seeded with ``seed`` draws its noise from a ``torch.Generator`` seeded
by ``numpy.random.SeedSequence(seed, spawn_key=(i, stream))``: independent, reproducible
streams (NumPy's recommended spawning scheme), one per trial and per noise ``stream``.
Splitting the trials into chunks, or running trial 7 on its own, draws the same numbers.
The normals are always drawn in float32 and cast, so a float64 run sees the same noise as a
float32 run and the two can be compared sample by sample (float32 normals are exact to 2^-24,
far below any statistic a run reports). CUDA and CPU generators produce different sequences
for the same seed: results agree across devices statistically, not sample by sample.

>>> a = randn_per_trial(range(4), (2, 3), seed=1)
>>> b = torch.cat([randn_per_trial(range(0, 1), (2, 3), seed=1),
...                randn_per_trial(range(1, 4), (2, 3), seed=1)])
>>> bool(torch.equal(a, b))
True
"""

from __future__ import annotations

from typing import Iterable

import numpy as np
import torch


def trial_seed(seed: int, trial: int, stream: int = 0) -> int:
    """A 63-bit seed for one trial's stream, from NumPy's SeedSequence."""
    state = np.random.SeedSequence(int(seed), spawn_key=(int(trial), int(stream))).generate_state(
        2, dtype=np.uint32)
    return int(state[0]) << 31 ^ int(state[1])


def randn_per_trial(trials: Iterable[int], shape: tuple[int, ...], seed: int, stream: int = 0,
                    dtype: torch.dtype = torch.float32, device: torch.device | str = "cpu"
                    ) -> torch.Tensor:
    """Standard normal draws ``(len(trials), *shape)``, each trial from its own stream."""
    trials = list(trials)
    out = torch.empty((len(trials),) + tuple(shape), dtype=torch.float32, device=device)
    gen = torch.Generator(device=device)
    for row, trial in enumerate(trials):
        gen.manual_seed(trial_seed(seed, trial, stream))
        torch.randn(shape, generator=gen, dtype=torch.float32, device=device, out=out[row])
    return out.to(dtype)
