"""Shared fixtures: configs composed in-process, and a short-pulse system for fast chain tests."""

from __future__ import annotations

import copy
import os

import pytest
import torch
from hydra._internal.config_loader_impl import ConfigLoaderImpl
from hydra.core.override_parser.overrides_parser import OverridesParser

import torchladar.app
import torchladar.compose
from torchladar.compose import CONF_DIR
from torchladar.levels import scene_cache

if os.environ.get("PYTEST_XDIST_WORKER"):  # pytest -n N: N worker processes, one torch thread each
    torch.set_num_threads(1)

# ------------------------------------------------------------------ compose, once per config-group choice
# Hydra composes a config in about 0.3 s, most of the suite's time. It builds the defaults list from
# the overrides that choose config groups (``system=thesis_simulation``, ``experiment=scan``) and
# then applies the value overrides (``sim.trials=8``) to the composed config, in that order whatever
# the order given. So the tests compose each choice of groups once and apply the value overrides to a
# deep copy with Hydra's own function (about 0.02 s). tests/test_config.py checks that this gives
# what Hydra's compose gives, failures included. The library's compose is untouched.
_COMPOSED: dict[tuple[str, ...], object] = {}
_hydra_compose = torchladar.compose.compose
_PARSER = OverridesParser.create()


def _is_value_override(o) -> bool:
    """Hydra's rule (``defaults_list.Overrides``): a dict, or a key that is no config group, is a value
    override; ``hydra.*`` (the search path, launchers) and sweeps shape the composition itself."""
    key = o.key_or_group
    if o.is_sweep_override() or key.split(".")[0].split("/")[0] == "hydra":
        return False
    return isinstance(o.value(), dict) or not (CONF_DIR / key).is_dir()


def compose_fast(overrides=()):
    overrides = list(overrides)
    try:
        parsed = _PARSER.parse_overrides(overrides)
    except Exception:  # noqa: BLE001 - Hydra reports a malformed override itself
        return _hydra_compose(overrides)
    value = [_is_value_override(o) for o in parsed]
    values = [o for o, v in zip(parsed, value) if v]
    key = tuple(line for line, v in zip(overrides, value) if not v)
    if key not in _COMPOSED:
        _COMPOSED[key] = _hydra_compose(list(key))
    cfg = copy.deepcopy(_COMPOSED[key])
    ConfigLoaderImpl._apply_overrides_to_config(values, cfg)
    return cfg


# the test modules import ``compose`` after this file is loaded: they get compose_fast
torchladar.compose.compose = torchladar.app.compose = compose = compose_fast

#: A 4 us pulse (the thesis's chirp rate x10): n = 40 000 samples at 10 GS/s, 42 range bins of
#: 250 kHz. The target sits 10 m beyond the gate: beat 4.336 MHz (bin 17.3).
SHORT = ["system.pulse_length_s=4e-6", "system.pri_s=10e-6", "scene.gate_m=599990", "sim.plots=false"]


@pytest.fixture
def short_cfg():
    def make(*overrides: str):
        return compose(SHORT + list(overrides))

    return make


@pytest.fixture
def cfg():
    def make(*overrides: str):
        return compose(["sim.plots=false"] + list(overrides))

    return make


@pytest.fixture(autouse=True)
def fresh_scene_cache():
    """Each test computes its scenes' per-scene values itself (torchladar.levels.scene_cache keeps
    them across runs in a process: a test that patches a model must not get an earlier test's values)."""
    scene_cache.clear()
    yield


@pytest.fixture
def one_thread():
    """torch on one intra-op thread for the test (gradcheck and timing-free determinism)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def pytest_collection_modifyitems(config, items):
    if torch.cuda.is_available():
        return
    skip = pytest.mark.skip(reason="needs a CUDA device")
    for item in items:
        if "gpu" in item.keywords:
            item.add_marker(skip)
