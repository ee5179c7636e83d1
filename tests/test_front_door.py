"""The library's front door and the smaller messages that misled: depth plausibility for every
format, intrinsics in every usual form, frames of mismatched arrays named at their own sizes,
windows on tiny frames, masked arrays, and command-line messages in the command's own flags."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import geosparse as gs
from geosparse.datasets import Frame
from geosparse.errors import ConfigError, IntrinsicsError, ShapeMismatchError
from geosparse.io import DepthScaleWarning, load_depth

from .test_hostile_inputs import INTR, cli, frame  # noqa: F401  (a fixture)


# ----------------------------------------------------------------------------- depth units
def test_float_npy_depth_in_millimetres_warns_like_a_png_with_the_wrong_scale(tmp_path):
    millimetres = np.full((48, 64), 2860.0, np.float32)
    np.save(tmp_path / "mm.npy", millimetres)
    with pytest.warns(DepthScaleWarning, match=r"median depth 2\.86e\+03 m read as metres \(a float \.npy\)"):
        load_depth(tmp_path / "mm.npy")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        np.save(tmp_path / "m.npy", millimetres / 1000)
        load_depth(tmp_path / "m.npy")  # metres: no warning


@pytest.mark.parametrize("command", ["sample", "sample --given", "complete"])
def test_every_command_warns_about_float_npy_depth_in_millimetres(frame, capsys, command):  # noqa: F811
    np.save(frame / "mm.npy", np.load(frame / "m.npy") * 1000)
    np.save(frame / "sparse_mm.npy", np.load(frame / "sparse.npy") * 1000)
    if command == "sample":
        argv = ["sample", "--depth", frame / "mm.npy", *INTR, "-k", 5, "--sampler", "uniform"]
    elif command == "sample --given":
        argv = ["sample", "--depth", frame / "m.npy", "--given", frame / "sparse_mm.npy", *INTR, "-k", 5]
        argv += ["--sampler", "given"]
    else:
        argv = [
            "complete",
            "--rgb",
            frame / "rgb.png",
            "--sparse",
            frame / "sparse_mm.npy",
            "--backend",
            "nearest",
        ]
    code, _, err = cli(capsys, *argv, "--out", frame / "o.npy")
    assert code == 0, err
    warned = [line for line in err.splitlines() if line.startswith("warning:") and "read as metres" in line]
    assert len(warned) == 1, err


# ----------------------------------------------------------------------------- intrinsics
@pytest.mark.parametrize(
    "spec",
    [
        (50, 50, 32, 24),
        [50, 50, 32, 24],
        np.array([50.0, 50, 32, 24]),
        np.array([[50.0, 0, 32], [0, 50, 24], [0, 0, 1]]),
        [[50, 0, 32], [0, 50, 24], [0, 0, 1]],
        gs.Intrinsics(50, 50, 32, 24),
        "50,50,32,24",
    ],
    ids=["tuple", "list", "array", "matrix", "nested-list", "Intrinsics", "text"],
)
def test_intrinsics_are_accepted_in_every_usual_form(spec):
    assert gs.Intrinsics.parse(spec) == gs.Intrinsics(50, 50, 32, 24)
    depth = np.full((48, 64), 2.0, np.float32)
    drawn = gs.sample(depth, 20, sampler="geometry", intrinsics=spec, seed=0)
    reference = gs.sample(depth, 20, sampler="geometry", intrinsics=gs.Intrinsics(50, 50, 32, 24), seed=0)
    np.testing.assert_array_equal(drawn.rows, reference.rows)


def test_intrinsics_with_a_size_and_wrong_sequences():
    assert gs.Intrinsics.parse((50, 50, 32, 24, 64, 48)) == gs.Intrinsics(50, 50, 32, 24, 64, 48)
    with pytest.raises(IntrinsicsError, match="not a number"):
        gs.Intrinsics.parse((50, "x", 32, 24))
    with pytest.raises(IntrinsicsError, match=r"of shape \(3,\) must be \(fx, fy, cx, cy\)"):
        gs.Intrinsics.parse((50, 50, 32))
    with pytest.raises(IntrinsicsError, match="width and height must be positive integers"):
        gs.Intrinsics.parse((50, 50, 32, 24, 64.5, 48))
    with pytest.raises(IntrinsicsError, match="no skew"):
        gs.Intrinsics.parse([[50, 1, 32], [0, 50, 24], [0, 0, 1]])


# ----------------------------------------------------------------------------- tiny frames
def test_a_frame_too_small_for_any_window_says_so():
    intr = gs.Intrinsics(50, 50, 0.0, 0.0)
    with pytest.raises(ConfigError, match="1x1 image is too small for surface normals") as info:
        gs.sample(np.full((1, 1), 2.0, np.float32), 1, sampler="geometry", intrinsics=intr)
    assert "such as 5" not in str(info.value)
    with pytest.raises(ConfigError, match="use an odd window of at most 3") as info:
        gs.sample(np.full((2, 2), 2.0, np.float32), 1, sampler="geometry", intrinsics=intr)
    assert "such as 5" not in str(info.value)
    with pytest.raises(gs.NotEnoughPixelsError):  # the advice is followed: the window fits now
        gs.sample(np.full((2, 2), 2.0, np.float32), 1, sampler="geometry", intrinsics=intr, window=3)


# ----------------------------------------------------------------------------- frames
def test_a_frame_with_arrays_of_other_sizes_is_refused_at_its_own_sizes():
    depth = np.full((48, 64), 2.0, np.float32)
    intr = gs.Intrinsics(50, 50, 32, 24)
    with pytest.raises(ShapeMismatchError, match="frame 'f': its rgb is 60x45 but its depth is 64x48"):
        Frame("f", np.zeros((45, 60, 3), np.uint8), depth, depth, intr)
    with pytest.raises(ShapeMismatchError, match="its gt is 64x47"):
        Frame("f", np.zeros((48, 64, 3), np.uint8), depth, depth[:-1], intr)
    with pytest.raises(ShapeMismatchError, match=r"its extra\['sparse'\] is"):
        Frame("f", np.zeros((48, 64, 3), np.uint8), depth, depth, intr, extra={"sparse": depth[:, :10]})


# ----------------------------------------------------------------------------- masked arrays
def test_a_masked_depth_counts_its_mask_as_missing():
    depth = np.ma.masked_array(np.full((48, 64), 2.0, np.float32), mask=np.zeros((48, 64), bool))
    depth.mask[:, :60] = True
    depth.data[:, :60] = np.nan  # what hides under the mask never counts
    drawn = gs.sample(depth, 48 * 4, sampler="uniform", seed=0)
    assert set(drawn.cols.tolist()) == {60, 61, 62, 63}
    with pytest.raises(gs.NotEnoughPixelsError):
        gs.sample(depth, 48 * 4 + 1, sampler="uniform", seed=0)


def test_a_masked_rgb_is_refused():
    depth = np.full((48, 64), 2.0, np.float32)
    with pytest.raises(gs.InvalidImageError, match="masked array"):
        gs.sample(depth, 5, rgb=np.ma.masked_array(np.zeros((48, 64, 3), np.uint8)), seed=0)


# ----------------------------------------------------------------------------- flags, not parameters
def test_train_messages_name_the_commands_flags(tmp_path, capsys):
    pytest.importorskip("torch")
    folder = tmp_path / "frames"
    from .test_hostile_inputs import _rgbd_folder

    folder = _rgbd_folder(tmp_path)
    code, _, err = cli(
        capsys,
        "train",
        "--dataset",
        "rgbd-folder",
        "--path",
        folder,
        "--size",
        "32x32",
        "--k",
        "5-10",
        "--steps",
        1,
        "--out",
        tmp_path / "run",
    )
    assert code == 2 and "(lower --validation-scenes)" in err and "validation_scenes" not in err, err
    code, _, err = cli(
        capsys, "train", "--size", "32x32", "--k", "2000", "--steps", 1, "--out", tmp_path / "r"
    )
    assert code == 2 and "lower --k, or give a larger --size" in err, err
