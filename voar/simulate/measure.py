"""How good a reconstruction is: distances to the true surface, completeness, element sizes.

The judge of ``voar simulate``.  A reconstructed point cloud (COLMAP's, in the site's local
frame) is compared with the :class:`~voar.simulate.scene.TrueScene` it was rendered from:

- :func:`point_to_mesh` — the exact distance from every point to the nearest true triangle;
- :func:`accuracy` — how far the points lie from the surface (mean, median, 95th percentile,
  RMS, and the 95 % interval of the signed error the thesis reports), in total and per class;
- :func:`completeness` — the share of the true surface (by area) that has a reconstructed
  point within 5, 10 and 20 cm;
- :func:`element_lengths` — the thesis' table 5.1: wall lengths and tank diameters measured
  on the cloud, with bootstrap intervals and errors against the truth.

Everything here is plain NumPy/SciPy over plain arrays: no numba (the inputs are a few
million points at most, and the heavy lifting is scipy's k-d tree), no state between calls
beyond the :class:`FaceIndex` a caller may build once and pass to several calls.

Exact point-to-mesh distance
----------------------------
The distance from a point to a triangle is that to its closest point, found by the standard
region test over the triangle's Voronoi regions (vertex, edge, face; Ericson, *Real-Time
Collision Detection*, 2005, §5.1.5).  The nearest triangle is found without trying them all:
each triangle lies inside the ball of radius ``R_f`` (its bounding radius: the farthest vertex
from its centroid) around its centroid ``c_f``, so

    dist(p, f) >= |p - c_f| - R_f.

Faces are grouped by ``R_f`` (each group keeps the largest radius ``R_g`` of its members, so a
few huge wall or ground triangles do not blur the bound for a million small ones) and every
group gets a k-d tree over its centroids.  A point first takes its ``k`` nearest centroids in
each group and the best exact distance ``d`` among them; any other face of the group is at
least ``dist_k - R_g`` away (``dist_k`` the k-th centroid distance), so the answer is proven
when ``dist_k - R_g >= d``.  Where it is not, the point asks the group for every centroid
within ``d + R_g`` — the ball that must hold the nearest triangle's centroid — and tries
those.  Candidates whose own bound ``|p - c_f| - R_f`` already exceeds ``d`` are skipped.
Groups of at most ``DENSE_GROUP`` faces (the few huge triangles) skip the tree: each block of
points bounds all of them at once.  Points and centroids are visited in Morton (Z) order,
which keeps the tree walks in cache.  The result equals a brute-force search over all faces
(up to ties within ``TIE_M``, see :func:`point_to_mesh`).

(The bound needs the farthest vertex from the *centroid*, not the circumradius, whose
circle is centred elsewhere; for an obtuse triangle the two differ.)
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.spatial import cKDTree

from voar.errors import SimulateError
from voar.simulate.scene import CLASS_NAMES, Element, TrueScene

__all__ = [
    "Accuracy",
    "FaceIndex",
    "accuracy",
    "closest_point_on_triangles",
    "completeness",
    "element_lengths",
    "point_to_mesh",
    "sample_surface",
]

#: Nearest centroids a point takes from each face group before proving (or widening) its search;
#: on a regular mesh 8 prove ~96 % of the points near the surface.
KNN = 8
#: Groups of at most this many faces skip the tree: every point bounds every face directly.
DENSE_GROUP = 128
#: Points of one block (neighbours in Morton order) culling a small group's faces together.
DENSE_BLOCK = 1024
#: Unproven points asking a tree for every centroid within their ball, at once.
BALL_CHUNK = 4096
#: Points per chunk of the nearest-face search (bounds the memory of the k-nearest arrays).
POINT_CHUNK = 65_536
#: Point-face pairs evaluated at once (each pair costs ~0.3 kB of temporaries).
PAIR_BATCH = 262_144
#: Slack on every pruning bound, metres: only ever makes the search try a few more faces.
BOUND_SLACK_M = 1e-6
#: Faces whose distances differ by less than this are ties; the tie goes to the face the point
#: lies most squarely in front of (largest |offset from its plane|), so a point beside a wall's
#: top edge is counted on the face it looks at, and the sign follows that face's normal.
TIE_M = 1e-9
#: A face group closes once it holds this share of all faces, or before its bounding radii
#: would span more than a factor of 2**GROUP_SPAN_LEVELS.
GROUP_MIN_SHARE = 1 / 8
GROUP_SPAN_LEVELS = 3
#: A triangle with |ab x ac| below this times its longest edge squared is measured as its
#: three edges (the region test divides by its area).
DEGENERATE_SIN = 1e-12

#: Completeness thresholds (metres) and the least samples every class of the true surface gets.
COMPLETENESS_THRESHOLDS_M = (0.05, 0.10, 0.20)
MIN_CLASS_SAMPLES = 2_000

#: Element measurement (thesis table 5.1), in the field's terms: how far beyond the footprint
#: points are taken, the height band kept (above base + this share of the height, up to this
#: far above the top), the isolated-point filter, and the least points that make a measurement.
ELEMENT_GROW_M = 0.5
ELEMENT_MIN_HEIGHT_SHARE = 0.2
ELEMENT_ABOVE_TOP_M = 0.3
OUTLIER_RADIUS_M = 0.2
OUTLIER_MIN_NEIGHBOURS = 4
ELEMENT_MIN_POINTS = 30
#: Walls: the extremes along the long axis are these quantiles: robust to stray clusters of up
#: to 0.1 % of the points beyond an end, and 2 mm per metre short where a wall's end faces are
#: not in the cloud at all (where they are, the quantile falls among their points).
WALL_END_QUANTILE = 0.001
#: Tanks: the outer radius is this percentile of the radial distances from the fitted centre.
TANK_RADIUS_PERCENTILE = 95.0
BOOTSTRAP_RESAMPLES = 200

STRAIGHT_KINDS = ("wall", "stem-wall", "terrace-wall")
RING_KINDS = ("tank",)


# --- point to mesh ------------------------------------------------------------------------------


class FaceIndex:
    """Search structure for the nearest face of a scene; build once, query many clouds.

    Parameters
    ----------
    scene : TrueScene
        The mesh.  Coordinates are shifted to its vertex centroid internally, so UTM-sized
        local coordinates lose no precision in the differences.

    Attributes
    ----------
    origin : (3,) float64
        The shift subtracted from vertices and query points.
    vertices : (v, 3) float64
        Shifted vertices.
    faces : (f, 3) intp
        Vertex indices.
    centroids : (f, 3) float64
        Shifted face centroids.
    radius_m : (f,) float64
        Bounding radius of each face about its centroid (farthest vertex), slightly inflated.
    degenerate : (f,) bool
        Faces measured as their three edges.
    normals : (f, 3) float64
        ``scene.face_normals()``.
    box : ((3,) float64, (3,) float64)
        Bounds of the centroids (the frame of the Morton order of faces and queries).
    groups : list of (cKDTree, (n_g,) intp face ids, float R_g)
        The face groups; ``R_g`` is the largest ``radius_m`` in the group.
    """

    def __init__(self, scene: TrueScene) -> None:
        faces = np.ascontiguousarray(scene.faces, dtype=np.intp)
        vertices = np.asarray(scene.vertices, dtype=np.float64)
        if faces.ndim != 2 or faces.shape[1] != 3 or faces.shape[0] == 0:
            raise SimulateError(
                f"the true scene has faces of shape {faces.shape}: a mesh to measure against needs at least one (f, 3) triangle."
            )
        if vertices.ndim != 2 or vertices.shape[1] != 3 or not np.all(np.isfinite(vertices)):
            raise SimulateError(f"the true scene's vertices (shape {vertices.shape}) are not finite (v, 3) coordinates: rebuild the scene.")
        if faces.min() < 0 or faces.max() >= vertices.shape[0]:
            raise SimulateError(
                f"the true scene's faces index vertices {faces.min()}..{faces.max()} but it has {vertices.shape[0]}: rebuild the scene."
            )
        self.origin = np.round(vertices.mean(axis=0), 0)
        self.vertices = vertices - self.origin
        self.faces = faces
        a, b, c = (self.vertices[faces[:, i]] for i in range(3))
        self.centroids = (a + b + c) / 3.0
        r2 = np.maximum.reduce([_sqnorm(v - self.centroids) for v in (a, b, c)])
        # Inflated a hair so rounding in the centroid cannot make the bound optimistic.
        self.radius_m = np.sqrt(r2) * (1.0 + 1e-9) + 1e-9
        longest2 = np.maximum.reduce([_sqnorm(b - a), _sqnorm(c - a), _sqnorm(c - b)])
        cross = np.sqrt(_sqnorm(np.cross(b - a, c - a)))
        self.degenerate = cross <= DEGENERATE_SIN * longest2
        self.normals = np.asarray(scene.face_normals(), dtype=np.float64)
        # Trees over centroids in Morton order (and queries in Morton order, see point_to_mesh)
        # keep neighbouring nodes close in memory: three times faster than random order.
        lo, hi = self.centroids.min(axis=0), self.centroids.max(axis=0)
        self.box = (lo, hi)
        code = _morton_codes(self.centroids, lo, hi)
        self.groups = []
        for ids in _face_groups(self.radius_m):
            ids = ids[np.argsort(code[ids], kind="stable")]
            self.groups.append((cKDTree(self.centroids[ids]), ids, float(self.radius_m[ids].max())))

    @property
    def n_faces(self) -> int:
        return int(self.faces.shape[0])


def face_index(scene: TrueScene) -> FaceIndex:
    """The scene's search structure, built once per scene and kept on it (scenes are immutable)."""
    cached = scene.__dict__.get("_face_index")
    if cached is None:
        cached = FaceIndex(scene)
        scene.__dict__["_face_index"] = cached
    return cached


def point_to_mesh(
    scene: TrueScene, points: npt.ArrayLike, index: FaceIndex | None = None
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.int64]]:
    """Exact distance from each point to the nearest triangle of the scene.

    Parameters
    ----------
    scene : TrueScene
        The true surface.
    points : (n, 3) float
        Local metres (the scene's frame).
    index : FaceIndex, optional
        A search structure built from this same ``scene``; pass one to measure several clouds
        without rebuilding it (building costs a few seconds for millions of faces).

    Returns
    -------
    dist : (n,) float64
        Euclidean distance to the nearest triangle, metres (exact: equal to the minimum over
        all faces, see the module docstring).
    signed : (n,) float64
        ``dist`` with the sign of the side of that face's plane the point lies on: positive
        where its normal (``scene.face_normals()``, outwards) points, negative behind it.
        Where several faces are equally near (a point beside an edge) the face the point lies
        most squarely in front of is chosen.
    face : (n,) int64
        Index of that face.

    Raises
    ------
    SimulateError
        If ``points`` is not (n, 3) finite numbers or the scene has no faces.
    """
    pts = _as_points(points, "points")
    index = FaceIndex(scene) if index is None else index
    if index.n_faces != scene.n_faces:
        raise SimulateError(
            f"the face index has {index.n_faces} faces but the scene {scene.n_faces}: build FaceIndex(scene) from the scene being measured."
        )
    n = pts.shape[0]
    dist = np.empty(n)
    offset = np.empty(n)
    face = np.empty(n, dtype=np.int64)
    shifted = pts - index.origin
    order = np.argsort(_morton_codes(shifted, *index.box), kind="stable")
    for start in range(0, n, POINT_CHUNK):
        sel = order[start : start + POINT_CHUNK]
        dist[sel], offset[sel], face[sel] = _nearest_faces(index, shifted[sel])
    signed = np.where(offset < 0.0, -dist, dist)
    return dist, signed, face


def closest_point_on_triangles(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Closest point on each triangle to each point (Ericson 2005, §5.1.5), vectorised.

    Parameters
    ----------
    p, a, b, c : (m, 3) float64
        Points and the triangles' vertices, row by row.

    Returns
    -------
    (m, 3) float64
        The closest points.  Degenerate (zero-area) triangles are not handled here (the
        inside case divides by their area); callers measure those as three segments
        (:class:`FaceIndex` flags them).
    """
    ab = b - a
    ac = c - a
    ap = p - a
    d1, d2 = _dot(ab, ap), _dot(ac, ap)
    bp = p - b
    d3, d4 = _dot(ab, bp), _dot(ac, bp)
    cp = p - c
    d5, d6 = _dot(ab, cp), _dot(ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        # q = a + s ab + t ac; regions from the lowest priority (inside) to the highest (vertex A),
        # each overwriting the ones before, which reproduces Ericson's early returns.
        denom = va + vb + vc
        s, t = vb / denom, vc / denom
        e43, e56 = d4 - d3, d5 - d6
        w = e43 / (e43 + e56)
        m = (va <= 0) & (e43 >= 0) & (e56 >= 0)  # edge BC
        s, t = np.where(m, 1.0 - w, s), np.where(m, w, t)
        w = d2 / (d2 - d6)
        m = (vb <= 0) & (d2 >= 0) & (d6 <= 0)  # edge AC
        s, t = np.where(m, 0.0, s), np.where(m, w, t)
        m = (d6 >= 0) & (d5 <= d6)  # vertex C
        s, t = np.where(m, 0.0, s), np.where(m, 1.0, t)
        w = d1 / (d1 - d3)
        m = (vc <= 0) & (d1 >= 0) & (d3 <= 0)  # edge AB
        s, t = np.where(m, w, s), np.where(m, 0.0, t)
        m = (d3 >= 0) & (d4 <= d3)  # vertex B
        s, t = np.where(m, 1.0, s), np.where(m, 0.0, t)
        m = (d1 <= 0) & (d2 <= 0)  # vertex A
        s, t = np.where(m, 0.0, s), np.where(m, 0.0, t)
    return a + s[:, None] * ab + t[:, None] * ac


def _nearest_faces(
    index: FaceIndex, p: npt.NDArray[np.float64]
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.int64]]:
    """Nearest face of each (shifted) point of one chunk: (dist, plane offset, face), each (m,)."""
    m = p.shape[0]
    best = _Best(m)
    rows_all = np.arange(m)
    trees = [(tree, ids, r) for tree, ids, r in index.groups if ids.shape[0] > DENSE_GROUP]
    knn = []
    for tree, ids, _ in trees:
        k = min(KNN, ids.shape[0])
        dc, li = tree.query(p, k=k, workers=-1)
        dc, li = dc.reshape(m, k), li.reshape(m, k)
        fid = ids[li]
        knn.append((dc, fid))
        # The nearest centroid of every group gives a first, usually excellent, bound.
        best.offer(rows_all, fid[:, 0], *_pair_distance(index, p, fid[:, 0]))
    for dc, fid in knn:
        lower = dc[:, 1:] - index.radius_m[fid[:, 1:]]
        rows, cols = np.nonzero(lower <= best.dist[:, None] + BOUND_SLACK_M)
        _offer_pairs(index, p, best, rows, fid[rows, cols + 1])
    for ids in (ids for _, ids, _ in index.groups if ids.shape[0] <= DENSE_GROUP):
        _search_dense(index, p, best, ids)
    for (tree, ids, r_group), (dc, _) in zip(trees, knn):
        if dc.shape[1] == ids.shape[0]:
            continue  # every face of the group was a candidate
        # Unproven: the k-th centroid is near enough that a face beyond it might still be closer.
        open_ = np.nonzero(dc[:, -1] - r_group <= best.dist + BOUND_SLACK_M)[0]
        for start in range(0, open_.shape[0], BALL_CHUNK):
            sub = open_[start : start + BALL_CHUNK]
            found = tree.query_ball_point(p[sub], best.dist[sub] + r_group + BOUND_SLACK_M, return_sorted=False, workers=-1)
            counts = np.fromiter(map(len, found), dtype=np.intp, count=sub.shape[0])
            local = np.fromiter(itertools.chain.from_iterable(found), dtype=np.intp, count=int(counts.sum()))
            rows = np.repeat(sub, counts)
            fids = ids[local]
            lower = np.sqrt(_sqnorm(p[rows] - index.centroids[fids])) - index.radius_m[fids]
            keep = lower <= best.dist[rows] + BOUND_SLACK_M
            _offer_pairs(index, p, best, rows[keep], fids[keep])
    return best.dist, best.offset, best.face


def _search_dense(index: FaceIndex, p: np.ndarray, best: _Best, ids: np.ndarray) -> None:
    """Try a small face group on every point, a block of neighbouring points at a time.

    The points arrive in Morton order, so a block of them fills a small box; faces whose
    bounding sphere is farther from the box than the block's worst current distance cannot
    win anywhere in it and are skipped before any per-point work.
    """
    c, r = index.centroids[ids], index.radius_m[ids]
    for start in range(0, p.shape[0], DENSE_BLOCK):
        pb = p[start : start + DENSE_BLOCK]
        lo, hi = pb.min(axis=0), pb.max(axis=0)
        gap = np.maximum(np.maximum(lo - c, c - hi), 0.0)
        alive = np.sqrt(_sqnorm(gap)) - r <= best.dist[start : start + DENSE_BLOCK].max() + BOUND_SLACK_M
        if not alive.any():
            continue
        sub = ids[alive]
        lower = _dense_lower_bounds(index, pb, sub)
        rows = np.arange(pb.shape[0])
        first = np.argmin(lower, axis=1)
        best.offer(rows + start, sub[first], *_pair_distance(index, pb, sub[first]))
        lower[rows, first] = np.inf
        rows, cols = np.nonzero(lower <= best.dist[start : start + DENSE_BLOCK, None] + BOUND_SLACK_M)
        _offer_pairs(index, p, best, rows + start, sub[cols])


def _dense_lower_bounds(index: FaceIndex, p: np.ndarray, ids: np.ndarray) -> np.ndarray:
    """(m, n_g) lower bounds |p - c_f| - R_f of every point to every face of a small group.

    |p - c|^2 is expanded as |p|^2 + |c|^2 - 2 p.c (one matrix product) about the chunk's
    mean, and lowered by a bound on its rounding error, so the result stays a lower bound.
    """
    centre = p.mean(axis=0)
    pc = p - centre
    cc = index.centroids[ids] - centre
    pp, ccn = _sqnorm(pc), _sqnorm(cc)
    scale = pp[:, None] + ccn[None, :]
    d2 = scale - 2.0 * (pc @ cc.T)
    d2 -= 1e-14 * scale
    return np.sqrt(np.maximum(d2, 0.0)) - index.radius_m[ids]


class _Best:
    """Running nearest face per point, with the tie rule of :func:`point_to_mesh`."""

    def __init__(self, m: int) -> None:
        self.dist = np.full(m, np.inf)
        self.offset = np.zeros(m)
        self.face = np.full(m, -1, dtype=np.int64)

    def offer(
        self, rows: npt.NDArray[np.intp], fids: npt.NDArray[np.intp], dist: npt.NDArray[np.float64], offset: npt.NDArray[np.float64]
    ) -> None:
        """Offer candidates; ``rows`` may repeat (the best per row wins)."""
        if rows.shape[0] == 0:
            return
        order = np.argsort(rows, kind="stable")
        rows, fids, dist, offset = rows[order], fids[order], dist[order], offset[order]
        starts = np.flatnonzero(np.r_[True, rows[1:] != rows[:-1]])
        group = np.repeat(np.arange(starts.shape[0]), np.diff(np.r_[starts, rows.shape[0]]))
        low = np.minimum.reduceat(dist, starts)
        # Among the candidates tied with a row's minimum, the largest |plane offset| wins.
        key = np.where(dist <= low[group] + TIE_M, np.abs(offset), -1.0)
        pick = np.lexsort((-key, group))[starts]
        rows, fids, dist, offset = rows[pick], fids[pick], dist[pick], offset[pick]
        cur = self.dist[rows]
        better = (dist < cur - TIE_M) | ((dist <= cur + TIE_M) & (np.abs(offset) > np.abs(self.offset[rows])))
        rows = rows[better]
        self.dist[rows], self.offset[rows], self.face[rows] = dist[better], offset[better], fids[better]


def _offer_pairs(index: FaceIndex, p: np.ndarray, best: _Best, rows: np.ndarray, fids: np.ndarray) -> None:
    for start in range(0, rows.shape[0], PAIR_BATCH):
        r, f = rows[start : start + PAIR_BATCH], fids[start : start + PAIR_BATCH]
        best.offer(r, f, *_pair_distance(index, p[r], f))


def _pair_distance(index: FaceIndex, p: np.ndarray, fids: np.ndarray) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Distance from p[i] to face fids[i], and p[i]'s offset from that face's plane; each (m,)."""
    tri = index.faces[fids]
    a, b, c = (index.vertices[tri[:, i]] for i in range(3))
    q = closest_point_on_triangles(p, a, b, c)
    dist = np.sqrt(_sqnorm(p - q))
    bad = index.degenerate[fids]
    if bad.any():
        pb = p[bad]
        dist[bad] = np.sqrt(
            np.minimum.reduce(
                [
                    _segment_sqdist(pb, a[bad], b[bad]),
                    _segment_sqdist(pb, b[bad], c[bad]),
                    _segment_sqdist(pb, c[bad], a[bad]),
                ]
            )
        )
    offset = _dot(index.normals[fids], p - a)
    return dist, offset


def _morton_codes(xyz: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(n,) uint64 Z-order codes of (n, 3) points quantised to 21 bits per axis over [lo, hi].

    Points outside the box are clamped to it; only the order matters (memory locality).
    """
    span = np.where(hi > lo, hi - lo, 1.0)
    q = np.clip((xyz - lo) / span * 2097151.0, 0.0, 2097151.0).astype(np.uint64)
    code = np.zeros(xyz.shape[0], dtype=np.uint64)
    for axis in range(3):
        v = q[:, axis]
        # Spread the 21 bits of v to every third bit (the standard magic-number interleave).
        v = (v | (v << np.uint64(32))) & np.uint64(0x1F00000000FFFF)
        v = (v | (v << np.uint64(16))) & np.uint64(0x1F0000FF0000FF)
        v = (v | (v << np.uint64(8))) & np.uint64(0x100F00F00F00F00F)
        v = (v | (v << np.uint64(4))) & np.uint64(0x10C30C30C30C30C3)
        v = (v | (v << np.uint64(2))) & np.uint64(0x1249249249249249)
        code |= v << np.uint64(axis)
    return code


def _segment_sqdist(p: npt.NDArray[np.float64], a: npt.NDArray[np.float64], b: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    ab = b - a
    length2 = _sqnorm(ab)
    t = np.clip(_dot(p - a, ab) / np.where(length2 > 0, length2, 1.0), 0.0, 1.0)
    return _sqnorm(p - (a + t[:, None] * ab))


def _face_groups(radius_m: np.ndarray) -> list[np.ndarray]:
    """Face ids grouped by bounding radius (ascending); see the module docstring."""
    level = np.floor(np.log2(np.maximum(radius_m, 1e-12))).astype(np.int64)
    order = np.argsort(level, kind="stable")
    levels, starts = np.unique(level[order], return_index=True)
    bounds = np.r_[starts, order.shape[0]]
    min_size = max(4 * KNN, int(math.ceil(GROUP_MIN_SHARE * order.shape[0])))
    groups, first, lo = [], 0, levels[0]
    for i in range(levels.shape[0]):
        count = bounds[i + 1] - bounds[first]
        last = i + 1 == levels.shape[0]
        # Close the group when it is big enough, or before it would span too many octaves.
        if last or count >= min_size or levels[i + 1] >= lo + GROUP_SPAN_LEVELS:
            groups.append(np.sort(order[bounds[first] : bounds[i + 1]]))
            first = i + 1
            lo = levels[i + 1] if not last else lo
    return groups


# --- surface sampling ---------------------------------------------------------------------------


def sample_surface(scene: TrueScene, n: int, seed: int, in_aoi_only: bool = True) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64]]:
    """Area-uniform random points on the scene's faces.

    Parameters
    ----------
    scene : TrueScene
        The surface.
    n : int
        Number of points.
    seed : int
        Seed of ``np.random.default_rng``; the same seed gives the same points.
    in_aoi_only : bool
        Sample only the faces in the AOI (``scene.in_aoi``), as completeness counts them.

    Returns
    -------
    points : (n, 3) float64
        Local metres.
    face : (n,) int64
        The face each point lies on.

    Raises
    ------
    SimulateError
        If ``n`` is negative or no face (in the AOI) has any area.
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
        raise SimulateError(f"n is {n!r}: give a whole number of points of at least 0.")
    mask = np.asarray(scene.in_aoi, dtype=bool) if in_aoi_only else np.ones(scene.n_faces, dtype=bool)
    return _sample_faces(scene, np.flatnonzero(mask), int(n), np.random.default_rng(seed))


def _sample_faces(
    scene: TrueScene, ids: npt.NDArray[np.intp], n: int, rng: np.random.Generator
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64]]:
    areas = scene.face_areas()[ids] if ids.shape[0] else np.zeros(0)
    total = float(areas.sum())
    if not total > 0.0:
        raise SimulateError(
            f"the {ids.shape[0]:,} faces to sample have no area: the true scene has no surface "
            "there (check that the AOI overlaps the scene)."
        )
    cum = np.cumsum(areas)
    # side="right" never lands on a zero-area face.
    pick = np.minimum(np.searchsorted(cum, rng.random(n) * cum[-1], side="right"), ids.shape[0] - 1)
    face = ids[pick].astype(np.int64)
    r = rng.random((n, 2))
    # Uniform on a triangle: sqrt(r1) picks the distance from vertex a (Osada et al. 2002, eq. 1).
    s1 = np.sqrt(r[:, 0])
    v = np.asarray(scene.vertices, dtype=np.float64)
    tri = np.asarray(scene.faces)[face]
    pts = (1.0 - s1)[:, None] * v[tri[:, 0]] + (s1 * (1.0 - r[:, 1]))[:, None] * v[tri[:, 1]] + (s1 * r[:, 1])[:, None] * v[tri[:, 2]]
    return pts, face


# --- accuracy -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Accuracy:
    """The result of :func:`accuracy`.

    Attributes
    ----------
    summary : dict
        JSON-ready statistics (see :func:`accuracy`).
    dist_m : (n,) float64
        Unsigned distance of every input point to the true surface.
    signed_m : (n,) float64
        Signed distance (positive in front of the nearest face).
    face : (n,) int64
        Nearest face of every point.
    kept : (n,) bool
        Points whose nearest face is in the AOI and of a measured class (not an occluder such
        as a tree): the ones the summary counts.
    """

    summary: dict
    dist_m: np.ndarray
    signed_m: np.ndarray
    face: np.ndarray
    kept: np.ndarray


def accuracy(scene: TrueScene, points: np.ndarray, index: FaceIndex | None = None) -> Accuracy:
    """How far the reconstructed points lie from the true surface.

    Points whose nearest face is outside the AOI, or on an occluder (a tree: no surface the
    survey is judged on), are dropped (counted in ``n_dropped``, the occluders' also in
    ``n_on_occluders``): a point on a tree is neither an error nor a credit.

    Parameters
    ----------
    scene : TrueScene
        The true surface.
    points : (n, 3) float
        Reconstructed points, local metres.
    index : FaceIndex, optional
        Reused search structure of ``scene``.

    Returns
    -------
    Accuracy
        Per-point arrays and ``summary``, a dict with ``n_input``, ``n_points`` (kept),
        ``n_dropped``, ``n_on_occluders``, and over the kept points ``mean_m``, ``median_m``, ``p95_m``, ``rms_m``
        (unsigned distance) and ``interval95_m`` = [2.5th, 97.5th percentile] of the signed
        distance; ``by_class`` maps "ground", "roof", "wall" (class of the nearest face) to
        the same statistics.  With no points the statistics are ``None``.
    """
    pts = _as_points(points, "points")
    if pts.shape[0]:
        dist, signed, face = point_to_mesh(scene, pts, index)
    else:
        dist, signed, face = np.zeros(0), np.zeros(0), np.zeros(0, dtype=np.int64)
    in_aoi = np.asarray(scene.in_aoi, dtype=bool)[face]
    measured = scene.measured()[face]
    kept = in_aoi & measured
    cls = np.asarray(scene.face_class)[face]
    summary = {
        "n_input": int(pts.shape[0]),
        **_distance_stats(dist[kept], signed[kept]),
        "n_dropped": int((~kept).sum()),
        "n_on_occluders": int((in_aoi & ~measured).sum()),
        "by_class": {name: _distance_stats(dist[kept & (cls == code)], signed[kept & (cls == code)]) for code, name in CLASS_NAMES.items()},
    }
    return Accuracy(summary=summary, dist_m=dist, signed_m=signed, face=face, kept=kept)


def _distance_stats(dist: np.ndarray, signed: np.ndarray) -> dict:
    if dist.shape[0] == 0:
        return {"n_points": 0, "mean_m": None, "median_m": None, "p95_m": None, "rms_m": None, "interval95_m": None}
    lo, hi = np.percentile(signed, [2.5, 97.5])
    return {
        "n_points": int(dist.shape[0]),
        "mean_m": float(dist.mean()),
        "median_m": float(np.median(dist)),
        "p95_m": float(np.percentile(dist, 95.0)),
        "rms_m": float(np.sqrt(np.mean(dist * dist))),
        "interval95_m": [float(lo), float(hi)],
    }


# --- completeness -------------------------------------------------------------------------------


def completeness(
    scene: TrueScene,
    points: np.ndarray,
    thresholds_m: Sequence[float] = COMPLETENESS_THRESHOLDS_M,
    n_samples: int = 200_000,
    seed: int = 0,
    point_class: np.ndarray | None = None,
) -> dict:
    """Share of the true surface in the AOI that has a reconstructed point nearby.

    Only the measured classes count (``CLASS_NAMES``): an occluder's faces (a tree's) are
    neither asked for nor, through ``point_class``, credited.  The surface of each class is
    sampled area-uniformly (every class with area gets at least
    ``min(n_samples, MIN_CLASS_SAMPLES)`` samples, the rest shared by area, so thin wall
    surfaces are not left to chance); a sample is *complete* at a threshold when a
    reconstructed point lies within it, and with ``point_class`` a point of its own class.
    The total share weights the classes by their area.

    Parameters
    ----------
    scene : TrueScene
        The true surface.
    points : (n, 3) float
        Reconstructed points, local metres (any number, none included).
    thresholds_m : sequence of float
        Distances, metres; keyed as e.g. ``"5cm"``.
    n_samples : int
        Samples of the true surface, about (see above).
    seed : int
        Seed of the sampling.
    point_class : (n,) int, optional
        Class code of each point's nearest true face (``accuracy``'s ``face``).  Without it,
        the ground's points at a wall's foot and the roof's at its top count toward the wall:
        on a 4 m wall a model with no wall point at all is then 5 % complete within 10 cm.

    Returns
    -------
    dict
        ``{"thresholds_m": [...], "n_samples": int, "area_m2": float, "5cm": share, ...,
        "by_class": {"ground": {"area_m2", "n_samples", "5cm", ...}, "roof": ..., "wall": ...}}``;
        shares in [0, 1] (area shares), ``None`` for a class with no area in the AOI.

    Raises
    ------
    SimulateError
        If a threshold is not a positive number, or the AOI holds no true surface.
    """
    pts = _as_points(points, "points")
    thresholds = [float(t) for t in thresholds_m]
    if not thresholds or not all(math.isfinite(t) and t > 0 for t in thresholds):
        raise SimulateError(f"thresholds_m is {list(thresholds_m)!r}: give one or more positive distances in metres.")
    if isinstance(n_samples, bool) or not isinstance(n_samples, (int, np.integer)) or n_samples < 1:
        raise SimulateError(f"n_samples is {n_samples!r}: give a whole number of samples of at least 1.")
    keys = [_threshold_key(t) for t in thresholds]
    in_aoi = np.asarray(scene.in_aoi, dtype=bool)
    cls = np.asarray(scene.face_class)
    areas = scene.face_areas()
    class_area = {code: float(areas[in_aoi & (cls == code)].sum()) for code in CLASS_NAMES}
    total_area = sum(class_area.values())
    if not total_area > 0.0:
        raise SimulateError("the AOI holds no true surface (no face with area): check the scene and the AOI.")
    if point_class is not None:
        point_class = np.asarray(point_class)
        if point_class.shape != (pts.shape[0],):
            raise SimulateError(f"point_class has shape {point_class.shape}: give one class code per point ({pts.shape[0]}).")
    rng = np.random.default_rng(seed)
    by_class, total = {}, np.zeros(len(thresholds))
    for code, name in CLASS_NAMES.items():
        area = class_area[code]
        if not area > 0.0:
            by_class[name] = {"area_m2": 0.0, "n_samples": 0, **{k: None for k in keys}}
            continue
        n_c = max(int(round(n_samples * area / total_area)), min(int(n_samples), MIN_CLASS_SAMPLES))
        samples, _ = _sample_faces(scene, np.flatnonzero(in_aoi & (cls == code)), n_c, rng)
        own = pts if point_class is None else pts[point_class == code]
        tree = cKDTree(own) if own.shape[0] else None
        if tree is None:
            shares = np.zeros(len(thresholds))
        else:
            near, _ = tree.query(samples, k=1, distance_upper_bound=max(thresholds))
            shares = np.array([float(np.mean(near <= t)) for t in thresholds])
        total += shares * area / total_area
        by_class[name] = {"area_m2": area, "n_samples": n_c, **{k: float(s) for k, s in zip(keys, shares)}}
    return {
        "thresholds_m": thresholds,
        "n_samples": int(sum(int(c["n_samples"] or 0) for c in by_class.values())),
        "area_m2": total_area,
        **{k: float(min(1.0, s)) for k, s in zip(keys, total)},
        "by_class": by_class,
    }


def _threshold_key(t_m: float) -> str:
    return f"{t_m * 100.0:g}cm"


# --- element lengths (thesis table 5.1) ---------------------------------------------------------


def element_lengths(
    elements: Iterable[Element],
    points: np.ndarray,
    seed: int = 0,
    *,
    n_boot: int = BOOTSTRAP_RESAMPLES,
    min_points: int = ELEMENT_MIN_POINTS,
    outlier_radius_m: float = OUTLIER_RADIUS_M,
    outlier_min_neighbours: int = OUTLIER_MIN_NEIGHBOURS,
) -> list[dict]:
    """Measure every element on the reconstructed cloud, as the thesis' table 5.1 does.

    Each element's points are picked with what a surveyor would know in the field: inside its
    footprint grown by ``ELEMENT_GROW_M`` (a wall's rectangle, a tank's ring), between its base
    plus ``ELEMENT_MIN_HEIGHT_SHARE`` of its height (so the ground beside it is left out) and
    ``ELEMENT_ABOVE_TOP_M`` above its top.  Points with fewer than ``outlier_min_neighbours``
    others within ``outlier_radius_m`` are dropped.  Then

    - walls and stem walls: the length is the extent along the long axis, between the
      ``WALL_END_QUANTILE`` and ``1 - WALL_END_QUANTILE`` quantiles;
    - tanks: the centre from an algebraic circle fit (Kåsa 1976: least squares on
      ``x^2 + y^2 = 2 a x + 2 b y + c``), the outer diameter twice the
      ``TANK_RADIUS_PERCENTILE`` percentile of the radial distances from it.

    The 95 % interval is the 2.5th-97.5th percentile of the measurement over ``n_boot``
    bootstrap resamples of the points.  It covers the sampling of the points, not the cloud's
    noise, which the extremes include: with noise sigma along the axis a length comes out
    about 3 sigma long where the end faces are in the cloud (a tank's diameter 2.5 sigma), and
    0.2 % short where a wall's end faces are missing.

    Parameters
    ----------
    elements : sequence of Element
        The structures (``scene.elements``).
    points : (n, 3) float
        Reconstructed points, local metres.
    seed : int
        Seed of the bootstrap.
    n_boot : int
        Bootstrap resamples.
    min_points : int
        Fewer points than this (after filtering) and the element is "not reconstructed".
    outlier_radius_m, outlier_min_neighbours : float, int
        The isolated-point filter.

    Returns
    -------
    list of dict
        One row per element, in order: ``name``, ``kind``, ``truth_m`` (``length_m``),
        ``truth_cm``, ``measured_m`` (``None`` when not reconstructed), ``interval95_m``
        ([lo, hi] or ``None``), ``error_pct`` (100 (measured - truth) / truth),
        ``interval95_pct`` (the interval as errors), ``error_vs_truth_cm_pct`` (against
        ``truth_cm`` when set, else ``None``), ``n_points`` (used), ``n_selected`` (before
        the outlier filter) and ``status``: "measured", "not reconstructed" (fewer than
        ``min_points``) or "off footprint".

    Raises
    ------
    SimulateError
        If an element has an unknown kind or a non-positive size, or the points are not (n, 3).
    """
    pts = _as_points(points, "points")
    rng = np.random.default_rng(seed)
    tree = cKDTree(pts[:, :2]) if pts.shape[0] else None
    rows = []
    for element in elements:
        _check_element(element)
        selected = _element_points(element, pts, tree)
        kept = _drop_isolated(selected, outlier_radius_m, outlier_min_neighbours)
        measured, interval, status = None, None, "not reconstructed"
        ring = element.kind in RING_KINDS
        if kept.shape[0] >= max(1, min_points):
            status = "measured"
            if ring and math.hypot(*_kasa_centre(kept[:, :2] - np.asarray(element.centre_xy))) > ELEMENT_GROW_M:
                # The points make a circle, but not where the tank is: another structure, or a
                # reconstruction shifted off the site; measuring it would flatter the model.
                status = "off footprint"
        if status == "measured":
            measure = _measure_ring if ring else _measure_straight
            measured = measure(element, kept)
            boots = [measure(element, kept[rng.integers(0, kept.shape[0], kept.shape[0])]) for _ in range(n_boot)]
            interval = [float(v) for v in np.percentile(boots, [2.5, 97.5])] if n_boot > 0 else None
        truth = float(element.length_m)
        rows.append(
            {
                "name": element.name,
                "kind": element.kind,
                "truth_m": truth,
                "truth_cm": None if element.truth_cm is None else float(element.truth_cm),
                "measured_m": None if measured is None else float(measured),
                "interval95_m": interval,
                "error_pct": None if measured is None else _pct(measured, truth),
                "interval95_pct": None if interval is None else [_pct(v, truth) for v in interval],
                "error_vs_truth_cm_pct": (
                    None if measured is None or element.truth_cm is None else _pct(measured, element.truth_cm / 100.0)
                ),
                "n_points": int(kept.shape[0]),
                "n_selected": int(selected.shape[0]),
                "status": status,
            }
        )
    return rows


def _check_element(element: Element) -> None:
    if element.kind not in STRAIGHT_KINDS + RING_KINDS:
        raise SimulateError(
            f"element {element.name!r} has kind {element.kind!r}: measurable kinds are {', '.join(STRAIGHT_KINDS + RING_KINDS)}."
        )
    if not (element.length_m > 0 and element.thickness_m > 0 and element.top_m > element.base_m):
        raise SimulateError(
            f"element {element.name!r} has length {element.length_m!r} m, thickness {element.thickness_m!r} m and "
            f"base/top {element.base_m!r}/{element.top_m!r} m: sizes must be positive and the top above the base."
        )


def _axes(element: Element) -> tuple[np.ndarray, np.ndarray]:
    """Unit vectors of a wall's long axis (bearing clockwise from north) and across it."""
    b = math.radians(element.angle_deg)
    return np.array([math.sin(b), math.cos(b)]), np.array([math.cos(b), -math.sin(b)])


def _element_points(element: Element, pts: np.ndarray, tree: cKDTree | None) -> np.ndarray:
    """The points an element's field footprint and height band pick, (k, 3)."""
    if tree is None:
        return np.zeros((0, 3))
    centre = np.asarray(element.centre_xy, dtype=np.float64)
    grow = ELEMENT_GROW_M
    ring = element.kind in RING_KINDS
    half_l, half_t = element.length_m / 2.0 + grow, element.thickness_m / 2.0 + grow
    reach = half_l if ring else math.hypot(half_l, half_t)
    near = np.asarray(tree.query_ball_point(centre, reach), dtype=np.intp)
    p = pts[np.sort(near)]
    rel = p[:, :2] - centre
    if ring:
        r = np.sqrt(_sqnorm(rel))
        # The ring's footprint is an annulus: debris or water inside the tank is not its wall.
        inside = r >= element.length_m / 2.0 - element.thickness_m - grow
    else:
        u, v = _axes(element)
        inside = (np.abs(rel @ u) <= half_l) & (np.abs(rel @ v) <= half_t)
    lo = element.base_m + ELEMENT_MIN_HEIGHT_SHARE * (element.top_m - element.base_m)
    band = (p[:, 2] >= lo) & (p[:, 2] <= element.top_m + ELEMENT_ABOVE_TOP_M)
    return p[inside & band]


def _drop_isolated(p: np.ndarray, radius_m: float, min_neighbours: int) -> np.ndarray:
    """Keep points with at least ``min_neighbours`` others within ``radius_m`` (3D)."""
    if p.shape[0] == 0 or min_neighbours <= 0:
        return p
    if p.shape[0] <= min_neighbours:
        return p[:0]
    k = min_neighbours + 1  # the point itself comes first
    dist, _ = cKDTree(p).query(p, k=k, distance_upper_bound=radius_m)
    return p[np.isfinite(dist[:, -1])]


def _measure_straight(element: Element, p: np.ndarray) -> float:
    u, _ = _axes(element)
    along = (p[:, :2] - np.asarray(element.centre_xy)) @ u
    lo, hi = np.quantile(along, [WALL_END_QUANTILE, 1.0 - WALL_END_QUANTILE])
    return float(hi - lo)


def _measure_ring(element: Element, p: np.ndarray) -> float:
    centre = _kasa_centre(p[:, :2] - np.asarray(element.centre_xy))
    r = np.sqrt(_sqnorm(p[:, :2] - np.asarray(element.centre_xy) - centre))
    return float(2.0 * np.percentile(r, TANK_RADIUS_PERCENTILE))


def _kasa_centre(xy: np.ndarray) -> np.ndarray:
    """Centre of the algebraic least-squares circle through (m, 2) points (Kåsa 1976)."""
    a = np.column_stack([2.0 * xy, np.ones(xy.shape[0])])
    sol, *_ = np.linalg.lstsq(a, _sqnorm(xy), rcond=None)
    return sol[:2]


def _pct(value: float, truth: float) -> float:
    return float(100.0 * (value - truth) / truth)


# --- helpers ------------------------------------------------------------------------------------


def _as_points(points: npt.ArrayLike, name: str) -> npt.NDArray[np.float64]:
    arr = np.asarray(points, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise SimulateError(f"{name} has shape {arr.shape}: pass (n, 3) x, y, z in local metres.")
    if not np.all(np.isfinite(arr)):
        raise SimulateError(f"{name} holds NaN or infinite coordinates: drop them before measuring.")
    return np.ascontiguousarray(arr)


def _dot(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.einsum("ij,ij->i", u, v)


def _sqnorm(u: np.ndarray) -> np.ndarray:
    return np.einsum("ij,ij->i", u, u)
