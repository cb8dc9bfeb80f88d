"""Route benchmark on the demo network: thesis GA vs OR-Tools, and the plan's flight time vs the grid's.

    .venv/bin/python benchmarks/route.py [--generations 4000] [--run RUN_DIR]

With ``--run`` the network of an existing run directory (``network.parquet``) is routed;
otherwise the demo job is optimised first.  Goal for the plan: flight time <= 1.2x the grid's at
the same photo count (the thesis: 17 min against 9.5 min, 1.8x).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from voar.config import load_job
from voar.grid import standard_grid
from voar.inputs import camera_for, grid_spec_for, site_for
from voar.route.plan import plan_route

DEMO = Path(__file__).parents[1] / "jobs" / "demo-mill.toml"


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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--generations", type=int, default=4000)
    ap.add_argument("--run", type=Path)
    args = ap.parse_args()
    job = load_job(DEMO, [f"optimizer.generations={args.generations}"])
    site, camera = site_for(job), camera_for(job)
    poses = read_network(args.run) if args.run else optimised_network(job, site, camera)
    grid = standard_grid(site, camera, grid_spec_for(job), job.spec.network)

    rows = {}
    for solver in ("ortools", "thesis-ga"):
        spec = job.spec.route.model_copy(update={"solver": solver, "battery_min": 1000.0})  # one tour: compare orderings
        t0 = time.perf_counter()
        route = plan_route(site, poses, spec, job.spec.network)
        rows[solver] = (route, time.perf_counter() - t0)
    plan = plan_route(site, poses, job.spec.route, job.spec.network)
    grid_plan = plan_route(site, grid.poses, job.spec.route, job.spec.network)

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
