"""The per-trial table of a run: one row per trial and chirp direction, in Parquet.

A run writes it a row group per trial chunk as the chunks finish (so it never holds all the
trials, :mod:`torchladar.readout`), into a temporary file that is renamed into place when the
run completes: a ``per_trial.parquet`` that exists is whole. ``results.json`` names it as
``simulation.per_trial_file``. Columns:

=====================  ======================================================================
``trial``              the trial's index (int64)
``chirp``              ``up`` or ``down`` (an ``up_down`` run has a row for each; its range
                       estimate, ``range_*`` in results.json, is the mean of the two)
``true_range_m``       the true range [m]
``range_estimate_m``   this direction's range estimate (``receiver.estimator``) [m]
``signal_power_a2``    ``|Y|^2`` at the bin of the true beat [A^2]
``peak_power_a2``      ``|Y|^2`` of the strongest bin [A^2]
``noise_floor_a2``     mean ``|Y|^2`` more than 8 bins from the strongest bin: the detector's
                       noise level [A^2]
``noise_power_a2``     mean ``|Y|^2`` more than 8 bins from the true beat's bin: the output
                       SNR's noise level [A^2]
``detected``           the detector's decision (bool; ``docs/conventions.md``)
=====================  ======================================================================

results.json's figures follow from these rows: ``detection_probability`` is the mean of
``detected``, ``signal_power`` the mean of ``signal_power_a2`` and, where every trial has the same
true beat (the far bins are as many in each), ``noise_power`` the mean of ``noise_power_a2``.

>>> import pandas as pd  # doctest: +SKIP
>>> df = pd.read_parquet(results["simulation"]["per_trial_file"])  # doctest: +SKIP
>>> df.groupby("chirp").detected.mean()  # doctest: +SKIP
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import torch

FILE = "per_trial.parquet"
DETECTIONS_FILE = "detections.parquet"
COLUMNS = ("trial", "chirp", "true_range_m", "range_estimate_m", "signal_power_a2", "peak_power_a2",
           "noise_floor_a2", "noise_power_a2", "detected")


class TableWriter:
    """Writes a Parquet table to ``path`` a row group at a time: :meth:`write` one trial
    chunk's rows, :meth:`close` to put the file in place (:meth:`abort` removes the unfinished
    one). ``fields``: ``(name, pyarrow type)`` in column order, one of them ``chirp``, filled
    from ``chirps`` (the run's chirp directions, one block of rows each)."""

    def __init__(self, path: Path | str, fields: list[tuple[str, object]], chirps: list[str]):
        import pyarrow as pa  # noqa: PLC0415
        import pyarrow.parquet as pq  # noqa: PLC0415

        self.path, self.chirps = Path(path), chirps
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.tmp = self.path.with_name(f".{self.path.name}.{os.getpid()}.tmp")
        self._pa = pa
        self.schema = pa.schema(fields)
        self.writer = pq.ParquetWriter(self.tmp, self.schema)
        pa.array(np.empty(0))  # pyarrow loads pandas (where installed) at its first array: here, not in a chunk

    def write(self, rows: list[dict[str, torch.Tensor]]) -> None:
        """One trial chunk: a dict of equally long columns per chirp direction (``chirp`` aside)."""
        pa = self._pa
        for chirp, cols in zip(self.chirps, rows):
            n = len(cols["trial"])
            arrays = [pa.array([chirp] * n, type=f.type) if f.name == "chirp" else pa.array(_numpy(cols[f.name]), type=f.type)
                      for f in self.schema]
            self.writer.write_table(pa.Table.from_arrays(arrays, schema=self.schema))

    def close(self) -> Path:
        self.writer.close()
        os.replace(self.tmp, self.path)
        return self.path

    def abort(self) -> None:
        try:
            self.writer.close()
        finally:
            self.tmp.unlink(missing_ok=True)


def per_trial_writer(path: Path | str, chirps: list[str]) -> TableWriter:
    """The per-trial table (see the module docstring)."""
    import pyarrow as pa  # noqa: PLC0415

    types = {"trial": pa.int64(), "chirp": pa.string(), "detected": pa.bool_()}
    return TableWriter(path, [(c, types.get(c, pa.float64())) for c in COLUMNS], chirps)


def detection_writer(path: Path | str, chirps: list[str], doppler: bool = False) -> TableWriter:
    """The CFAR detections (:mod:`torchladar.cfar`), a row per detection: ``trial``, ``chirp``,
    ``range_m``, ``power_db`` (``|Y|^2`` in dB re 1 A^2), ``snr_db`` (over the CFAR's noise
    level) and ``target`` (the matched target's index, or -1); ``doppler``
    (``receiver.cfar.doppler``, the range-Doppler map's detections): ``doppler_hz`` and
    ``velocity_m_s`` (positive receding) before ``target``."""
    import pyarrow as pa  # noqa: PLC0415

    extra = [("doppler_hz", pa.float64()), ("velocity_m_s", pa.float64())] if doppler else []
    return TableWriter(path, [("trial", pa.int64()), ("chirp", pa.string()), ("range_m", pa.float64()),
                              ("power_db", pa.float64()), ("snr_db", pa.float64()), *extra, ("target", pa.int64())],
                       chirps)


def _numpy(t: torch.Tensor) -> np.ndarray:
    t = t.detach().cpu()
    return t.numpy() if t.dtype == torch.bool else t.to(torch.int64 if not t.is_floating_point() else
                                                        torch.float64).numpy()
