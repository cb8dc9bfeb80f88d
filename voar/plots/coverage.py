"""The coverage map: how many cameras see each surface sample, in plan and as a histogram.

The plan view puts the ground and roof samples on their terrain grid nodes and draws them as
one raster (relief-shaded, over the site hillshade), so the figure costs the same for 4 000 or
4 000 000 samples and nothing is subsampled away.  Where the grid has more nodes than the
figure has pixels, each pixel shows the *worst* node of its block: a single unseen node must
not vanish in the downsampling.  Wall samples are stacked up vertical faces and overlap in
plan, so they are grouped by plan location and each location is drawn once, with the minimum
views of the samples there, as an edged square on top of the raster.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from typing import TYPE_CHECKING

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import numpy.typing as npt  # noqa: E402
from matplotlib.artist import Artist  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402
from matplotlib.colors import BoundaryNorm, Colormap, LightSource, ListedColormap, Normalize, to_rgba  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

from voar.errors import ConfigError  # noqa: E402
from voar.fileio import atomic_path  # noqa: E402
from voar.plots.site import draw_aoi, hillshade_axes, north_arrow, scale_bar  # noqa: E402
from voar.site.samples import KIND_WALL  # noqa: E402

if TYPE_CHECKING:
    from voar.site import Site
    from voar.site.terrain import TerrainGrid

__all__ = ["plot_coverage", "views_colormap"]

#: The colour scale runs 0, 1, ..., cap - 1, "cap+"; cap is at least this.
VIEWS_CAP_MIN = 10
#: Longest side (in raster pixels) of the ground/roof raster before nodes are merged in blocks.
MAX_RASTER_PX = 1000
#: Smallest wall marker, in points; wall locations are merged until a marker is this wide.
MIN_WALL_MARKER_PT = 3.5
#: Opacity of the site hillshade under (and around) the coverage raster.
HILLSHADE_ALPHA = 0.45
#: Views == 0: nobody sees the sample.
UNSEEN_COLOR = "#141414"
#: The title box wraps its summary line beyond this many characters.
SUMMARY_LINE_CHARS = 150
#: A pose whose pitch is within this of -90 degrees is drawn as nadir (no heading tick).
NADIR_TOL_DEG = 1.0


def plot_coverage(
    site: Site,
    views: np.ndarray,
    min_views: int,
    path: str | os.PathLike,
    poses: np.ndarray | None = None,
    title: str = "",
    metrics: dict | None = None,
) -> None:
    """Write the coverage map of a camera network (PNG) atomically.

    Parameters
    ----------
    site : voar.site.Site
        The site the network was evaluated on.
    views : (n_samples,) int
        Number of cameras that see each sample of ``site.samples`` (same order).
    min_views : int
        Views a sample needs to count as covered (``fitness.min_views``); drawn as the
        boundary between the warm and cool colours and as a line on the histogram.
    path : path-like
        Where the PNG goes.
    poses : (n_cam, 5) float, optional
        Camera poses x_m, y_m, z_m (local frame), yaw_deg (clockwise from north), pitch_deg
        (-90 = nadir).  Drawn as dots; oblique cameras get a tick towards their heading whose
        length grows with the horizontal share of the view direction.
    title : str
        First line of the figure title (default: "Coverage — <site name>").
    metrics : dict, optional
        Scalars shown in the title box, e.g. ``{"coverage": 0.93, "functional_coverage": 0.81}``;
        values in [0, 1] under keys naming a coverage, share or ratio are shown as percentages.

    Raises
    ------
    ConfigError
        If ``views``, ``min_views`` or ``poses`` do not fit the site.
    """
    samples = site.samples
    views = _check_views(views, samples.n)
    min_views = _check_min_views(min_views)
    poses = _check_poses(poses)
    cap = max(VIEWS_CAP_MIN, min_views + 2)
    cmap, norm = views_colormap(min_views, cap)
    terrain = site.terrain
    is_wall = samples.kind == KIND_WALL

    xmin, ymin, xmax, ymax = terrain.bounds_m
    # The plan keeps the site's proportions; the figure height follows it within reason.
    height_in = min(11.0, max(6.5, 8.2 * (ymax - ymin) / max(xmax - xmin, 1e-9) + 1.2))
    fig = plt.figure(figsize=(15.5, height_in), dpi=110, layout="constrained")
    try:
        grid = fig.add_gridspec(1, 2, width_ratios=[2.4, 1.0])
        ax = fig.add_subplot(grid[0, 0])
        hax = fig.add_subplot(grid[0, 1])

        # Washed out, so the terrain's own colours are not read as coverage colours.
        hillshade_axes(ax, terrain, alpha=HILLSHADE_ALPHA)
        block = max(1, math.ceil(max(terrain.shape) / MAX_RASTER_PX))
        surface = ~is_wall
        worst = worst_on_grid(samples.xyz[surface, 0], samples.xyz[surface, 1], views[surface], terrain, block)
        ax.imshow(
            _shaded_rgba(worst, terrain, block, cmap, norm),
            extent=_block_extent(terrain, block, worst.shape),
            origin="upper",
            interpolation="nearest",
            zorder=2,
        )
        draw_aoi(ax, site.aoi_local, zorder=4)
        half = terrain.cell_m / 2
        lo, hi = np.array([xmin - half, ymin - half]), np.array([xmax + half, ymax + half])
        if poses is not None and poses.shape[0]:
            # Cameras beyond the terrain (rare: wide oblique rings) stay on the map.
            pad = 0.02 * (hi - lo)
            lo = np.minimum(lo, poses[:, :2].min(axis=0) - pad)
            hi = np.maximum(hi, poses[:, :2].max(axis=0) + pad)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal")
        ax.set_xlabel("easting (m)")
        ax.set_ylabel("northing (m)")
        ax.ticklabel_format(useOffset=False, style="plain")
        merged = f" (each pixel: worst of {block}×{block} nodes)" if block > 1 else ""
        ax.set_title("plan: views per sample" + merged, fontsize=10)
        scale_bar(ax, terrain)
        north_arrow(ax, terrain)
        ax.legend(
            handles=_plan_legend(is_wall.any(), poses),
            loc="upper center",
            bbox_to_anchor=(0.5, -0.075),
            ncol=3,
            fontsize=8.5,
            frameon=False,
        )

        _colorbar(fig, ax, cmap, norm, min_views, cap)
        _histogram(hax, views, is_wall, samples.area_m2, min_views, cap, cmap, norm)
        title_line = title or f"Coverage — {site.name}"
        fig.suptitle(
            title_line + "\n" + _summary_line(views, min_views, poses, metrics),
            fontsize=11,
            bbox=dict(boxstyle="round,pad=0.4", facecolor="white", edgecolor="0.6"),
        )

        # Marker sizes depend on the final size of the plan axes, so lay the figure out first.
        fig.draw_without_rendering()
        pt_per_m = ax.get_window_extent().width * 72.0 / fig.dpi / (ax.get_xlim()[1] - ax.get_xlim()[0])
        if is_wall.any():
            _draw_walls(ax, samples.xyz[is_wall], views[is_wall], terrain, block, pt_per_m, cmap, norm)
        if poses is not None and poses.shape[0]:
            _draw_poses(ax, poses, xmax - xmin)

        with atomic_path(path) as tmp:
            fig.savefig(tmp, format="png")
    finally:
        plt.close(fig)


def views_colormap(min_views: int, cap: int) -> tuple[ListedColormap, BoundaryNorm]:
    """The discrete colour scale: 0 black, 1..min_views-1 warm, min_views..cap cool.

    Bin ``v`` spans ``[v - 0.5, v + 0.5)``; the last bin stands for ``cap`` views or more.
    """
    colors = [to_rgba(UNSEEN_COLOR)]
    n_warm = min_views - 1
    if n_warm:
        # Dark red for one view, fading to orange just below the threshold.
        colors += list(plt.get_cmap("YlOrRd")(np.linspace(0.85, 0.4, n_warm)))
    n_cool = cap - min_views + 1
    colors += list(plt.get_cmap("YlGnBu")(np.linspace(0.35, 1.0, n_cool)))
    cmap = ListedColormap(colors, name="voar_views")
    norm = BoundaryNorm(np.arange(-0.5, cap + 1.0), cmap.N)
    return cmap, norm


def worst_on_grid(
    x_m: npt.ArrayLike, y_m: npt.ArrayLike, views: npt.ArrayLike, terrain: TerrainGrid, block: int = 1
) -> npt.NDArray[np.float64]:
    """Minimum views per terrain node (or per ``block`` × ``block`` block of nodes).

    Parameters
    ----------
    x_m, y_m, views : (n,) arrays
        Sample positions (snapped to the nearest node) and their views.
    terrain : TerrainGrid
        The grid whose nodes the samples sit on.
    block : int
        Nodes merged per raster pixel along each axis.

    Returns
    -------
    (ceil(ny / block), ceil(nx / block)) float64
        Worst views there, NaN where no sample lies.
    """
    ny, nx = terrain.shape
    nby, nbx = -(-ny // block), -(-nx // block)
    col = np.clip(np.rint((np.asarray(x_m) - terrain.x0_m) / terrain.cell_m), 0, nx - 1).astype(np.intp) // block
    row = np.clip(np.rint((terrain.y0_m - np.asarray(y_m)) / terrain.cell_m), 0, ny - 1).astype(np.intp) // block
    big = np.iinfo(np.int64).max
    least = np.full(nby * nbx, big, np.int64)
    np.minimum.at(least, row * nbx + col, np.asarray(views, np.int64))
    out = least.astype(np.float64)
    out[out == float(big)] = np.nan
    return out.reshape(nby, nbx)


def worst_per_location(
    xy_m: npt.NDArray[np.float64], views: npt.ArrayLike, origin_m: tuple[float, float], bin_m: float
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64]]:
    """Group points by square plan bins and keep the worst views of each bin.

    Wall samples lie on the grid edges between two nodes (``voar.site.samples``); bins whose
    edges sit on the nodes put every sample of one face crossing in one bin.  A small nudge
    keeps samples exactly on a bin edge (the node row or column) in the bin they start.

    Parameters
    ----------
    xy_m : (n, 2) float
        Plan positions.
    views : (n,) int
        Views per point.
    origin_m : (x, y)
        A node of the grid: bins run east and south from it.
    bin_m : float
        Bin side.

    Returns
    -------
    xy_m : (n_bins, 2) float64
        Mean position of the points in each occupied bin.
    worst : (n_bins,) int64
        Minimum views in the bin.
    """
    views = np.asarray(views, np.int64)
    if views.size == 0:
        return np.zeros((0, 2)), np.zeros(0, np.int64)
    nudge = 1e-6
    bx = np.floor((xy_m[:, 0] - origin_m[0]) / bin_m + nudge).astype(np.int64)
    by = np.floor((origin_m[1] - xy_m[:, 1]) / bin_m + nudge).astype(np.int64)
    _, label = np.unique(np.stack([bx, by], axis=1), axis=0, return_inverse=True)
    label = label.ravel()
    n = int(label.max()) + 1
    worst = np.full(n, np.iinfo(np.int64).max, np.int64)
    np.minimum.at(worst, label, views)
    count = np.bincount(label, minlength=n)
    mean = np.stack([np.bincount(label, xy_m[:, k], minlength=n) / count for k in (0, 1)], axis=1)
    return mean, worst


def _check_views(views: npt.ArrayLike, n_samples: int) -> npt.NDArray[np.int64]:
    arr = np.asarray(views)
    if arr.ndim != 1 or arr.shape[0] != n_samples:
        raise ConfigError(
            f"views has shape {arr.shape} but the site has {n_samples:,} surface samples: pass one view count "
            "per sample of site.samples, evaluated on this same site (same AOI and cell_m)."
        )
    if arr.dtype == bool:
        arr = arr.astype(np.int64)
    if not (np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.floating)):
        raise ConfigError(f"views has dtype {arr.dtype}, not a number: pass the integer count of cameras per sample.")
    if arr.size and not np.all(np.isfinite(arr)):
        raise ConfigError("views holds NaN or infinite values: pass the integer count of cameras per sample.")
    if arr.size and (arr != np.rint(arr)).any():
        bad = float(arr[arr != np.rint(arr)][0])
        raise ConfigError(f"views holds the fraction {bad:g}: pass the integer count of cameras per sample.")
    if arr.size and arr.min() < 0:
        raise ConfigError(f"views holds the negative count {arr.min():g}: a sample is seen by zero or more cameras.")
    return arr.astype(np.int64)


def _check_min_views(min_views: int | np.integer) -> int:
    if isinstance(min_views, bool) or not isinstance(min_views, (int, np.integer)) or min_views < 1:
        raise ConfigError(f"min_views is {min_views!r}: give a whole number of views of at least 1 (fitness.min_views).")
    return int(min_views)


def _check_poses(poses: npt.ArrayLike | None) -> npt.NDArray[np.float64] | None:
    if poses is None:
        return None
    arr = np.asarray(poses, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 5:
        raise ConfigError(f"poses has shape {arr.shape}: pass (n_cam, 5) rows of x_m, y_m, z_m, yaw_deg, pitch_deg.")
    if not np.all(np.isfinite(arr)):
        raise ConfigError("poses holds NaN or infinite values: every camera needs a finite position, yaw and pitch.")
    return arr


def _block_extent(terrain: TerrainGrid, block: int, shape: tuple[int, ...]) -> tuple[float, float, float, float]:
    """imshow extent of a block raster whose pixel (0, 0) starts at the north-west node."""
    c, half = terrain.cell_m, terrain.cell_m / 2
    nby, nbx = shape
    left, top = terrain.x0_m - half, terrain.y0_m + half
    return (left, left + nbx * block * c, top - nby * block * c, top)


def _shaded_rgba(
    worst: npt.NDArray[np.float64], terrain: TerrainGrid, block: int, cmap: Colormap, norm: Normalize
) -> npt.NDArray[np.float64]:
    """Colour the worst-views raster and give it the terrain's relief (soft light)."""
    rgba = cmap(norm(np.nan_to_num(worst, nan=0.0)))
    ls = LightSource(azdeg=315, altdeg=45)
    shade = ls.hillshade(terrain.heights_m, vert_exag=1.0, dx=terrain.cell_m, dy=terrain.cell_m)
    shade = _block_mean(shade, block)
    # Pull the shading towards mid-grey so relief shows without shifting the discrete colours far.
    shade = 0.5 + 0.45 * (shade - 0.5)
    rgba[..., :3] = ls.blend_soft_light(rgba[..., :3], shade[..., None])
    rgba[..., 3] = np.where(np.isnan(worst), 0.0, 1.0)
    return rgba


def _block_mean(a: npt.NDArray[np.float64], block: int) -> npt.NDArray[np.float64]:
    if block == 1:
        return a
    ny, nx = a.shape
    nby, nbx = -(-ny // block), -(-nx // block)
    padded = np.pad(a, ((0, nby * block - ny), (0, nbx * block - nx)), mode="edge")
    return padded.reshape(nby, block, nbx, block).mean(axis=(1, 3))


def _draw_walls(
    ax: Axes,
    xyz: npt.NDArray[np.float64],
    views: npt.NDArray[np.int64],
    terrain: TerrainGrid,
    block: int,
    pt_per_m: float,
    cmap: Colormap,
    norm: Normalize,
) -> None:
    """Wall locations as edged squares, worst views per location, worst drawn last (on top)."""
    min_bin_m = MIN_WALL_MARKER_PT / pt_per_m
    cells = max(block, math.ceil(min_bin_m / terrain.cell_m))
    bin_m = cells * terrain.cell_m
    xy, worst = worst_per_location(xyz[:, :2], views, (terrain.x0_m, terrain.y0_m), bin_m)
    order = np.argsort(-worst, kind="stable")
    side_pt = max(MIN_WALL_MARKER_PT, 0.85 * bin_m * pt_per_m)
    ax.scatter(
        xy[order, 0],
        xy[order, 1],
        c=worst[order],
        cmap=cmap,
        norm=norm,
        s=side_pt**2,
        marker="s",
        edgecolors="black",
        linewidths=0.35 if side_pt < 5.0 else 0.6,
        zorder=5,
    )


def _draw_poses(ax: Axes, poses: npt.NDArray[np.float64], width_m: float) -> None:
    """Camera dots, plus a heading tick for oblique cameras (longer = more oblique)."""
    dot_pt = 4.0 if poses.shape[0] <= 400 else 2.5
    x, y, yaw, pitch = poses[:, 0], poses[:, 1], np.radians(poses[:, 3]), poses[:, 4]
    oblique = _is_oblique(pitch)
    if oblique.any():
        tick_m = 0.035 * width_m * np.maximum(np.cos(np.radians(pitch[oblique])), 0.3)
        x0, y0 = x[oblique], y[oblique]
        x1 = x0 + tick_m * np.sin(yaw[oblique])
        y1 = y0 + tick_m * np.cos(yaw[oblique])
        segs = np.stack([np.stack([x0, y0], axis=1), np.stack([x1, y1], axis=1)], axis=1)
        ax.add_collection(LineCollection(list(segs), colors="white", linewidths=2.2, zorder=6))
        ax.add_collection(LineCollection(list(segs), colors="black", linewidths=1.0, zorder=6))
    ax.scatter(x, y, s=dot_pt**2, c="white", edgecolors="black", linewidths=0.7, zorder=7)


def _is_oblique(pitch_deg: npt.NDArray[np.float64]) -> npt.NDArray[np.bool_]:
    return np.abs(np.asarray(pitch_deg) + 90.0) > NADIR_TOL_DEG


def _plan_legend(has_walls: bool | np.bool_, poses: npt.NDArray[np.float64] | None) -> list[Line2D]:
    handles = [Line2D([], [], color="black", lw=1.6, label="AOI")]
    if has_walls:
        handles.append(
            Line2D(
                [],
                [],
                marker="s",
                ls="",
                markerfacecolor="0.75",
                markeredgecolor="black",
                markersize=7,
                label="wall: worst views of the faces at that spot",
            )
        )
    if poses is not None and poses.shape[0]:
        oblique = _is_oblique(poses[:, 4]).any()
        label = f"camera ({poses.shape[0]:,})" + (", tick = heading of oblique view" if oblique else ", all nadir")
        handles.append(
            Line2D([], [], marker="o", ls="-" if oblique else "", color="black", markerfacecolor="white", markersize=5, label=label)
        )
    return handles


def _colorbar(fig: Figure, ax: Axes, cmap: Colormap, norm: Normalize, min_views: int, cap: int) -> None:
    mappable = plt.cm.ScalarMappable(norm=norm, cmap=cmap)
    bar = fig.colorbar(mappable, ax=ax, shrink=0.92, pad=0.015, aspect=32)
    step = 1 if cap <= 20 else math.ceil(cap / 20)
    ticks = [v for v in range(cap + 1) if v % step == 0 or v in (min_views, cap)]
    bar.set_ticks(ticks)
    bar.set_ticklabels([_bin_label(v, cap) for v in ticks])
    bar.ax.axhline(min_views - 0.5, color="black", lw=2.5)
    bar.ax.axhline(min_views - 0.5, color="white", lw=1.0)
    bar.set_label(f"views per sample (below the line: fewer than {min_views})", fontsize=9)


def _bin_label(v: int, cap: int) -> str:
    if v == 0:
        return "0 unseen"
    return f"{v}+" if v == cap else str(v)


def _histogram(
    hax: Axes,
    views: npt.NDArray[np.int64],
    is_wall: npt.NDArray[np.bool_],
    area_m2: npt.NDArray[np.float64],
    min_views: int,
    cap: int,
    cmap: Colormap,
    norm: Normalize,
) -> None:
    """Share of samples per view count, ground/roof and wall side by side."""
    bins = np.arange(cap + 1)
    colors = cmap(norm(bins))
    width = 0.4 if is_wall.any() else 0.8
    for mask, offset, hatch in ((~is_wall, 0.0, None), (is_wall, 0.42, "////")):
        if not mask.any():
            continue
        counts = np.bincount(np.minimum(views[mask], cap), minlength=cap + 1)
        share = 100.0 * counts / mask.sum()
        left = bins - 0.4 + offset
        hax.bar(left, share, width=width, align="edge", color=colors, edgecolor="black", linewidth=0.5, hatch=hatch)
    hax.axvspan(-0.6, min_views - 0.5, color="#d7301f", alpha=0.08, lw=0)
    hax.axvline(min_views - 0.5, color="black", ls="--", lw=1.2)
    # Headroom above the tallest bar for the share box.
    hax.set_ylim(0, max(hax.get_ylim()[1], 1.0) * 1.6)
    hax.set_xticks(bins, [_bin_label(int(v), cap).replace(" unseen", "") for v in bins])
    hax.set_xlim(-0.6, cap + 0.6)
    hax.set_xlabel("views (cameras seeing the sample)")
    hax.set_ylabel("share of samples of that kind (%)")
    hax.set_title("views per sample", fontsize=10)
    legend: list[Artist] = [Patch(facecolor="0.8", edgecolor="black", label=f"ground/roof ({int((~is_wall).sum()):,})")]
    if is_wall.any():
        legend.append(Patch(facecolor="0.8", edgecolor="black", hatch="////", label=f"wall ({int(is_wall.sum()):,})"))
    legend.append(Line2D([], [], color="black", ls="--", lw=1.2, label=f"min_views = {min_views}"))
    hax.legend(handles=legend, loc="upper left", fontsize=8, title="samples", title_fontsize=8, framealpha=0.9)
    ok = views >= min_views
    lines = [f"samples with ≥ {min_views} views"]
    for name, mask in (("ground/roof", ~is_wall), ("wall", is_wall), ("all", np.ones_like(ok))):
        if mask.any():
            lines.append(f"{name:<13}{100.0 * ok[mask].mean():6.1f} %")
    if area_m2.sum() > 0:
        lines.append(f"{'all, by area':<13}{100.0 * area_m2[ok].sum() / area_m2.sum():6.1f} %")
    if views.size:
        lines.append(f"{'unseen':<13}{100.0 * (views == 0).mean():6.1f} %")
    hax.text(
        0.97,
        0.97,
        "\n".join(lines),
        transform=hax.transAxes,
        ha="right",
        va="top",
        family="monospace",
        fontsize=8.5,
        bbox=dict(boxstyle="round,pad=0.4", facecolor="white", edgecolor="0.6", alpha=0.9),
    )


def _summary_line(
    views: npt.NDArray[np.int64], min_views: int, poses: npt.NDArray[np.float64] | None, metrics: Mapping[str, object] | None
) -> str:
    parts = []
    if poses is not None:
        parts.append(f"{poses.shape[0]:,} cameras")
    parts.append(f"{views.size:,} samples, need ≥ {min_views} views")
    for key, value in (metrics or {}).items():
        parts.append(f"{str(key).replace('_', ' ')} {_format_metric(str(key), value)}")
    lines = [parts[0]]
    for part in parts[1:]:
        if len(lines[-1]) + len(part) > SUMMARY_LINE_CHARS:
            lines.append(part)
        else:
            lines[-1] += " · " + part
    return "\n".join(lines)


def _format_metric(key: str, value: object) -> str:
    if isinstance(value, (bool, np.bool_)):
        return "yes" if value else "no"
    if isinstance(value, (int, np.integer)):
        return f"{int(value):,}"
    if isinstance(value, (float, np.floating)):
        v = float(value)
        if any(w in key.lower() for w in ("coverage", "share", "ratio", "fraction")) and 0.0 <= v <= 1.0:
            return f"{100.0 * v:.1f} %"
        return f"{v:.4g}"
    return str(value)
