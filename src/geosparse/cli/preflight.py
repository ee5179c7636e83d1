"""Every problem of a command's inputs at once: check them all before any work, then report.

A command runs its checks, each independent of the others, inside :meth:`Problems.check`;
:meth:`Problems.raise_any` then raises one error carrying all of them
(:class:`~geosparse.errors.InputProblems`), which the command line prints as one ``error:``
line each before it exits with code 2. Nothing is read in full, built or written before that.
"""

from __future__ import annotations

import contextlib
from pathlib import Path

from ..errors import DepthFileError, GeosparseError, InputProblems
from ..io import check_input_file as readable_file

__all__ = [
    "Problems",
    "check_input_file",
    "check_sampler_specs",
    "check_backend_specs",
    "check_dataset",
    "config_problem",
]


class Problems:
    """The problems found so far, in the order they were found (each message once)."""

    def __init__(self):
        self.errors: list[GeosparseError] = []

    @contextlib.contextmanager
    def check(self):
        """Run a check; its :class:`GeosparseError` is recorded instead of raised."""
        try:
            yield
        except InputProblems as exc:
            self._add(*exc.errors)
        except GeosparseError as exc:
            self._add(exc)

    def _add(self, *errors: GeosparseError) -> None:
        known = {str(e) for e in self.errors}
        self.errors.extend(e for e in errors if str(e) not in known)

    def raise_any(self) -> None:
        """Raise the one problem found, or :class:`InputProblems` with every one of them."""
        if len(self.errors) == 1:
            raise self.errors[0]
        if self.errors:
            raise InputProblems(self.errors)


#: What the readers call each input file (the preflight says it as they would).
FILE_KINDS = {
    "depth": "depth file",
    "given": "depth file",
    "sparse": "depth file",
    "rgb": "image file",
    "labels": "label file",
}


def check_input_file(path, flag: str) -> None:
    """An input file the command reads (``--depth``): a readable regular file, as the reader
    checks it (:func:`geosparse.io.check_input_file`); the dataset's ``--path`` (a file or a
    folder): it exists."""
    if path is None:
        return
    name = flag.lstrip("-")
    if name in FILE_KINDS:
        readable_file(path, FILE_KINDS[name])
    elif not Path(path).exists():
        raise DepthFileError(f"{flag} {path} does not exist; check the path")


def check_sampler_specs(problems: Problems, specs) -> None:
    """Each sampler spec's name and options, without drawing anything."""
    from ..samplers import check_sampler_spec

    for spec in specs:
        with problems.check():
            check_sampler_spec(spec)


def check_backend_specs(problems: Problems, specs) -> None:
    """Each backend spec's name and options, without building the backend (no weights load)."""
    from ..completion import check_backend_spec

    for spec in specs:
        with problems.check():
            check_backend_spec(spec)


def check_dataset(problems: Problems, name: str, path) -> None:
    """The dataset reader exists and its ``--path`` (when given) does."""
    from ..datasets import DATASETS

    with problems.check():
        DATASETS.member(name)  # the registry's own message, with the names it knows
    with problems.check():
        check_input_file(path, "--path")


def config_problem(problems: Problems, build):
    """``build()`` (a config built from the arguments), or None with its problem recorded."""
    with problems.check():
        return build()
    return None
