"""The convergence plot: best and mean score, and best functional coverage, per generation.

After the thesis' fig. 3.7 (average and maximum fitness per generation), one colour per
island.  The top panel shows each island's best score (solid) and population mean (dashed,
thin); the bottom panel the functional coverage of each island's best network.  Migrations
are dotted vertical lines in both panels.

Long runs are decimated per island before drawing: the generations are cut into equal
buckets and each bucket keeps its lowest and highest point, so a curve of any length is
drawn with at most ``MAX_POINTS_PER_ISLAND`` points and keeps its spikes and its end points.
"""

from __future__ import annotations

import math
import os
import textwrap
from collections.abc import Iterable, Mapping
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402

from voar.errors import ConfigError  # noqa: E402
from voar.fileio import atomic_path  # noqa: E402

__all__ = ["plot_convergence", "decimate_indices", "MAX_POINTS_PER_ISLAND"]

#: Most points drawn per island and curve; longer histories are decimated (min/max per bucket).
MAX_POINTS_PER_ISLAND = 5000
#: Most islands the palette keeps apart.
MAX_ISLANDS = 16
#: Curves with at most this many points are drawn with markers too.
MARKERS_UP_TO = 30
#: Keys every history row must have.
HISTORY_KEYS = ("island", "generation", "best", "mean", "best_functional_coverage", "evaluations", "wall_s")
#: The summary under the title wraps beyond this many characters.
SUMMARY_LINE_CHARS = 140
MIGRATION_STYLE: dict[str, Any] = dict(color="0.45", lw=0.9, ls=":", alpha=0.8, zorder=1)


def plot_convergence(history: list[dict], migrations: list[int], path: str | os.PathLike, title: str = "", objective: str = "") -> None:
    """Write the convergence plot of an island-model run (PNG) atomically.

    Parameters
    ----------
    history : list of dict
        One row per island and generation (``voar.optimize.island``) with keys ``island``
        (int), ``generation`` (int, from 1), ``best`` and ``mean`` (score of the best network
        and mean score of the population; higher is better), ``best_functional_coverage``
        (0..1), ``evaluations`` (int, cumulative per island) and ``wall_s`` (float, cumulative).
    migrations : list of int
        Generations after which migrants were exchanged; may be empty.
    path : path-like
        Where the PNG goes.
    title : str
        First line of the figure title (default: "Convergence").  With more than 16 islands
        only the 16 with the best final score are drawn, and the title says so.
    objective : str
        The objective the run optimised (the score's name on the top panel), e.g.
        "reconstruction objective".

    Raises
    ------
    ConfigError
        If ``history`` is empty, has rows without the keys above, non-finite or out-of-range
        values, repeated (island, generation) pairs, or ``migrations``
        holds something other than whole generation numbers.  Nothing is written.
    """
    table = _check_history(history)
    marks = _check_migrations(migrations)
    islands = np.unique(table["island"])
    if islands.size > MAX_ISLANDS:
        # Keep the islands whose final best is highest (ties: lower index); say so in the title.
        final = {int(i): table["best"][table["island"] == i].max() for i in islands}
        kept = sorted(sorted(final, key=lambda i: (-final[i], i))[:MAX_ISLANDS])
        mask = np.isin(table["island"], kept)
        table = {k: v[mask] for k, v in table.items()}
        title = f"{title} ({MAX_ISLANDS} best of {islands.size} islands)".strip()
        islands = np.asarray(kept)
    colors = island_colors(len(islands))

    fig, (ax, cax) = plt.subplots(2, 1, figsize=(12.5, 8.6), dpi=110, sharex=True, height_ratios=[1.6, 1.0], layout="constrained")
    try:
        decimated = False
        for k, isl in enumerate(islands):
            rows = np.nonzero(table["island"] == isl)[0]
            rows = rows[np.argsort(table["generation"][rows], kind="stable")]
            gen = table["generation"][rows]
            for key, axis, style in (
                ("best", ax, dict(lw=1.8, ls="-")),
                ("mean", ax, dict(lw=0.9, ls="--", alpha=0.85)),
                ("best_functional_coverage", cax, dict(lw=1.6, ls="-")),
            ):
                y = table[key][rows] * (100.0 if key == "best_functional_coverage" else 1.0)
                keep = decimate_indices(y)
                decimated |= keep.size < y.size
                # Short runs get markers: a one-generation line would not show at all.
                marker: dict[str, Any] = dict(marker="o", ms=3.5) if keep.size <= MARKERS_UP_TO else {}
                axis.plot(gen[keep], y[keep], color=colors[k], zorder=3, **style, **marker)
        if marks:
            # Hundreds of migrations would grey the panels out: fade the lines as they crowd.
            alpha = MIGRATION_STYLE["alpha"] * min(1.0, 40.0 / len(marks))
            style = MIGRATION_STYLE | {"alpha": max(0.1, alpha)}
            for axis in (ax, cax):
                axis.vlines(marks, 0.0, 1.0, transform=axis.get_xaxis_transform(), **style)

        g_max = int(table["generation"].max())
        g_min = int(table["generation"].min())
        ax.set_xlim(g_min - 0.5 if g_min == g_max else g_min, g_max + 0.5 if g_min == g_max else g_max)
        ax.set_ylabel(f"score, {objective} (higher is better)" if objective else "score (higher is better)")
        named = f" ({objective})" if objective else ""
        ax.set_title(f"what the search optimised{named}: score of the best network (solid) and population mean (dashed)", fontsize=10)
        cax.set_ylabel("functional coverage of best (%)")
        cax.set_xlabel("generation")
        cax.set_title("beside it, the functional coverage of each island's best network", fontsize=10)
        lo, hi = 100.0 * table["best_functional_coverage"].min(), 100.0 * table["best_functional_coverage"].max()
        pad = max(1.0, 0.08 * (hi - lo))
        # A little headroom above 100 % so a finished island is not drawn on the frame.
        cax.set_ylim(max(0.0, lo - pad), min(101.5, hi + pad))
        for axis in (ax, cax):
            # Horizontal grid only: vertical lines are kept for migrations.
            axis.grid(True, axis="y", color="0.9", lw=0.6, zorder=0)
            axis.ticklabel_format(axis="x", useOffset=False, style="plain")
            axis.xaxis.set_major_locator(MaxNLocator(integer=True))

        handles = [Line2D([], [], color=colors[k], lw=2.2, label=f"island {int(isl)}") for k, isl in enumerate(islands)]
        handles += [
            Line2D([], [], color="black", lw=1.8, ls="-", label="best"),
            Line2D([], [], color="black", lw=0.9, ls="--", label="mean"),
        ]
        if marks:
            legend_style: dict[str, Any] = {**MIGRATION_STYLE, "alpha": 1.0, "lw": 1.2}
            handles.append(Line2D([], [], **legend_style, label="migration"))
        ax.legend(
            handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8.5, frameon=False, ncol=1 if len(handles) <= 12 else 2
        )

        summary = textwrap.fill(_summary_line(table, islands, marks, decimated), SUMMARY_LINE_CHARS, break_on_hyphens=False)
        fig.suptitle((title or "Convergence") + "\n" + summary, fontsize=11)
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format="png")
    finally:
        plt.close(fig)


def decimate_indices(y: np.ndarray, max_points: int = MAX_POINTS_PER_ISLAND) -> np.ndarray:
    """Indices of the points of a curve to draw: all of them, or the min and max of each bucket.

    Parameters
    ----------
    y : (n,) float
        The curve, in drawing order.
    max_points : int
        Most indices returned (at least 4).

    Returns
    -------
    (m,) intp, increasing
        ``arange(n)`` if ``n <= max_points``; otherwise, for ``max_points // 2`` equal buckets
        of consecutive points, the indices of each bucket's lowest and highest value (one if
        they coincide), plus the first and last point.  Deterministic (ties: first index).
    """
    n = len(y)
    if n <= max_points:
        return np.arange(n)
    n_buckets = max(1, (max_points - 2) // 2)
    edges = np.linspace(0, n, n_buckets + 1).astype(np.intp)
    picks = [np.array([0, n - 1], np.intp)]
    starts, stops = edges[:-1], edges[1:]
    # Buckets differ in length by at most one; pad them to one length and reduce row-wise.
    width = int((stops - starts).max())
    idx = np.minimum(starts[:, None] + np.arange(width)[None, :], (stops - 1)[:, None])
    block = np.asarray(y, np.float64)[idx]
    picks.append(idx[np.arange(n_buckets), block.argmin(axis=1)])
    picks.append(idx[np.arange(n_buckets), block.argmax(axis=1)])
    return np.unique(np.concatenate(picks))


def island_colors(k: int) -> list:
    """``k`` distinct colours: tab10 up to ten islands, tab20 (dark shades first) beyond."""
    if k <= 10:
        return [plt.get_cmap("tab10")(i) for i in range(k)]
    tab20 = plt.get_cmap("tab20")
    order = list(range(0, 20, 2)) + list(range(1, 20, 2))
    return [tab20(order[i]) for i in range(k)]


def _check_history(history: Iterable[Mapping[str, Any]] | None) -> dict[str, np.ndarray]:
    """Validate the rows and turn them into one array per key."""
    if history is None or isinstance(history, (str, bytes, dict)) or not hasattr(history, "__iter__"):
        raise ConfigError(f"history is {type(history).__name__}: pass the list of per-generation rows (dicts) of a run.")
    history = list(history)
    if len(history) == 0:
        raise ConfigError("history is empty: run at least one generation before plotting convergence.")
    for i, row in enumerate(history):
        if not isinstance(row, dict):
            raise ConfigError(f"history row {i} is a {type(row).__name__}, not a dict: pass the rows the islands record.")
        missing = [key for key in HISTORY_KEYS if key not in row]
        if missing:
            lacks = ", ".join(repr(m) for m in missing)
            raise ConfigError(f"history row {i} lacks {lacks}: every row needs {', '.join(HISTORY_KEYS)}.")
    table = {}
    for key in HISTORY_KEYS:
        try:
            values = np.array([row[key] for row in history], dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"history column {key!r} holds a value that is not a number: pass numbers only.") from exc
        if values.ndim != 1:
            raise ConfigError(f"history column {key!r} holds arrays, not one number per row: pass scalars only.")
        bad = ~np.isfinite(values)
        if bad.any():
            i = int(np.argmax(bad))
            raise ConfigError(f"history row {i} has {key} = {values[i]!r}: every value must be finite.")
        table[key] = values
    for key in ("island", "generation", "evaluations"):
        frac = table[key] != np.rint(table[key])
        if frac.any():
            i = int(np.argmax(frac))
            raise ConfigError(f"history row {i} has {key} = {table[key][i]:g}: {key} must be a whole number.")
        table[key] = table[key].astype(np.int64)
    if table["generation"].min() < 1:
        i = int(np.argmin(table["generation"]))
        raise ConfigError(f"history row {i} has generation {table['generation'][i]}: generations count from 1.")
    cov = table["best_functional_coverage"]
    if cov.min() < 0.0 or cov.max() > 1.0:
        i = int(np.argmax((cov < 0.0) | (cov > 1.0)))
        raise ConfigError(f"history row {i} has best_functional_coverage {cov[i]:g}: give it as a share between 0 and 1, not a percentage.")
    pairs = table["island"] * (int(table["generation"].max()) + 1) + table["generation"]
    _, first, counts = np.unique(pairs, return_index=True, return_counts=True)
    if (counts > 1).any():
        i = int(first[np.argmax(counts > 1)])
        raise ConfigError(
            f"history has more than one row for island {table['island'][i]}, generation {table['generation'][i]}: "
            "pass each island's rows once."
        )
    return table


def _check_migrations(migrations: Iterable[int] | None) -> list[int]:
    if migrations is None:
        return []
    try:
        values = np.array(list(migrations), dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"migrations is {migrations!r}: pass a list of generation numbers (may be empty).") from exc
    if values.ndim != 1:
        raise ConfigError("migrations holds nested lists: pass a flat list of generation numbers.")
    if values.size and (~np.isfinite(values) | (values != np.rint(values)) | (values < 0)).any():
        bad = values[~np.isfinite(values) | (values != np.rint(values)) | (values < 0)][0]
        raise ConfigError(f"migrations holds {bad!r}: each migration is the whole generation number it followed.")
    return sorted(set(int(v) for v in values))


def _migrations_text(marks: list[int]) -> str:
    n = len(marks)
    text = f"{n:,} migration{'s' if n != 1 else ''}"
    if n >= 3 and np.unique(np.diff(marks)).size == 1:
        text += f" (every {marks[1] - marks[0]:,} generations)"
    return text


def _summary_line(table: Mapping[str, np.ndarray], islands: np.ndarray, marks: list[int], decimated: bool) -> str:
    best_row = int(np.argmax(table["best"]))
    k = len(islands)
    # Evaluations and wall time are cumulative per island: total the last of each island.
    evaluations = 0
    for isl in islands:
        rows = table["island"] == isl
        evaluations += int(table["evaluations"][rows].max())
    wall = float(table["wall_s"].max())
    g_max = int(table["generation"].max())
    parts = [
        f"{k} island{'s' if k != 1 else ''}",
        f"{g_max:,} generation{'s' if g_max != 1 else ''}",
        _migrations_text(marks),
        f"best score {table['best'][best_row]:.4g} (island {table['island'][best_row]}, generation {table['generation'][best_row]:,})",
        f"best functional coverage {100.0 * table['best_functional_coverage'].max():.1f} %",
        f"{evaluations:,} evaluations",
        f"{_duration(wall)} wall",
    ]
    if decimated:
        parts.append(f"curves thinned to ≤{MAX_POINTS_PER_ISLAND:,} points (min/max kept)")
    # Non-breaking spaces inside each part, so the title wraps only between parts.
    return " · ".join(p.replace(" ", "\u00a0") for p in parts)


def _duration(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.1f} s"
    if seconds < 7200:
        return f"{seconds / 60:.1f} min"
    return f"{math.floor(seconds / 3600)} h {round(seconds % 3600 / 60):02d} min"
