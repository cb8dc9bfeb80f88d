"""DEM/DSM in any CRS -> a regular height grid in the local UTM frame.

Any raster GDAL opens works (GeoTIFF, COG, ``http(s)://`` through GDAL's network reader), in
projected metres, projected feet or geographic degrees.  Only the window around the AOI is
read, so a large COG over HTTP costs only the blocks the site needs.
"""

from __future__ import annotations

import contextlib
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rasterio
import rasterio.fill
import shapely
from affine import Affine
from pyproj import CRS
from rasterio.errors import RasterioError
from rasterio.warp import Resampling, reproject, transform_geom
from rasterio.windows import Window, from_bounds
from scipy import ndimage

from voar.errors import SiteError, SiteFileError
from voar.site.crs import LocalFrame

#: Vertical units a user may name, as metres per unit.
Z_UNITS = {"m": 1.0, "ft": 0.3048, "us-ft": 1200.0 / 3937.0}


@dataclass(frozen=True)
class TerrainGrid:
    """Surface heights on a regular north-up grid in the local frame.

    Attributes
    ----------
    heights_m : (ny, nx) float64
        Height of each node (metres above the DEM's vertical datum); row 0 is the northern edge.
    x0_m, y0_m : float
        Local coordinates of node (row 0, col 0), i.e. the north-west node.
    cell_m : float
        Node spacing in both axes.
    epsg : int
        EPSG code of the local frame.
    max_coarsened : bool
        The source was coarsened onto this grid by the maximum in each cell, so a raised cell
        says a structure reaches into it (its walls stand inside it, see ``voar.site.surface``).
    """

    heights_m: np.ndarray
    x0_m: float
    y0_m: float
    cell_m: float
    epsg: int
    max_coarsened: bool = False

    @property
    def shape(self) -> tuple[int, int]:
        return self.heights_m.shape

    @property
    def transform(self) -> Affine:
        """Rasterio transform of the grid with nodes at cell centres."""
        c = self.cell_m
        return Affine(c, 0.0, self.x0_m - c / 2, 0.0, -c, self.y0_m + c / 2)

    @property
    def xs_m(self) -> np.ndarray:
        """(nx,) x of each column."""
        return self.x0_m + self.cell_m * np.arange(self.shape[1])

    @property
    def ys_m(self) -> np.ndarray:
        """(ny,) y of each row (decreasing: north first)."""
        return self.y0_m - self.cell_m * np.arange(self.shape[0])

    @property
    def bounds_m(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of the nodes."""
        ny, nx = self.shape
        return (self.x0_m, self.y0_m - (ny - 1) * self.cell_m, self.x0_m + (nx - 1) * self.cell_m, self.y0_m)

    def height_at(self, x_m, y_m) -> np.ndarray:
        """Bilinear height at local points (clamped to the grid edge), any shape."""
        z = self.heights_m
        ny, nx = z.shape
        col = np.clip((np.asarray(x_m, float) - self.x0_m) / self.cell_m, 0.0, nx - 1.0)
        row = np.clip((self.y0_m - np.asarray(y_m, float)) / self.cell_m, 0.0, ny - 1.0)
        c0 = np.minimum(np.floor(col).astype(np.intp), nx - 2)
        r0 = np.minimum(np.floor(row).astype(np.intp), ny - 2)
        fc, fr = col - c0, row - r0
        top = z[r0, c0] * (1 - fc) + z[r0, c0 + 1] * fc
        bottom = z[r0 + 1, c0] * (1 - fc) + z[r0 + 1, c0 + 1] * fc
        return top * (1 - fr) + bottom * fr


@dataclass(frozen=True)
class TerrainRequest:
    """What grid to build: local frame, AOI, node spacing and how to treat the source."""

    frame: LocalFrame
    aoi_local: shapely.Geometry
    cell_m: float
    margin_m: float
    z_unit: str = "auto"
    resampling: str = "auto"
    max_fill_m: float = 25.0


@contextlib.contextmanager
def open_raster(source):
    """Open a path, URL or in-memory dataset, turning GDAL failures into ``SiteError``."""
    if isinstance(source, rasterio.io.DatasetReaderBase):
        yield source
        return
    text = os.fspath(source)
    is_url = text.startswith(("http://", "https://", "/vsi"))
    if not is_url and not Path(text).exists():
        raise SiteFileError(f"Terrain file '{text}' does not exist: check site.dem in the job file.")
    try:
        ds = rasterio.open(text)
    except RasterioError as exc:
        what = "could not be fetched or is not a raster" if is_url else "is not a raster GDAL can read"
        raise SiteFileError(f"Terrain source '{text}' {what}: give a GeoTIFF/COG path or URL ({exc}).") from exc
    with ds:
        yield ds


def load_terrain(source, request: TerrainRequest) -> tuple[TerrainGrid, list[str]]:
    """Read a DEM/DSM and resample it onto the local grid covering the AOI bbox plus margin.

    Returns the grid and notes a user should read (unit conversions, filled holes).
    """
    with open_raster(source) as ds:
        label = _label(source, ds)
        if ds.crs is None:
            raise SiteError(
                f"Terrain '{label}' has no coordinate reference system: assign one "
                "(e.g. gdal_edit.py -a_srs EPSG:XXXX) and try again."
            )
        _check_coverage(ds, request, label)
        notes: list[str] = []
        z_factor = _vertical_factor(ds, request.z_unit, label, notes)
        dst_transform, shape = _grid_for(request)
        src, src_transform = _read_window(ds, request, dst_transform, shape)
        src_cell_m = _source_cell_m(ds, request.frame)
        method = _resampling(request.resampling, src_cell_m, request.cell_m, notes)
        heights = np.full(shape, np.nan, np.float64)
        reproject(
            source=src,
            destination=heights,
            src_transform=src_transform,
            src_crs=ds.crs,
            src_nodata=np.nan,
            dst_transform=dst_transform,
            dst_crs=request.frame.crs.to_wkt(),
            dst_nodata=np.nan,
            resampling=method,
            tolerance=0.0,
        )
    heights *= z_factor
    heights = _fill_nodata(heights, request, label, notes)
    grid = TerrainGrid(
        heights_m=heights,
        x0_m=dst_transform.c + request.cell_m / 2,
        y0_m=dst_transform.f - request.cell_m / 2,
        cell_m=float(request.cell_m),
        epsg=request.frame.epsg,
        max_coarsened=method == Resampling.max and src_cell_m < request.cell_m / 1.5,
    )
    return grid, notes


def _label(source, ds) -> str:
    if isinstance(source, rasterio.io.DatasetReaderBase):
        return ds.name
    return os.fspath(source)


def _grid_for(request: TerrainRequest) -> tuple[Affine, tuple[int, int]]:
    """Transform and shape of the local grid: AOI bbox + margin, snapped to the cell size."""
    c = request.cell_m
    xmin, ymin, xmax, ymax = request.aoi_local.bounds
    m = request.margin_m
    x_left = math.floor((xmin - m) / c) * c
    y_top = math.ceil((ymax + m) / c) * c
    nx = int(math.ceil((xmax + m - x_left) / c)) + 1
    ny = int(math.ceil((y_top - (ymin - m)) / c)) + 1
    return Affine(c, 0.0, x_left - c / 2, 0.0, -c, y_top + c / 2), (ny, nx)


def _footprint_local(ds, frame: LocalFrame) -> shapely.Geometry:
    """The raster's extent as a polygon in the local frame (edges densified before projecting)."""
    box = shapely.box(*ds.bounds)
    step = max(ds.bounds.right - ds.bounds.left, ds.bounds.top - ds.bounds.bottom) / 64
    dense = shapely.segmentize(box, step)
    geom = transform_geom(ds.crs, frame.crs.to_wkt(), shapely.geometry.mapping(dense))
    return shapely.geometry.shape(geom)


def _check_coverage(ds, request: TerrainRequest, label: str) -> None:
    footprint = _footprint_local(ds, request.frame)
    aoi = request.aoi_local
    share = footprint.intersection(aoi).area / aoi.area
    if share <= 0.0:
        raise SiteError(
            f"Terrain '{label}' does not overlap the AOI at all: check that the DEM and the AOI "
            "are of the same place."
        )
    if share < 1.0 - 1e-6:
        raise SiteError(
            f"Terrain '{label}' covers only {100 * share:.1f}% of the AOI: use a DEM that covers "
            "the whole area or shrink the AOI."
        )


def _vertical_factor(ds, z_unit: str, label: str, notes: list[str]) -> float:
    """Metres per height unit: named by the user, or read from the CRS."""
    if z_unit != "auto":
        return Z_UNITS[z_unit]
    crs = CRS.from_wkt(ds.crs.to_wkt())
    if crs.is_compound and len(crs.sub_crs_list) > 1:
        axis = crs.sub_crs_list[1].axis_info[0]
        factor = float(axis.unit_conversion_factor)
        if factor != 1.0:
            notes.append(f"heights converted from {axis.unit_name} to metres (vertical CRS of '{label}')")
        return factor
    horizontal = crs.sub_crs_list[0] if crs.is_compound else crs
    if horizontal.is_projected:
        axis = horizontal.axis_info[0]
        factor = float(axis.unit_conversion_factor)
        if factor != 1.0:
            notes.append(
                f"heights of '{label}' taken to be in {axis.unit_name} like its horizontal axes "
                "and converted to metres (set site.z_unit to override)"
            )
        return factor
    return 1.0


def _source_cell_m(ds, frame: LocalFrame) -> float:
    """Approximate source cell size in metres at the raster centre."""
    crs = CRS.from_wkt(ds.crs.to_wkt())
    res_x, res_y = ds.res
    if crs.is_geographic:
        lat = 0.5 * (ds.bounds.top + ds.bounds.bottom)
        return float(min(res_y * 111_320.0, res_x * 111_320.0 * math.cos(math.radians(lat))))
    factor = float(crs.axis_info[0].unit_conversion_factor) if crs.axis_info else 1.0
    return float(min(res_x, res_y) * factor)


def _resampling(name: str, src_cell_m: float, dst_cell_m: float, notes: list[str]) -> Resampling:
    if name != "auto":
        return Resampling[name]
    if src_cell_m < dst_cell_m / 1.5:
        # A DSM coarsened by point sampling can drop a thin wall between two nodes; the maximum
        # over each cell never underestimates an obstacle, which is what clearance needs.
        notes.append(
            f"terrain coarsened from {src_cell_m:.2f} m to {dst_cell_m:g} m cells by the maximum "
            "height in each cell, so no obstacle is lost"
        )
        return Resampling.max
    return Resampling.bilinear


def _read_window(ds, request: TerrainRequest, dst_transform: Affine, shape) -> tuple[np.ndarray, Affine]:
    """Read the part of band 1 that the local grid needs, nodata as NaN."""
    ny, nx = shape
    c = request.cell_m
    left, top = dst_transform.c, dst_transform.f
    local_box = shapely.box(left - c, top - ny * c - c, left + nx * c + c, top + c)
    geom = transform_geom(request.frame.crs.to_wkt(), ds.crs, shapely.geometry.mapping(shapely.segmentize(local_box, c * 8)))
    bounds = shapely.geometry.shape(geom).bounds
    win = from_bounds(*bounds, transform=ds.transform)
    pad = 3
    col0 = max(int(math.floor(win.col_off)) - pad, 0)
    row0 = max(int(math.floor(win.row_off)) - pad, 0)
    col1 = min(int(math.ceil(win.col_off + win.width)) + pad, ds.width)
    row1 = min(int(math.ceil(win.row_off + win.height)) + pad, ds.height)
    window = Window(col0, row0, max(col1 - col0, 1), max(row1 - row0, 1))
    try:
        data = ds.read(1, window=window, masked=True).astype(np.float64)
    except RasterioError as exc:
        raise SiteFileError(f"Terrain '{ds.name}' could not be read ({exc}): check the file is complete.") from exc
    values = data.filled(np.nan)
    values[~np.isfinite(values)] = np.nan
    return values, ds.window_transform(window)


def _fill_nodata(heights: np.ndarray, request: TerrainRequest, label: str, notes: list[str]) -> np.ndarray:
    """Interpolate small holes; pad the margin past the raster's edge; refuse holes in the AOI."""
    missing = ~np.isfinite(heights)
    if not missing.any():
        return heights
    ny, nx = heights.shape
    inside = _aoi_mask(request, heights.shape)
    if missing[inside].all() or missing.all():
        raise SiteError(
            f"Terrain '{label}' has only nodata cells over the AOI: check the DEM's nodata value "
            "or use another DEM."
        )
    search_cells = max(request.max_fill_m / request.cell_m, 1.0)
    filled = rasterio.fill.fillnodata(
        heights.copy(), mask=(~missing).astype(np.uint8), max_search_distance=search_cells
    )
    filled[~np.isfinite(filled)] = np.nan
    still = ~np.isfinite(filled)
    holes_in_aoi = missing & inside
    if (still & inside).any():
        share = 100.0 * (still & inside).sum() / inside.sum()
        raise SiteError(
            f"Terrain '{label}' has nodata holes wider than site.max_fill_m = {request.max_fill_m:g} m "
            f"over {share:.1f}% of the AOI: fill them (e.g. gdal_fillnodata.py) or raise site.max_fill_m."
        )
    if holes_in_aoi.any():
        share = 100.0 * holes_in_aoi.sum() / inside.sum()
        notes.append(f"filled {int(holes_in_aoi.sum())} nodata cells ({share:.2f}% of the AOI) by interpolation")
    if still.any():
        # Margin cells beyond the raster only serve occlusion: extend the nearest edge height.
        idx = ndimage.distance_transform_edt(still, return_distances=False, return_indices=True)
        filled = filled[tuple(idx)]
        notes.append(f"{int(still.sum())} margin cells beyond the terrain's edge padded with the nearest height")
    return filled


def _aoi_mask(request: TerrainRequest, shape) -> np.ndarray:
    """(ny, nx) bool: grid nodes inside the AOI."""
    ny, nx = shape
    transform, _ = _grid_for(request)
    xs = transform.c + request.cell_m * (np.arange(nx) + 0.5)
    ys = transform.f - request.cell_m * (np.arange(ny) + 0.5)
    gx, gy = np.meshgrid(xs, ys)
    return shapely.contains_xy(request.aoi_local, gx, gy)
