"""The watchdog of a local Ray instance that a geosparse command started: it ends that
instance's processes when the command ends, however it ends (SIGKILL included).

Run as a script (``python ray_watchdog.py TOKEN``, standard library only, so that it starts in
milliseconds and imports nothing of geosparse) by :class:`geosparse.distributed.RayExecutor`,
which keeps the write end of the pipe on the watchdog's stdin open for as long as it runs and
starts Ray with ``GEOSPARSE_RAY_RUN=TOKEN`` in its environment. Every Ray process of that
instance (GCS, raylet, the dashboard and runtime-env agents, the workers) inherits the
variable; Ray renames its processes (``ray::DashboardAgent``), but their environment stays
readable in ``/proc``. When stdin reaches end of file (the driver closed it, or died and the
kernel closed it), the watchdog sends SIGKILL to every process of this user whose environment
holds the token: some agents ignore SIGTERM once their parent is gone.
"""

from __future__ import annotations

import os
import signal
import sys
import time

#: The environment variable that marks the processes of one command's Ray instance.
TOKEN_VARIABLE = "GEOSPARSE_RAY_RUN"


def marked_processes(token: str) -> list[int]:
    """Pids of this user's processes whose environment holds ``GEOSPARSE_RAY_RUN=token``
    (Linux ``/proc``; none elsewhere)."""
    wanted = f"{TOKEN_VARIABLE}={token}".encode()
    found = []
    try:
        entries = os.listdir("/proc")
    except OSError:
        return found
    for entry in entries:
        if not entry.isdigit() or int(entry) == os.getpid():
            continue
        try:
            with open(f"/proc/{entry}/environ", "rb") as fh:
                variables = fh.read().split(b"\0")
        except OSError:  # gone, or another user's
            continue
        if wanted in variables:
            found.append(int(entry))
    return found


def end_processes(token: str, rounds: int = 5) -> int:
    """SIGKILL every marked process, again until none is left (a raylet may start one more);
    the number killed."""
    killed = 0
    for _ in range(rounds):
        pids = marked_processes(token)
        if not pids:
            break
        for pid in pids:
            try:
                os.kill(pid, signal.SIGKILL)
                killed += 1
            except OSError:
                pass
        time.sleep(0.2)
    return killed


def main(argv: list[str]) -> int:
    token = argv[1]
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C in the terminal is the driver's to handle
    while sys.stdin.buffer.read(65536):  # nothing is ever written: this waits for end of file
        pass
    end_processes(token)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
