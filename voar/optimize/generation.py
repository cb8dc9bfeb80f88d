"""A generation scored in compiled calls: the population's counts in rows, its cameras in one pool.

Under the count-based objectives a child differs from its mother in a few cameras, and its
score is the mother's changed by the samples those cameras see (``delta_score``).  Done one
child at a time from Python, the bookkeeping around that change (pose keys, the multiset of
cameras, look-ups, the parallax test, the state object) holds the GIL for most of a child's
time, so islands on threads wait for each other.  Here every camera's visibility lives in one
CSR pool (``CameraPool``), addressed by an id that stands for its exact pose bytes; every
parent's per-sample counts live in one row of ``Rows``; and a whole generation's children are
scored in one call without the GIL (``score_children``), the survivors' rows built in one more
(``build_rows``).  Python only finds the ids of the mutated cameras.

The scores are the ones ``Evaluator.derive`` gives, integer for integer: the same cameras
removed and added (a multiset difference over the changed slots), the same redundancy rule (a
child whose changed camera is close to another is counted afresh, with the parallax rule of
``voar.kernels.parallax``), the same fixed-point sum.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from types import SimpleNamespace
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from voar.kernels._jit import jit
from voar.kernels.fitness import SCORE_SCALE, add_views, delta_score, score_fixed
from voar.kernels.parallax import close_pairs, redundant_views, slot_changes_close
from voar.kernels.visibility import camera_views

if TYPE_CHECKING:
    from voar.kernels.evaluator import Evaluator, NetworkState
    from voar.kernels.scene import Scene
    from voar.kernels.visibility import CameraViews

#: ``network_of`` of ``PopulationCounts.set_parents``: a genome's (state, poses, its cameras'
#: visibility, whether it was evaluated).
NetworkOf = Callable[[np.ndarray], tuple["NetworkState", npt.NDArray[np.float64], Sequence["CameraViews"], bool]]


class CameraPool:
    """Visibility of cameras by id: camera k's samples are ``index[start[k]:start[k] + count[k]]``."""

    def __init__(self, scene: Scene) -> None:
        self.scene = scene
        self.ids: dict[bytes, int] = {}
        self.start = np.zeros(1024, np.int64)
        self.count = np.zeros(1024, np.int64)
        self.index = np.zeros(1 << 20, np.int32)
        self.sector = np.zeros(1 << 20, np.int8)
        self.n_cams = 0
        self.n_views = 0

    def id_of(self, pose: npt.NDArray[np.float64], views: CameraViews | None = None) -> int:
        """The id of the camera at ``pose`` (its visibility computed the first time, unless given)."""
        key = pose.tobytes()
        found = self.ids.get(key)
        if found is not None:
            return found
        cam = views if views is not None else camera_views(self.scene, pose)
        return self._add(key, cam.index, cam.sector)

    def _add(self, key: bytes, index: npt.NDArray[np.int32], sector: npt.NDArray[np.int8]) -> int:
        k, n = self.n_cams, index.shape[0]
        if k == self.start.shape[0]:
            self.start = np.concatenate([self.start, np.zeros_like(self.start)])
            self.count = np.concatenate([self.count, np.zeros_like(self.count)])
        if self.n_views + n > self.index.shape[0]:
            size = max(2 * self.index.shape[0], self.n_views + n)
            self.index = np.concatenate([self.index[: self.n_views], np.zeros(size - self.n_views, np.int32)])
            self.sector = np.concatenate([self.sector[: self.n_views], np.zeros(size - self.n_views, np.int8)])
        self.index[self.n_views : self.n_views + n] = index
        self.sector[self.n_views : self.n_views + n] = sector
        self.start[k], self.count[k] = self.n_views, n
        self.ids[key] = k
        self.n_cams += 1
        self.n_views += n
        return k

    def compact(self, live: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
        """Keep only the cameras ``live`` (ids, any shape) names; returns them renumbered."""
        keep = np.unique(live)
        keys = {k: key for key, k in self.ids.items()}
        old_start, old_count, old_index, old_sector = self.start, self.count, self.index, self.sector
        self.ids, self.n_cams, self.n_views = {}, 0, 0
        self.start, self.count = np.zeros_like(old_start), np.zeros_like(old_count)
        self.index, self.sector = np.zeros_like(old_index), np.zeros_like(old_sector)
        renumber = np.full(old_start.shape[0], -1, np.int64)
        for k in keep:
            s, n = old_start[k], old_count[k]
            renumber[k] = self._add(keys[k], old_index[s : s + n], old_sector[s : s + n])
        return renumber[live]


class Rows:
    """Per-sample counts of networks, one per row: raw views, sector counts, occupied sectors,
    redundant views (``NetworkState``'s arrays), the fixed-point score, camera ids and poses."""

    def __init__(self, scene: Scene, n_cam: int, rows: int) -> None:
        n, sectors = scene.n, scene.sectors
        self.raw = np.zeros((rows, n), np.int32)
        self.sectors = np.zeros((rows, n, sectors), np.int16)
        self.occupied = np.zeros((rows, n), np.int8)
        self.redundant = np.zeros((rows, n), np.int32)
        self.fixed = np.zeros(rows, np.int64)
        self.ids = np.zeros((rows, n_cam), np.int64)
        self.poses = np.zeros((rows, n_cam, 5))

    @property
    def n(self) -> int:
        return self.fixed.shape[0]

    def grow(self, rows: int) -> None:
        """At least ``rows`` rows, the existing kept."""
        extra = rows - self.n
        if extra <= 0:
            return
        for name in ("raw", "sectors", "occupied", "redundant", "fixed", "ids", "poses"):
            a = getattr(self, name)
            setattr(self, name, np.concatenate([a, np.zeros((extra, *a.shape[1:]), a.dtype)]))

    def store(self, row: int, state: NetworkState, ids: npt.NDArray[np.int64], poses: npt.NDArray[np.float64]) -> None:
        """Write a ``NetworkState`` (count-based) into ``row``."""
        self.raw[row] = state.raw_views
        self.sectors[row] = state.sector_counts
        self.occupied[row] = state.occupied
        self.redundant[row] = 0 if state.redundant is None else state.redundant
        assert state.fixed is not None, "count-based states carry their fixed-point score"
        self.fixed[row] = state.fixed
        self.ids[row] = ids
        self.poses[row] = poses


@jit
def _changes(
    mother_ids: npt.NDArray[np.int64],
    child_ids: npt.NDArray[np.int64],
    changed_row: npt.NDArray[np.bool_],
    ops: npt.NDArray[np.int64],
    signs: npt.NDArray[np.int64],
) -> tuple[int, npt.NDArray[np.intp]]:
    """The cameras a child removes (sign -1) and adds (+1) against its mother: the multiset
    difference of the changed slots' ids.  Writes ``ops`` and ``signs``; returns their number
    and the changed slots."""
    slots = np.flatnonzero(changed_row)
    k = slots.shape[0]
    gone = np.empty(k, np.int64)
    new = np.empty(k, np.int64)
    for t in range(k):
        gone[t] = mother_ids[slots[t]]
        new[t] = child_ids[slots[t]]
    matched = np.zeros(k, np.bool_)
    m = 0
    for t in range(k):
        hit = -1
        for u in range(k):
            if not matched[u] and new[u] == gone[t]:
                hit = u
                break
        if hit >= 0:
            matched[hit] = True
        else:
            ops[m], signs[m] = gone[t], -1
            m += 1
    for u in range(k):
        if not matched[u]:
            ops[m], signs[m] = new[u], 1
            m += 1
    return m, slots


@jit
def _gather(
    ids: npt.NDArray[np.int64],
    signs_in: npt.NDArray[np.int64],
    m: int,
    start: npt.NDArray[np.int64],
    count: npt.NDArray[np.int64],
    pool_index: npt.NDArray[np.int32],
    pool_sector: npt.NDArray[np.int8],
) -> tuple[npt.NDArray[np.int32], npt.NDArray[np.int8], npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """(index, sector, ptr, signs) of ``m`` pool cameras, end to end."""
    ptr = np.zeros(m + 1, np.int64)
    for t in range(m):
        ptr[t + 1] = ptr[t] + count[ids[t]]
    index = np.empty(ptr[m], np.int32)
    sector = np.empty(ptr[m], np.int8)
    for t in range(m):
        s = start[ids[t]]
        for j in range(count[ids[t]]):
            index[ptr[t] + j] = pool_index[s + j]
            sector[ptr[t] + j] = pool_sector[s + j]
    signs = np.empty(m, np.int64)
    for t in range(m):
        signs[t] = signs_in[t]
    return index, sector, ptr, signs


@jit
def _redundancy(
    child_ids: npt.NDArray[np.int64],
    positions: npt.NDArray[np.float64],
    start: npt.NDArray[np.int64],
    count: npt.NDArray[np.int64],
    pool_index: npt.NDArray[np.int32],
    xyz: npt.NDArray[np.float64],
    cos_min: float,
    radius: float,
    pair_stamp: npt.NDArray[np.int64],
    out_redundant: npt.NDArray[np.int32],
) -> None:
    """A network's redundant views from zero (``redundant_views``), over the samples of its
    cameras that have a close neighbour only: the others take no part."""
    out_redundant[:] = 0
    if radius <= 0.0:
        return
    pairs = close_pairs(positions, radius)
    if pairs.shape[0] == 0:
        return
    n_cam = positions.shape[0]
    paired = np.zeros(n_cam, np.bool_)
    for p in range(pairs.shape[0]):
        paired[pairs[p, 0]] = True
        paired[pairs[p, 1]] = True
    ptr = np.zeros(n_cam + 1, np.int64)
    for k in range(n_cam):
        ptr[k + 1] = ptr[k] + (count[child_ids[k]] if paired[k] else 0)
    index = np.empty(ptr[n_cam], np.int32)
    for k in range(n_cam):
        s = start[child_ids[k]]
        for j in range(ptr[k + 1] - ptr[k]):
            index[ptr[k] + j] = pool_index[s + j]
    redundant_views(positions, pairs, index, ptr, xyz, cos_min, pair_stamp, out_redundant)


@jit
def _changed_counts(
    r: int,
    ops: npt.NDArray[np.int64],
    signs: npt.NDArray[np.int64],
    m: int,
    child_ids: npt.NDArray[np.int64],
    positions: npt.NDArray[np.float64],
    raw: npt.NDArray[np.int32],
    sectors: npt.NDArray[np.int16],
    occupied: npt.NDArray[np.int8],
    start: npt.NDArray[np.int64],
    count: npt.NDArray[np.int64],
    pool_index: npt.NDArray[np.int32],
    pool_sector: npt.NDArray[np.int8],
    xyz: npt.NDArray[np.float64],
    cos_min: float,
    radius: float,
    pair_stamp: npt.NDArray[np.int64],
    out_raw: npt.NDArray[np.int32],
    out_sectors: npt.NDArray[np.int16],
    out_occupied: npt.NDArray[np.int8],
    out_redundant: npt.NDArray[np.int32],
) -> None:
    """Counts of a child counted afresh: row ``r`` (its mother's) with the ``m`` cameras of
    ``ops`` removed or added, and its redundant views from its own close pairs."""
    out_raw[:] = raw[r]
    out_sectors[:] = sectors[r]
    out_occupied[:] = occupied[r]
    for k in range(m):
        s, n = start[ops[k]], count[ops[k]]
        add_views(pool_index[s : s + n], pool_sector[s : s + n], signs[k], out_raw, out_sectors, out_occupied)
    _redundancy(child_ids, positions, start, count, pool_index, xyz, cos_min, radius, pair_stamp, out_redundant)


@jit
def score_children(
    first: int,
    last: int,
    mothers: npt.NDArray[np.int64],
    parent_rows: npt.NDArray[np.int64],
    changed: npt.NDArray[np.bool_],
    child_ids: npt.NDArray[np.int64],
    child_poses: npt.NDArray[np.float64],
    raw: npt.NDArray[np.int32],
    sectors: npt.NDArray[np.int16],
    occupied: npt.NDArray[np.int8],
    redundant: npt.NDArray[np.int32],
    fixed: npt.NDArray[np.int64],
    row_ids: npt.NDArray[np.int64],
    row_poses: npt.NDArray[np.float64],
    start: npt.NDArray[np.int64],
    count: npt.NDArray[np.int64],
    pool_index: npt.NDArray[np.int32],
    pool_sector: npt.NDArray[np.int8],
    weight: npt.NDArray[np.float64],
    min_views: int,
    views_cap: int,
    objective: int,
    n_sectors: int,
    xyz: npt.NDArray[np.float64],
    cos_min: float,
    radius: float,
    stamp: npt.NDArray[np.int64],
    mark: int,
    pair_stamp: npt.NDArray[np.int64],
    slot: npt.NDArray[np.int32],
    touched: npt.NDArray[np.int32],
    new_views: npt.NDArray[np.int32],
    new_sectors: npt.NDArray[np.int16],
    new_occupied: npt.NDArray[np.int8],
    full_raw: npt.NDArray[np.int32],
    full_sectors: npt.NDArray[np.int16],
    full_occupied: npt.NDArray[np.int8],
    full_redundant: npt.NDArray[np.int32],
    out_fixed: npt.NDArray[np.int64],
    out_full: npt.NDArray[np.bool_],
) -> int:
    """Fixed-point scores of children ``first:last``: each from its mother's row changed by the
    cameras it removes and adds; when as many cameras change as it has or a changed camera is
    close to another (``out_full``), the counts changed in scratch and the score and redundant
    views counted afresh.  ``stamp`` holds values below ``mark``
    (returned advanced), ``pair_stamp`` values below 0; the ``full_`` arrays are scratch."""
    n_cam = changed.shape[1]
    ops = np.empty(2 * n_cam, np.int64)
    signs = np.empty(2 * n_cam, np.int64)
    for c in range(first, last):
        r = parent_rows[mothers[c]]
        m, slots = _changes(row_ids[r], child_ids[c], changed[c], ops, signs)
        full = m >= n_cam
        if not full and radius > 0.0 and slots.shape[0] > 0:
            old = np.empty((slots.shape[0], 5))
            for t in range(slots.shape[0]):
                old[t] = row_poses[r, slots[t]]
            full = slot_changes_close(child_poses[c], slots, old, radius)
        out_full[c] = full
        if full:
            positions = np.ascontiguousarray(child_poses[c, :, :3])
            _changed_counts(
                r,
                ops,
                signs,
                m,
                child_ids[c],
                positions,
                raw,
                sectors,
                occupied,
                start,
                count,
                pool_index,
                pool_sector,
                xyz,
                cos_min,
                radius,
                pair_stamp,
                full_raw,
                full_sectors,
                full_occupied,
                full_redundant,
            )
            out_fixed[c] = score_fixed(full_raw - full_redundant, full_occupied, weight, min_views, views_cap, objective, n_sectors)
        else:
            index, sector, ptr, sg = _gather(ops, signs, m, start, count, pool_index, pool_sector)
            mark += 1
            out_fixed[c] = fixed[r] + delta_score(
                raw[r],
                sectors[r],
                occupied[r],
                redundant[r],
                index,
                sector,
                ptr,
                sg,
                weight,
                min_views,
                views_cap,
                objective,
                n_sectors,
                stamp,
                mark,
                slot,
                touched,
                new_views,
                new_sectors,
                new_occupied,
            )
    return mark


@jit
def build_rows(
    kept: npt.NDArray[np.int64],
    targets: npt.NDArray[np.int64],
    mothers: npt.NDArray[np.int64],
    parent_rows: npt.NDArray[np.int64],
    changed: npt.NDArray[np.bool_],
    child_ids: npt.NDArray[np.int64],
    child_poses: npt.NDArray[np.float64],
    child_fixed: npt.NDArray[np.int64],
    child_full: npt.NDArray[np.bool_],
    raw: npt.NDArray[np.int32],
    sectors: npt.NDArray[np.int16],
    occupied: npt.NDArray[np.int8],
    redundant: npt.NDArray[np.int32],
    fixed: npt.NDArray[np.int64],
    row_ids: npt.NDArray[np.int64],
    row_poses: npt.NDArray[np.float64],
    start: npt.NDArray[np.int64],
    count: npt.NDArray[np.int64],
    pool_index: npt.NDArray[np.int32],
    pool_sector: npt.NDArray[np.int8],
    xyz: npt.NDArray[np.float64],
    cos_min: float,
    radius: float,
    pair_stamp: npt.NDArray[np.int64],
) -> None:
    """Rows ``targets`` of the kept children ``kept`` (free rows: no parent's), from their
    mothers' rows changed as ``score_children`` scored them (their redundancy counted afresh
    where it did)."""
    n_cam = changed.shape[1]
    ops = np.empty(2 * n_cam, np.int64)
    signs = np.empty(2 * n_cam, np.int64)
    for q in range(kept.shape[0]):
        c, t = kept[q], targets[q]
        r = parent_rows[mothers[c]]
        m, _ = _changes(row_ids[r], child_ids[c], changed[c], ops, signs)
        if child_full[c]:
            positions = np.ascontiguousarray(child_poses[c, :, :3])
            _changed_counts(
                r,
                ops,
                signs,
                m,
                child_ids[c],
                positions,
                raw,
                sectors,
                occupied,
                start,
                count,
                pool_index,
                pool_sector,
                xyz,
                cos_min,
                radius,
                pair_stamp,
                raw[t],
                sectors[t],
                occupied[t],
                redundant[t],
            )
        else:
            # Written out rather than shared with _changed_counts and score_children: a shared
            # helper for the copy and the delta cost a tenth of an island's evaluations/s.
            raw[t] = raw[r]
            sectors[t] = sectors[r]
            occupied[t] = occupied[r]
            redundant[t] = redundant[r]
            for k in range(m):
                s, n = start[ops[k]], count[ops[k]]
                add_views(pool_index[s : s + n], pool_sector[s : s + n], signs[k], raw[t], sectors[t], occupied[t])
        fixed[t] = child_fixed[c]
        row_ids[t] = child_ids[c]
        row_poses[t] = child_poses[c]


@jit
def removal_scores(
    r: int,
    slots: npt.NDArray[np.int64],
    raw: npt.NDArray[np.int32],
    sectors: npt.NDArray[np.int16],
    occupied: npt.NDArray[np.int8],
    redundant: npt.NDArray[np.int32],
    fixed: npt.NDArray[np.int64],
    row_ids: npt.NDArray[np.int64],
    row_poses: npt.NDArray[np.float64],
    start: npt.NDArray[np.int64],
    count: npt.NDArray[np.int64],
    pool_index: npt.NDArray[np.int32],
    pool_sector: npt.NDArray[np.int8],
    weight: npt.NDArray[np.float64],
    min_views: int,
    views_cap: int,
    objective: int,
    n_sectors: int,
    xyz: npt.NDArray[np.float64],
    cos_min: float,
    radius: float,
    stamp: npt.NDArray[np.int64],
    mark: int,
    pair_stamp: npt.NDArray[np.int64],
    slot: npt.NDArray[np.int32],
    touched: npt.NDArray[np.int32],
    new_views: npt.NDArray[np.int32],
    new_sectors: npt.NDArray[np.int16],
    new_occupied: npt.NDArray[np.int8],
    full_raw: npt.NDArray[np.int32],
    full_sectors: npt.NDArray[np.int16],
    full_occupied: npt.NDArray[np.int8],
    full_redundant: npt.NDArray[np.int32],
    out_fixed: npt.NDArray[np.int64],
) -> int:
    """Fixed-point scores of row ``r``'s network without the camera in each of ``slots``:
    from the row less that camera's views, or counted afresh (``removed_counts``) when it has
    a close neighbour, whose redundancy its removal changes.  Returns ``mark`` advanced."""
    ops = np.empty(1, np.int64)
    minus = np.full(1, -1, np.int64)
    for t in range(slots.shape[0]):
        j = slots[t]
        if _has_close(row_poses[r], j, radius):
            removed_counts(
                r,
                j,
                raw,
                sectors,
                occupied,
                row_ids,
                row_poses,
                start,
                count,
                pool_index,
                pool_sector,
                xyz,
                cos_min,
                radius,
                pair_stamp,
                full_raw,
                full_sectors,
                full_occupied,
                full_redundant,
            )
            out_fixed[t] = score_fixed(full_raw - full_redundant, full_occupied, weight, min_views, views_cap, objective, n_sectors)
        else:
            ops[0] = row_ids[r, j]
            index, sector, ptr, sg = _gather(ops, minus, 1, start, count, pool_index, pool_sector)
            mark += 1
            out_fixed[t] = fixed[r] + delta_score(
                raw[r],
                sectors[r],
                occupied[r],
                redundant[r],
                index,
                sector,
                ptr,
                sg,
                weight,
                min_views,
                views_cap,
                objective,
                n_sectors,
                stamp,
                mark,
                slot,
                touched,
                new_views,
                new_sectors,
                new_occupied,
            )
    return mark


@jit
def _has_close(poses: npt.NDArray[np.float64], j: int, radius: float) -> bool:
    r2 = radius * radius
    for k in range(poses.shape[0]):
        if k != j:
            dx, dy, dz = poses[j, 0] - poses[k, 0], poses[j, 1] - poses[k, 1], poses[j, 2] - poses[k, 2]
            if dx * dx + dy * dy + dz * dz < r2:
                return True
    return False


@jit
def removed_counts(
    r: int,
    j: int,
    raw: npt.NDArray[np.int32],
    sectors: npt.NDArray[np.int16],
    occupied: npt.NDArray[np.int8],
    row_ids: npt.NDArray[np.int64],
    row_poses: npt.NDArray[np.float64],
    start: npt.NDArray[np.int64],
    count: npt.NDArray[np.int64],
    pool_index: npt.NDArray[np.int32],
    pool_sector: npt.NDArray[np.int8],
    xyz: npt.NDArray[np.float64],
    cos_min: float,
    radius: float,
    pair_stamp: npt.NDArray[np.int64],
    out_raw: npt.NDArray[np.int32],
    out_sectors: npt.NDArray[np.int16],
    out_occupied: npt.NDArray[np.int8],
    out_redundant: npt.NDArray[np.int32],
) -> None:
    """Counts of row ``r``'s network without the camera in slot ``j``, into the ``out_`` arrays."""
    n_cam = row_ids.shape[1]
    ids = np.empty(n_cam - 1, np.int64)
    positions = np.empty((n_cam - 1, 3))
    q = 0
    for k in range(n_cam):
        if k != j:
            ids[q] = row_ids[r, k]
            positions[q] = row_poses[r, k, :3]
            q += 1
    ops = np.full(1, row_ids[r, j], np.int64)
    minus = np.full(1, -1, np.int64)
    _changed_counts(
        r,
        ops,
        minus,
        1,
        ids,
        positions,
        raw,
        sectors,
        occupied,
        start,
        count,
        pool_index,
        pool_sector,
        xyz,
        cos_min,
        radius,
        pair_stamp,
        out_raw,
        out_sectors,
        out_occupied,
        out_redundant,
    )


class PopulationCounts:
    """An island's parents as rows of ``Rows``, their children scored and kept in compiled calls.

    Parent i's counts are row ``parent_rows[i]``; rows no parent holds are free, and a kept
    child or a replaced parent is always written into a free row, so a row is never changed
    while a parent reads it.  ``remember`` keys the rows by genome between ``evolve`` calls.
    New cameras' visibility comes through ``evaluator`` (its cache holds cameras the pool has
    dropped, such as the lattice candidates the local search proposes again and again).
    """

    #: Compact the camera pool when it holds more than this many times its live views.
    POOL_SLACK = 4
    POOL_MIN_VIEWS = 1 << 22

    def __init__(self, evaluator: Evaluator, n_cam: int, population: int) -> None:
        scene = evaluator.scene
        self.scene, self.evaluator = scene, evaluator
        self.pool = CameraPool(scene)
        self.rows = Rows(scene, n_cam, population + max(population // 2, 2))
        self.parent_rows = np.zeros(0, np.int64)
        self.by_genome: dict[bytes, int] = {}
        self.radius = float(scene.parallax_radius_m)
        self._scratch: list[list[Any]] = []

    # -- parents ---------------------------------------------------------------------------
    def set_parents(self, genomes: npt.NDArray[np.float64], network_of: NetworkOf) -> int:
        """Rows for ``genomes``: the remembered ones kept (equal genomes share a row: rows are
        only read once held), the others written from ``network_of(genome) -> (NetworkState,
        poses, the cameras' CameraViews, whether it was evaluated)``; returns how many were."""
        self.parent_rows = np.array([self.by_genome.get(g.tobytes(), -1) for g in genomes], np.int64)
        evaluated = 0
        written: dict[bytes, int] = {}
        for i in np.flatnonzero(self.parent_rows < 0):
            key = genomes[i].tobytes()
            if key in written:
                self.parent_rows[i] = written[key]
                continue
            state, poses, cams, fresh = network_of(genomes[i])
            evaluated += fresh
            row = self._free_rows(1)[0]
            ids = [self.pool.id_of(np.ascontiguousarray(p, dtype=np.float64), cam) for p, cam in zip(poses, cams)]
            self.rows.store(row, state, np.array(ids, np.int64), poses)
            self.parent_rows[i] = written[key] = row
        self.by_genome = {}
        return evaluated

    def remember(self, genomes: npt.NDArray[np.float64]) -> None:
        self.by_genome = {g.tobytes(): int(r) for g, r in zip(genomes, self.parent_rows)}
        live = self.rows.ids[self.parent_rows]
        live_views = int(self.pool.count[np.unique(live)].sum())
        if self.pool.n_views > max(self.POOL_SLACK * live_views, self.POOL_MIN_VIEWS):
            self.rows.ids[self.parent_rows] = self.pool.compact(live)

    def _free_rows(self, k: int) -> npt.NDArray[np.intp]:
        taken = np.zeros(self.rows.n, np.bool_)
        taken[self.parent_rows[self.parent_rows >= 0]] = True
        free = np.flatnonzero(~taken)
        if free.size < k:
            self.rows.grow(self.rows.n + k - free.size)
            return self._free_rows(k)
        return free[:k]

    def scores(self) -> npt.NDArray[np.float64]:
        return self.rows.fixed[self.parent_rows] / SCORE_SCALE

    def parent_ids(self) -> npt.NDArray[np.int64]:
        return self.rows.ids[self.parent_rows]

    def parent_poses(self) -> npt.NDArray[np.float64]:
        return self.rows.poses[self.parent_rows]

    def effective_views(self, i: int) -> npt.NDArray[np.int32]:
        r = self.parent_rows[i]
        return self.rows.raw[r] - self.rows.redundant[r]

    # -- the local-search move -------------------------------------------------------------
    def weakest(self, slots: npt.NDArray[np.integer]) -> tuple[int, SimpleNamespace]:
        """(slot, its network's counts without it) of the one of ``slots`` whose camera parent 0
        loses least by; the counts as ``NetworkState`` names them (views, sector_counts,
        occupied)."""
        s, rows, pool = self.scene, self.rows, self.pool
        if not self._scratch:
            self._scratch.append(self._new_scratch())
        scratch = self._scratch[0]
        stamp, mark, pair_stamp, slot, touched, new_views, new_sectors, new_occupied, f_raw, f_sectors, f_occupied, f_redundant = scratch
        r = int(self.parent_rows[0])
        out = np.empty(slots.shape[0], np.int64)
        scratch[1] = removal_scores(
            r,
            slots.astype(np.int64),
            rows.raw,
            rows.sectors,
            rows.occupied,
            rows.redundant,
            rows.fixed,
            rows.ids,
            rows.poses,
            pool.start,
            pool.count,
            pool.index,
            pool.sector,
            s.weight,
            s.min_views,
            s.views_cap,
            s.objective,
            s.sectors,
            s.xyz,
            s.min_parallax_cos,
            self.radius,
            stamp,
            mark,
            pair_stamp,
            slot,
            touched,
            new_views,
            new_sectors,
            new_occupied,
            f_raw,
            f_sectors,
            f_occupied,
            f_redundant,
            out,
        )
        j = int(slots[int(np.argmax(out))])
        raw, sectors, occupied, redundant = (np.empty_like(a) for a in (f_raw, f_sectors, f_occupied, f_redundant))
        removed_counts(
            r,
            j,
            rows.raw,
            rows.sectors,
            rows.occupied,
            rows.ids,
            rows.poses,
            pool.start,
            pool.count,
            pool.index,
            pool.sector,
            s.xyz,
            s.min_parallax_cos,
            self.radius,
            pair_stamp,
            raw,
            sectors,
            occupied,
            redundant,
        )
        return j, SimpleNamespace(views=raw - redundant, sector_counts=sectors, occupied=occupied)

    def best_replacement(
        self,
        slot: int,
        poses: npt.NDArray[np.float64],
        pool_threads: ThreadPoolExecutor | None = None,
        threads: int = 1,
        penalty: Callable[[npt.NDArray[np.float64]], npt.NDArray[np.float64]] | None = None,
    ) -> int | None:
        """Parent 0 with the camera in ``slot`` replaced by the one of ``poses`` (k, 5) that
        scores highest, if that beats parent 0 (the first such on ties): which one, or None.
        ``penalty`` (networks (k, n, 5) -> scores lost, e.g. to flight time) is subtracted
        from every score compared."""
        k, r = poses.shape[0], self.parent_rows[0]
        child_poses = np.repeat(self.rows.poses[r][None], k, axis=0)
        child_poses[:, slot] = poses
        changed = np.zeros((k, child_poses.shape[1]), np.bool_)
        changed[:, slot] = True
        child_ids = np.repeat(self.rows.ids[r][None], k, axis=0)
        child_ids[:, slot] = -1
        mothers = np.zeros(k, np.int64)
        fixed, full = self.score(child_poses, changed, mothers, child_ids, pool_threads, threads)
        if penalty is None:
            best = int(np.argmax(fixed))
            if fixed[best] <= self.rows.fixed[r]:
                return None
        else:
            adjusted = fixed / SCORE_SCALE - penalty(child_poses)
            best = int(np.argmax(adjusted))
            if adjusted[best] <= self.rows.fixed[r] / SCORE_SCALE - penalty(self.rows.poses[r][None])[0]:
                return None
        self.advance(
            np.r_[self.parent_rows.shape[0] + best, np.arange(1, self.parent_rows.shape[0])],
            child_poses,
            changed,
            mothers,
            child_ids,
            fixed,
            full,
        )
        return best

    # -- children --------------------------------------------------------------------------
    def score(
        self,
        child_poses: npt.NDArray[np.float64],
        changed: npt.NDArray[np.bool_],
        mothers: npt.NDArray[np.int64],
        child_ids: npt.NDArray[np.int64],
        pool_threads: ThreadPoolExecutor | None = None,
        threads: int = 1,
    ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.bool_]]:
        """(fixed-point scores, counted-afresh flags) of a generation's children; ``child_ids``
        (-1 for a camera the breeding made) are completed in place."""
        self._new_cameras(child_poses, child_ids, pool_threads)
        n_children = child_ids.shape[0]
        out_fixed = np.empty(n_children, np.int64)
        out_full = np.empty(n_children, np.bool_)
        chunks = max(1, min(threads, n_children))
        bounds = np.linspace(0, n_children, chunks + 1).astype(np.int64)
        while len(self._scratch) < chunks:
            self._scratch.append(self._new_scratch())

        def run(k: int) -> None:
            scratch = self._scratch[k]
            scratch[1] = self._score_range(
                int(bounds[k]), int(bounds[k + 1]), child_poses, changed, mothers, child_ids, scratch, out_fixed, out_full
            )

        if chunks == 1 or pool_threads is None:
            for k in range(chunks):
                run(k)
        else:
            list(pool_threads.map(run, range(chunks)))
        return out_fixed, out_full

    def _new_cameras(
        self, child_poses: npt.NDArray[np.float64], child_ids: npt.NDArray[np.int64], pool_threads: ThreadPoolExecutor | None
    ) -> None:
        """Fill the -1 ids: poses already pooled by look-up, the others' visibility from the
        evaluator's cache or computed (on ``pool_threads``, if given) and pooled."""
        where = list(zip(*np.nonzero(child_ids < 0)))
        missing: dict[bytes, np.ndarray] = {}
        for c, i in where:
            key = child_poses[c, i].tobytes()
            if key not in self.pool.ids:
                missing.setdefault(key, child_poses[c, i])
        if missing:
            poses = np.stack(list(missing.values()))
            map_fn = pool_threads.map if pool_threads is not None and len(missing) > 1 else map
            for pose, cam in zip(poses, self.evaluator.cameras(poses, list(missing), map_fn)):
                self.pool.id_of(pose, cam)
        for c, i in where:
            child_ids[c, i] = self.pool.ids[child_poses[c, i].tobytes()]

    def _score_range(
        self,
        first: int,
        last: int,
        child_poses: npt.NDArray[np.float64],
        changed: npt.NDArray[np.bool_],
        mothers: npt.NDArray[np.int64],
        child_ids: npt.NDArray[np.int64],
        scratch: list[Any],
        out_fixed: npt.NDArray[np.int64],
        out_full: npt.NDArray[np.bool_],
    ) -> int:
        s, rows, pool = self.scene, self.rows, self.pool
        stamp, mark, pair_stamp, slot, touched, new_views, new_sectors, new_occupied, f_raw, f_sectors, f_occupied, f_redundant = scratch
        return score_children(
            first,
            last,
            mothers,
            self.parent_rows,
            changed,
            child_ids,
            child_poses,
            rows.raw,
            rows.sectors,
            rows.occupied,
            rows.redundant,
            rows.fixed,
            rows.ids,
            rows.poses,
            pool.start,
            pool.count,
            pool.index,
            pool.sector,
            s.weight,
            s.min_views,
            s.views_cap,
            s.objective,
            s.sectors,
            s.xyz,
            s.min_parallax_cos,
            self.radius,
            stamp,
            mark,
            pair_stamp,
            slot,
            touched,
            new_views,
            new_sectors,
            new_occupied,
            f_raw,
            f_sectors,
            f_occupied,
            f_redundant,
            out_fixed,
            out_full,
        )

    def _new_scratch(self) -> list[Any]:
        n, sectors = self.scene.n, self.scene.sectors
        return [
            np.full(n, -1, np.int64),
            0,
            np.full(n, -1, np.int64),
            np.zeros(n, np.int32),
            np.zeros(n, np.int32),
            np.zeros(n, np.int32),
            np.zeros((n, sectors), np.int16),
            np.zeros(n, np.int8),
            np.zeros(n, np.int32),
            np.zeros((n, sectors), np.int16),
            np.zeros(n, np.int8),
            np.zeros(n, np.int32),
        ]

    def advance(
        self,
        keep: npt.NDArray[np.integer],
        child_poses: npt.NDArray[np.float64],
        changed: npt.NDArray[np.bool_],
        mothers: npt.NDArray[np.int64],
        child_ids: npt.NDArray[np.int64],
        child_fixed: npt.NDArray[np.int64],
        child_full: npt.NDArray[np.bool_],
    ) -> None:
        """The survivors ``keep`` (indices into parents then children) become the parents."""
        n_parents = self.parent_rows.shape[0]
        kept = keep[keep >= n_parents] - n_parents
        targets = self._free_rows(kept.size)
        s, rows, pool = self.scene, self.rows, self.pool
        build_rows(
            kept.astype(np.int64),
            targets.astype(np.int64),
            mothers,
            self.parent_rows,
            changed,
            child_ids,
            child_poses,
            child_fixed,
            child_full,
            rows.raw,
            rows.sectors,
            rows.occupied,
            rows.redundant,
            rows.fixed,
            rows.ids,
            rows.poses,
            pool.start,
            pool.count,
            pool.index,
            pool.sector,
            s.xyz,
            s.min_parallax_cos,
            self.radius,
            self._scratch[0][2],
        )
        row_of_child = dict(zip(kept.tolist(), targets.tolist()))
        self.parent_rows = np.array([self.parent_rows[j] if j < n_parents else row_of_child[j - n_parents] for j in keep], np.int64)
