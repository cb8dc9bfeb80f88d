"""A synthetic inspection site: tall structures, a courtyard and trees in the way.

120 m x 100 m of gentle swells (1.2 m and 0.8 m) north-west of Hanover (EPSG:32632), with

- a four-storey block, 30 x 24 m and 13.5 m high with a flat roof, turned 15 degrees, built
  round a 12 x 10 m courtyard open to the sky (the courtyard's walls are the hard part to see);
- a water tower: a closed tank 7 m across and 4.5 m high whose bottom stands 11 m above the
  ground on four 0.4 m square legs, open space below it;
- six trees (a square trunk under a spheroid crown 5-8 m across, 8-12 m tall), three a metre
  or two from the block's walls and two beside the tower, so that some wall views are blocked.

The DSM is the surface seen from above, rasterised from these closed forms at cell centres
(``inspection_dsm``): the tank's top over its footprint (the legs stand under it) and each
crown's upper half.  ``voar simulate`` meshes the same closed forms as its truth
(``voar.simulate.truth.inspection_scene``), legs, underside and trunks included; the trees
there are occluders, rendered and in the way of rays but not surfaces a survey is judged on.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
import shapely
from affine import Affine

INSPECTION_CRS = "EPSG:32632"
#: South-west corner of the AOI (UTM 32N, fields north-west of Hanover).
ORIGIN = (545_000.0, 5_815_000.0)
SIZE = (120.0, 100.0)
#: (centre east, centre north) from ORIGIN, (length along the bearing, width across) m,
#: courtyard (length, width) m, height m, bearing deg.
BUILDING = ((40.0, 55.0), (30.0, 24.0), (12.0, 10.0), 13.5, 15.0)
#: Centre, tank diameter m, tank height m, clear height under the tank m, leg side m, legs'
#: offset from the axis along x and y m (a leg's outer corner stays 0.1 m inside the tank).
TOWER = ((92.0, 32.0), 7.0, 4.5, 11.0, 0.4, 2.2)
TREES = (
    # (centre east, centre north) from ORIGIN, crown diameter m, height m
    ((56.5, 50.5), 7.0, 11.0),  # east of the block, 1.6 m from its wall
    ((31.0, 37.5), 6.0, 9.0),  # south of the block
    ((25.5, 67.0), 6.5, 10.0),  # west of the block
    ((83.0, 38.5), 6.0, 9.0),  # north-west of the tower
    ((100.0, 24.0), 8.0, 12.0),  # south-east of the tower
    ((102.0, 82.0), 5.0, 8.0),  # alone in the north-east
)
#: A crown's depth (top to bottom of the spheroid) as a share of the tree's height.
CROWN_DEPTH_SHARE = 0.6
TRUNK_SIDE_M = 0.4


def inspection_aoi_utm() -> shapely.Polygon:
    x0, y0 = ORIGIN
    return shapely.box(x0, y0, x0 + SIZE[0], y0 + SIZE[1])


def inspection_ground(x: npt.ArrayLike, y: npt.ArrayLike) -> np.ndarray:
    """Height of the bare ground at UTM points."""
    u = (np.asarray(x, np.float64) - ORIGIN[0]) / SIZE[0]
    v = (np.asarray(y, np.float64) - ORIGIN[1]) / SIZE[1]
    return (
        20.0 + 1.2 * np.sin(2 * math.pi * (0.7 * u + 0.15)) * np.cos(0.9 * math.pi * v) + 0.8 * np.sin(2 * math.pi * (0.45 * v - 0.35 * u))
    )


def inspection_features() -> list[dict]:
    """Each structure and tree in UTM: kind, centre, sizes, base (ground at its centre) and top."""
    out = []
    (e, n), (length, width), (court_length, court_width), height, bearing = BUILDING
    cx, cy = ORIGIN[0] + e, ORIGIN[1] + n
    base = float(inspection_ground(cx, cy))
    out.append(
        {
            "kind": "building",
            "centre": (cx, cy),
            "length_m": length,
            "width_m": width,
            "court_length_m": court_length,
            "court_width_m": court_width,
            "bearing_deg": bearing,
            "base_m": base,
            "top_m": base + height,
        }
    )
    (e, n), diameter, tank_h, clear_h, leg_side, leg_offset = TOWER
    cx, cy = ORIGIN[0] + e, ORIGIN[1] + n
    base = float(inspection_ground(cx, cy))
    legs = tuple((cx + sx * leg_offset, cy + sy * leg_offset) for sx, sy in ((1, 1), (-1, 1), (-1, -1), (1, -1)))
    out.append(
        {
            "kind": "water-tower",
            "centre": (cx, cy),
            "diameter_m": diameter,
            "base_m": base,
            "tank_bottom_m": base + clear_h,
            "top_m": base + clear_h + tank_h,
            "leg_side_m": leg_side,
            "legs": legs,
        }
    )
    for (e, n), crown, height in TREES:
        cx, cy = ORIGIN[0] + e, ORIGIN[1] + n
        base = float(inspection_ground(cx, cy))
        half_depth = CROWN_DEPTH_SHARE * height / 2.0
        out.append(
            {
                "kind": "tree",
                "centre": (cx, cy),
                "crown_diameter_m": crown,
                "crown_half_depth_m": half_depth,
                "crown_centre_m": base + height - half_depth,
                "trunk_side_m": TRUNK_SIDE_M,
                "base_m": base,
                "top_m": base + height,
            }
        )
    return out


def building_frame(feat: dict, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(along, across) offsets of points from the building's centre in its own axes, m."""
    cx, cy = feat["centre"]
    b = math.radians(feat["bearing_deg"])
    along = (x - cx) * math.sin(b) + (y - cy) * math.cos(b)
    across = (x - cx) * math.cos(b) - (y - cy) * math.sin(b)
    return along, across


def feature_top(feat: dict, x: npt.ArrayLike, y: npt.ArrayLike) -> np.ndarray:
    """Height of a feature's surface seen from above at UTM points (-inf off its footprint)."""
    x = np.asarray(x, np.float64)
    y = np.asarray(y, np.float64)
    cx, cy = feat["centre"]
    if feat["kind"] == "building":
        along, across = building_frame(feat, x, y)
        outer = (np.abs(along) <= feat["length_m"] / 2) & (np.abs(across) <= feat["width_m"] / 2)
        court = (np.abs(along) < feat["court_length_m"] / 2) & (np.abs(across) < feat["court_width_m"] / 2)
        return np.where(outer & ~court, feat["top_m"], -np.inf)
    r = np.hypot(x - cx, y - cy)
    if feat["kind"] == "water-tower":
        return np.where(r <= feat["diameter_m"] / 2, feat["top_m"], -np.inf)
    a = feat["crown_diameter_m"] / 2
    dome = feat["crown_centre_m"] + feat["crown_half_depth_m"] * np.sqrt(np.clip(1.0 - (r / a) ** 2, 0.0, None))
    return np.where(r <= a, dome, -np.inf)


def inspection_heights(x: npt.ArrayLike, y: npt.ArrayLike) -> np.ndarray:
    """The DSM surface: the ground, or the top of what stands there (a roof, the tank, a crown)."""
    x = np.asarray(x, np.float64)
    y = np.asarray(y, np.float64)
    z = inspection_ground(x, y)
    for feat in inspection_features():
        z = np.maximum(z, feature_top(feat, x, y))
    return z


def inspection_dsm(cell_m: float = 0.25, margin_m: float = 50.0) -> tuple[np.ndarray, Affine, str]:
    """(heights (ny, nx) float32 north-up, transform, CRS) of the site at cell centres."""
    from voar.site.blocks import rasterised

    dsm, transform = rasterised(inspection_heights, inspection_aoi_utm().bounds, cell_m, margin_m)
    return dsm, transform, INSPECTION_CRS
