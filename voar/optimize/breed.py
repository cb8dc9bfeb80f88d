"""One generation's children, bred in a compiled kernel: the GA's operators without the GIL.

The same operators as ``voar.optimize.operators`` (tournament selection, the camera-exchange
crossover, Michalewicz's non-uniform mutation, the problem's clip and decode), for the whole
population in one call.  Their random numbers come drawn beforehand, ``UNIFORMS_PER_CHILD(n_cam,
k, cameras)`` uniforms per child from the island's own generator, each operator reading its
fixed share whether it uses it or not, so a generation's children depend only on the
generator's state.  Where the operators draw a subset (the slots and donors of a crossover,
the cameras to mutate) the kernel takes the members with the smallest random keys, which is a
uniform draw without replacement as ``Generator.choice`` is.

A camera passed from the father keeps the father's decoded pose, bytes and all, so its cached
visibility is found again; only mutated cameras are decoded, with the arithmetic of
``TerrainGrid.height_at`` and ``Problem.decode``, so the pose is the one they give.
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np
import numpy.typing as npt

from voar.kernels._jit import jit
from voar.optimize.problem import NEAR_NADIR_DEG, Problem

GENES = 5


class BreedSettings(Protocol):
    """The GA parameters a generation's breeding reads (``voar.optimize.island.GASettings``
    has them; breed does not import it, which would close a circle)."""

    @property
    def population(self) -> int: ...

    @property
    def generations(self) -> int: ...

    @property
    def tournament(self) -> int: ...

    @property
    def p_crossover(self) -> float: ...

    @property
    def p_mutation(self) -> float: ...

    @property
    def mutation_b(self) -> float: ...

    @property
    def mutation_cameras(self) -> int: ...


def uniforms_per_child(n_cam: int, k: int, cameras: int) -> int:
    """Random numbers one child takes: two tournaments, the crossover's coin, line and two sets
    of keys, the mutation's coin, keys and two per gene of each mutated camera."""
    return 2 * k + 1 + 3 + 2 * n_cam + 1 + n_cam + 2 * GENES * cameras


@jit
def _tournament(scores: npt.NDArray[np.float64], u: npt.NDArray[np.float64], at: int, k: int) -> int:
    """Best of k drawn with replacement (ties: first drawn)."""
    n = scores.shape[0]
    best = -1
    for j in range(k):
        pick = min(int(u[at + j] * n), n - 1)
        if best < 0 or scores[pick] > scores[best]:
            best = pick
    return best


@jit
def _smallest_keys(keys: npt.NDArray[np.float64], members: npt.NDArray[np.intp], m: int) -> npt.NDArray[np.intp]:
    """The ``m`` members with the smallest keys, in increasing member order."""
    order = np.argsort(keys[members], kind="mergesort")
    return np.sort(members[order[:m]])


@jit
def _height_at(z: npt.NDArray[np.float64], x0: float, y0: float, cell: float, x: float, y: float) -> float:
    """``TerrainGrid.height_at`` for one point, operation for operation."""
    ny, nx = z.shape
    col = min(max((x - x0) / cell, 0.0), nx - 1.0)
    row = min(max((y0 - y) / cell, 0.0), ny - 1.0)
    c0 = min(int(math.floor(col)), nx - 2)
    r0 = min(int(math.floor(row)), ny - 2)
    fc, fr = col - c0, row - r0
    top = z[r0, c0] * (1 - fc) + z[r0, c0 + 1] * fc
    bottom = z[r0 + 1, c0] * (1 - fc) + z[r0 + 1, c0 + 1] * fc
    return top * (1 - fr) + bottom * fr


@jit
def _snap(
    snap_row: npt.NDArray[np.int64], snap_col: npt.NDArray[np.int64], x0: float, y0: float, cell: float, child: npt.NDArray[np.float64]
) -> None:
    """``Problem.clip``'s move of a camera over unknown terrain onto the nearest known node."""
    ny, nx = snap_row.shape
    col = int(min(max(np.rint((child[0] - x0) / cell), 0.0), nx - 1.0))
    row = int(min(max(np.rint((y0 - child[1]) / cell), 0.0), ny - 1.0))
    r, c = snap_row[row, col], snap_col[row, col]
    if r != row or c != col:
        child[0] = x0 + c * cell
        child[1] = y0 - r * cell


@jit
def breed(
    genomes: npt.NDArray[np.float64],
    poses: npt.NDArray[np.float64],
    ids: npt.NDArray[np.int64],
    scores: npt.NDArray[np.float64],
    u: npt.NDArray[np.float64],
    lower: npt.NDArray[np.float64],
    upper: npt.NDArray[np.float64],
    free: npt.NDArray[np.bool_],
    k: int,
    p_crossover: float,
    p_mutation: float,
    a: float,
    cameras: int,
    z: npt.NDArray[np.float64],
    x0: float,
    y0: float,
    cell: float,
    heading: float,
    snap_row: npt.NDArray[np.int64],
    snap_col: npt.NDArray[np.int64],
    children: npt.NDArray[np.float64],
    child_poses: npt.NDArray[np.float64],
    changed: npt.NDArray[np.bool_],
    mothers: npt.NDArray[np.int64],
    child_ids: npt.NDArray[np.int64],
) -> None:
    """Fill ``children`` (P, n_cam, 5), their decoded ``child_poses``, ``changed`` (P, n_cam)
    (slots whose camera differs from the mother's) and ``mothers`` (P,) from the parents'
    ``genomes``, ``poses`` and ``scores``; ``u`` (P, uniforms_per_child) the random numbers,
    ``a`` the mutation's exponent (1 - g / G)^b, ``heading`` the nadir yaw (nan: the genome's).
    ``child_ids`` (P, n_cam) gets the parents' camera ``ids`` of the cameras a child inherits,
    and -1 for those its mutation moved."""
    n_children, n_cam = children.shape[0], children.shape[1]
    everyone = np.arange(n_cam)
    for c in range(n_children):
        uc = u[c]
        at = 0
        mother = _tournament(scores, uc, at, k)
        at += k
        father = _tournament(scores, uc, at, k)
        at += k
        mothers[c] = mother
        children[c] = genomes[mother]
        child_poses[c] = poses[mother]
        child_ids[c] = ids[mother]
        do_cross = uc[at] < p_crossover
        at += 1
        if do_cross:
            lx, ly, angle = uc[at], uc[at + 1], uc[at + 2]
            x = lower[0] + lx * (upper[0] - lower[0])
            y = lower[1] + ly * (upper[1] - lower[1])
            nx, ny = math.cos(angle * math.pi), math.sin(angle * math.pi)
            far_m = np.zeros(n_cam, np.bool_)
            far_f = np.zeros(n_cam, np.bool_)
            for i in range(n_cam):
                far_m[i] = not ((genomes[mother, i, 0] - x) * nx + (genomes[mother, i, 1] - y) * ny > 0.0)
                far_f[i] = not ((genomes[father, i, 0] - x) * nx + (genomes[father, i, 1] - y) * ny > 0.0)
            slots = everyone[far_m]
            donors = everyone[far_f]
            n = min(slots.size, donors.size)
            if n > 0:
                if slots.size > n:
                    slots = _smallest_keys(uc[at + 3 : at + 3 + n_cam], slots, n)
                if donors.size > n:
                    donors = _smallest_keys(uc[at + 3 + n_cam : at + 3 + 2 * n_cam], donors, n)
                for j in range(n):
                    children[c, slots[j]] = genomes[father, donors[j]]
                    child_poses[c, slots[j]] = poses[father, donors[j]]
                    child_ids[c, slots[j]] = ids[father, donors[j]]
        at += 3 + 2 * n_cam
        do_mutate = uc[at] < p_mutation
        at += 1
        if do_mutate:
            chosen = _smallest_keys(uc[at : at + n_cam], everyone, min(cameras, n_cam))
            g_at = at + n_cam
            for i in chosen:
                child_ids[c, i] = -1
                for gene in range(GENES):
                    if not free[gene]:
                        continue
                    r, side = uc[g_at], uc[g_at + 1]
                    g_at += 2
                    step = 1.0 - r**a
                    v = children[c, i, gene]
                    if side < 0.5:
                        v += (upper[gene] - v) * step
                    else:
                        v -= (v - lower[gene]) * step
                    children[c, i, gene] = v
                # Problem.clip, then Problem.decode.
                for gene in range(GENES):
                    if gene == 3:
                        children[c, i, gene] = children[c, i, gene] % 360.0
                    else:
                        children[c, i, gene] = min(max(children[c, i, gene], lower[gene]), upper[gene])
                if snap_row.shape[0] > 0:
                    _snap(snap_row, snap_col, x0, y0, cell, children[c, i])
                for gene in range(GENES):
                    child_poses[c, i, gene] = children[c, i, gene]
                child_poses[c, i, 2] = _height_at(z, x0, y0, cell, children[c, i, 0], children[c, i, 1]) + children[c, i, 2]
                if not math.isnan(heading) and children[c, i, 4] <= NEAR_NADIR_DEG:
                    child_poses[c, i, 3] = heading
        for i in range(n_cam):
            same = True
            for gene in range(GENES):
                if children[c, i, gene] != genomes[mother, i, gene]:
                    same = False
            changed[c, i] = not same
            if same:
                child_ids[c, i] = ids[mother, i]


def breed_children(
    rng: np.random.Generator,
    genomes: np.ndarray,
    poses: np.ndarray,
    scores: np.ndarray,
    problem: Problem,
    settings: BreedSettings,
    generation: int,
    ids: npt.NDArray[np.int64] | None = None,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.bool_], npt.NDArray[np.int64], npt.NDArray[np.int64]]:
    """(children, child_poses, changed, mothers, child_ids) of one generation (module
    docstring; ``ids`` the parents' camera ids, or none)."""
    n_children, n_cam = settings.population, genomes.shape[1]
    cameras = min(settings.mutation_cameras, n_cam)
    u = rng.random((n_children, uniforms_per_child(n_cam, settings.tournament, cameras)))
    a = (1.0 - min(generation, settings.generations) / settings.generations) ** settings.mutation_b
    children = np.empty((n_children, n_cam, GENES))
    child_poses = np.empty((n_children, n_cam, GENES))
    changed = np.empty((n_children, n_cam), np.bool_)
    mothers = np.empty(n_children, np.int64)
    ids = np.zeros(genomes.shape[:2], np.int64) if ids is None else ids
    child_ids = np.empty((n_children, n_cam), np.int64)
    t = problem.terrain
    heading = np.nan if problem.heading_deg is None else float(problem.heading_deg)
    breed(
        genomes,
        poses,
        ids,
        scores,
        u,
        problem.lower,
        problem.upper,
        problem.free,
        settings.tournament,
        settings.p_crossover,
        settings.p_mutation,
        a,
        cameras,
        t.heights_m,
        float(t.x0_m),
        float(t.y0_m),
        float(t.cell_m),
        heading,
        problem.snap_row,
        problem.snap_col,
        children,
        child_poses,
        changed,
        mothers,
        child_ids,
    )
    return children, child_poses, changed, mothers, child_ids
