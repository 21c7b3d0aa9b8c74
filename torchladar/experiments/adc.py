"""The ADC after LPF2 (docs/physics.md, section 7): the output SNR against the ADC's bits at a fixed
full scale ``FS = experiment.adc_loading * sigma`` and against the full scale at ``receiver.adc_bits``
bits, for the configured receiver and sampled level (``sim.fidelity``: passband, if or baseband).

``sigma`` is the analogue noise's rms per real (I or Q) sample at the ADC, from the closed form:
``sigma^2 = (2K + 1) * E|N_k|^2 / c`` (c = 1 envelope, 2 I/Q; ``E|N_k|^2`` the budget level's noise
per bin and pulse). Every point runs the same noise (the same seed) with the ADC and without it; the
budget level's closed form (its ``q^2/12``, or the reason it refuses) and
``10*log10(1 + q^2/12 * (2K + 1)/(n*sigma^2))`` stand beside it.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from torchladar.config import ConfigError
from torchladar.experiments._common import (Timer, derived, figure_wanted, finite, machine, pyplot, require_fidelity,
                                           save_figure, write_csv)
from torchladar.receiver import adc_samples
from torchladar.simulator import Simulator

NAME = "adc"
SAMPLED = ("passband", "if", "baseband")


def _results(cfg: Any, changes: dict[str, Any]) -> dict[str, Any]:
    return Simulator.from_config(derived(cfg, {"experiment.name": "none", "sim.plots": False, **changes})).run(
        progress=False).results


def _point(cfg: Any, ideal: dict, bits: int, fs: float, sigma: float, K: int, n: int, sweep: str, loading: float) -> dict:
    adc = {"receiver.adc_bits": bits, "receiver.adc_full_scale_a": fs}
    r = _results(cfg, {**adc, "sim.trials": cfg.experiment.trials_per_point})
    try:
        b = _results(cfg, {**adc, "sim.fidelity": "budget", "sim.trials": 1})
        budget_snr, refused = b["output_snr_db"], None
    except ConfigError as err:
        budget_snr, refused = None, str(err).split(": ", 1)[-1]
    q = 2 * fs / 2**bits
    ratio = q**2 / 12 * (2 * K + 1) / (n * sigma**2)
    return {"sweep": sweep, "bits": bits, "loading": loading, "full_scale_a": fs, "q_a": q, "rms_over_q": sigma / q,
            "snr_db": r["output_snr_db"], "snr_loss_db": _loss(ideal["sim"], r["output_snr_db"]),
            "noise_ratio": r["noise_power"] / ideal["sim_noise"],
            "budget_snr_db": budget_snr, "budget_loss_db": _loss(ideal["budget"], budget_snr),
            "white_loss_db": 10 * math.log10(1 + ratio), "budget_refused": refused}


def _loss(a: float | None, b: float | None) -> float | None:
    return None if a is None or b is None else a - b


def run(cfg: Any, out_dir: Path | None, echo=print) -> dict[str, Any]:
    timer = Timer()
    e, s, rcv = cfg.experiment, cfg.system, cfg.receiver
    require_fidelity(cfg, SAMPLED, "it needs a level that quantises its samples")
    off = {"receiver.adc_bits": None}
    sim = _results(cfg, {**off, "sim.trials": e.trials_per_point})
    budget = _results(cfg, {**off, "sim.fidelity": "budget", "sim.trials": 1})
    K = int(math.floor(s.lpf2_hz * s.pulse_length_s + 1e-9))
    n = adc_samples(s.pulse_length_s, s.lpf2_hz, rcv.adc_rate_hz)
    c = 2 if rcv.detector == "iq" else 1
    sigma = math.sqrt((2 * K + 1) * budget["noise_power"] * cfg.sim.pulses / c)
    ideal = {"sim": sim["output_snr_db"], "sim_noise": sim["noise_power"], "budget": budget["output_snr_db"]}
    echo(f"adc: {rcv.detector} receiver, {cfg.sim.fidelity}; no ADC: output SNR {sim['output_snr_db']:.2f} dB "
         f"(budget {budget['output_snr_db']:.2f} dB); rms at the ADC {sigma:.4g} A per "
         f"{'I or Q' if c == 2 else 'real'} sample, {n} samples per pulse")
    rows = []
    for bits in e.adc_bits:
        rows.append(_point(cfg, ideal, int(bits), e.adc_loading * sigma, sigma, K, n, "bits", e.adc_loading))
    for loading in e.adc_loadings:
        rows.append(_point(cfg, ideal, int(rcv.adc_bits), loading * sigma, sigma, K, n, "full_scale", float(loading)))
    for r in rows:
        fmt = lambda v: "   -  " if v is None else f"{v:6.3f}"  # noqa: E731
        echo(f"adc: {r['bits']:2d} bits, FS {r['loading']:4.1f} rms (rms/q {r['rms_over_q']:7.2f}): loss "
             f"{fmt(r['snr_loss_db'])} dB simulated, {fmt(r['budget_loss_db'])} dB budget"
             + (" (refused)" if r["budget_refused"] else "") + f", {fmt(r['white_loss_db'])} dB white q^2/12; "
             f"noise x {r['noise_ratio']:.3f}")
    header = [k for k in rows[0] if k != "budget_refused"]
    csv_name = write_csv(out_dir, NAME, header, [[r[k] for k in header] for r in rows])
    fig_name = _figure(rows, rcv, e, out_dir) if figure_wanted(cfg, out_dir) else None
    return finite({"name": NAME, "receiver": rcv.detector, "fidelity": cfg.sim.fidelity, "rms_a": sigma,
                   "samples_per_pulse": n, "ideal_snr_db": sim["output_snr_db"],
                   "ideal_budget_snr_db": budget["output_snr_db"], "rows": rows, "csv": csv_name, "figure": fig_name,
                   "files": [f for f in (csv_name, fig_name) if f], "runtime_s": timer.elapsed_s, "machine": machine()})


def _figure(rows: list[dict], rcv: Any, e: Any, out_dir: Path) -> str:
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(10.4, 3.8))
    for ax, sweep, key, label in ((axes[0], "bits", "bits", "ADC resolution [bits]"),
                                  (axes[1], "full_scale", "loading", "full scale FS / rms at the ADC")):
        mine = [r for r in rows if r["sweep"] == sweep]
        x = [r[key] for r in mine]
        ax.plot(x, [r["snr_loss_db"] for r in mine], "o-", label="simulated (same noise, with and without)")
        bx = [r[key] for r in mine if r["budget_loss_db"] is not None]
        ax.plot(bx, [r["budget_loss_db"] for r in mine if r["budget_loss_db"] is not None], "s--",
                label="budget (closed form; refused where it clips or rms < 2q)")
        ax.plot(x, [r["white_loss_db"] for r in mine], ":", color="k", label="10 log10(1 + q^2/12 share)")
        ax.set_yscale("symlog", linthresh=0.01)
        ax.set_xlabel(label)
        ax.set_ylabel("output SNR loss [dB]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    axes[0].set_title(f"{rcv.detector} receiver: FS = {e.adc_loading:g} rms", fontsize=9)
    axes[1].set_title(f"{rcv.detector} receiver: {rcv.adc_bits} bits", fontsize=9)
    return save_figure(fig, out_dir, NAME)
