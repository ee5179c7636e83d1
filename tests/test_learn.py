"""The learned backend: network, inputs, checkpoints, training loop, resumption, CLI."""

from __future__ import annotations

import json
import math
import signal
import struct

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("safetensors")

from geosparse.cli import main  # noqa: E402
from geosparse.completion import get_backend  # noqa: E402
from geosparse.completion.interpolation import LinearBackend  # noqa: E402
from geosparse.datasets import open_dataset  # noqa: E402
from geosparse.errors import (  # noqa: E402
    CheckpointError,
    ConfigError,
    InvalidDepthError,
    ModelUnavailableError,
    ShapeMismatchError,
)
from geosparse.fill import linear_fill  # noqa: E402
from geosparse.learn import (  # noqa: E402
    DepthCompletionNet,
    ModelConfig,
    SceneCache,
    TrainConfig,
    TrainingTransform,
    load_model,
    nearest_prefill,
    pad_frame,
    parameter_count,
    predict,
    read_checkpoint,
    save_checkpoint,
    train,
)
from geosparse.learn.data import check_held_out  # noqa: E402
from geosparse.learn.inputs import frame_inputs  # noqa: E402
from geosparse.learn.model import laplace_nll  # noqa: E402
from geosparse.learn.training import learning_rate  # noqa: E402
from geosparse.samplers import sample  # noqa: E402
from geosparse.torch import FrameDataset  # noqa: E402

TINY_MODEL = ModelConfig(widths=(8, 12, 16), refine=8)


def tiny_config(out, **changes) -> TrainConfig:
    settings = dict(
        out=str(out),
        samplers=("uniform", "poisson-disk"),
        protocols=("gt", "sensor"),
        k=(20, 60),
        steps=6,
        batch=2,
        size=(48, 40),
        scenes=4,
        validation_scenes=2,
        validate_every=3,
        checkpoint_every=3,
        log_every=1,
        model=TINY_MODEL,
        progress=False,
        threads=1,
    )
    settings.update(changes)
    return TrainConfig(**settings)


def random_inputs(seed: int, batch: int = 2, height: int = 32, width: int = 48, k: int = 30):
    rng = np.random.default_rng(seed)
    rgb = torch.from_numpy(rng.random((batch, 3, height, width), dtype=np.float32))
    sparse = np.zeros((batch, height, width), np.float32)
    for b in range(batch):
        flat = rng.choice(height * width, k, replace=False)
        sparse[b].flat[flat] = rng.uniform(1.0, 4.0, k)
    fills = [nearest_prefill(s) for s in sparse]
    return {
        "rgb": rgb,
        "sparse": torch.from_numpy(sparse)[:, None],
        "prefill": torch.from_numpy(np.stack([f[0] for f in fills]))[:, None],
        "distance": torch.from_numpy(np.stack([f[1] for f in fills]))[:, None],
    }


def randomise_head(model: DepthCompletionNet, seed: int = 0) -> DepthCompletionNet:
    generator = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        model.head.weight.copy_(0.1 * torch.randn(model.head.weight.shape, generator=generator))
        model.head.bias.fill_(0.05)
    return model.eval()


# ----------------------------------------------------------------------------- inputs and network
def test_nearest_prefill_matches_brute_force():
    rng = np.random.default_rng(3)
    sparse = np.zeros((13, 17), np.float32)
    sparse.flat[rng.choice(sparse.size, 9, replace=False)] = rng.uniform(1, 5, 9)
    prefill, distance = nearest_prefill(sparse)
    rows, cols = np.nonzero(sparse)
    for r in range(13):
        for c in range(17):
            d = np.hypot(rows - r, cols - c)
            assert distance[r, c] == pytest.approx(d.min(), abs=1e-5)
            assert prefill[r, c] in sparse[rows, cols][np.isclose(d, d.min())]


def test_untrained_network_returns_the_prefill():
    # the zero-initialised head makes the network the identity on the nearest pre-fill
    inputs = random_inputs(0)
    model = DepthCompletionNet(TINY_MODEL).eval()
    with torch.no_grad():
        out = model(**inputs)
    assert torch.allclose(out, inputs["prefill"], rtol=1e-6)


def test_network_is_scale_free():
    inputs = random_inputs(1)
    model = randomise_head(DepthCompletionNet(TINY_MODEL))
    scaled = {**inputs, "sparse": inputs["sparse"] * 7.5, "prefill": inputs["prefill"] * 7.5}
    with torch.no_grad():
        out, out_scaled = model(**inputs), model(**scaled)
    assert not torch.allclose(out, inputs["prefill"], rtol=1e-3)  # the head does change the output
    assert torch.allclose(out_scaled, 7.5 * out, rtol=1e-5)


def test_network_rejects_sizes_it_cannot_halve():
    inputs = random_inputs(2, height=30)
    with pytest.raises(ShapeMismatchError, match="multiple of 8"):
        DepthCompletionNet(TINY_MODEL)(**inputs)


def test_default_network_is_small():
    assert parameter_count(DepthCompletionNet()) < 1_000_000


def test_predict_pads_and_cuts_back_without_shifting():
    # an untrained model returns its (linear) pre-fill: any shift of the padding would show
    rng = np.random.default_rng(4)
    h, w = 29, 37
    sparse = np.zeros((h, w), np.float32)
    sparse.flat[rng.choice(h * w, 25, replace=False)] = rng.uniform(1, 3, 25)
    rgb = rng.integers(0, 255, (h, w, 3), dtype=np.uint8)
    padded_rgb, padded_sparse = pad_frame(rgb, sparse, 8)
    assert (
        padded_sparse.shape == (32, 40)
        and (padded_sparse[h:] == 0).all()
        and (padded_sparse[:, w:] == 0).all()
    )
    assert (padded_rgb[h:, :w] == rgb[-1]).all()
    dense = predict(DepthCompletionNet(TINY_MODEL).eval(), rgb, sparse)
    assert dense.shape == (h, w) and dense.dtype == np.float32
    np.testing.assert_allclose(dense, linear_fill(sparse), rtol=1e-6)


# ----------------------------------------------------------------------------- checkpoints
def test_checkpoint_round_trip_is_exact(tmp_path):
    model = randomise_head(DepthCompletionNet(TINY_MODEL), seed=5)
    path = save_checkpoint(tmp_path / "m.safetensors", model, training={"note": "test"})
    loaded, metadata = load_model(path)
    assert metadata["training"] == {"note": "test"} and metadata["model"] == TINY_MODEL.to_dict()
    for name, tensor in model.state_dict().items():
        assert torch.equal(loaded.state_dict()[name], tensor), name
    inputs = random_inputs(6)
    with torch.no_grad():
        assert torch.equal(loaded(**inputs), model(**inputs))


def _rewrite_metadata(path, change):
    """Rewrite the JSON header of a safetensors file with ``change(metadata)`` applied."""
    data = path.read_bytes()
    (size,) = struct.unpack("<Q", data[:8])
    header = json.loads(data[8 : 8 + size])
    metadata = json.loads(header["__metadata__"]["geosparse"])
    change(metadata)
    header["__metadata__"]["geosparse"] = json.dumps(metadata)
    text = json.dumps(header).encode()
    text += b" " * (-len(text) % 8)
    path.write_bytes(struct.pack("<Q", len(text)) + text + data[8 + size :])


@pytest.mark.parametrize(
    "damage, message",
    [
        ("missing", "does not exist"),
        ("truncated", "not a readable safetensors file"),
        ("garbage", "not a readable safetensors file"),
        ("architecture", "architecture"),
        ("channels", "input channels"),
        ("widths", "does not match its architecture|tensor"),
        ("version", "format version"),
    ],
)
def test_bad_checkpoints_give_one_clear_error(tmp_path, damage, message):
    path = save_checkpoint(tmp_path / "m.safetensors", DepthCompletionNet(TINY_MODEL))
    if damage == "missing":
        path = tmp_path / "absent.safetensors"
    elif damage == "truncated":
        path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    elif damage == "garbage":
        path.write_bytes(np.random.default_rng(0).bytes(4000))
    elif damage == "architecture":
        _rewrite_metadata(path, lambda m: m.update(architecture="resnet-18"))
    elif damage == "channels":
        _rewrite_metadata(path, lambda m: m["inputs"].update(channels=["red", "green", "blue", "sparse"]))
    elif damage == "widths":
        _rewrite_metadata(path, lambda m: m["model"].update(widths=[8, 12, 24]))
    elif damage == "version":
        _rewrite_metadata(path, lambda m: m.update(format_version=99))
    with pytest.raises(CheckpointError, match=message) as info:
        read_checkpoint(path)
    assert "\n" not in str(info.value) and str(path) in str(info.value)
    assert isinstance(info.value, ModelUnavailableError)


def test_bad_checkpoint_on_the_command_line(tmp_path, capsys):
    rgb, sparse = tmp_path / "rgb.png", tmp_path / "sparse.npy"
    from PIL import Image

    Image.fromarray(np.zeros((32, 32, 3), np.uint8)).save(rgb)
    values = np.zeros((32, 32), np.float32)
    values[::8, ::8] = 2.0
    np.save(sparse, values)
    bad = tmp_path / "bad.safetensors"
    bad.write_bytes(b"not a checkpoint")
    out = tmp_path / "dense.npy"
    code = main(
        [
            "complete",
            "--rgb",
            str(rgb),
            "--sparse",
            str(sparse),
            "--backend",
            f"learned:checkpoint={bad}",
            "--out",
            str(out),
        ]
    )
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("error: ") and err.count("\n") == 1 and "bad.safetensors" in err
    assert not out.exists()


# ----------------------------------------------------------------------------- the backend
def test_backend_errors_are_those_of_every_backend(tmp_path):
    path = save_checkpoint(tmp_path / "m.safetensors", DepthCompletionNet(TINY_MODEL))
    backend = get_backend(f"learned:checkpoint={path}")
    rgb = np.zeros((20, 24, 3), np.uint8)
    with pytest.raises(InvalidDepthError, match="no point"):
        backend.complete(rgb, np.zeros((20, 24), np.float32))
    with pytest.raises(ShapeMismatchError):
        backend.complete(rgb, np.ones((21, 24), np.float32))
    with pytest.raises(
        ConfigError,
        match=(
            r"^unknown option steps for backend .learned.; "
            r"options are checkpoint, device, threads, downscale$"
        ),
    ):
        get_backend(f"learned:checkpoint={path},steps=3")
    if not torch.cuda.is_available():
        with pytest.raises(ModelUnavailableError, match="CUDA"):
            get_backend(f"learned:checkpoint={path},device=cuda")


def test_shipped_model_is_in_the_package_and_describes_itself():
    from geosparse.completion.learned import shipped_checkpoint_path

    path = shipped_checkpoint_path()
    assert path.is_file() and path.stat().st_size < 5_000_000
    training = read_checkpoint(path).metadata["training"]
    assert training["command"][:2] == ["geosparse", "train"] and training["step"] > 0


@pytest.mark.slow
def test_shipped_model_completes_held_out_frames_better_than_linear():
    frames = open_dataset("synthetic", frames=3, seed=0, protocol="gt", width=160, height=120)
    backend, linear = get_backend("learned"), LinearBackend()
    errors = {"learned": [], "linear": []}
    for i, frame in enumerate(frames):
        sparse = sample(frame.depth, 200, sampler="uniform", seed=i).depth
        for name, b in (("learned", backend), ("linear", linear)):
            dense = b.complete(frame.rgb, sparse)
            assert dense.shape == frame.gt.shape and dense.dtype == np.float32 and np.isfinite(dense).all()
            errors[name].append(np.abs(dense - frame.gt).mean())
    assert np.mean(errors["learned"]) < 0.9 * np.mean(errors["linear"])


# ----------------------------------------------------------------------------- training data
def test_scene_cache_holds_the_synthetic_dataset_frames(tmp_path):
    cache = SceneCache(tmp_path, 1, 48, 40)
    cache.ensure(2, progress=False)
    reference = open_dataset("synthetic", frames=2, seed=1, protocol="sensor", width=48, height=40)
    for protocol in ("gt", "sensor"):
        cached = cache.frames(2, protocol)
        for i in range(2):
            frame, truth = cached[i], reference[i]
            assert frame.id == truth.id and frame.intrinsics == truth.intrinsics
            np.testing.assert_array_equal(frame.rgb, truth.rgb)
            np.testing.assert_array_equal(frame.gt, truth.gt)
            np.testing.assert_array_equal(frame.depth, truth.depth if protocol == "sensor" else truth.gt)


def test_training_scenes_are_not_held_out_scenes():
    check_held_out(SceneCache("unused", 1, 160, 120).scene_seeds(2000))
    test_scene = open_dataset("synthetic", frames=3, seed=0).scene_seed(2)
    with pytest.raises(ConfigError, match="held-out"):
        check_held_out([123, test_scene])


def test_training_transform_is_reproducible_and_varies(tmp_path):
    cache = SceneCache(tmp_path, 1, 48, 40)
    cache.ensure(2, progress=False)
    transform = TrainingTransform(["uniform", "poisson-disk"], (20, 60), (48, 40), 8, seed=3)
    dataset = FrameDataset(cache.frames(2, "sensor"), transform)
    first, again = dataset[1], dataset[1]
    for name in ("rgb", "sparse", "prefill", "distance", "gt"):
        assert torch.equal(first[name], again[name])
    assert first["rgb"].shape == (3, 40, 48) and 20 <= first["k"] <= 60
    dataset.set_epoch(1)
    assert not torch.equal(dataset[1]["sparse"], first["sparse"])
    choices = set()
    for epoch in range(8):
        dataset.set_epoch(epoch)
        choices.add(dataset[0]["sampler"])
    assert choices == {0, 1}


def test_training_transform_crops_larger_frames_and_pads(tmp_path):
    cache = SceneCache(tmp_path, 1, 64, 48)
    cache.ensure(1, progress=False)
    frames = cache.frames(1, "gt")
    transform = TrainingTransform(["uniform"], (30, 30), (40, 36), 16, seed=0, augment=False)
    item = FrameDataset(frames, transform)[0]
    assert item["rgb"].shape == (3, 48, 48) and item["k"] == 30  # 40x36 padded to multiples of 16
    gt = frames[0].gt
    top, left = (48 - 36) // 2, (64 - 40) // 2
    np.testing.assert_array_equal(item["gt"][0, :36, :40].numpy(), gt[top : top + 36, left : left + 40])
    assert (item["gt"][0, 36:] == 0).all() and (item["gt"][0, :, 40:] == 0).all()
    sparse = item["sparse"][0].numpy()
    rows, cols = np.nonzero(sparse)
    np.testing.assert_array_equal(sparse[rows, cols], gt[rows + top, cols + left])


def test_learning_rate_warms_up_then_decays():
    values = [learning_rate(1.0, p) for p in np.linspace(0, 1, 101)]
    peak = int(np.argmax(values))
    assert 0 < peak <= 4 and values[0] < 0.1
    assert all(a >= b for a, b in zip(values[peak:], values[peak + 1 :]))
    assert values[-1] == pytest.approx(0.05)


# ----------------------------------------------------------------------------- the training loop
def _model_tensors(path):
    checkpoint = read_checkpoint(path)
    return checkpoint.model_tensors, checkpoint.optimizer_tensors


@pytest.mark.slow
def test_resumed_run_ends_with_the_weights_of_an_uninterrupted_one(tmp_path):
    whole = train(tiny_config(tmp_path / "whole"))
    assert whole.steps == 6 and whole.resumed_from == 0

    def interrupt_at_step_two(step, row):
        if step == 2:
            signal.raise_signal(signal.SIGINT)

    with pytest.raises(KeyboardInterrupt):
        train(tiny_config(tmp_path / "cut"), on_step=interrupt_at_step_two)
    assert read_checkpoint(tmp_path / "cut" / "last.safetensors").train_state["step"] == 2
    assert json.loads((tmp_path / "cut" / "run.json").read_text())["status"] == "interrupted"
    resumed = train(tiny_config(tmp_path / "cut"))
    assert resumed.resumed_from == 2 and resumed.steps == 6
    (model_a, optim_a), (model_b, optim_b) = (
        _model_tensors(tmp_path / d / "last.safetensors") for d in ("whole", "cut")
    )
    assert set(optim_a) == set(optim_b) and optim_a
    for name in model_a:
        assert torch.equal(model_a[name], model_b[name]), name
    for name in optim_a:
        assert torch.equal(optim_a[name], optim_b[name]), name
    rows = [(tmp_path / d / "train.csv").read_text().splitlines() for d in ("whole", "cut")]
    assert [r.split(",")[:5] for r in rows[0]] == [r.split(",")[:5] for r in rows[1]]  # step..val_rmse
    for name in ("best.safetensors", "curves.png", "run.json"):
        assert (tmp_path / "cut" / name).is_file()
    again = train(tiny_config(tmp_path / "cut"))  # finished: nothing more to do
    assert again.steps == 6 and again.resumed_from == 6


@pytest.mark.slow
def test_training_depends_on_the_seed(tmp_path):
    a = train(tiny_config(tmp_path / "a", steps=2, validate_every=2, checkpoint_every=2))
    b = train(tiny_config(tmp_path / "b", steps=2, validate_every=2, checkpoint_every=2, seed=1))
    weights_a, weights_b = (_model_tensors(r.out_dir / "last.safetensors")[0] for r in (a, b))
    assert any(not torch.equal(weights_a[n], weights_b[n]) for n in weights_a)


def test_resume_refuses_other_settings(tmp_path):
    train(tiny_config(tmp_path / "run", steps=1, validate_every=1, checkpoint_every=1))
    with pytest.raises(ConfigError, match="other settings.*samplers"):
        train(
            tiny_config(
                tmp_path / "run", steps=1, validate_every=1, checkpoint_every=1, samplers=("uniform",)
            )
        )


@pytest.mark.slow
def test_tiny_model_overfits_a_few_frames_far_below_linear(tmp_path):
    # four fixed scenes, fresh sparse points every epoch: the loop must learn the scenes from
    # their images (measured: 0.54 of linear's MAE; an untrained model is the nearest fill, ≈ 1.05)
    config = tiny_config(
        tmp_path / "fit",
        samplers=("uniform",),
        protocols=("gt",),
        scenes=4,
        batch=4,
        steps=200,
        validate_every=200,
        checkpoint_every=200,
        log_every=50,
        augment=False,
        learning_rate=1e-2,
        size=(48, 40),
        k=(30, 30),
        model=ModelConfig((8, 16), refine=8),
    )
    result = train(config)
    model, _ = load_model(result.out_dir / "last.safetensors")
    frames = SceneCache(tmp_path / "fit" / "cache", 1, 48, 40).frames(4, "gt")
    errors = {"learned": [], "linear": []}
    for i in range(4):
        frame = frames[i]
        sparse = sample(frame.gt, 30, sampler="uniform", seed=100 + i).depth
        errors["learned"].append(np.abs(predict(model, frame.rgb, sparse) - frame.gt).mean())
        errors["linear"].append(np.abs(LinearBackend().complete(frame.rgb, sparse) - frame.gt).mean())
    assert np.mean(errors["learned"]) < 0.7 * np.mean(errors["linear"]), errors
    # the uncertainty branch learnt: its NLL falls far below the untrained model's (-0.84), and
    # below even that of the best constant scale of each frame for the same depths,
    # 1 + log(mean |log error|) (measured: -1.67 against -1.60; training is deterministic on CPU)
    nll, constant = [], []
    for i in range(4):
        frame = frames[i]
        sparse = sample(frame.gt, 30, sampler="uniform", seed=100 + i).depth
        inputs = {k: v[None] for k, v in frame_inputs(frame.rgb, sparse, config.model.prefill).items()}
        with torch.no_grad():
            depth, log_scale = model.distribution(**inputs)
        gt = torch.from_numpy(frame.gt)[None, None]
        nll.append(float(laplace_nll(depth, log_scale, gt)))
        valid = gt > 0
        constant.append(1.0 + math.log(float((torch.log(gt[valid]) - torch.log(depth[valid])).abs().mean())))
    assert np.mean(nll) < -1.3 and np.mean(nll) < np.mean(constant), (nll, constant)
    intervals = read_checkpoint(result.out_dir / "best.safetensors").metadata["intervals"]
    assert 0 < intervals["68"] < intervals["95"]


# ----------------------------------------------------------------------------- the command line
@pytest.mark.parametrize(
    "args, message",
    [
        (["--size", "48by40"], "--size must look like"),
        (["--size", "8x8"], "at least 16"),
        (["--k", "a-b"], "--k must be"),
        (["--k", "60-20"], "0 < low <= high"),
        (["--sampler", "nonsense"], "unknown sampler"),
        (["--sampler", "uniform:beta=2"], "unknown option beta for sampler 'uniform'; it takes no options"),
        (["--dataset", "nope"], "unknown dataset"),
        (["--dataset", "rgbd-folder", "--path", "/nonexistent/frames"], "/nonexistent/frames does not exist"),
        (["--batch", "0"], "--batch: must be an integer from 1 to"),
        (["--device", "tpu"], "device must be"),
        (["--widths", "8,x"], "--widths"),
    ],
)
def test_train_cli_rejects_bad_input_and_writes_nothing(tmp_path, capsys, args, message):
    out = tmp_path / "run"
    try:
        code = main(["train", "--out", str(out), "--steps", "2", "--no-progress", *args])
    except SystemExit as exc:  # argparse refuses the value itself (one line, exit code 2)
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("error: ") and message in err and err.count("\n") == 1
    assert not out.exists()


def test_train_cli_needs_one_training_length(tmp_path, capsys):
    with pytest.raises(SystemExit) as info:
        main(["train", "--out", str(tmp_path / "a")])
    assert (
        info.value.code == 2
        and "one of the arguments --steps --minutes is required" in capsys.readouterr().err
    )
    with pytest.raises(SystemExit) as info:
        main(["train", "--out", str(tmp_path / "a"), "--steps", "2", "--minutes", "1"])
    assert info.value.code == 2 and "not allowed with" in capsys.readouterr().err
    assert not (tmp_path / "a").exists()


def test_train_cli_runs_resumes_and_stops_on_ctrl_c(tmp_path, capsys, monkeypatch):
    from geosparse.learn import training as train_module

    out = tmp_path / "run"
    command = [
        "train",
        "--out",
        str(out),
        "--steps",
        "4",
        "--batch",
        "2",
        "--size",
        "48x40",
        "--k",
        "20-40",
        "--scenes",
        "4",
        "--validation-scenes",
        "2",
        "--validate-every",
        "2",
        "--checkpoint-every",
        "2",
        "--widths",
        "8,12,16",
        "--threads",
        "1",
        "--no-progress",
    ]
    original, calls = train_module.masked_l1, []

    def interrupting_loss(*args):
        calls.append(1)
        if len(calls) == 3:
            signal.raise_signal(signal.SIGINT)
        return original(*args)

    monkeypatch.setattr(train_module, "masked_l1", interrupting_loss)
    assert main(command) == 130
    assert "interrupted" in capsys.readouterr().err
    assert read_checkpoint(out / "last.safetensors").train_state["step"] == 3
    monkeypatch.setattr(train_module, "masked_l1", original)
    assert main(command) == 0
    printed = capsys.readouterr().out
    assert "trained 4 steps (resumed at step 3)" in printed and "best.safetensors" in printed
    rows = (out / "train.csv").read_text().splitlines()
    # a run of 4 steps logs every step (enough rows for a curve: log_every_steps)
    assert rows[0].startswith("step,epoch,loss,val_mae") and [r.split(",")[0] for r in rows[1:]] == list(
        "1234"
    )
    run = json.loads((out / "run.json").read_text())
    assert run["status"] == "finished" and run["steps_done"] == 4 and math.isfinite(run["best_val_mae"])
    assert run["resumed_from_step"] == 3
