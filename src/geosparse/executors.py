"""Where per-frame work runs: in this process, or spread over workers (:mod:`geosparse.distributed`).

The work of a long run (an evaluation, a sampled dataset) is a list of :class:`FrameTask`:
one frame and the units still to compute on it, so a frame is loaded, and its normals are
computed, once for all of its units. What to do with a frame is a *job*:

- ``job.open()`` runs once per worker and returns a *frame worker*, holding what lasts
  (completion backends with their weights, the opened dataset);
- ``worker.run(task)`` yields ``(unit, output)`` for every unit of the task, as each is done;
  a unit that fails yields an output that says so, never an exception;
- ``job.lost(unit, message)`` is the output of a unit whose workers kept dying.

An executor's ``start(job)`` is a context manager that yields a session; ``session.run(tasks)``
yields the outputs as they complete (in any order, each unit at most once),
``session.progress()`` gives fields for a progress bar, ``session.describe()`` what
``run.json`` records, and ``session.close()`` lets the workers go early (leaving the context
does it too). The caller stays the only writer of results.

:class:`LocalExecutor` runs the tasks one after another in this process; :data:`EXECUTORS`
finds an executor by name. This module imports nothing that loads Ray, so the local path never
does.
"""

from __future__ import annotations

import contextlib
import os
import platform
from collections.abc import Hashable, Iterable, Iterator
from dataclasses import dataclass
from typing import Any, Protocol

from .registry import Registry

__all__ = ["FrameTask", "FrameJob", "FrameWorker", "LocalExecutor", "LocalSession", "EXECUTORS"]


@dataclass(frozen=True)
class FrameTask:
    """One frame's pending units.

    position : the frame's index in the dataset; frame_id its id; units the hashable unit keys
    still to compute; attempt counts the workers that died while holding this frame before.
    """

    position: int
    frame_id: str
    units: tuple[Hashable, ...]
    attempt: int = 0


class FrameWorker(Protocol):
    def run(self, task: FrameTask) -> Iterator[tuple[Hashable, Any]]: ...


class FrameJob(Protocol):
    def open(self) -> FrameWorker: ...

    def lost(self, unit: Hashable, message: str) -> Any: ...


class LocalSession:
    """The tasks run one after another in this process, with one frame worker."""

    workers = 1

    def __init__(self, worker: FrameWorker):
        self._worker = worker

    def run(self, tasks: Iterable[FrameTask]) -> Iterator[Any]:
        for task in tasks:
            for _unit, output in self._worker.run(task):
                yield output

    def progress(self) -> dict:
        return {}

    def close(self) -> None:
        self._worker = None

    def describe(self) -> dict:
        return {
            "name": "local",
            "workers": 1,
            "host": platform.node(),
            "cpus": os.cpu_count(),
        }


class LocalExecutor:
    """Run in this process: the frame worker is opened once, before any task."""

    name = "local"

    @contextlib.contextmanager
    def start(self, job: FrameJob) -> Iterator[LocalSession]:
        yield LocalSession(job.open())


#: The executors by name: ``local``, ``ray`` (imported when it is used, so that listing the
#: executors does not load Ray), installed packages' ``geosparse.executors`` entry points and
#: ``py:module:factory``; a factory's options are its annotated parameters.
EXECUTORS = Registry("executor", group="geosparse.executors")
EXECUTORS.register("local", LocalExecutor)
EXECUTORS.register_lazy("ray", "geosparse.distributed:RayExecutor")
