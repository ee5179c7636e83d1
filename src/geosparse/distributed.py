"""Per-frame work on a Ray cluster: :class:`RayExecutor` (``--executor ray``).

The executor starts long-lived Ray actors, the *workers*. Each builds the job's frame worker
once (``job.open()``: completion backends with their weights, one per worker and GPU) and
opens the dataset itself from the run's configuration, so the dataset must be readable at
the same path on every node. The driver hands one :class:`~geosparse.executors.FrameTask`
at a time to each idle worker; the worker streams back one output per unit as each is done
(a Ray generator), and the driver yields them to its caller, which stays the only writer of
the results.

Faults. A worker that dies while holding a frame (killed, out of memory, its node lost) is
replaced by a new actor, and the units of that frame it had not yet sent go back to the
queue; after ``max_retries`` such deaths for one frame, its remaining units come back as the
job's ``lost`` outputs (recorded as failed, so a later run retries them). A worker whose code
raises outside a unit (the dataset cannot be opened there, a backend cannot be built) stops
the run with that error. A driver that is killed takes its actors with it; the same command
resumes from what was written.

A local Ray instance that the executor starts itself (no ``address``, no ``RAY_ADDRESS``) lives
no longer than the command: a watchdog process (:mod:`geosparse.ray_watchdog`) ends every
process of that instance when the driver ends, normally or by SIGKILL. Its session folders go
under ``temp_dir`` (default :func:`default_ray_temp_dir`: ``$GEOSPARSE_RAY_TMPDIR``, else
``$XDG_CACHE_HOME/geosparse/ray`` or ``~/.cache/geosparse/ray``, else, where that path is too
long for Ray's sockets, ``/tmp/geosparse-ray-<uid>``), not Ray's ``/tmp/ray``.

Ray is imported here and nowhere else in geosparse: ``import geosparse`` and the local
executor never load it. Its absence is reported as :class:`~geosparse.errors.ExecutorError`.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import platform
import secrets
import socket
import subprocess
import sys
import tempfile
import time
import warnings
from collections import deque
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .errors import ConfigError, ExecutorError, GeosparseError
from .executors import FrameJob, FrameTask
from .limits import MAX_PROCESSES, check_count, check_seconds
from .ray_watchdog import TOKEN_VARIABLE

try:
    import ray
    from ray import exceptions as ray_errors
except ImportError:
    raise ExecutorError(
        "the Ray executor needs Ray, which is not installed; pip install 'geosparse[ray]'"
    ) from None

__all__ = ["RayExecutor", "RaySession", "DEFAULT_MAX_RETRIES", "default_ray_temp_dir"]

#: Workers that may die holding one frame before its remaining units are recorded as failed.
DEFAULT_MAX_RETRIES = 3
#: Errors that mean a worker (or what it sent) is gone, not that its code failed.
_LOST = (
    ray_errors.RayActorError,
    ray_errors.WorkerCrashedError,
    ray_errors.OutOfMemoryError,
    ray_errors.NodeDiedError,
    ray_errors.ObjectLostError,
)
_POLL_S = 1.0


class _Worker:
    """The body of a Ray actor: one frame worker of the job, built once by :meth:`setup`."""

    def __init__(self) -> None:
        self._frames = None

    def setup(self, job: FrameJob) -> dict:
        self._frames = job.open()
        return {
            "host": platform.node(),
            "pid": os.getpid(),
            "node": ray.get_runtime_context().get_node_id(),
            "gpus": [str(g) for g in ray.get_gpu_ids()],
        }

    def run(self, task: FrameTask):
        yield from self._frames.run(task)


_WorkerActor = ray.remote(_Worker)


@dataclass
class _Slot:
    """One worker as the driver sees it: starting (``ready``), idle, or busy with ``task``."""

    number: int
    actor: Any
    ready: Any = None
    since: float = field(default_factory=time.monotonic)
    info: dict | None = None
    task: FrameTask | None = None
    stream: Any = None
    sent: set = field(default_factory=set)

    @property
    def idle(self) -> bool:
        return self.info is not None and self.task is None


@dataclass
class RayExecutor:
    """Run frames on Ray actors.

    address : Ray cluster to join (``"auto"``, ``"host:6379"``, ``"ray://host:10001"`` with
        ``ray[client]``); None joins the cluster named by ``RAY_ADDRESS``, else starts a Ray
        instance on this machine. An already initialised Ray (``ray.init`` by the caller) is
        used as it is.
    workers : number of actors (default: as many as the cluster's CPUs and GPUs hold).
    gpus_per_worker, cpus_per_worker : resources each actor reserves (fractions allowed).
    max_retries : workers that may die holding one frame before its units are given up.
    start_timeout_s : how long to wait for a worker to start before the run is stopped.
    temp_dir : where a Ray instance started here keeps its session folders (absolute; default
        :func:`default_ray_temp_dir`). Not used when joining a cluster.
    """

    address: str | None = None
    workers: int | None = None
    gpus_per_worker: float = 0.0
    cpus_per_worker: float = 1.0
    max_retries: int = DEFAULT_MAX_RETRIES
    start_timeout_s: float = 600.0
    temp_dir: str | None = None

    name = "ray"

    def __post_init__(self) -> None:
        if self.workers is not None:
            self.workers = check_count(self.workers, "workers", 1, MAX_PROCESSES)
        if not (math.isfinite(self.gpus_per_worker) and self.gpus_per_worker >= 0):
            raise ConfigError(f"gpus per worker must be a finite number >= 0, got {self.gpus_per_worker}")
        if not (math.isfinite(self.cpus_per_worker) and self.cpus_per_worker > 0):
            raise ConfigError(f"cpus per worker must be a finite number > 0, got {self.cpus_per_worker}")
        self.max_retries = check_count(self.max_retries, "max_retries", 0, MAX_PROCESSES)
        self.start_timeout_s = check_seconds(self.start_timeout_s, "start_timeout_s")

    @contextlib.contextmanager
    def start(self, job: FrameJob) -> Iterator[RaySession]:
        """Check the job, join or start Ray, start the workers; wait for the first one."""
        job.check()
        started_here = not ray.is_initialized()
        watchdog = None
        if started_here:
            watchdog = None if self._joins() else _Watchdog()
            try:
                self._init(watchdog)
            except BaseException:
                if watchdog is not None:
                    watchdog.close()
                raise
        session = None
        try:
            session = RaySession(job, self, self._worker_count(local=started_here and not self._joins()))
            session.wait_for_first_worker()
            yield session
        finally:
            if session is not None:
                session.close()
            if started_here:
                ray.shutdown()
            if watchdog is not None:
                watchdog.close()

    def _joins(self) -> bool:
        return bool(self.address or os.environ.get("RAY_ADDRESS"))

    def _init(self, watchdog: _Watchdog | None) -> None:
        options: dict = {"logging_level": logging.WARNING, "configure_logging": True}
        if not self._joins():
            options["include_dashboard"] = False
            temp_dir = Path(self.temp_dir) if self.temp_dir else default_ray_temp_dir()
            if not temp_dir.is_absolute():
                raise ConfigError(f"the Ray temp_dir must be an absolute path, got {str(temp_dir)!r}")
            if len(os.fsencode(temp_dir)) > MAX_RAY_TEMP_DIR:
                raise ExecutorError(
                    f"the Ray temp folder {temp_dir} is too long for Ray's socket paths (at most "
                    f"{MAX_RAY_TEMP_DIR} bytes); set GEOSPARSE_RAY_TMPDIR (or temp_dir) to a shorter folder"
                )
            temp_dir.mkdir(parents=True, exist_ok=True)
            options["_temp_dir"] = str(temp_dir)
        _check_reachable(self.address or os.environ.get("RAY_ADDRESS"))
        try:
            with watchdog.marking() if watchdog else contextlib.nullcontext():
                ray.init(address=self.address, **options)
        except (ConnectionError, RuntimeError, ValueError) as exc:
            where = self.address or os.environ.get("RAY_ADDRESS") or "this machine"
            raise ExecutorError(
                f"cannot start or join Ray at {where}: {_first_line(exc)}; start a cluster with "
                "'ray start --head' and pass its address, or leave --ray-address out to run on this machine"
            ) from None

    def _worker_count(self, local: bool) -> int:
        resources = ray.cluster_resources()
        cpus, gpus = float(resources.get("CPU", 0)), float(resources.get("GPU", 0))
        fits = int(cpus // self.cpus_per_worker)
        if self.gpus_per_worker:
            fits = min(fits, int(gpus // self.gpus_per_worker))
        wanted = int(self.workers) if self.workers else max(fits, 1)
        if wanted > fits:
            message = (
                f"{wanted} worker{'s' if wanted > 1 else ''} of {self.cpus_per_worker:g} CPU and "
                f"{self.gpus_per_worker:g} GPU each {'do' if wanted > 1 else 'does'} not fit the "
                f"Ray cluster's {cpus:g} CPUs and {gpus:g} GPUs"
            )
            if local or fits == 0:
                raise ExecutorError(
                    f"{message}; ask for fewer workers or resources (--workers, --cpus-per-worker, "
                    "--gpus-per-worker), or join a larger cluster with --ray-address"
                )
            warnings.warn(f"{message}; the others start when there is room", stacklevel=3)
        return wanted


#: The longest temp folder Ray's socket paths fit below: AF_UNIX allows 107 bytes, and Ray adds
#: ``/session_YYYY-MM-DD_HH-MM-SS_UUUUUU_PID/sockets/plasma_store`` (about 63).
MAX_RAY_TEMP_DIR = 107 - 64


def default_ray_temp_dir() -> Path:
    """Where a Ray instance started by geosparse keeps its session folders:
    ``$GEOSPARSE_RAY_TMPDIR``, else ``$XDG_CACHE_HOME/geosparse/ray`` (``~/.cache/geosparse/ray``)
    when its path is short enough for Ray's sockets (:data:`MAX_RAY_TEMP_DIR`), else
    ``<system temp>/geosparse-ray-<uid>``."""
    if os.environ.get("GEOSPARSE_RAY_TMPDIR"):
        return Path(os.environ["GEOSPARSE_RAY_TMPDIR"]).expanduser().absolute()
    cache = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    folder = Path(cache).expanduser().absolute() / "geosparse" / "ray"
    if len(os.fsencode(folder)) <= MAX_RAY_TEMP_DIR:
        return folder
    return Path(tempfile.gettempdir()).absolute() / f"geosparse-ray-{os.getuid()}"


class _Watchdog:
    """The :mod:`~geosparse.ray_watchdog` process of a Ray instance started here.

    It holds the read end of a pipe whose write end only this process has (not inheritable), so
    the kernel closes it when this process ends, however it ends; the processes Ray starts
    while :meth:`marking` carry the watchdog's token in their environment.
    """

    def __init__(self) -> None:
        self.token = secrets.token_hex(16)
        read, self._write = os.pipe()  # both ends non-inheritable (PEP 446)
        environment = {k: v for k, v in os.environ.items() if k != TOKEN_VARIABLE}
        try:
            self.process = subprocess.Popen(
                [sys.executable, str(Path(__file__).with_name("ray_watchdog.py")), self.token],
                stdin=read,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
                env=environment,
                start_new_session=True,  # not in the terminal's process group: Ctrl-C is the driver's
            )
        finally:
            os.close(read)

    @contextlib.contextmanager
    def marking(self) -> Iterator[None]:
        """Processes started in the block (Ray's) inherit the token; the variable is restored after."""
        previous = os.environ.get(TOKEN_VARIABLE)
        os.environ[TOKEN_VARIABLE] = self.token
        try:
            yield
        finally:
            if previous is None:
                os.environ.pop(TOKEN_VARIABLE, None)
            else:
                os.environ[TOKEN_VARIABLE] = previous

    def close(self) -> None:
        """End the instance's remaining processes now (the watchdog's end of file) and wait."""
        if self._write is not None:
            os.close(self._write)
            self._write = None
        with contextlib.suppress(subprocess.TimeoutExpired):
            self.process.wait(timeout=30)


class RaySession:
    """The workers of one run (see the module doc); made by :meth:`RayExecutor.start`."""

    def __init__(self, job: FrameJob, executor: RayExecutor, workers: int):
        self.job, self.executor, self.workers = job, executor, workers
        self._options = {
            "num_cpus": executor.cpus_per_worker,
            "num_gpus": executor.gpus_per_worker,
            "max_restarts": 0,  # a dead worker is replaced by the driver, which knows its frame
            "max_task_retries": 0,
        }
        self._job = ray.put(job)
        self._slots: list[_Slot] = []
        self._numbers = 0
        self._units_by_worker: dict[int, int] = {}
        self.lost_workers = 0
        self._start_failures = 0
        self.retried_frames = 0
        self.given_up_frames: list[str] = []
        self.started_workers: list[dict] = []
        self._closed = False
        for _ in range(workers):
            self._start_worker()

    # ------------------------------------------------------------------ workers
    def _start_worker(self) -> None:
        actor = _WorkerActor.options(**self._options).remote()
        self._numbers += 1
        self._slots.append(_Slot(self._numbers, actor, ready=actor.setup.remote(self._job)))

    def _retire(self, slot: _Slot) -> None:
        self._slots.remove(slot)
        with contextlib.suppress(Exception):
            ray.kill(slot.actor)

    def _started(self, slot: _Slot) -> None:
        """Take the result of a worker's setup: ready, or why it is not."""
        try:
            slot.info = {"worker": slot.number, **ray.get(slot.ready)}
        except ray_errors.RayTaskError as exc:  # the job's own code raised: the same on every worker
            self._retire(slot)
            raise _job_error(exc, "a Ray worker could not start") from None
        except _LOST as exc:
            self._retire(slot)
            self.lost_workers += 1
            self._start_failures += 1
            if self._start_failures > self.workers + self.executor.max_retries:
                raise ExecutorError(
                    f"Ray workers keep dying while they start ({self._start_failures} so far; last: "
                    f"{_reason(exc)}); check that geosparse imports on every node and the memory "
                    "each worker needs"
                ) from None
            self._start_worker()
            return
        finally:
            slot.ready = None
        self.started_workers.append(slot.info)

    def wait_for_first_worker(self) -> None:
        """Block until one worker is ready; setup errors surface here, before any work."""
        while not any(s.info for s in self._slots):
            starting = [s for s in self._slots if s.ready is not None]
            done, _ = ray.wait([s.ready for s in starting], num_returns=1, timeout=_POLL_S)
            for slot in starting:
                if slot.ready in done:
                    self._started(slot)
            self._check_start_timeout()

    def _check_start_timeout(self) -> None:
        if not self._slots or any(s.info for s in self._slots):
            return
        waited = time.monotonic() - min(s.since for s in self._slots)
        if waited > self.executor.start_timeout_s:
            raise ExecutorError(
                f"no Ray worker started within {self.executor.start_timeout_s:g} s; the cluster may "
                f"lack the resources each asks for ({self.executor.cpus_per_worker:g} CPU, "
                f"{self.executor.gpus_per_worker:g} GPU) or cannot import geosparse"
            )

    def holders(self) -> dict:
        """Frame id → the actor handle that is working on it now."""
        return {s.task.frame_id: s.actor for s in self._slots if s.task is not None}

    # ------------------------------------------------------------------ the run
    def run(self, tasks: Iterable[FrameTask]) -> Iterator[Any]:
        """Outputs of every unit of ``tasks``, as they arrive from the workers."""
        queue = deque(tasks)
        while queue or any(s.task for s in self._slots):
            for slot in self._slots:
                if slot.idle and queue:
                    slot.task, slot.sent = queue.popleft(), set()
                    slot.stream = slot.actor.run.remote(slot.task)
            waiting = [s for s in self._slots if s.ready is not None or s.stream is not None]
            if not waiting:
                self._start_worker()  # every worker is gone: start one and go on
                continue
            ready, _ = ray.wait(
                [s.ready if s.ready is not None else s.stream for s in waiting],
                num_returns=1,
                timeout=_POLL_S,
            )
            for slot in waiting:
                if slot.ready is not None and slot.ready in ready:
                    self._started(slot)
                elif slot.stream is not None and slot.stream in ready:
                    yield from self._receive(slot, queue)
            self._check_start_timeout()

    def _receive(self, slot: _Slot, queue: deque) -> Iterator[Any]:
        try:
            unit, output = ray.get(next(slot.stream))
        except StopIteration:
            slot.task = slot.stream = None
            return
        except ray_errors.RayTaskError as exc:
            raise _job_error(
                exc,
                f"a Ray worker on {slot.info['host']} failed on frame "
                f"{slot.task.frame_id} (the dataset must be readable at the same path on every node)",
            ) from None
        except _LOST as exc:
            yield from self._worker_lost(slot, exc, queue)
            return
        slot.sent.add(unit)
        self._units_by_worker[slot.number] = self._units_by_worker.get(slot.number, 0) + 1
        yield output

    def _worker_lost(self, slot: _Slot, exc: BaseException, queue: deque) -> Iterator[Any]:
        task = slot.task
        self._retire(slot)
        self.lost_workers += 1
        self._start_worker()
        remaining = tuple(u for u in task.units if u not in slot.sent)
        if not remaining:
            return
        retry = FrameTask(task.position, task.frame_id, remaining, task.attempt + 1)
        if retry.attempt <= self.executor.max_retries:
            self.retried_frames += 1
            queue.appendleft(retry)
            return
        self.given_up_frames.append(task.frame_id)
        message = (
            f"{retry.attempt} Ray workers died while they held frame {task.frame_id} (last: "
            f"{_reason(exc)}); it may need more memory than a worker has, or its node was lost; "
            "run the same command again to retry it"
        )
        for unit in remaining:
            yield self.job.lost(unit, message)

    # ------------------------------------------------------------------ reports
    def progress(self) -> dict:
        fields = {"workers": f"{sum(s.info is not None for s in self._slots)}/{self.workers}"}
        if self.lost_workers:
            fields["lost"] = self.lost_workers
        return fields

    def describe(self) -> dict:
        resources = ray.cluster_resources()
        return {
            "name": "ray",
            "ray_version": ray.__version__,
            "address": self.executor.address or os.environ.get("RAY_ADDRESS") or "local",
            "workers": self.workers,
            "resources_per_worker": {
                "CPU": self.executor.cpus_per_worker,
                "GPU": self.executor.gpus_per_worker,
            },
            "cluster": {
                "nodes": sum(1 for n in ray.nodes() if n.get("Alive")),
                "CPU": resources.get("CPU", 0),
                "GPU": resources.get("GPU", 0),
            },
            "started_workers": self.started_workers,
            "units_by_worker": dict(self._units_by_worker),
            "lost_workers": self.lost_workers,
            "retried_frames": self.retried_frames,
            "given_up_frames": self.given_up_frames,
            "max_retries": self.executor.max_retries,
        }

    def close(self) -> None:
        """Stop every worker (idempotent)."""
        if self._closed:
            return
        self._closed = True
        for slot in list(self._slots):
            self._retire(slot)


def _check_reachable(address: str | None, timeout_s: float = 5.0) -> None:
    """Refuse a ``HOST:PORT`` that does not answer at once (``ray.init`` would retry for minutes)."""
    host, sep, port = (address or "").rpartition(":")
    if not sep or not port.isdigit() or "://" in address:
        return
    try:
        socket.create_connection((host, int(port)), timeout=timeout_s).close()
    except OSError as exc:
        raise ExecutorError(
            f"cannot reach the Ray cluster at {address} ({exc}); check the address of its head node "
            "('ray start --head' prints it), or leave --ray-address out to run on this machine"
        ) from None


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def _reason(exc: BaseException) -> str:
    """Why a worker is gone: Ray's "The actor is dead because ..." line when it has one."""
    lines = [line.strip() for line in str(exc).splitlines()]
    return next((line for line in lines if line.startswith("The actor is dead because")), _first_line(exc))


def _job_error(exc: ray_errors.RayTaskError, what: str) -> GeosparseError:
    """The error a worker's own code raised, as the driver reports it."""
    cause = getattr(exc, "cause", None)
    if isinstance(cause, GeosparseError):
        return type(cause)(f"{what}: {cause}")
    text = f"{type(cause).__name__}: {cause}" if cause is not None else _first_line(exc)
    return ExecutorError(f"{what}: {text}")
