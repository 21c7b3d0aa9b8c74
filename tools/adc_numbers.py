"""The numbers of docs/physics.md, section 7 (the ADC after LPF2), each printed by one line.

``python -m tools.adc_numbers`` (about 30 s on one CPU core)

1. the quantiser's error variance on a busy uniform signal, over ``q^2/12``;
2. the quantisation noise per window bin over ``2*q^2/(12*n)`` for band-limited complex noise,
   at the beat rate and oversampled 4x, at rms/q = 0.5, 1 and 4;
3. the sampled levels' added far-bin noise over the prediction (the 4 us scene of tests/test_adc.py);
4. a 24-bit ADC's largest change of the spectrum;
5. clipping: the output SNR with the full scale under the peak;
6. the closed form (budget) for the thesis's default scene, I/Q and envelope: the rms at the ADC,
   and the output SNR loss against bits at FS = 5*rms;
7. the clipping distortion of Gaussian noise at FS = k*sigma, over q^2/12 of a 12-bit ADC.
"""

from __future__ import annotations

import math

import torch
from scipy.stats import norm

from torchladar.app import compose
from torchladar.config import ConfigError
from torchladar.receiver import adc_samples
from torchladar.simulator import Simulator
from torchladar.stages import ADC

SHORT = ["system.pulse_length_s=4e-6", "system.pri_s=1e-5", "scene.gate_m=0.001", "scene.range_m=15.13",
         "sim.plots=false"]


def adc(bits: int, fs: float) -> list[str]:
    return [f"receiver.adc_bits={bits}", f"receiver.adc_full_scale_a={fs!r}"]


def db(v) -> str:
    return "-" if v is None else f"{v:.2f}"


def results(overrides: list[str]) -> dict:
    return Simulator.from_config(compose(overrides)).run(progress=False).results


def uniform() -> None:
    stage = ADC(10, 1.0, 1.0)
    x = (torch.rand(1_000_000, generator=torch.Generator().manual_seed(1), dtype=torch.float64) * 2 - 1) * 0.9
    e = stage.quantise(x) - x
    print(f"1. uniform signal over 0.9 FS, 10 bits: error variance / (q^2/12) = {float(e.var()) / (stage.step**2 / 12):.4f}")


def per_bin() -> None:
    K, stage = 42, ADC(12, 1.0, 1.0)
    for over in (1, 4):
        n = (2 * K + 2) * over
        gen = torch.Generator().manual_seed(0)
        spec = torch.zeros(4000, n, dtype=torch.complex128)
        spec[:, :K + 1] = torch.view_as_complex(torch.randn(4000, K + 1, 2, generator=gen, dtype=torch.float64))
        spec[:, -K:] = torch.view_as_complex(torch.randn(4000, K, 2, generator=gen, dtype=torch.float64))
        x0 = torch.fft.ifft(spec)
        for steps in (0.5, 1.0, 4.0):
            x = x0 / x0.real.std() * steps * stage.step
            e = stage.quantise(x) - x
            got = (torch.fft.fft(e)[:, 1:K + 1] / n).abs().pow(2).mean() / (2 * stage.step**2 / (12 * n))
            print(f"2. {over}x the beat rate, rms {steps:g} q: E|Q_k|^2 / (2 q^2/(12 n)) = {float(got):.3f}")


def sampled() -> None:
    for level, rcv, bits, fs, trials in (("baseband", "iq", 8, 1.28e-5, 256), ("if", "envelope", 8, 2e-6, 128)):
        base = SHORT + ["scene.input_power_dbm=-95", f"sim.fidelity={level}", f"receiver={rcv}", f"sim.trials={trials}"]
        cfg = compose(base)
        q = 2 * fs / 2**bits
        share = (2 if rcv == "iq" else 1) * q**2 / (12 * adc_samples(4e-6, cfg.system.lpf2_hz) * cfg.sim.pulses)
        a, b = results(base), results(base + adc(bits, fs))
        print(f"3. {level} {rcv}, -95 dBm, {bits} bits, FS {fs:g} A (q {q:.3g} A): noise {a['noise_power']:.4g} -> "
              f"{b['noise_power']:.4g} A^2, added / predicted {(b['noise_power'] - a['noise_power']) / share:.3f}; "
              f"output SNR {db(a['output_snr_db'])} -> {db(b['output_snr_db'])} dB")


def exact_at_24_bits() -> None:
    for level, rcv in (("baseband", "iq"), ("if", "envelope")):
        base = SHORT + [f"sim.fidelity={level}", f"receiver={rcv}", "sim.trials=2", "sim.dtype=float64"]
        y0 = Simulator.from_config(compose(base)).run(progress=False).spectrum
        y1 = Simulator.from_config(compose(base + adc(24, 1e-3))).run(progress=False).spectrum
        print(f"4. {level} {rcv}, 24 bits, FS 1e-3 A: max |dY| / max |Y| = {float((y1 - y0).abs().max() / y0.abs().max()):.2g}")


def clipping() -> None:
    base = SHORT + ["sim.fidelity=baseband", "receiver=iq", "sim.trials=4"]
    a = results(base)
    sim = Simulator.from_config(compose(base + adc(24, 1.0)))
    seen = []
    stage = sim.level.receiver.back["adc"]
    stage.register_forward_pre_hook(lambda m, args: seen.append(args[0].resample(m.sample_rate_hz).samples()))
    sim.run(progress=False)
    x = torch.cat([v.reshape(-1) for v in seen])
    peak = float(torch.maximum(x.real.abs().max(), x.imag.abs().max()))
    for fs in (1e-3, 6e-4, 3e-4, 1.5e-4):
        b = results(base + adc(16, fs))
        print(f"5. baseband iq (largest I or Q at the ADC {peak:.3g} A), 16 bits, FS {fs:g} A: output SNR "
              f"{db(a['output_snr_db'])} -> {db(b['output_snr_db'])} dB")


def budget() -> None:
    for rcv in ("iq", "envelope"):
        base = [f"receiver={rcv}", "sim.fidelity=budget", "sim.plots=false"]
        cfg = compose(base)
        a = results(base)
        K = int(math.floor(cfg.system.lpf2_hz * cfg.system.pulse_length_s + 1e-9))
        n_bin = a["noise_power"] * cfg.sim.pulses  # per pulse; the far bins' sidelobes are far below it here
        sigma = math.sqrt((2 * K + 1) * n_bin / (2 if rcv == "iq" else 1))
        fs = 5 * sigma  # 4 sigma plus the tone's peak (under a sigma here)
        print(f"6. thesis scene, {rcv}, budget: output SNR {a['output_snr_db']:.2f} dB, rms at the ADC {sigma:.3g} A "
              f"(per {'I or Q' if rcv == 'iq' else 'sample'}), FS = 5 rms = {fs:.3g} A")
        n = adc_samples(cfg.system.pulse_length_s, cfg.system.lpf2_hz)
        for bits in (3, 4, 5, 6, 8, 12):
            try:
                fs3 = float(f"{fs:.3g}")
                b = results(base + adc(bits, fs3))
                q = 2 * fs3 / 2**bits
                ratio = q**2 / 12 * (2 * K + 1) / (n * sigma**2)  # the quantisation share over the analogue noise
                print(f"6.   {bits} bits (rms/q {sigma / q:.2f}): output SNR {b['output_snr_db']:.2f} dB, loss "
                      f"{a['output_snr_db'] - b['output_snr_db']:.4f} dB; 10*log10(1 + q^2/12*(2K+1)/(n*sigma^2)) = "
                      f"{10 * math.log10(1 + ratio):.4f} dB")
            except ConfigError as err:
                print(f"6.   {bits} bits: refused ({str(err).split(': ')[1].strip()})")


def gaussian_clipping() -> None:
    q12 = (2 / 2**12) ** 2 / 12  # q^2/12 of a 12-bit ADC at FS = 1, in FS^2
    for k in (2.0, 3.0, 4.0, 5.0):
        # E[(|x| - k)^2; |x| > k] for unit Gaussian x: 2*[(1 + k^2)*Q(k) - k*phi(k)]
        d = 2 * ((1 + k * k) * norm.sf(k) - k * norm.pdf(k))
        print(f"7. FS = {k:g} sigma: clipped fraction {2 * norm.sf(k):.2g}, clipping power {d:.2g} sigma^2 = "
              f"{d / k**2 / q12:.3g} x (q^2/12 of 12 bits)")


if __name__ == "__main__":
    uniform()
    per_bin()
    sampled()
    exact_at_24_bits()
    clipping()
    budget()
    gaussian_clipping()
