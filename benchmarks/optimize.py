"""Optimiser benchmark: the thesis' setting on tintic-mill, per backend, against the grid.

tintic-mill, 80 photos, population 20, 4,000 generations, 1 m cells, GoPro Hero3 12 MP,
nadir (the thesis' field trial) and free pitch.  Prints ratios measured in the same run first
(2-core island scaling, crossover comparison at equal wall time), then absolute figures.

    .venv/bin/python benchmarks/optimize.py [--generations 4000] [--backends inprocess threads ray]

Targets: <= 60 s wall for the full run with threads on 2 cores; functional coverage >= 95%
(the thesis reached 64%) and above the grid's at the same photo count; islands on 2 cores
>= 1.8x the work of one.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from voar.config import load_job
from voar.evaluate import evaluate
from voar.grid import standard_grid
from voar.kernels.scene import scene_for
from voar.optimize.archipelago import ArchipelagoSettings, run_archipelago
from voar.optimize.backends import make_backend
from voar.optimize.island import GASettings
from voar.optimize.problem import problem_for
from voar.pipeline import camera_for, grid_spec_for, site_for

DEMO = Path(__file__).parents[1] / "jobs" / "demo-mill.toml"


def setup(overrides):
    job = load_job(DEMO, overrides)
    site, camera = site_for(job), camera_for(job)
    scene = scene_for(site, camera, job.spec.camera, job.spec.fitness)
    problem = problem_for(site, camera, job.spec.network, job.spec.fitness.objective)
    return job, site, camera, scene, problem


def run(job, site, camera, scene, problem, backend_name, seed_genomes=None):
    settings = GASettings.from_spec(job.spec.optimizer)
    arch = ArchipelagoSettings.from_spec(job.spec.optimizer)
    t0 = time.perf_counter()
    backend = make_backend(backend_name, scene, problem, settings)
    try:
        result = run_archipelago(problem, settings, arch, backend, seed_genomes=seed_genomes)
    finally:
        backend.close()
    wall = time.perf_counter() - t0
    metrics = evaluate(site, camera, problem.decode(result.champion), job.spec.fitness, job.spec.camera, scene=scene).metrics
    evaluations = sum(i.evaluations for i in result.islands)
    return {"wall_s": wall, "evals": evaluations, "evals_per_s": evaluations / wall, "metrics": metrics, "generations": result.generations}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--generations", type=int, default=4000)
    ap.add_argument("--backends", nargs="+", default=["inprocess", "threads", "ray"])
    ap.add_argument("--objective", default="coverage", choices=["coverage", "thesis"])
    args = ap.parse_args()
    base = [f"optimizer.generations={args.generations}", f'fitness.objective="{args.objective}"', "network.photos=80"]

    rows = {}
    grids = {}
    for pitch in ("nadir", "free"):
        job, site, camera, scene, problem = setup(base + [f'network.pitch="{pitch}"'])
        plan = standard_grid(site, camera, grid_spec_for(job), job.spec.network)
        grids[pitch] = (plan.n, evaluate(site, camera, plan.poses, job.spec.fitness, job.spec.camera, scene=scene).metrics)
        for backend in args.backends:
            rows[(pitch, backend)] = run(job, site, camera, scene, problem, backend)

    # 2-core scaling: evaluations per second, 1 island vs 2 islands (threads), shorter runs.
    short = [f"optimizer.generations={min(args.generations, 500)}", f'fitness.objective="{args.objective}"']
    one = run(*setup(short + ["optimizer.islands=1"]), "threads")
    two = run(*setup(short + ["optimizer.islands=2"]), "threads")

    # Crossover comparison at equal wall time: blend gets the exchange run's time as its budget.
    xo = {}
    ex = run(*setup(short + ['optimizer.crossover="exchange"']), "threads")
    budget = ex["wall_s"]
    bl = run(*setup(short + ['optimizer.crossover="blend"', f"optimizer.time_budget_s={budget}", "optimizer.migration_interval=5"]), "threads")
    xo["exchange"], xo["blend"] = ex, bl

    print(f"tintic-mill, 80 photos, population 20, {args.generations} generations, 1 m, GoPro Hero3 12 MP, objective {args.objective}\n")
    print("ratios (same run)")
    print(f"  2 islands / 1 island on 2 cores (threads, evaluations/s): {two['evals_per_s'] / one['evals_per_s']:.2f}x")
    f_ex, f_bl = xo["exchange"]["metrics"]["functional_coverage"], xo["blend"]["metrics"]["functional_coverage"]
    print(
        f"  crossover at equal wall time ({budget:.1f} s): exchange {100 * f_ex:.1f}% vs blend {100 * f_bl:.1f}% functional coverage "
        f"(exchange {xo['exchange']['generations']} generations, blend {xo['blend']['generations']})"
    )
    for pitch in ("nadir", "free"):
        if ("inprocess" in args.backends) and ("threads" in args.backends):
            r = rows[(pitch, "inprocess")]["wall_s"] / rows[(pitch, "threads")]["wall_s"]
            print(f"  {pitch}: threads speed-up over in-process: {r:.2f}x")
    print("\nabsolute")
    print(f"{'pitch':<6} {'backend':<10} {'wall':>8} {'evals':>9} {'evals/s':>9} {'coverage':>9} {'functional':>11} {'walls func.':>12}")
    for (pitch, backend), r in rows.items():
        m = r["metrics"]
        print(
            f"{pitch:<6} {backend:<10} {r['wall_s']:>7.1f}s {r['evals']:>9,} {r['evals_per_s']:>9,.0f} {100 * m['coverage']:>8.1f}% "
            f"{100 * m['functional_coverage']:>10.1f}% {100 * m.get('wall_functional_coverage', float('nan')):>11.1f}%"
        )
    for pitch, (n, m) in grids.items():
        print(
            f"{pitch:<6} {'grid':<10} {'':>8} {n:>9} {'':>9} {100 * m['coverage']:>8.1f}% {100 * m['functional_coverage']:>10.1f}% "
            f"{100 * m.get('wall_functional_coverage', float('nan')):>11.1f}%"
        )


if __name__ == "__main__":
    main()
