"""DJI Ground Station ``.awm`` missions, the thesis' output: batches of waypoints per sortie.

The format is the XML of the sample ``awmexample.awm`` that came with DJI's (long retired)
Ground Station, as the thesis' MATLAB function "Tesla" rebuilt it (appendix): a ``Mission``
root with the attributes ``MissionTimeLmt``, ``IsPatrol``, ``StartWayPointIndex`` and
``VerticalSpeedLimit``, and ``WayPoint`` elements numbered by an ``id`` attribute from 0, each
with ``Latitude``, ``Longitude``, ``Altitude``, ``Speed``, ``TimeLimit``, ``YawDegree``,
``HoldTime``, ``StartDelay``, ``Period``, ``RepeatTime``, ``RepeatDistance`` and ``TurnMode``.
The ground station took 15 waypoints at a time, so each sortie is cut into batches of
``mission.batch_size`` waypoints, one file each: ``<stem>-batch01.awm``, ``-batch02`` ...

Values, against the thesis' (speed 4, time limit 120, yaw 360, hold 5 s, ``StopAndTurn``,
65535, ``Continuous``, vertical speed 1.5):

- ``Altitude``: ``alt_rel_m``, metres above the take-off point as DJI's ground station flew
  them; the ``amsl`` and ``terrain`` frames are refused.
- ``Speed``: ``route.speed_mps``; ``VerticalSpeedLimit``: the slower of the climb and descent
  rates (1.5 m/s by default, the thesis' value).
- ``HoldTime``: ``turn_s + hold_s`` rounded up to whole seconds (the thesis wrote whole
  seconds) at photos, 0 at transit corners.
- ``YawDegree``: the photo's heading in whole degrees, 0 to 359.  Transit corners keep the
  thesis' 360, which it wrote for every waypoint of its fixed-camera flights (its meaning, no
  set heading, is inferred, not documented).
- ``TimeLimit``: the thesis' 120 s, or twice the straight leg's flight time if that is longer.
- ``TurnMode``: ``StopAndTurn``: VOAR plans stop-and-shoot.
- ``IsPatrol``: ``Start_To_End``, not the thesis' ``Continuous``: the name says patrol, and a
  photo batch is flown once (other ``.awm`` writers use both values).

The format has no gimbal field: the thesis flew a fixed nadir camera.  A sortie whose photos
need more than one pitch is refused; with a single pitch the gimbal is set by hand.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

from lxml import etree
from pyproj import Geod

from voar.errors import MissionError
from voar.mission.model import Mission, MissionItem, SortieMission, check_no_transit_poses, check_photo_pitch, sortie_stem

if TYPE_CHECKING:
    from voar.config import MissionSpec

MISSION_TIME_LIMIT_S = 65535
IS_PATROL = "Start_To_End"
TURN_MODE = "StopAndTurn"
TIME_LIMIT_S = 120
#: YawDegree of waypoints with no heading of their own (the thesis' value for all).
NO_YAW = 360
#: Photos whose pitches differ by less than this are taken as one fixed gimbal setting.
PITCH_TOLERANCE_DEG = 0.05

_GEOD = Geod(ellps="WGS84")


def write_awm(mission: Mission, spec: MissionSpec, out_dir: Path) -> list[Path]:
    """Write ``<stem>-batchNN.awm`` files, ``spec.batch_size`` waypoints each; return the paths.

    Raises
    ------
    MissionError
        For a frame other than ``relative``, photos needing more than one gimbal pitch, or a
        pitch outside the gimbal's limits.
    """
    if spec.frame != "relative":
        raise MissionError(
            f"DJI Ground Station .awm files fly altitudes above the take-off point only, not mission.frame = "
            f"{spec.frame!r}: set mission.frame = 'relative' or leave 'awm' out of mission.formats."
        )
    check_photo_pitch(mission)
    check_no_transit_poses(mission, "DJI Ground Station (.awm)")
    out_dir = Path(out_dir)
    written = []
    for sortie in mission.sorties:
        _check_single_pitch(sortie)
        items = sortie.items
        for b, start in enumerate(range(0, len(items), spec.batch_size), start=1):
            path = out_dir / f"{sortie_stem(mission, sortie)}-batch{b:02d}.awm"
            root = _batch(mission, sortie, start, start + spec.batch_size)
            path.write_bytes(etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True))
            written.append(path)
    return written


def _check_single_pitch(sortie: SortieMission) -> None:
    pitches = [item.pitch_deg for item in sortie.photos]
    if pitches and max(pitches) - min(pitches) > PITCH_TOLERANCE_DEG:
        raise MissionError(
            f"Sortie {sortie.index} has photos at gimbal pitches from {min(pitches):.1f} to {max(pitches):.1f} deg, "
            "but a DJI Ground Station .awm file has no gimbal setting: give network.pitch_min_deg and "
            "network.pitch_max_deg one value, or leave 'awm' out of mission.formats."
        )


def _batch(mission: Mission, sortie: SortieMission, start: int, stop: int) -> etree._Element:
    root = etree.Element("Mission")
    root.set("MissionTimeLmt", str(MISSION_TIME_LIMIT_S))
    root.set("IsPatrol", IS_PATROL)
    root.set("StartWayPointIndex", "0")
    root.set("VerticalSpeedLimit", _num(min(mission.climb_mps, mission.descent_mps)))
    items = sortie.items
    for wp_id, k in enumerate(range(start, min(stop, len(items)))):
        item = items[k]
        leg_s = _leg_s(mission, items[k - 1] if k else None, item)
        fields = [
            ("Latitude", f"{item.lat:.9f}"),
            ("Longitude", f"{item.lon:.9f}"),
            ("Altitude", _num(item.alt_rel_m)),
            ("Speed", _num(mission.speed_mps)),
            ("TimeLimit", str(max(TIME_LIMIT_S, math.ceil(2.0 * leg_s)))),
            ("YawDegree", str(_yaw(item.yaw_deg)) if item.is_photo else str(NO_YAW)),
            ("HoldTime", str(math.ceil(item.turn_s + item.hold_s - 1e-9)) if item.is_photo else "0"),
            ("StartDelay", "0"),
            ("Period", "0"),
            ("RepeatTime", "0"),
            ("RepeatDistance", "0"),
            ("TurnMode", TURN_MODE),
        ]
        waypoint = etree.SubElement(root, "WayPoint", id=str(wp_id))
        for tag, text in fields:
            etree.SubElement(waypoint, tag).text = text
    return root


def _leg_s(mission: Mission, previous: MissionItem | None, item: MissionItem) -> float:
    """Flight time of the straight leg into ``item``, from ``previous`` or from home at take-off height."""
    if previous is None:
        lon0, lat0, z0 = mission.home_lon, mission.home_lat, mission.takeoff_rel_m
    else:
        lon0, lat0, z0 = previous.lon, previous.lat, previous.alt_rel_m
    _, _, horizontal_m = _GEOD.inv(lon0, lat0, item.lon, item.lat)
    return math.hypot(horizontal_m, item.alt_rel_m - z0) / mission.speed_mps


def _yaw(yaw_deg: float) -> int:
    """Whole degrees in 0..359 (360 is kept for waypoints without a heading)."""
    return int(round(yaw_deg)) % 360


def _num(value: float) -> str:
    text = f"{value:.3f}".rstrip("0").rstrip(".")
    return "0" if text == "-0" else text
