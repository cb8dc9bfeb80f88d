"""The kernels' maths written plainly in NumPy: the independent twin the tests compare against.

No binning, no block skipping, no early exits: every sample is tested against every camera
and every line of sight is marched point by point.  Arithmetic is written in the same order as
the kernels so that, without fastmath, the two agree exactly rather than to a tolerance.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, cast

import numpy as np
import numpy.typing as npt
import shapely

if TYPE_CHECKING:
    from voar.kernels.scene import Scene
    from voar.site.surface import StepSurface


def camera_axes(yaw_deg: float, pitch_deg: float) -> np.ndarray:
    """(3, 3) rows forward, right, up (see ``visibility`` for the convention)."""
    yaw, pitch = math.radians(yaw_deg), math.radians(pitch_deg)
    sy, cy, sp, cp = math.sin(yaw), math.cos(yaw), math.sin(pitch), math.cos(pitch)
    f = np.array([sy * cp, cy * cp, sp])
    r = np.array([cy, -sy, 0.0])
    u = np.array([r[1] * f[2] - r[2] * f[1], r[2] * f[0] - r[0] * f[2], r[0] * f[1] - r[1] * f[0]])
    return np.stack([f, r, u])


def bilinear(heights: np.ndarray, gx0: float, gy0: float, cell: float, x: npt.ArrayLike, y: npt.ArrayLike) -> np.ndarray:
    """Bilinear DSM height at points (clamped to the grid)."""
    ny, nx = heights.shape
    col = np.clip((np.asarray(x) - gx0) / cell, 0.0, nx - 1.0)
    row = np.clip((gy0 - np.asarray(y)) / cell, 0.0, ny - 1.0)
    c0 = np.minimum(np.floor(col).astype(np.int64), nx - 2)
    r0 = np.minimum(np.floor(row).astype(np.int64), ny - 2)
    fc, fr = col - c0, row - r0
    top = heights[r0, c0] * (1.0 - fc) + heights[r0, c0 + 1] * fc
    bottom = heights[r0 + 1, c0] * (1.0 - fc) + heights[r0 + 1, c0 + 1] * fc
    return top * (1.0 - fr) + bottom * fr


def surface_height(
    heights: np.ndarray, surface: StepSurface | None, gx0: float, gy0: float, cell: float, x: npt.ArrayLike, y: npt.ArrayLike
) -> np.ndarray:
    """Height of the DSM's surface at points (clamped to the grid): bilinear, except in cells
    holding a step, where the point takes the pixel plane of the node whose sector around the
    cell's fitted corner holds it (the surface the kernels' line of sight walks)."""
    h = bilinear(heights, gx0, gy0, cell, x, y)
    if surface is None:
        return h
    ny, nx = heights.shape
    col = np.clip((np.asarray(x, np.float64) - gx0) / cell, 0.0, nx - 1.0)
    row = np.clip((gy0 - np.asarray(y, np.float64)) / cell, 0.0, ny - 1.0)
    c0 = np.minimum(np.floor(col).astype(np.int64), nx - 2)
    r0 = np.minimum(np.floor(row).astype(np.int64), ny - 2)
    st = surface.step_cell[r0, c0] != 0
    if not np.any(st):
        return h
    col, row, c0, r0 = col[st], row[st], c0[st], r0[st]
    cc, cr = surface.corner_col, surface.corner_row
    vc, vr = cc[r0 + 1, c0 + 1], cr[r0 + 1, c0 + 1]

    def on_row(
        ac: npt.NDArray[np.float64],
        ar: npt.NDArray[np.float64],
        bc: npt.NDArray[np.float64],
        br: npt.NDArray[np.float64],
        value: npt.NDArray[np.float64],
    ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        return ac + (value - ar) / (br - ar) * (bc - ac), value

    def on_col(
        ac: npt.NDArray[np.float64],
        ar: npt.NDArray[np.float64],
        bc: npt.NDArray[np.float64],
        br: npt.NDArray[np.float64],
        value: npt.NDArray[np.float64],
    ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        return value, ar + (value - ac) / (bc - ac) * (br - ar)

    ends = [
        on_row(cc[r0, c0 + 1], cr[r0, c0 + 1], vc, vr, r0.astype(np.float64)),
        on_col(vc, vr, cc[r0 + 1, c0 + 2], cr[r0 + 1, c0 + 2], (c0 + 1).astype(np.float64)),
        on_row(vc, vr, cc[r0 + 2, c0 + 1], cr[r0 + 2, c0 + 1], (r0 + 1).astype(np.float64)),
        on_col(cc[r0 + 1, c0], cr[r0 + 1, c0], vc, vr, c0.astype(np.float64)),
    ]
    th = [np.arctan2(er - vr, ec - vc) for ec, er in ends]
    th[3] = np.where(th[3] <= 0.0, th[3] + 2.0 * math.pi, th[3])
    phi = np.arctan2(row - vr, col - vc)
    tr = (th[0] <= phi) & (phi < th[1])
    br = ~tr & (th[1] <= phi) & (phi < th[2])
    rest = np.where(phi < th[2], phi + 2.0 * math.pi, phi)
    bl = ~tr & ~br & (rest < th[3])
    rn = np.where(tr, r0, np.where(br | bl, r0 + 1, r0))
    cn = np.where(tr | br, c0 + 1, c0)
    plane = heights[rn, cn] + surface.grad_col[rn, cn] * (col - cn) + surface.grad_row[rn, cn] * (row - rn)
    out = np.array(h, dtype=np.float64, copy=True)
    out[st] = plane
    return out


def point_march(
    start: np.ndarray,
    camera_xyz: np.ndarray,
    heights: npt.NDArray[np.float64],
    gx0: float,
    gy0: float,
    cell: float,
    step: float,
    surface: StepSurface | None = None,
) -> np.ndarray:
    """(k,) bool: every interior point at t = j / n (n = ceil(horizontal length / step)) is on
    or above the (clamped) DSM's surface (``surface_height``; bilinear without ``surface``),
    for rays from ``start`` (k, 3) to the camera."""
    out = np.ones(start.shape[0], bool)
    for i, p in enumerate(start):
        d = camera_xyz - p
        length_h = math.sqrt(d[0] * d[0] + d[1] * d[1])
        n_steps = max(1, int(math.ceil(length_h / step)))
        dt = 1.0 / n_steps
        t = np.arange(1, n_steps) * dt
        x, y, z = p[0] + t * d[0], p[1] + t * d[1], p[2] + t * d[2]
        out[i] = not np.any(z < surface_height(heights, surface, gx0, gy0, cell, x, y))
    return out


def line_of_sight(
    start: np.ndarray,
    camera_xyz: np.ndarray,
    heights: npt.NDArray[np.float64],
    gx0: float,
    gy0: float,
    cell: float,
    step: float,
    surface: StepSurface | None = None,
) -> np.ndarray:
    """(k,) bool: the segment from each start to the camera never passes below the DSM's surface.

    Cut every ray where it crosses grid lines; on each piece the patch height is quadratic in
    the ray parameter and the ray linear, so the gap's minimum is at an end or the vertex.
    Pieces in a cell holding a step (``surface.step_cell``) are tested against its pixels and
    walls instead (``step_cell_clear``).  Rays with an end outside the grid use the point march.
    """
    ny, nx = heights.shape
    qx, qy, qz = camera_xyz
    out = np.ones(start.shape[0], bool)
    for i, (px, py, pz) in enumerate(start):
        cp, rp = (px - gx0) / cell, (gy0 - py) / cell
        cq, rq = (qx - gx0) / cell, (gy0 - qy) / cell
        if not (0.0 <= cp <= nx - 1.0 and 0.0 <= cq <= nx - 1.0 and 0.0 <= rp <= ny - 1.0 and 0.0 <= rq <= ny - 1.0):
            out[i] = point_march(start[i : i + 1], camera_xyz, heights, gx0, gy0, cell, step)[0]
            continue
        dc, dr, dz = cq - cp, rq - rp, qz - pz
        crossings = [np.zeros(1), np.ones(1)]
        for a, b, dd in ((cp, cq, dc), (rp, rq, dr)):
            if dd > 0.0:
                lines = np.arange(math.floor(a) + 1.0, b, 1.0)
            elif dd < 0.0:
                lines = np.arange(math.ceil(a) - 1.0, b, -1.0)
            else:
                lines = np.zeros(0)
            if dd != 0.0:
                t_lines = (lines - a) * (1.0 / dd)
                crossings.append(t_lines[t_lines < 1.0])
        t = np.sort(np.concatenate(crossings))
        t_a, t_b = t[:-1], t[1:]
        keep = t_b > t_a
        t_a, t_b = t_a[keep], t_b[keep]
        t_mid = 0.5 * (t_a + t_b)
        c0 = np.clip(np.floor(cp + t_mid * dc).astype(np.int64), 0, nx - 2)
        r0 = np.clip(np.floor(rp + t_mid * dr).astype(np.int64), 0, ny - 2)
        u0 = (cp + t_a * dc) - c0
        v0 = (rp + t_a * dr) - r0
        z0 = pz + t_a * dz
        length = t_b - t_a
        h00, h01 = heights[r0, c0], heights[r0, c0 + 1]
        h10, h11 = heights[r0 + 1, c0], heights[r0 + 1, c0 + 1]
        b, c, d = h01 - h00, h10 - h00, h00 - h01 - h10 + h11
        h0 = h00 + b * u0 + c * v0 + d * u0 * v0
        h1 = b * dc + c * dr + d * (u0 * dr + v0 * dc)
        h2 = d * dc * dr
        g0 = z0 - h0
        slope = dz - h1
        g_end = g0 + slope * length - h2 * length * length
        with np.errstate(divide="ignore", invalid="ignore"):
            s = slope / (2.0 * h2)
            inner = (h2 < 0.0) & (s > 0.0) & (s < length)
            g_vertex = np.where(inner, g0 + slope * s - h2 * s * s, 0.0)
        bad = (g0 < 0.0) | (g_end < 0.0) | (g_vertex < 0.0)
        if surface is not None:
            stepped = surface.step_cell[r0, c0] != 0
            bad = bad & ~stepped
            for k in np.nonzero(stepped)[0]:
                pc, pr = cp + t_a[k] * dc, rp + t_a[k] * dr
                bad[k] = not step_cell_clear(heights, surface, int(r0[k]), int(c0[k]), pc, pr, dc, dr, z0[k], dz, length[k])
        out[i] = not np.any(bad)
    return out


def step_cell_clear(
    heights: npt.NDArray[np.float64],
    surface: StepSurface,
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
    """Whether a ray piece in a step cell stays on or above its pixels (see the kernel's
    ``_step_cell_clear``): cut the piece at every pixel edge leaving the fitted corner, find
    each part's node by its midpoint's angle around the corner, compare both ends."""
    cc, cr = surface.corner_col, surface.corner_row
    vc, vr = cc[r0 + 1, c0 + 1], cr[r0 + 1, c0 + 1]

    def edge_point(ac: float, ar: float, bc: float, br: float, on_col: bool, value: float) -> tuple[float, float]:
        if on_col:
            w = (value - ac) / (bc - ac)
            return value, ar + w * (br - ar)
        w = (value - ar) / (br - ar)
        return ac + w * (bc - ac), value

    ends = [
        edge_point(cc[r0, c0 + 1], cr[r0, c0 + 1], vc, vr, False, float(r0)),
        edge_point(vc, vr, cc[r0 + 1, c0 + 2], cr[r0 + 1, c0 + 2], True, float(c0 + 1)),
        edge_point(vc, vr, cc[r0 + 2, c0 + 1], cr[r0 + 2, c0 + 1], False, float(r0 + 1)),
        edge_point(cc[r0 + 1, c0], cr[r0 + 1, c0], vc, vr, True, float(c0)),
    ]
    th = [math.atan2(er - vr, ec - vc) for ec, er in ends]
    if th[3] <= 0.0:
        th[3] += 2.0 * math.pi
    cuts = []
    for ec, er in ends:
        wc, wr = ec - vc, er - vr
        den = dc * wr - dr * wc
        if den == 0.0:
            continue
        oc, orow = vc - pc, vr - pr
        s = (oc * wr - orow * wc) / den
        w = (oc * dr - orow * dc) / den
        if 0.0 < s < length and 0.0 <= w <= 1.0:
            cuts.append(s)
    bounds = [0.0] + sorted(set(cuts)) + [length]
    for s_a, s_b in zip(bounds[:-1], bounds[1:]):
        s_mid = 0.5 * (s_a + s_b)
        phi = math.atan2(pr + s_mid * dr - vr, pc + s_mid * dc - vc)
        if th[0] <= phi < th[1]:
            rn, cn = r0, c0 + 1
        elif th[1] <= phi < th[2]:
            rn, cn = r0 + 1, c0 + 1
        else:
            if phi < th[2]:
                phi += 2.0 * math.pi
            rn, cn = (r0 + 1, c0) if phi < th[3] else (r0, c0)
        base, gc, gr = heights[rn, cn], surface.grad_col[rn, cn], surface.grad_row[rn, cn]
        for s in (s_a, s_b):
            if z0 + dz * s < base + gc * (pc + s * dc - cn) + gr * (pr + s * dr - rn):
                return False
    return True


def camera_views(
    scene: Scene, pose: Sequence[float] | npt.NDArray[np.float64], step_m: float | None = None
) -> tuple[npt.NDArray[np.int32], npt.NDArray[np.int8], npt.NDArray[np.float64]]:
    """(index, sector, dist_m) of the samples seen from ``pose``, index sorted ascending.

    With ``step_m`` the line of sight is the plain point march at that step instead of the
    exact cell walk (the benchmark compares the two).
    """
    cx, cy, cz, yaw, pitch = (float(v) for v in pose)
    f, r, u = camera_axes(yaw, pitch)
    # Privacy samples appended after the binned ones follow their own scene's rules (below).
    m = int(scene.bin_start[-1])
    dx = scene.xyz[:m, 0] - cx
    dy = scene.xyz[:m, 1] - cy
    dz = scene.xyz[:m, 2] - cz
    dist2 = dx * dx + dy * dy + dz * dz
    depth = dx * f[0] + dy * f[1] + dz * f[2]
    across = dx * r[0] + dy * r[1] + dz * r[2]
    upward = dx * u[0] + dy * u[1] + dz * u[2]
    dist = np.sqrt(dist2)
    n = scene.normal[:m]
    facing = -(n[:, 0] * dx + n[:, 1] * dy + n[:, 2] * dz)
    ok = (
        (dist2 <= scene.far_m * scene.far_m)
        & (dist2 >= scene.near_m * scene.near_m)
        & (depth > 0.0)
        & (np.abs(across) <= depth * scene.tan_half_h)
        & (np.abs(upward) <= depth * scene.tan_half_v)
        & (facing >= scene.cos_max_incidence * dist)
    )
    index = np.nonzero(ok)[0]
    if scene.occlusion and index.size:
        start = scene.xyz[index] + scene.eps_m * scene.normal[index]
        camera_xyz = np.array([cx, cy, cz])
        if step_m is None:
            clear = line_of_sight(start, camera_xyz, scene.heights, scene.gx0, scene.gy0, scene.cell, scene.step_m, scene.surface)
        else:
            clear = point_march(start, camera_xyz, scene.heights, scene.gx0, scene.gy0, scene.cell, step_m, scene.surface)
        index = index[clear]
    width = 2.0 * math.pi / scene.sectors
    sector = np.empty(index.size, np.int8)
    for k, i in enumerate(index):
        azimuth = math.atan2(-dx[i], -dy[i])
        if azimuth < 0.0:
            azimuth += 2.0 * math.pi
        sector[k] = min(int(azimuth / width), scene.sectors - 1)
    index, dist = index.astype(np.int32), dist[index]
    privacy = getattr(scene, "privacy", None)
    if privacy is not None:
        p_index, _, p_dist = camera_views(privacy, pose, step_m)
        p_index = scene.n_surface + privacy.order[p_index]
        if scene.overflight is not None and scene.overflight.intersects(shapely.Point(cx, cy)):
            p_index, p_dist = np.append(p_index, scene.overflight_index), np.append(p_dist, 0.0)
        index = np.concatenate([index, p_index.astype(np.int32)])
        sector = np.concatenate([sector, np.zeros(p_index.size, np.int8)])
        dist = np.concatenate([dist, p_dist])
    return cast("npt.NDArray[np.int32]", index), sector, dist


def network_counts(
    scene: Scene, poses: Sequence[Sequence[float]] | npt.NDArray[np.float64]
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """(views (n,), sector_counts (n, sectors)) for a whole network; under the count-based
    objectives views are effective views (``parallax_redundancy`` taken off)."""
    views = np.zeros(scene.n, np.int64)
    sectors = np.zeros((scene.n, scene.sectors), np.int64)
    for pose in poses:
        index, sector, _ = camera_views(scene, pose)
        views[index] += 1
        np.add.at(sectors, (index, sector.astype(np.int64)), 1)
    if scene.parallax_radius_m > 0 and scene.objective != 2:
        views -= parallax_redundancy(scene, poses)
    return views, sectors


def parallax_redundancy(scene: Scene, poses: npt.ArrayLike) -> np.ndarray:
    """Per sample, its views less its classes of alike views: two views are alike when their
    cameras are closer than ``scene.parallax_radius_m`` and the rays from the sample to them
    are less than the threshold apart; classes are the connected groups of alike views."""
    poses = np.asarray(poses, np.float64)
    seen = [set(camera_views(scene, pose)[0].tolist()) for pose in poses]
    out = np.zeros(scene.n, np.int64)
    for i in range(scene.n):
        cams = [k for k in range(len(poses)) if i in seen[k]]
        group = {k: k for k in cams}

        def root(k: int, group: dict[int, int] = group) -> int:
            while group[k] != k:
                k = group[k]
            return k

        for x, a in enumerate(cams):
            for b in cams[x + 1 :]:
                if np.linalg.norm(poses[a, :3] - poses[b, :3]) >= scene.parallax_radius_m:
                    continue
                ra, rb = poses[a, :3] - scene.xyz[i], poses[b, :3] - scene.xyz[i]
                cos = ra @ rb / (np.linalg.norm(ra) * np.linalg.norm(rb))
                if cos > scene.min_parallax_cos and root(a) != root(b):
                    group[root(b)] = root(a)
        out[i] = len(cams) - len({root(k) for k in cams})
    return out


def score(
    scene: Scene,
    poses: Sequence[Sequence[float]] | npt.NDArray[np.float64],
    counts: tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]] | None = None,
) -> float:
    """The fitness of ``fitness.score`` (thesis eq. 3.2 or the coverage objective), summed in
    scene order; ``counts`` the network's ``network_counts`` if already known."""
    views, sectors = counts if counts is not None else network_counts(scene, poses)
    m, cap = scene.min_views, scene.views_cap
    v = np.minimum(views, cap) if cap > 0 else views
    occupied = (sectors > 0).sum(axis=1)
    if scene.objective == 1:  # coverage objective
        positive = np.where(views >= m, scene.weight * (m + 1.0 + occupied / scene.sectors), np.where(views > 0, scene.weight * views, 0.0))
    else:  # thesis eq. 3.2
        positive = np.where(views >= m, scene.weight * ((v - (m - 1)) + occupied), 0.0)
    per_sample = np.where(scene.weight > 0, positive, np.where(views >= 1, scene.weight, 0.0))
    # Each term rounded to a multiple of 2**-28 and summed exactly, as the kernel sums.
    scale = float(1 << 28)
    total = sum(int(v) for v in np.floor(per_sample * scale + 0.5))
    return total / scale


def coverage(
    scene: Scene,
    poses: Sequence[Sequence[float]] | npt.NDArray[np.float64],
    counts: tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]] | None = None,
) -> dict:
    views, _ = counts if counts is not None else network_counts(scene, poses)
    positive = scene.weight > 0
    area = scene.area_m2[positive]
    v = views[positive]
    m = scene.min_views
    return {
        "coverage": area[v >= 1].sum() / area.sum(),
        "functional_coverage": area[v >= m].sum() / area.sum(),
        "coverage_count": (v >= 1).mean(),
        "functional_coverage_count": (v >= m).mean(),
    }


def solid_noise_reference(
    points: npt.ArrayLike, footprint_m: npt.ArrayLike, seed: int, base_wavelength_m: float, octaves: int
) -> np.ndarray:
    """(n,) band-limited fractal gradient noise of ``texture.solid_noise``, vectorised over points.

    Every octave is computed for every point (faded octaves with weight 0); the hash uses the
    same 32-bit values in int64, and every sum and product is taken in the kernel's order.
    """
    m32, mix = 0xFFFFFFFF, 0x45D9F3B
    gradients = np.array(
        [[1, 1, 0], [-1, 1, 0], [1, -1, 0], [-1, -1, 0], [1, 0, 1], [-1, 0, 1], [1, 0, -1], [-1, 0, -1],
         [0, 1, 1], [0, -1, 1], [0, 1, -1], [0, -1, -1], [1, 1, 0], [-1, 1, 0], [0, -1, 1], [0, -1, -1]],
        dtype=np.float64,
    )  # fmt: skip

    def hash32(x: int | npt.NDArray[np.int64]) -> int | npt.NDArray[np.int64]:
        x = (((x >> 16) ^ x) * mix) & m32
        x = (((x >> 16) ^ x) * mix) & m32
        return (x >> 16) ^ x

    def quintic(t: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        return t * t * t * (t * (t * 6.0 - 15.0) + 10.0)

    def corner(
        h: int | npt.NDArray[np.int64], fx: npt.NDArray[np.float64], fy: npt.NDArray[np.float64], fz: npt.NDArray[np.float64]
    ) -> npt.NDArray[np.float64]:
        g = gradients[h & 15]
        return g[:, 0] * fx + g[:, 1] * fy + g[:, 2] * fz

    def gradient_noise(
        u: npt.NDArray[np.float64], v: npt.NDArray[np.float64], w: npt.NDArray[np.float64], salt: int | npt.NDArray[np.int64]
    ) -> npt.NDArray[np.float64]:
        i = [np.floor(c).astype(np.int64) for c in (u, v, w)]
        fx, fy, fz = u - i[0], v - i[1], w - i[2]
        lo = [c & m32 for c in i]
        hi = [(c + 1) & m32 for c in i]
        n: dict[tuple[int, int, int], npt.NDArray[np.float64]] = {}
        for a, (xa, dx) in enumerate(((lo[0], 0.0), (hi[0], 1.0))):
            hx = hash32(salt ^ xa)
            for b, (yb, dy) in enumerate(((lo[1], 0.0), (hi[1], 1.0))):
                hxy = hash32(hx ^ yb)
                for c, (zc, dz) in enumerate(((lo[2], 0.0), (hi[2], 1.0))):
                    n[a, b, c] = corner(hash32(hxy ^ zc), fx - dx if a else fx, fy - dy if b else fy, fz - dz if c else fz)
        sx, sy, sz = quintic(fx), quintic(fy), quintic(fz)
        a00 = n[0, 0, 0] + sx * (n[1, 0, 0] - n[0, 0, 0])
        a10 = n[0, 1, 0] + sx * (n[1, 1, 0] - n[0, 1, 0])
        a01 = n[0, 0, 1] + sx * (n[1, 0, 1] - n[0, 0, 1])
        a11 = n[0, 1, 1] + sx * (n[1, 1, 1] - n[0, 1, 1])
        b0 = a00 + sy * (a10 - a00)
        b1 = a01 + sy * (a11 - a01)
        return b0 + sz * (b1 - b0)

    points = np.asarray(points, dtype=np.float64)
    f = np.asarray(footprint_m, dtype=np.float64)
    seed = int(seed)
    s = hash32(seed & m32)
    s = hash32(s ^ ((seed >> 32) & m32))
    total = np.zeros(points.shape[0])
    weight_sum = np.zeros(points.shape[0])
    scale, amplitude = 1.0, 1.0
    for k in range(octaves):
        wavelength = base_wavelength_m / scale
        frequency = scale / base_wavelength_m
        salt = hash32(s ^ k)
        offset = [(hash32(salt ^ (a + 1)) & 0xFFFF) / 65536.0 for a in range(3)]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (wavelength - 2.0 * f) / (2.0 * f)
        fade = np.where(wavelength >= 4.0 * f, 1.0, np.where(wavelength <= 2.0 * f, 0.0, t * t * (3.0 - 2.0 * t)))
        weight = amplitude * fade
        coords = [points[:, a] * frequency + offset[a] for a in range(3)]
        total += weight * gradient_noise(coords[0], coords[1], coords[2], salt)
        weight_sum += weight
        scale *= 2.0
        amplitude *= 0.8
    return total / np.maximum(weight_sum, 1.0)


def reconstruction_score(scene: Scene, poses: npt.ArrayLike) -> float:
    """The reconstruction objective (``voar.kernels.reconstruction``) from scratch: every pair
    of cameras seeing each sample, every pair of photos for partners, every sky ray marched."""
    from voar.kernels import reconstruction as rc

    poses = np.asarray(poses, dtype=np.float64)
    seen = [camera_views(scene, p) for p in poses]
    axes = [camera_axes(float(p[3]), float(p[4])) for p in poses]
    cams: list[list[int]] = [[] for _ in range(scene.n)]
    for c, (index, _, _) in enumerate(seen):
        for i in index:
            cams[i].append(c)
    views = np.array([len(c) for c in cams])
    # Only the surface counts toward a pair's overlap and a photo's depth, not privacy samples.
    surface = [scene.weight[index] > 0 for index, _, _ in seen]
    sets = [set(index[keep].tolist()) for (index, _, _), keep in zip(seen, surface)]
    depths = [dist[keep].mean() if keep.any() else 0.0 for (_, _, dist), keep in zip(seen, surface)]
    n_cam = len(poses)
    stereo = np.zeros((n_cam, n_cam), bool)
    for a in range(n_cam):
        for b in range(a + 1, n_cam):
            stereo[a, b] = stereo[b, a] = _stereo_pair(a, b, poses, axes, sets, depths)
    pair_q = np.zeros(scene.n, np.int64)
    for i, cs in enumerate(cams):
        for ka in range(len(cs)):
            for kb in range(ka + 1, len(cs)):
                if not stereo[cs[ka], cs[kb]]:
                    continue
                q = _pair_q(scene.xyz[i], scene.normal[i], poses[cs[ka], :3], axes[cs[ka]], poses[cs[kb], :3], axes[cs[kb]], scene.far_m)
                pair_q[i] += int(math.floor(q * rc.Q_SCALE + 0.5))
    # Each sample's credit in the kernel's fixed point (rc.CREDIT_SCALE), summed in integers.
    credit = 0
    for i in range(scene.n):
        w = scene.weight[i]
        if w > 0.0 and pair_q[i] > 0:
            credit += math.floor(w * _sample_value(pair_q[i] / rc.Q_SCALE) * rc.CREDIT_SCALE + 0.5)
        elif w < 0.0 and views[i] >= 1:
            credit += math.floor(w * rc.CREDIT_SCALE + 0.5)
    total = credit / rc.CREDIT_SCALE
    if n_cam == 0:
        return total
    partners = 0
    for a in range(n_cam):
        found = 0
        depth = depths[a]
        for b in range(n_cam):
            if b == a or not sets[a]:
                continue
            if len(sets[a] & sets[b]) < rc.PARTNER_OVERLAP * len(sets[a]):
                continue
            if axes[a][0] @ axes[b][0] < math.cos(math.radians(rc.PARTNER_CONVERGENCE_DEG)):
                continue
            if _in_plane_rotation(axes[a], axes[b]) > math.radians(rc.PARTNER_ROTATION_DEG):
                continue
            ratio = np.linalg.norm(poses[b, :3] - poses[a, :3]) / max(depth, 1e-9)
            if rc.PARTNER_BASE_DEPTH[0] <= ratio <= rc.PARTNER_BASE_DEPTH[1]:
                found += 1
            elif rc.CROWD_BASE_DEPTH[0] <= ratio < rc.CROWD_BASE_DEPTH[1]:
                found -= 1
        partners += max(min(found, rc.PARTNER_CAP), -rc.PARTNER_CAP)
    sky = sum(_sky_misses(scene, p) for p in poses)
    weight = scene.weight[scene.weight > 0].sum()
    total += rc.PARTNER_WEIGHT * weight / n_cam * partners / 2.0
    total -= rc.SKY_WEIGHT * weight / n_cam * sky / (rc.SKY_RAYS * rc.SKY_RAYS)
    return total


def _stereo_pair(a: int, b: int, poses: npt.NDArray[np.float64], axes: list[np.ndarray], sets: list[set[int]], depths: list[float]) -> bool:
    """Whether photos a and b make a pair the dense step can use (``reconstruction.stereo_pair``)."""
    from voar.kernels import reconstruction as rc

    if axes[a][0] @ axes[b][0] < math.cos(math.radians(rc.STEREO_AXES_DEG)):
        return False
    shared = len(sets[a] & sets[b])
    for r, o in ((a, b), (b, a)):
        if not sets[r] or shared < rc.STEREO_OVERLAP * len(sets[r]):
            continue
        base = poses[o, :3] - poses[r, :3]
        length = np.linalg.norm(base)
        lo, hi = rc.STEREO_BASE_DEPTH
        if lo * depths[r] <= length <= hi * depths[r] and abs(base @ axes[r][0]) <= rc.STEREO_ALONG_AXIS * length:
            return True
    return False


def _in_plane_rotation(a: np.ndarray, b: np.ndarray) -> float:
    """Angle between a's right axis and b's right axis projected on a's image plane, a half turn
    counting as none."""
    p = b[1] - (b[1] @ a[0]) * a[0]
    k = abs(math.atan2(p @ a[2], p @ a[1]))
    return min(k, math.pi - k)


def _sample_value(h: float) -> float:
    """A sample's credit for its reconstructability h (``reconstruction.sample_value``)."""
    from voar.kernels import reconstruction as rc

    first = 1.0 - math.exp(-h / rc.H_FIRST)
    redundant = 1.0 - math.exp(-h / rc.H_REDUNDANT)
    return rc.FIRST_SHARE * first + (1.0 - rc.FIRST_SHARE) * redundant


def _pair_q(
    point: npt.NDArray[np.float64],
    normal: npt.NDArray[np.float64],
    a: npt.NDArray[np.float64],
    a_axes: npt.NDArray[np.float64],
    b: npt.NDArray[np.float64],
    b_axes: npt.NDArray[np.float64],
    far: float,
) -> float:
    from voar.kernels import reconstruction as rc

    va, vb = a - point, b - point
    da, db = np.linalg.norm(va), np.linalg.norm(vb)
    if da <= 0.0 or db <= 0.0:
        return 0.0
    # w1 w3 as the kernel reads it: the formulas tabulated over cos(alpha), interpolated.
    cos_alpha = min(max(float(va @ vb) / (da * db), -1.0), 1.0)
    table = rc.PARALLAX
    t = math.sqrt(0.5 * (1.0 - cos_alpha)) * rc.PARALLAX_TABLE_SIZE
    k = min(int(math.floor(t)), rc.PARALLAX_TABLE_SIZE - 1)
    w13 = table[k] * (1.0 - (t - k)) + table[k + 1] * (t - k)
    w2 = 1.0 - min(max(da, db) * math.sin(rc.ALPHA1) / (far * math.sqrt(max(1.0 - cos_alpha * cos_alpha, 1e-12))), 1.0)
    cos_t = max(min(float(normal @ va) / da, float(normal @ vb) / db), 0.0)
    kappa = math.degrees(0.5 * (_in_plane_rotation(a_axes, b_axes) + _in_plane_rotation(b_axes, a_axes)))
    rot = _ramp(kappa, rc.ROT_FREE_DEG, rc.ROT_ZERO_DEG, rc.ROT_FLOOR)
    mean_axis, base = a_axes[0] + b_axes[0], b - a
    out_of_plane = math.degrees(math.asin(min(abs(float(base @ mean_axis)) / float(np.linalg.norm(mean_axis) * np.linalg.norm(base)), 1.0)))
    geometry = rot * _ramp(out_of_plane, 0.0, rc.BASELINE_ZERO_DEG, 0.0)
    if cos_alpha > rc.COS_CROWD:
        return -rc.CROWD_CHARGE * cos_t * geometry  # a crowding pair (``reconstruction.CROWD_PARALLAX_DEG``)
    q = w13 * w2 * cos_t * geometry
    if abs(float(normal[2])) < rc.WALL_NZ:
        axes_deg = math.degrees(math.acos(min(max(float(a_axes[0] @ b_axes[0]), -1.0), 1.0)))
        q *= _ramp(axes_deg, 0.0, rc.STEREO_AXES_DEG, 0.0)
    return q


def _ramp(deg: float, free: float, zero: float, floor: float) -> float:
    """1 up to ``free``, linear down to ``floor`` at ``zero`` and beyond."""
    if deg <= free:
        return 1.0
    return floor if deg >= zero else 1.0 - (1.0 - floor) * (deg - free) / (zero - free)


def _sky_misses(scene: Scene, pose: npt.NDArray[np.float64]) -> int:
    """Rays of the sky grid that meet no terrain within twice the far limit, marched at the cell."""
    from voar.kernels import reconstruction as rc

    f, r, u = camera_axes(float(pose[3]), float(pose[4]))
    ny, nx = scene.heights.shape
    x_lo, x_hi = scene.gx0, scene.gx0 + (nx - 1) * scene.cell
    y_lo, y_hi = scene.gy0 - (ny - 1) * scene.cell, scene.gy0
    misses = 0
    steps = np.arange(1, int(2.0 * scene.far_m / scene.cell) + 1) * scene.cell
    for i in range(rc.SKY_RAYS):
        for j in range(rc.SKY_RAYS):
            d = (
                f
                + (2.0 * (i + 0.5) / rc.SKY_RAYS - 1.0) * scene.tan_half_h * r
                + (2.0 * (j + 0.5) / rc.SKY_RAYS - 1.0) * scene.tan_half_v * u
            )
            d = d / np.linalg.norm(d)
            pts = pose[:3] + steps[:, None] * d
            inside = (pts[:, 0] >= x_lo) & (pts[:, 0] <= x_hi) & (pts[:, 1] >= y_lo) & (pts[:, 1] <= y_hi)
            # The march stops where the ray leaves the grid.
            stop = np.argmin(inside) if not inside.all() else inside.size
            pts = pts[:stop]
            below = pts[:, 2] <= bilinear(scene.heights, scene.gx0, scene.gy0, scene.cell, pts[:, 0], pts[:, 1])
            misses += 0 if below.any() else 1
    return misses


def _ramp_s(dv: float, accel: float, jerk: float) -> float:
    # An S-curve: jerk up to full acceleration, hold it, jerk down; or a jerk-only triangle.
    if dv <= 0.0:
        return 0.0
    t_jerk = accel / jerk
    if dv >= accel * t_jerk:
        return 2.0 * t_jerk + (dv - accel * t_jerk) / accel
    return 2.0 * math.sqrt(dv / jerk)


def _horizontal_s(d: float, v0: float, v1: float, vmax: float, accel: float, jerk: float) -> float:
    from scipy.optimize import brentq

    if d <= 0.0:
        return 0.0
    v0, v1 = min(v0, vmax), min(v1, vmax)

    def span(vp: float) -> float:
        return 0.5 * (v0 + vp) * _ramp_s(vp - v0, accel, jerk) + 0.5 * (vp + v1) * _ramp_s(vp - v1, accel, jerk)

    if span(vmax) <= d:
        return _ramp_s(vmax - v0, accel, jerk) + _ramp_s(vmax - v1, accel, jerk) + (d - span(vmax)) / vmax
    lo = max(v0, v1)
    if span(lo) >= d:
        return 2.0 * d / (v0 + v1)
    peak = brentq(lambda vp: span(vp) - d, lo, vmax, xtol=1e-13)
    return _ramp_s(peak - v0, accel, jerk) + _ramp_s(peak - v1, accel, jerk)


def flight_estimate_s(
    pos: npt.NDArray[np.float64],
    yaw: npt.NDArray[np.float64],
    pitch: npt.NDArray[np.float64],
    v_pass: npt.NDArray[np.float64],
    home: npt.NDArray[np.float64],
    params: npt.NDArray[np.float64],
    fixed_s: float,
) -> float:
    """``voar.kernels.flight.flight_estimate_s`` in Python: the S-curve's peak speed found by a
    root finder, the photo rule written out per arc, the nearest-neighbour tour and the 2-opt
    passes written out plainly."""
    from voar.kernels import flight as k

    pos, yaw = np.asarray(pos, float), np.asarray(yaw, float)
    if len(pos) == 0:
        return 0.0
    p = [float(v) for v in params]
    accel, jerk = p[k.ACCEL], p[k.JERK]
    nodes = np.vstack([np.asarray(home, float)[None], pos])
    heading = np.concatenate([[p[k.HOME_YAW]], yaw])
    tilt = np.concatenate([[np.nan], np.asarray(pitch, float)])
    speed = np.concatenate([[0.0], np.asarray(v_pass, float)])
    leave = np.minimum(speed, p[k.PASS_MAX])  # a photo on the move is passed, and left, no faster
    m = len(nodes)

    def leg(i: int, j: int, v0: float, v1: float, vmax: float) -> float:
        d = math.hypot(nodes[j, 0] - nodes[i, 0], nodes[j, 1] - nodes[i, 1])
        dz = nodes[j, 2] - nodes[i, 2]
        rate = p[k.CLIMB] if dz >= 0 else p[k.DESCENT]
        vertical = _horizontal_s(abs(dz), 0.0, 0.0, rate, p[k.ACCEL_Z], p[k.JERK_Z])
        return max(_horizontal_s(d, v0, v1, vmax, accel, jerk), vertical)

    cost = np.zeros((m, m))
    for i in range(m):
        for j in range(m):
            if i == j:
                continue
            if j == 0:
                cost[i, j] = leg(i, j, leave[i], 0.0, p[k.SPEED])
                continue
            yaw_turn = 180.0 if math.isnan(heading[i]) else abs((heading[j] - heading[i] + 180.0) % 360.0 - 180.0)
            pitch_turn = 0.0 if math.isnan(tilt[i]) else abs(tilt[j] - tilt[i])
            turn = max(yaw_turn / p[k.YAW_RATE], pitch_turn / p[k.GIMBAL_RATE])
            on_the_move = p[k.ON_THE_MOVE] > 0 and speed[j] > 0
            moving = leg(i, j, leave[i], leave[j], speed[j]) if on_the_move else math.inf
            if on_the_move and (turn <= 0 or turn + p[k.SETTLE] <= moving):
                cost[i, j] = max(moving, p[k.INTERVAL])
            else:
                stop = 0.5 * _ramp_s(leave[j], accel, jerk) + turn + p[k.SETTLE] + p[k.HOLD]
                cost[i, j] = leg(i, j, leave[i], 0.0, p[k.SPEED]) + stop
    tour = [0]
    left = set(range(1, m))
    while left:
        here = tour[-1]
        nxt = min(sorted(left), key=lambda j: cost[here, j])  # the first of the cheapest
        tour.append(nxt)
        left.remove(nxt)
    sym = cost + cost.T
    for _ in range(50):
        improved = False
        for i in range(m - 1):
            for kk in range(i + 2, m):
                a, b, c, e = tour[i], tour[i + 1], tour[kk], tour[(kk + 1) % m]
                if e == a:
                    continue
                if sym[a, c] + sym[b, e] < sym[a, b] + sym[c, e] - 1e-9:
                    tour[i + 1 : kk + 1] = tour[i + 1 : kk + 1][::-1]
                    improved = True
        if not improved:
            break
    legs = list(zip(tour, tour[1:] + tour[:1]))
    forward = sum(cost[i, j] for i, j in legs)
    backward = sum(cost[j, i] for i, j in legs)
    return float(min(forward, backward) + fixed_s)
