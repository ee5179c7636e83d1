"""Options of samplers and backends: ``name:key=value,...`` specifications, and option values
checked against the declaration of the function that takes them.

A sampler or completion backend declares its options as annotated keyword parameters::

    def _poisson_disk(request, rng, *, weight: Literal["uniform", "geometry"] = "uniform",
                      min_distance: Annotated[float, Range(1)] | None = None,
                      **geometry: Unpack[ReliabilityOptions]): ...

:meth:`OptionSpec.of` reads such a declaration once (when the sampler or backend is
registered); :meth:`OptionSpec.check` checks the options of a call against it: an unknown name
is an error that lists the known ones, and every value must fit its annotation.

Annotations understood (:func:`check_value`):

- ``float``: a finite number; ``int``: an integer of at most 64 bits (:data:`MAX_INTEGER`).
  Python and NumPy numbers both count; a bool is never a number. The value comes back as a
  Python ``float`` or ``int``.
- ``bool``; ``str``; any other class (an ``isinstance`` check); ``None``.
- ``Literal[...]``: one of the values; strings match regardless of case and surrounding space,
  and come back in the declared spelling.
- ``X | Y``: the first member the value fits.
- ``Annotated[T, constraint, ...]``: T, then every constraint (:class:`Range`, :data:`ODD`).
- ``object``, or no annotation: any value.
- ``**name: Unpack[T]`` with T a TypedDict or a dataclass: T's fields are options too; the
  function receives them through ``**name``.
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
import math
import numbers
import types
import typing
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Annotated, Literal, Union

import numpy as np

from .compat import UNPACK_FORMS
from .errors import ConfigError

__all__ = [
    "PLUGIN_PREFIX",
    "parse_spec",
    "format_spec",
    "parse_value",
    "Range",
    "POSITIVE",
    "ODD",
    "OptionSpec",
    "check_value",
    "check_number",
    "check_fields",
    "field_annotations",
]


# ----------------------------------------------------------------------------- specifications
def parse_value(text: str):
    """Turn an option value into a bool, int, float, None or (otherwise) str."""
    low = text.strip().lower()
    if low in ("true", "yes", "on"):
        return True
    if low in ("false", "no", "off"):
        return False
    if low in ("none", "null"):
        return None
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    return text.strip()


#: The prefix of a specification that names code from outside geosparse:
#: ``py:package.module:factory`` or ``py:path/to/file.py:factory`` (:mod:`geosparse.plugins`).
PLUGIN_PREFIX = "py:"


def parse_spec(spec: str) -> tuple[str, dict]:
    """Split ``"geometry:beta=4,window=7"`` into ``("geometry", {"beta": 4, "window": 7})``.

    A name that starts with ``py:`` holds colons itself (``py:package.module:factory``): its
    options follow the first comma, ``"py:pkg.mod:make,scale=2"`` → ``("py:pkg.mod:make",
    {"scale": 2})``.
    """
    text = spec.strip()
    if not text:
        raise ConfigError("empty specification; give a name such as 'geometry' or 'uniform:'")
    if text.startswith(PLUGIN_PREFIX):
        name, _, rest = text.partition(",")
    else:
        name, _, rest = text.partition(":")
    options: dict = {}
    for item in filter(None, (p.strip() for p in rest.split(","))):
        key, eq, value = item.partition("=")
        if not eq or not key.strip():
            raise ConfigError(f"option {item!r} in {spec!r} must look like key=value")
        options[key.strip().replace("-", "_")] = parse_value(value)
    return name.strip(), options


def format_spec(name: str, options: dict) -> str:
    """Inverse of :func:`parse_spec`, with the options in sorted order."""
    if not options:
        return name
    separator = "," if name.startswith(PLUGIN_PREFIX) else ":"
    return name + separator + ",".join(f"{k}={options[k]}" for k in sorted(options))


# ----------------------------------------------------------------------------- constraints
@dataclass(frozen=True)
class Range:
    """A number between ``low`` and ``high``, both included (``open_low``: low excluded)."""

    low: float = -math.inf
    high: float = math.inf
    open_low: bool = False

    def admits(self, value) -> bool:
        above = self.low < value if self.open_low else self.low <= value
        return above and value <= self.high

    def __str__(self) -> str:
        if self.high == math.inf:
            return f"{'>' if self.open_low else '>='} {self.low:g}"
        if self.low == -math.inf:
            return f"<= {self.high:g}"
        return f"in {'(' if self.open_low else '['}{self.low:g}, {self.high:g}]"


@dataclass(frozen=True)
class _Odd:
    """An odd integer."""

    def admits(self, value) -> bool:
        return value % 2 == 1

    def __str__(self) -> str:
        return "odd"


#: A number > 0.
POSITIVE = Range(0.0, open_low=True)
#: An odd integer (a window with a centre pixel).
ODD = _Odd()


# ----------------------------------------------------------------------------- values
class _Rejected:
    """Marker: the value does not fit the annotation."""


_REJECTED = _Rejected()


def _is_number(value) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def _any(value):
    return value


def _none(value):
    return None if value is None else _REJECTED


def _bool(value):
    return bool(value) if isinstance(value, (bool, np.bool_)) else _REJECTED


#: The largest integer an option takes: beyond a signed 64-bit integer NumPy, numba and torch
#: overflow, so such a value is refused here rather than failing later with an OverflowError.
MAX_INTEGER = 2**63 - 1


def _int(value):
    if type(value) is int:  # the common case, without the slower ABC checks
        return value if -MAX_INTEGER <= value <= MAX_INTEGER else _REJECTED
    if isinstance(value, numbers.Integral) and _is_number(value) and -MAX_INTEGER <= value <= MAX_INTEGER:
        return int(value)
    return _REJECTED


def _float(value):
    if type(value) is float or type(value) is int:
        return float(value) if math.isfinite(value) else _REJECTED
    return float(value) if _is_number(value) and math.isfinite(value) else _REJECTED


def _checker(annotation) -> Callable:
    """A function that returns its argument as ``annotation`` wants it, or ``_REJECTED``;
    built once per annotation."""
    try:
        return _cached_checker(annotation)
    except TypeError:  # an unhashable annotation: build it afresh
        return _build_checker(annotation)


def _build_checker(annotation) -> Callable:
    origin = typing.get_origin(annotation)
    if annotation is object or annotation is typing.Any or annotation is inspect.Parameter.empty:
        return _any
    if origin is Annotated:
        base, *constraints = typing.get_args(annotation)
        convert = _checker(base)

        def constrained(value):
            converted = convert(value)
            if converted is _REJECTED:
                return _REJECTED
            for constraint in constraints:
                if not constraint.admits(converted):
                    return _REJECTED
            return converted

        return constrained
    if origin is Union or origin is types.UnionType:
        members = [_checker(m) for m in typing.get_args(annotation)]

        def first_fit(value):
            for convert in members:
                converted = convert(value)
                if converted is not _REJECTED:
                    return converted
            return _REJECTED

        return first_fit
    if origin is Literal:
        choices = typing.get_args(annotation)

        def one_of(value):
            for choice in choices:
                if isinstance(choice, str) and isinstance(value, str):
                    if choice.lower() == value.strip().lower():
                        return choice
                elif type(choice) is type(value) and choice == value:
                    return choice
            return _REJECTED

        return one_of
    simple = {None: _none, type(None): _none, bool: _bool, int: _int, float: _float}
    if annotation in simple:
        return simple[annotation]
    if isinstance(annotation, type):
        return lambda value: value if isinstance(value, annotation) else _REJECTED
    raise TypeError(f"option annotation {annotation!r} is not one geosparse.options understands")


_cached_checker = functools.lru_cache(maxsize=None)(_build_checker)


def describe(annotation) -> str:
    """What a value of ``annotation`` must be, in words (``"a finite number >= 1"``)."""
    origin = typing.get_origin(annotation)
    if origin is Annotated:
        base, *constraints = typing.get_args(annotation)
        if base is int and constraints in ([Range(1)], [POSITIVE]):
            return "a positive integer"
        adjectives = " ".join(str(c) for c in constraints if not isinstance(c, Range))
        bounds = " ".join(str(c) for c in constraints if isinstance(c, Range))
        noun = describe(base)
        if adjectives:
            rest = noun.partition(" ")[2]
            noun = f"{'an' if adjectives[0] in 'aeiou' else 'a'} {adjectives} {rest}"
        return f"{noun} {bounds}".strip()
    if origin is Union or origin is types.UnionType:
        members = [describe(m) for m in typing.get_args(annotation)]
        return ", ".join(members[:-1]) + " or " + members[-1]
    if origin is Literal:
        choices = ", ".join(repr(c) for c in typing.get_args(annotation))
        return choices if len(typing.get_args(annotation)) == 1 else f"one of {choices}"
    names = {
        bool: "true or false",
        int: "an integer",
        float: "a finite number",
        str: "a string",
        type(None): "none",
        None: "none",
    }
    if annotation in names:
        return names[annotation]
    return f"a {getattr(annotation, '__name__', annotation)}"


@dataclass(frozen=True)
class _Declared:
    """An annotation and its checker, built once."""

    annotation: object
    convert: Callable

    @classmethod
    def of(cls, annotation) -> _Declared:
        try:
            return _cached_declared(annotation)
        except TypeError:  # an unhashable annotation: build it afresh
            return cls(annotation, _build_checker(annotation))

    def check(self, value, name: str, owner: str = ""):
        converted = self.convert(value)
        if converted is _REJECTED:
            what = f"option {name} of {owner}" if owner else name
            raise ConfigError(f"{what} must be {describe(self.annotation)}, got {value!r}")
        return converted


def check_value(value, annotation, name: str, owner: str = ""):
    """``value`` checked against ``annotation`` (see the module notes) and converted.

    Raises :class:`ConfigError` ``"option NAME of OWNER must be ..., got VALUE"``.
    """
    return _Declared.of(annotation).check(value, name, owner)


@functools.cache
def _cached_declared(annotation) -> _Declared:
    return _Declared(annotation, _checker(annotation))


def check_number(value, name: str, bounds: Range = Range(), *, integer: bool = False) -> float | int:
    """A finite number (an integer with ``integer``) within ``bounds``, as a Python number."""
    return _number(int if integer else float, bounds).check(value, name)


@functools.cache
def _number(kind: type, bounds: Range) -> _Declared:
    return _Declared.of(Annotated[kind, bounds])


# ----------------------------------------------------------------------------- declarations
@functools.cache
def field_annotations(cls: type) -> dict[str, object]:
    """{field: annotation} of a dataclass's init fields, or of a TypedDict's keys, in order."""
    hints = typing.get_type_hints(cls, include_extras=True)
    if typing.is_typeddict(cls):
        return hints
    return {f.name: hints[f.name] for f in dataclasses.fields(cls) if f.init}


@functools.cache
def _declared_fields(cls: type) -> dict[str, _Declared]:
    return {name: _Declared.of(annotation) for name, annotation in field_annotations(cls).items()}


def check_fields(instance, owner: str = "") -> None:
    """Check (and convert in place) every field of a dataclass instance against its annotation;
    for ``__post_init__``."""
    for name, declared in _declared_fields(type(instance)).items():
        object.__setattr__(instance, name, declared.check(getattr(instance, name), name, owner))


@dataclass(frozen=True)
class OptionSpec:
    """The options a sampler or backend declares, by name in declaration order.

    ``owner`` names the declaring thing in messages (``"sampler 'geometry'"``).
    """

    owner: str
    options: Mapping[str, _Declared]
    #: The declared default of each option that has one (a parameter's default, a dataclass
    #: field's, or a TypedDict's ``__option_defaults__``).
    defaults: Mapping[str, object] = dataclasses.field(default_factory=dict)

    @classmethod
    def of(cls, fn: Callable, owner: str, *, skip: int = 0) -> OptionSpec:
        """The options of ``fn`` (a function or class): its parameters after the first ``skip``.

        A ``**name`` parameter must be annotated ``Unpack[T]`` (T a TypedDict or dataclass):
        options are declared, never passed on unseen. Raises TypeError otherwise.
        """
        parameters = list(inspect.signature(fn).parameters.values())[skip:]
        hints = _type_hints(fn)
        annotations: dict[str, object] = {}
        defaults: dict[str, object] = {}
        for parameter in parameters:
            hint = hints.get(parameter.name, object)
            if parameter.kind is inspect.Parameter.VAR_KEYWORD:
                annotations.update(_unpacked(hint, owner, parameter.name))
                defaults.update(_unpacked_defaults(hint))
            elif parameter.kind is not inspect.Parameter.VAR_POSITIONAL:
                annotations[parameter.name] = hint
                if parameter.default is not inspect.Parameter.empty:
                    defaults[parameter.name] = parameter.default
        declared = {name: _Declared.of(annotation) for name, annotation in annotations.items()}
        return cls(owner, declared, {k: v for k, v in defaults.items() if k in declared})

    def explicit(self, options: Mapping) -> dict:
        """The checked ``options`` less those equal to their declared default: what makes a
        spec differ from the plain name (``geometry:beta=1`` is ``geometry``)."""
        checked = self.check(options)
        return {
            name: value
            for name, value in checked.items()
            if not (name in self.defaults and _same_value(value, self.defaults[name]))
        }

    def check(self, options: Mapping) -> dict:
        """``options`` with every value checked and converted; ConfigError for an unknown name."""
        for name in options:
            if name not in self.options:
                known = ", ".join(self.options)
                listing = f"options are {known}" if known else "it takes no options"
                raise ConfigError(f"unknown option {name} for {self.owner}; {listing}")
        return {name: self.options[name].check(value, name, self.owner) for name, value in options.items()}


def _same_value(value, default) -> bool:
    """Whether an option's value is its default (``1`` and ``1.0`` are; ``True`` and ``1`` not)."""
    if _is_number(value) and _is_number(default):
        return float(value) == float(default)
    try:
        return type(value) is type(default) and bool(value == default)
    except (TypeError, ValueError):  # an array compared element-wise, say
        return False


def _unpacked_defaults(hint) -> dict[str, object]:
    declared = typing.get_args(hint)[0] if typing.get_origin(hint) in UNPACK_FORMS else None
    if dataclasses.is_dataclass(declared):
        return {
            f.name: f.default
            for f in dataclasses.fields(declared)
            if f.init and f.default is not dataclasses.MISSING
        }
    return dict(getattr(declared, "__option_defaults__", {}))


def _type_hints(fn: Callable) -> dict:
    if isinstance(fn, type) and not dataclasses.is_dataclass(fn):
        fn = fn.__init__
    try:
        return typing.get_type_hints(fn, include_extras=True)
    except TypeError:  # a slot wrapper such as object.__init__ has no annotations
        return {}


def _unpacked(hint, owner: str, name: str) -> dict[str, object]:
    declared = typing.get_args(hint)[0] if typing.get_origin(hint) in UNPACK_FORMS else None
    if declared is None or not (typing.is_typeddict(declared) or dataclasses.is_dataclass(declared)):
        raise TypeError(
            f"{owner}: declare the options that **{name} takes, as **{name}: Unpack[T] with T a "
            "TypedDict or dataclass"
        )
    return field_annotations(declared)
