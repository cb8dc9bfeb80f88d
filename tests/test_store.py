"""The Parquet run store: real pyarrow files in tmp_path, queried with real DuckDB."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from voar.errors import StoreError, VoarError
from voar.store import RUN_COLUMNS, RunStore

T0 = datetime(2024, 5, 1, 12, 0, tzinfo=UTC)


def make_run(run_id, minutes=0, **extra):
    run = {
        "run_id": run_id,
        "job_name": "mill",
        "job_toml": '[site]\ndemo = "mill"\n',
        "overrides": ["network.photos=40"],
        "seed": 7,
        "versions": {"voar": "0.1.0", "pyarrow": pa.__version__},
        "host": "test-host",
        "started": T0 + timedelta(minutes=minutes),
        "finished": T0 + timedelta(minutes=minutes + 1),
        "metrics": {"coverage": 0.9, "functional_coverage": 0.7},
        "timings": {"optimise": 1.5},
        "files": {"plan": "mission.plan"},
    }
    run.update(extra)
    return run


def waypoints(n, sortie=1):
    return {
        "sortie": [sortie] * n,
        "sequence": list(range(n)),
        "lat": [40.0 + i * 1e-4 for i in range(n)],
        "lon": [-111.0] * n,
        "alt_m": [60.0] * n,
    }


def leftovers(root: Path):
    """Temporary or hidden files anywhere under the store."""
    return [p for p in root.rglob("*") if p.name.startswith(".") or p.suffix == ".tmp"]


@pytest.fixture
def store(tmp_path):
    return RunStore(tmp_path / "runs")


def test_schema_evolution_nulls_and_order(store):
    store.record(make_run("b-run", minutes=5, metrics={"coverage": 0.8, "flight_time_s": 600.0}))
    store.record(make_run("a-run", minutes=0))
    runs = store.runs()
    assert runs["run_id"].to_pylist() == ["a-run", "b-run"]  # sorted by started, not by id
    assert list(runs.column_names[: len(RUN_COLUMNS)]) == list(RUN_COLUMNS)
    rows = {r["run_id"]: r for r in runs.to_pylist()}
    assert rows["a-run"]["flight_time_s"] is None and rows["a-run"]["functional_coverage"] == 0.7
    assert rows["b-run"]["functional_coverage"] is None and rows["b-run"]["flight_time_s"] == 600.0
    assert runs.schema.field("flight_time_s").type == pa.float64()
    assert rows["a-run"]["overrides"] == ["network.photos=40"] and rows["a-run"]["status"] == "ok"

    one = store.run("b-run")
    assert one["versions"]["voar"] == "0.1.0" and one["files"] == {"plan": "mission.plan"}
    assert one["started"] == T0 + timedelta(minutes=5)
    assert "functional_coverage" not in one  # only the metrics that run recorded
    assert store.finished("a-run") and not store.finished("nope")


def test_tables_round_trip(store):
    cams = pa.table({"x": [1.0, 2.0], "y": [3.0, 4.0], "yaw_deg": [0.0, 90.0]})
    store.record(make_run("r1"), {"waypoints": waypoints(3), "cameras": cams, "generations": {"gen": [0, 1], "best": [1.0, 2.0]}})
    store.record(make_run("r2", minutes=1), {"waypoints": waypoints(2, sortie=2)})

    got = store.table("cameras", "r1")
    assert got.column_names == ["run_id", "x", "y", "yaw_deg"]
    assert got.drop_columns(["run_id"]).equals(cams)
    assert set(got["run_id"].to_pylist()) == {"r1"}
    wp = store.table("waypoints")
    assert wp.num_rows == 5 and wp["run_id"].to_pylist() == ["r1"] * 3 + ["r2"] * 2
    assert store.table("cameras", "r2").num_rows == 0  # known run, no rows of that table
    assert store.table("coverage").num_rows == 0
    assert store.table("generations")["best"].to_pylist() == [1.0, 2.0]
    with pytest.raises(StoreError, match="no table 'sorties'"):
        store.table("sorties")


def test_sql_counts_and_joins(store):
    store.record(make_run("r1"), {"waypoints": waypoints(3)})
    store.record(make_run("r2", minutes=1, metrics={"coverage": 0.5, "flight_time_s": 42.0}), {"waypoints": waypoints(2)})
    store.record_failure(make_run("r3", minutes=2, metrics={}), "battery too small")

    assert store.sql("select count(*) as n from runs where status='ok'")["n"].to_pylist() == [2]
    joined = store.sql(
        "select r.run_id, count(*) as n, max(r.coverage) as cov from runs r join waypoints w using (run_id) group by r.run_id order by r.run_id"
    )
    assert joined.to_pylist() == [{"run_id": "r1", "n": 3, "cov": 0.9}, {"run_id": "r2", "n": 2, "cov": 0.5}]
    assert store.sql("select flight_time_s from runs order by run_id")["flight_time_s"].to_pylist() == [None, 42.0, None]
    assert store.sql("select count(*) as n from coverage")["n"].to_pylist() == [0]  # empty table still a view


def test_record_failure_keeps_earlier_runs(store):
    store.record(make_run("good"), {"waypoints": waypoints(3)})
    before = store.table("waypoints")
    store.record_failure({"run_id": "bad", "job_name": "mill", "started": T0 + timedelta(hours=1)}, "InfeasibleMission: battery too small")
    runs = {r["run_id"]: r for r in store.runs().to_pylist()}
    assert runs["good"]["status"] == "ok" and runs["bad"]["status"] == "failed"
    assert runs["bad"]["error"].startswith("InfeasibleMission")
    assert store.table("waypoints").equals(before)
    assert not store.finished("bad")

    # A re-run after the failure replaces that run's row.
    store.record(make_run("bad", minutes=90), {"waypoints": waypoints(1)})
    assert store.run("bad")["status"] == "ok" and store.run("bad")["error"] is None
    assert store.finished("bad") and store.runs().num_rows == 2


def test_rerecord_replaces_stale_tables(store):
    store.record(make_run("r1"), {"waypoints": waypoints(3), "cameras": {"x": [1.0]}})
    store.record(make_run("r1"), {"waypoints": waypoints(1)})
    assert store.table("waypoints").num_rows == 1
    assert store.table("cameras").num_rows == 0


def test_crash_during_record_leaves_nothing(store, monkeypatch):
    store.record(make_run("first"), {"waypoints": waypoints(2)})
    snapshot = sorted(p.relative_to(store.root) for p in store.root.rglob("*"))

    with pytest.raises(ValueError, match="ragged|length|cannot be converted"):
        store.record(make_run("second"), {"waypoints": waypoints(2), "cameras": {"x": [1.0, 2.0], "y": [1.0]}})

    # Conversion succeeds but writing the second table dies mid-record.
    real = pq.write_table
    calls = []

    def flaky(table, where, *args, **kwargs):
        calls.append(where)
        if len(calls) == 2:
            raise RuntimeError("disk vanished")
        return real(table, where, *args, **kwargs)

    monkeypatch.setattr(pq, "write_table", flaky)
    with pytest.raises(RuntimeError, match="disk vanished"):
        store.record(make_run("second"), {"waypoints": waypoints(2), "cameras": {"x": [1.0]}})
    monkeypatch.undo()

    assert store.runs()["run_id"].to_pylist() == ["first"]
    assert store.table("waypoints")["run_id"].to_pylist() == ["first", "first"]
    assert leftovers(store.root) == []
    after = sorted(p.relative_to(store.root) for p in store.root.rglob("*") if p.is_file())
    assert after == [p for p in snapshot if (store.root / p).is_file()]
    assert store.sql("select count(*) as n from runs")["n"].to_pylist() == [1]


def test_unknown_run_suggests_close_ids(store):
    with pytest.raises(StoreError, match="holds no runs"):
        store.run("anything")
    store.record(make_run("20240501T120000Z-mill-a1b2c3"))
    store.record(make_run("20240501T130000Z-mill-d4e5f6", minutes=60))
    with pytest.raises(StoreError, match="did you mean '20240501T120000Z-mill-a1b2c3'") as info:
        store.run("20240501T120000Z-mill-a1b2c4")
    assert isinstance(info.value, OSError) and isinstance(info.value, VoarError)
    with pytest.raises(StoreError, match="d4e5f6"):
        store.table("waypoints", "d4e5f6x")


def test_bad_sql_is_store_error(store):
    store.record(make_run("r1"))
    with pytest.raises(StoreError, match="(?i)syntax error"):
        store.sql("selec * from runs")
    with pytest.raises(StoreError, match="nope"):
        store.sql("select * from nope")


def test_root_that_is_a_file(tmp_path):
    path = tmp_path / "runs"
    path.write_text("not a store")
    with pytest.raises(StoreError, match="is a file"):
        RunStore(path)


def test_corrupt_file_is_store_error(store):
    store.record(make_run("r1"), {"waypoints": waypoints(2)})
    (store.root / "tables" / "waypoints" / "r1.parquet").write_bytes(b"PAR1 garbage")
    with pytest.raises(StoreError, match="corrupt"):
        store.table("waypoints")
    assert store.run("r1")["run_id"] == "r1"


def test_empty_store_reads_empty(tmp_path):
    store = RunStore(tmp_path / "nowhere")
    assert store.runs().num_rows == 0
    assert store.runs().column_names == list(RUN_COLUMNS)
    assert store.sql("select count(*) as n from runs")["n"].to_pylist() == [0]
    assert not (tmp_path / "nowhere").exists()


def test_bad_run_dicts_are_caller_bugs(store):
    with pytest.raises(ValueError, match="Unknown run field"):
        store.record(make_run("r1", metricz={}))
    with pytest.raises(ValueError, match="not usable as a file name"):
        store.record(make_run("../escape"))
    with pytest.raises(TypeError, match="not a number"):
        store.record(make_run("r1", metrics={"coverage": "high"}))
    assert store.runs().num_rows == 0
