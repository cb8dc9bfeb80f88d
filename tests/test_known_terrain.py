"""Known terrain: the margin stops at the raster, wide holes are left out on request, and no
camera or route relies on heights the raster does not give."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import shapely
from affine import Affine
from conftest import write_geojson_polygon, write_geotiff, write_job
from pyproj import Transformer

from voar.camera import get_camera
from voar.config import NetworkSpec, OptimizerSpec, RouteSpec, SiteSpec
from voar.errors import InfeasibleMission, SiteError
from voar.optimize.breed import breed_children
from voar.optimize.greedy import candidate_lattice
from voar.optimize.island import GASettings
from voar.optimize.problem import problem_for
from voar.route.plan import plan_route
from voar.site import build_site
from voar.site.samples import KIND_WALL
from voar.site.terrain import MEASURED, UNKNOWN

CENTRE = (-111.855, 39.957)  # UTM 12N
UTM = "EPSG:32612"
#: The lake: a disc of nodata this far from the AOI's centre, 35 % of the 120 m square AOI.
LAKE_R = 40.0
LAKE_OFFSET = (-15.0, 10.0)

CAMERA = get_camera("gopro-hero3-black-12mp")


def _centre_utm():
    return Transformer.from_crs("EPSG:4326", UTM, always_xy=True).transform(*CENTRE)


def _aoi(tmp_path, half=60.0, chamfer=0.0) -> Path:
    """A square AOI round the centre, its corners cut back by ``chamfer`` metres."""
    cx, cy = _centre_utm()
    to_ll = Transformer.from_crs(UTM, "EPSG:4326", always_xy=True)
    square = shapely.box(cx - half, cy - half, cx + half, cy + half)
    if chamfer:
        square = square.intersection(
            shapely.Point(cx, cy)
            .buffer(np.hypot(half, half) - chamfer, quad_segs=1)
            .envelope.intersection(shapely.box(cx - half, cy - half, cx + half, cy + half))
        )
        square = shapely.Polygon(
            [
                (cx - half + chamfer, cy - half),
                (cx + half - chamfer, cy - half),
                (cx + half, cy - half + chamfer),
                (cx + half, cy + half - chamfer),
                (cx + half - chamfer, cy + half),
                (cx - half + chamfer, cy + half),
                (cx - half, cy + half - chamfer),
                (cx - half, cy - half + chamfer),
            ]
        )
    ring = [to_ll.transform(x, y) for x, y in square.exterior.coords]
    return write_geojson_polygon(tmp_path / "aoi.geojson", ring)


def _dsm(tmp_path, lake: bool = True, east_m: float = 140.0, crs: str = UTM) -> Path:
    """A gentle slope with a 12 m block, 1 m cells, 140 m out from the centre (``east_m`` to the
    east); with ``lake`` a disc of nodata over 35 % of the AOI."""
    cx, cy = Transformer.from_crs("EPSG:4326", crs, always_xy=True).transform(*CENTRE)
    west, north = cx - 140.0, cy + 140.0
    nx, ny = int(140 + east_m), 280
    transform = Affine(1.0, 0, west, 0, -1.0, north)
    cols, rows = np.meshgrid(np.arange(nx) + 0.5, np.arange(ny) + 0.5)
    x, y = west + cols - cx, north - rows - cy
    z = 1500.0 + 0.02 * x + 0.01 * y
    z[(np.abs(x - 35.0) < 8) & (np.abs(y + 35.0) < 8)] += 12.0
    if lake:
        z[np.hypot(x - LAKE_OFFSET[0], y - LAKE_OFFSET[1]) < LAKE_R] = -9999.0
    return write_geotiff(tmp_path / "dsm.tif", z, transform, crs, nodata=-9999.0)


def _site(tmp_path, **spec):
    dem = spec.pop("dem", None) or _dsm(tmp_path)
    return build_site(SiteSpec(aoi=str(_aoi(tmp_path)), dem=str(dem), cell_m=1.0, **spec))


def _over_unknown(site, xy) -> np.ndarray:
    return site.terrain.unknown_at(xy[:, 0], xy[:, 1])


def test_a_wide_hole_is_refused_with_both_remedies(tmp_path):
    with pytest.raises(SiteError) as info:
        _site(tmp_path)
    message = str(info.value)
    assert "site.max_fill_m" in message and 'site.nodata = "exclude"' in message
    assert "\n" not in message


def test_exclude_surveys_only_what_the_raster_knows(tmp_path):
    site = _site(tmp_path, nodata="exclude")
    t = site.terrain
    cx, cy = site.frame.to_local(*CENTRE)
    gx, gy = np.meshgrid(t.xs_m - cx, t.ys_m - cy)
    in_lake = np.hypot(gx - LAKE_OFFSET[0], gy - LAKE_OFFSET[1]) < LAKE_R - 1.5
    outside = np.hypot(gx - LAKE_OFFSET[0], gy - LAKE_OFFSET[1]) > LAKE_R + 1.5
    assert (t.state[in_lake] == UNKNOWN).all()
    assert (t.state[outside] == MEASURED).all()
    # No sample in the hole, and none on the made-up faces at its shore.
    s = site.samples
    r = np.hypot(s.xyz[:, 0] - cx - LAKE_OFFSET[0], s.xyz[:, 1] - cy - LAKE_OFFSET[1])
    assert r.min() > LAKE_R - 1.5
    surface = s.kind != KIND_WALL
    assert s.area_m2[surface].sum() == pytest.approx(120.0 * 120.0 - np.pi * LAKE_R**2, rel=0.02)
    assert s.counts_by_kind()["wall"] > 0  # the block's walls are still there
    # The hole stands in at the highest known height on its shore: never lower than what is there.
    shore = ~in_lake & ~outside & (t.state != UNKNOWN)
    assert np.isfinite(t.heights_m).all()
    assert t.heights_m[in_lake].min() == pytest.approx(t.heights_m[shore].max(), abs=0.05)
    (note,) = [n for n in site.notes if "site.nodata" in n]
    share = float(note.split("% of the AOI")[0].split()[-1])
    assert share == pytest.approx(100 * np.pi * LAKE_R**2 / 120.0**2, abs=1.0)


def test_the_margin_shrinks_to_the_raster_and_says_how_far(tmp_path):
    # The raster ends 75 m east of the centre: 15 m past the AOI, not the 45 m asked.
    site = _site(tmp_path, dem=_dsm(tmp_path, lake=False, east_m=75.0), margin_m=45.0)
    t = site.terrain
    cx, _ = site.frame.to_local(*CENTRE)
    assert t.bounds_m[2] <= cx + 75.0
    assert t.state is None  # nothing unknown is left: the grid stops where the raster does
    (note,) = [n for n in site.notes if "shrunk" in n]
    assert "45 m shrunk to 15 m on the east" in note or "45 m shrunk to 14 m on the east" in note
    assert "west" not in note and "north" not in note and "south" not in note


def test_a_raster_turned_against_the_frame_leaves_hatched_slivers(tmp_path):
    # UTM 13N is turned some 4 degrees against the site's UTM 12N frame, and its east edge runs
    # 64 m east of the centre: through the corners of the AOI's bounding box, past the AOI.
    dem = _dsm(tmp_path, lake=False, east_m=64.0, crs="EPSG:32613")
    aoi = _aoi(tmp_path, chamfer=20.0)
    site = build_site(SiteSpec(aoi=str(aoi), dem=str(dem), cell_m=1.0, margin_m=45.0))
    t = site.terrain
    unknown = t.state == UNKNOWN
    assert 0 < unknown.sum() < 0.02 * unknown.size
    gx, gy = np.meshgrid(t.xs_m, t.ys_m)
    assert not shapely.contains_xy(site.aoi_local, gx[unknown], gy[unknown]).any()
    # What stands in for them is no lower than the known ground around them.
    assert t.heights_m[unknown].min() >= t.heights_m[~unknown].max() - 1e-9 - 20.0
    assert not site.terrain.unknown_at(site.samples.xyz[:, 0], site.samples.xyz[:, 1]).all()
    from voar.plots.site import plot_site

    plot_site(site, tmp_path / "site.png")
    assert (tmp_path / "site.png").stat().st_size > 10_000


@pytest.fixture(scope="module")
def lake_site(tmp_path_factory):
    return _site(tmp_path_factory.mktemp("lake"), nodata="exclude")


@pytest.mark.parametrize("pitch", ["nadir", "free"])
def test_no_camera_stands_over_unknown_terrain(lake_site, pitch):
    site = lake_site
    camera = get_camera("gopro-hero3-black-12mp")
    problem = problem_for(site, camera, NetworkSpec(photos=40, pitch=pitch))
    rng = np.random.default_rng(4)
    raw = problem.lower + rng.random((4000, 5)) * (problem.upper - problem.lower)
    assert _over_unknown(site, raw[:, :2]).mean() > 0.08  # the bounds alone would put many there
    assert not _over_unknown(site, problem.random(rng, 4000)[:, :2]).any()
    clipped = problem.clip(raw)
    assert not _over_unknown(site, clipped[:, :2]).any()
    assert problem.over_known(clipped).all()
    assert np.all((clipped >= problem.lower) & (clipped <= problem.upper))
    # The compiled breeding kernel moves its mutated cameras the same way.
    genomes = np.stack([problem.clip(problem.random(rng)) for _ in range(16)])
    poses = np.stack([problem.decode(g) for g in genomes])
    settings = GASettings.from_spec(OptimizerSpec(population=16, generations=10, mutation_cameras=40))
    for generation in range(5):
        children, child_poses, *_ = breed_children(rng, genomes, poses, rng.random(16), problem, settings, generation)
        assert not _over_unknown(site, children.reshape(-1, 5)[:, :2]).any()
        np.testing.assert_allclose(child_poses.reshape(-1, 5), problem.decode(children.reshape(-1, 5)))
        genomes, poses = children, child_poses
    # Greedy's lattice offers no pose over the hole.
    lattice = candidate_lattice(site, camera, problem, max_candidates=3000)
    assert lattice.shape[0] > 100 and not _over_unknown(site, lattice[:, :2]).any()


def _legs(route):
    return [(s.path[i], s.path[i + 1]) for s in route.sorties for i in range(1, len(s.path) - 2)]


def test_legs_over_unknown_terrain_climb_or_are_refused(lake_site):
    site = lake_site
    cx, cy = site.frame.to_local(*CENTRE)
    lx, ly = cx + LAKE_OFFSET[0], cy + LAKE_OFFSET[1]
    # Two photos on either shore: the leg between them crosses the lake.
    xy = np.array([[lx - LAKE_R - 4, ly], [lx + LAKE_R + 4, ly], [lx + LAKE_R + 4, ly - 20]])
    poses = np.column_stack([xy, site.terrain.height_at(xy[:, 0], xy[:, 1]) + 15.0, np.zeros(3), np.full(3, -90.0)])
    spec = RouteSpec(unknown_clearance_m=25.0)
    route = plan_route(site, poses, spec, NetworkSpec(max_agl_m=80.0, ceiling_agl_m=120.0), CAMERA)
    lake_top = float(site.terrain.heights_m[site.terrain.state == UNKNOWN].max())
    crossing = 0
    for a, b in _legs(route):
        t = np.linspace(0.0, 1.0, 200)[:, None]
        pts = a + t * (b - a)
        over = site.terrain.unknown_at(pts[:, 0], pts[:, 1])
        if over.any():
            crossing += 1
            assert pts[over, 2].min() >= lake_top + 25.0 - 1e-6
    assert crossing > 0
    assert any("do not know" in n or "does not know" in n for n in route.notes)
    with pytest.raises(InfeasibleMission, match='route.unknown_terrain = "climb"'):
        plan_route(site, poses, RouteSpec(unknown_terrain="refuse"), NetworkSpec(max_agl_m=80.0, ceiling_agl_m=120.0), CAMERA)


def test_plan_with_exclude_reports_coverage_of_the_known_area(tmp_path, cli, monkeypatch):
    monkeypatch.chdir(tmp_path)
    dem = _dsm(tmp_path)
    aoi = _aoi(tmp_path)
    job = write_job(
        tmp_path / "job.toml",
        f"""
name = "lake"
[site]
aoi = "{aoi.name}"
dem = "{dem.name}"
cell_m = 2.0
nodata = "exclude"
[network]
photos = 20
[optimizer]
generations = 8
islands = 1
population = 12
""",
    )
    code, out, err = cli("plan", str(job), "--quiet", "--json")
    assert code == 0, err
    summary = json.loads(out)
    notes = " ".join(summary["site"]["notes"])
    assert 'site.nodata = "exclude"' in notes
    # Coverage is of the known area: the lake holds no sample, so the surveyed area is the shore's.
    area = summary["site"]["area_by_kind_m2"]["ground"] + summary["site"]["area_by_kind_m2"]["roof"]
    assert area == pytest.approx(120.0 * 120.0 - np.pi * LAKE_R**2, rel=0.05)
    from voar.poses import read_poses

    site = build_site(SiteSpec(aoi=str(aoi), dem=str(dem), cell_m=2.0, nodata="exclude"))
    poses = read_poses(Path(summary["run_dir"]) / "network.csv", site.frame)
    assert len(poses) == 20 and not _over_unknown(site, poses[:, :2]).any()
