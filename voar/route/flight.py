"""Flight-time model and terrain clearance of straight legs.

Timing: a multirotor flies horizontally and vertically at once, each up to its own limit, so a
straight leg takes max(horizontal / speed, climb / climb rate) or max(horizontal / speed,
drop / descent rate) — the way ArduPilot's and PX4's waypoint controllers scale their speeds.
A leg that would pass closer to the DSM than ``min_clearance_m`` is lifted: the aircraft climbs
vertically first to the lowest safe altitude over the whole leg, traverses level, then descends
to the waypoint; its time is the sum of the three parts.  At each photo it holds ``hold_s``,
waits ``settle_s`` for the gimbal and turns its yaw at ``yaw_rate_dps``; at the first photo of a
sortie the turn is from the take-off heading (``route.takeoff_heading_deg``), and when that is not
known, the longest turn there is.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from voar.config import section_values

if TYPE_CHECKING:
    from voar.config import RouteSpec
    from voar.site.terrain import TerrainGrid


@dataclass(frozen=True)
class FlightModel:
    speed_mps: float = 4.0
    climb_mps: float = 2.5
    descent_mps: float = 1.5
    yaw_rate_dps: float = 60.0
    settle_s: float = 1.0
    hold_s: float = 4.0

    @classmethod
    def from_spec(cls, route: RouteSpec) -> FlightModel:
        return cls(**section_values(cls, route))

    def straight_s(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Time of straight legs a -> b (..., 3), horizontal and vertical flown together."""
        horizontal = np.hypot(b[..., 0] - a[..., 0], b[..., 1] - a[..., 1]) / self.speed_mps
        dz = b[..., 2] - a[..., 2]
        vertical = np.where(dz >= 0, dz / self.climb_mps, -dz / self.descent_mps)
        return np.maximum(horizontal, vertical)

    def lifted_s(self, a: np.ndarray, b: np.ndarray, z_safe: np.ndarray) -> np.ndarray:
        """Climb to ``z_safe`` over a, traverse level, descend to b."""
        horizontal = np.hypot(b[..., 0] - a[..., 0], b[..., 1] - a[..., 1]) / self.speed_mps
        return (z_safe - a[..., 2]) / self.climb_mps + horizontal + (z_safe - b[..., 2]) / self.descent_mps

    def photo_s(self, yaw_from_deg: npt.ArrayLike, yaw_to_deg: npt.ArrayLike) -> np.ndarray:
        """Hold, gimbal settle and the yaw turn at a photo waypoint (``turn_deg``)."""
        return self.hold_s + self.settle_s + turn_deg(yaw_from_deg, yaw_to_deg) / self.yaw_rate_dps


def turn_deg(yaw_from_deg: npt.ArrayLike, yaw_to_deg: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """The shorter turn between headings, degrees; from a heading not known (NaN), the longest
    one an aircraft may need: 180 degrees."""
    turn = np.abs((np.asarray(yaw_to_deg, float) - np.asarray(yaw_from_deg, float) + 180.0) % 360.0 - 180.0)
    return np.where(np.isnan(turn), 180.0, turn)


def leg_clearance(
    terrain: TerrainGrid, a: np.ndarray, b: np.ndarray, step_m: float
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Lowest clearance and highest ground under each straight leg a -> b, sampled every <= step_m.

    Returns (min clearance (m), max ground height (m), max height above ground (m)) per leg.
    Endpoints are included.
    """
    a, b = np.atleast_2d(a), np.atleast_2d(b)
    min_clear = np.empty(len(a))
    max_ground = np.empty(len(a))
    max_agl = np.empty(len(a))
    for sel, pts in _leg_samples(a, b, step_m):
        ground = terrain.height_at(pts[..., 0], pts[..., 1])
        agl = pts[..., 2] - ground
        min_clear[sel] = agl.min(axis=1)
        max_ground[sel] = ground.max(axis=1)
        max_agl[sel] = agl.max(axis=1)
    return min_clear, max_ground, max_agl


def unknown_clearance(
    terrain: TerrainGrid, a: np.ndarray, b: np.ndarray, step_m: float
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Where legs a -> b cross terrain the DSM does not know (``TerrainGrid.unknown_at``).

    Returns per leg (lowest clearance over the unknown stretch, highest stand-in ground under
    it): (inf, -inf) for a leg over known terrain only.  The stand-in ground of an unknown patch
    is the highest known height around it (``voar.site.terrain``).
    """
    a, b = np.atleast_2d(a), np.atleast_2d(b)
    min_clear = np.full(len(a), np.inf)
    top = np.full(len(a), -np.inf)
    if terrain.state is None:
        return min_clear, top
    for sel, pts in _leg_samples(a, b, step_m):
        unknown = terrain.unknown_at(pts[..., 0], pts[..., 1])
        ground = terrain.height_at(pts[..., 0], pts[..., 1])
        min_clear[sel] = np.where(unknown, pts[..., 2] - ground, np.inf).min(axis=1)
        top[sel] = np.where(unknown, ground, -np.inf).max(axis=1)
    return min_clear, top


def _leg_samples(a: np.ndarray, b: np.ndarray, step_m: float) -> Iterator[tuple[npt.NDArray[np.intp], np.ndarray]]:
    """(leg indices, (k, count, 3) points) per group of legs sampled with the same count."""
    length = np.hypot(b[:, 0] - a[:, 0], b[:, 1] - a[:, 1])
    n = np.maximum(np.ceil(length / step_m).astype(np.int64), 1) + 1
    # Grouped by sample count so each group is one vectorised evaluation.
    for count in np.unique(n):
        sel = np.nonzero(n == count)[0]
        t = np.linspace(0.0, 1.0, int(count))
        yield sel, a[sel, None, :] + t[None, :, None] * (b[sel, None, :] - a[sel, None, :])
