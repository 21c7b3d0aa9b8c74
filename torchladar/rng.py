"""Per-trial random streams, so a seed gives the same trial whatever the batch split.

Trial ``i`` of a run seeded with ``seed`` draws its noise from a ``torch.Generator`` seeded
by ``numpy.random.SeedSequence(seed, spawn_key=(i, stream))``: independent, reproducible
streams (NumPy's recommended spawning scheme), one per trial and per noise ``stream``.
Splitting the trials into chunks, or running trial 7 on its own, draws the same numbers.
The normals are always drawn in float32 and cast, so a float64 run sees the same noise as a
float32 run and the two can be compared sample by sample (float32 normals are exact to 2^-24,
far below any statistic a run reports).

Per-pulse draws (:func:`randn_per_pulse`) come in blocks of :data:`PULSE_BLOCK` pulses, block
``b`` from its own stream ``SeedSequence(seed, spawn_key=(i, stream, b))`` (block 0 keeps the
key ``(i, stream)``), so a trial's pulses can also be computed in pulse chunks -- when one
trial's pulses do not fit in ``sim.max_memory_gb`` -- and draw the same numbers. A block
always draws its full size (the last: what is left of the run's pulses), whatever slice of it
a chunk asks for. CUDA and CPU generators produce different sequences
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


#: pulses per random block of :func:`randn_per_pulse`
PULSE_BLOCK = 64


def trial_seed(seed: int, trial: int, stream: int = 0, block: int = 0) -> int:
    """A 63-bit seed for one trial's stream (and pulse block), from NumPy's SeedSequence."""
    key = (int(trial), int(stream)) + ((int(block),) if block else ())
    state = np.random.SeedSequence(int(seed), spawn_key=key).generate_state(
        2, dtype=np.uint32)
    return int(state[0]) << 31 ^ int(state[1])


# NumPy's SeedSequence (numpy/random/bit_generator.pyx: O'Neill's seed_seq_fe with a pool of four
# 32-bit words), vectorised over trials: the same 63-bit seeds as :func:`trial_seed`, ~90x faster
# (benchmarks/bench_micro.py)
# (tests/test_memory.py compares the two on random keys).
_INIT_A, _MULT_A, _INIT_B, _MULT_B = 0x43B0D7E5, 0x931E8875, 0x8B51F9DD, 0x58F38DED
_MIX_L, _MIX_R, _POOL = 0xCA01F9DD, 0x4973F715, 4


def _words(value: int) -> list[int]:
    """An int >= 0 as little-endian 32-bit words (0 -> [0]), as SeedSequence coerces it."""
    value, out = int(value), []
    if value < 0:
        raise ValueError(f"seed words of {value} are invalid: a seed, trial, stream or block is an integer >= 0")
    while True:
        out.append(value & 0xFFFFFFFF)
        value >>= 32
        if not value:
            return out


def trial_seeds(seed: int, trials: Iterable[int], stream: int = 0, block: int = 0) -> list[int]:
    """:func:`trial_seed` for many trials at once (trials below 2**32)."""
    trials = np.asarray(list(trials), dtype=np.int64)
    if trials.size and (trials.min() < 0 or trials.max() >= 2**32):
        return [trial_seed(seed, int(t), stream, block) for t in trials]
    rows = trials.shape[0]
    run = _words(seed)
    run += [0] * (_POOL - len(run))  # the spawn key follows a zero-padded pool
    entropy = [np.full(rows, w, dtype=np.uint32) for w in run] + [trials.astype(np.uint32)]
    entropy += [np.full(rows, w, dtype=np.uint32) for w in _words(stream) + (_words(block) if block else [])]
    const = [_INIT_A]

    def hashmix(v):
        v = v ^ np.uint32(const[0])
        const[0] = (const[0] * _MULT_A) & 0xFFFFFFFF
        v = v * np.uint32(const[0])
        return v ^ (v >> np.uint32(16))

    def mix(x, y):
        r = np.uint32(_MIX_L) * x - np.uint32(_MIX_R) * y
        return r ^ (r >> np.uint32(16))

    with np.errstate(over="ignore"):
        pool = [hashmix(entropy[i]) for i in range(_POOL)]
        for src in range(_POOL):
            for dst in range(_POOL):
                if src != dst:
                    pool[dst] = mix(pool[dst], hashmix(pool[src]))
        for src in range(_POOL, len(entropy)):
            for dst in range(_POOL):
                pool[dst] = mix(pool[dst], hashmix(entropy[src]))
        h, state = _INIT_B, []
        for word in pool[:2]:  # generate_state(2)
            v = word ^ np.uint32(h)
            h = (h * _MULT_B) & 0xFFFFFFFF
            v = v * np.uint32(h)
            state.append(v ^ (v >> np.uint32(16)))
    return ((state[0].astype(np.int64) << 31) ^ state[1].astype(np.int64)).tolist()


def randn_per_trial(trials: Iterable[int], shape: tuple[int, ...], seed: int, stream: int = 0,
                    dtype: torch.dtype = torch.float32, device: torch.device | str = "cpu"
                    ) -> torch.Tensor:
    """Standard normal draws ``(len(trials), *shape)``, each trial from its own stream."""
    trials = list(trials)
    out = torch.empty((len(trials),) + tuple(shape), dtype=torch.float32, device=device)
    gen = torch.Generator(device=device)
    # normal_ on each row is what randn does into it (bitwise), without randn's per-call dispatch
    for row, s in zip(out.unbind(0), trial_seeds(seed, trials, stream)):
        gen.manual_seed(s)
        row.normal_(generator=gen)
    return out.to(dtype)


def randn_per_pulse(trials: Iterable[int], pulses: range, total_pulses: int, shape: tuple[int, ...],
                    seed: int, stream: int = 0, dtype: torch.dtype = torch.float32,
                    device: torch.device | str = "cpu") -> torch.Tensor:
    """Standard normal draws ``(len(trials), len(pulses), *shape)`` for the pulses ``pulses`` (a
    range, possibly strided: the up-chirp pulses ``range(0, P, 2)``) of a run of
    ``total_pulses`` pulses per trial; the same numbers however the pulses are split.

    Equal to ``randn_per_trial(trials, (total_pulses, *shape), ...)`` when ``total_pulses <=
    PULSE_BLOCK`` and ``pulses`` is all of them.
    """
    trials, shape = list(trials), tuple(shape)
    if not (pulses.step > 0 and 0 <= pulses.start and (not len(pulses) or pulses[-1] < total_pulses)):
        raise ValueError(f"pulses = {pulses} must be an increasing range inside 0..{total_pulses - 1}")
    if pulses == range(total_pulses) and total_pulses <= PULSE_BLOCK:
        return randn_per_trial(trials, (total_pulses,) + shape, seed, stream, dtype, device)
    out = torch.empty((len(trials), len(pulses)) + shape, dtype=torch.float32, device=device)
    gen = torch.Generator(device=device)
    index = torch.arange(pulses.start, pulses.stop, pulses.step)
    for b in range(pulses[0] // PULSE_BLOCK, pulses[-1] // PULSE_BLOCK + 1) if len(pulses) else ():
        lo, hi = b * PULSE_BLOCK, min((b + 1) * PULSE_BLOCK, total_pulses)
        rows = torch.nonzero((index >= lo) & (index < hi)).flatten()
        if not rows.numel():
            continue
        block = torch.empty((hi - lo,) + shape, dtype=torch.float32, device=device)
        for row, s in enumerate(trial_seeds(seed, trials, stream, b)):
            gen.manual_seed(s)
            block.normal_(generator=gen)
            out[row, rows.to(device)] = block[(index[rows] - lo).to(device)]
    return out.to(dtype)


def pulse_span(pulses: int | range, total_pulses: int | None = None) -> tuple[range, int]:
    """A chunk's pulses as a ``range`` and the run's pulses per trial: an int ``n`` is the first
    ``n`` pulses (of ``total_pulses``, default ``n``)."""
    span = range(pulses) if isinstance(pulses, int) else pulses
    total = span.stop if total_pulses is None else int(total_pulses)
    if len(span) and span[-1] >= total:
        raise ValueError(f"pulses {span} exceed the run's {total} pulses per trial")
    return span, total
