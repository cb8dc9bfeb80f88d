"""The reconstruction objective: numba kernels against the NumPy twin, incremental against
full evaluation, and the cases it exists for (parallax, image rotation, partners, sky)."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from tests.test_kernels import CAMERA, random_poses, random_terrain
from voar.kernels import reconstruction as rc
from voar.kernels import reference as ref
from voar.kernels.evaluator import Evaluator
from voar.kernels.scene import build_scene
from voar.site.samples import make_samples
from voar.site.terrain import TerrainGrid


def _scene(seed: int):
    terrain = random_terrain(seed)
    extent = terrain.xs_m[-1]
    samples = make_samples(terrain, shapely.box(3, 3, extent - 3, extent - 3))
    return build_scene(samples, terrain, CAMERA, far_m=30.0, objective="reconstruction"), terrain


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_score_matches_the_numpy_twin(seed):
    scene, terrain = _scene(seed)
    rng = np.random.default_rng(seed)
    poses = random_poses(rng, terrain, 10)
    # Some nadir photos on one heading, so that partners exist.
    poses[:4, 3] = 30.0
    poses[:4, 4] = -90.0
    poses[1:4, :2] = poses[0, :2] + rng.uniform(-3, 3, (3, 2))
    poses[1:4, 2] = poses[0, 2]
    state = Evaluator(scene).state(poses)
    assert state.score == pytest.approx(ref.reconstruction_score(scene, poses), rel=1e-12, abs=1e-9)
    assert state.pairs.partners().sum() > 0


def test_incremental_derive_equals_full_evaluation():
    scene, terrain = _scene(5)
    rng = np.random.default_rng(5)
    poses = random_poses(rng, terrain, 16)
    ev = Evaluator(scene)
    parent = ev.state(poses)
    for changed in (1, 2, 5):
        child = poses[rng.permutation(len(poses))].copy()
        child[:changed] = random_poses(rng, terrain, changed)
        derived = ev.derive(parent, child)
        full = Evaluator(scene).state(child)
        assert derived.score == full.score
        assert np.array_equal(derived.pairs.pair_q, full.pairs.pair_q)
        parent, poses = derived, child
    doubled = np.vstack([poses, poses[:2]])
    assert ev.derive(parent, doubled).score == Evaluator(scene).state(doubled).score
    shuffled = poses[np.random.default_rng(1).permutation(len(poses))]
    assert Evaluator(scene).state(shuffled).score == Evaluator(scene).state(poses).score


def _clustered_poses(rng, terrain, n):
    """Nadir photos on one heading in tight clusters (partners and pairs everywhere) and obliques."""
    poses = random_poses(rng, terrain, n)
    for start in range(0, n - 3, 4):
        poses[start : start + 3, 3] = 30.0
        poses[start : start + 3, 4] = -90.0
        poses[start + 1 : start + 3, :2] = poses[start, :2] + rng.uniform(-3, 3, (2, 2))
        poses[start + 1 : start + 3, 2] = poses[start, 2]
    return poses


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_child_costs_its_changed_cameras_and_scores_as_a_full_evaluation(seed):
    """Random moves of 1-5 cameras (duplicates and privacy samples included): the score read
    from the mother's tables equals a full evaluation of the child bit for bit, and so do the
    child's tables once built, along chains of children scored from children."""
    scene, terrain = _scene(seed)
    weights = np.ones(scene.n)
    weights[np.random.default_rng(seed).random(scene.n) < 0.1] = -1.5
    extent = terrain.xs_m[-1]
    scene = build_scene(
        make_samples(terrain, shapely.box(3, 3, extent - 3, extent - 3)),
        terrain,
        CAMERA,
        far_m=30.0,
        objective="reconstruction",
        weights=weights,
    )
    rng = np.random.default_rng(100 + seed)
    poses = _clustered_poses(rng, terrain, 16)
    ev = Evaluator(scene)
    mother = ev.state(poses)
    for step in range(25):
        k = int(rng.integers(1, 6))
        child = poses.copy()
        slots = rng.choice(len(poses), k, replace=False)
        moved = _clustered_poses(rng, terrain, k + 3)[:k]
        # Small moves keep pairs and partners; copies of other cameras make duplicates.
        moved[: k // 2, :2] = poses[slots[: k // 2], :2] + rng.uniform(-2, 2, (k // 2, 2))
        if step % 5 == 4:
            moved[0] = poses[(slots[0] + 1) % len(poses)]
        child[slots] = moved
        derived = ev.derive(mother, child, slots)
        full = Evaluator(scene).state(child)
        assert derived.parts == full.parts
        assert derived.score == full.score
        if step % 2 == 0:  # the child lives on: its tables are built and it becomes the mother
            assert np.array_equal(derived.pairs.pair_q, full.pairs.pair_q)
            assert np.array_equal(derived.raw_views, full.raw_views)
            assert np.array_equal(np.minimum(derived.pairs.pcount, 2)[derived.pairs.active].sum(), full.pairs.partner_sum())
            mother, poses = derived, child
    assert (mother.raw_views[scene.weight < 0] > 0).any(), "the test needs a privacy sample in view"
    assert ref.reconstruction_score(scene, poses) == pytest.approx(mother.score, rel=1e-12, abs=1e-9)


def _flat_scene(n=121, far=60.0):
    z = np.zeros((n, n))
    grid = TerrainGrid(heights_m=z, x0_m=0.0, y0_m=float(n - 1), cell_m=1.0, epsg=32612)
    samples = make_samples(grid, shapely.box(20, 20, n - 21, n - 21))
    return build_scene(samples, grid, CAMERA, far_m=far, objective="reconstruction")


def _pair_sum(scene, poses) -> float:
    state = Evaluator(scene).state(np.asarray(poses, dtype=np.float64))
    return state.pairs.pair_q.sum() / rc.Q_SCALE


def test_two_photos_from_one_spot_triangulate_nothing():
    scene = _flat_scene()
    same = _pair_sum(scene, [[60, 60, 25, 0, -90], [60, 60, 25, 0, -90]])
    apart = _pair_sum(scene, [[55, 60, 25, 0, -90], [65, 60, 25, 0, -90]])
    assert same < 0.01 * apart and apart > 0


def test_a_pair_rotated_in_the_image_plane_is_worth_less():
    scene = _flat_scene()
    aligned = _pair_sum(scene, [[55, 60, 25, 90, -90], [65, 60, 25, 90, -90]])
    turned = _pair_sum(scene, [[55, 60, 25, 90, -90], [65, 60, 25, 180, -90]])
    slight = _pair_sum(scene, [[55, 60, 25, 90, -90], [65, 60, 25, 100, -90]])
    half_turn = _pair_sum(scene, [[55, 60, 25, 90, -90], [65, 60, 25, 270, -90]])
    assert turned < 0.5 * aligned and slight == pytest.approx(aligned, rel=0.35)
    assert half_turn == pytest.approx(aligned, rel=1e-6)


def test_stereo_partners_need_overlap_and_the_same_heading():
    scene = _flat_scene()
    ev = Evaluator(scene)
    # 10 m apart at 25 m: 76 % of a 42 m footprint shared with the next photo, 52 % with the one after.
    strip = np.array([[40, 60, 25, 90, -90], [50, 60, 25, 90, -90], [60, 60, 25, 90, -90]], dtype=np.float64)
    assert list(ev.state(strip).pairs.partners()[:3]) == [1, 2, 1]
    turned = strip.copy()
    turned[1, 3] = 0.0
    assert ev.state(turned).pairs.partners()[:3].sum() == 0
    far_apart = strip + np.array([[0, 0, 0, 0, 0], [20, 0, 0, 0, 0], [40, 0, 0, 0, 0]])
    assert ev.state(far_apart).pairs.partners().sum() == 0


def test_a_photo_crowding_another_counts_against_both():
    """Two photos 2.5 m apart at 25 m (a tenth of the depth) are each other's crowders: the
    stereo step would pair them before a partner at a fifth of the depth, and measure depth
    poorly.  Each loses what a partner gives, the score falls, and the NumPy twin agrees."""
    from voar.kernels.reference import reconstruction_score

    scene = _flat_scene()
    ev = Evaluator(scene)
    strip = np.array([[40, 60, 25, 90, -90], [50, 60, 25, 90, -90], [60, 60, 25, 90, -90]], dtype=np.float64)
    crowded = np.vstack([strip, [[52.5, 60, 25, 90, -90]]])
    # Photo 1 keeps its two partners and one crowder; photo 3 has partners 0 and 2 and crowder 1.
    assert list(ev.state(crowded).pairs.partner_counts()[:4]) == [2, 1, 2, 1]
    apart = np.vstack([strip, [[55, 60, 25, 90, -90]]])  # 5 m: a fifth of the depth from photo 1
    assert ev.state(apart).pairs.partners()[3] == 2
    for net in (crowded, apart):
        assert ev.state(net).score == pytest.approx(reconstruction_score(scene, net), rel=1e-9)
    close = np.array([[50, 60, 25, 90, -90], [52.5, 60, 25, 90, -90]], dtype=np.float64)
    assert list(ev.state(close).pairs.partners()[:2]) == [-1, -1]


def test_a_pair_that_crowds_its_samples_takes_from_them():
    """Rays meeting at under CROWD_PARALLAX_DEG measure depth several times worse than wider
    ones, and the stereo step would match them first: such a pair takes from the samples it
    crowds, a wider pair adds to them, and the NumPy twin agrees."""
    from voar.kernels.reference import reconstruction_score

    scene = _flat_scene()
    # 25 m up: photos 2.5 m apart meet the ground at under 5.7 degrees, 8 m apart at 18 degrees
    # below them and at more than 8.5 degrees over most of what they share.
    assert _pair_sum(scene, [[50, 60, 25, 90, -90], [52.5, 60, 25, 90, -90]]) < 0
    assert _pair_sum(scene, [[50, 60, 25, 90, -90], [58, 60, 25, 90, -90]]) > 0
    strip = np.array([[45, 60, 25, 90, -90], [55, 60, 25, 90, -90], [65, 60, 25, 90, -90]], dtype=np.float64)
    crowded = np.vstack([strip, [[57.5, 60, 25, 90, -90]]])
    spread = np.vstack([strip, [[75, 60, 25, 90, -90]]])
    ev = Evaluator(scene)
    assert ev.state(crowded).score < ev.state(spread).score
    for net in (strip, crowded, spread):
        assert ev.state(net).score == pytest.approx(reconstruction_score(scene, net), rel=1e-9)


def test_photos_of_the_sky_are_charged():
    scene = _flat_scene()
    ev = Evaluator(scene)
    nadir = ev.camera(np.array([60, 60, 25, 0, -90.0]))
    horizon = ev.camera(np.array([60, 60, 25, 0, 0.0]))
    assert nadir.sky == 0 and horizon.sky >= rc.SKY_RAYS * rc.SKY_RAYS // 2
    assert horizon.sky == ref._sky_misses(scene, np.array([60, 60, 25, 0, 0.0]))
    with_sky = ev.state(np.array([[55, 60, 25, 90, -90], [65, 60, 25, 90, -90], [60, 60, 25, 0, 0.0]]))
    without = ev.state(np.array([[55, 60, 25, 90, -90], [65, 60, 25, 90, -90]]))
    assert with_sky.pairs.sky.sum() == horizon.sky and without.pairs.sky.sum() == 0


def test_the_parallax_table_follows_smith_et_al():
    """w1 w3 read from the table is within 1e-4 of the formulas, peaks between 15 and 35 degrees
    and is near zero for a tiny and for a very wide parallax."""
    alpha = np.radians(np.linspace(0.1, 120, 5000))
    exact = (1 / (1 + np.exp(-rc.K1 * (alpha - rc.ALPHA1)))) * (1 - 1 / (1 + np.exp(-rc.K3 * (alpha - rc.ALPHA3))))
    table = np.array([rc.parallax_weight(c, rc.PARALLAX) for c in np.cos(alpha)])
    assert np.abs(table - exact).max() < 1e-4
    peak = np.degrees(alpha[np.argmax(table)])
    assert 15 < peak < 35
    assert table[np.degrees(alpha) < 2].max() < 0.05 and table[np.degrees(alpha) > 100].max() < 0.05


def test_every_evaluation_reports_what_the_reconstruction_objective_sees():
    """``evaluate`` gives the reconstruction figures whatever objective the job scores with,
    and they agree with the reconstruction objective's own state."""
    from voar.evaluate import evaluate
    from voar.site import Site
    from voar.site.crs import LocalFrame

    n = 121
    grid = TerrainGrid(heights_m=np.zeros((n, n)), x0_m=0.0, y0_m=float(n - 1), cell_m=1.0, epsg=32612)
    aoi = shapely.box(20, 20, 100, 100)
    site = Site(
        name="flat", aoi=None, frame=LocalFrame(32612), aoi_local=aoi, terrain=grid, samples=make_samples(grid, aoi), dem_source="flat"
    )
    strip = np.array([[40, 60, 25, 90, -90], [50, 60, 25, 90, -90], [60, 60, 25, 90, -90], [60, 60, 25, 0, 0.0]], dtype=np.float64)
    from voar.config import FitnessSpec

    m = evaluate(site, CAMERA, strip, FitnessSpec(objective="coverage")).metrics
    r = evaluate(site, CAMERA, strip, FitnessSpec(objective="reconstruction")).metrics
    for key in ("reconstructability", "photos_with_partner", "photos_with_two_partners", "sky_share", "overlap_rotation_deg"):
        assert m[key] == pytest.approx(r[key], rel=1e-12), key
    assert m["photos_with_partner"] == 0.75 and m["photos_with_two_partners"] == 0.25
    assert 0.0 < m["reconstructability"] < 1.0 and m["sky_share"] > 0.1
    assert m["overlap_rotation_deg"] == 0.0


def test_pairs_whose_optical_axes_part_too_far_are_worth_nothing():
    """Two obliques looking at one spot from opposite sides share a parallax the heuristic likes,
    but their axes are 90 degrees apart: a rectified stereo pair gets nothing from them."""
    scene = _flat_scene()
    near = _pair_sum(scene, [[55, 60, 25, 90, -80], [65, 60, 25, 90, -80]])
    opposite = _pair_sum(scene, [[40, 60, 20, 90, -45], [80, 60, 20, 270, -45]])
    assert near > 0 and opposite == 0.0


def test_a_pair_whose_baseline_leaves_the_image_plane_is_worth_less():
    """Two nadir photos 10 m apart at one height, and the same with one photo 6 m higher: the
    second pair's baseline leaves the image plane by 31 degrees, so both images must be turned
    to rectify them, and the stereo step matches less (benchmarks/stereo_pairs.py)."""
    scene = _flat_scene()
    level = _pair_sum(scene, [[55, 60, 25, 90, -90], [65, 60, 25, 90, -90]])
    stepped = _pair_sum(scene, [[55, 60, 25, 90, -90], [65, 60, 31, 90, -90]])
    assert 0 < stepped < 0.5 * level
    nadir = rc.camera_axes(90.0, -90.0)
    at = np.array([0.0, 0.0, 0.0])
    assert rc.baseline_weight(at, nadir, np.array([10.0, 0.0, 0.0]), nadir) == pytest.approx(1.0)
    assert rc.baseline_weight(at, nadir, np.array([10.0, 0.0, 10.0 * np.tan(np.radians(20.0))]), nadir) == pytest.approx(0.5)
    assert rc.baseline_weight(at, nadir, np.array([0.0, 0.0, 10.0]), nadir) == 0.0


def test_converging_axes_cost_a_pair_its_credit_on_walls_only():
    """The axes' angle is charged on wall samples (normal within WALL_NZ of the horizontal),
    where converging obliques had scored walls the model does not reconstruct; the ground
    and roofs keep a converging pair's full credit."""
    a, b = np.array([-5.0, -20.0, 2.0]), np.array([5.0, -20.0, 2.0])
    table = rc.PARALLAX

    def q(normal, axes_w):
        return rc.pair_credit(0.0, 0.0, 0.0, *normal, a, b, 1.0, axes_w, 45.0, table)

    wall, slope = (0.0, -1.0, 0.0), (0.0, -0.97, 0.2431)
    assert q(wall, 1.0) > 0 and q(wall, 0.5) == pytest.approx(0.5 * q(wall, 1.0), abs=1)
    assert q(slope, 0.5) == q(slope, 1.0) > 0
    axes = np.array([rc.camera_axes(90.0, -90.0), rc.camera_axes(90.0, -75.0), rc.camera_axes(90.0, -60.0)])
    assert rc.axes_weight(axes[0], axes[0]) == 1.0
    assert rc.axes_weight(axes[0], axes[1]) == pytest.approx(0.5)
    assert rc.axes_weight(axes[0], axes[2]) == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize(
    "case, pair",
    [
        ("axes 35 degrees apart", [[120, 120, 25, 90, -90], [122, 120, 25, 90, -55]]),
        ("baseline 0.02 of the depth", [[120, 120, 25, 90, -90], [120.5, 120, 25, 90, -90]]),
        ("baseline 1.14 of the depth, 63 % shared", [[100, 120, 25, 90, -76], [140, 120, 25, 270, -76]]),
        ("partner along the optical axis", [[120, 120, 25, 90, -90], [120, 120, 10, 90, -90]]),
        ("27 % shared", [[110, 120, 25, 90, -90], [140, 120, 25, 90, -90]]),
    ],
)
def test_pairs_the_stereo_step_would_not_match_earn_nothing(case, pair):
    """Pairs the dense step would not take as partners (its rules) earn nothing, while pairs
    just inside each limit earn credit."""
    scene = _flat_scene(n=241)
    assert _pair_sum(scene, pair) == 0.0, case
    inside = (
        [[120, 120, 25, 90, -90], [128, 120, 25, 90, -90]],
        [[104, 120, 25, 90, -76], [136, 120, 25, 270, -76]],
        [[112, 120, 25, 90, -90], [138, 120, 25, 90, -90]],
    )
    assert all(_pair_sum(scene, p) > 0 for p in inside)


def test_overlap_rotations_are_those_of_overlapping_pairs_only():
    """Three nadir photos over one spot, one turned 30 degrees, and a fourth far away: the
    report's rotations are the three overlapping pairs' (0, 30, 30), none with the far photo."""
    scene = _flat_scene()
    poses = [[60, 60, 25, 90, -90], [62, 60, 25, 90, -90], [61, 61, 25, 120, -90], [25, 25, 6, 45, -90]]
    pairs = Evaluator(scene).state(np.asarray(poses, dtype=np.float64)).pairs
    got = np.sort(rc.overlap_rotations(pairs.active, pairs.shared, pairs.n_views, pairs.cam_axes))
    assert got == pytest.approx([0.0, 30.0, 30.0], abs=1e-6)


def test_sample_value_rises_with_every_pair_and_pays_most_for_the_first():
    """The credit is concave in h, keeps rising past the first good pairs, and matches its twin."""
    h = np.linspace(0.0, 6.0, 61)
    v = np.array([rc.sample_value(x) for x in h])
    gains = np.diff(v)
    assert v[0] == 0.0 and v[-1] < 1.0
    assert (gains > 0).all() and (np.diff(gains) < 0).all()
    assert rc.sample_value(2.0) - rc.sample_value(1.0) > 0.15  # a single 1 - exp(-h / 0.5) gives 0.12
    assert [ref._sample_value(x) for x in h] == pytest.approx(v, rel=1e-12)
    fixed = np.round(h * rc.Q_SCALE).astype(np.int64)
    assert rc.sample_values(fixed) == pytest.approx([rc.sample_value(q / rc.Q_SCALE) for q in fixed], rel=1e-12)
