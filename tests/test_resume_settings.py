"""Resuming an output folder: reader defaults spelled out or left out are the same setting; an
option that only one of the two runs names is a change."""

from __future__ import annotations

import json

import numpy as np
import pytest

from geosparse import Intrinsics
from geosparse.datasets import Frame, register_dataset
from geosparse.errors import ConfigError
from geosparse.evaluation import EvaluationConfig, run_evaluation
from geosparse.evaluation.config import FIXED_SETTINGS
from geosparse.evaluation.resume import changed_settings, read_settings, resolved_dataset_options


@register_dataset("tiny-protocols")
def _tiny(protocol: str = "gt", width: int = 24, tilt: float = 0.01, camera: tuple = (20.0, 20.0)):
    """Two planes; ``protocol`` only changes the frame ids' suffix (enough for the runner)."""
    if protocol not in ("gt", "sensor"):
        raise ConfigError(f"protocol must be gt or sensor, got {protocol!r}")
    h = 18
    frames = []
    for index in range(2):
        rows, cols = np.mgrid[0:h, 0:width]
        gt = (1.5 + 0.3 * index + tilt * rows + 0.005 * cols).astype(np.float32)
        rgb = np.stack([rows * 9, cols * 9, np.full_like(rows, 90 * index)], -1).astype(np.uint8)
        frames.append(Frame(f"p{index}", rgb, gt, gt, Intrinsics(*camera, width / 2, h / 2)))
    return frames


def _settings(**options):
    return {
        "dataset": "tiny-protocols",
        "dataset_options": options,
        "sample_from": "depth",
        "exclude_sampled": False,
    }


def test_reader_defaults_resolve():
    assert resolved_dataset_options("tiny-protocols", {"tilt": 0.5}) == {
        "protocol": "gt",
        "width": 24,
        "tilt": 0.5,
    }
    # not a JSON scalar: not written out, so only a run that names it has it
    assert "camera" not in resolved_dataset_options("tiny-protocols", {})


@pytest.mark.parametrize(
    "stored, wanted",
    [
        ({}, {"protocol": "gt"}),
        ({"protocol": "gt"}, {}),
        ({"width": 24}, {"protocol": "gt", "tilt": 0.01}),
        ({"protocol": "gt", "width": 24, "tilt": 0.01}, {}),
    ],
)
def test_a_default_spelled_out_or_left_out_is_the_same_setting(stored, wanted):
    assert changed_settings(_settings(**stored), _settings(**wanted), FIXED_SETTINGS) == []


@pytest.mark.parametrize(
    "stored, wanted, change",
    [
        ({}, {"protocol": "sensor"}, "dataset_options.protocol: was 'gt', now 'sensor'"),
        ({"protocol": "sensor"}, {}, "dataset_options.protocol: was 'sensor', now 'gt'"),
        ({}, {"width": 32}, "dataset_options.width: was 24, now 32"),
        # options that only one run names (not written out: a default that is no JSON scalar, a
        # key the reader does not know)
        ({}, {"camera": [30.0, 30.0]}, "dataset_options.camera: was None, now [30.0, 30.0]"),
        ({"camera": [30.0, 30.0]}, {}, "dataset_options.camera: was [30.0, 30.0], now None"),
        ({}, {"shade": 2}, "dataset_options.shade: was None, now 2"),
        ({"shade": 2}, {}, "dataset_options.shade: was 2, now None"),
    ],
)
def test_a_changed_or_new_option_is_a_change(stored, wanted, change):
    assert changed_settings(_settings(**stored), _settings(**wanted), FIXED_SETTINGS) == [change]


def test_every_changed_setting_is_listed():
    stored = {**_settings(protocol="sensor", shade=1), "sample_from": "gt"}
    wanted = _settings(width=30, colour=3)
    assert changed_settings(stored, wanted, FIXED_SETTINGS) == [
        "dataset_options.colour: was None, now 3",
        "dataset_options.protocol: was 'sensor', now 'gt'",
        "dataset_options.shade: was 1, now None",
        "dataset_options.width: was 24, now 30",
        "sample_from: was 'gt', now 'depth'",
    ]
    other = {**_settings(), "dataset": "synthetic"}
    assert changed_settings(_settings(), other, ("dataset",)) == [
        "dataset: was 'tiny-protocols', now 'synthetic'"
    ]


def test_settings_of_an_unknown_reader_are_compared_as_given():
    stored = {"dataset": "no-such-reader", "dataset_options": {"a": 1}}
    assert changed_settings(stored, {**stored, "dataset_options": {"a": 1}}, FIXED_SETTINGS) == []
    assert changed_settings(stored, {**stored, "dataset_options": {"a": 1, "b": 2}}, FIXED_SETTINGS) == [
        "dataset_options.b: was None, now 2"
    ]


def _config(**options):
    return EvaluationConfig(
        dataset="tiny-protocols",
        dataset_options=options,
        ks=(8,),
        samplers=("uniform",),
        backends=("nearest",),
        seeds=(0,),
        bootstrap_resamples=50,
        progress=False,
        plots=False,
    )


def test_a_run_resumes_with_the_default_spelled_out_and_refuses_a_new_option(tmp_path):
    run_evaluation(_config(), tmp_path)
    records = (tmp_path / "results.jsonl").read_text()
    stored = read_settings(tmp_path / "config.json")
    assert stored["dataset_options"] == {}
    run_evaluation(_config(protocol="gt", width=24), tmp_path)  # the documented "--protocol gt"
    assert json.loads((tmp_path / "run.json").read_text())["units"]["run_now"] == 0
    assert (tmp_path / "results.jsonl").read_text() == records
    for options, named in (
        ({"protocol": "sensor"}, "dataset_options.protocol"),
        ({"camera": (30.0, 30.0)}, "dataset_options.camera"),  # an option only the new run has
    ):
        with pytest.raises(ConfigError, match=named):
            run_evaluation(_config(**options), tmp_path)
        assert (tmp_path / "results.jsonl").read_text() == records


def test_a_config_file_that_is_not_settings_is_refused(tmp_path):
    path = tmp_path / "config.json"
    for text in ("{not json", "[1, 2]", '{"dataset": "x", "dataset_options": [1]}'):
        path.write_text(text)
        with pytest.raises(ConfigError, match="config.json"):
            read_settings(path)
    path.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(ConfigError, match="not readable JSON"):
        read_settings(path)
    path.write_text('{"dataset": "x"}')
    assert read_settings(path) == {"dataset": "x"}


def test_cli_resume_with_the_default_protocol_spelled_out(tmp_path, capsys):
    from geosparse.cli import main

    out = tmp_path / "run"
    common = ["evaluate", "--dataset", "synthetic", "--frames", "1", "--dataset-option", "width=48"]
    rest = ["--k", "10", "--samplers", "uniform", "--backend", "nearest", "--seeds", "0"]
    rest += ["--no-plots", "--no-progress", "--out", str(out)]
    assert main([*common, "--dataset-option", "height=32", *rest]) == 0, capsys.readouterr().err
    records = (out / "results.jsonl").read_text()
    # the synthetic reader's default protocol is gt, its default seed 0
    again = [*common, "--protocol", "gt", "--seed", "0", "--dataset-option", "height=32", *rest]
    assert main(again) == 0, capsys.readouterr().err
    assert (out / "results.jsonl").read_text() == records
    capsys.readouterr()
    assert main([*common, "--protocol", "sensor", "--dataset-option", "height=32", *rest]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and "protocol" in err
    assert (out / "results.jsonl").read_text() == records


def test_settings_without_options_a_changed_reader_and_non_json_values():
    # a config.json without dataset_options (an older run) against one with them
    assert changed_settings({"dataset": "x"}, {"dataset": "x", "dataset_options": {}}, FIXED_SETTINGS) == [
        "dataset_options: was None, now {}"
    ]
    # the reader and its options changed together: both are listed
    stored = {"dataset": "tiny-protocols", "dataset_options": {"protocol": "sensor"}}
    wanted = {"dataset": "no-such-reader", "dataset_options": {}}
    assert changed_settings(stored, wanted, ("dataset", "dataset_options")) == [
        "dataset: was 'tiny-protocols', now 'no-such-reader'",
        "dataset_options.protocol: was 'sensor', now None",
        "dataset_options.tilt: was 0.01, now None",
        "dataset_options.width: was 24, now None",
    ]
    # values that JSON cannot hold are compared as config.json holds them: as text
    from pathlib import Path

    assert changed_settings(_settings(camera="a/b"), _settings(camera=Path("a/b")), FIXED_SETTINGS) == []


def test_a_reader_without_a_readable_signature_keeps_its_options_as_given(monkeypatch):
    import inspect

    from geosparse.evaluation import resume

    with pytest.raises((TypeError, ValueError)):
        inspect.signature(dict)  # a builtin: no signature that inspect can read
    monkeypatch.setattr(resume, "dataset_factory", lambda name: dict)
    assert resolved_dataset_options("any", {"a": 1}) == {"a": 1}
