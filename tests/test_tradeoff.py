"""Coverage against flight time: flight time inside the search, the battery cap, the trade-off
sweep and its non-dominated front."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from voar.config import load_job
from voar.jobs.tradeoff import flight_weights, front
from voar.pipeline import run_job

DEMO = Path(__file__).parents[1] / "jobs" / "demo-mill.toml"
FAST = ["site.cell_m=3", "optimizer.generations=40", "network.photos=24", 'fitness.objective="coverage"']


def test_front_keeps_exactly_the_non_dominated_points():
    rng = np.random.default_rng(3)
    points = [
        {
            "run_id": str(k),
            "functional_coverage": float(rng.uniform(0.5, 1)),
            "flight_min": float(rng.uniform(5, 20)),
            "photos": int(rng.choice([40, 60, 80])),
        }
        for k in range(60)
    ]
    points.append(dict(points[0], run_id="copy"))  # an equal point dominates neither
    kept = front(points)
    ids = {p["run_id"] for p in kept}
    for p in points:
        beaten = any(
            q["functional_coverage"] >= p["functional_coverage"]
            and q["flight_min"] <= p["flight_min"]
            and q["photos"] <= p["photos"]
            and (q["functional_coverage"], -q["flight_min"], -q["photos"]) != (p["functional_coverage"], -p["flight_min"], -p["photos"])
            for q in points
        )
        assert (p["run_id"] in ids) == (not beaten)
    assert {"0", "copy"} <= ids or not ({"0", "copy"} & ids)
    assert [p["flight_min"] for p in kept] == sorted(p["flight_min"] for p in kept)


def test_flight_weights_start_at_coverage_alone_and_span_the_range():
    assert flight_weights(2) == [0.0, 0.01]
    w = flight_weights(6)
    assert w[0] == 0.0 and w[1] == pytest.approx(0.01) and w[-1] == pytest.approx(1.0)
    assert np.allclose(np.diff(np.log10(w[1:])), 0.5, atol=1e-4)  # two decades in four steps


def test_flight_weight_shortens_the_flight_and_runs_stay_reproducible(tmp_path):
    runs = {}
    for label, extra in (
        ("coverage", ["fitness.flight_weight=0"]),
        ("flight", ["fitness.flight_weight=1"]),
        ("flight-threads", ["fitness.flight_weight=1", 'optimizer.backend="threads"']),
    ):
        runs[label] = run_job(load_job(DEMO, [*FAST, *extra]), store_root=tmp_path / label)
    est = {k: r.summary["route"]["estimated_flight_time_s"] for k, r in runs.items()}
    assert est["flight"] < 0.97 * est["coverage"]
    assert runs["flight"].summary["route"]["flight_time_s"] < runs["coverage"].summary["route"]["flight_time_s"]
    np.testing.assert_array_equal(runs["flight"].poses, runs["flight-threads"].poses)


def test_a_flight_cap_gives_one_sortie_within_it(tmp_path):
    free = run_job(load_job(DEMO, FAST), store_root=tmp_path / "free").summary["route"]
    cap = round(0.8 * free["flight_time_s"] / 60.0, 1)
    # A fifth off the flight takes the search more than FAST's 40 generations: every photo is
    # distinct, so none can be dropped after the search to shorten it.  The crossover's disc
    # reorders a route more slowly than the line across the site (150 generations were enough
    # for the line, 300 for the disc).
    capped_job = load_job(DEMO, [*FAST, f"route.max_flight_min={cap}", "optimizer.generations=300"])
    capped = run_job(capped_job, store_root=tmp_path / "capped").summary["route"]
    assert capped["sorties"] == 1 and capped["flight_time_s"] <= cap * 60.0 and capped["max_flight_min"] == cap


def test_tradeoff_sweep_writes_a_front_of_complete_runs(tmp_path, cli):
    from voar.store import RunStore

    store = tmp_path / "runs"
    code, out, err = cli(
        "tradeoff",
        str(DEMO),
        "--points",
        "3",
        "--in-process",
        "--json",
        *sum((["--set", s] for s in FAST), []),
        "--set",
        f'store.path="{store}"',
    )
    assert code == 0, err
    summary = json.loads(out)
    assert summary["points"] == 3 and 1 <= len(summary["front"]) <= 3 and len(summary["grids"]) == 1
    for f in summary["files"]:
        assert Path(f).is_file()
    rows = {r["run_id"]: r for r in RunStore(store).runs().to_pylist()}
    assert len(rows) == 3 and all(r["status"] == "ok" and r["sweep_id"] == summary["sweep_id"] for r in rows.values())
    for p in summary["front"]:
        run_dir = store / p["run_id"]
        assert {"summary.json", "report.html", "network.parquet"} <= {f.name for f in run_dir.iterdir()}
        assert any(run_dir.glob("missions/*.waypoints"))
        assert rows[p["run_id"]]["functional_coverage"] == pytest.approx(p["functional_coverage"])
    everything = [dict(r, flight_min=r["route_flight_time_s"] / 60.0, photos=int(r["photos"])) for r in rows.values()]
    assert {p["run_id"] for p in summary["front"]} == {p["run_id"] for p in front(everything)}
    page = (store / summary["sweep_id"] / "tradeoff.html").read_text(encoding="utf-8")
    assert "data:image/png;base64," in page and summary["front"][0]["run_id"] in page
    # A second call finds every run finished and draws the same front.
    code, again, err = cli(
        "tradeoff",
        str(DEMO),
        "--points",
        "3",
        "--in-process",
        "--json",
        *sum((["--set", s] for s in FAST), []),
        "--set",
        f'store.path="{store}"',
    )
    assert code == 0 and json.loads(again)["front"] == summary["front"] and "3 already finished" in err


@pytest.mark.parametrize(
    "args, message",
    [
        (["--photos", "forty"], "is not a list of whole numbers"),
        (["--photos", "0"], "needs photo counts of at least 1"),
        (["--set", "route.max_flight_min=60"], "more than one battery gives"),
        (["--set", "fitness.flight_weight=0.5"], "is what the trade-off varies"),
        (["--photos", "30", "--set", "network.photos=20"], "is what the trade-off varies"),
    ],
)
def test_bad_tradeoff_input_exits_2_and_runs_nothing(tmp_path, cli, args, message):
    store = tmp_path / "runs"
    code, out, err = cli("tradeoff", str(DEMO), "--in-process", *args, "--set", f'store.path="{store}"')
    assert code == 2 and message in err and "Traceback" not in err
    assert not store.exists()


def test_a_missing_job_file_exits_2(tmp_path, cli):
    code, out, err = cli("tradeoff", str(tmp_path / "nope.toml"), "--in-process")
    assert code == 2 and "does not exist" in err
