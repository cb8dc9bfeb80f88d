"""QGroundControl ``.plan`` files: one JSON plan per sortie, with the fence around the AOI.

The mission items are ``voar.mission.mavlink.mission_items``, so a ``.plan`` and a ``.waypoints``
file of the same sortie fly the same way.  Home (item 0 there) becomes ``plannedHomePosition``:
QGroundControl and MAVSDK put it back in slot 0 when they upload to ArduPilot, and leave it out
for PX4.

The layout follows QGroundControl's own loader (``PlanMasterController``, ``MissionController``,
``SimpleMissionItem``, ``GeoFenceController``): top-level ``fileType`` "Plan", ``version`` 1 and
``groundStation``; a ``mission`` (version 2) whose items are ``SimpleItem`` objects with seven
params (latitude, longitude and altitude in params 5-7), ``doJumpId`` numbered from 1; and a
``geoFence`` (version 2) and ``rallyPoints`` (version 2) object, which QGroundControl requires
even when empty.  Items without a position are in ``MAV_FRAME_MISSION``, for which QGroundControl
and MAVSDK send params 5 and 6 as they are instead of as degrees * 1e7.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from voar.errors import MissionError
from voar.mission.mavlink import MissionItemInt, check_spec, file_xy, has_position, mission_items
from voar.mission.model import Mission, check_photo_pitch, sortie_stem

if TYPE_CHECKING:
    from voar.config import MissionSpec

#: ``mission.firmwareType``: the MAV_AUTOPILOT of each ``mission.autopilot``.
FIRMWARE_TYPE = {"ardupilot": mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA, "px4": mavlink2.MAV_AUTOPILOT_PX4}
#: QGroundControl's ``AltitudeMode`` (QGroundControlQmlGlobal::AltMode) of each altitude frame.
ALTITUDE_MODE = {
    mavlink2.MAV_FRAME_GLOBAL_RELATIVE_ALT: 1,  # AltitudeModeRelative
    mavlink2.MAV_FRAME_GLOBAL: 2,  # AltitudeModeAbsolute
    mavlink2.MAV_FRAME_GLOBAL_TERRAIN_ALT: 4,  # AltitudeModeTerrainFrame
}


def write_plan(
    mission: Mission, spec: MissionSpec, out_dir: Path, exclusion_zones: Sequence[Sequence[Sequence[float]]] | None = None
) -> list[Path]:
    """One ``<sortie stem>.plan`` per sortie; returns their paths.

    Parameters
    ----------
    exclusion_zones : sequence of (lon, lat) rings, optional
        Written as exclusion polygons of the geofence (closed or open rings; at least three
        vertices each); default the mission's private zones, which the aircraft must not enter.
    """
    if exclusion_zones is None:
        exclusion_zones = mission.private_zones
    check_spec(spec)
    check_photo_pitch(mission)
    out_dir = Path(out_dir)
    fence = _fence(mission, exclusion_zones)
    paths = []
    for sortie in mission.sorties:
        path = out_dir / f"{sortie_stem(mission, sortie)}.plan"
        doc = plan_document(mission, spec, mission_items(mission, sortie, spec), fence)
        # allow_nan=False: a NaN would be written as the bare word NaN, which is not JSON.
        path.write_text(json.dumps(doc, indent=2, allow_nan=False) + "\n", encoding="utf-8")
        paths.append(path)
    return paths


def plan_document(mission: Mission, spec: MissionSpec, items: Sequence[MissionItemInt], fence_polygons: list[dict]) -> dict:
    """The ``.plan`` JSON object of one sortie's ``items`` (seq 0 = home)."""
    home = items[0]
    lat, lon = file_xy(home)
    return {
        "fileType": "Plan",
        "geoFence": {"circles": [], "polygons": fence_polygons, "version": 2},
        "groundStation": "QGroundControl",
        "mission": {
            "cruiseSpeed": mission.speed_mps,
            "firmwareType": FIRMWARE_TYPE[spec.autopilot],
            "hoverSpeed": mission.speed_mps,
            "items": [_simple_item(msg) for msg in items[1:]],
            "plannedHomePosition": [lat, lon, home.z],
            "vehicleType": mavlink2.MAV_TYPE_QUADROTOR,
            "version": 2,
        },
        "rallyPoints": {"points": [], "version": 2},
        "version": 1,
    }


def _simple_item(msg: MissionItemInt) -> dict:
    x, y = file_xy(msg)
    item = {
        "autoContinue": bool(msg.autocontinue),
        "command": msg.command,
        "doJumpId": msg.seq,  # home is seq 0, so the items are numbered 1, 2, ...
        "frame": msg.frame,
        "params": [msg.param1, msg.param2, msg.param3, msg.param4, x, y, msg.z],
        "type": "SimpleItem",
    }
    if has_position(msg):
        # What QGroundControl writes beside a positioned item; without it QGroundControl would
        # show a terrain-frame item as absolute.  AMSLAltAboveTerrain is QGroundControl's own
        # terrain lookup, unknown here (null, as QGroundControl writes an unknown one).
        item["AltitudeMode"] = ALTITUDE_MODE[msg.frame]
        item["Altitude"] = msg.z
        item["AMSLAltAboveTerrain"] = msg.z if msg.frame == mavlink2.MAV_FRAME_GLOBAL else None
    return item


def _fence(mission: Mission, exclusion_zones: Sequence[Sequence[Sequence[float]]]) -> list[dict]:
    """Inclusion polygon of the AOI fence, then one exclusion polygon per zone."""
    polygons = []
    if mission.fence:
        polygons.append(_polygon(mission.fence, True, "the mission fence"))
    for k, ring in enumerate(exclusion_zones):
        polygons.append(_polygon(ring, False, f"exclusion zone {k}"))
    return polygons


def _polygon(ring: Sequence[Sequence[float]], inclusion: bool, what: str) -> dict:
    points = [(float(lon), float(lat)) for lon, lat in ring]
    if len(points) > 1 and points[0] == points[-1]:
        points = points[:-1]  # QGroundControl's polygons are open rings
    if len(points) < 3:
        raise MissionError(f"The geofence polygon of {what} has {len(points)} vertices: a polygon needs at least three.")
    return {"inclusion": inclusion, "polygon": [[lat, lon] for lon, lat in points], "version": 1}
