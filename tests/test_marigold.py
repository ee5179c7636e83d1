"""The marigold-dc backend on a tiny random-weight Marigold pipeline built here (CPU, offline).

The pipeline (:func:`geosparse.testing.toy_pipeline`) has the real architecture
types (U-Net with 8 input / 4 output channels, a VAE with a downscaling factor of 8, DDIM with
v-prediction and trailing spacing) at toy widths, and an injected empty-text embedding instead of a
tokenizer and text encoder (one variant has a toy CLIP pair, laid out like the real checkpoint).
Its predictions mean nothing; what is tested is the machinery: shapes, determinism, the affine
mapping, that the guidance fits the sparse depth, the ensemble median and the failure paths.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from geosparse.cli import main
from geosparse.completion import get_backend
from geosparse.errors import ConfigError

H, W = 30, 44  # neither a multiple of 8
REPO = Path(__file__).resolve().parents[1]


def _env(**extra) -> dict:
    return {**os.environ, "PYTHONPATH": str(REPO / "src"), **extra}


@pytest.fixture(scope="module")
def pipe():
    """The toy pipeline with an injected empty-text embedding instead of a tokenizer and text encoder."""
    torch = pytest.importorskip("torch")
    pytest.importorskip("diffusers")
    from geosparse.testing import toy_pipeline

    # Two threads on two cores shared with other jobs spin-wait badly on these tiny tensors.
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield toy_pipeline()
    torch.set_num_threads(threads)


@pytest.fixture(scope="module")
def embedding_checkpoint_dir(pipe, tmp_path_factory):
    """``pipe`` saved as a diffusers directory without text encoder, plus its embedding file."""
    from safetensors.torch import save_file

    from geosparse.completion.marigold import EMPTY_TEXT_EMBEDDING_FILE

    root = tmp_path_factory.mktemp("toy-marigold-embedding")
    pipe.save_pretrained(root)
    save_file({"embedding": pipe.empty_text_embedding.contiguous()}, str(root / EMPTY_TEXT_EMBEDDING_FILE))
    return root


@pytest.fixture(scope="module")
def text_pipe_and_dir(pipe, tmp_path_factory):
    """A toy pipeline with tokenizer and text encoder (laid out like the real checkpoint), saved."""
    from geosparse.testing import toy_pipeline

    text_pipe = toy_pipeline(text_encoder=True)
    root = tmp_path_factory.mktemp("toy-marigold-text")
    text_pipe.save_pretrained(root)
    return text_pipe, root


def _scene(seed=0):
    """Random RGB and a tilted-plane depth (metres, 1..3.5)."""
    rng = np.random.default_rng(seed)
    rgb = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
    yy, xx = np.mgrid[:H, :W]
    depth = (1.0 + 2.0 * xx / W + 0.5 * yy / H).astype(np.float32)
    return rgb, depth, rng.permutation(H * W)


def _sparse(depth, order, k):
    sparse = np.zeros_like(depth)
    sparse.flat[order[:k]] = depth.flat[order[:k]]
    return sparse


def _backend(pipe, **options):
    from geosparse.completion.marigold import MarigoldDCBackend, MarigoldDCConfig

    options = {"steps": 3, "processing_resolution": 0, "device": "cpu", "seed": 7, **options}
    return MarigoldDCBackend(MarigoldDCConfig(**options), pipeline=pipe)


@pytest.mark.parametrize(("size", "resolution"), [((H, W), 0), ((H, W), 64), ((23, 37), 0), ((41, 19), 50)])
def test_output_has_the_input_size_and_is_finite_metric_depth(pipe, size, resolution):
    rng = np.random.default_rng(1)
    rgb = rng.integers(0, 256, (*size, 3), dtype=np.uint8)
    sparse = np.zeros(size, np.float32)
    sparse.flat[rng.choice(sparse.size, 15, replace=False)] = rng.uniform(0.5, 4.0, 15)
    dense = _backend(pipe, processing_resolution=resolution).complete(rgb, sparse)
    assert dense.shape == size
    assert dense.dtype == np.float32
    assert np.isfinite(dense).all()
    assert (dense >= 0).all()


def test_same_seed_same_output_other_seed_other_output(pipe):
    rgb, depth, order = _scene()
    sparse = _sparse(depth, order, 20)
    first = _backend(pipe, seed=3).complete(rgb, sparse)
    again = _backend(pipe, seed=3).complete(rgb, sparse)
    other = _backend(pipe, seed=4).complete(rgb, sparse)
    np.testing.assert_array_equal(first, again)
    assert np.abs(first - other).max() > 1e-3


def test_affine_to_metric_matches_the_formula_and_its_gradient():
    torch = pytest.importorskip("torch")
    from geosparse.completion.marigold_guidance import affine_to_metric

    d = torch.tensor([0.0, 0.25, 1.0])
    s = torch.tensor([1.3], requires_grad=True)
    t = torch.tensor([-0.7], requires_grad=True)
    c_min, c_max = 0.8, 4.2
    metric = affine_to_metric(d, s, t, c_min, c_max)
    expected = [1.3**2 * (c_max - c_min) * x + 0.7**2 * c_min for x in (0.0, 0.25, 1.0)]
    np.testing.assert_allclose(metric.detach().numpy(), expected, rtol=1e-6)
    metric.sum().backward()
    np.testing.assert_allclose(s.grad.item(), 2 * 1.3 * (c_max - c_min) * 1.25, rtol=1e-6)
    np.testing.assert_allclose(t.grad.item(), 2 * -0.7 * c_min * 3, rtol=1e-6)
    ones = torch.ones(1)
    # At the initial s = t = 1 the prediction range [0, 1] maps onto the sparse range.
    np.testing.assert_allclose(
        affine_to_metric(torch.tensor([0.0, 1.0]), ones, ones, c_min, c_max).numpy(),
        [c_min, c_max],
        rtol=1e-6,
    )


def test_without_guidance_it_is_plain_marigold_mapped_to_the_sparse_range(pipe):
    """Reference: diffusers' own Marigold pipeline call with the same noise."""
    torch = pytest.importorskip("torch")
    rgb, depth, order = _scene()
    sparse = _sparse(depth, order, 25)
    ours = _backend(pipe, steps=4, guidance=False, seed=11).complete(rgb, sparse)
    plain = pipe(
        rgb,
        num_inference_steps=4,
        ensemble_size=1,
        processing_resolution=0,
        generator=torch.Generator("cpu").manual_seed(11),
        output_type="np",
    ).prediction[0, :, :, 0]
    c_min, c_max = sparse[sparse > 0].min(), sparse.max()
    np.testing.assert_allclose(ours, c_min + (c_max - c_min) * plain, atol=1e-4)


def _errors(pipe, k, guidance, resolution=0):
    """Mean absolute error (m) of a 50-step completion at the K sparse pixels and over the scene."""
    rgb, depth, order = _scene()
    sparse = _sparse(depth, order, k)
    backend = _backend(pipe, steps=50, guidance=guidance, processing_resolution=resolution)
    dense = backend.complete(rgb, sparse)
    return np.abs(dense - sparse)[sparse > 0].mean(), np.abs(dense - depth).mean()


@pytest.mark.parametrize("resolution", [0, 64])  # 64: the networks see the image upscaled 44 → 64
def test_guidance_fits_the_sparse_depth(pipe, resolution):
    plain_points, _ = _errors(pipe, 20, guidance=False, resolution=resolution)
    guided_points, _ = _errors(pipe, 20, guidance=True, resolution=resolution)
    assert guided_points < 0.5 * plain_points


@pytest.mark.slow
def test_more_sparse_points_fit_the_scene_better(pipe):
    _, few_dense = _errors(pipe, 10, guidance=True)
    _, many_dense = _errors(pipe, 160, guidance=True)
    assert many_dense < 0.8 * few_dense


def test_predicted_noise_matches_the_v_prediction_formula(pipe):
    """ε̂ = √ᾱ·v + √(1−ᾱ)·x_t for a v-prediction model, recovered from the scheduler's x̂0."""
    torch = pytest.importorskip("torch")
    from geosparse.completion.marigold_guidance import predicted_noise

    scheduler = pipe.scheduler
    scheduler.set_timesteps(10)
    t = scheduler.timesteps[3]
    generator = torch.Generator().manual_seed(0)
    x_t, v = torch.randn(2, 1, 4, 4, 6, generator=generator)
    clean = scheduler.step(v, t, x_t).pred_original_sample
    alpha_bar = scheduler.alphas_cumprod[t]
    torch.testing.assert_close(
        predicted_noise(x_t, clean, alpha_bar),
        alpha_bar.sqrt() * v + (1 - alpha_bar).sqrt() * x_t,
        rtol=1e-4,
        atol=1e-5,
    )


def test_ensemble_is_the_per_pixel_lower_median_of_its_runs(pipe):
    from geosparse.completion.marigold_guidance import guided_runs

    rgb, depth, order = _scene()
    sparse = _sparse(depth, order, 20)
    backend = _backend(pipe, ensemble=4)
    runs = guided_runs(
        pipe, rgb, sparse, backend.settings, seed=7, device=backend.device, dtype=backend.dtype
    )
    assert len(runs) == 4
    assert min(np.abs(runs[i] - runs[j]).max() for i in range(4) for j in range(i)) > 1e-3
    # Of 4 values the second smallest (torch.median's choice), not the mean of the middle pair.
    np.testing.assert_array_equal(backend.complete(rgb, sparse), np.sort(np.stack(runs), axis=0)[1])


def _reference_guided_trajectory(pipe, rgb, sparse, *, seed, steps, lr_latent, lr_affine):
    """Marigold-DC's guided DDIM steps written out from docs/method.md, Marigold-DC, in float64.

    Returns (latent, s, t) after each step.

    Deliberately slow and independent of the backend: it uses the pipeline's networks (cast to
    float64) and nothing else from diffusers or geosparse — its own noise schedule, x̂0 and ε̂
    for v-prediction, decoding, affine map, loss, gradient rescale, Adam and DDIM update. The
    input must be a multiple of 8 in size (no padding) and processed at its own resolution.
    """
    import copy

    import torch

    net = copy.deepcopy(pipe).to(dtype=torch.float64)
    config = pipe.scheduler.config
    assert (config.beta_schedule, config.prediction_type) == ("scaled_linear", "v_prediction")
    n_train = config.num_train_timesteps
    betas = torch.linspace(config.beta_start**0.5, config.beta_end**0.5, n_train, dtype=torch.float64) ** 2
    alpha_bar = torch.cumprod(1 - betas, dim=0)
    timesteps = [round(n_train - i * n_train / steps) - 1 for i in range(steps)]  # "trailing" spacing
    vae_scale = net.vae.config.scaling_factor
    image = torch.from_numpy(rgb).double().permute(2, 0, 1)[None] / 255 * 2 - 1
    with torch.no_grad():
        image_latent = net.vae.encode(image).latent_dist.mean * vae_scale
    text = pipe.empty_text_embedding.double()
    target = torch.from_numpy(sparse).double()
    mask = target > 0
    c_min, c_max = target[mask].min(), target[mask].max()
    # CPU noise from the seed, drawn in float32 as the networks' dtype is float32.
    latent = torch.randn(image_latent.shape, generator=torch.Generator().manual_seed(seed)).double()
    params = [latent, torch.ones(1, dtype=torch.float64), torch.ones(1, dtype=torch.float64)]
    rates = [lr_latent, lr_affine, lr_affine]
    first_moment = [torch.zeros_like(p) for p in params]
    second_moment = [torch.zeros_like(p) for p in params]
    trajectory = []
    for k, t in enumerate(timesteps, start=1):
        a, a_prev = alpha_bar[t], alpha_bar[max(t - n_train // steps, 0)]
        x, s, shift = (p.detach().requires_grad_(True) for p in params)
        v = net.unet(torch.cat([image_latent, x], dim=1), t, encoder_hidden_states=text).sample
        x0 = a.sqrt() * x - (1 - a).sqrt() * v  # Tweedie estimate for v-prediction
        noise = a.sqrt() * v + (1 - a).sqrt() * x
        d = (net.vae.decode(x0 / vae_scale).sample.mean(dim=1).clamp(-1, 1) + 1) / 2
        metric = s**2 * (c_max - c_min) * d[0] + shift**2 * c_min
        residual = metric[mask] - target[mask]
        loss = residual.abs().mean() + (residual**2).mean()
        grads = list(torch.autograd.grad(loss, [x, s, shift]))
        grads[0] = grads[0] * noise.norm() / grads[0].norm()
        for i, grad in enumerate(grads):  # Adam, betas (0.9, 0.999), eps 1e-8
            first_moment[i] = 0.9 * first_moment[i] + 0.1 * grad
            second_moment[i] = 0.999 * second_moment[i] + 0.001 * grad**2
            m_hat, v_hat = first_moment[i] / (1 - 0.9**k), second_moment[i] / (1 - 0.999**k)
            params[i] = params[i].detach() - rates[i] * m_hat / (v_hat.sqrt() + 1e-8)
        x, v = params[0], v.detach()  # DDIM (η = 0) from the updated latent with this step's v
        x0 = a.sqrt() * x - (1 - a).sqrt() * v
        noise = a.sqrt() * v + (1 - a).sqrt() * x
        params[0] = a_prev.sqrt() * x0 + (1 - a_prev).sqrt() * noise
        trajectory.append([p.detach().clone() for p in params])
    return trajectory


def test_guided_steps_match_an_independent_reference_of_the_published_equations(pipe):
    """Latent, scale and shift after each of 5 guided steps: float32 backend vs float64 reference.

    Removing the gradient rescale, detaching the U-Net output from the graph, an L1-only loss or
    a 10x latent learning rate each make it fail (the latent is off by 7e-3 to 0.45).
    """
    torch = pytest.importorskip("torch")
    from geosparse.completion import marigold_guidance as guidance

    h, w = 32, 48
    rng = np.random.default_rng(5)
    rgb = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    yy, xx = np.mgrid[:h, :w]
    depth = (1.0 + 2.0 * xx / w + 0.5 * yy / h).astype(np.float32)
    sparse = _sparse(depth, rng.permutation(h * w), 20)
    backend = _backend(pipe, steps=5, seed=7)
    settings, cpu = backend.settings, torch.device("cpu")
    inputs, noise = guidance.prepare_inputs(
        pipe,
        rgb,
        sparse,
        settings,
        device=cpu,
        dtype=torch.float32,
        generator=guidance.noise_generator(7, cpu),
    )
    state = guidance.start_run(noise[:1], settings, torch.float32)
    reference = _reference_guided_trajectory(
        pipe, rgb, sparse, seed=7, steps=5, lr_latent=0.05, lr_affine=0.005
    )
    pipe.scheduler.set_timesteps(5)
    for t, (latent, scale, shift) in zip(pipe.scheduler.timesteps, reference, strict=True):
        guidance.guided_step(pipe, inputs, state, t, settings, torch.float32)
        # Reached: 2e-6 on a latent of magnitude 3, 7e-8 on s and t.
        np.testing.assert_allclose(state.latent.detach().double().numpy(), latent.numpy(), rtol=0, atol=1e-5)
        np.testing.assert_allclose(state.scale.item(), scale.item(), rtol=0, atol=1e-6)
        np.testing.assert_allclose(state.shift.item(), shift.item(), rtol=0, atol=1e-6)
    assert abs(state.scale.item() - 1) > 0.005 and abs(state.shift.item() - 1) > 0.005  # s, t did move
    # The backend's completion is these steps and the decoding of their last latent.
    np.testing.assert_array_equal(
        backend.complete(rgb, sparse), guidance.final_depth(pipe, inputs, state, torch.float32)
    )


def test_initial_noise_comes_from_a_generator_on_the_device_seeded_with_the_seed(pipe, monkeypatch):
    torch = pytest.importorskip("torch")
    from geosparse.completion import marigold_guidance

    seen = []
    prepare_latents = pipe.prepare_latents

    def spy(image, latents, generator, ensemble_size, batch_size):
        seen.append((generator.device, generator.initial_seed()))
        return prepare_latents(image, latents, generator, ensemble_size, batch_size)

    monkeypatch.setattr(pipe, "prepare_latents", spy)
    rgb, depth, order = _scene()
    backend = _backend(pipe, seed=123)
    backend.complete(rgb, _sparse(depth, order, 20))
    assert seen == [(backend.device, 123)]

    # On a GPU the generator is built on the GPU (Marigold-DC's choice); recorded without one.
    class RecordingGenerator:
        def __init__(self, device):
            self.device, self.seeded_with = device, None

        def manual_seed(self, seed):
            self.seeded_with = seed
            return self

    monkeypatch.setattr(marigold_guidance.torch, "Generator", RecordingGenerator)
    generator = marigold_guidance.noise_generator(2024, torch.device("cuda:1"))
    assert (generator.device, generator.seeded_with) == (torch.device("cuda:1"), 2024)


def _latent_dtype_of_a_run(backend, monkeypatch):
    """The dtype of the noisy latent that ``backend``'s guided run optimises."""
    from geosparse.completion import marigold_guidance

    dtypes = []
    start_run = marigold_guidance.start_run

    def spy(noise, settings, dtype):
        state = start_run(noise, settings, dtype)
        dtypes.append(state.latent.dtype)
        return state

    monkeypatch.setattr(marigold_guidance, "start_run", spy)
    rgb, depth, order = _scene()
    dense = backend.complete(rgb, _sparse(depth, order, 20))
    monkeypatch.setattr(marigold_guidance, "start_run", start_run)
    assert dense.dtype == np.float32 and np.isfinite(dense).all()
    return dtypes[0], dense


def test_precision_follows_dtype_and_latent_dtype(pipe, monkeypatch):
    """fp32 on the CPU by default; dtype=bf16 puts networks and latent in bfloat16 (Marigold-DC's
    setting), latent_dtype=fp32 keeps the latent in float32; s and t stay float32."""
    torch = pytest.importorskip("torch")
    from geosparse.testing import toy_pipeline

    default = _backend(pipe)
    assert default.dtype == torch.float32 and default.settings.latent_dtype is None
    latent_dtype, fp32 = _latent_dtype_of_a_run(default, monkeypatch)
    assert latent_dtype == torch.float32

    bf16_pipe = toy_pipeline()  # the shared fixture must stay float32
    official = _backend(bf16_pipe, dtype="bf16")
    assert official.dtype == torch.bfloat16 and bf16_pipe.unet.dtype == torch.bfloat16
    latent_dtype, bf16 = _latent_dtype_of_a_run(official, monkeypatch)
    assert latent_dtype == torch.bfloat16
    mixed = _backend(bf16_pipe, dtype="bf16", latent_dtype="fp32")
    assert _latent_dtype_of_a_run(mixed, monkeypatch)[0] == torch.float32
    # bf16 rounding on this random toy network moves the 3-step result by 0.04 m on average
    # (0.4 m at most); a broken bf16 path (garbage latent, unscaled decode) is off by metres.
    assert 1e-3 < np.abs(bf16 - fp32).mean() < 0.1


@pytest.mark.parametrize("count", [1, 2, 3, 4, 5, 10])
def test_ensemble_median_is_torch_median_the_lower_middle_value(count):
    torch = pytest.importorskip("torch")
    from geosparse.completion.marigold_guidance import ensemble_median

    rng = np.random.default_rng(count)
    maps = [rng.uniform(0.5, 5, (4, 5)).astype(np.float32) for _ in range(count)]
    got = ensemble_median(maps)
    assert got.dtype == np.float32
    for r in range(4):
        for c in range(5):
            assert got[r, c] == sorted(m[r, c] for m in maps)[(count - 1) // 2]
    np.testing.assert_array_equal(got, torch.median(torch.from_numpy(np.stack(maps)), dim=0).values.numpy())
    if count % 2 == 0:
        middle_pair_mean = np.sort(np.stack(maps), axis=0)[count // 2 - 1 : count // 2 + 1].mean(axis=0)
        assert (np.abs(got - middle_pair_mean) > 1e-3).all()


def test_loads_a_local_checkpoint_directory_with_an_embedding_file(pipe, embedding_checkpoint_dir):
    rgb, depth, order = _scene()
    sparse = _sparse(depth, order, 20)
    loaded = get_backend(
        f"marigold-dc:checkpoint={embedding_checkpoint_dir},steps=3,processing_resolution=0,device=cpu,seed=7"
    )
    np.testing.assert_allclose(loaded.complete(rgb, sparse), _backend(pipe).complete(rgb, sparse), atol=1e-5)


def test_loads_a_checkpoint_with_text_encoder_and_embeds_the_empty_prompt(text_pipe_and_dir):
    torch = pytest.importorskip("torch")
    text_pipe, root = text_pipe_and_dir
    ids = text_pipe.tokenizer("", return_tensors="pt").input_ids
    assert ids.tolist() == [[0, 1]]  # start and end token, as CLIP encodes ""
    with torch.no_grad():
        expected = text_pipe.text_encoder(ids)[0]
    loaded = get_backend(f"marigold-dc:checkpoint={root},steps=3,processing_resolution=0,device=cpu,seed=7")
    torch.testing.assert_close(loaded.pipeline.empty_text_embedding, expected)
    assert loaded.pipeline.text_encoder is None  # used once, then dropped
    rgb, depth, order = _scene()
    sparse = _sparse(depth, order, 20)
    in_memory = _backend(text_pipe).complete(rgb, sparse)
    np.testing.assert_allclose(loaded.complete(rgb, sparse), in_memory, atol=1e-5)


def test_tiny_vae_replaces_the_vae(pipe, embedding_checkpoint_dir, tmp_path):
    torch = pytest.importorskip("torch")
    diffusers = pytest.importorskip("diffusers")
    with torch.random.fork_rng():
        torch.manual_seed(1)
        tiny = diffusers.AutoencoderTiny(
            encoder_block_out_channels=(8, 8, 8, 8),
            decoder_block_out_channels=(8, 8, 8, 8),
            num_encoder_blocks=(1, 1, 1, 1),
            num_decoder_blocks=(1, 1, 1, 1),
            latent_channels=4,
        )
    tiny.save_pretrained(tmp_path / "taesd")
    rgb, depth, order = _scene()
    sparse = _sparse(depth, order, 20)
    backend = get_backend(
        f"marigold-dc:checkpoint={embedding_checkpoint_dir},tiny_vae={tmp_path / 'taesd'},"
        "steps=3,processing_resolution=0,device=cpu,seed=7"
    )
    assert type(backend.pipeline.vae).__name__ == "AutoencoderTiny"
    dense = backend.complete(rgb, sparse)
    assert dense.shape == (H, W) and np.isfinite(dense).all()
    assert np.abs(dense - _backend(pipe).complete(rgb, sparse)).max() > 1e-3


def _one_line(exc) -> str:
    message = str(exc.value)
    assert "\n" not in message
    return message


def test_missing_checkpoint_directory_names_it_and_how_to_provide_it(tmp_path):
    pytest.importorskip("diffusers")
    from geosparse.completion.marigold import ModelUnavailableError

    missing = tmp_path / "no-such-checkpoint"
    with pytest.raises(ModelUnavailableError) as exc:
        get_backend(f"marigold-dc:checkpoint={missing},device=cpu")
    message = _one_line(exc)
    assert str(missing) in message and "checkpoint=" in message and "hf download" in message


def test_hub_checkpoint_not_in_the_cache_fails_at_once_offline(tmp_path, monkeypatch):
    pytest.importorskip("diffusers")
    import huggingface_hub.constants

    from geosparse.completion.marigold import ModelUnavailableError

    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    monkeypatch.setattr(huggingface_hub.constants, "HF_HUB_CACHE", str(tmp_path / "empty-cache"))
    start = time.perf_counter()
    with pytest.raises(ModelUnavailableError) as exc:
        get_backend("marigold-dc:checkpoint=prs-eth/marigold-depth-v1-0,device=cpu")
    assert time.perf_counter() - start < 20, "a missing checkpoint must not wait on the network"
    message = _one_line(exc)
    assert "prs-eth/marigold-depth-v1-0" in message and "hf download prs-eth/marigold-depth-v1-0" in message


def test_directory_that_is_not_a_complete_marigold_checkpoint(
    tmp_path, embedding_checkpoint_dir, text_pipe_and_dir
):
    from geosparse.completion.marigold import ModelUnavailableError

    with pytest.raises(ModelUnavailableError, match="model_index.json"):
        get_backend(f"marigold-dc:checkpoint={tmp_path},device=cpu")
    for name, source in (("no-text", embedding_checkpoint_dir), ("no-weights", text_pipe_and_dir[1])):
        (tmp_path / name).mkdir()
        (tmp_path / name / "model_index.json").write_text((source / "model_index.json").read_text())
    with pytest.raises(ModelUnavailableError, match="no text encoder") as exc:
        get_backend(f"marigold-dc:checkpoint={tmp_path / 'no-text'},device=cpu")
    _one_line(exc)
    with pytest.raises(ModelUnavailableError, match="loading failed") as exc:
        get_backend(f"marigold-dc:checkpoint={tmp_path / 'no-weights'},device=cpu")
    _one_line(exc)


def test_missing_packages_are_reported_by_the_backend_only(monkeypatch):
    from geosparse.completion.marigold import ModelUnavailableError

    monkeypatch.setitem(sys.modules, "diffusers", None)
    monkeypatch.delitem(sys.modules, "geosparse.completion.marigold_guidance", raising=False)
    with pytest.raises(ModelUnavailableError, match=r"geosparse\[marigold\]") as exc:
        get_backend("marigold-dc")
    _one_line(exc)


def test_geosparse_imports_and_lists_backends_without_torch():
    code = (
        "import sys; sys.modules['torch'] = None; sys.modules['diffusers'] = None\n"
        "import geosparse; from geosparse.completion import available_backends\n"
        "print(','.join(available_backends()))"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=_env()
    )
    assert result.returncode == 0, result.stderr
    assert "marigold-dc" in result.stdout.split(",") and "nearest" in result.stdout


def test_options_are_checked():
    pytest.importorskip("diffusers")
    for spec in (
        "marigold-dc:steps=0",
        "marigold-dc:ensemble=2.5",
        "marigold-dc:dtype=int8",
        "marigold-dc:latent_dtype=int8",
        "marigold-dc:dtype=none",
        "marigold-dc:lr_latent=-1",
        "marigold-dc:colour=red",
    ):
        with pytest.raises(ConfigError):
            get_backend(spec)


def test_without_cuda_it_warns_and_uses_the_reduced_defaults(pipe):
    torch = pytest.importorskip("torch")
    if torch.cuda.is_available():
        pytest.skip("CUDA is available; the CPU fallback does not apply")
    from geosparse.completion.marigold import CPUFallbackWarning

    with pytest.warns(
        CPUFallbackWarning, match="in float32 with steps=10 and processing_resolution=512"
    ) as caught:
        reduced = _backend(pipe, steps=None, processing_resolution=None, device="auto")
    assert (reduced.settings.steps, reduced.settings.processing_resolution) == (10, 512)
    assert "ensemble" not in str(caught[0].message)
    assert reduced.dtype == torch.float32
    # Set options are kept, the ensemble too (Marigold-DC's script would force 1): the warning says so.
    with pytest.warns(CPUFallbackWarning, match="ensemble=10 is kept") as caught:
        explicit = _backend(pipe, steps=50, processing_resolution=768, ensemble=10, device="auto")
    assert "steps=" not in str(caught[0].message)
    assert (explicit.settings.steps, explicit.settings.processing_resolution) == (50, 768)
    assert explicit.settings.ensemble == 10


def _write_inputs(tmp_path):
    from PIL import Image

    rgb, depth, order = _scene()
    Image.fromarray(rgb).save(tmp_path / "rgb.png")
    np.save(tmp_path / "sparse.npy", _sparse(depth, order, 30))
    return tmp_path / "rgb.png", tmp_path / "sparse.npy"


def test_cli_complete_writes_dense_depth_and_preview(tmp_path, embedding_checkpoint_dir, pipe, capsys):
    rgb_path, sparse_path = _write_inputs(tmp_path)
    out, preview = tmp_path / "dense.npy", tmp_path / "dense.png"
    spec = (
        f"marigold-dc:checkpoint={embedding_checkpoint_dir},steps=3,processing_resolution=0,device=cpu,seed=7"
    )
    code = main(
        [
            "complete",
            "--rgb",
            str(rgb_path),
            "--sparse",
            str(sparse_path),
            "--backend",
            spec,
            "--out",
            str(out),
            "--preview",
            str(preview),
        ]
    )
    assert code == 0
    dense = np.load(out)
    rgb, _, _ = _scene()
    np.testing.assert_allclose(dense, _backend(pipe).complete(rgb, np.load(sparse_path)), atol=1e-5)
    assert preview.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "30 sparse points" in capsys.readouterr().out


def test_cli_complete_works_with_another_backend(tmp_path):
    rgb_path, sparse_path = _write_inputs(tmp_path)
    out = tmp_path / "dense.npy"
    assert (
        main(
            [
                "complete",
                "--rgb",
                str(rgb_path),
                "--sparse",
                str(sparse_path),
                "--backend",
                "nearest",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    sparse = np.load(sparse_path)
    dense = np.load(out)
    assert dense.shape == (H, W) and (dense[sparse > 0] == sparse[sparse > 0]).all()


def test_cli_missing_checkpoint_is_one_error_line_and_writes_nothing(tmp_path, monkeypatch, capsys):
    pytest.importorskip("diffusers")
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    rgb_path, sparse_path = _write_inputs(tmp_path)
    out, preview = tmp_path / "dense.npy", tmp_path / "dense.png"
    code = main(
        [
            "complete",
            "--rgb",
            str(rgb_path),
            "--sparse",
            str(sparse_path),
            "--backend",
            f"marigold-dc:checkpoint={tmp_path / 'absent'}",
            "--out",
            str(out),
            "--preview",
            str(preview),
        ]
    )
    assert code == 2  # main() returned: no exception, hence no traceback
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "absent" in lines[0], captured.err
    assert captured.out == ""
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rgb.png", "sparse.npy"]
