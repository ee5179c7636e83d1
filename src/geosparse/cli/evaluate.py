"""``geosparse evaluate``: the depth-completion experiment over a dataset, resumable.

Every (frame, K, sampler, seed, backend) unit becomes one record in OUT/results.jsonl; running
the same command again resumes. Writes OUT/summary.csv, OUT/summary.md, OUT/run.json and
OUT/figures/. ``--executor ray`` spreads the frames over Ray workers with the same records.
Exit code 0 when every unit succeeded, 1 when some failed (they are listed in summary.md and
kept in results.jsonl), 2 on a usage error.
"""

from __future__ import annotations

import inspect
import sys

from ..defaults import COMPARED_SAMPLERS
from ..errors import ConfigError
from ..limits import MAX_COUNT, MAX_SEED, check_count
from ..options import parse_value
from .common import command_outputs, count, seconds, seed
from .executor_options import add_executor_arguments, build_executor
from .preflight import Problems, check_backend_specs, check_dataset, check_sampler_specs, config_problem
from .vocabulary import add_list_flag, add_single_flag, numbers, seed_list, split_specs

EXIT_UNITS_FAILED = 1


def add_parser(subparsers, summary: str) -> None:
    p = subparsers.add_parser("evaluate", help=summary, description=__doc__)
    add_dataset_arguments(p)
    p.add_argument(
        "--exclude-sampled", action="store_true", help="leave the sampled pixels out of the metrics"
    )
    add_list_flag(
        p,
        "--k",
        metavar="K",
        help=f"numbers of sparse points, each 1 to {MAX_COUNT}, repeatable or comma-separated "
        "(default 100,200,300,500)",
    )
    add_list_flag(
        p,
        "--sampler",
        help="sampler spec, repeatable, e.g. --sampler uniform --sampler geometry:beta=4,window=7 "
        "(a list also works: ',' or ';' separated, an item with '=' and no ':' continues the "
        "previous spec's options; --samplers is the same flag) "
        f"(default {' '.join(COMPARED_SAMPLERS)}: the baseline, the paper's sampler and the default)",
    )
    add_list_flag(
        p,
        "--backend",
        help="completion backend spec, e.g. colorization or colorization:solver=bicgstab, an installed "
        "plugin's name, or py:package.module:factory[,key=value]; repeat the flag (or separate "
        "with ';') for several (default colorization)",
    )
    add_list_flag(
        p,
        "--seeds",
        metavar="SEED",
        help=f"sampling seeds, each 0 to {MAX_SEED}, repeatable or comma-separated (default 0,1,2)",
    )
    p.add_argument(
        "--figures",
        type=count(0),
        default=0,
        help=f"frames with qualitative panels, 0 to {MAX_COUNT} (default 0)",
    )
    p.add_argument("--no-plots", action="store_true", help="skip the error-against-K figures")
    p.add_argument(
        "--unit-timeout",
        type=seconds,
        metavar="SECONDS",
        help="the longest a backend may take on one unit, above 0 and at most a year; a unit past "
        "it is recorded as failed and the run goes on (default: no limit)",
    )
    p.add_argument("--out", required=True, help="output folder (resumed when it holds results)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_executor_arguments(p)
    p.set_defaults(func=run)


def add_dataset_arguments(p) -> None:
    """The dataset, its reader options, the frames to use and the depth to sample from."""
    p.add_argument(
        "--dataset",
        required=True,
        help="dataset reader: nyu, nyu-h5, kitti-dc, void, marigold-folder, rgbd-folder, synthetic, an "
        "installed plugin's, or your own as py:package.module:reader (docs/plugins.md)",
    )
    p.add_argument("--path", help="the dataset's file or folder")
    p.add_argument("--split", help="dataset split (nyu: test (default), train, all)")
    add_single_flag(
        p, "--protocol", help="protocol of the dataset (full, marigold-dc-nyu, ...; synthetic: gt or sensor)"
    )
    p.add_argument("--eigen-crop", action="store_true", help="evaluate only inside the Eigen crop")
    p.add_argument(
        "--dataset-option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="any other option of the dataset reader (repeatable), e.g. scale=5000, "
        "intrinsics=tum, depth=rawDepths",
    )
    frames = p.add_mutually_exclusive_group()
    frames.add_argument("--limit", type=count(), help=f"use only the first N frames, 1 to {MAX_COUNT}")
    frames.add_argument(
        "--frames",
        help="comma-separated frame ids to use; for a generated dataset (synthetic) the number of scenes",
    )
    p.add_argument(
        "--seed", type=seed, help="seed of a generated dataset, >= 0 (synthetic: the scenes drawn)"
    )
    p.add_argument(
        "--sample-from",
        choices=("depth", "gt"),
        default="depth",
        help="draw the sparse input from the frame's depth (default) or from its GT",
    )


def dataset_options(args) -> dict:
    """The reader options: --path/--split/--protocol/--eigen-crop when given, then --dataset-option."""
    options = {name: getattr(args, name) for name in ("path", "split", "protocol") if getattr(args, name)}
    if args.eigen_crop:
        options["eigen_crop"] = True
    for item in args.dataset_option:
        key, eq, value = item.partition("=")
        if not eq or not key.strip():
            raise ConfigError(f"--dataset-option {item!r} must look like key=value")
        options[key.strip().replace("-", "_")] = parse_value(value)
    if args.seed is not None:
        options["seed"] = args.seed
    if _frames_is_count(args):
        options["frames"] = check_count(int(args.frames), "--frames")
    return options


def _frames_is_count(args) -> bool:
    """``--frames N`` sizes a generated dataset: a bare number for a reader with a ``frames`` option."""
    if not (args.frames and args.frames.strip().isdigit()):
        return False
    from ..datasets import dataset_factory

    return "frames" in inspect.signature(dataset_factory(args.dataset)).parameters


def frame_ids(args) -> list[str] | None:
    """The ``--frames`` ids, or None (all frames, or ``--frames N`` sizing a generated dataset)."""
    if not args.frames or _frames_is_count(args):
        return None
    return [f.strip() for f in args.frames.split(",") if f.strip()]


def build_config(args):
    from ..evaluation import EvaluationConfig

    return EvaluationConfig(
        dataset=args.dataset,
        dataset_options=dataset_options(args),
        ks=numbers(args.k or ["100,200,300,500"], "--k"),
        samplers=split_specs(args.sampler or [";".join(COMPARED_SAMPLERS)]),
        backends=split_specs(args.backend or ["colorization"]),
        seeds=seed_list(args.seeds or ["0,1,2"]),
        frames=frame_ids(args),
        limit=args.limit,
        sample_from=args.sample_from,
        exclude_sampled=args.exclude_sampled,
        figures=args.figures,
        plots=not args.no_plots,
        command=["geosparse", *sys.argv[1:]],
        progress=not args.no_progress,
        unit_timeout_s=args.unit_timeout,
    )


def preflight(args):
    """Every input checked before any work, all problems reported together: the config, the
    executor, the output set and the output folder (:mod:`.preflight`)."""
    problems = Problems()
    outputs = command_outputs(args, "path")
    folder = outputs.folder(args.out, "--out", owner="evaluate")
    with problems.check():
        outputs.check()
    check_dataset(problems, args.dataset, args.path)
    check_sampler_specs(problems, split_specs(args.sampler or []))
    check_backend_specs(problems, split_specs(args.backend or []))
    config = config_problem(problems, lambda: build_config(args))
    executor = config_problem(problems, lambda: build_executor(args))
    problems.raise_any()
    return config, executor, outputs, folder


def run(args) -> int:
    from ..evaluation import run_evaluation

    config, executor, outputs, folder = preflight(args)
    with outputs.commit() as staged:
        summary = run_evaluation(config, staged[folder], executor=executor)
    print(summary.files["summary.md"].read_text())
    figures = " and figures/" if summary.files.get("figures") else " (no figures)"
    print(f"wrote {args.out}/results.jsonl, summary.csv, summary.md, run.json{figures}")
    if summary.n_failed:
        print(f"error: {summary.n_failed} units failed; see {args.out}/summary.md", file=sys.stderr)
        return EXIT_UNITS_FAILED
    return 0
