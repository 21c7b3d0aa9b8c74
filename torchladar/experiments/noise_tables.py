"""Thesis tables 5-1 to 5-4 and figures 5-1 to 5-4 (section 5.2): thermal noise, shot noise,
their sum, and the coherent and direct-detection signal powers against the input power, for
LO powers of -20, -10, 0 and +10 dBm (responsivity 1 A/W, B = 800 MHz, NEP 2.4e-11).

Closed form (:mod:`torchladar.budget`, eqs. 3-10, 3-12, 3-13, 3-19), in two conventions:

``physical`` (default)
    Electrical powers are current squared into 1 ohm, in dBm (re 1 mW) as the column labels
    say; ``P_lo`` and ``P_in`` converted from dBm to W; coherent signal = the mean square of
    eq. 3-16's IF current ``2*resp**2*P_lo*P_in``; shot noise ``2*q*(resp*(P_lo + P_in) +
    I_dark)*B`` with CODATA q and the system's dark current.
``thesis`` (``experiment.thesis_units=true``)
    The conventions that reproduce the printed columns (found by computing them, see
    :data:`THESIS_CONVENTIONS`): every column in dBW although labelled dBm; the LO power's
    value in mW used as W (``P_lo = 10**(dBm/10)``, 1000x too large), while ``P_in`` is
    converted correctly; coherent signal ``resp**2*P_lo*P_in`` (eq. 3-19); shot-noise current
    ``resp*(P_lo + P_in)`` (no dark current); q = 1.6e-19 C.

Both conventions are always computed (and written to the CSV and results); the flag picks
which one is ``table`` in the results and solid in the figure. With ``thesis_units=true``
278 of the 280 printed entries are reproduced to their printed precision (the thesis rounds
or truncates; a trailing zero, as in -95.90, is padding); the two others are typos in the
thesis (:data:`THESIS_TYPOS`).
"""

from __future__ import annotations

from decimal import ROUND_DOWN, ROUND_HALF_UP, Decimal
from pathlib import Path
from typing import Any

from torchladar import budget as lb
from torchladar.constants import ELECTRON_CHARGE_C
from torchladar.experiments._common import (THESIS_CHARGE_C, Timer, figure_wanted, machine, pyplot, save_figure,
                                             write_csv)
from torchladar.units import dbm_to_watts, watts_to_dbm, watts_to_dbw

NAME = "noise_tables"
COLUMNS = ("p_n_th", "p_n_sh", "p_n_total", "p_coh", "p_incoh")
LABELS = {"p_n_th": "thermal noise P_n-th", "p_n_sh": "shot noise P_n-sh", "p_n_total": "P_n-th + P_n-sh",
          "p_coh": "coherent signal P_coh", "p_incoh": "direct-detection signal P_Incoh"}
DEFAULT_INPUT_DBM = [float(p) for p in range(-90, 41, 10)]
DEFAULT_LO_W = [1e-5, 1e-4, 1e-3, 1e-2]

# The printed tables: rows "P_in P_n_th P_n_sh P_n_th+P_n_sh P_coh P_Incoh", one table per LO power.
THESIS_TABLES_TEXT = {
    -20: """-90 -123.36 -115.9 -115.19 -140 -240
-80 -123.36 -115.9 -115.19 -130 -220
-70 -123.36 -115.9 -115.19 -120 -200
-60 -123.36 -115.9 -115.19 -110 -180
-50 -123.36 -115.9 -115.19 -100 -160
-40 -123.36 -115.9 -115.19 -90 -140
-30 -123.36 -115.9 -115.19 -80 -120
-20 -123.36 -115.9 -115.19 -70 -100
-10 -123.36 -115.87 -115.16 -60 -80
0 -123.36 -115.5 -114.84 -50 -60
10 -123.36 -112.9 -112.53 -40 -40
20 -123.36 -105.5 -105.4 -30 -20
30 -123.36 -95.87 -95.86 -20 0
40 -123.36 -85.913 -85.9 -10 20""",
    -10: """-90 -123.36 -105.92 -105.8 -130 -240
-80 -123.36 -105.92 -105.8 -120 -220
-70 -123.36 -105.92 -105.8 -110 -200
-60 -123.36 -105.92 -105.8 -100 -180
-50 -123.36 -105.92 -105.8 -90 -160
-40 -123.36 -105.92 -105.8 -80 -140
-30 -123.36 -105.92 -105.8 -70 -120
-20 -123.36 -105.92 -105.8 -60 -100
-10 -123.36 -105.92 -105.8 -50 -80
0 -123.36 -105.87 -105.79 -40 -60
10 -123.36 -105.5 -105.4 -30 -40
20 -123.36 -102.9 -102.86 -20 -20
30 -123.36 -95.5 -95.49 -10 0
40 -123.36 -85.8 -85.87 0 20""",
    0: """-90 -123.36 -95.90 -95.90 -120 -240
-80 -123.36 -95.90 -95.90 -110 -220
-70 -123.36 -95.90 -95.90 -100 -200
-60 -123.36 -95.90 -95.90 -90 -180
-50 -123.36 -95.90 -95.90 -80 -160
-40 -123.36 -95.90 -95.90 -70 -140
-30 -123.36 -95.90 -95.90 -60 -120
-20 -123.36 -95.90 -95.90 -50 -100
-10 -123.36 -95.90 -95.90 -40 -80
0 -123.36 -95.90 -95.90 -30 -60
10 -123.36 -95.86 -95.86 -20 -40
20 -123.36 -95.5 -95.49 -10 -20
30 -123.36 -92.9 -92.9 0 0
40 -123.36 -85.5 -85.5 10 20""",
    10: """-90 -123.36 -85.90 -85.90 -110 -240
-80 -123.36 -85.90 -85.90 -100 -220
-70 -123.36 -85.90 -85.90 -90 -200
-60 -123.36 -85.90 -85.90 -80 -180
-50 -123.36 -85.90 -85.90 -70 -160
-40 -123.36 -85.90 -85.90 -60 -140
-30 -123.36 -85.90 -85.90 -50 -120
-20 -123.36 -85.90 -85.90 -40 -100
-10 -123.36 -85.90 -85.90 -30 -80
0 -123.36 -85.90 -85.90 -20 -60
10 -123.36 -85.90 -85.90 -10 -40
20 -123.36 -85.87 -85.87 0 -20
30 -123.36 -85.50 -85.50 10 0
40 -123.36 -82.90 -82.90 20 20""",
}
THESIS_TABLE_NUMBER = {-20: "5-1", -10: "5-2", 0: "5-3", 10: "5-4"}

THESIS_CONVENTIONS = (
    "all columns in dBW (10*log10 of A^2 into 1 ohm) although labelled dBm",
    "the LO power's value in mW used as W: P_lo = 10**(P_lo_dBm/10) (1000x too large); P_in converted "
    "correctly (10**(P_in_dBm/10)/1000 W)",
    "coherent signal resp^2*P_lo*P_in (eq. 3-19), not the mean square 2*resp^2*P_lo*P_in of eq. 3-16",
    "shot-noise current resp*(P_lo + P_in), no dark current; q = 1.6e-19 C",
    "thermal noise resp^2*NEP^2*B (eq. 3-12); the stated 290 K enters nothing",
    "printed values rounded or truncated to the printed decimals (a trailing zero, as in -95.90, is padding)",
)
#: (LO dBm, P_in dBm, column): why the thesis's printed value is not its own formula's.
THESIS_TYPOS = {
    (-10.0, -10.0, "p_n_sh"): "printed -105.92, the value of the rows above; its formula gives -105.913 "
                              "(the row's own sum, -105.8, is consistent with -105.91)",
    (0.0, 10.0, "p_n_sh"): "printed -95.86, the value of the sum column next to it; its formula gives -95.874",
}


def thesis_printed() -> dict[float, list[list[str]]]:
    """The printed tables as strings (kept for their precision), ``{LO dBm: rows}``."""
    return {float(lo): [line.split() for line in text.splitlines()] for lo, text in THESIS_TABLES_TEXT.items()}


def printed_match(value: float, printed: str) -> bool:
    """True if ``value`` rounds or truncates to ``printed`` at its decimals (a trailing zero
    after the decimal point may be padding: -95.90 also matches -95.9x)."""
    decimals = len(printed.partition(".")[2])
    candidates = [decimals] + ([decimals - 1] if decimals > 0 and printed.endswith("0") else [])
    for d in candidates:
        unit = Decimal(1).scaleb(-d)
        target = Decimal(printed).quantize(unit)
        for mode in (ROUND_DOWN, ROUND_HALF_UP):
            if Decimal(repr(float(value))).quantize(unit, rounding=mode) == target:
                return True
    return False


def physical_row(s: Any, lo_w: float, pin_w: float) -> dict[str, float]:
    """The five quantities in dBm (A^2 into 1 ohm, re 1 mW), physical conventions."""
    resp, b = s.responsivity_a_w, s.receiver_bandwidth_hz
    th = float(lb.thermal_noise_power_a2(resp, s.nep_w_rthz, b))
    sh = float(lb.shot_noise_power_a2(resp * (lo_w + pin_w) + s.dark_current_a, b, ELECTRON_CHARGE_C))
    coh = float(lb.coherent_signal_power_a2(resp, pin_w, lo_w, s.polarization_angle_rad, 2.0))
    inc = float(lb.direct_signal_power_a2(resp, pin_w))
    return {k: watts_to_dbm(v) for k, v in zip(COLUMNS, (th, sh, th + sh, coh, inc))}


def thesis_row(s: Any, lo_w: float, pin_w: float) -> dict[str, float]:
    """The same in the thesis's conventions (dBW, LO value in mW used as W, eq. 3-19, q = 1.6e-19)."""
    resp, b = s.responsivity_a_w, s.receiver_bandwidth_hz
    lo_as_w = lo_w * 1e3  # the mW number used as W
    th = float(lb.thermal_noise_power_a2(resp, s.nep_w_rthz, b))
    sh = float(lb.shot_noise_power_a2(resp * (lo_as_w + pin_w), b, THESIS_CHARGE_C))
    coh = float(lb.coherent_signal_power_a2(resp, pin_w, lo_as_w, 0.0, 1.0))
    inc = float(lb.direct_signal_power_a2(resp, pin_w))
    return {k: watts_to_dbw(v) for k, v in zip(COLUMNS, (th, sh, th + sh, coh, inc))}


def compute(s: Any, lo_powers_w: list[float], input_powers_dbm: list[float]) -> dict[str, Any]:
    tables: dict[str, list] = {"physical": [], "thesis": []}
    for lo in lo_powers_w:
        for conv, fn in (("physical", physical_row), ("thesis", thesis_row)):
            rows = [fn(s, lo, dbm_to_watts(p)) for p in input_powers_dbm]
            tables[conv].append({k: [r[k] for r in rows] for k in COLUMNS})
    return tables


def compare_with_thesis(tables: dict, lo_powers_w: list[float], input_powers_dbm: list[float]) -> dict[str, Any]:
    """Each printed entry against the ``thesis`` convention (and the physical difference)."""
    printed = thesis_printed()
    entries, matched, mismatches, diffs = 0, 0, [], {k: [] for k in COLUMNS}
    for i, lo in enumerate(lo_powers_w):
        lo_dbm = round(watts_to_dbm(lo), 6)
        if lo_dbm not in printed:
            continue
        rows = {float(r[0]): r[1:] for r in printed[lo_dbm]}
        for j, p in enumerate(input_powers_dbm):
            if float(p) not in rows:
                continue
            for col, text in zip(COLUMNS, rows[float(p)]):
                v = tables["thesis"][i][col][j]
                entries += 1
                diffs[col].append(tables["physical"][i][col][j] - float(text))
                if printed_match(v, text):
                    matched += 1
                else:
                    mismatches.append({"lo_dbm": lo_dbm, "input_dbm": float(p), "column": col, "printed": text,
                                       "value": v, "known_typo": THESIS_TYPOS.get((lo_dbm, float(p), col))})
    span = {k: [min(v), max(v)] if v else None for k, v in diffs.items()}
    return {"entries": entries, "matched": matched, "mismatches": mismatches,
            "physical_minus_printed_db": span}


def findings(s: Any, lo_powers_w: list[float]) -> dict[str, Any]:
    """The numbers behind the reasons in docs/reproduction.md."""
    resp, nep = s.responsivity_a_w, s.nep_w_rthz
    # thermal = shot: (resp*NEP)^2 = 2*q*resp*P_lo  ->  P_lo = resp*NEP^2/(2q)
    knee_w = resp * nep**2 / (2 * ELECTRON_CHARGE_C)
    out = {"thermal_equals_shot_lo_w": knee_w, "thermal_equals_shot_lo_dbm": watts_to_dbm(knee_w),
           # thesis: 2*q*(1000*P_lo) = resp*NEP^2: the LO label at which its shot noise reaches the thermal
           "thermal_equals_shot_lo_label_dbm_thesis": watts_to_dbm(resp * nep**2 / (2 * THESIS_CHARGE_C) / 1e3),
           "per_lo": []}
    for lo in lo_powers_w:
        ph = physical_row(s, lo, 1e-15)  # P_in -> 0 (1 fW) for the noise floors
        th = thesis_row(s, lo, 1e-15)
        out["per_lo"].append({
            "lo_dbm": watts_to_dbm(lo),
            # shot minus thermal at P_in -> 0 (positive: shot-noise limited)
            "shot_minus_thermal_db_physical": ph["p_n_sh"] - ph["p_n_th"],
            "shot_minus_thermal_db_thesis": th["p_n_sh"] - th["p_n_th"],
            # P_coh = P_incoh: physical P_in = 2*P_lo, thesis P_in = 1000*P_lo
            "coh_equals_incoh_input_dbm_physical": watts_to_dbm(2 * lo),
            "coh_equals_incoh_input_dbm_thesis": watts_to_dbm(1e3 * lo),
            # shot noise 3 dB above its P_in -> 0 value: P_in = P_lo (physical), 1000*P_lo (thesis)
            "shot_doubles_at_input_dbm_physical": watts_to_dbm(lo),
            "shot_doubles_at_input_dbm_thesis": watts_to_dbm(1e3 * lo),
        })
    return out


def run(cfg: Any, out_dir: Path | None, echo=print) -> dict[str, Any]:
    timer = Timer()
    e, s = cfg.experiment, cfg.system
    inputs = [float(p) for p in (e.input_powers_dbm or DEFAULT_INPUT_DBM)]
    los = [float(p) for p in (e.lo_powers_w or DEFAULT_LO_W)]
    tables = compute(s, los, inputs)
    convention = "thesis" if e.thesis_units else "physical"
    comparison = compare_with_thesis(tables, los, inputs)
    unit = {"physical": "dBm (A^2 into 1 ohm re 1 mW)", "thesis": "dBW (printed as dBm by the thesis)"}
    echo(f"noise_tables: {len(los)} LO powers x {len(inputs)} input powers; primary convention {convention}; "
         f"thesis convention reproduces {comparison['matched']}/{comparison['entries']} printed entries")

    lo_dbm = [watts_to_dbm(lo) for lo in los]
    printed = thesis_printed()
    header = ["lo_power_dbm", "input_power_dbm"] + [f"{c}_{conv}" for conv in ("physical", "thesis") for c in COLUMNS] \
        + [f"{c}_printed" for c in COLUMNS]
    rows = []
    for i, lo in enumerate(lo_dbm):
        pr = {float(r[0]): r[1:] for r in printed.get(round(lo, 6), [])}
        for j, p in enumerate(inputs):
            rows.append([lo, p] + [tables[conv][i][c][j] for conv in ("physical", "thesis") for c in COLUMNS]
                        + list(pr.get(p, [None] * len(COLUMNS))))
    csv_name = write_csv(out_dir, NAME, header, rows)
    fig_name = _figure(tables, lo_dbm, inputs, convention, out_dir) if figure_wanted(cfg, out_dir) else None
    return {
        "name": NAME, "thesis": "tables 5-1 to 5-4, figures 5-1 to 5-4 (section 5.2)",
        "convention": convention, "units": unit,
        "lo_powers_w": los, "lo_powers_dbm": lo_dbm, "input_powers_dbm": inputs, "columns": list(COLUMNS),
        "table": tables[convention], "tables": tables,
        "thesis_conventions": list(THESIS_CONVENTIONS),
        "reproduction": comparison, "findings": findings(s, los),
        "parameters": {"responsivity_a_w": s.responsivity_a_w, "nep_w_rthz": s.nep_w_rthz,
                       "bandwidth_hz": s.receiver_bandwidth_hz, "dark_current_a": s.dark_current_a},
        "csv": csv_name, "figure": fig_name, "runtime_s": timer.elapsed_s, "machine": machine(),
    }


def _figure(tables, lo_dbm, inputs, convention, out_dir) -> str:
    plt = pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(12, 9), squeeze=False)
    colours = dict(zip(COLUMNS, ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple")))
    printed = thesis_printed()
    other = "physical" if convention == "thesis" else "thesis"
    for ax, (i, lo) in zip(axes.flat, enumerate(lo_dbm)):
        for c in COLUMNS:
            ax.plot(inputs, tables[convention][i][c], color=colours[c], lw=1.6,
                    label=f"{LABELS[c]} ({convention})")
            ax.plot(inputs, tables[other][i][c], color=colours[c], lw=0.9, ls="--")
        rows = printed.get(round(lo, 6))
        if rows:
            for k, c in enumerate(COLUMNS):
                ax.plot([float(r[0]) for r in rows], [float(r[k + 1]) for r in rows], "o", ms=3.5, mfc="none",
                        color=colours[c])
        num = THESIS_TABLE_NUMBER.get(round(lo), "")
        ax.set_title(f"table/fig. {num}: LO {lo:.0f} dBm (solid: {convention}; dashed: {other}; "
                     "o: thesis as printed)", fontsize=8.5)
        ax.set_xlabel("input power P_in [dBm]")
        ax.set_ylabel("electrical power [dBm physical / dBW thesis]")
        ax.grid(alpha=0.3)
        if i == 0:
            ax.legend(fontsize=7)
    return save_figure(fig, out_dir, NAME)
