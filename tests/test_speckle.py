"""The speckle shift of a range-spread surface (torchladar/speckle.py) against the beat level's
exact noise-free window, filters and range gate included."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from torchladar.app import compose
from torchladar.budget import range_from_beat_m
from torchladar.constants import SPEED_OF_LIGHT_M_S
from torchladar.estimation import interpolate_peak
from torchladar.experiments._common import derived
from torchladar.experiments.scan import FLAT_SPREAD_CELLS, SLOPED_SPREAD_CELLS, scan_scene
from torchladar.scene import Scene
from torchladar.simulator import Simulator
from torchladar.speckle import scatterer_tones, speckle_shift_m


def small_scan(*overrides: str):
    cfg = compose(["experiment=scan", "experiment.scan_pixels=8", "experiment.footprint_samples=8",
                   "sim.plots=false", *overrides])
    scene, px, geo = scan_scene(cfg)
    sim = Simulator(derived(cfg, {"sim.trials": geo["pixels"] ** 2, "sim.keep_spectra": False}), scene)
    return sim, scene, px, geo


def exact_apparent_m(sim: Simulator, scene: Scene) -> np.ndarray:
    """The range where the zoom refinement puts the peak of the beat level's exact noise-free window."""
    su = sim.setup
    k, delta = interpolate_peak(su.windowed(sim.level.tone_bins(scene)), "zoom", sim.level.dft_length, su.range_window)
    at = k.double() + delta.double() + su.window_bins.start
    return range_from_beat_m(at / su.window_s, su.chirp_rate_hz_s, scene.gate_m).numpy()


def test_the_speckle_shift_is_where_the_exact_noise_free_window_peaks(one_thread):
    """On one-surface pixels spread over 0.01-0.1 cell, the modelled shift (flat front end, tones
    from t = 0) follows the exact chain's noise-free peak less the truth within 5 % rms of the
    shift itself (4.0 % here, 1.0 mm of 25 mm, of which 0.08 mm is a common offset: the model takes
    the front end's response across the chirp as flat, which shapes the exact tones' peaks)."""
    sim, scene, px, geo = small_scan()
    assert sim.fidelity == "beat"
    shift = speckle_shift_m(sim.setup, scene, sim.level.dft_length).numpy()
    exact = exact_apparent_m(sim, scene) - px.first_range_m.numpy()
    spread = px.first_spread_m.numpy()
    sloped = (px.canopy.numpy() == 0) & (spread >= FLAT_SPREAD_CELLS * geo["cell_m"]) & (
        spread < SLOPED_SPREAD_CELLS * geo["cell_m"])
    assert sloped.sum() >= 20
    rms = lambda v: float(np.sqrt(np.mean(v**2)))  # noqa: E731
    assert rms(shift[sloped]) > 0.5 * rms(spread[sloped])  # speckle moves the range by about the spread
    assert rms((shift - exact)[sloped]) < 0.05 * rms(shift[sloped])
    assert np.corrcoef(shift[sloped], exact[sloped])[0, 1] > 0.99


def test_a_point_target_has_no_speckle_shift_and_two_equal_ones_split_the_difference(short_cfg):
    """One scatterer: no shift, whatever its phase. Two of equal power 0.05 cell apart: in phase,
    the apparent range is their mean (shift 0); with a phase difference the sum of two close tones
    still peaks at their mean (|Y| symmetric about it), to first order in their separation."""
    sim = Simulator.from_config(short_cfg("receiver.detector=iq", "sim.fidelity=beat"))
    su = sim.setup
    cell = SPEED_OF_LIGHT_M_S / (2 * su.system.chirp_bandwidth_hz)
    r0 = float(sim.scene.range_m)
    for phases in ([0.3], [0.0, 0.0], [0.0, 1.0]):
        n = len(phases)
        ranges = torch.tensor([[r0 + 0.05 * cell * i for i in range(n)]], dtype=torch.float64)
        powers = torch.full((1, n), 1e-9, dtype=torch.float64)
        scene = Scene(ranges, sim.scene.gate_m, powers, torch.tensor([phases], dtype=torch.float64))
        shift = float(speckle_shift_m(su, scene, sim.level.dft_length))
        assert abs(shift) < 1e-3 * cell, (phases, shift / cell)


@pytest.mark.parametrize("phase_rad", [0.0, 1.0, 2.5])
def test_an_unequal_pair_is_shifted_as_the_first_order_says(short_cfg, phase_rad):
    """Two scatterers 0.05 cell apart, the far one 4x stronger, at three relative phases: the shift
    is the first-order ``Re(X/Y)`` (the module's docstring; 0.07-0.24 of their separation here)
    within 2 % of the separation (the second-order terms)."""
    sim = Simulator.from_config(short_cfg("receiver.detector=iq", "sim.fidelity=beat"))
    su = sim.setup
    d = 0.05 * SPEED_OF_LIGHT_M_S / (2 * su.system.chirp_bandwidth_hz)
    r0 = float(sim.scene.range_m)
    ranges = torch.tensor([[r0, r0 + d]], dtype=torch.float64)
    scene = Scene(ranges, sim.scene.gate_m, torch.tensor([[1e-9, 4e-9]], dtype=torch.float64),
                  torch.tensor([[0.0, phase_rad]], dtype=torch.float64))
    shift = float(speckle_shift_m(su, scene, sim.level.dft_length))
    c, nu = (v[0] for v in scatterer_tones(su, scene))
    c = c * torch.exp(1j * math.pi * nu)  # the tones' phases at the pulse's centre
    r_bar = float((c.abs() ** 2 * ranges[0]).sum() / (c.abs() ** 2).sum())
    first_order = float(((c * (ranges[0] - r_bar)).sum() / c.sum()).real)
    assert abs(first_order) > 0.05 * d
    assert shift == pytest.approx(first_order, abs=0.02 * d)
