"""The true scenes, the renderer's camera model and the visibility check, against independent references."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely

pytest.importorskip("embreex")

from voar.config import job_from_text  # noqa: E402
from voar.kernels.reference import camera_axes  # noqa: E402
from voar.simulate.render import RayCaster, intrinsics_for, pixel_rays, world_to_camera  # noqa: E402
from voar.simulate.scene import CLASS_GROUND, CLASS_ROOF, CLASS_WALL  # noqa: E402
from voar.simulate.truth import FOOT_M, RING_SEGMENTS, raster_scene, true_scene  # noqa: E402
from voar.site.mill import mill_heights  # noqa: E402


@pytest.fixture(scope="module")
def mill_site():
    from voar.inputs import site_for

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


# --- the judge asks only for surface a camera could see ------------------------------------


@pytest.fixture(scope="module")
def blocks_truth():
    from voar.config import SiteSpec
    from voar.site import build_site

    return true_scene(build_site(SiteSpec(demo="synthetic-blocks")))


def _rectangle(cx, cy, bearing_deg, length, width):
    """A footprint ``length`` along ``bearing_deg`` and ``width`` across it, shapely."""
    b = math.radians(bearing_deg)
    a, c = np.array([math.sin(b), math.cos(b)]), np.array([math.cos(b), -math.sin(b)])
    return shapely.Polygon(
        [np.array([cx, cy]) + sl * length / 2 * a + sw * width / 2 * c for sl, sw in ((-1, -1), (-1, 1), (1, 1), (1, -1))]
    )


def _wall_foot_gaps(scene, floor):
    """(n,) m: each measured wall face's lowest point less ``floor(x, y)`` 2 cm in front of that
    point and 2 cm in along the face (where the surface the face stands on is)."""
    wall = np.flatnonzero(scene.in_aoi & scene.measured() & (scene.face_class == CLASS_WALL))
    tri = scene.vertices[scene.faces[wall]]
    low = tri[np.arange(wall.size), tri[:, :, 2].argmin(axis=1)]
    out = scene.face_normals()[wall, :2]
    out /= np.linalg.norm(out, axis=1, keepdims=True)
    along = tri[:, :, :2].mean(axis=1) - low[:, :2]
    along -= np.einsum("ij,ij->i", along, out)[:, None] * out
    along /= np.maximum(np.linalg.norm(along, axis=1, keepdims=True), 1e-9)
    probe = low[:, :2] + 0.02 * (out + along)
    return low[:, 2] - floor(probe[:, 0], probe[:, 1])


def _ground_under(scene, tops):
    """(n,) m^2: how much of each measured ground face lies under the solid tops, seen from
    above; the tops shrunk by 3 mm, as the truth draws a circle as its inscribed 96-gon."""
    ground = np.flatnonzero(scene.in_aoi & scene.measured() & (scene.face_class == CLASS_GROUND))
    tri = scene.vertices[scene.faces[ground]][:, :, :2]
    origin = tri.reshape(-1, 2).mean(axis=0)  # areas of 0.1 m^2 at UTM coordinates lose digits
    tops = [shapely.buffer(shapely.transform(t, lambda xy: xy - origin), -0.003) for t in tops]
    tri = tri - origin
    reach = np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=2).max()  # a face meeting a top lies within this of it
    under = np.zeros(ground.size)
    for t in tops:
        near = np.flatnonzero(shapely.contains_xy(t.buffer(reach), tri[:, 0, 0], tri[:, 0, 1]))
        under[near] += shapely.area(shapely.intersection(shapely.polygons(tri[near]), t))
    return under


def test_mill_judge_asks_for_the_surface_a_camera_could_see(mill_truth):
    """No buried wall, no riser behind a retaining wall and no ground under a solid top or
    inside a tank under its debris: every wall reaches ``FOOT_M`` below the ground or debris
    in front of it, a retaining wall's face on its riser below the lower bench, and the
    measured wall is the visible structures' and the risers' beyond them, in closed form."""
    from voar.site.mill import MILL_STEP_LINES_S, mill_features, mill_from_slope_frame, mill_ground, mill_to_slope_frame

    truth = mill_truth
    feats = mill_features()
    tanks = [f for f in feats if f["kind"] == "tank"]

    def floor(x, y):
        """The bare ground, or inside a tank its floor as the DSM has it (debris or ground)."""
        z = mill_ground(x, y)
        for f in tanks:
            inside = np.hypot(x - f["centre"][0], y - f["centre"][1]) < f["diameter_m"] / 2 - f["thickness_m"]
            z = np.where(inside, mill_heights(x, y), z)
        return z

    gaps = _wall_foot_gaps(truth, floor)
    assert gaps.min() > -0.1 and gaps.min() == pytest.approx(-FOOT_M, abs=5e-3)
    tops = []
    for f in feats:
        if f["kind"] == "tank":
            centre, r_out = shapely.Point(f["centre"]), f["diameter_m"] / 2
            tops.append(centre.buffer(r_out, quad_segs=64).difference(centre.buffer(r_out - f["thickness_m"], quad_segs=64)))
        else:
            tops.append(_rectangle(*f["centre"], f["angle_deg"], f["length_m"], f["thickness_m"]))
    under = _ground_under(truth, tops)
    assert under.max() < 1e-6 and under.sum() < 1e-4
    # Inside a tank the floor is counted once: its debris (a 96-gon seen from above), not the
    # ground below it too.
    areas = truth.face_areas()
    measured = truth.in_aoi & truth.measured()
    centroid = truth.vertices[truth.faces].mean(axis=1)
    seen_from_above = areas * np.abs(truth.face_normals()[:, 2])
    n = RING_SEGMENTS
    for f in tanks:
        r_in = f["diameter_m"] / 2 - f["thickness_m"]
        inside = measured & (truth.face_class == CLASS_GROUND) & (np.hypot(*(centroid[:, :2] - f["centre"]).T) < r_in)
        assert seen_from_above[inside].sum() == pytest.approx(0.5 * n * r_in * r_in * math.sin(2 * math.pi / n), rel=1e-9), f["name"]
    # The walls: each structure's faces from FOOT_M below its floor to its top (a retaining
    # wall's downhill face from the lower bench, its uphill face and ends from the upper; a
    # tank's inner face from its debris), and the risers where the benches blend out beyond
    # the retaining walls' ends.
    ring = lambda r: 2 * n * r * math.sin(math.pi / n)  # noqa: E731 - a 96-gon's perimeter
    expect = 0.0
    for f in feats:
        height = f["top_m"] - f["base_m"]
        if f["kind"] == "tank":
            r_out = f["diameter_m"] / 2
            expect += ring(r_out) * (height + FOOT_M) + ring(r_out - f["thickness_m"]) * (height - f["fill_m"] + FOOT_M)
        elif f["kind"] == "terrace-wall":
            s, u = mill_to_slope_frame(*f["centre"])
            parapet = f["top_m"] - float(mill_ground(*mill_from_slope_frame(s + f["thickness_m"] / 2 + 0.01, u)))
            expect += f["length_m"] * (height + FOOT_M) + (f["length_m"] + 2 * f["thickness_m"]) * (parapet + FOOT_M)
        else:
            expect += 2 * (f["length_m"] + f["thickness_m"]) * (height + FOOT_M)
    du = 0.005
    u = np.concatenate([np.arange(-70.0, -48.0, du), np.arange(48.0, 70.0, du)]) + du / 2
    for s in MILL_STEP_LINES_S:
        step = mill_ground(*mill_from_slope_frame(s + 1e-6, u)) - mill_ground(*mill_from_slope_frame(s - 1e-6, u))
        expect += np.abs(step).sum() * du
    wall = areas[measured & (truth.face_class == CLASS_WALL)].sum()
    assert wall == pytest.approx(expect, rel=0.01)


def test_blocks_judge_asks_for_the_surface_a_camera_could_see(blocks_truth):
    """No buried wall and no ground under a roof: every wall reaches ``FOOT_M`` below the
    hills it stands on and no deeper, the ground stops at the walls, and the measured areas
    are the visible surface's, in closed form."""
    from voar.site.blocks import SIZE, blocks_features, blocks_ground

    truth = blocks_truth
    gaps = _wall_foot_gaps(truth, blocks_ground)
    assert gaps.min() > -0.1 and gaps.min() == pytest.approx(-FOOT_M, abs=5e-3)
    buildings = [f for f in blocks_features() if f["kind"] == "building"]
    (tank,) = (f for f in blocks_features() if f["kind"] == "tank")
    tops = [_rectangle(*f["centre"], f["bearing_deg"], f["side_m"], f["side_m"]) for f in buildings]
    tops.append(shapely.Point(tank["centre"]).buffer(tank["diameter_m"] / 2, quad_segs=64))
    under = _ground_under(truth, tops)
    assert under.max() < 1e-6 and under.sum() < 1e-4
    # The areas: the tank a 96-gon, the walls on swells (their height varies by decimetres).
    r = tank["diameter_m"] / 2
    n = RING_SEGMENTS
    ring_length, ring_area = 2 * n * r * math.sin(math.pi / n), 0.5 * n * r * r * math.sin(2 * math.pi / n)
    areas = truth.face_areas()
    measured = truth.in_aoi & truth.measured()
    roof = areas[measured & (truth.face_class == CLASS_ROOF)].sum()
    footprint = sum(f["side_m"] ** 2 for f in buildings) + ring_area
    assert roof == pytest.approx(footprint, rel=1e-9)
    wall = areas[measured & (truth.face_class == CLASS_WALL)].sum()
    sides = [(4 * f["side_m"], f["top_m"] - f["base_m"]) for f in buildings] + [(ring_length, tank["top_m"] - tank["base_m"])]
    assert wall == pytest.approx(sum(length * (height + FOOT_M) for length, height in sides), rel=0.01)
    ground = areas[measured & (truth.face_class == CLASS_GROUND)].sum()
    # The AOI less the footprints, and a tenth of a percent more for the hills' slope.
    assert ground == pytest.approx(SIZE[0] * SIZE[1] - footprint, rel=2e-3)


def test_blocks_truth_seen_from_above_is_its_dsm_with_the_ground_cut_out(blocks_truth):
    """Straight down, the cut ground and the walls' feet leave no hole: every ray meets the
    surface the DSM is rasterised from."""
    from voar.site.blocks import blocks_aoi_utm, blocks_heights

    rng = np.random.default_rng(2)
    x0, y0, x1, y1 = blocks_aoi_utm().bounds
    x, y = rng.uniform(x0, x1, 100_000), rng.uniform(y0, y1, 100_000)
    z, face = _heights_from_above(RayCaster(blocks_truth), x, y)
    assert (face >= 0).all()
    err = np.abs(z - blocks_heights(x, y))
    # Rays on the very edge of a roof (a polygonal tank, a box edge) may land either side.
    assert np.percentile(err, 99.9) < 0.01
    assert (err > 0.05).mean() < 1e-3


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
    assert np.allclose(h, z.ravel(), atol=5e-4)  # Embree is single precision: 1e-4 m at 1,900 m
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


def _oblique_block_site(bearing_deg=20.0, height=5.0, n=60):
    """A DSM whose east part is a block ``height`` m high, its west face at ``bearing_deg``."""
    from types import SimpleNamespace

    import shapely

    from voar.site.terrain import TerrainGrid

    xs = np.arange(n, dtype=float)
    ys = (n - 1) - np.arange(n, dtype=float)
    gx, gy = np.meshgrid(xs, ys)
    normal = np.array([-math.cos(math.radians(bearing_deg)), math.sin(math.radians(bearing_deg))])
    # The face passes through the centre; the block lies on the side its normal points away from.
    inside = (gx - 30.0) * normal[0] + (gy - 30.0) * normal[1] < 0.0
    z = np.where(inside, 10.0 + height, 10.0)
    grid = TerrainGrid(heights_m=z, x0_m=0.0, y0_m=float(n - 1), cell_m=1.0, epsg=32612)
    return SimpleNamespace(terrain=grid, aoi_local=shapely.box(10, 10, n - 10, n - 10)), normal


def test_raster_walls_follow_an_oblique_wall_not_a_staircase():
    site, normal = _oblique_block_site()
    scene = raster_scene(site)
    wall = scene.face_class == CLASS_WALL
    centre = scene.vertices[scene.faces].mean(axis=1)
    middle = wall & (np.abs(centre[:, 0] - 30) < 15) & (np.abs(centre[:, 1] - 30) < 15)
    area = scene.face_areas()[middle]
    off = np.degrees(np.arccos(np.clip(scene.face_normals()[middle, :2] @ normal, -1, 1)))
    # A staircase puts every face 20 or 70 degrees off (area-weighted 36); the fitted faces
    # lie along the wall, up to a few pieces at the clamp (measured 4.9).
    assert np.average(off, weights=area) < 6.0
    # Horizontal rays from the open side meet the face on the wall's line, within 0.3 m.
    caster = RayCaster(scene)
    along = np.array([normal[1], -normal[0]])
    starts = np.array([[30.0, 30.0] + t * along + 8.0 * normal for t in np.linspace(-10, 10, 21)])
    origins = np.column_stack([starts, np.full(len(starts), 12.5)])
    dist, face = caster.cast(origins, np.tile(np.append(-normal, 0.0), (len(starts), 1)))
    assert np.all(scene.face_class[face] == CLASS_WALL)
    assert np.abs(dist - 8.0).max() < 0.3
    # Still a closed surface: straight down everywhere meets it at a node's height.
    rng = np.random.default_rng(0)
    x, y = rng.uniform(5, 55, 5000), rng.uniform(5, 55, 5000)
    h, face = _heights_from_above(caster, x, y)
    assert (face >= 0).all()
    assert np.all(np.isclose(h, 10.0, atol=5e-4) | np.isclose(h, 15.0, atol=5e-4))


def test_wall_sample_normals_follow_an_oblique_wall():
    """On a DSM coarsened by the maximum, the wall's smoothed direction; at the data's own
    resolution, the normal of the DSM mesh face the sample stands on."""
    import dataclasses

    from voar.simulate.visibility import true_points
    from voar.site.samples import KIND_WALL, make_samples

    for bearing in (0.0, 20.0, 35.0):
        site, normal = _oblique_block_site(bearing)
        coarse = dataclasses.replace(site.terrain, max_coarsened=True)
        s = make_samples(coarse, site.aoi_local)
        wall = (s.kind == KIND_WALL) & (np.hypot(s.xyz[:, 0] - 30, s.xyz[:, 1] - 30) < 12)
        off = np.degrees(np.arccos(np.clip(s.normal[wall, :2] @ normal, -1, 1)))
        assert np.median(off) < 3.0 and np.percentile(off, 90) < 8.0, bearing

        s = make_samples(site.terrain, site.aoi_local)
        wall = (s.kind == KIND_WALL) & (np.hypot(s.xyz[:, 0] - 30, s.xyz[:, 1] - 30) < 12)
        off = np.degrees(np.arccos(np.clip(s.normal[wall, :2] @ normal, -1, 1)))
        assert np.median(off) < 6.0, bearing
        mesh = raster_scene(site)
        points, face, ok = true_points(mesh, s.xyz[wall], s.normal[wall], reach_m=0.5)
        on_face = np.linalg.norm(points - s.xyz[wall], axis=1) < 1e-6
        same = np.abs(mesh.face_normals()[face] - s.normal[wall]).max(axis=1) < 1e-6
        assert ok.all() and on_face.all() and same.mean() > 0.99, bearing


def test_true_points_face_the_samples_way():
    """A wall sample matches the face on its own side of a thin wall; a ground sample beside a
    wall matches the ground, not the wall's side, even where that side is nearer."""
    from types import SimpleNamespace

    import shapely

    from voar.simulate.visibility import true_points
    from voar.site.terrain import TerrainGrid

    z = np.full((20, 20), 0.0)
    z[:, 10] = 3.0  # a wall one cell thick along column 10 (x = 10)
    grid = TerrainGrid(heights_m=z, x0_m=0.0, y0_m=19.0, cell_m=1.0, epsg=32612)
    scene = raster_scene(SimpleNamespace(terrain=grid, aoi_local=shapely.box(0, 0, 19, 19)))
    xyz = np.array([[10.45, 9.0, 1.5], [9.55, 9.0, 1.5], [9.6, 9.0, 0.2]])
    normal = np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 0, 1.0]])
    points, face, ok = true_points(scene, xyz, normal, reach_m=1.5)
    assert ok.all()
    fn = scene.face_normals()[face]
    assert fn[0] == pytest.approx([1, 0, 0], abs=1e-6) and points[0, 0] == pytest.approx(10.5)
    assert fn[1] == pytest.approx([-1, 0, 0], abs=1e-6) and points[1, 0] == pytest.approx(9.5)
    assert fn[2, 2] > 0.99 and points[2, 2] == pytest.approx(0.0)


def test_true_points_of_wall_samples_never_turn_the_corner():
    """Wall samples scattered around a box's corners match a face within 45 degrees of their
    normal, or none: never the other wall's face, 90 degrees off, even where it is nearer."""
    from types import SimpleNamespace

    import shapely

    from voar.simulate.visibility import true_points
    from voar.site.terrain import TerrainGrid

    z = np.zeros((30, 30))
    z[10:20, 10:20] = 4.0
    grid = TerrainGrid(heights_m=z, x0_m=0.0, y0_m=29.0, cell_m=1.0, epsg=32612)
    scene = raster_scene(SimpleNamespace(terrain=grid, aoi_local=shapely.box(0, 0, 29, 29)))
    rng = np.random.default_rng(5)
    corners = np.array([[9.5, 9.5], [19.5, 9.5], [9.5, 19.5], [19.5, 19.5]])
    xy = corners[rng.integers(0, 4, 2000)] + rng.uniform(-1.0, 1.0, (2000, 2))
    az = rng.uniform(0, 2 * np.pi, 2000)
    normal = np.stack([np.sin(az), np.cos(az), np.zeros(2000)], axis=1)
    xyz = np.column_stack([xy, rng.uniform(0.2, 3.8, 2000)])
    points, face, ok = true_points(scene, xyz, normal, reach_m=1.5)
    fn = scene.face_normals()[face[ok]]
    angle = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", fn, normal[ok]), -1, 1)))
    assert ok.mean() > 0.4 and angle.max() <= 45.0 + 1e-6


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
