"""Time torchladar's passband chain per pulse against a plain NumPy/SciPy float64 baseline.

    python -m benchmarks.bench_passband [--trials 4 --pulses 4 --repeats 7 --out docs/benchmarks.md]

Both compute the same thesis scene (``torchladar/conf/config.yaml`` defaults, envelope receiver, input
power ``--power-dbm``) on the same ``trials x pulses`` ensemble, in one process, interleaved,
after one warm-up each. Variants:

* ``numpy_f64``      ``benchmarks/numpy_baseline.py``: the literal chain at 10 GS/s, one pulse at a
                     time, scipy.fft (workers=1, a single thread), float64
* ``torch_f32``      torchladar, ``sim.dtype=float32`` (default; decimated dechirp)
* ``torch_f32_10gs`` torchladar, float32, ``sim.decimate_dechirp=false`` (the literal 10 GS/s chain)
* ``torch_f64``      torchladar, ``sim.dtype=float64`` (decimated dechirp)
* ``torch_f32_1thr`` torchladar float32 with ``torch.set_num_threads(1)``: the same thread
                     count as the baseline

Each timing is the wall time of the whole run, including building the simulator (so the
once-per-scene signal, masks and references are counted for torchladar as for the
baseline), divided by ``trials*pulses``. The machine may be shared: before each sample the
script waits (up to 5 s) for other processes to go quiet, marks a sample *contended* when
other processes (or the hypervisor's steal) used more than ``--busy-limit`` cores while it
ran, and summarises the uncontended samples; rounds continue until each variant has
``--repeats`` of them or ``--max-timing-s`` has passed.

Before timing, a correctness check compares the baseline with torchladar: the noise-free range
spectrum (float64 and float32, decimated and literal chains, with the 10 GS/s intermediates
stage by stage) and, with noise, the output SNR and noise floor over ``--check-trials``
trials (different noise streams, so compared against their bootstrap standard errors).

Writes the section "## Passband chain against a NumPy/SciPy float64 baseline" of ``--out``
(replacing only that section if the file exists) and the raw numbers to
``benchmarks/results/passband.json``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import scipy
import torch

from torchladar.app import compose
from torchladar.budget import beat_frequency_hz
from torchladar.estimation import output_snr
from torchladar.simulator import Simulator

from benchmarks.machine import cpu_snapshot, other_load
from benchmarks.numpy_baseline import run_baseline

ROOT = Path(__file__).resolve().parent.parent

HEADING = "## Passband chain against a NumPy/SciPy float64 baseline"
TARGET = 10.0
STAGE_TAPS = ["za", "z", "z_filt", "z3g_filt", "rect_z3gbp", "rect_z3gfilt", "mult"]

VARIANTS = {
    "torch_f32": (["sim.dtype=float32"], None),
    "torch_f32_10gs": (["sim.dtype=float32", "sim.decimate_dechirp=false"], None),
    "torch_f64": (["sim.dtype=float64"], None),
    "torch_f32_1thr": (["sim.dtype=float32"], 1),
}
LABELS = {
    "numpy_f64": "NumPy/SciPy float64 baseline (10 GS/s, scipy.fft workers=1)",
    "torch_f32": "torchladar float32 (default, decimated dechirp)",
    "torch_f32_10gs": "torchladar float32, `sim.decimate_dechirp=false` (literal 10 GS/s)",
    "torch_f64": "torchladar float64 (decimated dechirp)",
    "torch_f32_1thr": "torchladar float32, `torch.set_num_threads(1)`",
}


# ------------------------------------------------------------------------------------ helpers


def machine() -> dict:
    model = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "cpu_model": model,
        "logical_cpus": os.cpu_count(),
        "cpus_available": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
        "torch_num_threads": torch.get_num_threads(),
        "torch": torch.__version__, "numpy": np.__version__, "scipy": scipy.__version__,
        "python": platform.python_version(), "torch_mkl": torch.backends.mkl.is_available(),
        "platform": platform.platform(),
    }


def true_bin(cfg) -> int:
    """Window index (0-based, bins start at 1) of the bin nearest the true beat frequency."""
    s = cfg.system
    k = s.chirp_bandwidth_hz / s.pulse_length_s
    fb = float(beat_frequency_hz(torch.tensor(cfg.scene.range_m, dtype=torch.float64), k, cfg.scene.gate_m))
    return round(fb * s.pulse_length_s) - 1


def rel_err(a, b) -> dict:
    """``a`` against the reference ``b``: max-abs and L2 relative differences."""
    a, b = np.asarray(a), np.asarray(b)
    d = a - b
    return {"max_rel": float(np.abs(d).max() / np.abs(b).max()),
            "l2_rel": float(np.linalg.norm(d) / np.linalg.norm(b))}


def run_torch(cfg, threads: int | None = None):
    old = torch.get_num_threads()
    if threads:
        torch.set_num_threads(threads)
    try:
        t0 = time.perf_counter()
        out = Simulator.from_config(cfg).run(progress=False)
        return out, time.perf_counter() - t0
    finally:
        torch.set_num_threads(old)


def snr_stats(Y: np.ndarray, kt: int, boot: int = 2000, seed: int = 12345) -> dict:
    """Output SNR (torchladar.estimation.output_snr), noise floor, and bootstrap SEs over trials."""
    Yt = torch.as_tensor(Y)
    r = output_snr(Yt, kt)
    rng = np.random.default_rng(seed)
    trials = Y.shape[0]
    snr_b, n_b = [], []
    for _ in range(boot):
        idx = torch.as_tensor(rng.integers(0, trials, trials))
        rb = output_snr(Yt[idx], kt)
        snr_b.append(rb["output_snr"])
        n_b.append(rb["noise_power"])
    snr_b = np.array(snr_b)
    ok = snr_b > 0
    snr_db_b = 10 * np.log10(snr_b[ok])
    return {"output_snr_db": r["output_snr_db"], "output_snr": r["output_snr"],
            "output_snr_db_se": float(snr_db_b.std(ddof=1)) if ok.sum() > 10 else None,
            "noise_power": r["noise_power"], "noise_power_se": float(np.std(n_b, ddof=1)),
            "signal_power": r["signal_power"]}


# --------------------------------------------------------------------------- correctness check


def decimated_dechirp(cfg, rect_z3gfilt: np.ndarray, rate_hz: float) -> np.ndarray:
    """The baseline's chain from its LPF1 output on, but dechirped at ``rate_hz`` (NumPy).

    Exact resampling of the band-limited LPF1 output by truncating its spectrum, mean removal,
    the reference chirp sampled at the new rate, LPF2 and the range bins: what torchladar's
    ``sim.decimate_dechirp=true`` computes, written independently.
    """
    from numpy_baseline import apply_filter, brickwall_mask, chirp

    s = cfg.system
    n, fs = rect_z3gfilt.size, float(cfg.sim.passband_sample_rate_hz)
    m = round(n * rate_hz / fs)
    spec = np.fft.rfft(rect_z3gfilt)[:m // 2 + 1] * (m / n)
    spec[0] = 0.0  # mean removal
    x = np.fft.irfft(spec, n=m)
    t = np.arange(m) / rate_hz
    ref = chirp(t, s.chirp_start_hz, s.chirp_bandwidth_hz / s.pulse_length_s, s.pulse_length_s, s.chirp_phase_rad)
    y = apply_filter(x * ref, brickwall_mask(m, rate_hz, 0.0, s.lpf2_hz))
    K = int(math.floor(s.lpf2_hz * s.pulse_length_s + 1e-9))
    return np.fft.rfft(y)[1:K + 1] / m


def check_noise_free(base: list[str]) -> dict:
    ov = base + ["sim.thermal_noise=false", "sim.shot_noise=false", "sim.trials=1", "sim.pulses=1"]
    cfg = compose(ov)
    taps_b: dict = {}
    Yb, _ = run_baseline(cfg, 1, 1, 0, taps=taps_b)
    kt = true_bin(cfg)
    out = {"overrides": ov, "true_bin": kt + 1, "peak_bin_baseline": int(np.abs(Yb[0]).argmax()) + 1,
           "spectrum": {}, "stages": {}}
    for dtype in ("float64", "float32"):
        for dec in (True, False):
            name = f"{dtype}_{'decimated' if dec else '10gs'}"
            extra = [f"sim.dtype={dtype}", f"sim.decimate_dechirp={str(dec).lower()}"]
            if not dec:
                extra.append("sim.taps=[" + ",".join(STAGE_TAPS) + "]")
            o, _ = run_torch(compose(ov + extra))
            Y = o.spectrum.numpy().astype(np.complex128)
            e = rel_err(Y[0], Yb[0])
            e["peak_bin_rel"] = float(abs(Y[0, kt] - Yb[0, kt]) / abs(Yb[0, kt]))
            e["peak_bin"] = int(np.abs(Y[0]).argmax()) + 1
            out["spectrum"][name] = e
            if not dec:
                out["stages"][dtype] = {t: rel_err(o.taps[t].reshape(-1).numpy().astype(np.float64),
                                                   taps_b[t]) for t in STAGE_TAPS}
            elif dtype == "float64":
                rate = Simulator.from_config(compose(ov + extra)).receiver.dechirp_rate_hz
                Yd = decimated_dechirp(cfg, taps_b["rect_z3gfilt"], rate)
                out["decimated_reference"] = {
                    "rate_hz": rate,
                    "numpy_decimated_vs_numpy_10gs": rel_err(Yd, Yb[0]),
                    "torch_f64_decimated_vs_numpy_decimated": rel_err(Y[0], Yd)}
    return out


def check_noisy(base: list[str], powers: list[float], trials: int, seed: int) -> list[dict]:
    rows = []
    for p in powers:
        ov = base + [f"scene.input_power_dbm={p}", f"sim.trials={trials}", "sim.pulses=1", f"sim.seed={seed}"]
        cfg = compose(ov)
        kt = true_bin(cfg)
        Yb, sec = run_baseline(cfg, trials, 1, seed)
        row = {"input_power_dbm": p, "trials": trials, "pulses": 1, "true_bin": kt + 1,
               "numpy_f64": snr_stats(Yb, kt)}
        for dtype in ("float32", "float64"):
            o, _ = run_torch(compose(ov + [f"sim.dtype={dtype}"]))
            row[f"torch_{dtype}"] = snr_stats(o.spectrum.numpy().astype(np.complex128), kt)
        b = row["numpy_f64"]
        for dtype in ("float32", "float64"):
            t = row[f"torch_{dtype}"]
            z = {}
            if b["output_snr_db_se"] and t["output_snr_db_se"]:
                z["snr_db_diff"] = t["output_snr_db"] - b["output_snr_db"]
                z["snr_z"] = z["snr_db_diff"] / math.hypot(b["output_snr_db_se"], t["output_snr_db_se"])
            z["noise_ratio"] = t["noise_power"] / b["noise_power"]
            z["noise_z"] = (t["noise_power"] - b["noise_power"]) / math.hypot(b["noise_power_se"], t["noise_power_se"])
            row[f"torch_{dtype}_vs_numpy"] = z
        rows.append(row)
        print(f"  noisy check {p} dBm: numpy {b['output_snr_db']:.2f} dB, torch f32 "
              f"{row['torch_float32']['output_snr_db']:.2f} dB, f64 {row['torch_float64']['output_snr_db']:.2f} dB",
              flush=True)
    return rows


# --------------------------------------------------------------------------------- timing


def wait_quiet(busy_limit: float, max_wait_s: float, window_s: float = 0.3) -> float:
    """Wait (up to ``max_wait_s``) until other processes use at most ``busy_limit`` cores over a window."""
    t0 = time.perf_counter()
    while True:
        c0 = cpu_snapshot()
        time.sleep(window_s)
        load = other_load(c0, cpu_snapshot())
        if load <= busy_limit or time.perf_counter() - t0 > max_wait_s:
            return time.perf_counter() - t0


def time_all(base: list[str], trials: int, pulses: int, repeats: int, seed: int,
             max_seconds: float, busy_limit: float) -> dict:
    """Interleaved rounds until every variant has ``repeats`` uncontended samples (or the time cap).

    Before each sample it waits (up to 5 s) for the other processes to go quiet; a sample is
    *contended* when they used more than ``busy_limit`` cores on average while it ran anyway; the summary uses the uncontended samples when each
    variant has at least 3, else all of them (and says so).
    """
    ens = [f"sim.trials={trials}", f"sim.pulses={pulses}", f"sim.seed={seed}"]
    cfg_b = compose(base + ens)
    cfgs = {k: compose(base + ens + ov) for k, (ov, _) in VARIANTS.items()}
    names = ["numpy_f64"] + list(VARIANTS)

    def once(name):
        if name == "numpy_f64":
            t0 = time.perf_counter()
            Y, _ = run_baseline(cfg_b, trials, pulses, seed)
            return time.perf_counter() - t0, Y
        out, sec = run_torch(cfgs[name], VARIANTS[name][1])
        return sec, out.spectrum.numpy()

    for name in names:  # warm-up
        once(name)
    samples = {n: [] for n in names}  # (seconds per pulse, other cores' load)
    snrs = {}
    kt = true_bin(cfg_b)
    start, rnd, waited = time.perf_counter(), 0, 0.0
    while True:
        rnd += 1
        for name in names:
            waited += wait_quiet(busy_limit, max_wait_s=5.0)
            c0 = cpu_snapshot()
            sec, Y = once(name)
            load = other_load(c0, cpu_snapshot())
            samples[name].append((sec / (trials * pulses), load))
            if name not in snrs:
                snrs[name] = output_snr(torch.as_tensor(Y), kt)["output_snr_db"]
        clean = {n: sum(ld <= busy_limit for _, ld in samples[n]) for n in names}
        print(f"  round {rnd}: " + ", ".join(
            f"{n} {samples[n][-1][0] * 1e3:.1f} ms{'*' if samples[n][-1][1] > busy_limit else ''}" for n in names),
            flush=True)
        done = rnd >= repeats and min(clean.values()) >= repeats
        if done or time.perf_counter() - start > max_seconds:
            break
    def pick(n):  # a variant's uncontended samples if it has at least 3, else all of its samples
        ts = [t for t, ld in samples[n] if ld <= busy_limit]
        return ts if len(ts) >= 3 else [t for t, _ in samples[n]]

    base_med, base_min = statistics.median(pick("numpy_f64")), min(pick("numpy_f64"))
    summary = {}
    for n in names:
        ts = pick(n)
        med, mn = statistics.median(ts), min(ts)
        all_t = [t for t, _ in samples[n]]
        summary[n] = {"median_s_per_pulse": med, "min_s_per_pulse": mn, "samples_used": len(ts),
                      "uncontended_only": clean[n] >= 3, "samples_uncontended": clean[n],
                      "ratio_median": base_med / med, "ratio_min": base_min / mn,
                      "median_s_per_pulse_all_samples": statistics.median(all_t),
                      "output_snr_db_first_sample": snrs[n]}
    return {"trials": trials, "pulses": pulses, "rounds": rnd, "repeats_wanted": repeats, "seed": seed,
            "waited_for_quiet_s": waited, "timing_phase_s": time.perf_counter() - start,
            "busy_limit_cores": busy_limit,
            "samples": {n: [{"s_per_pulse": t, "other_load_cores": ld} for t, ld in samples[n]] for n in names},
            "summary": summary}


# --------------------------------------------------------------------------------- report


def fmt_db(x):
    return "-" if x is None else f"{x:.2f}"


def markdown(res: dict, command: str) -> str:
    m, tm, nf, nz = res["machine"], res["timing"], res["noise_free"], res["noisy"]
    s = tm["summary"]
    f32 = s["torch_f32"]
    reached = f32["ratio_median"] >= TARGET
    same_peak = all(e["peak_bin"] == nf["peak_bin_baseline"] for e in nf["spectrum"].values())
    lines = [HEADING, "",
             f"Produced by `{command}` "
             f"({tm['trials']} trials x {tm['pulses']} pulses per run, {tm['rounds']} interleaved rounds of all "
             f"variants after one warm-up each; scene: `torchladar/conf/config.yaml` defaults, envelope receiver, "
             f"`{' '.join(res['scene_overrides'])}`; load average at start {' '.join(res['loadavg_start'])}).",
             "",
             f"Machine: {m['cpu_model']}, {m['logical_cpus']} logical CPUs ({m['cpus_available']} available), "
             f"torch {m['torch']} ({m['torch_num_threads']} threads, MKL {'yes' if m['torch_mkl'] else 'no'}), "
             f"NumPy {m['numpy']}, SciPy {m['scipy']}, Python {m['python']}.",
             "",
             "The baseline (`benchmarks/numpy_baseline.py`) is the chain written the straightforward way: "
             "float64, everything at 10 GS/s (400 000 samples per 40 us pulse), one pulse at a time, "
             "noise drawn in the time domain (`numpy.random.default_rng`), each filter its own "
             "rfft -> brick-wall mask -> irfft with `scipy.fft` (workers=1, i.e. one thread, SciPy's "
             "default); the noise-free photocurrent, the 3 GHz LO, the reference chirp and the masks "
             "are computed once per run. Each time is the whole run (building the simulator included) "
             "divided by trials x pulses. This machine is shared: a sample during which other processes "
             f"used more than {tm['busy_limit_cores']:g} cores (from /proc/stat, steal included) counts as "
             "contended; each sample first waits up to 5 s for a quiet machine, and the table summarises "
             "each variant's uncontended samples (all of its samples, marked +, where it has fewer than 3); "
             "n = samples used. Every sample, with its contention, is in the JSON.",
             "",
             "| variant | n | median per pulse | min per pulse | baseline / variant (median) | (min) |",
             "| --- | ---: | ---: | ---: | ---: | ---: |"]
    for n, v in s.items():
        lines.append(f"| {LABELS[n]} | {v['samples_used']}{'' if v['uncontended_only'] else '+'} | {v['median_s_per_pulse'] * 1e3:.2f} ms | {v['min_s_per_pulse'] * 1e3:.2f} ms "
                     f"| {v['ratio_median']:.1f}x | {v['ratio_min']:.1f}x |")
    lines += ["",
              f"**Target: at least {TARGET:.0f}x faster per pulse. Reached: "
              f"{'yes' if reached else ('on the minima only' if f32['ratio_min'] >= TARGET else 'no')}** - torchladar float32 (default) is {f32['ratio_median']:.1f}x "
              f"faster than the baseline per pulse (median; {f32['ratio_min']:.1f}x on the minima). "
              f"With one thread, the baseline's thread count, it is {s['torch_f32_1thr']['ratio_median']:.1f}x; "
              f"the literal 10 GS/s float32 chain is {s['torch_f32_10gs']['ratio_median']:.1f}x and float64 "
              f"{s['torch_f64']['ratio_median']:.1f}x. These machines are noisy: quote the ratios, "
              "and absolute times only with the machine above.",
              "",
              "### Correctness check (same scene)",
              "",
              f"Noise-free (`{' '.join(nf['overrides'][-4:-2])}`, input {res['check_power_dbm']:g} dBm, one "
              "pulse): torchladar's range spectrum against the baseline's, relative to the baseline's peak "
              f"(max abs) and in L2 norm. The baseline's peak is in bin {nf['peak_bin_baseline']} (true bin "
              f"{nf['true_bin']}); " + ("every torchladar variant peaks in the same bin." if same_peak else
                                        "SOME TORCHLADAR VARIANT PEAKS ELSEWHERE (see the JSON)."),
              ""]
    lines += ["| torchladar | max abs rel | L2 rel | at the true bin |", "| --- | ---: | ---: | ---: |"]
    for n, e in nf["spectrum"].items():
        lines.append(f"| {n.replace('_', ', ')} | {e['max_rel']:.2e} | {e['l2_rel']:.2e} | {e['peak_bin_rel']:.2e} |")
    dr = nf["decimated_reference"]
    lines.append(f"| NumPy, decimated to {dr['rate_hz'] / 1e9:g} GS/s before the dechirp (vs the 10 GS/s baseline) "
                 f"| {dr['numpy_decimated_vs_numpy_10gs']['max_rel']:.2e} | {dr['numpy_decimated_vs_numpy_10gs']['l2_rel']:.2e} | - |")
    lines.append(f"| float64, decimated, vs that NumPy decimated chain "
                 f"| {dr['torch_f64_decimated_vs_numpy_decimated']['max_rel']:.2e} "
                 f"| {dr['torch_f64_decimated_vs_numpy_decimated']['l2_rel']:.2e} | - |")
    lines += ["", "Stage by stage at 10 GS/s (`sim.decimate_dechirp=false`, taps; max abs difference over the "
              "baseline's max abs):", "",
              "| stage | float64 | float32 |", "| --- | ---: | ---: |"]
    for t in STAGE_TAPS:
        lines.append(f"| `{t}` | {nf['stages']['float64'][t]['max_rel']:.2e} | {nf['stages']['float32'][t]['max_rel']:.2e} |")
    st = nf["stages"]["float64"]
    lines += ["", f"In float64 the photocurrent `za` agrees to {st['za']['max_rel']:.0e} of its peak (the LO's DC "
              "and 2.8 GHz terms); both implementations round the stand-in carrier's phase (about 80 000 "
              "cycles per pulse, ~1e-10 rad in float64) differently, and that rounding of the large "
              "LO-squared term spreads as a white floor into the IF band, which is why `z_filt` "
              f"({st['z_filt']['max_rel']:.0e} of the IF amplitude at this power) and the later stages agree "
              "less closely than `za` does, and the range spectrum (10.7 MHz wide) more closely again. "
              "float32 stages carry float32 rounding (~1e-7 to 1e-6)."]
    lines += ["", "With noise (independent noise streams: the baseline draws time-domain samples with NumPy, "
              "torchladar draws the in-band DFT bins with torch; compared statistically, standard errors by a "
              "bootstrap over trials; SNR is `torchladar.estimation.output_snr` on each spectrum at the true bin; "
              "torchladar's float32 and float64 runs draw the same normals for a seed, so their two columns are "
              "one noise realisation in two precisions, each independent of the baseline's):",
              "",
              "| input | trials x pulses | baseline SNR | torch f32 SNR | torch f64 SNR | f32 - base (z) | f64 - base (z) "
              "| noise floor f32/base (z) | f64/base (z) |",
              "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for r in nz:
        b, a, c = r["numpy_f64"], r["torch_float32"], r["torch_float64"]
        za, zc = r["torch_float32_vs_numpy"], r["torch_float64_vs_numpy"]

        def d(z):
            return f"{z['snr_db_diff']:+.2f} dB ({z['snr_z']:+.1f})" if "snr_z" in z else "-"

        def se(x):
            return f"{fmt_db(x['output_snr_db'])} +- {x['output_snr_db_se']:.2f} dB" if x["output_snr_db_se"] else fmt_db(x["output_snr_db"])

        lines.append(f"| {r['input_power_dbm']:g} dBm | {r['trials']} x {r['pulses']} | {se(b)} | {se(a)} | {se(c)} "
                     f"| {d(za)} | {d(zc)} | {za['noise_ratio']:.3f} ({za['noise_z']:+.1f}) "
                     f"| {zc['noise_ratio']:.3f} ({zc['noise_z']:+.1f}) |")
    lines += ["", res["verdict"], "", f"Raw numbers: `benchmarks/results/passband.json`.", ""]
    return "\n".join(lines)


def write_section(path: Path, section: str) -> None:
    if path.exists():
        text = path.read_text()
        i = text.find(HEADING)
        if i >= 0:
            j = text.find("\n## ", i + len(HEADING))
            rest = text[j + 1:] if j >= 0 else ""
            text = text[:i] + section.rstrip("\n") + "\n" + ("\n" + rest if rest else "")
        else:
            text = text.rstrip("\n") + "\n\n" + section
    else:
        text = "# Benchmarks\n\nEvery figure here is produced by the command quoted with it.\n\n" + section
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)


def verdict(nf: dict, nz: list[dict]) -> str:
    sp = nf["spectrum"]
    worst_snr_z = max((abs(r[f"torch_{d}_vs_numpy"].get("snr_z", 0.0)) for r in nz for d in ("float32", "float64")),
                      default=0.0)
    worst_n_z = max(abs(r[f"torch_{d}_vs_numpy"]["noise_z"]) for r in nz for d in ("float32", "float64"))
    ok64 = sp["float64_10gs"]["max_rel"] < 1e-4 and sp["float64_decimated"]["max_rel"] < 1e-4
    parts = [f"Verdict: noise-free spectra agree to {sp['float64_10gs']['max_rel']:.1e} (float64, literal 10 GS/s), "
             f"{sp['float64_decimated']['max_rel']:.1e} (float64, decimated), "
             f"{sp['float32_decimated']['max_rel']:.1e} (float32, decimated) of the peak"
             + (" - within the 1e-4 aim" if ok64 else " - OUTSIDE the 1e-4 aim") + "; "
             f"with noise the largest |z| is {worst_snr_z:.1f} for the SNR and {worst_n_z:.1f} for the noise floor."]
    dr = nf["decimated_reference"]
    parts.append(f"The decimated chain's residual ({sp['float64_decimated']['max_rel']:.1e} of the peak, "
                 f"{sp['float64_decimated']['l2_rel']:.1e} in L2, against {sp['float64_10gs']['max_rel']:.1e} for "
                 "the literal chain) is the decimation itself, not a torchladar error: the same decimated "
                 f"dechirp written in NumPy (LPF1 output resampled to {dr['rate_hz'] / 1e9:g} GS/s by spectrum "
                 "truncation, reference chirp sampled at that rate) differs from the 10 GS/s baseline by "
                 f"{dr['numpy_decimated_vs_numpy_10gs']['max_rel']:.1e} and from torchladar float64 decimated by "
                 f"{dr['torch_f64_decimated_vs_numpy_decimated']['max_rel']:.1e}. The gated product "
                 "`(LPF1 output) x m(t)` steps at the window's edges, so it is not band-limited and its tail "
                 "above the new Nyquist frequency aliases into the range window as a flat floor; that floor "
                 "is of the order of float32 rounding and far below any thermal/shot noise floor.")
    return " ".join(parts)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.bench_passband", description=__doc__.split("\n\n")[0])
    ap.add_argument("--trials", type=int, default=4)
    ap.add_argument("--pulses", type=int, default=4)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--power-dbm", type=float, default=-90.0, help="input power of the timed scene")
    ap.add_argument("--check-power-dbm", type=float, nargs="+", default=[-70.0, -80.0],
                    help="input powers of the noisy correctness check (the first is also the noise-free one)")
    ap.add_argument("--check-trials", type=int, default=32)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--max-timing-s", type=float, default=100.0,
                    help="stop collecting timing rounds after this long even if samples were contended")
    ap.add_argument("--busy-limit", type=float, default=0.2,
                    help="a sample is contended when other processes used more cores than this")
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "benchmarks.md")
    ap.add_argument("--json", type=Path, default=ROOT / "benchmarks" / "results" / "passband.json")
    args = ap.parse_args(argv)
    command = "python -m benchmarks.bench_passband" + "".join(
        f" {a}" for a in (argv if argv is not None else sys.argv[1:]))

    t_start = time.perf_counter()
    common = ["sim.device=cpu", "receiver.detector=envelope", "sim.fidelity=passband", "sim.plots=false"]
    res = {"command": command, "machine": machine(), "target_ratio": TARGET,
           "loadavg_start": Path("/proc/loadavg").read_text().split()[:3]}
    print(json.dumps(res["machine"]), flush=True)

    print("correctness: noise-free", flush=True)
    nf_base = common + [f"scene.input_power_dbm={args.check_power_dbm[0]}"]
    res["check_power_dbm"] = args.check_power_dbm[0]
    res["noise_free"] = check_noise_free(nf_base)
    res["phase_s"] = {"noise_free_check": time.perf_counter() - t_start}
    for k, v in res["noise_free"]["spectrum"].items():
        print(f"  {k}: max_rel {v['max_rel']:.2e} l2_rel {v['l2_rel']:.2e}", flush=True)
    print("correctness: with noise", flush=True)
    res["noisy"] = check_noisy(common, args.check_power_dbm, args.check_trials, args.seed)
    res["phase_s"]["noisy_check"] = time.perf_counter() - t_start - res["phase_s"]["noise_free_check"]
    res["verdict"] = verdict(res["noise_free"], res["noisy"])
    print(res["verdict"], flush=True)

    print("timing", flush=True)
    res["scene_overrides"] = [f"scene.input_power_dbm={args.power_dbm:g}"]
    res["timing"] = time_all(common + res["scene_overrides"], args.trials, args.pulses, args.repeats, args.seed,
                             args.max_timing_s, args.busy_limit)
    for n, v in res["timing"]["summary"].items():
        print(f"  {n:<15} median {v['median_s_per_pulse'] * 1e3:8.2f} ms/pulse  min {v['min_s_per_pulse'] * 1e3:8.2f}"
              f"  ratio {v['ratio_median']:.1f}x (min {v['ratio_min']:.1f}x)", flush=True)
    res["script_runtime_s"] = time.perf_counter() - t_start
    res["loadavg_end"] = Path("/proc/loadavg").read_text().split()[:3]

    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(res, indent=2, allow_nan=False))
    write_section(args.out, markdown(res, command))
    print(f"wrote {args.out} and {args.json} ({res['script_runtime_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
