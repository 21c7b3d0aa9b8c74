"""The text a run prints: its plan before it starts and its report when it ends."""

from __future__ import annotations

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


def report_text(r: dict[str, Any], budget=None) -> str:
    """The run's ``simulation`` results ``r`` as the short report it prints (beside the link
    budget's figures, when given)."""
    snr = r["output_snr_db"]
    lo, hi = r["output_snr_db_ci95"]
    fmt = lambda v: "  -  " if v is None else f"{v:.2f}"  # noqa: E731
    snr_txt = (f"{snr:.2f} dB (95 % CI {fmt(lo)} .. {fmt(hi)} dB)" if snr is not None
               else f"no measurable signal (S <= N; linear {r['output_snr']:.3g})")
    lines = [f"simulation ({r['fidelity']}, {r['detector']} receiver, {r['trials']} trials x "
             f"{r['pulses']} pulses, {r['dtype']} on {r['device']}):",
             f"  input power            {r['input_power_dbm']:.2f} dBm",
             f"  output SNR             {snr_txt}"]
    if budget is not None:
        lines += [f"  budget, thesis method  {budget.snr_final_db:.2f} dB  (SNR_coh + 10log(B*T) + 10log(N))",
                  f"  budget, stretch rcvr   {budget.snr_stretch_db:.2f} dB  (linear receiver, bin-centred target)"]
    lines += [f"  detection probability  {r['detection_probability']:.3f} (threshold -ln(Pfa), Pfa = {r['detection_pfa']:g})",
              f"  range RMSE / bias      {r['range_rmse_m']:.4g} m / {r['range_bias_m']:+.4g} m "
              f"(resolution {r['range_resolution_m']:.4g} m)"]
    if budget is not None:
        lines.append(f"  budget range accuracy  {budget.range_accuracy_m:.4g} m (eq. 3-1)")
    lines.append(f"  run time               {r['runtime_s']:.3f} s")
    warning = (r.get("validity") or {}).get("warning")
    if warning:
        lines.append(f"  validity               WARNING: {warning}")
    return "\n".join(lines)
