"""Built-in sites: the synthetic Tintic mill (demo and benchmark), two synthetic test scenes
(``synthetic-blocks``, ``synthetic-inspection``) and three vendored real rasters.

The real rasters and their AOIs live in ``voar/site/data/`` with their attribution
(``ATTRIBUTION.md``).  The mill and the synthetic scenes are generated in code at 0.25 m and go
through the same loader as any user's GeoTIFF, so the demo exercises the real reprojection path.
"""

from __future__ import annotations

import contextlib
import difflib
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from importlib import resources
from typing import TYPE_CHECKING, Any

import numpy as np
import shapely
from affine import Affine
from rasterio.io import MemoryFile

from voar.errors import SiteError

if TYPE_CHECKING:
    from voar.site.aoi import Aoi

_DATA = resources.files("voar.site") / "data"


@dataclass(frozen=True)
class BuiltinSite:
    """A site VOAR ships: where its AOI and terrain come from and the cell size it suits."""

    name: str
    description: str
    cell_m: float
    margin_m: float
    origin: str
    open_dem: Callable[[], contextlib.AbstractContextManager]
    aoi_path: str | None = None


def _data_file(name: str) -> str:
    return str(_DATA / name)


@contextlib.contextmanager
def _vendored(name: str) -> Iterator[str]:
    yield _data_file(name)


@contextlib.contextmanager
def _memory_dem(heights: np.ndarray, transform: Affine, crs: str) -> Iterator[Any]:
    """A DSM generated in code, as an open in-memory GeoTIFF for the ordinary loader."""
    ny, nx = heights.shape
    profile = dict(driver="GTiff", width=nx, height=ny, count=1, dtype="float32", crs=crs, transform=transform)
    with MemoryFile() as mem:
        with mem.open(**profile) as ds:
            ds.write(heights.astype("float32"), 1)
        with mem.open() as ds:
            yield ds


@contextlib.contextmanager
def _mill_dem() -> Iterator[Any]:
    from voar.site.mill import mill_dsm

    with _memory_dem(*mill_dsm(cell_m=0.25)) as ds:
        yield ds


@contextlib.contextmanager
def _blocks_dem() -> Iterator[Any]:
    from voar.site.blocks import blocks_dsm

    with _memory_dem(*blocks_dsm(cell_m=0.25)) as ds:
        yield ds


@contextlib.contextmanager
def _inspection_dem() -> Iterator[Any]:
    from voar.site.inspection import inspection_dsm

    with _memory_dem(*inspection_dsm(cell_m=0.25)) as ds:
        yield ds


def blocks_aoi_lonlat() -> shapely.Polygon:
    """The synthetic blocks' AOI in WGS84 lon/lat."""
    from pyproj import Transformer

    from voar.site.blocks import BLOCKS_CRS, blocks_aoi_utm

    to_lonlat = Transformer.from_crs(BLOCKS_CRS, "EPSG:4326", always_xy=True)
    return shapely.transform(blocks_aoi_utm(), lambda xy: np.column_stack(to_lonlat.transform(xy[:, 0], xy[:, 1])))


def inspection_aoi_lonlat() -> shapely.Polygon:
    """The synthetic inspection site's AOI in WGS84 lon/lat."""
    from pyproj import Transformer

    from voar.site.inspection import INSPECTION_CRS, inspection_aoi_utm

    to_lonlat = Transformer.from_crs(INSPECTION_CRS, "EPSG:4326", always_xy=True)
    return shapely.transform(inspection_aoi_utm(), lambda xy: np.column_stack(to_lonlat.transform(xy[:, 0], xy[:, 1])))


def mill_aoi_lonlat() -> shapely.Polygon:
    """The mill's AOI in WGS84 lon/lat."""
    from pyproj import Transformer

    from voar.site.mill import MILL_CRS, mill_aoi_utm

    to_lonlat = Transformer.from_crs(MILL_CRS, "EPSG:4326", always_xy=True)
    return shapely.transform(mill_aoi_utm(), lambda xy: np.column_stack(to_lonlat.transform(xy[:, 0], xy[:, 1])))


BUILTIN_SITES: dict[str, BuiltinSite] = {
    site.name: site
    for site in (
        BuiltinSite(
            name="tintic-mill",
            description="Synthetic DSM of the Tintic Standard Reduction Mill ruins near Goshen, Utah "
            "(terraces, tank foundations, walls; thesis field site)",
            cell_m=1.0,
            margin_m=45.0,
            origin="generated in code (voar.site.mill) from the thesis' description",
            open_dem=_mill_dem,
        ),
        BuiltinSite(
            name="synthetic-blocks",
            description="Synthetic hills with two 10 m buildings (one turned 30 deg) and a 10 m tank "
            "(the reconstruction objective's test scene)",
            cell_m=0.5,
            margin_m=40.0,
            origin="generated in code (voar.site.blocks)",
            open_dem=_blocks_dem,
        ),
        BuiltinSite(
            name="synthetic-inspection",
            description="Synthetic swells with a 13.5 m block round an open courtyard, a water tower "
            "(7 m tank on legs, 15.5 m high) and trees beside them (tall structures, blocked wall views)",
            cell_m=0.5,
            margin_m=40.0,
            origin="generated in code (voar.site.inspection)",
            open_dem=_inspection_dem,
        ),
        BuiltinSite(
            name="minnesota-lidar",
            description="Bare-earth LiDAR DEM, gentle terrain, Minnesota",
            cell_m=1.0,
            margin_m=45.0,
            origin="lidar 0.8.4 sample data (MIT)",
            open_dem=lambda: _vendored("dem_minnesota_lidar_1m_epsg26915.tif"),
            aoi_path="aoi_minnesota.geojson",
        ),
        BuiltinSite(
            name="amsterdam-ahn3",
            description="AHN3 LiDAR surface model with buildings up to 21 m, Amsterdam",
            cell_m=0.5,
            margin_m=5.0,
            origin="AHN3 (CC0)",
            open_dem=lambda: _vendored("dsm_amsterdam_ahn3_0p5m_epsg28992.tif"),
            aoi_path="aoi_amsterdam.geojson",
        ),
        BuiltinSite(
            name="jacksboro-srtm",
            description="SRTM 3-arc-second DEM of the Jacksboro fault, Tennessee (geographic CRS, large area)",
            cell_m=30.0,
            margin_m=300.0,
            origin="SRTM via matplotlib sample data (public domain)",
            open_dem=lambda: _vendored("dem_jacksboro_srtm3_epsg4326.tif"),
            aoi_path="aoi_jacksboro.geojson",
        ),
    )
}


def builtin_site(name: str) -> BuiltinSite:
    """Look up a built-in site by name."""
    try:
        return BUILTIN_SITES[name]
    except KeyError:
        close = difflib.get_close_matches(name, list(BUILTIN_SITES), n=1)
        hint = f"did you mean '{close[0]}'?" if close else "run `voar sites` for the list"
        raise SiteError(f"There is no built-in site '{name}': {hint}") from None


def builtin_aoi(site: BuiltinSite) -> Aoi:
    """The built-in site's AOI as an ``Aoi``."""
    from voar.site.aoi import Aoi, load_aoi

    if site.aoi_path is None and site.name == "synthetic-blocks":
        return Aoi(polygon=blocks_aoi_lonlat(), name=site.name, source="voar.site.blocks", note="built-in AOI")
    if site.aoi_path is None and site.name == "synthetic-inspection":
        return Aoi(polygon=inspection_aoi_lonlat(), name=site.name, source="voar.site.inspection", note="built-in AOI")
    if site.aoi_path is None:
        return Aoi(polygon=mill_aoi_lonlat(), name=site.name, source="voar.site.mill", note="built-in AOI")
    return load_aoi(_data_file(site.aoi_path))
