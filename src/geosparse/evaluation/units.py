"""The unit of an evaluation: one (frame, K, sampler, seed, backend), reproducible from these alone.

A unit's sparse input is drawn with a generator derived from (seed, frame id, K, sampler spec)
only, so the samples do not depend on the order of the work, on the backends or on resumption,
and every backend (and every figure that redraws it) completes the same sparse input.
"""

from __future__ import annotations

import time
import zlib

import numpy as np

from ..datasets import Frame
from ..geometry import SurfaceNormals, estimate_normals
from ..samplers import SparseSample, sample
from .config import EvaluationConfig, canonical_spec

__all__ = ["unit_rng", "unit_key", "frame_units", "prepare_frame", "draw_unit_sample"]


def unit_rng(seed: int, frame_id: str, k: int, sampler: str) -> np.random.Generator:
    """The generator of one unit, a pure function of (seed, frame id, K, sampler spec)."""
    entropy = [int(seed), zlib.crc32(frame_id.encode()), int(k), zlib.crc32(canonical_spec(sampler).encode())]
    return np.random.default_rng(np.random.SeedSequence(entropy))


def unit_key(record: dict) -> tuple:
    return (record["frame"], int(record["k"]), record["sampler"], int(record["seed"]), record["backend"])


def frame_units(frame_id: str, config: EvaluationConfig) -> list[tuple]:
    return [
        (frame_id, k, s, seed, b)
        for k in config.ks
        for s in config.samplers
        for seed in config.seeds
        for b in config.backends
    ]


def prepare_frame(dataset, position: int, sample_from: str) -> tuple[Frame, SurfaceNormals | None, float]:
    """Load a frame and its default-option normals (shared by every draw); seconds spent."""
    frame = dataset[position]
    start = time.perf_counter()
    normals = estimate_normals(_source(frame, sample_from), frame.intrinsics) if frame.intrinsics else None
    return frame, normals, time.perf_counter() - start


def _source(frame: Frame, sample_from: str) -> np.ndarray:
    return frame.depth if sample_from == "depth" else frame.gt


def draw_unit_sample(
    frame: Frame, normals, k: int, sampler: str, seed: int, sample_from: str
) -> SparseSample:
    """The sparse input of one unit, reproducible from its parameters; the frame's own sparse
    points (``frame.extra["sparse"]``, if any) go to the samplers that use them (``given``)."""
    return sample(
        _source(frame, sample_from),
        k,
        sampler=sampler,
        intrinsics=frame.intrinsics,
        rng=unit_rng(seed, frame.id, k, sampler),
        rgb=frame.rgb,
        labels=frame.labels,
        normals=normals,
        given=frame.extra.get("sparse"),
    )
