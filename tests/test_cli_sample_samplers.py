"""``geosparse sample`` with the extra samplers, label maps and reliability terms."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image

from geosparse import DepthFileError, Intrinsics, reliability, sample
from geosparse.cli import main
from geosparse.io import load_labels


@pytest.fixture()
def frame(tmp_path):
    rows, cols = np.mgrid[0:30, 0:40]
    depth = (1.0 + 0.01 * cols + 0.2 * (rows > 15)).astype(np.float32)
    np.save(tmp_path / "depth.npy", depth)
    labels = np.where(cols < 20, 1, 9).astype(np.int32)
    np.save(tmp_path / "labels.npy", labels)
    return tmp_path, depth


@pytest.mark.parametrize(
    "spec", ["stratified:weight=geometry", "poisson-disk", "mixture:lam=0.3", "bernoulli"]
)
def test_cli_samples_with_the_extra_samplers(frame, spec):
    folder, depth = frame
    out = folder / "sparse.npy"
    argv = [
        "sample",
        "--depth",
        str(folder / "depth.npy"),
        "--intrinsics",
        "40,40,20,15",
        "-k",
        "25",
        "--sampler",
        spec,
        "--seed",
        "3",
        "--out",
        str(out),
    ]
    assert main(argv) == 0
    sparse = np.load(out)
    assert ((sparse == 0) | (sparse == depth)).all()
    if spec != "bernoulli":
        assert np.count_nonzero(sparse) == 25
    # the CLI only parses and writes: the very draw the library makes with that seed
    expected = sample(depth, 25, sampler=spec, intrinsics=Intrinsics(40, 40, 20, 15), seed=3)
    np.testing.assert_array_equal(sparse, expected.depth)


def test_cli_semantic_term_reads_the_label_map(frame, capsys):
    folder, depth = frame
    out = folder / "sparse.npy"
    base = [
        "sample",
        "--depth",
        str(folder / "depth.npy"),
        "--intrinsics",
        "40,40,20,15",
        "-k",
        "25",
        "--sampler",
        "geometry:semantic=nyu40,curvature=1",
        "--seed",
        "3",
        "--out",
        str(out),
    ]
    labels = np.load(folder / "labels.npy")
    assert main(base + ["--labels", str(folder / "labels.npy")]) == 0
    expected = sample(
        depth,
        25,
        sampler="geometry:semantic=nyu40,curvature=1",
        intrinsics=Intrinsics(40, 40, 20, 15),
        seed=3,
        labels=labels,
    )
    np.testing.assert_array_equal(np.load(out), expected.depth)
    assert main(base) == 2
    assert "label map" in capsys.readouterr().err
    # a table that gives class 9 (the right half) no reliability: no sample may land there
    table = folder / "table.json"
    table.write_text(json.dumps({"1": 1.0, "9": 0.0}))
    spec = base.index("geometry:semantic=nyu40,curvature=1")
    argv = base[:spec] + [f"geometry:semantic={table}"] + base[spec + 1 :]
    assert main(argv + ["--labels", str(folder / "labels.npy")]) == 0
    picked = np.load(out) > 0
    assert picked.sum() == 25 and (labels[picked] == 1).all()


def test_load_labels_reads_npy_and_png_and_rejects_the_rest(tmp_path):
    labels = np.arange(12, dtype=np.uint16).reshape(3, 4) * 100
    Image.fromarray(labels).save(tmp_path / "labels.png")
    np.save(tmp_path / "labels.npy", labels.astype(np.int32))
    for name in ("labels.png", "labels.npy"):
        loaded = load_labels(tmp_path / name)
        assert loaded.dtype == np.int64
        np.testing.assert_array_equal(loaded, labels)
    np.save(tmp_path / "float.npy", labels.astype(np.float32))
    for bad in ("float.npy", "missing.npy"):
        with pytest.raises(DepthFileError):
            load_labels(tmp_path / bad)


def test_cli_reliability_with_terms(frame):
    folder, depth = frame
    base = ["reliability", "--depth", str(folder / "depth.npy"), "--intrinsics", "40,40,20,15"]
    npy = folder / "score.npy"
    argv = base + ["--terms", "distance=2,edges=2", "--out", str(folder / "r.png"), "--npy", str(npy)]
    assert main(argv) == 0
    expected = reliability(depth, Intrinsics(40, 40, 20, 15), distance=2, edges=2)
    np.testing.assert_array_equal(np.load(npy), expected)
    assert main(base + ["--terms", "curvy=1", "--out", str(folder / "r.png")]) == 2
