"""The compiled breeding kernel: its children against the operators' rules, its poses against
``Problem.decode``, its rates against the settings."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from tests.test_kernels import random_scene
from voar.optimize.breed import breed_children, schedule_span, step_scale, uniforms_per_child
from voar.optimize.island import GASettings
from voar.optimize.problem import Problem


def _problem(terrain, heading=None, pitch=(-90.0, -30.0)) -> Problem:
    extent = float(terrain.xs_m[-1])
    lower = np.array([0.0, 0.0, 6.0, 0.0, pitch[0]])
    upper = np.array([extent, extent, 20.0, np.nextafter(360.0, 0.0), pitch[1]])
    return Problem(
        n_cam=15,
        lower=lower,
        upper=upper,
        free=np.array([True, True, True, True, pitch[1] > pitch[0]]),
        terrain=terrain,
        heading_deg=heading,
    )


@pytest.fixture(scope="module")
def terrain():
    return random_scene(2)[1]


def _population(problem, rng, size=12, shared=0.5):
    """Parents sharing about ``shared`` of their cameras, as a converged population does."""
    base = problem.random(rng)
    genomes = np.stack([base.copy() for _ in range(size)])
    for g in genomes:
        redo = rng.random(problem.n_cam) > shared
        g[redo] = problem.random(rng, int(redo.sum()))
    return genomes, np.stack([problem.decode(g) for g in genomes]), rng.random(size)


@pytest.mark.parametrize("heading, pitch", [(None, (-90.0, -30.0)), (37.5, (-90.0, -30.0)), (None, (-90.0, -90.0))])
def test_children_follow_the_operators_and_decode_as_the_problem_does(terrain, heading, pitch):
    problem = _problem(terrain, heading, pitch)
    rng = np.random.default_rng(5)
    genomes, poses, scores = _population(problem, rng)
    settings = GASettings(population=12, generations=100, mutation_cameras=2, p_mutation=0.5)
    mutated_rows = 0
    for generation in range(1, 30):
        children, child_poses, changed, mothers, _ = breed_children(rng, genomes, poses, scores, problem, settings, generation)
        assert children.shape == genomes.shape and child_poses.shape == genomes.shape
        # Every pose is Problem.decode's, to the bit (so a camera's cached visibility is found again).
        for c in range(len(children)):
            assert np.array_equal(child_poses[c], problem.decode(children[c]))
            assert np.array_equal(changed[c], (children[c] != genomes[mothers[c]]).any(axis=1))
        parent_rows = {row.tobytes() for g in genomes for row in g}
        for child in children:
            assert (child >= problem.lower).all() and (child <= problem.upper).all()
            if not problem.free[4]:
                assert (child[:, 4] == pitch[0]).all()
            foreign = [row for row in child if row.tobytes() not in parent_rows]
            assert len(foreign) <= settings.mutation_cameras  # only mutation makes new cameras
            mutated_rows += len(foreign)
        genomes, poses = children, child_poses
    assert mutated_rows > 0


def test_the_tournament_mother_is_the_best_of_its_draws_and_rates_match_the_settings(terrain):
    problem = _problem(terrain)
    rng = np.random.default_rng(8)
    genomes, poses, scores = _population(problem, rng, size=20, shared=0.0)
    settings = GASettings(population=20, generations=1000, tournament=1, p_crossover=0.7, p_mutation=0.3)
    draws = 400
    crossed = mutated = 0
    mother_counts = np.zeros(20)
    for generation in range(1, draws // 20 + 1):
        children, _, changed, mothers, _ = breed_children(rng, genomes, poses, scores, problem, settings, generation)
        np.add.at(mother_counts, mothers, 1)
        rows = {row.tobytes() for g in genomes for row in g}
        for c in range(20):
            own = {row.tobytes() for row in genomes[mothers[c]]}
            new = [row.tobytes() for row in children[c][changed[c]]]
            crossed += any(r in rows and r not in own for r in new)
            mutated += any(r not in rows for r in new)
    # Tournament of one: mothers uniform; rates within four standard deviations.
    assert mother_counts.min() > 0
    assert abs(mutated / draws - 0.3) < 4 * np.sqrt(0.3 * 0.7 / draws)
    assert crossed / draws < 0.7 + 4 * np.sqrt(0.21 / draws) and crossed / draws > 0.4
    # A tournament of the whole population picks the best nearly always.
    strong = dataclasses.replace(settings, tournament=60)
    _, _, _, mothers, _ = breed_children(rng, genomes, poses, scores, problem, strong, 1)
    assert np.mean(mothers == np.argmax(scores)) > 0.9


def test_the_same_generator_state_breeds_the_same_children(terrain):
    problem = _problem(terrain)
    genomes, poses, scores = _population(problem, np.random.default_rng(1))
    settings = GASettings(population=12, generations=50)
    a = breed_children(np.random.default_rng(3), genomes, poses, scores, problem, settings, 7)
    b = breed_children(np.random.default_rng(3), genomes, poses, scores, problem, settings, 7)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert uniforms_per_child(15, 4, 1) == 2 * 4 + 1 + 3 + 30 + 1 + 15 + 10


def _near_copies(problem, rng, n_parents=20):
    """Parents of 40 cameras, each the same network with 1 to 5 cameras drawn again."""
    base = problem.random(rng)
    genomes = np.stack([base.copy() for _ in range(n_parents)])
    for g in genomes:
        redo = rng.choice(problem.n_cam, size=int(rng.integers(1, 6)), replace=False)
        g[redo] = problem.random(rng, redo.size)
    return genomes


def _repeats(poses) -> int:
    return len(poses) - len(np.unique(poses, axis=0))


@pytest.mark.parametrize("radius", [0.0, 6.0])
def test_crossing_near_copies_repeats_no_camera(terrain, radius):
    """2,000 children of parents that differ in 1-5 of 40 cameras: a father's camera that the
    mother already holds elsewhere must not be donated (it was, to about a quarter of them)."""
    from voar.optimize.operators import exchange_crossover

    problem = dataclasses.replace(_problem(terrain), n_cam=40)
    rng = np.random.default_rng(11)
    genomes = _near_copies(problem, rng)
    poses = np.stack([problem.decode(g) for g in genomes])
    settings = GASettings(population=100, generations=100, p_crossover=1.0, p_mutation=0.0, exchange_radius_m=radius)
    compiled = python = 0
    exchanged = 0
    for generation in range(1, 21):
        children, child_poses, changed, _, _ = breed_children(rng, genomes, poses, rng.random(len(genomes)), problem, settings, generation)
        compiled += sum(_repeats(p) > 0 for p in child_poses)
        exchanged += int(changed.any(axis=1).sum())
        for _ in range(100):
            m, f = rng.choice(len(genomes), size=2, replace=False)
            child, _ = exchange_crossover(rng, genomes[m], genomes[f], problem, radius)
            python += _repeats(problem.decode(child)) > 0
    assert compiled == 0 and python == 0
    assert exchanged > 100  # the crossover still passes cameras


def test_a_mutation_snapped_onto_a_camera_gives_the_mothers_back(terrain):
    """Cameras mutated over the unknown west half snap onto one known node, so all but the
    first there would repeat it: those slots keep the mother's camera, in the kernel and in
    the operators' ``keep_distinct``."""
    from voar.optimize.operators import keep_distinct, nonuniform_mutation

    rows, cols = np.indices(terrain.heights_m.shape)
    node = (20, 30)
    west = cols < 20
    snap_row, snap_col = rows.astype(np.int64), cols.astype(np.int64)
    snap_row[west], snap_col[west] = node
    problem = dataclasses.replace(
        _problem(terrain, pitch=(-90.0, -90.0)), free=np.array([True, True, False, False, False]), snap_row=snap_row, snap_col=snap_col
    )
    node_xy = (terrain.x0_m + node[1] * terrain.cell_m, terrain.y0_m - node[0] * terrain.cell_m)
    rng = np.random.default_rng(4)
    genomes = problem.lower + rng.random((12, problem.n_cam, 5)) * (problem.upper - problem.lower)
    genomes[:, :, 0] = 21.0 + rng.random((12, problem.n_cam)) * 18.0  # all over known ground
    genomes[:, :, 2:] = [10.0, 0.0, -90.0]  # only the position tells cameras apart
    poses = np.stack([problem.decode(g) for g in genomes])
    settings = GASettings(population=12, generations=100, p_crossover=0.0, p_mutation=1.0, mutation_cameras=8)
    on_node = 0
    for generation in range(1, 4):
        children, child_poses, changed, mothers, _ = breed_children(rng, genomes, poses, rng.random(12), problem, settings, generation)
        for c in range(len(children)):
            assert _repeats(child_poses[c]) == 0
            assert np.array_equal(child_poses[c], problem.decode(children[c]))
            assert np.array_equal(changed[c], (children[c] != genomes[mothers[c]]).any(axis=1))
            on_node += int(np.all(children[c][:, :2] == node_xy, axis=1).sum())
    assert on_node > 0
    for _ in range(20):
        mutant, mutated = nonuniform_mutation(rng, genomes[0], problem, 1, 100, 0.2, 8)
        if _repeats(problem.decode(mutant)):
            break
    assert _repeats(problem.decode(mutant)) > 0
    child, kept = keep_distinct(mutant, genomes[0], problem)
    assert _repeats(problem.decode(child)) == 0
    assert set(kept) < set(mutated) and np.all(child[kept] == mutant[kept])


def test_the_steps_narrow_over_the_schedule_not_the_cap():
    s = GASettings(generations=4000, schedule_generations=1000, mutation_b=3.0)
    assert schedule_span(s) == 1000
    assert step_scale(s, 0) == 1.0 and step_scale(s, 500) == pytest.approx(0.125) and step_scale(s, 1000) == step_scale(s, 3000) == 0.0
    # 0 is the thesis' schedule, over the cap; a schedule never runs past the cap.
    assert schedule_span(dataclasses.replace(s, schedule_generations=0)) == 4000
    assert schedule_span(dataclasses.replace(s, generations=300)) == 300
