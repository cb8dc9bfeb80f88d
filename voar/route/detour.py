"""Legs that fly around private zones: shortest paths around polygons in the horizontal plane.

A leg whose straight line passes over a zone's interior is replaced by the shortest polyline
from its start to its end that does not: the shortest path among polygonal obstacles runs
through obstacle corners (a visibility graph), so the corners of the zones, pushed ``margin_m``
outwards (mitred, so a rectangle keeps four corners), are the graph's nodes.  A leg along a
zone's edge or touching a corner is not over the zone.  Holes in a zone are filled: the route
never threads through them.
"""

from __future__ import annotations

import numpy as np
import shapely
from scipy.sparse.csgraph import shortest_path

#: How far the corners the route turns at stand off the zones, metres.
CORNER_MARGIN_M = 1.0


class Detours:
    """Shortest horizontal paths around ``zones`` (a shapely geometry in local metres)."""

    def __init__(self, zones: shapely.Geometry, margin_m: float = CORNER_MARGIN_M) -> None:
        parts = getattr(zones, "geoms", [zones])
        self.core = shapely.union_all([shapely.Polygon(p.exterior) for p in parts])
        shapely.prepare(self.core)
        grown = shapely.buffer(self.core, margin_m, join_style="mitre")
        corners = [np.asarray(p.exterior.coords)[:-1] for p in getattr(grown, "geoms", [grown])]
        self.corners = np.vstack(corners)
        n = len(self.corners)
        i, j = np.triu_indices(n, 1)
        seen = ~self.over(self.corners[i], self.corners[j])
        length = np.linalg.norm(self.corners[i] - self.corners[j], axis=1)
        graph = np.zeros((n, n))
        graph[i[seen], j[seen]] = length[seen]
        graph[j[seen], i[seen]] = length[seen]
        self.dist, self.pred = shortest_path(graph, directed=False, return_predecessors=True)

    def over(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Whether straight legs pass over a zone's interior along more than a touch."""
        a, b = np.atleast_2d(a), np.atleast_2d(b)
        lines = shapely.linestrings(np.stack([a[:, :2], b[:, :2]], axis=1))
        inside = shapely.intersection(lines, self.core)
        boundary = shapely.intersection(inside, self.core.boundary)
        return shapely.length(inside) - shapely.length(boundary) > 1e-6

    def path(self, a: np.ndarray, b: np.ndarray) -> np.ndarray | None:
        """The corners (k, 2) a leg a -> b turns at to keep off the zones, in order (None: it
        cannot, e.g. when an end lies inside a zone)."""
        a, b = np.asarray(a[:2], float), np.asarray(b[:2], float)
        n = len(self.corners)
        from_a = ~self.over(np.repeat(a[None], n, axis=0), self.corners)
        to_b = ~self.over(self.corners, np.repeat(b[None], n, axis=0))
        if not from_a.any() or not to_b.any():
            return None
        da = np.where(from_a, np.linalg.norm(self.corners - a, axis=1), np.inf)
        db = np.where(to_b, np.linalg.norm(self.corners - b, axis=1), np.inf)
        total = da[:, None] + self.dist + db[None, :]
        u, v = np.unravel_index(np.argmin(total), total.shape)
        if not np.isfinite(total[u, v]):
            return None
        chain: list[int] = [int(v)]
        while chain[-1] != u:
            chain.append(int(self.pred[u, chain[-1]]))
        return self.corners[chain[::-1]]


def polyline_length(points: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(points[:, :2], axis=0), axis=1).sum())
