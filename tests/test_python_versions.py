"""The Python versions the project declares are the ones its code can run on."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: Names the oldest supported Python (3.10) lacks, and where they come from instead.
NEWER = {
    r"^\s*from typing import [^\n]*\b(Unpack|Self|Never|LiteralString|NotRequired|Required|assert_never)\b": (
        "geosparse.compat (typing_extensions on 3.10)"
    ),
    r"^\s*import tomllib\b(?![^\n]*#)": "a fallback to tomli (tests/plugin_env.py)",
    r"\bStrEnum\b|\bExceptionGroup\b|\.add_note\(|datetime\.UTC\b|\bTaskGroup\b": "an older equivalent",
}


def test_no_module_uses_what_python_3_10_lacks():
    problems = []
    for path in sorted(p for p in (ROOT / "src").rglob("*.py") if p.name != "compat.py"):
        text = path.read_text()
        for pattern, instead in NEWER.items():
            for match in re.finditer(pattern, text, re.M):
                line = text[: match.start()].count("\n") + 1
                problems.append(f"{path.relative_to(ROOT)}:{line}: {match.group(0).strip()} (use {instead})")
    assert not problems, "\n".join(problems)


def test_declared_versions_agree():
    pyproject = (ROOT / "pyproject.toml").read_text()
    makefile = (ROOT / "Makefile").read_text()
    lowest = re.search(r'requires-python = ">=(\d+\.\d+)"', pyproject).group(1)
    listed = re.findall(r'"Programming Language :: Python :: (3\.\d+)"', pyproject)
    assert listed[0] == lowest == re.search(r"PYTHON_OLDEST \?= (\S+)", makefile).group(1)
    assert listed[-1] == re.search(r"PYTHON_NEWEST \?= (\S+)", makefile).group(1)
    readme = (ROOT / "README.md").read_text()
    assert f"Supported Python: {', '.join(listed[:-1])} and {listed[-1]}" in readme
