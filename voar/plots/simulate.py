"""The error map of a simulated reconstruction: each point, seen from above, coloured by its
distance to the true surface (``voar.simulate.measure.accuracy``).

A dense cloud holds millions of points; at most ``MAX_POINTS`` are drawn (a seeded, uniform
subset, so the picture is the same on every run) and the worst are drawn last, on top, so a
patch of bad points is not painted over by the good ones around it.  The summary line is
computed over every point, not over the subset.
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import numpy.typing as npt  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.colors import Normalize  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from voar.errors import SimulateError  # noqa: E402
from voar.fileio import atomic_path  # noqa: E402
from voar.plots.site import draw_aoi  # noqa: E402

if TYPE_CHECKING:
    import shapely

__all__ = ["plot_error_map"]

#: Most points drawn; a uniform seeded subset beyond that.
MAX_POINTS = 300_000
#: Colour map of the distance (low = dark, high = bright, readable in grey too).
ERROR_CMAP = "viridis"


def plot_error_map(
    points_xyz: npt.ArrayLike,
    dist_m: npt.ArrayLike,
    aoi_local: shapely.Geometry | None,
    path: str | os.PathLike,
    title: str = "",
    vmax_m: float = 0.2,
) -> None:
    """Write the top-down error map of a reconstructed cloud (PNG) atomically.

    Parameters
    ----------
    points_xyz : (n, 3) float
        Reconstructed points, local metres (only x and y are drawn).
    dist_m : (n,) float
        Distance of each point to the true surface, metres (``Accuracy.dist_m``; a signed
        distance is drawn by its magnitude).
    aoi_local : shapely geometry or None
        The AOI in local metres, drawn as an outline.
    path : path-like
        Where the PNG goes.
    title : str
        First line of the figure title (default: "Reconstruction error").
    vmax_m : float
        Top of the colour scale, metres; farther points get its colour (the bar's arrow).

    Raises
    ------
    SimulateError
        If the arrays do not match or ``vmax_m`` is not a positive number.
    """
    xyz = np.asarray(points_xyz, dtype=np.float64)
    dist = np.abs(np.asarray(dist_m, dtype=np.float64))
    if xyz.ndim != 2 or xyz.shape[1] != 3:
        raise SimulateError(f"points_xyz has shape {xyz.shape}: pass (n, 3) x, y, z in local metres.")
    if dist.shape != (xyz.shape[0],):
        raise SimulateError(
            f"dist_m has shape {dist.shape} for {xyz.shape[0]:,} points: pass one distance per point (Accuracy.dist_m of the same cloud)."
        )
    if not (isinstance(vmax_m, (int, float, np.integer, np.floating)) and np.isfinite(vmax_m) and vmax_m > 0):
        raise SimulateError(f"vmax_m is {vmax_m!r}: give the top of the colour scale as a positive distance in metres.")
    finite = np.isfinite(dist) & np.all(np.isfinite(xyz), axis=1)
    xyz, dist = xyz[finite], dist[finite]
    n_all = dist.shape[0]
    drawn = np.arange(n_all)
    if n_all > MAX_POINTS:
        drawn = np.sort(np.random.default_rng(0).choice(n_all, MAX_POINTS, replace=False))
    drawn = drawn[np.argsort(dist[drawn], kind="stable")]

    lo, hi = _extent(xyz[:, :2], aoi_local)
    aspect = (hi[1] - lo[1]) / max(hi[0] - lo[0], 1e-9)
    height_in = min(11.0, max(5.5, 8.0 * aspect + 1.4))
    fig, ax = plt.subplots(figsize=(10.0, height_in), dpi=110, layout="constrained")
    try:
        norm = Normalize(0.0, 100.0 * float(vmax_m))
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal")
        mappable = ax.scatter(
            xyz[drawn, 0],
            xyz[drawn, 1],
            c=100.0 * dist[drawn],
            cmap=ERROR_CMAP,
            norm=norm,
            s=1.0,
            marker="s",
            linewidths=0,
            rasterized=True,
            zorder=2,
        )
        if aoi_local is not None:
            draw_aoi(ax, aoi_local, zorder=4, label="AOI")
            ax.legend(loc="upper right", fontsize=8.5, framealpha=0.9)
        bar = fig.colorbar(mappable, ax=ax, shrink=0.9, pad=0.015, aspect=32, extend="max")
        bar.set_label("distance to the true surface (cm)", fontsize=9)
        ax.set_xlabel("easting (m)")
        ax.set_ylabel("northing (m)")
        ax.ticklabel_format(useOffset=False, style="plain")
        ax.set_facecolor("0.92")
        fig.suptitle(
            (title or "Reconstruction error") + "\n" + _summary_line(dist, drawn.shape[0]),
            fontsize=11,
            bbox=dict(boxstyle="round,pad=0.4", facecolor="white", edgecolor="0.6"),
        )
        # Markers sized after layout so the drawn points about tile the area they cover.
        fig.draw_without_rendering()
        mappable.set_sizes([_marker_size_pt2(ax, fig, xyz[drawn, :2])])
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format="png")
    finally:
        plt.close(fig)


def _marker_size_pt2(ax: Axes, fig: Figure, xy: npt.NDArray[np.float64]) -> float:
    """Square marker area (pt^2) at which the points' bounding box is about covered twice."""
    if xy.shape[0] == 0:
        return 1.0
    box = ax.get_window_extent()
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    pt_per_m = min(box.width / (x1 - x0), box.height / (y1 - y0)) * 72.0 / fig.dpi
    span = np.maximum(xy.max(axis=0) - xy.min(axis=0), 1e-3)
    area_pt2 = float(span[0] * span[1]) * pt_per_m**2
    return float(np.clip(2.0 * area_pt2 / xy.shape[0], 0.25, 36.0))


def _extent(xy: npt.NDArray[np.float64], aoi_local: shapely.Geometry | None) -> tuple[np.ndarray, np.ndarray]:
    """Plan bounds of the points and the AOI, with a small margin."""
    boxes = []
    if xy.shape[0]:
        boxes.append((xy.min(axis=0), xy.max(axis=0)))
    if aoi_local is not None and not aoi_local.is_empty:
        xmin, ymin, xmax, ymax = aoi_local.bounds
        boxes.append((np.array([xmin, ymin]), np.array([xmax, ymax])))
    if not boxes:
        return np.array([-1.0, -1.0]), np.array([1.0, 1.0])
    lo = np.min([b[0] for b in boxes], axis=0)
    hi = np.max([b[1] for b in boxes], axis=0)
    pad = np.maximum(0.03 * (hi - lo), 0.5)
    return lo - pad, hi + pad


def _summary_line(dist: np.ndarray, n_drawn: int) -> str:
    if dist.shape[0] == 0:
        return "no points"
    median, p95 = np.percentile(dist, [50.0, 95.0])
    drawn = f" ({n_drawn:,} drawn)" if n_drawn < dist.shape[0] else ""
    return (
        f"{dist.shape[0]:,} points{drawn} · median {100.0 * median:.1f} cm · 95th percentile {100.0 * p95:.1f} cm"
        f" · RMS {100.0 * np.sqrt(np.mean(dist * dist)):.1f} cm"
    )
