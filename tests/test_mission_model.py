"""The mission model: a planned route as WGS84 waypoints with every altitude reference."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from pyproj import Transformer
from test_route import X0, Y0, flat_site, photos

from voar.camera import get_camera
from voar.config import MissionSpec, NetworkSpec, RouteSpec
from voar.errors import MissionError, VoarError
from voar.mission.export import export_mission
from voar.mission.model import Mission, build_mission, sortie_stem
from voar.route.plan import plan_route

CAMERA = get_camera("dji-mavic-3-enterprise")


def ridge_mission(route_spec=RouteSpec(battery_min=3.0, reserve_pct=0.0)):
    """Photos either side of a 30 m ridge, so some legs are lifted and there are several sorties."""
    site = flat_site(ridge=30.0)
    poses = photos(site, 24, seed=3)
    poses[:, 4] = np.linspace(-90.0, -40.0, len(poses))
    route = plan_route(site, poses, route_spec, NetworkSpec(), CAMERA)
    mission = build_mission(site, CAMERA, poses, route, route_spec, MissionSpec(), "run-1", "ridge")
    return site, poses, route, mission


def test_photos_keep_their_order_position_and_pose():
    site, poses, route, mission = ridge_mission()
    assert len(mission.sorties) == len(route.sorties) > 1
    to_utm = Transformer.from_crs("EPSG:4326", f"EPSG:{site.terrain.epsg}", always_xy=True)
    for sortie, planned in zip(mission.sorties, route.sorties):
        shots = sortie.photos
        assert [p.photo for p in shots] == planned.photos.tolist()
        lon = np.array([p.lon for p in shots])
        lat = np.array([p.lat for p in shots])
        x, y = to_utm.transform(lon, lat)
        np.testing.assert_allclose(np.column_stack([x, y]), poses[planned.photos, :2], atol=1e-3)
        np.testing.assert_allclose([p.alt_amsl_m for p in shots], poses[planned.photos, 2], atol=1e-9)
        np.testing.assert_allclose([p.yaw_deg for p in shots], poses[planned.photos, 3] % 360.0)
        np.testing.assert_allclose([p.pitch_deg for p in shots], poses[planned.photos, 4])
        np.testing.assert_allclose([p.arrival_s for p in shots], planned.arrival_s)


def test_altitudes_relative_to_home_and_to_the_terrain():
    site, poses, route, mission = ridge_mission()
    for sortie in mission.sorties:
        for item in sortie.items:
            assert item.alt_rel_m == pytest.approx(item.alt_amsl_m - mission.home_ground_amsl_m)
        x, y = site.frame.to_local(np.array([i.lon for i in sortie.items]), np.array([i.lat for i in sortie.items]))
        ground = site.terrain.height_at(x, y)
        np.testing.assert_allclose([i.alt_agl_m for i in sortie.items], np.array([i.alt_amsl_m for i in sortie.items]) - ground, atol=1e-6)


def test_transit_corners_over_the_ridge_carry_no_pose():
    _, _, route, mission = ridge_mission()
    corners = [i for s in mission.sorties for i in s.items if not i.is_photo]
    assert corners, "the ridge should lift some legs"
    assert all(math.isnan(c.yaw_deg) and math.isnan(c.pitch_deg) and c.hold_s == 0 for c in corners)
    assert min(c.alt_agl_m for c in corners) >= 0.0
    assert sum(len(s.items) for s in mission.sorties) == sum(len(s.path) - 4 for s in route.sorties)


def test_turn_time_is_settle_plus_the_longer_of_the_yaw_and_pitch_turns():
    _, _, _, mission = ridge_mission()
    spec = RouteSpec()
    for sortie in mission.sorties:
        shots = sortie.photos
        # The heading on the ground is not known: the first photo waits for the longest turn.
        assert shots[0].turn_s == pytest.approx(spec.settle_s + 180.0 / spec.yaw_rate_dps)
        for a, b in zip(shots[:-1], shots[1:]):
            turn = abs((b.yaw_deg - a.yaw_deg + 180.0) % 360.0 - 180.0)
            tilt = abs(b.pitch_deg - a.pitch_deg)
            assert b.turn_s == pytest.approx(spec.settle_s + max(turn / spec.yaw_rate_dps, tilt / spec.gimbal_rate_dps))
            assert b.hold_s == spec.hold_s


def test_first_photo_turns_from_the_take_off_heading_and_the_route_counts_it():
    spec = RouteSpec(battery_min=3.0, reserve_pct=0.0, takeoff_heading_deg=350.0)
    _, _, route, mission = ridge_mission(spec)
    unknown = ridge_mission()[3]
    for sortie, planned in zip(mission.sorties, route.sorties):
        first = sortie.photos[0]
        turn = abs((first.yaw_deg - 350.0 + 180.0) % 360.0 - 180.0)
        assert first.turn_s == pytest.approx(spec.settle_s + turn / spec.yaw_rate_dps)  # no pitch turn from the ground
        # The flight-time model holds the same turn: the first photo is done when the route says.
        assert planned.arrival_s[1] - planned.arrival_s[0] >= first.turn_s + first.hold_s - 1e-9
    assert mission.takeoff_heading_deg == 350.0 and math.isnan(unknown.takeoff_heading_deg)
    assert sum(s.time_s for s in unknown.sorties) >= sum(s.time_s for s in mission.sorties) - 1e-6


def test_photo_turns_follow_the_stowed_transit_heading():
    from voar.mission.model import with_photo_turns

    _, _, _, mission = ridge_mission()
    sortie = mission.sorties[0]
    # Unchanged headings: re-timing changes nothing.
    same = with_photo_turns(sortie, math.nan, mission.settle_s, mission.yaw_rate_dps, gimbal_rate_dps=mission.gimbal_rate_dps)
    assert same == sortie
    photos = [i for i, item in enumerate(sortie.items) if item.is_photo]
    stow = sortie.items[photos[0]].yaw_deg + 90.0
    items = list(sortie.items)
    items[photos[0]] = dataclasses.replace(items[photos[0]], transit_yaw_deg=stow % 360.0, transit_pitch_deg=0.0)
    stowed = with_photo_turns(
        dataclasses.replace(sortie, items=tuple(items), start_yaw_deg=items[photos[0]].yaw_deg),
        math.nan,
        mission.settle_s,
        mission.yaw_rate_dps,
        gimbal_rate_dps=mission.gimbal_rate_dps,
    )
    first, second = stowed.items[photos[0]], stowed.items[photos[1]]
    assert first.turn_s == pytest.approx(mission.settle_s)  # the start pose is the first photo's heading
    turn = abs((second.yaw_deg - stow + 180.0) % 360.0 - 180.0) / mission.yaw_rate_dps
    tilt = abs(second.pitch_deg - 0.0) / mission.gimbal_rate_dps  # from the stowed pitch
    assert second.turn_s == pytest.approx(mission.settle_s + max(turn, tilt))
    # Later photos arrive later by what the delays grew, and the sortie lasts that much longer.
    grown = sum(b.turn_s - a.turn_s for a, b in zip(sortie.items, stowed.items))
    assert stowed.time_s == pytest.approx(sortie.time_s + grown)
    assert stowed.items[-1].arrival_s - sortie.items[-1].arrival_s == pytest.approx(
        sum(b.turn_s - a.turn_s for a, b in zip(sortie.items[:-1], stowed.items[:-1]))
    )


def test_fence_contains_the_aoi_and_footprints_every_photo():
    import shapely

    site, poses, _, mission = ridge_mission()
    fence, aoi = shapely.Polygon(mission.fence), shapely.Polygon(mission.aoi)
    assert fence.is_valid and aoi.is_valid and fence.contains(aoi)
    assert sorted(mission.footprints) == list(range(len(poses)))
    nadir = shapely.Polygon(mission.footprints[0])  # pitch -90: the footprint is around the photo
    first = next(i for s in mission.sorties for i in s.photos if i.photo == 0)
    assert nadir.contains(shapely.Point(first.lon, first.lat))


def test_json_round_trip(tmp_path):
    _, _, _, mission = ridge_mission()
    again = Mission.from_json(mission.to_json())
    assert again.to_json() == mission.to_json()
    assert isinstance(again.sorties[0].items, tuple) and again.footprints.keys() == mission.footprints.keys()
    written, skipped = export_mission(mission, MissionSpec(formats=["geojson"]), tmp_path / "missions", formats=[])
    assert skipped == {}
    assert [p.name for p in written] == ["mission.json"]
    assert Mission.load(written[0]).to_json() == mission.to_json()
    assert sortie_stem(mission, mission.sorties[0]) == "ridge-sortie01"


def test_a_pitch_outside_the_gimbal_is_refused():
    site = flat_site()
    poses = photos(site, 4)
    poses[2, 4] = 20.0  # the Mavic 3 Enterprise tilts up to +35 deg, so this one is fine
    route = plan_route(site, poses, RouteSpec(), NetworkSpec(), CAMERA)
    build_mission(site, CAMERA, poses, route, RouteSpec(), MissionSpec(), "r", "n")
    narrow = dataclasses.replace(CAMERA, gimbal_pitch_max_deg=0.0)
    with pytest.raises(MissionError, match="Photo 2 in sortie 1 has gimbal pitch 20.0 deg") as info:
        build_mission(site, narrow, poses, route, RouteSpec(), MissionSpec(), "r", "n")
    assert isinstance(info.value, VoarError) and str(info.value).count(". ") == 0


def test_unknown_sortie_and_old_mission_files_are_clear_errors():
    _, _, _, mission = ridge_mission()
    with pytest.raises(MissionError, match="has no sortie 99"):
        mission.sortie(99)
    text = mission.to_json().replace('"version": 1', '"version": 0')
    with pytest.raises(MissionError, match="version 0"):
        Mission.from_json(text)


def test_export_failure_keeps_the_previous_missions(tmp_path):
    _, _, _, mission = ridge_mission()
    missions = tmp_path / "missions"
    export_mission(mission, MissionSpec(), missions, formats=[])
    before = sorted(p.name for p in missions.iterdir())
    with pytest.raises(MissionError, match="Unknown mission format 'shp'"):
        export_mission(mission, MissionSpec(), missions, formats=["shp"])
    assert sorted(p.name for p in missions.iterdir()) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["missions"]  # no temporary folder left


def test_home_position_is_the_route_home():
    site, _, route, mission = ridge_mission()
    x, y = site.frame.to_local(mission.home_lon, mission.home_lat)
    assert float(x) == pytest.approx(route.home[0], abs=1e-3) and float(y) == pytest.approx(route.home[1], abs=1e-3)
    assert mission.home_ground_amsl_m == pytest.approx(route.home[2])
    assert X0 < float(x) < X0 + 201 and Y0 < float(y) < Y0 + 201


def test_file_names_are_safe_whatever_the_job_name():
    from voar.mission.model import file_stem

    _, _, _, mission = ridge_mission()
    odd = dataclasses.replace(mission, name="north/field: day 2")
    assert file_stem(odd) == "north-field-day-2"
    assert sortie_stem(odd, odd.sorties[0]) == "north-field-day-2-sortie01"
    assert file_stem(dataclasses.replace(mission, name="///")) == "mission"
