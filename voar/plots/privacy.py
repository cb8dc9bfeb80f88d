"""The privacy map: private sectors green (nothing seen) or orange (part seen), the private points seen in red, the route and the footprints."""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import TYPE_CHECKING

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import numpy.typing as npt  # noqa: E402
from matplotlib.collections import PolyCollection  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

from voar.fileio import atomic_path  # noqa: E402
from voar.plots.route import sortie_colors  # noqa: E402
from voar.plots.site import draw_aoi, hillshade_axes, north_arrow, scale_bar  # noqa: E402

if TYPE_CHECKING:
    from voar.privacy.audit import Audit
    from voar.site import Site


def plot_privacy(
    site: Site,
    audit: Audit,
    paths: Sequence[npt.NDArray[np.float64]],
    footprints: Sequence[npt.NDArray[np.float64]],
    path: str | os.PathLike,
    title: str = "",
) -> None:
    """Write the privacy map (PNG) atomically.

    ``paths`` are the sorties' flown polylines (local (k, 3)); ``footprints`` the photos'
    ground footprints as local (4, 2) corner arrays.
    """
    samples = audit.samples
    squares = samples.squares()
    touched = audit.sectors_touched
    fig, ax = plt.subplots(figsize=(10, 9), dpi=110)
    try:
        hillshade_axes(ax, site.terrain, alpha=0.85)
        if footprints:
            ax.add_collection(PolyCollection(footprints, facecolors="0.2", edgecolors="0.2", alpha=0.08, linewidths=0.5, zorder=2))
        faces = ["#fdae61" if v else "#1a9850" for v in touched]
        ax.add_collection(
            PolyCollection(
                [list(sq.exterior.coords) for sq in squares], facecolors=faces, edgecolors="white", linewidths=0.4, alpha=0.6, zorder=3
            )
        )
        seen = audit.seen
        if seen.any():
            ax.scatter(samples.xyz[seen, 0], samples.xyz[seen, 1], s=4, c="#d7301f", marker="s", linewidths=0, zorder=4)
        draw_aoi(ax, site.aoi_local, lw=2.4, zorder=4)
        for line, color in zip(paths, sortie_colors(len(paths))):
            ax.plot(line[:, 0], line[:, 1], color=color, lw=1.4, zorder=5)
        n, bad = samples.n_sectors, int(touched.sum())
        handles = [
            Patch(color="#1a9850", label=f"private sector, nothing seen ({n - bad})"),
            Patch(color="#fdae61", label=f"private sector, part seen ({bad})"),
            Line2D([], [], color="#d7301f", marker="s", lw=0, markersize=4, label=f"private point seen ({audit.n_seen} of {samples.n})"),
            Line2D([], [], color=sortie_colors(1)[0], lw=1.4, label="route"),
        ]
        ax.legend(handles=handles, loc="upper right", fontsize=8, framealpha=0.9)
        xmin, ymin, xmax, ymax = site.terrain.bounds_m
        ax.set_xlim(xmin, xmax)
        ax.set_ylim(ymin, ymax)
        ax.set_aspect("equal")
        scale_bar(ax, site.terrain)
        north_arrow(ax, site.terrain)
        summary = audit.summary()
        ax.set_title(
            f"{title}: privacy audit, {audit.n_seen} of {samples.n} private points seen "
            f"({summary['seen_by_photos']} by photos, {summary['seen_in_transit']} in transit, "
            f"{summary['transit_checks']} transit checks)",
            fontsize=10,
        )
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format="png", bbox_inches="tight")
    finally:
        plt.close(fig)
