"""The site picture: hillshade, AOI, surface samples (walls marked), scale bar and north arrow."""

from __future__ import annotations

import math
import os
from typing import TYPE_CHECKING, Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.colors import LightSource  # noqa: E402
from matplotlib.image import AxesImage  # noqa: E402

from voar.fileio import atomic_path  # noqa: E402
from voar.site.samples import KIND_ROOF, KIND_WALL  # noqa: E402

if TYPE_CHECKING:
    import shapely

    from voar.site import Site
    from voar.site.terrain import TerrainGrid


def hillshade_axes(ax: Axes, terrain: TerrainGrid, alpha: float = 1.0) -> AxesImage:
    """Draw the terrain as a coloured hillshade in local metres; returns the image."""
    z = terrain.heights_m
    ls = LightSource(azdeg=315, altdeg=45)
    rgb = ls.shade(z, cmap=plt.get_cmap("gist_earth"), vert_exag=1.0, dx=terrain.cell_m, dy=terrain.cell_m, blend_mode="soft")
    xmin, ymin, xmax, ymax = terrain.bounds_m
    h = terrain.cell_m / 2
    image = ax.imshow(rgb, extent=(xmin - h, xmax + h, ymin - h, ymax + h), origin="upper", alpha=alpha, interpolation="nearest")
    hatch_unknown(ax, terrain)
    return image


def hatch_unknown(ax: Axes, terrain: TerrainGrid, zorder: float = 3.0) -> None:
    """Hatch the nodes whose height the raster does not give (beyond it, or a hole left out)."""
    if terrain.state is None or terrain.known.all():
        return
    unknown = (~terrain.known).astype(np.float64)
    ax.contourf(terrain.xs_m, terrain.ys_m, unknown, levels=[0.5, 1.5], colors="none", hatches=["////"], zorder=zorder)
    # An empty patch carries the hatch into the legend.
    ax.fill([], [], facecolor="none", edgecolor="black", hatch="////", label="terrain not known")


def draw_aoi(ax: Axes, aoi_local: shapely.Geometry, **style: Any) -> None:
    geoms = getattr(aoi_local, "geoms", [aoi_local])
    line: dict[str, Any] = {"color": "black", "lw": 1.6} | style
    for poly in geoms:
        for ring in [poly.exterior, *poly.interiors]:
            x, y = ring.xy
            ax.plot(x, y, **line)


def scale_bar(ax: Axes, terrain: TerrainGrid) -> None:
    """A round-number scale bar in the lower left, about a fifth of the width."""
    xmin, ymin, xmax, ymax = terrain.bounds_m
    width = xmax - xmin
    raw = width / 5
    mag = 10 ** math.floor(math.log10(raw))
    length = max(m * mag for m in (1, 2, 5) if m * mag <= raw)
    x0, y0 = xmin + 0.05 * width, ymin + 0.05 * (ymax - ymin)
    ax.plot([x0, x0 + length], [y0, y0], color="black", lw=4, solid_capstyle="butt")
    ax.plot([x0, x0 + length], [y0, y0], color="white", lw=2, solid_capstyle="butt")
    label = f"{length:g} m" if length < 1000 else f"{length / 1000:g} km"
    ax.text(x0 + length / 2, y0 + 0.02 * (ymax - ymin), label, ha="center", va="bottom", fontsize=9, weight="bold")


def north_arrow(ax: Axes, terrain: TerrainGrid) -> None:
    xmin, ymin, xmax, ymax = terrain.bounds_m
    x = xmax - 0.07 * (xmax - xmin)
    y0, y1 = ymax - 0.16 * (ymax - ymin), ymax - 0.05 * (ymax - ymin)
    ax.annotate("", xy=(x, y1), xytext=(x, y0), arrowprops=dict(facecolor="black", width=4, headwidth=12))
    ax.text(x, y1, "N", ha="center", va="bottom", fontsize=12, weight="bold")


def plot_site(site: Site, path: str | os.PathLike, max_points: int = 60_000) -> None:
    """Write the site picture (PNG) atomically."""
    fig, ax = plt.subplots(figsize=(9, 8), dpi=110)
    hillshade_axes(ax, site.terrain)
    s = site.samples
    rng = np.random.default_rng(0)
    ground = np.nonzero(s.kind != KIND_WALL)[0]
    if ground.size > max_points:
        ground = np.sort(rng.choice(ground, max_points, replace=False))
    roof = ground[s.kind[ground] == KIND_ROOF]
    size = max(0.5, 3.0 * 150.0 / max(site.terrain.shape))
    ax.scatter(s.xyz[ground, 0], s.xyz[ground, 1], s=size * 0.3, c="white", alpha=0.08, lw=0, label="ground samples")
    if roof.size:
        ax.scatter(s.xyz[roof, 0], s.xyz[roof, 1], s=size, c="gold", alpha=0.8, lw=0, label="roof samples")
    wall = s.kind == KIND_WALL
    if wall.any():
        ax.scatter(s.xyz[wall, 0], s.xyz[wall, 1], s=size * 1.5, c="red", lw=0, label="wall samples")
    draw_aoi(ax, site.aoi_local, label="AOI")
    scale_bar(ax, site.terrain)
    north_arrow(ax, site.terrain)
    counts = s.counts_by_kind()
    zmin, zmax = float(site.terrain.heights_m.min()), float(site.terrain.heights_m.max())
    ax.set_title(
        f"{site.name} — EPSG:{site.frame.epsg}, {site.terrain.cell_m:g} m cells, heights {zmin:.0f}–{zmax:.0f} m\n"
        f"{s.n:,} samples: {counts['ground']:,} ground, {counts['roof']:,} roof, {counts['wall']:,} wall",
        fontsize=10,
    )
    ax.set_xlabel("easting (m)")
    ax.set_ylabel("northing (m)")
    ax.set_aspect("equal")
    ax.ticklabel_format(useOffset=False, style="plain")
    ax.legend(loc="lower right", fontsize=8, markerscale=4, framealpha=0.8)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
