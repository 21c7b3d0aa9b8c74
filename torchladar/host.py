"""The computer a run ran on, for results' metadata (absolute times must name it).

Standard library only, and no load probe: the benchmarks' contention measurement (``/proc/stat``)
lives with them in ``benchmarks/machine.py``, outside the package.
"""

from __future__ import annotations

import platform


def cpu_name() -> str:
    """The CPU's model name from /proc/cpuinfo (Linux), else :func:`platform.processor` or
    :func:`platform.machine`."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown CPU"
