"""The privacy audit: which private sectors the camera sees, at each photo and in transit.

A sector is violated when its centre is visible under the coverage kernels' own rules (range,
frustum, incidence, exact line of sight over the DSM) from any photo pose or from any point of
the flight between photos.  The flight is read from the mission (what the aircraft is told to
fly): take-off, every waypoint, return and landing.  Each straight piece is checked at its ends
and at least once per ``privacy.transit_step_s`` of flight, with the pose the camera holds there:
the previous photo's pose, or the transit pose the mission sets after a photo (forbid mode), or
before the first photo the sortie's start pose (default: the first photo's).

``stow_transit`` is forbid mode's answer for transit: after each photo the gimbal is pitched
to its upper limit (the horizon or above, where a camera sees least of the ground) and the
aircraft turns away from the nearest private sector; the heading is then chosen among eight so
the whole hop to the next photo sees nothing.  Routing around zones or changing altitude would
change the flight time the route was optimised for; turning the camera costs nothing.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from voar.errors import PrivacyError
from voar.kernels.scene import build_scene
from voar.kernels.visibility import camera_views
from voar.mission.model import with_photo_turns
from voar.route.flight import FlightModel

#: Headings tried for a stowed camera, relative to "away from the nearest private sector".
STOW_HEADINGS_DEG = (0.0, 45.0, -45.0, 90.0, -90.0, 135.0, -135.0, 180.0)


@dataclass(frozen=True)
class _NoSurface:
    xyz: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    normal: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    area_m2: np.ndarray = field(default_factory=lambda: np.zeros(0))


@dataclass(frozen=True)
class Hop:
    """The flight from one photo (or take-off) to the next photo (or landing)."""

    sortie: int  # 1-based, as in the mission
    index: int  # 0 = take-off to the first photo
    after_photo: int  # camera index the hop starts at, -1 from take-off
    points: np.ndarray  # (k, 3) local polyline, the flown corners
    yaw_deg: float
    pitch_deg: float


@dataclass(frozen=True)
class Audit:
    """Result of ``audit_mission``; sector indices refer to ``sectors``."""

    sectors: object  # PrivateSectors
    by_photo: dict  # camera index -> sorted sector indices seen
    by_hop: dict  # (sortie, hop index) -> sorted sector indices seen in transit
    transit_checks: int
    violated: np.ndarray  # (n_sectors,) bool

    @property
    def n_violated(self) -> int:
        return int(self.violated.sum())

    def summary(self) -> dict:
        return {
            "sectors": self.sectors.n,
            "violated": self.n_violated,
            "violated_by_photos": _distinct(self.by_photo.values()),
            "violated_in_transit": _distinct(self.by_hop.values()),
            "photos_violating": sum(1 for v in self.by_photo.values() if v.size),
            "legs_violating": sum(1 for v in self.by_hop.values() if v.size),
            "transit_checks": self.transit_checks,
            "per_photo": {int(k): [int(i) for i in v] for k, v in self.by_photo.items() if v.size},
            "per_leg": {f"{s}:{h}": [int(i) for i in v] for (s, h), v in self.by_hop.items() if v.size},
        }


def _distinct(groups) -> int:
    groups = [g for g in groups if g.size]
    return int(np.unique(np.concatenate(groups)).size) if groups else 0


def privacy_scene(site, camera, spec, sectors):
    """A scene holding only the privacy sectors, with the job's visibility settings."""
    return build_scene(
        _NoSurface(),
        site.terrain,
        camera,
        near_m=spec.camera.near_m,
        far_m=spec.camera.far_m,
        target_gsd_m=spec.camera.target_gsd_m,
        max_incidence_deg=spec.fitness.max_incidence_deg,
        sectors=spec.fitness.sectors,
        occlusion=spec.fitness.occlusion == "los",
        march_step=spec.fitness.march_step,
        private=dataclasses.replace(sectors, weight=-np.ones(sectors.n)),
        surface=site.surface,
    )


def seen_sectors(scene, pose) -> np.ndarray:
    """Sorted indices of the privacy sectors a camera at ``pose`` sees."""
    if scene.n == 0:
        return np.zeros(0, np.int64)
    views = camera_views(scene, np.asarray(pose, dtype=np.float64))
    return np.sort(scene.order[views.index] - scene.n_surface)


def mission_hops(site, mission) -> list[Hop]:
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


def audit_mission(site, camera, spec, mission, poses: np.ndarray, sectors) -> Audit:
    """Audit every photo of ``poses`` and every hop of ``mission`` against ``sectors``."""
    scene = privacy_scene(site, camera, spec, sectors)
    model = FlightModel.from_spec(spec.route)
    by_photo = {i: seen_sectors(scene, p) for i, p in enumerate(poses)}
    by_hop, checks = {}, 0
    for hop in mission_hops(site, mission):
        positions = transit_positions(hop.points, model, spec.privacy.transit_step_s)
        checks += len(positions)
        by_hop[(hop.sortie, hop.index)] = _seen_along(scene, positions, hop.yaw_deg, hop.pitch_deg)
    violated = np.zeros(sectors.n, bool)
    for seen in [*by_photo.values(), *by_hop.values()]:
        violated[seen] = True
    return Audit(sectors=sectors, by_photo=by_photo, by_hop=by_hop, transit_checks=checks, violated=violated)


def stow_transit(site, camera, spec, mission, sectors):
    """The mission with transit poses that see no private sector (forbid mode).

    Raises ``PrivacyError`` naming the hop when no stowed heading keeps the camera off every
    sector.
    """
    scene = privacy_scene(site, camera, spec, sectors)
    model = FlightModel.from_spec(spec.route)
    pitch = camera.gimbal_pitch_max_deg
    chosen = {}
    for hop in mission_hops(site, mission):
        positions = transit_positions(hop.points, model, spec.privacy.transit_step_s)
        away = _away_heading(positions, sectors)
        for turn in STOW_HEADINGS_DEG:
            yaw = (away + turn) % 360.0
            if _seen_along(scene, positions, yaw, pitch).size == 0:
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


def _seen_along(scene, positions: np.ndarray, yaw: float, pitch: float) -> np.ndarray:
    seen = [seen_sectors(scene, (x, y, z, yaw, pitch)) for x, y, z in positions]
    return np.unique(np.concatenate(seen)) if seen else np.zeros(0, np.int64)


def _away_heading(positions: np.ndarray, sectors) -> float:
    """Heading (deg from north, clockwise) pointing from the nearest private sector to the hop."""
    if sectors.n == 0:
        return 0.0
    d = np.linalg.norm(positions[:, None, :2] - sectors.xyz[None, :, :2], axis=2)
    p, s = np.unravel_index(np.argmin(d), d.shape)
    dx, dy = positions[p, :2] - sectors.xyz[s, :2]
    return math.degrees(math.atan2(dx, dy)) % 360.0


def _local(site, lon, lat) -> np.ndarray:
    x, y = site.frame.to_local(np.asarray(lon, float), np.asarray(lat, float))
    return np.array([float(x), float(y)])
