"""Giving freed heap memory back to the operating system between chunks.

A chunked run allocates and frees the same few hundred megabytes of temporaries per chunk.
torch's CPU allocator takes them from glibc's ``malloc``; glibc serves blocks below its
(dynamic, up to 32 MiB) mmap threshold from the heap, and the small tensors that outlive a
chunk (its range spectra, tap copies) pin the heap above the freed space, so the resident
set grows chunk after chunk although nothing is leaked (19 GB after 12 minutes of the 10^5-pulse
``python -m benchmarks.fidelity --memory`` run before this; 906 MB peak now, docs/benchmarks.md,
"Memory"; ``tests/test_memory.py::test_resident_memory_stays_flat_over_many_chunks`` fails on the
old code). ``malloc_trim(0)`` after
each chunk returns the free pages; on other C libraries (macOS, Windows, musl) this is a
no-op and their allocators are left to themselves.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools
import sys


@functools.lru_cache(maxsize=1)
def _malloc_trim():
    if not sys.platform.startswith("linux"):
        return None
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        return libc.malloc_trim
    except (OSError, AttributeError):  # not glibc
        return None


def release_freed_memory() -> bool:
    """``malloc_trim(0)`` where glibc provides it; True if it ran."""
    trim = _malloc_trim()
    if trim is None:
        return False
    trim(0)
    return True


def resident_memory_mb() -> dict[str, float]:
    """``VmRSS`` (now) and ``VmHWM`` (peak) of this process [MiB] from /proc (empty elsewhere)."""
    out = {}
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith(("VmRSS:", "VmHWM:")):
                    out[line.split(":")[0]] = int(line.split()[1]) / 1024
    except OSError:
        pass
    return out
