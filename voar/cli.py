"""The ``voar`` command.

Exit codes (as ruff): 0 success; 1 ran and found problems (``voar audit`` saw private sectors,
``voar upload`` could not reach or convince the vehicle); 2 bad input or usage.  Every
``VoarError`` becomes one ``voar: error: ...`` line on stderr with exit 2 and no traceback;
anything else is a bug and keeps its traceback.  Progress goes to stderr, results to stdout.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable, Sequence
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click

from voar.cli_options import json_option, set_option
from voar.errors import IslandFailed, UploadError, VoarError
from voar.jobs.cli import COMMANDS as JOB_COMMANDS

if TYPE_CHECKING:
    import numpy as np
    import numpy.typing as npt

    from voar.config import Job, MissionSpec
    from voar.evaluate import Evaluation
    from voar.mission.model import Mission
    from voar.site import Site
    from voar.store.runstore import RunStore

DEMO_JOB = resources.files("voar") / "data" / "demo-mill.toml"


def _err(msg: str) -> None:
    click.echo(msg, err=True)


def _print_json(data: object) -> None:
    click.echo(json.dumps(data, indent=2, default=str))


def _load(job_path: Path, overrides: tuple[str, ...]) -> Job:
    from voar.config import load_job

    return load_job(job_path, overrides)


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="voar")
def cli() -> None:
    """VOAR: plan UAV photo missions for 3D reconstruction."""


for _command in JOB_COMMANDS:  # submit, jobs, logs, wait, cancel, sweep (on a Ray cluster)
    cli.add_command(_command)


@cli.command()
@json_option
def sites(as_json: bool) -> None:
    """List the built-in sites with size, cell, CRS and height range."""
    from voar.config import SiteSpec
    from voar.site import build_site
    from voar.site.demo import BUILTIN_SITES

    rows = []
    for name, builtin in BUILTIN_SITES.items():
        site = build_site(SiteSpec(demo=name))
        summary = site.summary()
        xmin, ymin, xmax, ymax = site.aoi_local.bounds
        rows.append(
            {
                "name": name,
                "description": builtin.description,
                "size_m": [round(xmax - xmin, 1), round(ymax - ymin, 1)],
                "cell_m": summary["cell_m"],
                "crs": summary["crs"],
                "height_range_m": summary["height_range_m"],
                "samples": summary["samples"],
                "origin": builtin.origin,
            }
        )
    if as_json:
        _print_json(rows)
        return
    click.echo(f"{'name':<17} {'size (m)':>13} {'cell':>6} {'CRS':>11} {'heights (m)':>15} {'samples':>8}  description")
    for r in rows:
        size = f"{r['size_m'][0]:.0f} x {r['size_m'][1]:.0f}"
        lo, hi = r["height_range_m"]
        click.echo(
            f"{r['name']:<17} {size:>13} {r['cell_m']:>5g}m {r['crs']:>11} {lo:>7.1f}-{hi:<7.1f} {r['samples']:>8}  {r['description']}"
        )


@cli.command()
@json_option
def cameras(as_json: bool) -> None:
    """List the camera catalog with field of view and the distance giving 1 cm/px."""
    from voar.camera import list_cameras

    rows: list[dict[str, Any]] = []
    for cam in list_cameras():
        rows.append(
            {
                "name": cam.name,
                "label": cam.label,
                "drone": cam.drone,
                "sensor_mm": [cam.sensor_w_mm, cam.sensor_h_mm],
                "focal_mm": cam.focal_mm,
                "image_px": [cam.image_w_px, cam.image_h_px],
                "hfov_deg": round(cam.hfov_deg, 1),
                "vfov_deg": round(cam.vfov_deg, 1),
                "distance_1cm_m": round(cam.distance_for_gsd_m(0.01), 1),
                "gimbal_pitch_deg": [cam.gimbal_pitch_min_deg, cam.gimbal_pitch_max_deg],
            }
        )
    if as_json:
        _print_json(rows)
        return
    click.echo(f"{'name':<30} {'sensor (mm)':>13} {'f (mm)':>7} {'image (px)':>12} {'HFOV':>6} {'VFOV':>6} {'1 cm/px at':>11}")
    for r in rows:
        sensor = f"{r['sensor_mm'][0]:.2f}x{r['sensor_mm'][1]:.2f}"
        image = f"{r['image_px'][0]}x{r['image_px'][1]}"
        click.echo(
            f"{r['name']:<30} {sensor:>13} {r['focal_mm']:>7.2f} {image:>12} {r['hfov_deg']:>5.1f}° {r['vfov_deg']:>5.1f}° {r['distance_1cm_m']:>9.1f} m"
        )


@cli.command()
@click.argument("job_path", metavar="JOB.toml", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--plot", "plot_path", type=click.Path(dir_okay=False, path_type=Path), help="Write the site picture (PNG) here.")
@set_option
@json_option
def site(job_path: Path, plot_path: Path | None, overrides: tuple[str, ...], as_json: bool) -> None:
    """Summarise a job's site: CRS, grid, heights, samples by kind."""
    from voar.inputs import site_for

    job = _load(job_path, overrides)
    s = site_for(job)
    summary = s.summary()
    if plot_path is not None:
        from voar.plots.site import plot_site

        plot_site(s, plot_path)
        summary["plot"] = str(plot_path)
    if as_json:
        _print_json(summary)
    else:
        _print_site(summary)


def _print_site(summary: dict) -> None:
    counts = summary["samples_by_kind"]
    areas = summary["area_by_kind_m2"]
    lo, hi = summary["height_range_m"]
    click.echo(f"site        {summary['name']}  (AOI '{summary['aoi']['name']}', {summary['aoi_area_m2']:,.0f} m²)")
    lon, lat = summary["centroid_lonlat"]
    click.echo(f"centroid    {abs(lat):.6f}° {'N' if lat >= 0 else 'S'}, {abs(lon):.6f}° {'E' if lon >= 0 else 'W'}")
    click.echo(f"frame       {summary['crs']} ({summary['crs_name']})")
    click.echo(f"terrain     {summary['dem']}")
    click.echo(f"grid        {summary['grid'][1]} x {summary['grid'][0]} nodes at {summary['cell_m']:g} m, heights {lo:.1f}–{hi:.1f} m")
    click.echo(
        f"samples     {summary['samples']:,}: ground {counts['ground']:,} ({areas['ground']:,.0f} m²), "
        f"roof {counts['roof']:,} ({areas['roof']:,.0f} m²), wall {counts['wall']:,} ({areas['wall']:,.0f} m²)"
    )
    for note in summary["notes"]:
        click.echo(f"note        {note}")
    if "plot" in summary:
        click.echo(f"picture     {summary['plot']}")


@cli.command()
@click.argument("job_path", metavar="JOB.toml", type=click.Path(dir_okay=False, path_type=Path))
@click.option(
    "--resume",
    "resume_dir",
    type=click.Path(file_okay=False, path_type=Path),
    help="Continue an interrupted run from its .partial-<run id> directory.",
)
@click.option("--quiet", is_flag=True, help="No progress bar.")
@click.option(
    "--method",
    type=click.Choice(["ga", "greedy"]),
    default=None,
    help="ga: the islands (the default); greedy: the lazy greedy network alone, a quick preview (optimizer.method).",
)
@set_option
@json_option
def plan(job_path: Path, resume_dir: Path | None, quiet: bool, method: str | None, overrides: tuple[str, ...], as_json: bool) -> None:
    """Plan a survey: optimise the camera network and write a run directory under store.path."""
    if method is not None:
        overrides = (*overrides, f'optimizer.method="{method}"')
    _plan(_load(job_path, overrides), as_json, resume_dir, quiet)


@cli.command()
@click.option("--quiet", is_flag=True, help="No progress bar.")
@set_option
@json_option
def demo(quiet: bool, overrides: tuple[str, ...], as_json: bool) -> None:
    """Plan the built-in demo job (the Tintic mill, jobs/demo-mill.toml)."""
    from voar.config import job_from_text

    job = job_from_text(DEMO_JOB.read_text(encoding="utf-8"), path=Path("demo-mill.toml"), overrides=overrides, base_dir=Path.cwd())
    _plan(job, as_json, None, quiet)


def _plan(job: Job, as_json: bool, resume_dir: Path | None = None, quiet: bool = False) -> None:
    from voar.pipeline import run_job
    from voar.progress import OptimizerProgress
    from voar.report.tables import comparison_rows, objective_line, stop_phrase

    with OptimizerProgress(enabled=not quiet) as bar:
        result = run_job(job, progress=bar.update, resume_dir=resume_dir, say=_err)
    summary = result.summary
    if as_json:
        _print_json(summary)
        return
    click.echo(f"optimised   {objective_line(summary, job.spec.fitness.objective)}")
    site_summary = dict(summary["site"])
    _print_site(site_summary)
    cam = result.camera
    click.echo(f"camera      {cam.label}: {cam.hfov_deg:.1f}° x {cam.vfov_deg:.1f}° FOV, far limit {summary['metrics']['far_m']:g} m")
    opt = summary["optimizer"]
    if opt["stopped"] == "greedy":
        click.echo(f"optimiser   lazy greedy over the candidate lattice, {opt['wall_s']:.1f} s (no islands: --method greedy)")
    else:
        click.echo(
            f"optimiser   {opt['islands']} islands, {opt['generations']} of at most {opt['max_generations']} generations ({stop_phrase(opt)}), "
            f"{opt['evaluations']:,} evaluations in {opt['wall_s']:.1f} s on {opt['backend']}"
        )
    click.echo(f"{'':<28}{'optimised':>12}{'standard grid':>16}")
    rows = comparison_rows(summary, job.spec.fitness.objective)
    for label, a, b in rows:
        click.echo(f"  {label:<26}{a:>12}{b:>16}")
    if "photos" in summary:
        ph = summary["photos"]
        verdict = "holds" if ph["reached"] else "misses"
        grid_needs = (
            f"the standard grid needs {ph['grid_photos']}"
            if ph["grid_photos"]
            else "no standard grid within the altitude bounds reaches it"
        )
        click.echo(
            f"target      {ph['photos']} photos {verdict} {100 * ph['target_fc']:.1f}% functional coverage after {ph['steps']} optimisations; "
            f"{grid_needs} (photos.png)"
        )
    missions = [m for m in summary.get("missions", []) if not m.endswith(("mission.json", "SKIPPED.txt"))]
    skipped = ", ".join(summary.get("missions_skipped", {}))
    click.echo(
        f"missions    {len(missions)} files in missions/ ({', '.join(sorted({Path(m).suffix for m in missions}))})"
        + (f"; not written: {skipped} (see missions/SKIPPED.txt)" if skipped else "")
    )
    if "privacy" in summary:
        p = summary["privacy"]
        click.echo(f"privacy     mode {p['mode']}: {privacy_line(p)}; see privacy/map.png")
    click.echo(f"run         {result.run_id} -> {result.run_dir}")


@cli.command()
@click.argument("job_path", metavar="JOB.toml", type=click.Path(dir_okay=False, path_type=Path))
@click.option(
    "--poses",
    "poses_path",
    required=True,
    type=click.Path(dir_okay=False, path_type=Path),
    help="CSV or Parquet: x, y, z or lat, lon, alt; yaw_deg, pitch_deg.",
)
@click.option(
    "--plot",
    "plot_path",
    type=click.Path(dir_okay=False, path_type=Path),
    help="Coverage map PNG (default: POSES-NAME.coverage.png in the current folder).",
)
@set_option
@json_option
def evaluate(job_path: Path, poses_path: Path, plot_path: Path | None, overrides: tuple[str, ...], as_json: bool) -> None:
    """Score a camera network: coverage, functional coverage, eq. 3.2 score, coverage map."""
    from voar.evaluate import evaluate as run_evaluate
    from voar.inputs import camera_for, site_for
    from voar.poses import read_poses

    job = _load(job_path, overrides)
    camera = camera_for(job)
    site = site_for(job)
    poses = read_poses(poses_path, site.frame)
    result = run_evaluate(site, camera, poses, job.spec.fitness, job.spec.camera)
    # The current folder, not the poses' own: that may be read-only, or shared with others.
    plot_path = plot_path or Path(f"{poses_path.stem}.coverage.png")
    _coverage_plot(site, result, job, poses, plot_path, f"{site.name}: {poses_path.name}")
    _report_metrics(result.metrics, as_json, {"plot": str(plot_path)})


@cli.command()
@click.argument("job_path", metavar="JOB.toml", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--poses-out", type=click.Path(dir_okay=False, path_type=Path), help="Write the grid's poses (CSV or .parquet).")
@click.option("--plot", "plot_path", type=click.Path(dir_okay=False, path_type=Path), help="Write the grid's coverage map (PNG).")
@click.option(
    "--obliques",
    type=click.IntRange(0, 36),
    default=0,
    show_default=True,
    help="Oblique photos in an orbit about each of the largest structures (the grid gives up as many; 0: none).",
)
@click.option("--flight", is_flag=True, help="Also route the grid as the job's aircraft flies it: sorties, minutes, photos on the move.")
@set_option
@json_option
def grid(
    job_path: Path, poses_out: Path | None, plot_path: Path | None, obliques: int, flight: bool, overrides: tuple[str, ...], as_json: bool
) -> None:
    """Plan and score the standard lawn-mower grid (photos from grid.photos, else network.photos)."""
    from voar.evaluate import evaluate as run_evaluate
    from voar.grid import standard_grid
    from voar.inputs import camera_for, grid_spec_for, site_for
    from voar.obliques import grid_with_obliques
    from voar.poses import write_poses

    job = _load(job_path, overrides)
    camera = camera_for(job)
    site = site_for(job)
    if obliques:
        plan = grid_with_obliques(site, camera, grid_spec_for(job), job.spec.network, per_structure=obliques, far_m=job.spec.camera.far_m)
    else:
        plan = standard_grid(site, camera, grid_spec_for(job), job.spec.network)
    result = run_evaluate(site, camera, plan.poses, job.spec.fitness, job.spec.camera)
    extra: dict[str, Any] = {
        "grid": {
            "altitude_agl_m": plan.altitude_agl_m,
            "angle_deg": plan.angle_deg,
            "lines": plan.n_lines,
            "spacing_m": list(plan.spacing_m),
            "notes": list(plan.notes),
        },
    }
    if flight:
        from voar.route.plan import plan_route

        route = plan_route(site, plan.poses, job.spec.route, job.spec.network, camera, seed=job.spec.optimizer.seed)
        extra["route"] = {
            "aircraft": job.spec.route.aircraft,
            "sorties": len(route.sorties),
            "flight_time_s": route.time_s,
            "photos_on_the_move": int(sum(int((~s.stops).sum()) for s in route.sorties)),
        }
    if poses_out is not None:
        write_poses(poses_out, plan.poses, site.frame)
        extra["poses"] = str(poses_out)
    if plot_path is not None:
        _coverage_plot(site, result, job, plan.poses, plot_path, f"{site.name}: standard grid")
        extra["plot"] = str(plot_path)
    _report_metrics(result.metrics, as_json, extra)


@cli.command()
@click.option(
    "--store", "store_path", default="runs", show_default=True, type=click.Path(path_type=Path), help="The run store (store.path)."
)
@click.option("--sql", "query", help="A DuckDB query over the store's tables (runs, generations, cameras, waypoints, coverage).")
@json_option
def runs(store_path: Path, query: str | None, as_json: bool) -> None:
    """List the runs in the store, or query it with SQL."""
    from voar.store import RunStore

    store = RunStore(store_path)
    table = store.sql(query) if query else store.runs()
    rows = table.to_pylist()
    if as_json:
        _print_json(rows)
        return
    if query:
        names = table.column_names
        click.echo("  ".join(names))
        for row in rows:
            click.echo("  ".join(_cell(row[n]) for n in names))
        return
    click.echo(f"{'run id':<45} {'status':<7} {'photos':>6} {'functional':>10} {'flight':>9} {'sorties':>7}  job")
    for row in rows:
        func = row.get("functional_coverage")
        flight = row.get("route_flight_time_s")
        click.echo(
            f"{row['run_id']:<45} {row['status']:<7} {_cell(row.get('photos')):>6} "
            f"{'' if func is None else f'{100 * func:.1f}%':>10} {'' if flight is None else f'{flight / 60:.1f} min':>9} "
            f"{_cell(row.get('route_sorties')):>7}  {row.get('job_name') or ''}"
        )


@cli.command()
@click.argument("run_id")
@click.option(
    "--store", "store_path", default="runs", show_default=True, type=click.Path(path_type=Path), help="The run store (store.path)."
)
@json_option
def show(run_id: str, store_path: Path, as_json: bool) -> None:
    """Print one run of the store."""
    from voar.store import RunStore

    row = RunStore(store_path).run(run_id)
    if as_json:
        _print_json(row)
        return
    for key, value in row.items():
        if key == "job_toml":
            continue
        click.echo(f"{key:<28} {_cell(value)}")


def _stored_mission(run_id: str, store_path: Path, overrides: Sequence[str]) -> tuple[RunStore, Mission, MissionSpec]:
    """A recorded run's mission, and its ``[mission]`` settings with ``--set mission.*`` applied."""
    from voar.config import job_from_text
    from voar.errors import ConfigError, StoreError
    from voar.mission.export import MISSION_JSON
    from voar.mission.model import Mission
    from voar.store import RunStore

    store = RunStore(store_path)
    row = store.run(run_id)
    if row["status"] != "ok":
        raise StoreError(f"Run {run_id} failed ({row.get('error')}), so it has no mission: plan the job again.")
    for item in overrides:
        if not item.startswith("mission."):
            raise ConfigError(
                f"Only mission settings can change after planning, not {item.split('=')[0]!r}: plan the job again to change it."
            )
    job = job_from_text(row["job_toml"], overrides=[*(row.get("overrides") or []), *overrides], base_dir=Path(store_path))
    path = store.run_dir(run_id) / "missions" / MISSION_JSON
    if not path.is_file():
        raise StoreError(f"Run {run_id} has no {path}: it was planned before mission files existed, so plan the job again.")
    return store, Mission.load(path), job.spec.mission


@cli.command()
@click.argument("run_id")
@click.option(
    "--format",
    "formats",
    multiple=True,
    metavar="FORMAT",
    help="Write only this format (repeatable): waypoints, plan, wpml, litchi, awm, kml, geojson. Default: the job's mission.formats.",
)
@click.option(
    "--store", "store_path", default="runs", show_default=True, type=click.Path(path_type=Path), help="The run store (store.path)."
)
@set_option
@json_option
def export(run_id: str, formats: tuple[str, ...], store_path: Path, overrides: tuple[str, ...], as_json: bool) -> None:
    """Rewrite a run's mission files into runs/RUN_ID/missions/ (e.g. with --set mission.autopilot="px4")."""
    from voar.mission.export import export_mission

    store, mission, spec = _stored_mission(run_id, store_path, overrides)
    missions_dir = store.run_dir(run_id) / "missions"
    written, skipped = export_mission(mission, spec, missions_dir, formats=list(formats) or None)
    run_dir = store.run_dir(run_id)
    store.update_files(run_id, [str(p.relative_to(run_dir)) for p in run_dir.rglob("*") if p.is_file()])
    names = sorted(str(p.relative_to(run_dir)) for p in written)
    if as_json:
        _print_json({"run_id": run_id, "files": names, "skipped": skipped})
        return
    for name in names:
        click.echo(name)
    for name, reason in skipped.items():
        _err(f"skipped {name}: {reason}")


@cli.command()
@click.argument("run_id")
@click.option("--sortie", "sortie_index", type=int, required=True, help="Sortie number (1 = the first).")
@click.option(
    "--connect",
    required=True,
    metavar="ADDRESS",
    help="tcp:HOST:PORT, udp:HOST:PORT, udpout:HOST:PORT, or a serial device as /dev/ttyUSB0,57600.",
)
@click.option("--timeout", "timeout_s", default=5.0, show_default=True, type=float, help="Seconds to wait for each answer before retrying.")
@click.option(
    "--heartbeat-timeout",
    "heartbeat_timeout_s",
    default=30.0,
    show_default=True,
    type=float,
    help="Seconds to wait for the vehicle's first heartbeat.",
)
@click.option(
    "--store", "store_path", default="runs", show_default=True, type=click.Path(path_type=Path), help="The run store (store.path)."
)
@set_option
@json_option
def upload(
    run_id: str,
    sortie_index: int,
    connect: str,
    timeout_s: float,
    heartbeat_timeout_s: float,
    store_path: Path,
    overrides: tuple[str, ...],
    as_json: bool,
) -> None:
    """Send one sortie to a vehicle over the MAVLink mission protocol, then read it back to verify."""
    from dataclasses import asdict

    from voar.mission.upload import upload_sortie

    _, mission, spec = _stored_mission(run_id, store_path, overrides)
    mission.sortie(sortie_index)  # an unknown sortie fails before connecting
    report = upload_sortie(mission, spec, sortie_index, connect, timeout_s=timeout_s, heartbeat_timeout_s=heartbeat_timeout_s)
    if as_json:
        _print_json(asdict(report))
        return
    click.echo(f"uploaded    sortie {sortie_index} of {run_id}: {report}")


@cli.command()
@click.argument("run_id")
@click.option(
    "--out",
    "out_path",
    type=click.Path(dir_okay=False, path_type=Path),
    help="Where to write the page (default: runs/<run_id>/report.html).",
)
@click.option(
    "--store", "store_path", default="runs", show_default=True, type=click.Path(path_type=Path), help="The run store (store.path)."
)
def report(run_id: str, out_path: Path | None, store_path: Path) -> None:
    """Write a run's report: one HTML page with the 3D plan, coverage check, sorties and files, to open offline and send."""
    from voar.report import report_run
    from voar.store import RunStore

    path = report_run(RunStore(store_path), run_id, out_path)
    click.echo(f"report      {path} ({path.stat().st_size / 1e6:.1f} MB)")


@cli.command()
@click.argument("run_id")
@click.option(
    "--store", "store_path", default="runs", show_default=True, type=click.Path(path_type=Path), help="The run store (store.path)."
)
@json_option
def audit(run_id: str, store_path: Path, as_json: bool) -> None:
    """Audit a run's photos and flight against its private zones; exit 1 if any private point is seen or flown over."""
    from voar.privacy.rerun import audit_run
    from voar.store import RunStore

    summary, folder = audit_run(RunStore(store_path), run_id)
    if as_json:
        _print_json(summary)
    else:
        _print_audit(summary)
        click.echo(f"files       {folder}/audit.json, violations.kml, map.png")
    if summary["samples_seen"] or summary["photos_over_zones"] or summary["legs_over_zones"]:
        sys.exit(1)


@cli.command()
@click.argument("run_id")
@click.option(
    "--profile",
    "profile_name",
    default="quick",
    show_default=True,
    type=click.Choice(["quick", "full"]),
    help="quick: small renders, for a first look and CI; full: the accuracy to report.",
)
@click.option(
    "--visibility-only",
    is_flag=True,
    help="Only check the kernels' visibility against the true scene (no renders, no SfM; writes nothing).",
)
@click.option(
    "--store", "store_path", default="runs", show_default=True, type=click.Path(path_type=Path), help="The run store (store.path)."
)
@click.option(
    "--against",
    default="grid,oblique-grid,greedy",
    show_default=True,
    help="The baselines judged beside the plan, at its photo count: grid (nadir), oblique-grid (five directions), greedy.",
)
@click.option("--quiet", is_flag=True, help="No progress bar.")
@json_option
def simulate(run_id: str, profile_name: str, visibility_only: bool, store_path: Path, against: str, quiet: bool, as_json: bool) -> None:
    """Fly a run's network and its baselines in a virtual camera, reconstruct each with COLMAP, measure them against the truth."""
    from voar.progress import StageProgress
    from voar.simulate.profiles import get_profile
    from voar.simulate.run import simulate_run
    from voar.store import RunStore

    profile = get_profile(profile_name)
    store = RunStore(store_path)
    networks = ["plan", *(k.strip() for k in against.split(",") if k.strip())]
    with StageProgress(enabled=not quiet) as bar:
        report, folder = simulate_run(
            store, run_id, profile, bar=bar, say=_err if not quiet else (lambda m: None), visibility_only=visibility_only, networks=networks
        )
    if as_json:
        _print_json(report)
        return
    _print_simulation(report)
    if folder is not None:
        click.echo(f"files       {folder}/simulate.json, */error-map.png, */sparse.ply, */dense.ply, */thumbnails/, */colmap/")


def _print_simulation(report: dict) -> None:
    from voar.simulate.baselines import NETWORK_NAMES

    nets = report["networks"]
    labels = list(nets)
    click.echo(f"{'':<30}" + "".join(f"{NETWORK_NAMES.get(k, k):>16}" for k in labels))

    def row(label: str, fn: Callable[..., str]) -> None:
        click.echo(f"  {label:<28}" + "".join(f"{fn(nets[k]):>16}" for k in labels))

    def pct(v: float | None) -> str:
        return "-" if v is None else f"{100 * v:.1f}%"

    def cm(v: float | None) -> str:
        return "-" if v is None else f"{100 * v:.1f} cm"

    def of_class(r: dict, cls: str) -> tuple[dict, dict]:
        return (r["completeness"]["by_class"].get(cls) or {}), (r["accuracy"].get("by_class", {}).get(cls) or {})

    row("photos", lambda r: str(r["photos"]))
    if not report["visibility_only"]:
        # What a surveyor asks first: how much of each surface the model holds, and how well.
        for cls in ("ground", "roof", "wall"):
            row(f"{cls}: complete within 10 cm", lambda r, cls=cls: pct(of_class(r, cls)[0].get("10cm")))
            row(f"{cls}: error median / RMS", lambda r, cls=cls: _median_rms(of_class(r, cls)[1]))
        row("all: error median / RMS", lambda r: _median_rms(r["accuracy"]))
    for name in ("ground", "roof", "straight wall", "oblique wall"):
        row(f"visibility agrees, {name}", lambda r, name=name: pct(r["visibility"]["by_class"][name]["agreement"]))
    if report["visibility_only"]:
        return
    row("registered photos", lambda r: f"{r['registered']}/{r['photos']}")
    row("model points", lambda r: f"{r['accuracy']['n_points']:,} {r['model']}")
    row("accuracy mean", lambda r: cm(r["accuracy"]["mean_m"]))
    row("accuracy p95", lambda r: cm(r["accuracy"]["p95_m"]))
    row(
        "95% interval",
        lambda r: (
            "-"
            if r["accuracy"]["interval95_m"] is None
            else f"{100 * r['accuracy']['interval95_m'][0]:+.1f}/{100 * r['accuracy']['interval95_m'][1]:+.1f}"
        ),
    )
    row(
        "complete 5/10/20 cm, all",
        lambda r: (
            "/".join("-" if r["completeness"].get(k) is None else f"{100 * r['completeness'][k]:.0f}" for k in ("5cm", "10cm", "20cm"))
            + "%"
        ),
    )
    elements = [e["name"] for e in nets[labels[0]].get("elements", [])]
    for name in elements:

        def err(r: dict, name: str = name) -> str:
            e = next(x for x in r["elements"] if x["name"] == name)
            return "not seen" if e["measured_m"] is None else f"{e['error_pct']:+.1f}%"

        truth = next(x for x in nets[labels[0]]["elements"] if x["name"] == name)["truth_m"]
        row(f"{name} ({100 * truth:.0f} cm)", err)


def _median_rms(stats: dict) -> str:
    if stats.get("median_m") is None:
        return "-"
    return f"{100 * stats['median_m']:.1f} / {100 * stats['rms_m']:.1f} cm"


def privacy_line(p: dict) -> str:
    """The audit in one line: what was seen, from where, how close, and overflight."""
    line = (
        f"{p['samples_seen']} of {p['samples']} private points seen ({p['sectors_touched']} of {p['sectors']} sectors touched): "
        f"{p['seen_by_photos']} from {p['photos_seeing']} photos, {p['seen_in_transit']} in transit on {p['legs_seeing']} legs"
    )
    if p["nearest_view_m"] is not None:
        line += f", nearest at {p['nearest_view_m']:.1f} m ({100 * p['finest_gsd_m']:.1f} cm/px)"
    if p["photos_over_zones"] or p["legs_over_zones"]:
        line += f"; over the zones: {p['photos_over_zones']} photos, {p['legs_over_zones']} legs ({p['metres_over_zones']:.0f} m)"
    return line


def _print_audit(summary: dict) -> None:
    click.echo(f"privacy     {privacy_line(summary)} ({summary['transit_checks']} transit checks)")
    for photo, seen in summary.get("per_photo", {}).items():
        click.echo(f"  photo {photo:<5} sees {len(seen)} private points")
    for leg, seen in summary.get("per_leg", {}).items():
        sortie, hop = leg.split(":")
        click.echo(f"  sortie {sortie} leg {hop:<4} sees {len(seen)} private points")


def _cell(value: object) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def _coverage_plot(site: Site, result: Evaluation, job: Job, poses: npt.NDArray[np.float64], path: Path, title: str) -> None:
    from voar.plots.coverage import plot_coverage

    shown = ("coverage", "functional_coverage", "wall_functional_coverage", "median_gsd_m")
    metrics = {k: result.metrics[k] for k in shown if k in result.metrics}
    plot_coverage(site, result.views, job.spec.fitness.min_views, path, poses=poses, title=title, metrics=metrics)


def _report_metrics(metrics: dict, as_json: bool, extra: dict) -> None:
    if as_json:
        _print_json({"metrics": metrics, **extra})
        return
    if "grid" in extra:
        g = extra["grid"]
        click.echo(
            f"grid        {g['lines']} lines at {g['angle_deg']:.1f}°, {g['altitude_agl_m']:g} m AGL, photos every {g['spacing_m'][0]:.1f} m, lines {g['spacing_m'][1]:.1f} m apart"
        )
        for note in g["notes"]:
            click.echo(f"note        {note}")
    m = metrics
    click.echo(f"photos      {m['photos']}")
    click.echo(f"coverage    {100 * m['coverage']:.1f}% of the surface seen at least once ({100 * m['coverage_count']:.1f}% of samples)")
    click.echo(
        f"functional  {100 * m['functional_coverage']:.1f}% seen by enough cameras for SfM ({100 * m['functional_coverage_count']:.1f}% of samples)"
    )
    if "wall_functional_coverage" in m:
        click.echo(f"walls       {100 * m['wall_coverage']:.1f}% seen, {100 * m['wall_functional_coverage']:.1f}% functional")
    click.echo(
        f"score       {m['score']:.1f} (thesis eq. 3.2), mean {m['mean_views']:.2f} views per sample, median best GSD {100 * m['median_gsd_m']:.2f} cm/px"
    )
    if "route" in extra:
        r = extra["route"]
        click.echo(
            f"flight      {r['sorties']} sortie{'s' if r['sorties'] != 1 else ''}, {r['flight_time_s'] / 60:.1f} min, {r['photos_on_the_move']} photos on the move"
            f" ({r['aircraft'] or 'no aircraft profile: conservative defaults'})"
        )
    for key in ("poses", "plot"):
        if key in extra:
            click.echo(f"{key:<11} {extra[key]}")


def main(argv: Sequence[str] | None = None) -> None:
    """Console entry point: user errors become one line and exit 2."""
    try:
        code = cli.main(args=argv, prog_name="voar", standalone_mode=False)
    except IslandFailed:
        raise  # a failure inside the optimiser is a bug: keep its traceback
    except UploadError as exc:  # the request was fine; the vehicle or the link failed
        _err(f"voar: error: {exc}")
        sys.exit(1)
    except VoarError as exc:
        _err(f"voar: error: {exc}")
        sys.exit(2)
    except click.exceptions.Abort:
        _err("voar: aborted")
        sys.exit(130)
    except click.ClickException as exc:
        exc.show()
        sys.exit(exc.exit_code)
    except click.exceptions.Exit as exc:
        sys.exit(exc.exit_code)
    sys.exit(code if isinstance(code, int) else 0)


if __name__ == "__main__":
    main()
