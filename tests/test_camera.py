"""Camera intrinsics, GSD <-> distance (thesis eq. 3.1), the catalog and its validation."""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pytest

from voar.camera import (
    CATALOG,
    PITCH_MAX_LIMIT_DEG,
    PITCH_MIN_LIMIT_DEG,
    Camera,
    custom_camera,
    get_camera,
    list_cameras,
)
from voar.errors import CameraError, VoarError

# A valid camera to break one field at a time (a 3-4-5 triangle: hfov = 2 atan(3/4)).
GOOD = dict(
    name="test-cam",
    label="Test camera",
    sensor_w_mm=12.0,
    sensor_h_mm=9.0,
    focal_mm=8.0,
    image_w_px=4000,
    image_h_px=3000,
)


# --- field of view --------------------------------------------------------------------------


def test_fov_of_phantom_4_rtk_matches_hand_computation():
    cam = get_camera("dji-phantom-4-rtk")
    # half-width 6.6 mm over 8.8 mm is 3/4: a 3-4-5 triangle.
    assert cam.hfov_deg == pytest.approx(2 * math.degrees(math.atan(0.75)), abs=1e-9)
    assert cam.hfov_deg == pytest.approx(73.7398, abs=1e-4)
    assert cam.vfov_deg == pytest.approx(2 * math.degrees(math.atan(0.5)), abs=1e-9)
    assert cam.vfov_deg == pytest.approx(53.1301, abs=1e-4)
    # DJI publishes "FOV 84 deg" (diagonal) for this camera.
    assert cam.dfov_deg == pytest.approx(84.0, abs=0.5)


def test_fov_of_nikon_d7100_matches_hand_computation():
    cam = get_camera("nikon-d7100-35mm")
    assert cam.hfov_deg == pytest.approx(2 * math.degrees(math.atan(11.75 / 35.0)), abs=1e-9)
    assert cam.hfov_deg == pytest.approx(37.115, abs=0.001)  # 2 atan(0.3357)
    assert cam.vfov_deg == pytest.approx(25.127, abs=0.001)  # 2 atan(7.8 / 35)


def test_pixel_pitch_is_the_larger_pixel_side():
    cam = custom_camera(sensor_w_mm=17.3, sensor_h_mm=13.0, focal_mm=12.0, image_w_px=5280, image_h_px=3956)
    assert cam.pixel_pitch_mm == pytest.approx(13.0 / 3956)
    assert cam.pixel_pitch_mm > 17.3 / 5280


# --- GSD and distance (thesis eq. 3.1) ------------------------------------------------------


def test_gsd_follows_eq_3_1_by_hand():
    cam = custom_camera(**GOOD)  # 3 um pixels, 8 mm lens
    # H = h d / f = 9 mm * 40 m / 8 mm = 45 m over 3000 px -> 15 mm/px
    assert cam.gsd_m(40.0) == pytest.approx(0.015, rel=1e-12)
    assert cam.gsd_m(0.0) == 0.0


@pytest.mark.parametrize("name", sorted(CATALOG))
def test_gsd_and_distance_are_inverse_for_every_camera(name):
    cam = CATALOG[name]
    for distance_m in (0.5, 7.3, 45.0, 120.0, 1234.5):
        assert cam.distance_for_gsd_m(cam.gsd_m(distance_m)) == pytest.approx(distance_m, rel=1e-12)
    for gsd_m in (0.001, 0.005, 0.01, 0.05):
        assert cam.gsd_m(cam.distance_for_gsd_m(gsd_m)) == pytest.approx(gsd_m, rel=1e-12)


def test_gsd_is_linear_in_distance_and_vectorised():
    cam = get_camera("dji-mavic-3-enterprise")
    distances_m = np.array([[10.0, 20.0], [40.0, 80.0]])
    gsd = cam.gsd_m(distances_m)
    assert isinstance(gsd, np.ndarray) and gsd.shape == (2, 2)
    np.testing.assert_allclose(gsd / distances_m, cam.gsd_m(1.0), rtol=1e-12)
    back = cam.distance_for_gsd_m(gsd)
    np.testing.assert_allclose(back, distances_m, rtol=1e-12)
    assert isinstance(cam.gsd_m(10), float)
    assert isinstance(cam.distance_for_gsd_m(0.01), float)


def test_phantom_4_rtk_matches_djis_published_gsd_formula():
    # DJI: "GSD = (H / 36.5) cm/pixel" for the Phantom 4 RTK at H metres.
    cam = get_camera("dji-phantom-4-rtk")
    assert cam.distance_for_gsd_m(0.01) == pytest.approx(36.5, rel=0.005)
    assert cam.gsd_m(100.0) == pytest.approx(100.0 / 36.5 / 100.0, rel=0.005)


def test_thesis_far_plane_45_m_gives_half_a_centimetre_for_the_nikon():
    # Thesis: target 0.5 cm/px (ch. 3.1), far plane 45 m in the MATLAB code (appendix).
    nikon = get_camera("nikon-d7100-35mm")
    assert nikon.distance_for_gsd_m(0.005) == pytest.approx(45.0, abs=0.5)
    assert nikon.gsd_m(45.0) == pytest.approx(0.005, rel=0.02)


def test_thesis_code_camera_gives_half_a_centimetre_at_45_m():
    # The appendix code: focalLength = .014 (m), 4000 x 3000 px, farPlane = 45; on the GoPro's
    # 1.55 um pixel grid eq. 3.1 gives 45 m * 1.55 um / 14 mm = 4.98 mm/px.
    code_cam = custom_camera(name="thesis-code", sensor_w_mm=6.2, sensor_h_mm=4.65, focal_mm=14.0, image_w_px=4000, image_h_px=3000)
    assert code_cam.gsd_m(45.0) == pytest.approx(0.005, rel=0.01)


def test_stock_gopro_does_not_reach_half_a_centimetre_at_45_m():
    # With its real 2.77 mm lens the GoPro needs ~9 m for 0.5 cm/px; at the thesis' 45 m far
    # plane it resolves only ~2.5 cm/px.  The field trial flew 11-22 m above ground.
    gopro = get_camera("gopro-hero3-black-12mp")
    assert gopro.distance_for_gsd_m(0.005) == pytest.approx(8.94, abs=0.05)
    assert gopro.gsd_m(45.0) == pytest.approx(0.0252, abs=0.0002)
    assert 0.005 < gopro.gsd_m(15.2) < 0.01


def test_fig_3_3_ordering_of_the_three_sensors():
    # Fig. 3.3: for a given resolution the 2 MP video must fly lowest, the Nikon highest.
    video = get_camera("gopro-hero3-black-2mp")
    photo = get_camera("gopro-hero3-black-12mp")
    nikon = get_camera("nikon-d7100-35mm")
    gsd_m = np.linspace(0.001, 0.05, 50)
    d_video, d_photo, d_nikon = (cam.distance_for_gsd_m(gsd_m) for cam in (video, photo, nikon))
    assert np.all(d_video < d_photo) and np.all(d_photo < d_nikon)
    # The 1080p frame is 1920 px across the same width as 4000 px: 2.08x coarser.
    np.testing.assert_allclose(d_photo / d_video, 4000 / 1920, rtol=1e-12)


def test_footprint_at_100_m():
    cam = get_camera("dji-phantom-4-rtk")
    width_m, height_m = cam.footprint_m(100.0)
    assert width_m == pytest.approx(150.0, rel=1e-12)  # 13.2 mm * 100 m / 8.8 mm
    assert height_m == pytest.approx(100.0, rel=1e-12)
    # Footprint and GSD agree: width = GSD * pixels across (square pixels here).
    assert width_m == pytest.approx(cam.gsd_m(100.0) * cam.image_w_px, rel=1e-12)
    nikon_w, nikon_h = get_camera("nikon-d7100-35mm").footprint_m(100.0)
    assert (nikon_w, nikon_h) == pytest.approx((23.5 / 35.0 * 100.0, 15.6 / 35.0 * 100.0))
    # The footprint width subtends the horizontal field of view.
    assert 2 * math.degrees(math.atan(width_m / 2 / 100.0)) == pytest.approx(cam.hfov_deg)


@pytest.mark.parametrize("bad", [-1.0, float("nan"), float("inf"), "far"])
def test_impossible_distances_raise(bad):
    cam = get_camera("dji-phantom-4-rtk")
    with pytest.raises(CameraError, match="distance_m"):
        cam.gsd_m(bad)
    with pytest.raises(CameraError, match="distance_m"):
        cam.footprint_m(bad)
    with pytest.raises(CameraError, match="distance_m"):
        cam.gsd_m(np.array([10.0, bad if bad != "far" else -1.0]))


@pytest.mark.parametrize("bad", [0.0, -0.01, float("nan"), float("inf")])
def test_impossible_gsd_raises(bad):
    with pytest.raises(CameraError, match="gsd_m"):
        get_camera("dji-phantom-4-rtk").distance_for_gsd_m(bad)


# --- the catalog ----------------------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(CATALOG))
def test_every_catalog_entry_is_valid_and_documented(name):
    cam = CATALOG[name]
    assert cam.name == name
    assert re.fullmatch(r"[a-z0-9]+(-[a-z0-9]+)*", name)
    assert cam.label.strip()
    assert len(cam.source) > 40, "source must say where the numbers come from"
    for fov in (cam.hfov_deg, cam.vfov_deg, cam.dfov_deg):
        assert 10.0 < fov < 130.0
    assert PITCH_MIN_LIMIT_DEG <= cam.gimbal_pitch_min_deg <= -90.0  # every camera reaches nadir
    assert cam.gimbal_pitch_max_deg <= PITCH_MAX_LIMIT_DEG
    # pixels between 0.5 and 10 um: catches sensor sizes given in the wrong unit
    assert 0.0005 < cam.pixel_pitch_mm < 0.01
    # a true focal length, never a 35 mm equivalent: shorter than the sensor diagonal x 2
    assert cam.focal_mm < 2 * math.hypot(cam.sensor_w_mm, cam.sensor_h_mm)
    assert custom_camera(**cam.as_dict()) == cam
    assert get_camera(name) is cam


def test_catalog_holds_the_thesis_cameras_and_five_survey_drones():
    for name in ("gopro-hero3-black-12mp", "gopro-hero3-black-2mp", "nikon-d7100-35mm", "panasonic-lumix-zs30"):
        assert name in CATALOG
    assert get_camera("panasonic-lumix-zs30").focal_mm == pytest.approx(4.3)  # not 24
    drones = {cam.drone for cam in list_cameras() if cam.drone and "Phantom 2" not in cam.drone}
    assert len(drones) >= 5
    assert list_cameras() == list(CATALOG.values())


def test_published_gimbal_limits():
    assert get_camera("dji-phantom-4-rtk").gimbal_pitch_max_deg == 30.0
    assert get_camera("dji-mavic-3-enterprise").gimbal_pitch_max_deg == 35.0
    p1 = get_camera("dji-m350-zenmuse-p1-35mm")
    assert (p1.gimbal_pitch_min_deg, p1.gimbal_pitch_max_deg) == (-120.0, 30.0)


def test_as_dict_derived_adds_the_fields_of_view():
    cam = get_camera("nikon-d7100-35mm")
    out = cam.as_dict(derived=True)
    assert out["hfov_deg"] == pytest.approx(cam.hfov_deg)
    assert out["pixel_pitch_mm"] == pytest.approx(23.5 / 6000)
    assert out["focal_mm"] == 35.0 and out["image_w_px"] == 6000


def test_cameras_are_frozen_and_hashable():
    cam = get_camera("dji-phantom-4-rtk")
    with pytest.raises(dataclasses.FrozenInstanceError):
        cam.focal_mm = 24.0  # type: ignore[misc]
    assert len({cam, get_camera("dji-phantom-4-rtk")}) == 1


# --- lookup ---------------------------------------------------------------------------------


def test_lookup_forgives_case_and_spaces():
    assert get_camera("DJI Phantom 4 RTK") is CATALOG["dji-phantom-4-rtk"]
    assert get_camera("  nikon_d7100_35mm ") is CATALOG["nikon-d7100-35mm"]


def test_unknown_camera_suggests_a_close_match():
    with pytest.raises(CameraError) as info:
        get_camera("dji-phantom4-rtk")
    message = str(info.value)
    assert "'dji-phantom4-rtk'" in message
    assert "did you mean 'dji-phantom-4-rtk'" in message
    assert "voar cameras" in message
    assert isinstance(info.value, ValueError) and isinstance(info.value, VoarError)


def test_unknown_camera_suggests_by_substring():
    with pytest.raises(CameraError, match="dji-mavic-3-enterprise"):
        get_camera("mavic")


def test_unknown_camera_without_any_match_still_points_to_the_listing():
    with pytest.raises(CameraError, match="voar cameras") as info:
        get_camera("hasselblad-h6d-400c")
    assert "did you mean" not in str(info.value)


# --- validation -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    "field, value",
    [
        ("focal_mm", 0.0),
        ("focal_mm", -8.8),
        ("focal_mm", float("nan")),
        ("focal_mm", float("inf")),
        ("focal_mm", "8.8"),
        ("sensor_w_mm", -13.2),
        ("sensor_w_mm", 0.0),
        ("sensor_h_mm", float("nan")),
        ("sensor_h_mm", True),
        ("image_w_px", 0),
        ("image_h_px", -3000),
        ("image_w_px", 4000.5),
        ("image_h_px", float("nan")),
        ("gimbal_pitch_min_deg", -130.0),
        ("gimbal_pitch_max_deg", 90.0),
        ("gimbal_pitch_max_deg", float("nan")),
    ],
)
def test_impossible_values_name_the_field(field, value):
    with pytest.raises(CameraError, match=field) as info:
        custom_camera(**{**GOOD, field: value})
    assert "nan" in str(info.value) or repr(value) in str(info.value)
    with pytest.raises(CameraError, match=field):
        Camera(**{**GOOD, field: value})  # __post_init__ checks direct construction too


def test_pitch_min_above_max_names_the_field():
    with pytest.raises(CameraError, match="gimbal_pitch_min_deg") as info:
        custom_camera(**GOOD, gimbal_pitch_min_deg=10.0, gimbal_pitch_max_deg=-10.0)
    assert "swap" in str(info.value)


def test_focal_length_error_warns_about_35mm_equivalent():
    with pytest.raises(CameraError, match="not the 35 mm equivalent"):
        custom_camera(**{**GOOD, "focal_mm": 0.0})


def test_sensor_and_image_in_different_orientations_are_rejected():
    with pytest.raises(CameraError, match="sensor_w_mm x sensor_h_mm"):
        custom_camera(sensor_w_mm=13.2, sensor_h_mm=8.8, focal_mm=8.8, image_w_px=3648, image_h_px=5472)


def test_bad_name_is_rejected():
    with pytest.raises(CameraError, match="catalog key"):
        Camera(**{**GOOD, "name": "My Camera"})


def test_custom_camera_checks_field_names():
    with pytest.raises(CameraError, match="'focal_length_mm'"):
        custom_camera(**{**GOOD, "focal_length_mm": 8.8})
    missing = {k: v for k, v in GOOD.items() if k != "image_h_px"}
    with pytest.raises(CameraError, match="image_h_px"):
        custom_camera(**missing)


def test_custom_camera_normalises_numeric_types():
    cam = custom_camera(sensor_w_mm=np.float32(12), sensor_h_mm=9, focal_mm=8, image_w_px=np.int64(4000), image_h_px=3000.0)
    assert type(cam.sensor_w_mm) is float and type(cam.image_w_px) is int
    assert type(cam.image_h_px) is int
    assert cam == custom_camera(sensor_w_mm=12.0, sensor_h_mm=9.0, focal_mm=8.0, image_w_px=4000, image_h_px=3000)
    assert cam.name == "custom" and cam.source
