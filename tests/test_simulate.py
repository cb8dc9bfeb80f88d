"""`voar simulate` end to end on a small raster scene: plan, render, COLMAP, dense, measure.

The scene is a real GeoTIFF (a sloping field with a house and a shed) written with rasterio;
the plan is made by `voar plan`, and the simulation runs the quick profile with real
pycolmap, OpenCV and Embree.  Bounds are chosen so that a broken step fails them: with the
camera centres shuffled the model does not land on the truth.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import Affine, run_cli_module, write_geojson_polygon, write_geotiff, write_job
from pyproj import Transformer

pytest.importorskip("pycolmap")
pytest.importorskip("embreex")
pytest.importorskip("cv2")

CRS = "EPSG:32612"
X0, Y0 = 427_000.0, 4_423_000.0  # south-west corner of the AOI, UTM 12N


def _dsm(cell=0.5, size=110.0):
    """Gently undulating ground, a 6 m house and a 3 m shed turned 30 degrees to the grid."""
    n = int(size / cell)
    west, north = X0 - 30.0, Y0 + size - 30.0
    xs = west + (np.arange(n) + 0.5) * cell
    ys = north - (np.arange(n) + 0.5) * cell
    x, y = np.meshgrid(xs, ys)
    z = 1400.0 + 0.04 * (x - X0) + 0.6 * np.sin((x - X0) / 17.0) * np.cos((y - Y0) / 23.0)
    house = (np.abs(x - (X0 + 22.0)) < 6.0) & (np.abs(y - (Y0 + 28.0)) < 4.5)
    z = np.where(house, z + 6.0, z)
    a = math.radians(30.0)
    u = (x - (X0 + 34.0)) * math.cos(a) + (y - (Y0 + 14.0)) * math.sin(a)
    v = -(x - (X0 + 34.0)) * math.sin(a) + (y - (Y0 + 14.0)) * math.cos(a)
    z = np.where((np.abs(u) < 3.0) & (np.abs(v) < 2.0), z + 3.0, z)
    return z, Affine(cell, 0.0, west, 0.0, -cell, north)


@pytest.fixture(scope="module")
def small_site(tmp_path_factory):
    root = tmp_path_factory.mktemp("simsite")
    z, transform = _dsm()
    write_geotiff(root / "dsm.tif", z, transform, CRS)
    to_lonlat = Transformer.from_crs(CRS, "EPSG:4326", always_xy=True)
    ring = [to_lonlat.transform(X0 + dx, Y0 + dy) for dx, dy in ((0, 0), (50, 0), (50, 45), (0, 45))]
    write_geojson_polygon(root / "aoi.geojson", ring, name="small")
    store = root / "store"
    job = write_job(
        root / "job.toml",
        f"""
name = "small-sim"
[site]
aoi = "aoi.geojson"
dem = "dsm.tif"
cell_m = 0.5
margin_m = 25.0
[camera]
model = "gopro-hero3-black-12mp"
[network]
photos = 20
min_agl_m = 16.0
max_agl_m = 24.0
pitch = "nadir"
[fitness]
objective = "coverage"
min_parallax_deg = 0
[optimizer]
# The thesis' GA (random start, no local search): this file tests the judge, on a network
# whose reconstruction and whose broken variants are known to take seconds.
init = "random"
local_search = 0
population = 20
seed = 3
generations = 30
islands = 1
backend = "inprocess"
[mission]
formats = ["waypoints"]
[store]
path = "{store}"
""",
    )
    return root, job, store


def _cli(*args):
    return run_cli_module(args)


@pytest.fixture(scope="module")
def simulated(small_site):
    root, job, store = small_site
    code, out, err = _cli("plan", job, "--quiet", "--json")
    assert code == 0, err
    run_id = json.loads(out)["run_id"]
    code, out, err = _cli("simulate", run_id, "--store", store, "--profile", "quick", "--quiet", "--json")
    assert code == 0, err
    return store, run_id, json.loads(out), _cli


def test_quick_simulation_reconstructs_every_network_close_to_the_truth(simulated):
    from voar.simulate.baselines import NETWORK_LABELS

    store, run_id, report, _ = simulated
    assert list(report["networks"]) == list(NETWORK_LABELS)
    nets = report["networks"]
    # The greedy network at the plan's photo count.  The grids as near it as their height
    # limit allows: below 24 m this small AOI needs 24 grid points, so the oblique grid keeps
    # only their nadir photos, and the count says so.
    assert nets["greedy"]["photos"] == nets["plan"]["photos"] == 20
    assert nets["grid"]["photos"] == nets["oblique-grid"]["photos"] == 24
    # The same photos are simulated once: the oblique grid takes the nadir grid's model.
    assert nets["oblique-grid"]["same_as"] == "grid" and nets["oblique-grid"]["accuracy"] == nets["grid"]["accuracy"]
    for label, net in report["networks"].items():
        assert net["aligned"], label
        assert net["registered"] >= 0.9 * net["photos"], label
        acc = net["accuracy"]
        assert acc["n_points"] > 20_000, label
        assert acc["median_m"] < 0.08 and acc["p95_m"] < 0.35, (label, acc)
        comp = net["completeness"]
        assert comp["20cm"] > 0.5, (label, comp)
        # The grid's nadir overlap covers the roof.  The short coverage-objective plan reaches
        # 20-60 % of it as its samples change (that objective is blind to stereo pairs), so
        # only the grid's roof is held to a bound here.
        if label == "grid":
            assert comp["by_class"]["roof"]["20cm"] > 0.85, comp["by_class"]["roof"]
        assert net["camera_centre_error_m"]["mean"] < 0.1
        vis = net["visibility"]
        assert vis["by_class"]["ground"]["agreement"] > 0.9
        assert vis["overall"]["pairs"] > 1000


def test_simulation_files_and_store_table(simulated):
    from voar.simulate.ply import read_ply
    from voar.store import RunStore

    store, run_id, report, _ = simulated
    folder = Path(store) / run_id / "simulate"
    saved = json.loads((folder / "simulate.json").read_text())
    assert saved["networks"]["plan"]["accuracy"] == report["networks"]["plan"]["accuracy"]
    assert saved["versions"]["pycolmap"] and saved["profile"]["name"] == "quick"
    for label in report["networks"]:
        assert (folder / label / "error-map.png").read_bytes()[:4] == b"\x89PNG"
        dense = read_ply(folder / label / "dense.ply")
        assert dense.shape == (report["networks"][label]["dense_points"], 3)
        assert read_ply(folder / label / "sparse.ply").shape[0] == report["networks"][label]["sparse_points"]
        thumbs = sorted((folder / label / "thumbnails").glob("*.jpg"))
        assert len(thumbs) == report["networks"][label]["photos"]
        assert not (folder / label / "images").exists()
    assert "start" in (folder / "simulate.log").read_text()
    table = RunStore(store).table("simulate", run_id)
    rows = table.to_pylist()
    model = [r for r in rows if r["row"] == "model"]
    assert {(r["network"], r["item"]) for r in model} == {(n, c) for n in report["networks"] for c in ("all", "ground", "roof", "wall")}
    plan_all = next(r for r in model if r["network"] == "plan" and r["item"] == "all")
    assert plan_all["mean_m"] == pytest.approx(report["networks"]["plan"]["accuracy"]["mean_m"])
    assert any(f.startswith("simulate/") for f in RunStore(store).run(run_id)["files"])
    # The run's report now shows each network's judged model.
    page = (Path(store) / run_id / "report.html").read_text(encoding="utf-8")
    section = page[page.index('id="simulation"') :]
    assert all(name in section for name in ("nadir grid", "oblique grid", "greedy", "wall: error median / RMS"))


def test_shuffled_camera_centres_do_not_reconstruct_the_truth(small_site, simulated):
    """A broken step (photos attached to the wrong planned centres) must fail the bounds."""
    from voar.kernels.scene import scene_for
    from voar.simulate.profiles import get_profile
    from voar.simulate.render import RayCaster
    from voar.simulate.run import load_run, simulate_network
    from voar.simulate.truth import true_scene
    from voar.store import RunStore

    store, run_id, report, _ = simulated
    job, site, camera, networks = load_run(RunStore(store), run_id)
    truth = true_scene(site)
    caster = RayCaster(truth)
    kernel_scene = scene_for(site, camera, job.spec.camera, job.spec.fitness)
    poses = networks["plan"]

    def run(render_poses, out):
        return simulate_network(
            "plan",
            render_poses,
            site=site,
            camera=camera,
            truth=truth,
            caster=caster,
            kernel_scene=kernel_scene,
            profile=get_profile("quick"),
            out_dir=out,
            seed=3,
        )

    good = report["networks"]["plan"]
    rng = np.random.default_rng(0)
    tagged = poses[rng.permutation(poses.shape[0]), :3]  # each photo tagged with another's centre
    bad = simulate_network(
        "plan",
        poses,
        site=site,
        camera=camera,
        truth=truth,
        caster=caster,
        kernel_scene=kernel_scene,
        profile=get_profile("quick"),
        out_dir=Path(small_site[0]) / "shuffled",
        seed=3,
        tagged_centres=tagged,
    )
    within = (
        bad["aligned"]
        and bad["accuracy"]["n_points"] > 20_000
        and (bad["accuracy"]["median_m"] or 1e9) < 0.08
        and bad["completeness"]["20cm"] > 0.5
    )
    assert not within, (bad["aligned"], bad["accuracy"], bad["completeness"]["20cm"])
    assert good["completeness"]["20cm"] > bad["completeness"]["20cm"] + 0.3


def test_simulate_bad_input_exits_2_and_changes_nothing(simulated, tmp_path):
    store, run_id, _, cli = simulated
    before = sorted(str(p) for p in Path(store).rglob("*"))
    code, out, err = cli("simulate", "no-such-run", "--store", store)
    assert code == 2 and "no-such-run" in err and "Traceback" not in err
    code, out, err = cli("simulate", run_id, "--store", store, "--profile", "huge")
    assert code == 2 and "huge" in err
    code, out, err = cli("simulate", run_id, "--store", tmp_path / "empty")
    assert code == 2 and "Traceback" not in err
    code, out, err = cli("simulate", run_id, "--store", store, "--against", "grid,orbits")
    assert code == 2 and "Unknown network 'orbits'" in err and "oblique-grid" in err and len(err.strip().splitlines()) == 1
    assert sorted(str(p) for p in Path(store).rglob("*")) == before


def test_missing_extra_is_one_sentence(monkeypatch, simulated):
    import builtins

    store, run_id, _, cli = simulated
    real_import = builtins.__import__

    def no_pycolmap(name, *args, **kwargs):
        if name == "pycolmap":
            raise ImportError("No module named 'pycolmap'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_pycolmap)
    before = sorted(str(p) for p in Path(store).rglob("*"))
    code, out, err = cli("simulate", run_id, "--store", store, "--quiet")
    assert code == 2
    line = err.strip().splitlines()[-1]
    assert "pycolmap" in line and "pip install -e '.[simulate]'" in line and "Traceback" not in err
    assert sorted(str(p) for p in Path(store).rglob("*")) == before


def test_visibility_only_reports_and_leaves_the_simulation_in_place(simulated):
    store, run_id, report, cli = simulated
    before = {str(p): p.stat().st_mtime_ns for p in Path(store).rglob("*")}
    code, out, err = cli("simulate", run_id, "--store", store, "--visibility-only", "--quiet", "--json")
    assert code == 0, err
    checked = json.loads(out)
    assert checked["visibility_only"] and "accuracy" not in checked["networks"]["plan"]
    assert checked["networks"]["plan"]["visibility"] == report["networks"]["plan"]["visibility"]
    assert {str(p): p.stat().st_mtime_ns for p in Path(store).rglob("*")} == before


def test_each_reference_photos_depth_maps_measure_the_true_depth(simulated):
    """The dense step's hooks show every reference photo's partners and depth maps; those
    maps, read along the SfM camera's pixel rays, give the depth of the true surface.

    The dense step runs again on the grid's simulated model (its aligned COLMAP model read
    back, its photos rendered again: both as the simulation made them), not on a second
    simulation of the grid."""
    from voar.simulate.baselines import nadir_grid
    from voar.simulate.dense import dense_points
    from voar.simulate.profiles import get_profile
    from voar.simulate.render import RayCaster, intrinsics_for, render_photo
    from voar.simulate.run import load_run, photo_names
    from voar.simulate.sfm import read_sparse
    from voar.simulate.truth import true_scene
    from voar.store import RunStore

    store, run_id, report, _ = simulated
    job, site, camera, networks = load_run(RunStore(store), run_id)
    truth = true_scene(site)
    caster = RayCaster(truth)
    profile = get_profile("quick")
    seed = int(job.spec.optimizer.seed)
    # The grid as the simulation flew it: at the plan's photo count.
    poses = nadir_grid(job, site, camera, networks["plan"].shape[0], networks["grid"])
    grid = report["networks"]["grid"]
    assert poses.shape[0] == grid["photos"]
    sparse = read_sparse(Path(store) / run_id / "simulate" / "grid" / "colmap", photo_names(poses.shape[0]), caster.origin)
    assert sparse.aligned and sparse.n_registered == grid["registered"] and sparse.points.shape[0] == grid["sparse_points"]
    intr = intrinsics_for(camera, profile.width_px)
    images = [render_photo(caster, pose, intr, seed=seed) for pose in poses]
    refs = {}
    dense = dense_points(images, sparse, intr, profile, on_reference=lambda i, used, depths: refs.update({i: (used, depths)}))
    # The same photos and model give the simulation's own dense cloud.
    assert dense.shape[0] == grid["dense_points"]
    assert refs and set(refs) <= set(np.flatnonzero(sparse.registered).tolist())
    k = intr.matrix * np.array([[profile.dense_scale], [profile.dense_scale], [1.0]])
    checked = 0
    for i, (used, depths) in refs.items():
        assert len(used) == len(depths) <= 2 and i not in used
        if len(depths) < 2:
            continue
        h, w = depths[0].shape
        cols, rows = np.meshgrid((np.arange(w) + 0.5 - k[0, 2]) / k[0, 0], (np.arange(h) + 0.5 - k[1, 2]) / k[1, 1])
        cam = np.stack([cols.ravel(), rows.ravel(), np.ones(cols.size)], axis=1)
        length = np.linalg.norm(cam, axis=1)
        dist, _ = caster.cast(sparse.centre[i], (cam / length[:, None]) @ sparse.rotation[i])
        true_z = (dist / length).reshape(h, w)
        for depth in depths:
            ok = np.isfinite(depth) & np.isfinite(true_z)
            assert ok.mean() > 0.3
            assert np.median(np.abs(depth[ok] - true_z[ok]) / true_z[ok]) < 0.005
        # Where the two pairs agree (the pixels fused), the house and the shed are measured too.
        d0, d1 = depths
        fused = np.isfinite(d0) & np.isfinite(d1) & (np.abs(d0 - d1) <= profile.fuse_rel * np.fmin(d0, d1)) & np.isfinite(true_z)
        roof = fused & (true_z < np.median(true_z[fused]) - 2.0)
        if roof.sum() > 500:
            assert np.median(np.abs(d0[roof] - true_z[roof]) / true_z[roof]) < 0.02
            checked += 1
    assert checked >= 5
