"""A batch sweep at the rician level (one mean and noise profile per distinct scene) against baseband.

``python -m benchmarks.per_scene [--repeats 3] [--out docs/benchmarks.md] [--render]``

Grid: input power {-80, -72, -64, -50} dBm x LO power {1e-4, 1e-3} W, the section-5.3 system at
100 m (``system=thesis_simulation``), envelope receiver, 1 pulse: 8 distinct scenes of a per-trial
scene (``torchladar/levels/per_scene.py``), from the noise-only closed form to the exact chain's mean.
For each number of trials per point, the whole run (``Simulator.from_config(...).run()``, the
configuration composed once) at ``rician`` and at ``baseband``, in one process on one torch thread,
best of ``--repeats`` rounds that run the two in turn; rician cold (the per-scene values computed:
``scene_cache.clear()`` first). From them: rician's cost per distinct scene, baseband's per pulse
(``T(N) = F + m*N`` through the smallest and largest ensembles), the ensemble from which rician is the
faster, and its speed-up where ``torchladar.levels.auto.MIN_PULSES_PER_SCENE`` takes it.
Then each point's output SNR from both at the largest ensemble, with its 95 % interval (different
levels, different noise). Writes the section "## Per-trial scenes at the rician level" of
docs/benchmarks.md and benchmarks/results/per_scene.json (``--render``: the section from that file).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import torch

from benchmarks.bench_batch_sweep import replace_section
from benchmarks.machine import machine, machine_line
from torchladar.compose import compose
from torchladar.estimation import output_snr
from torchladar.levels import scene_cache
from torchladar.levels.auto import MIN_PULSES_PER_SCENE
from torchladar.simulator import Simulator
from torchladar.units import dbm_to_watts

POWERS_DBM = [-80.0, -72.0, -64.0, -50.0]
LO_W = [1e-4, 1e-3]
TRIALS_PER_POINT = [2, 8, 32, 128]
BASE = ["system=thesis_simulation", "scene.range_m=100", "scene.gate_m=0.001", "sim.pulses=1", "sim.plots=false",
        "sim.per_trial_file=false"]
HEAD = "## Per-trial scenes at the rician level"
RESULTS = Path("benchmarks/results/per_scene.json")


def points() -> list[tuple[float, float]]:
    return [(p, lo) for p in POWERS_DBM for lo in LO_W]


def simulator(fidelity: str, per_point: int) -> Simulator:
    grid = points()
    power = torch.tensor([float(dbm_to_watts(p)) for p, _ in grid], dtype=torch.float64).repeat_interleave(per_point)
    lo = torch.tensor([lo for _, lo in grid], dtype=torch.float64).repeat_interleave(per_point)
    cfg = compose(BASE + [f"sim.fidelity={fidelity}", f"sim.trials={len(grid) * per_point}"])
    return Simulator.from_config(cfg, input_power_w=power, params={"lo_power_w": lo})


def timed(fidelity: str, per_point: int):
    scene_cache.clear()  # rician cold: every distinct scene's mean and profile computed
    begin = time.perf_counter()
    sim = simulator(fidelity, per_point)
    out = sim.run()
    return time.perf_counter() - begin, (out, sim.truth()[2])


def measure(repeats: int) -> dict:
    torch.set_num_threads(1)
    timed("rician", 2), timed("baseband", 2)  # imports, the first composition
    rows, outs = [], {}
    for n in TRIALS_PER_POINT:
        best = {"rician": math.inf, "baseband": math.inf}
        for _ in range(repeats):
            for fidelity in best:
                seconds, out = timed(fidelity, n)
                best[fidelity] = min(best[fidelity], seconds)
                outs[fidelity] = out
        rows.append({"trials_per_point": n, "pulses": n * len(points()), "rician_s": best["rician"],
                     "baseband_s": best["baseband"], "speedup": best["baseband"] / best["rician"]})
        print(rows[-1], flush=True)
    small, large = rows[0], rows[-1]
    scenes = len(points())
    baseband_per_pulse = (large["baseband_s"] - small["baseband_s"]) / (large["pulses"] - small["pulses"])
    baseband_fixed = small["baseband_s"] - baseband_per_pulse * small["pulses"]
    rician = [x["rician_s"] for x in rows]  # its draws cost microseconds per pulse: the run is its scenes'
    at_min = baseband_fixed + baseband_per_pulse * MIN_PULSES_PER_SCENE * scenes
    faster = [x["trials_per_point"] for x in rows if x["speedup"] > 1]
    agree = []
    n = TRIALS_PER_POINT[-1]
    for i, (p, lo) in enumerate(points()):
        sl = slice(i * n, (i + 1) * n)
        snr = {f: output_snr(out.spectrum[sl], true_index[sl]) for f, (out, true_index) in outs.items()}
        agree.append({"input_power_dbm": p, "lo_power_w": lo, **{f"{f}_snr_db": s["output_snr_db"] for f, s in snr.items()},
                      **{f"{f}_ci95": s["output_snr_db_ci95"] for f, s in snr.items()}})
    validity = outs["rician"][0].results["validity"]
    return {"machine": machine(), "date": time.strftime("%Y-%m-%d"), "repeats": repeats, "rows": rows,
            "distinct_scenes": scenes, "rician_per_scene_s": [min(rician) / scenes, max(rician) / scenes],
            "baseband_per_pulse_s": baseband_per_pulse, "baseband_fixed_s": baseband_fixed,
            "scene_cost_in_baseband_pulses": [min(rician) / scenes / baseband_per_pulse,
                                              max(rician) / scenes / baseband_per_pulse],
            "rician_faster_from_trials_per_point": faster[0] if faster else None,
            "speedup_at_min_pulses_per_scene": at_min / (sum(rician) / len(rician)), "points": agree,
            "noise_profiles": validity.get("noise_profile"), "mean": validity.get("mean")}


def section(r: dict, command: str) -> str:
    f = lambda v: "n/m" if v is None else f"{v:.2f}"  # noqa: E731
    ci = lambda c: f"[{f(c[0])}, {f(c[1])}]"  # noqa: E731
    times = "\n".join(f"| {x['trials_per_point']} | {x['pulses']} | {x['rician_s'] * 1e3:.0f} ms | "
                      f"{x['baseband_s'] * 1e3:.0f} ms | {x['speedup']:.1f}x |" for x in r["rows"])
    snrs = "\n".join(f"| {p['input_power_dbm']:g} | {p['lo_power_w']:g} | {f(p['rician_snr_db'])} {ci(p['rician_ci95'])} | "
                     f"{f(p['baseband_snr_db'])} {ci(p['baseband_ci95'])} |" for p in r["points"])
    n = r["rows"][-1]["trials_per_point"]
    return f"""{HEAD}

Command: `{command}` (measured {r['date']}; {machine_line(r['machine'])}; one torch thread, best of
{r['repeats']}). A batch sweep of {len(r['points'])} distinct scenes (input power x LO power, the
section-5.3 system at 100 m, envelope receiver, 1 pulse) as one per-trial scene: `rician` computes
each distinct scene's mean and noise profile once (`torchladar/levels/per_scene.py`; here
{r['noise_profiles']}; mean: {r['mean'] or "the level's model"}) and draws its trials; `baseband`
runs every trial's pulse. The whole run, rician cold:

| trials per point | pulses | rician | baseband | baseband / rician |
|---|---|---|---|---|
{times}

rician takes {min(x['rician_s'] for x in r['rows']):.2f} to {max(x['rician_s'] for x in r['rows']):.2f} s
at every size here: its draws cost microseconds per pulse, under the timing noise, so the run is its
scenes', {r['rician_per_scene_s'][0] * 1e3:.0f} to {r['rician_per_scene_s'][1] * 1e3:.0f} ms per distinct
scene (the run's set-up included). baseband takes {r['baseband_per_pulse_s'] * 1e3:.1f} ms per pulse
(fitted through the smallest and largest ensembles), so a distinct scene costs rician
{r['scene_cost_in_baseband_pulses'][0]:.1f} to {r['scene_cost_in_baseband_pulses'][1]:.1f} baseband pulses,
and rician is the faster from {r['rician_faster_from_trials_per_point']} trials per point on. `auto` takes
it from {MIN_PULSES_PER_SCENE} pulses per distinct scene (`MIN_PULSES_PER_SCENE`,
`torchladar/levels/auto.py`), where it is {r['speedup_at_min_pulses_per_scene']:.1f}x faster here.
Output SNR of each point at {n} trials per point, with its 95 % interval:

| input power [dBm] | P_LO [W] | rician [dB] | baseband [dB] |
|---|---|---|---|
{snrs}
"""


def main() -> None:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.per_scene", description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", type=Path, default=Path("docs/benchmarks.md"))
    ap.add_argument("--render", action="store_true", help=f"rewrite the section from {RESULTS} without measuring")
    a = ap.parse_args()
    if a.render:
        r = json.loads(RESULTS.read_text())
    else:
        r = measure(a.repeats)
        RESULTS.parent.mkdir(parents=True, exist_ok=True)
        RESULTS.write_text(json.dumps(r, indent=1))
    replace_section(a.out, section(r, f"python -m benchmarks.per_scene --repeats {r['repeats']}"), HEAD)
    print(section(r, "python -m benchmarks.per_scene"))


if __name__ == "__main__":
    main()
