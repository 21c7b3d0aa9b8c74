"""Helpers shared by the chapter-5 experiments: derived configs, CSV and figure output, dB.

Not an experiment (the registry imports ``torchladar.experiments.<name>`` by name; names
starting with ``_`` are helpers).
"""

from __future__ import annotations

import csv
import time
from pathlib import Path
from typing import Any, Iterable, Sequence

from omegaconf import OmegaConf

from torchladar.config import ConfigError
from torchladar.levels import COST_ORDER, NOISE_FREE_LEVELS
from torchladar.units import finite_db, finite_or_null

THESIS_CHARGE_C = 1.6e-19  # the thesis's rounded electron charge (section 3.3, section 5.3)
#: the changes that make a run noise-free: the photodiode's thermal and shot noise off, and no LO
#: intensity noise (``system.lo_rin_db_hz`` is its own switch, docs/physics.md section 5)
NOISE_FREE = {"sim.thermal_noise": False, "sim.shot_noise": False, "system.lo_rin_db_hz": None}
#: the levels that draw noise, cheapest first
NOISY_LEVELS = tuple(level for level in COST_ORDER if level not in NOISE_FREE_LEVELS)


def _either(names: Sequence[str]) -> str:
    return names[0] if len(names) == 1 else f"{', '.join(names[:-1])} or {names[-1]}"


def require_fidelity(cfg: Any, allowed: Sequence[str], why: str) -> None:
    """A one-line :class:`~torchladar.config.ConfigError` unless ``sim.fidelity`` is one of ``allowed``:
    ``sim.fidelity = <value> is invalid for experiment=<name>: <why>: use <allowed>``."""
    fidelity = cfg.sim.fidelity
    if fidelity not in allowed:
        raise ConfigError(f"sim.fidelity = {fidelity!r} is invalid for experiment={cfg.experiment.name}: {why}: "
                          f"use {_either(list(allowed))}")


def require_noise(cfg: Any) -> None:
    """Refuse a level without noise (:data:`NOISE_FREE_LEVELS`) for an experiment that measures noise
    statistics (detections, false alarms, output SNR, range errors) from simulated spectra: budget's
    spectrum is the noise-free expectation, so it would score every point as noise-free. ``auto`` is
    let through: the experiment's noisy runs build their simulator with :func:`noisy_simulator`."""
    fidelity = cfg.sim.fidelity
    require_fidelity(cfg, NOISY_LEVELS + ("auto",),
                     f"it measures noise in simulated spectra, and {fidelity} draws none (its spectrum is the "
                     "noise-free expectation)")


def noisy_simulator(cfg: Any, **kw: Any):
    """:meth:`Simulator.from_config(cfg, **kw) <torchladar.simulator.Simulator.from_config>` for a run whose
    noise is measured: ``sim.fidelity = auto`` then picks no level without noise (budget, exact by
    construction for the I/Q receiver, is noise-free), but the cheapest one that draws noise and is
    valid here by auto's own rules. A level configured by name is left to :func:`require_noise`."""
    from torchladar.simulator import Simulator

    return Simulator.from_config(cfg, noisy=True, **kw)


def derived(cfg: Any, changes: dict[str, Any] | None = None, **kw: Any) -> Any:
    """A copy of ``cfg`` with dotted keys changed, e.g. ``{"system.lo_power_w": 5e-3}``."""
    out = cfg.copy()
    for key, value in {**(changes or {}), **{k.replace("__", "."): v for k, v in kw.items()}}.items():
        OmegaConf.update(out, key, value, merge=False)
    return out


def db(x: float | None) -> float | None:
    """``10*log10(x)``; ``None`` for ``None``, zero, negative or non-finite ``x``."""
    return None if x is None else finite_db(float(x))


def dbm(power_w: float | None) -> float | None:
    v = db(power_w)
    return None if v is None else v + 30.0


def finite(x: Any) -> Any:
    """JSON-safe: non-finite floats become ``None`` (:func:`~torchladar.units.finite_or_null`)."""
    return finite_or_null(x)


def write_csv(out_dir: Path | None, name: str, header: Sequence[str], rows: Iterable[Sequence[Any]]) -> str | None:
    """Write ``<out_dir>/<name>.csv``; returns its file name (``None`` without an out_dir)."""
    if out_dir is None:
        return None
    path = Path(out_dir) / f"{name}.csv"
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        for r in rows:
            w.writerow(["" if v is None else (f"{v:.6g}" if isinstance(v, float) else v) for v in r])
    return path.name


def figure_wanted(cfg: Any, out_dir: Path | None) -> bool:
    return out_dir is not None and bool(cfg.sim.plots)


def pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def ci_errorbar(ax, x, points: Sequence[dict], value: str, interval: str, **kw) -> None:
    """Draw ``points``' ``value`` against ``x`` with error bars from their ``interval`` ``[low, high]``
    (the 95 % interval of a simulated output SNR); an unknown value or bound (None) draws none."""
    y = [float("nan") if p[value] is None else p[value] for p in points]
    below = [v - (p[interval][0] if p[interval][0] is not None else v) for v, p in zip(y, points)]
    above = [(p[interval][1] if p[interval][1] is not None else v) - v for v, p in zip(y, points)]
    ax.errorbar(x, y, yerr=[below, above], **kw)


def save_figure(fig, out_dir: Path, name: str) -> str:
    path = Path(out_dir) / f"{name}.png"
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    pyplot().close(fig)
    return path.name


class Timer:
    def __init__(self):
        self.start = time.perf_counter()

    @property
    def elapsed_s(self) -> float:
        return time.perf_counter() - self.start


def machine() -> dict[str, Any]:
    """Where a run ran, for results.json (absolute times only with their machine)."""
    import os

    import torch

    from torchladar.host import cpu_name

    return {"cpu": cpu_name(), "logical_cpus": os.cpu_count(), "torch_threads": torch.get_num_threads(),
            "torch": torch.__version__, "cuda": torch.cuda.get_device_name(0) if torch.cuda.is_available() else None}
