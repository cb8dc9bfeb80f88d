"""Large sites planned in tiles: each tile a task, then a seam pass along the tile borders.

A photo sees only what lies within the far limit, so a site much wider than that splits into
square tiles (as OpenDroneMap's split-merge and COLMAP's hierarchical mapper overlap their
submodels).  Each tile is planned alone, as its own task, on its own scene: the samples of its
core and of a halo one far limit wide around it, for cameras bounded to the core.  A tile gets
the share of ``network.photos`` that its core holds of the site's surface weight (largest
remainders, summing exactly to the job's photos), its own greedy seed and its own islands,
with a random stream from ``SeedSequence((seed, 0, tile id))``.

Tiles run in four phases by the colour of their grid cell, ``2 (row % 2) + col % 2``: the
tiles of one phase are never neighbours, run in parallel, and see the cameras of the earlier
phases only, so the network does not depend on how many workers ran them, nor where.

The cameras a tile cannot move enter its scene as the value they leave to gain: each sample's
weight is multiplied by what is left of its credit after those cameras (the reconstruction
objective's ``1 - sample_value(h)``; the counting objectives' ``1 - views / min_views``),
computed once before the search.  The islands then run on the tile's own scene unchanged,
their operators and incremental evaluation untouched, and put no photos where neighbours
already covered the ground.  What this leaves out, the pairs a tile camera would make with a
fixed one, is what the seam pass mends.  Halo samples of a tile still to come count half:
the tile whose core holds them will cover them too.

The seam pass then takes, border by border, the cameras within one far limit of it (as many
as are there, so the photo count holds) and re-optimises them with every other camera fixed,
on the scene within reach of the strip (islands from those cameras and from a greedy network
over what the fixed ones leave); the best network found replaces them only when the exact
score of that scene, every camera within reach counted, rises.  Seams run in eight phases (vertical
borders, then horizontal, each by the parity of row and column), so seams of one phase lie at
least two far limits apart and never see each other's cameras.

Memory holds one tile's visibility at a time per worker, not the site's.  After every phase
the plan so far is checkpointed, so a killed run resumes at the phase it was in.
"""

from __future__ import annotations

import dataclasses
import math
import pickle
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from voar.errors import ConfigError
from voar.fileio import atomic_path
from voar.kernels.evaluator import Evaluator
from voar.kernels.reconstruction import sample_values
from voar.kernels.scene import Scene, build_scene
from voar.optimize.archipelago import CHECKPOINT_VERSION, ArchipelagoSettings, load_checkpoint, run_archipelago
from voar.optimize.backends import InProcessBackend, TaskRunner
from voar.optimize.island import GASettings
from voar.optimize.problem import Problem, X, Y, _snap_to_standable

if TYPE_CHECKING:
    from pathlib import Path

    from voar.camera import Camera
    from voar.config import Job
    from voar.site import Site

#: A tile's default side, in far limits: ten keep every built-in site but jacksboro-srtm whole.
TILE_REACHES = 10.0
#: Tiles narrower than this many far limits would let seams of one phase see each other.
MIN_TILE_REACHES = 4.0
#: Weight of a halo sample whose own tile is still to be planned.
LATER_HALO_WEIGHT = 0.5
#: (x0, y0, x1, y1), local metres.
Box = tuple[float, float, float, float]


@dataclass(frozen=True)
class Tile:
    """One cell of the tile grid: ``core`` its share of the site, cameras bounded to it."""

    id: int
    row: int
    col: int
    core: Box
    phase: int


@dataclass(frozen=True)
class TileGrid:
    """Tiles over the AOI's bounding box, rows from the south, columns from the west."""

    x0: float
    y0: float
    width_m: float
    height_m: float
    rows: int
    cols: int
    reach_m: float

    @property
    def tiles(self) -> list[Tile]:
        out = []
        for r in range(self.rows):
            for c in range(self.cols):
                core = (
                    self.x0 + c * self.width_m,
                    self.y0 + r * self.height_m,
                    self.x0 + (c + 1) * self.width_m,
                    self.y0 + (r + 1) * self.height_m,
                )
                out.append(Tile(id=r * self.cols + c, row=r, col=c, core=core, phase=2 * (r % 2) + c % 2))
        return out

    def cell_of(self, x: npt.ArrayLike, y: npt.ArrayLike) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
        """(row, col) of the tile whose core holds each point (points beyond go to the edge tile)."""
        col = np.clip(np.floor((np.asarray(x, np.float64) - self.x0) / self.width_m), 0, self.cols - 1).astype(np.int64)
        row = np.clip(np.floor((np.asarray(y, np.float64) - self.y0) / self.height_m), 0, self.rows - 1).astype(np.int64)
        return row, col


@dataclass(frozen=True)
class Seam:
    """The cameras within reach of one border between two tiles: ``box`` bounds them."""

    id: int
    vertical: bool
    row: int
    col: int
    box: Box
    phase: int


def tile_side_m(job: Job, far_m: float) -> float:
    """The job's tile side: ``tiles.side_m`` or ``TILE_REACHES`` far limits."""
    side = job.spec.tiles.side_m
    if side is None:
        return TILE_REACHES * far_m
    if side < MIN_TILE_REACHES * far_m:
        raise ConfigError(
            f"tiles.side_m = {side:g} m is under {MIN_TILE_REACHES:g} times the far limit ({far_m:.1f} m), so the seams along its borders "
            f'would overlap: give at least {math.ceil(MIN_TILE_REACHES * far_m)} m, or tiles.mode = "off".'
        )
    return float(side)


def tile_grid(aoi_bounds: Box, side_m: float, reach_m: float) -> TileGrid:
    """The fewest tiles of at most ``side_m`` a side covering the bounds, all of one size, but
    never narrower than ``MIN_TILE_REACHES`` reaches (fewer, larger tiles where they would be)."""
    xmin, ymin, xmax, ymax = aoi_bounds

    def count(length: float) -> int:
        most = max(1, math.floor(length / (MIN_TILE_REACHES * reach_m) + 1e-9))
        return max(1, min(math.ceil(length / side_m - 1e-9), most))

    cols, rows = count(xmax - xmin), count(ymax - ymin)
    return TileGrid(
        x0=xmin, y0=ymin, width_m=(xmax - xmin) / cols, height_m=(ymax - ymin) / rows, rows=rows, cols=cols, reach_m=float(reach_m)
    )


def grid_for(job: Job, site: Site, scene: Scene) -> TileGrid | None:
    """The job's tile grid, or None when the site is planned whole (one tile, or tiles off)."""
    spec = job.spec
    if spec.tiles.mode == "off" or spec.optimizer.method != "ga" or spec.network.target_fc is not None:
        return None
    grid = tile_grid(site.aoi_local.bounds, tile_side_m(job, scene.far_m), scene.far_m)
    return grid if grid.rows * grid.cols > 1 else None


def seams_of(grid: TileGrid) -> list[Seam]:
    """Every border between two tiles, as a strip one reach either side of it."""
    out: list[Seam] = []
    reach = grid.reach_m
    for r in range(grid.rows):
        y0, y1 = grid.y0 + r * grid.height_m, grid.y0 + (r + 1) * grid.height_m
        for c in range(grid.cols - 1):
            xb = grid.x0 + (c + 1) * grid.width_m
            out.append(Seam(len(out), True, r, c, (xb - reach, y0, xb + reach, y1), 2 * (r % 2) + c % 2))
    for r in range(grid.rows - 1):
        yb = grid.y0 + (r + 1) * grid.height_m
        for c in range(grid.cols):
            x0, x1 = grid.x0 + c * grid.width_m, grid.x0 + (c + 1) * grid.width_m
            out.append(Seam(len(out), False, r, c, (x0, yb - reach, x1, yb + reach), 4 + 2 * (r % 2) + c % 2))
    return out


def share_photos(total: int, weights: npt.ArrayLike) -> npt.NDArray[np.int64]:
    """``total`` photos shared out in proportion to ``weights`` by largest remainders (ties to
    the lower index), summing exactly to ``total``; all to the first when no weight is positive."""
    w = np.clip(np.asarray(weights, np.float64), 0.0, None)
    if w.sum() <= 0.0:
        out = np.zeros(w.size, np.int64)
        out[0] = total
        return out
    quota = total * w / w.sum()
    out = np.floor(quota).astype(np.int64)
    left = total - int(out.sum())
    order = np.lexsort((np.arange(w.size), -(quota - out)))
    out[order[:left]] += 1
    return out


@dataclass(frozen=True)
class TileContext:
    """What every tile and seam task reads: plain data, put in Ray's object store once.

    ``weight`` (n_surface,) is each site sample's weight in the site's scene, in site order;
    ``scene_args`` the keywords of ``build_scene`` the job's camera and fitness give.
    """

    site: Any  # voar.site.Site
    camera: Any  # voar.camera.Camera
    problem: Problem
    weight: npt.NDArray[np.float64]
    scene_args: dict
    settings: GASettings
    arch: ArchipelagoSettings
    grid: TileGrid
    init: str
    seam_generations: int


@dataclass(frozen=True)
class TileTask:
    tile: Tile
    photos: int
    fixed: npt.NDArray[np.float64]  # (k, 5) absolute poses of earlier phases' cameras within reach


@dataclass(frozen=True)
class SeamTask:
    seam: Seam
    genome: npt.NDArray[np.float64]  # (m, 5) the seam's cameras, genome form
    fixed: npt.NDArray[np.float64]  # (k, 5) absolute poses of the other cameras within reach


@dataclass(frozen=True)
class TileOutcome:
    genome: npt.NDArray[np.float64]
    seed_genome: npt.NDArray[np.float64]
    record: dict = field(default_factory=dict)


def context_for(job: Job, site: Site, camera: Camera, scene: Scene, problem: Problem, grid: TileGrid) -> TileContext:
    """The tasks' shared inputs for the job (its scene's weights, its problem, its GA)."""
    spec = job.spec
    n_surface = scene.n_surface if scene.n_surface >= 0 else scene.n
    weight = np.empty(n_surface)
    weight[scene.order[:n_surface]] = scene.weight[:n_surface]
    fit = spec.fitness
    scene_args = {
        "near_m": spec.camera.near_m,
        "far_m": spec.camera.far_m,
        "max_incidence_deg": fit.max_incidence_deg,
        "sectors": fit.sectors,
        "min_views": fit.min_views,
        "views_cap": fit.views_cap,
        "objective": fit.objective,
        "occlusion": fit.occlusion == "los",
        "march_step": fit.march_step,
        "min_parallax_deg": fit.min_parallax_deg,
        "surface": site.surface,
    }
    settings = GASettings.from_spec(spec.optimizer)
    seam_generations = spec.tiles.seam_generations if spec.tiles.seam_generations is not None else settings.generations
    return TileContext(
        site=site,
        camera=camera,
        problem=dataclasses.replace(problem, flight=None),
        weight=weight,
        scene_args=scene_args,
        settings=settings,
        arch=ArchipelagoSettings.from_spec(spec.optimizer),
        grid=grid,
        init=spec.optimizer.init,
        seam_generations=int(seam_generations),
    )


def _in_box(xy: npt.NDArray[np.float64], box: Box) -> npt.NDArray[np.bool_]:
    return (xy[:, 0] >= box[0]) & (xy[:, 0] <= box[2]) & (xy[:, 1] >= box[1]) & (xy[:, 1] <= box[3])


def _grown(box: Box, by: float) -> Box:
    return (box[0] - by, box[1] - by, box[2] + by, box[3] + by)


@dataclass(frozen=True)
class _Samples:
    xyz: np.ndarray
    normal: np.ndarray
    area_m2: np.ndarray


def local_scene(ctx: TileContext, box: Box, factor: npt.NDArray[np.float64] | None = None) -> tuple[Scene, npt.NDArray[np.int64]]:
    """(scene of the site samples within ``box``, their site indices); each sample weighs its
    weight in the site's scene times ``factor`` (one per selected sample, in site order)."""
    s = ctx.site.samples
    idx = np.flatnonzero(_in_box(s.xyz, box))
    scene = build_scene(_Samples(s.xyz[idx], s.normal[idx], s.area_m2[idx]), ctx.site.terrain, ctx.camera, **ctx.scene_args)
    w = ctx.weight[idx] if factor is None else ctx.weight[idx] * factor
    # The site's weights, not the box's own normalisation: tiles and seams score in one unit.
    return dataclasses.replace(scene, weight=np.ascontiguousarray(w[scene.order])), idx


def left_to_gain(scene: Scene, fixed: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """(n,) in scene order: the share of each sample's credit that the ``fixed`` cameras leave."""
    if fixed.shape[0] == 0 or scene.n == 0:
        return np.ones(scene.n)
    ev = Evaluator(scene)
    try:
        state = ev.state(fixed)
        if state.pairs is not None:
            got = sample_values(state.pairs.pair_q)
        else:
            got = np.minimum(state.raw_views / max(scene.min_views, 1), 1.0)
    finally:
        ev.close()
    return np.clip(1.0 - got, 0.0, 1.0)


def within_reach(poses: npt.NDArray[np.float64], box: Box, reach_m: float) -> npt.NDArray[np.bool_]:
    """Cameras that can see anything in ``box``: those within one far limit of it."""
    return _in_box(poses[:, :2], _grown(box, reach_m))


def bounded(problem: Problem, box: Box, n_cam: int, outer: tuple[bool, bool, bool, bool]) -> Problem:
    """The job's problem with cameras in ``box`` (or, on a side of the site, ``outer``, out to
    the job's own bounds) and ``n_cam`` of them."""
    lower, upper = problem.lower.copy(), problem.upper.copy()
    west, south, east, north = outer
    lower[X] = problem.lower[X] if west else max(box[0], problem.lower[X])
    lower[Y] = problem.lower[Y] if south else max(box[1], problem.lower[Y])
    upper[X] = problem.upper[X] if east else min(box[2], problem.upper[X])
    upper[Y] = problem.upper[Y] if north else min(box[3], problem.upper[Y])
    snap_row, snap_col = _snap_to_standable(problem.terrain, lower, upper)
    return dataclasses.replace(problem, n_cam=int(n_cam), lower=lower, upper=upper, snap_row=snap_row, snap_col=snap_col)


def _outer(grid: TileGrid, row0: int, col0: int, row1: int, col1: int) -> tuple[bool, bool, bool, bool]:
    return (col0 == 0, row0 == 0, col1 == grid.cols - 1, row1 == grid.rows - 1)


def _seed(ctx: TileContext, kind: int, index: int) -> int:
    """A task's archipelago seed, from the run's seed and the task's kind and id alone."""
    return int(np.random.SeedSequence((ctx.arch.seed, kind, index)).generate_state(1, np.uint32)[0])


def plan_tile(ctx: TileContext, task: TileTask) -> TileOutcome:
    """One tile's network: greedy seed and islands on the tile's scene (a task's body)."""
    t0 = time.perf_counter()
    tile, grid = task.tile, ctx.grid
    s = ctx.site.samples
    box = _grown(tile.core, grid.reach_m)
    idx = np.flatnonzero(_in_box(s.xyz, box))
    row, col = grid.cell_of(s.xyz[idx, 0], s.xyz[idx, 1])
    owner_phase = 2 * (row % 2) + col % 2
    own = (row == tile.row) & (col == tile.col)
    factor = np.where(own | (owner_phase < tile.phase), 1.0, LATER_HALO_WEIGHT)
    scene, idx = local_scene(ctx, box, factor)
    left = left_to_gain(scene, task.fixed)
    scene = dataclasses.replace(scene, weight=np.ascontiguousarray(scene.weight * left))
    problem = bounded(ctx.problem, tile.core, task.photos, _outer(grid, tile.row, tile.col, tile.row, tile.col))
    t_scene = time.perf_counter() - t0
    seed = _seed(ctx, 0, tile.id)
    rng = np.random.default_rng(seed)
    lattice = None
    genome = problem.random(rng)
    t = time.perf_counter()
    if ctx.init != "random":
        genome, lattice = greedy_start(ctx, scene, problem, rng)
    t_greedy = time.perf_counter() - t
    t = time.perf_counter()
    backend = InProcessBackend(scene, problem, ctx.settings, lattice)
    try:
        result = run_archipelago(
            problem,
            ctx.settings,
            dataclasses.replace(ctx.arch, seed=seed),
            backend,
            seed_genomes=[genome],
            perturb_seeds=lattice is not None,
        )
    finally:
        backend.close()
    t_search = time.perf_counter() - t
    x0, y0, x1, y1 = tile.core
    record = {
        "tile": tile.id,
        "row": tile.row,
        "col": tile.col,
        "phase": tile.phase,
        "x0": x0,
        "y0": y0,
        "x1": x1,
        "y1": y1,
        "photos": int(task.photos),
        "samples": int(idx.size),
        "core_samples": int(own.sum()),
        "fixed": int(task.fixed.shape[0]),
        "score": float(result.score),
        "evaluations": int(sum(i.evaluations for i in result.islands)),
        "generations": int(result.generations),
        "scene_s": t_scene,
        "greedy_s": t_greedy,
        "search_s": t_search,
        "wall_s": time.perf_counter() - t0,
    }
    return TileOutcome(genome=result.champion, seed_genome=genome, record=record)


def greedy_start(ctx: TileContext, scene: Scene, problem: Problem, rng: np.random.Generator) -> tuple[npt.NDArray[np.float64], Any]:
    """(genome, lattice): the greedy network of a task's scene, one thread (the task is the
    unit of parallelism), trimmed to ``problem.n_cam`` or padded with random cameras."""
    from voar.optimize.greedy import greedy

    found = greedy(scene, problem, ctx.site, ctx.camera, threads=1)
    genome = found.genomes[: problem.n_cam]
    if genome.shape[0] < problem.n_cam:
        genome = np.concatenate([genome, problem.random(rng, problem.n_cam - genome.shape[0])])
    return genome, found.lattice


def plan_seam(ctx: TileContext, task: SeamTask) -> TileOutcome:
    """One seam's cameras re-optimised with every other camera fixed (a task's body).

    The islands start from the seam's cameras and from a greedy network over what the fixed
    cameras leave; every network of their final populations, and the greedy's, is then
    scored exactly (fixed cameras included) on the scene within reach of the strip, and the
    best replaces the seam's cameras if it scores above them."""
    t0 = time.perf_counter()
    seam, grid, reach = task.seam, ctx.grid, ctx.grid.reach_m
    exact, idx = local_scene(ctx, _grown(seam.box, reach))
    ev = Evaluator(exact)
    try:

        def exact_score(genome: npt.NDArray[np.float64]) -> float:
            return float(ev.state(np.concatenate([task.fixed, ctx.problem.decode(genome)])).score)

        before = exact_score(task.genome)
        scene = dataclasses.replace(exact, weight=np.ascontiguousarray(exact.weight * left_to_gain(exact, task.fixed)))
        if seam.vertical:
            outer = _outer(grid, seam.row, seam.col, seam.row, seam.col + 1)
            outer = (False, outer[1], False, outer[3])
        else:
            outer = _outer(grid, seam.row, seam.col, seam.row + 1, seam.col)
            outer = (outer[0], False, outer[2], False)
        problem = bounded(ctx.problem, seam.box, task.genome.shape[0], outer)
        seed = _seed(ctx, 1, seam.id)
        rng = np.random.default_rng(seed)
        starts = [problem.clip(task.genome)]
        lattice = None
        if ctx.init != "random":
            fill, lattice = greedy_start(ctx, scene, problem, rng)
            starts.append(fill)
        settings = dataclasses.replace(ctx.settings, generations=ctx.seam_generations)
        backend = InProcessBackend(scene, problem, settings, lattice)
        try:
            result = run_archipelago(
                problem, settings, dataclasses.replace(ctx.arch, seed=seed), backend, seed_genomes=starts, perturb_seeds=True
            )
        finally:
            backend.close()
        candidates = [g for island in result.islands for g in island.genomes] + starts[1:]
        scores = [exact_score(g) for g in candidates]
        best = int(np.argmax(scores))
        after = scores[best]
    finally:
        ev.close()
    accepted = after > before
    x0, y0, x1, y1 = seam.box
    record = {
        "seam": seam.id,
        "vertical": seam.vertical,
        "row": seam.row,
        "col": seam.col,
        "phase": seam.phase,
        "x0": x0,
        "y0": y0,
        "x1": x1,
        "y1": y1,
        "photos": int(task.genome.shape[0]),
        "samples": int(idx.size),
        "fixed": int(task.fixed.shape[0]),
        "before": before,
        "after": after,
        "accepted": bool(accepted),
        "evaluations": int(sum(i.evaluations for i in result.islands)) + len(candidates) + 1,
        "wall_s": time.perf_counter() - t0,
    }
    return TileOutcome(genome=candidates[best] if accepted else task.genome, seed_genome=task.genome, record=record)


@dataclass(frozen=True)
class TiledPlan:
    """The union of the tiles' networks after the seam pass, and how it was made.

    genome : (network.photos, 5) in the job's problem's encoding, tiles in id order
    seed_genome : (network.photos, 5) the tiles' greedy seeds, in the same order
    tiles, seams : one record per tile and per seam (bounds, photos, samples, phase, timings)
    """

    genome: npt.NDArray[np.float64]
    seed_genome: npt.NDArray[np.float64]
    grid: TileGrid
    tiles: list[dict]
    seams: list[dict]
    wall_s: float


def plan_tiled(
    ctx: TileContext,
    photos: int,
    runner: TaskRunner,
    say: Any = None,
    checkpoint: Path | None = None,
    fingerprint: str = "",
    resume: bool = False,
) -> TiledPlan:
    """Plan every tile, phase by phase, then every seam, phase by phase, on ``runner``.

    With ``checkpoint``, what is done is written there atomically after every phase, and
    ``resume`` continues from it (the phases left give what they would have: each task is a
    pure function of the phases before)."""
    t0 = time.perf_counter()
    say = say or (lambda msg: None)
    grid, problem, reach = ctx.grid, ctx.problem, ctx.grid.reach_m
    tiles = grid.tiles
    s = ctx.site.samples
    row, col = grid.cell_of(s.xyz[:, 0], s.xyz[:, 1])
    core_weight = np.bincount(row * grid.cols + col, weights=np.clip(ctx.weight, 0.0, None), minlength=len(tiles))
    budget = share_photos(photos, core_weight)
    state: dict[str, Any] = {
        "genomes": {},
        "seeds": {},
        "records": {},
        "tile_phases": 0,
        "genome": None,
        "seam_records": [],
        "seam_phases": 0,
    }
    if resume:
        assert checkpoint is not None, "resume needs the checkpoint to resume from"
        state = _load_state(checkpoint, fingerprint)
        say(f"tiles: resuming after {state['tile_phases']} of 4 tile phases and {state['seam_phases']} of 8 seam phases")
    genomes, seeds, records = state["genomes"], state["seeds"], state["records"]
    seams = seams_of(grid) if ctx.seam_generations > 0 else []
    phases = 4 + (8 if seams else 0)

    def report(done: int) -> None:
        # The marker ``voar jobs`` and ``voar logs`` read (``voar.progress``), once per phase.
        say(
            f"voar-progress: {done}/{phases} phases, {len(records)} of {len(tiles)} tiles and {len(state['seam_records'])} of "
            f"{len(seams)} seams planned, {time.perf_counter() - t0:.0f} s elapsed"
        )

    for phase in range(state["tile_phases"], 4):
        placed = np.concatenate([genomes[k] for k in sorted(genomes)]) if genomes else np.zeros((0, 5))
        poses = problem.decode(placed) if placed.shape[0] else placed
        tasks = [
            TileTask(tile=t, photos=int(budget[t.id]), fixed=poses[within_reach(poses, _grown(t.core, reach), reach)])
            for t in tiles
            if t.phase == phase and budget[t.id] > 0
        ]
        if tasks:
            say(f"tiles, phase {phase + 1} of 4: {len(tasks)} tiles, {sum(t.photos for t in tasks)} photos")
            for task, outcome in zip(tasks, runner.map(plan_tile, ctx, tasks)):
                genomes[task.tile.id], seeds[task.tile.id], records[task.tile.id] = outcome.genome, outcome.seed_genome, outcome.record
        state["tile_phases"] = phase + 1
        _save_state(checkpoint, fingerprint, state)
        report(phase + 1)
    order = sorted(genomes)
    seed_genome = np.concatenate([seeds[k] for k in order])
    genome = state["genome"] if state["genome"] is not None else np.concatenate([genomes[k] for k in order])
    seam_records = state["seam_records"]
    for phase in range(state["seam_phases"], 8 if seams else 0):
        poses = problem.decode(genome)
        seam_tasks: list[SeamTask] = []
        members = []
        for seam in (m for m in seams if m.phase == phase):
            inside = _seam_members(grid, seam, genome)
            if not inside.any():
                continue
            near = within_reach(poses, _grown(seam.box, reach), reach) & ~inside
            seam_tasks.append(SeamTask(seam=seam, genome=genome[inside], fixed=poses[near]))
            members.append(inside)
        if seam_tasks:
            say(f"seams, phase {phase + 1} of 8: {len(seam_tasks)} seams, {sum(t.genome.shape[0] for t in seam_tasks)} photos")
            genome = genome.copy()
            for inside, outcome in zip(members, runner.map(plan_seam, ctx, seam_tasks)):
                genome[inside] = outcome.genome
                seam_records.append(outcome.record)
        state.update(genome=genome, seam_phases=phase + 1)
        _save_state(checkpoint, fingerprint, state)
        report(4 + phase + 1)
    return TiledPlan(
        genome=genome,
        seed_genome=seed_genome,
        grid=grid,
        tiles=[records[k] for k in order],
        seams=seam_records,
        wall_s=time.perf_counter() - t0,
    )


def _save_state(path: Path | None, fingerprint: str, state: dict[str, Any]) -> None:
    """The tiled plan so far, in the archipelago's checkpoint format (its ``tiles`` entry)."""
    if path is None:
        return
    data = {"version": CHECKPOINT_VERSION, "fingerprint": fingerprint, "tiles": state}
    with atomic_path(path) as tmp:
        tmp.write_bytes(pickle.dumps(data, protocol=pickle.HIGHEST_PROTOCOL))


def _load_state(path: Path, fingerprint: str) -> dict[str, Any]:
    data = load_checkpoint(path, fingerprint)
    if "tiles" not in data:
        raise ConfigError(
            f"Checkpoint '{path}' holds islands, not tiles: resume with the same job file and --set options, or start afresh."
        )
    return data["tiles"]


def _seam_members(grid: TileGrid, seam: Seam, genome: npt.NDArray[np.float64]) -> npt.NDArray[np.bool_]:
    """Cameras within reach of the seam's border and in the row (or column) of its two tiles."""
    row, col = grid.cell_of(genome[:, X], genome[:, Y])
    x0, y0, x1, y1 = seam.box
    if seam.vertical:
        return (row == seam.row) & (genome[:, X] >= x0) & (genome[:, X] <= x1)
    return (col == seam.col) & (genome[:, Y] >= y0) & (genome[:, Y] <= y1)
