"""Evaluations per second of the islands as the survey grows: does the cost follow the change?

On the vendored Minnesota LiDAR DEM tiled 3 x 3 (mirrored, ``terrain.py``), square AOIs of
6.25, 25 and 100 ha, DJI Phantom 4 RTK, nadir, 60-90 m AGL, 2 m cells, far limit 150 m, the
default (reconstruction) objective: one island of 40 seeded with the standard grid at the
size's photo count (64, 250, 1,000) and its perturbations, evolved in-process for
``--generations`` generations, with the job's defaults (the crossover's disc of one far
limit).  Each child is scored from its mother's tables by what its changed cameras see, and a
survivor's tables share its mother's pages but those it writes, so the rate should hardly
depend on the site's size: the target is at
least half the smallest site's rate at 1,000 photos.  Ratios (to the smallest site, same run)
first, absolute figures second.

    .venv/bin/python benchmarks/evaluations.py [--generations 30] [--sizes 6.25,25,100]
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time
from pathlib import Path

import numpy as np
from terrain import MINNESOTA, square_aoi, survey_job, tiled_dem  # benchmarks/terrain.py, beside this script

from voar.config import load_job
from voar.grid import standard_grid
from voar.inputs import grid_spec_for, load_inputs
from voar.optimize.island import GASettings, IslandRunner, new_island

#: Photos per size: the counts of a 2.5 cm/px survey at this overlap, as surveyors fly them.
PHOTOS = {6.25: 64, 25.0: 250, 100.0: 1000}


def measure(work: Path, dem: Path, hectares: float, generations: int) -> dict:
    side = math.sqrt(hectares * 1e4)
    aoi = square_aoi(work / f"aoi_{hectares:g}ha.geojson", dem, side)
    path = work / f"job_{hectares:g}ha.toml"
    path.write_text(survey_job(f"evaluations-{hectares:g}ha", aoi, dem, PHOTOS[hectares]), encoding="utf-8")
    job = load_job(path)
    inputs = load_inputs(job)
    grid = standard_grid(inputs.site, inputs.camera, grid_spec_for(job), job.spec.network)
    problem, settings = inputs.problem, GASettings.from_spec(job.spec.optimizer)
    seed = problem.encode(grid.poses[: problem.n_cam])
    island = new_island(0, np.random.SeedSequence(1), problem, settings, [seed], perturb=True)
    runner = IslandRunner(inputs.scene, problem, settings)
    t0 = time.perf_counter()
    island = runner.score(island)
    scored_s = time.perf_counter() - t0
    island = runner.evolve(island, 2)  # compiles, and caches the first children's cameras
    before = island.evaluations
    t0 = time.perf_counter()
    island = runner.evolve(island, generations)
    wall = time.perf_counter() - t0
    runner.close()
    return {
        "ha": hectares,
        "photos": problem.n_cam,
        "samples": inputs.scene.n,
        "first population s": scored_s,
        "evaluations": island.evaluations - before,
        "wall s": wall,
        "per s": (island.evaluations - before) / wall,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--generations", type=int, default=30)
    parser.add_argument("--sizes", default="6.25,25,100", help="hectares, comma-separated (of 6.25, 25, 100)")
    args = parser.parse_args()
    sizes = [float(s) for s in args.sizes.split(",")]
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        dem = tiled_dem(MINNESOTA, work / "dem_3x3.tif", tiles=3)
        rows = [measure(work, dem, ha, args.generations) for ha in sizes]
    base = rows[0]["per s"]
    print(f"islands' evaluations per second, one island of 40, {args.generations} generations, in-process\n")
    print("ratios (evaluations/s against the first size, same run)")
    print("  " + "  ".join(f"{r['ha']:>6g} ha {r['photos']:>5} photos: {r['per s'] / base:5.2f}x" for r in rows))
    print("\nabsolute")
    print(f"  {'ha':>6} {'photos':>7} {'samples':>9} {'first population':>17} {'evaluations':>12} {'wall':>8} {'per s':>8}")
    for r in rows:
        print(
            f"  {r['ha']:>6g} {r['photos']:>7} {r['samples']:>9,} {r['first population s']:>16.1f}s {r['evaluations']:>12}"
            f" {r['wall s']:>7.1f}s {r['per s']:>8.0f}"
        )


if __name__ == "__main__":
    main()
