"""What the reconstruction objective costs per evaluation, against the coverage objective.

On tintic-mill (1 m) with 80 cameras: a full evaluation (visibility cached, so this is the
objective's own work), a child with 1 / 2 / 3 changed cameras derived from its parent (the
GA's inner loop, changed cameras' visibility cached too), and a population of 20 children.
Ratios (reconstruction / coverage, same run) first, absolute times second.

    .venv/bin/python benchmarks/objective.py [--repeat 5]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from kernels import random_network, timed  # benchmarks/kernels.py, beside this script

from voar.camera import get_camera
from voar.config import CameraSpec, FitnessSpec, SiteSpec
from voar.kernels.evaluator import Evaluator
from voar.kernels.scene import scene_for
from voar.site import build_site

N_CAM = 80
POPULATION = 20


def bench(objective: str, site, camera, repeat: int, seed: int = 7) -> dict:
    scene = scene_for(site, camera, CameraSpec(), FitnessSpec(objective=objective))
    rng = np.random.default_rng(seed)
    poses = random_network(rng, site, N_CAM)
    ev = Evaluator(scene)
    parent = ev.state(poses)  # compiles, and caches every camera
    out = {"full": timed(lambda: ev.state(poses), repeat)}
    for k in (1, 2, 3):
        children = []
        for _ in range(10):
            child = poses.copy()
            idx = rng.choice(N_CAM, k, replace=False)
            child[idx] = random_network(rng, site, k)
            ev.cameras(child[idx])  # visibility cached: time the objective, not the cameras
            children.append((child, idx))
        out[f"incr {k}"] = timed(lambda children=children: [ev.derive(parent, c, changed=i) for c, i in children], repeat) / len(children)
    population = []
    for _ in range(POPULATION):
        child = poses.copy()
        idx = rng.choice(N_CAM, 2, replace=False)
        child[idx] = random_network(rng, site, 2)
        population.append(child)
    population = np.stack(population)

    def fresh():
        # A new evaluator each time: the children's new cameras are computed, as in the GA.
        fresh_ev = Evaluator(scene)
        root = fresh_ev.state(poses)
        t0 = time.perf_counter()
        fresh_ev.evaluate_population(population, parents=[root] * POPULATION)
        return time.perf_counter() - t0

    out["population"] = statistics.median(fresh() for _ in range(max(1, repeat // 2)))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    site = build_site(SiteSpec(demo="tintic-mill"))
    camera = get_camera("gopro-hero3-black-12mp")
    base = bench("coverage", site, camera, args.repeat)
    recon = bench("reconstruction", site, camera, args.repeat)
    keys = list(base)
    print(f"tintic-mill, {N_CAM} cameras, {site.samples.n} samples; population {POPULATION} (cameras uncached there)\n")
    print("ratios (reconstruction / coverage, same run)")
    print("  " + "  ".join(f"{k:>11}" for k in keys))
    print("  " + "  ".join(f"{recon[k] / base[k]:>10.2f}x" for k in keys))
    print("\nabsolute times")
    print("  objective       " + "  ".join(f"{k:>11}" for k in keys))
    for name, row in (("coverage", base), ("reconstruction", recon)):
        print(f"  {name:<15} " + "  ".join(f"{1000 * row[k]:>9.2f}ms" for k in keys))


if __name__ == "__main__":
    main()
