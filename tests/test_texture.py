"""The procedural texture: solid-noise kernel against its NumPy twin, band-limiting, view
consistency, shading, and whether SIFT can actually find and match features in it.

Under NUMBA_DISABLE_JIT=1 the sizes shrink and the SIFT tests are skipped (plain Python
would take minutes to shade two images).
"""

from __future__ import annotations

import os

import cv2
import numpy as np
import pytest

from voar.errors import SimulateError
from voar.kernels import reference as ref
from voar.kernels.texture import _octave_fade, _solid_noise, solid_noise
from voar.simulate.scene import CLASS_GROUND, CLASS_ROOF, CLASS_WALL
from voar.simulate.texture import SKY_GREY, shade, sun_direction

JIT_DISABLED = os.environ.get("NUMBA_DISABLE_JIT") == "1"
N = 300 if JIT_DISABLED else 20_000
UTM = np.array([512_345.678, 4_987_654.321, 1_523.4])  # easting, northing, height (m)


def random_points(rng, n, spread_m=200.0, origin=UTM):
    return origin + rng.uniform(-spread_m, spread_m, (n, 3))


def neighbour_ratio(rng, footprint_m, spacing_m, n=N):
    """Mean squared difference between points ``spacing_m`` apart over twice the variance
    (0: identical neighbours, 1: uncorrelated)."""
    p = random_points(rng, n, 500.0)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    f = np.full(n, footprint_m)
    a, b = solid_noise(p, f), solid_noise(p + spacing_m * d, f)
    return np.mean((a - b) ** 2) / (2.0 * np.var(a))


# --- the kernel against the reference -----------------------------------------------------


@pytest.mark.parametrize("seed", [0, 1, 12345, -7, 2**40 + 3, -(2**62)])
def test_kernel_matches_reference(seed):
    rng = np.random.default_rng(abs(seed) % 2**32)
    points = random_points(rng, N)
    footprint = 10.0 ** rng.uniform(-3.0, 0.0, N)  # 1 mm to 1 m
    footprint[:10] = 0.0
    for base, octaves in [(8.0, 9), (3.7, 4), (8.0, 1)]:
        got = solid_noise(points, footprint, seed, base, octaves)
        want = ref.solid_noise_reference(points, footprint, seed, base, octaves)
        np.testing.assert_allclose(got, want, rtol=0.0, atol=1e-12)
    assert np.abs(got).max() > 0.1


def test_plain_python_kernel_matches_reference():
    """The kernel's own Python (what NUMBA_DISABLE_JIT=1 runs), with Python ints in the hash."""
    rng = np.random.default_rng(3)
    points = random_points(rng, 200)
    footprint = 10.0 ** rng.uniform(-3.0, 0.0, 200)
    out = np.empty(200)
    getattr(_solid_noise, "py_func", _solid_noise)(points, footprint, 99, 8.0, 9, out)
    np.testing.assert_allclose(out, ref.solid_noise_reference(points, footprint, 99, 8.0, 9), rtol=0.0, atol=1e-12)


def test_beyond_int32_lattice_indices():
    """14 octaves at UTM northings put lattice indices near 1e10, far past int32: still exact,
    continuous and as rough as near the origin."""
    rng = np.random.default_rng(4)
    p = random_points(rng, N, 1.0)
    f = np.full(N, 1e-4)
    got = solid_noise(p, f, 5, 8.0, 14)
    np.testing.assert_allclose(got, ref.solid_noise_reference(p, f, 5, 8.0, 14), rtol=0.0, atol=1e-12)
    # finest wavelength 0.49 mm; a 1 micron step moves the value only a little
    step = solid_noise(p + 1e-6, f, 5, 8.0, 14)
    assert np.abs(step - got).max() < 0.01
    near_origin = solid_noise(p - UTM, f, 5, 8.0, 14)
    assert got.std() == pytest.approx(near_origin.std(), rel=0.2)


# --- determinism and view consistency ------------------------------------------------------


def test_deterministic_pointwise_and_seeded():
    rng = np.random.default_rng(5)
    p = random_points(rng, N)
    f = 10.0 ** rng.uniform(-3.0, 0.0, N)
    a = solid_noise(p, f, seed=11)
    assert np.array_equal(a, solid_noise(p.copy(), f.copy(), seed=11))
    order = rng.permutation(N)
    assert np.array_equal(a[order], solid_noise(p[order], f[order], seed=11))  # each point on its own
    assert np.array_equal(a[:7], solid_noise(p[:7], f[:7], seed=11))
    other = solid_noise(p, f, seed=12)
    assert abs(np.corrcoef(a, other)[0, 1]) < 0.1


def test_same_point_same_value_from_every_view():
    """The texture is a function of the 3D point: two views hitting the same points with
    similar footprints agree up to band-limiting, and exactly with equal footprints."""
    rng = np.random.default_rng(6)
    p = random_points(rng, N)
    near, far = np.full(N, 0.01), np.full(N, 0.02)
    a = solid_noise(p, near)
    assert np.array_equal(a, solid_noise(p, near))
    b = solid_noise(p, far)
    assert np.corrcoef(a, b)[0, 1] > 0.95
    # a different hit on the same spot (ray arithmetic differs by a micron) changes nothing visible
    c = solid_noise(p + rng.uniform(-1e-6, 1e-6, p.shape), near)
    assert np.abs(c - a).max() < 1e-3


# --- band-limiting --------------------------------------------------------------------------


def test_octave_fade_is_monotone_and_smooth():
    for wavelength in [0.05, 0.5, 2.0]:
        footprints = np.linspace(0.0, wavelength, 401)
        w = np.array([_octave_fade(wavelength, f) for f in footprints])
        assert w[0] == 1.0 and w[-1] == 0.0
        assert np.all(np.diff(w) <= 0.0)  # coarser footprint: never more weight
        assert np.abs(np.diff(w)).max() < 0.05  # no jumps
        assert np.all(w[footprints <= wavelength / 4.0] == 1.0)
        assert np.all(w[footprints >= wavelength / 2.0] == 0.0)
    wavelengths = np.linspace(0.0, 2.0, 401)
    w = np.array([_octave_fade(wl, 0.2) for wl in wavelengths])
    assert np.all(np.diff(w) >= 0.0)  # finer octave: never more weight


@pytest.mark.parametrize("footprint_m", [1e-3, 1e-2, 1e-1, 1.0])
def test_neighbours_one_footprint_apart_stay_alike(footprint_m):
    """Band-limited: points one pixel apart never decorrelate, whatever the footprint, while
    the same field without the fade (footprint 0) aliases at coarse spacings."""
    rng = np.random.default_rng(7)
    banded = neighbour_ratio(rng, footprint_m, footprint_m)
    assert banded < 0.2
    if footprint_m >= 0.1:
        assert neighbour_ratio(rng, 0.0, footprint_m) > 3.0 * banded


def test_coarse_footprints_are_smoother_at_a_fixed_spacing():
    rng = np.random.default_rng(8)
    ratios = [neighbour_ratio(rng, f, 0.002) for f in (0.01, 0.1, 1.0)]
    assert all(a > 5.0 * b for a, b in zip(ratios, ratios[1:]))


def test_contrast_similar_at_every_range_and_fades_when_unresolvable():
    rng = np.random.default_rng(9)
    p = random_points(rng, N, 2000.0)
    stds = [solid_noise(p, np.full(N, f)).std() for f in (1e-3, 1e-2, 1e-1, 1.0)]
    assert max(stds) < 2.0 * min(stds)
    assert 0.05 < min(stds)
    assert np.abs(solid_noise(p, np.full(N, 1e-3))).max() <= 1.0
    # footprint past half the base wavelength: nothing can be resolved, the texture is flat
    assert np.all(solid_noise(p, np.full(N, 4.0)) == 0.0)
    partial = solid_noise(p, np.full(N, 3.0)).std()
    assert 0.0 < partial < solid_noise(p, np.full(N, 2.0)).std()


# --- wrapper checks --------------------------------------------------------------------------


def test_solid_noise_rejects_bad_input():
    p = np.zeros((4, 3))
    with pytest.raises(SimulateError, match=r"\(n, 3\)"):
        solid_noise(np.zeros((4, 2)), np.zeros(4))
    with pytest.raises(SimulateError, match="one value per point"):
        solid_noise(p, np.zeros(3))
    with pytest.raises(SimulateError, match=">= 0"):
        solid_noise(p, np.array([0.1, -1.0, 0.1, 0.1]))
    with pytest.raises(SimulateError, match="finite"):
        solid_noise(np.full((4, 3), np.nan), np.zeros(4))
    with pytest.raises(SimulateError, match="octaves"):
        solid_noise(p, np.zeros(4), octaves=0)
    with pytest.raises(SimulateError, match="base_wavelength_m"):
        solid_noise(p, np.zeros(4), base_wavelength_m=0.0)
    with pytest.raises(SimulateError, match="fewer octaves"):
        solid_noise(p + 5e6, np.zeros(4), base_wavelength_m=1e-3, octaves=30)
    assert solid_noise(np.zeros((0, 3)), np.zeros(0)).shape == (0,)


# --- shading ---------------------------------------------------------------------------------


def test_shade_classes_sun_and_sky():
    rng = np.random.default_rng(10)
    n = N
    p = random_points(rng, n)
    f = np.full(n, 0.02)
    up = np.tile([0.0, 0.0, 1.0], (n, 1))
    ground = shade(p, up, f, np.full(n, CLASS_GROUND, np.int8))
    roof = shade(p, up, f, np.full(n, CLASS_ROOF, np.int8))
    assert ground.dtype == np.uint8 and ground.shape == (n,)
    assert roof.mean() > ground.mean()
    assert 90 < ground.mean() < 170 and ground.std() > 25  # mid grey, strong texture
    sun = np.tile(sun_direction(135.0, 50.0), (n, 1))
    lit = shade(p, sun, f, np.full(n, CLASS_WALL, np.int8)).astype(float)
    dark = shade(p, -sun, f, np.full(n, CLASS_WALL, np.int8)).astype(float)
    assert np.all(lit >= dark) and lit.mean() > 2.5 * dark.mean()
    assert dark.mean() > 20  # ambient light: walls away from the sun keep some texture
    assert np.array_equal(shade(p, 3.0 * up, f, np.zeros(n, np.int8)), ground)  # normals need not be unit
    assert isinstance(SKY_GREY, np.uint8)


def test_shade_rejects_bad_input():
    p, f = np.zeros((3, 3)), np.zeros(3)
    with pytest.raises(SimulateError, match="normals"):
        shade(p, np.zeros((2, 3)), f, np.zeros(3, np.int8))
    with pytest.raises(SimulateError, match="one class per hit"):
        shade(p, p, f, np.zeros(2, np.int8))
    with pytest.raises(SimulateError, match="classes are 0"):
        shade(p, p, f, np.array([0, 1, 5], np.int8))


# --- SIFT on rendered images ------------------------------------------------------------------

WIDTH, HEIGHT, FOCAL_PX = 640, 480, 457.0  # 70 degrees across
PLANE_ORIGIN = UTM
PLANE_NORMAL = np.array([-0.06, -0.03, 1.0]) / np.linalg.norm([-0.06, -0.03, 1.0])  # 3.8 degrees of slope


def pixel_rays():
    """(h*w, 3) unit rays of a nadir pinhole camera: image right = east, image down = south."""
    u, v = np.meshgrid(np.arange(WIDTH) + 0.5 - WIDTH / 2, np.arange(HEIGHT) + 0.5 - HEIGHT / 2)
    d = np.stack([u / FOCAL_PX, -v / FOCAL_PX, -np.ones_like(u)], axis=-1).reshape(-1, 3)
    return d / np.linalg.norm(d, axis=1)[:, None]


def hit_plane(camera, rays):
    t = ((PLANE_ORIGIN - camera) @ PLANE_NORMAL) / (rays @ PLANE_NORMAL)
    return camera + t[:, None] * rays, t


def project(camera, points):
    """Pixel coordinates (OpenCV: pixel centres at integers) of points in a nadir camera."""
    d = points - camera
    depth = -d[:, 2]
    return np.column_stack([FOCAL_PX * d[:, 0] / depth + WIDTH / 2 - 0.5, -FOCAL_PX * d[:, 1] / depth + HEIGHT / 2 - 0.5])


def render(camera, footprint_scale=1.0):
    rays = pixel_rays()
    points, distance = hit_plane(camera, rays)
    footprint = footprint_scale * distance * (1.0 / FOCAL_PX) / np.abs(rays @ PLANE_NORMAL)
    normals = np.broadcast_to(PLANE_NORMAL, points.shape)
    grey = shade(points, normals, footprint, np.full(points.shape[0], CLASS_GROUND, np.int8))
    return grey.reshape(HEIGHT, WIDTH)


CAMERA_A = PLANE_ORIGIN + np.array([0.0, 0.0, 20.0])
CAMERA_B = CAMERA_A + np.array([3.0, 0.0, 0.3])


@pytest.fixture(scope="module")
def sift_views():
    sift = cv2.SIFT_create()
    return [sift.detectAndCompute(render(c), None) for c in (CAMERA_A, CAMERA_B)]


@pytest.mark.skipif(JIT_DISABLED, reason="plain Python is too slow to shade whole images")
def test_sift_finds_features_everywhere(sift_views):
    for keypoints, _ in sift_views:
        assert len(keypoints) > 1000
        xy = np.array([k.pt for k in keypoints])
        cells, _, _ = np.histogram2d(xy[:, 0], xy[:, 1], bins=(4, 3), range=((0, WIDTH), (0, HEIGHT)))
        assert cells.min() > 30  # not just a few lucky blobs


@pytest.mark.skipif(JIT_DISABLED, reason="plain Python is too slow to shade whole images")
def test_sift_matches_across_views_3m_apart(sift_views):
    (ka, da), (kb, db) = sift_views
    pairs = cv2.BFMatcher().knnMatch(da, db, k=2)
    good = [m for m, second in pairs if m.distance < 0.75 * second.distance]
    pa = np.float64([ka[m.queryIdx].pt for m in good])
    pb = np.float64([kb[m.trainIdx].pt for m in good])
    # the scene is a plane, so a homography is the exact model; F is degenerate but must fit too
    _, h_inliers = cv2.findHomography(pa, pb, cv2.RANSAC, 2.0)
    _, f_inliers = cv2.findFundamentalMat(pa, pb, cv2.FM_RANSAC, 1.0, 0.999)
    assert h_inliers.sum() > 500 and f_inliers.sum() > 500
    # and the matches are the true correspondences: project A's keypoints through the plane into B
    u = pa[:, 0] + 0.5 - WIDTH / 2
    v = pa[:, 1] + 0.5 - HEIGHT / 2
    rays = np.column_stack([u / FOCAL_PX, -v / FOCAL_PX, -np.ones_like(u)])
    points, _ = hit_plane(CAMERA_A, rays / np.linalg.norm(rays, axis=1)[:, None])
    error_px = np.linalg.norm(project(CAMERA_B, points) - pb, axis=1)
    assert (error_px < 1.5).sum() > 500
    assert np.median(error_px) < 0.5


@pytest.mark.skipif(JIT_DISABLED, reason="plain Python is too slow to shade whole images")
def test_sift_control_flat_texture_has_no_features():
    """The same image with every octave faded out (footprints far too coarse) is featureless,
    so the counts above come from the texture."""
    flat = render(CAMERA_A, footprint_scale=1000.0)
    assert len(cv2.SIFT_create().detect(flat, None)) < 20
