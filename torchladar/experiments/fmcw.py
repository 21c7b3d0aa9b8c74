"""``fmcw``: FMCW (the sweeps back to back, ``system.waveform = fmcw``) beside the thesis's pulsed stretch
mode at equal average power: output SNR over one dwell, range resolution, unambiguous range, the range
window's depth, the previous sweep's tail and a triangle's Doppler (docs/physics.md, section 10).

The configured scene is the pulsed one (``system.pri_s`` > ``system.pulse_length_s``, ``sim.pulses`` = N
pulses, a dwell of ``D = N*PRI``). FMCW sweeps ``N_f = D/T`` times in the same dwell at the same sweep
(chirp) length T, bandwidth B and gate. Its received power is set three ways
(:func:`~torchladar.waveform.mean_transmitted_power`, duty ``d = T/PRI`` for the pulses, 1 for FMCW):
the same transmitter (``peak``: the same power during the chirp), the same mean optical power
(``optical``: ``P_f = P*(d + (1 - d)*e(0)**2)``) and the same mean sideband power (``sideband``:
``P_f = d*P``, the power the beat is made of). The output SNR after coherent integration is the energy on
the target over the noise PSD, so FMCW over pulsed is ``(P_f/P)*(N_f/N)``, i.e. 1/d, ``1 + (1/d - 1)*e(0)**2``
and 1. For each of ``experiment.input_powers_dbm`` (the pulses' received power) each case is simulated
with ``experiment.trials_per_point`` trials at ``sim.fidelity`` (``beat`` in
``conf/experiment/fmcw.yaml``: exact for the I/Q receiver and a sawtooth, whose previous sweep's tail
beats outside the window). Then, noise-free: the dechirped signal of both at the ``if`` level (the tail
at ``B - |k|*dtau``, outside LPF2) and a triangle's up and down range spectra with a target at
``experiment.velocities_m_s[0]`` (baseband, I/Q), whose half difference is ``f_D``. Writes ``fmcw.csv``
and ``fmcw.png``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import torch

from torchladar.constants import SPEED_OF_LIGHT_M_S as C
from torchladar.experiments._common import (NOISE_FREE, Timer, ci_errorbar, derived, figure_wanted, finite, machine,
                                           noisy_simulator, pyplot, require_noise, save_figure, write_csv)
from torchladar.units import ratio_to_db
from torchladar.waveform import chirp_rate_hz_s, is_fmcw, mean_transmitted_power

NAME = "fmcw"
DEFAULT_INPUT_DBM = [-105.0, -100.0, -95.0, -90.0]
DEFAULT_VELOCITY_M_S = -1.0  # approaching: f_D = +1.5 MHz at 1319 nm
CASES = ("pulsed", "fmcw_peak", "fmcw_optical", "fmcw_sideband")
COLOURS = {"pulsed": "k", "fmcw_peak": "tab:red", "fmcw_optical": "tab:orange", "fmcw_sideband": "tab:blue"}
LABELS = {"pulsed": "pulsed stretch (thesis)", "fmcw_peak": "FMCW, same peak power",
          "fmcw_optical": "FMCW, same mean optical power", "fmcw_sideband": "FMCW, same mean sideband power"}


def comparison(cfg: Any) -> dict[str, Any]:
    """The closed forms: duty, sweeps per dwell, each case's power and SNR over the pulses', resolution,
    unambiguous range and window depth of both waveforms."""
    s = cfg.system
    if is_fmcw(s):
        raise ValueError("experiment=fmcw starts from the thesis's pulsed stretch mode (system.waveform = chirped_am, "
                         "system.pri_s > system.pulse_length_s) and derives its FMCW from it")
    T, pri, n = s.pulse_length_s, s.pri_s, int(cfg.sim.pulses)
    duty = T / pri
    sweeps = n * pri / T
    if abs(sweeps - round(sweeps)) > 1e-9:
        raise ValueError(f"experiment=fmcw needs a dwell sim.pulses*system.pri_s = {n * pri:g} s that holds a whole "
                         f"number of sweeps of system.pulse_length_s = {T:g} s (got {sweeps:g})")
    sweeps = round(sweeps)
    optical_p, sideband_p = mean_transmitted_power(s.modulation_index, s.modulation, duty)
    optical_f, sideband_f = mean_transmitted_power(s.modulation_index, s.modulation, 1.0)
    power = {"pulsed": 1.0, "fmcw_peak": 1.0, "fmcw_optical": optical_p / optical_f, "fmcw_sideband": sideband_p / sideband_f}
    pulses = {"pulsed": n, **{c: sweeps for c in CASES[1:]}}
    k = chirp_rate_hz_s(s)
    return {"duty": duty, "dwell_s": n * pri, "pulses": pulses, "power_factor": power,
            "snr_ratio_db": {c: float(ratio_to_db(power[c] * pulses[c] / n)) for c in CASES},
            "mean_optical_power": {"pulsed": optical_p, "fmcw": optical_f},
            "mean_sideband_power": {"pulsed": sideband_p, "fmcw": sideband_f},
            "range_resolution_m": C / (2 * s.chirp_bandwidth_hz),
            "unambiguous_range_m": {"pulsed": C * pri / 2, "fmcw": C * T / 2},
            "window_depth_m": C * s.lpf2_hz / (2 * k)}


def _fmcw(cfg: Any, extra: dict | None = None) -> Any:
    return derived(cfg, {"system.waveform": "fmcw", "system.pri_s": cfg.system.pulse_length_s, **(extra or {})})


def _point(cfg: Any, case: str, pr_dbm: float, table: dict) -> dict[str, Any]:
    e = cfg.experiment
    p_dbm = pr_dbm + 10 * math.log10(table["power_factor"][case])
    base = {"scene.input_power_dbm": p_dbm, "sim.pulses": table["pulses"][case], "sim.trials": e.trials_per_point,
            "sim.plots": False}
    c = derived(cfg, base) if case == "pulsed" else _fmcw(cfg, base)
    r = noisy_simulator(c).run(progress=False).results
    return {"case": case, "input_power_dbm": pr_dbm, "case_power_dbm": p_dbm, "pulses": table["pulses"][case],
            "output_snr_db": r["output_snr_db"], "output_snr_ci95_db": list(r["output_snr_db_ci95"]),
            "range_rmse_m": r["range_rmse_m"], "fidelity": r["fidelity"]}


def tail_spectra(cfg: Any) -> dict[str, Any]:
    """The noise-free dechirped signal (the ``mult`` tap) of one pulse and one sweep at the ``if`` level,
    its spectrum in dB below the pulse's peak, and the tail's frequency ``B - |k|*dtau``."""
    from torchladar.simulator import Simulator

    s = cfg.system
    quiet = {**NOISE_FREE, "sim.fidelity": "if", "sim.trials": 1, "sim.pulses": 1, "sim.taps": ["mult"],
             "sim.plots": False, "sim.dtype": "float64"}
    out = {}
    for case, c in (("pulsed", derived(cfg, quiet)), ("fmcw", _fmcw(cfg, quiet))):
        x = Simulator.from_config(c).run(progress=False).taps["mult"].reshape(-1).to(torch.complex128)
        n = x.numel()
        out[case] = torch.fft.fft(x).abs() / n
        out["freq_hz"] = torch.fft.fftfreq(n, s.pulse_length_s / n)
    top = float(out["pulsed"].max())
    dtau = 2 * (cfg.scene.range_m - cfg.scene.gate_m) / C
    order = torch.argsort(out["freq_hz"])
    return {"freq_hz": out["freq_hz"][order].tolist(),
            **{case: (20 * torch.log10(out[case][order] / top + 1e-12)).tolist() for case in ("pulsed", "fmcw")},
            "tail_hz": s.chirp_bandwidth_hz - chirp_rate_hz_s(s) * dtau, "beat_hz": chirp_rate_hz_s(s) * dtau}


def turnaround_db(system, delay_s: float) -> float:
    """A triangle's turnaround in the range window, in dB below the beat's peak: the previous, opposite sweep's
    tail beats at ``|k|*(dtau - 2t)`` for ``0 <= t < dtau``, a burst chirped at ``2|k|`` through ``|f| < |k|*dtau``;
    by stationary phase each bin it crosses holds ``1/(T*sqrt(2|k|))`` of its amplitude against the beat's
    ``(T - dtau)/T``: ``20*log10(1/(sqrt(2|k|)*(T - dtau)))``."""
    T = system.pulse_length_s
    return 20 * math.log10(1 / (math.sqrt(2 * chirp_rate_hz_s(system)) * (T - delay_s)))


def triangle(cfg: Any, velocity_m_s: float) -> dict[str, Any]:
    """A triangle's up and down range spectra (noise-free, baseband, I/Q) of a target at ``velocity_m_s``,
    its Doppler estimate against ``f_D = -2v/lambda``, and (without Doppler) its turnaround: the triangle's
    spectra less the pulsed up/down pair's at the same repetition interval, the rms over the bins the burst
    crosses (20 bins clear of the beat), against :func:`turnaround_db`."""
    from torchladar.simulator import Simulator

    quiet = {**NOISE_FREE, "system.chirp_direction": "up_down", "sim.fidelity": "baseband", "receiver.detector": "iq",
             "sim.trials": 1, "sim.pulses": 2, "sim.plots": False, "sim.dtype": "float64", "sim.keep_spectra": True,
             "impairments.target_velocity_m_s": velocity_m_s}
    tri = Simulator.from_config(_fmcw(cfg, {**quiet, "system.sweep": "triangle"})).run(progress=False)
    r, s = tri.results, cfg.system
    power = [(20 * torch.log10(y.reshape(-1).abs() / y.abs().max() + 1e-12)).tolist() for y in (tri.spectrum, tri.spectrum_down)]
    # the turnaround without Doppler: the triangle less the pulses at the same PRI (the same beat), without the tail
    still = {**quiet, "impairments.target_velocity_m_s": 0.0}
    tri0 = Simulator.from_config(_fmcw(cfg, {**still, "system.sweep": "triangle"})).run(progress=False)
    pulsed = Simulator.from_config(derived(cfg, {**still, "system.pri_s": s.pulse_length_s})).run(progress=False)
    dtau = 2 * (cfg.scene.range_m - cfg.scene.gate_m) / C
    crossed = int(chirp_rate_hz_s(s) * dtau * s.pulse_length_s) - 20  # the window bins the burst crosses, clear of the beat
    levels = []
    for y, y0 in ((tri0.spectrum, pulsed.spectrum), (tri0.spectrum_down, pulsed.spectrum_down)):
        y, y0 = y.reshape(-1), y0.reshape(-1)
        d = (y - y0).abs()[:max(crossed, 1)] / y0.abs().max()  # window bins 1..crossed
        levels.append(float(10 * torch.log10((d ** 2).mean())))
    return {"velocity_m_s": velocity_m_s, "doppler_true_hz": r["doppler_true_hz"],
            "doppler_estimate_hz": r["doppler_estimate_hz"], "range_bias_m": r["range_bias_m"],
            "range_bias_up_m": r["range_bias_up_m"], "range_bias_down_m": r["range_bias_down_m"],
            "turnaround_db": levels, "turnaround_derived_db": turnaround_db(s, dtau), "spectra_db": power}


def run(cfg: Any, out_dir: Path | None, echo=print) -> dict[str, Any]:
    timer = Timer()
    require_noise(cfg)
    e = cfg.experiment
    table = comparison(cfg)
    powers = [float(v) for v in (e.input_powers_dbm or DEFAULT_INPUT_DBM)]
    points = [_point(cfg, case, p, table) for p in powers for case in CASES]
    measured = {}
    for case in CASES[1:]:
        diffs = [f["output_snr_db"] - q["output_snr_db"] for q, f in zip(
            [q for q in points if q["case"] == "pulsed"], [q for q in points if q["case"] == case])
            if None not in (f["output_snr_db"], q["output_snr_db"])]
        measured[case] = sum(diffs) / len(diffs) if diffs else None
        echo(f"fmcw: {LABELS[case]}: SNR - pulsed = {table['snr_ratio_db'][case]:+.2f} dB derived, "
             + (f"{measured[case]:+.2f} dB simulated (mean over {len(diffs)} powers)" if diffs else "no signal"))
    echo(f"fmcw: resolution c/(2B) = {table['range_resolution_m']:.4g} m both; unambiguous range c*PRI/2 = "
         f"{table['unambiguous_range_m']['pulsed'] / 1e3:.4g} km pulsed, c*T/2 = {table['unambiguous_range_m']['fmcw'] / 1e3:.4g} "
         f"km FMCW; window depth c*f_LPF2/(2k) = {table['window_depth_m']:.4g} m")
    tail = tail_spectra(cfg)
    tri = triangle(cfg, float(e.velocities_m_s[0]) if e.velocities_m_s else DEFAULT_VELOCITY_M_S)
    echo(f"fmcw: triangle, v = {tri['velocity_m_s']:g} m/s: f_D = {tri['doppler_true_hz'] / 1e6:.4f} MHz, estimated "
         f"{tri['doppler_estimate_hz'] / 1e6:.4f} MHz from the up/down pair; the turnaround {tri['turnaround_db'][0]:.2f} (up), "
         f"{tri['turnaround_db'][1]:.2f} (down) dB below the beat, {tri['turnaround_derived_db']:.2f} dB derived")
    header = ["case", "input_power_dbm", "case_power_dbm", "pulses", "output_snr_db", "output_snr_ci95_low_db",
              "output_snr_ci95_high_db", "range_rmse_m", "derived_snr_over_pulsed_db"]
    csv_name = write_csv(out_dir, NAME, header, [
        [p["case"], p["input_power_dbm"], p["case_power_dbm"], p["pulses"], p["output_snr_db"], *p["output_snr_ci95_db"],
         p["range_rmse_m"], table["snr_ratio_db"][p["case"]]] for p in points])
    fig_name = _figure(cfg, powers, points, table, tail, tri, out_dir) if figure_wanted(cfg, out_dir) else None
    return finite({
        "name": NAME, "thesis": "the thesis's pulsed stretch mode (section 5.3) beside FMCW at equal average power",
        "input_powers_dbm": powers, "fidelity": points[0]["fidelity"], "trials_per_point": e.trials_per_point,
        "comparison": table, "simulated_snr_over_pulsed_db": measured, "points": points,
        "tail_hz": tail["tail_hz"], "beat_hz": tail["beat_hz"],
        "triangle": {k: v for k, v in tri.items() if k != "spectra_db"}, "csv": csv_name, "figure": fig_name,
        "runtime_s": timer.elapsed_s, "machine": machine(),
    })


def _figure(cfg, powers, points, table, tail, tri, out_dir) -> str:
    plt = pyplot()
    fig, (a, b, c) = plt.subplots(3, 1, figsize=(8, 11))
    for case in CASES:
        mine = [p for p in points if p["case"] == case]
        ci_errorbar(a, powers, mine, "output_snr_db", "output_snr_ci95_db", fmt="o", ms=4, capsize=3,
                    color=COLOURS[case], label=f"{LABELS[case]}, {mine[0]['pulses']} sweeps/pulses "
                                               f"({table['snr_ratio_db'][case]:+.2f} dB derived)")
        ref = [q["output_snr_db"] for q in points if q["case"] == "pulsed"]
        a.plot(powers, [None if v is None else v + table["snr_ratio_db"][case] for v in ref], color=COLOURS[case],
               lw=0.8, ls="--")
    s = cfg.system
    a.set(xlabel="received power of the pulses [dBm]", ylabel="output SNR [dB]")
    a.set_title(f"one dwell of {table['dwell_s'] * 1e6:g} us, T = {s.pulse_length_s * 1e6:g} us, PRI "
                f"{s.pri_s * 1e6:g} us (duty {table['duty']:.2f}); dashed: pulsed + derived ratio; "
                f"{points[0]['fidelity']}", fontsize=8)
    f = [v / 1e6 for v in tail["freq_hz"]]
    b.plot(f, tail["pulsed"], color="k", lw=0.8, label="pulsed: dechirped signal")
    b.plot(f, tail["fmcw"], color="tab:red", lw=0.6, alpha=0.8, label="FMCW: with the previous sweep's tail")
    for x, lab, col in ((s.lpf2_hz, "LPF2 (the window)", "tab:green"), (tail["tail_hz"], "B - k*dtau", "tab:purple")):
        for sign in (1, -1):
            b.axvline(sign * x / 1e6, color=col, ls=":", lw=1.0, label=lab if sign == 1 else None)
    b.set(xlabel="frequency of the dechirped signal [MHz]", ylabel="dB below the beat", ylim=(-120, 5),
          xlim=(-1.3 * tail["tail_hz"] / 1e6, 1.3 * tail["tail_hz"] / 1e6))
    b.set_title(f"noise-free, if level, R - gate = {cfg.scene.range_m - cfg.scene.gate_m:g} m: beat at "
                f"{tail['beat_hz'] / 1e6:.3g} MHz, the tail at {tail['tail_hz'] / 1e6:.4g} MHz (before LPF2)", fontsize=8)
    k_bins = len(tri["spectra_db"][0])
    bins = [(i + 1) / s.pulse_length_s / 1e6 for i in range(k_bins)]
    for spec, lab, col in zip(tri["spectra_db"], ("up half", "down half (mirrored)"), ("tab:red", "tab:blue")):
        c.plot(bins, spec, color=col, lw=0.9, label=lab)
    c.axvline(tail["beat_hz"] / 1e6, color="k", ls=":", lw=0.8, label="f_b (no Doppler)")
    c.set(xlabel="beat frequency [MHz]", ylabel="dB below its peak", ylim=(-80, 5))
    c.set_title(f"triangle, v = {tri['velocity_m_s']:g} m/s: f_D = {tri['doppler_true_hz'] / 1e6:.4f} MHz, "
                f"(f_up - f_down)/2 = {tri['doppler_estimate_hz'] / 1e6:.4f} MHz (baseband, I/Q, noise-free)", fontsize=8)
    for ax in (a, b, c):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    return save_figure(fig, out_dir, NAME)
