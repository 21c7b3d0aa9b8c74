"""Range images for learning: scans of random 3-D scenes, each sample an image of range spectra
beside its truth.

:class:`RangeImageDataset` yields one scan per item: a random :class:`~torchladar.terrain.Terrain`
(:func:`random_terrain`: a sloped ground, flat-roofed buildings, tree crowns over the ground),
seen as ``experiment=scan`` sees the built-in one (:func:`torchladar.experiments.scan.scan_scene`:
each pixel a trial, its footprint's point scatterers with random phases, speckle and all), simulated
in one batch at ``sim.fidelity`` (``auto``: beat, exact for the I/Q receiver)::

    from torchladar.range_images import RangeImageDataset
    ds = RangeImageDataset.from_overrides(["experiment.scan_pixels=16"], images=100)
    loader = torch.utils.data.DataLoader(ds, batch_size=8)
    for batch in loader:   # batch["x"]: (8, 16, 16, K) complex range spectra, batch["first_beat_bin"]: (8, 16, 16)
        ...

The overrides compose ``experiment=scan`` (its system, receiver and scene: the I/Q receiver, a 4 us
chirp of 260 MHz, 0.58 m cells); ``experiment.scan_pixels``, ``experiment.footprint_samples`` and
``experiment.extent_m`` size the images. An item is a dict:

=====================  =========================================================================
``x``                  the range-window spectrum of every pixel ``(H, W, K)`` (complex, or ``|Y|``
                       with ``input_format="magnitude"``), integrated over ``sim.pulses``
``first_range_m``      the truth: each footprint's power-weighted mean range of its first surface
                       (ground, roof or foliage) [m] ``(H, W)``, float64
``last_range_m``       the same of its last surface (the ground beneath a crown's gaps, else the first)
``first_beat_bin``     ``first_range_m`` as a fractional window bin (0: the first bin of the range
                       window, 1/T Hz each, eq. 3-22); ``last_beat_bin`` likewise
``canopy``             the share of each footprint (in beam power) under foliage ``(H, W)``
``first_spread_m``     the first surface's power-weighted range spread (std) over the footprint [m]
``first_height_m``     the first surface's height above the datum [m]; ``last_height_m`` likewise
``gate_m``             the image's range gate [m] (3 cells short of its nearest scatterer)
``index``              the image's index in the epoch
=====================  =========================================================================

Reproducibility: image ``i`` of epoch ``e`` is a pure function of ``(seed, e, i)``; its terrain
comes from ``numpy.random.SeedSequence(seed, spawn_key=(e, i))`` and its phases and noise from
``sim.seed`` set from the same sequence. DataLoader workers split an epoch's images between them.
"""

from __future__ import annotations

import math
from typing import Any, Iterator, Sequence

import numpy as np
import torch
from torch.utils.data import get_worker_info

from torchladar.budget import beat_frequency_hz
from torchladar.epochs import EpochDataset, whole_number
from torchladar.terrain import Crown, Terrain
from torchladar.waveform import chirp_rate_hz_s

#: the random scenes' ranges: slope [deg], buildings per scene, their height [m], crowns per scene,
#: their radius (a share of the side), top [m] and gap fraction
SLOPE_DEG = (-5.0, 5.0)
SLOPE_RISE_M = 5.0  # and the ground rises at most this much across the scene (a large scene keeps to the window)
BUILDINGS = (0, 2)
BUILDING_HEIGHT_M = (3.0, 10.0)
CROWNS = (0, 6)
CROWN_RADIUS = (0.05, 0.12)
CROWN_TOP_M = (6.0, 14.0)
GAP_FRACTION = (0.2, 0.4)
INPUT_FORMATS = ("complex", "magnitude")


def random_terrain(rng: np.random.Generator, extent_m: float) -> Terrain:
    """A random scene ``extent_m`` on a side: ground at a slope uniform in :data:`SLOPE_DEG` (at
    most :data:`SLOPE_RISE_M` across the scene), up to
    two flat-roofed buildings (sides 15-40 % of the extent) and up to six crowns (tops uniform in
    :data:`CROWN_TOP_M`, the rim at 55 % of the top, as the built-in scene's)."""
    L = float(extent_m)
    buildings = []
    for _ in range(int(rng.integers(BUILDINGS[0], BUILDINGS[1] + 1))):
        w, d = rng.uniform(0.15, 0.4, 2) * L
        x0, y0 = rng.uniform(-L / 2, L / 2 - w), rng.uniform(-L / 2, L / 2 - d)
        buildings.append((float(x0), float(y0), float(x0 + w), float(y0 + d), float(rng.uniform(*BUILDING_HEIGHT_M))))
    crowns = []
    for _ in range(int(rng.integers(CROWNS[0], CROWNS[1] + 1))):
        top = float(rng.uniform(*CROWN_TOP_M))
        crowns.append(Crown(float(rng.uniform(-0.45, 0.45) * L), float(rng.uniform(-0.45, 0.45) * L),
                            float(rng.uniform(*CROWN_RADIUS) * L), top, 0.55 * top, float(rng.uniform(*GAP_FRACTION))))
    steepest = min(SLOPE_DEG[1], math.degrees(math.atan(SLOPE_RISE_M / L)))
    slope = float(np.clip(rng.uniform(*SLOPE_DEG), -steepest, steepest))
    return Terrain(L, slope_deg=slope, buildings=buildings, crowns=crowns)


def beat_bin(cfg: Any, range_m: torch.Tensor, gate_m: float, first_bin: int) -> torch.Tensor:
    """A range as a fractional range-window bin: its beat ``2*k*(R - gate)/c``
    (:func:`torchladar.budget.beat_frequency_hz`, eq. 3-22) times the pulse length ``T``, less the
    window's first bin (as :mod:`torchladar.data` labels its samples)."""
    return beat_frequency_hz(range_m, chirp_rate_hz_s(cfg.system), gate_m) * cfg.system.pulse_length_s - first_bin


class RangeImageDataset(EpochDataset):
    """Scans of random scenes, one image per item (see the module docstring)."""

    item_method = "image"

    def __init__(self, cfg: Any, images: int = 64, seed: int = 0, input_format: str = "complex"):
        from torchladar.config import ConfigError
        from torchladar.experiments.scan import footprint_radius_m

        if getattr(getattr(cfg, "experiment", None), "name", None) != "scan":
            raise ConfigError("RangeImageDataset needs the scan's configuration (experiment=scan; "
                              "RangeImageDataset.from_overrides composes it)")
        if input_format not in INPUT_FORMATS:
            raise ConfigError(f"input_format = {input_format!r} is invalid: use one of {', '.join(INPUT_FORMATS)}")
        if not (isinstance(images, int) and images >= 1):
            raise ConfigError(f"images = {images!r} is invalid: must be a positive integer")
        super().__init__()
        self.cfg, self.images, self.seed, self.input_format = cfg, images, whole_number(seed, "seed"), input_format
        e = cfg.experiment
        self.pixels = int(e.scan_pixels)
        self.extent_m = float(e.extent_m) if e.extent_m is not None else self.pixels * 2 * footprint_radius_m(cfg)

    @classmethod
    def from_overrides(cls, overrides: Sequence[str] = (), **kw: Any) -> "RangeImageDataset":
        """The dataset of ``experiment=scan`` composed with ``overrides``."""
        from torchladar.app import compose

        return cls(compose(["experiment=scan", "sim.plots=false", *overrides]), **kw)

    def __len__(self) -> int:
        return self.images

    def __iter__(self) -> Iterator[dict[str, torch.Tensor]]:
        info = get_worker_info()
        first, step = (0, 1) if info is None else (info.id, info.num_workers)
        for i in range(first, self.images, step):
            yield self.image(i)

    def image(self, index: int, epoch: int | None = None) -> dict[str, torch.Tensor]:
        """Image ``index`` of ``epoch`` (None: the dataset's, :meth:`set_epoch`): a random scene
        scanned and simulated in one batch."""
        index, epoch = whole_number(index, "image index"), self.epoch if epoch is None else whole_number(epoch, "epoch")
        from torchladar.experiments._common import derived
        from torchladar.experiments.scan import height_m, scan_scene
        from torchladar.simulator import Simulator

        seq = np.random.SeedSequence(self.seed, spawn_key=(int(epoch), int(index)))
        rng = np.random.default_rng(seq)
        sim_seed = int(seq.generate_state(2, dtype=np.uint64)[1] >> np.uint64(1))
        terrain = random_terrain(rng, self.extent_m)
        cfg = derived(self.cfg, {"sim.seed": sim_seed, "experiment.extent_m": self.extent_m,
                                 "sim.trials": self.pixels**2, "receiver.cfar.method": "none",
                                 "sim.per_trial_file": False})
        scene, px, geo = scan_scene(cfg, terrain)
        sim = Simulator(cfg, scene)
        y = sim.run(progress=False).spectrum
        shape = (self.pixels, self.pixels)
        x = y.reshape(*shape, -1)
        first_bin = sim.level.setup.window_bins.start
        out = {"x": x.abs() if self.input_format == "magnitude" else x, "canopy": px.canopy.reshape(shape),
               "first_spread_m": px.first_spread_m.reshape(shape),
               "gate_m": torch.tensor(geo["gate_m"], dtype=torch.float64), "index": torch.tensor(index)}
        for name, r in (("first", px.first_range_m), ("last", px.last_range_m)):
            out[f"{name}_range_m"] = r.reshape(shape)
            out[f"{name}_beat_bin"] = beat_bin(cfg, r, geo["gate_m"], first_bin).reshape(shape)
            height = height_m(r.numpy(), px.x_m.numpy(), px.y_m.numpy(), geo["altitude_m"])
            out[f"{name}_height_m"] = torch.from_numpy(height).reshape(shape)
        return out

