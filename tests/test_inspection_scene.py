"""The synthetic inspection site: its DSM, its true scene, and trees that occlude but are not judged."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from voar.config import SiteSpec
from voar.simulate.scene import CLASS_GROUND, CLASS_NAMES, CLASS_ROOF, CLASS_TREE, CLASS_WALL
from voar.simulate.truth import FOOT_M
from voar.site import build_site
from voar.site.inspection import (
    INSPECTION_CRS,
    building_frame,
    inspection_aoi_utm,
    inspection_dsm,
    inspection_features,
    inspection_ground,
    inspection_heights,
)

DOWN = np.array([0.0, 0.0, -1.0])


def _feature(kind):
    return next(f for f in inspection_features() if f["kind"] == kind)


def _footprint(feat):
    """A feature's outline seen from above (the building's outer rectangle), shapely."""
    cx, cy = feat["centre"]
    if feat["kind"] == "building":
        b = math.radians(feat["bearing_deg"])
        a, c = np.array([math.sin(b), math.cos(b)]), np.array([math.cos(b), -math.sin(b)])
        half_l, half_w = feat["length_m"] / 2, feat["width_m"] / 2
        corners = [np.array([cx, cy]) + sl * half_l * a + sw * half_w * c for sl, sw in ((-1, -1), (-1, 1), (1, 1), (1, -1))]
        return shapely.Polygon(corners)
    radius = feat["diameter_m"] / 2 if feat["kind"] == "water-tower" else feat["crown_diameter_m"] / 2
    return shapely.Point(cx, cy).buffer(radius, quad_segs=64)


def test_dsm_is_the_closed_form_at_cell_centres():
    dsm, transform, crs = inspection_dsm(cell_m=0.5, margin_m=5.0)
    assert crs == INSPECTION_CRS
    ny, nx = dsm.shape
    xc = transform.c + (np.arange(nx) + 0.5) * transform.a
    yc = transform.f + (np.arange(ny) + 0.5) * transform.e
    expect = inspection_heights(xc[None, :], yc[:, None]).astype(np.float32)
    assert np.array_equal(dsm, expect)
    # The raster covers the AOI and its margin.
    minx, miny, maxx, maxy = inspection_aoi_utm().bounds
    assert transform.c <= minx - 5.0 and transform.f >= maxy + 5.0
    assert xc[-1] >= maxx + 5.0 - 0.5 and yc[-1] <= miny - 5.0 + 0.5
    # Seen from above: the roof round an open courtyard, the tank's top, each crown's top.
    block = _feature("building")
    cx, cy = block["centre"]
    assert inspection_heights(cx, cy) == pytest.approx(float(inspection_ground(cx, cy)))
    b = math.radians(block["bearing_deg"])
    on_roof = (cx + 9.0 * math.sin(b), cy + 9.0 * math.cos(b))  # 9 m along: between courtyard and end
    assert inspection_heights(*on_roof) == block["top_m"]
    assert 13.0 <= block["top_m"] - block["base_m"] <= 14.0
    tower = _feature("water-tower")
    assert inspection_heights(*tower["centre"]) == tower["top_m"]
    assert 10.0 <= tower["tank_bottom_m"] - tower["base_m"] <= 12.0
    for tree in (f for f in inspection_features() if f["kind"] == "tree"):
        assert inspection_heights(*tree["centre"]) == pytest.approx(tree["top_m"])
        assert 8.0 <= tree["top_m"] - tree["base_m"] <= 12.0 and 5.0 <= tree["crown_diameter_m"] <= 8.0


def test_trees_stand_clear_of_the_structures_inside_the_aoi():
    aoi = inspection_aoi_utm()
    structures = [_footprint(f) for f in inspection_features() if f["kind"] != "tree"]
    trees = [f for f in inspection_features() if f["kind"] == "tree"]
    gaps = [min(_footprint(t).distance(s) for s in structures) for t in trees]
    assert all(g > 1.0 for g in gaps)
    assert sum(g < 5.0 for g in gaps) >= 5  # near the block or the tower, in the way of wall views
    assert all(aoi.contains(_footprint(f)) for f in inspection_features())
    # The legs stand inside the tank's footprint, under it.
    tower = _feature("water-tower")
    half = tower["leg_side_m"] / 2
    for lx, ly in tower["legs"]:
        assert shapely.box(lx - half, ly - half, lx + half, ly + half).within(_footprint(tower))


@pytest.fixture(scope="module")
def site():
    return build_site(SiteSpec(demo="synthetic-inspection"))


@pytest.fixture(scope="module")
def truth(site):
    from voar.simulate.truth import true_scene

    return true_scene(site)


@pytest.fixture(scope="module")
def caster(truth):
    pytest.importorskip("embreex")
    from voar.simulate.render import RayCaster

    return RayCaster(truth)


def test_the_site_is_built_in(site, truth):
    assert site.frame.epsg == 32632
    assert site.aoi_local.area == pytest.approx(120.0 * 100.0, rel=1e-3)
    kinds = site.samples.counts_by_kind()
    assert kinds["wall"] > 5000 and kinds["roof"] > 2000
    assert truth.source.startswith("synthetic-inspection")
    assert set(np.unique(truth.face_class)) == {CLASS_GROUND, CLASS_ROOF, CLASS_WALL, CLASS_TREE}
    fn = truth.face_normals()
    assert (fn[truth.face_class == CLASS_GROUND, 2] > 0.9).all() and (fn[truth.face_class == CLASS_ROOF, 2] > 0.99).all()
    # Walls stand upright, except the tank's underside, which faces straight down.
    wall = fn[truth.face_class == CLASS_WALL]
    assert ((np.abs(wall[:, 2]) < 1e-9) | (wall[:, 2] < -0.999)).all()


def test_the_truth_seen_from_above_is_the_dsm(site, caster):
    rng = np.random.default_rng(3)
    x0, y0, x1, y1 = site.aoi_local.bounds
    x, y = rng.uniform(x0, x1, 100_000), rng.uniform(y0, y1, 100_000)
    top = 1000.0
    dist, face = caster.cast(np.stack([x, y, np.full_like(x, top)], axis=1), np.tile(DOWN, (x.size, 1)))
    assert (face >= 0).all()
    err = np.abs(top - dist - inspection_heights(x, y))
    # Away from the edges (no step within 0.3 m) the mesh is the closed form: the ground and
    # flat tops within a few millimetres, the polygonal crowns within their chords.
    edge = np.zeros(x.size, bool)
    for dx, dy in ((0.3, 0), (-0.3, 0), (0, 0.3), (0, -0.3), (0.2, 0.2), (-0.2, -0.2), (0.2, -0.2), (-0.2, 0.2)):
        edge |= np.abs(inspection_heights(x + dx, y + dy) - inspection_heights(x, y)) > 0.5
    tree = caster.scene.face_class[face] == CLASS_TREE
    assert edge.mean() < 0.05
    assert err[~edge & ~tree].max() < 0.01
    assert err[~edge & tree].max() < 0.03
    assert tree.sum() > 1000


def test_the_courtyard_is_open_to_the_sky(caster):
    block = _feature("building")
    cx, cy = block["centre"]
    dist, face = caster.cast(np.array([[cx, cy, 500.0]]), DOWN[None, :])
    assert caster.scene.face_class[face[0]] == CLASS_GROUND
    assert 500.0 - dist[0] == pytest.approx(float(inspection_ground(cx, cy)), abs=0.01)
    # A level ray from the courtyard's centre meets the courtyard's own wall, facing it.
    b = math.radians(block["bearing_deg"])
    along = np.array([math.sin(b), math.cos(b), 0.0])
    mid = block["base_m"] + 6.0
    dist, face = caster.cast(np.array([[cx, cy, mid]]), along[None, :])
    assert dist[0] == pytest.approx(block["court_length_m"] / 2, abs=1e-3)
    assert caster.scene.face_class[face[0]] == CLASS_WALL
    assert caster.scene.face_normals()[face[0]] @ along == pytest.approx(-1.0)


def test_the_tank_stands_on_legs_over_open_space(caster):
    tower = _feature("water-tower")
    cx, cy = tower["centre"]
    r = tower["diameter_m"] / 2
    start = cx - r - 10.0
    # Level rays below the tank, between the rows of legs: nothing until well past the tower.
    for h in (2.0, 5.0, tower["tank_bottom_m"] - tower["base_m"] - 0.5):
        z = tower["base_m"] + h
        dist, _ = caster.cast(np.array([[start, cy, z], [cx, cy - r - 10.0, z]]), np.array([[1.0, 0, 0], [0, 1.0, 0]]))
        assert (dist > 10.0 + 2 * r + 1.0).all()
    # Through a row of legs, the first leg stops the ray at its face.
    lx, ly = tower["legs"][1]  # the north-west leg
    dist, face = caster.cast(np.array([[start, ly, tower["base_m"] + 5.0]]), np.array([[1.0, 0, 0]]))
    assert start + dist[0] == pytest.approx(lx - tower["leg_side_m"] / 2, abs=1e-3)
    assert caster.scene.face_class[face[0]] == CLASS_WALL
    # From below, the underside; from above, the top.
    dist, face = caster.cast(np.array([[cx, cy, tower["base_m"] + 2.0]]), np.array([[0, 0, 1.0]]))
    assert tower["base_m"] + 2.0 + dist[0] == pytest.approx(tower["tank_bottom_m"], abs=1e-3)
    assert caster.scene.face_class[face[0]] == CLASS_WALL and caster.scene.face_normals()[face[0], 2] < -0.999
    dist, face = caster.cast(np.array([[cx + 1.0, cy, 500.0]]), DOWN[None, :])
    assert 500.0 - dist[0] == pytest.approx(tower["top_m"], abs=1e-3)
    assert caster.scene.face_class[face[0]] == CLASS_ROOF


def _welded(parts):
    """(vertices, faces) of mesh parts with coincident vertices (within 1 um) merged, and
    the triangles that collapse under the merge (a disc's or a pole's) dropped."""
    verts = np.concatenate([p[0] for p in parts])
    offsets = np.cumsum([0] + [p[0].shape[0] for p in parts[:-1]])
    faces = np.concatenate([p[1] + o for p, o in zip(parts, offsets)])
    pairs = np.array(sorted(cKDTree(verts).query_pairs(1e-6)), dtype=np.int64).reshape(-1, 2)
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(verts), len(verts)))
    _, label = connected_components(graph, directed=False)
    f = label[faces]
    f = f[(f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])]
    return verts, label, f


def _open_edges(faces):
    """Directed edges with no opposite partner, and whether any edge is used twice one way."""
    directed = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    keys = set(map(tuple, directed))
    duplicated = len(keys) < len(directed)
    return [e for e in keys if (e[1], e[0]) not in keys], duplicated


def _representatives(label):
    """One original vertex of each welded vertex."""
    rep = np.zeros(label.max() + 1, np.int64)
    rep[label] = np.arange(len(label))
    return rep


def _volume(verts, label, faces):
    p = verts[_representatives(label)][faces]
    return float(np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() / 6.0)


def test_the_tank_and_the_crowns_are_closed_and_the_block_is_closed_above_ground():
    from voar.simulate.truth import inspection_meshes

    tower = _feature("water-tower")
    origin = np.array([*tower["centre"], 0.0])
    tank = [(v - origin, f, c) for v, f, c in inspection_meshes(tower)[:3]]
    verts, label, faces = _welded(tank)
    open_edges, duplicated = _open_edges(faces)
    assert not open_edges and not duplicated
    r = tower["diameter_m"] / 2
    height = tower["top_m"] - tower["tank_bottom_m"]
    # Outward normals: a positive volume, a 96-gon's short of the cylinder.
    assert _volume(verts, label, faces) == pytest.approx(math.pi * r * r * height, rel=2e-3)

    tree = next(f for f in inspection_features() if f["kind"] == "tree")
    origin = np.array([*tree["centre"], tree["crown_centre_m"]])
    crown = [(v - origin, f, c) for v, f, c in inspection_meshes(tree)[-1:]]
    assert crown[0][2] == CLASS_TREE
    verts, label, faces = _welded(crown)
    open_edges, duplicated = _open_edges(faces)
    assert not open_edges and not duplicated
    a, half = tree["crown_diameter_m"] / 2, tree["crown_half_depth_m"]
    assert _volume(verts, label, faces) == pytest.approx(4 / 3 * math.pi * a * a * half, rel=2e-2)

    block = _feature("building")
    origin = np.array([*block["centre"], 0.0])
    parts = [(v - origin, f, c) for v, f, c in inspection_meshes(block)]
    verts, label, faces = _welded(parts)
    open_edges, duplicated = _open_edges(faces)
    assert not duplicated
    # Open only along its foot, just below the ground: the walls' bottom edges, outside and
    # round the courtyard.
    p = verts[_representatives(label)] + origin
    foot = inspection_ground(p[:, 0], p[:, 1]) - FOOT_M
    assert open_edges and all(abs(p[i, 2] - foot[i]) < 1e-9 and abs(p[j, 2] - foot[j]) < 1e-9 for i, j in open_edges)


def test_the_judge_asks_for_the_surface_a_camera_could_see(truth):
    """No buried wall and no ground under the block's roof: the measured areas are the
    visible surface's, in closed form."""
    areas = truth.face_areas()
    measured = truth.in_aoi & truth.measured()
    block, tower = _feature("building"), _feature("water-tower")
    height = block["top_m"] - block["base_m"]
    perimeter = 2 * (block["length_m"] + block["width_m"] + block["court_length_m"] + block["court_width_m"])
    r = tower["diameter_m"] / 2
    tank = 2 * math.pi * r * (tower["top_m"] - tower["tank_bottom_m"]) + math.pi * r * r
    legs = 4 * 4 * tower["leg_side_m"] * (tower["tank_bottom_m"] - tower["base_m"])
    wall = areas[measured & (truth.face_class == CLASS_WALL)].sum()
    # The walls stand on swells (their height varies by decimetres) and reach 5 cm below them.
    assert wall == pytest.approx(perimeter * height + tank + legs, rel=0.01)
    roof = areas[measured & (truth.face_class == CLASS_ROOF)].sum()
    footprint = block["length_m"] * block["width_m"] - block["court_length_m"] * block["court_width_m"]
    assert roof == pytest.approx(footprint + math.pi * r * r, rel=2e-3)
    ground = areas[measured & (truth.face_class == CLASS_GROUND)].sum()
    # The AOI less the block's footprint, but for the half-cells its walls cross, a little
    # more for the swells' slope.
    assert ground == pytest.approx(120.0 * 100.0 - footprint, rel=0.01)


def test_trees_block_wall_views(caster):
    """A level ray from beyond each tree next to the block, through its crown towards the
    wall, stops at the tree."""
    block = _feature("building")
    bx, by = block["centre"]
    for tree in (f for f in inspection_features() if f["kind"] == "tree"):
        tx, ty = tree["centre"]
        along, across = building_frame(block, np.array(tx), np.array(ty))
        if max(abs(along) - block["length_m"] / 2, abs(across) - block["width_m"] / 2) > 6.0:
            continue  # not beside the block
        towards = np.array([bx - tx, by - ty, 0.0])
        towards /= np.linalg.norm(towards)
        start = np.array([tx, ty, tree["crown_centre_m"]]) - 10.0 * towards
        dist, face = caster.cast(start[None, :], towards[None, :])
        assert caster.scene.face_class[face[0]] == CLASS_TREE
        assert dist[0] < 10.0


def test_tree_faces_are_not_measured(truth):
    from voar.simulate.measure import accuracy, completeness, sample_surface

    tree = truth.face_class == CLASS_TREE
    assert not truth.measured()[tree].any() and truth.measured()[~tree].all()
    assert CLASS_TREE not in CLASS_NAMES
    # A cloud exactly on the trees (in the AOI): no error counted, no completeness credited.
    pts, face = sample_surface(truth, 20_000, seed=1)
    pts = pts[tree[face]]
    acc = accuracy(truth, pts)
    assert acc.summary["n_points"] == 0 and acc.summary["n_on_occluders"] == pts.shape[0] > 0
    assert not acc.kept.any()
    point_class = truth.face_class[acc.face]
    comp = completeness(truth, pts, n_samples=20_000, point_class=point_class)
    areas = truth.face_areas()
    measured_area = areas[truth.in_aoi & ~tree].sum()
    assert comp["area_m2"] == pytest.approx(measured_area)
    assert set(comp["by_class"]) == {"ground", "roof", "wall"}
    assert comp["10cm"] == 0.0
    # Without the classes, the trees' points credit only the measured surface near them.
    assert completeness(truth, pts, n_samples=20_000)["10cm"] < 0.01


def test_samples_on_a_crown_find_no_true_surface(truth):
    """The DSM holds a crown as a roof: its samples are not compared with the tree."""
    from voar.simulate.visibility import true_points

    tree = next(f for f in inspection_features() if f["kind"] == "tree")
    tx, ty = tree["centre"]
    xyz = np.array([[tx, ty, tree["top_m"]], [tx + 1.0, ty, float(inspection_heights(tx + 1.0, ty))]])
    normal = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    _, _, ok = true_points(truth, xyz, normal, reach_m=0.8)
    assert not ok.any()
    block = _feature("building")
    b = math.radians(block["bearing_deg"])
    bx, by = block["centre"]
    roof = np.array([[bx + 9.0 * math.sin(b), by + 9.0 * math.cos(b), block["top_m"]]])
    points, face, ok = true_points(truth, roof, normal[:1], reach_m=0.8)
    assert ok.all() and truth.face_class[face[0]] == CLASS_ROOF
