"""Flight-time model, terrain clearance, sorties under battery and waypoint limits."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from voar.camera import get_camera
from voar.config import NetworkSpec, RouteSpec
from voar.errors import InfeasibleMission
from voar.route.flight import FlightModel, leg_clearance
from voar.route.plan import plan_route
from voar.site import Site
from voar.site.aoi import Aoi
from voar.site.crs import LocalFrame
from voar.site.samples import make_samples
from voar.site.terrain import TerrainGrid

X0, Y0 = 426_000.0, 4_423_000.0

CAMERA = get_camera("gopro-hero3-black-12mp")


def flat_site(n=201, z=1400.0, ridge=None) -> Site:
    heights = np.full((n, n), z)
    if ridge is not None:  # a north-south ridge of this height at x = X0 + n/2
        heights[:, n // 2 - 2 : n // 2 + 3] += ridge
    terrain = TerrainGrid(heights_m=heights, x0_m=X0, y0_m=Y0 + n - 1, cell_m=1.0, epsg=32612)
    aoi_local = shapely.box(X0 + 20, Y0 + 20, X0 + n - 21, Y0 + n - 21)
    frame = LocalFrame(32612)
    lonlat = shapely.transform(aoi_local, lambda xy: np.column_stack(frame.to_lonlat(xy[:, 0], xy[:, 1])))
    return Site(
        name="flat",
        aoi=Aoi(polygon=lonlat, name="flat", source="test", note=""),
        frame=frame,
        aoi_local=aoi_local,
        terrain=terrain,
        samples=make_samples(terrain, aoi_local),
        dem_source="test",
    )


def photos(site, n, agl=20.0, seed=0):
    rng = np.random.default_rng(seed)
    xmin, ymin, xmax, ymax = site.aoi_local.bounds
    x, y = rng.uniform(xmin, xmax, n), rng.uniform(ymin, ymax, n)
    return np.column_stack([x, y, site.terrain.height_at(x, y) + agl, rng.uniform(0, 360, n), np.full(n, -90.0)])


def test_a_speed_change_takes_the_s_curve_time():
    from voar.kernels.flight import ramp_m, ramp_s

    # a = 2.5 m/s/s, jerk 1 m/s/s/s: full acceleration is reached from a change of a^2 / j = 6.25 m/s.
    assert ramp_s(4.0, 2.5, 1.0) == pytest.approx(2.0 * np.sqrt(4.0))  # too small to reach it
    assert ramp_s(10.0, 2.5, 1.0) == pytest.approx(10.0 / 2.5 + 2.5)
    assert ramp_m(0.0, 4.0, 2.5, 1.0) == pytest.approx(0.5 * 4.0 * 4.0)  # 8 m at a mean of 2 m/s


def test_hand_worked_legs_stopped_passed_through_short_and_climbing():
    m = FlightModel(speed_mps=4.0, climb_mps=2.0, descent_mps=1.0, accel_mps2=2.5, jerk_mps3=1.0)
    a = np.array([0.0, 0.0, 100.0])
    # Stop to stop over 100 m: 4 s and 8 m to reach 4 m/s, the same to stop, 84 m at 4 m/s.
    assert m.straight_s(a, a + [100.0, 0, 0]) == pytest.approx(4.0 + 21.0 + 4.0)
    # Passing through both ends at 4 m/s: no speed change at all.
    assert m.straight_s(a, a + [100.0, 0, 0], 4.0, 4.0) == pytest.approx(25.0)
    # 4 m stop to stop never reaches 4 m/s: it peaks at v with 2 v^1.5 = 4 m, after 2 sqrt(v) s.
    peak = 2.0 ** (2.0 / 3.0)
    assert m.straight_s(a, a + [4.0, 0, 0]) == pytest.approx(4.0 * np.sqrt(peak), rel=1e-6)
    # Horizontal and vertical at once: the climb is the longer.  Vertically (1 m/s/s, jerk
    # 5 m/s/s/s) reaching 2 m/s takes 2 / 1 + 1 / 5 = 2.2 s over 2.2 m, each way: 40 m climb in
    # 2 x 2.2 s + 35.6 m / 2 m/s; 40 m down at 1 m/s: 2 x 1.2 s + 38.8 m / 1 m/s.
    assert m.straight_s(a, a + [10.0, 0, 40.0]) == pytest.approx(4.4 + 17.8)
    assert m.straight_s(a, a + [10.0, 0, -40.0]) == pytest.approx(2.4 + 38.8)
    # Lifted: climb 20 m (4.4 + 7.8 s), 50 m stop to stop at 4 m/s (4 + 8.5 + 4 s), descend 20 m (2.4 + 18.8 s).
    assert m.lifted_s(a, a + [50.0, 0, 0], np.array(120.0)) == pytest.approx(12.2 + (8.0 + 34.0 / 4.0) + 21.2)


def test_a_photo_is_taken_on_the_move_only_when_its_turn_fits_the_leg():
    m = FlightModel(speed_mps=4.0, yaw_rate_dps=60.0, gimbal_rate_dps=30.0, settle_s=1.0, hold_s=2.0, photos_on_the_move=True)
    a, b = np.array([0.0, 0.0, 50.0]), np.array([40.0, 0.0, 50.0])
    # The same pose: on the move, 40 m at 4 m/s, no wait (the leg is longer than the 2 s interval).
    leg, there, stops = m.photo_arcs(a, b, 4.0, 4.0, m.turn_s(90.0, 90.0, -90.0, -90.0))
    assert (float(leg), float(there), bool(stops)) == pytest.approx((10.0, 0.0, False))
    # 20 degrees of yaw (1/3 s) and 60 of pitch (2 s) turn together in 2 s; with the settle, 3 s < 10 s.
    turn = m.turn_s(350.0, 10.0, -90.0, -30.0)
    assert float(turn) == pytest.approx(2.0)
    assert not bool(m.photo_arcs(a, b, 4.0, 4.0, turn)[2])
    # 4 m apart the same turn does not fit: brake, turn, settle, hold, and half a speed change to regain 4 m/s.
    near = np.array([4.0, 0.0, 50.0])
    leg, there, stops = m.photo_arcs(a, near, 4.0, 4.0, turn)
    assert bool(stops)
    assert float(leg) == pytest.approx(float(m.straight_s(a, near, 4.0, 0.0)))
    assert float(there) == pytest.approx(0.5 * 4.0 + 2.0 + 1.0 + 2.0)  # ramp_s(4) = 4 s
    # 4 m apart and no turn: on the move, but the camera needs its 2 s between photos.
    leg, there, stops = m.photo_arcs(a, near, 4.0, 4.0, 0.0)
    assert (float(leg), float(there), bool(stops)) == pytest.approx((1.0, 1.0, False))
    # With photos on the move off, every photo stops.
    still = FlightModel(speed_mps=4.0, photos_on_the_move=False)
    assert bool(still.photo_arcs(a, b, 4.0, 4.0, 0.0)[2])


def test_the_pass_speed_keeps_motion_blur_within_its_share_of_a_pixel():
    m = FlightModel.from_spec(RouteSpec(speed_mps=10.0, exposure_s=1 / 500, blur_px=0.5), CAMERA)
    gsd = CAMERA.gsd_m(20.0)  # 1.12 cm at 20 m
    assert float(m.pass_speed(20.0)) == pytest.approx(0.5 * gsd * 500)  # 2.8 m/s
    assert float(m.pass_speed(20.0)) * (1 / 500) == pytest.approx(0.5 * gsd)
    assert float(m.pass_speed(1000.0)) == 10.0  # high up, the cruise speed


def test_leg_clearance_over_flat_ground():
    site = flat_site()
    a = np.array([[X0 + 30, Y0 + 30, 1410.0]])
    b = np.array([[X0 + 130, Y0 + 30, 1430.0]])
    clear, ground, agl = leg_clearance(site.terrain, a, b, 1.0)
    assert clear[0] == pytest.approx(10.0) and ground[0] == pytest.approx(1400.0) and agl[0] == pytest.approx(30.0)


def test_a_leg_over_a_ridge_is_lifted_and_the_flight_keeps_its_clearance():
    site = flat_site(ridge=30.0)
    poses = np.array([[X0 + 40, Y0 + 100, 1420.0, 0, -90], [X0 + 160, Y0 + 100, 1420.0, 0, -90], [X0 + 40, Y0 + 120, 1420.0, 0, -90]])
    spec = RouteSpec(min_clearance_m=5.0, home=None)
    route = plan_route(site, poses, spec, NetworkSpec(), CAMERA)
    assert route.min_clearance_m >= 5.0 - 1e-6
    path = np.vstack([s.path for s in route.sorties])
    assert path[:, 2].max() >= 1400 + 30 + 5 - 1e-6  # climbed over the ridge
    # Sample every flown leg (vertical take-off/landing excluded) and check the clearance.
    for s in route.sorties:
        clear, _, _ = leg_clearance(site.terrain, s.path[1:-2], s.path[2:-1], 0.25)
        assert clear.min() >= 5.0 - 1e-6


def test_batteries_and_waypoint_limits_split_the_flight():
    site = flat_site()
    poses = photos(site, 24)
    one = plan_route(site, poses, RouteSpec(battery_min=60.0), NetworkSpec(), CAMERA)
    assert len(one.sorties) == 1
    assert sorted(one.sorties[0].photos.tolist()) == list(range(24))
    small = RouteSpec(battery_min=4.0, reserve_pct=10.0)
    split = plan_route(site, poses, small, NetworkSpec(), CAMERA)
    assert len(split.sorties) >= 2
    assert all(s.time_s <= split.battery_s + 1e-6 for s in split.sorties)
    assert sorted(np.concatenate([s.photos for s in split.sorties]).tolist()) == list(range(24))
    capped = plan_route(site, poses, RouteSpec(battery_min=60.0, max_waypoints=5), NetworkSpec(), CAMERA)
    assert all(len(s.photos) <= 5 for s in capped.sorties) and len(capped.sorties) >= 5
    # Planned arrival times increase along each sortie and stay within it.
    for s in capped.sorties:
        assert np.all(np.diff(s.arrival_s) > 0) and s.arrival_s[-1] < s.time_s


def test_same_inputs_same_sorties():
    site = flat_site()
    poses = photos(site, 30, seed=3)
    spec = RouteSpec(battery_min=3.0, reserve_pct=0.0)
    a = plan_route(site, poses, spec, NetworkSpec(), CAMERA)
    b = plan_route(site, poses, spec, NetworkSpec(), CAMERA)
    assert [s.photos.tolist() for s in a.sorties] == [s.photos.tolist() for s in b.sorties]


def test_a_photo_no_battery_reaches_is_named():
    site = flat_site()
    poses = photos(site, 5)
    with pytest.raises(InfeasibleMission, match=r"Photo \d+ \(.*\) needs .* min"):
        plan_route(site, poses, RouteSpec(battery_min=0.2, reserve_pct=0.0), NetworkSpec(), CAMERA)


def test_home_outside_the_terrain_is_refused():
    site = flat_site()
    with pytest.raises(InfeasibleMission, match="outside the terrain"):
        plan_route(site, photos(site, 3), RouteSpec(home=[10.0, 10.0]), NetworkSpec(), CAMERA)


def test_ceiling_along_lifted_legs_is_checked():
    site = flat_site(ridge=100.0)
    poses = np.array([[X0 + 40, Y0 + 100, 1420.0, 0, -90], [X0 + 160, Y0 + 100, 1420.0, 0, -90]])
    with pytest.raises(InfeasibleMission, match="ceiling"):
        plan_route(site, poses, RouteSpec(min_clearance_m=30.0), NetworkSpec(ceiling_agl_m=120.0), CAMERA)


def test_sorties_that_cannot_fit_the_battery_are_a_clear_error():
    from voar.route.sorties import solve_sorties

    cost = np.full((4, 4), 10.0)
    cost[0, 3] = cost[3, 0] = 100.0  # photo 3 alone needs 200 s, the battery holds 60 s
    np.fill_diagonal(cost, 0.0)
    with pytest.raises(
        InfeasibleMission, match="No set of sorties fits 3 photos into batteries of 1.0 usable minutes with at most 2 waypoints"
    ):
        solve_sorties(cost, 60.0, 2)


def flown_time_s(route, poses, spec, site):
    """A sortie's time rebuilt from its flown path alone: a straight leg to a photo by the
    model's photo arc from the previous photo's speed, a lifted leg by its climb, level
    traverse and descent as segments of their own and a stop at the photo, and the return home."""
    from voar.kernels.flight import ramp_s

    model = FlightModel.from_spec(spec, CAMERA)
    agl = poses[:, 2] - site.terrain.height_at(poses[:, 0], poses[:, 1])
    speed = model.pass_speed(agl)
    times = []
    for s in route.sorties:
        order = [-1, *s.photos.tolist()]
        t, k = sum(model.takeoff_landing_s(spec.min_clearance_m)), 2
        for i, j in [*zip(order[:-1], order[1:]), (order[-1], -1)]:
            target = s.path[1] if j < 0 else poses[j, :3]
            legs = [s.path[k - 1]]
            while not np.allclose(s.path[k], target):
                legs.append(s.path[k])
                k += 1
            legs.append(s.path[k])
            k += 1
            v_from = 0.0 if i < 0 else float(speed[i])
            if j < 0 and len(legs) == 2:
                t += float(model.straight_s(legs[0], legs[1], v_from, 0.0))
            elif len(legs) == 2:
                yaw0, pitch0 = (np.nan, np.nan) if i < 0 else (poses[i, 3], poses[i, 4])
                turn = float(model.turn_s(yaw0, poses[j, 3], pitch0, poses[j, 4]))
                leg, there, _ = model.photo_arcs(legs[0], legs[1], v_from, float(speed[j]), turn)
                t += float(leg) + float(there)
            else:
                pts = np.array(legs)
                for p, q in zip(pts[:-1], pts[1:]):
                    dz = q[2] - p[2]
                    flat = np.hypot(*(q[:2] - p[:2]))
                    t += model.level_s(flat) if flat > 1e-9 else float(model.vertical_s(dz))
                if j >= 0:
                    yaw0, pitch0 = (np.nan, np.nan) if i < 0 else (poses[i, 3], poses[i, 4])
                    turn = float(model.turn_s(yaw0, poses[j, 3], pitch0, poses[j, 4]))
                    t += 0.5 * ramp_s(float(speed[j]), model.accel_mps2, model.jerk_mps3) + turn + model.settle_s + model.hold_s
        times.append(t)
    return np.array(times)


def test_the_sparse_graph_routes_every_photo_once_over_checked_legs_within_battery_and_waypoints():
    site = flat_site(ridge=30.0)
    poses = photos(site, 60, seed=5)
    spec = RouteSpec(dense_max_photos=0, candidate_legs=6, battery_min=4.0, reserve_pct=0.0, max_waypoints=12)
    route = plan_route(site, poses, spec, NetworkSpec(), CAMERA)
    visited = np.concatenate([s.photos for s in route.sorties])
    assert sorted(visited.tolist()) == list(range(60))
    assert all(len(s.photos) <= 12 for s in route.sorties)
    assert all(s.time_s <= route.battery_s + 1e-6 for s in route.sorties)
    # A leg the route flew without checking would cut through the ridge.
    for s in route.sorties:
        clear, _, _ = leg_clearance(site.terrain, s.path[1:-2], s.path[2:-1], 0.25)
        assert clear.min() >= 5.0 - 1e-6
    # Sortie times are the real legs' times, lifts over the ridge included.
    np.testing.assert_allclose([s.time_s for s in route.sorties], flown_time_s(route, poses, spec, site), rtol=1e-9)
    assert 0 < route.legs_checked < 61 * 60 and any("route.candidate_legs" in note for note in route.notes)


@pytest.mark.parametrize("battery_min", [60.0, 4.0])
def test_the_sparse_route_is_within_a_few_percent_of_the_dense_one(battery_min):
    site = flat_site(ridge=30.0)
    poses = photos(site, 40, seed=1)
    dense = plan_route(site, poses, RouteSpec(battery_min=battery_min, reserve_pct=0.0), NetworkSpec(), CAMERA)
    sparse = plan_route(site, poses, RouteSpec(battery_min=battery_min, reserve_pct=0.0, dense_max_photos=0), NetworkSpec(), CAMERA)
    assert dense.legs_checked == 41 * 40 and sparse.legs_checked < dense.legs_checked / 2
    assert sparse.time_s <= 1.05 * dense.time_s
    assert (len(sparse.sorties) == 1) == (battery_min == 60.0)


def test_the_same_network_gives_the_same_sparse_route():
    site = flat_site(ridge=30.0)
    poses = photos(site, 40, seed=11)
    spec = RouteSpec(dense_max_photos=0, battery_min=3.0, reserve_pct=0.0)
    a, b = (plan_route(site, poses, spec, NetworkSpec(), CAMERA) for _ in range(2))
    assert [s.photos.tolist() for s in a.sorties] == [s.photos.tolist() for s in b.sorties]
    assert a.time_s == b.time_s


def test_a_candidate_graph_of_apart_groups_is_joined_and_still_routed():
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components

    from voar.route.plan import candidate_legs

    site = flat_site()
    rng = np.random.default_rng(2)
    west = np.column_stack([rng.uniform(X0 + 25, X0 + 45, 15), rng.uniform(Y0 + 25, Y0 + 175, 15)])
    east = np.column_stack([rng.uniform(X0 + 155, X0 + 175, 15), rng.uniform(Y0 + 25, Y0 + 175, 15)])
    xy = np.vstack([west, east])
    poses = np.column_stack([xy, np.full(30, 1420.0), rng.uniform(0, 360, 30), np.full(30, -90.0)])
    nodes = np.vstack([[X0 + 100, Y0 + 20, 1405.0], poses[:, :3]])
    i, j = candidate_legs(nodes, 3)
    photo_legs = (i > 0) & (j > 0)
    graph = csr_matrix((np.ones(photo_legs.sum()), (i[photo_legs] - 1, j[photo_legs] - 1)), shape=(30, 30))
    assert connected_components(graph, directed=False)[0] == 1
    assert ((i[photo_legs] <= 15) != (j[photo_legs] <= 15)).sum() == 2  # one link between the groups, both ways
    # k = 3 alone would leave the groups apart: each photo's 3 nearest are in its own group.
    route = plan_route(site, poses, RouteSpec(dense_max_photos=0, candidate_legs=3, battery_min=60.0), NetworkSpec(), CAMERA)
    assert len(route.sorties) == 1 and sorted(route.sorties[0].photos.tolist()) == list(range(30))


def test_the_tour_split_is_the_cheapest_cut_into_feasible_sorties():
    from itertools import product

    from voar.route.sorties import split_tour

    rng = np.random.default_rng(4)
    time_ms = rng.integers(1_000, 9_000, size=(9, 9))
    np.fill_diagonal(time_ms, 0)
    order = np.array([0, 3, 1, 7, 8, 2, 6, 4, 5])
    capacity, limit = 30_000, 3
    seq = order[1:]

    def sortie_ms(part):
        return time_ms[0, part[0]] + sum(time_ms[a, b] for a, b in zip(part[:-1], part[1:])) + time_ms[part[-1], 0]

    best = None
    for cuts in product([False, True], repeat=len(seq) - 1):
        parts, start = [], 0
        for k, cut in enumerate(cuts, start=1):
            if cut:
                parts.append(seq[start:k].tolist())
                start = k
        parts.append(seq[start:].tolist())
        if all(len(p) <= limit and sortie_ms(p) <= capacity for p in parts):
            total = sum(sortie_ms(p) for p in parts)
            best = total if best is None else min(best, total)
    parts = split_tour(order, time_ms, capacity, limit)
    assert [p for part in parts for p in part] == seq.tolist()
    assert all(len(p) <= limit and sortie_ms(p) <= capacity for p in parts)
    assert sum(sortie_ms(p) for p in parts) == best


def test_a_leg_off_the_candidate_graph_that_the_route_flies_is_checked_and_lifted():
    from voar.route.plan import candidate_legs, choose_home

    # A star of three arms, each photo's 2 nearest legs along its arm: no tour through home
    # covers three arms, so one leg must leave the graph, and the cheapest crosses the ridge.
    site = flat_site(ridge=30.0)
    centre = np.array([X0 + 80, Y0 + 100])
    arms = [centre + [0, 8 * k] for k in range(1, 5)] + [centre - [0, 8 * k] for k in range(1, 5)]
    xy = np.array([centre, *arms, *[centre + [8 * k, 0] for k in range(1, 5)]], float)
    poses = np.column_stack([xy, np.full(len(xy), 1420.0), np.zeros(len(xy)), np.full(len(xy), -90.0)])
    spec = RouteSpec(dense_max_photos=0, candidate_legs=2, battery_min=60.0)
    nodes = np.vstack([choose_home(site, poses, spec) + [0, 0, spec.min_clearance_m], poses[:, :3]])
    graph = set(zip(*(ix.tolist() for ix in candidate_legs(nodes, 2))))
    route = plan_route(site, poses, spec, NetworkSpec(), CAMERA)
    assert len(route.sorties) == 1 and sorted(route.sorties[0].photos.tolist()) == list(range(len(xy)))
    seq = [0, *(route.sorties[0].photos + 1).tolist(), 0]
    off = [leg for leg in zip(seq[:-1], seq[1:]) if leg not in graph]
    assert off and route.legs_checked == len(graph) + len(off)
    clear, _, _ = leg_clearance(site.terrain, route.sorties[0].path[1:-2], route.sorties[0].path[2:-1], 0.25)
    assert clear.min() >= 5.0 - 1e-6
    np.testing.assert_allclose([route.time_s], flown_time_s(route, poses, spec, site), rtol=1e-9)


def test_the_sparse_route_flies_around_a_zone_it_must_keep_off():
    from voar.route.detour import Detours

    site = flat_site()
    zone = shapely.box(X0 + 95, Y0 + 10, X0 + 105, Y0 + 190)  # across the whole AOI: some leg must go round
    poses = photos(site, 60, seed=9)
    poses = poses[~shapely.intersects_xy(zone.buffer(3.0), poses[:, 0], poses[:, 1])]
    route = plan_route(site, poses, RouteSpec(dense_max_photos=0, battery_min=60.0), NetworkSpec(), CAMERA, avoid=zone)
    assert sorted(np.concatenate([s.photos for s in route.sorties]).tolist()) == list(range(len(poses)))
    for s in route.sorties:
        assert not Detours(zone).over(s.path[:-1], s.path[1:]).any()
    assert any("go around private zones" in note for note in route.notes)
