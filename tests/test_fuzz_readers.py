"""Fuzzing the readers: random and mutated bytes, random JSON values and records.

The only outcomes allowed are a loaded value (that passes the reader's own checks) or a
:class:`~geosparse.errors.GeosparseError`; anything else (a ValueError from NumPy, a
struct.error from Pillow, a KeyError from a record) would reach the user as a traceback.
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from PIL import Image

from geosparse import Intrinsics
from geosparse.datasets import open_dataset
from geosparse.errors import GeosparseError
from geosparse.evaluation import EvaluationConfig
from geosparse.evaluation.config import FIXED_SETTINGS
from geosparse.evaluation.records import record_problem
from geosparse.evaluation.report import build_summary, summary_csv, summary_markdown
from geosparse.evaluation.resume import changed_settings, read_settings
from geosparse.evaluation.runner import ResultsStore
from geosparse.io import load_depth, load_labels, load_rgb

FUZZ = settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("fuzz")


def _png(array) -> bytes:
    buffer = io.BytesIO()
    Image.fromarray(array).save(buffer, format="PNG")
    return buffer.getvalue()


def _npy(array) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, array)
    return buffer.getvalue()


_rows, _cols = np.mgrid[0:12, 0:16]
VALID = {
    "depth.png": _png((1000 + 40 * _rows + 7 * _cols).astype(np.uint16)),
    "depth.npy": _npy((1.0 + 0.1 * _rows + 0.01 * _cols).astype(np.float32)),
    "depth.pgm": b"P5\n16 12\n65535\n" + (600 + _rows * 16 + _cols).astype("<u2").tobytes(),
    "rgb.png": _png(np.stack([_rows * 20, _cols * 15, _rows + _cols], -1).astype(np.uint8)),
    "rgb.jpg": (
        lambda b: (Image.fromarray(np.full((12, 16, 3), 90, np.uint8)).save(b, format="JPEG"), b.getvalue())[
            1
        ]
    )(io.BytesIO()),
    "labels.png": _png((_rows // 3).astype(np.uint8)),
    "labels.npy": _npy((_cols // 4).astype(np.int32)),
}


@st.composite
def mutated(draw, valid: bytes) -> bytes:
    """``valid`` with a few random edits: flipped bytes, a cut, an insertion, a deletion, a
    run of digits."""
    data = bytearray(valid)
    for _ in range(draw(st.integers(1, 4))):
        kind = draw(st.sampled_from(["flip", "cut", "insert", "delete", "overwrite", "digits"]))
        at = draw(st.integers(0, max(len(data) - 1, 0)))
        if kind == "flip" and data:
            data[at] ^= 1 << draw(st.integers(0, 7))
        elif kind == "cut":
            del data[at:]
        elif kind == "insert":
            data[at:at] = draw(st.binary(min_size=1, max_size=16))
        elif kind == "digits":  # text headers (PGM, NPY): numbers longer than any size
            data[at:at] = b"9" * draw(st.sampled_from([10, 30, 5000]))
        elif kind == "delete":
            del data[at : at + draw(st.integers(1, 16))]
        else:  # header fields such as sizes: four arbitrary bytes
            data[at : at + 4] = draw(st.binary(min_size=4, max_size=4))
    return bytes(data)


def contents(name: str):
    return st.one_of(st.binary(max_size=300), mutated(VALID[name]))


def _write(folder: Path, name: str, data: bytes) -> Path:
    path = folder / name
    path.write_bytes(data)
    return path


def _loaded_or_refused(read):
    try:
        return read()
    except GeosparseError:
        return None


@FUZZ
@given(name=st.sampled_from(["depth.png", "depth.npy", "depth.pgm"]), data=st.data())
def test_depth_reader(folder, name, data):
    check_depth_file(_write(folder, name, data.draw(contents(name))))


@pytest.mark.parametrize(
    "header",
    [b"P5 " + b"9" * 5000 + b" 2 65535\n", b"P5\n0 4\n65535\n", b"P5\n-1 4\n65535\n", b"P5\n4 4\n255\n"],
)
def test_depth_reader_on_pgm_headers(folder, header):
    check_depth_file(_write(folder, "header.pgm", header + bytes(40)))


def check_depth_file(path: Path) -> None:
    depth = _loaded_or_refused(lambda: load_depth(path, allow_nonfinite=True))
    if depth is not None:
        assert depth.dtype == np.float32 and depth.ndim == 2 and depth.size > 0
        assert np.isfinite(depth).all() and (depth >= 0).all()


@FUZZ
@given(name=st.sampled_from(["rgb.png", "rgb.jpg"]), data=st.data())
def test_rgb_reader(folder, name, data):
    path = _write(folder, name, data.draw(contents(name)))
    rgb = _loaded_or_refused(lambda: load_rgb(path))
    if rgb is not None:
        assert rgb.dtype == np.uint8 and rgb.ndim == 3 and rgb.shape[2] == 3


@FUZZ
@given(name=st.sampled_from(["labels.png", "labels.npy"]), data=st.data())
def test_label_reader(folder, name, data):
    path = _write(folder, name, data.draw(contents(name)))
    labels = _loaded_or_refused(lambda: load_labels(path))
    if labels is not None:
        assert labels.dtype == np.int64 and labels.ndim == 2


LONG = st.text(min_size=250, max_size=300)  # longer than a file name may be
SCALARS = st.none() | st.booleans() | st.integers() | st.floats(allow_nan=True) | st.text(max_size=12)


def json_values(leaves):
    return st.recursive(
        leaves,
        lambda children: (
            st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=8), children, max_size=4)
        ),
        max_leaves=12,
    )


JSON = json_values(SCALARS | LONG)
#: A record field: any JSON type, one level deep (recursive values are slow to draw, and a
#: field is only ever read, hashed or converted at its top level).
FIELD = SCALARS | st.lists(SCALARS, max_size=2) | st.dictionaries(st.text(max_size=4), SCALARS, max_size=2)
CAMERA_KEYS = st.sampled_from(["intrinsic_matrix", "width", "height", "depth_scale", "intrinsics"])
CAMERA = st.dictionaries(
    CAMERA_KEYS, JSON | st.lists(st.floats(-1e3, 1e3), min_size=4, max_size=9), max_size=4
)


def _text(value) -> str:
    return json.dumps(value)


@FUZZ
@given(
    text=st.one_of(st.text(max_size=120), CAMERA.map(_text), JSON.map(_text)),
    suffix=st.sampled_from([".json", ".txt"]),
)
def test_intrinsics_file_reader(folder, text, suffix):
    path = folder / f"camera{suffix}"
    path.write_text(text)
    intrinsics = _loaded_or_refused(lambda: Intrinsics.from_file(path))
    if intrinsics is not None:
        assert intrinsics.fx > 0 and intrinsics.fy > 0


@FUZZ
@given(text=st.text(max_size=60) | LONG)
def test_intrinsics_specs(text):
    _loaded_or_refused(lambda: Intrinsics.from_string(text))
    _loaded_or_refused(lambda: Intrinsics.parse(text))


@pytest.fixture(scope="module")
def rgbd_root(folder) -> Path:
    frame = folder / "rgbd" / "a"
    frame.mkdir(parents=True)
    (frame / "depth.png").write_bytes(VALID["depth.png"])
    (frame / "color.png").write_bytes(VALID["rgb.png"])
    return folder / "rgbd"


@FUZZ
@given(
    text=st.one_of(CAMERA.map(_text), JSON.map(_text), st.text(max_size=80)),
    where=st.sampled_from(["root", "frame"]),
)
def test_camera_file_reader(rgbd_root, text, where):
    camera = rgbd_root / "camera.json" if where == "root" else rgbd_root / "a" / "camera.json"
    camera.write_text(text)
    try:
        frame = _loaded_or_refused(lambda: open_dataset("rgbd-folder", path=rgbd_root, intrinsics="tum")[0])
    finally:
        camera.unlink()
    if frame is not None:
        assert frame.depth.shape == (12, 16)


UNIT = st.fixed_dictionaries(
    {
        "frame": st.sampled_from(["f0", "f1"]) | FIELD,
        "k": st.sampled_from([10, 20]) | FIELD,
        "sampler": st.sampled_from(["uniform", "geometry"]) | FIELD,
        "seed": st.sampled_from([0, 1]) | FIELD,
        "backend": st.just("linear") | FIELD,
        "status": st.sampled_from(["ok", "failed"]) | FIELD,
    },
    optional={
        "mae": st.floats(0, 10) | FIELD,
        "rmse": st.floats(0, 10) | FIELD,
        "coverage": FIELD,
        "error": FIELD,
    },
)
LINES = st.lists(st.one_of(UNIT.map(json.dumps), JSON.map(json.dumps), st.text(max_size=30)), max_size=8)


@FUZZ
@given(lines=LINES)
def test_results_reader_and_report(folder, lines):
    path = folder / "results.jsonl"
    path.write_text("".join(line.replace("\n", " ") + "\n" for line in lines))
    records = _loaded_or_refused(lambda: ResultsStore(path, check=record_problem).records())
    if records is None:
        return
    config = EvaluationConfig(
        dataset="synthetic",
        ks=(10, 20),
        samplers=("uniform", "geometry"),
        backends=("linear",),
        seeds=(0, 1),
        bootstrap_resamples=20,
    )
    summary = build_summary(records, config, ["f0", "f1"])  # what the reader accepts, the report takes
    summary_csv(summary)
    summary_markdown(summary, config, 2)


@FUZZ
@given(
    text=st.one_of(
        JSON.map(_text),
        st.text(max_size=80),
        st.fixed_dictionaries({"dataset": JSON, "dataset_options": JSON}).map(_text),
    )
)
def test_settings_reader(folder, text):
    path = folder / "config.json"
    path.write_text(text)
    stored = _loaded_or_refused(lambda: read_settings(path))
    if stored is not None:
        wanted = {
            "dataset": "synthetic",
            "dataset_options": {},
            "sample_from": "depth",
            "exclude_sampled": False,
        }
        assert isinstance(changed_settings(stored, wanted, FIXED_SETTINGS), list)
