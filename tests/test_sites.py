"""The built-in sites load through the real loader and look like what they are."""

from __future__ import annotations

import pytest

from voar.config import SiteSpec
from voar.site import build_site

EXPECT = {
    # name: (EPSG, height range inside which the grid must lie, must have walls)
    "tintic-mill": (32612, (1380.0, 1470.0), True),
    "synthetic-blocks": (32631, (7.0, 19.0), True),
    "synthetic-inspection": (32632, (16.0, 38.0), True),
    "minnesota-lidar": (32615, (379.0, 411.0), False),
    "amsterdam-ahn3": (32631, (-2.0, 22.0), True),
    "jacksboro-srtm": (32616, (236.0, 1076.0), False),
}


@pytest.mark.parametrize("name", EXPECT)
def test_builtin_site_loads(name):
    epsg, (lo, hi), walls = EXPECT[name]
    site = build_site(SiteSpec(demo=name))
    z = site.terrain.heights_m
    assert site.frame.epsg == epsg
    assert lo <= z.min() < z.max() <= hi
    assert site.samples.n > 1000
    assert (site.samples.counts_by_kind()["wall"] > 100) == walls
    # Samples lie inside the grid and carry positive areas.
    xmin, ymin, xmax, ymax = site.terrain.bounds_m
    xyz = site.samples.xyz
    assert (xyz[:, 0] >= xmin).all() and (xyz[:, 0] <= xmax).all()
    assert (xyz[:, 1] >= ymin).all() and (xyz[:, 1] <= ymax).all()
    assert (site.samples.area_m2 > 0).all()


def test_mill_site_is_deterministic():
    a = build_site(SiteSpec(demo="tintic-mill", cell_m=3.0))
    b = build_site(SiteSpec(demo="tintic-mill", cell_m=3.0))
    assert (a.terrain.heights_m == b.terrain.heights_m).all()
    assert (a.samples.xyz == b.samples.xyz).all()


def test_blocks_truth_matches_its_dsm():
    """The blocks' true scene and DSM come from the same closed forms: roofs where the DSM is
    raised, walls round each structure, ground facing up."""
    import numpy as np

    from voar.simulate.truth import true_scene
    from voar.site.blocks import blocks_features

    site = build_site(SiteSpec(demo="synthetic-blocks"))
    truth = true_scene(site)
    fn = truth.face_normals()
    assert (fn[truth.face_class == 0, 2] > 0.9).all() and (fn[truth.face_class == 1, 2] > 0.99).all()
    wall = truth.face_class == 2
    assert np.abs(fn[wall, 2]).max() < 1e-9
    tops = [f["top_m"] for f in blocks_features()]
    roof_z = truth.vertices[truth.faces[truth.face_class == 1]][:, :, 2]
    assert np.all(np.min(np.abs(roof_z[..., None] - np.array(tops)), axis=-1) < 1e-9)
    # The DSM's highest node on each structure is its top.
    for f in blocks_features():
        cx, cy = f["centre"]
        near = np.hypot(site.samples.xyz[:, 0] - cx, site.samples.xyz[:, 1] - cy) < 3
        assert abs(site.samples.xyz[near, 2].max() - f["top_m"]) < 1e-3
