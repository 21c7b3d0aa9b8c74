"""A parameter grid as separate Hydra multirun jobs against the same grid inside one job.

``python -m benchmarks.bench_batch_sweep [--trials 32] [--fidelity baseband] [--out docs/benchmarks.md]``

Grid: LO power {5e-5, 5e-4, 5e-3} W x NEP {2.4e-12, 2.4e-11} W/sqrt(Hz) at -80 dBm, 1 pulse,
envelope receiver. (a) ``python -m torchladar -m system.lo_power_w=... system.nep_w_rthz=...``:
six jobs in one process (Hydra's basic launcher), (b) ``python -m torchladar
experiment=batch_sweep``: one job, one batch. Both as subprocesses, wall-clock time, the same
trials per point; then the output SNR of each point from both, with its 95 % interval.
Writes the section "## Sweeps inside one job" of docs/benchmarks.md and
benchmarks/results/batch_sweep.json.
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks.machine import cpu_model

LO = [5e-5, 5e-4, 5e-3]
NEP = [2.4e-12, 2.4e-11]


def _run(args: list[str]) -> float:
    t = time.perf_counter()
    subprocess.run([sys.executable, "-m", "torchladar", *args], check=True, capture_output=True, text=True)
    return time.perf_counter() - t


def measure(trials: int, fidelity: str) -> dict:
    common = [f"sim.fidelity={fidelity}", "sim.pulses=1", "scene.input_power_dbm=-80", "sim.plots=false"]
    with tempfile.TemporaryDirectory() as tmp:
        sweep = Path(tmp) / "sweep"
        t_multi = _run(["-m", *common, f"sim.trials={trials}", "system.lo_power_w=" + ",".join(map(str, LO)),
                        "system.nep_w_rthz=" + ",".join(map(str, NEP)), f"hydra.sweep.dir={sweep}"])
        jobs = {}
        for res in sweep.glob("*/results.json"):
            r = json.loads(res.read_text())
            key = (r["config"]["system"]["lo_power_w"], r["config"]["system"]["nep_w_rthz"])
            jobs[key] = (r["simulation"]["output_snr_db"], r["simulation"]["output_snr_db_ci95"], r["simulation"]["runtime_s"])
        one = Path(tmp) / "one"
        t_batch = _run(["experiment=batch_sweep", *common, f"experiment.trials_per_point={trials}",
                        "experiment.batch.lo_power_w=[" + ",".join(map(str, LO)) + "]",
                        "experiment.batch.nep_w_rthz=[" + ",".join(map(str, NEP)) + "]", f"hydra.run.dir={one}"])
        b = json.loads((one / "results.json").read_text())["experiment"]
    points = []
    for p in b["points"]:
        m = jobs[(p["lo_power_w"], p["nep_w_rthz"])]
        points.append({"lo_power_w": p["lo_power_w"], "nep_w_rthz": p["nep_w_rthz"], "multirun_snr_db": m[0],
                       "multirun_ci95": m[1], "batched_snr_db": p["output_snr_db"], "batched_ci95": p["output_snr_db_ci95"]})
    return {"trials_per_point": trials, "fidelity": fidelity, "multirun_wall_s": t_multi, "batched_wall_s": t_batch,
            "multirun_sim_s": sum(v[2] for v in jobs.values()), "batched_sim_s": b["runtime_s"], "points": points}


def section(r: dict, command: str) -> str:
    import os

    import torch

    f = lambda v: "n/m" if v is None else f"{v:.2f}"  # noqa: E731
    ci = lambda c: f"[{f(c[0])}, {f(c[1])}]"  # noqa: E731
    rows = "\n".join(f"| {p['lo_power_w']:g} | {p['nep_w_rthz']:g} | {f(p['multirun_snr_db'])} {ci(p['multirun_ci95'])} | "
                     f"{f(p['batched_snr_db'])} {ci(p['batched_ci95'])} |" for p in r["points"])
    return f"""## Sweeps inside one job

Command: `{command}` (machine: {cpu_model()}, {os.cpu_count()} cores, torch {torch.__version__}, {torch.get_num_threads()} threads).
Grid: LO power x NEP, 6 points, {r['trials_per_point']} trials each, 1 pulse, -80 dBm, envelope receiver,
`sim.fidelity={r['fidelity']}`.

| | wall clock (2 subprocesses) | simulation time (runtime_s) |
|---|---|---|
| 6 multirun jobs (`python -m torchladar -m system.lo_power_w=... system.nep_w_rthz=...`) | {r['multirun_wall_s']:.1f} s | {r['multirun_sim_s']:.2f} s |
| one batched job (`python -m torchladar experiment=batch_sweep ...`) | {r['batched_wall_s']:.1f} s | {r['batched_sim_s']:.2f} s |
| ratio | {r['multirun_wall_s'] / r['batched_wall_s']:.1f}x | {r['multirun_sim_s'] / r['batched_sim_s']:.1f}x |

The multirun jobs pay the per-job set-up (composition, link budget, building the chain and its
masks, writing results) six times and run six small batches; the batched job builds once and
runs one batch. The numbers agree within Monte Carlo uncertainty (different trial indices, so
different noise; output SNR with its 95 % interval):

| P_LO [W] | NEP [W/sqrt(Hz)] | multirun output SNR [dB] | batched output SNR [dB] |
|---|---|---|---|
{rows}
"""


def replace_section(doc: Path, text: str, head: str = "## Sweeps inside one job") -> None:
    """``text`` in place of the section ``head`` of ``doc`` (to the next ``## ``), or appended."""
    old = doc.read_text() if doc.exists() else "# Benchmarks\n"
    if head in old:
        start = old.index(head)
        nxt = old.find("\n## ", start + len(head))
        old = old[:start] + text + ("" if nxt < 0 else old[nxt + 1:])
    else:
        old = old.rstrip() + "\n\n" + text
    doc.write_text(old)


def main() -> None:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.bench_batch_sweep", description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=32)
    ap.add_argument("--fidelity", default="baseband")
    ap.add_argument("--out", type=Path, default=Path("docs/benchmarks.md"))
    a = ap.parse_args()
    r = measure(a.trials, a.fidelity)
    Path("benchmarks/results").mkdir(parents=True, exist_ok=True)
    Path("benchmarks/results/batch_sweep.json").write_text(json.dumps(r, indent=1))
    replace_section(a.out, section(r, f"python -m benchmarks.bench_batch_sweep --trials {a.trials} --fidelity {a.fidelity}"))
    print(json.dumps(r, indent=1))


if __name__ == "__main__":
    main()
