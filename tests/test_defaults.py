"""One default sampler: the library, the torch path and every command take it from one constant."""

from __future__ import annotations

import inspect

import numpy as np
import pytest

import geosparse as gs
from geosparse import defaults
from geosparse.cli import build_parser
from geosparse.defaults import COMPARED_SAMPLERS, DEFAULT_SAMPLER, PAPER_SAMPLER

from .conftest import small_intrinsics


def _parse(*argv):
    return build_parser(list(argv)).parse_args(list(argv))


def test_the_constant_is_the_studys_recommendation_and_the_paper_is_one_name_away():
    assert DEFAULT_SAMPLER == "poisson-disk:weight=geometry"
    assert PAPER_SAMPLER == "geometry"
    assert gs.DEFAULT_SAMPLER is DEFAULT_SAMPLER
    assert gs.samplers.RECOMMENDED_SAMPLER is DEFAULT_SAMPLER  # the earlier name
    assert set(COMPARED_SAMPLERS) == {defaults.BASELINE_SAMPLER, PAPER_SAMPLER, DEFAULT_SAMPLER}


def test_library_sample_defaults_to_the_constant_and_draws_like_it():
    assert inspect.signature(gs.sample).parameters["sampler"].default is DEFAULT_SAMPLER
    rng = np.random.default_rng(0)
    depth = (2.0 + rng.random((48, 64))).astype(np.float32)
    intr = small_intrinsics()
    plain = gs.sample(depth, 40, intrinsics=intr, seed=3)
    named = gs.sample(depth, 40, sampler=DEFAULT_SAMPLER, intrinsics=intr, seed=3)
    assert plain.sampler == "poisson-disk"
    np.testing.assert_array_equal(plain.depth, named.depth)
    paper = gs.sample(depth, 40, sampler=PAPER_SAMPLER, intrinsics=intr, seed=3)
    assert paper.sampler == "geometry"


def test_torch_entry_points_default_to_the_constant():
    pytest.importorskip("torch")
    gtorch = pytest.importorskip("geosparse.torch")
    assert inspect.signature(gtorch.sample).parameters["sampler"].default is DEFAULT_SAMPLER
    transform = gtorch.SparseDepthTransform(10)
    name, options = gs.options.parse_spec(DEFAULT_SAMPLER)
    assert (transform.sampler, transform.options) == (name, options)


def test_single_sampler_commands_default_to_the_constant(tmp_path):
    sample = _parse("sample", "--depth", "d.npy", "--intrinsics", "nyu", "-k", "5", "--out", "o.npy")
    assert sample.sampler == DEFAULT_SAMPLER
    dataset = _parse("sample-dataset", "--dataset", "synthetic", "--k", "5", "--out", str(tmp_path / "o"))
    assert dataset.sampler == DEFAULT_SAMPLER


def test_train_defaults_to_the_constant(tmp_path):
    pytest.importorskip("torch")
    learn = pytest.importorskip("geosparse.learn")
    from geosparse.cli.train import build_config

    args = _parse("train", "--steps", "1", "--out", str(tmp_path / "run"))
    assert build_config(args).samplers == (DEFAULT_SAMPLER,)
    assert learn.TrainConfig(out=str(tmp_path), steps=1).samplers == (DEFAULT_SAMPLER,)


def test_evaluate_compares_the_default_with_the_baseline_and_the_paper(tmp_path):
    from geosparse.cli.evaluate import build_config
    from geosparse.evaluation import EvaluationConfig

    args = _parse("evaluate", "--dataset", "synthetic", "--out", str(tmp_path / "e"))
    assert tuple(build_config(args).samplers) == COMPARED_SAMPLERS
    assert tuple(EvaluationConfig(dataset="synthetic").samplers) == COMPARED_SAMPLERS
