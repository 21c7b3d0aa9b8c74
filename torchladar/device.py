"""Where and in what precision a run computes: ``sim.device`` and ``sim.dtype``.

The precision choice (float32 signals with float64 phases and deterministic parts, or float64
throughout) is explained in ``docs/numerics.md``.
"""

from __future__ import annotations

import torch

#: ``sim.dtype`` -> the real dtype of the simulated signals
DTYPES = {"float32": torch.float32, "float64": torch.float64}


def resolve_device(name: str) -> torch.device:
    """``auto`` -> CUDA when available, else CPU; ``cuda`` without a GPU is an error."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise RuntimeError("sim.device = 'cuda' but no CUDA device is available (use cpu or auto)")
    return torch.device(name)


def complex_dtype(dtype: torch.dtype) -> torch.dtype:
    """complex64 for float32, complex128 for float64."""
    return torch.complex64 if dtype == torch.float32 else torch.complex128
