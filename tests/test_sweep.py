"""Sweeps: parsing and expansion, runs as Ray tasks on a real local head, a killed sweep re-run.

The head comes from ``cluster/start-local.sh`` (see ``test_jobs.local_head``), one per module.
"""

from __future__ import annotations

import json
import os
import signal
from pathlib import Path

import pytest
from test_jobs import local_head, poll, run_voar

ROOT = Path(__file__).parents[1]
DEMO = ROOT / "jobs" / "demo-mill.toml"
# Runs of a few seconds: what these tests check is the sweep around them.  A coarse raster, ten
# generations, and the thesis' random start (the greedy seed would take longer than the search).
TINY = ["site.cell_m=3", "optimizer.generations=10", 'optimizer.init="random"']


@pytest.fixture(scope="module")
def head():
    with local_head(2) as (address, _):
        yield address


def write_sweep(path: Path, store: Path, vary: str, sweep: str = "", name: str = "s", sets=TINY) -> Path:
    sets = ", ".join(json.dumps(s) for s in [*sets, f'store.path="{store}"'])
    path.write_text(f'[sweep]\nname = "{name}"\njob = "{DEMO}"\n{sweep}\nset = [{sets}]\n\n[vary]\n{vary}\n')
    return path


# ------------------------------------------------------------------------------ parsing


def test_the_example_sweeps_expand_to_their_runs():
    from voar.jobs.sweep import load_sweep

    photos = load_sweep(ROOT / "jobs" / "sweep-photos.toml")
    assert photos.sweep_id == "photos" and len(photos.runs) == 20 and photos.mode == "grid"
    assert photos.runs[0].values == (("network.photos", 40), ("optimizer.seed", 1))
    assert photos.runs[-1].overrides[-2:] == ("network.photos=100", "optimizer.seed=5")
    assert photos.runs[0].overrides[0] == 'optimizer.backend="inprocess"'
    assert len({r.run_id for r in photos.runs}) == 20 and all(r.run_id.startswith("photos-") for r in photos.runs)
    assert len(load_sweep(ROOT / "jobs" / "sweep-islands.toml").runs) == 9
    crossover = load_sweep(ROOT / "jobs" / "sweep-crossover.toml")
    assert [dict(r.values) for r in crossover.runs][1] == {"optimizer.crossover": "blend", "fitness.objective": "coverage"}


def test_run_ids_follow_the_job_not_where_it_is_stored_or_run(tmp_path):
    from voar.jobs.sweep import load_sweep

    path = write_sweep(tmp_path / "s.toml", tmp_path / "a", "network.photos = [20, 30]\noptimizer.seed = [1, 2]")
    first = [r.run_id for r in load_sweep(path).runs]
    assert first == [r.run_id for r in load_sweep(path).runs]
    elsewhere = load_sweep(path, ['store.path="/elsewhere"', 'optimizer.backend="threads"'])
    assert [r.run_id for r in elsewhere.runs] == first and elsewhere.store_path == "/elsewhere"
    changed = load_sweep(path, ["optimizer.generations=11"])
    assert not set(first) & {r.run_id for r in changed.runs}
    # A dotted key or a quoted one is the same setting.
    quoted = write_sweep(tmp_path / "q.toml", tmp_path / "a", '"network.photos" = [20, 30]\n"optimizer.seed" = [1, 2]')
    assert [r.run_id for r in load_sweep(quoted).runs] == first


@pytest.mark.parametrize(
    ("vary", "sweep", "message"),
    [
        ("network.photos = [20, 30]\noptimizer.seed = [1]", 'mode = "list"', "needs the same length"),
        ("network.photos = [0]", "", "run network.photos=0"),
        ("network.photos = []", "", "non-empty list"),
        ("store.path = ['a', 'b']", "", "cannot vary"),
        ("nope.photos = [1]", "", "unknown section"),
        ("network.photos = [20]", "concurrancy = 2", "did you mean 'concurrency'?"),
        ("network.photos = [20]", 'mode = "zip"', "mode 'zip' is unknown"),
        ("network.photos = [20, 20]", "", "are the same job"),
    ],
)
def test_a_bad_sweep_file_is_one_line_and_exit_2(tmp_path, capsys, vary, sweep, message):
    path = write_sweep(tmp_path / "bad.toml", tmp_path / "store", vary, sweep)
    code, out, err = run_voar(capsys, "sweep", path, "--in-process")
    assert code == 2, err
    assert err.startswith("voar: error: ") and message in err and err.count("\n") == 1
    assert not (tmp_path / "store").exists()


def test_a_sweep_without_a_base_job_says_how_to_name_one(tmp_path, capsys):
    (tmp_path / "s.toml").write_text('[sweep]\nname = "x"\n[vary]\nnetwork.photos = [20]\n')
    code, out, err = run_voar(capsys, "sweep", tmp_path / "s.toml", "--in-process")
    assert code == 2 and "names no base job" in err
    (tmp_path / "s.toml").write_text('[sweep]\njob = "missing.toml"\n')
    code, out, err = run_voar(capsys, "sweep", tmp_path / "s.toml", "--in-process")
    assert code == 2 and "does not exist" in err


# ------------------------------------------------------------------------------ running


def test_failed_runs_are_recorded_and_redone_by_a_rerun(tmp_path, capsys):
    from voar.store import RunStore

    store = tmp_path / "store"
    # A 30-second battery cannot fly a photo: the run fails before optimising.
    path = write_sweep(tmp_path / "f.toml", store, "route.battery_min = [0.5]", name="fails")
    code, out, err = run_voar(capsys, "sweep", path, "--in-process", "--json")
    assert code == 1, err
    report = json.loads(out)
    assert (report["failed"], report["ran"]) == (1, 1) and "usable battery" in report["runs"][0]["error"]
    (row,) = RunStore(store).runs().to_pylist()
    assert row["status"] == "failed" and row["sweep_id"] == "fails" and "route.battery_min=0.5" in row["overrides"]
    code, out, err = run_voar(capsys, "sweep", path, "--in-process", "--json")
    again = json.loads(out)
    assert code == 1 and (again["ran"], again["skipped"]) == (1, 0), "a failed run is run again"
    (row2,) = RunStore(store).runs().to_pylist()
    assert row2["finished"] > row["finished"]


def test_a_killed_sweep_rerun_finishes_only_what_is_missing(head, tmp_path, capsys):
    from voar.jobs import queue
    from voar.jobs.sweep import load_sweep
    from voar.store import RunStore

    store = tmp_path / "store"
    path = write_sweep(tmp_path / "k.toml", store, "network.photos = [20, 30]\noptimizer.seed = [1, 2]", "concurrency = 2", name="kill")
    expected = {r.run_id: dict(r.values) for r in load_sweep(path).runs}
    code, out, err = run_voar(capsys, "sweep", path, "--address", head, "--detach")
    assert code == 0, err
    job_id = out.strip()
    client = queue.connect(head)

    def ok_rows():
        rows = RunStore(store).runs().to_pylist() if store.exists() else []
        return [r for r in rows if r["status"] == "ok"]

    poll(lambda: len(ok_rows()) >= 2, 180, 0.2, "two finished runs")
    driver = client.get_job_info(job_id).driver_info
    os.kill(int(driver.pid), signal.SIGKILL)
    assert queue.wait(client, job_id, timeout_s=60)["status"] == "FAILED"
    before = {r["run_id"]: r["finished"] for r in ok_rows()}
    assert 2 <= len(before) < len(expected), "the sweep was not killed midway"

    code, out, err = run_voar(capsys, "sweep", path, "--address", head, "--json")
    assert code == 0, err
    report = json.loads(out)["result"]
    assert (report["total"], report["skipped"], report["ran"], report["ok"]) == (4, len(before), 4 - len(before), 4)
    assert "running on Ray: 2 at a time" in err
    rows = {r["run_id"]: r for r in RunStore(store).runs().to_pylist()}
    assert set(rows) == set(expected) and {r["status"] for r in rows.values()} == {"ok"}
    assert {r["sweep_id"] for r in rows.values()} == {"kill"}
    for run_id, finished in before.items():
        assert rows[run_id]["finished"] == finished, "a finished run must not be run again"
    for run_id, values in expected.items():
        assert f"network.photos={values['network.photos']}" in rows[run_id]["overrides"]
        assert rows[run_id]["seed"] == values["optimizer.seed"]
    assert not list(store.glob(".partial-*")), "interrupted runs were resumed and completed"
    # Bounded concurrency: never more than two runs at once.
    spans = sorted((r["started"], r["finished"]) for r in rows.values() if r["run_id"] not in before)
    for start, _ in spans:
        assert sum(1 for s, f in spans if s <= start < f) <= 2


def test_a_tradeoff_runs_its_points_as_ray_tasks(head, tmp_path, capsys):
    """``voar tradeoff`` on a cluster: the same sweep machinery, its runs as Ray tasks."""
    from voar.store import RunStore

    store = tmp_path / "store"
    sets = sum((["--set", s] for s in [*TINY, "network.photos=20", f'store.path="{store}"']), [])
    code, out, err = run_voar(capsys, "tradeoff", DEMO, "--points", "2", "--address", head, "--json", *sets)
    assert code == 0, err
    summary = json.loads(out)
    assert "running on Ray" in err and summary["points"] == 2 and summary["front"]
    rows = RunStore(store).runs().to_pylist()
    assert len(rows) == 2 and {r["sweep_id"] for r in rows} == {summary["sweep_id"]} and {r["status"] for r in rows} == {"ok"}
    assert (store / summary["sweep_id"] / "tradeoff.png").is_file()
