"""``rician``: the envelope receiver in the beat domain, right below, near and above its threshold.

The envelope receiver's rectifier is nonlinear, but everything after it (LPF1, mean removal, the
dechirp, LPF2 and the DFT) is linear. So the range-window spectrum ``Y`` of one pulse is its
expectation plus zero-mean noise, and this level draws exactly that, in the beat domain:

* **Mean, exact.** With ``x(t) = s(t) + n(t)`` the complex envelope that the baseband level
  synthesises (``s`` deterministic, ``n`` circular complex Gaussian of variance ``sigma**2`` per
  sample, :meth:`BasebandLevel.noise_variance_a2`), the ideal envelope detector's output
  ``|x|/pi`` has the Rician mean (Rice 1944; the mean of a Rician variable)::

      E|x| = sigma*sqrt(pi)/2 * L_1/2(-u),   u = |s|**2/sigma**2,
      L_1/2(-u) = exp(-u/2)*[(1 + u)*I0(u/2) + u*I1(u/2)]   (:func:`laguerre_half`; i0e, i1e)

  computed once per scene in float64 and run through the same receiver stages as the baseband
  level (:meth:`Receiver.spectra_after`): ``E[Y]`` without a random number. Far below threshold
  it is ``sigma*sqrt(pi)/2*(1 + u/2 + ...)``: the square-law (suppression) regime; far above,
  ``|s|``: the linear demodulator of the ``beat`` level.
* **Noise, Gaussian, its profile in closed form.** The noise of a window bin sums thousands of
  weakly correlated rectifier samples, so it is Gaussian to high accuracy (checked against the
  baseband chain at Pfa 1e-4 and 1e-6 by ``python -m benchmarks.rician``). Its second-order
  statistics hold the rectifier's noise x noise and signal x noise products, and both are closed
  forms (:mod:`~torchladar.levels.rician_statistics`): the covariance of ``|s + n|`` is the complex
  Mehler expansion in the noise's correlation coefficient, whose coefficients are derivatives of the
  Rician mean, and the dechirp maps its local spectrum at the reference's instantaneous frequency
  onto a per-sample variance profile ``q(t)`` at the beat rate, the non-stationary profile the
  ensemble is drawn with (as the ``beat`` level draws its own). Far below threshold (photodiode CNR
  <= :data:`NOISE_ONLY_BELOW_CNR_DB`, the thesis's own scene) the noise x noise products alone
  (:meth:`RicianLevel.noise_only_profile`: the Rayleigh envelope's autocovariance, a hypergeometric
  function of the correlation coefficient, Middleton; Davenport & Root); above it the signal x
  noise products too (:meth:`RicianLevel.signal_noise_profile`), which add 1.4 % at CNR -20 dB,
  53 % at -2 dB and 140 % at +19 dB (40 us chirp). Against long pilots of the exact baseband chain
  its mean level is within 0.5 % from CNR -20 to +19 dB for the 40 us chirp, up to 0.8 % high for
  10 and 4 us ones (``python -m benchmarks.rician``, ``docs/rician.md``), and it is
  computed once per scene, in float64, without a random number.
* **The pilot, a check.** ``sim.pilot_pulses=P`` measures the profile instead, with a pilot of P
  pulses of the exact baseband chain, from a random stream of its own
  (:data:`~torchladar.impairments.STREAM_PILOT`): the dechirped noise at the beat rate, ``d_p(t)``
  (the window bins minus ``E[Y]``), gives ``q(t) = c*mean_p d_p(t)**2``, smoothed over 2 % of the
  pulse. ``c = n_beat/(2K)``: the K window bins are ``2K`` real degrees of freedom on ``n_beat =
  2K + 2`` samples, and the draws put ``mean(q)/n_beat`` into each bin. Up to
  :data:`CONTROL_BELOW_CNR_DB` the pilot runs the same noise without the signal alongside, as a
  control variate: ``q = q_closed + c*mean_p(d_p**2 - d0_p**2)``, the signal x noise excess over
  the noise-only closed form measured with a far smaller spread. Its Monte Carlo error of the
  noise level is reported (``simulation.validity.pilot_noise_error_db``; the plain pilot's is about
  ``4.34*sqrt(2/(P*n_beat))`` dB). The noise-only closed form is 0.6 % above the pilot for a 4 us
  chirp (0.03 dB; within 0.2 % at 10 and 40 us).

Several point targets (``scene.targets``): ``s`` is their summed envelope, so the mean holds the
rectifier's products of the targets exactly, the noise profile's signal x noise products are
those of the summed envelope (and the pilot runs the chain with every target), and the CNR that
picks the noise-only profile is the targets' together.

What it takes from the baseband level, it keeps: the ideal envelope detector (the rectifier's
harmonics and their aliasing are left out; ``docs/benchmarks.md`` measures baseband against
passband). Coherent integration of N pulses is drawn as one pulse of noise with 1/N of the
variance (exact for Gaussian noise). Refused by name (:func:`~torchladar.validation.validate_run`):
the I/Q receiver (``beat`` is exact for it), target models, laser phase noise, Doppler, non-coherent
integration and custom receiver stages. A per-trial scene (a batch sweep) runs as its distinct scenes,
each with its own mean and noise profile (:class:`~torchladar.levels.per_scene.PerSceneLevel`).
"""

from __future__ import annotations

import math
from functools import cached_property
from typing import Any

import torch

from torchladar.impairments import STREAM_PILOT
from torchladar.levels.baseband import BasebandLevel
from torchladar.levels.beat import BeatLevel
from torchladar.levels.common import Setup, scene_cnr_db
from torchladar.levels.passband import IFLevel
from torchladar.levels.rician_statistics import (COARSE_TIMES, rayleigh_correlation, rician_mean_of_power, signal_excess,
                                                 window_samples)
from torchladar.signal import Signal

#: at or below this photodiode CNR [dB] the noise profile is the noise-only closed form: the
#: signal x noise products add ``1.3 % * 10**((CNR + 20.2)/10)`` to the noise (measured against
#: the pilot by ``python -m benchmarks.rician``), 0.33 % (0.014 dB) here, and their closed form
#: (:meth:`RicianLevel.signal_noise_profile`) costs about as much as the rest of such a run
NOISE_ONLY_BELOW_CNR_DB = -27.0
#: up to this photodiode CNR [dB] a pilot (``sim.pilot_pulses``) runs the same noise without the signal as a control
#: variate: it measures only the signal x noise excess over the noise-only closed form, whose
#: pulse-to-pulse spread is far smaller than the noise level's, for twice the work per pulse. The
#: variance falls 95x at CNR -26 dB, 25x at -20 dB, 7x at -14 dB and 2.4x at -8 dB for the 40 us
#: chirp, 76x, 19x, 5x and 1.6x for a 4 us one (``python -m benchmarks.rician``): it pays below -10 dB
CONTROL_BELOW_CNR_DB = -10.0


class RicianLevel(BeatLevel):
    """The envelope receiver's range window: exact mean, Gaussian noise of closed-form profile."""

    name = "rician"
    linearised_noise = False  # its noise profile: the closed forms, or a pilot (noise_scale)

    def __init__(self, setup: Setup):
        if setup.scene.per_trial:
            raise ValueError("a RicianLevel computes one scene: a per-trial scene runs as its distinct scenes, "
                             "PerSceneLevel(RicianLevel, setup) (torchladar.levels.make_level builds it)")
        super().__init__(setup)
        self._baseband: BasebandLevel | None = None  # built when first needed (:attr:`baseband`)
        self.pilot_pulses: int | None = setup.sim.pilot_pulses  # null: the closed form; P: a pilot of P pulses
        self.pilot_error_db: float | None = None
        # the photodiode CNR of all the targets together: the signal x noise products grow with the mean |s|**2
        self.cnr_db = scene_cnr_db(setup.cfg, float(setup.scene.total_power_w().reshape(-1)[0]))
        self.noise_only = self.cnr_db <= NOISE_ONLY_BELOW_CNR_DB
        self.measured = self.pilot_pulses is not None and not self.noise_only  # the profile from a pilot
        self.controlled = self.measured and self.cnr_db <= CONTROL_BELOW_CNR_DB

    @property
    def baseband(self) -> BasebandLevel:
        """The exact chain (its receiver, its mean and its pilot) for single pulses: the pilot draws one
        pulse per pilot trial from its own stream, whatever the run's pulses. Built when first needed:
        a run that finds its scene's values kept (:mod:`~torchladar.levels.scene_cache`) needs none."""
        if self._baseband is None:
            self._baseband = BasebandLevel(self.setup)
            self._baseband.noise_stream = STREAM_PILOT
        return self._baseband

    @property
    def pilot_samples(self) -> int:
        """The samples of one pilot pulse (the baseband chain's)."""
        return BasebandLevel.samples_per_pulse(self.setup)

    def tone_bins(self, scene) -> torch.Tensor:
        """``E[Y]``: the range-window bins (normalised by n) of the detector's expected output,
        ``(scenes, K)`` complex128, computed once per scene (the pilot and the draws share it);
        for a strong return plus what the ideal detector leaves out (:meth:`exact_correction`)."""
        mean = self._cached_mean(scene)
        if not self.setup.exact_mean:
            return mean
        return mean + self.cached("correction_cache", lambda: self.exact_correction(scene), across_runs=True)

    def _cached_mean(self, scene) -> torch.Tensor:
        """:meth:`_mean_bins`, once per scene (the draws and the pilot share it, and so do later runs)."""
        return self.cached("mean_cache", lambda: self._mean_bins(scene), across_runs=True)

    def _spectrum(self, scene) -> torch.Tensor:
        """The noise-free envelope's DFT after the front end, ``(scenes, 1, n)`` complex128, once per scene."""
        return self.cached("envelope_spectrum_cache", lambda: self.baseband.envelope_spectrum(scene), across_runs=True)

    def _envelope(self, scene) -> torch.Tensor:
        return torch.fft.ifft(self._spectrum(scene))  # s(t), (scenes, 1, n) complex128

    def _stages(self, detected: torch.Tensor) -> torch.Tensor:
        """The detector's output samples through the linear stages to the range-window bins."""
        bb = self.baseband
        sig = Signal.from_samples(detected, bb.sample_rate_hz)
        return bb.receiver.spectra_after("detector", sig)[..., 0, :].to(torch.complex128)

    def _mean_bins(self, scene) -> torch.Tensor:
        x = self._envelope(scene)
        power = x.real.square() + x.imag.square()  # |x|**2 (float64: no underflow at any amplitude here)
        sigma2 = self.baseband.noise_variance_a2().to(x.device)  # 0 without receiver noise: then the mean is |x|
        return self._stages(rician_mean_of_power(power, sigma2) / math.pi)  # the detector is |x|/pi

    def exact_correction(self, scene) -> torch.Tensor:
        """The exact chain's noise-free window minus the ideal detector's (:mod:`~torchladar.levels.exact_mean`):
        the direct-detection term, the real rectifier's harmonics and the filters' transients."""
        return IFLevel.cached_window_mean(self) - self._stages(self._envelope(scene).abs() / math.pi)

    def release(self) -> None:
        """Drop what only the per-scene values were computed from (the baseband level, the envelope's
        spectrum, the front end's noise correlation: megabytes), keeping the values themselves; what a
        later call needs again is rebuilt (:class:`~torchladar.levels.per_scene.PerSceneLevel` calls it
        once a scene has run)."""
        self._baseband = None
        self.__dict__.pop("front_end_noise", None)
        if getattr(self, "envelope_spectrum_cache", None) is not None:
            delattr(self, "envelope_spectrum_cache")  # a buffer: nn.Module removes it

    def noise_scale(self, trials: range, scene) -> torch.Tensor:
        su = self.setup

        def profile():  # the pilot's error is kept with its profile (a later run reports it)
            q = (self.pilot_profile(scene) if self.measured else self.closed_form_profile() if self.noise_only
                 else self.signal_noise_profile(scene))
            return q.sqrt().to(su.device), self.pilot_error_db

        std, self.pilot_error_db = self.cached("noise_cache", profile, across_runs=True,
                                               seeded=self.measured)  # a pilot: this seed's
        return std.to(su.dtype).reshape(1, 1, -1)

    def pilot_profile(self, scene) -> torch.Tensor:
        """The per-sample variance of the dechirped noise at the beat rate, ``(n_beat,)`` float64
        [A^2], from a pilot of ``sim.pilot_pulses`` pulses (see the module docstring); sets
        :attr:`pilot_error_db`."""
        squares = self._pilot_squares(scene, range(0, self.pilot_pulses))
        error = self._pilot_error(squares)
        self.pilot_error_db = float(10 * math.log10(1 + error)) if len(squares) > 1 else None
        q = squares.mean(0)
        if self.controlled:
            q = q + self.closed_form_profile()
        w = max(1, self.n_beat // 100)  # a moving average over 2% of the pulse
        kernel = torch.ones(1, 1, 2 * w + 1, dtype=torch.float64)
        pad = lambda v: torch.nn.functional.conv1d(v.reshape(1, 1, -1), kernel, padding=w).reshape(-1)  # noqa: E731
        return pad(q) / pad(torch.ones_like(q))  # the moving average, renormalised at the pulse's edges

    def _pilot_error(self, squares: torch.Tensor) -> float:
        """The relative standard error of the pilot's mean noise level, from its pulses' spread."""
        level = squares.mean(-1)
        mean = float(level.mean()) + (float(self.closed_form_profile().mean()) if self.controlled else 0.0)
        return float(level.std()) / mean / math.sqrt(len(level)) if len(level) > 1 else math.inf

    def _pilot_squares(self, scene, trials: range) -> torch.Tensor:
        """Each pilot pulse's squared dechirped noise at the beat rate, ``(len(trials), n_beat)``
        float64 [A^2], scaled to the draws: the baseband chain's range window minus its exact mean,
        with LPF2 undone (the draws get it again, :meth:`BeatLevel.run_chunk`), to the beat-rate
        samples. These hold the window's ``2K`` real degrees of freedom on ``n_beat = 2K + 2``
        samples, and the draws put ``mean(q)/n_beat`` into each bin, so the squares are scaled by
        ``n_beat/(2K)`` (without it the drawn noise is ``K/(K + 1)`` of the chain's: 0.10 dB low
        for a 4 us pulse). With the control variate, minus the same noise's scaled square without
        the signal, whose expectation is the closed form (:meth:`noise_only_profile`)."""
        bb = self.baseband
        su = bb.setup
        signal = self._spectrum(scene).to(su.cdtype)
        noise = torch.zeros((len(trials), 1, bb.n), dtype=su.cdtype, device=su.device)
        bb.add_noise(noise, trials, range(1), 1)  # one pulse per pilot trial, from the pilot's own stream
        with torch.no_grad():  # with the control variate, the same noise without the signal alongside
            _, taps = bb.back_end(torch.cat([signal + noise, noise]) if self.controlled else signal + noise,
                                  ("presum_fft",))
        window = taps["presum_fft"][:, 0, :].to(torch.complex128).cpu()
        window, alone = window[:len(trials)], window[len(trials):]
        lpf2 = self.lpf2.cpu().double().clamp_min(1e-12)
        scale = self.n_beat / (2 * len(su.window_bins))
        model_mean = self._cached_mean(scene).cpu()  # the pilot's own mean
        squares = self._beat_samples((window - model_mean) / lpf2).square() * scale
        if self.controlled:  # its mean is zero: the mean removal takes the constant E|n|/pi away
            squares = squares - self._beat_samples(alone / lpf2).square() * scale
        return squares

    def closed_form_profile(self) -> torch.Tensor:
        """:meth:`noise_only_profile`, computed once per level."""
        return self.cached("closed_form_cache", self.noise_only_profile, across_runs=True)

    def noise_only_profile(self) -> torch.Tensor:
        """The per-sample variance profile at the beat rate, ``(n_beat,)`` float64 [A^2], of the
        dechirped rectifier noise without a signal, in closed form: the rectified noise's
        autocovariance ``C[m] = (sigma**2/pi**2)*(pi/4)*[2F1(-1/2, -1/2; 1; |rho[m]|**2) - 1]``
        (:func:`rayleigh_correlation`, ``rho`` the envelope's correlation from the front end's
        ``|H|**2``), its spectrum ``S`` at the baseband rate, and the dechirp's local map
        ``q(t) = S(f_i(t))/2 * |H_LPF1(f_i(t))|**2`` (the real reference chirp at ``f_i = f0 + k*t``;
        S is even), scaled from the n baseband samples to the n_beat beat-rate samples."""
        bb = self.baseband
        _, rho2, sigma2 = self.front_end_noise
        cov = sigma2 / math.pi**2 * (math.pi / 4) * (rayleigh_correlation(rho2) - 1)
        spectrum = torch.fft.fft(cov).real  # per-sample PSD on the n bins of the baseband rate
        f_i = self._instantaneous_hz(torch.arange(self.n_beat, dtype=torch.float64) / self.sample_rate_hz)
        pos = f_i * bb.n / bb.sample_rate_hz  # fractional bin of f_i (positive frequencies)
        lo = pos.floor().long().clamp(0, bb.n - 2)
        w = pos - lo
        s_at = spectrum[lo] * (1 - w) + spectrum[lo + 1] * w
        return 0.5 * s_at * self._lpf1(f_i) ** 2 * self.n_beat / bb.n

    def signal_noise_profile(self, scene) -> torch.Tensor:
        """The per-sample variance profile at the beat rate, ``(n_beat,)`` float64 [A^2], with the
        rectifier's signal x noise products in closed form: :meth:`noise_only_profile` plus the
        difference the signal makes (:func:`~torchladar.levels.rician_statistics.signal_excess`, the
        complex Mehler expansion of ``Cov(|x1|, |x2|)``), computed on
        :data:`~torchladar.levels.rician_statistics.COARSE_TIMES` times and interpolated to the beat rate."""
        bb = self.baseband
        rho, rho2, sigma2 = self.front_end_noise
        pulse_s = self.setup.system.pulse_length_s
        width = window_samples(bb.sample_rate_hz, bb.n)
        coarse = min(COARSE_TIMES, self.n_beat, math.ceil(bb.n / width))  # one time per window at most
        t_m = (torch.arange(coarse, dtype=torch.float64) + 0.5) * (pulse_s / coarse)
        s = self._envelope(scene).reshape(-1).to(torch.complex128).cpu()
        excess = signal_excess(s, sigma2, rho, bb.sample_rate_hz, t_m, self._instantaneous_hz(t_m))
        t = torch.arange(self.n_beat, dtype=torch.float64) / self.sample_rate_hz
        pos = (t * (coarse / pulse_s) - 0.5).clamp(0, coarse - 1)
        lo = pos.floor().long().clamp(0, max(coarse - 2, 0))
        w = (pos - lo).clamp(0, 1)
        at = excess[lo] * (1 - w) + excess[(lo + 1).clamp_max(coarse - 1)] * w
        c2_over_pi2 = sigma2 / (4 * math.pi)  # c**2/pi**2, c = sigma*sqrt(pi)/2: the detector is |x|/pi
        lpf1 = self._lpf1(self._instantaneous_hz(t))
        return self.closed_form_profile() + at * c2_over_pi2 * lpf1**2 * self.n_beat / bb.n

    @cached_property
    def front_end_noise(self) -> tuple[torch.Tensor, torch.Tensor, float]:
        """The rectifier's input noise: its correlation coefficient ``rho`` (``(n,)`` complex128, from
        the front end's ``|H|**2``), ``|rho|**2`` and its variance ``sigma**2`` [A^2]."""
        bb = self.baseband
        acf = torch.fft.ifft(bb.response.double().cpu() ** 2)
        rho2 = (acf.real**2 + acf.imag**2) / acf[0].real ** 2  # |rho|**2, without the square root of |acf|
        return acf / acf[0].real, rho2, float(bb.noise_variance_a2().reshape(-1)[0])

    def _instantaneous_hz(self, t_s: torch.Tensor) -> torch.Tensor:
        """``|f_i(t)|``: the reference chirp's instantaneous frequency at times since the pulse began."""
        start, rate = self.setup.sweep
        return (start + rate * t_s).abs()

    def expected_noise_per_bin(self, windowed: bool = True) -> torch.Tensor:
        """``E|N_k|**2`` of one pulse in the range window (the noise profile's mean level over n_beat; with
        ``windowed``, weighted by the range window's ``w**2``, :meth:`BeatLevel.windowed_mean`)."""
        if self.setup.psd_zero:  # no receiver noise (the closed form of a noise-free run): no profile to compute
            return torch.zeros(1, dtype=torch.float64)
        std = self.noise_scale(range(0, 1), self.setup.scene).double().reshape(-1).cpu()
        return (self.windowed_mean(std.square(), windowed) / self.n_beat).reshape(1)

    def plan(self) -> list[dict[str, Any]]:
        rows = super().plan()
        su = self.setup
        for row in rows:
            if row["stage"] == "beat_tone":
                extra = (" plus the exact chain's deterministic correction (the if level noise-free)"
                         if su.exact_mean else "")
                row.update(rate_hz=float(su.sim.baseband_sample_rate_hz),
                           note="exact mean: the Rician mean E|x|/pi of the baseband envelope through LPF1, dechirp, "
                           f"LPF2{extra}; bins of the range window only; once per scene")
            if row["stage"] == "noise" and not su.psd_zero:
                how = (f"the noise-only closed form (CNR {self.cnr_db:.1f} dB)" if self.noise_only else
                       f"measured by a pilot of {self.pilot_pulses} baseband pulses (own stream"
                       + ("; the same noise without the signal as a control variate)" if self.controlled else ")")
                       if self.measured else
                       f"the closed form with the signal x noise products (CNR {self.cnr_db:.1f} dB)")
                row["note"] = f"Gaussian, its profile {how}, once per scene; " + row["note"].split("; ", 1)[-1]
        return rows

    def validity(self) -> dict[str, Any]:
        if self.noise_only:
            excess = 0.013 * 10 ** ((self.cnr_db + 20.2) / 10)
            return {"model": "rician: exact mean; Gaussian noise, the noise-only closed-form profile",
                    "noise_profile": "closed form", "signal_x_noise_excess_db": 10 * math.log10(1 + excess)}
        if not self.measured:
            return {"model": "rician: exact mean; Gaussian noise, the closed-form profile with the signal x noise "
                             "products", "noise_profile": "closed form, signal x noise"}
        return {"model": "rician: exact mean; Gaussian noise with a pilot-measured profile", "noise_profile": "pilot",
                "pilot_pulses": self.pilot_pulses, "pilot_noise_error_db": self.pilot_error_db,
                "pilot_control_variate": self.controlled}
