"""The true scene a simulation renders and measures against: a triangle mesh with classes.

Plain data shared by every step of ``voar simulate``: the renderer casts rays at it, the
visibility check asks it what a camera really sees, and the measurement compares a
reconstruction with it.  Coordinates are the site's local frame (metres, x east, y north,
z up), the same frame as the kernels' samples and the plan's poses.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from voar.site.samples import KIND_GROUND, KIND_NAMES, KIND_ROOF, KIND_WALL

#: Face classes: the surface samples' kinds, so a sample and its true face compare directly.
CLASS_GROUND = KIND_GROUND
CLASS_ROOF = KIND_ROOF
CLASS_WALL = KIND_WALL
#: The classes a reconstruction is judged on (accuracy, completeness, visibility agreement).
CLASS_NAMES = dict(KIND_NAMES)
#: An occluder (a tree): rendered and in the way of every ray, but no surface the survey is
#: judged on, so the measurement skips it.  The sampler sees only the DSM and may put roof
#: and wall samples on a crown; the judge neither asks for the tree nor counts points on it.
CLASS_TREE = 3
OCCLUDER_NAMES = {CLASS_TREE: "tree"}


@dataclass(frozen=True)
class Element:
    """A structure whose size the model is measured on (thesis table 5.1).

    Attributes
    ----------
    name : str
        e.g. ``"wall 1"``, ``"tank 3"``.
    kind : str
        ``"wall"``, ``"stem-wall"`` or ``"tank"``.
    centre_xy : (2,) float
        Centre in local metres.
    angle_deg : float
        Bearing of a wall's long axis, degrees clockwise from grid north (0 for tanks).
    length_m : float
        True length of a wall, or outer diameter of a tank.
    thickness_m : float
        Wall or ring thickness.
    base_m, top_m : float
        Ground level beside it and its flat top, metres.
    truth_cm : float or None
        The thesis' ground truth it reproduces, if any.
    """

    name: str
    kind: str
    centre_xy: tuple[float, float]
    angle_deg: float
    length_m: float
    thickness_m: float
    base_m: float
    top_m: float
    truth_cm: float | None = None


@dataclass(frozen=True)
class TrueScene:
    """A closed-enough triangle soup standing for the real surface.

    Attributes
    ----------
    vertices : (v, 3) float64
        Local metres.
    faces : (f, 3) int32
        Vertex indices, counter-clockwise seen from outside (normals point out of the solid).
    face_class : (f,) int8
        ``CLASS_GROUND``, ``CLASS_ROOF``, ``CLASS_WALL`` or, for an occluder that is not
        measured, ``CLASS_TREE``.
    in_aoi : (f,) bool
        Whether the face's centroid lies inside the AOI (what completeness is counted over).
    elements : tuple of Element
        Measurable structures (the mill's walls, stem walls and vessels); empty for rasters.
    source : str
        How the scene was made (``"tintic-mill geometry"``, ``"DSM step mesh"``).
    """

    vertices: np.ndarray
    faces: np.ndarray
    face_class: np.ndarray
    in_aoi: np.ndarray
    elements: tuple = ()
    source: str = ""

    @property
    def n_faces(self) -> int:
        return int(self.faces.shape[0])

    def face_normals(self) -> np.ndarray:
        """(f, 3) unit normals from the winding (zero for degenerate faces)."""
        cached = self.__dict__.get("_normals")
        if cached is None:
            v = self.vertices
            n = np.cross(v[self.faces[:, 1]] - v[self.faces[:, 0]], v[self.faces[:, 2]] - v[self.faces[:, 0]])
            length = np.linalg.norm(n, axis=1)
            cached = n / np.where(length > 0, length, 1.0)[:, None]
            self.__dict__["_normals"] = cached
        return cached

    def measured(self) -> np.ndarray:
        """(f,) bool: faces of the classes a reconstruction is judged on (not occluders)."""
        return np.isin(self.face_class, list(CLASS_NAMES))

    def face_areas(self) -> np.ndarray:
        """(f,) triangle areas, m^2."""
        v = self.vertices
        n = np.cross(v[self.faces[:, 1]] - v[self.faces[:, 0]], v[self.faces[:, 2]] - v[self.faces[:, 0]])
        return 0.5 * np.linalg.norm(n, axis=1)
