"""Flights as flown: batteries and minutes of VOAR's network beside the grid a ground station
flies, per AOI, and the ground station's own estimate of that grid.

    .venv/bin/python benchmarks/flight.py [--sizes 6.25,25,100] [--demo] [--out DIR] [--markdown]

Each size is the survey ``benchmarks/scale.py`` plans (the Minnesota DEM tiled, a square AOI,
DJI Phantom 4 RTK, nadir, 60-90 m above ground, 64 / 250 / 1,000 photos), one ``voar plan``
at the job's defaults: the route values come from the aircraft's profile (``voar.aircraft``),
photos on the move.  Beside the network, the standard grid the run flies as its baseline, at
the photo count its overlaps give, timed by the same flight model; and QGroundControl's
estimate of that grid's flight, computed as its ``MissionController::_recalcMissionFlightStatus``
computes it (take-off at the ascent speed, every leg's horizontal distance at the hover speed,
no acceleration, no turn, no time at a photo unless hover-and-capture, landing at the descent
speed), with the aircraft's cruise speed as the hover speed and QGC's default offline ascent
and descent speeds.

``--demo`` plans the built-in demo too (``jobs/demo-mill.toml``).

Prints the ratios first (network against grid, the model against QGC's estimate) and the
targets, then the absolute figures.  Raw rows go to ``--out``/flight.json.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

from scale import DEFAULT_PHOTOS, MINNESOTA, ROOT, plan, size_tag, table, terrain_copies, tiled_dem, write_job  # noqa: E402

#: QGroundControl's default offline-editing ascent and descent speeds (App settings), m/s.
QGC_ASCENT_MPS = 5.0
QGC_DESCENT_MPS = 3.0
#: The targets: a square kilometre's grid in at most this many sorties; the network's flight
#: within this many times the grid's and at most one sortie more.
GRID_SORTIES_1KM2 = 4
TIME_RATIO = 1.2
EXTRA_SORTIES = 1


def qgc_estimate_s(route_spec, grid_route) -> float:
    """QGroundControl's flight time of the grid's sorties, each flown as its own mission."""
    total = 0.0
    for sortie in grid_route.sorties:
        path = sortie.path  # ground, take-off height, waypoints..., take-off height, ground
        climb = path[1, 2] - path[0, 2]
        legs = path[1:-1]
        horizontal = float(sum(math.hypot(*(b[:2] - a[:2])) for a, b in zip(legs[:-1], legs[1:])))
        total += climb / QGC_ASCENT_MPS + horizontal / route_spec.speed_mps + climb / QGC_DESCENT_MPS
    return total


def grid_route_for(job_path: Path):
    """The job's standard grid and its route, in this process (the run's own baseline)."""
    from voar.config import load_job
    from voar.grid import standard_grid
    from voar.inputs import camera_for, grid_spec_for, site_for
    from voar.route.plan import plan_route

    job = load_job(job_path)
    site, camera = site_for(job), camera_for(job)
    grid = standard_grid(site, camera, grid_spec_for(job), job.spec.network)
    return job.spec.route, grid, plan_route(site, grid.poses, job.spec.route, job.spec.network, camera, seed=job.spec.optimizer.seed)


def measure(name: str, job: Path, out: Path) -> dict:
    row = plan(job, [], out / f"{name}.log")
    route_spec, grid, grid_route = grid_route_for(job)
    row.update(name=name, route_spec=route_spec.model_dump(), grid_photos=grid.n)
    row["qgc_grid_s"] = qgc_estimate_s(route_spec, grid_route)
    row["grid_on_the_move"] = int(sum(int((~s.stops).sum()) for s in grid_route.sorties))
    return row


def figures(row: dict) -> dict:
    s = row.get("summary") or {}
    net, grid = s.get("route", {}), s.get("grid", {}).get("route", {})
    return {
        "photos": s.get("metrics", {}).get("photos") or s.get("network", {}).get("photos"),
        "net_sorties": net.get("sorties"),
        "net_min": (net.get("flight_time_s") or math.nan) / 60.0,
        "net_moving": net.get("photos_on_the_move"),
        "grid_photos": row.get("grid_photos"),
        "grid_sorties": grid.get("sorties"),
        "grid_min": (grid.get("flight_time_s") or math.nan) / 60.0,
        "grid_moving": row.get("grid_on_the_move"),
        "qgc_min": row.get("qgc_grid_s", math.nan) / 60.0,
        "plan_s": row.get("wall_s"),
        "aircraft": row.get("route_spec", {}).get("aircraft"),
    }


def report(rows: list[dict], markdown: bool) -> None:
    ratios, targets, absolute = [], [], []
    for row in rows:
        f = figures(row)
        ratios.append(
            [
                row["name"],
                f"{f['net_min'] / f['grid_min']:.2f}x",
                f"{f['grid_min'] / f['qgc_min']:.2f}x",
            ]
        )
        checks = [
            f"{'met' if f['net_min'] <= TIME_RATIO * f['grid_min'] else 'NOT met'} ({f['net_min'] / f['grid_min']:.2f}x)",
            f"{'met' if f['net_sorties'] <= f['grid_sorties'] + EXTRA_SORTIES else 'NOT met'} ({f['net_sorties']} vs {f['grid_sorties']})",
        ]
        if row["name"] == size_tag(100.0):
            checks.append(f"{'met' if f['grid_sorties'] <= GRID_SORTIES_1KM2 else 'NOT met'} ({f['grid_sorties']} sorties)")
        else:
            checks.append("-")
        targets.append([row["name"], *checks])
        absolute.append(
            [
                row["name"],
                f"{f['aircraft'] or 'none'}",
                f"{f['photos']}",
                f"{f['net_sorties']}, {f['net_min']:.1f} min",
                f"{f['net_moving']}",
                f"{f['grid_photos']}, {f['grid_sorties']}, {f['grid_min']:.1f} min",
                f"{f['grid_moving']}",
                f"{f['qgc_min']:.1f} min",
                f"{f['plan_s']:.0f} s",
            ]
        )
    table("Ratios (same run)", ["AOI", "network / grid flight", "grid: VOAR's model / QGC's estimate"], ratios, markdown)
    table(
        "Targets",
        [
            "AOI",
            f"network <= {TIME_RATIO}x grid's flight",
            f"network sorties <= grid's + {EXTRA_SORTIES}",
            f"1 km2 grid <= {GRID_SORTIES_1KM2} sorties",
        ],
        targets,
        markdown,
    )
    table(
        "Absolute figures",
        [
            "AOI",
            "aircraft",
            "photos",
            "network: sorties, flight",
            "on the move",
            "grid: photos, sorties, flight",
            "on the move",
            "QGC's estimate of the grid",
            "voar plan",
        ],
        absolute,
        markdown,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="6.25,25,100", help="AOI sizes in hectares, comma-separated")
    parser.add_argument("--demo", action="store_true", help="also plan the built-in demo job")
    parser.add_argument("--out", type=Path, default=None, help="folder for jobs, runs and results (default: a temporary one)")
    parser.add_argument("--markdown", action="store_true")
    args = parser.parse_args()
    out = args.out or Path(tempfile.mkdtemp(prefix="voar-flight-"))
    out.mkdir(parents=True, exist_ok=True)
    sizes = [float(s) for s in args.sizes.split(",") if s]
    rows = []
    if sizes:
        copies = max(terrain_copies(ha) for ha in sizes)
        dem = out / f"dem_minnesota_{copies}x{copies}.tif"
        if not dem.exists():
            tiled_dem(MINNESOTA, dem, tiles=copies)
        for ha in sizes:
            job = write_job(out, dem, ha, DEFAULT_PHOTOS.get(ha, max(1, round(10 * ha))))
            print(f"planning {size_tag(ha)} ...", file=sys.stderr, flush=True)
            rows.append(measure(size_tag(ha), job, out))
    if args.demo:
        demo = out / "demo-mill.toml"
        text = (ROOT / "jobs" / "demo-mill.toml").read_text(encoding="utf-8")
        demo.write_text(text.replace('path = "runs"', f'path = "{(out / "runs").as_posix()}"'), encoding="utf-8")
        print("planning the demo ...", file=sys.stderr, flush=True)
        rows.append(measure("demo", demo, out))
    for row in rows:
        if row.get("rc"):
            sys.exit(f"{row['name']}: voar plan failed: {row.get('error')}")
    (out / "flight.json").write_text(json.dumps(rows, indent=1, default=str), encoding="utf-8")
    print(f"results in {out}", file=sys.stderr)
    report(rows, args.markdown)


if __name__ == "__main__":
    main()
