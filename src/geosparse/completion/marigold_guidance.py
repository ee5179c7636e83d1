"""Marigold-DC guided denoising (docs/method.md, Marigold-DC) on a diffusers Marigold pipeline.

Marigold predicts affine-invariant depth d ∈ [0, 1] by DDIM denoising of a depth latent
conditioned on the image latent. Marigold-DC turns it into depth completion at test time: at
every DDIM step the clean-latent preview is decoded, mapped to metres with a learned scale and
shift, compared with the sparse depth, and the loss gradient nudges the noisy latent (and the
scale and shift) before the ordinary DDIM update.

This module needs torch and diffusers; :mod:`geosparse.completion.marigold` imports it only
when the backend is built, so that ``import geosparse`` stays light.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

__all__ = [
    "GuidanceSettings",
    "affine_to_metric",
    "guidance_loss",
    "predicted_noise",
    "ensemble_median",
    "noise_generator",
    "GuidanceInputs",
    "RunState",
    "prepare_inputs",
    "start_run",
    "guided_step",
    "final_depth",
    "guided_runs",
    "guided_completion",
]


@dataclass(frozen=True)
class GuidanceSettings:
    """How one guided completion runs.

    steps : DDIM steps (trailing timestep spacing is set on the scheduler by the caller).
    ensemble : independent runs whose per-pixel median is the result.
    processing_resolution : long side (pixels) the image is resized to for the networks;
        0 = the input size. Guidance always compares at the input resolution.
    lr_latent, lr_affine : Adam learning rates of the noisy latent and of (s, t).
    guidance : False runs plain Marigold denoising with (s, t) at their initial value, the
        control that shows what the sparse depth adds.
    latent_dtype : dtype of the noisy latent and its Adam state; None = the networks' dtype
        (Marigold-DC: the latent takes the image latent's dtype, bfloat16 on a GPU). s and t
        are float32 either way.
    """

    steps: int = 50
    ensemble: int = 1
    processing_resolution: int = 768
    lr_latent: float = 0.05
    lr_affine: float = 0.005
    guidance: bool = True
    latent_dtype: torch.dtype | None = None


def affine_to_metric(
    d: torch.Tensor, scale: torch.Tensor, shift: torch.Tensor, sparse_min: float, sparse_max: float
) -> torch.Tensor:
    """Affine-invariant depth → metres: s²·(c_max − c_min)·d + t²·c_min.

    The squares keep both terms non-negative, so the output is a valid depth for any (s, t);
    with s = t = 1 the range [0, 1] of d maps onto the range of the sparse depths.
    """
    return scale**2 * (sparse_max - sparse_min) * d + shift**2 * sparse_min


def guidance_loss(prediction: torch.Tensor, sparse: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean absolute plus mean squared error (metres, metres²) at the pixels where ``mask`` is set."""
    residual = prediction[mask] - sparse[mask]
    return residual.abs().mean() + residual.square().mean()


def predicted_noise(
    latent: torch.Tensor, clean_latent: torch.Tensor, alpha_bar: torch.Tensor
) -> torch.Tensor:
    """The noise ε̂ implied by x_t = √ᾱ·x̂0 + √(1−ᾱ)·ε̂, whatever the model predicts (ε, v or x0)."""
    return (latent - alpha_bar.sqrt() * clean_latent) / (1 - alpha_bar).sqrt()


def ensemble_median(predictions: list[np.ndarray]) -> np.ndarray:
    """Per-pixel median of E (H, W) depth maps, float32.

    For an even E it is the lower of the two middle values (``torch.median``'s definition, the one
    Marigold-DC uses), not their mean: every output value is one of the runs' values.
    """
    stack = np.stack(predictions)
    middle = (len(predictions) - 1) // 2
    return np.partition(stack, middle, axis=0)[middle].astype(np.float32)


def noise_generator(seed: int | None, device: torch.device) -> torch.Generator:
    """The generator of the initial noise: on ``device`` (as Marigold-DC), seeded with ``seed``.

    ``seed=None`` seeds it from the system's entropy. The same seed gives the same noise on one
    kind of device; a CUDA generator draws other numbers than a CPU one.
    """
    generator = torch.Generator(device)
    if seed is None:
        generator.seed()
    else:
        generator.manual_seed(int(seed))
    return generator


@dataclass(frozen=True)
class GuidanceInputs:
    """What every run of one image is conditioned on and guided by.

    image_latent : (1, 4, h, w) in the networks' dtype, the VAE latent of the image at the
        processing resolution, padded to multiples of 8. text : (1, n, C) empty-prompt embedding.
    sparse : (1, 1, H, W) float32 metres at the input resolution, 0 = missing; mask : sparse > 0.
    sparse_min, sparse_max : c_min, c_max of the affine map (metres).
    padding : the processing-resolution image's padding, removed from every decoded depth.
    """

    image_latent: torch.Tensor
    text: torch.Tensor
    sparse: torch.Tensor
    mask: torch.Tensor
    sparse_min: float
    sparse_max: float
    padding: tuple[int, int]


@dataclass
class RunState:
    """One trajectory between DDIM steps.

    latent : (1, 4, h, w) noisy depth latent (the optimised leaf when guided);
    scale, shift : (1,) float32, the s and t of :func:`affine_to_metric`;
    optimizer : Adam over the latent and (s, t), None without guidance.
    """

    latent: torch.Tensor
    scale: torch.Tensor
    shift: torch.Tensor
    optimizer: torch.optim.Adam | None


def prepare_inputs(
    pipe,
    rgb: np.ndarray,
    sparse: np.ndarray,
    settings: GuidanceSettings,
    *,
    generator: torch.Generator,
    device: torch.device,
    dtype: torch.dtype,
) -> tuple[GuidanceInputs, torch.Tensor]:
    """The inputs of one image's runs and their initial noise, (E, 4, h, w) in the networks' dtype.

    The noise is drawn by ``pipe.prepare_latents`` from ``generator`` (on its device, then moved).
    """
    with torch.no_grad():
        image, padding, _ = pipe.image_processor.preprocess(
            rgb, settings.processing_resolution, "bilinear", device, dtype
        )
        image_latent, noise = pipe.prepare_latents(image, None, generator, settings.ensemble, 1)
    sparse_t = torch.from_numpy(np.ascontiguousarray(sparse, dtype=np.float32)).to(device)[None, None]
    mask = sparse_t > 0
    inputs = GuidanceInputs(
        image_latent=image_latent[:1],
        text=pipe.empty_text_embedding.to(device=device, dtype=dtype),
        sparse=sparse_t,
        mask=mask,
        sparse_min=float(sparse_t[mask].min()),
        sparse_max=float(sparse_t[mask].max()),
        padding=padding,
    )
    return inputs, noise


def start_run(noise: torch.Tensor, settings: GuidanceSettings, dtype: torch.dtype) -> RunState:
    """The state before the first step: ``noise`` (1, 4, h, w) as latent, s = t = 1, a fresh Adam.

    The latent is held in ``settings.latent_dtype`` (None: the networks' ``dtype``, as Marigold-DC).
    """
    latent_dtype = settings.latent_dtype or dtype
    latent = noise.detach().to(latent_dtype).clone().requires_grad_(settings.guidance)
    scale = torch.ones(1, device=noise.device, requires_grad=settings.guidance)
    shift = torch.ones(1, device=noise.device, requires_grad=settings.guidance)
    optimizer = None
    if settings.guidance:
        optimizer = torch.optim.Adam(
            [
                {"params": [latent], "lr": settings.lr_latent},
                {"params": [scale, shift], "lr": settings.lr_affine},
            ]
        )
    return RunState(latent, scale, shift, optimizer)


def guided_step(
    pipe,
    inputs: GuidanceInputs,
    state: RunState,
    t: torch.Tensor,
    settings: GuidanceSettings,
    dtype: torch.dtype,
) -> None:
    """One DDIM step at timestep ``t``, guided unless ``settings.guidance`` is False; updates ``state``.

    The scheduler's timesteps must be set (``pipe.scheduler.set_timesteps``).
    """
    scheduler = pipe.scheduler
    latent = state.latent
    with torch.set_grad_enabled(settings.guidance):
        unet_in = torch.cat([inputs.image_latent, latent.to(dtype)], dim=1)
        model_out = pipe.unet(unet_in, t, encoder_hidden_states=inputs.text, return_dict=False)[0]
        model_out = model_out.to(latent.dtype)
        clean = scheduler.step(model_out, t, latent).pred_original_sample  # Tweedie x̂0
    if settings.guidance:
        state.optimizer.zero_grad(set_to_none=True)
        d = _decode_at_input_size(pipe, clean, inputs.padding, inputs.sparse.shape[-2:], dtype)
        metric = affine_to_metric(d, state.scale, state.shift, inputs.sparse_min, inputs.sparse_max)
        guidance_loss(metric, inputs.sparse, inputs.mask).backward()
        with torch.no_grad():
            alpha_bar = scheduler.alphas_cumprod.to(latent.device)[t]
            noise_norm = predicted_noise(latent, clean, alpha_bar).norm()
            grad_norm = latent.grad.norm()
            # Marigold-DC (docs/method.md): the guidance gradient gets the scale of this step's denoising
            # signal,
            # which sets how much it counts in Adam's running moments against earlier steps.
            if grad_norm > 0:
                latent.grad.mul_(noise_norm / grad_norm)
        state.optimizer.step()
    with torch.no_grad():
        # In place, so that Adam keeps its moment estimates for the latent across steps.
        latent.copy_(scheduler.step(model_out.detach(), t, latent.detach()).prev_sample)


def final_depth(pipe, inputs: GuidanceInputs, state: RunState, dtype: torch.dtype) -> np.ndarray:
    """The run's result after its last step: the decoded latent in metres, (H, W) float32."""
    with torch.no_grad():
        d = _decode_at_input_size(pipe, state.latent, inputs.padding, inputs.sparse.shape[-2:], dtype)
        metric = affine_to_metric(d, state.scale, state.shift, inputs.sparse_min, inputs.sparse_max)
    return metric[0, 0].float().cpu().numpy()


def _decode_at_input_size(pipe, clean_latent, padding, size, dtype) -> torch.Tensor:
    """(1, 4, h, w) latent → (1, 1, H, W) float32 affine-invariant depth in [0, 1] at the input size."""
    d = pipe.decode_prediction(clean_latent.to(dtype))  # mean of the 3 decoded channels, in [0, 1]
    d = pipe.image_processor.unpad_image(d, padding).float()
    if tuple(d.shape[-2:]) != tuple(size):
        d = F.interpolate(d, size=tuple(size), mode="bilinear", align_corners=False)
    return d


def _one_run(
    pipe, inputs: GuidanceInputs, noise: torch.Tensor, settings: GuidanceSettings, dtype: torch.dtype
) -> np.ndarray:
    """One guided (or plain) DDIM trajectory from ``noise`` (1, 4, h, w) → (H, W) float32 metres."""
    state = start_run(noise, settings, dtype)
    pipe.scheduler.set_timesteps(settings.steps, device=noise.device)
    for t in pipe.scheduler.timesteps:
        guided_step(pipe, inputs, state, t, settings, dtype)
    return final_depth(pipe, inputs, state, dtype)


def guided_runs(
    pipe,
    rgb: np.ndarray,
    sparse: np.ndarray,
    settings: GuidanceSettings,
    *,
    seed: int | None,
    device: torch.device,
    dtype: torch.dtype,
    generator: torch.Generator | None = None,
) -> list[np.ndarray]:
    """The ``settings.ensemble`` Marigold-DC runs of one image, each (H, W) float32 metres.

    pipe : a diffusers ``MarigoldDepthPipeline`` (or an object with its ``unet``, ``vae``,
        ``scheduler``, ``image_processor``, ``prepare_latents`` and ``decode_prediction``) whose
        ``empty_text_embedding`` (1, n, C) is set, on ``device`` in ``dtype``.
    rgb : (H, W, 3) uint8. sparse : (H, W) float32 metres, 0 = missing, at least one point.
    seed : seeds the generator of the initial noise, :func:`noise_generator` on ``device``.
    generator : draws the noise instead (e.g. a CPU one, to start a GPU run from the CPU's noise).
    """
    if generator is None:
        generator = noise_generator(seed, device)
    inputs, noise = prepare_inputs(
        pipe, rgb, sparse, settings, generator=generator, device=device, dtype=dtype
    )
    return [_one_run(pipe, inputs, noise[i : i + 1], settings, dtype) for i in range(settings.ensemble)]


def guided_completion(
    pipe,
    rgb: np.ndarray,
    sparse: np.ndarray,
    settings: GuidanceSettings,
    *,
    seed: int | None,
    device: torch.device,
    dtype: torch.dtype,
    generator: torch.Generator | None = None,
) -> np.ndarray:
    """Marigold-DC completion: the per-pixel median of :func:`guided_runs`, (H, W) float32 metres."""
    runs = guided_runs(
        pipe, rgb, sparse, settings, seed=seed, device=device, dtype=dtype, generator=generator
    )
    return ensemble_median(runs)
