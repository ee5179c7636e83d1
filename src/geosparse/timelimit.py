"""A time limit on a piece of work that may run too long (a completion backend from outside).

:func:`time_limit` interrupts the work with the given error when it runs past its limit, by
``SIGALRM`` where that is possible (POSIX, the main thread: a local run, a Ray actor's task);
elsewhere it cannot interrupt Python code, so it raises the error once the work returns late.
Work that is inside one long call of compiled code is interrupted when that call returns.
"""

from __future__ import annotations

import contextlib
import signal
import threading
import time
from collections.abc import Callable, Iterator

__all__ = ["time_limit", "can_interrupt"]


def can_interrupt() -> bool:
    """Whether :func:`time_limit` can stop work in this thread when its time is up."""
    return hasattr(signal, "setitimer") and threading.current_thread() is threading.main_thread()


@contextlib.contextmanager
def time_limit(seconds: float | None, error: Callable[[float], BaseException]) -> Iterator[None]:
    """Run the ``with`` block for at most ``seconds`` (None: no limit); past it raise
    ``error(seconds)``. An alarm set by someone else is put back afterwards."""
    if seconds is None:
        yield
        return
    if not can_interrupt():
        start = time.monotonic()
        yield
        if time.monotonic() - start > seconds:
            raise error(seconds)
        return

    def on_alarm(signum, frame):
        raise error(seconds)

    previous = signal.signal(signal.SIGALRM, on_alarm)
    earlier = signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
        if earlier[0] > 0:
            signal.setitimer(signal.ITIMER_REAL, *earlier)
