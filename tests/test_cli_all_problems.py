"""All problems at once: a command with several bad inputs names every one, one `error:` line
each, exits 2 and writes nothing, before any work."""

from __future__ import annotations

import pytest

from geosparse.cli import main


def _errors(capsys) -> list[str]:
    err = capsys.readouterr().err.strip().splitlines()
    assert all(line.startswith("error: ") for line in err), err
    return err


def test_evaluate_reports_every_bad_input_together(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(
        [
            "evaluate",
            "--dataset", "nyu",
            "--path", str(tmp_path / "missing.mat"),
            "--sampler", "geometry:betta=2",
            "--backend", "colorization:solver=nope",
            "--k", "0,5",
            "--out", str(out),
        ]
    )  # fmt: skip
    assert code == 2 and not out.exists()
    err = _errors(capsys)
    assert len(err) == 4, err
    assert any("missing.mat does not exist" in e for e in err)
    assert any("unknown option betta" in e for e in err)
    assert any("solver of backend 'colorization'" in e for e in err)
    assert any("--k must be comma-separated integers from 1" in e for e in err)


def test_sample_reports_missing_files_a_bad_spec_and_a_bad_output(tmp_path, capsys):
    rgb = tmp_path / "rgb.png"
    code = main(
        [
            "sample",
            "--depth", str(tmp_path / "none.png"),
            "--rgb", str(rgb),
            "--intrinsics", "nyu",
            "-k", "5",
            "--sampler", "geometry:bet=1",
            "--out", str(tmp_path / "out.txt"),
        ]
    )  # fmt: skip
    assert code == 2 and not (tmp_path / "out.txt").exists()
    err = _errors(capsys)
    assert len(err) == 4, err
    assert "none.png does not exist" in err[0] and "rgb.png does not exist" in err[1]


def test_one_problem_is_one_line(tmp_path, capsys):
    assert main(["sample-dataset", "--dataset", "nope", "--k", "5", "--out", str(tmp_path / "o")]) == 2
    err = _errors(capsys)
    assert len(err) == 1 and "unknown dataset 'nope'" in err[0]


def test_train_reports_its_problems_together(tmp_path, capsys):
    pytest.importorskip("torch")
    code = main(
        ["train", "--steps", "5", "--k", "5-20000", "--sampler", "nope", "--out", str(tmp_path / "t")]
    )
    assert code == 2 and not (tmp_path / "t").exists()
    err = _errors(capsys)
    assert len(err) == 2 and "unknown sampler 'nope'" in err[0] and "k up to 20000" in err[1], err
