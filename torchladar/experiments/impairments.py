"""``impairments``: what target models, laser phase noise, Doppler and turbulence do to the design.

``python -m torchladar experiment=impairment_<name>`` with ``<name>`` (``experiment.impairment``):

``speckle``      eq. 2-8's image SNR against CNR for glint and speckle (beside eq. 2-9), Pd against
                 SNR beside Swerling 0 (Marcum Q) and Swerling I, the Rayleigh amplitude, and the
                 thesis scene's range error for each target model
``phase_noise``  the IF line shape (Lorentzian of width 2*linewidth), the residual phase variance
                 ``2*pi*linewidth*tau``, and both receivers at 100 m, 10 km and 600 km with coherent
                 and non-coherent integration
``doppler``      the range offset ``c*f_D/(2k)`` of the I/Q receiver (none for the envelope) and the
                 coherent-integration loss ``|mean_p exp(j*2*pi*f_D*p*PRI)|**2`` against velocity
``turbulence``   mixing efficiency, link-budget SNR and the simulated output SNR and range error
                 against D/r0

Each writes ``physics_<name>.csv`` and ``physics_<name>.png`` into the run directory and returns
its numbers (``results.json["experiment"]``). The I/Q runs use the ``beat`` level (exact for the
linear receiver, impairments included); the envelope runs ``baseband``. ``docs/physics.md``
shows the figures and what they mean for the 10 cm requirement.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import torch

from torchladar import budget as lb
from torchladar import impairments as imp
from torchladar.constants import SPEED_OF_LIGHT_M_S as C
from torchladar.experiments._common import NOISE_FREE, Timer, derived, figure_wanted, finite, pyplot, save_figure, write_csv
from torchladar.units import db_to_ratio, ratio_to_db
from torchladar.waveform import chirp_rate_hz_s

REQUIREMENT_M = 0.10  # the glaciological community's range accuracy (thesis section 3.2)


def _sim(cfg: Any, changes: dict, **kw):
    from torchladar.simulator import Simulator

    return Simulator.from_config(derived(cfg, {"sim.plots": False, **changes}), **kw).run()


def _bin_range_m(cfg: Any, beat_bins: float) -> float:
    s = cfg.system
    k = chirp_rate_hz_s(s)
    return cfg.scene.gate_m + beat_bins / s.pulse_length_s * C / (2 * k)


def _true_bin(cfg: Any, range_m: float, gate_m: float) -> int:
    s = cfg.system
    k = chirp_rate_hz_s(s)
    return round(2 * k * (range_m - gate_m) / C * s.pulse_length_s) - 1


def range_errors(out, resolution_m: float) -> dict[str, float]:
    """RMSE over all trials, and apart: the outliers (errors beyond one resolution cell, a noise
    peak won) and the RMSE of the rest."""
    err = (out.range_estimates_m - out.true_range_m).double()
    inlier = err.abs() <= resolution_m
    return {"range_rmse_m": float(err.pow(2).mean().sqrt()),
            "outlier_fraction": float((~inlier).double().mean()),
            "inlier_rmse_m": float(err[inlier].pow(2).mean().sqrt()) if bool(inlier.any()) else math.nan,
            "range_bias_m": float(err.mean())}


def _summary(out, cfg: Any | None = None) -> dict[str, Any]:
    """Output SNR, Pd and the range errors of a run. With non-coherent integration (``cfg``
    given) Pd is recounted at the threshold of the mean of N exponential powers
    (:func:`~torchladar.impairments.detect_noncoherent`): the simulator's ``-ln(Pfa)`` is set for
    one exponential power and is far too high there."""
    r = out.results
    pd = r["detection_probability"]
    if cfg is not None and cfg.receiver.integration == "noncoherent" and r["pulses"] > 1:
        s = cfg.system
        k = chirp_rate_hz_s(s)
        true_bin = (torch.round(2 * k * (out.true_range_m - cfg.scene.gate_m) / C * s.pulse_length_s).long() - 1)
        pd = float(imp.detect_noncoherent(out.spectrum, true_bin.clamp(0, out.spectrum.shape[-1] - 1),
                                          cfg.receiver.detection_pfa, r["pulses"]).double().mean())
    return {"output_snr_db": r["output_snr_db"], "detection_probability": pd,
            **range_errors(out, r["range_resolution_m"])}


def _run(cfg: Any, changes: dict, **kw) -> dict[str, Any]:
    """:func:`_sim` and :func:`_summary` of it."""
    return _summary(_sim(cfg, changes, **kw), derived(cfg, changes))


# -------------------------------------------------------------------------------- speckle


def run_speckle(cfg: Any, out_dir: Path | None, echo) -> dict:
    e = cfg.experiment
    n = e.trials_per_point
    cnrs = [float(v) for v in (e.snrs_db or [0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0])]
    iq1 = {"receiver.detector": "iq", "sim.fidelity": "beat", "sim.pulses": 1, "sim.trials": n}
    r_bin = _bin_range_m(cfg, round(2 * chirp_rate_hz_s(cfg.system)
                                    * (cfg.scene.range_m - cfg.scene.gate_m) / C * cfg.system.pulse_length_s))
    kt = _true_bin(cfg, r_bin, cfg.scene.gate_m)
    ref = _sim(cfg, {**iq1, "sim.fidelity": "budget", "impairments.target": "none"}, range_m=r_bin, input_power_w=1e-12)
    per_watt = ref.results["output_snr"] / 1e-12
    pfa = cfg.receiver.detection_pfa
    rows, curves = [], {"glint": [], "speckle": []}
    for target in ("glint", "speckle"):
        for c_db in cnrs:
            out = _sim(cfg, {**iq1, "impairments.target": target}, range_m=r_bin,
                       input_power_w=db_to_ratio(c_db) / per_watt)
            p = out.spectrum.abs() ** 2
            far = (torch.arange(p.shape[-1]) - kt).abs() > 8
            noise = float(p[:, far].mean())
            snr_img = imp.image_snr_from_powers(p[:, kt], noise)
            c = db_to_ratio(c_db)
            theory = imp.pd_glint(c, pfa) if target == "glint" else imp.pd_speckle(c, pfa)
            row = {"target": target, "cnr_db": c_db, "image_snr": snr_img,
                   "image_snr_exact": float(imp.image_snr_exact(c, target)),
                   "image_snr_eq_2_9": float(lb.image_snr(c, math.inf if target == "glint" else 1.0)),
                   "pd": out.results["detection_probability"], "pd_theory": float(theory)}
            rows.append(row)
            curves[target].append(row)
    g = imp.target_factor("speckle", range(20000), 1, cfg.sim.seed).abs().reshape(-1)
    from scipy import stats  # noqa: PLC0415 - scipy.stats takes a while to import

    ks = stats.kstest(g.numpy(), stats.rayleigh(scale=math.sqrt(0.5)).cdf)
    # the thesis scene (600 km, link-budget power, 10 pulses) with the I/Q receiver
    scene_rows = []
    models = [("none", {}), ("glint", {"impairments.target": "glint"}),
              ("speckle rho=0", {"impairments.target": "speckle"}),
              ("speckle rho=0.9", {"impairments.target": "speckle", "impairments.speckle_correlation": 0.9}),
              ("speckle rho=1", {"impairments.target": "speckle", "impairments.speckle_correlation": 1.0}),
              ("speckle rho=0, non-coherent", {"impairments.target": "speckle", "receiver.integration": "noncoherent",
                                               "receiver.estimator": "parabolic"}),
              ("mixture K=3", {"impairments.target": "mixture", "impairments.rician_k": 3.0})]
    for label, ch in models:
        scene_rows.append({"model": label, **_run(cfg, {"receiver.detector": "iq", "sim.fidelity": "beat",
                                                         "sim.trials": n, **ch})})
    write_csv(out_dir, "physics_speckle", list(rows[0]), [list(r.values()) for r in rows])
    write_csv(out_dir, "physics_speckle_scene", list(scene_rows[0]), [list(r.values()) for r in scene_rows])
    for r in scene_rows:
        echo(f"  {r['model']:<28} SNR {r['output_snr_db'] if r['output_snr_db'] is None else round(r['output_snr_db'], 2)} dB, "
             f"Pd {r['detection_probability']:.2f}, RMSE {r['range_rmse_m']:.3g} m, outliers "
             f"{r['outlier_fraction']:.2f}, inlier RMSE {r['inlier_rmse_m']:.3g} m")
    figure = None
    if figure_wanted(cfg, out_dir):
        plt = pyplot()
        fig, ax = plt.subplots(2, 2, figsize=(11, 8))
        fine = torch.linspace(min(cnrs), max(cnrs), 200, dtype=torch.float64)
        lin = db_to_ratio(fine)
        for target, col in (("glint", "C0"), ("speckle", "C3")):
            pts = curves[target]
            ax[0, 0].plot([p["cnr_db"] for p in pts], [ratio_to_db(max(p["image_snr"], 1e-6)) for p in pts], "o",
                          color=col, label=f"{target}: simulated (eq. 2-8)")
            ax[0, 0].plot(fine, ratio_to_db(imp.image_snr_exact(lin, target)), "-", color=col, alpha=0.7,
                          label=f"{target}: complex Gaussian noise, exact")
            ax[0, 0].plot(fine, ratio_to_db(lb.image_snr(lin, math.inf if target == "glint" else 1.0)), "--",
                          color=col, alpha=0.7, label=f"{target}: eq. 2-9")
            ax[0, 1].plot([p["cnr_db"] for p in pts], [p["pd"] for p in pts], "o", color=col, label=f"{target}: simulated")
            theory = imp.pd_glint(lin, pfa) if target == "glint" else imp.pd_speckle(lin, pfa)
            ax[0, 1].plot(fine, theory, "-", color=col,
                          label="Swerling 0: Marcum Q" if target == "glint" else "Swerling I: exp(ln Pfa/(1+SNR))")
        ax[0, 0].set(xlabel="CNR in the range bin [dB]", ylabel="image SNR [dB]", title="image SNR (eqs. 2-8, 2-9)")
        ax[0, 1].set(xlabel="SNR in the range bin [dB]", ylabel="Pd", title=f"detection, Pfa = {pfa:g}, one pulse")
        for a in ax[0]:
            a.grid(alpha=0.3)
            a.legend(fontsize=7)
        ax[1, 0].hist(g.numpy(), bins=80, density=True, alpha=0.6, label="|g|, speckle")
        x = torch.linspace(0, 3.5, 300)
        ax[1, 0].plot(x, 2 * x * torch.exp(-x * x), "k-", label="Rayleigh, E|g|^2 = 1")
        ax[1, 0].set(xlabel="|g|", ylabel="density", title=f"speckle amplitude (KS p = {ks.pvalue:.2f})")
        ax[1, 0].legend(fontsize=8)
        labels = [r["model"] for r in scene_rows]
        ax[1, 1].barh(labels, [r["range_rmse_m"] for r in scene_rows], color="C1", alpha=0.6, label="RMSE, all trials")
        ax[1, 1].barh(labels, [r["inlier_rmse_m"] for r in scene_rows], color="C0", alpha=0.8,
                      label="RMSE within one resolution cell")
        ax[1, 1].axvline(REQUIREMENT_M, color="k", ls=":", label="10 cm")
        ax[1, 1].set_xscale("log")
        ax[1, 1].set(xlabel="range error [m]", ylabel="target model", title=f"600 km, I/Q, {cfg.sim.pulses} pulses, link-budget power")
        ax[1, 1].legend(fontsize=7, loc="lower right")
        ax[1, 1].tick_params(axis="y", labelsize=7)
        figure = save_figure(fig, out_dir, "physics_speckle")
    return {"points": rows, "rayleigh_ks_pvalue": float(ks.pvalue), "scene": scene_rows, "figure": figure,
            "trials_per_point": n}


# ---------------------------------------------------------------------------- phase noise


def run_phase_noise(cfg: Any, out_dir: Path | None, echo) -> dict:
    e = cfg.experiment
    n = e.trials_per_point
    widths = [float(v) for v in (e.linewidths_hz or [0.0, 5e3])]
    dnu = max(widths) or 5e3
    # line shape: exp(j*dphi) over records of 200 coherence times, tau >> coherence time
    T, G = 40.0 / dnu, 2**15
    d = imp.laser_phase_difference(range(64), 1, G, T, 1e3 / dnu, 1.0, dnu, cfg.sim.seed)[:, 0, :-1]
    fs = G / T
    psd = (torch.fft.fft(torch.polar(torch.ones_like(d), d)).abs() ** 2).mean(0) / (G * fs)
    f = torch.fft.fftfreq(G, 1 / fs)
    band = lambda w: float(psd[f.abs() <= w].sum() * fs / G)  # noqa: E731
    line = {"power_within_hwhm": band(dnu), "lorentzian_within_hwhm": 0.5,
            "power_within_10_hwhm": band(10 * dnu), "lorentzian_within_10_hwhm": 2 / math.pi * math.atan(10.0)}
    # residual phase variance against the delay
    taus = [1e-8, 1e-7, 1e-6, 1e-5, 1e-4, 1e-3]
    var = [float(imp.laser_phase_difference(range(4000), 1, 16, cfg.system.pulse_length_s, tau, cfg.system.pri_s, dnu,
                                            cfg.sim.seed)[:, 0, 0].var()) for tau in taus]
    # both receivers at 100 m, 10 km and 600 km
    ranges = [float(v) for v in (e.ranges_m or [100.0, 10e3, 600e3])]
    power_dbm = (float(e.input_powers_dbm[0]) if e.input_powers_dbm
                 else float(_sim(cfg, {"sim.fidelity": "budget"}).results["input_power_dbm"]))
    env_dbm = float(e.input_powers_dbm[1]) if len(e.input_powers_dbm) > 1 else -75.0
    rows = []
    for r in ranges:
        gate = r - min(cfg.scene.range_m - cfg.scene.gate_m, r - 1.0)
        geo = {"scene.range_m": r, "scene.gate_m": gate}
        for w in widths:
            runs = [("iq", "coherent", power_dbm), ("iq", "noncoherent", power_dbm), ("envelope", "coherent", env_dbm)]
            for det, integ, p_dbm in runs:
                ch = {**geo, "receiver.detector": det, "sim.fidelity": "beat" if det == "iq" else "baseband",
                      "sim.trials": n if det == "iq" else max(8, n // 8), "impairments.laser_linewidth_hz": w,
                      "receiver.integration": integ, "scene.input_power_dbm": p_dbm}
                if integ == "noncoherent":
                    ch["receiver.estimator"] = "parabolic"
                rows.append({"range_m": r, "linewidth_hz": w, "receiver": det, "integration": integ,
                             "input_power_dbm": p_dbm, "tau_s": 2 * r / C, **_run(cfg, ch)})
                row = rows[-1]
                echo(f"  {r:>8g} m  {w:>6g} Hz  {det:<8} {integ:<11} SNR "
                     f"{'n/m' if row['output_snr_db'] is None else format(row['output_snr_db'], '.2f')} dB, "
                     f"Pd {row['detection_probability']:.2f}, RMSE {row['range_rmse_m']:.3g} m, inlier "
                     f"{row['inlier_rmse_m']:.3g} m")
    # spectral broadening within one pulse: the noise-free I/Q range spectrum at 600 km
    spectra = {}
    for w in (0.0, dnu):
        out = _sim(cfg, {"receiver.detector": "iq", "sim.fidelity": "beat", "sim.trials": 4, **NOISE_FREE,
                         "sim.taps": ["presum_fft"], "impairments.laser_linewidth_hz": w,
                         "scene.input_power_dbm": power_dbm})
        spectra[w] = (out.taps["presum_fft"].abs() ** 2, out.spectrum.abs() ** 2, out.beat_axis_hz)
    write_csv(out_dir, "physics_phase_noise", list(rows[0]), [list(r.values()) for r in rows])
    figure = None
    if figure_wanted(cfg, out_dir):
        plt = pyplot()
        fig, ax = plt.subplots(2, 2, figsize=(11, 8))
        pos = (f > 0) & (f < 50 * dnu)
        ax[0, 0].loglog(f[pos], psd[pos], ".", ms=2, label="|FFT exp(j dphi)|^2, 64 records")
        ax[0, 0].loglog(f[pos], imp.lorentzian_psd(f[pos], 2 * dnu), "k-", label=f"Lorentzian, FWHM 2 x {dnu:g} Hz")
        ax[0, 0].set(xlabel="frequency offset [Hz]", ylabel="PSD [1/Hz]", title="IF line shape, tau >> coherence time")
        ax[0, 0].legend(fontsize=8)
        ax[0, 1].loglog(taus, var, "o", label="simulated Var dphi")
        tt = torch.logspace(-8, -3, 50, dtype=torch.float64)
        ax[0, 1].loglog(tt, 2 * math.pi * dnu * tt, "k-", label="2 pi linewidth tau")
        for r in ranges:
            ax[0, 1].axvline(2 * r / C, color="grey", ls=":", lw=0.8)
        ax[0, 1].set(xlabel="delay tau [s]", ylabel="variance [rad^2]", title="residual phase variance (dotted: the ranges)")
        ax[0, 1].legend(fontsize=8)
        peak = float(spectra[0.0][0].mean((0, 1)).max())
        for w, col in ((0.0, "C0"), (dnu, "C3")):
            per, integ, axis = spectra[w]
            ax[1, 0].plot(axis / 1e6, ratio_to_db(per.mean((0, 1)) / peak + 1e-12), color=col, lw=1.2,
                          label=f"mean |Y_p|^2 (one pulse), {w:g} Hz")
            ax[1, 0].plot(axis / 1e6, ratio_to_db(integ.mean(0) / peak + 1e-12), color=col, lw=1, ls="--",
                          label=f"mean |mean_p Y_p|^2 ({cfg.sim.pulses} pulses), {w:g} Hz")
        ax[1, 0].set(xlim=(4.0, 4.7), ylim=(-40, 2), xlabel="beat frequency [MHz]", ylabel="power [dB]",
                     title="I/Q range spectrum at 600 km, noise-free, 4 trials")
        ax[1, 0].legend(fontsize=7)
        for det, integ, mk in (("iq", "coherent", "o-"), ("iq", "noncoherent", "s--"), ("envelope", "coherent", "^:")):
            for w, col in ((0.0, "C0"), (dnu, "C3")):
                sel = [x for x in rows if x["receiver"] == det and x["integration"] == integ and x["linewidth_hz"] == w]
                ax[1, 1].loglog([x["range_m"] for x in sel], [x["inlier_rmse_m"] for x in sel], mk, color=col,
                                label=f"{det} {integ}, {w:g} Hz")
        ax[1, 1].axhline(REQUIREMENT_M, color="k", ls=":")
        ax[1, 1].set(xlabel="range [m]", ylabel="RMSE within one cell [m]", title="range error, 10 pulses")
        ax[1, 1].legend(fontsize=6)
        figure = save_figure(fig, out_dir, "physics_phase_noise")
    return {"line_shape": line, "residual_variance": [{"tau_s": t, "variance_rad2": v, "theory_rad2": 2 * math.pi * dnu * t}
                                                       for t, v in zip(taus, var)],
            "points": rows, "figure": figure, "trials_per_point": n, "linewidth_hz": dnu}


# -------------------------------------------------------------------------------- Doppler


def run_doppler(cfg: Any, out_dir: Path | None, echo) -> dict:
    e, s = cfg.experiment, cfg.system
    vs = [float(v) for v in (e.velocities_m_s or [-1e-2, -3e-3, -1e-3, -3e-4, -1e-4, 0.0, 1e-4, 3e-4, 1e-3, 3e-3, 1e-2])]
    k = chirp_rate_hz_s(s)
    quiet = {**NOISE_FREE, "sim.dtype": "float64", "sim.trials": 1,
             "receiver.estimator": "zoom"}
    still = {}
    for det in ("iq", "envelope"):
        o1 = _sim(cfg, {**quiet, "receiver.detector": det, "sim.fidelity": "beat", "sim.pulses": 1})
        oN = _sim(cfg, {**quiet, "receiver.detector": det, "sim.fidelity": "beat"})
        still[det] = (float(o1.range_estimates_m[0]), float(o1.spectrum.abs().max()), float(oN.spectrum.abs().max()))
    rows = []
    for v in vs:
        f_d = imp.doppler_shift_hz(imp.range_rate_m_s(v, 0.0), s.wavelength_m)
        for det in ("iq", "envelope"):
            ch = {**quiet, "receiver.detector": det, "sim.fidelity": "beat", "impairments.target_velocity_m_s": v}
            o1 = _sim(cfg, {**ch, "sim.pulses": 1})
            oN = _sim(cfg, ch)
            # N pulses against one pulse of the same velocity: the in-pulse shift (scalloping) cancels
            loss = (float(oN.spectrum.abs().max()) / float(o1.spectrum.abs().max())) ** 2
            expect = abs(complex(imp.pulse_doppler_phase(f_d, cfg.sim.pulses, s.pri_s).mean())) ** 2 if det == "iq" else 1.0
            # the up/down pair (one up and one down chirp): its mean range and its Doppler estimate
            pair = _sim(cfg, {**ch, "sim.pulses": 2, "system.chirp_direction": "up_down"}).results
            rows.append({"velocity_m_s": v, "doppler_hz": f_d, "receiver": det,
                         "range_offset_m": float(o1.range_estimates_m[0]) - still[det][0],
                         "range_offset_theory_m": C * f_d / (2 * k) if det == "iq" else 0.0,
                         "integration_gain": loss, "integration_gain_theory": expect,
                         "up_down_range_offset_m": pair["range_bias_m"] - (still[det][0] - float(cfg.scene.range_m)),
                         "up_down_doppler_estimate_hz": pair["doppler_estimate_hz"]})
    # the same offsets from the sampled baseband level, one velocity (a cross-check of the beat model)
    v_chk = 0.05
    f_chk = imp.doppler_shift_hz(v_chk, s.wavelength_m)
    check = {}
    for det in ("iq", "envelope"):
        base = {**quiet, "receiver.detector": det, "sim.fidelity": "baseband", "sim.pulses": 1}
        check[det] = (float(_sim(cfg, {**base, "impairments.target_velocity_m_s": v_chk}).range_estimates_m[0])
                      - float(_sim(cfg, base).range_estimates_m[0]))
    tol_bias = REQUIREMENT_M * 2 * k * s.wavelength_m / (2 * C)  # |v| giving a 10 cm offset
    tol_coh = 0.443 / (cfg.sim.pulses * s.pri_s) * s.wavelength_m / 2  # |v| of the N-pulse gain's half power
    write_csv(out_dir, "physics_doppler", list(rows[0]), [list(r.values()) for r in rows])
    for r in rows:
        echo(f"  v = {r['velocity_m_s']:+.1e} m/s, f_D = {r['doppler_hz']:+.4g} Hz, {r['receiver']:<8} range offset "
             f"{r['range_offset_m']:+.4g} m (theory {r['range_offset_theory_m']:+.4g}), coherent gain "
             f"{r['integration_gain']:.3f} ({r['integration_gain_theory']:.3f}); up/down pair: range offset "
             f"{r['up_down_range_offset_m']:+.2g} m"
             + (f", f_D estimate {r['up_down_doppler_estimate_hz']:+.4g} Hz" if r["receiver"] == "iq" else ""))
    figure = None
    if figure_wanted(cfg, out_dir):
        plt = pyplot()
        fig, ax = plt.subplots(1, 2, figsize=(11, 4.2))
        for det, mk in (("iq", "o"), ("envelope", "s")):
            sel = [r for r in rows if r["receiver"] == det]
            ax[0].plot([r["velocity_m_s"] * 1e3 for r in sel], [r["range_offset_m"] for r in sel], mk, label=f"{det}: simulated")
            ax[0].plot([r["velocity_m_s"] * 1e3 for r in sel], [r["up_down_range_offset_m"] for r in sel], mk,
                       mfc="none", ms=10, label=f"{det}: up/down pair, mean")
            ax[1].plot([r["velocity_m_s"] * 1e3 for r in sel], [r["integration_gain"] for r in sel], mk,
                       label=f"{det}: simulated")
        vv = torch.linspace(min(vs), max(vs), 400, dtype=torch.float64)
        fd = -2 * vv / s.wavelength_m
        ax[0].plot(vv * 1e3, C * fd / (2 * k), "k-", lw=0.8, label="c f_D/(2k)")
        ax[0].axhspan(-REQUIREMENT_M, REQUIREMENT_M, color="g", alpha=0.15, label="+/- 10 cm")
        ax[0].set(xlabel="line-of-sight velocity [mm/s] (+: receding)", ylabel="range offset [m]",
                  title="range-Doppler coupling (one pulse)")
        gain = torch.tensor([abs(complex(imp.pulse_doppler_phase(float(x), cfg.sim.pulses, s.pri_s).mean())) ** 2 for x in fd])
        ax[1].plot(vv * 1e3, gain, "k-", lw=0.8, label="|mean_p exp(j 2 pi f_D p PRI)|^2")
        ax[1].set(xlabel="line-of-sight velocity [mm/s]", ylabel="coherent integration gain / N^2",
                  title=f"pulse-to-pulse Doppler phase, {cfg.sim.pulses} pulses, PRI {s.pri_s * 1e6:g} us")
        for a in ax:
            a.grid(alpha=0.3)
            a.legend(fontsize=8)
        figure = save_figure(fig, out_dir, "physics_doppler")
    return {"points": rows, "velocity_for_10cm_offset_m_s": tol_bias, "half_power_velocity_m_s": tol_coh,
            "baseband_check": {"velocity_m_s": v_chk, "doppler_hz": f_chk, "iq_offset_m": check["iq"],
                               "iq_theory_m": C * f_chk / (2 * k), "envelope_offset_m": check["envelope"]},
            "figure": figure}


# ----------------------------------------------------------------------------- turbulence


def run_turbulence(cfg: Any, out_dir: Path | None, echo) -> dict:
    from torchladar.link_budget import LinkBudget

    e, s = cfg.experiment, cfg.system
    n = e.trials_per_point
    xs = [float(v) for v in (e.d_over_r0 or [0.0, 0.3, 1.0, 2.0, 3.0, 5.0, 10.0])]
    rows = []
    for x in xs:
        r0 = None if x == 0 else s.aperture_diameter_m / x
        c = derived(cfg, {"scene.fried_parameter_m": r0})
        budget = LinkBudget.from_config(c.system, c.scene, c.budget, c.sim.pulses, c.receiver)
        summary = _run(cfg, {"scene.fried_parameter_m": r0, "receiver.detector": "iq", "sim.fidelity": "beat",
                             "sim.trials": n})
        cf = _sim(cfg, {"scene.fried_parameter_m": r0, "receiver.detector": "iq", "sim.fidelity": "budget"})
        rows.append({"d_over_r0": x, "r0_m": r0, "efficiency": float(imp.turbulence_efficiency(x)),
                     "efficiency_db": ratio_to_db(float(imp.turbulence_efficiency(x))),
                     "snr_coherent_db": budget.snr_coherent_db, "snr_stretch_db": budget.snr_stretch_db,
                     "budget_output_snr_db": cf.results["output_snr_db"], **summary})
        r = rows[-1]
        echo(f"  D/r0 = {x:<5g} eta = {r['efficiency_db']:+.2f} dB, SNR_coh {r['snr_coherent_db']:.2f} dB, simulated SNR "
             f"{'n/m' if r['output_snr_db'] is None else format(r['output_snr_db'], '.2f')} dB, Pd "
             f"{r['detection_probability']:.2f}, inlier RMSE {r['inlier_rmse_m']:.3g} m, outliers {r['outlier_fraction']:.2f}")
    write_csv(out_dir, "physics_turbulence", list(rows[0]), [list(r.values()) for r in rows])
    figure = None
    if figure_wanted(cfg, out_dir):
        plt = pyplot()
        fig, ax = plt.subplots(1, 2, figsize=(11, 4.2))
        xx = torch.logspace(-1.5, 1.5, 200, dtype=torch.float64)
        pos = [r for r in rows if r["d_over_r0"] > 0]
        ax[0].semilogx(xx, ratio_to_db(imp.turbulence_efficiency(xx)), "k-", label="[1 + (D/r0)^(5/3)]^(-6/5)")
        ax[0].semilogx(xx, ratio_to_db(xx ** -2.0), "k:", lw=0.8, label="(r0/D)^2")
        ax[0].semilogx([r["d_over_r0"] for r in pos],
                       [(r["budget_output_snr_db"] or math.nan) - (rows[0]["budget_output_snr_db"] or math.nan) for r in pos],
                       "o", label="closed-form output SNR change (sim.fidelity=budget)")
        ax[0].set(ylim=(-35, 2), xlabel="D/r0", ylabel="dB", title="heterodyne mixing efficiency")
        ax[0].legend(fontsize=8)
        ax[1].semilogx([r["d_over_r0"] for r in pos], [r["inlier_rmse_m"] for r in pos], "o-", label="RMSE within one cell")
        ax[1].semilogx([r["d_over_r0"] for r in pos], [r["range_rmse_m"] for r in pos], "s--", label="RMSE, all trials")
        ax[1].axhline(REQUIREMENT_M, color="k", ls=":", label="10 cm")
        ax[1].set_yscale("log")
        ax[1].set(xlabel="D/r0", ylabel="range error [m]", title="600 km, I/Q, link-budget power")
        ax2 = ax[1].twinx()
        ax2.semilogx([r["d_over_r0"] for r in pos], [r["detection_probability"] for r in pos], "g^:", label="Pd")
        ax2.set_ylabel("Pd", color="g")
        for a in ax:
            a.grid(alpha=0.3)
        ax[1].legend(fontsize=8, loc="upper left")
        figure = save_figure(fig, out_dir, "physics_turbulence")
    return {"points": rows, "figure": figure, "trials_per_point": n}


SWEEPS = {"speckle": run_speckle, "phase_noise": run_phase_noise, "doppler": run_doppler, "turbulence": run_turbulence}


def run(cfg: Any, out_dir: Path | None, echo=print) -> dict[str, Any]:
    timer = Timer()
    name = cfg.experiment.impairment
    echo(f"experiment impairments: {name}")
    result = SWEEPS[name](cfg, out_dir, echo)
    result.update({"impairment": name, "runtime_s": timer.elapsed_s})
    return finite(result)
