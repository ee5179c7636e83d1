"""A dataset and a backend that the Ray tests need on every worker, not only in the driver.

Ray imports this module in each worker process through its ``worker_process_setup_hook``
(:func:`register`), which is how any reader or backend of one's own reaches the workers.

- ``crashing-planes``: three tilted planes ``p0``..``p2``; loading the frame named by
  ``crash`` ends the worker process at once, as the out-of-memory killer would.
- ``sleepy``: ``nearest`` that first sleeps ``delay`` seconds, so a test can act mid-frame.
"""

from __future__ import annotations

import os
import time

import numpy as np

from geosparse import Intrinsics
from geosparse.completion import get_backend, register_backend
from geosparse.datasets import Frame, register_dataset

H, W = 30, 40


class CrashingPlanes:
    def __init__(self, crash: str | None = None):
        self.ids = ["p0", "p1", "p2"]
        self.crash = crash

    def __len__(self):
        return len(self.ids)

    def __getitem__(self, index):
        frame_id = self.ids[index]
        if frame_id == self.crash:
            os._exit(1)
        rows, cols = np.mgrid[0:H, 0:W]
        gt = (1.2 + 0.4 * index + 0.01 * rows + 0.006 * cols).astype(np.float32)
        rgb = np.stack([rows * 6, cols * 6, np.full_like(rows, 50 * index)], -1).astype(np.uint8)
        return Frame(frame_id, rgb, gt, gt, Intrinsics(35.0, 35.0, W / 2, H / 2))


register_dataset("crashing-planes")(CrashingPlanes)


@register_backend("sleepy")
class SleepyNearest:
    name = "sleepy"

    def __init__(self, delay: float = 0.1):
        self.delay = float(delay)
        self._nearest = get_backend("nearest")

    def complete(self, rgb, sparse, intrinsics=None):
        time.sleep(self.delay)
        return self._nearest.complete(rgb, sparse, intrinsics)


def register() -> None:
    """Ray's setup hook: importing this module registered everything."""
