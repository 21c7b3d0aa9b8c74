"""Physical impairments of the return: target models, laser phase noise, Doppler, turbulence.

Pure functions (tensors in, tensors out) and :class:`ImpairmentModel`, the few numbers and
per-trial factors a fidelity level asks for. ``docs/physics.md`` has the models, their
references, their validation and their effect on the thesis's design.

Where each enters (every level; :mod:`torchladar.levels`):

* **target model** (thesis eqs. 2-2 to 2-4): a complex factor ``g[trial, pulse]`` on the return
  *field*. Everything up to the detector is linear in the return field except the
  direct-detection term ``resp*|E_r|**2`` (about ``sqrt(P_in/P_lo)/2 ~ 1e-5`` of the IF term),
  so ``g`` multiplies the deterministic IF term and ``|g|**2`` the direct-detection term
  (the levels keep the two apart when an impairment is on). ``glint``: ``|g| = 1`` with a
  uniform random phase per trial (the unknown absolute range on the scale of lambda; constant
  over the pulses of a static target); ``speckle``: circular complex Gaussian, ``E|g|**2 = 1``
  (Rayleigh amplitude), AR(1) across pulses with coefficient ``rho``
  (``g_p = rho*g_{p-1} + sqrt(1 - rho**2)*w_p``: 0 independent pulses, 1 frozen speckle);
  ``mixture``: Rician, ``g = sqrt(K/(K+1))*glint + sqrt(1/(K+1))*speckle``.
* **laser phase noise**: the laser's phase is a Wiener process with
  ``E[(phi(t+s) - phi(t))**2] = 2*pi*dnu*|s|`` (a Lorentzian line of full width ``dnu``). The
  LO is the laser itself (shifted by the AOM), so the IF carries ``dphi(t) = phi(t - tau) -
  phi(t)``, ``tau = 2R/c``. :func:`laser_phase_difference` samples it exactly (in distribution)
  on a grid of the pulse, jointly over the pulses of a trial (pulse ``p`` at ``p*PRI``); the
  levels interpolate it linearly to their sample times and multiply the IF term's analytic
  signal (complex envelope, dechirped tone) by ``exp(j*dphi)``. Several targets, one laser:
  :func:`laser_phase_differences` draws the same ``phi`` at the LO times and every target's transmit
  times, ``dphi_k = phi(t - tau_k) - phi(t)``, and the levels rotate each target's IF term by its own
  (:meth:`ImpairmentModel.target_phase_rotations`).
* **Doppler** (eq. 2-5): ``f_D = -2*Rdot/lambda``, ``Rdot`` the range rate (positive receding),
  so an approaching target raises the return's frequency (the thesis's convention). The LO sits
  below the carrier (:mod:`torchladar.photodetector`), so the IF rises by ``f_D``: the IF
  complex envelope gets ``exp(j*2*pi*f_D*t)`` within a pulse and ``exp(j*2*pi*f_D*p*PRI)`` from
  pulse to pulse. Left out (negligible): the chirp envelope's compression ``2*Rdot/c`` (a beat
  shift of ``f_stop*2*Rdot/c`` = 24 Hz at 10 m/s, 1e-3 of a bin) and the range walk
  ``Rdot*N*PRI`` over the integration (1 mm per pulse at 10 m/s).
* **turbulence** (thesis 2.2.2, receiver coherence loss): the heterodyne mixing efficiency of a
  receiver of diameter ``D`` in a field of coherence length ``r0`` (Fried 1967),
  ``eta = [1 + (D/r0)**(5/3)]**(-6/5)`` (:func:`turbulence_efficiency`), on the IF power: the
  link budget's coherent SNR and the simulation's ``A0`` (as ``sqrt(eta)``). The direct-detection
  power and the shot noise are unchanged (the power arrives; it just does not mix).

* **a multimode receiver** (docs/physics.md, section 9; ``system.receiver_modes`` = M,
  ``system.mode_combining``): one LO mixes one mode of the M collected, a mixing efficiency ``1/M``
  (:func:`mode_mixing_efficiency`; the photodiode's shot noise is all M modes', :func:`collected_modes`);
  M modes each against its own LO are M independent channels (:func:`mode_targets`: speckle in every
  mode, a glint in mode 0) combined in power, whose Pd is :func:`pd_looks` (the simulator runs a level
  per mode on :func:`mode_config`'s streams).

Random numbers: per trial from :func:`torchladar.rng.randn_per_trial`, one stream per
impairment (the noise uses stream 0, the ``z`` tap stream 1), so results do not depend on the
chunking. An impairment switched off draws nothing and leaves the result bitwise unchanged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Iterable

import torch

from torchladar.config import ImpairmentConfig
from torchladar.constants import SPEED_OF_LIGHT_M_S
from torchladar.rng import pulse_span, randn_per_trial
from torchladar.waveform import phasor

#: random streams of :func:`torchladar.rng.randn_per_trial` (0: receiver noise, 1: the z tap's noise)
STREAM_SPECKLE = 2
STREAM_GLINT_PHASE = 3
STREAM_PHASE_NOISE = 4
STREAM_FOLDED_DOWN = 5  # the beat level's one noise draw for up_down's down chirps
STREAM_PILOT = 6  # the rician level's pilot of the baseband chain
#: target ``k >= 1`` of ``scene.targets`` draws its speckle from stream ``STREAM_TARGET_BASE + 2*k`` and its
#: glint phase from ``STREAM_TARGET_BASE + 2*k + 1`` (target 0 draws from STREAM_SPECKLE, STREAM_GLINT_PHASE:
#: a scene of one target is the run it always was); above every other stream
STREAM_TARGET_BASE = 16

TARGET_MODELS = ("none", "glint", "speckle", "mixture")
INTEGRATIONS = ("coherent", "noncoherent")


# ------------------------------------------------------------------------------ turbulence


def turbulence_efficiency(d_over_r0) -> torch.Tensor:
    """Heterodyne mixing efficiency through turbulence, ``[1 + (D/r0)**(5/3)]**(-6/5)``.

    The closed-form approximation of Fried's (1967) numerically integrated result for a
    circular aperture of diameter D in a field of coherence length r0 (thesis 2.2.2, "receiver
    coherence loss"): 1 for ``D << r0``, ``(r0/D)**2`` for ``D >> r0`` (the aperture acts as
    one of diameter ~r0). ``d_over_r0 = 0`` is no turbulence.

    >>> round(float(turbulence_efficiency(1.0)), 4)
    0.4353
    """
    x = torch.as_tensor(d_over_r0, dtype=torch.float64)
    return (1.0 + x ** (5.0 / 3.0)) ** (-6.0 / 5.0)


# ------------------------------------------------------------------------------------ Doppler


def range_rate_m_s(target_velocity_m_s: float, platform_velocity_m_s: float) -> float:
    """``Rdot`` [m/s]: the target's line-of-sight velocity (positive away from the transceiver)
    minus the platform's (positive toward the target)."""
    return float(target_velocity_m_s) - float(platform_velocity_m_s)


def doppler_shift_hz(range_rate: float, wavelength_m: float) -> float:
    """Eq. 2-5: ``f_D = -2*Rdot/lambda`` [Hz]; positive for an approaching target."""
    return -2.0 * float(range_rate) / float(wavelength_m)


def doppler_of(velocity_m_s: float, platform_velocity_m_s: float, wavelength_m: float) -> float:
    """A return's Doppler shift [Hz]: :func:`doppler_shift_hz` of the range rate
    :func:`range_rate_m_s` ``(velocity, platform)``; exactly 0.0 when the range rate is 0."""
    rate = range_rate_m_s(velocity_m_s, platform_velocity_m_s)
    return doppler_shift_hz(rate, wavelength_m) if rate != 0.0 else 0.0


def target_motions(scene: Any) -> list[tuple[float, str]]:
    """``(velocity_m_s, model)`` of each target of ``scene.targets`` (empty without them)."""
    return [(float(getattr(t, "velocity_m_s", 0.0)), str(getattr(t, "model", "none")))
            for t in (getattr(scene, "targets", None) or [])]


def pulse_doppler_phase(doppler_hz: float, pulses: int | range, pri_s: float, device=None) -> torch.Tensor:
    """``exp(j*2*pi*f_D*p*PRI)`` for ``p = 0..pulses-1`` (or ``p`` in a range), complex128."""
    span = range(pulses) if isinstance(pulses, int) else pulses
    cycles = doppler_hz * pri_s * torch.arange(span.start, span.stop, span.step, dtype=torch.float64, device=device)
    return phasor(2 * math.pi * (cycles - torch.floor(cycles)))


# ------------------------------------------------------------------------------ target models


def complex_normal(trials: Iterable[int], shape: tuple[int, ...], seed: int, stream: int,
                   device=None) -> torch.Tensor:
    """Circular complex Gaussian ``CN(0, 1)`` draws, ``(len(trials), *shape)`` complex128."""
    g = randn_per_trial(trials, tuple(shape) + (2,), seed, stream, torch.float64, device or "cpu")
    return torch.view_as_complex(g) / math.sqrt(2.0)


def ar1(w: torch.Tensor, rho: float) -> torch.Tensor:
    """AR(1) along the last dim: ``g_0 = w_0``, ``g_p = rho*g_{p-1} + sqrt(1 - rho**2)*w_p``.

    For unit-power ``w`` every ``g_p`` has unit power and ``E[g_p*conj(g_q)] = rho**|p - q|``.
    """
    if rho == 0.0:
        return w
    out = torch.empty_like(w)
    out[..., 0] = w[..., 0]
    c = math.sqrt(max(0.0, 1.0 - rho * rho))
    for p in range(1, w.shape[-1]):
        out[..., p] = rho * out[..., p - 1] + c * w[..., p]
    return out


def target_streams(k: int) -> tuple[int, int]:
    """``(speckle, glint phase)``: the random streams of target ``k``'s factor ``g_k`` (target 0: the
    one-target streams :data:`STREAM_SPECKLE`, :data:`STREAM_GLINT_PHASE`; target ``k >= 1``:
    ``STREAM_TARGET_BASE + 2*k`` and ``+ 1``, so no two targets and no other draw share a stream).

    >>> target_streams(0), target_streams(1), target_streams(2)
    ((2, 3), (18, 19), (20, 21))
    """
    if k == 0:
        return STREAM_SPECKLE, STREAM_GLINT_PHASE
    return STREAM_TARGET_BASE + 2 * int(k), STREAM_TARGET_BASE + 2 * int(k) + 1


def target_factor(model: str, trials: Iterable[int], pulses: int, seed: int, rician_k: float = 1.0,
                  rho: float = 0.0, device=None, streams: tuple[int, int] = (STREAM_SPECKLE, STREAM_GLINT_PHASE)
                  ) -> torch.Tensor | None:
    """The target's complex field factor ``g`` ``(len(trials), pulses)`` complex128, unit mean
    power; ``None`` for ``model="none"`` (the deterministic return of the unimpaired scene).
    ``streams``: the ``(speckle, glint phase)`` random streams (:func:`target_streams`)."""
    trials = list(trials)
    if model == "none":
        return None
    if model not in TARGET_MODELS:
        raise ValueError(f"model = {model!r} is invalid: use one of {', '.join(TARGET_MODELS)}")
    glint = speckle = None
    if model in ("glint", "mixture"):
        z = complex_normal(trials, (1,), seed, streams[1], device)
        glint = (z / z.abs()).expand(len(trials), pulses)  # uniform phase, |g| = 1, fixed over pulses
    if model in ("speckle", "mixture"):
        speckle = ar1(complex_normal(trials, (pulses,), seed, streams[0], device), rho)
    if model == "glint":
        return glint.clone()
    if model == "speckle":
        return speckle
    k = float(rician_k)
    return math.sqrt(k / (k + 1.0)) * glint + math.sqrt(1.0 / (k + 1.0)) * speckle


def coherent_gain(model: str, pulses: int, rician_k: float = 1.0, rho: float = 0.0) -> float:
    """``E|mean_p g_p|**2``: the expected signal power after coherent integration, relative to a
    deterministic return (1 for glint; ``(1/P**2)*sum_pq rho**|p-q|`` for speckle)."""
    if model in ("none", "glint"):
        return 1.0
    p = torch.arange(pulses, dtype=torch.float64)
    corr = float((rho ** (p.unsqueeze(0) - p.unsqueeze(1)).abs()).mean()) if rho > 0 else 1.0 / pulses
    if model == "speckle":
        return corr
    k = float(rician_k)
    return k / (k + 1.0) + corr / (k + 1.0)


# ---------------------------------------------------------------------------- laser phase noise


def phase_grid_times(duration_s: float, grid: int) -> torch.Tensor:
    """The grid ``t_i = i*T/grid``, ``i = 0..grid`` [s] on which the phase noise is drawn."""
    return torch.arange(grid + 1, dtype=torch.float64) * (duration_s / grid)


def laser_phase_difference(trials: Iterable[int], pulses: int, grid: int, duration_s: float, delay_s,
                           pri_s: float, linewidth_hz: float, seed: int, device=None) -> torch.Tensor:
    """The IF's laser phase ``dphi_p(t_i) = phi(p*PRI + t_i - tau) - phi(p*PRI + t_i)`` [rad].

    ``phi`` is a Wiener process, ``E[(phi(t+s) - phi(t))**2] = 2*pi*linewidth*|s|``. It is
    sampled exactly (in distribution) at the union of the LO times ``p*PRI + t_i`` and the
    transmit times ``p*PRI + t_i - tau`` of every pulse of a trial (sorted; each step an
    independent normal of variance ``2*pi*linewidth*step``), so the correlation between pulses
    (``tau > PRI``) and the partial cancellation at short delays (``Var dphi = 2*pi*linewidth*tau``
    for ``tau < T``) are both exact. ``delay_s``: float or ``(trials,)``. Returns
    ``(len(trials), pulses, grid + 1)`` float64. Draws ``2*pulses*(grid + 1)`` normals per trial
    from stream :data:`STREAM_PHASE_NOISE` (:func:`laser_phase_differences` of one target).
    """
    tau = torch.as_tensor(delay_s, dtype=torch.float64).reshape(-1, 1)
    return laser_phase_differences(trials, pulses, grid, duration_s, tau, pri_s, linewidth_hz, seed, device)[:, 0]


def laser_phase_differences(trials: Iterable[int], pulses: int, grid: int, duration_s: float, delays_s,
                            pri_s: float, linewidth_hz: float, seed: int, device=None) -> torch.Tensor:
    """Every target's IF laser phase ``dphi_k,p(t_i) = phi(p*PRI + t_i - tau_k) - phi(p*PRI + t_i)`` [rad]
    for one laser: the same Wiener process ``phi`` for the LO and every target's transmit times.

    ``phi`` is drawn exactly (in distribution) at the union of the LO times ``p*PRI + t_i`` and the
    transmit times ``p*PRI + t_i - tau_k`` of every target ``k`` and pulse ``p`` (``K + 1`` sets of
    ``m = pulses*(grid + 1)`` points, sorted, one walk), so the targets' phase differences are
    correlated as they are physically: ``dphi_j - dphi_k = phi(t - tau_j) - phi(t - tau_k)`` has
    variance ``2*pi*linewidth*|tau_j - tau_k|`` (two targets at one range see the same ``dphi``).
    ``delays_s``: ``(targets,)`` or ``(trials or 1, targets)``. Returns ``(len(trials), targets,
    pulses, grid + 1)`` float64. Draws ``(targets + 1)*m`` normals per trial from stream
    :data:`STREAM_PHASE_NOISE`; for one target, the draws and the walk of :func:`laser_phase_difference`.
    """
    trials = list(trials)
    dev = device or "cpu"
    t = phase_grid_times(duration_s, grid).to(dev)
    lo_times = (torch.arange(pulses, dtype=torch.float64, device=dev) * pri_s).unsqueeze(-1) + t  # (P, G+1)
    tau = torch.as_tensor(delays_s, dtype=torch.float64, device=dev)
    tau = tau.reshape(1, -1) if tau.ndim < 2 else tau  # (rows, K)
    rows, targets = tau.shape
    tx_times = lo_times - tau.reshape(rows, targets, 1, 1)  # (rows, K, P, G+1)
    m = lo_times.numel()
    times = torch.cat([lo_times.reshape(1, m).expand(rows, m), tx_times.reshape(rows, targets * m)], -1)
    order = torch.sort(times, dim=-1)
    steps = torch.diff(order.values, dim=-1, prepend=order.values[..., :1])  # first step 0: phi(start) = 0
    draws = randn_per_trial(trials, ((targets + 1) * m,), seed, STREAM_PHASE_NOISE, torch.float64, dev)
    walk = torch.cumsum(draws * torch.sqrt(2 * math.pi * linewidth_hz * steps), dim=-1)
    phi = torch.empty_like(walk).scatter_(-1, order.indices.expand_as(walk), walk)
    dphi = phi[..., m:].reshape(len(trials), targets, m) - phi[..., :m].unsqueeze(-2)
    return dphi.reshape(len(trials), targets, pulses, grid + 1)


def interpolate_phase(phase_grid: torch.Tensor, duration_s: float, t_s: torch.Tensor) -> torch.Tensor:
    """Linear interpolation of ``(..., grid + 1)`` samples on :func:`phase_grid_times` at ``t_s``
    ``(n,)`` [s] (clamped to the pulse), float64 ``(..., n)``."""
    grid = phase_grid.shape[-1] - 1
    pos = (t_s.to(torch.float64) * (grid / duration_s)).clamp(0.0, float(grid))
    i0 = torch.floor(pos).long().clamp(max=grid - 1)
    w = (pos - i0).to(phase_grid.device)
    i0 = i0.to(phase_grid.device)
    return phase_grid[..., i0] * (1.0 - w) + phase_grid[..., i0 + 1] * w


def lorentzian_psd(f_hz, fwhm_hz: float) -> torch.Tensor:
    """Unit-area Lorentzian of full width ``fwhm`` [1/Hz]: the line of ``exp(j*dphi)`` for
    ``tau >> 1/(pi*linewidth)`` is this with ``fwhm = 2*linewidth``."""
    f = torch.as_tensor(f_hz, dtype=torch.float64)
    g = fwhm_hz / 2.0
    return (g / math.pi) / (f * f + g * g)


# ------------------------------------------------------------- the analytic signal of rfft bins


def rfft_to_analytic(bins: torch.Tensor, n: int) -> torch.Tensor:
    """The analytic signal (complex samples ``(..., n)``) of the real signal with rfft ``bins``:
    its real part is the signal, its spectrum the positive frequencies doubled."""
    full = bins.new_zeros(bins.shape[:-1] + (n,))
    half = (n + 1) // 2
    full[..., 0] = bins[..., 0]
    full[..., 1:half] = 2 * bins[..., 1:half]
    if n % 2 == 0:
        full[..., n // 2] = bins[..., n // 2]
    return torch.fft.ifft(full)


def real_part_rfft(x: torch.Tensor) -> torch.Tensor:
    """rfft bins of ``Re(x)`` for complex samples ``x`` ``(..., n)``: ``(X[k] + conj(X[-k]))/2``."""
    n = x.shape[-1]
    spec = torch.fft.fft(x)
    k = torch.arange(n // 2 + 1, device=x.device)
    return 0.5 * (spec[..., k] + spec[..., (n - k) % n].conj())


# ------------------------------------------------------------------------------- integration


def noncoherent_threshold_factor(pfa: float, pulses: int) -> float:
    """The threshold over the mean noise power for a per-cell ``Pfa`` after non-coherent
    integration of ``pulses`` pulses: the mean of N exponential powers is Gamma(N, 1/N), so
    ``Q(N, N*eta) = Pfa`` (regularised upper incomplete gamma), ``eta =
    scipy.special.gammainccinv(N, Pfa)/N``; ``-ln(Pfa)`` for N = 1."""
    if pulses == 1:
        return -math.log(pfa)
    from scipy.special import gammainccinv  # noqa: PLC0415

    return float(gammainccinv(pulses, pfa)) / pulses


def detect_noncoherent(spectrum: torch.Tensor, true_bin, pfa: float, pulses: int) -> torch.Tensor:
    """:func:`torchladar.estimation.detect` with the threshold of non-coherent integration
    (:func:`noncoherent_threshold_factor`) instead of ``-ln(Pfa)``, which is far too high there."""
    from torchladar.estimation import detected, trial_levels  # noqa: PLC0415

    return detected(trial_levels(spectrum, true_bin), true_bin, noncoherent_threshold_factor(pfa, pulses))


# --------------------------------------------------------------------------- validation helpers


def image_snr_from_powers(peak_power: torch.Tensor, noise_power: float) -> float:
    """Eq. 2-8 from per-trial peak-bin powers ``|r|**2``: ``[<|r|**2> - N]**2/var(|r|**2)``."""
    p = peak_power.to(torch.float64).reshape(-1)
    return float((p.mean() - noise_power) ** 2 / p.var(unbiased=True))


def image_snr_exact(cnr, model: str) -> torch.Tensor:
    """Eq. 2-8 for a circular complex Gaussian noise bin of SNR ``cnr``: glint ``c**2/(2c + 1)``,
    speckle ``c**2/(c + 1)**2`` (eq. 2-9 is the same to leading order in its conventions)."""
    c = torch.as_tensor(cnr, dtype=torch.float64)
    if model == "glint":
        return c * c / (2 * c + 1)
    if model == "speckle":
        return c * c / (c + 1) ** 2
    raise ValueError(f"model = {model!r}: use glint or speckle")


def pd_speckle(snr, pfa: float) -> torch.Tensor:
    """Swerling I (0-pulse-to-pulse fluctuation, Rayleigh amplitude), one cell at the known-noise
    threshold ``-ln(Pfa)``: ``Pd = exp(ln(Pfa)/(1 + SNR))``, SNR the mean."""
    snr = torch.as_tensor(snr, dtype=torch.float64)
    return torch.exp(math.log(pfa) / (1 + snr))


def pd_glint(snr, pfa: float) -> torch.Tensor:
    """Swerling 0 (non-fluctuating): Marcum's ``Q1(sqrt(2*SNR), sqrt(-2*ln Pfa))``."""
    from torchladar.detection import detection_probability_known_tone

    return detection_probability_known_tone(snr, pfa)


# ------------------------------------------------------------------------------ the run's model


@dataclass
class ImpairmentModel:
    """The run's impairments: the ``impairments`` group as configured (``config``, an
    :class:`~torchladar.config.ImpairmentConfig`; all off when the config has none) and what
    follows from it and the system: the Doppler shift, the pulse timing, the turbulence mixing
    efficiency (``scene.fried_parameter_m``), the pulse integration and the seed."""

    config: Any = field(default_factory=ImpairmentConfig)
    doppler_hz: float = 0.0
    pri_s: float = 100e-6
    pulse_length_s: float = 40e-6
    mixing_efficiency: float = 1.0
    integration: str = "coherent"
    seed: int = 0
    # several targets with their own motion or models (scene.targets[k].velocity_m_s, .model): each
    # target's Doppler f_D,k [Hz] and model; empty for one target (folded into doppler_hz and target)
    target_dopplers_hz: tuple = ()
    target_models: tuple = ()
    # one target's own model (scene.targets[0].model), in place of impairments.target
    own_model: str | None = None
    # the last trial chunk's draws over all its pulses, so that its pulse chunks slice them
    # instead of drawing them again (one entry per kind: a trial chunk at a time)
    _last: dict = field(default_factory=dict, repr=False, compare=False)

    # the configured values the levels read, under the names of the equations
    target = property(lambda self: self.own_model or self.config.target)
    rician_k = property(lambda self: float(self.config.rician_k))
    rho = property(lambda self: float(self.config.speckle_correlation))
    linewidth_hz = property(lambda self: float(self.config.laser_linewidth_hz))
    grid = property(lambda self: int(self.config.phase_noise_grid))

    @classmethod
    def from_config(cls, cfg: Any) -> "ImpairmentModel":
        s = cfg.system
        imp = getattr(cfg, "impairments", None)
        common = dict(pri_s=s.pri_s, pulse_length_s=s.pulse_length_s, mixing_efficiency=mixing_efficiency(s, cfg.scene),
                      integration=getattr(cfg.receiver, "integration", "coherent"), seed=cfg.sim.seed)
        own = target_motions(cfg.scene)
        if imp is None and not own:
            return cls(**common)
        imp = ImpairmentConfig() if imp is None else imp
        if len(own) > 1 and (imp.platform_velocity_m_s != 0 or any(m != (0.0, "none") for m in own)):
            dopplers = tuple(doppler_of(v + imp.target_velocity_m_s, imp.platform_velocity_m_s, s.wavelength_m)
                             for v, _ in own)
            return cls(config=imp, target_dopplers_hz=dopplers, target_models=tuple(m for _, m in own), **common)
        velocity, model = own[0] if len(own) == 1 else (0.0, "none")
        return cls(config=imp, doppler_hz=doppler_of(velocity + imp.target_velocity_m_s, imp.platform_velocity_m_s,
                                                     s.wavelength_m),
                   own_model=None if model == "none" else model, **common)

    @property
    def per_target(self) -> bool:
        """Several targets, each with its own Doppler and target factor (:meth:`target_factors`)."""
        return bool(self.target_models)

    @property
    def phase_noise(self) -> bool:
        return self.linewidth_hz > 0

    @property
    def random(self) -> bool:
        """Draws random numbers (trials differ even without receiver noise)."""
        return self.target != "none" or self.phase_noise or any(m != "none" for m in self.target_models)

    @property
    def noncoherent(self) -> bool:
        return self.integration == "noncoherent"

    def per_pulse(self, pulses: int) -> bool:
        """The IF term differs between the trials or pulses of a scene."""
        moving = self.doppler_hz != 0.0 or any(f != 0.0 for f in self.target_dopplers_hz)
        return self.random or (moving and pulses > 1)

    def factors(self, trials: range, pulses: int | range, device=None, total_pulses: int | None = None
                ) -> tuple[torch.Tensor | None, torch.Tensor | None]:
        """``(c, |g|**2)``: the IF term's factor ``c = g*exp(j*2*pi*f_D*p*PRI)`` ``(trials, pulses)``
        complex128 and the direct-detection term's ``|g|**2`` float64; ``None`` where all ones.
        ``pulses``: a count, or a chunk of a run's ``total_pulses`` (the speckle's AR(1) process
        is drawn over all of them and sliced, so a chunk sees the run's numbers)."""
        span, total = pulse_span(pulses, total_pulses)
        g = self._whole_trial("target", trials, total, device,
                              lambda: target_factor(self.target, trials, total, self.seed, self.rician_k, self.rho, device))
        if g is not None and len(span) != total:
            g = g[:, span.start:span.stop:span.step]
        power = None if g is None else g.abs() ** 2
        if self.doppler_hz != 0.0 and total > 1:
            d = pulse_doppler_phase(self.doppler_hz, span, self.pri_s, device)
            g = d.expand(len(trials), len(span)) if g is None else g * d
        return g, power

    def target_factors(self, trials: range, pulses: int | range, device=None, total_pulses: int | None = None
                       ) -> list[tuple[torch.Tensor | None, torch.Tensor | None]]:
        """Per target ``k`` of a scene of several (:attr:`per_target`), :meth:`factors`' pair of its own:
        ``c_k = g_k*exp(j*2*pi*f_D,k*p*PRI)`` ``(trials, pulses)`` complex128 for its IF term and
        ``|g_k|**2`` for its direct-detection term (``None`` where all ones), ``g_k`` from
        :func:`target_streams` ``(k)`` (drawn over the run's pulses and sliced, as :meth:`factors`)."""
        span, total = pulse_span(pulses, total_pulses)
        out = []
        for k, (model, f_d) in enumerate(zip(self.target_models, self.target_dopplers_hz)):
            g = self._whole_trial(("target", k), trials, total, device, lambda m=model, k=k: target_factor(
                m, trials, total, self.seed, self.rician_k, self.rho, device, target_streams(k)))
            if g is not None and len(span) != total:
                g = g[:, span.start:span.stop:span.step]
            power = None if g is None else g.abs() ** 2
            if f_d != 0.0 and total > 1:
                d = pulse_doppler_phase(f_d, span, self.pri_s, device)
                g = d.expand(len(trials), len(span)) if g is None else g * d
            out.append((g, power))
        return out

    def phase_grids(self, trials: range, pulses: int | range, ranges_m, device=None,
                    total_pulses: int | None = None) -> torch.Tensor:
        """:func:`laser_phase_differences` of every target's delay for a chunk of pulses, ``(trials,
        targets, pulses, grid + 1)`` float64 (drawn over the run's pulses and sliced). ``ranges_m``:
        the targets' absolute ranges ``(trials or 1, targets)`` (:attr:`~torchladar.scene.Scene.ranges_m`)."""
        span, total = pulse_span(pulses, total_pulses)
        tau = 2.0 * torch.as_tensor(ranges_m, dtype=torch.float64) / SPEED_OF_LIGHT_M_S
        tau = tau.reshape(1, -1) if tau.ndim < 2 else tau
        grid = self._whole_trial(("phases", tuple(tau.shape), tuple(tau.reshape(-1).tolist())), trials, total, device,
                                 lambda: laser_phase_differences(trials, total, self.grid, self.pulse_length_s, tau,
                                                                 self.pri_s, self.linewidth_hz, self.seed, device))
        return grid if len(span) == total else grid[:, :, span.start:span.stop:span.step]

    def target_phase_rotations(self, trials: range, span: range, ranges_m, t: torch.Tensor, dtype: torch.dtype,
                               total_pulses: int):
        """``exp(j*dphi_j(t))`` of the laser phase noise of each target ``j`` for each pulse of ``span``,
        one laser and every target's delay (``ranges_m``: ``(trials or 1, targets)``), one pulse at a time
        (the phase at a sampled level's rate is large): yields ``(k, rotations (trials, targets, len(t)))``
        with ``k`` the pulse's index in ``span`` (:meth:`phase_grids`)."""
        grid = self.phase_grids(trials, span, ranges_m, t.device, total_pulses)
        for k in range(len(span)):
            ph = interpolate_phase(grid[:, :, k], self.pulse_length_s, t)
            yield k, phasor(ph).to(dtype)

    def each_target_factors(self, trials: range, pulses: int | range, targets: int, device=None,
                            total_pulses: int | None = None) -> list[tuple[torch.Tensor | None, torch.Tensor | None]]:
        """:meth:`target_factors` (:attr:`per_target`), else :meth:`factors`' one pair for each of ``targets``."""
        if self.per_target:
            return self.target_factors(trials, pulses, device, total_pulses)
        return [self.factors(trials, pulses, device, total_pulses)] * targets

    def _whole_trial(self, kind, trials: range, total: int, device, draw):
        """``draw()`` (a trial chunk's draws over all ``total`` pulses), reused while the pulse
        chunks of the same trial chunk ask for it."""
        key = (trials.start, trials.stop, total, str(device))
        hit = self._last.get(kind)
        if hit is None or hit[0] != key:
            hit = self._last[kind] = (key, draw())
        return hit[1]

    def phase_bytes_per_trial(self, total_pulses: int, targets: int = 1) -> float:
        """Working set of :meth:`phase_grids` of ``targets`` per trial [bytes]: times, sort order, steps,
        draws, walk and phase of ``(targets + 1)*P*(grid + 1)`` points (float64/int64), for every chunk
        of a trial."""
        return 6 * 8 * (targets + 1) * total_pulses * (self.grid + 1) if self.phase_noise else 0.0

    def describe(self) -> str:
        parts = []
        if self.per_target:
            parts.append("per target: " + ", ".join(f"{m} at Doppler {f:+.4g} Hz" for m, f in
                                                    zip(self.target_models, self.target_dopplers_hz)))
        if self.target != "none":
            extra = {"mixture": f", K = {self.rician_k:g}"}.get(self.target, "")
            if self.target in ("speckle", "mixture"):
                extra += f", rho = {self.rho:g}"
            parts.append(f"target {self.target}{extra}")
        if self.phase_noise:
            parts.append(f"laser linewidth {self.linewidth_hz:g} Hz")
        if self.doppler_hz:
            parts.append(f"Doppler {self.doppler_hz:+.4g} Hz")
        if self.mixing_efficiency != 1.0:
            parts.append(f"turbulence mixing efficiency {self.mixing_efficiency:.4g}")
        return "; ".join(parts)  # (non-coherent integration is the plan's integration row)


def mixing_efficiency(system: Any, scene: Any) -> float:
    """The turbulence mixing efficiency of ``scene.fried_parameter_m`` (1.0 when null)."""
    r0 = getattr(scene, "fried_parameter_m", None)
    if r0 is None:
        return 1.0
    return float(turbulence_efficiency(system.aperture_diameter_m / r0))


# ------------------------------------------------------------------- a multimode (large-core) receiver

#: ``system.mode_combining``: how an M-mode receiver detects its modes (docs/physics.md, section 9)
MODE_COMBINING = ("single_lo", "incoherent")
#: the most spatial modes ``system.receiver_modes`` accepts
MAX_RECEIVER_MODES = 64
#: mode ``m`` of a run seeded ``s`` draws its random numbers with the seed ``s + m*MODE_SEED_STRIDE``:
#: mode 0 is the single-mode run's streams, and modes 1.. are independent of every run seeded below 2**64
MODE_SEED_STRIDE = 2**64


def receiver_modes(system: Any) -> int:
    """``system.receiver_modes`` (M; 1 for a config without the key)."""
    return int(getattr(system, "receiver_modes", 1))


def incoherent_modes(system: Any) -> int:
    """The modes detected each against its own LO and summed in power: M for ``incoherent``, else 1
    (``single_lo`` detects one mode; M = 1 is the single-mode receiver)."""
    m = receiver_modes(system)
    return m if m > 1 and getattr(system, "mode_combining", "single_lo") == "incoherent" else 1


def collected_modes(system: Any) -> int:
    """The modes whose power reaches the photodiode without mixing: M for ``single_lo`` (the
    photodiode sees ``M*P_in``, of which one mode mixes), else 1 (each photodiode sees its own mode)."""
    m = receiver_modes(system)
    return m if m > 1 and getattr(system, "mode_combining", "single_lo") == "single_lo" else 1


def mode_mixing_efficiency(modes: int, combining: str) -> float:
    """The heterodyne mixing efficiency of an M-mode receiver against the power it collects.

    A diffuse target that fills the M modes puts an independent speckle field of mean power ``P_r``
    in each (``P_r``: what a single-mode receiver collects, the link budget's received power), so
    ``M*P_r`` is collected. A single-mode LO overlaps one mode (the modes are orthonormal):
    ``single_lo`` mixes ``P_r`` of the ``M*P_r``, an efficiency ``1/M`` (Siegman's antenna theorem:
    a heterodyne receiver is one spatial mode, ``A*Omega = lambda**2``). ``incoherent`` detects each
    mode against its own LO mode: every mode mixes, efficiency 1 (M channels, each ``P_r``).

    >>> mode_mixing_efficiency(4, "single_lo"), mode_mixing_efficiency(4, "incoherent")
    (0.25, 1.0)
    """
    if combining not in MODE_COMBINING:
        raise ValueError(f"combining = {combining!r} is invalid: use one of {', '.join(MODE_COMBINING)}")
    return 1.0 / int(modes) if combining == "single_lo" else 1.0


def mode_targets(target: str, modes: int, rician_k: float = 1.0) -> list[tuple[str, float]]:
    """Each mode's target model and mean power (over the single-mode receiver's), modes ``0..M-1``.

    The glint (specular) part of a return is one plane wave, matched to the LO's mode (mode 0),
    so it couples into mode 0 only; the diffuse (speckle) part fills every mode with an independent
    circular Gaussian field of the same mean power. ``none`` and ``glint``: mode 0 as the
    single-mode receiver, the others nothing (noise only); ``speckle``: every mode speckle of unit
    power; ``mixture``: mode 0 the Rician mixture, the others its speckle part, ``1/(K + 1)``."""
    rest = {"none": ("none", 0.0), "glint": ("none", 0.0), "speckle": ("speckle", 1.0),
            "mixture": ("speckle", 1.0 / (float(rician_k) + 1.0))}[target]
    return [(target, 1.0)] + [rest] * (int(modes) - 1)


def mode_signal_parts(target: str, modes: int, pulses: int, rician_k: float = 1.0, rho: float = 0.0
                      ) -> tuple[float, float]:
    """``(steady, diffuse)``: after coherent integration of ``pulses`` pulses, the steady (glint)
    power of mode 0 and the speckle power of every mode (the same in each, :func:`mode_targets`),
    over a deterministic return's; their mean over the modes ``(steady + M*diffuse)/M`` is the
    combined spectrum's signal (:func:`coherent_gain` for one mode)."""
    k = float(rician_k)
    steady = {"none": 1.0, "glint": 1.0, "speckle": 0.0, "mixture": k / (k + 1.0)}[target]
    diffuse = 0.0 if target in ("none", "glint") else coherent_gain("speckle", pulses, 1.0, rho)
    return steady, diffuse / (k + 1.0) if target == "mixture" else diffuse


def pd_looks(steady_snr, diffuse_snr, pfa: float, looks: int) -> torch.Tensor:
    """Pd of the mean of ``looks`` cells' powers against the threshold of ``looks`` noise-only cells
    (:func:`noncoherent_threshold_factor`): cell 0 holds a steady tone of SNR ``steady_snr`` (over the
    noise per cell), every cell a circular Gaussian part of SNR ``diffuse_snr``. Each cell's power over
    ``v/2``, ``v = 1 + diffuse_snr``, is chi-square with 2 degrees of freedom, so the sum is
    ``v/2 * chi2'(2L, 2*steady/v)`` (non-central) and ``Pd = Q_L(sqrt(2*steady/v), sqrt(2*L*eta/v))``
    (generalised Marcum Q; ``scipy.stats.ncx2``). Speckle (``steady = 0``, Swerling II over the looks):
    ``Pd = Q(L, L*eta/(1 + SNR))``, the regularised upper incomplete gamma; L = 1: Swerling I."""
    from scipy.stats import chi2, ncx2  # noqa: PLC0415

    eta = noncoherent_threshold_factor(pfa, looks)
    a = torch.as_tensor(steady_snr, dtype=torch.float64)
    v = 1.0 + torch.as_tensor(diffuse_snr, dtype=torch.float64)
    a, v = torch.broadcast_tensors(a, v)
    x = (2 * looks * eta / v).numpy()
    nc = (2 * a / v).numpy()
    pd = ncx2.sf(x, 2 * looks, nc.clip(min=1e-300)) if float(a.max()) > 0 else chi2.sf(x, 2 * looks)
    return torch.as_tensor(pd, dtype=torch.float64).clamp(0.0, 1.0)


def mode_config(cfg: Any, mode: int, target: str) -> Any:
    """The configuration of mode ``mode`` of an M-mode receiver: the run's, with the mode's target
    model (:func:`mode_targets`) and its own random streams, seed ``sim.seed + mode*MODE_SEED_STRIDE``
    (a typed config, :func:`torchladar.config.read_once`, or a DictConfig)."""
    import dataclasses  # noqa: PLC0415

    from omegaconf import OmegaConf  # noqa: PLC0415

    seed = int(cfg.sim.seed) + int(mode) * MODE_SEED_STRIDE
    if dataclasses.is_dataclass(cfg):
        return dataclasses.replace(cfg, sim=dataclasses.replace(cfg.sim, seed=seed),
                                   impairments=dataclasses.replace(cfg.impairments, target=target))
    out = OmegaConf.create(OmegaConf.to_container(cfg, resolve=True))
    out.sim.seed, out.impairments.target = seed, target
    return out
