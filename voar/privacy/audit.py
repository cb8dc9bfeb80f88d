"""The privacy audit: which private surface points the camera sees, at each photo and in transit.

Every privacy sample (``voar.privacy.zones.PrivateSamples``: each surface point of a private
zone at the DSM's resolution) is tested under privacy's own rules, with the coverage kernels:

- range: from the camera out to where its ground sample distance reaches ``privacy.max_gsd_m``
  (0.05 m/px by default), whatever the survey's far limit, and from 1 cm;
- the image: inside the full frame at the pose's heading and pitch (roll 0);
- facing: the point's surface faces the camera within ``privacy.max_incidence_deg`` (90 by
  default: grazing views count);
- the exact line of sight over the DSM, walls included.

The flight is read from the mission (what the aircraft is told to fly): take-off, every
waypoint, return and landing.  Each straight piece is checked at its ends and at least once per
``privacy.transit_step_s`` of flight, with the pose the camera holds there: the previous
photo's pose, or the transit pose the mission sets after a photo (forbid mode), or before the
first photo the sortie's start pose (default: the first photo's).  Photos standing over a
private zone and flown distance over one are reported as overflight.

``stow_transit`` is forbid mode's answer for transit: after each photo the gimbal is pitched
to its upper limit (the horizon or above, where a camera sees least of the ground) and the
aircraft turns away from the nearest private point; the heading is then chosen among eight so
the whole hop to the next photo sees nothing.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt
import shapely
from scipy.spatial import cKDTree

from voar.errors import PrivacyError
from voar.kernels.scene import build_scene
from voar.kernels.visibility import camera_views
from voar.mission.model import with_photo_turns
from voar.privacy.zones import over_zones
from voar.route.flight import FlightModel

if TYPE_CHECKING:
    from voar.camera import Camera
    from voar.config import JobSpec, PrivacySpec
    from voar.kernels.scene import Scene
    from voar.mission.model import Mission
    from voar.privacy.zones import PrivateSamples, Zone
    from voar.site import Site

#: Headings tried for a stowed camera, relative to "away from the nearest private point".
STOW_HEADINGS_DEG = (0.0, 45.0, -45.0, 90.0, -90.0, 135.0, -135.0, 180.0)


@dataclass(frozen=True)
class Hop:
    """The flight from one photo (or take-off) to the next photo (or landing)."""

    sortie: int  # 1-based, as in the mission
    index: int  # 0 = take-off to the first photo
    after_photo: int  # camera index the hop starts at, -1 from take-off
    points: np.ndarray  # (k, 3) local polyline, the flown corners
    yaw_deg: float
    pitch_deg: float


#: Nearest range of a privacy view the scene may resolve, metres.
PRIVACY_NEAR_M = 0.01


@dataclass(frozen=True)
class Audit:
    """Result of ``audit_mission``; sample indices refer to ``samples``."""

    samples: Any  # PrivateSamples
    by_photo: dict  # camera index -> sorted sample indices seen
    by_hop: dict  # (sortie, hop index) -> sorted sample indices seen in transit
    transit_checks: int
    seen: np.ndarray  # (n,) bool
    nearest_m: np.ndarray  # (n,) the nearest range each sample was seen at (inf: never)
    pixel_per_m: float  # the camera's GSD per metre of range
    photos_over: tuple  # camera indices of photos standing over a private zone
    legs_over: dict  # (sortie, hop index) -> metres flown over a private zone

    @property
    def n_seen(self) -> int:
        return int(self.seen.sum())

    @property
    def sectors_touched(self) -> np.ndarray:
        return self.samples.sectors_of(self.seen)

    def summary(self) -> dict:
        seen = self.seen
        nearest = float(self.nearest_m[seen].min()) if seen.any() else None
        return {
            "samples": self.samples.n,
            "samples_seen": self.n_seen,
            "seen_by_photos": _distinct(self.by_photo.values()),
            "seen_in_transit": _distinct(self.by_hop.values()),
            "sectors": self.samples.n_sectors,
            "sectors_touched": int(self.sectors_touched.sum()),
            "photos_seeing": sum(1 for v in self.by_photo.values() if v.size),
            "legs_seeing": sum(1 for v in self.by_hop.values() if v.size),
            "nearest_view_m": nearest,
            "finest_gsd_m": None if nearest is None else nearest * self.pixel_per_m,
            "photos_over_zones": len(self.photos_over),
            "legs_over_zones": len(self.legs_over),
            "metres_over_zones": float(sum(self.legs_over.values())),
            "transit_checks": self.transit_checks,
            "per_photo": {int(k): [int(i) for i in v] for k, v in self.by_photo.items() if v.size},
            "per_leg": {f"{s}:{h}": [int(i) for i in v] for (s, h), v in self.by_hop.items() if v.size},
        }


def _distinct(groups: Iterable[np.ndarray]) -> int:
    groups = [g for g in groups if g.size]
    return int(np.unique(np.concatenate(groups)).size) if groups else 0


def privacy_far_m(camera: Camera, privacy_spec: PrivacySpec) -> float:
    """Where the camera's GSD reaches ``privacy.max_gsd_m``: beyond it a view is no intrusion."""
    return float(camera.distance_for_gsd_m(privacy_spec.max_gsd_m))


def privacy_scene(site: Site, camera: Camera, spec: JobSpec, samples: PrivateSamples) -> Scene:
    """A scene of the privacy samples alone, under privacy's rules (range from the GSD, any
    facing view within ``privacy.max_incidence_deg``), with the job's line of sight."""
    return build_scene(
        samples,
        site.terrain,
        camera,
        near_m=PRIVACY_NEAR_M,
        far_m=privacy_far_m(camera, spec.privacy),
        max_incidence_deg=spec.privacy.max_incidence_deg,
        sectors=spec.fitness.sectors,
        occlusion=spec.fitness.occlusion == "los",
        march_step=spec.fitness.march_step,
        surface=site.surface,
    )


def seen_samples(scene: Scene, pose: npt.ArrayLike) -> np.ndarray:
    """Sorted indices of the privacy samples a camera at ``pose`` sees."""
    return _seen(scene, pose)[0]


def _seen(scene: Scene, pose: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    if scene.n == 0:
        return np.zeros(0, np.int64), np.zeros(0)
    views = camera_views(scene, np.asarray(pose, dtype=np.float64))
    index = scene.order[views.index]
    order = np.argsort(index)
    return index[order], views.dist_m[order]


def mission_hops(site: Site, mission: Mission) -> list[Hop]:
    """Every hop of every sortie, as flown, with the camera pose the mission holds on it."""
    hops = []
    home = _local(site, mission.home_lon, mission.home_lat)
    ground = mission.home_ground_amsl_m
    start = np.array([[*home, ground], [*home, ground + mission.takeoff_rel_m]])
    for sortie in mission.sorties:
        photos = sortie.photos
        if not photos:
            continue
        yaw = sortie.start_yaw_deg if math.isfinite(sortie.start_yaw_deg) else photos[0].yaw_deg
        pitch = sortie.start_pitch_deg if math.isfinite(sortie.start_pitch_deg) else photos[0].pitch_deg
        points, after, index = [*start], -1, 0
        for item in sortie.items:
            xy = _local(site, item.lon, item.lat)
            points.append(np.array([*xy, item.alt_amsl_m]))
            if item.is_photo:
                hops.append(Hop(sortie.index, index, after, np.array(points), yaw, pitch))
                index += 1
                after = item.photo
                points = [points[-1]]
                yaw = item.transit_yaw_deg if math.isfinite(item.transit_yaw_deg) else item.yaw_deg
                pitch = item.transit_pitch_deg if math.isfinite(item.transit_pitch_deg) else item.pitch_deg
        points += [start[1], start[0]]
        hops.append(Hop(sortie.index, index, after, np.array(points), yaw, pitch))
    return hops


def transit_positions(points: np.ndarray, model: FlightModel, step_s: float) -> np.ndarray:
    """Positions along a polyline: every corner, and at least one per ``step_s`` of flight."""
    out = [points[:1]]
    for a, b in zip(points[:-1], points[1:]):
        t = float(model.straight_s(a[None], b[None])[0])
        n = max(1, math.ceil(t / step_s))
        f = (np.arange(1, n + 1) / n)[:, None]
        out.append(a + f * (b - a))
    return np.vstack(out)


def audit_mission(
    site: Site,
    camera: Camera,
    spec: JobSpec,
    mission: Mission,
    poses: npt.NDArray[np.float64],
    samples: PrivateSamples,
    zones: Sequence[Zone] = (),
    scene: Scene | None = None,
) -> Audit:
    """Audit every photo of ``poses`` and every hop of ``mission`` against the privacy ``samples``;
    ``zones`` (the job's) give the overflight figures; ``scene``, the samples' ``privacy_scene``
    if the caller holds it."""
    scene = scene if scene is not None else privacy_scene(site, camera, spec, samples)
    model = FlightModel.from_spec(spec.route, camera)
    nearest = np.full(samples.n, np.inf)
    by_photo = {}
    for i, pose in enumerate(poses):
        index, dist = _seen(scene, pose)
        np.minimum.at(nearest, index, dist)
        by_photo[i] = index
    by_hop, legs_over, checks = {}, {}, 0
    private = [z.local for z in zones if z.kind == "private"]
    for hop in mission_hops(site, mission):
        positions = transit_positions(hop.points, model, spec.privacy.transit_step_s)
        checks += len(positions)
        index, dist = _seen_along(scene, positions, hop.yaw_deg, hop.pitch_deg)
        np.minimum.at(nearest, index, dist)
        by_hop[(hop.sortie, hop.index)] = index
        over = _metres_over(hop.points, private)
        if over > 0.0:
            legs_over[(hop.sortie, hop.index)] = over
    photos_over = tuple(int(i) for i in np.flatnonzero(over_zones(zones, poses[:, 0], poses[:, 1]))) if len(poses) else ()
    return Audit(
        samples=samples,
        by_photo=by_photo,
        by_hop=by_hop,
        transit_checks=checks,
        seen=np.isfinite(nearest),
        nearest_m=nearest,
        pixel_per_m=camera.pixel_pitch_mm / camera.focal_mm,
        photos_over=photos_over,
        legs_over=legs_over,
    )


def _metres_over(points: np.ndarray, private: list) -> float:
    """Horizontal length of a polyline inside the private zones (their boundaries excluded)."""
    if not private or len(points) < 2:
        return 0.0
    line = shapely.LineString(points[:, :2])
    return float(sum(shapely.intersection(line, zone).length for zone in private))


def stow_transit(
    site: Site, camera: Camera, spec: JobSpec, mission: Mission, samples: PrivateSamples, scene: Scene | None = None
) -> Mission:
    """The mission with transit poses that see no privacy sample (forbid mode).

    Raises ``PrivacyError`` naming the hop when no stowed heading keeps the camera off every
    private point.  ``scene``: the samples' ``privacy_scene``, if the caller holds it.
    """
    scene = scene if scene is not None else privacy_scene(site, camera, spec, samples)
    model = FlightModel.from_spec(spec.route, camera)
    pitch = camera.gimbal_pitch_max_deg
    chosen = {}
    for hop in mission_hops(site, mission):
        positions = transit_positions(hop.points, model, spec.privacy.transit_step_s)
        away = _away_heading(positions, samples)
        for turn in STOW_HEADINGS_DEG:
            yaw = (away + turn) % 360.0
            if _seen_along(scene, positions, yaw, pitch)[0].size == 0:
                chosen[(hop.sortie, hop.index)] = yaw
                break
        else:
            raise PrivacyError(
                f"In sortie {hop.sortie}, the flight after {'take-off' if hop.after_photo < 0 else f'photo {hop.after_photo}'} "
                f"passes so close to a private zone that the camera sees it whichever way it turns: "
                "move route.home, or keep more distance between the AOI and the zone."
            )
    sorties = []
    for sortie in mission.sorties:
        items, index = [], 1
        for item in sortie.items:
            if item.is_photo:
                item = dataclasses.replace(item, transit_yaw_deg=chosen[(sortie.index, index)], transit_pitch_deg=pitch)
                index += 1
            items.append(item)
        start = chosen.get((sortie.index, 0), math.nan)
        stowed = dataclasses.replace(sortie, items=tuple(items), start_yaw_deg=start, start_pitch_deg=pitch)
        # Each photo now turns from the stowed heading before it.
        sorties.append(with_photo_turns(stowed, mission.takeoff_heading_deg, mission.settle_s, mission.yaw_rate_dps))
    return dataclasses.replace(mission, sorties=tuple(sorties))


def _seen_along(scene: Scene, positions: np.ndarray, yaw: float, pitch: float) -> tuple[np.ndarray, np.ndarray]:
    """(sorted sample indices, nearest range of each) seen from any of ``positions``."""
    found = [_seen(scene, (x, y, z, yaw, pitch)) for x, y, z in positions]
    if not found:
        return np.zeros(0, np.int64), np.zeros(0)
    index = np.concatenate([i for i, _ in found])
    dist = np.concatenate([d for _, d in found])
    unique, inverse = np.unique(index, return_inverse=True)
    nearest = np.full(unique.size, np.inf)
    np.minimum.at(nearest, inverse.ravel(), dist)
    return unique, nearest


def _away_heading(positions: npt.NDArray[np.float64], samples: PrivateSamples) -> float:
    """Heading (deg from north, clockwise) pointing from the nearest private point to the hop."""
    if samples.n == 0:
        return 0.0
    tree = cKDTree(samples.xyz[:, :2])
    d, s = tree.query(positions[:, :2])
    p = int(np.argmin(d))
    dx, dy = positions[p, :2] - samples.xyz[s[p], :2]
    return math.degrees(math.atan2(dx, dy)) % 360.0


def _local(site: Site, lon: float, lat: float) -> npt.NDArray[np.float64]:
    x, y = site.frame.to_local(np.asarray(lon, float), np.asarray(lat, float))
    return np.array([float(x), float(y)])
