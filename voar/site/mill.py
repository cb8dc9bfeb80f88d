"""Synthetic DSM of the thesis field site: the Tintic Standard Reduction Mill ruins.

The thesis flew its field trial over the ruins of the Tintic Standard Reduction Mill near
Goshen, Utah (built 1920; Rojas 2014, ch. 5).  No elevation data of the site can be
downloaded here, so this module builds a stand-in surface in code, at the real place (UTM 12N,
EPSG:32612, around E 426,880-427,060 m, N 4,423,300-4,423,500 m, figs. 3.9 and 5.2) and with
the measured elements of table 5.1.  Everything is a closed-form function of the coordinates:
no files are read and no random numbers are drawn, so every call gives the same bits.

The surface is built in three layers:

1. **Natural hillside.**  A concave slope that rises towards the east-north-east (azimuth
   70 degrees) and descends towards the west-south-west (azimuth 250 degrees), into the Goshen
   valley, with a gentle cross fall towards the south, a shallow gully north of the mill and
   five fixed sinusoids (wavelengths 33-210 m, amplitudes 0.25-1.6 m) for natural undulation.
   Over the default raster it spans about 1,386-1,465 m (1,394-1,435 m inside the AOI).
2. **Terraces.**  Inside the mill footprint (120 m down the slope by 96 m across it) the hill
   is cut into six level benches whose heights follow the mean hillside (cut and fill
   balanced), with a 0.5 % grade and a few centimetres of texture.  Steps are 2.9-4.2 m.  The
   footprint's edges blend into the hillside over 10 m with a smoothstep, so nothing spikes.
3. **Concrete.**  Features are sharp steps drawn on top of the ground with ``max``:

   - five *terrace walls*: retaining walls 0.5 m thick along every step, 0.6 m proud of
     the upper bench, so the exposed face is the step plus 0.6 m (3.4-4.7 m);
   - five *tanks*: ring walls of outer diameter 8.8849 m ("vessels", table 5.1), 0.35 m thick,
     2.4-3.4 m high; two are empty, three partly filled with debris;
   - three free-standing *walls* of table 5.1 (5.7454, 5.2151, 2.1625 m), 0.45 m thick,
     1.8-3.2 m high, and the four 2 m walls of an unmeasured building foundation
     (14.85 m x 9.45 m) on the bottom bench;
   - three *stem walls* of table 5.1 (9.5326, 9.9273, 2.0695 m), 0.30 m thick and 1.5 m high:
     the two long ones run down the top bench 2.3695 m apart (centre to centre) and the short
     one closes their upper end, the foundation of a chute.

A 10 m strip along the fall line through the mill's centre (an old incline) is kept free of
tanks and walls, so a transect down it meets only the terrace steps.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import numpy.typing as npt
import shapely
from affine import Affine

from voar.errors import SiteError

__all__ = [
    "MILL_CRS",
    "MILL_DOWNHILL_AZIMUTH_DEG",
    "MILL_ORIGIN_UTM",
    "MILL_STEP_LINES_S",
    "mill_aoi_utm",
    "mill_from_slope_frame",
    "mill_ground",
    "mill_to_slope_frame",
    "mill_dsm",
    "mill_features",
    "mill_heights",
]

MILL_CRS = "EPSG:32612"
"""WGS 84 / UTM zone 12N, the projected CRS of every coordinate in this module."""

MILL_ORIGIN_UTM = (426_970.0, 4_423_400.0)
"""Centre of the mill's terraced footprint, (easting, northing) in metres."""

MILL_DOWNHILL_AZIMUTH_DEG = 250.0
"""Direction the hillside falls, degrees clockwise from grid north (towards the valley)."""

# Survey boundary, a pentagon drawn around the ruins the way one would in a KML editor:
# about 196 m east-west by 210 m north-south, 34,156 m^2.
_AOI_VERTICES_UTM = (
    (426_874.0, 4_423_318.0),
    (427_040.0, 4_423_296.0),
    (427_070.0, 4_423_436.0),
    (427_028.0, 4_423_506.0),
    (426_878.0, 4_423_490.0),
)

# Local frame: s runs uphill (azimuth 70 deg), u across the slope (azimuth 340 deg), both in
# metres from MILL_ORIGIN_UTM.
_UPHILL_AZ = math.radians(MILL_DOWNHILL_AZIMUTH_DEG - 180.0)
_ACROSS_AZ = _UPHILL_AZ - math.pi / 2.0
_S_E, _S_N = math.sin(_UPHILL_AZ), math.cos(_UPHILL_AZ)
_U_E, _U_N = math.sin(_ACROSS_AZ), math.cos(_ACROSS_AZ)

# Hillside trend z = z0 + g s + c s^2 + a u: steeper above the mill, flatter towards the valley.
_Z0_M = 1_412.0
_GRADE_S = 0.18
_CURVE_S = 0.0003
_CROSS_FALL = 0.02

# Natural undulation: (amplitude m, wavelength m, azimuth deg, phase rad), fixed by hand.
_UNDULATION = (
    (1.60, 210.0, 35.0, 0.7),
    (1.10, 140.0, 115.0, 2.1),
    (0.70, 90.0, 200.0, 4.0),
    (0.45, 55.0, 300.0, 1.3),
    (0.25, 33.0, 20.0, 5.2),
)
# Bench texture (rubble, settlement): a few centimetres, so levels stay level.
_TEXTURE = (
    (0.025, 13.0, 15.0, 0.3),
    (0.020, 8.5, 110.0, 2.6),
)
# A shallow gully running down the hill north of the mill: depth m, u of its axis, 1-sigma m.
_GULLY = (3.5, 82.0, 9.0)

# Terraces: bench edges along s (bottom to top) and the footprint across the slope.
_BENCH_EDGES_S = (-62.0, -42.0, -24.0, -4.0, 16.0, 34.0, 58.0)
_FOOT_U = (-48.0, 48.0)
_BLEND_M = 10.0
_BENCH_GRADE = 0.005
_RETAINING_THICK_M = 0.5
_RETAINING_PARAPET_M = 0.6

_TANK_DIAMETER_M = 8.8849  # table 5.1, "vessels" 888.49 cm
_TANK_RING_M = 0.35
_WALL_THICK_M = 0.45
_STEM_THICK_M = 0.30
_STEM_HEIGHT_M = 1.5
_STEM_GAP_M = 2.0695  # stem wall 3 spans the gap between stem walls 1 and 2

# Placed structures in the local frame: (kind, name, s, u, size m, height m, bearing, fill m,
# table 5.1 cm).  Size is the length of walls or the outer diameter of tanks; bearing is the
# wall's long axis, "s" (down the slope) or "u" (across it) or an absolute bearing in degrees.
_PLACED = (
    ("tank", "tank 1", -14.0, -34.0, _TANK_DIAMETER_M, 3.2, None, 0.0, 888.49),
    ("tank", "tank 2", -14.0, -22.0, _TANK_DIAMETER_M, 3.2, None, 1.6, 888.49),
    ("tank", "tank 3", -14.0, -10.0, _TANK_DIAMETER_M, 3.4, None, 2.7, 888.49),
    ("tank", "tank 4", 6.0, 14.0, _TANK_DIAMETER_M, 2.4, None, 0.0, 888.49),
    ("tank", "tank 5", 6.0, 26.0, _TANK_DIAMETER_M, 2.4, None, 0.8, 888.49),
    ("wall", "wall 1", 25.0, -24.0, 5.7454, 3.2, "s", 0.0, 574.54),
    ("wall", "wall 2", 25.0, -14.0, 5.2151, 2.6, "s", 0.0, 521.51),
    ("wall", "wall 3", -33.0, 22.0, 2.1625, 1.8, 115.0, 0.0, 216.25),
    # An unmeasured building foundation on the bottom bench, 14.85 m x 9.45 m outside.
    ("wall", "foundation north", -52.0, -14.8, 9.45, 2.0, "s", 0.0, None),
    ("wall", "foundation south", -52.0, -29.2, 9.45, 2.0, "s", 0.0, None),
    ("wall", "foundation uphill", -47.5, -22.0, 14.85, 2.0, "u", 0.0, None),
    ("wall", "foundation downhill", -56.5, -22.0, 14.85, 2.0, "u", 0.0, None),
    ("stem-wall", "stem wall 1", 46.0, 18.0, 9.5326, _STEM_HEIGHT_M, "s", 0.0, 953.26),
    (
        "stem-wall",
        "stem wall 2",
        46.0,
        18.0 + _STEM_GAP_M + _STEM_THICK_M,
        9.9273,
        _STEM_HEIGHT_M,
        "s",
        0.0,
        992.73,
    ),
    (
        "stem-wall",
        "stem wall 3",
        46.0 + 9.5326 / 2.0 - _STEM_THICK_M / 2.0,
        18.0 + (_STEM_GAP_M + _STEM_THICK_M) / 2.0,
        _STEM_GAP_M,
        _STEM_HEIGHT_M,
        "u",
        0.0,
        206.95,
    ),
)

_MAX_CELLS = 40_000_000

MILL_STEP_LINES_S = _BENCH_EDGES_S[1:-1]
"""Where the bare ground steps between benches: s (metres uphill of the origin) of each riser.

The ground is continuous everywhere else; each riser's retaining wall stands on the line,
from s to s + 0.5 m.  Outside the terraced footprint the step fades out over the blend zone.
"""


def mill_aoi_utm() -> shapely.Polygon:
    """Return the survey boundary around the ruins.

    Returns
    -------
    shapely.Polygon
        A pentagon in EPSG:32612 metres, about 196 m x 210 m and 34,156 m^2, that holds the
        whole terraced footprint with its blend zone.
    """
    return shapely.Polygon(_AOI_VERTICES_UTM)


def mill_heights(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Surface height of the synthetic mill at UTM points.

    Parameters
    ----------
    x, y : array_like, broadcastable, float
        Easting and northing in EPSG:32612 metres.

    Returns
    -------
    numpy.ndarray, float64, the broadcast shape of ``x`` and ``y``
        Height in metres above the vertical datum (NAVD88-like), structures included.  Walls
        and tanks are sharp steps: a point is either on the concrete or on the ground.

    Raises
    ------
    SiteError
        If ``x`` and ``y`` do not broadcast together.
    """
    try:
        xb, yb = np.broadcast_arrays(np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64))
    except ValueError as exc:
        raise SiteError(
            f"mill_heights needs x and y of broadcastable shapes, got {np.shape(x)} and {np.shape(y)}; pass arrays of one shape."
        ) from exc
    shape = xb.shape
    xf = xb.ravel()
    yf = yb.ravel()
    z = _ground(xf, yf)
    for feat in _features():
        _draw_feature(feat, xf, yf, z)
    return z.reshape(shape)


def mill_dsm(cell_m: float = 0.25, margin_m: float = 60.0) -> tuple[np.ndarray, Affine, str]:
    """Rasterise the synthetic mill as a north-up DSM.

    The grid covers the AOI's bounding box grown by ``margin_m`` and snapped outward to whole
    multiples of ``cell_m``, so rasters of different cell sizes share their edges.  Each cell
    holds the height at its centre (no averaging, so walls stay sharp).

    Parameters
    ----------
    cell_m : float
        Cell size in metres (> 0).
    margin_m : float
        Extra ground around the AOI's bounding box, metres (>= 0).

    Returns
    -------
    dsm : (ny, nx) float32
        Heights in metres, row 0 to the north.
    transform : affine.Affine
        Maps (col, row) of cell corners to EPSG:32612 (x, y), as rasterio expects.
    crs : str
        ``MILL_CRS``.

    Raises
    ------
    SiteError
        If ``cell_m`` or ``margin_m`` is not a usable number or the grid would be too large.
    """
    if not (_is_real(cell_m) and math.isfinite(cell_m) and cell_m > 0.0):
        raise SiteError(f"mill_dsm needs a positive cell size, got cell_m={cell_m!r}; use e.g. 0.25.")
    if not (_is_real(margin_m) and math.isfinite(margin_m) and margin_m >= 0.0):
        raise SiteError(f"mill_dsm needs a margin of zero or more metres, got margin_m={margin_m!r}.")
    cell_m = float(cell_m)
    margin_m = float(margin_m)
    minx, miny, maxx, maxy = mill_aoi_utm().bounds
    west = math.floor((minx - margin_m) / cell_m) * cell_m
    south = math.floor((miny - margin_m) / cell_m) * cell_m
    east = math.ceil((maxx + margin_m) / cell_m) * cell_m
    north = math.ceil((maxy + margin_m) / cell_m) * cell_m
    nx = int(round((east - west) / cell_m))
    ny = int(round((north - south) / cell_m))
    if nx * ny > _MAX_CELLS:
        raise SiteError(
            f"mill_dsm at cell_m={cell_m} would need {nx * ny:,} cells (limit {_MAX_CELLS:,}); use a larger cell size or a smaller margin."
        )
    xc = west + (np.arange(nx, dtype=np.float64) + 0.5) * cell_m
    yc = north - (np.arange(ny, dtype=np.float64) + 0.5) * cell_m
    dsm = mill_heights(xc[np.newaxis, :], yc[:, np.newaxis]).astype(np.float32)
    transform = Affine(cell_m, 0.0, west, 0.0, -cell_m, north)
    return dsm, transform, MILL_CRS


def mill_features() -> list[dict]:
    """The structures drawn into the DSM.

    Returns
    -------
    list of dict
        One dict per structure, a fresh copy on every call, with keys

        - ``kind``: ``"terrace-wall"``, ``"tank"``, ``"wall"`` or ``"stem-wall"``;
        - ``name``: e.g. ``"wall 1"`` (table 5.1 names where the thesis measured it);
        - ``centre``: (x, y) in EPSG:32612 metres;
        - ``length_m`` (walls) or ``diameter_m`` (tanks, outer diameter), the other ``None``;
        - ``height_m``: top above the ground beside it (terrace walls: above the lower bench);
        - ``thickness_m``: wall or ring thickness;
        - ``angle_deg``: bearing of a wall's long axis, degrees clockwise from grid north in
          [0, 180) (0 for tanks);
        - ``base_m``, ``top_m``: ground level beside it and the flat top, metres;
        - ``fill_m``: debris inside a tank, metres above its floor (0 for walls);
        - ``truth_cm``: the table 5.1 ground truth it reproduces, or ``None``.
    """
    return [dict(f) for f in _features()]


def mill_ground(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Height of the bare ground (hillside and terraces) at UTM points, without concrete.

    The true surface is ``max(mill_ground, concrete)``: ``mill_heights`` rasterises exactly
    that, and ``voar.simulate`` builds its meshes from this and ``mill_features``.
    """
    x, y = np.broadcast_arrays(np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64))
    return _ground(x.ravel(), y.ravel()).reshape(x.shape)


def mill_to_slope_frame(x: npt.ArrayLike, y: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """UTM (x, y) to the slope frame (s uphill at azimuth 70 degrees, u across), metres."""
    return _to_local(np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64))


def mill_from_slope_frame(s: npt.ArrayLike, u: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Slope-frame (s, u) back to UTM (x, y), metres."""
    s = np.asarray(s, dtype=np.float64)
    u = np.asarray(u, dtype=np.float64)
    return MILL_ORIGIN_UTM[0] + s * _S_E + u * _U_E, MILL_ORIGIN_UTM[1] + s * _S_N + u * _U_N


# --- internals -------------------------------------------------------------------------


def _is_real(value: object) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)


def _to_local(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    dx = x - MILL_ORIGIN_UTM[0]
    dy = y - MILL_ORIGIN_UTM[1]
    return dx * _S_E + dy * _S_N, dx * _U_E + dy * _U_N


def _to_utm(s: float, u: float) -> tuple[float, float]:
    return (
        MILL_ORIGIN_UTM[0] + s * _S_E + u * _U_E,
        MILL_ORIGIN_UTM[1] + s * _S_N + u * _U_N,
    )


def _trend(s: np.ndarray, u: np.ndarray) -> np.ndarray:
    return _Z0_M + _GRADE_S * s + _CURVE_S * s * s + _CROSS_FALL * u


def _waves(x: np.ndarray, y: np.ndarray, table: tuple) -> np.ndarray:
    # Phases use offsets from the origin, not raw UTM, to keep the arguments small.
    dx = x - MILL_ORIGIN_UTM[0]
    dy = y - MILL_ORIGIN_UTM[1]
    out = np.zeros_like(dx)
    for amp, wavelength, az_deg, phase in table:
        az = math.radians(az_deg)
        k = 2.0 * math.pi / wavelength
        out += amp * np.cos((k * math.sin(az)) * dx + (k * math.cos(az)) * dy + phase)
    return out


def _smoothstep(t: np.ndarray) -> np.ndarray:
    t = np.clip(t, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


@functools.cache
def _bench_levels() -> tuple[float, ...]:
    """Bench levels at their mid-lines, cut and fill balanced on the footprint's axis."""
    edges = np.asarray(_BENCH_EDGES_S)
    mids = 0.5 * (edges[:-1] + edges[1:])
    u_mid = 0.5 * (_FOOT_U[0] + _FOOT_U[1])
    return tuple(float(v) for v in np.round(_trend(mids, np.full_like(mids, u_mid)), 1))


def _bench_surface(s: np.ndarray) -> np.ndarray:
    """Designed bench height along s: level benches with a slight grade, clamped at the ends."""
    edges = np.asarray(_BENCH_EDGES_S)
    mids = 0.5 * (edges[:-1] + edges[1:])
    levels = np.asarray(_bench_levels())
    k = np.clip(np.searchsorted(edges, s, side="right") - 1, 0, len(levels) - 1)
    sc = np.clip(s, edges[0], edges[-1])
    return levels[k] + _BENCH_GRADE * (sc - mids[k])


def _ground(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Hillside blended with the terraces, without concrete."""
    s, u = _to_local(x, y)
    natural = _trend(s, u) + _waves(x, y, _UNDULATION)
    depth, axis_u, sigma = _GULLY
    natural -= depth * np.exp(-0.5 * ((u - axis_u) / sigma) ** 2)
    edges = _BENCH_EDGES_S
    w = (
        _smoothstep((s - (edges[0] - _BLEND_M)) / _BLEND_M)
        * _smoothstep(((edges[-1] + _BLEND_M) - s) / _BLEND_M)
        * _smoothstep((u - (_FOOT_U[0] - _BLEND_M)) / _BLEND_M)
        * _smoothstep(((_FOOT_U[1] + _BLEND_M) - u) / _BLEND_M)
    )
    benches = _bench_surface(s) + _waves(x, y, _TEXTURE)
    return natural + w * (benches - natural)


def _bearing(spec: str | float) -> float:
    if spec == "s":
        return math.degrees(_UPHILL_AZ) % 180.0
    if spec == "u":
        return math.degrees(_ACROSS_AZ) % 180.0
    return float(spec) % 180.0


@functools.cache
def _features() -> tuple[dict, ...]:
    feats: list[dict] = []
    edges = _BENCH_EDGES_S
    levels = _bench_levels()
    mids = [0.5 * (a + b) for a, b in zip(edges[:-1], edges[1:])]
    u_mid = 0.5 * (_FOOT_U[0] + _FOOT_U[1])
    for i in range(1, len(levels)):
        s_edge = edges[i]
        lower = levels[i - 1] + _BENCH_GRADE * (s_edge - mids[i - 1])
        upper = levels[i] + _BENCH_GRADE * (s_edge - mids[i])
        top = upper + _RETAINING_PARAPET_M
        feats.append(
            {
                "kind": "terrace-wall",
                "name": f"terrace wall {i}",
                "centre": _to_utm(s_edge + _RETAINING_THICK_M / 2.0, u_mid),
                "length_m": _FOOT_U[1] - _FOOT_U[0],
                "diameter_m": None,
                "height_m": round(top - lower, 4),
                "thickness_m": _RETAINING_THICK_M,
                "angle_deg": _bearing("u"),
                "base_m": lower,
                "top_m": top,
                "fill_m": 0.0,
                "truth_cm": None,
            }
        )
    for kind, name, s, u, size, height, bearing, fill, truth in _PLACED:
        cx, cy = _to_utm(s, u)
        base = float(_ground(np.array([cx]), np.array([cy]))[0])
        is_tank = kind == "tank"
        feats.append(
            {
                "kind": kind,
                "name": name,
                "centre": (cx, cy),
                "length_m": None if is_tank else size,
                "diameter_m": size if is_tank else None,
                "height_m": height,
                "thickness_m": {
                    "tank": _TANK_RING_M,
                    "wall": _WALL_THICK_M,
                    "stem-wall": _STEM_THICK_M,
                }[kind],
                "angle_deg": 0.0 if is_tank or bearing is None else _bearing(bearing),
                "base_m": base,
                "top_m": base + height,
                "fill_m": fill,
                "truth_cm": truth,
            }
        )
    return tuple(feats)


def _draw_feature(feat: dict, x: np.ndarray, y: np.ndarray, z: np.ndarray) -> None:
    """Raise ``z`` in place to the feature's top where the point lies on its concrete."""
    cx, cy = feat["centre"]
    t = feat["thickness_m"]
    if feat["kind"] == "tank":
        r_out = feat["diameter_m"] / 2.0
        half_e = half_n = r_out
    else:
        b = math.radians(feat["angle_deg"])
        de, dn = math.sin(b), math.cos(b)
        half_l = feat["length_m"] / 2.0
        half_e = abs(de) * half_l + abs(dn) * t / 2.0
        half_n = abs(dn) * half_l + abs(de) * t / 2.0
    # Only the points in the feature's bounding box are tested; a cheap cull on large grids.
    idx = np.flatnonzero((x >= cx - half_e) & (x <= cx + half_e) & (y >= cy - half_n) & (y <= cy + half_n))
    if idx.size == 0:
        return
    dx = x[idx] - cx
    dy = y[idx] - cy
    zi = z[idx]
    if feat["kind"] == "tank":
        r2 = dx * dx + dy * dy
        r_in = r_out - t
        ring = (r2 <= r_out * r_out) & (r2 >= r_in * r_in)
        inside = r2 < r_in * r_in
        zi = np.where(ring, np.maximum(zi, feat["top_m"]), zi)
        zi = np.where(inside, np.maximum(zi, feat["base_m"] + feat["fill_m"]), zi)
    else:
        along = dx * de + dy * dn
        across = dx * dn - dy * de
        on = (np.abs(along) <= half_l) & (np.abs(across) <= t / 2.0)
        zi = np.where(on, np.maximum(zi, feat["top_m"]), zi)
    z[idx] = zi
