"""Checkpoints damaged at the tensor level, and a save interrupted half way."""

from __future__ import annotations

import json

import pytest

torch = pytest.importorskip("torch")
safetensors_torch = pytest.importorskip("safetensors.torch")

from safetensors import safe_open  # noqa: E402

from geosparse.errors import CheckpointError  # noqa: E402
from geosparse.learn import DepthCompletionNet, ModelConfig, read_checkpoint, save_checkpoint  # noqa: E402
from geosparse.learn import checkpoint as checkpoint_module  # noqa: E402

TINY = ModelConfig(widths=(8, 12, 16), refine=8)


def _saved(tmp_path):
    model = DepthCompletionNet(TINY)
    with torch.no_grad():
        for i, p in enumerate(model.parameters()):
            p.copy_(torch.linspace(-1, 1, p.numel()).reshape(p.shape) * (i + 1) / 10)
    return model, save_checkpoint(tmp_path / "m.safetensors", model, training={"note": "x"})


def _rewrite(path, change_tensors=None, change_metadata=None):
    """Write the checkpoint again with its tensors and/or its JSON header changed."""
    with safe_open(str(path), framework="pt") as fh:
        header = dict(fh.metadata())
        tensors = {name: fh.get_tensor(name) for name in fh.keys()}
    if change_tensors:
        change_tensors(tensors)
    if change_metadata:
        metadata = json.loads(header["geosparse"])
        change_metadata(metadata)
        header["geosparse"] = json.dumps(metadata)
    safetensors_torch.save_file(tensors, str(path), metadata=header)


def _first_float(tensors, prefix="model."):
    return next(
        k for k, v in tensors.items() if k.startswith(prefix) and v.is_floating_point() and v.numel() > 1
    )


def _set(name_of, value):
    def change(tensors):
        name = name_of(tensors)
        tensor = tensors[name].clone()
        tensor.view(-1)[1] = value
        tensors[name] = tensor

    return change


def _retype(tensors):
    name = _first_float(tensors)
    tensors[name] = tensors[name].double()


def _reshape(tensors):
    name = _first_float(tensors)
    tensors[name] = torch.zeros(tensors[name].numel() + 1)


def _extra(tensors):
    tensors["model.extra.weight"] = torch.zeros(3)


def _missing(tensors):
    del tensors[_first_float(tensors)]


def _last_float(tensors):
    return [
        k for k, v in tensors.items() if k.startswith("model.") and v.is_floating_point() and v.numel() > 1
    ][-1]


@pytest.mark.parametrize(
    "change, message",
    [
        (_set(_first_float, float("nan")), "holds NaN/inf"),
        (_set(_last_float, float("inf")), "holds NaN/inf"),
        (_set(_last_float, float("-inf")), "holds NaN/inf"),
        (_retype, "torch.float64, the architecture needs .* torch.float32"),
        (_reshape, r"is \(\d+,\) torch.float32, the architecture needs"),
        (_extra, r"unexpected tensors \['extra.weight'\]"),
        (_missing, r"missing tensors \['"),
    ],
)
def test_a_damaged_tensor_is_refused_with_one_line(tmp_path, change, message):
    _, path = _saved(tmp_path)
    _rewrite(path, change_tensors=change)
    with pytest.raises(CheckpointError, match=message) as info:
        read_checkpoint(path)
    assert "\n" not in str(info.value) and str(path) in str(info.value)


@pytest.mark.parametrize(
    "change",
    [
        lambda m: m["inputs"].pop("channels"),
        lambda m: m["inputs"].update(channels=[]),
        lambda m: m.pop("inputs"),
        lambda m: m["inputs"].update(channels=m["inputs"]["channels"][::-1]),
    ],
)
def test_a_checkpoint_without_the_fed_input_channels_is_refused(tmp_path, change):
    _, path = _saved(tmp_path)
    _rewrite(path, change_metadata=change)
    with pytest.raises(CheckpointError, match="expects input channels"):
        read_checkpoint(path)


def test_optimizer_tensors_are_not_checked_as_model_tensors(tmp_path):
    # a training run's optimizer state sits beside the model; it is not a model tensor
    _, path = _saved(tmp_path)
    _rewrite(
        path, change_tensors=lambda t: t.update({"optimizer.0.exp_avg": torch.zeros(2, dtype=torch.float64)})
    )
    checkpoint = read_checkpoint(path)
    assert set(checkpoint.optimizer_tensors) == {"0.exp_avg"}


def test_a_save_killed_half_way_leaves_the_previous_checkpoint(tmp_path, monkeypatch):
    model, path = _saved(tmp_path)
    before = path.read_bytes()
    real = checkpoint_module.save_file

    def killed(tensors, filename, metadata=None):
        real(tensors, filename, metadata=metadata)
        with open(filename, "r+b") as fh:  # the process dies with half the file written
            fh.truncate(len(before) // 2)
        raise KeyboardInterrupt

    monkeypatch.setattr(checkpoint_module, "save_file", killed)
    other = DepthCompletionNet(TINY)
    with pytest.raises(KeyboardInterrupt):
        save_checkpoint(path, other)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.safetensors"], "no partial file left"
    loaded = read_checkpoint(path)
    for name, tensor in model.state_dict().items():
        assert torch.equal(loaded.model_tensors[name], tensor)
    # a new file killed half way leaves nothing at all
    with pytest.raises(KeyboardInterrupt):
        save_checkpoint(tmp_path / "new.safetensors", other)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.safetensors"]


def test_a_training_checkpoint_round_trips_the_optimizer_and_its_state(tmp_path):
    model, _ = _saved(tmp_path)
    optimizer = torch.optim.AdamW(model.parameters(), lr=1e-3)
    inputs = {
        "rgb": torch.full((1, 3, 16, 16), 0.5),
        "sparse": torch.zeros(1, 1, 16, 16),
        "prefill": torch.full((1, 1, 16, 16), 2.0),
        "distance": torch.ones(1, 1, 16, 16),
    }
    inputs["sparse"][0, 0, 3, 4] = 2.0
    model(**inputs).mean().backward()
    optimizer.step()
    path = save_checkpoint(
        tmp_path / "t.safetensors",
        model,
        optimizer=optimizer,
        train_state={"step": 7, "rng": [1, 2]},
        intervals={"68": 0.9, "95": 2.5},
        training={"command": "train"},
    )
    checkpoint = read_checkpoint(path)
    assert checkpoint.train_state == {"step": 7, "rng": [1, 2]}
    assert checkpoint.metadata["intervals"] == {"68": 0.9, "95": 2.5}
    assert checkpoint.metadata["training"] == {"command": "train"}
    groups = json.loads(json.dumps(optimizer.state_dict()["param_groups"]))  # tuples become lists
    assert checkpoint.metadata["optimizer_param_groups"] == groups
    state = optimizer.state_dict()["state"]
    expected = {
        f"{i}.{name}": torch.as_tensor(v) for i, values in state.items() for name, v in values.items()
    }
    assert set(checkpoint.optimizer_tensors) == set(expected) and expected
    for name, tensor in expected.items():
        assert torch.equal(checkpoint.optimizer_tensors[name], tensor), name
    for name, tensor in model.state_dict().items():
        assert torch.equal(checkpoint.model_tensors[name], tensor), name
    built = checkpoint.build_model()
    assert not built.training and checkpoint.model_config == TINY
    with torch.no_grad():
        assert torch.equal(built(**inputs), model.eval()(**inputs))
    assert read_checkpoint(_saved(tmp_path)[1]).train_state is None
