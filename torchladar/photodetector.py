"""Square-law heterodyne detection and the photodiode's noise (thesis eqs. 3-12, 3-13, 4-6, 4-7).

Passband model (thesis section 5.3): the received field and the LO are real fields on a
stand-in optical carrier ``f_c`` (2 GHz), in units where the mean of ``E**2`` is the power [W]:

``E_r(t) = sqrt(2*P_in) * e(t - dtau) * cos(2*pi*f_c*(t - dtau) + phi)``
``E_lo(t) = sqrt(2*P_lo) * cos(2*pi*(f_c - f_IF)*t)``   (the AOM shifts the LO down by f_IF)
``i(t) = resp * [E_r**2 + E_lo**2 + 2*cos(gamma/2)*E_r*E_lo]``

with ``e`` the modulation envelope of unit mean power (:func:`torchladar.waveform.modulation_envelope`).
After the photoreceiver's low-pass this is eq. 3-16's heterodyne current (docs/conventions.md)
``resp*[P_r(t) + P_lo + 2*cos(gamma/2)*sqrt(P_r(t)*P_lo)*cos(2*pi*f_IF*t + dphi)]``.

Noise: white Gaussian current with one-sided PSD ``S = (resp*NEP)**2 + 2*q*(resp*(P_lo + P_in)
+ I_dark)`` [A^2/Hz] (:func:`torchladar.budget.noise_psd_a2_hz`), plus an optional RF amplifier's
input-referred ``(F - 1)*k_B*T0/R_load`` and the LO's relative intensity noise (RIN)
``(resp*P_lo)**2*10**(RIN/10)`` (:func:`torchladar.budget.lo_rin_noise_psd_a2_hz`), band-limited
to the photoreceiver. A balanced pair of photodiodes (``cmrr_db`` a number) suppresses the RIN
by its common-mode rejection, ``x 10**(-CMRR/10)``, and has two dark currents (docs/physics.md,
section 5). Sampled at fs,
white noise of one-sided PSD S has per-sample variance ``S*fs/2``; its unnormalised rfft bins
are circular complex Gaussian with ``E|X_k|**2 = n*S*fs/2``. The noise is drawn directly as
those bins, and only in the band that the filters pass.

Precision: the deterministic photocurrent is formed in float64: the LO's DC term is 10^4 to
10^8 times the IF amplitude and float32 would round the IF term away before BPF1 removes it.
"""

from __future__ import annotations

import math
from typing import Any

import torch

from torchladar.budget import lo_rin_noise_psd_a2_hz, noise_psd_a2_hz
from torchladar.constants import BOLTZMANN_J_K, ELECTRON_CHARGE_C, ROOM_TEMPERATURE_K
from torchladar.rng import pulse_span, randn_per_pulse
from torchladar.units import db_to_ratio


def received_field(t_s: torch.Tensor, envelope: torch.Tensor, power_w: torch.Tensor,
                   carrier_hz: float, delay_offset_s: torch.Tensor, phase_rad: float) -> torch.Tensor:
    """``E_r(t)`` on the stand-in carrier [sqrt(W)], float64; ``envelope`` is ``e(t - dtau)``."""
    cycles = carrier_hz * (t_s - delay_offset_s) + phase_rad / (2 * math.pi)
    return torch.sqrt(2.0 * power_w) * envelope * torch.cos(2 * math.pi * (cycles - torch.floor(cycles)))


def lo_field(t_s: torch.Tensor, lo_power_w, carrier_hz: float, if_offset_hz: float
             ) -> torch.Tensor:
    """``E_lo(t)`` [sqrt(W)], float64, at ``f_c - f_IF``."""
    cycles = (carrier_hz - if_offset_hz) * t_s
    return (2.0 * lo_power_w) ** 0.5 * torch.cos(2 * math.pi * (cycles - torch.floor(cycles)))


def square_law(e_r: torch.Tensor, e_lo: torch.Tensor, responsivity_a_w: float,
               polarization_angle_rad: float = 0.0) -> torch.Tensor:
    """Photocurrent ``resp*|E_r + E_lo|**2`` [A] with the polarisation factor on the cross term."""
    pol = math.cos(polarization_angle_rad / 2.0)
    return responsivity_a_w * (e_r * e_r + e_lo * e_lo + 2.0 * pol * e_r * e_lo)


def photodiode_noise_psd_a2_hz(
    responsivity_a_w: float, nep_w_rthz: float, lo_power_w: float, input_power_w: torch.Tensor,
    dark_current_a: float, thermal: bool = True, shot: bool = True,
    amplifier_noise_figure_db: float | None = None, load_resistance_ohm: float = 50.0,
    lo_rin_db_hz: float | None = None, cmrr_db: float | None = None,
) -> torch.Tensor:
    """One-sided PSD of the current noise at the photodiode output [A^2/Hz] (float64 tensor).

    ``S = thermal + shot + rf_amplifier + lo_rin``, the terms of :func:`noise_psd_terms_a2_hz`.
    ``thermal``/``shot`` switch each source; an RF amplifier with noise figure F adds
    ``(F - 1)*k_B*T0/R_load`` referred to its input current; ``lo_rin_db_hz`` (None: none) adds
    the LO's RIN ``(resp*P_lo)**2*10**(RIN/10)``. ``cmrr_db`` None is one photodiode; a number is a
    balanced pair of that common-mode rejection: the RIN ``x 10**(-CMRR/10)`` and the shot noise of
    two dark currents, ``2*q*(resp*(P_lo + P_in) + 2*I_dark)`` (the LO and the return split between
    the diodes, so their shot noise is one diode's with all of it); the thermal term is the
    balanced photoreceiver's NEP (one differential amplifier), unchanged.
    """
    p_in = torch.as_tensor(input_power_w, dtype=torch.float64)
    dark = dark_current_a if cmrr_db is None else 2.0 * dark_current_a
    mean_current = responsivity_a_w * (lo_power_w + p_in) + dark
    psd = torch.zeros_like(p_in)
    if thermal:
        psd = psd + noise_psd_a2_hz(responsivity_a_w, nep_w_rthz, 0.0)
    if shot:
        psd = psd + 2.0 * ELECTRON_CHARGE_C * mean_current
    if amplifier_noise_figure_db is not None:
        psd = psd + (db_to_ratio(amplifier_noise_figure_db) - 1.0) * BOLTZMANN_J_K * ROOM_TEMPERATURE_K / load_resistance_ohm
    if lo_rin_db_hz is not None:
        psd = psd + lo_rin_noise_psd_a2_hz(responsivity_a_w, lo_power_w, lo_rin_db_hz, cmrr_db)
    return psd


def noise_psd_terms_a2_hz(
    responsivity_a_w: float, nep_w_rthz, lo_power_w, input_power_w, dark_current_a: float,
    thermal: bool = True, shot: bool = True, amplifier_noise_figure_db: float | None = None,
    load_resistance_ohm: float = 50.0, lo_rin_db_hz: float | None = None, cmrr_db: float | None = None,
) -> dict[str, torch.Tensor]:
    """The terms of :func:`photodiode_noise_psd_a2_hz` one by one [A^2/Hz] (float64 tensors, a
    switched-off source zero): ``thermal`` ``(resp*NEP)**2``, ``lo_shot`` ``2*q*resp*P_lo``,
    ``signal_dark_shot`` ``2*q*(resp*P_in + I_dark)`` (a balanced pair: ``2*I_dark``),
    ``rf_amplifier`` (input-referred) and ``lo_rin`` ``(resp*P_lo)**2*10**(RIN/10)`` (a balanced
    pair: ``x 10**(-CMRR/10)``)."""
    p_in = torch.as_tensor(input_power_w, dtype=torch.float64)
    zero = torch.zeros_like(p_in)
    f_amp = 0.0 if amplifier_noise_figure_db is None else db_to_ratio(amplifier_noise_figure_db) - 1.0
    dark = dark_current_a if cmrr_db is None else 2.0 * dark_current_a
    rin = zero if lo_rin_db_hz is None else zero + lo_rin_noise_psd_a2_hz(
        responsivity_a_w, torch.as_tensor(lo_power_w, dtype=torch.float64), lo_rin_db_hz, cmrr_db)
    return {
        "thermal": zero + (responsivity_a_w * torch.as_tensor(nep_w_rthz, dtype=torch.float64)) ** 2 * thermal,
        "lo_shot": zero + 2.0 * ELECTRON_CHARGE_C * responsivity_a_w * torch.as_tensor(lo_power_w, dtype=torch.float64)
        * shot,
        "signal_dark_shot": 2.0 * ELECTRON_CHARGE_C * (responsivity_a_w * p_in + dark) * shot,
        "rf_amplifier": zero + f_amp * BOLTZMANN_J_K * ROOM_TEMPERATURE_K / load_resistance_ohm,
        "lo_rin": rin,
    }


def lo_noise_options(system: Any, receiver: Any) -> dict[str, float | None]:
    """The LO-RIN and balanced-detection keywords of the noise-PSD functions from the ``system``
    and ``receiver`` groups: ``lo_rin_db_hz`` (``system.lo_rin_db_hz``) and ``cmrr_db``
    (``receiver.cmrr_db`` when ``receiver.balanced``, else None: one photodiode). Both None when
    both are off, which leaves every PSD as it was (bitwise)."""
    balanced = bool(getattr(receiver, "balanced", False))
    return {"lo_rin_db_hz": getattr(system, "lo_rin_db_hz", None),
            "cmrr_db": float(receiver.cmrr_db) if balanced else None}


def noise_options(system: Any, sim: Any, receiver: Any) -> dict[str, Any]:
    """The keywords of :func:`photodiode_noise_psd_a2_hz` and :func:`noise_psd_terms_a2_hz` that
    the ``system``, ``sim`` and ``receiver`` groups set: the sources switched on, the RF
    amplifier's noise figure (None without it), the load, and the LO's RIN and balanced pair
    (:func:`lo_noise_options`)."""
    return dict(thermal=sim.thermal_noise, shot=sim.shot_noise,
                amplifier_noise_figure_db=system.rf_amplifier_noise_figure_db if system.rf_amplifier else None,
                load_resistance_ohm=system.load_resistance_ohm, **lo_noise_options(system, receiver))


#: homodyne: each quadrature (I, Q) of an ideal 90-degree hybrid gets this share of the return and of the LO
HYBRID_SPLIT = 0.5


def is_homodyne(system: Any) -> bool:
    """``system.if_offset_hz = 0``: homodyne detection with a 90-degree optical hybrid (the LO at the
    optical carrier, I and Q each on its own photodiode or balanced pair; docs/physics.md, section 9)."""
    return float(system.if_offset_hz) == 0.0


def quadrature_noise(noise_model):
    """``noise_model`` (:func:`photodiode_noise_psd_a2_hz` or :func:`noise_psd_terms_a2_hz`) of one
    quadrature of a 90-degree hybrid, referred to the heterodyne complex-envelope convention.

    Each quadrature's photodiode (or balanced pair) sees half the return and half the LO
    (:data:`HYBRID_SPLIT`) and has its own thermal noise: its one-sided PSD ``S_h`` is the model at
    ``P_LO/2`` and ``P_in/2`` (thermal ``(resp*NEP)**2``, shot ``2*q*(resp*(P_LO + P_in)/2 + n_d*I_dark)``,
    RIN ``c*(resp*P_LO/2)**2*10**(RIN/10)``). ``I + jQ`` then carries complex noise of two-sided PSD
    ``S_h``, which the levels draw as a complex envelope's ``2*S``: the returned PSD is ``S = S_h/2``
    [A^2/Hz]."""
    def model(responsivity_a_w, nep_w_rthz, lo_power_w, input_power_w, dark_current_a, **options):
        out = noise_model(responsivity_a_w, nep_w_rthz, lo_power_w * HYBRID_SPLIT, input_power_w * HYBRID_SPLIT,
                          dark_current_a, **options)
        return {k: v / 2 for k, v in out.items()} if isinstance(out, dict) else out / 2
    return model


def common_mode_gain(cmrr_db: float | None) -> float:
    """The amplitude a balanced pair leaves of a common-mode current (the direct-detection term
    ``resp*(P_in(t) + P_lo)`` and the LO's intensity noise): ``10**(-CMRR/20)``; 1 for one
    photodiode (``cmrr_db`` None)."""
    return 1.0 if cmrr_db is None else 10.0 ** (-float(cmrr_db) / 20.0)


def white_noise_spectrum(psd_a2_hz: torch.Tensor, n: int, sample_rate_hz: float, bins: tuple[int, int],
                         trials: range, pulses: int | range, seed: int, stream: int = 0,
                         dtype: torch.dtype = torch.float32, device: torch.device | str = "cpu",
                         total_pulses: int | None = None) -> torch.Tensor:
    """The rfft bins ``[k0, k1)`` of white noise with one-sided PSD ``psd_a2_hz``.

    Returns ``(len(trials), len(pulses), k1 - k0)`` complex. ``psd_a2_hz``: scalar or ``(trials, 1, 1)``.
    ``pulses``: a count or the range of a run's ``total_pulses`` (:func:`~torchladar.rng.randn_per_pulse`).
    The DC and Nyquist bins, if inside, are real with the full variance ``n*S*fs/2``.
    """
    k0, k1 = bins
    span, total = pulse_span(pulses, total_pulses)
    g = randn_per_pulse(trials, span, total, (k1 - k0, 2), seed, stream, dtype=dtype, device=device)
    spec = torch.view_as_complex(g)
    var = torch.as_tensor(psd_a2_hz, dtype=torch.float64) * (n * sample_rate_hz / 2.0)
    scale = torch.sqrt(var / 2.0).to(device=device, dtype=dtype)
    spec = spec * scale
    edges = [k for k in (0, n // 2 if n % 2 == 0 else -1) if k0 <= k < k1]
    for k in edges:
        spec[..., k - k0] = spec[..., k - k0].real * math.sqrt(2.0) + 0j
    return spec
