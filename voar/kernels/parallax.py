"""Views that add no parallax: a sample's views within ``fitness.min_parallax_deg`` of each other count once.

Two photos taken from (nearly) one spot see a point along (nearly) one ray: they fix nothing
that one of them does not, yet a plain view count rewards the second as much as the first.
Here two views of a sample are *alike* when the angle between them, as seen from the sample,
is below the threshold; the views of a sample that are linked by alike pairs (transitively)
form one class, and the sample's effective view count is its number of classes.  So a pose
taken twice counts once, and so do three photos 2 degrees apart.

Only cameras closer together than ``pair_radius_m`` (twice the far limit times the sine of
half the threshold: the widest spacing at which two cameras equally far from a sample can be
alike) are compared.  Cameras farther apart are alike only at the samples on the line through
them (one behind the other on a line of sight), a patch a few degrees wide; they are left
alone.  The rule is order-free, so a network's count does not depend on its cameras' order.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from voar.kernels._jit import jit


def pair_radius_m(far_m: float, min_parallax_deg: float) -> float:
    """Spacing below which two cameras can be alike at a sample within ``far_m`` of both."""
    if min_parallax_deg <= 0.0:
        return 0.0
    return 2.0 * far_m * math.sin(math.radians(min_parallax_deg) / 2.0)


@jit
def _closer(positions: npt.NDArray[np.float64], a: int, b: int, r2: float) -> bool:
    dx = positions[a, 0] - positions[b, 0]
    dy = positions[a, 1] - positions[b, 1]
    dz = positions[a, 2] - positions[b, 2]
    return dx * dx + dy * dy + dz * dz < r2


@jit
def close_pairs(positions: npt.NDArray[np.float64], radius: float) -> npt.NDArray[np.int64]:
    """(k, 2) camera index pairs a < b whose centres are less than ``radius`` apart."""
    n = positions.shape[0]
    r2 = radius * radius
    count = 0
    for a in range(n):
        for b in range(a + 1, n):
            count += _closer(positions, a, b, r2)
    out = np.empty((count, 2), np.int64)
    k = 0
    for a in range(n):
        for b in range(a + 1, n):
            if _closer(positions, a, b, r2):
                out[k, 0], out[k, 1] = a, b
                k += 1
    return out


@jit
def _alike(xyz: npt.NDArray[np.float64], i: int, pa: npt.NDArray[np.float64], pb: npt.NDArray[np.float64], cos_min: float) -> bool:
    """Whether the rays from sample i to camera centres pa and pb are closer than the threshold."""
    ax, ay, az = pa[0] - xyz[i, 0], pa[1] - xyz[i, 1], pa[2] - xyz[i, 2]
    bx, by, bz = pb[0] - xyz[i, 0], pb[1] - xyz[i, 1], pb[2] - xyz[i, 2]
    na = math.sqrt(ax * ax + ay * ay + az * az)
    nb = math.sqrt(bx * bx + by * by + bz * bz)
    if na == 0.0 or nb == 0.0:
        return True
    return (ax * bx + ay * by + az * bz) / (na * nb) > cos_min


@jit
def _pair_edges(
    p: int,
    pairs: npt.NDArray[np.int64],
    positions: npt.NDArray[np.float64],
    index: npt.NDArray[np.int32],
    ptr: npt.NDArray[np.int64],
    xyz: npt.NDArray[np.float64],
    cos_min: float,
    stamp: npt.NDArray[np.int64],
    e: int,
    edges: npt.NDArray[np.int64] | None,
) -> int:
    """Samples where close pair p's views are alike: written as (sample, a, b) rows of
    ``edges`` from row e on (None: only counted); returns e plus their number."""
    a, b = pairs[p, 0], pairs[p, 1]
    for j in range(ptr[a], ptr[a + 1]):
        stamp[index[j]] = p
    for j in range(ptr[b], ptr[b + 1]):
        i = index[j]
        if stamp[i] == p and _alike(xyz, i, positions[a], positions[b], cos_min):
            if edges is not None:
                edges[e, 0], edges[e, 1], edges[e, 2] = i, a, b
            e += 1
    for j in range(ptr[a], ptr[a + 1]):
        stamp[index[j]] = -1
    return e


@jit
def redundant_views(
    positions: npt.NDArray[np.float64],
    pairs: npt.NDArray[np.int64],
    index: npt.NDArray[np.int32],
    ptr: npt.NDArray[np.int64],
    xyz: npt.NDArray[np.float64],
    cos_min: float,
    stamp: npt.NDArray[np.int64],
    redundant: npt.NDArray[np.int32],
) -> int:
    """Add to ``redundant`` (n_samples,) each sample's views minus its classes of alike views.

    Camera k's samples are index[ptr[k]:ptr[k + 1]]; ``pairs`` are ``close_pairs``;
    ``stamp`` (n_samples,) int64 is scratch holding values below 0 on entry (left so).
    """
    n_pairs = pairs.shape[0]
    # Alike (sample, a, b) edges, counted and then filled.
    n_edges = 0
    for p in range(n_pairs):
        n_edges = _pair_edges(p, pairs, positions, index, ptr, xyz, cos_min, stamp, n_edges, None)
    if n_edges == 0:
        return 0
    edges = np.empty((n_edges, 3), np.int64)
    e = 0
    for p in range(n_pairs):
        e = _pair_edges(p, pairs, positions, index, ptr, xyz, cos_min, stamp, e, edges)
    edge_sample, edge_a, edge_b = edges[:, 0], edges[:, 1], edges[:, 2]
    # Per sample, a union-find over its cameras: each union that joins two classes is one
    # view that adds nothing.
    order = np.argsort(edge_sample, kind="mergesort")
    parent = np.arange(positions.shape[0])
    total = 0
    start = 0
    while start < n_edges:
        i = edge_sample[order[start]]
        stop = start
        while stop < n_edges and edge_sample[order[stop]] == i:
            stop += 1
        for q in range(start, stop):
            ra, rb = edge_a[order[q]], edge_b[order[q]]
            while parent[ra] != ra:
                ra = parent[ra]
            while parent[rb] != rb:
                rb = parent[rb]
            if ra != rb:
                parent[max(ra, rb)] = min(ra, rb)
                redundant[i] += 1
                total += 1
        for q in range(start, stop):
            parent[edge_a[order[q]]] = edge_a[order[q]]
            parent[edge_b[order[q]]] = edge_b[order[q]]
        start = stop
    return total


@jit
def any_close(points: npt.NDArray[np.float64], positions: npt.NDArray[np.float64], skip: npt.NDArray[np.int64], radius: float) -> bool:
    """Whether any of ``points`` (k, 3) is closer than ``radius`` to one of ``positions``
    (n, 3) other than the one ``skip[k]`` names (-1: none)."""
    r2 = radius * radius
    for k in range(points.shape[0]):
        for c in range(positions.shape[0]):
            if c == skip[k]:
                continue
            dx = points[k, 0] - positions[c, 0]
            dy = points[k, 1] - positions[c, 1]
            dz = points[k, 2] - positions[c, 2]
            if dx * dx + dy * dy + dz * dz < r2:
                return True
    return False


@jit
def component_of(start: int, positions: npt.NDArray[np.float64], radius: float) -> npt.NDArray[np.int64]:
    """Indices of the cameras linked to ``positions[start]`` by steps shorter than ``radius``
    (itself first): the only cameras whose views a change of camera ``start`` can join."""
    n = positions.shape[0]
    r2 = radius * radius
    inside = np.zeros(n, np.bool_)
    queue = np.empty(n, np.int64)
    inside[start] = True
    queue[0] = start
    head, tail = 0, 1
    while head < tail:
        a = queue[head]
        head += 1
        for b in range(n):
            if inside[b]:
                continue
            dx = positions[a, 0] - positions[b, 0]
            dy = positions[a, 1] - positions[b, 1]
            dz = positions[a, 2] - positions[b, 2]
            if dx * dx + dy * dy + dz * dz < r2:
                inside[b] = True
                queue[tail] = b
                tail += 1
    return queue[:tail].copy()


@jit
def slot_changes_close(poses: npt.NDArray[np.float64], slots: npt.NDArray[np.int64], old: npt.NDArray[np.float64], radius: float) -> bool:
    """Whether a camera changed in one of ``slots`` (its pose before: ``old``) lies closer than
    ``radius`` to another camera, after the change (its new pose among ``poses``) or before it
    (its old pose among the parent's cameras: ``poses`` with ``old`` in ``slots``)."""
    r2 = radius * radius
    n, k = poses.shape[0], slots.shape[0]
    for t in range(k):
        s = slots[t]
        if (
            poses[s, 0] == old[t, 0]
            and poses[s, 1] == old[t, 1]
            and poses[s, 2] == old[t, 2]
            and poses[s, 3] == old[t, 3]
            and poses[s, 4] == old[t, 4]
        ):
            continue
        for j in range(n):
            if j == s:
                continue
            # After: the new pose against the child's cameras.
            dx = poses[s, 0] - poses[j, 0]
            dy = poses[s, 1] - poses[j, 1]
            dz = poses[s, 2] - poses[j, 2]
            if dx * dx + dy * dy + dz * dz < r2:
                return True
            # Before: the old pose against the parent's cameras.
            px, py, pz = poses[j, 0], poses[j, 1], poses[j, 2]
            for u in range(k):
                if slots[u] == j:
                    px, py, pz = old[u, 0], old[u, 1], old[u, 2]
            dx = old[t, 0] - px
            dy = old[t, 1] - py
            dz = old[t, 2] - pz
            if dx * dx + dy * dy + dz * dz < r2:
                return True
    return False
