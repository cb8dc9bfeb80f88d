"""The grids with obliques: the surveys a careful pilot flies over a site with structures.

``five_direction_grid`` is the oblique survey ground stations fly (DJI's Smart Oblique, the
five-camera rigs): at each point of a nadir grid one nadir photo and four obliques, 45 degrees
down, looking along and across the lines from each side at that point's ground, so every
part of the site is seen straight down and from four sides.

``grid_with_obliques`` is the orbit survey: a nadir lawn-mower grid (``voar.grid``) takes most of the photos; the rest are an orbit of
``per_structure`` oblique photos (45 degrees down, evenly round) about each of the site's
largest structures, looking at its centre from the grid's range.  At a given photo count the
grid gives up what the orbits take, so the two compare at equal photos with the optimiser.

A structure is a connected group of roof and wall samples (``voar.site.samples``); they are
ranked by wall area, and as many are orbited as fit in ``max_share`` of the photos (the issue's
example flew 24 obliques beside 55 grid photos); a structure too large to frame from the
height limit (a terrace's retaining wall) is left to the grid.
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING

import numpy as np
from scipy import ndimage

from voar.grid import GridPlan, standard_grid
from voar.site.samples import KIND_ROOF, KIND_WALL

if TYPE_CHECKING:
    from voar.camera import Camera
    from voar.config import GridSpec, NetworkSpec
    from voar.site import Site

OBLIQUE_PITCH_DEG = -45.0
#: The five directions: nadir, then obliques facing along the line, right, back and left.
FIVE_DIRECTIONS = 5


@dataclasses.dataclass(frozen=True)
class Structure:
    centre_xy: tuple[float, float]
    target_z: float
    radius_m: float
    wall_area_m2: float


def site_structures(site: Site) -> list[Structure]:
    """The site's structures, largest wall area first."""
    s = site.samples
    t = site.terrain
    raised = (s.kind == KIND_ROOF) | (s.kind == KIND_WALL)
    if not raised.any():
        return []
    col = np.clip(np.round((s.xyz[:, 0] - t.x0_m) / t.cell_m).astype(int), 0, t.shape[1] - 1)
    row = np.clip(np.round((t.y0_m - s.xyz[:, 1]) / t.cell_m).astype(int), 0, t.shape[0] - 1)
    mask = np.zeros(t.shape, bool)
    mask[row[raised], col[raised]] = True
    labels, n = ndimage.label(ndimage.binary_dilation(mask, iterations=1), structure=np.ones((3, 3)))
    out = []
    which = labels[row, col]
    for k in range(1, n + 1):
        mine = raised & (which == k)
        walls = mine & (s.kind == KIND_WALL)
        if not walls.any():
            continue
        area = s.area_m2[mine]
        c = (s.xyz[mine, :2] * area[:, None]).sum(axis=0) / area.sum()
        radius = float(np.hypot(*(s.xyz[mine, :2] - c).T).max())
        out.append(
            Structure(
                (float(c[0]), float(c[1])),
                float(np.average(s.xyz[walls, 2], weights=s.area_m2[walls])),
                radius,
                float(s.area_m2[walls].sum()),
            )
        )
    return sorted(out, key=lambda st: -st.wall_area_m2)


def grid_with_obliques(
    site: Site,
    camera: Camera,
    spec: GridSpec,
    network: NetworkSpec,
    per_structure: int = 8,
    max_share: float = 0.4,
    far_m: float | None = None,
) -> GridPlan:
    """A nadir grid plus oblique orbits about the largest structures, ``network.photos`` in all.

    ``spec`` is the job's grid section with ``photos`` set (the total); the grid is planned
    for what the orbits leave.  Without structures it is the plain grid.
    """
    total = int(spec.photos or network.photos)
    # An orbit must see the whole structure from below the height limit: long retaining
    # walls and terraces are the grid's.
    top = min(network.max_agl_m, network.ceiling_agl_m)
    reach = top / math.sin(math.radians(-OBLIQUE_PITCH_DEG)) * math.tan(math.radians(camera.vfov_deg) / 2) / 1.2
    structures = [st for st in site_structures(site) if st.radius_m <= reach]
    n_orbits = min(len(structures), int(max_share * total) // per_structure)
    if n_orbits == 0:
        return standard_grid(site, camera, spec.model_copy(update={"photos": total}), network)
    grid = standard_grid(site, camera, spec.model_copy(update={"photos": total - n_orbits * per_structure}), network)
    range_m = grid.altitude_agl_m
    tan_v = math.tan(math.radians(camera.vfov_deg) / 2)
    poses = []
    start = math.radians(grid.angle_deg)
    for st in structures[:n_orbits]:
        # Far enough that the whole structure is in the picture, and at least the grid's range.
        slant = max(range_m, 1.2 * st.radius_m / tan_v)
        if far_m is not None:
            slant = min(slant, 0.9 * far_m)
        for k in range(per_structure):
            az = start + 2 * math.pi * k / per_structure
            horiz = slant * math.cos(math.radians(-OBLIQUE_PITCH_DEG))
            x = st.centre_xy[0] + horiz * math.sin(az)
            y = st.centre_xy[1] + horiz * math.cos(az)
            ground = float(site.terrain.height_at(np.array([x]), np.array([y]))[0])
            z = st.target_z + slant * math.sin(math.radians(-OBLIQUE_PITCH_DEG))
            z = min(max(z, ground + network.min_agl_m), ground + min(network.max_agl_m, network.ceiling_agl_m))
            pitch = -math.degrees(math.atan2(z - st.target_z, horiz))
            yaw = math.degrees(math.atan2(st.centre_xy[0] - x, st.centre_xy[1] - y)) % 360.0
            poses.append((x, y, z, yaw, max(pitch, camera.gimbal_pitch_min_deg)))
    obliques = np.array(poses, dtype=np.float64)
    notes = grid.notes + (f"{n_orbits} orbits of {per_structure} oblique photos ({OBLIQUE_PITCH_DEG:g} deg) about the largest structures",)
    return dataclasses.replace(
        grid,
        poses=np.vstack([grid.poses, obliques]),
        line=np.concatenate([grid.line, np.full(len(obliques), -1, np.int32)]),
        notes=notes,
    )


def five_direction_grid(site: Site, camera: Camera, spec: GridSpec, network: NetworkSpec) -> GridPlan:
    """A nadir grid whose every point is photographed straight down and from four sides.

    ``spec`` is the job's grid section with ``photos`` (the total, as the optimiser's) or a
    height.  The nadir grid gets a fifth of the photos and fixes the height; each oblique is
    taken from that height above its target, 45 degrees down towards the nadir photo's ground
    point, from along the line ahead, behind and to either side (as a five-lens rig or a
    gimbal turning at each point).  With a photo count that is not a multiple of five, the
    obliques of the last points are left out to match it.
    """
    total = spec.photos
    nadir_spec = spec if total is None else spec.model_copy(update={"photos": max(1, -(-int(total) // FIVE_DIRECTIONS))})
    grid = standard_grid(site, camera, nadir_spec, network)
    n_points = grid.poses.shape[0]
    keep = n_points * FIVE_DIRECTIONS if total is None else int(total)
    ground = site.terrain.height_at(grid.poses[:, 0], grid.poses[:, 1])
    agl = grid.poses[:, 2] - ground
    tilt = math.radians(-OBLIQUE_PITCH_DEG)
    top = min(network.max_agl_m, network.ceiling_agl_m)
    poses, lines = [], []
    for k in range(n_points):
        x, y, z, yaw, _ = grid.poses[k]
        poses.append(grid.poses[k])
        lines.append(grid.line[k])
        horiz = agl[k] / math.tan(tilt)
        for turn in (0.0, 90.0, 180.0, 270.0):
            facing = math.radians(yaw + turn)
            # Stand back from the target against the facing direction, at the nadir's height above it.
            cx, cy = x - horiz * math.sin(facing), y - horiz * math.cos(facing)
            below = float(site.terrain.height_at(np.array([cx]), np.array([cy]))[0])
            cz = min(max(z, below + network.min_agl_m), below + max(top, agl[k]))
            pitch = -math.degrees(math.atan2(cz - ground[k], horiz))
            poses.append((cx, cy, cz, math.degrees(facing) % 360.0, max(pitch, camera.gimbal_pitch_min_deg)))
            lines.append(grid.line[k])
    out = np.asarray(poses, dtype=np.float64)
    line = np.asarray(lines, np.int32)
    if keep < out.shape[0]:
        # Leave out the last points' obliques (never a nadir photo) to match the count.
        drop = out.shape[0] - keep
        oblique_rows = np.flatnonzero(np.arange(out.shape[0]) % FIVE_DIRECTIONS != 0)
        mask = np.ones(out.shape[0], bool)
        mask[oblique_rows[-drop:]] = False
        out, line = out[mask], line[mask]
    notes = grid.notes + (
        f"{n_points} grid points, each photographed nadir and from four sides {-OBLIQUE_PITCH_DEG:g} deg down (five directions): {out.shape[0]} photos",
    )
    return dataclasses.replace(grid, poses=out, line=line, notes=notes)
