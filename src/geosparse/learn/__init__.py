"""The project's own learned depth completion (install with the ``geosparse[torch]`` extra).

* :class:`DepthCompletionNet` (:mod:`.model`): a small U-Net over RGB, sparse depth, its
  mask, a nearest pre-fill and the distance to the nearest sample, predicting a correction to
  the pre-fill in log depth normalised by the median of the sparse values, and the
  uncertainty of that depth.
* :func:`train` with a :class:`TrainConfig` (:mod:`.training`): training on cached synthetic
  rooms (or any geosparse dataset) with sparse inputs from any mixture of samplers, built on
  :class:`geosparse.torch.FrameDataset` and :class:`geosparse.torch.SparseDepthTransform`;
  resumable and deterministic on CPU. ``geosparse train`` is its command line.
* :func:`save_checkpoint` / :func:`load_model` (:mod:`.checkpoint`): safetensors files with a
  JSON header describing the model; :func:`predict` completes one frame
  at the network's working scale, bounded by the sparse values; :func:`predict_distribution`
  also gives the predictive intervals (:mod:`.inference`).

The ``learned`` completion backend (:mod:`geosparse.completion.learned`) runs these models;
without a checkpoint it uses the one shipped in the package. Importing :mod:`geosparse`
never imports torch; this subpackage does.
"""

from .checkpoint import Checkpoint, load_model, read_checkpoint, save_checkpoint
from .data import HELD_OUT_SCENE_SEEDS, TRAIN_SCENE_SEED, VALIDATION_SCENE_SEED, SceneCache, TrainingTransform
from .inference import Prediction, predict, predict_distribution, torch_threads, working_downscale
from .inputs import frame_inputs, nearest_prefill, pad_frame, padded_size
from .model import INPUT_CHANNELS, DepthCompletionNet, ModelConfig, parameter_count
from .training import TrainConfig, TrainResult, resolve_device, train

__all__ = [
    "DepthCompletionNet",
    "ModelConfig",
    "INPUT_CHANNELS",
    "parameter_count",
    "nearest_prefill",
    "pad_frame",
    "padded_size",
    "frame_inputs",
    "predict",
    "predict_distribution",
    "Prediction",
    "working_downscale",
    "torch_threads",
    "Checkpoint",
    "save_checkpoint",
    "read_checkpoint",
    "load_model",
    "TrainConfig",
    "TrainResult",
    "train",
    "resolve_device",
    "SceneCache",
    "TrainingTransform",
    "TRAIN_SCENE_SEED",
    "VALIDATION_SCENE_SEED",
    "HELD_OUT_SCENE_SEEDS",
]
