"""Area of interest: read the polygon a mission must cover from KML, KMZ, GeoJSON or any vector file GDAL reads.

Every loader ends in one WGS84 geometry (x = longitude, y = latitude, degrees, 2D): a valid shapely ``Polygon``
or ``MultiPolygon`` with positive area, in an `Aoi` that also records its source and what was chosen (``note``).
What cannot become one raises `~voar.errors.SiteError` (bad content) or `~voar.errors.SiteFileError` (missing or
unreadable file) with one sentence that says what is wrong and how to mend it.

GDAL (through pyogrio) reads the geometries - KML in any namespace with its Folders, MultiGeometry and holes,
GeoJSON, GeoPackage, Shapefile, FlatGeobuf, GML and the rest - and each layer's coordinate system; its own first
sentence is quoted when it fails.  VOAR unzips a KMZ and checks KML with lxml first, so that GDAL's plain KML
driver (the one some pyogrio wheels have instead of LIBKML) reads it too, and so that not XML, not KML and a
coordinate GDAL would misread without a word get messages of their own.  VOAR decides the rest:

Several polygons
    ``name=`` chooses the placemark or feature so named (its ``name`` field in any case, else its ``id``; exact
    match first, then ignoring case and surrounding spaces; namesakes are merged).  Without it the union of all
    polygons is the AOI and ``note`` lists them, in document order for KML although GDAL makes a layer of each
    Folder.  Features without a polygon (a pin, a path) and layers whose type cannot hold one are counted in
    ``note``.  A KML ``LineString`` is a path, never an area, even when its ends meet.
Open rings
    GDAL passes them through.  A last point within 1e-6 degrees (about 10 cm) of the first is snapped to it
    silently (exporter rounding); a ring open by more is closed by joining its last point to its first, and
    ``note`` says so, as that edge may not be what the user drew.
Coordinate systems
    Each layer is transformed to WGS84 with pyproj from the CRS GDAL reports; one without a CRS (a Shapefile
    without its .prj) is refused, not guessed.  VOAR reads a legacy GeoJSON ``crs`` member itself, as GDAL takes
    one it does not know for WGS84: CRS84 and EPSG:4326 are longitude, latitude as written.
Validation (`validate_polygon`)
    Refuses fewer than 3 distinct or only collinear points, areas under 1e-12 square degrees (about 0.01 m2),
    invalid polygons (quoting `shapely.validation.explain_validity`), non-finite coordinates, coordinates outside
    [-180, 180] x [-90, 90] (telling swapped latitude/longitude from projected metres) and spans of over 180
    degrees of longitude (an antimeridian crossing).  It never repairs: a crossing outline has no one right repair.
"""

from __future__ import annotations

import io
import json
import os
import re
import warnings
import zipfile
from collections import Counter
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyogrio
import pyogrio.raw
import pyproj
import shapely
from lxml import etree
from pyogrio.errors import DataLayerError, DataSourceError
from shapely.geometry import MultiPolygon, Polygon
from shapely.validation import explain_validity

from voar.errors import SiteError, SiteFileError

__all__ = ["Aoi", "aoi_from_geojson", "aoi_from_kml", "load_aoi", "validate_polygon"]

#: A ring whose ends are closer than this (degrees, about 10 cm) is snapped shut silently.
CLOSE_GAP_DEG = 1e-6
#: Smallest AOI area accepted (square degrees; about 0.01 m2 at the equator).
MIN_AREA_DEG2 = 1e-12
#: Largest KML member of a KMZ read, in bytes (a guard against zip bombs; real AOIs are kilobytes).
_MAX_KML_BYTES = 64 * 1024 * 1024
#: What is wrong and how to mend it when GDAL cannot read a file (its own reason goes in between).
_UNREADABLE = ("cannot be read by GDAL", "save the area as KML, KMZ, GeoJSON, GeoPackage or a Shapefile (with its .shx, .dbf and .prj)")
_MALFORMED_GEOJSON = ("is malformed", "each position must be [lon, lat] or [lon, lat, alt], so export the area as GeoJSON again")
_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_KML_POSITION = re.compile(rf"{_NUMBER},{_NUMBER}(?:,{_NUMBER})?")  # lon,lat[,alt]
_CRS84 = pyproj.CRS.from_user_input("OGC:CRS84")
_MAX_NAMES_SHOWN = 10


@dataclass(frozen=True)
class Aoi:
    """An area of interest in WGS84."""

    polygon: Polygon | MultiPolygon  # x = longitude, y = latitude, 2D, valid, exterior rings counter-clockwise
    name: str  # the chosen placemark or feature name, else the file stem ("aoi" for inline data)
    source: str  # the path it was read from, or "inline"
    note: str  # what was chosen and repaired, e.g. "placemark 'North field' of 3; closed 1 open ring (...)"


def load_aoi(path: str | os.PathLike, name: str | None = None) -> Aoi:
    """Read an area of interest from a file; ``name`` chooses a placemark or feature, else all are merged.

    ``.kml`` and ``.kmz`` go to `aoi_from_kml`, ``.geojson`` and ``.json`` to `aoi_from_geojson`; any other file
    (``.gpkg``, ``.shp``, ``.fgb``, ``.gml``, a ``.gdb`` folder, ...) to whichever GDAL driver recognises it.
    Raises `SiteFileError` for a missing file or a directory, `SiteError` for content that is empty, malformed,
    in no format GDAL reads or without a usable polygon, or for a name the file does not hold.
    """
    source = os.fspath(path)
    p = Path(source)
    suffix = p.suffix.lower()
    if not p.exists():
        raise SiteFileError(f"AOI file {source!r} does not exist: check the path (relative paths start from '{Path.cwd()}').")
    if p.is_dir() and suffix != ".gdb":  # an Esri File Geodatabase is a folder
        raise SiteFileError(f"AOI path {source!r} is a directory, not a file: give the .kml, .geojson, .gpkg or .shp file inside it.")
    if suffix in (".kml", ".kmz"):
        return aoi_from_kml(_read_bytes(p), source=source, name=name)
    if suffix in (".geojson", ".json"):
        return aoi_from_geojson(_parse_json(_read_bytes(p), _doc_label(source, "GeoJSON")), source=source, name=name)
    doc = _doc_label(source, "")
    candidates, notes = _read_features(source, doc, "feature")
    return _choose(candidates, "feature", doc, source, name, "draw the area as a polygon and export it again", notes)


def aoi_from_kml(data: bytes | str, source: str = "inline", name: str | None = None) -> Aoi:
    """Build an area of interest from KML text or KMZ bytes.

    ``source`` is the path or ``"inline"`` (for messages and `Aoi.source`); ``name`` the placemark to use, else
    the union of all placemarks with a polygon (also in a ``MultiGeometry``, in any Document or Folder).  Raises
    `SiteError` for input that is empty, not XML, not KML or not a readable KMZ, has no polygon or a bad
    coordinate, lacks the placemark named, or whose polygon fails `validate_polygon`.
    """
    if isinstance(data, str):  # decoded already, so its declared encoding no longer holds; undeclared XML is UTF-8
        data = re.sub(r"^\s*<\?xml[^>]*\?>", "", data).encode("utf-8")
    raw = bytes(data)
    kmz = raw.startswith(b"PK")
    doc = _doc_label(source, "KMZ" if kmz else "KML")
    if not raw.strip():
        raise _empty(doc)
    kml, order = _check_kml(_main_kml_of_kmz(raw, doc) if kmz else raw, doc)
    candidates, notes = _read_features(kml, doc, "placemark")
    # GDAL makes a layer of each Folder, but the user thinks of the placemarks in the order they were drawn.
    candidates.sort(key=lambda c: order.get(c.name, len(order)))
    hint = "draw the area as a polygon (not a path or a pin) and export it again"
    return _choose(candidates, "placemark", doc, source, name, hint, notes)


def aoi_from_geojson(obj: dict, source: str = "inline", name: str | None = None) -> Aoi:
    """Build an area of interest from a parsed GeoJSON object (as from `json.load`).

    Accepts a geometry (``Polygon``, ``MultiPolygon``, or a ``GeometryCollection`` of them), a ``Feature`` or a
    ``FeatureCollection``; ``name`` is the ``name`` property (else ``id``) of the feature to use, else all are
    merged.  Raises `SiteError` for what is not GeoJSON, has no polygon, lacks the feature named, names a CRS
    pyproj does not know, has malformed coordinates, or whose polygon fails `validate_polygon`.
    """
    doc = _doc_label(source, "GeoJSON")
    kind = obj.get("type") if isinstance(obj, dict) else None
    if not isinstance(kind, str):
        raise SiteError(
            f"{_cap(doc)} is JSON but not GeoJSON (it is not an object with a 'type' member): "
            "export the area as a GeoJSON Feature, FeatureCollection or Polygon."
        )
    bare = kind not in ("Feature", "FeatureCollection")
    if bare and name and name.strip():
        raise SiteError(
            f"{_cap(doc)} is a bare {kind} without feature names, so the name {name!r} cannot be chosen: "
            "leave the name out or wrap the geometry in a named Feature."
        )
    crs_name = _geojson_crs_name(obj)
    crs = _to_wgs84(crs_name, doc, label=crs_name) if crs_name else None
    candidates, notes = _read_features(json.dumps(obj).encode(), doc, "feature", crs=crs, fail=_MALFORMED_GEOJSON)
    for c in candidates if bare else []:  # GDAL reads a bare geometry as one feature without fields
        c.label, c.kind = f"the {kind}", ""
    hint = "draw the area as a Polygon or MultiPolygon and export it again"
    return _choose(candidates, "geometry" if bare else "feature", doc, source, name, hint, notes)


def validate_polygon(geom: shapely.Geometry, source: str) -> Polygon | MultiPolygon:
    """Check that a WGS84 geometry (x = longitude, y = latitude) can serve as an area of interest.

    ``geom`` is a shapely Polygon, MultiPolygon or GeometryCollection of them; ``source`` says what it is, for
    messages (a path, a placemark, ``"inline"``).  Returns the same area in 2D with exterior rings
    counter-clockwise and holes clockwise, a collection's parts merged.  Raises `SiteError` for what the module
    notes on validation refuse, e.g. a ring that crosses itself or an area below `MIN_AREA_DEG2`.
    """
    return _validate(geom, "the inline AOI" if source == "inline" else f"AOI {source!r}")


# --------------------------------------------------------------------------------------------
# Reading features with GDAL, and the checks before it for the messages it cannot give


@dataclass
class _Candidate:
    """One placemark or feature: its name, its (unvalidated) polygons, its other geometries."""

    name: str | None
    polygons: list[Polygon]
    others: list[str]  # geometry types that are not areas, e.g. ["Point"]
    closed_rings: int  # rings left open in the file and closed here
    kind: str  # "placemark", "feature", or "" when the label says it ("the Polygon")
    label: str = ""  # "'North field'" or "#2 (unnamed)", given by `_choose` unless set before


def _read_features(
    data: str | bytes, doc: str, kind: str, crs: tuple[pyproj.Transformer | None, str] | None = None, fail: tuple[str, str] = _UNREADABLE
) -> tuple[list[_Candidate], list[str]]:
    """The features of the layers in ``data`` (a path or bytes) that may hold polygons, and notes on the reading."""
    # ``crs``, a (transformer, label) pair, overrides the layers' CRS; ``fail`` is what to say if GDAL fails.
    layers = _gdal(pyogrio.list_layers, data, doc, fail)
    spatial = [k for k, (_, geometry_type) in enumerate(layers) if geometry_type is not None]
    wanted = [k for k in spatial if _may_hold_polygons(layers[k][1])] or spatial
    notes = [f"read {len(wanted)} of {len(layers)} layers (those with polygons)"] if len(wanted) < len(layers) else []
    candidates = []
    for k in wanted:
        meta, _, geometry, values = _gdal(pyogrio.raw.read, data, doc, fail, layer=k, force_2d=True)
        transformer, label = crs or _to_wgs84(meta["crs"], doc)
        if transformer is not None and f"transformed from {label} to WGS84 with pyproj" not in notes:
            notes.append(f"transformed from {label} to WGS84 with pyproj")
        for wkb, name in zip(geometry, _feature_names(meta["fields"], values, len(geometry))):
            candidates.append(_Candidate(name, *_shapes(wkb, transformer), kind))
    return candidates, notes


def _gdal(read: Callable[..., Any], data: str | bytes, doc: str, fail: tuple[str, str], **kwargs: Any) -> Any:
    """Call a pyogrio reader, turning GDAL's errors into one-sentence SiteErrors."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", "Non closed ring", RuntimeWarning)  # `_shapes` closes them, the note says so
        try:
            return read(data, **kwargs)
        except (DataSourceError, DataLayerError) as exc:
            reason = re.split(r"\.[;\s]", " ".join(str(exc).split()))[0]  # GDAL's first sentence
            if "not recognized as being in a supported file format" in reason:
                reason = "no GDAL driver recognises it"  # rather than name a temporary /vsimem/ path
            raise SiteError(f"{_cap(doc)} {fail[0]} ({reason}): {fail[1]}.") from exc


def _may_hold_polygons(geometry_type: str) -> bool:
    """Whether a layer of this OGR geometry type can hold areas ("Unknown" and collections can)."""
    t = geometry_type.lower()
    return "polygon" in t or "surface" in t or not any(w in t for w in ("point", "line", "string", "curve"))


def _feature_names(fields: Sequence[str] | np.ndarray, values: Sequence[np.ndarray], count: int) -> list[str | None]:
    """Each feature's name: its first non-blank ``name`` field (spelled so first, then in any case), else ``id``."""
    fields = [str(f) for f in fields]
    columns = sorted(
        (k for k, f in enumerate(fields) if f.casefold() in ("name", "id")),
        key=lambda k: (fields[k].casefold() == "id", fields[k] != "name"),
    )
    rows = [[values[k][row] for k in columns] for row in range(count)]
    return [next((str(v).strip() for v in row if not _blank(v)), None) for row in rows]


def _blank(value: object) -> bool:
    return value is None or (isinstance(value, float) and np.isnan(value)) or not str(value).strip()


def _shapes(wkb: bytes | None, transformer: pyproj.Transformer | None) -> tuple[list[Polygon], list[str], int]:
    """A feature's polygons in WGS84, the types of its other geometries, and how many open rings were closed."""
    geom = shapely.from_wkb(wkb, on_invalid="fix") if wkb is not None else None  # "fix" closes open rings
    if geom is None:  # no geometry, or one GEOS cannot build (a line of a single point)
        return [], ["no geometry" if wkb is None else "unreadable geometry"], 0
    assert wkb is not None
    closings = max(0, (len(shapely.to_wkb(geom)) - len(wkb)) // 16)  # each closing added a 2D point, 16 bytes
    parts = list(_flatten(geom))
    polygons = [p for p in parts if isinstance(p, Polygon)]
    if transformer is not None:
        polygons = [_transform(p, transformer) for p in polygons]
    snapped = [_snap_tiny_gap(p) for p in polygons]
    closed = max(0, closings - sum(n for _, n in snapped))
    return [p for p, _ in snapped], [g.geom_type for g in parts if not isinstance(g, Polygon)], closed


def _snap_tiny_gap(poly: Polygon) -> tuple[Polygon, int]:
    """Drop a ring's last point when it lies within CLOSE_GAP_DEG of the first; also say for how many rings."""
    rings, snapped = [], 0
    for ring in (poly.exterior, *poly.interiors):
        xy = shapely.get_coordinates(ring)
        if len(xy) > 4 and 0 < np.abs(xy[-2] - xy[0]).max() < CLOSE_GAP_DEG:
            xy, snapped = np.delete(xy, -2, axis=0), snapped + 1
        rings.append(xy)
    return Polygon(rings[0], rings[1:]), snapped


def _to_wgs84(crs: str | None, doc: str, label: str | None = None) -> tuple[pyproj.Transformer | None, str]:
    """A transformer from ``crs`` to WGS84 longitude/latitude (None when none is needed), and the CRS's label."""
    if crs is None:
        raise SiteError(
            f"{_cap(doc)} has no coordinate system (a Shapefile keeps it in a .prj file beside the .shp): "
            "put it back, or export the area in WGS84 longitude/latitude (EPSG:4326)."
        )
    try:
        src = pyproj.CRS.from_user_input(crs)
    except pyproj.exceptions.CRSError as exc:
        raise SiteError(
            f"{_cap(doc)} declares the coordinate system {label or crs!r}, which pyproj does not know: "
            "export the file in WGS84 longitude/latitude (EPSG:4326)."
        ) from exc
    label = label or (f"EPSG:{src.to_epsg()}" if src.to_epsg() else src.name)
    # GDAL calls 3D GeoJSON EPSG:4979; EPSG:4326 data in GeoJSON, KML and GeoPackage is longitude first.
    if src.to_2d().to_epsg() == 4326 or src.equals(_CRS84, ignore_axis_order=True):
        return None, label
    return pyproj.Transformer.from_crs(src, _CRS84, always_xy=True), label


def _transform(poly: Polygon, transformer: pyproj.Transformer) -> Polygon:
    # A point pyproj cannot transform becomes inf, which `_validate` refuses as non-finite.
    return shapely.transform(poly, lambda xy: np.column_stack(transformer.transform(xy[:, 0], xy[:, 1], errcheck=False)))


def _main_kml_of_kmz(raw: bytes, doc: str) -> bytes:
    """The KML document a KMZ opens with (``doc.kml``, else the first ``.kml``)."""
    try:
        with zipfile.ZipFile(io.BytesIO(raw)) as zf:
            members = [i for i in zf.infolist() if i.filename.lower().endswith(".kml")]
            if not members:
                raise SiteError(f"{_cap(doc)} is a zip archive with no .kml file inside: export the area again as KMZ or KML.")
            main = next((i for i in members if i.filename.lower() == "doc.kml"), members[0])
            if main.file_size > _MAX_KML_BYTES:
                raise SiteError(
                    f"{_cap(doc)} holds a {main.file_size / 1e6:.0f} MB KML file '{main.filename}', far "
                    "larger than any area outline: export only the area."
                )
            return zf.read(main)
    except (zipfile.BadZipFile, zipfile.LargeZipFile, RuntimeError, EOFError) as exc:  # RuntimeError: encrypted
        raise SiteError(f"{_cap(doc)} is not a readable KMZ (zip) archive ({exc}): export it again or save it as KML.") from exc


def _check_kml(kml: bytes, doc: str) -> tuple[bytes, dict[str | None, int]]:
    """The KML for GDAL with its polygons' coordinates checked and tidied, and each placemark name's first index."""
    try:
        root = etree.fromstring(kml, etree.XMLParser(resolve_entities=False, no_network=True))
    except etree.XMLSyntaxError as exc:
        raise SiteError(
            f"{_cap(doc)} is not valid XML ({(exc.msg or str(exc)).strip().rstrip('.')}), so it cannot be "
            "KML: export the area again from Google Earth or QGIS as KML or GeoJSON."
        ) from exc
    tag = etree.QName(root).localname
    if tag != "kml":
        raise SiteError(f"{_cap(doc)} is XML but not KML (its root element is <{tag}>): export the area as KML or GeoJSON.")
    for element in root.iterfind(".//{*}Polygon//{*}coordinates"):
        # Hand edits write "lon, lat", which GDAL's KML driver (where pyogrio has no LIBKML) misreads.
        element.text = ",".join(part.strip() for part in (element.text or "").split(","))
        for token in element.text.split():
            if not _KML_POSITION.fullmatch(token):  # GDAL reads "4.9;52.3" as some other point without a word
                raise SiteError(
                    f"The coordinate {token!r} in {doc} is not 'lon,lat' or 'lon,lat,alt': fix the coordinates or export the file again."
                )
    order: dict[str | None, int] = {}
    for i, placemark in enumerate(root.iter("{*}Placemark")):
        order.setdefault((placemark.findtext("{*}name") or "").strip() or placemark.get("id"), i)
    return etree.tostring(root.getroottree(), xml_declaration=True, encoding="UTF-8"), order


def _parse_json(raw: bytes, doc: str) -> Any:
    if not raw.strip():
        raise _empty(doc)
    try:
        return json.loads(raw)
    except ValueError as exc:  # a JSONDecodeError, or a UnicodeDecodeError for text not in UTF-8
        raise SiteError(f"{_cap(doc)} is not valid JSON ({exc}): fix it or export the area as GeoJSON again.") from exc


def _geojson_crs_name(obj: dict) -> str | None:
    """What a legacy (2008) ``crs`` member names (``"name"`` or ``"EPSG"`` type), or None without one."""
    if (crs := obj.get("crs")) is None:
        return None
    props = crs.get("properties") if isinstance(crs, dict) else None
    props = props if isinstance(props, dict) else {}
    # A member naming nothing is quoted whole, so that pyproj's refusal shows the user what the file says.
    return str(props.get("name") or (f"EPSG:{props['code']}" if props.get("code") is not None else crs))


# --------------------------------------------------------------------------------------------
# Choosing among placemarks / features, and validation


def _choose(candidates: list[_Candidate], unit: str, doc: str, source: str, name: str | None, hint: str, notes: list[str]) -> Aoi:
    """Pick the named candidates or merge all of them, validate, and build the `Aoi`."""
    name = name if name and name.strip() else None
    for i, c in enumerate(candidates, start=1):
        c.label = c.label or (repr(c.name) if c.name is not None else f"#{i} (unnamed)")
    usable = [c for c in candidates if c.polygons]
    offered = [c.label for c in usable if c.name is not None]  # a pin cannot be an AOI, so it is not offered
    if name is not None:
        folded = name.strip().casefold()
        chosen = [c for c in candidates if c.name == name]
        chosen = chosen or [c for c in candidates if c.name is not None and c.name.strip().casefold() == folded]
        if not chosen:
            fix = f"choose one of {_names(offered)}, or leave the name out to use the union of all"
            fix = fix if offered else f"none of its {unit}s with a polygon has a name, so leave the name out"
            raise SiteError(f"{_cap(doc)} has no {unit} named {name!r}: {fix}.")
        if not any(c.polygons for c in chosen):
            alt = f"choose one of {_names(offered)} or draw" if offered else "draw"
            raise SiteError(f"The {unit} {name!r} in {doc} has no polygon (it holds {_found(chosen)}): {alt} {name!r} as a polygon.")
        what = f"{unit} {chosen[0].label} of {len(usable)}"  # of those the user could have chosen
        if len(chosen) > 1:
            what = f"{len(chosen)} {unit}s named {name!r} of {len(usable)}, merged"
    else:
        if not usable:
            raise SiteError(f"{_cap(doc)} has no polygon (it holds {_found(candidates)}): {hint}.")
        chosen = usable
        if len(usable) > 1:
            what = f"union of {len(usable)} {unit}s: {_names([c.label for c in usable])}"
        elif unit == "geometry":
            what = usable[0].label
        else:
            what = f"{'the only ' if len(candidates) == 1 else ''}{unit} {usable[0].label}"
        skipped = len(candidates) - len(usable)
        if skipped:
            what += f"; ignored {skipped} {unit}{'' if skipped == 1 else 's'} without a polygon"
    parts = [_validate(p, f"{c.kind} {c.label} in {doc}".lstrip()) for c in chosen for p in c.polygons]
    polygon = _validate(parts[0] if len(parts) == 1 else shapely.unary_union(parts), doc)
    closed = sum(c.closed_rings for c in chosen)
    if closed:
        notes = [f"closed {closed} open ring{'' if closed == 1 else 's'} (last point joined to the first)", *notes]
    aoi_name = chosen[0].name if len(chosen) == 1 or name is not None else None
    aoi_name = aoi_name or (Path(source).stem if source != "inline" else "aoi")
    return Aoi(polygon=polygon, name=aoi_name, source=source, note="; ".join([what, *notes]))


def _validate(geom: shapely.Geometry, subject: str) -> Polygon | MultiPolygon:
    """Implementation of `validate_polygon`, with ``subject`` already phrased for messages."""
    what = _cap(subject)
    if not isinstance(geom, shapely.Geometry):
        raise SiteError(f"{what} is a {type(geom).__name__}, not a shapely geometry: pass a shapely Polygon or MultiPolygon.")
    if isinstance(geom, shapely.GeometryCollection) and not isinstance(geom, MultiPolygon):
        parts = list(_flatten(geom))
        wrong = [g.geom_type for g in parts if not isinstance(g, Polygon)]
        if wrong or not parts:
            raise SiteError(
                f"{what} is a GeometryCollection holding {_counted(wrong, 'nothing')}, not only polygons: "
                "draw the area as a polygon (not a path or a pin)."
            )
        return _validate(shapely.unary_union([_validate(g, subject) for g in parts]), subject)
    if not isinstance(geom, (Polygon, MultiPolygon)):
        raise SiteError(f"{what} is a {geom.geom_type}, not a polygon: draw the area as a polygon (not a path or a pin).")
    if geom.is_empty:
        raise SiteError(f"{what} is empty: draw the area as a polygon with at least 3 points.")
    geom = shapely.force_2d(geom)
    xy = shapely.get_coordinates(geom)
    if not np.isfinite(xy).all():
        raise SiteError(f"{what} has non-finite coordinates (NaN or infinity): fix the coordinates or export the area again.")
    _check_range(xy, what)
    for poly in geom.geoms if isinstance(geom, MultiPolygon) else [geom]:
        holes = [(f"inner boundary (hole) {k}", r) for k, r in enumerate(poly.interiors, start=1)]
        for which, ring in [("the outer boundary", poly.exterior), *holes]:
            pts = shapely.get_coordinates(ring)
            distinct = len(np.unique(pts, axis=0))
            if distinct < 3:
                s = "" if distinct == 1 else "s"
                raise SiteError(
                    f"{_cap(which)} of {subject} has only {distinct} distinct point{s}: a polygon needs at least 3, so draw the area again."
                )
            if shapely.Polygon(pts).convex_hull.area == 0.0:
                raise SiteError(
                    f"{_cap(which)} of {subject} has zero area because all its points lie on one line: "
                    "draw the area as a polygon with some width."
                )
    if not geom.is_valid:
        raise SiteError(
            f"{what} is not a valid polygon ({explain_validity(geom)}): "
            "redraw the outline so that no edges cross and every hole lies inside the outer boundary."
        )
    if geom.area < MIN_AREA_DEG2:
        raise SiteError(
            f"{what} has an area of only {geom.area:.3g} square degrees (under about 0.01 m2): "
            "draw the whole area of interest, not a point-sized outline."
        )
    return shapely.orient_polygons(geom)  # exteriors counter-clockwise, holes clockwise


def _check_range(xy: np.ndarray, what: str) -> None:
    """Refuse coordinates outside WGS84, telling swapped lat/lon apart from projected metres."""
    lon, lat = xy[:, 0], xy[:, 1]
    inside = (np.abs(lon) <= 180.0) & (np.abs(lat) <= 90.0)
    if inside.all():
        if (span := float(lon.max() - lon.min())) > 180.0:
            raise SiteError(
                f"{what} spans {span:.1f} degrees of longitude, so it either crosses the antimeridian "
                "or is far too large: split it at 180 degrees or draw a smaller area."
            )
        return
    point = "({:.7g}, {:.7g})".format(*xy[~inside][0])
    if np.all(np.abs(lat) <= 180.0) and np.all(np.abs(lon) <= 90.0):
        raise SiteError(
            f"{what} has the point {point} whose latitude is outside [-90, 90], so latitude and longitude "
            "are probably swapped: write each point as longitude first, then latitude, and load it again."
        )
    if np.all(np.abs(xy) <= 360.0):
        raise SiteError(
            f"{what} has the point {point} outside the WGS84 range of longitude [-180, 180] and latitude "
            "[-90, 90]: fix the coordinates or export the area again."
        )
    raise SiteError(
        f"{what} has the point {point} far outside longitude/latitude range, which looks like projected "
        "metres: export the area in WGS84 longitude/latitude (EPSG:4326)."
    )


def _flatten(geom: shapely.Geometry) -> Iterator:
    """Leaf geometries of a (possibly nested) collection; MultiPolygons split into Polygons."""
    if hasattr(geom, "geoms"):
        for g in geom.geoms:
            yield from _flatten(g)
    else:
        yield geom


def _read_bytes(p: Path) -> bytes:
    try:
        return p.read_bytes()
    except OSError as exc:
        raise SiteFileError(f"AOI file {str(p)!r} cannot be read ({exc.strerror or exc}): check that you may read it.") from exc


def _empty(doc: str) -> SiteError:
    return SiteError(f"{_cap(doc)} is empty: export the area of interest again as KML or GeoJSON.")


def _doc_label(source: str, fmt: str) -> str:
    return f"the inline {fmt}" if source == "inline" else f"AOI file {source!r}"


def _cap(text: str) -> str:
    return text[:1].upper() + text[1:]


def _names(labels: Sequence[str]) -> str:
    more = len(labels) - _MAX_NAMES_SHOWN
    return ", ".join(labels[:_MAX_NAMES_SHOWN]) + (f" and {more} more" if more > 0 else "")


def _found(candidates: list[_Candidate]) -> str:
    return _counted((t for c in candidates for t in c.others), "no geometry")


def _counted(types: Iterable[str], nothing: str) -> str:
    return ", ".join(f"{n} {t}" for t, n in Counter(types).most_common()) or nothing  # "2 Point, 1 LineString"
