"""Thread counts for torch, numba and DataLoader workers, chosen together.

On a machine with few cores, torch's intra-op pool, numba's parallel kernels and DataLoader
worker processes each default to every core, and together they oversubscribe them: OpenMP
threads that spin after an operation keep the cores from the next pool's threads (measured in
docs/speed.md, "Threads"). :func:`plan_threads` splits the available cores between the
processes of a run; :func:`apply_threads` sets the pools of the calling process.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numba

from .errors import ConfigError

__all__ = ["ThreadPlan", "available_cores", "plan_threads", "apply_threads"]


@dataclass(frozen=True)
class ThreadPlan:
    """Threads of each pool: ``torch`` and ``numba`` in the main process, ``worker`` in each of
    the ``workers`` DataLoader processes (torch and numba alike)."""

    torch: int
    numba: int
    workers: int
    worker: int

    def __str__(self) -> str:
        text = f"torch {self.torch}, numba {self.numba} thread(s)"
        if self.workers:
            text += f"; {self.workers} worker(s) of {self.worker} thread(s)"
        return text


def available_cores() -> int:
    """The cores this process may run on (its CPU affinity, else ``os.cpu_count()``)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def plan_threads(threads: int | None, workers: int = 0, cores: int | None = None) -> ThreadPlan:
    """The thread counts of a run with ``workers`` DataLoader processes.

    ``threads`` given: that many for torch and numba in the main process (and each worker).
    Otherwise one thread per pool while the cores are few (≤ 2: a second thread costs more in
    contention than it gains, docs/speed.md), else the cores split between the main process
    and the workers.
    """
    if threads is not None and (isinstance(threads, bool) or not isinstance(threads, int) or threads < 1):
        raise ConfigError(f"threads must be a positive integer, got {threads!r}")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 0:
        raise ConfigError(f"workers must be a non-negative integer, got {workers!r}")
    if threads is not None:
        return ThreadPlan(threads, threads, workers, threads)
    cores = available_cores() if cores is None else cores
    share = 1 if cores <= 2 else max(1, cores // (1 + workers))
    return ThreadPlan(share, share, workers, share)


def apply_threads(plan: ThreadPlan, *, in_worker: bool = False) -> None:
    """Set torch's and numba's pools of this process to ``plan`` (a worker: ``plan.worker``)."""
    import torch

    count = plan.worker if in_worker else plan.torch
    torch.set_num_threads(count)
    numba.set_num_threads(min(plan.worker if in_worker else plan.numba, numba.config.NUMBA_NUM_THREADS))
