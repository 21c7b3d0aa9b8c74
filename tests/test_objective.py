"""The objective a job returns to a Hydra sweeper (torchladar.objective), the sweep-end callback
(torchladar.callbacks) and the Optuna example (examples/optimize_lo_power.py)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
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
    numpy_scalars = {"simulation": {"a": np.float32(1.5), "b": np.int64(3), "c": np.bool_(True), "d": np.float64("inf")}}
    assert [lookup(numpy_scalars, k) for k in "ab"] == [1.5, 3.0]  # a caller's NumPy scalars are numbers
    assert math.isnan(lookup(numpy_scalars, "c")) and math.isnan(lookup(numpy_scalars, "d"))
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


@pytest.mark.parametrize("key, hint", [
    ("output_snr_db_typo", "output_snr_db"),
    ("simulation.detection_probabilty", "simulation.detection_probability"),
    ("budget.snr_final", "budget.snr_final_db"),
    ("config.system.lo_pwer_w", "config.system.lo_power_w"),
    ("config.sytem.lo_power_w", "config.system"),
    ("[detection_probability,cfar_false_alarm_rat]", "cfar_false_alarm_rate"),
])
def test_a_key_no_results_json_holds_is_refused_with_the_nearest(key, hint):
    """A misspelt key would be NaN in every job: refused before the run, naming it and the nearest key."""
    with pytest.raises(ConfigError, match=r"sim\.objective = .* is invalid: not a key of results\.json") as err:
        validate(compose([f"sim.objective={key}"]))
    assert f"did you mean {hint!r}?" in str(err.value)


@pytest.mark.parametrize("key", [
    "output_snr_db", "simulation.runtime_s", "budget.snr_final_db", "budget.mode_mixing_efficiency",
    "config.system.lo_power_w", "config.sim.trials",
    # keys of some runs only: CFAR, up_down, several targets, each level's validity, an experiment's
    "cfar_false_alarm_rate", "cfar_detection_probability_down", "output_snr_db_down", "doppler_rmse_hz",
    "cfar_all_targets_probability", "validity.expected_snr_error_db", "simulation.validity.pilot_noise_error_db",
    "experiment.anything",
])
def test_keys_of_some_run_are_accepted_whatever_this_run_is(key):
    from torchladar.objective import unknown_key

    cfg = compose([f"sim.objective={key}"])
    assert unknown_key(key, cfg) is None  # the check names no reason to refuse it
    validate(cfg)  # and the whole configuration check lets it through (a refusal raises ConfigError)
    assert unknown_key(key + "_typo", cfg) is not None or key.startswith(("experiment.", "validity.",
                                                                          "simulation.validity."))


def _flat(results: dict, prefix: str = "") -> set[str]:
    keys = set()
    for k, v in results.items():
        keys |= _flat(v, f"{prefix}{k}.") if isinstance(v, dict) else {prefix + k}
    return keys


def test_the_simulation_keys_are_those_of_real_runs():
    """SIMULATION_KEYS, which the objective check accepts, against the simulation block of runs that
    between them write every key (closed form; simulated with CFAR, up_down and two targets; the
    range-Doppler CFAR; rician): each key a run writes is listed, each listed key written by one."""
    from torchladar.config import targets_override
    from torchladar.objective import OPEN_SIMULATION_KEYS, SIMULATION_KEYS
    from torchladar.simulator import Simulator

    from conftest import SHORT

    two = targets_override(dict(range_m=600000.0, input_power_dbm=-70), dict(range_m=600008.0, input_power_dbm=-75))
    runs = [["sim.fidelity=budget"],
            ["sim.fidelity=beat", "receiver.detector=iq", "sim.trials=4", "receiver.cfar.method=ca",
             "system.chirp_direction=up_down", two],
            ["sim.fidelity=beat", "receiver.detector=iq", "sim.trials=4", "sim.pulses=12", "receiver.cfar.method=os",
             "receiver.cfar.doppler=true"],
            ["sim.fidelity=rician", "sim.trials=4", "scene.input_power_dbm=-60"]]
    written = set()
    for overrides in runs:
        results = Simulator.from_config(compose(SHORT + overrides)).run(progress=False).results
        keys = {k for k in _flat(results) if k.split(".")[0] not in OPEN_SIMULATION_KEYS}
        assert keys <= SIMULATION_KEYS, (overrides, sorted(keys - SIMULATION_KEYS))
        written |= keys
    assert written == SIMULATION_KEYS, sorted(SIMULATION_KEYS - written)


def test_the_budget_keys_are_those_of_the_link_budget():
    from torchladar.link_budget import LinkBudget
    from torchladar.objective import budget_keys

    assert set(budget_keys()) == set(LinkBudget.thesis_example().results())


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


def test_a_misspelt_objective_fails_the_job_even_when_its_results_exist(tmp_path, monkeypatch, capsys):
    """``python -m torchladar sim.objective=output_snr_db_typo``: exit 2 with the one-line error and
    no results, also for a job that resume would skip (the objective is not part of the comparison)."""
    import torchladar.app as app
    from hydra.types import RunMode

    job = SimpleNamespace(runtime=SimpleNamespace(output_dir=str(tmp_path)), mode=RunMode.RUN)
    monkeypatch.setattr(app.HydraConfig, "get", staticmethod(lambda: job))
    base = ["sim.fidelity=budget", "sim.plots=false"]
    with pytest.raises(SystemExit) as exit_:
        app._hydra_main(compose(base + ["sim.objective=output_snr_db_typo"]))
    assert exit_.value.code == 2 and not (tmp_path / "results.json").exists()
    assert "did you mean 'output_snr_db'?" in capsys.readouterr().err
    assert math.isfinite(app._hydra_main(compose(base + ["sim.objective=output_snr_db"])))
    with pytest.raises(SystemExit) as exit_:
        app._hydra_main(compose(base + ["sim.objective=output_snr_db_typo"]))  # complete results exist
    assert exit_.value.code == 2 and "sim.objective = 'output_snr_db_typo' is invalid" in capsys.readouterr().err
    assert not (tmp_path / "error.txt").exists()  # the complete results stay the directory's outcome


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
