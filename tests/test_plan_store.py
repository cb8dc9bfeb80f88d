"""`voar plan` end to end into the run store: route, sorties, store rows, `voar runs` / `voar show`."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

DEMO = Path(__file__).parents[1] / "jobs" / "demo-mill.toml"
FAST = ["--set", "site.cell_m=3", "--set", "optimizer.generations=10", "--set", "network.photos=30"]


@pytest.fixture(scope="module")
def planned(tmp_path_factory):
    """One plan for the module's tests, which only read its store (or leave it as it was)."""
    from conftest import run_cli_module

    store = tmp_path_factory.mktemp("planned") / "store"
    code, out, err = run_cli_module(
        ["plan", DEMO, "--quiet", "--json", *FAST, "--set", f'store.path="{store}"', "--set", "route.battery_min=2.5"]
    )
    assert code == 0, err
    return store, json.loads(out)


def test_plan_routes_into_sorties_and_records_the_run(planned, cli):
    store, summary = planned
    route = summary["route"]
    assert route["sorties"] >= 2  # 2.5-minute batteries cannot fly 30 photos at once
    assert route["min_clearance_m"] >= 5.0 - 1e-6
    assert route["flight_time_s"] > 0 and summary["grid"]["route"]["flight_time_s"] > 0
    assert route["aircraft"] == "DJI Phantom 2" and 0 < route["photos_on_the_move"] <= 30  # the demo camera's aircraft
    run_dir = Path(summary["run_dir"])
    for name in ("route3d.png", "route-plan.png", "profile.png"):
        assert (run_dir / name).read_bytes()[:4] == b"\x89PNG"

    from voar.store import RunStore

    rs = RunStore(store)
    row = rs.run(summary["run_id"])
    assert row["status"] == "ok" and row["seed"] == 1
    assert row["functional_coverage"] == pytest.approx(summary["metrics"]["functional_coverage"])
    waypoints = rs.table("waypoints", summary["run_id"])
    assert waypoints.num_rows == 30
    assert sorted(waypoints.column("camera").to_pylist()) == list(range(30))
    cameras = rs.table("cameras", summary["run_id"]).to_pandas()[["x", "y", "z", "yaw_deg", "pitch_deg"]]
    assert len(cameras) == 30 and not cameras.duplicated().any()  # the photos asked, each distinct
    assert rs.table("coverage", summary["run_id"]).num_rows == summary["site"]["samples"]

    code, out, err = cli("runs", "--store", store, "--json")
    assert code == 0 and json.loads(out)[0]["run_id"] == summary["run_id"]
    code, out, err = cli("runs", "--store", store, "--sql", "select sortie, count(*) as n from waypoints group by sortie order by sortie")
    assert code == 0 and "sortie" in out
    code, out, err = cli("show", summary["run_id"], "--store", store)
    assert code == 0 and summary["run_id"] in out


def test_infeasible_battery_fails_before_optimising_and_leaves_the_store_alone(planned, cli):
    store, summary = planned
    before = sorted(p.name for p in store.rglob("*"))
    code, out, err = cli("plan", DEMO, "--quiet", *FAST, "--set", f'store.path="{store}"', "--set", "route.battery_min=0.5")
    assert code == 2
    assert "usable battery" in err.strip().splitlines()[-1]
    assert sorted(p.name for p in store.rglob("*")) == before


def test_unknown_run_and_bad_sql_exit_2(planned, cli):
    store, summary = planned
    code, out, err = cli("show", "nope", "--store", store)
    assert code == 2 and "voar: error:" in err
    code, out, err = cli("runs", "--store", store, "--sql", "select * from nowhere")
    assert code == 2 and "SQL query failed" in err


def test_a_route_that_fails_after_optimising_is_recorded_as_failed(tmp_path, cli):
    store = tmp_path / "store"
    # A clearance above the photo heights lifts every leg; over the hillside that breaks the ceiling.
    args = [
        "plan",
        DEMO,
        "--quiet",
        *FAST,
        "--set",
        f'store.path="{store}"',
        "--set",
        "route.min_clearance_m=35",
        "--set",
        "network.ceiling_agl_m=40",
    ]
    code, out, err = cli(*args)
    assert code == 2 and "ceiling" in err.strip().splitlines()[-1]
    from voar.store import RunStore

    rows = RunStore(store).runs().to_pylist()
    assert [r["status"] for r in rows] == ["failed"] and "ceiling" in rows[0]["error"]
    assert [p.name for p in store.iterdir()] == ["tables"], "no run directory or partial directory may be left"
