"""The grid with oblique orbits: the baseline a careful pilot flies over structures."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from voar.camera import get_camera
from voar.config import FitnessSpec, GridSpec, NetworkSpec
from voar.evaluate import evaluate
from voar.grid import standard_grid
from voar.obliques import grid_with_obliques, site_structures
from voar.site import Site
from voar.site.crs import LocalFrame
from voar.site.samples import make_samples
from voar.site.terrain import TerrainGrid

CAMERA = get_camera("dji-phantom-4-rtk")
NET = NetworkSpec(photos=60, min_agl_m=10.0, max_agl_m=40.0)


@pytest.fixture(scope="module")
def blocks():
    """160 x 120 m of flat ground: two 10 x 10 x 6 m buildings and a 100 m long retaining wall."""
    n_x, n_y, cell = 161, 121, 1.0
    gx, gy = np.meshgrid(np.arange(n_x) * cell, (n_y - 1) * cell - np.arange(n_y) * cell)
    z = np.zeros((n_y, n_x))
    z[(np.abs(gx - 50.5) < 5) & (np.abs(gy - 60.5) < 5)] = 6.0
    z[(np.abs(gx - 110.5) < 5) & (np.abs(gy - 60.5) < 5)] = 6.0
    z[(gy < 20)] += 3.0  # a terrace along the south edge, 3 m up
    terrain = TerrainGrid(heights_m=z, x0_m=0.0, y0_m=(n_y - 1) * cell, cell_m=cell, epsg=32612)
    aoi = shapely.box(20, 10, 140, 110)
    return Site(
        name="blocks",
        aoi=None,
        frame=LocalFrame(32612),
        aoi_local=aoi,
        terrain=terrain,
        samples=make_samples(terrain, aoi),
        dem_source="synthetic",
    )


def test_structures_are_the_buildings_largest_first(blocks):
    found = site_structures(blocks)
    centres = [s.centre_xy for s in found if s.radius_m < 20]
    assert len(centres) == 2
    xs = sorted(c[0] for c in centres)
    assert abs(xs[0] - 50.5) < 1 and abs(xs[1] - 110.5) < 1 and all(abs(c[1] - 60.5) < 1 for c in centres)


def test_orbits_look_at_each_building_from_all_round(blocks):
    spec = GridSpec(photos=60)
    plan = grid_with_obliques(blocks, CAMERA, spec, NET, far_m=45.0)
    obliques = plan.poses[plan.line < 0]
    assert len(obliques) == 16  # two buildings x 8; the terrace is too long to orbit
    assert abs(plan.n - 60) <= 6  # the grid photo count is the nearest its altitude gives
    for centre in ((50.5, 60.5), (110.5, 60.5)):
        ring = obliques[np.abs(obliques[:, 0] - centre[0]) < 30]
        assert len(ring) == 8
        bearing = np.degrees(np.arctan2(centre[0] - ring[:, 0], centre[1] - ring[:, 1])) % 360
        assert np.allclose((bearing - ring[:, 3] + 180) % 360 - 180, 0, atol=1e-6)  # each faces its building
        around = np.sort(np.degrees(np.arctan2(ring[:, 0] - centre[0], ring[:, 1] - centre[1])) % 360)
        assert np.allclose(np.diff(around), 45.0, atol=1e-6)
        assert np.all(ring[:, 4] < -20) and np.all(ring[:, 4] >= -45.0 - 1e-9)


def test_obliques_see_the_walls_the_grid_misses(blocks):
    fitness = FitnessSpec()
    grid = standard_grid(blocks, CAMERA, GridSpec(photos=60), NET)
    with_obliques = grid_with_obliques(blocks, CAMERA, GridSpec(photos=60), NET, far_m=45.0)
    plain = evaluate(blocks, CAMERA, grid.poses, fitness).metrics
    orbit = evaluate(blocks, CAMERA, with_obliques.poses, fitness).metrics
    assert orbit["wall_functional_coverage"] > plain["wall_functional_coverage"] + 0.05


def test_a_site_without_structures_gets_the_plain_grid():
    terrain = TerrainGrid(heights_m=np.zeros((101, 101)), x0_m=0.0, y0_m=100.0, cell_m=1.0, epsg=32612)
    aoi = shapely.box(10, 10, 90, 90)
    site = Site(
        name="flat",
        aoi=None,
        frame=LocalFrame(32612),
        aoi_local=aoi,
        terrain=terrain,
        samples=make_samples(terrain, aoi),
        dem_source="flat",
    )
    plan = grid_with_obliques(site, CAMERA, GridSpec(photos=30), NET)
    assert np.array_equal(plan.poses, standard_grid(site, CAMERA, GridSpec(photos=30), NET).poses)


def test_voar_grid_flies_the_orbits_and_refuses_a_bad_count(cli, tmp_path):
    from pathlib import Path

    import pandas as pd

    job = Path(__file__).parents[1] / "jobs" / "synthetic-blocks.toml"
    out = tmp_path / "grid.csv"
    code, stdout, _ = cli("grid", job, "--obliques", "8", "--poses-out", out, "--json")
    assert code == 0
    poses = pd.read_csv(out)
    assert (poses["pitch_deg"] > -90).sum() == 24  # three structures, 8 photos each
    code, _, err = cli("grid", job, "--obliques", "-3", "--poses-out", tmp_path / "bad.csv")
    assert code == 2 and not (tmp_path / "bad.csv").exists()


def test_the_five_direction_grid_sees_each_grid_point_straight_down_and_from_four_sides(blocks):
    from voar.kernels.reference import camera_axes
    from voar.obliques import five_direction_grid

    plan = five_direction_grid(blocks, CAMERA, GridSpec(photos=60), NET)
    assert plan.poses.shape == (60, 5)
    nadir, oblique = plan.poses[::5], plan.poses.reshape(12, 5, 5)[:, 1:].reshape(-1, 5)
    assert (nadir[:, 4] == -90.0).all()
    # Each oblique looks at its nadir photo's ground point from one side, 45 degrees down on flat ground.
    target = np.repeat(np.column_stack([nadir[:, :2], blocks.terrain.height_at(nadir[:, 0], nadir[:, 1])]), 4, axis=0)
    to_target = target - oblique[:, :3]
    to_target /= np.linalg.norm(to_target, axis=1, keepdims=True)
    axes = np.array([camera_axes(yaw, pitch)[0] for yaw, pitch in oblique[:, 3:]])
    assert (np.einsum("ij,ij->i", axes, to_target) > np.cos(np.radians(0.5))).all()
    over_flat = blocks.terrain.height_at(oblique[:, 0], oblique[:, 1]) < 0.5
    assert np.allclose(oblique[over_flat, 4], -45.0, atol=0.5)
    turns = (plan.poses.reshape(12, 5, 5)[:, 1:, 3] - nadir[:, 3:4]) % 360.0
    assert np.allclose(turns, [0.0, 90.0, 180.0, 270.0])
    # A count that is not a multiple of five drops the last points' obliques, never a nadir photo.
    odd = five_direction_grid(blocks, CAMERA, GridSpec(photos=62), NET)
    points = standard_grid(blocks, CAMERA, GridSpec(photos=13), NET).poses.shape[0]
    assert odd.poses.shape[0] == 62 and (odd.poses[:, 4] == -90.0).sum() == points >= 13
