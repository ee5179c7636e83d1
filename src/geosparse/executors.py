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

:class:`LocalExecutor` runs the tasks on this machine: one after another in this process, or
spread over worker processes (``workers``; by default :func:`auto_workers` decides from the
run's size and the machine's CPUs). :data:`EXECUTORS` finds an executor by name. This module
imports nothing that loads Ray, so the local path never does.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import platform
import signal
from collections.abc import Hashable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import AbstractContextManager
from dataclasses import dataclass, replace
from typing import Any, Protocol

from .limits import MAX_PROCESSES, check_count
from .registry import Registry

__all__ = [
    "Executor",
    "FrameTask",
    "FrameJob",
    "FrameWorker",
    "LocalExecutor",
    "LocalSession",
    "ProcessSession",
    "EXECUTORS",
    "auto_workers",
    "idle_cpus",
    "usable_cpus",
    "MIN_UNITS_FOR_PROCESSES",
    "THREAD_VARIABLES",
]

#: The default local executor uses worker processes only for runs of at least this many units
#: (and two frames): starting a process (imports, numba's start-up, the backends) costs 1–3 s.
MIN_UNITS_FOR_PROCESSES = 64
#: The variables that set the thread pools of BLAS, OpenMP and numba in a worker process.
THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")
#: Worker processes that may die holding one frame before its units are recorded as lost.
MAX_RETRIES = 3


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


class Executor(Protocol):
    """What runs a job's frames: :class:`LocalExecutor`, the Ray executor
    (:mod:`geosparse.distributed`) or one of one's own; ``start`` gives the session the frames
    are submitted to, closed when the block ends."""

    def start(self, job: FrameJob) -> AbstractContextManager[Any]: ...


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
            "processes": False,
            "threads_per_worker": None,
            "host": platform.node(),
            "cpus": usable_cpus(),
        }


def usable_cpus() -> int:
    """The CPUs this process may run on (its affinity mask where the system has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def idle_cpus(cpus: int | None = None) -> int:
    """The CPUs not busy with other work: ``cpus`` (default :func:`usable_cpus`) less the
    1-minute load average beyond this process's own 1, at least 1 (all of them where the
    system has no load average)."""
    cpus = usable_cpus() if cpus is None else cpus
    try:
        load = os.getloadavg()[0]
    except (AttributeError, OSError):  # no load average (Windows)
        return cpus
    return max(1, min(cpus, cpus - round(load) + 1))


def auto_workers(n_frames: int, n_units: int, cpus: int, single_process: bool = False) -> int:
    """The default number of worker processes: one per CPU (at most one per frame, a frame being
    the smallest piece of work) when the run has two frames or more and at least
    :data:`MIN_UNITS_FOR_PROCESSES` units on a machine with two CPUs or more; otherwise 1 (this
    process). ``cpus`` is the CPUs to use (the default executor passes :func:`idle_cpus`: on a
    machine that other work keeps busy, more processes only share the same CPUs, and measured
    slower). A job that must stay in one process (``single_process``: a backend that holds a
    large model, such as ``marigold-dc``) gets 1."""
    if single_process or cpus < 2 or n_frames < 2 or n_units < MIN_UNITS_FOR_PROCESSES:
        return 1
    return min(cpus, n_frames)


class LocalExecutor:
    """Run on this machine.

    workers : None (default) lets :func:`auto_workers` choose from the tasks of the run and the
        idle CPUs (:func:`idle_cpus`); 1 runs
        them one after another in this process (the frame worker opened once, before any
        task); N > 1 spreads the frames over N worker processes.
    threads_per_worker : the BLAS, OpenMP and numba threads of each worker process (default 1,
        so that N workers on N CPUs do not oversubscribe them); this process's own are left as
        they are.
    """

    name = "local"

    def __init__(self, workers: int | None = None, threads_per_worker: int = 1):
        if workers is not None:
            workers = check_count(workers, "workers", 1, MAX_PROCESSES)
        threads_per_worker = check_count(threads_per_worker, "threads_per_worker", 1, MAX_PROCESSES)
        self.workers, self.threads_per_worker = workers, threads_per_worker

    @contextlib.contextmanager
    def start(self, job: FrameJob) -> Iterator[LocalSession | ProcessSession]:
        if self.workers == 1:
            yield LocalSession(job.open())
            return
        if hasattr(job, "check"):
            job.check()
        session = ProcessSession(job, self.workers, self.threads_per_worker)
        try:
            yield session
        finally:
            session.close()


class ProcessSession:
    """Frames spread over worker processes (``spawn``: a fresh interpreter each, which opens the
    job once), or run in this process when :func:`auto_workers` says that is faster.

    The driver keeps one frame in flight per worker, so a worker that dies (killed, out of
    memory) charges only the frame it held: the pool is restarted and that frame retried, and
    after :data:`MAX_RETRIES` deaths with it its units come back as the job's ``lost`` outputs.
    An error raised while a worker opens the job (a backend that cannot be built) stops the run
    with that error. Worker processes ignore Ctrl-C; the driver stops them.
    """

    def __init__(self, job: FrameJob, workers: int | None, threads: int):
        self._job, self._asked, self._threads = job, workers, threads
        self.workers, self._local, self._pool = 1, None, None
        self._lost_workers = 0

    def run(self, tasks: Iterable[FrameTask]) -> Iterator[Any]:
        tasks = list(tasks)
        n_units = sum(len(t.units) for t in tasks)
        single = bool(getattr(self._job, "single_process", False))
        self.workers = self._asked or auto_workers(len(tasks), n_units, idle_cpus(), single)
        if self.workers == 1:
            if self._local is None:
                self._local = self._job.open()
            for task in tasks:
                for _unit, output in self._local.run(task):
                    yield output
            return
        yield from self._run_in_pool(tasks)

    def _run_in_pool(self, tasks: list[FrameTask]) -> Iterator[Any]:
        queue = list(reversed(tasks))
        running: dict = {}
        while queue or running:
            if self._pool is None:
                self._pool = self._new_pool()
            while queue and len(running) < self.workers:
                task = queue.pop()
                with _thread_environment(self._threads):  # a worker process may start here
                    running[self._pool.submit(_run_task, task)] = task
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            broken = []
            for future in done:
                task = running.pop(future)
                error = future.exception()
                if isinstance(error, BrokenProcessPool):
                    broken.append(task)
                elif error is not None:
                    raise error  # the job could not be opened in the worker
                else:
                    yield from future.result()
            if broken:
                self._lost_workers += 1
                for future, task in running.items():  # their worker was taken down with the pool
                    if future.done() and future.exception() is None:
                        yield from future.result()
                    else:
                        broken.append(task)
                running.clear()
                self._stop_pool()
                for task in broken:
                    retry = replace(task, attempt=task.attempt + 1)
                    if retry.attempt > MAX_RETRIES:
                        message = (
                            f"the worker process died {retry.attempt} times while it held frame "
                            f"{task.frame_id!r}; it may need more memory than a worker has"
                        )
                        for unit in task.units:
                            yield self._job.lost(unit, message)
                    else:
                        queue.append(retry)

    def _new_pool(self) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(
            max_workers=self.workers,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_open_worker,
            initargs=(self._job, self._threads),
        )

    def _stop_pool(self) -> None:
        pool, self._pool = self._pool, None
        if pool is None:
            return
        processes = list((getattr(pool, "_processes", None) or {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for process in processes:  # a frame in progress is not waited for
            if process.is_alive():
                process.terminate()
        for process in processes:
            process.join(timeout=10)

    def progress(self) -> dict:
        return {"workers": self.workers} if self.workers > 1 else {}

    def close(self) -> None:
        self._stop_pool()
        self._local = None

    def describe(self) -> dict:
        return {
            "name": "local",
            "workers": self.workers,
            "processes": self.workers > 1,
            "threads_per_worker": self._threads if self.workers > 1 else None,
            "workers_asked": self._asked,
            "lost_workers": self._lost_workers,
            "host": platform.node(),
            "cpus": usable_cpus(),
        }


@contextlib.contextmanager
def _thread_environment(threads: int) -> Iterator[None]:
    """:data:`THREAD_VARIABLES` set to ``threads`` while a worker process starts (it inherits
    the environment and reads them when it imports the libraries), then restored."""
    saved = {name: os.environ.get(name) for name in THREAD_VARIABLES}
    os.environ.update({name: str(threads) for name in THREAD_VARIABLES})
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


_WORKER: Any = None  # in a worker process: its frame worker, or the error that opening raised


def _open_worker(job: FrameJob, threads: int) -> None:
    """A worker process's start: ignore Ctrl-C (the driver stops the workers), open the job."""
    global _WORKER
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    os.environ.update({name: str(threads) for name in THREAD_VARIABLES})
    try:
        _WORKER = job.open()
    except Exception as exc:  # raised again with the first task, so that the driver sees it
        _WORKER = exc


def _run_task(task: FrameTask) -> list:
    if isinstance(_WORKER, Exception):
        raise _WORKER
    return [output for _unit, output in _WORKER.run(task)]


#: The executors by name: ``local``, ``ray`` (imported when it is used, so that listing the
#: executors does not load Ray), installed packages' ``geosparse.executors`` entry points and
#: ``py:module:factory``; a factory's options are its annotated parameters.
EXECUTORS = Registry("executor", group="geosparse.executors")
EXECUTORS.register("local", LocalExecutor)
EXECUTORS.register_lazy("ray", "geosparse.distributed:RayExecutor")
