"""Route benchmark on the demo network: thesis GA vs OR-Tools, and the plan's flight time vs the grid's.

    .venv/bin/python benchmarks/route.py [--generations 4000] [--run RUN_DIR]
    .venv/bin/python benchmarks/route.py --survey [--photos 64 250 1000] [--dense-up-to 250]

With ``--run`` the network of an existing run directory (``network.parquet``) is routed;
otherwise the demo job is optimised first.  Goal for the plan: flight time <= 1.2x the grid's at
the same photo count (the thesis: 17 min against 9.5 min, 1.8x).

``--survey``: the route at survey scale.  A square kilometre of terrain (the vendored Minnesota
lidar DSM, 400 m square, mirrored 3 x 3) with photos on a lawn-mower lattice 60 m above it,
routed over all pairs of legs (dense) and over the sparse candidate graph, each as many photos
as ``--photos`` says (dense only up to ``--dense-up-to``: at 1,000 photos it checks a million
legs).  Goal: the sparse route within a few per cent of the dense one's flight time, and at most
20 s at 1,000 photos on two cores.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from voar.camera import get_camera
from voar.config import load_job
from voar.grid import standard_grid
from voar.inputs import camera_for, grid_spec_for, site_for
from voar.route.plan import plan_route

DEMO = Path(__file__).parents[1] / "jobs" / "demo-mill.toml"
#: The camera of the survey-scale routes (the scale benchmarks' survey drone).
SURVEY_CAMERA = get_camera("dji-phantom-4-rtk")


def optimised_network(job, site, camera):
    from voar.kernels.scene import scene_for
    from voar.optimize.archipelago import ArchipelagoSettings, run_archipelago
    from voar.optimize.backends import make_backend
    from voar.optimize.island import GASettings
    from voar.optimize.problem import problem_for

    scene = scene_for(site, camera, job.spec.camera, job.spec.fitness)
    problem = problem_for(site, camera, job.spec.network, job.spec.fitness.objective)
    settings = GASettings.from_spec(job.spec.optimizer)
    backend = make_backend(job.spec.optimizer.backend, scene, problem, settings)
    try:
        result = run_archipelago(problem, settings, ArchipelagoSettings.from_spec(job.spec.optimizer), backend)
    finally:
        backend.close()
    return problem.decode(result.champion)


def read_network(run_dir: Path) -> np.ndarray:
    import pyarrow.parquet as pq

    t = pq.read_table(run_dir / "network.parquet")
    return np.column_stack([t.column(c).to_numpy() for c in ("x", "y", "z", "yaw_deg", "pitch_deg")])


SURVEY_DEM = Path(__file__).parents[1] / "voar" / "site" / "data" / "dem_minnesota_lidar_1m_epsg26915.tif"


def survey_site(side_m: float = 1000.0, margin_m: float = 100.0):
    """A ``side_m`` square AOI on the vendored DSM mirrored 3 x 3 (1.2 km square), margin around it."""
    import rasterio
    import shapely

    from voar.site import Site
    from voar.site.aoi import Aoi
    from voar.site.crs import LocalFrame
    from voar.site.samples import make_samples
    from voar.site.terrain import TerrainGrid

    with rasterio.open(SURVEY_DEM) as src:
        tile = src.read(1).astype(np.float64)
        left, top = src.bounds.left, src.bounds.top
        epsg = src.crs.to_epsg()
    row = np.hstack([tile[:, ::-1], tile, tile[:, ::-1]])
    heights = np.vstack([row[::-1], row, row[::-1]])
    x0, y0 = left - tile.shape[1], top + tile.shape[0]
    terrain = TerrainGrid(heights_m=heights, x0_m=x0, y0_m=y0, cell_m=1.0, epsg=epsg)
    south = y0 - heights.shape[0] + 1
    aoi_local = shapely.box(x0 + margin_m, south + margin_m, x0 + margin_m + side_m, south + margin_m + side_m)
    frame = LocalFrame(epsg)
    lonlat = shapely.transform(aoi_local, lambda xy: np.column_stack(frame.to_lonlat(xy[:, 0], xy[:, 1])))
    small = shapely.box(*aoi_local.centroid.buffer(5.0).bounds)  # the route needs no surface samples
    return Site(
        name="survey",
        aoi=Aoi(polygon=lonlat, name="survey", source="benchmark", note=""),
        frame=frame,
        aoi_local=aoi_local,
        terrain=terrain,
        samples=make_samples(terrain, small),
        dem_source=str(SURVEY_DEM.name),
    )


def survey_photos(site, n: int, agl_m: float = 60.0) -> np.ndarray:
    """``n`` nadir photos on north-south lines over the AOI, alternate lines flown south (yaw 180)."""
    xmin, ymin, xmax, ymax = site.aoi_local.bounds
    lines = max(1, round(np.sqrt(n)))
    rows = []
    for k, ids in enumerate(np.array_split(np.arange(n), lines)):
        x = xmin + (k + 0.5) * (xmax - xmin) / lines
        y = ymin + (np.arange(len(ids)) + 0.5) * (ymax - ymin) / len(ids)
        rows.append(
            np.column_stack([np.full(len(ids), x), y, np.zeros(len(ids)), np.full(len(ids), 180.0 * (k % 2)), np.full(len(ids), -90.0)])
        )
    poses = np.vstack(rows)
    poses[:, 2] = site.terrain.height_at(poses[:, 0], poses[:, 1]) + agl_m
    return poses


def survey(photo_counts: list[int], dense_up_to: int) -> None:
    from voar.config import NetworkSpec, RouteSpec

    site = survey_site()
    network = NetworkSpec()
    rows = {}
    for n in photo_counts:
        poses = survey_photos(site, n)
        for kind in ("dense", "sparse"):
            if kind == "dense" and n > dense_up_to:
                continue
            spec = RouteSpec(dense_max_photos=n if kind == "dense" else 0)
            t0, c0 = time.perf_counter(), time.process_time()
            route = plan_route(site, poses, spec, network, SURVEY_CAMERA)
            rows[n, kind] = (route, time.perf_counter() - t0, time.process_time() - c0)
    print(
        f"survey: {site.aoi_local.area / 1e6:.2f} km2, DSM relief {np.ptp(site.terrain.heights_m):.0f} m, photos 60 m above ground; "
        f"battery {RouteSpec().battery_min:g} min less {RouteSpec().reserve_pct:g} %, candidate_legs {RouteSpec().candidate_legs}\n"
    )
    print("ratios (sparse / dense, same network)")
    print(f"{'photos':>7} {'flight':>8} {'route CPU':>10} {'legs checked':>13}")
    for n in photo_counts:
        if (n, "dense") in rows:
            (d, _, cd), (s, _, cs) = rows[n, "dense"], rows[n, "sparse"]
            print(f"{n:>7} {s.time_s / d.time_s:>8.4f} {cs / cd:>10.3f} {s.legs_checked / d.legs_checked:>13.4f}")
    print("\nabsolute (CPU: this process's CPU time, the measure that holds on a shared host; wall: elapsed)")
    print(f"{'photos':>7} {'graph':>7} {'legs checked':>13} {'route CPU':>10} {'wall':>8} {'sorties':>8} {'flight':>10}")
    for (n, kind), (route, wall, cpu) in rows.items():
        print(f"{n:>7} {kind:>7} {route.legs_checked:>13,} {cpu:>9.2f}s {wall:>7.2f}s {len(route.sorties):>8} {route.time_s / 60:>7.2f}min")
    # The pipeline's route stage plans two routes: the network's and the standard grid's.
    from voar.route.plan import plan_routes

    n = max(photo_counts)
    spec = load_job(DEMO).spec
    t0, c0 = time.perf_counter(), time.process_time()
    plan_routes(site, survey_photos(site, n), survey_photos(site, n, agl_m=80.0), spec, SURVEY_CAMERA, {})
    print(
        f"\nroute stage (plan_routes: {n} photos at 60 m and a grid of {n} at 80 m, the demo job's route settings): "
        f"{time.process_time() - c0:.2f}s CPU, {time.perf_counter() - t0:.2f}s wall"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--generations", type=int, default=4000)
    ap.add_argument("--run", type=Path)
    ap.add_argument("--survey", action="store_true", help="dense vs sparse route at survey scale")
    ap.add_argument("--photos", type=int, nargs="+", default=[64, 250, 1000])
    ap.add_argument("--dense-up-to", type=int, default=250)
    args = ap.parse_args()
    if args.survey:
        survey(args.photos, args.dense_up_to)
        return
    job = load_job(DEMO, [f"optimizer.generations={args.generations}"])
    site, camera = site_for(job), camera_for(job)
    poses = read_network(args.run) if args.run else optimised_network(job, site, camera)
    grid = standard_grid(site, camera, grid_spec_for(job), job.spec.network)

    rows = {}
    for solver in ("ortools", "thesis-ga"):
        spec = job.spec.route.model_copy(update={"solver": solver, "battery_min": 1000.0})  # one tour: compare orderings
        t0 = time.perf_counter()
        route = plan_route(site, poses, spec, job.spec.network, camera)
        rows[solver] = (route, time.perf_counter() - t0)
    plan = plan_route(site, poses, job.spec.route, job.spec.network, camera)
    grid_plan = plan_route(site, grid.poses, job.spec.route, job.spec.network, camera)

    ort, ga = rows["ortools"][0], rows["thesis-ga"][0]
    print(
        f"tintic-mill demo network: {len(poses)} photos; grid {grid.n} photos; speed {job.spec.route.speed_mps} m/s, hold {job.spec.route.hold_s} s\n"
    )
    print("ratios (same run)")
    print(f"  thesis GA tour / OR-Tools tour (single tour, flight time): {ga.time_s / ort.time_s:.3f}")
    print(
        f"  optimised plan / standard grid (flight time, batteries of {job.spec.route.battery_min:g} min): {plan.time_s / grid_plan.time_s:.2f}  (thesis 1.8)"
    )
    print("\nabsolute")
    print(f"{'what':<34} {'flight':>9} {'distance':>9} {'sorties':>8} {'min clear.':>10} {'solve':>8}")
    for name, (route, secs) in rows.items():
        print(
            f"{'single tour, ' + name:<34} {route.time_s / 60:>7.2f}m {route.distance_m:>8.0f}m {len(route.sorties):>8} {route.min_clearance_m:>9.1f}m {secs:>7.2f}s"
        )
    for name, route in (("optimised plan", plan), ("standard grid", grid_plan)):
        print(
            f"{name:<34} {route.time_s / 60:>7.2f}m {route.distance_m:>8.0f}m {len(route.sorties):>8} {route.min_clearance_m:>9.1f}m {'':>8}"
        )


if __name__ == "__main__":
    main()
