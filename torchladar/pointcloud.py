"""Point clouds of a scan's returns: LAS (ASPRS, through laspy) and PLY (ASCII).

Each point is one detection: x, y, z [m], its intensity (the detection's power in dB, scaled
into LAS's 16-bit field), its return number within its pulse (1 = first) and the pulse's number
of returns, as airborne lidar files carry them. LAS needs the optional ``laspy`` package
(``pip install torchladar[imaging]``); PLY needs nothing.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

#: LAS point format 1 (x, y, z, intensity, return numbers, GPS time), version 1.2: read by every tool
LAS_POINT_FORMAT, LAS_VERSION = 1, "1.2"
LAS_SCALE_M = 1e-4  # 0.1 mm: LAS stores integer coordinates


def intensity_counts(power_db: np.ndarray) -> np.ndarray:
    """Detection powers [dB] as LAS intensities: the range of the scan spread over 0..65535."""
    p = np.asarray(power_db, dtype=np.float64)
    if p.size == 0:
        return p.astype(np.uint16)
    lo, hi = float(p.min()), float(p.max())
    return np.round((p - lo) / (hi - lo if hi > lo else 1.0) * 65535).astype(np.uint16)


def write_las(path: str | Path, x, y, z, power_db, return_number, number_of_returns) -> Path:
    """Write the points to a LAS file (laspy); returns its path."""
    try:
        import laspy
    except ImportError as err:  # pragma: no cover - the imaging extra is missing
        raise ImportError("writing LAS needs laspy: pip install 'torchladar[imaging]' (or laspy)") from err
    header = laspy.LasHeader(point_format=LAS_POINT_FORMAT, version=LAS_VERSION)
    header.scales = np.array([LAS_SCALE_M] * 3)
    header.offsets = np.array([float(np.min(x)), float(np.min(y)), float(np.min(z))]) if len(x) else np.zeros(3)
    las = laspy.LasData(header)
    las.x, las.y, las.z = np.asarray(x), np.asarray(y), np.asarray(z)
    las.intensity = intensity_counts(power_db)
    las.return_number = np.asarray(return_number, dtype=np.uint8)
    las.number_of_returns = np.asarray(number_of_returns, dtype=np.uint8)
    las.write(str(path))
    return Path(path)


def write_ply(path: str | Path, x, y, z, power_db, return_number, number_of_returns) -> Path:
    """Write the points to an ASCII PLY file (vertex x, y, z, intensity [dB], return number, number of
    returns: the fields of :func:`write_las`); returns its path."""
    columns = np.column_stack([np.asarray(v, dtype=np.float64) for v in (x, y, z, power_db)])
    header = "\n".join(["ply", "format ascii 1.0", "comment torchladar scan returns", f"element vertex {len(columns)}",
                        "property double x", "property double y", "property double z", "property double intensity_db",
                        "property uchar return_number", "property uchar number_of_returns", "end_header"])
    numbers = zip(np.asarray(return_number, dtype=np.int64), np.asarray(number_of_returns, dtype=np.int64))
    with open(path, "w") as f:
        f.write(header + "\n")
        for row, (r, n) in zip(columns, numbers):
            f.write(f"{row[0]:.4f} {row[1]:.4f} {row[2]:.4f} {row[3]:.3f} {r} {n}\n")
    return Path(path)
