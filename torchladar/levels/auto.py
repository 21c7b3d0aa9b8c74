"""``auto``: the cheapest level that is right for this scene, never a guess.

A level qualifies in one of two ways (:func:`choose`):

* **exact by construction** in the scene's domain (:data:`EXACT`, :func:`exact_domain`): the
  options it models, and a return no stronger than where it was verified against passband
  (:data:`VERIFIED_SNR_DB`) unless the level takes the range window's mean from the exact chain
  (beat, budget, rician for a strong return: :mod:`torchladar.levels.exact_mean`);
* **calibrated**: the calibration table ``torchladar/calibration.csv`` (written by the repository's
  benchmark ``python -m benchmarks.fidelity`` and shipped with the package) holds, per receiver,
  level and photodiode CNR of its scene grid (eq. 3-19, :func:`scene_cnr_db`), the output-SNR
  error against ``passband`` and its Monte Carlo uncertainty. The bound ``|error| + 2*sigma`` is
  taken as the worse of the two calibrated CNRs that bracket the scene's (:func:`bracketed_bound`),
  never extrapolated, and only for the calibration's own configuration (:func:`uncovered_options`).

Cheapest first, the first level within ``sim.tolerance_db`` runs; ``passband`` is the reference
and always qualifies. :func:`validity` says the same of a level the user chose.
"""

from __future__ import annotations

import csv
import dataclasses
import functools
import math
from importlib import resources
from typing import Any

import torch
from omegaconf import OmegaConf

from torchladar.impairments import incoherent_modes
from torchladar.levels import COST_ORDER
from torchladar.levels.common import scene_cnr_db  # noqa: F401 - auto's CNR axis
from torchladar.levels.exact_mean import (LEVELS_WITH_EXACT_MEAN, direct_detection_db, exact_mean_on,
                                         expected_output_snr_db)
from torchladar.photodetector import is_homodyne

CALIBRATION_FILE = "calibration.csv"
#: the ``snr_error_sigma_db`` of a calibration row whose error could not be measured (either run
#: without a significant signal): it never qualifies a level, and says nothing of an exact one
UNMEASURABLE_SIGMA_DB = 99.0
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


#: the options of the configuration that the calibration grid varies or that cannot change an
#: output SNR; any other key that differs from the default configuration (the grid's) leaves a
#: calibrated-only level uncovered
FREE_KEYS = {"system": {"name"},
             "sim": {"name", "fidelity", "tolerance_db", "trials", "pulses", "seed", "dtype", "device", "max_memory_gb",
                     "taps", "plots", "resume", "pilot_pulses", "exact_mean", "max_runtime_s",
                     "allow_env", "keep_spectra", "per_trial_file", "objective",
                     "objective_target"},
             "receiver": {"name", "detector", "estimator", "detection_pfa"},
             "scene": {"name", "input_power_dbm", "range_m", "gate_m", "phase_rad", "reflectivity", "extinction_per_m"},
             "impairments": {"name"}, "budget": None, "experiment": None}
#: ``(group, key, switch)``: a key that changes nothing unless its boolean ``switch`` of the same
#: group is on, so that it never leaves the calibration uncovered by itself (``receiver.cmrr_db``
#: of a single-ended receiver). The LO's RIN and a balanced pair (``system.lo_rin_db_hz``,
#: ``receiver.balanced``) are not free: the calibration grid has neither (the exact levels model them)
INERT_UNLESS = (("receiver", "cmrr_db", "balanced"),
                ("system", "chirp_nonlinearity_hz", "chirp_nonlinearity_model"),
                ("system", "chirp_nonlinearity_order", "chirp_nonlinearity_model"),
                ("system", "chirp_nonlinearity_period_s", "chirp_nonlinearity_model"),
                ("system", "reference_correction", "chirp_nonlinearity_model"),
                ("receiver", "adc_full_scale_a", "adc_bits"),
                ("receiver", "adc_rate_hz", "adc_bits"),
                ("receiver", "taylor_nbar", "window"),
                ("receiver", "taylor_sll_db", "window"))
#: a switch of :data:`INERT_UNLESS` is off at these values (``system.chirp_nonlinearity_model = none``).
#: A nonlinear chirp is not free (the calibration grid's chirp is linear); the levels that assume a
#: linear chirp (beat, rician, budget) refuse it (``validation.validate_run``), so :func:`exact_domain`
#: does not take them as exact either: auto runs baseband, if or passband. An ADC
#: (``receiver.adc_bits``, null: none) is not free either; beat and rician refuse it, and the budget's
#: q^2/12 is a model (white, uniform error), not exact: :func:`exact_domain` takes only the sampled
#: chains (:data:`ADC_EXACT`) as exact with an ADC
_OFF = (False, None, "none")
#: ``system.mode_combining`` is inert with ``system.receiver_modes = 1``; a multimode receiver is not free
#: (the calibration grid is single-mode): rician refuses it, and the sampled chains and beat run one level
#: per mode (``validation._modes``), so :func:`exact_domain` keeps them exact.
#: the ``system`` keys read only for homodyne (``system.if_offset_hz = 0``, itself not free: the calibration
#: is heterodyne). Homodyne's exact levels are baseband (the hybrid's I + jQ itself, at any strength),
#: beat and budget; passband and if refuse it (``validation.validate_run``)
HOMODYNE_ONLY = ("homodyne_filter_low_hz", "homodyne_filter_high_hz")
#: a switch of :data:`INERT_UNLESS` that is on only at these values (the Taylor window's keys
#: change nothing unless ``receiver.window = taylor``). A range window itself (``receiver.window``)
#: is not free: the calibration grid's window is rect; the exact levels apply it to their bins
#: exactly as passband does, so :func:`exact_domain` keeps them
_ONLY_ON = {("receiver", "window"): ("taylor",)}
#: FMCW (``system.waveform = fmcw``, its ``system.sweep`` inert otherwise) is not free either (the calibration
#: grid is the thesis's chirp pulse): rician refuses it, and ``validation.validate_run`` keeps the levels that
#: model it (the sampled chains; a sawtooth's beat and budget too), so :func:`exact_domain` takes only those
#: the levels that quantise the ADC's samples themselves (``receiver.adc_bits``)
ADC_EXACT = ("passband", "if", "baseband")
#: levels that are exact by construction inside a domain (:func:`exact_domain`), per receiver:
#: for the I/Q receiver every level models the linear chain (budget and beat without the
#: direct-detection term); for the envelope receiver rician and baseband are the ideal envelope
#: detector (measured against passband, ``python -m benchmarks.rician``) and if is the chain itself; the envelope
#: receiver's budget is exact where it evaluates rician's expectations (:func:`budget_on_rician`), which auto
#: passes over for rician itself (:func:`cost_note`)
EXACT = {"iq": ("budget", "beat", "baseband", "if"), "envelope": ("rician", "baseband", "if")}
#: the levels that leave out the direct-detection term ``resp*P_in(t)``
WITHOUT_DIRECT_DETECTION = ("budget", "beat")
#: each exact level is verified against passband up to this expected peak over noise floor
#: (:func:`expected_output_snr_db`) [dB]: the strongest scene its measurements ran. beat, budget,
#: baseband and if: the calibration grid's -50 dBm, 10 pulses (an expected 61 dB; errors within
#: 0.02 dB, ``python -m benchmarks.fidelity``); rician: its own benchmark's (71 dB,
#: ``python -m benchmarks.rician``). Beyond it, what a level leaves out (the spectral tails of the
#: passband chain's carrier and sum terms, -60 to -90 dB below the peak) is not known to stay hidden.
VERIFIED_SNR_DB = {"beat": 61.0, "budget": 61.0, "baseband": 61.0, "if": 61.0, "rician": 71.0}
#: beat and budget leave out the direct-detection term; the calibration grid verifies them up to
#: its power over the heterodyne term's plus the expected SNR (-56 + 61 dB at -50 dBm, P_LO 1 mW):
#: the dechirp spreads that term over the window
VERIFIED_DIRECT_DETECTION_DB = 5.0


@functools.lru_cache(maxsize=1)
def _calibrated_config() -> dict:
    from torchladar.compose import compose

    return OmegaConf.to_container(compose(), resolve=True)


def uncovered_options(cfg: Any) -> list[str]:
    """The keys where ``cfg`` leaves the calibration grid's configuration (not a swept or a free key)."""
    ref = _calibrated_config()
    if OmegaConf.is_config(cfg):
        mine = OmegaConf.to_container(cfg, resolve=True)
    elif dataclasses.is_dataclass(cfg):  # read once (torchladar.config.read_once)
        mine = dataclasses.asdict(cfg)
    else:  # a namespace of groups (torchladar.differentiable)
        mine = {g: dict(vars(cfg)[g].__dict__) if hasattr(vars(cfg)[g], "__dict__") else {} for g in vars(cfg)}
    out = []
    for group, free in FREE_KEYS.items():
        if free is None:
            continue
        for key, value in (mine.get(group) or {}).items():
            if key not in free and ref.get(group, {}).get(key) != value:
                out.append(f"{group}.{key}")
    inert = {f"{g}.{k}" for g, k, needs in INERT_UNLESS if _switch_off(mine, g, needs)}
    if (mine.get("system") or {}).get("if_offset_hz") != 0:  # heterodyne: the homodyne band-pass is inert
        inert |= {f"system.{k}" for k in HOMODYNE_ONLY}
    if (mine.get("system") or {}).get("waveform", "chirped_am") != "fmcw":
        inert.add("system.sweep")  # the thesis's chirp pulses: no sweep shape
    if (mine.get("system") or {}).get("receiver_modes", 1) == 1:
        inert.add("system.mode_combining")  # one mode: single_lo and incoherent are the same receiver
    return [k for k in out if k not in inert]


def _switch_off(mine: dict, group: str, switch: str) -> bool:
    value = (mine.get(group) or {}).get(switch, False)
    only = _ONLY_ON.get((group, switch))
    return value not in only if only is not None else value in _OFF


def bracket(rows: list[dict], cnr: float) -> tuple[float, float] | None:
    """The two calibrated CNRs that bracket ``cnr`` (equal on a calibrated point); None outside."""
    points = sorted({r["cnr_db"] for r in rows})
    if not points or not points[0] - 1e-6 <= cnr <= points[-1] + 1e-6:
        return None
    return max(p for p in points if p <= cnr + 1e-6), min(p for p in points if p >= cnr - 1e-6)


def bracketed_bound(rows: list[dict], cnr: float) -> tuple[float, str, float] | None:
    """The calibrated error bound ``|error| + 2*sigma`` at ``cnr``: the larger of the two
    calibrated CNRs that bracket it (of each, its worst row), never a point outside the grid;
    with the text saying which, and the largest ``|error|`` there. None outside the calibrated range."""
    pair = bracket(rows, cnr)
    if pair is None:
        return None
    lo, hi = pair
    near = [r for r in rows if r["cnr_db"] in (lo, hi)]
    bound = max(abs(r["snr_error_db"]) + 2 * r["snr_error_sigma_db"] for r in near)
    error = max(abs(r["snr_error_db"]) for r in near)
    return bound, f"calibrated at CNR {lo:.1f} and {hi:.1f} dB", error


def calibrated_error(rows: list[dict], cnr: float) -> dict | None:
    """The calibration at the scene's ``cnr``, for :func:`validity`'s record and warning: the two
    bracketing CNRs (``lo``, ``hi``; equal on a calibrated point) and, of each, the largest measured
    ``|error|`` (``error_lo``, ``error_hi``; None where no row there could be measured); ``error``,
    the two interpolated linearly in CNR at ``cnr`` (None unless both are measured); ``bound``,
    :func:`bracketed_bound`'s (the worse of the two, as auto takes it; None where a row there could not
    be measured: its sigma is the :data:`UNMEASURABLE_SIGMA_DB` placeholder, not an uncertainty); and
    ``unmeasured``, the bracketing CNRs with such a row. Never a point outside the grid: None there."""
    pair = bracket(rows, cnr)
    if pair is None:
        return None
    lo, hi = pair

    def worst(point: float) -> float | None:
        errors = [abs(r["snr_error_db"]) for r in rows
                  if r["cnr_db"] == point and r["snr_error_sigma_db"] < UNMEASURABLE_SIGMA_DB]
        return max(errors) if errors else None

    e_lo, e_hi = worst(lo), worst(hi)
    unmeasured = [p for p in sorted({lo, hi})
                  if any(r["cnr_db"] == p and r["snr_error_sigma_db"] >= UNMEASURABLE_SIGMA_DB for r in rows)]
    error = None
    if e_lo is not None and e_hi is not None:
        t = min(max((cnr - lo) / (hi - lo), 0.0), 1.0) if hi > lo else 0.0
        error = e_lo + t * (e_hi - e_lo)
    bound = None if unmeasured else bracketed_bound(rows, cnr)[0]
    return {"cnr": cnr, "lo": lo, "hi": hi, "error_lo": e_lo, "error_hi": e_hi, "error": error, "bound": bound,
            "unmeasured": unmeasured}


def calibration_text(c: dict) -> str:
    """What the calibration says at the scene (:func:`calibrated_error`), in words: the measured error
    at each bracketing CNR, the interpolated one at the scene's, and the CNRs where it was not measured."""
    def at(point: float, e: float | None) -> str:
        return f"{e:.1f} dB at CNR {point:.1f} dB" if e is not None else f"unmeasured at CNR {point:.1f} dB"

    if c["lo"] == c["hi"]:
        text = f"calibrated at the scene's CNR {c['cnr']:.1f} dB: {at(c['lo'], c['error_lo'])}"
    else:
        text = (f"calibrated {at(c['lo'], c['error_lo'])} and {at(c['hi'], c['error_hi'])}"
                + (f", about {c['error']:.1f} dB interpolated at the scene's {c['cnr']:.1f} dB"
                   if c["error"] is not None else f" (the scene's: {c['cnr']:.1f} dB)"))
    if c["unmeasured"]:
        text += ("; the error could not be measured there for some of the calibrated runs (no significant "
                 f"signal at CNR {' and '.join(f'{p:.1f}' for p in c['unmeasured'])} dB), so its bound is unknown")
    return text


def refuting_error(rows: list[dict], cnrs: list[float], tolerance_db: float) -> str | None:
    """For a level exact by construction, whether its calibration refutes it: a row at a bracketing
    CNR whose error is both significant (``|error| > 2*sigma``) and beyond the tolerance (None: none
    is). An exact level's calibration error is Monte Carlo noise; only a real one vetoes it."""
    for pair in filter(None, (bracket(rows, c) for c in cnrs)):
        for r in rows:
            e, sigma = abs(r["snr_error_db"]), r["snr_error_sigma_db"]
            if r["cnr_db"] in pair and e > max(2 * sigma, tolerance_db):
                return (f"its calibration measured {r['snr_error_db']:+.2f} +- {sigma:.2f} dB at CNR "
                        f"{r['cnr_db']:.1f} dB (beyond {tolerance_db:g} dB)")
    return None


class NoiseFreeReason(str):
    """:func:`noise_free_reason`'s text, told apart by its type: :func:`level_validity` words its
    warning for it on its own (it names its remedy), whatever the wording."""


def noise_free_reason(cfg: Any, level: str, input_power_w: float) -> NoiseFreeReason:
    """Why ``level`` is not exact in a noise-free run (the photodiode's thermal and shot noise and the LO's
    RIN off: no noise floor, its expected output SNR is infinite): what it leaves out is deterministic
    and is then the far bins' floor with the tone's own sidelobes (``docs/conventions.md``: they cap a
    noise-free run's output SNR), and a small range bias. ``sim.exact_mean=true`` gives beat, budget and
    rician the exact chain's window (:mod:`torchladar.levels.exact_mean`)."""
    left_out = "the carrier and sum-frequency terms' spectral tails (60 to 90 dB below the peak)"
    if level in WITHOUT_DIRECT_DETECTION:
        left_out += (f" and the direct-detection term ({direct_detection_db(cfg, input_power_w):.0f} dB re the "
                     "heterodyne term's)")
    elif level == "rician":
        left_out = "the rectifier's harmonics and " + left_out
    elif level == "if":
        left_out = "the stand-in carrier's double-frequency terms' tails (about 81 dB below the peak)"
    return NoiseFreeReason(f"noise-free, {level} leaves out {left_out}, which no noise hides"
                           + ("; sim.exact_mean=true takes the window from the exact chain"
                              if level in LEVELS_WITH_EXACT_MEAN else ""))


def budget_on_rician(cfg: Any, per_trial: bool = False, targets: int = 1) -> str | None:
    """Why the ``budget`` level cannot evaluate the ``rician`` level's expectations for the envelope receiver
    (None: it does, and its closed form is then exact wherever rician is; :mod:`~torchladar.levels.closed_form`).
    Otherwise its closed form is the beat level's, the envelope detector linearised above its threshold."""
    from torchladar.config import ConfigError
    from torchladar.validation import rician_refusals, validate_run

    if cfg.receiver.detector != "envelope":
        return "the I/Q receiver (its closed form is the beat level's, exact for it)"
    why = rician_refusals(cfg) + (["a per-trial scene (its closed form holds one scene's expectations)"]
                                  if per_trial else [])
    if why:
        return "; ".join(why)
    try:
        validate_run(cfg, "rician", targets)  # its mean within sim.max_memory_gb
    except ConfigError as err:
        return str(err)
    return None


def envelope_budget_domain(cfg: Any, powers_w: list[float], per_trial: bool, exact_mean: bool | None,
                           targets: int) -> str | None:
    """:func:`exact_domain` of the envelope receiver's budget: rician's domain (its expectations are what the
    closed form evaluates) and the closed form's own limit with a range window."""
    why = budget_on_rician(cfg, per_trial, targets)
    if why is not None:
        return (f"{why}: its closed form is then the beat level's, the envelope detector linearised above its "
                "threshold, which the calibration covers")
    why = exact_domain("rician", cfg, powers_w, per_trial, exact_mean, targets)
    for p in powers_w if why is None else ():
        why = windowed_budget_reason(cfg, expected_output_snr_db(cfg, p))
        if why is not None:
            break
    return why


def exact_domain(level: str, cfg: Any, powers_w: list[float], per_trial: bool,
                 exact_mean: bool | None = None, targets: int = 1) -> str | None:
    """Why ``level`` is not exact by construction for this configuration (None: it is).

    Each level of :data:`EXACT` models the receiver's signal in the range window exactly, except for
    the spectral tails of the passband chain's carrier and sum terms and, for beat and budget, the
    direct-detection term ``resp*P_in(t)`` (amplitude ``sqrt(P_in/P_LO)/2`` of the heterodyne
    term's). A scene qualifies up to the strength where the level was verified against passband
    (:data:`VERIFIED_SNR_DB`, :data:`VERIFIED_DIRECT_DETECTION_DB`); the options each level refuses
    are refused here too.
    """
    from torchladar.config import ConfigError
    from torchladar.validation import rician_refusals, validate_run

    if level == "rician":
        why = rician_refusals(cfg)
        if why:
            return "; ".join(why)
    try:
        validate_run(cfg, level, targets)
    except ConfigError as err:
        return str(err)
    if level == "budget" and cfg.receiver.detector == "envelope":  # rician's expectations in closed form
        return envelope_budget_domain(cfg, powers_w, per_trial, exact_mean, targets)
    if level == "baseband" and is_homodyne(cfg.system):
        return None  # I + jQ itself: no carrier or IF terms left out, at any strength
    bits = getattr(cfg.receiver, "adc_bits", None)
    if bits is not None and level not in ADC_EXACT:
        return (f"an ADC (receiver.adc_bits = {bits}): {level} adds its quantisation noise as q^2/12, a model; "
                f"only {', '.join(ADC_EXACT)} quantise the samples")
    if level in LEVELS_WITH_EXACT_MEAN and (exact_mean_on(cfg, powers_w, per_trial) if exact_mean is None
                                            else exact_mean):
        return None  # the mean from the exact chain: no strength limit (torchladar/levels/exact_mean.py)
    for p in powers_w:
        snr = expected_output_snr_db(cfg, p)
        if snr == math.inf:  # no noise: no floor to hide what the level leaves out, at any strength
            return noise_free_reason(cfg, level, p)
        if level == "budget" and (why := windowed_budget_reason(cfg, snr)):
            return why
        if snr > VERIFIED_SNR_DB[level]:
            return (f"a strong return (expected output SNR {snr:.0f} dB): {level} is verified against passband up "
                    f"to {VERIFIED_SNR_DB[level]:.0f} dB")
        if level in WITHOUT_DIRECT_DETECTION:
            dd_db = direct_detection_db(cfg, p)  # direct detection / heterodyne, in power (less a balanced pair's CMRR)
            if snr + dd_db > VERIFIED_DIRECT_DETECTION_DB:
                return (f"the direct-detection term (P_in/P_LO = {p / cfg.system.lo_power_w:.2g}), which {level} "
                        "leaves out, is stronger than where it was verified")
    if level == "budget" and incoherent_modes(cfg.system) > 1:
        return (f"{incoherent_modes(cfg.system)} modes combined in power (system.receiver_modes): the closed form's "
                "range error is the single-mode one")
    impairments = getattr(cfg, "impairments", None)
    if level == "budget" and impairments is not None and impairments.target in ("speckle", "mixture"):
        return "a fading target: the closed form's range error assumes a steady tone"
    return None


#: the expected output SNR [dB] from which the closed form's detection probability and range error hold
#: with a range window: there Pd is 1 and outliers are none (the linearised spread was checked against beat
#: at 20 dB, tests/test_windows.py); below, the window's correlated bins matter (hann, the default I/Q
#: scene, expected 14.3 dB, measured 11.4: Pd 0.960 and RMSE 6.7 m against beat's 0.896 and 13.2 m on 4000 trials)
WINDOWED_BUDGET_MIN_SNR_DB = 20.0


def windowed_budget_reason(cfg: Any, snr_db: float) -> str | None:
    """Why the closed form's detection and outliers are not exact with the range window at an expected output
    SNR of ``snr_db`` (None: they are, or there is no window)."""
    window = getattr(cfg.receiver, "window", "rect")
    if window in (None, "rect") or snr_db >= WINDOWED_BUDGET_MIN_SNR_DB:
        return None
    alternative = "rician" if cfg.receiver.detector == "envelope" else "beat"
    return (f"a range window (receiver.window = {window!r}) at an expected output SNR of {snr_db:.1f} dB: the "
            "closed form's detection probability and outliers take the bins' noise as independent, which "
            f"the window correlates (verified from {WINDOWED_BUDGET_MIN_SNR_DB:g} dB up, where neither "
            f"matters; its output SNR holds at any strength); use {alternative}")


def below_threshold_text(fidelity: str, detector: str, rows: list[dict], cnrs_db: list[float]) -> str | None:
    """Why the linearised envelope detector (``beat``, ``budget``) is wrong at CNRs below the
    calibration's lowest (None: it is not below): there the rectifier's signal x noise product
    suppresses the weak signal, so the receiver's output SNR falls 2 dB per dB of CNR where the
    linearised one falls 1 dB, and the error only grows beyond the calibration's largest."""
    if detector != "envelope" or fidelity not in ("beat", "budget") or not rows:
        return None
    lowest = min(r["cnr_db"] for r in rows)
    if min(cnrs_db) >= lowest:
        return None
    measured = [r for r in rows if r["snr_error_sigma_db"] < UNMEASURABLE_SIGMA_DB]
    worst = max(measured, key=lambda r: r["snr_error_db"]) if measured else None
    most = (f" (in the calibration by up to {worst['snr_error_db']:+.0f} dB, at CNR {worst['cnr_db']:.0f} dB)"
            if worst is not None and worst["snr_error_db"] > 0 else "")
    return (f"the envelope detector is below its threshold (photodiode CNR {min(cnrs_db):.1f} dB, under the "
            f"calibration's lowest, {lowest:.1f} dB), where {fidelity} linearises it and overstates the output "
            f"SNR{most}: the rectifier's signal x noise product suppresses the weak signal; sim.fidelity=rician "
            "is exact here (or auto)")


#: auto takes rician for a per-trial scene (:class:`~torchladar.levels.per_scene.PerSceneLevel`) only where its
#: trials hold at least this many pulses per distinct scene: each distinct scene's mean and noise profile cost
#: about as much as 7 pulses of the baseband chain, so that rician is the faster from 8 trials per scene, and
#: 2.4x faster from here (a batch sweep of 8 scenes, one thread: ``python -m benchmarks.per_scene``)
MIN_PULSES_PER_SCENE = 16


def per_scene_cost_note(cfg: Any, scenes: int) -> str | None:
    """Why rician costs more than baseband for a per-trial scene of ``scenes`` distinct scenes (None: it does not)."""
    trials, pulses = int(cfg.sim.trials), int(cfg.sim.pulses)
    if trials * pulses >= MIN_PULSES_PER_SCENE * scenes:
        return None
    return (f"rician: {scenes} distinct scenes in {trials} trials x {pulses} pulses; its mean and noise profile, "
            f"once per distinct scene, pay from {MIN_PULSES_PER_SCENE} pulses per scene")


def cost_note(level: str, cfg: Any, per_trial: bool, targets: int, scenes: int) -> str | None:
    """Why auto passes over ``level`` for a level of the same or lower cost (None: it does not): ``budget``
    for the envelope receiver in rician's domain evaluates rician's own mean and noise profile, at rician's
    cost, where rician gives an ensemble; ``rician`` for a per-trial scene of many distinct scenes
    (:func:`per_scene_cost_note`)."""
    if level == "budget" and cfg.receiver.detector == "envelope" and budget_on_rician(cfg, per_trial, targets) is None:
        return ("budget: for the envelope receiver it evaluates rician's mean and noise profile, at rician's own cost, "
                "so auto runs rician, an ensemble")
    if level == "rician" and per_trial:
        return per_scene_cost_note(cfg, scenes)
    return None


def choose(cfg: Any, input_power_w, calibration: dict | None = None, per_trial: bool = False,
           exact_mean: bool | None = None, targets: int = 1, exclude: tuple[str, ...] = (),
           scenes: int = 1) -> tuple[str, str]:
    """The level ``auto`` runs and why (one sentence): the cheapest level that is exact by
    construction in this scene's domain (:func:`exact_domain`) and not refuted by its own
    calibration (:func:`refuting_error`), or whose calibrated error, bracketed in CNR
    (:func:`bracketed_bound`), is within ``sim.tolerance_db`` for every power of the scene.
    ``passband`` is the reference. ``targets``: the scene's point targets (several: only the levels
    that model them, exact by construction; the calibration has one target). ``exclude``: levels it
    may not pick (a caller that measures noise in the spectra excludes :data:`NOISE_FREE_LEVELS`). ``scenes``:
    the distinct scenes of a per-trial scene (:meth:`~torchladar.scene.Scene.distinct`), for rician's cost
    (:func:`per_scene_cost_note`)."""
    calibration = load_calibration() if calibration is None else calibration
    tol, det = cfg.sim.tolerance_db, cfg.receiver.detector
    powers = sorted({float(p) for p in torch.as_tensor(input_power_w, dtype=torch.float64).detach().reshape(-1)})
    cnrs = [scene_cnr_db(cfg, p) for p in powers]
    uncovered = None  # uncovered_options(cfg), only once a calibrated-only level is reached (it is slow)
    if exact_mean is None:  # the same for every level: once (a Simulator passes its Setup's)
        exact_mean = exact_mean_on(cfg, powers, per_trial)
    notes, skipped = [], ""
    for level in COST_ORDER[:-1]:
        if level in exclude:
            notes.append(f"{level}: excluded by the caller")
            continue
        if level == "rician" and det != "envelope":
            continue  # the I/Q receiver is linear: beat is its fast exact level
        if costly := cost_note(level, cfg, per_trial, targets, scenes):
            notes.append(costly)
            if level == "rician":
                skipped = f"; not rician, which is exact here but costs more ({costly.split(': ', 1)[1]})"
            continue
        rows = [r for r in (calibration or {}).get("entries", []) if r["detector"] == det and r["fidelity"] == level]
        bounds = [bracketed_bound(rows, c) for c in cnrs]
        measured = all(b is not None for b in bounds) and bool(bounds)
        worst = max((b[0] for b in bounds), default=math.inf) if measured else math.inf
        if level in EXACT[det]:
            why = exact_domain(level, cfg, powers, per_trial, exact_mean, targets) or refuting_error(rows, cnrs, tol)
            if why is None:
                return level, (f"{level}: exact by construction for the {det} receiver in this scene's domain"
                               + (f" (and {bounds[0][1]}: measured error {bounds[0][2]:.2f} dB, bound "
                                  f"{worst:.2f} dB)" if measured and worst < UNMEASURABLE_SIGMA_DB else "") + skipped)
            notes.append(f"{level}: {why}")
            continue
        uncovered = uncovered_options(cfg) if uncovered is None else uncovered
        if targets > 1 and not uncovered:
            uncovered = [f"{targets} targets"]
        if uncovered:
            notes.append(f"{level}: not calibrated for {', '.join(uncovered[:3])}")
            continue
        if not measured:
            notes.append(f"{level}: scene CNR {min(cnrs):.1f}..{max(cnrs):.1f} dB outside its calibrated range")
            continue
        if math.isfinite(worst) and worst <= tol:
            return level, (f"{level}: calibrated output-SNR error bound {worst:.2f} dB ({bounds[0][1]}; scene CNR "
                           f"{cnrs[0]:.1f} dB) within sim.tolerance_db = {tol:g} dB; cheaper levels were not")
        notes.append(f"{level}: calibrated error bound {worst:.2f} dB > {tol:g} dB" if worst < UNMEASURABLE_SIGMA_DB
                     else f"{level}: its calibrated error could not be measured at the scene's CNR")
    return "passband", "no cheaper level qualifies (" + "; ".join(notes) + ")"


def resolve_fidelity(cfg: Any, input_power_w, per_trial: bool = False,
                     exact_mean: bool | None = None, targets: int = 1, exclude: tuple[str, ...] = (),
                     scenes: int = 1) -> tuple[str, str]:
    """The level a run uses and why: ``sim.fidelity`` as configured, or ``auto``'s choice
    (:func:`choose`, never one of ``exclude``; an up/down chirp pair needs a simulated level, so
    budget becomes beat)."""
    if cfg.sim.fidelity != "auto":
        return cfg.sim.fidelity, "as configured"
    from torchladar.config import custom_stages

    if custom_stages(cfg):
        return "passband", (f"custom receiver stages {custom_stages(cfg)}: no cheaper level is calibrated "
                            "for them (passband is the reference)")
    fidelity, reason = choose(cfg, input_power_w, per_trial=per_trial, exact_mean=exact_mean, targets=targets,
                              exclude=exclude, scenes=scenes)
    if cfg.system.chirp_direction == "up_down" and fidelity == "budget":
        return "beat", reason + "; beat instead of budget: the closed form has no up/down chirp pair"
    return fidelity, reason


def validity(cfg: Any, fidelity: str, input_power_w, per_trial: bool = False,
             calibration: dict | None = None, exact_mean: bool | None = None, targets: int = 1) -> dict[str, Any]:
    """:func:`level_validity`; for the noise-free runs that an experiment makes internally
    (``experiment.name`` set, every power's expected output SNR infinite: :func:`noise_free`), its text is
    kept as a ``note``, not a ``warning`` (which the run logs): the experiment's own noisy runs say what
    matters, and a noise-free sub-run's caveat is no action for its user."""
    out = level_validity(cfg, fidelity, input_power_w, per_trial, calibration, exact_mean, targets)
    experiment = getattr(getattr(cfg, "experiment", None), "name", "none")
    if "warning" in out and experiment not in (None, "none") and noise_free(cfg, input_power_w):
        out["note"] = out.pop("warning")
    return out


def noise_free(cfg: Any, input_power_w) -> bool:
    """Whether the run has no noise floor (thermal and shot noise and the LO's RIN off): an infinite
    expected output SNR (:func:`expected_output_snr_db`) at every power."""
    powers = {float(p) for p in torch.as_tensor(input_power_w, dtype=torch.float64).detach().reshape(-1)}
    return bool(powers) and all(expected_output_snr_db(cfg, p) == math.inf for p in powers)


def exact_validity(cfg: Any, fidelity: str, powers: list[float], per_trial: bool, exact_mean: bool | None,
                   targets: int, on_rician: bool = False) -> dict[str, Any]:
    """:func:`level_validity` of a level exact by construction somewhere: exact in this scene's domain
    (:func:`exact_domain`), or not, with the warning that says why. ``on_rician``: the budget level on the
    rician level's expectations (:func:`budget_on_rician`)."""
    det = cfg.receiver.detector
    if exact_mean is None and fidelity in LEVELS_WITH_EXACT_MEAN:
        exact_mean = exact_mean_on(cfg, powers, per_trial)
    why = exact_domain(fidelity, cfg, powers, per_trial, exact_mean, targets)
    if why is None and fidelity in ("baseband", "if"):
        return {"exact": True, "model": "sampled chain"}
    if why is None:
        mean = bool(exact_mean) and fidelity in LEVELS_WITH_EXACT_MEAN
        model = (f"{fidelity}: exact by construction for the {det} receiver in this domain"
                 + (" (the rician level's mean and noise profile in closed form)" if on_rician else ""))
        return {"exact": True, "model": model,
                "mean": (f"the exact chain (the {'baseband' if is_homodyne(cfg.system) else 'if'} level, "
                         "noise-free)") if mean else "the level's model"}
    text = (f"is not exact here: {why}" if isinstance(why, NoiseFreeReason)  # brief, its own remedy
            else f"runs outside the domain where it is exact: {why}; compare with sim.fidelity=passband (or auto)")
    return {"exact": False, "model": fidelity, "expected_snr_error_db": None,
            "warning": f"sim.fidelity = {fidelity!r} {text}"}


def level_validity(cfg: Any, fidelity: str, input_power_w, per_trial: bool = False,
                   calibration: dict | None = None, exact_mean: bool | None = None,
                   targets: int = 1) -> dict[str, Any]:
    """How exact the level that runs is for this scene (``simulation.validity``): ``exact`` (by
    construction in its domain, or the reference), ``model``, and for an approximate level its
    calibrated output-SNR error here (:func:`calibrated_error`: ``expected_snr_error_db``, the measured
    errors of the two calibrated CNRs that bracket the scene's interpolated at it; ``snr_error_bound_db``,
    auto's bound, the worse of the two; either None where the calibration could not measure it) and a
    ``warning`` when the bound exceeds ``sim.tolerance_db`` or is unknown (outside the calibration, or not
    measured there)."""
    det, tol = cfg.receiver.detector, cfg.sim.tolerance_db
    powers = sorted({float(p) for p in torch.as_tensor(input_power_w, dtype=torch.float64).detach().reshape(-1)})
    if fidelity == "passband":
        return {"exact": True, "model": "sampled chain (the reference)"}
    on_rician = fidelity == "budget" and det == "envelope" and budget_on_rician(cfg, per_trial, targets) is None
    if fidelity in EXACT[det] or on_rician:  # baseband and if too: verified against passband up to VERIFIED_SNR_DB
        return exact_validity(cfg, fidelity, powers, per_trial, exact_mean, targets, on_rician)
    calibration = load_calibration() if calibration is None else calibration
    rows = [r for r in (calibration or {}).get("entries", []) if r["detector"] == det and r["fidelity"] == fidelity]
    here = [calibrated_error(rows, scene_cnr_db(cfg, p)) for p in powers]
    model = {"beat": "the envelope detector linearised above its threshold" if det == "envelope" else "the beat tone",
             "budget": "the beat level's model in closed form", "rician": "rician"}.get(fidelity, fidelity)
    uncovered = uncovered_options(cfg)
    below = None if uncovered else below_threshold_text(fidelity, det, rows, [scene_cnr_db(cfg, p) for p in powers])
    if below or uncovered or not all(here):
        what = (f"options {', '.join(uncovered[:3])} are not calibrated" if uncovered
                else "the scene's CNR is outside the calibrated range")
        return {"exact": False, "model": model, "expected_snr_error_db": None,
                "warning": f"sim.fidelity = {fidelity!r} ({model}) " + (f"is invalid here: {below}" if below else
                           f"may be wrong here and its error is unknown: {what}; compare with sim.fidelity=passband "
                           "(or auto)")}
    # the scene's power with the worst calibration (an unknown bound first, then the largest)
    c = max(here, key=lambda c: (c["bound"] is None, math.inf if c["bound"] is None else c["bound"],
                                 c["error"] or 0.0))
    errors = [c["error"] for c in here]
    bounds = [c["bound"] for c in here]
    error = None if None in errors else max(errors)
    worst = None if None in bounds else max(bounds)
    out = {"exact": False, "model": model, "expected_snr_error_db": error, "snr_error_bound_db": worst}
    if worst is None:
        out["warning"] = (f"sim.fidelity = {fidelity!r} ({model}) may be outside its validity here: its output-SNR "
                          f"error against passband was {calibration_text(c)}; compare with sim.fidelity=passband (or auto)")
    elif worst > tol:
        out["warning"] = (f"sim.fidelity = {fidelity!r} ({model}) is outside its validity here: its output-SNR error "
                          f"against passband was {calibration_text(c)}; error bound {worst:.1f} dB (the worse "
                          f"calibrated CNR, as auto takes it) > sim.tolerance_db = {tol:g} dB")
    return out
