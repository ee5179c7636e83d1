"""PCA normals against a slow per-pixel reference and against analytic scenes."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import ndimage

import geosparse as gs
from geosparse.errors import ConfigError, InvalidDepthError
from geosparse.geometry import DEGENERACY_RATIO

from .conftest import render_box_corner, render_plane, render_sphere, small_intrinsics


def reference_normals(depth, intr, window=5, radius=None, min_points=5):
    """Obvious implementation: gather each neighbourhood in Python, numpy.linalg.eigh.

    Returns normals, curvature, valid and the relative eigengap (λ2 − λ1)/λ3 per pixel.
    """
    points = gs.backproject(np.nan_to_num(depth, nan=0.0, posinf=0.0), intr).astype(np.float64)
    valid = np.isfinite(depth) & (depth > 0)
    h, w = depth.shape
    normals = np.zeros((h, w, 3))
    curvature = np.zeros((h, w))
    ok = np.zeros((h, w), bool)
    gap = np.zeros((h, w))
    half = window // 2
    for v in range(h):
        for u in range(w):
            if not valid[v, u]:
                continue
            p = points[v, u]
            if radius is None:
                sl = (slice(max(v - half, 0), v + half + 1), slice(max(u - half, 0), u + half + 1))
                nb = points[sl][valid[sl]]
            else:
                nb = points[valid]
                nb = nb[np.linalg.norm(nb - p, axis=1) <= radius]
            if len(nb) < min_points:
                continue
            c = np.cov(nb.T, bias=True)
            lam, vec = np.linalg.eigh(c)
            if lam[1] <= DEGENERACY_RATIO * lam[2] or lam.sum() <= 0:
                continue
            n = vec[:, 0]
            if n @ p > 0:
                n = -n
            normals[v, u], curvature[v, u], ok[v, u] = n, lam[0] / lam.sum(), True
            gap[v, u] = (lam[1] - lam[0]) / lam[2]
    return normals, curvature, ok, gap


def random_depth(rng, h, w, hole_fraction=0.2):
    """A rough surface: a smooth slope plus noise, with holes of 0, NaN and inf."""
    v, u = np.mgrid[0:h, 0:w]
    depth = 1.5 + 0.01 * u + 0.02 * v + 0.05 * rng.standard_normal((h, w))
    holes = rng.random((h, w)) < hole_fraction
    depth[holes] = rng.choice([0.0, np.nan, np.inf], size=holes.sum())
    return depth.astype(np.float32)


def angle_between(a, b):
    """Unsigned angle between line directions; atan2 keeps precision near 0 (arccos does not)."""
    a = np.asarray(a, np.float64)
    b = np.broadcast_to(np.asarray(b, np.float64), a.shape)
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.abs((a * b).sum(-1)))


@pytest.mark.parametrize(
    "mode",
    [
        dict(window=5),
        dict(window=3),
        dict(window=7, min_points=9),
        dict(radius=0.12),
        dict(radius=0.2, min_points=8),
    ],
)
def test_matches_slow_reference(mode):
    rng = np.random.default_rng(7)
    intr = small_intrinsics(36, 28, f=40.0)
    depth = random_depth(rng, 28, 36)
    got = gs.estimate_normals(depth, intr, **mode)
    ref_n, ref_k, ref_ok, gap = reference_normals(depth, intr, **mode)
    np.testing.assert_array_equal(got.valid, ref_ok)
    assert got.valid.sum() > 100
    well_posed = ref_ok & (gap > 1e-3)
    assert well_posed.sum() > 0.8 * ref_ok.sum()
    assert angle_between(got.normals, ref_n)[well_posed].max() < 1e-4
    np.testing.assert_allclose(got.curvature[ref_ok], ref_k[ref_ok], atol=1e-6)
    # orientation is decided by sign, so it must agree exactly, not up to ±
    assert ((got.normals * ref_n).sum(-1)[well_posed] > 0).all()


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), window=st.sampled_from([3, 5, 7]), holes=st.floats(0.0, 0.6))
def test_properties_on_random_maps(seed, window, holes):
    rng = np.random.default_rng(seed)
    intr = small_intrinsics(20, 16, f=25.0)
    depth = random_depth(rng, 16, 20, holes)
    got = gs.estimate_normals(depth, intr, window=window)
    assert got.normals.dtype == np.float32 and got.normals.shape == (16, 20, 3)
    assert got.curvature.dtype == np.float32 and got.valid.dtype == bool and got.valid.shape == (16, 20)
    ok = got.valid
    assert not (ok & ~(np.isfinite(depth) & (depth > 0))).any(), "a normal where there is no depth"
    np.testing.assert_allclose(np.linalg.norm(got.normals[ok], axis=1), 1.0, atol=1e-5)
    assert ((got.normals[ok] * got.points[ok]).sum(1) < 0).all(), "normals must face the camera"
    assert (got.curvature[ok] >= 0).all() and (got.curvature[ok] <= 1 / 3 + 1e-6).all()
    assert not got.normals[~ok].any()


@pytest.mark.parametrize(
    "normal", [(0.0, 0.0, -1.0), (0.5, -0.2, -0.8), (-0.7, 0.1, -0.6), (0.1, 0.75, -0.6)]
)
@pytest.mark.parametrize("radius", [None, 0.15])
def test_tilted_planes(normal, radius):
    intr = small_intrinsics(96, 72, f=90.0)
    depth, true_n = render_plane(intr, 72, 96, normal, offset=-2.0)
    got = gs.estimate_normals(depth, intr, radius=radius)
    # far, grazing parts of the plane hold fewer than min_points within a fixed radius
    assert got.valid.mean() > (0.95 if radius is None else 0.5)
    err = np.degrees(angle_between(got.normals, true_n))[got.valid]
    # exact points of a plane (rounded to float32): the closed-form PCA reaches 1.5e-4° at
    # worst; a principal point off by half a pixel tilts the recovered plane by ≈ 0.1°
    assert err.max() < 5e-4
    assert np.abs(got.curvature[got.valid]).max() < 1e-9
    assert (((got.normals * true_n).sum(-1))[got.valid] > 0).all()


def test_sphere():
    intr = small_intrinsics(120, 90, f=110.0)
    depth, true_n, hit = render_sphere(intr, 90, 120, centre=(0.05, -0.02, 2.5), radius=0.8)
    got = gs.estimate_normals(depth, intr)
    # stay away from the silhouette, where windows straddle sphere and wall
    inner = hit & (np.linalg.norm(got.points - np.array([0.05, -0.02, 2.5]), axis=2) < 0.8 * 1.001)
    core = inner & (true_n[..., 2] < -0.35)
    err = np.degrees(angle_between(got.normals, true_n))[core & got.valid]
    assert core.sum() > 2000
    assert np.median(err) < 0.25
    # where the window lies on the sphere and faces the camera, the PCA plane of the curved
    # patch is within 0.13° of the true normal
    facing = ndimage.binary_erosion(hit, np.ones((5, 5))) & (true_n[..., 2] < -0.9)
    assert facing.sum() > 1000
    assert np.degrees(angle_between(got.normals, true_n))[facing].max() < 0.15
    assert ((got.normals * got.points).sum(-1)[got.valid] < 0).all()


@pytest.mark.parametrize("scene", ["sphere", "box corner"])
def test_matches_slow_reference_on_analytic_scenes(scene):
    intr = small_intrinsics(48, 36, f=45.0)
    if scene == "sphere":
        depth = render_sphere(intr, 36, 48, centre=(0.05, -0.02, 2.5), radius=0.8)[0]
    else:
        depth = render_box_corner(intr, 36, 48)[0]
    got = gs.estimate_normals(depth, intr)
    ref_n, ref_k, ref_ok, gap = reference_normals(depth, intr)
    np.testing.assert_array_equal(got.valid, ref_ok)
    well_posed = ref_ok & (gap > 1e-3)
    assert well_posed.sum() > 0.9 * ref_ok.sum()
    assert angle_between(got.normals, ref_n)[well_posed].max() < 1e-4
    np.testing.assert_allclose(got.curvature[ref_ok], ref_k[ref_ok], atol=1e-6)


def test_box_corner_edges_have_high_curvature():
    intr = small_intrinsics(120, 90, f=100.0)
    depth, true_n, which = render_box_corner(intr, 90, 120)
    got = gs.estimate_normals(depth, intr)
    # distance (in pixels) from each pixel to a pixel of another face
    near_edge = np.zeros(which.shape, bool)
    for face in range(3):
        dist = ndimage.distance_transform_cdt(which == face, metric="chessboard")
        near_edge |= (which == face) & (dist <= 1)
    interior = got.valid & ~ndimage.binary_dilation(near_edge, iterations=3)
    err = np.degrees(angle_between(got.normals, true_n))[interior]
    assert interior.sum() > 3000
    assert err.max() < 5e-4  # planar faces: as exact as the tilted planes
    assert np.abs(got.curvature[interior]).max() < 1e-9
    edge = got.valid & near_edge
    assert np.median(got.curvature[edge]) > 0.02
    assert ((got.normals * got.points).sum(-1)[got.valid] < 0).all()


def test_min_points_and_isolated_pixels(intr_small):
    depth = np.zeros((48, 64), np.float32)
    depth[10:12, 10:12] = 2.0  # 4 points: fewer than 5
    depth[30:33, 30:33] = 2.0  # 9 points
    got = gs.estimate_normals(depth, intr_small)
    assert not got.valid[10:12, 10:12].any()
    assert got.valid[31, 31]
    # a 5×5 window around any pixel of the 3×3 block holds all 9 of its points
    assert gs.estimate_normals(depth, intr_small, min_points=9).valid[30:33, 30:33].all()
    assert not gs.estimate_normals(depth, intr_small, min_points=10).valid.any()


def test_collinear_points_get_no_normal(intr_small):
    depth = np.zeros((48, 64), np.float32)
    depth[20, 10:40] = 2.0
    assert not gs.estimate_normals(depth, intr_small).valid.any()


def test_bad_options_and_inputs(intr_small):
    depth = np.full((48, 64), 2.0, np.float32)
    for bad in (
        dict(window=4),
        dict(window=1),
        dict(window=5.5),
        dict(radius=-1.0),
        dict(radius=0.0),
        dict(radius=float("nan")),
        dict(radius=float("inf")),
        dict(min_points=2),
        dict(min_points=4.5),
    ):
        with pytest.raises(ConfigError):
            gs.estimate_normals(depth, intr_small, **bad)
    with pytest.raises(InvalidDepthError):
        gs.estimate_normals(-depth, intr_small)
    with pytest.raises(InvalidDepthError):
        gs.estimate_normals(depth[None], intr_small)
    with pytest.raises(gs.IntrinsicsError):
        gs.estimate_normals(depth[:40], intr_small)


def invariants_of(c):
    return np.trace(c), 0.5 * (np.trace(c) ** 2 - np.trace(c @ c)), np.linalg.det(c)


@pytest.mark.parametrize(
    "eigenvalues",
    [
        (1.0, 1.0, 1.0),
        (0.0, 1.0, 2.0),
        (1.0, 1.0, 2.0),
        (1e-6, 0.3, 0.3),
        (0.2, 0.5, 0.9),
        (1e-12, 1e-3, 1.0),
    ],
)
def test_smallest_eigenvalue_of_special_and_rotated_matrices(eigenvalues):
    # repeated and zero eigenvalues are where the cubic's solvers need their guards: the
    # kernel's float32 Halley steps with a float64 Newton polish (the trigonometric root
    # where they have not converged), and the trigonometric root alone
    from geosparse.geometry.pca import (
        ROOT_STEPS,
        ROOT_TOLERANCE,
        halley_step,
        newton_polish,
        trigonometric_root,
    )

    def iterated_root(c2, det):
        lam, step = np.float32(0.0), np.float32(0.0)
        for _ in range(ROOT_STEPS):
            step = halley_step(lam, np.float32(c2), np.float32(det))
            lam = np.float32(lam - step)
        if not det > 0.0:
            return 0.0
        if -step > ROOT_TOLERANCE:
            return trigonometric_root(c2, det)
        return newton_polish(np.float64(lam), c2, det)

    q, _ = np.linalg.qr(np.random.default_rng(1).standard_normal((3, 3)))
    for rotation in (np.eye(3), q):
        c = rotation @ np.diag(eigenvalues) @ rotation.T
        scale = np.trace(c)
        _, c2, det = invariants_of(c / scale)
        if eigenvalues[0] == 0.0 and rotation is not q:
            det = 0.0  # exactly singular, as a rank-2 neighbourhood gives
        for root in (iterated_root(c2, det), trigonometric_root(c2, det)):
            assert np.isfinite(root) and abs(root * scale - eigenvalues[0]) < 1e-7 * max(eigenvalues)


def test_radius_mode_returns_the_documented_types():
    rng = np.random.default_rng(2)
    intr = small_intrinsics(20, 16, f=25.0)
    got = gs.estimate_normals(random_depth(rng, 16, 20), intr, radius=0.2)
    assert got.normals.dtype == np.float32 and got.curvature.dtype == np.float32 and got.valid.dtype == bool
    assert got.points.dtype == np.float32 and got.valid.any()


@pytest.mark.parametrize(("wall", "radius"), [(1.0, 0.42), (0.45, 0.9)])
def test_radius_mode_with_a_wide_view_and_a_large_ball(wall, radius):
    # f = 10 px: rays up to 50° off-axis, and ρ = 0.42 m reaches exactly 4 pixels sideways on
    # the 1 m wall, so a search window even one pixel too small loses neighbours; ρ = 0.9 m
    # around a 0.45 m wall holds the camera itself, where every pixel is a candidate
    rng = np.random.default_rng(5)
    intr = small_intrinsics(24, 18, f=10.0)
    depth = (wall + 0.01 * wall * rng.standard_normal((18, 24))).astype(np.float32)
    got = gs.estimate_normals(depth, intr, radius=radius)
    ref_n, ref_k, ref_ok, gap = reference_normals(depth, intr, radius=radius)
    np.testing.assert_array_equal(got.valid, ref_ok)
    assert ref_ok.all()
    well_posed = gap > 1e-3
    assert well_posed.mean() > 0.9
    assert angle_between(got.normals, ref_n)[well_posed].max() < 1e-4
    np.testing.assert_allclose(got.curvature, ref_k, atol=1e-6)


@pytest.mark.parametrize("width", [63, 64, 65, 129])
def test_every_column_block_is_computed(width):
    # the window kernel works in blocks of 64 columns: widths around a multiple of 64 must
    # give every column its normal
    rng = np.random.default_rng(width)
    intr = small_intrinsics(width, 7, f=40.0)
    depth = random_depth(rng, 7, width, hole_fraction=0.0)
    got = gs.estimate_normals(depth, intr)
    ref_n, _, ref_ok, gap = reference_normals(depth, intr)
    np.testing.assert_array_equal(got.valid, ref_ok)
    assert ref_ok.all()
    well_posed = gap > 1e-3
    assert angle_between(got.normals, ref_n)[well_posed].max() < 1e-4
