"""Camera-network fitness (thesis eq. 3.2) and coverage from per-camera visibility.

For every sample i with weight w_i > 0 seen by N_i >= m cameras (m = ``min_views``, 3 in the
thesis, "more than two"):

    f += w_i * ((min(N_i, cap) - (m - 1)) + number of azimuth sectors around i holding a camera)

and for every privacy sample (w_i < 0) seen at all, f += w_i.  With m = 3, w = 1 and no cap this
is eq. 3.2 exactly.  Coverage is the share of (positive-weight) sample area seen at least once;
functional coverage the share seen by at least m cameras; both also as sample counts.

The score is always summed over all samples in scene order, also after an incremental update,
so a network's score does not depend on how it was reached.
"""

from __future__ import annotations

import numpy as np

from voar.kernels._jit import jit


@jit
def copy_state(views, sector_counts, occupied):
    """Copies of a network's count arrays, made without holding the GIL."""
    return views.copy(), sector_counts.copy(), occupied.copy()


@jit
def add_views(index, sector, sign, views, sector_counts, occupied):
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
def sample_score(w, v, occupied, min_views, views_cap, objective, n_sectors):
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


@jit
def score(views, occupied, weight, min_views, views_cap, objective, n_sectors):
    """The network's fitness summed over all samples in scene order.

    ``objective`` 0 is thesis eq. 3.2 (generalised as in the module docstring).  1 is the
    coverage objective: each view up to ``min_views`` earns 1, reaching ``min_views`` earns
    1 more plus the share of occupied sectors, and further views earn nothing.  It rewards
    the first views of a poorly seen sample, which eq. 3.2 ignores until the third.
    """
    total = 0.0
    for i in range(views.shape[0]):
        total += sample_score(weight[i], views[i], occupied[i], min_views, views_cap, objective, n_sectors)
    return total


@jit
def coverage(views, area, weight, min_views, out):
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


def coverage_metrics(views: np.ndarray, scene) -> dict:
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
