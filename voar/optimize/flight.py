"""Flight time inside the search: what the islands subtract from a network's score.

With ``fitness.flight_weight = w`` a network's score in the search is its objective's score
less ``w`` times the survey's weight ``W`` (the score of every surface sample seen once) per
minute of its estimated flight (``voar.route.estimate``).  With ``route.max_flight_min`` each
minute of estimated flight beyond ``CAP_SHARE`` of the cap costs ``OVER_CAP_WEIGHT`` W more:
steep enough that no network the search keeps stays beyond it, gentle enough that coverage
still ranks the networks it draws back.  A cap without a flight weight also gets
``CAP_FLIGHT_WEIGHT``: a gentle pull towards shorter flights leads the islands into the cap
instead of against its wall (on the demo at 12 min, 500 generations: 92.3 % functional coverage
in 11.6 min with it, 89.2 % in 11.4 min without).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from voar.route.estimate import FlightEstimate, flight_estimate_for

if TYPE_CHECKING:
    from voar.camera import Camera
    from voar.config import JobSpec
    from voar.kernels.scene import Scene
    from voar.site import Site

#: The search keeps the estimate within this share of route.max_flight_min: room for the
#: route's lifts over terrain and its other home, which the estimate leaves out.
CAP_SHARE = 0.95
#: Score lost per minute of estimated flight beyond the cap, in units of the survey's weight.
OVER_CAP_WEIGHT = 2.0
#: The flight weight a cap brings when the job sets none.
CAP_FLIGHT_WEIGHT = 0.3


@dataclass(frozen=True)
class FlightTerm:
    estimate: FlightEstimate
    per_s: float  # score subtracted per second of estimated flight
    cap_s: float  # estimated flight the search allows (inf: no cap)
    over_per_s: float  # score subtracted per second beyond it

    def penalty(self, poses: np.ndarray) -> np.ndarray:
        """Score each network of ``poses`` (k, n, 5) loses to its flight."""
        t = self.estimate.of_many(poses)
        return self.per_s * t + self.over_per_s * np.maximum(t - self.cap_s, 0.0)


def flight_term_for(site: Site, scene: Scene, spec: JobSpec, camera: Camera) -> FlightTerm | None:
    """The job's flight term, or None when neither ``fitness.flight_weight`` nor
    ``route.max_flight_min`` asks for one (the search then scores coverage alone)."""
    weight, cap = spec.fitness.flight_weight, spec.route.max_flight_min
    if weight <= 0.0 and cap is None:
        return None
    if weight <= 0.0:
        weight = CAP_FLIGHT_WEIGHT
    total = float(scene.weight[scene.weight > 0].sum())
    return FlightTerm(
        estimate=flight_estimate_for(site, spec.route, camera),
        per_s=weight * total / 60.0,
        cap_s=math.inf if cap is None else CAP_SHARE * cap * 60.0,
        over_per_s=OVER_CAP_WEIGHT * total / 60.0,
    )
