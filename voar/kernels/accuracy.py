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
more oblique view's incidence (at least INCIDENCE_FLOOR).

A sample's predicted error is what multi-view stereo makes of it: every photo is a reference,
matched with its two partners (``reference_partners``: among those the stereo step can take,
the ones sharing most of its view at a baseline nearest ``STEREO_BEST_BASE_DEPTH`` of its
depth, as ``voar.simulate.dense`` and COLMAP's source-image choice do), and the depth it keeps
is the mean of the two pairs'.  The sample's error is the RMS over the references that see it
with both partners of that mean's error.  Not the best pair the network holds: a matcher
pairs a photo with the neighbours it overlaps most, so near-duplicate photos cost accuracy
even where a wide pair exists (the best pair predicted a third to two thirds of the judged
error and ranked the networks unlike the judge; docs/benchmarks.md).  A sample no reference
sees with both its partners has no predicted error (infinite).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from voar.kernels._jit import jit
from voar.kernels.reconstruction import STEREO_AXES_DEG, STEREO_BEST_BASE_DEPTH, STEREO_MIN_BASE_DEPTH, stereo_from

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
def reference_partners(
    active: npt.NDArray[np.bool_],
    shared: npt.NDArray[np.int32],
    n_views: npt.NDArray[np.int64],
    depth: npt.NDArray[np.float64],
    cam_pos: npt.NDArray[np.float64],
    cam_axes: npt.NDArray[np.float64],
) -> npt.NDArray[np.int64]:
    """(handles, 2): each camera's two stereo partners as a reference, best first (-1: none).

    A partner must be one the stereo step can take (``stereo_from``, axes within
    ``STEREO_AXES_DEG``); it ranks by the share of the reference's samples it sees times
    1 - |baseline / depth - STEREO_BEST_BASE_DEPTH|.
    """
    n = active.shape[0]
    out = np.full((n, 2), -1, np.int64)
    cos_axes = math.cos(math.radians(STEREO_AXES_DEG))
    for a in range(n):
        if not active[a] or n_views[a] == 0:
            continue
        first, second = -1.0, -1.0
        for b in range(n):
            if b == a or not active[b] or shared[a, b] <= 0:
                continue
            if cam_axes[a, 0] * cam_axes[b, 0] + cam_axes[a, 1] * cam_axes[b, 1] + cam_axes[a, 2] * cam_axes[b, 2] < cos_axes:
                continue
            if not stereo_from(cam_pos[a], cam_axes[a], n_views[a], depth[a], cam_pos[b], shared[a, b]):
                continue
            dx, dy, dz = cam_pos[b, 0] - cam_pos[a, 0], cam_pos[b, 1] - cam_pos[a, 1], cam_pos[b, 2] - cam_pos[a, 2]
            ratio = math.sqrt(dx * dx + dy * dy + dz * dz) / depth[a]
            if ratio < STEREO_MIN_BASE_DEPTH:
                continue
            rank = shared[a, b] / n_views[a] * (1.0 - abs(ratio - STEREO_BEST_BASE_DEPTH))
            if rank > first:
                second, out[a, 1] = first, out[a, 0]
                first, out[a, 0] = rank, b
            elif rank > second:
                second, out[a, 1] = rank, b
    return out


@jit
def reference_errors(
    views: npt.NDArray[np.int32],
    slots: npt.NDArray[np.int16],
    partners: npt.NDArray[np.int64],
    cam_pos: npt.NDArray[np.float64],
    xyz: npt.NDArray[np.float64],
    normal: npt.NDArray[np.float64],
    ifov: float,
    sigma_px: float,
) -> npt.NDArray[np.float64]:
    """(n,) each sample's predicted error (m): the RMS, over the cameras seeing it
    (``slots[i, :views[i]]``) whose two ``partners`` see it too, of the error of the mean of
    the two pairs' depths; inf where there is none."""
    n = views.shape[0]
    out = np.full(n, math.inf)
    for i in range(n):
        v = views[i]
        px, py, pz = xyz[i, 0], xyz[i, 1], xyz[i, 2]
        nx, ny, nz = normal[i, 0], normal[i, 1], normal[i, 2]
        total, counted = 0.0, 0
        for s in range(v):
            a = slots[i, s]
            b1, b2 = partners[a, 0], partners[a, 1]
            if b2 < 0:
                continue
            seen = 0
            for s2 in range(v):
                if slots[i, s2] == b1 or slots[i, s2] == b2:
                    seen += 1
            if seen < 2:
                continue
            e1 = pair_error(px, py, pz, nx, ny, nz, cam_pos[a], cam_pos[b1], ifov, sigma_px)
            e2 = pair_error(px, py, pz, nx, ny, nz, cam_pos[a], cam_pos[b2], ifov, sigma_px)
            total += 0.25 * (e1 * e1 + e2 * e2)  # the mean of two independent depths
            counted += 1
        if counted:
            out[i] = math.sqrt(total / counted)
    return out
