"""Range read-out and figures of merit from the integrated range spectrum.

``Y``: ``(trials, K)`` complex, the bins ``k = 1..K`` of the range window at ``k/T`` Hz.

* Peak search with sub-bin interpolation (``receiver.estimator``):

  - ``parabolic``: a parabola through the magnitudes of the peak and its neighbours;
  - ``candan``: Candan (2011), the bias-corrected form of Jacobsen's complex estimator,
    ``delta = tan(pi/N)/(pi/N) * Re[(Y[k-1] - Y[k+1]) / (2*Y[k] - Y[k-1] - Y[k+1])]``; with a
    range window (``receiver.window``) Jacobsen's ratio is inverted for that window instead, from
    a table of the noise-free windowed tone's ratio against its offset (:func:`window_jacobsen_table`);
  - ``quinn``: Quinn's second estimator (Quinn 1997), from ``Re(Y[k -/+ 1]/Y[k])`` (the
    rectangular window only: refused with another);
  - ``zoom``: Candan's estimate refined on the periodogram itself: the range window holds every
    non-zero DFT bin of the LPF2 output, so its DTFT at any frequency is exact by Dirichlet-kernel
    interpolation; |Y(nu)|^2 is evaluated on a fine grid around the peak and a parabola through
    the best three points gives the maximiser (the single-tone maximum-likelihood estimate).

  Range from eq. 3-22, ``R = R_gate + c*f_b/(2*k)``.
* Bounds: the Cramer-Rao bound of a tone's frequency (Rife & Boorstyn 1974),
  ``var(f) >= 6*fs**2/((2*pi)**2 * SNR_s * N*(N**2 - 1))``, with the per-sample SNR
  ``SNR_s = SNR_out/N`` in the output SNR of ``docs/conventions.md``, is ``sigma_f = sqrt(6)/(2*pi*T*sqrt(SNR_out))``
  for large N: in range ``sigma_R = Delta_R*sqrt(6)/(2*pi*sqrt(SNR_out))`` (:func:`crlb_range_m`).
  The thesis's eq. 3-1 (:func:`torchladar.budget.range_accuracy_m`) is ``Delta_R/sqrt(2*SNR)``,
  1.81x (5.2 dB) above it.
* Output SNR as ``docs/conventions.md`` defines it: ``S = mean_trials |Y[k_t]|**2`` at the bin nearest the
  true beat, ``N = mean`` over trials and window bins more than 8 bins from ``k_t``,
  ``SNR = (S - N)/N``, with a 95 % interval from the spread of ``|Y_i[k_t]|**2`` over trials.
* Detection at a simple threshold: a trial detects the target when its strongest bin lies
  within one bin of ``k_t`` and exceeds ``-ln(Pfa)`` times that trial's noise level (the mean
  of its bins more than 8 bins from the peak); ``-ln(Pfa)`` is the threshold of an
  exponentially distributed noise power for a per-cell false-alarm probability ``Pfa``.
"""

from __future__ import annotations

import functools
import math
from typing import Any, Callable

import torch

from torchladar.budget import range_from_beat_m
from torchladar.moments import RunningMoments
from torchladar.units import finite_db

GUARD_BINS = 8


def _quinn_tau(x: torch.Tensor) -> torch.Tensor:
    r = math.sqrt(2.0 / 3.0)
    return 0.25 * torch.log(3 * x**2 + 6 * x + 1) - math.sqrt(6) / 24 * torch.log((x + 1 - r) / (x + 1 + r))


def dtft_from_bins(spectrum: torch.Tensor, nu: torch.Tensor, dft_length: int) -> torch.Tensor:
    """The DTFT at fractional window indices ``nu`` (..., M) of a signal whose only non-zero
    DFT bins (normalised by N) are ``spectrum`` (..., K) at window indices 0..K-1.

    ``Y(nu) = sum_k Y_k * D(nu - k)``, ``D(x) = exp(j*pi*x*(N-1)/N)*sin(pi*x)/(N*sin(pi*x/N))``.
    """
    K = spectrum.shape[-1]
    x = nu.unsqueeze(-1) - torch.arange(K, dtype=nu.dtype, device=nu.device)  # (..., M, K)
    return (dirichlet_kernel(x, dft_length).to(spectrum.dtype) * spectrum.unsqueeze(-2)).sum(-1)


def dirichlet_kernel(x: torch.Tensor, dft_length: int) -> torch.Tensor:
    """``D(x) = exp(j*pi*x*(N-1)/N)*sin(pi*x)/(N*sin(pi*x/N))`` (complex128): a DFT bin's
    contribution to the DTFT ``x`` bins away (:func:`dtft_from_bins`)."""
    n = dft_length
    small = x.abs() < 1e-12
    den = torch.where(small, torch.ones_like(x), n * torch.sin(math.pi * x / n))
    d = torch.where(small, torch.ones_like(x), torch.sin(math.pi * x) / den)
    return torch.polar(d.abs(), math.pi * x * (n - 1) / n + torch.where(d < 0, math.pi, 0.0))


def oversampled_spectrum(spectrum: torch.Tensor, oversample: int, dft_length: int) -> torch.Tensor:
    """The DTFT of the window's bins (:func:`dtft_from_bins`) on a grid ``oversample`` times finer,
    at window indices ``0, 1/oversample, ..., K - 1``: ``(..., (K - 1)*oversample + 1)`` complex128
    (zero padding, as one matrix product). Each interpolated cell of white noise keeps the bins'
    variance (``sum_k |D(nu - k)|**2 = 1`` over all the DFT's bins; the window's are all but the
    far tails of the sum)."""
    K = spectrum.shape[-1]
    nu = torch.arange((K - 1) * oversample + 1, dtype=torch.float64, device=spectrum.device) / oversample
    kernel = dirichlet_kernel(nu.unsqueeze(-1) - torch.arange(K, dtype=torch.float64, device=nu.device), dft_length)
    return spectrum.to(torch.complex128) @ kernel.transpose(0, 1)


def zoom_refine(spectrum: torch.Tensor, k: torch.Tensor, delta: torch.Tensor, n: int, points: int = 33) -> torch.Tensor:
    """Refine the offset ``delta`` of a peak at ``k + delta`` to the maximiser of ``|Y(nu)|**2`` (the
    bins' Dirichlet interpolation, :func:`dtft_from_bins`, for an ``n``-point DFT) on ``points`` steps
    within +/- 0.25 bin, then a parabola through the best three; returns the refined offset."""
    dt = torch.float64
    grid = torch.linspace(-0.25, 0.25, points, dtype=dt, device=spectrum.device)
    centre = k.to(dt) + delta.to(dt)
    nu = centre.unsqueeze(-1) + grid
    p = dtft_from_bins(spectrum.to(torch.complex128), nu, n).abs() ** 2
    i = p.argmax(-1).clamp(1, points - 2)
    take = lambda j: p.gather(-1, j.unsqueeze(-1)).squeeze(-1)  # noqa: E731
    pm, p0, pp = take(i - 1), take(i), take(i + 1)
    den = pm - 2 * p0 + pp
    step = grid[1] - grid[0]
    frac = torch.where(den != 0, 0.5 * (pm - pp) / torch.where(den != 0, den, torch.ones_like(den)), torch.zeros_like(den))
    return (grid[i] + frac * step + delta.to(dt)).to(delta.dtype)


def crlb_range_m(output_snr, range_resolution_m: float):
    """Cramer-Rao bound on the range RMS error [m] for an output SNR (ratio): Rife & Boorstyn."""
    snr = torch.as_tensor(output_snr, dtype=torch.float64)
    return range_resolution_m * math.sqrt(6.0) / (2 * math.pi * torch.sqrt(snr))


def _neighbours(spectrum: torch.Tensor):
    """The peak of ``|Y|`` (that of ``|Y|**2``) and the complex bins at and beside it."""
    k = spectrum.abs().argmax(dim=-1)
    K = spectrum.shape[-1]
    km, kp = (k - 1).clamp(0, K - 1), (k + 1).clamp(0, K - 1)
    take = lambda idx: spectrum.gather(-1, idx.unsqueeze(-1)).squeeze(-1)  # noqa: E731
    return k, take(k), take(km), take(kp)


def _parabolic(spectrum: torch.Tensor, dft_length: int | None, window=None) -> tuple[torch.Tensor, torch.Tensor]:
    """A parabola through the magnitudes of the peak and its neighbours (biased; any window)."""
    k, y0, ym, yp = _neighbours(spectrum)
    a0, am, ap = y0.abs(), ym.abs(), yp.abs()
    den = am - 2 * a0 + ap
    return k, torch.where(den != 0, 0.5 * (am - ap) / den, torch.zeros_like(den))


def _candan_delta(spectrum: torch.Tensor, dft_length: int | None, k, y0, ym, yp) -> torch.Tensor:
    den = 2 * y0 - ym - yp
    ratio = torch.where(den != 0, (ym - yp) / torch.where(den != 0, den, torch.ones_like(den)), torch.zeros_like(den))
    n = dft_length or spectrum.shape[-1]
    return math.tan(math.pi / n) / (math.pi / n) * ratio.real


def _jacobsen_ratio(ym, y0, yp) -> torch.Tensor:
    """Jacobsen's ratio ``Re[(Y[k-1] - Y[k+1]) / (2*Y[k] - Y[k-1] - Y[k+1])]`` (0 where it is undefined)."""
    den = 2 * y0 - ym - yp
    return torch.where(den != 0, (ym - yp) / torch.where(den != 0, den, torch.ones_like(den)), torch.zeros_like(den)).real


@functools.lru_cache(maxsize=32)
def window_jacobsen_table(kernel: tuple[float, ...], n: int, points: int = 4097) -> tuple[torch.Tensor, torch.Tensor]:
    """Jacobsen's ratio of a windowed tone against its offset: ``(ratio, delta)`` float64 on
    ``delta`` in [-1/2, 1/2] (``ratio`` increasing). A tone at ``k + delta`` has the DFT bins
    ``Y[k + i] = D(delta - i)`` (the Dirichlet kernel of :func:`dtft_from_bins`, exact for the DFT
    length ``n``), and the window's taps ``c_m`` (:attr:`RangeWindow.kernel`) make them
    ``Y_w[k + j] = sum_m c_m*D(delta - j + m)``: the noise-free ratio is exact, without a
    large-N approximation."""
    delta = torch.linspace(-0.5, 0.5, points, dtype=torch.float64)
    M = (len(kernel) - 1) // 2
    c = torch.tensor(kernel, dtype=torch.complex128)
    m = torch.arange(-M, M + 1, dtype=torch.float64)

    def bin_at(j: int) -> torch.Tensor:
        x = delta.unsqueeze(-1) - j + m  # (points, 2M + 1)
        return (dtft_from_bins(torch.ones(1, dtype=torch.complex128), x.reshape(-1), n)
                .reshape(x.shape) * c).sum(-1)

    ratio = _jacobsen_ratio(bin_at(-1), bin_at(0), bin_at(1)).contiguous()
    if not bool((ratio.diff() > 0).all()):
        raise ValueError(f"Jacobsen's ratio is not monotonic in the offset for the window taps {kernel}")
    return ratio, delta


def _window_delta(ratio: torch.Tensor, window, n: int) -> torch.Tensor:
    """The offset whose noise-free Jacobsen ratio is ``ratio`` (:func:`window_jacobsen_table`,
    linear interpolation, clamped to the table's ends; differentiable in ``ratio``)."""
    table, delta = (t.to(ratio.device) for t in window_jacobsen_table(window.kernel, n))
    r = ratio.to(torch.float64)
    i = (torch.searchsorted(table, r.detach().contiguous()) - 1).clamp(0, len(table) - 2)
    lo, hi = table[i], table[i + 1]
    frac = ((r - lo) / (hi - lo)).clamp(0.0, 1.0)
    return (delta[i] + frac * (delta[i + 1] - delta[i])).to(ratio.dtype)


def _candan(spectrum: torch.Tensor, dft_length: int | None, window=None) -> tuple[torch.Tensor, torch.Tensor]:
    """Candan (2011): Jacobsen's complex estimator with its bias correction; with a range window,
    Jacobsen's ratio inverted for that window (:func:`window_jacobsen_table`)."""
    k, y0, ym, yp = _neighbours(spectrum)
    if window is not None:
        return k, _window_delta(_jacobsen_ratio(ym, y0, yp), window, dft_length or spectrum.shape[-1])
    return k, _candan_delta(spectrum, dft_length, k, y0, ym, yp)


def _zoom_peak(spectrum: torch.Tensor, dft_length: int | None, window=None) -> tuple[torch.Tensor, torch.Tensor]:
    """Candan's estimate (for the window, :func:`_candan`) refined on the periodogram (:func:`zoom_refine`):
    the Dirichlet interpolation of the windowed bins is the DTFT of the windowed pulse, whose peak
    is the tone's (the bins the window spreads beyond the range window are left out: their
    tails at the peak are ~1/(pi*distance)**2 of it)."""
    k, delta = _candan(spectrum, dft_length, window)
    return k, zoom_refine(spectrum, k, delta.clamp(-0.5, 0.5), dft_length or spectrum.shape[-1])


def _quinn(spectrum: torch.Tensor, dft_length: int | None, window=None) -> tuple[torch.Tensor, torch.Tensor]:
    """Quinn's second estimator (Quinn 1997), from ``Re(Y[k -/+ 1]/Y[k])``; the rectangular window's only."""
    if window is not None:
        raise ValueError(f"estimator 'quinn' assumes the rectangular window (got the {window.name} window): "
                         "use candan, parabolic or zoom")
    k, y0, ym, yp = _neighbours(spectrum)
    safe = torch.where(y0 != 0, y0, torch.ones_like(y0))
    a1, a2 = (ym / safe).real, (yp / safe).real
    d1, d2 = a1 / (1 - a1), -a2 / (1 - a2)
    return k, (d1 + d2) / 2 + _quinn_tau(d2**2) - _quinn_tau(d1**2)  # d2 from Y[k+1] (Quinn 1997)


#: The range estimators by name (``receiver.estimator``): each maps the range-window spectrum
#: ``(..., K)`` and the DFT length N to the peak bin ``k`` and its sub-bin offset ``delta``. A
#: user's own estimator has the same signature (``receiver.estimator={_target_: ...}``).
ESTIMATORS: dict[str, Callable[[torch.Tensor, int | None], tuple[torch.Tensor, torch.Tensor]]] = {
    "candan": _candan, "parabolic": _parabolic, "quinn": _quinn, "zoom": _zoom_peak,
}


def resolve_estimator(method: Any) -> Callable[[torch.Tensor, int | None], tuple[torch.Tensor, torch.Tensor]]:
    """``receiver.estimator`` as a callable: a name of :data:`ESTIMATORS`, a ``{_target_: ...}``
    config node (instantiated by Hydra: an object called as ``estimator(spectrum, dft_length)``),
    or a callable."""
    if isinstance(method, str):
        if method not in ESTIMATORS:
            raise ValueError(f"method = {method!r} is invalid: use one of {', '.join(ESTIMATORS)}")
        return ESTIMATORS[method]
    if callable(method):
        return method
    from hydra.utils import instantiate

    return instantiate(method)


def interpolate_peak(spectrum: torch.Tensor, method: Any = "candan", dft_length: int | None = None,
                     window=None) -> tuple[torch.Tensor, torch.Tensor]:
    """Peak index (within the given bins) and sub-bin offset ``delta`` in [-0.5, 0.5].

    ``spectrum``: ``(..., K)`` complex; ``method``: see :func:`resolve_estimator`; ``window``: the
    range window the bins were taken with (:class:`~torchladar.windows.RangeWindow`; None: rect),
    given to the built-in estimators (a user's own gets the windowed bins alone). Returns
    ``(k, delta)``; the peak is at ``k + delta`` (0 at the window's edge bins).
    """
    estimator = resolve_estimator(method)
    if window is not None and isinstance(method, str):
        k, delta = estimator(spectrum, dft_length, window=window)
    else:
        k, delta = estimator(spectrum, dft_length)
    K = spectrum.shape[-1]
    edge = (k == 0) | (k == K - 1)
    delta = torch.where(edge, torch.zeros_like(delta), delta.clamp(-0.5, 0.5))
    return k, delta


def estimate_range_m(spectrum: torch.Tensor, first_bin: int, bin_hz: float, chirp_rate_hz_s: float,
                     gate_m: float, method: Any = "candan", dft_length: int | None = None, window=None
                     ) -> torch.Tensor:
    """Range estimate per trial [m] (float64) from the range-window spectrum (taken with ``window``,
    :func:`interpolate_peak`)."""
    k, delta = interpolate_peak(spectrum, method, dft_length, window)
    beat_hz = (k.to(torch.float64) + first_bin + delta.to(torch.float64)) * bin_hz
    return range_from_beat_m(beat_hz, chirp_rate_hz_s, gate_m)


def power_spectrum(spectrum: torch.Tensor) -> torch.Tensor:
    """``|Y|**2`` in float64 (``re**2 + im**2``: no square root)."""
    if spectrum.is_complex():
        y = spectrum.to(torch.complex128)
        return y.real.square() + y.imag.square()
    return spectrum.to(torch.float64).square()


def trial_levels(spectrum: torch.Tensor | None, true_bin: torch.Tensor | int, power: torch.Tensor | None = None,
                 other_bins: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
    """What the read-out takes from each trial's spectrum ``(trials, K)`` (float64, per trial):

    * ``signal_power``: ``|Y[k_t]|**2`` at window index ``true_bin`` ``k_t``;
    * ``far_sum``, ``far_bins``: the sum and count of the powers more than :data:`GUARD_BINS` bins
      from ``k_t`` (the output SNR's noise level);
    * ``peak``, ``peak_power``: the strongest bin and its power;
    * ``noise_floor``: the mean power more than :data:`GUARD_BINS` bins from the peak (the
      detector's noise level: it does not know ``k_t``).

    Each row depends on its own trial only, so a run can be read out chunk by chunk.
    ``spectrum`` may be given as its powers (``power``, float64 ``(trials, K)``) instead.
    ``other_bins`` ``(trials or 1, others)``: the window indices of a scene's other targets, whose
    bins (within :data:`GUARD_BINS`) are left out of the far bins too.
    """
    power = power_spectrum(spectrum) if power is None else power
    trials, K = power.shape
    kt = torch.as_tensor(true_bin, device=power.device).reshape(-1).expand(trials)
    idx = torch.arange(K, device=power.device).unsqueeze(0)
    far = far_from(idx, kt)
    if other_bins is not None:
        far = far & ((idx.unsqueeze(-1) - other_bins.unsqueeze(1)).abs() > GUARD_BINS).all(-1)
    peak_power, peak = power.max(dim=-1)
    far_peak = far_from(idx, peak)
    return {"signal_power": power.gather(-1, kt.unsqueeze(-1)).squeeze(-1),
            "far_sum": torch.where(far, power, 0.0).sum(-1), "far_bins": far.sum(-1).double(),
            "peak": peak, "peak_power": peak_power,
            "noise_floor": torch.where(far_peak, power, 0.0).sum(-1) / far_peak.sum(-1)}


def far_from(idx: torch.Tensor, k: torch.Tensor) -> torch.Tensor:
    """The bins ``idx`` ``(1, K)`` more than :data:`GUARD_BINS` from each row's bin ``k`` ``(rows,)``,
    ``(rows, K)`` bool (two comparisons: no ``(rows, K)`` integer differences)."""
    k = k.unsqueeze(-1)
    return (idx < k - GUARD_BINS) | (idx > k + GUARD_BINS)


def snr_figures(s: float, se: float, n: float) -> dict[str, float | None]:
    """The output SNR (``docs/conventions.md``) from the mean signal-bin power ``s``, its standard
    error ``se`` (NaN: unknown) and the noise level ``n``: the levels, the linear SNR, its dB value
    (``None`` when S <= N: no measurable signal) and a 95 % interval in dB (``None`` ends where the
    bound is <= 0). No power in the far bins (``n = 0``: an ADC whose step exceeds every sample, which
    then all read zero) leaves nothing to measure against: every SNR figure is ``None``."""
    if n <= 0:
        return {"signal_power": s, "noise_power": n, "output_snr": None, "output_snr_db": None,
                "output_snr_db_ci95": [None, None]}
    snr = (s - n) / n
    lo, hi = (s - 1.96 * se - n) / n, (s + 1.96 * se - n) / n
    return {"signal_power": s, "noise_power": n, "output_snr": snr, "output_snr_db": finite_db(snr),
            "output_snr_db_ci95": [finite_db(lo), finite_db(hi)] if math.isfinite(se) else [None, None]}


def snr_of_moments(signal: RunningMoments, far_sum: float, far_bins: float) -> dict[str, float | None]:
    """:func:`snr_figures` from the running moments of the signal-bin powers and the far bins'
    total power and count (a run read out chunk by chunk, or one spectrum at once)."""
    se = signal.std() / math.sqrt(signal.count) if signal.count > 1 else float("nan")
    return snr_figures(signal.mean, se, far_sum / far_bins)


def output_snr(spectrum: torch.Tensor, true_bin: torch.Tensor | int) -> dict[str, float | None]:
    """The output SNR (``docs/conventions.md``) of ``spectrum`` ``(trials, K)`` at window index
    ``true_bin`` (:func:`snr_of_moments`, as a run's read-out computes it)."""
    levels = trial_levels(spectrum, true_bin)
    signal = RunningMoments()
    signal.add(levels["signal_power"])
    return snr_of_moments(signal, float(levels["far_sum"].sum()), float(levels["far_bins"].sum()))


def detected(levels: dict[str, torch.Tensor], true_bin: torch.Tensor | int, threshold: float) -> torch.Tensor:
    """Per-trial detection (bool) from :func:`trial_levels`: the strongest bin lies within one bin
    of ``true_bin`` and exceeds ``threshold`` times the trial's noise floor."""
    kt = torch.as_tensor(true_bin, device=levels["peak"].device).reshape(-1)
    return (levels["peak_power"] > threshold * levels["noise_floor"]) & ((levels["peak"] - kt).abs() <= 1)


def detect(spectrum: torch.Tensor, true_bin: torch.Tensor | int, pfa: float) -> torch.Tensor:
    """Per-trial detection (bool) at the threshold ``-ln(pfa)`` times the trial's noise level."""
    return detected(trial_levels(spectrum, true_bin), true_bin, -math.log(pfa))
