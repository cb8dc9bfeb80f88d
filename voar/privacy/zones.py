"""Private zones and regions of interest: polygons, privacy sectors on the DSM, reward weights.

Thesis ch. 6 split each private area into 5 m sectors and called a sector violated when its
centre was seen.  A neighbour is not helped by a hidden sector centre, so here every surface
point of a private zone at the DSM's resolution is a privacy sample (ground, roofs and walls,
sampled as the survey's own surface is), and a sector (every ``privacy.sector_m`` square of a
grid aligned to the local frame's origin) is touched when any of its samples is seen.  Sectors
only group the samples for reporting.

The reward map around a region of interest is the thesis' 2D Gaussian of the distance to the
nearest point of the region (zero inside): a surface sample's weight is multiplied by
``1 + weight * exp(-d^2 / (2 sigma^2))``.  Surface samples inside a private zone are not part of
the survey: their coverage weight is 0.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
import shapely

from voar.errors import PrivacyError, SiteError
from voar.site.aoi import load_aoi, validate_polygon
from voar.site.samples import make_samples

if TYPE_CHECKING:
    from voar.config import Job
    from voar.site import Site

#: A private area this close to the whole AOI (share of its area) leaves nothing to survey.
MIN_SURVEYABLE_SHARE = 0.01


@dataclass(frozen=True)
class Zone:
    kind: str  # "private" | "roi"
    name: str
    weight: float
    lonlat: shapely.Geometry  # WGS84, x = lon
    local: shapely.Geometry  # the site's local frame, metres


@dataclass(frozen=True)
class PrivateSamples:
    """Every surface point of the private zones, in the site's local frame, and their sectors.

    The samples are the DSM's own (``voar.site.samples``, with the zone polygon as the area):
    one per grid node whose cell meets the zone, at the DSM's resolution, roofs included, and
    the walls standing in the zone sampled up their faces.  Sectors are ``sector_m`` squares
    of a grid aligned to the local frame's origin; they group the samples for reporting only.
    """

    xyz: np.ndarray  # (n, 3) on the DSM's surface
    normal: np.ndarray  # (n, 3) unit, outward
    area_m2: np.ndarray  # (n,) surface area each sample stands for
    kind: np.ndarray  # (n,) voar.site.samples.KIND_*
    zone: np.ndarray  # (n,) index into the private zones
    weight: np.ndarray  # (n,) the zone's weight
    sector: np.ndarray  # (n,) index into the sectors
    sector_xy: np.ndarray  # (m, 2) south-west corner of each sector's square
    sector_zone: np.ndarray  # (m,) index into the private zones
    sector_m: float

    @property
    def n(self) -> int:
        return int(self.xyz.shape[0])

    @property
    def n_sectors(self) -> int:
        return int(self.sector_xy.shape[0])

    def squares(self) -> list[shapely.Polygon]:
        """The sectors' squares (local frame)."""
        s = self.sector_m
        return [shapely.box(a, b, a + s, b + s) for a, b in self.sector_xy]

    def sectors_of(self, seen: np.ndarray) -> np.ndarray:
        """(n_sectors,) bool: sectors holding a sample where ``seen`` (n,) is true."""
        out = np.zeros(self.n_sectors, bool)
        out[self.sector[seen]] = True
        return out


def load_zones(job: Job, site: Site) -> list[Zone]:
    """The job's ``[[privacy.zones]]`` as polygons in WGS84 and in the site's frame."""
    zones = []
    for k, spec in enumerate(job.spec.privacy.zones):
        label = spec.name or (spec.file or f"zone {k + 1}")
        if spec.file is not None:
            try:
                aoi = load_aoi(job.resolve(spec.file))
            except SiteError as exc:
                raise PrivacyError(f"Privacy zone '{label}' cannot be read: {str(exc)[0].lower()}{str(exc)[1:]}") from exc
            lonlat = aoi.polygon
        else:
            try:
                lonlat = validate_polygon(shapely.Polygon(spec.polygon), f"privacy zone '{label}'")
            except SiteError as exc:
                raise PrivacyError(str(exc)) from exc
        local = shapely.transform(lonlat, lambda xy: np.column_stack(site.frame.to_local(xy[:, 0], xy[:, 1])))
        zones.append(Zone(kind=spec.kind, name=label, weight=spec.weight, lonlat=lonlat, local=local))
    _check_surveyable(site, [z for z in zones if z.kind == "private"])
    return zones


def private_samples(site: Site, zones: list[Zone], sector_m: float, wall_slope_deg: float) -> PrivateSamples:
    """Every surface point of the private zones; ``PrivacyError`` for a zone past the terrain's edge.

    Ground the DSM does not know is sampled too (at its stand-in height): a neighbour's plot
    stays private where the raster has a hole.
    """
    private = [z for z in zones if z.kind == "private"]
    xmin_t, ymin_t, xmax_t, ymax_t = site.terrain.bounds_m
    # Unknown ground is not surveyed, but it is still somebody's: sample it all.
    grid = dataclasses.replace(site.terrain, state=None)
    parts, keys = [], []
    for k, zone in enumerate(private):
        zxmin, zymin, zxmax, zymax = zone.local.bounds
        tol = 1e-3  # a zone drawn to the raster's edge, through a round trip to lon/lat
        if zxmin < xmin_t - tol or zymin < ymin_t - tol or zxmax > xmax_t + tol or zymax > ymax_t + tol:
            raise PrivacyError(
                f"Private zone '{zone.name}' reaches beyond the terrain loaded for the site (the AOI plus site.margin_m): "
                "raise site.margin_m so the DSM covers it."
            )
        samples = make_samples(grid, zone.local, wall_slope_deg=wall_slope_deg, surface=site.surface)
        parts.append((k, zone.weight, samples))
        cells = np.floor(samples.xyz[:, :2] / sector_m).astype(np.int64)
        keys.append(np.column_stack([np.full(samples.n, k), cells]))
    if not parts:
        empty = np.zeros((0, 3))
        return PrivateSamples(
            empty,
            empty,
            np.zeros(0),
            np.zeros(0, np.int8),
            np.zeros(0, np.int64),
            np.zeros(0),
            np.zeros(0, np.int64),
            np.zeros((0, 2)),
            np.zeros(0, np.int64),
            float(sector_m),
        )
    key = np.vstack(keys)
    unique, sector = np.unique(key, axis=0, return_inverse=True)
    cat = lambda name: np.concatenate([getattr(s, name) for _, _, s in parts])  # noqa: E731
    return PrivateSamples(
        xyz=cat("xyz"),
        normal=cat("normal"),
        area_m2=cat("area_m2"),
        kind=cat("kind"),
        zone=np.concatenate([np.full(s.n, k, np.int64) for k, _, s in parts]),
        weight=np.concatenate([np.full(s.n, w, float) for _, w, s in parts]),
        sector=sector.ravel().astype(np.int64),
        sector_xy=unique[:, 1:].astype(float) * sector_m,
        sector_zone=unique[:, 0].astype(np.int64),
        sector_m=float(sector_m),
    )


def over_zones(zones: Sequence[Zone], x: npt.ArrayLike, y: npt.ArrayLike) -> npt.NDArray[np.bool_]:
    """Whether local points (x, y) lie over a private zone (its boundary included)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    out = np.zeros(np.broadcast(x, y).shape, bool)
    for zone in zones:
        if zone.kind == "private":
            out |= shapely.intersects_xy(zone.local, x, y)
    return out


def sample_weights(site: Site, zones: list[Zone], sigma_m: float) -> np.ndarray | None:
    """Multipliers of the surface samples' weights: ROI reward maps, 0 inside private zones.

    None when there are no zones (the scene keeps its plain area weights).
    """
    if not zones:
        return None
    xy = site.samples.xyz[:, :2]
    points = shapely.points(xy)
    weights = np.ones(len(xy))
    for zone in zones:
        if zone.kind == "roi":
            d = shapely.distance(zone.local, points)
            weights += zone.weight * np.exp(-(d**2) / (2.0 * sigma_m**2))
    for zone in zones:
        if zone.kind == "private":
            weights[shapely.contains_xy(zone.local, xy[:, 0], xy[:, 1])] = 0.0
    return weights


def _check_surveyable(site: Site, private: list[Zone]) -> None:
    if not private:
        return
    blocked = shapely.union_all([z.local for z in private])
    left = site.aoi_local.difference(blocked).area
    if left < MIN_SURVEYABLE_SHARE * site.aoi_local.area:
        raise PrivacyError(
            f"The private zones cover {100 * (1 - left / site.aoi_local.area):.0f}% of the AOI, so nothing is left to photograph: "
            "shrink the private zones or move the AOI."
        )
