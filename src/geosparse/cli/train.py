"""``geosparse train``: train the ``learned`` completion backend's network, resumable.

Writes OUT/last.safetensors (resume point), OUT/best.safetensors (lowest validation MAE),
OUT/train.csv, OUT/curves.png and OUT/run.json. Running the same command again continues from
OUT/last.safetensors; Ctrl-C saves it and exits with code 130. OUT (and --cache) are checked
before anything is rendered or trained: not the dataset's --path, not a file, writable. Use the result with
``--backend learned:checkpoint=OUT/best.safetensors``. Needs the ``geosparse[torch]`` extra.
"""

from __future__ import annotations

import sys

from ..defaults import DEFAULT_SAMPLER
from ..errors import ConfigError, ModelUnavailableError
from ..limits import MAX_COUNT, MAX_MINUTES, MAX_PROCESSES, check_count
from ..options import parse_value
from .common import command_outputs, count, frame_size, minutes, seed
from .preflight import Problems, check_dataset, check_sampler_specs, config_problem
from .vocabulary import add_list_flag, split_specs, words


def add_parser(subparsers, summary: str) -> None:
    p = subparsers.add_parser("train", help=summary, description=__doc__)
    p.add_argument(
        "--dataset",
        default="synthetic",
        help="synthetic (default; procedural rooms rendered once into the cache), nyu, "
        "rgbd-folder, marigold-folder, ...",
    )
    p.add_argument("--path", help="the dataset's file or folder (not for synthetic)")
    p.add_argument(
        "--dataset-option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="another option of the dataset reader (repeatable), e.g. protocol=marigold-dc-nyu",
    )
    add_list_flag(
        p,
        "--sampler",
        help="sampler spec of the sparse inputs, e.g. uniform or geometry:beta=1; repeat it for a "
        f"mixture (each sample draws one; default {DEFAULT_SAMPLER}; --samplers is the same flag)",
    )
    p.add_argument(
        "--k",
        default="100-500",
        help="sparse points per sample: N or LOW-HIGH, at most the pixels of a --size crop (default 100-500)",
    )
    add_list_flag(
        p,
        "--protocol",
        metavar="gt|sensor",
        help="gt: sample from the true depth; sensor: from the simulated Kinect (or the "
        "dataset's raw) depth; repeat (or gt,sensor) for a mixture (default gt; --protocols is "
        "the same flag)",
    )
    length = p.add_mutually_exclusive_group(required=True)
    length.add_argument("--steps", type=count(), help=f"optimizer steps, 1 to {MAX_COUNT} (deterministic)")
    length.add_argument(
        "--minutes",
        type=minutes,
        help=f"the whole command's time budget in minutes, at most {MAX_MINUTES}: rendering the "
        "synthetic scenes (at most "
        "25%% of it; the next run renders more), training, validation and the final files; the "
        "step count then depends on the machine",
    )
    p.add_argument("--batch", type=count(), default=8, help=f"samples per step, 1 to {MAX_COUNT} (default 8)")
    p.add_argument("--size", default="160x120", help="training frame size WxH (default 160x120)")
    p.add_argument(
        "--scales",
        default="1",
        help="synthetic scenes also rendered at these multiples of --size and cropped to it, "
        "K scaled by 1/scale^2, e.g. 1,2 (default 1)",
    )
    p.add_argument(
        "--seed",
        type=seed,
        default=0,
        help="seed of the weights and of every random choice, >= 0 (default 0)",
    )
    p.add_argument("--device", default="cpu", help="cpu (default) or cuda")
    p.add_argument("--out", required=True, help="output folder (resumed when it holds last.safetensors)")
    p.add_argument(
        "--scenes",
        type=count(),
        default=1000,
        help=f"synthetic training scenes, 1 to {MAX_COUNT} (default 1000)",
    )
    p.add_argument(
        "--validation-scenes",
        type=count(),
        default=32,
        help=f"synthetic validation scenes, or last frames of another dataset, 1 to {MAX_COUNT} (default 32)",
    )
    p.add_argument(
        "--validate-every",
        type=count(),
        default=250,
        help=f"steps between validations, 1 to {MAX_COUNT} (default 250)",
    )
    p.add_argument(
        "--checkpoint-every",
        type=count(),
        default=250,
        help=f"steps between saves of last.safetensors, 1 to {MAX_COUNT} (default 250)",
    )
    p.add_argument("--lr", type=float, default=2e-3, help="peak learning rate of AdamW (default 2e-3)")
    p.add_argument(
        "--no-photometric",
        action="store_true",
        help="the mild colour jitter of earlier models instead of the camera-like colour augmentation",
    )
    p.add_argument(
        "--uncertainty-weight",
        type=float,
        default=0.1,
        help="weight of the uncertainty channel's Laplace NLL beside the L1 depth loss (default 0.1)",
    )
    p.add_argument(
        "--prefill",
        choices=("linear", "nearest"),
        default="linear",
        help="the fill of the sparse map the network corrects (default linear)",
    )
    p.add_argument("--widths", help="network channels per halving of the image (default 16,32,64,96,128)")
    p.add_argument(
        "--precision",
        choices=("fp32", "bf16"),
        default="fp32",
        help="fp32 (default, as in the shipped model's recipe) or bf16 autocast of the forward pass "
        "(about 2x faster on CPUs with AVX512-BF16/AMX and on GPUs, 6-8x slower on other CPUs)",
    )
    p.add_argument(
        "--workers",
        type=count(0, MAX_PROCESSES),
        default=0,
        help=f"DataLoader worker processes, 0 to {MAX_PROCESSES} (default 0)",
    )
    p.add_argument(
        "--threads",
        type=count(1, MAX_PROCESSES),
        help=f"torch and numba threads of the training process and of each worker, 1 to {MAX_PROCESSES} "
        "(default: 1 on a machine of 2 cores or fewer, where more threads oversubscribe them; else "
        "the cores split between the process and its workers)",
    )
    p.add_argument("--cache", help="folder of the rendered synthetic scenes (default OUT/cache)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.set_defaults(func=run)


def _k_range(text: str) -> tuple[int, int]:
    low, _, high = text.partition("-")
    try:
        return check_count(int(low), "--k"), check_count(int(high or low), "--k")
    except (ValueError, ConfigError):
        raise ConfigError(
            f"--k must be N or LOW-HIGH with integers from 1 to {MAX_COUNT}, e.g. 100-500, got {text[:40]!r}"
        ) from None


def _integers(text: str, what: str) -> tuple[int, ...]:
    try:
        return tuple(int(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise ConfigError(f"{what} must be comma-separated integers, got {text!r}") from None


def _dataset_options(args) -> dict:
    options = {"path": args.path} if args.path else {}
    for item in args.dataset_option:
        key, eq, value = item.partition("=")
        if not eq or not key.strip():
            raise ConfigError(f"--dataset-option {item!r} must look like key=value")
        options[key.strip().replace("-", "_")] = parse_value(value)
    return options


def _import_learn():
    try:
        from .. import learn
    except ImportError as exc:
        raise ModelUnavailableError(
            f"geosparse train needs torch and safetensors ({exc}); install them with: pip install "
            "'geosparse[torch]'"
        ) from None
    return learn


def build_config(args):
    learn = _import_learn()
    ModelConfig, TrainConfig = learn.ModelConfig, learn.TrainConfig
    model = ModelConfig(prefill=args.prefill)
    if args.widths:
        model = ModelConfig(widths=_integers(args.widths, "--widths"), prefill=args.prefill)
    return TrainConfig(
        out=args.out,
        dataset=args.dataset,
        dataset_options=_dataset_options(args),
        samplers=tuple(split_specs(args.sampler or [DEFAULT_SAMPLER])),
        k=_k_range(args.k),
        protocols=tuple(words(args.protocol or ["gt"])),
        steps=args.steps,
        minutes=args.minutes,
        batch=args.batch,
        size=frame_size(args.size),
        scales=_integers(args.scales, "--scales"),
        seed=args.seed,
        device=args.device,
        scenes=args.scenes,
        validation_scenes=args.validation_scenes,
        validate_every=args.validate_every,
        checkpoint_every=args.checkpoint_every,
        learning_rate=args.lr,
        photometric=not args.no_photometric,
        uncertainty_weight=args.uncertainty_weight,
        model=model,
        precision=args.precision,
        workers=args.workers,
        cache=args.cache,
        threads=args.threads,
        progress=not args.no_progress,
        command=["geosparse", *sys.argv[1:]],
    )


def run(args) -> int:
    problems = Problems()
    outputs = command_outputs(args, "path")
    outputs.folder(args.out, "--out", owner="train")
    if args.cache:
        outputs.folder(args.cache, "--cache", owner="scene cache")
    with problems.check():
        outputs.check()
    if args.dataset != "synthetic":
        check_dataset(problems, args.dataset, args.path)
    check_sampler_specs(problems, split_specs(args.sampler or []))
    config = config_problem(problems, lambda: build_config(args))
    problems.raise_any()
    with outputs.commit():
        result = _import_learn().train(config, started=getattr(args, "started", None))
    resumed = f" (resumed at step {result.resumed_from})" if result.resumed_from else ""
    print(
        f"trained {result.steps} steps{resumed}; best validation MAE {result.best_val_mae:.4f} m "
        f"at step {result.best_step}"
    )
    print(
        f"wrote {args.out}/best.safetensors, last.safetensors, train.csv, curves.png and run.json; "
        f"use it with --backend learned:checkpoint={args.out}/best.safetensors"
    )
    return 0
