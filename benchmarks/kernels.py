"""Kernel benchmark on tintic-mill with 80 cameras (issue: visibility and fitness kernels).

Prints one table per cell size: ratios measured in the same run first, absolute times second,
then the agreement of the cell-step line-of-sight march with a quarter-cell march.

    .venv/bin/python benchmarks/kernels.py [--cells 1 3] [--repeat 5] [--sites tintic-mill minnesota-lidar amsterdam-ahn3]

Last, the visibility kernel per camera on each built-in site (its own cell size, the demo
job's camera and free pitch, 300 random poses), with the line of sight skipping the cells it
clears (``Scene.cell_max``) and testing every cell, in the same run.

Targets: full evaluation >= 40x the NumPy twin at 1 m; incremental re-evaluation of a child
with 1-3 changed cameras <= 1 ms at 1 m on one thread; 2 threads >= 1.8x on a population;
the line of sight agrees with a quarter-cell point march on >= 99.8% of candidate views and
marks visible what the fine march finds occluded in <= 0.1% of them.  VOAR's line of sight is
the exact cell walk (one piece per cell crossed, tested exactly against the bilinear patch, or
the pixels and walls of a cell holding a step); both marches sample that same surface;
the plain one-cell point march is shown beside it for comparison.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from voar.camera import get_camera
from voar.config import SiteSpec
from voar.kernels import reference
from voar.kernels.evaluator import Evaluator
from voar.kernels.scene import build_scene
from voar.kernels.visibility import camera_views
from voar.site import build_site

N_CAM = 80
POPULATION = 20


def random_network(rng, site, n):
    xmin, ymin, xmax, ymax = site.aoi_local.bounds
    x = rng.uniform(xmin, xmax, n)
    y = rng.uniform(ymin, ymax, n)
    z = site.terrain.height_at(x, y) + rng.uniform(10, 30, n)
    return np.column_stack([x, y, z, rng.uniform(0, 360, n), rng.uniform(-90, -30, n)])


def timed(fn, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def bench_cell(cell_m: float, repeat: int, seed: int = 7) -> dict:
    site = build_site(SiteSpec(demo="tintic-mill", cell_m=cell_m))
    camera = get_camera("gopro-hero3-black-12mp")
    scene = build_scene(site.samples, site.terrain, camera)
    rng = np.random.default_rng(seed)
    poses = random_network(rng, site, N_CAM)
    Evaluator(scene).state(poses)  # compile

    full = timed(lambda: Evaluator(scene).state(poses), repeat)
    twin = timed(lambda: reference.score(scene, poses), 1)

    ev = Evaluator(scene)
    parent = ev.state(poses)
    incremental = {}
    for changed in (1, 2, 3):
        children = []
        for _ in range(20):
            child = poses.copy()
            child[rng.choice(N_CAM, changed, replace=False)] = random_network(rng, site, changed)
            children.append(child)

        def run(children=children, parent=None):
            for child in children:
                ev.derive(parent, child)

        ev.clear_cache()
        parent = ev.state(poses)  # parent's cameras cached, the children's new ones are not
        t0 = time.perf_counter()
        run(parent=parent)
        incremental[changed] = (time.perf_counter() - t0) / len(children)

    population = np.stack([random_network(rng, site, N_CAM) for _ in range(POPULATION)])
    pop_times = {}
    for threads in (1, 2):

        def pop(threads=threads):
            e = Evaluator(scene)
            e.evaluate_population(population, threads=threads)
            e.close()

        pop_times[threads] = timed(pop, repeat)

    # Control: the bare visibility kernel on the same cameras in 1 and 2 threads, no evaluator;
    # the machine's own ceiling for the population ratio above.
    from concurrent.futures import ThreadPoolExecutor

    def bare(chunk):
        for pose in chunk:
            camera_views(scene, pose)

    chunks = [population[i] for i in range(POPULATION)]
    bare(chunks[0])
    serial = timed(lambda: [bare(c) for c in chunks], repeat)
    with ThreadPoolExecutor(2) as pool:
        threaded = timed(lambda: list(pool.map(bare, chunks)), repeat)

    # Line of sight: cell-step vs quarter-cell march, on every view that passes the other tests.
    from dataclasses import replace

    open_scene = replace(scene, occlusion=False)
    march = {"exact": [0, 0], "point": [0, 0]}
    total = 0
    for pose in poses[:20]:
        candidates = set(camera_views(open_scene, pose).index.tolist())
        fine = set(reference.camera_views(scene, pose, step_m=scene.cell / 4)[0].tolist())
        methods = {
            "exact": set(camera_views(scene, pose).index.tolist()),
            "point": set(reference.camera_views(scene, pose, step_m=scene.cell)[0].tolist()),
        }
        total += len(candidates)
        for name, seen in methods.items():
            march[name][0] += sum((i in seen) == (i in fine) for i in candidates)
            march[name][1] += len(seen - fine)
    return {
        "cell_m": cell_m,
        "samples": scene.n,
        "views": int(parent.views.sum()),
        "full_s": full,
        "twin_s": twin,
        "incremental_s": incremental,
        "population_s": pop_times,
        "bare_scaling": serial / threaded,
        "march": {k: (a / total, f / total) for k, (a, f) in march.items()},
        "candidates": total,
    }


def per_camera_s(scene, poses, repeat: int) -> float:
    """Median time of one camera's ``camera_views``, over ``repeat`` passes of ``poses``."""
    camera_views(scene, poses[0])
    return timed(lambda: [camera_views(scene, p) for p in poses], repeat) / len(poses)


def site_visibility(name: str, repeat: int) -> dict:
    """Per-camera visibility on a built-in site, with and without the cell skip."""
    from dataclasses import replace
    from pathlib import Path

    from voar.config import load_job
    from voar.inputs import camera_for, site_for
    from voar.kernels.scene import scene_for
    from voar.optimize.problem import problem_for

    job = load_job(Path(__file__).parents[1] / "jobs" / "demo-mill.toml", [f'site.demo="{name}"'])
    site, camera = site_for(job), camera_for(job)
    scene = scene_for(site, camera, job.spec.camera, job.spec.fitness)
    problem = problem_for(site, camera, job.spec.network)
    poses = problem.decode(problem.random(np.random.default_rng(0), 300))
    every_cell = replace(scene, cell_max=np.full_like(scene.cell_max, np.inf))
    return {
        "site": name,
        "cell_m": scene.cell,
        "samples": scene.n,
        "skip_s": per_camera_s(scene, poses, repeat),
        "every_cell_s": per_camera_s(every_cell, poses, repeat),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=float, nargs="+", default=[1.0, 3.0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--sites", nargs="*", default=["tintic-mill", "minnesota-lidar", "amsterdam-ahn3"])
    args = ap.parse_args()
    rows = [bench_cell(c, args.repeat) for c in args.cells]
    sites = [site_visibility(name, min(args.repeat, 3)) for name in args.sites]
    print(f"tintic-mill, {N_CAM} cameras (GoPro Hero3 12 MP, far 45 m), population {POPULATION}\n")
    print("ratios (same run)")
    print(
        f"{'cell':>6} {'numba/twin':>12} {'2 thr/1 thr':>12} {'bare kernel':>12}   vs 1/4-cell march: {'cell walk agree':>15} {'false vis.':>10} {'1-cell march agree':>18} {'false vis.':>10}"
    )
    for r in rows:
        (ea, ef), (pa, pf) = r["march"]["exact"], r["march"]["point"]
        print(
            f"{r['cell_m']:>5g}m {r['twin_s'] / r['full_s']:>11.0f}x {r['population_s'][1] / r['population_s'][2]:>11.2f}x "
            f"{r['bare_scaling']:>11.2f}x {'':>21}{100 * ea:>14.3f}% {100 * ef:>9.3f}% {100 * pa:>17.3f}% {100 * pf:>9.3f}%"
        )
    print("\nabsolute times")
    print(
        f"{'cell':>6} {'samples':>8} {'views':>8} {'full eval':>10} {'NumPy twin':>11} {'incr 1 cam':>11} {'incr 2':>8} {'incr 3':>8} {'pop 1 thr':>10} {'pop 2 thr':>10}"
    )
    for r in rows:
        inc = r["incremental_s"]
        pop = r["population_s"]
        print(
            f"{r['cell_m']:>5g}m {r['samples']:>8} {r['views']:>8} {1e3 * r['full_s']:>8.1f}ms {r['twin_s']:>10.2f}s "
            f"{1e3 * inc[1]:>9.3f}ms {1e3 * inc[2]:>6.3f}ms {1e3 * inc[3]:>6.3f}ms {1e3 * pop[1]:>8.1f}ms {1e3 * pop[2]:>8.1f}ms"
        )
    if sites:
        print("\nvisibility per camera on the built-in sites (free pitch, 300 random poses)")
        print(f"{'site':<17} {'cell':>5} {'samples':>8} {'cell skip':>10} {'every cell':>11} {'speed-up':>9}")
        for r in sites:
            print(
                f"{r['site']:<17} {r['cell_m']:>4g}m {r['samples']:>8} {1e3 * r['skip_s']:>8.2f}ms {1e3 * r['every_cell_s']:>9.2f}ms "
                f"{r['every_cell_s'] / r['skip_s']:>8.2f}x"
            )


if __name__ == "__main__":
    main()
