"""The camera-network problem: genome layout, bounds, decoding to absolute poses.

A genome is (n_cam, 5): x, y (local m), height above ground (m), yaw (deg, [0, 360)), pitch
(deg).  Heights are kept above ground so every genome respects the clearance and the ceiling
by construction; ``decode`` adds the DSM height under each camera, and gives nadir and
near-nadir cameras the site heading where the job fixes one (``network.heading``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy import ndimage

from voar.errors import ConfigError
from voar.grid import longest_edge_angle_deg

if TYPE_CHECKING:
    from voar.camera import Camera
    from voar.config import NetworkSpec
    from voar.site import Site
    from voar.site.terrain import TerrainGrid

X, Y, AGL, YAW, PITCH = range(5)
#: Cameras pitched at or below this look down: their yaw only turns the image about its centre.
NEAR_NADIR_DEG = -80.0


@dataclass(frozen=True)
class Problem:
    """Bounds and decoding of camera-network genomes.

    Attributes
    ----------
    n_cam : int
        Photos in the network.
    lower, upper : (5,) float64
        Gene bounds (yaw is periodic over [0, 360)).
    free : (5,) bool
        Genes the operators may change (pitch is fixed for a nadir-only gimbal).
    terrain : TerrainGrid
        For decoding heights above ground into absolute heights.
    heading_deg : float or None
        Yaw of every camera pitched at or below ``NEAR_NADIR_DEG`` (None: the genome's yaw).
    snap_row, snap_col : (ny, nx) int64, or (0, 0) where every node may be stood over
        Per terrain node, the nearest node a camera may stand nearest to
        (``TerrainGrid.standable``): ``clip`` moves a camera over unknown terrain there.
    flight : voar.optimize.flight.FlightTerm or None
        What the search subtracts from a network's score for its estimated flight (None: nothing).
    """

    n_cam: int
    lower: np.ndarray
    upper: np.ndarray
    free: np.ndarray
    terrain: Any
    heading_deg: float | None = None
    snap_row: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), np.int64))
    snap_col: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), np.int64))
    flight: Any = None

    def decode(self, genome: np.ndarray) -> np.ndarray:
        """(n_cam, 5) poses x, y, z (absolute), yaw_deg, pitch_deg."""
        poses = np.array(genome, dtype=np.float64, copy=True)
        poses[:, AGL] = self.terrain.height_at(genome[:, X], genome[:, Y]) + genome[:, AGL]
        if self.heading_deg is not None:
            poses[:, YAW] = np.where(genome[:, PITCH] <= NEAR_NADIR_DEG, self.heading_deg, genome[:, YAW])
        return poses

    def encode(self, poses: np.ndarray) -> np.ndarray:
        """Inverse of ``decode``, clipped into the bounds (e.g. to seed with the grid)."""
        genome = np.array(poses, dtype=np.float64, copy=True)
        genome[:, AGL] = poses[:, 2] - self.terrain.height_at(poses[:, 0], poses[:, 1])
        return self.clip(genome)

    def random(self, rng: np.random.Generator, n: int | None = None) -> np.ndarray:
        """Uniform random cameras within the bounds (thesis initialisation), none over unknown terrain."""
        n = self.n_cam if n is None else n
        return self.clip(self.lower + rng.random((n, 5)) * (self.upper - self.lower))

    def clip(self, genome: np.ndarray) -> np.ndarray:
        """Genes into their bounds, and cameras over unknown terrain onto the nearest known node."""
        out = np.clip(genome, self.lower, self.upper)
        out[:, YAW] = np.mod(genome[:, YAW], 360.0)
        if self.snap_row.size:
            t = self.terrain
            row, col = t.nearest_node(out[:, X], out[:, Y])
            moved = (self.snap_row[row, col] != row) | (self.snap_col[row, col] != col)
            if moved.any():
                r, c = self.snap_row[row[moved], col[moved]], self.snap_col[row[moved], col[moved]]
                out[moved, X] = t.x0_m + c * t.cell_m
                out[moved, Y] = t.y0_m - r * t.cell_m
        return out

    def over_known(self, genomes: np.ndarray) -> np.ndarray:
        """(n,) bool: cameras that ``clip`` leaves where they are (over known terrain)."""
        if not self.snap_row.size:
            return np.ones(len(genomes), bool)
        row, col = self.terrain.nearest_node(genomes[:, X], genomes[:, Y])
        return (self.snap_row[row, col] == row) & (self.snap_col[row, col] == col)


def problem_for(site: Site, camera: Camera, network: NetworkSpec, objective: str = "thesis") -> Problem:
    """Bounds from the job: AOI bbox plus the site margin, heights in [min_agl, max_agl] under
    the ceiling, yaw all round, pitch fixed (nadir) or within both the job's and the gimbal's range."""
    xmin, ymin, xmax, ymax = site.aoi_local.bounds
    t = site.terrain
    gx0, gy1, gx1, gy0 = t.bounds_m
    # Cameras stay over the terrain grid so their height above ground is defined.
    xmin, xmax = max(xmin - _margin(site), gx0), min(xmax + _margin(site), gx1)
    ymin, ymax = max(ymin - _margin(site), gy1), min(ymax + _margin(site), gy0)
    top = min(network.max_agl_m, network.ceiling_agl_m)
    if network.pitch == "nadir":
        pitch_lo = pitch_hi = -90.0
        if camera.gimbal_pitch_min_deg > -90.0:
            raise ConfigError(
                f"Camera '{camera.name}' cannot point straight down (gimbal from {camera.gimbal_pitch_min_deg:g} deg): use network.pitch = \"free\"."
            )
    else:
        pitch_lo = max(network.pitch_min_deg, camera.gimbal_pitch_min_deg)
        pitch_hi = min(network.pitch_max_deg, camera.gimbal_pitch_max_deg)
        if pitch_lo > pitch_hi:
            raise ConfigError(
                f"network.pitch_min_deg..pitch_max_deg ({network.pitch_min_deg:g}..{network.pitch_max_deg:g}) lies outside "
                f"the gimbal range of '{camera.name}' ({camera.gimbal_pitch_min_deg:g}..{camera.gimbal_pitch_max_deg:g}): choose pitches the gimbal can hold."
            )
    lower = np.array([xmin, ymin, network.min_agl_m, 0.0, pitch_lo])
    upper = np.array([xmax, ymax, top, np.nextafter(360.0, 0.0), pitch_hi])
    site_heading = network.heading == "site" or (network.heading == "auto" and objective == "reconstruction")
    heading = longest_edge_angle_deg(site.aoi_local) if site_heading else None
    # A nadir camera's yaw is the heading's: no gene to search.
    free = np.array([True, True, True, heading is None or pitch_hi > NEAR_NADIR_DEG, pitch_hi > pitch_lo])
    snap_row, snap_col = _snap_to_standable(t, lower, upper)
    return Problem(
        n_cam=int(network.photos), lower=lower, upper=upper, free=free, terrain=t, heading_deg=heading, snap_row=snap_row, snap_col=snap_col
    )


def _snap_to_standable(terrain: TerrainGrid, lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per node, the row and column of the nearest node a camera may stand at (empty: all may).

    Only nodes within the position bounds count, so a snapped camera stays inside them.
    """
    standable = terrain.standable
    if standable.all():
        return np.zeros((0, 0), np.int64), np.zeros((0, 0), np.int64)
    gx, gy = np.meshgrid(terrain.xs_m, terrain.ys_m)
    standable = standable & (gx >= lower[X]) & (gx <= upper[X]) & (gy >= lower[Y]) & (gy <= upper[Y])
    if not standable.any():
        raise ConfigError("The terrain has no node a camera can stand over with known ground all round: use a raster that covers the AOI.")
    rows, cols = ndimage.distance_transform_edt(~standable, return_distances=False, return_indices=True)
    return np.ascontiguousarray(rows, np.int64), np.ascontiguousarray(cols, np.int64)


def _margin(site: Site) -> float:
    """The margin the terrain grid was built with (cells beyond the AOI bbox)."""
    xmin, ymin, xmax, ymax = site.aoi_local.bounds
    gx0, gy1, gx1, gy0 = site.terrain.bounds_m
    return max(0.0, min(xmin - gx0, gx1 - xmax, ymin - gy1, gy0 - ymax))
