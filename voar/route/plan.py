"""From a camera network to a flyable plan: home, leg costs with clearance, order, sorties.

Node 0 is home (the take-off point, ``min_clearance_m`` above the ground there; take-off and
landing are vertical), nodes 1..n the photos.  The cost of arc i -> j is the flight-time
model's (``flight``): the leg (lifted over terrain where needed) and, for a photo j, the time
there, which depends on the leg: a photo the heading and gimbal can turn to on the way is
taken on the move, another one stops the aircraft.  Arcs from and to home also carry the
take-off and the landing.  The order is a
tour solve when one battery and the waypoint limit allow a single sortie, else a vehicle-routing
solve with a time dimension (battery) and a count dimension (waypoints), both with OR-Tools.

Up to ``route.dense_max_photos`` photos every leg between two nodes is checked against the
terrain (n^2 legs).  Larger plans use a sparse candidate graph (``candidate_legs``): each photo's
legs to its ``route.candidate_legs`` nearest photos, links that join groups the nearest legs
leave apart, and home's legs to and from every photo; only those legs are checked.  The solver
still sees every arc, off the graph at its straight-line time (a lower bound) plus a penalty, so
a graph with no tour through it still gets a route; a leg off the graph that the route flies is
checked afterwards and its real time used, and the photos are solved again if that breaks a
battery (``_solve_sparse``).  A single tour is then split where it costs least and the sorties
improved from that split (``voar.route.sorties.solve_sparse_sorties``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
import shapely
import shapely.ops

from voar.errors import InfeasibleMission
from voar.route.detour import Detours
from voar.route.flight import FlightModel, leg_clearance, unknown_clearance

if TYPE_CHECKING:
    from voar.camera import Camera
    from voar.config import JobSpec, NetworkSpec, RouteSpec
    from voar.site import Site


@dataclass(frozen=True)
class Sortie:
    """One battery's flight: photo indices in order, the 3D polyline, and timings.

    ``path`` is (k, 3): home on the ground, home at clearance height, every waypoint (lifted
    legs add their climb and descent corners), home at clearance height, home on the ground.
    ``arrival_s`` is the planned arrival time at each photo since take-off, ``stops`` whether
    the aircraft stops there (else the photo is taken on the move), ``speed_mps`` the speed
    the leg to each photo is flown at.
    """

    photos: np.ndarray
    path: np.ndarray
    arrival_s: np.ndarray
    time_s: float
    distance_m: float
    stops: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    speed_mps: np.ndarray = field(default_factory=lambda: np.zeros(0))


@dataclass(frozen=True)
class Route:
    home: np.ndarray
    sorties: list[Sortie]
    time_s: float
    distance_m: float
    min_clearance_m: float
    max_agl_m: float
    battery_s: float
    notes: tuple = field(default_factory=tuple)
    #: Legs checked against the terrain (and the zones) to plan it, home's included.
    legs_checked: int = 0


def choose_home(
    site: Site, poses: npt.NDArray[np.float64], route_spec: RouteSpec, avoid: shapely.Geometry | None = None
) -> npt.NDArray[np.float64]:
    """Home (x, y, ground z): ``route.home`` if given, else the AOI edge point nearest the
    photos' centre (outside the zones ``avoid``, if given)."""
    if route_spec.home is not None:
        lat, lon = route_spec.home
        local_x, local_y = site.frame.to_local(lon, lat)
        x, y = float(local_x), float(local_y)
        if avoid is not None and shapely.intersects_xy(avoid, x, y):
            raise InfeasibleMission(
                f"route.home {route_spec.home} lies in a private zone the flight must keep off: "
                "set route.home outside the zone, or privacy.allow_overflight = true."
            )
    else:
        centre = shapely.Point(poses[:, 0].mean(), poses[:, 1].mean())
        edge = site.aoi_local.boundary
        if avoid is not None and edge.intersects(avoid):
            edge = edge.difference(avoid.buffer(1.0))
            if edge.is_empty:
                raise InfeasibleMission(
                    "Every point of the AOI's edge lies in a private zone, so there is nowhere to take off: set route.home."
                )
            point = shapely.ops.nearest_points(edge, centre)[0]
        else:
            point = edge.interpolate(edge.project(centre))
        x, y = point.x, point.y
    xmin, ymin, xmax, ymax = site.terrain.bounds_m
    if not (xmin <= x <= xmax and ymin <= y <= ymax):
        raise InfeasibleMission(f"route.home {route_spec.home} lies outside the terrain model: choose a home point inside the site.")
    if bool(site.terrain.unknown_at(x, y)):
        where = f"route.home {route_spec.home}" if route_spec.home is not None else "The AOI edge point chosen as home"
        raise InfeasibleMission(f"{where} lies over terrain the DSM does not know: set route.home to a point over known ground.")
    return np.array([x, y, float(site.terrain.height_at(x, y))])


def plan_route(
    site: Site,
    poses: npt.NDArray[np.float64],
    route_spec: RouteSpec,
    network_spec: NetworkSpec,
    camera: Camera,
    seed: int = 0,
    avoid: shapely.Geometry | None = None,
    over: shapely.Geometry | None = None,
    over_agl_m: float | None = None,
) -> Route:
    """Order the photos into sorties that fit the battery, lifted clear of the terrain.

    ``avoid`` (local geometry): zones no leg may pass over; legs fly around them
    (``voar.route.detour``).  ``over`` with ``over_agl_m``: zones legs may cross only at least
    that high above the ground.
    """
    from voar.route.sorties import solve_sorties

    model = FlightModel.from_spec(route_spec, camera)
    clearance = route_spec.min_clearance_m
    home = choose_home(site, poses, route_spec, avoid)
    home_air = home + [0.0, 0.0, clearance]
    nodes = np.vstack([home_air, poses[:, :3]])
    takeoff_heading = np.nan if route_spec.takeoff_heading_deg is None else route_spec.takeoff_heading_deg
    yaw = np.concatenate([[takeoff_heading], poses[:, 3]])
    pitch = np.concatenate([[np.nan], poses[:, 4]])
    agl = poses[:, 2] - site.terrain.height_at(poses[:, 0], poses[:, 1])
    speed = np.concatenate([[0.0], model.pass_speed(agl)])
    n = len(nodes)
    sparse = len(poses) > route_spec.dense_max_photos
    legs = _Legs(site, nodes, speed, model, route_spec, avoid, over, over_agl_m)
    if sparse:
        legs.check(*candidate_legs(nodes, route_spec.candidate_legs))
    else:
        legs.check(np.repeat(np.arange(n), n), np.tile(np.arange(n), n))
    lift_z, via = legs.lift_z, legs.via
    # From home the aircraft turns from its take-off heading (the longest turn if not known).
    turn = model.turn_s(yaw[:, None], yaw[None, :], pitch[:, None], pitch[None, :])
    takeoff_s, landing_s = model.takeoff_landing_s(clearance)
    arcs = legs.arcs(turn)
    cost = _costs(arcs, takeoff_s, landing_s)

    battery_s = route_spec.battery_min * 60.0 * (1.0 - route_spec.reserve_pct / 100.0)
    if route_spec.max_flight_min is not None:
        battery_s = min(battery_s, route_spec.max_flight_min * 60.0)
    out_and_back = cost[0, 1:] + cost[1:, 0]
    if np.any(out_and_back > battery_s):
        worst = int(np.argmax(out_and_back))
        lon, lat = site.frame.to_lonlat(poses[worst, 0], poses[worst, 1])
        raise InfeasibleMission(
            f"Photo {worst} ({float(lat):.6f}, {float(lon):.6f}) needs {out_and_back[worst] / 60:.1f} min to reach and return from, "
            f"more than the usable battery of {battery_s / 60:.1f} min: move home closer, raise route.battery_min or lower route.reserve_pct."
        )
    if sparse:
        orders = _solve_sparse(legs, turn, takeoff_s, landing_s, battery_s, route_spec, seed)
        arcs = legs.arcs(turn)
        cost = _costs(arcs, takeoff_s, landing_s)
    else:
        orders = solve_sorties(cost, battery_s, route_spec.max_waypoints, route_spec.solver, seed)
    if route_spec.unknown_terrain == "refuse":
        _refuse_unknown_legs(site, orders, legs.over_unknown, nodes)
    sorties = [_sortie(order, nodes, home, cost, arcs, lift_z, via) for order in orders]
    # Clearance and ceiling over what is really flown (vertical take-off and landing excluded).
    flown_min, flown_max = math.inf, -math.inf
    for s in sorties:
        legs_a, legs_b = s.path[1:-2], s.path[2:-1]
        mc, _, ma = leg_clearance(site.terrain, legs_a, legs_b, site.terrain.cell_m)
        flown_min, flown_max = min(flown_min, float(mc.min())), max(flown_max, float(ma.max()))
    if flown_max > network_spec.ceiling_agl_m + 1e-6:
        raise InfeasibleMission(
            f"The route rises to {flown_max:.1f} m above ground, over the ceiling network.ceiling_agl_m = {network_spec.ceiling_agl_m:g} m "
            "(a leg lifted over high ground crosses low ground): lower route.min_clearance_m or add photos on the high ground."
        )
    notes = [
        f"home {'from route.home' if route_spec.home else 'on the AOI edge nearest the photos'}",
        f"{int(legs.lifted.sum())} of {int(legs.checked.sum()) - n} candidate legs needed lifting over terrain",
    ]
    stopped = sum(int(s.stops.sum()) for s in sorties)
    notes.append(
        f"{len(poses) - stopped} of {len(poses)} photos taken on the move"
        if route_spec.photos_on_the_move
        else f"the aircraft stops at every photo (route.photos_on_the_move = false{'' if route_spec.aircraft else ', no aircraft profile'})"
    )
    if sparse:
        notes.append(
            f"{len(poses)} photos are more than route.dense_max_photos = {route_spec.dense_max_photos}: the route was solved over "
            f"each photo's route.candidate_legs = {route_spec.candidate_legs} nearest legs and home's legs to every photo"
        )
    if route_spec.max_flight_min is not None and len(orders) > 1:
        notes.append(
            f"the photos need {len(orders)} sorties of at most route.max_flight_min = {route_spec.max_flight_min:g} min: "
            "the search did not fit them into one (give it more generations, or lower the cap a little to leave room for the route's lifts)"
        )
    detoured = [(i, j) for order in orders for i, j in zip([0, *order], [*order, 0]) if (i, j) in via]
    if detoured:
        notes.append(f"{len(detoured)} flown legs go around private zones (privacy.allow_overflight = false)")
    flown_unknown = sum(int(legs.over_unknown[i, j]) for order in orders for i, j in zip([0, *order], [*order, 0]))
    if flown_unknown:
        notes.append(
            f"{flown_unknown} flown legs cross terrain the DSM does not know and climb to "
            f"route.unknown_clearance_m = {route_spec.unknown_clearance_m:g} m above the highest known ground around it"
        )
    return Route(
        home=home,
        sorties=sorties,
        time_s=float(sum(s.time_s for s in sorties)),
        distance_m=float(sum(s.distance_m for s in sorties)),
        min_clearance_m=flown_min,
        max_agl_m=flown_max,
        battery_s=battery_s,
        notes=tuple(notes),
        legs_checked=int(legs.checked.sum()) - n,
    )


#: Rounds of solving again when a route flies a leg outside the candidate graph that, once
#: checked, breaks a sortie's battery (each round adds the legs it checked to the graph).
SPARSE_ROUNDS = 10


class _Legs:
    """Flight times of the legs between nodes (n, n): exact for the legs checked so far (lifted
    over terrain, detoured around zones), the straight leg's time for the others, which no
    check can shorten (a lower bound)."""

    def __init__(
        self,
        site: Site,
        nodes: npt.NDArray[np.float64],
        speed: npt.NDArray[np.float64],
        model: FlightModel,
        route_spec: RouteSpec,
        avoid: shapely.Geometry | None,
        over: shapely.Geometry | None,
        over_agl_m: float | None,
    ) -> None:
        n = len(nodes)
        self.site, self.nodes, self.speed, self.model, self.spec = site, nodes, speed, model, route_spec
        self.avoid = Detours(avoid) if avoid is not None else None
        self.over = Detours(over) if over is not None and over_agl_m is not None else None
        self.over_agl_m = over_agl_m
        # Each leg flown to a stop at cruise speed: the return home, and what a lifted or
        # detoured leg replaces; the legs to photos are timed in ``arcs``.
        self.travel = model.straight_s(nodes[:, None, :], nodes[None, :, :], model.exit_speed(speed)[:, None], 0.0)
        np.fill_diagonal(self.travel, 0.0)
        self.lift_z = np.full((n, n), np.nan)
        self.lifted = np.zeros((n, n), dtype=bool)
        self.over_unknown = np.zeros((n, n), dtype=bool)
        self.checked = np.eye(n, dtype=bool)
        self.via: dict[tuple[int, int], npt.NDArray[np.float64]] = {}

    def check(self, i: npt.NDArray[np.intp], j: npt.NDArray[np.intp]) -> None:
        """Check legs i -> j (node indices, (m,) each) against the terrain and the zones."""
        site, spec, model = self.site, self.spec, self.model
        clearance = spec.min_clearance_m
        a, b = self.nodes[i], self.nodes[j]
        step = site.terrain.cell_m
        min_clear, max_ground, _ = leg_clearance(site.terrain, a, b, step)
        straight = model.straight_s(a, b, model.exit_speed(self.speed[i]), 0.0)
        z_safe = np.maximum(max_ground + clearance, np.maximum(a[:, 2], b[:, 2]))
        lifted = min_clear < clearance - 1e-9
        unknown_clear, unknown_top = unknown_clearance(site.terrain, a, b, step)
        if spec.unknown_terrain == "climb":
            # Over terrain the DSM does not know, the aircraft keeps unknown_clearance_m above the
            # highest known ground around it (a building there would be invisible to the plan).
            low = unknown_clear < spec.unknown_clearance_m - 1e-9
            z_safe = np.where(low, np.maximum(z_safe, unknown_top + spec.unknown_clearance_m), z_safe)
            lifted |= low
        if self.over is not None and self.over_agl_m is not None:
            crossing = self.over.over(a, b)
            low = crossing & (z_safe < max_ground + self.over_agl_m)
            z_safe = np.where(low, max_ground + self.over_agl_m, z_safe)
            lifted |= low
        self.travel[i, j] = np.where(lifted, model.lifted_s(a, b, z_safe), straight)
        self.lift_z[i, j] = np.where(lifted, z_safe, np.nan)
        self.lifted[i, j] = lifted
        self.over_unknown[i, j] = np.isfinite(unknown_top)
        self.checked[i, j] = True
        if self.avoid is not None:
            off = i != j
            self.via.update(_detour_legs(site, self.avoid, self.nodes, i[off], j[off], self.travel, self.lift_z, model, clearance))

    def arcs(self, turn: npt.NDArray[np.float64]) -> _Arcs:
        """The arcs over the legs as checked so far, ``turn`` (n, n) the pose turns."""
        return _legs_arcs(self, turn)


@dataclass(frozen=True)
class _Arcs:
    """Per arc i -> j (n, n): the leg's seconds, the seconds at photo j, whether j stops the
    aircraft, and the speed the leg is flown at."""

    leg: npt.NDArray[np.float64]
    there: npt.NDArray[np.float64]
    stops: npt.NDArray[np.bool_]
    speed: npt.NDArray[np.float64]


def _legs_arcs(legs: _Legs, turn: npt.NDArray[np.float64]) -> _Arcs:
    model, nodes, v = legs.model, legs.nodes, legs.speed
    leave = model.exit_speed(v)
    leg, there, stops = model.photo_arcs(nodes[:, None, :], nodes[None, :, :], leave[:, None], v[None, :], turn)
    # A lifted or detoured leg ends in a vertical descent: the photo after it is a stop.
    bent = np.isfinite(legs.lift_z)
    leg = np.where(bent, legs.travel, leg)
    there = np.where(bent, model.stop_s(leave[None, :], turn), there)
    stops = stops | bent
    leg[:, 0], there[:, 0], stops[:, 0] = legs.travel[:, 0], 0.0, False
    np.fill_diagonal(leg, 0.0)
    np.fill_diagonal(there, 0.0)
    speed = np.where(stops, model.speed_mps, v[None, :])
    speed[:, 0] = model.speed_mps
    return _Arcs(leg=leg, there=there, stops=stops, speed=speed)


def candidate_legs(nodes: npt.NDArray[np.float64], k: int) -> tuple[npt.NDArray[np.intp], npt.NDArray[np.intp]]:
    """The sparse candidate graph's directed legs (i, j), i != j, in row-major order.

    ``nodes`` : (n + 1, 3), home first.  Each photo's legs to its ``k`` nearest photos by
    horizontal distance, both ways; where those leave groups of photos apart, the shortest
    leg between each group and the nearest other one (until one group is left), so that a tour
    through the graph exists as a rule; and home's legs to and from every photo.
    """
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    xy = nodes[1:, :2]
    m = len(xy)
    graph = np.zeros((m, m), dtype=bool)
    if m > 1:
        kk = min(k, m - 1)
        _, nearest = cKDTree(xy).query(xy, k=kk + 1)
        rows = np.repeat(np.arange(m), kk + 1)
        cols = np.asarray(nearest).reshape(-1)
        graph[rows, cols] = True
        np.fill_diagonal(graph, False)
        graph |= graph.T
        while True:
            count, label = connected_components(csr_matrix(graph), directed=False)
            if count == 1:
                break
            for c in range(count):
                inside, outside = np.flatnonzero(label == c), np.flatnonzero(label != c)
                dist, near = cKDTree(xy[outside]).query(xy[inside], k=1)
                best = int(np.argmin(dist))
                p, q = int(inside[best]), int(outside[int(near[best])])
                graph[p, q] = graph[q, p] = True
    full = np.zeros((m + 1, m + 1), dtype=bool)
    full[1:, 1:] = graph
    full[0, 1:] = full[1:, 0] = True
    i, j = np.nonzero(full)
    return i, j


def _costs(arcs: _Arcs, takeoff_s: float, landing_s: float) -> npt.NDArray[np.float64]:
    """Arc costs (n, n): the leg, the time at the photo, take-off and landing at home."""
    cost = arcs.leg + arcs.there
    cost[0, 1:] += takeoff_s
    cost[1:, 0] += landing_s
    np.fill_diagonal(cost, 0.0)
    return cost


def _solve_sparse(
    legs: _Legs,
    turn: npt.NDArray[np.float64],
    takeoff_s: float,
    landing_s: float,
    battery_s: float,
    route_spec: RouteSpec,
    seed: int,
) -> list[list[int]]:
    """Sorties over the legs checked so far; a leg off the graph that a route still flies is
    checked, and the photos solved again while that breaks a battery or the waypoint limit."""
    from voar.route.sorties import solve_sparse_sorties

    limit = route_spec.max_waypoints if route_spec.max_waypoints > 0 else len(legs.nodes) - 1
    for _ in range(SPARSE_ROUNDS):
        candidate = legs.checked.copy()
        cost = _costs(legs.arcs(turn), takeoff_s, landing_s)
        orders = solve_sparse_sorties(cost, candidate, battery_s, route_spec.max_waypoints, route_spec.solver, seed)
        flown = np.array([(i, j) for order in orders for i, j in zip([0, *order], [*order, 0])], dtype=np.intp)
        off = flown[~legs.checked[flown[:, 0], flown[:, 1]]]
        if len(off) == 0:
            return orders
        legs.check(off[:, 0], off[:, 1])
        cost = _costs(legs.arcs(turn), takeoff_s, landing_s)
        if all(len(o) <= limit and math.fsum(cost[[0, *o], [*o, 0]].tolist()) <= battery_s for o in orders):
            return orders
    raise RuntimeError(f"The sparse route still flies legs off its candidate graph that break a battery after {SPARSE_ROUNDS} rounds.")


def _refuse_unknown_legs(
    site: Site, orders: Sequence[Sequence[int]], over_unknown: npt.NDArray[np.bool_], nodes: npt.NDArray[np.float64]
) -> None:
    """``route.unknown_terrain = "refuse"``: no flown leg may cross terrain the DSM does not know."""
    for k, order in enumerate(orders):
        for i, j in zip([0, *order], [*order, 0]):
            if over_unknown[i, j]:
                lon, lat = site.frame.to_lonlat(*(0.5 * (nodes[i, :2] + nodes[j, :2])))
                raise InfeasibleMission(
                    f"Sortie {k + 1} would fly over terrain the DSM does not know (beyond the raster or in a nodata hole) "
                    f'near ({float(lat):.6f}, {float(lon):.6f}): set route.unknown_terrain = "climb" to cross it '
                    "route.unknown_clearance_m above the highest known ground, or use a raster that covers the margin."
                )


def _detour_legs(
    site: Site,
    detours: Detours,
    nodes: npt.NDArray[np.float64],
    i_all: npt.NDArray[np.intp],
    j_all: npt.NDArray[np.intp],
    travel: npt.NDArray[np.float64],
    lift_z: npt.NDArray[np.float64],
    model: FlightModel,
    clearance: float,
) -> dict[tuple[int, int], npt.NDArray[np.float64]]:
    """Legs i -> j (i != j) over a zone to avoid, flown around it instead: (i, j) -> the
    corners' (k, 3) path at one safe height.  ``travel`` and ``lift_z`` are updated in place."""
    crossing = detours.over(nodes[i_all], nodes[j_all])
    via: dict[tuple[int, int], npt.NDArray[np.float64]] = {}
    paths: dict[tuple[int, int], npt.NDArray[np.float64] | None] = {}
    for i, j in zip(i_all[crossing].tolist(), j_all[crossing].tolist()):
        key = (min(i, j), max(i, j))
        if key not in paths:
            paths[key] = detours.path(nodes[key[0]], nodes[key[1]])
        corners = paths[key]
        if corners is None:
            lon, lat = site.frame.to_lonlat(*nodes[i, :2])
            raise InfeasibleMission(
                f"No way around the private zones reaches the waypoint at ({float(lat):.6f}, {float(lon):.6f}): "
                "move the zone's edge or set privacy.allow_overflight = true."
            )
        corners = corners if i < j else corners[::-1]
        xy = np.vstack([nodes[i, :2], corners, nodes[j, :2]])
        # The whole way round at one height: clear of the terrain under every piece.
        _, ground, _ = leg_clearance(
            site.terrain,
            np.column_stack([xy[:-1], np.zeros(len(xy) - 1)]),
            np.column_stack([xy[1:], np.zeros(len(xy) - 1)]),
            site.terrain.cell_m,
        )
        z = max(float(ground.max()) + clearance, nodes[i, 2], nodes[j, 2])
        if np.isfinite(lift_z[i, j]):
            z = max(z, float(lift_z[i, j]))
        horizontal = model.level_s(float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum()))
        travel[i, j] = float(model.vertical_s(z - nodes[i, 2])) + horizontal + float(model.vertical_s(nodes[j, 2] - z))
        lift_z[i, j] = z
        via[(i, j)] = np.column_stack([corners, np.full(len(corners), z)])
    return via


def _sortie(
    order: Sequence[int],
    nodes: npt.NDArray[np.float64],
    home: npt.NDArray[np.float64],
    cost: npt.NDArray[np.float64],
    arcs: _Arcs,
    lift_z: npt.NDArray[np.float64],
    via: Mapping[tuple[int, int], npt.NDArray[np.float64]] | None = None,
) -> Sortie:
    """Expand a node order (photo nodes 1..n, depot implied) into the flown 3D path and timings."""
    seq = [0, *order, 0]
    points = [home, nodes[0]]
    arrival = []
    t = 0.0
    via = via or {}
    for i, j in zip(seq[:-1], seq[1:]):
        z = lift_z[i, j]
        if (i, j) in via:
            if z > nodes[i, 2] + 1e-9:
                points.append(np.array([nodes[i, 0], nodes[i, 1], z]))
            points.extend(via[(i, j)])
            if z > nodes[j, 2] + 1e-9:
                points.append(np.array([nodes[j, 0], nodes[j, 1], z]))
        elif np.isfinite(z):
            points.append(np.array([nodes[i, 0], nodes[i, 1], z]))
            points.append(np.array([nodes[j, 0], nodes[j, 1], z]))
        points.append(nodes[j])
        if j != 0:
            arrival.append(t + cost[i, j] - arcs.there[i, j])
        t += cost[i, j]
    points.append(home)
    path = np.array(points)
    distance = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
    into = (np.asarray(seq[:-2], dtype=np.intp), np.asarray(seq[1:-1], dtype=np.intp))
    return Sortie(
        photos=np.asarray(order, dtype=np.int64) - 1,
        path=path,
        arrival_s=np.array(arrival),
        time_s=float(t),
        distance_m=distance,
        stops=arcs.stops[into],
        speed_mps=arcs.speed[into],
    )


def check_reachable(
    site: Site, route_spec: RouteSpec, network_spec: NetworkSpec, camera: Camera, avoid: shapely.Geometry | None = None
) -> None:
    """Refuse, before any optimisation, a battery that cannot reach the far corners of the site,
    or a ``route.home`` inside the zones ``avoid``.

    Home is ``route.home`` or the AOI edge point nearest the AOI's centre; each corner of the
    AOI's bounding box at the highest allowed photo height must be reachable and left again.
    """
    model = FlightModel.from_spec(route_spec, camera)
    centre = site.aoi_local.centroid
    fake = np.array([[centre.x, centre.y, 0.0, 0.0, -90.0]])
    home = choose_home(site, fake, route_spec, avoid) + [0.0, 0.0, route_spec.min_clearance_m]
    xmin, ymin, xmax, ymax = site.aoi_local.bounds
    corners = np.array([[x, y] for x in (xmin, xmax) for y in (ymin, ymax)])
    top = min(network_spec.max_agl_m, network_spec.ceiling_agl_m)
    corners = np.column_stack([corners, site.terrain.height_at(corners[:, 0], corners[:, 1]) + top])
    up, down = model.takeoff_landing_s(route_spec.min_clearance_m)
    there = model.straight_s(home[None, :], corners) + up
    back = model.straight_s(corners, home[None, :]) + down
    needed = there + back + model.hold_s + model.settle_s
    battery_s = route_spec.battery_min * 60.0 * (1.0 - route_spec.reserve_pct / 100.0)
    if needed.max() > battery_s:
        raise InfeasibleMission(
            f"Reaching the far side of the AOI and returning takes {needed.max() / 60:.1f} min, more than the usable battery "
            f"of {battery_s / 60:.1f} min: raise route.battery_min, lower route.reserve_pct, or move route.home closer."
        )


def plan_routes(
    site: Site,
    poses: npt.NDArray[np.float64],
    grid_poses: npt.NDArray[np.float64],
    spec: JobSpec,
    camera: Camera,
    privacy_args: dict,
) -> tuple[Route, Route]:
    """Route stage: the network's route (around or over private zones as ``privacy_args``
    say) and the standard grid's, with the job's seed."""
    route = plan_route(site, poses, spec.route, spec.network, camera, seed=spec.optimizer.seed, **privacy_args)
    return route, plan_route(site, grid_poses, spec.route, spec.network, camera, seed=spec.optimizer.seed)
