"""Coverage against flight time, in one run on this machine:

1. **The estimate against the route.** The search's flight-time estimate (``voar.kernels.flight``)
   against the route ``voar plan`` solves (OR-Tools, lifts over terrain, sorties), on the demo
   and two shared sites: standard grids of several photo counts, the greedy network, random
   networks and networks optimised with and without a flight weight.
2. **The demo's front.** ``voar tradeoff`` over ``--points`` flight weights and ``--photos``
   counts (a local sweep here), against the standard grid of the demo's 80 photos: how many
   non-dominated plans, the flight times they span against the grid's, and the functional
   coverage the front reaches within the grid's flight time.
3. **One battery.** The demo with ``route.max_flight_min = 12``: its sorties, flight time and
   functional coverage against the same job without the cap.

Targets: estimate median error <= 5 %; >= 5 non-dominated points spanning 0.8x-1.2x the grid's
flight time; at the grid's flight time >= the grid's functional coverage + 5 pp; one sortie of
<= 12 min.

    .venv/bin/python benchmarks/tradeoff.py [--points 6] [--photos 60,80,100] [--skip estimate front cap]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from voar.config import load_job
from voar.inputs import camera_for, grid_spec_for, site_for
from voar.pipeline import run_job

DEMO = Path(__file__).parents[1] / "jobs" / "demo-mill.toml"
SITES = {
    "tintic-mill": [],
    "minnesota-lidar": ['site.demo="minnesota-lidar"'],
    "amsterdam-ahn3": ['site.demo="amsterdam-ahn3"', "network.photos=40"],
}


def estimate_errors(store: Path) -> dict:
    """(estimate - route) / route of each network, per site."""
    from voar.grid import standard_grid
    from voar.optimize.problem import problem_for
    from voar.route.estimate import flight_estimate_for
    from voar.route.plan import plan_route

    out = {}
    for name, base in SITES.items():
        job = load_job(DEMO, base)
        site, camera = site_for(job), camera_for(job)
        estimate = flight_estimate_for(site, job.spec.route, camera)
        problem = problem_for(site, camera, job.spec.network, job.spec.fitness.objective)
        rng = np.random.default_rng(0)
        networks = {}
        n = job.spec.network.photos
        for k in (n // 2, n, 3 * n // 2):
            networks[f"grid {k}"] = standard_grid(
                site,
                camera,
                grid_spec_for(job).model_copy(update={"photos": k}),
                job.spec.network,
            ).poses
        for k in range(3):
            networks[f"random {k}"] = problem.decode(problem.random(rng, n))
        for label, extra in (
            ("greedy", ['optimizer.method="greedy"']),
            ("optimised", []),
            ("optimised w=0.1", ["fitness.flight_weight=0.1"]),
        ):
            result = run_job(load_job(DEMO, [*base, *extra]), store_root=store)
            networks[label] = result.poses
        errors = {}
        for label, poses in networks.items():
            route = plan_route(site, poses, job.spec.route, job.spec.network, camera)
            errors[label] = (estimate.of(poses) - route.time_s) / route.time_s
        out[name] = errors
        print(f"  ... estimate on {name} done", flush=True)
    return out


def demo_front(store: Path, points: int, photos: list[int]) -> dict:
    from voar.jobs.sweep import run_sweep
    from voar.jobs.tradeoff import points_of, tradeoff_sweep, write_tradeoff
    from voar.store import RunStore

    sweep = tradeoff_sweep(DEMO, points, photos, (f'store.path="{store}"', 'optimizer.backend="threads"'))
    t0 = time.perf_counter()
    run_sweep(
        sweep,
        on_ray=False,
        say=lambda line: print("  " + line, flush=True) if line.startswith("[") else None,
    )
    found = points_of(RunStore(store), sweep)
    summary = write_tradeoff(store / sweep.sweep_id, sweep, found, "tintic-mill")
    summary["wall_s"] = time.perf_counter() - t0
    summary["all"] = found
    return summary


def cap_runs(store: Path) -> dict:
    rows = {}
    for label, extra in (
        ("no cap", []),
        ("route.max_flight_min = 12", ["route.max_flight_min=12"]),
    ):
        t0 = time.perf_counter()
        s = run_job(load_job(DEMO, extra), store_root=store).summary
        rows[label] = {
            "fc": s["metrics"]["functional_coverage"],
            "flight": s["route"]["flight_time_s"] / 60,
            "sorties": s["route"]["sorties"],
            "estimate": s["route"]["estimated_flight_time_s"] / 60,
            "wall": time.perf_counter() - t0,
        }
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=6)
    ap.add_argument("--photos", default="60,80,100")
    ap.add_argument("--skip", nargs="*", default=[], choices=["estimate", "front", "cap"])
    args = ap.parse_args()
    photos = [int(p) for p in args.photos.split(",")]
    with tempfile.TemporaryDirectory() as tmp:
        store = Path(tmp)
        if "estimate" not in args.skip:
            print_errors(estimate_errors(store / "estimate"))
        if "front" not in args.skip:
            print_front(demo_front(store / "front", args.points, photos), args.points, photos)
        if "cap" not in args.skip:
            print_cap(cap_runs(store / "cap"))
    print(f"\nestimate of one 80-photo network: {estimate_time_us():.0f} us (mean of 40, this machine)")


def estimate_time_us() -> float:
    from voar.kernels.flight import flight_estimates_s
    from voar.route.flight import FlightModel

    rng = np.random.default_rng(0)
    poses = np.zeros((40, 80, 5))
    poses[..., :2] = rng.uniform(0, 200, (40, 80, 2))
    poses[..., 2] = rng.uniform(10, 40, (40, 80))
    poses[..., 3] = rng.uniform(0, 360, (40, 80))
    poses[..., 4] = rng.uniform(-90, -30, (40, 80))
    v_pass = np.full((40, 80), 4.0)
    home, params = np.array([0.0, 0.0, 5.0]), FlightModel(photos_on_the_move=True).params()
    flight_estimates_s(poses[:2], v_pass[:2], home, params, 10.0)
    t0 = time.perf_counter()
    flight_estimates_s(poses, v_pass, home, params, 10.0)
    return (time.perf_counter() - t0) / 40 * 1e6


def print_errors(errors: dict) -> None:
    print()
    if errors is not None:
        every = np.array([e for site in errors.values() for e in site.values()])
        print("Flight-time estimate against the route (estimate / route - 1), same run")
        print(
            f"  all {every.size} networks: median |error| {100 * np.median(np.abs(every)):.1f} %, p90 {100 * np.quantile(np.abs(every), 0.9):.1f} %, "
            f"max {100 * np.abs(every).max():.1f} %; median signed {100 * np.median(every):+.1f} %"
        )
        for site, errs in errors.items():
            print(f"  {site:<16} " + ", ".join(f"{k} {100 * v:+.1f}%" for k, v in errs.items()))


def print_front(front: dict, points: int, photos: list[int]) -> None:
    if front is not None:
        grid = next(g for g in front["grids"] if g["photos"] == 80) if any(g["photos"] == 80 for g in front["grids"]) else front["grids"][0]
        best = front["front"]
        times = [p["flight_min"] / grid["flight_min"] for p in best]
        within = [p for p in best if p["flight_min"] <= grid["flight_min"]]
        fc_at_grid = max((p["functional_coverage"] for p in within), default=float("nan"))
        print()
        print(
            f"Demo front ({front['points']} runs: {points} flight weights x photos {photos}; grid of {grid['photos']} photos: "
            f"{100 * grid['functional_coverage']:.1f} % in {grid['flight_min']:.2f} min)"
        )
        print(f"  non-dominated plans: {len(best)}, spanning {min(times):.2f}x-{max(times):.2f}x the grid's flight time")
        print(
            f"  best functional coverage within the grid's flight time: {100 * fc_at_grid:.1f} % "
            f"({100 * (fc_at_grid - grid['functional_coverage']):+.1f} pp against the grid)"
        )
        print(f"  {'flight min':>10} {'x grid':>7} {'func. cov.':>10} {'photos':>6} {'sorties':>7} {'weight':>7}")
        for p in best:
            print(
                f"  {p['flight_min']:>10.2f} {p['flight_min'] / grid['flight_min']:>7.2f} {100 * p['functional_coverage']:>9.1f}% {p['photos']:>6d} "
                f"{p['sorties']:>7d} {p['flight_weight']:>7g}"
            )
        print(f"  sweep wall time {front['wall_s']:.0f} s", flush=True)


def print_cap(cap: dict) -> None:
    if cap is not None:
        print()
        print("One battery (demo, 80 photos)")
        print(f"  {'':<28} {'sorties':>7} {'flight min':>10} {'estimate':>9} {'func. cov.':>10} {'wall s':>7}")
        for label, r in cap.items():
            print(f"  {label:<28} {r['sorties']:>7d} {r['flight']:>10.2f} {r['estimate']:>9.2f} {100 * r['fc']:>9.1f}% {r['wall']:>7.0f}")


if __name__ == "__main__":
    main()
