"""Every check a configuration meets before anything runs, in one place.

:func:`validate` checks values and cross-checks of a composed configuration (bands against the
sample rate, the target against the gate's beat window, the impairments against the fidelity,
...); :func:`validate_run` what the chosen fidelity level needs of it (``auto`` is resolved first);
:func:`check_memory` whether a trial fits ``sim.max_memory_gb``. Each raises
:class:`~torchladar.config.ConfigError` naming the key, the value and what is allowed.
"""

from __future__ import annotations

import difflib
import json
import math
import os
import re
from dataclasses import fields
from typing import Any, get_type_hints

from omegaconf import DictConfig, OmegaConf

from torchladar.config import Config, ConfigError, custom_stages, doppler_cfar, one_of
from torchladar.constants import SPEED_OF_LIGHT_M_S
from torchladar.estimation import ESTIMATORS, resolve_estimator
from torchladar.objective import check_keys as check_objective_keys
from torchladar.photodetector import is_homodyne
from torchladar.waveform import (NONLINEARITY_MODELS, NONLINEARITY_ORDERS, SWEEPS, WAVEFORMS, chirp_nonlinearity,
                                 chirp_rate_hz_s, chirp_stop_hz, is_fmcw, window_length_s)

__all__ = ["ConfigError", "validate", "validate_run", "check_memory"]


def _check(ok: bool, key: str, value: Any, allowed: str) -> None:
    if not ok:
        raise ConfigError(f"{key} = {value!r} is invalid: {allowed}")


def _positive(cfg: Any, prefix: str, *names: str) -> None:
    for n in names:
        v = getattr(cfg, n)
        _check(isinstance(v, (int, float)) and math.isfinite(v) and v > 0, f"{prefix}.{n}", v,
               "must be a finite number > 0")


def _non_negative(cfg: Any, prefix: str, *names: str) -> None:
    for n in names:
        v = getattr(cfg, n)
        _check(isinstance(v, (int, float)) and math.isfinite(v) and v >= 0, f"{prefix}.{n}", v,
               "must be a finite number >= 0")


def _fraction(cfg: Any, prefix: str, *names: str) -> None:
    for n in names:
        v = getattr(cfg, n)
        _check(isinstance(v, (int, float)) and 0 < v <= 1, f"{prefix}.{n}", v, "must be in (0, 1]")


def _choice(cfg: Any, prefix: str, name: str, options: tuple[str, ...]) -> None:
    v = getattr(cfg, name)
    _check(v in options, f"{prefix}.{name}", v, one_of(v, options))


#: the LO RIN ``system.lo_rin_db_hz`` accepts [dB/Hz]: from far below any laser's to a noisy diode's
RIN_DB_HZ = (-200.0, -100.0)
#: the common-mode rejection ``receiver.cmrr_db`` accepts [dB]
CMRR_DB = (0.0, 100.0)


def validate_system(s: Any) -> None:
    p = "system"
    _positive(s, p, "wavelength_m", "transmit_power_w", "aperture_diameter_m", "chirp_start_hz",
              "chirp_bandwidth_hz", "pulse_length_s", "pri_s", "lo_power_w",
              "responsivity_a_w", "receiver_bandwidth_hz", "load_resistance_ohm", "bpf1_low_hz",
              "bpf1_high_hz", "upconversion_hz", "bpf2_low_hz", "bpf2_high_hz", "lpf1_hz", "lpf2_hz")
    _non_negative(s, p, "nep_w_rthz", "dark_current_a", "rf_amplifier_noise_figure_db", "if_offset_hz")
    _fraction(s, p, "system_efficiency", "modulation_index")
    _choice(s, p, "modulation", ("field", "intensity"))
    _choice(s, p, "chirp_direction", ("up", "down", "up_down"))
    _choice(s, p, "filter_shape", ("brickwall", "butterworth"))
    _check(isinstance(s.filter_order, int) and 1 <= s.filter_order <= 64, "system.filter_order",
           s.filter_order, "must be an integer in [1, 64]")
    validate_nonlinearity(s)
    rin = getattr(s, "lo_rin_db_hz", None)
    _check(rin is None or (isinstance(rin, (int, float)) and not isinstance(rin, bool) and RIN_DB_HZ[0] <= rin <= RIN_DB_HZ[1]),
           "system.lo_rin_db_hz", rin, f"must be null (no LO intensity noise) or a RIN in [{RIN_DB_HZ[0]:g}, "
           f"{RIN_DB_HZ[1]:g}] dB/Hz (a good laser: -150 to -165 dB/Hz)")
    validate_modes(s)
    _check(s.pri_s >= s.pulse_length_s, "system.pri_s", s.pri_s,
           f"must be >= system.pulse_length_s = {s.pulse_length_s}")
    validate_fmcw(s)
    _check(s.bpf1_low_hz < s.bpf1_high_hz, "system.bpf1_low_hz", s.bpf1_low_hz,
           f"must be below system.bpf1_high_hz = {s.bpf1_high_hz}")
    _check(s.bpf2_low_hz < s.bpf2_high_hz, "system.bpf2_low_hz", s.bpf2_low_hz,
           f"must be below system.bpf2_high_hz = {s.bpf2_high_hz}")
    if is_homodyne(s):
        validate_homodyne_filter(s)
    else:
        _check(s.bpf1_low_hz < s.if_offset_hz < s.bpf1_high_hz, "system.if_offset_hz", s.if_offset_hz,
               f"must lie inside BPF1 ({s.bpf1_low_hz:g}, {s.bpf1_high_hz:g}) Hz, or be 0 (homodyne, a 90-degree "
               "optical hybrid, with receiver.detector = 'iq')")
    chirp_stop = s.chirp_start_hz + s.chirp_bandwidth_hz
    _check(s.lpf1_hz >= chirp_stop, "system.lpf1_hz", s.lpf1_hz,
           f"must pass the chirp: system.lpf1_hz >= f_stop = system.chirp_start_hz + system.chirp_bandwidth_hz "
           f"= {chirp_stop:g} Hz (LPF1 keeps the detected envelope, the chirp itself)")
    _check(s.lpf2_hz < s.chirp_start_hz, "system.lpf2_hz", s.lpf2_hz,
           f"must be below system.chirp_start_hz = {s.chirp_start_hz:g} (it must reject the sum "
           "terms of the dechirp)")
    validate_processing_window(s)
    w = window_length_s(s)
    _check(s.lpf2_hz * w >= 16, "system.lpf2_hz", s.lpf2_hz,
           f"the range window must hold at least 16 bins of 1/T = {1 / w:g} Hz")


def validate_processing_window(s: Any) -> None:
    """``system.processing_window_s`` (docs/physics.md, section 11): null (the pulse), or a window ``T_w``
    of at most the pulse after the gate; FMCW processes each whole sweep."""
    w = getattr(s, "processing_window_s", None)
    if w is None:
        return
    _check(isinstance(w, (int, float)) and not isinstance(w, bool) and math.isfinite(w) and 0 < w <= s.pulse_length_s,
           "system.processing_window_s", w, f"must be null (the pulse) or a window in (0, system.pulse_length_s = "
           f"{s.pulse_length_s!r}] s")
    _check(not is_fmcw(s), "system.processing_window_s", w, "system.waveform = 'fmcw' processes each whole sweep: "
           "leave it null")


def validate_fmcw(s: Any) -> None:
    """``system.waveform`` and ``system.sweep`` (docs/physics.md, section 10): FMCW's sweeps run back to
    back, so its repetition interval is the sweep, and a triangle is the up/down chirp pair."""
    _choice(s, "system", "waveform", WAVEFORMS)
    _choice(s, "system", "sweep", SWEEPS)
    if not is_fmcw(s):
        _check(s.sweep == "sawtooth", "system.sweep", s.sweep,
               "a triangle is a continuous sweep: it needs system.waveform = 'fmcw' (the thesis's chirp pulses are "
               "apart; alternate their directions with system.chirp_direction = 'up_down')")
        return
    _check(s.pri_s == s.pulse_length_s, "system.pri_s", s.pri_s,
           f"system.waveform = 'fmcw' sweeps at 100 % duty: set system.pri_s = system.pulse_length_s = "
           f"{s.pulse_length_s!r} (the sweeps back to back)")
    triangle = s.sweep == "triangle"
    _check(triangle == (s.chirp_direction == "up_down"), "system.chirp_direction", s.chirp_direction,
           "system.sweep = 'triangle' sweeps up and down in turn: it needs system.chirp_direction = 'up_down'"
           if triangle else "system.waveform = 'fmcw' with system.chirp_direction = 'up_down' is a triangle: set "
           "system.sweep = 'triangle' (a sawtooth sweeps up or down)")


def validate_homodyne_filter(s: Any) -> None:
    """Homodyne (``system.if_offset_hz = 0``): the band-pass on ``|f|`` of I and Q that replaces BPF1
    (whose edges about the IF mean nothing at baseband; they are inert): a DC block below the chirp's
    lowest frequency and a low-pass above its highest, inside the photoreceiver's band."""
    p = "system"
    _positive(s, p, "homodyne_filter_low_hz", "homodyne_filter_high_hz")
    low, high = s.homodyne_filter_low_hz, s.homodyne_filter_high_hz
    f_low, f_stop = chirp_band_hz(s)
    where = f"homodyne: I and Q carry the chirp band |f| = {f_low:g} .. {f_stop:g} Hz ({_F_STOP}, less and plus " \
            "system.chirp_nonlinearity_hz when on)"
    _inequality("system.homodyne_filter_low_hz", low, "the homodyne band-pass's DC block must pass the chirp band",
                ("system.homodyne_filter_low_hz", low), "<=", ("f_low", f_low), where)
    _inequality("system.homodyne_filter_high_hz", high, "the homodyne band-pass must pass the chirp band",
                ("f_stop", f_stop), "<=", ("system.homodyne_filter_high_hz", high), where)
    _inequality("system.receiver_bandwidth_hz", s.receiver_bandwidth_hz, "the photoreceiver must pass the chirp band",
                ("f_stop", f_stop), "<=", ("system.receiver_bandwidth_hz", s.receiver_bandwidth_hz), where)


def chirp_band_hz(s: Any) -> tuple[float, float]:
    """The chirp's lowest and highest frequency [Hz]: ``f0`` and ``f_stop``, widened by the peak
    frequency error of a nonlinear chirp."""
    err = s.chirp_nonlinearity_hz if chirp_nonlinearity(s) is not None else 0.0
    return s.chirp_start_hz - err, chirp_stop_hz(s)


def validate_nonlinearity(s: Any) -> None:
    """``system.chirp_nonlinearity_*`` and ``system.reference_correction`` (docs/physics.md, section 6)."""
    p = "system"
    _choice(s, p, "chirp_nonlinearity_model", NONLINEARITY_MODELS)
    peak = s.chirp_nonlinearity_hz
    on = s.chirp_nonlinearity_model != "none"  # the error's keys are inert without a model
    _check(isinstance(peak, (int, float)) and not isinstance(peak, bool) and math.isfinite(peak)
           and 0 <= peak and (not on or peak <= s.chirp_bandwidth_hz / 4), "system.chirp_nonlinearity_hz", peak,
           f"must be a peak frequency error in [0, system.chirp_bandwidth_hz/4 = {s.chirp_bandwidth_hz / 4:g}] Hz")
    order = s.chirp_nonlinearity_order
    _check(isinstance(order, int) and not isinstance(order, bool) and order in NONLINEARITY_ORDERS,
           "system.chirp_nonlinearity_order", order, "must be 2 (a quadratic bow) or 3 (cubic)")
    period = s.chirp_nonlinearity_period_s
    _check(isinstance(period, (int, float)) and not isinstance(period, bool) and math.isfinite(period)
           and period > 0 and (not on or period * s.chirp_bandwidth_hz >= 1), "system.chirp_nonlinearity_period_s", period,
           f"must be a ripple period [s] >= 1/system.chirp_bandwidth_hz = {1 / s.chirp_bandwidth_hz:g} s")
    _check(isinstance(s.reference_correction, bool), "system.reference_correction", s.reference_correction,
           "must be true or false")
    if chirp_nonlinearity(s) is not None:
        _check(s.chirp_start_hz - peak > s.lpf2_hz, "system.chirp_nonlinearity_hz", peak,
               f"the chirp's lowest frequency system.chirp_start_hz - system.chirp_nonlinearity_hz must stay above "
               f"system.lpf2_hz = {s.lpf2_hz:g} Hz (LPF2 must reject the dechirp's sum terms)")


def validate_modes(s: Any) -> None:
    """``system.receiver_modes`` and ``system.mode_combining`` (docs/physics.md, section 9)."""
    from torchladar.impairments import MAX_RECEIVER_MODES, MODE_COMBINING  # noqa: PLC0415

    if not hasattr(s, "receiver_modes"):
        return
    m = s.receiver_modes
    _check(isinstance(m, int) and not isinstance(m, bool) and 1 <= m <= MAX_RECEIVER_MODES, "system.receiver_modes", m,
           f"must be an integer in [1, {MAX_RECEIVER_MODES}] (the spatial modes the receiver collects; 1: "
           "single-mode fibre)")
    _choice(s, "system", "mode_combining", MODE_COMBINING)


#: the levels that model an M-mode receiver with one LO (``system.mode_combining = single_lo``): they
#: leave out the direct-detection term, so the M modes' power enters only the shot noise
SINGLE_LO_LEVELS = ("beat", "budget")
#: the levels that model M modes detected each against its own LO and combined in power
#: (``system.mode_combining = incoherent``): one run of the level per mode (torchladar.simulator)
INCOHERENT_MODE_LEVELS = ("passband", "if", "baseband", "beat", "budget")


def _modes(cfg: Any, fidelity: str) -> None:
    """Which levels model an M-mode receiver (docs/physics.md, section 9): ``single_lo`` beat and budget
    (the sampled chains would need the unmatched modes' direct-detection current), ``incoherent`` every
    level but rician (its noise profile is one photodiode's), budget for the I/Q receiver only."""
    from torchladar.impairments import receiver_modes  # noqa: PLC0415

    s = cfg.system
    m = receiver_modes(s)
    if m == 1:
        return
    combining = s.mode_combining
    levels = SINGLE_LO_LEVELS if combining == "single_lo" else INCOHERENT_MODE_LEVELS
    if fidelity not in levels:
        what = {"single_lo": "the M - 1 unmatched modes' direct-detection current and its speckle are not in its "
                             "photocurrent",
                "incoherent": "its noise profile and pilot are one photodiode's"}[combining]
        raise ConfigError(f"system.receiver_modes = {m} is invalid for sim.fidelity = {fidelity!r} with "
                          f"system.mode_combining = {combining!r}: {what}; use {', '.join(levels)}")
    if fidelity == "budget" and combining == "incoherent" and cfg.receiver.detector != "iq":
        raise ConfigError(f"system.receiver_modes = {m} is invalid for sim.fidelity = 'budget' with "
                          "receiver.detector = 'envelope': the closed form combines the modes' powers for the I/Q "
                          "receiver only; use beat or a sampled level")


#: the levels that model a nonlinear chirp (``system.chirp_nonlinearity_model``): the sampled chains
NONLINEAR_CHIRP_LEVELS = ("passband", "if", "baseband")


def _nonlinear_chirp(cfg: Any, fidelity: str) -> None:
    """beat, rician and budget synthesise the dechirped tone (its statistics) of a linear chirp."""
    s = cfg.system
    if fidelity not in NONLINEAR_CHIRP_LEVELS and chirp_nonlinearity(s) is not None:
        what = {"beat": "it synthesises the dechirped tone of a linear chirp",
                "rician": "its beat-domain draws and noise profile assume a linear chirp",
                "budget": "the closed form assumes a linear chirp"}.get(fidelity, "it assumes a linear chirp")
        raise ConfigError(f"system.chirp_nonlinearity_model = {s.chirp_nonlinearity_model!r} is invalid for "
                          f"sim.fidelity = {fidelity!r}: {what}; use passband, if or baseband")


#: the AM sidebands of the chirp about a carrier f: f - f_stop .. f - f0 and f + f0 .. f + f_stop
_F_STOP = "f_stop = system.chirp_start_hz + system.chirp_bandwidth_hz"


def _inequality(key: str, value: Any, what: str, lhs: tuple[str, float], op: str, rhs: tuple[str, float],
                where: str) -> None:
    """``lhs op rhs`` (``op``: ``<=`` or ``<``), or a ConfigError for ``key`` giving the inequality, its
    numbers and what its symbols are."""
    ok = lhs[1] <= rhs[1] if op == "<=" else lhs[1] < rhs[1]
    _check(ok, key, value, f"{what}: need {lhs[0]} {op} {rhs[0]}, but {lhs[1]:.6g} {op} {rhs[1]:.6g} Hz fails "
                           f"({where})")


def validate_chain(s: Any, detector: str) -> None:
    """The chirp's AM sidebands through the receiver's filters, in the order the chain meets them.

    The return's field envelope ``1 + a*m(t)`` puts the chirp band ``[f0, f_stop]`` on both sides
    of the IF carrier: ``f_IF -+ [f0, f_stop]``. Both sidebands must lie inside BPF1 (either
    receiver), and the photoreceiver's band must reach into the lower one; for the envelope
    receiver, up-converted by ``f_up``, inside BPF2, which must reject the lower mixing products
    ``|f_up - f|``; LPF1 must pass ``f_stop`` (:func:`validate_system`) and reject the rectifier's
    second harmonic from ``2*(f_up + f_IF) - f_stop``. Each failure names the inequality, its
    numbers and its keys."""
    if is_homodyne(s):
        _check(detector == "iq", "system.if_offset_hz", s.if_offset_hz,
               f"0 (homodyne) needs receiver.detector = 'iq' (a 90-degree optical hybrid gives I and Q at the "
               f"photodiodes), not receiver.detector = {detector!r}: the envelope receiver needs an IF carrier")
        return  # the homodyne band-pass replaces BPF1: validate_homodyne_filter
    f_if, f_stop, f_up = s.if_offset_hz, chirp_stop_hz(s), s.upconversion_hz
    where = f"f_IF = system.if_offset_hz = {f_if:g} Hz, {_F_STOP} = {f_stop:g} Hz"
    _inequality("system.bpf1_low_hz", s.bpf1_low_hz, "the chirp's lower AM sideband must lie inside BPF1",
                ("system.bpf1_low_hz", s.bpf1_low_hz), "<=", ("f_IF - f_stop", f_if - f_stop), where)
    _inequality("system.bpf1_high_hz", s.bpf1_high_hz, "the chirp's upper AM sideband must lie inside BPF1",
                ("f_IF + f_stop", f_if + f_stop), "<=", ("system.bpf1_high_hz", s.bpf1_high_hz), where)
    # the thesis's 800 MHz photoreceiver cuts the upper sideband (700-960 MHz) in part; below f_IF - f_stop it cuts both
    _inequality("system.receiver_bandwidth_hz", s.receiver_bandwidth_hz,
                "the photoreceiver must pass the chirp's lower AM sideband, or part of it (without it no beat "
                "reaches the range window)", ("f_IF - f_stop", f_if - f_stop), "<",
                ("system.receiver_bandwidth_hz", s.receiver_bandwidth_hz), where)
    if detector != "envelope":
        return
    where += f", f_up = system.upconversion_hz = {f_up:g} Hz"
    _inequality("system.bpf2_low_hz", s.bpf2_low_hz, "the up-converted lower AM sideband must lie inside BPF2",
                ("system.bpf2_low_hz", s.bpf2_low_hz), "<=", ("f_up + f_IF - f_stop", f_up + f_if - f_stop), where)
    _inequality("system.bpf2_high_hz", s.bpf2_high_hz, "the up-converted upper AM sideband must lie inside BPF2",
                ("f_up + f_IF + f_stop", f_up + f_if + f_stop), "<=", ("system.bpf2_high_hz", s.bpf2_high_hz), where)
    image = max(abs(f_up - (f_if - f_stop)), abs(f_up - (f_if + f_stop)))
    _inequality("system.bpf2_low_hz", s.bpf2_low_hz, "BPF2 must reject the up-converter's difference products",
                ("max |f_up - (f_IF -+ f_stop)|", image), "<", ("system.bpf2_low_hz", s.bpf2_low_hz), where)
    _inequality("system.lpf1_hz", s.lpf1_hz, "LPF1 must reject the rectifier's second harmonic",
                ("system.lpf1_hz", s.lpf1_hz), "<", ("2*(f_up + f_IF) - f_stop", 2 * (f_up + f_if) - f_stop), where)


def validate_nyquist(cfg: Any) -> None:
    """The stages at ``sim.passband_sample_rate_hz`` hold what they carry (the photoreceiver,
    BPF1, the up-converter and BPF2 are checked in :func:`validate_sim`): the dechirp product
    reaches the content entering it plus ``f_stop`` and must lie below the Nyquist frequency
    (it is computed at that rate when ``sim.decimate_dechirp=false``, and the decimated rate is a
    divisor of it; the beat level's deterministic tone uses the same rate); the rectifier's second
    harmonic ``2*(f_up + f_IF) -+ f_stop`` folds about the rate and must stay above LPF1."""
    from torchladar.receiver import dechirp_content_hz  # noqa: PLC0415 - the receiver imports the config

    s, m, detector = cfg.system, cfg.sim, cfg.receiver.detector
    if m.fidelity == "baseband":
        return  # its own rate: validate_sim
    fs, f_stop = m.passband_sample_rate_hz, chirp_stop_hz(s)
    content = dechirp_content_hz(s, detector)
    what = "system.lpf1_hz" if detector == "envelope" else "the IF band's widest offset from system.if_offset_hz"
    _check(fs >= 2 * (content + f_stop), "sim.passband_sample_rate_hz", fs,
           f"the dechirp product reaches {what} + f_stop = {content:g} + {f_stop:g} Hz ({_F_STOP}): need "
           f"sim.passband_sample_rate_hz >= 2*({content + f_stop:g}) = {2 * (content + f_stop):g} Hz")
    if detector != "envelope" or m.fidelity not in ("passband", "if", "auto"):
        return
    band = (2 * (s.upconversion_hz + s.if_offset_hz) - f_stop, 2 * (s.upconversion_hz + s.if_offset_hz) + f_stop)
    fold = lambda f: abs(f - fs * round(f / fs))  # noqa: E731 - the alias of f at rate fs, in [0, fs/2]
    crosses = math.floor(band[0] / fs) != math.floor(band[1] / fs)
    lowest = 0.0 if crosses else min(fold(band[0]), fold(band[1]))
    _check(lowest > s.lpf1_hz, "sim.passband_sample_rate_hz", fs,
           f"the rectifier's second harmonic 2*(system.upconversion_hz + system.if_offset_hz) -+ f_stop = "
           f"{band[0]:g} .. {band[1]:g} Hz aliases down to {lowest:g} Hz at this rate: need it above "
           f"system.lpf1_hz = {s.lpf1_hz:g} Hz")


def validate_scene(sc: Any, s: Any) -> None:
    _positive(sc, "scene", "range_m")
    _non_negative(sc, "scene", "gate_m")  # 0: the reference chirp at transmit time (a short range)
    _fraction(sc, "scene", "reflectivity")
    _non_negative(sc, "scene", "extinction_per_m")
    r0 = getattr(sc, "fried_parameter_m", None)
    _check(r0 is None or (isinstance(r0, (int, float)) and math.isfinite(r0) and r0 > 0), "scene.fried_parameter_m",
           r0, "must be null (no turbulence) or a coherence length > 0 m")
    if sc.input_power_dbm is not None:
        v = sc.input_power_dbm
        _check(isinstance(v, (int, float)) and math.isfinite(v) and v <= 60, "scene.input_power_dbm",
               v, "must be a finite power in dBm (<= 60 dBm), or null for the link budget's value")
    if s is not None and not getattr(sc, "targets", None):  # scene.targets replace the one target
        _in_beat_window(sc.range_m, "scene.range_m", sc.gate_m, s)
        if sc.input_power_dbm is None:
            _small_aperture(sc.range_m, "scene.range_m", s)
    for i, target in enumerate(getattr(sc, "targets", None) or []):
        key = f"scene.targets[{i}]"
        r = target.range_m
        _check(isinstance(r, (int, float)) and math.isfinite(r) and r > 0, f"{key}.range_m", r, "must be a range > 0 m")
        v = target.input_power_dbm
        _check(v is None or (isinstance(v, (int, float)) and math.isfinite(v) and v <= 60), f"{key}.input_power_dbm",
               v, "must be a finite power in dBm (<= 60 dBm), or null for the link budget's value")
        _check(0 <= target.reflectivity <= 1, f"{key}.reflectivity", target.reflectivity, "must be in [0, 1]")
        _check(math.isfinite(target.phase_rad), f"{key}.phase_rad", target.phase_rad, "must be finite")
        _target_motion(target, key)
        if s is not None:
            _in_beat_window(r, f"{key}.range_m", sc.gate_m, s)
            if v is None:
                _small_aperture(r, f"{key}.range_m", s)


def _target_motion(target: Any, key: str) -> None:
    """A point target's own ``velocity_m_s`` (finite, ``|v| < c/100``) and ``model`` (one of
    :data:`~torchladar.impairments.TARGET_MODELS`)."""
    from torchladar.impairments import TARGET_MODELS  # noqa: PLC0415

    v = getattr(target, "velocity_m_s", 0.0)
    _check(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
           and abs(v) < SPEED_OF_LIGHT_M_S / 100, f"{key}.velocity_m_s", v,
           "must be a finite line-of-sight velocity [m/s], |v| < c/100 (positive away from the transceiver)")
    m = getattr(target, "model", "none")
    _check(m in TARGET_MODELS, f"{key}.model", m, one_of(m, TARGET_MODELS))


#: the largest aperture radius over range for the link equation's power: its Lambertian fraction
#: ``A_ap/(pi*R**2) = (a/R)**2`` is the exact on-axis ``a**2/(a**2 + R**2)`` to ``(a/R)**2``, 1 %
MAX_APERTURE_RADIUS_OVER_RANGE = 0.1


def _small_aperture(range_m: float, key: str, s: Any) -> None:
    """The link equation (eq. 3-2) assumes that the aperture subtends a small angle from the target
    at ``range_m`` (``key``) (:data:`MAX_APERTURE_RADIUS_OVER_RANGE`); beyond it, its P_r grows as
    D**2 without bound, past the power the target scatters."""
    ratio = s.aperture_diameter_m / 2 / range_m
    _check(ratio <= MAX_APERTURE_RADIUS_OVER_RANGE, "system.aperture_diameter_m", s.aperture_diameter_m,
           f"gives a radius {ratio:.3g} times {key} = {range_m:g} m: the link equation's received power "
           f"(eq. 3-2, the Lambertian fraction A_ap/(pi*R^2)) holds for a small angle only, a radius of at most "
           f"{MAX_APERTURE_RADIUS_OVER_RANGE:g} of the range (1 %); set scene.input_power_dbm (or the "
           "target's) to the power received, or a smaller aperture")


def _in_beat_window(range_m: float, key: str, gate_m: float, s: Any) -> None:
    """A target's beat frequency inside the gate's range window, two bins clear of each edge."""
    from torchladar.constants import SPEED_OF_LIGHT_M_S as c

    k = chirp_rate_hz_s(s)
    beat = 2 * k * (range_m - gate_m) / c
    lo, hi = 2.0 / window_length_s(s), s.lpf2_hz - 2.0 / window_length_s(s)
    window = (gate_m + c * lo / (2 * k), gate_m + c * hi / (2 * k))
    _check(lo <= beat <= hi, key, range_m,
           f"must lie inside the gate's beat window: with scene.gate_m = {gate_m:g} the beat "
           f"frequency {beat:g} Hz must be in [{lo:g}, {hi:g}] Hz, i.e. range in "
           f"[{window[0]:.6g}, {window[1]:.6g}] m")


#: the levels that model several targets (their fields add): the sampled chains, rician (the
#: Rician mean of the summed envelope, the pilot of the exact chain with every target), and beat
#: for the linear I/Q receiver (a sum of tones); the envelope detector mixes targets with each
#: other, which beat's linearised envelope and the budget's one-tone closed form do not
MULTI_TARGET_LEVELS = ("passband", "if", "baseband", "rician", "auto")


def scene_targets(cfg: Any) -> int:
    """The number of point targets of the configured scene (``scene.targets``; 1 without)."""
    return len(getattr(cfg.scene, "targets", None) or []) or 1


def per_target_keys(cfg: Any) -> list[str]:
    """The per-target motion and model keys set in ``scene.targets`` (``scene.targets[k].velocity_m_s``
    non-zero, ``scene.targets[k].model`` not none)."""
    keys = []
    for k, t in enumerate(getattr(cfg.scene, "targets", None) or []):
        if getattr(t, "velocity_m_s", 0.0) != 0:
            keys.append(f"scene.targets[{k}].velocity_m_s")
        if getattr(t, "model", "none") != "none":
            keys.append(f"scene.targets[{k}].model")
    return keys


#: the levels that cannot give a target its own Doppler or target model at either receiver: the rician
#: level's one-target noise profile and the budget's closed form (beat refuses them for the envelope
#: receiver only, in :func:`validate_target_motion`: its linearised envelope keeps only |g|)
PER_TARGET_REFUSED = ("rician", "budget")


def validate_target_motion(cfg: Any, fidelity: str, targets: int) -> None:
    """What the per-target keys (``scene.targets[k].velocity_m_s``, ``.model``) need: a level that
    models them (passband, if, baseband; beat with the I/Q receiver), a single-mode receiver for a
    target model, and no global key of the same kind beside them."""
    keys = per_target_keys(cfg)
    if not keys:
        return
    det = cfg.receiver.detector
    if fidelity in PER_TARGET_REFUSED or (fidelity == "beat" and det == "envelope"):
        raise ConfigError(f"{', '.join(keys[:3])} (a target's own Doppler or target model) is invalid for "
                          f"sim.fidelity = {fidelity!r} with receiver.detector = {det!r}: use passband, if or baseband"
                          + (" (or beat)" if det == "iq" else ""))
    from torchladar.impairments import receiver_modes  # noqa: PLC0415

    models = [k for k in keys if k.endswith(".model")]
    if models and receiver_modes(cfg.system) > 1:
        raise ConfigError(f"{models[0]} with system.receiver_modes = {receiver_modes(cfg.system)} is not supported: "
                          "the modes' target models follow impairments.target (docs/physics.md, section 9)")
    imp = getattr(cfg, "impairments", None)
    if imp is None:
        return
    velocities = [k for k in keys if k.endswith(".velocity_m_s")]
    if models and imp.target != "none":
        raise ConfigError(f"{models[0]} and impairments.target = {imp.target!r} are both set: give each target its "
                          "own model in scene.targets (impairments.target = none)")
    if velocities and imp.target_velocity_m_s != 0:
        raise ConfigError(f"{velocities[0]} and impairments.target_velocity_m_s = {imp.target_velocity_m_s:g} are "
                          "both set: give each target its own velocity in scene.targets "
                          "(impairments.target_velocity_m_s = 0; the platform's velocity is common to all)")


def validate_targets(cfg: Any, fidelity: str, targets: int) -> None:
    """What several point targets need of the level and the options; the per-target keys
    (:func:`validate_target_motion`) at any count."""
    validate_target_motion(cfg, fidelity, targets)
    if targets < 2:
        return
    det = cfg.receiver.detector
    if fidelity not in MULTI_TARGET_LEVELS and not (fidelity == "beat" and det == "iq"):
        raise ConfigError(f"scene.targets ({targets} targets) is invalid for sim.fidelity = {fidelity!r} with "
                          f"receiver.detector = {det!r}: "
                          + ("use passband, if, baseband or beat (the I/Q receiver is linear, its targets' tones add)"
                             if det == "iq" else "use passband, if, baseband or rician (the envelope detector mixes "
                             "the targets with each other, which the linearised beat level and the closed form do not "
                             "model)"))
    imp = getattr(cfg, "impairments", None)
    if imp is None:
        return
    if imp.target != "none":
        raise ConfigError(f"scene.targets ({targets} targets) with impairments.target = {imp.target!r} is not "
                          "supported: give each target its own model, scene.targets[k].model (its Rician K and "
                          "speckle correlation from impairments.rician_k, impairments.speckle_correlation)")
    if imp.target_velocity_m_s != 0:
        raise ConfigError(f"scene.targets ({targets} targets) with impairments.target_velocity_m_s = "
                          f"{imp.target_velocity_m_s:g} is not supported: give each target its own velocity, "
                          "scene.targets[k].velocity_m_s (impairments.platform_velocity_m_s is common to all)")
    own = len(getattr(cfg.scene, "targets", None) or []) == targets  # the targets of scene.targets
    if imp.platform_velocity_m_s != 0 and not own:
        raise ConfigError(f"{targets} targets drawn outside scene.targets with impairments.platform_velocity_m_s = "
                          f"{imp.platform_velocity_m_s:g} are not supported: the per-target Doppler is scene.targets'")


def validate_receiver(r: Any) -> None:
    _choice(r, "receiver", "detector", ("envelope", "iq"))
    if hasattr(r, "balanced"):
        _check(isinstance(r.balanced, bool), "receiver.balanced", r.balanced, "must be true or false")
    if hasattr(r, "cmrr_db"):
        v = r.cmrr_db
        _check(isinstance(v, (int, float)) and not isinstance(v, bool) and CMRR_DB[0] <= v <= CMRR_DB[1],
               "receiver.cmrr_db", v, f"must be a common-mode rejection in [{CMRR_DB[0]:g}, {CMRR_DB[1]:g}] dB "
               "(0: none; a balanced receiver: 20 to 40 dB)")
    _check_estimator(r.estimator)
    _check(isinstance(r.detection_pfa, (int, float)) and 0 < r.detection_pfa < 1,
           "receiver.detection_pfa", r.detection_pfa, "must be in (0, 1)")
    if getattr(r, "cfar", None) is not None:
        validate_cfar(r.cfar)
    validate_window(r)
    if hasattr(r, "integration"):
        _choice(r, "receiver", "integration", ("coherent", "noncoherent"))
        _check(r.integration == "coherent" or r.estimator == "parabolic", "receiver.integration", r.integration,
               f"noncoherent integration keeps only |Y|, so it needs receiver.estimator = parabolic (got "
               f"{r.estimator!r}: candan, quinn and zoom interpolate the complex bins)")


def validate_window(r: Any) -> None:
    """``receiver.window`` (:mod:`torchladar.windows`), the Taylor window's ``taylor_nbar`` and
    ``taylor_sll_db``, and the estimator it needs: ``quinn``'s correction is the rectangular
    window's, so it is refused with any other."""
    from torchladar.windows import WINDOWS  # noqa: PLC0415

    if not hasattr(r, "window"):
        return
    _choice(r, "receiver", "window", WINDOWS)
    nbar, sll = getattr(r, "taylor_nbar", 4), getattr(r, "taylor_sll_db", 30.0)
    _check(isinstance(nbar, int) and not isinstance(nbar, bool) and 2 <= nbar <= 64, "receiver.taylor_nbar", nbar,
           "must be an integer in [2, 64] (the Taylor window's nearly equal sidelobes)")
    _check(isinstance(sll, (int, float)) and not isinstance(sll, bool) and 13.0 <= sll <= 120.0,
           "receiver.taylor_sll_db", sll, "must be a sidelobe level in [13, 120] dB below the peak")
    _check(r.window == "rect" or r.estimator != "quinn", "receiver.estimator", r.estimator,
           f"quinn's correction assumes the rectangular window, and receiver.window = {r.window!r}: use candan "
           "(inverted for the window), parabolic or zoom")
    c = getattr(r, "cfar", None)
    if r.window == "rect" or c is None or c.method == "none":
        return
    from torchladar.windows import range_window  # noqa: PLC0415

    reach = 2 * range_window(r).half_width
    _check(c.method == "ca", "receiver.cfar.method", c.method,
           f"the ordered statistic's factor assumes independent cells, and receiver.window = {r.window!r} "
           "correlates neighbouring bins: use ca (its factor is computed for the window)")
    _check(c.guard >= reach, "receiver.cfar.guard", c.guard,
           f"must be at least {reach} with receiver.window = {r.window!r}: the window correlates bins up to {reach} "
           "apart, and the cell under test must be independent of its training cells")


#: the ADC resolutions ``receiver.adc_bits`` accepts
ADC_BITS = (1, 24)
#: the most samples per pulse ``receiver.adc_rate_hz`` may give
ADC_MAX_SAMPLES = 10**7
#: the levels that model an ADC (``receiver.adc_bits``): the sampled chains quantise the LPF2 output,
#: the closed form adds the quantisation noise q^2/12 (docs/physics.md, section 7)
ADC_LEVELS = ("passband", "if", "baseband", "budget")


def validate_adc(r: Any, s: Any) -> None:
    """``receiver.adc_bits``, ``receiver.adc_full_scale_a`` and ``receiver.adc_rate_hz`` (docs/physics.md,
    section 7): the rate must hold the range window's K bins below its Nyquist frequency, ``rate*T >= 2K + 1``."""
    if not hasattr(r, "adc_bits"):
        return
    bits = r.adc_bits
    _check(bits is None or (isinstance(bits, int) and not isinstance(bits, bool) and ADC_BITS[0] <= bits <= ADC_BITS[1]),
           "receiver.adc_bits", bits, f"must be null (an ideal receiver, no ADC) or an integer in "
           f"[{ADC_BITS[0]}, {ADC_BITS[1]}] bits")
    fs = r.adc_full_scale_a
    _check(isinstance(fs, (int, float)) and not isinstance(fs, bool) and math.isfinite(fs) and fs > 0,
           "receiver.adc_full_scale_a", fs, "must be a full-scale amplitude > 0 [A, the dechirped signal's units]")
    rate = r.adc_rate_hz
    k = int(math.floor(s.lpf2_hz * s.pulse_length_s + 1e-9))
    need = (2 * k + 1) / s.pulse_length_s
    _check(rate is None or (isinstance(rate, (int, float)) and not isinstance(rate, bool) and math.isfinite(rate)
                            and 2 * k + 1 <= round(rate * s.pulse_length_s) <= ADC_MAX_SAMPLES),
           "receiver.adc_rate_hz", rate, f"must be null (the beat rate (2K+2)/T = {(2 * k + 2) / s.pulse_length_s:g} Hz) "
           f"or a rate >= (2K+1)/T = {need:g} Hz (2*system.lpf2_hz = {2 * s.lpf2_hz:g} Hz and the Nyquist bin past "
           f"the range window's K = {k} bins), and at most {ADC_MAX_SAMPLES:g} samples per pulse, "
           f"{ADC_MAX_SAMPLES / s.pulse_length_s:g} Hz")


def _adc(cfg: Any, fidelity: str) -> None:
    """beat and rician draw the beat's noise folded over the pulses (beat) or its statistics (rician):
    they have no per-pulse samples to quantise."""
    bits = getattr(cfg.receiver, "adc_bits", None)
    if bits is not None and fidelity not in ADC_LEVELS:
        what = {"beat": "it draws the range window's noise (the pulses folded into one draw), not the ADC's "
                        "per-pulse samples",
                "rician": "its beat-domain draws and noise profile have no ADC samples"}.get(fidelity, "")
        raise ConfigError(f"receiver.adc_bits = {bits!r} is invalid for sim.fidelity = {fidelity!r}: {what}; use "
                          f"{', '.join(ADC_LEVELS[:-1])} (the samples quantised) or budget (q^2/12 added)")


#: the levels with per-pulse range spectra (the ``presum_fft`` tap) for ``receiver.cfar.doppler``
DOPPLER_CFAR_LEVELS = ("passband", "if", "baseband", "beat")


def _doppler_cfar(cfg: Any, fidelity: str) -> None:
    """``receiver.cfar.doppler``: the I/Q receiver (the envelope's ``|.|`` discards the carrier
    phase across the pulses), a level with per-pulse spectra, and enough pulses per direction for
    the Doppler training rectangle."""
    if not doppler_cfar(cfg):
        return
    c, det = cfg.receiver.cfar, cfg.receiver.detector
    _check(det == "iq", "receiver.detector", det, "receiver.cfar.doppler = true needs the I/Q receiver: the "
           "envelope detector discards the carrier phase from pulse to pulse, so its map has no Doppler")
    _check(fidelity in DOPPLER_CFAR_LEVELS, "sim.fidelity", fidelity, "receiver.cfar.doppler = true needs "
           f"per-pulse range spectra: use {', '.join(DOPPLER_CFAR_LEVELS)}")
    window = getattr(cfg.receiver, "window", "rect")
    _check(window == "rect", "receiver.window", window, "receiver.cfar.doppler = true maps the per-pulse spectra, "
           "which are taken before the range window (the presum_fft tap): use receiver.window = rect with it")
    modes = getattr(cfg.system, "receiver_modes", 1)
    _check(modes == 1, "system.receiver_modes", modes, "receiver.cfar.doppler = true maps one mode's per-pulse "
           "spectra: use system.receiver_modes = 1 with it")
    pulses = cfg.sim.pulses // (2 if cfg.system.chirp_direction == "up_down" else 1)
    need = max(2, 2 * (c.doppler_train + c.doppler_guard) + 1)
    _check(pulses >= need, "sim.pulses", cfg.sim.pulses, f"receiver.cfar.doppler = true maps each chirp "
           f"direction's pulses ({pulses}): it needs at least max(2, 2*(doppler_train + doppler_guard) + 1) = "
           f"{need} (or lower receiver.cfar.doppler_train)")


def validate_cfar(c: Any, window_bins: int | None = None) -> None:
    """``receiver.cfar``: the method, the design Pfa, the cells, and (given the range window's
    bins) that the window holds the training and guard cells."""
    from torchladar.cfar import METHODS  # noqa: PLC0415

    _check(c.method in METHODS, "receiver.cfar.method", c.method, one_of(c.method, METHODS))
    _check(isinstance(c.pfa, (int, float)) and 0 < c.pfa < 1, "receiver.cfar.pfa", c.pfa, "must be in (0, 1)")
    _check(isinstance(c.train, int) and c.train >= 1, "receiver.cfar.train", c.train, "must be an integer >= 1")
    _check(isinstance(c.guard, int) and c.guard >= 0, "receiver.cfar.guard", c.guard, "must be an integer >= 0")
    if getattr(c, "doppler", False) is True:  # the map's training cells (torchladar.range_doppler.rd_os_cells)
        gd, td = getattr(c, "doppler_guard", 1), getattr(c, "doppler_train", 4)
        cells, what = (2 * gd + 1) * 2 * c.train + 2 * td * (2 * (c.guard + c.train) + 1), "the map's training cells"
    else:
        cells, what = 2 * c.train, "2*train"
    _check(c.rank is None or (isinstance(c.rank, int) and 1 <= c.rank <= cells), "receiver.cfar.rank", c.rank,
           f"must be null or an integer in [1, {what} = {cells}]")
    _check(isinstance(c.match_bins, (int, float)) and 0 <= c.match_bins <= 8, "receiver.cfar.match_bins",
           c.match_bins, "must be in [0, 8] bins")
    ov = getattr(c, "oversample", 1)
    _check(isinstance(ov, int) and 1 <= ov <= 16, "receiver.cfar.oversample", ov, "must be an integer in 1..16")
    dop = getattr(c, "doppler", False)
    _check(isinstance(dop, bool), "receiver.cfar.doppler", dop, "must be true or false")
    for key in ("doppler_train", "doppler_guard"):
        v = getattr(c, key, 0)
        _check(isinstance(v, int) and not isinstance(v, bool) and v >= 0, f"receiver.cfar.{key}", v,
               "must be an integer >= 0")
    if dop and c.method != "none":
        _check(ov == 1, "receiver.cfar.oversample", ov, "receiver.cfar.doppler = true searches the map's "
               "range bins: use 1")
    if window_bins is not None and c.method != "none":
        need = 2 * (c.train + c.guard) + 1
        _check(window_bins >= need, "receiver.cfar.train", c.train,
               f"the range window has {window_bins} bins, fewer than 2*(train + guard) + 1 = {need}")


def _check_estimator(est: Any) -> None:
    """A name of :data:`~torchladar.estimation.ESTIMATORS`, or a ``{_target_: ...}`` node that
    Hydra instantiates to a callable."""
    if isinstance(est, str):
        _check(est in ESTIMATORS, "receiver.estimator", est,
               one_of(est, ESTIMATORS, tail=", or a {_target_: ...} node of your own estimator"))
        return
    target = est.get("_target_") if hasattr(est, "get") else None
    _check(isinstance(target, str), "receiver.estimator", est,
           f"must be one of {', '.join(ESTIMATORS)}, or a node with a _target_ (your estimator's class)")
    try:
        made = resolve_estimator(est)
    except Exception as err:  # noqa: BLE001 - reported with the key
        raise ConfigError(f"receiver.estimator = {target!r} cannot be built: {type(err).__name__}: {err}") from err
    _check(callable(made), "receiver.estimator", target,
           "must build a callable estimator(spectrum, dft_length) -> (peak bin, sub-bin offset)")


def validate_objective(keys: Any, target: Any) -> None:
    """``sim.objective``: null, a results key, or a list of them (:mod:`torchladar.objective`);
    ``sim.objective_target`` only with a single key."""
    if keys is None:
        _check(target is None, "sim.objective_target", target, "needs a sim.objective (it is null)")
        return
    many = not isinstance(keys, str)
    names = [keys] if not many else list(keys) if hasattr(keys, "__iter__") else [keys]
    for k in names:
        _check(isinstance(k, str) and re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*", k) is not None,
               "sim.objective", k, "must be a results key (output_snr_db, simulation.detection_probability, "
               "budget.snr_final_db, config.system.lo_power_w, ...) or a list of them")
    _check(not many or len(names) >= 1, "sim.objective", keys, "must name at least one results key")
    _check(target is None or not many, "sim.objective_target", target,
           "applies to a single sim.objective, not a list of them")


#: the most samples a pulse may have at a level's sample rate (an FFT of 2**31 complex64 samples is 16 GB)
MAX_PULSE_SAMPLES = 2**31
#: the levels that take the passband chain's dechirp rate from ``sim.passband_sample_rate_hz`` (the beat tone's DFT)
TONE_RATE_LEVELS = ("beat", "budget", "rician")
#: the bytes per sample of the rician level's float64 mean, computed once per scene at the baseband rate
#: (the complex envelope, its spectrum, |s|**2 and the Rician mean, and the receiver stages' copies)
RICIAN_MEAN_BYTES_PER_SAMPLE = 64


def _pulse_samples(key: str, fs: float, s: Any, why: str) -> float:
    """The samples of one pulse at ``fs``, refused beyond :data:`MAX_PULSE_SAMPLES`."""
    n = window_length_s(s) * fs
    _check(n <= MAX_PULSE_SAMPLES, key, fs, f"gives {n:.3g} samples per pulse, more than {MAX_PULSE_SAMPLES:.3g}: {why}")
    return n


def validate_sim(m: Any, s: Any) -> None:
    _choice(m, "sim", "fidelity", ("passband", "if", "baseband", "beat", "rician", "budget", "auto"))
    pilot = getattr(m, "pilot_pulses", None)
    _check(pilot is None or (isinstance(pilot, int) and 2 <= pilot <= 65536), "sim.pilot_pulses", pilot,
           "must be null (the closed-form noise profile) or an integer in [2, 65536] (a pilot of that many pulses)")
    _positive(m, "sim", "tolerance_db", "baseband_sample_rate_hz")
    _choice(m, "sim", "dtype", ("float32", "float64"))
    _choice(m, "sim", "device", ("cpu", "cuda", "auto"))
    for n in ("trials", "pulses"):
        v = getattr(m, n)
        _check(isinstance(v, int) and v >= 1, f"sim.{n}", v, "must be an integer >= 1")
    _positive(m, "sim", "max_memory_gb", "passband_carrier_hz", "passband_sample_rate_hz")
    limit = getattr(m, "max_runtime_s", None)
    _check(limit is None or (isinstance(limit, (int, float)) and not isinstance(limit, bool) and limit > 0),
           "sim.max_runtime_s", limit, "must be null (no limit) or a run time > 0 s")
    validate_seed(m)
    validate_objective(getattr(m, "objective", None), getattr(m, "objective_target", None))
    from torchladar.receiver import TAP_NAMES  # noqa: PLC0415

    for t in m.taps:
        _check(t in TAP_NAMES, "sim.taps", t, one_of(t, TAP_NAMES, "each tap must be one of"))
    if s is not None:
        validate_sample_rates(m, s)


def validate_sample_rates(m: Any, s: Any) -> None:
    """The sample rates of the levels that use them: whole samples per pulse, at most
    :data:`MAX_PULSE_SAMPLES`, above the chain's bands, and one pulse within ``sim.max_memory_gb``."""
    if m.fidelity in TONE_RATE_LEVELS:
        _pulse_samples("sim.passband_sample_rate_hz", m.passband_sample_rate_hz, s,
                       f"{m.fidelity} computes its tone at the rate the passband chain dechirps at")
    if m.fidelity in ("baseband", "rician", "auto"):
        fs = m.baseband_sample_rate_hz
        n = _pulse_samples("sim.baseband_sample_rate_hz", fs, s, "the baseband chain samples the pulse at this rate")
        _check(abs(n - round(n)) < 1e-6 * n, "sim.baseband_sample_rate_hz", fs,
               f"must give a whole number of samples per pulse (T*fs = {n:g})")
        need = s.lpf1_hz + s.chirp_start_hz + s.chirp_bandwidth_hz + s.lpf2_hz
        _check(fs > need, "sim.baseband_sample_rate_hz", fs,
               f"must exceed LPF1 + chirp stop + LPF2 = {need:g} Hz so the dechirp does not alias "
               "into the range window")
        if is_homodyne(s):  # I + jQ over -f_top .. f_top
            band = 2 * min(s.homodyne_filter_high_hz, s.receiver_bandwidth_hz)
        else:
            band = min(s.bpf1_high_hz, s.receiver_bandwidth_hz) - s.bpf1_low_hz
        _check(fs >= band, "sim.baseband_sample_rate_hz", fs,
               f"must hold the IF band ({band:g} Hz wide) as a complex envelope")
    if m.fidelity in ("passband", "if", "auto"):
        fs, fc = m.passband_sample_rate_hz, m.passband_carrier_hz
        nyq = fs / 2
        _check(fc > s.if_offset_hz + s.receiver_bandwidth_hz, "sim.passband_carrier_hz", fc,
               f"must exceed system.if_offset_hz + system.receiver_bandwidth_hz = "
               f"{s.if_offset_hz + s.receiver_bandwidth_hz:g} Hz so the LO stays at a positive frequency "
               "and the optical-frequency terms fall outside the photoreceiver band")
        _check(2 * fc + s.chirp_start_hz + s.chirp_bandwidth_hz < fs - s.receiver_bandwidth_hz,
               "sim.passband_sample_rate_hz", fs,
               f"too low for the stand-in carrier {fc:g} Hz: the double-frequency terms (up to "
               f"{2 * fc + s.chirp_start_hz + s.chirp_bandwidth_hz:g} Hz) would alias into the "
               f"photoreceiver band; need > {2 * fc + s.chirp_start_hz + s.chirp_bandwidth_hz + s.receiver_bandwidth_hz:g} Hz")
        for key in ("bpf1_high_hz", "bpf2_high_hz", "receiver_bandwidth_hz", "upconversion_hz"):
            v = getattr(s, key)
            _check(v < nyq, f"system.{key}", v,
                   f"must be below the Nyquist frequency sim.passband_sample_rate_hz/2 = {nyq:g} Hz")
        n = round(_pulse_samples("sim.passband_sample_rate_hz", fs, s, "the passband chain samples the pulse at this rate"))
        one_pulse_gb = 24 * n / 2**30  # a few float64/complex64 copies of one pulse
        _check(m.max_memory_gb >= one_pulse_gb, "sim.max_memory_gb", m.max_memory_gb,
               f"too small for one pulse of {n} samples: need at least {one_pulse_gb:.3f} GB")


def validate_budget(b: Any) -> None:
    _positive(b, "budget", "aperture_constant", "coherent_factor")
    _choice(b, "budget", "solid_angle", ("cone", "theta_squared"))
    for n in ("incoherent_shot_current_a", "coherent_shot_current_a", "electron_charge_c"):
        v = getattr(b, n)
        _check(v is None or (isinstance(v, (int, float)) and v > 0), f"budget.{n}", v,
               "must be null or a number > 0")


def validate_keys(cfg: Any) -> None:
    """Reject keys the schemas do not define.

    Hydra's ``+key=value`` override force-adds a key even to a typed node, so a misspelt
    ``+system.lo_pwer_w=1`` composes without error and would otherwise be silently ignored.
    """
    nodes = [("", cfg, Config)] + [(k, getattr(cfg, k), t) for k, t in get_type_hints(Config).items()]
    for prefix, node, schema in nodes:
        if not hasattr(node, "keys"):  # a dataclass instance cannot hold extra keys
            continue
        known = [f.name for f in fields(schema)]
        for key in (k for k in node.keys() if k not in known):
            hint = difflib.get_close_matches(key, known, n=1)
            _check(False, f"{prefix}.{key}" if prefix else key, node[key],
                   f"unknown key (not in {schema.__name__})" + (f"; did you mean {hint[0]!r}?" if hint else ""))


EXPERIMENT_NAMES = ("none", "batch_sweep", "noise_tables", "lo_snr", "integration", "mdp_modulation", "mdp_nep", "mdp_lo",
                    "range_accuracy", "impairments", "roc", "range_doppler", "lo_rin", "chirp_nonlinearity",
                    "adc", "homodyne", "multimode", "scan", "fmcw", "excess_pulse")
IMPAIRMENT_SWEEPS = ("speckle", "phase_noise", "doppler", "turbulence")


BATCH_KEYS = ("input_power_dbm", "lo_power_w", "nep_w_rthz", "modulation_index")


#: the lists an experiment makes its rows from, of which at least one must have an entry
EXPERIMENT_ROWS = {"excess_pulse": ("ranges_m",), "adc": ("adc_bits", "adc_loadings"),
                   "batch_sweep": tuple(f"batch.{k}" for k in BATCH_KEYS)}


_HEIGHT_MAP_HELP = ("must be null (the built-in scene) or the path of a .npy array of heights [m]: no file {} (a "
                    "relative path is from the directory the run starts in; python -c \"import numpy; "
                    "numpy.save('heights.npy', numpy.zeros((64, 64)))\" makes a flat one)")


def validate_experiment(e: Any) -> None:
    _choice(e, "experiment", "name", EXPERIMENT_NAMES)
    if e.name in EXPERIMENT_ROWS:
        keys = EXPERIMENT_ROWS[e.name]
        lists = [e.batch[k.split(".", 1)[1]] if k.startswith("batch.") else getattr(e, k) for k in keys]
        _check(any(len(v) for v in lists), f"experiment.{keys[0]}", list(lists[0]),
               f"experiment={e.name} needs at least one value in " + " or ".join(f"experiment.{k}" for k in keys))
    if e.name == "scan":
        _check(isinstance(e.scan_pixels, int) and 2 <= e.scan_pixels <= 1024, "experiment.scan_pixels",
               e.scan_pixels, "must be an integer in 2..1024")
        _check(isinstance(e.footprint_samples, int) and 1 <= e.footprint_samples <= 256,
               "experiment.footprint_samples", e.footprint_samples, "must be an integer in 1..256")
        _check(e.extent_m is None or (math.isfinite(e.extent_m) and e.extent_m > 0), "experiment.extent_m",
               e.extent_m, "must be null (pixels x footprint) or a length > 0 m")
        _check(e.height_map is None or os.path.isfile(e.height_map), "experiment.height_map", e.height_map,
               _HEIGHT_MAP_HELP.format(os.path.abspath(str(e.height_map))))
    for r in e.receivers:
        _check(r in ("envelope", "iq"), "experiment.receivers", r, "each must be envelope or iq")
    for est in e.estimators:
        _check(est in ESTIMATORS, "experiment.estimators", est, one_of(est, ESTIMATORS, "each must be one of"))
    _check(0 < e.pd_target < 1, "experiment.pd_target", e.pd_target, "must be in (0, 1)")
    _check(isinstance(e.trials_per_point, int) and e.trials_per_point >= 1, "experiment.trials_per_point",
           e.trials_per_point, "must be an integer >= 1")
    _check(len(e.search_dbm) == 2 and e.search_dbm[0] < e.search_dbm[1], "experiment.search_dbm",
           list(e.search_dbm), "must be [low, high] dBm with low < high")
    for key in ("lo_powers_w", "modulation_indices", "neps_w_rthz"):
        for v in getattr(e, key):
            _check(v > 0, f"experiment.{key}", v, "each must be > 0")
    for v in e.modulation_indices:
        _check(v <= 1, "experiment.modulation_indices", v, "each must be in (0, 1]")
    allowed = {"lo_power_w": (lambda v: v > 0, "each must be > 0 W, as system.lo_power_w"),
               "nep_w_rthz": (lambda v: v >= 0, "each must be >= 0, as system.nep_w_rthz"),
               "modulation_index": (lambda v: 0 < v <= 1, "each must be in (0, 1], as system.modulation_index")}
    for key, (ok, text) in allowed.items():
        for v in e.batch[key]:
            _check(ok(v), f"experiment.batch.{key}", v, text)
    for v in e.pulses_list:
        _check(v >= 1, "experiment.pulses_list", v, "each must be an integer >= 1")
    for t in getattr(e, "targets", []):
        _check(t in ("none", "speckle"), "experiment.targets", t, "each must be none (steady) or speckle")
    for m in getattr(e, "receiver_modes", []):
        _check(isinstance(m, int) and not isinstance(m, bool) and 1 <= m <= 64, "experiment.receiver_modes", m,
               "each must be an integer in [1, 64], as system.receiver_modes")
    for b in getattr(e, "adc_bits", []):
        _check(isinstance(b, int) and not isinstance(b, bool) and ADC_BITS[0] <= b <= ADC_BITS[1], "experiment.adc_bits",
               b, f"each must be an integer in [{ADC_BITS[0]}, {ADC_BITS[1]}] bits")
    for v in getattr(e, "adc_loadings", []):
        _check(math.isfinite(v) and v > 0, "experiment.adc_loadings", v, "each must be a full scale over the rms > 0")
    if hasattr(e, "adc_loading"):
        _check(math.isfinite(e.adc_loading) and e.adc_loading > 0, "experiment.adc_loading", e.adc_loading,
               "must be a full scale over the rms > 0")
    for v in getattr(e, "pfas", []):
        _check(0 < v < 1, "experiment.pfas", v, "each must be a probability in (0, 1)")
    if hasattr(e, "impairment"):
        _choice(e, "experiment", "impairment", IMPAIRMENT_SWEEPS)
        for key in ("ranges_m", "d_over_r0", "linewidths_hz"):
            for v in getattr(e, key):
                _check(v >= 0 and (key != "ranges_m" or v > 0), f"experiment.{key}", v,
                       "each must be > 0" if key == "ranges_m" else "each must be >= 0")


def _doppler_in_band(cfg: Any, key: str, velocity_m_s: float, platform_velocity_m_s: float, range_m: float) -> None:
    """A return's Doppler ``f_D = -2*(v - v_platform)/lambda`` keeps its IF inside the photoreceiver x
    BPF1 band (homodyne: its sidebands inside the homodyne band-pass) and, for the I/Q receiver, its beat
    at ``range_m`` inside the range window (``key``: the velocity named in the error)."""
    s, rcv = cfg.system, cfg.receiver
    rate = velocity_m_s - platform_velocity_m_s
    if rate == 0:
        return
    f_d = -2 * rate / s.wavelength_m
    if is_homodyne(s):  # the sidebands f_D -+ [f_low, f_stop], either sign of f_D
        f_low, f_stop = chirp_band_hz(s)
        room = min(f_low - s.homodyne_filter_low_hz, min(s.homodyne_filter_high_hz, s.receiver_bandwidth_hz) - f_stop)
        _check(abs(f_d) <= room, key, velocity_m_s,
               f"the range rate {rate:g} m/s shifts I + jQ by f_D = {f_d:.4g} Hz: the chirp band's sidebands "
               f"leave the homodyne band-pass (room {room:.4g} Hz)")
    else:
        lo, hi = s.bpf1_low_hz, min(s.bpf1_high_hz, s.receiver_bandwidth_hz)
        _check(lo < s.if_offset_hz + f_d < hi, key, velocity_m_s,
               f"the range rate {rate:g} m/s shifts the IF by f_D = {f_d:.4g} Hz to {s.if_offset_hz + f_d:.4g} Hz, "
               f"outside the photoreceiver x BPF1 band ({lo:g}, {hi:g}) Hz")
    if rcv.detector == "iq":
        k = chirp_rate_hz_s(s)
        beat = 2 * k * (range_m - cfg.scene.gate_m) / SPEED_OF_LIGHT_M_S + f_d
        _check(0 < beat < s.lpf2_hz, key, velocity_m_s,
               f"the I/Q receiver's beat moves by f_D = {f_d:.4g} Hz to {beat:.4g} Hz, outside the range "
               f"window (0, {s.lpf2_hz:g}] Hz (range-Doppler coupling; move scene.gate_m)")


def validate_impairments(i: Any, cfg: Any) -> None:
    """The impairments group, and what each needs of the rest of the configuration."""
    p = "impairments"
    _choice(i, p, "target", ("none", "glint", "speckle", "mixture"))
    _check(isinstance(i.rician_k, (int, float)) and math.isfinite(i.rician_k) and i.rician_k >= 0,
           "impairments.rician_k", i.rician_k, "must be a finite glint/speckle power ratio K >= 0")
    _check(isinstance(i.speckle_correlation, (int, float)) and 0 <= i.speckle_correlation <= 1,
           "impairments.speckle_correlation", i.speckle_correlation,
           "must be in [0, 1] (0: independent pulses, 1: frozen speckle)")
    _non_negative(i, p, "laser_linewidth_hz")
    _check(isinstance(i.phase_noise_grid, int) and 16 <= i.phase_noise_grid <= 2**22, "impairments.phase_noise_grid",
           i.phase_noise_grid, "must be an integer in [16, 4194304]")
    for n in ("target_velocity_m_s", "platform_velocity_m_s"):
        v = getattr(i, n)
        _check(isinstance(v, (int, float)) and math.isfinite(v) and abs(v) < SPEED_OF_LIGHT_M_S / 100, f"{p}.{n}", v,
               "must be a finite line-of-sight velocity, |v| < c/100")
    s, sim, rcv = cfg.system, cfg.sim, cfg.receiver
    targets = list(getattr(cfg.scene, "targets", None) or [])
    if not targets:
        _doppler_in_band(cfg, "impairments.target_velocity_m_s", i.target_velocity_m_s, i.platform_velocity_m_s,
                         cfg.scene.range_m)
    for k, target in enumerate(targets):  # each target's own Doppler (the global velocity on every one)
        velocity = getattr(target, "velocity_m_s", 0.0) + i.target_velocity_m_s
        key = f"scene.targets[{k}].velocity_m_s" if getattr(target, "velocity_m_s", 0.0) else "impairments.target_velocity_m_s"
        _doppler_in_band(cfg, key, velocity, i.platform_velocity_m_s, target.range_m)
    fading = i.target in ("speckle", "mixture") or any(getattr(t, "model", "none") in ("speckle", "mixture")
                                                       for t in targets)
    noncoherent = getattr(rcv, "integration", "coherent") == "noncoherent"
    if sim.fidelity == "auto":
        why = [w for w, on in (("a fading target (impairments.target or scene.targets[*].model)", fading),
                               ("laser phase noise (impairments.laser_linewidth_hz)", i.laser_linewidth_hz > 0),
                               ("non-coherent integration (receiver.integration)", noncoherent)) if on]
        _check(not why, "sim.fidelity", sim.fidelity,
               f"auto's calibration (torchladar/calibration.csv) is measured on a deterministic target with "
               f"coherent integration and does not cover {' or '.join(why)}; choose the level "
               "(passband, if, baseband; beat is exact for the I/Q receiver)")
    if sim.fidelity == "budget":
        _check(i.laser_linewidth_hz == 0, "sim.fidelity", sim.fidelity,
               "the closed form has no laser phase noise (impairments.laser_linewidth_hz > 0): use beat or a "
               "sampled level")
        _check(not noncoherent, "sim.fidelity", sim.fidelity,
               "the closed form integrates coherently only (receiver.integration = noncoherent): use beat")


def validate(cfg: Any) -> "_Resolved | None":
    """Check a composed :class:`~torchladar.config.Config` (or a DictConfig or namespace of one);
    raise :class:`ConfigError`. Returns a DictConfig's resolved content (:class:`_Resolved`; None
    for other config objects), which :func:`~torchladar.config.read_once` can build the typed
    config from. A DictConfig's values are checked on that content: a DictConfig lookup costs
    tens of microseconds, and the checks read several hundred keys. One already found valid up to
    its ``sim.seed`` (a seed sweep) is not checked again but for the seed (:func:`validate_seed`):
    no other check reads it."""
    resolved = _resolved(cfg)
    key = None if resolved is None else _fingerprint(resolved)
    if key is not None and key in _VALID:
        validate_seed(resolved.sim)
        return resolved
    _validate(cfg, resolved)
    if key is not None:
        _VALID[key] = None
        while len(_VALID) > 64:
            _VALID.pop(next(iter(_VALID)))
    return resolved


def _fingerprint(resolved: "_Resolved") -> str:
    """The resolved content as one string, without ``sim.seed`` (checked on its own, :func:`validate_seed`)."""
    sim = resolved.get("sim")
    if isinstance(sim, dict):
        resolved = {**resolved, "sim": {k: v for k, v in sim.items() if k != "seed"}}
    return json.dumps(resolved, sort_keys=True, default=repr)


def validate_seed(m: Any) -> None:
    """``sim.seed``: a finite number (:func:`validate_numbers`), an integer >= 0 (:func:`validate_sim`)."""
    _finite_in_range("sim.seed", m.seed)
    _check(isinstance(m.seed, int) and m.seed >= 0, "sim.seed", m.seed, "must be an integer >= 0")


class _Resolved(dict):
    """A resolved config node (a plain dict of plain values) whose keys read as attributes, as a
    DictConfig's do (a missing one raises AttributeError, so ``getattr(node, key, default)`` works)."""

    def __getattr__(self, name: str) -> Any:
        try:
            return self[name]
        except KeyError:
            raise AttributeError(name) from None


def _resolved(cfg: Any) -> "_Resolved | None":
    """The resolved content of a DictConfig as :class:`_Resolved` nodes (None for other config
    objects, and for one that does not resolve: it is then validated, and fails, in full)."""
    if not isinstance(cfg, DictConfig):
        return None
    try:
        content = OmegaConf.to_container(cfg, resolve=True)
    except Exception:  # noqa: BLE001 - an unresolvable config is validated (and fails) in full
        return None

    def node(v: Any) -> Any:
        if isinstance(v, dict):
            return _Resolved((k, node(x)) for k, x in v.items())
        return [node(x) for x in v] if isinstance(v, list) else v

    return node(content)


_VALID: dict[str, None] = {}  # fingerprints of configs found valid, oldest first


def _numeric_fields(schema) -> dict[str, str]:
    """The numeric fields of a config dataclass (``float``, ``int``, optional ones and lists of them):
    name -> ``"number"`` or ``"list"``."""
    out = {}
    for f in fields(schema):
        text = str(f.type)
        if text in ("float", "int", "Optional[float]", "Optional[int]", "float | None", "int | None"):
            out[f.name] = "number"
        elif text in ("list[float]", "list[int]", "List[float]", "List[int]"):
            out[f.name] = "list"
    return out


def _finite_in_range(key: str, v: Any) -> None:
    """Every number of the configuration is finite and of a magnitude physics can mean: dB values
    within +-300 dB, powers [W] at most 1 MW, anything else within +-1e30 in its SI unit."""
    if v is None:
        return
    _check(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v), key, v,
           "must be a finite number")
    name = re.sub(r"\[\d*\]$", "", key.rsplit(".", 1)[-1])  # a list element: its list's name
    if name.endswith(("_db", "_dbm", "_dbw")):
        _check(abs(v) <= 300, key, v, "must be within -300 .. +300 (dB)")
    elif name.endswith("_w"):
        _check(v <= 1e6, key, v, "must be at most 1e6 W")
    else:
        _check(abs(v) <= 1e30, key, v, "must be within -1e30 .. +1e30")


def validate_numbers(cfg: Any) -> None:
    """Every numeric key of every group, and every element of its numeric lists (the experiments'
    grids and ``experiment.batch``), generated from the schema dataclasses so that a new key is
    covered by itself."""
    from torchladar.config import BatchGrid, CfarConfig

    groups = [(name, getattr(cfg, name, None), schema) for name, schema in get_type_hints(Config).items()]
    groups.append(("experiment.batch", getattr(getattr(cfg, "experiment", None), "batch", None), BatchGrid))
    groups.append(("receiver.cfar", getattr(getattr(cfg, "receiver", None), "cfar", None), CfarConfig))
    for prefix, node, schema in groups:
        if node is None or not hasattr(schema, "__dataclass_fields__"):
            continue
        for name, kind in _numeric_fields(schema).items():
            value = getattr(node, name, None)
            key = f"{prefix}.{name}"
            if kind == "number":
                _finite_in_range(key, value)
                continue
            for i, v in enumerate(value or []):
                _finite_in_range(f"{key}[{i}]", v)


def validate_device(m: Any) -> None:
    """``sim.device = 'cuda'`` needs a CUDA device (checked before anything runs)."""
    if m.device == "cuda":
        import torch  # noqa: PLC0415

        _check(torch.cuda.is_available(), "sim.device", m.device,
               "no CUDA device is available here: use cpu, or auto (CUDA when there is one)")


def validate_complete(cfg: Any, raw: Any = None) -> None:
    """No mandatory value left unset: choosing a group's schema node (``system=schema``) leaves
    its ``name`` and every key without a default missing. ``raw``: the DictConfig's unresolved
    content, when the caller has it (:func:`_missing_keys`)."""
    if not isinstance(cfg, DictConfig):
        return
    missing = sorted(_missing_keys(OmegaConf.to_container(cfg, resolve=False) if raw is None else raw))
    entries = [k for k in missing if re.search(r"\[\d+\]\.", k)]  # a field of a list entry (scene.targets[0].range_m)
    if entries:
        raise ConfigError(f"{', '.join(entries[:4])} {'is' if len(entries) == 1 else 'are'} unset: "
                          "must be given in each entry (it has no default)")
    if missing:
        group = missing[0].split(".")[0]
        options = group_options(group)
        raise ConfigError(f"{', '.join(missing[:4])} {'is' if len(missing) == 1 else 'are'} unset: {group} = "
                          f"'schema' is the group's type, not an option; choose one of {', '.join(options) or '(none)'}")


def _missing_keys(raw: Any, key: str = "") -> set[str]:
    """The keys of an unresolved DictConfig's content (``OmegaConf.to_container(cfg, resolve=False)``)
    whose value is missing (``???``), named as :meth:`OmegaConf.missing_keys` names them (``a.b``,
    ``a.b[0]``): the same set for a config without interpolations to a node, walked on plain
    containers (OmegaConf's own walk reads every node through the DictConfig, ten times slower)."""
    if isinstance(raw, dict):
        items = ((f"{key}.{k}" if key else str(k), v) for k, v in raw.items())
    elif isinstance(raw, list):
        items = ((f"{key}[{i}]", v) for i, v in enumerate(raw))
    else:
        return {key} if raw == "???" else set()
    return set().union(*(_missing_keys(v, k) for k, v in items))


#: an interpolation that reads the environment (``${oc.env:NAME}``, also nested in another one)
_ENV_INTERPOLATION = re.compile(r"(?<!\\)\$\{\s*oc\.env\s*:\s*([^,}]*)")


def validate_resolvers(cfg: Any, raw: Any = None) -> None:
    """No value reads the environment unless the user opts in with ``sim.allow_env=true``: an
    ``${oc.env:NAME}`` interpolation would write the variable's value into results.json (the
    resolved configuration) and into the collected tables (docs/sweeps.md, "Resolvers"). ``raw``:
    the DictConfig's unresolved content, when the caller has it."""
    if not isinstance(cfg, DictConfig) or OmegaConf.select(cfg, "sim.allow_env", default=False) is True:
        return
    raw = OmegaConf.to_container(cfg, resolve=False) if raw is None else raw

    def walk(node: Any, key: str) -> None:
        if isinstance(node, dict):
            for k, v in node.items():
                walk(v, f"{key}.{k}" if key else str(k))
        elif isinstance(node, list):
            for v in node:
                walk(v, f"{key}[]")
        elif isinstance(node, str):
            found = _ENV_INTERPOLATION.search(node)
            _check(found is None, key, node, f"it reads the environment variable {found.group(1).strip() if found else ''!r}, "
                   "whose value would be written into results.json: set sim.allow_env=true to allow it")

    walk(raw, "")


def group_options(group: str) -> list[str]:
    """The options of a config group that the package ships (``torchladar/conf/<group>/*.yaml``)."""
    from importlib import resources  # noqa: PLC0415

    try:
        folder = resources.files("torchladar.conf").joinpath(group)
        return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".yaml"))
    except (FileNotFoundError, NotADirectoryError, OSError):
        return []


def _validate(cfg: Any, resolved: Any = None) -> None:
    """Every check of :func:`validate`; ``resolved``: a DictConfig's resolved content
    (:func:`_resolved`), which the checks after the first two read instead of it."""
    raw = OmegaConf.to_container(cfg, resolve=False) if isinstance(cfg, DictConfig) else None
    validate_resolvers(cfg, raw)  # first: it reads the raw text, before anything resolves an interpolation
    validate_complete(cfg, raw)
    cfg = cfg if resolved is None else resolved
    validate_keys(cfg)
    validate_numbers(cfg)
    validate_device(cfg.sim)
    validate_experiment(cfg.experiment)
    validate_system(cfg.system)
    validate_scene(cfg.scene, cfg.system)
    validate_receiver(cfg.receiver)
    validate_sim(cfg.sim, cfg.system)
    check_objective_keys(getattr(cfg.sim, "objective", None), cfg)  # keys results.json can have
    validate_chain(cfg.system, cfg.receiver.detector)
    validate_adc(cfg.receiver, cfg.system)
    _mode_estimator(cfg)
    if cfg.experiment.name == "chirp_nonlinearity" and chirp_nonlinearity(cfg.system) is None:
        raise ConfigError(f"system.chirp_nonlinearity_model = {cfg.system.chirp_nonlinearity_model!r} (with "
                          f"system.chirp_nonlinearity_hz = {cfg.system.chirp_nonlinearity_hz!r}) is invalid for "
                          "experiment=chirp_nonlinearity: it compares a nonlinear chirp with the linear one; use "
                          "polynomial or sinusoidal with a peak error > 0")
    if getattr(cfg.receiver, "window", "rect") != "rect" and "quinn" in getattr(cfg.experiment, "estimators", ()):
        _check(False, "experiment.estimators", list(cfg.experiment.estimators),
               f"quinn's correction assumes the rectangular window, and receiver.window = {cfg.receiver.window!r}: "
               "leave quinn out (candan, parabolic, zoom take the window)")
    if cfg.experiment.name == "adc":
        _check(cfg.sim.fidelity in ("passband", "if", "baseband"), "sim.fidelity", cfg.sim.fidelity,
               "experiment=adc needs a level that quantises its samples: passband, if or baseband")
        _check(not cfg.experiment.adc_loadings or cfg.receiver.adc_bits is not None, "receiver.adc_bits",
               cfg.receiver.adc_bits, "experiment=adc sweeps the full scale (experiment.adc_loadings) at these bits: "
               "set an integer")
    validate_nyquist(cfg)
    validate_budget(cfg.budget)
    if getattr(cfg, "impairments", None) is not None:
        validate_impairments(cfg.impairments, cfg)


def _mode_estimator(cfg: Any) -> None:
    """Modes combined in power keep only ``|Y|``, as non-coherent integration does; with one LO on an
    M-mode receiver only beat and budget run (:func:`_modes`), which are exact for the I/Q receiver only,
    so ``auto`` has no level for the envelope receiver there."""
    from torchladar.impairments import collected_modes, incoherent_modes  # noqa: PLC0415

    m, est = incoherent_modes(cfg.system), cfg.receiver.estimator
    _check(m == 1 or est == "parabolic", "system.mode_combining", cfg.system.mode_combining,
           f"with system.receiver_modes = {m} the modes' powers are summed and only |Y| is kept, so it needs "
           f"receiver.estimator = parabolic (got {est!r}: candan, quinn and zoom interpolate the complex bins)")
    _check(not (cfg.sim.fidelity == "auto" and collected_modes(cfg.system) > 1 and cfg.receiver.detector == "envelope"),
           "sim.fidelity", cfg.sim.fidelity, f"system.receiver_modes = {cfg.system.receiver_modes} with "
           "system.mode_combining = 'single_lo' runs on beat and budget only, which are not exact for the envelope "
           "receiver: choose one of them (or receiver.detector = iq, or system.mode_combining = incoherent)")


def validate_run(cfg: Any, fidelity: str, targets: int | None = None) -> None:
    """What the level that runs (``fidelity``, with ``auto`` resolved) needs of the configuration:
    the up/down chirp pair, the taps it has, and what the closed form models."""
    s, sim, rcv = cfg.system, cfg.sim, cfg.receiver
    up_down = s.chirp_direction == "up_down"
    cfar = getattr(rcv, "cfar", None)
    if cfar is not None and cfar.method != "none" and fidelity == "budget":
        raise ConfigError(f"receiver.cfar.method = {cfar.method!r} needs a simulated level: sim.fidelity = 'budget' "
                          "is the closed form, with no spectra to search (use beat, rician or an exact level)")
    if up_down and fidelity == "budget":
        raise ConfigError("system.chirp_direction = 'up_down' needs a simulated level: sim.fidelity = 'budget' "
                          "is one chirp direction in closed form (use 'up' or 'down' there)")
    if up_down and sim.pulses < 2:
        raise ConfigError(f"system.chirp_direction = 'up_down' alternates up and down chirps: sim.pulses = "
                          f"{sim.pulses} must be at least 2")
    _nonlinear_chirp(cfg, fidelity)
    _fmcw(cfg, fidelity)
    _excess_pulse(cfg, fidelity)
    _homodyne(cfg, fidelity)
    _adc(cfg, fidelity)
    _modes(cfg, fidelity)
    _doppler_cfar(cfg, fidelity)
    validate_targets(cfg, fidelity, scene_targets(cfg) if targets is None else targets)
    stages = custom_stages(cfg)
    if stages and fidelity in ("beat", "budget"):
        raise ConfigError(f"receiver.chain.stages = {stages} is invalid for sim.fidelity = {fidelity!r}: it "
                          "synthesises the dechirped beat directly, without the stages; use passband, if or baseband")
    if fidelity == "rician":
        _rician_domain(cfg)
    if fidelity == "budget":
        if sim.taps:
            raise ConfigError(f"sim.taps = {list(sim.taps)} is invalid for sim.fidelity = 'budget': "
                              "the closed form has no signals to tap")
        _closed_form_models(cfg)
        return
    check_taps(sim.taps, fidelity, rcv.detector)


#: the levels that model a pulse longer than the processed window (``system.processing_window_s``,
#: docs/physics.md, section 11): the sampled chains, whose pulse of samples is the window
EXCESS_PULSE_LEVELS = ("passband", "if", "baseband")


def _excess_pulse(cfg: Any, fidelity: str) -> None:
    """beat, rician and budget synthesise (or sum up) a window that is the whole pulse; laser phase noise is
    drawn per pulse and an ADC's rate is the pulse's: neither is carried to a shorter window."""
    s = cfg.system
    w = getattr(s, "processing_window_s", None)
    if w is None or w == s.pulse_length_s:
        return
    key = f"system.processing_window_s = {w!r} (below system.pulse_length_s = {s.pulse_length_s!r})"
    if fidelity not in EXCESS_PULSE_LEVELS:
        raise ConfigError(f"{key} is invalid for sim.fidelity = {fidelity!r}: it synthesises a window that is the "
                          f"whole pulse; use {', '.join(EXCESS_PULSE_LEVELS)}")
    imp = getattr(cfg, "impairments", None)
    if imp is not None and imp.laser_linewidth_hz > 0:
        raise ConfigError(f"{key} is invalid with impairments.laser_linewidth_hz = {imp.laser_linewidth_hz!r}: "
                          "the laser's phase is drawn on the pulse's grid, not the window's")
    if getattr(cfg.receiver, "adc_bits", None) is not None:
        raise ConfigError(f"{key} is invalid with receiver.adc_bits = {cfg.receiver.adc_bits!r}: the ADC's rate "
                          "and samples are the pulse's")


#: the levels that model FMCW (``system.waveform = fmcw``, docs/physics.md, section 10): the sampled chains
#: with the previous sweep's tail in the window, and for a sawtooth beat and budget, whose in-window tone
#: is the same (the tail beats at ``B - |k|*dtau``, outside LPF2)
FMCW_LEVELS = ("passband", "if", "baseband", "beat", "budget")
#: a triangle's levels: the previous sweep runs the other way, and its tail beats inside the window
FMCW_TRIANGLE_LEVELS = ("passband", "if", "baseband")


def _fmcw(cfg: Any, fidelity: str) -> None:
    """rician's noise profile and draws are the thesis's pulse's; a triangle's turnaround (the previous,
    opposite sweep's tail, a burst that sweeps through the window) is in the sampled chains only."""
    s = cfg.system
    if not is_fmcw(s):
        return
    triangle = s.sweep == "triangle"
    levels = FMCW_TRIANGLE_LEVELS if triangle else FMCW_LEVELS
    if fidelity not in levels:
        what = ("its closed-form beat has no turnaround burst (the previous, opposite sweep's tail beats inside "
                "the window)" if triangle and fidelity in ("beat", "budget") else
                "its noise profile and beat-domain draws are the thesis's chirp pulse's")
        raise ConfigError(f"system.waveform = 'fmcw' (system.sweep = {s.sweep!r}) is invalid for sim.fidelity = "
                          f"{fidelity!r}: {what}; use {', '.join(levels)}")


#: the levels that model homodyne detection (``system.if_offset_hz = 0``, docs/physics.md, section 8)
HOMODYNE_LEVELS = ("baseband", "beat", "budget")


def _homodyne(cfg: Any, fidelity: str) -> None:
    """passband and if synthesise one photodiode's photocurrent about an IF carrier (and rician is the
    envelope receiver, refused for the I/Q receiver): homodyne is I + jQ at baseband."""
    if is_homodyne(cfg.system) and fidelity not in HOMODYNE_LEVELS:
        what = {"passband": "it synthesises one photodiode's fields and square law about an IF carrier",
                "if": "it synthesises one photodiode's photocurrent at the IF",
                "rician": "it models the envelope receiver"}.get(fidelity, "it needs an IF")
        raise ConfigError(f"system.if_offset_hz = {cfg.system.if_offset_hz!r} (homodyne, a 90-degree optical hybrid) "
                          f"is invalid for sim.fidelity = {fidelity!r}: {what}; use {', '.join(HOMODYNE_LEVELS)}")


def check_taps(taps, fidelity: str, detector: str) -> None:
    """Every tap in ``taps`` is one the level ``fidelity`` has for ``detector``."""
    from torchladar.levels import LEVELS  # noqa: PLC0415 - the levels import this module's ConfigError

    available = LEVELS[fidelity].available_taps(detector)
    bad = [t for t in taps if t not in available]
    if bad:
        raise ConfigError(f"sim.taps = {bad} is invalid for sim.fidelity = {fidelity!r} with "
                          f"receiver.detector = {detector!r}: its taps are " + ", ".join(available))


def rician_refusals(cfg: Any) -> list[str]:
    """What the rician level does not model in this configuration (empty: it runs)."""
    from torchladar.impairments import ImpairmentModel, receiver_modes  # noqa: PLC0415

    imp = ImpairmentModel.from_config(cfg)
    why = [w for w, on in (
        ("receiver.detector = 'iq' (the I/Q receiver is linear: beat is exact for it)", cfg.receiver.detector != "envelope"),
        ("a target model (impairments.target)", imp.target != "none"),
        ("laser phase noise (impairments.laser_linewidth_hz)", imp.phase_noise),
        ("Doppler (impairments.*_velocity_m_s)", imp.doppler_hz != 0.0),
        ("several targets' own Doppler or models (scene.targets[k], impairments.platform_velocity_m_s)", imp.per_target),
        ("non-coherent integration (receiver.integration)", imp.noncoherent),
        ("custom receiver stages (receiver.chain.stages)", bool(custom_stages(cfg))),
        ("a nonlinear chirp (system.chirp_nonlinearity_model)", chirp_nonlinearity(cfg.system) is not None),
        ("an ADC (receiver.adc_bits)", getattr(cfg.receiver, "adc_bits", None) is not None),
        ("FMCW (system.waveform = 'fmcw')", is_fmcw(cfg.system)),
        ("a window shorter than the pulse (system.processing_window_s)",
         window_length_s(cfg.system) != cfg.system.pulse_length_s),
        ("a multimode receiver (system.receiver_modes > 1)", receiver_modes(cfg.system) > 1)) if on]
    return why


def _rician_domain(cfg: Any) -> None:
    """What rician refuses by name (:func:`rician_refusals`), and its mean, once per scene in float64
    at the baseband rate, within ``sim.max_memory_gb`` (before any memory check of the draws; auto,
    which checks its levels here, then takes another)."""
    why = rician_refusals(cfg)
    if why:
        raise ConfigError("sim.fidelity = 'rician' is invalid with " + "; ".join(why) + ": use baseband, if or passband")
    m = cfg.sim
    n = window_length_s(cfg.system) * m.baseband_sample_rate_hz
    mean_gb = RICIAN_MEAN_BYTES_PER_SAMPLE * n / 2**30
    _check(m.max_memory_gb >= mean_gb, "sim.max_memory_gb", m.max_memory_gb,
           f"too small for the rician level's mean, one pulse of {n:.0f} samples at "
           f"sim.baseband_sample_rate_hz in float64: need at least {mean_gb:.3f} GB")


def _closed_form_models(cfg: Any) -> None:
    """The closed form has no laser phase noise, no non-coherent integration, and no fading target
    for the envelope receiver."""
    from torchladar.impairments import ImpairmentModel  # noqa: PLC0415

    imp = ImpairmentModel.from_config(cfg)
    envelope = cfg.receiver.detector == "envelope"
    if imp.phase_noise or imp.noncoherent or (envelope and imp.target in ("speckle", "mixture")):
        what = imp.describe() + ("; non-coherent integration" if imp.noncoherent else "")
        raise ConfigError(f"sim.fidelity = 'budget' is invalid with {what} and receiver.detector = "
                          f"{cfg.receiver.detector!r}: the closed form does not model it; use a sampled level")


def check_memory(max_memory_gb: float, one_pulse_bytes: float, fit_pulses: int, splittable: bool, need: str,
                 what: str) -> None:
    """A budget too small for one pulse, or for one trial whose pulses cannot be split, is an error."""
    if fit_pulses < 1:
        raise ConfigError(f"sim.max_memory_gb = {max_memory_gb:g} is too small for one pulse at {what}: "
                          f"one pulse needs {one_pulse_bytes / 2**30:.3g} GB")
    if not splittable:
        raise ConfigError(f"sim.max_memory_gb = {max_memory_gb:g} is too small: {need} at {what}, whose "
                          "pulses cannot be computed apart; raise sim.max_memory_gb or use fewer pulses")


#: override values a boolean key accepts
BOOLEAN_WORDS = ("true", "false")


def check_overrides(argv: list[str]) -> None:
    """Command-line overrides checked against the schema before Hydra composes anything, so that
    torchladar's message comes first: a misspelt key (with the nearest key), a group option that
    the package does not ship (when no config directory of the user's is added), and a boolean key
    given anything but ``true`` or ``false`` (OmegaConf would read ``2`` as true)."""
    from torchladar.config import Config  # noqa: PLC0415

    groups = get_type_hints(Config)
    own_configs = any(a.startswith(("--config-dir", "-cd", "hydra.searchpath")) for a in argv)
    for arg in argv:
        if arg.startswith("-") or "=" not in arg or arg.startswith(("hydra.", "hydra/", "+", "~")):
            continue
        key, value = arg.split("=", 1)
        listed = value.strip().startswith("[")
        sweep = ("," in value and not listed) or "(" in value
        if "." not in key:
            if key not in groups and not own_configs:  # a misspelt group: Hydra's own message asks to append it
                raise ConfigError(f"{key} = {value!r} is invalid: "
                                  + one_of(key, groups, "unknown key or config group (the groups are", ")"))
            if key in groups and not own_configs and not sweep and value not in group_options(key) + ["schema"]:
                hint = difflib.get_close_matches(value, group_options(key), n=1)
                raise ConfigError(f"{key} = {value!r} is invalid: the options are {', '.join(group_options(key))}"
                                  + (f"; did you mean {hint[0]!r}?" if hint else ""))
            continue
        group, name = key.split(".", 1)
        schema = groups.get(group)
        if schema is None or "." in name or not hasattr(schema, "__dataclass_fields__"):
            continue
        known = {f.name: f for f in fields(schema)}
        if name not in known:
            hint = difflib.get_close_matches(name, list(known), n=1)
            raise ConfigError(f"{key} = {value!r} is invalid: unknown key (not in {schema.__name__})"
                              + (f"; did you mean {group}.{hint[0]}?" if hint else ""))
        entry = _list_entry_schema(get_type_hints(schema).get(name))
        if entry is not None and listed and not sweep:
            _check_entries(arg, key, entry)
        if not sweep and value.strip().lower() not in ("null", "none"):
            _check_value(key, value, str(known[name].type), listed)


#: what an entry of a list of structured entries is called in messages (``scene.targets[0].foo is not a key of a target``)
ENTRY_NAMES = {"TargetConfig": "a target"}


def _list_entry_schema(hint: Any) -> type | None:
    """The dataclass of a list-of-structured-entries key's entries (``scene.targets``: ``TargetConfig``), else None."""
    import typing  # noqa: PLC0415

    if typing.get_origin(hint) not in (list, typing.List):
        return None
    (item,) = typing.get_args(hint) or (None,)
    return item if hasattr(item, "__dataclass_fields__") else None


def _check_entries(arg: str, key: str, schema: type) -> None:
    """The fields of each entry of a list of structured entries given on the command line
    (``scene.targets=[{range_m: 6e5, foo: 1}]``) against its dataclass: an unknown field is named with its
    entry's index, the nearest valid field and every valid one. A value Hydra cannot parse is left to it."""
    from hydra.core.override_parser.overrides_parser import OverridesParser  # noqa: PLC0415

    try:
        entries = OverridesParser.create().parse_override(arg).value()
    except Exception:  # noqa: BLE001 - Hydra's own message says what is wrong with the syntax
        return
    if not isinstance(entries, list):
        return
    valid = [f.name for f in fields(schema)]
    what = ENTRY_NAMES.get(schema.__name__, f"an entry ({schema.__name__})")
    for i, entry in enumerate(entries):
        if not isinstance(entry, dict):
            continue
        for field_name in entry:
            if field_name not in valid:
                hint = difflib.get_close_matches(str(field_name), valid, n=1)
                raise ConfigError(f"{key}[{i}].{field_name} is not a key of {what}"
                                  + (f"; did you mean {key}[{i}].{hint[0]}?" if hint else ";")
                                  + f" valid: {', '.join(valid)}")


def _check_value(key: str, value: str, kind: str, listed: bool) -> None:
    """One command-line value of a boolean, integer, float or numeric-list key, as its type says."""
    if kind in ("list[int]", "List[int]", "list[float]", "List[float]"):
        items = [v.strip() for v in value.strip().strip("[]").split(",") if v.strip()] if listed else [value]
        for item in items:
            _check_value(key, item, "int" if "int" in kind else "float", False)
    elif kind == "bool":
        _check(value.strip().lower() in BOOLEAN_WORDS, key, value, "must be true or false")
    elif kind == "Optional[bool]":  # null was let through above
        _check(value.strip().lower() in BOOLEAN_WORDS, key, value, "must be true, false or null")
    elif kind in ("int", "Optional[int]"):
        _check(re.fullmatch(r"[+-]?[0-9_]+", value.strip()) is not None, key, value, "must be an integer")
    elif kind in ("float", "Optional[float]"):
        try:
            float(value)
        except ValueError:
            raise ConfigError(f"{key} = {value!r} is invalid: must be a number") from None
