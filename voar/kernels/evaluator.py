"""Evaluating camera networks fast: an exact per-camera visibility cache and incremental updates.

A camera's visibility depends only on its own pose, so the sets are cached by the pose's exact
bytes.  A network's state is its per-sample view counts and azimuth-sector counts; a child
that shares most cameras with a parent starts from the parent's state and only the changed
cameras are removed and added.  The score is then summed over all samples in scene order, so
it is the same number whichever way the state was reached.

Whole populations are evaluated in one call; with ``threads > 1`` candidates run in a thread
pool (the kernels release the GIL).  Results do not depend on the thread count.
"""

from __future__ import annotations

import dataclasses
import threading
from collections import Counter, OrderedDict
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import TYPE_CHECKING, Any, cast

import numpy as np
import numpy.typing as npt

from voar.kernels.fitness import (
    OBJECTIVE_RECONSTRUCTION,
    SCORE_SCALE,
    add_views,
    apply_changes,
    copy_state,
    coverage_metrics,
    delta_score,
    score_fixed,
)
from voar.kernels.pages import PAGE_SHIFT, PagePool
from voar.kernels.parallax import any_close, close_pairs, redundant_views, slot_changes_close
from voar.kernels.reconstruction import PARALLAX, PairState, ScoreParts, camera_sky, pair_delta, score_of, score_parts
from voar.kernels.visibility import CameraViews, camera_axes, camera_views

if TYPE_CHECKING:
    from voar.kernels.scene import Scene

#: A network's count arrays: views (n,) int32, sector_counts (n, sectors) int16, occupied (n,) int8.
Counts = tuple[npt.NDArray[np.int32], npt.NDArray[np.int16], npt.NDArray[np.int8]]
#: ``apply_changes``' camera arguments: index, sector, ptr and signs.
Changes = tuple[npt.NDArray[np.int32], npt.NDArray[np.int8], npt.NDArray[np.int64], npt.NDArray[np.int64]]


class NetworkState:
    """Per-sample counts of one camera network, and its score.

    Attributes
    ----------
    keys : tuple of bytes
        Exact pose bytes of each camera, in the network's order.
    views : (n,) int32
        Effective views of each scene sample: cameras seeing it, less those that add no
        parallax to another (``voar.kernels.parallax``; the count-based objectives only).
    raw_views : (n,) int32
        Cameras seeing each scene sample.
    sector_counts : (n, sectors) int16
        Cameras per azimuth sector around each sample.
    occupied : (n,) int8
        Non-empty sectors around each sample.
    redundant : (n,) int32 or None
        ``raw_views - views`` (None where every view counts).
    score : float
        The scene's objective (``fitness``, or ``reconstruction``).
    fixed : int or None
        The count-based objectives' score times ``SCORE_SCALE``, exact (None for the other).
    pairs : PairState or None
        The reconstruction objective's pair sums and partner counts (None for the others).

    A state derived under a count-based objective holds only its score and the changes from
    the state it came from; its counts are built the first time they are read (most children
    of a generation are scored and dropped without that).
    """

    __slots__ = ("keys", "score", "fixed", "parts", "redundant", "_pairs", "_counts", "_base", "_changes", "_views", "_apply")

    def __init__(
        self,
        keys: tuple[bytes, ...],
        views: npt.NDArray[np.int32],
        sector_counts: npt.NDArray[np.int16],
        occupied: npt.NDArray[np.int8],
        score: float,
        pairs: PairState | None = None,
        fixed: int | None = None,
        redundant: npt.NDArray[np.int32] | None = None,
    ) -> None:
        self.keys, self.score, self.fixed, self.redundant = keys, score, fixed, redundant
        self._pairs = pairs
        #: The reconstruction objective's score in integers (``reconstruction.score_parts``).
        self.parts: ScoreParts | None = None
        self._counts: Counts | None = (views, sector_counts, occupied)
        self._base: NetworkState | None = None
        self._changes: Changes | None = None
        self._views: npt.NDArray[np.int32] | None = None
        self._apply: Callable[[], tuple[Counts, PairState]] | None = None

    @classmethod
    def derived(cls, keys: tuple[bytes, ...], fixed: int, base: NetworkState, changes: Changes) -> NetworkState:
        """The state of ``base`` changed by ``changes`` (``apply_changes``' camera arguments)."""
        state = cls.__new__(cls)
        state.keys, state.fixed, state.score, state._pairs, state.parts = keys, fixed, fixed / SCORE_SCALE, None, None
        state.redundant = base.redundant
        state._counts, state._base, state._changes, state._views, state._apply = None, base, changes, None, None
        return state

    @classmethod
    def derived_pairs(
        cls, keys: tuple[bytes, ...], parts: ScoreParts, score: float, apply: Callable[[], tuple[Counts, PairState]]
    ) -> NetworkState:
        """A reconstruction-objective state known by its score; ``apply()`` builds its tables
        (its parent's, changed) the first time they are read."""
        state = cls.__new__(cls)
        state.keys, state.fixed, state.score, state.parts, state.redundant = keys, None, score, parts, None
        state._pairs, state._counts, state._base, state._changes, state._views = None, None, None, None, None
        state._apply = apply
        return state

    @property
    def pairs(self) -> PairState | None:
        if self._apply is not None:
            self._built()
        return self._pairs

    def _built(self) -> Counts:
        counts = self._counts
        if counts is None and self._apply is not None:
            with _BUILD_LOCK:
                if self._apply is not None:
                    self._counts, self._pairs = self._apply()
                    self._apply = None
            assert self._counts is not None
            return self._counts
        if counts is None:
            base, changes = self._base, self._changes
            if base is None:  # another thread built them meanwhile
                assert self._counts is not None
                return self._counts
            counts = apply_changes(base.raw_views, base.sector_counts, base.occupied, *cast(Changes, changes))
            self._counts = counts
            self._base = self._changes = None
        return counts

    @property
    def views(self) -> np.ndarray:
        if self.redundant is None:
            return self._built()[0]
        if self._views is None:
            self._views = self._built()[0] - self.redundant
        return self._views

    @property
    def raw_views(self) -> np.ndarray:
        return self._built()[0]

    @property
    def sector_counts(self) -> np.ndarray:
        return self._built()[1]

    @property
    def occupied(self) -> np.ndarray:
        return self._built()[2]


#: Tables built from a parent's are built one at a time: threads scoring children of one
#: mother would otherwise build her tables twice.
_BUILD_LOCK = threading.RLock()


def _multiset_diff(old: list, new: list) -> tuple[dict, dict]:
    """(removed, added): counts of keys in ``old`` but not ``new`` and the other way round."""
    count: dict = {}
    for k in old:
        count[k] = count.get(k, 0) + 1
    for k in new:
        count[k] = count.get(k, 0) - 1
    removed = {k: c for k, c in count.items() if c > 0}
    added = {k: -c for k, c in count.items() if c < 0}
    return removed, added


def _concatenated(cams: list) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(index, sector, ptr): the cameras' samples end to end, camera k's at ptr[k]:ptr[k + 1]."""
    if len(cams) == 1:  # a child's usual change: one camera removed and one added is two
        return cams[0].index, cams[0].sector, np.array([0, cams[0].n], np.int64)
    if len(cams) == 2:
        a, b = cams
        return np.concatenate((a.index, b.index)), np.concatenate((a.sector, b.sector)), np.array([0, a.n, a.n + b.n], np.int64)
    ptr = np.zeros(len(cams) + 1, np.int64)
    np.cumsum([c.n for c in cams], out=ptr[1:])
    index = np.concatenate([c.index for c in cams]) if cams else np.zeros(0, np.int32)
    sector = np.concatenate([c.sector for c in cams]) if cams else np.zeros(0, np.int8)
    return index, sector, ptr


def pose_key(pose: np.ndarray) -> bytes:
    return np.ascontiguousarray(pose, dtype=np.float64).tobytes()


class Evaluator:
    """Scores networks on one scene, caching camera visibility.

    Parameters
    ----------
    scene : Scene
    cache_views : int
        Upper bound on cached (sample, camera) pairs; least recently used cameras go first.
    """

    def __init__(self, scene: Scene, cache_views: int = 20_000_000) -> None:
        self.scene = scene
        self.cache_views = int(cache_views)
        self._cache: OrderedDict[bytes, CameraViews] = OrderedDict()
        self._cached_views = 0
        self._lock = threading.Lock()
        self.evaluations = 0
        self.camera_evaluations = 0
        self._pool: ThreadPoolExecutor | None = None
        self._pool_size = 0
        self._pairs = scene.objective == OBJECTIVE_RECONSTRUCTION
        #: The pages of every network's per-sample pair rows, shared until written.
        self._pages = PagePool(scene.n) if self._pairs else None
        # The reconstruction objective weighs each pair of views by its own parallax already.
        self._parallax = scene.parallax_radius_m > 0.0 and not self._pairs
        self._no_redundancy = np.zeros(scene.n, np.int32)
        self._local = threading.local()

    # -- camera visibility -------------------------------------------------------------------
    def camera(self, pose: npt.ArrayLike) -> CameraViews:
        """Visibility of one camera, from the cache when this exact pose was seen before."""
        return self.cameras(np.asarray(pose, dtype=np.float64)[None, :])[0]

    def cameras(
        self, poses: np.ndarray, keys: Sequence[bytes] | None = None, map_fn: Callable[..., Iterable[CameraViews]] = map
    ) -> list[CameraViews]:
        """Visibility of several cameras: one cache look-up pass, misses computed unlocked
        (by ``map_fn``: a thread pool's ``map`` computes them in parallel)."""
        keys = keys if keys is not None else [pose_key(p) for p in poses]
        with self._lock:
            found: list[Any] = [self._cache.get(k) for k in keys]
            for k, hit in zip(keys, found):
                if hit is not None:
                    self._cache.move_to_end(k)
        missing = [i for i, hit in enumerate(found) if hit is None]
        for i, cam in zip(missing, map_fn(self._visibility, [poses[i] for i in missing])):
            found[i] = cam
        if missing:
            with self._lock:
                self.camera_evaluations += len(missing)
                for i in missing:
                    if keys[i] not in self._cache:
                        self._cache[keys[i]] = found[i]
                        self._cached_views += found[i].n
                while self._cached_views > self.cache_views and len(self._cache) > 1:
                    _, old = self._cache.popitem(last=False)
                    self._cached_views -= old.n
        return found

    def _visibility(self, pose: np.ndarray) -> CameraViews:
        cam = camera_views(self.scene, pose)
        return dataclasses.replace(cam, sky=camera_sky(self.scene, pose)) if self._pairs else cam

    def clear_cache(self) -> None:
        with self._lock:
            self._cache.clear()
            self._cached_views = 0

    # -- networks ----------------------------------------------------------------------------
    def state(self, poses: np.ndarray) -> NetworkState:
        """Full evaluation of a network (n_cam, 5) from per-camera visibility."""
        s = self.scene
        views = np.zeros(s.n, np.int32)
        sectors = np.zeros((s.n, s.sectors), np.int16)
        occupied = np.zeros(s.n, np.int8)
        poses = np.asarray(poses, dtype=np.float64)
        keys = tuple(pose_key(p) for p in poses)
        pairs = PairState(s.n, len(keys) + PairState.SLOT_STEP, self._pages) if self._pairs else None
        cams = self.cameras(poses, keys)
        for key, pose, cam in zip(keys, poses, cams):
            if pairs is not None:
                pairs.add(key, pose, cam, views, s)
            add_views(cam.index, cam.sector, 1, views, sectors, occupied)
        redundant = self._redundancy(poses, cams) if self._parallax else None
        return self._finish(keys, views, sectors, occupied, pairs, redundant)

    def _redundancy(self, poses: np.ndarray, cams: list) -> np.ndarray | None:
        """Views per sample that add no parallax to another (None if there are none)."""
        s = self.scene
        positions = np.ascontiguousarray(poses[:, :3])
        pairs = close_pairs(positions, s.parallax_radius_m)
        if pairs.shape[0] == 0:
            return None
        index, _, ptr = _concatenated(cams)
        redundant = np.zeros(s.n, np.int32)
        stamp = np.full(s.n, -1, np.int64)
        if redundant_views(positions, pairs, index, ptr, s.xyz, s.min_parallax_cos, stamp, redundant) == 0:
            return None
        return redundant

    def _changes_parallax(
        self,
        parent: NetworkState,
        poses: npt.NDArray[np.float64],
        removed: Mapping[bytes, int],
        added: Mapping[bytes, int],
        changed: Sequence[int] | npt.NDArray[np.integer] | None,
    ) -> bool:
        """Whether a changed camera, in the parent or the child, has a camera close enough
        to share views without parallax (then the child's redundancy is counted afresh)."""
        radius = self.scene.parallax_radius_m
        if changed is not None and len(poses) == len(parent.keys):
            # Every changed slot counts as a camera removed and one added: a superset of the
            # multiset's changes, so at worst a child is counted afresh that need not be.
            slots = np.asarray(changed, np.int64)
            old = np.frombuffer(b"".join([parent.keys[i] for i in changed]), np.float64).reshape(len(slots), 5)
            return bool(slot_changes_close(poses, slots, old, radius))
        positions = np.ascontiguousarray(poses[:, :3])
        new = [i for i in range(len(poses)) if pose_key(poses[i]) in added]
        if new and any_close(positions[new], positions, np.array(new, np.int64), radius):
            return True
        if not removed:
            return False
        before = np.array([np.frombuffer(k, np.float64)[:3] for k in parent.keys]).reshape(len(parent.keys), 3)
        gone = [i for i in range(len(parent.keys)) if parent.keys[i] in removed]
        return bool(any_close(before[gone], before, np.array(gone, np.int64), radius))

    def derive(
        self, parent: NetworkState, poses: npt.NDArray[np.float64], changed: Sequence[int] | npt.NDArray[np.integer] | None = None
    ) -> NetworkState:
        """Evaluate ``poses`` starting from a related network's state.

        Cameras are an unordered multiset: only poses not in the parent are added and only
        parent poses no longer present are removed, whatever the order.  ``changed``, if the
        caller knows it, lists the positions where ``poses`` may differ from the parent's
        cameras (the GA's operators report them), which spares comparing the rest.
        """
        poses = np.asarray(poses, dtype=np.float64)
        if changed is not None and len(poses) == len(parent.keys):
            keys_list = list(parent.keys)
            for i in changed:
                keys_list[i] = pose_key(poses[i])
            keys = tuple(keys_list)
            removed, added = _multiset_diff([parent.keys[i] for i in changed], [keys[i] for i in changed])
        elif len(poses) == len(parent.keys):
            keys = tuple(pose_key(p) for p in poses)
            # Operators keep camera order, so compare position by position first.
            diff = [i for i, (a, b) in enumerate(zip(keys, parent.keys)) if a != b]
            removed, added = _multiset_diff([parent.keys[i] for i in diff], [keys[i] for i in diff])
        else:
            keys = tuple(pose_key(p) for p in poses)
            removed = Counter(parent.keys) - Counter(keys)
            added = Counter(keys) - Counter(parent.keys)
        n_changed = sum(removed.values()) + sum(added.values())
        if n_changed >= len(keys):
            return self.state(poses)
        if self._parallax and self._changes_parallax(parent, poses, removed, added, changed):
            return self.state(poses)
        if parent.pairs is None:
            return self._derive_counts(parent, keys, poses, changed, removed, added)
        position = {keys[i]: i for i in (changed if changed is not None else range(len(keys))) if keys[i] in added}
        arrivals = [(key, poses[position[key]]) for key, count in added.items() for _ in range(count)]
        return self._derive_pairs(parent, keys, dict(removed), arrivals)

    def _derive_pairs(
        self, parent: NetworkState, keys: tuple[bytes, ...], removed: dict[bytes, int], arrivals: list[tuple[bytes, np.ndarray]]
    ) -> NetworkState:
        """``derive`` under the reconstruction objective: the score changed by the changed
        cameras' pairs on the samples they see (``pair_delta``), the parent's tables read, not
        copied; the child's own tables are built only if it lives on (``_apply_pairs``)."""
        s = self.scene
        pairs = parent.pairs
        assert pairs is not None and parent.parts is not None
        gone: list[int] = []
        gone_cams: list[CameraViews] = []
        for key, count in removed.items():
            # PairState.remove takes a pose's handles from the last.
            held = pairs.handles[key]
            cam = self.camera(np.frombuffer(key, np.float64))
            for h in reversed(held[len(held) - count :]):
                gone.append(h)
                gone_cams.append(cam)
        new_cams = self.cameras(np.array([pose for _, pose in arrivals]).reshape(len(arrivals), 5), [key for key, _ in arrivals])
        add_pos = np.zeros((len(arrivals), 3))
        add_axes = np.zeros((len(arrivals), 9))
        add_views = np.zeros(len(arrivals), np.int64)
        add_depth = np.zeros(len(arrivals))
        for t, ((_, pose), cam) in enumerate(zip(arrivals, new_cams)):
            add_pos[t] = pose[:3]
            add_axes[t] = camera_axes(float(pose[3]), float(pose[4]))
            surface = s.weight[cam.index] > 0
            add_views[t] = int(surface.sum())
            add_depth[t] = float(cam.dist_m[surface].mean()) if surface.any() else 0.0
        rem_index, _, rem_ptr = _concatenated(gone_cams)
        add_index, _, add_ptr = _concatenated(new_cams)
        stamp, loc, mark = self._pair_scratch()
        d_credit, d_partners = pair_delta(
            parent.raw_views,
            pairs.pool.slot_pages,
            pairs.pool.sum_pages,
            pairs.page_of,
            PAGE_SHIFT,
            pairs.shared,
            pairs.n_views,
            pairs.depth,
            pairs.cam_pos,
            pairs.cam_axes,
            pairs.active,
            pairs.pcount,
            np.array(gone, np.int64),
            rem_index,
            rem_ptr,
            add_pos,
            add_axes,
            add_views,
            add_depth,
            add_index,
            add_ptr,
            s.xyz,
            s.normal,
            s.weight,
            s.far_m,
            PARALLAX,
            stamp,
            loc,
            mark,
        )
        d_sky = sum(int(c.sky) for c in new_cams) - sum(int(pairs.sky[h]) for h in gone)
        credit, partners, sky = parent.parts
        parts = (credit + int(d_credit), partners + int(d_partners), sky + d_sky)
        with self._lock:
            self.evaluations += 1
        return NetworkState.derived_pairs(
            keys, parts, score_of(parts, s, len(keys)), lambda: self._apply_pairs(parent, removed, arrivals, gone_cams, new_cams)
        )

    def _apply_pairs(
        self,
        parent: NetworkState,
        removed: dict[bytes, int],
        arrivals: list[tuple[bytes, np.ndarray]],
        gone_cams: list[CameraViews],
        new_cams: list[CameraViews],
    ) -> tuple[Counts, PairState]:
        """The tables of ``parent`` with ``removed`` taken out and ``arrivals`` added."""
        s = self.scene
        views, sectors, occupied = copy_state(parent.raw_views, parent.sector_counts, parent.occupied)
        base = parent.pairs
        assert base is not None
        pairs = base.copy()
        touched: list[np.ndarray] = []
        at = 0
        for key, count in removed.items():
            for _ in range(count):
                cam = gone_cams[at]
                at += 1
                h = pairs.handles[key][-1]
                touched.append(np.flatnonzero(pairs.shared[h]))
                pairs.remove(key, cam, views, s)
                add_views(cam.index, cam.sector, -1, views, sectors, occupied)
        for (key, pose), cam in zip(arrivals, new_cams):
            pairs.add(key, pose, cam, views, s)
            add_views(cam.index, cam.sector, 1, views, sectors, occupied)
            h = pairs.handles[key][-1]
            touched.append(np.array([h], np.int64))
            touched.append(np.flatnonzero(pairs.shared[h]))
        if touched:
            pairs.refresh_partners(np.unique(np.concatenate(touched)).astype(np.int64))
        return (views, sectors, occupied), pairs

    def _pair_scratch(self) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64], int]:
        """This thread's (stamp, loc, mark) for ``pair_delta``."""
        scratch = getattr(self._local, "pair_scratch", None)
        if scratch is None:
            scratch = [np.full(self.scene.n, -1, np.int64), np.zeros(self.scene.n, np.int64), 0]
            self._local.pair_scratch = scratch
        scratch[2] += 1
        return scratch[0], scratch[1], scratch[2]

    def _derive_counts(
        self,
        parent: NetworkState,
        keys: tuple[bytes, ...],
        poses: npt.NDArray[np.float64],
        changed: Sequence[int] | npt.NDArray[np.integer] | None,
        removed: Mapping[bytes, int],
        added: Mapping[bytes, int],
    ) -> NetworkState:
        """``derive`` under a count-based objective: the score changed by the samples the
        changed cameras see, the counts left to build when they are read."""
        position = {keys[i]: i for i in (changed if changed is not None else range(len(keys))) if keys[i] in added}
        ops = [(k, -1) for k, c in removed.items() for _ in range(c)] + [(k, 1) for k, c in added.items() for _ in range(c)]
        where = np.array([np.frombuffer(k, np.float64) if sign < 0 else poses[position[k]] for k, sign in ops]).reshape(len(ops), 5)
        index, sector, ptr = _concatenated(self.cameras(where, [k for k, _ in ops]))
        signs = np.array([sign for _, sign in ops], np.int64)
        s, scratch = self.scene, self._scratch_arrays()
        scratch[1] += 1
        stamp, mark, slot, touched, new_views, new_sectors, new_occupied = scratch
        redundant = parent.redundant if parent.redundant is not None else self._no_redundancy
        delta = delta_score(
            parent.raw_views,
            parent.sector_counts,
            parent.occupied,
            redundant,
            index,
            sector,
            ptr,
            signs,
            s.weight,
            s.min_views,
            s.views_cap,
            s.objective,
            s.sectors,
            stamp,
            mark,
            slot,
            touched,
            new_views,
            new_sectors,
            new_occupied,
        )
        with self._lock:
            self.evaluations += 1
        assert parent.fixed is not None
        return NetworkState.derived(keys, parent.fixed + int(delta), parent, (index, sector, ptr, signs))

    def _scratch_arrays(self) -> list:
        """This thread's scratch for ``delta_score`` (threads score children at once)."""
        scratch = getattr(self._local, "scratch", None)
        if scratch is None:
            n = self.scene.n
            scratch = [
                np.full(n, -1, np.int64),
                0,
                np.zeros(n, np.int32),
                np.zeros(n, np.int32),
                np.zeros(n, np.int32),
                np.zeros((n, self.scene.sectors), np.int16),
                np.zeros(n, np.int8),
            ]
            self._local.scratch = scratch
        return scratch

    def _finish(
        self,
        keys: tuple[bytes, ...],
        views: npt.NDArray[np.int32],
        sectors: npt.NDArray[np.int16],
        occupied: npt.NDArray[np.int8],
        pairs: PairState | None = None,
        redundant: npt.NDArray[np.int32] | None = None,
    ) -> NetworkState:
        s = self.scene
        fixed = None
        parts = None
        if pairs is not None:
            pairs.refresh_partners()
            parts = score_parts(views, pairs, s)
            value = score_of(parts, s, len(keys))
        else:
            effective = views if redundant is None else views - redundant
            fixed = int(score_fixed(effective, occupied, s.weight, s.min_views, s.views_cap, s.objective, s.sectors))
            value = fixed / SCORE_SCALE
        with self._lock:
            self.evaluations += 1
        state = NetworkState(
            keys=keys,
            views=views,
            sector_counts=sectors,
            occupied=occupied,
            score=float(value),
            pairs=pairs,
            fixed=fixed,
            redundant=redundant,
        )
        state.parts = parts
        return state

    def evaluate_population(
        self, population: npt.NDArray[np.float64], parents: Sequence[NetworkState | None] | None = None, threads: int = 1
    ) -> list[NetworkState]:
        """States of every candidate network in ``population`` (P, n_cam, 5).

        ``parents``, if given, holds for each candidate a related state to start from (or None).
        """
        population = np.asarray(population, dtype=np.float64)
        parents = list(parents) if parents is not None else [None] * len(population)

        def one(i: int) -> NetworkState:
            parent = parents[i]
            return self.state(population[i]) if parent is None else self.derive(parent, population[i])

        if threads <= 1 or len(population) < 2:
            return [one(i) for i in range(len(population))]
        return list(self._threads(threads).map(one, range(len(population))))

    def _threads(self, threads: int) -> ThreadPoolExecutor:
        if self._pool is None or self._pool_size != threads:
            if self._pool is not None:
                self._pool.shutdown()
            self._pool = ThreadPoolExecutor(max_workers=threads, thread_name_prefix="voar-eval")
            self._pool_size = threads
        return self._pool

    def close(self) -> None:
        """Stop the thread pool, if one was started."""
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None

    def metrics(self, state: NetworkState) -> dict:
        """Score and coverage figures of a state, as plain floats."""
        return {"score": state.score, **coverage_metrics(state.views, self.scene)}
