"""The coverage map: a real PNG from a real site, the worst-per-location logic, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.image import imread

import voar.config
import voar.site
from voar.errors import ConfigError
from voar.plots.coverage import plot_coverage, views_colormap, worst_on_grid, worst_per_location
from voar.site.samples import KIND_WALL
from voar.site.terrain import TerrainGrid


@pytest.fixture(scope="module")
def site():
    return voar.site.build_site(voar.config.SiteSpec(demo="tintic-mill", cell_m=3.0))


def stripes(site) -> np.ndarray:
    """Deterministic views from the sample positions: 0..12, so every colour bin and '10+' occur."""
    xyz = site.samples.xyz
    return (np.floor(xyz[:, 0] / 7.0) + np.floor(xyz[:, 1] / 11.0)).astype(np.int64) % 13


def network(site) -> np.ndarray:
    """A nadir grid over the AOI plus an oblique ring looking at its centre."""
    xmin, ymin, xmax, ymax = site.aoi_local.bounds
    cx, cy = (xmin + xmax) / 2, (ymin + ymax) / 2
    rows = [(x, y, 1500.0, 0.0, -90.0) for x in np.linspace(xmin, xmax, 5) for y in np.linspace(ymin, ymax, 5)]
    for a in range(0, 360, 45):
        r = np.radians(a)
        rows.append((cx + 80 * np.sin(r), cy + 80 * np.cos(r), 1450.0, (a + 180) % 360, -40.0))
    return np.array(rows)


def assert_png(path, folder):
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    img = imread(path)
    h, w = img.shape[:2]
    assert img.ndim == 3 and img.shape[2] in (3, 4)
    assert 600 <= h <= 1400 and 1200 <= w <= 2000
    assert img[..., :3].std() > 0.05
    assert sorted(p.name for p in folder.iterdir()) == [path.name], "temporary files left behind"


def test_plain_map(site, tmp_path):
    out = tmp_path / "coverage.png"
    plot_coverage(site, stripes(site), 3, out)
    assert_png(out, tmp_path)


def test_map_with_poses_and_metrics(site, tmp_path):
    out = tmp_path / "sub" / "coverage.png"
    plot_coverage(
        site,
        stripes(site).astype(np.int32),
        4,
        out,
        poses=network(site),
        title="check network",
        metrics={"coverage": 0.873, "functional_coverage": 0.61, "cameras": 33, "fitness": 123.456},
    )
    assert_png(out, out.parent)


def test_edge_cases_still_draw(site, tmp_path):
    """Nobody sees anything; one view is enough; no cameras at all; bool and float views."""
    n = site.samples.n
    plot_coverage(site, np.zeros(n, np.int64), 3, tmp_path / "zero.png", poses=np.zeros((0, 5)))
    plot_coverage(site, np.ones(n, bool), 1, tmp_path / "one.png", metrics={})
    plot_coverage(site, stripes(site).astype(float), 12, tmp_path / "high.png")
    for name in ("zero.png", "one.png", "high.png"):
        assert imread(tmp_path / name).shape[0] > 0
    assert len(list(tmp_path.iterdir())) == 3


def test_overwrites_atomically(site, tmp_path):
    out = tmp_path / "coverage.png"
    out.write_bytes(b"old")
    plot_coverage(site, stripes(site), 3, out)
    assert_png(out, tmp_path)


@pytest.mark.parametrize(
    "views, fragment",
    [
        (lambda n: np.zeros(n - 1, int), "surface samples"),
        (lambda n: np.zeros((n, 1), int), "surface samples"),
        (lambda n: np.full(n, -1), "negative"),
        (lambda n: np.full(n, 1.5), "fraction"),
        (lambda n: np.full(n, np.nan), "NaN"),
        (lambda n: np.array(["a"] * n), "dtype"),
    ],
)
def test_bad_views(site, tmp_path, views, fragment):
    with pytest.raises(ConfigError, match=fragment) as info:
        plot_coverage(site, views(site.samples.n), 3, tmp_path / "bad.png")
    assert isinstance(info.value, ValueError)
    assert str(info.value).count(". ") == 0 and str(info.value).endswith(".")
    assert not any(tmp_path.iterdir())


def test_wrong_length_names_both_sizes(site, tmp_path):
    n = site.samples.n
    with pytest.raises(ValueError, match=rf"\({n - 5},\).*{n:,} surface samples"):
        plot_coverage(site, np.zeros(n - 5, int), 3, tmp_path / "bad.png")


@pytest.mark.parametrize("min_views", [0, -2, 2.5, True, "3"])
def test_bad_min_views(site, tmp_path, min_views):
    with pytest.raises(ConfigError, match="min_views"):
        plot_coverage(site, stripes(site), min_views, tmp_path / "bad.png")


@pytest.mark.parametrize("poses", [np.zeros((3, 4)), np.zeros(5), np.full((2, 5), np.inf)])
def test_bad_poses(site, tmp_path, poses):
    with pytest.raises(ConfigError, match="poses"):
        plot_coverage(site, stripes(site), 3, tmp_path / "bad.png", poses=poses)


def test_stacked_wall_samples_show_their_worst():
    """Three samples up one face (same edge, climbing across it) and one on the next edge east."""
    c = 2.0
    x0, y0 = 100.0, 500.0
    # Face between nodes (row 3, col 4) and (row 3, col 5): x runs across the cell, y on the row.
    face = np.array([[x0 + c * (4 + f), y0 - 3 * c] for f in (1 / 6, 0.5, 5 / 6)])
    other = np.array([[x0 + c * (5 + 0.5), y0 - 3 * c]])
    xy, worst = worst_per_location(np.concatenate([face, other]), np.array([5, 1, 7, 4]), (x0, y0), c)
    assert worst.tolist() == [1, 4]
    np.testing.assert_allclose(xy[0], face.mean(axis=0))
    # A north-south face: y runs across the cell, x on the column; merged with nothing else.
    ns = np.array([[x0 + 2 * c, y0 - c * (6 + f)] for f in (0.25, 0.75)])
    _, worst = worst_per_location(ns, np.array([3, 2]), (x0, y0), c)
    assert worst.tolist() == [2]


def test_site_walls_worst_matches_a_per_edge_loop(site):
    """Naive twin: key each wall sample by the grid edge it lies on, keep the minimum per node."""
    s = site.samples
    t = site.terrain
    wall = s.kind == KIND_WALL
    xy_all, views = s.xyz[wall, :2], stripes(site)[wall]
    col, row = (xy_all[:, 0] - t.x0_m) / t.cell_m, (t.y0_m - xy_all[:, 1]) / t.cell_m
    expected: dict[tuple[int, int], list] = {}
    for c, r, v, p in zip(col, row, views, xy_all):
        on_row = abs(r - round(r)) < 1e-6  # an east-west step: the sample climbs across the cell in x
        key = (int(np.floor(c)), round(r)) if on_row else (round(c), int(np.floor(r)))
        expected.setdefault(key, []).append((v, p))
    xy, worst = worst_per_location(xy_all, views, (t.x0_m, t.y0_m), t.cell_m)
    assert worst.size == len(expected) < wall.sum()  # faces two or more samples high were merged
    want = sorted((min(v for v, _ in g), *np.mean([p for _, p in g], axis=0).round(6)) for g in expected.values())
    got = sorted((w, *p.round(6)) for w, p in zip(worst, xy))
    np.testing.assert_allclose(np.array(got, float), np.array(want, float))


def test_worst_on_grid_takes_the_minimum_per_node_and_block():
    t = TerrainGrid(heights_m=np.zeros((4, 5)), x0_m=0.0, y0_m=30.0, cell_m=10.0, epsg=32612)
    x = np.array([0.0, 0.2, 40.0, 20.0])
    y = np.array([30.0, 29.9, 0.0, 10.0])
    grid = worst_on_grid(x, y, np.array([6, 2, 9, 3]), t)
    assert grid.shape == (4, 5)
    assert grid[0, 0] == 2 and grid[3, 4] == 9 and grid[2, 2] == 3
    assert np.isnan(grid).sum() == 17
    blocks = worst_on_grid(x, y, np.array([6, 2, 9, 3]), t, block=2)
    assert blocks.shape == (2, 3)
    assert blocks[0, 0] == 2 and blocks[1, 1] == 3 and blocks[1, 2] == 9
    assert np.isnan(blocks).sum() == 3


def test_colour_scale_separates_under_covered():
    cmap, norm = views_colormap(3, 10)
    assert cmap.N == 11
    colors = cmap(norm(np.arange(11)))
    assert colors[0, :3].max() < 0.15  # unseen is near black
    for v in (1, 2):  # warm: more red than blue
        assert colors[v, 0] > colors[v, 2] + 0.3
    for v in range(3, 11):  # cool: more blue than red
        assert colors[v, 2] > colors[v, 0]
    assert (cmap(norm(25)) == colors[10]).all()  # beyond the cap shares the "10+" colour
    assert views_colormap(1, 10)[0].N == 11
