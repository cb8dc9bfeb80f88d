"""Terrain loading: real GeoTIFFs in several CRSs, reprojected into the local UTM grid."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import shapely
from affine import Affine
from conftest import write_geotiff
from pyproj import CRS, Transformer

from voar.errors import SiteError, SiteFileError
from voar.site.crs import LocalFrame, utm_epsg_for
from voar.site.terrain import TerrainRequest, load_terrain

# A, B, C of the tilted plane z = A x + B y + C, in the source CRS's own units.
A, B, C = 0.031, -0.017, 1234.5


def _plane_raster(tmp_path, crs: str, centre_lonlat, cell, n=160, slope_scale=1.0):
    """A raster in ``crs`` around a lon/lat centre whose heights are a tilted plane in its own axes."""
    to_src = Transformer.from_crs("EPSG:4326", crs, always_xy=True)
    cx, cy = to_src.transform(*centre_lonlat)
    left, top = cx - n * cell / 2, cy + n * cell / 2
    transform = Affine(cell, 0, left, 0, -cell, top)
    cols, rows = np.meshgrid(np.arange(n) + 0.5, np.arange(n) + 0.5)
    xs, ys = transform @ (cols, rows)
    z = (A * slope_scale) * (xs - cx) + (B * slope_scale) * (ys - cy) + C
    path = write_geotiff(tmp_path / "plane.tif", z, transform, crs, dtype="float64")
    return path, (cx, cy)


def _request(centre_lonlat, half_m=60.0, cell_m=2.0, margin_m=10.0, **kw):
    frame = LocalFrame.for_lonlat(*centre_lonlat)
    x, y = frame.to_local(*centre_lonlat)
    aoi = shapely.Polygon(
        [(x - half_m, y - half_m), (x + half_m, y - half_m * 0.8), (x + half_m * 0.9, y + half_m), (x - half_m, y + half_m)]
    )
    return TerrainRequest(frame=frame, aoi_local=aoi, cell_m=cell_m, margin_m=margin_m, **kw)


CASES = {
    # name: (crs, centre lon/lat, cell in CRS units, plane slope scale, metres per height unit)
    "geographic": ("EPSG:4326", (-111.855, 39.957), 0.00003, 2000.0, 1.0),
    "utm-north": ("EPSG:32633", (15.2, 48.1), 2.5, 1.0, 1.0),
    "utm-south": ("EPSG:32756", (151.2, -33.9), 2.5, 1.0, 1.0),
    "rd-new": ("EPSG:28992", (4.8636, 52.3529), 2.5, 1.0, 1.0),
    "ca-stateplane-ftus": ("EPSG:2227", (-122.27, 37.80), 10.0, 1.0, 1200 / 3937),
}


@pytest.mark.parametrize("case", CASES)
def test_tilted_plane_survives_reprojection(tmp_path, case):
    # Source cells no finer than the 2 m grid: GDAL's bilinear then interpolates at points
    # (when it downsamples it widens the kernel, which is a different filter).
    crs, centre, cell, scale, z_factor = CASES[case]
    path, (cx, cy) = _plane_raster(tmp_path, crs, centre, cell, slope_scale=scale)
    request = _request(centre)
    grid, notes = load_terrain(path, request)
    gx, gy = np.meshgrid(grid.xs_m, grid.ys_m)
    lon, lat = request.frame.to_lonlat(gx, gy)
    sx, sy = Transformer.from_crs("EPSG:4326", crs, always_xy=True).transform(lon, lat)
    expected = ((A * scale) * (sx - cx) + (B * scale) * (sy - cy) + C) * z_factor
    assert np.abs(grid.heights_m - expected).max() < 1e-6
    assert grid.epsg == utm_epsg_for(*centre)
    if z_factor != 1.0:
        assert any("US survey foot" in n for n in notes)


def test_utm_zone_follows_hemisphere():
    assert utm_epsg_for(-111.855, 39.957) == 32612
    assert utm_epsg_for(151.2, -33.9) == 32756
    assert utm_epsg_for(4.86, 52.35) == 32631


@pytest.mark.parametrize("lonlat", [(-111.855, 39.957), (151.2, -33.9), (5.99999, 0.0001), (-0.5, 69.9)])
def test_lonlat_local_round_trip_under_a_millimetre(lonlat):
    frame = LocalFrame.for_lonlat(*lonlat)
    rng = np.random.default_rng(3)
    lon = lonlat[0] + rng.uniform(-0.02, 0.02, 200)
    lat = lonlat[1] + rng.uniform(-0.02, 0.02, 200)
    x, y = frame.to_local(lon, lat)
    lon2, lat2 = frame.to_lonlat(x, y)
    x2, y2 = frame.to_local(lon2, lat2)
    assert np.hypot(x2 - x, y2 - y).max() < 1e-3
    metres_per_deg = 111_320.0
    assert np.abs(lat2 - lat).max() * metres_per_deg < 1e-3


def test_frame_pickles_as_its_code():
    import pickle

    frame = LocalFrame(32612)
    frame.to_local(-111.8, 39.9)
    clone = pickle.loads(pickle.dumps(frame))
    assert clone.epsg == 32612
    assert np.allclose(clone.to_local(-111.8, 39.9), frame.to_local(-111.8, 39.9))


def test_grid_height_at_is_bilinear(tmp_path):
    path, _ = _plane_raster(tmp_path, "EPSG:32612", (-111.855, 39.957), 1.0)
    request = _request((-111.855, 39.957))
    grid, _ = load_terrain(path, request)
    x = grid.xs_m[10] + 0.37 * grid.cell_m
    y = grid.ys_m[20] - 0.81 * grid.cell_m
    z = grid.heights_m
    expect = (1 - 0.81) * ((1 - 0.37) * z[20, 10] + 0.37 * z[20, 11]) + 0.81 * ((1 - 0.37) * z[21, 10] + 0.37 * z[21, 11])
    assert grid.height_at(x, y) == pytest.approx(expect, abs=1e-9)


def test_small_nodata_hole_is_filled_and_reported(tmp_path):
    centre = (-111.855, 39.957)
    to_src = Transformer.from_crs("EPSG:4326", "EPSG:32612", always_xy=True)
    cx, cy = to_src.transform(*centre)
    n, cell = 200, 1.0
    transform = Affine(cell, 0, cx - 100, 0, -cell, cy + 100)
    z = np.full((n, n), 1500.0, np.float32)
    z[95:100, 95:100] = -9999
    path = write_geotiff(tmp_path / "hole.tif", z, transform, "EPSG:32612", nodata=-9999)
    grid, notes = load_terrain(path, _request(centre, cell_m=1.0))
    assert np.isfinite(grid.heights_m).all()
    assert np.allclose(grid.heights_m, 1500.0)
    assert any("filled" in note for note in notes)


def test_large_nodata_hole_is_refused(tmp_path):
    centre = (-111.855, 39.957)
    cx, cy = Transformer.from_crs("EPSG:4326", "EPSG:32612", always_xy=True).transform(*centre)
    transform = Affine(1.0, 0, cx - 100, 0, -1.0, cy + 100)
    z = np.full((200, 200), 1500.0, np.float32)
    z[60:140, 60:140] = -9999
    path = write_geotiff(tmp_path / "bighole.tif", z, transform, "EPSG:32612", nodata=-9999)
    with pytest.raises(SiteError, match="nodata holes wider than"):
        load_terrain(path, _request(centre, cell_m=1.0))


def test_feet_heights_follow_a_compound_vertical_crs(tmp_path):
    centre = (-122.27, 37.80)
    crs = CRS.from_string("EPSG:2227+6360").to_wkt()
    path, _ = _plane_raster(tmp_path, crs, centre, 5.0)
    grid, notes = load_terrain(path, _request(centre))
    assert any("vertical CRS" in n for n in notes)
    assert grid.heights_m.mean() == pytest.approx(C * 1200 / 3937, rel=0.01)


def test_z_unit_override(tmp_path):
    centre = (-111.855, 39.957)
    path, _ = _plane_raster(tmp_path, "EPSG:32612", centre, 1.0)
    grid_m, _ = load_terrain(path, _request(centre))
    grid_ft, _ = load_terrain(path, _request(centre, z_unit="ft"))
    assert np.allclose(grid_ft.heights_m, grid_m.heights_m * 0.3048)


def test_fine_dsm_is_coarsened_by_maximum_so_thin_walls_survive(tmp_path):
    centre = (-111.855, 39.957)
    cx, cy = Transformer.from_crs("EPSG:4326", "EPSG:32612", always_xy=True).transform(*centre)
    cell, n = 0.25, 800
    transform = Affine(cell, 0, cx - 100, 0, -cell, cy + 100)
    z = np.full((n, n), 1000.0, np.float32)
    z[:, 401] = 1003.0  # a 0.25 m thick, 3 m high wall running north-south
    path = write_geotiff(tmp_path / "wall.tif", z, transform, "EPSG:32612")
    grid, notes = load_terrain(path, _request(centre, cell_m=1.0))
    assert grid.heights_m.max() == pytest.approx(1003.0)
    assert any("maximum" in note for note in notes)
    # The grid remembers it, so the step surface puts the wall inside its raised cells.
    assert grid.max_coarsened
    same, _ = load_terrain(path, _request(centre, cell_m=0.25))
    assert not same.max_coarsened


@pytest.fixture
def http_dir(tmp_path):
    server = subprocess.Popen(
        [sys.executable, str(Path(__file__).with_name("range_server.py")), str(tmp_path)],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        port = int(server.stdout.readline())
        yield tmp_path, f"http://127.0.0.1:{port}"
    finally:
        server.terminate()
        server.wait(timeout=10)


def test_dem_over_http_matches_the_local_file(http_dir):
    folder, base = http_dir
    centre = (-111.855, 39.957)
    path, _ = _plane_raster(folder, "EPSG:32612", centre, 1.0)
    local, _ = load_terrain(path, _request(centre))
    remote, _ = load_terrain(f"{base}/{path.name}", _request(centre))
    assert np.array_equal(local.heights_m, remote.heights_m)


def test_missing_url_is_a_site_file_error(http_dir):
    _, base = http_dir
    with pytest.raises(SiteFileError, match="could not be fetched"):
        load_terrain(f"{base}/nothing.tif", _request((-111.855, 39.957)))


def test_raster_without_crs_is_refused(tmp_path):
    path = write_geotiff(tmp_path / "nocrs.tif", np.zeros((50, 50)), Affine(1, 0, 0, 0, -1, 50), None)
    with pytest.raises(SiteError, match="no coordinate reference system"):
        load_terrain(path, _request((-111.855, 39.957)))


def test_partial_coverage_gives_the_covered_share(tmp_path):
    centre = (-111.855, 39.957)
    cx, cy = Transformer.from_crs("EPSG:4326", "EPSG:32612", always_xy=True).transform(*centre)
    # Raster covers only the western half of the AOI.
    transform = Affine(1.0, 0, cx - 150, 0, -1.0, cy + 150)
    path = write_geotiff(tmp_path / "half.tif", np.full((300, 150), 10.0), transform, "EPSG:32612")
    with pytest.raises(SiteError, match=r"covers only \d+\.\d% of the AOI"):
        load_terrain(path, _request(centre))
