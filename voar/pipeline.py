"""``run_job(job) -> RunResult``: the whole flow, used by the CLI, the job queue and the tests.

site -> scene -> standard grid (baseline, optional seed) -> archipelago -> evaluation -> files.
Everything that can be wrong with the input is checked before any file is written.  A run
works in ``<store>/.partial-<run_id>/`` (its checkpoint lives there, so a killed run can be
resumed) and is renamed to ``<store>/<run_id>/`` only once every output is written.
"""

from __future__ import annotations

import dataclasses
import json
import os
import platform
import secrets
import shutil
import time
from dataclasses import dataclass, field
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path

import numpy as np

from voar.camera import Camera
from voar.config import Job
from voar.errors import ConfigError, PrivacyError, StoreError, VoarError
from voar.inputs import camera_for, grid_spec_for, site_for
from voar.site import Site

PARTIAL_PREFIX = ".partial-"
VERSIONED = ("voar", "numpy", "numba", "scipy", "rasterio", "pyproj", "shapely", "pyarrow", "pydantic", "ray")


@dataclass(frozen=True)
class RunResult:
    """What a run produced: its id and directory, the site, the champion and its evaluation."""

    run_id: str
    run_dir: Path
    site: Site
    camera: Camera
    summary: dict
    poses: np.ndarray | None = None
    evaluation: object = None
    timings_s: dict = field(default_factory=dict)


def new_run_id(name: str) -> str:
    """Sortable, unique run id: UTC time, job name, random suffix."""
    stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ")
    safe = "".join(ch if ch.isalnum() or ch in "-_" else "-" for ch in name)[:40] or "job"
    return f"{stamp}-{safe}-{secrets.token_hex(3)}"


def package_versions(names=VERSIONED) -> dict:
    """Installed version of each distribution in ``names`` (None where absent), and Python's."""
    out = {"python": platform.python_version()}
    for name in names:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def _seed_genomes(job: Job, problem, grid_plan, scene, site, camera, say, lattice_only: bool = False):
    """(seeds, lattice): starting individuals — the grid network (optimizer.init = "grid") or
    the lazy greedy network over the candidate lattice ("greedy"), padded with random cameras
    or trimmed — and the lattice, which the islands' local search draws from (None unless
    "greedy").  ``lattice_only``: the lattice without a greedy run (a resumed run's islands
    hold their start; a target search seeds each of its steps itself)."""
    init = "greedy" if job.spec.optimizer.method == "greedy" else job.spec.optimizer.init
    if lattice_only:
        if init != "greedy":
            return None, None
        from voar.optimize.greedy import candidate_lattice, candidate_views

        return None, candidate_views(scene, problem, candidate_lattice(site, camera, problem), _threads(job))
    if init == "random":
        return None, None
    lattice = None
    if init == "grid":
        genome = problem.encode(grid_plan.poses)
    else:
        from voar.optimize.greedy import greedy

        target = job.spec.network.target_fc if job.spec.optimizer.method == "greedy" else None
        found = greedy(scene, problem, site, camera, threads=_threads(job), target_fc=target, say=say)
        say(f"greedy: {len(found.chosen)} photos from {found.candidates:,} candidates in {sum(found.timings.values()):.1f} s")
        genome, lattice = found.genomes, found.lattice
        if target is not None:
            return [genome], lattice  # the fewest photos the greedy found for the target
    n = problem.n_cam
    if genome.shape[0] >= n:
        return [genome[:n]], lattice
    rng = np.random.default_rng(job.spec.optimizer.seed)
    return [np.concatenate([genome, problem.random(rng, n - genome.shape[0])])], lattice


def distinct_poses(poses: np.ndarray) -> tuple[np.ndarray, int]:
    """(poses without exact repeats, in their order; how many repeats were left out).

    A second photo from the same pose adds no parallax, so no plan flies one."""
    _, first = np.unique(np.ascontiguousarray(poses), axis=0, return_index=True)
    keep = np.sort(first)
    return poses[keep], len(poses) - len(keep)


def _greedy_result(genome, backend, wall_s: float):
    """The greedy network as the run's result (``optimizer.method = "greedy"``): one scored
    population of one network, no generations."""
    from voar.optimize.archipelago import ArchipelagoResult
    from voar.optimize.island import IslandState

    start = IslandState(index=0, generation=0, genomes=genome[None], scores=np.full(1, np.nan), rng_state={})
    islands = backend.score([start])
    return ArchipelagoResult(champion=islands[0].genomes[0], score=float(islands[0].scores[0]), islands=islands, first=islands,
                             migrations=[], generations=0, stopped="greedy", wall_s=wall_s)


def _threads(job: Job) -> int:
    """Threads for work outside the islands: the cores, unless the job runs in one process."""
    return 1 if job.spec.optimizer.backend == "inprocess" else max(os.cpu_count() or 1, 1)


def _route_privacy(privacy) -> dict:
    """``plan_route``'s privacy arguments: zones to fly around (forbid mode without
    overflight), or zones to cross only ``privacy.overflight_agl_m`` high."""
    zones = privacy.private_local()
    if zones is None:
        return {}
    if privacy.keep_off:
        return {"avoid": zones}
    if privacy.spec.overflight_agl_m is not None:
        return {"over": zones, "over_agl_m": privacy.spec.overflight_agl_m}
    return {}


def _check_forbid(privacy, audit) -> None:
    """Forbid mode's promise, checked on the audit of what will be flown."""
    if privacy.mode != "forbid":
        return
    if audit.n_seen:
        raise PrivacyError(f"Forbid mode still sees {audit.n_seen} private points after repair: use privacy.mode = \"penalty\" or move the zone.")
    if privacy.keep_off and (audit.photos_over or audit.legs_over):
        raise PrivacyError(f"Forbid mode would still fly over a private zone ({len(audit.photos_over)} photos, {len(audit.legs_over)} legs): "
                           "set privacy.allow_overflight = true or move the zone.")


def _run_dir(job: Job, root: Path, resume_dir: Path | None, run_id: str | None = None) -> tuple[str, Path, bool]:
    """(run id, working directory, whether it resumes from a checkpoint there)."""
    if resume_dir is None and run_id is not None:
        if (root / run_id).exists():
            raise StoreError(f"Run {run_id} already has a folder in {root}: give another run id, or delete that folder to run it again.")
        partial = root / f"{PARTIAL_PREFIX}{run_id}"
        if (partial / "checkpoint.pkl").is_file():
            resume_dir = partial  # an interrupted attempt of this very run: continue it
        else:
            shutil.rmtree(partial, ignore_errors=True)
    if resume_dir is None:
        run_id = run_id or new_run_id(job.spec.name)
        work = root / f"{PARTIAL_PREFIX}{run_id}"
        work.mkdir(parents=True)
        (work / "job.toml").write_text(job.text, encoding="utf-8")
        (work / "overrides.json").write_text(json.dumps(list(job.overrides)), encoding="utf-8")
        return run_id, work, False
    work = Path(resume_dir)
    if not (work / "checkpoint.pkl").is_file():
        raise ConfigError(f"'{work}' holds no checkpoint to resume: give the .partial-<run id> directory of an interrupted run.")
    return work.name.removeprefix(PARTIAL_PREFIX), work, True


def run_job(
    job: Job, store_root: Path | None = None, progress=None, resume_dir: Path | None = None, say=None, sweep_id: str | None = None, run_id: str | None = None
) -> RunResult:
    """Run a job end to end (see module docstring); ``resume_dir`` continues an interrupted run.

    ``sweep_id`` tags the run's row with the sweep it belongs to; ``run_id`` fixes its id
    (a sweep names its runs so that a re-run finds them), else a new one is made.
    """
    from voar.evaluate import evaluate
    from voar.grid import standard_grid
    from voar.kernels.scene import scene_for
    from voar.optimize.archipelago import ArchipelagoSettings, run_archipelago, spec_fingerprint
    from voar.optimize.backends import make_backend
    from voar.optimize.flight import flight_term_for
    from voar.route.estimate import flight_estimate_for
    from voar.optimize.island import GASettings
    from voar.optimize.problem import problem_for
    from voar.mission.export import export_mission
    from voar.mission.model import build_mission, local_footprints
    from voar.privacy import audit_mission, privacy_setup, repair_photos, stow_transit
    from voar.privacy.report import privacy_rows, write_audit
    from voar.report import write_report
    from voar.route.plan import check_reachable, plan_route
    from voar.store import RunStore

    say = say or (lambda msg: None)
    spec = job.spec
    timings: dict[str, float] = {}
    started = datetime.now(timezone.utc)
    t = time.perf_counter()
    camera = camera_for(job)
    say(f"loading site ({spec.site.demo or spec.site.aoi}) ...")
    site = site_for(job)
    privacy = privacy_setup(job, site, camera)
    scene = scene_for(site, camera, spec.camera, spec.fitness, weights=privacy.weights, **privacy.scene_args)
    problem = problem_for(site, camera, spec.network, spec.fitness.objective)
    problem = dataclasses.replace(problem, flight=flight_term_for(site, scene, spec))
    timings["site"] = time.perf_counter() - t

    t = time.perf_counter()
    grid_plan = standard_grid(site, camera, grid_spec_for(job), spec.network)
    grid_eval = evaluate(site, camera, grid_plan.poses, spec.fitness, spec.camera, scene=scene)
    timings["grid"] = time.perf_counter() - t

    root = Path(store_root if store_root is not None else spec.store.path)
    store = RunStore(root)
    check_reachable(site, spec.route, spec.network, _route_privacy(privacy).get("avoid"))
    settings = GASettings.from_spec(spec.optimizer)
    arch = ArchipelagoSettings.from_spec(spec.optimizer)
    fingerprint = spec_fingerprint(spec.model_dump_json(exclude={"store", "name", "description"}), package_versions()["voar"])
    backend = make_backend(spec.optimizer.backend, scene, problem, settings)
    try:
        run_id, work, resuming = _run_dir(job, root, resume_dir, run_id)
        t = time.perf_counter()
        greedy_only = spec.optimizer.method == "greedy"
        target = spec.network.target_fc
        fewest = None
        # A resumed run's islands already hold their start; a target search seeds each step.
        if target is not None and not greedy_only:
            seeds = None
        else:
            seeds, lattice = _seed_genomes(job, problem, grid_plan, scene, site, camera, say, lattice_only=resuming and not greedy_only)
            backend.set_lattice(lattice)
        timings["seed"] = time.perf_counter() - t
        t = time.perf_counter()
        if greedy_only:
            result = _greedy_result(seeds[0], backend, timings["seed"])
            problem = dataclasses.replace(problem, n_cam=len(seeds[0]))
        elif target is not None:
            from voar.optimize.fewest import fewest_photos, step_generations

            say(f"fewest photos for {100 * target:.1f} % functional coverage (at most {problem.n_cam}): {arch.islands} islands x {settings.population}, backend {spec.optimizer.backend}")
            fewest = fewest_photos(
                scene, problem, site, camera, settings, arch, lambda p, s, lattice: make_backend(spec.optimizer.backend, scene, p, s, lattice), target,
                step_generations(settings.generations, spec.network.target_step_generations), threads=_threads(job), say=say, progress=progress,
            )
            result, problem = fewest.result, fewest.problem
        else:
            say(f"optimising {problem.n_cam} photos: {arch.islands} islands x {settings.population}, {settings.generations} generations, backend {spec.optimizer.backend}")
            result = run_archipelago(
                problem,
                settings,
                arch,
                backend,
                seed_genomes=seeds,
                perturb_seeds=spec.optimizer.init == "greedy",
                checkpoint=work / "checkpoint.pkl",
                fingerprint=fingerprint,
                resume=resuming,
                progress=progress,
            )
    finally:
        backend.close()
    timings["optimise"] = time.perf_counter() - t
    photos_summary = None
    if fewest is not None:
        from voar.optimize.fewest import grid_curve

        t = time.perf_counter()
        grid_photos, grid_points = grid_curve(site, camera, grid_spec_for(job), spec.network, scene, target, spec.network.photos)
        timings["grid_target"] = time.perf_counter() - t
        photos_summary = {
            "target_fc": target, "photos": fewest.photos, "reached": fewest.reached, "steps": fewest.steps,
            "grid_photos": grid_photos, "curve": fewest.curve, "grid_curve": grid_points,
        }
        if grid_photos is None:
            say(f"no standard grid within the altitude bounds reaches {100 * target:.1f} % functional coverage")
        else:
            say(f"{fewest.photos} photos hold {100 * target:.1f} % functional coverage; the standard grid needs {grid_photos}")

    def failed(exc: VoarError) -> None:
        store.record_failure(_run_row(job, run_id, started, {}, {}, sweep_id=sweep_id), str(exc))
        shutil.rmtree(work, ignore_errors=True)

    t = time.perf_counter()
    poses, repeated = distinct_poses(problem.decode(result.champion))
    if repeated:
        say(f"{repeated} photos repeated another photo's pose exactly and were left out")
    repairs: list[str] = []
    if privacy.mode == "forbid" and privacy.samples.n:
        try:
            poses, repairs = repair_photos(site, camera, spec, poses, privacy)
        except VoarError as exc:
            failed(exc)
            raise
    evaluation = evaluate(site, camera, poses, spec.fitness, spec.camera, scene=scene)
    first_best = max(result.first, key=lambda i: (float(i.scores[0]), -i.index))
    first_poses = problem.decode(first_best.genomes[0])
    first_eval = evaluate(site, camera, first_poses, spec.fitness, spec.camera, scene=scene)
    timings["evaluate"] = time.perf_counter() - t

    t = time.perf_counter()
    try:
        route = plan_route(site, poses, spec.route, spec.network, seed=spec.optimizer.seed, **_route_privacy(privacy))
        grid_route = plan_route(site, grid_plan.poses, spec.route, spec.network, seed=spec.optimizer.seed)
        timings["route"] = time.perf_counter() - t
        t = time.perf_counter()
        mission = build_mission(site, camera, poses, route, spec.route, spec.mission, run_id, spec.name)
        mission = dataclasses.replace(mission, private_zones=privacy.private_rings())
        audit = None
        if privacy.samples.n:
            if privacy.mode == "forbid":
                mission = stow_transit(site, camera, spec, mission, privacy.samples)
            audit = audit_mission(site, camera, spec, mission, poses, privacy.samples, privacy.zones)
            _check_forbid(privacy, audit)
        timings["privacy"] = time.perf_counter() - t
        t = time.perf_counter()
        mission_files, skipped_formats = export_mission(mission, spec.mission, work / "missions")
        timings["missions"] = time.perf_counter() - t
    except VoarError as exc:
        failed(exc)
        raise

    summary = {
        "run_id": run_id,
        "job": spec.name,
        "seed": spec.optimizer.seed,
        "overrides": list(job.overrides),
        "started": started.isoformat(),
        "finished": datetime.now(timezone.utc).isoformat(),
        "host": platform.node(),
        "versions": package_versions(),
        "site": site.summary(),
        "camera": camera.as_dict(derived=True),
        "optimizer": {
            "backend": spec.optimizer.backend,
            "islands": arch.islands,
            "generations": result.generations,
            "stopped": result.stopped,
            "evaluations": int(sum(i.evaluations for i in result.islands)),
            "migrations": len(result.migrations),
            "wall_s": result.wall_s,
        },
        "metrics": evaluation.metrics,
        "route": {**_route_summary(route), "estimated_flight_time_s": flight_estimate_for(site, spec.route).of(poses),
                  "max_flight_min": spec.route.max_flight_min},
        "first_generation_metrics": first_eval.metrics,
        "grid": {
            "metrics": grid_eval.metrics,
            "altitude_agl_m": grid_plan.altitude_agl_m,
            "angle_deg": grid_plan.angle_deg,
            "spacing_m": list(grid_plan.spacing_m),
            "notes": list(grid_plan.notes),
            "route": _route_summary(grid_route),
        },
    }
    if photos_summary is not None:
        summary["photos"] = photos_summary
    summary["missions"] = sorted(str(p.relative_to(work)) for p in mission_files)
    summary["missions_skipped"] = skipped_formats
    summary["job_dir"] = str(job.base_dir)
    tables = _store_tables(site, poses, evaluation, route, result)
    if photos_summary is not None:
        from voar.optimize.fewest import curve_rows

        tables["photos"] = curve_rows(photos_summary["curve"], photos_summary["grid_curve"])
    if audit is not None:
        summary["privacy"] = {"mode": privacy.mode, "repairs": repairs, **{k: v for k, v in audit.summary().items() if not k.startswith("per_")}}
        tables["privacy"] = privacy_rows(site, audit)

    t = time.perf_counter()
    _write_outputs(work, site, job, poses, first_poses, evaluation, grid_plan, grid_eval, result, route)
    if photos_summary is not None:
        from voar.plots.photos import plot_photos

        plot_photos(photos_summary, work / "photos.png", title=f"{site.name}: photos for {100 * target:.0f} % functional coverage")
    if audit is not None:
        write_audit(work / "privacy", site, audit, privacy.zones, [s.path for s in route.sorties], local_footprints(mission, site.frame), site.name)
    timings["outputs"] = time.perf_counter() - t
    summary["timings_s"] = {k: round(v, 3) for k, v in timings.items()}
    t = time.perf_counter()
    write_report(work, None, summary, site, camera, job, evaluation)
    timings["report"] = time.perf_counter() - t
    summary["timings_s"] = {k: round(v, 3) for k, v in timings.items()}
    (work / "summary.json").write_text(json.dumps(summary, indent=2, default=float), encoding="utf-8")
    run_dir = root / run_id
    os.replace(work, run_dir)
    summary["run_dir"] = str(run_dir)
    metrics = {k: v for k, v in evaluation.metrics.items() if isinstance(v, (int, float))}
    metrics.update({f"route_{k}": v for k, v in _route_summary(route).items() if isinstance(v, (int, float))})
    metrics.update({f"grid_{k}": v for k, v in grid_eval.metrics.items() if isinstance(v, (int, float))})
    metrics.update({f"grid_route_{k}": v for k, v in _route_summary(grid_route).items() if isinstance(v, (int, float))})
    if photos_summary is not None:
        metrics.update({"target_fc": target, "target_reached": int(fewest.reached)})
        if photos_summary["grid_photos"] is not None:
            metrics["grid_target_photos"] = photos_summary["grid_photos"]
    if audit is not None:
        metrics.update({"privacy_samples": audit.samples.n, "privacy_seen": audit.n_seen, "privacy_sectors_touched": int(audit.sectors_touched.sum())})
    files = sorted(str(p.relative_to(run_dir)) for p in run_dir.rglob("*") if p.is_file())
    store.record(
        _run_row(job, run_id, started, metrics, summary["timings_s"], files, sweep_id=sweep_id),
        tables,
    )
    return RunResult(run_id=run_id, run_dir=run_dir, site=site, camera=camera, summary=summary, poses=poses, evaluation=evaluation, timings_s=timings)


def _route_summary(route) -> dict:
    return {
        "sorties": len(route.sorties),
        "flight_time_s": route.time_s,
        "distance_m": route.distance_m,
        "min_clearance_m": route.min_clearance_m,
        "max_agl_m": route.max_agl_m,
        "battery_s": route.battery_s,
        "home": [float(v) for v in route.home],
        "notes": list(route.notes),
    }


def _run_row(job, run_id, started, metrics, timings, files=(), sweep_id=None) -> dict:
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
        "metrics": metrics,
        "timings": timings,
        "files": list(files),
    }


def _store_tables(site, poses, evaluation, route, result) -> dict:
    lon, lat = site.frame.to_lonlat(poses[:, 0], poses[:, 1])
    cameras = {
        "camera": np.arange(len(poses)), "x": poses[:, 0], "y": poses[:, 1], "z": poses[:, 2],
        "lat": lat, "lon": lon, "alt": poses[:, 2], "yaw_deg": poses[:, 3], "pitch_deg": poses[:, 4],
        "samples_seen": evaluation.camera_views,
    }
    rows = [(k, q, int(c)) for k, s in enumerate(route.sorties) for q, c in enumerate(s.photos)]
    arrival = np.concatenate([s.arrival_s for s in route.sorties]) if rows else np.zeros(0)
    cam = np.array([r[2] for r in rows], dtype=np.int64)
    wlon, wlat = site.frame.to_lonlat(poses[cam, 0], poses[cam, 1])
    waypoints = {
        "sortie": np.array([r[0] for r in rows], dtype=np.int64), "sequence": np.array([r[1] for r in rows], dtype=np.int64),
        "camera": cam, "x": poses[cam, 0], "y": poses[cam, 1], "z": poses[cam, 2], "lat": wlat, "lon": wlon,
        "alt": poses[cam, 2], "yaw_deg": poses[cam, 3], "pitch_deg": poses[cam, 4], "arrival_s": arrival,
    }
    samples = site.samples
    coverage = {
        "sample": np.arange(samples.n), "x": samples.xyz[:, 0], "y": samples.xyz[:, 1], "z": samples.xyz[:, 2],
        "kind": samples.kind.astype(np.int8), "area_m2": samples.area_m2, "views": evaluation.views,
        "sectors": evaluation.sectors_occupied, "best_gsd_m": evaluation.best_gsd_m,
    }
    generations = {key: [row[key] for row in result.history] for key in result.history[0]} if result.history else {}
    tables = {"cameras": cameras, "waypoints": waypoints, "coverage": coverage}
    if generations:
        tables["generations"] = generations
    return tables


def _write_outputs(work: Path, site, job, poses, first_poses, evaluation, grid_plan, grid_eval, result, route) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    from voar.plots.convergence import plot_convergence
    from voar.plots.coverage import plot_coverage
    from voar.plots.network3d import plot_network_3d
    from voar.plots.route import plot_profile, plot_route_3d, plot_route_plan
    from voar.plots.site import plot_site
    from voar.poses import write_poses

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
        site, evaluation.views, min_views, work / "coverage.png", poses=poses, title=f"{site.name}: optimised network",
        metrics={k: evaluation.metrics[k] for k in shown if k in evaluation.metrics},
    )
    plot_coverage(
        site, grid_eval.views, min_views, work / "grid-coverage.png", poses=grid_plan.poses, title=f"{site.name}: standard grid",
        metrics={k: grid_eval.metrics[k] for k in shown if k in grid_eval.metrics},
    )
    if result.history:
        plot_convergence(result.history, result.migrations, work / "convergence.png", title=site.name)
    plot_network_3d(site, first_poses, poses, work / "network3d.png", title=site.name)
    paths = [s.path for s in route.sorties]
    shots = [poses[s.photos, :3] for s in route.sorties]
    plot_route_3d(site, paths, shots, route.home, work / "route3d.png", title=site.name)
    plot_route_plan(site, paths, shots, route.home, work / "route-plan.png", title=site.name)
    plot_profile(site, paths, work / "profile.png", job.spec.route.min_clearance_m, title=site.name)
