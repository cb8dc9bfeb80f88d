"""GA operators (thesis ch. 3.3), each taking its random generator.

Genomes are (n_cam, 5) arrays (see ``problem``).  A network's cameras are an unordered set,
so crossovers pair cameras by position only where position means something: the blend
crossover first matches each camera of one parent with the nearest camera of the other
(an assignment on horizontal distance); the camera-exchange crossover passes whole cameras
across a random line and so keeps every camera's cached visibility valid.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

from voar.optimize.problem import PITCH, YAW, Problem, X, Y


def tournament(rng: np.random.Generator, scores: np.ndarray, k: int) -> int:
    """Index of the best of ``k`` individuals drawn with replacement (ties: first drawn)."""
    picks = rng.integers(0, scores.shape[0], size=k)
    return int(picks[np.argmax(scores[picks])])


def exchange_crossover(rng: np.random.Generator, mother: np.ndarray, father: np.ndarray, problem: Problem) -> tuple[np.ndarray, np.ndarray]:
    """Split the site by a random line: the mother's cameras on one side, the father's on the other.

    The child keeps the mother's camera order; each mother camera on the far side of the line
    is replaced by a father camera from that side (as many as both sides allow).  Returns the
    child and the indices of the slots whose camera changed.
    """
    x = problem.lower[X] + rng.random() * (problem.upper[X] - problem.lower[X])
    y = problem.lower[Y] + rng.random() * (problem.upper[Y] - problem.lower[Y])
    angle = rng.random() * np.pi
    nx, ny = np.cos(angle), np.sin(angle)
    side_m = (mother[:, X] - x) * nx + (mother[:, Y] - y) * ny > 0.0
    side_f = (father[:, X] - x) * nx + (father[:, Y] - y) * ny > 0.0
    slots = np.nonzero(~side_m)[0]
    donors = np.nonzero(~side_f)[0]
    n = min(slots.size, donors.size)
    if n == 0:
        return mother.copy(), np.zeros(0, np.intp)
    if slots.size > n:
        slots = np.sort(rng.choice(slots, n, replace=False))
    if donors.size > n:
        donors = np.sort(rng.choice(donors, n, replace=False))
    child = mother.copy()
    child[slots] = father[donors]
    # A converged population donates cameras the mother already has there: not a change.
    return child, slots[np.any(child[slots] != mother[slots], axis=1)]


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
    changed = np.nonzero(np.any(child != mother, axis=1))[0]
    return problem.clip(child), changed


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
