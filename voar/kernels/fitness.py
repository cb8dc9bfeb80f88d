"""Camera-network fitness (thesis eq. 3.2) and coverage from per-camera visibility.

For every sample i with weight w_i > 0 seen by N_i >= m cameras (m = ``min_views``, 3 in the
thesis, "more than two"):

    f += w_i * ((min(N_i, cap) - (m - 1)) + number of azimuth sectors around i holding a camera)

and for every privacy sample (w_i < 0) seen at all, f += w_i.  With m = 3, w = 1 and no cap this
is eq. 3.2 exactly.  Coverage is the share of (positive-weight) sample area seen at least once;
functional coverage the share seen by at least m cameras; both also as sample counts.

Each sample's term is rounded to a multiple of 2**-28 and the terms are summed as integers, so
a network's score is the same number whether it was summed over every sample or updated by
the terms of the samples a changed camera sees: it does not depend on how it was reached.
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np
import numpy.typing as npt

from voar.kernels._jit import jit


@jit
def copy_state(
    views: npt.NDArray[np.int32], sector_counts: npt.NDArray[np.int16], occupied: npt.NDArray[np.int8]
) -> tuple[npt.NDArray[np.int32], npt.NDArray[np.int16], npt.NDArray[np.int8]]:
    """Copies of a network's count arrays, made without holding the GIL."""
    return views.copy(), sector_counts.copy(), occupied.copy()


@jit
def add_views(
    index: npt.NDArray[np.int32],
    sector: npt.NDArray[np.int8],
    sign: int,
    views: npt.NDArray[np.int32],
    sector_counts: npt.NDArray[np.int16],
    occupied: npt.NDArray[np.int8],
) -> None:
    """Add (sign = 1) or remove (sign = -1) one camera's views.

    views[i] and sector_counts[i, s] change by ``sign`` for every seen (i, s); occupied[i],
    the number of non-empty sectors around i, follows when a sector fills or empties.
    """
    for k in range(index.shape[0]):
        i = index[k]
        s = sector[k]
        views[i] += sign
        before = sector_counts[i, s]
        sector_counts[i, s] = before + sign
        if before == 0:
            occupied[i] += 1
        elif before + sign == 0:
            occupied[i] -= 1


OBJECTIVE_THESIS = 0
OBJECTIVE_COVERAGE = 1
#: Pairs of views that can triangulate, and stereo partners (``voar.kernels.reconstruction``).
OBJECTIVE_RECONSTRUCTION = 2
OBJECTIVES = {"thesis": OBJECTIVE_THESIS, "coverage": OBJECTIVE_COVERAGE, "reconstruction": OBJECTIVE_RECONSTRUCTION}


@jit
def sample_score(w: float, v: int, occupied: int, min_views: int, views_cap: int, objective: int, n_sectors: int) -> float:
    """One sample's term of ``score``: weight ``w``, ``v`` views, ``occupied`` sectors."""
    if w > 0.0:
        if objective == OBJECTIVE_COVERAGE:
            if v >= min_views:
                return w * (min_views + 1.0 + occupied / n_sectors)
            if v > 0:
                return w * v
            return 0.0
        if v >= min_views:
            if views_cap > 0 and v > views_cap:
                v = views_cap
            return w * ((v - (min_views - 1)) + occupied)
        return 0.0
    if w < 0.0 and v >= 1:
        return w
    return 0.0


#: Each sample's term is rounded to a multiple of 1 / SCORE_SCALE and the terms are summed as
#: integers, so a network's score is the same number whether it was summed over every sample
#: or reached by adding the changes of the samples a changed camera sees (``delta_score``).
SCORE_SCALE = float(1 << 28)


@jit
def fixed_term(value: float) -> np.int64:
    return np.int64(math.floor(value * SCORE_SCALE + 0.5))


@jit
def score_fixed(
    views: npt.NDArray[np.int32],
    occupied: npt.NDArray[np.int8],
    weight: npt.NDArray[np.float64],
    min_views: int,
    views_cap: int,
    objective: int,
    n_sectors: int,
) -> np.int64:
    """``score`` times SCORE_SCALE, as the exact integer sum of the rounded sample terms."""
    total = np.int64(0)
    for i in range(views.shape[0]):
        total += fixed_term(sample_score(weight[i], views[i], occupied[i], min_views, views_cap, objective, n_sectors))
    return total


@jit
def score(
    views: npt.NDArray[np.int32],
    occupied: npt.NDArray[np.int8],
    weight: npt.NDArray[np.float64],
    min_views: int,
    views_cap: int,
    objective: int,
    n_sectors: int,
) -> float:
    """The network's fitness: the sum over all samples of ``sample_score``, each rounded to a
    multiple of 1 / SCORE_SCALE.

    ``objective`` 0 is thesis eq. 3.2 (generalised as in the module docstring).  1 is the
    coverage objective: each view up to ``min_views`` earns 1, reaching ``min_views`` earns
    1 more plus the share of occupied sectors, and further views earn nothing.  It rewards
    the first views of a poorly seen sample, which eq. 3.2 ignores until the third.
    """
    return score_fixed(views, occupied, weight, min_views, views_cap, objective, n_sectors) / SCORE_SCALE


@jit
def delta_score(
    views: npt.NDArray[np.int32],
    sectors: npt.NDArray[np.int16],
    occupied: npt.NDArray[np.int8],
    redundant: npt.NDArray[np.int32],
    index: npt.NDArray[np.int32],
    sector: npt.NDArray[np.int8],
    ptr: npt.NDArray[np.int64],
    signs: npt.NDArray[np.int64],
    weight: npt.NDArray[np.float64],
    min_views: int,
    views_cap: int,
    objective: int,
    n_sectors: int,
    stamp: npt.NDArray[np.int64],
    mark: int,
    slot: npt.NDArray[np.int32],
    touched: npt.NDArray[np.int32],
    new_views: npt.NDArray[np.int32],
    new_sectors: npt.NDArray[np.int16],
    new_occupied: npt.NDArray[np.int8],
) -> np.int64:
    """Change of ``score_fixed`` when cameras are added (sign 1) or removed (-1) from the
    network whose counts are given, without copying them: camera k's samples are
    index[ptr[k]:ptr[k + 1]] and their sectors.  The samples it touches get their new counts
    in the scratch arrays (``stamp[i] == mark`` marks sample i as touched in this call).
    ``redundant`` holds the views per sample that add no parallax, the same before and after."""
    m = 0
    for k in range(signs.shape[0]):
        sign = signs[k]
        for j in range(ptr[k], ptr[k + 1]):
            i = index[j]
            if stamp[i] != mark:
                stamp[i] = mark
                slot[i] = m
                touched[m] = i
                new_views[m] = views[i]
                new_occupied[m] = occupied[i]
                for t in range(n_sectors):
                    new_sectors[m, t] = sectors[i, t]
                m += 1
            q = slot[i]
            s = sector[j]
            new_views[q] += sign
            before = new_sectors[q, s]
            new_sectors[q, s] = before + sign
            if before == 0:
                new_occupied[q] += 1
            elif before + sign == 0:
                new_occupied[q] -= 1
    delta = np.int64(0)
    for q in range(m):
        i = touched[q]
        w = weight[i]
        r = redundant[i]
        delta += fixed_term(sample_score(w, new_views[q] - r, new_occupied[q], min_views, views_cap, objective, n_sectors))
        delta -= fixed_term(sample_score(w, views[i] - r, occupied[i], min_views, views_cap, objective, n_sectors))
    return delta


@jit
def apply_changes(
    views0: npt.NDArray[np.int32],
    sectors0: npt.NDArray[np.int16],
    occupied0: npt.NDArray[np.int8],
    index: npt.NDArray[np.int32],
    sector: npt.NDArray[np.int8],
    ptr: npt.NDArray[np.int64],
    signs: npt.NDArray[np.int64],
) -> tuple[npt.NDArray[np.int32], npt.NDArray[np.int16], npt.NDArray[np.int8]]:
    """Copies of a network's counts with the cameras of ``delta_score``'s arguments added or removed."""
    views, sectors, occupied = views0.copy(), sectors0.copy(), occupied0.copy()
    for k in range(signs.shape[0]):
        add_views(index[ptr[k] : ptr[k + 1]], sector[ptr[k] : ptr[k + 1]], signs[k], views, sectors, occupied)
    return views, sectors, occupied


@jit
def coverage(
    views: npt.NDArray[np.int32],
    area: npt.NDArray[np.float64],
    weight: npt.NDArray[np.float64],
    min_views: int,
    out: npt.NDArray[np.float64],
) -> None:
    """out = [seen area, functional area, total area, seen count, functional count, total count].

    Only samples with positive weight are part of the surface to reconstruct.
    """
    for k in range(6):
        out[k] = 0.0
    for i in range(views.shape[0]):
        if weight[i] <= 0.0:
            continue
        a = area[i]
        out[2] += a
        out[5] += 1.0
        if views[i] >= 1:
            out[0] += a
            out[3] += 1.0
            if views[i] >= min_views:
                out[1] += a
                out[4] += 1.0


class CoverageScene(Protocol):
    """What ``coverage_metrics`` reads of a scene (``voar.kernels.scene.Scene``)."""

    @property
    def area_m2(self) -> npt.NDArray[np.float64]: ...

    @property
    def weight(self) -> npt.NDArray[np.float64]: ...

    @property
    def min_views(self) -> int: ...


def coverage_metrics(views: npt.NDArray[np.int32], scene: CoverageScene) -> dict[str, float]:
    """Coverage and functional coverage, area-weighted and by count, as plain floats."""
    out = np.zeros(6)
    coverage(views, scene.area_m2, scene.weight, scene.min_views, out)
    seen_a, func_a, total_a, seen_n, func_n, total_n = (float(v) for v in out)
    return {
        "coverage": seen_a / total_a if total_a else 0.0,
        "functional_coverage": func_a / total_a if total_a else 0.0,
        "coverage_count": seen_n / total_n if total_n else 0.0,
        "functional_coverage_count": func_n / total_n if total_n else 0.0,
    }
