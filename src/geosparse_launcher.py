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
        cli = importlib.import_module("geosparse.cli")

        command = cli.command_of(sys.argv[1:])
        if command is not None:  # the rest of the start-up time: what the command needs
            cli.command_module(command)
        if interrupted:  # an extension swallowed the KeyboardInterrupt while it loaded
            raise KeyboardInterrupt
        return cli.main()  # handles its own interrupts once it runs
    except BaseException:
        if not interrupted:
            raise
        print("error: interrupted while starting; nothing was done", file=sys.stderr)
        return EXIT_INTERRUPTED
