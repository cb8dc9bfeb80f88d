"""Point clouds as binary PLY files (doubles, so UTM coordinates keep their millimetres)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from voar.fileio import atomic_path

__all__ = ["read_ply", "write_ply"]


def write_ply(path: Path, points: np.ndarray) -> Path:
    """Write (n, 3) local-metre points as a binary little-endian PLY of double x, y, z."""
    pts = np.ascontiguousarray(np.asarray(points, dtype="<f8").reshape(-1, 3))
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment VOAR simulate, local frame metres\n"
        f"element vertex {pts.shape[0]}\nproperty double x\nproperty double y\nproperty double z\nend_header\n"
    )
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(header.encode("ascii"))
            fh.write(pts.tobytes())
    return Path(path)


def read_ply(path: Path) -> np.ndarray:
    """Read back what ``write_ply`` wrote: (n, 3) float64."""
    data = Path(path).read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode("ascii").splitlines()
    n = next(int(line.split()[2]) for line in header if line.startswith("element vertex"))
    return np.frombuffer(data[end:], dtype="<f8", count=3 * n).reshape(n, 3).copy()
