"""The island GA: operators, problem bounds, migration, determinism across backends, resume."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from voar.config import job_from_text
from voar.grid import longest_edge_angle_deg
from voar.inputs import camera_for, site_for
from voar.kernels.scene import scene_for
from voar.optimize.archipelago import ArchipelagoSettings, migrate, run_archipelago, stalled
from voar.optimize.backends import InProcessBackend, ThreadBackend
from voar.optimize.island import GASettings, IslandRunner, IslandState
from voar.optimize.operators import blend_crossover, exchange_crossover, match_cameras, nonuniform_mutation, survivors, tournament
from voar.optimize.problem import AGL, PITCH, YAW, problem_for

SMALL = [
    "site.cell_m=3",
    "network.photos=20",
    "optimizer.population=8",
    "optimizer.generations=30",
    "optimizer.islands=2",
    "optimizer.migration_interval=10",
    'network.pitch="nadir"',
    # The count-based objective these tests were written for (the demo job's default is the
    # reconstruction objective).
    'fitness.objective="coverage"',
]
DEMO = Path(__file__).parents[1] / "jobs" / "demo-mill.toml"


@pytest.fixture(scope="module")
def small():
    job = job_from_text(DEMO.read_text(), path=DEMO, overrides=SMALL)
    site, camera = site_for(job), camera_for(job)
    scene = scene_for(site, camera, job.spec.camera, job.spec.fitness)
    problem = problem_for(site, camera, job.spec.network)
    return job, site, scene, problem


def _run(small, backend_cls, variety="none", **kw):
    job, _, scene, problem = small
    settings = GASettings.from_spec(job.spec.optimizer.model_copy(update={"island_variety": variety}))
    arch = ArchipelagoSettings.from_spec(job.spec.optimizer)
    backend = backend_cls(scene, problem, settings)
    try:
        return run_archipelago(problem, settings, arch, backend, **kw)
    finally:
        backend.close()


# -- problem and operators ------------------------------------------------------------------


def test_problem_bounds_and_decoding(small):
    _, site, _, problem = small
    rng = np.random.default_rng(0)
    genome = problem.random(rng)
    assert genome.shape == (20, 5)
    assert np.all(genome >= problem.lower) and np.all(genome <= problem.upper)
    assert np.all(genome[:, PITCH] == -90.0) and not problem.free[PITCH]
    poses = problem.decode(genome)
    ground = site.terrain.height_at(poses[:, 0], poses[:, 1])
    assert np.allclose(poses[:, 2] - ground, genome[:, AGL])
    # The coverage objective is blind to image rotation: yaw stays the genome's ("auto").
    assert problem.heading_deg is None and np.allclose(problem.encode(poses), genome)
    # With the site heading, nadir photos face the AOI's longest edge, and yaw is no gene.
    camera = camera_for(small[0])
    headed = problem_for(site, camera, small[0].spec.network, "reconstruction")
    assert headed.heading_deg == pytest.approx(longest_edge_angle_deg(site.aoi_local))
    poses = headed.decode(genome)
    assert np.all(poses[:, YAW] == headed.heading_deg) and not headed.free[YAW]
    assert np.allclose(np.delete(headed.encode(poses), YAW, axis=1), np.delete(genome, YAW, axis=1))


def test_oblique_photos_keep_their_yaw_and_free_heading_keeps_every_yaw(small):
    job, site, _, _ = small
    camera = camera_for(job)
    free_pitch = job.spec.network.model_copy(update={"pitch": "free", "pitch_min_deg": -90.0, "pitch_max_deg": -30.0, "heading": "site"})
    problem = problem_for(site, camera, free_pitch)
    assert problem.free[YAW]
    genome = problem.random(np.random.default_rng(1))
    genome[:5, PITCH] = -85.0
    genome[5:, PITCH] = -50.0
    poses = problem.decode(genome)
    assert np.all(poses[:5, YAW] == problem.heading_deg) and np.array_equal(poses[5:, YAW], genome[5:, YAW])
    loose = problem_for(site, camera, free_pitch.model_copy(update={"heading": "free"}))
    assert loose.heading_deg is None and np.array_equal(loose.decode(genome)[:, YAW], genome[:, YAW])


def test_tournament_picks_the_best_of_the_draw():
    scores = np.array([5.0, 1.0, 9.0, 3.0])
    assert tournament(np.random.default_rng(0), scores, 50) == 2
    assert tournament(np.random.default_rng(0), scores, 1) in range(4)


def test_exchange_crossover_passes_whole_cameras(small):
    _, _, _, problem = small
    rng = np.random.default_rng(1)
    mother, father = problem.random(rng), problem.random(rng)
    for _ in range(20):
        child, slots = exchange_crossover(rng, mother, father, problem)
        assert child.shape == mother.shape
        keep = np.setdiff1d(np.arange(len(mother)), slots)
        assert np.array_equal(child[keep], mother[keep])
        father_rows = {row.tobytes() for row in father}
        assert all(row.tobytes() in father_rows for row in child[slots])
        assert (child[slots] != mother[slots]).any(axis=1).all()


def test_exchange_crossover_of_parents_sharing_cameras_reports_only_real_changes(small):
    """A converged population's parents hold many of the same cameras: the slots reported are
    exactly those whose camera differs from the mother's, so nothing unchanged is re-scored."""
    _, _, _, problem = small
    rng = np.random.default_rng(3)
    mother = problem.random(rng)
    father = mother.copy()
    father[::3] = problem.random(rng, len(father[::3]))
    reported = 0
    for _ in range(50):
        child, slots = exchange_crossover(rng, mother, father, problem)
        differs = np.flatnonzero((child != mother).any(axis=1))
        assert np.array_equal(slots, differs)
        reported += slots.size
    assert reported > 0


def test_blend_crossover_pairs_nearest_cameras(small):
    _, _, _, problem = small
    rng = np.random.default_rng(2)
    mother = problem.random(rng)
    father = mother[rng.permutation(len(mother))] + [0.5, 0.5, 0, 0, 0]
    pair = match_cameras(mother, father)
    assert np.allclose(father[pair, :2], mother[:, :2] + 0.5)
    child, changed = blend_crossover(rng, mother, father, problem)
    assert np.all(np.abs(child[:, :2] - mother[:, :2]) <= 0.5 + 1e-9)
    assert np.all(child >= problem.lower) and np.all(child <= problem.upper)


def test_nonuniform_mutation_shrinks_as_the_run_ends(small):
    _, _, _, problem = small
    rng = np.random.default_rng(3)
    genome = problem.random(rng)
    early, late = [], []
    for _ in range(200):
        child, chosen = nonuniform_mutation(rng, genome, problem, 1, 100, 2.0, 1)
        assert len(chosen) == 1
        unchanged = np.setdiff1d(np.arange(len(genome)), chosen)
        assert np.array_equal(child[unchanged], genome[unchanged])
        early.append(np.abs(child[chosen, :3] - genome[chosen, :3]).mean())
        child, chosen = nonuniform_mutation(rng, genome, problem, 99, 100, 2.0, 1)
        late.append(np.abs(child[chosen, :3] - genome[chosen, :3]).mean())
        assert np.all(child >= problem.lower) and np.all(child <= problem.upper)
    assert np.mean(late) < 0.2 * np.mean(early)


def test_survivors_are_elitist():
    assert list(survivors(np.array([1.0, 7.0, 3.0, 7.0]), 3)) == [1, 3, 2]


def test_ring_migration_sends_the_best_to_the_next_island():
    def island(i, scores):
        genomes = np.full((3, 2, 5), float(i))
        genomes[:, 0, 0] = scores
        return IslandState(index=i, generation=5, genomes=genomes, scores=np.array(scores), rng_state={})

    islands = [island(0, [9.0, 5.0, 1.0]), island(1, [4.0, 3.0, 2.0]), island(2, [8.0, 7.0, 0.5])]
    out = migrate(islands, "ring", 1)
    assert list(out[1].scores) == [9.0, 4.0, 3.0]  # island 0's best arrived, worst dropped
    assert list(out[0].scores) == [9.0, 8.0, 5.0]  # from island 2
    assert list(out[2].scores) == [8.0, 7.0, 4.0]


# -- runs ------------------------------------------------------------------------------------


def test_the_ga_improves_and_records_history(small):
    result = _run(small, InProcessBackend)
    first = max(float(i.scores[0]) for i in result.first)
    assert result.score > first
    assert result.generations == 30 and result.stopped == "generations"
    assert result.migrations == [10, 20]
    assert len(result.history) == 2 * 30
    for island in (0, 1):
        best = [r["best"] for r in result.history if r["island"] == island]
        assert all(b2 >= b1 for b1, b2 in zip(best, best[1:]))  # elitism; migrants only replace worse


def test_same_seed_same_champion_inprocess_and_threads(small):
    a = _run(small, InProcessBackend)
    b = _run(small, ThreadBackend)
    assert np.array_equal(a.champion, b.champion)
    assert a.score == b.score
    assert [r["best"] for r in a.history] == [r["best"] for r in b.history]


def test_worker_count_sets_the_threads_and_leaves_the_champion_alone(small):
    from functools import partial

    from voar.config import job_from_text
    from voar.optimize.search import backend_options, open_backend, threads_for

    job, _, scene, problem = small
    for workers in (1, 3):
        one = job_from_text(DEMO.read_text(), path=DEMO, overrides=[*SMALL, f"optimizer.workers={workers}"])
        assert threads_for(one) == workers
        with open_backend(one, scene, problem) as backend:
            assert isinstance(backend, ThreadBackend) and backend.threads == workers
    ray_job = job_from_text(DEMO.read_text(), path=DEMO, overrides=[*SMALL, "optimizer.workers=2", 'optimizer.backend="ray"'])
    assert backend_options(ray_job) == {"num_cpus": 2}
    assert backend_options(job) == {}
    # Two islands on one thread, and on two: the same network, generation by generation.
    a = _run(small, partial(ThreadBackend, threads=1))
    b = _run(small, partial(ThreadBackend, threads=2))
    assert np.array_equal(a.champion, b.champion) and a.score == b.score
    assert [r["best"] for r in a.history] == [r["best"] for r in b.history]


def test_generations_in_rows_give_the_islands_network_states_give(small, monkeypatch):
    """The compiled generation (``PopulationCounts``) against ``Evaluator.derive`` child by
    child: the same champion, history and evaluations, with migrants and the local search."""
    job, _, scene, problem = small
    settings = GASettings.from_spec(job.spec.optimizer.model_copy(update={"local_search": 0.5}))
    arch = ArchipelagoSettings.from_spec(job.spec.optimizer)

    def run():
        backend = InProcessBackend(scene, problem, settings)
        try:
            return run_archipelago(problem, settings, arch, backend)
        finally:
            backend.close()

    a = run()
    monkeypatch.setattr(IslandRunner, "counts_in_rows", lambda self: False)
    b = run()
    assert np.array_equal(a.champion, b.champion) and a.score == b.score
    drop_wall = [{k: v for k, v in r.items() if k != "wall_s"} for r in a.history]
    assert drop_wall == [{k: v for k, v in r.items() if k != "wall_s"} for r in b.history]


def test_another_seed_gives_another_network(small):
    job, _, scene, problem = small
    a = _run(small, InProcessBackend)
    settings = GASettings.from_spec(job.spec.optimizer)
    arch = ArchipelagoSettings.from_spec(job.spec.optimizer.model_copy(update={"seed": 2}))
    backend = InProcessBackend(scene, problem, settings)
    b = run_archipelago(problem, settings, arch, backend)
    assert not np.array_equal(a.champion, b.champion)


@pytest.fixture(scope="module")
def ray_cluster():
    import ray

    ray.init(num_cpus=2, include_dashboard=False, _node_ip_address="127.0.0.1", log_to_driver=False)
    # Ray 2.61 turns a 127.0.0.1 node address into the machine's outward one unless told, as
    # conftest.py does, that this is a one-machine instance.
    assert ray.util.get_node_ip_address() == "127.0.0.1"
    yield ray
    ray.shutdown()


def test_ray_backend_gives_the_same_champion(small, ray_cluster):
    from voar.optimize.backends import RayBackend

    # Islands of different rates, so each actor must be built with its own island's settings
    # (island 0 keeps the job's): one Ray run checks both that and the same champion.
    a = _run(small, InProcessBackend)
    c = _run(small, InProcessBackend, variety="rates")
    d = _run(small, RayBackend, variety="rates")
    assert ray_cluster.is_initialized()
    e = _run(small, ThreadBackend, variety="rates")
    assert np.array_equal(c.champion, d.champion) and np.array_equal(c.champion, e.champion) and c.score == d.score == e.score
    assert [r["best"] for r in c.history] == [r["best"] for r in d.history]
    assert not np.array_equal(a.champion, c.champion)


def test_island_variety_keeps_island_0_and_varies_the_others():
    base = GASettings(mutation_b=3.0, p_mutation=0.3, mutation_cameras=1, local_search=0.1, island_variety="rates")
    assert base.for_island(0) == base
    explorer, exploiter = base.for_island(1), base.for_island(2)
    assert explorer.mutation_b == 0.75 and explorer.mutation_cameras == 2 and explorer.p_mutation == pytest.approx(0.45)
    assert exploiter.mutation_b == 12.0 and exploiter.p_mutation == pytest.approx(0.15) and exploiter.local_search == pytest.approx(0.3)
    assert base.for_island(3) == base and base.for_island(4) == explorer
    same = GASettings(mutation_b=3.0)
    assert all(same.for_island(k) is same for k in range(4))


# -- checkpoint and resume --------------------------------------------------------------------

RESUME = [
    "site.cell_m=3",
    "network.photos=20",
    "optimizer.population=8",
    "optimizer.generations=1000",
    "optimizer.islands=2",
    "optimizer.migration_interval=5",
    'optimizer.backend="inprocess"',
    'fitness.objective="coverage"',
]


def _plan_cmd(store: Path, *extra):
    args = [sys.executable, "-m", "voar.cli", "plan", str(DEMO), "--quiet", "--json"]
    for item in RESUME + [f'store.path="{store}"']:
        args += ["--set", item]
    return args + list(extra)


def _checkpoint_generation(path: Path) -> int:
    import pickle

    try:
        data = pickle.loads(path.read_bytes())
    except (OSError, EOFError, pickle.UnpicklingError):
        return -1
    return data["islands"][0].generation


def test_a_killed_run_resumes_to_the_same_champion(tmp_path, beside):
    # The uninterrupted run plans beside the killed and resumed one: each takes one core (the
    # in-process backend), and the same job gives the same champion however it is timed.
    straight = beside(_plan_cmd(tmp_path / "a"))
    store = tmp_path / "b"
    proc = subprocess.Popen(_plan_cmd(store), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.monotonic() + 300
    checkpoint = None
    while time.monotonic() < deadline:
        partial = list(store.glob(".partial-*/checkpoint.pkl")) if store.exists() else []
        if partial and _checkpoint_generation(partial[0]) >= 50:
            checkpoint = partial[0]
            break
        time.sleep(0.2)
    assert checkpoint is not None, "the run never wrote a checkpoint"
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    killed_at = _checkpoint_generation(checkpoint)
    assert 0 < killed_at < 1000, "the run finished before it could be killed"
    assert not [p for p in store.iterdir() if not p.name.startswith(".")], "a killed run must not look finished"

    resumed = subprocess.run(_plan_cmd(store, "--resume", str(checkpoint.parent)), capture_output=True, text=True, timeout=600)
    assert resumed.returncode == 0, resumed.stderr
    got = json.loads(resumed.stdout)
    code, out, err = straight()
    assert code == 0, err
    expected = json.loads(out)
    assert got["metrics"]["score"] == expected["metrics"]["score"]
    # The stall rule's window reaches back before the kill: the resumed run stops where the other did.
    assert (got["optimizer"]["stopped"], got["optimizer"]["generations"]) == (
        expected["optimizer"]["stopped"],
        expected["optimizer"]["generations"],
    )
    a = pq_read(Path(expected["run_dir"]) / "network.parquet")
    b = pq_read(Path(got["run_dir"]) / "network.parquet")
    assert np.array_equal(a, b)
    assert not checkpoint.parent.exists() and Path(got["run_dir"]).is_dir()


def pq_read(path: Path) -> np.ndarray:
    import pyarrow.parquet as pq

    t = pq.read_table(path)
    return np.column_stack([t.column(c).to_numpy() for c in ("x", "y", "z", "yaw_deg", "pitch_deg")])


def test_resume_refuses_a_different_job(tmp_path, cli):
    store = tmp_path / "s"
    short = ["--set", "optimizer.generations=100"]
    done = subprocess.run(_plan_cmd(store, *short), capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    run_dir = Path(json.loads(done.stdout)["run_dir"])
    fake = store / ".partial-x"
    fake.mkdir()
    (fake / "checkpoint.pkl").write_bytes((run_dir / "checkpoint.pkl").read_bytes())
    args = ["plan", DEMO, "--quiet", "--resume", fake]
    for item in RESUME + [f'store.path="{store}"', "optimizer.generations=100", "optimizer.seed=99"]:
        args += ["--set", item]
    code, out, err = cli(*args)
    assert code == 2 and "different job" in err


def test_stall_and_time_budget_stop_at_an_epoch_boundary(small):
    job, _, scene, problem = small
    settings = GASettings.from_spec(job.spec.optimizer.model_copy(update={"generations": 10_000}))
    for update, reason in [
        ({"stall_generations": 20, "stall_tolerance": 0.0}, "stall"),
        ({"time_budget_s": 0.5, "stall_generations": 0}, "time budget"),
    ]:
        arch = ArchipelagoSettings.from_spec(job.spec.optimizer.model_copy(update=update))
        backend = InProcessBackend(scene, problem, settings)
        result = run_archipelago(problem, settings, arch, backend)
        assert result.stopped == reason
        assert result.generations < 10_000 and result.generations % arch.migration_interval == 0


def test_a_stall_is_a_gain_within_the_tolerance_over_the_window():
    marks = [(0, 100.0), (50, 110.0), (100, 110.3), (150, 110.4)]
    assert not stalled(marks, 0, 0.5)  # off
    assert not stalled(marks[:2], 100, 0.5)  # not a window's worth of generations yet
    # The last 100 generations: 110.0 at generation 50 to 110.4, a gain of 0.36 %.
    assert not stalled(marks, 100, 0.003)
    assert stalled(marks, 100, 0.004)
    assert not stalled(marks, 150, 0.05)  # 10.4 % over the whole run
    assert stalled([(0, -5.0), (50, -4.999)], 50, 0.001)  # a negative score: a share of its size


def test_the_stall_stops_at_the_same_generation_on_every_backend(small):
    """The stall rule reads the best score at epoch boundaries only: the stop, the network and
    the history are the same in-process and on threads."""
    job, _, scene, problem = small
    spec = job.spec.optimizer.model_copy(update={"generations": 10_000, "stall_generations": 20, "stall_tolerance": 0.02})
    settings, arch = GASettings.from_spec(spec), ArchipelagoSettings.from_spec(spec)
    results = []
    for backend_cls in (InProcessBackend, ThreadBackend):
        backend = backend_cls(scene, problem, settings)
        try:
            results.append(run_archipelago(problem, settings, arch, backend))
        finally:
            backend.close()
    a, b = results
    assert a.stopped == b.stopped == "stall" and a.generations == b.generations < 10_000
    assert np.array_equal(a.champion, b.champion) and [r["best"] for r in a.history] == [r["best"] for r in b.history]
    best = {g: max(r["best"] for r in a.history if r["generation"] == g) for g in (a.generations - 20, a.generations)}
    assert best[a.generations] - best[a.generations - 20] <= 0.02 * abs(best[a.generations - 20])


def test_grid_seeding_puts_the_grid_network_on_every_island(small):
    from voar.grid import standard_grid
    from voar.inputs import grid_spec_for
    from voar.optimize.search import seed_genomes

    job, site, scene, problem = small
    job = job_from_text(DEMO.read_text(), path=DEMO, overrides=SMALL + ['optimizer.init="grid"'])
    camera = camera_for(job)
    plan = standard_grid(site, camera, grid_spec_for(job), job.spec.network)
    seeds, lattice = seed_genomes(job, problem, plan, scene, site, camera, print)
    assert seeds[0].shape == (problem.n_cam, 5) and lattice is None
    result = _run(small, InProcessBackend, seed_genomes=seeds)
    for island in result.first:
        assert any(np.array_equal(g, seeds[0]) for g in island.genomes)


def test_the_search_starts_from_the_grid_where_it_beats_the_greedy_seed(small):
    """A seed scoring below the grid at the same photo count yields to it (the grid first,
    the seed kept behind it); a seed scoring above stays alone."""
    from voar.grid import standard_grid
    from voar.inputs import grid_spec_for
    from voar.optimize.search import better_start_first

    job, site, scene, problem = small
    camera = camera_for(job)
    plan = standard_grid(site, camera, grid_spec_for(job), job.spec.network)
    problem = dataclasses.replace(problem, n_cam=plan.poses.shape[0])
    settings = GASettings.from_spec(job.spec.optimizer)
    backend = InProcessBackend(scene, problem, settings)
    grid = problem.encode(plan.poses)
    weak = problem.random(np.random.default_rng(3), problem.n_cam)
    said: list[str] = []
    seeds = better_start_first([weak], problem, plan, backend, said.append)
    assert len(seeds) == 2 and np.array_equal(seeds[0], grid) and np.array_equal(seeds[1], weak)
    assert said and said[0].startswith("the standard grid scores above the greedy network")

    score = {
        name: float(backend.score([IslandState(0, 0, g[None], np.full(1, np.nan), {})])[0].scores[0])
        for name, g in (("grid", grid), ("weak", weak))
    }
    assert score["weak"] < score["grid"]
    # A seed as good as the grid (the grid itself) stays alone; at another photo count there
    # is no grid to compare with.
    assert len(better_start_first([grid], problem, plan, backend, said.append)) == 1
    short = dataclasses.replace(problem, n_cam=problem.n_cam - 1)
    kept = better_start_first([weak[:-1]], short, plan, backend, said.append)
    assert len(kept) == 1 and np.array_equal(kept[0], weak[:-1])
