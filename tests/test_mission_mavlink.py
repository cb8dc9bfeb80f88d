"""MAVLink missions: ``.waypoints`` and ``.plan`` files and the uploader.

Every file is read back by a real reader, never by our own inverse: pymavlink's ``MAVWPLoader``
and MAVSDK's ``MissionRaw.import_*`` (offline: a MAVSDK instance on a ``raw://`` connection that
has been handed one heartbeat, so it knows which autopilot's conventions to apply).  Every upload
goes to ``tests/mavlink_vehicle.py``, a separate MAVLink process serving the mission protocol as
ArduCopter does, over 127.0.0.1.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
import re
import socket
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import pytest
from mavsdk import ComponentType, Configuration, Mavsdk, log_subscribe, log_unsubscribe
from mavsdk.plugins.mission_raw.mission_raw import MissionRaw
from pymavlink import mavwp
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from voar.config import MissionSpec
from voar.errors import MissionError, UploadError
from voar.mission.export import write_formats
from voar.mission.mavlink import mission_items, waypoints_text, write_waypoints
from voar.mission.model import Mission, MissionItem, sortie_stem
from voar.mission.qgc_plan import write_plan
from voar.mission.upload import parse_address, upload_items, upload_sortie

DATA = Path(__file__).parent / "data"
VEHICLE = Path(__file__).parent / "mavlink_vehicle.py"
M = mavlink2
#: Short timeouts: the test vehicle answers within milliseconds.
FAST = dict(timeout_s=0.3, retries=3, heartbeat_timeout_s=5)
POSITION_COMMANDS = {M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_NAV_LAND}
ALL_SPECS = [
    MissionSpec(autopilot=a, frame=f, gimbal_command=g, camera_command=c)
    for a, f, g, c in itertools.product(
        ("ardupilot", "px4"),
        ("relative", "amsl", "terrain"),
        ("gimbal-manager", "mount-control"),
        ("image-start-capture", "digicam-control"),
    )
    if not (a == "px4" and f == "terrain")
]
ALTITUDE = {"relative": "alt_rel_m", "amsl": "alt_amsl_m", "terrain": "alt_agl_m"}


@dataclasses.dataclass(frozen=True)
class Row:
    """One loaded mission item; x, y in degrees for a position, raw otherwise."""

    command: int
    frame: int
    params: tuple
    x: float
    y: float
    z: float


def rows_from_items(items) -> list[Row]:
    """Our MISSION_ITEM_INT messages as rows."""
    return [_row(m.command, m.frame, (m.param1, m.param2, m.param3, m.param4), m.x, m.y, m.z, scaled=True) for m in items]


def rows_from_pymavlink(path) -> list[Row]:
    loader = mavwp.MAVWPLoader()
    n = loader.load(str(path))
    assert n == loader.count()
    return [
        _row(w.command, w.frame, (w.param1, w.param2, w.param3, w.param4), w.x, w.y, w.z, scaled=False)
        for w in (loader.wp(i) for i in range(n))
    ]


def rows_from_mavsdk(items) -> list[Row]:
    return [_row(m.command, m.frame, (m.param1, m.param2, m.param3, m.param4), m.x, m.y, m.z, scaled=True) for m in items]


def _row(command, frame, params, x, y, z, scaled: bool) -> Row:
    if frame != M.MAV_FRAME_MISSION and scaled:
        x, y = x / 1e7, y / 1e7
    return Row(int(command), int(frame), tuple(float(p) for p in params), float(x), float(y), float(z))


def assert_same_rows(loaded: list[Row], ours: list[Row]) -> None:
    assert len(loaded) == len(ours)
    for k, (a, b) in enumerate(zip(loaded, ours)):
        assert (a.command, a.frame) == (b.command, b.frame), k
        assert a.params == pytest.approx(b.params, abs=1e-4), k
        assert a.x == pytest.approx(b.x, abs=1e-7) and a.y == pytest.approx(b.y, abs=1e-7), k
        assert a.z == pytest.approx(b.z, abs=1e-3), k


def check_sortie(rows: list[Row], mission: Mission, sortie, spec) -> None:
    """The loaded rows fly ``sortie``: every position, altitude, heading, pitch and delay.

    ``rows`` start at home (row 0).
    """
    px4 = spec.autopilot == "px4"
    home = rows[0]
    assert home.command == M.MAV_CMD_NAV_WAYPOINT and home.frame == M.MAV_FRAME_GLOBAL
    assert (home.x, home.y) == (pytest.approx(mission.home_lat, abs=1e-7), pytest.approx(mission.home_lon, abs=1e-7))
    assert home.z == pytest.approx(mission.home_ground_amsl_m, abs=0.01)
    assert rows[1].command == M.MAV_CMD_NAV_TAKEOFF
    stops = [k for k, r in enumerate(rows) if r.command in (M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_LAND)]
    waypoints = stops[1:-2]  # not home, not the return over home, not the landing
    assert len(waypoints) == len(sortie.items)
    frame = {"relative": M.MAV_FRAME_GLOBAL_RELATIVE_ALT, "amsl": M.MAV_FRAME_GLOBAL, "terrain": M.MAV_FRAME_GLOBAL_TERRAIN_ALT}[spec.frame]
    for k, item, end in zip(waypoints, sortie.items, stops[2:]):
        wp, block = rows[k], rows[k + 1 : end]
        assert wp.frame == frame
        assert abs(wp.x - item.lat) <= 1e-7 and abs(wp.y - item.lon) <= 1e-7
        assert abs(wp.z - getattr(item, ALTITUDE[spec.frame])) <= 0.01
        assert wp.params[0] == 0  # no hold at the waypoint: the NAV_DELAYs hold
        if not item.is_photo:
            assert block == []
            continue
        expected = [M.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW if spec.gimbal_command == "gimbal-manager" else M.MAV_CMD_DO_MOUNT_CONTROL]
        expected += [] if px4 else [M.MAV_CMD_CONDITION_YAW]
        expected += [
            M.MAV_CMD_NAV_DELAY,
            M.MAV_CMD_IMAGE_START_CAPTURE if spec.camera_command == "image-start-capture" else M.MAV_CMD_DO_DIGICAM_CONTROL,
            M.MAV_CMD_NAV_DELAY,
        ]
        assert [r.command for r in block] == expected
        gimbal, *rest = block
        # ArduPilot keeps the gimbal manager's angles in whole degrees.
        angle_tol = 0.5 if spec.gimbal_command == "gimbal-manager" and not px4 else 0.01
        assert gimbal.params[0] == pytest.approx(item.pitch_deg, abs=angle_tol)
        if spec.gimbal_command == "gimbal-manager":
            assert gimbal.x == M.GIMBAL_MANAGER_FLAGS_YAW_LOCK
            assert _angle_diff(gimbal.params[1], item.yaw_deg) <= angle_tol
        if px4:
            assert _angle_diff(wp.params[3], item.yaw_deg) <= 0.01
        else:
            yaw, *rest = rest
            assert _angle_diff(yaw.params[0], item.yaw_deg) <= 0.01
            assert yaw.params[1:] == (mission.yaw_rate_dps, 0.0, 0.0)  # rate, shortest way, absolute
        turn, shot, hold = rest
        assert turn.params == pytest.approx((item.turn_s, -1, -1, -1), abs=0.01)
        assert hold.params == pytest.approx((item.hold_s, -1, -1, -1), abs=0.01)
        if spec.camera_command == "image-start-capture":
            assert shot.params[2] == 1
        else:
            assert shot.x == 1
    back, land = rows[stops[-2]], rows[stops[-1]]
    assert land.command == M.MAV_CMD_NAV_LAND and rows[-1] == land
    for r in (back, land):
        assert abs(r.x - mission.home_lat) <= 1e-7 and abs(r.y - mission.home_lon) <= 1e-7


def _angle_diff(a: float, b: float) -> float:
    return abs((a - b + 180.0) % 360.0 - 180.0)


# -- MAVSDK, offline ----------------------------------------------------------------------


@pytest.fixture(scope="module")
def mavsdk_importer():
    """MissionRaw importers for an ArduPilot and a PX4 system, with no vehicle behind them."""
    log_subscribe(lambda *args: True)  # keep MAVSDK's own log off the test output
    instances, importers = [], {}
    for name, autopilot in (("ardupilot", M.MAV_AUTOPILOT_ARDUPILOTMEGA), ("px4", M.MAV_AUTOPILOT_PX4)):
        sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        sdk.add_any_connection("raw://")
        sdk.subscribe_raw_bytes_to_be_sent(lambda data: None)
        heartbeat = M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, autopilot, 0, 0, M.MAV_STATE_STANDBY, 3)
        sdk.pass_received_raw_bytes(heartbeat.pack(M.MAVLink(None, srcSystem=1, srcComponent=1)))
        system = sdk.first_autopilot(5.0)
        assert system is not None
        instances.append(sdk)
        importers[name] = MissionRaw(system)
    yield importers
    for sdk in instances:
        sdk.destroy()
    log_unsubscribe()


@pytest.fixture(scope="module")
def mission() -> Mission:
    return Mission.load(DATA / "mission_demo.json")


# -- files --------------------------------------------------------------------------------


@pytest.mark.parametrize("spec", [MissionSpec(), MissionSpec(autopilot="px4")], ids=["ardupilot", "px4"])
def test_waypoints_round_trip_through_pymavlink(mission, spec, tmp_path):
    paths = write_waypoints(mission, spec, tmp_path)
    assert [p.name for p in paths] == [f"{sortie_stem(mission, s)}.waypoints" for s in mission.sorties]
    photos = 0
    for sortie, path in zip(mission.sorties, paths):
        rows = rows_from_pymavlink(path)
        assert_same_rows(rows, rows_from_items(mission_items(mission, sortie, spec)))
        check_sortie(rows, mission, sortie, spec)
        photos += len(sortie.photos)
    assert photos == 30


def _shot_waits(rows: list[Row], takeoff_heading: float, settle_s: float, gimbal_rate_dps: float) -> list[tuple[float, float]]:
    """(turn the aircraft needs, seconds it waits) before each shot of a loaded ArduPilot sortie.

    Walks the items as ArduCopter with ``WP_YAW_BEHAVIOR = 0`` flies them: the heading is the
    take-off heading (NaN: not known, so any) until a ``CONDITION_YAW`` turns it, the gimbal's
    pitch is unknown until a gimbal item sets it, and a shot fires once the ``NAV_DELAY``
    after its ``CONDITION_YAW`` has run.  The turn is the longer of the heading's and the pitch's.
    """
    heading, pitch, out = takeoff_heading, math.nan, []
    for k, row in enumerate(rows):
        if row.command == M.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW:
            tilt = 0.0 if math.isnan(pitch) else abs(row.params[0] - pitch)
            pitch = row.params[0]
            continue
        if row.command != M.MAV_CMD_CONDITION_YAW:
            continue
        target, rate = row.params[0], row.params[1]
        turn = 180.0 if math.isnan(heading) else _angle_diff(target, heading)
        heading = target
        shot = next(r for r in rows[k + 1 :] if r.command in (M.MAV_CMD_IMAGE_START_CAPTURE, M.MAV_CMD_NAV_WAYPOINT))
        if shot.command != M.MAV_CMD_IMAGE_START_CAPTURE:
            continue  # a transit turn (privacy): no shot waits on it
        delay = rows[k + 1]
        assert delay.command == M.MAV_CMD_NAV_DELAY
        # The gimbal manager keeps whole degrees: up to a degree of pitch between two of them.
        out.append((settle_s + max(turn / rate, tilt / gimbal_rate_dps), delay.params[0]))
    return out


@pytest.mark.parametrize("takeoff_heading", [math.nan, 90.0], ids=["heading-unknown", "heading-90"])
def test_every_shot_waits_for_the_turn_it_needs(takeoff_heading, tmp_path):
    from test_mission_model import ridge_mission

    from voar.config import RouteSpec
    from voar.mission.model import with_photo_turns

    route = RouteSpec(battery_min=3.0, reserve_pct=0.0, takeoff_heading_deg=None if math.isnan(takeoff_heading) else takeoff_heading)
    built = ridge_mission(route)[3]
    # The same mission with its camera turned away between photos, as privacy forbid mode does.
    stowed = dataclasses.replace(
        built,
        sorties=tuple(
            with_photo_turns(
                dataclasses.replace(
                    s,
                    start_yaw_deg=(s.photos[0].yaw_deg + 120.0) % 360.0,
                    start_pitch_deg=0.0,
                    items=tuple(
                        dataclasses.replace(i, transit_yaw_deg=(i.yaw_deg + 150.0) % 360.0, transit_pitch_deg=0.0) if i.is_photo else i
                        for i in s.items
                    ),
                ),
                built.takeoff_heading_deg,
                built.settle_s,
                built.yaw_rate_dps,
                gimbal_rate_dps=built.gimbal_rate_dps,
            )
            for s in built.sorties
        ),
    )
    for name, mission in (("built", built), ("stowed", stowed)):
        out = tmp_path / name
        out.mkdir()
        shots = 0
        for sortie, path in zip(mission.sorties, write_waypoints(mission, MissionSpec(), out)):
            waits = _shot_waits(rows_from_pymavlink(path), takeoff_heading, route.settle_s, mission.gimbal_rate_dps)
            assert len(waits) == len(sortie.photos)
            for needed, waited in waits:
                assert waited == pytest.approx(needed, abs=1.0 / mission.gimbal_rate_dps + 0.01)
            shots += len(waits)
        assert shots == sum(len(s.photos) for s in mission.sorties) > 0


def test_waypoints_text_is_what_qgroundcontrol_reads(mission, tmp_path):
    number = re.compile(r"^-?\d+\.\d{6}$")
    degrees = re.compile(r"^-?\d+\.\d{8}$")
    for path in write_waypoints(mission, MissionSpec(), tmp_path):
        raw = path.read_bytes()
        assert b"\r" not in raw and raw.endswith(b"\n") and not raw.endswith(b"\n\n")
        header, *lines = raw.decode("ascii").split("\n")[:-1]
        assert header == "QGC WPL 110"
        for seq, line in enumerate(lines):
            fields = line.split("\t")
            assert len(fields) == 12, line
            assert line.strip() and not line.startswith("#")
            assert [int(f) for f in (fields[0], fields[1], fields[11])] == [seq, int(seq == 0), 1]
            assert all(number.match(f) for f in fields[4:8] + [fields[10]]), line
            assert degrees.match(fields[8]) and degrees.match(fields[9]), line
            assert "nan" not in line.lower() and "inf" not in line.lower()


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_waypoints_round_trip_through_mavsdk(mission, mavsdk_importer, autopilot, tmp_path):
    spec = MissionSpec(autopilot=autopilot)
    for sortie, path in zip(mission.sorties, write_waypoints(mission, spec, tmp_path)):
        loaded = rows_from_mavsdk(mavsdk_importer[autopilot].import_mission_planner_mission(str(path)).mission_items)
        if autopilot == "ardupilot":
            # MAVSDK reads every row as an item and, for ArduPilot, puts a copy of row 0 in front
            # as home (in MAV_FRAME_GLOBAL_INT).
            assert dataclasses.replace(loaded[0], frame=M.MAV_FRAME_GLOBAL) == loaded[1]
            loaded = loaded[1:]
        assert_same_rows(loaded, rows_from_items(mission_items(mission, sortie, spec)))
        check_sortie(loaded, mission, sortie, spec)


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_plan_round_trip_through_mavsdk(mission, mavsdk_importer, autopilot, tmp_path):
    spec = MissionSpec(autopilot=autopilot)
    paths = write_plan(mission, spec, tmp_path)
    assert [p.name for p in paths] == [f"{sortie_stem(mission, s)}.plan" for s in mission.sorties]
    fence = mission.fence[:-1]
    for sortie, path in zip(mission.sorties, paths):
        data = mavsdk_importer[autopilot].import_qgroundcontrol_mission(str(path))
        loaded = rows_from_mavsdk(data.mission_items)
        ours = rows_from_items(mission_items(mission, sortie, spec))
        if autopilot == "ardupilot":
            # MAVSDK rebuilds slot 0 from plannedHomePosition, in MAV_FRAME_GLOBAL_INT.
            assert loaded[0].frame == M.MAV_FRAME_GLOBAL_INT
            assert (loaded[0].x, loaded[0].y, loaded[0].z) == pytest.approx((ours[0].x, ours[0].y, ours[0].z), abs=1e-3)
            assert_same_rows(loaded[1:], ours[1:])
            check_sortie([ours[0]] + loaded[1:], mission, sortie, spec)
        else:
            assert_same_rows(loaded, ours[1:])  # PX4 keeps home outside the mission
        vertices = [(g.x / 1e7, g.y / 1e7) for g in data.geofence_items]
        assert [g.command for g in data.geofence_items] == [M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION] * len(fence)
        assert {g.param1 for g in data.geofence_items} == {len(fence)}
        assert len(vertices) == len(fence)
        for (lat, lon), (fence_lon, fence_lat) in zip(vertices, fence):
            assert abs(lat - fence_lat) <= 1e-7 and abs(lon - fence_lon) <= 1e-7
        assert data.rally_items == []


def test_plan_json_has_what_qgroundcontrol_requires(mission, tmp_path):
    def no_nan(token):
        raise AssertionError(f"{token} in a .plan file")

    for sortie, path in zip(mission.sorties, write_plan(mission, MissionSpec(), tmp_path)):
        plan = json.loads(path.read_text(), parse_constant=no_nan)
        assert (plan["fileType"], plan["version"], plan["groundStation"]) == ("Plan", 1, "QGroundControl")
        m = plan["mission"]
        assert (m["version"], m["firmwareType"], m["vehicleType"]) == (2, 3, 2)
        assert m["cruiseSpeed"] == m["hoverSpeed"] == mission.speed_mps
        assert m["plannedHomePosition"] == pytest.approx([mission.home_lat, mission.home_lon, mission.home_ground_amsl_m], abs=0.01)
        items = m["items"]
        assert [i["doJumpId"] for i in items] == list(range(1, len(items) + 1))
        assert len(items) == len(mission_items(mission, sortie, MissionSpec())) - 1
        for item in items:
            assert item["type"] == "SimpleItem" and item["autoContinue"] is True and len(item["params"]) == 7
            if item["frame"] != M.MAV_FRAME_MISSION:
                assert (item["AltitudeMode"], item["Altitude"]) == (1, item["params"][6])
        fence = plan["geoFence"]
        assert fence["version"] == 2 and fence["circles"] == []
        (polygon,) = fence["polygons"]
        assert polygon["inclusion"] is True and polygon["version"] == 1
        assert polygon["polygon"] == [[lat, lon] for lon, lat in mission.fence[:-1]]  # open ring
        assert plan["rallyPoints"] == {"points": [], "version": 2}


def test_plan_exclusion_zones(mission, mavsdk_importer, tmp_path):
    lon0, lat0 = mission.fence[0]
    closed = [(lon0, lat0), (lon0 + 1e-4, lat0), (lon0 + 1e-4, lat0 + 1e-4), (lon0, lat0)]
    open_ring = [(lon0, lat0), (lon0 + 2e-4, lat0), (lon0, lat0 + 2e-4)]
    path = write_plan(mission, MissionSpec(), tmp_path, exclusion_zones=[closed, open_ring])[0]
    polygons = json.loads(path.read_text())["geoFence"]["polygons"]
    assert [p["inclusion"] for p in polygons] == [True, False, False]
    assert [len(p["polygon"]) for p in polygons[1:]] == [3, 3]
    fence = mavsdk_importer["ardupilot"].import_qgroundcontrol_mission(str(path)).geofence_items
    assert sum(g.command == M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION for g in fence) == 6
    with pytest.raises(MissionError, match="exclusion zone 0 has 2 vertices"):
        write_plan(mission, MissionSpec(), tmp_path, exclusion_zones=[[(lon0, lat0), (lon0 + 1e-4, lat0)]])


def test_px4_heading_in_waypoint_and_no_condition_yaw(mission, tmp_path):
    spec = MissionSpec(autopilot="px4", gimbal_command="mount-control")
    for sortie in mission.sorties:
        items = mission_items(mission, sortie, spec)
        assert M.MAV_CMD_CONDITION_YAW not in {m.command for m in items}
        # PX4 takes items without a position only in MAV_FRAME_MISSION.
        assert all((m.frame == M.MAV_FRAME_MISSION) == (m.command not in POSITION_COMMANDS) for m in items[1:])
        first, last = sortie.photos[0], sortie.photos[-1]
        assert items[1].param4 == pytest.approx(first.yaw_deg, abs=0.01)  # take-off faces the first photo
        assert items[-1].param4 == pytest.approx(last.yaw_deg, abs=0.01)  # land keeps the last heading
        mounts = [m for m in items if m.command == M.MAV_CMD_DO_MOUNT_CONTROL]
        assert {m.z for m in mounts} == {M.MAV_MOUNT_MODE_MAVLINK_TARGETING}  # 0 would retract it
    plan = json.loads(write_plan(mission, spec, tmp_path)[0].read_text())
    assert plan["mission"]["firmwareType"] == M.MAV_AUTOPILOT_PX4


def test_px4_with_terrain_frame_is_refused(mission, tmp_path):
    spec = MissionSpec(autopilot="px4", frame="terrain")
    for write in (
        lambda: mission_items(mission, mission.sorties[0], spec),
        lambda: write_waypoints(mission, spec, tmp_path),
        lambda: write_plan(mission, spec, tmp_path),
    ):
        with pytest.raises(MissionError, match="mission.frame"):
            write()
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("frame", ["amsl", "terrain"])
def test_amsl_and_terrain_frames(mission, frame, tmp_path):
    spec = MissionSpec(frame=frame)
    for sortie, path in zip(mission.sorties, write_waypoints(mission, spec, tmp_path)):
        rows = rows_from_pymavlink(path)
        check_sortie(rows, mission, sortie, spec)
        takeoff = rows[1]
        ground = mission.home_ground_amsl_m if frame == "amsl" else 0.0
        assert takeoff.z == pytest.approx(ground + mission.takeoff_rel_m, abs=0.01)
        assert rows[-1].z == pytest.approx(ground, abs=0.01)


def test_mount_control_and_digicam_read_by_mavsdk(mission, mavsdk_importer, tmp_path):
    spec = MissionSpec(gimbal_command="mount-control", camera_command="digicam-control")
    path = write_plan(mission, spec, tmp_path)[0]
    loaded = mavsdk_importer["ardupilot"].import_qgroundcontrol_mission(str(path)).mission_items
    shots = [m for m in loaded if m.command == M.MAV_CMD_DO_DIGICAM_CONTROL]
    mounts = [m for m in loaded if m.command == M.MAV_CMD_DO_MOUNT_CONTROL]
    assert len(shots) == len(mounts) == len(mission.sorties[0].photos)
    assert {(m.frame, m.x) for m in shots} == {(M.MAV_FRAME_MISSION, 1)}  # shoot, not 1e-7 degrees
    assert {m.z for m in mounts} == {0.0}  # ArduPilot stores no mount mode
    check_sortie(rows_from_pymavlink(write_waypoints(mission, spec, tmp_path)[0]), mission, mission.sorties[0], spec)


def test_no_nan_in_any_file(mission, tmp_path):
    for k, spec in enumerate(ALL_SPECS):
        out = tmp_path / str(k)
        out.mkdir()
        for sortie in mission.sorties:
            for m in mission_items(mission, sortie, spec):
                assert all(math.isfinite(v) for v in (m.param1, m.param2, m.param3, m.param4, m.z))
        for path in write_waypoints(mission, spec, out) + write_plan(mission, spec, out):
            text = path.read_text().lower()
            assert "nan" not in text and "inf" not in text, (spec, path.name)


def test_transit_corners_keep_the_heading(mission):
    sortie = mission.sorties[0]
    a, b = sortie.photos[0], sortie.photos[1]

    def corner(p, q):
        return MissionItem(
            lat=(p.lat + q.lat) / 2,
            lon=(p.lon + q.lon) / 2,
            alt_amsl_m=p.alt_amsl_m + 5,
            alt_rel_m=p.alt_rel_m + 5,
            alt_agl_m=p.alt_agl_m + 5,
            photo=-1,
            yaw_deg=math.nan,
            pitch_deg=math.nan,
            turn_s=0.0,
            hold_s=0.0,
            arrival_s=p.arrival_s,
        )

    lifted = dataclasses.replace(sortie, items=(corner(a, a), a, corner(a, b), *sortie.items[1:]))
    lifted_mission = dataclasses.replace(mission, sorties=(lifted,))
    for spec in (MissionSpec(), MissionSpec(autopilot="px4")):
        items = mission_items(lifted_mission, lifted, spec)
        rows = rows_from_items(items)
        check_sortie(rows, lifted_mission, lifted, spec)
        assert "nan" not in waypoints_text(items).lower()
        wps = [m for m in items if m.command == M.MAV_CMD_NAV_WAYPOINT]
        if spec.autopilot == "px4":
            # Before the first photo the corner faces it; after a photo a corner keeps its heading.
            assert wps[1].param4 == pytest.approx(a.yaw_deg, abs=0.01)
            assert wps[3].param4 == pytest.approx(a.yaw_deg, abs=0.01)


def test_pitch_outside_the_gimbal_limits_is_refused(mission, tmp_path):
    tilted = dataclasses.replace(mission, gimbal_pitch_min_deg=-45.0)
    for write in (write_waypoints, write_plan):
        with pytest.raises(MissionError, match="gimbal's -45 to 0 deg"):
            write(tilted, MissionSpec(), tmp_path)


def test_write_formats_finds_both_writers(mission, tmp_path):
    written, skipped = write_formats(mission, MissionSpec(formats=["waypoints", "plan"]), tmp_path)
    assert skipped == {}
    stems = [sortie_stem(mission, s) for s in mission.sorties]
    assert sorted(p.name for p in written) == sorted([f"{s}.waypoints" for s in stems] + [f"{s}.plan" for s in stems])


# -- upload -------------------------------------------------------------------------------


@contextmanager
def vehicle(*options: str):
    """A test vehicle process; yields its ``tcp:`` address."""
    proc = subprocess.Popen([sys.executable, str(VEHICLE), *options], stdout=subprocess.PIPE, text=True)
    try:
        port = int(proc.stdout.readline())
        yield f"tcp:127.0.0.1:{port}"
    finally:
        proc.terminate()
        proc.wait(timeout=10)
        proc.stdout.close()


def one_sentence(message: str) -> bool:
    return "\n" not in message and message.endswith(".") and ": " in message


@pytest.mark.parametrize("options", [(), ("--legacy-requests",)], ids=["request-int", "legacy-request"])
def test_upload_and_read_back(mission, options):
    calls = []
    items = mission_items(mission, mission.sortie(2), MissionSpec())
    with vehicle(*options) as address:
        report = upload_sortie(mission, MissionSpec(), 2, address, progress=lambda *a: calls.append(a), **FAST)
    assert report.verified and report.items_sent == len(items)
    assert (report.sortie, report.vehicle_sysid, report.vehicle_compid, report.autopilot) == (2, 1, 1, "ardupilot")
    assert report.resends == 0 and report.seconds < 10
    assert calls[-1] == ("verify", len(items), len(items))
    assert ("upload", len(items), len(items)) in calls


def test_upload_to_px4_leaves_home_out(mission):
    spec = MissionSpec(autopilot="px4")
    items = mission_items(mission, mission.sortie(1), spec)
    with vehicle("--autopilot", "px4") as address:
        report = upload_sortie(mission, spec, 1, address, **FAST)
    # PX4 keeps home outside its mission: the take-off is its item 0, and the read-back (in the
    # *_INT frames, item 0 compared in full) matches.
    assert report.verified and report.autopilot == "px4" and report.items_sent == len(items) - 1


def test_upload_retries_when_the_vehicle_drops_messages(mission):
    # The vehicle ignores the first two items and the first two read-back requests and never
    # asks again by itself, so only our resends can finish the transfer.
    with vehicle("--drop-items", "2", "--drop-requests", "2", "--resend-s", "60") as address:
        report = upload_sortie(mission, MissionSpec(), 1, address, **FAST)
    assert report.verified and report.resends == 4


def test_upload_refused_by_the_vehicle(mission):
    with vehicle("--reject", "MAV_MISSION_UNSUPPORTED", "--reject-seq", "4") as address:
        with pytest.raises(UploadError) as info:
            upload_sortie(mission, MissionSpec(), 1, address, **FAST)
    message = str(info.value)
    assert "item 4 (MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW)" in message and "MAV_MISSION_UNSUPPORTED" in message
    assert address in message and one_sentence(message)


def test_nan_param_refused_as_ardupilot_does(mission):
    items = mission_items(mission, mission.sortie(1), MissionSpec())
    items[4].param2 = math.nan  # the gimbal's yaw
    with vehicle() as address:
        with pytest.raises(UploadError, match="item 4 .*MAV_MISSION_INVALID_PARAM2"):
            upload_items(items, address, autopilot="ardupilot", **FAST)


def test_read_back_difference_names_the_item(mission):
    with vehicle("--corrupt-seq", "6") as address:
        with pytest.raises(UploadError, match=r"^Item 6 \(MAV_CMD_NAV_DELAY\) read back .* \(param1 "):
            upload_sortie(mission, MissionSpec(), 1, address, **FAST)


def test_no_heartbeat_times_out(mission):
    with vehicle("--no-heartbeat") as address:
        start = time.monotonic()
        with pytest.raises(UploadError) as info:
            upload_sortie(mission, MissionSpec(), 1, address, timeout_s=0.3, heartbeat_timeout_s=1.0)
        assert time.monotonic() - start < 3
    assert str(info.value).startswith(f"No MAVLink heartbeat from a vehicle at {address} within 1 s")
    assert one_sentence(str(info.value))


def test_vehicle_that_stops_answering(mission):
    with vehicle("--drop-items", "1000", "--resend-s", "60", "--upload-timeout-s", "60") as address:
        with pytest.raises(UploadError, match="stopped answering after item 0 of the upload"):
            upload_sortie(mission, MissionSpec(), 1, address, timeout_s=0.2, retries=2, heartbeat_timeout_s=5)


def test_nothing_listening():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    items = mission_items(Mission.load(DATA / "mission_demo.json"), Mission.load(DATA / "mission_demo.json").sortie(1), MissionSpec())
    with pytest.raises(UploadError, match=f"Cannot open the MAVLink connection tcp:127.0.0.1:{port}"):
        upload_items(items, f"tcp:127.0.0.1:{port}", **FAST)


def test_autopilot_mismatch(mission):
    with vehicle() as address:
        with pytest.raises(UploadError, match='runs ardupilot, but the mission was written for px4: set mission.autopilot = "ardupilot"'):
            upload_sortie(mission, MissionSpec(autopilot="px4"), 1, address, **FAST)


def test_unknown_sortie(mission):
    with pytest.raises(MissionError, match="has no sortie 9"):
        upload_sortie(mission, MissionSpec(), 9, "tcp:127.0.0.1:1", **FAST)


def test_addresses():
    assert parse_address("tcp:127.0.0.1:5760") == ("tcp:127.0.0.1:5760", 57600)
    assert parse_address("udpout:10.0.0.2:14550") == ("udpout:10.0.0.2:14550", 57600)
    assert parse_address("/dev/ttyUSB0,115200") == ("/dev/ttyUSB0", 115200)
    assert parse_address("/dev/ttyACM0") == ("/dev/ttyACM0", 57600)
    assert parse_address("COM3,57600") == ("COM3", 57600)
    for bad in ("tcp:5760", "udp:host:port", "vehicle.local", "/dev/ttyUSB0,fast", "mission.tlog"):
        with pytest.raises(UploadError, match="use tcp:HOST:PORT"):
            parse_address(bad)
