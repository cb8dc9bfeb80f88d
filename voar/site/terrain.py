"""DEM/DSM in any CRS -> a regular height grid in the local UTM frame.

Any raster GDAL opens works (GeoTIFF, COG, ``http(s)://`` through GDAL's network reader), in
projected metres, projected feet or geographic degrees.  Only the window around the AOI is
read, so a large COG over HTTP costs only the blocks the site needs.
"""

from __future__ import annotations

import contextlib
import math
import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeAlias

import numpy as np
import numpy.typing as npt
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

#: What ``open_raster`` opens: a path, a URL (``http(s)://``, ``/vsi...``) or an open rasterio dataset.
RasterSource: TypeAlias = str | os.PathLike[str] | rasterio.io.DatasetReaderBase

#: Vertical units a user may name, as metres per unit.
Z_UNITS = {"m": 1.0, "ft": 0.3048, "us-ft": 1200.0 / 3937.0}

#: What ``TerrainGrid.state`` says of a node: read from the raster, interpolated across a small
#: nodata hole, or not known at all (beyond the raster's edge, or in a hole too wide to fill).
MEASURED, FILLED, UNKNOWN = 0, 1, 2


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
    state : (ny, nx) uint8 or None
        ``MEASURED``, ``FILLED`` or ``UNKNOWN`` per node (None: every node measured).  An
        unknown node's height is only a stand-in that keeps it an occluder (``load_terrain``).
    """

    heights_m: np.ndarray
    x0_m: float
    y0_m: float
    cell_m: float
    epsg: int
    max_coarsened: bool = False
    state: np.ndarray | None = None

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

    @property
    def known(self) -> np.ndarray:
        """(ny, nx) bool: nodes whose height was measured or filled."""
        if self.state is None:
            return np.ones(self.shape, bool)
        return self.state != UNKNOWN

    @property
    def standable(self) -> np.ndarray:
        """(ny, nx) bool: nodes a camera may stand nearest to.

        A point's height comes from the four nodes around it, so a node qualifies only when it
        and its eight neighbours are known: then every point nearest to it is over known ground.
        """
        known = self.known
        if known.all():
            return known
        return ndimage.binary_erosion(known, structure=np.ones((3, 3), bool), border_value=1)

    def nearest_node(self, x_m: npt.ArrayLike, y_m: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """(row, col) of the node nearest each local point (clamped to the grid), any shape."""
        ny, nx = self.shape
        col = np.clip(np.rint((np.asarray(x_m, float) - self.x0_m) / self.cell_m), 0, nx - 1).astype(np.intp)
        row = np.clip(np.rint((self.y0_m - np.asarray(y_m, float)) / self.cell_m), 0, ny - 1).astype(np.intp)
        return row, col

    def height_at(self, x_m: npt.ArrayLike, y_m: npt.ArrayLike) -> np.ndarray:
        """Bilinear height at local points (clamped to the grid edge), any shape."""
        return self._bilinear(self.heights_m, x_m, y_m)

    def unknown_at(self, x_m: npt.ArrayLike, y_m: npt.ArrayLike) -> np.ndarray:
        """True where a point's height draws on an unknown node (``height_at``'s four), any shape."""
        if self.state is None:
            return np.zeros(np.broadcast(np.asarray(x_m), np.asarray(y_m)).shape, bool)
        return self._bilinear((self.state == UNKNOWN).astype(np.float64), x_m, y_m) > 0.0

    def _bilinear(self, z: np.ndarray, x_m: npt.ArrayLike, y_m: npt.ArrayLike) -> np.ndarray:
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
    #: Holes too wide to fill: refuse them ("fill") or leave them out of the survey ("exclude").
    nodata: str = "fill"


@contextlib.contextmanager
def open_raster(source: RasterSource) -> Iterator[Any]:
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


def load_terrain(source: RasterSource, request: TerrainRequest) -> tuple[TerrainGrid, list[str]]:
    """Read a DEM/DSM and resample it onto the local grid covering the AOI bbox plus margin.

    The margin stops where the raster does (a note says how far it was shrunk); what remains
    unknown (slivers of a raster not aligned with the local frame, holes left out with
    ``nodata = "exclude"``) is marked ``UNKNOWN`` in the grid's state.  Returns the grid and notes
    a user should read (unit conversions, filled holes, the margin).
    """
    with open_raster(source) as ds:
        label = _label(source, ds)
        if ds.crs is None:
            raise SiteError(
                f"Terrain '{label}' has no coordinate reference system: assign one (e.g. gdal_edit.py -a_srs EPSG:XXXX) and try again."
            )
        footprint = _footprint_local(ds, request.frame)
        _check_coverage(footprint, request, label)
        notes: list[str] = []
        z_factor = _vertical_factor(ds, request.z_unit, label, notes)
        dst_transform, shape, beyond = _grid_within(request, footprint, label, notes)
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
    heights[beyond] = np.nan
    heights, state = _fill_nodata(heights, beyond, request, dst_transform, label, notes)
    grid = TerrainGrid(
        heights_m=heights,
        x0_m=dst_transform.c + request.cell_m / 2,
        y0_m=dst_transform.f - request.cell_m / 2,
        cell_m=float(request.cell_m),
        epsg=request.frame.epsg,
        max_coarsened=method == Resampling.max and src_cell_m < request.cell_m / 1.5,
        state=state if (state != MEASURED).any() else None,
    )
    return grid, notes


def _label(source: RasterSource, ds: Any) -> str:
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


def _grid_within(
    request: TerrainRequest, footprint: shapely.Geometry, label: str, notes: list[str]
) -> tuple[Affine, tuple[int, int], np.ndarray]:
    """The grid of ``_grid_for`` with its margin cut back, side by side, to where the raster is.

    Sides are peeled one row or column at a time, the side with the most nodes beyond the raster
    first, never into the AOI's bounding box; nodes beyond the raster that remain (the corners
    of a raster turned against the local frame) come back as the ``beyond`` mask.
    Returns (transform, shape, beyond).
    """
    transform, (ny, nx) = _grid_for(request)
    c = request.cell_m
    xs = transform.c + c * (np.arange(nx) + 0.5)
    ys = transform.f - c * (np.arange(ny) + 0.5)
    gx, gy = np.meshgrid(xs, ys)
    beyond = ~shapely.contains_xy(footprint.buffer(c * 1e-6), gx, gy)
    if not beyond.any():
        return transform, (ny, nx), beyond
    xmin, ymin, xmax, ymax = request.aoi_local.bounds
    # The rows and columns of the AOI's own bounding box are never cut.
    keep_c0 = int(np.searchsorted(xs, xmin, side="right")) - 1
    keep_c1 = int(np.searchsorted(xs, xmax, side="left"))
    keep_r0 = int(np.searchsorted(-ys, -ymax, side="right")) - 1
    keep_r1 = int(np.searchsorted(-ys, -ymin, side="left"))
    r0, r1, c0, c1 = 0, ny - 1, 0, nx - 1
    while True:
        sides = {
            "north": beyond[r0, c0 : c1 + 1].sum() if r0 < keep_r0 else 0,
            "south": beyond[r1, c0 : c1 + 1].sum() if r1 > keep_r1 else 0,
            "west": beyond[r0 : r1 + 1, c0].sum() if c0 < keep_c0 else 0,
            "east": beyond[r0 : r1 + 1, c1].sum() if c1 > keep_c1 else 0,
        }
        side = max(sides, key=lambda k: sides[k])
        if sides[side] == 0:
            break
        if side == "north":
            r0 += 1
        elif side == "south":
            r1 -= 1
        elif side == "west":
            c0 += 1
        else:
            c1 -= 1
    kept = {
        "west": xmin - xs[c0],
        "south": ymin - ys[r1],
        "east": xs[c1] - xmax,
        "north": ys[r0] - ymax,
    }
    cut = {side: max(m, 0.0) for side, m in kept.items() if m < request.margin_m - c / 2}
    if cut:
        shrunk = ", ".join(f"{m:.0f} m on the {side}" for side, m in cut.items())
        notes.append(
            f"site.margin_m = {request.margin_m:g} m shrunk to {shrunk}: the terrain '{label}' ends there, "
            "and VOAR plans nothing over terrain it does not know"
        )
    cropped = transform * Affine.translation(c0, r0)
    return cropped, (r1 - r0 + 1, c1 - c0 + 1), beyond[r0 : r1 + 1, c0 : c1 + 1]


def _footprint_local(ds: Any, frame: LocalFrame) -> shapely.Geometry:
    """The raster's extent as a polygon in the local frame (edges densified before projecting)."""
    box = shapely.box(*ds.bounds)
    step = max(ds.bounds.right - ds.bounds.left, ds.bounds.top - ds.bounds.bottom) / 64
    dense = shapely.segmentize(box, step)
    geom = transform_geom(ds.crs, frame.crs.to_wkt(), shapely.geometry.mapping(dense))
    return shapely.geometry.shape(geom)


def _check_coverage(footprint: shapely.Geometry, request: TerrainRequest, label: str) -> None:
    aoi = request.aoi_local
    share = footprint.intersection(aoi).area / aoi.area
    if share <= 0.0:
        raise SiteError(f"Terrain '{label}' does not overlap the AOI at all: check that the DEM and the AOI are of the same place.")
    if share < 1.0 - 1e-6:
        raise SiteError(
            f"Terrain '{label}' covers only {100 * share:.1f}% of the AOI: use a DEM that covers the whole area or shrink the AOI."
        )


def _vertical_factor(ds: Any, z_unit: str, label: str, notes: list[str]) -> float:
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


def _source_cell_m(ds: Any, frame: LocalFrame) -> float:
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


def _read_window(ds: Any, request: TerrainRequest, dst_transform: Affine, shape: tuple[int, int]) -> tuple[np.ndarray, Affine]:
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


def _fill_nodata(
    heights: np.ndarray, beyond: np.ndarray, request: TerrainRequest, transform: Affine, label: str, notes: list[str]
) -> tuple[np.ndarray, np.ndarray]:
    """Interpolate small holes; leave wide ones to ``request.nodata``; mark what stays unknown.

    Returns the heights with no NaN left and the per-node state.  Unknown nodes (beyond the
    raster, or in holes too wide to fill) take the highest known height around each unknown
    patch: as an occluder or under a route, a made-up surface must not be lower than what
    could stand there.
    """
    state = np.full(heights.shape, MEASURED, np.uint8)
    missing = ~np.isfinite(heights)
    if not missing.any():
        return heights, state
    inside = _aoi_mask(request.aoi_local, transform, request.cell_m, heights.shape)
    if missing[inside].all() or missing.all():
        raise SiteError(f"Terrain '{label}' has only nodata cells over the AOI: check the DEM's nodata value or use another DEM.")
    search_cells = max(request.max_fill_m / request.cell_m, 1.0)
    filled = rasterio.fill.fillnodata(heights.copy(), mask=(~missing).astype(np.uint8), max_search_distance=search_cells)
    filled[~np.isfinite(filled) | beyond] = np.nan
    # A hole is filled whole or not at all: the rim of a lake interpolated from its shore is
    # no more known than its middle.
    holes, _ = ndimage.label(missing & ~beyond, structure=np.ones((3, 3), bool))
    too_wide = np.unique(holes[~np.isfinite(filled) & (holes > 0)])
    filled[np.isin(holes, too_wide[too_wide > 0])] = np.nan
    still = ~np.isfinite(filled)
    wide = still & inside
    if wide.any() and request.nodata != "exclude":
        share = 100.0 * wide.sum() / inside.sum()
        raise SiteError(
            f"Terrain '{label}' has nodata holes wider than site.max_fill_m = {request.max_fill_m:g} m "
            f"over {share:.1f}% of the AOI: fill them (e.g. gdal_fillnodata.py), raise site.max_fill_m, "
            'or set site.nodata = "exclude" to survey only what the raster knows.'
        )
    state[missing & ~still] = FILLED
    state[still] = UNKNOWN
    holes_in_aoi = missing & ~still & inside
    if holes_in_aoi.any():
        share = 100.0 * holes_in_aoi.sum() / inside.sum()
        notes.append(f"filled {int(holes_in_aoi.sum())} nodata cells ({share:.2f}% of the AOI) by interpolation")
    if wide.any():
        share = 100.0 * wide.sum() / inside.sum()
        notes.append(
            f'site.nodata = "exclude": {share:.1f}% of the AOI lies in nodata holes wider than site.max_fill_m = '
            f"{request.max_fill_m:g} m and is left out of the survey (coverage is of the known area); the holes "
            "stay in as occluders at the highest height around each"
        )
    margin_unknown = int((still & ~inside).sum())
    if margin_unknown:
        notes.append(
            f"{margin_unknown} margin cells beyond the terrain's edge or in wide holes are unknown: no camera stands "
            "over them, and routes across them climb (route.unknown_terrain)"
        )
    return _stand_in_heights(filled, still), state


def _stand_in_heights(heights: np.ndarray, unknown: np.ndarray) -> np.ndarray:
    """``heights`` with each connected unknown patch raised to the highest known node around it."""
    out = heights.copy()
    labels, count = ndimage.label(unknown, structure=np.ones((3, 3), bool))
    rim = ndimage.binary_dilation(unknown, structure=np.ones((3, 3), bool)) & ~unknown
    rim_labels = ndimage.grey_dilation(labels, size=(3, 3)) * rim
    known = np.where(np.isfinite(heights), heights, -np.inf)
    tops = ndimage.maximum(known, labels=rim_labels, index=np.arange(1, count + 1))
    tops = np.asarray(tops, float)
    tops[~np.isfinite(tops)] = np.nanmax(np.where(unknown, np.nan, heights))
    out[unknown] = tops[labels[unknown] - 1]
    return out


def _aoi_mask(aoi_local: shapely.Geometry, transform: Affine, cell_m: float, shape: tuple[int, int]) -> np.ndarray:
    """(ny, nx) bool: grid nodes inside the AOI."""
    ny, nx = shape
    xs = transform.c + cell_m * (np.arange(nx) + 0.5)
    ys = transform.f - cell_m * (np.arange(ny) + 0.5)
    gx, gy = np.meshgrid(xs, ys)
    return shapely.contains_xy(aoi_local, gx, gy)
