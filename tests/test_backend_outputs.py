"""What a backend produces is checked like an input (issue: hardening of models' outputs).

Every backend's output passes one check (shape, dtype, finite, positive, plausible for the
sparse values) before it is recorded or written; a failing one is a failed unit naming the
backend, never an ``ok`` record with null metrics, and ``complete`` blames the backend, not the
input. The learned front door checks its inputs, and a checkpoint's declared conventions are
honoured or refused.
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from geosparse.completion import BACKENDS, complete, complete_with_uncertainty
from geosparse.errors import BackendOutputError, InvalidImageError

from .test_hostile_inputs import EVALUATE, cli, frame  # noqa: F401  (a fixture; registers hostile-planes)


class _Returns:
    """A plug-in backend whose output is ``kind`` (one of :data:`BAD_OUTPUTS`, or ``good``)."""

    name = "returns"

    def __init__(self, kind: str = "good"):
        self.kind = kind

    def complete(self, rgb, sparse, intrinsics=None):
        h, w = sparse.shape
        good = np.full((h, w), float(sparse[sparse > 0].mean()), np.float32)
        return {
            "good": good,
            "nans": np.where(np.arange(w) == 3, np.nan, good).astype(np.float32),
            "infs": np.full((h, w), np.inf, np.float32),
            "zero": np.zeros((h, w), np.float32),
            "negative": -good,
            "huge": good * 1000,
            "spike": np.where((np.arange(h) == 5)[:, None] & (np.arange(w) == 7), good * 50, good),
            "tiny": good / 1000,
            "shape": good[:-1],
            "int": good.astype(np.int64),
            "list": "not an array",
        }[self.kind]


@pytest.fixture(autouse=True)
def _returns_backend():
    """The plug-in registered for this module's tests only (other tests list the backends)."""
    BACKENDS.register("returns", _Returns)
    yield
    BACKENDS.unregister("returns")


#: Each bad output and a phrase of its message.
BAD_OUTPUTS = {
    "nans": "with 48 NaN/inf pixels of 3072",
    "infs": "NaN/inf pixels",
    "zero": "returned no depth at all",
    "negative": "negative pixels",
    "huge": "times the sparse depth",
    "tiny": "times the sparse depth",
    "spike": "1 pixels outside [0.2, 30] m",
    "shape": "of shape (47, 64)",
    "int": "dtype int64",
    "list": "as a str",
}


def _sparse(h=48, w=64):
    sparse = np.zeros((h, w), np.float32)
    sparse[::6, ::6] = 2.0
    sparse[::12, ::12] = 3.0
    return sparse


@pytest.mark.parametrize("kind", sorted(BAD_OUTPUTS))
def test_the_library_refuses_each_bad_output_naming_the_backend(kind):
    rgb = np.zeros((48, 64, 3), np.uint8)
    with pytest.raises(BackendOutputError, match="backend 'returns' returned") as info:
        complete_with_uncertainty(_Returns(kind), rgb, _sparse())
    assert BAD_OUTPUTS[kind] in str(info.value)
    with pytest.raises(BackendOutputError, match="backend 'returns' returned"):
        complete(rgb, _sparse(), backend=f"returns:kind={kind}")


def test_a_good_output_passes_unchanged_and_the_range_limit_is_ten_times_the_sparse_range():
    from geosparse.completion import Completion
    from geosparse.completion.registry import PLAUSIBLE_FACTOR, check_completion

    sparse = _sparse()
    rgb = np.zeros((48, 64, 3), np.uint8)
    good = complete(rgb, sparse, backend="returns")
    assert good.dtype == np.float32 and np.all(good == np.float32((2.0 * 64 + 3.0 * 24) / 88))
    assert PLAUSIBLE_FACTOR == 10
    edge = np.full(sparse.shape, 2.5, np.float32)
    edge[0, :3] = (0.2, 30.0, 0.0)  # exactly the nearest point / 10, the farthest x 10, missing
    assert check_completion(Completion(edge), sparse, "b").depth is edge
    edge[0, 0] = np.nextafter(np.float32(0.2), np.float32(0))
    with pytest.raises(BackendOutputError, match="1 pixels outside"):
        check_completion(Completion(edge), sparse, "b")


@pytest.mark.parametrize("kind", ["nans", "zero", "huge", "shape"])
def test_evaluate_records_failed_units_naming_the_backend_and_exits_non_zero(frame, capsys, kind):  # noqa: F811
    spec = f"returns:kind={kind}"
    argv = [*EVALUATE, "--backend", spec, "--out", frame / "run"]
    argv.remove("nearest")  # EVALUATE's own backend: this run has only the bad one
    argv.remove("--backend")
    code, _, err = cli(capsys, *argv)
    assert code == 1, err
    assert err.strip().splitlines() == [f"error: 2 units failed; see {frame / 'run'}/summary.md"]
    records = [json.loads(line) for line in (frame / "run" / "results.jsonl").read_text().splitlines()]
    assert [r["status"] for r in records] == ["failed", "failed"]
    for record in records:
        assert record["stage"] == "complete" and record["backend"] == spec
        assert record["error"].startswith("BackendOutputError: backend 'returns' returned")
        assert "nonfinite" not in record["error"] and "mae" not in record
    summary = (frame / "run" / "summary.md").read_text()
    assert "Failures (2 units)" in summary and "backend 'returns' returned" in summary
    assert json.loads((frame / "run" / "run.json").read_text())["units"]["failed"] == 2


def test_evaluate_with_a_good_and_a_bad_backend_keeps_the_good_ones(frame, capsys):  # noqa: F811
    argv = [*EVALUATE, "--backend", "returns:kind=nans", "--out", frame / "run"]
    code, _, _ = cli(capsys, *argv)
    records = [json.loads(line) for line in (frame / "run" / "results.jsonl").read_text().splitlines()]
    assert code == 1
    assert {(r["backend"], r["status"]) for r in records} == {
        ("nearest", "ok"),
        ("returns:kind=nans", "failed"),
    }
    assert all(r["mae"] is not None for r in records if r["status"] == "ok")


def test_complete_blames_the_backend_not_the_input_and_writes_nothing(frame, capsys):  # noqa: F811
    before = sorted(p.name for p in frame.iterdir())
    code, _, err = cli(
        capsys,
        "complete",
        "--rgb",
        frame / "rgb.png",
        "--sparse",
        frame / "sparse.npy",
        "--backend",
        "returns:kind=nans",
        "--out",
        frame / "dense.npy",
        "--preview",
        frame / "p.png",
    )
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1, err
    assert lines[0].startswith("error: backend 'returns' returned dense depth with 48 NaN/inf"), lines[0]
    assert "--nonfinite-as-invalid" not in lines[0] and "sparse depth" not in lines[0]
    assert sorted(p.name for p in frame.iterdir()) == before


# ----------------------------------------------------------------------------- the learned model
torch = pytest.importorskip("torch")
pytest.importorskip("safetensors")

from geosparse.errors import CheckpointError, InvalidDepthError  # noqa: E402
from geosparse.learn import DepthCompletionNet, ModelConfig, predict, read_checkpoint, save_checkpoint  # noqa: E402

TINY = ModelConfig(widths=(8, 12, 16), refine=8)


def _model(seed=0):
    torch.manual_seed(seed)
    model = DepthCompletionNet(TINY)
    with torch.no_grad():
        model.head.weight.normal_(0, 0.5, generator=torch.Generator().manual_seed(seed))
    return model.eval()


def _frame(seed=0, h=64, w=96):
    rng = np.random.default_rng(seed)
    rgb = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    sparse = np.zeros((h, w), np.float32)
    sparse.flat[rng.choice(h * w, 80, replace=False)] = rng.uniform(1.0, 4.0, 80)
    return rgb, sparse


def _quiet(*args, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        return predict(*args, **kwargs)


def test_a_checkpoint_with_huge_weights_fails_its_units_naming_the_learned_backend(frame, capsys, tmp_path):  # noqa: F811
    model = DepthCompletionNet(TINY)
    with torch.no_grad():
        for parameter in model.parameters():
            parameter.fill_(1e30)
    path = save_checkpoint(tmp_path / "huge.safetensors", model)
    spec = f"learned:checkpoint={path}"
    argv = [*EVALUATE, "--backend", spec, "--out", frame / "run"]
    argv.remove("nearest")
    argv.remove("--backend")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        code, _, _ = cli(capsys, *argv)
    records = [json.loads(line) for line in (frame / "run" / "results.jsonl").read_text().splitlines()]
    assert code == 1 and {r["status"] for r in records} == {"failed"}
    assert all(r["error"].startswith("BackendOutputError: the learned model produced") for r in records)


def test_predict_reads_float_rgb_in_0_1_as_the_same_image():
    model, (rgb, sparse) = _model(), _frame()
    expected = _quiet(model, rgb, sparse)
    np.testing.assert_array_equal(_quiet(model, rgb.astype(np.float32) / 255, sparse), expected)
    np.testing.assert_array_equal(_quiet(model, rgb.astype(np.int16), sparse), expected)


def test_predict_refuses_rgb_it_would_wrap_or_clip():
    model, (rgb, sparse) = _model(), _frame()
    for bad, phrase in [
        (rgb.astype(np.int16) * 100, "values from 0 to 25500"),
        (rgb.astype(np.float32) * 2, "float images must be in [0, 1] or [0, 255]"),
        (np.where(rgb > 100, np.nan, rgb.astype(np.float32)), "NaN/inf"),
        (rgb > 100, "dtype bool"),
        (np.ma.masked_array(rgb), "masked array"),
    ]:
        with pytest.raises(InvalidImageError, match=phrase.replace("[", r"\[").replace("]", r"\]")):
            _quiet(model, bad, sparse)


def test_predict_takes_a_grey_image_as_its_three_channels():
    model, (rgb, sparse) = _model(), _frame()
    grey = rgb[..., 0]
    np.testing.assert_array_equal(
        _quiet(model, grey, sparse), _quiet(model, np.repeat(grey[..., None], 3, axis=2), sparse)
    )


def test_predict_refuses_a_sparse_map_with_one_nan():
    model, (rgb, sparse) = _model(), _frame()
    sparse[5, 5] = np.nan
    with pytest.raises(InvalidDepthError, match="1 NaN/inf"):
        _quiet(model, rgb, sparse)


def test_masked_sparse_pixels_count_as_missing():
    model, (rgb, sparse) = _model(), _frame()
    points = np.flatnonzero(sparse)
    mask = np.zeros(sparse.shape, bool)
    mask.flat[points[:20]] = True
    cut = sparse.copy()
    cut.flat[points[:20]] = 0
    masked = np.ma.masked_array(np.where(mask, 99.0, sparse).astype(np.float32), mask=mask)
    np.testing.assert_array_equal(_quiet(model, rgb, masked), _quiet(model, rgb, cut))


def _rewrite_header(path, change):
    from safetensors import safe_open
    from safetensors.torch import save_file

    with safe_open(str(path), framework="pt") as fh:
        metadata = json.loads(fh.metadata()["geosparse"])
        tensors = {name: fh.get_tensor(name) for name in fh.keys()}
    change(metadata)
    save_file(tensors, str(path), metadata={"geosparse": json.dumps(metadata)})


@pytest.mark.parametrize(
    "name, change",
    [
        ("output", lambda m: m.update(output="metres = network output")),
        ("inputs.rgb", lambda m: m["inputs"].update(rgb="value / 255")),
        ("inputs.multiple", lambda m: m["inputs"].update(multiple=16)),
        ("inputs.padding", lambda m: m["inputs"].update(padding="centred, reflected")),
        ("uncertainty", lambda m: m.update(uncertainty="log standard deviation")),
    ],
)
def test_a_checkpoint_declaring_other_conventions_is_refused(tmp_path, name, change):
    path = save_checkpoint(tmp_path / "m.safetensors", _model())
    read_checkpoint(path)
    _rewrite_header(path, change)
    with pytest.raises(CheckpointError, match=f"declares {name} = "):
        read_checkpoint(path)


def test_a_checkpoint_declaring_uncertainty_its_model_lacks_is_refused(tmp_path):
    path = save_checkpoint(
        tmp_path / "m.safetensors", DepthCompletionNet(ModelConfig(widths=(8,), uncertainty=False))
    )
    _rewrite_header(path, lambda m: m.update(uncertainty="anything"))
    with pytest.raises(CheckpointError, match="declares an uncertainty output"):
        read_checkpoint(path)


def test_a_folder_given_as_checkpoint_is_named_a_folder(tmp_path):
    save_checkpoint(tmp_path / "best.safetensors", _model())
    with pytest.raises(
        CheckpointError, match=f"is a folder, not a file.*e.g. {tmp_path / 'best.safetensors'}"
    ):
        read_checkpoint(tmp_path)
    with pytest.raises(CheckpointError, match="is a folder, not a file"):
        read_checkpoint(tmp_path.parent)
