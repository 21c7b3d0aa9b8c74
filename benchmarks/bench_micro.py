"""Micro-benchmarks behind precision/speed choices in docs/numerics.md.

    python -m benchmarks.bench_micro

1. per-trial seeds: NumPy's SeedSequence one trial at a time (``rng.trial_seed``) against the
   vectorised hash (``rng.trial_seeds``), 10 000 trials;
2. the envelope of a complex envelope: ``abs`` (hypot) against ``sqrt(re**2 + im**2)``, a
   (160, 50 000) complex64 tensor (160 baseband pulses) on one thread;
3. unit phasors of a 50 000-sample float64 pulse: ``torch.polar`` and ``exp(1j*phi)`` against
   ``waveform.phasor`` (vectorised ``cos + j*sin``);
4. the Rician mean's ``L_1/2(-u)`` on a 50 000-sample pulse below threshold (u < 2e-3, the thesis's
   scene): ``i0e``/``i1e`` against ``levels.rician_statistics.laguerre_half`` (its power series there);
5. the Rician mean's ``|s|**2`` from a 50 000-sample complex128 envelope: ``abs()**2`` against
   ``re**2 + im**2`` (``levels.rician_statistics.rician_mean_of_power``).

Medians of 5 runs, one process, so the ratios compare like with like; writes
``benchmarks/results/micro.json``.
"""

from __future__ import annotations

import json
import statistics
import time
from pathlib import Path

import torch

from torchladar.levels.rician_statistics import laguerre_half
from torchladar.rng import trial_seed, trial_seeds
from torchladar.waveform import phasor

from benchmarks.machine import cpu_model

ROOT = Path(__file__).resolve().parent.parent


def median_s(fn, repeats: int = 5) -> float:
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> int:
    torch.set_num_threads(1)
    trials = range(10_000)
    assert trial_seeds(7, trials) == [trial_seed(7, t) for t in trials]
    loop = median_s(lambda: [trial_seed(7, t) for t in trials]) / len(trials)
    vec = median_s(lambda: trial_seeds(7, trials)) / len(trials)
    x = torch.randn(160, 50_000, dtype=torch.complex64, generator=torch.Generator().manual_seed(0))
    hypot = median_s(lambda: x.abs())
    roots = median_s(lambda: (x.real.square() + x.imag.square()).sqrt_())
    gen = torch.Generator().manual_seed(1)
    phi = torch.rand(50_000, dtype=torch.float64, generator=gen) * 2 * torch.pi
    polar = median_s(lambda: torch.polar(torch.ones_like(phi), phi))
    cexp = median_s(lambda: torch.exp(1j * phi))
    vectorised = median_s(lambda: phasor(phi))
    u = torch.rand(50_000, dtype=torch.float64, generator=gen) * 2e-3
    bessel = median_s(lambda: (1 + u) * torch.special.i0e(u / 2) + u * torch.special.i1e(u / 2))
    series = median_s(lambda: laguerre_half(u))
    s = torch.randn(50_000, dtype=torch.complex128, generator=gen)
    s_abs = median_s(lambda: s.abs().square())
    s_squares = median_s(lambda: s.real.square() + s.imag.square())
    out = {"machine": f"{cpu_model()}, torch {torch.__version__}, 1 thread",
           "seed_per_trial_us": {"SeedSequence loop": loop * 1e6, "vectorised": vec * 1e6, "ratio": loop / vec},
           "complex_envelope_ms": {"abs": hypot * 1e3, "sqrt(re^2+im^2)": roots * 1e3, "ratio": hypot / roots},
           "unit_phasor_ms": {"polar": polar * 1e3, "exp(1j*phi)": cexp * 1e3, "phasor": vectorised * 1e3,
                              "polar/phasor": polar / vectorised},
           "laguerre_half_ms": {"i0e/i1e": bessel * 1e3, "series": series * 1e3, "ratio": bessel / series},
           "envelope_power_ms": {"abs()**2": s_abs * 1e3, "re^2+im^2": s_squares * 1e3, "ratio": s_abs / s_squares}}
    print(json.dumps(out, indent=1))
    path = ROOT / "benchmarks" / "results" / "micro.json"
    path.write_text(json.dumps(out, indent=2) + "\n")
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
