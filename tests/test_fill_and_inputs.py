"""The grid fills (nearest, linear) and the learned model's input transform against values
written by hand; torch's thread count around a completion."""

from __future__ import annotations

import numpy as np
import pytest

from geosparse.completion import get_backend
from geosparse.fill import linear_fill, nearest_fill


def _map(shape, points):
    sparse = np.zeros(shape, np.float32)
    for (r, c), value in points.items():
        sparse[r, c] = value
    return sparse


def test_nearest_fill_is_euclidean_not_chessboard_or_city_block():
    # from (5, 5): A at (5, 10) is 5 px away (chessboard 5, city block 5), B at (9, 9) 5.66 px
    # (chessboard 4); C at (1, 5) is 4 px away (city block 4), D at (3, 8) 3.61 px (city block 5)
    sparse = _map((12, 12), {(5, 10): 1.0, (9, 9): 2.0})
    assert nearest_fill(sparse)[5, 5] == 1.0
    sparse = _map((12, 12), {(1, 5): 1.0, (3, 8): 2.0})
    assert nearest_fill(sparse)[5, 5] == 2.0
    assert get_backend("nearest").complete(np.zeros((12, 12, 3), np.uint8), sparse)[5, 5] == 2.0


def test_nearest_fill_matches_brute_force():
    rng = np.random.default_rng(7)
    h, w = 15, 19
    sparse = np.zeros((h, w), np.float32)
    sparse.flat[rng.choice(h * w, 11, replace=False)] = rng.uniform(1, 5, 11)
    dense = nearest_fill(sparse)
    rows, cols = np.nonzero(sparse)
    for r in range(h):
        for c in range(w):
            d = (rows - r) ** 2 + (cols - c) ** 2
            assert dense[r, c] in sparse[rows, cols][d == d.min()]
    assert dense.dtype == np.float32


def test_linear_fill_with_exactly_three_points_is_their_plane():
    # three points span one triangle: inside it the fill is the plane through them
    def plane(r, c):
        return 1.0 + 0.1 * r + 0.05 * c

    corners = {(0, 0): plane(0, 0), (8, 1): plane(8, 1), (2, 9): plane(2, 9)}
    sparse = _map((10, 11), corners)
    dense = linear_fill(sparse)
    for r, c in [(2, 2), (3, 4), (4, 3), (2, 7), (5, 4), (1, 1)]:
        assert dense[r, c] == pytest.approx(plane(r, c), rel=1e-6), (r, c)
    # outside the triangle: the nearest point
    assert dense[9, 0] == pytest.approx(plane(8, 1)) and dense[0, 10] == pytest.approx(plane(2, 9))
    backend = get_backend("linear").complete(np.zeros((10, 11, 3), np.uint8), sparse)
    np.testing.assert_array_equal(backend, dense)


@pytest.mark.parametrize(
    "points",
    [
        {(2, 3): 1.0},
        {(2, 3): 1.0, (7, 8): 3.0},
        {(1, 1): 1.0, (3, 3): 2.0, (6, 6): 3.0},  # collinear
    ],
)
def test_fewer_than_three_or_collinear_points_are_the_nearest_fill(points):
    sparse = _map((9, 10), points)
    np.testing.assert_array_equal(linear_fill(sparse), nearest_fill(sparse))


# ----------------------------------------------------------------------------- learned inputs
torch = pytest.importorskip("torch")
pytest.importorskip("safetensors")

from geosparse.learn import inference  # noqa: E402
from geosparse.learn.inputs import frame_inputs, pad_frame, padded_size, prefill_and_distance  # noqa: E402


def test_frame_inputs_by_hand():
    rgb = np.array([[[255, 51, 0], [0, 102, 204]], [[10, 20, 30], [128, 64, 32]]], np.uint8)
    sparse = _map((2, 2), {(0, 0): 2.0})
    inputs = frame_inputs(rgb, sparse)
    assert set(inputs) == {"rgb", "sparse", "prefill", "distance"}
    expected_rgb = np.array(
        [
            [[1.0, 0.0], [10 / 255, 128 / 255]],
            [[0.2, 0.4], [20 / 255, 64 / 255]],
            [[0.0, 0.8], [30 / 255, 32 / 255]],
        ]
    )
    np.testing.assert_allclose(inputs["rgb"].numpy(), expected_rgb, rtol=1e-6)
    np.testing.assert_array_equal(inputs["sparse"].numpy(), [[[2.0, 0.0], [0.0, 0.0]]])
    np.testing.assert_array_equal(inputs["prefill"].numpy(), [[[2.0, 2.0], [2.0, 2.0]]])
    np.testing.assert_allclose(inputs["distance"].numpy(), [[[0.0, 1.0], [1.0, np.sqrt(2)]]], rtol=1e-6)
    for name, tensor in inputs.items():
        assert tensor.dtype == torch.float32, name
        assert tensor.shape == ((3, 2, 2) if name == "rgb" else (1, 2, 2)), name


def test_the_linear_prefill_and_the_distance_by_hand():
    sparse = _map((3, 5), {(0, 0): 1.0, (2, 0): 3.0, (0, 4): 5.0})
    prefill, distance = prefill_and_distance(sparse, "linear")
    np.testing.assert_allclose(prefill, linear_fill(sparse))
    assert prefill[1, 0] == pytest.approx(2.0) and prefill[0, 2] == pytest.approx(3.0)
    np.testing.assert_allclose(distance[1], [1.0, np.sqrt(2), np.sqrt(5), np.sqrt(2), 1.0], rtol=1e-6)
    nearest, _ = prefill_and_distance(sparse, "nearest")
    np.testing.assert_array_equal(nearest, nearest_fill(sparse))


@pytest.mark.parametrize("h, w, multiple", [(5, 7, 4), (8, 6, 4), (3, 9, 3), (16, 16, 8)])
def test_padding_keeps_the_frame_and_repeats_its_edge(h, w, multiple):
    rng = np.random.default_rng(h * w)
    rgb = rng.integers(0, 256, (h, w, 3)).astype(np.uint8)
    sparse = np.where(rng.random((h, w)) < 0.3, rng.uniform(1, 3, (h, w)), 0).astype(np.float32)
    padded_rgb, padded_sparse = pad_frame(rgb, sparse, multiple)
    ph, pw = padded_size(h, w, multiple)
    assert ph % multiple == pw % multiple == 0 and h <= ph < h + multiple and w <= pw < w + multiple
    assert padded_rgb.shape == (ph, pw, 3) and padded_sparse.shape == (ph, pw)
    assert padded_rgb.dtype == np.uint8 and padded_sparse.dtype == np.float32
    np.testing.assert_array_equal(padded_rgb[:h, :w], rgb)
    np.testing.assert_array_equal(padded_sparse[:h, :w], sparse)
    for r in range(ph):
        for c in range(pw):
            np.testing.assert_array_equal(padded_rgb[r, c], rgb[min(r, h - 1), min(c, w - 1)])
    assert not padded_sparse[h:].any() and not padded_sparse[:, w:].any()


def test_padded_size_by_hand():
    assert padded_size(5, 7, 4) == (8, 8)
    assert padded_size(8, 8, 4) == (8, 8)
    assert padded_size(9, 1, 8) == (16, 8)


@pytest.mark.filterwarnings("ignore:learned. a 32x24 frame:UserWarning")
def test_torch_thread_count_is_restored_after_a_completion(monkeypatch):
    backend = get_backend("learned:threads=1")
    seen = []
    real = inference.predict_distribution

    def recording(*args, **kwargs):
        seen.append(torch.get_num_threads())
        return real(*args, **kwargs)

    monkeypatch.setattr(backend._learn, "predict_distribution", recording)
    rgb = np.zeros((24, 32, 3), np.uint8)
    sparse = _map((24, 32), {(3, 4): 1.0, (20, 30): 2.0, (12, 5): 1.5})
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(2)
        backend.complete(rgb, sparse)
        assert seen == [1] and torch.get_num_threads() == 2
        torch.set_num_threads(1)
        get_backend("learned:threads=2").complete(rgb, sparse)
        assert torch.get_num_threads() == 1
    finally:
        torch.set_num_threads(before)


def test_torch_threads_restores_the_count_after_an_error():
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(2)
        with pytest.raises(RuntimeError), inference.torch_threads(1):
            assert torch.get_num_threads() == 1
            raise RuntimeError("inside")
        assert torch.get_num_threads() == 2
        with inference.torch_threads(2):
            assert torch.get_num_threads() == 2
        assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(before)
