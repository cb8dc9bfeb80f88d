"""The archipelago: K islands evolving apart, exchanging their best networks every M generations.

The driver runs epochs: every island evolves M generations on the backend, then migration
happens here, between epochs, in island order.  Each island's random stream comes from
``SeedSequence(seed).spawn(K)`` and lives in its state, so the same spec and seed give the same
champion on any backend; a stall or a wall-time budget is checked only at epoch boundaries
(the wall-time budget, by nature, makes the stopping point depend on the machine).  After every
epoch the island states are written atomically to a checkpoint so a killed run can resume.
"""

from __future__ import annotations

import hashlib
import pickle
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from voar.config import section_values
from voar.errors import ConfigError
from voar.fileio import atomic_path
from voar.optimize.island import GASettings, IslandState, new_island
from voar.optimize.operators import survivors
from voar.optimize.problem import Problem

if TYPE_CHECKING:
    from voar.config import OptimizerSpec
    from voar.optimize.backends import Backend

#: ``progress(done, total, islands, elapsed_s)``, called after every epoch.
Progress = Callable[[int, int, list[IslandState], float], object]

CHECKPOINT_VERSION = 1


@dataclass(frozen=True)
class ArchipelagoSettings:
    islands: int = 2
    topology: str = "ring"
    migration_interval: int = 50
    migrants: int = 1
    seed: int = 1
    stall_generations: int = 0
    stall_tolerance: float = 0.0
    time_budget_s: float = 0.0

    @classmethod
    def from_spec(cls, spec: OptimizerSpec) -> ArchipelagoSettings:
        return cls(**section_values(cls, spec))


@dataclass(frozen=True)
class ArchipelagoResult:
    """The champion and how the run got there.

    Attributes
    ----------
    champion : (n_cam, 5) genome of the best network found (highest score; lowest island on ties)
    score : float
    islands : list of IslandState, final
    first : list of IslandState, the scored initial populations (for first-vs-last plots)
    migrations : list of int, generations after which migration happened
    generations : int, generations completed per island
    stopped : str, why the run ended ("generations", "stall", "time budget")
    wall_s : float
    """

    champion: np.ndarray
    score: float
    islands: list
    first: list
    migrations: list
    generations: int
    stopped: str
    wall_s: float
    history: list = field(default_factory=list)


def neighbours(index: int, k: int, topology: str) -> list[int]:
    """Islands that receive ``index``'s migrants."""
    if k == 1:
        return []
    if topology == "ring":
        return [(index + 1) % k]
    return [j for j in range(k) if j != index]


def migrate(islands: list[IslandState], topology: str, migrants: int) -> list[IslandState]:
    """Each island's best ``migrants`` go to its neighbours, which keep the best of old and new."""
    if migrants <= 0 or len(islands) < 2:
        return islands
    k = len(islands)
    incoming: dict[int, list[tuple[np.ndarray, np.ndarray]]] = {i: [] for i in range(k)}
    for src in islands:
        for dst in neighbours(src.index, k, topology):
            incoming[dst].append((src.genomes[:migrants], src.scores[:migrants]))
    out = []
    for island in islands:
        if not incoming[island.index]:
            out.append(island)
            continue
        genomes = np.concatenate([island.genomes] + [g for g, _ in incoming[island.index]])
        scores = np.concatenate([island.scores] + [s for _, s in incoming[island.index]])
        keep = survivors(scores, island.genomes.shape[0])
        out.append(replace(island, genomes=genomes[keep], scores=scores[keep]))
    return out


def stalled(marks: Sequence[tuple[int, float]], window: int, tolerance: float) -> bool:
    """Whether the best score gained no more than ``tolerance`` of itself over the last
    ``window`` generations: ``marks`` are (generation, best score) at each epoch boundary, the
    newest last; the window starts at the newest boundary at least ``window`` before it.
    ``window`` 0 never stalls."""
    if window <= 0:
        return False
    generation, best = marks[-1]
    before = [score for g, score in marks if g <= generation - window]
    if not before:
        return False
    return best - before[-1] <= tolerance * abs(before[-1])


def spec_fingerprint(*parts: object) -> str:
    """A short hash of what determines the run, to refuse resuming a different job."""
    return hashlib.sha256(pickle.dumps(parts)).hexdigest()[:16]


def save_checkpoint(
    path: Path,
    fingerprint: str,
    islands: Sequence[IslandState],
    first: Sequence[IslandState],
    migrations: Sequence[int],
    stopped: str | None = None,
    marks: Sequence[tuple[int, float]] = (),
) -> None:
    """``marks``: the stall rule's (generation, best score) at each epoch boundary so far, so a
    resumed run stops where an uninterrupted one does."""
    data = {
        "version": CHECKPOINT_VERSION,
        "fingerprint": fingerprint,
        "islands": islands,
        "first": first,
        "migrations": migrations,
        "stopped": stopped,
        "marks": list(marks),
    }
    with atomic_path(path) as tmp:
        tmp.write_bytes(pickle.dumps(data, protocol=pickle.HIGHEST_PROTOCOL))


def load_checkpoint(path: Path, fingerprint: str) -> dict[str, Any]:
    try:
        data = pickle.loads(Path(path).read_bytes())
    except FileNotFoundError:
        raise ConfigError(f"No checkpoint at '{path}': give the run directory of a run that was started with voar plan.") from None
    except (pickle.UnpicklingError, EOFError, AttributeError) as exc:
        raise ConfigError(f"Checkpoint '{path}' is unreadable ({exc}): start the run again without --resume.") from exc
    if data.get("version") != CHECKPOINT_VERSION or data.get("fingerprint") != fingerprint:
        raise ConfigError(
            f"Checkpoint '{path}' belongs to a different job, seed or VOAR version: resume with the same job file and --set options, or start afresh."
        )
    return data


def run_archipelago(
    problem: Problem,
    settings: GASettings,
    arch: ArchipelagoSettings,
    backend: Backend,
    *,
    seed_genomes: Sequence[npt.NDArray[np.float64]] | None = None,
    perturb_seeds: bool = False,
    checkpoint: Path | None = None,
    fingerprint: str = "",
    resume: bool = False,
    progress: Progress | None = None,
) -> ArchipelagoResult:
    """Evolve the archipelago to the end; ``progress(done, total, islands, elapsed_s)`` per epoch.

    ``seed_genomes`` start every island's population; with ``perturb_seeds`` the rest of each
    population are perturbations of the first seed (``island.new_island``)."""
    t0 = time.perf_counter()
    marks: list[tuple[int, float]]
    if resume:
        assert checkpoint is not None, "resume needs the checkpoint to resume from"
        data = load_checkpoint(checkpoint, fingerprint)
        islands, first, migrations = data["islands"], data["first"], data["migrations"]
        marks = list(data.get("marks") or [])
    else:
        streams = np.random.SeedSequence(arch.seed).spawn(arch.islands)
        islands = [new_island(i, streams[i], problem, settings, seed_genomes, perturb=perturb_seeds) for i in range(arch.islands)]
        islands = backend.score(islands)
        first = islands
        migrations = []
        marks = []
        if checkpoint is not None:
            save_checkpoint(checkpoint, fingerprint, islands, first, migrations)
    total = settings.generations
    stopped = "generations"
    # (generation, best score) at every epoch boundary: the stall rule reads only these, so
    # where a run stops does not depend on the backend or the worker count.
    if not marks or marks[-1][0] != islands[0].generation:
        marks.append((islands[0].generation, max(float(i.scores[0]) for i in islands)))
    if progress:
        progress(islands[0].generation, total, islands, time.perf_counter() - t0)
    while islands[0].generation < total:
        n = min(arch.migration_interval, total - islands[0].generation)
        islands = backend.evolve(islands, n)
        generation = islands[0].generation
        if generation < total:
            islands = migrate(islands, arch.topology, arch.migrants)
            migrations.append(generation)
        marks.append((generation, max(float(i.scores[0]) for i in islands)))
        if checkpoint is not None:
            save_checkpoint(checkpoint, fingerprint, islands, first, migrations, marks=marks)
        if progress:
            progress(generation, total, islands, time.perf_counter() - t0)
        if generation < total and stalled(marks, arch.stall_generations, arch.stall_tolerance):
            stopped = "stall"
            break
        if arch.time_budget_s and time.perf_counter() - t0 >= arch.time_budget_s and generation < total:
            stopped = "time budget"
            break
    champion_island = max(islands, key=lambda i: (float(i.scores[0]), -i.index))
    history = [row for island in islands for row in island.history]
    return ArchipelagoResult(
        champion=champion_island.genomes[0].copy(),
        score=float(champion_island.scores[0]),
        islands=islands,
        first=first,
        migrations=migrations,
        generations=islands[0].generation,
        stopped=stopped,
        wall_s=time.perf_counter() - t0,
        history=history,
    )
