"""A survey site: AOI, local frame, terrain grid and surface samples, built from a ``[site]`` spec."""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import shapely

from voar.site.crs import LocalFrame
from voar.site.samples import SurfaceSamples, make_samples
from voar.site.surface import StepSurface, step_surface
from voar.site.terrain import TerrainGrid, TerrainRequest, load_terrain

if TYPE_CHECKING:
    from voar.config import SiteSpec

__all__ = ["Site", "build_site", "LocalFrame", "SurfaceSamples", "TerrainGrid"]


@dataclass(frozen=True)
class Site:
    """Everything the optimiser needs to know about the place being surveyed.

    Attributes
    ----------
    name : str
        Built-in site name or the AOI's name.
    aoi : voar.site.aoi.Aoi
        The area in WGS84.
    frame : LocalFrame
        UTM zone of the AOI centroid; every array below is in it.
    aoi_local : shapely geometry
        The AOI in local metres.
    terrain : TerrainGrid
        DSM over the AOI bounding box plus margin.
    samples : SurfaceSamples
        Points to reconstruct, inside the AOI.
    dem_source : str
        Where the terrain came from.
    notes : tuple of str
        Things the user should know (conversions, filled holes, choices made).
    timings_s : dict
        Seconds spent per loading stage.
    surface : StepSurface
        The DSM with its steps as walls (``voar.site.surface``): the surface the samples lie
        on, the kernels' line of sight walks and ``voar simulate`` meshes.
    """

    name: str
    aoi: Any
    frame: LocalFrame
    aoi_local: shapely.Geometry
    terrain: TerrainGrid
    samples: SurfaceSamples
    dem_source: str
    notes: tuple[str, ...] = ()
    timings_s: dict = field(default_factory=dict)
    surface: StepSurface | None = None

    def summary(self) -> dict:
        """Plain-data description for printing or ``--json``."""
        t = self.terrain
        lon, lat = self.aoi.polygon.centroid.x, self.aoi.polygon.centroid.y
        ny, nx = t.shape
        return {
            "name": self.name,
            "aoi": {"name": self.aoi.name, "source": self.aoi.source, "note": self.aoi.note},
            "centroid_lonlat": [round(lon, 7), round(lat, 7)],
            "crs": f"EPSG:{self.frame.epsg}",
            "crs_name": self.frame.name,
            "dem": self.dem_source,
            "cell_m": t.cell_m,
            "grid": [ny, nx],
            "aoi_area_m2": round(self.aoi_local.area, 1),
            "height_range_m": [round(float(t.heights_m.min()), 2), round(float(t.heights_m.max()), 2)],
            "samples": self.samples.n,
            "samples_by_kind": self.samples.counts_by_kind(),
            "area_by_kind_m2": {k: round(v, 1) for k, v in self.samples.area_by_kind().items()},
            "notes": list(self.notes),
            "timings_s": {k: round(v, 3) for k, v in self.timings_s.items()},
        }


def build_site(spec: SiteSpec, resolve: Callable[[str], str] = str) -> Site:
    """Build a site from a ``SiteSpec`` (``resolve`` makes relative paths absolute)."""
    from voar.site.aoi import load_aoi
    from voar.site.demo import builtin_aoi, builtin_site

    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    if spec.demo is not None:
        builtin = builtin_site(spec.demo)
        aoi = builtin_aoi(builtin)
        dem_context = builtin.open_dem()
        dem_label = f"built-in '{builtin.name}' ({builtin.origin})"
        name = builtin.name
        cell_m = spec.cell_m or builtin.cell_m
        margin_m = builtin.margin_m if spec.margin_m is None else spec.margin_m
    else:
        assert spec.aoi is not None and spec.dem is not None  # SiteSpec asks for both without a demo
        aoi = load_aoi(resolve(spec.aoi), name=spec.aoi_name)
        dem_path = resolve(spec.dem)
        dem_context = contextlib.nullcontext(dem_path)
        dem_label = dem_path
        name = aoi.name
        cell_m = spec.cell_m or 1.0
        margin_m = 45.0 if spec.margin_m is None else spec.margin_m
    timings["aoi"] = time.perf_counter() - t0

    centroid = aoi.polygon.centroid
    frame = LocalFrame.for_lonlat(centroid.x, centroid.y)
    aoi_local = shapely.transform(aoi.polygon, lambda xy: _stack(frame.to_local(xy[:, 0], xy[:, 1])))
    request = TerrainRequest(
        frame=frame,
        aoi_local=aoi_local,
        cell_m=cell_m,
        margin_m=margin_m,
        z_unit=spec.z_unit,
        resampling=spec.resampling,
        max_fill_m=spec.max_fill_m,
        nodata=spec.nodata,
    )
    t0 = time.perf_counter()
    with dem_context as dem:
        terrain, notes = load_terrain(dem, request)
    timings["terrain"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    surface = step_surface(terrain.heights_m, terrain.cell_m, spec.wall_slope_deg, terrain.max_coarsened)
    samples = make_samples(terrain, aoi_local, wall_slope_deg=spec.wall_slope_deg, surface=surface)
    timings["samples"] = time.perf_counter() - t0
    notes = [aoi.note, *notes] if aoi.note else notes
    return Site(
        name=name,
        aoi=aoi,
        frame=frame,
        aoi_local=aoi_local,
        terrain=terrain,
        samples=samples,
        dem_source=dem_label,
        notes=tuple(notes),
        timings_s=timings,
        surface=surface,
    )


def _stack(xy: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    return np.column_stack(xy)
