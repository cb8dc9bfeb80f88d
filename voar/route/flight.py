"""The flight-time model, and terrain clearance of straight legs.

One model times every flight VOAR reports or optimises: the route's order and sorties, the
search's flight term (``voar.kernels.flight``, the same functions compiled), the missions'
arrival times and the report.  A multirotor flies horizontally and vertically at once, each up
to its own limit, as ArduPilot's and PX4's waypoint controllers do; horizontally it speeds up
and slows down along an S-curve with the controller's acceleration and jerk limits
(``route.accel_mps2``, ``route.jerk_mps3``).

At a photo the aircraft either flies through or stops (``voar.kernels.flight.photo_arc_s``):

- **on the move** (``route.photos_on_the_move``), when the heading and gimbal turn from the
  previous photo, with the gimbal's settle, fit in the leg: the leg is flown at the photo's
  pass speed, at most ``route.speed_mps`` and at most ``blur_px * GSD / exposure_s``, the speed
  at which the image smears ``route.blur_px`` pixels of the GSD at the photo's height over the
  ground during the exposure; and photos come no faster than ``route.photo_interval_s``;
- **stopped**, otherwise: the leg at ``route.speed_mps``, braking to the photo, then the turn
  (heading at ``yaw_rate_dps`` and gimbal at ``gimbal_rate_dps`` together), ``settle_s`` and
  ``hold_s``; at the first photo of a sortie the turn is from the take-off heading
  (``route.takeoff_heading_deg``), and when that is not known, the longest turn there is.

A leg that would pass closer to the DSM than ``min_clearance_m`` is lifted: the aircraft climbs
vertically first to the lowest safe altitude over the whole leg, traverses level, then descends
to the waypoint; its time is the sum of the three parts.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from voar.kernels import flight as kernel

if TYPE_CHECKING:
    from voar.camera import Camera
    from voar.config import RouteSpec
    from voar.site.terrain import TerrainGrid


@dataclass(frozen=True)
class FlightModel:
    speed_mps: float = 4.0
    climb_mps: float = 2.5
    descent_mps: float = 1.5
    yaw_rate_dps: float = 60.0
    gimbal_rate_dps: float = 30.0
    accel_mps2: float = 2.5
    jerk_mps3: float = 1.0
    accel_z_mps2: float = 1.0
    jerk_z_mps3: float = 5.0
    #: The last metres down to the ground at home (ArduPilot's LAND_SPEED), m/s.
    land_speed_mps: float = 0.5
    settle_s: float = 1.0
    hold_s: float = 4.0
    photos_on_the_move: bool = False
    photo_interval_s: float = 2.0
    exposure_s: float = 0.002
    blur_px: float = 0.5
    pass_speed_max_mps: float | None = None
    #: Metres of GSD per metre of distance: the camera's pixel pitch over its focal length.
    gsd_per_m: float = 0.0

    @classmethod
    def from_spec(cls, route: RouteSpec, camera: Camera) -> FlightModel:
        values = {name: getattr(route, name) for name in cls.__dataclass_fields__ if name != "gsd_per_m"}
        return cls(**values, gsd_per_m=float(camera.gsd_m(1.0)))

    def params(self, home_yaw_deg: float = np.nan) -> npt.NDArray[np.float64]:
        """The kernels' ``params`` array (``voar.kernels.flight``'s layout)."""
        p = np.empty(kernel.N_PARAMS)
        p[kernel.SPEED], p[kernel.CLIMB], p[kernel.DESCENT] = self.speed_mps, self.climb_mps, self.descent_mps
        p[kernel.YAW_RATE], p[kernel.GIMBAL_RATE] = self.yaw_rate_dps, self.gimbal_rate_dps
        p[kernel.ACCEL], p[kernel.JERK] = self.accel_mps2, self.jerk_mps3
        p[kernel.SETTLE], p[kernel.HOLD], p[kernel.INTERVAL] = self.settle_s, self.hold_s, self.photo_interval_s
        p[kernel.ON_THE_MOVE] = 1.0 if self.photos_on_the_move else 0.0
        p[kernel.HOME_YAW] = home_yaw_deg
        p[kernel.ACCEL_Z], p[kernel.JERK_Z] = self.accel_z_mps2, self.jerk_z_mps3
        p[kernel.PASS_MAX] = np.inf if self.pass_speed_max_mps is None else self.pass_speed_max_mps
        return p

    def pass_speed(self, agl_m: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """The fastest (m/s) a photo on the move may be passed, ``agl_m`` above the ground:
        cruise, or slower where the exposure would smear more than ``blur_px`` of the GSD there
        (the legs to it are flown no faster; the autopilot may pass its waypoint slower,
        ``exit_speed``)."""
        gsd = self.gsd_per_m * np.maximum(np.asarray(agl_m, dtype=np.float64), 0.0)
        return np.minimum(self.speed_mps, self.blur_px * gsd / self.exposure_s)

    def exit_speed(self, v_pass: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """The speed a photo on the move is passed at and left at (``exit_s``)."""
        cap = np.inf if self.pass_speed_max_mps is None else self.pass_speed_max_mps
        return np.minimum(np.asarray(v_pass, dtype=np.float64), cap)

    def straight_s(self, a: np.ndarray, b: np.ndarray, v0: npt.ArrayLike = 0.0, v1: npt.ArrayLike = 0.0) -> np.ndarray:
        """Time of straight legs a -> b (..., 3) at cruise speed, entering at ``v0`` and leaving at ``v1``."""
        d = np.hypot(b[..., 0] - a[..., 0], b[..., 1] - a[..., 1])
        dz = b[..., 2] - a[..., 2]
        shape = np.broadcast_shapes(d.shape, np.shape(v0), np.shape(v1))
        d_, dz_, v0_, v1_ = (_flat(x, shape) for x in (d, dz, v0, v1))
        vmax = np.full(d_.shape, self.speed_mps)
        return kernel.legs_s(d_, dz_, v0_, v1_, vmax, self.params()).reshape(shape)

    def lifted_s(self, a: np.ndarray, b: np.ndarray, z_safe: np.ndarray) -> np.ndarray:
        """Climb to ``z_safe`` over a, traverse level, descend to b (stopped at both corners)."""
        level_a = np.concatenate([a[..., :2], np.asarray(z_safe)[..., None]], axis=-1)
        level_b = np.concatenate([b[..., :2], np.asarray(z_safe)[..., None]], axis=-1)
        return self.vertical_s(z_safe - a[..., 2]) + self.straight_s(level_a, level_b) + self.vertical_s(b[..., 2] - z_safe)

    def vertical_s(self, dz: npt.ArrayLike) -> np.ndarray:
        """A vertical move of ``dz`` metres (up > 0) from a hover to a hover."""
        dz = np.asarray(dz, dtype=np.float64)
        zero = np.zeros(dz.shape)
        return self.straight_s(np.stack([zero, zero, zero], axis=-1), np.stack([zero, zero, dz], axis=-1))

    def takeoff_landing_s(self, clearance_m: float) -> tuple[float, float]:
        """Seconds of the vertical take-off to ``clearance_m`` and of the landing from it, the
        last of it at ``land_speed_mps``."""
        up = float(self.vertical_s(clearance_m))
        land = dataclasses.replace(self, descent_mps=min(self.descent_mps, self.land_speed_mps))
        return up, float(land.vertical_s(-clearance_m))

    def level_s(self, distance_m: float) -> float:
        """A level leg of ``distance_m`` from a stop to a stop."""
        return float(kernel.horizontal_s(distance_m, 0.0, 0.0, self.speed_mps, self.accel_mps2, self.jerk_mps3))

    def turn_s(self, yaw0: npt.ArrayLike, yaw1: npt.ArrayLike, pitch0: npt.ArrayLike, pitch1: npt.ArrayLike) -> np.ndarray:
        """Heading and gimbal turn between poses (NaN heading: the longest turn), seconds."""
        shape = np.broadcast_shapes(*(np.shape(x) for x in (yaw0, yaw1, pitch0, pitch1)))
        y0, y1, p0, p1 = (_flat(x, shape) for x in (yaw0, yaw1, pitch0, pitch1))
        return kernel.turns_s(y0, y1, p0, p1, self.params()).reshape(shape)

    def photo_arcs(
        self, a: np.ndarray, b: np.ndarray, v_from: npt.ArrayLike, v_to: npt.ArrayLike, turn: npt.ArrayLike
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(leg s, s at the photo, stops) of straight legs a -> b to photos (``photo_arc_s``)."""
        d = np.hypot(b[..., 0] - a[..., 0], b[..., 1] - a[..., 1])
        dz = b[..., 2] - a[..., 2]
        shape = np.broadcast_shapes(d.shape, np.shape(v_from), np.shape(v_to), np.shape(turn))
        d_, dz_, v0_, v1_, turn_ = (_flat(x, shape) for x in (d, dz, v_from, v_to, turn))
        leg, there, stops = kernel.photo_arcs_s(d_, dz_, v0_, v1_, turn_, self.params())
        return leg.reshape(shape), there.reshape(shape), stops.reshape(shape)

    def stop_s(self, v_exit: npt.ArrayLike, turn: npt.ArrayLike) -> np.ndarray:
        """Seconds at photos the aircraft stops for (``voar.kernels.flight.stop_s``)."""
        shape = np.broadcast_shapes(np.shape(v_exit), np.shape(turn))
        return kernel.stops_at_s(_flat(v_exit, shape), _flat(turn, shape), self.params()).reshape(shape)


def _flat(x: npt.ArrayLike, shape: tuple[int, ...]) -> npt.NDArray[np.float64]:
    """``x`` broadcast to ``shape`` as a contiguous flat float64 array (the kernels' input)."""
    return np.ascontiguousarray(np.broadcast_to(np.asarray(x, dtype=np.float64), shape)).ravel()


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
