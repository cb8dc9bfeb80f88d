"""Evaluate any camera network on a site: metrics plus per-sample and per-view arrays."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from voar.config import CameraSpec, FitnessSpec
from voar.errors import ConfigError
from voar.kernels import accuracy
from voar.kernels import reconstruction as rc
from voar.kernels.evaluator import Evaluator
from voar.kernels.scene import Scene, scene_for
from voar.kernels.visibility import CameraViews
from voar.site.samples import KIND_GROUND, KIND_ROOF, KIND_WALL

if TYPE_CHECKING:
    from voar.camera import Camera
    from voar.config import JobSpec
    from voar.privacy import Privacy
    from voar.site import Site


@dataclass(frozen=True)
class Evaluation:
    """A network's score and coverage, and where it falls short.

    Per-sample arrays are in the site's sample order (``site.samples``).

    Attributes
    ----------
    metrics : dict
        score, coverage, functional_coverage (area shares), the same by count, the same for
        wall samples, photos, mean views, median GSD.
    views : (n_samples,) int32
        Cameras seeing each sample.
    sectors_occupied : (n_samples,) int16
        Azimuth sectors holding at least one camera.
    best_gsd_m : (n_samples,) float64
        Finest ground sample distance of any view of the sample (NaN if unseen).
    view_camera, view_sample : (n_views,) int32
        Camera and sample of every (camera, sample) view.
    view_dist_m, view_gsd_m : (n_views,) float64
        Distance and GSD of each view (GSD on a plane facing the camera, thesis eq. 3.1).
    camera_views : (n_cam,) int32
        Samples seen by each camera.
    """

    metrics: dict
    views: np.ndarray
    sectors_occupied: np.ndarray
    best_gsd_m: np.ndarray
    view_camera: np.ndarray
    view_sample: np.ndarray
    view_dist_m: np.ndarray
    view_gsd_m: np.ndarray
    camera_views: np.ndarray


def check_poses(poses: npt.ArrayLike) -> np.ndarray:
    """(n_cam, 5) float64 or a ConfigError saying what is wrong."""
    arr = np.asarray(poses, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 5 or arr.shape[0] == 0:
        raise ConfigError(f"Camera poses must be a non-empty (n, 5) table of x, y, z, yaw_deg, pitch_deg; got shape {arr.shape}.")
    if not np.isfinite(arr).all():
        bad = int(np.nonzero(~np.isfinite(arr).all(axis=1))[0][0])
        raise ConfigError(f"Camera pose {bad} has a missing or non-numeric value: fill in x, y, z, yaw_deg and pitch_deg.")
    return np.ascontiguousarray(arr)


def evaluate(
    site: Site,
    camera: Camera,
    poses: npt.ArrayLike,
    fitness: FitnessSpec | None = None,
    optics: CameraSpec | None = None,
    scene: Scene | None = None,
) -> Evaluation:
    """Score a camera network on a site.

    Parameters
    ----------
    site : Site
    camera : Camera
    poses : (n_cam, 5) array of x, y, z (local m, absolute height), yaw_deg, pitch_deg
    fitness, optics : FitnessSpec, CameraSpec
        Job sections (defaults if omitted).
    scene : Scene, optional
        A scene already built for this site and camera (saves rebuilding it).
    """
    poses = check_poses(poses)
    fitness = fitness or FitnessSpec()
    optics = optics or CameraSpec()
    scene = scene or scene_for(site, camera, optics, fitness)
    evaluator = Evaluator(scene)
    state = evaluator.state(poses)
    per_camera = [evaluator.camera(p) for p in poses]
    n_views = np.array([c.n for c in per_camera], np.int32)
    view_camera = np.repeat(np.arange(len(poses), dtype=np.int32), n_views)
    scene_sample = np.concatenate([c.index for c in per_camera]) if per_camera else np.zeros(0, np.int32)
    dist = np.concatenate([c.dist_m for c in per_camera]) if per_camera else np.zeros(0)
    gsd = dist * scene.pixel_pitch_over_focal

    n = scene.n
    original = scene.order
    views = np.empty(n, np.int32)
    views[original] = state.views
    occupied = np.empty(n, np.int16)
    occupied[original] = state.occupied
    best = np.full(n, np.inf)
    np.minimum.at(best, original[scene_sample], gsd)
    best[~np.isfinite(best)] = np.nan
    # Privacy samples appended to the scene are not surface samples: count them apart.
    n_site = site.samples.n
    # (The overflight sample after them, if any, stands for a pose over a zone, not a point.)
    private_seen = int((views[n_site : n_site + (scene.privacy.n if scene.privacy is not None else 0)] >= 1).sum())
    surface_view = original[scene_sample] < n_site
    views, occupied, best = views[:n_site], occupied[:n_site], best[:n_site]

    metrics = evaluator.metrics(state)
    wall = site.samples.kind == KIND_WALL
    area = site.samples.area_m2
    if wall.any():
        metrics["wall_coverage"] = float(area[wall & (views >= 1)].sum() / area[wall].sum())
        metrics["wall_functional_coverage"] = float(area[wall & (views >= scene.min_views)].sum() / area[wall].sum())
    metrics["photos"] = int(len(poses))
    metrics["mean_views"] = float(views.mean())
    metrics["median_gsd_m"] = float(np.nanmedian(best)) if np.isfinite(best).any() else float("nan")
    for kind, name in ((KIND_GROUND, "ground"), (KIND_ROOF, "roof"), (KIND_WALL, "wall")):
        seen_of_kind = (site.samples.kind == kind) & np.isfinite(best)
        if seen_of_kind.any():
            metrics[f"{name}_median_gsd_m"] = float(np.median(best[seen_of_kind]))
    metrics["far_m"] = scene.far_m
    if n > n_site:
        metrics["private_points_seen"] = private_seen
    metrics.update(reconstruction_metrics(scene, poses, site, state.pairs if state.pairs is not None else per_camera))
    return Evaluation(
        metrics=metrics,
        views=views,
        sectors_occupied=occupied,
        best_gsd_m=best,
        view_camera=view_camera[surface_view],
        view_sample=original[scene_sample][surface_view].astype(np.int32),
        view_dist_m=dist[surface_view],
        view_gsd_m=gsd[surface_view],
        camera_views=np.bincount(view_camera[surface_view], minlength=len(poses)).astype(np.int32),
    )


def reconstruction_metrics(scene: Scene, poses: np.ndarray, site: Site, pairs: rc.PairState | Sequence[CameraViews] | None = None) -> dict:
    """What the reconstruction objective sees in a network, whatever objective planned it.

        ``pairs`` is the network's ``PairState`` if its scene scores the reconstruction objective,
        else the cameras' ``CameraViews`` (or None), from which it is built without computing
        their visibility again.  ``reconstructability`` (and ``wall_``): area-weighted mean over
        the surface of a sample's credit ``sample_value(h)``, h its pairs' triangulation credit
    (``ground_``, ``roof_`` and ``wall_`` over the samples of that class);
        ``photos_with_partner`` and ``photos_with_two_partners``: shares of photos with stereo
        partners; ``sky_share``: mean share of an image that sees nothing of the site;
        ``overlap_rotation_deg``: median in-plane rotation between photos sharing at least
        ``PARTNER_OVERLAP`` of their samples.
    """
    if not isinstance(pairs, rc.PairState):
        pairs = _pair_state(scene, poses, pairs)
    credit = rc.sample_values(pairs.pair_q)
    n_site = site.samples.n
    per_sample = np.empty(scene.n)
    per_sample[scene.order] = credit
    per_sample = per_sample[:n_site]
    area = site.samples.area_m2
    out = {"reconstructability": float((per_sample * area).sum() / area.sum()) if area.sum() else 0.0}
    # Per surface class, as the objective weighs it: the share a model is predicted to hold.
    for kind, name in ((KIND_GROUND, "ground"), (KIND_ROOF, "roof"), (KIND_WALL, "wall")):
        of_kind = site.samples.kind == kind
        if of_kind.any() and area[of_kind].sum() > 0:
            out[f"{name}_reconstructability"] = float((per_sample[of_kind] * area[of_kind]).sum() / area[of_kind].sum())
    out.update(_predicted_error_metrics(scene, site, pairs))
    active = np.flatnonzero(pairs.active)
    partners = pairs.partners()[active]
    out["photos_with_partner"] = float((partners >= 1).mean()) if active.size else 0.0
    out["photos_with_two_partners"] = float((partners >= 2).mean()) if active.size else 0.0
    out["sky_share"] = float(pairs.sky[active].sum() / (rc.SKY_RAYS**2 * active.size)) if active.size else 0.0
    rotations = rc.overlap_rotations(pairs.active, pairs.shared, pairs.n_views, pairs.cam_axes)
    out["overlap_rotation_deg"] = float(np.median(rotations)) if rotations.size else float("nan")
    return out


def predicted_errors(scene: Scene, site: Site, pairs: rc.PairState) -> npt.NDArray[np.float64]:
    """(n_samples,) each site sample's predicted error (m) along its normal, from the stereo
    pairs multi-view stereo would match for it (``voar.kernels.accuracy``); inf where none."""
    slots = pairs.slots
    views = (slots >= 0).sum(axis=1).astype(np.int32)
    partners = accuracy.reference_partners(pairs.active, pairs.shared, pairs.n_views, pairs.depth, pairs.cam_pos, pairs.cam_axes)
    errors = accuracy.reference_errors(
        views, slots, partners, pairs.cam_pos, scene.xyz, scene.normal, scene.pixel_pitch_over_focal, accuracy.SIGMA_PX
    )
    per_sample = np.empty(scene.n)
    per_sample[scene.order] = errors
    return per_sample[: site.samples.n]


def _predicted_error_metrics(scene: Scene, site: Site, pairs: rc.PairState) -> dict:
    """Median and RMS of the predicted error over the samples with a pair, per surface class
    and over all; the share of each class without one."""
    errors = predicted_errors(scene, site, pairs)
    out = {}
    classes = ((None, ""), (KIND_GROUND, "ground_"), (KIND_ROOF, "roof_"), (KIND_WALL, "wall_"))
    for kind, prefix in classes:
        of_kind = np.ones(errors.shape[0], bool) if kind is None else site.samples.kind == kind
        if not of_kind.any():
            continue
        paired = errors[of_kind][np.isfinite(errors[of_kind])]
        out[f"{prefix}unpaired_share"] = float(1.0 - paired.size / of_kind.sum())
        if paired.size:
            out[f"{prefix}predicted_error_m"] = float(np.median(paired))
            out[f"{prefix}predicted_rmse_m"] = float(np.sqrt(np.mean(paired**2)))
    return out


def _pair_state(scene: Scene, poses: np.ndarray, per_camera: Sequence[CameraViews] | None = None) -> rc.PairState:
    """The reconstruction objective's counts of a network scored under another objective."""
    if per_camera is None:
        per_camera = Evaluator(scene).cameras(poses)
    pairs = rc.PairState(scene.n, len(poses) + rc.PairState.SLOT_STEP)
    views = np.zeros(scene.n, np.int32)
    for pose, cam in zip(poses, per_camera):
        cam = dataclasses.replace(cam, sky=rc.camera_sky(scene, pose))
        pairs.add(pose.tobytes(), pose, cam, views, scene)
        views[cam.index] += 1
    return pairs


@dataclass(frozen=True)
class Plan:
    """The network a run flies: its poses (no exact repeats, repaired in forbid mode), the
    repairs made, its evaluation, and the first generation's best for comparison."""

    poses: np.ndarray
    repairs: list
    evaluation: Evaluation
    first_poses: np.ndarray
    first_evaluation: Evaluation


def evaluate_plan(
    site: Site,
    camera: Camera,
    scene: Scene,
    spec: JobSpec,
    poses: np.ndarray,
    first_poses: np.ndarray,
    privacy: Privacy,
    say: Callable[[str], object] | None = None,
) -> Plan:
    """Repair and evaluate stage: drop exact repeats, move photos off private views in forbid
    mode (``voar.privacy.repair_photos``), and score the network and the search's start."""
    from voar.poses import distinct_poses
    from voar.privacy import repair_photos

    poses, repeated = distinct_poses(poses)
    if repeated and say is not None:
        say(f"{repeated} photos repeated another photo's pose exactly and were left out")
    repairs: list[str] = []
    if privacy.mode == "forbid" and privacy.samples.n:
        poses, repairs = repair_photos(site, camera, spec, poses, privacy)
    return Plan(
        poses=poses,
        repairs=repairs,
        evaluation=evaluate(site, camera, poses, spec.fitness, spec.camera, scene=scene),
        first_poses=first_poses,
        first_evaluation=evaluate(site, camera, first_poses, spec.fitness, spec.camera, scene=scene),
    )
