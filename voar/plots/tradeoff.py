"""The trade-off plot: functional coverage against flight time, the non-dominated plans joined,
the standard grid of each photo count and the thesis' reference marked."""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402

from voar.fileio import atomic_path  # noqa: E402


def plot_tradeoff(
    points: list[dict], front: list[dict], grids: list[dict], thesis: dict, path: str | os.PathLike, title: str = ""
) -> bytes:
    """Write the plot to ``path`` (PNG, atomically) and return its bytes (for the page)."""
    fig, ax = plt.subplots(figsize=(9, 6), dpi=110)
    counts = sorted({p["photos"] for p in points})
    markers = dict(zip(counts, "osD^vP*X"))
    for n in counts:
        mine = [p for p in points if p["photos"] == n]
        ax.scatter(
            [p["flight_min"] for p in mine],
            [100 * p["functional_coverage"] for p in mine],
            marker=markers[n],
            s=30,
            color="0.65",
            zorder=2,
            label=f"VOAR, {n} photos",
        )
    ax.plot([p["flight_min"] for p in front], [100 * p["functional_coverage"] for p in front], "-", color="#1d3557", lw=1.8, zorder=3)
    ax.scatter(
        [p["flight_min"] for p in front],
        [100 * p["functional_coverage"] for p in front],
        color="#1d3557",
        s=46,
        zorder=4,
        label="non-dominated plans",
    )
    for p in front:
        ax.annotate(
            f"w={p['flight_weight']:g}, {p['photos']} ph",
            (p["flight_min"], 100 * p["functional_coverage"]),
            textcoords="offset points",
            xytext=(6, -10),
            fontsize=7,
            color="#1d3557",
        )
    ax.scatter(
        [g["flight_min"] for g in grids],
        [100 * g["functional_coverage"] for g in grids],
        marker="s",
        s=70,
        color="#e76f51",
        zorder=5,
        label="standard grid (same photos)",
    )
    minutes, fc = thesis["optimised"]
    ax.scatter([minutes], [100 * fc], marker="*", s=160, color="#6a4c93", zorder=5, label="thesis: optimised network (80 photos)")
    ax.axvline(thesis["grid_flight_min"], color="#6a4c93", lw=1, ls=":", zorder=1, label="thesis: its standard grid's flight")
    ax.set_xlabel("flight time (min, all sorties, as routed)")
    ax.set_ylabel("functional coverage (% of the surface seen by 3+ photos)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    ax.set_title(f"{title}: coverage against flight time", fontsize=11)
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format="png", bbox_inches="tight")
        return Path(path).read_bytes()
    finally:
        plt.close(fig)
