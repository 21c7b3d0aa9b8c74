"""Thesis figure 5-5 (section 5.2): photodetector output SNR against LO power for a -90 dBm
return, 800 MHz bandwidth (eq. 3-19 in closed form).

``SNR = S_coh/(P_n-th + P_n-sh)`` in two conventions (see :mod:`.noise_tables`):

* ``physical``: ``S_coh = 2*resp**2*P_lo*P_r`` (mean square of eq. 3-16), shot noise of
  ``resp*(P_lo + P_r) + I_dark`` with CODATA q;
* ``thesis``: the conventions that reproduce tables 5-1 to 5-4: the LO's value in mW used as
  W (1000x), ``S_coh = resp**2*P_lo*P_r`` (eq. 3-19), q = 1.6e-19 C, no dark current.

The thesis concludes that "the SNR does not improve beyond using 0 dBm of optical LO power".
Both curves rise with ``P_lo`` while thermal noise dominates and flatten at the shot-noise
limit ``S_coh/P_n-sh -> c*resp*P_r/(2*q*B)`` once ``2*q*resp*P_lo > (resp*NEP)**2``, i.e.
above ``P_lo = resp*NEP**2/(2*q)``: +2.55 dBm physically, but -27.45 dBm on the thesis's LO
axis (its 1000x slip), where the curve is flat long before 0 dBm. Both are plotted;
``experiment.thesis_units`` picks the one reported as ``curve``. (With the LO's intensity noise
the SNR has an optimum instead and falls beyond it: ``experiment=lo_rin``, :mod:`.lo_rin`.)
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from torchladar import budget as lb
from torchladar.constants import ELECTRON_CHARGE_C
from torchladar.experiments._common import (THESIS_CHARGE_C, Timer, figure_wanted, machine, pyplot, save_figure,
                                             write_csv)
from torchladar.units import db_to_ratio, dbm_to_watts, ratio_to_db, watts_to_dbm

NAME = "lo_snr"
DEFAULT_LO_W = [1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1]
DEFAULT_INPUT_DBM = -90.0
THESIS_CLAIM = "the SNR does not improve beyond using 0 dBm of optical LO power"


def snr_db(s: Any, lo_w: float, pr_w: float, convention: str) -> float:
    resp, nep, b = s.responsivity_a_w, s.nep_w_rthz, s.receiver_bandwidth_hz
    if convention == "physical":
        v = lb.coherent_snr(resp, pr_w, lo_w, nep, b, s.dark_current_a, s.polarization_angle_rad, 2.0,
                            electron_charge_c=ELECTRON_CHARGE_C)
    else:
        v = lb.coherent_snr(resp, pr_w, lo_w * 1e3, nep, b, 0.0, 0.0, 1.0, electron_charge_c=THESIS_CHARGE_C)
    return ratio_to_db(float(v))


def limit_db(s: Any, pr_w: float, convention: str) -> float:
    """The shot-noise limit (P_lo -> infinity): ``c*resp*P_r/(2*q*B)``."""
    c, q = (2.0, ELECTRON_CHARGE_C) if convention == "physical" else (1.0, THESIS_CHARGE_C)
    return ratio_to_db(c * s.responsivity_a_w * pr_w / (2 * q * s.receiver_bandwidth_hz))


def knee_dbm(s: Any, convention: str) -> float:
    """LO power (on each convention's axis, dBm) where shot noise equals thermal noise."""
    q = ELECTRON_CHARGE_C if convention == "physical" else THESIS_CHARGE_C
    p = s.responsivity_a_w * s.nep_w_rthz**2 / (2 * q)
    return watts_to_dbm(p) - (0.0 if convention == "physical" else 30.0)


def within_db_of_limit_dbm(s: Any, convention: str, tol_db: float) -> float:
    """LO power (dBm, on the axis) above which the SNR is within ``tol_db`` of its limit:
    ``SNR/limit = 1/(1 + P_knee/P_lo)`` (dark current and P_r neglected)."""
    return knee_dbm(s, convention) - ratio_to_db(db_to_ratio(tol_db) - 1)


def run(cfg: Any, out_dir: Path | None, echo=print) -> dict[str, Any]:
    timer = Timer()
    e, s = cfg.experiment, cfg.system
    pr_dbm = float(e.input_powers_dbm[0]) if e.input_powers_dbm else DEFAULT_INPUT_DBM
    pr_w = dbm_to_watts(pr_dbm)
    los = [float(v) for v in (e.lo_powers_w or DEFAULT_LO_W)]
    convention = "thesis" if e.thesis_units else "physical"
    convs = ("physical", "thesis")
    table = {c: [snr_db(s, lo, pr_w, c) for lo in los] for c in convs}
    lo_dbm = [watts_to_dbm(lo) for lo in los]
    summary = {}
    for c in convs:
        at0 = snr_db(s, 1e-3, pr_w, c)
        lim = limit_db(s, pr_w, c)
        summary[c] = {"snr_at_0dbm_db": at0, "limit_db": lim, "gain_beyond_0dbm_db": lim - at0,
                      "knee_dbm": knee_dbm(s, c), "within_1db_dbm": within_db_of_limit_dbm(s, c, 1.0),
                      "within_0p1db_dbm": within_db_of_limit_dbm(s, c, 0.1)}
    echo(f"lo_snr: P_r = {pr_dbm:g} dBm; SNR at 0 dBm LO: physical {summary['physical']['snr_at_0dbm_db']:.2f} dB "
         f"(limit {summary['physical']['limit_db']:.2f} dB), thesis convention "
         f"{summary['thesis']['snr_at_0dbm_db']:.2f} dB (limit {summary['thesis']['limit_db']:.2f} dB)")
    csv_name = write_csv(out_dir, NAME, ["lo_power_w", "lo_power_dbm", "snr_db_physical", "snr_db_thesis"],
                         [[lo, ld, a, b] for lo, ld, a, b in zip(los, lo_dbm, table["physical"], table["thesis"])])
    fig_name = None
    if figure_wanted(cfg, out_dir):
        fig_name = _figure(s, pr_w, pr_dbm, summary, convention, out_dir)
    return {
        "name": NAME, "thesis": "figure 5-5 (section 5.2)", "thesis_claim": THESIS_CLAIM,
        "convention": convention, "input_power_dbm": pr_dbm, "lo_powers_w": los, "lo_powers_dbm": lo_dbm,
        "curve": table[convention], "curves": table, "summary": summary,
        "csv": csv_name, "figure": fig_name, "runtime_s": timer.elapsed_s, "machine": machine(),
    }


def _figure(s, pr_w, pr_dbm, summary, convention, out_dir) -> str:
    plt = pyplot()
    grid = [-40 + 0.1 * i for i in range(651)]  # -40 .. +25 dBm
    fig, ax = plt.subplots(figsize=(8, 5))
    style = {"physical": dict(color="tab:blue"), "thesis": dict(color="tab:red")}
    for c in ("physical", "thesis"):
        y = [snr_db(s, dbm_to_watts(p), pr_w, c) for p in grid]
        lw = 2.0 if c == convention else 1.2
        label = ("physical: 2*resp^2*P_lo*P_r, P_lo in W" if c == "physical"
                 else "thesis convention: eq. 3-19, LO value in mW used as W")
        ax.plot(grid, y, lw=lw, label=label, **style[c])
        ax.axhline(summary[c]["limit_db"], ls=":", lw=0.8, **style[c])
        ax.axvline(summary[c]["knee_dbm"], ls="--", lw=0.8, **style[c])
    ax.axvline(0.0, color="k", lw=0.6)
    ax.set_xlabel("optical LO power [dBm] (the thesis's axis label)")
    ax.set_ylabel("photodetector output SNR [dB]")
    ax.set_title(f"fig. 5-5: SNR against LO power, P_r = {pr_dbm:g} dBm, B = 800 MHz\n"
                 "dotted: shot-noise limit; dashed: thermal = shot", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return save_figure(fig, out_dir, NAME)
