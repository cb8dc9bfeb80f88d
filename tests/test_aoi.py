"""Tests for voar.site.aoi: real files written to disk and parsed back."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np
import pyogrio.raw
import pyproj
import pytest
import shapely
from shapely.geometry import MultiPolygon, Point, Polygon

from voar.errors import SiteError, SiteFileError
from voar.site.aoi import Aoi, aoi_from_geojson, aoi_from_kml, load_aoi, validate_polygon

KML22 = "http://www.opengis.net/kml/2.2"
SAMPLE_DIRS = [Path(__file__).parent / "data", Path("/work/shared/data")]

# A 0.01 x 0.01 degree square near Amsterdam with a 0.004 x 0.004 hole, and a second square.
OUTER = [(4.90, 52.30), (4.91, 52.30), (4.91, 52.31), (4.90, 52.31), (4.90, 52.30)]
INNER = [(4.903, 52.303), (4.903, 52.307), (4.907, 52.307), (4.907, 52.303), (4.903, 52.303)]
SECOND = [(4.92, 52.30), (4.925, 52.30), (4.925, 52.305), (4.92, 52.305), (4.92, 52.30)]


def sample(name: str) -> Path:
    for folder in SAMPLE_DIRS:
        if (folder / name).is_file():
            return folder / name
    raise AssertionError(f"sample AOI {name} not found in {SAMPLE_DIRS}")


def coords(points, alt: float | None = 12.5) -> str:
    if alt is None:
        return " ".join(f"{x!r},{y!r}" for x, y in points)
    return " ".join(f"{x!r},{y!r},{alt!r}" for x, y in points)


def polygon_kml(outer, inners=()) -> str:
    holes = "".join(f"<innerBoundaryIs><LinearRing><coordinates>{coords(r)}</coordinates></LinearRing></innerBoundaryIs>" for r in inners)
    return (
        f"<Polygon><outerBoundaryIs><LinearRing><coordinates>{coords(outer)}</coordinates></LinearRing></outerBoundaryIs>{holes}</Polygon>"
    )


def placemark(name: str | None, geometry: str) -> str:
    label = f"<name>{name}</name>" if name is not None else ""
    return f"<Placemark>{label}{geometry}</Placemark>"


def kml_doc(body: str, ns: str | None = KML22, extra_ns: str = "") -> str:
    xmlns = f' xmlns="{ns}"' if ns else ""
    head = '<?xml version="1.0" encoding="UTF-8"?>\n'
    return f"{head}<kml{xmlns}{extra_ns}><Document>{body}</Document></kml>\n"


def write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


def geojson_polygon(*rings) -> dict:
    return {"type": "Polygon", "coordinates": [[list(p) for p in r] for r in rings]}


def feature(name: str | None, geometry: dict | None) -> dict:
    props = {"name": name} if name is not None else {}
    return {"type": "Feature", "properties": props, "geometry": geometry}


def assert_one_sentence(message: str) -> None:
    assert "\n" not in message
    assert message.endswith(".")
    assert ": " in message, "a message says what is wrong, then ': ' and how to fix it"
    assert message[0].isupper()


def raises(exc_type, fragment: str, func, *args, **kwargs) -> str:
    with pytest.raises(exc_type) as info:
        func(*args, **kwargs)
    message = str(info.value)
    assert fragment in message
    assert_one_sentence(message)
    return message


# --------------------------------------------------------------------------------------------
# Shared samples


@pytest.mark.parametrize("site", ["amsterdam", "minnesota"])
def test_shared_sample_kml_and_geojson_agree(site):
    from_kml = load_aoi(sample(f"aoi_{site}.kml"))
    from_geojson = load_aoi(sample(f"aoi_{site}.geojson"))
    for aoi in (from_kml, from_geojson):
        assert isinstance(aoi, Aoi)
        assert isinstance(aoi.polygon, Polygon)
        assert aoi.polygon.is_valid and aoi.polygon.area > 0
        assert not aoi.polygon.has_z
    assert abs(from_kml.polygon.area - from_geojson.polygon.area) < 1e-9
    assert from_kml.polygon.symmetric_difference(from_geojson.polygon).area < 1e-12
    assert from_kml.name == from_geojson.name
    assert "placemark" in from_kml.note and "feature" in from_geojson.note


def test_shared_samples_are_where_their_rasters_are():
    ams = load_aoi(sample("aoi_amsterdam.kml")).polygon.centroid
    mn = load_aoi(sample("aoi_minnesota.geojson")).polygon.centroid
    assert 4.8 < ams.x < 4.9 and 52.3 < ams.y < 52.4
    assert -94.0 < mn.x < -93.9 and 46.5 < mn.y < 46.51


# --------------------------------------------------------------------------------------------
# KML


def test_multigeometry_with_inner_boundary_round_trips(tmp_path):
    body = placemark(
        "Farm",
        f"<MultiGeometry>{polygon_kml(OUTER, [INNER])}{polygon_kml(SECOND)}</MultiGeometry>",
    )
    aoi = load_aoi(write(tmp_path / "farm.kml", kml_doc(body)))
    expected = Polygon(OUTER).area - Polygon(INNER).area + Polygon(SECOND).area
    assert aoi.polygon.area == pytest.approx(expected, rel=1e-9)
    assert isinstance(aoi.polygon, MultiPolygon)
    with_hole = max(aoi.polygon.geoms, key=lambda g: g.area)
    assert len(with_hole.interiors) == 1
    assert not aoi.polygon.contains(Point(4.905, 52.305))  # inside the hole
    assert aoi.polygon.contains(Point(4.901, 52.301))
    assert not aoi.polygon.has_z  # the altitudes written above are dropped
    assert aoi.name == "Farm"
    assert aoi.source == str(tmp_path / "farm.kml")


def test_exterior_is_counter_clockwise_whatever_the_file_says(tmp_path):
    body = placemark("cw", polygon_kml(OUTER[::-1]))
    aoi = load_aoi(write(tmp_path / "cw.kml", kml_doc(body)))
    assert aoi.polygon.exterior.is_ccw


@pytest.fixture()
def three_placemarks(tmp_path) -> Path:
    a = [(4.90, 52.30), (4.901, 52.30), (4.901, 52.301), (4.90, 52.301), (4.90, 52.30)]
    b = [(x + 0.01, y) for x, y in a]
    c = [(x + 0.02, y) for x, y in a]
    body = (
        placemark("A", polygon_kml(a))
        + "<Folder><name>outer</name><Folder>"
        + placemark("North field", polygon_kml(b))
        + "</Folder></Folder>"
        + placemark("C", polygon_kml(c))
        + placemark("Home", "<Point><coordinates>4.9,52.29,0</coordinates></Point>")
    )
    return write(tmp_path / "three.kml", kml_doc(body))


def test_several_placemarks_give_their_union(three_placemarks):
    aoi = load_aoi(three_placemarks)
    assert isinstance(aoi.polygon, MultiPolygon) and len(aoi.polygon.geoms) == 3
    assert aoi.polygon.area == pytest.approx(3 * 1e-6, rel=1e-6)
    assert aoi.note.startswith("union of 3 placemarks: 'A', 'North field', 'C'")
    assert "ignored 1 placemark without a polygon" in aoi.note
    assert aoi.name == "three"


def test_placemark_chosen_by_name(three_placemarks):
    aoi = load_aoi(three_placemarks, name="North field")
    assert isinstance(aoi.polygon, Polygon)
    assert aoi.polygon.area == pytest.approx(1e-6, rel=1e-6)
    assert aoi.polygon.bounds[0] == pytest.approx(4.91)
    assert aoi.name == "North field"
    assert aoi.note == "placemark 'North field' of 3"
    assert load_aoi(three_placemarks, name="  north FIELD ").polygon.equals(aoi.polygon)


def test_unknown_placemark_name_lists_the_available_ones(three_placemarks):
    message = raises(SiteError, "no placemark named 'South'", load_aoi, three_placemarks, name="South")
    assert "'A', 'North field', 'C'" in message
    assert "Home" not in message  # a pin cannot be an AOI, so it is not offered


def test_choosing_a_placemark_without_polygon_says_so(three_placemarks):
    raises(SiteError, "'Home'", load_aoi, three_placemarks, name="Home")
    raises(SiteError, "1 Point", load_aoi, three_placemarks, name="Home")


@pytest.mark.parametrize(
    ("ns", "extra_ns", "extra"),
    [
        ("http://earth.google.com/kml/2.1", "", ""),
        (None, "", ""),
        (
            KML22,
            ' xmlns:gx="http://www.google.com/kml/ext/2.2"',
            "<gx:balloonVisibility>1</gx:balloonVisibility>",
        ),
    ],
    ids=["kml21", "no-namespace", "gx"],
)
def test_kml_namespaces_do_not_matter(tmp_path, ns, extra_ns, extra):
    geometry = polygon_kml(OUTER)
    if extra:
        gx_mode = "<gx:altitudeMode>relativeToSeaFloor</gx:altitudeMode>"
        geometry = geometry.replace("<Polygon>", f"<Polygon>{gx_mode}")
    body = f"<Placemark><name>P</name>{extra}{geometry}</Placemark>"
    aoi = load_aoi(write(tmp_path / "ns.kml", kml_doc(body, ns=ns, extra_ns=extra_ns)))
    assert aoi.polygon.area == pytest.approx(Polygon(OUTER).area, rel=1e-9)


def test_coordinates_with_spaces_after_commas_and_newlines():
    text = "\n".join(f"  {x}, {y}, 0" for x, y in OUTER)
    kml = kml_doc(
        placemark(
            "hand", f"<Polygon><outerBoundaryIs><LinearRing><coordinates>{text}</coordinates></LinearRing></outerBoundaryIs></Polygon>"
        )
    )
    assert aoi_from_kml(kml).polygon.area == pytest.approx(Polygon(OUTER).area, rel=1e-9)


def test_kml_open_ring_is_closed_and_noted(tmp_path):
    aoi = aoi_from_kml(kml_doc(placemark("open", polygon_kml(OUTER[:-1]))))
    assert aoi.polygon.area == pytest.approx(Polygon(OUTER).area, rel=1e-9)
    assert "closed 1 open ring" in aoi.note
    assert aoi.source == "inline" and aoi.name == "open"


def test_kml_ring_with_tiny_gap_is_snapped_silently():
    nearly = [*OUTER[:-1], (OUTER[0][0] + 2e-7, OUTER[0][1] - 2e-7)]
    aoi = aoi_from_kml(kml_doc(placemark("gap", polygon_kml(nearly))))
    assert "closed" not in aoi.note
    assert aoi.polygon.area == pytest.approx(Polygon(OUTER).area, rel=1e-9)
    assert tuple(aoi.polygon.exterior.coords[0]) in {tuple(p) for p in OUTER}


def test_kml_as_str_with_encoding_declaration():
    text = kml_doc(placemark("Zürich", polygon_kml(OUTER))).replace("UTF-8", "ISO-8859-1")
    assert aoi_from_kml(text).name == "Zürich"


def test_kmz_holding_doc_kml(tmp_path):
    path = tmp_path / "site.kmz"
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("files/readme.txt", "not KML")
        zf.writestr("doc.kml", kml_doc(placemark("Zipped", polygon_kml(OUTER, [INNER]))))
    aoi = load_aoi(path)
    assert aoi.name == "Zipped"
    assert aoi.polygon.area == pytest.approx(Polygon(OUTER).area - Polygon(INNER).area, rel=1e-9)


def test_kmz_without_kml_inside(tmp_path):
    path = tmp_path / "empty.kmz"
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("image.png", b"\x89PNG")
    raises(SiteError, "no .kml file inside", load_aoi, path)


def test_kmz_that_is_not_a_zip(tmp_path):
    path = tmp_path / "broken.kmz"
    path.write_bytes(b"PK\x03\x04 truncated")
    raises(SiteError, "not a readable KMZ", load_aoi, path)


# --------------------------------------------------------------------------------------------
# GeoJSON


def test_geojson_bare_geometry(tmp_path):
    path = tmp_path / "bare.geojson"
    path.write_text(json.dumps(geojson_polygon(OUTER, INNER)))
    aoi = load_aoi(path)
    assert aoi.polygon.area == pytest.approx(Polygon(OUTER).area - Polygon(INNER).area, rel=1e-9)
    assert aoi.name == "bare"
    assert aoi.note == "the Polygon"


def test_geojson_feature_with_altitudes(tmp_path):
    ring = [[x, y, 3.0] for x, y in OUTER]
    obj = feature("Plot 7", {"type": "Polygon", "coordinates": [ring]})
    path = tmp_path / "feature.json"
    path.write_text(json.dumps(obj))
    aoi = load_aoi(path)
    assert aoi.name == "Plot 7" and not aoi.polygon.has_z
    assert aoi.note == "the only feature 'Plot 7'"


def test_geojson_feature_collection_union_and_choice(tmp_path):
    obj = {
        "type": "FeatureCollection",
        "features": [
            feature("main", geojson_polygon(OUTER)),
            feature("annex", {"type": "MultiPolygon", "coordinates": [[[list(p) for p in SECOND]]]}),
            feature("launch", {"type": "Point", "coordinates": [4.9, 52.29]}),
        ],
    }
    path = tmp_path / "fc.geojson"
    path.write_text(json.dumps(obj))
    union = load_aoi(path)
    assert union.polygon.area == pytest.approx(Polygon(OUTER).area + Polygon(SECOND).area, rel=1e-9)
    assert "union of 2 features: 'main', 'annex'" in union.note
    annex = load_aoi(path, name="annex")
    assert annex.polygon.area == pytest.approx(Polygon(SECOND).area, rel=1e-9)
    assert annex.note == "feature 'annex' of 2"
    message = raises(SiteError, "no feature named 'barn'", load_aoi, path, name="barn")
    assert "'main', 'annex'" in message


def test_geojson_geometry_collection_and_overlapping_parts():
    shifted = [(x + 0.005, y) for x, y in OUTER]
    obj = {
        "type": "GeometryCollection",
        "geometries": [geojson_polygon(OUTER), geojson_polygon(shifted)],
    }
    aoi = aoi_from_geojson(obj)
    assert isinstance(aoi.polygon, Polygon)
    assert aoi.polygon.area == pytest.approx(0.015 * 0.01, rel=1e-9)


def test_geojson_open_ring_is_closed_and_noted():
    aoi = aoi_from_geojson(geojson_polygon(OUTER[:-1]))
    assert aoi.polygon.area == pytest.approx(Polygon(OUTER).area, rel=1e-9)
    assert "closed 1 open ring" in aoi.note


def test_every_open_ring_is_counted_and_a_tiny_gap_is_not():
    nearly = [*SECOND[:-1], (SECOND[0][0] + 2e-7, SECOND[0][1])]
    rings = [[[list(p) for p in OUTER[:-1]], [list(p) for p in INNER[:-1]]], [[list(p) for p in nearly]]]
    aoi = aoi_from_geojson({"type": "MultiPolygon", "coordinates": rings})
    assert "closed 2 open rings (last point joined to the first)" in aoi.note
    assert aoi.polygon.area == pytest.approx(Polygon(OUTER, [INNER]).area + Polygon(SECOND).area, rel=1e-9)


def test_geojson_legacy_crs_is_transformed_with_pyproj(tmp_path):
    reference = load_aoi(sample("aoi_amsterdam.geojson")).polygon
    to_rd = pyproj.Transformer.from_crs("OGC:CRS84", "EPSG:28992", always_xy=True)
    ring = [list(to_rd.transform(x, y)) for x, y in reference.exterior.coords]
    obj = {
        "type": "FeatureCollection",
        "crs": {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::28992"}},
        "features": [feature("rd", {"type": "Polygon", "coordinates": [ring]})],
    }
    path = tmp_path / "rd.geojson"
    path.write_text(json.dumps(obj))
    aoi = load_aoi(path)
    assert "transformed from urn:ogc:def:crs:EPSG::28992" in aoi.note
    # pyproj's round trip through RD New moves vertices by a few 1e-9 degrees.
    assert shapely.hausdorff_distance(aoi.polygon, reference) < 1e-7


@pytest.mark.parametrize("crs_name", ["urn:ogc:def:crs:OGC:1.3:CRS84", "EPSG:4326"])
def test_geojson_wgs84_crs_names_are_accepted_as_lon_lat(crs_name):
    obj = dict(geojson_polygon(OUTER), crs={"type": "name", "properties": {"name": crs_name}})
    aoi = aoi_from_geojson(obj)
    assert aoi.polygon.area == pytest.approx(Polygon(OUTER).area, rel=1e-9)
    assert "transformed" not in aoi.note


def test_geojson_unknown_crs_is_refused():
    obj = dict(geojson_polygon(OUTER), crs={"type": "name", "properties": {"name": "EPSG:999999"}})
    raises(SiteError, "pyproj does not know", aoi_from_geojson, obj)


def test_name_for_a_bare_geometry_is_refused():
    raises(SiteError, "without feature names", aoi_from_geojson, geojson_polygon(OUTER), name="x")


# --------------------------------------------------------------------------------------------
# Bad inputs


def test_missing_file(tmp_path):
    message = raises(SiteFileError, "does not exist", load_aoi, tmp_path / "nope.kml")
    assert "nope.kml" in message
    with pytest.raises(OSError):
        load_aoi(tmp_path / "nope.geojson")


def test_directory_instead_of_file(tmp_path):
    folder = tmp_path / "dir.kml"
    folder.mkdir()
    raises(SiteFileError, "is a directory", load_aoi, folder)


@pytest.mark.parametrize("suffix", [".kml", ".geojson", ".kmz"])
def test_empty_file(tmp_path, suffix):
    path = write(tmp_path / f"empty{suffix}", "  \n")
    with pytest.raises(SiteError) as info:
        load_aoi(path)
    assert not isinstance(info.value, SiteFileError)  # the file is there; its content is bad
    assert "is empty" in str(info.value)
    assert_one_sentence(str(info.value))


def test_not_xml(tmp_path):
    path = write(tmp_path / "notes.kml", "this is not xml at all")
    raises(SiteError, "is not valid XML", load_aoi, path)


def test_xml_that_is_not_kml(tmp_path):
    path = write(tmp_path / "track.kml", '<gpx version="1.1"><trk/></gpx>')
    raises(SiteError, "not KML (its root element is <gpx>)", load_aoi, path)


def test_not_json(tmp_path):
    path = write(tmp_path / "broken.geojson", '{"type": "Feature", ')
    raises(SiteError, "is not valid JSON", load_aoi, path)


def test_json_that_is_not_geojson(tmp_path):
    path = write(tmp_path / "other.json", '{"hello": "world"}')
    raises(SiteError, "not GeoJSON", load_aoi, path)


def test_kml_with_only_a_point(tmp_path):
    body = placemark("Take-off", "<Point><coordinates>4.9,52.3,0</coordinates></Point>")
    path = write(tmp_path / "pin.kml", kml_doc(body))
    message = raises(SiteError, "has no polygon", load_aoi, path)
    assert "1 Point" in message and "not a path or a pin" in message


def test_kml_with_only_a_closed_path(tmp_path):
    line = f"<LineString><coordinates>{coords(OUTER)}</coordinates></LineString>"
    body = placemark("Fence", line)
    raises(SiteError, "1 LineString", load_aoi, write(tmp_path / "path.kml", kml_doc(body)))


def test_geojson_point(tmp_path):
    path = tmp_path / "point.geojson"
    path.write_text(json.dumps(feature("pin", {"type": "Point", "coordinates": [4.9, 52.3]})))
    message = raises(SiteError, "has no polygon", load_aoi, path)
    assert "1 Point" in message and "Polygon or MultiPolygon" in message


def test_self_intersecting_bowtie(tmp_path):
    bowtie = [(4.90, 52.30), (4.91, 52.31), (4.91, 52.30), (4.90, 52.31), (4.90, 52.30)]
    path = write(tmp_path / "bowtie.kml", kml_doc(placemark("Bowtie", polygon_kml(bowtie))))
    message = raises(SiteError, "Self-intersection", load_aoi, path)
    assert "Placemark 'Bowtie'" in message and "no edges cross" in message


def test_hole_outside_shell():
    far_hole = [(x + 1.0, y) for x, y in INNER]
    raises(SiteError, "Hole lies outside shell", aoi_from_geojson, geojson_polygon(OUTER, far_hole))


def test_two_point_polygon(tmp_path):
    two = [(4.90, 52.30), (4.91, 52.31), (4.90, 52.30)]
    path = write(tmp_path / "two.kml", kml_doc(placemark("Two", polygon_kml(two))))
    raises(SiteError, "only 2 distinct points", load_aoi, path)


def test_collinear_polygon_has_zero_area(tmp_path):
    line = [(4.90, 52.30), (4.905, 52.305), (4.91, 52.31), (4.90, 52.30)]
    path = tmp_path / "line.geojson"
    path.write_text(json.dumps(geojson_polygon(line)))
    raises(SiteError, "zero area", load_aoi, path)


def test_swapped_lat_lon(tmp_path):
    reference = load_aoi(sample("aoi_minnesota.kml")).polygon
    swapped = [(y, x) for x, y in reference.exterior.coords]
    path = write(tmp_path / "swapped.kml", kml_doc(placemark("MN", polygon_kml(swapped))))
    raises(SiteError, "latitude and longitude are probably swapped", load_aoi, path)


def test_projected_metres_without_crs():
    ring = [(120000.0, 487000.0), (120100.0, 487000.0), (120100.0, 487100.0), (120000.0, 487000.0)]
    raises(SiteError, "projected metres", aoi_from_geojson, geojson_polygon(ring))


def test_antimeridian_crossing():
    ring = [(179.9, 10.0), (-179.9, 10.0), (-179.9, 10.1), (179.9, 10.1), (179.9, 10.0)]
    raises(SiteError, "antimeridian", aoi_from_geojson, geojson_polygon(ring))


def test_bad_kml_coordinate(tmp_path):
    ring = "4.9;52.3 4.91,52.3 4.91,52.31 4.9,52.3"
    body = placemark(
        "Bad",
        f"<Polygon><outerBoundaryIs><LinearRing><coordinates>{ring}</coordinates></LinearRing></outerBoundaryIs></Polygon>",
    )
    raises(SiteError, "'4.9;52.3'", load_aoi, write(tmp_path / "bad.kml", kml_doc(body)))


def test_malformed_geojson_position():
    ring = [[4.9, "52.3"], [4.91, 52.3], [4.91, 52.31], [4.9, 52.3]]
    obj = {"type": "Polygon", "coordinates": [ring]}
    raises(SiteError, "malformed", aoi_from_geojson, obj)


def test_unreadable_extension_names_the_formats_that_work(tmp_path):
    path = write(tmp_path / "area.txt", "the north field, roughly\n")
    with pytest.raises(SiteError) as info:
        load_aoi(path)
    assert not isinstance(info.value, SiteFileError)  # the file is there; GDAL knows no format for it
    message = str(info.value)
    assert_one_sentence(message)
    assert "area.txt" in message and "cannot be read by GDAL" in message
    assert "KML" in message and "GeoJSON" in message and "GeoPackage" in message and "Shapefile" in message


# --------------------------------------------------------------------------------------------
# Other vector formats, written with pyogrio itself in RD New (EPSG:28992)


def rd_parcels(path: Path, driver: str, **kwargs) -> Path:
    """Write 'field' (OUTER) and 'yard' (SECOND) as polygons in Dutch RD New metres."""
    to_rd = pyproj.Transformer.from_crs("OGC:CRS84", "EPSG:28992", always_xy=True)
    rings = [[to_rd.transform(x, y) for x, y in ring] for ring in (OUTER, SECOND)]
    geometry = np.array([shapely.to_wkb(Polygon(r)) for r in rings], dtype=object)
    names = [np.array(["field", "yard"], dtype=object)]
    pyogrio.raw.write(
        path,
        geometry=geometry,
        field_data=names,
        fields=["name"],
        crs="EPSG:28992",
        geometry_type="Polygon",
        driver=driver,
        **kwargs,
    )
    return path


@pytest.mark.parametrize(
    ("filename", "driver", "options"),
    [
        ("parcels.gpkg", "GPKG", {}),
        ("parcels.shp", "ESRI Shapefile", {}),
        # FlatGeobuf's spatial index would sort the features along a Hilbert curve.
        ("parcels.fgb", "FlatGeobuf", {"layer_options": {"SPATIAL_INDEX": "NO"}}),
    ],
    ids=["gpkg", "shp", "fgb"],
)
def test_projected_vector_file_is_chosen_from_and_transformed(tmp_path, filename, driver, options):
    path = rd_parcels(tmp_path / filename, driver, **options)
    aoi = load_aoi(path, name="yard")
    assert aoi.name == "yard"
    assert aoi.note.startswith("feature 'yard' of 2")
    assert "transformed from EPSG:28992" in aoi.note
    # pyproj's round trip through RD New moves vertices by a few 1e-9 degrees.
    assert shapely.hausdorff_distance(aoi.polygon, Polygon(SECOND)) < 1e-7
    assert aoi.polygon.exterior.is_ccw  # a Shapefile stores outer rings clockwise
    union = load_aoi(path)
    assert union.note.startswith("union of 2 features: 'field', 'yard'")
    assert union.polygon.area == pytest.approx(Polygon(OUTER).area + Polygon(SECOND).area, rel=1e-6)
    assert union.name == "parcels"


def test_geopackage_reads_only_its_polygon_layers(tmp_path):
    path = rd_parcels(tmp_path / "farm.gpkg", "GPKG", layer="parcels")
    pin = np.array([shapely.to_wkb(Point(121000.0, 487000.0))], dtype=object)
    pyogrio.raw.write(
        path,
        geometry=pin,
        field_data=[np.array(["take-off"], dtype=object)],
        fields=["name"],
        crs="EPSG:28992",
        geometry_type="Point",
        driver="GPKG",
        layer="pins",
    )
    aoi = load_aoi(path)
    assert "read 1 of 2 layers (those with polygons)" in aoi.note
    assert aoi.note.startswith("union of 2 features: 'field', 'yard'")
    message = raises(SiteError, "no feature named 'take-off'", load_aoi, path, name="take-off")
    assert "'field', 'yard'" in message


@pytest.mark.parametrize(("missing", "fragment"), [(".prj", "has no coordinate system"), (".shx", ".shx")])
def test_shapefile_without_its_side_files(tmp_path, missing, fragment):
    path = rd_parcels(tmp_path / "parcels.shp", "ESRI Shapefile")
    path.with_suffix(missing).unlink()
    message = raises(SiteError, fragment, load_aoi, path)
    assert "parcels" in message


def test_vector_file_without_polygons(tmp_path):
    path = tmp_path / "pins.gpkg"
    pins = np.array([shapely.to_wkb(Point(4.9, 52.3)), shapely.to_wkb(Point(4.91, 52.3))], dtype=object)
    pyogrio.raw.write(
        path,
        geometry=pins,
        field_data=[np.array(["a", "b"], dtype=object)],
        fields=["name"],
        crs="EPSG:4326",
        geometry_type="Point",
        driver="GPKG",
    )
    message = raises(SiteError, "has no polygon", load_aoi, path)
    assert "2 Point" in message


# --------------------------------------------------------------------------------------------
# validate_polygon directly


def test_validate_polygon_drops_z_and_orients():
    poly = Polygon([(x, y, 7.0) for x, y in OUTER[::-1]])
    out = validate_polygon(poly, "test")
    assert not out.has_z and out.exterior.is_ccw
    assert out.area == pytest.approx(poly.area)


def test_validate_polygon_merges_a_collection_of_polygons():
    gc = shapely.GeometryCollection([Polygon(OUTER), Polygon(SECOND)])
    out = validate_polygon(gc, "inline")
    assert isinstance(out, MultiPolygon) and len(out.geoms) == 2


@pytest.mark.parametrize(
    ("make", "fragment"),
    [
        (lambda: shapely.LineString(OUTER), "is a LineString, not a polygon"),
        (lambda: Polygon(), "is empty"),
        (lambda: "POLYGON ((0 0, 1 0, 1 1, 0 0))", "not a shapely geometry"),
        (lambda: Polygon([(4.9, 52.3), (4.9 + 1e-7, 52.3), (4.9, 52.3 + 1e-7)]), "square degrees"),
        pytest.param(
            lambda: shapely.from_wkt("POLYGON ((4.9 52.3, NaN 52.3, 4.9 52.4, 4.9 52.3))"),
            "non-finite",
            marks=pytest.mark.filterwarnings("ignore:invalid value:RuntimeWarning"),
        ),
        (lambda: Polygon([(200.0, 10.0), (201.0, 10.0), (201.0, 11.0)]), "outside the WGS84 range"),
        (lambda: shapely.GeometryCollection([Polygon(OUTER), Point(4.9, 52.3)]), "1 Point"),
    ],
    ids=["line", "empty", "wkt-string", "tiny", "nan", "out-of-range", "collection-with-point"],
)
def test_validate_polygon_refuses(make, fragment):
    message = raises(SiteError, fragment, validate_polygon, make(), "my.kml")
    assert "AOI 'my.kml'" in message
