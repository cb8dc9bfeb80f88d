"""Per-sample rows in shared pages: a child copies only the pages it writes, its mother's rows
stay as they were, pages of dead networks come back, and growing or widening the pool keeps
every row (checked against plain NumPy mirrors of each table)."""

from __future__ import annotations

import numpy as np
import shapely

from tests.test_kernels import CAMERA, random_poses, random_terrain
from voar.kernels.evaluator import Evaluator
from voar.kernels.pages import PAGE_ROWS, PAGE_SHIFT, PagePool
from voar.kernels.scene import build_scene
from voar.site.samples import make_samples


def _write(pool: PagePool, table: np.ndarray, rows: np.ndarray, slot: int, value: int, mirror: tuple[np.ndarray, np.ndarray]) -> None:
    """Own the pages of ``rows`` and write ``value`` in slot ``slot`` and the sums, as the kernels do."""
    pool.own(table, rows.astype(np.int32))
    for i in rows:
        pool.slot_pages[table[i // PAGE_ROWS], i % PAGE_ROWS, slot] = value
        pool.sum_pages[table[i // PAGE_ROWS], i % PAGE_ROWS] += value
        mirror[0][i, slot] = value
        mirror[1][i] += value


def _mirror(n: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    return np.full((n, width), -1, np.int16), np.zeros(n, np.int64)


def _same(pool: PagePool, table: np.ndarray, mirror: tuple[np.ndarray, np.ndarray]) -> bool:
    slots, sums = pool.gather(table)
    width = slots.shape[1]
    return bool(np.array_equal(slots, mirror[0][:, :width]) and (mirror[0][:, width:] == -1).all() and np.array_equal(sums, mirror[1]))


def test_a_child_copies_only_the_pages_it_writes():
    n = 5 * PAGE_ROWS + 17
    pool = PagePool(n)
    mother = pool.table()
    mother_rows = _mirror(n, pool.width)
    _write(pool, mother, np.arange(0, n, 7), 0, 3, mother_rows)
    assert pool.pages_used == pool.n_blocks
    child = pool.share(mother)
    child_rows = (mother_rows[0].copy(), mother_rows[1].copy())
    _write(pool, child, np.array([5, 6, 2 * PAGE_ROWS + 1]), 1, 9, child_rows)
    assert pool.pages_used == pool.n_blocks + 2
    assert np.count_nonzero(child != mother) == 2
    assert _same(pool, mother, mother_rows) and _same(pool, child, child_rows)


def test_pages_of_dead_tables_come_back():
    n = 3 * PAGE_ROWS
    pool = PagePool(n)
    mother = pool.table()
    _write(pool, mother, np.arange(n), 0, 1, _mirror(n, pool.width))
    for _ in range(50):
        child = pool.share(mother)
        _write(pool, child, np.array([1]), 1, 2, _mirror(n, pool.width))
        pool.release(child)
    pool.own(mother, np.array([0], np.int32))
    assert pool.pages_used == pool.n_blocks


def test_growing_and_widening_keep_every_row():
    rng = np.random.default_rng(3)
    n = 4 * PAGE_ROWS - 5
    pool = PagePool(n)
    tables, mirrors = [pool.table()], [_mirror(n, 32)]
    for step in range(30):
        parent = int(rng.integers(len(tables)))
        child = pool.share(tables[parent])
        mirror = (mirrors[parent][0].copy(), mirrors[parent][1].copy())
        if step == 12:
            pool.widen(20)
        _write(pool, child, rng.choice(n, 40, replace=False), int(rng.integers(pool.width)), step, mirror)
        tables.append(child)
        mirrors.append(mirror)
    assert pool.refs.shape[0] > 2 * pool.n_blocks + 1, "the pool never grew"
    assert pool.width == 24
    assert all(_same(pool, t, m) for t, m in zip(tables, mirrors))


def test_a_survivor_shares_its_mothers_pages_but_those_its_cameras_see():
    terrain = random_terrain(5, n=121)
    samples = make_samples(terrain, shapely.box(3, 3, 117, 117))
    scene = build_scene(samples, terrain, CAMERA, far_m=30.0, objective="reconstruction")
    rng = np.random.default_rng(5)
    poses = random_poses(rng, terrain, 40)
    ground = float(terrain.height_at(np.array([60.0]), np.array([60.0]))[0])
    poses[3] = [60.0, 60.0, ground + 6.0, 0.0, -90.0]
    ev = Evaluator(scene)
    mother = ev.state(poses)
    before = mother.pairs.pair_q.copy()
    child_poses = poses.copy()
    # A low nadir photo moved a little: it sees a few blocks of rows, not the site.
    child_poses[3] = [61.0, 60.0, ground + 6.0, 0.0, -90.0]
    child = ev.derive(mother, child_poses, changed=[3])
    assert np.array_equal(child.pairs.pair_q, Evaluator(scene).state(child_poses).pairs.pair_q)
    assert np.array_equal(mother.pairs.pair_q, before)
    seen = np.union1d(ev.camera(poses[3]).index, ev.camera(child_poses[3]).index) >> PAGE_SHIFT
    written = np.flatnonzero(child.pairs.page_of != mother.pairs.page_of)
    assert written.size and np.isin(written, seen).all()
    assert written.size < mother.pairs.pool.n_blocks // 2
