"""Hydra callbacks of the application (``hydra.callbacks`` in ``torchladar/conf/config.yaml``).

:class:`CollectSweep` collects a multirun when it ends, as ``torchladar-collect <sweep dir>``
would (:mod:`torchladar.collect`): ``sweep.csv``, ``sweep.parquet`` and the figures in the sweep
directory, and the failed or missing jobs in the log. A multirun with a failed job is collected
too: Hydra's sweeper re-raises the first failure once the launcher has run the jobs, and Hydra
then exits 1 without calling ``on_multirun_end``, so the application's entry point
(:func:`torchladar.app.main`) collects the multiruns that started and did not end
(:func:`collect_unfinished`), whatever the launcher (the basic one runs the jobs in this process,
joblib's in worker processes; ``on_multirun_start`` and the collection run in this one). The
offline collector stays for sweeps that were interrupted, run on a cluster, or resumed.
``hydra.callbacks.collect_sweep.plots=false`` (or the sweep's ``sim.plots=false``) writes the
tables only; ``~hydra.callbacks.collect_sweep`` turns it off.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import OmegaConf

log = logging.getLogger("torchladar")

#: the multiruns of this process that started and have not ended: (callback, config)
_UNFINISHED: list[tuple["CollectSweep", Any]] = []


class CollectSweep(Callback):
    """At the end of a multirun: the sweep's tables and figures (:func:`torchladar.collect.collect_and_write`)."""

    def __init__(self, plots: bool = True):
        self.plots = plots

    def on_multirun_start(self, config: Any, **kwargs: Any) -> None:
        _UNFINISHED.append((self, config))

    def on_multirun_end(self, config: Any, **kwargs: Any) -> None:
        _UNFINISHED[:] = [(cb, cfg) for cb, cfg in _UNFINISHED if cb is not self]
        self.collect(config)

    def collect(self, config: Any) -> None:
        """Collect the sweep of the multirun ``config`` (its ``hydra.sweep.dir``)."""
        from torchladar.collect import SweepError, collect_and_write  # noqa: PLC0415

        sweep_dir = Path(config.hydra.sweep.dir)
        try:
            import pandas  # noqa: F401, PLC0415
        except ImportError:
            log.warning("the sweep was not collected: torchladar-collect needs pandas; install it with "
                        'pip install "torchladar[sweep]", then run torchladar-collect %s', sweep_dir)
            return
        try:
            plots = self.plots and bool(OmegaConf.select(config, "sim.plots", default=True))
            bad, paths = collect_and_write(sweep_dir, plots=plots, echo=log.info)
        except SweepError as err:
            log.error("the sweep was not collected: %s", err)
            return
        for path in paths:
            log.info("sweep table: %s", path)
        if bad:
            log.warning("%d job(s) of the sweep failed or are missing (listed above): a failed job's error.txt says "
                        "why, and a configuration error fails again until its override is fixed; rerun the sweep into "
                        "the same hydra.sweep.dir to compute the missing (killed) jobs and the fixed ones", bad)


def collect_unfinished() -> None:
    """Collect the multiruns of this process that started but whose ``on_multirun_end`` Hydra
    skipped (a job failed: the sweeper re-raised it); :func:`torchladar.app.main` calls it as
    Hydra's exit passes through."""
    while _UNFINISHED:
        callback, config = _UNFINISHED.pop()
        try:
            callback.collect(config)
        except Exception as err:  # noqa: BLE001 - the sweep's own failure (and exit status) comes first
            log.error("the sweep was not collected: %s: %s; run torchladar-collect %s", type(err).__name__, err,
                      OmegaConf.select(config, "hydra.sweep.dir"))
