"""The audit's files: ``privacy/audit.json``, ``privacy/violations.kml``, ``privacy/map.png``,
and the per-point rows of the run store's ``privacy`` table."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
import shapely
from lxml import etree

from voar.fileio import atomic_path

if TYPE_CHECKING:
    from voar.privacy.audit import Audit
    from voar.privacy.zones import Zone
    from voar.site import Site

KML_NS = "http://www.opengis.net/kml/2.2"


def privacy_rows(site: Site, audit: Audit) -> dict[str, np.ndarray]:
    """Columns of the store's ``privacy`` table: one row per privacy sample (private point)."""
    samples = audit.samples
    lon, lat = site.frame.to_lonlat(samples.xyz[:, 0], samples.xyz[:, 1])
    by_photo = np.zeros(samples.n, np.int32)
    by_leg = np.zeros(samples.n, np.int32)
    for seen in audit.by_photo.values():
        by_photo[seen] += 1
    for seen in audit.by_hop.values():
        by_leg[seen] += 1
    nearest = np.where(audit.seen, audit.nearest_m, np.nan)
    return {
        "sample": np.arange(samples.n),
        "zone": samples.zone,
        "sector": samples.sector,
        "kind": samples.kind.astype(np.int32),
        "x": samples.xyz[:, 0],
        "y": samples.xyz[:, 1],
        "z": samples.xyz[:, 2],
        "lat": lat,
        "lon": lon,
        "seen": audit.seen,
        "photos_seeing": by_photo,
        "legs_seeing": by_leg,
        "nearest_m": nearest,
        "gsd_m": nearest * audit.pixel_per_m,
    }


def write_audit(
    out_dir: Path,
    site: Site,
    audit: Audit,
    zones: Sequence[Zone],
    paths: Sequence[npt.NDArray[np.float64]],
    footprints: Sequence[npt.NDArray[np.float64]],
    title: str,
) -> list[Path]:
    """Write the audit's three files into ``out_dir``; return their paths."""
    from voar.plots.privacy import plot_privacy

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    summary = {**audit.summary(), "zones": [{"name": z.name, "kind": z.kind, "weight": z.weight} for z in zones]}
    files = [out_dir / "audit.json", out_dir / "violations.kml", out_dir / "map.png"]
    with atomic_path(files[0]) as tmp:
        tmp.write_text(json.dumps(summary, indent=1), encoding="utf-8")
    write_violations_kml(site, audit, zones, files[1])
    plot_privacy(site, audit, paths, footprints, files[2], title=title)
    return files


def write_violations_kml(site: Site, audit: Audit, zones: Sequence[Zone], path: Path) -> None:
    """Private zones and every sector, red when any of its points is seen (by whom, how
    close), green otherwise."""
    samples = audit.samples
    seen_by: dict[int, set[str]] = {k: set() for k in range(samples.n_sectors)}
    for photo, seen in audit.by_photo.items():
        for k in np.unique(samples.sector[seen]):
            seen_by[int(k)].add(f"photo {photo}")
    for (sortie, hop), seen in audit.by_hop.items():
        for k in np.unique(samples.sector[seen]):
            seen_by[int(k)].add(f"sortie {sortie} transit {hop}")
    total = np.bincount(samples.sector, minlength=samples.n_sectors)
    seen_count = np.bincount(samples.sector[audit.seen], minlength=samples.n_sectors)
    nearest = np.full(samples.n_sectors, np.inf)
    np.minimum.at(nearest, samples.sector, audit.nearest_m)
    touched = audit.sectors_touched
    kml = etree.Element(f"{{{KML_NS}}}kml", nsmap={None: KML_NS})
    doc = _sub(kml, "Document")
    _sub(
        doc,
        "name",
        f"{site.name}: privacy audit ({audit.n_seen} of {samples.n} private points seen, {int(touched.sum())} of {samples.n_sectors} sectors)",
    )
    for name, colour in (("seen", "c01f30d7"), ("unseen", "c0509819"), ("zone", "00ffffff")):
        style = _sub(doc, "Style", id=name)
        line = _sub(style, "LineStyle")
        _sub(line, "color", "ff0000ff" if name == "zone" else "ffffffff")
        _sub(line, "width", "2" if name == "zone" else "0.5")
        _sub(_sub(style, "PolyStyle"), "color", colour)
    folder = _sub(doc, "Folder")
    _sub(folder, "name", "Private zones")
    for zone in zones:
        if zone.kind == "private":
            for part in getattr(zone.lonlat, "geoms", [zone.lonlat]):
                _polygon(folder, zone.name, "#zone", list(part.exterior.coords))
    folder = _sub(doc, "Folder")
    _sub(folder, "name", "Sectors")
    for k, square in enumerate(samples.squares()):
        ring = shapely.transform(square, lambda xy: np.column_stack(site.frame.to_lonlat(xy[:, 0], xy[:, 1])))
        placemark = _polygon(folder, f"sector {k}", "#seen" if touched[k] else "#unseen", list(ring.exterior.coords))
        if touched[k]:
            gsd = 100 * nearest[k] * audit.pixel_per_m
            text = (
                f"{seen_count[k]} of {total[k]} points seen, nearest at {nearest[k]:.1f} m ({gsd:.1f} cm/px), "
                f"by {', '.join(sorted(seen_by[k]))}"
            )
        else:
            text = f"none of {total[k]} points seen"
        _sub(placemark, "description", text)
    with atomic_path(path) as tmp:
        tmp.write_bytes(etree.tostring(kml, xml_declaration=True, encoding="UTF-8", pretty_print=True))


def _polygon(folder: etree._Element, name: str, style: str, coords: Sequence[Sequence[float]]) -> etree._Element:
    placemark = _sub(folder, "Placemark")
    _sub(placemark, "name", name)
    _sub(placemark, "styleUrl", style)
    poly = _sub(placemark, "Polygon")
    _sub(poly, "altitudeMode", "clampToGround")
    ring = _sub(_sub(poly, "outerBoundaryIs"), "LinearRing")
    _sub(ring, "coordinates", " ".join(f"{x:.8f},{y:.8f}" for x, y in coords))
    return placemark


def _sub(parent: etree._Element, tag: str, text: str | None = None, **attrib: str) -> etree._Element:
    element = etree.SubElement(parent, f"{{{KML_NS}}}{tag}", **attrib)
    if text is not None:
        element.text = text
    return element
