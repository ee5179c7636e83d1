"""Inference of the learned model: working scale, restored sparse values, bounded output,
predictive intervals, out-of-range warnings."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("safetensors")

from geosparse.completion import get_backend  # noqa: E402
from geosparse.datasets import open_dataset  # noqa: E402
from geosparse.errors import BackendOutputError, InvalidDepthError  # noqa: E402
from geosparse.learn import (  # noqa: E402
    DepthCompletionNet,
    ModelConfig,
    inference,  # noqa: E402
    predict_distribution,
    save_checkpoint,
)
from geosparse.learn.inference import (  # noqa: E402
    LAPLACE_68,
    LAPLACE_95,
    OUTPUT_MARGIN,
    downscale_frame,
    input_warnings,
    restore_sparse_values,
    working_downscale,
)
from geosparse.learn.model import laplace_nll  # noqa: E402
from geosparse.samplers import sample  # noqa: E402

TINY = ModelConfig(widths=(8, 12, 16), refine=8)


def wild_model(seed: int = 0, gain: float = 3.0) -> DepthCompletionNet:
    """A tiny network whose head makes large, varied corrections (log-depth changes of ±several)."""
    torch.manual_seed(seed)
    model = DepthCompletionNet(TINY)
    generator = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        model.head.weight.copy_(gain * torch.randn(model.head.weight.shape, generator=generator))
        model.head.bias.fill_(0.5)
    return model.eval()


def frame(seed: int, height: int, width: int, k: int, low=1.0, high=4.0):
    rng = np.random.default_rng(seed)
    rgb = rng.integers(0, 256, (height, width, 3), dtype=np.uint8)
    sparse = np.zeros((height, width), np.float32)
    sparse.flat[rng.choice(height * width, k, replace=False)] = rng.uniform(low, high, k)
    return rgb, sparse


def quiet_predict(*args, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        return predict_distribution(*args, **kwargs)


# ----------------------------------------------------------------------------- working scale
@pytest.mark.parametrize(
    "size, factor",
    [
        ((120, 160), 1),
        ((228, 304), 1),
        ((240, 320), 1),
        ((480, 640), 2),
        ((720, 1280), 3),
        ((960, 1280), 4),
        ((60, 80), 1),
    ],
)
def test_working_downscale_brings_frames_nearest_to_the_training_scale(size, factor):
    assert working_downscale(*size) == factor


def test_downscale_frame_matches_a_block_loop():
    rgb, sparse = frame(1, 23, 31, 60)
    f = 3
    small_rgb, small_sparse = downscale_frame(rgb, sparse, f)
    assert small_rgb.shape == (8, 11, 3) and small_sparse.shape == (8, 11)
    padded = np.pad(rgb, ((0, 1), (0, 2), (0, 0)), mode="edge").astype(np.float64)
    for r in range(8):
        for c in range(11):
            block = padded[3 * r : 3 * r + 3, 3 * c : 3 * c + 3].reshape(-1, 3)
            np.testing.assert_array_equal(small_rgb[r, c], np.rint(block.mean(0)).astype(np.uint8))
            values = sparse[3 * r : 3 * r + 3, 3 * c : 3 * c + 3]
            values = values[values > 0]
            expected = values.mean() if values.size else 0.0
            assert small_sparse[r, c] == pytest.approx(expected, rel=1e-6)


def test_restore_sparse_values_is_exact_at_points_and_fades_with_distance():
    log_depth = np.full((15, 15), np.log(2.0), np.float32)
    sparse = np.zeros((15, 15), np.float32)
    sparse[7, 7] = 3.0
    out = restore_sparse_values(log_depth, sparse, radius=2.0)
    assert out[7, 7] == pytest.approx(np.log(3.0), abs=1e-6)
    error = np.log(3.0) - np.log(2.0)
    assert out[7, 10] == pytest.approx(np.log(2.0) + error * math.exp(-9 / 8), abs=1e-6)
    assert out[3, 4] == pytest.approx(np.log(2.0) + error * math.exp(-25 / 8), abs=1e-6)


# ----------------------------------------------------------------------------- bounded output
@pytest.mark.parametrize("case", ["one point", "all equal", "0.05 m and 80 m", "ordinary"])
@pytest.mark.parametrize("size", [(48, 64), (200, 264)])
def test_hostile_sparse_values_never_leave_the_stated_bound(case, size, monkeypatch):
    h, w = size
    rgb, sparse = frame(2, h, w, 40)
    if case == "one point":
        sparse[:] = 0
        sparse[h // 3, w // 2] = 2.5
    elif case == "all equal":
        sparse[sparse > 0] = 1.7
    elif case == "0.05 m and 80 m":
        values = sparse[sparse > 0]
        values[: values.size // 2], values[values.size // 2 :] = 0.05, 80.0
        sparse[sparse > 0] = values
    model = wild_model()
    result = quiet_predict(model, rgb, sparse)
    values = sparse[sparse > 0]
    low, high = values.min() / OUTPUT_MARGIN, values.max() * OUTPUT_MARGIN
    assert np.isfinite(result.depth).all()
    assert result.depth.min() >= low * (1 - 1e-6) and result.depth.max() <= high * (1 + 1e-6)
    # the count is that of the pixels an unbounded prediction puts outside; the wild head makes some
    monkeypatch.setattr(inference, "OUTPUT_MARGIN", 1e30)
    unbounded = quiet_predict(model, rgb, sparse).depth
    outside = (unbounded < low) | (unbounded > high)
    assert result.bounded == outside.sum() > 0
    np.testing.assert_allclose(result.depth[~outside], unbounded[~outside], rtol=1e-6)


def test_an_unbounded_mild_model_reports_no_bounded_pixel():
    rgb, sparse = frame(3, 64, 80, 50)
    result = quiet_predict(DepthCompletionNet(TINY).eval(), rgb, sparse)  # untrained: the nearest fill
    assert result.bounded == 0


def test_non_finite_network_output_is_an_error_not_a_result():
    model = DepthCompletionNet(TINY).eval()
    with torch.no_grad():
        model.head.bias.fill_(float("inf"))
    rgb, sparse = frame(4, 48, 64, 30)
    with pytest.raises(BackendOutputError, match="non-finite"):
        quiet_predict(model, rgb, sparse)


# ----------------------------------------------------------------------------- intervals
def test_intervals_are_the_laplace_quantiles_of_the_predicted_scale():
    model = DepthCompletionNet(TINY).eval()  # depth = nearest fill, log b = the initial bias everywhere
    rgb, sparse = frame(5, 48, 64, 30)
    result = quiet_predict(model, rgb, sparse)
    b = math.exp(float(model.uncertainty[1].bias.detach()))
    np.testing.assert_allclose(result.half_width_68, result.depth * math.sinh(LAPLACE_68 * b), rtol=1e-5)
    np.testing.assert_allclose(result.half_width_95, result.depth * math.sinh(LAPLACE_95 * b), rtol=1e-5)
    # the Laplace quantiles themselves: P(|e| <= t) = 1 - exp(-t / b)
    assert 1 - math.exp(-LAPLACE_68) == pytest.approx(0.68) and 1 - math.exp(-LAPLACE_95) == pytest.approx(
        0.95
    )


def test_model_without_uncertainty_gives_no_intervals(tmp_path):
    model = DepthCompletionNet(ModelConfig(widths=(8, 12, 16), refine=8, uncertainty=False))
    path = save_checkpoint(tmp_path / "old.safetensors", model)
    backend = get_backend(f"learned:checkpoint={path}")
    rgb, sparse = frame(6, 96, 128, 40)
    completion = backend.complete_with_uncertainty(rgb, sparse)
    assert completion.half_width_68 is None and completion.half_width_95 is None
    assert completion.depth.shape == (96, 128)


def test_laplace_nll_matches_its_formula():
    depth = torch.tensor([[[[1.0, 2.0], [4.0, 1.0]]]])
    gt = torch.tensor([[[[2.0, 2.0], [1.0, 0.0]]]])  # the last pixel has no truth
    log_b = torch.tensor([[[[0.0, -1.0], [math.log(2.0), 5.0]]]])
    expected = np.mean([math.log(2) / 1 + 0, 0 + -1, math.log(4) / 2 + math.log(2)])
    assert float(laplace_nll(depth, log_b, gt)) == pytest.approx(expected, rel=1e-6)


# ----------------------------------------------------------------------------- warnings
@pytest.mark.parametrize(
    "height, width, points, warns",
    [
        (96, 96, 50, False),
        (95, 200, 50, True),
        (480, 2000, 300, False),
        (480, 2001, 300, True),
        (480, 640, 2000, False),
        (480, 640, 2001, True),
        (150, 200, 1500, False),
        (150, 200, 1501, True),  # 5 % of the 30 000 working pixels
    ],
)
def test_warnings_fire_exactly_where_stated(height, width, points, warns):
    messages = input_warnings(height, width, points, working_downscale(height, width))
    assert bool(messages) == warns, messages


def test_a_raw_depth_map_as_input_warns_once_through_the_backend():
    rgb, sparse = frame(7, 120, 160, 120 * 160 // 2)
    backend = get_backend("learned")
    with pytest.warns(UserWarning, match="linear") as record:
        backend.complete(rgb, sparse)
    assert len(record) == 1
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        backend.complete(*frame(8, 120, 160, 300))


# ----------------------------------------------------------------------------- the shipped model
def test_the_same_scene_at_two_sizes_gives_consistent_depth():
    # one room rendered at 320x240 and at 640x480; the points of the large frame, moved to
    # their 2x2 block, are the small frame's. The network runs at 320x240 for both, so the
    # large frame's depth averaged over 2x2 blocks should match the small frame's up to what the
    # two renderings differ by (measured on rooms 0-2: 0.9-1.4 % of the mean depth; a network
    # run at 640x480, downscale=1, differs by 2.4-4.0 %).
    large = open_dataset("synthetic", frames=1, seed=0, protocol="gt", width=640, height=480)[0]
    small = open_dataset("synthetic", frames=1, seed=0, protocol="gt", width=320, height=240)[0]
    points = sample(large.gt, 300, sampler="uniform", seed=0)
    rows, cols = points.rows // 2, points.cols // 2
    sparse_small = np.zeros((240, 320), np.float32)
    sparse_small[rows, cols] = small.gt[rows, cols]
    keep = sparse_small > 0
    sparse_large = np.zeros((480, 640), np.float32)
    sparse_large[points.rows, points.cols] = large.gt[points.rows, points.cols]
    backend = get_backend("learned")
    depth_small = backend.complete(small.rgb, sparse_small)
    depth_large = backend.complete(large.rgb, sparse_large).reshape(240, 2, 320, 2).mean(axis=(1, 3))
    difference = np.abs(depth_large - depth_small)[~keep].mean() / small.gt[small.gt > 0].mean()
    assert difference < 0.015, difference


# ----------------------------------------------------------------------------- the command line
def _cli_frame(tmp_path):
    from PIL import Image

    rgb, sparse = frame(9, 120, 160, 200)
    Image.fromarray(rgb).save(tmp_path / "rgb.png")
    np.save(tmp_path / "sparse.npy", sparse)
    return rgb, sparse


def test_complete_writes_the_uncertainty_and_a_four_panel_preview(tmp_path, capsys):
    from geosparse.cli import main

    rgb, sparse = _cli_frame(tmp_path)
    path = save_checkpoint(tmp_path / "m.safetensors", wild_model(gain=0.05))
    code = main(
        [
            "complete",
            "--rgb",
            str(tmp_path / "rgb.png"),
            "--sparse",
            str(tmp_path / "sparse.npy"),
            "--backend",
            f"learned:checkpoint={path}",
            "--out",
            str(tmp_path / "dense.npy"),
            "--uncertainty-out",
            str(tmp_path / "sigma.npy"),
            "--preview",
            str(tmp_path / "p.png"),
        ]
    )
    assert code == 0, capsys.readouterr().err
    expected = quiet_predict(wild_model(gain=0.05), rgb, sparse)
    np.testing.assert_allclose(np.load(tmp_path / "sigma.npy"), expected.half_width_68, rtol=1e-5)
    np.testing.assert_allclose(np.load(tmp_path / "dense.npy"), expected.depth, rtol=1e-5)
    assert (tmp_path / "p.png").stat().st_size > 0
    assert "68 % interval half-width" in capsys.readouterr().out


def test_complete_refuses_uncertainty_from_a_backend_without_it_and_writes_nothing(tmp_path, capsys):
    from geosparse.cli import main

    _cli_frame(tmp_path)
    code = main(
        [
            "complete",
            "--rgb",
            str(tmp_path / "rgb.png"),
            "--sparse",
            str(tmp_path / "sparse.npy"),
            "--backend",
            "linear",
            "--out",
            str(tmp_path / "dense.npy"),
            "--uncertainty-out",
            str(tmp_path / "sigma.npy"),
        ]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith("error:") and "predicts no uncertainty" in err[0]
    assert not (tmp_path / "dense.npy").exists() and not (tmp_path / "sigma.npy").exists()


def test_the_library_front_door_checks_its_inputs():
    model = DepthCompletionNet(TINY).eval()
    rgb, sparse = frame(10, 48, 64, 30)
    bad = sparse.copy()
    bad[0, 0] = np.nan
    with pytest.raises(InvalidDepthError, match="NaN"):
        quiet_predict(model, rgb, bad)
    with pytest.raises(InvalidDepthError, match="no point"):
        quiet_predict(model, rgb, np.zeros_like(sparse))
    with pytest.raises(InvalidDepthError, match="float metres"):
        quiet_predict(model, rgb, (sparse * 1000).astype(np.uint16))


@pytest.mark.parametrize("prefill", ["nearest", "linear"])
def test_an_untrained_model_is_its_prefill_and_round_trips(tmp_path, prefill):
    from geosparse.fill import linear_fill, nearest_fill
    from geosparse.learn import load_model

    model = DepthCompletionNet(ModelConfig(widths=(8, 12, 16), refine=8, prefill=prefill)).eval()
    loaded, metadata = load_model(save_checkpoint(tmp_path / "m.safetensors", model))
    assert (
        loaded.config.prefill == prefill and f"log({prefill} prefill / s)" in metadata["inputs"]["channels"]
    )
    rgb, sparse = frame(11, 96, 128, 60)
    expected = (linear_fill if prefill == "linear" else nearest_fill)(sparse)
    np.testing.assert_allclose(quiet_predict(loaded, rgb, sparse).depth, expected, rtol=1e-5)


def test_a_checkpoint_whose_channels_do_not_match_its_prefill_is_refused(tmp_path):
    import json

    from safetensors import safe_open
    from safetensors.torch import save_file

    from geosparse.errors import CheckpointError
    from geosparse.learn import read_checkpoint

    path = save_checkpoint(tmp_path / "m.safetensors", DepthCompletionNet(TINY))
    with safe_open(str(path), framework="pt") as fh:
        metadata = json.loads(fh.metadata()["geosparse"])
        tensors = {name: fh.get_tensor(name) for name in fh.keys()}
    metadata["model"]["prefill"] = "nearest"  # the channels still say linear
    save_file(tensors, str(path), metadata={"geosparse": json.dumps(metadata)})
    with pytest.raises(CheckpointError, match="input channels"):
        read_checkpoint(path)


def test_interval_quantiles_are_those_of_the_normalised_validation_error():
    from geosparse.learn.inputs import frame_inputs
    from geosparse.learn.training import interval_quantiles

    model = DepthCompletionNet(TINY).eval()  # depth = linear fill, b = exp(initial bias) everywhere
    rng = np.random.default_rng(12)
    batches, ratios = [], []
    for i in range(3):
        rgb, sparse = frame(20 + i, 48, 64, 40)
        gt = (sparse.max() * rng.uniform(0.5, 1.0, sparse.shape)).astype(np.float32)
        gt[:3] = 0  # no truth there
        inputs = frame_inputs(rgb, sparse, "linear")
        batches.append({**{k: v[None] for k, v in inputs.items()}, "gt": torch.from_numpy(gt)[None, None]})
        b = math.exp(float(model.uncertainty[1].bias.detach()))
        valid = gt > 0
        ratios.append(np.abs(np.log(gt[valid]) - np.log(inputs["prefill"][0].numpy()[valid])) / b)
    quantiles = interval_quantiles(model, batches, torch.device("cpu"))
    expected = np.quantile(np.concatenate(ratios), [0.68, 0.95])
    assert quantiles["68"] == pytest.approx(expected[0], rel=1e-4) and quantiles["95"] == pytest.approx(
        expected[1], rel=1e-4
    )
    assert quantiles["pixels"] == sum(r.size for r in ratios)


def test_the_backend_uses_the_checkpoints_interval_quantiles(tmp_path):
    model = DepthCompletionNet(TINY).eval()
    path = save_checkpoint(tmp_path / "m.safetensors", model, intervals={"68": 0.5, "95": 2.0})
    rgb, sparse = frame(13, 96, 128, 60)
    completion = get_backend(f"learned:checkpoint={path}").complete_with_uncertainty(rgb, sparse)
    b = math.exp(float(model.uncertainty[1].bias.detach()))
    np.testing.assert_allclose(completion.half_width_68, completion.depth * math.sinh(0.5 * b), rtol=1e-5)
    np.testing.assert_allclose(completion.half_width_95, completion.depth * math.sinh(2.0 * b), rtol=1e-5)
    bad = save_checkpoint(tmp_path / "bad.safetensors", model, intervals={"68": 2.0, "95": 1.0})
    from geosparse.errors import CheckpointError

    with pytest.raises(CheckpointError, match="interval quantiles"):
        get_backend(f"learned:checkpoint={bad}")
