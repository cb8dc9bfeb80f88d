"""One generation's children, bred in a compiled kernel: the GA's operators without the GIL.

The same operators as ``voar.optimize.operators`` (tournament selection, the camera-exchange
crossover, Michalewicz's non-uniform mutation, the problem's clip and decode), for the whole
population in one call.  Their random numbers come drawn beforehand, ``UNIFORMS_PER_CHILD(n_cam,
k, cameras)`` uniforms per child from the island's own generator, each operator reading its
fixed share whether it uses it or not, so a generation's children depend only on the
generator's state.  Where the operators draw a subset (the slots and donors of a crossover,
the cameras to mutate) the kernel takes the members with the smallest random keys, which is a
uniform draw without replacement as ``Generator.choice`` is.

The crossover's region is the far side of a random line, or a disc of
``exchange_radius_m`` about a random point; cameras both parents hold exactly take no part, and
a changed slot whose pose would repeat another camera's keeps the mother's (``_keep_distinct``),
so a child has no two photos of one pose when its mother has none.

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
    def schedule_generations(self) -> int: ...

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

    @property
    def exchange_radius_m(self) -> float: ...


def schedule_span(settings: BreedSettings) -> int:
    """Generations over which the mutation's steps narrow to nothing (Michalewicz's G): the
    job's ``schedule_generations``, never past the cap; 0 there means the cap itself."""
    span = settings.schedule_generations or settings.generations
    return max(1, min(span, settings.generations))


def step_scale(settings: BreedSettings, generation: int) -> float:
    """Michalewicz's a = (1 - g / G)^b at ``generation``, G the ``schedule_span``: 1 at the
    start, 0 once the schedule has ended."""
    span = schedule_span(settings)
    return (1.0 - min(generation, span) / span) ** settings.mutation_b


def uniforms_per_child(n_cam: int, k: int, cameras: int) -> int:
    """Random numbers one child takes: two tournaments, the crossover's coin, region and two sets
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
def _in_exchange(cx: float, cy: float, x: float, y: float, nx: float, ny: float, radius: float) -> bool:
    """Whether a camera at (cx, cy) is in the exchanged region: the disc of ``radius`` about
    (x, y), or with ``radius`` 0 the far side of the line through (x, y) of normal (nx, ny)."""
    if radius > 0.0:
        return (cx - x) * (cx - x) + (cy - y) * (cy - y) <= radius * radius
    return not ((cx - x) * nx + (cy - y) * ny > 0.0)


@jit
def _same_pose(a: npt.NDArray[np.float64], b: npt.NDArray[np.float64]) -> bool:
    """Whether two genomes' (or poses') rows hold the same camera, gene for gene."""
    for gene in range(GENES):
        if a[gene] != b[gene]:
            return False
    return True


@jit
def _drop_shared(
    mother: npt.NDArray[np.float64], father: npt.NDArray[np.float64], slots: npt.NDArray[np.bool_], donors: npt.NDArray[np.bool_]
) -> None:
    """Take out of ``slots`` and ``donors`` the cameras both parents hold exactly: a donated
    copy of a camera the mother keeps elsewhere would be a repeated photo."""
    n_cam = mother.shape[0]
    for i in range(n_cam):
        for j in range(n_cam):
            if _same_pose(mother[i], father[j]):
                slots[i] = False
                donors[j] = False


@jit
def _repeats(poses: npt.NDArray[np.float64], i: int) -> bool:
    """Whether camera ``i`` of ``poses`` has exactly the pose of another."""
    for j in range(poses.shape[0]):
        if j == i:
            continue
        if _same_pose(poses[i], poses[j]):
            return True
    return False


@jit
def _keep_distinct(
    child: npt.NDArray[np.float64],
    child_poses: npt.NDArray[np.float64],
    child_ids: npt.NDArray[np.int64],
    mother: npt.NDArray[np.float64],
    mother_poses: npt.NDArray[np.float64],
    mother_ids: npt.NDArray[np.int64],
) -> None:
    """Give back the mother's camera in every changed slot whose pose repeats another camera's,
    in slot order until none does (``operators.keep_distinct``): a mutation clipped or snapped
    onto a camera already there, or a crossover's donor, is no new photo.  A mother without
    repeats so gives a child without repeats."""
    n_cam = child.shape[0]
    again = True
    while again:
        again = False
        for i in range(n_cam):
            if _same_pose(child[i], mother[i]) or not _repeats(child_poses, i):
                continue
            child[i] = mother[i]
            child_poses[i] = mother_poses[i]
            child_ids[i] = mother_ids[i]
            again = True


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
    radius: float,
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
                far_m[i] = _in_exchange(genomes[mother, i, 0], genomes[mother, i, 1], x, y, nx, ny, radius)
                far_f[i] = _in_exchange(genomes[father, i, 0], genomes[father, i, 1], x, y, nx, ny, radius)
            _drop_shared(genomes[mother], genomes[father], far_m, far_f)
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
        _keep_distinct(children[c], child_poses[c], child_ids[c], genomes[mother], poses[mother], ids[mother])
        for i in range(n_cam):
            same = _same_pose(children[c, i], genomes[mother, i])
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
    a = step_scale(settings, generation)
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
        float(settings.exchange_radius_m),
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
