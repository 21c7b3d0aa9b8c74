"""The range window's deterministic part from the exact chain, for a strong return.

The ``beat``, ``budget`` and ``rician`` levels model the range window's mean: ``beat`` as the
dechirped tone, ``rician`` as the ideal envelope detector's Rician mean through the linear stages.
What the models leave out is deterministic:

* the direct-detection term ``resp*P_in*e(t)**2`` (amplitude ``sqrt(P_in/P_LO)/2`` of the
  heterodyne term's) and what BPF1 lets through of it;
* the transients of the photoreceiver and the filters on the real IF signal, and the spectral
  tails of the carrier and sum-frequency terms (60 to 90 dB below the peak);
* for the envelope receiver, the real rectifier's harmonics and their aliasing.

Far below the noise floor none of this shows. For a strong return it is the far bins' floor, so
it sets the output SNR (which then saturates, at 45 dB or less on ``docs/auto.md``'s random scenes) and the
range bias. There the levels take the mean from the ``if`` level (the photocurrent in closed
form at IF, then the whole receiver at 10 GS/s; exact to the carrier's double-frequency terms,
81 dB below the peak) run once per scene, noise-free, in float64
(:meth:`~torchladar.levels.passband.IFLevel.exact_window_mean`):
the I/Q receiver's window is then this mean plus the beat level's noise, exact in distribution
because the chain after the photodiode is linear (homodyne, ``system.if_offset_hz = 0``, has no IF: the
mean is the ``baseband`` level's, whose complex envelope is then the hybrid's ``I + jQ`` exactly); the envelope receiver's mean is the Rician mean
plus the difference between this mean and the ideal detector's noise-free one.

When: ``sim.exact_mean`` true (always), false (never) or null, the default (:func:`exact_mean_on`):
when what the models leave out could reach 1 % of the noise floor, i.e. the expected output SNR
(:func:`expected_output_snr_db`) plus the larger of the direct-detection
term's power relative to the heterodyne term's (:func:`direct_detection_db`, less the CMRR of a
balanced pair) and the tails' -60 dB exceeds -20 dB. It needs a
steady scene: one mean for every trial and pulse (no per-trial scene, target model or laser
phase noise; for I/Q no Doppler across pulses). Its cost is building the ``if`` level and
running one noise-free pulse, once per scene; the plan's ``beat_tone`` row says when it runs.
"""

from __future__ import annotations

import math
from types import SimpleNamespace
from typing import Any

import torch

from torchladar.impairments import ImpairmentModel, mixing_efficiency
from torchladar.photodetector import (HYBRID_SPLIT, is_homodyne, lo_noise_options, noise_options,
                                      photodiode_noise_psd_a2_hz, quadrature_noise)
from torchladar.units import ratio_to_db
from torchladar.waveform import envelope_harmonics

#: the levels that can take their mean from the exact chain
LEVELS_WITH_EXACT_MEAN = ("beat", "budget", "rician")
#: the spectral tails of the carrier and sum-frequency terms that every model leaves out [dB re the peak]
MODEL_TAILS_DB = -60.0
#: the exact mean is taken when the models' deterministic error could exceed this, re the noise floor [dB]
NEGLIGIBLE_BELOW_NOISE_DB = -20.0


def steady_scene(cfg: Any, per_trial: bool) -> str | None:
    """Why one mean cannot serve every trial and pulse of the scene (None: it can)."""
    if per_trial:
        return "a per-trial scene"
    if isinstance(cfg, SimpleNamespace):
        return "a differentiable (namespace) configuration"
    imp = ImpairmentModel.from_config(cfg)
    if imp.target != "none":
        return f"the target model {imp.target!r}"
    if any(m != "none" for m in imp.target_models):
        return "the targets' own models (scene.targets[k].model)"
    if imp.phase_noise:
        return "laser phase noise"
    if cfg.receiver.detector == "iq" and imp.per_pulse(cfg.sim.pulses):
        return "Doppler's pulse-to-pulse phase"
    return None


def direct_detection_db(cfg: Any, input_power_w: float) -> float:
    """The direct-detection term's power over the heterodyne term's [dB]: ``P_in/(4*P_LO)`` (amplitudes
    ``resp*P_in`` and ``2*resp*sqrt(P_in*P_LO)``), and for a balanced pair ``- CMRR`` (it is common-mode).
    Homodyne: ``(1 + j)*resp*P_in/2`` over ``resp*sqrt(P_in*P_LO)``, ``P_in/(2*P_LO)``."""
    s = cfg.system
    if s.lo_power_w <= 0:
        return math.inf
    cmrr = lo_noise_options(s, cfg.receiver)["cmrr_db"]
    ratio = input_power_w / s.lo_power_w / (2 if is_homodyne(s) else 4)
    return float(ratio_to_db(ratio)) - (0.0 if cmrr is None else cmrr)


def model_error_over_noise_db(cfg: Any, input_power_w: float) -> float:
    """The models' deterministic error over the noise floor, an upper estimate [dB] (see the module)."""
    return expected_output_snr_db(cfg, input_power_w) + max(MODEL_TAILS_DB, direct_detection_db(cfg, input_power_w))


def exact_mean_on(cfg: Any, input_power_w, per_trial: bool) -> bool:
    """Whether the ``beat``/``budget``/``rician`` levels take their mean from the exact chain."""
    choice = getattr(cfg.sim, "exact_mean", None)
    differentiated = isinstance(input_power_w, torch.Tensor) and input_power_w.requires_grad
    if choice is False or differentiated or steady_scene(cfg, per_trial) is not None:
        return False
    if choice is True:
        return True
    powers = torch.as_tensor(input_power_w, dtype=torch.float64).reshape(-1)
    error = max(model_error_over_noise_db(cfg, float(p)) for p in powers)
    return math.isfinite(error) and error > NEGLIGIBLE_BELOW_NOISE_DB


def expected_output_snr_db(cfg: Any, input_power_w: float) -> float:
    """An upper bound of the scene's range peak over its noise floor [dB]: the linear receiver's
    bin SNR with a flat front end, ``|A0*c1/2|**2 / (2*S/T) * N = (resp*pol)**2*P_LO*P_in*c1**2*T*N/(2*S)``
    (``c1`` the envelope's first harmonic, S the one-sided noise PSD; the envelope detector's
    output SNR is at most this). Homodyne: ``A0/2`` and one quadrature's noise referred to the complex
    envelope (:func:`~torchladar.photodetector.quadrature_noise`)."""
    s, sim = cfg.system, cfg.sim
    homodyne = is_homodyne(s)
    model = quadrature_noise(photodiode_noise_psd_a2_hz) if homodyne else photodiode_noise_psd_a2_hz
    psd = float(model(
        s.responsivity_a_w, s.nep_w_rthz, s.lo_power_w, torch.tensor(input_power_w, dtype=torch.float64),
        s.dark_current_a, **noise_options(s, sim, cfg.receiver)))
    if psd <= 0:
        return math.inf
    c1 = float(envelope_harmonics(s.modulation_index, s.modulation)[1][0])
    pol = math.cos(s.polarization_angle_rad / 2)
    signal = (s.responsivity_a_w * pol) ** 2 * s.lo_power_w * input_power_w * c1**2 * mixing_efficiency(s, cfg.scene)
    if homodyne:
        signal = signal * HYBRID_SPLIT**2
    return float(ratio_to_db(signal * s.pulse_length_s * sim.pulses / (2 * psd)))
