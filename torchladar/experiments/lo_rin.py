"""``lo_rin``: the LO's relative intensity noise against LO power, one photodiode or a balanced pair.

The thesis's figure 5-5 (``experiment=lo_snr``) has the photodiode SNR rise with the LO power to
the shot-noise limit. A real LO laser has intensity noise, whose current PSD
``(resp*P_lo)**2*10**(RIN/10)`` grows as ``P_lo**2`` while the signal grows as ``P_lo``: past the
optimum ``P_opt = sqrt(a/r)`` (:func:`torchladar.budget.optimum_lo_power_w`) more LO power lowers
the SNR. A balanced pair of photodiodes subtracts the LO's intensity noise as a common-mode current,
``x 10**(-CMRR/10)``, which moves the optimum up by ``CMRR/2`` dB and brings its peak back near the
shot-noise limit (docs/physics.md, section 5).

Three cases from the configuration: no RIN, ``system.lo_rin_db_hz`` with one photodiode, and the
same with a balanced pair of ``receiver.cmrr_db``. For each:

* the photodiode CNR in ``B_rec`` against LO power in closed form (eq. 3-19 with RIN,
  :func:`torchladar.budget.coherent_snr`), its optimum and its loss against the shot-noise limit;
* at each of ``experiment.lo_powers_w`` the output SNR of the ``budget`` level (closed form) and of
  the configured level simulated with ``experiment.trials_per_point`` trials (``sim.fidelity``,
  ``baseband`` in ``conf/experiment/lo_rin.yaml``): the simulated RIN against its closed form.

Writes ``lo_rin.csv`` and ``lo_rin.png``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

from torchladar import budget as lb
from torchladar.config import ConfigError
from torchladar.constants import ELECTRON_CHARGE_C
from torchladar.experiments._common import (Timer, ci_errorbar, derived, figure_wanted, finite, machine,
                                           noisy_simulator, pyplot, require_noise, save_figure, write_csv)
from torchladar.units import dbm_to_watts, ratio_to_db, watts_to_dbm

NAME = "lo_rin"
DEFAULT_LO_W = [1e-5, 1e-4, 1e-3, 3e-3, 1e-2, 3e-2, 1e-1]
DEFAULT_INPUT_DBM = -70.0
#: the closed form's LO axis [dBm]: 1 uW to 1 W
GRID_DBM = (-30.0, 30.0)
CASES = ("no_rin", "single_ended", "balanced")
LABELS = {"no_rin": "no RIN (the thesis)", "single_ended": "RIN, one photodiode", "balanced": "RIN, balanced pair"}


def case_changes(name: str, rin_db_hz: float) -> dict[str, Any]:
    """The configuration of a case: the LO's RIN and whether the photodiodes are a balanced pair."""
    return {"system.lo_rin_db_hz": None if name == "no_rin" else rin_db_hz, "receiver.balanced": name == "balanced"}


def cnr(s: Any, lo_w, pr_w: float, rin_db_hz: float | None, cmrr_db: float | None) -> torch.Tensor:
    """The photodiode CNR in B_rec (a ratio): eq. 3-19 (mean square of eq. 3-16) with the LO's RIN."""
    return lb.coherent_snr(s.responsivity_a_w, pr_w, lo_w, s.nep_w_rthz, s.receiver_bandwidth_hz, s.dark_current_a,
                           s.polarization_angle_rad, lo_rin_db_hz=rin_db_hz, cmrr_db=cmrr_db)


def summary(s: Any, pr_w: float, rin_db_hz: float, cmrr_db: float) -> dict[str, Any]:
    """Per case: the shot-noise limit, the optimum LO power and the CNR there (closed form)."""
    limit = float(ratio_to_db(2 * s.responsivity_a_w * pr_w / (2 * ELECTRON_CHARGE_C * s.receiver_bandwidth_hz)))
    out: dict[str, Any] = {"shot_noise_limit_db": limit}
    for name, cm in (("single_ended", None), ("balanced", cmrr_db)):
        p_opt = float(lb.optimum_lo_power_w(s.responsivity_a_w, s.nep_w_rthz, rin_db_hz, s.dark_current_a, pr_w, cm))
        peak = float(ratio_to_db(cnr(s, p_opt, pr_w, rin_db_hz, cm)))
        out[name] = {"optimum_lo_power_w": p_opt, "optimum_lo_power_dbm": watts_to_dbm(p_opt), "peak_cnr_db": peak,
                     "loss_to_shot_limit_db": limit - peak}
    p1 = out["single_ended"]["optimum_lo_power_w"]
    out["balanced_gain_at_single_optimum_db"] = float(ratio_to_db(cnr(s, p1, pr_w, rin_db_hz, cmrr_db)
                                                                  / cnr(s, p1, pr_w, rin_db_hz, None)))
    return out


def _point(cfg: Any, case: str, lo_w: float, pr_dbm: float, rin_db_hz: float) -> dict[str, Any]:
    """The budget level's and the configured level's output SNR at one LO power."""
    from torchladar.simulator import Simulator

    e = cfg.experiment
    base = {**case_changes(case, rin_db_hz), "system.lo_power_w": lo_w, "scene.input_power_dbm": pr_dbm,
            "sim.plots": False}
    closed = Simulator.from_config(derived(cfg, {**base, "sim.fidelity": "budget", "sim.trials": 1})).run(
        progress=False).results
    sim = noisy_simulator(derived(cfg, {**base, "sim.trials": e.trials_per_point}))
    r = sim.run(progress=False).results
    lo, hi = r["output_snr_db_ci95"]
    terms = r["noise_psd_terms_a2_hz"]
    return {"case": case, "lo_power_w": lo_w, "lo_power_dbm": watts_to_dbm(lo_w), "budget_output_snr_db": closed["output_snr_db"],
            "budget_noise_power": closed["noise_power"], "simulated_output_snr_db": r["output_snr_db"],
            "simulated_ci95_db": [lo, hi], "simulated_noise_power": r["noise_power"],
            "rin_share": terms["lo_rin"] / sum(terms.values()), "fidelity": r["fidelity"]}


def run(cfg: Any, out_dir: Path | None, echo=print) -> dict[str, Any]:
    timer = Timer()
    require_noise(cfg)
    e, s = cfg.experiment, cfg.system
    rin = s.lo_rin_db_hz
    if rin is None:
        raise ConfigError("system.lo_rin_db_hz = None is invalid for experiment=lo_rin: it needs the LO's RIN "
                          "(conf/experiment/lo_rin.yaml sets -155 dB/Hz)")
    cmrr = float(cfg.receiver.cmrr_db)
    pr_dbm = float(e.input_powers_dbm[0]) if e.input_powers_dbm else DEFAULT_INPUT_DBM
    pr_w = float(dbm_to_watts(pr_dbm))
    los = [float(v) for v in (e.lo_powers_w or DEFAULT_LO_W)]
    numbers = summary(s, pr_w, rin, cmrr)
    points = [_point(cfg, case, lo, pr_dbm, rin) for case in CASES for lo in los]
    for case in CASES:
        cm = cmrr if case == "balanced" else None
        for p in (q for q in points if q["case"] == case):
            p["cnr_db"] = float(ratio_to_db(cnr(s, p["lo_power_w"], pr_w, None if case == "no_rin" else rin, cm)))
    se, bal = numbers["single_ended"], numbers["balanced"]
    echo(f"lo_rin: RIN {rin:g} dB/Hz, P_r = {pr_dbm:g} dBm: one photodiode peaks at {se['optimum_lo_power_dbm']:.1f} dBm "
         f"LO, {se['loss_to_shot_limit_db']:.2f} dB below the shot-noise limit; a balanced pair (CMRR {cmrr:g} dB) at "
         f"{bal['optimum_lo_power_dbm']:.1f} dBm, {bal['loss_to_shot_limit_db']:.2f} dB below it")
    header = ["case", "lo_power_w", "lo_power_dbm", "cnr_db", "rin_share", "budget_output_snr_db",
              "simulated_output_snr_db", "simulated_ci95_low_db", "simulated_ci95_high_db", "budget_noise_power",
              "simulated_noise_power"]
    csv_name = write_csv(out_dir, NAME, header, [
        [p["case"], p["lo_power_w"], p["lo_power_dbm"], p["cnr_db"], p["rin_share"], p["budget_output_snr_db"],
         p["simulated_output_snr_db"], *p["simulated_ci95_db"], p["budget_noise_power"], p["simulated_noise_power"]]
        for p in points])
    fig_name = _figure(s, pr_w, pr_dbm, rin, cmrr, numbers, points, out_dir) if figure_wanted(cfg, out_dir) else None
    return finite({
        "name": NAME, "thesis": "beyond figure 5-5 (section 5.2): the LO's intensity noise, balanced detection",
        "lo_rin_db_hz": rin, "cmrr_db": cmrr, "input_power_dbm": pr_dbm, "lo_powers_w": los,
        "fidelity": points[0]["fidelity"], "trials_per_point": e.trials_per_point, "summary": numbers,
        "points": points, "csv": csv_name, "figure": fig_name, "runtime_s": timer.elapsed_s, "machine": machine(),
    })


def _figure(s, pr_w, pr_dbm, rin, cmrr, numbers, points, out_dir) -> str:
    plt = pyplot()
    grid = torch.linspace(*GRID_DBM, 601, dtype=torch.float64)
    lo_w = 10 ** ((grid - 30) / 10)
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 8.5))
    colour = {"no_rin": "tab:gray", "single_ended": "tab:red", "balanced": "tab:blue"}
    for case in CASES:
        y = ratio_to_db(cnr(s, lo_w, pr_w, None if case == "no_rin" else rin, cmrr if case == "balanced" else None))
        top.plot(grid, y, color=colour[case], label=LABELS[case] + (f", CMRR {cmrr:g} dB" if case == "balanced" else ""))
        if case != "no_rin":
            top.axvline(numbers[case]["optimum_lo_power_dbm"], color=colour[case], ls="--", lw=0.8)
        mine = [p for p in points if p["case"] == case]
        x = [p["lo_power_dbm"] for p in mine]
        bottom.plot(x, [p["budget_output_snr_db"] for p in mine], color=colour[case], lw=1.2)
        ci_errorbar(bottom, x, mine, "simulated_output_snr_db", "simulated_ci95_db", fmt="o", ms=4, color=colour[case],
                    capsize=3, label=f"{LABELS[case]}: {mine[0]['fidelity']} (95 % CI)")
    top.axhline(numbers["shot_noise_limit_db"], color="k", ls=":", lw=0.8, label="shot-noise limit")
    top.set_ylabel("photodiode CNR in B_rec [dB]")
    top.set_title(f"LO RIN {rin:g} dB/Hz, P_r = {pr_dbm:g} dBm, B_rec = {s.receiver_bandwidth_hz / 1e6:g} MHz "
                  f"(closed form; dashed: optimum LO power)", fontsize=9)
    bottom.set_ylabel("output SNR [dB] (line: budget level)")
    bottom.set_title("output SNR, one pulse: budget level (closed form) and the simulated level", fontsize=9)
    for ax in (top, bottom):
        ax.set_xlabel("LO power [dBm]")
        ax.set_xlim(*GRID_DBM)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    return save_figure(fig, out_dir, NAME)
