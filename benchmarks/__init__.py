"""Benchmarks of torchladar: run from the repository root, not shipped with the package.

    python -m benchmarks.fidelity          the fidelity ladder: run time against error, scaling, floors,
                                           targets, auto's calibration table (torchladar/calibration.csv),
                                           and --memory (docs/benchmarks.md)
    python -m benchmarks.bench_passband    the passband chain against the NumPy/SciPy baseline
                                           (benchmarks/numpy_baseline.py)
    python -m benchmarks.bench_batch_sweep a parameter grid as Hydra jobs against one batch
    python -m benchmarks.per_scene         a batch sweep at the rician level (per distinct scene) against baseband
    python -m benchmarks.bench_micro       the micro-benchmarks quoted in docs/numerics.md
    python -m benchmarks.data_throughput   dataset generation throughput per fidelity level, and eager
                                           against torch.compile (docs/ml.md)

:mod:`benchmarks.machine` names the machine and measures the load other processes put on it.
They import the library (``torchladar``); the library never imports them. Raw numbers go to
``benchmarks/results/``.
"""
