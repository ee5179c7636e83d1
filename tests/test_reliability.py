"""reliability() against cos^β θ = (|n·p|/‖p‖)^β computed from the geometry, not from the code."""

from __future__ import annotations

import numpy as np
import pytest

import geosparse as gs
from geosparse.errors import ConfigError
from geosparse.geometry import DEFAULT_NORMALS, SurfaceNormals, angle_score

from .conftest import rays, render_plane, small_intrinsics


def analytic_cosine(intr, depth, normal):
    """|n·p|/‖p‖ of every pixel of a plane with unit normal n, p = D · (xn, yn, 1)."""
    p = depth[..., None].astype(np.float64) * rays(intr, *depth.shape)
    with np.errstate(invalid="ignore"):
        return np.abs(p @ np.asarray(normal)) / np.linalg.norm(p, axis=2)


@pytest.mark.parametrize(
    "normal", [(0.5, -0.2, -0.8), (-0.7, 0.1, -0.6), (0.1, 0.75, -0.6), (0.0, 0.0, -1.0)]
)
@pytest.mark.parametrize("beta", [1.0, 2.0, 3.5])
def test_reliability_of_a_plane_is_the_analytic_cosine_to_the_beta(normal, beta):
    # wide field of view: ‖p‖ and p_z differ by up to 20 % at the corners
    intr = small_intrinsics(64, 48, f=45.0)
    depth, true_n = render_plane(intr, 48, 64, normal, offset=-2.0)
    depth[20:23, 30:33] = 0  # a hole: no depth, no normal, no score
    expected = analytic_cosine(intr, depth, true_n[0, 0]) ** beta
    score = gs.reliability(depth, intr, beta=beta)
    valid = depth > 0
    assert score.dtype == np.float32 and score.shape == depth.shape
    assert expected[valid].min() < 0.9, "the plane must be tilted enough for β to matter"
    np.testing.assert_allclose(score[valid], expected[valid], rtol=0, atol=2e-6)
    assert not score[~valid].any()


def test_default_beta_is_one():
    intr = small_intrinsics(64, 48, f=45.0)
    depth, true_n = render_plane(intr, 48, 64, (0.5, -0.2, -0.8), offset=-2.0)
    np.testing.assert_allclose(
        gs.reliability(depth, intr), analytic_cosine(intr, depth, true_n[0, 0]), atol=2e-6
    )


def hand_made_normals():
    """Four pixels with exact normals and points; the last has a normal but is not valid."""
    normals = np.array([[[0.0, 0.0, -1.0], [0.0, 0.0, -1.0]], [[-0.6, 0.0, -0.8], [0.0, 0.0, -1.0]]])
    points = np.array([[[0.0, 0.0, 2.0], [0.0, 3.0, 4.0]], [[3.0, 0.0, 4.0], [1.0, 1.0, 1.0]]])
    valid = np.array([[True, True], [True, False]])
    return SurfaceNormals(
        normals.astype(np.float32),
        np.zeros((2, 2), np.float32),
        valid,
        points.astype(np.float32),
        DEFAULT_NORMALS,
    )


@pytest.mark.parametrize("beta", [1.0, 2.0, 3.0, 4.5])
def test_view_cosine_by_hand(beta):
    # cos θ: facing the camera 1; seen from (0, 3, 4) a fronto-parallel normal gives 4/5,
    # not 4/4 as n·p/p_z would; (−0.6, 0, −0.8) at (3, 0, 4) points straight back: 1
    normals = hand_made_normals()
    expected = np.array([[1.0, 0.8**beta], [1.0, 0.0]])
    np.testing.assert_allclose(normals.view_cosine(beta), expected, rtol=1e-6, atol=0)
    np.testing.assert_allclose(gs.reliability(normals, beta=beta), expected, rtol=1e-6, atol=0)
    np.testing.assert_allclose(angle_score(normals, beta), expected, rtol=1e-6, atol=0)
    np.testing.assert_allclose(normals.view_cosine(), [[1.0, 0.8], [1.0, 0.0]], rtol=1e-6, atol=0)


def test_view_cosine_never_exceeds_one():
    # float32 rounding of a normal parallel to the ray can give |n·v| a hair above 1
    rng = np.random.default_rng(0)
    points = rng.uniform(-1, 1, (64, 64, 3)) + np.array([0.0, 0.0, 3.0])
    normals = -points / np.linalg.norm(points, axis=2, keepdims=True)
    normals = normals.astype(np.float32)
    raw = np.abs((normals.astype(np.float64) * points.astype(np.float32)).sum(2))
    raw /= np.linalg.norm(points.astype(np.float32).astype(np.float64), axis=2)
    assert (raw > 1).any(), "the scene must contain a rounding overshoot"
    surface = SurfaceNormals(
        normals,
        np.zeros((64, 64), np.float32),
        np.ones((64, 64), bool),
        points.astype(np.float32),
        DEFAULT_NORMALS,
    )
    for beta in (1.0, 2.0, 3.0):
        assert surface.view_cosine(beta).max() == 1.0


@pytest.mark.parametrize("beta", [0.5, 0.0, -1.0, float("nan"), float("inf"), "2"])
def test_bad_beta_raises(beta):
    with pytest.raises(ConfigError, match="beta"):
        gs.reliability(hand_made_normals(), beta=beta)


def test_depth_without_intrinsics_raises():
    with pytest.raises(ConfigError, match="intrinsics"):
        gs.reliability(np.ones((8, 8), np.float32))


@pytest.mark.parametrize(
    "options", [dict(window=3), dict(window=7, min_points=20), dict(radius=0.3, min_points=6)]
)
def test_neighbourhood_options_reach_the_normals(options):
    rng = np.random.default_rng(3)
    v, u = np.mgrid[0:24, 0:32]
    depth = (2.0 + 0.3 * np.sin(u / 4.0) + 0.02 * rng.standard_normal((24, 32))).astype(np.float32)
    depth[rng.random(depth.shape) < 0.3] = 0
    intr = small_intrinsics(32, 24, f=30.0)
    expected = gs.estimate_normals(depth, intr, **options).view_cosine(2.0)
    assert not np.array_equal(expected, gs.estimate_normals(depth, intr).view_cosine(2.0))
    np.testing.assert_array_equal(gs.reliability(depth, intr, beta=2.0, **options), expected)


def test_default_neighbourhood_is_a_five_by_five_window_of_five_points():
    # a centre and four corners two pixels away: exactly 5 points in the centre's 5×5 window
    depth = np.zeros((9, 9), np.float32)
    depth[[2, 2, 4, 6, 6], [2, 6, 4, 2, 6]] = 2.0
    intr = small_intrinsics(9, 9, f=8.0)
    score = gs.reliability(depth, intr)
    assert score[4, 4] > 0.99 and np.count_nonzero(score) == 1
    assert gs.reliability(depth, intr, min_points=6)[4, 4] == 0
    assert gs.reliability(depth, intr, window=3, min_points=3)[4, 4] == 0
