"""`voar grid` and `voar evaluate` on real files: pose tables round-trip, metrics agree, bad pose files exit 2."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

DEMO = Path(__file__).parents[1] / "jobs" / "demo-mill.toml"
FAST = ["--set", "site.cell_m=3"]


@pytest.fixture(scope="module")
def grid_run(tmp_path_factory):
    """`voar grid` run once, as a real process, for the tests that read its outputs."""
    folder = tmp_path_factory.mktemp("grid")
    args = ["grid", str(DEMO), *FAST, "--poses-out", str(folder / "grid.parquet"), "--plot", str(folder / "grid.png"), "--flight", "--json"]
    done = subprocess.run([sys.executable, "-m", "voar.cli", *args], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    return folder, json.loads(done.stdout)


def test_grid_writes_poses_and_a_coverage_map(grid_run):
    folder, result = grid_run
    m = result["metrics"]
    assert 0.5 < m["coverage"] <= 1.0
    assert 0.0 <= m["functional_coverage"] <= m["coverage"]
    assert abs(m["photos"] - 80) <= 5
    table = pq.read_table(folder / "grid.parquet")
    assert set(["x", "y", "z", "lat", "lon", "alt", "yaw_deg", "pitch_deg"]) <= set(table.column_names)
    assert table.num_rows == m["photos"]
    assert (folder / "grid.png").read_bytes()[:4] == b"\x89PNG"
    # The grid is flown as the demo's aircraft flies it: one line after another, on the move.
    route = result["route"]
    assert route["aircraft"] == "DJI Phantom 2" and route["sorties"] >= 1 and route["flight_time_s"] > 0
    assert route["photos_on_the_move"] >= m["photos"] - route["sorties"]  # at most each sortie's first photo stops


def test_evaluate_reproduces_the_grid_metrics_from_its_pose_file(grid_run, cli, tmp_path):
    folder, result = grid_run
    code, out, err = cli("evaluate", DEMO, *FAST, "--poses", folder / "grid.parquet", "--plot", tmp_path / "cov.png", "--json")
    assert code == 0, err
    again = json.loads(out)["metrics"]
    assert again["score"] == result["metrics"]["score"]
    assert again["functional_coverage"] == result["metrics"]["functional_coverage"]
    assert (tmp_path / "cov.png").exists()


def test_evaluate_takes_lat_lon_alt_csv(grid_run, cli, tmp_path, monkeypatch):
    """... and writes its coverage map into the current folder, never beside the poses file."""
    folder, result = grid_run
    table = pq.read_table(folder / "grid.parquet").to_pydict()
    (tmp_path / "poses").mkdir()
    (tmp_path / "work").mkdir()
    monkeypatch.chdir(tmp_path / "work")
    csv_path = tmp_path / "poses" / "geo.csv"
    rows = ["lat,lon,alt,yaw_deg,pitch_deg"]
    rows += [
        f"{a:.9f},{o:.9f},{z:.3f},{y},{p}"
        for a, o, z, y, p in zip(table["lat"], table["lon"], table["alt"], table["yaw_deg"], table["pitch_deg"])
    ]
    csv_path.write_text("\n".join(rows) + "\n")
    code, out, err = cli("evaluate", DEMO, *FAST, "--poses", csv_path, "--json")
    assert code == 0, err
    m = json.loads(out)["metrics"]
    # Coordinates rounded to ~0.1 mm move a few borderline views at most.
    assert m["coverage"] == pytest.approx(result["metrics"]["coverage"], abs=0.005)
    assert (tmp_path / "work" / "geo.coverage.png").read_bytes()[:4] == b"\x89PNG"
    assert json.loads(out)["plot"] == "geo.coverage.png"
    assert [p.name for p in (tmp_path / "poses").iterdir()] == ["geo.csv"]


@pytest.mark.parametrize(
    "content, fragment",
    [
        (None, "does not exist"),
        ("", "is empty"),
        ("x,y,z,yaw_deg\n1,2,3,4\n", "no column pitch_deg"),
        ("a,b,yaw_deg,pitch_deg\n1,2,3,4\n", "needs columns x, y, z"),
        ("x,y,z,yaw_deg,pitch_deg\n1,2,three,0,-90\n", "not a number"),
        ("x,y,z,yaw_deg,pitch_deg\n", "has no rows"),
        ("lat,lon,alt,yaw_deg,pitch_deg\n-111.8,39.9,1400,0,-90\n", "swapped"),
        ("x,y,z,yaw_deg,pitch_deg\n1,2,3\n", "different number of fields"),
    ],
)
def test_bad_pose_files_exit_2(cli, tmp_path, monkeypatch, content, fragment):
    monkeypatch.chdir(tmp_path)
    path = tmp_path / "poses.csv"
    if content is not None:
        path.write_text(content)
    code, out, err = cli("evaluate", DEMO, *FAST, "--poses", path)
    assert code == 2, err
    assert fragment in err.strip().splitlines()[-1]
    assert not list(tmp_path.glob("*.png"))


@pytest.mark.parametrize("site", ["minnesota-lidar", "amsterdam-ahn3", "jacksboro-srtm"])
def test_grid_runs_on_every_builtin_site(cli, site):
    code, out, err = cli("grid", DEMO, "--set", f"site.demo={site}", "--json")
    assert code == 0, err
    m = json.loads(out)["metrics"]
    assert m["photos"] > 0 and 0.0 <= m["coverage"] <= 1.0


def test_evaluate_function_maps_back_to_site_order():
    from voar.camera import get_camera
    from voar.config import CameraSpec, FitnessSpec, SiteSpec
    from voar.evaluate import evaluate
    from voar.kernels import reference
    from voar.kernels.scene import scene_for
    from voar.site import build_site

    site = build_site(SiteSpec(demo="tintic-mill", cell_m=4.0))
    camera = get_camera("gopro-hero3-black-12mp")
    rng = np.random.default_rng(1)
    xmin, ymin, xmax, ymax = site.aoi_local.bounds
    x, y = rng.uniform(xmin, xmax, 6), rng.uniform(ymin, ymax, 6)
    poses = np.column_stack([x, y, site.terrain.height_at(x, y) + 20, rng.uniform(0, 360, 6), np.full(6, -70.0)])
    result = evaluate(site, camera, poses)
    scene = scene_for(site, camera, CameraSpec(), FitnessSpec())
    views, _ = reference.network_counts(scene, poses)
    expected = np.empty(scene.n, np.int64)
    expected[scene.order] = views
    assert np.array_equal(result.views, expected)
    assert result.view_camera.size == result.view_sample.size == int(expected.sum())
    seen = result.views > 0
    assert np.isnan(result.best_gsd_m[~seen]).all() and (result.best_gsd_m[seen] > 0).all()
