"""Splitting photos into battery-sized sorties: a vehicle-routing solve with OR-Tools.

Every sortie starts and ends at home (node 0), fits the usable battery (a time dimension) and
the ground station's waypoint limit (a count dimension); the total flight time is minimised.
The search stops after a fixed amount of work (search-limit checks, as in ``voar.route.tour``)
or a fixed number of accepted solutions, never on a clock, so the same costs give the same
sorties on every machine.
"""

from __future__ import annotations

import math

import numpy as np

from voar.errors import InfeasibleMission
from voar.route.tour import SOLUTIONS_PER_NODE, limit_work, solve_tour, work_bounded_parameters

#: Accepted solutions the routing search may find before it stops.
SOLUTION_LIMIT = 120
#: Search-limit checks (~1-3 µs each) after the first solution: about a second of search.
SORTIE_EFFORT = 500_000


def solve_sorties(cost: np.ndarray, battery_s: float, max_waypoints: int, solver: str = "ortools", seed: int = 0) -> list[list[int]]:
    """Photo node orders (1..n) per sortie.

    One sortie when the whole tour fits the battery and the waypoint limit (a tour solve, which
    is closer to optimal); otherwise a vehicle-routing solve.
    """
    n = cost.shape[0] - 1
    limit = max_waypoints if max_waypoints > 0 else n
    if n == 0:
        return []
    order, total = solve_tour(cost, start=0, solver=solver, seed=seed)
    if total <= battery_s and n <= limit:
        return [[int(i) for i in order[1:]]]
    return _vrp(cost, battery_s, limit)


def _vrp(cost: np.ndarray, battery_s: float, limit: int) -> list[list[int]]:
    from ortools.constraint_solver import pywrapcp

    n = cost.shape[0] - 1
    scale = 1000.0  # milliseconds
    arc = np.rint(cost * scale).astype(np.int64)
    vehicles = n
    manager = pywrapcp.RoutingIndexManager(n + 1, vehicles, 0)
    routing = pywrapcp.RoutingModel(manager)

    def transit(i: int, j: int) -> int:
        return int(arc[manager.IndexToNode(i), manager.IndexToNode(j)])

    callback = routing.RegisterTransitCallback(transit)
    routing.SetArcCostEvaluatorOfAllVehicles(callback)
    routing.AddDimension(callback, 0, int(battery_s * scale), True, "time")

    def one(i: int) -> int:
        return 0 if manager.IndexToNode(i) == 0 else 1

    count = routing.RegisterUnaryTransitCallback(one)
    routing.AddDimension(count, 0, int(limit), True, "waypoints")
    search_limit = limit_work(routing, SORTIE_EFFORT)  # held here until the solve returns
    solution = routing.SolveWithParameters(work_bounded_parameters(SOLUTION_LIMIT))
    del search_limit
    if solution is None:
        raise InfeasibleMission(
            f"No set of sorties fits {n} photos into batteries of {battery_s / 60:.1f} usable minutes "
            f"with at most {limit} waypoints each: raise route.battery_min or route.max_waypoints, or plan fewer photos."
        )
    sorties = []
    for v in range(vehicles):
        index = routing.Start(v)
        order = []
        index = solution.Value(routing.NextVar(index))
        while not routing.IsEnd(index):
            order.append(manager.IndexToNode(index))
            index = solution.Value(routing.NextVar(index))
        if order:
            sorties.append(order)
    return sorties


#: Search-limit checks of the sparse plans' vehicle-routing search (it also stops after
#: ``SOLUTIONS_PER_NODE`` accepted solutions per photo).  Starting from the tour's split it
#: keeps gaining long after the dense plans' limits: on the survey benchmark
#: (``benchmarks/route.py --survey``) those limits gave 128.4 min at 250 photos and 353.3 min
#: at 1,000, and 2, 4 and 8 million checks 115.1, 111.9 and 111.4 min, and 350.5, 349.8 and
#: 346.7 min (2.8 s of CPU at 1,000 photos without the search, 6.7 s with 4 million checks).
SPARSE_SORTIE_EFFORT = 4_000_000
#: ... and at most this many checks per photo, so that a small plan (the sparse graph is
#: for large ones, but any plan may ask for it) is not searched as long as a survey.
SPARSE_EFFORT_PER_PHOTO = 16_000

#: A leg outside a sparse candidate graph costs the solver its straight-line time plus this
#: many times the dearest candidate leg: it is flown only where the graph leaves no way round.
OFF_GRAPH_PENALTY = 100.0


def solve_sparse_sorties(
    cost: np.ndarray,
    candidate: np.ndarray,
    battery_s: float,
    max_waypoints: int,
    solver: str = "ortools",
    seed: int = 0,
) -> list[list[int]]:
    """Photo node orders (1..n) per sortie over a sparse candidate graph.

    Parameters
    ----------
    cost : (n + 1, n + 1) float64
        Leg times: exact for candidate legs, a lower bound (the straight leg) for the others.
    candidate : (n + 1, n + 1) bool
        The legs of the graph.  Others stay allowed at ``OFF_GRAPH_PENALTY`` so that a graph
        with no tour through it still gets one; the caller checks any such leg a route uses.

    One tour over the graph first (its order also seeds the sorties); when it does not fit the
    battery or the waypoint limit, the tour is split where the flight time is least (a dynamic
    programme over its cut points) and a vehicle-routing search improves that split.
    """
    n = cost.shape[0] - 1
    limit = max_waypoints if max_waypoints > 0 else n
    if n == 0:
        return []
    arc = penalised(cost, candidate)
    order, _ = solve_tour(arc, start=0, solver=solver, seed=seed)
    if math.fsum(cost[order, np.roll(order, -1)].tolist()) <= battery_s and n <= limit:
        return [[int(i) for i in order[1:]]]
    return _vrp_from_tour(arc, cost, battery_s, limit, order)


def penalised(cost: np.ndarray, candidate: np.ndarray) -> np.ndarray:
    """``cost`` with every leg outside the graph made dearer by ``OFF_GRAPH_PENALTY``."""
    off = ~candidate
    np.fill_diagonal(off, False)
    top = float(cost[candidate].max()) if candidate.any() else 1.0
    return np.where(off, cost + OFF_GRAPH_PENALTY * top, cost)


def split_tour(order: np.ndarray, time_ms: np.ndarray, capacity_ms: int, limit: int) -> list[list[int]]:
    """The cut of a tour into sorties of least total time (each within the battery and limit).

    ``order`` : (n + 1,) the tour from home (node 0); ``time_ms`` : (n + 1, n + 1) int64, the
    leg times the routing search's time dimension uses, so the cut is feasible there too.
    ``best[j]`` is the least time that flies the tour's first j photos in whole sorties.
    """
    seq = np.asarray(order[1:], dtype=np.int64)
    m = len(seq)
    prefix = np.concatenate([[0], np.cumsum(time_ms[seq[:-1], seq[1:]])])
    out, back = time_ms[0, seq], time_ms[seq, 0]
    best = np.full(m + 1, np.iinfo(np.int64).max, dtype=np.int64)
    best[0] = 0
    cut = np.zeros(m + 1, dtype=np.int64)
    for i in range(m):
        if best[i] == np.iinfo(np.int64).max:
            continue
        # Photos i..j-1 in one sortie; the path time only grows with j.
        hi = min(m, i + limit, int(np.searchsorted(prefix, prefix[i] + capacity_ms, side="right")))
        js = np.arange(i, max(hi, i + 1))
        sortie = out[i] + prefix[js] - prefix[i] + back[js]
        total = best[i] + sortie
        better = (sortie <= capacity_ms) & (total < best[js + 1])
        best[js[better] + 1] = total[better]
        cut[js[better] + 1] = i
    if best[m] == np.iinfo(np.int64).max:
        raise InfeasibleMission(
            f"No set of sorties fits {m} photos into batteries of {capacity_ms / 60_000:.1f} usable minutes "
            f"with at most {limit} waypoints each: raise route.battery_min or route.max_waypoints, or plan fewer photos."
        )
    sorties, j = [], m
    while j > 0:
        sorties.append([int(p) for p in seq[cut[j] : j]])
        j = int(cut[j])
    return sorties[::-1]


def _vrp_from_tour(arc: np.ndarray, cost: np.ndarray, battery_s: float, limit: int, order: np.ndarray) -> list[list[int]]:
    """Vehicle routing from the tour's best split: as many sorties as that split, no more."""
    from ortools.constraint_solver import pywrapcp

    n = cost.shape[0] - 1
    scale = 1000.0  # milliseconds
    arc_ms = np.rint(arc * scale).astype(np.int64)
    time_ms = np.rint(cost * scale).astype(np.int64)
    capacity = int(battery_s * scale)
    start = split_tour(order, time_ms, capacity, limit)
    vehicles = len(start)
    manager = pywrapcp.RoutingIndexManager(n + 1, vehicles, 0)
    routing = pywrapcp.RoutingModel(manager)
    routing.SetArcCostEvaluatorOfAllVehicles(routing.RegisterTransitMatrix(arc_ms.tolist()))
    routing.AddDimension(routing.RegisterTransitMatrix(time_ms.tolist()), 0, capacity, True, "time")
    count = routing.RegisterUnaryTransitVector([0] + [1] * n)
    routing.AddDimension(count, 0, int(limit), True, "waypoints")
    effort = min(SPARSE_SORTIE_EFFORT, SPARSE_EFFORT_PER_PHOTO * n)
    search_limit = limit_work(routing, effort)  # held here until the solve returns
    params = work_bounded_parameters(SOLUTIONS_PER_NODE * n)
    routing.CloseModelWithParameters(params)
    initial = routing.ReadAssignmentFromRoutes([[manager.NodeToIndex(p) for p in sortie] for sortie in start], True)
    if initial is None:  # the split is feasible by construction in the same integer times
        raise RuntimeError(f"OR-Tools refused the tour's split into {vehicles} sorties (routing status {routing.status()}).")
    solution = routing.SolveFromAssignmentWithParameters(initial, params)
    del search_limit
    if solution is None:
        solution = initial
    sorties = []
    for v in range(vehicles):
        index = solution.Value(routing.NextVar(routing.Start(v)))
        route = []
        while not routing.IsEnd(index):
            route.append(manager.IndexToNode(index))
            index = solution.Value(routing.NextVar(index))
        if route:
            sorties.append(route)
    return sorties
