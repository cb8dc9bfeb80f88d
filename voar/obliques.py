"""The grid with obliques: the survey a careful pilot flies over a site with structures.

A nadir lawn-mower grid (``voar.grid``) takes most of the photos; the rest are an orbit of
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
