"""The standard lawn-mower survey (voar.grid): spacing, line layout, order, heights, errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from shapely import affinity

from voar.camera import custom_camera, get_camera
from voar.config import GridSpec, NetworkSpec, SiteSpec
from voar.errors import ConfigError, VoarError
from voar.grid import (
    ALTITUDE_STEP_M,
    GridPlan,
    grid_altitude_for_gsd,
    grid_spacing_m,
    longest_edge_angle_deg,
    standard_grid,
)
from voar.site import Site, build_site
from voar.site.crs import LocalFrame
from voar.site.samples import make_samples
from voar.site.terrain import TerrainGrid

# Real UTM-sized coordinates (zone 12N), so rounding at 4.4e6 m is exercised too.
X0, Y0 = 500_000.0, 4_400_000.0
P4 = get_camera("dji-phantom-4-rtk")  # 13.2 x 8.8 mm, f 8.8 mm: footprint 1.5 H x 1.0 H
NET = NetworkSpec()


def synthetic_site(aoi_local, height_m=100.0, slope_east=0.0, cell_m=5.0, margin_m=60.0) -> Site:
    """A Site over a plane ``height_m + slope_east (x - X0)`` covering the AOI plus a margin."""
    xmin, ymin, xmax, ymax = aoi_local.bounds
    x0 = math.floor((xmin - margin_m) / cell_m) * cell_m
    y0 = math.ceil((ymax + margin_m) / cell_m) * cell_m
    nx = int(math.ceil((xmax + margin_m - x0) / cell_m)) + 1
    ny = int(math.ceil((y0 - (ymin - margin_m)) / cell_m)) + 1
    xs = x0 + cell_m * np.arange(nx)
    heights = np.broadcast_to(height_m + slope_east * (xs - X0), (ny, nx)).astype(np.float64)
    terrain = TerrainGrid(heights_m=heights, x0_m=x0, y0_m=y0, cell_m=cell_m, epsg=32612)
    return Site(
        name="synthetic",
        aoi=None,
        frame=LocalFrame(32612),
        aoi_local=aoi_local,
        terrain=terrain,
        samples=make_samples(terrain, aoi_local),
        dem_source="synthetic plane",
    )


def rect(width_m, length_m):
    """Axis-aligned rectangle: ``width_m`` east-west, ``length_m`` north-south."""
    return shapely.box(X0, Y0, X0 + width_m, Y0 + length_m)


@pytest.fixture(scope="module")
def mill():
    return build_site(SiteSpec(demo="tintic-mill", cell_m=3.0))


@pytest.fixture(scope="module")
def gopro():
    return get_camera("gopro-hero3-black-12mp")


def grid(site, camera=P4, network=NET, **spec):
    return standard_grid(site, camera, GridSpec(**spec), network)


def heading_deg(dx, dy):
    return np.degrees(np.arctan2(dx, dy)) % 360.0


def assert_inside(plan: GridPlan, aoi):
    assert shapely.dwithin(aoi, shapely.points(plan.poses[:, :2]), 1e-6).all()


# --- spacing and altitude -------------------------------------------------------------------


def test_spacing_of_phantom_4_rtk_at_50_m_matches_hand_computation():
    # Footprint at 50 m: 13.2 * 50 / 8.8 = 75 m across, 8.8 * 50 / 8.8 = 50 m along.
    assert P4.footprint_m(50.0) == pytest.approx((75.0, 50.0))
    assert grid_spacing_m(P4, 50.0, 0.8, 0.7) == pytest.approx((50.0 * 0.2, 75.0 * 0.3))
    plan = grid(synthetic_site(rect(200, 300)), altitude_agl_m=50.0, front_overlap=0.75, side_overlap=0.6)
    assert plan.spacing_m == pytest.approx((12.5, 30.0))
    assert plan.altitude_agl_m == 50.0
    assert any("altitude 50 m (grid.altitude_agl_m)" in n for n in plan.notes)


def test_gsd_gives_the_altitude_of_eq_3_1():
    gsd_m = P4.gsd_m(50.0)
    assert grid_altitude_for_gsd(P4, gsd_m) == pytest.approx(50.0)
    plan = grid(synthetic_site(rect(200, 300)), gsd_m=gsd_m)
    assert plan.altitude_agl_m == pytest.approx(50.0)
    assert plan.spacing_m == pytest.approx((10.0, 22.5))
    assert any("GSD" in n and "asked" in n for n in plan.notes)


def test_default_altitude_is_network_max_agl():
    plan = grid(synthetic_site(rect(200, 300)), network=NetworkSpec(max_agl_m=40.0))
    assert plan.altitude_agl_m == 40.0
    assert any("network.max_agl_m" in n for n in plan.notes)


# --- line layout ----------------------------------------------------------------------------


def test_angle_0_flies_north_south_lines_with_the_analytic_count():
    w, length = 200.0, 305.0
    plan = grid(synthetic_site(rect(w, length)), altitude_agl_m=50.0, angle_deg=0.0)
    along, across = 10.0, 22.5
    n_lines = math.ceil(w / across)  # 9: outer lines within half a spacing of the edges
    per_line = math.ceil(length / along) + 1  # both ends, at most 10 m apart
    assert plan.n == n_lines * per_line == 288
    assert plan.n_lines == n_lines
    assert set(np.round(plan.poses[:, 3], 9)) == {0.0, 180.0}
    x_lines = np.array([plan.poses[plan.line == k, 0] for k in range(n_lines)])
    # Each line has one x (runs north-south), lines evenly spaced and centred on the AOI.
    assert np.ptp(x_lines, axis=1) == pytest.approx(np.zeros(n_lines), abs=1e-6)
    expected_x = X0 + w / 2 + (np.arange(n_lines) - (n_lines - 1) / 2) * across
    assert x_lines[:, 0] == pytest.approx(expected_x, abs=1e-6)
    for k in range(n_lines):
        y = plan.poses[plan.line == k, 1]
        assert min(y) == pytest.approx(Y0, abs=1e-6) and max(y) == pytest.approx(Y0 + length, abs=1e-6)
        steps = np.abs(np.diff(y))
        assert steps == pytest.approx(np.full(per_line - 1, length / (per_line - 1)))
        assert steps.max() <= along + 1e-9
    assert_inside(plan, rect(w, length))


def test_angle_90_flies_east_west_lines():
    w, length = 200.0, 305.0
    plan = grid(synthetic_site(rect(w, length)), altitude_agl_m=50.0, angle_deg=90.0)
    assert set(np.round(plan.poses[:, 3], 9)) == {90.0, 270.0}
    assert plan.n == math.ceil(length / 22.5) * (math.ceil(w / 10.0) + 1)
    for k in range(plan.n_lines):
        assert np.ptp(plan.poses[plan.line == k, 1]) == pytest.approx(0.0, abs=1e-6)


def test_serpentine_alternates_and_yaw_is_the_direction_of_flight(mill, gopro):
    plan = grid(mill, gopro, altitude_agl_m=40.0, angle_deg=20.0)
    assert plan.line[0] == 0 and np.all(np.diff(plan.line) >= 0)
    assert np.array_equal(np.unique(plan.line), np.arange(plan.n_lines))
    for k in range(plan.n_lines):
        pose = plan.poses[plan.line == k]
        expected = 20.0 if k % 2 == 0 else 200.0
        assert pose[:, 3] == pytest.approx(np.full(len(pose), expected))
        if len(pose) > 1:
            d = np.diff(pose[:, :2], axis=0)
            assert heading_deg(d[:, 0], d[:, 1]) == pytest.approx(np.full(len(d), expected), abs=1e-6)


def test_serpentine_turns_on_a_rectangle_are_one_line_spacing():
    plan = grid(synthetic_site(rect(200, 305)), altitude_agl_m=50.0, angle_deg=0.0)
    starts = np.flatnonzero(np.diff(plan.line)) + 1
    turns = np.hypot(*(plan.poses[starts, :2] - plan.poses[starts - 1, :2]).T)
    assert turns == pytest.approx(np.full(plan.n_lines - 1, plan.spacing_m[1]))


def test_photos_lie_inside_the_aoi_on_the_mill(mill, gopro):
    plan = grid(mill, gopro, photos=80)
    assert_inside(plan, mill.aoi_local)
    assert plan.poses.shape == (plan.n, 5) and plan.poses.dtype == np.float64
    assert plan.poses.flags.c_contiguous
    assert plan.line.shape == (plan.n,) and plan.line.dtype == np.int32
    assert np.all(plan.poses[:, 4] == -90.0)


def test_a_hole_splits_a_line_into_two_flown_segments():
    outer = rect(200, 200)
    hole = shapely.box(X0 + 80, Y0 + 60, X0 + 120, Y0 + 140)
    aoi = shapely.Polygon(outer.exterior.coords, [hole.exterior.coords])
    plan = grid(synthetic_site(aoi), altitude_agl_m=50.0, angle_deg=0.0)
    # Lines at x = 10, 32.5, ..., 190 m: only x = 100 crosses the hole, leaving two 60 m segments.
    assert plan.n == 8 * 21 + 2 * (math.ceil(60 / 10) + 1) == 182
    assert_inside(plan, aoi)
    assert not shapely.contains_xy(hole, plan.poses[:, 0], plan.poses[:, 1]).any()
    middle = plan.poses[plan.line == 4]
    assert len(middle) == 14 and middle[:, 3] == pytest.approx(np.zeros(14))  # flown north, as line 0
    assert np.all(np.diff(middle[:, 1]) > 0)


def test_multipolygon_parts_are_all_flown():
    a = rect(100, 100)
    b = affinity.translate(a, 300.0, 50.0)
    aoi = shapely.MultiPolygon([a, b])
    plan = grid(synthetic_site(aoi), altitude_agl_m=50.0, angle_deg=0.0)
    assert_inside(plan, aoi)
    in_a = shapely.contains_xy(a.buffer(1e-6), plan.poses[:, 0], plan.poses[:, 1])
    in_b = shapely.contains_xy(b.buffer(1e-6), plan.poses[:, 0], plan.poses[:, 1])
    assert np.all(in_a | in_b)
    # 400 m wide bbox -> 18 lines 22.5 m apart; 5 cross each part, 11 per line (100 m at <= 10 m).
    assert in_a.sum() == in_b.sum() == 5 * 11
    assert plan.n_lines == 10  # lines over the gap have no photo and are not counted


def test_crosshatch_appends_a_perpendicular_pass():
    site = synthetic_site(rect(200, 200))
    single = grid(site, altitude_agl_m=50.0, angle_deg=0.0)
    cross = grid(site, altitude_agl_m=50.0, angle_deg=0.0, crosshatch=True)
    assert cross.n == 2 * single.n  # a square: both passes have the same analytic count
    first, second = cross.poses[: single.n], cross.poses[single.n :]
    assert np.array_equal(first, single.poses)
    assert set(np.round(second[:, 3], 9)) <= {90.0, 270.0}
    assert cross.line[single.n] == single.n_lines and cross.n_lines == 2 * single.n_lines
    # The second pass starts at the corner nearest to the first pass's end.
    assert np.hypot(*(second[0, :2] - first[-1, :2])) < cross.spacing_m[1]
    assert any("crosshatch" in n for n in cross.notes)


def test_crosshatch_on_the_mill_roughly_doubles(mill, gopro):
    single = grid(mill, gopro, altitude_agl_m=45.0)
    cross = grid(mill, gopro, altitude_agl_m=45.0, crosshatch=True)
    assert 1.7 * single.n <= cross.n <= 2.3 * single.n
    a = single.angle_deg
    second = cross.poses[single.n :, 3]
    assert set(np.round(second, 6)) == {round((a + 90) % 360, 6), round((a + 270) % 360, 6)}
    assert_inside(cross, mill.aoi_local)


def test_longest_edge_sets_the_default_angle():
    thin = shapely.box(-200.0, -15.0, 200.0, 15.0)  # 400 m east-west
    for bearing in (30.0, 120.0, 0.0, 165.0):
        # Rotating counter-clockwise by (90 - bearing) turns east into that bearing from north.
        aoi = affinity.translate(affinity.rotate(thin, 90.0 - bearing, origin=(0, 0)), X0, Y0)
        assert longest_edge_angle_deg(aoi) == pytest.approx(bearing, abs=1e-6)
        plan = grid(synthetic_site(aoi, cell_m=10.0), altitude_agl_m=20.0)
        assert plan.angle_deg == pytest.approx(bearing, abs=1e-6)
        # 30 m wide; at 20 m the footprint is 30 m across, so lines are 9 m apart: 4 lines.
        assert plan.n_lines == 4
        assert plan.poses[plan.line == 0, 3] == pytest.approx(np.full((plan.line == 0).sum(), bearing % 360))
        assert set(np.round(plan.poses[:, 3], 6)) == {round(bearing % 360, 6), round((bearing + 180) % 360, 6)}
        assert any("longest edge" in n for n in plan.notes)


def test_collinear_vertices_do_not_split_the_longest_edge():
    # The 300 m south edge is cut into three 100 m pieces; the 150 m sides must not win.
    ring = [(0, 0), (100, 0), (200, 0), (300, 0), (300, 150), (0, 150)]
    aoi = shapely.Polygon([(X0 + x, Y0 + y) for x, y in ring])
    assert longest_edge_angle_deg(aoi) == pytest.approx(90.0)


# --- photo count ----------------------------------------------------------------------------


def test_photos_picks_the_altitude_whose_count_is_closest_and_hits_the_count(mill, gopro):
    # A small count the mill grid reaches within the network's altitude bounds.
    plan = grid(mill, gopro, photos=150)
    assert plan.n == 150
    # The altitude is the scan's whose count is closest (lowest on ties), as building the grid
    # at every altitude of the scan finds; only the front overlap moves to hit the count.
    h = NET.min_agl_m + ALTITUDE_STEP_M * np.arange(int((NET.max_agl_m - NET.min_agl_m) / ALTITUDE_STEP_M) + 1)
    counts = np.array([grid(mill, gopro, altitude_agl_m=float(a)).n for a in h])
    best = int(np.argmin(np.abs(counts - 150)))
    assert plan.altitude_agl_m == pytest.approx(h[best])
    assert any(f"grid has {counts[best]} photos (asked 150)" in n for n in plan.notes)
    if counts[best] != 150:
        assert any("so that the grid takes exactly the 150 photos asked" in n for n in plan.notes)
        asked = grid(mill, gopro, altitude_agl_m=float(h[best]))
        assert plan.spacing_m[1] == pytest.approx(asked.spacing_m[1])  # the lines stay where they were


@pytest.mark.parametrize("photos", [40, 41, 79, 80, 81])
def test_the_grid_takes_exactly_the_photos_asked(mill, gopro, photos):
    """The side-by-side comparison is at equal photos (a new user found 36 for 40, 78 for 80)."""
    assert grid(mill, gopro, photos=photos).n == photos


def test_a_count_no_grid_can_take_is_said():
    """A rectangle's lines are all alike, so they gain photos together: some counts no grid
    takes, and the note says what it took instead."""
    site = synthetic_site(rect(60, 60))
    plans = {n: grid(site, photos=n) for n in (21, 22, 24)}
    missed = {n: p for n, p in plans.items() if p.n != n}
    assert missed and any(p.n == n for n, p in plans.items())
    for n, p in missed.items():
        assert any(f"no altitude in range gives exactly {n} photos" in note and f"takes {p.n}" in note for note in p.notes)


def test_photos_beyond_the_altitude_limit_thin_the_overlaps(mill, gopro):
    # 80 photos (the thesis' count) need more than network.max_agl_m over the mill.
    plan = grid(mill, gopro, photos=80)
    assert plan.altitude_agl_m == NET.max_agl_m
    assert plan.n == 80
    assert any("overlaps were reduced" in n for n in plan.notes)
    full = grid(mill, gopro, altitude_agl_m=NET.max_agl_m)
    assert full.n > plan.n
    assert plan.spacing_m[0] > full.spacing_m[0] and plan.spacing_m[1] > full.spacing_m[1]


def test_photos_far_out_of_reach_takes_the_nearest_end_and_says_so():
    site = synthetic_site(rect(60, 60))
    plan = grid(site, photos=100_000)  # the smallest grid at 10 m is far fewer
    assert plan.altitude_agl_m == NET.min_agl_m
    assert any("no altitude in range comes closer" in n for n in plan.notes)


# --- heights --------------------------------------------------------------------------------


def test_terrain_mode_keeps_the_altitude_above_the_dsm(mill, gopro):
    plan = grid(mill, gopro, altitude_agl_m=31.5)
    ground = mill.terrain.height_at(plan.poses[:, 0], plan.poses[:, 1])
    assert plan.poses[:, 2] - ground == pytest.approx(np.full(plan.n, 31.5), abs=1e-9)
    assert np.ptp(plan.poses[:, 2]) > 5.0  # the mill's terraces really are followed


def test_takeoff_mode_flies_level_above_the_centroid(mill, gopro):
    plan = grid(mill, gopro, altitude_agl_m=31.5, height_ref="takeoff")
    c = mill.aoi_local.centroid
    takeoff = float(mill.terrain.height_at(c.x, c.y))
    assert plan.poses[:, 2] == pytest.approx(np.full(plan.n, takeoff + 31.5), abs=1e-9)
    assert np.ptp(plan.poses[:, 2]) == 0.0
    assert any("take-off point at the AOI centroid" in n for n in plan.notes)


def test_takeoff_mode_notes_photos_too_close_to_rising_ground():
    # 0.2 m per m eastwards: 40 m east of the centroid the ground has risen 8 m.
    site = synthetic_site(rect(200, 100), slope_east=0.2)
    plan = grid(site, altitude_agl_m=15.0, height_ref="takeoff", angle_deg=0.0)
    clearance = plan.poses[:, 2] - site.terrain.height_at(plan.poses[:, 0], plan.poses[:, 1])
    n_low = int((clearance < NET.min_agl_m).sum())
    assert n_low > 0
    assert any(f"{n_low} of {plan.n} photos are less than network.min_agl_m" in n for n in plan.notes)
    level = grid(synthetic_site(rect(200, 100)), altitude_agl_m=15.0, height_ref="takeoff")
    assert not any("less than network.min_agl_m" in n for n in level.notes)


def test_oblique_pitch_looks_forward_along_the_line():
    plan = grid(synthetic_site(rect(200, 300)), altitude_agl_m=50.0, angle_deg=0.0, pitch_deg=-45.0)
    assert np.all(plan.poses[:, 4] == -45.0)
    nadir = grid(synthetic_site(rect(200, 300)), altitude_agl_m=50.0, angle_deg=0.0)
    assert np.array_equal(plan.poses[:, :4], nadir.poses[:, :4])  # same spacing, yaw = flight direction
    assert any("pitch -45 deg" in n for n in plan.notes)


def test_same_request_same_plan(mill, gopro):
    a = grid(mill, gopro, photos=60, crosshatch=True)
    b = grid(mill, gopro, photos=60, crosshatch=True)
    assert np.array_equal(a.poses, b.poses) and np.array_equal(a.line, b.line) and a.notes == b.notes


# --- refusals -------------------------------------------------------------------------------


def test_altitude_above_the_ceiling_is_refused():
    site = synthetic_site(rect(200, 300))
    with pytest.raises(ConfigError, match=r"grid.altitude_agl_m is 150 m, outside .*\[10, 120\] m") as info:
        grid(site, altitude_agl_m=150.0)
    assert isinstance(info.value, VoarError) and isinstance(info.value, ValueError)
    with pytest.raises(ConfigError, match="is 5 m, outside"):
        grid(site, altitude_agl_m=5.0)
    with pytest.raises(ConfigError, match="grid.gsd_m"):
        grid(site, gsd_m=1.0)  # 1 m/px needs kilometres of height


def test_bad_overlap_is_refused_by_the_spec():
    with pytest.raises(ValueError, match="front_overlap"):
        GridSpec(front_overlap=1.0)
    with pytest.raises(ValueError, match="side_overlap"):
        GridSpec(side_overlap=-0.1)


def test_pitch_outside_the_gimbal_is_refused():
    fixed = custom_camera(
        name="fixed-nadir",
        sensor_w_mm=13.2,
        sensor_h_mm=8.8,
        focal_mm=8.8,
        image_w_px=5472,
        image_h_px=3648,
        gimbal_pitch_min_deg=-90.0,
        gimbal_pitch_max_deg=-90.0,
    )
    with pytest.raises(ConfigError, match="grid.pitch_deg is -45.*fixed-nadir"):
        grid(synthetic_site(rect(200, 300)), fixed, altitude_agl_m=50.0, pitch_deg=-45.0)


def test_no_photo_in_the_aoi_is_refused():
    # Two 4 m strips 12 m apart: one line fits the 20 m bbox and falls in the gap between them.
    aoi = shapely.MultiPolygon([shapely.box(X0, Y0, X0 + 4, Y0 + 100), shapely.box(X0 + 16, Y0, X0 + 20, Y0 + 100)])
    with pytest.raises(ConfigError, match="No grid photo falls inside the AOI"):
        grid(synthetic_site(aoi), altitude_agl_m=50.0, angle_deg=0.0)


def test_every_view_that_counts_meets_the_gsd_asked(mill, gopro, tmp_path):
    from voar.config import load_job
    from voar.evaluate import evaluate

    path = tmp_path / "job.toml"
    path.write_text('[site]\ndemo = "tintic-mill"\n[network]\ngsd_cm = 1.2\n', encoding="utf-8")
    spec = load_job(path).spec
    # Photos from 15 to 60 m above the ground: the upper ones are coarser than 1.2 cm/px everywhere.
    low, high = grid(mill, gopro, altitude_agl_m=15.0), grid(mill, gopro, altitude_agl_m=60.0)
    poses = np.vstack([low.poses, high.poses])
    result = evaluate(mill, gopro, poses, spec.fitness, spec.camera)
    assert result.view_gsd_m.size and result.view_gsd_m.max() <= 0.012 + 1e-12
    assert np.nanmax(result.best_gsd_m) <= 0.012 + 1e-12
    high_cameras = np.arange(len(low.poses), len(poses))
    assert not np.isin(result.view_camera, high_cameras).any()
    # Without the GSD asked, the 45 m far limit lets the upper photos' coarser views count.
    loose = evaluate(mill, gopro, poses, spec.fitness, load_job(path, ["network.gsd_cm=5"]).spec.camera)
    assert loose.view_gsd_m.max() > 0.012
