"""Option specifications and the checks of option values against their declarations."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Literal, TypedDict

import numpy as np
import pytest

import geosparse as gs
from geosparse.compat import Unpack
from geosparse.completion import get_backend
from geosparse.errors import ConfigError
from geosparse.geometry import NormalOptions
from geosparse.options import (
    ODD,
    POSITIVE,
    OptionSpec,
    Range,
    check_fields,
    check_number,
    check_value,
    parse_spec,
)


class Extra(TypedDict, total=False):
    scale: Annotated[float, POSITIVE]
    label: str | None


def declared(
    request,
    rng,
    *,
    mode: Literal["fast", "exact"] = "fast",
    size: Annotated[int, Range(3), ODD] = 5,
    share: Annotated[float, Range(0, 1)] = 0.5,
    flag: bool = False,
    **extra: Unpack[Extra],
):
    """A sampler-like declaration."""


SPEC = OptionSpec.of(declared, "sampler 'demo'", skip=2)


def test_spec_lists_the_declared_options_in_order():
    assert list(SPEC.options) == ["mode", "size", "share", "flag", "scale", "label"]


def test_unknown_option_names_the_known_ones():
    with pytest.raises(
        ConfigError,
        match=r"^unknown option sise for sampler 'demo'; options are mode, size, "
        r"share, flag, scale, label$",
    ):
        SPEC.check({"sise": 5})
    with pytest.raises(ConfigError, match="takes no options"):
        OptionSpec.of(lambda request, rng: None, "sampler 'bare'", skip=2).check({"beta": 2})


@pytest.mark.parametrize(
    ("options", "expected"),
    [
        ({"size": np.int64(7)}, {"size": 7}),
        ({"share": 1}, {"share": 1.0}),
        ({"share": np.float32(0.25)}, {"share": 0.25}),
        ({"mode": " EXACT "}, {"mode": "exact"}),
        ({"flag": np.bool_(True)}, {"flag": True}),
        ({"scale": 2, "label": None}, {"scale": 2.0, "label": None}),
    ],
)
def test_values_are_converted(options, expected):
    checked = SPEC.check(options)
    assert checked == expected
    assert all(type(checked[k]) is type(expected[k]) for k in expected)


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"size": True}, "size of sampler 'demo' must be an odd integer >= 3, got True"),
        ({"size": 4}, "odd integer >= 3"),
        ({"size": 1}, "odd integer >= 3"),
        ({"size": 5.0}, "odd integer"),
        ({"share": True}, "share of sampler 'demo' must be a finite number in [0, 1], got True"),
        ({"share": 1.5}, "in [0, 1]"),
        ({"share": float("nan")}, "finite number"),
        ({"scale": 0}, "> 0"),
        ({"scale": "big"}, "finite number > 0"),
        ({"mode": "slow"}, "one of 'fast', 'exact'"),
        ({"flag": 1}, "true or false"),
        ({"label": 3}, "a string or none"),
    ],
)
def test_bad_values_say_what_is_expected(options, message):
    with pytest.raises(ConfigError, match=message.replace("[", r"\[").replace("]", r"\]")):
        SPEC.check(options)


def test_undeclared_pass_through_is_refused_at_declaration():
    def passes_on(request, rng, **options):
        """Options go somewhere unseen."""

    with pytest.raises(TypeError, match="declare the options"):
        OptionSpec.of(passes_on, "sampler 'vague'", skip=2)


@dataclass(frozen=True)
class Config:
    steps: Annotated[int, Range(1)] = 10
    name: str = "x"

    def __post_init__(self):
        check_fields(self, "backend 'demo'")


def factory(**options: Unpack[Config]):
    """Options as in Config."""


def test_dataclass_fields_are_options_and_checked_on_construction():
    spec = OptionSpec.of(factory, "backend 'demo'")
    assert list(spec.options) == ["steps", "name"]
    with pytest.raises(ConfigError, match="option steps of backend 'demo' must be a positive integer, got 0"):
        spec.check({"steps": 0})
    with pytest.raises(ConfigError, match="option steps of backend 'demo' must be a positive integer, got 0"):
        Config(steps=0)
    assert Config(steps=np.int16(3)).steps == 3 and type(Config(steps=np.int16(3)).steps) is int


def test_number_check():
    assert check_number(np.int32(3), "k", Range(1), integer=True) == 3
    for bad in (True, np.bool_(False), 2.5, "3", None):
        with pytest.raises(ConfigError, match="k must be a positive integer"):
            check_number(bad, "k", Range(1), integer=True)
    assert check_number(np.float64(0.5), "p", POSITIVE) == 0.5
    with pytest.raises(ConfigError, match="p must be a finite number > 0, got inf"):
        check_number(float("inf"), "p", POSITIVE)
    assert check_value("Kinect", Literal["kinect"] | Annotated[float, POSITIVE], "distance") == "kinect"


def test_sampler_and_backend_options_are_checked_from_their_declarations():
    depth, intr = np.full((12, 12), 2.0, np.float32), gs.Intrinsics(10, 10, 5.5, 5.5)
    cases = [
        (
            "poisson-disk:foo=1",
            "unknown option foo for sampler 'poisson-disk'; options are weight, min_distance, "
            "beta, window, radius, min_points, curvature, distance, edges, edge_threshold, "
            "semantic",
        ),
        ("geometry:beta=true", "option beta of sampler 'geometry' must be a finite number >= 1, got True"),
        ("geometry:window=4", "option window of sampler 'geometry' must be an odd integer >= 3, got 4"),
        ("stratified:pick=best", "option pick of sampler 'stratified' must be one of 'random', 'max'"),
        ("mixture:lam=2", "option lam of sampler 'mixture' must be a finite number in [0, 1], got 2"),
        ("stereo:blur=-1", "option blur of sampler 'stereo' must be a finite number >= 0"),
        ("uniform:beta=2", "unknown option beta for sampler 'uniform'; it takes no options"),
    ]
    for spec, message in cases:
        with pytest.raises(ConfigError) as error:
            gs.sample(depth, 3, sampler=spec, intrinsics=intr, seed=0)
        assert str(error.value).startswith(message), (spec, str(error.value))
    with_numpy = gs.sample(
        depth,
        np.int64(3),
        sampler="geometry",
        intrinsics=intr,
        seed=0,
        beta=np.float32(2),
        window=np.int64(5),
    )
    plain = gs.sample(depth, 3, sampler="geometry:beta=2,window=5", intrinsics=intr, seed=0)
    np.testing.assert_array_equal(with_numpy.rows, plain.rows)
    with pytest.raises(
        ConfigError,
        match="unknown option colour for backend 'colorization'; options are solver, tol, max_iter",
    ):
        get_backend("colorization:colour=red")
    with pytest.raises(
        ConfigError, match="option max_iter of backend 'colorization' must be a positive integer"
    ):
        get_backend("colorization:max_iter=2.5")
    assert get_backend("colorization:solver=BiCGSTAB").solver == "bicgstab"


def test_normal_options_are_one_checked_definition():
    assert NormalOptions() == NormalOptions(5, None, 5)
    assert (
        gs.estimate_normals(np.full((8, 8), 2.0, np.float32), gs.Intrinsics(8, 8, 3.5, 3.5)).options
        == NormalOptions()
    )
    for bad in ({"window": 4}, {"window": True}, {"radius": 0.0}, {"min_points": 2}):
        with pytest.raises(ConfigError):
            NormalOptions(**bad)


def test_parse_spec_round_trip():
    assert parse_spec("poisson-disk:weight=geometry,min-distance=3") == (
        "poisson-disk",
        {"weight": "geometry", "min_distance": 3},
    )
