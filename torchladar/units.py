"""Decibel conversions that work on Python floats, NumPy arrays and torch tensors.

``ratio_to_db(0.0)`` is ``-inf`` and ``watts_to_dbm(0.0)`` is ``-inf``: a zero power is a
legitimate value (a switched-off noise source), never an exception. Negative inputs are
not powers; they give ``nan`` (never a silent finite number).

Examples
--------
>>> watts_to_dbm(1e-3)
0.0
>>> dbm_to_watts(-90.0)
1e-12
>>> ratio_to_db(0.0)
-inf
"""

from __future__ import annotations

import math
from typing import TypeVar

import numpy as np
import torch

Value = TypeVar("Value", float, np.ndarray, torch.Tensor)


def _log10(x):
    if isinstance(x, torch.Tensor):
        return torch.log10(x)
    if isinstance(x, np.ndarray):
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.log10(x)
    x = float(x)
    if x > 0.0:
        return math.log10(x)
    return -math.inf if x == 0.0 else math.nan


def _pow10(x):
    if isinstance(x, torch.Tensor):
        return torch.pow(10.0, x)
    if isinstance(x, np.ndarray):
        return np.power(10.0, x)
    return 10.0 ** float(x)


def ratio_to_db(ratio: Value) -> Value:
    """Power ratio -> dB: ``10*log10(ratio)``."""
    return 10.0 * _log10(ratio)


def db_to_ratio(db: Value) -> Value:
    """dB -> power ratio: ``10**(db/10)``."""
    return _pow10(db / 10.0)


def db_to_amplitude(db: Value) -> Value:
    """Power gain in dB -> amplitude (voltage or current) gain: ``sqrt(10**(db/10))``."""
    ratio = db_to_ratio(db)
    return ratio.sqrt() if isinstance(ratio, torch.Tensor) else np.sqrt(ratio) if isinstance(ratio, np.ndarray) \
        else math.sqrt(ratio)


def finite_db(ratio: float) -> float | None:
    """``ratio_to_db`` of a positive, finite ratio; None otherwise (no measurable value)."""
    return ratio_to_db(ratio) if ratio > 0 and math.isfinite(ratio) else None


def finite_or_null(x, nulled: list[str] | None = None, where: str = ""):
    """``x`` (nested dicts and lists) with every non-finite float as None, for JSON, which has no
    infinity or NaN (a zero power's ``-inf`` dB is then null); ``nulled`` collects the paths of
    the values it replaced, as ``"key.sub[2]"``.

    >>> nulled = []
    >>> finite_or_null({"a": 1.0, "b": [2.0, -math.inf]}, nulled), nulled
    ({'a': 1.0, 'b': [2.0, None]}, ['b[1]'])
    """
    if isinstance(x, float):
        if not math.isfinite(x) and nulled is not None:
            nulled.append(where)
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: finite_or_null(v, nulled, f"{where}.{k}" if where else str(k)) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [finite_or_null(v, nulled, f"{where}[{i}]") for i, v in enumerate(x)]
    return x


def watts_to_dbw(power_w: Value) -> Value:
    """Power [W] -> [dBW]."""
    return ratio_to_db(power_w)


def dbw_to_watts(power_dbw: Value) -> Value:
    """Power [dBW] -> [W]."""
    return db_to_ratio(power_dbw)


def watts_to_dbm(power_w: Value) -> Value:
    """Power [W] -> [dBm] (0 dBm = 1 mW)."""
    return ratio_to_db(power_w) + 30.0


def dbm_to_watts(power_dbm: Value) -> Value:
    """Power [dBm] -> [W]."""
    return db_to_ratio(power_dbm - 30.0)
