"""Structure from motion on the rendered photos with COLMAP (pycolmap, CPU).

SIFT features; matching of the pairs whose planned views overlap, judged from the planned
positions with GNSS-like noise added (what a drone's EXIF gives); incremental mapping with
the known intrinsics held fixed; then a similarity transform onto the planned camera centres
with RTK-like noise (a georeferenced survey), so the model lands in the site's frame.

COLMAP runs in a frame shifted to ``origin`` (the scene's), which keeps its numbers small.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any

import numpy as np

from voar.errors import SimulateError

if TYPE_CHECKING:
    from voar.simulate.profiles import Profile
    from voar.simulate.render import Intrinsics

__all__ = ["Sparse", "image_pairs", "read_sparse", "run_sfm"]


@dataclass(frozen=True)
class Sparse:
    """A sparse model in the site's local frame.

    Attributes
    ----------
    names : list of str
        Every photo given to COLMAP, in plan order.
    registered : (n,) bool
        Whether each photo has a pose in the (largest) model.
    rotation : (n, 3, 3) float64
        World-to-camera rotations (COLMAP axes), NaN where unregistered.
    centre : (n, 3) float64
        Camera centres, local metres, NaN where unregistered.
    points : (m, 3) float64
        Triangulated points, local metres.
    point_error_px : (m,) float64
        Mean reprojection error per point.
    models : int
        How many separate models COLMAP made (1 when every registered photo is connected).
    pairs : int
        Image pairs matched.
    """

    names: list
    registered: np.ndarray
    rotation: np.ndarray
    centre: np.ndarray
    points: np.ndarray
    point_error_px: np.ndarray
    models: int
    pairs: int
    aligned: bool
    notes: list = field(default_factory=list)

    @property
    def n_registered(self) -> int:
        return int(self.registered.sum())


def _pycolmap() -> ModuleType:
    try:
        import pycolmap
    except ImportError as exc:
        raise SimulateError(
            "voar simulate needs pycolmap for structure from motion: install the extra with pip install -e '.[simulate]'."
        ) from exc
    return pycolmap


def image_pairs(centres: np.ndarray, look_at: np.ndarray, footprint_m: float, max_neighbours: int) -> list[tuple[int, int]]:
    """Pairs (i < j) whose views overlap: look-at points within a footprint, nearest first.

    ``centres`` and ``look_at`` are (n, 3) from the noisy positions; each photo keeps its
    ``max_neighbours`` nearest partners by look-at distance within ``footprint_m`` (and
    cameras within a footprint of each other, which see the same ground however they turn).
    """
    n = centres.shape[0]
    d_look = np.linalg.norm(look_at[:, None, :2] - look_at[None, :, :2], axis=2)
    d_cam = np.linalg.norm(centres[:, None, :] - centres[None, :, :], axis=2)
    close = np.minimum(d_look, d_cam)
    np.fill_diagonal(close, np.inf)
    out = set()
    for i in range(n):
        order = np.argsort(close[i], kind="stable")[:max_neighbours]
        for j in order:
            if close[i, j] <= footprint_m:
                out.add((min(i, int(j)), max(i, int(j))))
    return sorted(out)


def run_sfm(
    image_dir: Path,
    names: list[str],
    intr: Intrinsics,
    planned_centres: np.ndarray,
    look_at: np.ndarray,
    footprint_m: float,
    origin: np.ndarray,
    work_dir: Path,
    profile: Profile,
    seed: int,
    say: Callable[[str], object] = lambda msg: None,
) -> Sparse:
    """Extract, match, map and align (module docstring); ``planned_centres`` are local metres."""
    pycolmap = _pycolmap()
    rng = np.random.default_rng(seed)
    n = len(names)
    work_dir.mkdir(parents=True, exist_ok=True)
    db_path = work_dir / "database.db"
    if db_path.exists():
        db_path.unlink()
    threads = profile.threads
    extraction = pycolmap.FeatureExtractionOptions()
    extraction.num_threads = threads
    extraction.sift.max_num_features = profile.max_features
    extraction.sift.first_octave = profile.sift_first_octave
    reader = pycolmap.ImageReaderOptions()
    reader.camera_model = "PINHOLE"
    reader.camera_params = ",".join(f"{v:.6f}" for v in intr.params)
    say("features ...")
    _log_to(pycolmap, work_dir / "colmap.log")
    t0 = time.perf_counter()
    pycolmap.extract_features(
        db_path,
        image_dir,
        image_names=names,
        camera_mode=pycolmap.CameraMode.SINGLE,
        reader_options=reader,
        extraction_options=extraction,
        device=pycolmap.Device.cpu,
    )

    gnss = planned_centres + rng.normal(0.0, 1.0, planned_centres.shape) * np.array(
        [profile.gnss_sigma_m, profile.gnss_sigma_m, 1.5 * profile.gnss_sigma_m]
    )
    shift = gnss - planned_centres
    pairs = image_pairs(gnss, look_at + shift, footprint_m, profile.max_neighbours)
    pairs_path = work_dir / "pairs.txt"
    pairs_path.write_text("".join(f"{names[i]} {names[j]}\n" for i, j in pairs), encoding="utf-8")
    matching = pycolmap.FeatureMatchingOptions()
    matching.num_threads = threads
    pairing = pycolmap.ImportedPairingOptions()
    pairing.match_list_path = str(pairs_path)
    verification = pycolmap.TwoViewGeometryOptions()
    verification.ransac.random_seed = seed
    timings = {"features": time.perf_counter() - t0}
    say(f"matching {len(pairs)} pairs ...")
    t0 = time.perf_counter()
    pycolmap.match_image_pairs(
        db_path, matching_options=matching, pairing_options=pairing, verification_options=verification, device=pycolmap.Device.cpu
    )

    options = pycolmap.IncrementalPipelineOptions()
    options.num_threads = threads
    options.random_seed = seed
    options.ba_refine_focal_length = False
    options.ba_refine_principal_point = False
    options.ba_refine_extra_params = False
    options.min_model_size = 3
    options.extract_colors = False
    options.mapper.abs_pose_refine_focal_length = False
    options.mapper.abs_pose_refine_extra_params = False
    options.mapper.random_seed = seed
    options.triangulation.random_seed = seed
    timings["matching"] = time.perf_counter() - t0
    say("mapping ...")
    t0 = time.perf_counter()
    out_dir = work_dir / "sparse"
    out_dir.mkdir(exist_ok=True)
    models = pycolmap.incremental_mapping(db_path, image_dir, out_dir, options=options)
    timings["mapping"] = time.perf_counter() - t0
    say("sfm timings: " + ", ".join(f"{k} {v:.1f} s" for k, v in timings.items()))
    registered = np.zeros(n, bool)
    rotation = np.full((n, 3, 3), np.nan)
    centre = np.full((n, 3), np.nan)
    empty = Sparse(
        names,
        registered,
        rotation,
        centre,
        np.zeros((0, 3)),
        np.zeros(0),
        len(models),
        len(pairs),
        False,
        ["COLMAP registered no model: the photos share too few features (too little overlap, or the poses do not match the views)."],
    )
    if not models:
        return empty
    rec = max(models.values(), key=lambda r: r.num_reg_images())
    index = {name: i for i, name in enumerate(names)}
    reg_names = [img.name for img in rec.images.values() if img.has_pose]
    rtk = planned_centres + rng.normal(0.0, profile.rtk_sigma_m, planned_centres.shape)
    notes = []
    aligned = False
    if len(reg_names) >= 3:
        ransac = pycolmap.RANSACOptions()
        ransac.max_error = max(3.0 * profile.rtk_sigma_m, 0.05)
        ransac.random_seed = seed
        locations = np.array([rtk[index[name]] - origin for name in reg_names])
        sim = pycolmap.align_reconstruction_to_locations(rec, reg_names, locations, 3, ransac)
        if sim is not None:
            rec.transform(sim)
            aligned = True
            # The georeferenced model (shifted by ``origin``), for COLMAP's own dense step.
            (work_dir / "aligned").mkdir(exist_ok=True)
            rec.write(work_dir / "aligned")
    if not aligned:
        notes.append(
            f"The model ({len(reg_names)} photos) could not be aligned to the planned camera centres, so it is not in the site's frame."
        )
    return _sparse_from(rec, names, origin, len(models), len(pairs), aligned, notes)


def read_sparse(work_dir: Path, names: list[str], origin: np.ndarray) -> Sparse:
    """The aligned model ``run_sfm`` left in ``work_dir`` (a simulated network's ``colmap``
    folder), read back: the dense step can be run again on it without redoing SfM.

    ``names`` and ``origin`` are those given to ``run_sfm``.
    """
    pycolmap = _pycolmap()
    work_dir = Path(work_dir)
    if not (work_dir / "aligned").is_dir():
        raise SimulateError(
            f"{work_dir} holds no aligned model (the reconstruction was not aligned, or this is not a COLMAP folder of voar simulate)."
        )
    rec = pycolmap.Reconstruction(work_dir / "aligned")
    models = sum(1 for p in (work_dir / "sparse").iterdir() if p.is_dir()) if (work_dir / "sparse").is_dir() else 1
    pairs_path = work_dir / "pairs.txt"
    pairs = len(pairs_path.read_text(encoding="utf-8").splitlines()) if pairs_path.is_file() else 0
    return _sparse_from(rec, names, origin, models, pairs, True, [])


def _sparse_from(rec: Any, names: list[str], origin: np.ndarray, models: int, pairs: int, aligned: bool, notes: list) -> Sparse:
    """A ``Sparse`` of a pycolmap reconstruction made in the frame shifted to ``origin``."""
    n = len(names)
    index = {name: i for i, name in enumerate(names)}
    registered = np.zeros(n, bool)
    rotation = np.full((n, 3, 3), np.nan)
    centre = np.full((n, 3), np.nan)
    for img in rec.images.values():
        if not img.has_pose:
            continue
        i = index[img.name]
        pose = img.cam_from_world()
        registered[i] = True
        rotation[i] = pose.rotation.matrix()
        centre[i] = img.projection_center() + origin
    pts = rec.points3D
    points = np.array([p.xyz for p in pts.values()], dtype=np.float64).reshape(-1, 3) + origin
    errors = np.array([p.error for p in pts.values()], dtype=np.float64)
    return Sparse(names, registered, rotation, centre, points, errors, models, pairs, aligned, notes)


def _log_to(pycolmap: ModuleType, path: Path) -> None:
    """Send COLMAP's glog output to ``path`` (errors still reach stderr), not the terminal."""
    log = pycolmap.logging
    log.logtostderr = False
    log.alsologtostderr = False
    log.stderrthreshold = log.Level.ERROR.value if hasattr(log.Level.ERROR, "value") else 2
    log.set_log_destination(log.INFO, str(path) + ".")


def footprint_diameter_m(intr: Intrinsics, distance_m: float) -> float:
    """Ground width one photo covers at ``distance_m`` (the larger image side)."""
    return distance_m * max(intr.width, intr.height) / max(intr.fx, intr.fy)
