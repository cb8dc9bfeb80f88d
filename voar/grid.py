"""The standard lawn-mower photo survey: the baseline every optimised camera network is compared with.

This is the grid that QGroundControl's *Survey* and Mission Planner's *Survey (Grid)* make:

- one flight height (above the terrain, or above the take-off point);
- parallel flight lines at ``angle_deg`` from north, clockwise, by default along the AOI's
  longest edge, spaced evenly and centred over the AOI;
- the camera's long side across the track, as QGC does by default, so for a nadir photo at
  height ``H`` the footprint is ``sensor_w H / f`` across and ``sensor_h H / f`` along the track
  (thesis eq. 3.1 solved for the far-plane size);
- line spacing ``across (1 - side_overlap)``, photo spacing ``along (1 - front_overlap)``;
- each line clipped to the AOI (a concave AOI, a hole or a MultiPolygon can cut one line into
  several segments, and each is flown), photos spread evenly from the start to the end of each
  segment, at most the photo spacing apart;
- serpentine order (consecutive flown lines alternate direction), and optionally a crosshatch:
  a second, perpendicular pass appended after the first and started at the corner nearest to
  where the first pass ended.

The photo spacing of an oblique grid is that of a nadir photo, as in QGC; the camera then looks
forward along each line.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import shapely

from voar.errors import ConfigError

if TYPE_CHECKING:
    from voar.camera import Camera
    from voar.config import GridSpec, JobSpec, NetworkSpec
    from voar.kernels.scene import Scene
    from voar.site import Site

__all__ = [
    "GridPlan",
    "grid_altitude_for_gsd",
    "grid_spacing_m",
    "longest_edge_angle_deg",
    "standard_grid",
]

#: Altitude step of the search for a grid of a given photo count; the count is a step function
#: of the altitude, so the scan must be finer than the narrowest step that matters.
ALTITUDE_STEP_M = 0.25

#: A grid of more photos than this is refused rather than built (memory, and no autopilot flies it).
MAX_PHOTOS = 1_000_000

# A clipped segment shorter than this is a sliver at a vertex: one photo at its middle.
_MIN_SEGMENT_M = 1e-3
# Ring vertices closer than this to the line through their neighbours do not split an edge.
_EDGE_SIMPLIFY_M = 1e-3
# Relative slack so that a length that is an exact multiple of a spacing does not get an extra interval.
_REL_TOL = 1e-9


@dataclass(frozen=True)
class GridPlan:
    """A lawn-mower survey: where each photo is taken, in flying order.

    Attributes
    ----------
    poses : (n, 5) float64
        ``x, y`` (local UTM metres), ``z`` (absolute height, metres, same datum as the terrain),
        ``yaw_deg`` (from north, clockwise: the direction of flight), ``pitch_deg`` (-90 = nadir).
    line : (n,) int32
        Flight line of each photo, 0, 1, ... in flying order; photos are in flying order
        (serpentine). A line clipped into several segments keeps one index; a crosshatch's
        second pass continues the numbering.
    altitude_agl_m : float
        Flight height above the terrain (``height_ref = "terrain"``) or above the take-off point.
    angle_deg : float
        Direction of the first pass's lines, degrees from north clockwise, in [0, 360).
    spacing_m : tuple of float
        ``(along-track photo spacing, line spacing)``, metres; the along-track spacing is the
        largest allowed, the actual one on each segment is the segment length shared evenly.
    notes : tuple of str
        The choices made, in plain words.
    """

    poses: np.ndarray
    line: np.ndarray
    altitude_agl_m: float
    angle_deg: float
    spacing_m: tuple[float, float]
    notes: tuple[str, ...] = ()

    @property
    def n(self) -> int:
        """Number of photos."""
        return int(self.poses.shape[0])

    @property
    def n_lines(self) -> int:
        """Number of flight lines flown (both passes of a crosshatch)."""
        return int(self.line.max()) + 1 if self.line.size else 0


def grid_altitude_for_gsd(camera: Camera, gsd_m: float) -> float:
    """Flight height at which a nadir photo over flat ground has the given GSD.

    Parameters
    ----------
    camera : voar.camera.Camera
        The camera flown.
    gsd_m : float
        Wanted ground sample distance, metres per pixel.

    Returns
    -------
    float
        Height above the ground, metres (``camera.distance_for_gsd_m``, thesis eq. 3.1).

    Raises
    ------
    CameraError
        If ``gsd_m`` is not positive and finite.
    """
    return float(camera.distance_for_gsd_m(gsd_m))


def grid_spacing_m(camera: Camera, altitude_m: float, front_overlap: float, side_overlap: float) -> tuple[float, float]:
    """Photo and line spacing of a nadir grid with the camera's long side across the track.

    Parameters
    ----------
    camera : voar.camera.Camera
        The camera flown.
    altitude_m : float
        Height above the ground, metres.
    front_overlap, side_overlap : float
        Share of a photo's footprint shared with the next photo on the line / the next line, in [0, 1).

    Returns
    -------
    (photo_spacing_m, line_spacing_m) : tuple of float
        ``sensor_h H / f (1 - front_overlap)`` and ``sensor_w H / f (1 - side_overlap)``.
    """
    across_m, along_m = camera.footprint_m(altitude_m)
    return along_m * (1.0 - front_overlap), across_m * (1.0 - side_overlap)


def longest_edge_angle_deg(aoi_local: shapely.Geometry) -> float:
    """Direction of the longest edge of the AOI's exterior ring(s), degrees from north clockwise.

    Vertices on a straight edge (within 1 mm) do not split it.  For a MultiPolygon the longest
    edge of any part's exterior counts; on a tie the first edge in ring order wins.

    Parameters
    ----------
    aoi_local : shapely Polygon or MultiPolygon
        The AOI in local metres.

    Returns
    -------
    float
        Angle in [0, 180).
    """
    best_len, best_angle = -1.0, 0.0
    for part in shapely.get_parts(aoi_local):
        ring = shapely.simplify(part.exterior, _EDGE_SIMPLIFY_M)
        xy = shapely.get_coordinates(ring)
        d = np.diff(xy, axis=0)
        if d.shape[0] == 0:
            continue
        lengths = np.hypot(d[:, 0], d[:, 1])
        i = int(np.argmax(lengths))
        if lengths[i] > best_len:
            best_len = float(lengths[i])
            best_angle = math.degrees(math.atan2(d[i, 0], d[i, 1])) % 180.0
    return 0.0 if best_angle >= 180.0 - 1e-12 else best_angle


# --- sweep geometry ------------------------------------------------------------------------


@dataclass(frozen=True)
class _Pass:
    """The AOI seen from one line direction.

    ``u`` runs along the lines (towards ``angle_deg``), ``v`` across them (towards
    ``angle_deg + 90``), both from ``centre``: ``xy - centre = u (sin a, cos a) + v (cos a, -sin a)``.
    """

    angle_deg: float
    centre: tuple[float, float]
    poly_uv: shapely.Geometry
    u_range: tuple[float, float]
    v_range: tuple[float, float]

    @classmethod
    def build(cls, aoi_local: shapely.Geometry, angle_deg: float, centre: tuple[float, float]) -> _Pass:
        a = math.radians(angle_deg)
        s, c = math.sin(a), math.cos(a)
        cx, cy = centre

        def to_uv(xy: np.ndarray) -> np.ndarray:
            dx, dy = xy[:, 0] - cx, xy[:, 1] - cy
            return np.column_stack((dx * s + dy * c, dx * c - dy * s))

        poly_uv = shapely.transform(aoi_local, to_uv)
        umin, vmin, umax, vmax = poly_uv.bounds
        return cls(angle_deg % 360.0, centre, poly_uv, (umin, umax), (vmin, vmax))

    def line_offsets_m(self, line_spacing_m: float) -> np.ndarray:
        """(n_lines,) ``v`` of each line: evenly spaced, centred, outer lines within half a spacing of the edges."""
        vmin, vmax = self.v_range
        width = vmax - vmin
        n = max(1, math.ceil(width / line_spacing_m - _REL_TOL))
        return 0.5 * (vmin + vmax) + (np.arange(n) - 0.5 * (n - 1)) * line_spacing_m

    def to_xy(self, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        a = math.radians(self.angle_deg)
        s, c = math.sin(a), math.cos(a)
        return self.centre[0] + u * s + v * c, self.centre[1] + u * c - v * s

    def segments(self, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Clip lines at ``v`` (any number, any order) to the AOI.

        Returns
        -------
        line : (m,) intp
            Index into ``v`` of each segment; segments sorted by line, then by ``u``.
        u0, u1 : (m,) float64
            Start and end of each segment along the line, ``u0 <= u1``.
        """
        umin, umax = self.u_range
        pad = 1.0 + 0.01 * (umax - umin)
        v = np.asarray(v, np.float64)
        coords = np.empty((v.size, 2, 2))
        coords[:, 0, 0], coords[:, 1, 0] = umin - pad, umax + pad
        coords[:, :, 1] = v[:, None]
        clipped = shapely.intersection(shapely.linestrings(coords), self.poly_uv)
        parts, owner = shapely.get_parts(clipped, return_index=True)
        while True:
            # Intersections are flat in practice; unwrap any nested collection all the same.
            multi = shapely.get_num_geometries(parts) > 1
            if not multi.any():
                break
            sub, sub_owner = shapely.get_parts(parts[multi], return_index=True)
            parts = np.concatenate([parts[~multi], sub])
            owner = np.concatenate([owner[~multi], owner[multi][sub_owner]])
        keep = shapely.get_type_id(parts) == shapely.GeometryType.LINESTRING
        keep &= ~shapely.is_empty(parts)
        parts, owner = parts[keep], owner[keep]
        if parts.size == 0:
            empty = np.empty(0)
            return np.empty(0, np.intp), empty, empty
        bounds = shapely.bounds(parts)
        u0, u1 = bounds[:, 0], bounds[:, 2]
        order = np.lexsort((u0, owner))
        owner, u0, u1 = owner[order], u0[order], u1[order]
        # GEOS may cut a line where it meets boundary vertices; pieces of one line never overlap,
        # so touching neighbours are rejoined into one flown segment.
        joins = np.zeros(owner.size, bool)
        joins[1:] = (owner[1:] == owner[:-1]) & (u0[1:] <= u1[:-1] + 1e-9 * (1.0 + np.abs(u1[:-1])))
        starts = np.flatnonzero(~joins)
        seg_u1 = np.maximum.reduceat(u1, starts)
        return owner[starts].astype(np.intp), u0[starts], seg_u1


def _photos_per_segment(length_m: np.ndarray, photo_spacing_m: float | np.ndarray) -> np.ndarray:
    """(m,) photos on each segment: both ends, at most ``photo_spacing_m`` apart; one on a sliver."""
    intervals = np.ceil(length_m / photo_spacing_m - _REL_TOL)
    n = np.maximum(intervals, 1.0) + 1.0
    return np.where(length_m < _MIN_SEGMENT_M, 1, n).astype(np.int64)


def _pass_count(p: _Pass, line_spacing_m: np.ndarray, photo_spacing_m: np.ndarray) -> np.ndarray:
    """Photo count of one pass at each of several spacings (one clipping call for all).

    Spacings with the same line spacing fly the same lines (a front overlap moves photos
    along them only), so each distinct line spacing's lines are clipped once and their
    segments shared."""
    line_spacing_m = np.asarray(line_spacing_m, np.float64)
    photo_spacing_m = np.asarray(photo_spacing_m, np.float64)
    distinct, which = np.unique(line_spacing_m, return_inverse=True)
    offsets = [p.line_offsets_m(s) for s in distinct]
    owner = np.repeat(np.arange(len(offsets)), [o.size for o in offsets])
    line, u0, u1 = p.segments(np.concatenate(offsets))
    seg_owner = owner[line]  # nondecreasing: segments come sorted by line, lines by owner
    first = np.searchsorted(seg_owner, np.arange(distinct.size), side="left")
    n_seg = np.searchsorted(seg_owner, np.arange(distinct.size), side="right") - first
    # Every spacing takes its line spacing's segments, in their order.
    taken = n_seg[which]
    spacing = np.repeat(np.arange(line_spacing_m.size), taken)
    seg = np.repeat(first[which], taken) + np.arange(spacing.size) - np.repeat(np.cumsum(taken) - taken, taken)
    per_seg = _photos_per_segment((u1 - u0)[seg], photo_spacing_m[spacing])
    return np.bincount(spacing, weights=per_seg, minlength=line_spacing_m.size).astype(np.int64)


def _pass_photos(
    p: _Pass, line_spacing_m: float, photo_spacing_m: float, reverse_lines: bool, first_backward: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Photos of one serpentine pass in flying order.

    Returns
    -------
    x_m, y_m : (n,) float64
    yaw_deg : (n,) float64
    line : (n,) int64
        Flown-line number within the pass, from 0.
    """
    v_lines = p.line_offsets_m(line_spacing_m)
    line, u0, u1 = p.segments(v_lines)
    flown = np.unique(line)  # ascending v
    if reverse_lines:
        flown = flown[::-1]
    rank = np.empty(v_lines.size, np.intp)
    rank[flown] = np.arange(flown.size)
    seg_rank = rank[line]
    backward = (seg_rank + int(first_backward)) % 2 == 1
    # Flying order: by flown line, then along u in the line's direction.
    order = np.lexsort((np.where(backward, -u0, u0), seg_rank))
    seg_rank, backward, u0, u1 = seg_rank[order], backward[order], u0[order], u1[order]
    v_seg = v_lines[line[order]]

    n = _photos_per_segment(u1 - u0, photo_spacing_m)
    first = np.concatenate(([0], np.cumsum(n)[:-1]))
    seg = np.repeat(np.arange(n.size), n)
    k = np.arange(seg.size) - first[seg]
    denom = n[seg] - 1
    t = np.where(denom > 0, k / np.maximum(denom, 1), 0.5)
    t = np.where(backward[seg], 1.0 - t, t)
    u = u0[seg] + (u1[seg] - u0[seg]) * t
    x, y = p.to_xy(u, v_seg[seg])
    yaw = np.where(backward[seg], (p.angle_deg + 180.0) % 360.0, p.angle_deg)
    return x, y, yaw, seg_rank[seg]


# --- the plan ------------------------------------------------------------------------------


def _check_altitude(altitude_m: float, what: str, network: NetworkSpec) -> None:
    if not math.isfinite(altitude_m) or not (network.min_agl_m <= altitude_m <= network.ceiling_agl_m):
        raise ConfigError(
            f"The grid altitude from {what} is {altitude_m:.4g} m, outside "
            f"[network.min_agl_m, network.ceiling_agl_m] = [{network.min_agl_m:g}, {network.ceiling_agl_m:g}] m; "
            f"change {what} or the network limits."
        )


def _scan_altitudes_m(network: NetworkSpec, top_m: float | None = None) -> np.ndarray:
    lo = float(network.min_agl_m)
    hi = float(network.ceiling_agl_m if top_m is None else top_m)
    k = np.arange(int(math.floor((hi - lo) / ALTITUDE_STEP_M + _REL_TOL)) + 1)
    h = lo + ALTITUDE_STEP_M * k
    if hi - h[-1] > 1e-9:
        h = np.append(h, hi)
    return h[h > 0.0]


#: Front overlaps tried, in steps of 0.2 %, to bring the grid to exactly the photos asked.
_FRONT_STEPS = np.round(np.arange(0.0, 0.951, 0.002), 3)
#: The front overlap moves at most this far from the one asked (a grid of the count asked
#: should still be the survey asked for), and as little as any altitude tried allows.
_MAX_FRONT_CHANGE = 0.10
#: Altitudes of the scan tried for an exact count, nearest in count first.
_EXACT_ALTITUDES = 12


def _exact_count(
    photos: int,
    altitude_m: float,
    front: float,
    side: float,
    scan: np.ndarray,
    counts: Callable[[np.ndarray, float | np.ndarray, float], np.ndarray],
) -> tuple[float, float, str]:
    """(altitude, front overlap, note): the grid of exactly ``photos`` photos nearest the chosen
    one.  The front overlap moves the photos along their lines, which changes the count a line
    or two at a time (not always upward: clipped lines round differently), so every step of
    ``_FRONT_STEPS`` within ``_MAX_FRONT_CHANGE`` of the asked overlap is counted, at the chosen
    altitude and at the scan's altitudes whose count was nearest; the smallest change wins, the
    chosen altitude on ties.  Where none gives the count (a rectangle's equal lines all gain a
    photo at once), the chosen grid stays and the note says so."""
    n_now = int(counts(np.array([altitude_m]), front, side)[0])
    if n_now == photos:
        return altitude_m, front, f"the grid takes exactly the {photos} photos asked"
    n_scan = counts(scan, front, side)
    order = [altitude_m] + [
        float(h) for h in scan[np.argsort(np.abs(n_scan - photos), kind="stable")][:_EXACT_ALTITUDES] if h != altitude_m
    ]
    best = None  # (altitude, overlap): the first altitude in ``order`` with the smallest change
    near = _FRONT_STEPS[np.abs(_FRONT_STEPS - front) <= _MAX_FRONT_CHANGE + 1e-9]
    for h in order:
        hits = near[counts(np.full(near.size, h), near, side) == photos]
        if hits.size:
            f = float(hits[np.argmin(np.abs(hits - front))])
            if best is None or abs(f - front) < abs(best[1] - front) - 1e-9:
                best = (h, f)
    if best is not None:
        h, f = best
        return (
            h,
            f,
            (
                f"front overlap set to {100 * f:.1f}% (asked {100 * front:.0f}%) at {h:g} m so that the grid takes "
                f"exactly the {photos} photos asked"
            ),
        )
    return (
        altitude_m,
        front,
        (
            f"no altitude in range gives exactly {photos} photos within {100 * _MAX_FRONT_CHANGE:.0f} points "
            f"of the front overlap asked (the AOI's lines gain photos together); the grid takes {n_now}"
        ),
    )


def standard_grid(site: Site, camera: Camera, spec: GridSpec, network: NetworkSpec) -> GridPlan:
    """Plan the standard lawn-mower photo survey of a site.

    Parameters
    ----------
    site : voar.site.Site
        Uses ``aoi_local`` (Polygon or MultiPolygon, holes allowed) and ``terrain``.
    camera : voar.camera.Camera
        The camera flown; its long side is across the track.
    spec : voar.config.GridSpec
        Height (one of ``altitude_agl_m``, ``gsd_m``, ``photos``; else ``network.max_agl_m``),
        overlaps, line angle, crosshatch, pitch and height reference.
    network : voar.config.NetworkSpec
        ``min_agl_m`` and ``ceiling_agl_m`` bound the altitude; ``max_agl_m`` is the default.

    Returns
    -------
    GridPlan
        Photos in flying order; ``notes`` say how the altitude and angle were chosen.

    Raises
    ------
    ConfigError
        If the altitude is outside [``network.min_agl_m``, ``network.ceiling_agl_m``], the pitch is
        outside the camera's gimbal range, no photo fits in the AOI, or the grid would exceed
        ``MAX_PHOTOS`` photos.
    """
    aoi = site.aoi_local
    notes: list[str] = []
    if aoi.is_empty or aoi.area <= 0.0:
        raise ConfigError("The AOI has no area, so no grid can be planned; give a polygon that encloses the site.")

    pitch_deg = float(spec.pitch_deg)
    if not (camera.gimbal_pitch_min_deg <= pitch_deg <= camera.gimbal_pitch_max_deg):
        raise ConfigError(
            f"grid.pitch_deg is {pitch_deg:g}, outside the gimbal range [{camera.gimbal_pitch_min_deg:g}, "
            f"{camera.gimbal_pitch_max_deg:g}] of camera '{camera.name}'; choose a pitch the gimbal can hold."
        )

    if spec.angle_deg is not None:
        angle_deg = float(spec.angle_deg) % 360.0
        notes.append(f"lines at {angle_deg:g} deg from north (grid.angle_deg)")
    else:
        angle_deg = longest_edge_angle_deg(aoi)
        notes.append(f"lines at {angle_deg:.1f} deg from north, along the AOI's longest edge")
    centroid = aoi.centroid
    centre = (float(centroid.x), float(centroid.y))
    passes = [_Pass.build(aoi, angle_deg, centre)]
    if spec.crosshatch:
        passes.append(_Pass.build(aoi, angle_deg + 90.0, centre))

    front, side = float(spec.front_overlap), float(spec.side_overlap)

    def counts(altitudes_m: np.ndarray, front: float | np.ndarray = front, side: float | np.ndarray = side) -> np.ndarray:
        """Photo count at each altitude (and overlaps: scalars, or one per altitude)."""
        altitudes_m, fronts, sides = np.broadcast_arrays(
            np.asarray(altitudes_m, dtype=float), np.asarray(front, dtype=float), np.asarray(side, dtype=float)
        )
        spacing = np.array([grid_spacing_m(camera, h, f, s) for h, f, s in zip(altitudes_m, fronts, sides)])
        return np.asarray(sum(_pass_count(p, spacing[:, 1], spacing[:, 0]) for p in passes))

    if spec.altitude_agl_m is not None:
        altitude_m = float(spec.altitude_agl_m)
        _check_altitude(altitude_m, "grid.altitude_agl_m", network)
        notes.append(f"altitude {altitude_m:g} m (grid.altitude_agl_m)")
    elif spec.gsd_m is not None:
        altitude_m = grid_altitude_for_gsd(camera, spec.gsd_m)
        _check_altitude(altitude_m, f"grid.gsd_m = {spec.gsd_m:g} m/px", network)
        notes.append(f"altitude {altitude_m:.2f} m gives the asked nadir GSD of {100 * spec.gsd_m:.3g} cm/px on flat ground")
    elif spec.photos is not None:
        # The optimiser's own altitude bounds, so both networks fly under the same rules.
        scan = _scan_altitudes_m(network, top_m=network.max_agl_m)
        n_scan = counts(scan)
        best = int(np.argmin(np.abs(n_scan - spec.photos)))  # first minimum = lowest altitude
        altitude_m = float(scan[best])
        if n_scan[best] > spec.photos and best == len(scan) - 1:
            # Even at the highest allowed altitude the grid takes too many photos: thin the
            # overlaps by a common factor, as a surveyor with a photo budget would.
            factors = np.linspace(1.0, 0.0, 101)
            n_thin = counts(np.full(factors.size, scan[-1]), front * factors, side * factors)  # one clipping for all
            pick = int(np.argmin(np.abs(n_thin - spec.photos)))
            front, side = front * factors[pick], side * factors[pick]
            notes.append(
                f"at the altitude limit network.max_agl_m = {altitude_m:g} m the grid needs {int(n_scan[best])} photos, "
                f"so its overlaps were reduced to {100 * front:.0f}% front and {100 * side:.0f}% side "
                f"to give {int(n_thin[pick])} photos (asked {spec.photos})"
            )
        else:
            notes.append(
                f"altitude {altitude_m:g} m chosen so the grid has {int(n_scan[best])} photos (asked {spec.photos}), "
                f"scanning [{network.min_agl_m:g}, {network.max_agl_m:g}] m in {ALTITUDE_STEP_M:g} m steps"
            )
            if n_scan.max() < spec.photos:
                notes.append(f"no altitude in range comes closer: even at network.min_agl_m the grid takes only {int(n_scan.max())} photos")
        altitude_m, front, note = _exact_count(int(spec.photos), altitude_m, front, side, scan, counts)
        notes.append(note)
    else:
        altitude_m = float(network.max_agl_m)
        notes.append(f"altitude {altitude_m:g} m (network.max_agl_m; set grid.altitude_agl_m, grid.gsd_m or grid.photos to choose)")

    photo_spacing_m, line_spacing_m = grid_spacing_m(camera, altitude_m, front, side)
    across_m, along_m = camera.footprint_m(altitude_m)
    notes.append(
        f"footprint {across_m:.1f} m across x {along_m:.1f} m along the track (long side across); "
        f"photos at most {photo_spacing_m:.2f} m apart ({100 * front:.0f}% front overlap), "
        f"lines {line_spacing_m:.2f} m apart ({100 * side:.0f}% side overlap); "
        f"nadir GSD {100 * camera.gsd_m(altitude_m):.3g} cm/px"
    )

    total = int(counts(np.array([altitude_m]))[0])
    if total == 0:
        raise ConfigError(
            f"No grid photo falls inside the AOI at {altitude_m:.4g} m with lines {line_spacing_m:.3g} m apart at "
            f"{angle_deg:g} deg; lower the altitude or change grid.angle_deg."
        )
    if total > MAX_PHOTOS:
        raise ConfigError(
            f"The grid at {altitude_m:.4g} m would take {total} photos, more than the {MAX_PHOTOS} VOAR plans; "
            "raise the altitude, lower the overlaps or shrink the AOI."
        )

    xs: list[np.ndarray] = []
    ys: list[np.ndarray] = []
    yaws: list[np.ndarray] = []
    lines: list[np.ndarray] = []
    line_base = 0
    for i, p in enumerate(passes):
        if i == 0:
            x, y, yaw, line = _pass_photos(p, line_spacing_m, photo_spacing_m, False, False)
        else:
            # Start the crosshatch at the corner nearest to where the first pass ended.
            last = np.array([xs[-1][-1], ys[-1][-1]])
            options = [_pass_photos(p, line_spacing_m, photo_spacing_m, rev, back) for rev in (False, True) for back in (False, True)]
            gaps = [math.hypot(o[0][0] - last[0], o[1][0] - last[1]) for o in options]
            x, y, yaw, line = options[int(np.argmin(gaps))]
        xs.append(x)
        ys.append(y)
        yaws.append(yaw)
        lines.append(line + line_base)
        line_base += int(line.max()) + 1
    x, y = np.concatenate(xs), np.concatenate(ys)
    yaw, line = np.concatenate(yaws), np.concatenate(lines).astype(np.int32)
    if spec.crosshatch:
        n_first = xs[0].size
        notes.append(f"crosshatch: {x.size - n_first} photos on perpendicular lines after the first pass's {n_first}")

    ground_m = np.asarray(site.terrain.height_at(x, y), np.float64)
    if spec.height_ref == "terrain":
        z = ground_m + altitude_m
        notes.append("heights follow the terrain (DSM) under each photo")
    else:
        takeoff_m = float(site.terrain.height_at(centre[0], centre[1]))
        z = np.full(x.size, takeoff_m + altitude_m)
        notes.append(
            f"heights above a take-off point at the AOI centroid, terrain {takeoff_m:.2f} m there "
            "(the mission's home point will replace it)"
        )
        clearance_m = z - ground_m
        low = clearance_m < network.min_agl_m
        if low.any():
            notes.append(
                f"{int(low.sum())} of {x.size} photos are less than network.min_agl_m = {network.min_agl_m:g} m "
                f"above the terrain under them (lowest {clearance_m.min():.2f} m)"
            )
    if pitch_deg != -90.0:
        notes.append(f"pitch {pitch_deg:g} deg, looking forward along each line; spacing is that of a nadir photo, as in QGC")

    poses = np.column_stack((x, y, z, yaw, np.full(x.size, pitch_deg)))
    return GridPlan(
        poses=np.ascontiguousarray(poses, np.float64),
        line=line,
        altitude_agl_m=altitude_m,
        angle_deg=angle_deg,
        spacing_m=(float(photo_spacing_m), float(line_spacing_m)),
        notes=tuple(notes),
    )


@dataclass(frozen=True)
class Baseline:
    """The standard grid a run is compared with, and its evaluation on the run's scene."""

    plan: Any  # GridPlan
    evaluation: Any  # voar.evaluate.Evaluation


def baseline(site: Site, camera: Camera, scene: Scene, grid_spec: GridSpec, spec: JobSpec) -> Baseline:
    """Baseline stage: the standard grid of the job (``grid_spec``, photos defaulting to the
    network's) and how it scores on ``scene``."""
    from voar.evaluate import evaluate

    plan = standard_grid(site, camera, grid_spec, spec.network)
    return Baseline(plan=plan, evaluation=evaluate(site, camera, plan.poses, spec.fitness, spec.camera, scene=scene))
