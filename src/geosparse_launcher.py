"""Launcher of the ``geosparse`` command.

Importing :mod:`geosparse` takes about a second (NumPy, SciPy, numba); the launcher lives
outside the package so that Ctrl-C during that second ends like any other interrupt of the
command, with one ``error:`` line and exit code 130, instead of a traceback. A C extension
interrupted while it loads may turn the KeyboardInterrupt into an ImportError (NumPy does), or
swallow it, so the launcher notes the signal itself rather than trusting the exception.
"""

import importlib
import signal
import sys

EXIT_INTERRUPTED = 130


def main() -> int:
    interrupted = []

    def on_interrupt(signum, frame):
        interrupted.append(signum)
        raise KeyboardInterrupt

    signal.signal(signal.SIGINT, on_interrupt)
    try:
        from geosparse import cli

        for name in cli.COMMAND_MODULES:  # the rest of the start-up time: matplotlib, Pillow, ...
            importlib.import_module(f"{cli.__name__}.{name}")
        if interrupted:  # an extension swallowed the KeyboardInterrupt while it loaded
            raise KeyboardInterrupt
        return cli.main()  # handles its own interrupts once it runs
    except BaseException:
        if not interrupted:
            raise
        print("error: interrupted while starting; nothing was done", file=sys.stderr)
        return EXIT_INTERRUPTED
