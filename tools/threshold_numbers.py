"""The numbers of docs/conventions.md on the simple threshold's false-alarm rate (section
"Detection"), in closed form: ``python -m tools.threshold_numbers`` (seconds).

The detector tests a trial's peak against ``eta = -ln(Pfa)`` times the mean of its ``M = K - 17``
far bins (K the range window's bins of the default scene: the thesis's 40 us pulse). For exponential
noise powers a noise cell then exceeds it with probability ``(1 + eta/M)**-M`` (cell averaging's
formula); ``M*(Pfa**(-1/M) - 1)`` is the factor that would give ``Pfa``. The budget level applies
``eta`` to the known noise level; the simulated detector's Pd is the Marcum Q averaged over the
floor's Gamma(M, 1/M) distribution (scipy quadrature), printed against it for bin SNRs 8 to 14 dB.
"""

from __future__ import annotations

import math

from scipy import integrate, stats

from torchladar.app import compose
from torchladar.estimation import GUARD_BINS
from torchladar.simulator import Simulator


def main() -> None:
    K = len(Simulator.from_config(compose(["sim.plots=false"])).setup.window_bins)
    M = K - (2 * GUARD_BINS + 1)
    print(f"default scene: K = {K} window bins, M = {M} far bins")
    for pfa in (1e-3, 1e-4, 1e-6):
        eta = -math.log(pfa)
        realised = (1 + eta / M) ** -M
        exact = M * (pfa ** (-1 / M) - 1)
        print(f"Pfa {pfa:g}: realised {realised:.4g} ({realised / pfa:.3f} Pfa); exact factor {exact:.4f} "
              f"against -ln(Pfa) {eta:.4f} (+{100 * (exact / eta - 1):.2f} %, {10 * math.log10(exact / eta):.3f} dB)")
    eta = -math.log(1e-4)
    for snr_db in (8, 10, 12, 14):
        s = 10 ** (snr_db / 10)
        known = stats.ncx2.sf(2 * eta, 2, 2 * s)
        floor = integrate.quad(lambda f: stats.ncx2.sf(2 * eta * f, 2, 2 * s) * stats.gamma.pdf(f, M, scale=1 / M),
                               0.5, 1.6, limit=200)[0]
        print(f"Pfa 1e-4, bin SNR {snr_db} dB: Pd {known:.4f} at the known noise level, {floor:.4f} against the "
              f"estimated floor ({floor - known:+.4f})")


if __name__ == "__main__":
    main()
