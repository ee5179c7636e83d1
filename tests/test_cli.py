"""The command line on the real frames, and its one-line errors on bad input."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

import geosparse as gs
from geosparse.cli import main
from geosparse.io import load_depth

from .conftest import REAL_FRAMES, colour_file, real_frame_dir


def run_cli(capsys, *argv):
    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:  # argparse refuses an argument (one line, exit code 2)
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("name", sorted(REAL_FRAMES))
def test_sample_real_frames_prefers_camera_facing_pixels(name, tmp_path, capsys):
    folder = real_frame_dir(name)
    scale, intr = REAL_FRAMES[name]
    common = ["--depth", folder / "depth.png", "--depth-scale", scale, "--intrinsics", intr, "-k", 500]
    mean_cos = {}
    for sampler in ("geometry", "uniform"):
        out = tmp_path / f"{sampler}.npy"
        code, _, err = run_cli(
            capsys,
            "sample",
            *common,
            "--rgb",
            colour_file(folder),
            "--sampler",
            sampler,
            "--seed",
            0,
            "--out",
            out,
            "--preview",
            tmp_path / f"{sampler}.png",
            "--reliability-out",
            tmp_path / f"{sampler}-rel.png",
        )
        assert code == 0, err
        sparse = np.load(out)
        assert np.count_nonzero(sparse) == 500
        normals = gs.estimate_normals(load_depth(folder / "depth.png", scale), intr)
        picked = sparse > 0
        assert normals.valid[picked].mean() > (0.99 if sampler == "geometry" else 0.5)
        cos = normals.view_cosine()
        mean_cos[sampler] = cos[picked & normals.valid].mean()
        assert (tmp_path / f"{sampler}.png").stat().st_size > 10_000
    assert (tmp_path / "geometry-rel.png").is_file()
    assert mean_cos["geometry"] > mean_cos["uniform"] + 0.02


def test_reliability_command(tmp_path, capsys):
    folder = real_frame_dir("tum")
    code, out, err = run_cli(
        capsys,
        "reliability",
        "--depth",
        folder / "depth.png",
        "--depth-scale",
        5000,
        "--intrinsics",
        "tum",
        "--out",
        tmp_path / "rel.png",
        "--npy",
        tmp_path / "rel.npy",
        "--beta",
        4,
    )
    assert code == 0, err
    score = np.load(tmp_path / "rel.npy")
    # a thin layer: exactly the library's score of the frame (which test_reliability checks
    # against the geometry), not merely some map in [0, 1]
    expected = gs.reliability(load_depth(folder / "depth.png", 5000), "tum", beta=4)
    assert expected.max() > 0.9
    np.testing.assert_array_equal(score, expected)
    assert f"mean reliability {expected[expected > 0].mean():.3f}" in out
    with Image.open(tmp_path / "rel.png") as img:
        assert img.width > 400


def test_reliability_command_on_an_analytic_plane(tmp_path, capsys):
    # a tilted plane: every pixel scores (|n·p|/‖p‖)^β with the plane's known normal, times the
    # semantic table's value of its label (0.25 for the left columns)
    fx, fy, cx, cy = 45.0, 46.0, 31.8, 23.3
    v, u = np.mgrid[0:48, 0:64].astype(np.float64)
    rays = np.stack([(u - cx) / fx, (v - cy) / fy, np.ones_like(u)], axis=2)
    normal = np.array([0.5, -0.2, -0.8]) / np.linalg.norm([0.5, -0.2, -0.8])
    depth = (-2.0 / (rays @ normal)).astype(np.float32)
    np.save(tmp_path / "plane.npy", depth)
    np.save(tmp_path / "labels.npy", np.where(u < 20, 3, 7).astype(np.int32))
    (tmp_path / "table.json").write_text('{"3": 0.25, "7": 1.0}')
    code, out, err = run_cli(
        capsys,
        "reliability",
        "--depth",
        tmp_path / "plane.npy",
        "--intrinsics",
        f"{fx},{fy},{cx},{cy}",
        "--beta",
        2,
        "--terms",
        f"semantic={tmp_path / 'table.json'}",
        "--labels",
        tmp_path / "labels.npy",
        "--out",
        tmp_path / "rel.png",
        "--npy",
        tmp_path / "rel.npy",
    )
    assert code == 0, err
    p = depth[..., None] * rays
    cos = np.abs(p @ normal) / np.linalg.norm(p, axis=2)
    assert cos.min() < 0.8
    expected = np.where(u < 20, 0.25, 1.0) * cos**2
    np.testing.assert_allclose(np.load(tmp_path / "rel.npy"), expected, rtol=0, atol=2e-6)
    assert f"mean reliability {expected.mean():.3f}" in out


@pytest.fixture
def frame(tmp_path):
    depth = np.full((48, 64), 2.0, np.float32)
    depth[:, :20] = 1.5
    np.save(tmp_path / "depth.npy", depth)
    Image.fromarray(np.zeros((48, 64, 3), np.uint8)).save(tmp_path / "rgb.png")
    return tmp_path


def expect_error(capsys, tmp_path, *argv, match: str):
    out_file = tmp_path / "out.npy"
    code, _, err = run_cli(capsys, "sample", *argv, "--out", out_file)
    lines = [ln for ln in err.strip().splitlines() if ln]
    assert code == 2
    assert len(lines) == 1 and lines[0].startswith("error: ") and match in lines[0], err
    assert not out_file.exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".out")], "temporary file left behind"


def test_errors(frame, capsys):
    d = ["--depth", frame / "depth.npy"]
    i = ["--intrinsics", "60,60,31.5,23.5"]
    expect_error(capsys, frame, "--depth", frame / "missing.png", *i, "-k", 5, match="does not exist")
    expect_error(capsys, frame, *d, "--intrinsics", "0,60,31.5,23.5", "-k", 5, match="positive")
    expect_error(capsys, frame, *d, "--intrinsics", "nan,60,31.5,23.5", "-k", 5, match="finite")
    expect_error(capsys, frame, *d, "--intrinsics", "nyu", "-k", 5, match="640x480")
    expect_error(capsys, frame, *d, *i, "-k", 0, match="must be an integer from 1 to")
    expect_error(capsys, frame, *d, *i, "-k", 10**6, match="only 3072")
    expect_error(capsys, frame, *d, *i, "-k", 5, "--sampler", "best", match="unknown sampler")
    expect_error(capsys, frame, *d, *i, "-k", 5, "--window", 4, match="odd")
    Image.fromarray(np.zeros((40, 64, 3), np.uint8)).save(frame / "small.png")
    expect_error(capsys, frame, *d, *i, "-k", 5, "--rgb", frame / "small.png", match="same size")
    np.save(frame / "nan.npy", np.where(np.eye(48, 64) > 0, np.nan, 2.0).astype(np.float32))
    expect_error(capsys, frame, "--depth", frame / "nan.npy", *i, "-k", 5, match="NaN")
    np.save(frame / "neg.npy", -np.ones((48, 64), np.float32))
    expect_error(capsys, frame, "--depth", frame / "neg.npy", *i, "-k", 5, match="negative")
    np.save(frame / "zero.npy", np.zeros((48, 64), np.float32))
    expect_error(capsys, frame, "--depth", frame / "zero.npy", *i, "-k", 5, match="no valid pixel")
    png = frame / "d.png"
    Image.fromarray(np.full((48, 64), 2000, np.uint16)).save(png)
    (frame / "cut.png").write_bytes(png.read_bytes()[:60])
    expect_error(capsys, frame, "--depth", frame / "cut.png", *i, "-k", 5, match="cannot read")
    code, _, err = run_cli(
        capsys,
        "sample",
        "--depth",
        frame / "nan.npy",
        *i,
        "-k",
        5,
        "--nonfinite-as-invalid",
        "--out",
        frame / "ok.npy",
    )
    assert code == 0 and (frame / "ok.npy").is_file()


def test_scale_warning_is_one_line(capsys, tmp_path):
    Image.fromarray(np.full((48, 64), 12000, np.uint16)).save(tmp_path / "tum.png")
    code, _, err = run_cli(
        capsys,
        "sample",
        "--depth",
        tmp_path / "tum.png",
        "--intrinsics",
        "60,60,31.5,23.5",
        "-k",
        5,
        "--sampler",
        "uniform",
        "--out",
        tmp_path / "s.png",
    )
    assert code == 0
    assert err.startswith("warning: ") and "--depth-scale" in err


@pytest.mark.slow
def test_entry_point_runs():
    proc = subprocess.run(
        [sys.executable, "-m", "geosparse", "sample", "--help"], capture_output=True, text=True
    )
    assert proc.returncode == 0 and "--intrinsics" in proc.stdout
    proc = subprocess.run([sys.executable, "-m", "geosparse", "sample"], capture_output=True, text=True)
    assert proc.returncode == 2 and proc.stderr.startswith("error:")


def test_default_sampler_is_the_recommended_one(frame, capsys):
    from geosparse.samplers import RECOMMENDED_SAMPLER

    code, out, err = run_cli(
        capsys,
        "sample",
        "--depth",
        frame / "depth.npy",
        "--intrinsics",
        "60,60,31.5,23.5",
        "-k",
        20,
        "--seed",
        1,
        "--out",
        frame / "s.npy",
    )
    assert code == 0, err
    assert f"({RECOMMENDED_SAMPLER.split(':')[0]})" in out
    expected = gs.sample(
        np.load(frame / "depth.npy"), 20, sampler=RECOMMENDED_SAMPLER, intrinsics="60,60,31.5,23.5", seed=1
    )
    np.testing.assert_array_equal(np.load(frame / "s.npy"), expected.depth)
