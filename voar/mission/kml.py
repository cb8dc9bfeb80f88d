"""The whole mission for a map: one KML for Google Earth and one GeoJSON (RFC 7946).

Both hold the same things: per sortie the route (home's ground, the take-off climb, every
waypoint, the return to home at the take-off height and the landing), the photos with their
pose (heading, gimbal pitch, the three altitudes, planned arrival) and the photos' image
footprints; then the AOI, the inclusion fence, and private zones when the privacy step gives
them (``private_zones``: closed (lon, lat) rings).

Heights.  KML's ``absolute`` altitude mode is height above sea level, so the route and the
photos are written with ``alt_amsl_m`` (the DSM's datum, taken as mean sea level; Google Earth's
own terrain may sit a little above or below it).  Footprints, the AOI, the fence and private
zones lie on the ground (``clampToGround``).  RFC 7946 makes a third coordinate a height above
the WGS84 ellipsoid, which VOAR does not know (no geoid model), so the GeoJSON positions are
(lon, lat) only and the heights are properties: ``alt_amsl_m``, ``alt_rel_m`` and
``alt_agl_m`` for a photo, and per vertex lists for a route.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import shapely
from lxml import etree
from shapely.geometry.polygon import orient

from voar.mission.model import Mission, MissionItem, SortieMission, file_stem

if TYPE_CHECKING:
    from voar.config import MissionSpec

KML_NS = "http://www.opengis.net/kml/2.2"

#: KML colours are aabbggrr.
STYLES = {
    "route": ("ff0000ff", 3.0, None),
    "photo": ("ff00ffff", 1.0, None),
    "footprint": ("ff00ff00", 1.0, "3300ff00"),
    "aoi": ("ffff0000", 2.0, "00000000"),
    "fence": ("ff00a5ff", 2.0, "00000000"),
    "private": ("ffff00ff", 2.0, "66ff00ff"),
}


def write_kml(
    mission: Mission, spec: MissionSpec, out_dir: Path, private_zones: Sequence[Sequence[Sequence[float]]] | None = None
) -> list[Path]:
    """Write ``<name>.kml`` with a folder per sortie, the site and private zones; return its path.

    ``private_zones`` defaults to the mission's own.
    """
    if private_zones is None:
        private_zones = mission.private_zones
    kml = etree.Element(_k("kml"), nsmap={None: KML_NS})
    doc = _sub(kml, "Document")
    _sub(doc, "name", mission.name)
    _sub(doc, "description", _mission_description(mission))
    for name, (line, width, fill) in STYLES.items():
        _style(doc, name, line, width, fill)

    site = _folder(doc, "Site")
    _polygon_placemark(site, "AOI", "aoi", mission.aoi)
    _polygon_placemark(site, "Fence", "fence", mission.fence, f"Inclusion fence: the AOI plus {spec.fence_margin_m:g} m.")
    if private_zones:
        zones = _folder(doc, "Private zones")
        for k, ring in enumerate(private_zones, start=1):
            _polygon_placemark(zones, f"Private zone {k}", "private", ring)

    for sortie in mission.sorties:
        folder = _folder(doc, f"Sortie {sortie.index}")
        _sub(folder, "description", f"{len(sortie.photos)} photos, {sortie.distance_m:.0f} m, {sortie.time_s:.0f} s.")
        _route_placemark(folder, mission, sortie)
        photos = _folder(folder, "Photos")
        for item in sortie.photos:
            _photo_placemark(photos, item)
        footprints = _folder(folder, "Footprints")
        for item in sortie.photos:
            if item.photo in mission.footprints:
                _polygon_placemark(footprints, f"Footprint {item.photo}", "footprint", mission.footprints[item.photo])

    path = Path(out_dir) / f"{file_stem(mission)}.kml"
    path.write_bytes(etree.tostring(kml, xml_declaration=True, encoding="UTF-8", pretty_print=True))
    return [path]


def write_geojson(
    mission: Mission, spec: MissionSpec, out_dir: Path, private_zones: Sequence[Sequence[Sequence[float]]] | None = None
) -> list[Path]:
    """Write ``<name>.geojson``, a FeatureCollection in WGS84 lon/lat; return its path.

    Every feature has ``kind`` (``route``, ``photo``, ``footprint``, ``aoi``, ``fence`` or
    ``private_zone``); sortie features also ``sortie``, photo and footprint features ``photo``.
    ``private_zones`` defaults to the mission's own.
    """
    if private_zones is None:
        private_zones = mission.private_zones
    features = [
        _feature(_polygon(mission.aoi), kind="aoi", name="AOI"),
        _feature(_polygon(mission.fence), kind="fence", name="Fence", margin_m=spec.fence_margin_m),
    ]
    for k, ring in enumerate(private_zones, start=1):
        features.append(_feature(_polygon(ring), kind="private_zone", name=f"Private zone {k}"))
    for sortie in mission.sorties:
        lonlat, alt_amsl, alt_rel = _route(mission, sortie)
        features.append(
            _feature(
                {"type": "LineString", "coordinates": [list(p) for p in lonlat]},
                kind="route",
                sortie=sortie.index,
                distance_m=sortie.distance_m,
                time_s=sortie.time_s,
                alt_amsl_m=alt_amsl,
                alt_rel_m=alt_rel,
            )
        )
        for item in sortie.photos:
            features.append(
                _feature(
                    {"type": "Point", "coordinates": [item.lon, item.lat]},
                    kind="photo",
                    sortie=sortie.index,
                    **_pose(item),
                )
            )
            if item.photo in mission.footprints:
                features.append(
                    _feature(
                        _polygon(mission.footprints[item.photo]),
                        kind="footprint",
                        sortie=sortie.index,
                        photo=item.photo,
                    )
                )
    collection = {
        "type": "FeatureCollection",
        "name": mission.name,
        "run_id": mission.run_id,
        "vertical_datum": mission.vertical_datum,
        "features": features,
    }
    path = Path(out_dir) / f"{file_stem(mission)}.geojson"
    path.write_text(json.dumps(collection, indent=1, allow_nan=False), encoding="utf-8")
    return [path]


# --- Shared content -------------------------------------------------------------------------------


def _route(mission: Mission, sortie: SortieMission) -> tuple[list[tuple[float, float]], list[float], list[float]]:
    """(lon, lat) points and their heights above sea level and above home: ground to ground."""
    take_off = mission.home_ground_amsl_m + mission.takeoff_rel_m
    home = (mission.home_lon, mission.home_lat)
    lonlat = [home, home] + [(item.lon, item.lat) for item in sortie.items] + [home, home]
    alt_amsl = [mission.home_ground_amsl_m, take_off] + [item.alt_amsl_m for item in sortie.items] + [take_off, mission.home_ground_amsl_m]
    alt_rel = [a - mission.home_ground_amsl_m for a in alt_amsl]
    return lonlat, alt_amsl, alt_rel


def _pose(item: MissionItem) -> dict[str, float]:
    return {
        "photo": item.photo,
        "yaw_deg": item.yaw_deg,
        "pitch_deg": item.pitch_deg,
        "alt_amsl_m": item.alt_amsl_m,
        "alt_rel_m": item.alt_rel_m,
        "alt_agl_m": item.alt_agl_m,
        "arrival_s": item.arrival_s,
        "turn_s": item.turn_s,
        "hold_s": item.hold_s,
    }


def _mission_description(mission: Mission) -> str:
    return (
        f"VOAR run {mission.run_id}: {sum(len(s.photos) for s in mission.sorties)} photos in "
        f"{len(mission.sorties)} sorties, camera {mission.camera} on {mission.drone or 'no aircraft'}. "
        f"Heights above {mission.vertical_datum}."
    )


# --- KML ------------------------------------------------------------------------------------------


def _k(tag: str) -> str:
    return f"{{{KML_NS}}}{tag}"


def _sub(parent: etree._Element, tag: str, text: object = None) -> etree._Element:
    element = etree.SubElement(parent, _k(tag))
    if text is not None:
        element.text = str(text)
    return element


def _folder(parent: etree._Element, name: str) -> etree._Element:
    folder = _sub(parent, "Folder")
    _sub(folder, "name", name)
    return folder


def _style(doc: etree._Element, name: str, line: str, width: float, fill: str | None) -> None:
    # KML 2.2 orders a style's parts: IconStyle, LabelStyle, LineStyle, PolyStyle.
    style = _sub(doc, "Style")
    style.set("id", name)
    if name == "photo":
        _sub(_sub(style, "IconStyle"), "color", line)
        return
    line_style = _sub(style, "LineStyle")
    _sub(line_style, "color", line)
    _sub(line_style, "width", f"{width:g}")
    if fill is not None:
        _sub(_sub(style, "PolyStyle"), "color", fill)


def _coords(points: Sequence[Sequence[float]]) -> str:
    # Nine decimals of a degree are about 0.1 mm; heights to the millimetre.
    return " ".join(f"{p[0]:.9f},{p[1]:.9f}" + (f",{p[2]:.3f}" if len(p) > 2 else "") for p in points)


def _route_placemark(folder: etree._Element, mission: Mission, sortie: SortieMission) -> None:
    lonlat, alt_amsl, _ = _route(mission, sortie)
    placemark = _sub(folder, "Placemark")
    _sub(placemark, "name", f"Route {sortie.index}")
    _sub(placemark, "styleUrl", "#route")
    line = _sub(placemark, "LineString")
    _sub(line, "altitudeMode", "absolute")
    _sub(line, "coordinates", _coords([(lon, lat, z) for (lon, lat), z in zip(lonlat, alt_amsl)]))


def _photo_placemark(folder: etree._Element, item: MissionItem) -> None:
    pose = _pose(item)
    placemark = _sub(folder, "Placemark")
    _sub(placemark, "name", f"Photo {item.photo}")
    _sub(
        placemark,
        "description",
        (
            f"Heading {item.yaw_deg:.1f} deg, gimbal pitch {item.pitch_deg:.1f} deg; "
            f"{item.alt_amsl_m:.2f} m above sea level, {item.alt_rel_m:.2f} m above home, "
            f"{item.alt_agl_m:.2f} m above the ground; arrival {item.arrival_s:.1f} s after take-off, "
            f"hold {item.turn_s + item.hold_s:.1f} s."
        ),
    )
    _sub(placemark, "styleUrl", "#photo")
    data = _sub(placemark, "ExtendedData")
    for name, value in pose.items():
        entry = _sub(data, "Data")
        entry.set("name", name)
        _sub(entry, "value", repr(value) if isinstance(value, float) else value)
    point = _sub(placemark, "Point")
    _sub(point, "altitudeMode", "absolute")
    _sub(point, "coordinates", _coords([(item.lon, item.lat, item.alt_amsl_m)]))


def _polygon_placemark(
    folder: etree._Element, name: str, style: str, ring: Sequence[Sequence[float]], description: str | None = None
) -> None:
    placemark = _sub(folder, "Placemark")
    _sub(placemark, "name", name)
    if description:
        _sub(placemark, "description", description)
    _sub(placemark, "styleUrl", f"#{style}")
    polygon = _sub(placemark, "Polygon")
    _sub(polygon, "altitudeMode", "clampToGround")
    boundary = _sub(_sub(polygon, "outerBoundaryIs"), "LinearRing")
    _sub(boundary, "coordinates", _coords(_closed(ring)))


# --- GeoJSON --------------------------------------------------------------------------------------


def _feature(geometry: dict, **properties: object) -> dict:
    clean = {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in properties.items()}
    return {"type": "Feature", "geometry": geometry, "properties": clean}


def _polygon(ring: Sequence[Sequence[float]]) -> dict:
    """A GeoJSON Polygon, exterior ring counterclockwise as RFC 7946 asks."""
    polygon = orient(shapely.Polygon(_closed(ring)), sign=1.0)
    return {"type": "Polygon", "coordinates": [[list(p) for p in polygon.exterior.coords]]}


def _closed(ring: Sequence[Sequence[float]]) -> list[tuple[float, ...]]:
    points = [tuple(float(v) for v in p) for p in ring]
    if points and points[0] != points[-1]:
        points.append(points[0])
    return points
