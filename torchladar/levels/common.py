"""What every fidelity level shares: the scene's delays and phases, the IF amplitude, the
envelope's chirp harmonics, the front end's equivalent baseband response, and the noise PSD.

Conventions (``docs/conventions.md``, and :mod:`torchladar.photodetector`): the IF current is
``A0*e(t - dtau)*cos(2*pi*f_IF*t + theta)`` with ``A0 = 2*resp*cos(gamma/2)*sqrt(P_lo*P_in)``
(times the RF amplifier's voltage gain), ``e`` the modulation envelope of unit mean power and
``theta = phi - 2*pi*f_c*dtau`` (``f_c`` the passband level's stand-in carrier: every level
keeps this phase so that all of them agree sample by sample). Its complex envelope about f_IF
is ``A0*e*exp(j*theta)``; real white noise of one-sided PSD S becomes complex noise of
two-sided PSD 2S.

Impairments (:mod:`torchladar.impairments`, :attr:`Setup.impairments`): turbulence scales ``A0``
by ``sqrt(eta)``; Doppler moves the IF to ``f_IF + f_D`` and ``theta`` to ``phi - 2*pi*(f_c +
f_D)*dtau`` (the field's carrier is ``f_c + f_D``); the target factor ``g[trial, pulse]`` and the
laser phase ``exp(j*dphi)`` are applied by each level to its IF term. :attr:`Setup.noise_free` is
False when an impairment draws random numbers (the trials differ); :attr:`Setup.psd_zero` says
whether the receiver noise is drawn.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import torch
from omegaconf import OmegaConf

from torchladar.filters import band_mask
from torchladar.photodetector import (HYBRID_SPLIT, common_mode_gain, is_homodyne, lo_noise_options, noise_options,
                                      noise_psd_terms_a2_hz, photodiode_noise_psd_a2_hz, quadrature_noise)
from torchladar.levels.scene_cache import scene_key
from torchladar.rng import pulse_span
from torchladar.scene import Scene
from torchladar.units import db_to_amplitude, ratio_to_db
from torchladar.waveform import (ChirpNonlinearity, chirp_gate, chirp_nonlinearity, chirp_phase_cycles,
                                 chirp_rate_hz_s, envelope_harmonics, is_fmcw, periodic_sweep_phase_cycles,
                                 window_length_s, window_start_s)


def _typed(node):
    """A structured-config node as its dataclass instance; anything else (an untyped DictConfig, a
    namespace of tensors from :mod:`torchladar.differentiable`) as it is."""
    structured = OmegaConf.is_config(node) and OmegaConf.get_type(node) not in (dict, None)
    return OmegaConf.to_object(node) if structured else node


@dataclass
class Setup:
    """The configuration and scene of a run, with the quantities all levels derive from them."""

    cfg: Any
    scene: Scene
    device: torch.device
    dtype: torch.dtype
    direction: str | None = None  # "up" or "down": this level's chirp (default: system.chirp_direction)
    noiseless: bool = False  # no receiver noise whatever ``sim`` says (the exact mean, levels/exact_mean.py)

    @cached_property
    def system(self):
        """The ``system`` group, the transceiver hardware, as a typed
        :class:`~torchladar.config.SystemConfig` read once from the composed config (its keys are
        read in every stage of a level; a DictConfig lookup costs microseconds each)."""
        return _typed(self.cfg.system)

    @cached_property
    def sim(self):
        """The ``sim`` group, how the scene is computed, as a typed :class:`~torchladar.config.SimConfig`."""
        return _typed(self.cfg.sim)

    @cached_property
    def scene_key(self) -> str | None:
        """What this setup's per-scene values depend on (:func:`~torchladar.levels.scene_cache.scene_key`)."""
        return scene_key(self)

    @property
    def detector(self) -> str:
        """``receiver.detector``: ``envelope`` or ``iq``."""
        return self.cfg.receiver.detector

    @property
    def cdtype(self) -> torch.dtype:
        return torch.complex64 if self.dtype == torch.float32 else torch.complex128

    @property
    def chirp_rate_hz_s(self) -> float:
        return chirp_rate_hz_s(self.system)

    @cached_property
    def chirp_error(self) -> ChirpNonlinearity | None:
        """The transmitted chirp's frequency error (``system.chirp_nonlinearity_model``,
        :func:`~torchladar.waveform.chirp_nonlinearity`); None: a linear chirp. The sampled levels
        add it to the transmitted chirp (and :class:`~torchladar.stages.Dechirp` to its reference
        with ``system.reference_correction``)."""
        return chirp_nonlinearity(self.system)

    @property
    def sweep_direction(self) -> str:
        """The chirp this level transmits: ``up`` or ``down`` (``up_down`` runs one level of each)."""
        d = self.direction or self.system.chirp_direction
        return "up" if d == "up_down" else d

    @property
    def sweep(self) -> tuple[float, float]:
        """``(start_hz, rate_hz_s)`` of the transmitted chirp, the rate signed: up from
        ``chirp_start_hz`` at ``+B/T``, or down from the stop frequency at ``-B/T`` (same band)."""
        return self.sweep_of(self.sweep_direction)

    def sweep_of(self, direction: str) -> tuple[float, float]:
        """``(start_hz, rate_hz_s)`` of an ``up`` or a ``down`` chirp (:attr:`sweep`)."""
        s = self.system
        if direction == "down":
            return s.chirp_start_hz + s.chirp_bandwidth_hz, -self.chirp_rate_hz_s
        return s.chirp_start_hz, self.chirp_rate_hz_s

    @property
    def fmcw(self) -> bool:
        """``system.waveform = fmcw``: the sweeps back to back (docs/physics.md, section 10)."""
        return is_fmcw(self.system)

    def transmitted_phase(self, tr: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The transmitted chirp's wrapped phase [cycles] and its gate (1 where it is on) at the times
        ``tr = t - dtau`` since this level's pulse began, float64. The thesis's pulse: the chirp on
        ``0 <= tr <= T`` and off elsewhere. FMCW: on everywhere, ``tr < 0`` the previous sweep's tail
        (a triangle's the other direction, :func:`~torchladar.waveform.periodic_sweep_phase_cycles`)."""
        s = self.system
        if not self.fmcw:
            return (chirp_phase_cycles(tr, *self.sweep, s.chirp_phase_rad, self.chirp_error),
                    chirp_gate(tr, s.pulse_length_s))
        sweeps = (self.sweep,)
        if s.sweep == "triangle":
            sweeps = (self.sweep, self.sweep_of("up" if self.sweep_direction == "down" else "down"))
        cycles = periodic_sweep_phase_cycles(tr, sweeps, s.pulse_length_s, s.chirp_phase_rad, self.chirp_error)
        return cycles, torch.ones_like(cycles)

    def transmitted_chirp(self, tr: torch.Tensor, phase: tuple[torch.Tensor, torch.Tensor] | None = None
                          ) -> torch.Tensor:
        """The transmitted chirp ``m(tr) = cos(2*pi*cycles)*gate`` (:meth:`transmitted_phase`), float64:
        the thesis's pulse is :func:`~torchladar.waveform.chirp` itself (bitwise), FMCW the sweeps back
        to back (its gate is 1). ``phase``: :meth:`transmitted_phase` of ``tr``, when the caller has it."""
        cycles, gate = self.transmitted_phase(tr) if phase is None else phase
        return torch.cos(2 * math.pi * cycles) * gate

    @property
    def direction_pulses(self) -> range:
        """The pulses this level transmits: all, or up_down's even (up) or odd (down) pulses."""
        total = int(self.sim.pulses)
        if self.system.chirp_direction != "up_down":
            return range(total)
        return range(1, total, 2) if self.sweep_direction == "down" else range(0, total, 2)

    @property
    def mirror(self) -> bool:
        """A down chirp's I/Q beat is at ``-|k|*dtau``: the levels conjugate the dechirped I/Q
        signal so that every range window is ``(0, f_LPF2]`` (the envelope's real beat needs none)."""
        return self.sweep_direction == "down"

    @property
    def beat_doppler_hz(self) -> float:
        """How far Doppler moves this level's beat: ``+f_D`` (up) or ``-f_D`` (down, mirrored) for
        the I/Q receiver; 0 for the envelope receiver, whose detector discards the IF carrier."""
        if self.detector != "iq" or self.doppler_hz == 0.0:
            return 0.0
        return -self.doppler_hz if self.mirror else self.doppler_hz

    @cached_property
    def range_window(self):
        """``receiver.window`` as a :class:`~torchladar.windows.RangeWindow`; None for ``rect``."""
        from torchladar.windows import range_window

        return range_window(self.cfg.receiver)

    def windowed(self, bins: torch.Tensor) -> torch.Tensor:
        """Range-window bins ``(..., K)`` with the range window applied (as they are for ``rect``)."""
        return bins if self.range_window is None else self.range_window(bins)

    @property
    def window_s(self) -> float:
        """The processed window ``T_w`` [s] (:func:`~torchladar.waveform.window_length_s`): the pulse ``T``,
        or ``system.processing_window_s`` of a longer pulse; the sampled levels' pulse of samples."""
        return window_length_s(self.system)

    @property
    def window_start_s(self) -> float:
        """Where the processed window starts after the gate [s]: 0 (the thesis's), or ``T - T_w`` for a pulse
        longer than the window (its last ``T_w`` of the reference: a return delayed by up to ``T - T_w``
        covers it, :func:`~torchladar.waveform.window_start_s`)."""
        return window_start_s(self.system)

    def window_times(self, n: int, sample_rate_hz: float) -> torch.Tensor:
        """The window's sample times after the gate [s], float64 on the device: ``window_start_s + i/fs``."""
        t = torch.arange(n, dtype=torch.float64, device=self.device) / sample_rate_hz
        start = self.window_start_s
        return t + start if start != 0.0 else t

    @property
    def window_bins(self) -> range:
        """DFT bins 1..K of the range window (0, f_LPF2], at 1/T_w Hz (T_w = T: the thesis's)."""
        s = self.system
        return range(1, int(math.floor(s.lpf2_hz * self.window_s + 1e-9)) + 1)

    @property
    def homodyne(self) -> bool:
        """``system.if_offset_hz = 0``: a 90-degree optical hybrid gives I and Q at the photodiodes
        (:func:`~torchladar.photodetector.is_homodyne`; docs/physics.md, section 8)."""
        return is_homodyne(self.system)

    def _photodiode(self, noise_model):
        """``noise_model`` (the photodetector's PSD function, whole or term by term) of this
        scene's photodiode (or balanced pair), LO and its RIN, powers, enabled sources and RF amplifier;
        homodyne: one quadrature's, referred to the complex envelope (:func:`~torchladar.photodetector.quadrature_noise`)."""
        s, sim = self.system, self.cfg.sim
        if self.homodyne:
            noise_model = quadrature_noise(noise_model)
        return noise_model(
            s.responsivity_a_w, self.nep(self.scene), self.lo_power(self.scene), self.collected_power_w(), s.dark_current_a,
            **self.noise_options)

    def collected_power_w(self) -> torch.Tensor:
        """The optical power on the photodiode [W], ``(trials or 1, 1, 1)``: the scene's, or with one LO
        on an M-mode receiver (``system.mode_combining = single_lo``) all M modes', ``M*P_in``, of which one
        mode mixes (:func:`~torchladar.impairments.mode_mixing_efficiency`): its shot noise is M times."""
        from torchladar.impairments import collected_modes

        m = collected_modes(self.system)
        return self.scene.total_power_w() if m == 1 else self.scene.total_power_w() * m

    @cached_property
    def noise_options(self) -> dict:
        """The noise model's switches, RF amplifier, load, LO RIN and balanced pair
        (:func:`~torchladar.photodetector.noise_options`), read once."""
        return noise_options(self.system, self.cfg.sim, self.cfg.receiver)

    @property
    def common_mode_gain(self) -> float:
        """What a balanced pair leaves of the common-mode photocurrent, the direct-detection term
        ``resp*(P_in*e**2 + P_lo)``: ``10**(-CMRR/20)`` in amplitude (1: one photodiode; the levels
        multiply by it only when it is not 1, so a single-ended run is bitwise unchanged)."""
        return common_mode_gain(self.noise_options["cmrr_db"])

    @cached_property
    def noise_psd_a2_hz(self) -> torch.Tensor:
        """One-sided PSD S of the photodiode's current noise [A^2/Hz], ``(trials or 1, 1, 1)``; homodyne:
        half of one quadrature's ``S_h``, so that the complex envelope's ``2*S`` is ``I + jQ``'s ``S_h``."""
        psd = self._photodiode(photodiode_noise_psd_a2_hz)
        return torch.zeros_like(psd) if self.noiseless else psd

    def noise_psd_terms(self) -> dict[str, torch.Tensor]:
        """:attr:`noise_psd_a2_hz` term by term (:func:`~torchladar.photodetector.noise_psd_terms_a2_hz`)."""
        terms = self._photodiode(noise_psd_terms_a2_hz)
        return {k: torch.zeros_like(v) if self.noiseless else v for k, v in terms.items()}

    def photodiode_cnr(self) -> torch.Tensor:
        """The IF carrier-to-noise ratio at the photodiode (a ratio, ``(trials or 1, 1, 1)``):
        the IF power ``A0**2/2`` (without the RF amplifier's gain) over the noise ``S*B_rec`` (eq.
        3-19 with the simulated noise: the switched-off sources left out, an amplifier's added). Homodyne:
        one quadrature's, ``<i_I**2> = a0**2/2`` over ``S_h*B_rec = 2*S*B_rec``."""
        a0 = self.if_amplitude_a(self.scene) / self.voltage_gain
        cnr = (a0.square() / 2) / (self.noise_psd_a2_hz * self.system.receiver_bandwidth_hz)
        return cnr / 2 if self.homodyne else cnr

    @property
    def psd_zero(self) -> bool:
        """No receiver noise to draw (every noise PSD is zero)."""
        return bool(torch.all(self.noise_psd_a2_hz == 0))

    @property
    def noise_free(self) -> bool:
        """Every trial is the same: no receiver noise and no random impairment."""
        return self.psd_zero and not self.impairments.random

    @cached_property
    def impairments(self):
        """The run's :class:`~torchladar.impairments.ImpairmentModel`."""
        from torchladar.impairments import ImpairmentModel

        return ImpairmentModel.from_config(self.cfg)

    @cached_property
    def exact_mean(self) -> bool:
        """The beat, budget and rician levels take the range window's mean from the exact chain
        (a strong return, :func:`~torchladar.levels.exact_mean.exact_mean_on`); never for a scene
        that autograd differentiates (the exact chain's mean is a constant)."""
        from torchladar.levels.exact_mean import exact_mean_on

        sc = self.scene
        differentiable = any(t.requires_grad for t in (sc.range_m, sc.input_power_w, *sc.params.values()))
        return not (self.noiseless or differentiable) and exact_mean_on(self.cfg, sc.input_power_w, sc.per_trial)

    def noiseless_copy(self) -> "Setup":
        """This setup without receiver noise, in float64 (the exact mean), sharing the typed groups."""
        copy = Setup(self.cfg, self.scene, self.device, torch.float64, direction=self.direction, noiseless=True)
        copy.__dict__.update({k: self.__dict__[k] for k in ("system", "sim", "impairments") if k in self.__dict__})
        return copy

    def scene_of(self, trials: range) -> Scene:
        """The scene of a chunk of trials: its rows of a per-trial scene, or the one scene."""
        return self.scene.select(slice(trials.start, trials.stop)) if self.scene.per_trial else self.scene

    def chunk(self, trials: range, pulses: int | range | None) -> tuple[range, int, Scene]:
        """A chunk's pulses (:meth:`pulses_of`), the run's pulses per trial, and its scene (:meth:`scene_of`)."""
        span, total = self.pulses_of(pulses)
        return span, total, self.scene_of(trials)

    @property
    def amplified_noise_psd_a2_hz(self) -> torch.Tensor:
        """The noise PSD after the RF amplifier (``G*S``, G its power gain; ``S`` without one), as a
        level that puts the amplifier's gain into its signal (``if_amplitude_a``) must add it."""
        return self.noise_psd_a2_hz * self.voltage_gain**2 if self.system.rf_amplifier else self.noise_psd_a2_hz

    def noise_psd_of(self, trials: range, after_amplifier: bool = True) -> torch.Tensor:
        """The noise PSD of a chunk of trials (its rows when it varies per trial): after the RF
        amplifier (:attr:`amplified_noise_psd_a2_hz`), or at the photodiode for a level whose
        front end applies the amplifier's gain to the noise itself (passband, if)."""
        psd = self.amplified_noise_psd_a2_hz if after_amplifier else self.noise_psd_a2_hz
        return psd[trials.start:trials.stop] if self.scene.per_trial and psd.numel() > 1 else psd

    def pulses_of(self, pulses: int | range | None) -> tuple[range, int]:
        """A chunk's pulses as a range (``None``: all of the run's; an int ``n``: the first ``n``)
        and the run's pulses per trial, which fixes the random streams (:mod:`torchladar.rng`)."""
        total = int(self.sim.pulses)
        return pulse_span(total if pulses is None else pulses, total)

    @property
    def doppler_hz(self) -> float:
        return self.impairments.doppler_hz

    def target_doppler_hz(self, k: int) -> float:
        """Target ``k``'s Doppler shift ``f_D,k`` [Hz]: its own (several targets with their own motion,
        :attr:`~torchladar.impairments.ImpairmentModel.per_target`), else the run's :attr:`doppler_hz`."""
        imp = self.impairments
        return imp.target_dopplers_hz[k] if imp.per_target else self.doppler_hz

    def target_beat_doppler_hz(self) -> torch.Tensor:
        """How far Doppler moves each target's beat [Hz], ``(targets,)`` float64 (:attr:`beat_doppler_hz`
        per target: ``+-f_D,k`` for the I/Q receiver, 0 for the envelope's)."""
        imp = self.impairments
        if not imp.per_target or self.detector != "iq":
            return torch.full((self.scene.targets,), self.beat_doppler_hz, dtype=torch.float64)
        f = torch.tensor(imp.target_dopplers_hz, dtype=torch.float64)
        return -f if self.mirror else f

    @property
    def voltage_gain(self) -> float:
        s = self.system
        return db_to_amplitude(s.rf_amplifier_gain_db) if s.rf_amplifier else 1.0

    def if_amplitude_a(self, scene: Scene) -> torch.Tensor:
        """``A0`` [A], ``(trials or 1, 1, 1)``, float64, including the RF amplifier's gain. Homodyne: each
        quadrature's ``resp*sqrt(P_LO*P_in)`` (half the return and half the LO: ``A0/2``), the amplitude
        of ``I + jQ``."""
        s = self.system
        pol = math.cos(s.polarization_angle_rad / 2)
        a0 = 2 * s.responsivity_a_w * pol * torch.sqrt(self.lo_power(scene) * scene.power_w()) * self.voltage_gain
        if self.homodyne:
            a0 = a0 * HYBRID_SPLIT
        eta = self.impairments.mixing_efficiency
        return a0 if eta == 1.0 else a0 * math.sqrt(eta)

    def lo_power(self, scene: Scene):
        """P_LO [W]: ``(trials, 1, 1)`` when swept in the batch, else the config's float."""
        return scene.value("lo_power_w", self.system.lo_power_w)

    def nep(self, scene: Scene):
        return scene.value("nep_w_rthz", self.system.nep_w_rthz)

    def modulation_index(self, scene: Scene):
        return scene.value("modulation_index", self.system.modulation_index)

    def if_phase_rad(self, scene: Scene, doppler_hz: float | None = None) -> torch.Tensor:
        """``theta = phi - 2*pi*(f_c + f_D)*dtau`` [rad], ``(trials or 1, 1, 1)``, float64; ``f_D`` the run's
        :attr:`doppler_hz`, or ``doppler_hz`` (a target's own, :meth:`target_doppler_hz`)."""
        carrier = self.sim.passband_carrier_hz
        f_d = self.doppler_hz if doppler_hz is None else doppler_hz
        if f_d != 0.0:
            carrier = carrier + f_d
        cycles = carrier * scene.delay_offset_s()
        return scene.phase_rad - 2 * math.pi * (cycles - torch.floor(cycles))

    def envelope_harmonics(self, scene: Scene) -> tuple[torch.Tensor, torch.Tensor]:
        """``c0, c1``: the mean and first chirp harmonic of the envelope ``e(m)`` for ``m = cos``,
        ``(trials or 1, 1, 1)`` float64."""
        c0, c1 = envelope_harmonics(self.modulation_index(scene), self.system.modulation)
        return c0.reshape(-1, 1, 1), c1.reshape(-1, 1, 1)

    def baseband_response(self, nu_hz: torch.Tensor, with_bpf2: bool) -> torch.Tensor:
        """The front end seen by the complex envelope at offset ``nu`` from f_IF (float64).

        ``H_photoreceiver(f_IF + nu) * H_bpf1(f_IF + nu) [* H_bpf2(f_IF + f_up + nu)]``; zero
        where ``f_IF + nu <= 0`` (the complex envelope holds positive IF frequencies only).
        Homodyne (``f_IF = 0``, I/Q receiver): I and Q each through the photoreceiver and the
        homodyne band-pass, ``H_photoreceiver(|nu|) * H_hom(|nu|)`` at both signs of ``nu``.
        """
        s = self.system
        shape = dict(shape=s.filter_shape, order=s.filter_order)
        if self.homodyne:
            f = nu_hz.to(torch.float64).abs()
            return band_mask(f, 0.0, s.receiver_bandwidth_hz, **shape) * band_mask(
                f, s.homodyne_filter_low_hz, s.homodyne_filter_high_hz, **shape)
        f = s.if_offset_hz + nu_hz.to(torch.float64)
        f_abs = f.abs()
        h = band_mask(f_abs, 0.0, s.receiver_bandwidth_hz, **shape) * band_mask(
            f_abs, s.bpf1_low_hz, s.bpf1_high_hz, **shape)
        if with_bpf2:
            h = h * band_mask((f + s.upconversion_hz).abs(), s.bpf2_low_hz, s.bpf2_high_hz, **shape)
        return torch.where(f > 0, h, torch.zeros_like(h))


def sampled_bytes_per_trial(setup: Setup, n: int, pulses: int) -> float:
    """Working set of a sampled level (passband, if, baseband) per trial [bytes]: about 8 complex
    copies of its ``pulses`` pulses of ``n`` samples and, with laser phase noise, a few
    complex128 copies of one pulse plus the phase process (:meth:`ImpairmentModel.phase_bytes_per_trial`);
    several targets under phase noise: those per target, and each target's rotated pulses (two copies)."""
    imp, k = setup.impairments, setup.scene.targets
    item = torch.empty((), dtype=setup.cdtype).element_size()
    extra = 0
    if imp.phase_noise:
        extra = 6 * n * 16 * k + imp.phase_bytes_per_trial(setup.sim.pulses, k) + (2 * k * pulses * n * item if k > 1 else 0)
    return 8 * pulses * n * item + extra


def scene_cnr_db(cfg: Any, input_power_w: float) -> float:
    """The photodiode CNR in B_rec (eq. 3-19, with the LO's RIN and a balanced pair when configured)
    times the turbulence mixing efficiency (:func:`torchladar.impairments.mixing_efficiency`: only
    the mode-matched power mixes)."""
    from torchladar import budget as lb
    from torchladar.impairments import mixing_efficiency

    s = cfg.system
    snr = lb.coherent_snr(s.responsivity_a_w, input_power_w, s.lo_power_w, s.nep_w_rthz, s.receiver_bandwidth_hz,
                          s.dark_current_a, s.polarization_angle_rad, **lo_noise_options(s, cfg.receiver)
                          ) * mixing_efficiency(s, cfg.scene)
    return float(ratio_to_db(float(snr))) if float(snr) > 0 else -math.inf
