"""The machine a benchmark ran on, for the docs (absolute times must name it)."""

from __future__ import annotations

import os
import platform
import time
from pathlib import Path


def cpu_model() -> str:
    """The CPU's model name from /proc/cpuinfo (else :func:`platform.processor`)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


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
