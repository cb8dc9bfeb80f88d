"""Greedy, memetic islands and the thesis GA on the built-in sites, coverage objective.

For tintic-mill (80 photos), minnesota-lidar (80) and amsterdam-ahn3 (40), free pitch and
nadir, with the demo job's camera and settings: the lazy greedy network over the candidate
lattice alone (``voar plan --method greedy``), the islands started from it with the
local-search move (``optimizer.init = "greedy"``, ``optimizer.local_search``), and the
thesis' GA from random networks (``init = "random"``), each for the same generations.  Prints
the gains measured in the same run first (memetic over greedy, memetic over the GA, in
functional coverage), then functional coverage and wall time of each.

    .venv/bin/python benchmarks/memetic.py [--generations 2000] [--local-search 0.2] [--sites tintic-mill ...]
    .venv/bin/python benchmarks/memetic.py --greedy-only --sites jacksboro-srtm --pitches free

Targets (the optimiser issue): memetic >= greedy + 3 pp (or >= 99 %) everywhere; greedy alone
<= 10 s; each memetic run <= 60 s.
"""

from __future__ import annotations

import argparse
import resource
import time
from pathlib import Path

from voar.config import load_job
from voar.evaluate import evaluate
from voar.grid import standard_grid
from voar.kernels.scene import scene_for
from voar.optimize.archipelago import ArchipelagoSettings, run_archipelago
from voar.optimize.backends import make_backend
from voar.optimize.greedy import greedy
from voar.optimize.island import GASettings
from voar.optimize.problem import problem_for
from voar.pipeline import camera_for, grid_spec_for, site_for

DEMO = Path(__file__).parents[1] / "jobs" / "demo-mill.toml"
SITES = {"tintic-mill": 80, "minnesota-lidar": 80, "amsterdam-ahn3": 40, "jacksboro-srtm": 80}
DEFAULT_SITES = ["tintic-mill", "minnesota-lidar", "amsterdam-ahn3"]


def islands(job, scene, problem, seeds=None):
    settings = GASettings.from_spec(job.spec.optimizer)
    backend = make_backend("threads", scene, problem, settings)
    try:
        return run_archipelago(problem, settings, ArchipelagoSettings.from_spec(job.spec.optimizer), backend,
                               seed_genomes=seeds, perturb_seeds=seeds is not None)
    finally:
        backend.close()


def metrics_of(site, camera, job, scene, poses) -> dict:
    return evaluate(site, camera, poses, job.spec.fitness, job.spec.camera, scene=scene).metrics


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--generations", type=int, default=2000)
    ap.add_argument("--local-search", type=float, default=0.2)
    ap.add_argument("--sites", nargs="+", default=DEFAULT_SITES, choices=list(SITES))
    ap.add_argument("--greedy-only", action="store_true", help="only the greedy, with its lattice's size and the peak memory (e.g. for jacksboro-srtm, the largest site)")
    ap.add_argument("--pitches", nargs="+", default=["free", "nadir"], choices=["free", "nadir"])
    args = ap.parse_args()
    rows = []
    for name in args.sites:
        for pitch in args.pitches:
            overrides = [f'site.demo="{name}"', f"network.photos={SITES[name]}", f'network.pitch="{pitch}"', 'fitness.objective="coverage"',
                         f"optimizer.generations={args.generations}"]
            job = load_job(DEMO, overrides)
            site, camera = site_for(job), camera_for(job)
            scene = scene_for(site, camera, job.spec.camera, job.spec.fitness)
            problem = problem_for(site, camera, job.spec.network, job.spec.fitness.objective)
            grid = standard_grid(site, camera, grid_spec_for(job), job.spec.network)
            row = {"site": name, "pitch": pitch, "photos": problem.n_cam, "grid_photos": grid.n,
                   "grid": metrics_of(site, camera, job, scene, grid.poses)["functional_coverage"]}
            t = time.perf_counter()
            g = greedy(scene, problem, site, camera, threads=2)
            row["greedy_s"] = time.perf_counter() - t
            row["greedy"] = metrics_of(site, camera, job, scene, g.poses)["functional_coverage"]
            row["candidates"], row["candidate_mb"] = g.candidates, g.candidate_bytes / 1e6
            if args.greedy_only:
                peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
                print(f"{name} {pitch}: greedy {100 * row['greedy']:.1f} % in {row['greedy_s']:.1f} s, {g.candidates:,} candidates, "
                      f"visibility {row['candidate_mb']:.0f} MB, peak memory of this process so far {peak:,.0f} MB", flush=True)
                continue
            memetic_job = load_job(DEMO, overrides + ['optimizer.init="greedy"', f"optimizer.local_search={args.local_search}"])
            t = time.perf_counter()
            result = islands(memetic_job, scene, problem, [g.genomes])
            row["memetic_s"] = row["greedy_s"] + time.perf_counter() - t
            row["memetic"] = metrics_of(site, camera, job, scene, problem.decode(result.champion))["functional_coverage"]
            t = time.perf_counter()
            result = islands(job, scene, problem)
            row["ga_s"] = time.perf_counter() - t
            row["ga"] = metrics_of(site, camera, job, scene, problem.decode(result.champion))["functional_coverage"]
            rows.append(row)
            print(f"{name} {pitch}: greedy {100 * row['greedy']:.1f} % in {row['greedy_s']:.1f} s, memetic {100 * row['memetic']:.1f} % "
                  f"in {row['memetic_s']:.1f} s, GA {100 * row['ga']:.1f} % in {row['ga_s']:.1f} s", flush=True)
    if not rows:
        return
    print(f"\ncoverage objective, {args.generations} generations, 2 islands x 20 on threads, local search {args.local_search}\n")
    print("gains (same run), functional coverage")
    print(f"{'site':<16} {'pitch':<6} {'memetic - greedy':>17} {'memetic - GA':>13} {'memetic / GA time':>18}")
    for r in rows:
        print(f"{r['site']:<16} {r['pitch']:<6} {100 * (r['memetic'] - r['greedy']):>+15.1f}pp {100 * (r['memetic'] - r['ga']):>+11.1f}pp "
              f"{r['memetic_s'] / r['ga_s']:>17.2f}x")
    print("\nabsolute: functional coverage and wall time")
    print(f"{'site':<16} {'pitch':<6} {'photos':>6} {'grid':>13} {'candidates':>16} {'greedy':>14} {'memetic':>14} {'GA (random)':>14}")
    for r in rows:
        print(f"{r['site']:<16} {r['pitch']:<6} {r['photos']:>6} {100 * r['grid']:>5.1f}% ({r['grid_photos']:>3}) "
              f"{r['candidates']:>7,} {r['candidate_mb']:>5.0f} MB {100 * r['greedy']:>5.1f}% {r['greedy_s']:>5.1f}s "
              f"{100 * r['memetic']:>5.1f}% {r['memetic_s']:>5.1f}s {100 * r['ga']:>5.1f}% {r['ga_s']:>5.1f}s")


if __name__ == "__main__":
    main()
