"""Photos taken on the move: which photos stop the aircraft, how long the flight takes, and the
mission files that fly it without stopping (MAVLink read back by pymavlink, DJI WPML, Litchi)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as M
from test_mission_formats import actions_of, on_camera, placemarks, read_kmz, read_litchi, wtext
from test_mission_mavlink import assert_same_rows, mavsdk_importer, rows_from_items, rows_from_mavsdk, rows_from_pymavlink  # noqa: F401 (a fixture)
from test_route import X0, Y0, flat_site

from voar.aircraft import AIRCRAFT
from voar.camera import get_camera
from voar.config import MissionSpec, NetworkSpec, RouteSpec
from voar.mission.litchi import ACTION_STAY, write_litchi
from voar.mission.mavlink import mission_items, write_waypoints
from voar.mission.model import build_mission
from voar.mission.wpml import write_wpml
from voar.route.plan import plan_route

CAMERA = get_camera("dji-phantom-4-rtk")
P4RTK = RouteSpec(**{**AIRCRAFT["DJI Phantom 4 RTK"].route_values(), "battery_min": 60.0}, aircraft="DJI Phantom 4 RTK", reserve_pct=0.0)


def survey_lines(site, agl_m=60.0):
    """Two lines of nadir photos 20 m apart, flown east then west, and one oblique photo beside
    the first line's end that needs a 60-degree tilt of the gimbal 6 m away."""
    x = X0 + 30.0 + 20.0 * np.arange(6)
    ground = 1400.0
    east = np.column_stack([x, np.full(6, Y0 + 40.0), np.full(6, ground + agl_m), np.full(6, 90.0), np.full(6, -90.0)])
    west = np.column_stack([x[::-1], np.full(6, Y0 + 100.0), np.full(6, ground + agl_m), np.full(6, 270.0), np.full(6, -90.0)])
    oblique = np.array([[x[-1] + 6.0, Y0 + 40.0, ground + agl_m, 90.0, -30.0]])
    return np.vstack([east, west, oblique])


@pytest.fixture(scope="module")
def planned():
    site = flat_site()
    poses = survey_lines(site)
    route = plan_route(site, poses, P4RTK, NetworkSpec(max_agl_m=80.0), CAMERA)
    mission = build_mission(site, CAMERA, poses, route, P4RTK, MissionSpec(), "run-1", "lines")
    return site, poses, route, mission


def test_photos_along_a_line_are_taken_on_the_move_where_their_turn_fits_the_leg(planned):
    site, poses, route, mission = planned
    (sortie,) = route.sorties
    assert not sortie.stops[1:].any()  # after the first photo, every one on the move
    # Each photo on the move turns (heading at 90 deg/s, gimbal at 90 deg/s) and settles within
    # the time since the previous one.
    for k in range(1, len(sortie.photos)):
        a, b = poses[sortie.photos[k - 1]], poses[sortie.photos[k]]
        yaw = abs((b[3] - a[3] + 180.0) % 360.0 - 180.0) / P4RTK.yaw_rate_dps
        tilt = abs(b[4] - a[4]) / P4RTK.gimbal_rate_dps
        if max(yaw, tilt) > 0:
            assert max(yaw, tilt) + P4RTK.settle_s <= sortie.arrival_s[k] - sortie.arrival_s[k - 1] + 1e-9
    # Passed at the speed that keeps the blur within half a pixel at 60 m: 8.2 m/s, under cruise.
    blur = 0.5 * CAMERA.gsd_m(60.0) / P4RTK.exposure_s
    assert blur < P4RTK.speed_mps
    np.testing.assert_allclose(sortie.speed_mps, blur)
    still = plan_route(site, poses, P4RTK.model_copy(update={"photos_on_the_move": False}), NetworkSpec(max_agl_m=80.0), CAMERA)
    assert all(s.stops.all() for s in still.sorties)
    assert route.time_s < 0.6 * still.time_s
    assert any("taken on the move" in note for note in route.notes)


def test_a_photo_whose_turn_does_not_fit_the_leg_stops_the_aircraft():
    site = flat_site()
    pair = np.array([[X0 + 100.0, Y0 + 60.0, 1460.0, 0.0, -90.0], [X0 + 103.0, Y0 + 60.0, 1460.0, 180.0, -90.0]])
    route = plan_route(site, pair, P4RTK, NetworkSpec(max_agl_m=80.0), CAMERA)
    (sortie,) = route.sorties
    # 3 m apart, a 180-degree turn (2 s) and the settle (1 s): whichever comes second stops.
    assert sortie.stops.tolist() == [False, True]
    # It turns, settles and holds there before the flight home.
    assert sortie.time_s - sortie.arrival_s[1] >= 2.0 + P4RTK.settle_s + P4RTK.hold_s


def test_the_pass_speed_slows_for_motion_blur_low_over_the_ground():
    site = flat_site()
    low = survey_lines(site, agl_m=12.0)
    blurry = P4RTK.model_copy(update={"exposure_s": 1 / 250})
    route = plan_route(site, low, blurry, NetworkSpec(min_agl_m=5.0, max_agl_m=80.0), CAMERA)
    (sortie,) = route.sorties
    gsd = CAMERA.gsd_m(12.0)
    expected = 0.5 * gsd / (1 / 250)  # 0.5 px of a 3.3 mm GSD in 4 ms: 0.41 m/s
    moving = sortie.speed_mps[~sortie.stops]
    assert moving.size and np.allclose(moving, expected)
    assert expected * (1 / 250) <= 0.5 * gsd + 1e-12


def test_mavlink_photos_on_the_move_fire_at_the_waypoint_without_delays(planned, tmp_path):
    _, _, _, mission = planned
    (path,) = write_waypoints(mission, MissionSpec(), tmp_path)
    rows = rows_from_pymavlink(path)
    waypoints = [k for k, r in enumerate(rows) if r.command == M.MAV_CMD_NAV_WAYPOINT][1:-1]
    (sortie,) = mission.sorties
    assert len(waypoints) == len(sortie.items)
    shutter = M.MAV_CMD_IMAGE_START_CAPTURE
    for k, item in zip(waypoints, sortie.items):
        nxt = next(j for j in range(k + 1, len(rows)) if rows[j].command in (M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_LAND))
        block = [r.command for r in rows[k + 1 : nxt]]
        if item.on_the_move:
            assert block[0] == shutter and M.MAV_CMD_NAV_DELAY not in block
        else:
            assert block.count(M.MAV_CMD_NAV_DELAY) >= 1 and shutter in block
    # Each leg starts at its speed: the pass speed before a photo on the move, cruise otherwise.
    speed, flown = math.nan, []
    for k, r in enumerate(rows):
        if r.command == M.MAV_CMD_DO_CHANGE_SPEED:
            assert r.params[0] == 1 and r.params[2] == -1  # ground speed, throttle unchanged
            speed = r.params[1]
        if k in waypoints:
            flown.append(speed)
    expected = [item.speed_mps for item in sortie.items]
    assert flown == pytest.approx(expected, abs=0.01)
    # A photo on the move whose pose differs from the previous one is pointed before the waypoint.
    turned = [i for i, item in enumerate(sortie.items) if item.on_the_move and i > 0 and item.yaw_deg != sortie.items[i - 1].yaw_deg]
    for i in turned:
        k = waypoints[i]
        before = [r.command for r in rows[waypoints[i - 1] + 1 : k]]
        assert M.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW in before and M.MAV_CMD_CONDITION_YAW in before


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_mavlink_photos_on_the_move_round_trip_through_mavsdk(planned, mavsdk_importer, autopilot, tmp_path):  # noqa: F811
    mission = planned[3]
    spec = MissionSpec(autopilot=autopilot)
    (path,) = write_waypoints(mission, spec, tmp_path)
    loaded = rows_from_mavsdk(mavsdk_importer[autopilot].import_mission_planner_mission(str(path)).mission_items)
    ours = rows_from_items(mission_items(mission, mission.sorties[0], spec))
    assert_same_rows(loaded[1:] if autopilot == "ardupilot" else loaded, ours)  # MAVSDK adds home in front for ArduPilot
    assert any(r.command == M.MAV_CMD_DO_CHANGE_SPEED for r in loaded)


def test_wpml_passes_through_photos_on_the_move_by_djis_rules(planned, tmp_path):
    mission = on_camera(planned[3], "dji-mavic-3-enterprise")  # a WPML aircraft
    (path,) = write_wpml(mission, MissionSpec(), tmp_path)
    _, waylines = read_kmz(path)
    (sortie,) = mission.sorties
    marks = placemarks(waylines)
    assert len(marks) == len(sortie.items)
    allowed = {
        "coordinateTurn",
        "toPointAndStopWithDiscontinuityCurvature",
        "toPointAndStopWithContinuityCurvature",
        "toPointAndPassWithContinuityCurvature",
    }
    for index, (mark, item) in enumerate(zip(marks, sortie.items)):
        assert int(wtext(mark, "w:index")) == index
        mode = wtext(mark, "w:waypointTurnParam/w:waypointTurnMode")
        assert mode in allowed
        # DJI: a continuity-curvature mode needs useStraightLine; the line is straight (1).
        assert wtext(mark, "w:useStraightLine") == "1"
        funcs = [wtext(a, "w:actionActuatorFunc") for a in mark.iter("{*}action")]
        if item.on_the_move:
            assert mode == "toPointAndPassWithContinuityCurvature"
            assert funcs == ["gimbalRotate", "takePhoto"]
            assert float(wtext(mark, "w:waypointSpeed")) == pytest.approx(item.speed_mps, abs=0.01)
        else:
            assert mode == "toPointAndStopWithDiscontinuityCurvature"
            assert "hover" in funcs and "takePhoto" in funcs


def test_litchi_photos_on_the_move_have_no_stay(planned, tmp_path):
    _, _, _, mission = planned
    (path,) = write_litchi(mission, MissionSpec(), tmp_path)
    rows = read_litchi(path)
    (sortie,) = mission.sorties
    for row, item in zip(rows, sortie.items):
        stays = [a for a in actions_of(row) if a[0] == ACTION_STAY]
        assert (not stays) == item.on_the_move
        assert float(row["speed(m/s)"]) == pytest.approx(item.speed_mps, abs=0.01)
