"""DJI WPML waylines: one ``.kmz`` per sortie for DJI Pilot 2 (and FlightHub 2).

A WPML file is a zip holding ``wpmz/template.kml`` (the editable waypoint template Pilot 2
shows) and ``wpmz/waylines.wpml`` (what the aircraft executes), both KML 2.2 extended with the
``wpml`` namespace (DJI Cloud API, "DJI WPML": overview, template.kml, waylines.wpml and common
elements pages at developer.dji.com/doc/cloud-api-tutorial/en/api-reference/dji-wpml/).
Coordinates are ``longitude,latitude``; ``wpml:index`` counts every waypoint from 0 without gaps;
``wpml:actionGroupId`` is unique in the file, from 0.

Heights.  Only VOAR's ``relative`` frame can be written:

``relative``
    ``heightMode`` and ``executeHeightMode`` ``relativeToStartPoint``, heights ``alt_rel_m``:
    exact, since home's ground and the waypoints' heights come from the same DSM, and the
    aircraft still follows the terrain as planned (every waypoint has its own height).
``amsl``
    refused.  The template could say ``EGM96``, but in ``waylines.wpml`` the only absolute mode
    is ``WGS84``, heights above the ellipsoid, and VOAR has no geoid model to turn the DSM's
    heights (taken as mean sea level, NAVD88 or NAP for the shared DEMs, never converted to
    EGM96) into ellipsoidal ones: writing them as they are would put the aircraft off by the
    geoid undulation, about 17 m at the Utah mill.
``terrain``
    refused.  WPML's above-ground modes do not fit a waypoint mission: the template's
    ``aboveGroundLevel`` is for FlightHub 2 only, and ``realTimeFollowSurface`` is for mapping
    templates on a few aircraft (M3E/M3T/M3M, M3D/M3TD).

Each photo waypoint carries one action group, triggered on ``reachPoint``, with ``rotateYaw``
(the aircraft carries the camera's heading), ``gimbalRotate`` (absolute pitch), ``hover`` for
``turn_s + hold_s`` and ``takePhoto`` (file suffix ``photoNNN``, the camera's index in the
network).  A photo taken on the move (``route.photos_on_the_move``) is passed through
(``toPointAndPassWithContinuityCurvature`` on a straight leg) at its pass speed, with
``gimbalRotate`` and ``takePhoto`` only.  Transit corners have no actions and keep the previous
heading and pitch.  The aircraft stops at every other waypoint
(``toPointAndStopWithDiscontinuityCurvature``: straight legs, as VOAR planned them), climbs to ``takeOffSecurityHeight`` (VOAR's take-off clearance) before the first
one, goes home at the end, and goes home if the remote controller's signal is lost.
"""

from __future__ import annotations

import math
import re
import zipfile
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING

from lxml import etree

from voar.errors import MissionError
from voar.mission.model import (
    Mission,
    MissionItem,
    SortieMission,
    carried_poses,
    check_no_transit_poses,
    check_photo_pitch,
    signed_heading,
    sortie_stem,
    turns_clockwise,
)

if TYPE_CHECKING:
    from voar.config import MissionSpec

KML_NS = "http://www.opengis.net/kml/2.2"
#: The WPML version of DJI's published samples; Pilot 2 reads older versions too.
WPML_NS = "http://www.dji.com/wpmz/1.0.2"

#: VOAR catalog camera -> (droneEnumValue, droneSubEnumValue, payloadEnumValue,
#: payloadSubEnumValue, payloadPositionIndex).
#: Source: DJI Cloud API "Product Support" (aircraft type/sub_type: M3E 77-0, M4E 99-0,
#: M350 RTK 89-0; camera type-subtype-gimbalindex: Mavic 3E Camera 66-0-0, DJI Matrice 4E
#: Camera 88-0-0) and the 2022 "Common Elements" page (payloadEnumValue 50 = Zenmuse P1,
#: payloadSubEnumValue 1 = its 35 mm lens).  The Phantom 4 RTK is missing on purpose: Cloud
#: API and Pilot 2 do not support it (it flies with DJI GS RTK).
WPML_AIRCRAFT = {
    "dji-mavic-3-enterprise": (77, 0, 66, 0, 0),
    "dji-matrice-4e-wide": (99, 0, 88, 0, 0),
    "dji-m350-zenmuse-p1-35mm": (89, 0, 50, 1, 0),
}

#: WPML's speed range for waypoints and transitions, m/s.
SPEED_MIN_MPS, SPEED_MAX_MPS = 1.0, 15.0
#: WPML's range of takeOffSecurityHeight, metres above the take-off point.
TAKEOFF_MIN_M, TAKEOFF_MAX_M = 2.0, 1500.0


def wpml_supported(camera_name: str) -> bool:
    """Whether ``camera_name`` (a catalog key) is an aircraft DJI WPML can fly."""
    return camera_name in WPML_AIRCRAFT


def write_wpml(mission: Mission, spec: MissionSpec, out_dir: Path) -> list[Path]:
    """Write ``<stem>.kmz`` per sortie into ``out_dir``; return the paths.

    Raises
    ------
    MissionError
        If the camera is not a WPML aircraft, ``spec.frame`` is not ``relative``, a photo's
        pitch is outside the gimbal's limits, or the speed or take-off height is outside
        WPML's ranges.
    """
    _check_request(mission, spec)
    out_dir = Path(out_dir)
    written = []
    for sortie in mission.sorties:
        path = out_dir / f"{sortie_stem(mission, sortie)}.kmz"
        template = _document(mission, sortie, executable=False)
        waylines = _document(mission, sortie, executable=True)
        _write_kmz(path, template, waylines)
        written.append(path)
    return written


# --- Helpers shared by the DJI writers (wpml, litchi, awm) ------------------------------------


# --- Checks -------------------------------------------------------------------------------------


def _check_request(mission: Mission, spec: MissionSpec) -> None:
    if not wpml_supported(mission.camera):
        supported = ", ".join(WPML_AIRCRAFT)
        raise MissionError(
            f"Camera {mission.camera!r} ({mission.drone or 'no aircraft'}) is not an aircraft DJI WPML can fly: "
            f"WPML export supports {supported}, so pick one of them or leave 'wpml' out of mission.formats."
        )
    if spec.frame == "amsl":
        raise MissionError(
            "DJI WPML executes absolute heights above the WGS84 ellipsoid and VOAR has no geoid model to convert "
            "the DSM's sea-level heights: set mission.frame = 'relative' for WPML."
        )
    if spec.frame == "terrain":
        raise MissionError(
            "DJI WPML has no above-ground height for waypoint missions flown from Pilot 2: set "
            "mission.frame = 'relative' for WPML (the relative heights already follow the DSM)."
        )
    if not SPEED_MIN_MPS <= mission.speed_mps <= SPEED_MAX_MPS:
        raise MissionError(
            f"Route speed {mission.speed_mps:g} m/s is outside DJI WPML's {SPEED_MIN_MPS:g} to {SPEED_MAX_MPS:g} m/s: "
            "set route.speed_mps within that range."
        )
    if not TAKEOFF_MIN_M <= mission.takeoff_rel_m <= TAKEOFF_MAX_M:
        raise MissionError(
            f"Take-off clearance {mission.takeoff_rel_m:g} m is outside DJI WPML's takeOffSecurityHeight range of "
            f"{TAKEOFF_MIN_M:g} to {TAKEOFF_MAX_M:g} m: set route.min_clearance_m within that range."
        )
    check_photo_pitch(mission)
    check_no_transit_poses(mission, "DJI WPML")


# --- XML ----------------------------------------------------------------------------------------


def _k(tag: str) -> str:
    return f"{{{KML_NS}}}{tag}"


def _w(tag: str) -> str:
    return f"{{{WPML_NS}}}{tag}"


def _node(parent: etree._Element, tag: str) -> etree._Element:
    return etree.SubElement(parent, _w(tag))


def _leaf(parent: etree._Element, tag: str, value: object) -> etree._Element:
    element = _node(parent, tag)
    element.text = _text(value)
    return element


def _text(value: object) -> str:
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, float):
        # Three decimals are a millimetre or a thousandth of a degree; trailing zeros dropped.
        return f"{value:.3f}".rstrip("0").rstrip(".") if math.isfinite(value) else "0"
    return str(value)


def _document(mission: Mission, sortie: SortieMission, executable: bool) -> etree._Element:
    """The ``template.kml`` (``executable=False``) or ``waylines.wpml`` tree of one sortie."""
    kml = etree.Element(_k("kml"), nsmap={None: KML_NS, "wpml": WPML_NS})
    doc = etree.SubElement(kml, _k("Document"))
    if not executable:
        _leaf(doc, "author", "VOAR")
        created = _created_ms(mission.run_id)
        if created is not None:
            _leaf(doc, "createTime", created)
            _leaf(doc, "updateTime", created)
    _mission_config(doc, mission)
    folder = etree.SubElement(doc, _k("Folder"))
    if executable:
        _wayline_head(folder, mission, sortie)
    else:
        _template_head(folder, mission)
    group_id = 0
    previous_heading = None
    for index, (item, pose) in enumerate(zip(sortie.items, carried_poses(sortie))):
        placemark = _placemark(folder, mission, index, item, pose, executable)
        if item.is_photo:
            _photo_actions(placemark, group_id, index, item, previous_heading)
            group_id += 1
        previous_heading = pose[0]
    return kml


def _wayline_head(folder: etree._Element, mission: Mission, sortie: SortieMission) -> None:
    _leaf(folder, "templateId", 0)
    _leaf(folder, "executeHeightMode", "relativeToStartPoint")
    _leaf(folder, "waylineId", 0)
    _leaf(folder, "distance", float(sortie.distance_m))
    _leaf(folder, "duration", float(sortie.time_s))
    _leaf(folder, "autoFlightSpeed", float(mission.speed_mps))


def _template_head(folder: etree._Element, mission: Mission) -> None:
    _leaf(folder, "templateType", "waypoint")
    _leaf(folder, "templateId", 0)
    sys_param = _node(folder, "waylineCoordinateSysParam")
    _leaf(sys_param, "coordinateMode", "WGS84")
    _leaf(sys_param, "heightMode", "relativeToStartPoint")
    _leaf(sys_param, "positioningType", "GPS")
    _leaf(folder, "autoFlightSpeed", float(mission.speed_mps))
    _leaf(folder, "globalHeight", float(mission.takeoff_rel_m))
    _leaf(folder, "caliFlightEnable", 0)
    # Pitch moves smoothly along each leg towards the next waypoint's angle.
    _leaf(folder, "gimbalPitchMode", "usePointSetting")
    heading = _node(folder, "globalWaypointHeadingParam")
    _leaf(heading, "waypointHeadingMode", "smoothTransition")
    _leaf(heading, "waypointHeadingAngle", 0)
    _leaf(heading, "waypointHeadingPathMode", "followBadArc")
    _leaf(folder, "globalWaypointTurnMode", "toPointAndStopWithDiscontinuityCurvature")
    _leaf(folder, "globalUseStraightLine", 1)


def _placemark(
    folder: etree._Element, mission: Mission, index: int, item: MissionItem, pose: tuple[float, float], executable: bool
) -> etree._Element:
    """One waypoint; the template also names which settings are its own, not the global ones."""
    yaw, pitch = pose
    placemark = etree.SubElement(folder, _k("Placemark"))
    point = etree.SubElement(placemark, _k("Point"))
    etree.SubElement(point, _k("coordinates")).text = f"{item.lon:.9f},{item.lat:.9f}"
    _leaf(placemark, "index", index)
    if executable:
        _leaf(placemark, "executeHeight", item.alt_rel_m)
    else:
        # No ellipsoidal height exists in the relative frame; DJI's template carries both
        # elements, so the relative height is repeated.
        _leaf(placemark, "ellipsoidHeight", item.alt_rel_m)
        _leaf(placemark, "height", item.alt_rel_m)
        _leaf(placemark, "useGlobalHeight", 0)
        _leaf(placemark, "useGlobalSpeed", 0)
    speed = item.speed_mps if math.isfinite(item.speed_mps) else mission.speed_mps
    _leaf(placemark, "waypointSpeed", float(round(speed, 2)))
    if not executable:
        _leaf(placemark, "useGlobalHeadingParam", 0)
    _waypoint_heading(placemark, yaw)
    if not executable:
        _leaf(placemark, "useGlobalTurnParam", 0)
    turn = _node(placemark, "waypointTurnParam")
    # A photo on the move is passed through on the straight line; every other waypoint stops.
    _leaf(
        turn,
        "waypointTurnMode",
        "toPointAndPassWithContinuityCurvature" if item.on_the_move else "toPointAndStopWithDiscontinuityCurvature",
    )
    _leaf(turn, "waypointTurnDampingDist", 0)
    _leaf(placemark, "useStraightLine", 1)
    if not executable:
        _leaf(placemark, "gimbalPitchAngle", float(pitch))
    return placemark


def _mission_config(doc: etree._Element, mission: Mission) -> None:
    drone, drone_sub, payload, payload_sub, position = WPML_AIRCRAFT[mission.camera]
    config = _node(doc, "missionConfig")
    _leaf(config, "flyToWaylineMode", "safely")
    _leaf(config, "finishAction", "goHome")
    # Signal lost: leave the mission and fly home, rather than go on flying blind near terrain.
    _leaf(config, "exitOnRCLost", "executeLostAction")
    _leaf(config, "executeRCLostAction", "goBack")
    _leaf(config, "takeOffSecurityHeight", float(mission.takeoff_rel_m))
    _leaf(config, "globalTransitionalSpeed", float(mission.speed_mps))
    drone_info = _node(config, "droneInfo")
    _leaf(drone_info, "droneEnumValue", drone)
    _leaf(drone_info, "droneSubEnumValue", drone_sub)
    payload_info = _node(config, "payloadInfo")
    _leaf(payload_info, "payloadEnumValue", payload)
    _leaf(payload_info, "payloadSubEnumValue", payload_sub)
    _leaf(payload_info, "payloadPositionIndex", position)


def _waypoint_heading(placemark: etree._Element, yaw_deg: float) -> None:
    heading = _node(placemark, "waypointHeadingParam")
    # The heading turns evenly along each leg to the next waypoint's: the aircraft arrives
    # facing the photo's yaw, so rotateYaw only corrects what the wind left.
    _leaf(heading, "waypointHeadingMode", "smoothTransition")
    _leaf(heading, "waypointHeadingAngle", signed_heading(yaw_deg))
    _leaf(heading, "waypointHeadingPathMode", "followBadArc")


def _photo_actions(placemark: etree._Element, group_id: int, index: int, item: MissionItem, previous_heading: float | None) -> None:
    group = _node(placemark, "actionGroup")
    _leaf(group, "actionGroupId", group_id)
    _leaf(group, "actionGroupStartIndex", index)
    _leaf(group, "actionGroupEndIndex", index)
    _leaf(group, "actionGroupMode", "sequence")
    trigger = _node(group, "actionTrigger")
    _leaf(trigger, "actionTriggerType", "reachPoint")

    clockwise = previous_heading is None or turns_clockwise(previous_heading, item.yaw_deg)
    actions: list[tuple[str, list]] = [
        (
            "rotateYaw",
            [("aircraftHeading", signed_heading(item.yaw_deg)), ("aircraftPathMode", "clockwise" if clockwise else "counterClockwise")],
        ),
        (
            "gimbalRotate",
            [
                ("payloadPositionIndex", 0),
                ("gimbalHeadingYawBase", "north"),
                ("gimbalRotateMode", "absoluteAngle"),
                ("gimbalPitchRotateEnable", 1),
                ("gimbalPitchRotateAngle", float(item.pitch_deg)),
                ("gimbalRollRotateEnable", 0),
                ("gimbalRollRotateAngle", 0),
                # The camera's heading is the aircraft's (rotateYaw); the gimbal's yaw stays centred.
                ("gimbalYawRotateEnable", 0),
                ("gimbalYawRotateAngle", 0),
                ("gimbalRotateTimeEnable", 0),
                ("gimbalRotateTime", 0),
            ],
        ),
        ("hover", [("hoverTime", float(item.turn_s + item.hold_s))]),
        ("takePhoto", [("payloadPositionIndex", 0), ("fileSuffix", f"photo{item.photo:03d}")]),
    ]
    if item.turn_s + item.hold_s <= 0.0:
        # WPML wants a positive hover time; with nothing to wait for there is no hover.
        del actions[2]
    if item.on_the_move:
        # Passed through: the heading turns smoothly along the leg (smoothTransition), so no
        # rotateYaw, which would make the aircraft turn in place.
        del actions[0]
    for action_id, (func, params) in enumerate(actions):
        action = _node(group, "action")
        _leaf(action, "actionId", action_id)
        _leaf(action, "actionActuatorFunc", func)
        param_el = _node(action, "actionActuatorFuncParam")
        for name, value in params:
            _leaf(param_el, name, value)


def _created_ms(run_id: str) -> int | None:
    """Milliseconds since 1970 of the run's start (its id begins ``YYYYMMDDTHHMMSSZ``), or None.

    Taken from the run, not the clock, so exporting a stored run again gives the same bytes.
    """
    match = re.match(r"(\d{8}T\d{6}Z)", run_id)
    if match is None:
        return None
    start = datetime.strptime(match.group(1), "%Y%m%dT%H%M%SZ").replace(tzinfo=UTC)
    return int(start.timestamp() * 1000)


def _write_kmz(path: Path, template: etree._Element, waylines: etree._Element) -> None:
    """Zip the two documents under ``wpmz/`` (plus the empty ``res`` folder the layout names)."""
    entries = [
        ("wpmz/res/", b""),
        ("wpmz/template.kml", _xml_bytes(template)),
        ("wpmz/waylines.wpml", _xml_bytes(waylines)),
    ]
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for name, data in entries:
            # A fixed date keeps the archive's bytes a function of the mission alone.
            info = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            if name.endswith("/"):
                info.external_attr = 0o40755 << 16
            archive.writestr(info, data)


def _xml_bytes(root: etree._Element) -> bytes:
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)
