"""Resume checks what is on disk: files against their recorded sha256, records against their
duplicates, and output folders against the command that owns them."""

from __future__ import annotations

import json

import pytest

from geosparse.errors import ConfigError, OutputPathError
from geosparse.outputs import OWNER_FILE, OutputSet, folder_owner

from .test_hostile_inputs import EVALUATE, cli, frame, refused  # noqa: F401  (a fixture)

SAMPLE = [
    "sample-dataset",
    "--dataset",
    "hostile-planes",
    "--sampler",
    "uniform",
    "--k",
    "10",
    "--seeds",
    "0",
    "--no-progress",
]


def test_sample_dataset_redraws_a_file_changed_on_disk_and_says_how_many(frame, capsys):  # noqa: F811
    out = frame / "samples"
    assert cli(capsys, *SAMPLE, "--out", out)[0] == 0
    entries = [json.loads(line) for line in (out / "samples.jsonl").read_text().splitlines()]
    target = out / entries[0]["file"]
    good = target.read_bytes()
    damaged = bytearray(good)
    damaged[40:44] = b"\xff\xff\xff\xff"  # same size, other bytes
    target.write_bytes(bytes(damaged))
    code, printed, _ = cli(capsys, *SAMPLE, "--out", out)
    assert code == 0
    assert "note: 1 files logged in" in printed and "wrote 1 units now" in printed, printed
    assert target.read_bytes() == good  # the unit's draw is a function of its parameters
    manifest = json.loads((out / "manifest.json").read_text())
    assert [f["sha256"] for f in manifest["files"]] == [e["sha256"] for e in entries]
    assert json.loads((out / "run.json").read_text())["units"]["redone_missing_or_changed"] == 1
    code, printed, _ = cli(capsys, *SAMPLE, "--out", out)
    assert code == 0 and "wrote 0 units now" in printed and "note:" not in printed


def test_sample_dataset_redraws_a_missing_file(frame, capsys):  # noqa: F811
    out = frame / "samples"
    cli(capsys, *SAMPLE, "--out", out)
    entry = json.loads((out / "samples.jsonl").read_text().splitlines()[1])
    (out / entry["file"]).unlink()
    code, printed, _ = cli(capsys, *SAMPLE, "--out", out)
    assert code == 0 and "note: 1 files" in printed and (out / entry["file"]).is_file()


def _finished(frame, capsys):  # noqa: F811
    out = frame / "run"
    assert cli(capsys, *EVALUATE, "--out", out)[0] == 0
    return out, (out / "results.jsonl").read_text().splitlines()


def test_two_different_records_of_one_unit_are_an_error_naming_it(frame, capsys):  # noqa: F811
    out, lines = _finished(frame, capsys)
    changed = json.loads(lines[0])
    changed["mae"] = 999.0
    (out / "results.jsonl").write_text("\n".join([*lines, json.dumps(changed)]) + "\n")
    line = refused(
        capsys,
        frame,
        *EVALUATE,
        "--out",
        out,
        match=f"two different successful records of frame {changed['frame']!r} K=10 'uniform'",
    )
    assert "differ in mae" in line


def test_an_exact_repeat_of_a_record_is_dropped_with_a_warning(frame, capsys):  # noqa: F811
    out, lines = _finished(frame, capsys)
    before = (out / "summary.csv").read_text()
    (out / "results.jsonl").write_text("\n".join([*lines, lines[0]]) + "\n")
    code, _, err = cli(capsys, *EVALUATE, "--out", out)
    assert code == 0
    assert "warning:" in err and "1 exact repeats of successful records" in err, err
    assert (out / "summary.csv").read_text() == before  # each unit counted once


def test_library_duplicates_are_judged_by_the_same_rule():
    from geosparse.evaluation.runner import unique_records

    ok = {"frame": "a", "k": 1, "sampler": "u", "seed": 0, "backend": "b", "status": "ok", "mae": 1.0}
    failed = {**ok, "status": "failed", "error": "x"}
    assert unique_records([failed, ok, failed], "r", quiet=True) == [failed, ok, failed]
    with pytest.warns(UserWarning, match="1 exact repeats"):
        assert unique_records([ok, dict(ok)], "r") == [ok]
    with pytest.raises(ConfigError, match="differ in mae"):
        unique_records([ok, {**ok, "mae": 2.0}], "r")


@pytest.mark.parametrize(
    "owner, first",
    [
        ("evaluate", "results.jsonl"),
        ("sample-dataset", "samples.jsonl"),
        ("train", "last.safetensors"),
    ],
)
def test_a_folder_of_another_command_is_refused_in_one_line(frame, capsys, owner, first):  # noqa: F811
    out = frame / "theirs"
    out.mkdir()
    (out / first).write_text("")
    (out / "run.json").write_text('{"theirs": true}\n')
    for command in (
        [*EVALUATE, "--out", out],
        [*SAMPLE, "--out", out],
        ["train", "--steps", "1", "--size", "32x32", "--out", out],
    ):
        if command[0] == owner:
            continue
        refused(
            capsys, frame, *command, match=f"is the output folder of 'geosparse {owner}' (it holds {first})"
        )
    assert (out / "run.json").read_text() == '{"theirs": true}\n'


def test_every_folder_records_its_owner_and_other_commands_refuse_it(frame, capsys):  # noqa: F811
    evaluation, _ = _finished(frame, capsys)
    assert json.loads((evaluation / OWNER_FILE).read_text()) == {"owner": "evaluate"}
    assert folder_owner(evaluation) == ("evaluate", OWNER_FILE)
    (evaluation / "results.jsonl").unlink()  # the record of ownership is enough
    refused(capsys, frame, *SAMPLE, "--out", evaluation, match="output folder of 'geosparse evaluate'")
    samples = frame / "samples"
    assert cli(capsys, *SAMPLE, "--out", samples)[0] == 0
    assert folder_owner(samples) == ("sample-dataset", OWNER_FILE)
    refused(capsys, frame, *EVALUATE, "--out", samples, match="output folder of 'geosparse sample-dataset'")
    assert cli(capsys, *EVALUATE, "--out", evaluation)[0] == 0  # its own command resumes it


def test_a_failed_run_claims_no_folder(frame, capsys):  # noqa: F811
    empty = frame / "empty"
    empty.mkdir()
    code, _, err = cli(capsys, *EVALUATE, "--dataset-option", "bogus=1", "--out", empty)
    assert code == 2 and "bogus" in err and list(empty.iterdir()) == []


def test_an_unreadable_owner_record_is_an_error(tmp_path):
    (tmp_path / OWNER_FILE).write_text("{not json")
    outputs = OutputSet()
    outputs.folder(tmp_path, "--out", owner="evaluate")
    with pytest.raises(OutputPathError, match="does not name the command"):
        outputs.check()


def test_the_demo_owns_its_folder_and_evaluate_owns_its_protocol_folders(tmp_path):
    outputs = OutputSet()
    folder = outputs.folder(tmp_path / "demo", "--out", owner="demo")
    outputs.check()
    with outputs.commit() as staged:
        (staged[folder] / "x").write_text("")
    assert folder_owner(tmp_path / "demo") == ("demo", OWNER_FILE)


def test_a_spec_that_spells_out_a_default_resumes_as_the_plain_name(frame, capsys):  # noqa: F811
    out = frame / "samples"
    argv = [a if a != "uniform" else "geometry" for a in SAMPLE]
    assert cli(capsys, *argv, "--out", out)[0] == 0
    spelled = [a if a != "geometry" else "geometry:beta=1,window=5" for a in argv]
    code, printed, err = cli(capsys, *spelled, "--out", out)
    assert code == 0 and "wrote 0 units now" in printed, err
    other = [a if a != "geometry" else "geometry:beta=2" for a in argv]
    refused(capsys, frame, *other, "--out", out, match="sampler: was 'geometry', now 'geometry:beta=2'")


def test_resolved_specs_drop_exactly_the_defaults():
    from geosparse.samplers import resolved_sampler_spec

    assert resolved_sampler_spec("geometry: window=5, beta=1.0") == "geometry"
    assert resolved_sampler_spec("geometry:beta=4,window=7") == "geometry:beta=4,window=7"
    assert resolved_sampler_spec("poisson-disk:weight=uniform") == "poisson-disk"
    assert resolved_sampler_spec("poisson-disk:weight=geometry") == "poisson-disk:weight=geometry"
    assert resolved_sampler_spec("no-such-sampler:b=1,a=2") == "no-such-sampler:a=2,b=1"
