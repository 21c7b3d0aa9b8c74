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
* **Noise, Gaussian, its profile in closed form or measured.** The noise of a window bin sums
  thousands of weakly correlated rectifier samples, so it is Gaussian to high accuracy (checked
  against the baseband chain at Pfa 1e-4 and 1e-6 by ``python -m benchmarks.rician``). Its
  second-order statistics hold the rectifier's noise x noise and signal x noise products. Far
  below threshold (photodiode CNR <= :data:`NOISE_ONLY_BELOW_CNR_DB`, the thesis's own scene) the
  first alone matter, and their profile is a closed form (:meth:`RicianLevel.noise_only_profile`:
  the Rayleigh envelope's autocovariance, a hypergeometric function of the correlation
  coefficient, Middleton; Davenport & Root); the signal x noise products, bivariate Rician
  integrals, would add ``1.3 % * 10**((CNR + 20.2)/10)`` (0.33 % at the switch). Above it they
  are measured: a pilot of ``sim.pilot_pulses`` pulses of the exact baseband chain, from a random stream of its
  own (:data:`~torchladar.impairments.STREAM_PILOT`), gives the dechirped noise at the beat rate,
  ``d_p(t)`` (the window bins minus ``E[Y]``), whose variance profile ``q(t) = c*mean_p d_p(t)**2``,
  smoothed over 2 % of the pulse, is the non-stationary profile the ensemble is drawn with (as the
  ``beat`` level draws its own). ``c = n_beat/(2K)``: the K window bins are ``2K`` real degrees of
  freedom on ``n_beat = 2K + 2`` samples, and the draws put ``mean(q)/n_beat`` into each bin. Up to
  :data:`CONTROL_BELOW_CNR_DB` the pilot runs the same noise without the signal alongside, as a
  control variate: ``q = q_closed + c*mean_p(d_p**2 - d0_p**2)``, the signal x noise excess over
  the closed form measured with a far smaller spread. The pilot's own Monte Carlo error of the
  noise level is reported (``simulation.validity.pilot_noise_error_db``); the plain pilot's is
  about ``4.34*sqrt(2/(P*n_beat))`` dB for P pulses, and ``sim.pilot_pulses=null`` (the default)
  takes enough for :data:`PILOT_ERROR_DB` (5 pulses of the thesis's 40 us chirp, 44 of a 4 us
  one), the controlled pilot as many as its spread after :data:`CONTROL_FIRST_PULSES` asks for.
  The closed form is 0.6 % above the pilot for a 4 us chirp (0.03 dB; within 0.2 % at 10 and 40 us),
  an error the controlled pilot keeps.

Several point targets (``scene.targets``): ``s`` is their summed envelope, so the mean holds the
rectifier's products of the targets exactly; the pilot runs the chain with every target, and the
CNR that picks the noise profile is the targets' together (the signal x noise products grow with
the mean ``|s|**2``).

What it takes from the baseband level, it keeps: the ideal envelope detector (the rectifier's
harmonics and their aliasing are left out; ``docs/benchmarks.md`` measures baseband against
passband). Coherent integration of N pulses is drawn as one pulse of noise with 1/N of the
variance (exact for Gaussian noise). Refused by name (:func:`~torchladar.validation.validate_run`):
the I/Q receiver (``beat`` is exact for it), a per-trial scene (the pilot is per scene), target
models, laser phase noise, Doppler, non-coherent integration and custom receiver stages.
"""

from __future__ import annotations

import math
from typing import Any

import torch

from torchladar.impairments import STREAM_PILOT
from torchladar.levels.baseband import BasebandLevel
from torchladar.levels.beat import BeatLevel
from torchladar.levels.common import Setup, scene_cnr_db
from torchladar.levels.passband import IFLevel
from torchladar.signal import Signal

#: the pilot's Monte Carlo error (one standard error) of the noise level when ``sim.pilot_pulses``
#: is null [dB]: the level's target is the output SNR within max(0.3 dB, 2 sigma) of the exact
#: chain, and 0.3 dB is three of these (a common error of the run: the reported interval, from
#: the run's trials, does not hold it; ``simulation.validity.pilot_noise_error_db`` does)
PILOT_ERROR_DB = 0.1
#: at or below this photodiode CNR [dB] the noise profile is the noise-only closed form: the
#: signal x noise products add ``1.3 % * 10**((CNR + 20.2)/10)`` to the noise (measured against
#: the pilot by ``python -m benchmarks.rician``), 0.33 % (0.014 dB) here
NOISE_ONLY_BELOW_CNR_DB = -27.0
#: up to this photodiode CNR [dB] the pilot runs the same noise without the signal as a control
#: variate: it measures only the signal x noise excess over the noise-only closed form, whose
#: pulse-to-pulse spread is far smaller than the noise level's, for twice the work per pulse. The
#: variance falls 95x at CNR -26 dB, 25x at -20 dB, 7x at -14 dB and 2.4x at -8 dB for the 40 us
#: chirp, 76x, 19x, 5x and 1.6x for a 4 us one (``python -m benchmarks.rician``): it pays below -10 dB
CONTROL_BELOW_CNR_DB = -10.0
#: the controlled pilot's pulses before it sizes itself from its own spread
CONTROL_FIRST_PULSES = 8


def rician_mean(s_abs: torch.Tensor, sigma: torch.Tensor) -> torch.Tensor:
    """``E|s + n|`` for ``n`` circular complex Gaussian with ``E|n|**2 = sigma**2`` (float64).

    >>> import torch
    >>> s = torch.tensor([0.0, 1.0, 100.0], dtype=torch.float64)
    >>> m = rician_mean(s, torch.tensor(1.0, dtype=torch.float64))
    >>> [round(float(v), 6) for v in m]  # sqrt(pi)/2 (Rayleigh), ..., -> |s| + sigma**2/(4|s|)
    [0.886227, 1.30856, 100.0025]
    """
    sigma = torch.as_tensor(sigma, dtype=torch.float64)
    return rician_mean_of_power(s_abs.square(), sigma.square())


def rician_mean_of_power(s_power: torch.Tensor, sigma2: torch.Tensor) -> torch.Tensor:
    """:func:`rician_mean` from ``|s|**2`` and ``sigma**2`` (float64): a complex envelope's
    ``re**2 + im**2`` costs a twelfth of its squared ``|s|`` (torch's complex ``abs``, a ``hypot`` per
    sample; ``python -m benchmarks.bench_micro``), and the mean needs ``|s|`` only through ``u = |s|**2/sigma**2``."""
    if bool(torch.all(sigma2 == 0)):
        return s_power.sqrt()
    return sigma2.sqrt() * (math.sqrt(math.pi) / 2) * laguerre_half(s_power / sigma2)


#: below this ``u`` :func:`laguerre_half` sums its power series (:data:`_SERIES`)
SERIES_BELOW_U = 0.25
#: the power series of ``L_1/2(-u) = 1F1(-1/2; 1; -u)``: ``c_k = (-1/2)_k*(-1)**k/(k!)**2``,
#: ``c_(k+1) = -c_k*(k - 1/2)/(k + 1)**2``; 12 terms leave ``7.6e-19`` of the value at u = 0.25 (mpmath)
_SERIES = [1.0]
for _k in range(11):
    _SERIES.append(-_SERIES[-1] * (_k - 0.5) / (_k + 1) ** 2)


def laguerre_half(u: torch.Tensor) -> torch.Tensor:
    """``L_1/2(-u) = exp(-u/2)*[(1 + u)*I0(u/2) + u*I1(u/2)]`` (float64, ``u >= 0``): below
    :data:`SERIES_BELOW_U` its power series by Horner's rule (the thesis's own scene: u of order
    1e-3 everywhere), above it ``i0e`` and ``i1e``. The series costs about a ninth of the Bessel
    functions (``python -m benchmarks.bench_micro``); both are within 4e-15 of scipy's ``hyp1f1``
    (``tests/test_rician.py``).

    >>> import torch
    >>> [round(float(v), 12) for v in laguerre_half(torch.tensor([0.0, 0.2, 0.3], dtype=torch.float64))]
    [1.0, 1.097504945791, 1.14508818262]
    """
    series = torch.full_like(u, _SERIES[-1])
    for c in reversed(_SERIES[:-1]):
        series = series * u + c
    big = u >= SERIES_BELOW_U
    if not bool(big.any()):
        return series
    ub = u[big]
    half = ub / 2
    series[big] = (1 + ub) * torch.special.i0e(half) + ub * torch.special.i1e(half)
    return series


#: the arithmetic-geometric mean's steps at most: it converges quadratically, and 24 steps reach
#: ``1 - z = 1e-300`` (``z = 1`` itself is ``4/pi``, outside the loop)
AGM_STEPS = 24
#: the AGM stops once every ``c_n`` is below this: the next one, ``c_n**2/(4*a)``, adds less than 1e-19
AGM_DONE = 1e-9


def rayleigh_correlation(z: torch.Tensor) -> torch.Tensor:
    """``2F1(-1/2, -1/2; 1; z)``: ``E[|n1|*|n2|] = (pi/4)*sigma**2*2F1(..., |rho|**2)`` for two
    circular complex Gaussians of variance ``sigma**2`` and correlation coefficient ``rho``
    (Middleton; Davenport & Root, ch. 9), by complete elliptic integrals of modulus ``k = sqrt(z)``:
    ``(2/pi)*[2*E(k) - (1 - k**2)*K(k)]``, both from the arithmetic-geometric mean (float64).

    >>> import torch
    >>> v = rayleigh_correlation(torch.tensor([0.0, 0.5, 1.0], dtype=torch.float64))
    >>> [round(float(x), 6) for x in v]  # 1, ..., 4/pi
    [1.0, 1.132495, 1.27324]
    """
    z = torch.as_tensor(z, dtype=torch.float64).clamp(0.0, 1.0)
    out = 1 + z * (1 / 4 + z * (1 / 64 + z / 256))  # the series, exact to 25*z**4/16384 (< 2e-19 for z < 1e-4)
    out[z >= 1] = 4 / math.pi
    big = (z >= 1e-4) & (z < 1)
    if bool(big.any()):
        zb = z[big]
        a, b, c = torch.ones_like(zb), torch.sqrt(1 - zb), torch.sqrt(zb)
        total, power = 0.5 * c**2, 0.5
        for _ in range(AGM_STEPS):
            a, b, c = (a + b) / 2, torch.sqrt(a * b), (a - b) / 2
            power *= 2
            total = total + power * c**2
            if float(c.max()) < AGM_DONE:  # the next c is c**2/(4a): below 1e-19 of the sum
                break
        k_int = math.pi / (2 * a)
        out[big] = (2 / math.pi) * (2 * k_int * (1 - total) - (1 - zb) * k_int)
    return out


class RicianLevel(BeatLevel):
    """The envelope receiver's range window: exact mean, Gaussian noise of measured profile."""

    name = "rician"
    linearised_noise = False  # its noise profile: the closed form or the pilot (noise_scale)

    def __init__(self, setup: Setup):
        if setup.scene.per_trial:
            from torchladar.config import ConfigError

            raise ConfigError("sim.fidelity = 'rician' is invalid for a per-trial scene (a batch sweep, per-trial "
                              "ranges or powers): its noise profile is one per scene; use baseband")
        super().__init__(setup)
        self._baseband: BasebandLevel | None = None  # built when first needed (:attr:`baseband`)
        # P pulses of n_beat samples estimate the mean noise level to sqrt(2/(P*n_beat)) (chi-square)
        auto = math.ceil(2 / (self.n_beat * (PILOT_ERROR_DB / (10 / math.log(10))) ** 2))
        self.pilot_pulses = int(setup.sim.pilot_pulses or max(auto, 4))
        self.pilot_pulses_taken: int | None = None  # the pulses the pilot took (it sizes itself with the control variate)
        self.pilot_error_db: float | None = None
        # the photodiode CNR of all the targets together: the signal x noise products grow with the mean |s|**2
        self.cnr_db = scene_cnr_db(setup.cfg, float(setup.scene.total_power_w().reshape(-1)[0]))
        self.noise_only = self.cnr_db <= NOISE_ONLY_BELOW_CNR_DB
        self.controlled = not self.noise_only and self.cnr_db <= CONTROL_BELOW_CNR_DB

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

    def noise_scale(self, trials: range, scene) -> torch.Tensor:
        su = self.setup

        def measure():  # the pilot's count and error are kept with its profile (a later run reports them)
            profile = self.closed_form_profile() if self.noise_only else self.pilot_profile(scene)
            return profile.sqrt().to(su.device), self.pilot_pulses_taken, self.pilot_error_db

        std, self.pilot_pulses_taken, self.pilot_error_db = self.cached(
            "noise_cache", measure, across_runs=True, seeded=not self.noise_only)  # the pilot: this seed's
        return std.to(su.dtype).reshape(1, 1, -1)

    def pilot_profile(self, scene) -> torch.Tensor:
        """The per-sample variance of the dechirped noise at the beat rate, ``(n_beat,)`` float64
        [A^2], from the pilot (see the module docstring); sets :attr:`pilot_pulses_taken` (at most
        :attr:`pilot_pulses`) and :attr:`pilot_error_db`."""
        squares = self._pilot_squares(scene, range(0, self.pilot_first_pulses()))
        if self.controlled and self.setup.sim.pilot_pulses is None:  # as many more as its own spread asks for
            need = min(self.pilot_pulses, math.ceil(len(squares) * (self._pilot_error(squares) / self._target) ** 2))
            if need > len(squares):
                squares = torch.cat([squares, self._pilot_squares(scene, range(len(squares), need))])
        self.pilot_pulses_taken = len(squares)
        error = self._pilot_error(squares)
        self.pilot_error_db = float(10 * math.log10(1 + error)) if len(squares) > 1 else None
        q = squares.mean(0)
        if self.controlled:
            q = q + self.closed_form_profile()
        w = max(1, self.n_beat // 100)  # a moving average over 2% of the pulse
        kernel = torch.ones(1, 1, 2 * w + 1, dtype=torch.float64)
        pad = lambda v: torch.nn.functional.conv1d(v.reshape(1, 1, -1), kernel, padding=w).reshape(-1)  # noqa: E731
        return pad(q) / pad(torch.ones_like(q))  # the moving average, renormalised at the pulse's edges

    @property
    def _target(self) -> float:
        """The relative Monte Carlo error of the noise level that the pilot aims at."""
        return 10 ** (PILOT_ERROR_DB / 10) - 1

    def pilot_first_pulses(self) -> int:
        """The pilot's pulses before it looks at its own spread: ``sim.pilot_pulses``; by default
        the chi-square count for :data:`PILOT_ERROR_DB` (:attr:`pilot_pulses`), or with the control
        variate :data:`CONTROL_FIRST_PULSES` (it then takes as many more as its spread asks for,
        at most that count)."""
        if self.setup.sim.pilot_pulses is not None or not self.controlled:
            return self.pilot_pulses
        return min(self.pilot_pulses, CONTROL_FIRST_PULSES)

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
        bb, su = self.baseband, self.setup
        h2 = bb.response.double().cpu() ** 2
        acf = torch.fft.ifft(h2)
        rho2 = (acf.real**2 + acf.imag**2) / acf[0].real ** 2  # |rho|**2, without the square root of |acf|
        sigma2 = float(bb.noise_variance_a2().reshape(-1)[0])
        cov = sigma2 / math.pi**2 * (math.pi / 4) * (rayleigh_correlation(rho2) - 1)
        spectrum = torch.fft.fft(cov).real  # per-sample PSD on the n bins of the baseband rate
        t = torch.arange(self.n_beat, dtype=torch.float64) / self.sample_rate_hz
        start, rate = su.sweep
        f_i = (start + rate * t).abs()
        pos = f_i * bb.n / bb.sample_rate_hz  # fractional bin of f_i (positive frequencies)
        lo = pos.floor().long().clamp(0, bb.n - 2)
        w = pos - lo
        s_at = spectrum[lo] * (1 - w) + spectrum[lo + 1] * w
        return 0.5 * s_at * self._lpf1(f_i) ** 2 * self.n_beat / bb.n

    def expected_noise_per_bin(self, windowed: bool = True) -> torch.Tensor:
        """``E|N_k|**2`` of one pulse in the range window (the pilot's mean level over n_beat; with
        ``windowed``, weighted by the range window's ``w**2``, :meth:`BeatLevel.windowed_mean`)."""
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
                       f"measured by a pilot of {CONTROL_FIRST_PULSES} to {self.pilot_pulses} baseband pulse pairs "
                       "(own stream; the same noise without the signal as a control variate on the closed form)"
                       if self.controlled and self.setup.sim.pilot_pulses is None else
                       f"measured by a pilot of {self.pilot_pulses} baseband pulses (own stream"
                       + ("; the same noise without the signal as a control variate)" if self.controlled else ")"))
                row["note"] = f"Gaussian, its profile {how}, once per scene; " + row["note"].split("; ", 1)[-1]
        return rows

    def validity(self) -> dict[str, Any]:
        if self.noise_only:
            excess = 0.013 * 10 ** ((self.cnr_db + 20.2) / 10)
            return {"model": "rician: exact mean; Gaussian noise, the noise-only closed-form profile",
                    "noise_profile": "closed form", "signal_x_noise_excess_db": 10 * math.log10(1 + excess)}
        return {"model": "rician: exact mean; Gaussian noise with a pilot-measured profile", "noise_profile": "pilot",
                "pilot_pulses": self.pilot_pulses_taken, "pilot_noise_error_db": self.pilot_error_db,
                "pilot_control_variate": self.controlled}
