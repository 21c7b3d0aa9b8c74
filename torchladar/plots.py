"""Figures of a run: the spectrum at each tap (like thesis figures 5-10 to 5-25) and the
integrated range spectrum against the noise floor, with the detection threshold, the estimate
and the truth.

Each figure is built by a ``*_figure`` function that returns the :class:`matplotlib.figure.Figure`
(no pyplot state, so nothing to close and no backend to choose) and written by a ``plot_*``
function; :func:`save_figures` writes a run's.
"""

from __future__ import annotations

import math
from pathlib import Path

import torch
from matplotlib.figure import Figure
from matplotlib.ticker import ScalarFormatter

from torchladar.units import ratio_to_db

#: each tap in words, beside the thesis's name for it (figures 5-10 to 5-25)
TAPS = {
    "y_ret": ("received optical field", "y_ret, fig. 5-10"),
    "y_LO": ("local-oscillator field", "y_LO, fig. 5-11"),
    "za": ("photocurrent, square law, no noise", "za, fig. 5-13"),
    "z": ("photodiode output with noise", "z, fig. 5-15"),
    "z_filt": ("after the IF band-pass BPF1", "z_filt, fig. 5-16"),
    "z3gig": ("up-converted", "z3gig, fig. 5-17"),
    "z3g_filt": ("after the band-pass BPF2", "z3g_filt, fig. 5-18"),
    "rect_z3gbp": ("envelope detector (rectifier) output", "rect_z3gbp"),
    "rect_z3gfilt": ("after the low-pass LPF1", "rect_z3gfilt, fig. 5-22"),
    "iq": ("I/Q demodulator output (complex envelope)", "iq"),
    "mult": ("dechirped (times the reference chirp)", "mult, fig. 5-24"),
    "presum_fft": ("range spectrum, one pulse", "presum_fft, fig. 5-25"),
}
#: the depth shown below each tap panel's peak [dB]: deeper floors are rounding, not signal
DYNAMIC_RANGE_DB = 120.0
#: the depth shown below the range spectrum's noise floor [dB]
BELOW_FLOOR_DB = 20.0
#: a tap panel longer than twice this is drawn as each of this many columns' minimum and maximum
#: (:func:`min_max_columns`): a panel is about 550 pixels wide, so the picture is the same, and a
#: passband run's twelve panels of up to 200 001 bins each draw in a fraction of the time
PLOT_COLUMNS = 2000


def tap_title(name: str) -> str:
    """``words [thesis name, figure]`` for a tap (a ``_down`` tap: the down chirp's)."""
    base, down = (name.removesuffix("_down"), name.endswith("_down"))
    words, thesis = TAPS.get(base, (base, base))
    return f"{words}{' (down chirp)' if down else ''} [{thesis}]"


def _plain(axis) -> None:
    """Plain tick labels on a linear axis: no offset, no scientific notation."""
    fmt = ScalarFormatter(useOffset=False)
    fmt.set_scientific(False)
    axis.set_major_formatter(fmt)


def _db_re_peak(amplitude: torch.Tensor) -> torch.Tensor:
    """``20*log10(|x|/max|x|)``, clipped at :data:`DYNAMIC_RANGE_DB` below the peak."""
    a = amplitude.abs()
    peak = float(a.max())
    if peak <= 0:
        return torch.full_like(a, -DYNAMIC_RANGE_DB, dtype=torch.float64)
    return (2 * ratio_to_db((a / peak).clamp_min(1e-300))).clamp_min(-DYNAMIC_RANGE_DB)


def min_max_columns(x: torch.Tensor, y: torch.Tensor, columns: int = PLOT_COLUMNS) -> tuple[torch.Tensor, torch.Tensor]:
    """The curve ``y(x)`` (1-D, ``x`` increasing) as the minimum and maximum of each of ``columns``
    runs of consecutive points, in turn, at each run's middle ``x``: the line drawn through them
    covers every pixel column that the full curve does, peaks and floors alike (min-max decimation).
    A curve of at most ``2*columns`` points is returned as it is.

    >>> import torch
    >>> x, y = torch.arange(10.0), torch.tensor([0., 5, 1, 2, 9, 3, 4, 4, 0, 1])
    >>> xs, ys = min_max_columns(x, y, columns=2)
    >>> xs.tolist(), ys.tolist()
    ([2.0, 2.0, 7.0, 7.0], [0.0, 9.0, 0.0, 4.0])
    """
    n = y.numel()
    if n <= 2 * columns:
        return x, y
    per = math.ceil(n / columns)
    runs = math.ceil(n / per)
    pad = runs * per - n
    lo = torch.nn.functional.pad(y, (0, pad), value=math.inf).reshape(runs, per).amin(1)
    hi = torch.nn.functional.pad(y, (0, pad), value=-math.inf).reshape(runs, per).amax(1)
    starts = torch.arange(runs) * per
    middle = x[((starts + (starts + per - 1).clamp_max(n - 1)) // 2)]
    return middle.repeat_interleave(2), torch.stack([lo, hi], 1).reshape(-1)


def taps_figure(snapshot: dict[str, torch.Tensor], rates_hz: dict[str, float],
                range_axis_m: torch.Tensor | None = None) -> Figure:
    """One panel per tap: |DFT| in dB re the panel's peak against frequency [MHz] (the range
    window's ``presum_fft`` against range [m] when ``range_axis_m`` matches it), trial 0, pulse 0."""
    names = list(snapshot)
    cols = max(1, min(3, len(names)))  # up to 3 panels a row, no empty columns
    rows = math.ceil(len(names) / cols)
    fig = Figure(figsize=(5 * cols, 3.1 * rows))
    axes = fig.subplots(rows, cols, squeeze=False)
    for ax, name in zip(axes.flat, names):
        x = snapshot[name].to(torch.complex128 if snapshot[name].is_complex() else torch.float64)
        fs = rates_hz[name]
        xlabel = "frequency [MHz]"
        if name.removesuffix("_down") == "presum_fft":
            if range_axis_m is not None and range_axis_m.numel() == x.numel():
                axis, xlabel = range_axis_m.to(torch.float64), "range [m]"
                _plain(ax.xaxis)
            else:
                axis = torch.arange(1, x.numel() + 1) * fs / 1e6
            db = _db_re_peak(x)
            ax.plot(*min_max_columns(axis, db), lw=0.6)
        elif x.is_complex():
            db = _db_re_peak(torch.fft.fftshift(torch.fft.fft(x)))
            ax.plot(*min_max_columns(torch.fft.fftshift(torch.fft.fftfreq(x.numel(), 1 / fs)) / 1e6, db), lw=0.4)
            xlabel = "frequency of the complex envelope [MHz]"
        else:
            db = _db_re_peak(torch.fft.rfft(x))
            ax.plot(*min_max_columns(torch.fft.rfftfreq(x.numel(), 1 / fs) / 1e6, db), lw=0.4)
        ax.set_ylim(float(db.min()) - 3, 3)
        ax.set_title(tap_title(name), fontsize=9)
        ax.set_xlabel(xlabel, fontsize=8)
        ax.set_ylabel("|X| [dB re peak]", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(names):]:
        ax.set_visible(False)
    fig.suptitle("spectrum at each tap of the receiver (trial 0, pulse 0)", fontsize=10)
    fig.tight_layout()
    return fig


def range_spectrum_figure(outcome) -> Figure:
    """The trial-mean integrated ``|Y|^2`` in dB re the noise level (``results["noise_power"]``)
    against range, with the detection threshold (``detection_threshold`` times the noise level;
    each trial is tested against its own), the mean range estimate (the true range plus
    ``range_bias_m``; each trial's estimate too when the run kept them) and the true range."""
    res = outcome.results
    power = outcome.mean_power.to(torch.float64)
    noise = float(res["noise_power"])
    ref, ref_name = (noise, "noise level") if noise > 0 else (float(power.max()), "peak")
    rel = ratio_to_db((power / ref).clamp_min(1e-300)).clamp_min(-BELOW_FLOOR_DB)
    r = outcome.range_axis_m.to(torch.float64)
    fig = Figure(figsize=(8.5, 4.2))
    ax = fig.subplots()
    budget_level = res["fidelity"] == "budget"
    ax.plot(r, rel, lw=0.8, label="expected |Y|^2, noise-free tone" if budget_level else
            f"|Y|^2, mean of {res['trials']} trials")
    thr = res.get("detection_threshold", -math.log(res["detection_pfa"]))
    if ref_name == "noise level":
        ax.axhline(float(ratio_to_db(thr)), color="k", ls=":", lw=1,
                   label=f"detection threshold: {thr:.3g} x noise level (Pfa {res['detection_pfa']:g})")
    true_range = float(outcome.true_range_m.to(torch.float64).mean())
    ax.axvline(true_range, color="r", ls="--", lw=1, label="true range")
    ax.axvline(true_range + res["range_bias_m"], color="g", ls="-.", lw=1,
               label=f"mean estimate (bias {res['range_bias_m']:+.3g} m, RMSE {res['range_rmse_m']:.3g} m)")
    if outcome.kept:
        est = outcome.range_estimates_m.to(torch.float64).cpu()
        ax.plot(est, torch.full_like(est, float(rel.max()) + 1), "|", color="g", ms=8, label="each trial's estimate")
    snr = res["output_snr_db"]
    ax.set_title(f"range spectrum: {res['detector']} receiver, {res['pulses']} pulses, "
                 f"{res['input_power_dbm']:.1f} dBm; output SNR "
                 + (f"{snr:.1f} dB" if snr is not None else "not measurable")
                 + f", Pd {res['detection_probability']:.2f}", fontsize=9)
    ax.set_xlabel("range [m]")
    _plain(ax.xaxis)
    ax.set_ylabel(f"power [dB re {ref_name}]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    return fig


def _save(fig: Figure, path: Path) -> Path:
    fig.savefig(path, dpi=110)
    return path


def plot_taps(snapshot: dict[str, torch.Tensor], rates_hz: dict[str, float], path: Path,
              range_axis_m: torch.Tensor | None = None) -> Path:
    """Write :func:`taps_figure` to ``path``."""
    return _save(taps_figure(snapshot, rates_hz, range_axis_m), path)


def plot_range_spectrum(outcome, path: Path) -> Path:
    """Write :func:`range_spectrum_figure` to ``path``."""
    return _save(range_spectrum_figure(outcome), path)


def save_figures(outcome, out_dir: Path, simulator=None) -> list[Path]:
    """Write ``range_spectrum.png`` and, given the simulator, ``taps.png`` into ``out_dir``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [plot_range_spectrum(outcome, out_dir / "range_spectrum.png")]
    if simulator is not None:
        snap, rates = simulator.snapshot()
        if snap:
            paths.append(plot_taps(snap, rates, out_dir / "taps.png", outcome.range_axis_m))
    return paths
