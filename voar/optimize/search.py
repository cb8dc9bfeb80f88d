"""The optimise stage of a run: seed the islands, search, and hand back the champion.

``optimise`` runs what ``[optimizer]`` and ``[network]`` ask for: the greedy network alone
(``optimizer.method = "greedy"``), the fewest photos for ``network.target_fc``, or the islands
from their seed (``optimizer.init``: the greedy network, the standard grid, or random), with a
checkpoint per epoch in the run's working folder so a killed run resumes.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from voar.optimize.archipelago import ArchipelagoResult, ArchipelagoSettings, Progress, run_archipelago
from voar.optimize.backends import Backend, make_backend
from voar.optimize.island import GASettings, IslandState
from voar.optimize.problem import Problem

if TYPE_CHECKING:
    from voar.camera import Camera
    from voar.config import GridSpec, Job
    from voar.grid import GridPlan
    from voar.kernels.scene import Scene
    from voar.optimize.greedy import Candidates
    from voar.optimize.tiles import TileGrid
    from voar.site import Site


@dataclass(frozen=True)
class Search:
    """What the search found: the islands' result, the problem it was solved for (the photo
    count may differ from the job's), the fewest-photos summary if asked, and its timings."""

    result: ArchipelagoResult
    problem: Problem
    photos: dict | None
    timings: dict
    #: The tile grid, each tile's and each seam's record (``voar.optimize.tiles``), when tiled.
    tiles: dict | None = None


@contextlib.contextmanager
def open_backend(job: Job, scene: Scene, problem: Problem) -> Iterator[Backend]:
    """The job's island backend, closed (its Ray actors or threads stopped) however the block ends."""
    backend = make_backend(job.spec.optimizer.backend, scene, problem, GASettings.from_spec(job.spec.optimizer), **backend_options(job))
    try:
        yield backend
    finally:
        backend.close()


def optimise(
    job: Job,
    site: Site,
    camera: Camera,
    scene: Scene,
    problem: Problem,
    grid_plan: GridPlan,
    grid_spec: GridSpec,
    backend: Backend,
    work: Path,
    resuming: bool,
    fingerprint: str,
    progress: Progress | None = None,
    say: Callable[[str], object] | None = None,
) -> Search:
    """Run the job's search on ``backend`` (``open_backend``), checkpointing in ``work``."""
    say = say or (lambda msg: None)
    spec = job.spec
    settings = GASettings.from_spec(spec.optimizer)
    arch = ArchipelagoSettings.from_spec(spec.optimizer)
    timings = {}
    greedy_only = spec.optimizer.method == "greedy"
    target = spec.network.target_fc
    t = time.perf_counter()
    from voar.optimize.tiles import grid_for

    grid = grid_for(job, site, scene)
    if grid is not None:
        return tiled_search(job, site, camera, scene, problem, backend, grid, say, work / "checkpoint.pkl", fingerprint, resuming)
    # A resumed run's islands already hold their start; a target search seeds each step.
    seeds = None
    if target is None or greedy_only:
        seeds, lattice = seed_genomes(job, problem, grid_plan, scene, site, camera, say, lattice_only=resuming and not greedy_only)
        backend.set_lattice(lattice)
        if seeds is not None and not greedy_only and spec.optimizer.init == "greedy":
            seeds = better_start_first(seeds, problem, grid_plan, backend, say)
    timings["seed"] = time.perf_counter() - t
    t = time.perf_counter()
    photos = None
    if greedy_only:
        assert seeds is not None  # the greedy network is the result
        result = greedy_result(seeds[0], backend, timings["seed"])
        problem = dataclasses.replace(problem, n_cam=len(seeds[0]))
    elif target is not None:
        from voar.optimize.fewest import fewest_photos, grid_curve, step_generations

        say(
            f"fewest photos for {100 * target:.1f} % functional coverage (at most {problem.n_cam}): {arch.islands} islands x {settings.population}, "
            f"backend {spec.optimizer.backend}"
        )
        fewest = fewest_photos(
            scene,
            problem,
            site,
            camera,
            settings,
            arch,
            lambda p, s, lattice: make_backend(spec.optimizer.backend, scene, p, s, lattice, **backend_options(job)),
            target,
            step_generations(settings.generations, spec.network.target_step_generations),
            threads=threads_for(job),
            say=say,
            progress=progress,
        )
        result, problem = fewest.result, fewest.problem
        timings["optimise"] = time.perf_counter() - t
        t = time.perf_counter()
        grid_photos, grid_points = grid_curve(site, camera, grid_spec, spec.network, scene, target, spec.network.photos)
        timings["grid_target"] = time.perf_counter() - t
        photos = {
            "target_fc": target,
            "photos": fewest.photos,
            "reached": fewest.reached,
            "steps": fewest.steps,
            "grid_photos": grid_photos,
            "curve": fewest.curve,
            "grid_curve": grid_points,
        }
        if grid_photos is None:
            say(f"no standard grid within the altitude bounds reaches {100 * target:.1f} % functional coverage")
        else:
            say(f"{fewest.photos} photos hold {100 * target:.1f} % functional coverage; the standard grid needs {grid_photos}")
        return Search(result=result, problem=problem, photos=photos, timings=timings)
    else:
        say(
            f"optimising {problem.n_cam} photos: {arch.islands} islands x {settings.population}, at most {settings.generations} generations, "
            f"backend {spec.optimizer.backend}"
        )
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
    timings["optimise"] = time.perf_counter() - t
    return Search(result=result, problem=problem, photos=photos, timings=timings)


def tiled_search(
    job: Job,
    site: Site,
    camera: Camera,
    scene: Scene,
    problem: Problem,
    backend: Backend,
    grid: TileGrid,
    say: Callable[[str], object],
    checkpoint: Path | None = None,
    fingerprint: str = "",
    resume: bool = False,
) -> Search:
    """The site planned in tiles (``voar.optimize.tiles``) on the job's backend's task runner,
    checkpointed after every phase; the champion is the union of the tiles' networks, scored
    on the whole site's scene."""
    from voar.optimize.backends import make_tasks
    from voar.optimize.tiles import context_for, plan_tiled

    spec = job.spec
    t = time.perf_counter()
    ctx = context_for(job, site, camera, scene, problem, grid)
    say(
        f"optimising {problem.n_cam} photos in {grid.rows} x {grid.cols} tiles of {grid.width_m:.0f} x {grid.height_m:.0f} m: "
        f"{spec.optimizer.islands} islands x {spec.optimizer.population} each, backend {spec.optimizer.backend}"
    )
    runner = make_tasks(spec.optimizer.backend, spec.tiles.workers, spec.tiles.max_retries)
    try:
        plan = plan_tiled(ctx, problem.n_cam, runner, say, checkpoint, fingerprint, resume)
    finally:
        runner.close()
    # The tiles' greedy seeds run inside their tasks, in parallel: their times are each tile's.
    timings = {"optimise": time.perf_counter() - t}
    evaluations = sum(r["evaluations"] for r in plan.tiles) + sum(r["evaluations"] for r in plan.seams)
    genomes = np.stack([plan.genome, plan.seed_genome])
    states = [IslandState(index=0, generation=0, genomes=g[None], scores=np.full(1, np.nan), rng_state={}) for g in genomes]
    last, first = backend.score(states)
    last = dataclasses.replace(last, evaluations=evaluations, generation=spec.optimizer.generations)
    result = ArchipelagoResult(
        champion=plan.genome,
        score=float(last.scores[0]),
        islands=[last],
        first=[first],
        migrations=[],
        generations=max((r["generations"] for r in plan.tiles), default=0),
        stopped="tiles",
        wall_s=plan.wall_s,
    )
    tiles = {
        "rows": grid.rows,
        "cols": grid.cols,
        "width_m": grid.width_m,
        "height_m": grid.height_m,
        "reach_m": grid.reach_m,
        "x0": grid.x0,
        "y0": grid.y0,
        "evaluations": int(evaluations),
        "wall_s": plan.wall_s,
        "tiles": plan.tiles,
        "seams": plan.seams,
    }
    accepted = sum(r["accepted"] for r in plan.seams)
    say(
        f"tiles: {len(plan.tiles)} planned, {accepted} of {len(plan.seams)} seams improved, {evaluations:,} evaluations in {plan.wall_s:.1f} s"
    )
    return Search(result=result, problem=problem, photos=None, timings=timings, tiles=tiles)


def seed_genomes(
    job: Job,
    problem: Problem,
    grid_plan: GridPlan,
    scene: Scene,
    site: Site,
    camera: Camera,
    say: Callable[[str], object],
    lattice_only: bool = False,
) -> tuple[list[npt.NDArray[np.float64]] | None, Candidates | None]:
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

        return None, candidate_views(scene, problem, candidate_lattice(site, camera, problem), threads_for(job))
    if init == "random":
        return None, None
    lattice = None
    if init == "grid":
        genome = problem.encode(grid_plan.poses)
    else:
        from voar.optimize.greedy import greedy

        target = job.spec.network.target_fc if job.spec.optimizer.method == "greedy" else None
        found = greedy(scene, problem, site, camera, threads=threads_for(job), target_fc=target, say=say)
        say(f"greedy: {len(found.chosen)} photos from {found.candidates:,} candidates in {sum(found.timings.values()):.1f} s")
        genome, lattice = found.genomes, found.lattice
        if target is not None:
            return [genome], lattice  # the fewest photos the greedy found for the target
    n = problem.n_cam
    if genome.shape[0] >= n:
        return [genome[:n]], lattice
    rng = np.random.default_rng(job.spec.optimizer.seed)
    return [np.concatenate([genome, problem.random(rng, n - genome.shape[0])])], lattice


def better_start_first(
    seeds: list[npt.NDArray[np.float64]], problem: Problem, grid_plan: GridPlan, backend: Backend, say: Callable[[str], object]
) -> list[npt.NDArray[np.float64]]:
    """The greedy seed, or the standard grid ahead of it where the grid has the job's photo
    count and scores higher, as the islands score (with ``perturb_seeds`` the population is
    then the grid's perturbations, the greedy network among them).  The search is elitist, so
    it then never ends below the grid it is judged beside; the greedy network can, where its
    one-photo-at-a-time gains miss what the grid's regular overlaps give (free pitch on open
    ground, at survey scale)."""
    if grid_plan.poses.shape[0] != problem.n_cam:
        return seeds
    grid = problem.encode(grid_plan.poses)
    start = IslandState(index=0, generation=0, genomes=np.stack([seeds[0], grid]), scores=np.full(2, np.nan), rng_state={})
    scored = backend.score([start])[0]
    if np.array_equal(scored.genomes[0], seeds[0]):
        return seeds
    say(
        f"the standard grid scores above the greedy network ({scored.scores[0]:.0f} against {scored.scores[1]:.0f}): the search starts from it"
    )
    return [grid, *seeds]


def greedy_result(genome: npt.NDArray[np.float64], backend: Backend, wall_s: float) -> ArchipelagoResult:
    """The greedy network as the run's result (``optimizer.method = "greedy"``): one scored
    population of one network, no generations."""
    start = IslandState(index=0, generation=0, genomes=genome[None], scores=np.full(1, np.nan), rng_state={})
    islands = backend.score([start])
    return ArchipelagoResult(
        champion=islands[0].genomes[0],
        score=float(islands[0].scores[0]),
        islands=islands,
        first=islands,
        migrations=[],
        generations=0,
        stopped="greedy",
        wall_s=wall_s,
    )


def first_generation_poses(search: Search) -> npt.NDArray[np.float64]:
    """The best network of the first generation, decoded (what the search started from)."""
    first = max(search.result.first, key=lambda i: (float(i.scores[0]), -i.index))
    return search.problem.decode(first.genomes[0])


def threads_for(job: Job) -> int:
    """Threads for work outside the islands: ``optimizer.workers`` or the cores, unless the job
    runs in one process."""
    if job.spec.optimizer.backend == "inprocess":
        return 1
    return job.spec.optimizer.workers or max(os.cpu_count() or 1, 1)


def backend_options(job: Job) -> dict[str, Any]:
    """``make_backend`` options for ``optimizer.workers``: the thread pool's size, or the CPUs
    of a Ray instance started here (none: the backend's own default, every core)."""
    workers, name = job.spec.optimizer.workers, job.spec.optimizer.backend
    if workers is None or name == "inprocess":
        return {}
    return {"threads": workers} if name == "threads" else {"num_cpus": workers}
