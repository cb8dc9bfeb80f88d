"""How much work a simulation does: ``quick`` (CI, a small AOI in a minute) and ``full``."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from voar.errors import SimulateError

__all__ = ["PROFILES", "Profile", "get_profile"]


@dataclass(frozen=True)
class Profile:
    """Settings of one simulation profile.

    Attributes
    ----------
    width_px : int
        Render width; the height keeps the camera's aspect, the focal length scales with it.
    max_features : int
        SIFT features per photo.
    max_neighbours : int
        Partners each photo is matched with (nearest overlapping views).
    sift_first_octave : int
        -1 doubles the image before SIFT (COLMAP's default, finer features), 0 does not (4x faster).
    gnss_sigma_m, rtk_sigma_m : float
        Noise on the positions that guide matching (consumer GNSS) and on the centres the
        model is aligned to (an RTK drone), metres, 1 sigma.
    dense : bool
        Run the dense step.
    dense_scale : float
        Image scale for stereo matching.
    dense_step : int
        Keep every ``dense_step``-th fused pixel in each axis.
    min_base_ratio, max_base_ratio, best_base_ratio : float
        Stereo partners: baseline over depth.
    max_axis_deg : float
        Stereo partners: largest angle between optical axes.
    fuse_rel : float
        Two pairs agree when their depths differ by at most this share.
    max_disparities : int
        Pairs needing a wider disparity search are skipped.
    completeness_samples : int
        Points sampled on the true surface to measure completeness.
    threads : int
        Threads for COLMAP and OpenCV (-1: all cores).
    """

    name: str
    width_px: int
    max_features: int
    max_neighbours: int
    gnss_sigma_m: float = 3.0
    rtk_sigma_m: float = 0.02
    dense: bool = True
    dense_scale: float = 0.5
    dense_step: int = 2
    min_base_ratio: float = 0.05
    max_base_ratio: float = 1.0
    best_base_ratio: float = 0.2
    max_axis_deg: float = 30.0
    fuse_rel: float = 0.01
    max_disparities: int = 256
    sift_first_octave: int = -1
    completeness_samples: int = 200_000
    threads: int = -1
    thumbnail_px: int = 320


PROFILES = {
    "quick": Profile(
        name="quick",
        width_px=640,
        max_features=2000,
        max_neighbours=8,
        sift_first_octave=0,
        dense_scale=1.0,
        max_disparities=512,
        dense_step=3,
        completeness_samples=60_000,
    ),
    "full": Profile(
        name="full",
        width_px=1200,
        max_features=4000,
        max_neighbours=10,
        sift_first_octave=0,
        dense_scale=0.5,
        max_disparities=512,
        dense_step=2,
    ),
}


def get_profile(name: str, **changes: Any) -> Profile:
    """The named profile, with any field replaced by ``changes`` (e.g. ``width_px=800``)."""
    if name not in PROFILES:
        raise SimulateError(f"Unknown simulation profile {name!r}: use one of {', '.join(PROFILES)}.")
    profile = PROFILES[name]
    unknown = set(changes) - {f.name for f in dataclasses.fields(Profile)}
    if unknown:
        raise SimulateError(
            f"Unknown simulation setting {sorted(unknown)[0]!r}: use one of {', '.join(f.name for f in dataclasses.fields(Profile) if f.name != 'name')}."
        )
    return dataclasses.replace(profile, **changes)
