"""A camera network's flight time, estimated fast enough to score every child of a generation.

The route (``voar.route.plan``) solves the photos' order with OR-Tools and lifts legs over the
terrain; that takes seconds.  Inside the search a network needs its flight time in tens of
microseconds, so the estimate here flies the same flight-time model (these functions, which
``FlightModel`` wraps for the route: S-curve legs, each photo taken on the move or stopped
for, take-off and landing at home) over a tour built by nearest neighbour from home and improved by 2-opt until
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


#: Layout of the ``params`` array the kernels take (``FlightModel.params``).
SPEED, CLIMB, DESCENT, YAW_RATE, GIMBAL_RATE, ACCEL, JERK, SETTLE, HOLD, INTERVAL, ON_THE_MOVE, HOME_YAW, ACCEL_Z, JERK_Z, PASS_MAX = range(
    15
)
N_PARAMS = 15


@jit
def ramp_s(dv: float, accel: float, jerk: float) -> float:
    """Seconds to change speed by ``dv`` (m/s) with acceleration and jerk limited, as an
    S-curve waypoint controller does: ``dv / accel + accel / jerk`` once full acceleration is
    reached, ``2 sqrt(dv / jerk)`` for a change too small to reach it."""
    if dv <= 0.0:
        return 0.0
    if dv >= accel * accel / jerk:
        return dv / accel + accel / jerk
    return 2.0 * math.sqrt(dv / jerk)


@jit
def ramp_m(v0: float, v1: float, accel: float, jerk: float) -> float:
    """Metres flown while changing speed from v0 to v1 (the S-curve is symmetric: the mean speed
    is the mean of the two)."""
    return 0.5 * (v0 + v1) * ramp_s(abs(v1 - v0), accel, jerk)


@jit
def horizontal_s(d: float, v0: float, v1: float, vmax: float, accel: float, jerk: float) -> float:
    """Seconds to fly ``d`` metres entering at ``v0`` and leaving at ``v1``, no faster than
    ``vmax``: up to the fastest speed the distance allows, then down."""
    if d <= 0.0:
        return 0.0
    v0, v1 = min(v0, vmax), min(v1, vmax)
    full = ramp_m(v0, vmax, accel, jerk) + ramp_m(vmax, v1, accel, jerk)
    if full <= d:
        return ramp_s(vmax - v0, accel, jerk) + ramp_s(vmax - v1, accel, jerk) + (d - full) / vmax
    lo = max(v0, v1)
    if ramp_m(v0, lo, accel, jerk) + ramp_m(lo, v1, accel, jerk) >= d:
        # Too short to even reach the faster end's speed: the speed changes evenly along it.
        return 2.0 * d / (v0 + v1)
    hi = vmax
    for _ in range(40):  # the peak speed, by bisection
        mid = 0.5 * (lo + hi)
        if ramp_m(v0, mid, accel, jerk) + ramp_m(mid, v1, accel, jerk) > d:
            hi = mid
        else:
            lo = mid
    return ramp_s(lo - v0, accel, jerk) + ramp_s(lo - v1, accel, jerk)


@jit
def leg_s(d: float, dz: float, v0: float, v1: float, vmax: float, params: npt.NDArray[np.float64]) -> float:
    """A straight leg: ``d`` metres horizontally and ``dz`` vertically flown together, each
    within its own limits, entering at ``v0`` and leaving at ``v1``, no faster than ``vmax``.

    Vertically every leg starts and ends level: the climb or descent speeds up and slows down
    along its own S-curve (``route.accel_z_mps2``, ``route.jerk_z_mps3``), since the height
    between photos that follow the terrain goes up and down."""
    horizontal = horizontal_s(d, v0, v1, vmax, params[ACCEL], params[JERK])
    return max(horizontal, vertical_s(dz, params))


@jit
def vertical_s(dz: float, params: npt.NDArray[np.float64]) -> float:
    """Seconds to climb (``dz`` > 0) or descend from level flight to level flight."""
    rate = params[CLIMB] if dz >= 0.0 else params[DESCENT]
    return horizontal_s(abs(dz), 0.0, 0.0, rate, params[ACCEL_Z], params[JERK_Z])


@jit
def turn_s(yaw0: float, yaw1: float, pitch0: float, pitch1: float, params: npt.NDArray[np.float64]) -> float:
    """Seconds to turn the heading and the gimbal from one photo's pose to the next (both at
    once); from a heading not known (NaN), the longest turn there is, 180 degrees."""
    if math.isnan(yaw0):
        yaw = 180.0
    else:
        yaw = abs((yaw1 - yaw0 + 180.0) % 360.0 - 180.0)
    pitch = 0.0 if math.isnan(pitch0) else abs(pitch1 - pitch0)
    return max(yaw / params[YAW_RATE], pitch / params[GIMBAL_RATE])


@jit
def photo_arc_s(d: float, dz: float, v_from: float, v_to: float, turn: float, params: npt.NDArray[np.float64]) -> tuple[float, float, bool]:
    """The leg to a photo and the time spent there: (leg seconds, seconds at the photo, stops).

    ``v_from`` is the speed the aircraft leaves the previous node at (0 at home, ``exit_s``
    of the previous photo otherwise), ``v_to`` the photo's pass speed: the fastest its blur
    allows, at most cruise.  With ``route.photos_on_the_move`` the photo is taken without
    stopping when there is no turn, or the turn and the gimbal's settle fit in the leg: the leg
    is flown at up to ``v_to``, the photo passed at ``v_to`` or the autopilot's slower waypoint
    speed (``PASS_MAX``), and the photo only waits for the camera's interval.  Otherwise the
    aircraft flies the leg at cruise speed and stops: it brakes to the photo, turns, settles and
    holds, and regains its exit speed after it (half a speed change lost, charged here).
    """
    at = exit_s(v_to, params)
    if params[ON_THE_MOVE] > 0.0 and v_to > 0.0:
        moving = leg_s(d, dz, v_from, at, v_to, params)
        if turn <= 0.0 or turn + params[SETTLE] <= moving:
            return moving, max(params[INTERVAL] - moving, 0.0), False
    return leg_s(d, dz, v_from, 0.0, params[SPEED], params), stop_s(at, turn, params), True


@jit
def stop_s(v_exit: float, turn: float, params: npt.NDArray[np.float64]) -> float:
    """Seconds at a photo the aircraft stops for: the turn, the settle and the hold, and half
    the speed change back to ``v_exit`` (the other half is in the leg that brakes to it)."""
    return 0.5 * ramp_s(v_exit, params[ACCEL], params[JERK]) + turn + params[SETTLE] + params[HOLD]


@jit
def exit_s(v_pass: float, params: npt.NDArray[np.float64]) -> float:
    """The speed a photo on the move is passed at, and the next leg starts from: its pass
    speed, or the autopilot's waypoint speed where that is slower."""
    return min(v_pass, params[PASS_MAX])


@jit
def leg_costs(
    pos: npt.NDArray[np.float64],
    yaw: npt.NDArray[np.float64],
    pitch: npt.NDArray[np.float64],
    v_pass: npt.NDArray[np.float64],
    home: npt.NDArray[np.float64],
    params: npt.NDArray[np.float64],
) -> npt.NDArray[np.float64]:
    """(n + 1, n + 1) seconds of flying from node i to node j and, for a photo j, its time there.

    Node 0 is home at take-off height (speed 0), nodes 1..n the photos, each passed at
    ``v_pass`` when taken on the move.  ``params``: the ``FlightModel.params`` layout.
    """
    n = pos.shape[0]
    m = n + 1
    x = np.empty(m)
    y = np.empty(m)
    z = np.empty(m)
    h = np.empty(m)
    p = np.empty(m)
    v = np.empty(m)
    out = np.empty(m)  # the speed each node is left at
    x[0], y[0], z[0], h[0], p[0], v[0], out[0] = home[0], home[1], home[2], params[HOME_YAW], math.nan, 0.0, 0.0
    for i in range(n):
        x[i + 1], y[i + 1], z[i + 1] = pos[i, 0], pos[i, 1], pos[i, 2]
        h[i + 1], p[i + 1], v[i + 1], out[i + 1] = yaw[i], pitch[i], v_pass[i], exit_s(v_pass[i], params)
    cost = np.zeros((m, m))
    for i in range(m):
        for j in range(m):
            if i == j:
                continue
            d = math.sqrt((x[j] - x[i]) ** 2 + (y[j] - y[i]) ** 2)
            if j == 0:
                cost[i, j] = leg_s(d, z[j] - z[i], out[i], 0.0, params[SPEED], params)
            else:
                leg, there, _ = photo_arc_s(d, z[j] - z[i], out[i], v[j], turn_s(h[i], h[j], p[i], p[j], params), params)
                cost[i, j] = leg + there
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
    pitch: npt.NDArray[np.float64],
    v_pass: npt.NDArray[np.float64],
    home: npt.NDArray[np.float64],
    params: npt.NDArray[np.float64],
    fixed_s: float,
) -> float:
    """Estimated flight time of photos at ``pos`` (n, 3) with headings ``yaw`` and gimbal
    pitches ``pitch`` (n,), passed at ``v_pass`` (n,) m/s on the move, from and to ``home``
    (3,), seconds; ``fixed_s`` is the take-off and the landing."""
    if pos.shape[0] == 0:
        return 0.0
    cost = leg_costs(pos, yaw, pitch, v_pass, home, params)
    tour = two_opt(nearest_neighbour(cost), cost)
    return tour_time(tour, cost) + fixed_s


@jit
def flight_estimates_s(
    poses: npt.NDArray[np.float64],
    v_pass: npt.NDArray[np.float64],
    home: npt.NDArray[np.float64],
    params: npt.NDArray[np.float64],
    fixed_s: float,
) -> npt.NDArray[np.float64]:
    """``flight_estimate_s`` of each network of ``poses`` (k, n, 5), passed at ``v_pass`` (k, n)."""
    out = np.empty(poses.shape[0])
    for k in range(poses.shape[0]):
        out[k] = flight_estimate_s(poses[k, :, :3], poses[k, :, 3], poses[k, :, 4], v_pass[k], home, params, fixed_s)
    return out


@jit
def photo_arcs_s(
    d: npt.NDArray[np.float64],
    dz: npt.NDArray[np.float64],
    v_from: npt.NDArray[np.float64],
    v_to: npt.NDArray[np.float64],
    turn: npt.NDArray[np.float64],
    params: npt.NDArray[np.float64],
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.bool_]]:
    """``photo_arc_s`` of many legs (flat arrays)."""
    k = d.shape[0]
    leg, there, stops = np.empty(k), np.empty(k), np.empty(k, np.bool_)
    for q in range(k):
        leg[q], there[q], stops[q] = photo_arc_s(d[q], dz[q], v_from[q], v_to[q], turn[q], params)
    return leg, there, stops


@jit
def legs_s(
    d: npt.NDArray[np.float64],
    dz: npt.NDArray[np.float64],
    v0: npt.NDArray[np.float64],
    v1: npt.NDArray[np.float64],
    vmax: npt.NDArray[np.float64],
    params: npt.NDArray[np.float64],
) -> npt.NDArray[np.float64]:
    """``leg_s`` of many legs (flat arrays)."""
    out = np.empty(d.shape[0])
    for q in range(d.shape[0]):
        out[q] = leg_s(d[q], dz[q], v0[q], v1[q], vmax[q], params)
    return out


@jit
def turns_s(
    yaw0: npt.NDArray[np.float64],
    yaw1: npt.NDArray[np.float64],
    pitch0: npt.NDArray[np.float64],
    pitch1: npt.NDArray[np.float64],
    params: npt.NDArray[np.float64],
) -> npt.NDArray[np.float64]:
    """``turn_s`` of many pose pairs (flat arrays)."""
    out = np.empty(yaw0.shape[0])
    for q in range(yaw0.shape[0]):
        out[q] = turn_s(yaw0[q], yaw1[q], pitch0[q], pitch1[q], params)
    return out


@jit
def stops_at_s(v_exit: npt.NDArray[np.float64], turn: npt.NDArray[np.float64], params: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """``stop_s`` of many photos (flat arrays)."""
    out = np.empty(v_exit.shape[0])
    for q in range(v_exit.shape[0]):
        out[q] = stop_s(v_exit[q], turn[q], params)
    return out
