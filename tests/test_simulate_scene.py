"""The true scenes, the renderer's camera model and the visibility check, against independent references."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("embreex")

from voar.config import job_from_text  # noqa: E402
from voar.kernels.reference import camera_axes  # noqa: E402
from voar.simulate.render import RayCaster, intrinsics_for, pixel_rays, world_to_camera  # noqa: E402
from voar.simulate.scene import CLASS_GROUND, CLASS_ROOF, CLASS_WALL  # noqa: E402
from voar.simulate.truth import raster_scene, true_scene  # noqa: E402
from voar.site.mill import mill_heights  # noqa: E402


@pytest.fixture(scope="module")
def mill_site():
    from voar.pipeline import site_for

    return site_for(job_from_text('name = "m"\n[site]\ndemo = "tintic-mill"\n'))


@pytest.fixture(scope="module")
def mill_truth(mill_site):
    return true_scene(mill_site)


def _heights_from_above(caster, x, y, top=2000.0):
    origins = np.stack([x, y, np.full_like(x, top)], axis=1)
    dist, face = caster.cast(origins, np.tile([0.0, 0.0, -1.0], (x.size, 1)))
    return top - dist, face


def test_mill_scene_is_the_surface_the_dsm_is_rasterised_from(mill_site, mill_truth):
    caster = RayCaster(mill_truth)
    rng = np.random.default_rng(1)
    x0, y0, x1, y1 = mill_site.aoi_local.bounds
    x, y = rng.uniform(x0, x1, 100_000), rng.uniform(y0, y1, 100_000)
    z, face = _heights_from_above(caster, x, y)
    assert (face >= 0).all()
    err = np.abs(z - mill_heights(x, y))
    # Smooth ground within millimetres (0.5 m heightfield); rays on the very edge of concrete
    # (a polygonal ring, a box edge) may land either side: a handful of points.
    assert np.percentile(err, 99.9) < 0.01
    assert (err > 0.05).mean() < 1e-3


def test_mill_scene_classes_normals_and_elements(mill_truth):
    from voar.site.mill import mill_features

    normals = mill_truth.face_normals()
    cls = mill_truth.face_class
    assert np.all(normals[cls == CLASS_GROUND, 2] > 0.5)
    assert np.all(normals[cls == CLASS_ROOF, 2] > 0.99)
    assert np.all(np.abs(normals[cls == CLASS_WALL, 2]) < 0.5)
    names = {e.name for e in mill_truth.elements}
    measured = {f["name"] for f in mill_features() if f["truth_cm"] is not None}
    assert names == measured and len(names) == 11  # 5 vessels, 3 walls, 3 stem walls of table 5.1
    tank = next(e for e in mill_truth.elements if e.kind == "tank")
    assert tank.length_m == pytest.approx(8.8849)
    # A box wall's faces point out of it: from its centre, every side face looks away.
    wall = next(e for e in mill_truth.elements if e.name == "wall 1")
    centroid = mill_truth.vertices[mill_truth.faces].mean(axis=1)
    near = (np.hypot(centroid[:, 0] - wall.centre_xy[0], centroid[:, 1] - wall.centre_xy[1]) < 3.0) & (cls == CLASS_WALL)
    near &= centroid[:, 2] > wall.base_m + 0.1
    out = centroid[near, :2] - np.asarray(wall.centre_xy)
    assert np.all(np.einsum("ij,ij->i", out, normals[near, :2]) > 0)


def test_raster_step_mesh_holds_every_node_and_stands_walls_half_way():
    from types import SimpleNamespace

    import shapely

    from voar.site.terrain import TerrainGrid

    z = np.full((20, 20), 100.0)
    z[5:12, 6:14] = 106.0  # a block 6 m high
    grid = TerrainGrid(heights_m=z, x0_m=500.0, y0_m=1000.0, cell_m=1.0, epsg=32612)
    site = SimpleNamespace(terrain=grid, aoi_local=shapely.box(500, 980, 520, 1000))
    scene = raster_scene(site)
    caster = RayCaster(scene)
    # Straight down at every node: its own height.
    xs, ys = np.meshgrid(grid.xs_m, grid.ys_m)
    h, face = _heights_from_above(caster, xs.ravel() + 0.1, ys.ravel() - 0.1)
    assert np.allclose(h, z.ravel(), atol=1e-4)
    # Sideways at 103 m, from the west: the block's face stands half-way between columns 5 and 6.
    row = 8
    y = grid.ys_m[row]
    dist, face = caster.cast(np.array([[500.0, y, 103.0]]), np.array([[1.0, 0.0, 0.0]]))
    assert dist[0] == pytest.approx(grid.xs_m[5] + 0.5 - 500.0, abs=1e-4)
    assert scene.face_class[face[0]] == CLASS_WALL
    assert scene.face_normals()[face[0]] == pytest.approx([-1.0, 0.0, 0.0], abs=1e-6)
    assert set(np.unique(scene.face_class)) == {CLASS_GROUND, CLASS_ROOF, CLASS_WALL}


def test_rendered_rays_follow_the_kernels_camera_axes():
    from voar.camera import get_camera

    cam = get_camera("gopro-hero3-black-12mp")
    intr = intrinsics_for(cam, 400)
    assert intr.height == 300
    assert 2 * math.degrees(math.atan(intr.width / 2 / intr.fx)) == pytest.approx(cam.hfov_deg, abs=1e-6)
    pose = np.array([10.0, 20.0, 50.0, 33.0, -60.0])
    rays = pixel_rays(pose, intr).reshape(intr.height, intr.width, 3)
    f, r, u = camera_axes(33.0, -60.0)
    centre = 0.25 * (rays[149, 199] + rays[149, 200] + rays[150, 199] + rays[150, 200])
    assert centre / np.linalg.norm(centre) == pytest.approx(f, abs=1e-6)
    # Column grows along the right axis, row along minus up; the image edge is the kernels' hfov.
    assert rays[150, 399] @ r > 0 and rays[0, 200] @ u > 0
    edge = rays[150, 399]
    tan = (edge @ r) / (edge @ f)
    assert tan == pytest.approx(math.tan(math.radians(cam.hfov_deg) / 2) * (399.5 - 200) / 200, rel=1e-6)
    rot, centre_xyz = world_to_camera(pose)
    assert rot @ f == pytest.approx([0, 0, 1], abs=1e-12) and np.allclose(centre_xyz, pose[:3])


def test_visibility_agrees_exactly_on_flat_open_ground():
    """Flat ground, no walls: the kernels' verdicts and the truth must agree everywhere."""
    from types import SimpleNamespace

    import shapely

    from voar.camera import get_camera
    from voar.kernels.scene import build_scene
    from voar.simulate.visibility import visibility_agreement
    from voar.site.samples import make_samples
    from voar.site.terrain import TerrainGrid

    z = np.full((60, 60), 10.0)
    grid = TerrainGrid(heights_m=z, x0_m=0.0, y0_m=59.0, cell_m=1.0, epsg=32612)
    aoi = shapely.box(5, 5, 54, 54)
    samples = make_samples(grid, aoi)
    site = SimpleNamespace(terrain=grid, aoi_local=aoi)
    scene = raster_scene(site)
    kernel = build_scene(samples, grid, get_camera("gopro-hero3-black-12mp"), far_m=45.0)
    poses = np.array([[30.0, 30.0, 30.0, 0.0, -90.0], [20.0, 40.0, 25.0, 45.0, -50.0], [40.0, 15.0, 35.0, 200.0, -70.0]])
    res = visibility_agreement(kernel, RayCaster(scene), samples, poses, reach_m=1.5)
    assert res["by_class"]["ground"]["pairs"] > 1000
    assert res["by_class"]["ground"]["agreement"] > 0.999
    assert res["unmatched_samples"] == 0


def test_ply_round_trip(tmp_path):
    from voar.simulate.ply import read_ply, write_ply

    pts = np.random.default_rng(0).normal(size=(1000, 3)) * 100 + [427_000.0, 4_423_000.0, 1400.0]
    write_ply(tmp_path / "c.ply", pts)
    back = read_ply(tmp_path / "c.ply")
    assert np.array_equal(back, pts)
    assert (tmp_path / "c.ply").read_bytes().startswith(b"ply\nformat binary_little_endian 1.0\n")


def test_image_pairs_from_noisy_positions():
    from voar.simulate.sfm import image_pairs

    centres = np.array([[0.0, 0, 30], [10, 0, 30], [20, 0, 30], [200, 0, 30]])
    look = centres.copy()
    look[:, 2] = 0.0
    pairs = image_pairs(centres, look, footprint_m=25.0, max_neighbours=5)
    assert pairs == [(0, 1), (0, 2), (1, 2)]  # the far photo overlaps nobody


def test_profiles_refuse_unknown_names_and_settings():
    from voar.errors import SimulateError
    from voar.simulate.profiles import get_profile

    assert get_profile("full", width_px=800).width_px == 800
    with pytest.raises(SimulateError, match="Unknown simulation profile 'fast'"):
        get_profile("fast")
    with pytest.raises(SimulateError, match="Unknown simulation setting 'widht_px'"):
        get_profile("quick", widht_px=3)
