"""The experiment runner: every (frame, K, sampler, seed, backend) unit, resumable.

:func:`evaluate_pending` draws, for every frame and K, the sparse input of every sampler and
seed, completes it with every backend (:func:`~geosparse.completion.complete_with_uncertainty`:
the depth, with the backend's predictive intervals where it gives them), measures it against
the GT and appends one JSON record per unit to ``out_dir/results.jsonl``. Re-running with the
same output folder skips the finished units; changing a setting that would mix incompatible
results (dataset, its options, ``sample_from``, ``exclude_sampled``; compared as resolved
settings, see :mod:`~geosparse.evaluation.resume`) is refused. A unit's sparse input depends on its
parameters alone (:mod:`geosparse.evaluation.units`). The report and the figures are made
from the records afterwards (:mod:`geosparse.evaluation.pipeline`).

Per-record measures beyond the depth metrics are functions registered with
:func:`register_measure`; each gets a :class:`UnitContext` and returns a dict of numbers.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import time
import traceback
import warnings
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ..completion import Completion, check_backend_spec, complete_with_uncertainty, get_backend
from ..datasets import Frame, check_dataset_options, open_dataset
from ..errors import BackendTimeoutError, ConfigError, PluginError, WorkerLostError
from ..executors import FrameTask, LocalExecutor
from ..io import atomic_write
from ..outputs import LOCK_FILE, OutputSet, exclusive
from ..samplers import SparseSample, check_sampler_spec
from ..timelimit import time_limit
from .config import FIXED_SETTINGS, EvaluationConfig
from .edges import edge_metrics
from .metrics import calibration_metrics, coverage, depth_metrics, evaluation_mask, sample_error
from .records import record_problem
from .resume import changed_settings, read_settings
from .units import draw_unit_sample, frame_units, prepare_frame, unit_key

__all__ = [
    "UnitContext",
    "register_measure",
    "RunRecords",
    "open_backends",
    "check_specs",
    "EvaluationJob",
    "FrameEvaluator",
    "exclusive",
    "run_folder",
    "LOCK_FILE",
    "evaluate_pending",
    "ResultsStore",
    "RESULTS_FILE",
    "unique_records",
    "CONFIG_FILE",
    "MEASURES",
    "open_configured_dataset",
    "select_frames",
]

#: Backends the local executor keeps in one process (:attr:`EvaluationJob.single_process`).
SINGLE_PROCESS_BACKENDS = frozenset({"marigold-dc"})
RESULTS_FILE = "results.jsonl"
CONFIG_FILE = "config.json"


# ----------------------------------------------------------------------------- measures
@dataclass
class UnitContext:
    """What a per-record measure may look at.

    ``valid`` is (H, W) bool, the GT pixels that count (GT > 0, inside ``frame.eval_mask``);
    ``metric_mask`` is ``valid`` less the sampled pixels when those are excluded.
    ``completion`` is the backend's :class:`~geosparse.completion.Completion` (its ``depth`` is
    ``prediction``, (H, W) float32 metres); left out, it is ``prediction`` with no uncertainty.
    """

    frame: Frame
    sample: SparseSample
    prediction: np.ndarray
    valid: np.ndarray
    metric_mask: np.ndarray
    sample_from: str
    completion: Completion | None = None

    def __post_init__(self):
        if self.completion is None:
            self.completion = Completion(self.prediction)


Measure = Callable[[UnitContext], dict]
#: The measures :func:`register_measure` registered, by name: each adds its fields to every record.
MEASURES: dict[str, Measure] = {}


def register_measure(name: str) -> Callable[[Measure], Measure]:
    """Register ``fn(context: UnitContext) -> {field: number}``; its fields join every record."""

    def decorate(fn: Measure) -> Measure:
        MEASURES[name] = fn
        return fn

    return decorate


@register_measure("coverage")
def _coverage(ctx: UnitContext) -> dict:
    """Mean distance (pixels) from a valid GT pixel to its nearest sample."""
    return {"coverage": coverage(ctx.sample.mask, ctx.valid)}


@register_measure("input_error")
def _input_error(ctx: UnitContext) -> dict:
    """Error of the sampled input values against GT, when they are not the GT's (a sampled
    depth other than the GT, or a frame's own sparse points that differ from it)."""
    source = ctx.frame.depth if ctx.sample_from == "depth" else ctx.frame.gt
    gt_values = ctx.frame.gt[ctx.sample.rows, ctx.sample.cols]
    if (source is ctx.frame.gt or np.array_equal(source, ctx.frame.gt)) and np.array_equal(
        ctx.sample.values, gt_values
    ):
        return {}
    return sample_error(ctx.sample.values, gt_values)


@register_measure("calibration")
def _calibration(ctx: UnitContext) -> dict:
    """``n_bounded`` (pixels the backend's output bound changed) of every completion; with a
    backend's predictive intervals also their calibration on the pixels of the MAE
    (:func:`~geosparse.evaluation.metrics.calibration_metrics`). A backend without intervals
    gets no calibration field, not a null one."""
    completion = ctx.completion
    fields = {"n_bounded": int(completion.bounded)}
    if completion.has_uncertainty:
        fields.update(
            calibration_metrics(
                completion.depth,
                ctx.frame.gt,
                completion.half_width_68,
                completion.half_width_95,
                ctx.metric_mask,
            )
        )
    return fields


@register_measure("edges")
def _edges(ctx: UnitContext) -> dict:
    """Depth-edge errors on the pixels of the MAE (:func:`~geosparse.evaluation.edges.edge_metrics`):
    iBims-1 ``eps_acc``, ``eps_comp`` (pixels) and the MAE / RMSE in and off the band around the
    GT's discontinuities (metres); NaN (``null``) where the GT has no edge."""
    return edge_metrics(ctx.prediction, ctx.frame.gt, ctx.metric_mask)


# ----------------------------------------------------------------------------- results file
class ResultsStore:
    """``results.jsonl``: one JSON record per line, appended atomically.

    A line cut off by a kill (no final newline) is dropped when the store is opened, so the
    next append starts on a fresh line. A line that is not JSON, or that ``check`` (a function
    of a parsed line returning what is wrong with it, or None) refuses, raises
    :class:`ConfigError` with its line number; ``kind`` names what a line should be.
    """

    def __init__(
        self, path, check: Callable[[object], str | None] | None = None, kind: str = "results record"
    ):
        self.path = Path(path)
        self.check, self.kind = check, kind
        self._drop_partial_line()

    def _drop_partial_line(self) -> None:
        if not self.path.is_file() or self.path.stat().st_size == 0:
            return
        data = self.path.read_bytes()
        if data.endswith(b"\n"):
            return
        keep = data.rfind(b"\n") + 1
        with open(self.path, "r+b") as fh:
            fh.truncate(keep)

    def records(self) -> list[dict]:
        if not self.path.is_file():
            return []
        records = []
        for number, line in enumerate(self.path.read_text().splitlines(), 1):
            if not line.strip():
                continue
            try:
                record = json.loads(line)
            except ValueError:
                raise ConfigError(
                    f"{self.path} line {number} is not JSON; remove that line to resume"
                ) from None
            problem = self.check(record) if self.check else None
            if problem:
                raise ConfigError(
                    f"{self.path} line {number} is not a {self.kind} ({problem}); remove that line to resume"
                )
            records.append(record)
        return records

    def append(self, record: dict) -> None:
        line = (json.dumps(_json_safe(record), sort_keys=True) + "\n").encode()
        fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            os.write(fd, line)  # one write on an O_APPEND descriptor: the line lands whole
            os.fsync(fd)
        finally:
            os.close(fd)


def _json_safe(value):
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, (np.floating, float)):
        return None if not math.isfinite(float(value)) else float(value)
    if isinstance(value, np.integer):
        return int(value)
    return value


# ----------------------------------------------------------------------------- the run
@dataclass
class RunRecords:
    """What :func:`evaluate_pending` leaves for the report and the figures.

    records : every record of ``results.jsonl``, in file order.
    frames : (dataset position, frame id) of the run's frames, in order.
    dataset : the opened dataset.
    n_run : the number of units evaluated by this call.
    """

    records: list[dict]
    frames: list[tuple[int, str]]
    dataset: Sequence[Frame]
    n_run: int


def open_backends(config: EvaluationConfig) -> dict:
    """Backend spec → backend, for every backend of ``config``, once every spec is checked.

    A backend from outside geosparse whose factory raises maps to its
    :class:`~geosparse.errors.PluginError`: its units are recorded as failed, the others run."""
    check_specs(config)
    backends = {}
    for spec in config.backends:
        try:
            backends[spec] = get_backend(spec)
        except PluginError as exc:
            backends[spec] = exc
    return backends


def progress_label(config: EvaluationConfig) -> str:
    """The progress bar's name: the phase it measures (``evaluate synthetic, protocol sensor``),
    so that the bars of several evaluations in one command tell them apart."""
    protocol = config.dataset_options.get("protocol")
    return f"evaluate {config.dataset}" + (f", protocol {protocol}" if protocol else "")


def evaluate_pending(config: EvaluationConfig, out: Path, session) -> RunRecords:
    """Evaluate the units of ``config`` that ``out`` holds no successful record of; append theirs.

    The caller holds :func:`exclusive` on ``out``; ``session`` is an executor session
    (:mod:`geosparse.executors`) started with :class:`EvaluationJob` of ``config``. Records
    are appended in the order they arrive; a unit that already has a record from this call,
    or a successful one on disk, is never appended again.
    """
    store = ResultsStore(out / RESULTS_FILE, check=record_problem)
    stored = unique_records(store.records(), store.path)
    _check_compatible(config, out, has_results=bool(stored))
    dataset = open_configured_dataset(config)
    frames = select_frames(dataset, config)
    _remember_settings(config, out)  # only once the dataset opened: a typo must not stick
    finished = {unit_key(r) for r in stored if r.get("status") == "ok"}
    todo = [
        FrameTask(pos, fid, tuple(u for u in frame_units(fid, config) if u not in finished))
        for pos, fid in frames
    ]
    todo = [t for t in todo if t.units]
    n_pending = sum(len(t.units) for t in todo)
    desc = progress_label(config)
    with tqdm(
        total=n_pending, unit="unit", disable=not config.progress, desc=desc, dynamic_ncols=True
    ) as bar:
        for record in session.run(todo):
            key = unit_key(record)
            if key in finished:
                continue
            finished.add(key)
            store.append(record)
            bar.update(1)
            if postfix := session.progress():
                bar.set_postfix(postfix, refresh=False)
    return RunRecords(unique_records(store.records(), store.path, quiet=True), frames, dataset, n_pending)


def unique_records(records: list[dict], path, quiet: bool = False) -> list[dict]:
    """``records`` with at most one successful record per unit.

    A successful record repeated exactly (a file joined twice, say) is dropped, with a warning
    unless ``quiet``; two successful records of one unit that differ are
    :class:`~geosparse.errors.ConfigError` naming the unit: which one holds is not for the
    report to guess. Failed records stay (a unit may fail before it succeeds).
    """
    kept, first, dropped = [], {}, []
    for record in records:
        if record.get("status") != "ok":
            kept.append(record)
            continue
        key = unit_key(record)
        if key not in first:
            first[key] = record
            kept.append(record)
        elif record == first[key]:
            dropped.append(key)
        else:
            frame, k, sampler, seed, backend = key
            fields = sorted(
                n for n in record.keys() | first[key].keys() if record.get(n) != first[key].get(n)
            )
            raise ConfigError(
                f"{path} holds two different successful records of frame {frame!r} K={k} {sampler!r} "
                f"seed {seed} {backend!r} (they differ in {', '.join(fields[:4])}); remove the wrong line "
                "to resume"
            )
    if dropped and not quiet:
        frame, k, sampler, seed, backend = dropped[0]
        warnings.warn(
            f"{path} holds {len(dropped)} exact repeats of successful records (the first: frame {frame!r} "
            f"K={k} {sampler!r} seed {seed} {backend!r}); each unit is counted once",
            stacklevel=2,
        )
    return kept


@contextlib.contextmanager
def run_folder(
    job, dataset_path, out_dir, executor=None, owner: str = "evaluate"
) -> Iterator[tuple[object, Path]]:
    """Check ``out_dir`` as the output folder of a run over a dataset (not the dataset's own
    ``dataset_path``, writable, not another command's than ``owner``'s;
    :class:`~geosparse.outputs.OutputSet`), start ``executor``
    (default :class:`~geosparse.executors.LocalExecutor`) on ``job``, then create the folder and
    hold its :func:`exclusive` lock; yields the executor session and the folder.

    The workers start before the folder is created, so a run that fails before its first
    result leaves no folder it created behind.
    """
    outputs = OutputSet()
    outputs.input(dataset_path, "dataset path")
    folder = outputs.folder(out_dir, "output folder", owner=owner)
    outputs.check()
    executor = executor or LocalExecutor()
    with executor.start(job) as session, outputs.commit() as staged, exclusive(staged[folder]):
        yield session, staged[folder]


def _check_compatible(config: EvaluationConfig, out: Path, has_results: bool) -> None:
    """Refuse settings that differ from those the folder's results were made with."""
    path = out / CONFIG_FILE
    if not has_results:
        return
    if not path.is_file():
        raise ConfigError(f"{out} has {RESULTS_FILE} but no {CONFIG_FILE}; use another --out")
    changed = changed_settings(read_settings(path), config.fixed_settings(), FIXED_SETTINGS)
    if changed:
        details = "; ".join(changed)
        raise ConfigError(
            f"{out} holds results made with other settings ({details}); "
            "use another --out, or the original settings to resume"
        )


def _remember_settings(config: EvaluationConfig, out: Path) -> None:
    with atomic_write(out / CONFIG_FILE) as tmp:
        tmp.write_text(json.dumps(config.fixed_settings(), indent=2, sort_keys=True) + "\n")


def open_configured_dataset(config: EvaluationConfig):
    """The dataset reader ``config`` names, opened with its options."""
    return open_dataset(config.dataset, **config.dataset_options)


def select_frames(dataset, config: EvaluationConfig) -> list[tuple[int, str]]:
    """(position in the dataset, frame id) of the frames to evaluate, in dataset order."""
    ids = getattr(dataset, "ids", None)
    if ids is None:  # a reader without an id list: the ids come from the frames themselves
        ids = [dataset[i].id for i in range(len(dataset))]
    frames = list(enumerate(ids))
    if config.frames is not None:
        position = {fid: pos for pos, fid in frames}
        missing = [f for f in config.frames if f not in position]
        if missing:
            raise ConfigError(
                f"frames {missing[:5]} are not in the dataset; its ids look like {list(ids)[:5]}"
            )
        frames = [(position[f], f) for f in config.frames]
    if config.limit is not None:
        frames = frames[: config.limit]
    return frames


def _failure(unit: tuple, exc: BaseException, stage: str) -> dict:
    frame_id, k, sampler, seed, backend = unit
    return {
        "frame": frame_id,
        "k": k,
        "sampler": sampler,
        "seed": seed,
        "backend": backend,
        "status": "failed",
        "stage": stage,
        "error": f"{type(exc).__name__}: {exc}",
        "traceback": "".join(traceback.format_exception(exc, limit=4)),
    }


def measure_unit(
    frame: Frame,
    drawn: SparseSample,
    completion: Completion | np.ndarray,
    exclude_sampled: bool,
    sample_from: str,
) -> dict:
    """Depth metrics of one completion (a :class:`Completion`, or its bare (H, W) depth) plus
    every registered measure."""
    if not isinstance(completion, Completion):
        completion = Completion(np.asarray(completion))
    valid = evaluation_mask(frame.gt, frame.eval_mask)
    metric_mask = valid & ~drawn.mask if exclude_sampled else valid
    result = depth_metrics(completion.depth, frame.gt, metric_mask)
    result["n_eval_pixels"] = int(metric_mask.sum())
    ctx = UnitContext(frame, drawn, completion.depth, valid, metric_mask, sample_from, completion)
    for fn in MEASURES.values():
        result.update(fn(ctx))
    return result


def _evaluate_frame(dataset, position, frame_id, units, config, backends) -> Iterator[dict]:
    """Records of the pending units of one frame; failures become records too."""
    try:
        frame, normals, t_normals = prepare_frame(dataset, position, config.sample_from)
        if frame.id != frame_id:
            raise ConfigError(f"dataset returned frame {frame.id!r} at the position of {frame_id!r}")
    except Exception as exc:
        for unit in units:
            yield _failure(unit, exc, "load")
        return
    draws: dict[tuple, list[tuple]] = {}
    for unit in units:
        draws.setdefault(unit[1:4], []).append(unit)
    for (k, sampler, seed), group in draws.items():
        start = time.perf_counter()
        try:
            drawn = draw_unit_sample(frame, normals, k, sampler, seed, config.sample_from)
        except Exception as exc:
            for unit in group:
                yield _failure(unit, exc, "sample")
            continue
        t_sample = time.perf_counter() - start
        for unit in group:
            backend = unit[4]
            if isinstance(backends[backend], Exception):  # a plugin whose factory raised
                yield _failure(unit, backends[backend], "build")
                continue
            start = time.perf_counter()
            try:
                with time_limit(config.unit_timeout_s, _too_slow(backend, frame_id)):
                    completion = complete_with_uncertainty(
                        backends[backend], frame.rgb, drawn.depth, frame.intrinsics
                    )
                t_complete = time.perf_counter() - start
                metrics = measure_unit(frame, drawn, completion, config.exclude_sampled, config.sample_from)
                t_measure = time.perf_counter() - start - t_complete
            except Exception as exc:
                yield _failure(unit, exc, "complete")
                continue
            yield {
                "frame": frame_id,
                "k": k,
                "sampler": sampler,
                "seed": seed,
                "backend": backend,
                "status": "ok",
                "k_drawn": drawn.k,
                **metrics,
                "time_normals_s": t_normals,
                "time_sample_s": t_sample,
                "time_complete_s": t_complete,
                "time_measure_s": t_measure,
            }


def _too_slow(backend: str, frame_id: str) -> Callable[[float], BackendTimeoutError]:
    def error(seconds: float) -> BackendTimeoutError:
        return BackendTimeoutError(
            f"backend {backend!r} took longer than {seconds:g} s on frame {frame_id!r}; raise "
            "--unit-timeout (unit_timeout_s), or make the backend faster"
        )

    return error


# ----------------------------------------------------------------------------- executor job
def check_specs(config: EvaluationConfig) -> None:
    """Refuse an unknown dataset, sampler or backend, or an option one of them does not declare
    or a value that does not fit it, before any unit runs and without building anything (no
    weights load, nothing is drawn, the dataset is not opened)."""
    check_dataset_options(config.dataset, config.dataset_options)
    for spec in config.samplers:
        check_sampler_spec(spec)
    for spec in config.backends:
        check_backend_spec(spec)


@dataclass
class EvaluationJob:
    """The per-frame work of an evaluation, as an executor runs it (:mod:`geosparse.executors`).

    It travels to the workers as ``config`` alone: each worker builds its own backends (weights
    load once per worker) and opens the dataset itself. Measures registered with
    :func:`register_measure` in the driver exist in a worker only if the module that registers
    them is imported there too.
    """

    config: EvaluationConfig

    def check(self) -> None:
        check_specs(self.config)

    @property
    def single_process(self) -> bool:
        """Whether the local executor should keep the frames in one process: a backend that
        holds a model of gigabytes (``marigold-dc``) would be loaded once per worker."""
        return any(check_backend_spec(spec)[0] in SINGLE_PROCESS_BACKENDS for spec in self.config.backends)

    def open(self) -> FrameEvaluator:
        return FrameEvaluator(self.config, open_backends(self.config))

    def lost(self, unit: tuple, message: str) -> dict:
        record = _failure(unit, WorkerLostError(message), "worker")
        record["traceback"] = None
        return record


class FrameEvaluator:
    """One worker's backends and its dataset, opened on the first frame it evaluates."""

    def __init__(self, config: EvaluationConfig, backends: dict):
        self.config, self.backends, self._dataset = config, backends, None

    def run(self, task: FrameTask) -> Iterator[tuple[tuple, dict]]:
        """``(unit key, record)`` of every unit of ``task``, as each is done."""
        if self._dataset is None:
            self._dataset = open_configured_dataset(self.config)
        for record in _evaluate_frame(
            self._dataset, task.position, task.frame_id, task.units, self.config, self.backends
        ):
            yield unit_key(record), record
