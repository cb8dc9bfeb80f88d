"""Views that add no parallax count once (voar/kernels/parallax.py), against the NumPy reference."""

from __future__ import annotations

import numpy as np
import pytest

from tests.test_kernels import random_poses, random_scene
from voar.kernels import reference as ref
from voar.kernels.evaluator import Evaluator


def with_near_copies(rng, poses, k):
    """``poses`` plus k copies of some of them: exact duplicates and ones moved by under a metre,
    turned to other headings and pitches (still from nearly the same spot)."""
    pick = rng.choice(len(poses), size=k, replace=True)
    copies = poses[pick].copy()
    copies[1::2, :3] += rng.uniform(-0.8, 0.8, (copies[1::2].shape[0], 3))
    copies[1::2, 3] = rng.uniform(0, 360, copies[1::2].shape[0])
    return np.vstack([poses, copies])


@pytest.mark.parametrize("seed", range(2))
@pytest.mark.parametrize("objective, parallax", [("coverage", 5.0), ("thesis", 5.0), ("coverage", 25.0)])
def test_effective_views_and_score_match_the_reference(seed, objective, parallax):
    scene, terrain = random_scene(seed, objective=objective, min_parallax_deg=parallax)
    rng = np.random.default_rng(seed)
    poses = with_near_copies(rng, random_poses(rng, terrain, 10), 6)
    state = Evaluator(scene).state(poses)
    counts = ref.network_counts(scene, poses)
    assert state.redundant is not None and state.redundant.sum() > 0, "the test needs views that add no parallax"
    assert np.array_equal(state.views, counts[0])
    assert state.score == ref.score(scene, poses, counts)
    assert np.array_equal(Evaluator(scene).state(poses[rng.permutation(len(poses))]).views, state.views)


def test_a_second_photo_from_the_same_pose_adds_nothing():
    scene, terrain = random_scene(1, objective="coverage", min_parallax_deg=5.0)
    plain, _ = random_scene(1, objective="coverage", min_parallax_deg=0.0)
    poses = random_poses(np.random.default_rng(1), terrain, 12)
    doubled = np.vstack([poses, poses[:3]])
    assert Evaluator(scene).state(doubled).score == Evaluator(scene).state(poses).score
    assert Evaluator(plain).state(doubled).score > Evaluator(plain).state(poses).score
    assert np.array_equal(Evaluator(scene).state(doubled).raw_views, Evaluator(plain).state(doubled).views)


@pytest.mark.parametrize("objective", ["coverage", "thesis"])
def test_derived_networks_that_make_and_break_close_pairs_score_as_full_evaluations(objective):
    scene, terrain = random_scene(3, objective=objective, min_parallax_deg=8.0)
    rng = np.random.default_rng(3)
    poses = with_near_copies(rng, random_poses(rng, terrain, 12), 4)
    ev = Evaluator(scene)
    state = ev.state(poses)
    made = broken = 0
    for step in range(24):
        child = poses.copy()
        which = rng.choice(len(poses), size=1 + step % 2, replace=False)
        if step % 3 == 0:  # next to another camera: a close pair made
            child[which] = poses[rng.choice(len(poses), size=which.size)] + np.r_[rng.uniform(-0.5, 0.5, 3), 0.0, 0.0]
        else:
            child[which] = random_poses(rng, terrain, which.size)
        derived = ev.derive(state, child, which if step % 4 else None)
        full = Evaluator(scene).state(child)
        assert derived.score == full.score
        assert np.array_equal(derived.views, full.views)
        before = 0 if state.redundant is None else state.redundant.sum()
        after = 0 if full.redundant is None else full.redundant.sum()
        made, broken = made + (after > before), broken + (after < before)
        state, poses = derived, child
    assert made and broken


def test_a_plan_keeps_each_pose_once_in_its_order():
    from voar.poses import distinct_poses

    poses = np.array([[1.0, 2, 3, 0, -90], [4, 5, 6, 90, -45], [1.0, 2, 3, 0, -90], [1.0, 2, 3, 10, -90], [4, 5, 6, 90, -45]])
    kept, repeated = distinct_poses(poses)
    assert repeated == 2
    assert np.array_equal(kept, poses[[0, 1, 3]])
