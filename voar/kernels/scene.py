"""The arrays the kernels read: surface samples (binned), terrain, camera and fitness constants.

A ``Scene`` is plain data (NumPy arrays and numbers), built once per job and shared read-only by
every island, thread and Ray worker.  Samples are stored in spatial-bin order so a camera only
looks at the bins within its far range; ``order`` maps scene index -> original sample index.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
import numpy.typing as npt
import shapely

from voar.errors import CameraError
from voar.kernels.fitness import OBJECTIVES
from voar.kernels.parallax import pair_radius_m
from voar.site.surface import StepSurface, step_surface

if TYPE_CHECKING:
    from voar.camera import Camera
    from voar.config import CameraSpec, FitnessSpec
    from voar.site import Site
    from voar.site.terrain import TerrainGrid

#: Terrain blocks (in cells) whose maximum height lets a line of sight skip a whole block.
BLOCK_CELLS = 16

#: ``Scene.surface_arrays`` as the visibility kernels read it: grad_col, grad_row, corner_col, corner_row, step_cell.
SurfaceArrays = tuple[
    npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.uint8]
]


class SceneSamples(Protocol):
    """Samples a scene is built of (``voar.site.samples.SurfaceSamples``, or a privacy scene's
    ``voar.privacy.zones.PrivateSamples``): (n, 3) positions and normals, (n,) areas."""

    @property
    def xyz(self) -> np.ndarray: ...

    @property
    def normal(self) -> np.ndarray: ...

    @property
    def area_m2(self) -> np.ndarray: ...


class PrivateRows(Protocol):
    """Privacy samples to append to a scene (``voar.privacy.ScenePrivacy``): (k, 3) positions and
    normals, and (k,) weights, negative."""

    @property
    def xyz(self) -> np.ndarray: ...

    @property
    def normal(self) -> np.ndarray: ...

    @property
    def weight(self) -> np.ndarray: ...


@dataclass(frozen=True)
class Scene:
    """Everything a visibility or fitness kernel needs, as contiguous arrays and scalars.

    Attributes
    ----------
    xyz, normal : (n, 3) float64
        Samples in scene order.
    weight : (n,) float64
        Fitness weight per sample (area / mean area, times any reward); negative = privacy.
    area_m2 : (n,) float64
        Surface area per sample, for area-weighted coverage.
    order : (n,) int64
        Original index of each scene sample.
    bin_start : (nbx * nby + 1,) int64
        Samples of bin b are ``bin_start[b]:bin_start[b + 1]``; bin b = by * nbx + bx.
    heights : (ny, nx) float64
        DSM, row 0 north; node (r, c) at (gx0 + c cell, gy0 - r cell).
    block_max : (nby_blk, nbx_blk) float64
        Maximum height of each BLOCK_CELLS block's surface (nodes plus the next node on each
        side, pixel corners included).
    cell_max : (ny, nx) float64
        The same for each cell (its four nodes' pixels): a line of sight above it skips the
        cell's exact test.
    surface : voar.site.surface.StepSurface
        The DSM's pixels and walls where cells hold a step; the line of sight uses them there.
    """

    xyz: np.ndarray
    normal: np.ndarray
    weight: np.ndarray
    area_m2: np.ndarray
    order: np.ndarray
    bin_start: np.ndarray
    bin_x0: float
    bin_y0: float
    bin_size: float
    nbx: int
    nby: int
    heights: np.ndarray
    gx0: float
    gy0: float
    cell: float
    surface: StepSurface
    block_max: np.ndarray
    cell_max: np.ndarray
    zmax: float
    tan_half_h: float
    tan_half_v: float
    near_m: float
    far_m: float
    cos_max_incidence: float
    eps_m: float
    step_m: float
    sectors: int
    min_views: int
    views_cap: int
    objective: int
    occlusion: bool
    pixel_pitch_over_focal: float
    #: Original indices >= this are privacy samples, appended after the surface samples.
    n_surface: int = -1
    #: Views of a sample closer than ``fitness.min_parallax_deg`` count once (``voar.kernels.parallax``):
    #: the threshold's cosine, and the camera spacing below which views are compared (0: off).
    min_parallax_cos: float = 1.0
    parallax_radius_m: float = 0.0
    #: The privacy samples' own scene (its far limit and incidence are privacy's, not the
    #: survey's): the samples appended here after ``n_surface`` lie outside the bins, and a
    #: camera sees them when it sees the privacy scene's samples (``camera_views``).
    privacy: Scene | None = None
    #: Private zones no photo may stand over (forbid mode), or None: a pose over them sees
    #: the sample ``overflight_index``, whose weight rules it out.
    overflight: Any = None
    overflight_index: int = -1

    @property
    def n(self) -> int:
        return int(self.xyz.shape[0])

    @property
    def surface_arrays(self) -> SurfaceArrays:
        """The step surface as the kernel reads it: grad_col, grad_row, corner_col, corner_row, step_cell."""
        sf = self.surface
        return (sf.grad_col, sf.grad_row, sf.corner_col, sf.corner_row, sf.step_cell)

    @property
    def fparams(self) -> np.ndarray:
        """Float constants of the visibility kernel, packed in its order."""
        cached = self.__dict__.get("_fparams")
        if cached is None:
            cached = np.array(
                [
                    self.bin_x0,
                    self.bin_y0,
                    self.bin_size,
                    self.gx0,
                    self.gy0,
                    self.cell,
                    self.zmax,
                    self.tan_half_h,
                    self.tan_half_v,
                    self.near_m,
                    self.far_m,
                    self.cos_max_incidence,
                    self.eps_m,
                    self.step_m,
                ],
                dtype=np.float64,
            )
            self.__dict__["_fparams"] = cached
        return cached

    @property
    def iparams(self) -> np.ndarray:
        """Integer constants of the visibility kernel: nbx, nby, block, sectors, occlusion."""
        cached = self.__dict__.get("_iparams")
        if cached is None:
            cached = np.array([self.nbx, self.nby, BLOCK_CELLS, self.sectors, int(self.occlusion)], dtype=np.int64)
            self.__dict__["_iparams"] = cached
        return cached


def build_scene(
    samples: SceneSamples,
    terrain: TerrainGrid,
    camera: Camera,
    *,
    near_m: float = 2.0,
    far_m: float = 45.0,
    max_incidence_deg: float = 70.0,
    sectors: int = 5,
    min_views: int = 3,
    views_cap: int = 0,
    objective: str = "thesis",
    occlusion: bool = True,
    march_step: float = 1.0,
    min_parallax_deg: float = 0.0,
    weights: npt.ArrayLike | None = None,
    private: PrivateRows | None = None,
    surface: StepSurface | None = None,
    privacy: Scene | None = None,
    overflight: shapely.Geometry | None = None,
) -> Scene:
    """Pack samples, terrain and camera constants into a ``Scene``.

    ``weights`` (n,) multiplies the default area weights (reward maps; 0 takes a sample out of
    the survey).  ``private``, an object with ``xyz``, ``normal`` and ``weight`` (negative, in
    units of an average sample's weight), appends privacy samples, which subtract when seen at
    all; they have no area, so coverage ignores them.  Which cameras see them is decided by
    ``privacy``, a scene of the same samples in the same order under privacy's own rules
    (``voar.privacy.audit.privacy_scene``); with ``overflight`` (a geometry), ``private``
    holds one more, last row, seen by every pose over that geometry.  ``surface`` is the
    terrain's step surface (``Site.surface``); without one it is built with the default wall
    slope.
    """
    far = float(far_m)
    if far <= near_m:
        raise CameraError(f"The far limit {far:.2f} m is not beyond camera.near_m = {near_m:g} m: give a shorter near distance.")
    area = np.ascontiguousarray(samples.area_m2, dtype=np.float64)
    weight = area / area.mean() if area.size else area.copy()
    if weights is not None:
        weight = weight * np.asarray(weights, dtype=np.float64)
    xyz = np.asarray(samples.xyz, dtype=np.float64)
    normal = np.asarray(samples.normal, np.float64)
    n_surface = xyz.shape[0]
    cell = float(terrain.cell_m)
    bin_size = max(2.0 * cell, far / 4.0)
    x0 = float(xyz[:, 0].min()) if xyz.size else 0.0
    y0 = float(xyz[:, 1].min()) if xyz.size else 0.0
    bx = np.floor((xyz[:, 0] - x0) / bin_size).astype(np.int64)
    by = np.floor((xyz[:, 1] - y0) / bin_size).astype(np.int64)
    nbx = int(bx.max()) + 1 if xyz.size else 1
    nby = int(by.max()) + 1 if xyz.size else 1
    key = by * nbx + bx
    order = np.argsort(key, kind="stable")
    bin_start = np.zeros(nbx * nby + 1, np.int64)
    np.cumsum(np.bincount(key, minlength=nbx * nby), out=bin_start[1:])
    xyz, normal, weight, area = xyz[order], normal[order], weight[order], area[order]
    if private is not None and private.xyz.shape[0]:
        # Outside the bins: this scene's own rules never test them.
        n_private = private.xyz.shape[0]
        expected = (privacy.n if privacy is not None else 0) + (overflight is not None)
        if n_private != expected:
            raise ValueError(f"{n_private} privacy samples, but the privacy scene and overflight give {expected}")
        xyz = np.vstack([xyz, private.xyz])
        normal = np.vstack([normal, private.normal])
        weight = np.concatenate([weight, np.asarray(private.weight, np.float64)])
        area = np.concatenate([area, np.zeros(n_private)])
        order = np.concatenate([order, n_surface + np.arange(n_private)])
    heights = np.ascontiguousarray(terrain.heights_m, dtype=np.float64)
    if surface is None:
        surface = step_surface(heights, cell, max_coarsened=terrain.max_coarsened)
    return Scene(
        xyz=np.ascontiguousarray(xyz),
        normal=np.ascontiguousarray(normal),
        weight=np.ascontiguousarray(weight),
        area_m2=np.ascontiguousarray(area),
        order=order.astype(np.int64),
        bin_start=bin_start,
        bin_x0=x0,
        bin_y0=y0,
        bin_size=float(bin_size),
        nbx=nbx,
        nby=nby,
        heights=heights,
        gx0=float(terrain.x0_m),
        gy0=float(terrain.y0_m),
        cell=cell,
        surface=surface,
        block_max=block_maxima(surface.top, BLOCK_CELLS),
        cell_max=block_maxima(surface.top, 1),
        zmax=float(surface.top.max()),
        tan_half_h=math.tan(math.radians(camera.hfov_deg) / 2),
        tan_half_v=math.tan(math.radians(camera.vfov_deg) / 2),
        near_m=float(near_m),
        far_m=far,
        cos_max_incidence=math.cos(math.radians(max_incidence_deg)),
        eps_m=0.05 * cell,
        step_m=float(march_step) * cell,
        sectors=int(sectors),
        min_views=int(min_views),
        views_cap=int(views_cap),
        objective=OBJECTIVES[objective],
        occlusion=bool(occlusion),
        pixel_pitch_over_focal=camera.pixel_pitch_mm / camera.focal_mm,
        n_surface=int(n_surface),
        min_parallax_cos=math.cos(math.radians(min_parallax_deg)),
        parallax_radius_m=pair_radius_m(far, min_parallax_deg),
        privacy=privacy if private is not None and private.xyz.shape[0] else None,
        overflight=overflight if private is not None and private.xyz.shape[0] else None,
        overflight_index=int(xyz.shape[0] - 1) if overflight is not None and private is not None and private.xyz.shape[0] else -1,
    )


def block_maxima(heights: np.ndarray, k: int) -> np.ndarray:
    """(ceil(ny/k), ceil(nx/k)) max over nodes [b k, b k + k] (inclusive) in both axes.

    The extra node means every cell whose first node lies in a block has all four of its nodes
    counted, so the bilinear height anywhere in that cell is at most the block's maximum; given
    each pixel's highest point (``StepSurface.top``) the step surface is bounded too.
    """
    ny, nx = heights.shape
    nby, nbx = -(-ny // k), -(-nx // k)
    out = np.empty((nby, nbx))
    for i in range(nby):
        for j in range(nbx):
            out[i, j] = heights[i * k : min(i * k + k + 1, ny), j * k : min(j * k + k + 1, nx)].max()
    return out


def scene_for(
    site: Site,
    camera: Camera,
    camera_spec: CameraSpec,
    fitness_spec: FitnessSpec,
    weights: npt.ArrayLike | None = None,
    private: PrivateRows | None = None,
    privacy: Scene | None = None,
    overflight: shapely.Geometry | None = None,
) -> Scene:
    """The scene of a job: its site's samples and terrain with the job's camera and fitness."""
    return build_scene(
        site.samples,
        site.terrain,
        camera,
        near_m=camera_spec.near_m,
        far_m=camera_spec.far_m,
        max_incidence_deg=fitness_spec.max_incidence_deg,
        sectors=fitness_spec.sectors,
        min_views=fitness_spec.min_views,
        views_cap=fitness_spec.views_cap,
        objective=fitness_spec.objective,
        occlusion=fitness_spec.occlusion == "los",
        march_step=fitness_spec.march_step,
        min_parallax_deg=fitness_spec.min_parallax_deg,
        weights=weights,
        private=private,
        surface=site.surface,
        privacy=privacy,
        overflight=overflight,
    )
