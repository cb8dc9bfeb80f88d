"""Job spec: TOML validation, unknown keys, --set overrides, relative paths."""

from __future__ import annotations

import pytest

from voar.config import apply_override, job_from_text, load_job
from voar.errors import ConfigError

MINIMAL = '[site]\ndemo = "tintic-mill"\n'


def test_defaults_follow_the_thesis():
    spec = job_from_text(MINIMAL).spec
    assert spec.network.photos == 80
    assert spec.optimizer.generations == 4000
    # Not the thesis' 20 per island: one island of 40 beat two of 20 at equal evaluations.
    assert spec.optimizer.islands == 1 and spec.optimizer.population == 40
    assert spec.optimizer.init == "greedy" and spec.fitness.min_parallax_deg == 5.0
    assert spec.fitness.sectors == 5 and spec.fitness.min_views == 3
    assert spec.network.ceiling_agl_m == 120.0
    assert spec.camera.near_m == 2.0 and spec.camera.far_m == 45.0


def test_overrides_are_typed_and_validated():
    job = job_from_text(MINIMAL, overrides=["network.photos=60", "camera.model=dji-phantom-4-rtk", "site.cell_m=3"])
    assert job.spec.network.photos == 60
    assert job.spec.camera.model == "dji-phantom-4-rtk"
    assert job.spec.site.cell_m == 3.0
    with pytest.raises(ConfigError, match=r"network\.photos is invalid"):
        job_from_text(MINIMAL, overrides=["network.photos=many"])


def test_override_into_a_nested_table():
    text = MINIMAL + "[camera.custom]\nsensor_w_mm = 6.2\nsensor_h_mm = 4.65\nfocal_mm = 2.77\nimage_w_px = 4000\nimage_h_px = 3000\n"
    job = job_from_text(text, overrides=["camera.custom.focal_mm=5.4"])
    assert job.spec.camera.custom.focal_mm == 5.4


@pytest.mark.parametrize(
    "item, fragment",
    [
        ("photos=3", "not of the form section.key=value"),
        ("network.photos", "not of the form"),
        ("netwrk.photos=3", "unknown section [netwrk]: did you mean 'network'?"),
    ],
)
def test_bad_override_syntax(item, fragment):
    with pytest.raises(ConfigError) as info:
        apply_override({}, item)
    assert fragment in str(info.value)


def test_unknown_key_names_key_and_section():
    with pytest.raises(ConfigError) as info:
        job_from_text(MINIMAL + "[network]\nphotoz = 3\n")
    msg = str(info.value)
    assert "unknown key 'photoz' in section [network]" in msg and "did you mean 'photos'" in msg


def test_unknown_section():
    with pytest.raises(ConfigError, match="unknown section or key 'cameras'"):
        job_from_text(MINIMAL + "[cameras]\nmodel = 'x'\n")


def test_site_needs_exactly_one_source():
    with pytest.raises(ConfigError, match="site.demo"):
        job_from_text("[site]\ncell_m = 1\n")
    with pytest.raises(ConfigError, match="not both"):
        job_from_text('[site]\ndemo = "tintic-mill"\naoi = "a.kml"\ndem = "d.tif"\n')


def test_cross_field_ranges():
    with pytest.raises(ConfigError, match="min_agl_m"):
        job_from_text(MINIMAL, overrides=["network.min_agl_m=50", "network.max_agl_m=40"])
    with pytest.raises(ConfigError, match="near_m"):
        job_from_text(MINIMAL, overrides=["camera.near_m=50"])
    with pytest.raises(ConfigError, match="ceiling"):
        job_from_text(MINIMAL, overrides=["network.max_agl_m=150"])


def test_relative_paths_follow_the_job_file(tmp_path):
    sub = tmp_path / "jobs"
    sub.mkdir()
    job_path = sub / "j.toml"
    job_path.write_text('[site]\naoi = "../data/aoi.kml"\ndem = "https://example.invalid/dem.tif"\n')
    job = load_job(job_path)
    assert job.resolve(job.spec.site.aoi) == str((tmp_path / "data" / "aoi.kml").resolve())
    assert job.resolve(job.spec.site.dem) == "https://example.invalid/dem.tif"


def test_bad_toml_and_missing_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[site\n")
    with pytest.raises(ConfigError, match="is not valid TOML"):
        load_job(bad)
    with pytest.raises(ConfigError, match="does not exist"):
        load_job(tmp_path / "nope.toml")


def test_the_demo_job_is_valid():
    from pathlib import Path

    job = load_job(Path(__file__).parents[1] / "jobs" / "demo-mill.toml")
    assert job.spec.site.demo == "tintic-mill"


def test_the_crossovers_disc_defaults_to_the_cameras_reach(tmp_path):
    job = tmp_path / "job.toml"
    job.write_text('[site]\ndemo = "tintic-mill"\n[camera]\nfar_m = 60.0\n', encoding="utf-8")
    assert load_job(job).spec.optimizer.exchange_radius_m == 60.0
    assert load_job(job, ["camera.far_m=30"]).spec.optimizer.exchange_radius_m == 30.0
    assert load_job(job, ["optimizer.exchange_radius_m=0"]).spec.optimizer.exchange_radius_m == 0.0


def test_the_gsd_asked_sets_the_far_limit_and_the_grids_height(tmp_path):
    from voar.camera import get_camera
    from voar.grid import standard_grid
    from voar.inputs import camera_for, grid_spec_for, site_for

    job = load_job_text(tmp_path, '[site]\ndemo = "tintic-mill"\n[camera]\nmodel = "dji-phantom-4-rtk"\n[network]\ngsd_cm = 2.0\n')
    camera = get_camera("dji-phantom-4-rtk")
    # 2 cm/px is pixel pitch x distance / focal length: the far limit is where it is reached.
    expected = 0.02 * camera.focal_mm / camera.pixel_pitch_mm
    assert job.spec.camera.far_m == pytest.approx(expected)
    assert job.spec.optimizer.exchange_radius_m == pytest.approx(expected)
    grid = standard_grid(site_for(job), camera_for(job), grid_spec_for(job), job.spec.network)
    assert grid.altitude_agl_m == pytest.approx(expected)
    assert camera.gsd_m(grid.altitude_agl_m) == pytest.approx(0.02)
    # A far limit given as well caps it; a far limit the GSD puts before near is refused.
    capped = load_job_text(tmp_path, '[site]\ndemo = "tintic-mill"\n[camera]\nfar_m = 30.0\n[network]\ngsd_cm = 10.0\n')
    assert capped.spec.camera.far_m == 30.0
    with pytest.raises(ConfigError, match=r"network\.gsd_cm = 0\.01 puts the far limit at 0\.\d+ m, not beyond camera\.near_m"):
        load_job_text(tmp_path, '[site]\ndemo = "tintic-mill"\n[network]\ngsd_cm = 0.01\n')
    # An unknown camera is said once, as without a GSD.
    with pytest.raises(ConfigError, match=r"Unknown camera 'no-such-cam'.*custom camera\.$"):
        load_job_text(tmp_path, '[site]\ndemo = "tintic-mill"\n[camera]\nmodel = "no-such-cam"\n[network]\ngsd_cm = 2\n')


def load_job_text(tmp_path, text):
    path = tmp_path / "job.toml"
    path.write_text(text, encoding="utf-8")
    return load_job(path)
