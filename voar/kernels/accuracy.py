"""Predicted depth error: how far from the surface a sample's model point is expected to lie.

A stereo pair (a, b) seeing point P triangulates it with an error ellipse in the plane of
the two rays.  With sigma the matching error in pixels and ifov a pixel's angle (the pixel
pitch over the focal length), an image measures directions to within sigma ifov, so the point
is known to

- sigma_depth = sigma ifov max(d_a, d_b) / sin(alpha) along the rays' bisector, alpha the
  parallax angle at P (for two nadir photos at height Z and baseline B this is the
  photogrammetric sigma_Z = Z GSD sigma / B, GSD = Z ifov, to first order);
- sigma_lateral = sigma ifov max(d_a, d_b) across it.

A model is judged by its distance to the true surface, along the normal n, so the error a pair
predicts is that ellipse projected on n: sqrt((sigma_depth cos beta)^2 + (sigma_lateral
sin beta)^2), beta the angle between the bisector and n.  A matcher's window covers 1 / cos
theta more surface in a view at incidence theta, so the whole is divided by the cosine of the
more oblique view's incidence (at least INCIDENCE_FLOOR).  Without that factor the walls'
predicted error was a sixth to a fifth of the judged one; with it, it is a third to a half,
as on ground and roofs (a third to two thirds; docs/benchmarks.md).  A sample's predicted error is that of
its best pair among those the reconstruction objective counts (``reconstruction.stereo_pair``),
which is what a dense matcher that keeps each point's best depth delivers; a sample without
such a pair has none (infinite).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from voar.kernels._jit import jit
from voar.kernels.reconstruction import stereo_pair

#: Matching error of the dense step, in pixels (semi-global matching's sub-pixel disparities on
#: textured ground are good to about half a pixel).
SIGMA_PX = 0.5
#: The least incidence cosine the error is divided by (a view at 84 degrees).
INCIDENCE_FLOOR = 0.1


@jit
def pair_error(
    px: float,
    py: float,
    pz: float,
    nx: float,
    ny: float,
    nz: float,
    a_pos: npt.NDArray[np.float64],
    b_pos: npt.NDArray[np.float64],
    ifov: float,
    sigma_px: float,
) -> float:
    """The error (m) along the normal of the point that cameras at ``a_pos`` and ``b_pos``
    triangulate at (px, py, pz) with unit normal (nx, ny, nz) (module docstring)."""
    ax, ay, az = a_pos[0] - px, a_pos[1] - py, a_pos[2] - pz
    bx, by, bz = b_pos[0] - px, b_pos[1] - py, b_pos[2] - pz
    da = math.sqrt(ax * ax + ay * ay + az * az)
    db = math.sqrt(bx * bx + by * by + bz * bz)
    if da <= 0.0 or db <= 0.0:
        return math.inf
    ax, ay, az, bx, by, bz = ax / da, ay / da, az / da, bx / db, by / db, bz / db
    cos_alpha = min(max(ax * bx + ay * by + az * bz, -1.0), 1.0)
    sin_alpha = math.sqrt(1.0 - cos_alpha * cos_alpha)
    if sin_alpha <= 1e-9:
        return math.inf
    lateral = sigma_px * ifov * max(da, db)
    depth = lateral / sin_alpha
    ux, uy, uz = ax + bx, ay + by, az + bz
    u = math.sqrt(ux * ux + uy * uy + uz * uz)
    cos_beta = abs(ux * nx + uy * ny + uz * nz) / u if u > 0.0 else 0.0
    cos_beta = min(cos_beta, 1.0)
    sin_beta = math.sqrt(1.0 - cos_beta * cos_beta)
    incidence = max(min(ax * nx + ay * ny + az * nz, bx * nx + by * ny + bz * nz), INCIDENCE_FLOOR)
    return math.sqrt((depth * cos_beta) ** 2 + (lateral * sin_beta) ** 2) / incidence


@jit
def stereo_gates(
    active: npt.NDArray[np.bool_],
    shared: npt.NDArray[np.int32],
    n_views: npt.NDArray[np.int64],
    depth: npt.NDArray[np.float64],
    cam_pos: npt.NDArray[np.float64],
    cam_axes: npt.NDArray[np.float64],
) -> npt.NDArray[np.bool_]:
    """(handles, handles): which pairs of a network's cameras the objective counts."""
    n = active.shape[0]
    gate = np.zeros((n, n), np.bool_)
    for a in range(n):
        if not active[a]:
            continue
        for b in range(a + 1, n):
            if active[b] and shared[a, b] > 0 and stereo_pair(a, b, shared[a, b], n_views, depth, cam_pos, cam_axes):
                gate[a, b] = True
                gate[b, a] = True
    return gate


@jit
def best_pair_errors(
    views: npt.NDArray[np.int32],
    slots: npt.NDArray[np.int16],
    gate: npt.NDArray[np.bool_],
    cam_pos: npt.NDArray[np.float64],
    xyz: npt.NDArray[np.float64],
    normal: npt.NDArray[np.float64],
    ifov: float,
    sigma_px: float,
) -> npt.NDArray[np.float64]:
    """(n,) each sample's predicted error (m): the least ``pair_error`` over the pairs of the
    cameras seeing it (``slots[i, :views[i]]``) that ``gate`` passes; inf without one."""
    n = views.shape[0]
    out = np.full(n, math.inf)
    for i in range(n):
        v = views[i]
        px, py, pz = xyz[i, 0], xyz[i, 1], xyz[i, 2]
        nx, ny, nz = normal[i, 0], normal[i, 1], normal[i, 2]
        best = math.inf
        for s in range(v):
            a = slots[i, s]
            for s2 in range(s + 1, v):
                b = slots[i, s2]
                if gate[a, b]:
                    e = pair_error(px, py, pz, nx, ny, nz, cam_pos[a], cam_pos[b], ifov, sigma_px)
                    if e < best:
                        best = e
        out[i] = best
    return out
