"""Camera-pose tables (CSV or Parquet) in local metres or WGS84.

Columns: ``x, y, z`` (local UTM metres; z absolute, the DEM's vertical datum) or ``lat, lon,
alt`` (WGS84 degrees; alt in the same vertical datum), plus ``yaw_deg`` (from north,
clockwise) and ``pitch_deg`` (-90 = nadir).  Written tables carry both.
"""

from __future__ import annotations

import csv
import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from voar.errors import ConfigError
from voar.fileio import atomic_path

if TYPE_CHECKING:
    from voar.site.crs import LocalFrame

LOCAL = ("x", "y", "z")
GEO = ("lat", "lon", "alt")
ANGLES = ("yaw_deg", "pitch_deg")


def read_poses(path: str | os.PathLike, frame: LocalFrame) -> np.ndarray:
    """(n, 5) local poses from a CSV or Parquet file."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"Pose file '{path}' does not exist: give a CSV or Parquet file of camera poses.")
    columns = _read_columns(path)
    names = set(columns)
    missing_angles = [c for c in ANGLES if c not in names]
    if missing_angles:
        raise ConfigError(
            f"Pose file '{path}' has no column {missing_angles[0]}: it needs yaw_deg and pitch_deg and either x, y, z or lat, lon, alt."
        )
    if set(LOCAL) <= names:
        x, y, z = (_floats(columns[c], c, path) for c in LOCAL)
    elif set(GEO) <= names:
        lat, lon, z = (_floats(columns[c], c, path) for c in GEO)
        if np.any(np.abs(lat) > 90) or np.any(np.abs(lon) > 180):
            raise ConfigError(f"Pose file '{path}' has lat/lon outside WGS84 range: check that lat and lon are not swapped.")
        x, y = frame.to_local(lon, lat)
    else:
        raise ConfigError(
            f"Pose file '{path}' needs columns x, y, z (local metres) or lat, lon, alt (WGS84); it has {', '.join(sorted(names))}."
        )
    yaw, pitch = (_floats(columns[c], c, path) for c in ANGLES)
    poses = np.column_stack([x, y, z, yaw, pitch]).astype(np.float64)
    if poses.shape[0] == 0:
        raise ConfigError(f"Pose file '{path}' has no rows: add at least one camera pose.")
    return poses


def pose_columns(poses: np.ndarray, frame: LocalFrame) -> dict[str, np.ndarray]:
    """Columns of a poses table: camera number, local x/y/z, WGS84 lat/lon, alt, yaw and pitch."""
    lon, lat = frame.to_lonlat(poses[:, 0], poses[:, 1])
    return {
        "camera": np.arange(len(poses)),
        "x": poses[:, 0],
        "y": poses[:, 1],
        "z": poses[:, 2],
        "lat": lat,
        "lon": lon,
        "alt": poses[:, 2],
        "yaw_deg": poses[:, 3],
        "pitch_deg": poses[:, 4],
    }


def write_poses(path: str | os.PathLike, poses: np.ndarray, frame: LocalFrame) -> Path:
    """Write poses with local and WGS84 columns; format from the suffix (.csv or .parquet)."""
    path = Path(path)
    table = pose_columns(poses, frame)
    with atomic_path(path) as tmp:
        if path.suffix.lower() == ".parquet":
            import pyarrow as pa
            import pyarrow.parquet as pq

            pq.write_table(pa.table({k: np.asarray(v) for k, v in table.items()}), tmp)
        else:
            with open(tmp, "w", newline="") as fh:
                writer = csv.writer(fh)
                writer.writerow(list(table))
                for row in zip(*table.values()):
                    writer.writerow(
                        [int(row[0])] + [f"{v:.3f}" for v in row[1:4]] + [f"{row[4]:.9f}", f"{row[5]:.9f}"] + [f"{v:.3f}" for v in row[6:]]
                    )
    return path


def _read_columns(path: Path) -> dict:
    if path.suffix.lower() == ".parquet":
        import pyarrow as pa
        import pyarrow.parquet as pq

        try:
            table = pq.read_table(path)
        except (OSError, pa.ArrowException) as exc:
            raise ConfigError(f"Pose file '{path}' is not a readable Parquet file ({exc}).") from exc
        return {name.strip().lower(): table.column(name).to_numpy(zero_copy_only=False) for name in table.column_names}
    try:
        with open(path, newline="", encoding="utf-8-sig") as fh:
            rows = list(csv.reader(fh))
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"Pose file '{path}' cannot be read as CSV ({exc}).") from exc
    if not rows:
        raise ConfigError(f"Pose file '{path}' is empty: give a header row and one row per camera.")
    header = [h.strip().lower() for h in rows[0]]
    body = [r for r in rows[1:] if any(cell.strip() for cell in r)]
    if any(len(r) != len(header) for r in body):
        raise ConfigError(f"Pose file '{path}' has rows with a different number of fields than its header: fix the CSV.")
    return {name: [r[i] for r in body] for i, name in enumerate(header)}


def _floats(values: npt.ArrayLike, name: str, path: Path) -> np.ndarray:
    try:
        return np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"Pose file '{path}' column {name} holds a value that is not a number: fix that row.") from exc


def distinct_poses(poses: np.ndarray) -> tuple[np.ndarray, int]:
    """(poses without exact repeats, in their order; how many repeats were left out).

    A second photo from the same pose adds no parallax, so no plan flies one."""
    _, first = np.unique(np.ascontiguousarray(poses), axis=0, return_index=True)
    keep = np.sort(first)
    return poses[keep], len(poses) - len(keep)
