"""The range estimators against the Cramer-Rao bound, and what each costs.

    python -m benchmarks.estimators [--trials 2000]
    python -m benchmarks.estimators --windows [--trials 2000]

The I/Q receiver at the beat level (exact for it) on the section-5.3 system at 100 m, targets on
a bin centre, a quarter and half a bin off it, at input powers from the threshold region to high
SNR: each estimator's RMSE over the CRLB of its output SNR (``torchladar.estimation.crlb_range_m``)
and its bias, all estimators on the same spectra; and the time per trial of each read-out of a
(4096, K) spectrum at one torch thread.

``--windows``: the same scene at 20 dB output SNR of the unwindowed data (the rect window on a
bin centre), for every range window (``receiver.window``): each estimator's bias and RMSE, and
the RMSE over the CRLB of the unwindowed data (the bound whatever the window: a window is a
linear map of the data that loses information), a bin centre, a quarter and half a bin off it.
"""

from __future__ import annotations

import argparse
import math
import time

import torch

from torchladar.compose import compose
from torchladar.constants import SPEED_OF_LIGHT_M_S
from torchladar.estimation import ESTIMATORS, crlb_range_m, estimate_range_m
from torchladar.simulator import Simulator
from torchladar.windows import WINDOWS


def efficiency(trials: int) -> list[dict]:
    rows = []
    for offset in (0.0, 0.25, 0.5):
        for power in (-90, -85, -80, -70):
            bin_m = SPEED_OF_LIGHT_M_S / (2 * 260e6)  # one DFT bin of range (the thesis's 260 MHz chirp)
            r = 0.001 + (170 + offset) * bin_m  # whole bins beyond the gate, plus the offset (about 100 m)
            cfg = compose(["system=thesis_simulation", "scene.gate_m=0.001", f"scene.range_m={r!r}", "receiver.detector=iq",
                           "sim.fidelity=beat", f"scene.input_power_dbm={power}", f"sim.trials={trials}", "sim.pulses=1",
                           "sim.plots=false"])
            sim = Simulator.from_config(cfg)
            out = sim.run(progress=False)
            su = sim.setup
            crlb = float(crlb_range_m(out.results["output_snr"], out.results["range_resolution_m"]))
            for name in ESTIMATORS:
                est = estimate_range_m(out.spectrum, su.window_bins.start, 1 / su.system.pulse_length_s,
                                       su.chirp_rate_hz_s, su.scene.gate_m, name, sim.level.dft_length)
                err = est - r
                rmse = float(err.pow(2).mean().sqrt())
                rows.append({"offset_bins": offset, "input_power_dbm": power, "output_snr_db": out.results["output_snr_db"],
                             "estimator": name, "rmse_m": rmse, "bias_m": float(err.mean()), "crlb_m": crlb,
                             "rmse_over_crlb": rmse / crlb})
    return rows


def _scene(offset: float, power_w: float | None, *extra: str):
    """The section-5.3 system, I/Q, one pulse, the target (170 + offset) bins beyond the gate."""
    bin_m = SPEED_OF_LIGHT_M_S / (2 * 260e6)
    r = 0.001 + (170 + offset) * bin_m
    power = [] if power_w is None else [f"scene.input_power_dbm={10 * math.log10(power_w * 1e3)!r}"]
    return compose(["system=thesis_simulation", "scene.gate_m=0.001", f"scene.range_m={r!r}", "receiver.detector=iq",
                    "sim.pulses=1", "sim.plots=false", *power, *extra]), r


def windowed_estimators(trials: int, snr_db: float = 20.0) -> list[dict]:
    """Each window's estimators at ``snr_db`` output SNR of the unwindowed data (see the module)."""
    probe, _ = _scene(0.0, 1e-13, "sim.fidelity=budget")
    snr0 = Simulator.from_config(probe).run(progress=False).results["output_snr"]  # linear in the power (I/Q)
    power = 1e-13 * 10 ** (snr_db / 10) / snr0
    rows = []
    for window in WINDOWS:
        for offset in (0.0, 0.25, 0.5):
            cfg, r = _scene(offset, power, "sim.fidelity=beat", f"sim.trials={trials}", f"receiver.window={window}")
            sim = Simulator.from_config(cfg)
            out = sim.run(progress=False)
            su = sim.setup
            crlb = float(crlb_range_m(10 ** (snr_db / 10), out.results["range_resolution_m"]))
            for name in ESTIMATORS:
                if name == "quinn" and window != "rect":
                    continue  # refused: its correction is the rectangular window's
                est = estimate_range_m(out.spectrum, su.window_bins.start, 1 / su.system.pulse_length_s,
                                       su.chirp_rate_hz_s, su.scene.gate_m, name, sim.level.dft_length, su.range_window)
                err = est - r
                rmse = float(err.pow(2).mean().sqrt())
                rows.append({"window": window, "offset_bins": offset, "output_snr_db": out.results["output_snr_db"],
                             "estimator": name, "rmse_m": rmse, "bias_m": float(err.mean()),
                             "bias_se_m": float(err.std() / math.sqrt(len(err))), "crlb_m": crlb,
                             "rmse_over_crlb": rmse / crlb})
    return rows


def print_windowed(rows: list[dict]) -> None:
    names = list(ESTIMATORS)
    print("| window | offset [bins] | output SNR [dB] | " + " | ".join(names) + " |")
    print("| --- | ---: | ---: | " + " | ".join("---:" for _ in names) + " |")
    keys = sorted({(r["window"], r["offset_bins"]) for r in rows}, key=lambda k: (WINDOWS.index(k[0]), k[1]))
    for window, offset in keys:
        group = {r["estimator"]: r for r in rows if r["window"] == window and r["offset_bins"] == offset}
        snr = next(iter(group.values()))["output_snr_db"]
        cells = [f"{g['rmse_over_crlb']:.2f} ({g['bias_m'] * 1e3:+.1f} +- {g['bias_se_m'] * 1e3:.1f} mm)"
                 if (g := group.get(n)) else "refused" for n in names]
        print(f"| {window} | {offset} | {snr:.2f} | " + " | ".join(cells) + " |")
    crlb = rows[0]["crlb_m"]
    print(f"\ncells: RMSE over the CRLB of the unwindowed data ({crlb * 1e3:.1f} mm at 20 dB), (bias +- its standard error)")


def noise_free_bias() -> list[dict]:
    """Each estimator's error without noise [m] (the thesis's 40 us chirp, 600 km, both receivers):
    the envelope receiver's beat is real, so its negative-frequency image biases the 3-bin ones."""
    rows = []
    for det in ("envelope", "iq"):
        for offset in (0.0, 0.25, 0.5):
            cfg = compose(["sim.thermal_noise=false", "sim.shot_noise=false", "sim.trials=1", "sim.pulses=1",
                           "sim.dtype=float64", "sim.fidelity=passband", f"receiver.detector={det}", "sim.plots=false"])
            k = cfg.system.chirp_bandwidth_hz / cfg.system.pulse_length_s
            r = cfg.scene.gate_m + (200 + offset) / cfg.system.pulse_length_s * SPEED_OF_LIGHT_M_S / (2 * k)
            sim = Simulator.from_config(cfg, range_m=r, input_power_w=1e-9)
            out, su = sim.run(progress=False), sim.setup
            errors = {name: float(estimate_range_m(out.spectrum, su.window_bins.start, 1 / su.system.pulse_length_s,
                                                   su.chirp_rate_hz_s, su.scene.gate_m, name, sim.level.dft_length)[0] - r)
                      for name in ESTIMATORS}
            rows.append({"detector": det, "offset_bins": offset, "error_m": errors})
    return rows


def cost() -> dict[str, float]:
    torch.set_num_threads(1)
    y = torch.randn(4096, 428, dtype=torch.complex64)
    out = {}
    for name in ESTIMATORS:
        estimate_range_m(y, 1, 25e3, 6.5e12, 0.0, name, 80000)
        start = time.perf_counter()
        estimate_range_m(y, 1, 25e3, 6.5e12, 0.0, name, 80000)
        out[name] = (time.perf_counter() - start) / 4096
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trials", type=int, default=2000)
    ap.add_argument("--windows", action="store_true", help="the estimators per range window at 20 dB (see the module)")
    a = ap.parse_args(argv)
    if a.windows:
        print_windowed(windowed_estimators(a.trials))
        return
    rows = efficiency(a.trials)
    print("| offset [bins] | input power [dBm] | output SNR [dB] | " + " | ".join(ESTIMATORS) + " |")
    print("| ---: | ---: | ---: | " + " | ".join("---:" for _ in ESTIMATORS) + " |")
    for i in range(0, len(rows), len(ESTIMATORS)):
        group = rows[i:i + len(ESTIMATORS)]
        g = group[0]
        print(f"| {g['offset_bins']} | {g['input_power_dbm']} | {g['output_snr_db']:.1f} | "
              + " | ".join(f"{r['rmse_over_crlb']:.2f} ({r['bias_m'] * 1e3:+.0f} mm)" for r in group) + " |")
    print("\nnoise-free error [mm] (passband, 40 us chirp):")
    for r in noise_free_bias():
        print(f"| {r['detector']} | {r['offset_bins']} | " + " | ".join(f"{v * 1e3:+.1f}" for v in r["error_m"].values()) + " |")
    c = cost()
    print("\ntime per trial (4096 x 428 spectrum, 1 thread): " + ", ".join(f"{k} {v * 1e6:.1f} us" for k, v in c.items()))


if __name__ == "__main__":
    main()
