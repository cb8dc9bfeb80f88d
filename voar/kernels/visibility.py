"""Which surface samples a camera sees (thesis ch. 3, with an exact line of sight).

A sample is seen by a camera at pose (x, y, z, yaw, pitch), roll 0, when

1. its distance is within [near, far] (far from the target GSD, thesis eq. 3.1, or the limit);
2. it projects inside the image: |right| <= depth tan(hfov/2), |up| <= depth tan(vfov/2);
3. its normal faces the camera within the maximum incidence angle;
4. the DSM does not block the line of sight: the segment from the sample, offset by ``eps``
   along its normal, to the camera never passes below the DSM's surface.  That surface is
   the bilinear DSM, except in cells holding a step (``voar.site.surface``), where each node
   is a tilted pixel and walls stand between them along the walls' own bearings, as the
   truth of ``voar simulate`` has it.  The segment is cut where it crosses grid lines and
   each piece is tested exactly against its cell (the bilinear patch, or the pixels and walls
   of a step cell); pieces over terrain blocks or cells lower than the ray are not tested and the walk
   stops once the ray is above the highest terrain, which changes only the work, not the
   answer (``reference.py`` tests every piece).  Rays leaving the grid use a point march at
   the cell size against the clamped bilinear DSM.

Camera axes (yaw from north clockwise, pitch from the horizon, -90 = nadir):
forward f = (sin yaw cos pitch, cos yaw cos pitch, sin pitch), right r = (cos yaw, -sin yaw, 0),
up u = r x f.  Image width runs along r, height along u.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
import shapely

from voar.errors import VoarError
from voar.kernels._jit import jit

if TYPE_CHECKING:
    from voar.kernels.scene import Scene, SurfaceArrays

STATUS_OK = 0
STATUS_BAD_POSE = -1


@dataclass(frozen=True)
class CameraViews:
    """The samples one camera sees, in scene order of discovery.

    Attributes
    ----------
    index : (k,) int32
        Scene indices of the seen samples.
    sector : (k,) int8
        Azimuth sector of the camera around each sample (0 = from north, clockwise).
    dist_m : (k,) float64
        Camera-sample distance.
    sky : int
        Image rays that see nothing of the site (``reconstruction.camera_sky``; counted only
        for the reconstruction objective, else 0).
    """

    index: np.ndarray
    sector: np.ndarray
    dist_m: np.ndarray
    sky: int = 0

    @property
    def n(self) -> int:
        return int(self.index.shape[0])


@jit
def camera_axes(yaw_deg: float, pitch_deg: float) -> tuple[float, float, float, float, float, float, float, float, float]:
    """(f, r, u) unit axes of a camera as 9 floats: forward, right, up."""
    yaw = math.radians(yaw_deg)
    pitch = math.radians(pitch_deg)
    sy, cy = math.sin(yaw), math.cos(yaw)
    sp, cp = math.sin(pitch), math.cos(pitch)
    fx, fy, fz = sy * cp, cy * cp, sp
    rx, ry, rz = cy, -sy, 0.0
    ux = ry * fz - rz * fy
    uy = rz * fx - rx * fz
    uz = rx * fy - ry * fx
    return fx, fy, fz, rx, ry, rz, ux, uy, uz


@jit
def _bilinear(heights: npt.NDArray[np.float64], gx0: float, gy0: float, cell: float, x: float, y: float) -> float:
    ny, nx = heights.shape
    col = (x - gx0) / cell
    row = (gy0 - y) / cell
    col = min(max(col, 0.0), nx - 1.0)
    row = min(max(row, 0.0), ny - 1.0)
    c0 = min(int(math.floor(col)), nx - 2)
    r0 = min(int(math.floor(row)), ny - 2)
    fc = col - c0
    fr = row - r0
    top = heights[r0, c0] * (1.0 - fc) + heights[r0, c0 + 1] * fc
    bottom = heights[r0 + 1, c0] * (1.0 - fc) + heights[r0 + 1, c0 + 1] * fc
    return top * (1.0 - fr) + bottom * fr


@jit
def _point_march(
    px: float,
    py: float,
    pz: float,
    qx: float,
    qy: float,
    qz: float,
    heights: npt.NDArray[np.float64],
    gx0: float,
    gy0: float,
    cell: float,
    step: float,
) -> bool:
    """Plain march: every point at t = k / n, n = ceil(horizontal length / step), on or above
    the bilinear DSM (clamped at the grid edge).  Used for rays that leave the grid."""
    dx, dy, dz = qx - px, qy - py, qz - pz
    length_h = math.sqrt(dx * dx + dy * dy)
    n_steps = max(1, int(math.ceil(length_h / step)))
    dt = 1.0 / n_steps
    for k in range(1, n_steps):
        t = k * dt
        if pz + t * dz < _bilinear(heights, gx0, gy0, cell, px + t * dx, py + t * dy):
            return False
    return True


@jit
def _segment_clear(
    heights: npt.NDArray[np.float64], c0: int, r0: int, u0: float, v0: float, dc: float, dr: float, z0: float, dz: float, length: float
) -> bool:
    """Whether the ray stays on or above the bilinear patch of cell (r0, c0) over a segment.

    Along the segment (s in [0, length], in units of the ray parameter) the patch height is a
    quadratic h0 + h1 s + h2 s^2 and the ray z0 + dz s is linear, so the gap g(s) has its
    minimum at an end or at the parabola's vertex: an exact test, no sampling.
    """
    h00 = heights[r0, c0]
    h01 = heights[r0, c0 + 1]
    h10 = heights[r0 + 1, c0]
    h11 = heights[r0 + 1, c0 + 1]
    b = h01 - h00
    c = h10 - h00
    d = h00 - h01 - h10 + h11
    h0 = h00 + b * u0 + c * v0 + d * u0 * v0
    h1 = b * dc + c * dr + d * (u0 * dr + v0 * dc)
    h2 = d * dc * dr
    g0 = z0 - h0
    slope = dz - h1
    if g0 < 0.0:
        return False
    if g0 + slope * length - h2 * length * length < 0.0:
        return False
    if h2 < 0.0:
        s = slope / (2.0 * h2)
        if 0.0 < s < length and g0 + slope * s - h2 * s * s < 0.0:
            return False
    return True


@jit
def _boundary_hit(pc: float, pr: float, dc: float, dr: float, length: float, vc: float, vr: float, ec: float, er: float) -> float:
    """Ray parameter in (0, length) where the piece from (pc, pr) along (dc, dr) crosses the
    segment from the corner (vc, vr) to the edge point (ec, er); -1 where it does not."""
    wc = ec - vc
    wr = er - vr
    den = dc * wr - dr * wc
    if den == 0.0:
        return -1.0
    oc = vc - pc
    orow = vr - pr
    s = (oc * wr - orow * wc) / den
    w = (oc * dr - orow * dc) / den
    if 0.0 < s < length and 0.0 <= w <= 1.0:
        return s
    return -1.0


@jit
def _edge_point(ac: float, ar: float, bc: float, br: float, on_col: bool, value: float) -> tuple[float, float]:
    """Where the segment from corner a to corner b meets the grid line col = value (on_col) or
    row = value: the point a pixel edge crosses the line between two nodes."""
    if on_col:
        w = (value - ac) / (bc - ac)
        return value, ar + w * (br - ar)
    w = (value - ar) / (br - ar)
    return ac + w * (bc - ac), value


@jit
def _step_cell_clear(
    heights: npt.NDArray[np.float64],
    grad_col: npt.NDArray[np.float64],
    grad_row: npt.NDArray[np.float64],
    corner_col: npt.NDArray[np.float64],
    corner_row: npt.NDArray[np.float64],
    r0: int,
    c0: int,
    pc: float,
    pr: float,
    dc: float,
    dr: float,
    z0: float,
    dz: float,
    length: float,
) -> bool:
    """Whether the ray stays on or above the step surface in cell (r0, c0) over a piece.

    The cell holds a step, so its four nodes' pixels meet at the fitted corner V with walls
    between them (``voar.site.surface``).  The pixel edges leave V for one point on each side
    of the cell, cutting it into four angular sectors, one per node.  The piece (from grid
    position (pc, pr) along (dc, dr) per unit of the ray parameter, height z0 + dz s, for s in
    [0, length]) is cut where it crosses those edges; on each part the node's pixel is a plane
    and the ray a line, so testing both ends is exact.
    """
    vc = corner_col[r0 + 1, c0 + 1]
    vr = corner_row[r0 + 1, c0 + 1]
    top_c, top_r = _edge_point(corner_col[r0, c0 + 1], corner_row[r0, c0 + 1], vc, vr, False, float(r0))
    right_c, right_r = _edge_point(vc, vr, corner_col[r0 + 1, c0 + 2], corner_row[r0 + 1, c0 + 2], True, float(c0 + 1))
    bottom_c, bottom_r = _edge_point(vc, vr, corner_col[r0 + 2, c0 + 1], corner_row[r0 + 2, c0 + 1], False, float(r0 + 1))
    left_c, left_r = _edge_point(corner_col[r0 + 1, c0], corner_row[r0 + 1, c0], vc, vr, True, float(c0))
    th_top = math.atan2(top_r - vr, top_c - vc)
    th_right = math.atan2(right_r - vr, right_c - vc)
    th_bottom = math.atan2(bottom_r - vr, bottom_c - vc)
    th_left = math.atan2(left_r - vr, left_c - vc)
    if th_left <= 0.0:
        th_left += 2.0 * math.pi
    h1 = _boundary_hit(pc, pr, dc, dr, length, vc, vr, top_c, top_r)
    h2 = _boundary_hit(pc, pr, dc, dr, length, vc, vr, right_c, right_r)
    h3 = _boundary_hit(pc, pr, dc, dr, length, vc, vr, bottom_c, bottom_r)
    h4 = _boundary_hit(pc, pr, dc, dr, length, vc, vr, left_c, left_r)
    s_a = 0.0
    while True:
        # The next cut after s_a, or the end of the piece.
        s_b = length
        for h in (h1, h2, h3, h4):
            if s_a < h < s_b:
                s_b = h
        s_mid = 0.5 * (s_a + s_b)
        phi = math.atan2(pr + s_mid * dr - vr, pc + s_mid * dc - vc)
        if th_top <= phi < th_right:
            rn, cn = r0, c0 + 1
        elif th_right <= phi < th_bottom:
            rn, cn = r0 + 1, c0 + 1
        else:
            if phi < th_bottom:
                phi += 2.0 * math.pi
            if phi < th_left:
                rn, cn = r0 + 1, c0
            else:
                rn, cn = r0, c0
        base = heights[rn, cn]
        gc = grad_col[rn, cn]
        gr = grad_row[rn, cn]
        for s in (s_a, s_b):
            if z0 + dz * s < base + gc * (pc + s * dc - cn) + gr * (pr + s * dr - rn):
                return False
        if s_b >= length:
            return True
        s_a = s_b


@jit
def _line_of_sight(
    px: float,
    py: float,
    pz: float,
    qx: float,
    qy: float,
    qz: float,
    heights: npt.NDArray[np.float64],
    surf: SurfaceArrays,
    gx0: float,
    gy0: float,
    cell: float,
    block_max: npt.NDArray[np.float64],
    block: int,
    cell_max: npt.NDArray[np.float64],
    zmax: float,
    step: float,
) -> bool:
    """True when the segment from p to the camera q never passes below the DSM's surface.

    Exact: the ray is split where it crosses grid lines and each piece is tested against its
    cell: the bilinear patch (``_segment_clear``), or where the cell holds a step, the pixels
    and walls of the step surface (``_step_cell_clear``; ``surf`` packs its arrays).  Pieces over a block or a cell whose
    maximum (``block_max``, ``cell_max``) is below the ray are not tested, and the walk stops
    once the ray is above the highest terrain; none of these changes the answer.  Rays that leave the grid fall back to the clamped point march.
    """
    ny, nx = heights.shape
    cp = (px - gx0) / cell
    rp = (gy0 - py) / cell
    cq = (qx - gx0) / cell
    rq = (gy0 - qy) / cell
    if not (0.0 <= cp <= nx - 1.0 and 0.0 <= cq <= nx - 1.0 and 0.0 <= rp <= ny - 1.0 and 0.0 <= rq <= ny - 1.0):
        return _point_march(px, py, pz, qx, qy, qz, heights, gx0, gy0, cell, step)
    dc = cq - cp
    dr = rq - rp
    dz = qz - pz
    tol = 1e-9 * (1.0 + abs(zmax))
    # Next column and row crossings, as integer grid lines and the ray parameter reaching them.
    if dc > 0.0:
        kc, kc_step = math.floor(cp) + 1.0, 1.0
    else:
        kc, kc_step = math.ceil(cp) - 1.0, -1.0
    if dr > 0.0:
        kr, kr_step = math.floor(rp) + 1.0, 1.0
    else:
        kr, kr_step = math.ceil(rp) - 1.0, -1.0
    # Crossings are found by multiplying with the inverse: the twin in reference.py does too.
    inv_dc = 1.0 / dc if dc != 0.0 else 0.0
    inv_dr = 1.0 / dr if dr != 0.0 else 0.0
    tc = (kc - cp) * inv_dc if dc != 0.0 else 2.0
    tr = (kr - rp) * inv_dr if dr != 0.0 else 2.0
    t_a = 0.0
    while t_a < 1.0:
        t_b = min(tc, tr, 1.0)
        if t_b > t_a:
            z_a = pz + t_a * dz
            z_b = pz + t_b * dz
            if min(z_a, qz) > zmax + tol:
                return True
            t_mid = 0.5 * (t_a + t_b)
            c0 = min(max(int(math.floor(cp + t_mid * dc)), 0), nx - 2)
            r0 = min(max(int(math.floor(rp + t_mid * dr)), 0), ny - 2)
            top = block_max[r0 // block, c0 // block] + tol
            if min(z_a, z_b) > top:
                # Above this block's highest node: jump to where the ray leaves the block.
                bc, br = c0 // block, r0 // block
                t_exit = 1.0
                if dc > 0.0:
                    t_exit = min(t_exit, ((bc + 1) * block - cp) / dc)
                elif dc < 0.0:
                    t_exit = min(t_exit, (bc * block - cp) / dc)
                if dr > 0.0:
                    t_exit = min(t_exit, ((br + 1) * block - rp) / dr)
                elif dr < 0.0:
                    t_exit = min(t_exit, (br * block - rp) / dr)
                if t_exit > t_b and min(z_a, pz + t_exit * dz) > top:
                    t_a = t_exit
                    col, row = cp + t_a * dc, rp + t_a * dr
                    if dc != 0.0:
                        kc = math.floor(col) + 1.0 if dc > 0.0 else math.ceil(col) - 1.0
                        tc = (kc - cp) * inv_dc
                    if dr != 0.0:
                        kr = math.floor(row) + 1.0 if dr > 0.0 else math.ceil(row) - 1.0
                        tr = (kr - rp) * inv_dr
                    continue
            elif min(z_a, z_b) > cell_max[r0, c0] + tol:
                pass  # above the cell's highest point: clear without the exact test
            elif surf[4][r0, c0] != 0:
                if not _step_cell_clear(
                    heights, surf[0], surf[1], surf[2], surf[3], r0, c0, cp + t_a * dc, rp + t_a * dr, dc, dr, z_a, dz, t_b - t_a
                ):
                    return False
            else:
                u0 = (cp + t_a * dc) - c0
                v0 = (rp + t_a * dr) - r0
                if not _segment_clear(heights, c0, r0, u0, v0, dc, dr, z_a, dz, t_b - t_a):
                    return False
        if tc <= t_b:
            kc += kc_step
            tc = (kc - cp) * inv_dc
        if tr <= t_b:
            kr += kr_step
            tr = (kr - rp) * inv_dr
        t_a = t_b
    return True


@jit
def _cone_reach(cos_axis: float, half_angle: float) -> float:
    """Largest component along a unit direction e of unit vectors within ``half_angle`` of the
    axis f, given cos(angle(f, e)); never below 0 since the apex itself is in the cone."""
    theta = math.acos(min(max(cos_axis, -1.0), 1.0))
    if theta <= half_angle:
        return 1.0
    return max(0.0, math.cos(theta - half_angle))


@jit
def _camera_views(
    pose: npt.NDArray[np.float64],
    xyz: npt.NDArray[np.float64],
    normal: npt.NDArray[np.float64],
    bin_start: npt.NDArray[np.int64],
    heights: npt.NDArray[np.float64],
    surf: SurfaceArrays,
    block_max: npt.NDArray[np.float64],
    cell_max: npt.NDArray[np.float64],
    fparams: npt.NDArray[np.float64],
    iparams: npt.NDArray[np.int64],
    out_index: npt.NDArray[np.int32],
    out_sector: npt.NDArray[np.int8],
    out_dist: npt.NDArray[np.float64],
) -> int:
    """Fill the outputs with the samples seen from ``pose``; return their count or a status < 0.

    Scalars come packed (see ``Scene.fparams`` / ``Scene.iparams``) to keep the call cheap.
    """
    bin_x0, bin_y0, bin_size, gx0, gy0, cell, zmax = fparams[0], fparams[1], fparams[2], fparams[3], fparams[4], fparams[5], fparams[6]
    tan_h, tan_v, near, far, cos_inc, eps, step = fparams[7], fparams[8], fparams[9], fparams[10], fparams[11], fparams[12], fparams[13]
    nbx, nby, block, n_sectors, occlusion = iparams[0], iparams[1], iparams[2], iparams[3], iparams[4] != 0
    cx, cy, cz = pose[0], pose[1], pose[2]
    for v in range(5):
        if not math.isfinite(pose[v]):
            return STATUS_BAD_POSE
    fx, fy, fz, rx, ry, rz, ux, uy, uz = camera_axes(pose[3], pose[4])
    far2 = far * far
    near2 = near * near
    sector_width = 2.0 * math.pi / n_sectors
    # Horizontal box holding every point within ``far`` inside the cone that contains the
    # frustum (half-angle to the image corners), padded by a bin so rounding cannot cut it.
    cone = math.atan(math.sqrt(tan_h * tan_h + tan_v * tan_v))
    east = far * _cone_reach(fx, cone)
    west = far * _cone_reach(-fx, cone)
    north = far * _cone_reach(fy, cone)
    south = far * _cone_reach(-fy, cone)
    bx0 = max(int(math.floor((cx - west - bin_x0) / bin_size)) - 1, 0)
    bx1 = min(int(math.floor((cx + east - bin_x0) / bin_size)) + 1, nbx - 1)
    by0 = max(int(math.floor((cy - south - bin_y0) / bin_size)) - 1, 0)
    by1 = min(int(math.floor((cy + north - bin_y0) / bin_size)) + 1, nby - 1)
    count = 0
    for by in range(by0, by1 + 1):
        for bx in range(bx0, bx1 + 1):
            b = by * nbx + bx
            for i in range(bin_start[b], bin_start[b + 1]):
                dx = xyz[i, 0] - cx
                dy = xyz[i, 1] - cy
                dz = xyz[i, 2] - cz
                dist2 = dx * dx + dy * dy + dz * dz
                if dist2 > far2 or dist2 < near2:
                    continue
                depth = dx * fx + dy * fy + dz * fz
                if depth <= 0.0:
                    continue
                across = dx * rx + dy * ry + dz * rz
                if abs(across) > depth * tan_h:
                    continue
                upward = dx * ux + dy * uy + dz * uz
                if abs(upward) > depth * tan_v:
                    continue
                dist = math.sqrt(dist2)
                facing = -(normal[i, 0] * dx + normal[i, 1] * dy + normal[i, 2] * dz)
                if facing < cos_inc * dist:
                    continue
                if occlusion:
                    px = xyz[i, 0] + eps * normal[i, 0]
                    py = xyz[i, 1] + eps * normal[i, 1]
                    pz = xyz[i, 2] + eps * normal[i, 2]
                    if not _line_of_sight(px, py, pz, cx, cy, cz, heights, surf, gx0, gy0, cell, block_max, block, cell_max, zmax, step):
                        continue
                azimuth = math.atan2(-dx, -dy)
                if azimuth < 0.0:
                    azimuth += 2.0 * math.pi
                sector = int(azimuth / sector_width)
                if sector >= n_sectors:
                    sector = n_sectors - 1
                out_index[count] = i
                out_sector[count] = sector
                out_dist[count] = dist
                count += 1
    return count


@jit
def _shared_centre_views(
    poses: npt.NDArray[np.float64],
    xyz: npt.NDArray[np.float64],
    normal: npt.NDArray[np.float64],
    bin_start: npt.NDArray[np.int64],
    heights: npt.NDArray[np.float64],
    surf: SurfaceArrays,
    block_max: npt.NDArray[np.float64],
    cell_max: npt.NDArray[np.float64],
    fparams: npt.NDArray[np.float64],
    iparams: npt.NDArray[np.int64],
    out_index: npt.NDArray[np.int32],
    out_sector: npt.NDArray[np.int8],
    out_dist: npt.NDArray[np.float64],
    counts: npt.NDArray[np.int64],
) -> int:
    """``_camera_views`` of several poses with one camera centre (headings and pitches of one
    spot), each line of sight walked once for all of them: counts[p] samples of pose p go to
    out_index[p], out_sector[p], out_dist[p].  The same sets as one pose at a time, since
    the incidence, the line of sight and the sector depend on the centre alone.  Those tests
    are written out as in ``_camera_views``: taken into a shared function, they cost the
    single camera a third of its time (numba calls it rather than inlining it)."""
    bin_x0, bin_y0, bin_size, gx0, gy0, cell, zmax = fparams[0], fparams[1], fparams[2], fparams[3], fparams[4], fparams[5], fparams[6]
    tan_h, tan_v, near, far, cos_inc, eps, step = fparams[7], fparams[8], fparams[9], fparams[10], fparams[11], fparams[12], fparams[13]
    nbx, nby, block, n_sectors, occlusion = iparams[0], iparams[1], iparams[2], iparams[3], iparams[4] != 0
    g = poses.shape[0]
    cx, cy, cz = poses[0, 0], poses[0, 1], poses[0, 2]
    for p in range(g):
        for v in range(5):
            if not math.isfinite(poses[p, v]):
                return STATUS_BAD_POSE
    axes = np.empty((g, 9))
    for p in range(g):
        fx, fy, fz, rx, ry, rz, ux, uy, uz = camera_axes(poses[p, 3], poses[p, 4])
        axes[p, 0], axes[p, 1], axes[p, 2] = fx, fy, fz
        axes[p, 3], axes[p, 4], axes[p, 5] = rx, ry, rz
        axes[p, 6], axes[p, 7], axes[p, 8] = ux, uy, uz
    far2 = far * far
    near2 = near * near
    sector_width = 2.0 * math.pi / n_sectors
    cone = math.atan(math.sqrt(tan_h * tan_h + tan_v * tan_v))
    bx0, bx1, by0, by1 = nbx, -1, nby, -1
    for p in range(g):
        east = far * _cone_reach(axes[p, 0], cone)
        west = far * _cone_reach(-axes[p, 0], cone)
        north = far * _cone_reach(axes[p, 1], cone)
        south = far * _cone_reach(-axes[p, 1], cone)
        bx0 = min(bx0, max(int(math.floor((cx - west - bin_x0) / bin_size)) - 1, 0))
        bx1 = max(bx1, min(int(math.floor((cx + east - bin_x0) / bin_size)) + 1, nbx - 1))
        by0 = min(by0, max(int(math.floor((cy - south - bin_y0) / bin_size)) - 1, 0))
        by1 = max(by1, min(int(math.floor((cy + north - bin_y0) / bin_size)) + 1, nby - 1))
    inside = np.zeros(g, np.bool_)
    for p in range(g):
        counts[p] = 0
    for by in range(by0, by1 + 1):
        for bx in range(bx0, bx1 + 1):
            b = by * nbx + bx
            for i in range(bin_start[b], bin_start[b + 1]):
                dx = xyz[i, 0] - cx
                dy = xyz[i, 1] - cy
                dz = xyz[i, 2] - cz
                dist2 = dx * dx + dy * dy + dz * dz
                if dist2 > far2 or dist2 < near2:
                    continue
                seen_by_any = False
                for p in range(g):
                    inside[p] = False
                    depth = dx * axes[p, 0] + dy * axes[p, 1] + dz * axes[p, 2]
                    if depth <= 0.0:
                        continue
                    across = dx * axes[p, 3] + dy * axes[p, 4] + dz * axes[p, 5]
                    if abs(across) > depth * tan_h:
                        continue
                    upward = dx * axes[p, 6] + dy * axes[p, 7] + dz * axes[p, 8]
                    if abs(upward) > depth * tan_v:
                        continue
                    inside[p] = True
                    seen_by_any = True
                if not seen_by_any:
                    continue
                dist = math.sqrt(dist2)
                facing = -(normal[i, 0] * dx + normal[i, 1] * dy + normal[i, 2] * dz)
                if facing < cos_inc * dist:
                    continue
                if occlusion:
                    px = xyz[i, 0] + eps * normal[i, 0]
                    py = xyz[i, 1] + eps * normal[i, 1]
                    pz = xyz[i, 2] + eps * normal[i, 2]
                    if not _line_of_sight(px, py, pz, cx, cy, cz, heights, surf, gx0, gy0, cell, block_max, block, cell_max, zmax, step):
                        continue
                azimuth = math.atan2(-dx, -dy)
                if azimuth < 0.0:
                    azimuth += 2.0 * math.pi
                sector = int(azimuth / sector_width)
                if sector >= n_sectors:
                    sector = n_sectors - 1
                for p in range(g):
                    if inside[p]:
                        k = counts[p]
                        out_index[p, k] = i
                        out_sector[p, k] = sector
                        out_dist[p, k] = dist
                        counts[p] = k + 1
    return STATUS_OK


def shared_centre_views(scene: Scene, poses: npt.NDArray[np.float64]) -> list[CameraViews]:
    """``camera_views`` of poses (g, 5) that share one camera centre, in one pass.

    Raises
    ------
    VoarError
        If a pose is not finite.
    """
    poses = np.ascontiguousarray(poses, dtype=np.float64)
    g, n = poses.shape[0], scene.n
    index = np.empty((g, n), np.int32)
    sector = np.empty((g, n), np.int8)
    dist = np.empty((g, n), np.float64)
    counts = np.zeros(g, np.int64)
    status = _shared_centre_views(
        poses,
        scene.xyz,
        scene.normal,
        scene.bin_start,
        scene.heights,
        scene.surface_arrays,
        scene.block_max,
        scene.cell_max,
        scene.fparams,
        scene.iparams,
        index,
        sector,
        dist,
        counts,
    )
    if status < 0:
        raise VoarError(f"Camera poses {poses.tolist()} are not all finite: every pose needs numeric x, y, z, yaw and pitch.")
    views = [CameraViews(index=index[p, :c].copy(), sector=sector[p, :c].copy(), dist_m=dist[p, :c].copy()) for p, c in enumerate(counts)]
    if scene.privacy is not None:
        views = [with_privacy(scene, pose, cam) for pose, cam in zip(poses, views)]
    return views


def camera_views(scene: Scene, pose: npt.NDArray[np.float64]) -> CameraViews:
    """The samples ``scene`` shows to a camera at ``pose`` (x, y, z, yaw_deg, pitch_deg).

    Raises
    ------
    VoarError
        If the pose is not finite.
    """
    pose = np.ascontiguousarray(pose, dtype=np.float64)
    n = scene.n
    index = np.empty(n, np.int32)
    sector = np.empty(n, np.int8)
    dist = np.empty(n, np.float64)
    count = _camera_views(
        pose,
        scene.xyz,
        scene.normal,
        scene.bin_start,
        scene.heights,
        scene.surface_arrays,
        scene.block_max,
        scene.cell_max,
        scene.fparams,
        scene.iparams,
        index,
        sector,
        dist,
    )
    if count < 0:
        raise VoarError(f"Camera pose {pose.tolist()} is not finite: every pose needs numeric x, y, z, yaw and pitch.")
    views = CameraViews(index=index[:count].copy(), sector=sector[:count].copy(), dist_m=dist[:count].copy())
    return views if scene.privacy is None else with_privacy(scene, pose, views)


def with_privacy(scene: Scene, pose: npt.NDArray[np.float64], views: CameraViews) -> CameraViews:
    """``views`` with the privacy samples the camera sees under privacy's own rules (the
    privacy scene's far limit and incidence), and the overflight sample if the pose stands
    over a zone photos must keep off."""
    assert scene.privacy is not None
    private = camera_views(scene.privacy, pose)
    index = scene.n_surface + scene.privacy.order[private.index]
    dist = private.dist_m
    if scene.overflight is not None and shapely.intersects_xy(scene.overflight, float(pose[0]), float(pose[1])):
        index = np.append(index, scene.overflight_index)
        dist = np.append(dist, 0.0)
    if index.size == 0:
        return views
    return CameraViews(
        index=np.concatenate([views.index, index.astype(np.int32)]),
        sector=np.concatenate([views.sector, np.zeros(index.size, np.int8)]),
        dist_m=np.concatenate([views.dist_m, dist]),
        sky=views.sky,
    )
