"""The tile grid of a tiled plan: tile cores by phase, their halos, the seams and the cameras.

What ``voar.optimize.tiles`` did, drawn over the AOI in local metres: each tile's core shaded
by its phase and labelled with its photos, the halo it saw dashed, each seam's strip hatched
(green where its re-optimisation was kept), and the network's cameras on top.
"""

from __future__ import annotations

import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

from voar.fileio import atomic_path  # noqa: E402
from voar.site import Site  # noqa: E402

__all__ = ["plot_tiles"]

PHASE_COLOURS = ("#4c72b0", "#dd8452", "#55a868", "#c44e52")


def plot_tiles(site: Site, tiles: dict, poses: np.ndarray, path: str | os.PathLike, title: str = "") -> None:
    """Write the tile grid (the run summary's ``tiles``) and the cameras ``poses`` (n, 5) as a PNG, atomically."""
    reach = float(tiles["reach_m"])
    fig, ax = plt.subplots(figsize=(8, 8), dpi=110, layout="constrained")
    try:
        geoms = getattr(site.aoi_local, "geoms", [site.aoi_local])
        for g in geoms:
            x, y = g.exterior.xy
            ax.plot(x, y, color="black", lw=1.2)
        for t in tiles["tiles"]:
            w, h = t["x1"] - t["x0"], t["y1"] - t["y0"]
            ax.add_patch(Rectangle((t["x0"], t["y0"]), w, h, facecolor=PHASE_COLOURS[t["phase"] % 4], alpha=0.18, edgecolor="0.3", lw=1.0))
            ax.add_patch(
                Rectangle((t["x0"] - reach, t["y0"] - reach), w + 2 * reach, h + 2 * reach, fill=False, ls=":", edgecolor="0.5", lw=0.7)
            )
            ax.text(
                (t["x0"] + t["x1"]) / 2,
                (t["y0"] + t["y1"]) / 2,
                f"tile {t['tile']}\nphase {t['phase'] + 1}\n{t['photos']} photos",
                ha="center",
                va="center",
                fontsize=8,
            )
        for s in tiles["seams"]:
            colour = "tab:green" if s["accepted"] else "0.4"
            ax.add_patch(
                Rectangle(
                    (s["x0"], s["y0"]), s["x1"] - s["x0"], s["y1"] - s["y0"], fill=False, hatch="//", edgecolor=colour, lw=0.8, alpha=0.7
                )
            )
        if len(poses):
            ax.scatter(poses[:, 0], poses[:, 1], s=6, color="black", zorder=3, label=f"{len(poses)} photos")
            ax.legend(loc="upper right", fontsize=8)
        ax.set_aspect("equal")
        ax.set_xlabel("east (m)")
        ax.set_ylabel("north (m)")
        kept = sum(s["accepted"] for s in tiles["seams"])
        ax.set_title(
            f"{title}{': ' if title else ''}{tiles['rows']} x {tiles['cols']} tiles, halo {reach:.0f} m, {kept} of {len(tiles['seams'])} seams improved"
        )
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format="png")
    finally:
        plt.close(fig)
