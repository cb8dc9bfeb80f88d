"""Fewest photos for a target functional coverage (``network.target_fc``).

1. The lazy greedy adds photos until the target holds (at most ``network.photos``, the cap).
2. The islands optimise a network of that many photos, started from the greedy's (and its
   perturbations, as ``optimizer.init = "greedy"``).
3. Then, while the target holds: the camera whose removal costs the objective least is taken
   out, and the islands re-optimise the smaller network for ``network.target_step_generations``,
   started from it; a network that misses the target then gets one long optimisation
   (``RESCUE_FACTOR`` x ``optimizer.generations``) from where that stopped.  The first network that misses the
   target after both ends the search, and the last one that held it is the result.

Every network the search scores is a point of the functional-coverage-against-photos curve,
beside the greedy's own curve and the standard grid's (``grid_curve``): the photos a surveyor
would otherwise fly for the same target.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from voar.errors import ConfigError
from voar.kernels.evaluator import Evaluator
from voar.kernels.fitness import coverage_metrics
from voar.optimize.archipelago import ArchipelagoResult, ArchipelagoSettings, Progress, run_archipelago
from voar.optimize.greedy import Candidates, greedy
from voar.optimize.island import GASettings
from voar.optimize.problem import Problem

if TYPE_CHECKING:
    from voar.camera import Camera
    from voar.config import GridSpec, NetworkSpec
    from voar.kernels.scene import Scene
    from voar.optimize.backends import Backend
    from voar.site import Site

#: Re-optimisations after a removal run this share of ``optimizer.generations`` unless the job
#: says, and at least MIN_STEP_GENERATIONS.
STEP_SHARE = 0.1
MIN_STEP_GENERATIONS = 50
#: A network that misses the target after its short re-optimisation gets this many times
#: ``optimizer.generations`` more before the search stops.
RESCUE_FACTOR = 2
#: The grid's photo counts scanned for its curve: this many, geometric from GRID_MIN_PHOTOS to
#: GRID_SPAN times the cap, then bisected where the grid first reaches the target.
GRID_SCAN = 24
GRID_MIN_PHOTOS = 4
GRID_SPAN = 8


@dataclass(frozen=True)
class FewestPhotos:
    """The search's result.

    Attributes
    ----------
    result : ArchipelagoResult of the chosen network's optimisation
    problem : Problem with the chosen photo count
    reached : bool, whether the chosen network holds the target
    curve : list of dict
        photos, functional_coverage, score and source ("greedy": the greedy after each photo;
        "optimised": each network the islands returned), in the order they were found.
    steps : int, optimisations run
    """

    result: ArchipelagoResult
    problem: Problem
    reached: bool
    curve: list
    steps: int

    @property
    def photos(self) -> int:
        return self.problem.n_cam


def step_generations(generations: int, given: int | None) -> int:
    return int(given) if given is not None else max(MIN_STEP_GENERATIONS, int(round(STEP_SHARE * generations)))


def functional_coverage(ev: Evaluator, poses: npt.NDArray[np.float64]) -> float:
    return coverage_metrics(ev.state(poses).views, ev.scene)["functional_coverage"]


def cheapest_removal(ev: Evaluator, poses: npt.NDArray[np.float64]) -> int:
    """Index of the camera whose removal lowers the network's score least (the first on ties)."""
    state = ev.state(poses)
    scores = [ev.derive(state, np.delete(poses, j, axis=0)).score for j in range(len(poses))]
    return int(np.argmax(scores))


def fewest_photos(
    scene: Scene,
    problem: Problem,
    site: Site,
    camera: Camera,
    settings: GASettings,
    arch: ArchipelagoSettings,
    new_backend: Callable[[Problem, GASettings, Candidates | None], Backend],
    target_fc: float,
    generations_per_step: int,
    threads: int = 1,
    say: Callable[[str], object] = lambda msg: None,
    progress: Progress | None = None,
) -> FewestPhotos:
    """Search the fewest photos (module docstring); ``new_backend(problem, settings, lattice)``
    makes the islands' backend for each optimisation (its photo count and generations differ;
    the greedy's candidate lattice feeds the local search)."""
    ev = Evaluator(scene)
    found = greedy(scene, problem, site, camera, threads=threads, target_fc=target_fc, say=say)
    curve = [{**row, "source": "greedy"} for row in found.curve]
    genome = found.genomes
    greedy_fc = curve[-1]["functional_coverage"] if curve else 0.0
    if greedy_fc >= target_fc:
        say(f"greedy: {100 * target_fc:.1f} % functional coverage with {len(genome)} photos")
    else:
        say(
            f"greedy: {100 * greedy_fc:.1f} % functional coverage with {len(genome)} photos, short of {100 * target_fc:.1f} %: optimising the cap of {problem.n_cam}"
        )
        rng = np.random.default_rng(arch.seed)
        genome = np.concatenate([genome, problem.random(rng, problem.n_cam - len(genome))])

    def optimise(start: npt.NDArray[np.float64], generations: int) -> tuple[Problem, ArchipelagoResult, float]:
        p = dataclasses.replace(problem, n_cam=len(start))
        s = dataclasses.replace(settings, generations=generations)
        backend = new_backend(p, s, found.lattice)
        try:
            r = run_archipelago(p, s, arch, backend, seed_genomes=[start], perturb_seeds=True, progress=progress)
        finally:
            backend.close()
        fc = functional_coverage(ev, p.decode(r.champion))
        curve.append({"photos": p.n_cam, "score": float(r.score), "functional_coverage": fc, "source": "optimised"})
        say(f"optimised {p.n_cam} photos: {100 * fc:.1f} % functional coverage")
        return p, r, fc

    p, r, fc = optimise(genome, settings.generations)
    steps = 1
    while fc >= target_fc and p.n_cam > 1:
        j = cheapest_removal(ev, p.decode(r.champion))
        p2, r2, fc2 = optimise(np.delete(r.champion, j, axis=0), generations_per_step)
        steps += 1
        if fc2 < target_fc and generations_per_step < settings.generations:
            # A short re-optimisation fell short: a full one, from where it stopped, decides.
            p2, r2, fc2 = optimise(r2.champion, RESCUE_FACTOR * settings.generations)
            steps += 1
        if fc2 < target_fc:
            break
        p, r, fc = p2, r2, fc2
    ev.close()
    return FewestPhotos(result=r, problem=p, reached=fc >= target_fc, curve=curve, steps=steps)


def grid_curve(
    site: Site, camera: Camera, grid_spec: GridSpec, network: NetworkSpec, scene: Scene, target_fc: float, cap: int
) -> tuple[int | None, list[dict[str, Any]]]:
    """(photos, curve): the fewest photos of a standard grid (the job's overlaps, its altitude
    chosen for the count) with ``target_fc`` functional coverage, None if no grid within the
    altitude bounds reaches it; and every grid scanned, as (photos, functional_coverage) rows."""
    from voar.grid import standard_grid

    ev = Evaluator(scene)
    by_photos: dict[int, float] = {}

    def measure(asked: int) -> int | None:
        try:
            plan = standard_grid(
                site, camera, grid_spec.model_copy(update={"photos": int(asked), "altitude_agl_m": None, "gsd_m": None}), network
            )
        except ConfigError:
            return None
        if plan.n not in by_photos:
            by_photos[plan.n] = functional_coverage(ev, plan.poses)
        return plan.n

    for asked in np.unique(np.round(np.geomspace(GRID_MIN_PHOTOS, max(GRID_SPAN * cap, 2 * GRID_MIN_PHOTOS), GRID_SCAN))):
        if measure(int(asked)) is None:
            break
    # Bisect on the photos asked between the last grid short of the target and the first reaching it.
    passing = sorted(n for n, fc in by_photos.items() if fc >= target_fc)
    if passing:
        hi = passing[0]
        lo = max([n for n in by_photos if n < hi], default=GRID_MIN_PHOTOS - 1)
        while hi - lo > 1:
            mid = (lo + hi) // 2
            n = measure(mid)
            if n is None or not lo < n < hi:
                break
            if by_photos[n] >= target_fc:
                hi = n
            else:
                lo = n
    ev.close()
    curve = [{"photos": n, "functional_coverage": by_photos[n]} for n in sorted(by_photos)]
    fewest = min((n for n, fc in by_photos.items() if fc >= target_fc), default=None)
    return fewest, curve


def curve_rows(curve: list[dict[str, Any]], grid: list[dict[str, Any]]) -> dict[str, Any]:
    """The curve as the store's columns (photos, functional_coverage, score, source)."""
    rows = [*curve, *({**g, "score": math.nan, "source": "grid"} for g in grid)]
    return {
        "photos": np.array([r["photos"] for r in rows], np.int64),
        "functional_coverage": np.array([r["functional_coverage"] for r in rows], np.float64),
        "score": np.array([r["score"] for r in rows], np.float64),
        "source": [r["source"] for r in rows],
    }
