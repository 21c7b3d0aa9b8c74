"""torchladar: a batched PyTorch simulator of the thesis's 1319 nm chirped-AM coherent ladar.

Follow one sample from laser to range estimate by reading the modules in this order:

Link budget (thesis chapter 3)
    :mod:`torchladar.constants`    CODATA constants
    :mod:`torchladar.units`        W <-> dBm/dBW, ratio <-> dB for floats, arrays and tensors
    :mod:`torchladar.budget`       eqs. 2-6, 2-7, 2-9, 3-1 .. 3-25 as broadcasting functions
    :mod:`torchladar.link_budget`  :class:`LinkBudget`, the chapter-3 example from a config

Time-domain simulation (thesis chapters 4 and 5)
    :mod:`torchladar.waveform`     chirp m(t) with its phase in float64 cycles (eq. 4-1)
    :mod:`torchladar.scene`        target, range gate, delays and received power
    :mod:`torchladar.photodetector` square-law detection (eqs. 4-6, 4-7) and photodiode noise
    :mod:`torchladar.filters`      FFT-domain mask filters, cached per (n, fs, band, dtype, device)
    :mod:`torchladar.signal`       a sampled signal held as samples or spectrum, converted lazily
    :mod:`torchladar.stages`       the receiver's stage modules (mixer, detector, dechirp, ...)
    :mod:`torchladar.receiver`     :class:`Receiver`, the envelope and I/Q chains with taps
    :mod:`torchladar.estimation`   range read-out, output SNR, detection
    :mod:`torchladar.simulator`    :class:`Simulator`: config -> batched run -> results

Running it
    :mod:`torchladar.config`       typed Hydra configs and their validation
    :mod:`torchladar.app`          ``python -m torchladar`` / ``torchladar``

Not in the package (run from the repository root): ``benchmarks/`` (``python -m benchmarks.fidelity``
writes docs/benchmarks.md and the calibration table ``auto`` reads) and ``tools/`` (``python -m
tools.reproduction`` writes docs/reproduction.md).
"""

__version__ = "0.1.0"
