"""Design optimisation with Hydra's Optuna sweeper: the lowest LO power that reaches Pd = 0.9.

    pip install -e ".[optimize]"
    python examples/optimize_lo_power.py [--trials 24] [--seed 0] [--out runs/optimize_lo_power]

The I/Q receiver of the section-5.3 system sees a -100 dBm return over 10 coherently integrated
pulses; its detection probability grows with the LO power (the heterodyne gain lifts the signal
above the thermal noise until shot noise takes over). The smallest LO power with Pd >= 0.9 is
found two ways:

* **Optuna.** A multirun of the application with ``hydra/sweeper=optuna`` (TPE) over
  ``system.lo_power_w`` on a log scale, each job returning ``|Pd - 0.9|``
  (``sim.objective=detection_probability sim.objective_target=0.9``, :mod:`torchladar.objective`),
  at the closed-form level (``sim.fidelity=budget``: Marcum-Q Pd, deterministic and cheap).
* **The reference.** The root of ``Pd(P_LO) = 0.9`` of the same closed form, by Brent's method
  (``scipy.optimize.brentq``) in-process.

It writes the figure ``optimize_lo_power.png`` (every trial's Pd against its LO power, the
closed-form curve, both optima) and ``optimize_lo_power.json`` into ``--out`` (``--figure`` also
copies both, e.g. to docs/figures/optimize_lo_power.png), and prints both optima and their ratio.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
from pathlib import Path

#: the scene: the I/Q receiver, -100 dBm, 10 pulses, at the closed-form level
SCENE = ["system=thesis_simulation", "receiver.detector=iq", "sim.fidelity=budget", "scene.input_power_dbm=-100",
         "sim.pulses=10", "sim.plots=false"]
TARGET_PD = 0.9
LO_RANGE_W = (1e-5, 3e-2)


def closed_form_pd(lo_power_w: float) -> float:
    """The budget level's Pd of :data:`SCENE` at the LO power ``lo_power_w``."""
    from torchladar.compose import compose
    from torchladar.simulator import Simulator

    cfg = compose(SCENE + [f"system.lo_power_w={lo_power_w!r}"])
    return Simulator.from_config(cfg).run(progress=False).results["detection_probability"]


def reference_optimum_w() -> float:
    """The LO power at which the closed form's Pd is :data:`TARGET_PD` (Brent's method in log power)."""
    from scipy.optimize import brentq

    log_lo = brentq(lambda x: closed_form_pd(10**x) - TARGET_PD, *map(math.log10, LO_RANGE_W), xtol=1e-6)
    return 10**log_lo


def optuna_sweep(out: Path, trials: int, seed: int) -> tuple[float, list[tuple[float, float]]]:
    """Run the Optuna multirun into ``out``; its best LO power and every trial's (LO power, Pd)."""
    import yaml

    cmd = [sys.executable, "-m", "torchladar", "-m", "hydra/sweeper=optuna", f"hydra.sweeper.n_trials={trials}",
           "hydra.sweeper.direction=minimize", f"hydra.sweeper.sampler.seed={seed}",
           f"system.lo_power_w=tag(log, interval({LO_RANGE_W[0]:g}, {LO_RANGE_W[1]:g}))",
           "sim.objective=detection_probability", f"sim.objective_target={TARGET_PD}",
           f"hydra.sweep.dir={out}", *SCENE]
    print(f"Optuna: {trials} trials, each a job of the application (a few seconds each)", flush=True)
    lines = []
    with subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True) as proc:
        for line in proc.stdout:  # Hydra's launcher names each job as it starts: the progress
            lines.append(line)
            if "[HYDRA]" in line and "\t#" in line:
                print("  job " + line.split("\t#", 1)[1].strip(), flush=True)
    if proc.returncode:
        print("".join(lines[-30:]), file=sys.stderr)
        raise subprocess.CalledProcessError(proc.returncode, cmd)
    best = yaml.safe_load((out / "optimization_results.yaml").read_text())["best_params"]["system.lo_power_w"]
    points = []
    for path in sorted(out.glob("*/results.json")):
        res = json.loads(path.read_text())
        points.append((res["config"]["system"]["lo_power_w"], res["simulation"]["detection_probability"]))
    return float(best), points


def figure(points, reference_w: float, found_w: float, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    grid = np.logspace(math.log10(LO_RANGE_W[0]), math.log10(LO_RANGE_W[1]), 30)
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(grid * 1e3, [closed_form_pd(float(p)) for p in grid], color="0.6", lw=1.2, label="closed form Pd")
    lo, pd = zip(*points)
    ax.scatter(np.array(lo) * 1e3, pd, s=18, color="C0", zorder=3, label=f"Optuna trials ({len(points)})")
    ax.axhline(TARGET_PD, color="k", ls=":", lw=1)
    ax.axvline(reference_w * 1e3, color="C3", ls="--", lw=1, label=f"reference optimum {reference_w * 1e3:.3g} mW")
    ax.axvline(found_w * 1e3, color="C0", ls="-", lw=1, label=f"Optuna's best {found_w * 1e3:.3g} mW")
    ax.set_xscale("log")
    ax.set_ylim(0, 1)
    ax.set_xlabel("LO power [mW]")
    ax.set_ylabel("detection probability")
    ax.set_title(f"lowest LO power for Pd = {TARGET_PD}: I/Q receiver, -100 dBm, 10 pulses (closed form)",
                 fontsize=10)
    ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trials", type=int, default=24)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("runs/optimize_lo_power"))
    ap.add_argument("--figure", type=Path, default=None, help="also copy the figure here (and the JSON beside it)")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    found, points = optuna_sweep(args.out / "sweep", args.trials, args.seed)
    reference = reference_optimum_w()
    summary = {"target_pd": TARGET_PD, "trials": args.trials, "seed": args.seed, "optuna_lo_power_w": found,
               "reference_lo_power_w": reference, "ratio": found / reference,
               "optuna_pd": closed_form_pd(found), "scene": SCENE}
    (args.out / "optimize_lo_power.json").write_text(json.dumps(summary, indent=2))
    figure(points, reference, found, args.out / "optimize_lo_power.png")
    if args.figure is not None:
        args.figure.write_bytes((args.out / "optimize_lo_power.png").read_bytes())
        args.figure.with_suffix(".json").write_text(json.dumps(summary, indent=2))
    print(f"Optuna ({args.trials} trials): {found * 1e3:.4g} mW (Pd {summary['optuna_pd']:.3f}); "
          f"reference (brentq): {reference * 1e3:.4g} mW; ratio {found / reference:.3f}")
    return summary


if __name__ == "__main__":
    main()
