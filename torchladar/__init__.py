"""torchladar: a batched PyTorch simulator of the thesis's 1319 nm chirped-AM coherent ladar.

Follow one sample from laser to range estimate by reading the modules in this order:

Link budget (thesis chapter 3)
    :mod:`torchladar.constants`    CODATA constants
    :mod:`torchladar.units`        W <-> dBm/dBW, ratio <-> dB for floats, arrays and tensors
    :mod:`torchladar.budget`       eqs. 2-6, 2-7, 2-9, 3-1 .. 3-25 as broadcasting functions
    :mod:`torchladar.link_budget`  :class:`LinkBudget`, the chapter-3 example from a config

Time-domain simulation (thesis chapters 4 and 5), the eight files of the README's reading path first
    :mod:`torchladar.waveform`     chirp m(t) with its phase in float64 cycles (eq. 4-1)
    :mod:`torchladar.scene`        target, range gate, delays and received power
    :mod:`torchladar.photodetector` square-law detection (eqs. 4-6, 4-7) and photodiode noise
    :mod:`torchladar.stages`       the receiver's stage modules (mixer, detector, dechirp, ...)
    :mod:`torchladar.receiver`     :class:`Receiver`, the chains Hydra builds from ``receiver.chain``
    :mod:`torchladar.levels`       the fidelity ladder (``levels/base.py``: the interface; ``passband.py`` first)
    :mod:`torchladar.estimation`   range estimators, output SNR, detection
    :mod:`torchladar.simulator`    :class:`Simulator`: the chunk loop, config -> batched run -> results

    beside them: :mod:`~torchladar.signal` (samples or spectrum, converted lazily),
    :mod:`~torchladar.filters` (FFT-domain masks), :mod:`~torchladar.rng` (per-trial streams),
    :mod:`~torchladar.impairments`, :mod:`~torchladar.chunking`, :mod:`~torchladar.checkpoints`,
    :mod:`~torchladar.directions` (up/down pairs), :mod:`~torchladar.readout` (results),
    :mod:`~torchladar.report` (the printed text), :mod:`~torchladar.device`, :mod:`~torchladar.memory`

Running it
    :mod:`torchladar.config`       typed Hydra configs (the schema)
    :mod:`torchladar.validation`   every check a configuration meets, in one place
    :mod:`torchladar.compose`      the configuration composed in-process (``pkg://torchladar.conf``)
    :mod:`torchladar.app`          ``python -m torchladar`` / ``torchladar``
    :mod:`torchladar.experiments`  the thesis's chapter-5 experiments (``experiment=<name>``)
    :mod:`torchladar.data`, :mod:`torchladar.differentiable`  datasets and gradients for ML

Not in the package (run from the repository root): ``benchmarks/`` (``python -m benchmarks.fidelity``
writes docs/benchmarks.md and the calibration table ``auto`` reads) and ``tools/`` (``python -m
tools.reproduction`` writes docs/reproduction.md).
"""

__version__ = "0.1.0"
