"""Back-projection against docs/method.md, The sampler: X = (u − cx)·Z/fx, Y = (v − cy)·Z/fy, Z = D(u, v)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import geosparse as gs
from geosparse.errors import InvalidDepthError
from geosparse.geometry import pixel_rays


def test_tiny_frame_by_hand():
    # fx = 2, fy = 4, cx = 0.5, cy = 1.5: every coordinate below is exact in binary, so any
    # offset of the principal point (a half-pixel convention error, u + 0.5) shows exactly.
    depth = np.array([[1.0, 2.0, 0.0], [4.0, 0.5, 3.0]], dtype=np.float32)
    points = gs.backproject(depth, gs.Intrinsics(2.0, 4.0, 0.5, 1.5))
    # u − cx = −0.5, 0.5, 1.5 → /fx = −0.25, 0.25, 0.75;  v − cy = −1.5, −0.5 → /fy = −0.375, −0.125
    expected = np.array(
        [
            [[-0.25, -0.375, 1.0], [0.5, -0.75, 2.0], [0.0, 0.0, 0.0]],
            [[-1.0, -0.5, 4.0], [0.125, -0.0625, 0.5], [2.25, -0.375, 3.0]],
        ]
    )
    assert points.dtype == np.float32 and points.shape == (2, 3, 3)
    np.testing.assert_array_equal(points, expected)


def test_principal_point_pixel_lies_on_the_optical_axis():
    # the pixel at (cx, cy) looks straight ahead; x grows to the right, y downwards
    intr = gs.Intrinsics(50.0, 60.0, 3.0, 2.0)
    points = gs.backproject(np.full((5, 7), 2.0, np.float32), intr)
    np.testing.assert_array_equal(points[2, 3], [0.0, 0.0, 2.0])
    assert points[2, 4, 0] > 0 and points[2, 2, 0] < 0 and points[2, 4, 1] == 0
    assert points[3, 3, 1] > 0 and points[1, 3, 1] < 0 and points[3, 3, 0] == 0


def test_pixel_rays_by_hand():
    xn, yn = pixel_rays(2, 3, gs.Intrinsics(2.0, 4.0, 0.5, 1.5))
    assert xn.shape == (1, 3) and yn.shape == (2, 1) and xn.dtype == yn.dtype == np.float64
    np.testing.assert_array_equal(xn, [[-0.25, 0.25, 0.75]])
    np.testing.assert_array_equal(yn, [[-0.375], [-0.125]])


@settings(max_examples=30, deadline=None)
@given(
    fx=st.floats(20.0, 900.0),
    fy=st.floats(20.0, 900.0),
    cx=st.floats(-5.0, 40.0),
    cy=st.floats(-5.0, 30.0),
    seed=st.integers(0, 2**31 - 1),
)
def test_matches_the_inverse_camera_matrix_and_reprojects(fx, fy, cx, cy, seed):
    rng = np.random.default_rng(seed)
    depth = rng.uniform(0.3, 8.0, (9, 13)).astype(np.float32)
    depth[rng.random(depth.shape) < 0.2] = 0
    points = gs.backproject(depth, gs.Intrinsics(fx, fy, cx, cy)).astype(np.float64)
    # p = D · K⁻¹ [u, v, 1]ᵀ with K inverted numerically: an independent route to the formula
    k_inv = np.linalg.inv(np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]]))
    v, u = np.mgrid[0:9, 0:13]
    pixels = np.stack([u, v, np.ones_like(u)], axis=-1).astype(np.float64)
    expected = depth[..., None].astype(np.float64) * (pixels @ k_inv.T)
    scale = np.abs(expected).max()
    np.testing.assert_allclose(points, expected, rtol=0, atol=2e-7 * scale)
    # and projecting back lands on the pixel it came from
    valid = depth > 0
    z = points[..., 2][valid]
    np.testing.assert_allclose(fx * points[..., 0][valid] / z + cx, u[valid], atol=1e-5)
    np.testing.assert_allclose(fy * points[..., 1][valid] / z + cy, v[valid], atol=1e-5)
    assert not points[~valid].any()


def test_nonfinite_depth_only_when_allowed():
    depth = np.array([[1.0, np.nan], [np.inf, 2.0]], dtype=np.float32)
    intr = gs.Intrinsics(1.0, 1.0, 0.0, 0.0)
    with pytest.raises(InvalidDepthError, match="NaN"):
        gs.backproject(depth, intr)
    points = gs.backproject(depth, intr, allow_nonfinite=True)
    np.testing.assert_array_equal(points, [[[0, 0, 1], [0, 0, 0]], [[0, 0, 0], [2, 2, 2]]])
    with pytest.raises(gs.IntrinsicsError):
        gs.backproject(depth, gs.Intrinsics(1.0, 1.0, 0.0, 0.0, width=3, height=2), allow_nonfinite=True)
