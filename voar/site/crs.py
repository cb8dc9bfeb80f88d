"""The local frame every optimisation runs in: the UTM zone (WGS84) of the AOI centroid.

x east, y north, metres.  A site that straddles a zone border keeps the centroid's zone (the
distortion a few kilometres past the border is far below a drone survey's tolerances).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
import numpy.typing as npt
from pyproj import CRS, Transformer

WGS84 = CRS.from_epsg(4326)


def utm_epsg_for(lon_deg: float, lat_deg: float) -> int:
    """EPSG code of the WGS84 UTM zone that contains a point (326zz north, 327zz south).

    Uses pyproj's UTM zone query, so the Norway and Svalbard exceptions are honoured.
    """
    from pyproj.aoi import AreaOfInterest
    from pyproj.database import query_utm_crs_info

    infos = query_utm_crs_info(
        datum_name="WGS 84",
        area_of_interest=AreaOfInterest(lon_deg, lat_deg, lon_deg, lat_deg),
    )
    south = lat_deg < 0
    for info in infos:
        code = int(info.code)
        if (code // 100 == 327) == south and code // 100 in (326, 327):
            return code
    zone = int((lon_deg + 180.0) // 6.0) % 60 + 1
    return (32700 if south else 32600) + zone


@dataclass(frozen=True)
class LocalFrame:
    """A projected metric frame (normally a WGS84 UTM zone) with lon/lat converters.

    Pickles as its EPSG code; the pyproj transformers are rebuilt on first use.
    """

    epsg: int
    _cache: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    @classmethod
    def for_lonlat(cls, lon_deg: float, lat_deg: float) -> LocalFrame:
        """The UTM frame of the zone holding (lon, lat)."""
        return cls(utm_epsg_for(lon_deg, lat_deg))

    @cached_property
    def crs(self) -> CRS:
        return CRS.from_epsg(self.epsg)

    @property
    def name(self) -> str:
        return self.crs.name

    def _transformer(self, forward: bool) -> Transformer:
        key = "fwd" if forward else "inv"
        if key not in self._cache:
            src, dst = (WGS84, self.crs) if forward else (self.crs, WGS84)
            self._cache[key] = Transformer.from_crs(src, dst, always_xy=True)
        return self._cache[key]

    def to_local(self, lon_deg: npt.ArrayLike, lat_deg: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """WGS84 lon/lat (degrees) -> local x, y (metres)."""
        x, y = self._transformer(True).transform(np.asarray(lon_deg, float), np.asarray(lat_deg, float))
        return np.asarray(x), np.asarray(y)

    def to_lonlat(self, x_m: npt.ArrayLike, y_m: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Local x, y (metres) -> WGS84 lon/lat (degrees)."""
        lon, lat = self._transformer(False).transform(np.asarray(x_m, float), np.asarray(y_m, float))
        return np.asarray(lon), np.asarray(lat)

    def __getstate__(self) -> dict[str, int]:
        return {"epsg": self.epsg}

    def __setstate__(self, state: Mapping[str, Any]) -> None:
        object.__setattr__(self, "epsg", state["epsg"])
        object.__setattr__(self, "_cache", {})
