"""A generation scored in compiled calls (voar/optimize/generation.py) against full evaluations."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from tests.test_kernels import random_poses, random_scene
from tests.test_parallax import with_near_copies
from voar.kernels.evaluator import Evaluator
from voar.optimize.generation import PopulationCounts


def children_of(rng, parents, terrain):
    """Children as the GA makes them: a few slots changed to a father's camera, to a new
    pose, to a pose next to another camera (a close pair made), or all of them; some clones."""
    n_parents, n_cam = parents.shape[:2]
    mothers = rng.integers(n_parents, size=2 * n_parents)
    child_poses = parents[mothers].copy()
    for c in range(len(mothers)):
        kind = c % 5
        which = rng.choice(n_cam, size=1 + c % 3, replace=False)
        if kind == 0:
            child_poses[c, which] = parents[rng.integers(n_parents), rng.choice(n_cam, size=which.size)]
        elif kind == 1:
            child_poses[c, which] = random_poses(rng, terrain, which.size)
        elif kind == 2:
            child_poses[c, which] = child_poses[c, rng.integers(n_cam, size=which.size)] + np.r_[rng.uniform(-0.5, 0.5, 3), 0.0, 0.0]
        elif kind == 3 and c % 2:
            child_poses[c] = random_poses(rng, terrain, n_cam)
    changed = np.any(child_poses != parents[mothers], axis=2)
    return child_poses, changed, mothers.astype(np.int64)


def assert_rows_hold(counts, scene, networks):
    for i, poses in enumerate(networks):
        full = Evaluator(scene).state(poses)
        r = counts.parent_rows[i]
        assert counts.rows.fixed[r] == full.fixed
        assert np.array_equal(counts.rows.raw[r], full.raw_views)
        assert np.array_equal(counts.rows.sectors[r], full.sector_counts)
        assert np.array_equal(counts.rows.occupied[r], full.occupied)
        assert np.array_equal(counts.effective_views(i), full.views)
        assert np.array_equal(counts.rows.poses[r], poses)


@pytest.mark.parametrize("objective, threads", [("coverage", 1), ("thesis", 2)])
def test_children_score_and_survive_as_full_evaluations(objective, threads):
    scene, terrain = random_scene(4, objective=objective, min_parallax_deg=8.0)
    rng = np.random.default_rng(4)
    n_parents, n_cam = 6, 10
    parents = np.stack([with_near_copies(rng, random_poses(rng, terrain, n_cam - 2), 2) for _ in range(n_parents)])
    ev = Evaluator(scene)
    counts = PopulationCounts(ev, n_cam, n_parents)
    counts.POOL_SLACK, counts.POOL_MIN_VIEWS = 1, 0  # compact whenever there is anything to drop
    genomes = parents.reshape(n_parents, -1)  # any bytes unique per network serve as its genome
    assert (
        counts.set_parents(genomes, lambda g: (ev.state(g.reshape(n_cam, 5)), g.reshape(n_cam, 5), ev.cameras(g.reshape(n_cam, 5)), True))
        == n_parents
    )
    assert_rows_hold(counts, scene, parents)
    afresh = 0
    with ThreadPoolExecutor(threads) as pool:
        for _ in range(4):
            child_poses, changed, mothers = children_of(rng, parents, terrain)
            child_ids = np.where(changed, -1, counts.parent_ids()[mothers])
            fixed, full = counts.score(child_poses, changed, mothers, child_ids, pool, threads)
            assert [int(f) for f in fixed] == [Evaluator(scene).state(p).fixed for p in child_poses]
            afresh += int(full.sum())
            pool_fixed = np.concatenate([counts.rows.fixed[counts.parent_rows], fixed])
            keep = np.argsort(-pool_fixed, kind="stable")[:n_parents]
            keep[-1] = n_parents + int(np.argmin(fixed))  # a child that only a full evaluation would keep
            counts.advance(keep, child_poses, changed, mothers, child_ids, fixed, full)
            parents = np.concatenate([parents, child_poses])[keep]
            assert_rows_hold(counts, scene, parents)
            genomes = parents.reshape(n_parents, -1)
            counts.remember(genomes)
            assert counts.set_parents(genomes, None) == 0  # all held: nothing evaluated again
    assert afresh, "the test needs children counted afresh"
    assert counts.pool.n_cams == len(np.unique(counts.parent_ids())), "the pool keeps only the parents' cameras"


def test_the_local_search_move_on_rows_scores_as_full_evaluations():
    scene, terrain = random_scene(2, objective="coverage", min_parallax_deg=8.0)
    rng = np.random.default_rng(2)
    n_cam = 9
    parents = np.stack([with_near_copies(rng, random_poses(rng, terrain, n_cam - 2), 2) for _ in range(3)])
    parents[1] = parents[0]  # equal networks share a row
    ev = Evaluator(scene)
    counts = PopulationCounts(ev, n_cam, 3)
    counts.set_parents(
        parents.reshape(3, -1), lambda g: (ev.state(g.reshape(n_cam, 5)), g.reshape(n_cam, 5), ev.cameras(g.reshape(n_cam, 5)), True)
    )
    assert counts.parent_rows[0] == counts.parent_rows[1]
    # Removals: the near copies (the last two slots) are counted afresh, the others by delta.
    slots = np.arange(n_cam)
    j, without = counts.weakest(slots)
    lost = [Evaluator(scene).state(np.delete(parents[0], k, axis=0)).fixed for k in slots]
    assert j == int(np.argmax(lost))
    alone = Evaluator(scene).state(np.delete(parents[0], j, axis=0))
    assert np.array_equal(without.views, alone.views) and np.array_equal(without.sector_counts, alone.sector_counts)
    assert np.array_equal(without.occupied, alone.occupied)
    # Replacements: a worse one is refused; the best of several is taken into a free row.
    proposals = np.vstack([parents[0, 0] + np.r_[0.3, 0.0, 0.0, 0.0, 0.0], random_poses(rng, terrain, 6)])
    trials = []
    for p in proposals:
        trial = parents[0].copy()
        trial[j] = p
        trials.append(Evaluator(scene).state(trial).fixed)
    before = counts.rows.fixed[counts.parent_rows[0]]
    assert counts.best_replacement(j, parents[0, j][None].copy()) is None  # no change is no gain
    assert max(trials) > before, "the test needs a better proposal"
    best = counts.best_replacement(j, proposals)
    assert best == int(np.argmax(trials))
    assert counts.parent_rows[0] != counts.parent_rows[1]
    replaced = parents[0].copy()
    replaced[j] = proposals[best]
    assert_rows_hold(counts, scene, [replaced, parents[1], parents[2]])
