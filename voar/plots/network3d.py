"""The camera network in 3D: terrain surface, AOI outline and cameras, first vs last generation.

After the thesis' fig. 5.2.  The terrain is a shaded surface (downsampled to at most
``MAX_SURFACE_NODES`` nodes a side), the AOI outline is draped on it, and each camera is a
marker coloured by its height above the ground under it, with a short line along its viewing
direction.  With ``first_poses`` the best network of the first generation and of the last are
drawn side by side from the same viewpoint, on the same axes limits and colour scale.

Horizontal axes run in metres from the terrain's south-west node, so the tick labels stay
short; heights stay absolute (the DEM's datum, as the poses).  Flat sites get a modest vertical
exaggeration, stated in the title, so the relief and the flying heights can be read.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable
from typing import TYPE_CHECKING, cast

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import numpy.typing as npt  # noqa: E402
import shapely  # noqa: E402
from matplotlib.colors import LightSource, Normalize  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402
from mpl_toolkits.mplot3d import Axes3D  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection  # noqa: E402

from voar.errors import ConfigError  # noqa: E402
from voar.fileio import atomic_path  # noqa: E402

if TYPE_CHECKING:
    from voar.site import Site
    from voar.site.terrain import TerrainGrid

__all__ = ["plot_network_3d", "forward_vectors", "view_line_ends", "vertical_exaggeration"]

#: Most surface nodes along either axis; the terrain is strided down to this.
MAX_SURFACE_NODES = 150
#: The vertical extent is drawn at least this share of the horizontal one ...
MIN_VERTICAL_SHARE = 0.15
#: ... by exaggerating heights, up to this factor.
MAX_EXAGGERATION = 3.0
#: Viewing-direction lines are this share of the site's larger horizontal side.
VIEW_LINE_SHARE = 0.05
#: Both panels are seen from here (degrees).
VIEW_ELEV_DEG, VIEW_AZIM_DEG = 32.0, -60.0
CAMERA_CMAP = "plasma"
#: Networks up to this many cameras get a dotted drop line from each camera to the ground.
DROP_LINES_UP_TO = 250


def plot_network_3d(
    site: Site,
    first_poses: np.ndarray | None,
    last_poses: np.ndarray,
    path: str | os.PathLike,
    title: str = "",
) -> None:
    """Write the 3D view of a camera network (PNG) atomically.

    Parameters
    ----------
    site : voar.site.Site
        Its ``terrain`` (TerrainGrid), ``aoi_local`` and ``name`` are drawn.
    first_poses : (n_first, 5) float or None
        Best network of the first generation; None draws only ``last_poses``.
    last_poses : (n_last, 5) float
        Best network of the last generation.  Rows are x_m, y_m, z_m (local frame, absolute,
        same vertical datum as the terrain), yaw_deg (clockwise from north), pitch_deg
        (-90 = nadir).
    path : path-like
        Where the PNG goes.
    title : str
        First line of the figure title (default: "Camera network — <site name>").

    Raises
    ------
    ConfigError
        If a pose array is not (n, 5) or holds NaN or infinite values.  Nothing is written.
    """
    last = _check_poses(last_poses, "last_poses")
    first = None if first_poses is None else _check_poses(first_poses, "first_poses")
    terrain = site.terrain
    panels = (
        [("last generation (best)", last)]
        if first is None
        else [
            ("first generation (best)", first),
            ("last generation (best)", last),
        ]
    )
    all_poses = np.concatenate([p for _, p in panels])
    agl = [p[:, 2] - terrain.height_at(p[:, 0], p[:, 1]) for _, p in panels]
    all_agl = np.concatenate(agl)

    xmin, ymin, xmax, ymax = terrain.bounds_m
    size_m = max(xmax - xmin, ymax - ymin)
    line_m = VIEW_LINE_SHARE * size_m
    # One box for every panel: terrain and cameras (view lines are kept inside it below).
    z = terrain.heights_m
    lo = np.array([xmin, ymin, float(z.min())])
    hi = np.array([xmax, ymax, float(z.max())])
    if all_poses.shape[0]:
        lo, hi = np.minimum(lo, all_poses[:, :3].min(axis=0)), np.maximum(hi, all_poses[:, :3].max(axis=0))
    hi[2] = max(hi[2], lo[2] + 1.0)
    exag = vertical_exaggeration(hi - lo)
    ends = [view_line_ends(p, a, line_m, exag) for (_, p), a in zip(panels, agl)]
    origin = np.array([xmin, ymin, 0.0])

    if all_agl.size:
        a_lo, a_hi = float(all_agl.min()), float(all_agl.max())
        if a_hi - a_lo < 1.0:
            a_lo, a_hi = a_lo - 0.5, a_hi + 0.5
        norm = Normalize(a_lo, a_hi)
    else:
        norm = Normalize(0.0, 1.0)
    cmap = plt.get_cmap(CAMERA_CMAP)

    xs, ys, zs = _surface_grid(terrain)
    rgb = _surface_colors(zs, xs, ys)
    aoi_lines = _draped_aoi(site.aoi_local, terrain, lift_m=0.004 * (hi[2] - lo[2]))

    two = len(panels) == 2
    fig = plt.figure(figsize=(17.0, 7.6) if two else (10.5, 8.4), dpi=110)
    try:
        # Fixed rectangles, stretched up under the titles: 3D axes keep a wide margin round their box.
        width = 0.445 if two else 0.84
        for k, (label, poses) in enumerate(panels):
            rect = (k * 0.45, -0.05, width, 0.95)
            # computed_zorder off: terrain, then AOI, then view lines, then cameras, always on top.
            ax = cast(Axes3D, fig.add_axes(rect, projection="3d", computed_zorder=False))
            ax.set_facecolor((1.0, 1.0, 1.0, 0.0))
            draw_terrain_surface(ax, xs - origin[0], ys - origin[1], zs, rgb)
            for ring in aoi_lines:
                ax.plot(ring[:, 0] - origin[0], ring[:, 1] - origin[1], ring[:, 2], color="black", lw=2.0, zorder=2)
                ax.plot(ring[:, 0] - origin[0], ring[:, 1] - origin[1], ring[:, 2], color="white", lw=0.7, zorder=2)
            if poses.shape[0]:
                colors = cmap(norm(agl[k]))
                if poses.shape[0] <= DROP_LINES_UP_TO:
                    ground = poses[:, :3].copy()
                    ground[:, 2] -= agl[k]
                    drops = np.stack([poses[:, :3], ground], axis=1) - origin
                    ax.add_collection3d(
                        Line3DCollection(drops, colors="white", linewidths=0.5, alpha=0.6, linestyles=(0, (2, 2)), zorder=3)
                    )
                segs = np.stack([poses[:, :3], ends[k]], axis=1) - origin
                lw = 1.2 if poses.shape[0] <= 300 else 0.7
                ax.add_collection3d(Line3DCollection(segs, colors="0.08", linewidths=lw, zorder=3))
                ax.scatter(
                    poses[:, 0] - origin[0],
                    poses[:, 1] - origin[1],
                    poses[:, 2],
                    c=colors,
                    s=22 if poses.shape[0] <= 300 else 9,
                    edgecolors="black",
                    linewidths=0.4,
                    depthshade=False,
                    zorder=4,
                )
            frame_axes(ax, lo, hi, origin, exag, xmin, ymin)
            ax.set_title(f"{label}\n{_panel_line(poses, agl[k])}", fontsize=10, y=0.93)

        if all_agl.size:
            bar_ax = fig.add_axes((0.94 if two else 0.885, 0.2, 0.012, 0.5))
            bar = fig.colorbar(plt.cm.ScalarMappable(norm=norm, cmap=cmap), cax=bar_ax)
            bar.set_label("camera height above ground (m)", fontsize=9)

        step = _stride(terrain)
        notes = [f"terrain {terrain.cell_m:g} m cells" + (f", drawn every {step} nodes" if step > 1 else "")]
        if exag > 1.0:
            notes.append(f"heights exaggerated ×{exag:g}")
        notes.append("AOI outline black")
        if all_poses.shape[0]:
            notes.append(f"dark line = viewing direction (≤{line_m:.0f} m as drawn)")
        if any(p.shape[0] and p.shape[0] <= DROP_LINES_UP_TO for _, p in panels):
            notes.append("dotted = drop to ground")
        fig.suptitle((title or f"Camera network — {site.name}") + "\n" + "; ".join(notes), fontsize=11)
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format="png")
    finally:
        plt.close(fig)


def forward_vectors(yaw_deg: npt.ArrayLike, pitch_deg: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Unit viewing directions in the local frame (x east, y north, z up).

    ``f = (sin yaw cos pitch, cos yaw cos pitch, sin pitch)`` with yaw clockwise from north and
    pitch -90 for nadir.

    Parameters
    ----------
    yaw_deg, pitch_deg : (n,) float

    Returns
    -------
    (n, 3) float64
    """
    yaw = np.radians(np.asarray(yaw_deg, np.float64))
    pitch = np.radians(np.asarray(pitch_deg, np.float64))
    return np.stack([np.sin(yaw) * np.cos(pitch), np.cos(yaw) * np.cos(pitch), np.sin(pitch)], axis=-1)


def view_line_ends(poses: npt.NDArray[np.float64], agl_m: npt.NDArray[np.float64], length_m: float, exag: float) -> npt.NDArray[np.float64]:
    """Far ends of the viewing-direction lines, as drawn with heights exaggerated ``exag`` times.

    Each line runs along the forward vector (``forward_vectors``) and is scaled so that it is
    ``length_m`` long *on the exaggerated drawing*; a downward line is shortened further to
    stop above the ground level under its camera (at most 80 % of the height above ground), so
    no line seems to pierce the terrain.

    Parameters
    ----------
    poses : (n, 5) float
    agl_m : (n,) float
        Height of each camera above the ground below it.
    length_m : float
    exag : float
        Vertical exaggeration of the drawing (1 = none).

    Returns
    -------
    (n, 3) float64
    """
    f = forward_vectors(poses[:, 3], poses[:, 4])
    drawn = np.sqrt(f[:, 0] ** 2 + f[:, 1] ** 2 + (exag * f[:, 2]) ** 2)
    scale = length_m / np.maximum(drawn, 1e-12)
    down = f[:, 2] < -1e-9
    room = 0.8 * np.maximum(agl_m, 0.0)
    scale[down] = np.minimum(scale[down], room[down] / -f[down, 2])
    return poses[:, :3] + scale[:, None] * f


def vertical_exaggeration(extent_m: Iterable[float]) -> float:
    """Factor (1 or more, in half steps) that makes the drawn height at least ``MIN_VERTICAL_SHARE``
    of the larger horizontal side, capped at ``MAX_EXAGGERATION``.

    Parameters
    ----------
    extent_m : (3,) float
        Box size east, north, up.
    """
    dx, dy, dz = (float(v) for v in extent_m)
    need = MIN_VERTICAL_SHARE * max(dx, dy) / max(dz, 1e-9)
    if need <= 1.0:
        return 1.0
    return min(MAX_EXAGGERATION, math.ceil(need * 2.0) / 2.0)


def _check_poses(poses: npt.ArrayLike, name: str) -> npt.NDArray[np.float64]:
    try:
        arr = np.asarray(poses, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{name} is not a numeric array: pass (n_cam, 5) rows of x_m, y_m, z_m, yaw_deg, pitch_deg.") from exc
    if arr.ndim != 2 or arr.shape[1] != 5:
        raise ConfigError(f"{name} has shape {arr.shape}: pass (n_cam, 5) rows of x_m, y_m, z_m, yaw_deg, pitch_deg.")
    if not np.all(np.isfinite(arr)):
        row = int(np.argmax(~np.isfinite(arr).all(axis=1)))
        raise ConfigError(f"{name} row {row} holds NaN or infinite values: every camera needs a finite pose.")
    return arr


def _stride(terrain: TerrainGrid) -> int:
    return max(1, math.ceil(max(terrain.shape) / MAX_SURFACE_NODES))


def _surface_grid(terrain: TerrainGrid) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Node coordinates and heights strided to at most ``MAX_SURFACE_NODES`` a side.

    The last row and column are always kept so the surface reaches the grid's edges.
    """
    step = _stride(terrain)
    ny, nx = terrain.shape
    rows = np.unique(np.append(np.arange(0, ny, step), ny - 1))
    cols = np.unique(np.append(np.arange(0, nx, step), nx - 1))
    xs, ys = np.meshgrid(terrain.xs_m[cols], terrain.ys_m[rows])
    return xs, ys, terrain.heights_m[np.ix_(rows, cols)]


def draw_terrain_surface(
    ax: Axes3D,
    xs: npt.NDArray[np.float64],
    ys: npt.NDArray[np.float64],
    zs: npt.NDArray[np.float64],
    rgb: npt.ArrayLike,
    zorder: float = 1.0,
) -> None:
    """The terrain as one quad per grid cell, coloured by its north-west node's ``rgb``.

    What ``plot_surface(facecolors=rgb, rstride=1, cstride=1, shade=False)`` draws, built from
    arrays: matplotlib converts plot_surface's colours one quad at a time, a second or more per
    figure on a 100 x 100 surface.
    """
    corners = [
        (slice(None, -1), slice(None, -1)),
        (slice(None, -1), slice(1, None)),
        (slice(1, None), slice(1, None)),
        (slice(1, None), slice(None, -1)),
    ]
    verts = np.stack([np.stack([a[r, c] for a in (xs, ys, zs)], axis=-1) for r, c in corners], axis=2)
    colours = np.asarray(rgb)[:-1, :-1].reshape(-1, np.asarray(rgb).shape[-1])
    quads = Poly3DCollection(verts.reshape(-1, 4, 3), facecolors=colours, edgecolors="none", linewidths=0, antialiased=False, zorder=zorder)
    ax.add_collection3d(quads)
    ax.auto_scale_xyz(xs, ys, zs, ax.has_data())


def _surface_colors(zs: npt.NDArray[np.float64], xs: npt.NDArray[np.float64], ys: npt.NDArray[np.float64]) -> np.ndarray:
    """gist_earth colours by height with hillshade relief, one per surface node (RGBA)."""
    ls = LightSource(azdeg=315, altdeg=45)
    dx = abs(xs[0, 1] - xs[0, 0]) if xs.shape[1] > 1 else 1.0
    dy = abs(ys[1, 0] - ys[0, 0]) if ys.shape[0] > 1 else 1.0
    zmin, zmax = float(zs.min()), float(zs.max())
    norm = Normalize(zmin, zmax if zmax > zmin else zmin + 1.0)
    # Keep off gist_earth's deep-water blues and snow whites: this is land at any height.
    base = plt.get_cmap("gist_earth")(0.25 + 0.6 * norm(zs))
    return ls.shade_rgb(base[..., :3], zs, vert_exag=1.0, dx=dx, dy=dy, blend_mode="soft", fraction=0.8)


def _draped_aoi(aoi_local: shapely.Geometry, terrain: TerrainGrid, lift_m: float) -> list[npt.NDArray[np.float64]]:
    """Every AOI ring, densified to the cell size, at terrain height plus ``lift_m``: (m, 3) arrays."""
    rings = []
    for poly in getattr(aoi_local, "geoms", [aoi_local]):
        dense = shapely.segmentize(poly, max(terrain.cell_m, 1e-6))
        for ring in [dense.exterior, *dense.interiors]:
            xy = np.asarray(ring.coords)[:, :2]
            rings.append(np.column_stack([xy, terrain.height_at(xy[:, 0], xy[:, 1]) + lift_m]))
    return rings


def _panel_line(poses: npt.NDArray[np.float64], agl: npt.NDArray[np.float64]) -> str:
    n = poses.shape[0]
    if n == 0:
        return "no cameras"
    nadir = int(np.sum(np.abs(poses[:, 4] + 90.0) <= 1.0))
    return f"{n:,} camera{'s' if n != 1 else ''} ({nadir:,} nadir), {float(agl.min()):.0f}–{float(agl.max()):.0f} m above ground"


def frame_axes(
    ax: Axes3D,
    lo: npt.NDArray[np.float64],
    hi: npt.NDArray[np.float64],
    origin: npt.NDArray[np.float64],
    exag: float,
    xmin: float,
    ymin: float,
) -> None:
    """Limits, aspect (with the vertical exaggeration), view and labels of a site's 3D axes."""
    ax.set_xlim(lo[0] - origin[0], hi[0] - origin[0])
    ax.set_ylim(lo[1] - origin[1], hi[1] - origin[1])
    ax.set_zlim(lo[2], hi[2])
    ext = hi - lo
    ax.set_box_aspect((ext[0], ext[1], ext[2] * exag), zoom=0.95)
    ax.view_init(elev=VIEW_ELEV_DEG, azim=VIEW_AZIM_DEG)
    ax.set_xlabel(f"east of {xmin:,.0f} (m)", fontsize=8.5, labelpad=6)
    ax.set_ylabel(f"north of {ymin:,.0f} (m)", fontsize=8.5, labelpad=6)
    ax.set_zlabel("height (m)", fontsize=8.5, labelpad=6)
    ax.tick_params(labelsize=7.5)
    ax.zaxis.set_major_locator(MaxNLocator(5 if exag == 1.0 else 4))
