"""The kernels' visibility verdicts checked against ray casting on the true scene.

For every surface sample the true point is the nearest point of the true surface facing the
same way (an up-facing face for ground and roofs, a wall face on the sample's side for walls);
its true normal is that face's.  A (camera, sample) pair is then *truly visible* under the kernels' own rules applied
to the truth: range within [near, far], inside the frustum, incidence within the limit on
the true normal, and nothing of the true scene between the camera and the true point.

Samples farther than ``reach_m`` from every true face (phantoms of the DSM) are counted
apart and left out.  Pairs are counted where either side could see the sample: inside the camera's range and
frustum by the truth, or seen by the kernels.  Agreement is the share of those pairs on
which the verdicts match; the rest are *false visible* (the kernels count a view the camera
does not get) or *false hidden*.  Classes: ground, roof, straight wall (within
``STRAIGHT_DEG`` of a grid axis, by both the sample's and the true normal) and oblique wall.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from voar.kernels.visibility import camera_views
from voar.simulate.render import RayCaster
from voar.simulate.scene import CLASS_WALL
from voar.site.samples import KIND_ROOF, KIND_WALL

if TYPE_CHECKING:
    from voar.kernels.scene import Scene
    from voar.simulate.scene import TrueScene
    from voar.site.samples import SurfaceSamples

__all__ = ["CLASSES", "true_points", "visibility_agreement"]

CLASSES = ("ground", "roof", "straight wall", "oblique wall")
STRAIGHT_DEG = 10.0


def true_points(
    scene: TrueScene, xyz: npt.ArrayLike, normal: npt.ArrayLike, reach_m: float
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64], npt.NDArray[np.bool_]]:
    """The nearest point of the true surface that faces the same way as each sample.

    A sample claims a piece of surface facing along its normal, so its true point is sought
    among the true faces that could be that piece: faces turned up (``FACING_UP_MIN_Z``) for
    a ground or roof sample, and for a wall sample the vertical wall faces within 34-45
    degrees of its normal (one of ``WALL_SECTORS`` azimuth sectors, widened by half a sector
    plus ``WALL_LEEWAY_DEG``), which keeps a sample on the near side of a thin wall or a ring
    and on its own side of a corner.  The structure-tensor normals are within 8 degrees of
    the wall's on nine in ten crossings, so the leeway loses no true face; with 8 sectors and
    45 degrees a sample beside a corner could take the other wall's face, 88 degrees off.

    Only faces of the measured classes are candidates: an occluder (a tree's crown, which the
    DSM holds as a roof with walls round it) is no surface the survey is judged on, so the
    samples the DSM puts on it find nothing within reach.

    Returns (points (n, 3), face (n,), ok (n,) bool): ``ok`` is False for a sample farther
    than ``reach_m`` from any such face (a phantom of the DSM, e.g. a thin wall's top spread
    over a whole cell, or a tree's crown); such samples are counted apart and left out.
    """
    from voar.simulate.measure import closest_point_on_triangles, point_to_mesh

    xyz = np.asarray(xyz, np.float64)
    normal = np.asarray(normal, np.float64)
    n = xyz.shape[0]
    face = np.zeros(n, np.int64)
    dist = np.full(n, np.inf)
    fn = scene.face_normals()
    measured = scene.measured()
    for rows, faces in _facing_groups(normal, fn, scene.face_class == CLASS_WALL):
        faces = faces[measured[faces]]
        if rows.size == 0 or faces.size == 0:
            continue
        sub = dataclasses.replace(scene, faces=scene.faces[faces], face_class=scene.face_class[faces], in_aoi=scene.in_aoi[faces])
        d, _, f = point_to_mesh(sub, xyz[rows])
        dist[rows] = d
        face[rows] = faces[f]
    tri = scene.vertices[scene.faces[face]]
    points = closest_point_on_triangles(xyz, tri[:, 0], tri[:, 1], tri[:, 2])
    return points, face, dist <= reach_m


FACING_UP_MIN_Z = 0.5
WALL_SECTORS = 16
WALL_LEEWAY_DEG = 33.75


def _facing_groups(
    sample_normal: npt.NDArray[np.float64], face_normal: npt.NDArray[np.float64], is_wall: npt.NDArray[np.bool_]
) -> Iterator[tuple[npt.NDArray[np.intp], npt.NDArray[np.intp]]]:
    """(sample rows, candidate faces) pairs: up-facing samples, then one per wall sector."""
    up = sample_normal[:, 2] >= FACING_UP_MIN_Z
    yield np.nonzero(up)[0], np.nonzero(face_normal[:, 2] >= FACING_UP_MIN_Z)[0]
    az = np.arctan2(sample_normal[:, 0], sample_normal[:, 1])
    sector = np.floor((az + math.pi) / (2 * math.pi) * WALL_SECTORS).astype(np.intp) % WALL_SECTORS
    vertical = is_wall & (np.abs(face_normal[:, 2]) < FACING_UP_MIN_Z)
    half_width = math.pi / WALL_SECTORS + math.radians(WALL_LEEWAY_DEG)
    for k in range(WALL_SECTORS):
        centre = -math.pi + (k + 0.5) * 2 * math.pi / WALL_SECTORS
        towards = face_normal[:, 0] * math.sin(centre) + face_normal[:, 1] * math.cos(centre)
        horiz = np.hypot(face_normal[:, 0], face_normal[:, 1])
        faces = np.nonzero(vertical & (towards >= math.cos(half_width) * horiz))[0]
        yield np.nonzero(~up & (sector == k))[0], faces


def sample_classes(kind: np.ndarray, sample_normal: np.ndarray, true_normal: np.ndarray) -> np.ndarray:
    """(n,) index into ``CLASSES``: ground/roof by the sample's kind, walls split by orientation."""
    out = np.where(kind == KIND_ROOF, 1, 0)
    wall = kind == KIND_WALL
    straight = _axis_aligned(sample_normal) & _axis_aligned(true_normal)
    out = np.where(wall & straight, 2, out)
    out = np.where(wall & ~straight, 3, out)
    return out


def _axis_aligned(normal: np.ndarray) -> np.ndarray:
    h = np.hypot(normal[:, 0], normal[:, 1])
    off = np.degrees(
        np.arctan2(np.minimum(np.abs(normal[:, 0]), np.abs(normal[:, 1])), np.maximum(np.abs(normal[:, 0]), np.abs(normal[:, 1])))
    )
    return (h > 0.5) & (off <= STRAIGHT_DEG)


def visibility_agreement(
    kernel_scene: Scene, caster: RayCaster, samples: SurfaceSamples, poses: np.ndarray, reach_m: float
) -> dict[str, Any]:
    """Compare the kernels' seen/unseen verdicts with the truth for every camera and sample.

    Parameters
    ----------
    kernel_scene : voar.kernels.scene.Scene
        The job's scene (samples, DSM and camera constants the optimiser used).
    caster : RayCaster
        Over the true scene.
    samples : voar.site.samples.SurfaceSamples
        The site's samples (original order).
    poses : (n_cam, 5) float64
        The network.
    reach_m : float
        How far from a sample its true point may lie (the DSM cell size is right).

    Returns
    -------
    dict
        ``by_class`` {class: {pairs, agreement, false_visible, false_hidden}}, the same
        ``overall``, and ``unmatched_samples`` (samples with no true surface within reach).
    """
    sc = kernel_scene
    n = samples.n
    tp, tface, ok = true_points(caster.scene, samples.xyz, samples.normal, reach_m)
    tnormal = caster.scene.face_normals()[np.maximum(tface, 0)]
    cls = sample_classes(samples.kind, samples.normal, tnormal)
    counts = np.zeros((len(CLASSES), 4), np.int64)  # pairs, agree, false visible, false hidden
    near, far = sc.near_m, sc.far_m
    tan_h, tan_v = sc.tan_half_h, sc.tan_half_v
    cos_inc = sc.cos_max_incidence
    from voar.kernels.reference import camera_axes

    for pose in np.asarray(poses, dtype=np.float64):
        seen = np.zeros(n, bool)
        views = camera_views(sc, pose)
        orig = sc.order[views.index]
        seen[orig[orig < n]] = True
        f, r, u = camera_axes(float(pose[3]), float(pose[4]))
        d = tp - pose[:3]
        dist = np.linalg.norm(d, axis=1)
        depth = d @ f
        in_view = ok & (dist >= near) & (dist <= far) & (depth > 0)
        in_view &= (np.abs(d @ r) <= depth * tan_h) & (np.abs(d @ u) <= depth * tan_v)
        cand = in_view | seen
        idx = np.nonzero(cand)[0]
        truth = np.zeros(idx.size, bool)
        live = in_view[idx]
        li = idx[live]
        if li.size:
            facing = np.einsum("ij,ij->i", tnormal[li], -d[li]) >= cos_inc * dist[li]
            # Aim a centimetre off the face, so a point on an edge is not hidden by its neighbour.
            target = tp[li] + 0.01 * tnormal[li]
            to = target - pose[:3]
            reach = np.linalg.norm(to, axis=1)
            hit, _ = caster.cast(pose[:3], to / reach[:, None])
            clear = hit >= reach - (0.01 + 1e-4 * reach)
            truth[live] = facing & clear
        kern = seen[idx]
        c = cls[idx]
        np.add.at(counts[:, 0], c, 1)
        np.add.at(counts[:, 1], c, (kern == truth).astype(np.int64))
        np.add.at(counts[:, 2], c, (kern & ~truth).astype(np.int64))
        np.add.at(counts[:, 3], c, (~kern & truth).astype(np.int64))
    by_class = {name: _rates(counts[k]) for k, name in enumerate(CLASSES)}
    return {
        "by_class": by_class,
        "overall": _rates(counts.sum(axis=0)),
        "walls": _rates(counts[2:].sum(axis=0)),
        "unmatched_samples": int((~ok).sum()),
        "samples": int(n),
        "samples_by_class": {name: int((cls == k).sum()) for k, name in enumerate(CLASSES)},
    }


def _rates(row: npt.NDArray[np.int64]) -> dict[str, Any]:
    pairs, agree, fv, fh = (int(v) for v in row)
    if pairs == 0:
        return {"pairs": 0, "agreement": None, "false_visible": None, "false_hidden": None}
    return {"pairs": pairs, "agreement": agree / pairs, "false_visible": fv / pairs, "false_hidden": fh / pairs}


def reach_for(cell_m: float) -> float:
    """Search span for true points: a DSM cell and a half covers a step placed anywhere in it."""
    return 1.5 * float(cell_m) + 0.05 * math.sqrt(float(cell_m))
