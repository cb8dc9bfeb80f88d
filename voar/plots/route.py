"""The flight route: in 3D over the terrain, in plan over the hillshade, and as a clearance profile.

After the thesis' fig. 5.7.  Every figure takes plain data: ``sorties`` is a list of (k_i, 3)
polylines in local metres (x, y, z absolute, the terrain's vertical datum), each starting and
ending at home; ``photos`` the (m_i, 3) photo positions of each sortie; ``home`` the (3,) home
point.

The profile samples every leg at most one terrain cell apart (``profile_samples``) and reads the
ground under each sample with the terrain's bilinear ``height_at``.  The first and last leg of a
sortie leave and return to the ground at home, so their clearance is necessarily small: they are
shaded and marked red like any other point under the limit, but the annotated minimum is the
lowest clearance *en route* (``minimum_clearance``), which is the number worth reading.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, cast

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import numpy.typing as npt  # noqa: E402
from matplotlib import patheffects  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.collections import PolyCollection  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.typing import ColorType  # noqa: E402
from mpl_toolkits.mplot3d import Axes3D  # noqa: E402
from mpl_toolkits.mplot3d.art3d import Line3DCollection  # noqa: E402

from voar.errors import ConfigError  # noqa: E402
from voar.fileio import atomic_path  # noqa: E402
from voar.plots.network3d import (  # noqa: E402
    _draped_aoi,
    _stride,
    _surface_colors,
    _surface_grid,
    draw_terrain_surface,
    frame_axes,
    vertical_exaggeration,
)
from voar.plots.site import draw_aoi, hillshade_axes, north_arrow, scale_bar  # noqa: E402

if TYPE_CHECKING:
    from voar.site import Site
    from voar.site.terrain import TerrainGrid

__all__ = [
    "plot_route_3d",
    "plot_route_plan",
    "plot_profile",
    "profile_samples",
    "minimum_clearance",
    "sortie_colors",
]

#: Photos are numbered in the plan view only up to this many in all.
NUMBER_PHOTOS_UP_TO = 150
#: Photos get a dotted drop line to the ground in 3D up to this many in all.
DROP_LINES_UP_TO = 250
#: Direction arrows are this share of the site's larger side apart along a sortie ...
ARROW_SPACING_SHARE = 0.12
#: ... but a sortie gets no more than this many.
MAX_ARROWS_PER_SORTIE = 40
#: Sortie colours: saturated, and clear of gist_earth's greens and browns.
PALETTE = ("#1f5fd6", "#ff7f0e", "#d62fc4", "#00c2d1", "#7b2fd6", "#ffd400", "#e8112d", "#7fd400")
HOME_STYLE: dict[str, Any] = dict(marker="*", color="#ffd400", edgecolor="black", linewidth=1.0, zorder=10)
BELOW_COLOR = "#e8112d"
GROUND_COLOR = "#b89b72"


@dataclass(frozen=True)
class _Profile:
    """Samples along all sorties back to back (n,) each; ``en_route`` is False on take-off/landing legs."""

    distance_m: np.ndarray
    altitude_m: np.ndarray
    ground_m: np.ndarray
    sortie: np.ndarray
    en_route: np.ndarray
    starts_m: np.ndarray  # (n_sorties + 1,) distance at which each sortie starts, then the total


def plot_route_3d(
    site: Site,
    sorties: Sequence[npt.NDArray[np.float64]],
    photos: Sequence[npt.NDArray[np.float64]],
    home: npt.NDArray[np.float64],
    path: str | os.PathLike,
    title: str = "",
) -> None:
    """Write the route in 3D over the terrain surface (PNG) atomically; thesis fig. 5.7.

    Parameters
    ----------
    site : voar.site.Site
        Its ``terrain``, ``aoi_local`` and ``name`` are drawn.
    sorties : list of (k_i, 3) float
        Polyline flown by each sortie, local metres, heights absolute; k_i >= 2.
    photos : list of (m_i, 3) float
        Photo positions of each sortie (same length as ``sorties``; m_i may be 0).
    home : (3,) float
        Take-off and landing point.
    path : path-like
        Where the PNG goes.
    title : str
        First line of the figure title (default: "Route — <site name>").

    Raises
    ------
    ConfigError
        If the inputs are malformed or not finite.  Nothing is written.
    """
    sorties, photos, home = _check_route(sorties, photos, home)
    terrain = site.terrain
    colors = sortie_colors(len(sorties))
    xmin, ymin, xmax, ymax = terrain.bounds_m
    z = terrain.heights_m
    pts = np.concatenate([*sorties, home[None, :]])
    lo = np.minimum([xmin, ymin, float(z.min())], pts.min(axis=0))
    hi = np.maximum([xmax, ymax, float(z.max())], pts.max(axis=0))
    hi[2] = max(hi[2], lo[2] + 1.0)
    exag = vertical_exaggeration(hi - lo)
    origin = np.array([xmin, ymin, 0.0])
    n_photos = sum(p.shape[0] for p in photos)

    xs, ys, zs = _surface_grid(terrain)
    rgb = _surface_colors(zs, xs, ys)
    aoi_lines = _draped_aoi(site.aoi_local, terrain, lift_m=0.004 * (hi[2] - lo[2]))

    fig = plt.figure(figsize=(10.5, 8.4), dpi=110)
    try:
        ax = cast(Axes3D, fig.add_axes((-0.01, -0.1, 0.86, 1.08), projection="3d", computed_zorder=False))
        ax.set_facecolor((1.0, 1.0, 1.0, 0.0))
        draw_terrain_surface(ax, xs - origin[0], ys - origin[1], zs, rgb)
        for ring in aoi_lines:
            r = ring - origin
            ax.plot(r[:, 0], r[:, 1], r[:, 2], color="black", lw=2.0, zorder=2)
            ax.plot(r[:, 0], r[:, 1], r[:, 2], color="white", lw=0.7, zorder=2)
        if 0 < n_photos <= DROP_LINES_UP_TO:
            shot = np.concatenate(photos)
            ground = shot.copy()
            ground[:, 2] = terrain.height_at(shot[:, 0], shot[:, 1])
            drops = np.stack([shot, ground], axis=1) - origin
            ax.add_collection3d(Line3DCollection(drops, colors="white", linewidths=0.5, alpha=0.6, linestyles=(0, (2, 2)), zorder=3))
        handles = []
        for k, (line, shot) in enumerate(zip(sorties, photos)):
            r = line - origin
            ax.plot(r[:, 0], r[:, 1], r[:, 2], color="black", lw=3.2, zorder=4, solid_capstyle="round")
            ax.plot(r[:, 0], r[:, 1], r[:, 2], color=colors[k], lw=1.8, zorder=5, solid_capstyle="round")
            if shot.shape[0]:
                s = shot - origin
                ax.scatter(
                    s[:, 0],
                    s[:, 1],
                    s[:, 2],
                    s=18 if n_photos <= 300 else 8,
                    color=colors[k],
                    edgecolors="black",
                    linewidths=0.5,
                    depthshade=False,
                    zorder=6,
                )
            handles.append(_sortie_handle(k, line, shot, colors[k]))
        h = home - origin
        ax.scatter([h[0]], [h[1]], [h[2]], s=260, depthshade=False, **HOME_STYLE)
        handles.append(_home_handle())

        frame_axes(ax, lo, hi, origin, exag, xmin, ymin)
        fig.legend(
            handles=handles, loc="upper right", bbox_to_anchor=(0.99, 0.86), fontsize=8.5, framealpha=0.9, title="sorties", title_fontsize=9
        )

        step = _stride(terrain)
        notes = [_summary_line(sorties, photos)]
        terrain_note = f"terrain {terrain.cell_m:g} m cells" + (f", drawn every {step} nodes" if step > 1 else "")
        if exag > 1.0:
            terrain_note += f", heights exaggerated ×{exag:g}"
        notes.append(
            terrain_note + "; AOI outline black" + ("; dotted = drop from photo to ground" if 0 < n_photos <= DROP_LINES_UP_TO else "")
        )
        fig.suptitle((title or f"Route — {site.name}") + "\n" + "\n".join(notes), fontsize=11)
        _save(fig, path)
    finally:
        plt.close(fig)


def plot_route_plan(
    site: Site,
    sorties: Sequence[npt.NDArray[np.float64]],
    photos: Sequence[npt.NDArray[np.float64]],
    home: npt.NDArray[np.float64],
    path: str | os.PathLike,
    title: str = "",
    footprints: Sequence[npt.NDArray[np.float64]] | None = None,
) -> None:
    """Write the route in plan over the hillshade (PNG) atomically.

    Sorties are drawn in their colours with arrows in the direction of flight, photos are
    numbered in flight order across all sorties (when there are at most
    ``NUMBER_PHOTOS_UP_TO``), home is a star.

    Parameters
    ----------
    site, sorties, photos, home, path, title
        As ``plot_route_3d``.
    footprints : list of (4, 2) float, optional
        Ground footprint of each photo, drawn faintly; when there is one per photo (in the order
        of ``photos``) each takes its sortie's colour, otherwise they are grey.

    Raises
    ------
    ConfigError
        If the inputs are malformed or not finite.  Nothing is written.
    """
    sorties, photos, home = _check_route(sorties, photos, home)
    polys = None if footprints is None else _check_footprints(footprints)
    terrain = site.terrain
    colors = sortie_colors(len(sorties))
    n_photos = sum(p.shape[0] for p in photos)
    xmin, ymin, xmax, ymax = terrain.bounds_m
    size_m = max(xmax - xmin, ymax - ymin)
    outline = [patheffects.Stroke(linewidth=3.4, foreground="black"), patheffects.Normal()]

    fig, ax = plt.subplots(figsize=(10, 9), dpi=110)
    try:
        hillshade_axes(ax, terrain, alpha=0.85)
        if polys is not None and len(polys):
            if len(polys) == n_photos:
                face = np.concatenate([np.repeat([k], p.shape[0]) for k, p in enumerate(photos)])
                fc = [colors[k] for k in face]
            else:
                fc = ["0.3"] * len(polys)
            ax.add_collection(PolyCollection(list(polys), facecolors=fc, edgecolors=fc, alpha=0.12, linewidths=0.6, zorder=2))
        draw_aoi(ax, site.aoi_local, lw=2.4, zorder=3)
        draw_aoi(ax, site.aoi_local, color="white", lw=0.8, zorder=3)
        handles = []
        number = 0
        for k, (line, shot) in enumerate(zip(sorties, photos)):
            ax.plot(line[:, 0], line[:, 1], color=colors[k], lw=1.8, zorder=4, path_effects=outline, solid_joinstyle="round")
            for p, d in _arrow_points(line, ARROW_SPACING_SHARE * size_m):
                ax.annotate(
                    "",
                    xy=p + d * 1e-3 * size_m,  # type: ignore[arg-type]
                    xytext=p - d * 1e-3 * size_m,  # type: ignore[arg-type]
                    zorder=5,
                    arrowprops=dict(arrowstyle="-|>", mutation_scale=14, color=colors[k], ec="black", lw=0.6, shrinkA=0, shrinkB=0),
                )
            if shot.shape[0]:
                ax.scatter(
                    shot[:, 0], shot[:, 1], s=22 if n_photos <= 300 else 8, color=colors[k], edgecolors="black", linewidths=0.6, zorder=6
                )
                if n_photos <= NUMBER_PHOTOS_UP_TO:
                    for x, y in shot[:, :2]:
                        number += 1
                        ax.annotate(
                            str(number),
                            (x, y),
                            xytext=(3, 3),
                            textcoords="offset points",
                            fontsize=6.5,
                            zorder=7,
                            path_effects=[patheffects.withStroke(linewidth=2.0, foreground="white")],
                        )
            handles.append(_sortie_handle(k, line, shot, colors[k]))
        ax.scatter([home[0]], [home[1]], s=320, **HOME_STYLE)
        handles.append(_home_handle())
        handles.append(
            Line2D(
                [],
                [],
                color="black",
                lw=2.4,
                label="AOI",
                path_effects=[patheffects.Normal(), patheffects.Stroke(linewidth=0.8, foreground="white")],
            )
        )
        scale_bar(ax, terrain)
        north_arrow(ax, terrain)

        pts = np.concatenate([*sorties, home[None, :]])[:, :2]
        pad = terrain.cell_m
        ax.set_xlim(min(xmin, pts[:, 0].min()) - pad, max(xmax, pts[:, 0].max()) + pad)
        ax.set_ylim(min(ymin, pts[:, 1].min()) - pad, max(ymax, pts[:, 1].max()) + pad)
        ax.set_aspect("equal")
        ax.ticklabel_format(useOffset=False, style="plain")
        ax.set_xlabel("easting (m)")
        ax.set_ylabel("northing (m)")
        notes = [_summary_line(sorties, photos)]
        if n_photos <= NUMBER_PHOTOS_UP_TO and n_photos:
            notes.append("photos numbered in flight order; arrows show the direction of flight")
        else:
            notes.append("arrows show the direction of flight")
        ax.set_title((title or f"Route — {site.name}") + "\n" + "; ".join(notes), fontsize=10)
        ax.legend(handles=handles, loc="lower right", fontsize=8, framealpha=0.85)
        fig.tight_layout()
        _save(fig, path)
    finally:
        plt.close(fig)


def plot_profile(
    site: Site, sorties: Sequence[npt.NDArray[np.float64]], path: str | os.PathLike, min_clearance_m: float, title: str = ""
) -> None:
    """Write the altitude and clearance profile along the flight (PNG) atomically.

    The horizontal axis is the horizontal distance flown, all sorties back to back.  Top panel:
    flight altitude and the terrain under the track; bottom panel: clearance (altitude minus
    terrain) against ``min_clearance_m``, samples under it in red, the lowest clearance en route
    annotated.

    Parameters
    ----------
    site : voar.site.Site
    sorties : list of (k_i, 3) float
        As ``plot_route_3d``.
    path : path-like
    min_clearance_m : float
        Required height above the terrain.
    title : str
        First line of the title (default: "Flight profile — <site name>").

    Raises
    ------
    ConfigError
        If the inputs are malformed or not finite.  Nothing is written.
    """
    sorties = _check_sorties(sorties)
    limit = _check_limit(min_clearance_m)
    prof = _profile(site.terrain, sorties)
    colors = sortie_colors(len(sorties))
    clear = prof.altitude_m - prof.ground_m
    worst = _lowest(prof, en_route=True)
    overall = int(np.argmin(clear))
    km = prof.starts_m[-1] > 5000.0
    unit, scale = ("km", 1e-3) if km else ("m", 1.0)
    d = prof.distance_m * scale

    fig, (top, bottom) = plt.subplots(2, 1, figsize=(12, 7.5), dpi=110, sharex=True, gridspec_kw=dict(height_ratios=(3, 2), hspace=0.08))
    try:
        floor = float(min(prof.ground_m.min(), prof.altitude_m.min()))
        span = float(max(prof.ground_m.max(), prof.altitude_m.max()) - floor)
        floor -= 0.08 * max(span, 1.0)
        top.fill_between(d, floor, prof.ground_m, color=GROUND_COLOR, lw=0, zorder=1)
        top.plot(d, prof.ground_m, color="#5a4326", lw=1.0, zorder=2)
        top.plot(d, prof.ground_m + limit, color=BELOW_COLOR, lw=0.9, ls="--", zorder=2)
        for ax in (top, bottom):
            _shade_legs(ax, d, prof)
        for k in range(len(sorties)):
            on = prof.sortie == k
            top.plot(d[on], prof.altitude_m[on], color=colors[k], lw=1.8, zorder=3)
            bottom.plot(d[on], clear[on], color=colors[k], lw=1.5, zorder=3)
        below = clear < limit
        if below.any():
            # Runs under the limit as red line, lone samples still show as dots.
            top.plot(d, np.where(below, prof.altitude_m, np.nan), color=BELOW_COLOR, lw=2.2, zorder=4)
            bottom.plot(d, np.where(below, clear, np.nan), color=BELOW_COLOR, lw=2.2, zorder=4)
            top.scatter(d[below], prof.altitude_m[below], s=6, color=BELOW_COLOR, lw=0, zorder=4)
            bottom.scatter(d[below], clear[below], s=8, color=BELOW_COLOR, lw=0, zorder=4)
        bottom.axhline(limit, color=BELOW_COLOR, lw=1.2, ls="--", zorder=2)
        for start in prof.starts_m[1:-1]:
            for ax in (top, bottom):
                ax.axvline(start * scale, color="0.25", lw=1.0, ls=":", zorder=5)
        for k in range(len(sorties)):
            mid = 0.5 * (prof.starts_m[k] + prof.starts_m[k + 1]) * scale
            top.text(
                mid,
                1.01,
                f"sortie {k + 1}",
                transform=top.get_xaxis_transform(),
                ha="center",
                va="bottom",
                fontsize=8.5,
                color=colors[k],
                weight="bold",
            )
        # Headroom above the flight for the legend, so it never hides the track.
        top.set_ylim(floor, floor + 1.08 * max(span, 1.0) * 1.22)
        top.set_ylabel("height (m)")
        top.legend(
            handles=[
                Line2D([], [], color="0.2", lw=1.8, label="flight altitude (sortie colour)"),
                plt.Rectangle((0, 0), 1, 1, color=GROUND_COLOR, label="terrain under the track"),
                Line2D([], [], color=BELOW_COLOR, lw=0.9, ls="--", label=f"terrain + {limit:g} m"),
                Line2D([], [], color=BELOW_COLOR, lw=2.2, label="below it"),
                plt.Rectangle((0, 0), 1, 1, color="0.5", alpha=0.18, label="take-off / landing leg"),
            ],
            loc="upper center",
            ncol=5,
            fontsize=8,
            framealpha=0.9,
        )

        i = worst
        txt = f"lowest en route: {clear[i]:.1f} m\nat {d[i]:,.{2 if km else 0}f} {unit} (sortie {prof.sortie[i] + 1})"
        right = d[i] > 0.6 * d[-1] if d[-1] > 0 else False
        bottom.annotate(
            txt,
            (d[i], clear[i]),
            xytext=(-20 if right else 20, 28),
            textcoords="offset points",
            ha="right" if right else "left",
            fontsize=9,
            zorder=6,
            bbox=dict(boxstyle="round,pad=0.3", fc="white", ec="0.4", alpha=0.9),
            arrowprops=dict(arrowstyle="->", color="black", lw=1.0),
        )
        bottom.scatter([d[i]], [clear[i]], s=36, facecolor="none", edgecolor="black", lw=1.2, zorder=6)
        c_lo = min(float(clear.min()), limit)
        c_hi = max(float(clear.max()), limit)
        pad = 0.1 * max(c_hi - c_lo, 1.0)
        bottom.set_ylim(c_lo - pad, c_hi + 2.5 * pad)
        bottom.set_ylabel("clearance (m)")
        bottom.set_xlabel(f"horizontal distance flown ({unit}), sorties back to back")
        bottom.set_xlim(d[0], d[-1] if d[-1] > d[0] else d[0] + 1.0)
        for ax in (top, bottom):
            ax.grid(alpha=0.3, lw=0.5)
        share = float(below[prof.en_route].mean()) if prof.en_route.any() else float(below.mean())
        fig.suptitle(
            (title or f"Flight profile — {site.name}") + "\n"
            f"{_summary_line(sorties, None)}; required clearance {limit:g} m; "
            f"en route {100 * share:.1f} % of samples below it; overall lowest {clear[overall]:.1f} m "
            f"(terrain sampled every ≤ {site.terrain.cell_m:g} m)",
            fontsize=10,
        )
        fig.subplots_adjust(left=0.07, right=0.98, top=0.88, bottom=0.08)
        _save(fig, path)
    finally:
        plt.close(fig)


def profile_samples(
    site: Site, sorties: Sequence[npt.ArrayLike]
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """The flight sampled along its track, at most one terrain cell apart horizontally.

    Each leg (straight segment between consecutive vertices) is cut into
    ``max(1, ceil(horizontal length / cell_m))`` equal steps; altitude is interpolated linearly
    along the leg (the aircraft flies straight lines), ground is ``site.terrain.height_at``.
    Sorties follow each other without a gap in distance (each ends where the next starts, at
    home); every vertex appears once per sortie.

    Parameters
    ----------
    site : voar.site.Site
    sorties : list of (k_i, 3) float

    Returns
    -------
    distance_m : (n,) float64
        Cumulative horizontal distance flown, non-decreasing (vertical legs add none).
    altitude_m : (n,) float64
    ground_m : (n,) float64
    """
    prof = _profile(site.terrain, _check_sorties(sorties))
    return prof.distance_m, prof.altitude_m, prof.ground_m


def minimum_clearance(site: Site, sorties: Sequence[npt.ArrayLike], en_route: bool = True) -> tuple[float, float]:
    """Lowest clearance along the sampled flight and the distance flown where it occurs.

    With ``en_route`` the first and last leg of every sortie (take-off and landing) are left out,
    unless no sortie has any other leg.  This is the value ``plot_profile`` annotates.

    Returns
    -------
    clearance_m, distance_m : float
    """
    prof = _profile(site.terrain, _check_sorties(sorties))
    i = _lowest(prof, en_route)
    return float(prof.altitude_m[i] - prof.ground_m[i]), float(prof.distance_m[i])


def sortie_colors(n: int) -> list:
    """``n`` distinct colours: ``PALETTE`` while it lasts, then evenly spaced on turbo."""
    if n <= len(PALETTE):
        return list(PALETTE[:n])
    return [plt.get_cmap("turbo")(v) for v in np.linspace(0.05, 0.95, n)]


def _profile(terrain: TerrainGrid, sorties: list[np.ndarray]) -> _Profile:
    cell = float(terrain.cell_m)
    parts = []
    offset = 0.0
    starts = [0.0]
    for k, line in enumerate(sorties):
        seg = np.diff(line, axis=0)
        hlen = np.hypot(seg[:, 0], seg[:, 1])
        steps = np.maximum(1, np.ceil(hlen / cell)).astype(np.intp)
        leg = np.repeat(np.arange(seg.shape[0]), steps)
        first = np.cumsum(steps) - steps
        t = (np.arange(leg.size) - first[leg]) / steps[leg]
        xyz = line[leg] + t[:, None] * seg[leg]
        cum = np.concatenate([[0.0], np.cumsum(hlen)])
        dist = cum[leg] + t * hlen[leg]
        # Close the polyline on its last vertex, which belongs to the landing leg.
        xyz = np.vstack([xyz, line[-1]])
        dist = np.append(dist, cum[-1]) + offset
        leg = np.append(leg, seg.shape[0] - 1)
        en_route = (leg > 0) & (leg < seg.shape[0] - 1)
        parts.append((dist, xyz, np.full(dist.size, k), en_route))
        offset += float(cum[-1])
        starts.append(offset)
    dist = np.concatenate([p[0] for p in parts])
    xyz = np.concatenate([p[1] for p in parts])
    ground = np.asarray(terrain.height_at(xyz[:, 0], xyz[:, 1]), np.float64)
    return _Profile(
        distance_m=dist,
        altitude_m=np.ascontiguousarray(xyz[:, 2]),
        ground_m=ground,
        sortie=np.concatenate([p[2] for p in parts]),
        en_route=np.concatenate([p[3] for p in parts]),
        starts_m=np.array(starts),
    )


def _lowest(prof: _Profile, en_route: bool) -> int:
    clear = prof.altitude_m - prof.ground_m
    if en_route and prof.en_route.any():
        idx = np.nonzero(prof.en_route)[0]
        return int(idx[np.argmin(clear[idx])])
    return int(np.argmin(clear))


def _shade_legs(ax: Axes, d: npt.NDArray[np.float64], prof: _Profile) -> None:
    """Grey bands over the take-off and landing legs (runs of samples not en route)."""
    off = ~prof.en_route
    edges = np.flatnonzero(np.diff(np.concatenate([[0], off.astype(np.int8), [0]])))
    for a, b in zip(edges[::2], edges[1::2]):
        # A run ends on its last sample; carry the band on to the next (en route) sample.
        lo, hi = d[a], d[min(b, d.size - 1)]
        if hi > lo:
            ax.axvspan(lo, hi, color="0.5", alpha=0.18, lw=0, zorder=0)


def _arrow_points(line: npt.NDArray[np.float64], spacing_m: float) -> list[tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]]:
    """Points along the plan polyline ``spacing_m`` apart (first at half a spacing), with unit directions."""
    seg = np.diff(line[:, :2], axis=0)
    hlen = np.hypot(seg[:, 0], seg[:, 1])
    total = float(hlen.sum())
    if total <= 0.0:
        return []
    spacing_m = max(spacing_m, total / MAX_ARROWS_PER_SORTIE)
    n = max(1, int(total // spacing_m))
    at = (np.arange(n) + 0.5) * (total / n)
    cum = np.concatenate([[0.0], np.cumsum(hlen)])
    out = []
    for s in at:
        i = int(np.clip(np.searchsorted(cum, s, side="right") - 1, 0, hlen.size - 1))
        while hlen[i] == 0.0 and i + 1 < hlen.size:
            i += 1
        if hlen[i] == 0.0:
            continue
        u = seg[i] / hlen[i]
        out.append((line[i, :2] + (s - cum[i]) * u, u))
    return out


def _sortie_handle(k: int, line: npt.NDArray[np.float64], shot: npt.NDArray[np.float64], color: ColorType) -> Line2D:
    seg = np.diff(line, axis=0)
    km = float(np.hypot(seg[:, 0], seg[:, 1]).sum()) / 1000.0
    n = shot.shape[0]
    return Line2D(
        [],
        [],
        color=color,
        lw=2.2,
        marker="o",
        markersize=5,
        markeredgecolor="black",
        label=f"sortie {k + 1}: {n} photo{'s' if n != 1 else ''}, {km:.2f} km",
    )


def _home_handle() -> Line2D:
    return Line2D([], [], ls="", marker="*", markersize=14, markerfacecolor=HOME_STYLE["color"], markeredgecolor="black", label="home")


def _summary_line(sorties: Sequence[npt.NDArray[np.float64]], photos: Sequence[npt.NDArray[np.float64]] | None) -> str:
    km = sum(float(np.hypot(*np.diff(s[:, :2], axis=0).T).sum()) for s in sorties) / 1000.0
    n = len(sorties)
    text = f"{n} sortie{'s' if n != 1 else ''}, {km:.2f} km flown horizontally"
    if photos is not None:
        m = sum(p.shape[0] for p in photos)
        text += f", {m} photo{'s' if m != 1 else ''}"
    return text


def _save(fig: Figure, path: str | os.PathLike) -> None:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")


def _as_array(value: object, what: str, want: str) -> npt.NDArray[np.float64]:
    try:
        return np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{what} is not a numeric array: pass {want}.") from exc


def _check_sorties(sorties: Sequence[npt.ArrayLike]) -> list[npt.NDArray[np.float64]]:
    if isinstance(sorties, (str, bytes)) or not hasattr(sorties, "__len__") or len(sorties) == 0:
        raise ConfigError("sorties is empty: pass a list with one (k, 3) polyline of x, y, z metres per sortie.")
    out = []
    for k, line in enumerate(sorties):
        arr = _as_array(line, f"sortie {k}", "(k, 3) rows of x, y, z in metres")
        if arr.ndim != 2 or arr.shape[1] != 3 or arr.shape[0] < 2:
            raise ConfigError(f"sortie {k} has shape {arr.shape}: pass a (k, 3) polyline of x, y, z metres with k >= 2.")
        _check_finite(arr, f"sortie {k}")
        out.append(np.ascontiguousarray(arr))
    return out


def _check_route(
    sorties: Sequence[npt.ArrayLike], photos: Sequence[npt.ArrayLike], home: npt.ArrayLike
) -> tuple[list[npt.NDArray[np.float64]], list[npt.NDArray[np.float64]], npt.NDArray[np.float64]]:
    lines = _check_sorties(sorties)
    if isinstance(photos, (str, bytes)) or not hasattr(photos, "__len__") or len(photos) != len(lines):
        got = len(photos) if hasattr(photos, "__len__") else type(photos).__name__
        raise ConfigError(f"photos has {got} entries for {len(lines)} sorties: pass one (m, 3) array of photo positions per sortie.")
    shots = []
    for k, p in enumerate(photos):
        arr = _as_array(p, f"photos of sortie {k}", "(m, 3) rows of x, y, z in metres")
        if arr.size == 0:
            arr = arr.reshape(0, 3)
        if arr.ndim != 2 or arr.shape[1] != 3:
            raise ConfigError(f"photos of sortie {k} have shape {arr.shape}: pass (m, 3) rows of x, y, z in metres.")
        _check_finite(arr, f"photos of sortie {k}")
        shots.append(arr)
    h = _as_array(home, "home", "(3,) x, y, z in metres")
    if h.shape != (3,):
        raise ConfigError(f"home has shape {h.shape}: pass one (3,) point of x, y, z in metres.")
    _check_finite(h[None, :], "home")
    return lines, shots, h


def _check_footprints(footprints: npt.ArrayLike) -> npt.NDArray[np.float64]:
    arr = _as_array(footprints, "footprints", "a list of (4, 2) ground polygons in metres")
    if arr.size == 0:
        return arr.reshape(0, 4, 2)
    if arr.ndim != 3 or arr.shape[1:] != (4, 2):
        raise ConfigError(f"footprints have shape {arr.shape}: pass a list of (4, 2) ground polygons in metres.")
    _check_finite(arr.reshape(arr.shape[0], -1), "footprints")
    return arr


def _check_finite(arr: np.ndarray, what: str) -> None:
    bad = ~np.isfinite(arr).all(axis=tuple(range(1, arr.ndim)))
    if bad.any():
        raise ConfigError(f"{what} row {int(np.argmax(bad))} holds NaN or infinite values: every point must be finite.")


def _check_limit(min_clearance_m: float) -> float:
    if isinstance(min_clearance_m, bool) or not isinstance(min_clearance_m, (int, float, np.integer, np.floating)):
        raise ConfigError(f"min_clearance_m is {min_clearance_m!r}: pass a number of metres.")
    value = float(min_clearance_m)
    if not math.isfinite(value):
        raise ConfigError(f"min_clearance_m is {value}: pass a finite number of metres.")
    return value
