"""The numbers of docs/receivers.md, "Range windows", each table printed by this command.

``python -m tools.window_numbers`` (about a minute on one CPU core)

1. per window: its taps, coherent gain CG, noise gain mean(w^2), ENBW, the processing loss
   10*log10(ENBW), the scalloping loss (half a bin off a centre), the peak sidelobe and the
   -3 dB main-lobe width (a long zero-padded FFT of the window on 4096 samples), the noise
   correlation of neighbouring bins, the first bin's noise gain over the interior's, and the CA-CFAR
   factor at Pfa 1e-4 (16 training cells each side, the guard the window's reach);
2. the budget level's output SNR (I/Q, the section-5.3 system, one pulse, 20 dB for rect on a bin
   centre) on a bin centre and half a bin off it, per window;
3. two equal targets 1.5 bins, 1.5 of the window's resolution cells (its -3 dB width over the
   rect window's) and 0.5 bins apart, 20 dB each (a rect bin centre's SNR), in synthetic I/Q
   range-window bins (complex white noise, 2000 trials): how often cell-averaging CFAR (Pfa 1e-4)
   lists both, and both within 0.1 bin of their truth (the default estimator, candan);
4. noise only (I/Q beat, the thesis's 40 us pulse, 2000 trials, Pfa 1e-3): the share of cells above
   -ln(Pfa) times each trial's noise floor, above the simple threshold's factor for the window
   (torchladar.readout.detection_threshold) times it, and above cell averaging's threshold
   (``receiver.cfar``), with the design's 99 % binomial interval.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from torchladar.app import compose
from torchladar.cfar import detection_list, windowed_ca_alpha
from torchladar.constants import SPEED_OF_LIGHT_M_S
from torchladar.simulator import Simulator
from torchladar.windows import WINDOWS, RangeWindow, window_samples


def figures(name: str, n: int = 4096, pad: int = 256) -> dict:
    w = window_samples(name, n).numpy()
    spec = np.abs(np.fft.fft(w, pad * n))
    db = 20 * np.log10(spec / spec[0] + 1e-300)
    half = db[pad // 2]  # half a bin
    i = 1
    while db[i + 1] < db[i]:  # down the main lobe to its first null
        i += 1
    psl = db[i:pad * 40].max()
    j = int(np.argmax(db < -3.0103))  # the -3 dB full width [bins], interpolated between the grid points
    width = 2 * (j - 1 + (db[j - 1] + 3.0103) / (db[j - 1] - db[j])) / pad
    rw = RangeWindow(name)
    reach = 2 * rw.half_width
    alpha = windowed_ca_alpha(200, rw.kernel, 16, max(2, reach), 1e-4)[100] if name != "rect" else 32 * (1e-4 ** (-1 / 32) - 1)
    edge = rw(torch.eye(50, dtype=torch.float64)).square().sum(0)
    return {"taps": 2 * rw.half_width + 1, "cg": rw.coherent_gain, "noise_gain": rw.noise_gain, "enbw": rw.enbw_bins,
            "loss_db": 10 * math.log10(rw.enbw_bins), "scallop_db": -half, "psl_db": psl, "width_bins": width,
            "rho1": rw.noise_correlation(1), "edge": float(edge[0] / edge[25]), "alpha": float(alpha)}


def budget_snr(name: str, offset: float, power_w: float) -> float:
    bin_m = SPEED_OF_LIGHT_M_S / (2 * 260e6)
    r = 0.001 + (170 + offset) * bin_m
    cfg = compose(["system=thesis_simulation", "scene.gate_m=0.001", f"scene.range_m={r!r}", "receiver.detector=iq",
                   "sim.pulses=1", "sim.plots=false", "sim.fidelity=budget", f"receiver.window={name}"])
    return Simulator.from_config(cfg, input_power_w=power_w).run(progress=False).results["output_snr"]


def two_targets(name: str, spacing: float, trials: int = 2000, K: int = 200, n: int = 4096, snr_db: float = 20.0,
                seed: int = 0) -> tuple[float, float]:
    """Two equal complex tones at 80.3 and 80.3 + ``spacing`` bins in unit complex white noise per
    bin (DFT bins normalised by n: a rect bin centre's tone of ``snr_db``): the share of trials where
    each target's nearest CFAR detection is a different one within 0.5 bin (resolved), and within 0.1 bin."""
    g = torch.Generator().manual_seed(seed)
    t = torch.arange(n, dtype=torch.float64)
    truth = torch.tensor([80.3, 80.3 + spacing], dtype=torch.float64)
    x = sum(10 ** (snr_db / 20) * torch.exp(2j * math.pi * f * t / n) for f in truth.tolist())
    tone = (torch.fft.fft(x) / n)[1:K + 1]
    noise = torch.complex(torch.randn(trials, K, generator=g, dtype=torch.float64),
                          torch.randn(trials, K, generator=g, dtype=torch.float64)) / math.sqrt(2)
    window = None if name == "rect" else RangeWindow(name)
    y = tone.unsqueeze(0) + noise
    y = y if window is None else window(y)
    guard = max(2, 2 * window.half_width) if window else 2
    cfg = compose(["receiver.cfar.method=ca", "receiver.cfar.pfa=1e-4", f"receiver.cfar.guard={guard}"]).receiver.cfar
    det = detection_list(y, y.abs().square(), cfg, "candan", 1, lambda at: at, n, window)
    resolved = within = 0
    for trial in range(trials):
        at = det["range_m"][det["row"] == trial]
        if len(at) < 2:
            continue
        dist = (at.unsqueeze(0) - truth.unsqueeze(1)).abs()  # (targets, detections)
        best, which = dist.min(-1)
        if int(which[0]) != int(which[1]) and bool((best < 0.5).all()):
            resolved += 1
            within += bool((best < 0.1).all())
    return resolved / trials, within / trials


def false_alarms(name: str, pfa: float = 1e-3, trials: int = 2000) -> dict:
    from scipy import stats

    from torchladar.estimation import trial_levels
    from torchladar.readout import detection_threshold

    guard = max(2, 2 * RangeWindow(name).half_width) if name != "rect" else 2
    cfg = compose(["receiver.detector=iq", "sim.fidelity=beat", "sim.pulses=1", f"sim.trials={trials}", "sim.plots=false",
                   f"receiver.window={name}", "receiver.cfar.method=ca", f"receiver.cfar.pfa={pfa}",
                   f"receiver.detection_pfa={pfa}",
                   f"receiver.cfar.guard={guard}"])
    sim = Simulator.from_config(cfg, input_power_w=0.0)
    out = sim.run(progress=False)
    power = out.spectrum.abs().square().double()
    floor = trial_levels(None, 0, power)["noise_floor"]
    factor = detection_threshold(sim.setup)
    counts = [int((power > eta * floor.unsqueeze(-1)).sum()) for eta in (-math.log(pfa), factor)]
    r = out.results
    ci = lambda cells: [float(v) / cells for v in stats.binom.interval(0.99, cells, pfa)]  # noqa: E731
    return {"known_floor": counts[0] / power.numel(), "threshold": counts[1] / power.numel(), "factor": factor,
            "threshold_ci": ci(power.numel()),
            "cfar": r["cfar_false_alarm_rate"], "cfar_ci": ci(r["cfar_noise_cells"]), "guard": guard}


def main() -> None:
    print("| window | taps | CG | mean(w^2) | ENBW [bins] | processing loss [dB] | scalloping loss [dB] | "
          "peak sidelobe [dB] | -3 dB width [bins] | neighbour noise correlation | first bin's noise | CA-CFAR alpha |")
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for name in WINDOWS:
        f = figures(name)
        print(f"| {name} | {f['taps']} | {f['cg']:.4f} | {f['noise_gain']:.4f} | {f['enbw']:.3f} | {f['loss_db']:.2f} | "
              f"{f['scallop_db']:.2f} | {f['psl_db']:.1f} | {f['width_bins']:.2f} | {f['rho1']:+.3f} | {f['edge']:.3f} | "
              f"{f['alpha']:.2f} |")
    p0 = 1e-13
    ref = budget_snr("rect", 0.0, p0)
    power = p0 * 100 / ref  # 20 dB for rect on a bin centre
    print("\nbudget output SNR [dB] (I/Q, section-5.3 system, one pulse):")
    print("| window | on a bin centre | half a bin off |")
    print("| --- | ---: | ---: |")
    for name in WINDOWS:
        print(f"| {name} | {10 * math.log10(budget_snr(name, 0.0, power)):.2f} | "
              f"{10 * math.log10(budget_snr(name, 0.5, power)):.2f} |")
    print("\ntwo equal targets, 20 dB each, CA-CFAR (Pfa 1e-4), candan: resolved (both listed) / both within 0.1 bin")
    print("| window | 1.5 bins apart | 1.5 of the window's -3 dB widths apart | 0.5 bins apart |")
    print("| --- | ---: | ---: | ---: |")
    for name in WINDOWS:
        cell = figures(name)["width_bins"] / figures("rect")["width_bins"]  # the window's resolution cell [bins]
        cells = [two_targets(name, d) for d in (1.5, 1.5 * cell, 0.5)]
        print(f"| {name} | " + " | ".join(f"{a:.3f} / {b:.3f}" for a, b in cells[:1]) +
              f" | {1.5 * cell:.2f} bins: {cells[1][0]:.3f} / {cells[1][1]:.3f} | {cells[2][0]:.3f} / {cells[2][1]:.3f} |")
    print_false_alarms()


def print_false_alarms() -> None:
    print("\nnoise only, Pfa 1e-3: the share of cells above the threshold, and the design's 99 % binomial interval")
    print("| window | -ln(Pfa) x trial floor | the detector's factor x trial floor | CA-CFAR (guard) | 99 % interval |")
    print("| --- | ---: | ---: | ---: | --- |")
    for name in ("rect", "hann", "blackman_harris", "taylor"):
        f = false_alarms(name)
        lo, hi = f["threshold_ci"]
        print(f"| {name} | {f['known_floor']:.3e} | {f['threshold']:.3e} ({f['factor']:.3f}) | {f['cfar']:.3e} "
              f"({f['guard']}) | [{lo:.3e}, {hi:.3e}] |")


if __name__ == "__main__":
    main()
