"""GPU check of the marigold-dc guided loop on the toy random-weight pipeline (needs CUDA).

    python benchmarks/marigold_gpu_check.py          # about a minute on one GPU

1. Agreement, 10 guided steps on a 48x32 frame, every run from the same initial noise (drawn
   on the CPU in float32, so that only the device and the precision differ):
   - CUDA float32 (TF32 off) against CPU float32: max |difference| <= FP32_TOLERANCE_M;
   - CUDA bfloat16, networks and latent (the default on CUDA, Marigold-DC's setting), against
     CPU float32: mean |difference| <= 2 x (CPU bfloat16 against CPU float32) + BF16_SLACK_M.
     bf16 rounding alone moves this random network's result by centimetres, so the bound is
     what the same rounding does on the CPU, not a float tolerance.
2. Time per DDIM step, guided and plain, in bfloat16 and float32 (TF32 as PyTorch's default),
   for a 304x228 frame processed at its own size and at 768 (networks at 768x576, guidance at
   304x228, as in the NYU protocol). A step's time is (t(20 steps) - t(10 steps)) / 10 of a
   whole completion, so image encoding and the final decode do not count; best of 3.

Prints the device, the checks and a Markdown table for docs/marigold.md. Exit status 1 when a
check fails; without CUDA it prints a line starting with "skipped:" and exits 0, measuring nothing.
The toy pipeline is tiny, so its step times show the loop's overhead, not the real model's cost.
"""

from __future__ import annotations

import sys
import time

import numpy as np
import torch

FP32_TOLERANCE_M = 1e-3
BF16_SLACK_M = 0.01
AGREEMENT_STEPS = 10
SEED = 2024


def _frame(width: int, height: int, k: int, seed: int = 0):
    """Random RGB and a tilted-plane depth (metres) sampled at ``k`` pixels."""
    rng = np.random.default_rng(seed)
    rgb = rng.integers(0, 256, (height, width, 3), dtype=np.uint8)
    yy, xx = np.mgrid[:height, :width]
    depth = (1.0 + 2.0 * xx / width + 0.5 * yy / height).astype(np.float32)
    sparse = np.zeros_like(depth)
    points = rng.choice(depth.size, k, replace=False)
    sparse.flat[points] = depth.flat[points]
    return rgb, sparse


def _backend(device: str, dtype: str, **options):
    from geosparse.completion.marigold import MarigoldDCBackend, MarigoldDCConfig
    from geosparse.testing import toy_pipeline

    config = MarigoldDCConfig(
        device=device, dtype=dtype, seed=SEED, **{"processing_resolution": 0, **options}
    )
    return MarigoldDCBackend(config, pipeline=toy_pipeline())


def _guided_from_cpu_noise(device: str, dtype: str, rgb, sparse) -> np.ndarray:
    """10 guided steps on ``device`` in ``dtype`` from float32 CPU noise → (H, W) float32 metres."""
    from geosparse.completion import marigold_guidance as guidance

    backend = _backend(device, dtype, steps=AGREEMENT_STEPS)
    pipe, settings = backend.pipeline, backend.settings
    inputs, _ = guidance.prepare_inputs(
        pipe,
        rgb,
        sparse,
        settings,
        generator=torch.Generator().manual_seed(0),
        device=backend.device,
        dtype=backend.dtype,
    )
    cpu_noise = torch.randn(inputs.image_latent.shape, generator=torch.Generator().manual_seed(SEED))
    state = guidance.start_run(cpu_noise.to(backend.device, backend.dtype), settings, backend.dtype)
    pipe.scheduler.set_timesteps(settings.steps, device=backend.device)
    for t in pipe.scheduler.timesteps:
        guidance.guided_step(pipe, inputs, state, t, settings, backend.dtype)
    return guidance.final_depth(pipe, inputs, state, backend.dtype)


def check_agreement() -> bool:
    rgb, sparse = _frame(48, 32, 20)
    cpu_fp32 = _guided_from_cpu_noise("cpu", "fp32", rgb, sparse)
    cpu_bf16 = _guided_from_cpu_noise("cpu", "bf16", rgb, sparse)
    tf32 = torch.backends.cudnn.allow_tf32, torch.backends.cuda.matmul.allow_tf32
    torch.backends.cudnn.allow_tf32 = torch.backends.cuda.matmul.allow_tf32 = False
    try:
        cuda_fp32 = _guided_from_cpu_noise("cuda", "fp32", rgb, sparse)
    finally:
        torch.backends.cudnn.allow_tf32, torch.backends.cuda.matmul.allow_tf32 = tf32
    cuda_bf16 = _guided_from_cpu_noise("cuda", "bf16", rgb, sparse)
    fp32_max = float(np.abs(cuda_fp32 - cpu_fp32).max())
    bf16_mean = float(np.abs(cuda_bf16 - cpu_fp32).mean())
    cpu_bf16_mean = float(np.abs(cpu_bf16 - cpu_fp32).mean())
    bf16_bound = 2 * cpu_bf16_mean + BF16_SLACK_M
    ok_fp32, ok_bf16 = (
        fp32_max <= FP32_TOLERANCE_M,
        bool(np.isfinite(cuda_bf16).all()) and bf16_mean <= bf16_bound,
    )
    print(f"agreement, {AGREEMENT_STEPS} guided steps, 48x32, same CPU noise:")
    print(
        f"  CUDA fp32 (TF32 off) vs CPU fp32: max |diff| {fp32_max:.2e} m "
        f"(tolerance {FP32_TOLERANCE_M:.0e}) {'ok' if ok_fp32 else 'FAILED'}"
    )
    print(
        f"  CUDA bf16 vs CPU fp32: mean |diff| {bf16_mean:.4f} m, max "
        f"{np.abs(cuda_bf16 - cpu_fp32).max():.4f} m "
        f"(bound {bf16_bound:.4f} = 2 x CPU bf16's {cpu_bf16_mean:.4f} + {BF16_SLACK_M}) "
        f"{'ok' if ok_bf16 else 'FAILED'}"
    )
    print(f"  CUDA bf16 vs CPU bf16: mean |diff| {np.abs(cuda_bf16 - cpu_bf16).mean():.4f} m (not checked)")
    return ok_fp32 and ok_bf16


def _seconds(backend, rgb, sparse, repeats: int = 3) -> float:
    backend.complete(rgb, sparse)  # warm-up: kernels, allocator, lazy initialisation
    best = np.inf
    for _ in range(repeats):
        torch.cuda.synchronize()
        start = time.perf_counter()
        backend.complete(rgb, sparse)
        torch.cuda.synchronize()
        best = min(best, time.perf_counter() - start)
    return best


def ms_per_step(dtype: str, guidance: bool, resolution: int, rgb, sparse) -> float:
    times = {}
    for steps in (10, 20):
        backend = _backend("cuda", dtype, steps=steps, guidance=guidance, processing_resolution=resolution)
        times[steps] = _seconds(backend, rgb, sparse)
    return (times[20] - times[10]) / 10 * 1e3


def main() -> int:
    if not torch.cuda.is_available():
        print(f"skipped: CUDA is not available (torch {torch.__version__}); nothing was measured")
        return 0
    print(f"device: {torch.cuda.get_device_name()}, torch {torch.__version__}, CUDA {torch.version.cuda}")
    agreed = check_agreement()
    rgb, sparse = _frame(304, 228, 500)
    print("\n| networks at | dtype | plain ms/step | guided ms/step | guided/plain |")
    print("|---|---|---|---|---|")
    for resolution, label in ((0, "304x228"), (768, "768x576")):
        for dtype in ("bf16", "fp32"):
            plain = ms_per_step(dtype, False, resolution, rgb, sparse)
            guided = ms_per_step(dtype, True, resolution, rgb, sparse)
            print(f"| {label} | {dtype} | {plain:.2f} | {guided:.2f} | {guided / plain:.2f} |", flush=True)
    return 0 if agreed else 1


if __name__ == "__main__":
    sys.exit(main())
