"""Splitting photos into battery-sized sorties: a vehicle-routing solve with OR-Tools.

Every sortie starts and ends at home (node 0), fits the usable battery (a time dimension) and
the ground station's waypoint limit (a count dimension); the total flight time is minimised.
The search stops after a fixed amount of work (search-limit checks, as in ``voar.route.tour``)
or a fixed number of accepted solutions, never on a clock, so the same costs give the same
sorties on every machine.
"""

from __future__ import annotations

import numpy as np

from voar.errors import InfeasibleMission
from voar.route.tour import limit_work, solve_tour, work_bounded_parameters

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
