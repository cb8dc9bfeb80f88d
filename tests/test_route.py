"""Flight-time model, terrain clearance, sorties under battery and waypoint limits."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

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


def test_straight_legs_fly_both_axes_at_once_with_asymmetric_rates():
    m = FlightModel(speed_mps=5.0, climb_mps=2.0, descent_mps=1.0)
    a = np.array([0.0, 0.0, 100.0])
    assert m.straight_s(a, a + [50.0, 0, 0]) == pytest.approx(10.0)
    assert m.straight_s(a, a + [10.0, 0, 40.0]) == pytest.approx(20.0)  # climb-limited
    assert m.straight_s(a, a + [10.0, 0, -40.0]) == pytest.approx(40.0)  # descent-limited
    assert m.straight_s(a, a + [30.0, 40.0, 0]) == pytest.approx(10.0)
    assert m.lifted_s(a, a + [50.0, 0, 0], np.array(120.0)) == pytest.approx(20 / 2 + 10 + 20 / 1)
    assert m.photo_s(350.0, 10.0) == pytest.approx(m.hold_s + m.settle_s + 20 / m.yaw_rate_dps)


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
    route = plan_route(site, poses, spec, NetworkSpec())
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
    one = plan_route(site, poses, RouteSpec(battery_min=60.0), NetworkSpec())
    assert len(one.sorties) == 1
    assert sorted(one.sorties[0].photos.tolist()) == list(range(24))
    small = RouteSpec(battery_min=4.0, reserve_pct=10.0)
    split = plan_route(site, poses, small, NetworkSpec())
    assert len(split.sorties) >= 2
    assert all(s.time_s <= split.battery_s + 1e-6 for s in split.sorties)
    assert sorted(np.concatenate([s.photos for s in split.sorties]).tolist()) == list(range(24))
    capped = plan_route(site, poses, RouteSpec(battery_min=60.0, max_waypoints=5), NetworkSpec())
    assert all(len(s.photos) <= 5 for s in capped.sorties) and len(capped.sorties) >= 5
    # Planned arrival times increase along each sortie and stay within it.
    for s in capped.sorties:
        assert np.all(np.diff(s.arrival_s) > 0) and s.arrival_s[-1] < s.time_s


def test_same_inputs_same_sorties():
    site = flat_site()
    poses = photos(site, 30, seed=3)
    spec = RouteSpec(battery_min=3.0, reserve_pct=0.0)
    a = plan_route(site, poses, spec, NetworkSpec())
    b = plan_route(site, poses, spec, NetworkSpec())
    assert [s.photos.tolist() for s in a.sorties] == [s.photos.tolist() for s in b.sorties]


def test_a_photo_no_battery_reaches_is_named():
    site = flat_site()
    poses = photos(site, 5)
    with pytest.raises(InfeasibleMission, match=r"Photo \d+ \(.*\) needs .* min"):
        plan_route(site, poses, RouteSpec(battery_min=0.2, reserve_pct=0.0), NetworkSpec())


def test_home_outside_the_terrain_is_refused():
    site = flat_site()
    with pytest.raises(InfeasibleMission, match="outside the terrain"):
        plan_route(site, photos(site, 3), RouteSpec(home=[10.0, 10.0]), NetworkSpec())


def test_ceiling_along_lifted_legs_is_checked():
    site = flat_site(ridge=100.0)
    poses = np.array([[X0 + 40, Y0 + 100, 1420.0, 0, -90], [X0 + 160, Y0 + 100, 1420.0, 0, -90]])
    with pytest.raises(InfeasibleMission, match="ceiling"):
        plan_route(site, poses, RouteSpec(min_clearance_m=30.0), NetworkSpec(ceiling_agl_m=120.0))


def test_sorties_that_cannot_fit_the_battery_are_a_clear_error():
    from voar.route.sorties import solve_sorties

    cost = np.full((4, 4), 10.0)
    cost[0, 3] = cost[3, 0] = 100.0  # photo 3 alone needs 200 s, the battery holds 60 s
    np.fill_diagonal(cost, 0.0)
    with pytest.raises(
        InfeasibleMission, match="No set of sorties fits 3 photos into batteries of 1.0 usable minutes with at most 2 waypoints"
    ):
        solve_sorties(cost, 60.0, 2)
