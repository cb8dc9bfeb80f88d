"""Measuring a reconstruction against the true scene: exact distances, accuracy, completeness,
element lengths (thesis table 5.1) and the error map.

Distances are checked against an independent brute force over every face (plane projection
plus the three edges, not the region test the module uses) and against closed forms.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from matplotlib.image import imread

from voar.errors import SimulateError
from voar.plots import simulate as plots_simulate
from voar.plots.simulate import plot_error_map
from voar.simulate import measure
from voar.simulate.measure import (
    FaceIndex,
    accuracy,
    closest_point_on_triangles,
    completeness,
    element_lengths,
    point_to_mesh,
    sample_surface,
)
from voar.simulate.scene import CLASS_GROUND, CLASS_ROOF, CLASS_WALL, Element, TrueScene

# --- helpers -------------------------------------------------------------------------------------


def brute_distance(vertices, faces, points, chunk=256):
    """(n,) distance from each point to the nearest face, trying every face.

    A point's distance to a triangle is |offset from its plane| when its projection falls
    inside, else the nearest of its three edges.
    """
    a, b, c = (vertices[faces[:, i]] for i in range(3))
    n = np.cross(b - a, c - a)
    length = np.linalg.norm(n, axis=1)
    unit = n / np.where(length > 0, length, 1.0)[:, None]
    out = np.empty(points.shape[0])
    for start in range(0, points.shape[0], chunk):
        p = points[start : start + chunk, None, :]

        def seg(x, y, p=p):
            d = y - x
            dd = np.einsum("ij,ij->i", d, d)
            t = np.clip(np.einsum("nfk,fk->nf", p - x, d) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
            return np.linalg.norm(p - (x + t[..., None] * d), axis=2)

        edges = np.minimum(np.minimum(seg(a, b), seg(b, c)), seg(c, a))
        h = np.einsum("nfk,fk->nf", p - a, unit)
        q = p - h[..., None] * unit
        inside = np.ones(h.shape, dtype=bool)
        for x, y in ((a, b), (b, c), (c, a)):
            inside &= np.einsum("nfk,fk->nf", np.cross(y - x, q - x), unit) >= 0
        inside &= length > 0
        out[start : start + chunk] = np.where(inside, np.abs(h), edges).min(axis=1)
    return out


def make_scene(vertices, faces, face_class=None, in_aoi=None, elements=()):
    faces = np.asarray(faces, dtype=np.int32)
    f = faces.shape[0]
    return TrueScene(
        vertices=np.asarray(vertices, dtype=np.float64),
        faces=faces,
        face_class=np.zeros(f, np.int8) if face_class is None else np.asarray(face_class, np.int8),
        in_aoi=np.ones(f, bool) if in_aoi is None else np.asarray(in_aoi, bool),
        elements=tuple(elements),
    )


def square(x0, y0, side, z=0.0):
    """Two triangles, counter-clockwise seen from above (normals +z)."""
    v = np.array([[x0, y0, z], [x0 + side, y0, z], [x0 + side, y0 + side, z], [x0, y0 + side, z]], float)
    return v, np.array([[0, 1, 2], [0, 2, 3]])


def merge(*parts):
    vs, fs, offset = [], [], 0
    for v, f in parts:
        vs.append(v)
        fs.append(np.asarray(f) + offset)
        offset += v.shape[0]
    return np.concatenate(vs), np.concatenate(fs)


def heightfield(n, cell, rng, x0=0.0, y0=0.0):
    x = x0 + np.arange(n + 1) * cell
    y = y0 + np.arange(n + 1) * cell
    xx, yy = np.meshgrid(x, y)
    zz = 0.4 * np.sin(xx / 3.0) + 0.3 * np.cos(yy / 2.0) + rng.normal(0, 0.02, xx.shape)
    v = np.column_stack([xx.ravel(), yy.ravel(), zz.ravel()])
    i = (np.arange(n)[:, None] * (n + 1) + np.arange(n)[None, :]).ravel()
    f = np.concatenate([np.column_stack([i, i + 1, i + n + 2]), np.column_stack([i, i + n + 2, i + n + 1])])
    return v, f


def random_soup(rng, n_faces, small_share=0.9):
    """Random triangles, most of them small, some large, a few degenerate."""
    v = rng.uniform(-10, 10, (3 * n_faces, 3))
    cen = v.reshape(n_faces, 3, 3).mean(axis=1)
    scale = np.where(rng.random(n_faces) < small_share, rng.uniform(0.01, 0.3, n_faces), 1.0)
    v = (cen[:, None, :] + (v.reshape(n_faces, 3, 3) - cen[:, None, :]) * scale[:, None, None]).reshape(-1, 3)
    v[4] = v[3]  # face 1: two equal vertices
    v[8] = 0.5 * (v[6] + v[7])  # face 2: collinear
    return v, np.arange(3 * n_faces).reshape(n_faces, 3)


# --- point to mesh: closed forms -----------------------------------------------------------------


def test_point_above_and_below_a_flat_square_is_its_height():
    v, f = square(0.0, 0.0, 10.0, z=5.0)
    scene = make_scene(v, f)
    rng = np.random.default_rng(0)
    h = rng.uniform(-3.0, 3.0, 500)
    pts = np.column_stack([rng.uniform(0, 10, 500), rng.uniform(0, 10, 500), 5.0 + h])
    dist, signed, face = point_to_mesh(scene, pts)
    np.testing.assert_allclose(dist, np.abs(h), rtol=0, atol=1e-12)
    np.testing.assert_allclose(signed, h, rtol=0, atol=1e-12)
    # The diagonal x = y splits the square: below it face 0, above it face 1.
    off_diagonal = np.abs(pts[:, 0] - pts[:, 1]) > 1e-9
    np.testing.assert_array_equal(face[off_diagonal], np.where(pts[:, 0] > pts[:, 1], 0, 1)[off_diagonal])


def test_points_beyond_an_edge_or_a_vertex_measure_to_it():
    scene = make_scene([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]])
    pts = np.array(
        [
            [0.5, -1.0, 0.5],  # beyond edge AB: distance to the line y = 0, z = 0
            [1.0, 1.0, 0.0],  # beyond the hypotenuse, in the plane
            [-1.0, -1.0, 0.0],  # beyond vertex A
            [3.0, -1.0, 2.0],  # beyond vertex B
            [0.25, 0.25, -2.0],  # under the inside
        ]
    )
    dist, signed, _ = point_to_mesh(scene, pts)
    expected = [math.sqrt(1.25), 1 / math.sqrt(2), math.sqrt(2), math.sqrt(4 + 1 + 4), 2.0]
    np.testing.assert_allclose(dist, expected, rtol=0, atol=1e-12)
    assert signed[0] > 0 and signed[4] == pytest.approx(-2.0)


def test_closest_point_regions_match_brute_force():
    rng = np.random.default_rng(3)
    m = 20_000
    a, b, c = (rng.normal(size=(m, 3)) for _ in range(3))
    p = 2.0 * rng.normal(size=(m, 3))
    q = closest_point_on_triangles(p, a, b, c)
    got = np.linalg.norm(p - q, axis=1)
    one = np.array([[0, 1, 2]])
    want = np.array([brute_distance(np.stack([a[i], b[i], c[i]]), one, p[i : i + 1])[0] for i in range(500)])
    np.testing.assert_allclose(got[:500], want, rtol=0, atol=1e-12)
    # The closest point lies on the triangle: barycentric weights in [0, 1].
    n = np.cross(b - a, c - a)
    area = np.linalg.norm(n, axis=1)
    w = [np.einsum("ij,ij->i", np.cross(y - q, z - q), n) / area**2 for y, z in ((b, c), (c, a), (a, b))]
    assert min(x.min() for x in w) > -1e-9 and max(x.max() for x in w) < 1 + 1e-9


# --- point to mesh: exactness against brute force -------------------------------------------------


@pytest.mark.parametrize("n_faces", [1, 7, 150, 2_000])
def test_random_soups_match_brute_force(n_faces):
    rng = np.random.default_rng(n_faces)
    if n_faces > 2:
        v, f = random_soup(rng, n_faces)
    else:
        v, f = rng.normal(size=(3 * n_faces, 3)), np.arange(3 * n_faces).reshape(-1, 3)
    scene = make_scene(v, f)
    pts = rng.uniform(-14, 14, (1_500, 3))
    dist, signed, face = point_to_mesh(scene, pts)
    want = brute_distance(v, f, pts)
    np.testing.assert_allclose(dist, want, rtol=0, atol=1e-9)
    # The face returned is at that distance, and the sign follows its normal.
    for i in range(0, 1_500, 37):
        assert brute_distance(v, f[face[i] : face[i] + 1], pts[i : i + 1])[0] == pytest.approx(dist[i], abs=1e-9)
    n = scene.face_normals()[face]
    side = np.einsum("ij,ij->i", n, pts - v[f[face, 0]])
    assert np.all(np.sign(signed[side != 0]) == np.sign(side[side != 0]))


def test_few_large_triangles_beside_a_fine_mesh_stay_exact(monkeypatch):
    """Huge ground triangles and a wall (groups of their own) next to 3 200 small ones."""
    rng = np.random.default_rng(11)
    fine = heightfield(40, 0.1, rng)
    ground = square(-200.0, -200.0, 400.0, z=-1.0)
    wall_v = np.array([[2, -5, -1], [2, 15, -1], [2, 15, 6], [2, -5, 6]], float)
    wall = (wall_v, np.array([[0, 1, 2], [0, 2, 3]]))
    v, f = merge(fine, ground, wall)
    scene = make_scene(v, f)
    index = FaceIndex(scene)
    assert len(index.groups) >= 2, "the large faces should get their own group"
    near = np.column_stack([rng.uniform(-1, 5, 1_200), rng.uniform(-1, 5, 1_200), rng.normal(0, 0.3, 1_200)])
    far = rng.uniform(-60, 60, (300, 3))
    pts = np.concatenate([near, far])
    want = brute_distance(v, f, pts, chunk=64)
    dist, _, _ = point_to_mesh(scene, pts, index)
    np.testing.assert_allclose(dist, want, rtol=0, atol=1e-9)
    # Few neighbours per tree force most points through the radius re-query; still exact.
    monkeypatch.setattr(measure, "KNN", 2)
    monkeypatch.setattr(measure, "DENSE_GROUP", 1)
    monkeypatch.setattr(measure, "POINT_CHUNK", 777)
    dist2, _, _ = point_to_mesh(scene, pts, FaceIndex(scene))
    np.testing.assert_allclose(dist2, want, rtol=0, atol=1e-9)


def test_utm_sized_coordinates_lose_no_precision():
    v, f = square(0.0, 0.0, 10.0)
    offset = np.array([412_345.0, 4_421_987.0, 1_500.0])
    scene = make_scene(v + offset, f)
    pts = np.array([[5.0, 3.0, 0.004], [2.0, 8.0, -0.0007]]) + offset
    dist, signed, _ = point_to_mesh(scene, pts)
    np.testing.assert_allclose(signed, [0.004, -0.0007], rtol=0, atol=1e-9)


def test_a_large_mesh_is_exact_on_a_subset():
    rng = np.random.default_rng(2)
    v, f = heightfield(150, 0.2, rng)  # 45 000 faces
    scene = make_scene(v, f)
    pts, _ = sample_surface(scene, 20_000, seed=1)
    pts += rng.normal(0, 0.05, pts.shape)
    pts[:100] += rng.normal(0, 3.0, (100, 3))  # a few far outliers
    dist, _, _ = point_to_mesh(scene, pts)
    check = np.r_[0:40, rng.choice(np.arange(100, 20_000), 40, replace=False)]
    np.testing.assert_allclose(dist[check], brute_distance(v, f, pts[check], chunk=4), rtol=0, atol=1e-9)


def test_bad_points_are_refused():
    v, f = square(0, 0, 1)
    scene = make_scene(v, f)
    with pytest.raises(SimulateError, match="shape"):
        point_to_mesh(scene, np.zeros((4, 2)))
    with pytest.raises(SimulateError, match="NaN"):
        point_to_mesh(scene, np.array([[0.0, np.nan, 0.0]]))
    d, s, face = point_to_mesh(scene, np.zeros((0, 3)))
    assert d.shape == s.shape == face.shape == (0,)


# --- sampling -----------------------------------------------------------------------------------


def test_sampling_is_area_uniform_deterministic_and_on_the_surface():
    small = square(0, 0, 1.0)
    big = square(5, 0, 2.0, z=1.0)  # four times the area
    out = square(20, 0, 3.0)
    v, f = merge(small, big, out)
    scene = make_scene(v, f, in_aoi=[1, 1, 1, 1, 0, 0])
    pts, face = sample_surface(scene, 50_000, seed=4)
    again, face2 = sample_surface(scene, 50_000, seed=4)
    np.testing.assert_array_equal(pts, again)
    np.testing.assert_array_equal(face, face2)
    assert not np.array_equal(pts, sample_surface(scene, 50_000, seed=5)[0])
    assert pts.shape == (50_000, 3) and face.dtype == np.int64
    assert set(np.unique(face)) == {0, 1, 2, 3}
    share_big = np.isin(face, [2, 3]).mean()
    assert share_big == pytest.approx(0.8, abs=0.01)
    dist, _, _ = point_to_mesh(scene, pts)
    assert dist.max() < 1e-12
    # Uniform inside the big square: mean at its centre, quarter-square shares equal.
    inside = pts[np.isin(face, [2, 3])]
    np.testing.assert_allclose(inside[:, :2].mean(axis=0), [6.0, 1.0], atol=0.02)
    assert (inside[:, 0] < 6.0).mean() == pytest.approx(0.5, abs=0.015)
    every, face_all = sample_surface(scene, 20_000, seed=0, in_aoi_only=False)
    assert np.isin(face_all, [4, 5]).mean() == pytest.approx(9 / 14, abs=0.015)


def test_sampling_nothing_in_the_aoi_is_an_error():
    v, f = square(0, 0, 1.0)
    with pytest.raises(SimulateError, match="no area"):
        sample_surface(make_scene(v, f, in_aoi=[0, 0]), 10, seed=0)


# --- accuracy -----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def block_scene():
    """Ground 20 x 20 m (in the AOI), a roof 4 x 4 m at 3 m, a wall, and ground outside the AOI."""
    ground = square(0, 0, 20.0)
    roof = square(8, 8, 4.0, z=3.0)
    wall = (np.array([[2, 15, 0], [10, 15, 0], [10, 15, 2], [2, 15, 2]], float), np.array([[0, 2, 1], [0, 3, 2]]))
    outside = square(40, 0, 10.0)
    v, f = merge(ground, roof, wall, outside)
    cls = [CLASS_GROUND] * 2 + [CLASS_ROOF] * 2 + [CLASS_WALL] * 2 + [CLASS_GROUND] * 2
    return make_scene(v, f, face_class=cls, in_aoi=[1, 1, 1, 1, 1, 1, 0, 0])


def test_accuracy_statistics_are_those_of_the_offsets(block_scene):
    rng = np.random.default_rng(7)
    n = 4_000
    h = rng.normal(0.01, 0.03, n)
    ground_pts = np.column_stack([rng.uniform(0.5, 7.5, n), rng.uniform(0.5, 7.5, n), h])
    roof_h = rng.uniform(-0.05, 0.05, 500)
    roof_pts = np.column_stack([rng.uniform(8.5, 11.5, 500), rng.uniform(8.5, 11.5, 500), 3.0 + roof_h])
    dropped = np.column_stack([rng.uniform(41, 49, 300), rng.uniform(1, 9, 300), rng.uniform(-0.1, 0.1, 300)])
    pts = np.concatenate([ground_pts, roof_pts, dropped])
    result = accuracy(block_scene, pts)
    s = result.summary
    assert s["n_input"] == n + 800 and s["n_points"] == n + 500 and s["n_dropped"] == 300
    kept_h = np.concatenate([h, roof_h])
    assert s["mean_m"] == pytest.approx(np.abs(kept_h).mean(), abs=1e-12)
    assert s["median_m"] == pytest.approx(np.median(np.abs(kept_h)), abs=1e-12)
    assert s["p95_m"] == pytest.approx(np.percentile(np.abs(kept_h), 95), abs=1e-12)
    assert s["rms_m"] == pytest.approx(np.sqrt(np.mean(kept_h**2)), abs=1e-12)
    np.testing.assert_allclose(s["interval95_m"], np.percentile(kept_h, [2.5, 97.5]), atol=1e-12)
    ground = s["by_class"]["ground"]
    assert ground["n_points"] == n
    np.testing.assert_allclose(ground["interval95_m"], np.percentile(h, [2.5, 97.5]), atol=1e-12)
    assert s["by_class"]["roof"]["n_points"] == 500
    assert s["by_class"]["roof"]["median_m"] == pytest.approx(np.median(np.abs(roof_h)), abs=1e-12)
    assert s["by_class"]["wall"] == {
        "n_points": 0,
        "mean_m": None,
        "median_m": None,
        "p95_m": None,
        "rms_m": None,
        "interval95_m": None,
    }
    assert result.dist_m.shape == result.kept.shape == (n + 800,)
    assert not result.kept[-300:].any() and result.kept[:-300].all()
    np.testing.assert_allclose(result.signed_m[:n], h, atol=1e-12)


def test_points_in_front_of_a_wall_are_wall_points_with_the_right_sign(block_scene):
    np.testing.assert_allclose(block_scene.face_normals()[4:6], [[0, 1, 0], [0, 1, 0]], atol=1e-12)
    # The wall at y = 15 faces +y; points 5 cm in front of and behind it, at mid-height.
    pts = np.array([[6.0, 15.05, 1.0], [6.0, 14.95, 1.0]])
    result = accuracy(block_scene, pts)
    np.testing.assert_allclose(result.signed_m, [0.05, -0.05], atol=1e-12)
    assert result.summary["by_class"]["wall"]["n_points"] == 2
    empty = accuracy(block_scene, np.zeros((0, 3))).summary
    assert empty["n_points"] == 0 and empty["mean_m"] is None and empty["n_dropped"] == 0


# --- completeness -------------------------------------------------------------------------------


def test_completeness_of_a_lifted_grid_is_a_step_at_its_height(block_scene):
    # A 2 cm grid 7 cm above the whole ground: every ground sample has a point within
    # sqrt(0.07^2 + 0.014^2) < 10 cm, none within 5 cm.
    g = np.arange(0.0, 20.0001, 0.02)
    xx, yy = np.meshgrid(g, g)
    pts = np.column_stack([xx.ravel(), yy.ravel(), np.full(xx.size, 0.07)])
    result = completeness(block_scene, pts, n_samples=20_000, seed=1)
    ground = result["by_class"]["ground"]
    assert ground["5cm"] == 0.0 and ground["10cm"] == 1.0 and ground["20cm"] == 1.0
    assert ground["area_m2"] == pytest.approx(400.0)
    assert result["by_class"]["roof"]["10cm"] == 0.0
    assert result["by_class"]["wall"]["area_m2"] == pytest.approx(16.0)
    # The wall (y = 15 lies on the grid) is complete up to 7 cm + the threshold, of its 2 m.
    wall = result["by_class"]["wall"]
    assert wall["10cm"] == pytest.approx(0.17 / 2.0, abs=0.02)
    assert wall["20cm"] == pytest.approx(0.27 / 2.0, abs=0.02)
    total_area = 400 + 16 + 16
    assert result["area_m2"] == pytest.approx(total_area)
    assert result["10cm"] == pytest.approx((400 + 16 * wall["10cm"]) / total_area, abs=1e-12)
    assert result["thresholds_m"] == [0.05, 0.10, 0.20]


def test_completeness_of_half_the_ground_is_half(block_scene):
    pts, face = sample_surface(block_scene, 300_000, seed=3)
    half = pts[(face < 2) & (pts[:, 0] < 10.0)]
    result = completeness(block_scene, half, thresholds_m=(0.1,), n_samples=20_000, seed=0)
    # Points on the ground's left half (200 of its 400 m^2); the roof and wall get none.
    assert result["by_class"]["ground"]["10cm"] == pytest.approx(0.5, abs=0.02)
    assert list(result) == ["thresholds_m", "n_samples", "area_m2", "10cm", "by_class"]


def test_a_class_is_complete_only_where_its_own_points_are(block_scene):
    """Points on the ground alone: counted toward every class, the 10 cm band at the wall's foot
    makes the 2 m wall about 5 % complete; counted by the class of their nearest face, it is
    not complete at all, and the ground is as complete as before."""
    pts, face = sample_surface(block_scene, 300_000, seed=3)
    ground = pts[face < 2]
    anyone = completeness(block_scene, ground, thresholds_m=(0.1,), n_samples=20_000, seed=0)
    cls = np.asarray(block_scene.face_class)[accuracy(block_scene, ground).face]
    own = completeness(block_scene, ground, thresholds_m=(0.1,), n_samples=20_000, seed=0, point_class=cls)
    assert anyone["by_class"]["wall"]["10cm"] == pytest.approx(0.05, abs=0.015)
    assert own["by_class"]["wall"]["10cm"] == 0.0 and own["by_class"]["roof"]["10cm"] == 0.0
    assert own["by_class"]["ground"]["10cm"] == anyone["by_class"]["ground"]["10cm"] > 0.99
    with pytest.raises(SimulateError, match="point_class"):
        completeness(block_scene, ground, point_class=cls[:-1])


def test_completeness_without_points_is_zero_not_an_error(block_scene):
    result = completeness(block_scene, np.zeros((0, 3)), n_samples=1_000)
    assert result["5cm"] == result["10cm"] == result["20cm"] == 0.0
    assert all(c["20cm"] == 0.0 for c in result["by_class"].values())
    with pytest.raises(SimulateError, match="thresholds_m"):
        completeness(block_scene, np.zeros((0, 3)), thresholds_m=(0.1, -1.0))


# --- element lengths ------------------------------------------------------------------------------


def wall_cloud(element, n, rng, noise_m=0.01, ends=True):
    """Points on a wall box's sides, ends and top (what a reconstruction sees), with noise."""
    L, T = element.length_m, element.thickness_m
    H = element.top_m - element.base_m
    faces = [("side", L * H), ("side", L * H), ("top", L * T)] + ([("end", T * H), ("end", T * H)] if ends else [])
    area = np.array([a for _, a in faces])
    pick = rng.choice(len(faces), n, p=area / area.sum())
    a = np.empty(n)
    b = np.empty(n)
    z = np.empty(n)
    for k, (kind, _) in enumerate(faces):
        m = pick == k
        c = int(m.sum())
        sign = 1.0 if k % 2 == 0 else -1.0
        if kind == "side":
            a[m], b[m], z[m] = rng.uniform(-L / 2, L / 2, c), sign * T / 2, rng.uniform(0, H, c)
        elif kind == "top":
            a[m], b[m], z[m] = rng.uniform(-L / 2, L / 2, c), rng.uniform(-T / 2, T / 2, c), H
        else:
            a[m], b[m], z[m] = sign * L / 2, rng.uniform(-T / 2, T / 2, c), rng.uniform(0, H, c)
    u = np.array([math.sin(math.radians(element.angle_deg)), math.cos(math.radians(element.angle_deg))])
    v = np.array([u[1], -u[0]])
    xy = np.asarray(element.centre_xy) + a[:, None] * u + b[:, None] * v
    pts = np.column_stack([xy, element.base_m + z])
    return pts + rng.normal(0, noise_m, pts.shape)


def tank_cloud(element, n, rng, noise_m=0.01):
    R, T = element.length_m / 2, element.thickness_m
    H = element.top_m - element.base_m
    area = np.array([2 * math.pi * R * H, 2 * math.pi * (R - T) * H, math.pi * (R**2 - (R - T) ** 2)])
    pick = rng.choice(3, n, p=area / area.sum())
    theta = rng.uniform(0, 2 * math.pi, n)
    r = np.where(pick == 0, R, R - T)
    top = pick == 2
    r[top] = np.sqrt(rng.uniform((R - T) ** 2, R**2, top.sum()))
    z = np.where(top, H, rng.uniform(0, H, n))
    pts = np.column_stack([element.centre_xy[0] + r * np.sin(theta), element.centre_xy[1] + r * np.cos(theta), element.base_m + z])
    return pts + rng.normal(0, noise_m, pts.shape)


def ground_cloud(centre, half, base, n, rng):
    xy = np.asarray(centre) + rng.uniform(-half, half, (n, 2))
    return np.column_stack([xy, base + rng.normal(0, 0.01, n)])


WALL = Element("wall 1", "wall", (100.0, 200.0), 30.0, 5.7454, 0.3, 1500.0, 1502.2, truth_cm=574.54)
STEM = Element("stem wall 1", "stem-wall", (130.0, 190.0), 115.0, 9.5326, 0.25, 1498.0, 1499.2, truth_cm=953.26)
TANK = Element("tank 1", "tank", (80.0, 240.0), 0.0, 8.8849, 0.3, 1505.0, 1508.0, truth_cm=888.49)


def test_walls_and_tanks_measure_within_a_few_cm():
    rng = np.random.default_rng(21)
    u = np.array([math.sin(math.radians(WALL.angle_deg)), math.cos(math.radians(WALL.angle_deg))])
    # Isolated points just beyond the wall's ends, inside its grown footprint and height band.
    stray_xy = np.asarray(WALL.centre_xy) + np.outer([WALL.length_m / 2 + 0.35, -WALL.length_m / 2 - 0.45], u)
    stray = np.column_stack([stray_xy, [WALL.base_m + 1.5, WALL.base_m + 1.0]])
    pts = np.concatenate(
        [
            wall_cloud(WALL, 30_000, rng),
            wall_cloud(STEM, 30_000, rng, ends=False),  # its end faces were not reconstructed
            tank_cloud(TANK, 60_000, rng),
            ground_cloud(WALL.centre_xy, 5.0, WALL.base_m, 20_000, rng),
            ground_cloud(TANK.centre_xy, 6.0, TANK.base_m, 20_000, rng),  # also inside the tank
            stray,
        ]
    )
    rows = element_lengths([WALL, STEM, TANK], pts, seed=0)
    assert [r["name"] for r in rows] == ["wall 1", "stem wall 1", "tank 1"]
    # 1 cm of noise: the measurement includes it (about +3 sigma where end faces are seen).
    for row, element, tol in zip(rows, (WALL, STEM, TANK), (0.04, 0.03, 0.04)):
        assert row["truth_m"] == element.length_m and row["truth_cm"] == element.truth_cm
        assert row["measured_m"] == pytest.approx(element.length_m, abs=tol), row
        lo, hi = row["interval95_m"]
        assert lo <= row["measured_m"] <= hi and hi - lo < 0.05
        assert row["error_pct"] == pytest.approx(100 * (row["measured_m"] - element.length_m) / element.length_m)
        assert row["interval95_pct"][0] <= row["error_pct"] <= row["interval95_pct"][1]
        assert row["error_vs_truth_cm_pct"] == pytest.approx(row["error_pct"], abs=1e-9)
        assert row["n_points"] > 1_000
    assert rows[0]["n_selected"] - rows[0]["n_points"] >= 2, "the isolated points should be dropped"


def test_a_precise_cloud_measures_within_a_centimetre():
    rng = np.random.default_rng(5)
    pts = np.concatenate([wall_cloud(WALL, 20_000, rng, noise_m=0.002), tank_cloud(TANK, 40_000, rng, noise_m=0.002)])
    wall, tank = element_lengths([WALL, TANK], pts, n_boot=20)
    assert wall["measured_m"] == pytest.approx(WALL.length_m, abs=0.01)
    assert tank["measured_m"] == pytest.approx(TANK.length_m, abs=0.01)


def test_the_bootstrap_is_seeded():
    rng = np.random.default_rng(1)
    pts = wall_cloud(WALL, 5_000, rng)
    a = element_lengths([WALL], pts, seed=3)
    b = element_lengths([WALL], pts, seed=3)
    c = element_lengths([WALL], pts, seed=4)
    assert a == b
    assert a[0]["measured_m"] == c[0]["measured_m"] and a[0]["interval95_m"] != c[0]["interval95_m"]


def test_too_few_points_is_not_reconstructed():
    rng = np.random.default_rng(2)
    pts = wall_cloud(WALL, 20, rng)
    row = element_lengths([WALL], pts)[0]
    assert row["measured_m"] is None and row["interval95_m"] is None and row["error_pct"] is None
    assert row["n_points"] < 30 and row["status"] == "not reconstructed"
    nothing = element_lengths([WALL, TANK], np.zeros((0, 3)))
    assert all(r["measured_m"] is None and r["n_points"] == 0 for r in nothing)


def test_a_cloud_off_the_element_is_not_measured_as_it():
    rng = np.random.default_rng(3)
    u = np.array([math.sin(math.radians(WALL.angle_deg)), math.cos(math.radians(WALL.angle_deg))])
    across = np.array([u[1], -u[0]])
    cloud = wall_cloud(WALL, 20_000, rng)
    sideways = cloud + np.r_[across, 0.0]
    assert element_lengths([WALL], sideways, n_boot=10)[0]["measured_m"] is None
    along = element_lengths([WALL], cloud + np.r_[u, 0.0], n_boot=10)[0]
    assert along["measured_m"] is not None and abs(along["error_pct"]) > 5.0
    tank = tank_cloud(TANK, 30_000, rng)
    assert element_lengths([TANK], tank, n_boot=10)[0]["status"] == "measured"
    row = element_lengths([TANK], tank + [1.0, 0.0, 0.0], n_boot=10)[0]
    assert row["measured_m"] is None and row["status"] == "off footprint" and row["n_points"] > 1_000
    # Too low: the cloud of a collapsed wall (below base + 20 % of its height) is not the wall.
    low = cloud.copy()
    low[:, 2] = WALL.base_m + 0.1 * (low[:, 2] - WALL.base_m)
    assert element_lengths([WALL], low, n_boot=10)[0]["measured_m"] is None


def test_unknown_element_kinds_are_refused():
    bad = Element("silo", "silo", (0.0, 0.0), 0.0, 5.0, 0.3, 0.0, 3.0)
    with pytest.raises(SimulateError, match="kind 'silo'"):
        element_lengths([bad], np.zeros((0, 3)))


# --- the error map --------------------------------------------------------------------------------


def test_error_map_writes_a_png(tmp_path, monkeypatch):
    rng = np.random.default_rng(0)
    pts = np.column_stack([rng.uniform(0, 50, 40_000), rng.uniform(0, 30, 40_000), rng.normal(0, 1, 40_000)])
    dist = np.abs(rng.normal(0, 0.05, 40_000)) + 0.3 * (pts[:, 0] > 40)
    aoi = shapely.box(2, 2, 48, 28)
    monkeypatch.setattr(plots_simulate, "MAX_POINTS", 10_000)
    out = tmp_path / "maps" / "error.png"
    plot_error_map(pts, dist, aoi, out, "Reconstruction error — test", vmax_m=0.2)
    img = imread(out)
    assert img.ndim == 3 and img.shape[0] > 300 and img.shape[1] > 600
    assert img[..., :3].std() > 0.05
    assert sorted(p.name for p in out.parent.iterdir()) == ["error.png"], "temporary files left behind"
    plot_error_map(np.zeros((0, 3)), np.zeros(0), None, tmp_path / "empty.png", "")
    assert imread(tmp_path / "empty.png").ndim == 3
    with pytest.raises(SimulateError, match="dist_m"):
        plot_error_map(pts, dist[:-1], aoi, tmp_path / "bad.png", "")
    assert not (tmp_path / "bad.png").exists()


def test_a_planted_offset_per_class_is_what_the_judge_reports_for_that_class(block_scene):
    """A model whose ground lies 2 cm high, its roof 4 cm low and its wall 7 cm out: each
    class's median and RMS error are its own offset, and completeness at 5 cm keeps the
    ground and the roof but not the wall, while at 10 cm it keeps all three."""

    def lattice(u0, u1, v0, v1, step=0.04):
        u, v = np.meshgrid(np.arange(u0 + step / 2, u1, step), np.arange(v0 + step / 2, v1, step))
        return u.ravel(), v.ravel()

    # Points 4 cm apart: every true sample is within 3 cm of one across the surface.
    gx, gy = lattice(0.0, 20.0, 0.0, 20.0)
    # Off the roof's footprint and the wall's: those points belong to the ground's class.
    off = ~((np.abs(gx - 10.0) < 2.3) & (np.abs(gy - 10.0) < 2.3)) & ~((np.abs(gy - 15.0) < 0.3) & (gx > 1.7) & (gx < 10.3))
    ground = np.column_stack([gx[off], gy[off], np.full(off.sum(), 0.02)])
    rx, ry = lattice(8.0, 12.0, 8.0, 12.0)
    roof = np.column_stack([rx, ry, np.full(rx.size, 2.96)])
    wx, wz = lattice(2.0, 10.0, 0.0, 2.0)
    wall = np.column_stack([wx, np.full(wx.size, 15.07), wz])
    model = np.concatenate([ground, roof, wall])
    result = accuracy(block_scene, model)
    for name, offset in (("ground", 0.02), ("roof", 0.04), ("wall", 0.07)):
        stats = result.summary["by_class"][name]
        assert stats["median_m"] == pytest.approx(offset, abs=1e-9), name
        assert stats["rms_m"] == pytest.approx(offset, rel=0.01), name
    comp = completeness(block_scene, model, n_samples=20_000, seed=3, point_class=np.asarray(block_scene.face_class)[result.face])
    by = comp["by_class"]
    # The ground under the floating roof and the strips left bare beside it and the wall (6 %
    # of the ground) hold no point.
    assert 0.92 < by["ground"]["5cm"] <= by["ground"]["10cm"] < 0.96
    assert by["roof"]["5cm"] > 0.97 and by["wall"]["5cm"] == 0.0 and by["roof"]["10cm"] > 0.97 and by["wall"]["10cm"] > 0.97
