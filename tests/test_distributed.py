"""The Ray executor on a local Ray instance: the records of the local executor, a worker killed
mid-frame, a frame that keeps killing its workers, a killed driver, and sample-dataset."""

from __future__ import annotations

import contextlib
import json
import logging
import os
import signal
import socket
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pytest

ray = pytest.importorskip(
    "ray", reason="Ray is not installed (pip install 'geosparse[ray]'); the Ray executor is not tested"
)

from geosparse.cli import main  # noqa: E402
from geosparse.distributed import RayExecutor  # noqa: E402
from geosparse.evaluation import EvaluationConfig, run_evaluation  # noqa: E402
from geosparse.evaluation.units import frame_units, unit_key  # noqa: E402

from . import ray_plugins  # noqa: E402,F401  (registers the plugins in the driver)

REPO = Path(__file__).resolve().parents[1]
RUNTIME_ENV = {
    "worker_process_setup_hook": "tests.ray_plugins.register",
    "env_vars": {"PYTHONPATH": str(REPO)},
}
SYNTHETIC = [
    "--dataset",
    "synthetic",
    "--frames",
    "3",
    "--protocol",
    "sensor",
    "--dataset-option",
    "width=48",
    "--dataset-option",
    "height=36",
]


@pytest.fixture(scope="module")
def cluster():
    """One Ray instance for the module (its start-up takes seconds); its address."""
    ray.init(num_cpus=2, include_dashboard=False, logging_level=logging.WARNING, runtime_env=RUNTIME_ENV)
    yield ray.get_runtime_context().gcs_address
    ray.shutdown()


def test_an_unreachable_cluster_is_one_error_line_at_once(tmp_path):
    with socket.socket() as probe:  # a port nothing listens on
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    args = [
        "evaluate",
        *SYNTHETIC,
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
        "--executor",
        "ray",
        "--ray-address",
        f"127.0.0.1:{port}",
        "--out",
        str(tmp_path / "run"),
    ]
    done = subprocess.run(
        [sys.executable, "-m", "geosparse", *args], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 2
    assert (
        done.stderr.strip()
        .splitlines()[-1]
        .startswith(f"error: cannot reach the Ray cluster at 127.0.0.1:{port}")
    )
    assert not (tmp_path / "run").exists()


def _records(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]


def _exactly_once(records: list[dict], config: EvaluationConfig, frames) -> None:
    counts = Counter(unit_key(r) for r in records)
    assert set(counts) == {u for f in frames for u in frame_units(f, config)}
    assert set(counts.values()) == {1}


def _planes_config(**changes) -> EvaluationConfig:
    base = dict(
        dataset="crashing-planes",
        ks=(5, 15),
        samplers=("uniform", "geometry"),
        backends=("sleepy:delay=0.1",),
        seeds=(0, 1),
        bootstrap_resamples=200,
        progress=False,
        plots=False,
    )
    return EvaluationConfig(**{**base, **changes})


@pytest.mark.slow
def test_ray_gives_the_records_and_summary_of_local(cluster, tmp_path, capsys):
    args = [
        "evaluate",
        *SYNTHETIC,
        "--k",
        "10,40,5000",
        "--samplers",
        "uniform,geometry",
        "--backend",
        "nearest",
        "--backend",
        "linear",
        "--seeds",
        "0,1",
        "--no-plots",
        "--no-progress",
    ]
    # K=5000 exceeds the 48x36 pixels: those units fail by themselves under both executors
    assert main([*args, "--out", str(tmp_path / "local")]) == 1
    assert main([*args, "--executor", "ray", "--workers", "2", "--out", str(tmp_path / "ray")]) == 1
    local = {unit_key(r): r for r in _records(tmp_path / "local")}
    remote = {unit_key(r): r for r in _records(tmp_path / "ray")}
    assert len(remote) == len(_records(tmp_path / "ray")) == len(local) == 3 * 3 * 2 * 2 * 2
    assert remote.keys() == local.keys()
    for key, record in local.items():
        other = remote[key]
        assert other.keys() == record.keys()
        for field, value in record.items():
            if field.startswith("time_") or field == "traceback":
                continue
            if isinstance(value, float):
                assert other[field] == pytest.approx(value, rel=1e-12, abs=1e-12), (key, field)
            else:
                assert other[field] == value, (key, field)
    assert sum(r["status"] == "failed" for r in local.values()) == 3 * 2 * 2 * 2
    for name in ("summary.csv", "summary.md"):
        assert (tmp_path / "ray" / name).read_text() == (tmp_path / "local" / name).read_text()
    run = json.loads((tmp_path / "ray" / "run.json").read_text())["executor"]
    assert run["name"] == "ray" and run["workers"] == 2 and run["ray_version"] == ray.__version__
    assert run["resources_per_worker"] == {"CPU": 1.0, "GPU": 0.0} and run["lost_workers"] == 0
    assert sum(run["units_by_worker"].values()) == 72
    assert json.loads((tmp_path / "local" / "run.json").read_text())["executor"]["name"] == "local"


class _KillFirstHolder:
    """A Ray executor whose run kills the worker holding the frame of the first record."""

    def __init__(self, executor: RayExecutor):
        self.executor, self.killed = executor, None

    @contextlib.contextmanager
    def start(self, job):
        with self.executor.start(job) as session:
            yield _KillingSession(session, self)


class _KillingSession:
    def __init__(self, session, owner):
        self.session, self.owner = session, owner

    def run(self, tasks):
        for record in self.session.run(tasks):
            if self.owner.killed is None:
                self.owner.killed = record["frame"]
                ray.kill(self.session.holders()[record["frame"]])
            yield record

    def progress(self):
        return self.session.progress()

    def describe(self):
        return self.session.describe()

    def close(self):
        self.session.close()


@pytest.mark.slow
def test_a_worker_killed_mid_frame_leaves_every_unit_exactly_once(cluster, tmp_path):
    config = _planes_config()
    executor = _KillFirstHolder(RayExecutor(workers=2))
    summary = run_evaluation(config, tmp_path / "ray", executor=executor)
    records = _records(tmp_path / "ray")
    _exactly_once(records, config, ["p0", "p1", "p2"])
    assert summary.n_failed == 0
    run = json.loads((tmp_path / "ray" / "run.json").read_text())["executor"]
    # 0.1 s a unit: the killed worker still had 7 of its frame's 8 units to do
    assert run["lost_workers"] == 1 and run["retried_frames"] == 1 and not run["given_up_frames"]
    # the retried frame's records are those a local run of nearest gives
    reference = tmp_path / "nearest"
    run_evaluation(_planes_config(backends=("nearest",)), reference)
    expected = {unit_key(r)[:4]: r["mae"] for r in _records(reference)}
    assert {unit_key(r)[:4]: r["mae"] for r in records} == pytest.approx(expected, rel=1e-12)


@pytest.mark.slow
def test_a_frame_that_keeps_killing_workers_is_recorded_failed(cluster, tmp_path):
    # the last frame: the surviving worker takes the retry, no replacement needs to be waited for
    config = _planes_config(dataset_options={"crash": "p2"}, backends=("nearest",), ks=(5,), seeds=(0,))
    summary = run_evaluation(config, tmp_path, executor=RayExecutor(workers=2, max_retries=1))
    records = _records(tmp_path)
    _exactly_once(records, config, ["p0", "p1", "p2"])
    failed = [r for r in records if r["status"] == "failed"]
    assert {r["frame"] for r in failed} == {"p2"} and len(failed) == summary.n_failed == 2
    assert all(
        r["stage"] == "worker" and r["error"].startswith("WorkerLostError: 2 Ray workers died")
        for r in failed
    )
    run = json.loads((tmp_path / "run.json").read_text())["executor"]
    assert run["lost_workers"] == 2 and run["given_up_frames"] == ["p2"]


_DRIVER = """
import json, sys
import ray
from tests import ray_plugins
from geosparse.distributed import RayExecutor
from geosparse.evaluation import EvaluationConfig, run_evaluation
address, config, out, runtime_env = sys.argv[1], json.loads(sys.argv[2]), sys.argv[3], json.loads(sys.argv[4])
ray.init(address=address, runtime_env=runtime_env, logging_level="WARNING")
run_evaluation(EvaluationConfig(**config), out, executor=RayExecutor(workers=2))
"""


@pytest.mark.slow
def test_a_killed_driver_resumes_to_the_summary_of_an_uninterrupted_run(cluster, tmp_path):
    settings = dict(
        dataset="crashing-planes",
        ks=[5, 15],
        samplers=["uniform", "geometry"],
        backends=["sleepy:delay=0.15"],
        seeds=[0, 1],
        bootstrap_resamples=200,
        progress=False,
        plots=False,
    )
    out = tmp_path / "cut"
    driver = subprocess.Popen(
        [sys.executable, "-c", _DRIVER, cluster, json.dumps(settings), str(out), json.dumps(RUNTIME_ENV)],
        cwd=REPO,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    results = out / "results.jsonl"
    deadline = time.monotonic() + 120
    while not (results.is_file() and results.read_text().count("\n") >= 4):
        assert driver.poll() is None, driver.stderr.read().decode()[-2000:]
        assert time.monotonic() < deadline, "the driver wrote no records within 120 s"
        time.sleep(0.05)
    os.kill(driver.pid, signal.SIGKILL)
    driver.wait()
    written = results.read_text().count("\n")
    assert 4 <= written < 24
    config = EvaluationConfig(**settings)
    run_evaluation(config, out, executor=RayExecutor(workers=2))
    records = _records(out)
    _exactly_once(records, config, ["p0", "p1", "p2"])
    assert json.loads((out / "run.json").read_text())["units"]["run_now"] == 24 - written
    run_evaluation(config, tmp_path / "whole")  # uninterrupted, local
    for name in ("summary.csv", "summary.md"):
        assert (out / name).read_text() == (tmp_path / "whole" / name).read_text()


@pytest.mark.slow
def test_sample_dataset_writes_the_same_files_with_either_executor(cluster, tmp_path):
    args = [
        "sample-dataset",
        *SYNTHETIC,
        "--sampler",
        "geometry:beta=2",
        "--k",
        "10",
        "--k",
        "40",
        "--seeds",
        "0,1",
        "--no-progress",
    ]
    assert main([*args, "--out", str(tmp_path / "local")]) == 0
    assert main([*args, "--executor", "ray", "--workers", "2", "--out", str(tmp_path / "ray")]) == 0
    local = sorted(p.relative_to(tmp_path / "local") for p in (tmp_path / "local").rglob("*.npz"))
    remote = sorted(p.relative_to(tmp_path / "ray") for p in (tmp_path / "ray").rglob("*.npz"))
    assert local == remote and len(local) == 3 * 2 * 2
    for name in [*local, Path("manifest.json")]:
        assert (tmp_path / "ray" / name).read_bytes() == (tmp_path / "local" / name).read_bytes(), name
    assert json.loads((tmp_path / "ray" / "run.json").read_text())["executor"]["name"] == "ray"
