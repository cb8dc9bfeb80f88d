"""A synthetic site with buildings and a tank: where wall views and stereo geometry decide.

120 m x 80 m of gentle hills (two sine swells, 1.5 m and 1 m) near Utrecht (EPSG:32631),
with two 10 x 10 x 6 m flat-roofed buildings, the second turned 30 degrees, and a closed
tank 10 m across and 5 m high: the scene of the reconstruction objective's issue.  The DSM is
rasterised from these closed forms at cell centres (``blocks_dsm``), and ``voar simulate``
meshes the same closed forms as its truth (``voar.simulate.truth.blocks_scene``).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import numpy.typing as npt
import shapely
from affine import Affine

BLOCKS_CRS = "EPSG:32631"
#: South-west corner of the AOI (UTM 31N, a field near Utrecht).
ORIGIN = (650_000.0, 5_770_000.0)
SIZE = (120.0, 80.0)
BUILDINGS = (
    # (centre east, centre north) from ORIGIN, side m, height m, bearing deg
    ((35.0, 45.0), 10.0, 6.0, 0.0),
    ((80.0, 30.0), 10.0, 6.0, 30.0),
)
TANK = ((85.0, 62.0), 10.0, 5.0)  # centre, diameter, height


def blocks_aoi_utm() -> shapely.Polygon:
    x0, y0 = ORIGIN
    return shapely.box(x0, y0, x0 + SIZE[0], y0 + SIZE[1])


def blocks_ground(x: npt.ArrayLike, y: npt.ArrayLike) -> np.ndarray:
    """Height of the bare hills at UTM points."""
    u = (np.asarray(x, np.float64) - ORIGIN[0]) / SIZE[0]
    v = (np.asarray(y, np.float64) - ORIGIN[1]) / SIZE[1]
    return 10.0 + 1.5 * np.sin(2 * math.pi * (0.8 * u + 0.1)) * np.cos(math.pi * v) + 1.0 * np.sin(2 * math.pi * (0.5 * v + 0.3 * u))


def blocks_features() -> list[dict]:
    """Each structure in UTM: kind, centre, size, bearing, base (ground at its centre) and top."""
    out = []
    for (e, n), side, height, bearing in BUILDINGS:
        cx, cy = ORIGIN[0] + e, ORIGIN[1] + n
        base = float(blocks_ground(cx, cy))
        out.append({"kind": "building", "centre": (cx, cy), "side_m": side, "bearing_deg": bearing, "base_m": base, "top_m": base + height})
    (e, n), diameter, height = TANK
    cx, cy = ORIGIN[0] + e, ORIGIN[1] + n
    base = float(blocks_ground(cx, cy))
    out.append({"kind": "tank", "centre": (cx, cy), "diameter_m": diameter, "base_m": base, "top_m": base + height})
    return out


def blocks_heights(x: npt.ArrayLike, y: npt.ArrayLike) -> np.ndarray:
    """The DSM surface: the hills, or a structure's top where one stands."""
    x = np.asarray(x, np.float64)
    y = np.asarray(y, np.float64)
    z = blocks_ground(x, y)
    for feat in blocks_features():
        cx, cy = feat["centre"]
        if feat["kind"] == "building":
            b = math.radians(feat["bearing_deg"])
            along = (x - cx) * math.sin(b) + (y - cy) * math.cos(b)
            across = (x - cx) * math.cos(b) - (y - cy) * math.sin(b)
            inside = (np.abs(along) <= feat["side_m"] / 2) & (np.abs(across) <= feat["side_m"] / 2)
        else:
            inside = np.hypot(x - cx, y - cy) <= feat["diameter_m"] / 2
        z = np.where(inside, np.maximum(z, feat["top_m"]), z)
    return z


def blocks_dsm(cell_m: float = 0.25, margin_m: float = 50.0) -> tuple[np.ndarray, Affine, str]:
    """(heights (ny, nx) float32 north-up, transform, CRS) of the site at cell centres."""
    dsm, transform = rasterised(blocks_heights, blocks_aoi_utm().bounds, cell_m, margin_m)
    return dsm, transform, BLOCKS_CRS


def rasterised(
    heights: Callable[[np.ndarray, np.ndarray], np.ndarray], bounds: tuple[float, float, float, float], cell_m: float, margin_m: float
) -> tuple[np.ndarray, Affine]:
    """(heights (ny, nx) float32 north-up, transform) of a closed-form surface at the centres of
    ``cell_m`` cells covering ``bounds`` plus ``margin_m``, on a grid aligned to the cell size."""
    minx, miny, maxx, maxy = bounds
    west = math.floor((minx - margin_m) / cell_m) * cell_m
    north = math.ceil((maxy + margin_m) / cell_m) * cell_m
    nx = int(round((math.ceil((maxx + margin_m) / cell_m) * cell_m - west) / cell_m))
    ny = int(round((north - math.floor((miny - margin_m) / cell_m) * cell_m) / cell_m))
    xc = west + (np.arange(nx) + 0.5) * cell_m
    yc = north - (np.arange(ny) + 0.5) * cell_m
    dsm = heights(xc[np.newaxis, :], yc[:, np.newaxis]).astype(np.float32)
    return dsm, Affine(cell_m, 0.0, west, 0.0, -cell_m, north)
