"""The machine a benchmark ran on (absolute times must name it), the code it ran, and the load
other processes put on it (from /proc/stat) while it ran."""

from __future__ import annotations

import os
import platform
import subprocess
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from torchladar.host import cpu_name as cpu_model  # the library's own (standard library only)

ROOT = Path(__file__).resolve().parent.parent


def cpu_snapshot() -> tuple[float | None, float, float]:
    """(machine-wide busy CPU seconds incl. steal, this process's CPU seconds, wall time); the
    first is None off Linux (no contention measurement)."""
    busy = None
    try:
        f = [int(v) for v in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
        # user nice system idle iowait irq softirq steal ...
        busy = (f[0] + f[1] + f[2] + f[5] + f[6] + (f[7] if len(f) > 7 else 0)) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        pass
    t = os.times()
    return busy, t.user + t.system, time.perf_counter()


def other_load(before, after) -> float:
    """Cores' worth of CPU used by other processes (and the hypervisor's steal) between two
    :func:`cpu_snapshot` calls."""
    wall = after[2] - before[2]
    if before[0] is None or after[0] is None or wall <= 0:
        return 0.0
    return max(0.0, ((after[0] - before[0]) - (after[1] - before[1])) / wall)


def machine() -> dict:
    model = cpu_model()
    try:
        import scipy

        scipy_version = scipy.__version__
    except ImportError:
        scipy_version = None
    return {"cpu_model": model, "logical_cpus": os.cpu_count(),
            "cpus_available": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
            "torch": torch.__version__, "torch_num_threads": torch.get_num_threads(),
            "torch_mkl": torch.backends.mkl.is_available(), "numpy": np.__version__, "scipy": scipy_version,
            "python": platform.python_version(), "platform": platform.platform()}


def code_state() -> dict:
    """The commit and a digest of the package's working-tree sources the run imported."""
    import hashlib

    out: dict[str, Any] = {}
    try:
        out["commit"] = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True,
                                       check=True).stdout.strip()
        out["modified"] = subprocess.run(["git", "status", "--porcelain", "torchladar", "conf"], cwd=ROOT,
                                         capture_output=True, text=True, check=True).stdout.split("\n")[:60]
    except (OSError, subprocess.CalledProcessError):
        pass
    h = hashlib.sha1()
    for f in sorted((ROOT / "torchladar").rglob("*.py")):
        h.update(f.read_bytes())
    out["torchladar_sources_sha1"] = h.hexdigest()
    return out


def loadavg() -> list[str]:
    try:
        return Path("/proc/loadavg").read_text().split()[:3]
    except OSError:
        return []


def free_cores(window_s: float = 1.0) -> tuple[float, int]:
    """(other processes' load in cores over a window, cores left for this process)."""
    c0 = cpu_snapshot()
    time.sleep(window_s)
    load = other_load(c0, cpu_snapshot())
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    # one core left to the others on a shared machine: a torch thread that waits for a busy core
    # stalls every parallel region
    return load, max(1, min(torch.get_num_threads(), cpus - 1 - round(load)))


def machine_line(m: dict) -> str:
    return (f"{m['cpu_model']}, {m['logical_cpus']} logical CPUs ({m['cpus_available']} available), torch "
            f"{m['torch']} ({m['torch_num_threads']} threads, MKL {'yes' if m['torch_mkl'] else 'no'}), NumPy "
            f"{m['numpy']}, SciPy {m['scipy']}, Python {m['python']}")
