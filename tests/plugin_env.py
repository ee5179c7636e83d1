"""The example plugin (examples/plugin) made importable and "installed" without pip.

:func:`install_example` writes the distribution metadata that pip would write,
``geosparse_example-0.1.0.dist-info`` with the ``entry_points.txt`` built from the example's own
``pyproject.toml``, into a folder; with that folder and the example's ``src`` on the path,
``importlib.metadata`` finds the entry points exactly as for an installed package.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

try:
    import tomllib
except ImportError:  # Python 3.10: the same parser as the tomli package (scripts/test_python.sh installs it)
    import tomli as tomllib

REPO = Path(__file__).resolve().parents[1]
EXAMPLE = REPO / "examples" / "plugin"
EXAMPLE_SRC = EXAMPLE / "src"


def install_example(site: Path) -> list[Path]:
    """Write the example's dist-info into ``site``; the folders to put on the path."""
    project = tomllib.loads((EXAMPLE / "pyproject.toml").read_text())["project"]
    info = site / f"{project['name'].replace('-', '_')}-{project['version']}.dist-info"
    info.mkdir(parents=True, exist_ok=True)
    (info / "METADATA").write_text(
        f"Metadata-Version: 2.1\nName: {project['name']}\nVersion: {project['version']}\n"
    )
    groups = project["entry-points"]
    (info / "entry_points.txt").write_text(
        "".join(
            f"[{group}]\n" + "".join(f"{name} = {target}\n" for name, target in points.items()) + "\n"
            for group, points in groups.items()
        )
    )
    return [EXAMPLE_SRC, site]


def plugin_env(paths, extra: dict | None = None) -> dict:
    """The environment of a subprocess that sees geosparse of this tree and ``paths``."""
    env = dict(os.environ, **(extra or {}))
    env["PYTHONPATH"] = os.pathsep.join([str(REPO / "src"), *map(str, paths)])
    return env


def run_cli(args, env, cwd=None, timeout=300):
    """``python -m geosparse ARGS`` in a subprocess; the CompletedProcess."""
    return subprocess.run(
        [sys.executable, "-m", "geosparse", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
        cwd=cwd,
    )
