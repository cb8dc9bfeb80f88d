"""Where islands run: in this process, in threads, or as Ray actors; and where tiles run.

Every backend has the same small surface: ``score(islands)`` and ``evolve(islands, n)`` return
new island states, ``close()`` frees what it holds.  Island states are plain data, so which
backend ran them does not change the result: the same job and seed give the same champion.

Tiles (``voar.optimize.tiles``) are tasks rather than islands: ``TaskRunner.map(fn, shared,
items)`` returns ``[fn(shared, item) for item in items]``, in this process, on threads, or as
Ray tasks that Ray runs again when their worker dies.

This is the only module of the optimiser that imports Ray, and only inside ``RayBackend``,
``RayTasks`` and ``_ray_connected``.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import TYPE_CHECKING, Any, TypeVar

from voar.errors import BackendUnavailable, IslandFailed
from voar.optimize.island import GASettings, IslandRunner, IslandState
from voar.optimize.problem import Problem

if TYPE_CHECKING:
    from voar.kernels.scene import Scene
    from voar.optimize.greedy import Candidates

log = logging.getLogger(__name__)


class InProcessBackend:
    """Islands one after another in this process (no start-up cost; the test default)."""

    name = "inprocess"

    def __init__(self, scene: Scene, problem: Problem, settings: GASettings, lattice: Candidates | None = None) -> None:
        self.scene, self.problem, self.settings, self.lattice = scene, problem, settings, lattice
        self._runners: dict[int, IslandRunner] = {}

    def _runner(self, index: int) -> IslandRunner:
        if index not in self._runners:
            self._runners[index] = IslandRunner(self.scene, self.problem, self.settings.for_island(index), self.lattice)
        return self._runners[index]

    def _call(self, island: IslandState, method: str, *args: Any) -> IslandState:
        # An island's own error propagates unchanged, with its traceback: it is a bug, not input.
        return getattr(self._runner(island.index), method)(island, *args)

    def set_lattice(self, lattice: Candidates | None) -> None:
        """Give islands built from now on the greedy's candidate lattice (``IslandRunner``)."""
        self.lattice = lattice

    def score(self, islands: Sequence[IslandState]) -> list[IslandState]:
        return [self._call(i, "score") for i in islands]

    def evolve(self, islands: Sequence[IslandState], generations: int) -> list[IslandState]:
        return [self._call(i, "evolve", generations) for i in islands]

    def close(self) -> None:
        for runner in self._runners.values():
            runner.close()
        self._runners.clear()


class ThreadBackend(InProcessBackend):
    """One thread per island; the numba kernels release the GIL, so islands use all cores.
    Fewer islands than cores: each island scores its children on its share of the cores."""

    name = "threads"

    def __init__(
        self, scene: Scene, problem: Problem, settings: GASettings, lattice: Candidates | None = None, threads: int | None = None
    ) -> None:
        super().__init__(scene, problem, settings, lattice)
        self.threads = threads or os.cpu_count() or 1
        self._pool = ThreadPoolExecutor(max_workers=self.threads, thread_name_prefix="voar-island")

    def _map(self, islands: Sequence[IslandState], method: str, *args: Any) -> list[IslandState]:
        futures = [self._pool.submit(self._call, i, method, *args) for i in islands]
        return [f.result() for f in futures]

    def score(self, islands: Sequence[IslandState]) -> list[IslandState]:
        return self._map(islands, "score")

    def evolve(self, islands: Sequence[IslandState], generations: int) -> list[IslandState]:
        return self._map(islands, "evolve", generations, max(1, self.threads // max(len(islands), 1)))

    def close(self) -> None:
        self._pool.shutdown()
        super().close()


class _IslandActor:
    """Ray actor body: one island runner per actor, built once, its camera cache kept warm."""

    def __init__(self, scene: Scene, problem: Problem, settings: GASettings, lattice: Candidates | None = None) -> None:
        self.runner = IslandRunner(scene, problem, settings, lattice)

    def score(self, island: IslandState) -> IslandState:
        return self.runner.score(island)

    def evolve(self, island: IslandState, generations: int) -> IslandState:
        return self.runner.evolve(island, generations)

    def pid(self) -> int:
        """The worker process holding this island (to watch it, or to kill it in a test)."""
        return os.getpid()


class RayBackend:
    """One Ray actor per island; scene arrays put in the object store once; one ``ray.get`` per epoch.

    Connects to ``address`` or ``RAY_ADDRESS`` when set, else starts a local Ray instance on
    127.0.0.1 (unless Ray is already initialised in this process).

    An island whose actor dies (its worker process killed, its node lost) is rebuilt: a fresh
    actor runs that island's epoch again from the state the driver sent it, which is the last
    epoch checkpoint.  An epoch is a pure function of that state, so the champion is the one an
    uninterrupted run finds; only the ``evaluations`` count grows by the parents the new actor
    scores again.  After ``max_restarts`` deaths of one island in one epoch it is `IslandFailed`.
    When the cluster has fewer CPUs than islands, each actor asks for a share of a CPU, so that
    every island can start instead of waiting for CPUs that do not exist.
    """

    name = "ray"

    def __init__(
        self,
        scene: Scene,
        problem: Problem,
        settings: GASettings,
        lattice: Candidates | None = None,
        address: str | None = None,
        num_cpus: int | None = None,
        max_restarts: int = 3,
    ) -> None:
        ray, self._started = _ray_connected(address, num_cpus)
        self._ray = ray
        self._scene_ref = ray.put(scene)
        self._problem_ref = ray.put(problem)
        self._lattice_ref = ray.put(lattice)
        self._settings = settings
        self.max_restarts = max_restarts
        self.restarts = 0
        self._actor_cls = ray.remote(_IslandActor)
        self._actors: dict[int, Any] = {}  # Ray actor handles
        self._cpus: float | None = None

    def _actor(self, index: int, n_islands: int) -> Any:
        if index not in self._actors:
            if self._cpus is None:
                total = float(self._ray.cluster_resources().get("CPU", 1.0))
                self._cpus = 1.0 if n_islands <= total else total / n_islands
            self._actors[index] = self._actor_cls.options(num_cpus=self._cpus).remote(
                self._scene_ref, self._problem_ref, self._settings.for_island(index), self._lattice_ref
            )
        return self._actors[index]

    def _submit(self, island: IslandState, n_islands: int, method: str, args: tuple[Any, ...]) -> Any:
        return getattr(self._actor(island.index, n_islands), method).remote(island, *args)

    def _gather(self, islands: Sequence[IslandState], method: str, *args: Any) -> list[IslandState]:
        refs = [self._submit(i, len(islands), method, args) for i in islands]
        try:
            return self._ray.get(refs)
        except self._ray.exceptions.RayActorError:
            pass  # an island's actor died: the islands are collected one by one below
        except self._ray.exceptions.RayError as exc:
            raise IslandFailed(f"A Ray island failed: {exc}") from exc
        return [self._recover(island, ref, len(islands), method, args) for island, ref in zip(islands, refs)]

    def _recover(self, island: IslandState, ref: Any, n_islands: int, method: str, args: tuple[Any, ...]) -> IslandState:
        """The island's result; each time its actor has died, a fresh actor redoes the epoch."""
        ray = self._ray
        for attempt in range(1, self.max_restarts + 2):
            try:
                return ray.get(ref)
            except ray.exceptions.RayActorError as exc:
                if attempt > self.max_restarts:
                    raise IslandFailed(
                        f"Island {island.index}'s Ray actor died {attempt} times in one epoch ({exc}): check the workers' logs for why they are killed (memory?)."
                    ) from exc
                log.warning(
                    "island %d: its Ray actor died (%s); restarting it from the epoch's checkpoint at generation %d (attempt %d of %d)",
                    island.index,
                    type(exc).__name__,
                    island.generation,
                    attempt,
                    self.max_restarts,
                )
                ray.kill(self._actors.pop(island.index), no_restart=True)
                self.restarts += 1
                ref = self._submit(island, n_islands, method, args)
            except ray.exceptions.RayError as exc:
                raise IslandFailed(f"A Ray island failed: {exc}") from exc
        raise AssertionError("unreachable")

    def set_lattice(self, lattice: Candidates | None) -> None:
        """Give actors built from now on the greedy's candidate lattice (``IslandRunner``)."""
        self._lattice_ref = self._ray.put(lattice)

    def score(self, islands: Sequence[IslandState]) -> list[IslandState]:
        return self._gather(islands, "score")

    def evolve(self, islands: Sequence[IslandState], generations: int) -> list[IslandState]:
        return self._gather(islands, "evolve", generations)

    def pids(self) -> dict[int, int]:
        """Worker process id of each island's actor (those created so far)."""
        return dict(zip(self._actors, self._ray.get([a.pid.remote() for a in self._actors.values()])))

    def close(self) -> None:
        for actor in self._actors.values():
            self._ray.kill(actor)
        self._actors.clear()
        if self._started:
            self._ray.shutdown()


#: An island backend: threads and the in-process one share a class, Ray's is apart.
Backend = InProcessBackend | RayBackend

BACKENDS: dict[str, type[Backend]] = {"inprocess": InProcessBackend, "threads": ThreadBackend, "ray": RayBackend}


def make_backend(
    name: str, scene: Scene, problem: Problem, settings: GASettings, lattice: Candidates | None = None, **options: Any
) -> Backend:
    """The backend named by ``optimizer.backend``; ``lattice``, the greedy's candidates, feeds
    the local-search move (``IslandRunner``)."""
    return BACKENDS[name](scene, problem, settings, lattice, **options)


def _ray_connected(address: str | None = None, num_cpus: int | None = None) -> tuple[Any, bool]:
    """(the ray module, whether this call started it): connects to ``address`` or ``RAY_ADDRESS``
    when set, else starts a local instance on 127.0.0.1, unless Ray already runs here."""
    if not (address or os.environ.get("RAY_ADDRESS")):
        # A Ray started here is this machine's alone: keep it on loopback (Ray 2.61 resolves
        # 127.0.0.1 to the outward interface otherwise).  Read when Ray is first imported.
        os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
    try:
        import ray
    except ImportError as exc:
        raise BackendUnavailable("optimizer.backend = \"ray\" needs Ray: pip install 'ray[default]', or use the threads backend.") from exc
    if ray.is_initialized():
        return ray, False
    address = address or os.environ.get("RAY_ADDRESS")
    try:
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=num_cpus, include_dashboard=False, _node_ip_address="127.0.0.1", log_to_driver=False)
    except Exception as exc:  # Ray raises ConnectionError, RuntimeError, ValueError ... here
        raise BackendUnavailable(f"Ray could not start or connect ({exc}): check RAY_ADDRESS or use the threads backend.") from exc
    return ray, True


S = TypeVar("S")
T = TypeVar("T")
R = TypeVar("R")


class InProcessTasks:
    """Tasks one after another in this process (the test default)."""

    name = "inprocess"

    def map(self, fn: Callable[[S, T], R], shared: S, items: Sequence[T]) -> list[R]:
        """``[fn(shared, item) for item in items]``."""
        return [fn(shared, item) for item in items]

    def close(self) -> None:
        """Nothing to free."""


class ThreadTasks(InProcessTasks):
    """Tasks on a pool of threads; the numba kernels release the GIL, so tiles use all cores."""

    name = "threads"

    def __init__(self, workers: int = 0) -> None:
        self.workers = workers or os.cpu_count() or 1
        self._pool = ThreadPoolExecutor(max_workers=self.workers, thread_name_prefix="voar-tile")

    def map(self, fn: Callable[[S, T], R], shared: S, items: Sequence[T]) -> list[R]:
        futures = [self._pool.submit(fn, shared, item) for item in items]
        return [f.result() for f in futures]

    def close(self) -> None:
        self._pool.shutdown()


def _task(fn: Callable[[S, T], R], shared: S, item: T) -> R:
    """A Ray task's body: a plain function, so Ray pickles ``fn`` by reference."""
    return fn(shared, item)


class RayTasks:
    """Tasks as Ray tasks, ``shared`` put in the object store once per ``map``.

    A task whose worker process dies (killed, out of memory, its node lost) is run again by
    Ray, up to ``max_retries`` times, from the same inputs: a tile is a pure function of them,
    so a retried tile gives the network an undisturbed one does.  Exceptions the task itself
    raises are bugs or bad input and are not retried.  ``workers`` caps the tasks running at
    once (0: as many as the cluster's CPUs allow).
    """

    name = "ray"

    def __init__(self, workers: int = 0, max_retries: int = 3, address: str | None = None, num_cpus: int | None = None) -> None:
        self._ray, self._started = _ray_connected(address, num_cpus)
        self.workers = workers
        self.max_retries = max_retries
        self._remote = self._ray.remote(max_retries=max_retries, retry_exceptions=False)(_task)

    def map(self, fn: Callable[[S, T], R], shared: S, items: Sequence[T]) -> list[R]:
        ray = self._ray
        shared_ref = ray.put(shared)
        limit = self.workers or len(items) or 1
        refs: list[Any] = []
        out: list[R] = []
        try:
            for item in items:
                if len(refs) - len(out) >= limit:
                    out.append(ray.get(refs[len(out)]))
                refs.append(self._remote.remote(fn, shared_ref, item))
            out.extend(ray.get(refs[len(out) :]))
        except ray.exceptions.WorkerCrashedError as exc:
            raise IslandFailed(
                f"A tile's Ray worker died {self.max_retries + 1} times ({exc}): check the workers' logs for why they are killed (memory?), or raise tiles.max_retries."
            ) from exc
        except ray.exceptions.RayTaskError as exc:
            raise exc.as_instanceof_cause() from None
        except ray.exceptions.RayError as exc:
            raise IslandFailed(f"A Ray tile task failed: {exc}") from exc
        return out

    def close(self) -> None:
        if self._started:
            self._ray.shutdown()


#: Where tiles run: the pure-Python runner and the thread one share a class, Ray's is apart.
TaskRunner = InProcessTasks | RayTasks


def make_tasks(name: str, workers: int = 0, max_retries: int = 3, **options: Any) -> TaskRunner:
    """The task runner matching ``optimizer.backend``."""
    if name == "ray":
        return RayTasks(workers, max_retries, **options)
    if name == "threads":
        return ThreadTasks(workers)
    return InProcessTasks()
