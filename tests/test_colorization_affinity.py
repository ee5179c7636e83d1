"""The colorization affinities and solution against values computed by hand and by a slow,
obvious reference on small coloured images (docs/method.md, the ``colorization`` backend).

For pixel r with 3×3 window N(r) (centre included, clipped at the image border) and grey level
Y = (0.299 R + 0.587 G + 0.114 B) / 255:

    c_r = max(0.6 · Var_{N(r)}(Y),  min_{s≠r} (Y_s − Y_r)² / ln 100,  2e-6),
    a_rs = exp(−(Y_s − Y_r)² / c_r),   w_rs = a_rs / Σ_s a_rs,

and the unknown pixels solve x_r = Σ_s w_rs x_s with the sparse depths fixed.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from geosparse.completion import get_backend
from geosparse.completion.colorization import affinity_weights, colorization_affinity, grey_level
from geosparse.errors import ConfigError


def reference_affinities(rgb: np.ndarray) -> np.ndarray:
    """(H·W, H·W) unnormalised a_rs by the formula above, one pixel at a time."""
    h, w, _ = rgb.shape
    grey = [
        [
            (0.299 * int(rgb[i, j, 0]) + 0.587 * int(rgb[i, j, 1]) + 0.114 * int(rgb[i, j, 2])) / 255
            for j in range(w)
        ]
        for i in range(h)
    ]
    a = np.zeros((h * w, h * w))
    for i in range(h):
        for j in range(w):
            window = [
                (p, q) for p in range(i - 1, i + 2) for q in range(j - 1, j + 2) if 0 <= p < h and 0 <= q < w
            ]
            values = [grey[p][q] for p, q in window]
            mean = sum(values) / len(values)
            variance = sum((v - mean) ** 2 for v in values) / len(values)
            neighbours = [(p, q) for p, q in window if (p, q) != (i, j)]
            closest = min((grey[p][q] - grey[i][j]) ** 2 for p, q in neighbours)
            scale = max(0.6 * variance, closest / math.log(100), 2e-6)
            for p, q in neighbours:
                a[i * w + j, p * w + q] = math.exp(-((grey[p][q] - grey[i][j]) ** 2) / scale)
    return a


def reference_completion(rgb: np.ndarray, sparse: np.ndarray) -> np.ndarray:
    """Dense solve of x_r = Σ_s w_rs x_s at the unknown pixels, the sparse depths fixed."""
    a = reference_affinities(rgb)
    weights = a / a.sum(axis=1, keepdims=True)
    known = sparse.ravel() > 0
    laplacian = np.eye(known.size) - weights
    x = sparse.ravel().astype(np.float64)
    x[~known] = np.linalg.solve(
        laplacian[np.ix_(~known, ~known)], -laplacian[np.ix_(~known, known)] @ x[known]
    )
    return x.reshape(sparse.shape)


def _stencil_to_matrix(weights: np.ndarray) -> np.ndarray:
    h, w, _ = weights.shape
    out = np.zeros((h * w, h * w))
    for i in range(h):
        for j in range(w):
            for o in range(9):
                p, q = i + o // 3 - 1, j + o % 3 - 1
                if 0 <= p < h and 0 <= q < w:
                    out[i * w + j, p * w + q] = weights[i, j, o]
    return out


COLOURED = np.array(
    [
        [[200, 30, 40], [190, 40, 40], [20, 180, 60], [25, 170, 70]],
        [[210, 25, 35], [120, 120, 120], [30, 175, 65], [10, 10, 200]],
        [[60, 60, 220], [70, 50, 210], [65, 55, 215], [15, 20, 190]],
    ],
    np.uint8,
)


def test_grey_level_is_the_bt601_luma():
    rgb = np.array([[[255, 0, 0], [0, 255, 0], [0, 0, 255], [255, 255, 255], [10, 20, 30]]], np.uint8)
    np.testing.assert_allclose(
        grey_level(rgb)[0], [0.299, 0.587, 0.114, 1.0, (2.99 + 11.74 + 3.42) / 255], rtol=1e-12
    )


def test_affinities_of_a_coloured_image_are_the_formula():
    expected = reference_affinities(COLOURED)
    got = _stencil_to_matrix(affinity_weights(grey_level(COLOURED)))
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-300)
    normalised = colorization_affinity(grey_level(COLOURED)).toarray()
    np.testing.assert_allclose(normalised, expected / expected.sum(axis=1, keepdims=True), rtol=1e-12)


def test_a_pixel_unlike_all_its_neighbours_keeps_a_weight_of_one_percent():
    # a black pixel amid white: the variance term (0.6 · 72/729) is smaller than 1 / ln 100,
    # so c = 1 / ln 100 and every neighbour has exp(−ln 100) = 0.01
    rgb = np.full((3, 3, 3), 255, np.uint8)
    rgb[1, 1] = 0
    weights = affinity_weights(grey_level(rgb))
    np.testing.assert_allclose(np.delete(weights[1, 1], 4), 0.01, rtol=1e-12)
    # each white corner: three neighbours, one of them black; its window of four has variance
    # 3/16, c = 0.6 · 3/16 (the closest neighbour is white: 0), a_black = exp(−1 / 0.1125)
    assert weights[0, 0, 8] == pytest.approx(math.exp(-1 / (0.6 * 3 / 16)), rel=1e-12)
    assert weights[0, 0, 5] == weights[0, 0, 7] == 1.0


def test_the_scale_floor_holds_in_nearly_flat_regions():
    # grey 100 everywhere but one pixel at 101: around the centre pixel (100) the variance
    # term is 0.6 · (8/81) / 255² < 2e-6, and an equal neighbour makes the closest term 0, so
    # c = 2e-6 and the 101 neighbour has exp(−(1/255)² / 2e-6)
    rgb = np.full((3, 3, 3), 100, np.uint8)
    rgb[0, 0] = 101
    weights = affinity_weights(grey_level(rgb))
    assert 0.6 * (8 / 81) / 255**2 < 2e-6
    assert weights[1, 1, 0] == pytest.approx(math.exp(-((1 / 255) ** 2) / 2e-6), rel=1e-9)
    np.testing.assert_allclose(weights[1, 1, 1:4], 1.0)


def test_two_pixels_are_each_others_only_neighbour():
    rgb = np.array([[[10, 20, 30], [200, 100, 50]]], np.uint8)
    np.testing.assert_allclose(colorization_affinity(grey_level(rgb)).toarray(), [[0, 1], [1, 0]])


@pytest.mark.parametrize("solver", ["direct", "multigrid", "bicgstab"])
def test_colorization_of_a_coloured_image_is_the_reference_solution(solver):
    sparse = np.zeros(COLOURED.shape[:2], np.float32)
    sparse[0, 0], sparse[2, 3], sparse[1, 2] = 1.0, 4.0, 2.5
    expected = reference_completion(COLOURED, sparse)
    options = "" if solver == "direct" else ",tol=1e-12"
    got = get_backend(f"colorization:solver={solver}{options}").complete(COLOURED, sparse)
    np.testing.assert_allclose(got, expected, rtol=2e-6)
    assert got.dtype == np.float32


def test_the_iterative_solver_that_does_not_converge_says_so():
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (30, 40, 3)).astype(np.uint8)
    sparse = np.zeros((30, 40), np.float32)
    sparse.ravel()[rng.choice(1200, 5, replace=False)] = rng.uniform(1, 5, 5)
    for max_iter in (1, 2):
        with pytest.raises(ConfigError, match="BiCGSTAB did not converge"):
            get_backend(f"colorization:solver=bicgstab,tol=1e-15,max_iter={max_iter}").complete(rgb, sparse)
