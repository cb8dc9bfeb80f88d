"""Build the true scene of a site: exact geometry for the mill, a step mesh for rasters.

- ``tintic-mill``: the bare ground (hillside and terraces, ``voar.site.mill.mill_ground``)
  as a fine heightfield on a grid aligned with the slope, with each bench riser as an exact
  vertical face on its line, plus every structure of ``mill_features`` as its own solid:
  retaining and free-standing walls as boxes, tanks as rings with their debris as a disc.
  The DSM the optimiser sees is rasterised from the same closed forms, so the DSM is derived
  from the truth and not the other way round.
- ``synthetic-blocks`` and ``synthetic-inspection``: the same, from ``voar.site.blocks`` and
  ``voar.site.inspection``; the inspection site's water tower stands on legs over open
  ground and its trees are occluders (``CLASS_TREE``), which the measurement skips.
- Any raster site: each DSM node becomes a flat pixel tilted with the local slope (steps left
  out of the slope, as the surface samples do), and neighbouring pixels are joined by vertical
  faces, so a step between nodes is a wall between them; the pixel corners are fitted to the
  steps around them, so a wall runs along its own bearing rather than as a staircase.

In the three built-in scenes the judge asks for no surface a camera could never see: every
wall stops ``FOOT_M`` below the ground (or debris) in front of it, and the ground under a
solid top is left out, cut along the top's outline (the inspection site's: left out but for
the cells its walls cross).

Meshes are tessellated to at most ``max_edge_m`` so that nearest-face searches stay local.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Iterator, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt
import shapely
from scipy import ndimage

from voar.errors import SimulateError
from voar.simulate.scene import CLASS_GROUND, CLASS_ROOF, CLASS_TREE, CLASS_WALL, Element, TrueScene
from voar.site.surface import step_surface, wall_step_m

if TYPE_CHECKING:
    from voar.site import Site

__all__ = ["true_scene", "mill_scene", "blocks_scene", "inspection_scene", "raster_scene"]

#: A mesh part: vertices (v, 3), triangles (f, 3), and the class of every face or one for all.
_Part = tuple[npt.NDArray[np.float64], npt.NDArray[np.int64], int | npt.NDArray[np.int8]]

#: Segments around a tank: chord error 2.4 mm on the 8.88 m vessels.
RING_SEGMENTS = 96

#: How far the built-in scenes' walls (and the inspection site's legs and trunks) reach below
#: the ground they stand on: below the 0.5 m heightfield (within millimetres of the closed
#: form), so they meet it without a gap, and no deeper, so the judge does not ask for buried
#: wall.
FOOT_M = 0.05


def true_scene(site: Site, *, wall_slope_deg: float = 50.0, ground_cell_m: float = 0.5, max_edge_m: float = 0.5) -> TrueScene:
    """The true scene of ``site``: the mill's geometry for ``tintic-mill``, else the DSM's step mesh."""
    if site.name == "tintic-mill" and site.dem_source.startswith("built-in"):
        return mill_scene(site, ground_cell_m=ground_cell_m, max_edge_m=max_edge_m)
    if site.name == "synthetic-blocks" and site.dem_source.startswith("built-in"):
        return blocks_scene(site, ground_cell_m=ground_cell_m, max_edge_m=max_edge_m)
    if site.name == "synthetic-inspection" and site.dem_source.startswith("built-in"):
        return inspection_scene(site, ground_cell_m=ground_cell_m, max_edge_m=max_edge_m)
    return raster_scene(site, wall_slope_deg=wall_slope_deg)


# --- the synthetic blocks ---------------------------------------------------------------


def blocks_scene(site: Site, *, ground_cell_m: float = 0.5, max_edge_m: float = 0.5) -> TrueScene:
    """Exact mesh of ``synthetic-blocks``: the hills as a fine heightfield, each building a
    box and the tank a closed cylinder, all from ``voar.site.blocks``' closed forms.

    Completeness counts every face in the AOI, so the scene holds no surface a camera could
    never see: the walls stop ``FOOT_M`` below the ground they stand on (``_stand``), and the
    ground is cut out under each roof along its outline (``_cut_out``).
    """
    from voar.site.blocks import BLOCKS_CRS, blocks_features, blocks_ground

    if f"EPSG:{site.frame.epsg}" != BLOCKS_CRS:
        raise SimulateError(
            f"The blocks' geometry is in {BLOCKS_CRS} but the site's frame is EPSG:{site.frame.epsg}: simulate the built-in site as it is."
        )
    parts: list[_Part] = []
    outlines = []
    for feat in blocks_features():
        cx, cy = feat["centre"]
        bottom = feat["base_m"] - 3.0  # below the hills' swell under its footprint, then cut to the foot
        if feat["kind"] == "building":
            roof, *walls = _box(cx, cy, feat["bearing_deg"], feat["side_m"], feat["side_m"], bottom, feat["top_m"], max_edge_m)
            outlines.append(_box_outline(cx, cy, feat["bearing_deg"], feat["side_m"], feat["side_m"]))
        else:
            r = feat["diameter_m"] / 2.0
            phi = np.linspace(0.0, 2.0 * math.pi, RING_SEGMENTS + 1)
            z = np.linspace(bottom, feat["top_m"], max(1, math.ceil((feat["top_m"] - bottom) / max_edge_m)) + 1)
            side = np.stack(np.broadcast_arrays(cx + r * np.cos(phi)[:, None], cy + r * np.sin(phi)[:, None], z[None, :]), axis=-1)
            walls = [(*_grid_mesh(side), CLASS_WALL)]
            roof_v, roof_f, _ = _disc(cx, cy, r, feat["top_m"], max_edge_m)
            roof = (roof_v, roof_f, CLASS_ROOF)
            outlines.append(_ring_outline(cx, cy, r))
        parts.append(roof)
        parts.extend(_stand(wall, blocks_ground) for wall in walls)
    ground = _cut_out(_heightfield(site, blocks_ground, ground_cell_m), outlines)
    return _assemble([ground, *parts], site.aoi_local, [], "synthetic-blocks geometry (voar.site.blocks)")


def _heightfield(site: Site, ground: Callable[[np.ndarray, np.ndarray], np.ndarray], cell_m: float) -> _Part:
    """The bare ground ``ground(x, y)`` as a ``cell_m`` heightfield over the site's terrain extent."""
    t = site.terrain
    ny, nx = t.shape
    x0, y1 = t.x0_m, t.y0_m
    x1, y0 = t.x0_m + t.cell_m * (nx - 1), t.y0_m - t.cell_m * (ny - 1)
    xs = np.arange(x0, x1 + cell_m / 2, cell_m)
    ys = np.arange(y0, y1 + cell_m / 2, cell_m)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    # (x, y) ordering: d/dx x d/dy points up.
    return (*_grid_mesh(np.stack([gx, gy, ground(gx, gy)], axis=-1)), CLASS_GROUND)


# --- the synthetic inspection site ------------------------------------------------------


def inspection_scene(site: Site, *, ground_cell_m: float = 0.5, max_edge_m: float = 0.5) -> TrueScene:
    """Exact mesh of ``synthetic-inspection`` from ``voar.site.inspection``'s closed forms.

    The ground is a fine heightfield; the block a ring of walls outside and round the
    courtyard under a flat roof; the water tower a closed tank (its underside a wall-class
    face: part of the structure, seen only from below) on four square legs over open
    ground; each tree a square trunk under a closed spheroid crown, of ``CLASS_TREE``: it
    blocks rays and is rendered, but the measurement skips it.

    Completeness counts every face in the AOI, so the scene holds no surface a camera could
    never see: walls, legs and trunks stop ``FOOT_M`` below the ground, and the ground inside
    the block (under its roof) is left out, but for the cells its walls cross.
    """
    from voar.site.inspection import INSPECTION_CRS, building_frame, inspection_features, inspection_ground

    if f"EPSG:{site.frame.epsg}" != INSPECTION_CRS:
        raise SimulateError(
            f"The inspection site's geometry is in {INSPECTION_CRS} but the site's frame is EPSG:{site.frame.epsg}: "
            "simulate the built-in site as it is."
        )
    verts, faces, cls = _heightfield(site, inspection_ground, ground_cell_m)
    for feat in inspection_features():
        if feat["kind"] == "building":
            along, across = building_frame(feat, verts[:, 0], verts[:, 1])
            solid = (np.abs(along) < feat["length_m"] / 2) & (np.abs(across) < feat["width_m"] / 2)
            solid &= (np.abs(along) > feat["court_length_m"] / 2) | (np.abs(across) > feat["court_width_m"] / 2)
            faces = faces[~solid[faces].all(axis=1)]
    parts: list[_Part] = [(verts, faces, cls)]
    for feat in inspection_features():
        parts.extend(inspection_meshes(feat, max_edge_m))
    return _assemble(parts, site.aoi_local, [], "synthetic-inspection geometry (voar.site.inspection)")


def inspection_meshes(feat: dict[str, Any], max_edge_m: float = 0.5) -> list[_Part]:
    """Solids of one ``inspection_features`` entry; what stands on the ground reaches
    ``FOOT_M`` below it (built from 3 m below its centre's ground, then cut to that)."""
    from voar.site.inspection import inspection_ground

    out = []
    for verts, faces, cls in _inspection_solids(feat, max_edge_m):
        verts = verts.copy()
        # Vertical faces keep their plane; the rows below the foot collapse and are dropped.
        verts[:, 2] = np.maximum(verts[:, 2], inspection_ground(verts[:, 0], verts[:, 1]) - FOOT_M)
        out.append((verts, faces, cls))
    return out


def _inspection_solids(feat: dict[str, Any], max_edge_m: float) -> list[_Part]:
    cx, cy = feat["centre"]
    bottom = feat["base_m"] - 3.0
    if feat["kind"] == "building":
        return list(
            _courtyard_block(
                cx,
                cy,
                feat["bearing_deg"],
                (feat["length_m"], feat["width_m"]),
                (feat["court_length_m"], feat["court_width_m"]),
                bottom,
                feat["top_m"],
                max_edge_m,
            )
        )
    if feat["kind"] == "water-tower":
        out = list(_closed_cylinder(cx, cy, feat["diameter_m"] / 2.0, feat["tank_bottom_m"], feat["top_m"], max_edge_m))
        side = feat["leg_side_m"]
        for lx, ly in feat["legs"]:
            # A leg's top meets the tank's underside: its walls only.
            out.extend(list(_box(lx, ly, 0.0, side, side, bottom, feat["tank_bottom_m"], max_edge_m))[1:])
        return out
    if feat["kind"] == "tree":
        side = feat["trunk_side_m"]
        trunk = [(v, f, CLASS_TREE) for v, f, _ in list(_box(cx, cy, 0.0, side, side, bottom, feat["crown_centre_m"], max_edge_m))[1:]]
        a = feat["crown_diameter_m"] / 2.0
        crown = _spheroid(cx, cy, feat["crown_centre_m"], a, feat["crown_half_depth_m"], max_edge_m)
        return [*trunk, (*crown, CLASS_TREE)]
    raise SimulateError(f"An inspection feature of kind {feat['kind']!r} has no mesh: kinds are building, water-tower and tree.")


def _courtyard_block(
    cx: float,
    cy: float,
    angle_deg: float,
    outer: tuple[float, float],
    court: tuple[float, float],
    z0: float,
    z1: float,
    max_edge: float,
) -> Iterator[_Part]:
    """A flat-roofed block round a central courtyard open to the sky.

    ``outer`` and ``court`` are (length along ``angle_deg``, width across).  The outer walls
    face out, the courtyard's walls face into the courtyard, and the roof is the ring between
    them in four pieces; no bottom (the block stands on the ground mesh, buried to ``z0``).
    """
    (length, width), (c_length, c_width) = outer, court
    if not (0.0 < c_length < length and 0.0 < c_width < width):
        raise SimulateError(f"A courtyard of {c_length:g} x {c_width:g} m does not fit inside a {length:g} x {width:g} m block.")
    b = math.radians(angle_deg)
    a = np.array([math.sin(b), math.cos(b), 0.0])  # along
    c = np.array([math.cos(b), -math.sin(b), 0.0])  # across, right of a
    centre = np.array([cx, cy, z1])
    # The outer box's walls as they are; the roof not (it would cover the courtyard).
    yield from list(_box(cx, cy, angle_deg, length, width, z0, z1, max_edge))[1:]
    for verts, faces, cls in list(_box(cx, cy, angle_deg, c_length, c_width, z0, z1, max_edge))[1:]:
        yield verts, faces[:, [0, 2, 1]], cls  # turned round: they face into the courtyard
    # The roof: the two full-width ends along the long axis, then the two sides between them.
    for a0, a1, c0, c1 in (
        (-length / 2, -c_length / 2, -width / 2, width / 2),
        (c_length / 2, length / 2, -width / 2, width / 2),
        (-c_length / 2, c_length / 2, -width / 2, -c_width / 2),
        (-c_length / 2, c_length / 2, c_width / 2, width / 2),
    ):
        lo = centre + a0 * a + c0 * c
        yield (*_parallelogram(lo, (c1 - c0) * c, (a1 - a0) * a, max_edge), CLASS_ROOF)  # c x a = +z


def _closed_cylinder(cx: float, cy: float, radius: float, z0: float, z1: float, max_edge: float) -> Iterator[_Part]:
    """A closed upright cylinder: side (wall), top (roof) and underside (wall, facing down)."""
    phi = np.linspace(0.0, 2.0 * math.pi, RING_SEGMENTS + 1)
    z = np.linspace(z0, z1, max(1, math.ceil((z1 - z0) / max_edge)) + 1)
    side = np.stack(np.broadcast_arrays(cx + radius * np.cos(phi)[:, None], cy + radius * np.sin(phi)[:, None], z[None, :]), axis=-1)
    yield (*_grid_mesh(side), CLASS_WALL)  # (phi, z) ordering: normals out of the axis
    top_v, top_f, _ = _disc(cx, cy, radius, z1, max_edge)
    yield top_v, top_f, CLASS_ROOF
    under_v, under_f, _ = _disc(cx, cy, radius, z0, max_edge)
    yield under_v, under_f[:, [0, 2, 1]], CLASS_WALL


def _spheroid(
    cx: float, cy: float, cz: float, radius: float, half_height: float, max_edge: float
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64]]:
    """A closed spheroid (a tree's crown): horizontal radius ``radius``, vertical semi-axis
    ``half_height``, in rings of at most ``max_edge`` from pole to pole; normals out."""
    phi = np.linspace(0.0, 2.0 * math.pi, RING_SEGMENTS + 1)
    n_theta = max(2, math.ceil(0.5 * math.pi * (radius + half_height) / max_edge))
    theta = np.linspace(0.0, math.pi, n_theta + 1)  # from the top pole down
    st, ct = np.sin(theta)[:, None], np.cos(theta)[:, None]
    pts = np.stack(
        np.broadcast_arrays(cx + radius * st * np.cos(phi)[None, :], cy + radius * st * np.sin(phi)[None, :], cz + half_height * ct),
        axis=-1,
    )
    # (theta, phi) ordering: d/dtheta (down) x d/dphi (east) points out.
    return _grid_mesh(pts)


# --- the mill ----------------------------------------------------------------------------


def mill_scene(site: Site, *, ground_cell_m: float = 0.5, max_edge_m: float = 0.5) -> TrueScene:
    """Exact mesh of the synthetic mill over the site's terrain extent.

    The ground is smooth between risers (undulations of 8.5 m wavelength and more), so a
    0.5 m heightfield is within a millimetre of it; the risers and all concrete are exact.

    Completeness counts every face in the AOI, so the scene holds no surface a camera could
    never see: every wall and ring stops ``FOOT_M`` below the ground in front of it (a
    retaining wall's face on its riser below the lower bench, a tank's inner face below its
    debris), and the ground is cut out under every solid top and inside every tank, whose
    floor is the debris (``_cut_out``); the risers behind the retaining walls go with it.
    """
    from voar.site.mill import MILL_CRS, mill_features

    if f"EPSG:{site.frame.epsg}" != MILL_CRS:
        raise SimulateError(
            f"The mill's geometry is in {MILL_CRS} but the site's frame is EPSG:{site.frame.epsg}: simulate the built-in site as it is."
        )
    t = site.terrain
    ny, nx = t.shape
    rect = (t.x0_m, t.y0_m - t.cell_m * (ny - 1), t.x0_m + t.cell_m * (nx - 1), t.y0_m)
    parts: list[_Part] = []
    outlines = []
    elements = []
    for feat in mill_features():
        parts.extend(_feature_meshes(feat, max_edge_m))
        outlines.append(_feature_outline(feat))
        if feat["kind"] in ("wall", "stem-wall", "tank") and feat["truth_cm"] is not None:
            elements.append(_element(feat))
    ground = _cut_out(_mill_ground(rect, ground_cell_m), outlines)
    return _assemble([ground, *parts], site.aoi_local, elements, "tintic-mill geometry (voar.site.mill)")


def _mill_ground(
    rect: tuple[float, float, float, float], cell_m: float
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64], npt.NDArray[np.int8]]:
    from voar.site.mill import MILL_STEP_LINES_S, mill_from_slope_frame, mill_ground, mill_to_slope_frame

    x0, y0, x1, y1 = rect
    cs, cu = mill_to_slope_frame(np.array([x0, x1, x1, x0]), np.array([y0, y0, y1, y1]))
    s = np.arange(math.floor(cs.min() / cell_m) - 1, math.ceil(cs.max() / cell_m) + 2) * cell_m
    u = np.arange(math.floor(cu.min() / cell_m) - 1, math.ceil(cu.max() / cell_m) + 2) * cell_m
    # Each riser line appears twice, a hair below and above the step, so the rows between the
    # two copies form the vertical face exactly on the line.
    eps = 1e-6
    steps = np.asarray(MILL_STEP_LINES_S, dtype=np.float64)
    s = np.sort(np.concatenate([s[np.all(np.abs(s[:, None] - steps[None, :]) > 1e-9, axis=1)], steps - eps, steps + eps]))
    ss, uu = np.meshgrid(s, u, indexing="ij")
    x, y = mill_from_slope_frame(ss, uu)
    z = mill_ground(x, y)
    verts, faces = _grid_mesh(np.stack([x, y, z], axis=-1))
    # Keep the quads over the terrain rectangle (grown by a cell): the rotated grid is larger.
    c = verts[faces].mean(axis=1)
    pad = 2 * cell_m
    keep = (c[:, 0] >= x0 - pad) & (c[:, 0] <= x1 + pad) & (c[:, 1] >= y0 - pad) & (c[:, 1] <= y1 + pad)
    faces = faces[keep]
    normals = _normals(verts, faces)
    cls = np.where(np.abs(normals[:, 2]) < 0.5, CLASS_WALL, CLASS_GROUND).astype(np.int8)
    return verts, faces, cls


def _feature_meshes(feat: dict[str, Any], max_edge_m: float) -> list[_Part]:
    """Solids of one ``mill_features`` entry, (verts, faces, class) per surface kind; their
    walls reach ``FOOT_M`` below the ground or debris in front of them (``_stand``)."""
    from voar.site.mill import mill_ground

    cx, cy = feat["centre"]
    base = feat["base_m"]
    top = feat["top_m"]
    # Built from a metre below the ground beside it (a terrace wall: below its lower bench),
    # deep enough for every point of its foot, then cut to the foot.
    bottom = base - 1.0
    if feat["kind"] == "terrace-wall":
        bottom = feat["top_m"] - feat["height_m"] - 1.0
    if feat["kind"] == "tank":
        r_out = feat["diameter_m"] / 2.0
        r_in = r_out - feat["thickness_m"]
        debris = base + feat["fill_m"]

        def floor(x: np.ndarray, y: np.ndarray) -> np.ndarray:
            """The ground outside the ring, the debris (or the ground above it) inside."""
            ground = mill_ground(x, y)
            return np.where(np.hypot(x - cx, y - cy) < r_in, np.maximum(ground, debris), ground)

        out = [_stand(part, floor) if part[2] == CLASS_WALL else part for part in _ring(cx, cy, r_in, r_out, bottom, top, max_edge_m)]
        # The floor, as the DSM has it: the debris, or the ground where it stands higher.
        disc_v, disc_f, disc_c = _disc(cx, cy, r_in, debris, max_edge_m)
        disc_v[:, 2] = np.maximum(debris, mill_ground(disc_v[:, 0], disc_v[:, 1]))
        out.append((disc_v, disc_f, disc_c))
        return out
    roof, *walls = _box(cx, cy, feat["angle_deg"], feat["length_m"], feat["thickness_m"], bottom, top, max_edge_m)
    return [roof, *(_stand(wall, mill_ground) for wall in walls)]


def _feature_outline(feat: dict[str, Any]) -> shapely.Polygon:
    """What one ``mill_features`` entry covers seen from above: a box, or a tank's outer ring."""
    cx, cy = feat["centre"]
    if feat["kind"] == "tank":
        return _ring_outline(cx, cy, feat["diameter_m"] / 2.0)
    return _box_outline(cx, cy, feat["angle_deg"], feat["length_m"], feat["thickness_m"])


def _element(feat: dict[str, Any]) -> Element:
    return Element(
        name=feat["name"],
        kind=feat["kind"],
        centre_xy=(float(feat["centre"][0]), float(feat["centre"][1])),
        angle_deg=float(feat["angle_deg"]),
        length_m=float(feat["diameter_m"] if feat["kind"] == "tank" else feat["length_m"]),
        thickness_m=float(feat["thickness_m"]),
        base_m=float(feat["base_m"]),
        top_m=float(feat["top_m"]),
        truth_cm=feat["truth_cm"],
    )


def _box(cx: float, cy: float, angle_deg: float, length: float, thickness: float, z0: float, z1: float, max_edge: float) -> Iterator[_Part]:
    """An upright box: its top (roof) and four sides (walls), outward normals; no bottom."""
    b = math.radians(angle_deg)
    a = np.array([math.sin(b), math.cos(b), 0.0])  # along the long axis
    c = np.array([math.cos(b), -math.sin(b), 0.0])  # across, right of a
    zh = np.array([0.0, 0.0, 1.0])
    centre = np.array([cx, cy, 0.0])
    la, tc, h = length * a, thickness * c, (z1 - z0) * zh
    lo = centre - la / 2 - tc / 2 + z0 * zh
    top = _parallelogram(lo + h, tc, la, max_edge)  # c x a = +z
    sides = [
        _parallelogram(lo + tc, la, h, max_edge),  # a x z = +c
        _parallelogram(lo, h, la, max_edge),  # z x a = -c
        _parallelogram(lo + la, h, tc, max_edge),  # z x c = +a
        _parallelogram(lo, tc, h, max_edge),  # c x z = -a
    ]
    yield (*top, CLASS_ROOF)
    for verts, faces in sides:
        yield verts, faces, CLASS_WALL


def _box_outline(cx: float, cy: float, angle_deg: float, length: float, thickness: float) -> shapely.Polygon:
    """The footprint of ``_box``, corner for corner (the same arithmetic), in (x, y)."""
    b = math.radians(angle_deg)
    a = np.array([math.sin(b), math.cos(b)])
    c = np.array([math.cos(b), -math.sin(b)])
    la, tc = length * a, thickness * c
    lo = np.array([cx, cy]) - la / 2 - tc / 2
    return shapely.Polygon([lo, lo + tc, lo + tc + la, lo + la])


def _ring_outline(cx: float, cy: float, radius: float) -> shapely.Polygon:
    """The polygon of ``RING_SEGMENTS`` sides that a ring or cylinder's outer wall stands on."""
    phi = np.linspace(0.0, 2.0 * math.pi, RING_SEGMENTS + 1)
    return shapely.Polygon(np.column_stack([cx + radius * np.cos(phi), cy + radius * np.sin(phi)]))


def _ring(cx: float, cy: float, r_in: float, r_out: float, z0: float, z1: float, max_edge: float) -> Iterator[_Part]:
    """A tank's ring wall: outer and inner faces (walls) and its top (roof)."""
    phi = np.linspace(0.0, 2.0 * math.pi, RING_SEGMENTS + 1)
    nz = max(1, math.ceil((z1 - z0) / max_edge))
    z = np.linspace(z0, z1, nz + 1)
    cos, sin = np.cos(phi), np.sin(phi)

    def cylinder(r: float) -> npt.NDArray[np.float64]:
        return np.stack(np.broadcast_arrays(cx + r * cos[:, None], cy + r * sin[:, None], z[None, :]), axis=-1)

    # (phi, z) ordering: d/dphi x d/dz points out of the axis; (z, phi) points into it.
    yield (*_grid_mesh(cylinder(r_out)), CLASS_WALL)
    yield (*_grid_mesh(cylinder(r_in).transpose(1, 0, 2)), CLASS_WALL)
    r = np.array([r_in, r_out])
    annulus = np.stack(np.broadcast_arrays(cx + r[:, None] * cos[None, :], cy + r[:, None] * sin[None, :], np.full((2, 1), z1)), axis=-1)
    yield (*_grid_mesh(annulus), CLASS_ROOF)


def _disc(cx: float, cy: float, radius: float, z: float, max_edge: float) -> _Part:
    """The debris (or floor) inside a tank, a flat disc in rings of at most ``max_edge``."""
    phi = np.linspace(0.0, 2.0 * math.pi, RING_SEGMENTS + 1)
    r = np.linspace(0.0, radius, max(1, math.ceil(radius / max_edge)) + 1)
    pts = np.stack(
        np.broadcast_arrays(cx + r[:, None] * np.cos(phi)[None, :], cy + r[:, None] * np.sin(phi)[None, :], np.full((1, 1), z)), axis=-1
    )
    return (*_grid_mesh(pts), CLASS_GROUND)


def _parallelogram(
    origin: npt.NDArray[np.float64], e1: npt.NDArray[np.float64], e2: npt.NDArray[np.float64], max_edge: float
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64]]:
    """origin + a e1 + b e2 for a, b in [0, 1], tessellated; normals along e1 x e2.

    A side a whole number of ``max_edge`` long (up to rounding in a turned vector's length)
    gets exactly that many pieces, so the pieces of faces that meet along it line up.
    """
    n1 = max(1, math.ceil(np.linalg.norm(e1) / max_edge - 1e-9))
    n2 = max(1, math.ceil(np.linalg.norm(e2) / max_edge - 1e-9))
    a = np.linspace(0.0, 1.0, n1 + 1)[:, None, None]
    b = np.linspace(0.0, 1.0, n2 + 1)[None, :, None]
    return _grid_mesh(origin + a * e1 + b * e2)


def _grid_mesh(points: npt.NDArray[np.float64]) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64]]:
    """Triangulate an (n1, n2, 3) grid of points; normals along d/di x d/dj."""
    n1, n2 = points.shape[:2]
    idx = np.arange(n1 * n2).reshape(n1, n2)
    v00 = idx[:-1, :-1].ravel()
    v10 = idx[1:, :-1].ravel()
    v01 = idx[:-1, 1:].ravel()
    v11 = idx[1:, 1:].ravel()
    faces = np.concatenate([np.stack([v00, v10, v11], axis=1), np.stack([v00, v11, v01], axis=1)])
    return points.reshape(-1, 3).astype(np.float64), faces.astype(np.int64)


# --- raster sites ------------------------------------------------------------------------


def raster_scene(site: Site, *, wall_slope_deg: float = 50.0, roof_min_m: float = 2.0, roof_window_m: float = 20.0) -> TrueScene:
    """Mesh of the site's DSM with vertical faces at the steps, following the walls' bearings.

    Every node becomes a tilted pixel (its step-free slope) and neighbouring pixels are joined
    by vertical faces, so a step between two nodes is a wall.  Left there, an oblique wall
    would be a staircase of pixel edges, every face on a grid axis, which no real wall is.
    So the pixel corners are moved as in dual contouring: each corner goes to the point that
    best fits the step crossings around it (``fitted_corners``), kept inside its own cell so
    the mesh stays watertight and unfolded.  Away from steps the corners stay put.  This is
    the site's step surface (``site.surface``, the one its samples and kernels use; built with
    ``wall_slope_deg`` for a site without one), as a mesh.
    """
    t = site.terrain
    z = np.asarray(t.heights_m, dtype=np.float64)
    c = float(t.cell_m)
    ny, nx = z.shape
    if ny < 2 or nx < 2:
        raise SimulateError(f"The site's terrain grid is only {ny} x {nx} nodes: give a DSM that covers the AOI with at least 2 x 2 cells.")
    step = wall_step_m(c, wall_slope_deg)
    surface = getattr(site, "surface", None) or step_surface(z, c, wall_slope_deg, t.max_coarsened)
    dzdx = surface.grad_col / c
    dzdy = -surface.grad_row / c
    xs = t.x0_m + c * np.arange(nx)
    ys = t.y0_m - c * np.arange(ny)
    gx, gy = np.meshgrid(xs, ys)
    # Corner (i, j) of the dual grid is the NW corner of node (i, j); moved to fit the walls.
    dual_x = t.x0_m + c * surface.corner_col
    dual_y = t.y0_m - c * surface.corner_row
    node = np.arange(ny * nx).reshape(ny, nx)
    ii, jj = np.meshgrid(np.arange(ny), np.arange(nx), indexing="ij")
    # Vertices per node: its pixel's corners NW, NE, SE, SW, then its centre.
    corner_ij = ((ii, jj), (ii, jj + 1), (ii + 1, jj + 1), (ii + 1, jj))
    cx = np.stack([dual_x[i, j] for i, j in corner_ij] + [gx], axis=-1)
    cy = np.stack([dual_y[i, j] for i, j in corner_ij] + [gy], axis=-1)
    cz = z[..., None] + dzdx[..., None] * (cx - gx[..., None]) + dzdy[..., None] * (cy - gy[..., None])
    verts = np.stack([cx, cy, cz], axis=-1).reshape(-1, 3)
    v = lambda n, k: 5 * n + k  # noqa: E731 - a vertex of a node's pixel
    nw, ne, se, sw, centre = 0, 1, 2, 3, 4
    flat = node.ravel()
    # A fan from the node: its corners lie one per quadrant around it, so no triangle folds.
    tops = np.concatenate([np.stack([v(flat, centre), v(flat, k2), v(flat, k1)], 1) for k1, k2 in ((nw, ne), (ne, se), (se, sw), (sw, nw))])
    window = max(int(round(roof_window_m / c)), 1)
    raised = z - ndimage.grey_opening(z, size=(window, window), mode="nearest")
    node_class = np.where(raised > roof_min_m, CLASS_ROOF, CLASS_GROUND).astype(np.int8).ravel()
    top_class = np.tile(node_class, 4)
    # East faces: pixel A's NE-SE edge against its eastern neighbour B's NW-SW edge.
    a, b = node[:, :-1].ravel(), node[:, 1:].ravel()
    east = _skirts(verts, (v(a, ne), v(a, se)), (v(b, nw), v(b, sw)), z.ravel()[a] - z.ravel()[b], np.array([1.0, 0.0]))
    # South faces: A's SW-SE edge against its southern neighbour B's NW-NE edge.
    a, b = node[:-1, :].ravel(), node[1:, :].ravel()
    south = _skirts(verts, (v(a, sw), v(a, se)), (v(b, nw), v(b, ne)), z.ravel()[a] - z.ravel()[b], np.array([0.0, -1.0]))
    face_parts = [tops]
    classes = [top_class]
    for skirt_faces, drop in (east, south):
        face_parts.append(skirt_faces)
        lower = np.concatenate([drop, drop])
        classes.append(np.where(np.abs(lower) > step, CLASS_WALL, CLASS_GROUND).astype(np.int8))
    faces = np.concatenate(face_parts)
    face_class = np.concatenate(classes)
    return _assemble(
        [(verts, faces, face_class)], site.aoi_local, [], f"DSM mesh ({c:g} m pixels, vertical faces at steps along the walls)"
    )


def _skirts(
    verts: npt.NDArray[np.float64],
    edge_a: tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]],
    edge_b: tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]],
    drop: npt.NDArray[np.float64],
    direction: npt.NDArray[np.float64],
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.float64]]:
    """Vertical quads joining pixel edge (a1, a2) of node A to the same edge (b1, b2) of B.

    ``drop`` is A's height minus B's; the face's normal points from the higher node to the
    lower one, out of the solid under the surface.
    """
    a1, a2 = edge_a
    b1, b2 = edge_b
    t1 = np.stack([a1, a2, b2], axis=1)
    t2 = np.stack([a1, b2, b1], axis=1)
    faces = np.concatenate([t1, t2])
    n = _normals(verts, faces)
    want = np.concatenate([np.sign(drop), np.sign(drop)])
    flip = (n[:, 0] * direction[0] + n[:, 1] * direction[1]) * want < 0
    faces[flip] = faces[flip][:, [0, 2, 1]]
    return faces, drop


# --- assembly ----------------------------------------------------------------------------


#: A solid's wall reaches ``FOOT_M`` below its floor; the floor is looked up ``_PROBE_M`` in
#: front of the face and in from its ends, so a face standing on a step takes its own side.
_PROBE_M = 0.01


def _stand(part: _Part, floor: Callable[[np.ndarray, np.ndarray], np.ndarray]) -> _Part:
    """A solid's wall ``part`` cut to reach ``FOOT_M`` below the floor it stands on, no deeper.

    Each vertex rises to at least ``floor(x, y) - FOOT_M``, the floor taken ``_PROBE_M`` in
    front of the face (along the vertex's mean normal) and ``_PROBE_M`` along the face towards
    the part's middle: so a retaining wall's face on a riser stands on the lower bench in
    front of it and the wall's ends on the upper bench beside them, and a tank's inner face
    on its debris.  Vertical faces keep their plane; the rows below the foot collapse to
    nothing and are dropped on assembly (``_assemble``), as in ``inspection_meshes``.
    """
    verts, faces, cls = part
    normals = _normals(verts, faces)
    out = np.zeros((verts.shape[0], 2))
    np.add.at(out, faces.ravel(), np.repeat(normals[:, :2], 3, axis=0))
    out /= np.maximum(np.linalg.norm(out, axis=1), 1e-12)[:, None]
    to_middle = 0.5 * (verts[:, :2].min(axis=0) + verts[:, :2].max(axis=0)) - verts[:, :2]
    along = to_middle - np.einsum("ij,ij->i", to_middle, out)[:, None] * out
    length = np.linalg.norm(along, axis=1)
    # A flat face's middle lies along it; a ring's lies behind its faces, on the axis, and
    # its vertices (as the middle column of a flat face) take the floor straight in front.
    inward = (length > 0.5 * np.linalg.norm(to_middle, axis=1)) & (length > 1e-6)
    along = np.where(inward[:, None], along / np.maximum(length, 1e-12)[:, None], 0.0)
    probe = verts[:, :2] + _PROBE_M * (out + along)
    # One foot a column: the vertices above one another, whose mean normals differ a little
    # at the rows that end the face, must not fold a sliver of it over where they collapse.
    _, column = np.unique(verts[:, :2], axis=0, return_inverse=True)
    foot = np.full(column.max(initial=-1) + 1, -np.inf)
    np.maximum.at(foot, column, floor(probe[:, 0], probe[:, 1]) - FOOT_M)
    stood = verts.copy()
    stood[:, 2] = np.maximum(verts[:, 2], foot[column])
    return stood, faces, cls


#: A ground face with less than this share of its area under a top is kept whole, and one
#: with less than this share outside it dropped whole: outlines on the grid's own lines.
_CUT_SHARE = 1e-6


def _cut_out(part: _Part, outlines: Sequence[shapely.Geometry]) -> _Part:
    """The ground ``part`` less what lies under the structures' solid tops (``outlines``, x-y).

    A face inside an outline is dropped and one an outline crosses is cut along it, its rest
    triangulated again in the face's own plane, so the ground stops at the foot of every
    wall and none is left under a top, under thin walls included (which no 0.5 m cell fits
    inside).  A steep face (a riser of the mill's benches, two micrometres across) is
    dropped whole where its centroid lies within a millimetre of an outline: a retaining
    wall stands on it, and the wall's own face is the surface there.
    """
    verts, faces, part_cls = part
    cls = np.broadcast_to(np.asarray(part_cls, np.int8), (faces.shape[0],))
    if not outlines:
        return part
    # Shapely in offsets from the middle: at UTM coordinates a 0.1 m^2 face's area loses digits.
    origin = verts[:, :2].mean(axis=0)
    solid = shapely.union_all([shapely.transform(o, lambda xy: xy - origin) for o in outlines])
    xy = verts[:, :2] - origin
    tri = xy[faces]
    reach = float(np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=2).max())
    near = shapely.contains_xy(shapely.buffer(solid, reach + 1e-6), xy[:, 0], xy[:, 1])
    cand = np.flatnonzero(near[faces].any(axis=1))
    steep = np.abs(_normals(verts, faces[cand])[:, 2]) < 0.5
    centroid = tri[cand].mean(axis=1)
    drop = steep & shapely.contains_xy(shapely.buffer(solid, 1e-3), centroid[:, 0], centroid[:, 1])
    flat = cand[~steep]
    # Each face against the disjoint pieces of the union it meets, one small overlay a pair.
    tops = shapely.get_parts(solid)
    shapely.prepare(tops)
    polys = shapely.polygons(tri[flat])
    area = shapely.area(polys)
    pf, pt = shapely.STRtree(tops).query(polys, predicate="intersects")
    inside = shapely.contains(tops[pt], polys[pf])
    shared = np.where(inside, area[pf], 0.0)
    shared[~inside] = shapely.area(shapely.intersection(polys[pf[~inside]], tops[pt[~inside]]))
    under = np.bincount(pf, weights=shared, minlength=flat.size)
    crossed = (under > _CUT_SHARE * area) & (area - under > _CUT_SHARE * area)
    gone = np.zeros(faces.shape[0], bool)
    gone[cand[drop]] = True
    gone[flat[under >= (1.0 - _CUT_SHARE) * area]] = True
    gone[flat[crossed]] = True
    # The rest of each crossed face, less every piece it meets in turn, in triangles.
    rest = polys.copy()
    for f, t in _in_turn(pf[crossed[pf]], pt[crossed[pf]]):
        rest[f] = shapely.difference(rest[f], tops[t])
    pieces, which = shapely.get_parts(shapely.constrained_delaunay_triangles(rest[crossed]), return_index=True)
    src = faces[flat[crossed][which]]
    new_cls = cls[flat[crossed][which]]
    p2 = shapely.get_coordinates(pieces).reshape(-1, 4, 2)[:, :3]
    # Lifted onto the face's own plane: barycentric coordinates in its x-y triangle.
    a = xy[src[:, 0]]
    m = np.stack([xy[src[:, 1]] - a, xy[src[:, 2]] - a], axis=2)  # (k, xy, edge)
    bary = np.linalg.solve(m, np.swapaxes(p2 - a[:, None, :], 1, 2))  # (k, edge, point)
    z = verts[src[:, 0], 2][:, None] + np.einsum("kep,ke->kp", bary, verts[src[:, 1:], 2] - verts[src[:, :1], 2])
    new = np.concatenate([p2 + origin, z[..., None]], axis=2)
    e1, e2 = new[:, 1, :2] - new[:, 0, :2], new[:, 2, :2] - new[:, 0, :2]
    turned = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0] < 0  # the ground faces up: counter-clockwise from above
    new[turned] = new[turned][:, [0, 2, 1]]
    return (
        np.concatenate([verts, new.reshape(-1, 3)]),
        np.concatenate([faces[~gone], verts.shape[0] + np.arange(3 * new.shape[0]).reshape(-1, 3)]),
        np.concatenate([cls[~gone], new_cls]).astype(np.int8),
    )


def _in_turn(first: npt.NDArray[np.intp], second: npt.NDArray[np.intp]) -> Iterator[tuple[npt.NDArray[np.intp], npt.NDArray[np.intp]]]:
    """Pairs (first, second) in rounds, each ``first`` at most once a round, in order."""
    order = np.argsort(first, kind="stable")
    first, second = first[order], second[order]
    start = np.searchsorted(first, first, side="left")
    rank = np.arange(first.size) - start
    for r in range(int(rank.max(initial=-1)) + 1):
        yield first[rank == r], second[rank == r]


def _normals(verts: npt.NDArray[np.float64], faces: npt.NDArray[np.int64]) -> npt.NDArray[np.float64]:
    n = np.cross(verts[faces[:, 1]] - verts[faces[:, 0]], verts[faces[:, 2]] - verts[faces[:, 0]])
    length = np.linalg.norm(n, axis=1)
    return n / np.where(length > 0, length, 1.0)[:, None]


def _assemble(parts: Iterable[_Part], aoi_local: shapely.Geometry, elements: Sequence[Element], source: str) -> TrueScene:
    """Concatenate (verts, faces, class) parts, drop degenerate faces, flag faces in the AOI."""
    verts, faces, classes = [], [], []
    offset = 0
    for pv, pf, pc in parts:
        verts.append(pv)
        faces.append(pf + offset)
        classes.append(np.broadcast_to(np.asarray(pc, np.int8), (pf.shape[0],)))
        offset += pv.shape[0]
    v = np.ascontiguousarray(np.concatenate(verts), dtype=np.float64)
    f = np.concatenate(faces)
    cls = np.concatenate(classes).astype(np.int8)
    area2 = np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)
    keep = area2 > 1e-10
    f, cls = f[keep], cls[keep]
    centroid = v[f].mean(axis=1)
    in_aoi = shapely.contains_xy(aoi_local, centroid[:, 0], centroid[:, 1])
    return TrueScene(
        vertices=v,
        faces=np.ascontiguousarray(f, dtype=np.int32),
        face_class=cls,
        in_aoi=np.asarray(in_aoi, bool),
        elements=tuple(elements),
        source=source,
    )
