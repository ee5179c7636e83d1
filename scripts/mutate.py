"""Mutation testing with mutmut (``make mutate``; docs/testing.md).

The modules are mutated in groups (``[tool.mutate-groups.NAME]`` of pyproject.toml), each with
the tests that check them: a group's mutants run only its tests, and each group has its own
work copy of the project, ``build/mutation/NAME/``, with its own results. The settings of
``[tool.mutmut]`` are shared; a group's keys (``only_mutate``, the test selection, extra
``pytest_add_cli_args``, ``process_isolation``) are merged over them into the work copy's
pyproject.toml.

mutmut never mutates a decorated function (other than a static or class method). So in the
work copy the decorators of the functions and methods of the mutated files are commented out
(line numbers unchanged): ``@numba.njit`` and ``@functools.cache``/``lru_cache`` are left out
(the kernels run as plain Python, ``numba.prange`` being ``range``, with the same arithmetic;
the cached functions compute the same values uncached), every other decorator
(``@register_sampler(...)``, ``@property``) is applied again at the end of the module, to the
function that mutmut has made a trampoline. Kernels of other modules stay compiled.

Results are kept: a second run only tests mutants of functions that changed. Afterwards the
script prints the score per module; ``cd build/mutation/NAME && ../../../.venv/bin/mutmut show
MUTANT`` shows one mutant, ``mutmut browse`` all of them.

usage: python scripts/mutate.py [--group NAME ...] [--max-children N] [--fresh] [--summary-only]
                                [MUTANT_NAME ...]
"""

from __future__ import annotations

import argparse
import ast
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
BUILD = ROOT / "build" / "mutation"
#: copied into a work folder; mutmut copies them on into its own mutants/ folder
COPIED = ("src", "tests")
#: decorators left out in the work copy: the function computes the same without them
LEFT_OUT = re.compile(r"^(numba\.njit|functools\.cache|functools\.lru_cache)\b")
#: mutmut's exit-code verdicts, folded into the columns of the summary
VERDICTS = {
    1: "killed",
    3: "killed",
    36: "timeout",
    -24: "timeout",
    24: "timeout",
    152: "timeout",
    255: "timeout",
    0: "survived",
    5: "no tests",
    33: "no tests",
    None: "not checked",
}
#: a group's keys that are merged into [tool.mutmut]; pytest_add_cli_args is appended
GROUP_KEYS = (
    "only_mutate",
    "pytest_add_cli_args_test_selection",
    "pytest_add_cli_args",
    "process_isolation",
    "forkserver_warmup",
    "preload_modules",
)
PRELOAD_FILE = "mutation-preload.txt"


def project_config() -> tuple[dict, dict]:
    """``([tool.mutmut], {group: its table})`` of pyproject.toml."""
    tool = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["tool"]
    groups = tool.get("mutate-groups", {})
    for name, group in groups.items():
        unknown = set(group) - set(GROUP_KEYS)
        if unknown or "only_mutate" not in group:
            sys.exit(
                f"error: [tool.mutate-groups.{name}] needs only_mutate and takes {', '.join(GROUP_KEYS)}; "
                f"got {sorted(group)}"
            )
    return tool["mutmut"], groups


def group_config(shared: dict, group: dict) -> dict:
    """The [tool.mutmut] table of one group's work copy."""
    config = {**shared, **{k: v for k, v in group.items() if k != "pytest_add_cli_args"}}
    config["pytest_add_cli_args"] = [
        *shared.get("pytest_add_cli_args", []),
        *group.get("pytest_add_cli_args", []),
    ]
    if group.get("preload_modules"):
        config["preload_modules_file"] = PRELOAD_FILE
    return config


def mutated_files(config: dict, name: str) -> list[Path]:
    """The project's .py files that match the group's ``only_mutate``, relative to the root."""
    found = []
    for base in config["source_paths"]:
        for path in sorted((ROOT / base).rglob("*.py")):
            rel = path.relative_to(ROOT).as_posix()
            if any(fnmatch.fnmatch(rel, pattern) for pattern in config["only_mutate"]):
                found.append(Path(rel))
    if not found:
        sys.exit(f"error: no file matches only_mutate {config['only_mutate']} of group {name}")
    return found


def undecorated(source: str) -> str:
    """``source`` with the decorators of its functions and of its classes' methods commented out
    (static and class methods keep theirs); those not in :data:`LEFT_OUT` are applied again at
    the end of the module, in the order Python applies them."""
    lines = source.splitlines(keepends=True)
    again = []
    for node in ast.parse(source).body:
        owners = [("", node)] if isinstance(node, ast.FunctionDef) else []
        if isinstance(node, ast.ClassDef):
            owners = [(f"{node.name}.", item) for item in node.body if isinstance(item, ast.FunctionDef)]
        for owner, function in owners:
            texts = [ast.get_source_segment(source, d) for d in function.decorator_list]
            if not texts or set(texts) & {"staticmethod", "classmethod"}:
                continue
            for decorator, text in zip(reversed(function.decorator_list), reversed(texts), strict=True):
                for i in range(decorator.lineno - 1, decorator.end_lineno):
                    indent = lines[i][: len(lines[i]) - len(lines[i].lstrip())]
                    lines[i] = f"{indent}# (left out for mutation testing) {lines[i].lstrip()}"
                if not LEFT_OUT.match(text):
                    target = owner + function.name
                    again.append(f"{target} = {' '.join(text.split())}({target})\n")
    if again:
        lines.append("\n\n# decorators applied again after mutmut made the functions trampolines\n")
        lines.extend(again)
    return "".join(lines)


def write_if_changed(target: Path, text: bytes) -> None:
    """Files whose content did not change keep their mtime, so that mutmut retests only what
    changed."""
    if target.is_file() and target.read_bytes() == text:
        return
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_bytes(text)


def sync_copy(work: Path, files: list[Path], config: dict) -> None:
    """Refresh a group's work copy."""
    work.mkdir(parents=True, exist_ok=True)
    for name in COPIED:
        source = ROOT / name
        sources = [p for p in source.rglob("*") if p.is_file() and "__pycache__" not in p.parts]
        if (work / name).is_dir():  # a module moved away must not linger
            kept = {p.relative_to(ROOT) for p in sources}
            for stale in [
                p for p in (work / name).rglob("*") if p.is_file() and "__pycache__" not in p.parts
            ]:
                if stale.relative_to(work) not in kept:
                    stale.unlink()
        for path in sources:
            rel = path.relative_to(ROOT)
            text = path.read_bytes()
            if rel in files:
                text = undecorated(text.decode()).encode()
            write_if_changed(work / rel, text)
    write_if_changed(work / "pyproject.toml", pyproject_text(config).encode())
    if config.get("preload_modules_file"):
        write_if_changed(work / PRELOAD_FILE, "".join(f"{m}\n" for m in config["preload_modules"]).encode())


def pyproject_text(config: dict) -> str:
    """The project's pyproject.toml with the group's ``[tool.mutmut]`` in place of the shared one
    and of the groups (the rest, pytest's settings among them, is kept)."""
    kept, skipping = [], False
    for line in (ROOT / "pyproject.toml").read_text(encoding="utf-8").splitlines(keepends=True):
        if line.startswith("["):
            skipping = line.startswith(("[tool.mutmut]", "[tool.mutate-groups"))
        if not skipping:
            kept.append(line)

    def value(v):
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return ("true" if v else "false") if isinstance(v, bool) else json.dumps(v)

    table = "".join(f"{key} = {value(v)}\n" for key, v in config.items() if key != "preload_modules")
    return (
        "".join(kept).rstrip() + "\n\n# written by scripts/mutate.py for this group\n[tool.mutmut]\n" + table
    )


def module_name(path: Path, config: dict) -> str:
    """``geosparse.samplers.spatial`` for src/geosparse/samplers/spatial.py."""
    base = next(Path(b) for b in config["source_paths"] if path.is_relative_to(b))
    return ".".join(path.relative_to(base.parent).with_suffix("").parts)


def summary(work: Path, files: list[Path]) -> dict:
    """{module: Counter of verdicts} from mutmut's per-file result files."""
    table = {}
    for rel in files:
        meta = work / "mutants" / (rel.as_posix() + ".meta")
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
    parser.add_argument("--group", action="append", help="a group of [tool.mutate-groups] (default: all)")
    parser.add_argument("--max-children", type=int, default=2, help="parallel mutant runs (default 2)")
    parser.add_argument("--fresh", action="store_true", help="forget the group's earlier results first")
    parser.add_argument("--summary-only", action="store_true", help="print the scores of the last run")
    parser.add_argument(
        "mutants",
        nargs="*",
        help="retest only these mutants (names or globs that start "
        "with the module, such as geosparse.samplers.*)",
    )
    args = parser.parse_args()
    shared, groups = project_config()
    chosen = args.group or list(groups)
    if unknown := [g for g in chosen if g not in groups]:
        sys.exit(f"error: unknown group {', '.join(unknown)}; pyproject.toml defines {', '.join(groups)}")
    table = {}
    for name in chosen:
        config = group_config(shared, groups[name])
        files = mutated_files(config, name)
        work = BUILD / name
        modules = [module_name(f, config) for f in files]
        names = [
            n
            for n in args.mutants
            if any(n.startswith(m + ".") or fnmatch.fnmatch(m + ".x", n) for m in modules)
        ]
        if args.mutants and not names:
            continue
        if not args.summary_only:
            if args.fresh and work.exists():
                shutil.rmtree(work)
            sync_copy(work, files, config)
            mutmut = Path(sys.executable).with_name("mutmut")
            # A worker forked from a process that has run numba's GNU OpenMP threading layer
            # terminates at its first parallel kernel; the workqueue layer survives a fork.
            env = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1", "NUMBA_THREADING_LAYER": "workqueue"}
            command = [str(mutmut), "run", "--max-children", str(args.max_children), *names]
            print(f"== group {name}: {len(files)} files", flush=True)
            code = subprocess.call(command, cwd=work, env=env)
            if code:
                return code
        table.update(summary(work, files))
    print_summary(table)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
