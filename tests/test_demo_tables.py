"""The demo's printed tables and progress bars: one row per input, a bar named by its phase."""

from __future__ import annotations

from types import SimpleNamespace

from geosparse.demo import input_error_table
from geosparse.evaluation import EvaluationConfig
from geosparse.evaluation.runner import progress_label


def _row(k, sampler, backend, mae):
    return {"k": k, "sampler": sampler, "backend": backend, "mean_input_mae": mae, "mean_input_rmse": 2 * mae}


def test_input_error_table_has_one_row_per_protocol_k_and_sampler():
    rows = [_row(k, s, b, 0.01 * k) for k in (100, 200) for s in ("uniform", "geometry") for b in ("a", "b")]
    summaries = {"gt": SimpleNamespace(rows=rows), "sensor": SimpleNamespace(rows=rows)}
    lines = input_error_table(summaries).strip().splitlines()
    assert "input MAE (m)" in lines[0]
    body = lines[2:]
    assert len(body) == len(set(body)) == 2 * 2 * 2
    assert "| sensor | 200 | geometry | 2.0000 | 4.0000 |" in body
    assert "| gt | 100 | uniform | 0.0000 | 0.0000 |" in body  # sampled from the truth


def test_each_evaluation_bar_names_its_phase():
    gt = EvaluationConfig(dataset="synthetic", dataset_options={"protocol": "gt"})
    sensor = EvaluationConfig(dataset="synthetic", dataset_options={"protocol": "sensor"})
    assert progress_label(gt) == "evaluate synthetic, protocol gt"
    assert progress_label(gt) != progress_label(sensor)
    assert progress_label(EvaluationConfig(dataset="nyu")) == "evaluate nyu"
