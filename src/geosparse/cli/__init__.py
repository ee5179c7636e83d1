"""The ``geosparse`` command line: a thin layer over the library.

Each sub-command lives in its own module with ``add_parser(subparsers)``; errors from the
library (:class:`~geosparse.errors.GeosparseError`) become one ``error:`` line on stderr and
exit code 2, and warnings one ``warning:`` line each.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import warnings

from ..errors import GeosparseError

#: Modules of ``geosparse.cli`` that provide a sub-command, in help order.
COMMAND_MODULES = ["sample", "reliability", "evaluate", "complete", "train", "demo"]

EXIT_USAGE = 2


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, our format, same exit code as argparse
        self.exit(EXIT_USAGE, f"error: {message} (see '{self.prog} --help')\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="geosparse", description=__doc__.splitlines()[0])
    from .. import __version__

    parser.add_argument("--version", action="version", version=f"geosparse {__version__}")
    subparsers = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name in COMMAND_MODULES:
        importlib.import_module(f"{__name__}.{name}").add_parser(subparsers)
    return parser


def _show_warning(message, category, filename, lineno, file=None, line=None):
    print(f"warning: {message}", file=sys.stderr)


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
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
