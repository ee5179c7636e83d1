"""The ``given`` sampler: a frame's own sparse points, in the library, evaluate, torch and the CLI."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

import geosparse as gs
from geosparse.cli import main
from geosparse.completion import interpolation
from geosparse.datasets import open_dataset
from geosparse.errors import ConfigError, InvalidDepthError, NotEnoughPixelsError, ShapeMismatchError

from .exact_laws import fit_p_value, successive_draw_law

H, W = 18, 24


def tiny_given():
    """A 3×4 dense map (one hole) and 5 given points with values of their own, one of them on
    the hole: the dense map's validity must not matter, nor its values."""
    depth = np.full((3, 4), 2.0, np.float32)
    depth[2, 3] = 0
    given = np.zeros((3, 4), np.float32)
    for value, (r, c) in enumerate([(0, 1), (0, 3), (1, 0), (2, 2), (2, 3)], start=1):
        given[r, c] = value
    return depth, given


def test_k_equal_to_the_count_gives_exactly_the_given_points_and_their_values():
    depth, given = tiny_given()
    s = gs.sample(depth, 5, sampler="given", given=given, seed=0)
    assert s.k == 5 and s.sampler == "given" and s.weights is None
    np.testing.assert_array_equal(s.depth, given)  # the measurements, not the dense map's 2.0
    np.testing.assert_array_equal(s.mask, given > 0)
    np.testing.assert_array_equal(s.values, given[s.rows, s.cols])


def test_sub_sampling_draws_every_ordered_pair_equally_often():
    depth, given = tiny_given()
    rng = np.random.default_rng(7)
    draws = []
    for _ in range(12000):
        s = gs.sample(depth, 2, sampler="given", given=given, rng=rng)
        np.testing.assert_array_equal(s.values, given[s.rows, s.cols])
        draws.append(tuple(s.rows * 4 + s.cols))
    # the law of two successive uniform draws among the 5 points: each of the 20 ordered pairs 1/20
    assert fit_p_value(draws, successive_draw_law(given > 0, 2)) > 1e-3


def test_same_seed_same_points_and_other_samplers_ignore_the_given_map():
    depth = np.random.default_rng(0).uniform(1, 3, (H, W)).astype(np.float32)
    given = np.where(np.random.default_rng(1).random((H, W)) < 0.2, 5.0, 0.0).astype(np.float32)
    a = gs.sample(depth, 30, sampler="given", given=given, seed=4)
    b = gs.sample(depth, 30, sampler="given", given=given, seed=4)
    np.testing.assert_array_equal(a.rows, b.rows)
    np.testing.assert_array_equal(a.cols, b.cols)
    with_map = gs.sample(depth, 30, sampler="uniform", given=given, seed=4)
    without = gs.sample(depth, 30, sampler="uniform", seed=4)
    np.testing.assert_array_equal(with_map.depth, without.depth)
    np.testing.assert_array_equal(with_map.values, depth[with_map.rows, with_map.cols])


def test_all_takes_every_point_whatever_k():
    depth, given = tiny_given()
    for k in (1, 5, 1000):
        s = gs.sample(depth, k, sampler="given:all=true", given=given, seed=0)
        np.testing.assert_array_equal(s.depth, given)
        assert list(s.rows * 4 + s.cols) == list(np.flatnonzero(given))  # raster order


def test_errors():
    depth, given = tiny_given()
    with pytest.raises(ConfigError, match="sparse/NAME.npy"):
        gs.sample(depth, 5, sampler="given", seed=0)
    for spec in ("given", "given:all=true"):
        for allow_fewer in (False, True):
            with pytest.raises(NotEnoughPixelsError, match="no point"):
                gs.sample(depth, 5, sampler=spec, given=np.zeros_like(given), allow_fewer=allow_fewer)
    with pytest.raises(ShapeMismatchError, match="given sparse depth is 4x3 but the depth is 3x4"):
        gs.sample(np.ones((4, 3), np.float32), 5, sampler="given", given=given)
    with pytest.raises(NotEnoughPixelsError, match="k=6 of the given points but the frame has 5"):
        gs.sample(depth, 6, sampler="given", given=given, seed=0)
    s = gs.sample(depth, 6, sampler="given", given=given, seed=0, allow_fewer=True)
    np.testing.assert_array_equal(s.depth, given)
    with pytest.raises(InvalidDepthError, match="negative"):
        gs.sample(depth, 2, sampler="given", given=-given)
    nan = given.copy()
    nan[1, 1] = np.nan
    with pytest.raises(InvalidDepthError, match="NaN"):
        gs.sample(depth, 2, sampler="given", given=nan)
    s = gs.sample(depth, 5, sampler="given", given=nan, allow_nonfinite=True, seed=0)
    np.testing.assert_array_equal(s.depth, given)
    with pytest.raises(ConfigError, match="unknown option k for sampler 'given'"):
        gs.sample(depth, 5, sampler="given:k=3", given=given)


# ----------------------------------------------------------------------------- a Marigold-DC folder
def frame_arrays(index: int, n_points: int):
    """GT (a slanted plane with a hole), RGB and a sparse map of ``n_points`` points whose values
    are the GT's ×1.1, one of them on the GT's hole."""
    rows, cols = np.mgrid[0:H, 0:W]
    gt = (1.5 + 0.3 * index + 0.02 * rows + 0.01 * cols).astype(np.float32)
    gt[0, 0] = 0
    rng = np.random.default_rng(index)
    flat = np.concatenate([[0], rng.choice(np.arange(1, H * W), n_points - 1, replace=False)])
    sparse = np.zeros(H * W, np.float32)
    sparse[flat] = gt.ravel()[flat] * np.float32(1.1)
    sparse[0] = 2.0
    rgb = np.stack([rows * 9, cols * 9, np.full_like(rows, 50 * index)], -1).astype(np.uint8)
    return gt, rgb, sparse.reshape(H, W)


def write_marigold_folder(root: Path, points: dict[str, int | None]) -> dict[str, np.ndarray]:
    """Marigold-DC's layout: rgb/NAME.png, gt/NAME.npy, sparse/NAME.npy, intrinsics/NAME.txt;
    ``points`` maps a name to its number of sparse points (None: no sparse file)."""
    for sub in ("rgb", "gt", "sparse", "intrinsics"):
        (root / sub).mkdir(parents=True)
    sparse_maps = {}
    for index, (name, n_points) in enumerate(points.items()):
        gt, rgb, sparse = frame_arrays(index, n_points or 1)
        Image.fromarray(rgb).save(root / "rgb" / f"{name}.png")
        np.save(root / "gt" / f"{name}.npy", gt)
        np.savetxt(root / "intrinsics" / f"{name}.txt", [[20.0, 0, W / 2], [0, 20.0, H / 2], [0, 0, 1]])
        if n_points is not None:
            np.save(root / "sparse" / f"{name}.npy", sparse)
            sparse_maps[name] = sparse
    return sparse_maps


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


def evaluate(root: Path, out: Path, samplers: str, ks: str) -> int:
    return main(
        [
            "evaluate",
            "--dataset",
            "marigold-folder",
            "--path",
            str(root),
            "--samplers",
            samplers,
            "--k",
            ks,
            "--seeds",
            "0",
            "--backend",
            "nearest",
            "--no-progress",
            "--no-plots",
            "--out",
            str(out),
        ]
    )


def records(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]


def test_evaluate_completes_the_folders_own_points(tmp_path, completed, capsys):
    maps = write_marigold_folder(tmp_path / "data", {"0000": 12, "0001": 12})
    assert evaluate(tmp_path / "data", tmp_path / "out", "given", "12,5") == 0
    assert "given MAE" in capsys.readouterr().out
    by_unit = {(r["frame"], r["k"]): r for r in records(tmp_path / "out")}
    assert set(by_unit) == {("0000", 12), ("0001", 12), ("0000", 5), ("0001", 5)}
    assert all(r["status"] == "ok" for r in by_unit.values())
    # k = 12: the backend gets exactly the folder's sparse map, values included
    full = [s for s in completed if np.count_nonzero(s) == 12]
    assert len(full) == 2 and any(np.array_equal(s, maps["0000"]) for s in full)
    assert any(np.array_equal(s, maps["0001"]) for s in full)
    # k = 5: five of the frame's points, with their values
    for sparse in (s for s in completed if np.count_nonzero(s) == 5):
        owner = next(m for m in maps.values() if np.array_equal(sparse, np.where(sparse > 0, m, 0)))
        assert np.all(owner[sparse > 0] > 0)
    for frame_id, k in by_unit:
        assert by_unit[frame_id, k]["k_drawn"] == k
    # the given values are GT × 1.1 where the GT is valid: the input error says so
    r = by_unit["0001", 12]
    gt = np.load(tmp_path / "data" / "gt" / "0001.npy")
    on_gt = (maps["0001"] > 0) & (gt > 0)
    assert r["input_n"] == 11 == on_gt.sum()
    assert r["input_mae"] == pytest.approx(float(np.mean(np.abs(maps["0001"] - gt)[on_gt])), rel=1e-6)


def test_evaluate_records_frames_without_enough_points_as_failed(tmp_path, completed):
    write_marigold_folder(tmp_path / "data", {"0000": 12, "0001": None, "0002": 8})
    assert evaluate(tmp_path / "data", tmp_path / "out", "given", "10") == 1
    by_frame = {r["frame"]: r for r in records(tmp_path / "out")}
    assert by_frame["0000"]["status"] == "ok" and by_frame["0000"]["k_drawn"] == 10
    assert by_frame["0001"]["status"] == "failed" and "there are none here" in by_frame["0001"]["error"]
    assert by_frame["0002"]["status"] == "failed"
    assert "k=10 of the given points but the frame has 8" in by_frame["0002"]["error"]
    # given:all=true takes every point of each frame; K only labels the rows
    assert evaluate(tmp_path / "data", tmp_path / "all", "given:all=true", "500") == 1
    drawn = {r["frame"]: r.get("k_drawn") for r in records(tmp_path / "all")}
    assert drawn == {"0000": 12, "0001": None, "0002": 8}


def test_the_marigold_protocol_refuses_frames_with_their_own_points(tmp_path):
    write_marigold_folder(tmp_path, {"0000": 12})
    frames = open_dataset("marigold-folder", path=tmp_path, protocol="marigold-dc-nyu")
    with pytest.raises(ConfigError, match="protocol 'full'"):
        frames[0]


# ----------------------------------------------------------------------------- torch
def test_frame_dataset_and_transform_pass_the_frames_points_through(tmp_path):
    torch = pytest.importorskip("torch")
    gtorch = pytest.importorskip("geosparse.torch")
    maps = write_marigold_folder(tmp_path, {"0000": 12, "0001": 12})
    frames = open_dataset("marigold-folder", path=tmp_path)
    plain = gtorch.FrameDataset(frames)[1]
    assert plain["given"].shape == (1, H, W) and plain["given"].dtype == torch.float32
    np.testing.assert_array_equal(plain["given"][0].numpy(), maps["0001"])
    exact = gtorch.FrameDataset(frames, gtorch.SparseDepthTransform(12, sampler="given", with_mask=True))
    for index, name in enumerate(("0000", "0001")):
        item = exact[index]
        np.testing.assert_array_equal(item["sparse"][0].numpy(), maps[name])
        np.testing.assert_array_equal(item["mask"][0].numpy(), maps[name] > 0)
    batch = next(iter(torch.utils.data.DataLoader(exact, batch_size=2)))
    assert batch["sparse"].shape == batch["given"].shape == (2, 1, H, W)
    sub = gtorch.FrameDataset(frames, gtorch.SparseDepthTransform((3, 6), sampler="given", seed=5))
    for index, name in enumerate(("0000", "0001")):
        sparse = sub[index]["sparse"][0].numpy()
        assert 3 <= np.count_nonzero(sparse) <= 6
        np.testing.assert_array_equal(sparse, np.where(sparse > 0, maps[name], 0))
    # a numpy sample dict with an (H, W) given map
    frame = frames[0]
    item = {"index": 0, "depth": frame.depth, "intrinsics": frame.intrinsics, "given": maps["0000"]}
    out = gtorch.SparseDepthTransform(12, sampler="given")(item)
    np.testing.assert_array_equal(out["sparse"], maps["0000"])


def test_transform_without_the_frames_points_says_so():
    pytest.importorskip("torch")
    gtorch = pytest.importorskip("geosparse.torch")
    item = {"index": 0, "depth": np.ones((H, W), np.float32), "intrinsics": (20.0, 20.0, 12.0, 9.0)}
    with pytest.raises(ConfigError, match="frame.extra"):
        gtorch.SparseDepthTransform(5, sampler="given")(item)


# ----------------------------------------------------------------------------- command line
def test_cli_sample_given(tmp_path, capsys):
    depth, given = tiny_given()
    np.save(tmp_path / "depth.npy", depth)
    np.save(tmp_path / "given.npy", given)
    base = ["sample", "--depth", str(tmp_path / "depth.npy"), "--intrinsics", "4,4,2,1.5", "--seed", "0"]
    assert (
        main(
            [
                *base,
                "-k",
                "5",
                "--sampler",
                "given",
                "--given",
                str(tmp_path / "given.npy"),
                "--out",
                str(tmp_path / "out.npy"),
            ]
        )
        == 0
    )
    np.testing.assert_array_equal(np.load(tmp_path / "out.npy"), given)
    # a 16-bit PNG in millimetres
    Image.fromarray((given * 1000).astype(np.uint16)).save(tmp_path / "given.png")
    assert (
        main(
            [
                *base,
                "-k",
                "3",
                "--sampler",
                "given",
                "--given",
                str(tmp_path / "given.png"),
                "--out",
                str(tmp_path / "three.npy"),
            ]
        )
        == 0
    )
    three = np.load(tmp_path / "three.npy")
    assert np.count_nonzero(three) == 3
    np.testing.assert_array_equal(three, np.where(three > 0, given, 0))
    capsys.readouterr()
    assert (
        main(
            [
                *base,
                "-k",
                "5",
                "--sampler",
                "uniform",
                "--given",
                str(tmp_path / "given.npy"),
                "--out",
                str(tmp_path / "no1.npy"),
            ]
        )
        == 2
    )
    assert main([*base, "-k", "5", "--sampler", "given", "--out", str(tmp_path / "no2.npy")]) == 2
    errors = capsys.readouterr().err.splitlines()
    assert len(errors) == 2 and all(line.startswith("error: ") for line in errors)
    assert "--given is read by --sampler given only" in errors[0] and "--given FILE" in errors[1]
    assert not (tmp_path / "no1.npy").exists() and not (tmp_path / "no2.npy").exists()
