"""The ``geosparse`` command line: a thin layer over the library.

Each sub-command lives in its own module with ``add_parser(subparsers, summary)``; only the
module of the command being run is imported (with what it needs: plotting, completion
backends, ...), the others are listed by name and summary. Errors from the library
(:class:`~geosparse.errors.GeosparseError`) become one ``error:`` line on stderr and exit code
2, and warnings one ``warning:`` line each.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import warnings

from ..errors import GeosparseError

#: The sub-commands in help order (each one a module of ``geosparse.cli``) and their summaries.
COMMANDS = {
    "sample": "draw K sparse depth pixels from a depth map",
    "reliability": "write the reliability map cos^beta theta as a picture",
    "evaluate": "run the depth-completion experiment over a dataset",
    "complete": "complete sparse depth to dense depth guided by the RGB image",
    "demo": "the sampling experiment on synthetic scenes (gt and sensor)",
}

EXIT_USAGE = 2


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, our format, same exit code as argparse
        self.exit(EXIT_USAGE, f"error: {message} (see '{self.prog} --help')\n")


def build_parser(argv=None) -> argparse.ArgumentParser:
    """The parser of ``argv`` (default ``sys.argv[1:]``): the sub-command it names in full, the
    others by summary only (all that ``geosparse --help`` shows)."""
    parser = _Parser(prog="geosparse", description=__doc__.splitlines()[0])
    from .. import __version__

    parser.add_argument("--version", action="version", version=f"geosparse {__version__}")
    subparsers = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    chosen = _command_of(sys.argv[1:] if argv is None else argv)
    for name, summary in COMMANDS.items():
        if name == chosen:
            importlib.import_module(f"{__name__}.{name}").add_parser(subparsers, summary)
        else:
            subparsers.add_parser(name, help=summary)
    return parser


def _command_of(argv) -> str | None:
    """The sub-command ``argv`` names: its first word that is not an option (the top-level
    options take no values); None if there is none."""
    words = [a for a in argv if not a.startswith("-")]
    return words[0] if words else None


def _show_warning(message, category, filename, lineno, file=None, line=None):
    print(f"warning: {message}", file=sys.stderr)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser(argv).parse_args(argv)
    warnings.showwarning = _show_warning
    try:
        return int(args.func(args) or 0)
    except GeosparseError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("error: interrupted; finished results are kept, run the same command to resume", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
