"""The ``voar`` command: good runs on real files, and bad inputs that exit 2 and write nothing."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from affine import Affine
from conftest import DATA, write_geojson_polygon, write_geotiff, write_job
from pyproj import Transformer

from voar.site.demo import _data_file

MINNESOTA_DEM = _data_file("dem_minnesota_lidar_1m_epsg26915.tif")
CENTRE = (-111.855, 39.957)


def _utm_dem(path, half=150.0, value=1500.0, nodata=None, crs="EPSG:32612", offset=(0.0, 0.0)):
    cx, cy = Transformer.from_crs("EPSG:4326", "EPSG:32612", always_xy=True).transform(*CENTRE)
    n = int(2 * half)
    transform = Affine(1.0, 0, cx - half + offset[0], 0, -1.0, cy + half + offset[1])
    z = np.full((n, n), value, np.float32)
    return write_geotiff(path, z, transform, crs, nodata=nodata)


def _aoi_ring(d=0.0005, dx=0.0):
    lon, lat = CENTRE
    return [(lon - d + dx, lat - d), (lon + d + dx, lat - d), (lon + d + dx, lat + d), (lon - d + dx, lat + d)]


def _job(tmp_path, site_lines: str, extra: str = "") -> Path:
    store = tmp_path / "store"
    return write_job(tmp_path / "job.toml", f'[site]\n{site_lines}\n{extra}\n[store]\npath = "{store}"\n')


def _assert_user_error(code, out, err, fragment, tmp_path):
    assert code == 2, (out, err)
    # Progress lines may come first; the error is one line, the last.
    errors = [line for line in err.strip().splitlines() if line.startswith("voar: error: ")]
    assert len(errors) == 1 and err.strip().splitlines()[-1] == errors[0], err
    assert "Traceback" not in err
    assert fragment in errors[0], errors[0]
    assert errors[0].endswith((".", "?")), errors[0]
    store = tmp_path / "store"
    assert not store.exists() or not any(store.iterdir()), "a failed run left files behind"


def _bad_inputs(tmp_path):
    """(name, argv builder, expected message fragment) for each bad input."""
    good_dem = lambda: _utm_dem(tmp_path / "dem.tif")  # noqa: E731
    good_aoi = lambda: write_geojson_polygon(tmp_path / "aoi.geojson", _aoi_ring())  # noqa: E731

    def job_with(aoi: Path, dem: Path | str, extra=""):
        return ["plan", _job(tmp_path, f'aoi = "{aoi}"\ndem = "{dem}"', extra)]

    def text_file(name, text):
        p = tmp_path / name
        p.write_text(text)
        return p

    return {
        "missing job file": (lambda: ["plan", tmp_path / "nope.toml"], "does not exist"),
        "bad toml": (lambda: ["plan", text_file("bad.toml", "[site\ndemo = 1")], "is not valid TOML"),
        "unknown key": (lambda: ["plan", _job(tmp_path, 'demo = "tintic-mill"\ncel_m = 2')], "unknown key 'cel_m' in section [site]"),
        "negative cell size": (
            lambda: ["plan", _job(tmp_path, 'demo = "tintic-mill"'), "--set", "site.cell_m=-1"],
            "site.cell_m is invalid",
        ),
        "negative parallax": (
            lambda: ["plan", _job(tmp_path, 'demo = "tintic-mill"'), "--set", "fitness.min_parallax_deg=-5"],
            "fitness.min_parallax_deg is invalid",
        ),
        "unknown camera": (
            lambda: ["plan", _job(tmp_path, 'demo = "tintic-mill"', '[camera]\nmodel = "gopro-hero9"')],
            "Unknown camera 'gopro-hero9'",
        ),
        "zero focal length": (
            lambda: [
                "plan",
                _job(
                    tmp_path,
                    'demo = "tintic-mill"',
                    "[camera.custom]\nsensor_w_mm = 6.2\nsensor_h_mm = 4.65\nfocal_mm = 0\nimage_w_px = 4000\nimage_h_px = 3000",
                ),
            ],
            "focal_mm",
        ),
        "unknown built-in site": (lambda: ["plan", _job(tmp_path, 'demo = "tintic-mil"')], "did you mean 'tintic-mill'"),
        "bad --set syntax": (lambda: ["plan", _job(tmp_path, 'demo = "tintic-mill"'), "--set", "photos=3"], "section.key=value"),
        "missing AOI file": (lambda: job_with(tmp_path / "none.kml", good_dem()), "does not exist"),
        "missing DEM file": (lambda: job_with(good_aoi(), tmp_path / "none.tif"), "does not exist"),
        "DEM not a raster": (lambda: job_with(good_aoi(), text_file("fake.tif", "not a tiff")), "is not a raster"),
        "DEM without CRS": (lambda: job_with(good_aoi(), _utm_dem(tmp_path / "nocrs.tif", crs=None)), "no coordinate reference system"),
        "AOI outside DEM": (
            lambda: job_with(write_geojson_polygon(tmp_path / "far.geojson", _aoi_ring(dx=0.05)), good_dem()),
            "does not overlap",
        ),
        "AOI partly outside DEM": (
            lambda: job_with(write_geojson_polygon(tmp_path / "part.geojson", _aoi_ring(dx=0.0015)), good_dem()),
            "covers only",
        ),
        "all nodata": (lambda: job_with(good_aoi(), _utm_dem(tmp_path / "nodata.tif", value=-9999, nodata=-9999)), "only nodata"),
        "empty KML": (lambda: job_with(text_file("empty.kml", ""), good_dem()), "is empty"),
        "KML without polygon": (
            lambda: job_with(
                text_file(
                    "pin.kml",
                    '<kml xmlns="http://www.opengis.net/kml/2.2"><Placemark><name>pin</name><Point><coordinates>-111.855,39.957,0</coordinates></Point></Placemark></kml>',
                ),
                good_dem(),
            ),
            "has no polygon",
        ),
        "self-intersecting polygon": (
            lambda: job_with(
                write_geojson_polygon(
                    tmp_path / "bowtie.geojson", [(-111.856, 39.956), (-111.854, 39.958), (-111.854, 39.956), (-111.856, 39.958)]
                ),
                good_dem(),
            ),
            "Self-intersection",
        ),
        "GeoJSON point": (
            lambda: job_with(text_file("pt.geojson", json.dumps({"type": "Point", "coordinates": list(CENTRE)})), good_dem()),
            "has no polygon",
        ),
        "near above far": (lambda: ["plan", _job(tmp_path, 'demo = "tintic-mill"', "[camera]\nnear_m = 60")], "near_m"),
    }


BAD = list(_bad_inputs(Path("/unused")).keys())


@pytest.mark.parametrize("case", BAD)
def test_bad_input_exits_2_with_one_sentence_and_writes_nothing(tmp_path, cli, case):
    make_args, fragment = _bad_inputs(tmp_path)[case]
    code, out, err = cli(*make_args())
    _assert_user_error(code, out, err, fragment, tmp_path)


def test_at_least_fifteen_bad_inputs_are_covered():
    assert len(BAD) >= 15


def test_site_command_on_real_files(tmp_path, cli):
    job = write_job(tmp_path / "mn.toml", f'[site]\naoi = "{DATA / "aoi_minnesota.kml"}"\ndem = "{MINNESOTA_DEM}"\n')
    code, out, err = cli("site", job, "--plot", tmp_path / "mn.png", "--json")
    assert code == 0, err
    summary = json.loads(out)
    assert summary["crs"] == "EPSG:32615"
    assert 379 < summary["height_range_m"][0] < summary["height_range_m"][1] < 411
    assert summary["samples_by_kind"]["ground"] > 50_000
    assert (tmp_path / "mn.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_relative_paths_in_a_job_are_relative_to_it(tmp_path, cli, monkeypatch):
    (tmp_path / "inputs").mkdir()
    (tmp_path / "inputs" / "aoi.kml").write_bytes((DATA / "aoi_minnesota.kml").read_bytes())
    (tmp_path / "inputs" / "dem.tif").write_bytes(Path(MINNESOTA_DEM).read_bytes())
    (tmp_path / "jobs").mkdir()
    job = write_job(tmp_path / "jobs" / "j.toml", '[site]\naoi = "../inputs/aoi.kml"\ndem = "../inputs/dem.tif"\n')
    monkeypatch.chdir(Path("/"))
    code, out, err = cli("site", job)
    assert code == 0, err
    assert "EPSG:32615" in out


def test_demo_writes_a_run_directory(tmp_path, cli, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out, err = cli(
        "demo", "--quiet", "--json", "--set", "optimizer.generations=10", "--set", "site.cell_m=3", "--set", "network.photos=30"
    )
    assert code == 0, err
    summary = json.loads(out)
    run_dir = Path(summary["run_dir"])
    assert run_dir.is_dir() and run_dir.parent == Path("runs")
    expected = {
        "job.toml",
        "overrides.json",
        "summary.json",
        "checkpoint.pkl",
        "history.parquet",
        "network.parquet",
        "network.csv",
        "grid.csv",
        "site.png",
        "coverage.png",
        "grid-coverage.png",
        "convergence.png",
        "network3d.png",
        "route3d.png",
        "route-plan.png",
        "profile.png",
        "missions",
        "report.html",
    }
    assert {p.name for p in run_dir.iterdir()} == expected
    missions = {p.suffix for p in (run_dir / "missions").iterdir()}
    assert missions == {".json", ".waypoints", ".plan", ".csv", ".kml", ".geojson", ".txt"}
    assert "wpml" in summary["missions_skipped"]  # the thesis' GoPro on a Phantom 2 is no DJI WPML aircraft
    assert "gimbal" in summary["missions_skipped"]["awm"]  # the demo's pitch is free; DJI Ground Station holds one
    assert summary["site"]["crs"] == "EPSG:32612"
    assert summary["optimizer"]["generations"] == 10
    assert 0 < summary["metrics"]["functional_coverage"] <= 1
    assert summary["versions"]["numba"] and summary["seed"] == 1
    assert not [p for p in Path("runs").iterdir() if p.name.startswith(".")], "temporary files left"


def test_cameras_lists_the_catalog(cli):
    code, out, err = cli("cameras", "--json")
    assert code == 0
    rows = {r["name"]: r for r in json.loads(out)}
    assert {"gopro-hero3-black-12mp", "nikon-d7100-35mm", "dji-phantom-4-rtk"} <= set(rows)
    assert rows["dji-phantom-4-rtk"]["distance_1cm_m"] == pytest.approx(36.5, abs=0.2)


def test_sites_lists_the_builtin_sites(cli):
    code, out, err = cli("sites")
    assert code == 0, err
    for name in ("tintic-mill", "minnesota-lidar", "amsterdam-ahn3", "jacksboro-srtm"):
        assert name in out


def test_usage_error_exits_2(cli):
    code, out, err = cli("plan")
    assert code == 2
    assert "Missing argument" in err


def test_a_plan_leads_with_the_objective_it_optimised(tmp_path, cli, monkeypatch):
    """The summary's first line names the objective and, under the reconstruction objective,
    its prediction per surface class beside functional coverage; the report leads with it too,
    and its convergence figure draws the score the islands recorded."""
    import pyarrow.parquet as pq

    from voar.report.figures import convergence

    monkeypatch.chdir(tmp_path)
    small = ["--set", "optimizer.generations=4", "--set", "site.cell_m=3", "--set", "network.photos=12"]
    code, out, err = cli("demo", "--quiet", *small)
    assert code == 0, err
    lines = out.splitlines()
    first = lines[0]
    assert first.startswith("optimised   the reconstruction objective, score ")
    assert re.search(r"predicted reconstructable ground \d+\.\d%, roofs \d+\.\d%, walls \d+\.\d%; functional coverage \d+\.\d%$", first)
    assert "4 of at most 4 generations (ran to the generation cap)" in out
    table = [line.split()[0] for line in lines if re.match(r"  \S", line)]
    # Each class's predicted completeness, then its predicted error.
    assert table[:8] == ["score", "ground", "ground", "roofs", "roofs", "walls", "walls", "functional"]
    assert re.search(r"  walls predicted error, median +\d+\.\d cm +(\d+\.\d cm|-)\n", out)
    run_dir = Path(lines[-1].split(" -> ")[1])
    page = (run_dir / "report.html").read_text(encoding="utf-8")
    lead = page[page.index('id="summary"') :]
    assert lead.index("Optimised for the reconstruction objective") < lead.index("ground reconstructable")
    history = pq.read_table(run_dir / "history.parquet")
    fig = convergence(history, "reconstruction objective")
    assert list(fig.data[0].y) == history.column("best").to_pylist()
    assert "reconstruction objective" in fig.layout.yaxis.title.text

    code, out, err = cli("demo", "--quiet", *small, "--set", 'fitness.objective="coverage"', "--set", 'optimizer.method="greedy"')
    assert code == 0, err
    assert out.splitlines()[0].startswith("optimised   the coverage objective, score ")
    assert "reconstructable ground" not in out.splitlines()[0]
