"""A local Ray instance that a command starts lives no longer than the command (SIGKILL on the
driver included), and keeps its session folders in the stated cache, not /tmp/ray."""

from __future__ import annotations

import os
import secrets
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from geosparse import ray_watchdog

REPO = Path(__file__).resolve().parents[1]
WATCHDOG = Path(ray_watchdog.__file__)


def _marked(variable: str, value: str) -> list[int]:
    wanted = f"{variable}={value}".encode()
    found = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/environ", "rb") as fh:
                    if wanted in fh.read().split(b"\0"):
                        found.append(int(entry))
            except OSError:
                pass
    return found


def _wait_until(condition, seconds: float, what: str):
    deadline = time.monotonic() + seconds
    while not condition():
        assert time.monotonic() < deadline, what
        time.sleep(0.05)


@pytest.mark.skipif(not Path("/proc/self/environ").exists(), reason="needs Linux /proc")
def test_the_watchdog_kills_the_marked_processes_that_ignore_sigterm_when_its_pipe_closes():
    token = secrets.token_hex(8)
    stubborn = "import signal, time; signal.signal(signal.SIGTERM, signal.SIG_IGN); time.sleep(600)"
    env = {**os.environ, ray_watchdog.TOKEN_VARIABLE: token}
    victims = [subprocess.Popen([sys.executable, "-c", stubborn], env=env) for _ in range(2)]
    bystander = subprocess.Popen([sys.executable, "-c", stubborn])  # not marked: left alone
    read, write = os.pipe()
    watchdog = subprocess.Popen([sys.executable, str(WATCHDOG), token], stdin=read, start_new_session=True)
    os.close(read)
    try:
        _wait_until(
            lambda: len(_marked(ray_watchdog.TOKEN_VARIABLE, token)) == 2, 30, "victims never started"
        )
        time.sleep(0.5)
        assert all(v.poll() is None for v in victims) and watchdog.poll() is None
        os.close(write)  # what the kernel does when the driver dies
        assert watchdog.wait(timeout=30) == 0
        assert [v.wait(timeout=10) for v in victims] == [-signal.SIGKILL] * 2
        assert bystander.poll() is None
    finally:
        bystander.kill()
        for v in victims:
            v.kill()


ray = pytest.importorskip("ray", reason="Ray is not installed (pip install 'geosparse[ray]')")


@pytest.mark.slow
def test_a_local_ray_started_by_the_command_dies_with_its_killed_driver(tmp_path):
    mark = secrets.token_hex(8)
    sessions_dir = Path(tempfile.mkdtemp(prefix="gs-ray-"))  # short: Ray's socket paths have a limit
    env = {
        **os.environ,
        "GEOSPARSE_TEST_MARK": mark,  # every descendant of the driver inherits it
        "GEOSPARSE_RAY_TMPDIR": str(sessions_dir),
        "PYTHONPATH": str(REPO / "src"),
        "OMP_NUM_THREADS": "1",
    }
    env.pop("RAY_ADDRESS", None)
    out = tmp_path / "run"
    argv = [
        sys.executable,
        "-m",
        "geosparse",
        "evaluate",
        "--dataset",
        "synthetic",
        "--frames",
        "6",
        "--dataset-option",
        "width=64",
        "--dataset-option",
        "height=48",
        "--k",
        "10,20",
        "--seeds",
        ",".join(str(s) for s in range(20)),
        "--samplers",
        "uniform",
        "--backend",
        "colorization",
        "--no-plots",
        "--no-progress",
        "--executor",
        "ray",
        "--workers",
        "2",
        "--out",
        str(out),
    ]
    driver = subprocess.Popen(argv, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, cwd=tmp_path)
    results = out / "results.jsonl"
    try:
        _wait_until(
            lambda: driver.poll() is not None or (results.is_file() and results.stat().st_size > 0),
            400,
            "the driver wrote no record within 400 s",
        )
        assert driver.poll() is None, driver.stderr.read().decode()[-2000:]
        ray_processes = [p for p in _marked("GEOSPARSE_TEST_MARK", mark) if p != driver.pid]
        assert len(ray_processes) >= 4, "Ray's processes (GCS, raylet, agents, workers) were not found"
        os.kill(driver.pid, signal.SIGKILL)
        driver.wait()
        _wait_until(lambda: not _marked("GEOSPARSE_TEST_MARK", mark), 60, "Ray processes outlived the driver")
    finally:
        if driver.poll() is None:
            driver.kill()
        for pid in _marked("GEOSPARSE_TEST_MARK", mark):
            os.kill(pid, signal.SIGKILL)
    sessions = [p for p in sessions_dir.iterdir() if p.name.startswith("session_") and not p.is_symlink()]
    shutil.rmtree(sessions_dir, ignore_errors=True)
    assert len(sessions) == 1, "the session folder is not in the stated place"


def test_a_temp_folder_too_long_for_rays_sockets_is_refused_before_ray_starts(tmp_path, monkeypatch):
    from geosparse.distributed import MAX_RAY_TEMP_DIR, RayExecutor, default_ray_temp_dir
    from geosparse.errors import ExecutorError
    from geosparse.evaluation import EvaluationConfig
    from geosparse.evaluation.runner import EvaluationJob

    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    monkeypatch.delenv("GEOSPARSE_RAY_TMPDIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / ("x" * 80)))
    assert len(str(default_ray_temp_dir())) <= MAX_RAY_TEMP_DIR  # the long cache is not used
    config = EvaluationConfig(dataset="synthetic", ks=[5], samplers=["uniform"], backends=["nearest"])
    with pytest.raises(ExecutorError, match="too long for Ray's socket paths"):
        with RayExecutor(temp_dir=str(tmp_path / ("y" * 80))).start(EvaluationJob(config)):
            pass
    assert not ray.is_initialized()
