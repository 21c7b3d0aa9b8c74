"""The benchmark's targets and whether this run reached them (recomputed by ``--render``)."""

from __future__ import annotations

import math

from benchmarks.fidelity.errors import fmt_err
from benchmarks.fidelity.plan import Plan
from benchmarks.fidelity.report import g
from benchmarks.fidelity.timing import tkey


def targets(res: dict, plan: Plan) -> list[dict]:
    """One row per target: ``target``, ``reached`` (True, False or None: not resolved / n/a),
    ``value`` (what was measured), ``limit`` (what limits it) and ``measured``."""
    tim, pts = res["timing"], res["grid"]
    P_ref = max(plan.pulses)
    out = baseline_targets(tim, plan, P_ref)
    out += [floor_target(tim, th, P_ref) for th in plan.threads]
    out += [baseband_target(pts), beat_target(pts)]
    if res.get("auto"):
        out.append(auto_target(res["auto"]))
    out.append(linearity_target(res["scaling"]))
    return out


def th_txt(th):
    return f"{th} thread{'s' if th > 1 else ''}"


def baseline_targets(tim: dict, plan: Plan, P_ref: int) -> list[dict]:
    """passband, baseband and beat (envelope, float32) against the NumPy float64 baseline."""
    out = []
    base = tim.get("baseline")
    for level, goal in (("passband", 20.0), ("baseband", 200.0), ("beat", 5000.0)):
        name = f"{level} float32 >= {goal:g}x faster per pulse than the NumPy float64 baseline"
        if base is None:
            out.append({"target": name, "reached": None, "value": "baseline not available"})
            continue
        vals, per_th = [], {}
        for th in plan.threads:
            s = tim[tkey(th, "envelope", P_ref, level)]
            fl = tim.get(tkey(th, "envelope", P_ref, level, kind="floor"))
            per_th[th] = {"ratio_median": s["vs_baseline_median"], "ratio_min": s["vs_baseline_min"],
                          "floor_ratio": base["median_s"] / fl["median_s"] if fl else None}
            vals.append(f"{s['vs_baseline_median']:.0f}x at {th_txt(th)} (min {s['vs_baseline_min']:.0f}x)")
        s = tim[tkey(plan.threads[0], "envelope", P_ref, level)]
        best = max(v["ratio_median"] for v in per_th.values())
        fl = [f"{v['floor_ratio']:.0f}x ({th_txt(th)})" for th, v in per_th.items() if v["floor_ratio"]]
        out.append({"target": name, "reached": best >= goal,
                    "value": "; ".join(vals) + f" (envelope, {s['trials']} trials x {s['pulses']} pulses; median)",
                    "limit": ("its floor (RNG + unavoidable FFTs) alone is " + ", ".join(fl) + " faster than the baseline")
                    if fl else "", "measured": per_th})
    return out


def floor_target(tim: dict, th: int, P_ref: int) -> dict:
    """Each level's time within 2x of its floor (float32, ``th`` threads)."""
    worst = []
    for key, s in tim.items():
        if s["kind"] == "level" and s["dtype"] == "float32" and s["threads"] == th and "over_floor_median" in s:
            worst.append((s["over_floor_median"], f"{s['detector']}/{s['pulses']}/{s['level']}",
                          s.get("over_floor_streams_median")))
    worst.sort(reverse=True)
    return {"target": f"each level within 2x of its floor (float32, {th_txt(th)})",
            "reached": all(w[0] <= 2 for w in worst), "limit": "; ".join(floor_limits(tim, th, P_ref)),
            "value": "; ".join(f"{k}: {r:.1f}x" + (f" ({rs:.1f}x over the per-trial-stream floor)" if rs else "")
                               for r, k, rs in worst),
            "measured": {k: r for r, k, _ in worst}}


def floor_limits(tim: dict, th: int, P_ref: int) -> list[str]:
    """What keeps the beat, passband iq, and passband/if/baseband envelope runs above their floors."""
    lim = []
    b = tim.get(tkey(th, "envelope", P_ref, "beat"))
    bf = tim.get(tkey(th, "envelope", P_ref, "beat", kind="floor"))
    bs = tim.get(tkey(th, "envelope", P_ref, "beat", kind="floor_streams"))
    if b and bf and bs and b.get("run_only_median_s"):
        lim.append(f"beat: the once-per-run work (building the simulator, the deterministic tone computed at the "
                   f"dechirp rate, 80 000 float64 samples, and the figures of merit): without building, the run "
                   f"is {b['run_only_median_s'] / bf['median_s']:.1f}x the floor instead of "
                   f"{b['median_s'] / bf['median_s']:.1f}x; and the per-trial generators "
                   f"(`randn_per_trial` seeds one generator per trial: {bs['median_s'] / bf['median_s']:.1f}x the "
                   "bare RNG floor)")
    r = tim.get(tkey(th, "envelope", P_ref, "rician"))
    rf = tim.get(tkey(th, "envelope", P_ref, "rician", kind="floor"))
    if r and rf and r.get("run_only_median_s"):
        lim.append(f"rician: beat's draw plus its once-per-scene work (the exact Rician mean through the baseband "
                   "receiver's stages at 1.25 GS/s, and the noise profile: the closed form, or a pilot of baseband "
                   f"pulses{r.get('pilot_note', '')}): without building, the run is "
                   f"{r['run_only_median_s'] / rf['median_s']:.1f}x the floor instead of {r['median_s'] / rf['median_s']:.1f}x")
    q = tim.get(tkey(th, "iq", P_ref, "passband"))
    if q and "over_floor_median" in q:
        lim.append(f"passband iq ({q['over_floor_median']:.1f}x): its plan has no 400 000-point FFT, but per pulse "
                   "it still clones, fills and slices 200 001-bin spectra at 10 GS/s (memory traffic, not FFTs)")
    e = tim.get(tkey(th, "envelope", P_ref, "passband"))
    bb = tim.get(tkey(th, "envelope", P_ref, "baseband"))
    if e and bb and "over_floor_median" in e:
        lim.append(f"passband/if envelope ({e['over_floor_median']:.1f}x) and baseband "
                   f"({bb['over_floor_median']:.1f}x): elementwise passes over the full-rate arrays (spectrum "
                   "copies, mixer, band masks, rectifier, dechirp) cost as much as the FFTs")
    return lim


def baseband_target(pts: list[dict]) -> dict:
    """baseband (envelope) within 0.3 dB of passband wherever passband's SNR > 3 dB."""
    bad, checked = [], []
    for pt in pts:
        if pt["detector"] != "envelope":
            continue
        pb = pt["levels"]["passband"]["output_snr_db"]
        if pb is None or pb <= 3:
            continue
        c = pt["levels"]["baseband"]["vs_passband"]
        checked.append((pt["input_power_dbm"], pt["pulses"], c["snr_error_db"], c["snr_error_sigma_db"]))
        if c["snr_error_db"] is None or abs(c["snr_error_db"]) > 0.3:
            bad.append(checked[-1])
    # missed where the error is resolved beyond 0.3 dB; unresolved where |error| > 0.3 dB but within 2 sigma of it
    resolved_bad = [b for b in bad if b[2] is None or abs(b[2]) - 2 * b[3] > 0.3]
    return {"target": "baseband envelope output SNR within 0.3 dB of passband wherever passband SNR > 3 dB",
            "reached": (not bad and bool(checked)) if not bad or resolved_bad else None,
            "value": "; ".join(f"{p:g} dBm x {P}: {fmt_err({'snr_error_db': e, 'snr_error_sigma_db': s})} dB"
                               for p, P, e, s in checked),
            "limit": (("outside 0.3 dB: " if resolved_bad else "not resolved (|error| > 0.3 dB but within 2 sigma "
                       "of it, MC-limited): ") + ", ".join(f"{p:g} dBm x {P}" for p, P, _, _ in bad)) if bad else "",
            "measured": checked}


def beat_target(pts: list[dict]) -> dict:
    """beat (iq) within Monte Carlo uncertainty of passband: SNR, range RMSE and Pd."""
    iq = []
    for pt in pts:
        if pt["detector"] != "iq":
            continue
        c = pt["levels"]["beat"]["vs_passband"]
        iq.append((pt["input_power_dbm"], pt["pulses"], c))

    def z(x, s):
        return abs(x) / s if x is not None and s else (0.0 if x == 0 or x is None else math.inf)

    zs = []
    for p, P, c in iq:
        rr = None if c["range_rmse_ratio"] is None else c["range_rmse_ratio"] - 1
        for name, x, sg in (("SNR", c["snr_error_db"], c["snr_error_sigma_db"]), ("RMSE", rr, c["range_rmse_ratio_sigma"]),
                            ("Pd", c["pd_diff"], c["pd_diff_sigma"])):
            if x is not None:
                zs.append((p, P, name, z(x, sg)))
    over2 = [q for q in zs if q[3] > 2]
    fails = [q for q in zs if q[3] > 3]
    return {"target": "beat exact within MC uncertainty for iq (SNR, range RMSE, Pd): no comparison beyond 3 "
                      "sigma, and those beyond 2 sigma as many as chance gives",
            "reached": not fails and len(over2) <= 0.0455 * len(zs) + 2 * math.sqrt(0.0455 * len(zs)) and bool(iq),
            "count_beyond_2sigma": len(over2), "comparisons": len(zs),
            "value": "; ".join(f"{p:g} dBm x {P}: SNR {fmt_err(c)} dB, RMSE ratio "
                               f"{g(c['range_rmse_ratio'], '{:.3f}')} +- {g(c['range_rmse_ratio_sigma'], '{:.3f}')}, "
                               f"Pd {c['pd_diff']:+.3f} +- {c['pd_diff_sigma']:.3f}" for p, P, c in iq),
            "limit": f"{len(over2)} of {len(zs)} comparisons beyond 2 sigma (chance: {0.0455 * len(zs):.1f})"
                     + ("; " + ", ".join(f"{p:g} dBm x {P} {n} ({zz:.1f} sigma)" for p, P, n, zz in over2) if over2 else "")}


def auto_error_verdict(a: dict) -> tuple[bool | None, str]:
    """Whether auto's error on the default scene is within ``sim.tolerance_db`` (None: not resolved),
    and the text: from the check on the grid's ensembles (``accuracy``) where the run has one; the
    default run's own 8 trials cannot resolve it."""
    tol = a["tolerance_db"]
    if a.get("identical_spectrum"):
        return True, "error +0.00 dB (auto ran passband itself: the same spectra)"
    acc = a.get("accuracy")
    if not acc:  # a run before the check: the default run's own difference
        within = a["error_db"] is not None and abs(a["error_db"]) <= tol
        return within, "error " + ("n/a" if a["error_db"] is None else f"{a['error_db']:+.2f} dB") + f" ({a['error_note']})"
    c, lin = acc["vs_passband"], acc["vs_passband"]["linear_snr"]
    ens = (f"{acc['trials']['level']} trials of {acc['level']} against {acc['trials']['passband']} of passband, "
           f"{acc['pulses']} pulses")
    lin_txt = (f"linear output SNR {lin['level']:+.4f} against {lin['passband']:+.4f}, difference "
               f"{lin['difference']:+.4f} +- {lin['sigma']:.4f}" + (" *(MC)*" if lin["within_mc"] else ""))
    if acc["measurable"]:
        e, sg = c["snr_error_db"], c["snr_error_sigma_db"]
        verdict = True if abs(e) <= tol else (False if abs(e) - 2 * sg > tol else None)
        return verdict, f"error {fmt_err(c)} dB ({ens}; {lin_txt})"
    exact = (a.get("validity") or {}).get("exact")
    return None, (f"error in dB not measurable: no significant signal in "
                  f"{'passband' if (acc['signal_significance']['passband'] or 0) <= 2 else acc['level']} at {ens} "
                  f"({lin_txt}); {acc['level']} is " + ("exact by construction here (simulation.validity)"
                                                        if exact else "not exact by construction here"))


def auto_target(a: dict) -> dict:
    """auto on the default scene: >= 50x faster than passband, its error within tolerance."""
    sp = "; ".join(f"{v['speedup_median']:.2f}x at {th_txt(v['threads'])}" for v in a["time"].values())
    fast = max(v["speedup_median"] for v in a["time"].values()) >= 50
    within, err = auto_error_verdict(a)
    reached = False if (not fast or within is False) else within
    limit = a["reason"]
    if not fast and a["auto_fidelity"] != "passband":
        t = a["time"][next(iter(a["time"]))]
        per_scene = t["auto"]["median_s"] * a["trials"] * a["pulses"]
        limit += (f"; speed: {a['trials']} x {a['pulses']} pulses are too few to amortise {a['auto_fidelity']}'s "
                  f"once-per-scene work: the whole auto run takes {per_scene * 1e3:.0f} ms (median; the simulator's own "
                  f"runtime_s {a['auto_run_only_s'] * 1e3:.0f} ms, the rest is building it), passband "
                  f"{t['passband']['median_s'] * 1e3:.1f} ms per pulse")
    return {"target": "auto on the default scene >= 50x faster than passband, error within tolerance",
            "reached": reached,
            "value": f"auto ran {a['auto_fidelity']} (CNR {a['cnr_db']:.1f} dB): {sp} (median); {err}",
            "limit": limit + ("" if within is not None else "; error not resolved"), "measured": a["speedup_median"]}


def linearity_target(scaling: dict) -> dict:
    """Time linear in trials x pulses from 16 up (an affine fit; see :func:`benchmarks.fidelity.scaling.linearity`)."""
    lin = scaling["linearity"]
    keys = [k for k in lin if not k.startswith("length")]
    verdicts = [lin[k].get("linear") for k in keys]
    bad_lin = [k for k in keys if lin[k].get("linear") is False]
    pp = {p["x"]: p for p in scaling["curves"].get("pulses/passband", [])}
    lim_lin = ""
    if "pulses/passband" in bad_lin and pp:
        big, mid = max(pp), 64 if 64 in pp else None
        if mid:
            lim_lin = (f"pulses/passband: one trial's pulses are never split (chunks are whole trials), so 1 x {big} "
                       f"pulses runs as one {big}-pulse batch beyond `sim.max_memory_gb` and costs "
                       f"{pp[big]['per_pulse_min_s'] / pp[mid]['per_pulse_min_s']:.2f}x per pulse what 1 x {mid} does "
                       "(memory-bound); the trials curve, chunked, stays linear")
    return {"target": "time linear in trials x pulses from 16 pulses up",
            "reached": None if None in verdicts else all(verdicts), "limit": lim_lin,
            "value": "; ".join(f"{k}: max residual {lin[k]['min_s']['max_rel_residual'] * 100:.0f} % (min), "
                               f"{lin[k]['median_s']['max_rel_residual'] * 100:.0f} % (median)"
                               for k in keys if "min_s" in lin[k])
            + f" ({th_txt(scaling['threads'])}; linear: max relative residual of the affine fit <= 15 %)"}
