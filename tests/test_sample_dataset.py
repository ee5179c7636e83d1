"""geosparse sample-dataset on the local executor: the files, the manifest, resuming."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest

from geosparse.cli import main
from geosparse.datasets import open_dataset
from geosparse.evaluation import sample_dataset as sd
from geosparse.evaluation.sample_dataset import SampleDatasetConfig, sample_dataset
from geosparse.evaluation.units import draw_unit_sample, prepare_frame

OPTIONS = {"frames": 2, "width": 48, "height": 36, "protocol": "sensor"}


def _config(**changes) -> SampleDatasetConfig:
    base = dict(
        dataset="synthetic",
        dataset_options=OPTIONS,
        sampler="geometry",
        ks=(10, 40),
        seeds=(0, 3),
        progress=False,
    )
    return SampleDatasetConfig(**{**base, **changes})


def _files(out):
    return {p.relative_to(out): p.read_bytes() for p in sorted(out.rglob("*.npz"))}


def test_files_hold_the_draws_of_the_evaluation_units(tmp_path):
    result = sample_dataset(_config(), tmp_path)
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert manifest == result.manifest and result.n_run == 8 and result.n_failed == 0
    assert [(f["frame"], f["k"], f["seed"]) for f in manifest["files"]] == [
        (frame, k, seed)
        for frame in ("synthetic-0-0000", "synthetic-0-0001")
        for k in (10, 40)
        for seed in (0, 3)
    ]
    dataset = open_dataset("synthetic", **OPTIONS)
    for position, frame_id in enumerate(dataset.ids):
        frame, normals, _ = prepare_frame(dataset, position, "depth")
        for k in (10, 40):
            for seed in (0, 3):
                entry = next(
                    f for f in manifest["files"] if (f["frame"], f["k"], f["seed"]) == (frame_id, k, seed)
                )
                data = (tmp_path / entry["file"]).read_bytes()
                assert entry["sha256"] == hashlib.sha256(data).hexdigest() and entry["k_drawn"] == k
                with np.load(tmp_path / entry["file"], allow_pickle=False) as npz:
                    expected = draw_unit_sample(frame, normals, k, "geometry", seed, "depth")
                    assert npz["depth"].dtype == np.float32 and npz["depth"].shape == (36, 48)
                    np.testing.assert_array_equal(npz["rows"], expected.rows)
                    np.testing.assert_array_equal(npz["cols"], expected.cols)
                    np.testing.assert_array_equal(npz["depth"], expected.depth)
                    np.testing.assert_array_equal(npz["weights"], expected.weights)
                    # the sparse map holds the sampled depth at the drawn pixels and nothing else
                    mask = np.zeros((36, 48), bool)
                    mask[npz["rows"], npz["cols"]] = True
                    assert mask.sum() == k and np.all(npz["depth"][~mask] == 0)
                    np.testing.assert_array_equal(npz["depth"][mask], frame.depth[mask])
                    assert (str(npz["frame"]), str(npz["sampler"]), int(npz["k"]), int(npz["seed"])) == (
                        frame_id,
                        "geometry",
                        k,
                        seed,
                    )
    assert manifest["sampler"] == "geometry" and manifest["dataset_options"] == OPTIONS


def test_a_sampler_without_weights_writes_none(tmp_path):
    sample_dataset(_config(sampler="uniform", ks=(10,), seeds=(0,)), tmp_path)
    with np.load(next(tmp_path.rglob("*.npz"))) as npz:
        assert set(npz.files) == {"depth", "rows", "cols", "frame", "sampler", "k", "seed"}


def test_an_interrupted_run_resumes_to_the_same_files_and_manifest(tmp_path, monkeypatch):
    sample_dataset(_config(), tmp_path / "whole")
    write, calls = sd.write_unit, {"n": 0}

    def interrupt_after_three(out, entry):
        calls["n"] += 1
        if calls["n"] > 3:
            raise KeyboardInterrupt
        return write(out, entry)

    monkeypatch.setattr(sd, "write_unit", interrupt_after_three)
    with pytest.raises(KeyboardInterrupt):
        sample_dataset(_config(), tmp_path / "cut")
    monkeypatch.setattr(sd, "write_unit", write)
    assert len(_files(tmp_path / "cut")) == 3 and not (tmp_path / "cut" / "manifest.json").exists()
    (tmp_path / "cut" / "samples.jsonl").open("a").write('{"frame": "synth')  # a line cut by a kill
    assert sample_dataset(_config(), tmp_path / "cut").n_run == 5
    assert _files(tmp_path / "cut") == _files(tmp_path / "whole")
    for name in ("manifest.json", "config.json"):
        assert (tmp_path / "cut" / name).read_bytes() == (tmp_path / "whole" / name).read_bytes()
    # a file that went missing is drawn again, alone
    removed = next((tmp_path / "cut").rglob("k40_seed3.npz"))
    removed.unlink()
    assert sample_dataset(_config(), tmp_path / "cut").n_run == 1
    assert _files(tmp_path / "cut") == _files(tmp_path / "whole")


def test_cli_failures_exit_1_and_other_settings_are_refused(tmp_path, capsys):
    args = [
        "sample-dataset",
        "--dataset",
        "synthetic",
        "--frames",
        "2",
        "--dataset-option",
        "width=32",
        "--dataset-option",
        "height=24",
        "--k",
        "10,5000",
        "--no-progress",
        "--out",
        str(tmp_path),
    ]
    assert main([*args, "--sampler", "uniform"]) == 1  # 5000 > 32x24 pixels
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert len(manifest["files"]) == 2 and len(manifest["failed"]) == 2
    assert all(f["stage"] == "sample" and "NotEnoughPixelsError" in f["error"] for f in manifest["failed"])
    capsys.readouterr()
    assert main([*args, "--sampler", "geometry"]) == 2
    assert "other settings (sampler: was 'uniform', now 'geometry')" in capsys.readouterr().err
