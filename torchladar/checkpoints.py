"""Finished trial chunks on disk, so that an interrupted run resumes where it stopped.

Each chunk's integrated spectra and taps are saved as ``chunk_<first trial>_<key>.pt`` in the
run's ``partial/`` directory, with ``PARTIAL.json`` saying how far the run got. The key is a hash
of everything that determines a chunk (the resolved configuration without ``sim.plots``,
``sim.resume`` and ``sim.max_runtime_s``, the scene, the chunk size and the fidelity), so a rerun of another configuration
never loads them. Chunks are independent (per-trial random streams, :mod:`torchladar.rng`), so a
resumed run equals an uninterrupted one. The directory is removed when the run completes.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import os
import shutil
from pathlib import Path
from typing import Any

import torch

log = logging.getLogger("torchladar")


class Checkpoints:
    """The finished chunks of one run in ``directory``."""

    def __init__(self, directory: Path | str, cfg: Any, scene, fidelity: str, chunk: int, chunks: int):
        from omegaconf import OmegaConf

        self.dir = Path(directory)
        self.dir.mkdir(parents=True, exist_ok=True)
        data = dataclasses.asdict(cfg) if dataclasses.is_dataclass(cfg) else OmegaConf.to_container(cfg, resolve=True)
        data["sim"].pop("plots", None)
        data["sim"].pop("resume", None)
        data["sim"].pop("max_runtime_s", None)  # a limit, not a result
        key = json.dumps([data, (scene.range_m.tolist(), scene.input_power_w.tolist()), chunk, fidelity,
                          "directions stacked"], sort_keys=True, default=str)
        self.key = hashlib.sha256(key.encode()).hexdigest()[:16]
        self.chunks, self.loaded, self.saved, self.corrupt = chunks, 0, 0, 0
        self._mark()

    def _path(self, first: int) -> Path:
        return self.dir / f"chunk_{first:09d}_{self.key}.pt"

    def load(self, first: int) -> tuple[torch.Tensor, dict] | None:
        """The chunk starting at trial ``first``, or None if it is not done. A chunk file that
        cannot be read (truncated, empty, garbage) is reported by name, moved aside as
        ``<name>.corrupt`` and computed again."""
        path = self._path(first)
        if not path.exists():
            return None
        try:
            data = torch.load(path, weights_only=True)
            spectrum, taps = data["spectrum"], data["taps"]
            if not isinstance(spectrum, torch.Tensor) or not isinstance(taps, dict):
                raise TypeError("not a chunk")
        except Exception as err:  # noqa: BLE001 - any unreadable file is recomputed, never trusted
            aside = path.with_name(path.name + ".corrupt")
            os.replace(path, aside)
            log.warning("checkpoint %s could not be read (%s: %s); moved to %s and recomputed", path,
                        type(err).__name__, str(err).splitlines()[0] if str(err) else "", aside.name)
            self.corrupt += 1
            return None
        self.loaded += 1
        return spectrum, taps

    def save(self, first: int, y: torch.Tensor, taps: dict) -> None:
        tmp = self._path(first).with_suffix(".tmp")
        torch.save({"spectrum": y.cpu(), "taps": {k: v.cpu() for k, v in taps.items()}}, tmp)
        os.replace(tmp, self._path(first))
        self.saved += 1
        self._mark()

    def _mark(self) -> None:
        done = len(list(self.dir.glob(f"chunk_*_{self.key}.pt")))
        (self.dir / "PARTIAL.json").write_text(json.dumps(
            {"status": "partial", "chunks_done": done, "chunks_total": self.chunks, "key": self.key}))

    def finish(self) -> None:
        shutil.rmtree(self.dir, ignore_errors=True)

    @staticmethod
    def discard(directory: Path | str) -> None:
        """Remove the chunks of earlier runs (``sim.resume=false``: recompute everything)."""
        shutil.rmtree(directory, ignore_errors=True)
