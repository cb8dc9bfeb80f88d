"""`voar plan` writes every mission format; `voar export` rewrites them; `voar upload` flies one."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from pymavlink import mavwp

from voar.mission.model import Mission
from voar.store import RunStore

DEMO = Path(__file__).parents[1] / "jobs" / "demo-mill.toml"
VEHICLE = Path(__file__).parent / "mavlink_vehicle.py"
# Nadir: a DJI Ground Station .awm mission holds no gimbal setting, so the free-pitch demo skips it.
FAST = [
    "--set",
    "site.cell_m=3",
    "--set",
    "optimizer.generations=10",
    "--set",
    "network.photos=30",
    "--set",
    "route.battery_min=2.5",
    "--set",
    'network.pitch="nadir"',
]


@pytest.fixture(scope="module")
def planned(tmp_path_factory):
    """One planned run for the module; a test that rewrites its missions puts them back."""
    from voar.config import load_job
    from voar.pipeline import run_job

    store = tmp_path_factory.mktemp("store")
    result = run_job(load_job(DEMO, [s for s in FAST if s != "--set"]), store_root=store)
    summary = result.summary
    return store, summary, store / summary["run_id"] / "missions"


def test_plan_writes_every_format_for_every_sortie(planned):
    store, summary, missions = planned
    sorties = summary["route"]["sorties"]
    assert sorties >= 2
    names = {p.name for p in missions.iterdir()}
    for suffix in (".waypoints", ".plan", ".csv"):
        assert len([n for n in names if n.endswith(suffix)]) == sorties
    assert {"demo-mill.kml", "demo-mill.geojson", "mission.json", "SKIPPED.txt"} <= names
    assert any(n.endswith(".awm") for n in names)
    assert "not a WPML" in (missions / "SKIPPED.txt").read_text() or "wpml" in (missions / "SKIPPED.txt").read_text()
    mission = Mission.load(missions / "mission.json")
    loader = mavwp.MAVWPLoader()
    loader.load(str(missions / "demo-mill-sortie01.waypoints"))
    photos = len(mission.sortie(1).photos)
    shutter = [loader.wp(i) for i in range(loader.count()) if loader.wp(i).command == 2000]  # IMAGE_START_CAPTURE
    assert len(shutter) == photos
    files = RunStore(store).run(summary["run_id"])["files"]
    assert "missions/demo-mill-sortie01.plan" in files


def test_export_rewrites_one_format_and_keeps_the_others(planned, cli):
    store, summary, missions = planned
    before = {p.name: p.read_bytes() for p in missions.iterdir()}
    code, out, err = cli("export", summary["run_id"], "--store", store, "--format", "plan", "--set", 'mission.autopilot="px4"', "--json")
    assert code == 0, err
    result = json.loads(out)
    assert all(name.endswith((".plan", "mission.json")) for name in result["files"])
    after = {p.name: p.read_bytes() for p in missions.iterdir()}
    assert set(after) == set(before) - {"SKIPPED.txt"}
    plan = json.loads(after["demo-mill-sortie01.plan"])
    assert plan["mission"]["firmwareType"] == 12  # PX4
    assert after["demo-mill-sortie01.waypoints"] == before["demo-mill-sortie01.waypoints"]
    code, out, err = cli("export", summary["run_id"], "--store", store)  # every format again, as planned
    assert code == 0, err
    assert {p.name: p.read_bytes() for p in missions.iterdir()} == before


@pytest.mark.parametrize(
    "args,fragment",
    [
        (["--set", "network.photos=10"], "Only mission settings can change after planning"),
        (["--format", "shp"], "Unknown mission format 'shp'"),
        (["--format", "wpml"], "WPML"),
        (["--set", 'mission.frame="amsl"', "--format", "litchi"], "Litchi"),
    ],
)
def test_bad_exports_exit_2_and_keep_the_files(planned, cli, args, fragment):
    store, summary, missions = planned
    before = {p.name: p.read_bytes() for p in missions.iterdir()}
    code, out, err = cli("export", summary["run_id"], "--store", store, *args)
    assert code == 2 and fragment in err and "Traceback" not in err
    assert {p.name: p.read_bytes() for p in missions.iterdir()} == before
    assert not [p for p in missions.parent.iterdir() if p.name.startswith(".")]


def test_export_of_an_unknown_run_exits_2(tmp_path, cli):
    code, out, err = cli("export", "no-such-run", "--store", tmp_path)
    assert code == 2 and "no-such-run" in err


def test_upload_a_sortie_to_a_vehicle(planned, cli):
    store, summary, _ = planned
    proc = subprocess.Popen([sys.executable, str(VEHICLE)], stdout=subprocess.PIPE, text=True)
    try:
        port = int(proc.stdout.readline())
        code, out, err = cli(
            "upload", summary["run_id"], "--store", store, "--sortie", "2", "--connect", f"tcp:127.0.0.1:{port}", "--timeout", "1", "--json"
        )
    finally:
        proc.terminate()
        proc.wait(timeout=10)
        proc.stdout.close()
    assert code == 0, err
    report = json.loads(out)
    assert report["verified"] and report["sortie"] == 2 and report["items_sent"] > 10


def test_upload_to_nothing_exits_1_and_an_unknown_sortie_exits_2(planned, cli):
    store, summary, _ = planned
    code, out, err = cli("upload", summary["run_id"], "--store", store, "--sortie", "99", "--connect", "tcp:127.0.0.1:9")
    assert code == 2 and "has no sortie 99" in err
    code, out, err = cli(
        "upload",
        summary["run_id"],
        "--store",
        store,
        "--sortie",
        "1",
        "--connect",
        "udpout:127.0.0.1:9",
        "--timeout",
        "0.5",
        "--heartbeat-timeout",
        "1",
    )
    assert code == 1 and "heartbeat" in err.lower() and "Traceback" not in err


def test_audit_of_a_run_without_zones_exits_2(planned, cli):
    store, summary, _ = planned
    code, out, err = cli("audit", summary["run_id"], "--store", store)
    assert code == 2 and "planned without privacy zones" in err and "Traceback" not in err
