"""The fused normal kernels against the slow per-pixel reference, on the shapes that exercise
their special cases: image borders, chunk tails, tiny images, the windows summed directly
(3, 5, 7) and by a running sum (9, 11), row bands of the threaded path, radius mode, and the
view cosines kept with the normals."""

from __future__ import annotations

import numpy as np
import pytest

import geosparse as gs
from geosparse.geometry import angle_score, pixel_rays
from geosparse.geometry.pca import reference_point
from geosparse.geometry.window import window_band, window_bands

from .conftest import small_intrinsics
from .test_normals import angle_between, random_depth, reference_normals

#: Tolerances of the kernel against numpy.linalg.eigh: angle of the normal (radians) where
#: the eigengap (λ2 − λ1)/λ3 exceeds 1e-3, curvature and view cosine (absolute).
ANGLE, CURVATURE, COSINE = 1e-4, 1e-6, 1e-6


def reference_cosine(normals, points, ok):
    """|nᵀp|/‖p‖ of the reference normals, 0 where there is none."""
    norm = np.linalg.norm(points, axis=-1)
    cos = np.abs((normals * points).sum(-1)) / np.where(ok, norm, 1.0)
    return np.where(ok, cos, 0.0)


def check_against_reference(depth, intr, **mode):
    got = gs.estimate_normals(depth, intr, **mode)
    ref_n, ref_k, ref_ok, gap = reference_normals(depth, intr, **mode)
    np.testing.assert_array_equal(got.valid, ref_ok)
    well_posed = ref_ok & (gap > 1e-3)
    if well_posed.any():
        assert angle_between(got.normals, ref_n)[well_posed].max() < ANGLE
        assert ((got.normals * ref_n).sum(-1)[well_posed] > 0).all(), "orientation must agree"
    np.testing.assert_allclose(got.curvature, np.where(ref_ok, ref_k, 0.0), atol=CURVATURE)
    assert not got.normals[~got.valid].any() and not got.curvature[~got.valid].any()
    points = gs.backproject(np.nan_to_num(depth, nan=0.0, posinf=0.0), intr)
    np.testing.assert_array_equal(got.points, points)
    cos = reference_cosine(ref_n, points.astype(np.float64), ref_ok)
    np.testing.assert_allclose(got.view_cosine(), cos, atol=COSINE)
    return got, ref_ok


@pytest.mark.parametrize("window", [3, 5, 7, 9, 11])
@pytest.mark.parametrize("shape", [(11, 11), (12, 29), (9, 300)])
def test_window_kernel_matches_reference(window, shape):
    """Borders on every side, a tail chunk narrower than the 128-pixel chunks (300 = 2·128 + 44)."""
    h, w = shape
    rng = np.random.default_rng(window * 1000 + w)
    intr = small_intrinsics(w, h, f=40.0)
    got, ref_ok = check_against_reference(
        random_depth(rng, h, w, 0.25), intr, window=window, min_points=window
    )
    assert ref_ok.sum() > 0.3 * h * w


@pytest.mark.parametrize("shape, window", [((3, 3), 3), ((3, 4), 3), ((4, 3), 3), ((5, 5), 5), ((5, 6), 3)])
def test_tiny_images(shape, window):
    h, w = shape
    intr = small_intrinsics(w, h, f=5.0)
    rng = np.random.default_rng(h * 10 + w)
    depth = (2.0 + 0.1 * rng.standard_normal(shape)).astype(np.float32)
    depth[0, 0] = 0.0
    got, ref_ok = check_against_reference(depth, intr, window=window, min_points=3)
    assert ref_ok.any()


def test_holes_of_every_kind_and_empty_rows():
    rng = np.random.default_rng(3)
    intr = small_intrinsics(40, 30, f=40.0)
    depth = random_depth(rng, 30, 40, 0.4)
    depth[10:13] = 0.0  # three empty rows: windows above and below them shrink
    depth[:, 20] = np.nan
    depth[5, :] = np.inf
    check_against_reference(depth, intr, window=5)


def test_float64_input_gives_the_float32_result():
    rng = np.random.default_rng(5)
    intr = small_intrinsics(50, 40, f=45.0)
    depth = random_depth(rng, 40, 50, 0.2)
    a = gs.estimate_normals(depth, intr)
    b = gs.estimate_normals(depth.astype(np.float64), intr)
    for name in ("normals", "curvature", "valid", "points"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    np.testing.assert_array_equal(a.view_cosine(), b.view_cosine())


def _window_inputs(depth, intr):
    depth = gs.validation.as_depth(depth, allow_nonfinite=True)
    xn, yn = pixel_rays(*depth.shape, intr)
    xn = xn.ravel().astype(np.float32)
    yn = yn.ravel().astype(np.float32)
    return depth, xn, yn, reference_point(depth, xn, yn)


def _outputs(height, width):
    """points, normals, curvature, valid, cosine: the arrays the band kernels write."""
    return (
        np.zeros((height, width, 3), np.float32),
        np.zeros((height, width, 3), np.float32),
        np.zeros((height, width), np.float32),
        np.zeros((height, width), np.bool_),
        np.zeros((height, width), np.float32),
    )


@pytest.mark.parametrize("edges", [[0, 80], [0, 1, 40, 80], [0, 30, 33, 79, 80]])
def test_row_bands_agree_with_one_pass(edges):
    """The threaded path cuts the rows into bands, each starting its running sums afresh
    (bands of one row and bands thinner than the window included)."""
    intr = small_intrinsics(45, 80, f=50.0)
    depth, xn, yn, ref = _window_inputs(random_depth(np.random.default_rng(11), 80, 45, 0.2), intr)
    whole = _outputs(80, 45)
    window_band(depth, xn, yn, 2, 5, ref, 0, 80, *whole)
    bands = np.array([[a, b] for a, b in zip(edges[:-1], edges[1:])], dtype=np.int64)
    banded = _outputs(80, 45)
    window_bands(depth, xn, yn, 2, 5, ref, bands, *banded)
    points, normals, curvature, valid, cosine = banded
    np.testing.assert_array_equal(points, whole[0])
    np.testing.assert_array_equal(valid, whole[3])
    assert angle_between(normals, whole[1])[valid].max() < 1e-6
    np.testing.assert_allclose(curvature, whole[2], atol=1e-9)
    np.testing.assert_allclose(cosine, whole[4], atol=1e-6)


def test_tall_image_through_the_public_path():
    """Tall enough for several bands when numba runs several threads."""
    rng = np.random.default_rng(13)
    intr = small_intrinsics(24, 96, f=40.0)
    check_against_reference(random_depth(rng, 96, 24, 0.2), intr, window=5)


@pytest.mark.parametrize("radius, min_points", [(0.15, 5), (0.3, 8)])
def test_radius_kernel_matches_reference_across_chunks(radius, min_points):
    rng = np.random.default_rng(17)
    intr = small_intrinsics(140, 8, f=60.0)  # a chunk of 128 pixels and a tail of 12
    check_against_reference(random_depth(rng, 8, 140, 0.3), intr, radius=radius, min_points=min_points)


def test_radius_larger_than_the_depth_searches_the_whole_image():
    """Points nearer than ρ have no finite reach bound: every pixel is a candidate."""
    rng = np.random.default_rng(19)
    intr = small_intrinsics(20, 15, f=20.0)
    depth = (0.1 + 0.02 * rng.random((15, 20))).astype(np.float32)
    depth[rng.random(depth.shape) < 0.2] = 0.0
    got, ref_ok = check_against_reference(depth, intr, radius=0.12)
    assert ref_ok.mean() > 0.5


def test_tiny_radius_leaves_isolated_points_without_normals():
    intr = small_intrinsics(30, 20, f=30.0)
    depth = random_depth(np.random.default_rng(23), 20, 30, 0.1)
    got, ref_ok = check_against_reference(depth, intr, radius=1e-4)
    assert not ref_ok.any()


@pytest.mark.parametrize("power", [1.0, 2.0, 3.5])
def test_view_cosine_power_and_reliability(power):
    rng = np.random.default_rng(29)
    intr = small_intrinsics(36, 28, f=40.0)
    depth = random_depth(rng, 28, 36)
    got = gs.estimate_normals(depth, intr)
    # the same normals without the kept cosines take the separate kernel
    plain = gs.SurfaceNormals(got.normals, got.curvature, got.valid, got.points, got.options)
    expected = reference_cosine(got.normals.astype(np.float64), got.points.astype(np.float64), got.valid)
    np.testing.assert_allclose(got.view_cosine(power), expected**power, atol=2e-6)
    np.testing.assert_allclose(plain.view_cosine(power), expected**power, atol=2e-6)
    score = gs.reliability(depth, intr, beta=power)
    np.testing.assert_array_equal(score, angle_score(got, power))
    assert score.dtype == np.float32


def test_view_cosine_returns_a_new_array():
    intr = small_intrinsics(20, 16, f=25.0)
    got = gs.estimate_normals(random_depth(np.random.default_rng(31), 16, 20), intr)
    first = got.view_cosine()
    first[:] = -1.0
    assert (got.view_cosine() >= 0).all()
