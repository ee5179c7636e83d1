"""One vocabulary of flags for every command (tests/test_cli_vocabulary.py walks the parsers).

- Lists are repeatable flags in the singular: ``--sampler``, ``--backend``, ``--k``, ``--seeds``
  and ``--protocol`` may be given several times, and each value may itself be a list (``,``
  or ``;`` separated, the older forms); the plural spellings (``--samplers``, ``--backends``,
  ``--protocols``) are accepted as aliases of the same flag.
- Where a command takes one thing (``sample --sampler``, ``complete --backend``), the same name
  takes one value, and repeating it is an error rather than a silent choice of the last.
- The same thing has the same name everywhere: ``--k`` (sparse points), ``--seeds`` (sampling
  seeds), ``--seed`` (one seed), ``--out``, ``--depth-scale``, ``--intrinsics``.
"""

from __future__ import annotations

import argparse

from ..limits import MAX_COUNT
from .common import counts, seeds

__all__ = [
    "PLURALS",
    "add_list_flag",
    "add_single_flag",
    "split_specs",
    "numbers",
    "seed_list",
    "words",
]

#: The repeatable flags and the plural spellings accepted for them.
PLURALS = {"--sampler": "--samplers", "--backend": "--backends", "--protocol": "--protocols"}


def add_list_flag(parser, flag: str, *, help: str, metavar: str = "SPEC", **kwargs) -> argparse.Action:
    """A repeatable ``flag`` (its plural in :data:`PLURALS` as an alias), collected in a list."""
    names = [flag] + ([PLURALS[flag]] if flag in PLURALS else [])
    return parser.add_argument(
        *names,
        action="append",
        default=None,
        dest=flag[2:].replace("-", "_"),
        metavar=metavar,
        help=help,
        **kwargs,
    )


class _Once(argparse.Action):
    """Store one value; a second occurrence of the flag is a usage error."""

    def __call__(self, parser, namespace, values, option_string=None):
        if getattr(namespace, f"_{self.dest}_given", False):
            parser.error(f"{option_string} takes one value here; give it once")
        setattr(namespace, f"_{self.dest}_given", True)
        setattr(namespace, self.dest, values)


def add_single_flag(parser, flag: str, *, help: str, **kwargs) -> argparse.Action:
    """A flag of a command that takes one value of it; given twice, a usage error."""
    return parser.add_argument(flag, action=_Once, help=help, **kwargs)


def split_specs(texts) -> list[str]:
    """Specs from option values: ``;`` separates; ``,`` separates unless the next item is an option
    (``key=value`` whose key holds no ``:``; its value may: ``model=mylab.nets:Net``).

    ``["uniform,geometry:beta=4,window=7;linear"]`` → ``["uniform", "geometry:beta=4,window=7", "linear"]``.
    """
    specs: list[str] = []
    for text in texts:
        for chunk in filter(None, (c.strip() for c in text.split(";"))):
            current: list[str] = []
            for item in (i.strip() for i in chunk.split(",")):
                if not item:
                    continue
                key, eq, _ = item.partition("=")
                if eq and ":" not in key and current:  # key=value (the value may hold ':')
                    current.append(item)
                    continue
                if current:
                    specs.append(",".join(current))
                current = [item]
            if current:
                specs.append(",".join(current))
    return specs


def numbers(texts, what: str, low: int = 1, high: int = MAX_COUNT) -> list[int]:
    """Counts of a repeatable flag's values, each a comma-separated list (``["100,200", "500"]``),
    every one an integer from ``low`` to ``high`` (:func:`~geosparse.cli.common.counts`)."""
    if isinstance(texts, str):
        texts = [texts]
    return counts(",".join(texts), what, low, high)


def seed_list(texts, what: str = "--seeds") -> list[int]:
    """Seeds of a repeatable flag's values (comma-separated lists), each 0 to MAX_SEED."""
    if isinstance(texts, str):
        texts = [texts]
    return seeds(",".join(texts), what)


def words(texts) -> list[str]:
    """The distinct words of a repeatable flag's values (``,``/``;`` separated), in order."""
    found = [w.strip() for text in texts for part in text.split(";") for w in part.split(",")]
    return list(dict.fromkeys(w for w in found if w))
