"""The statistics of the envelope ``|s + n|``: its mean and its covariance, with and without a signal.

The envelope detector's input is ``x(t) = s(t) + n(t)``: ``s`` the deterministic complex envelope,
``n`` circular complex Gaussian with ``E[n(t1)*conj(n(t2))] = sigma**2 * rho(t1 - t2)``.

**Mean** (:func:`rician_mean`): ``G(s) = E|s + n| = c * 1F1(-1/2; 1; -|s|**2/sigma**2)``,
``c = sigma*sqrt(pi)/2``, the Rician mean (Rice 1944), by :func:`laguerre_half`.

**Covariance.** The covariance of ``|x|`` at two times is the complex Mehler (Hermite) expansion,
Price's theorem term by term (the Wiener-Ito chaos of a complex Gaussian, Wick's theorem)::

    Cov(|x1|, |x2|) = sum_{(p, q) != (0, 0)} (sigma**2 rho)**p (sigma**2 conj(rho))**q / (p! q!)
                      * b_pq(s1) * conj(b_pq(s2)),        b_pq(s) = d^p/ds^p d^q/dconj(s)^q G(s).

``G`` depends on ``s`` through ``v = |s|**2`` only, so with ``x = v/sigma**2``, ``u = s/sigma`` and
``phi_m`` the m-th derivative of ``1F1(-1/2; 1; -x)``, ``(-1)**m (-1/2)_m/m! 1F1(m - 1/2; m + 1; -x)``::

    b_pq = c * sigma**-(p + q) * beta_pq,
    beta_pq = conj(u)**(p - q) * sum_{j=0..q} C(p, j) q!/(q - j)! x**(q - j) phi_(p + q - j)(x)   (p >= q),
    beta_qp = conj(beta_pq).

Without a signal only ``p = q = k`` survive, ``beta_kk = (-1)**k (-1/2)_k``, and the series sums to
the noise-only closed form ``(pi/4) sigma**2 [2F1(-1/2, -1/2; 1; |rho|**2) - 1]``
(:func:`rayleigh_correlation`; Middleton; Davenport & Root, ch. 9).

**The dechirped noise's profile** (:func:`signal_excess`). Each term is a modulated stationary
process ``b_pq(t) Z_pq(t)``, the ``Z_pq`` mutually uncorrelated, ``Z_pq`` of correlation
``r_pq = rho**p conj(rho)**q/(p! q!)``. Its local spectrum around ``t`` is
``S(t, f) = sum_tau a_pq(t, tau) r_pq(tau) exp(-2j*pi*f*tau)``, ``a_pq`` the autocorrelation of
``b_pq`` under a Hann window of :data:`WINDOW_S` around ``t`` (``b_pq`` carries the chirp's harmonics,
so the signal x noise products fold noise from other frequencies onto the reference's). The
receiver's dechirp (a real reference at the instantaneous frequency ``f_i(t)``) and LPF2 keep the
local spectrum at ``+-f_i(t)``, and the per-sample variance at the beat rate is, as for noise alone,
``q(t) = (1/4) [S(t, f_i) + S(t, -f_i)] |H_LPF1(f_i)|**2 * n_beat/n / pi**2`` (the detector is ``|x|/pi``).

Orders ``p + q <= ORDER`` are summed; the rest, the tail, by a sum rule: at ``tau = 0`` all the
terms together are ``Var|x| = |s|**2 + sigma**2 - G**2``, so the tail's variance is known at every
sample, and its correlation is taken as the noise-only tail's (exact without a signal, where it is
the part of the closed form beyond order ``ORDER``) times the ratio of the two tails' variances.
The profile is the noise-only closed form plus the difference the signal makes, computed on
:data:`COARSE_TIMES` times over the pulse and interpolated (its filter factor ``|H_LPF1|**2`` at
every beat-rate sample).

Against long pilots of the exact baseband chain (``python -m benchmarks.rician``, "The closed form
with the signal x noise products", ``docs/rician.md``) the mean level is within 0.5 % from
photodiode CNR -20 to +19 dB for the 40 us chirp, and up to 0.8 % high for 10 and 4 us chirps
(0.035 dB). What it assumes: a
local spectrum (``b_pq`` and ``f_i`` change little over the window, the ``S_pq`` little over its
resolution), the tail's correlation shaped as the noise-only tail's, and, as the pilot did, noise
drawn white at the beat rate with this variance profile.
"""

from __future__ import annotations

import math

import numpy as np
import torch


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


#: the orders ``p + q`` summed term by term (even: the noise-only terms ``k <= ORDER/2`` pair with them);
#: 4 and 6 agree within 0.1 % from photodiode CNR -20 to +19 dB (the tail's sum rule holds the rest)
ORDER = 4
#: the short-time autocorrelation's Hann window [s]: a power of two of samples near this at the
#: baseband rate (100 and 400 ns give the same profile within 0.2 %) ...
WINDOW_S = 200e-9
#: ... or near this fraction of a shorter pulse (4 us: 100 ns, the same profile within 0.1 % as 200 ns)
WINDOWS_PER_PULSE = 40
#: times over the pulse at which the signal's share of the profile is computed (it is interpolated
#: between), at most one per window length (:func:`window_samples`)
COARSE_TIMES = 64
#: the short-time autocorrelations' precision (and their sum over the terms): their FFTs are most of the
#: work, complex64 runs them 3x faster, and its 1e-7 relative error is far below the local-spectrum
#: model's own (1e-3)
AUTOCORRELATION_DTYPE = torch.complex64
#: nodes of the table of ``phi_m`` (uniform in ``log1p(x)``, linear interpolation between them)
TABLE_NODES = 1024


def phi_table(x_max: float, orders: int) -> tuple[float, torch.Tensor]:
    """``phi_m(x)`` for ``m = 0..orders`` on :data:`TABLE_NODES` nodes uniform in ``w = log1p(x)``
    over ``[0, log1p(x_max)]``: ``(step in w, (orders + 1, nodes) float64)`` (scipy's ``hyp1f1``)."""
    from scipy.special import hyp1f1, poch

    w_max = math.log1p(max(x_max, 1e-12)) * (1 + 1e-9)
    w = np.linspace(0.0, w_max, TABLE_NODES)
    x = np.expm1(w)
    rows = [(-1) ** m * poch(-0.5, m) / math.factorial(m) * hyp1f1(m - 0.5, m + 1, -x) for m in range(orders + 1)]
    return w_max / (TABLE_NODES - 1), torch.from_numpy(np.stack(rows))


def phi_at(x: torch.Tensor, step: float, table: torch.Tensor) -> torch.Tensor:
    """The table of :func:`phi_table` at ``x``: ``(orders + 1,) + x.shape``, linear in ``log1p(x)``."""
    pos = torch.log1p(x) / step
    lo = pos.floor().long().clamp(0, table.shape[1] - 2)
    frac = pos - lo
    return table[:, lo] * (1 - frac) + table[:, lo + 1] * frac


def beta_terms(u: torch.Tensor, x: torch.Tensor, phi: torch.Tensor) -> dict[tuple[int, int], torch.Tensor]:
    """``beta_pq`` for ``p >= q``, ``1 <= p + q <=`` :data:`ORDER` at samples ``u = s/sigma``
    (``x = |u|**2``, ``phi`` from :func:`phi_at`); ``beta_qp = conj(beta_pq)``."""
    conj_u = [torch.ones_like(u)]
    x_pow = [torch.ones_like(x)]
    for _ in range(ORDER):
        conj_u.append(conj_u[-1] * u.conj())
        x_pow.append(x_pow[-1] * x)
    out = {}
    for order in range(1, ORDER + 1):
        for q in range(order // 2 + 1):
            p = order - q
            total = sum(math.comb(p, j) * math.factorial(q) / math.factorial(q - j) * x_pow[q - j] * phi[p + q - j]
                        for j in range(q + 1))
            out[p, q] = conj_u[p - q] * total
    return out


def lag_products(rho: torch.Tensor, terms: list[tuple[int, int]], lags: torch.Tensor) -> torch.Tensor:
    """``rho**p conj(rho)**q/(p! q!)`` at the ``lags`` (samples, any sign), ``(terms, lags)`` complex128."""
    r = rho[lags % rho.shape[-1]]
    powers = [torch.ones_like(r)]
    for _ in range(ORDER):
        powers.append(powers[-1] * r)
    return torch.stack([powers[p] * powers[q].conj() / (math.factorial(p) * math.factorial(q)) for p, q in terms])


def window_samples(rate_hz: float, n: int) -> int:
    """The short-time window's samples for a pulse of ``n`` samples at ``rate``: a power of two near
    :data:`WINDOW_S`, or near 1/:data:`WINDOWS_PER_PULSE` of a short pulse, at least 8."""
    seconds = min(WINDOW_S, n / rate_hz / WINDOWS_PER_PULSE)
    return 2 ** max(3, round(math.log2(seconds * rate_hz)))


def autocorrelations(y: torch.Tensor) -> torch.Tensor:
    """``sum_t y(t + tau) conj(y(t))`` of each row ``(..., W)`` at lags ``tau = -W..W-1``, lag tau
    at index ``tau mod 2W`` (``(..., 2W)``), in :data:`AUTOCORRELATION_DTYPE`."""
    spectrum = torch.fft.fft(y.to(AUTOCORRELATION_DTYPE), n=2 * y.shape[-1])
    return torch.fft.ifft(spectrum.real.square() + spectrum.imag.square())


def tail_ratio(x: torch.Tensor, held: torch.Tensor, noise_only_tail: float) -> torch.Tensor:
    """The tail's variance (orders above :data:`ORDER`) over the noise-only tail's, at samples of
    ``x = |s|**2/sigma**2``: ``Var|x|`` in units of ``c**2`` (the sum rule) minus ``held``, what the
    orders taken hold at ``tau = 0``. It is 1 without a signal and falls to 0 far above threshold
    (0.003 at x = 10), where the cancellation leaves it a few 1e-4 of table error, clamped at 0."""
    mean = math.sqrt(math.pi) / 2 * laguerre_half(x)  # G/sigma
    total = (x + 1 - mean.square()) / (math.pi / 4)
    return (total - held).clamp_min(0.0) / noise_only_tail


def signal_excess(s: torch.Tensor, sigma2: float, rho: torch.Tensor, rate_hz: float, t_s: torch.Tensor,
                  f_i_hz: torch.Tensor) -> torch.Tensor:
    """What the signal adds to the dechirped rectifier noise's local spectrum
    ``(1/4) [S(t, f_i) + S(t, -f_i)]`` at times ``t`` (instantaneous frequencies ``f_i``), per
    sample at the baseband rate, in units of ``c**2`` (``c = sigma*sqrt(pi)/2``): the module's
    docstring. ``s``: the complex envelope ``(n,)`` complex128 at ``rate``; ``rho`` ``(n,)`` its
    noise's correlation coefficient (lag ``m`` at index ``m mod n``). A term's local spectrum at
    ``+-f_i`` is ``sum_tau a(t, tau) r(tau) 2 cos(2 pi f_i tau)`` (``a`` and ``r`` Hermitian in tau);
    its mirror ``(q, p)`` is its conjugate, the same real part."""
    n = s.shape[-1]
    width = window_samples(rate_hz, n)
    g = torch.hann_window(width, periodic=True, dtype=torch.float64)
    g = g / g.square().sum().sqrt()
    centre = torch.round(t_s * rate_hz).long()
    u = s[(centre[:, None] + torch.arange(width)[None, :] - width // 2) % n] / math.sqrt(sigma2)  # (times, width)
    x = u.real.square() + u.imag.square()
    betas = beta_terms(u, x, phi_at(x, *phi_table(float(x.max()), ORDER)))
    terms = list(betas)  # (p, q), p >= q
    b = torch.stack([betas[k] for k in terms])
    lags = torch.fft.fftfreq(2 * width, 1.0 / (2 * width), dtype=torch.float64).long()  # 0..W-1, -W..-1
    pairs = torch.tensor([1.0 if p == q else 2.0 for p, q in terms], dtype=torch.float64)  # (p, q) and its mirror
    products = lag_products(rho, terms, lags) * pairs[:, None]  # (terms, lags)
    covariance = torch.einsum("rtl,rl->tl", autocorrelations(b * g), products.to(AUTOCORRELATION_DTYPE)).real.double()
    # the noise-only terms of the orders taken, and the noise-only tail beyond them, under the window alone
    diagonal = [k for k, (p, q) in enumerate(terms) if p == q]
    b0 = torch.tensor([math.prod(j - 0.5 for j in range(terms[k][0])) ** 2 for k in diagonal],
                      dtype=torch.float64)  # |beta_kk(0)|**2 = ((-1/2)_k)**2
    removed = (b0[:, None] * products[diagonal].real).sum(0)
    tail = rayleigh_correlation(rho[lags % n].abs().square()) - 1 - removed
    fact = torch.tensor([math.factorial(p) * math.factorial(q) for p, q in terms], dtype=torch.float64)
    held = ((b.real.square() + b.imag.square()) * (pairs / fact)[:, None, None]).sum(0)
    ratio = (tail_ratio(x, held, float(tail[0])) * g.square()).sum(-1)  # over the window, as the autocorrelations
    window = autocorrelations(g).real.double()
    covariance = covariance - window * removed + (ratio - 1)[:, None] * window * tail
    phase = 2 * math.pi * f_i_hz[:, None] * lags[None, :].double() / rate_hz
    return 0.5 * (covariance * torch.cos(phase)).sum(-1)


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
