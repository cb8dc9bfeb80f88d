"""Dense reconstruction: COLMAP PatchMatch where CUDA is present, else CPU two-view stereo.

The CPU path is a plain multi-view stereo: every registered photo is a reference; its two
best partners (a baseline of ``min_base_ratio``-``max_base_ratio`` of the depth, axes within
``max_axis_deg``, most shared sparse points) are rectified against it with the SfM poses
(OpenCV ``stereoRectify``) and matched with semi-global block matching (``StereoSGBM``,
dropping disparities SGBM clamped at either end of its search range); the two depth maps are
brought back into the reference view and a pixel is kept only where they agree within
``fuse_rel`` of its depth (two independent pairs agreeing), so one pair's mismatches are
dropped.  Poses are the reconstruction's own, never the plan's.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from voar.errors import SimulateError

if TYPE_CHECKING:
    from voar.simulate.profiles import Profile
    from voar.simulate.render import Intrinsics
    from voar.simulate.sfm import Sparse

__all__ = ["dense_points", "patch_match_points", "use_patch_match"]


def use_patch_match() -> bool:
    """Whether COLMAP's PatchMatch stereo can run here (it needs a CUDA build of pycolmap)."""
    try:
        import pycolmap
    except ImportError:
        return False
    return bool(getattr(pycolmap, "has_cuda", False))


def patch_match_points(
    image_dir: Path, colmap_dir: Path, origin: npt.NDArray[np.float64], say: Callable[[str], object] = lambda msg: None
) -> npt.NDArray[np.float64]:
    """(k, 3) local points from COLMAP's own dense pipeline on the aligned model (CUDA only).

    Undistortion (a no-op for the pinhole renders), PatchMatch stereo with geometric
    consistency, and fusion, in ``colmap_dir / "mvs"``; the model in ``colmap_dir /
    "aligned"`` is in the site frame shifted by ``origin``.
    """
    import pycolmap

    mvs = colmap_dir / "mvs"
    say("dense: COLMAP PatchMatch (CUDA) ...")
    pycolmap.undistort_images(mvs, colmap_dir / "aligned", image_dir)
    pycolmap.patch_match_stereo(mvs)
    fused = pycolmap.stereo_fusion(mvs / "fused.ply", mvs)
    points = np.array([p.xyz for p in fused.points3D.values()], dtype=np.float64).reshape(-1, 3)
    return points + origin


def _cv2() -> ModuleType:
    try:
        import cv2
    except ImportError as exc:
        raise SimulateError("voar simulate needs OpenCV for dense stereo: install the extra with pip install -e '.[simulate]'.") from exc
    return cv2


def dense_points(
    images: list[npt.NDArray[np.uint8]],
    sparse: Sparse,
    intr: Intrinsics,
    profile: Profile,
    say: Callable[[str], object] = lambda msg: None,
    progress: Callable[[int, int], object] | None = None,
    on_reference: Callable[[int, list[int], list[npt.NDArray[np.float64]]], object] | None = None,
) -> npt.NDArray[np.float64]:
    """(k, 3) dense points in the local frame from the registered photos (module docstring).

    ``on_reference(i, partners, depths)``, when given, sees each reference photo's partners
    and their depth maps (at ``profile.dense_scale``, NaN where unmatched) before they are fused.
    """
    cv2 = _cv2()
    cv2.setNumThreads(profile.threads if profile.threads > 0 else 0)
    reg = np.nonzero(sparse.registered)[0]
    scale = profile.dense_scale
    w = int(round(intr.width * scale))
    h = int(round(intr.height * scale))
    k = intr.matrix.copy()
    k[:2] *= scale
    small = {int(i): cv2.resize(images[i], (w, h), interpolation=cv2.INTER_AREA) for i in reg}
    visible = _sparse_visibility(sparse, k, w, h)
    out = []
    for n_done, i in enumerate(reg):
        partners = _partners(int(i), reg, sparse, visible, profile)
        if progress is not None:
            progress(n_done + 1, len(reg))
        if len(partners) < 2:
            continue
        depths, used = [], []
        for j in partners[:4]:
            depth = _pair_depth(cv2, small, int(i), int(j), sparse, k, w, h, visible[int(i)], profile)
            if depth is not None:
                depths.append(depth)
                used.append(int(j))
            if len(depths) == 2:
                break
        if on_reference is not None:
            on_reference(int(i), used, depths)
        if len(depths) < 2:
            continue
        d0, d1 = depths
        ok = np.isfinite(d0) & np.isfinite(d1) & (np.abs(d0 - d1) <= profile.fuse_rel * np.fmin(d0, d1))
        step = profile.dense_step
        mask = np.zeros_like(ok)
        mask[::step, ::step] = True
        ok &= mask
        rows, cols = np.nonzero(ok)
        z = 0.5 * (d0[rows, cols] + d1[rows, cols])
        cam = np.stack([(cols + 0.5 - k[0, 2]) / k[0, 0] * z, (rows + 0.5 - k[1, 2]) / k[1, 1] * z, z], axis=1)
        out.append(cam @ sparse.rotation[i] + sparse.centre[i])
    say(f"dense: {sum(p.shape[0] for p in out):,} points from {len(out)} reference photos")
    return np.concatenate(out) if out else np.zeros((0, 3))


def _sparse_visibility(
    sparse: Sparse, k: npt.NDArray[np.float64], w: int, h: int
) -> dict[int, tuple[npt.NDArray[np.intp], npt.NDArray[np.float64]]]:
    """Per registered photo: (indices of sparse points in view, their depths)."""
    out = {}
    pts = sparse.points
    for i in np.nonzero(sparse.registered)[0]:
        cam = (pts - sparse.centre[i]) @ sparse.rotation[i].T
        z = cam[:, 2]
        front = z > 0.1
        u = k[0, 0] * cam[:, 0] / np.where(front, z, 1.0) + k[0, 2]
        v = k[1, 1] * cam[:, 1] / np.where(front, z, 1.0) + k[1, 2]
        inside = front & (u >= 0) & (u < w) & (v >= 0) & (v < h)
        out[int(i)] = (np.nonzero(inside)[0], z[inside])
    return out


def _partners(
    i: int,
    reg: npt.NDArray[np.intp],
    sparse: Sparse,
    visible: Mapping[int, tuple[npt.NDArray[np.intp], npt.NDArray[np.float64]]],
    profile: Profile,
) -> list[int]:
    """Best partners of photo i for stereo, best first."""
    idx_i, z_i = visible[i]
    if idx_i.size < 20:
        return []
    depth = float(np.median(z_i))
    axis_i = sparse.rotation[i][2]
    scored = []
    set_i = set(idx_i.tolist())
    for j in reg:
        j = int(j)
        if j == i:
            continue
        base = sparse.centre[j] - sparse.centre[i]
        b = float(np.linalg.norm(base))
        ratio = b / depth
        if not (profile.min_base_ratio <= ratio <= profile.max_base_ratio):
            continue
        if math.degrees(math.acos(np.clip(axis_i @ sparse.rotation[j][2], -1.0, 1.0))) > profile.max_axis_deg:
            continue
        # Rectification degenerates when the partner lies along the optical axis.
        if abs(base @ axis_i) > 0.7 * b:
            continue
        shared = len(set_i.intersection(visible[j][0].tolist())) / idx_i.size
        if shared < 0.3:
            continue
        scored.append((shared * (1.0 - abs(ratio - profile.best_base_ratio)), j))
    scored.sort(reverse=True)
    return [j for _, j in scored]


def _pair_depth(
    cv2: ModuleType,
    small: Mapping[int, npt.NDArray[np.uint8]],
    i: int,
    j: int,
    sparse: Sparse,
    k: npt.NDArray[np.float64],
    w: int,
    h: int,
    vis_i: tuple[npt.NDArray[np.intp], npt.NDArray[np.float64]],
    profile: Profile,
) -> npt.NDArray[np.float64] | None:
    """Depth map (h, w) of reference i from its pair with j, NaN where unmatched; None if unusable."""
    # OpenCV puts pixel centres on integers, COLMAP (and the renderer) on halves.
    k_cv = k.copy()
    k_cv[:2, 2] -= 0.5
    r_rel = sparse.rotation[j] @ sparse.rotation[i].T
    t_rel = (sparse.rotation[j] @ (sparse.centre[i] - sparse.centre[j])).reshape(3, 1)
    r1, r2, _, _, _, _, _ = cv2.stereoRectify(k_cv, None, k_cv, None, (w, h), r_rel, t_rel, flags=cv2.CALIB_ZERO_DISPARITY)
    if not (np.all(np.isfinite(r1)) and np.all(np.isfinite(r2))):
        return None
    # Keep the photos' own focal length (OpenCV's alpha zooms in on the shared area, which
    # for turned or oblique pairs magnifies a few pixels); size the rectified frame to hold
    # both photos, within a cap.
    f = 0.5 * (k[0, 0] + k[1, 1])
    corners = np.array([[-0.5, -0.5, 1.0], [w - 0.5, -0.5, 1.0], [w - 0.5, h - 0.5, 1.0], [-0.5, h - 0.5, 1.0]])
    rays = corners @ np.linalg.inv(k_cv).T
    projected = []
    for rot in (r1, r2):
        q = rays @ rot.T
        if np.any(q[:, 2] <= 1e-6):
            return None
        projected.append(f * q[:, :2] / q[:, 2:3])
    pts = np.vstack(projected)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    cap = 2.0 * max(w, h)
    if np.any(hi - lo > cap):
        return None
    size = (int(math.ceil(hi[0] - lo[0])) + 1, int(math.ceil(hi[1] - lo[1])) + 1)
    t_rect = (r2 @ t_rel).ravel()
    p1 = np.array([[f, 0.0, -lo[0], 0.0], [0.0, f, -lo[1], 0.0], [0.0, 0.0, 1.0, 0.0]])
    p2 = p1.copy()
    p2[0, 3] = f * t_rect[0]
    p2[1, 3] = f * t_rect[1]
    vertical = abs(t_rect[1]) > abs(t_rect[0])
    m1 = cv2.initUndistortRectifyMap(k_cv, None, r1, p1, size, cv2.CV_32FC1)
    m2 = cv2.initUndistortRectifyMap(k_cv, None, r2, p2, size, cv2.CV_32FC1)
    a = cv2.remap(small[i], m1[0], m1[1], cv2.INTER_LINEAR)
    b = cv2.remap(small[j], m2[0], m2[1], cv2.INTER_LINEAR)
    shift = p2[1, 3] if vertical else p2[0, 3]
    if vertical:
        a, b = np.ascontiguousarray(a.T), np.ascontiguousarray(b.T)
    # x1 - x2 = -shift / Z: the disparity range follows from the sparse depths in view.
    z_lo, z_hi = np.percentile(vis_i[1], [1, 99])
    z_lo, z_hi = 0.9 * z_lo, 1.1 * z_hi
    d_a, d_b = -shift / z_lo, -shift / z_hi
    d_min = math.floor(min(d_a, d_b)) - 2
    d_span = int(math.ceil((max(d_a, d_b) + 2 - d_min) / 16.0)) * 16
    if d_span > profile.max_disparities:
        return None
    block = 5
    sgbm = cv2.StereoSGBM_create(
        minDisparity=d_min,
        numDisparities=d_span,
        blockSize=block,
        P1=8 * block * block,
        P2=32 * block * block,
        disp12MaxDiff=1,
        uniquenessRatio=10,
        speckleWindowSize=100,
        speckleRange=2,
        mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY,
    )
    # SGBM leaves a band as wide as the disparity range unmatched at the image's side; padding
    # both images moves that band off the reference image, so every pixel can find its match.
    pad = max(abs(d_min), abs(d_min + d_span)) + block
    a = cv2.copyMakeBorder(a, 0, 0, pad, pad, cv2.BORDER_CONSTANT, value=0)
    b = cv2.copyMakeBorder(b, 0, 0, pad, pad, cv2.BORDER_CONSTANT, value=0)
    disp = sgbm.compute(a, b)[:, pad:-pad].astype(np.float32) / 16.0
    # A disparity at either end of the search range is a match that wanted to go further (SGBM
    # clamps there), not a measurement: it puts points metres under the ground.
    valid = (disp >= d_min + 1) & (disp <= d_min + d_span - 2)
    if vertical:
        disp, valid = disp.T, valid.T
    with np.errstate(divide="ignore", invalid="ignore"):
        z_rect = np.where(valid & (np.abs(disp) > 1e-3), -shift / disp, np.nan)
    z_rect = np.where((z_rect > 0.5 * z_lo) & (z_rect < 2.0 * z_hi), z_rect, np.nan)
    # Each reference pixel's ray, carried into the rectified view, reads the depth there.
    cols = (np.arange(w) + 0.5 - k[0, 2]) / k[0, 0]
    rows = (np.arange(h) + 0.5 - k[1, 2]) / k[1, 1]
    xx, yy = np.meshgrid(cols, rows)
    ray = np.stack([xx, yy, np.ones_like(xx)], axis=-1) @ r1.T
    zr = ray[..., 2]
    front = zr > 1e-6
    safe = np.where(front, zr, 1.0)
    # Rays behind the rectified camera read outside the image (OpenCV wants finite maps).
    map_x = np.where(front, np.clip(p1[0, 0] * ray[..., 0] / safe + p1[0, 2], -2.0, size[0] + 1.0), -2.0).astype(np.float32)
    map_y = np.where(front, np.clip(p1[1, 1] * ray[..., 1] / safe + p1[1, 2], -2.0, size[1] + 1.0), -2.0).astype(np.float32)
    sampled = cv2.remap(
        z_rect.astype(np.float32), map_x, map_y, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=float("nan")
    )
    return np.where(front, sampled / safe, np.nan)
