"""The DSM as a surface with vertical faces at its steps: what samples, kernels and truth share.

A DSM node stands for the ground or roof around it, a flat pixel tilted with the node's
step-free slope.  Where two neighbouring nodes differ by more than a wall-sized step the
surface has a vertical face between their pixels: a wall.  Left on the grid, an oblique wall
would be a staircase of pixel edges; so the pixel corners are fitted to the steps around them
(``fitted_corners``, as in dual contouring) and the faces run along the walls' own bearings.

``StepSurface`` holds that surface in grid units for the visibility kernels: per node its
height and slope, per pixel corner its fitted position, and which cells hold a step (only
those need the faces; elsewhere the bilinear DSM is kept).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage


@dataclass(frozen=True)
class StepSurface:
    """The DSM's surface with its steps, in grid units (columns east, rows south).

    Attributes
    ----------
    grad_col, grad_row : (ny, nx) float64
        Height change of each node's pixel per column and per row (step-free slope).
    corner_col, corner_row : (ny + 1, nx + 1) float64
        Fitted pixel corners: corner (i, j) is the north-west corner of node (i, j), near
        column j - 0.5 and row i - 0.5.
    step_cell : (ny - 1, nx - 1) uint8
        1 where the cell between nodes (r, c) and (r + 1, c + 1) has a step on an edge.
    top : (ny, nx) float64
        Highest point of each node's pixel, never below the node: block maxima of it bound
        the bilinear patches and the pixels alike, so the line of sight may skip a block.
    """

    grad_col: np.ndarray
    grad_row: np.ndarray
    corner_col: np.ndarray
    corner_row: np.ndarray
    step_cell: np.ndarray
    top: np.ndarray


def step_surface(heights: np.ndarray, cell_m: float, wall_slope_deg: float = 50.0, max_coarsened: bool = False) -> StepSurface:
    """The step surface of a DSM (``heights`` row 0 north, ``cell_m`` metres per cell).

    ``max_coarsened``: the DSM was coarsened by the maximum in each cell, so its walls stand
    inside the raised cells (``MAX_COARSENED_INSET``).
    """
    z = np.asarray(heights, dtype=np.float64)
    ny, nx = z.shape
    step = wall_step_m(cell_m, wall_slope_deg)
    grad_col = step_free_slope(z, step, axis=1, limited=max_coarsened)
    grad_row = step_free_slope(z, step, axis=0, limited=max_coarsened)
    corner_col, corner_row = fitted_corners(z, step, face_inset(max_coarsened))
    steps_h = np.abs(np.diff(z, axis=1)) > step  # (ny, nx - 1)
    steps_v = np.abs(np.diff(z, axis=0)) > step  # (ny - 1, nx)
    step_cell = (steps_h[:-1, :] | steps_h[1:, :] | steps_v[:, :-1] | steps_v[:, 1:]).astype(np.uint8)
    top = z.copy()
    rows, cols = np.meshgrid(np.arange(ny), np.arange(nx), indexing="ij")
    for di, dj in ((0, 0), (0, 1), (1, 1), (1, 0)):
        corner_z = (
            z + grad_col * (corner_col[di : di + ny, dj : dj + nx] - cols) + grad_row * (corner_row[di : di + ny, dj : dj + nx] - rows)
        )
        top = np.maximum(top, corner_z)
    return StepSurface(
        grad_col=np.ascontiguousarray(grad_col),
        grad_row=np.ascontiguousarray(grad_row),
        corner_col=np.ascontiguousarray(corner_col),
        corner_row=np.ascontiguousarray(corner_row),
        step_cell=np.ascontiguousarray(step_cell),
        top=np.ascontiguousarray(top),
    )


def face_inset(max_coarsened: bool) -> float:
    """How far (cells) faces stand inside their high cell: see ``MAX_COARSENED_INSET``."""
    return MAX_COARSENED_INSET if max_coarsened else 0.0


def face_crossings(surface: StepSurface, rows: np.ndarray, cols: np.ndarray, axis: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where each crossing's face meets the line between its nodes, and the face's length.

    Crossing k is between node (rows[k], cols[k]) and the next node along ``axis``; its face
    is the pixel edge between them, from one fitted corner to the next.  Returns (col, row,
    length) in grid units.
    """
    if axis == 1:
        a = (rows, cols + 1)
        b = (rows + 1, cols + 1)
    else:
        a = (rows + 1, cols)
        b = (rows + 1, cols + 1)
    ac, ar = surface.corner_col[a], surface.corner_row[a]
    bc, br = surface.corner_col[b], surface.corner_row[b]
    if axis == 1:
        w = (rows - ar) / (br - ar)
        col, row = ac + w * (bc - ac), rows.astype(np.float64)
    else:
        w = (cols - ac) / (bc - ac)
        col, row = cols.astype(np.float64), ar + w * (br - ar)
    return col, row, np.hypot(bc - ac, br - ar)


def face_normals_xy(surface: StepSurface, rows: np.ndarray, cols: np.ndarray, axis: int, outward_axis: np.ndarray) -> np.ndarray:
    """(k, 2) unit normal (x east, y north) of each crossing's face, on ``outward_axis``'s side."""
    a = (rows, cols + 1) if axis == 1 else (rows + 1, cols)
    b = (rows + 1, cols + 1)
    d_col = surface.corner_col[b] - surface.corner_col[a]
    d_row = surface.corner_row[b] - surface.corner_row[a]
    # Along the face in x/y is (d_col, -d_row); a normal to it is (-d_row, -d_col).
    n = np.stack([-d_row, -d_col], axis=-1)
    n /= np.linalg.norm(n, axis=1)[:, None]
    return np.where(((n * outward_axis).sum(axis=1) < 0)[:, None], -n, n)


def pixel_height(
    surface: StepSurface, heights: np.ndarray, r: np.ndarray | np.integer, c: np.ndarray | np.integer, col: np.ndarray, row: np.ndarray
) -> np.ndarray:
    """Height of node (r, c)'s pixel plane at grid position (col, row)."""
    return heights[r, c] + surface.grad_col[r, c] * (col - c) + surface.grad_row[r, c] * (row - r)


def pixel_centroids(surface: StepSurface) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centre and area of every node's pixel, the quadrilateral of its fitted corners.

    Returns (col, row, area) (ny, nx) in grid units.  Away from steps the pixel is the
    node's cell, centred on it, of area 1; beside a step it is the part of the cell on the
    node's side of the fitted faces, and its centre is where the node's surface is likely.
    """
    cc, cr = surface.corner_col, surface.corner_row
    # Corners in order around the pixel: NW, NE, SE, SW.
    xs = np.stack([cc[:-1, :-1], cc[:-1, 1:], cc[1:, 1:], cc[1:, :-1]])
    ys = np.stack([cr[:-1, :-1], cr[:-1, 1:], cr[1:, 1:], cr[1:, :-1]])
    xn, yn = np.roll(xs, -1, axis=0), np.roll(ys, -1, axis=0)
    cross = xs * yn - xn * ys
    area2 = cross.sum(axis=0)
    col = ((xs + xn) * cross).sum(axis=0) / (3.0 * area2)
    row = ((ys + yn) * cross).sum(axis=0) / (3.0 * area2)
    return col, row, np.abs(area2) / 2.0


#: Where a DSM was coarsened by the maximum in each cell, a raised cell only says that the
#: structure reaches somewhere into it, so its wall is expected inside it, not on its edge:
#: faces then stand this many cells inside the high cell.  Measured on the mill (a 0.25 m
#: model coarsened to 1 m, its 0.3-0.5 m walls one or two cells wide), the demo plan's ground
#: agreement is 98.95 % at 0.15, 99.02 % at 0.2, 99.09 % at 0.3 (``voar simulate
#: --visibility-only``); roofs and walls move by 0.1 pp at most.
MAX_COARSENED_INSET = 0.3

#: Pull of a corner towards its cell's centre, against the fit to the crossings around it.
CORNER_PULL = 0.05
#: How far a corner may move from its cell's centre, in cells along each axis: a one-cell
#: ridge, inset from both sides, keeps a tenth of a cell.
CORNER_REACH = 0.45


def _crossing_points(rows: np.ndarray, cols: np.ndarray, t: np.ndarray, axis: int) -> np.ndarray:
    """(k, 2) points a fraction t along each crossing's node pair from (rows, cols), as x = col
    and y = -row (a frame east and north, so the face normals apply unchanged)."""
    if axis == 1:
        return np.stack([cols + t, -rows.astype(np.float64)], axis=-1)
    return np.stack([cols.astype(np.float64), -(rows + t)], axis=-1)


def _mid_level_crossing(z: np.ndarray, smooth: np.ndarray, r0: np.ndarray, c0: np.ndarray, r1: np.ndarray, c1: np.ndarray) -> np.ndarray:
    """Where along node pair (r0, c0)-(r1, c1), from 0 to 1, the smoothed DSM passes mid step."""
    mid = 0.5 * (z[r0, c0] + z[r1, c1])
    s0, s1 = smooth[r0, c0], smooth[r1, c1]
    span = s1 - s0
    t = np.where(np.abs(span) > 1e-9, (mid - s0) / np.where(np.abs(span) > 1e-9, span, 1.0), 0.5)
    return np.clip(t, 0.1, 0.9)


def fitted_corners(z: np.ndarray, step: float, inset: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(ny + 1, nx + 1) column and row of the pixel corners, each fitted to its cell's steps.

    The corner between nodes (i-1, j-1), (i-1, j), (i, j-1) and (i, j) minimises
    sum_k (n_k . (v - p_k))^2 + CORNER_PULL |v - centre|^2 over the crossings k on those four
    node pairs (n_k the face normal the surface samples use, p_k where the DSM smoothed over a
    cell passes the step's mid height, or the midpoint on a face along the grid axis): on a
    straight wall it lands on the wall's line, at a corner of two walls on their intersection.
    It is then kept within ``CORNER_REACH`` cell of the centre, so every pixel keeps its node
    and a little of the cell around it.  ``inset`` (cells) moves every crossing that far towards
    its high node: see ``MAX_COARSENED_INSET``.
    """
    ny, nx = z.shape
    jj, ii = np.meshgrid(np.arange(nx + 1), np.arange(ny + 1))
    centre_x = jj - 0.5
    centre_y = -(ii - 0.5)
    a = np.zeros((ny + 1, nx + 1, 2, 2))
    b = np.zeros((ny + 1, nx + 1, 2))
    smooth = ndimage.gaussian_filter(z, sigma=GRADIENT_SIGMA_CELLS, mode="nearest")
    parts = []
    for axis in (1, 0):
        d = np.diff(z, axis=axis)
        rows, cols = np.nonzero(np.abs(d) > step)
        if rows.size == 0:
            continue
        rising = d[rows, cols] > 0
        if axis == 1:
            outward = np.stack([np.where(rising, -1.0, 1.0), np.zeros(rows.size)], axis=-1)
            t = _mid_level_crossing(z, smooth, rows, cols, rows, cols + 1)
            touched = ((rows, cols + 1), (rows + 1, cols + 1))
        else:
            outward = np.stack([np.zeros(rows.size), np.where(rising, 1.0, -1.0)], axis=-1)
            t = _mid_level_crossing(z, smooth, rows, cols, rows + 1, cols)
            touched = ((rows + 1, cols), (rows + 1, cols + 1))
        n = step_face_normals(z, step, rows, cols, axis, outward)
        on_axis = on_axis_run(z, step, rows, cols, axis)
        parts.append((rows, cols, axis, n, t, on_axis, rising, touched))
    for rows, cols, axis, n, t, on_axis, rising, touched in parts:
        # A face along the axis (a box side) stays exactly half-way, as its normal stays on the axis.
        t = np.where(on_axis, 0.5, t)
        t = np.clip(t + np.where(rising, inset, -inset), 0.05, 0.95)
        mid = _crossing_points(rows, cols, t, axis)
        nn = n[:, :, None] * n[:, None, :]
        nnp = n * (n * mid).sum(axis=1, keepdims=True)
        for i, j in touched:
            np.add.at(a, (i, j), nn)
            np.add.at(b, (i, j), nnp)
    centre = np.stack([centre_x, centre_y], axis=-1)
    a = a + CORNER_PULL * np.eye(2)
    b = b + CORNER_PULL * centre
    fit = np.linalg.solve(a, b[..., None])[..., 0]
    fit = np.clip(fit, centre - CORNER_REACH, centre + CORNER_REACH)
    return fit[..., 0], -fit[..., 1]


def wall_step_m(cell_m: float, wall_slope_deg: float) -> float:
    """Height difference between neighbouring nodes above which the surface is a wall."""
    return cell_m * math.tan(math.radians(wall_slope_deg))


def step_free_slope(z: np.ndarray, step: float, axis: int, limited: bool = False) -> np.ndarray:
    """Mean of the forward and backward differences along an axis, ignoring wall steps.

    Divided by the cell size this is the slope of the ground or roof a node stands on.  A
    node above both neighbours with a wall step on one side is the top of a wall or a
    parapet: flat along the axis, not sloping down to the lower neighbour.

    ``limited`` (for a DSM coarsened by the maximum, where every step smaller than a wall
    shows as a one-cell ramp: a kerb, a parapet 0.6 m proud) takes the smaller of two
    differences of one sign and 0 at a kink, the minmod limiter of finite-volume schemes, so
    flat ground and roofs beside such a step stay flat.  On the mill that lifts the demo
    plan's roof agreement from 98.7 % to 98.9 %; on a DSM of the raster's own resolution
    (Amsterdam) the plain mean is better (roofs 99.5 % against 99.2 %), so it is not used there.
    """
    d = np.diff(z, axis=axis)
    ok = np.abs(d) <= step
    pad_lo = [(0, 0), (0, 0)]
    pad_hi = [(0, 0), (0, 0)]
    pad_lo[axis] = (1, 0)
    pad_hi[axis] = (0, 1)
    back, back_ok = np.pad(d, pad_lo), np.pad(ok, pad_lo)
    fwd, fwd_ok = np.pad(d, pad_hi), np.pad(ok, pad_hi)
    ridge = (back > 0) & (fwd < 0) & (back_ok != fwd_ok)
    count = back_ok.astype(float) + fwd_ok.astype(float)
    slope = (np.where(back_ok, back, 0.0) + np.where(fwd_ok, fwd, 0.0)) / np.maximum(count, 1.0)
    if limited:
        minmod = np.where(back * fwd > 0, np.where(np.abs(back) < np.abs(fwd), back, fwd), 0.0)
        slope = np.where(back_ok & fwd_ok, minmod, slope)
    return np.where(ridge, 0.0, slope)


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


def _smoothed_gradient(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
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
