"""Figures of a run: the spectrum at each tap (like thesis figures 5-10 to 5-25) and the
integrated range spectrum with the true range marked."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import torch  # noqa: E402

from torchladar.units import ratio_to_db  # noqa: E402

TITLES = {
    "y_ret": "received field y_ret (fig. 5-10)", "y_LO": "LO field y_LO (fig. 5-11)",
    "za": "square-law output za (fig. 5-13)", "z": "photodiode output with noise z (fig. 5-15)",
    "z_filt": "after BPF1 z_filt (fig. 5-16)", "z3gig": "up-converted z3gig (fig. 5-17)",
    "z3g_filt": "after BPF2 z3g_filt (fig. 5-18)", "rect_z3gbp": "rectified rect_z3gbp",
    "rect_z3gfilt": "after LPF1 rect_z3gfilt (fig. 5-22)", "iq": "complex envelope iq",
    "mult": "dechirped mult (fig. 5-24)", "presum_fft": "range spectrum, one pulse (fig. 5-25)",
}


def _db(x: torch.Tensor) -> torch.Tensor:
    return 2 * ratio_to_db(x.abs().clamp_min(1e-300))  # an amplitude: 20*log10 (the factor 2 is exact)


def plot_taps(snapshot: dict[str, torch.Tensor], rates_hz: dict[str, float], path: Path) -> Path:
    """One panel per tap: |DFT| in dB against frequency, for trial 0, pulse 0."""
    names = list(snapshot)
    cols = 3
    rows = math.ceil(len(names) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(5 * cols, 3 * rows), squeeze=False)
    for ax, name in zip(axes.flat, names):
        x = snapshot[name].to(torch.complex128 if snapshot[name].is_complex() else torch.float64)
        fs = rates_hz[name]
        if name == "presum_fft":
            f = torch.arange(1, x.numel() + 1) * fs
            ax.plot(f / 1e6, _db(x), lw=0.6)
        elif x.is_complex():
            spec = torch.fft.fftshift(torch.fft.fft(x)) / x.numel()
            f = torch.fft.fftshift(torch.fft.fftfreq(x.numel(), 1 / fs))
            ax.plot(f / 1e6, _db(spec), lw=0.4)
        else:
            spec = torch.fft.rfft(x) / x.numel()
            f = torch.fft.rfftfreq(x.numel(), 1 / fs)
            ax.plot(f / 1e6, _db(spec), lw=0.4)
        ax.set_title(TITLES.get(name, name), fontsize=9)
        ax.set_xlabel("frequency [MHz]", fontsize=8)
        ax.set_ylabel("|X| [dB]", fontsize=8)
        ax.tick_params(labelsize=7)
    for ax in list(axes.flat)[len(names):]:
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_range_spectrum(outcome, path: Path) -> Path:
    """Mean over trials of the integrated |Y|^2 against range, with the true range marked."""
    power = outcome.mean_power
    r = outcome.range_axis_m - outcome.range_axis_m.new_tensor(0.0)
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(r / 1e3, ratio_to_db(power.clamp_min(1e-300)), lw=0.8, label="mean |Y|^2 over trials")
    ax.axvline(float(outcome.true_range_m[0]) / 1e3, color="r", ls="--", lw=1, label="true range")
    res = outcome.results
    snr = res["output_snr_db"]
    ax.set_title(f"integrated range spectrum ({res['detector']}, {res['pulses']} pulses, "
                 f"{res['input_power_dbm']:.1f} dBm): output SNR "
                 + (f"{snr:.1f} dB" if snr is not None else "not measurable"), fontsize=9)
    ax.set_xlabel("range [km]")
    ax.set_ylabel("power [dB A^2]")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def save_figures(outcome, out_dir: Path, simulator=None) -> list[Path]:
    """Write ``range_spectrum.png`` and, given the simulator, ``taps.png`` into ``out_dir``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [plot_range_spectrum(outcome, out_dir / "range_spectrum.png")]
    if simulator is not None:
        snap, rates = simulator.snapshot()
        if snap:
            paths.append(plot_taps(snap, rates, out_dir / "taps.png"))
    return paths
