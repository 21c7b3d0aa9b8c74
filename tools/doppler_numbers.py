"""The numbers of several targets with their own velocity (``scene.targets[k].velocity_m_s``) that
docs/physics.md (section 3, "Several targets, each its own velocity") and docs/imaging.md (section 1)
quote, from the scenes of tests/test_target_motion.py (which imports them from here).

    python -m tools.doppler_numbers            # ~25 s on one CPU core

1. two targets at one range, moving at +1.2 and -1.7 mm/s, on the range-Doppler map
   (``receiver.cfar.doppler``, CA-CFAR, I/Q, the thesis's section-5.3 system, 32 pulses of PRI 100 us:
   Doppler cells of 1/(N*PRI) = 312.5 Hz), at the beat and the baseband level, 8 trials: how often each
   target is detected (and both), with the Wilson 95 % interval; per target the largest distance over
   the trials of its strongest matched detection from its own ``f_D,k = -2*v_k/lambda``; and the map's
   false-alarm rate (false alarms over the noise cells, Wilson 95 % interval) against the design Pfa;
2. noise-free, one pulse, I/Q, the 4 us test system: how far the dechirped beats of two targets 20
   bins apart move when they move at +0.1 and -0.06 m/s (each spectral peak: Hann window, zero-padded
   64x, a parabola through its three samples), against their own ``f_D,k``; at rest, and with the
   platform at 0.02 m/s (``-2*(v_k - v_p)/lambda``).
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import pandas as pd
import torch

from torchladar.app import compose
from torchladar.config import targets_override
from torchladar.constants import SPEED_OF_LIGHT_M_S
from torchladar.impairments import doppler_of
from torchladar.simulator import Simulator
from tools.targets_numbers import SHORT, on_bin_range_m

#: the range-Doppler map's run: the I/Q receiver, 32 pulses of 100 us, 8 trials, 2-D CA-CFAR
MAP = ["sim.plots=false", "receiver.detector=iq", "sim.fidelity=beat", "system=thesis_simulation", "sim.pulses=32",
       "sim.trials=8", "receiver.cfar.method=ca", "receiver.cfar.doppler=true"]
MAP_VELOCITIES_M_S = (0.0012, -0.0017)  # receding at 1.2 mm/s, approaching at 1.7 mm/s
MAP_POWER_DBM = -92.0

#: the beat-shift scene: noise-free, one pulse, the ``mult`` tap (the dechirped beat)
SHIFT = [*SHORT, "receiver.detector=iq", "sim.fidelity=baseband", "sim.trials=1", "sim.pulses=1", "sim.taps=[mult]",
         "sim.thermal_noise=false", "sim.shot_noise=false", "sim.dtype=float64"]
SHIFT_BINS = (12.0, 32.0)  # the targets' beats at rest [bins of 1/T beyond the gate]
SHIFT_VELOCITIES_M_S = (0.1, -0.06)
SHIFT_PLATFORM_M_S = 0.02


def doppler_hz(cfg, velocity_m_s: float, platform_m_s: float = 0.0) -> float:
    """Eq. 2-5: ``f_D = -2*(v - v_p)/lambda`` [Hz] (``v`` positive away from the transceiver) at ``cfg``'s
    laser wavelength (``system.wavelength_m``)."""
    return doppler_of(velocity_m_s, platform_m_s, float(cfg.system.wavelength_m))


def map_config(fidelity: str = "beat", velocities: tuple[float, ...] = MAP_VELOCITIES_M_S):
    """Two targets at the scene's range, each with its own velocity (and phase), on the map."""
    r = float(compose(MAP).scene.range_m)
    items = (dict(range_m=r, input_power_dbm=MAP_POWER_DBM, velocity_m_s=v, phase_rad=float(i))
             for i, v in enumerate(velocities))
    return compose([*MAP, f"sim.fidelity={fidelity}", targets_override(*items)])


def doppler_map(fidelity: str, detections_file: Path, velocities: tuple[float, ...] = MAP_VELOCITIES_M_S) -> dict:
    """:func:`map_config` run: its results, the Doppler cell [Hz], and per target the Doppler error
    [Hz] of its strongest matched detection in each trial that has one (a Series indexed by trial)."""
    c = map_config(fidelity, velocities)
    out = Simulator.from_config(c).run(progress=False, detections_file=detections_file)
    d = pd.read_parquet(detections_file)
    errors = []
    for k, v in enumerate(velocities):
        mine = d[d.target == k]
        best = mine.loc[mine.groupby("trial").power_db.idxmax()]
        errors.append((best.doppler_hz - doppler_hz(c, v)).set_axis(best.trial.to_numpy()))
    return {"results": out.results, "cell_hz": 1.0 / (c.sim.pulses * c.system.pri_s), "trials": int(c.sim.trials),
            "errors_hz": errors}


def beat_peaks(velocities: tuple[float, ...], platform_m_s: float = 0.0) -> torch.Tensor:
    """The dechirped beat's spectral peak of each target of :data:`SHIFT_BINS` [Hz] (Hann window,
    zero-padded 64x, a parabola through the peak's three samples), each moving at its velocity."""
    c = compose(SHIFT)
    ranges = [on_bin_range_m(c, b) for b in SHIFT_BINS]
    bin_hz = 1.0 / float(c.system.pulse_length_s)
    items = [dict(range_m=r, input_power_dbm=-80.0, velocity_m_s=v) for r, v in zip(ranges, velocities)]
    sim = Simulator.from_config(compose([*SHIFT, targets_override(*items), f"impairments.platform_velocity_m_s={platform_m_s}"]))
    out = sim.run(progress=False)
    x = out.taps["mult"].reshape(-1).to(torch.complex128)
    rate = out.tap_rates_hz["mult"]
    n = x.numel()
    pad = 64 * n
    spec = torch.fft.fft(x * torch.hann_window(n, periodic=False, dtype=torch.float64), pad).abs()
    f = torch.fft.fftfreq(pad, 1.0 / rate, dtype=torch.float64)
    found = []
    for r in ranges:  # the peak within 2 bins of each target's beat at rest
        beat = 2 * sim.setup.chirp_rate_hz_s * (r - float(c.scene.gate_m)) / SPEED_OF_LIGHT_M_S
        near = torch.nonzero((f - beat).abs() < 2 * bin_hz).flatten()
        j = int(near[spec[near].argmax()])
        y0, y1, y2 = (float(v) for v in spec[j - 1:j + 2])  # a parabola through the peak's three samples
        found.append(float(f[j]) + 0.5 * (y0 - y2) / (y0 - 2 * y1 + y2) * rate / pad)
    return torch.tensor(found, dtype=torch.float64)


def beat_shifts(platform_m_s: float = 0.0, velocities: tuple[float, ...] = SHIFT_VELOCITIES_M_S,
                rest: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor, float]:
    """Each target's beat shift (moving against at rest, the platform at ``platform_m_s`` [m/s]), its
    own ``f_D,k`` (eq. 2-5), both [Hz], and the bin 1/T [Hz]."""
    rest = beat_peaks(tuple(0.0 for _ in velocities)) if rest is None else rest
    c = compose(SHIFT)
    expected = torch.tensor([doppler_hz(c, v, platform_m_s) for v in velocities], dtype=torch.float64)
    return beat_peaks(velocities, platform_m_s) - rest, expected, 1.0 / float(c.system.pulse_length_s)


def print_map(fidelities: tuple[str, ...]) -> None:
    c = map_config()
    cell = 1.0 / (c.sim.pulses * c.system.pri_s)
    fd = ", ".join(f"{1e3 * v:+.1f} mm/s: f_D {doppler_hz(c, v):+.1f} Hz ({doppler_hz(c, v) / cell:+.2f} cells)"
                   for v in MAP_VELOCITIES_M_S)
    print(f"1. two targets at one range on the range-Doppler map ({fd}); I/Q, {c.sim.pulses} pulses of "
          f"PRI {1e6 * c.system.pri_s:g} us: Doppler cell {cell:g} Hz; {c.sim.trials} trials, CA-CFAR, "
          f"design Pfa {c.receiver.cfar.pfa:g}, {MAP_POWER_DBM:g} dBm each")
    with tempfile.TemporaryDirectory() as tmp:
        for fidelity in fidelities:
            m = doppler_map(fidelity, Path(tmp) / f"{fidelity}.parquet")
            r = m["results"]
            lo, hi = r["cfar_all_targets_probability_ci95"]
            print(f"  {fidelity}: both detected in {r['cfar_all_targets_probability']:.3f} of {m['trials']} trials "
                  f"[{lo:.2f}, {hi:.2f}] (95 %), per target {r['cfar_detection_probability_per_target']}")
            for k, e in enumerate(m["errors_hz"]):
                print(f"    target {k}: strongest detection in {len(e)} of {m['trials']} trials, max |f - f_D,k| "
                      f"{e.abs().max():.1f} Hz = {e.abs().max() / m['cell_hz']:.3f} cell (mean {e.mean():+.1f} Hz)")
            lo, hi = r["cfar_false_alarm_rate_ci95"]
            print(f"    false alarms {r['cfar_false_alarms']} in {r['cfar_noise_cells']} noise cells: rate "
                  f"{r['cfar_false_alarm_rate']:.2e} [{lo:.2e}, {hi:.2e}] (95 %)")


def print_shifts() -> None:
    c = compose(SHIFT)
    vs = ", ".join(f"{v:+g} m/s" for v in SHIFT_VELOCITIES_M_S)
    print(f"2. the dechirped beat's shift, two targets at bins {SHIFT_BINS[0]:g} and {SHIFT_BINS[1]:g} moving at {vs}; "
          f"noise-free, one pulse, I/Q, {c.sim.fidelity}, T = {1e6 * c.system.pulse_length_s:g} us")
    rest = beat_peaks((0.0, 0.0))
    for platform in (0.0, SHIFT_PLATFORM_M_S):
        shift, expected, bin_hz = beat_shifts(platform, rest=rest)
        err = shift - expected
        each = "; ".join(f"target {k}: shift {float(s) / 1e3:+.3f} kHz against f_D,k {float(f) / 1e3:+.3f} kHz, "
                         f"{float(e):+.1f} Hz = {float(e) / bin_hz:+.1e} bin" for k, (s, f, e) in
                         enumerate(zip(shift, expected, err)))
        print(f"  platform {platform:g} m/s: {each}; max {float(err.abs().max()):.1f} Hz = "
              f"{float(err.abs().max()) / bin_hz:.1e} of the {bin_hz / 1e3:g} kHz bin")


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m tools.doppler_numbers", description=__doc__.split("\n\n")[0])
    p.add_argument("--levels", nargs="+", default=["beat", "baseband"],
                   help="the levels of the map's runs (default: beat baseband, the ones the docs quote)")
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    print_map(tuple(args.levels))
    print_shifts()


if __name__ == "__main__":
    main()
