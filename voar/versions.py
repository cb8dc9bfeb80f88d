"""The versions a run records: Python's and every package that changes what VOAR computes."""

from __future__ import annotations

import platform
from collections.abc import Iterable
from importlib import metadata

VERSIONED = ("voar", "numpy", "numba", "scipy", "rasterio", "pyproj", "shapely", "pyarrow", "pydantic", "ray")


def package_versions(names: Iterable[str] = VERSIONED) -> dict:
    """Installed version of each distribution in ``names`` (None where absent), and Python's."""
    out: dict[str, str | None] = {"python": platform.python_version()}
    for name in names:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out
