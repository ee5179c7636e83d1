"""The one layer of PCA kernels (geosparse.geometry.pca) against numpy.linalg.eigh, and its three
users against each other on the same moments: the chunk solver of the full-frame path, the
one-pixel solver of the per-pixel path and the torch path's vectorised formulas."""

from __future__ import annotations

import numpy as np
import pytest

from geosparse.geometry.pca import DEGENERACY_RATIO, solve_moments, solve_moments_array

PAIRS = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))


def neighbourhoods(seed: int, count: int = 600):
    """(10, M) moments and (3, M) points of M random neighbourhoods: noisy planes of every tilt
    and scale, isotropic blobs, lines (degenerate), single points repeated (degenerate), a few
    with too few points. The moments are taken about a reference point (as the kernels take
    them about the frame's mean point): the pixel's own point, or one 2 m off (kind 5)."""
    rng = np.random.default_rng(seed)
    moments, points, kinds = [], [], []
    for j in range(count):
        kind = j % 6
        n = int(rng.integers(3, 50))
        centre = np.array([rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(0.5, 6.0)])
        scale = 10.0 ** rng.uniform(-3, -1)
        if kind in (0, 5):  # a noisy plane of random orientation
            basis = np.linalg.qr(rng.standard_normal((3, 3)))[0]
            local = rng.standard_normal((n, 3)) * [scale, scale, scale * 10.0 ** rng.uniform(-4, -1)]
            cloud = centre + local @ basis.T
        elif kind == 1:  # isotropic blob
            cloud = centre + scale * rng.standard_normal((n, 3))
        elif kind == 2:  # a line: no plane
            cloud = centre + np.outer(rng.standard_normal(n), rng.standard_normal(3)) * scale
        elif kind == 3:  # one point n times: no spread
            cloud = np.repeat(centre[None], n, axis=0)
        else:  # a plane with fewer points than min_points below
            cloud = centre + rng.standard_normal((int(rng.integers(1, 5)), 3)) * [scale, scale, 0.0]
        cloud = cloud - (centre + ([0.0, 1.0, 2.0] if kind == 5 else 0.0))
        sums = [len(cloud), *cloud.sum(0)] + [(cloud[:, a] * cloud[:, b]).sum() for a, b in PAIRS]
        moments.append(sums)
        points.append(centre)
        kinds.append(kind)
    return np.array(moments).T.copy(), np.array(points).T.copy(), np.array(kinds)


def eigh_reference(moments, points, min_points):
    """numpy.linalg.eigh of each covariance: the normal (facing the camera), curvature, view
    cosine, validity and the relative eigengap (λ2 − λ1)/λ3 (orientation is ill-posed below it)."""
    count = moments.shape[1]
    normals, curvature, cosine = np.zeros((count, 3)), np.zeros(count), np.zeros(count)
    ok, gap = np.zeros(count, bool), np.zeros(count)
    for i in range(count):
        n, s, pairs = moments[0, i], moments[1:4, i], moments[4:, i]
        second = np.empty((3, 3))
        for (a, b), value in zip(PAIRS, pairs):
            second[a, b] = second[b, a] = value
        cov = n * second - np.outer(s, s)
        values, vectors = np.linalg.eigh(cov)
        if n < min_points or not values.sum() > 0 or values[1] <= DEGENERACY_RATIO * values[2]:
            continue
        normal = vectors[:, 0] * (-1.0 if vectors[:, 0] @ points[:, i] > 0 else 1.0)
        normals[i], curvature[i], ok[i] = normal, max(values[0], 0.0) / values.sum(), True
        cosine[i] = abs(normal @ points[:, i]) / np.linalg.norm(points[:, i])
        gap[i] = (values[1] - values[0]) / values[2]
    return normals, curvature, cosine, ok, gap


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_chunk_solver_against_eigh(seed):
    moments, points, kinds = neighbourhoods(seed)
    normals, curvature, cosine, ok = solve_moments_array(moments, points, min_points=5)
    ref_n, ref_k, ref_c, ref_ok, gap = eigh_reference(moments, points, 5)
    np.testing.assert_array_equal(ok, ref_ok)
    assert ok[(kinds == 0) & (moments[0] >= 5)].all() and not ok[(kinds == 2) | (kinds == 3)].any()
    posed = ok & (gap > 1e-3)
    angle = np.arccos(np.clip((normals * ref_n).sum(1), -1.0, 1.0))
    assert angle[posed].max() < 1e-5
    np.testing.assert_allclose(curvature, ref_k, atol=1e-9)
    np.testing.assert_allclose(cosine, ref_c, atol=1e-6)
    assert not normals[~ok].any() and not curvature[~ok].any() and not cosine[~ok].any()


@pytest.mark.parametrize("seed", [3, 4])
def test_one_pixel_solver_equals_the_chunk_solver(seed):
    """The per-pixel path (solve_moments) and the full-frame path (solve_chunk) are the same
    stages in the same order: equal to the last bits of float32 output."""
    moments, points, _ = neighbourhoods(seed)
    normals, curvature, cosine, ok = solve_moments_array(moments, points, min_points=5)
    for i in range(moments.shape[1]):
        nx, ny, nz, kappa, cos, good = solve_moments(*moments[:, i], *points[:, i], 5)
        assert good == ok[i]
        np.testing.assert_allclose([nx, ny, nz], normals[i], rtol=0, atol=1e-12)
        np.testing.assert_allclose(kappa, curvature[i], rtol=0, atol=1e-12)
        np.testing.assert_allclose(cos, cosine[i], rtol=0, atol=1e-7)


@pytest.mark.parametrize("seed", [5, 6])
def test_torch_formulas_equal_the_numba_kernels(seed):
    torch = pytest.importorskip("torch")
    from geosparse.torch.normals import solve_moments as torch_solve

    moments, points, kinds = neighbourhoods(seed)
    enough = moments[0] >= 5  # the torch path solves only pixels with enough neighbours
    normals, curvature, _, ok = solve_moments_array(moments, points, min_points=5)
    t_normal, t_kappa, t_ok = torch_solve(torch.from_numpy(moments[:, enough]))
    t_normal, t_kappa, t_ok = t_normal.numpy().T, t_kappa.numpy(), t_ok.numpy()
    np.testing.assert_array_equal(t_ok, ok[enough])
    facing = (t_normal * points[:, enough].T).sum(1) > 0
    t_normal = np.where(facing[:, None], -t_normal, t_normal)
    _, _, _, _, gap = eigh_reference(moments, points, 5)
    posed = t_ok & (gap[enough] > 1e-3)
    angle = np.arccos(np.clip((t_normal * normals[enough]).sum(1), -1.0, 1.0))
    assert angle[posed].max() < 1e-5
    np.testing.assert_allclose(np.where(t_ok, t_kappa, 0.0), curvature[enough], atol=1e-9)
