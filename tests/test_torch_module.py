"""The torch-module backend: a PyTorch network of one's own, its inputs in the stated order,
normalisation, units, padding and dtype, weights from safetensors, pickle refused unless asked."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="torch is not installed (pip install 'geosparse[torch]')")
from safetensors.torch import save_file  # noqa: E402

from geosparse import Intrinsics  # noqa: E402
from geosparse.cli import main  # noqa: E402
from geosparse.completion import TorchModuleBackend, check_backend_spec, complete, get_backend  # noqa: E402
from geosparse.errors import BackendOutputError, CheckpointError, ConfigError, PluginError  # noqa: E402

NETS = Path(__file__).resolve().parent / "torch_nets.py"
H, W = 20, 30


def _frame(seed=0):
    rng = np.random.default_rng(seed)
    rgb = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
    sparse = np.zeros((H, W), np.float32)
    flat = rng.choice(H * W, 15, replace=False)
    sparse.flat[flat] = rng.uniform(8, 12, 15).astype(np.float32)
    return rgb, sparse


def _spec(net, **options):
    return ",".join([f"torch-module:model={NETS}:{net}", *(f"{k}={v}" for k, v in options.items())])


@pytest.fixture
def weights(tmp_path):
    path = tmp_path / "mean.safetensors"
    save_file({"gain": torch.tensor(1.0)}, str(path))
    return path


def test_weights_from_safetensors_and_the_stated_inputs(weights):
    rgb, sparse = _frame()
    mean = sparse[sparse > 0].astype(np.float64).mean()
    inputs = "inputs=rgb+sparse+mask"
    untrained = complete(rgb, sparse, backend=_spec("MeanNet") + "," + inputs)
    trained = complete(rgb, sparse, backend=_spec("MeanNet", weights=weights) + "," + inputs)
    assert untrained.dtype == trained.dtype == np.float32 and trained.shape == (H, W)
    np.testing.assert_allclose(trained, mean, rtol=1e-6)
    np.testing.assert_allclose(untrained, 0.5 * mean, rtol=1e-6)
    # millimetres in and out: the network sees sparse x 1000, its output is divided back
    mm = complete(
        rgb, sparse, backend=_spec("MeanNet", weights=weights, inputs="rgb+sparse+mask", depth_scale=1000)
    )
    np.testing.assert_allclose(mm, mean, rtol=1e-6)
    as_dict = complete(
        rgb, sparse, backend=_spec("DictNet", weights=weights, inputs="rgb+sparse+mask", output="pred")
    )
    np.testing.assert_array_equal(as_dict, trained)


@pytest.mark.parametrize(
    "normalisation, expected",
    [
        ("unit", lambda red: red / 255.0),
        ("raw", lambda red: red.astype(np.float64)),
        ("imagenet", lambda red: (red / 255.0 - 0.485) / 0.229),
    ],
)
def test_rgb_normalisation(normalisation, expected):
    rgb, sparse = _frame()
    dense = complete(rgb, sparse, backend=_spec("RedNet", rgb=normalisation))
    np.testing.assert_allclose(dense, 10 + expected(rgb[..., 0]) / 100, rtol=1e-6, atol=1e-6)


def test_intrinsics_as_K_or_four_numbers():
    rgb, sparse = _frame()
    intrinsics = Intrinsics(100.0, 101.0, 15.0, 10.0)
    for net, inputs in (("FocalNet", "sparse+K"), ("FocalNet4", "sparse+intrinsics")):
        dense = complete(rgb, sparse, intrinsics, backend=_spec(net, inputs=inputs))
        np.testing.assert_allclose(dense, 10.0, rtol=1e-6)
    with pytest.raises(ConfigError, match="takes the camera intrinsics; give them"):
        complete(rgb, sparse, backend=_spec("FocalNet", inputs="sparse+K"))


def test_padding_to_a_multiple_and_back(weights):
    rgb, sparse = _frame()
    options = dict(weights=weights, inputs="rgb+sparse+mask")
    with pytest.raises(Exception, match="multiples of 8"):
        complete(rgb, sparse, backend=_spec("PaddedMeanNet", **options))
    dense = complete(rgb, sparse, backend=_spec("PaddedMeanNet", multiple_of=8, **options))
    np.testing.assert_allclose(dense, sparse[sparse > 0].astype(np.float64).mean(), rtol=1e-6)


def test_half_precision_comes_back_as_float32_metres(weights):
    rgb, sparse = _frame()
    dense = complete(
        rgb, sparse, backend=_spec("MeanNet", weights=weights, inputs="rgb+sparse+mask", dtype="bfloat16")
    )
    assert dense.dtype == np.float32
    np.testing.assert_allclose(dense, sparse[sparse > 0].mean(), rtol=2e-2)


def test_pickle_checkpoints_are_refused_unless_unsafe_is_passed(tmp_path):
    path = tmp_path / "mean.pt"
    torch.save({"state_dict": {"gain": torch.tensor(1.0)}}, path)
    rgb, sparse = _frame()
    with pytest.raises(
        CheckpointError, match=r"mean.pt is a pickle checkpoint: loading a pickle runs any code"
    ):
        get_backend(_spec("MeanNet", weights=path, inputs="rgb+sparse+mask"))
    dense = complete(
        rgb, sparse, backend=_spec("MeanNet", weights=path, inputs="rgb+sparse+mask", unsafe_pickle=True)
    )
    np.testing.assert_allclose(dense, sparse[sparse > 0].astype(np.float64).mean(), rtol=1e-6)


def test_bad_networks_and_checkpoints_say_what_is_wrong(tmp_path):
    rgb, sparse = _frame()
    wrong = tmp_path / "wrong.safetensors"
    save_file({"bias": torch.tensor(1.0)}, str(wrong))
    with pytest.raises(CheckpointError, match="wrong.safetensors does not fit the network: .*gain"):
        get_backend(_spec("MeanNet", weights=wrong))
    (tmp_path / "junk.safetensors").write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="junk.safetensors is not a readable safetensors file"):
        get_backend(_spec("MeanNet", weights=tmp_path / "junk.safetensors"))
    with pytest.raises(
        BackendOutputError, match=r"returned a tensor of shape \(1, 20, 30\); it must be \(B, 1, H, W\)"
    ):
        complete(rgb, sparse, backend=_spec("Flat"))
    with pytest.raises(BackendOutputError, match=r"returned a dict with keys \['confidence', 'pred'\]; name"):
        complete(rgb, sparse, backend=_spec("DictNet", inputs="rgb+sparse+mask"))
    with pytest.raises(
        ConfigError, match="inputs must be distinct names among rgb, sparse, mask, intrinsics, K"
    ):
        get_backend(_spec("MeanNet", inputs="rgb+depth"))
    with pytest.raises(ConfigError, match="option rgb of backend 'torch-module' must be one of 'unit'"):
        check_backend_spec(_spec("MeanNet", rgb="bgr"))
    with pytest.raises(PluginError, match="torch_nets.py has no 'Missing'"):
        get_backend(_spec("Missing"))
    with pytest.raises(PluginError, match="is a int, not a torch.nn.Module"):
        TorchModuleBackend(3)


def test_the_cli_completes_with_a_network_of_ones_own(tmp_path, weights, capsys):
    from PIL import Image

    rgb, sparse = _frame()
    Image.fromarray(rgb).save(tmp_path / "rgb.png")
    np.save(tmp_path / "sparse.npy", sparse)
    spec = _spec("MeanNet", weights=weights, inputs="rgb+sparse+mask")
    args = ["complete", "--rgb", tmp_path / "rgb.png", "--sparse", tmp_path / "sparse.npy", "--backend", spec]
    assert main([*map(str, args), "--out", str(tmp_path / "dense.npy")]) == 0
    capsys.readouterr()
    np.testing.assert_allclose(
        np.load(tmp_path / "dense.npy"), sparse[sparse > 0].astype(np.float64).mean(), rtol=1e-6
    )
    pickle = tmp_path / "mean.pt"
    torch.save({"gain": torch.tensor(1.0)}, pickle)
    spec = _spec("MeanNet", weights=pickle, inputs="rgb+sparse+mask")
    args = ["complete", "--rgb", tmp_path / "rgb.png", "--sparse", tmp_path / "sparse.npy", "--backend", spec]
    assert main([*map(str, args), "--out", str(tmp_path / "again.npy")]) == 2
    # 10 m indoors draws the depth-range warning; the refusal is the one error line
    err = [line for line in capsys.readouterr().err.strip().splitlines() if not line.startswith("warning: ")]
    assert len(err) == 1 and err[0].startswith("error: ") and "unsafe_pickle=true" in err[0]
    assert not (tmp_path / "again.npy").exists()
