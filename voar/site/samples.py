"""Surface samples: the points a survey must reconstruct, with outward normals and areas.

Ground and roofs are sampled at every grid node inside the AOI.  Where two neighbouring nodes
differ by more than a wall-sized step, the DSM holds a vertical face (a wall, a tank, a terrace
riser) that a nadir grid misses; those faces are sampled too, at the same spacing up the face.
Every sample lies on the bilinear DSM surface, so a line-of-sight test against the same surface
starts in free space once offset along its normal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from scipy import ndimage

from voar.site.terrain import TerrainGrid

KIND_GROUND = 0
KIND_ROOF = 1
KIND_WALL = 2
KIND_NAMES = {KIND_GROUND: "ground", KIND_ROOF: "roof", KIND_WALL: "wall"}


@dataclass(frozen=True)
class SurfaceSamples:
    """Points to reconstruct.

    Attributes
    ----------
    xyz : (n, 3) float64
        Local coordinates (m).
    normal : (n, 3) float64
        Outward unit normals.
    area_m2 : (n,) float64
        Surface area each sample stands for.
    kind : (n,) int8
        ``KIND_GROUND``, ``KIND_ROOF`` or ``KIND_WALL``.
    """

    xyz: np.ndarray
    normal: np.ndarray
    area_m2: np.ndarray
    kind: np.ndarray

    @property
    def n(self) -> int:
        return int(self.xyz.shape[0])

    def counts_by_kind(self) -> dict[str, int]:
        return {name: int((self.kind == k).sum()) for k, name in KIND_NAMES.items()}

    def area_by_kind(self) -> dict[str, float]:
        return {name: float(self.area_m2[self.kind == k].sum()) for k, name in KIND_NAMES.items()}


def wall_step_m(cell_m: float, wall_slope_deg: float) -> float:
    """Height difference between neighbouring nodes above which the surface is a wall."""
    return cell_m * math.tan(math.radians(wall_slope_deg))


def make_samples(
    grid: TerrainGrid,
    aoi_local: shapely.Geometry,
    wall_slope_deg: float = 50.0,
    roof_min_m: float = 2.0,
    roof_window_m: float = 20.0,
) -> SurfaceSamples:
    """Sample the DSM inside the AOI: ground/roof nodes plus vertical faces.

    Parameters
    ----------
    grid : TerrainGrid
        The DSM in the local frame.
    aoi_local : shapely geometry
        AOI in local metres.
    wall_slope_deg : float
        A step between neighbouring nodes steeper than this is a vertical face.
    roof_min_m, roof_window_m : float
        A node standing more than ``roof_min_m`` above the morphological opening of the DSM
        (window ``roof_window_m``) is a roof (top of a structure) rather than ground.
    """
    step = wall_step_m(grid.cell_m, wall_slope_deg)
    parts = [_node_samples(grid, aoi_local, step, roof_min_m, roof_window_m)]
    parts.append(_wall_samples(grid, aoi_local, step, axis=1))
    parts.append(_wall_samples(grid, aoi_local, step, axis=0))
    xyz = np.concatenate([p[0] for p in parts])
    normal = np.concatenate([p[1] for p in parts])
    area = np.concatenate([p[2] for p in parts])
    kind = np.concatenate([p[3] for p in parts]).astype(np.int8)
    return SurfaceSamples(
        xyz=np.ascontiguousarray(xyz),
        normal=np.ascontiguousarray(normal),
        area_m2=np.ascontiguousarray(area),
        kind=kind,
    )


def _node_samples(grid, aoi_local, step, roof_min_m, roof_window_m):
    """One sample per node inside the AOI; normals from the non-step neighbour differences."""
    z = grid.heights_m
    c = grid.cell_m
    ny, nx = z.shape
    gx_m, gy_m = np.meshgrid(grid.xs_m, grid.ys_m)
    share = _cell_share_inside(aoi_local, gx_m, gy_m, c)
    inside = share > 0.0
    dzdx = step_free_slope(z, step, axis=1) / c
    # Rows run south, so the row difference is minus the northward slope.
    dzdy = -step_free_slope(z, step, axis=0) / c
    stretch = np.sqrt(1.0 + dzdx**2 + dzdy**2)
    normal = np.stack([-dzdx, -dzdy, np.ones_like(z)], axis=-1) / stretch[..., None]
    window = max(int(round(roof_window_m / c)), 1)
    raised = z - ndimage.grey_opening(z, size=(window, window), mode="nearest")
    kind = np.where(raised > roof_min_m, KIND_ROOF, KIND_GROUND)
    xyz = np.stack([gx_m, gy_m, z], axis=-1)
    return xyz[inside], normal[inside], (c * c * share * stretch)[inside], kind[inside]


def _cell_share_inside(aoi_local, gx_m, gy_m, c) -> np.ndarray:
    """Share of each node's cell (the square of side c around it) that lies inside the AOI.

    Summed over nodes this gives the AOI's area exactly, so area-weighted coverage is a share
    of the real surface, not of a node count.
    """
    share = shapely.contains_xy(aoi_local, gx_m, gy_m).astype(np.float64)
    band = shapely.buffer(aoi_local.boundary, c * 0.75, cap_style="square")
    near = shapely.contains_xy(band, gx_m, gy_m)
    h = c / 2
    cells = shapely.box(gx_m[near] - h, gy_m[near] - h, gx_m[near] + h, gy_m[near] + h)
    share[near] = shapely.area(shapely.intersection(cells, aoi_local)) / (c * c)
    return share


def step_free_slope(z: np.ndarray, step: float, axis: int) -> np.ndarray:
    """Mean of the forward and backward differences along an axis, ignoring wall steps.

    Divided by the cell size this is the slope of the ground or roof a node stands on.
    """
    d = np.diff(z, axis=axis)
    ok = np.abs(d) <= step
    d = np.where(ok, d, 0.0)
    pad_lo = [(0, 0), (0, 0)]
    pad_hi = [(0, 0), (0, 0)]
    pad_lo[axis] = (1, 0)
    pad_hi[axis] = (0, 1)
    back, back_ok = np.pad(d, pad_lo), np.pad(ok, pad_lo)
    fwd, fwd_ok = np.pad(d, pad_hi), np.pad(ok, pad_hi)
    count = back_ok.astype(float) + fwd_ok.astype(float)
    return np.where(count > 0, (back + fwd) / np.maximum(count, 1.0), 0.0)


def _wall_samples(grid, aoi_local, step, axis: int):
    """Samples up the faces between neighbouring nodes that step by more than ``step``.

    ``axis=1`` handles faces between columns (normals east/west), ``axis=0`` between rows.
    """
    z = grid.heights_m
    c = grid.cell_m
    d = np.diff(z, axis=axis)
    rows, cols = np.nonzero(np.abs(d) > step)
    empty = (np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0), np.zeros(0, np.int8))
    if rows.size == 0:
        return empty
    r1, c1 = (rows, cols + 1) if axis == 1 else (rows + 1, cols)
    dz = d[rows, cols]
    rising = dz > 0  # the second node is the high one
    low_r = np.where(rising, rows, r1)
    low_c = np.where(rising, cols, c1)
    # Unit step from the low node towards the high node, in local x/y.
    if axis == 1:
        to_high = np.stack([np.where(rising, 1.0, -1.0), np.zeros_like(dz)], axis=-1)
    else:
        to_high = np.stack([np.zeros_like(dz), np.where(rising, -1.0, 1.0)], axis=-1)
    mid_x = grid.x0_m + c * (0.5 * (cols + c1))
    mid_y = grid.y0_m - c * (0.5 * (rows + r1))
    inside = shapely.contains_xy(aoi_local, mid_x, mid_y)
    if not inside.any():
        return empty
    normal_xy = step_face_normals(z, step, rows, cols, axis, -to_high)
    # A face of normal n crosses (|nx| + |ny|) / cell grid edges per metre, so each crossing
    # stands for cell / (|nx| + |ny|) metres of face: the total face area stays right.
    width_m = c / (np.abs(normal_xy[:, 0]) + np.abs(normal_xy[:, 1]))
    sel = np.nonzero(inside)[0]
    height = np.abs(dz[sel])
    n_up = np.maximum(np.rint(height / c).astype(np.intp), 1)
    which = np.repeat(sel, n_up)
    k = np.concatenate([np.arange(n) for n in n_up])
    frac = (k + 0.5) / np.repeat(n_up, n_up)
    lo_x = grid.x0_m + c * low_c[which]
    lo_y = grid.y0_m - c * low_r[which]
    z_lo = z[low_r[which], low_c[which]]
    xyz = np.stack(
        [lo_x + frac * c * to_high[which, 0], lo_y + frac * c * to_high[which, 1], z_lo + frac * np.abs(dz[which])],
        axis=-1,
    )
    normal = np.concatenate([normal_xy[which], np.zeros((which.size, 1))], axis=1)
    area = width_m[which] * np.abs(dz[which]) / np.repeat(n_up, n_up)
    return xyz, normal, area, np.full(which.size, KIND_WALL, np.int8)


def step_face_normals(z: np.ndarray, step: float, rows: np.ndarray, cols: np.ndarray, axis: int, outward_axis: np.ndarray) -> np.ndarray:
    """Outward horizontal unit normal of the vertical face at each step crossing.

    Crossing k lies between node (rows[k], cols[k]) and its neighbour along ``axis`` (1: the
    next column, 0: the next row); ``outward_axis`` (k, 2) is the grid axis pointing from
    the high node to the low one.  The normal is the main direction of the DSM's structure
    tensor (the gradient of the DSM smoothed over one cell, its outer products averaged over
    two), turned to point away from the high node.  Along a straight wall that is the
    wall's normal whatever its bearing, and unlike an averaged gradient it holds on thin
    walls and rings, whose two faces' gradients cancel.  Measured on the mill's walls, 20
    degrees off the grid: median error 2.3 degrees, p90 8 (snapped to the grid axis: 20).
    Where the direction turns more than 80 degrees from the crossing's axis, or the crossing
    lies on a run of ``AXIS_RUN`` or more along the axis, the axis is kept.
    """
    gx, gy = _smoothed_gradient(z)
    jxx = ndimage.gaussian_filter(gx * gx, sigma=TENSOR_SIGMA_CELLS, mode="nearest")
    jxy = ndimage.gaussian_filter(gx * gy, sigma=TENSOR_SIGMA_CELLS, mode="nearest")
    jyy = ndimage.gaussian_filter(gy * gy, sigma=TENSOR_SIGMA_CELLS, mode="nearest")
    r1, c1 = (rows, cols + 1) if axis == 1 else (rows + 1, cols)
    a = 0.5 * (jxx[rows, cols] + jxx[r1, c1])
    b = 0.5 * (jxy[rows, cols] + jxy[r1, c1])
    d = 0.5 * (jyy[rows, cols] + jyy[r1, c1])
    theta = 0.5 * np.arctan2(2.0 * b, a - d)
    normal = np.stack([np.cos(theta), np.sin(theta)], axis=-1)
    along = (normal * outward_axis).sum(axis=1)
    normal = normal * np.where(along < 0, -1.0, 1.0)[:, None]
    usable = np.abs(along) > math.cos(math.radians(80.0))
    # A long run of parallel crossings is a face along the axis (a box side, up to its
    # corners, where the tensor blends the two faces); walls 10 degrees or more off the
    # axis cross in runs of at most 5.
    usable &= ~on_axis_run(z, step, rows, cols, axis)
    return np.where(usable[:, None], normal, outward_axis)


#: Crossings on a run at least this long along the axis keep the axis as their normal.
AXIS_RUN = 6
def on_axis_run(z: np.ndarray, step: float, rows: np.ndarray, cols: np.ndarray, axis: int) -> np.ndarray:
    """Whether each step crossing lies on a run of ``AXIS_RUN`` or more parallel crossings."""
    d = np.diff(z, axis=axis)
    stepping = np.where(np.abs(d) > step, np.sign(d), 0.0)
    return _run_length(stepping, along=1 - axis)[rows, cols] >= AXIS_RUN


#: Smoothing of the DSM before its gradient, and of the gradient's outer products (cells).
GRADIENT_SIGMA_CELLS = 1.0
TENSOR_SIGMA_CELLS = 2.0


def _smoothed_gradient(z: np.ndarray):
    """(d/dx, d/dy) of the DSM smoothed over ``GRADIENT_SIGMA_CELLS``, per cell (x east, y north)."""
    smooth = ndimage.gaussian_filter(np.asarray(z, np.float64), sigma=GRADIENT_SIGMA_CELLS, mode="nearest")
    d_rows, d_cols = np.gradient(smooth)
    # Rows run south, so the row derivative is minus the northward one.
    return d_cols, -d_rows


def _run_length(stepping: np.ndarray, along: int) -> np.ndarray:
    """Length of the run of equal non-zero values each element belongs to, along an axis."""
    moved = np.moveaxis(stepping, along, -1)
    out = np.zeros(moved.shape, np.intp)
    for line, dest in zip(moved.reshape(-1, moved.shape[-1]), out.reshape(-1, moved.shape[-1])):
        nz = np.nonzero(line)[0]
        if nz.size == 0:
            continue
        breaks = np.nonzero((np.diff(nz) != 1) | (np.diff(line[nz]) != 0))[0] + 1
        for seg in np.split(nz, breaks):
            dest[seg] = seg.size
    return np.moveaxis(out, -1, along)
