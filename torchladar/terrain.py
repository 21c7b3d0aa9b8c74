"""Range-spread targets: a 3-D scene seen through the beam's footprint, as point scatterers per pixel.

A nadir-looking ladar at altitude ``H`` above the scene's datum rasters its beam over a square
scene; each pixel of the scan is one trial of a batch. The beam's footprint on the ground is a
Gaussian spot of ``1/e**2`` intensity radius ``w = theta*R/2``, ``theta`` the full beamwidth of
the link budget (eq. 3-4, :func:`torchladar.budget.beamwidth_sq_rad2`). A pixel's return is
the footprint integrated over what the beam meets:

* the footprint is sampled at ``S`` points (a sunflower pattern out to ``1.5*w``), each weighted
  by the beam's intensity ``exp(-2*r**2/w**2)`` (the weights sum to 1);
* at each point the beam meets the *first surface* (the ground, a roof or a crown's foliage) and,
  through a crown's gaps, the ground beneath: the foliage takes ``1 - g`` of the point's power and
  the ground ``g`` (``g`` the crown's gap fraction, the same gap on the way back);
* each piece is a point scatterer at its slant range ``sqrt((H - z)**2 + x**2 + y**2)``, with
  power ``P_ref * weight * fraction * rho/rho_ref`` (``P_ref``: the power a full footprint of
  reflectivity ``rho_ref`` returns) and a phase uniform on ``[0, 2*pi)``, drawn per pixel: a
  diffuse surface, whose scatterers' fields add with random phases into fully developed speckle
  (the single-mode heterodyne receiver sees one speckle cell).

So a sloped surface spreads a pixel's return over ``2*w*tan(slope)`` in range, a roof's edge gives
two returns (roof and ground), and a crown over ground gives a first and a last return. The scene
is a :class:`Terrain`: the built-in one (:func:`builtin_terrain`: a sloped ground, a building,
trees) or a user's height map (:meth:`Terrain.from_height_map`, a ``.npy`` array of heights [m]).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

GOLDEN_ANGLE_RAD = math.pi * (3 - math.sqrt(5))


@dataclass
class Crown:
    """A tree's crown: a spheroidal cap of foliage over the ground."""

    x_m: float
    y_m: float
    radius_m: float  # the crown's horizontal radius
    top_m: float  # the crown's top above the ground
    base_m: float  # the height of its rim above the ground (the foliage between rim and top)
    gap_fraction: float = 0.3  # the share of the beam that passes through to the ground
    reflectivity: float = 0.5  # foliage at 1.3 um (near infrared: bright)

    def height_m(self, x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        """The foliage's height above the ground at (x, y) (NaN outside the crown)."""
        r2 = ((x - self.x_m) ** 2 + (y - self.y_m) ** 2) / self.radius_m**2
        cap = self.base_m + (self.top_m - self.base_m) * torch.sqrt((1 - r2).clamp_min(0))
        return torch.where(r2 < 1, cap, torch.full_like(cap, math.nan))


@dataclass
class Terrain:
    """A square scene ``extent_m`` on a side, centred on the nadir point: the ground (a plane of
    ``slope_deg`` rising along x, or a height map), flat-roofed buildings and tree crowns."""

    extent_m: float
    slope_deg: float = 0.0
    ground_reflectivity: float = 0.3
    buildings: list[tuple[float, float, float, float, float]] = field(default_factory=list)  # x0, y0, x1, y1, height [m]
    roof_reflectivity: float = 0.4
    crowns: list[Crown] = field(default_factory=list)
    height_map: np.ndarray | None = None  # ground heights [m] on a grid over the extent (rows: y, columns: x)

    @classmethod
    def from_height_map(cls, path: str | Path | np.ndarray, extent_m: float, reflectivity: float = 0.3) -> "Terrain":
        """A user's scene: a 2-D array of surface heights [m] (a ``.npy`` file or an array) spread
        over ``extent_m``, sampled bilinearly; one surface, no crowns."""
        heights = np.load(path) if not isinstance(path, np.ndarray) else path
        if heights.ndim != 2 or min(heights.shape) < 2 or not np.all(np.isfinite(heights)):
            raise ValueError(f"a height map must be a finite 2-D array of at least 2 x 2 heights, got {heights.shape}")
        return cls(extent_m, ground_reflectivity=reflectivity, height_map=np.asarray(heights, dtype=np.float64))

    def ground_m(self, x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        """The ground's height at (x, y) [m]."""
        if self.height_map is None:
            return math.tan(math.radians(self.slope_deg)) * x
        rows, cols = self.height_map.shape
        h = torch.as_tensor(self.height_map, dtype=torch.float64)
        u = ((x / self.extent_m + 0.5) * (cols - 1)).clamp(0, cols - 1)
        v = ((y / self.extent_m + 0.5) * (rows - 1)).clamp(0, rows - 1)
        u0, v0 = u.floor().long().clamp(max=cols - 2), v.floor().long().clamp(max=rows - 2)
        fu, fv = u - u0, v - v0
        return ((1 - fu) * (1 - fv) * h[v0, u0] + fu * (1 - fv) * h[v0, u0 + 1]
                + (1 - fu) * fv * h[v0 + 1, u0] + fu * fv * h[v0 + 1, u0 + 1])

    def surfaces(self, x: torch.Tensor, y: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """What the beam meets at (x, y): the first surface's height and its reflectivity, the
        fraction of the power it takes, and the ground's height and reflectivity beneath (which
        takes the rest; a fraction of 1 leaves it nothing)."""
        ground = self.ground_m(x, y)
        first, rho = ground.clone(), torch.full_like(ground, self.ground_reflectivity)
        share = torch.ones_like(ground)
        for x0, y0, x1, y1, height in self.buildings:  # a flat roof, height above the ground at its centre
            roof = (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)
            level = self.ground_m(torch.tensor(0.5 * (x0 + x1), dtype=torch.float64),
                                  torch.tensor(0.5 * (y0 + y1), dtype=torch.float64)) + height
            first = torch.where(roof, level.expand_as(first), first)
            rho = torch.where(roof, torch.full_like(rho, self.roof_reflectivity), rho)
        for crown in self.crowns:
            top = crown.height_m(x, y)
            inside = torch.isfinite(top) & (ground + torch.nan_to_num(top) > first)
            first = torch.where(inside, ground + torch.nan_to_num(top), first)
            rho = torch.where(inside, torch.full_like(rho, crown.reflectivity), rho)
            share = torch.where(inside, torch.full_like(share, 1 - crown.gap_fraction), share)
        return first, rho, share, ground, torch.full_like(ground, self.ground_reflectivity)


def builtin_terrain(extent_m: float) -> Terrain:
    """The built-in scene, scaled to ``extent_m``: ground rising at 3 degrees along x, an 8 m
    building, and seven trees (crowns 2.5-4.5 m in radius, tops 9-15 m, gap fraction 0.3)."""
    L = extent_m
    crowns = [Crown(fx * L, fy * L, fr * L, top, 0.55 * top)
              for fx, fy, fr, top in ((-0.30, 0.25, 0.08, 12.0), (-0.12, 0.32, 0.06, 9.0), (-0.32, -0.05, 0.07, 14.0),
                                      (-0.15, 0.08, 0.09, 15.0), (0.05, 0.30, 0.05, 10.0), (0.30, 0.32, 0.07, 13.0),
                                      (-0.35, -0.33, 0.06, 11.0))]
    return Terrain(L, slope_deg=3.0, buildings=[(0.08 * L, -0.38 * L, 0.38 * L, -0.08 * L, 8.0)], crowns=crowns)


def footprint_pattern(samples: int, radius_m: float) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``samples`` points of a Gaussian footprint of ``1/e**2`` radius ``radius_m``: offsets x, y [m]
    (a sunflower pattern out to 1.5 radii, equal area per point) and intensity weights summing to 1."""
    i = torch.arange(samples, dtype=torch.float64)
    r = 1.5 * radius_m * torch.sqrt((i + 0.5) / samples)
    angle = i * GOLDEN_ANGLE_RAD
    weight = torch.exp(-2 * r**2 / radius_m**2)
    return r * torch.cos(angle), r * torch.sin(angle), weight / weight.sum()


@dataclass
class PixelScatterers:
    """Every pixel's point scatterers and the truth: ``(pixels, scatterers)`` ranges [m], powers
    [W] and phases [rad]; per pixel the power-weighted mean range of the first surface and of the
    last (the ground, or the roof where there is no gap) [m], their weighted spread (std) [m],
    the footprint centre's x, y [m] and the share of the footprint (in beam power) under foliage."""

    ranges_m: torch.Tensor
    powers_w: torch.Tensor
    phases_rad: torch.Tensor
    first_range_m: torch.Tensor
    last_range_m: torch.Tensor
    first_spread_m: torch.Tensor
    x_m: torch.Tensor
    y_m: torch.Tensor
    canopy: torch.Tensor


def _weighted(v: torch.Tensor, w: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The weighted mean and standard deviation of ``v`` along its last axis."""
    mean = (v * w).sum(-1) / w.sum(-1)
    return mean, torch.sqrt(((v - mean.unsqueeze(-1)) ** 2 * w).sum(-1) / w.sum(-1))


def scan_scatterers(terrain: Terrain, pixels: int, altitude_m: float, footprint_radius_m: float, samples: int,
                    reference_power_w: float, reference_reflectivity: float, seed: int) -> PixelScatterers:
    """The point scatterers of a ``pixels`` x ``pixels`` raster over ``terrain`` (pixel centres
    ``extent/pixels`` apart, row-major from -y), seen from ``altitude_m`` above the datum, each
    footprint sampled at ``samples`` points (:func:`footprint_pattern`): two scatterers per point,
    the first surface and the ground beneath. Phases from ``seed``."""
    L = terrain.extent_m
    centres = (torch.arange(pixels, dtype=torch.float64) + 0.5) / pixels * L - L / 2
    yc, xc = torch.meshgrid(centres, centres, indexing="ij")
    xc, yc = xc.reshape(-1, 1), yc.reshape(-1, 1)
    dx, dy, weight = footprint_pattern(samples, footprint_radius_m)
    x, y = xc + dx, yc + dy  # (pixels^2, samples)
    first, rho, share, ground, rho_ground = terrain.surfaces(x, y)
    slant = lambda z: torch.sqrt((altitude_m - z) ** 2 + x**2 + y**2)  # noqa: E731
    scale = reference_power_w / reference_reflectivity
    p_first = scale * weight * share * rho
    p_ground = scale * weight * (1 - share) * rho_ground
    ranges = torch.cat([slant(first), slant(ground)], -1)
    powers = torch.cat([p_first, p_ground], -1)
    g = torch.Generator().manual_seed(int(seed))
    phases = torch.rand(ranges.shape, generator=g, dtype=torch.float64) * (2 * math.pi)
    first_mean, first_spread = _weighted(slant(first), weight * share * rho)
    under = share < 1  # points with a gap to the ground beneath
    last_w = torch.where(under, weight * (1 - share) * rho_ground, weight * share * rho)
    last_mean, _ = _weighted(torch.where(under, slant(ground), slant(first)), last_w)
    canopy = (under.double() * weight).sum(-1)  # the share of the footprint under foliage
    return PixelScatterers(ranges, powers, phases, first_mean, last_mean, first_spread, xc.reshape(-1),
                           yc.reshape(-1), canopy)
