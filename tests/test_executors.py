"""Executors without Ray: the local session, the CLI's executor options, and Ray staying unloaded."""

from __future__ import annotations

import subprocess
import sys

from geosparse.cli import main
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
    assert main([*TINY, "--workers", "2", "--out", str(tmp_path / "run")]) == 2
    assert "--workers only apply with --executor ray" in capsys.readouterr().err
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
