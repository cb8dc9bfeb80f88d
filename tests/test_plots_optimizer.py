"""Optimiser plots: convergence per island and the first-vs-last network in 3D, real PNGs, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.image import imread

import voar.config
import voar.site
from voar.errors import ConfigError
from voar.plots.convergence import MAX_POINTS_PER_ISLAND, decimate_indices, plot_convergence
from voar.plots.network3d import forward_vectors, plot_network_3d, vertical_exaggeration, view_line_ends


@pytest.fixture(scope="module")
def site():
    return voar.site.build_site(voar.config.SiteSpec(demo="tintic-mill", cell_m=3.0))


def synthetic_history(n_islands: int, generations: int, seed: int = 0) -> list[dict]:
    """Rising best scores, a noisy mean below them, coverage creeping to 1, cumulative counters."""
    rng = np.random.default_rng(seed)
    rows = []
    for island in range(n_islands):
        best, cov, evaluations = 10.0 + island, 0.2, 0
        for gen in range(1, generations + 1):
            best += abs(rng.normal(0.3, 0.2))
            cov = min(1.0, cov + abs(rng.normal(0.01, 0.01)))
            evaluations += 40
            rows.append(
                dict(
                    island=island,
                    generation=gen,
                    best=best,
                    mean=best - abs(rng.normal(3.0, 1.0)),
                    best_functional_coverage=cov,
                    evaluations=evaluations,
                    wall_s=0.05 * gen,
                )
            )
    return rows


def random_poses(site, n: int, seed: int) -> np.ndarray:
    """Cameras 20 m above the terrain inside the AOI's bounding box, any heading, nadir to oblique."""
    rng = np.random.default_rng(seed)
    xmin, ymin, xmax, ymax = site.aoi_local.bounds
    x, y = rng.uniform(xmin, xmax, n), rng.uniform(ymin, ymax, n)
    z = site.terrain.height_at(x, y) + 20.0
    return np.column_stack([x, y, z, rng.uniform(0.0, 360.0, n), rng.uniform(-90.0, -20.0, n)])


def assert_png(path, folder):
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    img = imread(path)
    assert img.ndim == 3 and img.shape[2] in (3, 4)
    assert img.shape[0] >= 500 and img.shape[1] >= 900
    assert img[..., :3].std() > 0.05, "picture is (nearly) uniform"
    assert sorted(p.name for p in folder.iterdir()) == [path.name], "temporary files left behind"


# --- convergence -------------------------------------------------------------------------------


@pytest.mark.parametrize("n_islands, migrations", [(2, [10, 20, 30]), (3, [5, 25])])
def test_convergence_png(tmp_path, n_islands, migrations):
    out = tmp_path / "convergence.png"
    plot_convergence(synthetic_history(n_islands, 40, seed=n_islands), migrations, out, title="check run")
    assert_png(out, tmp_path)


def test_convergence_edge_cases(tmp_path):
    """One generation, no migrations, 16 islands, rows out of order, a long decimated run."""
    one = tmp_path / "one" / "c.png"
    plot_convergence(synthetic_history(1, 1), [], one)
    assert_png(one, one.parent)
    many = tmp_path / "many" / "c.png"
    rows = synthetic_history(16, 30)
    plot_convergence(rows[::-1], list(range(5, 30, 5)), many)
    assert_png(many, many.parent)
    crowded = tmp_path / "crowded" / "c.png"
    plot_convergence(synthetic_history(20, 5), [], crowded)  # more islands than colours: best 16 drawn
    assert_png(crowded, crowded.parent)
    long = tmp_path / "long" / "c.png"
    plot_convergence(synthetic_history(2, MAX_POINTS_PER_ISLAND + 700), list(range(100, 5000, 100)), long)
    assert_png(long, long.parent)


def test_decimation_keeps_ends_and_extremes():
    rng = np.random.default_rng(3)
    y = np.cumsum(rng.normal(size=23_456))
    y[7777] = 1e6
    keep = decimate_indices(y)
    assert keep.size <= MAX_POINTS_PER_ISLAND
    assert np.all(np.diff(keep) > 0)
    assert keep[0] == 0 and keep[-1] == y.size - 1
    assert 7777 in keep and int(np.argmin(y)) in keep
    np.testing.assert_array_equal(keep, decimate_indices(y.copy()))
    np.testing.assert_array_equal(decimate_indices(y[:100]), np.arange(100))


def _bad_histories():
    good = synthetic_history(2, 3)
    missing = [dict(r) for r in good]
    del missing[1]["mean"]
    nan = [dict(r) for r in good]
    nan[2]["best"] = float("nan")
    percent = [dict(r) for r in good]
    percent[0]["best_functional_coverage"] = 87.0
    duplicate = good + [dict(good[0])]
    gen0 = [dict(r) for r in good]
    gen0[0]["generation"] = 0
    return {
        "empty": ([], "empty"),
        "missing key": (missing, "lacks 'mean'"),
        "nan": (nan, "finite"),
        "percent": (percent, "between 0 and 1"),
        "duplicate": (duplicate, "more than one row"),
        "generation 0": (gen0, "count from 1"),
        "not rows": ([1, 2], "not a dict"),
    }


@pytest.mark.parametrize("case", list(_bad_histories()))
def test_convergence_bad_history(tmp_path, case):
    history, fragment = _bad_histories()[case]
    with pytest.raises(ConfigError, match=fragment):
        plot_convergence(history, [], tmp_path / "c.png")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("migrations", [[2.5], [float("nan")], [-1], ["x"]])
def test_convergence_bad_migrations(tmp_path, migrations):
    with pytest.raises(ConfigError, match="migrations"):
        plot_convergence(synthetic_history(2, 3), migrations, tmp_path / "c.png")
    assert list(tmp_path.iterdir()) == []


# --- network in 3D -----------------------------------------------------------------------------


def test_network_3d_first_and_last(site, tmp_path):
    out = tmp_path / "net3d.png"
    plot_network_3d(site, random_poses(site, 25, 1), random_poses(site, 40, 2), out, title="check network")
    assert_png(out, tmp_path)


def test_network_3d_last_only(site, tmp_path):
    out = tmp_path / "sub" / "net3d.png"
    plot_network_3d(site, None, random_poses(site, 30, 3), out)
    assert_png(out, out.parent)


@pytest.mark.parametrize(
    "first, last, fragment",
    [
        (None, np.zeros((4, 4)), "last_poses has shape"),
        (None, np.zeros(5), "last_poses has shape"),
        (np.zeros((3, 6)), None, "first_poses has shape"),
        (None, np.full((2, 5), np.nan), "NaN or infinite"),
        (np.array([[0.0, 0.0, np.inf, 0.0, -90.0]]), None, "first_poses row 0"),
    ],
)
def test_network_3d_bad_poses(site, tmp_path, first, last, fragment):
    if last is None:
        last = random_poses(site, 5, 4)
    with pytest.raises(ConfigError, match=fragment):
        plot_network_3d(site, first, last, tmp_path / "net3d.png")
    assert list(tmp_path.iterdir()) == []


def test_forward_vectors_analytic():
    f = forward_vectors([0.0, 90.0, 180.0, 0.0, 270.0], [0.0, 0.0, 0.0, -90.0, -45.0])
    s = np.sqrt(0.5)
    np.testing.assert_allclose(f, [[0, 1, 0], [1, 0, 0], [0, -1, 0], [0, 0, -1], [-s, 0, -s]], atol=1e-12)


def test_view_lines_stop_above_ground_and_keep_drawn_length():
    poses = np.array([[0.0, 0.0, 110.0, 0.0, -90.0], [0.0, 0.0, 110.0, 90.0, 0.0], [0.0, 0.0, 110.0, 0.0, -90.0]])
    agl = np.array([10.0, 10.0, 500.0])
    ends = view_line_ends(poses, agl, length_m=50.0, exag=2.0)
    ends[np.abs(ends) < 1e-9] = 0.0
    np.testing.assert_allclose(ends[0], [0.0, 0.0, 102.0])  # 80 % of the 10 m to the ground
    np.testing.assert_allclose(ends[1], [50.0, 0.0, 110.0])  # horizontal: unaffected
    np.testing.assert_allclose(ends[2], [0.0, 0.0, 85.0])  # 25 m, drawn twice as long


def test_vertical_exaggeration():
    assert vertical_exaggeration((300.0, 300.0, 110.0)) == 1.0
    assert vertical_exaggeration((2600.0, 2000.0, 140.0)) == 3.0
    assert vertical_exaggeration((1000.0, 800.0, 75.0)) == 2.0
    assert vertical_exaggeration((1000.0, 1000.0, 0.0)) == 3.0
