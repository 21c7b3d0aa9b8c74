"""The thesis's link budget (chapter 3) assembled from a configuration.

:class:`LinkBudget` evaluates the functions of :mod:`torchladar.budget` in the order of the
thesis's numerical example: beam (3-4) -> gain (3-3) -> spot (3-7) -> cross-section (3-6) ->
received power (3-2) -> direct-detection SNR (3-14) -> coherent SNR (3-19) -> pulse
compression (3-24) -> coherent integration (3-25) -> range accuracy (3-1) and resolution (3-23).
The coherent SNR's noise holds the LO's RIN when ``system.lo_rin_db_hz`` is set, suppressed by the
CMRR of a balanced pair (``receiver.balanced``; docs/physics.md, section 5).
Atmosphere: two-way extinction ``exp(-2*alpha*R)`` (``scene.extinction_per_m``) in the received
power, and turbulence (``scene.fried_parameter_m``) as the heterodyne mixing efficiency ``eta``
on the coherent signal power (:func:`torchladar.impairments.turbulence_efficiency`; the
simulation's ``A0`` carries ``sqrt(eta)``, docs/physics.md).

>>> from torchladar.link_budget import LinkBudget
>>> b = LinkBudget.thesis_example()
>>> round(b.range_resolution_m, 4)
0.5765
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

from torchladar import budget as lb
from torchladar.constants import ELECTRON_CHARGE_C
from torchladar.photodetector import lo_noise_options
from torchladar.units import db_to_ratio, dbm_to_watts, ratio_to_db, watts_to_dbm


def _coherent_noise_a2(s: Any, b: Any, lo_noise: dict, p_r: float, q: float) -> tuple[Any, float]:
    """The coherent receiver's shot noise (eq. 3-13, of ``resp*(P_lo + P_r) + I_dark``, or
    ``budget.coherent_shot_current_a``; a balanced pair: two dark currents; ``M*P_r`` for one LO on an
    M-mode receiver) and the LO's RIN in the bandwidth (0 without it) [A^2]."""
    from torchladar.impairments import collected_modes  # noqa: PLC0415

    resp, bw = s.responsivity_a_w, s.receiver_bandwidth_hz
    i_coh = b.coherent_shot_current_a
    modes = collected_modes(s)  # one LO on an M-mode receiver: M*P_r reaches the photodiode (docs/physics.md, section 9)
    if modes != 1:
        p_r = p_r * modes
    if i_coh is None:
        dark = s.dark_current_a if lo_noise["cmrr_db"] is None else 2.0 * s.dark_current_a
        i_coh = lb.photocurrent_a(resp, s.lo_power_w + p_r) + dark
    rin = 0.0
    if lo_noise["lo_rin_db_hz"] is not None:
        rin = lb.lo_rin_noise_psd_a2_hz(resp, s.lo_power_w, lo_noise["lo_rin_db_hz"], lo_noise["cmrr_db"]) * bw
    return lb.shot_noise_power_a2(i_coh, bw, q), rin


def _direct_detection_a2(s: Any, b: Any, p_r: float, q: float) -> tuple[Any, Any]:
    """The direct-detection comparison receiver's signal power (eq. 3-10) and shot noise (eq. 3-13,
    of ``resp*P + I_dark``, or ``budget.incoherent_shot_current_a``) [A^2]: a photodiode behind the
    aperture, which needs no LO to collect every mode, so ``P = M*P_r`` on an M-mode receiver."""
    from torchladar.impairments import receiver_modes  # noqa: PLC0415

    p_dd = p_r * receiver_modes(s)
    i_inc = b.incoherent_shot_current_a
    if i_inc is None:
        i_inc = lb.photocurrent_a(s.responsivity_a_w, p_dd) + s.dark_current_a
    return lb.direct_signal_power_a2(s.responsivity_a_w, p_dd), lb.shot_noise_power_a2(i_inc, s.receiver_bandwidth_hz, q)


def _mode_fields(s: Any, illuminated_area_m2: float, range_m: float) -> dict[str, Any]:
    """``receiver_modes``, ``mode_mixing_efficiency`` and ``aperture_speckle_cells`` of :class:`LinkBudget`
    (docs/physics.md, section 9)."""
    from torchladar.impairments import mode_mixing_efficiency, receiver_modes  # noqa: PLC0415

    m = receiver_modes(s)
    cells = float(lb.aperture_area_m2(s.aperture_diameter_m)) * illuminated_area_m2 / (s.wavelength_m * range_m) ** 2
    return {"receiver_modes": m,
            "mode_mixing_efficiency": mode_mixing_efficiency(m, getattr(s, "mode_combining", "single_lo")),
            "aperture_speckle_cells": cells}


@dataclass(frozen=True)
class LinkBudget:
    """Every quantity of the chapter-3 example, as floats in SI units (dB where suffixed)."""

    beamwidth_sq_rad2: float
    transmitter_gain: float
    illuminated_area_m2: float
    cross_section_m2: float
    received_power_w: float
    incoherent_signal_power_a2: float
    thermal_noise_power_a2: float
    incoherent_shot_noise_power_a2: float
    snr_incoherent_db: float
    """Direct detection of the same return (eq. 3-14), for comparison: of ``M*P_r`` on an M-mode
    receiver (``system.receiver_modes``; a photodiode needs no LO to collect every mode)."""
    coherent_signal_power_a2: float
    coherent_shot_noise_power_a2: float
    snr_coherent_db: float
    compression_gain_db: float
    integration_gain_db: float
    snr_final_db: float
    range_accuracy_m: float
    range_resolution_m: float
    near_field: bool
    snr_stretch_db: float
    """Output SNR of a linear stretch receiver (:func:`torchladar.budget.stretch_output_snr`),
    the physically derived counterpart of ``snr_final_db``."""
    turbulence_efficiency: float = 1.0
    """Heterodyne mixing efficiency through turbulence (1: ``scene.fried_parameter_m`` null)."""
    link_received_power_w: float | None = None
    """The link equation's P_r (eq. 3-2), whatever power the SNR chain is evaluated at."""
    power_source: str = "link equation"
    """Where ``received_power_w`` (the power of the SNR chain) comes from: ``link equation``, or
    ``scene.input_power_dbm`` when a scene sets the power."""
    lo_rin_noise_power_a2: float = 0.0
    """The LO's relative intensity noise in the receiver bandwidth, ``S_RIN*B`` [A^2]
    (:func:`torchladar.budget.lo_rin_noise_psd_a2_hz`; suppressed by the CMRR of a balanced pair;
    0 with ``system.lo_rin_db_hz`` null), in the coherent SNR's noise."""
    receiver_modes: int = 1
    """The spatial modes the receiver collects, ``system.receiver_modes`` (docs/physics.md, section 9):
    each carries the mean power ``received_power_w`` of a diffuse target that fills them."""
    mode_mixing_efficiency: float = 1.0
    """The heterodyne mixing efficiency against the collected ``M*P_r``
    (:func:`torchladar.impairments.mode_mixing_efficiency`): ``1/M`` with one LO (``single_lo``; the
    coherent signal is one mode's, the shot noise all M modes'), 1 for modes detected each against its
    own LO (``incoherent``; the coherent SNR is each channel's). The turbulence efficiency multiplies it."""
    aperture_speckle_cells: float | None = None
    """The speckle cells of a diffuse return in the receiver aperture, ``N_s = A_ap*A_ill/(lambda*R)**2``
    (the aperture over the speckle's coherence area ``(lambda*R)**2/A_ill``: the spatial modes the
    received field occupies; docs/physics.md, section 9). The link equation's P_r is spread over them."""

    @classmethod
    def from_config(cls, system: Any, scene: Any, budget: Any, pulses: int, receiver: Any = None) -> "LinkBudget":
        """Evaluate the budget for the ``system``, ``scene`` and ``budget`` config groups; a scene
        that sets ``scene.input_power_dbm`` has its SNR chain evaluated at that power (the link
        equation's P_r stays under ``link_received_power_w``). ``receiver``: whether the photodiodes
        are a balanced pair (None: one photodiode); the LO's RIN is ``system.lo_rin_db_hz``."""
        s, b = system, budget
        lo_noise = lo_noise_options(s, receiver)  # the LO's RIN, and a balanced pair's CMRR
        q = ELECTRON_CHARGE_C if b.electron_charge_c is None else b.electron_charge_c
        theta_sq = lb.beamwidth_sq_rad2(s.aperture_diameter_m, scene.range_m, s.wavelength_m,
                                        b.aperture_constant, b.near_field)
        gain = lb.transmitter_gain(lb.beam_solid_angle_sr(theta_sq, b.solid_angle))
        area = lb.illuminated_area_m2(scene.range_m, theta_sq)
        sigma = lb.target_cross_section_m2(scene.reflectivity, area)
        p_r = lb.received_power_w(
            s.transmit_power_w, gain, sigma, scene.range_m, lb.aperture_area_m2(s.aperture_diameter_m),
            db_to_ratio(s.optical_amplifier_gain_db), s.system_efficiency, scene.extinction_per_m)
        link_p_r = p_r
        given = getattr(scene, "input_power_dbm", None)
        if given is not None:
            p_r = dbm_to_watts(given)
        resp, bw = s.responsivity_a_w, s.receiver_bandwidth_hz
        thermal = lb.thermal_noise_power_a2(resp, s.nep_w_rthz, bw)

        sig_inc, shot_inc = _direct_detection_a2(s, b, p_r, q)

        shot_coh, rin = _coherent_noise_a2(s, b, lo_noise, p_r, q)
        sig_coh = lb.coherent_signal_power_a2(resp, p_r, s.lo_power_w, s.polarization_angle_rad,
                                              b.coherent_factor)  # one mode's P_r mixes (docs/physics.md, section 9)
        from torchladar.impairments import mixing_efficiency  # noqa: PLC0415

        eta = mixing_efficiency(s, scene)
        if eta != 1.0:  # turbulence: only the mode-matched part of the field mixes with the LO
            sig_coh = sig_coh * eta
        snr_coh = sig_coh / (thermal + shot_coh + rin)  # rin: 0.0 without RIN (x + 0.0 is x, bitwise)
        comp = lb.compression_ratio(s.chirp_bandwidth_hz, s.pulse_length_s)
        integ = lb.integration_gain(pulses)
        snr_final = snr_coh * comp * integ
        stretch = lb.stretch_output_snr(snr_coh, bw, s.pulse_length_s, s.modulation_index, pulses,
                                        s.modulation)
        near = bool(scene.range_m < lb.near_field_limit_m(s.aperture_diameter_m, s.wavelength_m))
        f = float
        return cls(
            beamwidth_sq_rad2=f(theta_sq), transmitter_gain=f(gain), illuminated_area_m2=f(area),
            cross_section_m2=f(sigma), received_power_w=f(p_r),
            incoherent_signal_power_a2=f(sig_inc), thermal_noise_power_a2=f(thermal),
            incoherent_shot_noise_power_a2=f(shot_inc),
            snr_incoherent_db=f(ratio_to_db(sig_inc / (thermal + shot_inc))),
            coherent_signal_power_a2=f(sig_coh), coherent_shot_noise_power_a2=f(shot_coh),
            snr_coherent_db=f(ratio_to_db(snr_coh)), compression_gain_db=f(ratio_to_db(comp)),
            integration_gain_db=f(ratio_to_db(integ)), snr_final_db=f(ratio_to_db(snr_final)),
            range_accuracy_m=f(lb.range_accuracy_m(s.chirp_bandwidth_hz, snr_final)),
            range_resolution_m=f(lb.range_resolution_m(s.chirp_bandwidth_hz)),
            near_field=near, snr_stretch_db=f(ratio_to_db(stretch)), turbulence_efficiency=f(eta),
            link_received_power_w=f(link_p_r), power_source="link equation" if given is None else "scene.input_power_dbm",
            lo_rin_noise_power_a2=f(rin), **_mode_fields(s, float(area), scene.range_m),
        )

    def modes_warning(self) -> str | None:
        """Why the multimode model overstates the collected power here (None: it does not): it gives each
        of the M modes the mean power P_r (docs/physics.md, section 9), which a diffuse return can only
        have in modes that its speckle fills, ``N_s`` of them (:attr:`aperture_speckle_cells`), and then
        with P_r the power of the whole aperture: more modes than ``max(1, N_s)`` collect power it does not send."""
        m, cells = self.receiver_modes, self.aperture_speckle_cells
        if m == 1 or cells is None or m <= max(1.0, cells):
            return None
        return (f"system.receiver_modes = {m} exceeds the {cells:.2g} speckle cells that a diffuse return fills in "
                f"the aperture (A_ap*A_ill/(lambda*R)^2): the model gives each mode the link budget's P_r, as a "
                f"single-mode receiver has it, so the modes beyond {max(1.0, cells):.2g} collect power that the "
                f"return does not send ({m}*P_r collected, {ratio_to_db(m / max(1.0, cells)):.1f} dB more than "
                "the aperture holds); set scene.input_power_dbm to the power per mode you mean "
                "(docs/physics.md, section 9)")

    @classmethod
    def thesis_example(cls, convention: str = "physical", pulses: int = 10) -> "LinkBudget":
        """The chapter-3 example from ``torchladar/conf/`` (``convention``: ``physical`` or ``thesis``)."""
        from torchladar.compose import compose  # noqa: PLC0415 - Hydra's compose API, not the app

        cfg = compose(["system=thesis_link_budget", "scene=thesis_600km", f"budget={convention}",
                       f"sim.pulses={pulses}"])
        return cls.from_config(cfg.system, cfg.scene, cfg.budget, pulses, cfg.receiver)

    RESULT_KEYS = ("received_power_w", "snr_incoherent_db", "snr_coherent_db", "compression_gain_db",
                   "integration_gain_db", "snr_final_db", "range_accuracy_m", "range_resolution_m")

    def results(self) -> dict[str, float]:
        """The ``budget`` keys of results.json (docs/conventions.md), headline figures first."""
        d = asdict(self)
        head = {k: d.pop(k) for k in self.RESULT_KEYS}
        return {**head, **d}

    def table(self) -> str:
        """A readable table of the budget."""
        rows = [
            ("beamwidth^2 theta_T^2 (3-4)", f"{self.beamwidth_sq_rad2:.4g} rad^2",
             "near field" if self.near_field else "far field"),
            ("transmitter gain G_t (3-3)", f"{self.transmitter_gain:.4g}", ""),
            ("illuminated area A_ill (3-7)", f"{self.illuminated_area_m2:.4g} m^2", ""),
            ("cross-section sigma (3-6)", f"{self.cross_section_m2:.4g} m^2", ""),
            ("received power P_r (3-2)", f"{self.link_received_power_w or self.received_power_w:.4g} W",
             f"{watts_to_dbm(self.link_received_power_w or self.received_power_w):.2f} dBm"),
            ("direct: signal power (3-10)", f"{self.incoherent_signal_power_a2:.4g} A^2", ""),
            ("thermal noise (3-12)", f"{self.thermal_noise_power_a2:.4g} A^2", ""),
            ("direct: shot noise (3-13)", f"{self.incoherent_shot_noise_power_a2:.4g} A^2", ""),
            ("direct-detection SNR (3-14)", f"{self.snr_incoherent_db:.2f} dB", ""),
            ("coherent: signal power", f"{self.coherent_signal_power_a2:.4g} A^2", ""),
            ("coherent: shot noise (3-13)", f"{self.coherent_shot_noise_power_a2:.4g} A^2", ""),
            *([("coherent: LO RIN", f"{self.lo_rin_noise_power_a2:.4g} A^2", "(resp*P_lo)^2*RIN*B")]
              if self.lo_rin_noise_power_a2 else []),
            ("coherent SNR (3-19)", f"{self.snr_coherent_db:.2f} dB", ""),
            ("compression gain B*T (3-24)", f"{self.compression_gain_db:.2f} dB", ""),
            ("integration gain N (3-25)", f"{self.integration_gain_db:.2f} dB", ""),
            ("final SNR (thesis method)", f"{self.snr_final_db:.2f} dB", ""),
            ("range accuracy (3-1)", f"{self.range_accuracy_m:.4g} m", ""),
            ("range resolution (3-23)", f"{self.range_resolution_m:.4g} m", ""),
            ("stretch-receiver output SNR", f"{self.snr_stretch_db:.2f} dB", "B_rec*T, one sideband"),
        ]
        if self.power_source != "link equation":
            rows.insert(5, ("power of the SNR chain below", f"{self.received_power_w:.4g} W",
                            f"{watts_to_dbm(self.received_power_w):.2f} dBm ({self.power_source})"))
        if self.receiver_modes != 1:
            rows.insert(11, ("receiver modes M, mixing efficiency", f"{self.receiver_modes}, "
                             f"{ratio_to_db(self.mode_mixing_efficiency):.2f} dB",
                             "of the collected M*P_r (1/M: one LO mode)"))
            rows.insert(12, ("speckle cells in the aperture N_s", f"{self.aperture_speckle_cells:.3g}",
                             "A_ap*A_ill/(lambda*R)^2: the modes a diffuse return fills"))
        if self.turbulence_efficiency != 1.0:
            rows.insert(11, ("turbulence mixing efficiency", f"{ratio_to_db(self.turbulence_efficiency):.2f} dB",
                             "[1 + (D/r0)^(5/3)]^(-6/5), on the coherent signal"))
        w = max(len(r[0]) for r in rows)
        return "\n".join(f"  {a:<{w}}  {b:>16}  {c}".rstrip() for a, b, c in rows)
