"""The flight-time estimate the search scores networks with (``voar.kernels.flight``), set up
for a site and a job: home, the flight-time model's constants, take-off and landing.

Home is where the route will most likely take off before the network is known: ``route.home``
if given, else the AOI edge point nearest the AOI's centre (``check_reachable``'s), at
``route.min_clearance_m``.  The route itself (``plan_route``) later takes the edge point
nearest the photos' centre, lifts legs over the terrain and may split sorties; how far the
estimate lands from it is measured in ``benchmarks/tradeoff.py``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from voar.kernels.flight import flight_estimates_s
from voar.route.flight import FlightModel

if TYPE_CHECKING:
    from voar.camera import Camera
    from voar.config import RouteSpec
    from voar.site import Site
    from voar.site.terrain import TerrainGrid


@dataclass(frozen=True)
class FlightEstimate:
    home: np.ndarray  # (3,) local, at take-off height
    model: FlightModel
    params: np.ndarray  # the kernels' layout (``FlightModel.params``)
    fixed_s: float  # take-off and landing
    terrain: TerrainGrid  # for each photo's height above the ground, which sets its pass speed

    def of(self, poses: np.ndarray) -> float:
        """Estimated flight time of one network (n, 5), seconds."""
        return float(self.of_many(np.asarray(poses, np.float64)[None])[0])

    def of_many(self, poses: np.ndarray) -> np.ndarray:
        """Estimated flight time of each network of ``poses`` (k, n, 5), seconds."""
        poses = np.ascontiguousarray(poses, dtype=np.float64)
        agl = poses[..., 2] - self.terrain.height_at(poses[..., 0], poses[..., 1])
        v_pass = np.ascontiguousarray(self.model.pass_speed(agl))
        return flight_estimates_s(poses, v_pass, self.home, self.params, self.fixed_s)


def flight_estimate_for(site: Site, route_spec: RouteSpec, camera: Camera) -> FlightEstimate:
    """The estimate for a job's site, ``[route]`` and camera."""
    from voar.route.plan import choose_home

    model = FlightModel.from_spec(route_spec, camera)
    centre = site.aoi_local.centroid
    home = choose_home(site, np.array([[centre.x, centre.y, 0.0, 0.0, -90.0]]), route_spec)
    clearance = route_spec.min_clearance_m
    heading = np.nan if route_spec.takeoff_heading_deg is None else float(route_spec.takeoff_heading_deg)
    return FlightEstimate(
        home=np.array([home[0], home[1], home[2] + clearance]),
        model=model,
        params=model.params(heading),
        fixed_s=sum(model.takeoff_landing_s(clearance)),
        terrain=site.terrain,
    )
