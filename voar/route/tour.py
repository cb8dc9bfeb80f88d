"""Closed tours over a cost matrix: the order in which the drone visits its waypoints.

``solve_tour(cost, start) -> (order, total)`` returns ``order[0] == start``, every node once,
the return to ``start`` implied, and ``total`` = the cost of the closed tour, closing arc
included, summed from the float matrix.  Costs may be asymmetric (climbing costs more than
descending); the diagonal is ignored.

Four solvers, one surface:

``"auto"`` (default of this function)
    ``"fast-tsp"`` when the matrix is symmetric and fast-tsp is installed, else ``"ortools"``.
``"fast-tsp"``
    fast-tsp (MIT): Or-opt and Lin-Kernighan-style local search with perturbations, exact
    (dynamic programming) up to 20 nodes.  Symmetric matrices only; arcs are rounded to
    integers after scaling the largest to ``FAST_TSP_SCALE``.
``"ortools"`` (default of ``route.solver``)
    OR-Tools routing, one vehicle, depot = ``start``: first solution by PATH_CHEAPEST_ARC,
    then guided local search.  Arc costs are rounded to integers after scaling the largest
    arc to ``ARC_SCALE`` (relative resolution 1e-9).
``"thesis-ga"``
    The thesis' route GA (SEED-NOTES §7): 20 tours in random groups of 4; each group's best
    survives unchanged and three copies of it are mutated by flip, swap and slide.
``"exact"``
    Held-Karp dynamic programme over subsets, for at most ``EXACT_MAX_NODES`` nodes.

Reproducibility.  Every solver but fast-tsp stops on a fixed amount of work, never on a clock,
so the same inputs and seed give the same tour on every machine.  fast-tsp stops on a clock
(``fast_tsp_budget_s(n)``, 0.1-1 s); its tour is rotated to ``start`` and turned so that
``order[1] < order[-1]``, so runs that find the same cycle return the same order.  On the
benchmark instances (51-442 nodes) it found the same best tour in every 0.1 s run, but it is not
guaranteed; that is why the planner's ``route.solver`` defaults to ``"ortools"`` (its flight-time
matrices are asymmetric anyway, climbing being slower than descending).  Guided local search never ends by itself.
OR-Tools' ``solution_limit`` is deterministic but counts *accepted* solutions, whose cost is very
uneven: once GLS leaves the first local optimum each accepted move may need a full scan of the
neighbourhoods (~2 ms at 50 nodes, 0.3-1 s at 450).  So the OR-Tools ``effort`` is a budget of
*search-limit checks*: a ``CustomLimit`` callback that the solver consults once per local-search
neighbour and per tree branch (measured: 855,032 checks for 854,363 neighbours and 366
branches), counted from the first solution on.  That tracks work, and so time (~1 µs a check
here), evenly across sizes and is still a pure function of the input.  The clocks are off: no
global time limit, the per-neighbour LNS completion limit set to a year, no secondary clean-up
phase, and the operators that need a completion search (path, full-path, TSP and inactive LNS)
stay off.  OR-Tools' search draws no random numbers here, so ``seed`` only drives the GA.
"""

from __future__ import annotations

import math
from numbers import Integral
from typing import Any

import numpy as np
import numpy.typing as npt

from voar.errors import BackendUnavailable, InfeasibleMission

SOLVERS = ("auto", "fast-tsp", "ortools", "thesis-ga", "exact")
#: fast-tsp takes integer arcs up to 65,535; the largest arc is scaled to this many units.
FAST_TSP_SCALE = 65_000
#: Relative asymmetry below which a matrix counts as symmetric (float noise of a distance).
SYMMETRY_RTOL = 1e-12
#: Largest problem the exact solver takes (2^12 subsets x 12 ends).
EXACT_MAX_NODES = 13
#: Default OR-Tools budget in search-limit checks: ``min(ORTOOLS_EFFORT, ORTOOLS_EFFORT_NODES // n)``.
#: A check costs ~1 µs up to ~300 nodes and ~3 µs at 450 on the 2-core reference machine, so
#: the default stops after ~1 s below 225 nodes and ~1.5 s at 450.
ORTOOLS_EFFORT = 1_000_000
ORTOOLS_EFFORT_NODES = 225_000_000
#: GLS penalty weight (OR-Tools' default is 0.1).  On 12 random Euclidean tours of 51-200 nodes
#: with 1.5 million checks, 0.3 left a mean gap of 0.8% to the best of much longer runs and 0.1
#: left 1.5% (0.3 better on 5, equal on 6, worse on 1; 0.2 and 0.5 in between).
GLS_LAMBDA = 0.3
#: OR-Tools also stops after this many accepted solutions per node (binds for small tours only).
SOLUTIONS_PER_NODE = 50
#: Default generations of the thesis GA (the thesis ran 100,850 on its 80-photo network).
GA_GENERATIONS = 20_000
#: The thesis GA's population and group ("tournament") size.
GA_POPULATION = 20
GA_GROUP = 4
#: The largest off-diagonal arc is scaled to this many integer cost units for OR-Tools.
ARC_SCALE = 1e9
#: A year: the per-neighbour LNS completion limit, i.e. no clock in practice.
_NO_CLOCK_S = 365 * 24 * 3600


def tour_cost(cost: npt.ArrayLike, order: npt.ArrayLike) -> float:
    """Cost of the closed tour ``order`` (closing arc to ``order[0]`` included).

    Parameters
    ----------
    cost : (n, n) array_like of float
    order : (n,) array_like of int
        A permutation of ``range(n)``.

    Returns
    -------
    float
        Exactly rounded sum (``math.fsum``) of the n arcs, so it does not depend on summation order.
    """
    cost = _checked_cost(cost)
    n = cost.shape[0]
    order = np.asarray(order)
    if order.shape != (n,) or not np.issubdtype(order.dtype, np.integer) or not np.array_equal(np.sort(order), np.arange(n)):
        raise InfeasibleMission(f"A tour must visit each of the {n} nodes exactly once; got order {order.tolist()!r}.")
    return _closed_cost(cost, order)


def solve_tour(
    cost: npt.ArrayLike, start: int = 0, solver: str = "auto", seed: int = 0, effort: int | None = None
) -> tuple[np.ndarray, float]:
    """The best closed tour from ``start`` that ``solver`` finds within ``effort``.

    Parameters
    ----------
    cost : (n, n) array_like of float
        Cost of flying from waypoint i to waypoint j; non-negative and finite off the
        diagonal, symmetric or not.  The diagonal is ignored.
    start : int
        The node the tour starts and ends at (home).
    solver : {"auto", "fast-tsp", "ortools", "thesis-ga", "exact"}
    seed : int
        Seed of the thesis GA's generator; OR-Tools and the exact solver do not draw.
    effort : int, optional
        Work budget: search-limit checks for OR-Tools (default ``default_effort(n)``; it
        also stops after ``SOLUTIONS_PER_NODE * n`` accepted solutions), generations for the
        GA (default ``GA_GENERATIONS``), milliseconds for fast-tsp (default
        ``fast_tsp_budget_s(n)``); ignored by ``"exact"``.

    Returns
    -------
    order : (n,) int64
        ``order[0] == start``; the return to ``start`` is implied.
    total : float
        ``tour_cost(cost, order)``.

    Raises
    ------
    InfeasibleMission
        On a malformed matrix, a start that is not a node, an unknown solver, a non-positive
        effort, ``"exact"`` with more than ``EXACT_MAX_NODES`` nodes, or ``"fast-tsp"`` on an
        asymmetric matrix.
    BackendUnavailable
        ``"ortools"`` without OR-Tools or ``"fast-tsp"`` without fast-tsp installed.
    """
    if solver not in SOLVERS:
        raise InfeasibleMission(f"Unknown tour solver {solver!r}: use one of {', '.join(SOLVERS)}.")
    if effort is not None and (isinstance(effort, bool) or not isinstance(effort, Integral) or effort < 1):
        raise InfeasibleMission(f"The tour solver's effort must be a positive integer or None; got {effort!r}.")
    cost = _checked_cost(cost)
    start = _checked_start(start, cost.shape[0])
    n = cost.shape[0]
    if solver == "exact":
        return held_karp(cost, start)
    if n <= 2:
        return _trivial(cost, start)
    if solver == "thesis-ga":
        return thesis_ga_tour(cost, start, seed=seed, generations=effort)
    if solver == "auto":
        solver = "fast-tsp" if is_symmetric(cost) and _fast_tsp_installed() else "ortools"
    if solver == "fast-tsp":
        return _fast_tsp_tour(cost, start, fast_tsp_budget_s(n) if effort is None else effort / 1000.0)
    return _ortools_tour(cost, start, default_effort(n) if effort is None else int(effort))


def default_effort(n: int) -> int:
    """The OR-Tools budget (search-limit checks) used when ``effort`` is None."""
    return max(1, min(ORTOOLS_EFFORT, ORTOOLS_EFFORT_NODES // max(n, 1)))


def fast_tsp_budget_s(n: int) -> float:
    """fast-tsp's default search time in seconds: n / 1000, between 0.1 and 1."""
    return min(1.0, max(0.1, n / 1000.0))


def is_symmetric(cost: np.ndarray) -> bool:
    """Whether ``cost`` equals its transpose up to ``SYMMETRY_RTOL`` of its largest arc."""
    top = float(np.abs(cost).max())
    return bool(np.all(np.abs(cost - cost.T) <= SYMMETRY_RTOL * top))


def held_karp(cost: npt.ArrayLike, start: int = 0) -> tuple[np.ndarray, float]:
    """The optimal closed tour, by Held-Karp dynamic programming over subsets.

    ``best[S, j]`` = cheapest path from ``start`` through exactly the non-start nodes in
    bit set ``S``, ending at ``j``; filled one subset size at a time, vectorised over all
    subsets of that size.  O(2^m m^2) work for m = n - 1, hence ``n <= EXACT_MAX_NODES``.
    Ties go to the lowest node index, so the tour is deterministic.

    Parameters
    ----------
    cost : (n, n) array_like of float
    start : int

    Returns
    -------
    order : (n,) int64
    total : float
    """
    cost = _checked_cost(cost)
    n = cost.shape[0]
    start = _checked_start(start, n)
    if n > EXACT_MAX_NODES:
        raise InfeasibleMission(
            f"The exact tour solver takes at most {EXACT_MAX_NODES} nodes, not {n}: use solver 'ortools' for larger tours."
        )
    if n <= 2:
        return _trivial(cost, start)
    others = np.array([i for i in range(n) if i != start], dtype=np.int64)
    m = n - 1
    arc = cost[np.ix_(others, others)]  # arc[k, j]: others[k] -> others[j]
    full = 1 << m
    best = np.full((full, m), np.inf)
    parent = np.full((full, m), -1, dtype=np.int64)
    ends = np.arange(m)
    best[1 << ends, ends] = cost[start, others]
    masks = np.arange(full)
    size = np.zeros(full, dtype=np.int64)
    for bit in range(m):
        size += (masks >> bit) & 1
    for k in range(2, m + 1):
        layer = masks[size == k]
        for j in range(m):
            sets = layer[(layer >> j) & 1 == 1]
            # best[prev, i] is +inf for every i outside prev, j included, so no mask is needed.
            candidates = best[sets ^ (1 << j)] + arc[:, j]
            via = np.argmin(candidates, axis=1)
            best[sets, j] = candidates[np.arange(len(sets)), via]
            parent[sets, j] = via
    closing = best[full - 1] + cost[others, start]
    j = int(np.argmin(closing))
    path = []
    mask = full - 1
    while j >= 0:
        path.append(int(others[j]))
        j, mask = int(parent[mask, j]), mask ^ (1 << j)
    order = np.array([start] + path[::-1], dtype=np.int64)
    return order, _closed_cost(cost, order)


def thesis_ga_tour(cost: npt.ArrayLike, start: int = 0, seed: int = 0, generations: int | None = None) -> tuple[np.ndarray, float]:
    """The thesis' route GA (SEED-NOTES §7; the MATLAB appendix's "tsp_ga" loop).

    A population of ``GA_POPULATION`` random orders of the non-start nodes.  Each generation
    the population is shuffled into groups of ``GA_GROUP``; the best of each group is copied
    unchanged and three times more, mutated with one random pair of positions I < J by
    *flip* (reverse positions I..J), *swap* (exchange I and J) and *slide* (move the node at I
    to J, shifting I+1..J one place left).  The best tour ever seen is returned.

    Parameters
    ----------
    cost : (n, n) array_like of float
    start : int
    seed : int
        Seed of ``numpy.random.default_rng`` (PCG64: the same stream on every machine).
    generations : int, optional
        Default ``GA_GENERATIONS``.

    Returns
    -------
    order : (n,) int64
    total : float
    """
    cost = _checked_cost(cost)
    n = cost.shape[0]
    start = _checked_start(start, n)
    if generations is None:
        generations = GA_GENERATIONS
    if isinstance(generations, bool) or not isinstance(generations, Integral) or generations < 1:
        raise InfeasibleMission(f"The thesis GA needs a positive number of generations; got {generations!r}.")
    if n <= 2:
        return _trivial(cost, start)
    rng = np.random.default_rng(seed)
    others = np.array([i for i in range(n) if i != start], dtype=np.int64)
    m = n - 1
    groups = GA_POPULATION // GA_GROUP
    pop = np.stack([rng.permutation(others) for _ in range(GA_POPULATION)])
    position = np.arange(m)[None, :]
    operator = np.tile(np.arange(GA_GROUP), groups)[:, None]  # 0 copy, 1 flip, 2 swap, 3 slide
    to_start = cost[:, start]
    from_start = cost[start]

    def lengths(p: npt.NDArray[np.int64]) -> np.ndarray:
        # cumsum adds strictly left to right: no pairwise or SIMD regrouping that could move
        # a last bit, and with it a tie-break, between machines.
        legs = np.column_stack([from_start[p[:, 0]], cost[p[:, :-1], p[:, 1:]], to_start[p[:, -1]]])
        return np.cumsum(legs, axis=1)[:, -1]

    best_route, best_len = pop[0].copy(), np.inf
    for _ in range(int(generations)):
        scores = lengths(pop)
        leader = int(np.argmin(scores))
        if scores[leader] < best_len:
            best_route, best_len = pop[leader].copy(), scores[leader]
        shuffled = rng.permutation(GA_POPULATION).reshape(groups, GA_GROUP)
        parents = shuffled[np.arange(groups), np.argmin(scores[shuffled], axis=1)]
        a = rng.integers(0, m, size=groups)
        b = rng.integers(0, m - 1, size=groups)
        b += b >= a
        lo = np.repeat(np.minimum(a, b), GA_GROUP)[:, None]
        hi = np.repeat(np.maximum(a, b), GA_GROUP)[:, None]
        inside = (position >= lo) & (position <= hi)
        flip = np.where(inside, lo + hi - position, position)
        swap = np.where(position == lo, hi, np.where(position == hi, lo, position))
        slide = np.where(inside & (position < hi), position + 1, np.where(position == hi, lo, position))
        source = np.select([operator == 1, operator == 2, operator == 3], [flip, swap, slide], position)
        pop = pop[np.repeat(parents, GA_GROUP)[:, None], source]
    scores = lengths(pop)
    leader = int(np.argmin(scores))
    if scores[leader] < best_len:
        best_route = pop[leader].copy()
    order = np.concatenate([[start], best_route]).astype(np.int64)
    return order, _closed_cost(cost, order)


def _ortools_tour(cost: np.ndarray, start: int, effort: int) -> tuple[np.ndarray, float]:
    """OR-Tools routing on the scaled integer matrix; stops after ``effort`` limit checks."""
    try:
        from ortools.constraint_solver import pywrapcp
    except ImportError as exc:
        raise BackendUnavailable("The 'ortools' tour solver needs OR-Tools (pip install ortools); or use solver 'thesis-ga'.") from exc

    n = cost.shape[0]
    top = float(cost.max())
    arcs = np.rint(cost / top * ARC_SCALE if top > 0 else cost).astype(np.int64)
    manager = pywrapcp.RoutingIndexManager(n, 1, start)
    routing = pywrapcp.RoutingModel(manager)
    transit = routing.RegisterTransitMatrix(arcs.tolist())
    routing.SetArcCostEvaluatorOfAllVehicles(transit)

    limit = limit_work(routing, effort)  # held here until the solve returns
    solution = routing.SolveWithParameters(work_bounded_parameters(SOLUTIONS_PER_NODE * n))
    del limit
    if solution is None:  # every order is a tour of a complete graph, so this is a bug
        raise RuntimeError(f"OR-Tools returned no tour for {n} nodes (routing status {routing.status()}).")
    nodes = []
    index = routing.Start(0)
    while not routing.IsEnd(index):
        nodes.append(manager.IndexToNode(index))
        index = solution.Value(routing.NextVar(index))
    order = np.array(nodes, dtype=np.int64)
    return order, _closed_cost(cost, order)


def _fast_tsp_installed() -> bool:
    try:
        import fast_tsp  # noqa: F401
    except ImportError:
        return False
    return True


def _fast_tsp_tour(cost: np.ndarray, start: int, budget_s: float) -> tuple[np.ndarray, float]:
    """fast-tsp on the scaled integer matrix, rotated to ``start`` in a canonical direction."""
    try:
        import fast_tsp
    except ImportError as exc:
        raise BackendUnavailable("The 'fast-tsp' tour solver needs fast-tsp (pip install fast-tsp); or use solver 'ortools'.") from exc
    if not is_symmetric(cost):
        raise InfeasibleMission("The 'fast-tsp' tour solver takes symmetric costs only: use solver 'ortools' for asymmetric ones.")
    top = float(cost.max())
    arcs = np.rint(cost / top * FAST_TSP_SCALE if top > 0 else cost).astype(np.int64)
    arcs = np.minimum(arcs, arcs.T)  # exact integer symmetry after rounding
    cycle = np.asarray(fast_tsp.find_tour(arcs, duration_seconds=float(budget_s)), dtype=np.int64)
    order = np.roll(cycle, -int(np.flatnonzero(cycle == start)[0]))
    if order[1] > order[-1]:
        order = np.concatenate([order[:1], order[1:][::-1]])
    return order, _closed_cost(cost, order)


def limit_work(routing: Any, effort: int) -> Any:
    """Stop ``routing``'s search after ``effort`` search-limit checks past its first solution.

    Returns the limit, which the caller must keep alive until the solve returns.  The budget
    starts once the first solution exists, so every effort yields a solution if one exists.
    """
    checks, found = 0, False

    def first_found() -> None:
        nonlocal found
        found = True

    def spent() -> bool:
        nonlocal checks
        if not found:
            return False
        checks += 1
        return checks > effort

    routing.AddAtSolutionCallback(first_found)
    limit = routing.solver().CustomLimit(spent)
    routing.AddSearchMonitor(limit)
    return limit


def work_bounded_parameters(solution_limit: int) -> Any:
    """Routing parameters with every clock off: cheapest arc, then guided local search.

    ``solution_limit`` is a second deterministic cap, for small problems whose GLS would
    otherwise circle through the same few solutions until the check budget runs out; it also
    tells OR-Tools that GLS ends.
    """
    from ortools.constraint_solver import pywrapcp, routing_enums_pb2
    from ortools.util import optional_boolean_pb2

    params = pywrapcp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = routing_enums_pb2.FirstSolutionStrategy.PATH_CHEAPEST_ARC
    params.local_search_metaheuristic = routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
    params.guided_local_search_lambda_coefficient = GLS_LAMBDA
    params.solution_limit = int(solution_limit)
    params.ClearField("time_limit")
    params.lns_time_limit.FromSeconds(_NO_CLOCK_S)
    params.secondary_ls_time_limit_ratio = 0.0
    ops = params.local_search_operators
    for name in ("use_path_lns", "use_full_path_lns", "use_tsp_lns", "use_inactive_lns"):
        setattr(ops, name, optional_boolean_pb2.BOOL_FALSE)
    return params


def _checked_cost(cost: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """A float64 copy of ``cost`` with a zero diagonal, or ``InfeasibleMission``."""
    try:
        matrix = np.array(cost, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InfeasibleMission(f"A tour's cost matrix must be numeric; got {type(cost).__name__}.") from exc
    if matrix.ndim != 2 or matrix.shape[0] != matrix.shape[1] or matrix.shape[0] == 0:
        raise InfeasibleMission(f"A tour needs a non-empty square (n, n) cost matrix; got shape {matrix.shape}.")
    np.fill_diagonal(matrix, 0.0)
    if not np.isfinite(matrix).all():
        i, j = np.argwhere(~np.isfinite(matrix))[0]
        raise InfeasibleMission(f"The tour's cost from node {i} to node {j} is {matrix[i, j]}: every leg needs a finite cost.")
    if (matrix < 0).any():
        i, j = np.argwhere(matrix < 0)[0]
        raise InfeasibleMission(f"The tour's cost from node {i} to node {j} is {matrix[i, j]}: leg costs must be non-negative.")
    return matrix


def _checked_start(start: int, n: int) -> int:
    if isinstance(start, bool) or not isinstance(start, Integral) or not 0 <= int(start) < n:
        raise InfeasibleMission(f"The tour's start {start!r} is not a node: use an integer in 0..{n - 1}.")
    return int(start)


def _trivial(cost: np.ndarray, start: int) -> tuple[np.ndarray, float]:
    """The only tour of one or two nodes."""
    order = np.array([start] + [i for i in range(cost.shape[0]) if i != start], dtype=np.int64)
    return order, _closed_cost(cost, order)


def _closed_cost(cost: np.ndarray, order: np.ndarray) -> float:
    if len(order) == 1:
        return 0.0
    return math.fsum(cost[order, np.roll(order, -1)].tolist())
