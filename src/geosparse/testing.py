"""Test doubles for code that uses geosparse (imported only when asked for; needs the
``marigold`` extra).

:func:`toy_pipeline`: a toy random-weight Marigold depth pipeline, for tests and benchmarks
without the real weights.

It has the architecture types of ``prs-eth/marigold-depth-v1-0`` (a conditional U-Net with
8 input and 4 output channels, a KL VAE with a downscaling factor of 8, DDIM with v-prediction
and trailing timestep spacing, optionally a CLIP tokenizer and text encoder) at toy widths, so
one guided step takes milliseconds on a CPU. Its predictions mean nothing.
"""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

import torch
from diffusers import AutoencoderKL, DDIMScheduler, MarigoldDepthPipeline, UNet2DConditionModel

__all__ = ["toy_pipeline", "EMBED_DIM"]

#: Width of the toy text embedding (the real model's is 1024).
EMBED_DIM = 16


def _toy_text_model():
    """A CLIP tokenizer that knows only its start/end tokens and a one-layer text encoder."""
    from transformers import CLIPTextConfig, CLIPTextModel, CLIPTokenizer

    with tempfile.TemporaryDirectory() as tmp:
        vocab, merges = Path(tmp, "vocab.json"), Path(tmp, "merges.txt")
        vocab.write_text(json.dumps({"<|startoftext|>": 0, "<|endoftext|>": 1}))
        merges.write_text("#version: 0.2\n")
        tokenizer = CLIPTokenizer(str(vocab), str(merges), model_max_length=8)
    encoder = CLIPTextModel(
        CLIPTextConfig(
            vocab_size=2,
            hidden_size=EMBED_DIM,
            intermediate_size=2 * EMBED_DIM,
            num_hidden_layers=1,
            num_attention_heads=2,
            max_position_embeddings=8,
            bos_token_id=0,
            eos_token_id=1,
            pad_token_id=1,
        )
    )
    return tokenizer, encoder


def toy_pipeline(
    seed: int = 0, *, text_encoder: bool = False, decoder_gain: float = 5.0
) -> MarigoldDepthPipeline:
    """A random-weight ``MarigoldDepthPipeline`` in float32 on the CPU (weights drawn from ``seed``).

    text_encoder : include a toy CLIP tokenizer and text encoder (as a real checkpoint has);
        otherwise the pipeline has none and its ``empty_text_embedding`` (1, 2, EMBED_DIM) is set.
    decoder_gain : factor on the VAE decoder's output layer; a random decoder's output sits in a
        narrow band around 0.5, the gain makes the decoded depth span [0, 1] as a trained one does.
    """
    with torch.random.fork_rng():
        torch.manual_seed(seed)
        unet = UNet2DConditionModel(
            sample_size=8,
            in_channels=8,
            out_channels=4,
            block_out_channels=(16, 32),
            layers_per_block=1,
            down_block_types=("CrossAttnDownBlock2D", "DownBlock2D"),
            up_block_types=("UpBlock2D", "CrossAttnUpBlock2D"),
            cross_attention_dim=EMBED_DIM,
            attention_head_dim=4,
            norm_num_groups=8,
        )
        vae = AutoencoderKL(
            in_channels=3,
            out_channels=3,
            latent_channels=4,
            block_out_channels=(8, 8, 8, 8),
            layers_per_block=1,
            norm_num_groups=4,
            down_block_types=("DownEncoderBlock2D",) * 4,
            up_block_types=("UpDecoderBlock2D",) * 4,
        )
        with torch.no_grad():
            vae.decoder.conv_out.weight.mul_(decoder_gain)
        tokenizer, encoder = _toy_text_model() if text_encoder else (None, None)
        embedding = None if text_encoder else torch.randn(1, 2, EMBED_DIM)
    scheduler = DDIMScheduler(
        prediction_type="v_prediction",
        beta_schedule="scaled_linear",
        beta_start=0.00085,
        beta_end=0.012,
        clip_sample=False,
        set_alpha_to_one=False,
        timestep_spacing="trailing",
    )
    pipe = MarigoldDepthPipeline(
        unet=unet,
        vae=vae,
        scheduler=scheduler,
        text_encoder=encoder,
        tokenizer=tokenizer,
        prediction_type="depth",
        default_denoising_steps=4,
        default_processing_resolution=0,
    )
    pipe.set_progress_bar_config(disable=True)
    pipe.empty_text_embedding = embedding
    return pipe
