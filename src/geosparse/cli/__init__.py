"""The ``geosparse`` command line: a thin layer over the library.

Each sub-command lives in its own module with ``add_parser(subparsers, summary)``; only the
module of the command being run is imported (with what it needs: plotting, completion
backends, the evaluation harness, ...), the others are listed by name and summary, so that
``geosparse --help`` and the light commands start without loading them. Errors from the
library (:class:`~geosparse.errors.GeosparseError`) become one ``error:`` line on stderr and
exit code 2, and warnings one ``warning:`` line each. A fix the library names by its parameter
(a :class:`~geosparse.errors.Remedy`, ``pass allow_fewer=True``) is respelled with the flag of
the command (``pass --allow-fewer``). Ctrl-C ends with one line and exit code 130.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import time
import warnings

from .. import __version__
from ..errors import GeosparseError

#: The sub-commands in help order and their summaries; each is the module of ``geosparse.cli``
#: named like it (``sample-dataset``: ``sample_dataset``).
COMMANDS = {
    "sample": "draw K sparse depth pixels from a depth map",
    "reliability": "write the reliability map cos^beta theta as a picture",
    "evaluate": "run the depth-completion experiment over a dataset",
    "sample-dataset": "write the sparse inputs of a whole dataset (.npz per frame, K, seed)",
    "complete": "complete sparse depth to dense depth guided by the RGB image",
    "train": "train the learned completion network",
    "demo": "the sampling experiment on synthetic scenes (gt and sensor)",
}

EXIT_USAGE = 2
EXIT_INTERRUPTED = 130
INTERRUPTED = "error: interrupted; finished results are kept, run the same command to resume"

#: Library parameters that error messages name (see :class:`~geosparse.errors.Remedy`) and the
#: command-line argument that sets each: (argparse dest, flag). A command without that
#: argument keeps the library's wording. :data:`SPECIFIC_FLAGS` names the flag that replaces
#: one of these where the user gave it instead.
FLAGS = {
    "allow_fewer": ("allow_fewer", "--allow-fewer"),
    "allow_nonfinite": ("nonfinite_as_invalid", "--nonfinite-as-invalid"),
    "scale": ("depth_scale", "--depth-scale"),
    "intrinsics": ("intrinsics", "--intrinsics"),
    "k": ("k", "--k"),
    "size": ("size", "--size"),
    "validation_scenes": ("validation_scenes", "--validation-scenes"),
}
SPECIFIC_FLAGS = {"scale": ("input_depth_scale", "--input-depth-scale")}


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, our format, same exit code as argparse
        self.exit(EXIT_USAGE, f"error: {message} (see '{self.prog} --help')\n")


def build_parser(argv=None) -> argparse.ArgumentParser:
    """The parser of ``argv`` (default ``sys.argv[1:]``): the sub-command it names in full, the
    others by summary only (all that ``geosparse --help`` shows)."""
    parser = _Parser(prog="geosparse", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"geosparse {__version__}")
    subparsers = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    chosen = command_of(sys.argv[1:] if argv is None else argv)
    for name, summary in COMMANDS.items():
        if name == chosen:
            command_module(name).add_parser(subparsers, summary)
        else:
            subparsers.add_parser(name, help=summary)
    return parser


def command_of(argv) -> str | None:
    """The sub-command ``argv`` names: its first word that is not an option (the top-level
    options take no values), if it is one of :data:`COMMANDS`; else None."""
    words = [a for a in argv if not a.startswith("-")]
    return words[0] if words and words[0] in COMMANDS else None


def command_module(name: str):
    """The module of ``geosparse.cli`` that implements the sub-command ``name``, imported."""
    return importlib.import_module(f"{__name__}.{name.replace('-', '_')}")


def _show_warning(message, category, filename, lineno, file=None, line=None):
    print(f"warning: {message}", file=sys.stderr)


def cli_message(exc: GeosparseError, args: argparse.Namespace) -> str:
    """The message of ``exc`` with every remedy the command has a flag for in its spelling."""
    text = str(exc)
    for remedy in exc.remedies:
        dest, flag = FLAGS.get(remedy.parameter, (None, None))
        specific, specific_flag = SPECIFIC_FLAGS.get(remedy.parameter, (None, None))
        if specific is not None and getattr(args, specific, None) is not None:
            dest, flag = specific, specific_flag
        if dest is not None and hasattr(args, dest):
            text = remedy.respelled(text, flag)
    return text


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    started = time.monotonic()  # a command's time budget (train --minutes) counts from here
    try:
        parser = build_parser(argv)  # imports the named command: most of the start-up time
        args = parser.parse_args(argv)
        args.started = started
        warnings.showwarning = _show_warning
        try:
            return int(args.func(args) or 0)
        except GeosparseError as exc:
            for error in getattr(exc, "errors", None) or [exc]:  # InputProblems: one line each
                print(f"error: {cli_message(error, args)}", file=sys.stderr)
            return EXIT_USAGE
        except OSError as exc:  # an I/O failure no check foresaw (a full disk): no traceback
            where = f" {exc.filename}" if exc.filename else ""
            print(f"error: cannot access{where}: {exc.strerror or exc}", file=sys.stderr)
            return EXIT_USAGE
    except KeyboardInterrupt:
        print(INTERRUPTED, file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
