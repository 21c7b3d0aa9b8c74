"""A plain NumPy/SciPy float64 implementation of torchladar's passband chain (the benchmark's baseline).

This is the thesis's receiver simulation (section 5.3; docs/conventions.md, "The receiver chain")
written the straightforward way, the way the thesis's Matlab did it: everything at the
passband rate (10 GS/s, no decimation), one pulse at a time in a loop, noise drawn in the
time domain, and every filter its own ``rfft -> brick-wall mask -> irfft``. It shares no
code with the package: only the composed Hydra config is read (``cfg.system``,
``cfg.scene``, ``cfg.sim``), so it is an independent check of the package as well as a
timing baseline.

Per pulse (n = T*fs samples, t = arange(n)/fs over the pulse window)::

    m(t)   = cos(2*pi*(f0*t + k*t**2/2) + phi_c) for 0 <= t <= T, else 0          k = B/T
    e(t)   = (1 + a*m(t - dtau))/sqrt(1 + a**2/2)                 dtau = 2(R - R_gate)/c
    E_r    = sqrt(2*P_in)*e(t)*cos(2*pi*f_c*(t - dtau) + phi)
    E_lo   = sqrt(2*P_lo)*cos(2*pi*(f_c - f_IF)*t)
    i      = resp*(E_r**2 + E_lo**2 + 2*cos(gamma/2)*E_r*E_lo) + noise
    noise  ~ N(0, S*fs/2) per sample,   S = (resp*NEP)**2 + 2*q*(resp*(P_lo + P_in) + I_dark)
    z      = photoreceiver(i)            brick wall 0 .. B_rec
    z_filt = BPF1(z)                     brick wall f_b1lo .. f_b1hi
    z3g    = BPF2(z_filt*cos(2*pi*f_up*t))
    r      = LPF1(|z3g|);  r -= mean(r)
    mult   = r*m(t)                      reference chirp at the gate (no delay)
    Y_p    = rfft(LPF2(mult))[1..K]/n    K = floor(f_LPF2*T)
    Y      = mean over pulses of Y_p     (coherent integration)

Brick-wall masks follow ``torchladar.filters``: 1 for ``low <= f <= high`` on ``rfftfreq``.
FFTs are ``scipy.fft`` (pocketfft) with ``workers=1``, SciPy's default: a single thread.
The deterministic photocurrent, the 3 GHz LO, the reference chirp and the filter masks are
computed once per run (not per pulse), inside the timed region.

>>> from torchladar.app import compose                                    # doctest: +SKIP
>>> cfg = compose(["scene.input_power_dbm=-70"])                          # doctest: +SKIP
>>> Y, seconds = run_baseline(cfg, trials=2, pulses=1, seed=0)            # doctest: +SKIP
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
import scipy.fft

SPEED_OF_LIGHT_M_S = 299_792_458.0
ELECTRON_CHARGE_C = 1.602_176_634e-19
FFT_WORKERS = 1  # scipy.fft's default: one thread


def input_power_w(cfg: Any) -> float:
    """Received optical power [W]: ``scene.input_power_dbm``, or the package's link budget if null."""
    if cfg.scene.input_power_dbm is not None:
        return 1e-3 * 10.0 ** (float(cfg.scene.input_power_dbm) / 10.0)
    from torchladar.link_budget import LinkBudget  # only for the power value itself

    return float(LinkBudget.from_config(cfg.system, cfg.scene, cfg.budget, cfg.sim.pulses, cfg.receiver).received_power_w)


def chirp(t: np.ndarray, f0: float, k: float, T: float, phi: float = 0.0) -> np.ndarray:
    """``m(t) = cos(2*pi*(f0*t + k*t**2/2) + phi)`` inside ``0 <= t <= T``, 0 outside."""
    m = np.cos(2 * np.pi * (f0 * t + 0.5 * k * t**2) + phi)
    m[(t < 0) | (t > T)] = 0.0
    return m


def brickwall_mask(n: int, fs: float, low: float, high: float) -> np.ndarray:
    f = np.fft.rfftfreq(n, d=1.0 / fs)
    return ((f >= low) & (f <= high)).astype(np.float64)


def apply_filter(x: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """One FFT-mask filter: ``irfft(rfft(x)*mask)``."""
    return scipy.fft.irfft(scipy.fft.rfft(x, workers=FFT_WORKERS) * mask, n=x.shape[-1],
                           workers=FFT_WORKERS)


def noise_psd_a2_hz(cfg: Any, p_in: float) -> float:
    """One-sided PSD of the photodiode current noise [A^2/Hz] (switches from ``cfg.sim``)."""
    s = cfg.system
    psd = 0.0
    if cfg.sim.thermal_noise:
        psd += (s.responsivity_a_w * s.nep_w_rthz) ** 2
    if cfg.sim.shot_noise:
        psd += 2 * ELECTRON_CHARGE_C * (s.responsivity_a_w * (s.lo_power_w + p_in) + s.dark_current_a)
    return psd


def _check_supported(cfg: Any) -> None:
    s = cfg.system
    if cfg.receiver.detector != "envelope":
        raise NotImplementedError("the baseline implements receiver.detector=envelope only")
    if s.filter_shape != "brickwall":
        raise NotImplementedError("the baseline implements system.filter_shape=brickwall only")
    if s.rf_amplifier:
        raise NotImplementedError("the baseline has no RF amplifier (system.rf_amplifier=false)")
    if s.modulation != "field":
        raise NotImplementedError("the baseline implements system.modulation=field only")


def run_baseline(cfg: Any, trials: int, pulses: int, seed: int, taps: dict | None = None
                 ) -> tuple[np.ndarray, float]:
    """Integrated range spectra ``(trials, K)`` complex128 and the wall time [s] of the run.

    ``taps``: if a dict, the first pulse's intermediates (``za``, ``z``, ``z_filt``, ``z3gig``,
    ``z3g_filt``, ``rect_z3gbp``, ``rect_z3gfilt``, ``rect_ac`` (after the mean removal),
    ``mult``, ``mult_filt``) are stored into it (for stage-by-stage comparisons; costs a few copies).
    """
    _check_supported(cfg)
    s, sc, sim = cfg.system, cfg.scene, cfg.sim
    start = time.perf_counter()

    # ---- parameters
    fs = float(sim.passband_sample_rate_hz)
    T = float(s.pulse_length_s)
    n = round(T * fs)
    k = s.chirp_bandwidth_hz / T
    f0, phi_c, a = s.chirp_start_hz, s.chirp_phase_rad, s.modulation_index
    fc, f_if = sim.passband_carrier_hz, s.if_offset_hz
    p_in, p_lo, resp = input_power_w(cfg), s.lo_power_w, s.responsivity_a_w
    dtau = 2.0 * (sc.range_m - sc.gate_m) / SPEED_OF_LIGHT_M_S
    K = int(math.floor(s.lpf2_hz * T + 1e-9))

    # ---- once per run: the noise-free photocurrent, the 3 GHz LO, the reference, the masks
    t = np.arange(n) / fs
    m_rx = chirp(t - dtau, f0, k, T, phi_c)
    e = (1 + a * m_rx) / np.sqrt(1 + a**2 / 2)
    E_r = np.sqrt(2 * p_in) * e * np.cos(2 * np.pi * fc * (t - dtau) + sc.phase_rad)
    E_lo = np.sqrt(2 * p_lo) * np.cos(2 * np.pi * (fc - f_if) * t)
    pol = np.cos(s.polarization_angle_rad / 2)
    i_signal = resp * (E_r**2 + E_lo**2 + 2 * pol * E_r * E_lo)
    lo_3g = np.cos(2 * np.pi * s.upconversion_hz * t)
    ref = chirp(t, f0, k, T, phi_c)
    h_rec = brickwall_mask(n, fs, 0.0, s.receiver_bandwidth_hz)
    h_bpf1 = brickwall_mask(n, fs, s.bpf1_low_hz, s.bpf1_high_hz)
    h_bpf2 = brickwall_mask(n, fs, s.bpf2_low_hz, s.bpf2_high_hz)
    h_lpf1 = brickwall_mask(n, fs, 0.0, s.lpf1_hz)
    h_lpf2 = brickwall_mask(n, fs, 0.0, s.lpf2_hz)
    sigma = math.sqrt(noise_psd_a2_hz(cfg, p_in) * fs / 2)
    rng = np.random.default_rng(seed)

    # ---- the pulse loop
    Y = np.zeros((trials, K), dtype=np.complex128)
    for trial in range(trials):
        for pulse in range(pulses):
            i = i_signal + sigma * rng.standard_normal(n) if sigma > 0 else i_signal
            z = apply_filter(i, h_rec)                    # photoreceiver
            z_filt = apply_filter(z, h_bpf1)              # BPF1
            z3gig = z_filt * lo_3g                        # up-conversion
            z3g_filt = apply_filter(z3gig, h_bpf2)        # BPF2
            rect = np.abs(z3g_filt)                       # linear (envelope) detector
            rect_filt = apply_filter(rect, h_lpf1)        # LPF1
            rect_ac = rect_filt - rect_filt.mean()        # remove the mean
            mult = rect_ac * ref                          # dechirp
            mult_filt = apply_filter(mult, h_lpf2)        # LPF2
            spec = scipy.fft.rfft(mult_filt, workers=FFT_WORKERS) / n
            Y[trial] += spec[1:K + 1]
            if taps is not None and trial == 0 and pulse == 0:
                taps.update(za=i, z=z, z_filt=z_filt, z3gig=z3gig, z3g_filt=z3g_filt,
                            rect_z3gbp=rect, rect_z3gfilt=rect_filt, rect_ac=rect_ac, mult=mult, mult_filt=mult_filt)
    Y /= pulses
    return Y, time.perf_counter() - start
