"""The lazy greedy construction: its gains against the evaluator's scores, its choices against
a plain greedy that scores every candidate every time, and its lattice."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tests.test_kernels import CAMERA, random_poses, random_scene
from voar.config import job_from_text
from voar.inputs import camera_for, site_for
from voar.kernels.evaluator import Evaluator
from voar.kernels.fitness import coverage_metrics
from voar.kernels.reconstruction import surface_credits
from voar.kernels.scene import scene_for
from voar.optimize.greedy import Gains, candidate_lattice, candidate_views, greedy, view_gain
from voar.optimize.problem import AGL, PITCH, YAW, Problem, X, Y, problem_for
from voar.site.samples import KIND_WALL

DEMO = Path(__file__).parents[1] / "jobs" / "demo-mill.toml"


def _problem(terrain, pitch=(-90.0, -30.0)) -> Problem:
    extent = float(terrain.xs_m[-1])
    lower = np.array([0.0, 0.0, 6.0, 0.0, pitch[0]])
    upper = np.array([extent, extent, 20.0, np.nextafter(360.0, 0.0), pitch[1]])
    return Problem(n_cam=12, lower=lower, upper=upper, free=np.array([True, True, True, True, pitch[1] > pitch[0]]), terrain=terrain)


@pytest.mark.parametrize("objective", ["coverage", "thesis", "reconstruction"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_every_gain_is_the_change_of_the_score(objective, seed):
    """The gain greedy ranks a candidate by is the evaluator's score with it minus without, on
    networks of 0 to 12 random photos (some of them nadir neighbours, so that partners form)."""
    scene, terrain = random_scene(seed, objective=objective, sectors=5)
    problem = _problem(terrain)
    rng = np.random.default_rng(seed)
    cands = candidate_views(scene, problem, problem.encode(random_poses(rng, terrain, 20)))
    ev = Evaluator(scene)
    gains = Gains(scene, cands)
    for n in (0, 1, 4, 12):
        poses = random_poses(rng, terrain, n)
        poses[: n // 2, 4] = -90.0
        poses[: n // 2, :2] = poses[0, :2] + rng.uniform(-3, 3, (n // 2, 2)) if n else poses[: n // 2, :2]
        state = ev.state(poses)
        gains.on(state)
        for c in range(cands.m):
            expected = ev.state(np.vstack([poses, cands.poses[c][None]])).score - state.score
            assert gains.of(c)[0] == pytest.approx(expected, abs=1e-9 * max(abs(state.score), 1.0)), (n, c)


@pytest.mark.parametrize("objective", ["coverage", "thesis"])
@pytest.mark.parametrize("seed", [0, 1])
def test_gains_next_to_chosen_photos_count_only_the_parallax_they_add(objective, seed):
    """Under fitness.min_parallax_deg, candidates taken from (nearly) the spot of a chosen
    photo: the gain is still the evaluator's score with it minus without."""
    scene, terrain = random_scene(seed, objective=objective, sectors=5, min_parallax_deg=8.0)
    problem = _problem(terrain)
    rng = np.random.default_rng(seed)
    poses = random_poses(rng, terrain, 8)
    near = np.repeat(poses[:4], 3, axis=0)
    near[:, :3] += rng.uniform(-0.6, 0.6, (near.shape[0], 3))
    near[::3, :3] = poses[:4, :3]  # the same spot, another heading
    near[:, 3] = rng.uniform(0, 360, near.shape[0])
    near[:, 2] = np.maximum(near[:, 2], terrain.height_at(near[:, 0], near[:, 1]) + 6.5)
    cands = candidate_views(scene, problem, problem.encode(near))
    ev = Evaluator(scene)
    gains = Gains(scene, cands)
    state = ev.state(poses)
    gains.on(state)
    checked = lowered = 0
    for c in range(cands.m):
        expected = ev.state(np.vstack([poses, cands.poses[c][None]])).score - state.score
        assert gains.of(c)[0] == pytest.approx(expected, abs=1e-9 * max(abs(state.score), 1.0)), c
        checked += gains._near_chosen(c)
        lo, hi = cands.indptr[c], cands.indptr[c + 1]
        counting_all = view_gain(
            cands.index[lo:hi],
            cands.sector[lo:hi],
            state.views,
            state.sector_counts,
            state.occupied,
            scene.weight,
            scene.min_views,
            scene.views_cap,
            scene.objective,
            scene.sectors,
        )
        lowered += counting_all > expected + 1e-6
    assert checked >= 6 and lowered >= 3, (checked, lowered)
    batch, batch_cover = gains.many(np.arange(cands.m), threads=2)
    assert np.array_equal(batch, [gains.of(c)[0] for c in range(cands.m)])
    assert np.array_equal(batch_cover, [gains.of(c)[1] for c in range(cands.m)])


def test_greedy_result_is_scored_as_the_evaluator_scores_it():
    scene, terrain = random_scene(3, objective="reconstruction", sectors=5)
    problem = _problem(terrain)
    cands = candidate_views(scene, problem, problem.encode(random_poses(np.random.default_rng(3), terrain, 30)))
    result = greedy(scene, problem, None, CAMERA, n_photos=8, candidates=cands)
    assert len(result.chosen) == 8 and len(set(result.chosen.tolist())) == 8
    assert result.score == Evaluator(scene).state(result.poses).score


def test_lazy_greedy_chooses_as_the_plain_greedy_does():
    """Scoring only candidates whose samples changed gives the same network as scoring every
    candidate at every step (the coverage objective: a candidate's gain depends only on its
    own samples)."""
    scene, terrain = random_scene(5, objective="coverage", sectors=5)
    problem = _problem(terrain)
    cands = candidate_views(scene, problem, problem.encode(random_poses(np.random.default_rng(5), terrain, 40)))
    result = greedy(scene, problem, None, CAMERA, n_photos=10, candidates=cands)
    ev = Evaluator(scene)
    chosen: list[int] = []
    for _ in range(10):
        base = ev.state(cands.poses[chosen]).score
        gains = {c: ev.state(cands.poses[chosen + [c]]).score - base for c in range(cands.m) if c not in chosen}
        top = max(gains.values())
        # Ties go to the candidate seeing more of the coverage objective, then the lowest index.
        chosen.append(min(c for c, g in gains.items() if g >= top - 1e-9))
    assert len(set(result.chosen.tolist())) == len(result.chosen) == 10
    assert ev.state(result.poses).score == pytest.approx(ev.state(cands.poses[chosen]).score, rel=1e-12)


def test_greedy_stops_at_the_target_coverage():
    scene, terrain = random_scene(2, objective="coverage", sectors=5)
    problem = _problem(terrain)
    cands = candidate_views(scene, problem, problem.encode(random_poses(np.random.default_rng(2), terrain, 60)))
    full = greedy(scene, problem, None, CAMERA, n_photos=30, candidates=cands)
    target = full.curve[len(full.curve) // 2]["functional_coverage"]
    short = greedy(scene, problem, None, CAMERA, n_photos=30, candidates=cands, target_fc=target)
    fc = coverage_metrics(Evaluator(scene).state(short.poses).views, scene)["functional_coverage"]
    assert fc >= target and len(short.chosen) <= len(full.curve) // 2 + 1
    assert [row["photos"] for row in full.curve] == list(range(1, len(full.curve) + 1))


@pytest.fixture(scope="module")
def demo():
    job = job_from_text(DEMO.read_text(), path=DEMO, overrides=["site.cell_m=3", 'network.pitch="free"'])
    site, camera = site_for(job), camera_for(job)
    return job, site, camera


def test_the_lattice_covers_the_bounds_at_every_height_with_nadir_oblique_and_wall_photos(demo):
    job, site, camera = demo
    problem = problem_for(site, camera, job.spec.network, "coverage")
    lattice = candidate_lattice(site, camera, problem)
    assert np.all(lattice >= problem.lower) and np.all(lattice <= problem.upper)
    heights = np.unique(np.round(lattice[lattice[:, PITCH] > -80.0, AGL], 6))
    assert heights.max() == pytest.approx(problem.upper[AGL]) and heights.min() >= problem.lower[AGL]
    nadir = lattice[lattice[:, PITCH] == -90.0]
    top = nadir[nadir[:, AGL] == nadir[:, AGL].max()]
    # Top-level nadir positions span the bounds.
    assert top[:, X].min() - problem.lower[X] < 0.5 * (problem.upper[X] - problem.lower[X]) / 3
    assert problem.upper[Y] - top[:, Y].max() < 0.5 * (problem.upper[Y] - problem.lower[Y]) / 3
    obliques = lattice[(lattice[:, PITCH] > -90.0) & (lattice[:, PITCH] < -40.0)]
    assert len(np.unique(np.round(obliques[:, YAW], 6))) >= 8
    # Wall photos face a wall sample: it lies ahead of them.
    wall_cams = lattice[lattice[:, PITCH] == -30.0]
    assert wall_cams.shape[0] > 0 and (site.samples.kind == KIND_WALL).any()
    nadir_only = problem_for(site, camera, job.spec.network.model_copy(update={"pitch": "nadir"}), "coverage")
    assert np.all(candidate_lattice(site, camera, nadir_only)[:, PITCH] == -90.0)
    # A cap spreads the positions out, still over the whole bounds, every pitch kept.
    capped = candidate_lattice(site, camera, problem, max_candidates=2000)
    assert 1000 < capped.shape[0] <= 2000 < lattice.shape[0]
    assert set(np.unique(capped[:, PITCH])) == set(np.unique(lattice[:, PITCH]))
    assert capped[:, X].max() - capped[:, X].min() > 0.6 * (problem.upper[X] - problem.lower[X])


def test_greedy_on_the_demo_gives_distinct_photos_inside_the_bounds(demo):
    job, site, camera = demo
    fitness = job.spec.fitness.model_copy(update={"objective": "coverage"})
    scene = scene_for(site, camera, job.spec.camera, fitness)
    problem = problem_for(site, camera, job.spec.network.model_copy(update={"photos": 20}), "coverage")
    result = greedy(scene, problem, site, camera, threads=2)
    assert result.poses.shape == (20, 5) and len({p.tobytes() for p in result.poses}) == 20
    assert np.all(result.genomes >= problem.lower) and np.all(result.genomes <= problem.upper)
    assert np.allclose(problem.decode(result.genomes), result.poses)
    curve = [row["score"] for row in result.curve]
    assert all(b >= a for a, b in zip(curve, curve[1:]))
    assert result.candidate_bytes > 0 and result.candidates > 100


# -- the greedy network as the islands' start, and alone -------------------------------------

SMALL = [
    "site.cell_m=3",
    "network.photos=20",
    "optimizer.population=8",
    "optimizer.generations=30",
    "optimizer.islands=2",
    "optimizer.migration_interval=10",
    'optimizer.init="greedy"',
    "optimizer.local_search=0.5",
    'fitness.objective="coverage"',
]


@pytest.fixture(scope="module")
def memetic():
    job = job_from_text(DEMO.read_text(), path=DEMO, overrides=SMALL)
    site, camera = site_for(job), camera_for(job)
    scene = scene_for(site, camera, job.spec.camera, job.spec.fitness)
    problem = problem_for(site, camera, job.spec.network, job.spec.fitness.objective)
    from voar.grid import standard_grid
    from voar.inputs import grid_spec_for
    from voar.optimize.search import seed_genomes

    seeds, lattice = seed_genomes(
        job, problem, standard_grid(site, camera, grid_spec_for(job), job.spec.network), scene, site, camera, print
    )
    return job, scene, problem, seeds, lattice


def _islands(memetic, backend_cls):
    from voar.optimize.archipelago import ArchipelagoSettings, run_archipelago
    from voar.optimize.island import GASettings

    job, scene, problem, seeds, lattice = memetic
    settings = GASettings.from_spec(job.spec.optimizer)
    backend = backend_cls(scene, problem, settings, lattice)
    try:
        return run_archipelago(
            problem, settings, ArchipelagoSettings.from_spec(job.spec.optimizer), backend, seed_genomes=seeds, perturb_seeds=True
        )
    finally:
        backend.close()


def test_islands_started_from_greedy_end_no_worse_than_it_and_the_same_on_every_backend(memetic):
    from voar.optimize.backends import InProcessBackend, ThreadBackend

    job, scene, problem, seeds, _ = memetic
    greedy_score = Evaluator(scene).state(problem.decode(seeds[0])).score
    a = _islands(memetic, InProcessBackend)
    b = _islands(memetic, ThreadBackend)
    assert a.score >= greedy_score and np.array_equal(a.champion, b.champion) and a.score == b.score
    for island in a.first:
        # The greedy network, and perturbations of it that keep most of its cameras.
        assert any(np.array_equal(g, seeds[0]) for g in island.genomes)
        seed_rows = {r.tobytes() for r in seeds[0]}
        kept = [np.mean([r.tobytes() in seed_rows for r in g]) for g in island.genomes]
        assert min(kept) >= 0.85


def test_the_local_search_move_keeps_only_a_higher_score(memetic):
    from voar.optimize.island import GASettings, IslandRunner

    job, scene, problem, seeds, lattice = memetic
    # The greedy network with a few cameras drawn at random: room for the move to improve.
    start = seeds[0].copy()
    start[:4] = problem.random(np.random.default_rng(5), 4)
    poses = problem.decode(start)
    for with_lattice in (lattice, None):  # lattice proposals, or poses aimed at short samples
        runner = IslandRunner(scene, problem, GASettings.from_spec(job.spec.optimizer), with_lattice)
        state = runner.evaluator.state(poses)
        rng = np.random.default_rng(0)
        found = [runner._local_search(rng, start, state, poses, 0) for _ in range(20)]
        better = [f for f in found if f is not None]
        assert better, "twenty tries of eight proposals never raised the network's score"
        for genome, st, trial in better:
            assert st.score > state.score and st.score == Evaluator(scene).state(trial).score
            assert np.allclose(problem.decode(genome), trial) and (genome != start).any(axis=1).sum() == 1
    # The lattice's proposals are lattice candidates that see samples the network leaves short.
    runner = IslandRunner(scene, problem, GASettings.from_spec(job.spec.optimizer), lattice)
    without = runner.evaluator.state(poses[1:])
    proposed = runner._lattice_proposals(np.random.default_rng(1), without, 4)
    rows = {g.tobytes() for g in lattice.genomes}
    short = set(runner._short_samples(without.views).tolist())
    assert len(proposed) == 4 and all(g.tobytes() in rows for g in proposed)
    for g in proposed:
        k = next(i for i in range(lattice.m) if np.array_equal(lattice.genomes[i], g))
        assert short & set(lattice.index[lattice.indptr[k] : lattice.indptr[k + 1]].tolist())


def test_plan_method_greedy_writes_a_run_with_the_greedy_network(tmp_path, cli):
    code, out, err = cli(
        "plan",
        str(DEMO),
        "--method",
        "greedy",
        "--quiet",
        "--set",
        "site.cell_m=3",
        "--set",
        "network.photos=20",
        "--set",
        f"store.path={tmp_path.as_posix()!r}".replace("'", '"'),
    )
    assert code == 0, err
    assert "lazy greedy" in out
    run_dir = next(p for p in tmp_path.iterdir() if p.name.startswith("2") and p.is_dir())
    assert (run_dir / "network.csv").is_file() and (run_dir / "missions").is_dir()
    code, _, err = cli("plan", str(DEMO), "--method", "annealing", "--set", f"store.path={tmp_path.as_posix()!r}".replace("'", '"'))
    assert code == 2 and "annealing" in err


# -- the network grown in place, at survey scale ---------------------------------------------


def _grown(scene, cands, order):
    from voar.optimize.greedy import GrowingNetwork

    gains = Gains(scene, cands)
    net = GrowingNetwork(scene, len(order))
    for c in order:
        net.add(cands, int(c), gains.axes[c])
    return net, gains


@pytest.mark.parametrize("objective", ["coverage", "reconstruction"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_network_grown_in_place_holds_the_evaluators_counts(objective, seed):
    """Photo after photo, the grown network's views, sectors, pair sums, slots, photo tables
    and partner counts are the evaluator's for the same photos (some of them nadir
    neighbours, so that pairs and partners form)."""
    scene, terrain = random_scene(seed, objective=objective, sectors=5)
    problem = _problem(terrain)
    rng = np.random.default_rng(seed)
    poses = random_poses(rng, terrain, 24)
    poses[:12, 4] = -90.0
    poses[:12, :2] = poses[0, :2] + rng.uniform(-4, 4, (12, 2))
    cands = candidate_views(scene, problem, problem.encode(poses))
    order = rng.permutation(cands.m)[:14]
    net, _ = _grown(scene, cands, order)
    ev = Evaluator(scene)
    state = ev.state(cands.poses[order])
    assert np.array_equal(net.views, state.views) and np.array_equal(net.sector_counts, state.sector_counts)
    assert np.array_equal(net.occupied, state.occupied)
    if objective == "reconstruction":
        p, n = state.pairs, len(order)
        assert np.array_equal(net.pair_q, p.pair_q) and (p.pair_q > 0).sum() > 50
        assert np.array_equal(net.n_views[:n], p.n_views[:n]) and np.array_equal(net.depth[:n], p.depth[:n])
        assert np.array_equal(net.partner_counts[:n], p.partner_counts()[:n]) and net.partner_sum == int(p.partners().sum()) > 0
        assert net.sky_sum == int(p.sky.sum()) and np.array_equal(net.value, surface_credits(p.pair_q, scene.weight))
        # The same handles on every sample, perhaps in another order.
        width = max(net.slots.shape[1], p.slots.shape[1])
        pad = lambda a: np.sort(np.pad(a, ((0, 0), (0, width - a.shape[1])), constant_values=-1), axis=1)  # noqa: E731
        assert np.array_equal(pad(net.slots), pad(p.slots))


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_gains_on_the_grown_network_are_the_change_of_the_score(seed):
    """The reconstruction objective's gains scored the fast way (the grown network, photos
    sharing samples only, compiled batches on threads) equal the evaluator's score with the
    candidate minus without, two full evaluations, on random small scenes; one by one and in
    batches they are the same numbers."""
    scene, terrain = random_scene(seed, objective="reconstruction", sectors=5)
    problem = _problem(terrain)
    rng = np.random.default_rng(10 + seed)
    poses = random_poses(rng, terrain, 30)
    poses[:15, 4] = -90.0
    poses[:15, :2] = poses[0, :2] + rng.uniform(-4, 4, (15, 2))
    cands = candidate_views(scene, problem, problem.encode(poses))
    ev = Evaluator(scene)
    order = rng.permutation(cands.m)
    moved = 0
    for n in (0, 1, 5, 12):
        net, gains = _grown(scene, cands, order[:n])
        gains.on(net)
        base = ev.state(cands.poses[order[:n]]).score
        rest = np.sort(order[n:])
        batch, batch_cover = gains.many(rest, threads=2)
        for t, c in enumerate(rest):
            expected = ev.state(cands.poses[np.append(order[:n], c)]).score - base
            one = gains.of(int(c))
            assert one[0] == pytest.approx(expected, abs=1e-9 * max(abs(base), 1.0)), (n, c)
            assert batch[t] == one[0] and batch_cover[t] == one[1]
            moved += abs(expected) > 1e-6
        gains.close()
    assert moved > 20  # the gains are not all zero


def test_greedy_is_the_same_network_on_one_thread_and_two():
    scene, terrain = random_scene(4, objective="reconstruction", sectors=5)
    problem = _problem(terrain)
    rng = np.random.default_rng(4)
    poses = random_poses(rng, terrain, 60)
    poses[:30, 4] = -90.0
    cands = candidate_views(scene, problem, problem.encode(poses))
    one = greedy(scene, problem, None, CAMERA, n_photos=12, candidates=cands, threads=1)
    two = greedy(scene, problem, None, CAMERA, n_photos=12, candidates=cands, threads=2)
    assert np.array_equal(one.chosen, two.chosen) and one.score == two.score
    assert one.curve[-1]["score"] == one.score == Evaluator(scene).state(one.poses).score
    # The running score the curve holds is the sum of the gains, the exact score's up to rounding.
    for k, row in enumerate(one.curve):
        assert row["score"] == pytest.approx(Evaluator(scene).state(one.poses[: k + 1]).score, rel=1e-9, abs=1e-9)
