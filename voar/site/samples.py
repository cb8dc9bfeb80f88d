"""Surface samples: the points a survey must reconstruct, with outward normals and areas.

Ground and roofs are sampled once per grid node inside the AOI, at the centre of its pixel.  Where two neighbouring nodes
differ by more than a wall-sized step, the DSM holds a vertical face (a wall, a tank, a terrace
riser) that a nadir grid misses; those faces are sampled too, at the same spacing up the face.
Every sample lies on the DSM's surface as the line of sight sees it (``voar.site.surface``:
node samples on their pixels, wall samples on the vertical faces between them), so a line of sight
from it starts in free space once offset along its normal.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
from scipy import ndimage

from voar.site.surface import (
    StepSurface,
    face_crossings,
    face_normals_xy,
    pixel_centroids,
    pixel_height,
    step_face_normals,
    step_surface,
    wall_step_m,
)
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


def make_samples(
    grid: TerrainGrid,
    aoi_local: shapely.Geometry,
    wall_slope_deg: float = 50.0,
    roof_min_m: float = 2.0,
    roof_window_m: float = 20.0,
    surface: StepSurface | None = None,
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
    surface : StepSurface, optional
        The grid's step surface (built with ``wall_slope_deg``), if the caller holds it.
    """
    step = wall_step_m(grid.cell_m, wall_slope_deg)
    if surface is None:
        surface = step_surface(grid.heights_m, grid.cell_m, wall_slope_deg, grid.max_coarsened)
    parts = [_node_samples(grid, aoi_local, surface, roof_min_m, roof_window_m)]
    parts.append(_wall_samples(grid, aoi_local, step, 1, surface))
    parts.append(_wall_samples(grid, aoi_local, step, 0, surface))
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


def _node_samples(
    grid: TerrainGrid, aoi_local: shapely.Geometry, surface: StepSurface, roof_min_m: float, roof_window_m: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One sample per node inside the AOI, at its pixel's centre; normals from the pixel's slope.

    Away from steps the pixel's centre is the node.  Beside a step the pixel ends at the
    fitted faces, and its centre is where that node's ground or roof most likely is: on the
    mill's coarsened DSM, standing there instead of on the node lifts the demo plan's roof
    agreement with the truth from 98.9 % to 99.4 % (a thin wall's top is rarely centred on
    its cell).
    """
    z = grid.heights_m
    c = grid.cell_m
    gx_m, gy_m = np.meshgrid(grid.xs_m, grid.ys_m)
    share = _cell_share_inside(aoi_local, gx_m, gy_m, c)
    # Ground the raster does not know is not surveyed (site.nodata = "exclude").
    inside = (share > 0.0) & grid.known
    dzdx = surface.grad_col / c
    # Rows run south, so the change per row is minus the northward slope.
    dzdy = -surface.grad_row / c
    stretch = np.sqrt(1.0 + dzdx**2 + dzdy**2)
    normal = np.stack([-dzdx, -dzdy, np.ones_like(z)], axis=-1) / stretch[..., None]
    window = max(int(round(roof_window_m / c)), 1)
    raised = z - ndimage.grey_opening(z, size=(window, window), mode="nearest")
    kind = np.where(raised > roof_min_m, KIND_ROOF, KIND_GROUND)
    # Beside a step a node's surface is its pixel, inside the fitted faces: stand there.
    col, row, _ = pixel_centroids(surface)
    rr, cc = np.indices(z.shape)
    x = grid.xs_m[0] + col * c
    y = grid.ys_m[0] - row * c
    xyz = np.stack([x, y, pixel_height(surface, z, rr, cc, col, row)], axis=-1)
    return xyz[inside], normal[inside], (c * c * share * stretch)[inside], kind[inside]


def _cell_share_inside(aoi_local: shapely.Geometry, gx_m: np.ndarray, gy_m: np.ndarray, c: float) -> np.ndarray:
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


def _wall_samples(
    grid: TerrainGrid, aoi_local: shapely.Geometry, step: float, axis: int, surface: StepSurface
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Samples up the faces between neighbouring nodes that step by more than ``step``.

    ``axis=1`` handles faces between columns, ``axis=0`` between rows.  Each crossing's face
    is the step surface's (``voar.site.surface``): the pixel edge between the two nodes, which
    follows the wall's bearing.  Its samples stand where that face crosses the line between
    the nodes, spaced a cell up it from the low pixel's height to the high one's, with the
    face's own area.  The normal is the face's, or on a DSM coarsened by the maximum the
    wall's smoothed direction (``step_face_normals``).  Measured against true scenes
    (``benchmarks/visibility.py``): on the mill's coarsened DSM the face normals would cost
    4 pp of agreement on oblique walls, on Amsterdam's native one the smoothed ones 4 pp.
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
    low_r, low_c = np.where(rising, rows, r1), np.where(rising, cols, c1)
    high_r, high_c = np.where(rising, r1, rows), np.where(rising, c1, cols)
    # Unit step from the low node towards the high node, in local x/y.
    if axis == 1:
        to_high = np.stack([np.where(rising, 1.0, -1.0), np.zeros_like(dz)], axis=-1)
    else:
        to_high = np.stack([np.zeros_like(dz), np.where(rising, -1.0, 1.0)], axis=-1)
    face_col, face_row, face_len = face_crossings(surface, rows, cols, axis)
    x = grid.x0_m + c * face_col
    y = grid.y0_m - c * face_row
    known = grid.known
    inside = shapely.contains_xy(aoi_local, x, y) & known[rows, cols] & known[r1, c1]
    if not inside.any():
        return empty
    if grid.max_coarsened:
        # Coarsening by the maximum snaps a thin wall to whole cells: the faces' jags are its
        # artefact, and the wall's smoothed direction is the better normal.
        normal_xy = step_face_normals(z, step, rows, cols, axis, -to_high)
    else:
        # At the data's own resolution the faces are what was measured (and follow the wall's
        # smoothed direction wherever it runs straight).
        normal_xy = face_normals_xy(surface, rows, cols, axis, -to_high)
    z_low = pixel_height(surface, z, low_r, low_c, face_col, face_row)
    z_high = pixel_height(surface, z, high_r, high_c, face_col, face_row)
    sel = np.nonzero(inside)[0]
    n_up = np.maximum(np.rint(np.abs(z_high[sel] - z_low[sel]) / c).astype(np.intp), 1)
    which = np.repeat(sel, n_up)
    k = np.concatenate([np.arange(n) for n in n_up])
    frac = (k + 0.5) / np.repeat(n_up, n_up)
    xyz = np.stack([x[which], y[which], z_low[which] + frac * (z_high[which] - z_low[which])], axis=-1)
    normal = np.concatenate([normal_xy[which], np.zeros((which.size, 1))], axis=1)
    area = c * face_len[which] * np.abs(z_high[which] - z_low[which]) / np.repeat(n_up, n_up)
    return xyz, normal, area, np.full(which.size, KIND_WALL, np.int8)
