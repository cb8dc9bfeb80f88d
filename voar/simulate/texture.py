"""Grey levels of rendered surface points: class albedo, band-limited solid noise and the sun.

A hit point's grey level is

    grey = 255 * EXPOSURE * albedo[class] * max(0, 1 + CONTRAST[class] * noise) * sun,
    sun  = AMBIENT + (1 - AMBIENT) * max(0, normal . sun_direction),

clipped and rounded to 8 bits.  ``noise`` is ``voar.kernels.texture.solid_noise`` at the point
(a function of the 3D point only, band-limited to the pixel footprint), so a surface point looks
the same from every view apart from the detail its footprint can carry, and SIFT finds
features on every surface at every range.  The contrasts give a standard deviation of about
a quarter to a third of the mean (gravel and scrub on the ground, concrete on roofs and walls).
There are no cast shadows.  Rays that hit nothing get ``SKY_GREY``: uniform, so featureless.
"""

from __future__ import annotations

import math

import numpy as np

from voar.errors import SimulateError
from voar.kernels.texture import solid_noise
from voar.simulate.scene import CLASS_GROUND, CLASS_ROOF, CLASS_TREE, CLASS_WALL

SKY_GREY = np.uint8(215)
"""Grey level of rays that hit nothing: a uniform, featureless sky."""

#: Per-class albedo (reflectance of the mean texture), indexed by face class; trees are darker.
ALBEDO = np.zeros(4)
ALBEDO[[CLASS_GROUND, CLASS_ROOF, CLASS_WALL, CLASS_TREE]] = (0.42, 0.55, 0.50, 0.30)
#: Per-class gain on the noise (its standard deviation is about 0.1).
CONTRAST = np.zeros(4)
CONTRAST[[CLASS_GROUND, CLASS_ROOF, CLASS_WALL, CLASS_TREE]] = (3.2, 2.6, 2.8, 3.4)
AMBIENT = 0.3
"""Share of the light that reaches every surface whatever its orientation (sky light)."""
EXPOSURE = 1.45
"""Scale from reflected light to grey: flat ground in the default sun averages about 128."""


def sun_direction(sun_azimuth_deg: float, sun_elevation_deg: float) -> np.ndarray:
    """(3,) unit vector towards the sun (x east, y north, z up; azimuth clockwise from north)."""
    az, el = math.radians(sun_azimuth_deg), math.radians(sun_elevation_deg)
    return np.array([math.sin(az) * math.cos(el), math.cos(az) * math.cos(el), math.sin(el)])


def shade(
    points: np.ndarray,
    normals: np.ndarray,
    footprint_m: np.ndarray,
    face_class: np.ndarray,
    seed: int = 0,
    sun_azimuth_deg: float = 135.0,
    sun_elevation_deg: float = 50.0,
) -> np.ndarray:
    """Grey levels of surface points as a camera sees them.

    Parameters
    ----------
    points : (n, 3) float64
        Hit points, local metres.
    normals : (n, 3) float64
        Outward surface normals at the hits (need not be unit; zero gives ambient light only).
    footprint_m : (n,) float64
        Pixel footprint on the surface at each hit, metres (distance * pixel angle / cos incidence).
    face_class : (n,) int8
        ``CLASS_GROUND``, ``CLASS_ROOF``, ``CLASS_WALL`` or ``CLASS_TREE`` of the face hit.
    seed : int
        Texture pattern; use one seed for every image of a simulation.
    sun_azimuth_deg, sun_elevation_deg : float
        Sun position, degrees clockwise from grid north and above the horizon.

    Returns
    -------
    (n,) uint8
    """
    points = np.asarray(points, dtype=np.float64)
    normals = np.asarray(normals, dtype=np.float64)
    face_class = np.asarray(face_class)
    n = points.shape[0] if points.ndim == 2 else -1
    if normals.shape != points.shape:
        raise SimulateError(f"normals must have the shape of points {points.shape}, not {normals.shape}; pass one normal per hit.")
    if face_class.shape != (n,):
        raise SimulateError(f"face_class must be an ({n},) array, one class per hit, not shape {face_class.shape}.")
    if face_class.size and (face_class.min() < 0 or face_class.max() >= ALBEDO.size):
        raise SimulateError(
            f"face_class holds {int(face_class.min())}..{int(face_class.max())}; classes are 0 (ground), 1 (roof), 2 (wall) and 3 (tree)."
        )
    if not -90.0 <= sun_elevation_deg <= 90.0:
        raise SimulateError(f"sun_elevation_deg must lie in [-90, 90], not {sun_elevation_deg!r}.")
    noise = solid_noise(points, footprint_m, seed=seed)
    cls = face_class.astype(np.intp)
    length = np.sqrt(np.einsum("ij,ij->i", normals, normals))
    cos_sun = (normals @ sun_direction(sun_azimuth_deg, sun_elevation_deg)) / np.where(length > 0.0, length, 1.0)
    sun = AMBIENT + (1.0 - AMBIENT) * np.maximum(cos_sun, 0.0)
    texture = np.maximum(1.0 + CONTRAST[cls] * noise, 0.0)
    grey = (255.0 * EXPOSURE) * ALBEDO[cls] * texture * sun
    return np.rint(np.clip(grey, 0.0, 255.0)).astype(np.uint8)
