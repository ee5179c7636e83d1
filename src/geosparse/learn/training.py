"""Training the depth-completion network: :func:`train` with a :class:`TrainConfig`.

The output folder holds ``last.safetensors`` (model, optimizer and position, written every
``checkpoint_every`` steps, at the end and on Ctrl-C), ``best.safetensors`` (the model with
the lowest validation MAE so far), ``train.csv``, ``curves.png`` and ``run.json``; every file
is written atomically. Running the same configuration into the same folder resumes from
``last.safetensors``. The output folder, and the scene cache folder when one is given, are
checked before anything is rendered or trained (:class:`~geosparse.outputs.OutputSet`: not the
dataset's own folder, not a file, writable); a run that fails before it writes leaves no folder
it created behind, and a second run into a folder that one is writing to is refused.

This module is the loop; the settings are :mod:`.train_config`, the data
:mod:`.train_data`, the checkpoints and resume :mod:`.train_state`, the progress bar and the
files :mod:`.train_log`.

Reproducibility: the model's initial weights come from ``seed``; the order of the training
frames in epoch e from ``(seed, e)``; each sample's crop, sampler, K, sparse pixels, flip and
colour jitter from ``(seed, e, index)`` (:class:`~geosparse.learn.data.TrainingTransform`),
independent of DataLoader workers. The batches of a step are therefore a pure function of the
step, and a resumed run needs only the weights, the optimizer's state and the step: on CPU it
ends with exactly the weights of an uninterrupted run. The learning rate follows a warm-up and
a cosine decay over ``steps``; with ``minutes`` instead, over the run's training time, and
``minutes`` bounds the whole run (rendering, training, validation, the final files), so the
number of steps (and the weights) depend on the machine's speed.
"""

from __future__ import annotations

import contextlib
import math
import signal
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numba
import numpy as np
import torch

from ..outputs import OutputSet, exclusive
from ..threads import apply_threads, plan_threads
from .checkpoint import read_checkpoint, save_checkpoint
from .data import check_samplers
from .model import DepthCompletionNet, laplace_nll, sparse_scale
from .train_config import TrainConfig, TrainResult, log_every_seconds, log_every_steps, resolve_device
from .train_data import RENDER_SHARE, build_data, model_inputs, open_frames, render_scenes, step_batches
from .train_log import Progress, median_rate, run_info, write_csv, write_curves, write_json
from .train_state import (
    BEST,
    LAST,
    TrainState,
    calibrate_best,
    finished,
    interval_quantiles,
    needs_calibration,
    resume,
    save_last,
)

__all__ = [
    "TrainConfig",
    "TrainResult",
    "train",
    "learning_rate",
    "masked_l1",
    "training_loss",
    "validate",
    "interval_quantiles",
    "resolve_device",
]

WARMUP_FRACTION, FINAL_LR_FRACTION = 0.03, 0.05
#: A ``minutes`` run validates about this many times (and at its first step).
VALIDATIONS_PER_RUN = 10
#: Seconds kept for the end of a ``minutes`` run beyond two validations (the final one and the
#: calibration of the best model) and the files as long as they last took: a margin.
FINAL_WRITE_S = 2.0


def learning_rate(base: float, progress: float) -> float:
    """Linear warm-up over the first 3 % of training, then cosine decay to 5 % of ``base``.

    A closed form of the run's ``progress`` in [0, 1] rather than one of torch's step-indexed
    schedulers: a ``minutes`` run does not know its number of steps.
    """
    if progress < WARMUP_FRACTION:
        return base * (progress + 1e-3) / WARMUP_FRACTION
    t = min(1.0, (progress - WARMUP_FRACTION) / (1.0 - WARMUP_FRACTION))
    return base * (FINAL_LR_FRACTION + (1.0 - FINAL_LR_FRACTION) * 0.5 * (1.0 + math.cos(math.pi * t)))


def masked_l1(prediction: torch.Tensor, gt: torch.Tensor, sparse: torch.Tensor) -> torch.Tensor:
    """Mean |prediction − gt| / s over the pixels with gt > 0, s the sample's sparse median.

    Dividing by s makes the loss scale-free, like the network's inputs.
    """
    valid = gt > 0
    error = (prediction - gt).abs() / sparse_scale(sparse)
    return error[valid].mean()


def training_loss(
    prediction: torch.Tensor,
    log_scale: torch.Tensor | None,
    gt: torch.Tensor,
    sparse: torch.Tensor,
    uncertainty_weight: float,
) -> torch.Tensor:
    """:func:`masked_l1` of the depth plus ``uncertainty_weight`` × the Laplace NLL of its
    uncertainty channel (:func:`~geosparse.learn.model.laplace_nll`), in float32."""
    loss = masked_l1(prediction.float(), gt, sparse)
    if log_scale is not None and uncertainty_weight > 0:
        loss = loss + uncertainty_weight * laplace_nll(prediction.float(), log_scale.float(), gt)
    return loss


def validate(model: DepthCompletionNet, batches: list[dict], device: torch.device) -> tuple[float, float]:
    """Mean over frames of the MAE and RMSE (metres) on the pixels with a known truth."""
    model.eval()
    maes, rmses = [], []
    with torch.no_grad():
        for batch in batches:
            prediction = model(**model_inputs(batch, device))
            gt = batch["gt"].to(device)
            for p, g in zip(prediction, gt):
                error = (p - g)[g > 0]
                maes.append(float(error.abs().mean()))
                rmses.append(float(error.square().mean().sqrt()))
    model.train()
    return float(np.mean(maes)), float(np.mean(rmses))


class _Interrupt:
    """Turns the first Ctrl-C into a request to stop after the current step."""

    def __init__(self):
        self.requested = False
        self._previous = None

    def __enter__(self):
        with contextlib.suppress(ValueError):  # not the main thread: no handler, Ctrl-C as usual
            self._previous = signal.signal(signal.SIGINT, self._handle)
        return self

    def _handle(self, signum, frame):
        self.requested = True
        # a second one stops at once
        signal.signal(signal.SIGINT, self._previous or signal.default_int_handler)

    def __exit__(self, *exc):
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
        return False


@contextlib.contextmanager
def _thread_counts(config: TrainConfig) -> Iterator[str]:
    """The run's thread counts (:func:`~geosparse.threads.plan_threads`), restored afterwards."""
    before = torch.get_num_threads(), numba.get_num_threads()
    plan = plan_threads(config.threads, config.workers)
    apply_threads(plan)
    try:
        yield plan
    finally:
        torch.set_num_threads(before[0])
        numba.set_num_threads(before[1])


def train(
    config: TrainConfig,
    *,
    on_step: Callable[[int, dict], None] | None = None,
    started: float | None = None,
) -> TrainResult:
    """Train (or resume training) into ``config.out``; see the module docstring.

    ``on_step(step, row)`` is called after every step (``row`` holds the step's loss, and the
    validation numbers on validation steps). Ctrl-C (SIGINT) stops after the current step,
    saves ``last.safetensors`` and raises :class:`KeyboardInterrupt`. ``started``: the
    ``time.monotonic()`` from which a ``minutes`` budget counts (default now; the command line
    gives its own start, so that the budget bounds the whole command).
    """
    started = time.monotonic() if started is None else started
    outputs = OutputSet()
    outputs.input(config.dataset_options.get("path"), "dataset path")
    folder = outputs.folder(config.out, "output folder", owner="train")
    if config.cache is not None:
        outputs.folder(config.cache, "scene cache folder", owner="scene cache")
    outputs.check()
    device = resolve_device(config.device)
    check_samplers(config.samplers)
    frames = (
        None if config.dataset == "synthetic" else open_frames(config)
    )  # bad options fail before any write
    with (
        outputs.commit() as staged,
        exclusive(staged[folder], "training run"),
        _thread_counts(config) as plan,
    ):
        return _Run(config, staged[folder], device, started, plan).run(frames, on_step)


class _Run:
    """One call of :func:`train`: the model, the optimizer, the state and the clock."""

    def __init__(self, config: TrainConfig, out: Path, device: torch.device, started: float, plan):
        self.config, self.out, self.device, self.started, self.plan = config, out, device, started, plan
        self.wall_started = time.time()
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(config.seed)
            self.model = DepthCompletionNet(config.model)
        self.model.to(device, memory_format=torch.channels_last).train()
        self.optimizer = torch.optim.AdamW(
            self.model.parameters(), lr=config.learning_rate, weight_decay=config.weight_decay
        )
        self.state = TrainState()
        if (out / LAST).is_file():
            self.state = resume(out / LAST, config, self.model, self.optimizer, device)
        self.resumed_from = self.state.step
        self.spent_before = self.state.budget_s
        self.files = {name: out / name for name in (LAST, BEST, "train.csv", "curves.png", "run.json")}
        budget = None if config.minutes is None else 60.0 * config.minutes - self.spent_before
        self.deadline = None if budget is None else started + budget

    def result(self) -> TrainResult:
        s = self.state
        return TrainResult(self.out, s.step, s.best_val_mae, s.best_step, self.resumed_from, self.files)

    def spent(self) -> float:
        """Seconds of the run's budget spent, this call included."""
        return self.spent_before + time.monotonic() - self.started

    def run(self, frames, on_step) -> TrainResult:
        if finished(self.config, self.state):
            if needs_calibration(self.config, self.out):
                calibrate_best(self.out / BEST, self._data(frames, None).validation, self.device)
            return self.result()
        render_deadline = None
        if self.deadline is not None:
            render_deadline = self.started + RENDER_SHARE * (self.deadline - self.started)
        data = self._data(frames, render_deadline)
        self.state.setup_s += time.monotonic() - self.started
        self.info = run_info(self.config, data.description, self.model, self.wall_started, str(self.plan))
        write_json(
            self.out / "run.json", {**self.info, "status": "running", "resumed_from_step": self.resumed_from}
        )
        self.training = {
            key: self.info[key] for key in ("command", "settings", "data", "versions", "machine")
        }
        status = "finished"
        progress = Progress(self.config, self.state.step, self.spent())
        try:
            self._loop(data, progress, on_step)
            if self.config.model.uncertainty and (self.out / BEST).is_file():
                calibrate_best(self.out / BEST, data.validation, self.device)
        except KeyboardInterrupt:
            status = "interrupted"
            raise
        except Exception:
            status = "failed"
            raise
        finally:
            progress.close()
            self._close(status)
        return self.result()

    def _data(self, frames, render_deadline):
        scenes = None
        if self.config.dataset == "synthetic":
            scenes = render_scenes(self.config, render_deadline)
        return build_data(self.config, self.model.multiple, frames, scenes)

    def _loop(self, data, progress: Progress, on_step) -> None:
        config, state = self.config, self.state
        clock = _Clock(config, state)
        with _Interrupt() as interrupt:
            for epoch, batch in step_batches(data, config, state.step, self.plan):
                lr = learning_rate(config.learning_rate, clock.progress(self))
                loss = self._step(batch, lr)
                row = clock.after_step(epoch, batch, loss, lr, self)
                if clock.validation_due():
                    self._validate(row, data, clock)
                    progress.val_mae = row["val_mae"]
                if "samples_per_s" in row or "val_mae" in row:
                    state.history.append(row)
                    write_csv(self.out / "train.csv", state.history)
                progress.update(state.step, loss, clock.rate, self.spent())
                if on_step is not None:
                    on_step(state.step, row)
                if state.step % config.checkpoint_every == 0 or clock.done or interrupt.requested:
                    state.budget_s = self.spent()
                    state.done = clock.done
                    save_last(self.out / LAST, self.model, self.optimizer, state, config, self.training)
                if interrupt.requested:
                    raise KeyboardInterrupt
                if clock.done:
                    return

    def _step(self, batch: dict, lr: float) -> float:
        for group in self.optimizer.param_groups:
            group["lr"] = lr
        inputs = model_inputs(batch, self.device)
        bf16 = self.config.precision == "bf16"
        with torch.autocast(self.device.type, dtype=torch.bfloat16, enabled=bf16):
            prediction, log_scale = self.model.distribution(**inputs)
        gt = batch["gt"].to(self.device)
        loss = training_loss(prediction, log_scale, gt, inputs["sparse"], self.config.uncertainty_weight)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.optimizer.step()
        return float(loss.detach())

    def _validate(self, row: dict, data, clock: _Clock) -> None:
        state = self.state
        began = time.perf_counter()
        row["val_mae"], row["val_rmse"] = validate(self.model, data.validation, self.device)
        if row["val_mae"] < state.best_val_mae:
            state.best_val_mae, state.best_step = row["val_mae"], state.step
            numbers = {"step": state.step, "val_mae": row["val_mae"], "val_rmse": row["val_rmse"]}
            save_checkpoint(self.out / BEST, self.model, training={**self.training, **numbers})
        validated = time.perf_counter()
        write_curves(self.out / "curves.png", [*state.history, row])  # the curve so far, at every validation
        clock.after_validation(validated - began, time.perf_counter() - validated)

    def _close(self, status: str) -> None:
        state = self.state
        if status == "interrupted" and (self.out / LAST).is_file():
            state = self.state = TrainState.from_dict(read_checkpoint(self.out / LAST).train_state)
        write_curves(self.out / "curves.png", state.history)
        summary = {
            "status": status,
            "resumed_from_step": self.resumed_from,
            "steps_done": state.step,
            "train_seconds": state.elapsed_s,
            "budget_seconds": self.spent() if status == "finished" else state.budget_s,
            "wall_seconds_this_call": time.time() - self.wall_started,
            "samples_per_s": median_rate(state.history),
            "best_val_mae": state.to_dict()["best_val_mae"],
            "best_step": state.best_step,
            "finished": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        }
        write_json(self.out / "run.json", {**self.info, **summary})


class _Clock:
    """When to log, validate and stop: by step, and in a ``minutes`` run also by time."""

    def __init__(self, config: TrainConfig, state: TrainState):
        self.config, self.state = config, state
        self.log_steps, self.log_seconds = log_every_steps(config), log_every_seconds(config)
        self.by_time = config.minutes is not None
        self.validation_s: float | None = None
        self.last_validation = -math.inf
        self.interval_start = self.step_clock = self.last_log = time.perf_counter()
        self.losses, self.samples, self.rate, self.done = [], 0, None, False
        self.furthest = 0.0
        self.files_s, self.steps_this_call = 0.0, 0

    def progress(self, run: _Run) -> float:
        """Where the learning-rate schedule stands: steps done, or training time spent."""
        state, config = self.state, self.config
        if not self.by_time:
            return state.step / config.steps
        trained = run.spent() - state.setup_s
        window = 60.0 * config.minutes - state.setup_s - self.reserve()
        self.furthest = max(self.furthest, min(1.0, trained / window) if window > 0 else 1.0)
        return self.furthest

    def reserve(self) -> float:
        """Seconds kept for the end: two validations (the last one and the calibration of the best
        model), the files (as long as they took at the last validation, twice) and a margin. A
        ``minutes`` run validates after its first step (whose time, with the compilation of
        kernels, says little)."""
        if self.validation_s is None:
            return FINAL_WRITE_S
        return 2 * self.validation_s + 2 * self.files_s + FINAL_WRITE_S

    def after_step(self, epoch: int, batch: dict, loss: float, lr: float, run: _Run) -> dict:
        state = self.state
        state.step += 1
        now = time.perf_counter()
        step_s = now - self.step_clock
        state.elapsed_s += step_s
        self.step_clock = now
        self.losses.append(loss)
        self.samples += int(batch["rgb"].shape[0])
        if self.by_time:  # stop unless another step of this one's length still fits
            next_step = step_s if self.steps_this_call else 0.0  # the first one warms up
            self.done = time.monotonic() + next_step + self.reserve() >= run.deadline
        else:
            self.done = finished(self.config, state)
        self.steps_this_call += 1
        row = {"step": state.step, "epoch": epoch, "loss": loss, "lr": lr}
        timed = self.log_seconds is not None and now - self.last_log >= self.log_seconds
        if state.step % self.log_steps == 0 or self.done or timed:
            self.rate = self.samples / max(now - self.interval_start, 1e-9)
            row.update(loss=float(np.mean(self.losses)), samples_per_s=self.rate, elapsed_s=state.elapsed_s)
            self.losses, self.samples, self.interval_start, self.last_log = [], 0, now, now
        return row

    def validation_due(self) -> bool:
        if self.state.step % self.config.validate_every == 0 or self.done:
            return True
        if not self.by_time:
            return False
        return time.monotonic() - self.last_validation >= 60.0 * self.config.minutes / VALIDATIONS_PER_RUN

    def after_validation(self, seconds: float, files_s: float) -> None:
        self.validation_s, self.files_s = seconds, files_s
        seconds += files_s
        self.last_validation = time.monotonic()
        # validation is neither training time nor throughput
        self.step_clock = time.perf_counter()
        self.interval_start += seconds
