"""Reliability figures of a run: kills, a damaged checkpoint, concurrent runs, writes outside.

    python -m tools.reliability [--kills 20] [--runs 10] [--seed 0] [--out reliability.json]

Every run is the application itself (``python -m torchladar``) on a small chunked scene
(:data:`SCENE`: the baseband level, 48 trials in 8 chunks of 6 through a small
``sim.max_memory_gb``), in a fresh directory tree under a temporary root with ``HOME`` and
``TMPDIR`` inside it. The child records the final integrated spectra of every trial (the
``(directions, trials, K)`` array the read-out starts from) beside ``results.json``, so a run is
compared bitwise with the uninterrupted reference: the spectra with ``torch.equal``, every
number of results.json's ``simulation`` block (except run times and chunk counters) and every
value of the per-trial table (``per_trial.parquet``).

1. **Kills.** SIGKILL at ``--kills`` random moments spread over the run: the i-th kill waits for
   ``i*8//kills`` of the 8 chunk files (its checkpoint directory for the first ones), then a
   random part (uniform) of one chunk's compute time; the kills after the 8th chunk land in the
   read-out or the writing of the results. Then the same command again: every rerun must
   complete and equal the reference.
2. **Corruption.** A run killed after two chunks, one chunk file then truncated, emptied or
   overwritten with garbage: the rerun must name it, recompute it and equal the reference.
3. **Concurrency.** ``--runs`` runs started at once in one directory: one runs, the rest refuse
   (exit 2, "in use") or, started after it finished, skip its complete results; the results equal
   the reference, and no refusing run leaves an error.txt.
4. **Writes.** Every file created under the root (HOME and TMPDIR included) lies inside a run
   or sweep directory, and a sweep over ``scene.name=../../../escaped`` stays in its directory.

It prints a summary and writes the figures as JSON (``--out``). It takes about four minutes on
two cores.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

#: the chunked scene every run computes
SCENE = ["sim.fidelity=baseband", "sim.trials=48", "sim.pulses=8", "sim.max_memory_gb=0.15", "sim.plots=false",
         "scene.input_power_dbm=-75"]
#: results.json keys that differ between equal runs (time, how many chunks were loaded, and the
#: per-trial table's path, in each run's own directory: its contents are compared)
VOLATILE = {"runtime_s", "runtime_per_pulse_s", "resumed_chunks", "corrupt_chunks_recomputed", "per_trial_file"}
SPECTRA = "spectra.pt"
#: the chunks of SCENE (48 trials, 6 per chunk within its sim.max_memory_gb)
CHUNKS = 8

#: the child: the application, with the read-out's input saved beside results.json
CHILD = """
import sys, torch
from pathlib import Path
import torchladar.simulator as S
out = Path(sys.argv[1]); orig = S.simulated_outcome
def keep(readout, Y, *a, **k):
    torch.save(Y.clone(), out / "spectra.pt")
    return orig(readout, Y, *a, **k)
S.simulated_outcome = keep
sys.argv = ["torchladar", *sys.argv[2:], f"hydra.run.dir={out}"]
from torchladar.app import main
main()
"""


class Lab:
    """A temporary root with its own HOME and TMPDIR; runs the child there."""

    def __init__(self, root: Path):
        self.root = root
        self.cwd, home, tmp = root / "cwd", root / "home", root / "tmp"
        for d in (self.cwd, home, tmp):
            d.mkdir(parents=True, exist_ok=True)
        self.env = {**os.environ, "HOME": str(home), "TMPDIR": str(tmp), "CI": "1",
                    "PYTHONPATH": os.pathsep.join([str(Path(__file__).resolve().parents[1]),
                                                   os.environ.get("PYTHONPATH", "")])}

    def start(self, run_dir: Path, *extra: str) -> subprocess.Popen:
        return subprocess.Popen([sys.executable, "-c", CHILD, str(run_dir), *SCENE, *extra], cwd=self.cwd,
                                env=self.env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

    def run(self, run_dir: Path, *extra: str) -> tuple[int, str]:
        p = self.start(run_dir, *extra)
        out, err = p.communicate()
        return p.returncode, out + err


def outcome(run_dir: Path) -> tuple[dict, object] | None:
    """The comparable results, the per-trial table and the spectra of a finished run (None if it
    did not finish)."""
    import pyarrow.parquet as pq
    import torch

    try:
        results = json.loads((run_dir / "results.json").read_text())
        spectra = torch.load(run_dir / SPECTRA, weights_only=True)
        table = pq.read_table(run_dir / "per_trial.parquet").to_pydict()
    except (OSError, ValueError, RuntimeError):
        return None
    sim = {k: v for k, v in results["simulation"].items() if k not in VOLATILE}
    return {"simulation": sim, "budget": results["budget"], "complete": results["complete"], "per_trial": table}, spectra


def same(a, b) -> bool:
    import torch

    return a is not None and b is not None and a[0] == b[0] and torch.equal(a[1], b[1])


def reference(lab: Lab) -> tuple[tuple, float]:
    """The uninterrupted run, and its compute time [s]."""
    run_dir = lab.root / "reference"
    rc, text = lab.run(run_dir)
    ref = outcome(run_dir)
    if rc != 0 or ref is None:
        raise SystemExit(f"the reference run failed (exit {rc}):\n{text}")
    return ref, float(json.loads((run_dir / "results.json").read_text())["simulation"]["runtime_s"])


def kill_at(lab: Lab, run_dir: Path, chunks: int, delay: float) -> dict:
    """Start a run, SIGKILL it ``delay`` s after ``chunks`` of its chunk files are on disk (0: after
    its checkpoint directory appears); report how far it got."""
    p = lab.start(run_dir)
    partial = run_dir / "partial"
    while p.poll() is None and not (run_dir / "results.json").exists() and not (
            (partial / "PARTIAL.json").exists() and len(list(partial.glob("chunk_*.pt"))) >= chunks):
        time.sleep(0.002)
    time.sleep(delay)
    finished = p.poll() is not None
    if not finished:
        os.kill(p.pid, signal.SIGKILL)
    p.communicate()
    on_disk = len(list(partial.glob("chunk_*.pt"))) if partial.is_dir() else None
    return {"after_chunks": chunks, "delay_s": round(delay, 4), "finished_before_kill": finished,
            "chunks_on_disk": on_disk}


def _resumed(run_dir: Path) -> int | None:
    try:
        return json.loads((run_dir / "results.json").read_text())["simulation"]["resumed_chunks"]
    except (OSError, ValueError, KeyError):
        return None


def kills(lab: Lab, ref, compute_s: float, n: int, rng: random.Random) -> dict:
    rows = []
    for i in range(n):  # the i-th kill after chunk i*CHUNKS//n, a random part of a chunk's time later
        run_dir = lab.root / f"kill_{i:02d}"
        row = kill_at(lab, run_dir, i * CHUNKS // n, rng.uniform(0.0, compute_s / CHUNKS))
        rc, text = lab.run(run_dir)
        row.update(rerun_exit=rc, equal=same(outcome(run_dir), ref), partial_left=(run_dir / "partial").exists(),
                   rerun_skipped_complete="skipping: complete results exist" in text,
                   rerun_resumed_chunks=_resumed(run_dir), tracebacks="Traceback" in text)
        rows.append(row)
    ok = sum(r["rerun_exit"] == 0 and r["equal"] and not r["partial_left"] for r in rows)
    return {"kills": n, "reruns_complete_and_bitwise_equal": ok, "runs": rows}


def corruption(lab: Lab, ref, compute_s: float) -> dict:
    damages = {"truncated": lambda b: b[: len(b) // 2], "empty": lambda b: b"", "garbage": lambda b: os.urandom(len(b))}
    rows = []
    for name, damage in damages.items():
        run_dir = lab.root / f"corrupt_{name}"
        for _ in range(5):  # kill once two chunks are on disk
            p = lab.start(run_dir)
            while p.poll() is None and len(list((run_dir / "partial").glob("chunk_*.pt"))) < 2:
                time.sleep(0.005)
            if p.poll() is None:
                os.kill(p.pid, signal.SIGKILL)
            p.communicate()
            chunks = sorted((run_dir / "partial").glob("chunk_*.pt"))
            if chunks:
                break
        if not chunks:
            rows.append({"damage": name, "rerun_exit": None, "named": False, "recomputed": None, "equal": False})
            continue
        target = chunks[0]
        target.write_bytes(damage(target.read_bytes()))
        rc, text = lab.run(run_dir)
        results = json.loads((run_dir / "results.json").read_text()) if rc == 0 else {}
        rows.append({"damage": name, "rerun_exit": rc, "named": target.name in text,
                     "recomputed": results.get("simulation", {}).get("corrupt_chunks_recomputed"),
                     "equal": same(outcome(run_dir), ref)})
    ok = sum(r["rerun_exit"] == 0 and r["named"] and r["recomputed"] == 1 and r["equal"] for r in rows)
    return {"damaged": len(rows), "recovered": ok, "runs": rows}


def concurrency(lab: Lab, ref, n: int) -> dict:
    run_dir = lab.root / "concurrent"
    procs = [lab.start(run_dir) for _ in range(n)]
    done = [(p.returncode, out + err) for p in procs for out, err in [p.communicate()]]
    ran = sum(rc == 0 and "results:" in text for rc, text in done)
    skipped = sum(rc == 0 and "skipping: complete results exist" in text for rc, text in done)
    refused = sum(rc == 2 and "is in use by another torchladar run" in text for rc, text in done)
    other = n - ran - skipped - refused
    return {"runs": n, "ran": ran, "refused": refused, "skipped_complete": skipped, "other": other,
            "equal": same(outcome(run_dir), ref), "error_txt": (run_dir / "error.txt").exists(),
            "tracebacks": sum("Traceback" in text for _, text in done)}


def writes(lab: Lab, before: set[Path]) -> dict:
    """Every file under the root that is not inside a run or sweep directory."""
    sweep = lab.root / "a" / "b" / "c" / "sweep"  # an escape by ../../../ would land inside the root, and be seen
    subprocess.run([sys.executable, "-m", "torchladar", "-m", "sim.fidelity=budget", "sim.plots=false",
                    "scene.name=../../../escaped,ok", f"hydra.sweep.dir={sweep}"], cwd=lab.cwd, env=lab.env,
                   capture_output=True, text=True)
    inside = [lab.root / "reference", lab.root / "concurrent", sweep] + sorted(lab.root.glob("kill_*")) \
        + sorted(lab.root.glob("corrupt_*"))
    files = {p for p in lab.root.rglob("*") if p.is_file()} - before
    outside = sorted(str(p.relative_to(lab.root)) for p in files if not any(d in p.parents for d in inside))
    jobs = sorted(p.name for p in sweep.iterdir() if (p / ".hydra").is_dir()) if sweep.is_dir() else []
    return {"files_written": len(files), "outside_run_dirs": outside, "sweep_jobs": jobs,
            "sweep_jobs_inside": len(jobs) == 2 and all(".." not in j and "/" not in j for j in jobs)}


def _counts(values) -> str:
    values = list(values)
    return ", ".join(f"{v} x{values.count(v)}" for v in sorted({v for v in values if v is not None}))


def summary(fig: dict) -> str:
    k, c, r, w = fig["kills"], fig["corruption"], fig["concurrency"], fig["writes"]
    return "\n".join([
        f"kills:       {k['reruns_complete_and_bitwise_equal']}/{k['kills']} reruns complete and bitwise equal "
        f"(chunks on disk at the kill: {_counts(x['chunks_on_disk'] for x in k['runs'])}; "
        f"{sum(x['chunks_on_disk'] is None for x in k['runs'])} killed after the last chunk, their reruns skipping "
        f"complete results: {sum(x['rerun_skipped_complete'] for x in k['runs'])}; "
        f"{sum(x['finished_before_kill'] for x in k['runs'])} had exited before the kill)",
        f"corruption:  {c['recovered']}/{c['damaged']} damaged chunks (truncated, empty, garbage) named, recomputed, "
        "bitwise equal",
        f"concurrency: {r['runs']} runs at once in one directory: {r['ran']} ran, {r['refused']} refused, "
        f"{r['skipped_complete']} skipped complete results, {r['other']} other; results equal: {r['equal']}; "
        f"error.txt left: {r['error_txt']}; tracebacks: {r['tracebacks']}",
        f"writes:      {w['files_written']} files written, {len(w['outside_run_dirs'])} outside the run and sweep "
        f"directories; the ../ sweep stayed inside: {w['sweep_jobs_inside']}"])


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--kills", type=int, default=20)
    p.add_argument("--runs", type=int, default=10)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=Path("reliability.json"))
    p.add_argument("--root", type=Path, default=None, help="where to work (default: a temporary directory)")
    a = p.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="torchladar-reliability-") as tmp:
        lab = Lab(a.root or Path(tmp))
        before = {q for q in lab.root.rglob("*") if q.is_file()}
        start = time.perf_counter()
        ref, compute_s = reference(lab)
        fig = {"command": "python -m tools.reliability " + " ".join(argv if argv is not None else sys.argv[1:]),
               "scene": SCENE, "reference_compute_s": compute_s, "seed": a.seed}
        fig["kills"] = kills(lab, ref, compute_s, a.kills, random.Random(a.seed))
        fig["corruption"] = corruption(lab, ref, compute_s)
        fig["concurrency"] = concurrency(lab, ref, a.runs)
        fig["writes"] = writes(lab, before)
        fig["wall_s"] = round(time.perf_counter() - start, 1)
    a.out.write_text(json.dumps(fig, indent=2) + "\n")
    print(summary(fig))
    print(f"({fig['wall_s']} s; figures in {a.out})")
    k, c, r, w = fig["kills"], fig["corruption"], fig["concurrency"], fig["writes"]
    good = (k["reruns_complete_and_bitwise_equal"] == k["kills"] and c["recovered"] == c["damaged"]
            and r["equal"] and r["other"] == 0 and r["ran"] == 1 and not r["tracebacks"] and not w["outside_run_dirs"]
            and w["sweep_jobs_inside"])
    return 0 if good else 1


if __name__ == "__main__":
    sys.exit(main())
