"""The mission: a route's sorties as WGS84 waypoints with every altitude a format may want.

Every exporter reads this one plain structure, never the route or the site, so a stored run can
be exported again later from ``missions/mission.json`` alone (``voar export``).

Altitudes.  The DSM's heights are metres above its own vertical datum, taken as mean sea level
(the shared DEMs are orthometric: NAVD88 or NAP).  Each item carries three altitudes:

``alt_amsl_m``
    above that datum: what MAVLink's ``GLOBAL`` frame and DJI's ``EGM96`` height mode mean.
    GNSS receivers report height above their own geoid model (EGM96 or EGM2008 in practice),
    which differs from NAVD88/NAP by up to a metre or two; VOAR does not convert between geoids,
    so use the relative frame (the default) unless the DEM is referenced to EGM96.
``alt_rel_m``
    above home's ground (the take-off point): MAVLink's ``GLOBAL_RELATIVE_ALT``, DJI's
    ``relativeToStartPoint``, Litchi's default.  Exact whatever the datum, since both heights
    come from the same DSM.
``alt_agl_m``
    above the DSM straight below: ArduPilot's ``GLOBAL_TERRAIN_ALT`` and Litchi's
    above-ground mode.  The autopilot's own terrain source (SRTM) is coarser than the DSM.

A sortie's items are its waypoints after take-off and before landing: photos (``photo >= 0``,
the camera's index in the network) and transit corners of legs lifted over terrain
(``photo == -1``, their yaw and pitch NaN: the exporters keep the previous ones).
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
import shapely

from voar.errors import MissionError
from voar.kernels.reference import camera_axes
from voar.route.flight import turn_deg

if TYPE_CHECKING:
    from voar.camera import Camera
    from voar.config import MissionSpec, RouteSpec
    from voar.route.plan import Route
    from voar.site import Site
    from voar.site.crs import LocalFrame

#: Version of ``mission.json``; raised when a field changes meaning.
MISSION_VERSION = 1
#: Footprint corner rays are cut at this many times the camera's height above the ground.
FOOTPRINT_REACH = 5.0


@dataclass(frozen=True)
class MissionItem:
    """One waypoint of a sortie."""

    lat: float
    lon: float
    alt_amsl_m: float
    alt_rel_m: float
    alt_agl_m: float
    #: Camera index in the network, or -1 for a transit corner.
    photo: int
    #: Heading of the aircraft and camera, degrees clockwise from north, in [0, 360); NaN in transit.
    yaw_deg: float
    #: Gimbal pitch, degrees, 0 = horizon, -90 = nadir; NaN in transit.
    pitch_deg: float
    #: Gimbal settle plus the yaw turn from the heading the aircraft has there (``with_photo_turns``),
    #: seconds (0 in transit).
    turn_s: float
    #: Hold for the exposure (``route.hold_s``), seconds (0 in transit).
    hold_s: float
    #: Planned arrival since take-off, seconds.
    arrival_s: float
    #: Pose the camera takes after this photo until the next one (privacy forbid mode turns
    #: the gimbal away in transit); NaN = keep this photo's pose.
    transit_yaw_deg: float = math.nan
    transit_pitch_deg: float = math.nan
    #: Taken without stopping (``route.photos_on_the_move``): no turn, no hold, the shutter
    #: fires as the aircraft passes.
    on_the_move: bool = False
    #: Speed the leg to this waypoint is flown at, m/s; NaN = the mission's ``speed_mps``.
    speed_mps: float = math.nan

    @property
    def is_photo(self) -> bool:
        return self.photo >= 0


@dataclass(frozen=True)
class SortieMission:
    index: int
    items: tuple[MissionItem, ...]
    time_s: float
    distance_m: float
    #: Camera pose from take-off to the first photo; NaN = the first photo's pose.
    start_yaw_deg: float = math.nan
    start_pitch_deg: float = math.nan

    @property
    def photos(self) -> tuple[MissionItem, ...]:
        return tuple(item for item in self.items if item.is_photo)


@dataclass(frozen=True)
class Mission:
    """Everything the exporters need; plain numbers and strings, so it round-trips through JSON."""

    name: str
    run_id: str
    home_lat: float
    home_lon: float
    #: Ground height at home above the DSM's datum (``alt_amsl_m`` of the take-off point).
    home_ground_amsl_m: float
    #: Height above home the aircraft climbs to before heading for the first waypoint.
    takeoff_rel_m: float
    speed_mps: float
    climb_mps: float
    descent_mps: float
    yaw_rate_dps: float
    camera: str
    drone: str
    gimbal_pitch_min_deg: float
    gimbal_pitch_max_deg: float
    #: Inclusion fence: the AOI plus ``mission.fence_margin_m``, as a closed (lon, lat) ring.
    fence: tuple[tuple[float, float], ...]
    #: The AOI outline as a closed (lon, lat) ring, for KML and GeoJSON.
    aoi: tuple[tuple[float, float], ...]
    #: Image footprint corners on the ground per photo (camera index -> (lon, lat) ring).
    footprints: dict = field(default_factory=dict)
    #: Private zones (privacy issue) as closed (lon, lat) rings: exclusion fences, KML folders.
    private_zones: tuple = ()
    sorties: tuple[SortieMission, ...] = ()
    #: Gimbal settle before each photo (``route.settle_s``), part of every photo's ``turn_s``.
    settle_s: float = 1.0
    #: Gimbal pitch rate (``route.gimbal_rate_dps``): a stopped photo's turn is the longer of
    #: the heading's and the gimbal's.
    gimbal_rate_dps: float = math.inf
    #: Heading of the aircraft on the ground at take-off (``route.takeoff_heading_deg``); NaN =
    #: not known, so the first photo of a sortie waits for a 180-degree turn.
    takeoff_heading_deg: float = math.nan
    vertical_datum: str = "DSM datum (taken as mean sea level)"
    version: int = MISSION_VERSION

    def to_json(self) -> str:
        data = asdict(self)
        data["footprints"] = {str(k): v for k, v in self.footprints.items()}
        return json.dumps(data, indent=1, default=float, allow_nan=True)

    @classmethod
    def from_json(cls, text: str) -> Mission:
        data = json.loads(text)
        if data.get("version") != MISSION_VERSION:
            raise MissionError(
                f"This mission.json has version {data.get('version')!r}, but VOAR reads version {MISSION_VERSION}: plan the run again."
            )
        sorties = tuple(
            SortieMission(
                index=s["index"],
                items=tuple(MissionItem(**item) for item in s["items"]),
                time_s=s["time_s"],
                distance_m=s["distance_m"],
                start_yaw_deg=s.get("start_yaw_deg", math.nan),
                start_pitch_deg=s.get("start_pitch_deg", math.nan),
            )
            for s in data.pop("sorties")
        )
        data["fence"] = tuple(tuple(p) for p in data["fence"])
        data["aoi"] = tuple(tuple(p) for p in data["aoi"])
        data["private_zones"] = tuple(tuple(tuple(p) for p in ring) for ring in data.get("private_zones", ()))
        data["footprints"] = {int(k): tuple(tuple(p) for p in v) for k, v in data["footprints"].items()}
        names = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in data.items() if k in names}, sorties=sorties)

    @classmethod
    def load(cls, path: str | Path) -> Mission:
        return cls.from_json(Path(path).read_text(encoding="utf-8"))

    def sortie(self, index: int) -> SortieMission:
        for s in self.sorties:
            if s.index == index:
                return s
        raise MissionError(f"Run {self.run_id} has no sortie {index}: its sorties are {', '.join(str(s.index) for s in self.sorties)}.")


def build_mission(
    site: Site,
    camera: Camera,
    poses: npt.NDArray[np.float64],
    route: Route,
    route_spec: RouteSpec,
    mission_spec: MissionSpec,
    run_id: str,
    name: str,
) -> Mission:
    """The mission for ``route`` over ``site``: lat/lon and altitudes of every waypoint.

    Raises ``MissionError`` when a photo's gimbal pitch lies outside the camera's gimbal limits.
    """
    frame, terrain = site.frame, site.terrain
    home = np.asarray(route.home, dtype=float)
    home_lon, home_lat = (float(v) for v in frame.to_lonlat(home[0], home[1]))
    home_ground = float(home[2])
    yaw_rate = route_spec.yaw_rate_dps
    takeoff_heading = math.nan if route_spec.takeoff_heading_deg is None else float(route_spec.takeoff_heading_deg)

    sorties = []
    for k, sortie in enumerate(route.sorties):
        # path: ground, home at clearance, waypoints..., home at clearance, ground.
        points = sortie.path[2:-2]
        lon, lat = frame.to_lonlat(points[:, 0], points[:, 1])
        ground = terrain.height_at(points[:, 0], points[:, 1])
        items = []
        stops = sortie.stops.tolist() if len(sortie.stops) else [True] * len(sortie.photos)
        speeds = sortie.speed_mps.tolist() if len(sortie.speed_mps) else [route_spec.speed_mps] * len(sortie.photos)
        photo_iter = iter(zip(sortie.photos.tolist(), sortie.arrival_s.tolist(), stops, speeds))
        pending = next(photo_iter, None)
        t_last = 0.0
        for p, point in enumerate(points):
            is_photo = pending is not None and np.allclose(point, poses[pending[0], :3], atol=1e-6)
            if is_photo:
                assert pending is not None  # is_photo says so
                cam, arrival, stop, speed = pending
                # turn_s is set by with_photo_turns below, from the heading the aircraft has.
                item = _item(
                    lat[p],
                    lon[p],
                    point[2],
                    home_ground,
                    ground[p],
                    cam,
                    float(poses[cam, 3]) % 360.0,
                    float(poses[cam, 4]),
                    0.0,
                    route_spec.hold_s if stop else 0.0,
                    arrival,
                )
                items.append(dataclasses.replace(item, on_the_move=not stop, speed_mps=float(speed)))
                t_last = arrival
                pending = next(photo_iter, None)
            else:
                items.append(_item(lat[p], lon[p], point[2], home_ground, ground[p], -1, math.nan, math.nan, 0.0, 0.0, t_last))
        if pending is not None:  # a photo the path never reached: the route and poses disagree
            raise RuntimeError(f"Sortie {k} does not pass photo {pending[0]}: the route was built for other poses.")
        planned = SortieMission(index=k + 1, items=tuple(items), time_s=sortie.time_s, distance_m=sortie.distance_m)
        # The route's timings already hold these turns: only the items' delays are filled in.
        sorties.append(
            with_photo_turns(
                planned, takeoff_heading, route_spec.settle_s, yaw_rate, retime=False, gimbal_rate_dps=route_spec.gimbal_rate_dps
            )
        )

    mission = Mission(
        name=name,
        run_id=run_id,
        home_lat=home_lat,
        home_lon=home_lon,
        home_ground_amsl_m=home_ground,
        takeoff_rel_m=float(route_spec.min_clearance_m),
        speed_mps=route_spec.speed_mps,
        climb_mps=route_spec.climb_mps,
        descent_mps=route_spec.descent_mps,
        yaw_rate_dps=yaw_rate,
        camera=camera.name,
        drone=camera.drone,
        gimbal_pitch_min_deg=camera.gimbal_pitch_min_deg,
        gimbal_pitch_max_deg=camera.gimbal_pitch_max_deg,
        fence=_lonlat_ring(frame, site.aoi_local.buffer(mission_spec.fence_margin_m, quad_segs=4)),
        aoi=_lonlat_ring(frame, site.aoi_local),
        footprints=_footprints(site, camera, poses),
        sorties=tuple(sorties),
        settle_s=float(route_spec.settle_s),
        gimbal_rate_dps=float(route_spec.gimbal_rate_dps),
        takeoff_heading_deg=takeoff_heading,
    )
    check_photo_pitch(mission)
    return mission


def with_photo_turns(
    sortie: SortieMission,
    takeoff_heading_deg: float,
    settle_s: float,
    yaw_rate_dps: float,
    retime: bool = True,
    gimbal_rate_dps: float = math.inf,
) -> SortieMission:
    """The sortie with each stopped photo's ``turn_s`` from the pose the aircraft really has there.

    That pose is the previous photo's, or the transit pose the camera was turned to after it
    (privacy forbid mode); before the first photo, the sortie's start pose or else the take-off
    heading, and where that is not known (NaN) the photo waits for a 180-degree turn.  The turn
    is the longer of the heading's (at ``yaw_rate_dps``) and the gimbal pitch's (at
    ``gimbal_rate_dps``), plus ``settle_s``; a photo on the move has none.  ``retime`` shifts
    the arrival times and the sortie's time by the delays that changed.
    """
    heading = sortie.start_yaw_deg if math.isfinite(sortie.start_yaw_deg) else takeoff_heading_deg
    pitch = sortie.start_pitch_deg
    shift, items = 0.0, []
    for item in sortie.items:
        item = dataclasses.replace(item, arrival_s=item.arrival_s + shift) if retime else item
        if item.is_photo:
            if item.on_the_move:
                turn_s = 0.0
            else:
                pitch_turn = 0.0 if not math.isfinite(pitch) else abs(item.pitch_deg - pitch) / gimbal_rate_dps
                turn_s = settle_s + max(float(turn_deg(heading, item.yaw_deg)) / yaw_rate_dps, pitch_turn)
            shift += turn_s - item.turn_s
            item = dataclasses.replace(item, turn_s=turn_s)
            heading = item.transit_yaw_deg if math.isfinite(item.transit_yaw_deg) else item.yaw_deg
            pitch = item.transit_pitch_deg if math.isfinite(item.transit_pitch_deg) else item.pitch_deg
        items.append(item)
    time_s = sortie.time_s + shift if retime else sortie.time_s
    return dataclasses.replace(sortie, items=tuple(items), time_s=time_s)


def _item(
    lat: float,
    lon: float,
    z: float,
    home_ground: float,
    ground: float,
    photo: int,
    yaw: float,
    pitch: float,
    turn_s: float,
    hold_s: float,
    arrival_s: float,
) -> MissionItem:
    return MissionItem(
        lat=float(lat),
        lon=float(lon),
        alt_amsl_m=float(z),
        alt_rel_m=float(z - home_ground),
        alt_agl_m=float(z - ground),
        photo=int(photo),
        yaw_deg=float(yaw),
        pitch_deg=float(pitch),
        turn_s=float(turn_s),
        hold_s=float(hold_s),
        arrival_s=float(arrival_s),
    )


def _lonlat_ring(frame: LocalFrame, geometry: shapely.Geometry) -> tuple[tuple[float, float], ...]:
    """Exterior ring of ``geometry`` (the largest part of a multipolygon) in lon/lat, closed."""
    if isinstance(geometry, shapely.MultiPolygon):
        geometry = max(geometry.geoms, key=lambda g: g.area)
    x, y = np.asarray(geometry.exterior.coords).T
    lon, lat = frame.to_lonlat(x, y)
    return tuple((float(a), float(b)) for a, b in zip(lon, lat))


def _footprints(site: Site, camera: Camera, poses: npt.NDArray[np.float64]) -> dict[int, tuple[tuple[float, float], ...]]:
    """Where each image's corners meet a level ground plane at the height below the camera.

    Corner rays that point above the horizon, or meet the ground further than
    ``FOOTPRINT_REACH`` times the height, are cut there, so an oblique view still gets a finite
    (if approximate) footprint.
    """
    half_w = math.radians(camera.hfov_deg) / 2
    half_h = math.radians(camera.vfov_deg) / 2
    ground = site.terrain.height_at(poses[:, 0], poses[:, 1])
    out = {}
    for i, (x, y, z, yaw, pitch) in enumerate(poses):
        corners = []
        for u, v in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
            forward, right, up = camera_axes(yaw, pitch)
            d = forward + u * math.tan(half_w) * right + v * math.tan(half_h) * up
            d = d / np.linalg.norm(d)
            reach = FOOTPRINT_REACH * max(z - ground[i], 1.0)
            t = min((z - ground[i]) / -d[2], reach) if d[2] < -1e-6 else reach
            corners.append((x + t * d[0], y + t * d[1]))
        corners.append(corners[0])
        cx, cy = np.asarray(corners).T
        lon, lat = site.frame.to_lonlat(cx, cy)
        out[i] = tuple((float(a), float(b)) for a, b in zip(lon, lat))
    return out


def local_footprints(mission: Mission, frame: LocalFrame) -> list[npt.NDArray[np.float64]]:
    """The photos' ground footprints as (4, 2) corner arrays in ``frame``'s local metres."""
    out = []
    for ring in mission.footprints.values():
        lon, lat = np.asarray(ring[:4]).T
        x, y = frame.to_local(lon, lat)
        out.append(np.column_stack([x, y]))
    return out


def sortie_paths(mission: Mission, frame: LocalFrame) -> list[npt.NDArray[np.float64]]:
    """One local (k, 3) polyline per sortie as flown: up from home, every waypoint, back, down."""
    hx, hy = (float(v) for v in frame.to_local(mission.home_lon, mission.home_lat))
    ground, top = mission.home_ground_amsl_m, mission.home_ground_amsl_m + mission.takeoff_rel_m
    paths = []
    for sortie in mission.sorties:
        x, y = frame.to_local(np.array([i.lon for i in sortie.items]), np.array([i.lat for i in sortie.items]))
        z = np.array([i.alt_amsl_m for i in sortie.items])
        home = np.array([[hx, hy, ground], [hx, hy, top]])
        paths.append(np.vstack([home, np.column_stack([x, y, z]).reshape(-1, 3), home[::-1]]))
    return paths


def sortie_stem(mission: Mission, sortie: SortieMission) -> str:
    """File name stem of one sortie's mission file, e.g. ``demo-mill-sortie01``."""
    return f"{file_stem(mission)}-sortie{sortie.index:02d}"


def file_stem(mission: Mission) -> str:
    """The job name made safe as a file name: anything but letters, digits, '.', '_' and '-' becomes '-'."""
    stem = re.sub(r"[^A-Za-z0-9._-]+", "-", mission.name).strip("-.")
    return stem or "mission"


def check_photo_pitch(mission: Mission) -> None:
    """Refuse a photo whose pitch lies outside the aircraft's gimbal limits."""
    lo, hi = mission.gimbal_pitch_min_deg, mission.gimbal_pitch_max_deg
    for sortie in mission.sorties:
        for item in sortie.photos:
            if not lo - 1e-9 <= item.pitch_deg <= hi + 1e-9:
                raise MissionError(
                    f"Photo {item.photo} in sortie {sortie.index} has gimbal pitch {item.pitch_deg:.1f} deg, "
                    f"outside the {mission.drone or mission.camera} gimbal's {lo:g} to {hi:g} deg: set "
                    "network.pitch_min_deg and network.pitch_max_deg within those limits and plan again."
                )


def carried_poses(sortie: SortieMission) -> list[tuple[float, float]]:
    """(yaw_deg, pitch_deg) for every item: a transit corner keeps the previous photo's pose.

    Corners before the sortie's first photo take that photo's pose, so the aircraft turns once.
    """
    photos = sortie.photos
    if not photos:
        return [(0.0, -90.0)] * len(sortie.items)
    pose = (photos[0].yaw_deg, photos[0].pitch_deg)
    out = []
    for item in sortie.items:
        if item.is_photo:
            pose = (item.yaw_deg, item.pitch_deg)
        out.append(pose)
    return out


def signed_heading(yaw_deg: float) -> float:
    """A heading in [0, 360) as DJI writes it, in [-180, 180), 0 north, 90 east."""
    return (yaw_deg + 180.0) % 360.0 - 180.0


def turns_clockwise(from_deg: float, to_deg: float) -> bool:
    """Whether the shorter turn from ``from_deg`` to ``to_deg`` is clockwise (ties: clockwise)."""
    return (to_deg - from_deg) % 360.0 <= 180.0


def check_no_transit_poses(mission: Mission, fmt: str) -> None:
    """Refuse a mission whose camera must turn away in transit (privacy forbid mode) for a
    format that cannot command it, rather than write a file that would look at private zones."""
    stowed = any(math.isfinite(s.start_pitch_deg) for s in mission.sorties) or any(
        math.isfinite(i.transit_pitch_deg) for s in mission.sorties for i in s.items
    )
    if stowed:
        raise MissionError(
            f"{fmt} cannot turn the camera away between photos as privacy forbid mode requires: "
            "use the MAVLink formats (waypoints, plan) for this mission."
        )
