"""``baseband``: the IF band as its complex envelope at ``sim.baseband_sample_rate_hz`` (1.25 GS/s).

The photocurrent's IF band is synthesised directly as a complex envelope about f_IF
(:mod:`torchladar.levels.common`), through the front end's equivalent baseband response
(photoreceiver x BPF1, and BPF2 for the envelope receiver):

* signal: ``A0*e(t - dtau)*exp(j*theta)`` plus the direct-detection term
  ``resp*P_in*e**2`` (its analytic signal in closed form: DC, the chirp and, for field
  modulation, twice the chirp; a balanced pair: ``x 10**(-CMRR/20)``), shifted by ``-f_IF``;
  computed once per scene in float64;
* noise: circular complex Gaussian DFT bins of two-sided PSD 2S, drawn only in the band;
* envelope receiver: the up-converted BPF2 output is ``Re{(1/2)*x*exp(j*2*pi*(f_IF + f_up)*t)}``
  and an ideal envelope detector's low-pass output is ``(2/pi)*|x|/2`` (the full-wave
  rectifier's mean); then LPF1, mean removal, the real dechirp, LPF2;
* I/Q receiver: the complex envelope is exactly what the passband chain's I/Q demodulator
  produces, so the level is exact for it (statistically: the noise is drawn differently).

Homodyne (``system.if_offset_hz = 0``, docs/physics.md, section 8): the complex envelope at f_IF = 0
*is* the 90-degree hybrid's ``I + jQ``, so this level is exact for it: the signal
``(A0/2)*e(t - dtau)*exp(j*theta)`` (:meth:`Setup.if_amplitude_a`), the noise one quadrature's
(:meth:`Setup.noise_psd_a2_hz`, independent in I and Q), the front end the photoreceiver times the
homodyne band-pass on ``|f|`` (:meth:`Setup.baseband_response`), and the direct-detection term the
real ``(1 + j)*resp*(P_in/2)*e**2`` (common to I and Q, inside the band; a balanced hybrid:
``x 10**(-CMRR/20)``). The LO's DC current ``resp*P_LO/2`` sits in the DFT's DC bin, which the
band-pass's DC block zeroes exactly, and is left out.

What it leaves out (measured by ``python -m benchmarks.fidelity``): the rectifier's harmonics and
the aliasing of them at 10 GS/s; ``|x|``'s own harmonics above 625 MHz alias at this rate.

Impairments (:mod:`torchladar.impairments`): turbulence is in ``A0``; Doppler multiplies the IF
term by ``exp(j*2*pi*f_D*t)`` (and moves ``theta``) before the front end's response. When the IF
term varies per (trial, pulse), its DFT and the direct-detection term's are kept apart: the IF
term is multiplied by ``c = g*exp(j*2*pi*f_D*p*PRI)``, the direct-detection term by ``|g|**2``;
laser phase noise multiplies the IF term's complex envelope by ``exp(j*dphi(t))`` before the
response (several targets: each target's by its own ``exp(j*dphi_k(t))``, one laser).
"""

from __future__ import annotations

import math
from typing import Any

import torch

from torchladar.levels.base import SampledLevel
from torchladar.levels.common import Setup
from torchladar.levels.passband import impairment_rows, weighted_sum, window_rows
from torchladar.photodetector import HYBRID_SPLIT
from torchladar.receiver import build_receiver
from torchladar.rng import randn_per_pulse
from torchladar.signal import Signal
from torchladar.waveform import modulation_envelope, phasor


class BasebandLevel(SampledLevel):
    name = "baseband"

    def __init__(self, setup: Setup):
        super().__init__(setup)
        s, sim, rcv = setup.system, setup.sim, setup.cfg.receiver
        self.envelope = rcv.detector == "envelope"
        self.sample_rate_hz = float(sim.baseband_sample_rate_hz)
        self.n = self.samples_per_pulse(setup)
        self.dft_length = self.n
        nu = torch.fft.fftfreq(self.n, d=1.0 / self.sample_rate_hz, dtype=torch.float64)
        self.register_buffer("response", setup.baseband_response(nu, with_bpf2=self.envelope).to(setup.device),
                             persistent=False)
        # the band in fft order: [0, hi) (f >= 0) and [lo, n) (f < 0), as slices
        nz = torch.nonzero(self.response > 0).flatten()
        pos, neg = nz[nz < (self.n + 1) // 2], nz[nz >= (self.n + 1) // 2]
        self.noise_slices = [slice(int(v[0]), int(v[-1]) + 1) for v in (pos, neg) if v.numel()]
        if sum(sl.stop - sl.start for sl in self.noise_slices) != nz.numel():
            raise ValueError("the front end's baseband response is not one contiguous band")
        self.noise_bins = nz.numel()
        self.noise_stream = 0  # the random stream of the receiver noise (the rician level's pilot uses its own)
        # the chain after the front end, fed the complex envelope (Receiver, domain "baseband")
        self.receiver = build_receiver(setup.cfg, input_rate_hz=self.sample_rate_hz, n=self.n, sweep=setup.sweep,
                                       domain="baseband").to(setup.device)
        self.tap_names = self.available_taps(rcv.detector)

    @staticmethod
    def samples_per_pulse(setup: Setup) -> int:
        """The samples of the processed window (T, or T_w of a longer pulse) at ``sim.baseband_sample_rate_hz``."""
        return round(setup.window_s * float(setup.sim.baseband_sample_rate_hz))

    @classmethod
    def available_taps(cls, detector: str) -> tuple[str, ...]:
        """The complex envelope, then the stages after the detector (envelope) or the dechirp (I/Q)."""
        stages = ("rect_z3gbp", "rect_z3gfilt", "mult") if detector == "envelope" else ("mult",)
        return ("iq",) + stages + ("presum_fft",)

    def envelope_parts(self, scene) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """The noise-free complex envelope's IF term and direct-detection term (samples, complex128,
        ``(scenes, 1, n)``, before the front end's response), and the time axis.

        Several targets: their IF terms add (the fields add, so returns in one range cell
        interfere); their direct-detection terms add too, without the targets' cross terms
        ``2*resp*sqrt(P_i*P_j)*e_i*e_j*cos(theta_i - theta_j)`` (the if and passband levels keep
        them). Those are at most the size of the direct-detection term itself, ``sqrt(P_in/P_lo)/2``
        of the IF term: only a return near the LO's power sees them."""
        t = self.setup.window_times(self.n, self.sample_rate_hz)
        parts = self.each_target_parts(scene, t)
        x, dd = parts[0]
        for more_x, more_dd in parts[1:]:
            x, dd = x + more_x, dd + more_dd
        return x, dd, t

    def each_target_parts(self, scene, t: torch.Tensor) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """:meth:`target_parts` of every target, each at its own Doppler (:meth:`Setup.target_doppler_hz`)."""
        su = self.setup
        if not su.impairments.per_target:
            return [self.target_parts(target, t) for target in scene.each_target()]
        return [self.target_parts(target, t, su.target_doppler_hz(k)) for k, target in enumerate(scene.each_target())]

    def target_parts(self, scene, t: torch.Tensor, doppler_hz: float | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """One target's IF term and direct-detection term (:meth:`envelope_parts`); ``doppler_hz``: its
        own Doppler (default: the run's), the IF term times ``exp(j*2*pi*f_D*t)``."""
        su, s = self.setup, self.setup.system
        f_d = su.doppler_hz if doppler_hz is None else doppler_hz
        dev = su.device
        dtau = scene.delay_offset_s().to(dev)
        tr = t - dtau
        cycles, gate = su.transmitted_phase(tr)
        chirp = phasor(2 * math.pi * cycles, gate)  # gate*exp(j*psi): the chirp's, and its direct-detection term's
        m = chirp.real  # Setup.transmitted_chirp(tr), bitwise (FMCW: with the previous sweep's tail)
        env = modulation_envelope(m, su.modulation_index(scene), s.modulation)
        theta = su.if_phase_rad(scene, f_d).to(dev)
        x = su.if_amplitude_a(scene).to(dev) * env * torch.exp(1j * theta)
        if f_d != 0.0:  # the IF at f_IF + f_D
            x = x * phasor(2 * math.pi * torch.frac(f_d * t))
        dd = self._direct_detection(scene, chirp, gate)
        if su.homodyne:  # I and Q each get half of the real term (the LO's DC is outside the homodyne band-pass)
            dd = dd.real * ((1 + 1j) * HYBRID_SPLIT)
        else:
            dd = dd * phasor(-2 * math.pi * torch.frac(s.if_offset_hz * t))
        return x, dd

    def noise_variance_a2(self) -> torch.Tensor:
        """``E|n(t)|**2`` of the complex noise envelope after the front end [A^2], per sample,
        ``(trials or 1, 1, 1)`` float64: ``(2*S*fs/n)*sum_k |H_k|**2`` (the DFT bins drawn in
        :meth:`run_chunk` have ``E|N_k|**2 = n*2*S*fs*|H_k|**2``)."""
        psd = self.setup.amplified_noise_psd_a2_hz.reshape(-1, 1, 1)
        return psd * (2 * self.sample_rate_hz / self.n) * float((self.response.double() ** 2).sum())

    def envelope_spectrum(self, scene) -> torch.Tensor:
        """DFT of the noise-free complex envelope after the front end, ``(scenes, 1, n)``."""
        x, dd, _ = self.envelope_parts(scene)
        return torch.fft.fft(x + dd) * self.response

    def impaired_spectrum(self, scene, trials: range, span: range) -> torch.Tensor:
        """The envelope's DFT with the per-(trial, pulse) impairments for the pulses ``span`` of the
        run, ``(trials, len(span), n)``, each target's terms apart (one target too): target ``k``'s IF
        term times ``c_k = g_k*exp(j*2*pi*f_D,k*p*PRI)`` and its direct-detection term times ``|g_k|**2``
        (:meth:`~torchladar.impairments.ImpairmentModel.each_target_factors`), summed; with laser phase
        noise each IF term's complex envelope times its own ``exp(j*dphi_k(t))`` before the response
        (:meth:`~torchladar.impairments.ImpairmentModel.target_phase_rotations`: one laser, every target's delay)."""
        su, imp = self.setup, self.setup.impairments
        cd = su.cdtype

        def parts():
            t = su.window_times(self.n, self.sample_rate_hz)
            fe = lambda x: (torch.fft.fft(x) * self.response).to(cd)  # noqa: E731
            raw = self.each_target_parts(scene, t)
            each = [(fe(x), fe(dd)) for x, dd in raw]
            xs = [x.to(cd).reshape(-1, self.n) for x, _ in raw] if imp.phase_noise else None
            return each, xs, t

        each, xs, t = self.cached("targets_cache", parts)
        if imp.phase_noise:
            rotated = [torch.empty((len(trials), len(span), self.n), dtype=cd, device=su.device) for _ in xs]
            response = self.response.to(su.dtype)
            for p, rot in imp.target_phase_rotations(trials, span, scene.ranges_m, t, cd, su.sim.pulses):
                for k, x in enumerate(xs):
                    rotated[k][:, p] = torch.fft.fft(x * rot[:, k]) * response
            each = [(r, dd) for r, (_, dd) in zip(rotated, each)]
        factors = imp.each_target_factors(trials, span, scene.targets, su.device, su.sim.pulses)
        # a new tensor (the caller adds the noise into it): copied only where it broadcasts over trials or pulses
        return weighted_sum(each, None, factors, cd).expand(len(trials), len(span), -1).contiguous()

    def _direct_detection(self, scene, chirp: torch.Tensor, gate: torch.Tensor) -> torch.Tensor:
        """Analytic signal of ``resp*P_in*e(t)**2`` (times the amplifier's gain and, for a balanced
        pair, its common-mode rejection ``10**(-CMRR/20)``), complex128, from the chirp's analytic
        signal ``chirp = gate*exp(j*psi)`` and its ``gate`` (0 or 1): field modulation's second
        harmonic ``gate*exp(j*2*psi)`` is ``chirp**2``."""
        su, s = self.setup, self.setup.system
        a = su.modulation_index(scene)
        if s.modulation == "field":  # (1 + a*m)^2/(1 + a^2/2), analytic: DC + 2a e^{j psi} + a^2/2 e^{j 2 psi}
            dc = (1 + a * a / 2 * gate) / (1 + a * a / 2)
            analytic = dc + (2 * a * chirp + a * a / 2 * chirp.square()) / (1 + a * a / 2)
        else:  # 1 + a*m
            analytic = 1 + a * chirp
        p = scene.power_w().to(chirp.device)
        dd = s.responsivity_a_w * p * su.voltage_gain * analytic
        return dd * su.common_mode_gain if su.common_mode_gain != 1.0 else dd  # a balanced pair's rejection

    def run_chunk(self, trials: range, want=(), pulses: int | None = None) -> tuple[torch.Tensor, dict]:
        su = self.setup
        span, total, scene = su.chunk(trials, pulses)
        pulses = len(span)
        impaired = su.impairments.per_pulse(total)
        if impaired:
            spec = self.impaired_spectrum(scene, trials, span)
        else:
            spec = self.cached("spectrum_cache", lambda: self.envelope_spectrum(scene).to(su.cdtype))
        if not su.psd_zero:
            spec = spec if impaired else spec.expand(len(trials), pulses, -1).clone()
            self.add_noise(spec, trials, span, total)
        return self.back_end(spec, want)

    def add_noise(self, spec: torch.Tensor, trials: range, span: range, total: int) -> torch.Tensor:
        """Add the receiver noise of the pulses ``span`` (of ``total``) of ``trials`` to the DFT
        ``spec`` ``(trials, pulses, n)``, in place and in the band only: complex white noise of
        two-sided PSD 2S through the front end, ``E|N_k|**2 = n*(2S*fs)*|H_k|**2``."""
        su = self.setup
        psd = su.noise_psd_of(trials)
        g = torch.view_as_complex(randn_per_pulse(trials, span, total, (self.noise_bins, 2), su.sim.seed,
                                                  self.noise_stream, su.dtype, su.device))
        scale = torch.sqrt(psd * (self.n * 2 * self.sample_rate_hz) / 2).to(su.device, su.dtype)
        at = 0
        for sl in self.noise_slices:
            width = sl.stop - sl.start
            spec[..., sl] += g[..., at:at + width] * (scale * self.response[sl].to(su.dtype))  # one full-size product
            at += width
        return spec

    def back_end(self, spec: torch.Tensor, want=()) -> tuple[torch.Tensor, dict]:
        """The chain after the front end fed the complex envelope's DFT ``spec``: the integrated
        range-window spectra and the taps in ``want``."""
        taps: dict[str, torch.Tensor] = {}
        sig = Signal.from_spectrum(spec, self.n, self.sample_rate_hz, True)
        if "iq" in want:
            taps["iq"] = sig.samples()
        return self.receiver.back_end(sig, want, taps), taps

    def tap_rate_hz(self, tap: str) -> float:
        return 1.0 / self.setup.window_s if tap == "presum_fft" else self.sample_rate_hz

    def plan(self) -> list[dict[str, Any]]:
        su, sim, n, fs = self.setup, self.setup.sim, self.n, self.sample_rate_hz
        pulses = 1 if su.noise_free else len(su.direction_pulses)
        scenes = su.scene.rows
        k = self.noise_bins
        rows = [dict(stage="complex_envelope", domain="samples", rate_hz=fs, shape=[scenes, 1, n], dtype="float64",
                     note="IF band in closed form, through the front end's baseband response; once per scene"),
                *impairment_rows(su, pulses, fs, n),
                dict(stage="noise", domain="spectrum", rate_hz=fs, shape=[pulses, k], dtype=sim.dtype,
                     note="skipped: zero PSD" if su.psd_zero else f"{2 * pulses * k} normals per trial, in band only")]
        back, rate = self.receiver.stage_rows(pulses, n, fs, sim.dtype)
        return rows + back + window_rows(su, pulses, rate)
