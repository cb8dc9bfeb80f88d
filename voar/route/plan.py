"""From a camera network to a flyable plan: home, leg costs with clearance, order, sorties.

Node 0 is home (the take-off point, ``min_clearance_m`` above the ground there; take-off and
landing are vertical), nodes 1..n the photos.  The cost of arc i -> j is the leg's flight time
(lifted over terrain where needed, see ``flight``) plus, for a photo j, its hold, gimbal settle
and yaw turn; arcs from and to home also carry the take-off and the landing.  The order is a
tour solve when one battery and the waypoint limit allow a single sortie, else a vehicle-routing
solve with a time dimension (battery) and a count dimension (waypoints), both with OR-Tools.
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
    from voar.config import JobSpec, NetworkSpec, RouteSpec
    from voar.site import Site


@dataclass(frozen=True)
class Sortie:
    """One battery's flight: photo indices in order, the 3D polyline, and timings.

    ``path`` is (k, 3): home on the ground, home at clearance height, every waypoint (lifted
    legs add their climb and descent corners), home at clearance height, home on the ground.
    ``arrival_s`` is the planned arrival time at each photo since take-off.
    """

    photos: np.ndarray
    path: np.ndarray
    arrival_s: np.ndarray
    time_s: float
    distance_m: float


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

    model = FlightModel.from_spec(route_spec)
    clearance = route_spec.min_clearance_m
    home = choose_home(site, poses, route_spec, avoid)
    home_air = home + [0.0, 0.0, clearance]
    nodes = np.vstack([home_air, poses[:, :3]])
    takeoff_heading = np.nan if route_spec.takeoff_heading_deg is None else route_spec.takeoff_heading_deg
    yaw = np.concatenate([[takeoff_heading], poses[:, 3]])
    n = len(nodes)
    a = np.repeat(nodes, n, axis=0)
    b = np.tile(nodes, (n, 1))
    step = site.terrain.cell_m
    min_clear, max_ground, _ = leg_clearance(site.terrain, a, b, step)
    straight = model.straight_s(a, b)
    z_safe = np.maximum(max_ground + clearance, np.maximum(a[:, 2], b[:, 2]))
    lifted = min_clear < clearance - 1e-9
    unknown_clear, unknown_top = unknown_clearance(site.terrain, a, b, step)
    over_unknown = np.isfinite(unknown_top)
    if route_spec.unknown_terrain == "climb":
        # Over terrain the DSM does not know, the aircraft keeps unknown_clearance_m above the
        # highest known ground around it (a building there would be invisible to the plan).
        low = unknown_clear < route_spec.unknown_clearance_m - 1e-9
        z_safe = np.where(low, np.maximum(z_safe, unknown_top + route_spec.unknown_clearance_m), z_safe)
        lifted |= low
    if over is not None and over_agl_m is not None:
        crossing = Detours(over).over(a, b)
        low = crossing & (z_safe < max_ground + over_agl_m)
        z_safe = np.where(low, max_ground + over_agl_m, z_safe)
        lifted |= low
    travel = np.where(lifted, model.lifted_s(a, b, z_safe), straight).reshape(n, n)
    lift_z = np.where(lifted, z_safe, np.nan).reshape(n, n)
    via = {}
    if avoid is not None:
        via = _detour_legs(site, Detours(avoid), nodes, travel, lift_z, model, clearance, route_spec)
    np.fill_diagonal(travel, 0.0)

    photo = np.zeros((n, n))
    # From home the aircraft turns from its take-off heading (the longest turn if not known).
    photo[:, 1:] = model.photo_s(yaw[:, None], yaw[None, 1:])
    takeoff_s = clearance / model.climb_mps
    landing_s = clearance / model.descent_mps
    cost = travel + photo
    cost[0, 1:] += takeoff_s
    cost[1:, 0] += landing_s
    np.fill_diagonal(cost, 0.0)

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
    orders = solve_sorties(cost, battery_s, route_spec.max_waypoints, route_spec.solver, seed)
    if route_spec.unknown_terrain == "refuse":
        _refuse_unknown_legs(site, orders, over_unknown.reshape(n, n), nodes)
    sorties = [_sortie(order, nodes, home, cost, photo, lift_z, via) for order in orders]
    # Clearance and ceiling over what is really flown (vertical take-off and landing excluded).
    flown_min, flown_max = math.inf, -math.inf
    for s in sorties:
        legs_a, legs_b = s.path[1:-2], s.path[2:-1]
        mc, _, ma = leg_clearance(site.terrain, legs_a, legs_b, step)
        flown_min, flown_max = min(flown_min, float(mc.min())), max(flown_max, float(ma.max()))
    if flown_max > network_spec.ceiling_agl_m + 1e-6:
        raise InfeasibleMission(
            f"The route rises to {flown_max:.1f} m above ground, over the ceiling network.ceiling_agl_m = {network_spec.ceiling_agl_m:g} m "
            "(a leg lifted over high ground crosses low ground): lower route.min_clearance_m or add photos on the high ground."
        )
    notes = [
        f"home {'from route.home' if route_spec.home else 'on the AOI edge nearest the photos'}",
        f"{int(lifted.sum())} of {n * (n - 1)} candidate legs needed lifting over terrain",
    ]
    if route_spec.max_flight_min is not None and len(orders) > 1:
        notes.append(
            f"the photos need {len(orders)} sorties of at most route.max_flight_min = {route_spec.max_flight_min:g} min: "
            "the search did not fit them into one (give it more generations, or lower the cap a little to leave room for the route's lifts)"
        )
    detoured = [(i, j) for order in orders for i, j in zip([0, *order], [*order, 0]) if (i, j) in via]
    if detoured:
        notes.append(f"{len(detoured)} flown legs go around private zones (privacy.allow_overflight = false)")
    flown_unknown = sum(int(over_unknown.reshape(n, n)[i, j]) for order in orders for i, j in zip([0, *order], [*order, 0]))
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
    )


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
    travel: npt.NDArray[np.float64],
    lift_z: npt.NDArray[np.float64],
    model: FlightModel,
    clearance: float,
    route_spec: RouteSpec,
) -> dict[tuple[int, int], npt.NDArray[np.float64]]:
    """Legs over a zone to avoid, flown around it instead: (i, j) -> the corners' (k, 3) path
    at one safe height.  ``travel`` and ``lift_z`` are updated in place."""
    n = len(nodes)
    i_all, j_all = np.nonzero(~np.eye(n, dtype=bool))
    crossing = detours.over(nodes[i_all], nodes[j_all])
    via, paths = {}, {}
    for i, j in zip(i_all[crossing], j_all[crossing]):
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
        horizontal = float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum()) / model.speed_mps
        travel[i, j] = (z - nodes[i, 2]) / model.climb_mps + horizontal + (z - nodes[j, 2]) / model.descent_mps
        lift_z[i, j] = z
        via[(i, j)] = np.column_stack([corners, np.full(len(corners), z)])
    return via


def _sortie(
    order: Sequence[int],
    nodes: npt.NDArray[np.float64],
    home: npt.NDArray[np.float64],
    cost: npt.NDArray[np.float64],
    photo: npt.NDArray[np.float64],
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
            arrival.append(t + cost[i, j] - photo[i, j])
        t += cost[i, j]
    points.append(home)
    path = np.array(points)
    distance = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
    return Sortie(
        photos=np.asarray(order, dtype=np.int64) - 1, path=path, arrival_s=np.array(arrival), time_s=float(t), distance_m=distance
    )


def check_reachable(site: Site, route_spec: RouteSpec, network_spec: NetworkSpec, avoid: shapely.Geometry | None = None) -> None:
    """Refuse, before any optimisation, a battery that cannot reach the far corners of the site,
    or a ``route.home`` inside the zones ``avoid``.

    Home is ``route.home`` or the AOI edge point nearest the AOI's centre; each corner of the
    AOI's bounding box at the highest allowed photo height must be reachable and left again.
    """
    model = FlightModel.from_spec(route_spec)
    centre = site.aoi_local.centroid
    fake = np.array([[centre.x, centre.y, 0.0, 0.0, -90.0]])
    home = choose_home(site, fake, route_spec, avoid) + [0.0, 0.0, route_spec.min_clearance_m]
    xmin, ymin, xmax, ymax = site.aoi_local.bounds
    corners = np.array([[x, y] for x in (xmin, xmax) for y in (ymin, ymax)])
    top = min(network_spec.max_agl_m, network_spec.ceiling_agl_m)
    corners = np.column_stack([corners, site.terrain.height_at(corners[:, 0], corners[:, 1]) + top])
    there = model.straight_s(home[None, :], corners) + route_spec.min_clearance_m / model.climb_mps
    back = model.straight_s(corners, home[None, :]) + route_spec.min_clearance_m / model.descent_mps
    needed = there + back + model.hold_s + model.settle_s
    battery_s = route_spec.battery_min * 60.0 * (1.0 - route_spec.reserve_pct / 100.0)
    if needed.max() > battery_s:
        raise InfeasibleMission(
            f"Reaching the far side of the AOI and returning takes {needed.max() / 60:.1f} min, more than the usable battery "
            f"of {battery_s / 60:.1f} min: raise route.battery_min, lower route.reserve_pct, or move route.home closer."
        )


def plan_routes(
    site: Site, poses: npt.NDArray[np.float64], grid_poses: npt.NDArray[np.float64], spec: JobSpec, privacy_args: dict
) -> tuple[Route, Route]:
    """Route stage: the network's route (around or over private zones as ``privacy_args``
    say) and the standard grid's, with the job's seed."""
    route = plan_route(site, poses, spec.route, spec.network, seed=spec.optimizer.seed, **privacy_args)
    return route, plan_route(site, grid_poses, spec.route, spec.network, seed=spec.optimizer.seed)
