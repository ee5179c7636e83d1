"""The demo: both protocols end to end on tiny synthetic frames, resumable."""

from __future__ import annotations

import json

import pytest

from geosparse.cli import main
from geosparse.demo import DemoConfig, run_demo
from geosparse.errors import ConfigError

TINY = dict(
    frames=2,
    ks=(20, 40),
    width=64,
    height=48,
    figures=1,
    bootstrap_resamples=200,
    picture_size=(96, 72),
    progress=False,
)


@pytest.mark.slow
def test_demo_runs_both_protocols_and_resumes(tmp_path):
    result = run_demo(DemoConfig(**TINY), tmp_path)
    assert set(result.summaries) == {"gt", "sensor"} and result.n_failed == 0
    for protocol in ("gt", "sensor"):
        folder = tmp_path / protocol
        records = [json.loads(line) for line in (folder / "results.jsonl").read_text().splitlines()]
        assert len(records) == 2 * 2 * 2 * 2  # frames × K × samplers × backends, one seed
        assert all(r["status"] == "ok" for r in records)
        assert {r["backend"] for r in records} == {"learned", "colorization"}
        config = json.loads((folder / "config.json").read_text())
        assert config["dataset"] == "synthetic" and config["dataset_options"]["protocol"] == protocol
        assert list((folder / "figures").glob("qualitative_*.png"))
        assert list((folder / "figures").glob("error_vs_k_*.png"))
    sensor_records = (tmp_path / "sensor" / "results.jsonl").read_text()
    assert "input_mae" in sensor_records  # the sampled values differ from the truth
    assert "input_mae" not in (tmp_path / "gt" / "results.jsonl").read_text()
    summary = (tmp_path / "summary.md").read_text()
    assert "Protocol `gt`" in summary and "Protocol `sensor`" in summary
    assert "Error of the sampled input values" in summary and "scene.png" in summary
    assert (tmp_path / "scene.png").stat().st_size > 10_000
    before = (tmp_path / "sensor" / "results.jsonl").read_text()
    run_demo(DemoConfig(**TINY), tmp_path)  # resumes: nothing is recomputed
    assert (tmp_path / "sensor" / "results.jsonl").read_text() == before


@pytest.mark.slow
def test_demo_cli(tmp_path, capsys):
    code = main(
        [
            "demo",
            "--out",
            str(tmp_path),
            "--frames",
            "1",
            "--k",
            "15",
            "--size",
            "48x36",
            "--protocols",
            "sensor",
            "--figures",
            "0",
            "--no-progress",
        ]
    )
    out = capsys.readouterr().out
    assert code == 0
    assert "protocol sensor" in out and "error of the sampled input values" in out
    assert not (tmp_path / "gt").exists() and (tmp_path / "sensor" / "summary.md").exists()
    assert main(["demo", "--out", str(tmp_path), "--size", "48by36"]) == 2


def test_demo_rejects_unknown_protocol():
    with pytest.raises(ConfigError):
        DemoConfig(protocols=("lidar",))
