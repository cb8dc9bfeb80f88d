"""MAVLink missions: the items every MAVLink format carries, and the ``.waypoints`` text file.

``mission_items`` turns one sortie into MISSION_ITEM_INT messages (pymavlink's own classes);
``write_waypoints`` writes them as QGroundControl/Mission Planner ``QGC WPL 110`` text, the
``.plan`` writer (``voar.mission.qgc_plan``) and the uploader (``voar.mission.upload``) reuse
them, so every MAVLink output carries the same items.

Items of a sortie
-----------------
seq 0
    home, ``NAV_WAYPOINT`` in ``MAV_FRAME_GLOBAL`` at the ground's AMSL height: ArduPilot keeps
    home in slot 0 and QGroundControl reads row 0 of a ``.waypoints`` file as the planned home.
    PX4 keeps home outside its mission, so the uploader drops this item for a PX4 vehicle and
    the ``.plan`` file carries it as ``plannedHomePosition``.
take-off
    ``NAV_TAKEOFF`` straight up to ``Mission.takeoff_rel_m`` above home.
each transit corner
    a pass-through ``NAV_WAYPOINT`` (hold 0).
each photo
    ``NAV_WAYPOINT`` (hold 0; on PX4 the heading in param4), then point the gimbal
    (``DO_GIMBAL_MANAGER_PITCHYAW`` or ``DO_MOUNT_CONTROL``), then on ArduPilot turn the
    aircraft (``CONDITION_YAW``, absolute, shortest way, at ``Mission.yaw_rate_dps``), then
    ``NAV_DELAY`` for ``turn_s`` (turn plus gimbal settle), then the shutter
    (``IMAGE_START_CAPTURE`` of one image, or ``DO_DIGICAM_CONTROL``), then ``NAV_DELAY`` for
    ``hold_s`` so the aircraft stays still while the exposure completes.  ArduPilot starts the
    DO items that follow a NAV item when that NAV item completes and runs the NAV_DELAY beside
    them (``AP_Mission::advance_current_nav_cmd``), so the pointing happens during the first
    delay and the shutter fires only when it has elapsed.  A delay of zero is left out: ArduPilot
    reads ``NAV_DELAY`` with 0 s as "wait for a time of day".
privacy transit (``privacy.mode = "forbid"``)
    after the hold, the gimbal is turned to the transit pose and, on ArduPilot, the aircraft
    to the transit heading (``CONDITION_YAW``); the sortie's start pose is set by a gimbal item
    before ``NAV_TAKEOFF`` (DO items before the first NAV item run at mission start) and a
    ``CONDITION_YAW`` after it.  On PX4, which ignores ``CONDITION_YAW``, the heading in transit
    follows the next waypoint's param4, so only the gimbal's (earth-locked) pose is held.
return
    ``NAV_WAYPOINT`` over home at take-off height, then ``NAV_LAND`` at home.  This is the
    return leg the route planner checked for terrain clearance; ``NAV_RETURN_TO_LAUNCH`` would
    instead fly at the autopilot's own return altitude (``RTL_ALT``, ``RTL_RETURN_ALT``), which
    the planner knows nothing about.

Frames
------
``mission.frame`` picks ``MAV_FRAME_GLOBAL_RELATIVE_ALT`` (``alt_rel_m``, may be negative: photos
below home's ground), ``MAV_FRAME_GLOBAL`` (``alt_amsl_m``) or ``MAV_FRAME_GLOBAL_TERRAIN_ALT``
(``alt_agl_m``, ArduPilot only: PX4 rejects terrain frames with ``MAV_MISSION_UNSUPPORTED_FRAME``).
These are the plain frame numbers (3, 0, 10), not the ``*_INT`` ones (6, 5, 11): MAVLink's
``common.xml`` supersedes the ``_INT`` frames by the plain ones since 2024-03, ArduPilot reads
items back in the plain frames only, and QGroundControl maps only the plain ones to an altitude
mode (an ``_INT`` item shows as relative and can only be edited raw).  x and y of a
MISSION_ITEM_INT are degrees * 1e7 in all of them.  Items without a position use
``MAV_FRAME_MISSION``: PX4 accepts them in no other frame, and QGroundControl and MAVSDK then
leave their x and y unscaled.

Values
------
No NaN is written anywhere (ArduPilot rejects NaN params with ``MAV_MISSION_INVALID_PARAMn``):
unset params are 0.  Values are rounded to what the autopilots store, so a mission read back
from the vehicle compares equal: altitudes to the centimetre (ArduPilot keeps centimetres),
and on ArduPilot the gimbal manager's pitch and yaw to whole degrees (it keeps them as int8 and
int16).  Seconds and angles elsewhere keep two decimals.

What the aircraft must be set to
--------------------------------
ArduPilot
    ``WP_YAW_BEHAVIOR = 0`` (never change yaw): otherwise the aircraft turns its nose to each new
    waypoint and undoes the ``CONDITION_YAW``.  ``MNT1_TYPE`` set to the gimbal's driver (e.g.
    1 = Servo) with ``MNT1_PITCH_MIN``/``MNT1_PITCH_MAX`` covering the planned pitches; the
    default gimbal-manager command needs a firmware that runs ``DO_GIMBAL_MANAGER_PITCHYAW`` in
    missions, otherwise set ``mission.gimbal_command = "mount-control"``.  ``CAM1_TYPE`` set to the
    camera's trigger (e.g. 1 = Servo, 2 = Relay); ``mission.camera_command = "digicam-control"``
    for firmware without ``IMAGE_START_CAPTURE`` in missions.  The terrain frame needs
    ``TERRAIN_ENABLE = 1`` and terrain data for the whole area on board.  Take off from the
    planned home: relative altitudes and the landing point are measured from it.
PX4
    ``MIS_YAWMODE = 0`` so each waypoint's param4 heading is flown (otherwise the nose points at
    the next waypoint).  ``MNT_MODE_IN = 4`` (MAVLink gimbal protocol v2) for the gimbal-manager
    command, or ``3`` (MAVLink do-mount) for mount-control, and ``MNT_MODE_OUT`` for the
    hardware; camera triggering set up (``TRIG_*``) so mission camera commands fire it.  PX4 has
    no terrain frame.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import ardupilotmega as mavlink2
from pymavlink.dialects.v20.ardupilotmega import MAVLink_mission_item_int_message as MissionItemInt

from voar.errors import MissionError
from voar.mission.model import Mission, MissionItem, SortieMission, carried_poses, check_photo_pitch, sortie_stem

if TYPE_CHECKING:
    from voar.config import MissionSpec

#: Altitude frame and the ``MissionItem`` altitude it takes, per ``mission.frame``.
FRAMES = {
    "relative": (mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT, "alt_rel_m"),
    "amsl": (mavlink2.MAV_FRAME_GLOBAL, "alt_amsl_m"),
    "terrain": (mavlink2.MAV_FRAME_GLOBAL_TERRAIN_ALT, "alt_agl_m"),
}
#: ``*_INT`` frames and the plain frame each is a synonym of.
PLAIN_FRAME = {
    mavlink2.MAV_FRAME_GLOBAL_INT: mavlink2.MAV_FRAME_GLOBAL,
    mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    mavlink2.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: mavlink2.MAV_FRAME_GLOBAL_TERRAIN_ALT,
}
WAYPOINTS_HEADER = "QGC WPL 110"


def mission_items(mission: Mission, sortie: SortieMission, spec: MissionSpec) -> list[MissionItemInt]:
    """The MISSION_ITEM_INT messages of one sortie, seq 0 = home (see the module docstring).

    Parameters
    ----------
    mission : Mission
    sortie : SortieMission
        One of ``mission.sorties``.
    spec : voar.config.MissionSpec
        ``autopilot``, ``frame``, ``gimbal_command`` and ``camera_command`` are used.

    Raises ``MissionError`` for PX4 with the terrain frame, or a photo pitch outside the
    gimbal's limits.
    """
    check_spec(spec)
    check_photo_pitch(mission)
    px4 = spec.autopilot == "px4"
    frame, altitude = FRAMES[spec.frame]
    home_lat, home_lon = mission.home_lat, mission.home_lon
    headings = _headings(sortie)
    climb_z, land_z = _home_heights(mission, spec.frame)

    items = [_item(mavlink2.MAV_CMD_NAV_WAYPOINT, mavlink2.MAV_FRAME_GLOBAL, lat=home_lat, lon=home_lon, z=mission.home_ground_amsl_m)]
    first_heading = headings[0] if headings else 0.0
    stowed_start = math.isfinite(sortie.start_pitch_deg)
    if stowed_start:
        # DO items before the first NAV item run at mission start: the gimbal is stowed on the
        # ground, before the climb can show the camera anything.
        items.append(_gimbal(sortie.start_pitch_deg, sortie.start_yaw_deg, spec))
    items.append(_item(mavlink2.MAV_CMD_NAV_TAKEOFF, frame, p4=first_heading if px4 else 0.0, lat=home_lat, lon=home_lon, z=climb_z))
    if stowed_start and not px4:
        items.append(_yaw(sortie.start_yaw_deg, mission.yaw_rate_dps))
    shots, speed, held = 0, math.nan, carried_poses(sortie)
    for k, (item, heading) in enumerate(zip(sortie.items, headings)):
        # DO items after a NAV item run as it completes: the leg to this waypoint starts at its
        # speed, and a photo taken on the move has its pose set on the way to it.
        leg_speed = item.speed_mps if math.isfinite(item.speed_mps) else mission.speed_mps
        if round(leg_speed, 2) != round(speed, 2):
            items.append(_speed(leg_speed))
            speed = leg_speed
        if item.on_the_move and _pose_changes(sortie, k, held):
            items.append(_gimbal_item(item, spec))
            if not px4:
                items.append(_yaw(item.yaw_deg, mission.yaw_rate_dps))
        items.append(
            _item(mavlink2.MAV_CMD_NAV_WAYPOINT, frame, p4=heading if px4 else 0.0, lat=item.lat, lon=item.lon, z=getattr(item, altitude))
        )
        if item.is_photo:
            shots += 1
            items += _shutter(shots, spec) if item.on_the_move else _photo_items(item, shots, mission.yaw_rate_dps, spec)
            if math.isfinite(item.transit_pitch_deg):
                # Privacy forbid mode: turn the camera away for the flight to the next waypoint.
                items.append(_gimbal(item.transit_pitch_deg, item.transit_yaw_deg, spec))
                if not px4:
                    items.append(_yaw(item.transit_yaw_deg, mission.yaw_rate_dps))

    last_heading = headings[-1] if headings else 0.0
    items.append(_item(mavlink2.MAV_CMD_NAV_WAYPOINT, frame, p4=last_heading if px4 else 0.0, lat=home_lat, lon=home_lon, z=climb_z))
    # ArduPilot keeps only the sign of NAV_LAND's param4 (a deep-stall direction Copter ignores)
    # and reads it back as +1 or -1, so +1 is the value that survives its readback; PX4 takes the
    # heading to land with.
    items.append(_item(mavlink2.MAV_CMD_NAV_LAND, frame, p4=last_heading if px4 else 1.0, lat=home_lat, lon=home_lon, z=land_z))

    for seq, msg in enumerate(items):
        msg.seq = seq
        msg.current = 1 if seq == 0 else 0
    _check_finite(items, sortie)
    return items


def write_waypoints(mission: Mission, spec: MissionSpec, out_dir: Path) -> list[Path]:
    """One ``QGC WPL 110`` file per sortie, ``<sortie stem>.waypoints``; returns their paths."""
    check_spec(spec)
    check_photo_pitch(mission)
    out_dir = Path(out_dir)
    paths = []
    for sortie in mission.sorties:
        path = out_dir / f"{sortie_stem(mission, sortie)}.waypoints"
        # LF only: MAVSDK's reader splits on '\n' and rejects a field that ends in '\r'.
        with open(path, "w", encoding="ascii", newline="\n") as f:
            f.write(waypoints_text(mission_items(mission, sortie, spec)))
        paths.append(path)
    return paths


def waypoints_text(items: list[MissionItemInt]) -> str:
    """``QGC WPL 110`` text of ``items``.

    One line per item, 12 TAB-separated fields (seq, current, frame, command, param1-4, x, y, z,
    autocontinue), latitude and longitude with 8 decimals.  No comment or blank line:
    QGroundControl's reader splits each line on TABs and refuses the file at the first line
    without exactly 12 fields.
    """
    lines = [WAYPOINTS_HEADER]
    for msg in items:
        x, y = file_xy(msg)
        fields = [
            str(msg.seq),
            str(msg.current),
            str(msg.frame),
            str(msg.command),
            *(_number(p) for p in (msg.param1, msg.param2, msg.param3, msg.param4)),
            f"{x + 0.0:.8f}",
            f"{y + 0.0:.8f}",
            _number(msg.z),
            str(msg.autocontinue),
        ]
        lines.append("\t".join(fields))
    return "\n".join(lines) + "\n"


def check_spec(spec: MissionSpec) -> None:
    """Refuse a ``[mission]`` combination no autopilot can fly."""
    if spec.autopilot == "px4" and spec.frame == "terrain":
        raise MissionError(
            'PX4 cannot fly altitudes above terrain (mission.frame = "terrain"): '
            'set mission.frame to "relative" or "amsl", or mission.autopilot to "ardupilot".'
        )


def has_position(msg: MissionItemInt) -> bool:
    """True when the item's x, y are latitude and longitude * 1e7."""
    return msg.frame != mavlink2.MAV_FRAME_MISSION


def file_xy(msg: MissionItemInt) -> tuple[float, float]:
    """x and y as files write them: degrees for a position, the raw numbers otherwise."""
    if has_position(msg):
        return msg.x / 1e7, msg.y / 1e7
    return float(msg.x), float(msg.y)


def command_name(command: int) -> str:
    """``MAV_CMD_...`` name of a command number, or the number."""
    entry = mavlink2.enums["MAV_CMD"].get(command)
    return entry.name if entry is not None else str(command)


def _photo_items(item: MissionItem, shot: int, yaw_rate_dps: float, spec: MissionSpec) -> list[MissionItemInt]:
    """Point, wait, shoot, hold: the items after a photo's NAV_WAYPOINT."""
    px4 = spec.autopilot == "px4"
    items = [_gimbal_item(item, spec)]
    if not px4:
        # At the planned rate, so the turn takes the turn_s the route allowed for it.
        items.append(_yaw(item.yaw_deg, yaw_rate_dps))
    items += _delay(item.turn_s)
    items += _shutter(shot, spec)
    items += _delay(item.hold_s)
    return items


def _shutter(shot: int, spec: MissionSpec) -> list[MissionItemInt]:
    if spec.camera_command == "image-start-capture":
        # All cameras, no interval, one image; param4 numbers the shots so a resent command
        # cannot take the same picture twice.
        return [_item(mavlink2.MAV_CMD_IMAGE_START_CAPTURE, p3=1.0, p4=float(shot))]
    return [_item(mavlink2.MAV_CMD_DO_DIGICAM_CONTROL, x=1)]  # x = shoot command 1: take a picture


def _speed(speed_mps: float) -> MissionItemInt:
    # Ground speed (param1 = 1), throttle unchanged (param3 = -1), absolute (param4 = 0).
    return _item(mavlink2.MAV_CMD_DO_CHANGE_SPEED, p1=1.0, p2=round(float(speed_mps), 2), p3=-1.0)


def _pose_changes(sortie: SortieMission, k: int, held: list[tuple[float, float]]) -> bool:
    """Whether the camera must turn for item ``k``: its pose differs from the one ``held``
    (``carried_poses``) before it."""
    if k == 0:
        return True
    before, item = held[k - 1], sortie.items[k]
    previous = next((i for i in reversed(sortie.items[:k]) if i.is_photo), None)
    if previous is not None and math.isfinite(previous.transit_pitch_deg):
        return True
    return abs(((item.yaw_deg - before[0]) + 180.0) % 360.0 - 180.0) > 0.01 or abs(item.pitch_deg - before[1]) > 0.01


def _gimbal_item(item: MissionItem, spec: MissionSpec) -> MissionItemInt:
    return _gimbal(item.pitch_deg, item.yaw_deg, spec)


def _yaw(yaw_deg: float, yaw_rate_dps: float) -> MissionItemInt:
    # Absolute heading (param4 = 0), shortest way round (param3 = 0), at the planned rate.
    return _item(mavlink2.MAV_CMD_CONDITION_YAW, p1=_angle(yaw_deg) % 360.0, p2=yaw_rate_dps)


def _gimbal(pitch_deg: float, yaw_deg: float, spec: MissionSpec) -> MissionItemInt:
    pitch = _angle(pitch_deg)
    if spec.gimbal_command == "gimbal-manager":
        # Yaw locked to the earth frame: absolute to north, in [-180, 180) as the command wants.
        yaw = _angle((yaw_deg + 180.0) % 360.0 - 180.0)
        if spec.autopilot == "ardupilot":
            pitch, yaw = float(round(pitch)), float(round(yaw))
        return _item(mavlink2.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, p1=pitch, p2=yaw, x=mavlink2.GIMBAL_MANAGER_FLAGS_YAW_LOCK)
    # DO_MOUNT_CONTROL's yaw is relative to the aircraft, which turns to the heading itself.
    # PX4 reads param7 as the mount mode (0 would retract it); ArduPilot ignores it and stores
    # nothing there, so it stays 0 to read back equal.
    mode = mavlink2.MAV_MOUNT_MODE_MAVLINK_TARGETING if spec.autopilot == "px4" else 0
    return _item(mavlink2.MAV_CMD_DO_MOUNT_CONTROL, p1=pitch, z=float(mode))


def _delay(seconds: float) -> list[MissionItemInt]:
    seconds = round(float(seconds), 2)
    if seconds <= 0:
        return []
    # params 2-4 = -1: no time of day.
    return [_item(mavlink2.MAV_CMD_NAV_DELAY, p1=seconds, p2=-1.0, p3=-1.0, p4=-1.0)]


def _headings(sortie: SortieMission) -> list[float]:
    """The heading to hold at each item, in [0, 360): a transit corner keeps the photo pose around it."""
    return [_angle(yaw) % 360.0 for yaw, _ in carried_poses(sortie)]


def _home_heights(mission: Mission, frame: str) -> tuple[float, float]:
    """Take-off (and return) height and landing height over home, in the mission's frame."""
    if frame == "amsl":
        return mission.home_ground_amsl_m + mission.takeoff_rel_m, mission.home_ground_amsl_m
    # Above home and above the terrain at home are the same height there.
    return mission.takeoff_rel_m, 0.0


def _item(
    command: int,
    frame: int = mavlink2.MAV_FRAME_MISSION,
    p1: float = 0.0,
    p2: float = 0.0,
    p3: float = 0.0,
    p4: float = 0.0,
    lat: float | None = None,
    lon: float | None = None,
    x: int = 0,
    y: int = 0,
    z: float = 0.0,
) -> MissionItemInt:
    """A MISSION_ITEM_INT addressed to nobody yet (the uploader sets the target and seq)."""
    if lat is not None and lon is not None:
        x, y = int(round(lat * 1e7)), int(round(lon * 1e7))
        z = round(float(z), 2)
    return MissionItemInt(
        0,
        0,
        0,
        frame,
        command,
        0,
        1,
        float(p1),
        float(p2),
        float(p3),
        float(p4),
        int(x),
        int(y),
        float(z),
        mavlink2.MAV_MISSION_TYPE_MISSION,
    )


def _angle(deg: float) -> float:
    return round(float(deg), 2)


def _number(value: float) -> str:
    return f"{value + 0.0:.6f}"  # + 0.0 turns -0.0 into 0.0


def _check_finite(items: list[MissionItemInt], sortie: SortieMission) -> None:
    for msg in items:
        values = (msg.param1, msg.param2, msg.param3, msg.param4, msg.z)
        if not all(math.isfinite(v) for v in values):
            raise MissionError(
                f"Sortie {sortie.index} item {msg.seq} ({command_name(msg.command)}) has a NaN or infinite value, "
                "which autopilots reject: plan the run again to rebuild missions/mission.json."
            )
