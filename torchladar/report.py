"""The text a run prints: its plan before it starts and its report when it ends."""

from __future__ import annotations

import math
from typing import Any


def plan_text(fidelity: str, reason: str, trials: int, chunk: tuple[int, int], pulses: int, device,
              rows: list[dict[str, Any]], estimates: list[str] = ()) -> str:
    """The plan: the level and why, the chunking, one line per stage (:meth:`Level.plan`), and
    the estimated memory and run time (``estimates``: :meth:`~torchladar.resources.Resources.lines`).

    ``chunk``: ``(trials, pulses)`` per chunk; ``pulses``: the largest chirp direction's pulses.
    """
    chunks = -(-trials // chunk[0])
    split = "" if chunk[1] >= pulses else f", each trial's pulses in chunks of <= {chunk[1]}"
    lines = [f"plan: fidelity {fidelity} ({reason}); {trials} trials in {chunks} chunk(s) of <= {chunk[0]}{split}; "
             f"device {device}"]
    for r in rows:
        rate = f"{r['rate_hz'] / 1e9:8.4f} GS/s" if r["rate_hz"] else " " * 13
        lines.append(f"  {r['stage']:<16} {r['domain']:<8} {rate}  {str(r['shape']):<18} {r['dtype']:<8} {r['note']}")
    return "\n".join(lines + list(estimates))


#: the envelope detector's threshold region in photodiode CNR [dB]: below it the rectifier turns
#: the signal into a signal x noise product and the output SNR falls about 2 dB per dB of input
#: power; above it the detector is nearly linear (docs/receivers.md)
RECTIFIER_THRESHOLD_CNR_DB = (0.0, 10.0)
#: the range estimate's threshold in output SNR [dB]: below it the peak search often takes a noise
#: bin for the target (docs/conventions.md, "Range estimators"; docs/reproduction.md: 12.6 to 14.3 dB)
ESTIMATION_THRESHOLD_SNR_DB = (12.0, 15.0)
NOISE_NAMES = {"thermal": "thermal", "lo_shot": "LO shot", "signal_dark_shot": "signal and dark-current shot",
               "rf_amplifier": "RF amplifier", "lo_rin": "LO intensity (RIN)"}


def _signed(v: float) -> str:
    return f"{v:+g}" if v else "0"


def _pulses(n: int) -> str:
    return f"{n} pulse" + ("" if n == 1 else "s")


def _ci_text(lo: float | None, hi: float | None) -> str:
    if hi is None:
        return "95 % CI undefined"
    return f"95 % CI < {hi:.2f} dB" if lo is None else f"95 % CI {lo:.2f} .. {hi:.2f} dB"


def regime(r: dict[str, Any]) -> tuple[str, str]:
    """Where the run sits against its receiver's threshold: ``below``, ``near`` or ``above``, and
    the reason. The envelope receiver by its photodiode CNR against the rectifier's threshold
    region (:data:`RECTIFIER_THRESHOLD_CNR_DB`), the linear I/Q receiver by its output SNR against
    the range estimate's threshold (:data:`ESTIMATION_THRESHOLD_SNR_DB`)."""
    if r["detector"] == "envelope":
        lo, hi = RECTIFIER_THRESHOLD_CNR_DB
        cnr = r.get("photodiode_cnr_db")
        if cnr is None:
            where = "above" if not r["noise_psd_a2_hz"] else "below"
            return where, f"{where} the envelope detector's threshold: " + (
                "no receiver noise" if where == "above" else "no signal at the photodiode")
        where = "below" if cnr < lo else "near" if cnr < hi else "above"
        return where, (f"{where} the envelope detector's threshold: photodiode CNR {cnr:.1f} dB "
                       f"(threshold region {_signed(lo)} to {_signed(hi)} dB)")
    lo, hi = ESTIMATION_THRESHOLD_SNR_DB
    snr = r["output_snr_db"]
    where = "below" if snr is None or snr < lo else "near" if snr < hi else "above"
    value = "not measurable" if snr is None else f"{snr:.1f} dB"
    return where, f"{where} the range estimate's threshold: output SNR {value} (threshold {lo:g} to {hi:g} dB)"


def limits_text(r: dict[str, Any], where: str) -> str:
    """What limits the run: the threshold it is below or near, the noise source that dominates the
    photodiode's noise PSD (with the others' shares), and the pulses integrated."""
    parts = [] if where == "above" else [
        "the detector's threshold" if r["detector"] == "envelope" else "the range estimate's threshold"]
    terms = r.get("noise_psd_terms_a2_hz") or {}
    total = sum(terms.values())
    if total > 0:
        ranked = sorted(((v / total, NOISE_NAMES.get(k, k)) for k, v in terms.items() if v > 0), reverse=True)
        rest = ", ".join(f"{name} {100 * f:.0f} %" for f, name in ranked[1:] if f >= 0.005)
        parts.append(f"{ranked[0][1]} noise ({100 * ranked[0][0]:.0f} %" + (f"; {rest})" if rest else ")"))
    else:
        parts.append("no receiver noise (the tone's own sidelobes set the floor)")
    parts.append(f"{_pulses(r['pulses'])}, {r.get('integration', 'coherent')} integration")
    return "; ".join(parts)


def remedy_text(r: dict[str, Any], where: str, budget=None) -> str | None:
    """What would lift the run to (or past) the threshold, from the run's and the budget's own
    numbers: the I/Q receiver's output SNR by the budget (envelope), the input power that brings
    the CNR to the threshold region (envelope) or the output SNR to the range estimate's threshold
    (I/Q, linear in the input power), and the pulses that would (coherent integration: the output
    SNR grows as the pulse count). None when the output SNR is above that threshold already."""
    target = ESTIMATION_THRESHOLD_SNR_DB[1]
    snr, out = r["output_snr_db"], []
    if snr is not None and snr >= target:
        return None
    if r["detector"] == "envelope" and where != "above":
        if budget is not None:
            out.append(f"the I/Q receiver: up to {budget.snr_stretch_db:.1f} dB here (budget, stretch receiver)")
        cnr = r.get("photodiode_cnr_db")
        if cnr is not None:
            edge = RECTIFIER_THRESHOLD_CNR_DB[0 if where == "below" else 1]
            out.append(f"+{edge - cnr:.1f} dB input power for CNR {_signed(edge)} dB")
    elif r["detector"] == "iq" and snr is not None:
        out.append(f"+{target - snr:.1f} dB input power for {target:g} dB")
    if snr is not None and r.get("integration", "coherent") == "coherent":
        gain = 10 ** ((target - snr) / 10)
        out.append(f"about {math.ceil(r['pulses'] * gain)} pulses (x{gain:.3g}) for {target:g} dB")
    return "; ".join(out) or None


def report_text(r: dict[str, Any], budget=None) -> str:
    """The run's ``simulation`` results ``r`` as the short report it prints (beside the link
    budget's figures, when given): the figures of merit, where the run sits against its
    receiver's threshold (:func:`regime`), what limits it (:func:`limits_text`) and what would
    change that (:func:`remedy_text`)."""
    snr = r["output_snr_db"]
    ci = _ci_text(*r["output_snr_db_ci95"])
    snr_txt = (f"{snr:.2f} dB ({ci})" if snr is not None
               else f"no measurable signal (S <= N; linear {r['output_snr']:.3g}; {ci})" if r["output_snr"] is not None
               else "not measurable: no power in the bins away from the target (an ADC whose step exceeds every "
                    "sample reads only zeros: raise receiver.adc_bits or lower receiver.adc_full_scale_a)")
    lines = [f"simulation ({r['fidelity']}, {r['detector']} receiver, {r['trials']} trials x "
             f"{r['pulses']} pulses, {r['dtype']} on {r['device']}):",
             f"  input power            {r['input_power_dbm']:.2f} dBm",
             f"  output SNR             {snr_txt}"]
    if budget is not None:
        lines += [f"  budget, thesis method  {budget.snr_final_db:.2f} dB  (SNR_coh + 10log(B*T) + 10log(N))",
                  f"  budget, stretch rcvr   {budget.snr_stretch_db:.2f} dB  (linear receiver, bin-centred target)"]
    thr = r.get("detection_threshold", -math.log(r["detection_pfa"]))
    lines += [f"  detection probability  {r['detection_probability']:.3f} (threshold {thr:.3g} x the noise level, "
              f"Pfa = {r['detection_pfa']:g})",
              f"  range RMSE / bias      {_metres(r['range_rmse_m'])} / {_metres(r['range_bias_m'], '+')} "
              f"(resolution {r['range_resolution_m']:.4g} m)"]
    if "cfar_detection_probability" in r:
        lines.append(f"  CFAR                   Pd {r['cfar_detection_probability']:.3f}, false alarms "
                     f"{r['cfar_false_alarm_rate']:.3g} per cell (design {r['cfar_design_pfa']:g}), "
                     f"{r['cfar_detections_per_trial']:.3g} detections per trial")
    if budget is not None:
        lines.append(f"  budget range accuracy  {budget.range_accuracy_m:.4g} m (eq. 3-1)")
    if "noise_psd_terms_a2_hz" in r:
        where, why = regime(r)
        lines += [f"  regime                 {why}", f"  limited by             {limits_text(r, where)}"]
        remedy = remedy_text(r, where, budget)
        if remedy:
            lines.append(f"  would change it        {remedy}")
    lines.append(f"  run time               {r['runtime_s']:.3f} s")
    warning = (r.get("validity") or {}).get("warning")
    if warning:
        lines.append(f"  validity               WARNING: {warning}")
    return "\n".join(lines)


def _metres(value: float | None, sign: str = "") -> str:
    """A range figure [m], or why there is none (the closed form cannot always propagate the
    estimator's spread: ``range_rmse_m`` null)."""
    return "n/a (not in closed form)" if value is None else f"{value:{sign}.4g} m"
