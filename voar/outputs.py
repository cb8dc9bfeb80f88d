"""The outputs stage of a run: its summary, its store rows and tables, its files and pictures.

Everything here is written into the run's working folder (``<store>/.partial-<run id>/``),
which ``run_job`` renames to ``<store>/<run id>/`` only once every file is there; the store row
is written last (``run_row`` and ``run_metrics``), so a run is visible only when complete.
"""

from __future__ import annotations

import json
import platform
from collections.abc import Iterable
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from voar.poses import pose_columns
from voar.versions import package_versions

if TYPE_CHECKING:
    from voar.config import Job
    from voar.evaluate import Plan
    from voar.grid import Baseline
    from voar.inputs import Inputs
    from voar.optimize.search import Search
    from voar.route.plan import Route


@dataclass(frozen=True)
class Flight:
    """What will be flown: the routes of the network and of the grid, the mission (stowed and
    audited where there are private zones), its audit, and the mission files written."""

    route: Any
    grid_route: Any
    mission: Any
    audit: Any
    files: list
    skipped: dict


def route_summary(route: Route) -> dict:
    return {
        "sorties": len(route.sorties),
        "flight_time_s": route.time_s,
        "photos_on_the_move": int(sum(int((~s.stops).sum()) for s in route.sorties)),
        "distance_m": route.distance_m,
        "min_clearance_m": route.min_clearance_m,
        "max_agl_m": route.max_agl_m,
        "battery_s": route.battery_s,
        "home": [float(v) for v in route.home],
        "notes": list(route.notes),
    }


def run_summary(
    job: Job, run_id: str, started: datetime, inputs: Inputs, base: Baseline, search: Search, plan: Plan, flight: Flight, work: Path
) -> dict:
    """``summary.json``: what was asked, on what, what the search did, what the plan gives."""
    from voar.route.estimate import flight_estimate_for

    spec, site, result = job.spec, inputs.site, search.result
    summary = {
        "run_id": run_id,
        "job": spec.name,
        "seed": spec.optimizer.seed,
        "overrides": list(job.overrides),
        "started": started.isoformat(),
        "finished": datetime.now(UTC).isoformat(),
        "host": platform.node(),
        "versions": package_versions(),
        "site": site.summary(),
        "camera": inputs.camera.as_dict(derived=True),
        "objective": spec.fitness.objective,
        "optimizer": {
            "backend": spec.optimizer.backend,
            "islands": spec.optimizer.islands,
            "generations": result.generations,
            "max_generations": spec.optimizer.generations,
            "stopped": result.stopped,
            "stall_generations": spec.optimizer.stall_generations,
            "stall_tolerance": spec.optimizer.stall_tolerance,
            "time_budget_s": spec.optimizer.time_budget_s,
            "evaluations": int(sum(i.evaluations for i in result.islands)),
            "migrations": len(result.migrations),
            "wall_s": result.wall_s,
        },
        "metrics": plan.evaluation.metrics,
        "route": {
            **route_summary(flight.route),
            "estimated_flight_time_s": flight_estimate_for(site, spec.route, inputs.camera).of(plan.poses),
            "max_flight_min": spec.route.max_flight_min,
            "aircraft": spec.route.aircraft,
            "speed_mps": spec.route.speed_mps,
        },
        "first_generation_metrics": plan.first_evaluation.metrics,
        "grid": {
            "metrics": base.evaluation.metrics,
            "altitude_agl_m": base.plan.altitude_agl_m,
            "angle_deg": base.plan.angle_deg,
            "spacing_m": list(base.plan.spacing_m),
            "notes": list(base.plan.notes),
            "route": route_summary(flight.grid_route),
        },
    }
    if search.photos is not None:
        summary["photos"] = search.photos
    if search.tiles is not None:
        summary["tiles"] = search.tiles
    summary["missions"] = sorted(str(p.relative_to(work)) for p in flight.files)
    summary["missions_skipped"] = flight.skipped
    summary["job_dir"] = str(job.base_dir)
    if flight.audit is not None:
        summary["privacy"] = {
            "mode": inputs.privacy.mode,
            "repairs": plan.repairs,
            **{k: v for k, v in flight.audit.summary().items() if not k.startswith("per_")},
        }
    return summary


def run_tables(inputs: Inputs, search: Search, plan: Plan, flight: Flight) -> dict:
    """The run's detail tables for the store: cameras, waypoints, coverage, generations, and
    photos (a target search) and privacy (a job with private zones) when there are any."""
    site, poses, evaluation, route, result = inputs.site, plan.poses, plan.evaluation, flight.route, search.result
    cameras = {**pose_columns(poses, site.frame), "samples_seen": evaluation.camera_views}
    rows = [(k, q, int(c)) for k, s in enumerate(route.sorties) for q, c in enumerate(s.photos)]
    arrival = np.concatenate([s.arrival_s for s in route.sorties]) if rows else np.zeros(0)
    cam = np.array([r[2] for r in rows], dtype=np.int64)
    wlon, wlat = site.frame.to_lonlat(poses[cam, 0], poses[cam, 1])
    waypoints = {
        "sortie": np.array([r[0] for r in rows], dtype=np.int64),
        "sequence": np.array([r[1] for r in rows], dtype=np.int64),
        "camera": cam,
        "x": poses[cam, 0],
        "y": poses[cam, 1],
        "z": poses[cam, 2],
        "lat": wlat,
        "lon": wlon,
        "alt": poses[cam, 2],
        "yaw_deg": poses[cam, 3],
        "pitch_deg": poses[cam, 4],
        "arrival_s": arrival,
    }
    samples = site.samples
    coverage = {
        "sample": np.arange(samples.n),
        "x": samples.xyz[:, 0],
        "y": samples.xyz[:, 1],
        "z": samples.xyz[:, 2],
        "kind": samples.kind.astype(np.int8),
        "area_m2": samples.area_m2,
        "views": evaluation.views,
        "sectors": evaluation.sectors_occupied,
        "best_gsd_m": evaluation.best_gsd_m,
    }
    tables = {"cameras": cameras, "waypoints": waypoints, "coverage": coverage}
    if result.history:
        tables["generations"] = {key: [row[key] for row in result.history] for key in result.history[0]}
    if search.tiles is not None:
        for name in ("tiles", "seams"):
            rows = search.tiles[name]
            if rows:
                tables[name] = {key: [row[key] for row in rows] for key in rows[0]}
    if search.photos is not None:
        from voar.optimize.fewest import curve_rows

        tables["photos"] = curve_rows(search.photos["curve"], search.photos["grid_curve"])
    if flight.audit is not None:
        from voar.privacy.report import privacy_rows

        tables["privacy"] = privacy_rows(site, flight.audit)
    return tables


def write_run_files(work: Path, job: Job, inputs: Inputs, base: Baseline, search: Search, plan: Plan, flight: Flight) -> None:
    """The run's poses, history and pictures (site, coverage, convergence, 3D network, route,
    profile, photos curve, privacy audit) into ``work``."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from voar.mission.model import local_footprints
    from voar.plots.convergence import plot_convergence
    from voar.plots.coverage import plot_coverage
    from voar.plots.network3d import plot_network_3d
    from voar.plots.route import plot_profile, plot_route_3d, plot_route_plan
    from voar.plots.site import plot_site
    from voar.poses import write_poses
    from voar.report.tables import OBJECTIVE_LABELS

    site, poses, evaluation, route, result = inputs.site, plan.poses, plan.evaluation, flight.route, search.result
    grid_plan, grid_eval = base.plan, base.evaluation
    write_poses(work / "network.parquet", poses, site.frame)
    write_poses(work / "network.csv", poses, site.frame)
    write_poses(work / "grid.csv", grid_plan.poses, site.frame)
    if result.history:
        columns = {key: [row[key] for row in result.history] for key in result.history[0]}
        pq.write_table(pa.table(columns), work / "history.parquet")
    min_views = job.spec.fitness.min_views
    shown = ("coverage", "functional_coverage", "wall_functional_coverage", "median_gsd_m")
    plot_site(site, work / "site.png")
    plot_coverage(
        site,
        evaluation.views,
        min_views,
        work / "coverage.png",
        poses=poses,
        title=f"{site.name}: optimised network",
        metrics={k: evaluation.metrics[k] for k in shown if k in evaluation.metrics},
    )
    plot_coverage(
        site,
        grid_eval.views,
        min_views,
        work / "grid-coverage.png",
        poses=grid_plan.poses,
        title=f"{site.name}: standard grid",
        metrics={k: grid_eval.metrics[k] for k in shown if k in grid_eval.metrics},
    )
    if result.history:
        plot_convergence(
            result.history,
            result.migrations,
            work / "convergence.png",
            title=site.name,
            objective=OBJECTIVE_LABELS[job.spec.fitness.objective],
        )
    plot_network_3d(site, plan.first_poses, poses, work / "network3d.png", title=site.name)
    paths = [s.path for s in route.sorties]
    shots = [poses[s.photos, :3] for s in route.sorties]
    plot_route_3d(site, paths, shots, route.home, work / "route3d.png", title=site.name)
    plot_route_plan(site, paths, shots, route.home, work / "route-plan.png", title=site.name)
    plot_profile(site, paths, work / "profile.png", job.spec.route.min_clearance_m, title=site.name)
    if search.tiles is not None:
        from voar.plots.tiles import plot_tiles

        plot_tiles(site, search.tiles, poses, work / "tiles.png", title=site.name)
    if search.photos is not None:
        from voar.plots.photos import plot_photos

        plot_photos(
            search.photos,
            work / "photos.png",
            title=f"{site.name}: photos for {100 * search.photos['target_fc']:.0f} % functional coverage",
        )
    if flight.audit is not None:
        from voar.privacy.report import write_audit

        write_audit(
            work / "privacy", site, flight.audit, inputs.privacy.zones, paths, local_footprints(flight.mission, site.frame), site.name
        )


def write_summary(work: Path, summary: dict) -> None:
    (work / "summary.json").write_text(json.dumps(summary, indent=2, default=float), encoding="utf-8")


def run_metrics(summary: dict, search: Search, flight: Flight) -> dict:
    """The numbers of the run's store row: the plan's metrics, its route's, the grid's and its
    route's, the target search's and the privacy audit's."""
    metrics = {k: v for k, v in summary["metrics"].items() if isinstance(v, (int, float))}
    metrics["search_generations"] = summary["optimizer"]["generations"]
    metrics.update({f"route_{k}": v for k, v in route_summary(flight.route).items() if isinstance(v, (int, float))})
    metrics.update({f"grid_{k}": v for k, v in summary["grid"]["metrics"].items() if isinstance(v, (int, float))})
    metrics.update({f"grid_route_{k}": v for k, v in route_summary(flight.grid_route).items() if isinstance(v, (int, float))})
    if search.photos is not None:
        metrics.update({"target_fc": search.photos["target_fc"], "target_reached": int(search.photos["reached"])})
        if search.photos["grid_photos"] is not None:
            metrics["grid_target_photos"] = search.photos["grid_photos"]
    audit = flight.audit
    if audit is not None:
        metrics.update(
            {"privacy_samples": audit.samples.n, "privacy_seen": audit.n_seen, "privacy_sectors_touched": int(audit.sectors_touched.sum())}
        )
    return metrics


def run_row(
    job: Job,
    run_id: str,
    started: datetime,
    metrics: dict | None = None,
    timings: dict | None = None,
    files: Iterable[str] = (),
    sweep_id: str | None = None,
    stopped: str | None = None,
) -> dict:
    """The run's row of the store's ``runs`` table (``RunStore.record``); ``stopped`` why its
    search ended (``ArchipelagoResult.stopped``)."""
    return {
        "run_id": run_id,
        "sweep_id": sweep_id,
        "job_name": job.spec.name,
        "job_toml": job.text,
        "overrides": list(job.overrides),
        "seed": job.spec.optimizer.seed,
        "versions": package_versions(),
        "host": platform.node(),
        "started": started,
        "metrics": metrics or {},
        "timings": timings or {},
        "files": list(files),
        "stopped": stopped,
    }
