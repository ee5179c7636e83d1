"""Dataset readers: NYU labeled layout, Marigold-DC folders, RGB-D folders, protocols."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from geosparse import Intrinsics
from geosparse.datasets import Frame, open_dataset
from geosparse.datasets.nyu import split_indices
from geosparse.datasets.protocols import apply_protocol, eigen_crop_mask
from geosparse.errors import ConfigError, DepthFileError, IntrinsicsError

SHARED = Path(__file__).resolve().parents[1].parent / "shared"
SPLITS = SHARED / "data" / "nyu"
RGBD = SHARED / "data" / "rgbd"


# ----------------------------------------------------------------------------- NYU
def _nyu_frame(index: int, h: int, w: int):
    """Frame ``index`` (0-based) of the fake file: values that encode index, row and column."""
    rows, cols = np.mgrid[0:h, 0:w]
    depth = (1.0 + index + 0.01 * rows + 0.001 * cols).astype(np.float32)
    raw = np.where((rows + cols) % 3 == 0, 0, depth).astype(np.float32)
    rgb = np.stack([rows * 10, cols * 10, np.full_like(rows, index % 256)], axis=-1).astype(np.uint8)
    labels = (rows * w + cols + index).astype(np.uint16)
    return rgb, depth, raw, labels


@pytest.fixture(scope="module")
def nyu_file(tmp_path_factory):
    """A file with the labeled layout: 1449 tiny (6×8) frames, stored transposed like MATLAB."""
    import h5py

    n, h, w = 1449, 6, 8
    path = tmp_path_factory.mktemp("nyu") / "nyu_depth_v2_labeled.mat"
    frames = [_nyu_frame(i, h, w) for i in range(n)]
    with h5py.File(path, "w") as f:
        f["images"] = np.stack([rgb.transpose(2, 1, 0) for rgb, *_ in frames])
        f["depths"] = np.stack([d.T for _, d, _, _ in frames])
        f["rawDepths"] = np.stack([r.T for _, _, r, _ in frames])
        f["labels"] = np.stack([lab.T for *_, lab in frames])
    return path


def test_nyu_frames_come_out_right_side_up_in_metres(nyu_file):
    ds = open_dataset("nyu", path=nyu_file, split="test")
    assert len(ds) == 654 and ds.ids[:3] == ["0001", "0002", "0009"]
    frame = ds[2]  # 1-based index 9
    rgb, depth, raw, labels = _nyu_frame(8, 6, 8)
    assert frame.id == "0009" and frame.rgb.shape == (6, 8, 3) and frame.depth.dtype == np.float32
    np.testing.assert_array_equal(frame.rgb, rgb)
    np.testing.assert_array_equal(frame.depth, depth)
    np.testing.assert_array_equal(frame.gt, depth)
    np.testing.assert_array_equal(frame.labels, labels)
    assert frame.intrinsics.fx == Intrinsics.preset("nyu").fx


def test_nyu_raw_depth_and_splits(nyu_file):
    ds = open_dataset("nyu", path=nyu_file, split="train", depth="rawDepths", gt="depths")
    assert len(ds) == 795 and ds.ids[0] == "0003"
    frame = ds[0]
    _, depth, raw, _ = _nyu_frame(2, 6, 8)
    np.testing.assert_array_equal(frame.depth, raw)
    np.testing.assert_array_equal(frame.gt, depth)
    assert len(open_dataset("nyu", path=nyu_file, split="all")) == 1449
    with pytest.raises(ConfigError):
        open_dataset("nyu", path=nyu_file, depth="inpainted")
    with pytest.raises(DepthFileError):
        open_dataset("nyu", path=nyu_file.parent / "missing.mat")


def test_embedded_splits_are_the_official_ones():
    test, train = split_indices("test"), split_indices("train")
    assert len(test) == 654 and len(train) == 795
    assert sorted(set(test) | set(train)) == list(range(1, 1450))
    if not SPLITS.is_dir():
        pytest.skip(f"official split files not found at {SPLITS}")
    assert test == [int(v) for v in (SPLITS / "test_indices_1based.txt").read_text().split()]
    assert train == [int(v) for v in (SPLITS / "train_indices_1based.txt").read_text().split()]


# ----------------------------------------------------------------------------- protocols
def _frame(h=480, w=640) -> Frame:
    rows, cols = np.mgrid[0:h, 0:w]
    depth = (1.0 + cols / 1000.0 + rows / 10000.0).astype(np.float32)
    rgb = np.zeros((h, w, 3), np.uint8)
    return Frame("f", rgb, depth, depth, Intrinsics.preset("nyu"), labels=(cols % 7).astype(np.uint16))


def test_marigold_protocol_resizes_crops_and_adjusts_intrinsics():
    frame = apply_protocol(_frame(), "marigold-dc-nyu")
    assert frame.rgb.shape == (228, 304, 3) and frame.depth.shape == (228, 304)
    expected = Intrinsics.preset("nyu-crop")
    for name in ("fx", "fy", "cx", "cy", "width", "height"):
        assert getattr(frame.intrinsics, name) == pytest.approx(getattr(expected, name))
    # output (r, c) ← resized (r + 6, c + 8) ← source (2(r + 6) + 1, 2(c + 8) + 1)
    r, c = 10, 20
    assert frame.depth[r, c] == pytest.approx(1.0 + (2 * (c + 8) + 1) / 1000 + (2 * (r + 6) + 1) / 10000)
    assert frame.labels[r, c] == (2 * (c + 8) + 1) % 7


def test_eigen_crop_mask():
    mask = eigen_crop_mask(480, 640)
    expected = np.zeros((480, 640), bool)
    expected[45:471, 41:601] = True
    np.testing.assert_array_equal(mask, expected)
    cropped = apply_protocol(_frame(), "full", eigen_crop=True)
    np.testing.assert_array_equal(cropped.eval_mask, expected)
    small = apply_protocol(_frame(), "marigold-dc-nyu", eigen_crop=True)
    assert small.eval_mask.shape == (228, 304) and 0.7 < small.eval_mask.mean() < 1.0


# ----------------------------------------------------------------------------- folders
def _write_frame(folder: Path, depth_mm: np.ndarray, color_name="color.png", camera=None):
    folder.mkdir(parents=True, exist_ok=True)
    h, w = depth_mm.shape
    Image.fromarray(np.full((h, w, 3), 90, np.uint8)).save(folder / color_name)
    Image.fromarray(depth_mm.astype(np.uint16)).save(folder / "depth.png")
    if camera is not None:
        (folder / "camera.json").write_text(json.dumps(camera))


def test_rgbd_folder_camera_precedence(tmp_path):
    depth = np.full((12, 16), 2000, np.uint16)
    _write_frame(tmp_path / "a", depth, camera={"depth_scale": 1000, "intrinsics": [100, 100, 8, 6]})
    # a folder named like a sample frame has no camera of its own: its name means nothing
    _write_frame(tmp_path / "tum", np.full((480, 640), 10000, np.uint16), color_name="rgb.jpg")
    _write_frame(tmp_path / "b", depth)  # falls back to the options
    ds = open_dataset("rgbd-folder", path=tmp_path, intrinsics="50,50,8,6", scale=1000)
    assert ds.ids == ["a", "b", "tum"]
    a, b, tum = ds
    assert a.intrinsics.fx == 100 and np.allclose(a.depth, 2.0)
    assert b.intrinsics.fx == 50 and np.allclose(b.depth, 2.0)
    assert tum.intrinsics.fx == 50 and np.allclose(tum.depth, 10.0)
    for folder in ("tum", "b"):
        with pytest.raises(IntrinsicsError):
            open_dataset("rgbd-folder", path=tmp_path / folder)[0]


def test_the_sample_frames_carry_their_cameras():
    """The three real frames of ../shared/data/rgbd read with their own camera.json."""
    root = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "rgbd"
    if not root.is_dir():
        pytest.skip(f"real frames not found at {root}")
    frames = {frame.id: frame for frame in open_dataset("rgbd-folder", path=root)}
    assert sorted(frames) == ["nyu_raw", "sun", "tum"]
    for name, preset in (("nyu_raw", "nyu-depth"), ("tum", "tum"), ("sun", "primesense")):
        frame = frames[name]
        assert frame.intrinsics == Intrinsics.preset(preset), name
        valid = frame.depth[frame.depth > 0]
        assert 0.3 < np.median(valid) < 6.0, (name, np.median(valid))  # metres: the scale is right


def test_rgbd_folder_paired_directories(tmp_path):
    (tmp_path / "color").mkdir()
    (tmp_path / "depth").mkdir()
    for name in ("001", "002"):
        Image.fromarray(np.zeros((6, 8, 3), np.uint8)).save(tmp_path / "color" / f"{name}.png")
        np.save(tmp_path / "depth" / f"{name}.npy", np.full((6, 8), 1.5, np.float32))
    (tmp_path / "camera.json").write_text(json.dumps({"intrinsics": "10,10,4,3"}))
    ds = open_dataset("rgbd-folder", path=tmp_path, protocol="full")
    assert ds.ids == ["001", "002"] and np.allclose(ds[1].depth, 1.5) and ds[1].intrinsics.fx == 10
    with pytest.raises(DepthFileError):
        open_dataset("rgbd-folder", path=tmp_path / "color")


def test_marigold_folder(tmp_path):
    for sub in ("rgb", "gt", "sparse", "intrinsics"):
        (tmp_path / sub).mkdir()
    gt = np.full((6, 8), 3.0, np.float32)
    gt[0, 0] = 0
    Image.fromarray(np.zeros((6, 8, 3), np.uint8)).save(tmp_path / "rgb" / "x.png")
    np.save(tmp_path / "gt" / "x.npy", gt)
    np.save(tmp_path / "sparse" / "x.npy", np.zeros_like(gt))
    np.savetxt(tmp_path / "intrinsics" / "x.txt", [[20, 0, 4], [0, 21, 3], [0, 0, 1]])
    frame = open_dataset("marigold-folder", path=tmp_path)[0]
    assert frame.id == "x" and frame.intrinsics.fy == 21 and frame.gt[0, 0] == 0
    np.testing.assert_array_equal(frame.depth, gt)
    assert "sparse" in frame.extra
    (tmp_path / "gt" / "y.npy").write_bytes(b"")
    with pytest.raises(DepthFileError):
        open_dataset("marigold-folder", path=tmp_path)


def test_real_rgbd_frames_get_their_cameras():
    if not RGBD.is_dir():
        pytest.skip(f"real RGB-D frames not found at {RGBD}")
    ds = open_dataset("rgbd-folder", path=RGBD)
    assert ds.ids == ["nyu_raw", "sun", "tum"]
    expected = {"nyu_raw": "nyu-depth", "sun": "primesense", "tum": "tum"}
    for frame in ds:
        assert frame.intrinsics == Intrinsics.preset(expected[frame.id])
        assert 1.0 < float(np.median(frame.depth[frame.depth > 0])) < 5.0
