"""The configuration composed in-process, from the config module inside the package.

The YAML files live in ``torchladar/conf/`` (the package ``torchladar.conf``, installed with
the wheel) and Hydra finds them on its package search path, ``pkg://torchladar.conf``, so an
installed torchladar needs no checkout. :func:`compose` is what tests, notebooks, scripts and
the library itself (:meth:`torchladar.link_budget.LinkBudget.thesis_example`) call; the Hydra
application :mod:`torchladar.app` re-exports it. This module does not import the application:
the dependency goes from the app to the library only.

>>> from torchladar.compose import compose
>>> compose(["sim.pulses=4"]).sim.pulses
4
"""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Sequence

from omegaconf import DictConfig, OmegaConf

from torchladar.config import register_configs

#: the Python package that holds the YAML files (Hydra's ``pkg://`` search path)
CONF_MODULE = "torchladar.conf"
#: the same files as a directory on disk (for tools that copy or list them)
CONF_DIR = Path(__file__).resolve().parent / "conf"

register_configs()


def compose(overrides: Sequence[str] = ()) -> DictConfig:
    """Compose ``config.yaml`` with ``overrides`` (Hydra override syntax) and return it.

    Works inside a running Hydra application too (:func:`hydra_set_aside`), so the library may
    compose a reference configuration while a job runs."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_module

    with hydra_set_aside(), initialize_config_module(config_module=CONF_MODULE, version_base="1.3"):
        return hydra_compose(config_name="config", overrides=list(overrides))


@contextlib.contextmanager
def hydra_set_aside():
    """A running Hydra's global state (the application's, while a job runs or a multirun ends) set
    aside for a Hydra of our own (``initialize_config_*``), then put back as it was: the very
    GlobalHydra instance with its Hydra, and the job name, which a new Hydra sets."""
    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.utils import JobRuntime

    running = GlobalHydra.instance()
    saved = running.hydra if running.is_initialized() else None
    name = OmegaConf.select(JobRuntime.instance().conf, "name")
    running.clear()
    try:
        yield
    finally:
        GlobalHydra.set_instance(running)  # initialize_config_* put back a copy of it
        running.clear()
        if saved is not None:
            running.initialize(saved)
        if name is not None:
            JobRuntime.instance().set("name", name)
