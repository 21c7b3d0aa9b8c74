"""Shared fixtures: configs composed in-process, and a short-pulse system for fast chain tests."""

from __future__ import annotations

import pytest
import torch

from torchladar.app import compose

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
