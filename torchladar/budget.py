"""Link budget of the thesis's chapter 3 (and eqs. 2-6, 2-7, 2-9) as broadcasting functions.

Every function takes floats or tensors and returns a tensor; Python numbers become float64,
tensors keep their floating dtype, so a sweep of 10^4 parameter values is one call::

    >>> import torch
    >>> lo = torch.logspace(-6, -1, 10_000, dtype=torch.float64)
    >>> snr = coherent_snr(responsivity_a_w=0.7, received_power_w=2e-13, lo_power_w=lo,
    ...                    nep_w_rthz=2.4e-11, bandwidth_hz=800e6)
    >>> snr.shape
    torch.Size([10000])

Units: powers of optical signals in W, electrical "powers" in A^2 (current squared into 1
ohm, the thesis's convention), bandwidths in Hz, lengths in m, angles in rad, solid angles in sr.

Where the thesis and physics differ (see ``docs/reproduction.md``):

* Beam solid angle. Eq. 3-3 writes ``G_t = 4*pi/theta_T**2`` while eq. 3-7 takes the spot
  as a disc of diameter ``R*theta_T`` (area ``pi*R**2*theta_T**2/4``). Together they put only
  ``pi/4`` of the transmitted power on the spot. The default (``solid_angle="cone"``) uses the
  solid angle of that cone, ``Omega_T = pi*theta_T**2/4``, so ``G_t = 4*pi/Omega_T`` and the
  spot receives all of ``P_t``; ``solid_angle="theta_squared"`` is the thesis's eq. 3-3.
* Coherent signal power. Eq. 3-16 gives the IF current ``2*resp*sqrt(P_r*P_lo)*cos(...)``;
  its mean square (the electrical power into 1 ohm) is ``2*resp**2*P_r*P_lo``. Eq. 3-19 uses
  ``resp**2*P_r*P_lo``. The default is the mean square (``coherent_factor=2``), the same quantity
  the simulation measures at the photodiode output; ``coherent_factor=1`` is eq. 3-19.
"""

from __future__ import annotations

import math

import torch

from torchladar.constants import ELECTRON_CHARGE_C, PLANCK_J_S, SPEED_OF_LIGHT_M_S
from torchladar.waveform import envelope_harmonics

Number = float | torch.Tensor


def _t(x: Number) -> torch.Tensor:
    """Float64 tensor for Python numbers and integer tensors; floating tensors unchanged."""
    if isinstance(x, torch.Tensor):
        return x if x.is_floating_point() else x.to(torch.float64)
    return torch.as_tensor(x, dtype=torch.float64)


# ---------------------------------------------------------------- geometry and gain (3-2 .. 3-7)


def aperture_area_m2(diameter_m: Number) -> torch.Tensor:
    """Area of a circular aperture, ``A_ap = pi*D**2/4`` [m^2]."""
    return math.pi * _t(diameter_m) ** 2 / 4.0


def near_field_limit_m(diameter_m: Number, wavelength_m: Number) -> torch.Tensor:
    """Range below which an aperture of diameter D is in its near field, ``2*D**2/lambda`` [m]."""
    return 2.0 * _t(diameter_m) ** 2 / _t(wavelength_m)


def beamwidth_sq_rad2(
    diameter_m: Number,
    range_m: Number,
    wavelength_m: Number,
    aperture_constant: Number = 1.0,
    near_field: bool = True,
) -> torch.Tensor:
    """Squared full beamwidth of the transmitter, eq. 3-4 [rad^2].

    ``theta_T**2 = (K_a*D/R)**2 + (K_a*lambda/D)**2``; with ``near_field=False`` only the
    diffraction (far-field) term ``(K_a*lambda/D)**2`` is kept.
    """
    k_a, d = _t(aperture_constant), _t(diameter_m)
    far = (k_a * _t(wavelength_m) / d) ** 2
    if not near_field:
        return far
    return (k_a * d / _t(range_m)) ** 2 + far


def beam_solid_angle_sr(beamwidth_sq: Number, solid_angle: str = "cone") -> torch.Tensor:
    """Solid angle of the transmit beam [sr] from its squared full beamwidth.

    ``"cone"``: ``pi*theta**2/4`` (a cone of full angle theta, small-angle limit; consistent
    with eq. 3-7's spot area). ``"theta_squared"``: ``theta**2``, as eq. 3-3 is written.
    """
    if solid_angle == "cone":
        return math.pi * _t(beamwidth_sq) / 4.0
    if solid_angle == "theta_squared":
        return _t(beamwidth_sq)
    raise ValueError(f"solid_angle={solid_angle!r} is invalid: use 'cone' or 'theta_squared'")


def transmitter_gain(solid_angle_sr: Number) -> torch.Tensor:
    """Transmitter antenna gain, eq. 3-3: ``G_t = 4*pi/Omega_T`` (dimensionless)."""
    return 4.0 * math.pi / _t(solid_angle_sr)


def illuminated_area_m2(range_m: Number, beamwidth_sq: Number) -> torch.Tensor:
    """Spot area of the beam on an extended target, eq. 3-7: ``pi*R**2*theta_T**2/4`` [m^2]."""
    return math.pi * _t(range_m) ** 2 * _t(beamwidth_sq) / 4.0


def target_cross_section_m2(
    reflectivity: Number, illuminated_area: Number, scattering_solid_angle_sr: Number = math.pi
) -> torch.Tensor:
    """Effective target cross-section, eq. 3-5: ``sigma = 4*pi/Omega*rho*A_ill`` [m^2].

    The default ``Omega = pi`` sr is the Lambertian case, eq. 3-6: ``sigma = 4*rho*A_ill``.
    """
    return 4.0 * math.pi / _t(scattering_solid_angle_sr) * _t(reflectivity) * _t(illuminated_area)


def received_power_w(
    transmit_power_w: Number,
    transmitter_gain: Number,
    cross_section_m2: Number,
    range_m: Number,
    aperture_area_m2: Number,
    amplifier_gain: Number = 1.0,
    system_efficiency: Number = 1.0,
    extinction_per_m: Number = 0.0,
) -> torch.Tensor:
    """Radar range equation, eq. 3-2, with two-way atmospheric extinction ``exp(-2*alpha*R)``.

    ``P_r = P_t*G_t/(4*pi*R**2) * sigma*G_a/(4*pi*R**2) * A_ap * eta_sys * exp(-2*alpha*R)`` [W].
    """
    r = _t(range_m)
    spreading = (4.0 * math.pi * r**2) ** 2
    return (
        _t(transmit_power_w) * _t(transmitter_gain) * _t(cross_section_m2) * _t(amplifier_gain)
        * _t(aperture_area_m2) * _t(system_efficiency) * torch.exp(-2.0 * _t(extinction_per_m) * r)
        / spreading
    )


# ------------------------------------------------------------- photodetection and noise (3-8 .. 3-19)


def photocurrent_a(responsivity_a_w: Number, power_w: Number) -> torch.Tensor:
    """Mean photocurrent, eqs. 3-8 and 3-9: ``i = resp*P`` [A]."""
    return _t(responsivity_a_w) * _t(power_w)


def direct_signal_power_a2(responsivity_a_w: Number, received_power_w: Number) -> torch.Tensor:
    """Electrical signal power of direct detection, eq. 3-10: ``resp**2*P_r**2`` [A^2]."""
    return photocurrent_a(responsivity_a_w, received_power_w) ** 2


def coherent_signal_power_a2(
    responsivity_a_w: Number,
    received_power_w: Number,
    lo_power_w: Number,
    polarization_angle_rad: Number = 0.0,
    coherent_factor: Number = 2.0,
) -> torch.Tensor:
    """Mean-square IF current of heterodyne detection [A^2].

    ``coherent_factor*resp**2*P_r*P_lo*cos(gamma/2)**2``: with the default factor 2 this is the
    mean square of eq. 3-16's cross term; factor 1 is the numerator of eq. 3-19.
    """
    pol = torch.cos(_t(polarization_angle_rad) / 2.0) ** 2
    return _t(coherent_factor) * _t(responsivity_a_w) ** 2 * _t(received_power_w) * _t(lo_power_w) * pol


def thermal_noise_power_a2(
    responsivity_a_w: Number, nep_w_rthz: Number, bandwidth_hz: Number
) -> torch.Tensor:
    """Thermal noise from the detector's NEP, eq. 3-12: ``resp**2*NEP**2*B`` [A^2]."""
    return (_t(responsivity_a_w) * _t(nep_w_rthz)) ** 2 * _t(bandwidth_hz)


def shot_noise_power_a2(
    current_a: Number, bandwidth_hz: Number, electron_charge_c: Number = ELECTRON_CHARGE_C
) -> torch.Tensor:
    """Shot noise of a mean current I, eq. 3-13 (and 2-13): ``2*q*I*B`` [A^2]."""
    return 2.0 * _t(electron_charge_c) * _t(current_a) * _t(bandwidth_hz)


def incoherent_snr(
    responsivity_a_w: Number,
    received_power_w: Number,
    nep_w_rthz: Number,
    bandwidth_hz: Number,
    dark_current_a: Number = 0.0,
    shot_current_a: Number | None = None,
    electron_charge_c: Number = ELECTRON_CHARGE_C,
) -> torch.Tensor:
    """SNR of direct detection at the photodiode output, eq. 3-14 (a ratio, not dB).

    The shot-noise current is ``resp*P_r + I_dark`` unless ``shot_current_a`` is given (the
    thesis states ``I_incident = 1 uA`` instead of computing it).
    """
    if shot_current_a is None:
        shot_current_a = photocurrent_a(responsivity_a_w, received_power_w) + _t(dark_current_a)
    noise = thermal_noise_power_a2(responsivity_a_w, nep_w_rthz, bandwidth_hz) + shot_noise_power_a2(
        shot_current_a, bandwidth_hz, electron_charge_c
    )
    return direct_signal_power_a2(responsivity_a_w, received_power_w) / noise


def coherent_snr(
    responsivity_a_w: Number,
    received_power_w: Number,
    lo_power_w: Number,
    nep_w_rthz: Number,
    bandwidth_hz: Number,
    dark_current_a: Number = 0.0,
    polarization_angle_rad: Number = 0.0,
    coherent_factor: Number = 2.0,
    shot_current_a: Number | None = None,
    electron_charge_c: Number = ELECTRON_CHARGE_C,
    lo_rin_db_hz: Number | None = None,
    cmrr_db: Number | None = None,
) -> torch.Tensor:
    """SNR of heterodyne detection at the photodiode output, eq. 3-19 (a ratio).

    Signal: :func:`coherent_signal_power_a2`. Noise: thermal (3-12) plus the shot noise of the
    mean current ``resp*(P_lo + P_r) + I_dark`` (3-13) in the receiver bandwidth, unless
    ``shot_current_a`` is given; with ``lo_rin_db_hz`` the LO's RIN ``S_RIN*B``
    (:func:`lo_rin_noise_psd_a2_hz`). ``cmrr_db`` None: one photodiode; a number: a balanced pair
    (its RIN suppressed by the CMRR, its two dark currents ``2*I_dark`` in the shot noise).
    """
    if shot_current_a is None:
        dark = _t(dark_current_a) if cmrr_db is None else 2.0 * _t(dark_current_a)
        shot_current_a = photocurrent_a(responsivity_a_w, _t(lo_power_w) + _t(received_power_w)) + dark
    noise = thermal_noise_power_a2(responsivity_a_w, nep_w_rthz, bandwidth_hz) + shot_noise_power_a2(
        shot_current_a, bandwidth_hz, electron_charge_c
    )
    if lo_rin_db_hz is not None:
        noise = noise + lo_rin_noise_psd_a2_hz(responsivity_a_w, lo_power_w, lo_rin_db_hz, cmrr_db) * _t(bandwidth_hz)
    signal = coherent_signal_power_a2(
        responsivity_a_w, received_power_w, lo_power_w, polarization_angle_rad, coherent_factor
    )
    return signal / noise


def noise_psd_a2_hz(
    responsivity_a_w: Number,
    nep_w_rthz: Number,
    mean_current_a: Number,
    electron_charge_c: Number = ELECTRON_CHARGE_C,
) -> torch.Tensor:
    """One-sided PSD of the photodiode's white current noise [A^2/Hz].

    ``S = (resp*NEP)**2 + 2*q*I``: eqs. 3-12 and 3-13 per hertz. Band-limited to the receiver
    bandwidth it gives their sum; the simulation draws its noise from this PSD.
    """
    return (_t(responsivity_a_w) * _t(nep_w_rthz)) ** 2 + 2.0 * _t(electron_charge_c) * _t(mean_current_a)


def lo_rin_noise_psd_a2_hz(
    responsivity_a_w: Number, lo_power_w: Number, rin_db_hz: Number, cmrr_db: Number | None = None
) -> torch.Tensor:
    """One-sided PSD of the current noise of the LO's relative intensity noise [A^2/Hz].

    RIN is the one-sided PSD of the LO power's relative fluctuation ``dP/P_lo`` [1/Hz], so the
    photocurrent ``resp*P_lo*(1 + dP/P_lo)`` carries ``S_RIN = (resp*P_lo)**2*10**(RIN/10)``,
    taken as white over the IF band. A balanced pair (``cmrr_db`` a number) subtracts it as a
    common-mode current: ``S_RIN*10**(-CMRR/10)``.

    >>> round(float(lo_rin_noise_psd_a2_hz(1.0, 1e-3, -150.0)), 30)  # (1 mA)^2 * 1e-15
    1e-21
    """
    psd = (_t(responsivity_a_w) * _t(lo_power_w)) ** 2 * 10.0 ** (_t(rin_db_hz) / 10.0)
    return psd if cmrr_db is None else psd * 10.0 ** (-_t(cmrr_db) / 10.0)


def optimum_lo_power_w(
    responsivity_a_w: Number,
    nep_w_rthz: Number,
    rin_db_hz: Number,
    dark_current_a: Number = 0.0,
    received_power_w: Number = 0.0,
    cmrr_db: Number | None = None,
    electron_charge_c: Number = ELECTRON_CHARGE_C,
) -> torch.Tensor:
    """The LO power that maximises the heterodyne SNR when the LO has RIN [W].

    The SNR is ``c*resp**2*P_r*P_lo / (B*(a + b*P_lo + r*P_lo**2))`` with ``a = (resp*NEP)**2 +
    2*q*(resp*P_r + I_dark)``, ``b = 2*q*resp`` and ``r = resp**2*10**(RIN/10)`` (a balanced pair:
    ``x 10**(-CMRR/10)``, and ``2*I_dark``); it peaks at ``P_opt = sqrt(a/r)``, where the RIN equals
    the thermal (and signal, dark-current shot) noise, at ``c*resp**2*P_r/(B*(b + 2*sqrt(a*r)))``:
    the shot-noise limit ``c*resp**2*P_r/(B*b)`` times ``1/(1 + 2*sqrt(a*r)/b)``. Without RIN the
    SNR rises to the shot-noise limit and has no optimum.
    """
    dark = _t(dark_current_a) if cmrr_db is None else 2.0 * _t(dark_current_a)
    a = (_t(responsivity_a_w) * _t(nep_w_rthz)) ** 2 + 2.0 * _t(electron_charge_c) * (
        _t(responsivity_a_w) * _t(received_power_w) + dark)
    r = lo_rin_noise_psd_a2_hz(responsivity_a_w, 1.0, rin_db_hz, cmrr_db)
    return torch.sqrt(a / r)


# -------------------------------------------------------- pulse compression and integration (3-20 .. 3-25)


def compression_ratio(bandwidth_hz: Number, pulse_length_s: Number) -> torch.Tensor:
    """Pulse-compression ratio, eq. 3-24: ``CR = T/tau = T*B`` (tau = 1/B)."""
    return _t(bandwidth_hz) * _t(pulse_length_s)


def integration_gain(pulses: Number) -> torch.Tensor:
    """Gain of coherent integration of N pulses, eq. 3-25: N (as a ratio)."""
    return _t(pulses)


def range_accuracy_m(bandwidth_hz: Number, snr: Number) -> torch.Tensor:
    """RMS range error, eq. 3-1: ``sigma_R = c/(2*B*sqrt(2*SNR))`` [m] (valid for SNR > 10)."""
    return SPEED_OF_LIGHT_M_S / (2.0 * _t(bandwidth_hz) * torch.sqrt(2.0 * _t(snr)))


def range_resolution_m(bandwidth_hz: Number) -> torch.Tensor:
    """Range resolution, eq. 3-23: ``Delta_R = c/(2*k*T) = c/(2*B)`` [m]."""
    return SPEED_OF_LIGHT_M_S / (2.0 * _t(bandwidth_hz))


def beat_frequency_hz(range_m: Number, chirp_rate_hz_s: Number, gate_m: Number = 0.0) -> torch.Tensor:
    """Beat frequency after dechirping, eq. 3-22 inverted: ``f_b = 2*k*(R - R_gate)/c`` [Hz]."""
    return 2.0 * _t(chirp_rate_hz_s) * (_t(range_m) - _t(gate_m)) / SPEED_OF_LIGHT_M_S


def range_from_beat_m(beat_hz: Number, chirp_rate_hz_s: Number, gate_m: Number = 0.0) -> torch.Tensor:
    """Range from the beat frequency, eq. 3-22: ``R = R_gate + c*f_b/(2*k)`` [m].

    (The thesis's eq. 4-13 drops the factor 2.)
    """
    return _t(gate_m) + SPEED_OF_LIGHT_M_S * _t(beat_hz) / (2.0 * _t(chirp_rate_hz_s))


# ---------------------------------------------------------------- CNR and image SNR (2-6, 2-7, 2-9)


def photon_energy_j(wavelength_m: Number) -> torch.Tensor:
    """``h*nu = h*c/lambda`` [J]."""
    return PLANCK_J_S * SPEED_OF_LIGHT_M_S / _t(wavelength_m)


def cnr_glint(
    quantum_efficiency: Number,
    peak_power_w: Number,
    wavelength_m: Number,
    bandwidth_hz: Number,
    transmitter_gain: Number,
    cross_section_m2: Number,
    aperture_area_m2: Number,
    range_m: Number,
    efficiency: Number = 1.0,
    extinction_per_m: Number = 0.0,
) -> torch.Tensor:
    """Shot-noise-limited CNR of a glint target, eq. 2-6 (a ratio).

    ``eta*P_T/(h*nu*B) * G_T/(4*pi*R**2) * sigma_c*A_R/(4*pi*R**2) * eps * exp(-2*alpha*R)``.
    """
    r = _t(range_m)
    return (
        _t(quantum_efficiency) * _t(peak_power_w) / (photon_energy_j(wavelength_m) * _t(bandwidth_hz))
        * _t(transmitter_gain) / (4.0 * math.pi * r**2)
        * _t(cross_section_m2) * _t(aperture_area_m2) / (4.0 * math.pi * r**2)
        * _t(efficiency) * torch.exp(-2.0 * _t(extinction_per_m) * r)
    )


def cnr_speckle(
    quantum_efficiency: Number,
    peak_power_w: Number,
    wavelength_m: Number,
    bandwidth_hz: Number,
    reflectivity: Number,
    aperture_area_m2: Number,
    range_m: Number,
    efficiency: Number = 1.0,
    extinction_per_m: Number = 0.0,
) -> torch.Tensor:
    """Shot-noise-limited CNR of a speckle (diffuse) target, eq. 2-7 (a ratio).

    ``eta*P_T/(h*nu*B) * rho*A_R/(pi*R**2) * eps * exp(-2*alpha*R)``.
    """
    r = _t(range_m)
    return (
        _t(quantum_efficiency) * _t(peak_power_w) / (photon_energy_j(wavelength_m) * _t(bandwidth_hz))
        * _t(reflectivity) * _t(aperture_area_m2) / (math.pi * r**2)
        * _t(efficiency) * torch.exp(-2.0 * _t(extinction_per_m) * r)
    )


def image_snr(cnr: Number, saturation_snr: Number = math.inf) -> torch.Tensor:
    """Intensity-image SNR, eq. 2-9: ``(CNR/2)/(1 + 1/CNR + CNR/(2*SNR_sat))``.

    ``saturation_snr=inf`` is a glint target (eq. 2-10), ``1`` a speckle target (eq. 2-11).
    """
    c = _t(cnr)
    return (c / 2.0) / (1.0 + 1.0 / c + c / (2.0 * _t(saturation_snr)))


# ------------------------------------------------------------ output SNR of the stretch receiver


def sideband_fraction(modulation_index: Number, modulation: str = "field") -> torch.Tensor:
    """Fraction of the IF signal power in one chirp sideband.

    A sideband carries ``(c1/2)**2`` of the power, ``c1`` the first harmonic's amplitude of the
    field envelope (unit mean power, :func:`~torchladar.waveform.envelope_harmonics`). Field
    modulation ``[1 + a*m]`` (eq. 4-2): ``c1 = a/sqrt(1 + a**2/2)``, so ``(a**2/4)/(1 + a**2/2)``.
    Intensity modulation (``P ~ 1 + a*m``): the field is ``sqrt(1 + a*m)``, whose ``c1`` has no
    elementary form but at ``a = 1`` (``sqrt(2)*|cos(theta/2)|``: ``c1 = 4*sqrt(2)/(3*pi)``, a
    sideband ``8/(9*pi**2) = 0.0901``); it is taken from the envelope's harmonics, computed as
    the simulation's envelope is (``a**2/16``, its second-order value, is 1.59 dB low at ``a = 1``).
    """
    a = _t(modulation_index)
    if modulation == "field":
        return (a**2 / 4.0) / (1.0 + a**2 / 2.0)
    if modulation == "intensity":
        c1 = envelope_harmonics(a, "intensity")[1]
        return (c1.square() / 4.0).reshape(a.shape).to(a.dtype)
    raise ValueError(f"modulation={modulation!r} is invalid: use 'field' or 'intensity'")


def stretch_output_snr(
    photodiode_snr: Number,
    receiver_bandwidth_hz: Number,
    pulse_length_s: Number,
    modulation_index: Number,
    pulses: Number = 1,
    modulation: str = "field",
) -> torch.Tensor:
    """Output SNR of a linear stretch receiver with the target on a bin centre (a ratio).

    The photodiode SNR is the IF power over the noise ``S*B_rec``. One chirp sideband,
    dechirped and transformed over the pulse length T, puts its energy ``P_sb*T`` into one
    bin, where the noise is the one-sided PSD S (the output SNR of docs/conventions.md,
    ``|Y_s|**2/E|Y_n|**2``):

    ``SNR_out = SNR_pd * B_rec * T * sideband_fraction * N``.

    This is the linear (iq) receiver, and the envelope receiver far above its threshold. It is
    what the thesis's ``SNR_coh + 10*log10(B*T) + 10*log10(N)`` should be: the processing gain
    is set by the noise bandwidth B_rec, not the chirp bandwidth B, and only a sideband of the
    AM signal carries the chirp.
    """
    return (
        _t(photodiode_snr) * _t(receiver_bandwidth_hz) * _t(pulse_length_s)
        * sideband_fraction(modulation_index, modulation) * _t(pulses)
    )
