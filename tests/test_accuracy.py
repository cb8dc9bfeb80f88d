"""Predicted depth error against hand-worked pairs: the normal case (and the textbook
Z GSD sigma / B it reduces to), a short baseline, a convergent pair on a wall; the partners a
reference photo is matched with, and a sample's error over its references."""

from __future__ import annotations

import math

import numpy as np
import pytest

from voar.kernels.accuracy import INCIDENCE_FLOOR, pair_error, reference_errors, reference_partners

IFOV = 1.0e-3  # rad per pixel
SIGMA = 0.5  # px
UP = (0.0, 0.0, 1.0)


def test_the_normal_case_is_the_photogrammetric_form():
    z, base = 40.0, 16.0
    a, b = np.array([-base / 2, 0.0, z]), np.array([base / 2, 0.0, z])
    e = pair_error(0.0, 0.0, 0.0, *UP, a, b, IFOV, SIGMA)
    # By hand: both rays 41.23 m long, parallax 2 atan(8 / 40), the bisector on the normal,
    # each view at incidence atan(8 / 40).
    d = math.hypot(z, base / 2)
    alpha = 2.0 * math.atan((base / 2) / z)
    assert e == pytest.approx(SIGMA * IFOV * d / math.sin(alpha) / (z / d), rel=1e-12)
    # The textbook sigma_Z = Z GSD sigma / B, GSD = Z IFOV, to first order in B / Z.
    assert e == pytest.approx(z * (z * IFOV) * SIGMA / base, rel=0.15)


def test_a_short_baseline_predicts_a_larger_error():
    a = np.array([0.0, 0.0, 40.0])
    errors = [pair_error(0.0, 0.0, 0.0, *UP, a, np.array([base, 0.0, 40.0]), IFOV, SIGMA) for base in (32.0, 16.0, 4.0, 1.0)]
    assert errors == sorted(errors)
    # About 1 / B: a sixteenth of the baseline, some sixteen times the error (a little less,
    # as the farther camera of the longer pair also sees the point more obliquely).
    assert 12.0 < errors[-1] / errors[1] < 16.0


def test_a_convergent_pair_on_a_wall_measures_along_the_wall_normal():
    # A wall facing +x; two cameras 20 m out at +-45 degrees about its normal.
    normal = (1.0, 0.0, 0.0)
    r = 20.0
    a = np.array([r * math.cos(math.pi / 4), r * math.sin(math.pi / 4), 0.0])
    b = np.array([r * math.cos(math.pi / 4), -r * math.sin(math.pi / 4), 0.0])
    e = pair_error(0.0, 0.0, 0.0, *normal, a, b, IFOV, SIGMA)
    # Parallax 90 degrees, bisector on the normal, both views at 45 degrees' incidence:
    # sigma ifov r / sin(90) / cos(45).
    assert e == pytest.approx(SIGMA * IFOV * r / math.cos(math.pi / 4), rel=1e-12)
    # Measured along a normal the views graze (bisector along the surface), the lateral error
    # remains, divided by the incidence floor.
    side = pair_error(0.0, 0.0, 0.0, 0.0, 0.0, 1.0, a, b, IFOV, SIGMA)
    assert side == pytest.approx(SIGMA * IFOV * r / INCIDENCE_FLOOR, rel=1e-12)
    grazing_a, grazing_b = np.array([20.0, 19.0, 0.0]), np.array([20.0, 21.0, 0.0])
    grazing = pair_error(0.0, 0.0, 0.0, 0.0, 1.0, 0.0, grazing_a, grazing_b, IFOV, SIGMA)
    assert grazing > 10 * e


def _nadir_axes(n):
    from voar.kernels.reference import camera_axes

    return np.tile(camera_axes(0.0, -90.0).ravel(), (n, 1))


def test_a_reference_takes_the_overlapping_partners_nearest_the_preferred_baseline():
    # Five nadir photos 40 m up on a line: baselines 8 m (0.2 of the depth), 0.5 m (too short
    # for the stereo step), 30 m and 16 m; the last shares too little of photo 0's view.
    cams = np.array([[0.0, 0.0, 40.0], [8.0, 0.0, 40.0], [0.5, 0.0, 40.0], [30.0, 0.0, 40.0], [16.0, 0.0, 40.0]])
    n_views = np.full(5, 100, np.int64)
    shared = np.full((5, 5), 80, np.int32)
    shared[0, 4] = shared[4, 0] = 20
    partners = reference_partners(np.ones(5, np.bool_), shared, n_views, np.full(5, 40.0), cams, _nadir_axes(5))
    # By hand for photo 0: photo 1 ranks 0.8 (1 - |0.2 - 0.2|), photo 3 0.8 (1 - |0.75 - 0.2|) = 0.36.
    assert partners[0].tolist() == [1, 3]
    # Photo 1's candidates: 0 and 4 at 8 m (0.8 each), 2 at 7.5 m, 3 at 22 m: the two at 0.2 first.
    assert set(partners[1].tolist()) == {0, 4}
    alone = reference_partners(np.array([True, False, False, False, False]), shared, n_views, np.full(5, 40.0), cams, _nadir_axes(5))
    assert alone[0].tolist() == [-1, -1]


def test_a_samples_error_is_the_rms_over_its_references_of_their_two_pairs():
    cams = np.array([[-8.0, 0.0, 40.0], [0.0, 0.0, 40.0], [8.0, 0.0, 40.0], [30.0, 0.0, 40.0]])
    partners = np.array([[1, 2], [0, 2], [1, 0], [2, -1]])
    xyz = np.zeros((3, 3))
    normal = np.tile(UP, (3, 1))
    # Sample 0 seen by all four; sample 1 by 0 and 1 only (no reference sees both partners);
    # sample 2 by 0, 1 and 2.
    slots = np.array([[0, 1, 2, 3], [0, 1, -1, -1], [2, 1, 0, -1]], np.int16)
    views = np.array([4, 2, 3], np.int32)
    errors = reference_errors(views, slots, partners, cams, xyz, normal, IFOV, SIGMA)

    def pair(x, y):
        return pair_error(0.0, 0.0, 0.0, *UP, cams[x], cams[y], IFOV, SIGMA)

    # Each reference keeps the mean of its two pairs' depths: error sqrt(e1^2 + e2^2) / 2.
    refs = [(pair(0, 1) ** 2 + pair(0, 2) ** 2) / 4, (pair(1, 0) ** 2 + pair(1, 2) ** 2) / 4, (pair(2, 1) ** 2 + pair(2, 0) ** 2) / 4]
    assert errors[0] == pytest.approx(math.sqrt(sum(refs) / 3), rel=1e-12)  # photo 3 has one partner
    assert math.isinf(errors[1])
    assert errors[2] == pytest.approx(errors[0], rel=1e-12)
    # A network of near-duplicates predicts worse than one of 0.2-baseline neighbours, although
    # both hold the same widest pair.
    close = np.array([[-8.0, 0.0, 40.0], [-7.0, 0.0, 40.0], [8.0, 0.0, 40.0], [7.0, 0.0, 40.0]])
    near = reference_errors(
        np.array([4], np.int32), slots[:1], np.array([[1, 3], [0, 2], [3, 1], [2, 0]]), close, xyz[:1], normal[:1], IFOV, SIGMA
    )
    assert near[0] > 2.0 * errors[0]


def test_a_networks_predicted_errors_follow_its_cameras_views():
    """The evaluation's per-sample errors against a plain loop over each sample's cameras."""
    from tests.test_kernels import random_poses
    from tests.test_reconstruction import _scene
    from voar.evaluate import predicted_errors
    from voar.kernels.accuracy import SIGMA_PX
    from voar.kernels.evaluator import Evaluator
    from voar.kernels.reconstruction import STEREO_AXES_DEG, STEREO_BEST_BASE_DEPTH, stereo_from

    scene, terrain = _scene(2)
    rng = np.random.default_rng(2)
    poses = random_poses(rng, terrain, 12)
    poses[:6, 4] = -90.0
    state = Evaluator(scene).state(poses)
    p = state.pairs

    class _Site:  # as many site samples as the scene has: no privacy samples here
        class samples:
            n = scene.n

    got = predicted_errors(scene, _Site, p)
    handles = [h for hs in p.handles.values() for h in hs]
    partners = {}
    for a in handles:
        ranked = []
        for b in handles:
            axes_ok = p.cam_axes[a, :3] @ p.cam_axes[b, :3] >= math.cos(math.radians(STEREO_AXES_DEG))
            if (
                b != a
                and p.shared[a, b] > 0
                and axes_ok
                and stereo_from(p.cam_pos[a], p.cam_axes[a], p.n_views[a], p.depth[a], p.cam_pos[b], p.shared[a, b])
            ):
                ratio = np.linalg.norm(p.cam_pos[b] - p.cam_pos[a]) / p.depth[a]
                ranked.append((p.shared[a, b] / p.n_views[a] * (1 - abs(ratio - STEREO_BEST_BASE_DEPTH)), b))
        partners[a] = [b for _, b in sorted(ranked, key=lambda r: -r[0])[:2]]
    seen: dict[int, list[int]] = {}
    for key, hs in p.handles.items():
        cam = Evaluator(scene).camera(np.frombuffer(key, np.float64))
        for i in cam.index:
            seen.setdefault(int(i), []).extend(hs)
    want = np.full(scene.n, np.inf)
    for i, hs in seen.items():
        refs = []
        for a in hs:
            if len(partners[a]) == 2 and all(b in hs for b in partners[a]):
                e = [
                    pair_error(*scene.xyz[i], *scene.normal[i], p.cam_pos[a], p.cam_pos[b], scene.pixel_pitch_over_focal, SIGMA_PX)
                    for b in partners[a]
                ]
                refs.append((e[0] ** 2 + e[1] ** 2) / 4)
        if refs:
            want[i] = math.sqrt(sum(refs) / len(refs))
    in_site_order = np.empty(scene.n)
    in_site_order[scene.order] = want
    assert np.isfinite(want).sum() > 100
    np.testing.assert_allclose(got, in_site_order, rtol=1e-12)
