"""Fewest photos for a target functional coverage: the removal choice against brute force, the
grid's photo count against a scan of every grid, and the whole search through ``voar plan``."""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import numpy as np
import pytest

from tests.test_kernels import random_poses, random_scene
from voar.cli import main
from voar.config import job_from_text
from voar.errors import ConfigError
from voar.grid import standard_grid
from voar.inputs import camera_for, grid_spec_for, site_for
from voar.kernels.evaluator import Evaluator
from voar.kernels.scene import scene_for
from voar.optimize.fewest import cheapest_removal, functional_coverage, grid_curve, step_generations
from voar.store import RunStore

DEMO = Path(__file__).parents[1] / "jobs" / "demo-mill.toml"
SMALL = [
    "site.cell_m=3",
    "network.photos=30",
    "optimizer.population=8",
    "optimizer.generations=40",
    "optimizer.islands=2",
    "optimizer.migration_interval=10",
    "network.target_step_generations=10",
    'fitness.objective="coverage"',
]


@pytest.mark.parametrize("objective", ["coverage", "thesis", "reconstruction"])
def test_the_camera_removed_is_the_one_whose_removal_costs_least(objective):
    scene, terrain = random_scene(4, objective=objective, sectors=5)
    poses = random_poses(np.random.default_rng(4), terrain, 10)
    ev = Evaluator(scene)
    scores = [ev.state(np.delete(poses, j, axis=0)).score for j in range(len(poses))]
    assert cheapest_removal(ev, poses) == int(np.argmax(scores))


def test_step_generations_default_to_a_tenth_and_at_least_fifty():
    assert step_generations(4000, None) == 400 and step_generations(200, None) == 50 and step_generations(4000, 7) == 7


@pytest.fixture(scope="module")
def small_demo():
    job = job_from_text(DEMO.read_text(), path=DEMO, overrides=SMALL)
    site, camera = site_for(job), camera_for(job)
    return job, site, camera, scene_for(site, camera, job.spec.camera, job.spec.fitness)


def test_the_grid_count_for_a_target_is_the_fewest_photos_of_any_grid_reaching_it(small_demo):
    """Against every grid the photo-count setting gives from 4 photos up to the first that
    reaches the higher target (the fewest is the first reaching it, whatever comes after)."""
    job, site, camera, scene = small_demo
    ev = Evaluator(scene)
    every: dict[int, float] = {}
    for asked in range(4, 121):
        try:
            plan = standard_grid(site, camera, grid_spec_for(job).model_copy(update={"photos": asked}), job.spec.network)
        except ConfigError:
            break
        every.setdefault(plan.n, functional_coverage(ev, plan.poses))
        if every[plan.n] >= 0.8:
            break
    for target in (0.5, 0.8):
        fewest, curve = grid_curve(site, camera, grid_spec_for(job), job.spec.network, scene, target, cap=25)
        assert fewest == min(n for n, fc in every.items() if fc >= target), target
        # The scan goes past the photos asked here; the grids both reach agree.
        shared = [row for row in curve if row["photos"] in every]
        assert len(shared) >= 5 and all(every[row["photos"]] == row["functional_coverage"] for row in shared)
    assert grid_curve(site, camera, grid_spec_for(job), job.spec.network, scene, 1.0, cap=25)[0] is None


@pytest.fixture(scope="module")
def target_run(tmp_path_factory):
    store = tmp_path_factory.mktemp("target-store")
    args = ["plan", str(DEMO), "--quiet", "--set", "network.target_fc=0.45", "--set", f'store.path="{store.as_posix()}"']
    for item in SMALL:
        args += ["--set", item]
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), pytest.raises(SystemExit) as info:
        main(args)
    result = (info.value.code, out.getvalue(), err.getvalue())
    run_dir = next(p for p in store.iterdir() if p.name.startswith("2") and p.is_dir())
    return result, store, run_dir


def test_a_target_run_takes_the_fewest_photos_holding_it(target_run):
    (code, output, err), store, run_dir = target_run
    assert code == 0, err
    summary = json.loads((run_dir / "summary.json").read_text())
    ph = summary["photos"]
    greedy = [r for r in ph["curve"] if r["source"] == "greedy"]
    optimised = [r for r in ph["curve"] if r["source"] == "optimised"]
    assert ph["reached"] and greedy[-1]["functional_coverage"] >= 0.45 > greedy[-2]["functional_coverage"]
    assert 'id="photos-figure"' in (run_dir / "report.html").read_text(encoding="utf-8")  # the curve is in the report
    # The search went down from the greedy's count one photo at a time; a network that missed
    # was optimised again at the same count (a rescue), and a rescue that missed ended it.
    assert optimised[0]["photos"] == len(greedy)
    for before, after in zip(optimised, optimised[1:]):
        held = before["functional_coverage"] >= 0.45
        assert after["photos"] == before["photos"] - 1 if held else after["photos"] == before["photos"]
    assert optimised[-1]["functional_coverage"] < 0.45 and optimised[-2]["photos"] == optimised[-1]["photos"]
    last_held = [r for r in optimised if r["functional_coverage"] >= 0.45][-1]
    assert ph["photos"] == last_held["photos"] == optimised[-1]["photos"] + 1 == summary["metrics"]["photos"] <= len(greedy)
    assert summary["metrics"]["functional_coverage"] == pytest.approx(last_held["functional_coverage"], abs=1e-12)
    assert ph["grid_photos"] == min(g["photos"] for g in ph["grid_curve"] if g["functional_coverage"] >= 0.45)
    assert f"target      {ph['photos']} photos holds 45.0% functional coverage" in output
    assert (run_dir / "photos.png").stat().st_size > 10_000
    assert len(open(run_dir / "network.csv").read().splitlines()) == ph["photos"] + 1


def test_a_target_run_stores_its_curve(target_run):
    _, store, run_dir = target_run
    s = RunStore(store)
    table = s.table("photos", run_dir.name).to_pydict()
    summary = json.loads((run_dir / "summary.json").read_text())
    assert len(table["photos"]) == len(summary["photos"]["curve"]) + len(summary["photos"]["grid_curve"])
    assert set(table["source"]) == {"greedy", "optimised", "grid"}
    row = s.run(run_dir.name)
    assert row["grid_target_photos"] == summary["photos"]["grid_photos"] and row["target_reached"] == 1


@pytest.mark.parametrize("value", ["0", "1.5", "-0.2", '"most"'])
def test_a_target_outside_0_1_is_refused_in_one_sentence(tmp_path, cli, value):
    store = tmp_path / "store"
    code, out, err = cli("plan", str(DEMO), "--set", f"network.target_fc={value}", "--set", f'store.path="{store.as_posix()}"')
    assert code == 2 and "network.target_fc" in err and "Traceback" not in err
    assert not store.exists() or not any(store.iterdir())
