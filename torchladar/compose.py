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

from pathlib import Path
from typing import Sequence

from omegaconf import DictConfig

from torchladar.config import register_configs

#: the Python package that holds the YAML files (Hydra's ``pkg://`` search path)
CONF_MODULE = "torchladar.conf"
#: the same files as a directory on disk (for tools that copy or list them)
CONF_DIR = Path(__file__).resolve().parent / "conf"

register_configs()


def compose(overrides: Sequence[str] = ()) -> DictConfig:
    """Compose ``config.yaml`` with ``overrides`` (Hydra override syntax) and return it.

    Works inside a running Hydra application too (its global state is set aside and restored),
    so the library may compose a reference configuration while a job runs."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_module
    from hydra.core.global_hydra import GlobalHydra

    running = GlobalHydra.instance()
    saved = running.hydra if running.is_initialized() else None
    if saved is not None:
        running.clear()
    try:
        with initialize_config_module(config_module=CONF_MODULE, version_base="1.3"):
            return hydra_compose(config_name="config", overrides=list(overrides))
    finally:
        if saved is not None:
            GlobalHydra.instance().clear()
            GlobalHydra.instance().initialize(saved)
