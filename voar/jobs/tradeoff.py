"""Coverage against flight time: a sweep over ``fitness.flight_weight`` (and the photo count),
and the non-dominated plans it finds.

``tradeoff_sweep`` writes the sweep a surveyor would write by hand: the base job, with
``fitness.flight_weight`` at 0 (coverage alone) and at ``points - 1`` weights spaced evenly on a
log scale from ``WEIGHT_RANGE[0]`` to ``WEIGHT_RANGE[1]`` (a minute of flight worth 1 % to
100 % of the survey's weight), times the photo counts asked for.  It runs as any sweep does
(``voar.jobs.sweep``: Ray tasks on a cluster, or one run after another here), and every point is
a normal run in the store.  ``front`` keeps the runs no other run beats on functional coverage,
flight time and photos at once; ``write_tradeoff`` draws them with the standard grid of each
photo count and the thesis' reference, and writes the table and a page to open and send.
"""

from __future__ import annotations

import csv
import hashlib
import json
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from voar.errors import SweepError
from voar.fileio import atomic_path

if TYPE_CHECKING:
    from voar.jobs.sweep import Sweep
    from voar.store import RunStore

#: The smallest and largest non-zero flight weight a trade-off sweep tries.
WEIGHT_RANGE = (0.01, 1.0)
#: Rojas (2014): the thesis' optimised network (80 photos) and its standard grid.
THESIS_REFERENCE = {"optimised": (17.0, 0.64), "grid_flight_min": 9.5}


def flight_weights(points: int) -> list[float]:
    """0, then ``points - 1`` weights evenly spaced on a log scale over ``WEIGHT_RANGE``."""
    if points < 2:
        raise SweepError(f"A trade-off needs at least 2 points (got {points}): use --points 2 or more.")
    lo, hi = np.log10(WEIGHT_RANGE[0]), np.log10(WEIGHT_RANGE[1])
    return [0.0, *(round(float(w), 6) for w in np.logspace(lo, hi, points - 1))]


def tradeoff_sweep(
    job_path: Path, points: int, photos: list[int] | None = None, overrides: Sequence[str] = (), cwd: Path | None = None
) -> Sweep:
    """The trade-off's sweep (``voar.jobs.sweep.Sweep``) over a job file."""
    from voar.jobs.sweep import sweep_from_text

    job_path = Path(job_path)
    try:
        job_text = job_path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SweepError(f"Job file '{job_path}' does not exist: check the path.") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SweepError(f"Job file '{job_path}' cannot be read ({exc}): give a job TOML file.") from exc
    if photos is not None and (not photos or any(p < 1 for p in photos)):
        raise SweepError(f"--photos needs photo counts of at least 1 (got {photos}): e.g. --photos 40,60,80.")
    weights = flight_weights(points)
    vary = {"fitness.flight_weight": weights}
    if photos:
        vary["network.photos"] = sorted(set(photos))
    for text in overrides:
        key = text.split("=", 1)[0].strip()
        if key in vary:
            how = "--points" if key == "fitness.flight_weight" else "--photos"
            raise SweepError(
                f"{key} is what the trade-off varies, so --set {key} would be overridden: leave it out (the trade-off's {how} chooses it)."
            )
    digest = hashlib.sha256(json.dumps([job_path.stem, vary], sort_keys=True).encode()).hexdigest()[:6]
    name = f"tradeoff-{job_path.stem}-{digest}"
    text = f'[sweep]\nname = "{name}"\njob = "{job_path.name}"\nmode = "grid"\n[vary]\n' + "".join(
        f"{key} = {json.dumps(values)}\n" for key, values in vary.items()
    )
    base = str(job_path.resolve().parent)
    sweep = sweep_from_text(text, f"{name}.toml", job_text, job_path.name, base, tuple(overrides))
    root = Path(sweep.store_path).expanduser()
    if not root.is_absolute():
        absolute = (Path(cwd or Path.cwd()) / root).resolve()
        sweep = sweep_from_text(
            text, f"{name}.toml", job_text, job_path.name, base, (*overrides, f"store.path={json.dumps(str(absolute))}")
        )
    return sweep


def points_of(store: RunStore, sweep: Sweep) -> list[dict]:
    """One point per finished run of ``sweep``: its coverage, flight, photos and its grid's."""
    rows = {r["run_id"]: r for r in store.runs().to_pylist() if r.get("status") == "ok"}
    out = []
    for run in sweep.runs:
        row = rows.get(run.run_id)
        if row is None:
            continue
        values = dict(run.values)
        out.append(
            {
                "run_id": run.run_id,
                "flight_weight": float(values.get("fitness.flight_weight", 0.0)),
                "photos": int(row["photos"]),
                "functional_coverage": float(row["functional_coverage"]),
                "flight_min": float(row["route_flight_time_s"]) / 60.0,
                "sorties": int(row["route_sorties"]),
                "grid_functional_coverage": float(row["grid_functional_coverage"]),
                "grid_flight_min": float(row["grid_route_flight_time_s"]) / 60.0,
                "grid_photos": int(row["grid_photos"]),
            }
        )
    return out


def front(points: list[dict]) -> list[dict]:
    """The points no other point dominates (at least as much coverage, no longer flight, no more
    photos, and better in one), by flight time."""

    def dominates(a: dict, b: dict) -> bool:
        at_least = (
            a["functional_coverage"] >= b["functional_coverage"] and a["flight_min"] <= b["flight_min"] and a["photos"] <= b["photos"]
        )
        better = a["functional_coverage"] > b["functional_coverage"] or a["flight_min"] < b["flight_min"] or a["photos"] < b["photos"]
        return at_least and better

    kept = [p for p in points if not any(dominates(q, p) for q in points if q is not p)]
    return sorted(kept, key=lambda p: (p["flight_min"], -p["functional_coverage"]))


def write_tradeoff(out_dir: Path, sweep: Sweep, points: list[dict], title: str) -> dict:
    """``tradeoff.png``, ``tradeoff.csv`` and ``tradeoff.html`` in ``out_dir``; returns the summary."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    best = front(points)
    on_front = {p["run_id"] for p in best}
    with atomic_path(out_dir / "tradeoff.csv") as tmp:
        with open(tmp, "w", newline="", encoding="utf-8") as fh:
            fields = [
                "run_id",
                "on_front",
                "flight_weight",
                "photos",
                "functional_coverage",
                "flight_min",
                "sorties",
                "grid_functional_coverage",
                "grid_flight_min",
                "grid_photos",
            ]
            writer = csv.DictWriter(fh, fieldnames=fields)
            writer.writeheader()
            for p in sorted(points, key=lambda p: (p["photos"], p["flight_weight"])):
                writer.writerow({**{k: p[k] for k in fields if k in p}, "on_front": p["run_id"] in on_front})
    summary: dict[str, Any] = {
        "sweep_id": sweep.sweep_id,
        "store": sweep.store_path,
        "points": len(points),
        "front": best,
        "grids": _grids(points),
    }
    from voar.plots.tradeoff import plot_tradeoff

    png = plot_tradeoff(points, best, summary["grids"], THESIS_REFERENCE, out_dir / "tradeoff.png", title)
    _write_page(out_dir / "tradeoff.html", summary, points, png, title)
    with atomic_path(out_dir / "tradeoff.json") as tmp:
        tmp.write_text(json.dumps(summary, indent=1), encoding="utf-8")
    return summary


def _grids(points: list[dict]) -> list[dict]:
    """The standard grid of each photo count (the same for every flight weight)."""
    grids: dict[int, dict] = {}
    for p in points:
        grids.setdefault(
            p["photos"],
            {"photos": p["grid_photos"], "functional_coverage": p["grid_functional_coverage"], "flight_min": p["grid_flight_min"]},
        )
    return [grids[k] for k in sorted(grids)]


def _write_page(path: Path, summary: dict, points: list[dict], png: bytes, title: str) -> None:
    from voar.report.page import Page, paragraph, picture, table

    page = Page(
        title=f"{title}: coverage against flight time",
        subtitle=[f"sweep {summary['sweep_id']}, {summary['points']} runs, store {summary['store']}"],
        known=(("front", "Non-dominated plans"), ("all", "Every run")),
    )
    rows = [
        [
            f"{p['flight_min']:.2f}",
            f"{100 * p['functional_coverage']:.1f} %",
            p["photos"],
            p["sorties"],
            f"{p['flight_weight']:g}",
            p["run_id"],
        ]
        for p in summary["front"]
    ]
    header = ["flight (min)", "functional coverage", "photos", "sorties", "fitness.flight_weight", "run (voar report RUN_ID)"]
    grids = "; ".join(
        f"{g['photos']} photos: {100 * g['functional_coverage']:.1f} % in {g['flight_min']:.2f} min" for g in summary["grids"]
    )
    page.add(
        "front",
        picture(png, "functional coverage against flight time")
        + table(header, rows, {0, 2, 3, 4})
        + paragraph(f"Standard grid: {grids}.", "note"),
    )
    everything = [
        [
            f"{p['flight_min']:.2f}",
            f"{100 * p['functional_coverage']:.1f} %",
            p["photos"],
            p["sorties"],
            f"{p['flight_weight']:g}",
            p["run_id"],
        ]
        for p in sorted(points, key=lambda p: p["flight_min"])
    ]
    page.add("all", table(header, everything, {0, 2, 3, 4}))
    with atomic_path(path) as tmp:
        tmp.write_text(page.html(), encoding="utf-8")
