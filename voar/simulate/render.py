"""Render a plan's photos of the true scene by CPU ray casting (Embree through embreex).

Every photo is a pinhole image with the job camera's intrinsics scaled to the profile's
width, taken from the plan's pose (x, y, z, yaw, pitch, roll 0; the kernels' axes).  Each
pixel's ray finds the first face it meets; the face is shaded with the procedural texture,
band-limited to that pixel's footprint, so every view of a point agrees up to resolution.

Embree works in single precision, so the mesh is handed over relative to a local origin
(UTM northings near 4.4e6 m would otherwise be rounded to half a metre).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from voar.errors import SimulateError
from voar.kernels.reference import camera_axes

if TYPE_CHECKING:
    from voar.camera import Camera
    from voar.simulate.scene import TrueScene

__all__ = ["Intrinsics", "RayCaster", "intrinsics_for", "pixel_rays", "render_photo", "world_to_camera"]

#: Rays per Embree call: bounds the float32 copies to ~100 MB.
CHUNK_RAYS = 2_000_000


@dataclass(frozen=True)
class Intrinsics:
    """A pinhole camera in pixels (COLMAP's PINHOLE model: fx, fy, cx, cy)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @property
    def matrix(self) -> np.ndarray:
        """(3, 3) calibration matrix K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def params(self) -> list[float]:
        return [self.fx, self.fy, self.cx, self.cy]


def intrinsics_for(camera: Camera, width_px: int) -> Intrinsics:
    """The catalog camera's intrinsics at ``width_px`` (the height keeps the sensor's aspect)."""
    if width_px < 64:
        raise SimulateError(f"A render width of {width_px} px is too small for feature matching: use 64 px or more.")
    scale = width_px / camera.image_w_px
    height = max(1, int(round(camera.image_h_px * scale)))
    fx = camera.focal_mm / (camera.sensor_w_mm / camera.image_w_px) * scale
    fy = camera.focal_mm / (camera.sensor_h_mm / camera.image_h_px) * scale
    return Intrinsics(width=int(width_px), height=height, fx=fx, fy=fy, cx=width_px / 2.0, cy=height / 2.0)


def world_to_camera(pose: npt.NDArray[np.float64]) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """(R, centre) of a pose: R maps world offsets to COLMAP camera axes (x right, y down, z forward)."""
    f, r, u = camera_axes(float(pose[3]), float(pose[4]))
    return np.stack([r, -u, f]), np.asarray(pose[:3], dtype=np.float64)


def pixel_rays(pose: npt.NDArray[np.float64], intr: Intrinsics) -> npt.NDArray[np.float64]:
    """(h * w, 3) unit ray directions through the pixel centres, row by row."""
    rot, _ = world_to_camera(pose)
    return _camera_rays(intr) @ rot  # rows of rot are the camera axes in world terms


@functools.lru_cache(maxsize=4)
def _camera_rays(intr: Intrinsics) -> np.ndarray:
    """Unit pixel rays in camera axes; a rotation keeps them unit, so they are made once."""
    cols = (np.arange(intr.width) + 0.5 - intr.cx) / intr.fx
    rows = (np.arange(intr.height) + 0.5 - intr.cy) / intr.fy
    xx, yy = np.meshgrid(cols, rows)
    cam = np.stack([xx.ravel(), yy.ravel(), np.ones(xx.size)], axis=1)
    cam /= np.linalg.norm(cam, axis=1, keepdims=True)
    cam.setflags(write=False)
    return cam


class RayCaster:
    """First-hit ray casting against a ``TrueScene``."""

    def __init__(self, scene: TrueScene) -> None:
        try:
            from embreex import rtcore_scene
            from embreex.mesh_construction import TriangleMesh
        except ImportError as exc:
            raise SimulateError(
                "voar simulate needs embreex for ray casting: install the extra with pip install -e '.[simulate]'."
            ) from exc
        self.scene = scene
        self.origin = np.round(scene.vertices.mean(axis=0))
        self._embree = rtcore_scene.EmbreeScene()
        verts = np.ascontiguousarray(scene.vertices - self.origin, dtype=np.float32)
        TriangleMesh(self._embree, verts, np.ascontiguousarray(scene.faces, dtype=np.int32))

    def cast(self, origins: npt.ArrayLike, directions: npt.ArrayLike) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.int64]]:
        """Distance along each unit direction to the first face (inf on a miss), and the face (-1).

        Parameters
        ----------
        origins : (n, 3) or (3,) float64
            Local metres.
        directions : (n, 3) float64
            Unit vectors.
        """
        directions = np.asarray(directions, dtype=np.float64)
        origins = np.broadcast_to(np.asarray(origins, dtype=np.float64), directions.shape)
        n = directions.shape[0]
        dist = np.full(n, np.inf)
        face = np.full(n, -1, np.int64)
        for lo in range(0, n, CHUNK_RAYS):
            hi = min(n, lo + CHUNK_RAYS)
            o = np.ascontiguousarray(origins[lo:hi] - self.origin, dtype=np.float32)
            d = np.ascontiguousarray(directions[lo:hi], dtype=np.float32)
            res = self._embree.run(o, d, output=1)
            hit = res["primID"] >= 0
            dist[lo:hi][hit] = res["tfar"][hit]
            face[lo:hi][hit] = res["primID"][hit]
        return dist, face


def render_photo(caster: RayCaster, pose: npt.NDArray[np.float64], intr: Intrinsics, seed: int = 0) -> npt.NDArray[np.uint8]:
    """(h, w) uint8 grey image of the scene from ``pose``: textured, sunlit, sky where rays miss."""
    from voar.simulate.texture import SKY_GREY, shade

    dirs = pixel_rays(pose, intr)
    dist, face = caster.cast(np.asarray(pose[:3], dtype=np.float64), dirs)
    image = np.full(dirs.shape[0], SKY_GREY, np.uint8)
    hit = face >= 0
    if hit.any():
        normals = caster.scene.face_normals()[face[hit]]
        points = np.asarray(pose[:3], dtype=np.float64) + dirs[hit] * dist[hit, None]
        cos_inc = np.abs(np.einsum("ij,ij->i", normals, dirs[hit]))
        # One pixel spans dist / f on a surface facing the camera, stretched by obliquity.
        footprint = dist[hit] / intr.fx / np.maximum(cos_inc, 0.15)
        image[hit] = shade(points, normals, footprint, caster.scene.face_class[face[hit]], seed=seed)
    return image.reshape(intr.height, intr.width)


def look_at_points(poses: np.ndarray, ground_z: float, max_range_m: float) -> np.ndarray:
    """(n, 3) where each camera's optical axis meets the plane z = ``ground_z`` (capped at a range)."""
    out = np.empty((poses.shape[0], 3))
    for i, pose in enumerate(poses):
        f = camera_axes(float(pose[3]), float(pose[4]))[0]
        rng = max_range_m
        if f[2] < -1e-6:
            rng = min(max_range_m, (pose[2] - ground_z) / -f[2])
        out[i] = np.asarray(pose[:3]) + max(rng, 0.0) * f
    return out
