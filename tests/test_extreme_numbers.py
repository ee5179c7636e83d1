"""Extreme numbers: every count and duration goes through one check with a stated maximum
(:mod:`geosparse.limits`), at the command line and in the library; nothing is clamped, nothing
overflows into a traceback or a run without end."""

from __future__ import annotations

import math

import numpy as np
import pytest

import geosparse as gs
from geosparse.errors import ConfigError, GeosparseError
from geosparse.evaluation import EvaluationConfig
from geosparse.limits import MAX_COUNT, MAX_MINUTES, MAX_SEED, check_count, check_minutes

from .test_hostile_inputs import INTR, frame, refused  # noqa: F401  (a fixture)

HUGE = "99999999999999999999999"


def test_the_count_check_states_its_limits_and_takes_exactly_the_integers_inside():
    assert check_count(1, "n") == 1 and check_count(MAX_COUNT, "n") == MAX_COUNT
    assert type(check_count(np.int64(7), "n")) is int
    for bad in (0, MAX_COUNT + 1, 10**30, 2.5, 3.0, True, "5", None, math.inf, math.nan):
        with pytest.raises(ConfigError, match=f"n must be an integer from 1 to {MAX_COUNT}, got"):
            check_count(bad, "n")
    assert check_count(0, "n", low=0) == 0
    assert check_minutes(MAX_MINUTES) == MAX_MINUTES
    for bad in (0, -1, math.inf, math.nan, MAX_MINUTES * 1.01, "10"):
        with pytest.raises(ConfigError, match=f"at most {MAX_MINUTES}"):
            check_minutes(bad)


def test_library_sample_refuses_a_huge_or_fractional_k_as_a_geosparse_error():
    depth = np.full((48, 64), 2.0, np.float32)
    intr = gs.Intrinsics(60, 60, 31.5, 23.5)
    for k in (10**30, MAX_COUNT + 1, 2.5, 0):
        with pytest.raises(ConfigError, match="k must be an integer from 1 to"):
            gs.sample(depth, k, intrinsics=intr, sampler="uniform")
    assert gs.sample(depth, np.int64(5), intrinsics=intr, sampler="uniform", seed=0).k == 5


def test_an_integer_option_beyond_64_bits_is_refused_where_it_is_parsed():
    from geosparse.completion import check_backend_spec
    from geosparse.samplers import check_sampler_spec

    with pytest.raises(ConfigError, match="option max_iter of backend 'colorization' must be"):
        check_backend_spec(f"colorization:max_iter={HUGE}")
    with pytest.raises(ConfigError, match="option window of sampler 'geometry' must be"):
        check_sampler_spec(f"geometry:window={HUGE}1")


def test_sample_cli_refuses_a_huge_k_in_one_line(frame, capsys):  # noqa: F811
    line = refused(
        capsys,
        frame,
        "sample",
        "--depth",
        frame / "m.npy",
        *INTR,
        "-k",
        HUGE,
        "--out",
        frame / "s.npy",
        match=f"must be an integer from 1 to {MAX_COUNT}",
    )
    assert "-k/--k" in line or "--k" in line


@pytest.mark.parametrize("k", [[10**30], [2.5], [0]])
def test_evaluation_config_refuses_counts_outside_the_limits(k):
    with pytest.raises(ConfigError, match="every K must be an integer from 1 to"):
        EvaluationConfig(dataset="synthetic", ks=k)


def test_evaluation_config_refuses_seeds_beyond_the_limit_and_fractional_figures():
    with pytest.raises(ConfigError, match=f"every seed must be an integer from 0 to {MAX_SEED}"):
        EvaluationConfig(dataset="synthetic", seeds=[MAX_SEED + 1])
    with pytest.raises(ConfigError, match="figures must be an integer from 0"):
        EvaluationConfig(dataset="synthetic", figures=1.5)


@pytest.mark.parametrize(
    "flag, value",
    [("--k", HUGE), ("--k", "2.5"), ("--seeds", str(2**64)), ("--limit", HUGE), ("--figures", "-1")],
)
def test_evaluate_cli_refuses_each_count_beyond_its_limit(frame, capsys, flag, value):  # noqa: F811
    from .test_hostile_inputs import EVALUATE

    refused(capsys, frame, *EVALUATE, flag, value, "--out", frame / "run", match="must be")


def test_a_synthetic_dataset_of_more_frames_than_can_be_listed_is_refused():
    from geosparse.datasets import open_dataset

    with pytest.raises(ConfigError, match="synthetic frames must be an integer from 1 to 1000000"):
        open_dataset("synthetic", frames=10**7)
    with pytest.raises(ConfigError, match="synthetic width must be an integer from 1 to 16384"):
        open_dataset("synthetic", width=10**9)


def test_the_help_states_the_limits(capsys):
    from geosparse.cli import main

    for command in ("evaluate", "sample", "sample-dataset"):
        with pytest.raises(SystemExit):
            main([command, "--help"])
        assert f"1 to {MAX_COUNT}" in " ".join(capsys.readouterr().out.split()), command


def test_the_ray_executor_refuses_a_huge_worker_count():
    from geosparse.distributed import RayExecutor

    with pytest.raises(ConfigError, match="workers must be an integer from 1 to 4096"):
        RayExecutor(workers=10**12)
    with pytest.raises(ConfigError, match="cpus per worker must be a finite number"):
        RayExecutor(cpus_per_worker=math.inf)


# ----------------------------------------------------------------------------- training
torch = pytest.importorskip("torch")
pytest.importorskip("safetensors")

from geosparse.learn import TrainConfig  # noqa: E402

TRAIN = ["train", "--size", "64x48", "--scenes", 8, "--validation-scenes", 2, "--batch", 2, "--no-progress"]


@pytest.mark.parametrize(
    "length, match",
    [
        (["--minutes", "inf"], f"at most {MAX_MINUTES}"),
        (["--minutes", "nan"], f"at most {MAX_MINUTES}"),
        (["--minutes", "0"], "above 0"),
        (["--steps", "99999999999999999999"], f"must be an integer from 1 to {MAX_COUNT}"),
        (["--steps", "1e3"], f"must be an integer from 1 to {MAX_COUNT}"),
    ],
)
def test_train_refuses_an_endless_length(frame, capsys, length, match):  # noqa: F811
    refused(capsys, frame, *TRAIN, *length, "--out", frame / "run", match=match)


def test_train_refuses_more_points_than_a_crop_has_pixels(frame, capsys):  # noqa: F811
    line = refused(
        capsys, frame, *TRAIN, "--steps", 1, "--k", 100000, "--out", frame / "run", match="3072 pixels"
    )
    assert "64x48 training crop" in line
    refused(capsys, frame, *TRAIN, "--steps", 1, "--k", HUGE, "--out", frame / "run", match="--k must be N")


def test_train_config_checks_every_count_and_states_the_limit(tmp_path):
    base = dict(out=str(tmp_path), steps=10, size=(64, 48))
    TrainConfig(**base, k=(10, 3072))  # every pixel of the crop: allowed
    for change, match in [
        (dict(k=(10, 3073)), "3073 is more than the 3072 pixels"),
        (dict(k=(2.5, 10)), "k must be an integer"),
        (dict(steps=10**20), f"steps must be an integer from 1 to {MAX_COUNT}"),
        (dict(steps=None, minutes=math.inf), f"at most {MAX_MINUTES}"),
        (dict(batch=2.0), "batch must be an integer"),
        (dict(validate_every=0), "validate_every must be an integer from 1"),
        (dict(workers=10**6), "workers must be an integer from 0 to 4096"),
        (dict(seed=-1), "seed must be an integer from 0"),
        (dict(learning_rate=math.inf), "learning_rate must be a finite number"),
        (dict(scales=(1, 10**6)), "every scale must be an integer from 1 to 256"),
    ]:
        with pytest.raises(GeosparseError, match=match):
            TrainConfig(**{**base, **change})


def test_time_limits_beyond_the_systems_timers_are_refused(frame, capsys):  # noqa: F811
    from geosparse.limits import MAX_SECONDS

    from .test_hostile_inputs import EVALUATE

    for value in ("1e12", "inf", "0"):
        refused(capsys, frame, *EVALUATE, "--unit-timeout", value, "--out", frame / "r", match="at most")
    with pytest.raises(ConfigError, match=f"at most {MAX_SECONDS:.0f}"):
        EvaluationConfig(dataset="synthetic", unit_timeout_s=1e12)
    assert EvaluationConfig(dataset="synthetic", unit_timeout_s=MAX_SECONDS).unit_timeout_s == MAX_SECONDS


def test_a_learned_downscale_beyond_the_frame_is_refused_not_allocated():
    torch = pytest.importorskip("torch")
    from geosparse.learn import DepthCompletionNet, ModelConfig, predict

    model = DepthCompletionNet(ModelConfig(widths=(8,), refine=8)).eval()
    rgb = np.zeros((48, 64, 3), np.uint8)
    sparse = np.zeros((48, 64), np.float32)
    sparse[::8, ::8] = 2.0
    with torch.no_grad(), pytest.warns(UserWarning):
        assert predict(model, rgb, sparse, downscale=64).shape == (48, 64)
    for bad in (65, 10**9, 2.5):
        with pytest.raises(ConfigError, match="downscale of a 64x48 frame must be an integer from 1 to 64"):
            predict(model, rgb, sparse, downscale=bad)
