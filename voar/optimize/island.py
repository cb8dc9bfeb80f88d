"""One GA island: a population evolved by the thesis' generational loop.

An island is only a way of running the algorithm on a population: ``IslandState`` is plain,
picklable data (populations, scores, random-generator state, generation, history) that moves
between the driver and wherever the island runs; ``IslandRunner`` holds the heavy, reusable
part (the scene's evaluator and its camera cache) and evolves a state by some generations.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from types import SimpleNamespace
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from voar.config import section_values
from voar.kernels.evaluator import Evaluator, NetworkState
from voar.kernels.fitness import OBJECTIVE_COVERAGE, OBJECTIVE_RECONSTRUCTION, SCORE_SCALE, coverage_metrics
from voar.optimize.breed import breed_children, schedule_span, step_scale
from voar.optimize.generation import PopulationCounts
from voar.optimize.greedy import candidate_inverse, view_gains
from voar.optimize.operators import CROSSOVERS, keep_distinct, nonuniform_mutation, redraw_repeats, survivors, tournament
from voar.optimize.problem import AGL, PITCH, YAW, Problem, X, Y

if TYPE_CHECKING:
    from voar.config import OptimizerSpec
    from voar.kernels.scene import Scene
    from voar.kernels.visibility import CameraViews
    from voar.optimize.greedy import Candidates

#: A crossover of ``voar.optimize.operators``: (rng, mother, father, problem) -> (child, changed slots).
Crossover = Callable[[np.random.Generator, np.ndarray, np.ndarray, Problem], tuple[np.ndarray, np.ndarray]]
#: A parent of ``IslandRunner.evolve``: (genome key, state, poses).
Parent = tuple[bytes, NetworkState, npt.NDArray[np.float64]]
#: A child to score: (mother's state, its poses, the changed slots).
Bred = tuple[NetworkState, npt.NDArray[np.float64], npt.NDArray[np.intp]]


@dataclass(frozen=True)
class GASettings:
    """The GA's parameters (plain data, from ``[optimizer]``)."""

    population: int = 20
    generations: int = 4000
    schedule_generations: int = 0
    tournament: int = 4
    p_crossover: float = 0.9
    p_mutation: float = 0.3
    mutation_b: float = 0.2
    mutation_cameras: int = 1
    crossover: str = "exchange"
    exchange_radius_m: float = 0.0
    local_search: float = 0.0
    local_search_proposals: int = 8
    island_variety: str = "none"

    @classmethod
    def from_spec(cls, spec: OptimizerSpec) -> GASettings:
        values = section_values(cls, spec)
        # Unset only outside a job (a job sets it to the camera's reach): the thesis' line.
        values["exchange_radius_m"] = values["exchange_radius_m"] or 0.0
        return cls(**values)

    def for_island(self, index: int) -> GASettings:
        """The settings island ``index`` evolves with: the job's own, or with
        ``island_variety = "rates"`` one of ``VARIETY`` in turn (island 0 keeps the job's)."""
        if self.island_variety == "none":
            return self
        b_factor, cameras_add, p_factor, local = VARIETY[index % len(VARIETY)]
        return replace(
            self,
            mutation_b=self.mutation_b * b_factor,
            mutation_cameras=self.mutation_cameras + cameras_add,
            p_mutation=min(1.0, self.p_mutation * p_factor),
            local_search=min(1.0, self.local_search + local),
        )


#: Per-island changes of ``island_variety = "rates"``: (factor on mutation_b, cameras added to
#: mutation_cameras, factor on p_mutation, share added to local_search).  The job's settings;
#: an explorer whose mutation steps stay large (b / 4) and move two cameras more often; an
#: exploiter whose steps narrow early (4 b), mutating less and searching locally more.
VARIETY = ((1.0, 0, 1.0, 0.0), (0.25, 1, 1.5, 0.0), (4.0, 0, 0.5, 0.2))


@dataclass(frozen=True)
class IslandState:
    """Everything needed to continue an island exactly where it stopped.

    Attributes
    ----------
    index : int
    generation : int
        Generations completed.
    genomes : (mu, n_cam, 5) float64
        Population, best first.
    scores : (mu,) float64
    rng_state : dict
        ``bit_generator.state`` of the island's generator.
    history : tuple of dict
        One row per completed generation (see ``IslandRunner.evolve``).
    evaluations : int
        Networks evaluated so far.
    """

    index: int
    generation: int
    genomes: np.ndarray
    scores: np.ndarray
    rng_state: dict
    history: tuple = field(default_factory=tuple)
    evaluations: int = 0

    @property
    def best(self) -> tuple[np.ndarray, float]:
        return self.genomes[0], float(self.scores[0])


#: Cameras drawn at random for a local-search move, of which the weakest is moved.
LOCAL_SEARCH_CANDIDATES = 3
#: Short samples drawn for a local-search move; lattice candidates seeing them are proposed.
LATTICE_SAMPLES = 4

#: Share of a seed network's cameras drawn again at random in each of its perturbations, and
#: at most PERTURB_MAX of them: a child differs from its mother in about as many cameras as
#: their population differs in, and a child costs what its changed cameras see.
PERTURB_SHARE = 0.1
PERTURB_MAX = 8


def _history_row(
    index: int,
    generation: int,
    scores: npt.NDArray[np.float64],
    best_views: npt.NDArray[np.int32],
    scene: Scene,
    evaluations: int,
    wall_s: float,
) -> dict[str, Any]:
    return {
        "island": index,
        "generation": generation,
        "best": float(scores[0]),
        "mean": float(scores.mean()),
        "best_functional_coverage": coverage_metrics(best_views, scene)["functional_coverage"],
        "evaluations": evaluations,
        "wall_s": wall_s,
    }


def new_island(
    index: int,
    seed_sequence: np.random.SeedSequence,
    problem: Problem,
    settings: GASettings,
    seed_genomes: Sequence[npt.NDArray[np.float64]] | None = None,
    perturb: bool = False,
) -> IslandState:
    """A fresh island, unscored: random population, optionally starting with given genomes;
    with ``perturb``, the rest of the population are perturbations of the first seed (each
    with ``PERTURB_SHARE`` of its cameras, at least one and at most ``PERTURB_MAX``, drawn again), so the island starts
    around it rather than among random networks."""
    rng = np.random.Generator(np.random.PCG64(seed_sequence))
    genomes = np.stack([problem.random(rng) for _ in range(settings.population)])
    if seed_genomes is not None:
        for i, g in enumerate(seed_genomes[: settings.population]):
            genomes[i] = g
        if perturb and len(seed_genomes):
            n_cam = genomes.shape[1]
            k = min(max(1, int(round(PERTURB_SHARE * n_cam))), PERTURB_MAX)
            for i in range(len(seed_genomes), settings.population):
                genomes[i] = seed_genomes[0]
                which = rng.choice(n_cam, size=k, replace=False)
                genomes[i, which] = problem.random(rng, k)
    genomes = np.stack([redraw_repeats(rng, g, problem) for g in genomes])
    return IslandState(
        index=index,
        generation=0,
        genomes=genomes,
        scores=np.full(settings.population, np.nan),
        rng_state=dict(rng.bit_generator.state),
    )


class IslandRunner:
    """Evolves island states on one scene; reused across epochs so its camera cache stays warm."""

    def __init__(self, scene: Scene, problem: Problem, settings: GASettings, lattice: Candidates | None = None) -> None:
        self.scene = scene
        self.problem = problem
        self.settings = settings
        #: The greedy's candidate lattice (``voar.optimize.greedy.Candidates``), for the
        #: local-search move's proposals; None: poses aimed at short samples instead.
        self.lattice = lattice
        self._inverse: tuple[npt.NDArray[np.int64], npt.NDArray[np.int32]] | None = None
        self.evaluator = Evaluator(scene)
        self._counts: PopulationCounts | None = None
        self._states: dict[bytes, tuple[Any, np.ndarray]] = {}

    def _network(self, genome: npt.NDArray[np.float64]) -> Parent:
        """(key, state, poses) of a genome: from the last generation if known, else evaluated."""
        key = genome.tobytes()
        known = self._states.get(key)
        if known is not None:
            return (key, *known)
        poses = self.problem.decode(genome)
        return key, self.evaluator.state(poses), poses

    def evolve(self, island: IslandState, generations: int, threads: int = 1) -> IslandState:
        """Run ``generations`` more generations of the thesis GA on ``island``.

        Each generation breeds ``population`` children (tournament selection, crossover with
        probability p_c, mutation with probability p_m of ``mutation_cameras`` cameras), scores
        them incrementally from their mother's state, and keeps the best ``population`` of
        parents and children.  History rows: island, generation, best, mean, best functional
        coverage, evaluations, wall time.  The children are bred first, in one random stream,
        and then scored, on ``threads`` threads: the result does not depend on the count.
        """
        if self.counts_in_rows():
            return self._evolve_rows(island, generations, threads)
        s, problem = self.settings, self.problem
        rng = np.random.Generator(np.random.PCG64())
        rng.bit_generator.state = island.rng_state
        genomes = island.genomes
        parents = [self._network(g) for g in genomes]
        scores = np.array([p[1].score for p in parents]) - self._flight([p[2] for p in parents])
        evaluations = island.evaluations + sum(1 for g in genomes if g.tobytes() not in self._states)
        history = list(island.history)
        crossover = CROSSOVERS[s.crossover]
        # The exchange crossover's generations are bred in one compiled call; the thesis' blend
        # crossover (an assignment per child) stays in Python.
        compiled = s.crossover == "exchange"
        wall_before = history[-1]["wall_s"] if history else 0.0
        t0 = time.perf_counter()
        generation = island.generation
        for _ in range(generations):
            generation += 1
            if compiled:
                children, stacked, changed, mothers, _ = breed_children(
                    rng, genomes, np.stack([p[2] for p in parents]), scores, problem, s, generation
                )
                child_poses = list(stacked)
                bred = [(parents[m][1], child_poses[c], np.flatnonzero(changed[c])) for c, m in enumerate(mothers)]
            else:
                children, child_poses, bred = self._breed_python(rng, genomes, scores, parents, generation, crossover)
            child_states = self._derive(bred, threads)
            evaluations += s.population
            pool_genomes = np.concatenate([genomes, children])
            pool_states = [p[1] for p in parents] + child_states
            pool_poses = [p[2] for p in parents] + child_poses
            pool_scores = np.concatenate([scores, np.array([st.score for st in child_states]) - self._flight(child_poses)])
            keep = survivors(pool_scores, s.population)
            genomes = pool_genomes[keep]
            scores = pool_scores[keep]
            parents = [(genomes[i].tobytes(), pool_states[j], pool_poses[j]) for i, j in enumerate(keep)]
            if s.local_search > 0.0 and rng.random() < s.local_search:
                better = self._local_search(rng, genomes[0], parents[0][1], parents[0][2], generation)
                evaluations += s.local_search_proposals
                if better is not None:
                    genomes[0], state, poses = better
                    scores[0] = state.score - self._flight([poses])[0]
                    parents[0] = (genomes[0].tobytes(), state, poses)
            history.append(
                _history_row(
                    island.index, generation, scores, parents[0][1].views, self.scene, evaluations, wall_before + time.perf_counter() - t0
                )
            )
        self._states = {key: (state, poses) for key, state, poses in parents}
        return replace(
            island,
            generation=generation,
            genomes=genomes,
            scores=scores,
            rng_state=rng.bit_generator.state,
            history=tuple(history),
            evaluations=evaluations,
        )

    def counts_in_rows(self) -> bool:
        """Whether generations run on ``PopulationCounts``: the compiled breeding under a
        count-based objective (the reconstruction objective's pair sums stay in ``Evaluator``)."""
        return self.settings.crossover == "exchange" and self.scene.objective != OBJECTIVE_RECONSTRUCTION

    def _evolve_rows(self, island: IslandState, generations: int, threads: int) -> IslandState:
        """``evolve`` with the population's counts in rows and each generation's children
        scored in compiled calls (``voar.optimize.generation``): the same children, scores
        and survivors, with the GIL held only between the calls."""
        s, problem = self.settings, self.problem
        rng = np.random.Generator(np.random.PCG64())
        rng.bit_generator.state = island.rng_state
        if self._counts is None:
            self._counts = PopulationCounts(self.evaluator, problem.n_cam, s.population)
        counts = self._counts
        genomes = island.genomes
        evaluations = island.evaluations + counts.set_parents(genomes, self._network_views)
        self._states = {}
        scores = counts.scores() - self._flight(counts.parent_poses())
        history = list(island.history)
        wall_before = history[-1]["wall_s"] if history else 0.0
        pool_threads = self.evaluator._threads(threads) if threads > 1 else None
        t0 = time.perf_counter()
        generation = island.generation
        for _ in range(generations):
            generation += 1
            children, child_poses, changed, mothers, child_ids = breed_children(
                rng, genomes, counts.parent_poses(), scores, problem, s, generation, counts.parent_ids()
            )
            child_fixed, child_full = counts.score(child_poses, changed, mothers, child_ids, pool_threads, threads)
            evaluations += s.population
            pool_scores = np.concatenate([scores, child_fixed / SCORE_SCALE - self._flight(child_poses)])
            keep = survivors(pool_scores, s.population)
            counts.advance(keep, child_poses, changed, mothers, child_ids, child_fixed, child_full)
            genomes = np.concatenate([genomes, children])[keep]
            scores = pool_scores[keep]
            if s.local_search > 0.0 and rng.random() < s.local_search:
                better = self._local_search_rows(rng, counts, genomes[0], generation, pool_threads, threads)
                evaluations += s.local_search_proposals
                if better is not None:
                    genomes[0] = better
                    scores[0] = counts.scores()[0] - self._flight(counts.parent_poses()[:1])[0]
            history.append(
                _history_row(
                    island.index,
                    generation,
                    scores,
                    counts.effective_views(0),
                    self.scene,
                    evaluations,
                    wall_before + time.perf_counter() - t0,
                )
            )
        counts.remember(genomes)
        return replace(
            island,
            generation=generation,
            genomes=genomes,
            scores=scores,
            rng_state=rng.bit_generator.state,
            history=tuple(history),
            evaluations=evaluations,
        )

    def _network_views(self, genome: npt.NDArray[np.float64]) -> tuple[NetworkState, npt.NDArray[np.float64], list[CameraViews], bool]:
        """(state, poses, cameras' visibility, whether it was evaluated) of a genome: from the
        last generation if known."""
        fresh = genome.tobytes() not in self._states
        _, state, poses = self._network(genome)
        return state, poses, self.evaluator.cameras(np.asarray(poses, dtype=np.float64)), fresh

    def _breed_python(
        self,
        rng: np.random.Generator,
        genomes: npt.NDArray[np.float64],
        scores: npt.NDArray[np.float64],
        parents: Sequence[Parent],
        generation: int,
        crossover: Crossover,
    ) -> tuple[npt.NDArray[np.float64], list[npt.NDArray[np.float64]], list[Bred]]:
        """(children, their poses, [(mother's state, poses, changed slots)]) of one generation,
        from the operators of ``voar.optimize.operators`` one child at a time."""
        s, problem = self.settings, self.problem
        children = np.empty_like(genomes)
        child_poses = []
        bred = []
        for c in range(s.population):
            mother = tournament(rng, scores, s.tournament)
            child = genomes[mother]
            changed = np.zeros(0, np.intp)
            if rng.random() < s.p_crossover:
                father = tournament(rng, scores, s.tournament)
                child, changed = crossover(rng, genomes[mother], genomes[father], problem)
            if rng.random() < s.p_mutation:
                child, mutated = nonuniform_mutation(rng, child, problem, generation, schedule_span(s), s.mutation_b, s.mutation_cameras)
                changed = np.union1d(changed, mutated)
            if changed.size:
                child, changed = keep_distinct(child, genomes[mother], problem)
            children[c] = child
            # Only the changed cameras are decoded and re-evaluated; the rest is the mother's.
            poses = parents[mother][2].copy()
            if changed.size:
                poses[changed] = problem.decode(child[changed])
            bred.append((parents[mother][1], poses, changed))
            child_poses.append(poses)
        return children, child_poses, bred

    def _derive(self, bred: Sequence[Bred], threads: int) -> list[NetworkState]:
        """States of the children (mother's state, poses, changed slots), in order."""
        if threads <= 1:
            return [self.evaluator.derive(*child) for child in bred]
        return list(self.evaluator._threads(threads).map(lambda child: self.evaluator.derive(*child), bred))

    def _local_search(
        self,
        rng: np.random.Generator,
        genome: npt.NDArray[np.float64],
        state: NetworkState,
        poses: npt.NDArray[np.float64],
        generation: int,
    ) -> tuple[npt.NDArray[np.float64], NetworkState, npt.NDArray[np.float64]] | None:
        """(genome, state, poses) of the best network with one camera replaced by the best of
        ``local_search_proposals`` proposals, or None if none scores higher.

        The camera is the weakest (its removal costs least) of ``LOCAL_SEARCH_CANDIDATES``
        drawn at random.  Half the proposals go where photos are missing: the lattice's
        candidates (the greedy's, when the islands have them) that add most coverage to the
        network without that camera, among those seeing a few samples short of ``min_views``;
        without a lattice, poses aimed at such samples (``_aimed``).  The rest are
        perturbations of the camera (steps as the mutation's at this generation, at least a
        tenth of each gene's range): the first kind moves a redundant photo to where one is
        missing, which no small step can do; the second polishes.
        """
        c, without = self._weakest(rng, state, poses)
        best = None
        best_score = state.score - self._flight([poses])[0]
        for gene in self._proposals(rng, genome, c, without, state.views, generation):
            child = genome.copy()
            child[c] = gene
            trial = poses.copy()
            trial[c] = self.problem.decode(child[c][None])[0]
            st = self.evaluator.derive(state, trial, np.array([c]))
            score = st.score - self._flight([trial])[0]
            if score > best_score:
                best, best_score = (child, st, trial), score
        return best

    def _local_search_rows(
        self,
        rng: np.random.Generator,
        counts: PopulationCounts,
        genome: npt.NDArray[np.float64],
        generation: int,
        pool_threads: ThreadPoolExecutor | None,
        threads: int,
    ) -> npt.NDArray[np.float64] | None:
        """``_local_search`` on parent 0 of ``counts``, its proposals scored in one compiled
        call: the new genome (parent 0 replaced in ``counts``), or None."""
        n = genome.shape[0]
        drawn = rng.choice(n, size=min(LOCAL_SEARCH_CANDIDATES, n), replace=False)
        c, without = counts.weakest(drawn)
        proposals = self._proposals(rng, genome, c, without, counts.effective_views(0), generation)
        trials = np.stack([self.problem.decode(gene[None])[0] for gene in proposals])
        penalty = self._flight if self.problem.flight is not None else None
        best = counts.best_replacement(c, trials, pool_threads, threads, penalty)
        if best is None:
            return None
        child = genome.copy()
        child[c] = proposals[best]
        return child

    def _proposals(
        self,
        rng: np.random.Generator,
        genome: npt.NDArray[np.float64],
        c: int,
        without: NetworkState | SimpleNamespace,
        best_views: npt.NDArray[np.int32],
        generation: int,
    ) -> list[npt.NDArray[np.float64]]:
        """Genes to put in slot ``c`` (``_local_search``): lattice candidates for the network
        ``without`` it, or poses aimed at samples ``best_views`` leaves short; perturbations."""
        s, problem = self.settings, self.problem
        targeted = s.local_search_proposals // 2
        if self.lattice is not None:
            proposals = self._lattice_proposals(rng, without, targeted)
        else:
            short = self._short_samples(best_views)
            proposals = [self._aimed(rng, short[rng.integers(short.size)]) for _ in range(targeted)] if short.size else []
        span = problem.upper - problem.lower
        shrink = max(step_scale(s, generation), 0.1)
        while len(proposals) < s.local_search_proposals:
            step = rng.normal(0.0, 0.25, 5) * span * shrink
            proposals.append(problem.clip((genome[c] + np.where(problem.free, step, 0.0))[None])[0])
        # A proposal repeating another camera's pose (a lattice candidate the network holds)
        # becomes the camera itself, which never scores higher: the draws stay as they were.
        others = np.delete(problem.decode(genome), c, axis=0)
        repeats = [bool(np.all(problem.decode(g[None])[0] == others, axis=1).any()) for g in proposals]
        return [genome[c].copy() if r else g for g, r in zip(proposals, repeats)]

    def _weakest(self, rng: np.random.Generator, state: NetworkState, poses: npt.NDArray[np.float64]) -> tuple[int, NetworkState]:
        """(camera, state without it): of a few cameras drawn at random, the one whose
        removal lowers the score least."""
        n = poses.shape[0]
        drawn = rng.choice(n, size=min(LOCAL_SEARCH_CANDIDATES, n), replace=False)
        without = [self.evaluator.derive(state, np.delete(poses, j, axis=0)) if n > 1 else self.evaluator.state(poses[:0]) for j in drawn]
        best = int(np.argmax([w.score for w in without]))
        return int(drawn[best]), without[best]

    def _lattice_proposals(
        self, rng: np.random.Generator, without: NetworkState | SimpleNamespace, k: int
    ) -> list[npt.NDArray[np.float64]]:
        """Genes of the ``k`` lattice candidates adding most coverage to ``without``, among
        those that see one of ``LATTICE_SAMPLES`` samples it leaves short, drawn at random."""
        short = self._short_samples(without.views)
        if not short.size or k == 0:
            return []
        lattice, (inv_ptr, inv_cand) = self.lattice, self._lattice_inverse()
        assert lattice is not None  # ``_proposals`` asks only when there is one
        picks = short[rng.integers(short.size, size=LATTICE_SAMPLES)]
        ks = np.unique(np.concatenate([inv_cand[inv_ptr[i] : inv_ptr[i + 1]] for i in picks])).astype(np.int64)
        if not ks.size:
            return []
        gain, cover, near = np.empty(ks.size), np.empty(ks.size), np.empty(ks.size, np.int8)
        scene = self.scene
        view_gains(
            ks,
            lattice.indptr,
            lattice.index,
            lattice.sector,
            without.views,
            without.sector_counts,
            without.occupied,
            scene.weight,
            scene.min_views,
            scene.views_cap,
            OBJECTIVE_COVERAGE,
            scene.sectors,
            lattice.poses,
            np.zeros((0, 3)),
            0.0,
            gain,
            cover,
            near,
        )
        return [lattice.genomes[t].copy() for t in ks[np.argsort(-cover, kind="stable")[:k]]]

    def _lattice_inverse(self) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int32]]:
        if self._inverse is None:
            assert self.lattice is not None
            self._inverse = candidate_inverse(self.lattice, self.scene.n)
        return self._inverse

    def _short_samples(self, views: npt.NDArray[np.int32]) -> npt.NDArray[np.intp]:
        """Scene indices of the rewarded samples with fewer than ``min_views`` (effective) views."""
        scene = self.scene
        return np.flatnonzero((views < scene.min_views) & (scene.weight > 0))

    def _aimed(self, rng: np.random.Generator, sample: int) -> npt.NDArray[np.float64]:
        """A camera gene looking at scene sample ``sample``: from along its normal (tilted at
        random, for a free gimbal) at a random distance within reach, or for a fixed pitch from
        above it at a random height, the sample within the central half of the footprint."""
        scene, problem = self.scene, self.problem
        p, normal = scene.xyz[sample], scene.normal[sample]
        lo, hi = problem.lower, problem.upper
        gene = problem.random(rng, 1)[0]
        if not problem.free[PITCH]:
            agl = rng.uniform(lo[AGL], hi[AGL])
            reach = 0.5 * agl * min(scene.tan_half_h, scene.tan_half_v)
            angle, radius = rng.uniform(0.0, 2.0 * np.pi), reach * np.sqrt(rng.random())
            gene[[X, Y, AGL]] = p[0] + radius * np.cos(angle), p[1] + radius * np.sin(angle), agl
        else:
            direction = normal + rng.normal(0.0, 0.4, 3)
            direction[2] = max(direction[2], 0.05)
            direction /= np.linalg.norm(direction)
            distance = rng.uniform(0.3, 0.8) * scene.far_m
            cam = p + distance * direction
            look = p - cam
            ground = float(problem.terrain.height_at(np.array([cam[0]]), np.array([cam[1]]))[0])
            gene[[X, Y, AGL]] = cam[0], cam[1], cam[2] - ground
            gene[YAW] = np.degrees(np.arctan2(look[0], look[1]))
            gene[PITCH] = np.degrees(np.arctan2(look[2], np.hypot(look[0], look[1])))
        return problem.clip(gene[None])[0]

    def _flight(self, poses: Sequence[npt.NDArray[np.float64]] | npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """What each network of ``poses`` loses to its estimated flight (``Problem.flight``)."""
        if self.problem.flight is None:
            return np.zeros(len(poses))
        return self.problem.flight.penalty(np.stack([np.asarray(p, np.float64) for p in poses]))

    def score(self, island: IslandState) -> IslandState:
        """Score an unscored population (generation 0) without evolving it.

        Its networks are scored from the first one's state (a seeded population is the seed's
        perturbations: few cameras differ), which gives the same scores as evaluating each
        afresh (``Evaluator.derive``)."""
        known: list[Parent] = []
        for g in island.genomes:
            key = g.tobytes()
            if key in self._states or not known:
                known.append(self._network(g))
                continue
            poses = self.problem.decode(g)
            known.append((key, self.evaluator.derive(known[0][1], poses), poses))
        scores = np.array([k[1].score for k in known]) - self._flight([k[2] for k in known])
        order = survivors(scores, len(scores))
        self._states = {known[i][0]: (known[i][1], known[i][2]) for i in order}
        states = [k[1] for k in known]
        return replace(island, genomes=island.genomes[order], scores=scores[order], evaluations=island.evaluations + len(states))

    def close(self) -> None:
        self.evaluator.close()
