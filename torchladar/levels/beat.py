"""``beat``: the dechirped beat signal synthesised directly, at about twice the LPF2 cut-off.

Nothing before the range window is simulated. The deterministic beat tone is computed once
per scene at the passband chain's dechirp rate and only its range-window DFT bins are kept;
the noise is drawn at the beat rate ``fs_b = (2K + 2)/T`` (21.45 MS/s for the thesis) with the
statistics the chain would give it.

Linear (I/Q) receiver, exact: the chirp's lower sideband ``A0*(c1/2)*exp(-j*psi(t - dtau))``
dechirped by ``exp(+j*psi(t))`` is the tone ``B*exp(j*(2*pi*f_b*t + phi_b))`` for ``t >= dtau``,
``B = A0*(c1/2)*H(-f_r(t))``, ``f_b = k*dtau``, ``phi_b = theta + 2*pi*(f0*dtau - k*dtau**2/2)``,
with ``H`` the front end's baseband response at the sideband's instantaneous frequency
``f_r(t) = f0 + k*(t - dtau)``. The dechirp maps the complex white noise (two-sided PSD 2S
through ``|H|**2``) onto white noise of PSD ``2S*|H(-f_i(t))|**2``, ``f_i = f0 + k*t``.
What it leaves out: the carrier and the sum-frequency chirp, whose spectral tails reach the
range window at -60 to -90 dB.

Envelope receiver, linearised above threshold: a strong carrier ``A0*c0`` turns the rectifier
into a coherent AM demodulator, ``(2/pi)*|x/2| ~ (A0/pi)*[c0 + (c1/2)*(H(-f_r) + H(f_r))*cos(psi_r)] + n_I/pi``
(``n_I``: the noise component in phase with the carrier). After the real dechirp: a real
tone of amplitude ``(A0*c1/(4*pi))*(H(-f_r) + H(f_r))*H_LPF1(f_r)`` and real noise of two-sided PSD
``(S/(4*pi**2))*(|H(f_i)|**2 + |H(-f_i)|**2)*|H_LPF1(f_i)|**2`` (``H`` includes BPF2). This
keeps the photoreceiver's clipping of the upper sideband; it drops the rectifier's
signal x noise and noise x noise products, so it is wrong below threshold (the benchmark
shows by how much, and ``auto`` does not pick it there).

For a strong return the tone is replaced by the window's mean from the exact chain (the ``if``
level run once without noise, :mod:`~torchladar.levels.exact_mean`): the direct-detection term,
the filters' transients and the tails the tone leaves out set the far bins' floor there.

Coherent integration of N pulses of independent noise is drawn as one pulse of noise with
1/N of the variance (exact in distribution) unless per-pulse taps are requested.

Impairments (:mod:`torchladar.impairments`): turbulence is in ``A0``. Doppler: the IF and its
sidebands move by ``f_D``, so ``H(-f_r)`` becomes ``H(f_D - f_r)`` (envelope: ``H(f_D - f_r) +
H(f_D + f_r)``), and the I/Q tone gets ``exp(j*2*pi*f_D*t)`` (its beat moves to ``f_b + f_D``: the
range-Doppler coupling); the envelope's tone does not move (the rectifier discards the carrier).
Per (trial, pulse): the I/Q tone is multiplied by ``c = g*exp(j*2*pi*f_D*p*PRI)``, the envelope's
by ``|g|`` (the phase cancels in the envelope). The linearised envelope model needs
``|g|*A0*c0`` far above the noise: a speckle fade takes a pulse below the envelope detector's
threshold, where this model is wrong (``sim.fidelity=auto`` is refused for fading targets).
Laser phase noise, I/Q: the dechirped tone (at the tone rate) times ``exp(j*dphi(t))`` per
(trial, pulse), exact (several targets: each target's tone by its own ``exp(j*dphi_k(t))``, one laser); envelope: none (``|x*exp(j*dphi)| = |x|``: the phase noise cancels in
the envelope, up to the filters' effect on a line kHz wide). Noise is still folded into one draw
for coherent integration (the signal is averaged over the pulses first); non-coherent
integration draws every pulse.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import torch

from torchladar.filters import band_mask
from torchladar.impairments import STREAM_FOLDED_DOWN
from torchladar.levels.base import Level
from torchladar.levels.baseband import BasebandLevel
from torchladar.config import doppler_cfar
from torchladar.levels.common import Setup
from torchladar.levels.passband import IFLevel, window_row
from torchladar.receiver import dechirp_content_hz, dechirp_rate_hz
from torchladar.rng import randn_per_pulse, randn_per_trial
from torchladar.stages import integrate
from torchladar.waveform import chirp_gate, chirp_stop_hz, phasor


def exact_chain(setup: Setup) -> type:
    """The level whose noise-free run is the exact mean (:mod:`~torchladar.levels.exact_mean`): ``if``,
    or for homodyne (no IF) ``baseband``, whose complex envelope is then the hybrid's ``I + jQ`` exactly."""
    return BasebandLevel if setup.homodyne else IFLevel


def beat_cycles(start_hz: float, rate_hz_s: float, dtau_s, t_s):
    """The dechirped tone's phase [cycles] at times ``t`` (float64): ``f_b*t + f0*dtau - k*dtau**2/2``,
    ``f_b = k*dtau`` (the module's docstring; without the carrier's ``theta``)."""
    return rate_hz_s * dtau_s * t_s + start_hz * dtau_s - 0.5 * rate_hz_s * dtau_s**2


class BeatLevel(Level):
    name = "beat"
    tap_names = ("mult", "presum_fft")
    #: the down chirp's tone is conjugated but its per-pulse factors (Doppler, phase noise) are not
    #: (:meth:`impaired_tones`), so its map is not mirrored in Doppler, unlike the sampled chains'
    mirrors_pulse_phase = False
    #: the noise is drawn with the model's profile, ``noise_std`` (:meth:`_noise_profile`); a subclass
    #: that draws its own (the rician level) sets it False and builds none
    linearised_noise: ClassVar[bool] = True

    def __init__(self, setup: Setup):
        super().__init__(setup)
        s, sim = setup.system, setup.sim
        self.envelope = setup.detector == "envelope"
        K = len(setup.window_bins)
        self.n_beat = 2 * K + 2
        self.sample_rate_hz = self.n_beat / s.pulse_length_s
        # the deterministic tone at the rate the passband chain dechirps at
        fs_pb = float(sim.passband_sample_rate_hz)
        n_pb = round(s.pulse_length_s * fs_pb)
        self.tone_rate_hz = dechirp_rate_hz(fs_pb, n_pb, dechirp_content_hz(s, setup.detector),
                                            chirp_stop_hz(s))
        self.dft_length = round(s.pulse_length_s * self.tone_rate_hz)
        shape = dict(shape=s.filter_shape, order=s.filter_order)
        f_bins = torch.tensor(list(setup.window_bins), dtype=torch.float64) / s.pulse_length_s
        self.register_buffer("lpf2", band_mask(f_bins, 0.0, s.lpf2_hz, **shape).to(setup.device), persistent=False)
        if self.linearised_noise:
            t = torch.arange(self.n_beat, dtype=torch.float64) / self.sample_rate_hz
            self.register_buffer("noise_std", torch.sqrt(self._noise_profile(t) * self.sample_rate_hz).to(setup.device),
                                 persistent=False)  # per unit S

    @classmethod
    def available_taps(cls, detector: str) -> tuple[str, ...]:
        return cls.tap_names

    def _h(self, nu: torch.Tensor) -> torch.Tensor:
        return self.setup.baseband_response(nu, with_bpf2=self.envelope)

    def _lpf1(self, f: torch.Tensor) -> torch.Tensor:
        s = self.setup.system
        return band_mask(f.abs(), 0.0, s.lpf1_hz, s.filter_shape, s.filter_order)

    def _noise_profile(self, t: torch.Tensor) -> torch.Tensor:
        """Two-sided PSD of the dechirped noise near 0 Hz, per unit S, at times t (float64)."""
        start, rate = self.setup.sweep
        f_i = start + rate * t
        if self.envelope:
            return (self._h(f_i) ** 2 + self._h(-f_i) ** 2) * self._lpf1(f_i) ** 2 / (4 * math.pi**2)
        return 2 * self._h(-f_i) ** 2

    def tone_bins(self, scene) -> torch.Tensor:
        """Range-window DFT bins (normalised by n) of the noise-free beat, ``(scenes, K)``: the
        tone's model, or for a strong return the exact chain's (:mod:`~torchladar.levels.exact_mean`)."""
        if self.setup.exact_mean:
            return exact_chain(self.setup).cached_window_mean(self)
        return self.window_bins_of(self.tone_samples(scene))

    def tone_samples(self, scene) -> torch.Tensor:
        """The noise-free beat at the tone rate, ``(scenes, dft_length)`` (complex for I/Q, real for
        the envelope)."""
        t = torch.arange(self.dft_length, dtype=torch.float64) / self.tone_rate_hz
        targets = scene.each_target()
        if self.setup.impairments.per_target:  # each target at its own Doppler
            x = sum(self.target_tone(target, t, self.setup.target_doppler_hz(k)) for k, target in enumerate(targets))
        else:
            x = self.target_tone(targets[0], t)
            for target in targets[1:]:  # the I/Q receiver is linear: the targets' tones add
                x = x + self.target_tone(target, t)
        return x

    def window_bins_of(self, x: torch.Tensor) -> torch.Tensor:
        """The range-window DFT bins (normalised by the length, through LPF2) of a beat ``x`` at the
        tone rate, ``(scenes, K)``."""
        spec = torch.fft.rfft(x) if self.envelope else torch.fft.fft(x)
        b = self.setup.window_bins
        return spec[:, b.start:b.stop] / self.dft_length * self.lpf2.cpu()

    def target_tone(self, scene, t: torch.Tensor, doppler_hz: float | None = None) -> torch.Tensor:
        """One target's noise-free beat at the tone rate, ``(scenes, dft_length)`` (:meth:`tone_samples`);
        ``doppler_hz``: its own Doppler (default: the run's)."""
        su, s = self.setup, self.setup.system
        dtau = scene.delay_offset_s().reshape(-1, 1)
        start, k = su.sweep  # k signed: a down chirp's beat is at -|k|*dtau (mirrored below for I/Q)
        gate = chirp_gate(t - dtau, s.pulse_length_s)
        f_r = start + k * (t - dtau)
        c0, c1 = (c.reshape(-1, 1) for c in su.envelope_harmonics(scene))
        a0 = su.if_amplitude_a(scene).reshape(-1, 1)
        cycles = beat_cycles(start, k, dtau, t)
        f_d = su.doppler_hz if doppler_hz is None else doppler_hz
        if f_d != 0.0 and not self.envelope:  # the I/Q beat moves by f_D
            cycles = cycles + f_d * t
        phase = 2 * math.pi * (cycles - torch.floor(cycles))
        if self.envelope:
            if f_d != 0.0:  # the sidebands sit at f_D -/+ f_r in the front end
                amp = a0 * c1 / (4 * math.pi) * (self._h(f_d - f_r) + self._h(f_d + f_r)) * self._lpf1(f_r) * gate
            else:
                amp = a0 * c1 / (4 * math.pi) * (self._h(-f_r) + self._h(f_r)) * self._lpf1(f_r) * gate
            return amp * torch.cos(phase)
        theta = su.if_phase_rad(scene, f_d).reshape(-1, 1)
        amp = a0 * c1 / 2 * self._h(f_d - f_r if f_d != 0.0 else -f_r) * gate
        x = amp * phasor(phase + theta)
        return x.conj() if su.mirror else x  # the down chirp's dechirped I/Q signal, conjugated (stages.Dechirp)

    @property
    def per_pulse_noise(self) -> bool:
        """Noise drawn per pulse (taps, non-coherent integration, the range-Doppler map's CFAR); otherwise the mean of the pulses'
        noise is drawn at once (variance / pulses), and a trial's pulses cannot be split."""
        return bool(self.setup.sim.taps) or self.setup.impairments.noncoherent or doppler_cfar(self.setup.cfg)

    @property
    def splittable_pulses(self) -> bool:
        return self.per_pulse_noise

    def bytes_per_trial(self, pulses: int) -> float:
        """A few complex copies of the drawn pulses at the beat rate, the per-pulse tones of an
        impaired scene, and per scene the tone at its dechirp rate (complex128)."""
        su = self.setup
        item = torch.empty((), dtype=su.cdtype).element_size()
        draws = pulses if self.per_pulse_noise else 1
        tones = 4 * pulses * len(su.window_bins) * 16 if self.impaired(su.impairments, pulses) else 0
        k = su.scene.targets  # each target's tones apart
        tone = 4 * self.dft_length * 16 * k if su.scene.per_trial or su.impairments.phase_noise else 0
        return (8 * draws * self.n_beat * item + k * tones + tone
                + su.impairments.phase_bytes_per_trial(su.sim.pulses, su.scene.targets))

    def impaired(self, imp, pulses: int) -> bool:
        """The tone varies per (trial, pulse): a target model, or (I/Q only) laser phase noise or
        Doppler's pulse-to-pulse phase; the envelope keeps only ``|g|``."""
        if self.envelope:
            return imp.target != "none"
        return imp.per_pulse(pulses)

    def impaired_tones(self, scene, tone: torch.Tensor, trials: range, span: range) -> torch.Tensor:
        """The noise-free range-window bins for the pulses ``span`` of the run, ``(trials, len(span), K)``.
        The envelope receiver (one target: validate_run refuses several): ``tone`` times the target's
        ``|g|`` (the laser's phase noise cancels). I/Q: each target apart (one target too), ``sum_k Y_k*c_k``,
        target ``k``'s tone bins ``Y_k`` (at its Doppler ``f_D,k``) times its ``c_k = g_k*exp(j*2*pi*f_D,k*p*PRI)``
        (:meth:`~torchladar.impairments.ImpairmentModel.each_target_factors`); with laser phase noise ``Y_k``
        per (trial, pulse), its tone times its own ``exp(j*dphi_k(t))`` (:meth:`rotated_target_tones`)."""
        su, imp = self.setup, self.setup.impairments
        if self.envelope:
            c, _ = imp.factors(trials, span, su.device, su.sim.pulses)
            return tone.unsqueeze(-2) * c.abs().to(su.dtype).unsqueeze(-1)
        cd = su.cdtype
        t = torch.arange(self.dft_length, dtype=torch.float64) / self.tone_rate_hz
        if imp.phase_noise:
            tones = self.rotated_target_tones(scene, trials, span, t)
        else:
            tones = self.cached("target_tones_cache", lambda: [
                self.window_bins_of(self.target_tone(target, t, su.target_doppler_hz(k))).to(su.device, cd)
                .unsqueeze(-2) for k, target in enumerate(scene.each_target())])
        y = 0.0
        for y_k, (c, _) in zip(tones, imp.each_target_factors(trials, span, scene.targets, su.device, su.sim.pulses)):
            y = y + (y_k if c is None else y_k * c.to(cd).unsqueeze(-1))
        return y.expand(len(trials), len(span), -1)

    def rotated_target_tones(self, scene, trials: range, span: range, t: torch.Tensor) -> list[torch.Tensor]:
        """Each target's range-window bins under the laser phase noise, ``(trials, len(span), K)``: its
        dechirped tone at the tone rate times ``exp(j*dphi_k(t))`` per (trial, pulse), one laser and every
        target's delay (:meth:`~torchladar.impairments.ImpairmentModel.target_phase_rotations`)."""
        su = self.setup
        cd, n, b = su.cdtype, self.dft_length, su.window_bins
        xs = self.cached("target_samples_cache", lambda: [
            self.target_tone(target, t, su.target_doppler_hz(k)).to(su.device, cd)
            for k, target in enumerate(scene.each_target())])
        tones = [torch.empty((len(trials), len(span), len(b)), dtype=cd, device=su.device) for _ in xs]
        rotations = su.impairments.target_phase_rotations(trials, span, scene.ranges_m, t.to(su.device), cd,
                                                          su.sim.pulses)
        lpf2 = self.lpf2.to(su.dtype)
        for p, rot in rotations:
            for k, x in enumerate(xs):
                tones[k][:, p] = torch.fft.fft(x * rot[:, k])[:, b.start:b.stop] / n * lpf2
        return tones

    def run_chunk(self, trials: range, want=(), pulses: int | None = None) -> tuple[torch.Tensor, dict]:
        su = self.setup
        span, total, scene = su.chunk(trials, pulses)
        pulses = len(span)
        imp = su.impairments
        per_pulse = bool(want) or imp.noncoherent
        mine = su.direction_pulses
        if not per_pulse and span != mine and not su.psd_zero:
            raise ValueError(f"the beat level draws the mean noise of its pulses {mine} at once: "
                             f"it cannot compute pulses {span} on their own")
        tone = self.cached("tone_cache", lambda: self.tone_bins(scene).to(su.device, su.cdtype), across_runs=True)
        y = tone.unsqueeze(-2)  # (scenes, 1, K)
        if self.impaired(imp, total):
            y = self.impaired_tones(scene, tone, trials, span)
            if not per_pulse:  # coherent integration of the signal; the noise is folded below
                y = y.mean(-2, keepdim=True)
        if not su.psd_zero:
            scale = self.noise_scale(trials, scene)
            if not per_pulse:
                scale = scale / math.sqrt(pulses)  # the mean of N independent pulses
            shape = (self.n_beat,) if self.envelope else (self.n_beat, 2)
            if per_pulse:
                g = randn_per_pulse(trials, span, total, shape, su.sim.seed, 0, su.dtype, su.device)
            else:  # one draw for the mean of the pulses; up_down's down chirps from their own stream
                stream = STREAM_FOLDED_DOWN if su.mirror and su.system.chirp_direction == "up_down" else 0
                g = randn_per_trial(trials, (1,) + shape, su.sim.seed, stream, su.dtype, su.device)
            if self.envelope:
                noise = torch.fft.rfft(g * scale)
            else:
                noise = torch.fft.fft(torch.view_as_complex(g) * (scale / math.sqrt(2)))
            b = su.window_bins
            y = y + noise[..., b.start:b.stop] / self.n_beat * self.lpf2.to(su.dtype)
        taps = {}
        if "presum_fft" in want:
            taps["presum_fft"] = y.expand(len(trials), pulses, -1)
        if "mult" in want:
            taps["mult"] = self._beat_samples(y.expand(len(trials), pulses, -1))
        y = su.windowed(y)  # the range window (receiver.window) after the taps, as the sampled chains
        if imp.noncoherent:
            return integrate(y, "noncoherent"), taps
        return y.mean(-2) if y.shape[-2] > 1 else y[..., 0, :], taps

    def noise_scale(self, trials: range, scene) -> torch.Tensor:
        """The standard deviation of the dechirped noise at the beat rate, per sample over the pulse,
        ``(trials or 1, 1, n_beat)`` in the simulation's dtype: ``sqrt(S)`` times the profile of the
        model (:meth:`_noise_profile`)."""
        su = self.setup
        return torch.sqrt(su.noise_psd_of(trials)).reshape(-1, 1, 1).to(su.device, su.dtype) * self.noise_std.to(su.dtype)

    def _beat_samples(self, window: torch.Tensor, n: int | None = None) -> torch.Tensor:
        """The band-limited dechirped signal from its range-window bins, on ``n`` samples over the
        pulse (default: the beat rate's ``n_beat``)."""
        b, n = self.setup.window_bins, n or self.n_beat
        if self.envelope:
            full = window.new_zeros(window.shape[:-1] + (n // 2 + 1,))
            full[..., b.start:b.stop] = window * n
            return torch.fft.irfft(full, n=n)
        full = window.new_zeros(window.shape[:-1] + (n,))
        full[..., b.start:b.stop] = window * n
        return torch.fft.ifft(full)

    def tap_rate_hz(self, tap: str) -> float:
        return 1.0 / self.setup.system.pulse_length_s if tap == "presum_fft" else self.sample_rate_hz

    def expected_noise_per_bin(self, windowed: bool = True) -> torch.Tensor:
        """``E|N_k|^2`` of one pulse in the range window (the mean of the PSD profile over T; with a
        range window and ``windowed``, of the profile times ``w(t)**2``: its bins away from the edges)."""
        profile = self.windowed_mean(self.noise_std.cpu() ** 2, windowed) / self.sample_rate_hz  # mean two-sided PSD per unit S
        return self.setup.amplified_noise_psd_a2_hz.reshape(-1).cpu() * profile / self.setup.system.pulse_length_s

    def windowed_mean(self, variance: torch.Tensor, windowed: bool = True) -> torch.Tensor:
        """The mean over the pulse of a per-sample noise variance ``(n_beat,)`` at the beat rate,
        weighted by the range window's ``w**2`` (:meth:`RangeWindow.power`; rect: the plain mean)."""
        window = self.setup.range_window
        if window is None or not windowed:
            return variance.mean()
        return (variance * window.power(variance.shape[-1]).to(variance.dtype)).mean()

    def plan(self) -> list[dict[str, Any]]:
        su, sim = self.setup, self.setup.sim
        K = len(su.window_bins)
        pulses = 1 if su.noise_free else len(su.direction_pulses)
        draws = pulses if sim.taps or su.impairments.noncoherent else 1
        scenes = su.scene.rows
        model = "envelope, linearised above threshold" if self.envelope else "I/Q, exact"
        imp = su.impairments
        rows = []
        if imp.describe():
            per = self.impaired(imp, pulses)
            rows.append(dict(stage="impairments", domain="spectrum", rate_hz=self.tone_rate_hz,
                             shape=[pulses if per else 1, K], dtype=sim.dtype,
                             note=imp.describe() + ("; per (trial, pulse)" if per else "; in the tone")
                             + ("; phase noise cancels in the envelope" if self.envelope and imp.phase_noise else "")))
        return rows + [
            dict(stage="beat_tone", domain="spectrum", rate_hz=self.tone_rate_hz, shape=[scenes, K], dtype="float64",
                 note=(f"{model}; the mean from the exact chain (the if level noise-free, one pulse, float64)"
                       if su.exact_mean else model) + "; bins of the range window only; once per scene"),
            dict(stage="noise", domain="samples", rate_hz=self.sample_rate_hz, shape=[draws, self.n_beat],
                 dtype=sim.dtype, note="skipped: zero PSD" if su.psd_zero else
                 ("non-stationary PSD profile" if self.envelope else "white") +
                 ("" if draws == pulses or pulses == 1 else f"; {pulses} pulses drawn as one (variance/{pulses})")),
            dict(stage="range_spectrum", domain="spectrum", rate_hz=self.sample_rate_hz, shape=[draws, K],
                 dtype=sim.dtype, note=f"bins 1..{K}"),
        ] + window_row(su, draws, self.sample_rate_hz) + [
            dict(stage="integration", domain="spectrum", rate_hz=self.sample_rate_hz, shape=[K], dtype=sim.dtype,
                 note="skipped: one pulse" if pulses == 1 else
                 ("mean of |Y|^2 over pulses" if imp.noncoherent else
                  "mean of pulses" if draws > 1 else "folded into the noise draw")),
        ]
