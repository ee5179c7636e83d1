"""Code from outside geosparse: ``py:`` targets and installed packages' entry points.

A *target* names an object in a module, ``package.module:attr`` (imported the usual way, so
the package must be installed or on ``PYTHONPATH``) or ``path/to/file.py:attr`` (a file,
relative paths from the working directory, loaded once per process under a module name made
from its resolved path, with no ``__pycache__`` written beside it). An *entry-point group*
(``geosparse.backends``, ...) is where an installed package announces objects by name in its
metadata; :func:`entry_points` reads a group's names without importing anything,
:func:`load_entry_point` imports one.

Everything that goes wrong on the way (no such module, the module raising on import, no
such attribute) is a :class:`~geosparse.errors.PluginError` whose message names the target,
what went wrong, and how to make it importable. Nothing here knows what the objects are for;
:mod:`geosparse.registry` does.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.metadata
import importlib.util
import sys
from pathlib import Path

from .errors import GeosparseError, PluginError

__all__ = ["load_target", "entry_points", "load_entry_point", "describe_entry_point"]

_FORM = "py:package.module:factory or py:path/to/file.py:factory"


def load_target(target: str, what: str) -> object:
    """The object that ``target`` (``package.module:attr`` or ``path/file.py:attr``) names.

    ``what`` names the thing in messages (``"backend 'py:mine:make'"``). Raises
    :class:`PluginError` when the module cannot be imported or has no such attribute.
    """
    where, sep, attr = target.rpartition(":")
    if not sep or not where.strip() or not attr.strip():
        raise PluginError(f"{what}: {target!r} must look like {_FORM}")
    where, attr = where.strip(), attr.strip()
    module = _load_file(Path(where), what) if _is_file(where) else _import(where, what)
    found: object = module
    for part in attr.split("."):
        try:
            found = getattr(found, part)
        except AttributeError:
            raise PluginError(
                f"{what}: {where} has no {attr!r}; check the name after the last ':' "
                f"(it defines {_public_names(module)})"
            ) from None
    return found


def _is_file(where: str) -> bool:
    return where.endswith(".py") or "/" in where or "\\" in where


def _import(module_name: str, what: str):
    try:
        return importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name and module_name.startswith(exc.name):  # the plugin itself, not one of its imports
            raise PluginError(
                f"{what}: no module named {exc.name!r} in this Python; install the package that "
                "provides it (pip install ...), or put its folder on PYTHONPATH"
            ) from None
        raise PluginError(f"{what}: importing {module_name} failed: {_one_line(exc)}") from None
    except GeosparseError:  # a module of geosparse's own saying what it lacks (Ray not installed)
        raise
    except Exception as exc:  # the plugin's own code raised while it was imported
        raise PluginError(f"{what}: importing {module_name} failed: {_one_line(exc)}") from None


def _load_file(path: Path, what: str):
    if not path.is_file():
        raise PluginError(
            f"{what}: there is no file {path} (from {Path.cwd()}); give the path of a .py file, "
            "or a module as py:package.module:factory"
        )
    resolved = path.resolve()
    digest = hashlib.sha1(str(resolved).encode()).hexdigest()[:12]
    name = f"geosparse_plugin_{_identifier(resolved.stem)}_{digest}"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, resolved)
    if spec is None or spec.loader is None:
        raise PluginError(f"{what}: {path} cannot be loaded as a Python module; give a .py file")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # before it runs: its dataclasses and pickling look it up there
    writes_bytecode, sys.dont_write_bytecode = sys.dont_write_bytecode, True  # no __pycache__ beside it
    try:
        spec.loader.exec_module(module)
    except BaseException as exc:
        del sys.modules[name]
        if not isinstance(exc, Exception):
            raise
        raise PluginError(f"{what}: running {path} failed: {_one_line(exc)}") from None
    finally:
        sys.dont_write_bytecode = writes_bytecode
    return module


def _identifier(text: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in text)


def _public_names(module) -> str:
    """The functions and classes ``module`` defines itself (not those it imports)."""
    names = sorted(
        n
        for n, v in vars(module).items()
        if not n.startswith("_") and callable(v) and getattr(v, "__module__", None) == module.__name__
    )
    return ", ".join(names[:12]) + (", ..." if len(names) > 12 else "") if names else "nothing public"


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


# ----------------------------------------------------------------------------- entry points
def entry_points(group: str) -> dict[str, importlib.metadata.EntryPoint]:
    """Name → entry point of every installed distribution's ``group``, nothing imported.

    Where two distributions announce one name, the first found is kept (the order of
    ``sys.path``), as Python itself does for two modules of one name.
    """
    found: dict[str, importlib.metadata.EntryPoint] = {}
    for point in importlib.metadata.entry_points(group=group):
        found.setdefault(point.name, point)
    return found


def describe_entry_point(point: importlib.metadata.EntryPoint) -> str:
    """``"entry point 'name = module:attr' of distribution-1.0"`` for messages."""
    dist = getattr(point, "dist", None)
    of = f" of {dist.name} {dist.version}" if dist is not None else ""
    return f"entry point '{point.name} = {point.value}'{of}"


def load_entry_point(point: importlib.metadata.EntryPoint, what: str) -> object:
    """The object ``point`` names, imported; :class:`PluginError` when that fails."""
    try:
        return point.load()
    except Exception as exc:
        dist = getattr(point, "dist", None)
        fix = f"reinstall or uninstall {dist.name}" if dist is not None else "fix or remove the package"
        raise PluginError(
            f"{what} ({describe_entry_point(point)}) cannot be loaded: {_one_line(exc)}; {fix}"
        ) from None
