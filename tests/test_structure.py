"""The package's imports flow one way: no cycle between its modules, not even through an import
inside a function, and the registries import none of the modules that register into them."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

SOURCE = Path(__file__).resolve().parents[1] / "src" / "geosparse"


def _module_name(path: Path) -> str:
    parts = ["geosparse", *path.relative_to(SOURCE).with_suffix("").parts]
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(SOURCE.rglob("*.py"))}


def _imports(name: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """The geosparse modules that ``name`` imports anywhere in its file (functions included),
    each as written: ``from .registry import x`` is the registry, ``from . import spatial`` the
    module spatial, ``from .. import errors`` the module errors, ``from ..completion import f``
    the package."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                target = f"{base}.{node.module}" if node.module else base
            else:
                target = node.module or ""
            submodules = {f"{target}.{alias.name}" for alias in node.names} & modules.keys()
            found |= submodules or {target}
    return {m for m in found if m in modules and m != name}


def _graph() -> dict[str, set[str]]:
    modules = _modules()
    return {name: _imports(name, path, modules) for name, path in modules.items()}


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle of ``graph``, as a list of modules from and back to the first, or None."""
    state: dict[str, str] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = "open"
        stack.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == "open":
                return stack[stack.index(nxt) :] + [nxt]
            if nxt not in state and (found := visit(nxt)):
                return found
        state[node] = "done"
        stack.pop()
        return None

    for node in sorted(graph):
        if node not in state and (found := visit(node)):
            return found
    return None


def test_the_cycle_finder_sees_a_cycle_through_a_function():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": set()}) is None


def test_the_graph_holds_imports_inside_functions():
    graph = _graph()
    # marigold imports its guidance module (torch) only when the backend is built
    assert "geosparse.completion.marigold_guidance" in graph["geosparse.completion.marigold"]
    assert "geosparse.completion.registry" in graph["geosparse.completion.colorization"]


def test_no_import_cycle_in_the_package():
    cycle = _cycle(_graph())
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


@pytest.mark.parametrize("package", ["samplers", "completion"])
def test_a_registry_imports_nothing_of_its_package(package):
    registry = f"geosparse.{package}.registry"
    inside = {m for m in _graph()[registry] if m.startswith(f"geosparse.{package}")}
    assert inside == set(), f"{registry} imports {sorted(inside)}"


def test_the_completion_package_loads_no_torch():
    code = (
        "import sys, geosparse.completion as c\n"
        "assert 'marigold-dc' in c.available_backends(), c.available_backends()\n"
        "print(sorted(m for m in ('torch', 'diffusers', 'transformers', 'ray') if m in sys.modules))"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "[]", result.stdout


#: The most lines a module may have (docs/development.md).
MAX_LINES = 600
TESTS = Path(__file__).resolve().parent


#: Modules over the limit whose split is under way elsewhere (issue 23 splits the training loop);
#: an entry must go once its module is split.
BEING_SPLIT: set[str] = set()


def test_no_module_is_over_the_line_limit():
    lines = {name: len(path.read_text().splitlines()) for name, path in _modules().items()}
    long = {name: n for name, n in lines.items() if n > MAX_LINES and name not in BEING_SPLIT}
    assert long == {}, f"modules over {MAX_LINES} lines: {long}"
    done = {name for name in BEING_SPLIT if lines.get(name, 0) <= MAX_LINES}
    assert done == set(), f"{sorted(done)} are split now: take them out of BEING_SPLIT"


def _private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def private_reach_ins(path: Path, package: str) -> list[str]:
    """The places where the file at ``path`` (in ``package``) uses another geosparse module's
    private name: ``from m import _x``, an import of a private module of another package, or
    ``m._x`` on a module it imported (``import geosparse.m as m``, ``from geosparse import m``)."""
    tree = ast.parse(path.read_text(), str(path))
    found: list[str] = []
    modules: set[str] = set()  # local names bound to imported geosparse modules (or packages)
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                target = f"{base}.{node.module}" if node.module else base
            else:
                target = node.module or ""
            if target.split(".")[0] != "geosparse":
                continue
            parts = target.split(".")
            for i, part in enumerate(parts):
                owner = ".".join(parts[:i])
                if _private(part) and not (package == owner or package.startswith(owner + ".")):
                    found.append(f"line {node.lineno}: private module {target}")
            for alias in node.names:
                if _private(alias.name):
                    found.append(f"line {node.lineno}: from {target} import {alias.name}")
                else:
                    modules.add(alias.asname or alias.name)
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] == "geosparse":
                    modules.add(alias.asname or alias.name.split(".")[0])
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and _private(node.attr):
            value = node.value
            while isinstance(value, ast.Attribute):
                value = value.value
            if isinstance(value, ast.Name) and value.id in modules:
                found.append(f"line {node.lineno}: {ast.unparse(node)}")
    return sorted(found, key=lambda hit: int(hit.split()[1].rstrip(":")))


def test_the_reach_in_finder_sees_each_kind(tmp_path):
    code = (
        "from geosparse.evaluation.runner import _open, select_frames\n"
        "from ..torch._checks import as_depth_batch\n"
        "from ._own import helper\n"
        "from geosparse.completion import multigrid as mg\n"
        "import geosparse as gs\n"
        "mg._residual(1)\n"
        "gs.evaluation.runner._MEASURES\n"
        "obj._field\n"
    )
    path = tmp_path / "m.py"
    path.write_text(code)
    found = private_reach_ins(path, "geosparse.cli")
    assert found == [
        "line 1: from geosparse.evaluation.runner import _open",
        "line 2: private module geosparse.torch._checks",
        "line 6: mg._residual",
        "line 7: gs.evaluation.runner._MEASURES",
    ], found
    # a private module of one's own package (torch._checks from inside geosparse.torch) is its own
    assert [hit[:6] for hit in private_reach_ins(path, "geosparse.torch")] == ["line 1", "line 6", "line 7"]


def test_no_module_uses_another_modules_private_names():
    found = {}
    for name, path in _modules().items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        if hits := private_reach_ins(path, package):
            found[name] = hits
    assert found == {}, found


def test_the_tests_use_no_private_name_of_the_package():
    found = {}
    for path in sorted(TESTS.glob("*.py")):
        if hits := private_reach_ins(path, "tests"):
            found[path.name] = hits
    assert found == {}, found


#: The front door: the namespaces whose ``__all__`` is the public API (docs/development.md).
FRONT_DOOR = [
    "geosparse",
    "geosparse.geometry",
    "geosparse.samplers",
    "geosparse.completion",
    "geosparse.datasets",
    "geosparse.evaluation",
    "geosparse.torch",
]


def _unannotated(fn, label: str) -> list[str]:
    """``label(param)`` for each parameter of ``fn`` without an annotation, ``label -> ?`` for a
    missing return annotation (``__init__`` excepted)."""
    import inspect

    annotations = getattr(fn, "__annotations__", {})
    found = [
        f"{label}({name})"
        for name in inspect.signature(fn).parameters
        if name not in ("self", "cls") and name not in annotations
    ]
    if "return" not in annotations and fn.__name__ != "__init__":
        found.append(f"{label} -> ?")
    return found


def _front_door_gaps(module_name: str) -> list[str]:
    import dataclasses
    import importlib
    import inspect
    from typing import Protocol

    module = importlib.import_module(module_name)
    gaps: list[str] = []
    for name in module.__all__:
        obj = getattr(module, name)
        label = f"{module_name}.{name}"
        if inspect.isclass(obj) and obj.__module__.startswith("geosparse"):
            protocol = Protocol in obj.__mro__
            for attr, member in vars(obj).items():
                if attr.startswith("_") and attr != "__init__":
                    continue
                if attr == "__init__" and (protocol or dataclasses.is_dataclass(obj)):
                    continue  # written by typing or dataclasses from the annotated fields
                member = member.fget if isinstance(member, property) else member
                member = member.__func__ if isinstance(member, (staticmethod, classmethod)) else member
                if inspect.isfunction(member):
                    gaps += _unannotated(member, f"{label}.{attr}")
        elif inspect.isfunction(obj):
            gaps += _unannotated(obj, label)
    return gaps


@pytest.mark.parametrize("module_name", FRONT_DOOR)
def test_the_front_door_is_annotated(module_name):
    if module_name == "geosparse.torch":
        pytest.importorskip("torch")
    assert _front_door_gaps(module_name) == []


def test_the_annotation_check_sees_a_gap():
    def documented(depth, k: int = 1):
        return depth

    assert _unannotated(documented, "f") == ["f(depth)", "f -> ?"]
