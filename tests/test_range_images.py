"""Range images for learning (torchladar.range_images): random scenes scanned in one batch, each
image of range spectra beside its truth."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from torchladar.config import ConfigError
from torchladar.range_images import SLOPE_RISE_M, RangeImageDataset, random_terrain

SMALL = ["experiment.scan_pixels=6", "experiment.footprint_samples=4"]
QUIET = ["sim.thermal_noise=false", "sim.shot_noise=false", "sim.dtype=float64"]


@pytest.fixture(scope="module")
def quiet_images():
    ds = RangeImageDataset.from_overrides(SMALL + QUIET, images=3, seed=5)
    return ds, [ds.image(i) for i in range(3)]


def test_an_image_holds_every_pixels_spectrum_and_truth(quiet_images):
    ds, images = quiet_images
    im = images[0]
    assert im["x"].shape == (6, 6, 42) and im["x"].is_complex()
    for key in ("first_range_m", "last_range_m", "first_beat_bin", "last_beat_bin", "canopy", "first_spread_m",
                "first_height_m", "last_height_m"):
        assert im[key].shape == (6, 6) and im[key].dtype == torch.float64 and bool(torch.isfinite(im[key]).all())
    assert bool((im["last_range_m"] >= im["first_range_m"] - 1e-9).all())  # the last surface is never nearer
    assert bool(((im["canopy"] >= 0) & (im["canopy"] <= 1)).all())


def test_images_are_reproducible_and_differ(quiet_images):
    ds, images = quiet_images
    again = ds.image(1)
    assert torch.equal(again["x"], images[1]["x"]) and torch.equal(again["first_range_m"], images[1]["first_range_m"])
    assert not torch.equal(images[0]["first_range_m"], images[1]["first_range_m"])
    ds.set_epoch(1)
    assert not torch.equal(ds.image(1)["first_range_m"], images[1]["first_range_m"])
    ds.set_epoch(0)


def test_the_truth_is_where_the_spectrum_peaks(quiet_images):
    """Noise-free: on every pixel whose footprint sees one surface (no foliage, range spread under a
    tenth of a cell), the window's strongest bin is the truth's nearest bin (measured: within 0.49
    bins; an error of one bin in the labels' origin would put it 1 bin away)."""
    _, images = quiet_images
    checked = 0
    for im in images:
        single = (im["canopy"] == 0) & (im["first_spread_m"] < 0.1 * 3e8 / (2 * 260e6))
        peak = im["x"].abs().argmax(-1).double()
        assert bool(((peak - im["first_beat_bin"]).abs()[single] <= 0.55).all())
        checked += int(single.sum())
    assert checked >= 30


def test_a_loader_batches_the_images():
    ds = RangeImageDataset.from_overrides(SMALL + QUIET, images=2, input_format="magnitude")
    batch = next(iter(torch.utils.data.DataLoader(ds, batch_size=2)))
    assert batch["x"].shape == (2, 6, 6, 42) and not batch["x"].is_complex()
    assert batch["index"].tolist() == [0, 1]


def test_random_scenes_keep_to_the_range_window():
    rng = np.random.default_rng(0)
    for extent in (10.0, 80.0, 300.0):
        t = random_terrain(rng, extent)
        assert abs(np.tan(np.radians(t.slope_deg))) * extent <= SLOPE_RISE_M + 1e-9


@pytest.mark.parametrize("kw", [dict(images=0), dict(input_format="phase")])
def test_bad_arguments_are_refused(kw):
    with pytest.raises(ConfigError):
        RangeImageDataset.from_overrides(SMALL, **kw)


def test_it_needs_the_scans_configuration():
    from torchladar.app import compose

    with pytest.raises(ConfigError, match="experiment=scan"):
        RangeImageDataset(compose([]))
