"""The numbers of docs/imaging.md's sections 1 and 2: two point targets at every level against
passband, superposition, rician against the baseband chain, and the resolution of two equal targets by the oversampled CA-CFAR;
and those of two targets under laser phase noise (docs/physics.md, section 2; the scenes of
tests/test_phase_noise_targets.py, which imports them from here).

    python -m tools.targets_numbers                  # ~2 min on one CPU core
    python -m tools.targets_numbers --phase-noise    # the phase-noise numbers only, ~30 s
"""

from __future__ import annotations

import argparse
import math
import tempfile
from pathlib import Path

import pyarrow.parquet as pq
import torch

from torchladar.app import compose
from torchladar.budget import range_from_beat_m
from torchladar.config import targets_override
from torchladar.constants import SPEED_OF_LIGHT_M_S
from torchladar.data import power_for_output_snr
from torchladar.scene import Scene
from torchladar.simulator import Simulator
from torchladar.waveform import chirp_rate_hz_s

#: the tests' short-pulse system (tests/conftest.py): a 4 us chirp of 260 MHz, 42 bins of 250 kHz
SHORT = ["system.pulse_length_s=4e-6", "system.pri_s=10e-6", "scene.gate_m=599990", "sim.plots=false"]


def on_bin_range_m(cfg, beat_bins: float) -> float:
    """The range whose beat is ``beat_bins`` bins of 1/T beyond the gate (eq. 3-22)."""
    s = cfg.system
    return float(range_from_beat_m(beat_bins / s.pulse_length_s, chirp_rate_hz_s(s), cfg.scene.gate_m))

QUIET = ["sim.thermal_noise=false", "sim.shot_noise=false", "sim.trials=1", "sim.pulses=1", "sim.dtype=float64"]
TARGETS = ((12.3, -80.0, 0.0), (19.7, -86.0, 1.0))  # window bins, power [dBm], phase [rad]
CELL_M = SPEED_OF_LIGHT_M_S / (2 * 260e6)
RESOLVED_FRACTION = 0.25  # two targets are resolved when each has a detection within this fraction of their separation
GUARD_CELLS = 4  # CA-CFAR's guard cells: the neighbour's main lobe stays out of the training cells
#: the Hann window's resolution cell in bins: its -3 dB main-lobe width over rect's (1.44/0.886,
#: python -m tools.window_numbers)
HANN_CELL_BINS = 1.44 / 0.886


def cfg(*overrides):
    return compose(SHORT + list(overrides))


def with_targets(*overrides, targets=TARGETS):
    """:func:`cfg` of ``overrides`` with the point targets ``targets`` ((window bin, power [dBm], phase
    [rad]) each, placed on that configuration's bins) as ``scene.targets``."""
    base = cfg(*overrides)
    return cfg(*overrides, targets_override(*(dict(range_m=on_bin_range_m(base, b), input_power_dbm=p, phase_rad=ph)
                                              for b, p, ph in targets)))


def spectrum(*overrides, targets=TARGETS):
    return Simulator.from_config(with_targets(*overrides, targets=targets)).run(progress=False).spectrum


def rel(a, b) -> float:
    return float((a - b).abs().max() / b.abs().max())


def levels() -> None:
    print("two targets, noise-free: max |Y - Y_passband| / max |Y_passband|")
    for det, names in (("iq", ("if", "baseband", "beat")), ("envelope", ("if", "baseband", "rician"))):
        pb = spectrum(*QUIET, f"receiver.detector={det}")
        for level in names:
            print(f"  {det:8s} {level:9s} {rel(spectrum(*QUIET, f'receiver.detector={det}', f'sim.fidelity={level}'), pb):.2g}")
    print("superposition: max |Y_1 + Y_2 - Y_both| / max |Y_both|")
    for det, level in (("iq", "beat"), ("iq", "if"), ("envelope", "if")):
        base = (*QUIET, f"receiver.detector={det}", f"sim.fidelity={level}")
        both = spectrum(*base)
        each = sum(spectrum(*base, targets=(t,)) for t in TARGETS)
        print(f"  {det:8s} {level:9s} {rel(each, both):.2g}")


def rician_statistics(trials: tuple[int, int] = (400, 4000)) -> None:
    """Two targets through the envelope detector, rician against the baseband chain: the mean
    without noise (also of two targets 0.6 bins apart, in one cell), and with noise the far-bin
    noise level and each target bin's mean power (ratio, and the difference in standard errors)."""
    print("rician against baseband, two targets, envelope receiver")
    close = ((15.0, -80.0, 0.0), (15.6, -80.0, 1.0))
    for name, targets in (("7.4 bins apart", TARGETS), ("0.6 bins apart", close)):
        bb = spectrum(*QUIET, "sim.fidelity=baseband", targets=targets)
        print(f"  noise-free, {name}: max |Y - Y_baseband| / max |Y_baseband| "
              f"{rel(spectrum(*QUIET, 'sim.fidelity=rician', targets=targets), bb):.2g}")
    for powers in ((-95.0, -98.0), (-70.0, -72.0)):
        targets = tuple((b, p, ph) for (b, _, ph), p in zip(TARGETS, powers))
        runs = {}
        for level, n in zip(("baseband", "rician"), trials):
            run = ("sim.pulses=1", f"sim.trials={n}", f"sim.fidelity={level}")
            sim = Simulator.from_config(with_targets(*run, targets=targets))
            runs[level] = (sim, sim.run(progress=False))
        level = runs["rician"][0].level
        ref, fast = runs["baseband"][1], runs["rician"][1]
        line = (f"  {powers[0]:g} and {powers[1]:g} dBm (CNR together {level.cnr_db:.1f} dB, noise profile "
                f"{'closed form' if level.noise_only else 'pilot'}): noise level ratio "
                f"{fast.results['noise_power'] / ref.results['noise_power']:.4f}")
        for beat_bin in (12, 20):
            k = level.setup.window_bins.index(beat_bin)
            a, b = (out.spectrum[:, k].abs().double() ** 2 for out in (ref, fast))
            se = math.hypot(float(a.std()) / math.sqrt(len(a)), float(b.std()) / math.sqrt(len(b)))
            line += f"; bin {beat_bin}: power ratio {float(b.mean() / a.mean()):.3f} ({float(b.mean() - a.mean()) / se:+.1f} se)"
        print(line)


def resolution(separation_cells: float, trials: int = 2000, window: str = "rect") -> None:
    """Two equal targets ``separation_cells`` of the window's resolution cells apart (rect: one bin,
    c/(2B); Hann: :data:`HANN_CELL_BINS`); errors in those cells."""
    cell = HANN_CELL_BINS if window == "hann" else 1.0
    c = cfg("receiver.detector=iq", "sim.fidelity=beat", "sim.pulses=1", f"sim.trials={trials}",
            "receiver.cfar.method=ca", "receiver.cfar.oversample=2", f"receiver.cfar.guard={GUARD_CELLS}",
            f"receiver.window={window}", f"receiver.estimator={'candan' if window == 'rect' else 'zoom'}")
    first = on_bin_range_m(c, 17.64)
    truth = torch.tensor([first, first + separation_cells * cell * CELL_M], dtype=torch.float64)
    phases = torch.rand(trials, 2, generator=torch.Generator().manual_seed(1), dtype=torch.float64) * 2 * math.pi
    scene = Scene(truth.expand(trials, 2), c.scene.gate_m, float(power_for_output_snr(c, 100.0)), phases)  # 20 dB
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "detections.parquet"
        r = Simulator(c, scene).run(progress=False, detections_file=path).results
        found = pq.read_table(path).to_pandas()
    lo, hi = r["cfar_all_targets_probability_ci95"]
    line = (f"  {window:5s} {separation_cells:.1f} cells ({separation_cells * cell:.2f} bins): both detected {100 * r['cfar_all_targets_probability']:.2f} % "
            f"[{100 * lo:.2f}, {100 * hi:.2f}], per target {[round(100 * p, 2) for p in r['cfar_detection_probability_per_target']]} %")
    close = []
    for i in (0, 1):
        mine = found[found.target == i]
        if len(mine):
            e = ((mine.range_m - float(truth[i])) / (cell * CELL_M)).groupby(mine.trial).agg(lambda v: v.loc[v.abs().idxmin()])
            line += f"; target {i}: bias {e.mean():+.4f}, RMS {math.sqrt((e**2).mean()):.4f} cells"
            close.append(set(e.index[e.abs() <= RESOLVED_FRACTION * separation_cells]))
    both = len(close[0] & close[1]) if len(close) == 2 else 0
    print(line + f"; resolved (both within {RESOLVED_FRACTION * separation_cells:.3g} cell) {100 * both / trials:.2f} %")


#: two targets under laser phase noise: window bins, power [dBm], phase [rad] (20 bins, 11.5 m, apart)
PHASE_TARGETS = ((12.0, -80.0, 0.0), (32.0, -83.0, 2.0))
PHASE_COHERENCE_HZ = 2e6  # the joint draw's coherence: exp(-pi*dnu*|dtau|) = 0.62 at the 77 ns between them
PHASE_LINE_HZ = 1e5  # the line powers: each line about 0.8 of a bin wide
PHASE_LINE_PULSES = 2
PHASE_LINE_HALF_WIDTH = 3  # a target's line power: |Y|**2 summed within this many bins of its beat
I_Q = ["receiver.detector=iq"]


def coherence(trials: int = 2000) -> tuple[float, float, float]:
    """The two targets' ``E[exp(j*(dphi_2 - dphi_1))]`` over ``trials`` of a run's own draws
    (``ImpairmentModel.phase_grids`` of its scene, every grid point of the pulse): ``(measured, its
    standard error, exp(-pi*dnu*|tau_2 - tau_1|))``."""
    base = [*I_Q, "sim.fidelity=beat", f"sim.trials={trials}", "sim.pulses=1",
            f"impairments.laser_linewidth_hz={PHASE_COHERENCE_HZ!r}"]
    sim = Simulator.from_config(with_targets(*base, targets=PHASE_TARGETS))
    ranges = sim.setup.scene.ranges_m
    d = sim.setup.impairments.phase_grids(range(trials), 1, ranges, total_pulses=1)
    per_trial = torch.cos(d[:, 1] - d[:, 0]).mean((-1, -2))  # the real part (the imaginary part's mean is 0)
    dtau = 2 * float(ranges[0, 1] - ranges[0, 0]) / SPEED_OF_LIGHT_M_S
    return float(per_trial.mean()), float(per_trial.std()) / math.sqrt(trials), math.exp(-math.pi * PHASE_COHERENCE_HZ * dtau)


def line_powers(*overrides, targets=PHASE_TARGETS) -> torch.Tensor:
    """Per trial and target of :data:`PHASE_TARGETS`, its line power: the window's ``|Y|**2`` within
    :data:`PHASE_LINE_HALF_WIDTH` bins of its beat, ``(trials, 2)`` (a run of ``targets``, noise-free)."""
    sim = Simulator.from_config(with_targets(*QUIET, *overrides, targets=targets))
    y = sim.run(progress=False).spectrum.abs().double() ** 2
    first, w = sim.setup.window_bins.start, PHASE_LINE_HALF_WIDTH
    return torch.stack([y[:, round(b) - first - w:round(b) - first + w + 1].sum(-1) for b, _, _ in PHASE_TARGETS], -1)


def phase_lines(trials: int = 300) -> dict[str, torch.Tensor]:
    """The line powers of the two targets with phase noise, :data:`PHASE_LINE_PULSES` pulses: the if level
    (``sim.seed=1``), the beat level (``sim.seed=2``), each target alone at beat (``sim.seed=3``, the
    one-target draws; column k its own), and the clean lines (no phase noise, one trial)."""
    base = [*I_Q, f"sim.pulses={PHASE_LINE_PULSES}"]
    noisy = [*base, f"sim.trials={trials}", f"impairments.laser_linewidth_hz={PHASE_LINE_HZ!r}"]
    alone = [line_powers(*noisy, "sim.fidelity=beat", "sim.seed=3", targets=(t,))[:, k]
             for k, t in enumerate(PHASE_TARGETS)]
    return {"if": line_powers(*noisy, "sim.fidelity=if", "sim.seed=1"),
            "beat": line_powers(*noisy, "sim.fidelity=beat", "sim.seed=2"),
            "alone": torch.stack(alone, -1), "clean": line_powers(*base, "sim.fidelity=beat")[0]}


def phase_noise() -> None:
    m, se, closed = coherence()
    print(f"laser phase noise, two targets 20 bins apart: coherence E[exp(j*(dphi_2 - dphi_1))] at "
          f"{PHASE_COHERENCE_HZ:g} Hz over 2000 trials {m:.4f} +- {se:.4f} (exp(-pi*dnu*|dtau|) = {closed:.4f})")
    lines = phase_lines()
    print(f"  line power (within {PHASE_LINE_HALF_WIDTH} bins) over the clean line's, {PHASE_LINE_HZ:g} Hz, "
          f"{PHASE_LINE_PULSES} pulses, 300 trials, mean +- standard error:")
    for k in range(2):
        parts = [f"{name} {float(v[:, k].mean() / lines['clean'][k]):.3f} +- "
                 f"{float(v[:, k].std() / lines['clean'][k]) / math.sqrt(v.shape[0]):.3f}"
                 for name, v in lines.items() if name != "clean"]
        print(f"    target {k}: " + ", ".join(parts))


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--phase-noise", action="store_true", help="only the numbers of two targets under phase noise")
    only_phase = parser.parse_args().phase_noise
    torch.set_num_threads(1)
    if not only_phase:
        levels()
        rician_statistics()
        print(f"resolution: two equal targets, 20 dB each, I/Q, beat level, CA-CFAR (guard {GUARD_CELLS}) oversampled x2, "
              f"2000 trials; a Hann cell is {HANN_CELL_BINS:.3f} bins")
        for sep in (0.5, 1.0, 1.5, 2.0, 3.0):
            resolution(sep)
        for sep in (0.5, 1.0, 1.5, 2.0):
            resolution(sep, window="hann")
    phase_noise()
