"""The survey-scale terrain of benchmarks/scale.py: the vendored DEM tiled and mirrored, and
square AOIs centred on it (benchmarks/terrain.py).  No planning: reading rasters only."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
import rasterio
import shapely
from rasterio.warp import transform as warp_transform

sys.path.insert(0, str(Path(__file__).parents[1] / "benchmarks"))
from terrain import MINNESOTA, mirrored_tiles, square_aoi, tiled_dem  # noqa: E402

from voar.site.aoi import load_aoi  # noqa: E402


@pytest.fixture(scope="module")
def dem(tmp_path_factory):
    return tiled_dem(MINNESOTA, tmp_path_factory.mktemp("scale") / "dem_3x3.tif", tiles=3)


def test_tiled_dem_is_the_source_three_by_three_mirrored(dem):
    with rasterio.open(MINNESOTA) as src:
        heights, crs, t = src.read(1), src.crs, src.transform
    with rasterio.open(dem) as ds:
        out = ds.read(1)
        assert ds.crs == crs and ds.crs.to_epsg() == 26915
        assert (ds.height, ds.width) == (3 * heights.shape[0], 3 * heights.shape[1])
        assert ds.transform.a == t.a and ds.transform.e == t.e
        assert (ds.transform.c, ds.transform.f) == (t.c, t.f)
        assert ds.bounds.right - ds.bounds.left == pytest.approx(3 * heights.shape[1] * t.a)
    ny, nx = heights.shape
    tile = lambda r, c: out[r * ny : (r + 1) * ny, c * nx : (c + 1) * nx]  # noqa: E731
    assert np.array_equal(tile(0, 0), heights)
    for r in range(3):
        for c in range(2):
            assert np.array_equal(tile(r, c + 1), tile(r, c)[:, ::-1])  # mirrored left-right
    for c in range(3):
        for r in range(2):
            assert np.array_equal(tile(r + 1, c), tile(r, c)[::-1])  # mirrored up-down
    # Mirroring means no step at the seams: each seam's two columns are the same edge.
    assert np.array_equal(out[:, nx - 1], out[:, nx])
    assert np.array_equal(out[ny - 1], out[ny])


def test_mirrored_tiles_differs_from_plain_tiling():
    a = np.arange(6.0).reshape(2, 3)
    assert not np.array_equal(mirrored_tiles(a, 2), np.tile(a, (2, 2)))
    assert np.array_equal(mirrored_tiles(a, 1), a)


@pytest.mark.parametrize("side_m", [250.0, 500.0, 1000.0])
def test_square_aoi_is_centred_inside_the_raster(dem, tmp_path, side_m):
    path = square_aoi(tmp_path / f"aoi_{side_m:g}.geojson", dem, side_m)
    aoi = load_aoi(str(path))
    assert json.loads(path.read_text())["features"][0]["geometry"]["type"] == "Polygon"
    with rasterio.open(dem) as ds:
        b, crs = ds.bounds, ds.crs
    ring = np.asarray(aoi.polygon.exterior.coords)
    assert np.all(np.abs(ring[:, 0]) <= 180) and np.all(np.abs(ring[:, 1]) <= 90)  # WGS84 lon/lat
    x, y = warp_transform("EPSG:4326", crs, ring[:, 0].tolist(), ring[:, 1].tolist())
    square = shapely.Polygon(zip(x, y))
    assert shapely.box(*b).contains(square)
    assert square.area == pytest.approx(side_m**2, rel=1e-6)
    assert square.centroid.x == pytest.approx((b.left + b.right) / 2, abs=1e-3)
    assert square.centroid.y == pytest.approx((b.bottom + b.top) / 2, abs=1e-3)


def test_square_aoi_larger_than_the_raster_is_refused(dem, tmp_path):
    with pytest.raises(ValueError, match="does not fit"):
        square_aoi(tmp_path / "aoi.geojson", dem, 1300.0)
