"""``passband`` and ``if``: the thesis's chain sample by sample at the passband rate (10 GS/s).

``passband`` (thesis section 5.3): real fields on the 2 GHz stand-in carrier and the square
law of their sum (:mod:`torchladar.photodetector`). ``if``: no optical carrier; the
photocurrent is written in closed form at IF (``docs/conventions.md``),
``resp*[P_in*e(t - dtau)**2 + P_lo] + A0*e(t - dtau)*cos(2*pi*f_IF*t + theta)``:
the square law without its double-frequency terms, which the photoreceiver removes anyway.
Both then run the same :class:`~torchladar.receiver.Receiver`. A balanced pair of photodiodes
(``receiver.balanced``) keeps the cross term and multiplies the common-mode rest (direct
detection and the LO's DC) by ``10**(-CMRR/20)``; the LO's RIN is in the noise PSD.

The deterministic photocurrent and the linear front end (photoreceiver, amplifier, BPF1) run
once per scene in float64; noise is drawn as the DFT bins the front end passes
(:func:`~torchladar.photodetector.white_noise_spectrum`) and added after BPF1.

Impairments (:mod:`torchladar.impairments`): Doppler puts the return on the carrier ``f_c + f_D``
(``if``: the IF carrier at ``f_IF + f_D``) and turbulence scales the cross term by ``sqrt(eta)``,
both in the deterministic photocurrent. When the IF term varies between trials or pulses (a
target model, laser phase noise, Doppler's pulse-to-pulse phase) the photocurrent is split into
each target's IF (cross) term and direct detection, and the LO's term; after the front end the IF
term's bins are multiplied by ``c = g*exp(j*2*pi*f_D*p*PRI)`` per (trial, pulse) -- on
positive-frequency rfft bins this is the rotation and scaling of the IF complex envelope -- the
direct detection's by ``|g|**2``, and the LO's are left as they are.
Laser phase noise: the IF term's analytic signal (a complex ifft of its positive bins) times
``exp(j*dphi(t))`` per (trial, pulse), back to rfft bins, then the front end; several targets: each
target's IF term apart, by its own ``exp(j*dphi_k(t))`` (one laser, :meth:`PassbandLevel.rotated_targets`). The field taps
(``y_ret``, ``y_LO``, ``za``) show the deterministic return, without ``g`` or ``dphi``.
"""

from __future__ import annotations

import math
from typing import Any

import torch

from torchladar.impairments import real_part_rfft, rfft_to_analytic
from torchladar.levels.base import SampledLevel
from torchladar.levels.common import Setup
from torchladar.photodetector import lo_field, received_field, square_law, white_noise_spectrum
from torchladar.receiver import ENVELOPE_TAPS, IQ_TAPS, build_receiver
from torchladar.signal import Signal
from torchladar.waveform import modulation_envelope, phasor


def band_bins(response: torch.Tensor) -> tuple[int, int]:
    """The bins ``[first, last + 1)`` where a response passes anything (``!= 0``: the same bins as
    ``|H| > 0`` without a complex ``abs``, a scalar ``hypot`` per bin)."""
    nz = torch.nonzero(response != 0).flatten()
    return (int(nz[0]), int(nz[-1]) + 1) if nz.numel() else (0, 0)


class PassbandLevel(SampledLevel):
    name = "passband"
    field_taps = ("y_ret", "y_LO", "za")

    def __init__(self, setup: Setup):
        super().__init__(setup)
        cfg = setup.cfg
        s, sim = cfg.system, cfg.sim
        self.sample_rate_hz = float(sim.passband_sample_rate_hz)
        self.n = round(setup.window_s * self.sample_rate_hz)  # the processed window (T, or T_w of a longer pulse)
        self.receiver = build_receiver(cfg, input_rate_hz=self.sample_rate_hz, n=self.n, decimate=sim.decimate_dechirp,
                                       sweep=setup.sweep).to(setup.device)
        self.tap_names = self.available_taps(cfg.receiver.detector)
        ones = Signal.from_spectrum(torch.ones(self.n // 2 + 1, dtype=torch.complex128), self.n,
                                    self.sample_rate_hz, False)
        response = self.receiver.front_end(ones).spectrum()  # the front end's response on the rfft bins
        self.noise_bins = band_bins(response)
        k0, k1 = self.noise_bins
        self.register_buffer("noise_response", response[k0:k1].real.to(setup.device), persistent=False)
        self.photoreceiver_bins = band_bins(self.receiver.front_end(ones, "bpf1").spectrum())
        self.dechirp_rate_hz = self.receiver.dechirp_rate_hz or self.sample_rate_hz
        self.dft_length = round(self.n * self.dechirp_rate_hz / self.sample_rate_hz)

    @classmethod
    def available_taps(cls, detector: str) -> tuple[str, ...]:
        """The fields or photocurrent, then every stage of the receiver chain."""
        return cls.field_taps + (ENVELOPE_TAPS if detector == "envelope" else IQ_TAPS)

    # ------------------------------------------------------------------------- deterministic part

    def photocurrent(self, scene, want=()) -> tuple[torch.Tensor, dict]:
        """The noise-free photocurrent (float64, ``(scenes, 1, n)``) and the field taps."""
        su, s, sim = self.setup, self.setup.system, self.setup.sim
        t = su.window_times(self.n, self.sample_rate_hz)
        def carrier(k: int) -> float:  # target k's carrier f_c + f_D,k (its own Doppler, or the run's)
            f_d = su.target_doppler_hz(k)
            return sim.passband_carrier_hz + f_d if f_d != 0.0 else sim.passband_carrier_hz

        targets = scene.each_target()
        e_r = self.received_field(t, targets[0], carrier(0))
        for k, target in enumerate(targets[1:], start=1):  # the fields add
            e_r = e_r + self.received_field(t, target, carrier(k))
        lo = su.lo_power(scene)
        e_lo = lo_field(t, lo if isinstance(lo, float) else lo.to(su.device), sim.passband_carrier_hz, s.if_offset_hz)
        eta, cm = su.impairments.mixing_efficiency, su.common_mode_gain
        if eta != 1.0 or cm != 1.0:  # the cross term (times sqrt(eta): only the mode-matched field mixes)
            pol = math.cos(s.polarization_angle_rad / 2.0) * math.sqrt(eta)
            cross = s.responsivity_a_w * 2.0 * pol * e_r * e_lo
            rest = s.responsivity_a_w * (e_r * e_r + e_lo * e_lo)
            if cm != 1.0:  # a balanced pair: the common-mode (direct-detection) current x 10^(-CMRR/20)
                rest = rest * cm
            za = rest + cross
        else:
            za = square_law(e_r, e_lo, s.responsivity_a_w, s.polarization_angle_rad)
        taps = {k: v for k, v in (("y_ret", e_r), ("y_LO", e_lo.expand_as(za)), ("za", za)) if k in want}
        return za, taps

    def target_split(self, scene) -> tuple[list[tuple[torch.Tensor, torch.Tensor]], torch.Tensor]:
        """Each target's photocurrent apart (every run whose IF term varies between trials or pulses,
        :meth:`impaired`): per target ``k`` its IF (cross) term ``2*resp*cos(gamma/2)*sqrt(eta)*E_r,k*E_lo`` and its
        direct-detection term ``resp*E_r,k**2``, ``E_r,k`` on the carrier ``f_c + f_D,k``, and the LO's
        ``resp*E_lo**2`` (the common-mode terms times a balanced pair's rejection), float64 ``(scenes, 1, n)``.
        The beat between two targets' direct-detection fields, ``2*resp*E_r,k*E_r,l``, is left out
        (as the baseband level leaves it out: at most ``sqrt(P_in/P_lo)/2`` of the IF term)."""
        su, s, sim = self.setup, self.setup.system, self.setup.sim
        t = su.window_times(self.n, self.sample_rate_hz)
        lo = su.lo_power(scene)
        e_lo = lo_field(t, lo if isinstance(lo, float) else lo.to(su.device), sim.passband_carrier_hz, s.if_offset_hz)
        pol = math.cos(s.polarization_angle_rad / 2.0) * math.sqrt(su.impairments.mixing_efficiency)
        cm, resp = su.common_mode_gain, s.responsivity_a_w
        split = []
        for k, target in enumerate(scene.each_target()):
            e_r = self.received_field(t, target, sim.passband_carrier_hz + su.target_doppler_hz(k))
            split.append((resp * 2.0 * pol * e_r * e_lo, resp * (e_r * e_r) * cm))
        return split, resp * (e_lo * e_lo) * cm

    def target_spectra(self, scene, stop_before: str | None = None
                       ) -> tuple[list[tuple[torch.Tensor, torch.Tensor]], torch.Tensor]:
        """:meth:`target_split` through the front end (up to ``stop_before``: ``"bpf1"``, the ``z`` tap),
        rfft bins in the simulation's complex dtype, once per scene (:meth:`~torchladar.levels.base.Level.cached`)."""
        su = self.setup

        def make():
            split, lo = self.target_split(scene)
            fe = lambda x: self.receiver.front_end(  # noqa: E731
                Signal.from_samples(x, self.sample_rate_hz), stop_before).spectrum().to(su.cdtype)
            return [(fe(c), fe(d)) for c, d in split], fe(lo)

        return self.cached(f"targets_{stop_before or 'front_end'}_cache", make)

    def impaired(self, scene, trials: range, span: range, want=()) -> tuple[torch.Tensor, torch.Tensor | None]:
        """The deterministic spectrum after BPF1 with the impairments that vary per (trial, pulse),
        for the pulses ``span`` of the run: its band (rfft bins ``noise_bins``), ``(trials,
        len(span), k1 - k0)``, and the photoreceiver output (``z`` tap, all bins) or None. Each
        target's terms apart (:meth:`target_spectra`, one target too): its IF term times its
        ``c_k = g_k*exp(j*2*pi*f_D,k*p*PRI)``, its direct-detection term times ``|g_k|**2``
        (:meth:`~torchladar.impairments.ImpairmentModel.each_target_factors`), and the LO's term as it
        is, summed; with laser phase noise each IF term rotated by its own ``exp(j*dphi_k(t))``
        (:meth:`rotated_targets`)."""
        su = self.setup
        factors = su.impairments.each_target_factors(trials, span, scene.targets, su.device, su.sim.pulses)
        k0, k1 = self.noise_bins
        band = lambda x: x[..., k0:k1]  # noqa: E731
        parts, common = self.target_spectra(scene)
        parts_z, common_z = self.target_spectra(scene, "bpf1") if "z" in want else (None, None)
        if su.impairments.phase_noise:
            parts, parts_z = self.rotated_targets(scene, trials, span, parts, parts_z)
        spec = weighted_sum(parts, common, factors, su.cdtype, band)
        z = weighted_sum(parts_z, common_z, factors, su.cdtype) if "z" in want else None
        shape = (len(trials), len(span), -1)
        return spec.expand(*shape), None if z is None else z.expand(*shape)

    def rotated_targets(self, scene, trials: range, span: range, parts: list, parts_z: list | None
                        ) -> tuple[list, list | None]:
        """:meth:`target_spectra`'s ``parts`` (and ``parts_z``, the ``z`` tap's) with each target's IF term
        replaced by its laser phase noise's: the IF term's analytic signal times ``exp(j*dphi_k(t))`` per
        (trial, pulse) (:meth:`~torchladar.impairments.ImpairmentModel.target_phase_rotations`: one laser,
        every target's delay), back to rfft bins, through the front end; ``(trials, len(span), n//2 + 1)``."""
        su = self.setup
        cd, fs, n = su.cdtype, self.sample_rate_hz, self.n
        analytic = self.target_analytic(scene)
        t = torch.arange(n, dtype=torch.float64, device=su.device) / fs
        x = [torch.empty((len(trials), len(span), n // 2 + 1), dtype=cd, device=su.device) for _ in analytic]
        xz = None if parts_z is None else [torch.empty_like(v) for v in x]
        for p, rot in su.impairments.target_phase_rotations(trials, span, scene.ranges_m, t, cd, su.sim.pulses):
            for k, a in enumerate(analytic):
                raw = Signal.from_spectrum(real_part_rfft(a * rot[:, k]), n, fs, False)
                x[k][:, p] = self.receiver.front_end(raw).spectrum()
                if xz is not None:
                    xz[k][:, p] = self.receiver.front_end(raw, "bpf1").spectrum()
        parts = [(v, d) for v, (_, d) in zip(x, parts)]
        return parts, None if parts_z is None else [(v, d) for v, (_, d) in zip(xz, parts_z)]

    def target_analytic(self, scene) -> list[torch.Tensor]:
        """Each target's IF term's analytic signal (:meth:`target_split`, before the front end), ``(scenes, n)``
        in the simulation's complex dtype, once per scene."""
        su = self.setup

        def make():
            split, _ = self.target_split(scene)
            return [rfft_to_analytic(Signal.from_samples(c, self.sample_rate_hz).spectrum(), self.n).to(su.cdtype)
                    .reshape(-1, self.n) for c, _ in split]

        return self.cached("targets_analytic_cache", make)

    def received_field(self, t: torch.Tensor, scene, carrier_hz: float) -> torch.Tensor:
        """One target's return field on the stand-in carrier [sqrt(W)], float64, ``(scenes, 1, n)``."""
        su = self.setup
        return received_field(t, self.envelope(t, scene), scene.power_w().to(su.device), carrier_hz,
                              scene.delay_offset_s().to(su.device), scene.phase_rad)

    def envelope(self, t: torch.Tensor, scene) -> torch.Tensor:
        """One target's modulation envelope ``e(m(t - dtau))``, float64, ``(scenes, 1, n)``."""
        su, s = self.setup, self.setup.system
        m = su.transmitted_chirp(t - scene.delay_offset_s().to(su.device))  # FMCW: with the previous sweep's tail
        return modulation_envelope(m, su.modulation_index(scene), s.modulation)

    def deterministic(self, scene, want=()) -> tuple[torch.Tensor, torch.Tensor | None, dict]:
        """Spectra after BPF1 (and after the photoreceiver if ``z`` is tapped), float64 -> the
        simulation dtype, and the photocurrent taps."""
        za, taps = self.photocurrent(scene, want)
        za_sig = Signal.from_samples(za, self.sample_rate_hz)
        cd = self.setup.cdtype
        z_filt = self.receiver.front_end(za_sig).spectrum().to(cd)
        z = self.receiver.front_end(za_sig, "bpf1").spectrum().to(cd) if "z" in want else None
        return z_filt, z, taps

    def _noise(self, trials: range, span: range, bins: tuple[int, int], stream: int, psd) -> torch.Tensor:
        su = self.setup
        return white_noise_spectrum(psd, self.n, self.sample_rate_hz, bins, trials, span, su.sim.seed, stream,
                                    su.dtype, su.device, su.sim.pulses)

    # --------------------------------------------------------------------------------- the run

    def run_chunk(self, trials: range, want=(), pulses: int | None = None) -> tuple[torch.Tensor, dict]:
        su = self.setup
        span, total, scene = su.chunk(trials, pulses)
        pulses = len(span)
        taps: dict[str, torch.Tensor] = {}
        impaired = su.impairments.per_pulse(total)
        if impaired:
            if set(want) & set(self.field_taps):
                _, _, taps = self.deterministic(scene, [t for t in want if t in self.field_taps])
            z_filt, z = self.impaired(scene, trials, span, want)
        elif su.scene.per_trial or want:
            z_filt, z, taps = self.deterministic(scene, want)
        else:
            z_filt, z = self.cached("z_filt_cache", lambda: self.deterministic(scene)[0]), None
        fs, n = self.sample_rate_hz, self.n
        k0, k1 = self.noise_bins
        # the front end passes nothing outside [k0, k1): the rest is zero (impaired() returns the band)
        band = z_filt if impaired else z_filt[..., k0:k1]
        if not su.psd_zero:
            psd = su.noise_psd_of(trials, after_amplifier=False)  # the front end amplifies it
            noise = self._noise(trials, span, self.noise_bins, 0, psd)  # (trials, pulses, k1 - k0)
            if "z" in want:
                wide = torch.zeros((len(trials), pulses, n // 2 + 1), device=su.device, dtype=su.cdtype)
                p0, p1 = self.photoreceiver_bins
                wide[..., p0:p1] = self._noise(trials, span, self.photoreceiver_bins, 1, psd)
                wide[..., k0:k1] = noise
                z = z + self.receiver.front_end(Signal.from_spectrum(wide, n, fs, False), "bpf1").spectrum()
            # the front end is linear: its response on the noise bins, added to the deterministic part
            band = band + noise * self.noise_response.to(su.dtype)
        if "z" in want:
            taps["z"] = Signal.from_spectrum(z, n, fs, False).samples()
        return self.receiver.back_end_band(band, k0, n, fs, want, taps), taps

    def tap_rate_hz(self, tap: str) -> float:
        if tap in ("mult", "iq"):
            return self.dechirp_rate_hz
        if tap == "presum_fft":
            return 1.0 / self.setup.window_s
        return self.sample_rate_hz

    def plan(self) -> list[dict[str, Any]]:
        su, sim, n, fs = self.setup, self.setup.sim, self.n, self.sample_rate_hz
        pulses = 1 if su.noise_free else len(su.direction_pulses)
        rows_scene = su.scene.rows
        k0, k1 = self.noise_bins
        rows = self.source_rows(rows_scene) + impairment_rows(su, pulses, fs, n // 2 + 1) + [
            dict(stage="noise", domain="spectrum", rate_hz=fs, shape=[pulses, k1 - k0], dtype=sim.dtype,
                 note="skipped: zero PSD" if su.psd_zero else
                 f"{2 * pulses * (k1 - k0)} normals per trial, rfft bins {k0}..{k1 - 1} only"),
        ]
        for name in self.receiver.front:
            rows.append(dict(stage=name, domain="spectrum", rate_hz=fs, shape=[rows_scene, 1, n // 2 + 1],
                             dtype="float64", note="deterministic part once; noise added after"))
        back, rate = self.receiver.stage_rows(pulses, n, fs, sim.dtype)
        return rows + back + window_rows(su, pulses, rate)

    def source_rows(self, scenes: int) -> list[dict]:
        fs, n = self.sample_rate_hz, self.n
        return [
            dict(stage="waveform+scene", domain="samples", rate_hz=fs, shape=[scenes, 1, n], dtype="float64",
                 note="chirp, fields on the stand-in carrier; once per scene"),
            dict(stage="square_law", domain="samples", rate_hz=fs, shape=[scenes, 1, n], dtype="float64",
                 note="resp*|E_r + E_lo|^2"),
        ]


class IFLevel(PassbandLevel):
    name = "if"
    field_taps = ("za",)

    def photocurrent(self, scene, want=()) -> tuple[torch.Tensor, dict]:
        su, s = self.setup, self.setup.system
        t = su.window_times(self.n, self.sample_rate_hz)
        targets = scene.each_target()  # target k at its IF f_IF + f_D,k (its own Doppler, or the run's)
        if len(targets) == 1:
            cross, direct = self.target_terms(t, targets[0], su.target_doppler_hz(0), field=False)
        else:  # the fields add: IF terms sum; the direct detection is |sum_k sqrt(P_k) e_k exp(j theta_k)|^2
            cross, field = self.target_terms(t, targets[0], su.target_doppler_hz(0))
            for k, target in enumerate(targets[1:], start=1):
                x, e = self.target_terms(t, target, su.target_doppler_hz(k))
                cross, field = cross + x, field + e
            direct = field.abs().square()
        rest = s.responsivity_a_w * (direct + su.lo_power(scene))
        if su.common_mode_gain != 1.0:  # a balanced pair: the common-mode current x 10^(-CMRR/20)
            rest = rest * su.common_mode_gain
        za = rest + cross
        return za, ({"za": za} if "za" in want else {})

    def target_terms(self, t: torch.Tensor, target, doppler_hz: float,
                     field: bool = True) -> tuple[torch.Tensor, torch.Tensor]:
        """One target's IF term ``A0*e(t - dtau)*cos(2*pi*(f_IF + f_D)*t + theta)`` [A] (without the
        amplifier, a stage here) and its field's complex envelope ``sqrt(P_in)*e*exp(j*(2*pi*f_D*t + theta))``
        [sqrt(W)] (whose ``|sum|**2`` over the targets is their direct detection), float64/complex128;
        ``field=False``: its own direct detection ``P_in*e**2`` [W] instead (a scene of one target)."""
        su, s = self.setup, self.setup.system
        env, theta = self.envelope(t, target), su.if_phase_rad(target, doppler_hz).to(su.device)
        cycles = (s.if_offset_hz + doppler_hz) * t
        wt = 2 * math.pi * (cycles - torch.floor(cycles))
        a0 = su.if_amplitude_a(target).to(su.device) / su.voltage_gain
        cross = a0 * env * torch.cos(wt + theta)
        if not field:
            return cross, target.power_w().to(su.device) * env * env
        doppler = 2 * math.pi * torch.frac(doppler_hz * t)
        return cross, torch.sqrt(target.power_w().to(su.device)) * env * phasor(doppler + theta)

    def target_split(self, scene) -> tuple[list[tuple[torch.Tensor, torch.Tensor]], torch.Tensor]:
        """:meth:`PassbandLevel.target_split` at IF: per target its IF term and direct detection
        ``resp*P_in,k*e_k**2`` (the targets' beat with each other left out), and the LO's ``resp*P_lo``."""
        su, s = self.setup, self.setup.system
        t = su.window_times(self.n, self.sample_rate_hz)
        cm, resp = su.common_mode_gain, s.responsivity_a_w
        split = []
        for k, target in enumerate(scene.each_target()):
            x, field = self.target_terms(t, target, su.target_doppler_hz(k))
            split.append((x, resp * field.abs().square() * cm))
        lo = su.lo_power(scene)
        return split, torch.zeros_like(split[0][0]) + resp * (lo if isinstance(lo, float) else lo.to(su.device)) * cm

    def source_rows(self, scenes: int) -> list[dict]:
        fs, n = self.sample_rate_hz, self.n
        return [dict(stage="if_photocurrent", domain="samples", rate_hz=fs, shape=[scenes, 1, n], dtype="float64",
                     note="closed form at IF, no optical carrier; once per scene")]


def weighted_sum(parts: list[tuple[torch.Tensor, torch.Tensor]], common: torch.Tensor | None,
                 factors: list[tuple[torch.Tensor | None, torch.Tensor | None]], cdtype: torch.dtype,
                 band=lambda x: x) -> torch.Tensor:
    """``sum_k (X_k*c_k + D_k*|g_k|**2) + C``: each target's IF-term spectrum ``X_k`` times its factor
    ``c_k`` ``(trials, pulses)``, its direct-detection spectrum ``D_k`` times ``|g_k|**2`` (``None``: ones),
    and the common term ``C`` (``None``: there is none), each cut to ``band``; ``(trials, pulses, bins)``."""
    col = lambda v: v.to(cdtype).unsqueeze(-1)  # noqa: E731
    total = None if common is None else band(common)
    for (x, d), (c, power) in zip(parts, factors):
        x_k = band(x) if c is None else band(x) * col(c)
        d_k = band(d) if power is None else band(d) * col(power)
        total = x_k + d_k if total is None else total + x_k + d_k
    return total


def window_rows(setup: Setup, pulses: int, rate_hz: float) -> list[dict]:
    """The plan's last rows: range-window bins and coherent integration."""
    K = len(setup.window_bins)
    dt = setup.sim.dtype
    what = "mean of |Y|^2 over" if setup.impairments.noncoherent else "mean of"
    return [dict(stage="range_spectrum", domain="spectrum", rate_hz=rate_hz, shape=[pulses, K], dtype=dt,
                 note=f"bins 1..{K} of the range window only")] + window_row(setup, pulses, rate_hz) + [
            dict(stage="integration", domain="spectrum", rate_hz=rate_hz, shape=[K], dtype=dt,
                 note="skipped: one pulse" if pulses == 1 else f"{what} {pulses} pulses")]


def window_row(setup: Setup, pulses: int, rate_hz: float) -> list[dict]:
    """The plan's row for the range window (``receiver.window``; none for rect)."""
    window = setup.range_window
    if window is None:
        return []
    return [dict(stage="window", domain="spectrum", rate_hz=rate_hz, shape=[pulses, len(setup.window_bins)],
                 dtype=setup.sim.dtype, note=window.describe())]


def impairment_rows(setup: Setup, pulses: int, rate_hz: float, bins: int) -> list[dict]:
    """A plan row for the impairments when any is on (none otherwise)."""
    imp = setup.impairments
    text = imp.describe()
    if not text:
        return []
    per = imp.per_pulse(pulses)
    return [dict(stage="impairments", domain="spectrum", rate_hz=rate_hz, shape=[pulses if per else 1, bins],
                 dtype=setup.sim.dtype, note=text + ("; per (trial, pulse)" if per else "; once per scene"))]
