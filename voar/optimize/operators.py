"""GA operators (thesis ch. 3.3), each taking its random generator.

Genomes are (n_cam, 5) arrays (see ``problem``).  A network's cameras are an unordered set,
so crossovers pair cameras by position only where position means something: the blend
crossover first matches each camera of one parent with the nearest camera of the other
(an assignment on horizontal distance); the camera-exchange crossover passes whole cameras
from a random region and so keeps every camera's cached visibility valid.  No operator leaves
a network with two photos of exactly the same pose (``keep_distinct``).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

from voar.optimize.problem import PITCH, YAW, Problem, X, Y


def tournament(rng: np.random.Generator, scores: np.ndarray, k: int) -> int:
    """Index of the best of ``k`` individuals drawn with replacement (ties: first drawn)."""
    picks = rng.integers(0, scores.shape[0], size=k)
    return int(picks[np.argmax(scores[picks])])


def exchange_crossover(
    rng: np.random.Generator, mother: np.ndarray, father: np.ndarray, problem: Problem, radius_m: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """Pass the father's cameras of a random region into the mother: with ``radius_m`` 0 the
    far side of a random line across the site, else a disc of that radius about a random point.

    The child keeps the mother's camera order; each mother camera in the region is replaced by
    a father camera from there (as many as both allow).  Cameras both parents hold exactly take
    no part (a donated copy of one the mother keeps would repeat a photo), and any other repeat
    is undone by ``keep_distinct``.  Returns the child and the indices of the slots whose camera
    changed.
    """
    x = problem.lower[X] + rng.random() * (problem.upper[X] - problem.lower[X])
    y = problem.lower[Y] + rng.random() * (problem.upper[Y] - problem.lower[Y])
    angle = rng.random() * np.pi
    if radius_m > 0.0:
        in_m = (mother[:, X] - x) ** 2 + (mother[:, Y] - y) ** 2 <= radius_m * radius_m
        in_f = (father[:, X] - x) ** 2 + (father[:, Y] - y) ** 2 <= radius_m * radius_m
    else:
        nx, ny = np.cos(angle), np.sin(angle)
        in_m = ~((mother[:, X] - x) * nx + (mother[:, Y] - y) * ny > 0.0)
        in_f = ~((father[:, X] - x) * nx + (father[:, Y] - y) * ny > 0.0)
    shared = np.all(mother[:, None, :] == father[None, :, :], axis=2)
    slots = np.nonzero(in_m & ~shared.any(axis=1))[0]
    donors = np.nonzero(in_f & ~shared.any(axis=0))[0]
    n = min(slots.size, donors.size)
    if n == 0:
        return mother.copy(), np.zeros(0, np.intp)
    if slots.size > n:
        slots = np.sort(rng.choice(slots, n, replace=False))
    if donors.size > n:
        donors = np.sort(rng.choice(donors, n, replace=False))
    child = mother.copy()
    child[slots] = father[donors]
    return keep_distinct(child, mother, problem)


def keep_distinct(child: np.ndarray, mother: np.ndarray, problem: Problem) -> tuple[np.ndarray, np.ndarray]:
    """``child`` with the mother's camera given back in every changed slot whose decoded pose
    repeats another camera's (slot order, until none does), and its changed slots.

    A mutation clipped or snapped onto a camera already there, or a crossover's donor, is no
    new photo; a mother without repeats so gives a child without repeats.  The compiled twin is
    ``voar.optimize.breed._keep_distinct``.
    """
    child = child.copy()
    poses = problem.decode(child)
    mother_poses = problem.decode(mother)
    again = True
    while again:
        again = False
        for i in np.nonzero(np.any(child != mother, axis=1))[0]:
            if np.any(np.all(poses[i] == np.delete(poses, i, axis=0), axis=1)):
                child[i], poses[i] = mother[i], mother_poses[i]
                again = True
    return child, np.nonzero(np.any(child != mother, axis=1))[0]


def redraw_repeats(rng: np.random.Generator, genome: np.ndarray, problem: Problem, rounds: int = 100) -> np.ndarray:
    """``genome`` with each camera whose decoded pose repeats an earlier one's drawn again at
    random (a seed's or a perturbation's, before an island starts); the generator is drawn
    from only where there is a repeat, so a start without one is left as it was."""
    genome = genome.copy()
    for _ in range(rounds):
        _, first = np.unique(problem.decode(genome), axis=0, return_index=True)
        again = np.setdiff1d(np.arange(genome.shape[0]), first)
        if not again.size:
            break
        genome[again] = problem.random(rng, again.size)
    return genome


def match_cameras(mother: np.ndarray, father: np.ndarray) -> np.ndarray:
    """For each mother camera, the father camera paired with it (min total horizontal distance)."""
    d = np.hypot(mother[:, None, X] - father[None, :, X], mother[:, None, Y] - father[None, :, Y])
    rows, cols = linear_sum_assignment(d)
    pair = np.empty(mother.shape[0], np.intp)
    pair[rows] = cols
    return pair


def blend_crossover(rng: np.random.Generator, mother: np.ndarray, father: np.ndarray, problem: Problem) -> tuple[np.ndarray, np.ndarray]:
    """Thesis eq. 3.3 per camera: r * mother + (1 - r) * matched father camera, r in {0.1 .. 1.0}.

    Yaw is blended along the shorter arc.  Returns the child and the changed slots.
    """
    partner = father[match_cameras(mother, father)]
    r = np.asarray(rng.integers(1, 11, size=mother.shape[0]), dtype=np.float64) / 10.0
    child = mother * r[:, None] + partner * (1.0 - r[:, None])
    dyaw = (partner[:, YAW] - mother[:, YAW] + 180.0) % 360.0 - 180.0
    child[:, YAW] = (mother[:, YAW] + (1.0 - r) * dyaw) % 360.0
    child[:, PITCH] = np.where(problem.free[PITCH], child[:, PITCH], mother[:, PITCH])
    return keep_distinct(problem.clip(child), mother, problem)


CROSSOVERS = {"exchange": exchange_crossover, "blend": blend_crossover}


def nonuniform_mutation(
    rng: np.random.Generator,
    genome: np.ndarray,
    problem: Problem,
    generation: int,
    generations: int,
    b: float,
    cameras: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Michalewicz's dynamic non-uniform mutation on ``cameras`` random cameras (thesis).

    Each free gene v of a chosen camera moves towards a random bound by (bound - v)(1 - r^a),
    a = (1 - g / G)^b: large steps early, ever finer ones as the run ends.  Yaw wraps.
    """
    child = genome.copy()
    chosen = np.sort(rng.choice(genome.shape[0], size=min(cameras, genome.shape[0]), replace=False))
    a = (1.0 - min(generation, generations) / generations) ** b
    for i in chosen:
        for gene in np.nonzero(problem.free)[0]:
            r = rng.random()
            step = 1.0 - r**a
            if rng.random() < 0.5:
                child[i, gene] += (problem.upper[gene] - child[i, gene]) * step
            else:
                child[i, gene] -= (child[i, gene] - problem.lower[gene]) * step
    return problem.clip(child), chosen


def survivors(scores: np.ndarray, mu: int) -> np.ndarray:
    """Elitist (mu + lambda): indices of the ``mu`` best, best first (stable on ties)."""
    return np.argsort(-scores, kind="stable")[:mu]
