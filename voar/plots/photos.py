"""Functional coverage against photos: the greedy's curve, the optimised networks, the grid's.

What ``network.target_fc`` searched (``voar.optimize.fewest``): a line for the greedy as it
added photos, a marker for each network the islands returned (the chosen one ringed), the
standard grid's scanned photo counts as a second line, and the target as a horizontal rule.
"""

from __future__ import annotations

import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from voar.fileio import atomic_path  # noqa: E402

__all__ = ["plot_photos"]


def plot_photos(photos: dict, path: str | os.PathLike, title: str = "") -> None:
    """Write the curve of a target search (the run summary's ``photos``) as a PNG, atomically."""
    target = 100 * photos["target_fc"]
    greedy = [r for r in photos["curve"] if r["source"] == "greedy"]
    optimised = [r for r in photos["curve"] if r["source"] == "optimised"]
    grid = photos["grid_curve"]
    fig, ax = plt.subplots(figsize=(8, 5), dpi=110, layout="constrained")
    try:
        if greedy:
            ax.plot(
                [r["photos"] for r in greedy],
                [100 * r["functional_coverage"] for r in greedy],
                color="tab:blue",
                lw=1.5,
                label="greedy, photo by photo",
            )
        if optimised:
            ax.plot(
                [r["photos"] for r in optimised],
                [100 * r["functional_coverage"] for r in optimised],
                "o",
                color="tab:orange",
                ms=5,
                label="optimised networks",
            )
            ax.plot(
                [photos["photos"]],
                [100 * next(r["functional_coverage"] for r in reversed(optimised) if r["photos"] == photos["photos"])],
                "o",
                mfc="none",
                mec="black",
                ms=11,
                mew=1.5,
                label=f"chosen: {photos['photos']} photos",
            )
        if grid:
            ax.plot(
                [r["photos"] for r in grid],
                [100 * r["functional_coverage"] for r in grid],
                "s-",
                color="tab:gray",
                ms=3,
                lw=1,
                label="standard grid" + (f" (needs {photos['grid_photos']})" if photos.get("grid_photos") else ""),
            )
        ax.axhline(target, color="tab:red", ls="--", lw=1, label=f"target {target:.0f} %")
        right = max([photos["photos"], *(r["photos"] for r in greedy)]) * 2
        if photos.get("grid_photos"):
            right = max(right, photos["grid_photos"] * 1.3)
        ax.set_xlim(0, right)
        ax.set_ylim(0, 100)
        ax.set_xlabel("photos")
        ax.set_ylabel("functional coverage (%)")
        ax.grid(alpha=0.3)
        ax.legend(loc="lower right")
        ax.set_title(title or "functional coverage against photos")
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format="png")
    finally:
        plt.close(fig)
