"""The field's benchmark formats, on fixtures built here: KITTI depth completion (both layouts),
VOID and sparse-to-dense's NYU .h5 files."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from geosparse import Intrinsics
from geosparse.cli import main
from geosparse.completion import interpolation
from geosparse.datasets import open_dataset
from geosparse.datasets.kitti import read_cam_to_cam
from geosparse.errors import DepthFileError, IntrinsicsError, InvalidDepthError
from geosparse.evaluation.units import draw_unit_sample

# KITTI's 2011_09_26 calibration of the left colour camera (P_rect_02), and its size
KITTI_FX, KITTI_CX, KITTI_CY = 721.5377, 609.5593, 172.854


# ----------------------------------------------------------------------------- KITTI
def kitti_arrays(index: int, h: int, w: int):
    """RGB, GT units and LiDAR units (uint16, ×256) of frame ``index``: the GT semi-dense (a
    third of the pixels missing), the LiDAR on ~5 % of the pixels with values of its own."""
    rows, cols = np.mgrid[0:h, 0:w]
    metres = 4.0 + 0.05 * rows + 0.01 * cols + index
    gt = np.where((rows + 2 * cols + index) % 3 == 0, 0, np.round(metres * 256)).astype(np.uint16)
    lidar_at = (rows * 7 + cols * 3 + index) % 20 == 0
    lidar = np.where(lidar_at, np.round((metres + 0.3) * 256), 0).astype(np.uint16)
    rgb = np.stack([rows % 256, cols % 256, np.full_like(rows, 40 + index)], -1).astype(np.uint8)
    return rgb, gt, lidar


def write_calib(path: Path, w: int, h: int) -> None:
    p2 = f"{KITTI_FX} 0 {KITTI_CX} 44.85728 0 {KITTI_FX} {KITTI_CY} 0.2163791 0 0 1 0.002745884"
    p3 = f"{KITTI_FX} 0 {KITTI_CX + 1} -339.5242 0 {KITTI_FX} {KITTI_CY} 2.199936 0 0 1 0.002729905"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(
        "calib_time: 09-Jan-2012 13:57:47\ncorner_dist: 9.950000e-02\n"
        f"S_rect_02: {w:e} {h:e}\nP_rect_02: {p2}\nS_rect_03: {w:e} {h:e}\nP_rect_03: {p3}\n"
    )


def write_kitti_drive(
    split_dir: Path, drive: str, frames, h: int, w: int, images: Path | None = None, calib: Path | None = None
):
    """One drive of the benchmark: proj_depth/{velodyne_raw,groundtruth}/image_02, the images
    (in the drive folder, or under ``images``) and calib (in the drive, or at ``calib``)."""
    arrays = {}
    base = split_dir / drive
    image_dir = (images or base) / "image_02" / "data"
    for sub in ("velodyne_raw", "groundtruth"):
        (base / "proj_depth" / sub / "image_02").mkdir(parents=True, exist_ok=True)
    image_dir.mkdir(parents=True, exist_ok=True)
    for index in frames:
        name = f"{index:010d}.png"
        rgb, gt, lidar = kitti_arrays(index, h, w)
        Image.fromarray(rgb).save(image_dir / name)
        Image.fromarray(gt).save(base / "proj_depth" / "groundtruth" / "image_02" / name)
        Image.fromarray(lidar).save(base / "proj_depth" / "velodyne_raw" / "image_02" / name)
        arrays[f"{drive}_{index:010d}_image_02"] = (rgb, gt, lidar)
    write_calib(calib or base / "calib_cam_to_cam.txt", w, h)
    return arrays


DRIVE_A, DRIVE_B = "2011_09_26_drive_0002_sync", "2011_09_28_drive_0016_sync"


@pytest.fixture(scope="module")
def kitti_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("kitti")
    arrays = write_kitti_drive(root / "val", DRIVE_A, [5, 6], 20, 30)
    arrays.update(write_kitti_drive(root / "val", DRIVE_B, [5], 20, 30))
    arrays.update(write_kitti_drive(root / "train", "2011_09_29_drive_0004_sync", [7], 20, 30))
    return root, arrays


def test_kitti_drives_are_read_in_metres_with_their_lidar_and_calibration(kitti_root):
    root, arrays = kitti_root
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # outdoor depth in metres raises no scale warning
        ds = open_dataset("kitti-dc", path=root, split="val")
        frames = list(ds)
    assert ds.ids == [
        f"{DRIVE_A}_0000000005_image_02",
        f"{DRIVE_A}_0000000006_image_02",
        f"{DRIVE_B}_0000000005_image_02",
    ]
    for frame in frames:
        rgb, gt, lidar = arrays[frame.id]
        assert frame.rgb.dtype == np.uint8 and frame.gt.dtype == np.float32 and frame.gt.shape == (20, 30)
        np.testing.assert_array_equal(frame.rgb, rgb)
        np.testing.assert_array_equal(frame.gt, gt.astype(np.float32) / 256)
        np.testing.assert_array_equal(frame.extra["sparse"], lidar.astype(np.float32) / 256)
        np.testing.assert_array_equal(frame.depth, frame.gt)  # the samplers draw from the GT
        assert (frame.gt == 0).mean() == pytest.approx(1 / 3, abs=0.02)  # semi-dense stays so
        assert frame.intrinsics == Intrinsics(KITTI_FX, KITTI_FX, KITTI_CX, KITTI_CY, 30, 20)
    lidar_ds = open_dataset("kitti-dc", path=root / "val", depth="velodyne_raw")
    np.testing.assert_array_equal(lidar_ds[0].depth, lidar_ds[0].extra["sparse"])
    assert len(open_dataset("kitti-dc", path=root)) == 4  # both splits, found two levels down
    assert len(open_dataset("kitti-dc", path=root / "val" / DRIVE_B)) == 1
    with pytest.raises(DepthFileError, match="no KITTI depth completion drives"):
        open_dataset("kitti-dc", path=root / "val" / DRIVE_A, camera="image_03")


def test_kitti_images_and_calibration_from_the_raw_tree(tmp_path):
    raw = tmp_path / "raw"
    arrays = write_kitti_drive(
        tmp_path / "val",
        DRIVE_A,
        [5],
        20,
        30,
        images=raw / "2011_09_26" / DRIVE_A,
        calib=raw / "2011_09_26" / "calib_cam_to_cam.txt",
    )
    with pytest.raises(DepthFileError, match="raw=RAW"):
        open_dataset("kitti-dc", path=tmp_path / "val")
    frame = open_dataset("kitti-dc", path=tmp_path / "val", raw=str(raw))[0]
    np.testing.assert_array_equal(frame.rgb, arrays[frame.id][0])
    assert frame.intrinsics.cx == KITTI_CX


def test_kitti_benchmark_crop_from_full_frames(tmp_path):
    write_kitti_drive(tmp_path / "val", DRIVE_A, [5], 375, 1242)
    full, cropped = (open_dataset("kitti-dc", path=tmp_path, split="val", crop=c)[0] for c in (False, True))
    assert (
        full.gt.shape == (375, 1242)
        and cropped.gt.shape == (352, 1216)
        and cropped.rgb.shape == (352, 1216, 3)
    )
    top, left = 375 - 352, (1242 - 1216) // 2  # 23, 13
    for a, b in (
        (cropped.gt, full.gt),
        (cropped.extra["sparse"], full.extra["sparse"]),
        (cropped.rgb, full.rgb),
    ):
        np.testing.assert_array_equal(a, b[top:, left : left + 1216])
    assert cropped.intrinsics == Intrinsics(KITTI_FX, KITTI_FX, KITTI_CX - 13, KITTI_CY - 23, 1216, 352)
    # the same 3-D point lands on the same pixel of both
    z = 10.0
    x, y = (700 - full.intrinsics.cx) * z / KITTI_FX, (300 - full.intrinsics.cy) * z / KITTI_FX
    u = cropped.intrinsics.fx * x / z + cropped.intrinsics.cx
    v = cropped.intrinsics.fy * y / z + cropped.intrinsics.cy
    assert (u, v) == pytest.approx((700 - left, 300 - top))


def write_selection(root: Path, entries) -> dict:
    """val_selection_cropped with the official names and a 3×3 matrix per frame."""
    for sub in ("image", "velodyne_raw", "groundtruth_depth", "intrinsics"):
        (root / sub).mkdir(parents=True)
    arrays = {}
    for drive, index, cx in entries:
        rgb, gt, lidar = kitti_arrays(index, 352, 1216)
        tail = f"{index:010d}_image_02"
        Image.fromarray(rgb).save(root / "image" / f"{drive}_image_{tail}.png")
        Image.fromarray(lidar).save(root / "velodyne_raw" / f"{drive}_velodyne_raw_{tail}.png")
        Image.fromarray(gt).save(root / "groundtruth_depth" / f"{drive}_groundtruth_depth_{tail}.png")
        k = f"{KITTI_FX:e} 0.000000e+00 {cx:e} 0.000000e+00 {KITTI_FX:e} 1.498540e+02 0 0 1"
        (root / "intrinsics" / f"{drive}_image_{tail}.txt").write_text(k + "\n")
        arrays[f"{drive}_{tail}"] = (rgb, gt, lidar, cx)
    return arrays


def test_kitti_val_selection_cropped(tmp_path):
    root = tmp_path / "depth_selection" / "val_selection_cropped"
    arrays = write_selection(root, [(DRIVE_A, 5, 596.3406), (DRIVE_B, 73, 603.1)])
    ds = open_dataset("kitti-dc", path=tmp_path)  # found below the benchmark's root
    assert ds.ids == sorted(arrays)
    for frame in ds:
        rgb, gt, lidar, cx = arrays[frame.id]
        assert frame.gt.shape == (352, 1216)
        np.testing.assert_array_equal(frame.rgb, rgb)
        np.testing.assert_array_equal(frame.gt, gt / np.float32(256))
        np.testing.assert_array_equal(frame.extra["sparse"], lidar / np.float32(256))
        assert frame.intrinsics == Intrinsics(KITTI_FX, KITTI_FX, cx, 149.854, 1216, 352)
    (root / "velodyne_raw" / f"{DRIVE_B}_velodyne_raw_{73:010d}_image_02.png").unlink()
    with pytest.raises(DepthFileError, match="1 frames lack a file.*velodyne_raw"):
        open_dataset("kitti-dc", path=root)


def test_kitti_errors(tmp_path):
    write_kitti_drive(tmp_path / "val", DRIVE_A, [5], 20, 30)
    (tmp_path / "val" / DRIVE_A / "calib_cam_to_cam.txt").unlink()
    with pytest.raises(IntrinsicsError, match="no calib_cam_to_cam.txt for drive"):
        open_dataset("kitti-dc", path=tmp_path / "val")
    bad = tmp_path / "bad_calib.txt"
    bad.write_text("S_rect_02: 30 20\n")
    with pytest.raises(IntrinsicsError, match="lacks P_rect_02"):
        read_cam_to_cam(bad)
    write_calib(tmp_path / "val" / DRIVE_A / "calib_cam_to_cam.txt", 31, 20)  # wrong size
    with pytest.raises(IntrinsicsError, match="31x20 images but the image is 30x20"):
        open_dataset("kitti-dc", path=tmp_path / "val")[0]
    anonymous = tmp_path / "test_depth_completion_anonymous"
    for sub in ("image", "velodyne_raw", "intrinsics"):
        (anonymous / sub).mkdir(parents=True)
    with pytest.raises(DepthFileError, match="no ground truth"):
        open_dataset("kitti-dc", path=anonymous)
    with pytest.raises(DepthFileError, match="not a folder"):
        open_dataset("kitti-dc", path=tmp_path / "nowhere")


@pytest.fixture()
def completed(monkeypatch):
    """The sparse maps the nearest backend is asked to complete, in call order."""
    seen = []
    original = interpolation.NearestBackend.complete

    def record(self, rgb, sparse, intrinsics=None):
        seen.append(np.array(sparse))
        return original(self, rgb, sparse, intrinsics)

    monkeypatch.setattr(interpolation.NearestBackend, "complete", record)
    return seen


def test_evaluate_kitti_given_all_records_exactly_each_frames_lidar_points(kitti_root, tmp_path, completed):
    root, arrays = kitti_root
    out = tmp_path / "out"
    argv = [
        "evaluate",
        "--dataset",
        "kitti-dc",
        "--path",
        root,
        "--split",
        "val",
        "--samplers",
        "given:all=true",
    ]
    argv += [
        "--k",
        "1000",
        "--seeds",
        "0,1",
        "--backend",
        "nearest",
        "--no-progress",
        "--no-plots",
        "--out",
        out,
    ]
    assert main([str(a) for a in argv]) == 0
    records = [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]
    assert len(records) == 3 * 2 and all(r["status"] == "ok" for r in records)
    for r in records:
        _, gt, lidar = arrays[r["frame"]]
        assert r["k_drawn"] == np.count_nonzero(lidar)  # every LiDAR point, whatever K
        assert r["n_eval_pixels"] == np.count_nonzero(gt)  # the metrics: the GT's valid pixels
        on_gt = (lidar > 0) & (gt > 0)  # the LiDAR reads 0.3 m more than the GT here
        assert r["input_n"] == on_gt.sum() and r["input_mae"] == pytest.approx(0.3, abs=1 / 256)
    # the backend got exactly the LiDAR maps, values included, for every seed
    lidar_maps = [lidar.astype(np.float32) / 256 for _, _, lidar in arrays.values()]
    assert len(completed) == 6
    for sparse in completed:
        assert any(np.array_equal(sparse, m) for m in lidar_maps)
    frame = open_dataset("kitti-dc", path=root, split="val")[0]
    drawn = draw_unit_sample(frame, None, 1000, "given:all=true", 3, "depth")
    np.testing.assert_array_equal(drawn.depth, frame.extra["sparse"])


# ----------------------------------------------------------------------------- VOID
def void_arrays(index: int, h: int = 24, w: int = 32, points: int = 15):
    rows, cols = np.mgrid[0:h, 0:w]
    metres = 0.8 + 0.02 * rows + 0.01 * cols + 0.1 * index
    gt = np.where((rows * cols + index) % 4 == 0, 0, np.round(metres * 256)).astype(np.uint16)
    flat = np.random.default_rng(index).choice(h * w, points, replace=False)
    sparse = np.zeros(h * w, np.uint16)
    sparse[flat] = np.round((metres.ravel()[flat] - 0.05) * 256)
    rgb = np.stack([rows * 5, cols * 5, np.full_like(rows, index)], -1).astype(np.uint8)
    return rgb, gt, sparse.reshape(h, w)


def write_void(root: Path, sequences: dict, listings: dict) -> dict:
    """void_150 with ``sequences`` {name: (fx, [timestamps])} and ``{split}_image.txt`` listings."""
    arrays = {}
    for seq_index, (seq, (fx, stamps)) in enumerate(sequences.items()):
        base = root / "void_150" / "data" / seq
        for sub in ("image", "sparse_depth", "validity_map", "ground_truth"):
            (base / sub).mkdir(parents=True)
        np.savetxt(base / "K.txt", [[fx, 0, 15.5], [0, fx, 11.5], [0, 0, 1]])
        for j, stamp in enumerate(stamps):
            rgb, gt, sparse = void_arrays(10 * seq_index + j)
            Image.fromarray(rgb).save(base / "image" / f"{stamp}.png")
            Image.fromarray(gt).save(base / "ground_truth" / f"{stamp}.png")
            Image.fromarray(sparse).save(base / "sparse_depth" / f"{stamp}.png")
            Image.fromarray(np.where(sparse > 0, 256, 0).astype(np.uint16)).save(
                base / "validity_map" / f"{stamp}.png"
            )
            arrays[f"{seq}/{stamp}"] = (rgb, gt, sparse, fx)
    for split, names in listings.items():
        lines = [f"void_150/data/{name.split('/')[0]}/image/{name.split('/')[1]}.png" for name in names]
        (root / "void_150" / f"{split}_image.txt").write_text("\n".join(lines) + "\n")
    return arrays


def test_void_frames_points_units_and_cameras_per_sequence(tmp_path):
    arrays = write_void(
        tmp_path,
        {"classroom": (510.0, ["1552097915.5257", "1552097916.0"]), "garden": (480.0, ["1552100000.1"])},
        {"test": ["garden/1552100000.1", "classroom/1552097916.0"]},
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ds = open_dataset("void", path=tmp_path, density=150)
        frames = list(ds)
    assert ds.ids == ["classroom/1552097915.5257", "classroom/1552097916.0", "garden/1552100000.1"]
    for frame in frames:
        rgb, gt, sparse, fx = arrays[frame.id]
        np.testing.assert_array_equal(frame.rgb, rgb)
        np.testing.assert_array_equal(frame.gt, gt / np.float32(256))
        np.testing.assert_array_equal(frame.extra["sparse"], sparse / np.float32(256))
        assert np.count_nonzero(frame.extra["sparse"]) == 15
        np.testing.assert_array_equal(frame.depth, frame.gt)
        assert frame.intrinsics == Intrinsics(fx, fx, 15.5, 11.5, 32, 24)
    test = open_dataset("void", path=tmp_path / "void_150", split="test", depth="sparse_depth")
    assert test.ids == ["classroom/1552097916.0", "garden/1552100000.1"]
    np.testing.assert_array_equal(test[1].depth, test[1].extra["sparse"])
    drawn = draw_unit_sample(test[1], None, 15, "given", 0, "depth")
    np.testing.assert_array_equal(drawn.depth, test[1].extra["sparse"])
    assert len(open_dataset("void", path=tmp_path / "void_150" / "data" / "garden")) == 1


def test_void_errors(tmp_path):
    write_void(tmp_path, {"office": (500.0, ["1.0", "2.0"])}, {"train": ["office/3.0"]})
    root = tmp_path / "void_150"
    with pytest.raises(DepthFileError, match="lists 1 frames that are not under"):
        open_dataset("void", path=root, split="train")
    with pytest.raises(DepthFileError, match="no test_image.txt"):
        open_dataset("void", path=root, split="test")
    validity = root / "data" / "office" / "validity_map" / "2.0.png"
    Image.fromarray(np.zeros((24, 32), np.uint16)).save(validity)
    with pytest.raises(DepthFileError, match="points outside validity_map"):
        open_dataset("void", path=root)[1]
    (root / "data" / "office" / "ground_truth" / "1.0.png").unlink()
    with pytest.raises(DepthFileError, match="office/1.0 has no ground_truth/1.0.png"):
        open_dataset("void", path=root)
    (root / "data" / "office" / "K.txt").unlink()
    with pytest.raises(DepthFileError, match="no K.txt"):
        open_dataset("void", path=root)


# ----------------------------------------------------------------------------- sparse-to-dense .h5
def h5_arrays(index: int, h: int = 480, w: int = 640):
    rows, cols = np.mgrid[0:h, 0:w]
    depth = (1.0 + 0.004 * rows + 0.001 * cols + 0.5 * index).astype(np.float32)
    depth[(rows + cols + index) % 97 == 0] = 0
    rgb = np.stack([rows % 256, cols % 256, np.full_like(rows, index)], -1).astype(np.uint8)
    return rgb, depth


def write_h5(path: Path, rgb: np.ndarray, depth, **extra) -> None:
    import h5py

    path.parent.mkdir(parents=True, exist_ok=True)
    with h5py.File(path, "w") as f:
        f["rgb"] = rgb.transpose(2, 0, 1)  # channels first, as sparse-to-dense stores it
        if depth is not None:
            f["depth"] = depth
        for name, value in extra.items():
            f[name] = value


@pytest.fixture(scope="module")
def h5_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("nyudepthv2")
    arrays = {}
    for split, name, index in (
        ("val", "official/00001", 0),
        ("val", "official/00002", 1),
        ("train", "basement_0001a/00001", 2),
    ):
        rgb, depth = h5_arrays(index)
        write_h5(root / split / f"{name}.h5", rgb, depth)
        arrays[split, name] = (rgb, depth)
    return root, arrays


def test_h5_frames_are_channels_last_metres_with_the_nyu_camera(h5_root):
    root, arrays = h5_root
    ds = open_dataset("nyu-h5", path=root, split="val")
    assert ds.ids == ["official/00001", "official/00002"]
    for frame in ds:
        rgb, depth = arrays["val", frame.id]
        assert frame.rgb.shape == (480, 640, 3) and frame.depth.dtype == np.float32
        np.testing.assert_array_equal(frame.rgb, rgb)
        np.testing.assert_array_equal(frame.depth, depth)
        np.testing.assert_array_equal(frame.gt, depth)
        assert frame.intrinsics == Intrinsics.preset("nyu")
    assert open_dataset("nyu-h5", path=root, split="train").ids == ["basement_0001a/00001"]
    assert len(open_dataset("nyu-h5", path=root)) == 3
    one = open_dataset("nyu-h5", path=root / "val" / "official" / "00002.h5")
    assert one.ids == ["00002"]
    # the NYU protocols apply as to the labeled file
    marigold = open_dataset("nyu-h5", path=root, split="val", protocol="marigold-dc-nyu", eigen_crop=True)[0]
    assert marigold.depth.shape == (228, 304) and marigold.intrinsics == Intrinsics.preset("nyu-crop")
    assert marigold.eval_mask is not None and not marigold.eval_mask.all()


def test_h5_other_sizes_need_intrinsics_and_bad_files_are_refused(tmp_path, monkeypatch):
    rgb, depth = h5_arrays(0, 12, 16)
    write_h5(tmp_path / "small" / "a.h5", rgb, depth)
    with pytest.raises(IntrinsicsError, match="16x12, not the 640x480"):
        open_dataset("nyu-h5", path=tmp_path / "small")[0]
    frame = open_dataset("nyu-h5", path=tmp_path / "small", intrinsics="10,10,7.5,5.5")[0]
    assert frame.intrinsics == Intrinsics(10, 10, 7.5, 5.5)
    write_h5(tmp_path / "bad" / "nodepth.h5", rgb, None)
    write_h5(tmp_path / "bad" / "wrongsize.h5", rgb, depth[:, :8])
    write_h5(tmp_path / "bad" / "negative.h5", rgb, -depth)
    (tmp_path / "bad" / "nothdf5.h5").write_bytes(b"not an hdf5 file")
    bad = open_dataset("nyu-h5", path=tmp_path / "bad", intrinsics="10,10,7.5,5.5")
    messages = {
        "nodepth": "lacks the datasets \\['depth'\\]",
        "wrongsize": "'depth' is float32 \\(12, 8\\), expected \\(H, W\\) = \\(12, 16\\)",
        "negative": "negative",
        "nothdf5": "cannot open .* as HDF5",
    }
    for index, frame_id in enumerate(bad.ids):
        with pytest.raises(
            InvalidDepthError if frame_id == "negative" else DepthFileError, match=messages[frame_id]
        ):
            bad[index]
    with pytest.raises(DepthFileError, match="has no val/ folder"):
        open_dataset("nyu-h5", path=tmp_path / "small", split="val")
    monkeypatch.setenv("GEOSPARSE_MAX_PIXELS", "100")  # 16×12 = 192 pixels
    with pytest.raises(DepthFileError, match="more than the limit of 100"):
        open_dataset("nyu-h5", path=tmp_path / "small", intrinsics="10,10,7.5,5.5")[0]
    monkeypatch.delenv("GEOSPARSE_MAX_PIXELS")
    (tmp_path / "empty").mkdir()
    with pytest.raises(DepthFileError, match="no .h5 files"):
        open_dataset("nyu-h5", path=tmp_path / "empty")
