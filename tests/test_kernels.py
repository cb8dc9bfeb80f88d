"""Numba kernels against their NumPy twins (voar/kernels/reference.py), plus analytic cases.

The same file runs again under NUMBA_DISABLE_JIT=1 (see test_kernels_without_jit), so scenes
are kept small enough for plain Python.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import shapely

from voar.camera import get_camera
from voar.kernels import reference as ref
from voar.kernels.evaluator import Evaluator
from voar.kernels.scene import build_scene
from voar.kernels.visibility import camera_views
from voar.site.samples import make_samples
from voar.site.terrain import TerrainGrid

CAMERA = get_camera("gopro-hero3-black-12mp")
JIT_DISABLED = os.environ.get("NUMBA_DISABLE_JIT") == "1"


def random_terrain(seed: int, n: int = 41, cell: float = 1.0) -> TerrainGrid:
    """Hills plus boxes and hollow cylinders on a small grid."""
    rng = np.random.default_rng(seed)
    xs = np.arange(n) * cell
    gx, gy = np.meshgrid(xs, xs[::-1])
    z = 100.0 + rng.uniform(1, 4) * np.sin(gx / rng.uniform(6, 15)) * np.cos(gy / rng.uniform(6, 15))
    for _ in range(3):
        x0, y0 = rng.uniform(5, n * cell - 10, 2)
        w, h = rng.uniform(2, 7, 2)
        z = np.where((gx > x0) & (gx < x0 + w) & (gy > y0) & (gy < y0 + h), z + rng.uniform(2, 8), z)
    for _ in range(2):
        cx, cy = rng.uniform(8, n * cell - 8, 2)
        r = np.hypot(gx - cx, gy - cy)
        radius = rng.uniform(2, 5)
        z = np.where((r < radius) & (r > radius - 1.2 * cell), z + rng.uniform(2, 5), z)
    return TerrainGrid(heights_m=z, x0_m=0.0, y0_m=float(xs[-1]), cell_m=cell, epsg=32612)


def random_scene(seed: int, **kw):
    terrain = random_terrain(seed)
    extent = terrain.xs_m[-1]
    aoi = shapely.box(3, 3, extent - 3, extent - 3)
    samples = make_samples(terrain, aoi)
    return build_scene(samples, terrain, CAMERA, far_m=kw.pop("far_m", 30.0), **kw), terrain


def random_poses(rng, terrain, n):
    extent = terrain.xs_m[-1]
    x = rng.uniform(0, extent, n)
    y = rng.uniform(0, extent, n)
    z = terrain.height_at(x, y) + rng.uniform(4, 20, n)
    yaw = rng.uniform(0, 360, n)
    pitch = rng.uniform(-90, -10, n)
    return np.column_stack([x, y, z, yaw, pitch])


def sorted_views(views):
    o = np.argsort(views.index)
    return views.index[o], views.sector[o], views.dist_m[o]


SEEDS = [0, 1, 2] if JIT_DISABLED else list(range(8))


@pytest.mark.parametrize("seed", SEEDS)
def test_visibility_matches_reference_exactly(seed):
    scene, terrain = random_scene(seed, sectors=5)
    rng = np.random.default_rng(100 + seed)
    seen = 0
    for pose in random_poses(rng, terrain, 6 if JIT_DISABLED else 25):
        k_index, k_sector, k_dist = sorted_views(camera_views(scene, pose))
        r_index, r_sector, r_dist = ref.camera_views(scene, pose)
        assert np.array_equal(k_index, r_index)
        assert np.array_equal(k_sector, r_sector)
        assert np.array_equal(k_dist, r_dist)
        seen += k_index.size
    assert seen > 0


@pytest.mark.parametrize("seed", SEEDS[:4])
@pytest.mark.parametrize("sectors, cap, objective", [(5, 0, "thesis"), (3, 0, "thesis"), (5, 4, "thesis"), (5, 0, "coverage")])
def test_score_and_coverage_match_reference(seed, sectors, cap, objective):
    scene, terrain = random_scene(seed, sectors=sectors, views_cap=cap, objective=objective)
    poses = random_poses(np.random.default_rng(seed), terrain, 8 if JIT_DISABLED else 30)
    ev = Evaluator(scene)
    state = ev.state(poses)
    counts = ref.network_counts(scene, poses)  # the reference's visibility is the slow part: once
    assert state.score == ref.score(scene, poses, counts)
    views, sector_counts = counts
    assert np.array_equal(state.views, views)
    assert np.array_equal(state.sector_counts, sector_counts)
    got = ev.metrics(state)
    want = ref.coverage(scene, poses, counts)
    for key, value in want.items():
        assert got[key] == pytest.approx(value, rel=1e-12), key
    assert state.score > 0


def test_privacy_weights_subtract_when_seen():
    scene, terrain = random_scene(3)
    poses = random_poses(np.random.default_rng(3), terrain, 10)
    weights = np.ones(scene.n)
    weights[: scene.n // 4] = -2.0
    private = build_scene(
        make_samples(terrain, shapely.box(3, 3, terrain.xs_m[-1] - 3, terrain.xs_m[-1] - 3)),
        terrain,
        CAMERA,
        far_m=30.0,
        weights=weights,
    )
    state = Evaluator(private).state(poses)
    assert state.score == ref.score(private, poses)
    views, _ = ref.network_counts(private, poses)
    assert (views[private.weight < 0] > 0).any(), "the test needs a privacy sample in view"
    assert state.score < Evaluator(scene).state(poses).score


def test_privacy_samples_follow_their_own_scene_and_overflight_rules_poses_out():
    """Privacy samples appended to a scene are seen under the privacy scene's rules (longer
    range, any facing view), not the survey's; a pose over the overflight zone sees the last one.
    The compiled kernel, the NumPy reference and the evaluator's score agree."""
    from types import SimpleNamespace

    scene, terrain = random_scene(11)
    x1 = terrain.xs_m[-1]
    zone = shapely.box(x1 * 0.6, x1 * 0.6, x1 - 2, x1 - 2)
    samples = make_samples(terrain, zone)
    privacy = build_scene(samples, terrain, CAMERA, near_m=0.01, far_m=70.0, max_incidence_deg=90.0)
    private = SimpleNamespace(
        xyz=np.vstack([samples.xyz, samples.xyz.mean(axis=0)]),
        normal=np.vstack([samples.normal, [0, 0, 1.0]]),
        weight=np.full(samples.n + 1, -5.0),
    )
    base = make_samples(terrain, shapely.box(3, 3, x1 - 3, x1 - 3))
    both = build_scene(base, terrain, CAMERA, far_m=30.0, private=private, privacy=privacy, overflight=zone)
    assert both.n == base.n + samples.n + 1 and both.overflight_index == both.n - 1
    rng = np.random.default_rng(11)
    poses = random_poses(rng, terrain, 25)
    poses[0, :2] = zone.centroid.x, zone.centroid.y
    seen_private = 0
    for pose in poses:
        fast = camera_views(both, pose)
        slow_index, _, slow_dist = ref.camera_views(both, pose)
        order = np.argsort(fast.index)
        np.testing.assert_array_equal(fast.index[order], np.sort(slow_index))
        np.testing.assert_allclose(fast.dist_m[order], slow_dist[np.argsort(slow_index)])
        private_views = fast.index[fast.index >= base.n]
        seen_private += private_views.size
        # Every privacy view is the privacy scene's own.
        np.testing.assert_array_equal(
            np.sort(private_views[private_views < both.overflight_index] - base.n),
            np.sort(privacy.order[camera_views(privacy, pose).index]),
        )
    assert both.overflight_index in camera_views(both, poses[0]).index
    assert seen_private > samples.n // 10, "the test needs private points in view"
    assert Evaluator(both).state(poses).score == ref.score(both, poses)


def test_cameras_shuffled_give_the_same_score():
    scene, terrain = random_scene(4)
    poses = random_poses(np.random.default_rng(4), terrain, 12)
    ev = Evaluator(scene)
    a = ev.state(poses)
    b = ev.state(poses[np.random.default_rng(9).permutation(len(poses))])
    assert a.score == b.score
    assert np.array_equal(a.views, b.views)


def test_incremental_derive_equals_full_evaluation():
    scene, terrain = random_scene(5)
    rng = np.random.default_rng(5)
    poses = random_poses(rng, terrain, 20)
    ev = Evaluator(scene)
    parent = ev.state(poses)
    for changed in (1, 2, 3, 7):
        child = poses[rng.permutation(len(poses))].copy()
        child[:changed] = random_poses(rng, terrain, changed)
        derived = ev.derive(parent, child)
        full = Evaluator(scene).state(child)
        assert derived.score == full.score
        assert np.array_equal(derived.views, full.views)
        assert np.array_equal(derived.sector_counts, full.sector_counts)
    # Duplicated cameras count twice, and removing one copy keeps the other.
    doubled = np.vstack([poses, poses[:1]])
    assert np.array_equal(ev.derive(parent, doubled).views, Evaluator(scene).state(doubled).views)


@pytest.mark.parametrize("objective, cap, private", [("coverage", 0, False), ("thesis", 0, False), ("thesis", 4, True)])
def test_chains_of_derived_networks_keep_the_exact_score_and_build_the_right_counts(objective, cap, private):
    """A derived state holds only its score and its changes until its counts are read; a chain
    of them (children of children, as generations make) scores exactly as full evaluations."""
    scene, terrain = random_scene(7, objective=objective, views_cap=cap, sectors=5)
    if private:
        weights = np.ones(scene.n)
        weights[: scene.n // 5] = -1.5
        scene = build_scene(
            make_samples(terrain, shapely.box(3, 3, terrain.xs_m[-1] - 3, terrain.xs_m[-1] - 3)),
            terrain,
            CAMERA,
            far_m=30.0,
            weights=weights,
            objective=objective,
            views_cap=cap,
            sectors=5,
        )
    rng = np.random.default_rng(7)
    poses = random_poses(rng, terrain, 6 if JIT_DISABLED else 15)
    ev = Evaluator(scene)
    states = [ev.state(poses)]
    for step in range(3 if JIT_DISABLED else 8):
        child = poses.copy()
        which = rng.choice(len(poses), size=1 + step % 3, replace=False)
        child[which] = random_poses(rng, terrain, which.size)
        derived = ev.derive(states[-1], child, which)
        full = Evaluator(scene).state(child)
        assert derived.score == full.score and derived.fixed == full.fixed
        states.append(derived)
        poses = child
    for state in reversed(states[1:]):  # built last-first: each from a base built on demand
        assert np.array_equal(state.views, Evaluator(scene).state(np.array([np.frombuffer(k) for k in state.keys])).views)


def test_population_results_do_not_depend_on_threads():
    scene, terrain = random_scene(6)
    rng = np.random.default_rng(6)
    population = np.stack([random_poses(rng, terrain, 10) for _ in range(6)])
    one = [s.score for s in Evaluator(scene).evaluate_population(population, threads=1)]
    ev = Evaluator(scene)
    two = [s.score for s in ev.evaluate_population(population, threads=2)]
    ev.close()
    assert one == two


def _flat(n=81, cell=1.0, z0=50.0):
    z = np.full((n, n), z0)
    return TerrainGrid(heights_m=z, x0_m=0.0, y0_m=(n - 1) * cell, cell_m=cell, epsg=32612)


def test_nadir_footprint_on_flat_ground_is_the_analytic_rectangle():
    terrain = _flat()
    samples = make_samples(terrain, shapely.box(0.5, 0.5, 79.5, 79.5))
    scene = build_scene(samples, terrain, CAMERA, far_m=200.0, max_incidence_deg=89.0)
    h = 15.0
    pose = np.array([40.2, 39.7, 50.0 + h, 0.0, -90.0])
    index, _, _ = sorted_views(camera_views(scene, pose))
    x, y = scene.xyz[:, 0], scene.xyz[:, 1]
    half_w = h * math.tan(math.radians(CAMERA.hfov_deg) / 2)
    half_h = h * math.tan(math.radians(CAMERA.vfov_deg) / 2)
    inside = (np.abs(x - 40.2) <= half_w) & (np.abs(y - 39.7) <= half_h)
    assert np.array_equal(index, np.nonzero(inside)[0])
    # Image width runs east-west at yaw 0; at yaw 90 the footprint turns.
    turned, _, _ = sorted_views(camera_views(scene, np.array([40.2, 39.7, 50.0 + h, 90.0, -90.0])))
    inside_turned = (np.abs(y - 39.7) <= half_w) & (np.abs(x - 40.2) <= half_h)
    assert np.array_equal(turned, np.nonzero(inside_turned)[0])


def test_a_wall_hides_the_ground_behind_it():
    n = 61
    z = np.zeros((n, n))
    z[:, 30] = 10.0  # a 10 m wall, one cell thick, along x = 30
    terrain = TerrainGrid(heights_m=z, x0_m=0.0, y0_m=n - 1.0, cell_m=1.0, epsg=32612)
    samples = make_samples(terrain, shapely.box(0.5, 0.5, 59.5, 59.5))
    scene = build_scene(samples, terrain, CAMERA, far_m=100.0, max_incidence_deg=89.0)
    pose = np.array([20.0, 30.0, 5.0, 90.0, -5.0])  # low, looking east at the wall
    index, _, _ = ref.camera_views(scene, pose)
    k_index, _, _ = sorted_views(camera_views(scene, pose))
    assert np.array_equal(index, k_index)
    xyz = scene.xyz[k_index]
    behind = xyz[:, 0] > 31.5
    # From 5 m up and 10 m before a 10 m wall, ground within ~10 m behind it is hidden.
    assert not np.any(behind & (xyz[:, 2] < 0.5) & (xyz[:, 0] < 40.0))
    assert np.any(xyz[:, 0] < 29.5)
    # Without occlusion the same ground is seen.
    open_scene = build_scene(samples, terrain, CAMERA, far_m=100.0, max_incidence_deg=89.0, occlusion=False)
    open_index, _, _ = sorted_views(camera_views(open_scene, pose))
    open_xyz = open_scene.xyz[open_index]
    assert np.any((open_xyz[:, 0] > 31.5) & (open_xyz[:, 0] < 40.0))


def test_skipping_cells_below_the_ray_changes_no_visibility_set():
    """On Amsterdam's 0.5 m buildings (a third of the cells hold a step, whose tilted pixels
    rise above their nodes) a line of sight that skips each cell it clears by
    ``Scene.cell_max`` sees exactly what one testing every cell sees."""
    import dataclasses

    from voar.config import load_job
    from voar.inputs import camera_for, site_for
    from voar.kernels.scene import scene_for
    from voar.optimize.problem import problem_for

    job = load_job(Path(__file__).parents[1] / "jobs" / "demo-mill.toml", ['site.demo="amsterdam-ahn3"', "network.photos=40"])
    site, camera = site_for(job), camera_for(job)
    scene = scene_for(site, camera, job.spec.camera, job.spec.fitness)
    every_cell = dataclasses.replace(scene, cell_max=np.full_like(scene.cell_max, np.inf))
    problem = problem_for(site, camera, job.spec.network)
    seen = 0
    for pose in problem.decode(problem.random(np.random.default_rng(3), 3 if JIT_DISABLED else 200)):
        skipped, tested = camera_views(scene, pose), camera_views(every_cell, pose)
        assert np.array_equal(skipped.index, tested.index) and np.array_equal(skipped.dist_m, tested.dist_m)
        seen += skipped.n
    assert seen > 0


def test_the_line_of_sight_meets_a_step_as_a_vertical_face():
    """A 6 m step between columns 10 and 11 stands as a face at x = 10.5, not the bilinear ramp."""
    from voar.kernels.scene import BLOCK_CELLS
    from voar.kernels.visibility import _line_of_sight

    z = np.zeros((21, 21))
    z[:, 11:] = 6.0
    terrain = TerrainGrid(heights_m=z, x0_m=0.0, y0_m=20.0, cell_m=1.0, epsg=32612)
    samples = make_samples(terrain, shapely.box(1, 1, 19, 19))
    scene = build_scene(samples, terrain, CAMERA)
    cases = [
        # (start, camera, clear): the ramp would hide the first and show the last.
        ((10.4, 10.0, 0.05), (2.0, 10.0, 30.0), True),
        ((9.0, 10.0, 0.1), (16.0, 10.0, 4.0), False),
        ((9.0, 10.0, 0.1), (16.0, 10.0, 28.6), True),
        ((9.0, 10.0, 0.1), (16.0, 10.0, 27.2), False),
    ]
    for start, cam, clear in cases:
        kernel = _line_of_sight(
            *start,
            *cam,
            scene.heights,
            scene.surface_arrays,
            scene.gx0,
            scene.gy0,
            scene.cell,
            scene.block_max,
            BLOCK_CELLS,
            scene.cell_max,
            scene.zmax,
            scene.step_m,
        )
        twin = ref.line_of_sight(
            np.array([start]), np.array(cam), scene.heights, scene.gx0, scene.gy0, scene.cell, scene.step_m, scene.surface
        )[0]
        assert kernel == twin == clear, (start, cam)
    # The wall's samples stand on that face, facing west.
    wall = samples.kind == 2
    assert np.allclose(samples.xyz[wall, 0], 10.5) and np.allclose(samples.normal[wall], [-1.0, 0.0, 0.0])


def test_sample_exactly_at_the_far_limit():
    terrain = _flat(n=21, z0=0.0)
    samples = make_samples(terrain, shapely.box(9.5, 9.5, 10.5, 10.5))  # one node at (10, 10)
    assert samples.n == 1
    for far, seen in [(25.0, True), (np.nextafter(25.0, 0.0), False)]:
        scene = build_scene(samples, terrain, CAMERA, far_m=far, near_m=1.0)
        views = camera_views(scene, np.array([10.0, 10.0, 25.0, 0.0, -90.0]))
        assert (views.n == 1) == seen, far


def test_incidence_limit():
    terrain = _flat(n=41, z0=0.0)
    samples = make_samples(terrain, shapely.box(19.5, 19.5, 20.5, 20.5))
    # Camera 10 m up, 10 m east of the sample: incidence 45 degrees, pointing at it.
    pose = np.array([30.0, 20.0, 10.0, 270.0, -45.0])
    assert camera_views(build_scene(samples, terrain, CAMERA, max_incidence_deg=46.0), pose).n == 1
    assert camera_views(build_scene(samples, terrain, CAMERA, max_incidence_deg=44.0), pose).n == 0


def test_azimuth_sectors():
    terrain = _flat(n=41, z0=0.0)
    samples = make_samples(terrain, shapely.box(19.5, 19.5, 20.5, 20.5))
    scene = build_scene(samples, terrain, CAMERA, sectors=4, max_incidence_deg=80.0)
    # Cameras north-east, south-east, south-west, north-west of the sample, each looking at it.
    for (dx, dy), expected in [((5, 5), 0), ((5, -5), 1), ((-5, -5), 2), ((-5, 5), 3)]:
        yaw = math.degrees(math.atan2(-dx, -dy)) % 360
        pitch = -math.degrees(math.atan2(8.0, math.hypot(dx, dy)))
        views = camera_views(scene, np.array([20 + dx, 20 + dy, 8.0, yaw, pitch]))
        assert views.n == 1 and views.sector[0] == expected


def test_non_finite_pose_is_an_error():
    from voar.errors import VoarError

    scene, _ = random_scene(0)
    with pytest.raises(VoarError, match="not finite"):
        camera_views(scene, np.array([1.0, 2.0, np.nan, 0.0, -90.0]))


@pytest.mark.skipif(JIT_DISABLED, reason="this test starts the no-JIT run itself")
def test_kernels_without_jit():
    """The kernel tests pass with numba's JIT disabled (plain Python kernels)."""
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    here = Path(__file__).parent
    result = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", str(here / "test_kernels.py")],
        env=env,
        cwd=here.parent,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-2000:]
    assert " passed" in result.stdout


@pytest.mark.parametrize("seed", SEEDS[:3])
def test_poses_sharing_a_centre_see_what_each_sees_alone(seed):
    from voar.kernels.visibility import shared_centre_views

    scene, terrain = random_scene(seed, sectors=5)
    rng = np.random.default_rng(300 + seed)
    for centre in random_poses(rng, terrain, 3 if JIT_DISABLED else 6):
        group = np.repeat(centre[None], 7, axis=0)
        group[:, 3] = rng.uniform(0, 360, 7)
        group[:, 4] = rng.uniform(-90, -5, 7)
        for pose, shared in zip(group, shared_centre_views(scene, group)):
            alone = camera_views(scene, pose)
            assert np.array_equal(shared.index, alone.index)
            assert np.array_equal(shared.sector, alone.sector)
            assert np.array_equal(shared.dist_m, alone.dist_m)
