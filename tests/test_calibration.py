"""The shipped calibration table (torchladar/calibration.csv) that ``sim.fidelity=auto`` reads,
and its writer in benchmarks/fidelity/calibration.py (``python -m benchmarks.fidelity``)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from benchmarks.fidelity.calibration import COMPACT_COLUMNS, compact_calibration
from torchladar.app import compose
from torchladar.levels.auto import choose, load_calibration, parse_calibration
from torchladar.units import dbm_to_watts

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def table() -> dict:
    t = load_calibration()
    assert t is not None, "torchladar/calibration.csv is not shipped"
    return t


def test_the_table_is_the_benchmark_runs_table_bit_for_bit(table):
    """The compact rows are the five columns auto reads of the full table in the run's JSON,
    in the same order (auto takes the first of equally near rows) and with the same floats."""
    full = json.loads((ROOT / "benchmarks" / "results" / "bench.json").read_text())["calibration"]["entries"]
    assert table["entries"] == [{k: e[k] for k in COMPACT_COLUMNS} for e in full]
    assert all(isinstance(e[k], float) for e in table["entries"] for k in COMPACT_COLUMNS[2:])
    assert {"command", "date", "commit", "grid", "tolerance"} <= set(table["generated_by"])


@pytest.mark.parametrize("detector, power_dbm, tolerance_db", [
    ("envelope", -84, 0.5), ("envelope", -72, 0.1), ("envelope", -59, 0.5), ("iq", -95, 0.5), ("iq", -72, 2.0),
])
def test_auto_chooses_the_same_with_the_compact_and_the_full_table(table, detector, power_dbm, tolerance_db):
    full = json.loads((ROOT / "benchmarks" / "results" / "bench.json").read_text())["calibration"]
    cfg = compose([f"receiver.detector={detector}", f"scene.input_power_dbm={power_dbm}",
                   f"sim.tolerance_db={tolerance_db}"])
    p = float(dbm_to_watts(power_dbm))
    assert choose(cfg, p) == choose(cfg, p, table) == choose(cfg, p, full)


def test_the_writer_and_the_reader_round_trip():
    entries = [
        {"detector": "iq", "fidelity": "beat", "cnr_db": -8.158, "input_power_dbm": -72.0, "pulses": 1,
         "snr_error_db": 0.1 + 0.2, "snr_error_sigma_db": 1 / 3, "measurable": True},
        {"detector": "iq", "fidelity": "beat", "cnr_db": -8.158, "input_power_dbm": -72.0, "pulses": 10,
         "snr_error_db": -2.5e-17, "snr_error_sigma_db": 99.0, "measurable": False},
    ]
    gen = {"command": "python -m benchmarks.fidelity --quick", "date": "2026-01-01T00:00:00+00:00",
           "commit": "0123abc", "torch": "2.13.0", "machine": "a CPU: with a colon"}
    text = compact_calibration({"generated_by": gen, "entries": entries})
    back = parse_calibration(text)
    assert back["entries"] == [{k: e[k] for k in COMPACT_COLUMNS} for e in entries]
    assert {k: back["generated_by"][k] for k in gen} == gen
    assert "-72 dBm" in back["generated_by"]["grid"] and "pulses 1, 10" in back["generated_by"]["grid"]
