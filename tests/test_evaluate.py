"""The evaluation runner: records, resumption, refusal of incompatible changes, report, CLI."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from geosparse import Intrinsics
from geosparse.cli import main
from geosparse.cli.evaluate import split_specs
from geosparse.completion import interpolation
from geosparse.datasets import Frame, register_dataset
from geosparse.errors import ConfigError, UnknownNameError
from geosparse.evaluation import EvaluationConfig, run_evaluation, unit_rng
from geosparse.evaluation.runner import RESULTS_FILE, ResultsStore

RGBD = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "rgbd"
H, W = 36, 48


class _TinyPlanes:
    """Three tilted planes; frame ``f1`` fails to load with ``broken=True``; ``offset`` biases depth."""

    def __init__(self, broken=False, offset=0.0):
        self.ids = ["f0", "f1", "f2"]
        self.broken, self.offset = broken, offset

    def __len__(self):
        return len(self.ids)

    def __getitem__(self, index):
        frame_id = self.ids[index]
        if self.broken and frame_id == "f1":
            raise OSError("simulated unreadable frame")
        rows, cols = np.mgrid[0:H, 0:W]
        gt = (1.5 + index * 0.3 + 0.01 * rows + (0.004 + 0.004 * index) * cols).astype(np.float32)
        rgb = np.stack([rows * 5, cols * 5, np.full_like(rows, 40 * index)], -1).astype(np.uint8)
        depth = gt + np.float32(self.offset) if self.offset else gt
        return Frame(frame_id, rgb, depth, gt, Intrinsics(40.0, 40.0, W / 2, H / 2))


register_dataset("tiny-planes")(_TinyPlanes)


def _config(**changes):
    base = dict(
        dataset="tiny-planes",
        ks=(10, 20),
        samplers=("uniform", "geometry"),
        backends=("nearest", "linear"),
        seeds=(0, 1),
        bootstrap_resamples=200,
        progress=False,
        plots=False,
    )
    return EvaluationConfig(**{**base, **changes})


def _lines(out: Path) -> list[str]:
    return (out / RESULTS_FILE).read_text().splitlines()


@pytest.mark.slow
def test_records_cover_the_grid_and_report_is_written(tmp_path):
    summary = run_evaluation(_config(figures=1, plots=True), tmp_path)
    records = [json.loads(line) for line in _lines(tmp_path)]
    assert len(records) == 3 * 2 * 2 * 2 * 2 and all(r["status"] == "ok" for r in records)
    assert {"mae", "rmse", "imae", "irmse", "absrel", "delta1", "coverage", "time_complete_s"} <= set(
        records[0]
    )
    assert "input_mae" not in records[0]  # depth is the GT here
    row = summary.row("linear", 20, "geometry")
    assert row["n_frames"] == 3 and row["n_records"] == 6
    # linear interpolation is exact on planes inside the samples' hull: far below nearest
    assert row["mean_mae"] < 0.5 * summary.row("nearest", 20, "geometry")["mean_mae"]
    for name in ("summary.csv", "summary.md", "run.json", "config.json"):
        assert (tmp_path / name).is_file()
    figures = sorted(p.name for p in (tmp_path / "figures").iterdir())
    assert "error_vs_k_linear.png" in figures and "qualitative_f0_nearest_k10.png" in figures
    md = (tmp_path / "summary.md").read_text()
    assert (
        "| K | uniform MAE (m) | uniform RMSE (m) | geometry MAE (m) | geometry RMSE (m) |" in md
        and "Wilcoxon" in md
    )
    run = json.loads((tmp_path / "run.json").read_text())
    assert run["units"]["in_grid"] == 48
    # every stage of every unit is timed; run.json sums them up per backend
    stages = ("normals", "sample", "complete", "measure")
    assert all(r[f"time_{stage}_s"] >= 0 for r in records for stage in stages)
    linear = [r for r in records if r["backend"] == "linear"]
    timing = run["seconds_per_unit"]["linear"]
    assert timing["units"] == len(linear) == 24
    for stage in stages:
        values = [r[f"time_{stage}_s"] for r in linear]
        assert timing[f"mean_{stage}_s"] == pytest.approx(np.mean(values), rel=1e-9)
        assert timing[f"median_{stage}_s"] == pytest.approx(np.median(values), rel=1e-9)
    assert run["mean_seconds_per_unit"]["linear"]["mean_complete_s"] == timing["mean_complete_s"]
    assert run["executor"]["name"] == "local" and run["executor"]["workers"] == 1  # 48 units: here


def test_resume_skips_finished_units(tmp_path):
    run_evaluation(_config(), tmp_path)
    before = _lines(tmp_path)
    summary = run_evaluation(_config(), tmp_path)
    assert _lines(tmp_path) == before
    assert json.loads((tmp_path / "run.json").read_text())["units"]["run_now"] == 0
    assert summary.n_failed == 0


def test_interrupted_run_resumes_to_the_same_summary(tmp_path, monkeypatch):
    run_evaluation(_config(), tmp_path / "whole")
    calls = {"n": 0}
    original = interpolation.LinearBackend.complete

    def interrupt_after_some(self, rgb, sparse, intrinsics=None):
        calls["n"] += 1
        if calls["n"] > 7:
            raise KeyboardInterrupt
        return original(self, rgb, sparse, intrinsics)

    monkeypatch.setattr(interpolation.LinearBackend, "complete", interrupt_after_some)
    with pytest.raises(KeyboardInterrupt):
        run_evaluation(_config(), tmp_path / "cut")
    done = len(_lines(tmp_path / "cut"))
    assert 0 < done < 48
    # a kill in the middle of a write leaves a partial line; it must not break the resume
    with open(tmp_path / "cut" / RESULTS_FILE, "a") as fh:
        fh.write('{"frame": "f0", "k"')
    monkeypatch.setattr(interpolation.LinearBackend, "complete", original)
    run_evaluation(_config(), tmp_path / "cut")
    assert len(_lines(tmp_path / "cut")) == 48
    for name in ("summary.csv", "summary.md"):
        assert (tmp_path / "cut" / name).read_text() == (tmp_path / "whole" / name).read_text()


def test_incompatible_changes_are_refused_and_grid_may_grow(tmp_path):
    run_evaluation(_config(ks=(10,), seeds=(0,)), tmp_path)
    with pytest.raises(ConfigError, match="sample_from"):
        run_evaluation(_config(ks=(10,), seeds=(0,), sample_from="gt"), tmp_path)
    with pytest.raises(ConfigError, match="dataset_options"):
        run_evaluation(_config(ks=(10,), seeds=(0,), dataset_options={"offset": 0.1}), tmp_path)
    n = len(_lines(tmp_path))
    run_evaluation(_config(ks=(10, 20), seeds=(0,)), tmp_path)  # more K: compatible, only new units run
    assert len(_lines(tmp_path)) == 2 * n


def test_failed_frames_are_recorded_and_the_run_goes_on(tmp_path):
    summary = run_evaluation(_config(dataset_options={"broken": True}, ks=(10,), seeds=(0,)), tmp_path)
    records = [json.loads(line) for line in _lines(tmp_path)]
    failed = [r for r in records if r["status"] == "failed"]
    assert len(failed) == 4 and {r["frame"] for r in failed} == {"f1"}
    assert "simulated unreadable frame" in failed[0]["error"]
    assert summary.n_failed == 4 and summary.row("linear", 10, "uniform")["n_frames"] == 2


def test_input_error_is_recorded_when_depth_is_not_gt(tmp_path):
    run_evaluation(_config(dataset_options={"offset": 0.05}, ks=(10,), seeds=(0,)), tmp_path)
    record = json.loads(_lines(tmp_path)[0])
    assert record["input_mae"] == pytest.approx(0.05, abs=1e-6)
    assert record["input_rmse"] == pytest.approx(0.05, abs=1e-6)


def test_unit_rng_is_a_function_of_its_parameters():
    draw = unit_rng(0, "f0", 100, "geometry:beta=2").random(4)
    np.testing.assert_array_equal(draw, unit_rng(0, "f0", 100, "geometry: beta=2").random(4))
    assert not np.array_equal(draw, unit_rng(0, "f0", 100, "geometry:beta=4").random(4))
    assert not np.array_equal(draw, unit_rng(1, "f0", 100, "geometry:beta=2").random(4))
    assert not np.array_equal(draw, unit_rng(0, "f1", 100, "geometry:beta=2").random(4))


def test_bad_configs_raise(tmp_path):
    with pytest.raises(ConfigError):
        _config(ks=())
    with pytest.raises(ConfigError):
        _config(seeds=(0, 0))
    out = tmp_path / "never-created"
    with pytest.raises(UnknownNameError):
        run_evaluation(_config(samplers=("uniform", "nonsense")), out)
    assert not out.exists(), "a run refused for its config must write nothing"


def test_results_store_drops_a_cut_line(tmp_path):
    path = tmp_path / RESULTS_FILE
    path.write_text('{"a": 1}\n{"b":')
    store = ResultsStore(path)
    store.append({"c": float("nan")})
    assert store.records() == [{"a": 1}, {"c": None}]


def test_split_specs():
    assert split_specs(["uniform,geometry:beta=4,window=7,geometry:beta=8"]) == [
        "uniform",
        "geometry:beta=4,window=7",
        "geometry:beta=8",
    ]
    assert split_specs(["linear;colorization:solver=bicgstab,tol=1e-4", "nearest"]) == [
        "linear",
        "colorization:solver=bicgstab,tol=1e-4",
        "nearest",
    ]


def test_cli_runs_and_exit_code_reports_failures(tmp_path, capsys):
    args = [
        "evaluate",
        "--dataset",
        "tiny-planes",
        "--k",
        "10",
        "--seeds",
        "0",
        "--backend",
        "nearest",
        "--samplers",
        "uniform,geometry:beta=4",
        "--no-progress",
        "--no-plots",
    ]
    assert main([*args, "--out", str(tmp_path / "ok")]) == 0
    assert "geometry:beta=4 MAE" in capsys.readouterr().out
    assert main([*args, "--dataset-option", "broken=true", "--out", str(tmp_path / "bad")]) == 1
    assert main([*args, "--frames", "f9", "--out", str(tmp_path / "missing")]) == 2


def test_real_frames_small_run(tmp_path):
    if not RGBD.is_dir():
        pytest.skip(f"real RGB-D frames not found at {RGBD}")
    summary = run_evaluation(
        EvaluationConfig(
            dataset="rgbd-folder",
            dataset_options={"path": str(RGBD), "protocol": "marigold-dc-nyu"},
            ks=(100,),
            seeds=(0,),
            backends=("linear",),
            bootstrap_resamples=200,
            progress=False,
        ),
        tmp_path,
    )
    assert summary.n_failed == 0
    for sampler in ("uniform", "geometry"):
        row = summary.row("linear", 100, sampler)
        assert row["n_frames"] == 3 and 0.01 < row["mean_mae"] < 1.0


def test_a_dataset_that_fails_to_open_leaves_no_settings_behind(tmp_path):
    with pytest.raises(ConfigError, match="typo"):
        run_evaluation(_config(dataset_options={"typo": 1}), tmp_path)
    run_evaluation(_config(ks=(10,), seeds=(0,)), tmp_path)
    assert len(_lines(tmp_path)) == 12


def test_exclude_sampled_and_registered_measures(tmp_path, monkeypatch):
    from geosparse.evaluation import runner

    monkeypatch.setitem(
        runner.MEASURES, "drawn_depth", lambda ctx: {"mean_drawn": float(ctx.sample.values.mean())}
    )
    run_evaluation(_config(ks=(10,), seeds=(0,), exclude_sampled=True), tmp_path)
    record = json.loads(_lines(tmp_path)[0])
    assert record["n_eval_pixels"] == H * W - 10
    assert 1.5 <= record["mean_drawn"] <= 3.0
    assert "mean_mean_drawn" in (tmp_path / "summary.csv").read_text()


def test_cli_synthetic_frames_and_seed(tmp_path, capsys):
    from geosparse.cli import main

    out = tmp_path / "run"
    code = main(
        [
            "evaluate",
            "--dataset",
            "synthetic",
            "--frames",
            "2",
            "--seed",
            "3",
            "--protocol",
            "sensor",
            "--dataset-option",
            "width=64",
            "--dataset-option",
            "height=48",
            "--k",
            "20",
            "--samplers",
            "uniform,geometry",
            "--backend",
            "nearest",
            "--seeds",
            "0",
            "--no-plots",
            "--no-progress",
            "--out",
            str(out),
        ]
    )
    assert code == 0, capsys.readouterr().err
    records = [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]
    assert {r["frame"] for r in records} == {"synthetic-3-0000", "synthetic-3-0001"}
    assert all("input_mae" in r for r in records)
