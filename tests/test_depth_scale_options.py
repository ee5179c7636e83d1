"""Separate input and output depth scales, and the sensor's depth range of the scale check."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from PIL import Image

from geosparse.cli import main
from geosparse.datasets import open_dataset
from geosparse.errors import ConfigError
from geosparse.io import DEPTH_RANGES, DepthScaleWarning, depth_range, load_depth

INTR = ("--intrinsics", "60,60,31.5,23.5")


def run_cli(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def _street(h: int = 48, w: int = 64) -> np.ndarray:
    """(H, W) float metres of an outdoor-like frame, 8..40 m (median ≈ 24 m)."""
    rows, cols = np.mgrid[0:h, 0:w]
    return (8.0 + 32.0 * (rows * w + cols) / (h * w - 1)).astype(np.float32)


def _png(path, depth, scale):
    Image.fromarray(np.round(depth.astype(np.float64) * scale).astype(np.uint16)).save(path)
    return path


def test_depth_range_names_and_bounds():
    assert depth_range("indoor") == DEPTH_RANGES["indoor"] == (0.2, 10.0)
    assert depth_range(" Outdoor ") == (0.5, 120.0)
    assert depth_range("1:80") == (1.0, 80.0) and depth_range((0, 3)) == (0.0, 3.0)
    for bad in ("far", "5:1", "1:inf", "-1:3", "1:2:3", (1,)):
        with pytest.raises(ConfigError, match="depth range"):
            depth_range(bad)


def test_kitti_scale_warns_only_for_the_wrong_sensor_range(tmp_path):
    path = _png(tmp_path / "kitti.png", _street(), 256.0)
    with pytest.warns(DepthScaleWarning, match=r"0\.2-10 m.*--depth-range outdoor"):
        indoor = load_depth(path, 256.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        outdoor = load_depth(path, 256.0, plausible="outdoor")
        load_depth(path, 256.0, plausible="5:30")
    np.testing.assert_array_equal(indoor, outdoor)
    np.testing.assert_allclose(outdoor, _street(), atol=0.5 / 256)
    with pytest.warns(DepthScaleWarning, match="30-200 m"):
        load_depth(path, 256.0, plausible="30:200")


def test_cli_depth_range_silences_the_outdoor_warning(tmp_path, capsys):
    depth = _png(tmp_path / "kitti.png", _street(), 256.0)
    common = ["sample", "--depth", depth, *INTR, "-k", 5, "--sampler", "uniform", "--depth-scale", 256]
    code, _, err = run_cli(capsys, *common, "--out", tmp_path / "a.npy")
    assert code == 0 and err.startswith("warning: ") and "--depth-range" in err
    code, _, err = run_cli(capsys, *common, "--depth-range", "outdoor", "--out", tmp_path / "b.npy")
    assert code == 0 and err == ""
    code, _, err = run_cli(capsys, *common, "--depth-range", "near", "--out", tmp_path / "c.npy")
    assert code == 2 and err.count("\n") == 1 and err.startswith("error: depth range 'near'")
    assert not (tmp_path / "c.npy").exists()


def test_cli_reads_millimetres_and_writes_kitti_units(tmp_path, capsys):
    """--input-depth-scale 1000 --output-depth-scale 256: read mm, write ×256, in one command."""
    truth = _street()
    depth = _png(tmp_path / "mm.png", truth, 1000.0)
    code, _, err = run_cli(
        capsys,
        "sample",
        "--depth",
        depth,
        *INTR,
        "-k",
        40,
        "--sampler",
        "uniform",
        "--seed",
        3,
        "--input-depth-scale",
        1000,
        "--output-depth-scale",
        256,
        "--depth-range",
        "outdoor",
        "--out",
        tmp_path / "sparse.png",
    )
    assert code == 0, err
    units = np.asarray(Image.open(tmp_path / "sparse.png")).astype(np.float64)
    picked = units > 0
    assert picked.sum() == 40
    metres = np.round(truth.astype(np.float64) * 1000.0) / 1000.0  # what the mm file holds
    np.testing.assert_array_equal(units[picked], np.round(metres[picked] * 256.0))

    # complete: read KITTI units, write millimetres
    rgb = tmp_path / "rgb.png"
    Image.fromarray(np.zeros((48, 64, 3), np.uint8)).save(rgb)
    code, _, err = run_cli(
        capsys,
        "complete",
        "--rgb",
        rgb,
        "--sparse",
        tmp_path / "sparse.png",
        "--backend",
        "nearest",
        "--input-depth-scale",
        256,
        "--output-depth-scale",
        1000,
        "--depth-range",
        "outdoor",
        "--out",
        tmp_path / "dense.png",
    )
    assert code == 0, err
    dense_mm = np.asarray(Image.open(tmp_path / "dense.png")).astype(np.float64)
    rows, cols = np.nonzero(picked)
    np.testing.assert_array_equal(dense_mm[rows, cols], np.round(units[rows, cols] / 256.0 * 1000.0))


@pytest.mark.parametrize("specific", ["--input-depth-scale", "--output-depth-scale"])
def test_cli_depth_scale_with_a_specific_scale_is_refused(tmp_path, capsys, specific):
    depth = _png(tmp_path / "mm.png", _street() / 10, 1000.0)
    code, _, err = run_cli(
        capsys,
        "sample",
        "--depth",
        depth,
        *INTR,
        "-k",
        5,
        "--sampler",
        "uniform",
        "--depth-scale",
        1000,
        specific,
        256,
        "--out",
        tmp_path / "s.png",
    )
    assert code == 2 and err.count("\n") == 1
    assert err.startswith("error: --depth-scale sets the scale of input and output") and specific in err
    assert not (tmp_path / "s.png").exists()


def test_cli_remedy_names_the_flag_the_user_gave(tmp_path, capsys):
    np.save(tmp_path / "m.npy", _street() / 10)
    code, _, err = run_cli(
        capsys,
        "sample",
        "--depth",
        tmp_path / "m.npy",
        *INTR,
        "-k",
        5,
        "--sampler",
        "uniform",
        "--input-depth-scale",
        1000,
        "--out",
        tmp_path / "s.npy",
    )
    assert code == 2 and "leave out --input-depth-scale" in err


def test_rgbd_folder_is_told_the_sensor_range(tmp_path):
    frame = tmp_path / "street"
    frame.mkdir()
    _png(frame / "depth.png", _street(), 256.0)
    Image.fromarray(np.zeros((48, 64, 3), np.uint8)).save(frame / "color.png")
    (frame / "camera.json").write_text('{"depth_scale": 256, "intrinsics": "60,60,31.5,23.5"}')
    with pytest.warns(DepthScaleWarning, match="0.2-10 m"):
        open_dataset("rgbd-folder", path=frame)[0]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        depth = open_dataset("rgbd-folder", path=frame, depth_range="outdoor")[0].depth
    np.testing.assert_allclose(depth, _street(), atol=0.5 / 256)
    with pytest.raises(ConfigError, match="depth range 'street'"):
        open_dataset("rgbd-folder", path=frame, depth_range="street")
