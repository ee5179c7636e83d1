"""Executors without Ray: the local session, the CLI's executor options, and Ray staying unloaded."""

from __future__ import annotations

import subprocess
import sys

import pytest

from geosparse.cli import main
from geosparse.errors import ConfigError
from geosparse.executors import FrameTask, LocalExecutor

TINY = [
    "evaluate",
    "--dataset",
    "synthetic",
    "--frames",
    "2",
    "--dataset-option",
    "width=32",
    "--dataset-option",
    "height=24",
    "--k",
    "10",
    "--samplers",
    "uniform",
    "--backend",
    "nearest",
    "--seeds",
    "0",
    "--no-plots",
    "--no-progress",
]


class _CountingJob:
    """A job whose worker echoes its units; counts how often a worker was opened."""

    def __init__(self):
        self.opened = 0

    def open(self):
        self.opened += 1
        return self

    def run(self, task):
        for unit in task.units:
            yield unit, (task.frame_id, unit)

    def lost(self, unit, message):  # pragma: no cover - a local worker is never lost
        raise AssertionError(message)


def test_local_executor_opens_one_worker_and_keeps_the_task_order():
    job = _CountingJob()
    tasks = [FrameTask(0, "a", (1, 2)), FrameTask(1, "b", (3,)), FrameTask(2, "c", (4, 5))]
    with LocalExecutor().start(job) as session:
        outputs = list(session.run(tasks))
        assert session.describe()["name"] == "local" and session.progress() == {}
    assert outputs == [("a", 1), ("a", 2), ("b", 3), ("c", 4), ("c", 5)]
    assert job.opened == 1


def test_a_missing_ray_is_one_error_line_and_writes_nothing(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # "import ray" now raises ImportError
    monkeypatch.delitem(sys.modules, "geosparse.distributed", raising=False)
    out = tmp_path / "run"
    assert main([*TINY, "--executor", "ray", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "pip install 'geosparse[ray]'" in err[0]
    assert not out.exists()


def test_ray_options_without_the_ray_executor_are_refused(tmp_path, capsys):
    assert main([*TINY, "--gpus-per-worker", "1", "--out", str(tmp_path / "run")]) == 2
    assert "--gpus-per-worker only apply with --executor ray" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


def test_geosparse_and_a_local_run_never_import_ray(tmp_path):
    script = (
        "import sys, geosparse, geosparse.evaluation\n"
        "from geosparse.cli import main\n"
        f"code = main({[*TINY, '--out', str(tmp_path / 'run')]!r})\n"
        "loaded = [m for m in ('ray', 'geosparse.distributed') if m in sys.modules]\n"
        "assert code == 0 and not loaded, (code, loaded)\n"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]


# ----------------------------------------------------------------------------- worker processes
class _EchoJob:
    """Echoes each unit with the worker's pid and thread settings; dies (os._exit) on frames
    named "die"; cannot open when ``broken``."""

    def __init__(self, broken=False):
        self.broken = broken

    def check(self):
        pass

    def open(self):
        if self.broken:
            raise ValueError("this job's backend cannot be built")
        return self

    def run(self, task):
        import os

        if task.frame_id == "die":
            os._exit(3)
        for unit in task.units:
            yield unit, (task.frame_id, unit, os.getpid(), os.environ.get("NUMBA_NUM_THREADS"))

    def lost(self, unit, message):
        return ("lost", unit, message)


def test_worker_processes_run_every_unit_once_with_one_thread_each():
    import os

    tasks = [FrameTask(i, f"f{i}", (2 * i, 2 * i + 1)) for i in range(5)]
    before = os.environ.get("NUMBA_NUM_THREADS")
    with LocalExecutor(workers=2).start(_EchoJob()) as session:
        outputs = list(session.run(tasks))
        described = session.describe()
    assert sorted(o[1] for o in outputs) == list(range(10))
    assert {o[0] for o in outputs} == {f"f{i}" for i in range(5)}
    pids = {o[2] for o in outputs}
    assert os.getpid() not in pids and 1 <= len(pids) <= 2
    assert {o[3] for o in outputs} == {"1"} and os.environ.get("NUMBA_NUM_THREADS") == before
    assert described["workers"] == 2 and described["processes"] and described["threads_per_worker"] == 1


@pytest.mark.slow
def test_a_frame_that_kills_its_worker_is_retried_then_lost_and_the_others_complete():
    from geosparse.executors import MAX_RETRIES

    tasks = [FrameTask(0, "a", (1,)), FrameTask(1, "die", (2, 3)), FrameTask(2, "b", (4,))]
    with LocalExecutor(workers=2).start(_EchoJob()) as session:
        outputs = list(session.run(tasks))
        described = session.describe()
    done = sorted(o[1] for o in outputs if o[0] != "lost")
    lost = [o for o in outputs if o[0] == "lost"]
    assert done == [1, 4]
    assert sorted(o[1] for o in lost) == [2, 3] and "died 4 times" in lost[0][2]
    assert described["lost_workers"] == MAX_RETRIES + 1


def test_a_job_that_cannot_open_in_a_worker_stops_the_run_with_its_error():
    tasks = [FrameTask(0, "a", (1,)), FrameTask(1, "b", (2,))]
    with pytest.raises(ValueError, match="cannot be built"):
        with LocalExecutor(workers=2).start(_EchoJob(broken=True)) as session:
            list(session.run(tasks))


def test_the_default_spreads_large_runs_over_the_cpus_and_keeps_small_ones_here():
    from geosparse.executors import MIN_UNITS_FOR_PROCESSES, auto_workers

    assert auto_workers(10, MIN_UNITS_FOR_PROCESSES, cpus=2) == 2
    assert auto_workers(3, 500, cpus=16) == 3  # at most one worker per frame
    assert auto_workers(10, MIN_UNITS_FOR_PROCESSES - 1, cpus=2) == 1
    assert auto_workers(1, 1000, cpus=8) == 1
    assert auto_workers(10, 1000, cpus=1) == 1
    assert auto_workers(10, 1000, cpus=8, single_process=True) == 1
    job = _CountingJob()  # a small run: this process, the worker opened once
    with LocalExecutor().start(job) as session:
        assert len(list(session.run([FrameTask(0, "a", (1, 2)), FrameTask(1, "b", (3,))]))) == 3
        assert session.describe()["workers"] == 1 and not session.describe()["processes"]
    assert job.opened == 1


def test_local_workers_must_be_positive():
    with pytest.raises(ConfigError, match="workers must be an integer from 1 to 4096"):
        LocalExecutor(workers=0)


@pytest.mark.slow
def test_an_evaluation_in_worker_processes_records_what_one_process_does(tmp_path):
    import json

    from geosparse.evaluation import EvaluationConfig, run_evaluation

    config = EvaluationConfig(
        dataset="synthetic",
        dataset_options={"frames": 2, "width": 48, "height": 36},
        ks=(10, 20),
        samplers=("uniform", "geometry"),
        backends=("nearest", "linear", "colorization"),
        seeds=(0,),
        bootstrap_resamples=50,
        progress=False,
        plots=False,
    )
    runs = {}
    for workers in (1, 2):
        run_evaluation(config, tmp_path / str(workers), executor=LocalExecutor(workers=workers))
        lines = (tmp_path / str(workers) / "results.jsonl").read_text().splitlines()
        records = [json.loads(line) for line in lines]
        runs[workers] = {
            (r["frame"], r["k"], r["sampler"], r["backend"]): {
                k: v for k, v in r.items() if not k.startswith("time_")
            }
            for r in records
        }
        executor = json.loads((tmp_path / str(workers) / "run.json").read_text())["executor"]
        assert executor["workers"] == workers and executor["processes"] == (workers > 1)
    assert len(runs[1]) == 24 and runs[1] == runs[2]
    for name in ("summary.csv", "summary.md"):
        assert (tmp_path / "1" / name).read_text() == (tmp_path / "2" / name).read_text()


def test_idle_cpus_leave_out_the_load_of_other_work(monkeypatch):
    import os

    from geosparse.executors import idle_cpus

    for load, expected in ((0.2, 2), (1.4, 2), (2.0, 1), (14.8, 1)):
        monkeypatch.setattr(os, "getloadavg", lambda load=load: (load, load, load))
        assert idle_cpus(2) == expected
    monkeypatch.setattr(os, "getloadavg", lambda: (3.0, 3.0, 3.0))
    assert idle_cpus(8) == 6
