"""What `geosparse train` shows and how long it takes: rows enough for a curve, a bar with steps,
loss, samples/s and time left, a --minutes budget that bounds rendering too, thread counts."""

from __future__ import annotations

import json
import time

import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("safetensors")

from geosparse.learn import SceneCache, TrainConfig, train  # noqa: E402
from geosparse.learn.data import TRAIN_SCENE_SEED  # noqa: E402
from geosparse.learn.train_config import log_every_seconds, log_every_steps  # noqa: E402
from geosparse.threads import plan_threads  # noqa: E402

from .test_learn import tiny_config  # noqa: E402


def test_rows_of_the_csv_are_enough_for_a_curve_and_deterministic(tmp_path):
    def config(**changes):
        return TrainConfig(out=str(tmp_path), **changes)

    assert log_every_steps(config(steps=4)) == 1
    assert log_every_steps(config(steps=1000)) == 10  # 100 rows
    assert log_every_steps(config(steps=100_000)) == 25  # never more than 25 steps apart
    assert log_every_steps(config(steps=1000, log_every=7)) == 7
    assert log_every_seconds(config(steps=1000)) is None  # a run of steps logs by step alone
    assert log_every_seconds(config(minutes=1)) == 0.6  # 100 rows a minute at most
    assert log_every_seconds(config(minutes=60)) == 36.0


def test_the_bar_shows_steps_loss_throughput_and_time_left(tmp_path, capsys):
    train(tiny_config(tmp_path / "run", steps=4, progress=True))
    err = capsys.readouterr().err
    assert "4/4" in err and "loss " in err and "samples/s" in err and "val MAE" in err
    assert "<00:00" in err  # tqdm's elapsed<remaining


def test_a_minutes_run_stays_in_its_budget_and_renders_within_it(tmp_path):
    budget_s = 20.0
    out = tmp_path / "run"
    # more scenes than the budget can render: the run trains on those it rendered
    config = tiny_config(out, steps=None, minutes=budget_s / 60, scenes=4000, log_every=None)
    began = time.monotonic()
    with pytest.warns(UserWarning, match="of the 4000 training scenes and"):
        result = train(config)
    wall = time.monotonic() - began
    run = json.loads((out / "run.json").read_text())
    assert run["status"] == "finished" and result.steps > 0
    # without the bound, rendering 4000 scenes alone would take minutes
    assert run["budget_seconds"] <= budget_s * 2 and wall <= budget_s * 2, (run["budget_seconds"], wall)
    rows = (out / "train.csv").read_text().splitlines()[1:]
    assert len(rows) >= min(5, result.steps)  # logged at least once a second
    assert sum(1 for r in rows if r.split(",")[3]) >= 2  # validated more than once
    again = train(config)  # its time is spent: nothing more to do
    assert again.steps == result.steps


def test_scene_cache_stops_at_its_deadline_but_keeps_the_first_ones(tmp_path):
    cache = SceneCache(tmp_path, TRAIN_SCENE_SEED, 32, 24)
    assert cache.ensure(50, progress=False, deadline=time.monotonic() - 1, least=3) == 3
    assert sorted(p.name for p in cache.folder.glob("*.npz")) == ["00000.npz", "00001.npz", "00002.npz"]
    assert cache.ensure(4, progress=False) == 4


def test_thread_plan():
    assert plan_threads(None, 0, cores=2).torch == 1
    assert plan_threads(None, 0, cores=16).torch == 16
    split = plan_threads(None, 3, cores=16)
    assert (split.torch, split.worker, split.workers) == (4, 4, 3)
    assert plan_threads(3, 2, cores=16).torch == 3
    with pytest.raises(Exception, match="threads must be a positive integer"):
        plan_threads(0)


def test_training_restores_the_thread_counts(tmp_path):
    before = torch.get_num_threads()
    train(tiny_config(tmp_path / "run", steps=1, threads=1))
    assert torch.get_num_threads() == before
