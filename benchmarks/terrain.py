"""Survey-scale terrain from the vendored Minnesota LiDAR DEM: no new data.

The vendored DEM covers 400 x 400 m; a 100 ha survey needs more.  ``tiled_dem`` lays the DEM
out ``tiles`` x ``tiles`` times, every other copy mirrored (left-right along a row, up-down
along a column), so neighbouring copies meet at equal heights and the tiled terrain has no
cliff at a seam that the real ground does not have.  ``square_aoi`` writes a square AOI of a
given side centred on a raster, in WGS84 as AOI files are given.

    from terrain import tiled_dem, square_aoi   # benchmarks/terrain.py, beside the scripts
    dem = tiled_dem(MINNESOTA, work / "dem_3x3.tif", tiles=3)
    aoi = square_aoi(work / "aoi_100ha.geojson", dem, side_m=1000.0)
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import rasterio
from rasterio.transform import Affine
from rasterio.warp import transform as warp_transform

MINNESOTA = Path(__file__).parents[1] / "voar" / "site" / "data" / "dem_minnesota_lidar_1m_epsg26915.tif"


def mirrored_tiles(heights: np.ndarray, tiles: int) -> np.ndarray:
    """``heights`` repeated ``tiles`` x ``tiles`` times, odd rows flipped up-down and odd columns
    left-right, so that every seam joins a copy's edge to that same edge."""
    rows = []
    for r in range(tiles):
        band = heights[::-1] if r % 2 else heights
        rows.append(np.hstack([band[:, ::-1] if c % 2 else band for c in range(tiles)]))
    return np.vstack(rows)


def tiled_dem(src: str | Path, dst: str | Path, tiles: int = 3) -> Path:
    """Write ``src`` tiled ``tiles`` x ``tiles`` (mirrored) to the GeoTIFF ``dst``; returns ``dst``.

    The tiled raster keeps the source's CRS, cell size, top-left corner and nodata value;
    a nodata pixel of the source is nodata in every copy.
    """
    if tiles < 1:
        raise ValueError(f"tiles must be at least 1 (got {tiles})")
    dst = Path(dst)
    dst.parent.mkdir(parents=True, exist_ok=True)
    with rasterio.open(src) as ds:
        heights = ds.read(1)
        profile = ds.profile.copy()
        t = ds.transform
    if t.b != 0 or t.d != 0:
        raise ValueError(f"{src} is rotated: tiling needs a north-up raster")
    out = mirrored_tiles(heights, tiles)
    profile.update(
        driver="GTiff",
        width=out.shape[1],
        height=out.shape[0],
        transform=Affine(t.a, 0.0, t.c, 0.0, t.e, t.f),
        compress="deflate",
        tiled=True,
        blockxsize=256,
        blockysize=256,
    )
    # Written beside its destination and renamed, so a killed run leaves no half raster.
    tmp = dst.with_name(f".{dst.name}.tmp")
    with rasterio.open(tmp, "w", **profile) as out_ds:
        out_ds.write(out, 1)
    os.replace(tmp, dst)
    return dst


def square_aoi(dst: str | Path, dem: str | Path, side_m: float, name: str | None = None) -> Path:
    """Write a GeoJSON square AOI (WGS84) of ``side_m`` metres centred on the raster ``dem``.

    The square is square in the raster's own projected CRS (metres); it must fit inside the
    raster.  Returns ``dst``.
    """
    dst = Path(dst)
    with rasterio.open(dem) as ds:
        b, crs = ds.bounds, ds.crs
    if not crs or not crs.is_projected:
        raise ValueError(f"{dem} has no projected CRS: a square in metres needs one")
    width, height = b.right - b.left, b.top - b.bottom
    if not 0 < side_m < min(width, height):
        raise ValueError(f"an AOI of {side_m:g} m does not fit inside {dem} ({width:g} x {height:g} m)")
    cx, cy, h = (b.left + b.right) / 2, (b.bottom + b.top) / 2, side_m / 2
    xs = [cx - h, cx + h, cx + h, cx - h, cx - h]
    ys = [cy - h, cy - h, cy + h, cy + h, cy - h]
    lon, lat = warp_transform(crs, "EPSG:4326", xs, ys)
    label = name or f"square {side_m:g} m"
    feature = {
        "type": "Feature",
        "properties": {"name": label, "side_m": side_m, "source_crs": crs.to_string()},
        "geometry": {"type": "Polygon", "coordinates": [[[round(x, 8), round(y, 8)] for x, y in zip(lon, lat)]]},
    }
    dst.parent.mkdir(parents=True, exist_ok=True)
    dst.write_text(json.dumps({"type": "FeatureCollection", "features": [feature]}, indent=1), encoding="utf-8")
    return dst


#: The survey the scale benchmarks plan on this terrain: DJI Phantom 4 RTK, nadir, 60-90 m above
#: ground, 2 m cells, the default (reconstruction) objective.  A nadir photo from 90 m reaches
#: its image corners 121 m away: ``far_m = 150`` keeps them in view.
SURVEY_JOB = """\
name = "{name}"

[site]
aoi = "{aoi}"
dem = "{dem}"
cell_m = 2.0

[camera]
model = "dji-phantom-4-rtk"
far_m = 150.0

[network]
photos = {photos}
min_agl_m = 60.0
max_agl_m = 90.0
pitch = "nadir"
"""


def survey_job(name: str, aoi: str | Path, dem: str | Path, photos: int, extra: str = "") -> str:
    """The text of ``SURVEY_JOB`` for these files and photos, ``extra`` TOML appended."""
    return SURVEY_JOB.format(name=name, aoi=Path(aoi).as_posix(), dem=Path(dem).as_posix(), photos=photos) + extra
