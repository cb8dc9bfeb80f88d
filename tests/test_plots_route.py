"""Route figures: real PNGs over a real site, the sampled profile against hand-computed cases, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from matplotlib.colors import to_rgb
from matplotlib.image import imread

import voar.config
import voar.site
from voar.errors import ConfigError
from voar.plots.route import (
    minimum_clearance,
    plot_profile,
    plot_route_3d,
    plot_route_plan,
    profile_samples,
    sortie_colors,
)
from voar.site import LocalFrame, Site
from voar.site.samples import make_samples
from voar.site.terrain import TerrainGrid


@pytest.fixture(scope="module")
def site():
    return voar.site.build_site(voar.config.SiteSpec(demo="tintic-mill", cell_m=3.0))


def synthetic_route(site, n_photos=(9, 14), seed=7):
    """Home on the ground (+2 m) at an AOI corner; random photos inside the AOI 20 m above the terrain."""
    t = site.terrain
    cx, cy = np.asarray(site.aoi_local.exterior.coords)[0]
    home = np.array([cx, cy, float(t.height_at(cx, cy)) + 2.0])
    rng = np.random.default_rng(seed)
    xmin, ymin, xmax, ymax = site.aoi_local.bounds
    sorties, photos = [], []
    for m in n_photos:
        xy = []
        while len(xy) < m:
            x, y = rng.uniform(xmin, xmax), rng.uniform(ymin, ymax)
            if site.aoi_local.contains(shapely.Point(x, y)):
                xy.append((x, y))
        xy = np.array(xy)
        shots = np.column_stack([xy, t.height_at(xy[:, 0], xy[:, 1]) + 20.0])
        photos.append(shots)
        sorties.append(np.vstack([home, shots, home]))
    return sorties, photos, home


def footprints_of(photos, half_w=6.0, half_h=4.0):
    return [
        np.array([[x - half_w, y - half_h], [x + half_w, y - half_h], [x + half_w, y + half_h], [x - half_w, y + half_h]])
        for p in photos
        for x, y, _ in p
    ]


def assert_png(path, folder):
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    img = imread(path)
    assert img.ndim == 3 and img.shape[2] in (3, 4)
    assert img.shape[0] >= 600 and img.shape[1] >= 800
    assert img[..., :3].std() > 0.05
    assert sorted(p.name for p in folder.iterdir()) == [path.name], "temporary files left behind"


def flat_site(height_m=100.0, slope_east=0.0, cell_m=10.0) -> Site:
    """A plane ``height_m + slope_east * x`` on nodes 0..100 m both ways (bilinear reads it exactly)."""
    xs = cell_m * np.arange(11)
    heights = np.broadcast_to(height_m + slope_east * xs, (11, 11)).astype(np.float64)
    terrain = TerrainGrid(heights_m=heights, x0_m=0.0, y0_m=100.0, cell_m=cell_m, epsg=32612)
    aoi = shapely.box(10.0, 10.0, 90.0, 90.0)
    return Site(
        name="flat",
        aoi=None,
        frame=LocalFrame(32612),
        aoi_local=aoi,
        terrain=terrain,
        samples=make_samples(terrain, aoi),
        dem_source="synthetic plane",
    )


# Two sorties over flat ground at 100 m, cell 10 m.  Legs of A: take-off 50 m north (5 steps),
# 40 m east (4 steps), a vertical climb (1 step), landing diagonal sqrt(4100) m (7 steps).
SORTIE_A = np.array([[0, 0, 102], [0, 50, 130], [40, 50, 125], [40, 50, 140], [0, 0, 102]], float)
SORTIE_B = np.array([[0, 0, 102], [30, 40, 110], [0, 0, 102]], float)  # two legs of 50 m, 5 steps each


def test_profile_samples_flat_hand_computed():
    diag = math.sqrt(40**2 + 50**2)
    j = np.arange(7)
    want_d = np.r_[0, 10, 20, 30, 40, 50, 60, 70, 80, 90, 90 + diag * j / 7, 90 + diag]
    want_z = np.r_[102, 107.6, 113.2, 118.8, 124.4, 130, 128.75, 127.5, 126.25, 125, 140 - 38 * j / 7, 102]
    a_end = 90 + diag
    want_d = np.r_[want_d, a_end + np.arange(11) * 10.0]
    want_z = np.r_[want_z, 102 + 1.6 * np.arange(6), 110 - 1.6 * np.arange(1, 6)]
    d, z, g = profile_samples(flat_site(), [SORTIE_A, SORTIE_B])
    np.testing.assert_allclose(d, want_d, atol=1e-9)
    np.testing.assert_allclose(z, want_z, atol=1e-9)
    np.testing.assert_allclose(g, 100.0)


def test_minimum_clearance_flat_hand_computed():
    site = flat_site()
    # En route (legs between take-off and landing) the lowest point of A is the vertex (40, 50, 125).
    assert minimum_clearance(site, [SORTIE_A, SORTIE_B]) == pytest.approx((25.0, 90.0))
    assert minimum_clearance(site, [SORTIE_A, SORTIE_B], en_route=False) == pytest.approx((2.0, 0.0))
    # B has only take-off and landing: with nothing en route the overall minimum is reported.
    assert minimum_clearance(site, [SORTIE_B]) == pytest.approx((2.0, 0.0))
    # Order matters only through the distance at which it happens.
    assert minimum_clearance(site, [SORTIE_B, SORTIE_A]) == pytest.approx((25.0, 100.0 + 90.0))


def test_profile_samples_on_a_slope_read_the_plane():
    line = np.array([[5, 50, 120], [40, 50, 120], [5, 50, 120]], float)  # 35 m: 4 steps of 8.75 m
    d, z, g = profile_samples(flat_site(slope_east=0.1), [line])
    np.testing.assert_allclose(d, 8.75 * np.arange(9))
    x = np.where(d <= 35.0, 5.0 + d, 40.0 - (d - 35.0))
    np.testing.assert_allclose(g, 100.0 + 0.1 * x, atol=1e-9)
    np.testing.assert_allclose(z, 120.0)


def naive_profile(site, sorties):
    """Loop twin of ``profile_samples`` and the en-route minimum: leg by leg with linspace."""
    cell = site.terrain.cell_m
    d_all, c_all, en_all = [], [], []
    offset = 0.0
    for line in sorties:
        legs = len(line) - 1
        for i in range(legs):
            a, b = line[i], line[i + 1]
            h = math.hypot(*(b[:2] - a[:2]))
            n = max(1, math.ceil(h / cell))
            t = np.linspace(0.0, 1.0, n + 1)[:-1] if i < legs - 1 else np.linspace(0.0, 1.0, n + 1)
            p = a + t[:, None] * (b - a)
            d_all.append(offset + t * h)
            c_all.append(p[:, 2] - site.terrain.height_at(p[:, 0], p[:, 1]))
            en_all.append(np.full(t.size, 0 < i < legs - 1))
            offset += h
    return np.concatenate(d_all), np.concatenate(c_all), np.concatenate(en_all)


def test_profile_matches_a_loop_twin_on_the_real_site(site):
    sorties, _, _ = synthetic_route(site)
    d, z, g = profile_samples(site, sorties)
    want_d, want_c, en = naive_profile(site, sorties)
    np.testing.assert_allclose(d, want_d, atol=1e-9)
    np.testing.assert_allclose(z - g, want_c, atol=1e-9)
    assert np.all(np.diff(d) >= 0) and np.diff(d).max() <= site.terrain.cell_m + 1e-9
    total = sum(np.hypot(*np.diff(s[:, :2], axis=0).T).sum() for s in sorties)
    assert d[-1] == pytest.approx(total)
    i = int(np.flatnonzero(en)[np.argmin(want_c[en])])
    clear, where = minimum_clearance(site, sorties)
    assert clear == pytest.approx(want_c[i]) and where == pytest.approx(want_d[i])
    assert clear <= 20.0 + 1e-9  # every photo vertex is 20 m up
    assert minimum_clearance(site, sorties, en_route=False) == pytest.approx((2.0, 0.0))


def test_route_3d(site, tmp_path):
    sorties, photos, home = synthetic_route(site)
    out = tmp_path / "route3d.png"
    plot_route_3d(site, sorties, photos, home, out, title="synthetic route")
    assert_png(out, tmp_path)


def test_route_plan_with_footprints(site, tmp_path):
    sorties, photos, home = synthetic_route(site)
    out = tmp_path / "plan.png"
    plot_route_plan(site, sorties, photos, home, out, footprints=footprints_of(photos))
    assert_png(out, tmp_path)


def test_route_plan_many_photos_and_loose_footprints(site, tmp_path):
    """Over 150 photos (no numbers), a sortie without photos, footprints not one per photo."""
    sorties, photos, home = synthetic_route(site, n_photos=(90, 80), seed=3)
    sorties.append(np.array([home, home + [0.0, 0.0, 40.0], home]))
    photos.append(np.zeros((0, 3)))
    out = tmp_path / "plan.png"
    plot_route_plan(site, sorties, photos, home, out, footprints=footprints_of(photos)[:10])
    assert_png(out, tmp_path)


def test_profile(site, tmp_path):
    sorties, _, _ = synthetic_route(site)
    out = tmp_path / "profile.png"
    plot_profile(site, sorties, out, min_clearance_m=15.0)
    assert_png(out, tmp_path)


def test_profile_on_flat_site_overwrites(tmp_path):
    out = tmp_path / "profile.png"
    out.write_bytes(b"old")
    plot_profile(flat_site(), [SORTIE_A, SORTIE_B], out, 10)
    assert_png(out, tmp_path)


def test_colours_are_distinct():
    for n in (1, 8, 9, 23):
        colors = sortie_colors(n)
        assert len(colors) == n and len({tuple(np.round(to_rgb(c), 4)) for c in colors}) == n


def good(site):
    return synthetic_route(site, n_photos=(3, 4))


@pytest.mark.parametrize(
    "change, fragment",
    [
        (lambda s, p, h: ([], [], h), "empty"),
        (lambda s, p, h: (s[0], p, h), "sortie 0"),  # one array instead of a list of them
        (lambda s, p, h: ([s[0][:, :2], s[1]], p, h), r"sortie 0 has shape \(5, 2\)"),
        (lambda s, p, h: ([s[0], s[1][:1]], p, h), "k >= 2"),
        (lambda s, p, h: ([s[0], np.where(np.eye(6, 3, dtype=bool), np.nan, s[1])], p, h), "sortie 1 row 0"),
        (lambda s, p, h: ([s[0], [[0, 0, 0], [1, 1]]], p, h), "sortie 1 is not a numeric array"),
        (lambda s, p, h: (s, p[:1], h), "1 entries for 2 sorties"),
        (lambda s, p, h: (s, [p[0], p[1][:, :2]], h), "photos of sortie 1"),
        (lambda s, p, h: (s, [p[0], np.full((2, 3), np.inf)], h), "photos of sortie 1 row 0"),
        (lambda s, p, h: (s, p, h[:2]), "home has shape"),
        (lambda s, p, h: (s, p, np.array([0.0, np.inf, 0.0])), "home row 0"),
    ],
)
def test_bad_route_inputs(site, tmp_path, change, fragment):
    sorties, photos, home = change(*good(site))
    calls = [
        lambda: plot_route_3d(site, sorties, photos, home, tmp_path / "a.png"),
        lambda: plot_route_plan(site, sorties, photos, home, tmp_path / "b.png"),
    ]
    if "photos" not in fragment and "home" not in fragment and "entries" not in fragment:
        calls.append(lambda: plot_profile(site, sorties, tmp_path / "c.png", 10.0))
        calls.append(lambda: profile_samples(site, sorties))
    for call in calls:
        with pytest.raises(ConfigError, match=fragment) as info:
            call()
        assert isinstance(info.value, ValueError)
        msg = str(info.value)
        assert msg.count(". ") == 0 and msg.endswith(".")
    assert not any(tmp_path.iterdir())


@pytest.mark.parametrize("footprints", [[np.zeros((3, 2))], [np.zeros((4, 3))], [np.full((4, 2), np.nan)], [[[0, 0], [1, 1]], [[0]]]])
def test_bad_footprints(site, tmp_path, footprints):
    sorties, photos, home = good(site)
    with pytest.raises(ConfigError, match="footprints"):
        plot_route_plan(site, sorties, photos, home, tmp_path / "plan.png", footprints=footprints)
    assert not any(tmp_path.iterdir())


@pytest.mark.parametrize("limit", [float("nan"), float("inf"), "10", True, None])
def test_bad_min_clearance(site, tmp_path, limit):
    sorties, _, _ = good(site)
    with pytest.raises(ConfigError, match="min_clearance_m"):
        plot_profile(site, sorties, tmp_path / "profile.png", limit)
    assert not any(tmp_path.iterdir())
