"""A scanning range imager: a raster over a 3-D scene, each pixel a trial of one batch.

The scene (:mod:`torchladar.terrain`: the built-in sloped ground, building and trees, or a user's
height map, ``experiment.height_map``) is seen from ``scene.range_m`` above its datum, nadir-looking;
``experiment.scan_pixels`` squared pixels, one footprint diameter apart unless
``experiment.extent_m`` sets the scene's side. Each pixel's footprint becomes its point scatterers
(``experiment.footprint_samples`` points, first surface and ground), whose fields add with random
phases (speckle). ``scene.input_power_dbm`` is the power a whole footprint of reflectivity
``scene.reflectivity`` returns (null: the link budget's at ``scene.range_m``). The range gate opens
three cells short of the nearest scatterer.

The batch runs once (``sim.fidelity``: auto picks beat for the I/Q receiver) with OS-CFAR (a strong
canopy return among the ground's training cells does not mask it, as cell averaging's mean would) on a
twice-oversampled spectrum (``receiver.cfar``): each pixel's detections are its returns, first to
last in range. Outputs: the first-return height and intensity images, the last-return height, the
error map against the truth (the footprint's power-weighted mean range of its first surface), the
canopy height (first minus last return where the truth has foliage over ground), and the point
cloud of first, last and all returns as LAS (laspy) and PLY. Accuracy: the first return's RMSE over
the pixels whose SNR exceeds 15 dB and whose first surface spreads less than a tenth of a cell in
range, against the root-mean-square of those pixels' Cramer-Rao bounds (each from its own SNR),
and against the per-pixel bound ``sqrt(CRLB**2 + shift**2)`` with each pixel's speckle shift
(:mod:`torchladar.speckle`: where the noise-free return of its scatterers puts the range).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import torch

from torchladar import budget as lb
from torchladar.config import ConfigError
from torchladar.constants import SPEED_OF_LIGHT_M_S
from torchladar.estimation import crlb_range_m
from torchladar.experiments._common import (Timer, derived, figure_wanted, finite, machine, pyplot, require_noise,
                                            save_figure, write_csv)
from torchladar.pointcloud import write_las, write_ply
from torchladar.scene import Scene
from torchladar.simulator import Simulator
from torchladar.speckle import speckle_shift_m
from torchladar.terrain import Terrain, builtin_terrain, scan_scatterers
from torchladar.units import dbm_to_watts

NAME = "scan"
SNR_FLOOR_DB = 15.0  # the accuracy statistics' pixels: SNR above this
FLAT_SPREAD_CELLS = 0.01  # a flat pixel: one surface, its range spread (weighted std) below this
SLOPED_SPREAD_CELLS = 0.1  # a sloped pixel: one surface, spread between the two
RETURN_GAP_CELLS = 3.0  # detections of a pixel closer than this in range are one return
CANOPY_INTERIOR = 0.9  # a canopy pixel: this share of the footprint under foliage
GATE_MARGIN_CELLS = 3.0  # the gate opens this far short of the nearest scatterer
SIDELOBE_GUARD_CELLS = 8.0  # a detection this close to a stronger one may be its range sidelobe


#: each range window's peak sidelobe level [dB] (``python -m tools.window_numbers``); taylor's is its design level
PEAK_SIDELOBE_DB = {"rect": -13.26, "hann": -31.47, "hamming": -42.68, "blackman_harris": -92.0}


def peak_sidelobe_db(cfg: Any) -> float:
    """The range window's (``receiver.window``) peak sidelobe level [dB]."""
    window = getattr(cfg.receiver, "window", "rect")
    return -float(cfg.receiver.taylor_sll_db) if window == "taylor" else PEAK_SIDELOBE_DB[window]


def footprint_radius_m(cfg: Any) -> float:
    """The footprint's ``1/e**2`` radius ``theta*R/2`` at ``scene.range_m`` [m] (eq. 3-4)."""
    s, b, R = cfg.system, cfg.budget, float(cfg.scene.range_m)
    theta = math.sqrt(lb.beamwidth_sq_rad2(s.aperture_diameter_m, R, s.wavelength_m, b.aperture_constant, b.near_field))
    return theta * R / 2


def reference_power_w(cfg: Any) -> float:
    """The power of a full footprint of reflectivity ``scene.reflectivity``: ``scene.input_power_dbm``,
    or the link budget's at ``scene.range_m``."""
    if cfg.scene.input_power_dbm is not None:
        return float(dbm_to_watts(cfg.scene.input_power_dbm))
    from torchladar.link_budget import LinkBudget

    return LinkBudget.from_config(cfg.system, cfg.scene, cfg.budget, cfg.sim.pulses, cfg.receiver).received_power_w


def terrain_of(cfg: Any, extent_m: float) -> Terrain:
    e = cfg.experiment
    return builtin_terrain(extent_m) if e.height_map is None else Terrain.from_height_map(e.height_map, extent_m)


def scan_scene(cfg: Any, terrain: Terrain | None = None) -> tuple[Scene, Any, dict[str, float]]:
    """The batch's scene (one trial per pixel), the pixels' truth and the scan's geometry, of
    ``terrain`` (None: the configured one, :func:`terrain_of`), whose side is then the scan's."""
    e, s = cfg.experiment, cfg.system
    for key, value, off in (("system.processing_window_s", getattr(s, "processing_window_s", None), None),
                            ("system.waveform", getattr(s, "waveform", "chirped_am"), "chirped_am")):
        if value != off:
            raise ConfigError(f"{key} = {value!r} is not supported by experiment=scan (its gate and range window "
                              f"take the whole chirp pulse): use {off!r}")
    radius = footprint_radius_m(cfg)
    pixels = int(e.scan_pixels)
    extent = float(e.extent_m) if e.extent_m is not None else pixels * 2 * radius
    if terrain is not None:
        extent = float(terrain.extent_m)
    altitude = float(cfg.scene.range_m)
    px = scan_scatterers(terrain if terrain is not None else terrain_of(cfg, extent), pixels, altitude, radius, int(e.footprint_samples),
                         reference_power_w(cfg), float(cfg.scene.reflectivity), int(cfg.sim.seed))
    cell = SPEED_OF_LIGHT_M_S / (2 * s.chirp_bandwidth_hz)
    gate = float(px.ranges_m.min()) - GATE_MARGIN_CELLS * cell
    depth = (s.lpf2_hz - 2 / s.pulse_length_s) * SPEED_OF_LIGHT_M_S * s.pulse_length_s / (2 * s.chirp_bandwidth_hz)
    if float(px.ranges_m.max()) - gate > depth:
        raise ValueError(f"the scene's {float(px.ranges_m.max() - px.ranges_m.min()):.1f} m of range does not fit the "
                         f"range window's {depth - GATE_MARGIN_CELLS * cell:.1f} m (system.lpf2_hz, pulse length)")
    geometry = {"pixels": pixels, "extent_m": extent, "pixel_m": extent / pixels, "footprint_radius_m": radius,
                "altitude_m": altitude, "gate_m": gate, "cell_m": cell, "scatterers_per_pixel": px.ranges_m.shape[1]}
    return Scene(px.ranges_m, gate, px.powers_w, px.phases_rad), px, geometry


def rms(v: np.ndarray) -> float:
    return float(np.sqrt(np.mean(v**2))) if v.size else math.nan


def accuracy(name: str, error: np.ndarray, crlb: np.ndarray, pick: np.ndarray, spread: np.ndarray,
             speckle: np.ndarray | None = None) -> dict[str, float]:
    """Over the pixels ``pick``: the first return's RMSE, bias and RMS Cramer-Rao bound and their
    ratio; the rms of the first surfaces' range spread and of their speckle shifts (the apparent
    range's offset from the truth, :mod:`torchladar.speckle`); the RMSE of the error less the shift
    over the RMS bound (the noise's part); and the per-pixel bound ``sqrt(CRLB**2 + shift**2)``,
    its RMS and the RMSE over it (without ``speckle``, for pixels of several surfaces: the first four)."""
    out = {f"{name}_pixels": int(pick.sum()), f"{name}_rmse_m": rms(error[pick]), f"{name}_crlb_rms_m": rms(crlb[pick]),
           f"{name}_bias_m": float(np.mean(error[pick])) if pick.any() else math.nan,
           f"{name}_spread_rms_m": rms(spread[pick])}
    out[f"{name}_rmse_over_crlb"] = out[f"{name}_rmse_m"] / out[f"{name}_crlb_rms_m"]
    if speckle is None:
        return out
    out[f"{name}_speckle_rms_m"] = rms(speckle[pick])
    out[f"{name}_bound_rms_m"] = rms(np.sqrt(crlb**2 + speckle**2)[pick])
    out[f"{name}_noise_rmse_over_crlb"] = rms((error - speckle)[pick]) / out[f"{name}_crlb_rms_m"]
    out[f"{name}_rmse_over_bound"] = out[f"{name}_rmse_m"] / out[f"{name}_bound_rms_m"]
    return out


def pixel_speckle_shifts_m(sim: Simulator, scene: Scene, pixels: int, echo=print) -> np.ndarray:
    """Each pixel's speckle shift [m] (:func:`~torchladar.speckle.speckle_shift_m`; meaningful for
    one surface). The I/Q receiver's only: the envelope detector mixes the scatterers' tones, which
    the model does not (NaN then)."""
    if sim.setup.detector != "iq":
        echo("scan: no speckle shift for the envelope receiver (the model is the linear I/Q receiver's)")
        return np.full(pixels, np.nan)
    return speckle_shift_m(sim.setup, scene, sim.level.dft_length).numpy()


def sidelobes(found: dict[str, np.ndarray], peak_sidelobe_db: float, guard_m: float) -> np.ndarray:
    """Which detections are range sidelobes of a stronger one of the same pixel: weaker than it by
    more than the window's peak sidelobe level ``peak_sidelobe_db`` (negative) less 3 dB, and
    closer than ``guard_m`` in range. A true return that weak and that close is lost with them."""
    trial, rng, power = found["trial"], found["range_m"], found["power_db"]
    order = np.lexsort((rng, trial))
    t, r, p = trial[order], rng[order], power[order]
    side = np.zeros(len(t), dtype=bool)
    most = int(np.bincount(t).max()) if len(t) else 0
    for offset in range(1, most):
        for a, b in ((slice(offset, None), slice(None, -offset)), (slice(None, -offset), slice(offset, None))):
            same = (t[a] == t[b]) & (np.abs(r[a] - r[b]) < guard_m) & (p[a] < p[b] + peak_sidelobe_db + 3.0)
            side[np.arange(len(t))[a][same]] = True
    out = np.zeros(len(t), dtype=bool)
    out[order] = side
    return out


def returns(found: dict[str, np.ndarray], gap_m: float) -> dict[str, np.ndarray]:
    """The detections merged into returns: in each pixel, detections less than ``gap_m`` apart in
    range belong to one return (a surface spread over several cells, or speckle), which takes its
    strongest detection's range, power and SNR. Sorted by pixel, then range."""
    order = np.lexsort((found["range_m"], found["trial"]))
    d = {k: v[order] for k, v in found.items()}
    new = np.ones(len(order), dtype=bool)
    new[1:] = (d["trial"][1:] != d["trial"][:-1]) | (np.diff(d["range_m"]) >= gap_m)
    label = np.cumsum(new) - 1
    best = np.full(int(label[-1]) + 1 if len(label) else 0, -1)
    by_power = np.lexsort((d["power_db"], label))  # within each return, its strongest detection last
    best[label[by_power]] = by_power
    return {k: v[best] for k, v in d.items()}


def returns_per_pixel(found: dict[str, np.ndarray], pixels: int) -> tuple[np.ndarray, ...]:
    """Each pixel's first and last return (range [m], power [dB], SNR [dB]; NaN without one) and
    its number of returns, from :func:`returns` (sorted by pixel, then range)."""
    first, last = np.full(pixels, np.nan), np.full(pixels, np.nan)
    first_db, first_snr, last_db = np.full(pixels, np.nan), np.full(pixels, np.nan), np.full(pixels, np.nan)
    trial, rng = found["trial"], found["range_m"]
    count = np.bincount(trial, minlength=pixels)
    starts = np.searchsorted(trial, np.arange(pixels))
    has = count > 0
    i0 = starts[has]
    i1 = i0 + count[has] - 1
    first[has], last[has] = rng[i0], rng[i1]
    first_db[has], last_db[has] = found["power_db"][i0], found["power_db"][i1]
    first_snr[has] = found["snr_db"][i0]
    return first, last, first_db, first_snr, last_db, count


def height_m(range_m: np.ndarray, x: np.ndarray, y: np.ndarray, altitude_m: float) -> np.ndarray:
    """The height above the datum of a return at slant range ``range_m`` over (x, y)."""
    return altitude_m - np.sqrt(np.maximum(range_m**2 - x**2 - y**2, 0.0))


def run(cfg: Any, out_dir: Path | None, echo=print) -> dict[str, Any]:
    timer = Timer()
    require_noise(cfg)
    scene, px, geo = scan_scene(cfg)
    n = geo["pixels"] ** 2
    c = derived(cfg, {"sim.trials": n, "sim.keep_spectra": False, "sim.per_trial_file": False})
    sim = Simulator(c, scene)
    echo(f"scan: {geo['pixels']} x {geo['pixels']} pixels of {geo['pixel_m']:.3f} m, footprint radius "
         f"{geo['footprint_radius_m']:.3f} m, {geo['scatterers_per_pixel']} scatterers per pixel; "
         f"fidelity {sim.fidelity} ({sim.fidelity_reason})")
    detections = Path(out_dir or Path.cwd()) / "scan_detections.parquet"
    out = sim.run(detections_file=detections)
    import pyarrow.parquet as pq

    found = {k: np.asarray(v) for k, v in pq.read_table(detections).to_pydict().items()}
    side = sidelobes(found, peak_sidelobe_db(cfg), SIDELOBE_GUARD_CELLS * geo["cell_m"])
    found = returns({k: v[~side] for k, v in found.items()}, RETURN_GAP_CELLS * geo["cell_m"])
    first, last, first_db, first_snr, last_db, count = returns_per_pixel(found, n)
    x, y = px.x_m.numpy(), px.y_m.numpy()
    H = geo["altitude_m"]
    truth_first, truth_last = px.first_range_m.numpy(), px.last_range_m.numpy()
    error = first - truth_first
    snr = 10 ** (first_snr / 10) - 1
    spread = px.first_spread_m.numpy()
    bright = (first_snr > SNR_FLOOR_DB) & np.isfinite(error)
    single = bright & (px.canopy.numpy() == 0)
    flat = single & (spread < FLAT_SPREAD_CELLS * geo["cell_m"])
    sloped = single & ~flat & (spread < SLOPED_SPREAD_CELLS * geo["cell_m"])
    crlb = crlb_range_m(torch.as_tensor(np.where(bright, snr, 1.0)), geo["cell_m"]).numpy()
    speckle = pixel_speckle_shifts_m(sim, scene, n, echo)
    interior = px.canopy.numpy() > CANOPY_INTERIOR
    two = interior & (count >= 2)
    canopy_error = (last - first) - (truth_last - truth_first)
    stats = {"sidelobes_removed": int(side.sum()), "detected_fraction": float(np.mean(count > 0)),
             "pixels_above_snr_floor": int(bright.sum()),
             **accuracy("flat", error, crlb, flat, spread, speckle),
             **accuracy("sloped", error, crlb, sloped, spread, speckle),
             **accuracy("bright", error, crlb, bright, spread),
             "canopy_pixels": int(interior.sum()), "canopy_two_returns_fraction": float(two.sum() / max(interior.sum(), 1)),
             "canopy_height_rmse_m": rms(canopy_error[two]),
             "canopy_height_bias_m": float(np.mean(canopy_error[two])) if two.any() else math.nan}
    def on(group: str, what: str) -> str:  # a group's ratio on its pixels ("{n}" in what), or that it has none
        n = stats[f"{group}_pixels"]
        return f"{stats[f'{group}_rmse_over_crlb']:.2f} on {what.format(n=n)}" if n else f"no {group} pixels"

    sloped = (f" (their surface spread {1e3 * stats['sloped_spread_rms_m']:.0f} mm rms, speckle shift "
              f"{1e3 * stats['sloped_speckle_rms_m']:.0f} mm rms; over the bound with it "
              f"{stats['sloped_rmse_over_bound']:.2f}, the noise's part over the CRLB "
              f"{stats['sloped_noise_rmse_over_crlb']:.2f})" if stats["sloped_pixels"] else "")
    echo(f"scan: first-return RMSE over CRLB (SNR > {SNR_FLOOR_DB:g} dB): {on('flat', '{n} flat pixels')}, "
         f"{on('sloped', '{n} sloped ones')}{sloped}, {on('bright', 'all {n}')}; canopy height error "
         f"{stats['canopy_height_bias_m']:+.2f} m bias, {stats['canopy_height_rmse_m']:.2f} m RMS over "
         f"{int(two.sum())} of {stats['canopy_pixels']} canopy pixels with two returns")
    heights = {name: height_m(r, x, y, H) for name, r in (("true_first", truth_first), ("true_last", truth_last),
                                                            ("first", first), ("last", last))}
    csv_name = write_csv(out_dir, NAME, ["pixel", "x_m", "y_m", "true_first_height_m", "true_last_height_m",
                                         "first_height_m", "last_height_m", "first_error_m", "first_snr_db",
                                         "first_power_db", "returns", "canopy_share", "surface_spread_m",
                                         "speckle_shift_m"],
                         zip(range(n), x, y, heights["true_first"], heights["true_last"], heights["first"],
                             heights["last"], error, first_snr, first_db, count, px.canopy.numpy(), spread, speckle))
    files = [csv_name, detections.name] if out_dir is not None else []
    if out_dir is not None:
        files += _point_clouds(found, x, y, H, Path(out_dir))
    if figure_wanted(cfg, out_dir):
        images = {"true first-surface height [m]": height_m(truth_first, x, y, H),
                  "first-return height [m]": height_m(first, x, y, H),
                  "first-return error [mm]": 1e3 * error,
                  "first-return intensity [dB]": first_db,
                  "last-return height [m]": height_m(last, x, y, H),
                  "canopy height, first - last [m]": np.where(two, last - first, np.nan)}
        files.append(_figure(images, geo, out_dir))
    if not out_dir:
        detections.unlink(missing_ok=True)
    return finite({"name": NAME, **geo, **stats, "fidelity": sim.fidelity, "output_snr_db": out.results["output_snr_db"],
                   "csv": csv_name, "files": files, "runtime_s": timer.elapsed_s, "machine": machine()})


def _point_clouds(found: dict[str, np.ndarray], x: np.ndarray, y: np.ndarray, altitude_m: float,
                  out_dir: Path) -> list[str]:
    """Every return as a point (return numbers first to last per pixel): scan_returns.las and .ply."""
    trial, rng, power = found["trial"], found["range_m"], found["power_db"]  # sorted by pixel, then range
    counts = np.bincount(trial, minlength=len(x))
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    number = np.arange(len(trial)) - starts[trial] + 1
    px, py = x[trial], y[trial]
    pz = height_m(rng, px, py, altitude_m)
    files = [write_ply(out_dir / "scan_returns.ply", px, py, pz, power, number, counts[trial]).name]
    try:
        files.append(write_las(out_dir / "scan_returns.las", px, py, pz, power, number, counts[trial]).name)
    except ImportError as err:
        print(f"scan: no LAS file ({err})")
    return files


def _figure(images: dict[str, np.ndarray], geo: dict[str, float], out_dir: Path) -> str:
    plt = pyplot()
    fig, axes = plt.subplots(2, 3, figsize=(13, 8))
    half = geo["extent_m"] / 2
    side = geo["pixels"]
    for ax, (title, image) in zip(axes.flat, images.items()):
        img = image.reshape(side, side)
        finite_px = img[np.isfinite(img)]
        kw = {}
        if "error" in title and finite_px.size:
            lim = float(np.percentile(np.abs(finite_px), 99))
            kw = {"cmap": "RdBu_r", "vmin": -lim, "vmax": lim}
        im = ax.imshow(img, origin="lower", extent=(-half, half, -half, half), **kw)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        fig.colorbar(im, ax=ax, label=title)
    return save_figure(fig, out_dir, NAME)
