"""Tiled plans: the grid and its phases, the photo budget, the same network on every backend and
worker count, a retried tile after its worker is killed, the seam pass, and the run's record."""

from __future__ import annotations

import dataclasses
import functools
import os
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import Affine, write_geojson_polygon, write_geotiff
from pyproj import Transformer

from voar.config import job_from_text
from voar.errors import ConfigError
from voar.inputs import load_inputs
from voar.kernels.evaluator import Evaluator
from voar.kernels.reconstruction import sample_values
from voar.optimize.backends import InProcessTasks, RayTasks, ThreadTasks
from voar.optimize.tiles import (
    SeamTask,
    TileTask,
    context_for,
    grid_for,
    plan_tiled,
    seams_of,
    share_photos,
    tile_grid,
)
from voar.site.samples import KIND_GROUND

CRS = "EPSG:32631"
ORIGIN = (650_000.0, 5_770_000.0)
SIZE = (160.0, 160.0)
#: Two identical 8 m x 8 m x 6 m boxes: one on the border of the two southern tiles (x = 80 m),
#: one inside the south-west tile.
BOXES = {"border": (80.0, 30.0), "inside": (40.0, 30.0)}
BOX_SIDE, BOX_HEIGHT = 8.0, 6.0
PHOTOS = 120


def _dsm() -> tuple[np.ndarray, Affine]:
    margin, cell = 30.0, 1.0
    nx, ny = int((SIZE[0] + 2 * margin) / cell), int((SIZE[1] + 2 * margin) / cell)
    west, north = ORIGIN[0] - margin, ORIGIN[1] + SIZE[1] + margin
    x = west - ORIGIN[0] + (np.arange(nx) + 0.5) * cell
    y = north - ORIGIN[1] - (np.arange(ny) + 0.5) * cell
    gx, gy = np.meshgrid(x, y)
    z = 10.0 + 0.01 * gx
    for cx, cy in BOXES.values():
        inside = (np.abs(gx - cx) <= BOX_SIDE / 2) & (np.abs(gy - cy) <= BOX_SIDE / 2)
        z = np.where(inside, 10.0 + 0.01 * cx + BOX_HEIGHT, z)
    return z, Affine(cell, 0.0, west, 0.0, -cell, north)


JOB = """
name = "two-boxes"
[site]
aoi = "{aoi}"
dem = "{dem}"
cell_m = 1.0
margin_m = 20.0
[camera]
near_m = 2.0
far_m = 20.0
[network]
photos = {photos}
min_agl_m = 8.0
max_agl_m = 15.0
pitch = "free"
[optimizer]
seed = 1
population = 6
generations = 8
islands = 1
backend = "inprocess"
[tiles]
side_m = 80.0
seam_generations = 40
"""


@pytest.fixture(scope="module")
def site_files(tmp_path_factory):
    root = tmp_path_factory.mktemp("two-boxes")
    z, transform = _dsm()
    dem = write_geotiff(root / "dsm.tif", z, transform, CRS)
    to_lonlat = Transformer.from_crs(CRS, "EPSG:4326", always_xy=True)
    x0, y0 = ORIGIN
    ring = [to_lonlat.transform(x, y) for x, y in [(x0, y0), (x0 + SIZE[0], y0), (x0 + SIZE[0], y0 + SIZE[1]), (x0, y0 + SIZE[1])]]
    aoi = write_geojson_polygon(root / "aoi.geojson", ring)
    return root, aoi, dem


def _job(site_files, *overrides):
    root, aoi, dem = site_files
    return job_from_text(JOB.format(aoi=aoi, dem=dem, photos=PHOTOS), path=root / "job.toml", overrides=list(overrides))


@pytest.fixture(scope="module")
def tiled(site_files):
    job = _job(site_files)
    inputs = load_inputs(job)
    grid = grid_for(job, inputs.site, inputs.scene)
    assert grid is not None
    ctx = context_for(job, inputs.site, inputs.camera, inputs.scene, inputs.problem, grid)
    return job, inputs, ctx


@pytest.fixture(scope="module")
def reference_plan(tiled):
    _, _, ctx = tiled
    return plan_tiled(ctx, PHOTOS, InProcessTasks())


@pytest.fixture(scope="module")
def ray_cluster():
    import ray

    ray.init(num_cpus=2, include_dashboard=False, _node_ip_address="127.0.0.1", log_to_driver=False)
    yield ray
    ray.shutdown()


# -- the grid, its phases and the budget ------------------------------------------------------


def test_grid_phases_never_put_neighbours_together():
    grid = tile_grid((0.0, 0.0, 1000.0, 700.0), 250.0, 45.0)
    assert (grid.rows, grid.cols) == (3, 4) and grid.width_m == 250.0 and grid.height_m == pytest.approx(700 / 3)
    # Never narrower than four reaches, where the seams of one phase would meet.
    assert (tile_grid((0.0, 0.0, 350.0, 100.0), 100.0, 45.0).cols, tile_grid((0.0, 0.0, 360.0, 100.0), 100.0, 45.0).cols) == (1, 2)
    by_cell = {(t.row, t.col): t for t in grid.tiles}
    for (r, c), t in by_cell.items():
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                other = by_cell.get((r + dr, c + dc))
                if other is not None and other is not t:
                    assert other.phase != t.phase
    # Seams of one phase are at least two reaches apart, so they never see each other's cameras.
    seams = seams_of(grid)
    assert len(seams) == 3 * 3 + 2 * 4
    for a in seams:
        for b in seams:
            if a.id < b.id and a.phase == b.phase:
                gap = max(b.box[0] - a.box[2], a.box[0] - b.box[2], b.box[1] - a.box[3], a.box[1] - b.box[3])
                assert gap >= 2 * grid.reach_m


def test_photos_are_shared_out_exactly():
    rng = np.random.default_rng(3)
    for total in (1, 7, 80, 1000):
        w = rng.random(9) * (rng.random(9) > 0.3)
        share = share_photos(total, w)
        assert share.sum() == total and np.all(share >= 0)
        assert np.all(np.abs(share - total * w / w.sum()) < 1.0)
    assert share_photos(5, [1.0, 1.0]).tolist() == [3, 2]
    assert share_photos(4, [0.0, 0.0]).tolist() == [4, 0]


def test_small_sites_are_planned_whole(site_files):
    job = _job(site_files, "tiles.side_m=200")
    inputs = load_inputs(job)
    assert grid_for(job, inputs.site, inputs.scene) is None
    off = _job(site_files, 'tiles.mode="off"')
    assert grid_for(off, inputs.site, inputs.scene) is None


def test_tiles_narrower_than_four_reaches_are_refused(site_files, tiled):
    _, inputs, _ = tiled
    job = _job(site_files, "tiles.side_m=60")
    with pytest.raises(ConfigError, match="tiles.side_m = 60 m"):
        grid_for(job, inputs.site, inputs.scene)


def test_tiled_plan_has_exactly_the_job_photos(tiled, reference_plan):
    _, inputs, ctx = tiled
    plan = reference_plan
    assert plan.genome.shape == (PHOTOS, 5)
    assert len(np.unique(plan.genome, axis=0)) == PHOTOS
    assert sum(t["photos"] for t in plan.tiles) == PHOTOS
    assert sorted(t["tile"] for t in plan.tiles) == [0, 1, 2, 3]
    assert [t["phase"] for t in plan.tiles] == [0, 1, 2, 3]
    # Every camera stands within the job's bounds, and each tile's within its own core.
    problem = inputs.problem
    assert np.all(plan.genome >= problem.lower) and np.all(plan.genome <= problem.upper)
    # Tiles planned after their neighbours saw those neighbours' cameras.
    assert plan.tiles[0]["fixed"] == 0 and all(t["fixed"] > 0 for t in plan.tiles[1:])
    assert plan.seams and all(s["after"] <= s["before"] or s["accepted"] for s in plan.seams)


# -- the same network everywhere --------------------------------------------------------------


def test_same_network_on_threads_at_any_worker_count(tiled, reference_plan):
    _, _, ctx = tiled
    for workers in (1, 2):
        runner = ThreadTasks(workers)
        try:
            plan = plan_tiled(ctx, PHOTOS, runner)
        finally:
            runner.close()
        assert np.array_equal(plan.genome, reference_plan.genome)
        assert [t["score"] for t in plan.tiles] == [t["score"] for t in reference_plan.tiles]


def test_same_network_on_ray(tiled, reference_plan, ray_cluster):
    _, _, ctx = tiled
    plan = plan_tiled(ctx, PHOTOS, RayTasks(workers=2))
    assert np.array_equal(plan.genome, reference_plan.genome)
    assert [s["after"] for s in plan.seams] == [s["after"] for s in reference_plan.seams]


def _die_once(marker: str, fn, shared, item):
    """Kill this worker process the first time it plans the tile (or seam) the marker names."""
    unit = item.tile.id if isinstance(item, TileTask) else item.seam.id + 100 if isinstance(item, SeamTask) else -1
    path = Path(marker)
    if unit == int(path.suffix[1:]) and not path.exists():
        path.write_text(str(os.getpid()))
        os._exit(1)
    return fn(shared, item)


class _KillingTasks(RayTasks):
    def __init__(self, marker: Path) -> None:
        super().__init__(workers=2, max_retries=2)
        self.marker = marker

    def map(self, fn, shared, items):
        return super().map(functools.partial(_die_once, str(self.marker), fn), shared, items)


def test_a_killed_tile_is_retried_and_gives_the_same_network(tiled, reference_plan, ray_cluster, tmp_path):
    import ray.cloudpickle

    # Ray workers do not import the test suite: send this module's helpers by value.
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    _, _, ctx = tiled
    marker = tmp_path / "killed.1"
    plan = plan_tiled(ctx, PHOTOS, _KillingTasks(marker))
    assert marker.exists() and int(marker.read_text()) != os.getpid()
    assert np.array_equal(plan.genome, reference_plan.genome)


class _Interrupted(Exception):
    pass


class _CountingTasks(InProcessTasks):
    """Runs tasks in process, counting them; raises after ``stop_after`` calls of ``map``."""

    def __init__(self, stop_after: int | None = None) -> None:
        self.stop_after, self.calls, self.items = stop_after, 0, 0

    def map(self, fn, shared, items):
        if self.stop_after is not None and self.calls >= self.stop_after:
            raise _Interrupted
        self.calls += 1
        self.items += len(items)
        return super().map(fn, shared, items)


def test_a_killed_tiled_plan_resumes_at_its_phase(tiled, reference_plan, tmp_path):
    _, _, ctx = tiled
    checkpoint = tmp_path / "checkpoint.pkl"
    with pytest.raises(_Interrupted):
        plan_tiled(ctx, PHOTOS, _CountingTasks(stop_after=3), checkpoint=checkpoint, fingerprint="job")
    # Three tile phases done: the fourth and the seams are left.
    rest = _CountingTasks()
    plan = plan_tiled(ctx, PHOTOS, rest, checkpoint=checkpoint, fingerprint="job", resume=True)
    assert np.array_equal(plan.genome, reference_plan.genome)
    assert [t["score"] for t in plan.tiles] == [t["score"] for t in reference_plan.tiles]
    assert rest.items == 1 + len(reference_plan.seams)
    with pytest.raises(ConfigError, match="different job"):
        plan_tiled(ctx, PHOTOS, rest, checkpoint=checkpoint, fingerprint="another job", resume=True)


# -- the seam pass ----------------------------------------------------------------------------


def _box_credit(inputs, poses, centre):
    """Mean reconstruction credit of the roof and wall samples of the box at ``centre``."""
    scene = inputs.scene
    x0, y0 = ORIGIN
    ev = Evaluator(scene)
    try:
        state = ev.state(poses)
        value = sample_values(state.pairs.pair_q)
    finally:
        ev.close()
    s = inputs.site.samples
    # The local frame is the AOI's UTM zone, the DSM's own.
    cx, cy = x0 + centre[0], y0 + centre[1]
    near = (np.abs(s.xyz[:, 0] - cx) <= BOX_SIDE / 2 + 0.6) & (np.abs(s.xyz[:, 1] - cy) <= BOX_SIDE / 2 + 0.6) & (s.kind != KIND_GROUND)
    per_sample = np.empty(scene.n)
    per_sample[scene.order] = value
    assert near.sum() > 50
    return float(per_sample[near].mean())


def test_a_box_on_a_tile_border_is_covered_as_well_as_one_inside(tiled, reference_plan):
    _, inputs, _ = tiled
    poses = inputs.problem.decode(reference_plan.genome)
    border = _box_credit(inputs, poses, BOXES["border"])
    inside = _box_credit(inputs, poses, BOXES["inside"])
    assert border >= 0.9 * inside, (border, inside)
    # The seam pass did it: the tiles alone left the border box short.
    seam = next(s for s in reference_plan.seams if s["vertical"] and s["row"] == 0)
    assert seam["accepted"] and seam["after"] > seam["before"]
    tiles_alone = _box_credit(inputs, inputs.problem.decode(_tiles_only(tiled)), BOXES["border"])
    assert tiles_alone < 0.9 * inside, (tiles_alone, inside)


def _tiles_only(tiled):
    _, _, ctx = tiled
    return plan_tiled(dataclasses.replace(ctx, seam_generations=0), PHOTOS, InProcessTasks()).genome


# -- the run's record -------------------------------------------------------------------------


def test_a_tiled_run_records_its_tiles_and_seams(site_files, tmp_path):
    from voar.pipeline import run_job
    from voar.store import RunStore

    job = _job(site_files, "optimizer.generations=2", "tiles.seam_generations=2", "network.photos=40")
    said: list[str] = []
    result = run_job(job, store_root=tmp_path, say=said.append)
    tiles = result.summary["tiles"]
    # A progress marker per phase, which ``voar jobs`` shows for a tiled job as for any plan.
    from voar.jobs.queue import last_progress

    marks = [line for line in said if line.startswith("voar-progress: ")]
    assert [m.split()[1] for m in marks] == [f"{k}/12" for k in range(1, 13)]
    assert last_progress("\n".join(said)) == "12/12 phases" and f"4 of 4 tiles and {len(tiles['seams'])} of 4 seams" in marks[-1]
    assert (tiles["rows"], tiles["cols"]) == (2, 2) and tiles["reach_m"] == 20.0
    assert sum(t["photos"] for t in tiles["tiles"]) == 40 == result.summary["metrics"]["photos"]
    assert result.summary["optimizer"]["stopped"] == "tiles"
    assert result.summary["optimizer"]["evaluations"] == tiles["evaluations"] > 0
    assert (result.run_dir / "tiles.png").stat().st_size > 10_000
    report = (result.run_dir / "report.html").read_text(encoding="utf-8")
    assert 'id="tiles"' in report and "Tiles and seams" in report
    store = RunStore(tmp_path)
    rows = store.sql(f"SELECT tile, phase, photos, samples FROM tiles WHERE run_id = '{result.run_id}' ORDER BY tile")
    assert rows["photos"].to_pylist() == [t["photos"] for t in tiles["tiles"]] and rows["phase"].to_pylist() == [0, 1, 2, 3]
    seams = store.sql(f"SELECT seam, accepted FROM seams WHERE run_id = '{result.run_id}'")
    assert seams.num_rows == len(tiles["seams"]) > 0


def test_a_tile_side_under_four_reaches_exits_2_and_writes_nothing(site_files, cli, tmp_path):
    root, aoi, dem = site_files
    job = root / "job.toml"
    job.write_text(JOB.format(aoi=aoi, dem=dem, photos=PHOTOS))
    store = tmp_path / "store"
    code, _, err = cli("plan", job, "--set", "tiles.side_m=60", "--set", f'store.path="{store}"')
    assert code == 2, err
    assert "tiles.side_m = 60 m is under 4 times the far limit" in err.strip().splitlines()[-1]
    assert not store.exists() or not any(store.glob(".partial-*"))
