"""Mutation testing of the core numerics with mutmut (``make mutate``; docs/testing.md).

mutmut never mutates a decorated function: its trampoline, which picks the mutant to run,
cannot live inside a numba-compiled kernel. So this script runs mutmut on a copy of the
project (``build/mutation/``) in which the ``@numba.njit`` lines of the files listed in
``[tool.mutmut] only_mutate`` of pyproject.toml are commented out: there those kernels run
as plain Python (``numba.prange`` is ``range``), slower but with the same arithmetic, and
every one of their lines can be mutated. Kernels of other modules stay compiled. The line
numbers of the copy are those of the source, so ``mutmut show`` diffs read like the source.

Results are kept: a second run only tests mutants of functions that changed. Afterwards the
script prints the score per module; ``cd build/mutation && ../../.venv/bin/mutmut show NAME``
shows one mutant, ``mutmut browse`` all of them.

usage: python scripts/mutate.py [--max-children N] [--fresh] [--summary-only] [MUTANT_NAME ...]
"""

from __future__ import annotations

import argparse
import fnmatch
import json
import os
import re
import shutil
import subprocess
import sys
from collections import Counter
from pathlib import Path

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10: mutmut brings the toml package there
    import toml as tomllib

ROOT = Path(__file__).resolve().parents[1]
WORK = ROOT / "build" / "mutation"
#: copied into the work folder; mutmut copies them on into its own mutants/ folder
COPIED = ("src", "tests", "pyproject.toml")
JIT_LINE = re.compile(r"^(\s*)@numba\.njit\b.*$", re.MULTILINE)
#: mutmut's exit-code verdicts, folded into the columns of the summary
VERDICTS = {1: "killed", 3: "killed", 36: "timeout", -24: "timeout", 24: "timeout", 152: "timeout",
            255: "timeout", 0: "survived", 5: "no tests", 33: "no tests", None: "not checked"}


def mutation_config() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["tool"]["mutmut"]


def mutated_files(config: dict) -> list[Path]:
    """The project's .py files that match ``only_mutate``, relative to the project root."""
    found = []
    for base in config["source_paths"]:
        for path in sorted((ROOT / base).rglob("*.py")):
            rel = path.relative_to(ROOT).as_posix()
            if any(fnmatch.fnmatch(rel, pattern) for pattern in config["only_mutate"]):
                found.append(Path(rel))
    if not found:
        sys.exit(f"error: no file matches [tool.mutmut] only_mutate {config['only_mutate']}")
    return found


def sync_copy(files: list[Path]) -> None:
    """Refresh the work copy; files whose content did not change keep their mtime, so that
    mutmut retests only what changed."""
    WORK.mkdir(parents=True, exist_ok=True)
    for name in COPIED:
        source = ROOT / name
        sources = [source] if source.is_file() else [p for p in source.rglob("*") if p.is_file()
                                                       and "__pycache__" not in p.parts]
        if source.is_dir() and (WORK / name).is_dir():  # a module moved away must not linger
            kept = {p.relative_to(ROOT) for p in sources}
            for stale in [p for p in (WORK / name).rglob("*") if p.is_file() and "__pycache__" not in p.parts]:
                if stale.relative_to(WORK) not in kept:
                    stale.unlink()
        for path in sources:
            rel = path.relative_to(ROOT)
            text = path.read_bytes()
            if rel in files:
                text = JIT_LINE.sub(r"\1# numba.njit left out for mutation testing", text.decode()).encode()
            target = WORK / rel
            if target.is_file() and target.read_bytes() == text:
                continue
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(text)


def summary(files: list[Path]) -> dict:
    """{module: Counter of verdicts} from mutmut's per-file result files."""
    table = {}
    for rel in files:
        meta = WORK / "mutants" / (rel.as_posix() + ".meta")
        if not meta.is_file():
            continue
        codes = json.loads(meta.read_text())["exit_code_by_key"]
        table[rel.as_posix()] = Counter(VERDICTS.get(code, "suspicious") for code in codes.values())
    return table


def print_summary(table: dict) -> None:
    columns = ("killed", "timeout", "survived", "no tests", "not checked", "suspicious")
    print(f"{'module':42s} {'score':>6s} " + " ".join(f"{c:>11s}" for c in columns))
    total = Counter()
    for module, counts in table.items():
        total.update(counts)
        print(_row(module, counts, columns))
    print(_row("all", total, columns))


def _row(name: str, counts: Counter, columns) -> str:
    tested = counts["killed"] + counts["timeout"] + counts["survived"]
    score = f"{100 * (counts['killed'] + counts['timeout']) / tested:5.1f}%" if tested else "   -  "
    return f"{name:42s} {score:>6s} " + " ".join(f"{counts[c]:11d}" for c in columns)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--max-children", type=int, default=2, help="parallel mutant runs (default 2)")
    parser.add_argument("--fresh", action="store_true", help="forget earlier results first")
    parser.add_argument("--summary-only", action="store_true", help="print the scores of the last run")
    parser.add_argument("mutants", nargs="*", help="retest only these mutants (names or globs)")
    args = parser.parse_args()
    files = mutated_files(mutation_config())
    if not args.summary_only:
        if args.fresh and WORK.exists():
            shutil.rmtree(WORK)
        sync_copy(files)
        mutmut = Path(sys.executable).with_name("mutmut")
        env = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1"}
        command = [str(mutmut), "run", "--max-children", str(args.max_children), *args.mutants]
        code = subprocess.call(command, cwd=WORK, env=env)
        if code:
            return code
    print_summary(summary(files))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
