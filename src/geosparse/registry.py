"""One registry for every kind of named, pluggable thing: samplers, completion backends,
datasets, protocols, executors.

A :class:`Registry` maps a name to a *factory* (a function or class) whose annotated keyword
parameters, after the first ``skip`` positional ones, are its options
(:class:`~geosparse.options.OptionSpec`). Each kind is one instance, made where the kind is
defined (``BACKENDS = Registry("backend", title="completion backend", group="geosparse.backends")``)
and filled by the modules that define its members (``@BACKENDS.register("nearest")``).

A name is found, in this order, among

- the members registered in this process (the built-in ones, and any that a program
  registers itself);
- *lazy* members, registered as a target ``"module:attr"`` that is imported only when the
  member is used (the Ray executor, so that listing executors does not load Ray);
- the entry points of the registry's ``group`` that installed packages announce: read once,
  when a name is first looked up or listed (names only), each imported when it is first used;
- ``py:package.module:factory`` or ``py:path/to/file.py:factory``: code that is not installed
  at all (:mod:`geosparse.plugins`).

Whatever its source, a member's options are checked the same way (:meth:`Registry.check`),
and a member from outside geosparse that cannot be imported, does not declare its options in a
form :mod:`geosparse.options` reads, or raises when it is called, gives one
:class:`~geosparse.errors.PluginError` that says which member, from where, and what went wrong.
"""

from __future__ import annotations

import importlib.metadata
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from .errors import GeosparseError, PluginError, UnknownNameError
from .options import PLUGIN_PREFIX, OptionSpec, format_spec, parse_spec
from .plugins import describe_entry_point, entry_points, load_entry_point, load_target

__all__ = ["Registry", "Member", "BUILT_IN"]

#: ``Member.origin`` of a member registered in this process.
BUILT_IN = "built-in"


@dataclass(frozen=True)
class Member:
    """One registered thing.

    name : what it is looked up by; factory : the function or class; options : its declared
    options; meta : the kind's other facts about it (a sampler's ``values_from``); origin :
    :data:`BUILT_IN`, the entry point it came from, or its ``py:`` target.
    """

    name: str
    factory: Callable
    options: OptionSpec
    meta: Mapping[str, Any] = field(default_factory=dict)
    origin: str = BUILT_IN
    what: str = ""

    @property
    def external(self) -> bool:
        return self.origin != BUILT_IN

    def __call__(self, *args, **options):
        """``factory(*args, **options)``; a member from outside geosparse that raises anything
        but a :class:`~geosparse.errors.GeosparseError` raises :class:`PluginError` instead."""
        if not self.external:
            return self.factory(*args, **options)
        try:
            return self.factory(*args, **options)
        except GeosparseError:
            raise
        except Exception as exc:
            text = " ".join(str(exc).split())
            raise PluginError(
                f"{self.what} ({self.origin}) raised {type(exc).__name__}" + (f": {text}" if text else "")
            ) from exc


class Registry:
    """Names → :class:`Member` of one kind (see the module notes).

    kind : the word for a member in messages (``"backend"``: "option x of backend 'nearest'");
    title : the longer one for an unknown name (``"completion backend"``; default ``kind``);
    group : the entry-point group of installed plugins (None: none are read);
    skip : positional parameters of a factory before its options (a sampler's request, rng);
    meta : the kind's other facts with their defaults (``{"values_from": "depth"}``); a member
    from outside geosparse gives them as attributes of its factory of the same names.
    """

    def __init__(
        self,
        kind: str,
        *,
        title: str | None = None,
        group: str | None = None,
        skip: int = 0,
        meta: Mapping[str, Any] | None = None,
    ):
        self.kind, self.title, self.group, self.skip = kind, title or kind, group, skip
        self._meta_defaults = dict(meta or {})
        self._members: dict[str, Member] = {}
        self._lazy: dict[str, tuple[str, dict]] = {}
        self._points: dict[str, importlib.metadata.EntryPoint] | None = None
        self._loaded: dict[str, Member] = {}

    def __repr__(self) -> str:
        return f"Registry({self.kind!r}, group={self.group!r}, {len(self._members)} registered)"

    # ------------------------------------------------------------------ filling
    def register(self, name: str, factory: Callable | None = None, **meta):
        """Register ``factory`` as ``name`` (or, without ``factory``, a decorator that does).

        ``meta`` are the kind's facts about it (keys among the registry's ``meta``). Raises
        TypeError when the factory's options are not declared in a form
        :mod:`geosparse.options` reads.
        """

        def decorate(fn: Callable) -> Callable:
            self._members[name] = self._member(name, fn, self._meta(meta), BUILT_IN)
            self._loaded.pop(name, None)
            return fn

        return decorate if factory is None else decorate(factory)

    def unregister(self, name: str) -> None:
        """Remove a member registered in this process (a test's or a notebook's own)."""
        self._members.pop(name, None)
        self._loaded.pop(name, None)

    def register_lazy(self, name: str, target: str, **meta) -> None:
        """Register ``target`` (``"module:attr"``) as ``name``, imported when first used."""
        self._lazy[name] = (target, self._meta(meta))

    def refresh(self) -> None:
        """Read the entry points again and forget the members loaded from outside geosparse
        (for a process that installed a plugin after it first looked one up)."""
        self._points, self._loaded = None, {}

    def _meta(self, given: Mapping[str, Any]) -> dict:
        unknown = set(given) - set(self._meta_defaults)
        if unknown:
            raise TypeError(f"{self.kind} registrations take no {sorted(unknown)}")
        return {**self._meta_defaults, **given}

    # ------------------------------------------------------------------ looking up
    def names(self) -> list[str]:
        """Every name this registry knows, sorted (installed plugins' included, none imported)."""
        return sorted(self._members.keys() | self._lazy.keys() | self._entry_points().keys())

    def __contains__(self, name: str) -> bool:
        return name in self._members or name in self._lazy or name in self._entry_points()

    def describe(self) -> str:
        """The names for a ``--help`` text: ``"a, b, c, or py:module:factory"``."""
        return ", ".join(self.names()) + f", or {PLUGIN_PREFIX}module:factory"

    def member(self, name: str) -> Member:
        """The member called ``name`` (imported on first use when it comes from outside).

        Raises :class:`~geosparse.errors.UnknownNameError` for a name nobody registered and
        :class:`PluginError` for one that cannot be loaded.
        """
        if not isinstance(name, str):
            raise UnknownNameError(
                f"{self.title} names are strings, got {name!r}; choose one of {self.describe()}"
            )
        if name in self._members:
            return self._members[name]
        if name in self._lazy:  # resolved on every use: its module's import is cached by Python itself
            return self._load(name)
        if name not in self._loaded:
            self._loaded[name] = self._load(name)
        return self._loaded[name]

    def _load(self, name: str) -> Member:
        what = self._what(name)
        if name.startswith(PLUGIN_PREFIX):
            target = name[len(PLUGIN_PREFIX) :]
            return self._external(name, load_target(target, what), {}, name)
        if name in self._lazy:
            target, meta = self._lazy[name]
            return self._member(name, load_target(target, what), meta, BUILT_IN)
        point = self._entry_points().get(name)
        if point is None:
            raise UnknownNameError(
                f"unknown {self.title} {name!r}; choose one of {', '.join(self.names())}, "
                f"or name your own as {PLUGIN_PREFIX}package.module:factory"
            )
        return self._external(name, load_entry_point(point, what), {}, describe_entry_point(point))

    def _external(self, name: str, factory, meta: dict, origin: str) -> Member:
        what = self._what(name)
        if not callable(factory):
            raise PluginError(f"{what} ({origin}) is a {type(factory).__name__}, not a function or class")
        given = {key: getattr(factory, key) for key in self._meta_defaults if hasattr(factory, key)}
        try:
            return self._member(name, factory, {**self._meta(meta), **given}, origin)
        except (TypeError, ValueError) as exc:  # options declared in a form geosparse cannot read
            raise PluginError(f"{what} ({origin}) cannot be used: {exc}") from None

    def _member(self, name: str, factory, meta: dict, origin: str) -> Member:
        what = self._what(name)
        return Member(name, factory, OptionSpec.of(factory, what, skip=self.skip), meta, origin, what)

    def _entry_points(self) -> dict:
        if self._points is None:
            self._points = {} if self.group is None else entry_points(self.group)
        return self._points

    def _what(self, name: str) -> str:
        return f"{self.kind} {name!r}"

    # ------------------------------------------------------------------ specs
    def check(self, spec: str, **options) -> tuple[str, dict]:
        """``(name, options)`` of ``"name:key=value,..."`` (keyword ``options`` merged over
        the spec's) with every option checked against the member's declaration; nothing is
        built. Raises :class:`~geosparse.errors.ConfigError` (its subclasses
        :class:`UnknownNameError`, :class:`PluginError`) for what cannot be used."""
        name, spec_options = parse_spec(str(spec))
        return name, self.member(name).options.check({**spec_options, **options})

    def canonical(self, spec: str) -> str:
        """``spec`` in one spelling: its checked options that differ from their declared
        defaults, sorted (``"geometry: window=5, beta=1"`` is ``"geometry"``)."""
        name, spec_options = parse_spec(str(spec))
        kept = self.member(name).options.explicit(spec_options)
        return format_spec(name, {key: spec_options[key] for key in kept})  # as the user spelled them

    def build(self, spec: str, **options):
        """The member of ``spec`` called with its checked options: ``factory(**options)``."""
        name, checked = self.check(spec, **options)
        return self.member(name)(**checked)
