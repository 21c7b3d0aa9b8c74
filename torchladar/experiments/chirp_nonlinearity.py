"""Chirp nonlinearity (docs/physics.md, section 6): the noise-free range spectrum of a linear chirp,
of a nonlinear one (``system.chirp_nonlinearity_*`` as configured, an ideal linear reference) and
of the same chirp with the reference-chirp correction (``system.reference_correction``), per
receiver of ``experiment.receivers``; their peak sidelobe level and -3 dB width.

The range spectrum is the range window's DFT bins; the metrics read it interpolated 16 times
between the bins (:func:`interpolated`: the zero-padded DFT of the band-limited dechirped signal).
PSL: the strongest local maximum outside the main lobe (the lobe ends at the first minimum on
each side) over the peak [dB]; width: the -3 dB width of the peak [bins of 1/T, and m].
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import torch

from torchladar.config import ConfigError
from torchladar.constants import SPEED_OF_LIGHT_M_S
from torchladar.experiments._common import NOISE_FREE, Timer, derived, figure_wanted, finite, machine, pyplot, save_figure, write_csv
from torchladar.simulator import Simulator
from torchladar.waveform import chirp_nonlinearity

NAME = "chirp_nonlinearity"
#: points per range bin of the interpolated spectrum the metrics read
OVERSAMPLE = 16
VARIANTS = ("linear", "nonlinear", "corrected")


def interpolated(y: torch.Tensor, first_bin: int, oversample: int = OVERSAMPLE) -> tuple[torch.Tensor, torch.Tensor]:
    """``|Y(f)|**2`` on ``oversample`` points per bin between the range window's bins ``y`` (complex,
    bins ``first_bin, first_bin + 1, ...``), and the bin axis: ``Y(f) = sum_k Y_k*exp(j*pi*(k - f))*
    sinc(k - f)``, the DTFT of the band-limited signal (a DFT long against the window: the Dirichlet
    kernel's ``sin(pi*x)/(n*sin(pi*x/n))`` is the sinc within ``O(x/n)``)."""
    y = y.to(torch.complex128).reshape(-1)
    k = torch.arange(y.numel(), dtype=torch.float64) + first_bin
    f = torch.arange((y.numel() - 1) * oversample + 1, dtype=torch.float64) / oversample + first_bin
    x = k[None, :] - f[:, None]
    kernel = torch.polar(torch.sinc(x), math.pi * x)
    return (kernel @ y).abs().square(), f


def lobe_metrics(power: torch.Tensor, f: torch.Tensor) -> dict[str, float]:
    """Peak position [bin], -3 dB width [bins] and peak sidelobe level [dB] of ``power`` on ``f``."""
    p = power.double()
    i = int(p.argmax())
    peak = float(p[i])
    half = peak / 2

    def crossing(step: int) -> float:
        j = i
        while 0 <= j + step < p.numel() and p[j + step] > half:
            j += step
        if not 0 <= j + step < p.numel():
            return float(f[j])
        a, b = float(p[j]), float(p[j + step])  # linear interpolation between the samples
        return float(f[j]) + step * (a - half) / (a - b) * float(f[1] - f[0])

    def lobe_end(step: int) -> int:
        j = i
        while 0 <= j + step < p.numel() and p[j + step] <= p[j]:
            j += step
        return j

    lo, hi = lobe_end(-1), lobe_end(+1)
    outside = torch.cat([p[:lo], p[hi + 1:]])
    psl = 10 * math.log10(float(outside.max()) / peak) if outside.numel() else -math.inf
    return {"peak_bin": float(f[i]), "width_3db_bins": crossing(+1) - crossing(-1), "psl_db": psl}


def one_variant(cfg: Any, receiver: str, variant: str) -> tuple[dict[str, Any], torch.Tensor, torch.Tensor]:
    changes = {**NOISE_FREE, "experiment.name": "none", "receiver.detector": receiver, "sim.trials": 1, "sim.pulses": 1,
               "system.reference_correction": variant == "corrected"}
    if variant == "linear":
        changes["system.chirp_nonlinearity_model"] = "none"
    out = Simulator.from_config(derived(cfg, changes)).run(progress=False)
    y = out.spectrum.reshape(-1)
    power, f = interpolated(y, 1)
    m = lobe_metrics(power, f)
    s = cfg.system
    metres_per_bin = SPEED_OF_LIGHT_M_S / (2 * s.chirp_bandwidth_hz)  # c/(2k) per 1/T Hz
    row = {"receiver": receiver, "variant": variant, "psl_db": m["psl_db"], "width_3db_bins": m["width_3db_bins"],
           "width_3db_m": m["width_3db_bins"] * metres_per_bin, "peak_bin": m["peak_bin"],
           "peak_db": 10 * math.log10(float(power.max())), "fidelity": out.results["fidelity"]}
    return row, power, f


def run(cfg: Any, out_dir: Path | None, echo=print) -> dict[str, Any]:
    timer = Timer()
    e, s = cfg.experiment, cfg.system
    error = chirp_nonlinearity(s)
    if error is None:
        raise ConfigError(f"system.chirp_nonlinearity_model = {s.chirp_nonlinearity_model!r} (with "
                          f"system.chirp_nonlinearity_hz = {s.chirp_nonlinearity_hz!r}) is invalid for "
                          "experiment=chirp_nonlinearity: it compares a nonlinear chirp with the linear one; "
                          "use polynomial or sinusoidal with a peak error > 0")
    rows, curves = [], []
    for receiver in e.receivers:
        linear = None
        for variant in VARIANTS:
            row, power, f = one_variant(cfg, receiver, variant)
            linear = row if linear is None else linear
            row["peak_loss_db"] = linear["peak_db"] - row["peak_db"]
            row["peak_shift_bins"] = row["peak_bin"] - linear["peak_bin"]  # a range bias of c/(2B) per bin
            rows.append(row)
            curves.append((receiver, variant, power, f))
            echo(f"chirp_nonlinearity: {receiver:8s} {variant:9s}: PSL {row['psl_db']:7.2f} dB, -3 dB width "
                 f"{row['width_3db_bins']:.3f} bins ({100 * row['width_3db_m']:.2f} cm), peak loss "
                 f"{row['peak_loss_db']:.2f} dB, peak moved {row['peak_shift_bins']:+.3f} bins")
    csv_name = write_csv(out_dir, NAME, list(rows[0]), [list(r.values()) for r in rows])
    fig_name = _figure(curves, list(e.receivers), error, out_dir) if figure_wanted(cfg, out_dir) else None
    files = [csv_name, fig_name]
    return finite({"name": NAME, "rows": rows, "model": error.model, "peak_hz": error.peak_hz,
                   "order": error.order if error.model == "polynomial" else None,
                   "period_s": error.period_s if error.model == "sinusoidal" else None,
                   "oversample": OVERSAMPLE, "csv": csv_name, "figure": fig_name, "files": [f for f in files if f], "runtime_s": timer.elapsed_s,
                   "machine": machine()})


def _figure(curves, receivers: list[str], error, out_dir: Path) -> str:
    plt = pyplot()
    fig, axes = plt.subplots(1, len(receivers), figsize=(5.2 * len(receivers), 3.8), squeeze=False)
    what = (f"Legendre order {error.order}" if error.model == "polynomial"
            else f"sinusoidal, period {error.period_s * 1e6:g} us")
    for ax, receiver in zip(axes[0], receivers):
        mine = [c for c in curves if c[0] == receiver]
        ref = float(mine[0][2].max())
        k = float(mine[0][3][int(mine[0][2].argmax())])
        for _, variant, power, f in mine:
            ax.plot((f - k).numpy(), (10 * torch.log10(power / ref)).clamp_min(-60).numpy(), label=variant, lw=1)
        ax.set_xlim(-15, 15)
        ax.set_ylim(-60, 3)
        ax.set_xlabel("range bin - the linear chirp's peak [bins of 1/T]")
        ax.set_ylabel("|Y|^2 re the linear chirp's peak [dB]")
        ax.set_title(f"{receiver} receiver: df peak {error.peak_hz / 1e3:g} kHz ({what})", fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    return save_figure(fig, out_dir, NAME)
