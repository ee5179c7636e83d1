"""Checkpoints and resume of a training run: where a run stands (:class:`TrainState`), the
``last.safetensors`` it resumes from, and the calibration of ``best.safetensors``."""

from __future__ import annotations

import contextlib
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch

from ..errors import ConfigError
from ..samplers import resolved_sampler_spec
from .checkpoint import read_checkpoint, save_checkpoint
from .model import DepthCompletionNet, ModelConfig
from .train_config import RUNTIME_SETTINGS, TrainConfig
from .train_data import model_inputs

__all__ = [
    "TrainState",
    "LAST",
    "BEST",
    "save_last",
    "resume",
    "finished",
    "interval_quantiles",
    "calibrate_best",
    "needs_calibration",
]

LAST, BEST = "last.safetensors", "best.safetensors"


@dataclass
class TrainState:
    """Where a run stands: steps done, seconds of training steps (``elapsed_s``), seconds of
    the run's time budget spent (``budget_s``: rendering, training, validation, every call),
    the best validation MAE so far, the rows of train.csv, the budget seconds spent outside the
    training loop (``setup_s``: rendering, loading) and ``done`` once it ended."""

    step: int = 0
    elapsed_s: float = 0.0
    best_val_mae: float = math.inf
    best_step: int | None = None
    history: list = field(default_factory=list)
    budget_s: float = 0.0
    setup_s: float = 0.0
    done: bool = False

    def to_dict(self) -> dict:
        data = asdict(self)
        data["best_val_mae"] = None if not math.isfinite(self.best_val_mae) else self.best_val_mae
        return data

    @classmethod
    def from_dict(cls, data: dict) -> TrainState:
        best = data.get("best_val_mae")
        return cls(
            int(data["step"]),
            float(data["elapsed_s"]),
            math.inf if best is None else float(best),
            data.get("best_step"),
            list(data.get("history", [])),
            float(data.get("budget_s", data["elapsed_s"])),  # runs from before the budget: training time
            float(data.get("setup_s", 0.0)),
            bool(data.get("done", False)),
        )


def finished(config: TrainConfig, state: TrainState) -> bool:
    """Whether the run has nothing left to do (its steps done, or its time spent)."""
    if config.steps is not None:
        return state.step >= config.steps
    return state.done or state.budget_s >= 60.0 * config.minutes


def save_last(path: Path, model, optimizer, state: TrainState, config: TrainConfig, training: dict) -> None:
    """``last.safetensors``: the model, the optimizer and the state, to resume from."""
    save_checkpoint(
        path,
        model,
        optimizer=optimizer,
        training={**training, "step": state.step},
        train_state={**state.to_dict(), "settings": config.settings()},
    )


def resume(path: Path, config: TrainConfig, model, optimizer, device) -> TrainState:
    """Load ``last.safetensors`` into ``model`` and ``optimizer``; ConfigError if it holds a run
    with other settings."""
    checkpoint = read_checkpoint(path)
    train_state = checkpoint.train_state
    if train_state is None:
        raise ConfigError(f"{path} holds no training state; use another --out")
    _check_settings(path, dict(train_state.get("settings", {})), config.settings())
    model.load_state_dict(checkpoint.model_tensors)
    model.to(device, memory_format=torch.channels_last)
    groups = checkpoint.metadata.get("optimizer_param_groups")
    states: dict[int, dict] = {}
    for name, tensor in checkpoint.optimizer_tensors.items():
        index, _, key = name.partition(".")
        states.setdefault(int(index), {})[key] = tensor
    for group in groups:
        if "betas" in group:
            group["betas"] = tuple(group["betas"])
    optimizer.load_state_dict({"state": states, "param_groups": groups})
    return TrainState.from_dict(train_state)


def _check_settings(path: Path, stored: dict, wanted: dict) -> None:
    # a setting that became a runtime one since (log_every) no longer defines the run
    stored = {k: v for k, v in stored.items() if k not in RUNTIME_SETTINGS}
    for settings in (stored, wanted):  # geometry:beta=1 is geometry: the default spelt out
        if isinstance(settings.get("samplers"), list):
            settings["samplers"] = [resolved_sampler_spec(s) for s in settings["samplers"]]
    if isinstance(stored.get("model"), dict):  # a run from before a model setting existed has its default
        with contextlib.suppress(ConfigError, TypeError):
            stored["model"] = ModelConfig.from_dict(stored["model"]).to_dict()
    changed = sorted(k for k in set(stored) | set(wanted) if stored.get(k) != wanted.get(k))
    if changed:
        details = "; ".join(f"{k}: was {stored.get(k)!r}, now {wanted.get(k)!r}" for k in changed[:4])
        raise ConfigError(
            f"{path.parent} holds a run with other settings ({details}); "
            "use another --out, or the original settings to resume"
        )


def interval_quantiles(model: DepthCompletionNet, batches: list[dict], device: torch.device) -> dict:
    """The 68 % and 95 % quantiles of ``|log truth − log prediction| / b`` over the pixels with a
    known truth of ``batches`` (the validation inputs), and how many pixels they come from.

    For a Laplace error they would be ln(1/0.32) = 1.139 and ln 20 = 2.996; the real error is
    more peaked and heavier-tailed, and the quantiles measured on validation data make the
    predicted intervals cover what they claim (:func:`~geosparse.learn.inference.predict_distribution`).
    """
    model.eval()
    ratios = []
    with torch.no_grad():
        for batch in batches:
            depth, log_scale = model.distribution(**model_inputs(batch, device))
            gt = batch["gt"].to(device)
            valid = gt > 0
            error = (torch.log(gt[valid]) - torch.log(depth[valid])).abs() * torch.exp(-log_scale[valid])
            ratios.append(error.cpu().numpy())
    model.train()
    ratios = np.concatenate(ratios)
    q68, q95 = np.quantile(ratios, [0.68, 0.95])
    return {"68": float(q68), "95": float(q95), "pixels": int(ratios.size)}


def calibrate_best(path: Path, batches: list[dict], device: torch.device) -> None:
    """Write the validation quantiles of :func:`interval_quantiles` into the best checkpoint."""
    checkpoint = read_checkpoint(path)
    model = checkpoint.build_model(device, channels_last=True)
    intervals = {**interval_quantiles(model, batches, device), "fitted_on": "the run's validation inputs"}
    save_checkpoint(path, model, training=checkpoint.metadata.get("training"), intervals=intervals)


def needs_calibration(config: TrainConfig, folder: Path) -> bool:
    """Whether ``best.safetensors`` of a finished run still lacks its intervals."""
    best = folder / BEST
    return config.model.uncertainty and best.is_file() and "intervals" not in read_checkpoint(best).metadata
