"""Predicted depth error against hand-worked pairs: the normal case (and the textbook
Z GSD sigma / B it reduces to), a short baseline, a convergent pair on a wall, and the pairs
the objective does not count."""

from __future__ import annotations

import math

import numpy as np
import pytest

from voar.kernels.accuracy import INCIDENCE_FLOOR, best_pair_errors, pair_error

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


def test_a_sample_takes_its_best_counted_pair_and_none_without_one():
    cams = np.array([[-8.0, 0.0, 40.0], [8.0, 0.0, 40.0], [0.5, 0.0, 40.0], [30.0, 0.0, 40.0]])
    xyz = np.zeros((3, 3))
    normal = np.tile(UP, (3, 1))
    slots = np.array([[0, 1, 2, 3], [0, 2, -1, -1], [3, -1, -1, -1]], np.int16)
    views = np.array([4, 2, 1], np.int32)
    gate = np.zeros((4, 4), np.bool_)
    for x, y in ((0, 1), (0, 2), (1, 3)):
        gate[x, y] = gate[y, x] = True
    errors = best_pair_errors(views, slots, gate, cams, xyz, normal, IFOV, SIGMA)
    by_hand = [pair_error(0.0, 0.0, 0.0, *UP, cams[x], cams[y], IFOV, SIGMA) for x, y in ((0, 1), (0, 2), (1, 3))]
    assert errors[0] == pytest.approx(min(by_hand), rel=1e-12)  # pair (0, 3) is not counted
    assert errors[1] == pytest.approx(by_hand[1], rel=1e-12)
    assert math.isinf(errors[2])


def test_a_networks_predicted_errors_follow_its_cameras_views():
    """The evaluation's per-sample errors against a plain loop over each sample's cameras."""
    from tests.test_kernels import random_poses
    from tests.test_reconstruction import _scene
    from voar.evaluate import predicted_errors
    from voar.kernels.accuracy import SIGMA_PX
    from voar.kernels.evaluator import Evaluator
    from voar.kernels.reconstruction import stereo_pair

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
    seen: dict[int, list[int]] = {}
    for key, handles in p.handles.items():
        cam = Evaluator(scene).camera(np.frombuffer(key, np.float64))
        for i in cam.index:
            seen.setdefault(int(i), []).extend(handles)
    want = np.full(scene.n, np.inf)
    for i, hs in seen.items():
        for x in range(len(hs)):
            for y in range(x + 1, len(hs)):
                a, b = hs[x], hs[y]
                if stereo_pair(a, b, p.shared[a, b], p.n_views, p.depth, p.cam_pos, p.cam_axes):
                    e = pair_error(*scene.xyz[i], *scene.normal[i], p.cam_pos[a], p.cam_pos[b], scene.pixel_pitch_over_focal, SIGMA_PX)
                    want[i] = min(want[i], e)
    in_site_order = np.empty(scene.n)
    in_site_order[scene.order] = want
    assert np.isfinite(want).sum() > 100
    np.testing.assert_allclose(got, in_site_order, rtol=1e-12)
