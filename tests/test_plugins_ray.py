"""Plugins on Ray workers: each worker imports the plugin from its spec (py: or entry-point name),
the records are those of the local executor, and a plugin a worker cannot import stops the run
with one error line at once instead of hanging."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip(
    "ray", reason="Ray is not installed (pip install 'geosparse[ray]'); plugins on Ray are not tested"
)

from .plugin_env import EXAMPLE_SRC, install_example, plugin_env, run_cli  # noqa: E402

IDW = "py:geosparse_example.backend:InverseDistance"
HOSTILE = Path(__file__).resolve().parent / "hostile_plugins.py"
NPZ = "py:geosparse_example.dataset:open_npz_folder"


def _npz_folder(root):
    root.mkdir(parents=True)
    rng = np.random.default_rng(0)
    rows, cols = np.mgrid[0:24, 0:32]
    for i in range(3):
        depth = (1.5 + 0.3 * i + 0.02 * rows + 0.01 * cols).astype(np.float32)
        rgb = rng.integers(0, 256, (24, 32, 3), dtype=np.uint8)
        np.savez(root / f"f{i}.npz", rgb=rgb, depth=depth, intrinsics=[30.0, 30.0, 16.0, 12.0])
    return root


def _records(out):
    return [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]


def _comparable(record):
    return {k: v for k, v in record.items() if not k.startswith("time_") and k != "traceback"}


@pytest.mark.slow
def test_a_plugin_gives_the_same_records_on_ray_as_locally(tmp_path):
    folder = _npz_folder(tmp_path / "frames")
    env = plugin_env(install_example(tmp_path / "site"))
    args = [
        "evaluate",
        "--dataset",
        "npz-folder",
        "--path",
        folder,
        "--k",
        "10,20",
        "--samplers",
        "uniform,geometry",
    ]
    args += [
        "--seeds",
        "0,1",
        "--no-plots",
        "--no-progress",
        "--backend",
        "idw",
        "--backend",
        f"{IDW},power=1",
    ]
    local = run_cli([*args, "--out", tmp_path / "local"], env, cwd=tmp_path)
    assert local.returncode == 0, local.stderr
    remote = run_cli(
        [*args, "--executor", "ray", "--workers", "2", "--out", tmp_path / "ray"], env, cwd=tmp_path
    )
    assert remote.returncode == 0, remote.stderr
    by_unit = {}
    for name in ("local", "ray"):
        records = _records(tmp_path / name)
        assert len(records) == 3 * 2 * 2 * 2 * 2 and {r["status"] for r in records} == {"ok"}
        by_unit[name] = {
            (r["frame"], r["k"], r["sampler"], r["seed"], r["backend"]): _comparable(r) for r in records
        }
    assert by_unit["ray"] == by_unit["local"]
    assert (tmp_path / "ray" / "summary.csv").read_text() == (tmp_path / "local" / "summary.csv").read_text()
    executor = json.loads((tmp_path / "ray" / "run.json").read_text())["executor"]
    assert executor["name"] == "ray" and sum(executor["units_by_worker"].values()) == 48


@pytest.mark.slow
def test_a_plugin_missing_on_the_workers_is_one_error_line_not_a_hang(tmp_path):
    """The driver finds the plugin (its folder put on sys.path by the script), the workers do not."""
    folder = _npz_folder(tmp_path / "frames")
    script = (
        f"import sys; sys.path.insert(0, {str(EXAMPLE_SRC)!r})\n"
        "from geosparse.cli import main\n"
        f"sys.exit(main(sys.argv[1:]))\n"
    )
    args = ["evaluate", "--dataset", "synthetic", "--frames", "2", "--dataset-option", "width=32"]
    args += ["--dataset-option", "height=24", "--k", "10", "--samplers", "uniform", "--seeds", "0"]
    args += ["--no-plots", "--no-progress", "--backend", IDW, "--executor", "ray", "--workers", "1"]
    done = subprocess.run(
        [sys.executable, "-c", script, *args, "--out", str(tmp_path / "run")],
        capture_output=True,
        text=True,
        timeout=240,
        env=plugin_env([]),
        cwd=folder,
    )
    assert done.returncode == 2, done.stderr
    last = done.stderr.strip().splitlines()[-1]
    assert last.startswith("error: a Ray worker could not start: backend 'py:geosparse_example.backend:")
    assert "no module named 'geosparse_example' in this Python" in last
    assert not (tmp_path / "run").exists()
