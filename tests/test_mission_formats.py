"""DJI WPML, Litchi CSV, DJI Ground Station .awm, KML and GeoJSON writers.

Every file is read back by a general reader (zipfile + lxml, csv, json + shapely), never by an
inverse of the writer, and checked against the format's own rules and the mission it came from.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import re
import zipfile
from pathlib import Path

import pytest
import shapely
from lxml import etree
from shapely.geometry import shape

from voar.camera import CATALOG
from voar.config import MissionSpec
from voar.errors import MissionError
from voar.mission.awm import write_awm
from voar.mission.kml import write_geojson, write_kml
from voar.mission.litchi import write_litchi
from voar.mission.model import Mission, MissionItem
from voar.mission.wpml import wpml_supported, write_wpml

DATA = Path(__file__).parent / "data"
KML = "http://www.opengis.net/kml/2.2"
WPML = "http://www.dji.com/wpmz/1.0.2"
NS = {"k": KML, "w": WPML}
POS_TOL_DEG = 1e-7
ALT_TOL_M = 0.01

# Litchi's 46 columns, typed out as its exports have them.
LITCHI_HEADER = (
    "latitude,longitude,altitude(m),heading(deg),curvesize(m),rotationdir,gimbalmode,gimbalpitchangle,"
    "actiontype1,actionparam1,actiontype2,actionparam2,actiontype3,actionparam3,actiontype4,actionparam4,"
    "actiontype5,actionparam5,actiontype6,actionparam6,actiontype7,actionparam7,actiontype8,actionparam8,"
    "actiontype9,actionparam9,actiontype10,actionparam10,actiontype11,actionparam11,actiontype12,actionparam12,"
    "actiontype13,actionparam13,actiontype14,actionparam14,actiontype15,actionparam15,altitudemode,speed(m/s),"
    "poi_latitude,poi_longitude,poi_altitude(m),poi_altitudemode,photo_timeinterval,photo_distinterval"
).split(",")

# DJI's enumerations (Cloud API product support): drone, sub type, payload, payload sub type, gimbal.
DJI_ENUMS = {
    "dji-mavic-3-enterprise": ("77", "0", "66", "0", "0"),
    "dji-matrice-4e-wide": ("99", "0", "88", "0", "0"),
    "dji-m350-zenmuse-p1-35mm": ("89", "0", "50", "1", "0"),
}


# --- Inputs -----------------------------------------------------------------------------------


@pytest.fixture
def demo() -> Mission:
    return Mission.load(DATA / "mission_demo.json")


def on_camera(mission: Mission, name: str) -> Mission:
    camera = CATALOG[name]
    return dataclasses.replace(
        mission,
        camera=camera.name,
        drone=camera.drone,
        gimbal_pitch_min_deg=camera.gimbal_pitch_min_deg,
        gimbal_pitch_max_deg=camera.gimbal_pitch_max_deg,
    )


def corner(a: MissionItem, b: MissionItem, lift_m: float = 6.0) -> MissionItem:
    """A transit corner half-way between two items, lifted over the terrain."""
    return MissionItem(
        lat=(a.lat + b.lat) / 2,
        lon=(a.lon + b.lon) / 2,
        alt_amsl_m=max(a.alt_amsl_m, b.alt_amsl_m) + lift_m,
        alt_rel_m=max(a.alt_rel_m, b.alt_rel_m) + lift_m,
        alt_agl_m=max(a.alt_agl_m, b.alt_agl_m) + lift_m,
        photo=-1,
        yaw_deg=math.nan,
        pitch_deg=math.nan,
        turn_s=0.0,
        hold_s=0.0,
        arrival_s=a.arrival_s,
    )


def with_corners(mission: Mission) -> Mission:
    """Sortie 1 with a corner before its first photo and one between its first two photos."""
    first = mission.sorties[0]
    items = first.items
    lead = dataclasses.replace(
        corner(items[0], items[0]), lat=(mission.home_lat + items[0].lat) / 2, lon=(mission.home_lon + items[0].lon) / 2, arrival_s=0.0
    )
    items = (lead, items[0], corner(items[0], items[1]), *items[1:])
    return dataclasses.replace(mission, sorties=(dataclasses.replace(first, items=items), *mission.sorties[1:]))


def mixed_pitch(mission: Mission) -> Mission:
    first = mission.sorties[0]
    items = list(first.items)
    items[1] = dataclasses.replace(items[1], pitch_deg=-45.0)
    return dataclasses.replace(mission, sorties=(dataclasses.replace(first, items=tuple(items)), *mission.sorties[1:]))


def assert_one_sentence(message: str) -> None:
    assert message.endswith("."), message
    assert re.search(r"[.!?]\s+[A-Z]", message[:-1]) is None, message


def near_deg(a: float, b: float, tol: float = 1e-3) -> bool:
    return abs((a - b + 180.0) % 360.0 - 180.0) <= tol


# --- DJI WPML ---------------------------------------------------------------------------------


def read_kmz(path: Path):
    with zipfile.ZipFile(path) as archive:
        names = archive.namelist()
        assert "wpmz/template.kml" in names and "wpmz/waylines.wpml" in names
        return (etree.fromstring(archive.read("wpmz/template.kml")), etree.fromstring(archive.read("wpmz/waylines.wpml")))


def placemarks(root):
    return root.findall("k:Document/k:Folder/k:Placemark", NS)


def wtext(element, path: str) -> str:
    found = element.find(path, NS)
    assert found is not None, path
    return found.text


def test_wpml_writes_one_kmz_per_sortie_in_djis_layout(demo, tmp_path):
    mission = on_camera(demo, "dji-mavic-3-enterprise")
    paths = write_wpml(mission, MissionSpec(), tmp_path)
    assert [p.name for p in paths] == [f"demo-mill-sortie{k:02d}.kmz" for k in (1, 2, 3, 4)]
    for path in paths:
        template, waylines = read_kmz(path)
        for root in (template, waylines):
            assert root.tag == f"{{{KML}}}kml"
            assert root.nsmap["wpml"] == WPML
            assert root.find("k:Document/w:missionConfig", NS) is not None
        assert wtext(template, "k:Document/k:Folder/w:templateType") == "waypoint"
        assert wtext(template, "k:Document/k:Folder/w:waylineCoordinateSysParam/w:coordinateMode") == "WGS84"
    # The same mission gives the same bytes: nothing in the archive depends on the clock.
    (tmp_path / "again").mkdir()
    again = write_wpml(mission, MissionSpec(), tmp_path / "again")
    assert [p.read_bytes() for p in again] == [p.read_bytes() for p in paths]


def test_wpml_waypoints_round_trip_in_lon_lat_order_with_relative_heights(demo, tmp_path):
    mission = with_corners(on_camera(demo, "dji-mavic-3-enterprise"))
    paths = write_wpml(mission, MissionSpec(), tmp_path)
    for sortie, path in zip(mission.sorties, paths):
        template, waylines = read_kmz(path)
        assert wtext(template, "k:Document/k:Folder/w:waylineCoordinateSysParam/w:heightMode") == "relativeToStartPoint"
        assert wtext(waylines, "k:Document/k:Folder/w:executeHeightMode") == "relativeToStartPoint"
        for root, height_tag in ((template, "w:height"), (waylines, "w:executeHeight")):
            marks = placemarks(root)
            assert [int(wtext(m, "w:index")) for m in marks] == list(range(len(sortie.items)))
            for mark, item in zip(marks, sortie.items):
                lon, lat = (float(v) for v in wtext(mark, "k:Point/k:coordinates").strip().split(","))
                assert abs(lon - item.lon) < POS_TOL_DEG and abs(lat - item.lat) < POS_TOL_DEG
                assert abs(float(wtext(mark, height_tag)) - item.alt_rel_m) < ALT_TOL_M
                assert float(wtext(mark, "w:waypointSpeed")) == pytest.approx(mission.speed_mps)


def test_wpml_photo_actions_are_yaw_gimbal_hover_photo_and_corners_have_none(demo, tmp_path):
    mission = with_corners(on_camera(demo, "dji-matrice-4e-wide"))
    paths = write_wpml(mission, MissionSpec(), tmp_path)
    for sortie, path in zip(mission.sorties, paths):
        for root in read_kmz(path):
            marks = placemarks(root)
            group_ids = []
            heading = None
            for index, (mark, item) in enumerate(zip(marks, sortie.items)):
                groups = mark.findall("w:actionGroup", NS)
                angle = float(wtext(mark, "w:waypointHeadingParam/w:waypointHeadingAngle"))
                if not item.is_photo:
                    assert groups == []
                    # A corner keeps the pose of the photo before it (or the first photo's, before any).
                    expected = heading if heading is not None else sortie.photos[0].yaw_deg
                    assert near_deg(angle, expected)
                    continue
                heading = item.yaw_deg
                assert near_deg(angle, item.yaw_deg)
                (group,) = groups
                group_ids.append(int(wtext(group, "w:actionGroupId")))
                assert wtext(group, "w:actionTrigger/w:actionTriggerType") == "reachPoint"
                assert int(wtext(group, "w:actionGroupStartIndex")) == index
                assert int(wtext(group, "w:actionGroupEndIndex")) == index
                actions = group.findall("w:action", NS)
                assert [wtext(a, "w:actionActuatorFunc") for a in actions] == ["rotateYaw", "gimbalRotate", "hover", "takePhoto"]
                assert [int(wtext(a, "w:actionId")) for a in actions] == [0, 1, 2, 3]
                yaw, gimbal, hover, photo = (a.find("w:actionActuatorFuncParam", NS) for a in actions)
                aircraft_heading = float(wtext(yaw, "w:aircraftHeading"))
                assert -180.0 <= aircraft_heading <= 180.0 and near_deg(aircraft_heading, item.yaw_deg)
                assert wtext(gimbal, "w:gimbalRotateMode") == "absoluteAngle"
                assert wtext(gimbal, "w:gimbalPitchRotateEnable") == "1"
                assert float(wtext(gimbal, "w:gimbalPitchRotateAngle")) == pytest.approx(item.pitch_deg, abs=1e-3)
                assert float(wtext(hover, "w:hoverTime")) == pytest.approx(item.turn_s + item.hold_s, abs=1e-3)
                assert wtext(photo, "w:fileSuffix") == f"photo{item.photo:03d}"
            # Action group ids are unique in the file and count from 0.
            assert group_ids == list(range(len(sortie.photos)))


@pytest.mark.parametrize("name", sorted(DJI_ENUMS))
def test_wpml_mission_config_declares_the_aircraft_and_the_flight(name, demo, tmp_path):
    mission = on_camera(demo, name)
    (path, *_) = write_wpml(mission, MissionSpec(), tmp_path)
    drone, drone_sub, payload, payload_sub, position = DJI_ENUMS[name]
    for root in read_kmz(path):
        config = root.find("k:Document/w:missionConfig", NS)
        assert wtext(config, "w:droneInfo/w:droneEnumValue") == drone
        assert wtext(config, "w:droneInfo/w:droneSubEnumValue") == drone_sub
        assert wtext(config, "w:payloadInfo/w:payloadEnumValue") == payload
        assert wtext(config, "w:payloadInfo/w:payloadSubEnumValue") == payload_sub
        assert wtext(config, "w:payloadInfo/w:payloadPositionIndex") == position
        assert wtext(config, "w:flyToWaylineMode") == "safely"
        assert wtext(config, "w:finishAction") == "goHome"
        assert wtext(config, "w:exitOnRCLost") == "executeLostAction"
        assert wtext(config, "w:executeRCLostAction") == "goBack"
        assert float(wtext(config, "w:takeOffSecurityHeight")) == pytest.approx(mission.takeoff_rel_m)
        assert float(wtext(config, "w:globalTransitionalSpeed")) == pytest.approx(mission.speed_mps)


def test_wpml_supported_names_only_dji_wpml_aircraft():
    assert all(wpml_supported(name) for name in DJI_ENUMS)
    assert not wpml_supported("gopro-hero3-black-12mp")  # the thesis' camera, on a Phantom 2
    assert not wpml_supported("dji-phantom-4-rtk")  # flies with DJI GS RTK, not Pilot 2
    assert not wpml_supported("parrot-anafi")


def test_wpml_refuses_an_aircraft_it_cannot_fly(demo, tmp_path):
    with pytest.raises(MissionError) as info:
        write_wpml(demo, MissionSpec(), tmp_path)
    message = str(info.value)
    assert_one_sentence(message)
    assert "gopro-hero3-black-12mp" in message and "dji-mavic-3-enterprise" in message
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("frame", ["amsl", "terrain"])
def test_wpml_refuses_frames_other_than_relative(frame, demo, tmp_path):
    with pytest.raises(MissionError) as info:
        write_wpml(on_camera(demo, "dji-mavic-3-enterprise"), MissionSpec(frame=frame), tmp_path)
    assert_one_sentence(str(info.value))
    assert "mission.frame = 'relative'" in str(info.value)


# --- Gimbal limits, for every DJI writer --------------------------------------------------------


@pytest.mark.parametrize("writer", [write_wpml, write_litchi, write_awm])
def test_dji_writers_refuse_a_pitch_outside_the_gimbal_limits(writer, demo, tmp_path):
    # The demo's photos look straight down; a gimbal that stops at -60 deg cannot.
    mission = dataclasses.replace(on_camera(demo, "dji-mavic-3-enterprise"), gimbal_pitch_min_deg=-60.0)
    with pytest.raises(MissionError) as info:
        writer(mission, MissionSpec(), tmp_path)
    assert_one_sentence(str(info.value))
    assert "-90.0 deg" in str(info.value) and "-60 to 35 deg" in str(info.value)


# --- Litchi CSV ---------------------------------------------------------------------------------


def read_litchi(path: Path):
    with open(path, newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    assert rows[0] == LITCHI_HEADER and len(rows[0]) == 46
    assert all(len(row) == 46 for row in rows[1:])
    return [dict(zip(rows[0], row)) for row in rows[1:]]


def actions_of(row: dict) -> list[tuple[int, float]]:
    return [(int(row[f"actiontype{k}"]), float(row[f"actionparam{k}"])) for k in range(1, 16)]


@pytest.mark.parametrize("frame, mode, field", [("relative", 0, "alt_rel_m"), ("terrain", 1, "alt_agl_m")])
def test_litchi_rows_round_trip_with_the_frames_altitude_mode(frame, mode, field, demo, tmp_path):
    mission = with_corners(demo)
    paths = write_litchi(mission, MissionSpec(frame=frame), tmp_path)
    assert [p.name for p in paths] == [f"demo-mill-sortie{k:02d}.csv" for k in (1, 2, 3, 4)]
    for sortie, path in zip(mission.sorties, paths):
        rows = read_litchi(path)
        assert len(rows) == len(sortie.items)
        yaw, pitch = sortie.photos[0].yaw_deg, sortie.photos[0].pitch_deg
        for row, item in zip(rows, sortie.items):
            assert abs(float(row["latitude"]) - item.lat) < POS_TOL_DEG
            assert abs(float(row["longitude"]) - item.lon) < POS_TOL_DEG
            assert abs(float(row["altitude(m)"]) - getattr(item, field)) < ALT_TOL_M
            assert int(row["altitudemode"]) == mode
            assert float(row["curvesize(m)"]) == 0.0  # stop at every waypoint, so actions run
            assert int(row["gimbalmode"]) == 2
            assert float(row["speed(m/s)"]) == pytest.approx(mission.speed_mps)
            assert float(row["photo_timeinterval"]) == -1 and float(row["photo_distinterval"]) == -1
            if item.is_photo:
                yaw, pitch = item.yaw_deg, item.pitch_deg
            # Corners keep the pose of the photo before them (the first photo's, before any).
            assert near_deg(float(row["heading(deg)"]), yaw)
            assert 0.0 <= float(row["heading(deg)"]) < 360.0
            assert float(row["gimbalpitchangle"]) == pytest.approx(pitch, abs=1e-3)


def test_litchi_photo_actions_are_rotate_tilt_stay_photo(demo, tmp_path):
    mission = with_corners(demo)
    paths = write_litchi(mission, MissionSpec(), tmp_path)
    for sortie, path in zip(mission.sorties, paths):
        for row, item in zip(read_litchi(path), sortie.items):
            actions = actions_of(row)
            if not item.is_photo:
                assert actions == [(-1, 0.0)] * 15
                continue
            (rotate, heading), (tilt, pitch), (stay, ms), (photo, _), *rest = actions
            assert (rotate, tilt, stay, photo) == (4, 5, 0, 1)
            assert near_deg(heading, item.yaw_deg)
            assert pitch == pytest.approx(item.pitch_deg, abs=1e-3)
            assert ms == pytest.approx(1000.0 * (item.turn_s + item.hold_s), abs=1.0)
            assert rest == [(-1, 0.0)] * 11


def test_litchi_refuses_sea_level_altitudes(demo, tmp_path):
    with pytest.raises(MissionError) as info:
        write_litchi(demo, MissionSpec(frame="amsl"), tmp_path)
    assert_one_sentence(str(info.value))
    assert "'amsl'" in str(info.value)


def test_litchi_refuses_more_than_99_waypoints(demo, tmp_path):
    first = demo.sorties[0]
    items = tuple(first.items[k % len(first.items)] for k in range(100))
    mission = dataclasses.replace(demo, sorties=(dataclasses.replace(first, items=items),))
    with pytest.raises(MissionError) as info:
        write_litchi(mission, MissionSpec(), tmp_path)
    assert_one_sentence(str(info.value))
    assert "100 waypoints" in str(info.value) and "99" in str(info.value)
    # 99 is still fine.
    mission = dataclasses.replace(demo, sorties=(dataclasses.replace(first, items=items[:99]),))
    assert len(read_litchi(write_litchi(mission, MissionSpec(), tmp_path)[0])) == 99


# --- DJI Ground Station .awm ------------------------------------------------------------------

AWM_FIELDS = [
    "Latitude",
    "Longitude",
    "Altitude",
    "Speed",
    "TimeLimit",
    "YawDegree",
    "HoldTime",
    "StartDelay",
    "Period",
    "RepeatTime",
    "RepeatDistance",
    "TurnMode",
]


def read_awm(path: Path):
    root = etree.parse(str(path)).getroot()
    assert root.tag == "Mission"
    assert set(root.attrib) == {"MissionTimeLmt", "IsPatrol", "StartWayPointIndex", "VerticalSpeedLimit"}
    waypoints = root.findall("WayPoint")
    assert [int(w.get("id")) for w in waypoints] == list(range(len(waypoints)))
    for w in waypoints:
        assert [child.tag for child in w] == AWM_FIELDS
    return root, [{child.tag: child.text for child in w} for w in waypoints]


def test_awm_cuts_each_sortie_into_batches_of_batch_size(demo, tmp_path):
    mission = with_corners(demo)
    paths = write_awm(mission, MissionSpec(batch_size=3), tmp_path)
    for sortie in mission.sorties:
        stem = f"demo-mill-sortie{sortie.index:02d}"
        mine = sorted(p for p in paths if p.name.startswith(stem))
        n_batches = math.ceil(len(sortie.items) / 3)
        assert [p.name for p in mine] == [f"{stem}-batch{b:02d}.awm" for b in range(1, n_batches + 1)]
        waypoints = []
        for path in mine:
            root, batch = read_awm(path)
            assert len(batch) <= 3
            assert root.get("StartWayPointIndex") == "0"
            assert float(root.get("VerticalSpeedLimit")) == min(mission.climb_mps, mission.descent_mps)
            waypoints += batch
        assert len(waypoints) == len(sortie.items)
        for wp, item in zip(waypoints, sortie.items):
            assert abs(float(wp["Latitude"]) - item.lat) < POS_TOL_DEG
            assert abs(float(wp["Longitude"]) - item.lon) < POS_TOL_DEG
            assert abs(float(wp["Altitude"]) - item.alt_rel_m) < ALT_TOL_M
            assert float(wp["Speed"]) == mission.speed_mps
            assert wp["TurnMode"] == "StopAndTurn"
            assert int(wp["TimeLimit"]) >= 120
            if item.is_photo:
                assert int(wp["YawDegree"]) == round(item.yaw_deg) % 360
                assert item.turn_s + item.hold_s <= int(wp["HoldTime"]) < item.turn_s + item.hold_s + 1
            else:
                assert (wp["YawDegree"], wp["HoldTime"]) == ("360", "0")


def test_awm_default_batches_hold_the_thesis_15_waypoints(demo, tmp_path):
    paths = write_awm(demo, MissionSpec(), tmp_path)
    assert [p.name for p in paths] == [f"demo-mill-sortie{k:02d}-batch01.awm" for k in (1, 2, 3, 4)]
    _, batch = read_awm(paths[0])
    assert len(batch) == len(demo.sorties[0].items)


@pytest.mark.parametrize("frame", ["amsl", "terrain"])
def test_awm_refuses_frames_other_than_relative(frame, demo, tmp_path):
    with pytest.raises(MissionError) as info:
        write_awm(demo, MissionSpec(frame=frame), tmp_path)
    assert_one_sentence(str(info.value))


def test_awm_refuses_photos_at_more_than_one_pitch(demo, tmp_path):
    with pytest.raises(MissionError) as info:
        write_awm(mixed_pitch(demo), MissionSpec(), tmp_path)
    assert_one_sentence(str(info.value))
    assert "-90.0 to -45.0 deg" in str(info.value)


# --- KML ----------------------------------------------------------------------------------------


def kml_coords(element) -> list[tuple[float, ...]]:
    text = element.find(".//k:coordinates", NS).text
    return [tuple(float(v) for v in p.split(",")) for p in text.split()]


def folder(parent, name: str):
    found = [f for f in parent.findall("k:Folder", NS) if f.findtext("k:name", namespaces=NS) == name]
    assert len(found) == 1, name
    return found[0]


def test_kml_has_the_route_photos_footprints_and_site_of_every_sortie(demo, tmp_path):
    mission = with_corners(demo)
    (path,) = write_kml(mission, MissionSpec(), tmp_path)
    assert path.name == "demo-mill.kml"
    doc = etree.parse(str(path)).getroot().find("k:Document", NS)

    site = folder(doc, "Site")
    for name, ring in (("AOI", mission.aoi), ("Fence", mission.fence)):
        (mark,) = [m for m in site.findall("k:Placemark", NS) if m.findtext("k:name", namespaces=NS) == name]
        assert mark.findtext("k:Polygon/k:altitudeMode", namespaces=NS) == "clampToGround"
        assert shapely.Polygon(kml_coords(mark)).equals_exact(shapely.Polygon(ring), POS_TOL_DEG)

    for sortie in mission.sorties:
        sortie_folder = folder(doc, f"Sortie {sortie.index}")
        route = sortie_folder.find("k:Placemark/k:LineString", NS)
        assert route.findtext("k:altitudeMode", namespaces=NS) == "absolute"
        points = kml_coords(route)
        take_off = mission.home_ground_amsl_m + mission.takeoff_rel_m
        home = (mission.home_lon, mission.home_lat)
        expected = (
            [(*home, mission.home_ground_amsl_m), (*home, take_off)]
            + [(i.lon, i.lat, i.alt_amsl_m) for i in sortie.items]
            + [(*home, take_off), (*home, mission.home_ground_amsl_m)]
        )
        assert len(points) == len(expected)
        for (lon, lat, z), (elon, elat, ez) in zip(points, expected):
            assert abs(lon - elon) < POS_TOL_DEG and abs(lat - elat) < POS_TOL_DEG and abs(z - ez) < ALT_TOL_M

        photos = folder(sortie_folder, "Photos").findall("k:Placemark", NS)
        assert len(photos) == len(sortie.photos)
        for mark, item in zip(photos, sortie.photos):
            data = {d.get("name"): d.findtext("k:value", namespaces=NS) for d in mark.findall(".//k:Data", NS)}
            assert int(data["photo"]) == item.photo
            assert float(data["yaw_deg"]) == pytest.approx(item.yaw_deg)
            assert float(data["pitch_deg"]) == pytest.approx(item.pitch_deg)
            assert float(data["alt_agl_m"]) == pytest.approx(item.alt_agl_m)
            assert "gimbal pitch" in mark.findtext("k:description", namespaces=NS)
            ((lon, lat, z),) = kml_coords(mark)
            assert abs(lon - item.lon) < POS_TOL_DEG and abs(lat - item.lat) < POS_TOL_DEG
            assert abs(z - item.alt_amsl_m) < ALT_TOL_M

        footprints = folder(sortie_folder, "Footprints").findall("k:Placemark", NS)
        assert len(footprints) == len(sortie.photos)
        for mark, item in zip(footprints, sortie.photos):
            assert mark.findtext("k:Polygon/k:altitudeMode", namespaces=NS) == "clampToGround"
            for got, want in zip(kml_coords(mark), mission.footprints[item.photo]):
                assert abs(got[0] - want[0]) < POS_TOL_DEG and abs(got[1] - want[1]) < POS_TOL_DEG

    # No private zones given, no folder for them.
    assert [f for f in doc.findall("k:Folder", NS) if f.findtext("k:name", namespaces=NS) == "Private zones"] == []


def test_kml_lists_private_zones_in_their_own_folder(demo, tmp_path):
    zone = [(-111.8550, 39.9575), (-111.8545, 39.9575), (-111.8545, 39.9579), (-111.8550, 39.9579)]
    (path,) = write_kml(demo, MissionSpec(), tmp_path, private_zones=[zone])
    doc = etree.parse(str(path)).getroot().find("k:Document", NS)
    (mark,) = folder(doc, "Private zones").findall("k:Placemark", NS)
    points = kml_coords(mark)
    assert points[0] == points[-1] and len(points) == 5  # closed by the writer
    assert shapely.Polygon(points).equals_exact(shapely.Polygon(zone), POS_TOL_DEG)


# --- GeoJSON ------------------------------------------------------------------------------------


def positions(coordinates):
    """Every position of a GeoJSON coordinates array, however deeply nested."""
    if coordinates and isinstance(coordinates[0], (int, float)):
        yield coordinates
    else:
        for part in coordinates:
            yield from positions(part)


def test_geojson_is_valid_rfc_7946_with_every_kind_of_feature(demo, tmp_path):
    mission = with_corners(demo)
    zone = [(-111.8550, 39.9575), (-111.8545, 39.9575), (-111.8545, 39.9579), (-111.8550, 39.9579)]
    (path,) = write_geojson(mission, MissionSpec(), tmp_path, private_zones=[zone])
    assert path.name == "demo-mill.geojson"
    collection = json.loads(path.read_text(encoding="utf-8"))
    assert collection["type"] == "FeatureCollection" and "crs" not in collection
    features = collection["features"]
    kinds = [f["properties"]["kind"] for f in features]
    n_photos = sum(len(s.photos) for s in mission.sorties)
    assert {k: kinds.count(k) for k in set(kinds)} == {
        "aoi": 1,
        "fence": 1,
        "private_zone": 1,
        "route": 4,
        "photo": n_photos,
        "footprint": n_photos,
    }

    for feature in features:
        geometry = shape(feature["geometry"])
        assert geometry.is_valid, feature["properties"]
        # Longitude first, latitude second, and no third element: VOAR knows no ellipsoidal height.
        for position in positions(feature["geometry"]["coordinates"]):
            assert len(position) == 2
            lon, lat = position
            assert -112.0 < lon < -111.8 and 39.9 < lat < 40.0
        if feature["geometry"]["type"] == "Polygon":
            assert shapely.Polygon(feature["geometry"]["coordinates"][0]).exterior.is_ccw

    for sortie in mission.sorties:
        (route,) = [f for f in features if f["properties"]["kind"] == "route" and f["properties"]["sortie"] == sortie.index]
        coords = route["geometry"]["coordinates"]
        assert len(coords) == len(sortie.items) + 4 == len(route["properties"]["alt_amsl_m"])
        for (lon, lat), z, item in zip(coords[2:-2], route["properties"]["alt_amsl_m"][2:-2], sortie.items):
            assert abs(lon - item.lon) < POS_TOL_DEG and abs(lat - item.lat) < POS_TOL_DEG
            assert abs(z - item.alt_amsl_m) < ALT_TOL_M
        photos = [f for f in features if f["properties"]["kind"] == "photo" and f["properties"]["sortie"] == sortie.index]
        assert len(photos) == len(sortie.photos)
        for feature, item in zip(photos, sortie.photos):
            lon, lat = feature["geometry"]["coordinates"]
            props = feature["properties"]
            assert abs(lon - item.lon) < POS_TOL_DEG and abs(lat - item.lat) < POS_TOL_DEG
            assert props["photo"] == item.photo
            assert props["yaw_deg"] == pytest.approx(item.yaw_deg) and props["pitch_deg"] == pytest.approx(item.pitch_deg)
            assert abs(props["alt_rel_m"] - item.alt_rel_m) < ALT_TOL_M
            (footprint,) = [f for f in features if f["properties"]["kind"] == "footprint" and f["properties"]["photo"] == item.photo]
            # The same ring, perhaps turned counterclockwise for RFC 7946.
            assert (
                shape(footprint["geometry"])
                .normalize()
                .equals_exact(shapely.Polygon(mission.footprints[item.photo]).normalize(), POS_TOL_DEG)
            )
