"""Per-sample tables kept in pages that networks share until they write them.

The reconstruction objective keeps two rows per sample for every network: the handles of the
cameras seeing it (``slots``) and its summed pair quality (``sums``).  At a square kilometre
of 2 m cells that is 14 MB a network, and a child differs from its mother only in the rows
its changed cameras see.  So the rows live in pages of ``PAGE_ROWS`` rows in one
``PagePool`` per evaluator, and a network holds a *page table*: the page of each block of
rows.  A child starts with its mother's table and copies a page only before it first writes
it (``PagePool.own``): what a survivor's tables cost follows the change, not the site.

Page 0 is blank (no cameras, no pairs) and never written: a new network's table points at it
everywhere.  A page is written only by the one table that holds it, while that network is
being built; once built, a network's pages are read and never written again, so the kernels
read them without a lock.  The pool grows (and widens, when a sample is seen by more cameras
than a row holds) under its lock, which every writer holds; a reader that took the arrays
before a growth reads the old arrays, whose pages hold the same rows.

The kernels take (``slot_pages``, ``sum_pages``, ``table``, ``shift``) for a table: row i is
``slot_pages[table[i >> shift], i & (2**shift - 1)]``.
"""

from __future__ import annotations

import threading

import numpy as np
import numpy.typing as npt

from voar.kernels._jit import jit

PAGE_SHIFT = 10
PAGE_ROWS = 1 << PAGE_SHIFT
#: Slots a row gains when it must widen (``PagePool.widen``).
SLOT_STEP = 8


@jit
def own_pages(
    table: npt.NDArray[np.int64],
    index: npt.NDArray[np.int32],
    shift: int,
    refs: npt.NDArray[np.int64],
    free: npt.NDArray[np.int64],
    n_free: int,
    slot_pages: npt.NDArray[np.int16],
    sum_pages: npt.NDArray[np.int64],
) -> int:
    """Give ``table`` a page of its own (a copy) for every block holding a row of ``index``;
    the free pages left (taken from the top of the ``free`` stack), or -1 when they ran out
    (the pages copied so far stay the table's, so a call after the pool grew finishes)."""
    for k in range(index.shape[0]):
        b = index[k] >> shift
        p = table[b]
        if p != 0 and refs[p] == 1:
            continue
        if n_free == 0:
            return -1
        n_free -= 1
        q = free[n_free]
        slot_pages[q] = slot_pages[p]
        sum_pages[q] = sum_pages[p]
        refs[q] = 1
        if p != 0:
            refs[p] -= 1
        table[b] = q
    return n_free


class PagePool:
    """The pages of the per-sample rows of every network one evaluator scores."""

    def __init__(self, n_rows: int, width: int = SLOT_STEP) -> None:
        self.n_rows = int(n_rows)
        self.n_blocks = max(1, -(-self.n_rows // PAGE_ROWS))
        capacity = 2 * self.n_blocks + 1
        self.slot_pages = np.full((capacity, PAGE_ROWS, width), -1, np.int16)
        self.sum_pages = np.zeros((capacity, PAGE_ROWS), np.int64)
        self.refs = np.zeros(capacity, np.int64)
        self.free = np.arange(capacity - 1, 0, -1, dtype=np.int64)
        self.n_free = capacity - 1
        self.lock = threading.RLock()
        #: Tables of networks that died, their pages given back at the next ``own``
        #: (a network may die in any thread, also one holding the lock).
        self._released: list[npt.NDArray[np.int64]] = []

    @property
    def width(self) -> int:
        return int(self.slot_pages.shape[2])

    @property
    def pages_used(self) -> int:
        return int(self.refs.shape[0] - 1 - self.n_free)

    def table(self) -> npt.NDArray[np.int64]:
        """A new network's table: every block on the blank page."""
        return np.zeros(self.n_blocks, np.int64)

    def share(self, table: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
        """A copy of ``table`` holding the same pages (a child's, before it writes)."""
        with self.lock:
            held = table[table != 0]
            self.refs[held] += 1
            return table.copy()

    def release(self, table: npt.NDArray[np.int64]) -> None:
        """``table``'s network died: its pages go back at the next ``own``."""
        self._released.append(table)

    def own(self, table: npt.NDArray[np.int64], index: npt.NDArray[np.int32]) -> None:
        """Make every page holding a row of ``index`` the table's own, growing the pool if
        needed; the caller holds ``lock`` until it has written them."""
        with self.lock:
            self._give_back()
            while True:
                n_free = own_pages(table, index, PAGE_SHIFT, self.refs, self.free, self.n_free, self.slot_pages, self.sum_pages)
                if n_free >= 0:
                    self.n_free = n_free
                    return
                self.n_free = 0
                self._grow()

    def widen(self, width: int) -> None:
        """Rows of at least ``width`` slots (``SLOT_STEP`` at a time)."""
        with self.lock:
            if width <= self.width:
                return
            width = -(-width // SLOT_STEP) * SLOT_STEP
            wider = np.full(self.slot_pages.shape[:2] + (width,), -1, np.int16)
            wider[:, :, : self.width] = self.slot_pages
            self.slot_pages = wider

    def gather(self, table: npt.NDArray[np.int64]) -> tuple[npt.NDArray[np.int16], npt.NDArray[np.int64]]:
        """(n, width) slots and (n,) sums of ``table`` as plain arrays (copies)."""
        slot_pages, sum_pages = self.slot_pages, self.sum_pages
        slots = slot_pages[table].reshape(-1, slot_pages.shape[2])[: self.n_rows]
        return slots, sum_pages[table].reshape(-1)[: self.n_rows]

    def _give_back(self) -> None:
        while self._released:
            table = self._released.pop()
            held = table[table != 0]
            self.refs[held] -= 1
            dead = held[self.refs[held] == 0]
            self.free[self.n_free : self.n_free + dead.size] = dead
            self.n_free += int(dead.size)

    def _grow(self) -> None:
        old = self.refs.shape[0]
        more = max(old // 2, self.n_blocks)
        self.slot_pages = np.concatenate([self.slot_pages, np.full((more,) + self.slot_pages.shape[1:], -1, np.int16)])
        self.sum_pages = np.concatenate([self.sum_pages, np.zeros((more, PAGE_ROWS), np.int64)])
        self.refs = np.concatenate([self.refs, np.zeros(more, np.int64)])
        free = np.empty(old + more, np.int64)
        free[: self.n_free] = self.free[: self.n_free]
        free[self.n_free : self.n_free + more] = np.arange(old + more - 1, old - 1, -1)
        self.free = free
        self.n_free += more
