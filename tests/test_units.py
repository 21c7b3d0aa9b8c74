"""Decibel conversions (torchladar.units) on Python floats, NumPy arrays and torch tensors."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from torchladar.units import (
    db_to_ratio,
    dbm_to_watts,
    dbw_to_watts,
    ratio_to_db,
    watts_to_dbm,
    watts_to_dbw,
)

# (watts, dBW, dBm): 1 W = 0 dBW = 30 dBm; 1 mW = -30 dBW = 0 dBm; 1 pW = -120 dBW = -90 dBm.
KNOWN = [(1.0, 0.0, 30.0), (1e-3, -30.0, 0.0), (1e-12, -120.0, -90.0), (2.0, 10 * math.log10(2.0),
                                                                       30 + 10 * math.log10(2.0))]


def _as(kind: str, values):
    if kind == "float":
        return values
    if kind == "numpy":
        return np.asarray(values, dtype=np.float64)
    return torch.as_tensor(values, dtype=torch.float64)


def _np(x) -> np.ndarray:
    return x.numpy() if isinstance(x, torch.Tensor) else np.asarray(x, dtype=np.float64)


KINDS = ["float", "numpy", "torch"]


@pytest.mark.parametrize("kind", KINDS)
def test_known_values(kind):
    for w, dbw, dbm in KNOWN:
        assert float(watts_to_dbw(_as(kind, w))) == pytest.approx(dbw, abs=1e-12)
        assert float(watts_to_dbm(_as(kind, w))) == pytest.approx(dbm, abs=1e-12)
        assert float(dbw_to_watts(_as(kind, dbw))) == pytest.approx(w, rel=1e-12)
        assert float(dbm_to_watts(_as(kind, dbm))) == pytest.approx(w, rel=1e-12)
    assert float(ratio_to_db(_as(kind, 100.0))) == pytest.approx(20.0, abs=1e-12)
    assert float(db_to_ratio(_as(kind, -3.0))) == pytest.approx(10 ** -0.3, rel=1e-12)


def test_type_is_preserved():
    assert isinstance(watts_to_dbm(1e-3), float)
    assert isinstance(watts_to_dbm(np.array([1e-3])), np.ndarray)
    t = watts_to_dbm(torch.tensor([1e-3], dtype=torch.float32))
    assert isinstance(t, torch.Tensor) and t.dtype == torch.float32
    assert dbm_to_watts(torch.tensor([0.0], dtype=torch.float64)).dtype == torch.float64


@pytest.mark.parametrize("kind", KINDS)
def test_zero_power_is_minus_infinity(kind):
    for f in (watts_to_dbm, watts_to_dbw, ratio_to_db):
        assert float(f(_as(kind, 0.0))) == -math.inf
    if kind != "float":
        out = _np(watts_to_dbm(_as(kind, [0.0, 1e-3])))
        assert out[0] == -math.inf and out[1] == pytest.approx(0.0, abs=1e-12)


def test_zero_power_numpy_emits_no_warning():
    with np.errstate(all="raise"):  # a warning would be an exception here
        assert watts_to_dbm(np.array([0.0]))[0] == -np.inf


@pytest.mark.parametrize("kind", KINDS)
def test_negative_power_is_nan(kind):
    for f in (watts_to_dbm, watts_to_dbw, ratio_to_db):
        assert math.isnan(float(f(_as(kind, -1e-3))))
    if kind != "float":
        out = _np(ratio_to_db(_as(kind, [-1.0, 10.0])))
        assert math.isnan(out[0]) and out[1] == pytest.approx(10.0, abs=1e-12)


def test_dbm_is_dbw_plus_30():
    w = np.logspace(-15, 3, 37)
    np.testing.assert_allclose(watts_to_dbm(w), watts_to_dbw(w) + 30.0, rtol=0, atol=1e-12)


@pytest.mark.parametrize("kind", KINDS)
def test_round_trips(kind):
    w = list(np.logspace(-18, 2, 21))
    db = list(np.linspace(-150.0, 60.0, 22))
    if kind == "float":
        for x in w:
            assert dbm_to_watts(watts_to_dbm(x)) == pytest.approx(x, rel=1e-12)
            assert dbw_to_watts(watts_to_dbw(x)) == pytest.approx(x, rel=1e-12)
            assert db_to_ratio(ratio_to_db(x)) == pytest.approx(x, rel=1e-12)
        for d in db:
            assert watts_to_dbm(dbm_to_watts(d)) == pytest.approx(d, abs=1e-10)
            assert ratio_to_db(db_to_ratio(d)) == pytest.approx(d, abs=1e-10)
        return
    np.testing.assert_allclose(_np(dbm_to_watts(watts_to_dbm(_as(kind, w)))), w, rtol=1e-12)
    np.testing.assert_allclose(_np(dbw_to_watts(watts_to_dbw(_as(kind, w)))), w, rtol=1e-12)
    np.testing.assert_allclose(_np(db_to_ratio(ratio_to_db(_as(kind, w)))), w, rtol=1e-12)
    np.testing.assert_allclose(_np(watts_to_dbm(dbm_to_watts(_as(kind, db)))), db, rtol=0, atol=1e-10)
    np.testing.assert_allclose(_np(ratio_to_db(db_to_ratio(_as(kind, db)))), db, rtol=0, atol=1e-10)


def test_types_agree():
    w = [1e-13, 2.5e-7, 0.3]
    ref = [10 * math.log10(x) + 30 for x in w]
    np.testing.assert_allclose([watts_to_dbm(x) for x in w], ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(watts_to_dbm(np.array(w)), ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(watts_to_dbm(torch.tensor(w, dtype=torch.float64)).numpy(), ref,
                               rtol=0, atol=1e-12)
