"""The rician level against the exact chains: accuracy on scenes it was not tuned on, Gaussianity, speed.

    python -m benchmarks.rician [--quick] [--out docs/rician.md] [--json benchmarks/results/rician.json]
                                [--sections noise_profile,signal_noise,accuracy,gaussianity,speed] [--render]

``--sections`` reruns only those (the others are read back from ``--json``, each with the date it
was measured on, which the document prints); ``--render`` rewrites the document from ``--json``.

* **noise_profile**: the noise-only closed form against a pilot of the baseband chain (plain and
  with its control variate), three pulse lengths, CNR -36 to -8 dB.
* **signal_noise**: the closed form with the signal x noise products (the default profile above
  CNR -27 dB) against long pilots, three pulse lengths, CNR -20 to +19 dB, and its time.
* **accuracy**: on the default thesis scene (600 km, link-budget power), the fidelity benchmark's
  grid (envelope receiver, -95 .. -50 dBm, 1 and 10 pulses) and off-grid scenes (the section-5.3
  system at 100 m, other LO powers, NEP, modulation index, a Butterworth chain, an up/down pair),
  ``rician`` against ``passband`` (the reference): output SNR within max(0.3 dB, 2 sigma),
  detection probability within 2 sigma, range RMSE within 10 % (or 2 sigma) where it is
  measurable. Linear SNR where either run has no measurable signal (S <= N).
* **Gaussianity**: the false-alarm rate of far-from-target bins at the design Pfa 1e-4 and 1e-6
  (threshold ``-ln(Pfa)`` times the trial's noise level), rician against baseband (passband is too
  slow for 1e6 bins), near and below threshold.
* **speed**: time per pulse at one torch thread for ensembles of 256, 1024 and 4096 pulses, and
  for every accuracy scene at 256 and at 4096 pulses (from which the ensemble that reaches 1000x
  follows, :func:`ensemble_for_speedup`), against the NumPy/SciPy float64 chain
  (``benchmarks/numpy_baseline.py``) in the same process, each the best of 5 runs
  (:data:`REPEATS`), the chain's run in turn with the level's (:func:`time_case`).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import torch

from benchmarks.machine import machine, machine_line
from benchmarks.numpy_baseline import run_baseline
from torchladar.compose import compose
from torchladar.estimation import GUARD_BINS, power_spectrum
from torchladar.levels import scene_cache
from torchladar.simulator import Simulator
from torchladar.units import dbm_to_watts

NEAR = ["system=thesis_simulation", "scene.range_m=100", "scene.gate_m=0.001"]
SCENES = (
    [("default scene (600 km, link-budget power)", [], 10)]
    + [(f"grid {p} dBm, {n} pulse(s)", [f"scene.input_power_dbm={p}"], n) for p in (-95, -84, -72, -59, -50) for n in (1, 10)]
    + [(f"100 m, {p} dBm", NEAR + [f"scene.input_power_dbm={p}"], 1) for p in (-80, -70, -63)]
    + [("100 m, P_LO 5 mW, -69 dBm", NEAR + ["system.lo_power_w=5e-3", "scene.input_power_dbm=-69"], 1),
       ("100 m, NEP 2.4e-12, -70 dBm", NEAR + ["system.nep_w_rthz=2.4e-12", "scene.input_power_dbm=-70"], 1),
       ("100 m, a = 0.5, -66 dBm", NEAR + ["system.modulation_index=0.5", "scene.input_power_dbm=-66"], 1),
       ("100 m, Butterworth, -72 dBm", NEAR + ["system.filter_shape=butterworth", "scene.input_power_dbm=-72"], 1),
       ("100 m, up/down pair, -72 dBm", NEAR + ["system.chirp_direction=up_down", "scene.input_power_dbm=-72"], 4)]
)


def configure(overrides: list[str], fidelity: str, trials: int, pulses: int, seed: int = 0):
    return compose(overrides + [f"sim.fidelity={fidelity}", f"sim.trials={trials}", f"sim.pulses={pulses}",
                                f"sim.seed={seed}", "sim.plots=false", "sim.device=cpu"])


def run(overrides: list[str], fidelity: str, trials: int, pulses: int, seed: int = 0):
    return Simulator.from_config(configure(overrides, fidelity, trials, pulses, seed)).run(progress=False)


def statistics(out) -> dict:
    """Output SNR (linear and dB) with standard errors, Pd and RMSE with theirs."""
    r = out.results
    power = power_spectrum(out.spectrum)
    trials = power.shape[0]
    kt = true_bin(out)
    s_i = power.gather(-1, kt.reshape(-1, 1)).squeeze(-1)
    n = r["noise_power"]
    lo, hi = r["output_snr_db_ci95"]
    e2 = (out.range_estimates_m - out.true_range_m).double() ** 2
    rmse = float(e2.mean().sqrt())
    pd = r["detection_probability"]
    return {"snr": r["output_snr"], "snr_db": r["output_snr_db"],
            "snr_se_db": (hi - lo) / (2 * 1.96) if lo is not None and hi is not None else None,
            "snr_se_linear": float(s_i.std() / math.sqrt(trials) / n), "signal": r["signal_power"], "noise": n,
            "pd": pd, "pd_se": math.sqrt(max(pd * (1 - pd), 1 / trials) / trials), "rmse_m": rmse,
            "rmse_se_m": float(e2.std() / (2 * max(rmse, 1e-300) * math.sqrt(trials))), "trials": trials}


def compare(ref: dict, fast: dict) -> dict:
    """The rician level's errors against the reference and whether each meets its target."""
    out = {}
    if ref["snr_db"] is not None and fast["snr_db"] is not None and ref["snr_se_db"] and fast["snr_se_db"]:
        sigma = math.hypot(ref["snr_se_db"], fast["snr_se_db"])
        d = fast["snr_db"] - ref["snr_db"]
        out.update(snr_error_db=d, snr_sigma_db=sigma, snr_ok=abs(d) <= max(0.3, 2 * sigma))
    else:  # no measurable signal in one of them: the linear SNR, with its spread over trials
        sigma = math.hypot(ref["snr_se_linear"], fast["snr_se_linear"])
        d = fast["snr"] - ref["snr"]
        out.update(snr_error_linear=d, snr_sigma_linear=sigma, snr_ok=abs(d) <= 2 * sigma)
    pd_sigma = math.hypot(ref["pd_se"], fast["pd_se"])
    out.update(pd_error=fast["pd"] - ref["pd"], pd_sigma=pd_sigma, pd_ok=abs(fast["pd"] - ref["pd"]) <= 2 * pd_sigma)
    ratio = fast["rmse_m"] / ref["rmse_m"]
    rmse_sigma = math.hypot(ref["rmse_se_m"] / ref["rmse_m"], fast["rmse_se_m"] / fast["rmse_m"])
    out.update(rmse_ratio=ratio, rmse_ratio_sigma=rmse_sigma, rmse_ok=abs(ratio - 1) <= max(0.10, 2 * rmse_sigma))
    return out


def accuracy(quick: bool) -> list[dict]:
    rows = []
    scenes = SCENES[:4] if quick else SCENES
    for name, overrides, pulses in scenes:
        ref_trials = (48 if pulses > 1 else 160) // (4 if quick else 1)
        t0 = time.perf_counter()
        ref = statistics(run(overrides, "passband", ref_trials, pulses, seed=1))
        t_ref = time.perf_counter() - t0
        t0 = time.perf_counter()
        out = run(overrides, "rician", 2048 // (4 if quick else 1), pulses, seed=2)
        t_fast = time.perf_counter() - t0
        fast = statistics(out)
        row = {"scene": name, "overrides": overrides, "pulses": pulses, "passband": ref, "rician": fast,
               "pilot_noise_error_db": out.results["validity"].get("pilot_noise_error_db"),
               "noise_profile": out.results["validity"].get("noise_profile"),
               "seconds": {"passband": t_ref, "rician": t_fast}, **compare(ref, fast)}
        rows.append(row)
        print(f"{name:<40} SNR {fmt(ref['snr_db'])} vs {fmt(fast['snr_db'])}  Pd {ref['pd']:.3f} vs {fast['pd']:.3f}  "
              f"RMSE x{row['rmse_ratio']:.3f}  ok: {row['snr_ok']} {row['pd_ok']} {row['rmse_ok']}", flush=True)
    return rows


def fmt(v) -> str:
    return "  n/m " if v is None else f"{v:6.2f}"


def false_alarm_rate(out, pfa: float) -> tuple[float, int]:
    """The fraction of bins more than GUARD_BINS from the true beat that exceed ``-ln(pfa)`` times
    their trial's noise level (the mean of those bins), and how many bins were counted."""
    power = power_spectrum(out.spectrum)
    kt = true_bin(out)
    idx = torch.arange(power.shape[-1])
    far = (idx.unsqueeze(0) - kt.reshape(-1, 1)).abs() > GUARD_BINS
    level = (power * far).sum(-1, keepdim=True) / far.sum(-1, keepdim=True)
    hits = ((power > -math.log(pfa) * level) & far).sum()
    return float(hits / far.sum()), int(far.sum())


def true_bin(out) -> torch.Tensor:
    """The window index of the true beat, per trial (as the read-out takes it)."""
    return (out.beat_axis_hz - out.results["beat_frequency_hz"]).abs().argmin().expand(out.spectrum.shape[0])


#: the noise-profile check's pulse lengths: overrides, and pilot pulses for about 0.03 dB
PROFILE_PULSES = (("40 us", [], 64),
                  ("10 us", ["system.pulse_length_s=1e-5", "system.pri_s=2.5e-5", "scene.gate_m=0.001",
                             "scene.range_m=40"], 256),
                  ("4 us", ["system.pulse_length_s=4e-6", "system.pri_s=1e-5", "scene.gate_m=0.001",
                            "scene.range_m=15.13"], 640))


def noise_profile_check() -> list[dict]:
    """The noise-only closed form against the pilot of the baseband chain, on the default system at
    three pulse lengths and powers from far below to near threshold: the plain pilot's mean noise
    level over the closed form's (the signal x noise share the closed form leaves out) and the two
    time profiles' correlation; and the controlled pilot (the same noise without the signal as a
    control variate on the closed form): its level and how much it shrinks the variance."""
    from torchladar.levels.common import scene_cnr_db

    rows = []
    for length, overrides, pulses in PROFILE_PULSES:
        for power in (-100, -90, -84, -78, -72):
            cfg = configure(overrides + [f"scene.input_power_dbm={power}", f"sim.pilot_pulses={pulses}"], "rician", 2, 1)
            row = {"pulse_length": length, "input_power_dbm": power, "pilot_pulses": pulses,
                   "cnr_db": scene_cnr_db(cfg, float(dbm_to_watts(power)))}
            with torch.no_grad():
                for controlled in (False, True):
                    level = Simulator.from_config(cfg).level
                    level.controlled = controlled  # the plain pilot, then the controlled one
                    profile, closed = level.pilot_profile(level.setup.scene), level.noise_only_profile()
                    key = "controlled" if controlled else "plain"
                    row[f"{key}_over_closed_form"] = float(profile.mean() / closed.mean())
                    row[f"{key}_error_db"] = level.pilot_error_db
                    if not controlled:
                        row["profile_correlation"] = float(torch.corrcoef(torch.stack([profile, closed]))[0, 1])
            row["variance_reduction"] = (10 ** (row["plain_error_db"] / 10) - 1) ** 2 / \
                (10 ** (row["controlled_error_db"] / 10) - 1) ** 2
            rows.append(row)
            print(f"{length}, {power} dBm, CNR {row['cnr_db']:.1f} dB: plain pilot / closed form "
                  f"{row['plain_over_closed_form']:.4f} ({row['plain_error_db']:.3f} dB), controlled "
                  f"{row['controlled_over_closed_form']:.4f} ({row['controlled_error_db']:.3f} dB), variance / "
                  f"{row['variance_reduction']:.1f}", flush=True)
    return rows


#: the signal x noise check's pulse lengths and pilots (about 0.015 dB of Monte Carlo error each)
SIGNAL_PROFILE_PULSES = (("40 us", [], 200), (PROFILE_PULSES[1][0], PROFILE_PULSES[1][1], 800),
                         (PROFILE_PULSES[2][0], PROFILE_PULSES[2][1], 2000))


def signal_noise_check(quick: bool) -> list[dict]:
    """The closed form with the signal x noise products (the default profile above CNR -27 dB)
    against a long pilot of the baseband chain, photodiode CNR -20 to +19 dB at three pulse lengths:
    the mean noise level's ratio, its worst eighth of the pulse, the noise-only form's ratio, and the
    closed form's time (best of 3, one torch thread)."""
    from torchladar.levels.common import scene_cnr_db

    torch.set_num_threads(1)
    rows = []
    for length, overrides, pulses in SIGNAL_PROFILE_PULSES[:1] if quick else SIGNAL_PROFILE_PULSES:
        for power in (-84, -72, -59) if quick else (-84, -78, -72, -66, -59, -50, -45):
            cfg = configure(overrides + [f"scene.input_power_dbm={power}", f"sim.pilot_pulses={pulses}"], "rician", 2, 1)
            with torch.no_grad():
                level = Simulator.from_config(cfg).level
                scene = level.setup.scene
                pilot = level.pilot_profile(scene)
                seconds = []
                for _ in range(3):
                    begin = time.perf_counter()
                    closed = level.signal_noise_profile(scene)
                    seconds.append(time.perf_counter() - begin)
                noise_only = level.noise_only_profile()
            eighths = [float(c.mean() / p.mean()) for c, p in zip(closed.chunk(8), pilot.chunk(8))]
            rows.append({"pulse_length": length, "input_power_dbm": power, "pilot_pulses": pulses,
                         "cnr_db": scene_cnr_db(cfg, float(dbm_to_watts(power))), "controlled": level.controlled,
                         "closed_over_pilot": float(closed.mean() / pilot.mean()), "pilot_error_db": level.pilot_error_db,
                         "worst_eighth": max(eighths, key=lambda r: abs(r - 1)),
                         "noise_only_over_pilot": float(noise_only.mean() / pilot.mean()), "seconds": min(seconds)})
            r = rows[-1]
            print(f"{length}, {power} dBm, CNR {r['cnr_db']:.1f} dB: closed form / pilot {r['closed_over_pilot']:.4f} "
                  f"(pilot {r['pilot_error_db']:.3f} dB; worst eighth {r['worst_eighth']:.3f}), noise-only / pilot "
                  f"{r['noise_only_over_pilot']:.4f}, {r['seconds'] * 1e3:.1f} ms", flush=True)
    return rows


def gaussianity(quick: bool) -> list[dict]:
    rows = []
    trials = 600 if quick else 4096
    for name, overrides in (("default scene, 1 pulse (far below threshold)", []),
                            ("100 m, -72 dBm, 1 pulse (near threshold)", NEAR + ["scene.input_power_dbm=-72"])):
        for level in ("baseband", "rician"):
            out = run(overrides, level, trials, 1, seed=3)
            row = {"scene": name, "level": level, "trials": trials}
            for pfa in (1e-4, 1e-6):
                rate, bins = false_alarm_rate(out, pfa)
                row[f"pfa_{pfa:g}"] = rate
                row["bins"] = bins
            rows.append(row)
            print(f"{name:<45} {level:<9} Pfa(1e-4) {row['pfa_0.0001']:.2e}  Pfa(1e-6) {row['pfa_1e-06']:.2e} "
                  f"({row['bins']} bins)", flush=True)
    return rows


#: the runs each speed figure is the best of (the NumPy chain's and the level's alike): this shared
#: machine's other load slows single runs by up to 2x
REPEATS = 5
#: the smallest ensemble of the speed target (trials x pulses)
ENSEMBLE_PULSES = 256
#: the larger ensemble every accuracy scene is timed at too: with the 256-pulse run it separates a
#: run's cost per scene from its cost per pulse (:func:`ensemble_for_speedup`)
LARGE_ENSEMBLE_PULSES = 4096
#: the speed target against the NumPy chain, per pulse
TARGET_SPEEDUP = 1000


def speed(quick: bool) -> list[dict]:
    """The two speed scenes at three ensemble sizes (``"table": "sizes"``), then every accuracy
    scene at its smallest ensemble of :data:`ENSEMBLE_PULSES` pulses or more (``"grid"``: its own
    pulses, ``ceil(256/pulses)`` trials) and of :data:`LARGE_ENSEMBLE_PULSES` (``"grid_large"``),
    each timed by :func:`time_case`."""
    torch.set_num_threads(1)
    baseline_cfg = compose(["sim.plots=false", "sim.device=cpu"])
    cases = [("sizes", scene, overrides, trials, pulses) for scene, overrides in SPEED_SCENES
             for trials, pulses in ((1, 256), (4, 256), (16, 256))]
    cases += [(table, scene, overrides, math.ceil(size / pulses), pulses) for scene, overrides, pulses in SCENES
              for table, size in (("grid", ENSEMBLE_PULSES), ("grid_large", LARGE_ENSEMBLE_PULSES))]
    rows, warm = [], set()
    for table, scene, overrides, trials, pulses in cases[:1] if quick else cases:
        if (scene, pulses) not in warm:  # one untimed run of the scene: imports, the reference configuration
            run(overrides, "rician", trials, pulses)  # auto compares with, the first full-size run's allocations
            warm.add((scene, pulses))
        row = {"table": table, "scene": scene, **time_case(baseline_cfg, overrides, trials, pulses)}
        for start in ("cold", "warm"):
            print(f"rician, {scene}, {trials} x {pulses} pulses, {start}: {row[f'{start}_per_pulse_s'] * 1e6:.1f} "
                  f"us/pulse, NumPy {row['numpy_per_pulse_s'] * 1e3:.1f} ms/pulse: {row[f'{start}_speedup']:.0f}x",
                  flush=True)
        rows.append(row)
    scene_cache.clear()
    return rows


def time_case(baseline_cfg, overrides: list[str], trials: int, pulses: int) -> dict:
    """The level's cold and warm runs of one case, in turn with the NumPy chain's: each of
    :data:`REPEATS` rounds runs the chain's first 2 pulses, then the cold run, then the warm one, so
    that a change in the machine's other load reaches both sides of a ratio; the best of each."""
    best = {"numpy": math.inf, "cold": math.inf, "warm": math.inf}
    for rep in range(REPEATS):
        best["numpy"] = min(best["numpy"], run_baseline(baseline_cfg, trials=1, pulses=2, seed=rep)[1] / 2)
        for start in ("cold", "warm"):
            scene_cache.clear()
            if start == "warm":  # the scene's values kept by a run of another seed
                run(overrides, "rician", trials, pulses, seed=100 + rep)
            cfg = configure(overrides, "rician", trials, pulses, seed=rep)  # composing the config is not timed
            begin = time.perf_counter()
            out = Simulator.from_config(cfg).run(progress=False)
            best[start] = min(best[start], time.perf_counter() - begin)
    row = {"trials": trials, "pulses": pulses, "ensemble_pulses": trials * pulses,
           "numpy_per_pulse_s": best["numpy"], "mean": out.results["validity"]["mean"]}
    for start in ("cold", "warm"):
        per = best[start] / (trials * pulses)
        row.update({f"{start}_seconds": best[start], f"{start}_per_pulse_s": per,
                    f"{start}_speedup": best["numpy"] / per})
    return row


def ensemble_for_speedup(small: dict, large: dict, target: float = TARGET_SPEEDUP) -> dict:
    """A scene's cost split from its runs at two ensemble sizes (rows of :func:`time_case`), for
    ``cold`` and ``warm``: the whole run ``T(N) = F + m*N`` for ``N`` pulses through the two points
    (``m`` at least 0: the machine's noise can make the larger run look cheaper per pulse than it
    is), and the smallest ensemble at which ``N*t/T(N)`` reaches ``target``, ``t`` the faster of the
    NumPy chain's two per-pulse times (the smaller ratio); None when ``t <= target*m``: no ensemble does.

    >>> small = dict(ensemble_pulses=256, numpy_per_pulse_s=0.2, cold_seconds=0.1, warm_seconds=0.03)
    >>> large = dict(ensemble_pulses=4096, numpy_per_pulse_s=0.25, cold_seconds=0.292, warm_seconds=0.222)
    >>> out = ensemble_for_speedup(small, large)
    >>> round(out["cold_fixed_s"], 4), round(out["cold_per_pulse_s"] * 1e6, 1), out["cold_pulses_for_target"]
    (0.0872, 50.0, 582)
    >>> out["warm_pulses_for_target"]  # 17.2 ms fixed, 50 us per pulse: 1000 x 17.2 ms / (0.2 - 0.05) s
    115
    """
    n1, n2 = small["ensemble_pulses"], large["ensemble_pulses"]
    t = min(small["numpy_per_pulse_s"], large["numpy_per_pulse_s"])
    out = {}
    for start in ("cold", "warm"):
        t1, t2 = small[f"{start}_seconds"], large[f"{start}_seconds"]
        per = max(0.0, (t2 - t1) / (n2 - n1))
        fixed = t1 - per * n1
        margin = t - target * per
        out.update({f"{start}_fixed_s": fixed, f"{start}_per_pulse_s": per,
                    f"{start}_pulses_for_target": math.ceil(target * fixed / margin) if margin > 0 else None})
    return out


#: the speed scenes: the noise-only closed form (the thesis's scene) and the one with signal x noise
SPEED_SCENES = (("default scene (noise-only closed form)", []),
                ("-72 dBm (closed form with signal x noise)", ["scene.input_power_dbm=-72"]))


MODEL = """## The model

The envelope receiver's rectifier is the only nonlinear stage; LPF1, mean removal, the dechirp,
LPF2 and the DFT after it are linear. So each range-window bin of a pulse is its expectation plus
zero-mean noise, and `sim.fidelity=rician` (`torchladar/levels/rician.py`) draws exactly that:

* **The mean, exact.** With `x(t) = s(t) + n(t)` the complex envelope of the BPF2 band that the
  baseband level synthesises (`s` deterministic, direct-detection term included; `n` circular
  complex Gaussian with `E|n|^2 = sigma^2` per sample), the ideal envelope detector's output
  `|x|/pi` has the Rician mean `E|x| = sigma*sqrt(pi)/2 * L_1/2(-u)`, `u = |s|^2/sigma^2`,
  `L_1/2(-u) = exp(-u/2)*[(1 + u)*I0(u/2) + u*I1(u/2)]`. It is computed once per scene in float64 and
  run through the receiver's own stages after the detector. Far below threshold it is
  `sigma*sqrt(pi)/2*(1 + u/2 + ...)`, a square law in `|s|`: the suppression of the weak signal by the
  noise. Far above, it is `|s| + sigma^2/(4|s|)`: the linear demodulator of the `beat` level.
* **The noise, Gaussian.** A window bin sums tens of thousands of rectifier samples whose
  correlation time is a few samples, so it is Gaussian to high accuracy. The false-alarm rates
  below check this at Pfa 1e-4 and 1e-6. Its second-order statistics are those of the dechirped
  rectifier noise: white inside the 10.7 MHz window, with a level `q(t)` that changes over the pulse
  as the reference chirp sweeps the rectified noise's spectrum, `q(t) = S_r(f_i(t))/2 * |H_LPF1(f_i(t))|^2`,
  `f_i = f0 + k*t`.
  * Far below threshold (photodiode CNR <= -27 dB, the thesis's own scene), `S_r` is the spectrum of
    the Rayleigh envelope's autocovariance. That is
    `C[m] = (sigma^2/pi^2)*(pi/4)*[2F1(-1/2, -1/2; 1; |rho[m]|^2) - 1]`, with `rho` the envelope's
    correlation coefficient from the front end's `|H|^2` (Middleton; Davenport & Root), evaluated by
    complete elliptic integrals.
  * Above it the rectifier's signal x noise products add to it (`torchladar/levels/rician_statistics.py`).
    For `x = s + n` with `E[n(t1) conj(n(t2))] = sigma^2 rho(t1 - t2)`, the covariance of `|x|` is the
    complex Mehler (Hermite) expansion, Price's theorem term by term:
    `Cov(|x1|, |x2|) = sum_{(p,q) != 0} (sigma^2 rho)^p (sigma^2 conj(rho))^q/(p! q!) b_pq(s1) conj(b_pq(s2))`,
    `b_pq = d^p/ds^p d^q/dconj(s)^q E|s + n|`, the derivatives of the Rician mean (closed forms in
    `1F1(m - 1/2; m + 1; -|s|^2/sigma^2)`). Without a signal it is the noise-only form above.
    Each term is a modulated stationary process `b_pq(t) Z_pq(t)`; the dechirp keeps its local
    spectrum at the reference's instantaneous frequency, `sum_tau a_pq(t, tau) r_pq(tau) 2 cos(2 pi f_i tau)`,
    `a_pq` the autocorrelation of `b_pq` under a 200 ns Hann window (T/40 for a short pulse),
    `r_pq = rho^p conj(rho)^q/(p! q!)`. Orders `p + q <= 4` term by term, the rest by the sum rule
    `Var|x| = |s|^2 + sigma^2 - (E|x|)^2` (the tail's variance exact at every sample, its correlation
    the noise-only tail's). Its approximations: the local spectrum (`b_pq` and `f_i` change little
    over the window) and the tail's shape, measured in the second table below. It is computed once
    per scene, without a random number.
  * The first table below checks the noise-only form against a pilot of the exact baseband chain
    (from a random stream of its own; `sim.pilot_pulses=P` runs one instead of the closed form), the
    second the form with the signal x noise products. The pilot's squared window noise at the beat
    rate holds the window's 2K real degrees of freedom on `n_beat = 2K + 2` samples, so it is scaled by
    `n_beat/(2K)`, and up to CNR -10 dB it runs the same noise without the signal alongside, as a
    control variate on the noise-only form (the variance of its estimate falls 3 to 100 times).
  * Against the plain pilot, the noise-only form falls short by the signal x noise share, about
    `1.3 % * 10^((CNR + 20.2)/10)`: 0.33 % at the switch.
* **What it shares with the baseband level**: the ideal envelope detector. It leaves out the
  rectifier's harmonics and their aliasing, which the benchmark below finds below Monte Carlo
  error against passband.
* **Integration**: N pulses are drawn as one pulse of noise with 1/N of the variance (exact for
  Gaussian noise); the up/down pair runs one level per direction.
* **In closed form**: the envelope receiver's `budget` evaluates this mean and noise profile without
  a random number (`torchladar/levels/closed_form.py`): output SNR, Pd and range RMSE within Monte
  Carlo error of 2000 rician trials below and across threshold (`tests/test_report.py`). `auto` runs
  rician itself: the same per-scene work, and an ensemble.
* **Per-trial scenes** (a batch sweep): each distinct scene gets its own mean and noise profile
  (`torchladar/levels/per_scene.py`), and each trial is bitwise what a run of its scene alone
  gives it; `auto` takes it from 16 pulses per distinct scene.
* **Refused by name**: the I/Q receiver (`beat` is exact for it), target models, laser phase
  noise, Doppler, non-coherent integration and custom receiver stages. `auto` uses it wherever its domain holds: it is verified against passband
  up to an expected output SNR of 71 dB.""".split("\n")


def measured_on(result: dict) -> str:
    """The date of the run, or of each section where they were run on different days or calls."""
    dates = result.get("dates") or {}
    if len(set(dates.values())) <= 1:
        return result["date"]
    return "; ".join(f"{name}: {dates[name]}" for name in SECTIONS if name in dates)


def produced_on(result: dict) -> str:
    """The machine and the date(s) of the run, or of each section where the sections were measured
    on different machines (``--sections`` reruns some of them)."""
    machines = result.get("machines") or {}
    if len({machine_line(m) for m in machines.values()}) <= 1:
        return f"on {machine_line(result['machine'])} ({measured_on(result)})"
    dates, groups = result.get("dates") or {}, {}
    for name in (n for n in SECTIONS if n in machines):  # the sections measured on one machine on one day
        groups.setdefault((machine_line(machines[name]), dates.get(name, result["date"])), []).append(name)
    return "; ".join(f"{', '.join(names)} on {line} ({date})" for (line, date), names in groups.items())


def markdown(result: dict) -> str:
    lines = ["# The rician level: the envelope receiver, fast and exact", "",
             f"Produced by `python -m benchmarks.rician` {produced_on(result)}.", "", *MODEL, "",
             "## The noise-only closed form against the pilot", "",
             "Default system at three pulse lengths, one pulse (`noise_profile_check`): the plain pilot's mean "
             "noise level over the closed form's (64, 256 and 640 baseband pulses for 40, 10 and 4 us), the two "
             "time profiles' correlation over the pulse, and the controlled pilot (the same noise without the "
             "signal alongside, as a control variate on the closed form; as many pulse pairs): its level and by "
             "how much it divides the variance of the noise level.", "",
             "| pulse | input power | CNR | plain pilot / closed form | its error | correlation | controlled / "
             "closed form | its error | variance / |",
             "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
             *[f"| {r['pulse_length']} | {r['input_power_dbm']} dBm | {r['cnr_db']:.1f} dB | "
               f"{r['plain_over_closed_form']:.4f} | {r['plain_error_db']:.3f} dB | {r['profile_correlation']:.3f} | "
               f"{r['controlled_over_closed_form']:.4f} | {r['controlled_error_db']:.3f} dB | "
               f"{r['variance_reduction']:.1f} |" for r in result["noise_profile"]], "",
             *signal_noise_lines(result.get("signal_noise")),
             "## Accuracy against passband", "",
             "rician draws 2048 trials, passband 160 (1 pulse) or 48 (4 or 10 pulses), other seeds. Targets: "
             "output SNR within max(0.3 dB, 2 sigma) (linear SNR within 2 sigma where one run has no measurable "
             "signal), Pd within 2 sigma, range RMSE within max(10 %, 2 sigma). sigma: the two runs' Monte Carlo "
             "standard errors combined.", "",
             "| scene | pulses | passband SNR [dB] | rician SNR [dB] | error | Pd passband / rician | RMSE ratio | "
             "noise profile | targets met |",
             "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- |"]
    for r in result["accuracy"]:
        ref, fast = r["passband"], r["rician"]
        err = (f"{r['snr_error_db']:+.2f} +- {r['snr_sigma_db']:.2f} dB" if "snr_error_db" in r
               else f"{r['snr_error_linear']:+.3f} +- {r['snr_sigma_linear']:.3f} (linear)")
        ok = "yes" if r["snr_ok"] and r["pd_ok"] and r["rmse_ok"] else \
            "no: " + ", ".join(k for k in ("snr", "pd", "rmse") if not r[f"{k}_ok"])
        lines.append(f"| {r['scene']} | {r['pulses']} | {fmt(ref['snr_db'])} | {fmt(fast['snr_db'])} | {err} | "
                     f"{ref['pd']:.3f} / {fast['pd']:.3f} | {r['rmse_ratio']:.3f} +- {r['rmse_ratio_sigma']:.3f} | "
                     f"{r.get('noise_profile') or 'pilot'} | {ok} |")
    met = sum(r["snr_ok"] and r["pd_ok"] and r["rmse_ok"] for r in result["accuracy"])
    lines += ["", f"All three targets met in {met} of {len(result['accuracy'])} scenes.", "",
              "## Gaussianity: false alarms at the design Pfa", "",
              "Bins more than 8 from the target exceeding `-ln(Pfa)` times their trial's noise level, one pulse.", "",
              "| scene | level | trials | bins | rate at Pfa 1e-4 | rate at Pfa 1e-6 |", "| --- | --- | ---: | ---: | ---: | ---: |"]
    for r in result["gaussianity"]:
        lines.append(f"| {r['scene']} | {r['level']} | {r['trials']} | {r['bins']} | {r['pfa_0.0001']:.2e} | "
                     f"{r['pfa_1e-06']:.2e} |")
    lines += ["", *speed_lines(result["speed"])]
    return "\n".join(lines) + "\n"


def signal_noise_lines(rows: list[dict] | None) -> list[str]:
    """The signal x noise closed form's table (:func:`signal_noise_check`)."""
    if not rows:
        return []
    return ["## The closed form with the signal x noise products against the pilot", "",
            "The default noise profile above photodiode CNR -27 dB (`signal_noise_check`): its mean level over a "
            "long pilot's (200, 800 and 2000 baseband pulses for 40, 10 and 4 us; with the control variate below "
            "CNR -10 dB), the eighth of the pulse where the two differ most, the noise-only form's level over the "
            "pilot's (what the signal x noise products add), and the closed form's time (best of 3, one torch "
            "thread).", "",
            "| pulse | input power | CNR | closed form / pilot | pilot's error | worst eighth | noise-only / pilot | "
            "time |", "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
            *[f"| {r['pulse_length']} | {r['input_power_dbm']} dBm | {r['cnr_db']:.1f} dB | {r['closed_over_pilot']:.4f} | "
              f"{r['pilot_error_db']:.3f} dB | {r['worst_eighth']:.3f} | {r['noise_only_over_pilot']:.4f} | "
              f"{r['seconds'] * 1e3:.1f} ms |" for r in rows], ""]


def speed_lines(rows: list[dict]) -> list[str]:
    """The speed section: what is timed, the fixed cost per scene (the whole run of the smallest and
    of the largest ensemble, measured), the table of ensemble sizes, a scene's first run (cold) and a
    later run of it (warm: its per-scene values kept, torchladar/levels/scene_cache.py), and the
    accuracy scenes' table at 256 pulses with how many reach the 1000x target."""
    sizes = [r for r in rows if r.get("table", "sizes") == "sizes"]
    grid = [r for r in rows if r.get("table") == "grid"]
    large = {r["scene"]: r for r in rows if r.get("table") == "grid_large"}
    by_scene: dict[str, list[dict]] = {}
    for r in sizes:
        by_scene.setdefault(r["scene"], []).append(r)
    fixed = "; ".join(f"{scene}: {rs[0]['cold_seconds'] * 1e3:.1f} ms cold and {rs[0]['warm_seconds'] * 1e3:.1f} ms "
                      f"warm at {rs[0]['trials']} x {rs[0]['pulses']}, {rs[-1]['cold_seconds'] * 1e3:.1f} and "
                      f"{rs[-1]['warm_seconds'] * 1e3:.1f} ms at {rs[-1]['trials']} x {rs[-1]['pulses']}"
                      for scene, rs in by_scene.items())
    header = ["| scene | trials x pulses | mean | cold per pulse | cold speed-up | warm per pulse | warm speed-up | "
              "NumPy per pulse |", "| --- | --- | --- | ---: | ---: | ---: | ---: | ---: |"]
    row = lambda r: (f"| {r['scene']} | {r['trials']} x {r['pulses']} | {r.get('mean', '-')} | "  # noqa: E731
                     f"{r['cold_per_pulse_s'] * 1e6:.1f} us | {r['cold_speedup']:.0f}x | "
                     f"{r['warm_per_pulse_s'] * 1e6:.1f} us | {r['warm_speedup']:.0f}x | "
                     f"{r['numpy_per_pulse_s'] * 1e3:.1f} ms |")
    lines = ["## Speed (one torch thread)", "",
             "The whole run (building the simulator and the level, the noise profile included; composing the config "
             f"not) over trials x pulses, best of {REPEATS} after one untimed run of each scene, against the NumPy/SciPy "
             "float64 chain's time per pulse measured "
             f"in the same process, in turn with each row's runs (its first 2 pulses, the deterministic part included, "
             f"best of {REPEATS}: each round runs the chain, then the cold run, then the warm run, so that the "
             "machine's other load reaches both sides of a ratio). *cold*: the "
             "scene's first run in the process, computing everything. *warm*: a run of a scene that an earlier run "
             "with another `sim.seed` computed (a seed sweep, a data loader drawing ensemble after ensemble): its "
             "per-scene values are kept (`torchladar/levels/scene_cache.py`: the mean, the exact chain's correction, "
             "the closed-form profile; a pilot, `sim.pilot_pulses`, would be drawn again, per seed), bitwise the same "
             "results. *mean*: "
             "where the level's mean comes from: its model, or for a return strong enough that the model's "
             "deterministic error could reach 1 % of the noise floor (256 pulses at -72 dBm) the exact chain (the if "
             "level once without noise, a 400 000-sample pulse: most of that scene's cold time).", "",
             "The cost is fixed per scene; the pulses' draws add little to it. The whole run, measured: "
             f"{fixed}. Cold, it is validating and reading the configuration, building the level, the mean (one "
             "50 000-sample float64 pulse of the complex envelope, its Rician mean through the stages) and the noise "
             "profile (the noise-only closed form, or the one with the signal x noise products), each once per scene; "
             "warm, the configuration and the level.", "", *header, *map(row, sizes)]
    if grid:
        cold = sum(r["cold_speedup"] >= TARGET_SPEEDUP for r in grid)
        warm = sum(r["warm_speedup"] >= TARGET_SPEEDUP for r in grid)
        exact = [r for r in grid if r.get("mean", "").startswith("the exact chain")]
        lines += ["", f"### Every accuracy scene at {ENSEMBLE_PULSES} pulses", "",
                  f"Each scene of the accuracy table at its own pulses and the fewest trials that make "
                  f"{ENSEMBLE_PULSES} pulses or more, timed as above. At least {TARGET_SPEEDUP}x the NumPy chain: cold in "
                  f"{cold} of {len(grid)} scenes, warm in {warm} of {len(grid)}. The {len(exact)} scenes whose mean "
                  "comes from the exact chain pay its noise-free 400 000-sample pulse once per scene, cold (exact by "
                  "definition, it needs the passband rate and float64); a scene above CNR -27 dB pays the closed "
                  "form with the signal x noise products once per scene, cold; a run of many trials draws each from "
                  "its own random stream and reads each out.", "",
                  *header, *map(row, grid)]
    if grid and large:
        lines += large_ensemble_lines(grid, large)
    return lines


def per_pulse_costs(rows: list[tuple[dict, dict]]) -> str:
    """The sentence on the fitted cost per pulse (cold and warm together), for scenes that integrate
    pulses (a trial's pulses drawn as one) and for one-pulse scenes (each pulse a trial of its own)."""
    parts = []
    for label, pick in (("integrated in a trial", lambda big: big["pulses"] > 1),
                        ("each a trial of its own (its own random stream, its own read-out)", lambda big: big["pulses"] == 1)):
        costs = [fit[f"{start}_per_pulse_s"] * 1e6 for big, fit in rows if pick(big) for start in ("cold", "warm")]
        if costs:
            parts.append(f"{min(costs):.1f} to {max(costs):.1f} us for pulses {label}")
    return f"A pulse costs {' and '.join(parts)}." if parts else ""


def large_ensemble_lines(grid: list[dict], large: dict[str, dict]) -> list[str]:
    """Every accuracy scene at :data:`LARGE_ENSEMBLE_PULSES` pulses, and the ensemble at which its
    run reaches :data:`TARGET_SPEEDUP` (:func:`ensemble_for_speedup` of its two sizes)."""
    rows = [(large[r["scene"]], ensemble_for_speedup(r, large[r["scene"]])) for r in grid if r["scene"] in large]
    need = lambda n: "never" if n is None else f"{n} pulses"  # noqa: E731
    reach = {start: sum(big[f"{start}_speedup"] >= TARGET_SPEEDUP for big, _ in rows) for start in ("cold", "warm")}

    def most(start: str) -> str:
        needs = [fit[f"{start}_pulses_for_target"] for _, fit in rows]
        never = sum(n is None for n in needs)
        return f"no ensemble in {never} of them" if never else f"at most {max(needs)} pulses"

    lines = ["", f"### Every accuracy scene at {LARGE_ENSEMBLE_PULSES} pulses: the ensemble that reaches {TARGET_SPEEDUP}x",
             "", f"The same scenes at {LARGE_ENSEMBLE_PULSES} pulses or more (about 16 times the trials), timed as above. At "
             f"least {TARGET_SPEEDUP}x there: cold in {reach['cold']} of {len(rows)} scenes, warm in {reach['warm']} "
             f"of {len(rows)}. The two sizes split each run into a cost per scene and a cost per pulse, "
             "`T(N) = F + m*N` through the two points (`ensemble_for_speedup` in `benchmarks/rician.py`), and so give "
             f"the smallest ensemble at which the run reaches {TARGET_SPEEDUP}x the NumPy chain, "
             f"`N = {TARGET_SPEEDUP}*F/(t - {TARGET_SPEEDUP}*m)`, `t` the faster of the chain's two times per pulse: "
             f"cold {most('cold')}, warm {most('warm')}. {per_pulse_costs(rows)}", "",
             f"| scene | trials x pulses | cold speed-up | cold: per scene, per pulse | cold: {TARGET_SPEEDUP}x from | "
             f"warm speed-up | warm: per scene, per pulse | warm: {TARGET_SPEEDUP}x from |",
             "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for big, fit in rows:
        cells = [f"{big[f'{start}_speedup']:.0f}x | {fit[f'{start}_fixed_s'] * 1e3:.1f} ms, "
                 f"{fit[f'{start}_per_pulse_s'] * 1e6:.1f} us | {need(fit[f'{start}_pulses_for_target'])}"
                 for start in ("cold", "warm")]
        lines.append(f"| {big['scene']} | {big['trials']} x {big['pulses']} | {cells[0]} | {cells[1]} |")
    return lines


#: the benchmark's sections, in the order it runs them
SECTIONS = ("noise_profile", "signal_noise", "accuracy", "gaussianity", "speed")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="a few scenes and fewer trials (a smoke run)")
    ap.add_argument("--out", default="docs/rician.md")
    ap.add_argument("--json", default="benchmarks/results/rician.json")
    ap.add_argument("--sections", default=",".join(SECTIONS), help="the sections to run (the rest from --json)")
    ap.add_argument("--render", action="store_true", help="rewrite --out from --json without running")
    a = ap.parse_args(argv)
    if a.render:
        Path(a.out).write_text(markdown(json.loads(Path(a.json).read_text())))
        print(f"wrote {a.out} from {a.json}")
        return
    wanted = a.sections.split(",")
    unknown = sorted(set(wanted) - set(SECTIONS))
    if unknown:
        ap.error(f"unknown sections {unknown}: choose from {', '.join(SECTIONS)}")
    result = json.loads(Path(a.json).read_text()) if set(wanted) != set(SECTIONS) else {}
    dates = result.get("dates") or {k: result.get("date") for k in SECTIONS}
    machines = result.get("machines") or {k: result.get("machine") for k in SECTIONS if result.get("machine")}
    runs = {"noise_profile": lambda: noise_profile_check(), "signal_noise": lambda: signal_noise_check(a.quick),
            "accuracy": lambda: accuracy(a.quick),
            "gaussianity": lambda: gaussianity(a.quick), "speed": lambda: speed(a.quick)}
    for name in SECTIONS:
        if name in wanted:
            result[name], dates[name], machines[name] = runs[name](), time.strftime("%Y-%m-%d"), machine()
    result.update(machine=machine(), date=time.strftime("%Y-%m-%d"), dates=dates, machines=machines)
    Path(a.json).write_text(json.dumps(result, indent=1, default=str))
    Path(a.out).write_text(markdown(result))
    print(f"wrote {a.out} and {a.json}")


if __name__ == "__main__":
    main()
