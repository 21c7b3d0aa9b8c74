"""The grid: each level's error against passband (SNR, range RMSE, Pd) with its Monte Carlo
uncertainty, float32 against float64, and the check of the sigmas against the scatter over seeds."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import torch

from torchladar.estimation import GUARD_BINS, detect
from torchladar.levels.auto import scene_cnr_db
from torchladar.simulator import Simulator
from torchladar.units import dbm_to_watts

from benchmarks.fidelity.plan import DETECTORS, REGIMES, Plan, compose, levels_for, overrides, run_sim, true_index


def per_trial(sim: Simulator, out) -> dict[str, np.ndarray]:
    """Per-trial signal power at k_t, noise level, squared range error and detection."""
    cfg = sim.cfg
    Y = out.spectrum
    kt = true_index(cfg)
    p = (Y.abs().to(torch.float64)) ** 2
    far = (torch.arange(p.shape[-1]) - kt).abs() > GUARD_BINS
    truth = out.true_range_m.to(torch.float64)
    e = out.range_estimates_m.to(torch.float64) - truth
    d = detect(Y, kt, cfg.receiver.detection_pfa)
    return {"s": p[:, kt].numpy(), "n": p[:, far].mean(-1).numpy(), "e2": (e**2).numpy(),
            "det": d.numpy().astype(np.float64)}


LN10 = 10.0 / math.log(10.0)


def snr_grad(s: np.ndarray, n: np.ndarray) -> tuple[float | None, np.ndarray | None]:
    S, N = float(s.mean()), float(n.mean())
    if not (S > N > 0):
        return None, None
    return LN10 * math.log((S - N) / N), np.array([LN10 / (S - N), -LN10 / (S - N) - LN10 / N])


def cov(*cols: np.ndarray) -> np.ndarray:
    x = np.stack(cols)
    m = x.shape[1]
    return np.atleast_2d(np.cov(x, ddof=1)) / m if m > 1 else np.full((len(cols), len(cols)), np.nan)


def level_stats(td: dict) -> dict:
    s, n, e2, d = td["s"], td["n"], td["e2"], td["det"]
    m = len(s)
    snr_db, g = snr_grad(s, n)
    S, N = float(s.mean()), float(n.mean())
    se_sn = math.sqrt(float(np.var(s - n, ddof=1)) / m) if m > 1 else math.nan
    out = {"trials": m, "signal_power": S, "noise_power": N, "output_snr_db": snr_db,
           "output_snr_db_sigma": float(math.sqrt(g @ cov(s, n) @ g)) if g is not None else None,
           "signal_significance": (S - N) / se_sn if se_sn > 0 else None}
    ms = float(e2.mean())
    out["range_rmse_m"] = math.sqrt(ms)
    out["range_rmse_rel_sigma"] = (math.sqrt(float(np.var(e2, ddof=1)) / m) / (2 * ms)) if ms > 0 and m > 1 else 0.0
    p = float(d.mean())
    pt = (d.sum() + 0.5) / (m + 1)
    out["detection_probability"] = p
    out["detection_sigma"] = math.sqrt(pt * (1 - pt) / m)
    return out


def compare(a: dict, b: dict, sa: dict, sb: dict, paired: bool) -> dict:
    """Level ``a`` against passband ``b``: SNR difference, RMSE ratio, Pd difference, with sigmas.

    ``a``/``b``: per-trial data (``None`` for the closed form, whose stats ``sa`` carry no MC
    uncertainty); ``paired``: the same noise draws trial by trial.
    """
    res: dict[str, Any] = {"paired": paired}
    if sa["output_snr_db"] is not None and sb["output_snr_db"] is not None:
        diff = sa["output_snr_db"] - sb["output_snr_db"]
        _, gb = snr_grad(b["s"], b["n"])
        if a is None:
            var = float(gb @ cov(b["s"], b["n"]) @ gb)
        else:
            _, ga = snr_grad(a["s"], a["n"])
            if paired:
                C = cov(a["s"], a["n"], b["s"], b["n"])
                g = np.concatenate([ga, -gb])
                var = float(g @ C @ g)
            else:
                var = float(ga @ cov(a["s"], a["n"]) @ ga + gb @ cov(b["s"], b["n"]) @ gb)
        res["snr_error_db"], res["snr_error_sigma_db"] = diff, math.sqrt(max(var, 0.0))
    else:
        res["snr_error_db"], res["snr_error_sigma_db"] = None, None
    # range RMSE ratio a/b: var(log ratio) from the per-trial squared errors
    ra, rb = sa["range_rmse_m"], sb["range_rmse_m"]
    if rb > 0:
        ratio = ra / rb
        if a is None:
            vlog = sb["range_rmse_rel_sigma"] ** 2
        elif paired and len(a["e2"]) == len(b["e2"]) and ra > 0:
            m = len(a["e2"])
            C = np.cov(np.stack([a["e2"], b["e2"]]), ddof=1) / m
            ma, mb = a["e2"].mean(), b["e2"].mean()
            vlog = (C[0, 0] / ma**2 + C[1, 1] / mb**2 - 2 * C[0, 1] / (ma * mb)) / 4
        else:
            # independent runs, tested under the null hypothesis (the same error distribution): the
            # pooled variance of the squared errors, so that rare outliers seen in one run only (the
            # larger one, say) count for both
            ea, eb = a["e2"], b["e2"]
            pooled = np.concatenate([ea, eb])
            m2 = float(pooled.mean())
            vlog = float(np.var(pooled, ddof=1)) / (4 * m2**2) * (1 / len(ea) + 1 / len(eb)) if m2 > 0 else 0.0
        res["range_rmse_ratio"], res["range_rmse_ratio_sigma"] = ratio, ratio * math.sqrt(max(vlog, 0.0))
    else:
        res["range_rmse_ratio"], res["range_rmse_ratio_sigma"] = None, None
    pdiff = sa["detection_probability"] - sb["detection_probability"]
    if a is None:
        vs = sb["detection_sigma"] ** 2
    elif paired and len(a["det"]) == len(b["det"]):
        vs = float(np.var(a["det"] - b["det"], ddof=1)) / len(a["det"])
    else:  # pooled under the null hypothesis, with the (x + 1/2)/(M + 1) estimate of p
        ma, mb = len(a["det"]), len(b["det"])
        pt = (a["det"].sum() + b["det"].sum() + 0.5) / (ma + mb + 1)
        vs = pt * (1 - pt) * (1 / ma + 1 / mb)
    res["pd_diff"], res["pd_diff_sigma"] = pdiff, math.sqrt(vs)

    def within(x, s):
        if x is None or s is None:
            return None
        return bool(abs(x) < 2 * s) or x == 0

    res["snr_within_mc"] = within(res["snr_error_db"], res["snr_error_sigma_db"])
    res["rmse_within_mc"] = within(None if res["range_rmse_ratio"] is None else res["range_rmse_ratio"] - 1,
                                   res["range_rmse_ratio_sigma"])
    res["pd_within_mc"] = within(pdiff, res["pd_diff_sigma"])
    return res


# ------------------------------------------------------------------------------ grid: errors


def run_level(cfg, level: str, trials: int) -> tuple[dict | None, dict, Any]:
    """Run one configuration; its per-trial data (``None`` for the closed form), its statistics and
    the results."""
    sim, out, sec = run_sim(cfg)
    r = out.results
    if level == "budget":
        st = {"trials": trials, "output_snr_db": r["output_snr_db"], "output_snr_db_sigma": 0.0,
              "signal_power": r["signal_power"], "noise_power": r["noise_power"],
              "range_rmse_m": r["range_rmse_m"], "range_rmse_rel_sigma": 0.0,
              "detection_probability": r["detection_probability"], "detection_sigma": 0.0,
              "signal_significance": None}
        td = None
    else:
        td = per_trial(sim, out)
        st = level_stats(td)
        a, b = st["output_snr_db"], r["output_snr_db"]
        st["matches_simulator"] = (a is None and b is None) or (a is not None and b is not None and abs(a - b) < 1e-6)
    st.update(seed=cfg.sim.seed, runtime_s=sec, fidelity=r["fidelity"])
    return td, st, r


def against_passband(plan: Plan, level: str, trials: int, pb_trials: int, td: dict | None, st: dict, ref: dict,
                     sref: dict) -> dict:
    """``level``'s run (``td``, ``st``) against passband's (``ref``, ``sref``): paired where they draw
    the same noise (the same seed, a simulated level, no more trials than passband's)."""
    paired = plan.seeds[level] == plan.seeds["passband"] and level != "budget" and trials <= pb_trials
    b, sb = ref, sref
    if paired and trials < pb_trials:
        # per-trial streams: trial i draws the same noise whatever the ensemble, so the
        # level pairs with passband's first trials
        b = {k: v[:trials] for k, v in ref.items()}
        sb = level_stats(b)
    c = compare(td, b, st, sb, paired)
    c["passband_trials_used"] = len(b["s"])
    c["linear_snr"] = linear_snr_difference(td, b, st, paired)
    return c


def phase_accuracy(plan: Plan, device: str, log) -> list[dict]:
    points = []
    idx = -1
    for det in DETECTORS:
        for power in plan.powers_dbm:
            for P in plan.pulses:
                # every grid point its own noise realisation (seed + 100 x index): otherwise the same
                # normals, scaled, recur at every power and one unlucky draw biases the whole grid
                idx += 1
                point = {"detector": det, "input_power_dbm": power, "pulses": P,
                         "regime": REGIMES.get(power, f"{power:g} dBm"), "levels": {}}
                data = {}
                levels = levels_for(det)
                for level in levels:
                    T = plan.trials[level][P]
                    cfg = compose(overrides(det, level, power, T, P, plan.seeds[level] + 100 * idx, device=device))
                    point["cnr_db"] = scene_cnr_db(cfg, float(dbm_to_watts(power)))
                    data[level], point["levels"][level], _ = run_level(cfg, level, T)
                ref, sref = data["passband"], point["levels"]["passband"]
                for level in levels[1:]:
                    point["levels"][level]["vs_passband"] = against_passband(
                        plan, level, plan.trials[level][P], plan.trials["passband"][P], data[level],
                        point["levels"][level], ref, sref)
                points.append(point)
                pb = sref["output_snr_db"]
                log(f"  {det:8s} {power:6.1f} dBm (CNR {point['cnr_db']:+6.1f} dB) {P:2d} pulses: passband "
                    + ("no signal" if pb is None else f"{pb:6.2f} +- {sref['output_snr_db_sigma']:.2f} dB") + "; "
                    + ", ".join(f"{lv} " + fmt_err(point["levels"][lv]["vs_passband"]) for lv in levels[1:]))
    return points


def linear_snr_difference(a: dict | None, b: dict, sa: dict, paired: bool) -> dict:
    """The output SNR's difference in linear terms, ``(S - N)/N`` of ``a`` minus ``b``'s, with its
    MC sigma (delta method): defined also where one run shows no signal (S <= N), where the dB
    error is not."""
    def lin(d):
        S, N = float(d["s"].mean()), float(d["n"].mean())
        return (S - N) / N, np.array([1 / N, -S / N**2])

    xb, gb = lin(b)
    if a is None:  # the closed form: no MC uncertainty of its own
        xa = (sa["signal_power"] - sa["noise_power"]) / sa["noise_power"]
        var = float(gb @ cov(b["s"], b["n"]) @ gb)
    else:
        xa, ga = lin(a)
        if paired and len(a["s"]) == len(b["s"]):
            g = np.concatenate([ga, -gb])
            var = float(g @ cov(a["s"], a["n"], b["s"], b["n"]) @ g)
        else:
            var = float(ga @ cov(a["s"], a["n"]) @ ga + gb @ cov(b["s"], b["n"]) @ gb)
    d, sd = xa - xb, math.sqrt(max(var, 0.0))
    return {"level": xa, "passband": xb, "difference": d, "sigma": sd, "within_mc": bool(abs(d) < 2 * sd) or d == 0}


def small(x: float, sign: bool = True) -> str:
    """Two decimals, or two significant digits where that would show 0.00."""
    if x != 0 and abs(x) < 0.005:
        return f"{x:+.1e}" if sign else f"{x:.1e}"
    return f"{x:+.2f}" if sign else f"{x:.2f}"


def fmt_err(c: dict) -> str:
    if c["snr_error_db"] is None:
        return "n/a"
    return f"{small(c['snr_error_db'])} +- {small(c['snr_error_sigma_db'], False)}"


def phase_precision(plan: Plan, device: str, log) -> list[dict]:
    rows = []
    for det in DETECTORS:
        for power in plan.precision_powers:
            for level in levels_for(det):
                outs = {}
                for dtype in ("float32", "float64"):
                    cfg = compose(overrides(det, level, power, plan.precision_trials, 1, plan.seeds[level],
                                            dtype, device))
                    outs[dtype] = run_sim(cfg)[1]
                y32 = outs["float32"].spectrum.to(torch.complex128)
                y64 = outs["float64"].spectrum.to(torch.complex128)
                kt = true_index(cfg)
                s32, s64 = outs["float32"].results["output_snr_db"], outs["float64"].results["output_snr_db"]
                rows.append({"detector": det, "level": level, "input_power_dbm": power,
                             "trials": plan.precision_trials, "pulses": 1,
                             "max_rel": float((y32 - y64).abs().max() / y64.abs().max()),
                             "peak_rel": float((y32[:, kt] - y64[:, kt]).abs().max() / y64[:, kt].abs().max()),
                             "snr_db_f32": s32, "snr_db_f64": s64,
                             "snr_diff_db": None if s32 is None or s64 is None else s32 - s64})
        log(f"  {det}: max rel |Y32 - Y64| " + ", ".join(
            f"{r['level']} {r['max_rel']:.1e}" for r in rows if r["detector"] == det
            and r["input_power_dbm"] == plan.precision_powers[0]))
    return rows


def phase_sigma_check(plan: Plan, device: str, log) -> list[dict]:
    """The delta-method SNR sigma against the scatter of the SNR over independent seeds."""
    rows = []
    for det in DETECTORS:
        for level, T in plan.sigma_check_trials.items():
            if level not in levels_for(det):
                continue
            snrs, sigmas, pilot = [], [], []
            for seed in range(100, 100 + plan.sigma_check_seeds):
                cfg = compose(overrides(det, level, plan.timing_power_dbm, T, 1, seed, device=device))
                sim, out, _ = run_sim(cfg)
                st = level_stats(per_trial(sim, out))
                pe = (out.results.get("validity") or {}).get("pilot_noise_error_db")
                if pe is not None:  # rician's pilot: an MC error common to the run's trials
                    pilot.append(pe)
                if st["output_snr_db"] is not None:
                    snrs.append(st["output_snr_db"])
                    sigmas.append(st["output_snr_db_sigma"])
            row = {"detector": det, "level": level, "trials": T, "pulses": 1, "seeds": plan.sigma_check_seeds,
                   "input_power_dbm": plan.timing_power_dbm,
                   "seed_scatter_db": float(np.std(snrs, ddof=1)) if len(snrs) > 1 else None,
                   "mean_delta_sigma_db": float(np.mean(sigmas)) if sigmas else None}
            if pilot:
                row["mean_pilot_noise_error_db"] = float(np.mean(pilot))
            rows.append(row)
            log(f"  {det} {level}: scatter over {len(snrs)} seeds {row['seed_scatter_db']:.3f} dB, "
                f"delta-method sigma {row['mean_delta_sigma_db']:.3f} dB")
    return rows
