"""``excess_pulse``: a pulse longer than the processed window (``system.processing_window_s`` = ``T_w`` <
``system.pulse_length_s`` = ``T``; docs/physics.md, section 11): what it buys and what it costs.

The window is the reference chirp's last ``T_w``, from ``T - T_w`` after the gate, so every return delayed by
``0 <= dtau <= T - T_w`` covers it: the beat's peak is ``A*min(1, (T - dtau)/T_w)`` of a full window's, no
straddle loss over a range depth ``c*(T - T_w)/2`` (where the thesis's window, the whole pulse, loses
``20*log10(1 - dtau/T)``). It costs the energy outside the window (an output SNR of ``T_w`` of the pulse's
``T``, ``P_in*T_w*min(1, (T - dtau)/T_w)**2``) and resolution: the window processes the bandwidth
``|k|*T_w``, its bins ``1/T_w`` apart, ``c/(2|k|*T_w)`` in range. For each of ``experiment.windows_s``
(``T``: the thesis's window, the whole pulse) and ``experiment.ranges_m`` beyond the gate at 0 (each moved onto the window's nearest bin centre): the noise-free peak (``sim.fidelity``,
``baseband`` in ``conf/experiment/excess_pulse.yaml``) against ``min(1, (T - dtau)/T_w)``, and at the last
range the output SNR with ``experiment.trials_per_point`` trials against the closed form's difference to
the whole pulse's. Writes ``excess_pulse.csv`` and ``excess_pulse.png``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from torchladar.constants import SPEED_OF_LIGHT_M_S as C
from torchladar.experiments._common import (NOISE_FREE, Timer, ci_errorbar, derived, figure_wanted, finite, machine,
                                           noisy_simulator, pyplot, require_noise, save_figure, write_csv)
from torchladar.waveform import chirp_rate_hz_s

NAME = "excess_pulse"


def overlap(T: float, window_s: float, delay_s: float) -> float:
    """The fraction of the window a return delayed by ``delay_s`` covers: ``min(1, (T - dtau)/T_w)``."""
    return min(1.0, (T - delay_s) / window_s)


def _peak(cfg: Any, window_s: float, range_m: float) -> float:
    from torchladar.simulator import Simulator

    c = derived(cfg, {**NOISE_FREE, "system.processing_window_s": window_s, "scene.range_m": range_m,
                      "sim.trials": 1, "sim.pulses": 1, "sim.dtype": "float64", "sim.plots": False})
    return float(Simulator.from_config(c).run(progress=False).spectrum.abs().max())


def _snr(cfg: Any, window_s: float, range_m: float) -> dict[str, Any]:
    c = derived(cfg, {"system.processing_window_s": window_s, "scene.range_m": range_m,
                      "sim.trials": cfg.experiment.trials_per_point, "sim.plots": False})
    r = noisy_simulator(c).run(progress=False).results
    return {"output_snr_db": r["output_snr_db"], "output_snr_ci95_db": list(r["output_snr_db_ci95"]),
            "fidelity": r["fidelity"]}


def run(cfg: Any, out_dir: Path | None, echo=print) -> dict[str, Any]:
    timer = Timer()
    require_noise(cfg)
    e, s = cfg.experiment, cfg.system
    T, k = s.pulse_length_s, chirp_rate_hz_s(s)
    windows = [float(w) for w in (e.windows_s or [T])]
    ranges = [float(r) for r in e.ranges_m]
    rows, points = [], []
    for w in windows:
        tw = w
        cell = C / (2 * k * tw)  # a bin of 1/T_w in range
        on_bin = [round(r / cell) * cell for r in ranges]  # each range moved onto a bin centre (no scalloping)
        amp = [_peak(cfg, w, r) for r in on_bin]
        full = amp[0] / overlap(T, tw, 2 * on_bin[0] / C)  # the full window's peak, from the nearest range
        for r, a in zip(on_bin, amp):
            rows.append({"window_s": tw, "range_m": r, "peak_over_full_db": 20 * math.log10(a / full),
                         "derived_db": 20 * math.log10(overlap(T, tw, 2 * r / C))})
        snr = _snr(cfg, w, on_bin[-1])
        points.append({"window_s": tw, "resolution_m": cell, "full_overlap_depth_m": C * (T - tw) / 2, "snr_range_m": on_bin[-1],
                       **snr, "derived_snr_db_rel": 10 * math.log10(tw * overlap(T, tw, 2 * on_bin[-1] / C) ** 2)})
    ref = points[[p["window_s"] for p in points].index(max(p["window_s"] for p in points))]
    for p in points:
        p["derived_snr_difference_db"] = p["derived_snr_db_rel"] - ref["derived_snr_db_rel"]
        p["simulated_snr_difference_db"] = (None if None in (p["output_snr_db"], ref["output_snr_db"])
                                            else p["output_snr_db"] - ref["output_snr_db"])
        worst = min(r["peak_over_full_db"] for r in rows if r["window_s"] == p["window_s"])
        p["worst_straddle_db"] = worst
        echo(f"excess_pulse: T_w = {p['window_s'] * 1e6:g} us of T = {T * 1e6:g} us: resolution {p['resolution_m']:.4g} m, "
             f"full overlap over {p['full_overlap_depth_m']:.4g} m, worst straddle {worst:+.3f} dB; SNR against the "
             f"longest window {p['derived_snr_difference_db']:+.2f} dB derived, "
             + ("no signal" if p["simulated_snr_difference_db"] is None else
                f"{p['simulated_snr_difference_db']:+.2f} dB simulated"))
    csv_name = write_csv(out_dir, NAME, ["window_s", "range_m", "peak_over_full_db", "derived_db"],
                         [[r["window_s"], r["range_m"], r["peak_over_full_db"], r["derived_db"]] for r in rows])
    fig_name = _figure(cfg, rows, points, out_dir) if figure_wanted(cfg, out_dir) else None
    return finite({"name": NAME, "thesis": "the thesis's window, the whole pulse, beside a longer pulse (section 5.3)",
                   "pulse_length_s": T, "ranges_m": ranges, "rows": rows, "points": points,
                   "fidelity": points[0]["fidelity"], "trials_per_point": e.trials_per_point, "csv": csv_name,
                   "figure": fig_name, "runtime_s": timer.elapsed_s, "machine": machine()})


def _figure(cfg, rows, points, out_dir) -> str:
    fig, (a, b) = pyplot().subplots(2, 1, figsize=(8, 8))
    T = cfg.system.pulse_length_s
    for i, p in enumerate(points):
        mine = [r for r in rows if r["window_s"] == p["window_s"]]
        x = [r["range_m"] for r in mine]
        line = a.plot(x, [r["derived_db"] for r in mine], lw=1.0, label=f"T_w = {p['window_s'] * 1e6:g} us: "
                      "min(1, (T - dtau)/T_w)")[0]
        a.plot(x, [r["peak_over_full_db"] for r in mine], "o", ms=4, color=line.get_color(),
               label=f"simulated ({p['fidelity']}, noise-free)")
    a.set(xlabel="range beyond the gate [m]", ylabel="beat peak over a full window's [dB]")
    a.set_title(f"straddle: the return's cover of the window, T = {T * 1e6:g} us", fontsize=9)
    x = [p["window_s"] * 1e6 for p in points]
    ci_errorbar(b, x, [{**p, "v": p["simulated_snr_difference_db"],
                        "ci": [None if p["output_snr_ci95_db"][0] is None or p["simulated_snr_difference_db"] is None
                               else p["simulated_snr_difference_db"] - (p["output_snr_db"] - p["output_snr_ci95_db"][0]),
                               None if p["output_snr_ci95_db"][1] is None or p["simulated_snr_difference_db"] is None
                               else p["simulated_snr_difference_db"] + (p["output_snr_ci95_db"][1] - p["output_snr_db"])]}
                       for p in points], "v", "ci", fmt="o", color="k", capsize=3, label="simulated (95 % CI)")
    b.plot(x, [p["derived_snr_difference_db"] for p in points], "s--", color="tab:red", ms=4,
           label="10 log10(T_w*overlap^2) less the whole pulse's")
    b2 = b.twinx()
    b2.plot(x, [p["resolution_m"] for p in points], "^:", color="tab:blue", label="resolution c/(2|k|T_w) [m]")
    b2.set_ylabel("resolution [m]", color="tab:blue")
    b.set(xlabel="processed window T_w [us]", ylabel="output SNR against the whole pulse's [dB]")
    b.set_title(f"the cost: output SNR at {rows[-1]['range_m']:.4g} m, and resolution", fontsize=9)
    for ax in (a, b):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower left")
    b2.legend(fontsize=7, loc="lower right")
    return save_figure(fig, out_dir, NAME)
