"""One vocabulary of flags: every sub-command's parser walked and checked against the others."""

from __future__ import annotations

import argparse

import pytest

from geosparse.cli import COMMANDS, build_parser
from geosparse.cli.vocabulary import PLURALS

#: The concepts with one name everywhere, and the spellings that must not appear as flags of
#: their own (old or plural forms are aliases of the one flag, never separate flags).
ONE_NAME = {
    "--sampler": "sampler",
    "--backend": "backend",
    "--k": "k",
    "--seeds": "seeds",
    "--seed": "seed",
    "--out": "out",
    "--depth-scale": "depth_scale",
    "--intrinsics": "intrinsics",
    "--protocol": "protocol",
}
#: Commands that compare several samplers, backends, K or seeds: those flags repeat there.
LISTS = {
    "evaluate": {"--sampler", "--backend", "--k", "--seeds"},
    "demo": {"--sampler", "--backend", "--k", "--seeds", "--protocol"},
    "sample-dataset": {"--k", "--seeds"},
    "train": {"--sampler", "--protocol"},
}


def _subparser(command: str) -> argparse.ArgumentParser:
    parser = build_parser([command])
    subparsers = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return subparsers.choices[command]


def _flags(command: str) -> dict[str, argparse.Action]:
    return {s: a for a in _subparser(command)._actions for s in a.option_strings}


@pytest.mark.parametrize("command", list(COMMANDS))
def test_same_things_have_the_same_names(command):
    flags = _flags(command)
    for flag, action in flags.items():
        if flag in ONE_NAME:
            assert action.dest == ONE_NAME[flag], (command, flag, action.dest)
            long = [s for s in action.option_strings if s.startswith("--")]
            assert long[0] == flag, (command, action.option_strings)
    for plural in PLURALS.values():  # a plural is only ever an alias of the singular flag
        if plural in flags:
            assert flags[plural].option_strings[0] != plural, (command, plural)
    assert "--out" in flags, command


@pytest.mark.parametrize("command", list(COMMANDS))
def test_lists_repeat_and_take_their_plural_and_single_values_do_not(command):
    flags = _flags(command)
    for flag in LISTS.get(command, set()):
        action = flags[flag]
        assert isinstance(action, argparse._AppendAction), (command, flag)
        if flag in PLURALS:
            assert PLURALS[flag] in action.option_strings, (command, flag)
    for flag in set(PLURALS) - LISTS.get(command, set()):
        if flag in flags:
            assert not isinstance(flags[flag], argparse._AppendAction), (command, flag)
            assert PLURALS[flag] not in flags, (command, flag)


@pytest.mark.parametrize("command", ["sample", "reliability", "complete"])
def test_commands_that_read_a_depth_file_take_its_scale_and_intrinsics(command):
    flags = _flags(command)
    assert {"--depth-scale", "--intrinsics", "--out"} <= set(flags), command


def _parse(*argv):
    return build_parser(list(argv)).parse_args(list(argv))


def test_repeated_plural_and_old_list_forms_mean_the_same():
    from geosparse.cli.evaluate import build_config

    base = ["evaluate", "--dataset", "synthetic", "--out", "o"]
    forms = [
        ["--sampler", "uniform", "--sampler", "geometry:beta=4,window=7", "--k", "100", "--k", "200"],
        ["--samplers", "uniform;geometry:beta=4,window=7", "--k", "100,200"],
        ["--samplers", "uniform,geometry:beta=4,window=7", "--k", "100", "--k", "200"],
    ]
    configs = [build_config(_parse(*base, *form)) for form in forms]
    assert all(tuple(c.samplers) == ("uniform", "geometry:beta=4,window=7") for c in configs)
    assert all(tuple(c.ks) == (100, 200) for c in configs)
    backends = build_config(_parse(*base, "--backend", "nearest", "--backends", "linear;colorization"))
    assert tuple(backends.backends) == ("nearest", "linear", "colorization")


def test_demo_protocols_repeat_or_take_the_old_list():
    from geosparse.cli.demo import build_config

    for form in (["--protocol", "gt", "--protocol", "sensor"], ["--protocols", "gt,sensor"]):
        assert list(build_config(_parse("demo", *form)).protocols) == ["gt", "sensor"]


def test_a_single_value_flag_given_twice_is_an_error(capsys):
    with pytest.raises(SystemExit) as exit_info:
        _parse(
            "sample",
            "--depth",
            "d.npy",
            "-k",
            "5",
            "--out",
            "o.npy",
            "--sampler",
            "uniform",
            "--sampler",
            "geometry",
        )
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("error: --sampler takes one value here") and err.count("\n") == 1
