"""A camera network's flight time, estimated fast enough to score every child of a generation.

The route (``voar.route.plan``) solves the photos' order with OR-Tools and lifts legs over the
terrain; that takes seconds.  Inside the search a network needs its flight time in tens of
microseconds, so the estimate here flies the same flight-time model (``FlightModel``:
horizontal and vertical at once, hold, gimbal settle and yaw turn at each photo, take-off and
landing at home) over a tour built by nearest neighbour from home and improved by 2-opt until
no exchange shortens it.  Legs are straight: no lift over the terrain, no battery split.  The
estimate is a pure function of the poses in slot order and of home, so the same network gets
the same number wherever and whenever it is scored (runs stay reproducible, resumed or not).
``benchmarks/tradeoff.py`` measures it against the real route.

``reference.flight_estimate_s`` is the same algorithm in plain NumPy and Python.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from voar.kernels._jit import jit

#: 2-opt passes at most (each pass tries every exchange once); a pass that finds none stops.
MAX_PASSES = 50


@jit
def leg_costs(
    pos: npt.NDArray[np.float64], yaw: npt.NDArray[np.float64], home: npt.NDArray[np.float64], params: npt.NDArray[np.float64]
) -> npt.NDArray[np.float64]:
    """(n + 1, n + 1) seconds of flying from node i to node j and, for a photo j, the work there.

    Node 0 is home at take-off height, nodes 1..n the photos.  ``params``: speed, climb rate,
    descent rate, yaw rate, photo time (hold + settle), home heading (NaN: the longest turn).
    """
    n = pos.shape[0]
    speed, climb, descent, yaw_rate, photo_s, home_yaw = params[0], params[1], params[2], params[3], params[4], params[5]
    m = n + 1
    x = np.empty(m)
    y = np.empty(m)
    z = np.empty(m)
    h = np.empty(m)
    x[0], y[0], z[0], h[0] = home[0], home[1], home[2], home_yaw
    for i in range(n):
        x[i + 1], y[i + 1], z[i + 1] = pos[i, 0], pos[i, 1], pos[i, 2]
        h[i + 1] = yaw[i] % 360.0
    if not math.isnan(h[0]):
        h[0] = h[0] % 360.0
    cost = np.zeros((m, m))
    for i in range(m):
        for j in range(i + 1, m):
            horizontal = math.sqrt((x[j] - x[i]) ** 2 + (y[j] - y[i]) ** 2) / speed
            dz = z[j] - z[i]
            up = max(horizontal, dz / climb) if dz >= 0.0 else max(horizontal, -dz / descent)
            down = max(horizontal, dz / descent) if dz >= 0.0 else max(horizontal, -dz / climb)
            if math.isnan(h[i]):
                turn = 180.0
            else:
                turn = abs(h[j] - h[i])
                if turn > 180.0:
                    turn = 360.0 - turn
            work = photo_s + turn / yaw_rate
            cost[i, j] = up + work  # j is a photo (j > i >= 0)
            cost[j, i] = down + (work if i > 0 else 0.0)
    return cost


@jit
def nearest_neighbour(cost: npt.NDArray[np.float64]) -> npt.NDArray[np.int64]:
    """Tour (closed, from node 0) that always flies to the cheapest unvisited node next."""
    m = cost.shape[0]
    tour = np.empty(m, np.int64)
    seen = np.zeros(m, np.bool_)
    tour[0] = 0
    seen[0] = True
    for p in range(1, m):
        here = tour[p - 1]
        best, best_c = -1, math.inf
        for j in range(m):
            if not seen[j] and cost[here, j] < best_c:
                best, best_c = j, cost[here, j]
        tour[p] = best
        seen[best] = True
    return tour


@jit
def two_opt(tour: npt.NDArray[np.int64], cost: npt.NDArray[np.float64]) -> npt.NDArray[np.int64]:
    """Improve a closed tour in place by reversing segments, judged on the symmetric part of
    ``cost`` (a reversed segment is flown backwards), until a pass finds no gain."""
    m = tour.shape[0]
    sym = cost + cost.T
    for _ in range(MAX_PASSES):
        improved = False
        for i in range(m - 1):
            a, b = tour[i], tour[i + 1]
            for k in range(i + 2, m):
                c = tour[k]
                d = tour[(k + 1) % m]
                if d == a:
                    continue
                if sym[a, c] + sym[b, d] < sym[a, b] + sym[c, d] - 1e-9:
                    lo, hi = i + 1, k
                    while lo < hi:
                        tour[lo], tour[hi] = tour[hi], tour[lo]
                        lo += 1
                        hi -= 1
                    b = tour[i + 1]
                    improved = True
        if not improved:
            break
    return tour


@jit
def tour_time(tour: npt.NDArray[np.int64], cost: npt.NDArray[np.float64]) -> float:
    """Seconds of the closed tour flown in its order, and in the reverse order: the shorter."""
    m = tour.shape[0]
    forward = 0.0
    backward = 0.0
    for p in range(m):
        i, j = tour[p], tour[(p + 1) % m]
        forward += cost[i, j]
        backward += cost[j, i]
    return min(forward, backward)


@jit
def flight_estimate_s(
    pos: npt.NDArray[np.float64],
    yaw: npt.NDArray[np.float64],
    home: npt.NDArray[np.float64],
    params: npt.NDArray[np.float64],
    fixed_s: float,
) -> float:
    """Estimated flight time of photos at ``pos`` (n, 3) with headings ``yaw`` (n,), from and
    to ``home`` (3,), seconds; ``fixed_s`` is the take-off and the landing."""
    if pos.shape[0] == 0:
        return 0.0
    cost = leg_costs(pos, yaw, home, params)
    tour = two_opt(nearest_neighbour(cost), cost)
    return tour_time(tour, cost) + fixed_s


@jit
def flight_estimates_s(
    poses: npt.NDArray[np.float64], home: npt.NDArray[np.float64], params: npt.NDArray[np.float64], fixed_s: float
) -> npt.NDArray[np.float64]:
    """``flight_estimate_s`` of each network of ``poses`` (k, n, 5)."""
    out = np.empty(poses.shape[0])
    for k in range(poses.shape[0]):
        out[k] = flight_estimate_s(poses[k, :, :3], poses[k, :, 3], home, params, fixed_s)
    return out
