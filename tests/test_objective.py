"""The objective a job returns to a Hydra sweeper (torchladar.objective), the sweep-end callback
(torchladar.callbacks) and the Optuna example (examples/optimize_lo_power.py)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest

from torchladar.app import compose
from torchladar.config import ConfigError
from torchladar.objective import lookup, objective
from torchladar.validation import validate

RESULTS = {"simulation": {"detection_probability": 0.75, "output_snr_db": None, "runtime_s": 1.5},
           "budget": {"snr_final_db": 17.2}, "config": {"system": {"lo_power_w": 1e-3}}}


def test_keys_address_results_json():
    assert lookup(RESULTS, "detection_probability") == 0.75  # a bare key is a simulation key
    assert lookup(RESULTS, "simulation.detection_probability") == 0.75
    assert lookup(RESULTS, "budget.snr_final_db") == 17.2
    assert lookup(RESULTS, "config.system.lo_power_w") == 1e-3
    assert math.isnan(lookup(RESULTS, "output_snr_db"))  # not measurable: a failed trial, not a number
    assert math.isnan(lookup(RESULTS, "simulation.no_such_key"))
    assert objective(RESULTS, None) is None
    assert objective(RESULTS, "detection_probability", 0.9) == pytest.approx(0.15)
    assert objective(RESULTS, ["config.system.lo_power_w", "detection_probability"]) == [1e-3, 0.75]


@pytest.mark.parametrize("overrides, key", [
    (["sim.objective_target=0.9"], "sim.objective_target"),
    (["sim.objective=[detection_probability,output_snr_db]", "sim.objective_target=0.9"], "sim.objective_target"),
    (["sim.objective='detection probability'"], "sim.objective"),
])
def test_bad_objectives_are_refused_before_the_run(overrides, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        validate(compose(overrides))


def test_the_job_returns_its_objective(tmp_path, monkeypatch):
    """The Hydra task function's return value is what a sweeper optimises; a job skipped for its
    complete results returns the same value from them."""
    import torchladar.app as app
    from hydra.types import RunMode

    job = SimpleNamespace(runtime=SimpleNamespace(output_dir=str(tmp_path)), mode=RunMode.RUN)
    monkeypatch.setattr(app.HydraConfig, "get", staticmethod(lambda: job))
    cfg = compose(["sim.fidelity=budget", "receiver.detector=iq", "sim.objective=detection_probability",
                   "sim.objective_target=1.0", "sim.plots=false"])
    value = app._hydra_main(cfg)  # hydra.main passes a given config straight to the task function
    pd = json.loads((tmp_path / "results.json").read_text())["simulation"]["detection_probability"]
    assert value == pytest.approx(1.0 - pd) and 0 < pd < 1
    assert app._hydra_main(cfg) == value  # skipped: complete results exist
    both = compose(["sim.fidelity=budget", "receiver.detector=iq", "sim.plots=false",
                    "sim.objective=[config.system.lo_power_w,detection_probability]"])
    assert app._hydra_main(both) == [cfg.system.lo_power_w, pd]


@pytest.mark.slow
def test_a_multirun_is_collected_when_it_ends(tmp_path):
    out = subprocess.run([sys.executable, "-m", "torchladar", "-m", "sim.fidelity=budget", "receiver.detector=iq",
                          "scene.input_power_dbm=-90,-80", f"hydra.sweep.dir={tmp_path}"], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "sweep.csv").is_file() and (tmp_path / "sweep.parquet").is_file()
    import pandas as pd

    df = pd.read_csv(tmp_path / "sweep.csv")
    assert len(df) == 2 and set(df.status) == {"ok"}


@pytest.mark.slow
def test_optuna_finds_the_documented_lo_power_optimum(tmp_path):
    """20 TPE trials (seed 0) find the lowest LO power with Pd = 0.9 within 10 % of the closed
    form's root (docs/sweeps.md, "Design optimisation")."""
    pytest.importorskip("hydra_plugins.hydra_optuna_sweeper")
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))
    import optimize_lo_power as ex

    found, points = ex.optuna_sweep(tmp_path / "sweep", trials=20, seed=0)
    assert len(points) == 20
    reference = ex.reference_optimum_w()
    assert ex.closed_form_pd(reference) == pytest.approx(ex.TARGET_PD, abs=1e-6)
    assert found / reference == pytest.approx(1.0, abs=0.10)
