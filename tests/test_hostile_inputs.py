"""Hostile inputs at the command line, one test (or more) per case of the hardening list.

A refused input must give one ``error:`` line on stderr and exit code 2, and leave every file
as it was: nothing written, no temporary file, no folder created, the inputs untouched.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import zlib
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import geosparse as gs
from geosparse import Intrinsics
from geosparse.cli import main
from geosparse.datasets import Frame, open_dataset, register_dataset
from geosparse.datasets.synthetic_rooms import SyntheticDataset
from geosparse.errors import ConfigError, GeosparseError, InvalidDepthError, NotEnoughPixelsError
from geosparse.evaluation import EvaluationConfig, run_evaluation
from geosparse.evaluation.runner import RESULTS_FILE
from geosparse.outputs import LOCK_FILE

from .test_outputs import tree, unwritable  # noqa: F401  (a fixture)

H, W = 48, 64
INTR = ["--intrinsics", "60,60,31.5,23.5"]


def cli(capsys, *argv) -> tuple[int, str, str]:
    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:  # argparse refuses an argument
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def refused(capsys, root: Path, *argv, match: str) -> str:
    """Run the command; it must fail with one matching error line and change nothing under root."""
    before = tree(root)
    code, _, err = cli(capsys, *argv)
    lines = err.strip().splitlines()
    assert code == 2, err
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert match in lines[0], lines[0]
    assert tree(root) == before, "a refused command wrote, removed or changed a file"
    return lines[0]


@pytest.fixture
def frame(tmp_path):
    """A 64x48 frame: float depth (.npy, metres), 16-bit depth (.png, mm), an RGB image."""
    depth = np.full((H, W), 2.0, np.float32)
    depth[:, :20] = 1.5
    np.save(tmp_path / "m.npy", depth)
    Image.fromarray(np.round(depth * 1000).astype(np.uint16)).save(tmp_path / "d.png")
    Image.fromarray(np.zeros((H, W, 3), np.uint8)).save(tmp_path / "rgb.png")
    sparse = np.zeros((H, W), np.float32)
    sparse[::6, ::6] = 2.0
    np.save(tmp_path / "sparse.npy", sparse)
    return tmp_path


class _Planes:
    """Frames of tilted planes; every default of the reader is a plain value (for resume tests)."""

    def __init__(self, frames=2, seed=0, protocol="full", width=48, height=36, broken=False):
        self.ids = [f"p{i}" for i in range(frames)]
        self.width, self.height, self.broken = width, height, broken

    def __len__(self):
        return len(self.ids)

    def __getitem__(self, index):
        if self.broken:
            raise OSError("simulated unreadable frame")
        rows, cols = np.mgrid[0 : self.height, 0 : self.width]
        gt = (1.5 + 0.2 * index + 0.01 * rows + 0.005 * cols).astype(np.float32)
        rgb = np.stack([rows * 5, cols * 3, np.full_like(rows, 60)], -1).astype(np.uint8)
        intr = Intrinsics(40.0, 40.0, self.width / 2, self.height / 2)
        return Frame(self.ids[index], rgb, gt, gt, intr)


register_dataset("hostile-planes")(_Planes)
EVALUATE = [
    "evaluate",
    "--dataset",
    "hostile-planes",
    "--k",
    "10",
    "--seeds",
    "0",
    "--samplers",
    "uniform",
    "--backend",
    "nearest",
    "--no-plots",
    "--no-progress",
]


# ----------------------------------------------------------------------------- 1
def test_01_float_depth_with_a_depth_scale_is_refused(frame, capsys):
    line = refused(
        capsys,
        frame,
        "sample",
        "--depth",
        frame / "m.npy",
        "--depth-scale",
        5000,
        *INTR,
        "-k",
        5,
        "--out",
        frame / "s.npy",
        match="metres already",
    )
    assert "leave out --depth-scale" in line
    with pytest.raises(InvalidDepthError, match="leave out the scale"):
        gs.io.load_depth(frame / "m.npy", 1.0)  # not even a harmless-looking 1: a scale is for integers
    np.save(frame / "units.npy", np.full((H, W), 2000, np.uint16))
    code, _, err = cli(
        capsys,
        "sample",
        "--depth",
        frame / "units.npy",
        "--depth-scale",
        5000,
        *INTR,
        "-k",
        5,
        "--sampler",
        "uniform",
        "--out",
        frame / "s.npy",
    )
    assert code == 0, err
    assert set(np.unique(np.load(frame / "s.npy"))) == {0.0, np.float32(0.4)}, "integer units are divided"
    code, _, err = cli(
        capsys,
        "sample",
        "--depth",
        frame / "m.npy",
        *INTR,
        "-k",
        5,
        "--sampler",
        "uniform",
        "--out",
        frame / "t.npy",
    )
    assert code == 0 and set(np.unique(np.load(frame / "t.npy"))) <= {0.0, 1.5, 2.0}, (
        "float depth kept as metres"
    )


def test_01_nyu_raw_pgm_takes_no_scale(tmp_path):
    raw = np.full((4, 5), 700, "<u2")
    (tmp_path / "d.pgm").write_bytes(b"P5\n5 4\n65535\n" + raw.tobytes())
    with pytest.raises(InvalidDepthError, match="conversion to metres is fixed"):
        gs.io.load_depth(tmp_path / "d.pgm", 1000)


def test_01_the_depth_scale_is_for_whichever_of_depth_and_given_holds_integer_units(frame, capsys):
    """--depth-scale is shared by --depth and --given: it goes to the integer file of the two,
    never to one in metres, and is refused only when neither holds integer units."""
    given = np.zeros((H, W), np.float32)
    given[::8, ::8] = 1.25
    np.save(frame / "given.npy", given)  # metres
    Image.fromarray(np.round(given * 5000).astype(np.uint16)).save(frame / "given.png")  # TUM units
    Image.fromarray(np.full((H, W), 10000, np.uint16)).save(frame / "d5000.png")  # 2 m at 5000/m
    common = [*INTR, "--depth-scale", 5000, "--sampler", "given", "-k", int((given > 0).sum())]
    for depth, given_file, out in (("d5000.png", "given.npy", "a.npy"), ("m.npy", "given.png", "b.npy")):
        code, _, err = cli(
            capsys,
            "sample",
            "--depth",
            frame / depth,
            "--given",
            frame / given_file,
            *common,
            "--out",
            frame / out,
        )
        assert code == 0, (depth, given_file, err)
        np.testing.assert_allclose(np.load(frame / out), given, rtol=0, atol=1e-6)  # not /5000, not /1000
    line = refused(
        capsys,
        frame,
        "sample",
        "--depth",
        frame / "m.npy",
        "--given",
        frame / "given.npy",
        *common,
        "--out",
        frame / "c.npy",
        match="metres already",
    )
    assert "leave out --depth-scale" in line


def test_01_given_points_are_an_input_and_their_remedy_names_the_flag(frame, capsys):
    given = np.zeros((H, W), np.float32)
    given[0, :3] = 2.0
    np.save(frame / "given.npy", given)
    common = ["--depth", frame / "m.npy", *INTR, "--sampler", "given", "--given", frame / "given.npy"]
    refused(
        capsys, frame, "sample", *common, "-k", 3, "--out", frame / "given.npy", match="is the input --given"
    )
    refused(capsys, frame, "sample", *common, "-k", 4, "--out", frame / "s.npy", match="or --allow-fewer")


# ----------------------------------------------------------------------------- 2
def test_02_an_output_equal_to_an_input_is_refused(frame, capsys):
    common = [*INTR, "-k", 5, "--sampler", "uniform"]
    refused(
        capsys, frame, "sample", "--depth", frame / "d.png", *common, "--out", frame / "d.png", match="--out"
    )
    refused(
        capsys,
        frame,
        "sample",
        "--depth",
        frame / "d.png",
        *common,
        "--out",
        frame / "s.npy",
        "--reliability-out",
        frame / "d.png",
        match="is the input --depth",
    )
    refused(
        capsys,
        frame,
        "sample",
        "--depth",
        frame / "d.png",
        "--rgb",
        frame / "rgb.png",
        *common,
        "--out",
        frame / "s.npy",
        "--preview",
        frame / "rgb.png",
        match="is the input --rgb",
    )
    refused(
        capsys,
        frame,
        "complete",
        "--rgb",
        frame / "rgb.png",
        "--sparse",
        frame / "sparse.npy",
        "--backend",
        "nearest",
        "--out",
        frame / "sparse.npy",
        match="is the input --sparse",
    )
    refused(
        capsys,
        frame,
        "reliability",
        "--depth",
        frame / "m.npy",
        *INTR,
        "--out",
        frame / "r.png",
        "--npy",
        frame / "m.npy",
        match="is the input --depth",
    )
    (frame / "link.npy").symlink_to(frame / "m.npy")
    refused(
        capsys,
        frame,
        "sample",
        "--depth",
        frame / "link.npy",
        *common,
        "--out",
        frame / "m.npy",
        match="is the input --depth",
    )


# ----------------------------------------------------------------------------- 3
def test_03_two_outputs_on_one_path_are_refused(frame, capsys):
    common = ["--depth", frame / "m.npy", *INTR, "-k", 5]
    refused(
        capsys,
        frame,
        "sample",
        *common,
        "--out",
        frame / "s.png",
        "--preview",
        frame / "s.png",
        match="--out and --preview are both",
    )
    refused(
        capsys,
        frame,
        "sample",
        *common,
        "--out",
        frame / "s.npy",
        "--preview",
        frame / "p.png",
        "--reliability-out",
        frame / "." / "p.png",
        match="--reliability-out and --preview are both",
    )
    refused(
        capsys,
        frame,
        "complete",
        "--rgb",
        frame / "rgb.png",
        "--sparse",
        frame / "sparse.npy",
        "--backend",
        "nearest",
        "--out",
        frame / "c.png",
        "--preview",
        frame / "c.png",
        match="are both",
    )


# ----------------------------------------------------------------------------- 4
def test_04_a_huge_window_or_radius_is_refused_up_front(frame, capsys):
    common = ["--depth", frame / "m.npy", *INTR]
    refused(
        capsys,
        frame,
        "sample",
        *common,
        "-k",
        5,
        "--window",
        600001,
        "--out",
        frame / "s.npy",
        match="window 600001 is too large for the 64x48 image",
    )
    refused(
        capsys,
        frame,
        "reliability",
        *common,
        "--window",
        129,
        "--out",
        frame / "r.png",
        match="a window of 127 already holds the whole image",
    )
    refused(
        capsys,
        frame,
        "sample",
        *common,
        "-k",
        5,
        "--radius",
        5,
        "--out",
        frame / "s.npy",
        match="radius 5 m is larger than 1 m",
    )
    refused(
        capsys,
        frame,
        "sample",
        *common,
        "-k",
        5,
        "--sampler",
        "stratified:weight=geometry,window=999",
        "--out",
        frame / "s.npy",
        match="too large",
    )
    depth = np.load(frame / "m.npy")
    gs.estimate_normals(depth, "60,60,31.5,23.5", window=127)  # the largest window still works
    with pytest.raises(ConfigError, match="too large"):
        gs.estimate_normals(depth, "60,60,31.5,23.5", window=129)


def test_04_the_torch_path_refuses_the_same_window():
    torch = pytest.importorskip("torch")
    from geosparse.torch import estimate_normals

    with pytest.raises(ConfigError, match="too large"):
        estimate_normals(torch.ones(1, H, W), Intrinsics(60, 60, 31.5, 23.5), window=600001)


# ----------------------------------------------------------------------------- 5
def test_05_an_unwritable_output_folder_is_refused(frame, unwritable, capsys):  # noqa: F811
    refused(
        capsys,
        frame,
        "sample",
        "--depth",
        frame / "m.npy",
        *INTR,
        "-k",
        5,
        "--out",
        unwritable / "s.npy",
        match="does not accept new files",
    )
    refused(capsys, frame, *EVALUATE, "--out", unwritable / "run", match="does not accept new files")
    refused(capsys, frame, "demo", "--out", unwritable / "demo", match="does not accept new files")


# ----------------------------------------------------------------------------- 6
def test_06_an_existing_folder_as_output_file_is_refused(frame, capsys):
    (frame / "d.npy").mkdir()
    refused(
        capsys,
        frame,
        "sample",
        "--depth",
        frame / "m.npy",
        *INTR,
        "-k",
        5,
        "--out",
        frame / "d.npy",
        match="is a folder; give a file name",
    )
    refused(
        capsys,
        frame,
        "reliability",
        "--depth",
        frame / "m.npy",
        *INTR,
        "--out",
        frame / "r.png",
        "--npy",
        frame / "d.npy",
        match="--npy",
    )


# ----------------------------------------------------------------------------- 7
def test_07_an_existing_file_as_output_folder_is_refused(frame, capsys):
    (frame / "F").write_text("mine")
    refused(capsys, frame, *EVALUATE, "--out", frame / "F", match="is a file, not a folder")
    refused(capsys, frame, "demo", "--out", frame / "F", match="is a file, not a folder")
    refused(capsys, frame, *EVALUATE, "--out", frame / "F" / "run", match="is a file, not a folder")


# ----------------------------------------------------------------------------- 8
def test_08_several_outputs_are_written_together_or_not_at_all(frame, unwritable, capsys):  # noqa: F811
    refused(
        capsys,
        frame,
        "sample",
        "--depth",
        frame / "m.npy",
        *INTR,
        "-k",
        5,
        "--out",
        frame / "s.npy",
        "--preview",
        unwritable / "p.png",
        match="--preview",
    )
    refused(
        capsys,
        frame,
        "reliability",
        "--depth",
        frame / "m.npy",
        *INTR,
        "--out",
        frame / "r.png",
        "--npy",
        unwritable / "r.npy",
        match="--npy",
    )
    refused(
        capsys,
        frame,
        "complete",
        "--rgb",
        frame / "rgb.png",
        "--sparse",
        frame / "sparse.npy",
        "--backend",
        "nearest",
        "--out",
        frame / "dense.npy",
        "--preview",
        unwritable / "p.png",
        match="--preview",
    )


def test_08_a_write_that_fails_late_leaves_no_output(frame, capsys, monkeypatch):
    import geosparse.viz as viz  # `sample` imports its picture writers from here when it writes one

    def disk_full(path, *args, **kwargs):
        raise OSError(28, "No space left on device", str(path))

    monkeypatch.setattr(viz, "save_preview_png", disk_full)
    refused(
        capsys,
        frame,
        "sample",
        "--depth",
        frame / "m.npy",
        *INTR,
        "-k",
        5,
        "--out",
        frame / "s.npy",
        "--preview",
        frame / "p.png",
        match="cannot write --preview",
    )


# ----------------------------------------------------------------------------- 9
def test_09_a_negative_seed_is_a_clean_error(frame, capsys):
    refused(
        capsys,
        frame,
        "sample",
        "--depth",
        frame / "m.npy",
        *INTR,
        "-k",
        5,
        "--seed=-1",
        "--out",
        frame / "s.npy",
        match="--seed: must be an integer from 0 to",
    )
    refused(capsys, frame, *EVALUATE, "--seed=-1", "--out", frame / "run", match="--seed")
    refused(capsys, frame, "demo", "--seed=-1", "--out", frame / "demo", match="--seed")
    with pytest.raises(ConfigError, match="seed must be an integer from 0"):
        gs.sample(np.load(frame / "m.npy"), 5, sampler="uniform", seed=-1)
    with pytest.raises(ConfigError, match="seed must be an integer from 0"):
        SyntheticDataset(frames=1, seed=-1)
    with pytest.raises(ConfigError, match="seed must be an integer from 0"):
        EvaluationConfig(dataset="hostile-planes", seeds=(0, -1))


# ----------------------------------------------------------------------------- 10
def _png_claiming(path: Path, width: int, height: int) -> None:
    """A small valid 16-bit PNG whose header is rewritten to claim width × height."""
    Image.fromarray(np.full((2, 2), 1000, np.uint16)).save(path)
    data = bytearray(path.read_bytes())
    data[16:24] = width.to_bytes(4, "big") + height.to_bytes(4, "big")
    data[29:33] = zlib.crc32(bytes(data[12:29])).to_bytes(4, "big")
    path.write_bytes(bytes(data))


def test_10_a_decompression_bomb_is_refused_naming_its_size(frame, capsys, monkeypatch):
    monkeypatch.setattr(Image, "MAX_IMAGE_PIXELS", Image.MAX_IMAGE_PIXELS)  # restored afterwards
    _png_claiming(frame / "bomb.png", 30000, 30000)
    line = refused(
        capsys,
        frame,
        "sample",
        "--depth",
        frame / "bomb.png",
        *INTR,
        "-k",
        5,
        "--out",
        frame / "s.npy",
        match="(900000000 pixels)",
    )
    assert "GEOSPARSE_MAX_PIXELS" in line
    refused(
        capsys,
        frame,
        "sample",
        "--depth",
        frame / "m.npy",
        "--rgb",
        frame / "bomb.png",
        *INTR,
        "-k",
        5,
        "--out",
        frame / "s.npy",
        match="900000000 pixels",
    )
    _png_claiming(frame / "large.png", 10000, 10000)  # above the limit, below twice the limit
    refused(
        capsys,
        frame,
        "sample",
        "--depth",
        frame / "large.png",
        *INTR,
        "-k",
        5,
        "--out",
        frame / "s.npy",
        match="it claims 10000x10000 = 100000000 pixels, more than the limit",
    )
    monkeypatch.setenv("GEOSPARSE_MAX_PIXELS", "3000")
    refused(
        capsys,
        frame,
        "sample",
        "--depth",
        frame / "d.png",
        *INTR,
        "-k",
        5,
        "--out",
        frame / "s.npy",
        match="64x48 = 3072 pixels, more than the limit of 3000",
    )
    refused(
        capsys,
        frame,
        "sample",
        "--depth",
        frame / "m.npy",
        *INTR,
        "-k",
        5,
        "--out",
        frame / "s.npy",
        match="64x48 = 3072 pixels",
    )
    monkeypatch.setenv("GEOSPARSE_MAX_PIXELS", "3072")
    assert gs.io.load_depth(frame / "d.png").shape == (H, W), "the documented way to allow larger frames"
    monkeypatch.setenv("GEOSPARSE_MAX_PIXELS", "many")
    with pytest.raises(ConfigError, match="GEOSPARSE_MAX_PIXELS"):
        gs.io.load_depth(frame / "d.png")


# ----------------------------------------------------------------------------- 11
def test_11_an_evaluation_where_every_unit_fails_still_reports(frame, capsys):
    # --k repeats (it adds a K), so the grid's K is replaced rather than given twice
    too_many = [100000 if a == "10" else a for a in EVALUATE]
    code, out, err = cli(capsys, *too_many, "--out", frame / "run")
    assert code == 1 and err.strip().splitlines() == [
        f"error: 2 units failed; see {frame / 'run'}/summary.md"
    ]
    md = (frame / "run" / "summary.md").read_text()
    assert "**Nothing succeeded**: all 2 units failed" in md and "NotEnoughPixelsError" in md
    run = json.loads((frame / "run" / "run.json").read_text())
    assert run["units"] == {"in_grid": 2, "run_now": 2, "failed": 2}
    assert not (frame / "run" / "figures").exists()
    assert "(no figures)" in out
    code, _, err = cli(
        capsys,
        *EVALUATE[:-2],
        "--no-progress",
        "--figures",
        1,
        "--dataset-option",
        "broken=true",
        "--out",
        frame / "broken",
    )
    assert code == 1 and "Nothing succeeded" in (frame / "broken" / "summary.md").read_text(), err


# ----------------------------------------------------------------------------- 12
def _rgbd_folder(root: Path) -> Path:
    frame_dir = root / "frames" / "a"
    frame_dir.mkdir(parents=True)
    Image.fromarray(np.full((H, W), 2000, np.uint16)).save(frame_dir / "depth.png")
    Image.fromarray(np.zeros((H, W, 3), np.uint8)).save(frame_dir / "color.png")
    return root / "frames"


@pytest.mark.parametrize(
    "camera, message",
    [
        ({"depth_scale": "abc", "intrinsics": 5}, "depth_scale must be a positive number"),
        ({"depth_scale": True}, "depth_scale must be a positive number"),
        ({"depth_scale": -5}, "depth_scale must be a positive number"),
        ({"depth_scale": 1000, "intrinsics": 5}, "intrinsics must be a preset name"),
        ({"intrinsics": {"fx": 1}}, "intrinsics must be a preset name"),
        ({"intrinsics": ["a", 1, 2, 3]}, "intrinsics list must be"),
        ({"intrinsics": [[1, 2], [3]]}, "intrinsics list must be"),
    ],
)
def test_12_camera_json_with_wrong_types(tmp_path, capsys, camera, message):
    root = _rgbd_folder(tmp_path)
    (root / "camera.json").write_text(json.dumps(camera))
    refused(
        capsys,
        tmp_path,
        *EVALUATE[:2],
        "rgbd-folder",
        "--path",
        root,
        "--out",
        tmp_path / "run",
        match=message,
    )
    (root / "camera.json").unlink()
    (root / "a" / "camera.json").write_text(json.dumps(camera))  # a frame's own file: read on load
    with pytest.raises(GeosparseError, match=message):
        open_dataset("rgbd-folder", path=root)[0]


# ----------------------------------------------------------------------------- 13, 14
@pytest.fixture
def finished_run(frame, capsys):
    code, _, err = cli(capsys, *EVALUATE, "--out", frame / "run")
    assert code == 0, err
    return frame / "run"


@pytest.mark.parametrize(
    "garbage", ["not json {", "[1, 2]", '{"dataset": "hostile-planes", "dataset_options": 3}']
)
def test_13_a_garbage_config_json_is_a_clean_error(finished_run, capsys, garbage):
    (finished_run / "config.json").write_text(garbage)
    refused(capsys, finished_run, *EVALUATE, "--out", finished_run, match="config.json")


@pytest.mark.parametrize(
    "line, problem",
    [
        ("{}", "no 'frame' field"),
        ("null", "a JSON null, not an object"),
        ("[1, 2, 3]", "a JSON array, not an object"),
        ('"text"', "a JSON string, not an object"),
        (
            '{"frame": "p0", "k": "abc", "sampler": "uniform", "seed": 0, '
            '"backend": "nearest", "status": "ok"}',
            "'k' is 'abc', not an integer",
        ),
        (
            '{"frame": "p0", "k": true, "sampler": "uniform", "seed": 0, '
            '"backend": "nearest", "status": "ok"}',
            "'k' is True, not an integer",
        ),
        (
            '{"frame": "p0", "k": 10, "sampler": "uniform", "seed": 0, "backend": "nearest", "status": "ok", '
            '"mae": "abc"}',
            "'mae' is 'abc', not a number",
        ),
    ],
)
def test_14_a_malformed_record_names_its_line(finished_run, capsys, line, problem):
    with open(finished_run / RESULTS_FILE, "a") as fh:
        fh.write(line + "\n")
    n = len((finished_run / RESULTS_FILE).read_text().splitlines())
    refused(
        capsys,
        finished_run,
        *EVALUATE,
        "--out",
        finished_run,
        match=f"{RESULTS_FILE} line {n} is not a results record ({problem}); remove that line",
    )


# ----------------------------------------------------------------------------- 15
@pytest.mark.parametrize("as_import_error", [False, True])
def test_15_ctrl_c_while_the_package_loads(capsys, monkeypatch, as_import_error):
    import geosparse_launcher

    class SignalDuringImport:
        """Ctrl-C while geosparse.cli loads; NumPy's C code turns it into an ImportError."""

        def find_spec(self, name, path=None, target=None):
            if name != "geosparse.cli":
                return None
            try:
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(5)  # the handler raises in here
            except KeyboardInterrupt as exc:
                if as_import_error:
                    raise ImportError('PyCapsule_Import could not import module "datetime"') from exc
                raise
            raise AssertionError("no interrupt arrived")

    for name in [m for m in sys.modules if m == "geosparse.cli" or m.startswith("geosparse.cli.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setattr(sys, "meta_path", [SignalDuringImport(), *sys.meta_path])
    handler = signal.getsignal(signal.SIGINT)
    try:
        assert geosparse_launcher.main() == 130
    finally:
        signal.signal(signal.SIGINT, handler)
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: interrupted")


def test_15_ctrl_c_while_the_commands_load(capsys, monkeypatch):
    import geosparse.cli as cli_module

    def interrupted(argv=None):
        raise KeyboardInterrupt

    monkeypatch.setattr(cli_module, "build_parser", interrupted)
    assert cli_module.main(["demo"]) == 130
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: interrupted")


def test_15_ctrl_c_in_the_first_second_of_the_real_command(tmp_path):
    script = (
        "import sys, geosparse_launcher; print('started', flush=True); sys.exit(geosparse_launcher.main())"
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", script, "demo", "--out", str(tmp_path / "demo"), "--no-progress"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout.readline() == "started\n"
    time.sleep(0.05)  # into the call of main(); importing geosparse takes far longer
    proc.send_signal(signal.SIGINT)  # while it imports NumPy, SciPy, numba (or, on a fast machine, later)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: interrupted"), err


# ----------------------------------------------------------------------------- 16
def test_16_a_failed_evaluation_leaves_no_folder_and_no_lock(frame, capsys):
    (frame / "EMPTY").mkdir()
    refused(
        capsys,
        frame,
        *EVALUATE[:2],
        "rgbd-folder",
        "--path",
        frame / "EMPTY",
        "--out",
        frame / "r",
        match="no frames found",
    )
    refused(
        capsys,
        frame,
        "demo",
        "--size",
        "0x0",
        "--out",
        frame / "d",
        match="width must be an integer from 1 to",
    )
    refused(
        capsys,
        frame,
        *EVALUATE,
        "--dataset-option",
        "colour=red",
        "--out",
        frame / "r",
        match="unknown option colour for dataset 'hostile-planes'; options are frames, seed, protocol,",
    )


def test_16_a_stale_lock_is_harmless_and_a_held_one_refuses(frame, capsys):
    import fcntl

    out = frame / "run"
    out.mkdir()
    (out / LOCK_FILE).write_text("")  # left by a killed run: an fcntl lock died with its process
    code, _, err = cli(capsys, *EVALUATE, "--out", out)
    assert code == 0, err
    assert not (out / LOCK_FILE).exists(), "the lock file is removed after the run"
    with open(out / LOCK_FILE, "a") as held:
        fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)  # another evaluation is running
        refused(capsys, frame, *EVALUATE, "--out", out, match="another evaluation is writing")


def test_16_a_lock_file_replaced_while_waiting_is_taken_again(frame, monkeypatch):
    """Run B opens .lock just before run A removes it: B must not lock the removed file."""
    import geosparse.outputs as outputs_module

    out, calls = frame / "run", []
    real_flock = outputs_module.fcntl.flock

    def flock(fh, flags):
        calls.append(os.fstat(fh.fileno()).st_ino)
        if len(calls) == 1:  # A finishes now: removes the file; C creates a new one
            (out / LOCK_FILE).unlink()
            (out / LOCK_FILE).write_text("")
        return real_flock(fh, flags)

    monkeypatch.setattr(outputs_module.fcntl, "flock", flock)
    run_evaluation(
        EvaluationConfig(
            dataset="hostile-planes",
            ks=(10,),
            samplers=("uniform",),
            backends=("nearest",),
            seeds=(0,),
            plots=False,
            progress=False,
        ),
        out,
    )
    assert len(calls) == 2 and calls[0] != calls[1], "the lock was taken again on the file the path names"


# ----------------------------------------------------------------------------- 17
def test_17_resume_compares_resolved_settings_not_spellings(frame, capsys):
    out = frame / "run"
    assert cli(capsys, *EVALUATE, "--out", out)[0] == 0
    records = (out / RESULTS_FILE).read_text()
    for spelled_out in (
        ["--protocol", "full"],
        ["--seed", 0],
        ["--dataset-option", "width=48"],
        ["--frames", 2],
        ["--dataset-option", "broken=false"],
    ):
        code, _, err = cli(capsys, *EVALUATE, *spelled_out, "--out", out)
        assert code == 0, (spelled_out, err)
        assert (out / RESULTS_FILE).read_text() == records, "nothing was run again"
    refused(
        capsys,
        frame,
        *EVALUATE,
        "--dataset-option",
        "width=40",
        "--out",
        out,
        match="dataset_options.width: was 48, now 40",
    )


# ----------------------------------------------------------------------------- 18
def test_18_messages_name_the_flags_of_the_command(frame, capsys):
    common = [*INTR, "--out", frame / "s.npy"]
    refused(
        capsys,
        frame,
        "sample",
        "--depth",
        frame / "m.npy",
        "-k",
        10**5,
        *common,
        match="lower k, or pass --allow-fewer to take all of them",
    )
    nan = np.load(frame / "m.npy")
    nan[0, 0] = np.nan
    np.save(frame / "nan.npy", nan)
    refused(
        capsys,
        frame,
        "sample",
        "--depth",
        frame / "nan.npy",
        "-k",
        5,
        *common,
        match="pass --nonfinite-as-invalid to treat them as missing",
    )
    sparse = np.load(frame / "sparse.npy")
    sparse[1, 1] = np.nan
    np.save(frame / "nan-sparse.npy", sparse)
    refused(
        capsys,
        frame,
        "complete",
        "--rgb",
        frame / "rgb.png",
        "--sparse",
        frame / "nan-sparse.npy",
        "--backend",
        "nearest",
        "--out",
        frame / "c.npy",
        match="pass --nonfinite-as-invalid",
    )
    code, _, err = cli(
        capsys,
        "complete",
        "--rgb",
        frame / "rgb.png",
        "--sparse",
        frame / "nan-sparse.npy",
        "--nonfinite-as-invalid",
        "--backend",
        "nearest",
        "--out",
        frame / "c.npy",
    )
    assert code == 0, err
    refused(
        capsys,
        frame,
        "sample",
        "--depth",
        frame / "m.npy",
        "--intrinsics",
        "nyu",
        "-k",
        5,
        "--out",
        frame / "s.npy",
        match="give --intrinsics of a 64x48 camera, or fx,fy,cx,cy without a size",
    )
    with pytest.raises(NotEnoughPixelsError, match="pass allow_fewer=True"):  # the library keeps its terms
        gs.sample(np.load(frame / "m.npy"), 10**5, sampler="uniform")


def test_18_an_unknown_sampler_option_is_named_with_the_options_there_are(frame, capsys):
    common = ["--depth", frame / "m.npy", *INTR, "-k", 5, "--out", frame / "s.npy"]
    options = "options are weight, min_distance, beta, window, radius, min_points, curvature"
    for spec in ("poisson-disk:foo=1", "poisson-disk:weight=uniform,foo=1"):
        line = refused(
            capsys,
            frame,
            "sample",
            *common,
            "--sampler",
            spec,
            match=f"unknown option foo for sampler 'poisson-disk'; {options}",
        )
        assert "weight=geometry" not in line, line


def test_18_a_depth_that_is_no_file_is_named_precisely(frame, capsys):
    common = [*INTR, "-k", 5, "--out", frame / "s.npy"]
    refused(capsys, frame, "sample", "--depth", frame / "missing.png", *common, match="does not exist")
    refused(capsys, frame, "sample", "--depth", frame, *common, match="is a folder; give the file itself")
    refused(capsys, frame, "sample", "--depth", os.devnull, *common, match="is not a regular file")
    (frame / "dangling.png").symlink_to(frame / "gone.png")
    refused(
        capsys,
        frame,
        "sample",
        "--depth",
        frame / "dangling.png",
        *common,
        match="symbolic link to a missing",
    )
    refused(capsys, frame, "sample", "--depth", frame / "m.npy", "--rgb", frame, *common, match="is a folder")


# ----------------------------------------------------------------------------- 18: options up front
@pytest.mark.parametrize(
    "flag, spec, message",
    [
        (
            "--samplers",
            "poisson-disk:foo=1",
            "unknown option foo for sampler 'poisson-disk'; options are weight,",
        ),
        ("--samplers", "uniform,geometry:beta=-1", "option beta of sampler 'geometry' must be"),
        ("--samplers", "nonsense", "unknown sampler 'nonsense'; choose one of"),
        ("--backend", "nearest:foo=1", "unknown option foo for backend 'nearest'; it takes no options"),
        ("--backend", "colorization:solver=magic", "option solver of backend 'colorization' must be one of"),
        ("--backend", "marigold-dc:steps=0", "option steps of backend 'marigold-dc' must be"),
    ],
)
def test_18_evaluate_checks_every_spec_and_its_options_before_any_unit(
    frame, capsys, monkeypatch, flag, spec, message
):
    import geosparse.evaluation.runner as runner

    def no_frame(*args):
        raise AssertionError("a frame was loaded before the specs were checked")

    monkeypatch.setattr(runner, "prepare_frame", no_frame)
    argv = [a for a in EVALUATE]
    argv[argv.index(flag) + 1] = spec
    refused(capsys, frame, *argv, "--out", frame / "run", match=message)


def test_18_the_specs_are_checked_before_ray_starts(frame, capsys):
    ray = pytest.importorskip("ray", reason="Ray is not installed (pip install 'geosparse[ray]')")
    argv = [a for a in EVALUATE]
    argv[argv.index("--samplers") + 1] = "poisson-disk:foo=1"
    refused(
        capsys,
        frame,
        *argv,
        "--executor",
        "ray",
        "--workers",
        1,
        "--out",
        frame / "run",
        match="unknown option foo for sampler 'poisson-disk'",
    )
    assert not ray.is_initialized(), "Ray was started for a run that was refused"


def test_18_the_library_checks_the_specs_before_the_folder_is_made(tmp_path):
    config = EvaluationConfig(
        dataset="hostile-planes",
        ks=(10,),
        samplers=("poisson-disk:foo=1",),
        backends=("nearest",),
        seeds=(0,),
        plots=False,
        progress=False,
    )
    with pytest.raises(ConfigError, match="unknown option foo for sampler 'poisson-disk'"):
        run_evaluation(config, tmp_path / "run")
    assert not (tmp_path / "run").exists()
    from geosparse.completion import check_backend_spec
    from geosparse.samplers import check_sampler_spec

    assert check_sampler_spec("poisson-disk:weight=GEOMETRY,beta=2") == (
        "poisson-disk",
        {"weight": "geometry", "beta": 2.0},
    )
    assert check_backend_spec("colorization") == ("colorization", {})


# ----------------------------------------------------------------------------- sample-dataset
SAMPLE_DATASET = [
    "sample-dataset",
    "--dataset",
    "hostile-planes",
    "--sampler",
    "uniform",
    "--k",
    "10",
    "--no-progress",
]


def test_sample_dataset_refuses_an_output_folder_that_is_a_file(frame, capsys):
    (frame / "F").write_text("mine")
    refused(capsys, frame, *SAMPLE_DATASET, "--out", frame / "F", match="--out")
    refused(capsys, frame, *SAMPLE_DATASET, "--out", frame / "F", match="is a file, not a folder")
    refused(capsys, frame, *SAMPLE_DATASET, "--out", frame / "F" / "sparse", match="is a file, not a folder")


def test_sample_dataset_refuses_an_unwritable_folder(frame, unwritable, capsys):  # noqa: F811
    refused(capsys, frame, *SAMPLE_DATASET, "--out", unwritable / "sparse", match="does not accept new files")


def test_sample_dataset_never_writes_into_its_dataset(tmp_path, capsys):
    root = _rgbd_folder(tmp_path)
    argv = [
        "sample-dataset",
        "--dataset",
        "rgbd-folder",
        "--path",
        root,
        "--dataset-option",
        "intrinsics=60,60,31.5,23.5",
        "--sampler",
        "uniform",
        "--k",
        10,
        "--no-progress",
    ]
    refused(capsys, tmp_path, *argv, "--out", root, match=f"--out {root} is the input --path")
    (tmp_path / "link").symlink_to(root)
    refused(capsys, tmp_path, *argv, "--out", tmp_path / "link", match="is the input --path")
    code, _, err = cli(capsys, *argv, "--out", tmp_path / "sparse")
    assert code == 0, err
    assert (tmp_path / "sparse" / "a" / "k10_seed0.npz").is_file()
    assert not (tmp_path / "sparse" / ".lock").exists()


def test_sample_dataset_refuses_bad_specs_and_leaves_nothing(frame, capsys):
    refused(
        capsys,
        frame,
        *SAMPLE_DATASET[:4],
        "poisson-disk:foo=1",
        *SAMPLE_DATASET[5:],
        "--out",
        frame / "s",
        match="unknown option foo for sampler 'poisson-disk'",
    )
    (frame / "EMPTY").mkdir()
    refused(
        capsys,
        frame,
        "sample-dataset",
        "--dataset",
        "rgbd-folder",
        "--path",
        frame / "EMPTY",
        *SAMPLE_DATASET[3:],
        "--out",
        frame / "s",
        match="no frames found",
    )
    refused(capsys, frame, *SAMPLE_DATASET, "--seed=-1", "--out", frame / "s", match="--seed")


def test_sample_dataset_writes_each_file_whole_and_the_manifest_with_run_json(frame, capsys, monkeypatch):
    from geosparse.evaluation import sample_dataset as sd

    out = frame / "s"
    real = sd.npz_bytes
    calls = []

    def fail_on_second(arrays):
        calls.append(1)
        if len(calls) == 2:
            raise OSError(28, "No space left on device")
        return real(arrays)

    monkeypatch.setattr(sd, "npz_bytes", fail_on_second)
    code, _, err = cli(capsys, *SAMPLE_DATASET, "--out", out)
    assert code == 2 and err.startswith("error: ") and len(err.strip().splitlines()) == 1, err
    assert sorted(p.name for p in out.rglob("*.npz")) == ["k10_seed0.npz"], "the first file is kept whole"
    assert not list(out.rglob(".*.npz*")) and not (out / ".lock").exists(), "no temporary file, no lock"
    assert not (out / "manifest.json").exists() and not (out / "run.json").exists()
    monkeypatch.setattr(sd, "npz_bytes", real)
    code, out_text, err = cli(capsys, *SAMPLE_DATASET, "--out", out)
    assert code == 0, err
    assert "wrote 1 units now" in out_text, "the resumed run wrote only the missing file"

    manifest = (out / "manifest.json").read_bytes()
    (out / "manifest.json").unlink()
    real_write = sd.Path.write_text

    def fail_run_json(path, text, *args, **kwargs):
        if path.name.startswith(".run.json."):
            raise OSError(28, "No space left on device", str(path))
        return real_write(path, text, *args, **kwargs)

    monkeypatch.setattr(sd.Path, "write_text", fail_run_json)
    code, _, err = cli(capsys, *SAMPLE_DATASET, "--out", out)
    assert code == 2 and "run.json" in err, err
    assert not (out / "manifest.json").exists(), "manifest.json is written with run.json or not at all"
    monkeypatch.setattr(sd.Path, "write_text", real_write)
    assert cli(capsys, *SAMPLE_DATASET, "--out", out)[0] == 0
    assert (out / "manifest.json").read_bytes() == manifest


@pytest.mark.parametrize(
    "line, problem",
    [
        ("[1]", "a JSON array, not an object"),
        (
            '{"frame": "p0", "k": "x", "seed": 0, "sampler": "uniform", "status": "ok"}',
            "'k' is 'x', not an integer",
        ),
        ('{"frame": "p0", "k": 10, "seed": 0, "sampler": "uniform", "status": "ok"}', "no 'file' field"),
    ],
)
def test_sample_dataset_refuses_a_malformed_log_line(frame, capsys, line, problem):
    out = frame / "s"
    assert cli(capsys, *SAMPLE_DATASET, "--out", out)[0] == 0
    with open(out / "samples.jsonl", "a") as fh:
        fh.write(line + "\n")
    n = len((out / "samples.jsonl").read_text().splitlines())
    refused(
        capsys,
        frame,
        *SAMPLE_DATASET,
        "--out",
        out,
        match=f"samples.jsonl line {n} is not a sample entry ({problem})",
    )


def test_sample_dataset_resumes_on_resolved_settings(frame, capsys):
    out = frame / "s"
    assert cli(capsys, *SAMPLE_DATASET, "--out", out)[0] == 0
    log = (out / "samples.jsonl").read_text()
    for spelled_out in (["--protocol", "full"], ["--seed", 0], ["--dataset-option", "width=48"]):
        code, _, err = cli(capsys, *SAMPLE_DATASET, *spelled_out, "--out", out)
        assert code == 0, (spelled_out, err)
        assert (out / "samples.jsonl").read_text() == log, "nothing was drawn again"
    refused(
        capsys,
        frame,
        *SAMPLE_DATASET,
        "--dataset-option",
        "width=40",
        "--out",
        out,
        match="dataset_options.width: was 48, now 40",
    )
    (out / "config.json").write_text("not json")
    refused(capsys, frame, *SAMPLE_DATASET, "--out", out, match="config.json is not readable JSON")
