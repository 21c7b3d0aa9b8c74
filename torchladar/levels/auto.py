"""``auto``: pick the cheapest level whose measured error for this kind of scene is in tolerance.

The calibration table ``torchladar/calibration.csv`` is written by the repository's benchmark
``python -m benchmarks.fidelity`` and shipped with the package: for each receiver, level and
photodiode CNR of its scene grid, the output-SNR error against ``passband`` and its Monte Carlo
uncertainty. For a scene, ``auto`` finds the calibrated CNR nearest to the scene's (the link
budget's coherent SNR in B_rec, eq. 3-19) and takes, cheapest first, the first level whose error
bound ``|error| + 2*sigma`` is at most ``sim.tolerance_db``; ``passband`` is the reference and
always qualifies.
"""

from __future__ import annotations

import csv
import math
from importlib import resources
from typing import Any

from torchladar import budget as lb
from torchladar.levels import COST_ORDER
from torchladar.units import ratio_to_db

CALIBRATION_FILE = "calibration.csv"
TEXT_COLUMNS = ("detector", "fidelity")


def parse_calibration(text: str) -> dict:
    """A calibration table's text: ``# key: value`` header lines (the command, date and commit that
    wrote it; lines without a key are comments), then CSV with a header row (``detector``,
    ``fidelity``, ``cnr_db``, ``snr_error_db``, ``snr_error_sigma_db``), one row per entry in the
    order written. Returns ``{"generated_by": {key: value}, "entries": [row, ...]}``, the numbers
    as floats."""
    header: dict[str, str] = {}
    rows: list[str] = []
    for line in text.splitlines():
        if line.startswith("#"):
            key, sep, value = line[1:].partition(":")
            if sep and key.strip() and " " not in key.strip():
                header[key.strip()] = value.strip()
        elif line.strip():
            rows.append(line)
    entries = [{k: v if k in TEXT_COLUMNS else float(v) for k, v in row.items()} for row in csv.DictReader(rows)]
    return {"generated_by": header, "entries": entries}


def load_calibration() -> dict | None:
    try:
        text = resources.files("torchladar").joinpath(CALIBRATION_FILE).read_text()
    except (FileNotFoundError, OSError):
        return None
    return parse_calibration(text)


def scene_cnr_db(cfg: Any, input_power_w: float) -> float:
    """The photodiode CNR in B_rec (eq. 3-19) times the turbulence mixing efficiency
    (:func:`torchladar.impairments.mixing_efficiency`: only the mode-matched power mixes)."""
    from torchladar.impairments import mixing_efficiency

    s = cfg.system
    snr = lb.coherent_snr(s.responsivity_a_w, input_power_w, s.lo_power_w, s.nep_w_rthz, s.receiver_bandwidth_hz,
                          s.dark_current_a, s.polarization_angle_rad) * mixing_efficiency(s, cfg.scene)
    return float(ratio_to_db(float(snr))) if float(snr) > 0 else -math.inf


def choose(cfg: Any, input_power_w: float, calibration: dict | None = None) -> tuple[str, str]:
    """The level ``auto`` runs and why (one sentence)."""
    calibration = load_calibration() if calibration is None else calibration
    tol = cfg.sim.tolerance_db
    if not calibration:
        return "passband", "no calibration table shipped; passband is the reference"
    cnr = scene_cnr_db(cfg, input_power_w)
    det = cfg.receiver.detector
    for level in COST_ORDER:
        if level == "passband":
            break
        rows = [r for r in calibration["entries"] if r["detector"] == det and r["fidelity"] == level]
        if not rows:
            continue
        near = min(rows, key=lambda r: abs(r["cnr_db"] - cnr))
        bound = abs(near["snr_error_db"]) + 2 * near["snr_error_sigma_db"]
        if math.isfinite(bound) and bound <= tol:
            return level, (f"{level}: calibrated output-SNR error {near['snr_error_db']:+.2f} +/- "
                           f"{near['snr_error_sigma_db']:.2f} dB at CNR {near['cnr_db']:.0f} dB (scene: {cnr:.1f} dB), "
                           f"within sim.tolerance_db = {tol:g} dB; cheaper levels were not")
    return "passband", f"no cheaper level is calibrated within sim.tolerance_db = {tol:g} dB at CNR {cnr:.1f} dB"


def resolve_fidelity(cfg: Any, input_power_w: float) -> tuple[str, str]:
    """The level a run uses and why: ``sim.fidelity`` as configured, or ``auto``'s choice
    (:func:`choose`; an up/down chirp pair needs a simulated level, so budget becomes beat)."""
    if cfg.sim.fidelity != "auto":
        return cfg.sim.fidelity, "as configured"
    from torchladar.validation import custom_stages

    if custom_stages(cfg):
        return "passband", (f"custom receiver stages {custom_stages(cfg)}: no cheaper level is calibrated "
                            "for them (passband is the reference)")
    fidelity, reason = choose(cfg, input_power_w)
    if cfg.system.chirp_direction == "up_down" and fidelity == "budget":
        return "beat", reason + "; beat instead of budget: the closed form has no up/down chirp pair"
    return fidelity, reason
