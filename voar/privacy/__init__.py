"""Privacy (thesis ch. 6): private zones and regions of interest, the audit, forbid mode.

``privacy_setup`` turns a job's ``[privacy]`` into what the optimiser needs: the surface
samples' weight multipliers (reward maps; 0 inside private zones), the privacy samples (every
surface point of the private zones, ``zones.private_samples``) and, in penalty and forbid
mode, the weights and the privacy scene that make the optimiser's scene subtract for each one
seen under privacy's own rules (``audit``).  In ``"audit"`` mode the optimiser ignores them;
in ``"penalty"`` a seen sample subtracts ``privacy.penalty * zone weight`` times its share of
a sector's area (in units of an average surface sample's weight); in ``"forbid"`` a seen sample
costs more than the whole survey is worth, so any network that sees one ranks below every
network that sees none, and unless ``privacy.allow_overflight`` a photo standing over a zone
costs the same.  The champion is then repaired (``repair_photos``) if it still sees any.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt
import shapely

from voar.errors import PrivacyError
from voar.privacy.audit import Audit, audit_mission, privacy_scene, seen_samples, stow_transit
from voar.privacy.zones import PrivateSamples, Zone, load_zones, private_samples, sample_weights

if TYPE_CHECKING:
    from voar.camera import Camera
    from voar.config import Job, JobSpec
    from voar.mission.model import Mission
    from voar.site import Site

__all__ = [
    "Audit",
    "Privacy",
    "PrivateSamples",
    "Zone",
    "audit_mission",
    "privacy_setup",
    "repair_photos",
    "stow_transit",
]

#: Forbid mode: a seen privacy sample costs this many times the whole survey's positive weight.
FORBID_FACTOR = 10.0


@dataclass(frozen=True)
class ScenePrivacy:
    """Privacy samples appended to the optimiser's scene: positions, normals, (negative) weights."""

    xyz: np.ndarray
    normal: np.ndarray
    weight: np.ndarray


@dataclass(frozen=True)
class Privacy:
    mode: str
    zones: list
    samples: PrivateSamples
    #: Multipliers of the surface samples' weights, or None (no zones).
    weights: np.ndarray | None
    #: ``scene_for``'s privacy arguments (private, privacy, overflight); empty in audit mode.
    scene_args: dict
    spec: Any  # PrivacySpec
    #: The privacy samples' scene under privacy's rules (``audit.privacy_scene``), built once
    #: for the optimiser, the repair, the stowing and the audit; None without private zones.
    scene: Any = None

    @property
    def active(self) -> bool:
        return bool(self.zones)

    @property
    def keep_off(self) -> bool:
        """Whether photos and legs must keep off the private zones (forbid, no overflight)."""
        return self.mode == "forbid" and self.samples.n > 0 and not self.spec.allow_overflight

    def private_rings(self) -> tuple:
        """Private zones as closed (lon, lat) rings, for geofences and KML."""
        rings = []
        for zone in self.zones:
            if zone.kind != "private":
                continue
            parts = getattr(zone.lonlat, "geoms", [zone.lonlat])
            rings += [tuple((float(x), float(y)) for x, y in part.exterior.coords) for part in parts]
        return tuple(rings)

    def private_local(self) -> shapely.Geometry | None:
        """The union of the private zones in the site's frame (None without any)."""
        return _private_union(self.zones)


def _private_union(zones: Iterable[Zone]) -> shapely.Geometry | None:
    private = [z.local for z in zones if z.kind == "private"]
    return shapely.union_all(private) if private else None


def privacy_setup(job: Job, site: Site, camera: Camera) -> Privacy:
    spec = job.spec.privacy
    zones = load_zones(job, site)
    samples = private_samples(site, zones, spec.sector_m, job.spec.site.wall_slope_deg)
    weights = sample_weights(site, zones, spec.roi_sigma_m)
    scene = privacy_scene(site, camera, job.spec, samples) if samples.n else None
    scene_args = {}
    if samples.n and spec.mode != "audit":
        area = site.samples.area_m2
        base = area / area.mean() * (weights if weights is not None else 1.0)
        forbid = FORBID_FACTOR * float(base.sum()) + 1.0
        if spec.mode == "penalty":
            # A sector's worth of private surface costs privacy.penalty, however finely sampled.
            weight = -spec.penalty * samples.weight * samples.area_m2 / spec.sector_m**2
        else:
            weight = -forbid * samples.weight
        xyz, normal = samples.xyz, samples.normal
        overflight = None
        if spec.mode == "forbid" and not spec.allow_overflight:
            overflight = _private_union(zones)
            shapely.prepare(overflight)
            # The overflight sample: seen by every pose over a zone, it rules the pose out.
            xyz = np.vstack([xyz, xyz.mean(axis=0)])
            normal = np.vstack([normal, [0.0, 0.0, 1.0]])
            weight = np.append(weight, -forbid)
        scene_args = {
            "private": ScenePrivacy(xyz=xyz, normal=normal, weight=weight),
            "privacy": scene,
            "overflight": overflight,
        }
    return Privacy(mode=spec.mode, zones=zones, samples=samples, weights=weights, scene_args=scene_args, spec=spec, scene=scene)


def repair_photos(
    site: Site, camera: Camera, spec: JobSpec, poses: npt.NDArray[np.float64], privacy: Privacy
) -> tuple[npt.NDArray[np.float64], list[str]]:
    """Forbid mode: move every photo that sees a private point (or stands over a zone) to a
    nearby pose that does neither.

    Candidates, in order: lower (down to ``network.min_agl_m``, 5 m steps), turned (4 headings),
    pitched to nadir; then shifted away from the nearest seen point in steps of
    ``privacy.sector_m`` up to the privacy far limit.  Returns the poses and one note per
    repaired photo; ``PrivacyError`` naming a photo no candidate can clear.
    """
    samples = privacy.samples
    scene = privacy.scene
    keep_off = privacy.private_local() if privacy.keep_off else None

    def clear(pose: npt.NDArray[np.float64]) -> bool:
        if keep_off is not None and shapely.intersects_xy(keep_off, float(pose[0]), float(pose[1])):
            return False
        return seen_samples(scene, pose).size == 0

    poses = np.array(poses, dtype=float)
    notes = []
    lo = max(spec.network.pitch_min_deg, camera.gimbal_pitch_min_deg)
    for i, pose in enumerate(poses):
        if clear(pose):
            continue
        seen = seen_samples(scene, pose)
        if seen.size:
            nearest = samples.xyz[seen[np.argmin(np.linalg.norm(samples.xyz[seen, :2] - pose[:2], axis=1))]]
            why = f"{seen.size} private points in view"
        else:
            # Standing over a zone: move towards its nearest edge (away from the mirror image).
            assert keep_off is not None  # a pose sees nothing yet is not clear: it stands over a zone
            edge = shapely.shortest_line(shapely.Point(pose[:2]), keep_off.boundary).coords[1]
            nearest = 2.0 * pose[:3] - np.array([edge[0], edge[1], pose[2]])
            why = "over a private zone"
        for candidate in _candidates(site, spec, pose, nearest, lo, scene.far_m):
            if clear(candidate):
                poses[i] = candidate
                notes.append(f"photo {i} moved off a private zone ({why})")
                break
        else:
            raise PrivacyError(
                f"Photo {i} sees a private zone from every nearby pose tried: move the private zone's edge away from the AOI "
                'or use privacy.mode = "penalty".'
            )
    return poses, notes


def _candidates(
    site: Site,
    spec: JobSpec,
    pose: npt.NDArray[np.float64],
    private_xyz: npt.NDArray[np.float64],
    pitch_lo: float,
    far_m: float,
) -> Iterator[npt.NDArray[np.float64]]:
    x, y, z, yaw, pitch = pose
    ground = float(site.terrain.height_at(x, y))
    agl = z - ground
    heights = [agl] + [h for h in np.arange(agl - 5.0, spec.network.min_agl_m - 1e-9, -5.0)] + [spec.network.min_agl_m]
    pitches = [pitch, -90.0] if pitch_lo <= -90.0 else [pitch]
    for h in heights:
        for p in pitches:
            for turn in (0.0, 90.0, 180.0, 270.0):
                yield np.array([x, y, ground + h, (yaw + turn) % 360.0, p])
    away = np.array([x - private_xyz[0], y - private_xyz[1]])
    away /= max(np.linalg.norm(away), 1e-9)
    allowed = site.aoi_local.buffer(site.terrain.cell_m)
    for step in np.arange(spec.privacy.sector_m, far_m + spec.privacy.sector_m, spec.privacy.sector_m):
        nx, ny = x + step * away[0], y + step * away[1]
        if not shapely.contains_xy(allowed, nx, ny):
            break
        g = float(site.terrain.height_at(nx, ny))
        for p in pitches:
            yield np.array([nx, ny, g + max(agl, spec.network.min_agl_m), yaw, p])


def route_args(privacy: Privacy) -> dict:
    """``plan_route``'s privacy arguments: zones to fly around (forbid mode without overflight),
    or zones to cross only ``privacy.overflight_agl_m`` high."""
    zones = privacy.private_local()
    if zones is None:
        return {}
    if privacy.keep_off:
        return {"avoid": zones}
    if privacy.spec.overflight_agl_m is not None:
        return {"over": zones, "over_agl_m": privacy.spec.overflight_agl_m}
    return {}


def guard_mission(
    site: Site, camera: Camera, spec: JobSpec, mission: Mission, poses: npt.NDArray[np.float64], privacy: Privacy
) -> tuple[Mission, Audit | None]:
    """Privacy stage: the mission with its private zones (geofences), in forbid mode its camera
    stowed in transit, and its audit (None without private zones); forbid mode's promise is
    checked on what will be flown (``PrivacyError`` otherwise)."""
    import dataclasses

    mission = dataclasses.replace(mission, private_zones=privacy.private_rings())
    if not privacy.samples.n:
        return mission, None
    if privacy.mode == "forbid":
        mission = stow_transit(site, camera, spec, mission, privacy.samples, privacy.scene)
    audit = audit_mission(site, camera, spec, mission, poses, privacy.samples, privacy.zones, privacy.scene)
    if privacy.mode == "forbid":
        if audit.n_seen:
            raise PrivacyError(
                f'Forbid mode still sees {audit.n_seen} private points after repair: use privacy.mode = "penalty" or move the zone.'
            )
        if privacy.keep_off and (audit.photos_over or audit.legs_over):
            raise PrivacyError(
                f"Forbid mode would still fly over a private zone ({len(audit.photos_over)} photos, {len(audit.legs_over)} legs): "
                "set privacy.allow_overflight = true or move the zone."
            )
    return mission, audit
