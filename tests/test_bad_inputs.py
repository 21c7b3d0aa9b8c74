"""Bad inputs stop at validation with a configuration error naming the key, before anything runs.

Generated from the schema: every numeric key of every group (and every numeric list element)
given nan, +-inf or +-1e308; every integer key given a non-integer on the command line; every
boolean given a non-boolean. Plus the hand-found cases of the adversarial review."""

from __future__ import annotations

import copy
from dataclasses import fields
from typing import get_type_hints

import pytest
from omegaconf import OmegaConf

from torchladar.compose import compose
from torchladar.config import BatchGrid, Config, ConfigError
from torchladar.validation import _numeric_fields, check_overrides, validate

BASE = compose(["sim.plots=false"])
GROUPS = [(g, schema) for g, schema in get_type_hints(Config).items()] + [("experiment.batch", BatchGrid)]
NUMERIC = [(f"{g}.{name}", kind, str({f.name: f for f in fields(schema)}[name].type))
           for g, schema in GROUPS for name, kind in _numeric_fields(schema).items()]
NON_FINITE = [float("nan"), float("inf"), float("-inf"), 1e308, -1e308]


def test_the_schema_has_numeric_keys_to_check():
    assert len(NUMERIC) > 60  # the generator found the schema's numbers (a new key joins by itself)


@pytest.mark.parametrize("key, kind, type_", NUMERIC)
def test_every_number_must_be_finite_and_in_range(key, kind, type_):
    for bad in NON_FINITE:
        cfg = copy.deepcopy(BASE)
        if "int" in type_:  # an integer key cannot hold nan: the command line is where it is refused
            with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
                check_overrides([f"{key}={bad!r}"])
            continue
        OmegaConf.update(cfg, key, [bad] if kind == "list" else bad, merge=False)
        with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
            validate(cfg)


BOOLEANS = [f"{g}.{f.name}" for g, schema in GROUPS if g != "experiment.batch" for f in fields(schema)
            if str(f.type) == "bool"]


@pytest.mark.parametrize("key", BOOLEANS)
def test_booleans_are_booleans(key):
    for bad in ("2", "0", "yes", "maybe"):
        with pytest.raises(ConfigError, match="must be true or false"):
            check_overrides([f"{key}={bad}"])
    check_overrides([f"{key}=true", f"{key}=false"])


@pytest.mark.parametrize("argv, message", [
    (["scene.rang_m=5"], "did you mean scene.range_m"),
    (["system=thesis_simulatoin"], "did you mean 'thesis_simulation'"),
    (["receiver=square"], "the options are envelope, iq"),
    (["sim.trials=1.5"], "must be an integer"),
    (["sim.pulses=ten"], "must be an integer"),
    (["system.lo_power_w=one"], "must be a number"),
])
def test_command_line_mistakes_get_torchladars_message_first(argv, message):
    with pytest.raises(ConfigError, match=message):
        check_overrides(argv)


def test_a_users_config_directory_may_add_options():
    check_overrides(["--config-dir", "/somewhere", "system=my_laser"])
    check_overrides(["system=thesis_link_budget,thesis_simulation", "-m"])  # a sweep is Hydra's to expand


@pytest.mark.parametrize("overrides, key", [
    (["system=schema"], "system.name"),
    (["scene.phase_rad=nan"], "scene.phase_rad"),
    (["system.chirp_phase_rad=inf"], "system.chirp_phase_rad"),
    (["system.polarization_angle_rad=nan"], "system.polarization_angle_rad"),
    (["system.optical_amplifier_gain_db=1e6"], "system.optical_amplifier_gain_db"),
    (["budget.electron_charge_c=inf"], "budget.electron_charge_c"),
    (["scene.input_power_dbm=-1e308"], "scene.input_power_dbm"),
    (["system.lo_power_w=1e308"], "system.lo_power_w"),
    (["experiment=lo_snr", "experiment.lo_powers_w=[inf]"], "experiment.lo_powers_w"),
    (["experiment=batch_sweep", "experiment.batch.input_power_dbm=[nan,-80]"], "experiment.batch.input_power_dbm"),
])
def test_the_reviews_bad_inputs_are_configuration_errors(overrides, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        validate(compose(overrides))


def test_cuda_without_a_gpu_is_a_configuration_error():
    import torch

    if torch.cuda.is_available():
        pytest.skip("a CUDA device is here")
    with pytest.raises(ConfigError, match="no CUDA device"):
        validate(compose(["sim.device=cuda"]))
